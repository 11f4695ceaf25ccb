//! Generalised cross-validation on a spectrum (thesis §4.5.3). With
//! G = Q Λ Qᵀ and R = Y Q:
//!
//! ```text
//! GCV(λ) = Σ_j ‖R_j‖² (λ/(Λ_j+λ))²  /  ( Σ_j λ/(Λ_j+λ) )²
//! GCV(k) = Σ_{j>k} ‖R_j‖²  /  (Ñ − k)²            (truncated SVD)
//! ```
//!
//! Each λ costs O(Ñ), not a new factorisation.
//!
//! The L-curve uses the same spectrum: the residual and coefficient norms
//!
//! ```text
//! ρ²(λ) = Σ_j ‖R_j‖² (λ/(Λ_j+λ))² + ‖Y P⊥‖²      η²(λ) = Σ_j ‖R_j‖² Λ_j/(Λ_j+λ)²
//! ρ²(k) = Σ_{j>k} ‖R_j‖² + ‖Y P⊥‖²              η²(k) = Σ_{j≤k} ‖R_j‖²/Λ_j
//! ```
//!
//! (η² is ‖Θ‖² of the primal coefficients, tr αGαᵀ in the dual form), and
//! the corner is the λ of largest curvature of (½ ln ρ², ½ ln η²) in
//! t = ln λ, from the analytic first and second derivatives of ρ² and η²
//! (Hansen's L-curve rule); for TSVD, the rank where the discrete curve
//! turns most sharply (the largest signed curvature of the circle through
//! three consecutive points). Directions below the rank tolerance count as
//! null space, so the dense kernel (whose spectrum lists them at rounding
//! level), the low-rank factor and the primal Gram give the same level.

use super::{check_tsvd_rank, Level, Penalty, Regularisation, SolveReport};
use crate::error::{Error, Result};
use faer::Mat;

/// Points of the logarithmic λ grid, before refinement.
pub const GCV_GRID_POINTS: usize = 81;

/// The spectrum of a kernel and the targets' energy along it.
#[derive(Clone, Debug)]
pub struct Spectrum {
    /// Eigenvalues Λ_j, largest first (zeros included in the dual form).
    pub values: Vec<f64>,
    /// ‖R_j‖², the targets' energy along each eigenvector.
    pub energy: Vec<f64>,
    /// Energy in the null space not listed in `values` (primal form).
    pub null_energy: f64,
    /// Number of null directions not listed in `values`.
    pub null_count: usize,
    /// Ñ, the number of regression columns.
    pub samples: usize,
}

impl Spectrum {
    pub(super) fn from_projection(values: &[f64], r: &Mat<f64>, null_energy: f64, null_count: usize, samples: usize) -> Self {
        let energy = (0..values.len()).map(|j| (0..r.nrows()).map(|i| r[(i, j)].powi(2)).sum()).collect();
        Spectrum { values: values.to_vec(), energy, null_energy, null_count, samples }
    }

    fn rank_tol(&self) -> f64 {
        (self.samples as f64) * f64::EPSILON * self.values.first().copied().unwrap_or(0.0)
    }

    /// GCV(λ) for Tikhonov regularisation.
    pub fn gcv_tikhonov(&self, lambda: f64) -> f64 {
        let (mut num, mut den) = (self.null_energy, self.null_count as f64);
        for (&l, &e) in self.values.iter().zip(&self.energy) {
            let f = lambda / (l + lambda);
            num += e * f * f;
            den += f;
        }
        num / (den * den)
    }

    /// GCV(k) for a truncated SVD keeping k directions.
    pub fn gcv_tsvd(&self, k: usize) -> f64 {
        let resid: f64 = self.energy[k..].iter().sum::<f64>() + self.null_energy;
        let dof = (self.samples - k) as f64;
        resid / (dof * dof)
    }

    /// λ minimising GCV: a logarithmic grid from 1e-12·Λ_max to 10·Λ_max,
    /// then multisection refinement in log λ between the best point's
    /// neighbours. Returns (λ, curve over the grid).
    pub fn choose_lambda(&self) -> Result<(f64, Vec<(f64, f64)>)> {
        self.search_grid("GCV", &|l| self.gcv_tikhonov(l), 1.0)
    }

