//! Small dense linear-algebra helpers on top of faer: conversions between
//! faer matrices and arrays of rows (the JSON and slice layout), the
//! minimum-norm least-squares solve used by every regression, and
//! eigenvalues. Owns no algorithm of the thesis.

use crate::error::{Error, Result};
use faer::{c64, Mat, MatMut, MatRef};

/// Builds a matrix from an array of rows. `what` names the matrix in the
/// error when rows are ragged or a value is not finite.
pub fn mat_from_rows(rows: &[Vec<f64>], cols_if_empty: usize, what: &str) -> Result<Mat<f64>> {
    let ncols = rows.first().map_or(cols_if_empty, |r| r.len());
    for (i, r) in rows.iter().enumerate() {
        if r.len() != ncols {
            return Err(Error::dims(format!("{what}, row {i}"), format!("{ncols} columns"), format!("{} columns", r.len())));
        }
        if let Some((j, v)) = r.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Error::NonFinite { source_name: None, field: format!("{what}, row {i}"), sample: j, line: None, value: *v });
        }
    }
    Ok(Mat::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

/// The rows of a matrix as vectors (the inverse of [`mat_from_rows`]).
pub fn mat_to_rows(m: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect()).collect()
}

/// Solution of a least-squares problem `min ‖B − Θ·A‖_F`, with the numerical
/// rank of the regressor.
pub struct LeastSquares {
    /// The minimum-norm solution Θ (rows of B × rows of A).
    pub theta: Mat<f64>,
    /// Numerical rank of A used (singular values above
    /// `max(rows, cols)·ε·σ_max`).
    pub rank: usize,
}

/// Minimum-norm least squares `min ‖B − Θ·A‖_F` for a regressor A (q×N, one
/// column per sample) and targets B (l×N), through the thin SVD of Aᵀ.
/// Rank-deficient regressors (noise-free data make them so) get the
/// minimum-norm solution instead of garbage; the rank used is returned.
pub fn lstsq_rows(a: MatRef<'_, f64>, b: MatRef<'_, f64>, what: &str) -> Result<LeastSquares> {
    let (q, n) = (a.nrows(), a.ncols());
    if b.ncols() != n {
        return Err(Error::dims(format!("{what}: targets"), format!("{n} columns"), b.ncols()));
    }
    if q == 0 {
        return Ok(LeastSquares { theta: Mat::zeros(b.nrows(), 0), rank: 0 });
    }
    let (u, s, v) = thin_svd(a.transpose()).map_err(|e| Error::decomposition(format!("SVD of the {what} regressor"), e))?;
    let rank = rank_of(&s, q, n);
    // Θᵀ = V_r S_r⁻¹ U_rᵀ Bᵀ, so Θ = B U_r S_r⁻¹ V_rᵀ.
    let u_r = u.as_ref().subcols(0, rank);
    let v_r = v.as_ref().subcols(0, rank);
    let mut bu = b * u_r; // l × rank
    for j in 0..rank {
        let inv = 1.0 / s[j];
        for i in 0..bu.nrows() {
            bu[(i, j)] *= inv;
        }
    }
    let theta = &bu * v_r.transpose();
    Ok(LeastSquares { theta, rank })
}

/// [`lstsq_rows`] for a regressor given in sample-major layout, `at` = Aᵀ
/// (N × q, one column per regressor row) and consumed: a Householder QR in
/// place, Qᵀ applied to the targets, then the minimum-norm solve through the
/// SVD of the q × q factor R (the same singular values as A, the same rank
/// tolerance). Peak memory is Aᵀ itself plus the targets, where the thin SVD
/// of Aᵀ holds U (N × q) and a copy beside it: the realisation at N = 10⁶
/// regresses on 36 rows, 288 MB each.
pub fn lstsq_cols(mut at: Mat<f64>, b: MatRef<'_, f64>, what: &str) -> Result<LeastSquares> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::householder::{
        apply_block_householder_sequence_transpose_on_the_left_in_place_scratch,
        apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj,
    };
    use faer::linalg::qr::no_pivoting::factor::{qr_in_place, qr_in_place_scratch, recommended_block_size};
    let (n, q) = at.shape();
    if b.ncols() != n {
        return Err(Error::dims(format!("{what}: targets"), format!("{n} columns"), b.ncols()));
    }
    if q == 0 {
        return Ok(LeastSquares { theta: Mat::zeros(b.nrows(), 0), rank: 0 });
    }
    if n < q || !at.as_ref().is_all_finite() {
        return lstsq_rows(at.transpose(), b, what);
    }
    let par = qr_parallelism(n, q);
    let bs = recommended_block_size::<f64>(n, q);
    let mut coeff = Mat::zeros(bs, q);
    let scratch = qr_in_place_scratch::<f64>(n, q, bs, par, Default::default());
    qr_in_place(at.as_mut(), coeff.as_mut(), par, MemStack::new(&mut MemBuffer::new(scratch)), Default::default());
    let mut c = b.transpose().to_owned();
    let scratch = apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(n, bs, c.ncols());
    apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj(
        at.as_ref(),
        coeff.as_ref(),
        faer::Conj::No,
        c.as_mut(),
        par,
        MemStack::new(&mut MemBuffer::new(scratch)),
    );
    let r = Mat::from_fn(q, q, |i, j| if i <= j { at[(i, j)] } else { 0.0 });
    drop(at);
    solve_from_r(r.as_ref(), c.as_ref().subrows(0, q), n, what)
}

/// Rows above which [`lstsq_blocks`] and [`tall_r`] reduce a tall matrix by
/// blocks. Below it the matrix is factored whole, as before the blocked
/// route existed, so problems of up to this many samples (every Monte-Carlo
/// study of the thesis's sizes) keep their results to the last bit.
pub(crate) const BLOCKED_ABOVE: usize = 1 << 15;

/// Rows per block of the blocked QR: a block of 40 columns is 640 kB, so
/// its Householder QR runs in a core's cache instead of streaming the whole
/// matrix from memory once per reflector (a 10⁶ × 36 QR took 250–330 ms
/// that way, 1.5 % of its flops' time at the GEMM rate).
const BLOCK_ROWS: usize = 2048;

