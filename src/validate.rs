//! Validation that says when it cannot score. A model is scored by the VAF
//! of its simulated outputs (thesis eq. 2.5), open loop from the recorded
//! inputs or, for a plant that is not stable on its own (the §3.9 turbine's
//! rotor integrator), in closed loop with the controller of the experiment
//! ([`Feedback`], u = r + F y). [`validate`] also reports what makes a
//! score meaningless ([`Problem`]): a frozen model that is unstable
//! somewhere on the data's scheduling, or a simulation that grows far beyond
//! the data or stops being finite. Such a VAF is 0 or close to it whatever
//! the model's quality, so callers should not report it as a score.

use crate::error::{Error, Result};
use crate::linalg::{mat_from_rows, mat_to_rows};
use crate::{Dataset, LpvModel};
use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A static output feedback u_k = r_k + F y_k (F: inputs × outputs), the
/// controller a closed-loop validation run was recorded with. Saved as JSON
/// (`{"format": "lpvsid-controller-1", "law": "u = r + F y", "F": rows}`).
#[derive(Clone, Debug, PartialEq)]
pub struct Feedback {
    /// The gain F (inputs × outputs).
    pub gain: Mat<f64>,
}

#[derive(Serialize, Deserialize)]
struct FeedbackFile {
    format: String,
    law: String,
    #[serde(rename = "F")]
    f: Vec<Vec<f64>>,
    inputs: usize,
    outputs: usize,
}

const CONTROLLER_FORMAT: &str = "lpvsid-controller-1";

impl Feedback {
    /// The controller as JSON.
    pub fn to_json(&self) -> String {
        let file = FeedbackFile {
            format: CONTROLLER_FORMAT.into(),
            law: "u = r + F y".into(),
            f: mat_to_rows(self.gain.as_ref()),
            inputs: self.gain.nrows(),
            outputs: self.gain.ncols(),
        };
        serde_json::to_string_pretty(&file).expect("controller serialises")
    }

    /// Reads a controller from JSON.
    pub fn from_json(text: &str) -> Result<Self> {
        let f: FeedbackFile = serde_json::from_str(text).map_err(|e| Error::ModelFormat(format!("controller: {e}")))?;
        if f.format != CONTROLLER_FORMAT {
            return Err(Error::ModelFormat(format!("controller: format '{}', expected '{CONTROLLER_FORMAT}'", f.format)));
        }
        let gain = mat_from_rows(&f.f, f.outputs, "controller F")?;
        if gain.nrows() != f.inputs || gain.ncols() != f.outputs {
            return Err(Error::ModelFormat(format!(
                "controller: F is {}×{}, the file says {} inputs × {} outputs",
                gain.nrows(),
                gain.ncols(),
                f.inputs,
                f.outputs
            )));
        }
        if let Some(v) = f.f.iter().flatten().find(|v| !v.is_finite()) {
            return Err(Error::ModelFormat(format!("controller: F holds a non-finite value {v}")));
        }
        Ok(Feedback { gain })
    }

    /// Writes the controller (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::output::save_json(path, self.to_json())
    }

    /// Reads a controller file.
    pub fn load(path: &Path) -> Result<Self> {
        crate::output::load_json(path, Feedback::from_json)
    }

    /// The excitation r = u − F y of a run recorded in closed loop with this
    /// controller.
    pub fn reference(&self, data: &Dataset) -> Result<Mat<f64>> {
        if self.gain.nrows() != data.inputs() || self.gain.ncols() != data.outputs() {
            return Err(Error::dims(
                "controller F",
                format!("{}×{} (data inputs × outputs)", data.inputs(), data.outputs()),
                format!("{}×{}", self.gain.nrows(), self.gain.ncols()),
            ));
        }
        Ok(data.u() - &self.gain * data.y())
    }
}

/// How the model is run for validation.
#[derive(Clone, Copy, Debug)]
pub enum Loop<'a> {
    /// From the recorded inputs.
    Open,
    /// In closed loop with the controller, driven by the excitation
    /// `reference` (r, inputs × samples), or, when `None`, by the excitation
    /// recovered from the recorded data, r = u − F y.
    Closed {
        /// The controller.
        feedback: &'a Feedback,
        /// The excitation, when recorded.
        reference: Option<MatRef<'a, f64>>,
    },
}

