//! Monte-Carlo studies over the built-in cases: one identification per run,
//! each run's random stream a function of (master seed, run id) only, so a
//! study gives identical results however its runs are sharded. Results are
//! JSON lines; [`summarize`] merges shards.

use crate::cases::{Bilinear, Experiment, Flapping, FlappingClosedLoop, Mimo3, Mimo3Scheduling, SmartAirfoil, Verdult, WindTurbine};
use crate::error::{Error, Result};
use crate::identify::{Basis, LpvParams, Order, ParamGuard, Params, PeriodicParams, Selection, PERIODIC_STRUCTURE};
use crate::kernel::CpuBackend;
use crate::model::{Dependence, Structure};
use crate::score::vaf;
use crate::solve::Regularisation;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// A built-in case of the thesis with its experiment and default settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Case {
    /// §4.8.1, Verdult's benchmark (m = 4, r = 2, l = 3, n = 4).
    Verdult,
    /// §4.8.3, the bilinear system (n = 2).
    Bilinear,
    /// §4.8.2, the flapping model with C = I under periodic LQR feedback.
    FlappingClosedLoop,
    /// §3.8.1, the flapping model with periodic scheduling (period 10).
    FlappingPeriodic,
    /// §3.8.2, the third-order MIMO system, periodic scheduling µ_{k,2}
    /// (period 18), validated on non-periodic scheduling.
    Mimo3Periodic,
    /// §3.9, the wind turbine's rotational dynamics (7 states, azimuth
    /// scheduling of period 35) under collective-pitch feedback.
    WindTurbine,
    /// §4.9, the 'smart' airfoil (flutter model) scheduled by the wind speed,
    /// under time-varying state feedback.
    SmartAirfoil,
}

impl Case {
    /// Every case, in the order `lpvsid cases` lists them.
    pub const ALL: [Case; 7] = [
        Case::FlappingPeriodic,
        Case::Mimo3Periodic,
        Case::WindTurbine,
        Case::Verdult,
        Case::FlappingClosedLoop,
        Case::Bilinear,
        Case::SmartAirfoil,
    ];

