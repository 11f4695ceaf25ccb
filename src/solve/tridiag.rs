//! Tikhonov + GCV without eigenvectors: one Householder tridiagonalisation
//! G = Q T Qᵀ (4/3 Ñ³ flops, against ≈ 4Ñ³ and more for a full
//! eigendecomposition with vectors), Ỹ = Qᵀ Yᵀ, and then for every λ
//!
//! ```text
//! GCV(λ) = λ² ‖(T + λI)⁻¹ Ỹ‖²  /  (λ · tr (T + λI)⁻¹)²
//! ```
//!
//! in O(Ñ·l) by a tridiagonal solve and the diagonal of the inverse of a
//! tridiagonal matrix (forward and backward pivots). The same function as the
//! spectral formula (Q is orthogonal), so the same λ; α = (Q (T + λI)⁻¹ Ỹ)ᵀ
//! needs no Cholesky of G + λI afterwards.

use super::{SolveReport, Solution, GCV_GRID_POINTS};
use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::evd::tridiag;
use faer::linalg::householder;
use faer::{Conj, Mat, MatRef};

struct Tridiagonal {
    diag: Vec<f64>,
    off: Vec<f64>,
}

impl Tridiagonal {
    /// Solves (T + λI) W = B (Ñ × l) by the LDLᵀ recursion (T + λI is SPD
    /// for λ > 0, T being similar to a PSD kernel). Returns W and the
    /// diagonal of (T + λI)⁻¹ summed (its trace).
    fn solve_and_trace(&self, lambda: f64, b: MatRef<'_, f64>) -> (Mat<f64>, f64) {
        let n = self.diag.len();
        let a = |i: usize| self.diag[i] + lambda;
        // Forward pivots δ⁺ and backward pivots δ⁻.
        let mut fwd = vec![0.0; n];
        let mut bwd = vec![0.0; n];
        fwd[0] = a(0);
        for i in 1..n {
            fwd[i] = a(i) - self.off[i - 1] * self.off[i - 1] / fwd[i - 1];
        }
        bwd[n - 1] = a(n - 1);
        for i in (0..n - 1).rev() {
            bwd[i] = a(i) - self.off[i] * self.off[i] / bwd[i + 1];
        }
        // (T⁻¹)_ii = 1 / (δ⁺_i + δ⁻_i − a_i).
        let trace: f64 = (0..n).map(|i| 1.0 / (fwd[i] + bwd[i] - a(i))).sum();
        // Forward elimination and back substitution with the forward pivots.
        let mut w = b.to_owned();
        for c in 0..w.ncols() {
            for i in 1..n {
                let m = self.off[i - 1] / fwd[i - 1];
                w[(i, c)] -= m * w[(i - 1, c)];
            }
            w[(n - 1, c)] /= fwd[n - 1];
            for i in (0..n - 1).rev() {
                w[(i, c)] = (w[(i, c)] - self.off[i] * w[(i + 1, c)]) / fwd[i];
            }
        }
        (w, trace)
    }

    fn gcv(&self, lambda: f64, yt: MatRef<'_, f64>) -> f64 {
        let (w, trace) = self.solve_and_trace(lambda, yt);
        let num = lambda * lambda * w.squared_norm_l2();
        let den = lambda * trace;
        num / (den * den)
    }

    /// An upper bound of the largest eigenvalue (Gershgorin).
    fn max_eigenvalue_bound(&self) -> f64 {
        let n = self.diag.len();
        (0..n)
            .map(|i| self.diag[i] + if i > 0 { self.off[i - 1].abs() } else { 0.0 } + if i + 1 < n { self.off[i].abs() } else { 0.0 })
            .fold(0.0, f64::max)
    }

