//! The regularised regressions of the kernel and primal forms (thesis
//! §4.5.3): min-norm, Tikhonov with fixed or GCV-chosen λ, truncated SVD with
//! fixed or GCV-chosen rank. Knows nothing about LPV: it takes a kernel
//! matrix G (dual form, α = Y (G + λI)⁻¹) or a regressor Φ (primal form,
//! Θ = Y Φᵀ (ΦΦᵀ + λI)⁻¹, the same predictor), and targets Y.

mod gcv;
pub mod lasso;
pub mod lm;
mod reduce;
mod tridiag;

pub(crate) use tridiag::pivoted_cholesky;
pub(crate) use tridiag::reduces as gram_reduces;
pub use tridiag::{tikhonov_gcv_gram_tridiagonal, tikhonov_gcv_tridiagonal};

pub use gcv::{Spectrum, GCV_GRID_POINTS};
pub use lasso::{bpdn_gram, bpdn_gram_cv};

use crate::error::{Error, Result};
use faer::prelude::*;
use faer::{Mat, MatRef, Side};
use std::fmt;
use std::str::FromStr;

/// The penalty of a regularised regression: the first word of `--reg`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Penalty {
    /// No penalty: the minimum-norm solution; the numerical rank used is
    /// reported.
    None,
    /// Tikhonov: the squared norm of the coefficients, weighted by λ.
    Tikhonov,
    /// Truncated SVD: the directions past a rank dropped.
    Tsvd,
    /// Basis-pursuit denoising: the ℓ1 norm of the coefficients, weighted
    /// by λ (sparse coefficients; primal form only, [`lasso`]).
    Bpdn,
}

/// How the level of a penalty is chosen: λ for Tikhonov, the rank for the
/// truncated SVD (the level of [`Penalty::None`] is not read). A new rule
/// is one variant here and its choice in [`Spectrum::choose`](gcv::Spectrum::choose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Level {
    /// A given level: λ > 0 (Tikhonov) or a whole rank ≥ 1 (TSVD).
    Fixed(f64),
    /// The level that minimises generalised cross-validation (§4.5.3).
    Gcv,
    /// The corner of the L-curve: the level of maximum curvature of
    /// (log ‖residual‖, log ‖coefficients‖) (Hansen's rule, the PBSID
    /// toolbox's `lcurve`), from the same spectrum GCV uses.
    LCurve,
    /// The λ of least squared prediction error on a held-out quarter of
    /// the regression's columns (`bpdn:cv`).
    Cv,
}

impl Level {
    /// Whether the level is searched for on the spectrum (not given).
    pub fn searched(self) -> bool {
        !matches!(self, Level::Fixed(_))
    }
}

/// How the regression is regularised (`--reg`): a [`Penalty`] and the rule
/// that sets its [`Level`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Regularisation {
    /// The penalty.
    pub penalty: Penalty,
    /// How its level is chosen.
    pub level: Level,
}

impl Regularisation {
    /// No regularisation: the minimum-norm solution.
    pub const NONE: Regularisation = Regularisation { penalty: Penalty::None, level: Level::Gcv };
    /// Tikhonov with λ chosen by generalised cross-validation.
    pub const TIKHONOV_GCV: Regularisation = Regularisation { penalty: Penalty::Tikhonov, level: Level::Gcv };
    /// Truncated SVD with the rank chosen by generalised cross-validation.
    pub const TSVD_GCV: Regularisation = Regularisation { penalty: Penalty::Tsvd, level: Level::Gcv };
    /// Basis-pursuit denoising with λ chosen on a held-out quarter.
    pub const BPDN_CV: Regularisation = Regularisation { penalty: Penalty::Bpdn, level: Level::Cv };

    /// Basis-pursuit denoising with a fixed λ (> 0; `check` refuses others).
    pub const fn bpdn(lambda: f64) -> Regularisation {
        Regularisation { penalty: Penalty::Bpdn, level: Level::Fixed(lambda) }
    }

    /// Tikhonov with λ at the L-curve's corner.
    pub const TIKHONOV_LCURVE: Regularisation = Regularisation { penalty: Penalty::Tikhonov, level: Level::LCurve };
    /// Truncated SVD with the rank at the L-curve's corner.
    pub const TSVD_LCURVE: Regularisation = Regularisation { penalty: Penalty::Tsvd, level: Level::LCurve };