    /// The case's CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Case::Verdult => "verdult",
            Case::Bilinear => "bilinear",
            Case::FlappingClosedLoop => "flapping-closed-loop",
            Case::FlappingPeriodic => "flapping-periodic",
            Case::Mimo3Periodic => "mimo3-periodic",
            Case::WindTurbine => "wind-turbine",
            Case::SmartAirfoil => "smart-airfoil",
        }
    }

    /// One line about the case and its defaults.
    pub fn description(self) -> &'static str {
        match self {
            Case::Verdult => "thesis §4.8.1, Verdult's LPV benchmark; default N = 1000, 40 dB, lpv-pbsid-opt p = f = 3, tikhonov:gcv, n = 4",
            Case::Bilinear => "thesis §4.8.3, bilinear system; default N = 1000, noise-free, lpv-pbsid-opt `bilinear` p = 5, f = 2, n = 2",
            Case::FlappingClosedLoop => "thesis §4.8.2, flapping model (C = I) under periodic LQR feedback; default N = 2000, lpv-pbsid-opt p = f = 8, `selection = 100`, D = 0, n = 2",
            Case::FlappingPeriodic => "thesis §3.8.1, flapping model, periodic scheduling (period 10); default N = 5000, 10 dB, periodic-pbsid-opt `period = 10` p = f = 8, n = 2",
            Case::WindTurbine => "thesis §3.9, wind-turbine rotational dynamics (7 states, 4 inputs, 6 outputs), azimuth scheduling [1, phi1, phi2] of period 35, collective-pitch feedback, wind disturbance; default N = 35000, periodic-pbsid `period = 35` p = 10 f = 16 (the thesis's, §3.9.3), A constant, B, C, D, K pv, `basis = refined` `scale`, n = 7; validated in closed loop",
            Case::SmartAirfoil => "thesis §4.9, 'smart' airfoil (plunge, pitch; flap input) scheduled by the wind speed, Tustin at 0.08 s, finite-horizon LQR state feedback; default N = 2500, 40 dB, lpv-pbsid-opt p = f = 3, mu = [1, V, V^2], A, B, C, D, K pv, tikhonov:gcv `scale`, n = 4 (the thesis's 140 selected rows fit worse here)",
            Case::Mimo3Periodic => "thesis §3.8.2, third-order MIMO system, periodic scheduling mu_k,2 (period 18), non-periodic validation; default N = 18000, 30 dB, periodic-pbsid-opt `period = 18` p = f = 7 `nu2 = 1e-4`, n = 3",
        }
    }

    /// Default (samples, SNR in dB or None for noise-free).
    pub fn default_experiment(self) -> (usize, Option<f64>) {
        match self {
            Case::Verdult => (1000, Some(40.0)),
            Case::Bilinear => (1000, None),
            Case::FlappingClosedLoop => (2000, None),
            Case::FlappingPeriodic => (5000, Some(10.0)),
            Case::Mimo3Periodic => (18000, Some(30.0)),
            Case::WindTurbine => (35000, None),
            Case::SmartAirfoil => (2500, Some(40.0)),
        }
    }

    /// The default identification parameters.
    pub fn default_params(self) -> Params {
        match self {
            Case::Verdult => LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV).into(),
            Case::Bilinear => LpvParams::opt(5, 2).order(Order::Fixed(2)).bilinear(true).into(),
            Case::FlappingClosedLoop => {
                LpvParams::opt(8, 8).order(Order::Fixed(2)).selection(Selection::Count(100)).feedthrough(false).into()
            }
            Case::FlappingPeriodic => PeriodicParams::opt(8, 8, Flapping::PERIOD).order(Order::Fixed(2)).into(),
            Case::Mimo3Periodic => PeriodicParams::opt(7, 7, Mimo3::PERIOD).order(Order::Fixed(3)).nu2(1e-4).into(),
            // The thesis's method and windows (§3.9.3). The model A is
            // constant (eq. 3.24) and the innovation gain turns with the
            // azimuth (the wind enters through F(φ)), so A is held constant
            // and K varies; channels are scaled (moments ~1e5 Nm against
            // velocities ~1e-2 m/s).
            Case::WindTurbine => PeriodicParams::pbsid(10, 16, 35)
                .order(Order::Fixed(7))
                .structure(Structure { a: Dependence::Constant, k: Dependence::Varying, ..PERIODIC_STRUCTURE })
                .basis(Basis::Refined)
                .scale(true)
                .into(),
            Case::SmartAirfoil => LpvParams::opt(3, 3)
                .order(Order::Fixed(4))
                .structure(Structure::TABLE[2])
                .regularisation(Regularisation::TIKHONOV_GCV)
                .scale(true)
                .into(),
        }
    }

    /// Generates the experiment (`snr_db` is ignored by the closed-loop
    /// cases, whose process noise / wind the thesis fixes).
    pub fn generate(self, samples: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        match self {
            Case::Verdult => Verdult::builtin().generate(samples, snr_db, seed),
            Case::Bilinear => Bilinear::builtin().generate(samples, snr_db, seed),
            Case::FlappingClosedLoop => FlappingClosedLoop::builtin().generate(samples, seed),
            Case::FlappingPeriodic => Flapping::builtin().generate(samples, snr_db, seed),
            Case::Mimo3Periodic => Mimo3::builtin().generate_with(Mimo3Scheduling::Mu2, samples, snr_db, seed),
            Case::WindTurbine => WindTurbine::builtin().generate(samples, seed),
            Case::SmartAirfoil => SmartAirfoil::builtin().generate(samples, snr_db, seed),
        }
    }
}

impl Case {
    /// `records` experiments of `samples` samples each, identified together
    /// (several records of a campaign; no data window spans two of them):
    /// the first is [`Case::generate`]'s draw for `seed`, record j + 1 the
    /// draw for [`run_seed`]`(seed, j)`; the validation data are the first
    /// draw's. One record is [`Case::generate`]'s experiment itself.
    pub fn generate_records(self, samples: usize, records: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        if records == 0 {
            return Err(Error::param("experiments", "the number of records must be at least 1"));
        }
        let first = self.generate(samples, snr_db, seed)?;
        if records == 1 {
            return Ok(first);
        }
        let mut trains = vec![first.train.clone().with_name("record 1")];
        for j in 1..records {
            trains.push(self.generate(samples, snr_db, run_seed(seed, j as u64))?.train.with_name(format!("record {}", j + 1)));
        }
        Ok(Experiment { train: crate::data::Dataset::join(&trains)?, ..first })
    }
}

impl Case {
    /// The case's true system (for the smart airfoil, whose Tustin model is
    /// not affine in µ, its affine least-squares fit: see
    /// [`Case::frozen_truth`] for the exact frozen models).
    pub fn truth(self) -> Result<crate::LpvModel> {
        match self {
            Case::SmartAirfoil => SmartAirfoil::builtin().affine_fit(),
            // Built from parameters: no need to simulate 35 000 samples for it.
            Case::WindTurbine => Ok(WindTurbine::builtin().system),
            _ => {
                let (samples, _) = self.default_experiment();
                Ok(self.generate(samples, None, 0)?.truth)
            }
        }
    }

