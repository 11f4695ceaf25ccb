//! Basis-pursuit denoising (ℓ1-penalised least squares, `bpdn`) from the
//! primal Gram matrices alone:
//!
//! ```text
//! Θ = argmin ½‖Y − ΘΦ‖²_F + λ Σ |Θ_ij|     with G = ΦΦᵀ, C = YΦᵀ
//! ```
//!
//! by cyclic coordinate descent on each output's row θ (the covariance
//! form: the gradient C − θG is kept and updated by one column of G when a
//! coordinate moves, so Φ is never needed), warm-started down a path of λ
//! from λ_max = max |C| (where Θ = 0) by 40 logarithmic steps to the level
//! asked for. Sparse VARX coefficients: the toolbox's `'bpdn'`. `bpdn:cv`
//! chooses λ on the path by the squared prediction error on a held-out
//! quarter of the regression's columns (the toolbox's rule), from that
//! quarter's own Gram, and refits on all columns at that λ.

use super::SolveReport;
use crate::error::{Error, Result};
use faer::{Mat, MatRef};

/// Points of the λ path from λ_max down to the level asked for (or, for
/// `cv`, to [`PATH_FLOOR`]·λ_max).
pub const PATH_POINTS: usize = 40;

/// Where the `cv` path ends, as a fraction of λ_max.
pub const PATH_FLOOR: f64 = 1e-6;

/// A sweep settles when no coefficient's contribution (|Δθ_j|·√G_jj, its
/// change in the fit's norm) is more than this fraction of the largest one.
const TOLERANCE: f64 = 1e-6;

/// Most sweeps per λ and output. Coordinate descent converges linearly at
/// a rate set by the regressors' correlation: on §4.8.1 (p = 3) it settles
/// in 30–260 sweeps down to λ ≈ 4 and needs thousands below λ ≈ 1, where
/// the cap bounds the time (then the coefficients are those of the last
/// sweep).
const MAX_SWEEPS: usize = 2_000;

/// The `cv` path stops this many points after the held-out error's
/// minimum once the error has risen at each of them.
const PAST_MINIMUM: usize = 4;

/// λ_max: the smallest λ at which Θ = 0 (the largest |C_ij|).
fn lambda_max(c: MatRef<'_, f64>) -> f64 {
    c.col_iter().flat_map(|col| col.iter().copied()).fold(0.0, |m, v| m.max(v.abs()))
}

/// Coordinate descent for one output's row at `lambda`, from `theta`
/// (warm start): sweeps over the active set (the nonzero coefficients)
/// until they settle, then one sweep over all to admit new ones, until a
/// full sweep moves nothing (glmnet's strategy). Returns the sweeps used.
fn descend(g: MatRef<'_, f64>, c: MatRef<'_, f64>, row: usize, lambda: f64, theta: &mut [f64]) -> usize {
    let q = theta.len();
    // grad_j = c_j − Σ_k G_jk θ_k.
    let mut grad: Vec<f64> = (0..q).map(|j| c[(row, j)] - (0..q).map(|k| g[(j, k)] * theta[k]).sum::<f64>()).collect();
    let sweep_over = |coords: &[usize], theta: &mut [f64], grad: &mut [f64]| -> (f64, f64) {
        let (mut moved, mut largest) = (0.0f64, 0.0f64);
        for &j in coords {
            let gjj = g[(j, j)];
            if !(gjj > 0.0) {
                continue;
            }
            let z = grad[j] + gjj * theta[j];
            let new = z.signum() * (z.abs() - lambda).max(0.0) / gjj;
            let delta = new - theta[j];
            if delta != 0.0 {
                let col = g.col(j);
                for (k, gk) in grad.iter_mut().enumerate() {
                    *gk -= col[k] * delta;
                }
                theta[j] = new;
                moved = moved.max(delta.abs() * gjj.sqrt());
            }
            largest = largest.max(new.abs() * gjj.sqrt());
        }
        (moved, largest)
    };
    let all: Vec<usize> = (0..q).collect();
    let mut sweeps = 0;
    while sweeps < MAX_SWEEPS {
        let (moved, largest) = sweep_over(&all, theta, &mut grad);
        sweeps += 1;
        if moved <= TOLERANCE * largest.max(f64::MIN_POSITIVE) {
            break;
        }
        let active: Vec<usize> = (0..q).filter(|&j| theta[j] != 0.0).collect();
        while sweeps < MAX_SWEEPS {
            let (moved, largest) = sweep_over(&active, theta, &mut grad);
            sweeps += 1;
            if moved <= TOLERANCE * largest.max(f64::MIN_POSITIVE) {
                break;
            }
        }
    }
    sweeps
}