/// Why a validation's VAF does not mean anything.
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    /// A frozen model A(µ_k) has eigenvalues outside the unit circle at
    /// sample `sample` of the data's scheduling.
    Unstable {
        /// The largest |λ| over the samples checked.
        max_abs: f64,
        /// The sample where it is reached.
        sample: usize,
    },
    /// The simulated outputs grow to `ratio` times the data's largest
    /// |y_i| (output `output`, 0-based).
    Diverged {
        /// max |ŷ_i| / max |y_i|.
        ratio: f64,
        /// The output.
        output: usize,
        /// The largest |ŷ_i|.
        max_abs: f64,
    },
    /// The simulation stopped being finite at `sample`.
    NonFinite {
        /// The first sample with a non-finite state.
        sample: usize,
    },
}

/// Simulated outputs larger than this many times the data's largest |y_i|
/// count as divergent: a stable model that is merely inaccurate stays
/// within a few times the data (its VAF then says how good it is).
pub const DIVERGENCE_RATIO: f64 = 100.0;

/// A frozen model counts as unstable when its spectral radius exceeds
/// 1 + this (an integrator identified exactly on the unit circle is 1 to
/// rounding and is left to the divergence check).
pub const STABILITY_TOLERANCE: f64 = 1e-9;

/// Scheduling samples checked for frozen stability, at most (evenly spaced;
/// repeated µ values are checked once).
const STABILITY_SAMPLES: usize = 2000;

/// The result of [`validate`].
#[derive(Clone, Debug)]
pub struct Validation {
    /// VAF per output (0 where the simulation did not finish).
    pub vaf: Vec<f64>,
    /// The simulated outputs (empty when the simulation stopped being finite).
    pub y_hat: Mat<f64>,
    /// The largest spectral radius of the frozen A(µ_k) over the data's
    /// scheduling, and the sample where it is reached.
    pub spectral_radius: (f64, usize),
    /// What makes the VAF meaningless; empty when it can be trusted.
    pub problems: Vec<Problem>,
    /// Whether the model ran in closed loop.
    pub closed_loop: bool,
    /// Each experiment's VAF where the data hold several (the pooled one is
    /// [`Validation::vaf`]); empty for a single record.
    pub experiments: Vec<ExperimentScore>,
}

/// One experiment's score in a validation over several.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentScore {
    /// The experiment's name (its file), or "experiment k".
    pub name: String,
    /// VAF per output over this experiment's samples.
    pub vaf: Vec<f64>,
}

impl Validation {
    /// One line saying why the VAF is not meaningful, or `None`.
    pub fn explanation(&self) -> Option<String> {
        let what = if self.closed_loop { "in closed loop" } else { "in open loop" };
        let first = self.problems.first()?;
        let reason = match first {
            Problem::Unstable { max_abs, sample } => {
                format!("the model is unstable {what} on these data (frozen max |λ| = {} at sample {sample})", radius(*max_abs))
            }
            Problem::Diverged { ratio, output, max_abs } => {
                let frozen = if self.spectral_radius.0.is_finite() {
                    format!("; frozen max |λ| = {}", radius(self.spectral_radius.0))
                } else {
                    String::new()
                };
                format!(
                    "the model's {} simulation diverges (|ŷ{}| reaches {max_abs:.3e}, {ratio:.0} times the data's largest |y{}|{frozen})",
                    if self.closed_loop { "closed-loop" } else { "open-loop" },
                    output + 1,
                    output + 1
                )
            }
            Problem::NonFinite { sample } => format!("the model's simulation {what} stops being finite at sample {sample}"),
        };
        Some(format!("{reason}; this VAF is not meaningful"))
    }
}

/// A spectral radius for a message: six decimals near the unit circle,
/// scientific notation far from it.
pub fn radius(r: f64) -> String {
    if r < 1e3 {
        format!("{r:.6}")
    } else {
        format!("{r:.3e}")
    }
}