    /// Tikhonov with a fixed λ (> 0; `check` refuses others).
    pub const fn tikhonov(lambda: f64) -> Regularisation {
        Regularisation { penalty: Penalty::Tikhonov, level: Level::Fixed(lambda) }
    }

    /// The truncated SVD keeping `rank` directions (≥ 1; `check` refuses 0).
    pub const fn tsvd(rank: usize) -> Regularisation {
        Regularisation { penalty: Penalty::Tsvd, level: Level::Fixed(rank as f64) }
    }

    /// Whether there is no penalty.
    pub fn is_none(&self) -> bool {
        self.penalty == Penalty::None
    }

    /// A fixed λ, for Tikhonov with a given level.
    pub fn fixed_lambda(&self) -> Option<f64> {
        match (self.penalty, self.level) {
            (Penalty::Tikhonov, Level::Fixed(l)) => Some(l),
            _ => None,
        }
    }

    /// The checks of a regularisation built in code (parsing makes only
    /// valid ones): λ positive and finite, the TSVD rank a whole number ≥ 1.
    pub fn check(&self) -> Result<()> {
        match (self.penalty, self.level) {
            (Penalty::Tikhonov, Level::Fixed(l)) if !(l.is_finite() && l > 0.0) => {
                Err(Error::param("regularisation", format!("the Tikhonov λ must be a positive number, got {l}")))
            }
            (Penalty::Bpdn, Level::Fixed(l)) if !(l.is_finite() && l > 0.0) => {
                Err(Error::param("regularisation", format!("the bpdn λ must be a positive number, got {l}")))
            }
            (Penalty::Bpdn, Level::Gcv | Level::LCurve) => Err(Error::param("regularisation", "bpdn takes a λ or cv")),
            (Penalty::Tikhonov | Penalty::Tsvd, Level::Cv) => {
                Err(Error::param("regularisation", "cv is bpdn's rule; Tikhonov and TSVD take gcv or lcurve"))
            }
            (Penalty::Tsvd, Level::Fixed(k)) if !(k >= 1.0 && k.fract() == 0.0 && k.is_finite()) => {
                Err(Error::param("regularisation", "the TSVD rank must be at least 1"))
            }
            _ => Ok(()),
        }
    }
}

impl fmt::Display for Regularisation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let penalty = match self.penalty {
            Penalty::None => return write!(f, "none"),
            Penalty::Tikhonov => "tikhonov",
            Penalty::Tsvd => "tsvd",
            Penalty::Bpdn => "bpdn",
        };
        match self.level {
            Level::Fixed(x) if self.penalty == Penalty::Tsvd => write!(f, "{penalty}:{}", x as usize),
            Level::Fixed(x) => write!(f, "{penalty}:{x}"),
            Level::Gcv => write!(f, "{penalty}:gcv"),
            Level::LCurve => write!(f, "{penalty}:lcurve"),
            Level::Cv => write!(f, "{penalty}:cv"),
        }
    }
}

impl FromStr for Regularisation {
    type Err = Error;
    /// `none`, `tikhonov:VALUE`, `tikhonov:gcv`, `tikhonov:lcurve`,
    /// `tsvd:RANK`, `tsvd:gcv`, `tsvd:lcurve`, `bpdn:VALUE`, `bpdn:cv`.
    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::param(
                "regularisation",
                format!("'{s}': {why}; expected none, tikhonov:VALUE, tikhonov:gcv, tikhonov:lcurve, tsvd:RANK, tsvd:gcv or tsvd:lcurve"),
            )
        };
        match s.split_once(':') {
            None if s == "none" => Ok(Regularisation::NONE),
            Some(("tikhonov", "gcv")) => Ok(Regularisation::TIKHONOV_GCV),
            Some(("tsvd", "gcv")) => Ok(Regularisation::TSVD_GCV),
            Some(("tikhonov", "lcurve")) => Ok(Regularisation::TIKHONOV_LCURVE),
            Some(("tsvd", "lcurve")) => Ok(Regularisation::TSVD_LCURVE),
            Some(("bpdn", "cv")) => Ok(Regularisation::BPDN_CV),
            Some(("bpdn", v)) => match v.parse::<f64>() {
                Ok(l) if l.is_finite() && l > 0.0 => Ok(Regularisation::bpdn(l)),
                _ => Err(bad("λ must be a positive number")),
            },
            Some(("tikhonov", v)) => match v.parse::<f64>() {
                Ok(l) if l.is_finite() && l > 0.0 => Ok(Regularisation::tikhonov(l)),
                _ => Err(bad("λ must be a positive number")),
            },
            Some(("tsvd", v)) => match v.parse::<usize>() {
                Ok(k) if k > 0 => Ok(Regularisation::tsvd(k)),
                _ => Err(bad("the rank must be a positive integer")),
            },
            _ => Err(bad("unknown regularisation")),
        }
    }
}