    /// The true LTI model at frozen scheduling µ: exact for every case (the
    /// smart airfoil's Tustin model at V = µ₁, the second component of µ).
    pub fn frozen_truth(self, mu: &[f64]) -> Result<crate::LtiModel> {
        match self {
            Case::SmartAirfoil => match mu {
                [_, v, ..] => SmartAirfoil::builtin().frozen(*v),
                _ => Err(Error::param("mu", "the smart airfoil is scheduled by µ = [1, V, V²]: give at least [1, V]")),
            },
            _ => self.truth()?.frozen(mu),
        }
    }
}

impl std::str::FromStr for Case {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Case::ALL.iter().copied().find(|c| c.name() == s).ok_or_else(|| {
            Error::param(
                "case",
                format!("unknown case '{s}'; expected one of: {}", Case::ALL.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ")),
            )
        })
    }
}

/// The seed of run `run_id` of a study with `master` seed (SplitMix64 of
/// both): independent of how the runs are sharded.
pub fn run_seed(master: u64, run_id: u64) -> u64 {
    let mut z = master ^ run_id.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x6A09_E667_F3BC_C909);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seconds spent per stage of one run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct StageSeconds {
    /// Data generation.
    pub generate: f64,
    /// Identification (projection and realisation).
    pub identify: f64,
    /// Validation (simulation and VAF).
    pub validate: f64,
}

/// One line of a results file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunResult {
    /// The case.
    pub case: String,
    /// The study's master seed.
    pub master_seed: u64,
    /// The run's index in the study.
    pub run_id: u64,
    /// Validation VAF per output (0 if the model's simulation diverged).
    pub vaf: Vec<f64>,
    /// Eigenvalues of each local A_i as [re, im] pairs.
    pub eigenvalues: Vec<Vec<[f64; 2]>>,
    /// λ chosen per regression (Tikhonov), null otherwise.
    pub lambda: Vec<Option<f64>>,
    /// Time per stage.
    pub seconds: StageSeconds,
    /// The method's name (absent in files written before it was recorded).
    #[serde(default)]
    pub method: String,
    /// Past window p.
    #[serde(default)]
    pub past: usize,
    /// Future window f.
    #[serde(default)]
    pub future: usize,
    /// The singular values the order was chosen from.
    #[serde(default)]
    pub singular_values: Vec<f64>,
    /// The identified model (schema `lpvsid-model-1`), for Bode plots of the
    /// spread; null in files written before it was recorded.
    #[serde(default)]
    pub model: serde_json::Value,
    /// Periodic methods: whether the quality checks found the common basis
    /// doubtful (absent for the other methods and in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basis_doubtful: Option<bool>,
    /// What the checks found doubtful, one phrase each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub basis_doubts: Vec<String>,
    /// The experiments (records) the run identified on together; written
    /// only where there are several.
    #[serde(default = "one_record", skip_serializing_if = "is_one_record")]
    pub records: usize,
}

fn one_record() -> usize {
    1
}

fn is_one_record(n: &usize) -> bool {
    *n == 1
}

impl RunResult {
    /// The refinement its model went through ("pem", "oe"), or "none"
    /// for a subspace model (and in files written before refinements).
    pub fn refinement(&self) -> &str {
        self.model.pointer("/method/refinement/criterion").and_then(|c| c.as_str()).unwrap_or("none")
    }

    /// The identified model of this run, if the results file holds it.
    pub fn identified_model(&self) -> Result<Option<crate::LpvModel>> {
        if self.model.is_null() {
            return Ok(None);
        }
        crate::LpvModel::from_json(&self.model.to_string()).map(Some)
    }
}

/// A run that failed: one line of the results file, so that the study goes
/// on and the failure is counted (`{"case", "master_seed", "run_id",
/// "error"}`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunFailure {
    /// The case.
    pub case: String,
    /// The study's master seed.
    pub master_seed: u64,
    /// The run's index in the study.
    pub run_id: u64,
    /// The error, as its one-line message.
    pub error: String,
}

/// One line of a results file: a finished run or a failed one.
#[derive(Clone, Debug, PartialEq)]
pub enum Line {
    /// A finished run.
    Run(Box<RunResult>),
    /// A failed run.
    Failed(RunFailure),
}

impl Line {
    /// (case, master seed, run id) of the line.
    fn id(&self) -> (&str, u64, u64) {
        match self {
            Line::Run(r) => (&r.case, r.master_seed, r.run_id),
            Line::Failed(f) => (&f.case, f.master_seed, f.run_id),
        }
    }
}

/// The contents of one or more results files.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Results {
    /// The finished runs, in file order.
    pub runs: Vec<RunResult>,
    /// The failed runs, in file order.
    pub failed: Vec<RunFailure>,
    /// Notes for the reader, e.g. a cut last line that was skipped.
    pub warnings: Vec<String>,
}