/// The largest spectral radius of the frozen A(µ_k) over (at most
/// `STABILITY_SAMPLES` evenly spaced) samples of the data's scheduling.
pub fn frozen_spectral_radius(model: &LpvModel, mu: MatRef<'_, f64>) -> Result<(f64, usize)> {
    let n = mu.ncols();
    if model.scheduling() == 1 || n == 0 {
        let r = model.frozen(&[])?.eigenvalues()?.iter().map(|z| z.norm()).fold(0.0, f64::max);
        return Ok((r, 0));
    }
    let step = n.div_ceil(STABILITY_SAMPLES).max(1);
    let mut seen = std::collections::HashSet::new();
    let mut best = (0.0, 0);
    for k in (0..n).step_by(step) {
        let point: Vec<f64> = (0..mu.nrows()).map(|i| mu[(i, k)]).collect();
        if !seen.insert(point.iter().map(|v| v.to_bits()).collect::<Vec<_>>()) {
            continue;
        }
        let r = model.frozen(&point)?.eigenvalues()?.iter().map(|z| z.norm()).fold(0.0, f64::max);
        if r > best.0 {
            best = (r, k);
        }
    }
    Ok(best)
}

/// The spectral radius of A and the sample where it is reached, when the
/// model is unstable and A(µ_k) is one matrix on these data (so the
/// eigenvalues decide); `None` otherwise.
pub fn decisively_unstable(model: &LpvModel, mu: MatRef<'_, f64>) -> Result<Option<(f64, usize)>> {
    if !a_is_constant(model, mu) {
        return Ok(None);
    }
    let r = frozen_spectral_radius(model, mu)?;
    Ok((r.0 > 1.0 + STABILITY_TOLERANCE).then_some(r))
}

/// Whether A(µ_k) = Σ_i µ_k^(i) A_i is one matrix over the samples: m = 1,
/// or every A_i but the first is zero and µ^(1) is constant.
fn a_is_constant(model: &LpvModel, mu: MatRef<'_, f64>) -> bool {
    let a = model.a();
    a.len() == 1 || (a[1..].iter().all(|ai| ai.norm_max() == 0.0) && (mu.ncols() == 0 || (0..mu.ncols()).all(|k| mu[(0, k)] == mu[(0, 0)])))
}

/// Checks that the data have the model's inputs and, where `with_outputs`,
/// its outputs (validation scores them; simulation needs only the inputs).
pub fn check_channels(model: &LpvModel, data: &Dataset, with_outputs: bool) -> Result<()> {
    if data.inputs() != model.inputs() {
        return Err(Error::dims("data inputs", format!("{} (as the model)", model.inputs()), data.inputs()));
    }
    if with_outputs && data.outputs() != model.outputs() {
        return Err(Error::dims("data outputs", format!("{} (as the model)", model.outputs()), data.outputs()));
    }
    Ok(())
}

/// Simulates `model` on `data` (open or closed loop) from x₀ = 0, scores
/// it by the VAF, and reports what would make that score meaningless.
pub fn validate(model: &LpvModel, data: &Dataset, how: Loop<'_>) -> Result<Validation> {
    validate_from(model, data, how, None)
}

/// [`validate`] from the initial state `x0` (zero where `None`; open loop
/// only: a closed-loop validation starts at rest). Over several
/// experiments `x0` is the first's and the others start from zero.
pub fn validate_from(model: &LpvModel, data: &Dataset, how: Loop<'_>, x0: Option<&[f64]>) -> Result<Validation> {
    let mut x0s = vec![None; data.experiments().len()];
    x0s[0] = x0.map(<[f64]>::to_vec);
    validate_each(model, data, how, &x0s)
}

