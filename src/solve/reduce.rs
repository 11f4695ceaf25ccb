//! Householder reduction of a small symmetric matrix to tridiagonal form on
//! one thread, with the rank-two update of each step fused into the
//! matrix-vector product of the next, four columns at a time.
//!
//! Step k reflects column k below its subdiagonal onto its first entry:
//! H_k = I − τ_k v_k v_kᵀ (v_k's entry k + 1 is one, its entries up to k
//! zero), and the trailing matrix B (rows and columns k + 1 …) becomes
//!
//! ```text
//! H_k B H_k = B − v wᵀ − w vᵀ,   p = B v,   w = τ p − ½ τ² (pᵀv) v.
//! ```
//!
//! Computing p needs one pass over B; applying the update needs another.
//! Here the update of step k − 1 is applied to each entry in the pass that
//! computes step k's p, so the trailing lower triangle is read and written
//! once per step: only its first column is updated beforehand, as v_k is
//! made from it. Within the pass four columns share each load of v, p and
//! the last step's vectors, and every row runs in vector registers: the
//! columns are stored with [`PAD`] rows above the matrix, so that each
//! column's rows can be taken in whole vectors ending at its last row,
//! and the vector that reaches above a column's diagonal (into the upper
//! triangle, never read, or the padding) is masked out of the sums.
//!
//! 4/3·n³ flops, as any Householder reduction; Q = H_0 H_1 ⋯ H_{n−2} and
//! A = Q T Qᵀ. The result equals faer's `tridiag_in_place` to rounding,
//! not bit for bit (its sums run in another order).

#[cfg(test)]
use faer::Mat;
use faer::{MatMut, MatRef};

/// Rows of zeros stored above each column (and above each vector): one
/// vector (of eight) less one, so that a column's first vector may start up
/// to seven rows above row 0.
const PAD: usize = 7;

/// A symmetric matrix reduced to T = Qᵀ A Q, with Q kept as its
/// reflectors.
pub(super) struct Reflected {
    /// T's diagonal (the caller may take it: Q needs only `n`).
    pub diag: Vec<f64>,
    /// T's subdiagonal (the same).
    pub off: Vec<f64>,
    /// Rows of the matrix.
    n: usize,
    /// Column-major, n columns of [`PAD`] + n rows: reflector k's entries
    /// k + 2 … n − 1 below the diagonal of column k (its entry k + 1 is one).
    vectors: Vec<f64>,
    /// τ_k per reflector (0 where column k needed none).
    tau: Vec<f64>,
}

/// The vector width of a pass ([`fused_pass`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kernel {
    /// Eight rows a vector (AVX-512F).
    Avx512,
    /// Four rows a vector (AVX2 and FMA).
    Avx2,
}

/// The widest kernel this CPU runs (x86-64 with AVX2 and FMA at least);
/// `None` elsewhere, where the callers keep faer's reduction.
pub(super) fn kernel() -> Option<Kernel> {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
        if avx2 && std::arch::is_x86_feature_detected!("avx512f") {
            return Some(Kernel::Avx512);
        }
        if avx2 {
            return Some(Kernel::Avx2);
        }
    }
    None
}

impl Reflected {
    /// Reduces the symmetric `a` (its lower triangle is read) with
    /// `kernel`, which this CPU must run ([`kernel`] gives the widest).
    pub fn new(a: MatRef<'_, f64>, kernel: Kernel) -> Self {
        let n = a.nrows();
        let ld = n + PAD;
        let mut buf = vec![0.0; ld * n];
        for j in 0..n {
            for i in j..n {
                buf[j * ld + PAD + i] = a[(i, j)];
            }
        }
        let runs = match kernel {
            Kernel::Avx512 => self::kernel() == Some(Kernel::Avx512),
            Kernel::Avx2 => self::kernel().is_some(),
        };
        assert!(runs, "this CPU does not run the {kernel:?} kernel");
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: the CPU has AVX2 and FMA, and AVX-512F where that
            // kernel was asked for (asserted just above): the one
            // requirement of calling functions compiled for them.
            unsafe { reduce_avx2(buf, n, kernel == Kernel::Avx512) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            unreachable!("no kernel runs off x86-64")
        }
    }

