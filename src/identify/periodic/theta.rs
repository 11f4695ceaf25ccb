//! The intersection's other side: Θ = M Mᵀ of Theorem 3.2 (general and
//! constant A) and the explicit M of Theorem 3.1 / eq. (3.14).

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{KernelBackend, KernelData};
use faer::Mat;

/// Largest q = l Σ_j m^j for which the explicit M of Theorem 3.1 is built.
pub const EXPLICIT_M_MAX_COLUMNS: usize = 20_000;

/// The other side of the CCA, in the form its structure allows.
///
/// Θ of Theorem 3.2 couples row block j of phase k only with row block j of
/// phase k', output o only with output o: Θ[(k, j, o), (k', j, o)] =
/// G_j[k, k'] and zero elsewhere. With the rows and columns ordered by
/// (j, o, k) it is block diagonal, f·l blocks of π × π, each G_j l times
/// over: ΘᵀΘ + ν2 I is factored block by block (f Cholesky factors of π × π
/// instead of one of (l f π)², 3360² for the §3.9 turbine).
#[derive(Clone, Debug)]
pub(crate) enum Target {
    /// G_0 … G_{f−1} (π × π each) and l.
    Blocks { g: Vec<Mat<f64>>, outputs: usize },
    /// The explicit M of Theorem 3.1 (l f π × q).
    Dense(Mat<f64>),
}

impl Target {
    /// The number of columns of Θ (l f π) or M (q).
    pub(crate) fn ncols(&self) -> usize {
        match self {
            Target::Blocks { g, outputs } => g.len() * outputs * g.first().map_or(0, |b| b.ncols()),
            Target::Dense(m) => m.ncols(),
        }
    }

    /// Θ or M as a dense matrix, rows (k, j, o) = k·f·l + j·l + o (for tests).
    #[cfg(test)]
    pub(crate) fn dense(&self) -> Mat<f64> {
        match self {
            Target::Dense(m) => m.clone(),
            Target::Blocks { g, outputs } => {
                let (f, l, pi) = (g.len(), *outputs, g[0].nrows());
                Mat::from_fn(l * f * pi, l * f * pi, |row, col| {
                    let (k, j, o) = (row / (f * l), (row % (f * l)) / l, row % l);
                    let (k2, j2, o2) = (col / (f * l), (col % (f * l)) / l, col % l);
                    if j == j2 && o == o2 {
                        g[j][(k, k2)]
                    } else {
                        0.0
                    }
                })
            }
        }
    }
}

/// Θ = M Mᵀ of Theorem 3.2 for the template windows starting at `templates`:
/// block (k, k'), row block j = 0..f-1: Π_{t=0}^{j} (µ_{k+p+t}ᵀ µ_{k'+p+t}) · I_l.
pub(crate) fn theta_kernel(data: &Dataset, backend: &dyn KernelBackend, templates: &[usize], p: usize, f: usize) -> Result<Target> {
    let starts: Vec<usize> = templates.iter().map(|&k| k + p).collect();
    // The products run over the scheduling only: the kernel data need no signals.
    let g = backend.scheduling_products(&KernelData::new(data), &starts, f)?;
    Ok(Target::Blocks { g, outputs: data.outputs() })
}

/// Θ for a constant A: row block j of the observability is C(µ_{k+p+j}) A^j
/// = (µ_{k+p+j}ᵀ ⊗ I_l)[C_i A^j]_i, so block (k, k'), row block j, is
/// (µ_{k+p+j}ᵀ µ_{k'+p+j}) · I_l: one factor instead of j + 1. Computed
/// here on the CPU (π² m-term dot products per row block).
pub(crate) fn theta_constant_a(data: &Dataset, templates: &[usize], p: usize, f: usize) -> Target {
    let m = data.scheduling();
    let mu = data.mu();
    let g = (0..f)
        .map(|j| {
            Mat::from_fn(templates.len(), templates.len(), |k, k2| {
                let (a, b) = (templates[k], templates[k2]);
                (0..m).map(|i| mu[(i, a + p + j)] * mu[(i, b + p + j)]).sum()
            })
        })
        .collect();
    Target::Blocks { g, outputs: data.outputs() }
}

/// The explicit M of Theorem 3.1 / eq. (3.14): row block j of phase k is
/// (µ_{k+p} ⊗ … ⊗ µ_{k+p+j})ᵀ ⊗ I_l; q = l Σ_{j=1}^{f} m^j columns. With a
/// constant A, row block j is µ_{k+p+j}ᵀ ⊗ I_l (q = l f m).
pub(crate) fn explicit_m(data: &Dataset, templates: &[usize], p: usize, f: usize, constant_a: bool) -> Result<Target> {
    let (l, m) = (data.outputs(), data.scheduling());
    if constant_a {
        let pi = templates.len();
        let mut out = Mat::zeros(l * f * pi, l * f * m);
        for (k, &a) in templates.iter().enumerate() {
            for j in 0..f {
                for i in 0..m {
                    for o in 0..l {
                        out[(k * f * l + j * l + o, j * m * l + i * l + o)] = data.mu()[(i, a + p + j)];
                    }
                }
            }
        }
        return Ok(Target::Dense(out));
    }
    let mut q = 0usize;
    let mut offsets = Vec::with_capacity(f);
    let mut width = 1usize;
    for _ in 0..f {
        width = width.saturating_mul(m);
        offsets.push(q);
        q = q.saturating_add(width.saturating_mul(l));
    }
    if q > EXPLICIT_M_MAX_COLUMNS {
        return Err(Error::param("cca",
            format!(
                "the explicit M of Theorem 3.1 would have q = {q} columns (limit {EXPLICIT_M_MAX_COLUMNS}); use `cca = kernel` (Theorem 3.2)"
            ),
        ));
    }
    let pi = templates.len();
    let mut out = Mat::zeros(l * f * pi, q);
    for (k, &a) in templates.iter().enumerate() {
        let mut kron = vec![1.0];
        for j in 0..f {
            let mu_t: Vec<f64> = (0..m).map(|i| data.mu()[(i, a + p + j)]).collect();
            kron = kron.iter().flat_map(|&x| mu_t.iter().map(move |&y| x * y)).collect();
            for (c, &v) in kron.iter().enumerate() {
                for o in 0..l {
                    out[(k * f * l + j * l + o, offsets[j] + c * l + o)] = v;
                }
            }
        }
    }
    Ok(Target::Dense(out))
}
