//! The intersection's other side: Θ = M Mᵀ of Theorem 3.2 (general and
//! constant A) and the explicit M of Theorem 3.1 / eq. (3.14).

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{KernelBackend, KernelData};
use faer::Mat;

/// Largest q = l Σ_j m^j for which the explicit M of Theorem 3.1 is built.
pub const EXPLICIT_M_MAX_COLUMNS: usize = 20_000;

/// Θ = M Mᵀ of Theorem 3.2 for the template windows starting at `templates`:
/// block (k, k'), row block j = 0..f-1: Π_{t=0}^{j} (µ_{k+p+t}ᵀ µ_{k'+p+t}) · I_l.
pub(crate) fn theta_kernel(data: &Dataset, backend: &dyn KernelBackend, templates: &[usize], p: usize, f: usize) -> Result<Mat<f64>> {
    let l = data.outputs();
    let pi = templates.len();
    let starts: Vec<usize> = templates.iter().map(|&k| k + p).collect();
    // The products run over the scheduling only: the kernel data need no signals.
    let products = backend.scheduling_products(&KernelData::new(data), &starts, f)?;
    let size = l * f * pi;
    let mut theta = Mat::zeros(size, size);
    for (j, prod) in products.iter().enumerate() {
        for k in 0..pi {
            for k2 in 0..pi {
                for o in 0..l {
                    theta[(k * f * l + j * l + o, k2 * f * l + j * l + o)] = prod[(k, k2)];
                }
            }
        }
    }
    Ok(theta)
}

/// Θ for a constant A: row block j of the observability is C(µ_{k+p+j}) A^j
/// = (µ_{k+p+j}ᵀ ⊗ I_l)[C_i A^j]_i, so block (k, k'), row block j, is
/// (µ_{k+p+j}ᵀ µ_{k'+p+j}) · I_l: one factor instead of j + 1. Computed
/// here on the CPU (l f π entries per row, one m-term dot product each).
pub(crate) fn theta_constant_a(data: &Dataset, templates: &[usize], p: usize, f: usize) -> Mat<f64> {
    let (l, m) = (data.outputs(), data.scheduling());
    let pi = templates.len();
    let mu = data.mu();
    let size = l * f * pi;
    let mut theta = Mat::zeros(size, size);
    for j in 0..f {
        for (k, &a) in templates.iter().enumerate() {
            for (k2, &b) in templates.iter().enumerate() {
                let dot: f64 = (0..m).map(|i| mu[(i, a + p + j)] * mu[(i, b + p + j)]).sum();
                for o in 0..l {
                    theta[(k * f * l + j * l + o, k2 * f * l + j * l + o)] = dot;
                }
            }
        }
    }
    theta
}

/// The explicit M of Theorem 3.1 / eq. (3.14): row block j of phase k is
/// (µ_{k+p} ⊗ … ⊗ µ_{k+p+j})ᵀ ⊗ I_l; q = l Σ_{j=1}^{f} m^j columns. With a
/// constant A, row block j is µ_{k+p+j}ᵀ ⊗ I_l (q = l f m).
pub(crate) fn explicit_m(data: &Dataset, templates: &[usize], p: usize, f: usize, constant_a: bool) -> Result<Mat<f64>> {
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
        return Ok(out);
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
    Ok(out)
}
