//! The thesis's Gram algebra behind one trait. Every kernel of Theorem 4.1
//! (eq. 4.15), Theorem 4.2 (eq. 4.16) and appendix C (eq. C.1–C.4) is an
//! instance of one entry formula, described by a [`KernelSpec`]:
//!
//! ```text
//! G[a,b] = Σ_{j=0}^{w-1} ( P_u(j) · u_{a+j}ᵀ u_{b+s+j} + P_y(j) · y_{a+j}ᵀ y_{b+s+j} )
//!        + [feed-through]  (M_w)^{D varying} · u_{a+w}ᵀ u_{b+s+w}
//! P_part(j) = Π_{v = j + c_part}^{w-1} M_v · (M_w if C varies),   M_v = mu_{a+v}ᵀ mu_{b+s+v}
//! ```
//!
//! with window w, column shift s, and c_part = 1 when that part's input
//! matrix (B for u, K for y) is constant (the factor at the signal's own time
//! is dropped, eq. C.1–C.2). The inner products of Kronecker products are
//! products of inner products (Lemma 4.4), so an entry costs O(w (m + r + l))
//! with a running product and no shifted Gram matrix is ever stored.
//!
//! The primal form's explicit regressors are described here too
//! ([`PrimalLayout`]: one row table that both backends evaluate), with their
//! Gram matrix Φ Φᵀ summed over blocks of samples
//! ([`KernelBackend::primal_gram`]).
//!
//! This module owns the kernel definitions and the CPU f64 reference
//! backend; it knows nothing about solving or realising.

mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;
mod primal;
mod reduced;
mod segmented;

pub use cpu::CpuBackend;
pub use primal::{block_columns, gram_groups, gram_scratch_bytes, primal_gram_cpu, primal_rows, Block, PrimalLayout, PrimalSpec};
pub use reduced::{Reduction, FIND_BLOCK};
pub use segmented::Segmented;

use crate::choice::named_choices;
use crate::data::Dataset;
use crate::error::{Error, Result};
use faer::{Mat, MatRef};
use std::ops::Range;

/// Which kernel backend to use (`--backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendChoice {
    /// The GPU for a real (non-software) adapter and a kernel of at least
    /// `gpu::AUTO_GPU_MIN_SIZE` columns, the CPU otherwise.
    Auto,
    /// The CPU f64 reference backend.
    Cpu,
    /// The GPU (f64 where available); an error if there is no adapter.
    Gpu,
}

named_choices!(BackendChoice, "backend", { Auto => "auto", Cpu => "cpu", Gpu => "gpu" });

/// A chosen backend and why it was chosen.
pub struct SelectedBackend {
    /// The backend.
    pub backend: Box<dyn KernelBackend>,
    /// One line for the user: the choice, adapter and precision, and the reason.
    pub reason: String,
}

#[cfg(feature = "gpu")]
pub use gpu::{select_backend, select_backend_for};

/// Picks the kernel backend for a kernel of `kernel_size` columns: without
/// the `gpu` feature, the CPU (and an error for `gpu`).
#[cfg(not(feature = "gpu"))]
pub fn select_backend(choice: BackendChoice, _kernel_size: usize) -> Result<SelectedBackend> {
    match choice {
        BackendChoice::Gpu => Err(Error::GpuUnavailable("this build of lpvsid has no `gpu` feature".into())),
        _ => Ok(SelectedBackend { backend: Box::new(CpuBackend), reason: "cpu-f64 (the only backend of this build)".into() }),
    }
}

/// Picks the kernel backend for work estimated at `estimated_seconds` on
/// the CPU: without the `gpu` feature, the CPU (and an error for `gpu`).
#[cfg(not(feature = "gpu"))]
pub fn select_backend_for(choice: BackendChoice, _estimated_seconds: f64) -> Result<SelectedBackend> {
    select_backend(choice, 0)
}

/// The feed-through term of a regression kernel (eq. C.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeedThrough {
    /// No D is estimated.
    None,
    /// Constant D: u_{a+w}ᵀ u_{b+s+w}.
    Constant,
    /// Parameter-varying D: (mu_{a+w}ᵀ mu_{b+s+w}) (u_{a+w}ᵀ u_{b+s+w}).
    Varying,
}

/// Which kernel: see the module documentation for the entry formula.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KernelSpec {
    /// Window w (number of past samples in the regressor).
    pub window: usize,
    /// Column time shift s (b is read at b + s).
    pub col_shift: usize,
    /// The u part drops the factor at its own time (constant B̃).
    pub const_u: bool,
    /// The y part drops the factor at its own time (constant K).
    pub const_y: bool,
    /// Multiply by M_w (parameter-varying C, eq. C.3).
    pub c_factor: bool,
    /// The feed-through term.
    pub feedthrough: FeedThrough,
    /// Kernel size Ñ: rows a and columns b range over 0..Ñ.
    pub size: usize,
}