impl Results {
    /// Refuses a run that appears twice (a file or shard given twice): two
    /// lines of the same case, method, windows, master seed and run id.
    pub fn check_unique(&self) -> Result<()> {
        let keys = self
            .runs
            .iter()
            .map(|r| (r.case.as_str(), r.method.as_str(), r.refinement(), r.past, r.future, r.master_seed, r.run_id))
            .chain(self.failed.iter().map(|f| (f.case.as_str(), "", "", 0, 0, f.master_seed, f.run_id)));
        refuse_twice(keys, |k| (k.5, k.6, format!(" ({})", k.0), ": was a file or shard given twice?"))
    }

    /// One line on the failed runs ("2 runs failed: run 40 (…), run 77 (…)"),
    /// or `None` when every run finished.
    pub fn failure_note(&self) -> Option<String> {
        if self.failed.is_empty() {
            return None;
        }
        let first: Vec<String> = self.failed.iter().take(3).map(|f| format!("run {} ({})", f.run_id, f.error)).collect();
        let more = if self.failed.len() > 3 { format!(", and {} more", self.failed.len() - 3) } else { String::new() };
        let n = self.failed.len();
        Some(format!(
            "{n} run{} failed and {} not counted: {}{more}",
            if n == 1 { "" } else { "s" },
            if n == 1 { "is" } else { "are" },
            first.join(", ")
        ))
    }
}

/// Parses one results file's text. A line that does not parse is an error
/// naming the file and line, except a last line without its newline (a
/// study killed while writing it), which is skipped with a warning.
fn parse_lines(name: &str, text: &str, warnings: &mut Vec<String>) -> Result<Vec<(String, Line)>> {
    let mut out = Vec::new();
    let lines: Vec<&str> = text.split('\n').collect();
    for (i, raw) in lines.iter().enumerate() {
        let line = raw.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        let cut = i + 1 == lines.len(); // no newline after it
        let mut bad = |e: String| -> Result<Option<Line>> {
            if cut {
                warnings.push(format!("{name} line {}: the last line is cut (a study stopped while writing it); it is skipped", i + 1));
                Ok(None)
            } else {
                Err(Error::param("results", format!("{name} line {}: {e}", i + 1)))
            }
        };
        let parsed = match serde_json::from_str::<serde_json::Value>(line) {
            Err(e) => bad(e.to_string())?,
            Ok(v) if v.get("error").is_some() => match serde_json::from_value::<RunFailure>(v) {
                Ok(f) => Some(Line::Failed(f)),
                Err(e) => bad(format!("a failed-run line: {e}"))?,
            },
            Ok(v) => match serde_json::from_value::<RunResult>(v) {
                Ok(r) => Some(Line::Run(Box::new(r))),
                Err(e) => bad(e.to_string())?,
            },
        };
        if let Some(l) = parsed {
            out.push((line.to_string(), l));
        }
    }
    Ok(out)
}

/// Reads results files (JSON lines, e.g. one per shard): finished runs and
/// failed-run lines. A line that does not parse is an error naming the file
/// and line; a cut last line is skipped with a warning in
/// [`Results::warnings`].
pub fn read_results(paths: &[std::path::PathBuf]) -> Result<Results> {
    let mut results = Results::default();
    for f in paths {
        let bytes = std::fs::read(f).map_err(|e| Error::io(f, e))?;
        let text = String::from_utf8_lossy(&bytes);
        for (_, line) in parse_lines(&f.display().to_string(), &text, &mut results.warnings)? {
            match line {
                Line::Run(r) => results.runs.push(*r),
                Line::Failed(x) => results.failed.push(x),
            }
        }
    }
    Ok(results)
}