    /// Number of eigenvalues below x (Sturm count: negative pivots of the
    /// LDLᵀ factorisation of T − xI).
    fn count_below(&self, x: f64) -> usize {
        let mut count = 0;
        let mut d = 1.0;
        for i in 0..self.diag.len() {
            let b2 = if i > 0 { self.off[i - 1] * self.off[i - 1] } else { 0.0 };
            d = self.diag[i] - x - if i > 0 { b2 / d } else { 0.0 };
            if d == 0.0 {
                d = -f64::EPSILON * (self.diag[i].abs() + x.abs()).max(f64::MIN_POSITIVE);
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    }

    /// The largest eigenvalue by bisection on the Sturm count, to rounding
    /// level: the λ grid then matches the eigendecomposition route's.
    fn max_eigenvalue(&self) -> f64 {
        let n = self.diag.len();
        let (mut lo, mut hi) = (self.diag.iter().copied().fold(f64::MIN, f64::max).min(self.max_eigenvalue_bound()), self.max_eigenvalue_bound());
        lo = lo.min(hi);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if self.count_below(mid) == n {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    }
}

/// Tikhonov regularisation with λ chosen by GCV through a tridiagonalisation
/// (see the module docs). Same grid and refinement as the spectral route:
/// 81 logarithmic points from 1e-12·Λ_max to 10·Λ_max (Λ_max by Sturm
/// bisection on T), then golden-section search in log λ.
pub fn tikhonov_gcv_tridiagonal(g: MatRef<'_, f64>, y: MatRef<'_, f64>) -> Result<Solution> {
    let n = g.nrows();
    if g.ncols() != n || y.ncols() != n {
        return Err(Error::dims("dual solve", format!("G {n}×{n}, Y with {n} columns"), format!("G {}×{}, Y {}×{}", g.nrows(), g.ncols(), y.nrows(), y.ncols())));
    }
    let l = y.nrows();
    let par = faer::get_global_parallelism();
    let mut a = g.to_owned();
    let bs = faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n, n).max(1);
    let mut hh = Mat::<f64>::zeros(bs, n.saturating_sub(1));
    let req = StackReq::any_of(&[
        tridiag::tridiag_in_place_scratch::<f64>(n, par, Default::default()),
        householder::apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(n.saturating_sub(1), bs, l),
        householder::apply_block_householder_sequence_on_the_left_in_place_scratch::<f64>(n.saturating_sub(1), bs, l),
    ]);
    let mut buf = MemBuffer::new(req);
    let stack = MemStack::new(&mut buf);
    tridiag::tridiag_in_place(a.as_mut(), hh.as_mut(), par, stack, Default::default());
    let t = Tridiagonal { diag: (0..n).map(|i| a[(i, i)]).collect(), off: (0..n.saturating_sub(1)).map(|i| a[(i + 1, i)]).collect() };
    // Ỹ = Qᵀ Yᵀ: the reflectors act on rows 1..Ñ (row 0 is untouched).
    let mut yt = y.transpose().to_owned();
    if n > 1 {
        householder::apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj(
            a.as_ref().submatrix(1, 0, n - 1, n - 1),
            hh.as_ref(),
            Conj::No,
            yt.as_mut().subrows_mut(1, n - 1),
            par,
            MemStack::new(&mut buf),
        );
    }
    let lmax = t.max_eigenvalue();
    if !(lmax > 0.0) {
        return Err(Error::Numerical("GCV: the kernel is zero (no excitation in the data)".into()));
    }
    let (lo, hi) = ((lmax * 1e-12).log10(), (lmax * 10.0).log10());
    let pts = GCV_GRID_POINTS;
    let grid: Vec<f64> = (0..pts).map(|i| lo + (hi - lo) * i as f64 / (pts - 1) as f64).collect();
    let f = |x: f64| t.gcv(10f64.powf(x), yt.as_ref());
    let curve: Vec<(f64, f64)> = grid.iter().map(|&x| (10f64.powf(x), f(x))).collect();
    let best = (0..pts).min_by(|&i, &j| curve[i].1.total_cmp(&curve[j].1)).expect("a non-empty grid");
    let lambda = super::gcv::golden_refine(&f, grid[best.saturating_sub(1)], grid[(best + 1).min(pts - 1)], curve[best]);
    let (w, _) = t.solve_and_trace(lambda, yt.as_ref());
    // αᵀ = Q W.
    let mut alpha_t = w;
    if n > 1 {
        householder::apply_block_householder_sequence_on_the_left_in_place_with_conj(
            a.as_ref().submatrix(1, 0, n - 1, n - 1),
            hh.as_ref(),
            Conj::No,
            alpha_t.as_mut().subrows_mut(1, n - 1),
            par,
            MemStack::new(&mut buf),
        );
    }
    let report = SolveReport { regularisation: "tikhonov:gcv".into(), lambda: Some(lambda), rank: None, gcv_curve: curve, selected_rows: None, low_rank: None };
    Ok(Solution { coefficients: alpha_t.transpose().to_owned(), report })
}