/// What the regularisation chose, for the user and the model record.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SolveReport {
    /// The regularisation asked for.
    pub regularisation: String,
    /// λ used (Tikhonov).
    pub lambda: Option<f64>,
    /// Rank used (none: numerical rank; TSVD: directions kept).
    pub rank: Option<usize>,
    /// The curve the level was chosen on: (λ or rank, GCV value) over the
    /// grid searched, or (λ or rank, the L-curve's curvature κ) for the
    /// `lcurve` rule.
    pub gcv_curve: Vec<(f64, f64)>,
    /// Kernel rows kept by row selection (§4.7), when it was used.
    pub selected_rows: Option<usize>,
    /// Rank M of the low-rank factor G ≈ L Lᵀ, when the low-rank route was used.
    pub low_rank: Option<usize>,
    /// Basis-pursuit denoising: (coefficients that are zero, coefficients).
    pub zeros: Option<(usize, usize)>,
}

/// An end of the GCV grid ([`SolveReport::grid_edge`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridEdge {
    /// The most regularisation searched: λ at 10× the largest eigenvalue,
    /// or TSVD keeping one direction. The predictor is shrunk to little or
    /// nothing.
    Largest,
    /// The least: λ at 10⁻¹² of the largest eigenvalue, in effect none.
    Smallest,
}

impl SolveReport {
    /// One line: the regularisation, and the λ, rank, selected rows and
    /// low-rank factor where they apply (e.g. "tikhonov:gcv, λ = 1.2e-3").
    pub fn summary(&self) -> String {
        let mut line = self.regularisation.clone();
        if let Some(l) = self.lambda {
            line += &format!(", λ = {l:.4e}");
        }
        if let Some(k) = self.rank {
            line += &format!(", rank {k}");
        }
        if let Some(m) = self.selected_rows {
            line += &format!(", {m} kernel rows selected");
        }
        if let Some(m) = self.low_rank {
            line += &format!(", low-rank kernel of rank {m}");
        }
        if let Some((z, total)) = self.zeros {
            line += &format!(", {z} of {total} coefficients zero");
        }
        line
    }

    /// The GCV curve as one line, "λ:GCV" (or "rank:GCV") pairs; `None`
    /// where no curve was searched.
    pub fn gcv_summary(&self) -> Option<String> {
        if self.gcv_curve.is_empty() {
            return None;
        }
        let pts: Vec<String> = self.gcv_curve.iter().map(|(x, g)| format!("{x:.3e}:{g:.4e}")).collect();
        let (name, value) = if self.regularisation.ends_with(":lcurve") { ("L-curve curvature", "κ") } else { ("GCV curve", "GCV") };
        Some(format!("{name} ({}:{value}): {}", if self.lambda.is_some() { "λ" } else { "rank" }, pts.join(" ")))
    }