    /// m ← Qᵀ m (`transpose`) or Q m.
    pub fn apply(&self, m: MatMut<'_, f64>, transpose: bool) {
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: a `Reflected` exists only where the CPU has AVX2 and
            // FMA (`new` asserts it).
            unsafe { self.apply_avx2(m, transpose) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (m, transpose);
            unreachable!("no kernel runs off x86-64")
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn apply_avx2(&self, mut m: MatMut<'_, f64>, transpose: bool) {
        let n = self.n;
        if n < 2 {
            return;
        }
        let ld = n + PAD;
        let steps: Vec<usize> = if transpose { (0..n - 1).collect() } else { (0..n - 1).rev().collect() };
        let mut col = vec![0.0; n];
        for c in 0..m.ncols() {
            for (i, x) in col.iter_mut().enumerate() {
                *x = m[(i, c)];
            }
            for &k in &steps {
                if self.tau[k] != 0.0 {
                    reflect(&mut col[k + 1..], &self.vectors[k * ld + PAD + k + 2..(k + 1) * ld], self.tau[k]);
                }
            }
            for (i, &x) in col.iter().enumerate() {
                m[(i, c)] = x;
            }
        }
    }

    /// Q itself (tests).
    #[cfg(test)]
    pub fn q(&self) -> Mat<f64> {
        let n = self.n;
        let mut q = Mat::<f64>::identity(n, n);
        self.apply(q.as_mut(), false);
        q
    }
}

/// The reduction of `buf` ([`Reflected::vectors`]' layout, the lower
/// triangle set), compiled for AVX2 and FMA; its passes in AVX-512 where
/// `wide` (the caller has checked that the CPU runs it).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn reduce_avx2(mut buf: Vec<f64>, n: usize, wide: bool) -> Reflected {
    let ld = n + PAD;
    let mut diag = vec![0.0; n];
    let mut off = vec![0.0; n.saturating_sub(1)];
    let mut tau = vec![0.0; n.saturating_sub(1)];
    // This step's reflector and update vectors, the last step's, and p:
    // PAD zeros, then rows 0 … n − 1.
    let (mut v, mut w) = (vec![0.0; ld], vec![0.0; ld]);
    let (mut vl, mut wl) = (vec![0.0; ld], vec![0.0; ld]);
    let mut p = vec![0.0; ld];
    for k in 0..n {
        let r = PAD + k;
        // Column k takes the last step's update (rows k …).
        {
            let col = &mut buf[k * ld..(k + 1) * ld];
            let (vk, wk): (f64, f64) = (vl[r], wl[r]);
            for ((x, &w), &v) in col[r..].iter_mut().zip(&wl[r..]).zip(&vl[r..]) {
                *x = (-w).mul_add(vk, (-v).mul_add(wk, *x));
            }
            diag[k] = col[r];
        }
        if k + 1 == n {
            break;
        }
        let t = make_reflector(&mut buf[k * ld + r + 1..(k + 1) * ld]);
        tau[k] = t.tau;
        off[k] = t.beta;
        v[..=r].fill(0.0);
        v[r + 1] = 1.0;
        v[r + 2..].copy_from_slice(&buf[k * ld + r + 2..(k + 1) * ld]);
        p.fill(0.0);
        if wide {
            fused_pass_avx512(&mut buf, n, k + 1, &v, &vl, &wl, &mut p);
        } else {
            fused_pass_avx2(&mut buf, n, k + 1, &v, &vl, &wl, &mut p);
        }
        let half = 0.5 * t.tau * t.tau * dot(&p[r + 1..], &v[r + 1..]);
        w[..=r].fill(0.0);
        for ((x, &p), &v) in w[r + 1..].iter_mut().zip(&p[r + 1..]).zip(&v[r + 1..]) {
            *x = t.tau * p - half * v;
        }
        std::mem::swap(&mut v, &mut vl);
        std::mem::swap(&mut w, &mut wl);
    }
    Reflected { diag, off, n, vectors: buf, tau }
}

/// Σ a_i b_i in eight interleaved partial sums (their chains overlap).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] = x[l].mul_add(y[l], acc[l]);
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s = x.mul_add(*y, s);
    }
    s
}

/// x ← (I − τ v vᵀ) x with v = [1, tail].
#[inline(always)]
fn reflect(x: &mut [f64], tail: &[f64], tau: f64) {
    let s = tau * (x[0] + dot(&x[1..], tail));
    x[0] -= s;
    for (a, b) in x[1..].iter_mut().zip(tail) {
        *a = (-s).mul_add(*b, *a);
    }
}

struct Reflector {
    tau: f64,
    beta: f64,
}