/// A worker's block buffer: the full-size one it keeps (`kept`, made on
/// first use) where `shape` is `full`, else a matrix of exactly `shape`
/// in `spare`. A block is then always a matrix of its own shape, so what is
/// computed from it does not depend on which buffer held it.
pub(crate) fn block_buffer<'a>(
    kept: &'a mut Option<Mat<f64>>,
    spare: &'a mut Option<Mat<f64>>,
    shape: (usize, usize),
    full: (usize, usize),
) -> &'a mut Mat<f64> {
    if shape == full {
        kept.get_or_insert_with(|| Mat::zeros(full.0, full.1))
    } else {
        spare.insert(Mat::zeros(shape.0, shape.1))
    }
}

/// The R factor (q × q, upper triangular) of the tall `rows` × q matrix
/// whose row blocks `fill(range, block)` writes (every entry of a
/// range.len() × q block), by a tall-skinny QR: every block reduced to its
/// own R in cache, the blocks in parallel, and the R's stacked and reduced
/// once more. RᵀR is the matrix's Gram to rounding, as for one Householder
/// QR of the whole (the same singular values, and R itself up to the signs
/// of its rows). Nothing of rows × q size is held.
///
/// A worker fills its full-size blocks into one buffer of its own (a fresh
/// 2048 × 40 block per call was a fresh mapping, zeroed and page-faulted:
/// 60 % of the realisation at N = 10⁶, measured); the last, shorter block
/// gets a matrix of its own shape. Each block is factored as a matrix of
/// exactly its shape either way, so the factor is the same to the bit.
pub(crate) fn tall_r(rows: usize, q: usize, fill: impl Fn(std::ops::Range<usize>, MatMut<'_, f64>) + Sync) -> Mat<f64> {
    use rayon::prelude::*;
    let blocks = rows.div_ceil(BLOCK_ROWS);
    let parts: Vec<Mat<f64>> = (0..blocks)
        .into_par_iter()
        .map_init(
            || None::<Mat<f64>>,
            |full, b| {
                let range = b * BLOCK_ROWS..((b + 1) * BLOCK_ROWS).min(rows);
                let mut spare = None;
                let at = block_buffer(full, &mut spare, (range.len(), q), (BLOCK_ROWS, q));
                fill(range.clone(), at.as_mut());
                let kept = range.len().min(q);
                householder_qr_with(at, faer::Par::Seq);
                Mat::from_fn(kept, q, |i, j| if i <= j { at[(i, j)] } else { 0.0 })
            },
        )
        .collect();
    let total: usize = parts.iter().map(|p| p.nrows()).sum();
    let mut stacked = Mat::zeros(total, q);
    let mut at = 0;
    for p in &parts {
        stacked.as_mut().subrows_mut(at, p.nrows()).copy_from(p);
        at += p.nrows();
    }
    r_factor(stacked)
}

/// [`lstsq_cols`] for a regressor of `rows` samples built block by block:
/// `fill(range, block)` writes the regressor's rows `range` (Aᵀ's) into the
/// block's first q columns and the targets' (Bᵀ's) into its last l, every
/// entry of a range.len() × (q + l) block; `(q, l)` are given. Up to
/// [`BLOCKED_ABOVE`] rows the whole is filled and solved by [`lstsq_cols`]
/// itself; above, by the blocked QR of [Aᵀ Bᵀ] ([`tall_r`]), whose factor
/// holds R and (QᵀBᵀ)[..q], and the same solve from R. A non-finite factor
/// (a non-finite regressor) goes back to [`lstsq_cols`] on the whole.
pub(crate) fn lstsq_blocks(
    rows: usize,
    (q, l): (usize, usize),
    fill: impl Fn(std::ops::Range<usize>, MatMut<'_, f64>) + Sync,
    what: &str,
) -> Result<LeastSquares> {
    let whole = || {
        let mut aug = Mat::zeros(rows, q + l);
        fill(0..rows, aug.as_mut());
        let at = aug.as_ref().subcols(0, q).to_owned();
        lstsq_cols(at, aug.as_ref().subcols(q, l).transpose(), what)
    };
    if rows <= BLOCKED_ABOVE || rows < 2 * q {
        return whole();
    }
    let r = tall_r(rows, q + l, &fill);
    if !r.as_ref().is_all_finite() {
        return whole();
    }
    solve_from_r(r.as_ref().submatrix(0, 0, q, q), r.as_ref().submatrix(0, q, q, l), rows, what)
}

/// The minimum-norm solve of [`lstsq_cols`] from the QR factor of its
/// regressor: Aᵀ = Q R (R: q × q, `samples` rows of Aᵀ) and `qtb` =
/// (Qᵀ Bᵀ)[..q] (q × l). Through the SVD of R, with [`lstsq_cols`]'s rank
/// tolerance.
pub(crate) fn solve_from_r(r: MatRef<'_, f64>, qtb: MatRef<'_, f64>, samples: usize, what: &str) -> Result<LeastSquares> {
    let q = r.nrows();
    if q == 0 {
        return Ok(LeastSquares { theta: Mat::zeros(qtb.ncols(), 0), rank: 0 });
    }
    let (u, s, v) = thin_svd(r).map_err(|e| Error::decomposition(format!("SVD of the {what} regressor"), e))?;
    let rank = rank_of(&s, q, samples);
    // Aᵀ = Q R, R = U S Vᵀ: Θᵀ = V_r S_r⁻¹ U_rᵀ (Qᵀ Bᵀ)[..q].
    let mut w = u.as_ref().subcols(0, rank).transpose() * qtb; // rank × l
    for i in 0..rank {
        let inv = 1.0 / s[i];
        for j in 0..w.ncols() {
            w[(i, j)] *= inv;
        }
    }
    let theta = (v.as_ref().subcols(0, rank) * &w).transpose().to_owned();
    Ok(LeastSquares { theta, rank })
}

/// The upper-triangular factor R of a Householder QR of `at` (rows × q),
/// as a q × q matrix (rows below min(rows, q) zero): Aᵀ A = Rᵀ R, and the
/// QR of R stacked on another such factor is the factor of the two
/// matrices stacked (a tall-skinny QR, summed record by record).
pub(crate) fn r_factor(mut at: Mat<f64>) -> Mat<f64> {
    let (n, q) = at.shape();
    if n == 0 || q == 0 {
        return Mat::zeros(q, q);
    }
    householder_qr(&mut at);
    Mat::from_fn(q, q, |i, j| if i <= j && i < n { at[(i, j)] } else { 0.0 })
}

/// A diagonal entry of R, or a dependent column's residual, between the
/// rank tolerance τ and this multiple of it leaves a nested problem's rank
/// in doubt: [`nested_lstsq`] then hands the problems to the SVD of
/// [`lstsq_rows`].
const NESTED_CLEAR_MARGIN: f64 = 1e6;

/// A Householder QR in place: `at` holds R above its diagonal and the
/// reflectors below; the block coefficients are returned.
fn householder_qr(at: &mut Mat<f64>) -> Mat<f64> {
    let par = qr_parallelism(at.nrows(), at.ncols());
    householder_qr_with(at, par)
}

/// [`householder_qr`] with the given parallelism.
fn householder_qr_with(at: &mut Mat<f64>, par: faer::Par) -> Mat<f64> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::qr::no_pivoting::factor::{qr_in_place, qr_in_place_scratch, recommended_block_size};
    let (n, q) = at.shape();
    let bs = recommended_block_size::<f64>(n, q);
    let mut coeff = Mat::zeros(bs, q.min(n));
    let scratch = qr_in_place_scratch::<f64>(n, q, bs, par, Default::default());
    qr_in_place(at.as_mut(), coeff.as_mut(), par, MemStack::new(&mut MemBuffer::new(scratch)), Default::default());
    coeff
}

/// Qᵀ C in place for the Q of [`householder_qr`].
fn apply_qt(factors: MatRef<'_, f64>, coeff: MatRef<'_, f64>, c: &mut Mat<f64>) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::householder::{
        apply_block_householder_sequence_transpose_on_the_left_in_place_scratch,
        apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj,
    };
    let n = factors.nrows();
    let par = qr_parallelism(n, coeff.ncols());
    let scratch = apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(n, coeff.nrows(), c.ncols());
    apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj(
        factors,
        coeff,
        faer::Conj::No,
        c.as_mut(),
        par,
        MemStack::new(&mut MemBuffer::new(scratch)),
    );
}