    /// Where the level GCV chose sits at an end of the grid it searched:
    /// λ within the grid's last step of either end, or TSVD keeping the
    /// fewest directions it could. `None` for fixed levels and interior
    /// choices.
    pub fn grid_edge(&self) -> Option<GridEdge> {
        let c = &self.gcv_curve;
        if c.len() < 3 {
            return None;
        }
        // Ascending for GCV and the L-curve, descending for bpdn's path.
        let mut levels: Vec<f64> = c.iter().map(|p| p.0).collect();
        levels.sort_by(f64::total_cmp);
        match (self.lambda, self.rank) {
            (Some(l), _) if l >= levels[levels.len() - 2] => Some(GridEdge::Largest),
            (Some(l), _) if l <= levels[1] && !self.regularisation.starts_with("bpdn") => Some(GridEdge::Smallest),
            (None, Some(k)) if k as f64 <= c[0].0 => Some(GridEdge::Largest),
            _ => None,
        }
    }

    /// The report of Tikhonov regularisation whose λ GCV chose on `curve`.
    pub(crate) fn tikhonov_gcv(lambda: f64, curve: Vec<(f64, f64)>) -> Self {
        SolveReport { lambda: Some(lambda), gcv_curve: curve, ..SolveReport::new(&Regularisation::TIKHONOV_GCV) }
    }

    /// The report of an unregularised least-squares solve of numerical rank `rank`.
    pub fn least_squares(rank: usize) -> Self {
        SolveReport {
            regularisation: "none".into(),
            lambda: None,
            rank: Some(rank),
            gcv_curve: Vec::new(),
            selected_rows: None,
            low_rank: None,
            zeros: None,
        }
    }

    fn new(reg: &Regularisation) -> Self {
        SolveReport {
            regularisation: reg.to_string(),
            lambda: None,
            rank: None,
            gcv_curve: Vec::new(),
            selected_rows: None,
            low_rank: None,
            zeros: None,
        }
    }

    /// The report of basis-pursuit denoising at λ with `zeros` of `total`
    /// coefficients zero.
    pub(crate) fn bpdn(reg: &Regularisation, lambda: f64, zeros: usize, total: usize, curve: Vec<(f64, f64)>) -> Self {
        SolveReport { lambda: Some(lambda), zeros: Some((zeros, total)), gcv_curve: curve, ..SolveReport::new(reg) }
    }
}

/// Solution of a regularised regression.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Dual: α (l × Ñ); primal: Θ (l × q).
    pub coefficients: Mat<f64>,
    /// What was chosen.
    pub report: SolveReport,
}

/// The eigendecomposition of a symmetric matrix, largest eigenvalue first
/// (negative rounding clipped to 0), eigenvectors in the columns.
pub(crate) fn symmetric_eigen(g: MatRef<'_, f64>, what: &str) -> Result<(Vec<f64>, Mat<f64>)> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
    let n = g.nrows();
    let par = decomposition_parallelism(n);
    let mut s = faer::diag::Diag::<f64>::zeros(n);
    let mut u = Mat::<f64>::zeros(n, n);
    let mut buf = MemBuffer::new(self_adjoint_evd_scratch::<f64>(n, ComputeEigenvectors::Yes, par, Default::default()));
    self_adjoint_evd(g, s.as_mut(), Some(u.as_mut()), par, MemStack::new(&mut buf), Default::default())
        .map_err(|e| Error::decomposition(format!("eigendecomposition of the {what}"), e))?;
    // The scratch (several n × n) goes before the eigenvectors are reordered.
    drop(buf);
    // faer sorts ascending; we want descending (largest first), the columns
    // reversed in place (a copy held a third n × n matrix at the peak).
    let s = s.column_vector();
    let vals: Vec<f64> = (0..n).rev().map(|i| s[i].max(0.0)).collect();
    for j in 0..n / 2 {
        faer::perm::swap_cols_idx(u.as_mut(), j, n - 1 - j);
    }
    Ok((vals, u))
}

/// Matrices smaller than this are decomposed (tridiagonalised, or
/// eigendecomposed) on one thread: there the second thread costs more in
/// synchronisation than it saves (dev-2c-zen, q = 422: the tridiagonal
/// reduction 3.2 ms on one thread against 6.9 ms on two, the
/// eigendecomposition 9.4 against 11.6 ms; from 600 on the two are even).
pub(crate) const DECOMPOSE_ALONE_BELOW: usize = 512;