impl KernelSpec {
    /// Samples an entry reads past a (resp. b + s): w, or w + 1 with a term at time w.
    fn span(&self) -> usize {
        self.window + usize::from(self.c_factor || self.feedthrough != FeedThrough::None)
    }

    /// Whether G is symmetric (no column shift).
    pub fn is_symmetric(&self) -> bool {
        self.col_shift == 0
    }

    /// The symmetric kernel of a window-`window` regression whose
    /// scheduling multiplies every input and output term, with a constant
    /// feed-through and no factor M_w: the predictor regression of the
    /// default LPV structure (B̃ and K parameter-varying, C and D constant)
    /// over `size` columns.
    pub fn varying(window: usize, size: usize) -> Self {
        KernelSpec { window, col_shift: 0, const_u: false, const_y: false, c_factor: false, feedthrough: FeedThrough::Constant, size }
    }
}

/// Signals laid out for kernel evaluation: each sample's channels
/// contiguous (u: r per sample, y: l per sample, mu: m per sample).
#[derive(Clone, Debug)]
pub struct KernelData {
    pub(crate) u: Vec<f64>,
    pub(crate) y: Vec<f64>,
    pub(crate) mu: Vec<f64>,
    pub(crate) r: usize,
    pub(crate) l: usize,
    pub(crate) m: usize,
    pub(crate) n: usize,
}

fn sample_major(m: MatRef<'_, f64>) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.nrows() * m.ncols());
    for k in 0..m.ncols() {
        for i in 0..m.nrows() {
            v.push(m[(i, k)]);
        }
    }
    v
}

impl KernelData {
    /// Copies a data set into kernel layout. Without scheduling, mu ≡ 1
    /// (m = 1): the LTI case.
    pub fn new(data: &Dataset) -> Self {
        let n = data.samples();
        let (mu, m) = if data.scheduling() == 0 { (vec![1.0; n], 1) } else { (sample_major(data.mu()), data.scheduling()) };
        KernelData { u: sample_major(data.u()), y: sample_major(data.y()), mu, r: data.inputs(), l: data.outputs(), m, n }
    }

    /// Number of samples.
    pub fn samples(&self) -> usize {
        self.n
    }

    /// Checks that every entry of `spec` reads inside the data.
    pub(crate) fn check(&self, spec: &KernelSpec) -> Result<()> {
        let last = spec.size + spec.col_shift + spec.span() - 1;
        if spec.size == 0 || last > self.n {
            return Err(Error::dims(
                "kernel",
                format!("Ñ + shift + window ≤ N = {}", self.n),
                format!("{} + {} + {}", spec.size, spec.col_shift, spec.span()),
            ));
        }
        Ok(())
    }

    #[inline]
    fn dot(v: &[f64], dim: usize, a: usize, b: usize) -> f64 {
        let (x, y) = (&v[a * dim..a * dim + dim], &v[b * dim..b * dim + dim]);
        x.iter().zip(y).map(|(p, q)| p * q).sum()
    }

    /// One kernel entry G[a, b] by the running product (see the module docs).
    #[inline]
    pub fn entry(&self, spec: &KernelSpec, a: usize, b: usize) -> f64 {
        let b = b + spec.col_shift;
        let w = spec.window;
        let mut run = if spec.c_factor { Self::dot(&self.mu, self.m, a + w, b + w) } else { 1.0 };
        let mut acc = match spec.feedthrough {
            FeedThrough::None => 0.0,
            FeedThrough::Constant => Self::dot(&self.u, self.r, a + w, b + w),
            FeedThrough::Varying => Self::dot(&self.u, self.r, a + w, b + w) * Self::dot(&self.mu, self.m, a + w, b + w),
        };
        for j in (0..w).rev() {
            let uu = Self::dot(&self.u, self.r, a + j, b + j);
            let yy = Self::dot(&self.y, self.l, a + j, b + j);
            let incl = run * Self::dot(&self.mu, self.m, a + j, b + j);
            acc += if spec.const_u { run } else { incl } * uu + if spec.const_y { run } else { incl } * yy;
            run = incl;
        }
        acc
    }
}

/// Checks a requested row or column range against the kernel size.
pub(crate) fn check_range(what: &str, r: &Range<usize>, size: usize) -> Result<()> {
    if r.start > r.end || r.end > size {
        return Err(Error::dims(format!("kernel {what}"), format!("a range inside 0..{size}"), format!("{}..{}", r.start, r.end)));
    }
    Ok(())
}

