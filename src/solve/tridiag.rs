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

use super::{Solution, SolveReport, GCV_GRID_POINTS};
use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::evd::tridiag;
use faer::linalg::householder;
use faer::{Conj, Mat, MatRef};

/// λ values whose tridiagonal solves run side by side ([`Tridiagonal::sums_and_trace_lanes`]).
const LANES: usize = 8;

/// What the GCV functions read of W = (T + λI)⁻¹ B: ‖W‖² and tr BᵀW.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sums {
    ww: f64,
    rw: f64,
}

impl Sums {
    /// W's sums, rows from the last to the first and columns in order
    /// within each (the order the back substitution produces them in).
    fn of(b: MatRef<'_, f64>, w: &Mat<f64>) -> Sums {
        let (mut ww, mut rw) = (0.0, 0.0);
        for i in (0..w.nrows()).rev() {
            for c in 0..w.ncols() {
                ww += w[(i, c)] * w[(i, c)];
                rw += b[(i, c)] * w[(i, c)];
            }
        }
        Sums { ww, rw }
    }
}

struct Tridiagonal {
    diag: Vec<f64>,
    off: Vec<f64>,
    /// [`Self::max_eigenvalue`], once found (the rank tolerance and the
    /// GCV grid both read it).
    lmax: std::cell::OnceCell<f64>,
}

impl Tridiagonal {
    /// Solves (T + λI) W = B (Ñ × l) by the LDLᵀ recursion (T + λI is SPD
    /// for λ > 0, T being similar to a PSD kernel). Returns W and the
    /// diagonal of (T + λI)⁻¹ summed (its trace).
    fn solve_and_trace(&self, lambda: f64, b: MatRef<'_, f64>) -> (Mat<f64>, f64) {
        let n = self.diag.len();
        let a = |i: usize| self.diag[i] + lambda;
        // Forward pivots δ⁺ and backward pivots δ⁻: two independent
        // recurrences, each bound by its division's latency, run in one
        // loop so that they overlap (each computed exactly as alone).
        let mut fwd = vec![0.0; n];
        let mut bwd = vec![0.0; n];
        fwd[0] = a(0);
        bwd[n - 1] = a(n - 1);
        for i in 1..n {
            fwd[i] = a(i) - self.off[i - 1] * self.off[i - 1] / fwd[i - 1];
            let j = n - 1 - i;
            bwd[j] = a(j) - self.off[j] * self.off[j] / bwd[j + 1];
        }
        // (T⁻¹)_ii = 1 / (δ⁺_i + δ⁻_i − a_i).
        let trace: f64 = (0..n).map(|i| 1.0 / (fwd[i] + bwd[i] - a(i))).sum();
        let inv: Vec<f64> = fwd.iter().map(|f| 1.0 / f).collect();
        // Forward elimination and back substitution with the forward pivots'
        // reciprocals, every column at each step (the columns' recurrences
        // overlap; each column's arithmetic is that of solving it alone).
        let mut w = b.to_owned();
        let cols = w.ncols();
        for i in 1..n {
            let m = self.off[i - 1] * inv[i - 1];
            for c in 0..cols {
                w[(i, c)] -= m * w[(i - 1, c)];
            }
        }
        for c in 0..cols {
            w[(n - 1, c)] *= inv[n - 1];
        }
        for i in (0..n - 1).rev() {
            for c in 0..cols {
                w[(i, c)] = (w[(i, c)] - self.off[i] * w[(i + 1, c)]) * inv[i];
            }
        }
        (w, trace)
    }

    /// [`Self::solve_and_trace`] for several λ at once, in lanes of
    /// [`LANES`], without W itself: the recurrences of different λ are
    /// independent, so their divisions overlap instead of each waiting on
    /// the last. Every lane performs exactly the operations of
    /// `solve_and_trace` alone, in the same order, and sums W's
    /// [`Sums`] in the order [`Sums::of`] does, so its sums and trace are
    /// bit for bit those of one λ at a time.
    fn sums_and_trace_lanes(&self, lambdas: &[f64], b: MatRef<'_, f64>) -> Vec<(Sums, f64)> {
        let mut out = Vec::with_capacity(lambdas.len());
        for group in lambdas.chunks(LANES) {
            out.extend(self.sums_and_trace_group(group, b));
        }
        out
    }

