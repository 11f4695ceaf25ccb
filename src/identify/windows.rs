//! The past window chosen from the data (`--past auto`).
//!
//! The criterion, computed from the identification data only: the record
//! is split into a fold (the first three quarters) and a held-out tail (the
//! last quarter; of data with several experiments, the last quarter of
//! each experiment, so every experiment is in both). For every candidate p the model is identified on the
//! fold with the user's other parameters (f = p, or the f given), and
//! scored on the tail by the mean over outputs of the VAF of its noise-free
//! simulation, started from the state estimated on the tail
//! ([`LpvModel::estimate_initial_states`](crate::LpvModel::estimate_initial_states):
//! the tail begins mid-run; each experiment's tail from its own state). Where no candidate's simulation stays finite
//! (an unstable plant, closed-loop data) the one-step prediction's VAF is
//! the score instead. The highest score wins and the model is then
//! identified on the whole record with that p. A refinement the parameters
//! ask for runs only on the final identification.
//!
//! Before any work every candidate is priced on the whole record by the
//! planner; one that does not fit the memory limit, or the data, is skipped
//! and the reason kept.

use super::params::{ParamGuard, Params, Variant};
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::refine::Refinement;

/// The candidates of `--past auto`: p = 2 … 8.
pub const AUTO_PAST: std::ops::RangeInclusive<usize> = 2..=8;

/// The share of the record held out to score the candidates.
pub const HELD_OUT: f64 = 0.25;

/// How the candidates were scored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WindowCriterion {
    /// The held-out tail's simulation VAF, from the estimated state.
    Simulation,
    /// The held-out tail's one-step prediction VAF (no candidate's
    /// simulation stayed finite).
    Prediction,
}

impl std::fmt::Display for WindowCriterion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            WindowCriterion::Simulation => "held-out simulation VAF",
            WindowCriterion::Prediction => "held-out one-step prediction VAF",
        })
    }
}

/// One candidate window and what it scored.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowCandidate {
    /// Past window p.
    pub past: usize,
    /// Future window f.
    pub future: usize,
    /// The held-out VAF per output by the criterion used (empty when the
    /// candidate was skipped).
    pub vaf: Vec<f64>,
    /// Why the candidate was skipped or scored 0, if it was.
    pub note: Option<String>,
}

impl WindowCandidate {
    /// The score: the mean of [`WindowCandidate::vaf`] (`None` when skipped).
    pub fn score(&self) -> Option<f64> {
        (!self.vaf.is_empty()).then(|| self.vaf.iter().sum::<f64>() / self.vaf.len() as f64)
    }
}

/// The window [`choose_past`] chose, with every candidate's score.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowChoice {
    /// The chosen past window.
    pub past: usize,
    /// The chosen future window.
    pub future: usize,
    /// How the candidates were scored.
    pub criterion: WindowCriterion,
    /// Every candidate, in the order tried.
    pub candidates: Vec<WindowCandidate>,
    /// Samples the fold and the held-out tail had (over all experiments).
    pub split: (usize, usize),
    /// The experiments the split cut (each one's last quarter held out).
    pub experiments: usize,
}

/// The past window parameters hold until [`choose_past`] sets it: the
/// first candidate, or a given f where that is larger (the PBSIDopt
/// variants need f ≤ p, and the parameters are checked before the choice).
pub fn placeholder_past(future: Option<usize>) -> usize {
    (*AUTO_PAST.start()).max(future.unwrap_or(0))
}

impl WindowChoice {
    /// Sets the chosen windows in `params`.
    pub fn apply(&self, params: &mut Params) {
        let w = params.windows_mut();
        (w.past, w.future) = (self.past, self.future);
    }

    /// One line per candidate and one for the choice.
    pub fn summary(&self) -> Vec<String> {
        let of_each = if self.experiments > 1 { format!(" of each of the {} experiments", self.experiments) } else { String::new() };
        let mut out = vec![format!(
            "past window: {} by the {} (identified on the first three quarters{of_each}, {} samples, scored on the rest, {}):",
            self.past, self.criterion, self.split.0, self.split.1
        )];
        for c in &self.candidates {
            let mark = if c.past == self.past && c.future == self.future { " ←" } else { "" };
            let line = match c.score() {
                Some(s) => {
                    let per: Vec<String> = c.vaf.iter().map(|v| format!("{v:.3}")).collect();
                    format!("  p = {}, f = {}: {s:.3} % (outputs {}){mark}", c.past, c.future, per.join(" / "))
                }
                None => format!("  p = {}, f = {}: skipped", c.past, c.future),
            };
            out.push(match &c.note {
                Some(n) => format!("{line}: {n}"),
                None => line,
            });
        }
        out
    }
}