/// Runs one identification of a study, on `records` experiments of
/// `samples` samples each ([`Case::generate_records`]; usually 1).
///
/// Studies run on the CPU f64 backend whatever `params.backend` says, so
/// that a study's results do not depend on the machine that ran it.
#[allow(clippy::too_many_arguments)]
pub fn run_one(
    case: Case,
    master: u64,
    run_id: u64,
    samples: usize,
    records: usize,
    snr_db: Option<f64>,
    params: &Params,
) -> Result<RunResult> {
    let t0 = Instant::now();
    let exp = case.generate_records(samples, records, snr_db, run_seed(master, run_id))?;
    let t1 = Instant::now();
    let id = params.check()?.bind(&exp.train)?.with_backend(&CpuBackend).identify()?;
    let t2 = Instant::now();
    let vaf = match exp.validate(&id.model) {
        Ok(y_hat) => vaf(exp.validation.y(), y_hat.as_ref())?,
        Err(_) => vec![0.0; exp.validation.outputs()],
    };
    let t3 = Instant::now();
    let eigenvalues = id.model.local_eigenvalues()?.into_iter().map(|ev| ev.into_iter().map(|z| [z.re, z.im]).collect()).collect();
    Ok(RunResult {
        case: case.name().into(),
        master_seed: master,
        run_id,
        vaf,
        eigenvalues,
        lambda: id.projection.reports().iter().map(|r| r.lambda).collect(),
        seconds: StageSeconds { generate: (t1 - t0).as_secs_f64(), identify: (t2 - t1).as_secs_f64(), validate: (t3 - t2).as_secs_f64() },
        method: params.method().name().to_string(),
        past: params.windows().past,
        future: params.windows().future,
        singular_values: id.projection.singular_values().to_vec(),
        model: serde_json::from_str(&id.model.to_json()).map_err(|e| Error::ModelFormat(format!("model JSON of run {run_id}: {e}")))?,
        basis_doubtful: id.periodic.as_ref().and_then(|p| p.quality.as_ref()).map(|q| !q.doubts.is_empty()),
        basis_doubts: id.periodic.as_ref().and_then(|p| p.quality.as_ref()).map_or_else(Vec::new, |q| q.doubts.clone()),
        records,
    })
}

/// The run ids of shard `k` of `n` (0-based): ids ≡ k (mod n).
pub fn shard_ids(runs: u64, k: u64, n: u64) -> Result<Vec<u64>> {
    if n == 0 || k >= n {
        return Err(Error::param("shard", format!("{k}/{n}: expected K/N with 0 ≤ K < N")));
    }
    Ok((0..runs).filter(|r| r % n == k).collect())
}

/// One line of a results file: the run's result, or its failure record.
fn result_line(study: StudyId<'_>, run_id: u64, r: &Result<RunResult>) -> String {
    let line = match r {
        Ok(run) => serde_json::to_string(run),
        Err(e) => serde_json::to_string(&RunFailure {
            case: study.case.to_string(),
            master_seed: study.master_seed,
            run_id,
            error: e.to_string(),
        }),
    };
    line.unwrap_or_else(|e| {
        format!(
            "{{\"case\":{:?},\"master_seed\":{},\"run_id\":{},\"error\":{:?}}}",
            study.case,
            study.master_seed,
            run_id,
            format!("result not serialisable: {e}")
        )
    })
}

/// The lines of a results file for runs `ids`, in id order, as
/// [`write_study`] writes them (a failed run is its failure record), held
/// in memory instead of written: for callers that collect the records
/// themselves (the Python package).
pub fn run_lines(study: StudyId<'_>, ids: &[u64], run: &(dyn Fn(u64) -> Result<RunResult> + Sync)) -> Vec<String> {
    let outcomes = run_parallel(ids, false, &|_, id| Ok(run(id)));
    outcomes.into_iter().zip(ids).map(|(o, &id)| result_line(study, id, &o.and_then(|r| r))).collect()
}

/// Runs the given ids in parallel (rayon), one record each, in id order; the first failed
/// run is the error.
pub fn run_study(case: Case, master: u64, ids: &[u64], samples: usize, snr_db: Option<f64>, params: &Params) -> Result<Vec<RunResult>> {
    run_parallel(ids, true, &|_, id| run_one(case, master, id, samples, 1, snr_db, params)).into_iter().collect()
}

/// Runs `run(i, ids[i])` for every i on the rayon pool and returns the
/// outcomes in index order. Runs are handed out in index order as threads
/// become free (`par_bridge`), so they finish roughly in order. With
/// `fail_fast`, no run starts after a failure, and the outcomes stop at the
/// first index that did not run.
fn run_parallel<T: Send>(ids: &[u64], fail_fast: bool, run: &(dyn Fn(usize, u64) -> Result<T> + Sync)) -> Vec<Result<T>> {
    use rayon::iter::ParallelBridge;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Mutex;
    let failed = AtomicBool::new(false);
    let slots: Vec<Mutex<Option<Result<T>>>> = ids.iter().map(|_| Mutex::new(None)).collect();
    ids.iter().enumerate().par_bridge().for_each(|(i, &id)| {
        if fail_fast && failed.load(Ordering::SeqCst) {
            return;
        }
        let r = run(i, id);
        if r.is_err() {
            failed.store(true, Ordering::SeqCst);
        }
        *slots[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
    });
    let mut out = Vec::with_capacity(ids.len());
    for slot in slots {
        match slot.into_inner().unwrap_or_else(|p| p.into_inner()) {
            Some(r) => out.push(r),
            None => break, // skipped after a failure (fail-fast only)
        }
    }
    out
}

/// How a study writes its results file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StudyFile {
    /// Stop at the first failed run instead of recording it and going on.
    pub fail_fast: bool,
    /// Keep the complete lines of an earlier, interrupted study (its partial
    /// file, or the results file) and run only the missing run ids.
    pub resume: bool,
}