/// Checks a list of requested kernel rows against the kernel size.
pub(crate) fn check_rows(rows: &[usize], size: usize) -> Result<()> {
    match rows.iter().find(|&&a| a >= size) {
        Some(&bad) => Err(Error::dims("kernel row", format!("< {size}"), bad)),
        None => Ok(()),
    }
}

/// A way to evaluate kernel matrices and kernel products. The algorithms ask
/// only this trait for O(Ñ²) work, so a GPU backend can replace the CPU one
/// without touching them.
pub trait KernelBackend: Send + Sync {
    /// A short name for reports, e.g. "cpu-f64".
    fn name(&self) -> String;

    /// The rectangle G[rows, cols] of the kernel `spec`.
    fn gram(&self, data: &KernelData, spec: &KernelSpec, rows: Range<usize>, cols: Range<usize>) -> Result<Mat<f64>>;

    /// Selected rows of G: `G[rows[i], cols]` in row i (row selection and
    /// low-rank methods).
    fn gram_rows(&self, data: &KernelData, spec: &KernelSpec, rows: &[usize], cols: Range<usize>) -> Result<Mat<f64>>;

    /// out = alpha · G for the whole kernel (alpha: k × Ñ) without storing G
    /// (Γ·K·Z0 of eq. 4.15).
    fn apply(&self, data: &KernelData, spec: &KernelSpec, alpha: MatRef<'_, f64>) -> Result<Mat<f64>>;

    /// The whole Ñ×Ñ kernel.
    fn full(&self, data: &KernelData, spec: &KernelSpec) -> Result<Mat<f64>> {
        self.gram(data, spec, 0..spec.size, 0..spec.size)
    }

    /// Running Hadamard products of shifted scheduling Gram matrices, the
    /// entries of the periodic CCA kernel Θ (Theorem 3.2):
    /// `out[j][(a, b)] = Π_{i=0}^{j} µ_{starts[a]+i}ᵀ µ_{starts[b]+i}` for
    /// j < depth. The CPU f64 reference unless a backend overrides it.
    fn scheduling_products(&self, data: &KernelData, starts: &[usize], depth: usize) -> Result<Vec<Mat<f64>>> {
        scheduling_products_cpu(data, starts, depth)
    }

    /// The Gram matrix Φ Φᵀ of the primal regressor `layout` (targets
    /// included, so it holds Φ Φᵀ, Φ Yᵀ and Y Yᵀ) summed over the sample
    /// columns `cols`: (q + l) × (q + l), O((q + l)²·|cols|) flops, and the
    /// regressor is never stored. The CPU f64 reference
    /// ([`primal_gram_cpu`]) unless a backend overrides it.
    fn primal_gram(&self, data: &KernelData, layout: &PrimalLayout, cols: Range<usize>) -> Result<Mat<f64>> {
        primal_gram_cpu(data, layout, cols)
    }

    /// The Gram matrix of the reduced regressor [Φ_r; Y] of `reduction`
    /// (see [`Reduction`]) over the sample columns `cols`. By default the
    /// full Gram of [`Self::primal_gram`] projected (Tᵀ G T); the CPU
    /// backend builds Φ_r's columns directly (q_r²·|cols| flops).
    fn primal_gram_reduced(&self, data: &KernelData, layout: &PrimalLayout, reduction: &Reduction, cols: Range<usize>) -> Result<Mat<f64>> {
        Ok(reduction.project(self.primal_gram(data, layout, cols)?.as_ref()))
    }
}

/// Checks that every sample [`KernelBackend::scheduling_products`] reads
/// lies inside the data.
pub(crate) fn check_products(data: &KernelData, starts: &[usize], depth: usize) -> Result<()> {
    match starts.iter().find(|&&s| s + depth > data.n) {
        Some(&bad) => Err(Error::dims("scheduling products", format!("start + depth ≤ N = {}", data.n), format!("{bad} + {depth}"))),
        None => Ok(()),
    }
}

/// The f64 reference of [`KernelBackend::scheduling_products`].
pub fn scheduling_products_cpu(data: &KernelData, starts: &[usize], depth: usize) -> Result<Vec<Mat<f64>>> {
    check_products(data, starts, depth)?;
    let k = starts.len();
    let mut out: Vec<Mat<f64>> = Vec::with_capacity(depth);
    for j in 0..depth {
        let step = Mat::from_fn(k, k, |a, b| KernelData::dot(&data.mu, data.m, starts[a] + j, starts[b] + j));
        let next = match out.last() {
            Some(prev) => Mat::from_fn(k, k, |a, b| prev[(a, b)] * step[(a, b)]),
            None => step,
        };
        out.push(next);
    }
    Ok(out)
}