    /// The λ minimising `sign · value(λ)` on the logarithmic grid from
    /// 1e-12·Λ_max to 10·Λ_max, refined by multisection between the best
    /// point's neighbours ([`section_refine`]); with `value` over the grid. `rule`
    /// names the search in the error for a zero kernel.
    fn search_grid(&self, rule: &str, value: &dyn Fn(f64) -> f64, sign: f64) -> Result<(f64, Vec<(f64, f64)>)> {
        let lmax = self.values.first().copied().unwrap_or(0.0);
        if !(lmax > 0.0) {
            return Err(Error::Numerical(format!("{rule}: the kernel is zero (no excitation in the data)")));
        }
        let (lo, hi) = ((lmax * 1e-12).log10(), (lmax * 10.0).log10());
        let pts = GCV_GRID_POINTS;
        let grid: Vec<f64> = (0..pts).map(|i| lo + (hi - lo) * i as f64 / (pts - 1) as f64).collect();
        let curve: Vec<(f64, f64)> = grid.iter().map(|&g| (10f64.powf(g), value(10f64.powf(g)))).collect();
        let best = (0..pts).min_by(|&a, &b| (sign * curve[a].1).total_cmp(&(sign * curve[b].1))).unwrap();
        let f = |x: f64| sign * value(10f64.powf(x));
        let f_many = |xs: &[f64]| xs.iter().map(|&x| f(x)).collect();
        let lambda =
            section_refine(&f, &f_many, grid[best.saturating_sub(1)], grid[(best + 1).min(pts - 1)], (curve[best].0, sign * curve[best].1));
        Ok((lambda, curve))
    }

    /// Rank minimising GCV(k) over k = 1 .. min(numerical rank, Ñ − 1).
    pub fn choose_rank(&self) -> Result<(usize, Vec<(f64, f64)>)> {
        let tol = self.rank_tol();
        let kmax = self.values.iter().filter(|&&v| v > tol).count().min(self.samples - 1);
        if kmax == 0 {
            return Err(Error::Numerical("GCV: the kernel has no direction above rounding level".into()));
        }
        let curve: Vec<(f64, f64)> = (1..=kmax).map(|k| (k as f64, self.gcv_tsvd(k))).collect();
        let best = curve.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0 as usize;
        Ok((best, curve))
    }

    /// The level of the penalty by its rule: λ (Tikhonov) or the rank
    /// (TSVD), given or chosen on this spectrum, with the curve the rule
    /// searched (empty for a given level). A new rule is an arm here.
    pub fn choose(&self, penalty: Penalty, level: Level) -> Result<(f64, Vec<(f64, f64)>)> {
        match (penalty, level) {
            (_, Level::Fixed(x)) => Ok((x, Vec::new())),
            (Penalty::Tikhonov, Level::Gcv) => self.choose_lambda(),
            (Penalty::Tsvd, Level::Gcv) => self.choose_rank().map(|(k, curve)| (k as f64, curve)),
            (Penalty::Tikhonov, Level::LCurve) => self.lcurve_lambda(),
            (Penalty::Tsvd, Level::LCurve) => self.lcurve_rank().map(|(k, curve)| (k as f64, curve)),
            (Penalty::None, _) => Ok((0.0, Vec::new())),
            (Penalty::Bpdn, _) | (_, Level::Cv) => Err(Error::param(
                "regularisation",
                "bpdn and its cv rule have no spectral solution: they are solved by coordinate descent on the primal form",
            )),
        }
    }

    /// The directions above the rank tolerance, and the energy of the rest
    /// (with the null space's): the L-curve's view of the spectrum.
    fn kept(&self) -> (usize, f64) {
        let tol = self.rank_tol();
        let kept = self.values.iter().take_while(|&&v| v > tol).count();
        (kept, self.null_energy + self.energy[kept..].iter().sum::<f64>())
    }