/// What [`write_study`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StudyReport {
    /// Lines kept from the earlier study (with `resume`).
    pub kept: usize,
    /// Runs run now that finished.
    pub finished: usize,
    /// Runs run now that failed (recorded as failed-run lines).
    pub failed: Vec<RunFailure>,
    /// Notes, e.g. a cut last line of the resumed file.
    pub warnings: Vec<String>,
}

/// The partial file a study writes while it runs: `<out>.part`, renamed to
/// `out` when the study is complete.
pub fn partial_path(out: &std::path::Path) -> std::path::PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".part");
    s.into()
}

/// The study's identity, checked against a resumed file's lines.
#[derive(Clone, Copy, Debug)]
pub struct StudyId<'a> {
    /// The case's name.
    pub case: &'a str,
    /// The master seed.
    pub master_seed: u64,
}

/// Runs a study into a JSON-lines results file, one line per run id in the
/// order of `ids`, however the runs finish.
///
/// - Each line is written as soon as every run before it has finished, to
///   [`partial_path`]`(out)`, which is renamed to `out` once every run has a
///   line: a reader never sees a half-written study under `out`, and a
///   study that is killed keeps its finished prefix in the partial file.
/// - A failed run becomes a [`RunFailure`] line and the study goes on;
///   with [`StudyFile::fail_fast`] it stops instead
///   ([`Error::StudyStopped`]).
/// - With [`StudyFile::resume`] the complete lines of the partial file (or,
///   when there is none, of `out`) are kept byte for byte and only the
///   missing ids run, so the result is the file an uninterrupted study
///   writes (up to the timings, which differ between any two runs).
/// - A study that writes no line leaves no file.
pub fn write_study(
    out: &std::path::Path,
    study: StudyId<'_>,
    ids: &[u64],
    mode: StudyFile,
    run: &(dyn Fn(u64) -> Result<RunResult> + Sync),
    progress: &(dyn Fn() + Sync),
) -> Result<StudyReport> {
    use std::collections::BTreeMap;
    crate::output::check_writable(out)?;
    let part = partial_path(out);
    let mut report = StudyReport::default();
    let position: std::collections::HashMap<u64, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let mut pending: BTreeMap<usize, String> = BTreeMap::new();
    if mode.resume {
        let source = [&part, &out.to_path_buf()].into_iter().find(|p| p.exists()).cloned();
        if let Some(src) = source {
            let bytes = std::fs::read(&src).map_err(|e| Error::io(&src, e))?;
            let name = src.display().to_string();
            for (raw, line) in parse_lines(&name, &String::from_utf8_lossy(&bytes), &mut report.warnings)? {
                let (case, seed, id) = line.id();
                if case != study.case || seed != study.master_seed {
                    return Err(Error::param(
                        "resume",
                        format!(
                            "{name} holds runs of case {case}, master seed {seed}; this study is case {}, master seed {}",
                            study.case, study.master_seed
                        ),
                    ));
                }
                let i = *position.get(&id).ok_or_else(|| {
                    Error::param("resume", format!("{name} holds run {id}, which is not in this study (its runs or shard)"))
                })?;
                if pending.insert(i, raw).is_some() {
                    return Err(Error::param("resume", format!("{name} holds run {id} twice")));
                }
            }
            report.kept = pending.len();
        } else {
            report.warnings.push(format!(
                "nothing to resume: neither {} nor {} exists; running the whole study",
                part.display(),
                out.display()
            ));
        }
    }
    let todo: Vec<u64> = ids.iter().enumerate().filter(|(i, _)| !pending.contains_key(i)).map(|(_, &id)| id).collect();
    let file = std::fs::File::create(&part).map_err(|e| Error::io(&part, e))?;
    let sink = std::sync::Mutex::new(OrderedLines { out: std::io::BufWriter::new(file), next: 0, written: 0, pending, error: None });
    sink.lock().unwrap_or_else(|p| p.into_inner()).flush_ready();
    // Each run's line goes to the writer as soon as it is done; only its
    // outcome is kept (not the result), so a long study holds no more
    // than the lines waiting for an earlier run.
    let outcomes = run_parallel(&todo, mode.fail_fast, &|i, id| {
        let r = run(id);
        progress();
        if r.is_err() && mode.fail_fast {
            return r.map(|_| ());
        }
        let line = result_line(study, todo[i], &r);
        let mut sink = sink.lock().unwrap_or_else(|p| p.into_inner());
        sink.pending.insert(position[&todo[i]], line);
        sink.flush_ready();
        r.map(|_| ())
    });
    let sink = sink.into_inner().unwrap_or_else(|p| p.into_inner());
    let written = sink.written;
    if let Some(e) = sink.error {
        return Err(Error::io(&part, e));
    }
    drop(sink.out);
    for (i, r) in outcomes.into_iter().enumerate() {
        match r {
            Ok(_) => report.finished += 1,
            Err(e) if mode.fail_fast => {
                let partial = (written > 0).then(|| part.display().to_string());
                if written == 0 {
                    let _ = std::fs::remove_file(&part);
                }
                return Err(Error::StudyStopped { run_id: todo[i], kept: written, partial, source: Box::new(e) });
            }
            Err(e) => report.failed.push(RunFailure {
                case: study.case.to_string(),
                master_seed: study.master_seed,
                run_id: todo[i],
                error: e.to_string(),
            }),
        }
    }
    if written == 0 {
        let _ = std::fs::remove_file(&part);
        return Ok(report);
    }
    if written != ids.len() {
        return Err(Error::Numerical(format!("study writer: {written} of {} lines written", ids.len())));
    }
    std::fs::File::open(&part).and_then(|f| f.sync_all()).and_then(|_| std::fs::rename(&part, out)).map_err(|e| Error::io(out, e))?;
    Ok(report)
}

