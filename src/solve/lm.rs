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
//! large to trust counts as not lowering the cost. The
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
        if damped.nrows() <= SEQUENTIAL_UP_TO {
            return crate::linalg::cholesky_solve_seq(damped, grad.as_ref());
        }
        use faer::prelude::*;
        damped.llt(Side::Lower).ok().map(|chol| chol.solve(grad))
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
    /// An orthonormal basis Q (p × q) of the directions a step at θ may
    /// take, where the cost is flat along the others (a gauge: the state
    /// basis of a state-space model); the step is then solved in Q's
    /// coordinates, from QᵀJᵀJQ and QᵀJᵀr, whose JᵀJ must be filled whole.
    /// `None` (the default): every direction.
    fn step_basis(&self, _theta: &[f64]) -> Result<Option<Mat<f64>>> {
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
        let (mut normal, mut grad) = problem.normal_equations(&theta)?;
        let basis = problem.step_basis(&theta)?;
        if let Some(q) = &basis {
            normal = q.transpose() * &normal * q;
            grad = q.transpose() * &grad;
        }
        let mut accepted = None;
        for _ in 0..s.max_tries {
            if !(lambda < s.max_lambda) {
                break;
            }
            let Some(local) = problem.damped_step(&normal, &grad, lambda) else {
                lambda *= 10.0;
                continue;
            };
            // The step in θ; `local` keeps it in the step basis's coordinates.
            let mut step = match &basis {
                Some(q) => q * &local,
                None => local.clone(),
            };
            let plain: Vec<f64> = (0..step.nrows()).map(|i| step[(i, 0)]).collect();
            if let Some(c) = problem.curvature(&theta, &plain)? {
                let rhs = match &basis {
                    Some(q) => q.transpose() * &c,
                    None => c,
                };
                if let Some(a) = problem.damped_step(&normal, &rhs, lambda) {
                    // Both in the damping's metric diag(JᵀJ) of the step's coordinates.
                    let norm = |v: &Mat<f64>| (0..v.nrows()).map(|i| normal[(i, i)].max(1e-12) * v[(i, 0)].powi(2)).sum::<f64>().sqrt();
                    if norm(&a) > ACCELERATION_RATIO * norm(&local) {
                        lambda *= 4.0;
                        continue;
                    }
                    let a = match &basis {
                        Some(q) => q * &a,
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