/// [`validate`] over several experiments, each from its own initial state
/// (`x0s[i]` for experiment i, zero where `None`): every experiment is
/// simulated on its own (the simulation starts again at each joint) and
/// scored, and the VAF over all of them together is the pooled one
/// ([`Validation::vaf`]; each experiment's in [`Validation::experiments`]).
pub fn validate_each(model: &LpvModel, data: &Dataset, how: Loop<'_>, x0s: &[Option<Vec<f64>>]) -> Result<Validation> {
    check_channels(model, data, true)?;
    let closed_loop = matches!(how, Loop::Closed { .. });
    if x0s.len() != data.experiments().len() {
        return Err(Error::dims("validate: initial states (one per experiment)", data.experiments().len(), x0s.len()));
    }
    for x0 in x0s.iter().flatten() {
        if closed_loop {
            return Err(Error::param("x0", "an initial state is for open-loop validation; in closed loop the model starts at rest"));
        }
        if x0.len() != model.order() {
            return Err(Error::dims("validate: initial state", format!("{} values (the model's order)", model.order()), x0.len()));
        }
    }
    let sim = match how {
        Loop::Open => model.simulate_each(data, x0s),
        Loop::Closed { feedback, reference } => {
            let recovered;
            let r = match reference {
                Some(r) => {
                    if r.nrows() != data.inputs() || r.ncols() != data.samples() {
                        return Err(Error::dims(
                            "reference signal",
                            format!("{}×{} (inputs × samples of the data)", data.inputs(), data.samples()),
                            format!("{}×{}", r.nrows(), r.ncols()),
                        ));
                    }
                    r
                }
                None => {
                    recovered = feedback.reference(data)?;
                    recovered.as_ref()
                }
            };
            simulate_closed_loop_each(model, data, r, feedback)
        }
    };
    let mut problems = Vec::new();
    let spectral_radius = if closed_loop { (f64::NAN, 0) } else { frozen_spectral_radius(model, data.mu())? };
    // Frozen instability decides only where A(µ_k) is one matrix on these
    // data (an LTI model, or a constant A): an LPV system whose frozen
    // models are unstable at some µ can be stable along the scheduling it
    // runs on (Verdult's benchmark is), and is then judged by its
    // simulation.
    if spectral_radius.0 > 1.0 + STABILITY_TOLERANCE && a_is_constant(model, data.mu()) {
        problems.push(Problem::Unstable { max_abs: spectral_radius.0, sample: spectral_radius.1 });
    }
    let y_hat = match sim {
        Ok(y) => y,
        Err(Error::SimulationDiverged { sample } | Error::LoopDiverged { sample }) => {
            problems.push(Problem::NonFinite { sample });
            let experiments = Vec::new();
            return Ok(Validation {
                vaf: vec![0.0; data.outputs()],
                y_hat: Mat::zeros(0, 0),
                spectral_radius,
                problems,
                closed_loop,
                experiments,
            });
        }
        Err(e) => return Err(e),
    };
    let y = data.y();
    let mut worst: Option<Problem> = None;
    for i in 0..y.nrows() {
        let data_max = (0..y.ncols()).map(|k| y[(i, k)].abs()).fold(0.0, f64::max);
        let sim_max = (0..y_hat.ncols()).map(|k| y_hat[(i, k)].abs()).fold(0.0, f64::max);
        let ratio = sim_max / data_max.max(f64::MIN_POSITIVE);
        if ratio > DIVERGENCE_RATIO && worst.as_ref().is_none_or(|w| matches!(w, Problem::Diverged { ratio: r, .. } if ratio > *r)) {
            worst = Some(Problem::Diverged { ratio, output: i, max_abs: sim_max });
        }
    }
    problems.extend(worst);
    let vaf = crate::score::vaf(y, y_hat.as_ref())?;
    let experiments = if data.experiments().len() > 1 {
        let each = data.experiments().iter().enumerate().map(|(i, e)| {
            let (at, len) = (e.samples.start, e.samples.len());
            let vaf = crate::score::vaf(y.subcols(at, len), y_hat.as_ref().subcols(at, len))?;
            Ok(ExperimentScore { name: e.heading(i), vaf })
        });
        each.collect::<Result<Vec<_>>>()?
    } else {
        Vec::new()
    };
    Ok(Validation { vaf, y_hat, spectral_radius, problems, closed_loop, experiments })
}

/// The closed-loop simulation of every experiment on its own (each starts
/// at rest), one after the other; a divergence names the sample in the
/// whole data set.
fn simulate_closed_loop_each(model: &LpvModel, data: &Dataset, r: MatRef<'_, f64>, feedback: &Feedback) -> Result<Mat<f64>> {
    let mut y = Mat::zeros(model.outputs(), data.samples());
    for e in data.experiments() {
        let (at, len) = (e.samples.start, e.samples.len());
        let (ye, _) = model.simulate_closed_loop(r.subcols(at, len), data.mu().subcols(at, len), feedback.gain.as_ref()).map_err(
            |err| match err {
                Error::LoopDiverged { sample } => Error::LoopDiverged { sample: sample + at },
                Error::SimulationDiverged { sample } => Error::SimulationDiverged { sample: sample + at },
                other => other,
            },
        )?;
        y.as_mut().subcols_mut(at, len).copy_from(&ye);
    }
    Ok(y)
}