/// JSON lines that arrive out of order (by position in the study) and are
/// written in order, each contiguous run flushed at once.
struct OrderedLines {
    out: std::io::BufWriter<std::fs::File>,
    next: usize,
    written: usize,
    pending: std::collections::BTreeMap<usize, String>,
    error: Option<std::io::Error>,
}

impl OrderedLines {
    fn flush_ready(&mut self) {
        use std::io::Write;
        while let Some(line) = self.pending.remove(&self.next) {
            self.next += 1;
            if self.error.is_none() {
                match writeln!(self.out, "{line}").and_then(|_| self.out.flush()) {
                    Ok(()) => self.written += 1,
                    Err(e) => self.error = Some(e),
                }
            }
        }
    }
}

/// Per-output statistics of the VAF over runs.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Summary {
    /// Number of runs.
    pub runs: usize,
    /// Mean VAF per output.
    pub mean: Vec<f64>,
    /// Median VAF per output.
    pub median: Vec<f64>,
    /// Standard deviation per output.
    pub std: Vec<f64>,
    /// Smallest VAF per output.
    pub min: Vec<f64>,
    /// Largest VAF per output.
    pub max: Vec<f64>,
    /// Run ids of the failed runs, not counted in the statistics.
    pub failed: Vec<u64>,
    /// Run ids whose periodic basis the quality checks found doubtful
    /// (counted in the statistics).
    pub flagged: Vec<u64>,
    /// Per output, the number of runs below 90 % VAF.
    pub below_90: Vec<usize>,
}

/// [`summarize`] of the finished runs of [`read_results`], with the failed
/// runs counted apart ([`Summary::failed`]); a failed run also counts as a
/// duplicate if its id appears twice.
pub fn summarize_results(results: &Results) -> Result<Summary> {
    refuse_repeated_runs(results)?;
    if results.runs.is_empty() && !results.failed.is_empty() {
        return Err(Error::param("results", format!("no finished run: {}", results.failure_note().unwrap_or_default())));
    }
    let mut s = summary_of(&results.runs)?;
    s.failed = results.failed.iter().map(|f| f.run_id).collect();
    Ok(s)
}

/// The runs grouped by the refinement their models went through ("none"
/// first, then in the order they first appear), each with its summary;
/// the failed runs, which record no model, are counted in none of them.
pub fn summaries_by_refinement(results: &Results) -> Result<Vec<(String, Summary)>> {
    refuse_repeated_runs(results)?;
    let mut names: Vec<&str> = Vec::new();
    for r in &results.runs {
        if !names.contains(&r.refinement()) {
            names.push(r.refinement());
        }
    }
    names.sort_by_key(|n| *n != "none");
    names
        .into_iter()
        .map(|name| {
            let runs: Vec<RunResult> = results.runs.iter().filter(|r| r.refinement() == name).cloned().collect();
            Ok((name.to_string(), summary_of(&runs)?))
        })
        .collect()
}

/// Refined runs against the same study's unrefined runs, pair by pair
/// (the same case, master seed and run id).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RefinementComparison {
    /// The refinement, e.g. "pem".
    pub refinement: String,
    /// Runs present in both.
    pub pairs: usize,
    /// Per output, the mean of refined − unrefined validation VAF, in points.
    pub mean_change: Vec<f64>,
    /// Per output, the smallest VAF of the unrefined and of the refined runs of the pairs.
    pub min_before_after: Vec<[f64; 2]>,
    /// Per output, the pairs where refining raised the VAF.
    pub improved: Vec<usize>,
    /// Per output, the pairs where it lowered the VAF.
    pub worse: Vec<usize>,
}