/// The parallelism of a decomposition of an n × n matrix: one thread below
/// [`DECOMPOSE_ALONE_BELOW`], else faer's global setting.
pub(crate) fn decomposition_parallelism(n: usize) -> faer::Par {
    if n < DECOMPOSE_ALONE_BELOW {
        faer::Par::Seq
    } else {
        faer::get_global_parallelism()
    }
}

pub(crate) fn check_tsvd_rank(k: usize, max: usize) -> Result<()> {
    if k > max {
        return Err(Error::param("regularisation", format!("tsvd rank {k} exceeds the {max} directions available")));
    }
    Ok(())
}

/// The size n of a solve with a square n × n matrix G and a right-hand
/// side `rhs` of n columns (`what` and `rhs` name them in the error).
pub(super) fn square_system(g: MatRef<'_, f64>, y: MatRef<'_, f64>, what: &str, rhs: &str) -> Result<usize> {
    let n = g.nrows();
    if g.ncols() != n || y.ncols() != n {
        return Err(Error::dims(
            what,
            format!("G {n}×{n}, {rhs} with {n} columns"),
            format!("G {}×{}, {rhs} {}×{}", g.nrows(), g.ncols(), y.nrows(), y.ncols()),
        ));
    }
    Ok(n)
}

/// Dual (kernel) solve α = Y (G + λI)⁻¹ (eq. 4.13, C.5) for a symmetric
/// PSD kernel G (Ñ × Ñ) and targets Y (l × Ñ).
pub fn solve_dual(g: MatRef<'_, f64>, y: MatRef<'_, f64>, reg: &Regularisation) -> Result<Solution> {
    let n = square_system(g, y, "dual solve", "Y")?;
    let mut report = SolveReport::new(reg);
    if let Some(lambda) = reg.fixed_lambda() {
        let mut gl = g.to_owned();
        for i in 0..n {
            gl[(i, i)] += lambda;
        }
        let llt = gl.llt(Side::Lower).map_err(|e| Error::decomposition("Cholesky of G + λI", e))?;
        // α (G + λI) = Y  ⇔  (G + λI) αᵀ = Yᵀ.
        let alpha = llt.solve(y.transpose()).transpose().to_owned();
        report.lambda = Some(lambda);
        return Ok(Solution { coefficients: alpha, report });
    }
    if *reg == Regularisation::TIKHONOV_GCV {
        // No eigenvectors needed: the tridiagonal route (4/3 Ñ³ instead of ≳ 4Ñ³).
        return tikhonov_gcv_tridiagonal(g, y);
    }
    solve_dual_eigen(g, y, reg)
}

/// [`solve_dual`] through the full eigendecomposition G = QΛQᵀ for every
/// regularisation (the reference route: Tikhonov + GCV by the spectral
/// formula of [`Spectrum`], written out in the `gcv` module's docs).
pub fn solve_dual_eigen(g: MatRef<'_, f64>, y: MatRef<'_, f64>, reg: &Regularisation) -> Result<Solution> {
    let n = square_system(g, y, "dual solve", "Y")?;
    let mut report = SolveReport::new(reg);
    let (vals, q) = symmetric_eigen(g, "kernel matrix")?;
    let r = y * &q; // R = Y Q (l × Ñ)
    let spec = Spectrum::from_projection(&vals, &r, 0.0, 0, n);
    let weights = spec.weights(reg, &mut report)?;
    // α = Σ_j w_j R_j q_jᵀ.
    let mut rw = r;
    for j in 0..n {
        for i in 0..rw.nrows() {
            rw[(i, j)] *= weights[j];
        }
    }
    Ok(Solution { coefficients: &rw * q.transpose(), report })
}

/// Primal solve Θ = argmin ‖Y − ΘΦ‖² (+ λ‖Θ‖²) for a regressor Φ (q × Ñ):
/// the same predictor as [`solve_dual`] with G = ΦᵀΦ, computed in the q-dimensional
/// space (eigendecomposition of ΦΦᵀ).
pub fn solve_primal(phi: MatRef<'_, f64>, y: MatRef<'_, f64>, reg: &Regularisation) -> Result<Solution> {
    let n = phi.ncols();
    let mut report = SolveReport::new(reg);
    if reg.is_none() {
        let ls = crate::linalg::lstsq_rows(phi, y, "primal regression")?;
        report.rank = Some(ls.rank);
        return Ok(Solution { coefficients: ls.theta, report });
    }
    let ppt = phi * phi.transpose();
    let ypt = y * phi.transpose(); // l × q
    solve_gram(ppt.as_ref(), ypt.as_ref(), y.squared_norm_l2(), n, reg)
}