/// Several least-squares problems that share one set of regressor columns,
/// each with the minimum-norm solution of [`lstsq_rows`]: problem
/// `(p, targets)` regresses columns `targets` of `at` (N × q, one row per
/// sample) on its leading `p` columns. The periodic methods' f nested ARX
/// regressions per phase (3.9) are these: one QR of the phase's window
/// columns instead of f SVDs of N × q regressors.
///
/// 1. Columns that depend exactly on the ones before them (noise-free
///    outputs make them: §3.9 has 23 of 104 in its first regression) are
///    found by a Cholesky of the Gram matrix that skips a column whose
///    pivot is below 1e-12 of its squared norm.
/// 2. One Householder QR of the independent columns, Q₁ R₁₁, and Qᵀ applied
///    to the dependent ones. Both findings are checked: every diagonal entry
///    of R₁₁ must exceed 10⁶·τ (`NESTED_CLEAR_MARGIN`), and every dependent
///    column's residual on the independent columns before it must stay
///    below τ, with τ = max(N, q)·ε·‖at‖_F (the tolerance of
///    [`lstsq_rows`], the Frobenius norm for σ_max). Otherwise every
///    problem goes to [`lstsq_rows`].
/// 3. For a prefix with r_p independent columns, the projection of any
///    column c on them is Q₁[.., ..r_p] R[..r_p, c] (the QR is nested), which
///    gives one least-squares solution by a triangular solve; the
///    minimum-norm one is that minus its projection on the prefix's null
///    space, spanned by e_j − (x_j's coefficients) for its dependent columns
///    j. The rank is r_p.
pub fn nested_lstsq(at: MatRef<'_, f64>, problems: &[(usize, std::ops::Range<usize>)], what: &str) -> Result<Vec<LeastSquares>> {
    let (n, q) = at.shape();
    for (p, t) in problems {
        if *p > q || t.end > q || t.start > t.end {
            return Err(Error::dims(
                format!("{what}: nested problem"),
                format!("columns within {q}"),
                format!("{p} regressors, targets {t:?}"),
            ));
        }
    }
    let fallback = || -> Result<Vec<LeastSquares>> {
        problems.iter().map(|(p, t)| lstsq_rows(at.subcols(0, *p).transpose(), at.subcols(t.start, t.len()).transpose(), what)).collect()
    };
    if n < q || q == 0 || !at.is_all_finite() {
        return fallback();
    }
    // 1. Dependent columns, by a skipping Cholesky of the Gram matrix.
    let dependent = dependent_columns(at);
    let ind_all: Vec<usize> = (0..q).filter(|&j| !dependent[j]).collect();
    let dep_all: Vec<usize> = (0..q).filter(|&j| dependent[j]).collect();
    let ri = ind_all.len();
    // 2. QR of the independent columns; Qᵀ on the dependent ones.
    let mut factors = Mat::from_fn(n, ri, |i, c| at[(i, ind_all[c])]);
    let coeff = householder_qr(&mut factors);
    let mut qt_dep = Mat::from_fn(n, dep_all.len(), |i, c| at[(i, dep_all[c])]);
    if !dep_all.is_empty() {
        apply_qt(factors.as_ref(), coeff.as_ref(), &mut qt_dep);
    }
    let tau = (n.max(q) as f64) * f64::EPSILON * at.norm_l2();
    if (0..ri).any(|i| !(factors[(i, i)].abs() >= NESTED_CLEAR_MARGIN * tau)) {
        return fallback();
    }
    // Coefficients on the independent columns (rows ..ri) of every column.
    let mut rank_before = vec![0; q];
    let mut coef = Mat::zeros(ri, q);
    let (mut a, mut b) = (0, 0);
    for j in 0..q {
        rank_before[j] = a;
        if dependent[j] {
            // Its residual on the independent columns before it.
            let residual = qt_dep.as_ref().col(b).subrows(a, n - a).norm_l2();
            if !(residual <= tau) {
                return fallback();
            }
            coef.as_mut().col_mut(j).copy_from(qt_dep.as_ref().col(b).subrows(0, ri));
            b += 1;
        } else {
            for i in 0..=a {
                coef[(i, j)] = factors[(i, a)];
            }
            a += 1;
        }
    }
    let r11 = Mat::from_fn(ri, ri, |i, c| if i <= c { factors[(i, c)] } else { 0.0 });
    let nested = Nested { dependent: &dependent, rank_before: &rank_before, coef: coef.as_ref(), r11: r11.as_ref() };
    problems.iter().map(|(p, t)| nested.solve(*p, t.clone(), what)).collect()
}