    /// The L-curve's curvature κ(λ) in t = ln λ (see the module docs).
    pub fn lcurve_curvature(&self, lambda: f64) -> f64 {
        let (kept, rest) = self.kept();
        let (mut p, mut dp, mut ddp, mut q, mut dq, mut ddq) = (rest, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (&l, &e) in self.values[..kept].iter().zip(&self.energy[..kept]) {
            let s = l + lambda;
            let (s2, s3, s4) = (s * s, s * s * s, s * s * s * s);
            p += e * lambda * lambda / s2;
            dp += e * 2.0 * lambda * l / s3;
            ddp += e * 2.0 * l * (l - 2.0 * lambda) / s4;
            q += e * l / s2;
            dq -= e * 2.0 * l / s3;
            ddq += e * 6.0 * l / s4;
        }
        if !(p > 0.0 && q > 0.0) {
            return 0.0;
        }
        // x = ½ ln ρ², y = ½ ln η², derivatives in t = ln λ.
        let d1 = |f: f64, df: f64| lambda * df / (2.0 * f);
        let d2 = |f: f64, df: f64, ddf: f64| lambda * ((df + lambda * ddf) / (2.0 * f) - lambda * df * df / (2.0 * f * f));
        let (x1, x2, y1, y2) = (d1(p, dp), d2(p, dp, ddp), d1(q, dq), d2(q, dq, ddq));
        let speed = (x1 * x1 + y1 * y1).powf(1.5);
        if !(speed > 0.0) {
            return 0.0;
        }
        (x1 * y2 - x2 * y1) / speed
    }

    /// λ at the L-curve's corner: the largest curvature on GCV's grid (81
    /// logarithmic points from 1e-12·Λ_max to 10·Λ_max), refined by
    /// multisection search between the best point's neighbours. Returns
    /// (λ, the curvature over the grid).
    pub fn lcurve_lambda(&self) -> Result<(f64, Vec<(f64, f64)>)> {
        self.search_grid("L-curve", &|l| self.lcurve_curvature(l), -1.0)
    }

    /// The TSVD rank at the L-curve's corner: over k = 1 .. min(numerical
    /// rank, Ñ − 1), the point where (½ ln ρ²(k), ½ ln η²(k)) turns most
    /// sharply toward more regularisation (signed curvature of the circle
    /// through k − 1, k, k + 1; the ends cannot be corners). Returns (k,
    /// the curvature per k; 0 at the ends).
    pub fn lcurve_rank(&self) -> Result<(usize, Vec<(f64, f64)>)> {
        let (kept, rest) = self.kept();
        let kmax = kept.min(self.samples - 1);
        if kmax == 0 {
            return Err(Error::Numerical("L-curve: the kernel has no direction above rounding level".into()));
        }
        // ρ²(k) = rest + Σ_{j>k, j<kept} e_j, η²(k) = Σ_{j≤k} e_j/Λ_j, k = 1-based count kept.
        let tail: f64 = self.energy[..kept].iter().sum();
        let (mut explained, mut norm) = (0.0, 0.0);
        let mut points = Vec::with_capacity(kmax);
        for k in 0..kmax {
            explained += self.energy[k];
            norm += self.energy[k] / self.values[k];
            let rho = (rest + (tail - explained).max(0.0)).max(f64::MIN_POSITIVE);
            points.push((0.5 * rho.ln(), 0.5 * norm.max(f64::MIN_POSITIVE).ln()));
        }
        let mut curve: Vec<(f64, f64)> = (1..=kmax).map(|k| (k as f64, 0.0)).collect();
        for i in 1..kmax.saturating_sub(1) {
            // Walk toward more regularisation (k decreasing), as the
            // Tikhonov curve is walked with λ increasing.
            let (a, b, c) = (points[i + 1], points[i], points[i - 1]);
            let cross = (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0);
            let lengths = ((b.0 - a.0).hypot(b.1 - a.1)) * ((c.0 - b.0).hypot(c.1 - b.1)) * ((c.0 - a.0).hypot(c.1 - a.1));
            if lengths > 0.0 {
                curve[i].1 = 2.0 * cross / lengths;
            }
        }
        let best = curve.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0 as usize;
        Ok((best, curve))
    }

    /// Per-direction weights w_j so that the solution is Σ_j w_j R_j q_jᵀ,
    /// filling in the report.
    pub(super) fn weights(&self, reg: &Regularisation, report: &mut SolveReport) -> Result<Vec<f64>> {
        let tol = self.rank_tol();
        let inv_kept =
            |k: usize| -> Vec<f64> { self.values.iter().enumerate().map(|(j, &l)| if j < k && l > tol { 1.0 / l } else { 0.0 }).collect() };
        match reg.penalty {
            Penalty::Bpdn => Err(Error::param(
                "regularisation",
                "bpdn is solved by coordinate descent on the primal Gram, not on a kernel's spectrum: it needs the primal form",
            )),
            Penalty::None => {
                let rank = self.values.iter().filter(|&&v| v > tol).count();
                report.rank = Some(rank);
                Ok(inv_kept(rank))
            }
            Penalty::Tikhonov => {
                let (lambda, curve) = self.choose(reg.penalty, reg.level)?;
                report.lambda = Some(lambda);
                report.gcv_curve = curve;
                Ok(self.values.iter().map(|&l| 1.0 / (l + lambda)).collect())
            }
            Penalty::Tsvd => {
                let (k, curve) = self.choose(reg.penalty, reg.level)?;
                let k = k as usize;
                if !reg.level.searched() {
                    check_tsvd_rank(k, self.values.iter().filter(|&&v| v > tol).count())?;
                }
                report.rank = Some(k);
                report.gcv_curve = curve;
                Ok(inv_kept(k))
            }
        }
    }
}

/// Interior points per round of [`section_refine`] (the tridiagonal
/// route's lanes evaluate them side by side).
pub(super) const SECTION_POINTS: usize = 8;

/// Rounds of [`section_refine`]: each keeps 2 of the 9 intervals between
/// the bracket's ends and its points, so 9 rounds take the grid's two steps
/// (0.33 decades) to 0.33·(2/9)⁹ = 4e-7 decades, within the parabola's
/// reach (its offset is accepted up to 2e-5 decades).
const SECTION_ROUNDS: usize = 9;

/// Refinement of a GCV minimum in log10 λ over [a, b] by multisection:
/// each round evaluates [`SECTION_POINTS`] equally spaced interior points
/// at once (`f_many`) and keeps the neighbours of the best; then a
/// parabola through the best point ± h puts the vertex to ~1e-10 decades.
/// Keeps the grid's best point (λ, GCV) when the refinement does not
/// improve on it. `f` is `f_many` at one point.
pub(super) fn section_refine(f: &dyn Fn(f64) -> f64, f_many: &dyn Fn(&[f64]) -> Vec<f64>, a: f64, b: f64, best: (f64, f64)) -> f64 {
    let (mut a, mut b) = (a, b);
    let mut refined = 0.5 * (a + b);
    for _ in 0..SECTION_ROUNDS {
        let parts = (SECTION_POINTS + 1) as f64;
        let points: Vec<f64> = (1..=SECTION_POINTS).map(|i| a + (b - a) * i as f64 / parts).collect();
        let values = f_many(&points);
        let k = (0..SECTION_POINTS).min_by(|&i, &j| values[i].total_cmp(&values[j])).expect("points in every round");
        refined = points[k];
        (a, b) = (if k == 0 { a } else { points[k - 1] }, if k + 1 == SECTION_POINTS { b } else { points[k + 1] });
    }
    // A parabola through f(x ± h), h = 1e-5 decades, where the differences
    // are ~1e-10 of f (far above rounding, far below the cubic term), puts
    // the vertex to ~1e-10 decades. The step is then rescaled so that the
    // second difference is ~1e-8 of f: flat minima get a wider stencil.
    let mut h = 1e-5;
    for _ in 0..2 {
        let v = f_many(&[refined - h, refined, refined + h]);
        let (fm, f0, fp) = (v[0], v[1], v[2]);
        let curvature = fm - 2.0 * f0 + fp;
        if !(curvature > 0.0) {
            break;
        }
        let offset = h * (fm - fp) / (2.0 * curvature);
        if offset.abs() <= 2.0 * h {
            refined += offset;
        }
        h = (h * (1e-8 * f0.abs() / curvature).sqrt()).clamp(1e-7, 1e-3);
    }
    if f(refined) <= best.1 {
        10f64.powf(refined)
    } else {
        best.0
    }
}