    fn sums_and_trace_group(&self, group: &[f64], b: MatRef<'_, f64>) -> Vec<(Sums, f64)> {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F (checked just above), the
                // one requirement of calling a function compiled for it.
                return unsafe { self.sums_and_trace_group_avx512(group, b) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: as above, for AVX2.
                return unsafe { self.sums_and_trace_group_avx2(group, b) };
            }
        }
        self.sums_and_trace_group_body(group, b)
    }

    /// [`Self::sums_and_trace_group_body`] in AVX-512 registers, one per
    /// set of lanes (written out: the compiler kept the body's sums in
    /// scalar registers). The same IEEE operations in the same order (no
    /// fused multiply-add), so the same bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn sums_and_trace_group_avx512(&self, group: &[f64], b: MatRef<'_, f64>) -> Vec<(Sums, f64)> {
        use std::arch::x86_64::*;
        const _: () = assert!(LANES == 8, "one AVX-512 register of f64 per lane set");
        let n = self.diag.len();
        let cols = b.ncols();
        let lam_a: [f64; LANES] = std::array::from_fn(|j| group[j.min(group.len() - 1)]);
        let lam = _mm512_loadu_pd(lam_a.as_ptr());
        let a = |i: usize| _mm512_add_pd(_mm512_set1_pd(self.diag[i]), lam);
        let mut fwd = vec![_mm512_setzero_pd(); n];
        let mut bwd = vec![_mm512_setzero_pd(); n];
        fwd[0] = a(0);
        bwd[n - 1] = a(n - 1);
        for i in 1..n {
            let o = self.off[i - 1];
            fwd[i] = _mm512_sub_pd(a(i), _mm512_div_pd(_mm512_set1_pd(o * o), fwd[i - 1]));
            let k = n - 1 - i;
            let o = self.off[k];
            bwd[k] = _mm512_sub_pd(a(k), _mm512_div_pd(_mm512_set1_pd(o * o), bwd[k + 1]));
        }
        let one = _mm512_set1_pd(1.0);
        let mut traces = _mm512_setzero_pd();
        for i in 0..n {
            traces = _mm512_add_pd(traces, _mm512_div_pd(one, _mm512_sub_pd(_mm512_add_pd(fwd[i], bwd[i]), a(i))));
        }
        for f in fwd.iter_mut() {
            *f = _mm512_div_pd(one, *f);
        }
        let inv = fwd;
        let mut w: Vec<__m512d> = (0..n * cols).map(|x| _mm512_set1_pd(b[(x / cols, x % cols)])).collect();
        for i in 1..n {
            let m = _mm512_mul_pd(_mm512_set1_pd(self.off[i - 1]), inv[i - 1]);
            for c in 0..cols {
                w[i * cols + c] = _mm512_sub_pd(w[i * cols + c], _mm512_mul_pd(m, w[(i - 1) * cols + c]));
            }
        }
        let (mut ww, mut rw) = (_mm512_setzero_pd(), _mm512_setzero_pd());
        for c in 0..cols {
            let cur = _mm512_mul_pd(w[(n - 1) * cols + c], inv[n - 1]);
            w[(n - 1) * cols + c] = cur;
            ww = _mm512_add_pd(ww, _mm512_mul_pd(cur, cur));
            rw = _mm512_add_pd(rw, _mm512_mul_pd(_mm512_set1_pd(b[(n - 1, c)]), cur));
        }
        for i in (0..n - 1).rev() {
            let o = _mm512_set1_pd(self.off[i]);
            for c in 0..cols {
                let cur = _mm512_mul_pd(_mm512_sub_pd(w[i * cols + c], _mm512_mul_pd(o, w[(i + 1) * cols + c])), inv[i]);
                w[i * cols + c] = cur;
                ww = _mm512_add_pd(ww, _mm512_mul_pd(cur, cur));
                rw = _mm512_add_pd(rw, _mm512_mul_pd(_mm512_set1_pd(b[(i, c)]), cur));
            }
        }
        let (mut wwa, mut rwa, mut ta) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        _mm512_storeu_pd(wwa.as_mut_ptr(), ww);
        _mm512_storeu_pd(rwa.as_mut_ptr(), rw);
        _mm512_storeu_pd(ta.as_mut_ptr(), traces);
        (0..group.len()).map(|j| (Sums { ww: wwa[j], rw: rwa[j] }, ta[j])).collect()
    }

    /// The same for AVX2 (four f64 a register).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn sums_and_trace_group_avx2(&self, group: &[f64], b: MatRef<'_, f64>) -> Vec<(Sums, f64)> {
        self.sums_and_trace_group_body(group, b)
    }

    #[inline(always)]
    fn sums_and_trace_group_body(&self, group: &[f64], b: MatRef<'_, f64>) -> Vec<(Sums, f64)> {
        let n = self.diag.len();
        let cols = b.ncols();
        // Unused lanes repeat the last λ (their results are dropped).
        let lam: [f64; LANES] = std::array::from_fn(|j| group[j.min(group.len() - 1)]);
        let a = |i: usize| -> [f64; LANES] { std::array::from_fn(|j| self.diag[i] + lam[j]) };
        let mut fwd = vec![[0.0; LANES]; n];
        let mut bwd = vec![[0.0; LANES]; n];
        fwd[0] = a(0);
        bwd[n - 1] = a(n - 1);
        for i in 1..n {
            let (ai, o) = (a(i), self.off[i - 1]);
            let prev = fwd[i - 1];
            fwd[i] = std::array::from_fn(|j| ai[j] - o * o / prev[j]);
            let k = n - 1 - i;
            let (ak, o) = (a(k), self.off[k]);
            let next = bwd[k + 1];
            bwd[k] = std::array::from_fn(|j| ak[j] - o * o / next[j]);
        }
        let mut traces = [0.0; LANES];
        for i in 0..n {
            for j in 0..LANES {
                traces[j] += 1.0 / (fwd[i][j] + bwd[i][j] - (self.diag[i] + lam[j]));
            }
        }
        // fwd now holds the pivots' reciprocals.
        for f in fwd.iter_mut() {
            *f = std::array::from_fn(|j| 1.0 / f[j]);
        }
        let inv = fwd;
        // W in lanes: w[i·cols + c][j] is W_j's entry (i, c).
        let mut w: Vec<[f64; LANES]> = (0..n * cols).map(|x| [b[(x / cols, x % cols)]; LANES]).collect();
        for i in 1..n {
            let f = inv[i - 1];
            let m: [f64; LANES] = std::array::from_fn(|j| self.off[i - 1] * f[j]);
            for c in 0..cols {
                let prev = w[(i - 1) * cols + c];
                let cur = &mut w[i * cols + c];
                for j in 0..LANES {
                    cur[j] -= m[j] * prev[j];
                }
            }
        }
        let (mut ww, mut rw) = ([0.0; LANES], [0.0; LANES]);
        for c in 0..cols {
            let cur = &mut w[(n - 1) * cols + c];
            let bc = b[(n - 1, c)];
            for j in 0..LANES {
                cur[j] *= inv[n - 1][j];
                ww[j] += cur[j] * cur[j];
                rw[j] += bc * cur[j];
            }
        }
        for i in (0..n - 1).rev() {
            let o = self.off[i];
            for c in 0..cols {
                let next = w[(i + 1) * cols + c];
                let bc = b[(i, c)];
                let cur = &mut w[i * cols + c];
                for j in 0..LANES {
                    cur[j] = (cur[j] - o * next[j]) * inv[i][j];
                    ww[j] += cur[j] * cur[j];
                    rw[j] += bc * cur[j];
                }
            }
        }
        (0..group.len()).map(|j| (Sums { ww: ww[j], rw: rw[j] }, traces[j])).collect()
    }

    /// The dual GCV function at λ from (T + λI)⁻¹Ỹ's sums and tr (T + λI)⁻¹.
    fn gcv_of(lambda: f64, w: Sums, trace: f64) -> f64 {
        let num = lambda * lambda * w.ww;
        let den = lambda * trace;
        num / (den * den)
    }

    /// The largest magnitude among the eigenvalues below `tol` (a
    /// rank-deficient Gram's null directions, at rounding level in T, of
    /// either sign), by bisection on Sturm counts; 0 where there are none.
    fn null_magnitude(&self, tol: f64) -> f64 {
        let k = self.count_below(tol);
        if k == 0 {
            return 0.0;
        }
        let floor = (0..self.diag.len()).map(|i| self.gershgorin(i).0).fold(f64::MAX, f64::min).min(-tol);
        // The smallest x with at least `count` eigenvalues below it.
        let point = |count: usize| {
            let (mut lo, mut hi) = (floor, tol);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                if self.count_below(mid) >= count {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            hi
        };
        point(k).abs().max(point(1).abs())
    }

    /// An upper bound of the largest eigenvalue (Gershgorin).
    fn max_eigenvalue_bound(&self) -> f64 {
        (0..self.diag.len()).map(|i| self.gershgorin(i).1).fold(0.0, f64::max)
    }

    /// Row i's Gershgorin interval: diag ∓ |off left| ∓ |off right|.
    fn gershgorin(&self, i: usize) -> (f64, f64) {
        let left = if i > 0 { self.off[i - 1].abs() } else { 0.0 };
        let right = if i + 1 < self.diag.len() { self.off[i].abs() } else { 0.0 };
        (self.diag[i] - left - right, self.diag[i] + left + right)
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
    /// level: the λ grid then matches the eigendecomposition route's. Found
    /// once per matrix.
    fn max_eigenvalue(&self) -> f64 {
        *self.lmax.get_or_init(|| self.bisect_max_eigenvalue())
    }

    fn bisect_max_eigenvalue(&self) -> f64 {
        let n = self.diag.len();
        let (mut lo, mut hi) =
            (self.diag.iter().copied().fold(f64::MIN, f64::max).min(self.max_eigenvalue_bound()), self.max_eigenvalue_bound());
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

/// G = Q T Qᵀ by Householder reflectors, kept to apply Q and Qᵀ to
/// right-hand sides: below [`super::DECOMPOSE_ALONE_BELOW`] rows by
/// [`super::reduce`]'s fused one-thread reduction (where this CPU runs its
/// vector kernel), above it by faer's `tridiag_in_place` on the global
/// parallelism.
struct Reduced {
    t: Tridiagonal,
    q: Basis,
}

/// Q of a [`Reduced`].
enum Basis {
    /// Reflectors one by one ([`super::reduce::Reflected`]).
    Reflected(super::reduce::Reflected),
    /// faer's blocked Householder sequence: the reduced matrix (reflectors
    /// below its subdiagonal) and the blocks' triangular factors.
    Blocked { a: Mat<f64>, hh: Mat<f64>, bs: usize },
}

impl Reduced {
    fn new(g: MatRef<'_, f64>) -> Self {
        let n = g.nrows();
        if let Some(kernel) = super::reduce::kernel().filter(|_| n < super::DECOMPOSE_ALONE_BELOW) {
            let mut r = super::reduce::Reflected::new(g, kernel);
            let t = Tridiagonal { diag: std::mem::take(&mut r.diag), off: std::mem::take(&mut r.off), lmax: Default::default() };
            return Reduced { t, q: Basis::Reflected(r) };
        }
        let par = super::decomposition_parallelism(n);
        let mut a = g.to_owned();
        let bs = faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n, n).max(1);
        let mut hh = Mat::<f64>::zeros(bs, n.saturating_sub(1));
        let mut buf = MemBuffer::new(tridiag::tridiag_in_place_scratch::<f64>(n, par, Default::default()));
        tridiag::tridiag_in_place(a.as_mut(), hh.as_mut(), par, MemStack::new(&mut buf), Default::default());
        let t = Tridiagonal {
            diag: (0..n).map(|i| a[(i, i)]).collect(),
            off: (0..n.saturating_sub(1)).map(|i| a[(i + 1, i)]).collect(),
            lmax: Default::default(),
        };
        Reduced { t, q: Basis::Blocked { a, hh, bs } }
    }

    /// m ← Qᵀ m (transpose) or Q m: the reflectors act on rows 1..n (row 0
    /// is untouched).
    fn apply(&self, mut m: faer::MatMut<'_, f64>, transpose: bool) {
        let (a, hh, bs) = match &self.q {
            Basis::Reflected(r) => return r.apply(m, transpose),
            Basis::Blocked { a, hh, bs } => (a, hh, *bs),
        };
        let n = a.nrows();
        if n <= 1 {
            return;
        }
        let par = super::decomposition_parallelism(n);
        let req = StackReq::any_of(&[
            householder::apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(n - 1, bs, m.ncols()),
            householder::apply_block_householder_sequence_on_the_left_in_place_scratch::<f64>(n - 1, bs, m.ncols()),
        ]);
        let mut buf = MemBuffer::new(req);
        let basis = a.as_ref().submatrix(1, 0, n - 1, n - 1);
        let rows = m.as_mut().subrows_mut(1, n - 1);
        type Apply = fn(MatRef<'_, f64>, MatRef<'_, f64>, Conj, faer::MatMut<'_, f64>, faer::Par, &mut MemStack);
        let apply: Apply = if transpose {
            householder::apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj::<f64>
        } else {
            householder::apply_block_householder_sequence_on_the_left_in_place_with_conj::<f64>
        };
        apply(basis, hh.as_ref(), Conj::No, rows, par, MemStack::new(&mut buf));
    }

    /// [`Self::choose_lambda`] for a GCV function given by `score(λ, W,
    /// tr (T + λI)⁻¹)` with W = (T + λI)⁻¹·`rhs`: the grid's solves in
    /// lanes, the search's one at a time, the same values either way.
    fn search(&self, rhs: MatRef<'_, f64>, score: &dyn Fn(f64, Sums, f64) -> f64) -> Result<(f64, Vec<(f64, f64)>)> {
        let gcv = |lambda: f64| {
            let (w, trace) = self.t.solve_and_trace(lambda, rhs);
            score(lambda, Sums::of(rhs, &w), trace)
        };
        let gcv_many = |lambdas: &[f64]| {
            let solved = self.t.sums_and_trace_lanes(lambdas, rhs);
            solved.iter().zip(lambdas).map(|((sums, trace), &lambda)| score(lambda, *sums, *trace)).collect()
        };
        self.choose_lambda(&gcv, &gcv_many)
    }

    /// The λ minimising `gcv` on the spectral route's grid (81 logarithmic
    /// points from 1e-12·Λ_max to 10·Λ_max, Λ_max by Sturm bisection), then
    /// multisection search in log λ; with the grid's curve.
    /// `gcv_many` gives the same values as `gcv` for several λ at once (the
    /// grid's, in lanes).
    fn choose_lambda(&self, gcv: &dyn Fn(f64) -> f64, gcv_many: &dyn Fn(&[f64]) -> Vec<f64>) -> Result<(f64, Vec<(f64, f64)>)> {
        let lmax = self.t.max_eigenvalue();
        if !(lmax > 0.0) {
            return Err(Error::Numerical("GCV: the kernel is zero (no excitation in the data)".into()));
        }
        let (lo, hi) = ((lmax * 1e-12).log10(), (lmax * 10.0).log10());
        let pts = GCV_GRID_POINTS;
        let grid: Vec<f64> = (0..pts).map(|i| lo + (hi - lo) * i as f64 / (pts - 1) as f64).collect();
        let f = |x: f64| gcv(10f64.powf(x));
        let f_many = |xs: &[f64]| gcv_many(&xs.iter().map(|&x| 10f64.powf(x)).collect::<Vec<_>>());
        let lambdas: Vec<f64> = grid.iter().map(|&x| 10f64.powf(x)).collect();
        let curve: Vec<(f64, f64)> = lambdas.iter().copied().zip(gcv_many(&lambdas)).collect();
        let best = (0..pts).min_by(|&i, &j| curve[i].1.total_cmp(&curve[j].1)).expect("a non-empty grid");
        let lambda = super::gcv::section_refine(&f, &f_many, grid[best.saturating_sub(1)], grid[(best + 1).min(pts - 1)], curve[best]);
        Ok((lambda, curve))
    }
}

/// Tikhonov regularisation with λ chosen by GCV through a tridiagonalisation
/// (see the module docs). Same grid and refinement as the spectral route:
/// 81 logarithmic points from 1e-12·Λ_max to 10·Λ_max (Λ_max by Sturm
/// bisection on T), then multisection search in log λ.
pub fn tikhonov_gcv_tridiagonal(g: MatRef<'_, f64>, y: MatRef<'_, f64>) -> Result<Solution> {
    super::square_system(g, y, "dual solve", "Y")?;
    let red = Reduced::new(g);
    // Ỹ = Qᵀ Yᵀ.
    let mut yt = y.transpose().to_owned();
    red.apply(yt.as_mut(), true);
    let (lambda, curve) = red.search(yt.as_ref(), &Tridiagonal::gcv_of)?;
    let (w, _) = red.t.solve_and_trace(lambda, yt.as_ref());
    // αᵀ = Q W.
    let mut alpha_t = w;
    red.apply(alpha_t.as_mut(), false);
    let report = SolveReport::tikhonov_gcv(lambda, curve);
    Ok(Solution { coefficients: alpha_t.transpose().to_owned(), report })
}

/// How far above a rank-deficient Gram's null eigenvalues in T (δ, at
/// rounding level, of either sign) GCV's λ must lie for the Gram to stay on
/// the tridiagonal route: each null direction then adds 1 ∓ δ/λ, within
/// 10⁻⁶ of one, to the trace where it should add exactly one. On the §4.8.1
/// study at 40 dB (the Gram of rank 242 of 422, λ ≈ 0.4) the chosen λ moved
/// by at most 1e-5 relative, the search's own tolerance, and the
/// validation VAF by at most 3e-8 points, against the eigendecomposition
/// route.
pub const RANK_DEFICIENT_MARGIN: f64 = 1e6;

/// The most a rank-deficient Gram's GCV residual ‖Y‖² − c̃ᵀw − λ‖w‖² may
/// have cancelled (‖Y‖² over the residual) for the tridiagonal route: on
/// noise-free data the residual is at rounding level and the eigenvalue
/// route, which computes it without that difference, takes over.
pub const MOST_CANCELLATION: f64 = 1e5;

/// Whether [`tikhonov_gcv_gram_tridiagonal`] solves q regressor rows over
/// Ñ = `samples` columns on the tridiagonal route (q < Ñ); otherwise it
/// takes the eigendecomposition (the planner prices it by this too).
pub(crate) fn reduces(q: usize, samples: usize) -> bool {
    q < samples
}

/// Tikhonov + GCV in the primal form from the Gram matrices alone (G = ΦΦᵀ,
/// q × q; C = YΦᵀ, l × q; ‖Y‖²; Ñ columns), without eigenvectors: G = Q T
/// Qᵀ, C̃ = Qᵀ Cᵀ, and for every λ, with W = (T + λI)⁻¹ C̃,
///
/// ```text
/// GCV(λ) = (‖Y‖² − tr C̃ᵀW − λ‖W‖²) / (Ñ − q + λ·tr (T + λI)⁻¹)²
/// ```
///
/// — the residual ‖Y − ΘΦ‖² of Θ = C (G + λI)⁻¹ and the trace of
/// I − Φᵀ(G + λI)⁻¹Φ, the dual GCV function on ΦᵀΦ (its zero eigenvalues
/// add 1 each to the trace). 4/3 q³ flops for the reduction against ≈ 9q³
/// for an eigendecomposition with vectors; Θᵀ = Q W at the chosen λ.
///
/// For q < Ñ. A null direction of G sits in T at rounding level δ, not at
/// zero, and adds λ/(δ + λ) to the trace where it should add 1: wrong
/// where λ is near δ, within λ's relative rounding where λ is far above
/// it. So a Gram with eigenvalues below the rank tolerance τ =
/// max(q, Ñ)·ε·Λ_max (a Sturm count on T, the eigendecomposition route's
/// tolerance) keeps this route where GCV's λ is above
/// `RANK_DEFICIENT_MARGIN` times those eigenvalues' largest magnitude and
/// the residual has not cancelled by more than `MOST_CANCELLATION`, and
/// otherwise (a λ near rounding, as on noise-free data) goes through
/// [`super::solve_gram_eigen`], which drops those directions exactly; q ≥ Ñ
/// always does.
pub fn tikhonov_gcv_gram_tridiagonal(g: MatRef<'_, f64>, c: MatRef<'_, f64>, y_energy: f64, samples: usize) -> Result<Solution> {
    gram_tridiagonal(g, c, y_energy, samples, true)
}

/// [`tikhonov_gcv_gram_tridiagonal`], trying the low-rank factor first
/// where `try_factor` is set (a Gram whose exactly dependent rows were
/// dropped before it was formed does not: its factor would have full rank
/// and be thrown away, after q³/3 flops).
pub(crate) fn gram_tridiagonal(
    g: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    y_energy: f64,
    samples: usize,
    try_factor: bool,
) -> Result<Solution> {
    let q = super::square_system(g, c, "primal Gram solve", "YΦᵀ")?;
    if try_factor && reduces(q, samples) {
        if let Some(solution) = compressed_gcv(g, c, y_energy, samples)? {
            return Ok(solution);
        }
    }
    if !reduces(q, samples) {
        return super::solve_gram_eigen(g, c, y_energy, samples, &super::Regularisation::TIKHONOV_GCV);
    }
    let red = Reduced::new(g);
    let tol = (q.max(samples) as f64) * f64::EPSILON * red.t.max_eigenvalue();
    let null_magnitude = red.t.null_magnitude(tol);
    let mut ct = c.transpose().to_owned();
    red.apply(ct.as_mut(), true);
    let null = samples as f64 - q as f64;
    // ‖Y − ΘΦ‖² at λ from W = (T + λI)⁻¹ C̃: ‖Y‖² − tr C̃ᵀW − λ‖W‖².
    let residual = |lambda: f64, w: Sums| y_energy - w.rw - lambda * w.ww;
    let score = |lambda: f64, w: Sums, trace: f64| {
        let num = residual(lambda, w).max(0.0);
        let den = null + lambda * trace;
        num / (den * den)
    };
    let (lambda, curve) = red.search(ct.as_ref(), &score)?;
    let (w, _) = red.t.solve_and_trace(lambda, ct.as_ref());
    if null_magnitude > 0.0 {
        // How much of ‖Y‖² cancelled to give the residual at λ.
        if lambda < RANK_DEFICIENT_MARGIN * null_magnitude || !(residual(lambda, Sums::of(ct.as_ref(), &w)) > y_energy / MOST_CANCELLATION)
        {
            return super::solve_gram_eigen(g, c, y_energy, samples, &super::Regularisation::TIKHONOV_GCV);
        }
    }
    let mut theta_t = w;
    red.apply(theta_t.as_mut(), false);
    let report = SolveReport::tikhonov_gcv(lambda, curve);
    Ok(Solution { coefficients: theta_t.transpose().to_owned(), report })
}

/// A Gram of at most this share of full rank goes through its pivoted
/// Cholesky factor ([`compressed_gcv`]); above it the factor is thrown
/// away and the Gram reduced whole, as the reduction of the factor's r × r
/// Gram would save too little to pay for forming it.
const COMPRESS_BELOW_RANK_SHARE: f64 = 0.8;

/// Columns per block of [`pivoted_cholesky`]'s trailing updates.
const PIVOT_BLOCK: usize = 32;

/// G's pivoted Cholesky factor: Pᵀ G P ≈ L Lᵀ with L (q × r) lower
/// trapezoidal, stopped where every pivot left in the Schur complement is
/// at most `tol` (the rank r). Right-looking in blocks of [`PIVOT_BLOCK`]
/// columns: inside a block each column subtracts the block's earlier
/// columns (a product of at most 32 terms) and the Schur diagonal is kept
/// current for the pivot choice; after a block the trailing matrix takes
/// its update as one product of its lower triangle (only the lower
/// triangle is read, the Schur diagonal is kept in its own vector). Returns
/// the permutation (row i of L belongs to G's row `perm[i]`), L, and the
/// largest pivot left (0 for a full-rank factor).
pub(crate) fn pivoted_cholesky(g: MatRef<'_, f64>, tol: f64) -> (Vec<usize>, Mat<f64>, f64) {
    let q = g.nrows();
    let mut a = g.to_owned();
    let mut l = Mat::<f64>::zeros(q, q);
    let mut perm: Vec<usize> = (0..q).collect();
    let mut d: Vec<f64> = (0..q).map(|i| a[(i, i)]).collect();
    // Each pivot's column below it, in one buffer for all of them.
    let mut column = Mat::<f64>::zeros(q, 1);
    let mut k = 0;
    let mut left = 0.0;
    let mut rank = q;
    'blocks: while k < q {
        let end = (k + PIVOT_BLOCK).min(q);
        for j in k..end {
            let (mut p, mut dmax) = (j, d[j]);
            for (i, &v) in d.iter().enumerate().skip(j + 1) {
                if v > dmax {
                    (p, dmax) = (i, v);
                }
            }
            if !(dmax > tol) {
                rank = j;
                left = dmax.max(0.0);
                break 'blocks;
            }
            if p != j {
                perm.swap(j, p);
                d.swap(j, p);
                // Symmetric swap of j and p in the lower triangle of the
                // part still read (columns ≥ j; the diagonal lives in d).
                for i in p + 1..q {
                    let t = a[(i, j)];
                    a[(i, j)] = a[(i, p)];
                    a[(i, p)] = t;
                }
                for i in j + 1..p {
                    let t = a[(i, j)];
                    a[(i, j)] = a[(p, i)];
                    a[(p, i)] = t;
                }
                for c in 0..j {
                    let t = l[(j, c)];
                    l[(j, c)] = l[(p, c)];
                    l[(p, c)] = t;
                }
            }
            let pivot = d[j].sqrt();
            // Column j below the pivot: A's, less the block's earlier
            // columns (one product through faer's vector kernels).
            let rows = q - j - 1;
            let mut col = column.as_mut().subrows_mut(0, rows);
            col.copy_from(a.as_ref().submatrix(j + 1, j, rows, 1));
            if j > k && rows > 0 {
                let lhs = l.as_ref().submatrix(j + 1, k, rows, j - k);
                let rhs = l.as_ref().submatrix(j, k, 1, j - k).transpose();
                faer::linalg::matmul::matmul(col.as_mut(), faer::Accum::Add, lhs, rhs, -1.0, faer::Par::Seq);
            }
            let inv = 1.0 / pivot;
            let lj = l.col_as_slice_mut(j);
            lj[j] = pivot;
            for ((dst, v), di) in lj[j + 1..].iter_mut().zip(&column.col_as_slice(0)[..rows]).zip(&mut d[j + 1..]) {
                let x = v * inv;
                *dst = x;
                *di -= x * x;
            }
        }
        if end < q {
            let panel = l.as_ref().submatrix(end, k, q - end, end - k);
            crate::linalg::lower_gram(a.as_mut().submatrix_mut(end, end, q - end, q - end), faer::Accum::Add, panel, -1.0, faer::Par::Seq);
        }
        k = end;
    }
    (perm, l.subcols(0, rank).to_owned(), left)
}

/// Tikhonov + GCV of [`tikhonov_gcv_gram_tridiagonal`] through G's
/// pivoted Cholesky factor, for a Gram of low rank (§4.8.1's has rank 242
/// of 422). With Pᵀ G P = L Lᵀ (L: q × r) there is an orthonormal r × Ñ
/// basis V of Φ's rows with Φ = P L V, and in it
///
/// ```text
/// D = VYᵀ = L₁₁⁻¹ (Pᵀ Cᵀ)[..r],   H = LᵀL = Q T Qᵀ,   D̃ = QᵀD,   W = (T + λI)⁻¹ D̃,
/// GCV(λ) = (‖Y‖² − ‖D‖² + λ²‖W‖²) / (Ñ − r + λ·tr (T + λI)⁻¹)²,   Θᵀ = P L Q W
/// ```
///
/// — the dual GCV function on the r × r problem (push-through: (G + λI)⁻¹
/// P L = P L (H + λI)⁻¹), whose residual is a sum of non-negative terms.
/// The reduction is of H (4/3·r³ flops), not of G (4/3·q³); the factor
/// costs about q·r² and H another q·r². The directions the factor drops
/// (Schur pivots at most `tol`) count as G's null space, exactly as the
/// eigendecomposition route drops eigenvalues below its tolerance.
///
/// `None` where the rank is above [`COMPRESS_BELOW_RANK_SHARE`] of q, or
/// where the dropped pivots are not far enough below GCV's λ
/// ([`RANK_DEFICIENT_MARGIN`]) or the residual has cancelled by more than
/// [`MOST_CANCELLATION`] (noise-free data): the caller then takes the
/// routes it took before.
fn compressed_gcv(g: MatRef<'_, f64>, c: MatRef<'_, f64>, y_energy: f64, samples: usize) -> Result<Option<Solution>> {
    let q = g.nrows();
    let max_diag = (0..q).map(|i| g[(i, i)]).fold(0.0, f64::max);
    if !(max_diag > 0.0) {
        return Ok(None);
    }
    let tol = (q.max(samples) as f64) * f64::EPSILON * max_diag;
    let (perm, l, left) = pivoted_cholesky(g, tol);
    let r = l.ncols();
    if r == 0 || r as f64 > COMPRESS_BELOW_RANK_SHARE * q as f64 {
        return Ok(None);
    }
    let outputs = c.nrows();
    // D = L₁₁⁻¹ (Pᵀ Cᵀ)[..r].
    let mut dmat = Mat::from_fn(r, outputs, |i, j| c[(j, perm[i])]);
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(l.as_ref().subrows(0, r), dmat.as_mut(), faer::Par::Seq);
    let explained = dmat.squared_norm_l2();
    // H = LᵀL: its lower triangle, then mirrored.
    let mut h = Mat::<f64>::zeros(r, r);
    faer::linalg::matmul::triangular::matmul(
        h.as_mut(),
        faer::linalg::matmul::triangular::BlockStructure::TriangularLower,
        faer::Accum::Replace,
        l.transpose(),
        faer::linalg::matmul::triangular::BlockStructure::Rectangular,
        l.as_ref(),
        faer::linalg::matmul::triangular::BlockStructure::Rectangular,
        1.0,
        faer::Par::Seq,
    );
    for j in 0..r {
        for i in 0..j {
            h[(i, j)] = h[(j, i)];
        }
    }
    let red = Reduced::new(h.as_ref());
    let mut dt = dmat;
    red.apply(dt.as_mut(), true);
    let outside = (y_energy - explained).max(0.0);
    let null = samples as f64 - r as f64;
    let score = |lambda: f64, w: Sums, trace: f64| {
        let num = outside + lambda * lambda * w.ww;
        let den = null + lambda * trace;
        num / (den * den)
    };
    let (lambda, curve) = red.search(dt.as_ref(), &score)?;
    let (w, _) = red.t.solve_and_trace(lambda, dt.as_ref());
    let residual = outside + lambda * lambda * w.squared_norm_l2();
    if lambda < RANK_DEFICIENT_MARGIN * left || !(residual > y_energy / MOST_CANCELLATION) {
        return Ok(None);
    }
    // Θᵀ = P L Q W.
    let mut qw = w;
    red.apply(qw.as_mut(), false);
    let lqw = &l * &qw;
    let mut theta = Mat::<f64>::zeros(outputs, q);
    for (i, &row) in perm.iter().enumerate() {
        for j in 0..outputs {
            theta[(j, row)] = lqw[(i, j)];
        }
    }
    Ok(Some(Solution { coefficients: theta, report: SolveReport::tikhonov_gcv(lambda, curve) }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The λ grid's solves in lanes against one λ at a time: every lane
    /// performs the same operations in the same order, so W's sums and the
    /// trace are equal to the last bit, for a group that fills the lanes,
    /// one that does not, and more λ than lanes (whichever instruction set
    /// the lanes were compiled for). W itself solves the system.
    #[test]
    fn lanes_equal_one_lambda_at_a_time_bit_for_bit() {
        let n = 57;
        let t = Tridiagonal {
            diag: (0..n).map(|i| 2.0 + ((i * 7 % 11) as f64) / 3.0).collect(),
            off: (0..n - 1).map(|i| ((i * 5 % 13) as f64 - 6.0) / 7.0).collect(),
            lmax: Default::default(),
        };
        let b = Mat::from_fn(n, 3, |i, c| ((i * 3 + c * 17) % 19) as f64 / 5.0 - 1.7);
        for count in [1, 5, LANES, 2 * LANES + 3] {
            let lambdas: Vec<f64> = (0..count).map(|k| 10f64.powf(-6.0 + 0.37 * k as f64)).collect();
            let many = t.sums_and_trace_lanes(&lambdas, b.as_ref());
            assert_eq!(many.len(), count);
            for (&lambda, (sums, trace)) in lambdas.iter().zip(&many) {
                let (w1, trace1) = t.solve_and_trace(lambda, b.as_ref());
                let sums1 = Sums::of(b.as_ref(), &w1);
                assert_eq!(trace.to_bits(), trace1.to_bits(), "trace at λ = {lambda}");
                assert_eq!((sums.ww.to_bits(), sums.rw.to_bits()), (sums1.ww.to_bits(), sums1.rw.to_bits()), "sums at λ = {lambda}");
                // W itself solves the system (f64 rounding of a well-conditioned tridiagonal solve).
                let residual = (0..n)
                    .flat_map(|i| (0..3).map(move |c| (i, c)))
                    .map(|(i, c)| {
                        let tw = (t.diag[i] + lambda) * w1[(i, c)]
                            + if i > 0 { t.off[i - 1] * w1[(i - 1, c)] } else { 0.0 }
                            + if i + 1 < n { t.off[i] * w1[(i + 1, c)] } else { 0.0 };
                        (tw - b[(i, c)]).abs()
                    })
                    .fold(0.0, f64::max);
                assert!(residual < 1e-12, "residual {residual:e} at λ = {lambda}");
            }
        }
    }

    /// A regressor of 60 rows and rank 30 over 400 samples (rows that
    /// are exact combinations of others, as §4.8.1's dependent scheduling
    /// makes them): the pivoted Cholesky factor finds rank 30 and gives
    /// the Gram back to rounding (1e-12 of its size: f64 rounding of a
    /// 60-term Gram, with margin); and the compressed GCV solve agrees with
    /// the eigendecomposition route, which drops the same null space: λ
    /// within 1e-4 relative (both searches stop near 1e-5 in
    /// log λ on a flat minimum) and the fitted values ΘΦ within 1e-6 of
    /// their size (the fit moves by about Δλ/λ times the regularised part).
    /// A full-rank Gram is left to the other routes.
    #[test]
    fn compressed_gcv_matches_the_eigendecomposition_route() {
        use crate::linalg::tests::noise;
        let (q, r, nt) = (60, 30, 400);
        let phi = noise(q, r, 1) * noise(r, nt, 2);
        let theta0 = noise(2, q, 3);
        let y = &theta0 * &phi + noise(2, nt, 4) * faer::Scale(0.3);
        let g = &phi * phi.transpose();
        let c = &y * phi.transpose();
        let energy = y.squared_norm_l2();
        let tol = (q.max(nt) as f64) * f64::EPSILON * (0..q).map(|i| g[(i, i)]).fold(0.0, f64::max);
        let (perm, l, left) = pivoted_cholesky(g.as_ref(), tol);
        assert_eq!(l.ncols(), r);
        assert!(left <= tol);
        let permuted = Mat::from_fn(q, q, |i, j| g[(perm[i], perm[j])]);
        let gap = (&l * l.transpose() - &permuted).norm_max();
        assert!(gap <= 1e-12 * g.norm_max(), "LLᵀ off PᵀGP by {gap}");
        let fast = compressed_gcv(g.as_ref(), c.as_ref(), energy, nt).unwrap().expect("a rank-deficient Gram is compressed");
        let eigen =
            super::super::solve_gram_eigen(g.as_ref(), c.as_ref(), energy, nt, &super::super::Regularisation::TIKHONOV_GCV).unwrap();
        let (lf, le) = (fast.report.lambda.unwrap(), eigen.report.lambda.unwrap());
        assert!((lf - le).abs() <= 1e-4 * le, "λ {lf} against {le}");
        let (ff, fe) = (&fast.coefficients * &phi, &eigen.coefficients * &phi);
        let err = (&ff - &fe).norm_max();
        assert!(err <= 1e-6 * fe.norm_max(), "fitted values differ by {err}");
        let full = noise(q, nt, 5);
        let g = &full * full.transpose();
        let c = noise(2, nt, 6) * full.transpose();
        assert!(compressed_gcv(g.as_ref(), c.as_ref(), 1e3, nt).unwrap().is_none(), "a full-rank Gram is not compressed");
    }
}
