//! Levenberg–Marquardt for nonlinear least squares: the one damped
//! Gauss–Newton loop behind both refinements of the periodic methods'
//! common basis (on the transformations alone and jointly with the LPV
//! matrices, each with its analytic Jacobian) and the prediction-error
//! refinement of a model.
//!
//! Each iteration solves (JᵀJ + λ·diag(JᵀJ)) s = Jᵀr by Cholesky (a
//! diagonal entry below 1e-12 counts as 1e-12) and tries θ − s. A step
//! that lowers the cost is accepted and λ shrinks; a failed Cholesky
//! multiplies λ by 10 and a step that does not lower the cost by 4. A
//! problem that gives the residuals' curvature along a step
//! ([`LmProblem::curvature`]) gets geodesic acceleration: the step grows
//! by the second-order correction a/2, and one whose correction is too
//! large to trust counts as not lowering the cost. A problem with a gauge
//! (directions along which its cost is flat, [`LmProblem::gauge`]) has
//! its steps solved in a [`GaugeFrame`]. The
//! loop stops when an accepted step lowers the cost by less than
//! [`LmSettings::relative_decrease`] of it, when the problem says it is done
//! ([`LmProblem::done`]), when no step is accepted, or after
//! [`LmSettings::max_iterations`].

use crate::error::Result;
use faer::{Mat, Side};

/// Up to this many unknowns the damped step is factored on the calling
/// thread (the refinement on T of §3.8.2: 162; the thread pool's wake-ups
/// cost more than the 1.4 Mflop of such a Cholesky).
const SEQUENTIAL_UP_TO: usize = 512;

/// The largest |a| / |s| of an accelerated step (Transtrum and Sethna's
/// bound 2|a|/|s| ≤ 0.75): beyond it the quadratic model of the path is not
/// trusted and the step counts as rejected.
pub const ACCELERATION_RATIO: f64 = 0.375;

/// A nonlinear least-squares problem in the unknowns θ.
pub trait LmProblem {
    /// The cost ‖r(θ)‖² (or any sum of squares the normal equations belong to).
    fn cost(&self, theta: &[f64]) -> Result<f64>;
    /// The cost at the start, where the problem knows it more exactly than
    /// from θ (the default evaluates [`LmProblem::cost`]).
    fn start_cost(&self, theta: &[f64]) -> Result<f64> {
        self.cost(theta)
    }
    /// The Gauss–Newton normal equations at θ: JᵀJ and Jᵀr (one column).
    /// Only JᵀJ's lower triangle (with the diagonal) needs to be filled
    /// where the problem keeps the default [`LmProblem::damped_step`].
    fn normal_equations(&self, theta: &[f64]) -> Result<(Mat<f64>, Mat<f64>)>;
    /// The step s of (JᵀJ + λ·diag(JᵀJ)) s = Jᵀr (a diagonal entry below
    /// 1e-12 counts as 1e-12), or `None` where the damped matrix is not
    /// positive definite. The default factors it whole by Cholesky; a
    /// problem with a sparse JᵀJ solves it by its structure.
    fn damped_step(&self, normal: &Mat<f64>, grad: &Mat<f64>, lambda: f64) -> Option<Mat<f64>> {
        let mut damped = normal.clone();
        for i in 0..damped.nrows() {
            damped[(i, i)] += lambda * normal[(i, i)].max(1e-12);
        }
        cholesky(damped, grad)
    }
    /// An accepted step's θ and cost, normalised where the problem has a
    /// gauge freedom (the default keeps them).
    fn accept(&self, theta: Vec<f64>, cost: f64) -> Result<(Vec<f64>, f64)> {
        Ok((theta, cost))
    }
    /// Whether the search may end at the accepted θ before it converges
    /// (the default never ends early).
    fn done(&self, _theta: &[f64]) -> bool {
        false
    }
    /// Geodesic acceleration (Transtrum & Sethna, 2012): Jᵀr″, with
    /// r″ = ∂²r(θ + t·step)/∂t² at t = 0 the residuals' second derivative
    /// along the step. The loop then tries θ − (s + a/2), with
    /// (JᵀJ + λ·diag) a = Jᵀr″ (the path's second-order term: it bends the
    /// step along a curved valley), where |a| ≤ [`ACCELERATION_RATIO`]·|s|
    /// in the damping's metric. `None` (the default): plain steps.
    fn curvature(&self, _theta: &[f64], _step: &[f64]) -> Result<Option<Mat<f64>>> {
        Ok(None)
    }
    /// The directions at θ along which the cost is flat (a gauge: the
    /// state basis of a state-space model), as the columns of a p × g
    /// matrix; the step is then kept out of them (see [`GaugeFrame`]), the
    /// problem's JᵀJ must be filled whole, and its own
    /// [`LmProblem::damped_step`] is not called (the frame solves the
    /// damped step). `None` (the default): every direction is free.
    fn gauge(&self, _theta: &[f64]) -> Result<Option<Mat<f64>>> {
        Ok(None)
    }
}

