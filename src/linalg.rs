//! Small dense linear-algebra helpers on top of faer: conversions between
//! faer matrices and arrays of rows (the JSON and slice layout), the
//! minimum-norm least-squares solve used by every regression, and
//! eigenvalues. Owns no algorithm of the thesis.

use crate::error::{Error, Result};
use faer::{c64, Mat, MatRef};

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
    let smax = if !s.is_empty() { s[0] } else { 0.0 };
    let tol = (q.max(n) as f64) * f64::EPSILON * smax;
    let rank = (0..s.len()).take_while(|&i| s[i] > tol && s[i] > 0.0).count();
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
    let par = if n * q < SEQUENTIAL_BELOW { faer::Par::Seq } else { faer::get_global_parallelism() };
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
    let (u, s, v) = thin_svd(r.as_ref()).map_err(|e| Error::decomposition(format!("SVD of the {what} regressor"), e))?;
    let smax = s.first().copied().unwrap_or(0.0);
    let tol = (q.max(n) as f64) * f64::EPSILON * smax;
    let rank = (0..s.len()).take_while(|&i| s[i] > tol && s[i] > 0.0).count();
    // Aᵀ = Q R, R = U S Vᵀ: Θᵀ = V_r S_r⁻¹ U_rᵀ (Qᵀ Bᵀ)[..q].
    let mut w = u.as_ref().subcols(0, rank).transpose() * c.as_ref().subrows(0, q); // rank × l
    for i in 0..rank {
        let inv = 1.0 / s[i];
        for j in 0..w.ncols() {
            w[(i, j)] *= inv;
        }
    }
    let theta = (v.as_ref().subcols(0, rank) * &w).transpose().to_owned();
    Ok(LeastSquares { theta, rank })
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
    tall.singular_values().map_err(|e| Error::decomposition("singular value decomposition", e))
}

/// Numerical rank of a matrix with the usual relative tolerance
/// `max(rows, cols)·ε·σ_max`.
pub fn rank(a: MatRef<'_, f64>) -> Result<usize> {
    let s = singular_values(a)?;
    let smax = s.first().copied().unwrap_or(0.0);
    let tol = (a.nrows().max(a.ncols()) as f64) * f64::EPSILON * smax;
    Ok(s.iter().filter(|&&v| v > tol && v > 0.0).count())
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