/// The primal solve from the Gram matrices alone: Θ = argmin ‖Y − ΘΦ‖² (+
/// λ‖Θ‖²) given G = ΦΦᵀ (q × q), C = YΦᵀ (l × q), the targets' energy
/// ‖Y‖²_F and the number of columns Ñ of Φ — what the streaming primal form
/// accumulates block by block, so Φ (q × Ñ) is never stored.
///
/// Every regularisation works from one eigendecomposition G = V Λ Vᵀ, the
/// nonzero spectrum of the dual kernel ΦᵀΦ, so the GCV function, λ and the
/// predictor are those of [`solve_dual`] on G = ΦᵀΦ (fixed λ: one Cholesky
/// of G + λI). The minimum-norm solution keeps the directions with Λ_j
/// above Ñ·ε·Λ_max, the dual route's tolerance: like the kernel form, this
/// works with the squared singular values of Φ.
///
/// Tikhonov + GCV takes the tridiagonal route
/// ([`tikhonov_gcv_gram_tridiagonal`]: 4/3 q³ flops instead of ≈ 9q³);
/// [`solve_gram_eigen`] is the eigendecomposition route for every
/// regularisation, the reference the tests compare it with.
pub fn solve_gram(g: MatRef<'_, f64>, c: MatRef<'_, f64>, y_energy: f64, samples: usize, reg: &Regularisation) -> Result<Solution> {
    solve_gram_with(g, c, y_energy, samples, reg, false)
}

/// [`solve_gram`]; `independent`: the Gram of a regressor whose exactly
/// dependent rows were dropped before it was formed (`kernel::Reduction`),
/// the same solution without trying Tikhonov + GCV's low-rank factor,
/// which such a Gram would show to have full rank.
pub(crate) fn solve_gram_with(
    g: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    y_energy: f64,
    samples: usize,
    reg: &Regularisation,
    independent: bool,
) -> Result<Solution> {
    if reg.penalty == Penalty::Bpdn {
        return match reg.level {
            Level::Fixed(lambda) => bpdn_gram(g, c, lambda).map(|(coefficients, report)| Solution { coefficients, report }),
            _ => Err(Error::param(
                "regularisation",
                "bpdn:cv needs the held-out columns' Gram: the primal route builds it (lasso::bpdn_gram_cv)",
            )),
        };
    }
    if *reg == Regularisation::TIKHONOV_GCV && g.nrows() > 0 && g.nrows() == g.ncols() && c.ncols() == g.nrows() {
        return tridiag::gram_tridiagonal(g, c, y_energy, samples, !independent);
    }
    solve_gram_eigen(g, c, y_energy, samples, reg)
}