/// Why the search stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LmStop {
    /// An accepted step lowered the cost by less than the tolerance (or
    /// the problem said it was done, or the cost reached zero).
    Converged,
    /// The iteration cap.
    IterationLimit,
    /// No damped step lowered the cost.
    NoDescent,
}

/// The search's result: the last accepted θ, how many steps were
/// accepted, and why it stopped.
#[derive(Clone, Debug)]
pub struct LmTrace {
    /// The last accepted θ (the start if none was).
    pub theta: Vec<f64>,
    /// Accepted steps.
    pub steps: usize,
    /// Why it stopped.
    pub stop: LmStop,
}

/// The damping schedule and stopping rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmSettings {
    /// λ at the start.
    pub initial_lambda: f64,
    /// λ is divided by this after an accepted step ...
    pub shrink: f64,
    /// ... but not below this.
    pub min_lambda: f64,
    /// At most this many damped steps are tried per iteration ...
    pub max_tries: usize,
    /// ... while λ stays below this.
    pub max_lambda: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_decrease: f64,
    /// Iteration cap.
    pub max_iterations: usize,
}

/// The coordinates a step is solved in where the problem has a gauge:
/// scaled by D = diag(JᵀJ)^½ (Marquardt's scaling, so that the damping
/// λ·diag(JᵀJ) becomes λ·I), and restricted there to the orthogonal
/// complement Q of the gauge's directions D·T. The step is s = D⁻¹ Q z with
/// (QᵀD⁻¹JᵀJD⁻¹Q + λI) z = QᵀD⁻¹Jᵀr: the damped Gauss–Newton step with the
/// gauge's directions removed in the damping's own metric. (The undamped
/// step of the scaled problem has no part along D·T already; an orthogonal
/// complement in θ's unscaled coordinates, damped by the diagonal of the
/// rotated matrix, mixes parameters of unlike scales, and on a problem
/// weighted 10¹⁰ : 1 between outputs it led the search away from the path
/// Marquardt's steps take.)
pub struct GaugeFrame {
    /// D⁻¹'s diagonal.
    inverse_scale: Vec<f64>,
    /// Q, p × (p − rank T).
    q: Mat<f64>,
}

impl GaugeFrame {
    /// The frame of the normal matrix `normal` (filled whole) and the gauge
    /// `tangent`; `None` where the tangent is zero (no gauge to remove).
    pub fn new(normal: &Mat<f64>, tangent: &Mat<f64>) -> Result<Option<GaugeFrame>> {
        let p = normal.nrows();
        let scale: Vec<f64> = (0..p).map(|i| normal[(i, i)].max(1e-12).sqrt()).collect();
        let scaled = Mat::from_fn(p, tangent.ncols(), |i, j| scale[i] * tangent[(i, j)]);
        let (u, sv, _) =
            crate::linalg::thin_svd(scaled.as_ref()).map_err(|e| crate::error::Error::decomposition("SVD of the gauge's directions", e))?;
        let top = sv.first().copied().unwrap_or(0.0);
        let rank = sv.iter().filter(|&&v| v > 1e-10 * top).count();
        if rank == 0 {
            return Ok(None);
        }
        let full = u.as_ref().subcols(0, rank).qr().compute_Q();
        Ok(Some(GaugeFrame { inverse_scale: scale.iter().map(|d| 1.0 / d).collect(), q: full.as_ref().subcols(rank, p - rank).to_owned() }))
    }

    /// QᵀD⁻¹v of a column (or columns) in θ's coordinates.
    pub fn project(&self, v: &Mat<f64>) -> Mat<f64> {
        let scaled = Mat::from_fn(v.nrows(), v.ncols(), |i, j| self.inverse_scale[i] * v[(i, j)]);
        self.q.transpose() * scaled
    }