/// Makes H = I − τ v vᵀ with H x = β e₁ for x (in place: x[0] becomes β,
/// x[1..] v's entries after its leading one). x's norm is taken by scaling
/// with its largest entry, so it neither overflows nor underflows.
#[inline(always)]
fn make_reflector(x: &mut [f64]) -> Reflector {
    let alpha = x[0];
    let scale = x[1..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 {
        return Reflector { tau: 0.0, beta: alpha };
    }
    let inv_scale = 1.0 / scale;
    let tail: f64 = x[1..].iter().map(|v| (v * inv_scale) * (v * inv_scale)).sum::<f64>().sqrt() * scale;
    let norm = alpha.hypot(tail);
    let beta = if alpha >= 0.0 { -norm } else { norm };
    let tau = (beta - alpha) / beta;
    let inv = 1.0 / (alpha - beta);
    for v in x[1..].iter_mut() {
        *v *= inv;
    }
    x[0] = beta;
    Reflector { tau, beta }
}

/// Adds entry (i, j)'s part to p and returns its part of Σ a·v_i, after
/// the last step's update: one entry of a column the vectors do not cover.
#[inline(always)]
fn entry(col: &mut [f64], j: usize, i: usize, v: &[f64], vl: &[f64], wl: &[f64], p: &mut [f64]) -> f64 {
    let (ri, rj) = (PAD + i, PAD + j);
    let a = (-wl[ri]).mul_add(vl[rj], (-vl[ri]).mul_add(wl[rj], col[ri]));
    col[ri] = a;
    if i == j {
        p[rj] = a.mul_add(v[rj], p[rj]);
        0.0
    } else {
        p[ri] = a.mul_add(v[rj], p[ri]);
        a * v[ri]
    }
}

/// The vector operations a pass needs, for one register width.
#[cfg(target_arch = "x86_64")]
trait Lanes {
    type V: Copy;
    /// Rows a vector.
    const WIDTH: usize;
    /// SAFETY (every method): the CPU runs the width's instructions; the
    /// pointers address `WIDTH` readable (writable) entries.
    unsafe fn splat(x: f64) -> Self::V;
    /// 0, 1, …, WIDTH − 1.
    unsafe fn lanes() -> Self::V;
    unsafe fn load(p: *const f64) -> Self::V;
    unsafe fn store(p: *mut f64, v: Self::V);
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    /// c − a·b, one rounding.
    unsafe fn fnmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// a·b + c, one rounding.
    unsafe fn fmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// a's lanes where rows ≥ col (`on`) or rows > col (not `on`), zero
    /// elsewhere.
    unsafe fn keep(a: Self::V, rows: Self::V, col: Self::V, on: bool) -> Self::V;
    /// The lanes' sum, in a fixed order.
    unsafe fn sum(v: Self::V) -> f64;
}

#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Lanes for Avx2 {
    type V = std::arch::x86_64::__m256d;
    const WIDTH: usize = 4;
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn splat(x: f64) -> Self::V {
        std::arch::x86_64::_mm256_set1_pd(x)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn lanes() -> Self::V {
        std::arch::x86_64::_mm256_setr_pd(0.0, 1.0, 2.0, 3.0)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn load(p: *const f64) -> Self::V {
        std::arch::x86_64::_mm256_loadu_pd(p)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn store(p: *mut f64, v: Self::V) {
        std::arch::x86_64::_mm256_storeu_pd(p, v)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V {
        std::arch::x86_64::_mm256_add_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn fnmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        std::arch::x86_64::_mm256_fnmadd_pd(a, b, c)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn fmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        std::arch::x86_64::_mm256_fmadd_pd(a, b, c)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn keep(a: Self::V, rows: Self::V, col: Self::V, on: bool) -> Self::V {
        use std::arch::x86_64::*;
        let mask = if on { _mm256_cmp_pd::<_CMP_GE_OQ>(rows, col) } else { _mm256_cmp_pd::<_CMP_GT_OQ>(rows, col) };
        _mm256_and_pd(a, mask)
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sum(v: Self::V) -> f64 {
        let mut l = [0.0; 4];
        Self::store(l.as_mut_ptr(), v);
        (l[0] + l[1]) + (l[2] + l[3])
    }
}

#[cfg(target_arch = "x86_64")]
struct Avx512;

#[cfg(target_arch = "x86_64")]
impl Lanes for Avx512 {
    type V = std::arch::x86_64::__m512d;
    const WIDTH: usize = 8;
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn splat(x: f64) -> Self::V {
        std::arch::x86_64::_mm512_set1_pd(x)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn lanes() -> Self::V {
        std::arch::x86_64::_mm512_setr_pd(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn load(p: *const f64) -> Self::V {
        std::arch::x86_64::_mm512_loadu_pd(p)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn store(p: *mut f64, v: Self::V) {
        std::arch::x86_64::_mm512_storeu_pd(p, v)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V {
        std::arch::x86_64::_mm512_add_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn fnmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        std::arch::x86_64::_mm512_fnmadd_pd(a, b, c)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn fmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        std::arch::x86_64::_mm512_fmadd_pd(a, b, c)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn keep(a: Self::V, rows: Self::V, col: Self::V, on: bool) -> Self::V {
        use std::arch::x86_64::*;
        let mask = if on { _mm512_cmp_pd_mask::<_CMP_GE_OQ>(rows, col) } else { _mm512_cmp_pd_mask::<_CMP_GT_OQ>(rows, col) };
        _mm512_maskz_mov_pd(mask, a)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn sum(v: Self::V) -> f64 {
        let mut l = [0.0; 8];
        Self::store(l.as_mut_ptr(), v);
        ((l[0] + l[4]) + (l[1] + l[5])) + ((l[2] + l[6]) + (l[3] + l[7]))
    }
}

/// One step's pass over the trailing lower triangle (columns and rows
/// `first` …) with AVX2 and FMA: see [`fused_pass`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fused_pass_avx2(buf: &mut [f64], n: usize, first: usize, v: &[f64], vl: &[f64], wl: &[f64], p: &mut [f64]) {
    fused_pass::<Avx2>(buf, n, first, v, vl, wl, p)
}

/// [`fused_pass`] with AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn fused_pass_avx512(buf: &mut [f64], n: usize, first: usize, v: &[f64], vl: &[f64], wl: &[f64], p: &mut [f64]) {
    fused_pass::<Avx512>(buf, n, first, v, vl, wl, p)
}

/// One step's pass over the trailing lower triangle (columns and rows
/// `first` …): each entry a takes the last step's update, a ← a − v_l·w_lᵀ
/// − w_l·v_lᵀ, and then adds to p = B v. Columns four at a time; in each
/// block of four, rows in vectors of `L::WIDTH` ending at row n − 1, the
/// first vector or two masked to the rows on and below each column's
/// diagonal.
///
/// SAFETY: the CPU runs `L`'s instructions (the callers are compiled for
/// them, and this body is inlined into them).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn fused_pass<L: Lanes>(buf: &mut [f64], n: usize, first: usize, v: &[f64], vl: &[f64], wl: &[f64], p: &mut [f64]) {
    const _: () = assert!(PAD + 1 >= 8, "a vector may start PAD rows above row 0");
    let ld = n + PAD;
    assert!(buf.len() == ld * n && v.len() == ld && vl.len() == ld && wl.len() == ld && p.len() == ld);
    let width = L::WIDTH;
    let lane = L::lanes();
    let mut j = first;
    while j + 4 <= n {
        // The block's first vector starts at row h ≥ j + 1 − WIDTH ≥ −PAD.
        let chunks = (n - j).div_ceil(width);
        let h = n as isize - (width * chunks) as isize;
        let vj: [L::V; 4] = std::array::from_fn(|c| L::splat(v[PAD + j + c]));
        let vlj: [L::V; 4] = std::array::from_fn(|c| L::splat(vl[PAD + j + c]));
        let wlj: [L::V; 4] = std::array::from_fn(|c| L::splat(wl[PAD + j + c]));
        let cols: [L::V; 4] = std::array::from_fn(|c| L::splat((j + c) as f64));
        let mut acc = [L::splat(0.0); 4];
        let base = buf.as_mut_ptr().add(j * ld + PAD);
        let ptrs: [*mut f64; 4] = std::array::from_fn(|c| base.add(c * ld));
        let (vp, vlp, wlp, pp) = (v.as_ptr().add(PAD), vl.as_ptr().add(PAD), wl.as_ptr().add(PAD), p.as_mut_ptr().add(PAD));
        // SAFETY (every access below): rows h … n − 1 with h ≥ −PAD, of
        // columns j … j + 3 < n and of vectors of PAD + n entries (asserted).
        macro_rules! rows {
            ($b:expr, $masked:expr) => {{
                let i = h + (width * $b) as isize;
                let (vi, vli, wli) = (L::load(vp.offset(i)), L::load(vlp.offset(i)), L::load(wlp.offset(i)));
                let mut pi = L::load(pp.offset(i));
                let index = L::add(lane, L::splat(i as f64));
                for c in 0..4 {
                    let dst = ptrs[c].offset(i);
                    let a = L::fnmadd(wli, vlj[c], L::fnmadd(vli, wlj[c], L::load(dst)));
                    L::store(dst, a);
                    let (on, below) = if $masked { (L::keep(a, index, cols[c], true), L::keep(a, index, cols[c], false)) } else { (a, a) };
                    pi = L::fmadd(on, vj[c], pi);
                    acc[c] = L::fmadd(below, vi, acc[c]);
                }
                L::store(pp.offset(i), pi);
            }};
        }
        // The vectors with a row at or above j + 3 are masked; from the
        // first whose rows all exceed it, none is.
        let masked = ((j as isize + 4 - h) as usize).div_ceil(width).min(chunks);
        for b in 0..masked {
            rows!(b, true);
        }
        for b in masked..chunks {
            rows!(b, false);
        }
        for (c, &sum) in acc.iter().enumerate() {
            p[PAD + j + c] += L::sum(sum);
        }
        j += 4;
    }
    // The last columns (fewer than four, as many rows).
    while j < n {
        let col = &mut buf[j * ld..(j + 1) * ld];
        let mut s = 0.0;
        for i in j..n {
            s += entry(col, j, i, v, vl, wl, p);
        }
        p[PAD + j] += s;
        j += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn symmetric(n: usize, seed: u64) -> Mat<f64> {
        let x = crate::linalg::tests::noise(n, n + 3, seed);
        &x * x.transpose()
    }

    /// QᵀAQ is the tridiagonal T and Q is orthogonal, to f64 rounding of
    /// an n-step reduction (1e-12 of ‖A‖, with margin), for every n from 0
    /// to 70 (empty, one entry, every remainder of the four-column blocks
    /// and of the four- and eight-row vectors), 242 (§4.8.1's reduced Gram)
    /// and 301, an indefinite matrix and one with a zero column (a step
    /// with τ = 0); T's eigenvalues are A's (faer's eigenvalues of A, same
    /// tolerance). Each kernel this CPU runs.
    #[test]
    fn reduction_is_an_orthogonal_similarity() {
        let kernels: Vec<Kernel> = match kernel() {
            Some(Kernel::Avx512) => vec![Kernel::Avx512, Kernel::Avx2],
            Some(Kernel::Avx2) => vec![Kernel::Avx2],
            None => {
                println!("skipped: no AVX2/FMA on this CPU (faer's reduction runs instead)");
                return;
            }
        };
        let mut cases: Vec<Mat<f64>> = (0..=70).chain([242, 301]).map(|n| symmetric(n, n as u64 + 1)).collect();
        let indefinite = crate::linalg::tests::noise(23, 23, 99);
        cases.push(&indefinite + indefinite.transpose());
        let mut holed = symmetric(13, 7);
        for i in 0..13 {
            holed[(i, 0)] = 0.0;
            holed[(0, i)] = 0.0;
        }
        cases.push(holed);
        for (a, &kernel) in cases.iter().flat_map(|a| kernels.iter().map(move |k| (a, k))) {
            let n = a.nrows();
            let r = Reflected::new(a.as_ref(), kernel);
            let q = r.q();
            let t = Mat::from_fn(n, n, |i, j| {
                if i == j {
                    r.diag[i]
                } else if i == j + 1 {
                    r.off[j]
                } else if j == i + 1 {
                    r.off[i]
                } else {
                    0.0
                }
            });
            let scale = a.norm_max().max(1.0);
            let back = (&q * &t * q.transpose() - a).norm_max();
            assert!(back <= 1e-12 * scale, "{kernel:?}, n = {n}: QTQᵀ off A by {back:e}");
            let orth = (q.transpose() * &q - Mat::<f64>::identity(n, n)).norm_max();
            assert!(orth <= 1e-12, "{kernel:?}, n = {n}: QᵀQ off I by {orth:e}");
            let mut qt = Mat::<f64>::identity(n, n);
            r.apply(qt.as_mut(), true);
            let gap = (&qt - q.transpose()).norm_max();
            assert!(gap <= 1e-14, "{kernel:?}, n = {n}: Qᵀ applied off Q's transpose by {gap:e}");
            if n > 0 {
                let mut ours: Vec<f64> = t.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
                let mut theirs: Vec<f64> = a.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
                ours.sort_by(f64::total_cmp);
                theirs.sort_by(f64::total_cmp);
                let worst = ours.iter().zip(&theirs).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
                assert!(worst <= 1e-12 * scale, "{kernel:?}, n = {n}: eigenvalues off by {worst:e}");
            }
        }
    }
}