/// Column j of the regressor is dependent on the columns before it: a
/// Cholesky of the Gram matrix that skips such columns.
fn dependent_columns(at: MatRef<'_, f64>) -> Vec<bool> {
    let q = at.ncols();
    let gram = at.transpose() * at;
    let mut l = Mat::<f64>::zeros(q, q);
    let mut dependent = vec![false; q];
    for j in 0..q {
        let d = gram[(j, j)] - (0..j).map(|k| l[(j, k)] * l[(j, k)]).sum::<f64>();
        if !(d > 1e-12 * gram[(j, j)]) {
            dependent[j] = true;
            continue;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in j + 1..q {
            l[(i, j)] = (gram[(i, j)] - (0..j).map(|k| l[(i, k)] * l[(j, k)]).sum::<f64>()) / ljj;
        }
    }
    dependent
}

/// The nested QR of [`nested_lstsq`]: which columns are dependent, the rank
/// before each column, every column's coefficients on the independent ones
/// and their triangular factor.
struct Nested<'a> {
    dependent: &'a [bool],
    rank_before: &'a [usize],
    coef: MatRef<'a, f64>,
    r11: MatRef<'a, f64>,
}

impl Nested<'_> {
    /// The minimum-norm solution of the problem whose regressors are the
    /// first `p` columns and whose targets are the columns `t`.
    fn solve(&self, p: usize, t: std::ops::Range<usize>, what: &str) -> Result<LeastSquares> {
        let ind: Vec<usize> = (0..p).filter(|&j| !self.dependent[j]).collect();
        let dep: Vec<usize> = (0..p).filter(|&j| self.dependent[j]).collect();
        let rp = ind.len();
        let rhs: Vec<usize> = t.clone().chain(dep.iter().copied()).collect();
        let mut x = Mat::from_fn(rp, rhs.len(), |i, c| self.coef[(i, rhs[c])]);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(self.r11.submatrix(0, 0, rp, rp), x.as_mut(), faer::Par::Seq);
        let l = t.len();
        let mut theta = Mat::zeros(l, p);
        for (a, &j) in ind.iter().enumerate() {
            for o in 0..l {
                theta[(o, j)] = x[(a, o)];
            }
        }
        if !dep.is_empty() {
            // The prefix's null space: column b is e_j − x_j's coefficients.
            let v = Mat::from_fn(p, dep.len(), |row, b| {
                if row == dep[b] {
                    1.0
                } else if self.dependent[row] {
                    0.0
                } else {
                    -x[(self.rank_before[row], l + b)]
                }
            });
            let vtv = v.transpose() * &v;
            let chol =
                vtv.llt(faer::Side::Lower).map_err(|e| Error::decomposition(format!("{what}: null space of a nested regression"), e))?;
            use faer::prelude::Solve;
            let along = chol.solve((&theta * &v).transpose()); // d × l
            theta -= (&v * along).transpose();
        }
        Ok(LeastSquares { theta, rank: rp })
    }
}

/// The parallelism of a Householder QR of an n × q regressor (and of
/// applying its Qᵀ): the calling thread's below 2²¹ entries. faer's
/// parallel QR of a narrow matrix waits on its threads at every panel: the
/// realisation's 995 × 36 state regression took 0.95 ms on two threads
/// against 0.3 ms on one (measured), and a regressor above
/// [`BLOCKED_ABOVE`] rows goes by blocks in parallel instead.
fn qr_parallelism(n: usize, q: usize) -> faer::Par {
    if n.saturating_mul(q) < 1 << 21 {
        faer::Par::Seq
    } else {
        faer::get_global_parallelism()
    }
}

/// Below this many entries a decomposition runs on the calling thread: the
/// refinement of the periodic common basis does tens of thousands of SVDs of
/// 50 × 6 matrices, and handing each to the thread pool made it twice as
/// slow (half the time in the kernel) as running them in place.
const SEQUENTIAL_BELOW: usize = 1 << 14;

/// (U, singular values, V) of a thin SVD.
pub type ThinSvd = (Mat<f64>, Vec<f64>, Mat<f64>);

/// Thin SVD `A = U diag(s) Vᵀ` (singular values descending), sequential for
/// small matrices and with faer's global parallelism otherwise.
pub fn thin_svd(a: MatRef<'_, f64>) -> std::result::Result<ThinSvd, faer::linalg::svd::SvdError> {
    let out = faer_thin_svd(a)?;
    if svd_is_finite(&out) || !a.is_all_finite() {
        return Ok(out);
    }
    // faer's SVD can return Ok with NaN in it for a finite matrix (seen on
    // a 259 × 174 ARX regressor of the §3.9 turbine with 9 100 samples).
    // The same factorisation by another road: A = Q R, R = U_R S Vᵀ, so
    // A = (Q U_R) S Vᵀ; or of Aᵀ, with U and V swapped.
    let (m, n) = a.shape();
    if m >= n {
        let qr = a.qr();
        let (ur, s, v) = faer_thin_svd(qr.thin_R())?;
        let out = (qr.compute_thin_Q() * &ur, s, v);
        if svd_is_finite(&out) {
            return Ok(out);
        }
    }
    let (v, s, u) = faer_thin_svd(a.transpose())?;
    let out = (u, s, v);
    if svd_is_finite(&out) {
        Ok(out)
    } else {
        Err(faer::linalg::svd::SvdError::NoConvergence)
    }
}