    /// QᵀD⁻¹ N D⁻¹Q of a normal matrix N filled whole.
    pub fn normal(&self, n: &Mat<f64>) -> Mat<f64> {
        let d = &self.inverse_scale;
        let scaled = Mat::from_fn(n.nrows(), n.ncols(), |i, j| d[i] * n[(i, j)] * d[j]);
        self.q.transpose() * scaled * &self.q
    }

    /// D⁻¹Q z: a step in the frame's coordinates, in θ's.
    pub fn lift(&self, z: &Mat<f64>) -> Mat<f64> {
        let qz = &self.q * z;
        Mat::from_fn(qz.nrows(), qz.ncols(), |i, j| self.inverse_scale[i] * qz[(i, j)])
    }

    /// z of (N + λI) z = g in the frame, or `None` where it is not positive definite.
    fn damped_step(normal: &Mat<f64>, grad: &Mat<f64>, lambda: f64) -> Option<Mat<f64>> {
        let mut damped = normal.clone();
        for i in 0..damped.nrows() {
            damped[(i, i)] += lambda;
        }
        cholesky(damped, grad)
    }
}

fn cholesky(damped: Mat<f64>, grad: &Mat<f64>) -> Option<Mat<f64>> {
    if damped.nrows() <= SEQUENTIAL_UP_TO {
        return crate::linalg::cholesky_solve_seq(damped, grad.as_ref());
    }
    use faer::prelude::*;
    damped.llt(Side::Lower).ok().map(|chol| chol.solve(grad))
}

/// Minimises the problem's cost from `start`; returns the last accepted θ.
pub fn levenberg_marquardt(problem: &impl LmProblem, start: Vec<f64>, s: &LmSettings) -> Result<Vec<f64>> {
    Ok(levenberg_marquardt_traced(problem, start, s)?.theta)
}