/// [`solve_gram`] through the eigendecomposition G = V Λ Vᵀ for every
/// regularisation.
pub fn solve_gram_eigen(g: MatRef<'_, f64>, c: MatRef<'_, f64>, y_energy: f64, samples: usize, reg: &Regularisation) -> Result<Solution> {
    let q = square_system(g, c, "primal Gram solve", "YΦᵀ")?;
    let mut report = SolveReport::new(reg);
    if q == 0 {
        report.rank = Some(0);
        return Ok(Solution { coefficients: Mat::zeros(c.nrows(), 0), report });
    }
    if let Some(lambda) = reg.fixed_lambda() {
        let mut a = g.to_owned();
        for i in 0..q {
            a[(i, i)] += lambda;
        }
        let llt = a.llt(Side::Lower).map_err(|e| Error::decomposition("Cholesky of ΦΦᵀ + λI", e))?;
        report.lambda = Some(lambda);
        return Ok(Solution { coefficients: llt.solve(c.transpose()).transpose().to_owned(), report });
    }
    let (vals, v) = symmetric_eigen(g, "primal Gram matrix")?;
    // Dual eigenvectors q_j = Φᵀ v_j / √Λ_j, so R_j = Y q_j = (Y Φᵀ v_j)/√Λ_j.
    let ypv = c * &v; // l × q
    let tol = (q.max(samples) as f64) * f64::EPSILON * vals.first().copied().unwrap_or(0.0);
    let positive = vals.iter().take_while(|&&x| x > tol).count();
    let r = Mat::from_fn(c.nrows(), positive, |i, j| ypv[(i, j)] / vals[j].sqrt());
    let explained: f64 = r.squared_norm_l2();
    let spec = Spectrum::from_projection(&vals[..positive], &r, (y_energy - explained).max(0.0), samples.saturating_sub(positive), samples);
    let weights = spec.weights(reg, &mut report)?;
    // Θ = Σ_j w_j (YΦᵀv_j) v_jᵀ  (w_j = 1/(Λ_j+λ) or 1/Λ_j on the kept directions).
    let mut scaled = ypv.subcols(0, positive).to_owned();
    for j in 0..positive {
        for i in 0..scaled.nrows() {
            scaled[(i, j)] *= weights[j];
        }
    }
    Ok(Solution { coefficients: &scaled * v.subcols(0, positive).transpose(), report })
}

/// Dual solve α = Y (G + λI)⁻¹ for a kernel given by a low-rank factor
/// G = L Lᵀ (L: Ñ × M), in O(Ñ·M²): the nonzero spectrum comes from the
/// M × M matrix LᵀL, the null space of G contributes (1/λ)·Y P⊥ under
/// Tikhonov (Woodbury) and nothing to the minimum-norm or TSVD solutions.
/// Every regularisation and the GCV function are those of [`solve_dual`]
/// on G = L Lᵀ.
pub fn solve_dual_low_rank(l_factor: MatRef<'_, f64>, y: MatRef<'_, f64>, reg: &Regularisation) -> Result<Solution> {
    let (n, m) = (l_factor.nrows(), l_factor.ncols());
    if y.ncols() != n {
        return Err(Error::dims("low-rank dual solve: targets", format!("{n} columns"), y.ncols()));
    }
    let mut report = SolveReport::new(reg);
    let ltl = l_factor.transpose() * l_factor;
    let (vals, v) = symmetric_eigen(ltl.as_ref(), "low-rank kernel factor")?;
    let tol = (n as f64) * f64::EPSILON * vals.first().copied().unwrap_or(0.0);
    let positive = vals.iter().take_while(|&&x| x > tol).count();
    // Orthonormal eigenvectors of G on its range: Q = L W with
    // W = V₊ Λ₊^(-1/2) (column j: v_j / √Λ_j). Q (Ñ × M) is never formed:
    // every product with it goes through L and the small W, one pass over
    // L each (forming Q cost an Ñ × M matrix and most of the solve's time
    // at a million samples).
    let w = Mat::from_fn(m, positive, |i, j| v[(i, j)] / vals[j].sqrt());
    let r = (y * l_factor) * &w; // Y Q, l × positive
    let explained = r.squared_norm_l2();
    let spec = Spectrum::from_projection(&vals[..positive], &r, (y.squared_norm_l2() - explained).max(0.0), n - positive, n);
    let weights = spec.weights(reg, &mut report)?;
    // The null space of G: weight 1/λ under Tikhonov, 0 otherwise.
    let null_weight = match reg.penalty {
        Penalty::Tikhonov => 1.0 / report.lambda.expect("Tikhonov reports its λ"),
        _ => 0.0,
    };
    // α = Y Q diag(weights) Qᵀ + (1/λ)·Y (I − Q Qᵀ)
    //   = (Y Q (diag(weights) − I/λ)) Wᵀ Lᵀ + Y/λ.
    let mut rw = r;
    for j in 0..positive {
        for i in 0..rw.nrows() {
            rw[(i, j)] *= weights[j] - null_weight;
        }
    }
    let mut alpha = (&rw * w.transpose()) * l_factor.transpose();
    if null_weight != 0.0 {
        alpha += faer::Scale(null_weight) * y;
    }
    report.low_rank = Some(m);
    Ok(Solution { coefficients: alpha, report })
}