/// Each refinement's runs against the unrefined ones of the same study:
/// one comparison per refinement with at least one pair.
pub fn compare_refinements(results: &Results) -> Vec<RefinementComparison> {
    let key = |r: &RunResult| (r.case.clone(), r.master_seed, r.run_id);
    let base: std::collections::HashMap<_, &RunResult> =
        results.runs.iter().filter(|r| r.refinement() == "none").map(|r| (key(r), r)).collect();
    let mut out: Vec<RefinementComparison> = Vec::new();
    for r in results.runs.iter().filter(|r| r.refinement() != "none") {
        let Some(b) = base.get(&key(r)).filter(|b| b.vaf.len() == r.vaf.len()) else { continue };
        let l = r.vaf.len();
        let i = match out.iter().position(|c| c.refinement == r.refinement()) {
            Some(i) => i,
            None => {
                out.push(RefinementComparison {
                    refinement: r.refinement().to_string(),
                    pairs: 0,
                    mean_change: vec![0.0; l],
                    min_before_after: vec![[f64::INFINITY; 2]; l],
                    improved: vec![0; l],
                    worse: vec![0; l],
                });
                out.len() - 1
            }
        };
        let c = &mut out[i];
        c.pairs += 1;
        for q in 0..l.min(c.mean_change.len()) {
            let d = r.vaf[q] - b.vaf[q];
            c.mean_change[q] += d;
            c.min_before_after[q] = [c.min_before_after[q][0].min(b.vaf[q]), c.min_before_after[q][1].min(r.vaf[q])];
            c.improved[q] += usize::from(d > 0.0);
            c.worse[q] += usize::from(d < 0.0);
        }
    }
    for c in &mut out {
        c.mean_change.iter_mut().for_each(|m| *m /= c.pairs as f64);
    }
    out
}

/// A run (master seed, run id) that appears twice with the same refinement
/// is an error.
fn refuse_repeated_runs(results: &Results) -> Result<()> {
    let ids = results
        .runs
        .iter()
        .map(|r| (r.master_seed, r.run_id, r.refinement()))
        .chain(results.failed.iter().map(|f| (f.master_seed, f.run_id, "")));
    refuse_twice(ids, |&(seed, id, _)| (seed, id, String::new(), ""))
}

/// The one duplicate-run check: the first key that appears twice is an
/// error naming its run (`name` gives the master seed, the run id, a note
/// after them and a hint after "appears twice").
fn refuse_twice<K: std::hash::Hash + Eq>(
    keys: impl IntoIterator<Item = K>,
    name: impl Fn(&K) -> (u64, u64, String, &'static str),
) -> Result<()> {
    let mut seen = std::collections::HashSet::new();
    for k in keys {
        if seen.contains(&k) {
            let (seed, id, note, hint) = name(&k);
            return Err(Error::param("results", format!("run {id} of master seed {seed}{note} appears twice{hint}")));
        }
        seen.insert(k);
    }
    Ok(())
}

/// Merges results (e.g. of several shards) and summarises the VAF. Duplicate
/// (master seed, run id) pairs are an error: a shard was merged twice.
pub fn summarize(results: &[RunResult]) -> Result<Summary> {
    refuse_twice(results.iter().map(|r| (r.master_seed, r.run_id)), |&(seed, id)| (seed, id, String::new(), ""))?;
    summary_of(results)
}

/// [`summarize`] of runs already checked for duplicates.
fn summary_of(results: &[RunResult]) -> Result<Summary> {
    let l = results.first().map_or(0, |r| r.vaf.len());
    if results.is_empty() || results.iter().any(|r| r.vaf.len() != l) {
        return Err(Error::param("results", "no runs, or runs with different numbers of outputs"));
    }
    let col = |i: usize| {
        let mut v: Vec<f64> = results.iter().map(|r| r.vaf[i]).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v
    };
    let (mut mean, mut median, mut std, mut min, mut max) = (vec![], vec![], vec![], vec![], vec![]);
    for i in 0..l {
        let v = col(i);
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        mean.push(m);
        median.push(if v.len() % 2 == 1 { v[v.len() / 2] } else { (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0 });
        std.push((v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt());
        min.push(v[0]);
        max.push(v[v.len() - 1]);
    }
    let flagged = results.iter().filter(|r| r.basis_doubtful == Some(true)).map(|r| r.run_id).collect();
    let below_90 = (0..l).map(|i| results.iter().filter(|r| r.vaf[i] < 90.0).count()).collect();
    Ok(Summary { runs: results.len(), mean, median, std, min, max, failed: Vec::new(), flagged, below_90 })
}