/// Θ at `lambda` for every output, warm-started from `theta`.
fn solve_at(g: MatRef<'_, f64>, c: MatRef<'_, f64>, lambda: f64, theta: &mut Mat<f64>) {
    let q = g.nrows();
    for row in 0..c.nrows() {
        let mut t: Vec<f64> = (0..q).map(|j| theta[(row, j)]).collect();
        descend(g, c, row, lambda, &mut t);
        for (j, v) in t.into_iter().enumerate() {
            theta[(row, j)] = v;
        }
    }
}

/// The λ path from λ_max down to `last`.
fn path(lmax: f64, last: f64) -> Vec<f64> {
    let (a, b) = (lmax.ln(), last.min(lmax).ln());
    (0..PATH_POINTS).map(|i| (a + (b - a) * i as f64 / (PATH_POINTS - 1) as f64).exp()).collect()
}

fn zeros(theta: &Mat<f64>) -> usize {
    theta.col_iter().flat_map(|c| c.iter().copied()).filter(|&v| v == 0.0).count()
}

fn check(g: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Result<()> {
    if g.nrows() != g.ncols() || c.ncols() != g.nrows() {
        return Err(Error::dims(
            "bpdn: Gram and YΦᵀ",
            format!("{0}×{0} and l×{0}", g.nrows()),
            format!("{}×{} and {}×{}", g.nrows(), g.ncols(), c.nrows(), c.ncols()),
        ));
    }
    Ok(())
}

/// ℓ1-penalised least squares at a given λ (> 0), down the warm-started
/// path. The report gives λ and the number of coefficients that are zero.
pub fn bpdn_gram(g: MatRef<'_, f64>, c: MatRef<'_, f64>, lambda: f64) -> Result<(Mat<f64>, SolveReport)> {
    check(g, c)?;
    let mut theta = Mat::zeros(c.nrows(), g.nrows());
    let lmax = lambda_max(c);
    if lmax > lambda {
        for l in path(lmax, lambda) {
            solve_at(g, c, l, &mut theta);
        }
    }
    let report = SolveReport::bpdn(&super::Regularisation::bpdn(lambda), lambda, zeros(&theta), theta.nrows() * theta.ncols(), Vec::new());
    Ok((theta, report))
}

/// ℓ1-penalised least squares with λ chosen on the path by the held-out
/// columns' squared prediction error ‖Y_h − ΘΦ_h‖² = ‖Y_h‖² − 2 tr ΘC_hᵀ +
/// tr ΘG_hΘᵀ (from their Gram `g_held`, `c_held`, `y_held`), the path fitted
/// on the other columns (`g_fit`, `c_fit`); then refitted on all of them.
/// The report's curve holds (λ, held-out error) along the path.
pub fn bpdn_gram_cv(
    g_fit: MatRef<'_, f64>,
    c_fit: MatRef<'_, f64>,
    g_held: MatRef<'_, f64>,
    c_held: MatRef<'_, f64>,
    y_held: f64,
) -> Result<(Mat<f64>, SolveReport)> {
    check(g_fit, c_fit)?;
    check(g_held, c_held)?;
    let lmax = lambda_max(c_fit);
    if !(lmax > 0.0) {
        return Err(Error::Numerical("bpdn: the regressors carry nothing of the targets (YΦᵀ = 0)".into()));
    }
    let mut theta = Mat::zeros(c_fit.nrows(), g_fit.nrows());
    let mut curve = Vec::with_capacity(PATH_POINTS);
    for l in path(lmax, PATH_FLOOR * lmax) {
        solve_at(g_fit, c_fit, l, &mut theta);
        let cross: f64 = (0..theta.nrows()).map(|i| (0..theta.ncols()).map(|j| theta[(i, j)] * c_held[(i, j)]).sum::<f64>()).sum();
        let tg = &theta * g_held;
        let quad: f64 = (0..theta.nrows()).map(|i| (0..theta.ncols()).map(|j| tg[(i, j)] * theta[(i, j)]).sum::<f64>()).sum();
        curve.push((l, (y_held - 2.0 * cross + quad).max(0.0)));
        let best = curve.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let rising = curve.len() > PAST_MINIMUM
            && curve[curve.len() - PAST_MINIMUM - 1..].windows(2).all(|w| w[1].1 > w[0].1)
            && curve[curve.len() - 1].1 > best;
        if rising {
            break;
        }
    }
    let (lambda, _) = curve.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1)).expect("a non-empty path");
    let (g, c) = (g_fit + g_held, c_fit + c_held);
    let (theta, mut report) = bpdn_gram(g.as_ref(), c.as_ref(), lambda)?;
    report.regularisation = super::Regularisation::BPDN_CV.to_string();
    report.gcv_curve = curve;
    Ok((theta, report))
}