/// [`levenberg_marquardt`], saying how many steps it took and why it stopped.
pub fn levenberg_marquardt_traced(problem: &impl LmProblem, start: Vec<f64>, s: &LmSettings) -> Result<LmTrace> {
    let mut theta = start;
    let mut cost = problem.start_cost(&theta)?;
    let mut lambda = s.initial_lambda;
    let mut steps = 0;
    for _ in 0..s.max_iterations {
        if cost == 0.0 {
            return Ok(LmTrace { theta, steps, stop: LmStop::Converged });
        }
        let (normal, grad) = problem.normal_equations(&theta)?;
        let frame = match problem.gauge(&theta)? {
            Some(tangent) => GaugeFrame::new(&normal, &tangent)?,
            None => None,
        };
        let (normal, grad) = match &frame {
            Some(f) => (f.normal(&normal), f.project(&grad)),
            None => (normal, grad),
        };
        let solve = |rhs: &Mat<f64>, lambda: f64| match &frame {
            Some(_) => GaugeFrame::damped_step(&normal, rhs, lambda),
            None => problem.damped_step(&normal, rhs, lambda),
        };
        // The damping's metric: diag(JᵀJ), which is the identity in a
        // gauge frame's scaled coordinates.
        let norm = |v: &Mat<f64>| {
            let weight = |i: usize| if frame.is_some() { 1.0 } else { normal[(i, i)].max(1e-12) };
            (0..v.nrows()).map(|i| weight(i) * v[(i, 0)].powi(2)).sum::<f64>().sqrt()
        };
        let mut accepted = None;
        for _ in 0..s.max_tries {
            if !(lambda < s.max_lambda) {
                break;
            }
            let Some(local) = solve(&grad, lambda) else {
                lambda *= 10.0;
                continue;
            };
            // The step in θ; `local` keeps it in the frame's coordinates.
            let mut step = match &frame {
                Some(f) => f.lift(&local),
                None => local.clone(),
            };
            let plain: Vec<f64> = (0..step.nrows()).map(|i| step[(i, 0)]).collect();
            if let Some(c) = problem.curvature(&theta, &plain)? {
                let rhs = match &frame {
                    Some(f) => f.project(&c),
                    None => c,
                };
                if let Some(a) = solve(&rhs, lambda) {
                    if norm(&a) > ACCELERATION_RATIO * norm(&local) {
                        lambda *= 4.0;
                        continue;
                    }
                    let a = match &frame {
                        Some(f) => f.lift(&a),
                        None => a,
                    };
                    step += a * faer::Scale(0.5);
                }
            }
            let trial: Vec<f64> = theta.iter().enumerate().map(|(i, v)| v - step[(i, 0)]).collect();
            let c = problem.cost(&trial)?;
            if c.is_finite() && c < cost {
                let rel = (cost - c) / cost;
                (theta, cost) = problem.accept(trial, c)?;
                steps += 1;
                lambda = (lambda / s.shrink).max(s.min_lambda);
                accepted = Some(rel >= s.relative_decrease && !problem.done(&theta));
                break;
            }
            lambda *= 4.0;
        }
        match accepted {
            None => return Ok(LmTrace { theta, steps, stop: LmStop::NoDescent }),
            Some(false) => return Ok(LmTrace { theta, steps, stop: LmStop::Converged }),
            Some(true) => {}
        }
    }
    Ok(LmTrace { theta, steps, stop: LmStop::IterationLimit })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 9 × 5 Jacobian with one exact gauge direction t (J t = 0), its
    /// residuals, and t. Entries from a fixed formula, not random.
    fn gauged() -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let raw = Mat::from_fn(9, 5, |i, j| ((3 * i + 7 * j) as f64 * 0.37).sin() + if i == j { 1.0 } else { 0.0 });
        let t = Mat::from_fn(5, 1, |i, _| 1.0 + 0.5 * i as f64);
        let tt = t.squared_norm_l2();
        let j = &raw - &raw * &t * t.transpose() * faer::Scale(1.0 / tt);
        let r = Mat::from_fn(9, 1, |i, _| (i as f64 * 1.3).cos());
        (j, r, t)
    }

    fn frame_step(j: &Mat<f64>, r: &Mat<f64>, t: &Mat<f64>, lambda: f64) -> Mat<f64> {
        let normal = j.transpose() * j;
        let grad = j.transpose() * r;
        let frame = GaugeFrame::new(&normal, t).unwrap().expect("a gauge");
        let z = GaugeFrame::damped_step(&frame.normal(&normal), &frame.project(&grad), lambda).unwrap();
        frame.lift(&z)
    }

    /// Where the gauge is an exact null direction of J, the frame's step is
    /// Marquardt's step (JᵀJ + λ·diag) s = Jᵀr of the whole problem: that
    /// step has no part along D·t in the scaled coordinates, so removing the
    /// gauge there changes nothing but the conditioning. Both solved by
    /// Cholesky of 5 × 5 matrices of condition below 1e4: 1e-10 is far
    /// above their rounding.
    #[test]
    fn the_frames_step_is_marquardts_where_the_gauge_is_exact() {
        let (j, r, t) = gauged();
        let lambda = 1e-2;
        let s = frame_step(&j, &r, &t, lambda);
        let normal = j.transpose() * &j;
        let mut damped = normal.clone();
        for i in 0..5 {
            damped[(i, i)] += lambda * normal[(i, i)];
        }
        let plain = cholesky(damped, &(j.transpose() * &r)).unwrap();
        assert!((&s - &plain).norm_l2() < 1e-10 * plain.norm_l2(), "{s:?} vs {plain:?}");
        // And it is orthogonal to the gauge in the damping's metric.
        let along: f64 = (0..5).map(|i| t[(i, 0)] * normal[(i, i)] * s[(i, 0)]).sum();
        let scale = (0..5).map(|i| (t[(i, 0)] * normal[(i, i)]).abs()).sum::<f64>() * s.norm_max();
        assert!(along.abs() < 1e-12 * scale, "tᵀD²s = {along:e}");
    }

    /// Parameters in other units (θ = S θ', S diagonal over six decades)
    /// give the same step in θ: the frame is unit-free. The relative
    /// tolerance 1e-9 allows for the rounding of the scaled Cholesky
    /// (condition ~1e4) and of the SVD of the gauge.
    #[test]
    fn the_frames_step_does_not_depend_on_the_parameters_units() {
        let (j, r, t) = gauged();
        let scale = [1e-3, 1.0, 1e2, 1e3, 0.5];
        let js = Mat::from_fn(9, 5, |i, k| j[(i, k)] * scale[k]);
        let ts = Mat::from_fn(5, 1, |i, _| t[(i, 0)] / scale[i]);
        let s = frame_step(&j, &r, &t, 1e-3);
        let s_units = frame_step(&js, &r, &ts, 1e-3);
        let back = Mat::from_fn(5, 1, |i, _| s_units[(i, 0)] * scale[i]);
        assert!((&back - &s).norm_l2() < 1e-9 * s.norm_l2(), "{back:?} vs {s:?}");
    }
}