/// faer's `Mat::thin_svd` (its own parallelism and blocking, so the
/// factors are bit for bit what they were), with [`thin_svd`]'s check: a
/// result with NaN in it is retaken by [`thin_svd`]'s other roads.
pub(crate) fn thin_svd_checked(a: MatRef<'_, f64>) -> std::result::Result<ThinSvd, faer::linalg::svd::SvdError> {
    let svd = a.thin_svd()?;
    let out = (svd.U().to_owned(), svd.S().column_vector().iter().copied().collect(), svd.V().to_owned());
    if svd_is_finite(&out) || !a.is_all_finite() {
        Ok(out)
    } else {
        thin_svd(a)
    }
}

fn svd_is_finite((u, s, v): &ThinSvd) -> bool {
    u.is_all_finite() && v.is_all_finite() && s.iter().all(|x| x.is_finite())
}

fn faer_thin_svd(a: MatRef<'_, f64>) -> std::result::Result<ThinSvd, faer::linalg::svd::SvdError> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::svd::{svd, svd_scratch, ComputeSvdVectors};
    let (m, n) = a.shape();
    let size = m.min(n);
    let par = if m * n < SEQUENTIAL_BELOW { faer::Par::Seq } else { faer::get_global_parallelism() };
    let mut u = Mat::zeros(m, size);
    let mut v = Mat::zeros(n, size);
    let mut s = faer::diag::Diag::zeros(size);
    let scratch = svd_scratch::<f64>(m, n, ComputeSvdVectors::Thin, ComputeSvdVectors::Thin, par, Default::default());
    svd(a, s.as_mut(), Some(u.as_mut()), Some(v.as_mut()), par, MemStack::new(&mut MemBuffer::new(scratch)), Default::default())?;
    let s = s.column_vector().iter().copied().collect();
    Ok((u, s, v))
}

/// Eigenvalues of a real square matrix, sorted by real part, then imaginary part.
pub fn eigenvalues(a: MatRef<'_, f64>) -> Result<Vec<c64>> {
    if a.nrows() != a.ncols() {
        return Err(Error::dims("eigenvalues", "a square matrix", format!("{}×{}", a.nrows(), a.ncols())));
    }
    if a.nrows() == 0 {
        return Ok(Vec::new());
    }
    let mut ev = a.eigenvalues().map_err(|e| Error::decomposition("eigenvalue decomposition", e))?;
    ev.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    Ok(ev)
}

/// Singular values of a matrix, largest first.
pub fn singular_values(a: MatRef<'_, f64>) -> Result<Vec<f64>> {
    if a.nrows() == 0 || a.ncols() == 0 {
        return Ok(Vec::new());
    }
    // A wide matrix through its transpose (the same singular values):
    // faer's wide path asked for scratch of the long side squared (about 1
    // GiB for a 4 × 12 000 scheduling block, measured), a tall one for
    // the short side's.
    let tall = if a.nrows() < a.ncols() { a.transpose() } else { a };
    let (rows, q) = tall.shape();
    // A long matrix's values from the R of its blocked QR (the same
    // values): the unblocked one streamed the matrix from memory at every
    // reflector (the scheduling rank check at N = 10⁶ took about 50 ms).
    if rows > BLOCKED_ABOVE && q <= 64 && tall.is_all_finite() {
        let r = tall_r(rows, q, |range, mut out| out.copy_from(tall.subrows(range.start, range.len())));
        return r.singular_values().map_err(|e| Error::decomposition("singular value decomposition", e));
    }
    tall.singular_values().map_err(|e| Error::decomposition("singular value decomposition", e))
}

/// Numerical rank of a matrix with the usual relative tolerance
/// `max(rows, cols)·ε·σ_max`.
pub fn rank(a: MatRef<'_, f64>) -> Result<usize> {
    Ok(rank_of(&singular_values(a)?, a.nrows(), a.ncols()))
}

/// How many of the singular values `s` (descending) of a rows × cols
/// matrix exceed `max(rows, cols)·ε·σ_max`: the rank rule of [`rank`] and
/// of the least-squares solves' minimum-norm truncation.
pub(crate) fn rank_of(s: &[f64], rows: usize, cols: usize) -> usize {
    let tol = (rows.max(cols) as f64) * f64::EPSILON * s.first().copied().unwrap_or(0.0);
    s.iter().take_while(|&&v| v > tol && v > 0.0).count()
}

/// Matrix exponential e^M of a square matrix by scaling and squaring with a
/// Taylor series: M is scaled by 2^-s to norm ≤ 1/2, where 18 Taylor terms
/// leave a remainder below (1/2)^19/19! ≈ 2e-23, far under f64 rounding; s
/// squarings follow. Meant for the small matrices of a model (zero-order
/// hold discretisation).
pub fn expm(m: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let n = m.nrows();
    if m.ncols() != n {
        return Err(Error::dims("matrix exponential", "a square matrix", format!("{}×{}", n, m.ncols())));
    }
    let norm = m.norm_max() * n as f64; // ≥ the induced ∞-norm
    if !norm.is_finite() {
        return Err(Error::Numerical("matrix exponential of a non-finite matrix".into()));
    }
    let s = if norm > 0.5 { (norm / 0.5).log2().ceil() as i32 } else { 0 };
    let a = faer::Scale(0.5f64.powi(s)) * m;
    let mut term = Mat::<f64>::identity(n, n);
    let mut sum = term.clone();
    for k in 1..=18 {
        term = faer::Scale(1.0 / k as f64) * (&term * &a);
        sum += &term;
    }
    for _ in 0..s {
        sum = &sum * &sum;
    }
    Ok(sum)
}

/// Zero-order-hold discretisation of ẋ = A x + B u over a sample time `dt`:
/// (e^{A dt}, ∫_0^dt e^{A s} ds) from the exponential of [[A, I], [0, 0]] dt
/// (A may be singular, e.g. with an integrator). Multiply the second factor
/// by each input matrix.
pub fn zoh(a: MatRef<'_, f64>, dt: f64) -> Result<(Mat<f64>, Mat<f64>)> {
    let n = a.nrows();
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(Error::param("sample time", format!("must be positive and finite, got {dt}")));
    }
    let big = Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => a[(i, j)] * dt,
        (true, false) if i == j - n => dt,
        _ => 0.0,
    });
    let e = expm(big.as_ref())?;
    Ok((e.as_ref().submatrix(0, 0, n, n).to_owned(), e.as_ref().submatrix(0, n, n, n).to_owned()))
}