/// Chooses the past window p among `candidates` by the criterion of the
/// module docs, with f = p (`future = None`) or the given f (candidates with
/// p < f are skipped for the PBSIDopt variants, which need f ≤ p). Returns
/// the choice; the caller identifies on the whole record with it.
pub fn choose_past(data: &Dataset, params: &Params, candidates: &[usize], future: Option<usize>) -> Result<WindowChoice> {
    let (fold, tail) = hold_out(data)?;
    let (split, held) = (fold.samples(), tail.samples());
    let opt = params.method().variant() == Variant::Opt;
    let bind = |p: &Params, on: &Dataset| p.check()?.bind(on);
    let mut tried = Vec::new();
    for &p in candidates {
        let f = future.unwrap_or(p);
        let mut candidate = WindowCandidate { past: p, future: f, vaf: Vec::new(), note: None };
        if opt && f > p {
            candidate.note = Some(format!("f = {f} > p (the PBSIDopt variants need f ≤ p)"));
            tried.push((candidate, None));
            continue;
        }
        let mut whole = params.clone();
        whole.windows_mut().past = p;
        whole.windows_mut().future = f;
        // Priced on the whole record: the final identification must fit.
        if let Err(e) = bind(&whole, data) {
            candidate.note = Some(e.to_string());
            tried.push((candidate, None));
            continue;
        }
        let mut on_fold = whole;
        on_fold.common_mut().refine.criterion = Refinement::None;
        match bind(&on_fold, &fold).and_then(|problem| problem.identify()) {
            Ok(id) => tried.push((candidate, Some(id.model))),
            Err(e) => {
                candidate.note = Some(format!("on the fold: {e}"));
                tried.push((candidate, None));
            }
        }
    }
    let score = |model: &crate::LpvModel, criterion: WindowCriterion| -> Result<Vec<f64>> {
        let y_hat = match criterion {
            WindowCriterion::Simulation => {
                let x0s = match model.estimate_initial_states(&tail) {
                    Ok(each) => each.into_iter().map(|e| Some(e.x0)).collect(),
                    Err(_) => vec![None; tail.experiments().len()],
                };
                model.simulate_each(&tail, &x0s)?
            }
            WindowCriterion::Prediction => model.predict(&tail, None)?,
        };
        if let Some(k) = (0..y_hat.ncols()).find(|&k| (0..y_hat.nrows()).any(|i| !y_hat[(i, k)].is_finite())) {
            return Err(Error::SimulationDiverged { sample: k });
        }
        crate::score::vaf(tail.y(), y_hat.as_ref())
    };
    // Each model is simulated once; the prediction is scored only where no
    // model simulates.
    let simulated: Vec<Option<Result<Vec<f64>>>> =
        tried.iter().map(|(_, m)| m.as_ref().map(|m| score(m, WindowCriterion::Simulation))).collect();
    let criterion =
        if simulated.iter().any(|r| matches!(r, Some(Ok(_)))) { WindowCriterion::Simulation } else { WindowCriterion::Prediction };
    let mut scored = Vec::with_capacity(tried.len());
    for ((mut c, model), simulation) in tried.into_iter().zip(simulated) {
        let result = match (model, criterion) {
            (None, _) => None,
            (Some(_), WindowCriterion::Simulation) => simulation,
            (Some(m), WindowCriterion::Prediction) => Some(score(&m, criterion)),
        };
        match result {
            Some(Ok(v)) => c.vaf = v,
            Some(Err(e)) => {
                c.vaf = vec![0.0; data.outputs()];
                c.note = Some(format!("scored 0: {e}"));
            }
            None => {}
        }
        scored.push(c);
    }
    let best = scored
        .iter()
        .filter_map(|c| c.score().map(|s| (c, s)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.past.cmp(&a.0.past)))
        .map(|(c, _)| (c.past, c.future));
    let Some((past, future)) = best else {
        let why: Vec<String> = scored.iter().map(|c| format!("p = {}: {}", c.past, c.note.as_deref().unwrap_or("skipped"))).collect();
        return Err(Error::param("past", format!("auto: no candidate window fits: {}", why.join("; "))));
    };
    Ok(WindowChoice { past, future, criterion, candidates: scored, split: (split, held), experiments: data.experiments().len() })
}

/// The fold and the held-out tail: the last quarter of the record, or of
/// each experiment (each part keeps its experiment's name).
fn hold_out(data: &Dataset) -> Result<(Dataset, Dataset)> {
    let mut folds = Vec::new();
    let mut tails = Vec::new();
    for (i, e) in data.experiments().iter().enumerate() {
        let samples = e.samples.len();
        let held = ((samples as f64) * HELD_OUT).floor() as usize;
        let split = samples - held;
        if held < 2 || split < 2 {
            let of = if data.experiments().len() > 1 { format!("experiment {}'s", e.label(i)) } else { "the record's".into() };
            return Err(Error::param(
                "past",
                format!("auto: {of} {samples} samples are too few to hold out a quarter ({held}) and identify on the rest"),
            ));
        }
        let at = e.samples.start;
        folds.push(data.samples_range(at..at + split)?);
        tails.push(data.samples_range(at + split..at + samples)?);
    }
    if folds.len() == 1 {
        return Ok((folds.remove(0), tails.remove(0)));
    }
    Ok((Dataset::join(&folds)?, Dataset::join(&tails)?))
}