/// A·B on the calling thread. The refinement of the periodic common basis
/// forms thousands of products of a few hundred rows and columns
/// (JᵀJ of 432 × 162 on §3.8.2); handing each to the thread pool spent
/// more time waking threads than multiplying.
pub(crate) fn mul_seq(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::zeros(a.nrows(), b.ncols());
    faer::linalg::matmul::matmul(out.as_mut(), faer::Accum::Replace, a, b, 1.0, faer::Par::Seq);
    out
}

/// Rows per band of [`lower_gram`].
const GRAM_PANEL_ROWS: usize = 24;

/// The largest Gram (rows) and block of B (entries: 8 MiB) [`lower_gram`]
/// forms by bands.
const GRAM_BANDS_MOST_ROWS: usize = 512;
const GRAM_BANDS_MOST_ENTRIES: usize = 1 << 20;

/// The lower triangle (with the diagonal) of `g` set to (`Accum::Replace`)
/// or added (`Accum::Add`) α·B·Bᵀ; the strict upper triangle is not
/// touched. The same bits as faer's triangular product
/// (`matmul::triangular::matmul` with a lower-triangular destination),
/// which it calls on large problems. On Grams of at most 512 rows whose
/// B fits 8 MiB it computes each band of 24 rows of the lower triangle
/// left of the band's diagonal block as one rectangular product (B's band
/// times the transpose of B's rows before it), and the block's lower
/// triangle by faer's triangular product, instead: every entry is the same sum over B's
/// columns, in the same order, while faer's triangular recursion ran
/// these at 81–86 % of the bands' rate on one thread (dev-2c-zen: 245 rows
/// over 995 columns 66.7 against 81.3 Gflop/s, over 256 columns 70.2
/// against 82.2) and 44–84 % on two (245 × 995: 105.4 against 139.7).
/// With `par` parallel, the bands run in parallel, each on one thread.
pub(crate) fn lower_gram(g: MatMut<'_, f64>, accum: faer::Accum, b: MatRef<'_, f64>, alpha: f64, par: faer::Par) {
    use faer::linalg::matmul::{matmul, triangular};
    let q = b.nrows();
    debug_assert!(g.nrows() == q && g.ncols() == q);
    // faer's triangular product of `dst` with the rows `b`.
    let lower = |dst: MatMut<'_, f64>, b: MatRef<'_, f64>, par: faer::Par| {
        let s = triangular::BlockStructure::Rectangular;
        triangular::matmul(dst, triangular::BlockStructure::TriangularLower, accum, b, s, b.transpose(), s, alpha, par);
    };
    if q <= GRAM_PANEL_ROWS || q > GRAM_BANDS_MOST_ROWS || q * b.ncols() > GRAM_BANDS_MOST_ENTRIES {
        return lower(g, b, par);
    }
    // Rows i.. of the band: the rectangle left of its diagonal block by one
    // product, the block's own lower triangle by faer's triangular one.
    let band = |i: usize, rows: MatMut<'_, f64>| {
        let here = b.subrows(i, rows.nrows());
        let (left, diagonal) = rows.split_at_col_mut(i);
        matmul(left, accum, here, b.subrows(0, i).transpose(), alpha, faer::Par::Seq);
        lower(diagonal.subcols_mut(0, here.nrows()), here, faer::Par::Seq);
    };
    if par.degree() > 1 {
        use rayon::prelude::*;
        g.par_row_chunks_mut(GRAM_PANEL_ROWS).enumerate().for_each(|(k, rows)| band(k * GRAM_PANEL_ROWS, rows));
    } else {
        let mut g = g;
        for i in (0..q).step_by(GRAM_PANEL_ROWS) {
            band(i, g.as_mut().subrows_mut(i, GRAM_PANEL_ROWS.min(q - i)));
        }
    }
}

/// The lower triangle (with the diagonal) of AᵀA on the calling thread;
/// the strict upper triangle is left zero. Half the flops of [`mul_seq`]
/// for the normal equations of a Cholesky that reads only the lower
/// triangle ([`cholesky_solve_seq`], faer's `llt(Side::Lower)`).
pub(crate) fn gram_lower_seq(a: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::zeros(a.ncols(), a.ncols());
    lower_gram(out.as_mut(), faer::Accum::Replace, a.transpose(), 1.0, faer::Par::Seq);
    out
}

/// The solution of A x = b by Cholesky on the calling thread (A symmetric
/// positive definite, its lower triangle read), or None where A is not
/// positive definite. For the Levenberg–Marquardt steps of a few hundred
/// unknowns, where the thread pool cost more than the factorisation.
pub(crate) fn cholesky_solve_seq(mut a: Mat<f64>, b: MatRef<'_, f64>) -> Option<Mat<f64>> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
    use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
    let n = a.nrows();
    let par = faer::Par::Seq;
    let mut buf = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, par, Default::default()));
    cholesky_in_place(a.as_mut(), Default::default(), par, MemStack::new(&mut buf), Default::default()).ok()?;
    let mut x = b.to_owned();
    solve_lower_triangular_in_place(a.as_ref(), x.as_mut(), par);
    solve_upper_triangular_in_place(a.as_ref().transpose(), x.as_mut(), par);
    Some(x)
}

/// Columns a [`times_columns`] pass holds at once, one per vector lane.
const COLUMN_LANES: usize = 4;
/// Output rows a [`times_columns`] pass sums at once (their sums stay in
/// registers: 12 × 4 lanes and one column vector in 16 AVX2 registers).
const ROW_GROUP: usize = 12;

/// out = W·Z for `cols` columns z_j of length q that `fill(j, z)` writes
/// one at a time, with W given transposed and row-major (`wt[r·rows + i]`
/// = W[i, r], so `rows` = wt.len() / q): `out` holds the result column
/// after column (rows × cols, column-major), overwritten.
///
/// Four columns go through at once, one per vector lane, and up to twelve
/// of W's rows are summed in registers, so each entry of Z is read once
/// per twelve rows and each of W's once per four columns. Every output is
/// summed over r = 0, 1, … in order from zero, exactly as
/// `for r { out[i] += W[i, r]·z[r] }` does (no fused multiply-add), so the
/// result is bit-identical to the plain loop.
pub(crate) fn times_columns(wt: &[f64], rows: usize, cols: usize, fill: &mut dyn FnMut(usize, &mut [f64]), out: &mut [f64]) {
    struct Pass<'a> {
        wt: &'a [f64],
        rows: usize,
        cols: usize,
        fill: &'a mut dyn FnMut(usize, &mut [f64]),
        out: &'a mut [f64],
    }
    impl pulp::WithSimd for Pass<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            times_columns_body(self.wt, self.rows, self.cols, self.fill, self.out)
        }
    }
    pulp::Arch::new().dispatch(Pass { wt, rows, cols, fill, out })
}

#[inline(always)]
fn times_columns_body(wt: &[f64], rows: usize, cols: usize, fill: &mut dyn FnMut(usize, &mut [f64]), out: &mut [f64]) {
    assert!(rows > 0 && wt.len().is_multiple_of(rows) && out.len() == rows * cols, "times_columns: shapes");
    // Groups of g rows, g a compile-time constant (the sums then stay in
    // registers): as few passes over the columns as twelve rows a pass
    // allow, the rows shared evenly between them.
    let passes = rows.div_ceil(ROW_GROUP);
    let g = rows.div_ceil(passes);
    macro_rules! with_group {
        ($($n:literal)*) => {
            match g {
                $($n => group_passes::<$n>(wt, rows, cols, fill, out),)*
                _ => unreachable!("a group of 1 to {ROW_GROUP} rows"),
            }
        };
    }
    with_group!(1 2 3 4 5 6 7 8 9 10 11 12)
}

/// [`times_columns_body`] in groups of G rows.
#[inline(always)]
fn group_passes<const G: usize>(wt: &[f64], rows: usize, cols: usize, fill: &mut dyn FnMut(usize, &mut [f64]), out: &mut [f64]) {
    let q = wt.len() / rows;
    let groups = rows.div_ceil(G);
    // W's rows padded with zero rows to whole groups, group after group:
    // wg[(grp·q + r)·G + i] = W[grp·G + i, r].
    let mut wg = vec![0.0; groups * q * G];
    for r in 0..q {
        for i in 0..rows {
            wg[((i / G) * q + r) * G + i % G] = wt[r * rows + i];
        }
    }
    // The block's columns, interleaved: zt[r·LANES + c] = z_c[r].
    let mut column = vec![0.0; q];
    let mut zt = vec![0.0; q * COLUMN_LANES];
    for first in (0..cols).step_by(COLUMN_LANES) {
        let width = COLUMN_LANES.min(cols - first);
        for c in 0..COLUMN_LANES {
            if c < width {
                fill(first + c, &mut column);
                for (r, v) in column.iter().enumerate() {
                    zt[r * COLUMN_LANES + c] = *v;
                }
            } else {
                for r in 0..q {
                    zt[r * COLUMN_LANES + c] = 0.0;
                }
            }
        }
        for grp in 0..groups {
            let mut acc = [[0.0f64; COLUMN_LANES]; G];
            let w = &wg[grp * q * G..(grp + 1) * q * G];
            for (z, w) in zt.chunks_exact(COLUMN_LANES).zip(w.chunks_exact(G)) {
                let z: &[f64; COLUMN_LANES] = z.try_into().expect("a lane block");
                let w: &[f64; G] = w.try_into().expect("a row group");
                for i in 0..G {
                    for t in 0..COLUMN_LANES {
                        acc[i][t] += w[i] * z[t];
                    }
                }
            }
            for c in 0..width {
                for (i, a) in acc.iter().enumerate().take(rows - grp * G) {
                    out[(first + c) * rows + grp * G + i] = a[c];
                }
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A deterministic pseudo-random matrix (xorshift), entries in (−1, 1).
    pub(crate) fn noise(rows: usize, cols: usize, seed: u64) -> Mat<f64> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        Mat::from_fn(rows, cols, |_, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
    }

    /// The nested solver agrees with the minimum-norm SVD solve of every
    /// prefix, with and without exact column dependencies (a noise-free
    /// channel's): 1e-9 relative is far above f64 rounding of these
    /// well-conditioned 200 × 24 problems and far below any real disagreement
    /// (a wrong null-space component is O(1)).
    #[test]
    fn nested_lstsq_matches_the_minimum_norm_solve() {
        for dependent in [false, true] {
            let mut at = noise(200, 24, 7);
            if dependent {
                // Column 5 = col 0 + 2 col 3, column 13 = col 2 − col 7, column 20 = 0.5 col 13 (a dependent on a dependent).
                for i in 0..200 {
                    at[(i, 5)] = at[(i, 0)] + 2.0 * at[(i, 3)];
                    at[(i, 13)] = at[(i, 2)] - at[(i, 7)];
                    at[(i, 20)] = 0.5 * at[(i, 13)];
                }
            }
            let problems = vec![(4, 4..6), (8, 8..10), (14, 15..17), (21, 21..24), (18, 5..6)];
            let nested = nested_lstsq(at.as_ref(), &problems, "test").unwrap();
            for ((p, t), ls) in problems.iter().zip(&nested) {
                let svd = lstsq_rows(at.subcols(0, *p).transpose(), at.subcols(t.start, t.len()).transpose(), "test").unwrap();
                assert_eq!(ls.rank, svd.rank, "prefix {p}, dependent {dependent}");
                let err = (&ls.theta - &svd.theta).norm_max();
                assert!(err < 1e-9 * (1.0 + svd.theta.norm_max()), "prefix {p}, dependent {dependent}: {err}");
            }
        }
    }

    /// The banded lower Gram against faer's triangular product it stands
    /// in for: the same sum over B's columns for every entry, so equal to
    /// the last bit, on one thread and on two, setting and adding (onto a
    /// nonzero matrix, with α = −1 as the pivoted Cholesky's update), for
    /// row counts that fill whole bands, leave a partial one, or take
    /// faer's route (≤ 24 or > 512 rows, or B over 8 MiB), with B stored
    /// by columns or by rows; the strict upper triangle is left as it was.
    #[test]
    fn lower_gram_equals_the_triangular_product_bit_for_bit() {
        use faer::linalg::matmul::triangular::{matmul, BlockStructure};
        let pars = [faer::Par::Seq, faer::Par::rayon(2)];
        // The last flag: B as the transpose of a stored k × q matrix (rows
        // contiguous), as the periodic basis passes Jᵀ.
        for (q, k, transposed) in [
            (20, 50, false),
            (48, 300, false),
            (245, 995, false),
            (245, 267, false),
            (101, 3000, false),
            (422, 600, false),
            (600, 40, false),
            (300, 4000, false),
            (162, 432, true),
            (245, 995, true),
        ] {
            let stored = if transposed { noise(k, q, q as u64 * 31 + k as u64) } else { noise(q, k, q as u64 * 31 + k as u64) };
            let b = if transposed { stored.transpose() } else { stored.as_ref() };
            let start = noise(q, q, 5);
            for (accum, alpha) in [(faer::Accum::Replace, 1.0), (faer::Accum::Add, -1.0)] {
                let mut want = start.clone();
                let s = BlockStructure::Rectangular;
                matmul(want.as_mut(), BlockStructure::TriangularLower, accum, b, s, b.transpose(), s, alpha, faer::Par::Seq);
                for par in pars {
                    let mut got = start.clone();
                    lower_gram(got.as_mut(), accum, b, alpha, par);
                    for j in 0..q {
                        for i in 0..q {
                            let expect = if i >= j { want[(i, j)] } else { start[(i, j)] };
                            assert_eq!(
                                got[(i, j)].to_bits(),
                                expect.to_bits(),
                                "{q} x {k} ({transposed}), {accum:?}, {par:?}: entry ({i}, {j})"
                            );
                        }
                    }
                }
            }
        }
    }

    /// The blocked W·Z against the plain loop it replaces, for row counts
    /// that fill one group, several groups and a remainder, and column
    /// counts with and without a partial lane block: the same sums in the
    /// same order, so equal to the last bit.
    #[test]
    fn times_columns_equals_the_plain_loop_bit_for_bit() {
        for (rows, q, cols) in [(1, 5, 1), (9, 422, 13), (12, 7, 4), (13, 30, 9), (30, 17, 6)] {
            let wt: Vec<f64> = (0..q * rows).map(|i| ((i * 37 % 101) as f64 - 50.0) / 7.0).collect();
            let column =
                |j: usize, z: &mut [f64]| z.iter_mut().enumerate().for_each(|(r, v)| *v = ((r * 13 + j * 29) % 17) as f64 / 3.0 - 2.5);
            let mut plain = vec![0.0; rows * cols];
            let mut z = vec![0.0; q];
            for j in 0..cols {
                column(j, &mut z);
                for (r, zr) in z.iter().enumerate() {
                    for i in 0..rows {
                        plain[j * rows + i] += wt[r * rows + i] * zr;
                    }
                }
            }
            let mut out = vec![f64::NAN; rows * cols];
            super::times_columns(&wt, rows, cols, &mut |j, z| column(j, z), &mut out);
            assert!(out.iter().zip(&plain).all(|(a, b)| a.to_bits() == b.to_bits()), "{rows} rows, {q} entries, {cols} columns");
        }
    }

    /// The blocked least squares of a long regressor against the whole
    /// one, full-rank and with an exactly dependent column (a noise-free
    /// channel's): the same rank, and Θ within 1e-10 relative. Both are
    /// backward stable QRs of the same 40 000 × 12 matrix (condition about
    /// 10 for the independent part), so they agree to about cond·ε·√rows ≈
    /// 1e-13; 1e-10 leaves room and is far below a real difference (a wrong
    /// null-space component or a dropped block is O(1)). The blocked R's
    /// Gram is the matrix's, to rounding.
    #[test]
    fn blocked_least_squares_matches_the_whole_regressor() {
        let rows = BLOCKED_ABOVE + 7_232;
        for dependent in [false, true] {
            let mut at = noise(rows, 12, 11);
            if dependent {
                for i in 0..rows {
                    at[(i, 4)] = at[(i, 1)] - 0.5 * at[(i, 9)];
                }
            }
            let b = noise(3, rows, 12) + Mat::from_fn(3, rows, |i, k| at[(k, i)] - 2.0 * at[(k, 11 - i)]);
            let whole = lstsq_cols(at.clone(), b.as_ref(), "test").unwrap();
            let blocked = lstsq_blocks(
                rows,
                (12, 3),
                |range, mut out| {
                    out.as_mut().subcols_mut(0, at.ncols()).copy_from(at.subrows(range.start, range.len()));
                    out.as_mut().subcols_mut(at.ncols(), b.nrows()).copy_from(b.subcols(range.start, range.len()).transpose());
                },
                "test",
            )
            .unwrap();
            assert_eq!(blocked.rank, whole.rank, "dependent {dependent}");
            assert_eq!(whole.rank, if dependent { 11 } else { 12 });
            let err = (&blocked.theta - &whole.theta).norm_max();
            assert!(err < 1e-10 * whole.theta.norm_max(), "dependent {dependent}: {err}");
            let r = tall_r(rows, 12, |range, mut out| out.copy_from(at.subrows(range.start, range.len())));
            let gram = at.transpose() * &at;
            let gap = (r.transpose() * &r - &gram).norm_max();
            assert!(gap < 1e-12 * gram.norm_max(), "dependent {dependent}: RᵀR off the Gram by {gap}");
        }
    }

    /// Up to the blocked threshold the blocks are joined and solved whole:
    /// bit for bit [`lstsq_cols`] (the Monte-Carlo studies' sizes keep
    /// their results).
    #[test]
    fn short_regressors_are_solved_whole() {
        let rows = 995;
        let at = noise(rows, 36, 3);
        let b = noise(4, rows, 4);
        let whole = lstsq_cols(at.clone(), b.as_ref(), "test").unwrap();
        let blocked = lstsq_blocks(
            rows,
            (36, 4),
            |range, mut out| {
                out.as_mut().subcols_mut(0, at.ncols()).copy_from(at.subrows(range.start, range.len()));
                out.as_mut().subcols_mut(at.ncols(), b.nrows()).copy_from(b.subcols(range.start, range.len()).transpose());
            },
            "test",
        )
        .unwrap();
        let (l, q) = whole.theta.shape();
        assert!((0..l).all(|i| (0..q).all(|j| whole.theta[(i, j)].to_bits() == blocked.theta[(i, j)].to_bits())));
    }
}
