//! Monte-Carlo studies over the built-in cases: one identification per run,
//! each run's random stream a function of (master seed, run id) only, so a
//! study gives identical results however its runs are sharded. Results are
//! JSON lines; [`summarize`] merges shards.

use crate::cases::{Bilinear, Experiment, FlappingClosedLoop, Flapping, Mimo3, Mimo3Scheduling, SmartAirfoil, Verdult, WindTurbine};
use crate::error::{Error, Result};
use crate::identify::{identify, Method, Options, Order, Selection};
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
    pub const ALL: [Case; 7] = [Case::FlappingPeriodic, Case::Mimo3Periodic, Case::WindTurbine, Case::Verdult, Case::FlappingClosedLoop, Case::Bilinear, Case::SmartAirfoil];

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
            Case::Bilinear => "thesis §4.8.3, bilinear system; default N = 1000, noise-free, lpv-pbsid-opt --bilinear p = 5, f = 2, n = 2",
            Case::FlappingClosedLoop => "thesis §4.8.2, flapping model (C = I) under periodic LQR feedback; default N = 2000, lpv-pbsid-opt p = f = 8, --select 100, D = 0, n = 2",
            Case::FlappingPeriodic => "thesis §3.8.1, flapping model, periodic scheduling (period 10); default N = 5000, 10 dB, periodic-pbsid-opt --period 10 p = f = 8, n = 2",
            Case::WindTurbine => "thesis §3.9, wind-turbine rotational dynamics (7 states, 4 inputs, 6 outputs), azimuth scheduling [1, phi1, phi2] of period 35, collective-pitch feedback, wind disturbance; default N = 35000, lpv-pbsid-opt p = f = 10, B, C, D, K pv, --select 500 --scale, n = 7 (the thesis's periodic-pbsid --period 35 p = 10 f = 16 is available by --method)",
            Case::SmartAirfoil => "thesis §4.9, 'smart' airfoil (plunge, pitch; flap input) scheduled by the wind speed, Tustin at 0.08 s, finite-horizon LQR state feedback; default N = 2500, 40 dB, lpv-pbsid-opt p = f = 3, mu = [1, V, V^2], A, B, C, D, K pv, tikhonov:gcv --scale, n = 4 (the thesis's 140 selected rows fit worse here)",
            Case::Mimo3Periodic => "thesis §3.8.2, third-order MIMO system, periodic scheduling mu_k,2 (period 18), non-periodic validation; default N = 18000, 30 dB, periodic-pbsid-opt --period 18 p = f = 7 --nu2 1e-4, n = 3",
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

    /// The default identification options.
    pub fn default_options(self) -> Options {
        match self {
            Case::Verdult => Options { order: Order::Fixed(4), regularisation: Regularisation::TikhonovGcv, ..Options::new(Method::LpvPbsidOpt, 3, 3) },
            Case::Bilinear => Options { order: Order::Fixed(2), bilinear: true, ..Options::new(Method::LpvPbsidOpt, 5, 2) },
            Case::FlappingClosedLoop => Options { order: Order::Fixed(2), selection: Selection::Count(100), feedthrough: false, ..Options::new(Method::LpvPbsidOpt, 8, 8) },
            Case::FlappingPeriodic => Options { order: Order::Fixed(2), period: Some(Flapping::PERIOD), ..Options::new(Method::PeriodicPbsidOpt, 8, 8) },
            Case::Mimo3Periodic => Options { order: Order::Fixed(3), period: Some(Mimo3::PERIOD), nu2: 1e-4, ..Options::new(Method::PeriodicPbsidOpt, 7, 7) },
            // The thesis's method and windows (§3.9.3). The model A is
            // constant (eq. 3.24) and the innovation gain turns with the
            // azimuth (the wind enters through F(φ)), so A is held constant
            // and K varies; channels are scaled (moments ~1e5 Nm against
            // velocities ~1e-2 m/s).
            Case::WindTurbine => Options {
                order: Order::Fixed(7),
                period: Some(35),
                constant_a: true,
                structure: Some(crate::Structure { k: crate::model::Dependence::Varying, ..crate::identify::PERIODIC_STRUCTURE }),
                basis: crate::identify::Basis::Refined,
                scale: true,
                ..Options::new(Method::PeriodicPbsid, 10, 16)
            },
            Case::SmartAirfoil => Options {
                order: Order::Fixed(4),
                structure: Some(crate::Structure { b: crate::model::Dependence::Varying, c: crate::model::Dependence::Varying, d: crate::model::Dependence::Varying, k: crate::model::Dependence::Varying }),
                regularisation: Regularisation::TikhonovGcv,
                scale: true,
                ..Options::new(Method::LpvPbsidOpt, 3, 3)
            },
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
                _ => Err(Error::option("--mu", "the smart airfoil is scheduled by µ = [1, V, V²]: give at least [1, V]")),
            },
            _ => self.truth()?.frozen(mu),
        }
    }
}

impl std::str::FromStr for Case {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Case::ALL.iter().copied().find(|c| c.name() == s).ok_or_else(|| {
            Error::option("--case", format!("unknown case '{s}'; expected one of: {}", Case::ALL.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ")))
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
}

impl RunResult {
    /// The identified model of this run, if the results file holds it.
    pub fn identified_model(&self) -> Result<Option<crate::LpvModel>> {
        if self.model.is_null() {
            return Ok(None);
        }
        crate::LpvModel::from_json(&self.model.to_string()).map(Some)
    }
}

/// Reads results files (JSON lines, e.g. one per shard); a line that does
/// not parse is an error naming the file and line.
pub fn read_results(paths: &[std::path::PathBuf]) -> Result<Vec<RunResult>> {
    let mut results = Vec::new();
    for f in paths {
        let text = std::fs::read_to_string(f).map_err(|e| Error::io(f, e))?;
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let r: RunResult = serde_json::from_str(line).map_err(|e| Error::option("results", format!("{} line {}: {e}", f.display(), i + 1)))?;
            results.push(r);
        }
    }
    Ok(results)
}

/// Runs one identification of a study.
pub fn run_one(case: Case, master: u64, run_id: u64, samples: usize, snr_db: Option<f64>, opts: &Options) -> Result<RunResult> {
    let t0 = Instant::now();
    let exp = case.generate(samples, snr_db, run_seed(master, run_id))?;
    let t1 = Instant::now();
    let id = identify(&exp.train, opts)?;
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
        method: opts.method.name().to_string(),
        past: opts.past,
        future: opts.future,
        singular_values: id.projection.singular_values().to_vec(),
        model: serde_json::from_str(&id.model.to_json()).map_err(|e| Error::ModelFormat(format!("model JSON of run {run_id}: {e}")))?,
    })
}

/// The run ids of shard `k` of `n` (0-based): ids ≡ k (mod n).
pub fn shard_ids(runs: u64, k: u64, n: u64) -> Result<Vec<u64>> {
    if n == 0 || k >= n {
        return Err(Error::option("--shard", format!("{k}/{n}: expected K/N with 0 ≤ K < N")));
    }
    Ok((0..runs).filter(|r| r % n == k).collect())
}

/// Runs the given ids in parallel (rayon), in id order.
pub fn run_study(case: Case, master: u64, ids: &[u64], samples: usize, snr_db: Option<f64>, opts: &Options) -> Result<Vec<RunResult>> {
    run_study_with_progress(case, master, ids, samples, snr_db, opts, &|_, _| {})
}

/// [`run_study`], calling `done(i, result)` as soon as run `ids[i]` has
/// finished (from the worker threads, in completion order): to advance a
/// progress bar, or to write each result as it comes so that a long study
/// stopped halfway keeps what it finished.
pub fn run_study_with_progress(case: Case, master: u64, ids: &[u64], samples: usize, snr_db: Option<f64>, opts: &Options, done: &(dyn Fn(usize, &RunResult) + Sync)) -> Result<Vec<RunResult>> {
    use rayon::iter::ParallelBridge;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Mutex;
    // Runs are handed to the threads in id order as each becomes free
    // (`par_bridge`), not as contiguous halves: results then finish roughly
    // in order, so a caller that writes them in order can write as it goes.
    // After a failed run no further run starts; the runs it skips were
    // handed out after it, so in index order an error comes before them.
    let failed = AtomicBool::new(false);
    let slots: Vec<Mutex<Option<Result<RunResult>>>> = ids.iter().map(|_| Mutex::new(None)).collect();
    ids.iter().enumerate().par_bridge().for_each(|(i, &id)| {
        if failed.load(Ordering::SeqCst) {
            return;
        }
        let r = run_one(case, master, id, samples, snr_db, opts);
        match &r {
            Ok(run) => done(i, run),
            Err(_) => failed.store(true, Ordering::SeqCst),
        }
        *slots[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
    });
    let mut out = Vec::with_capacity(ids.len());
    for slot in slots {
        match slot.into_inner().unwrap_or_else(|p| p.into_inner()) {
            Some(r) => out.push(r?),
            None => return Err(Error::Numerical("a study run was skipped after an earlier failure".into())),
        }
    }
    Ok(out)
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
}

/// Merges results (e.g. of several shards) and summarises the VAF. Duplicate
/// (master seed, run id) pairs are an error: a shard was merged twice.
pub fn summarize(results: &[RunResult]) -> Result<Summary> {
    let mut seen = std::collections::HashSet::new();
    for r in results {
        if !seen.insert((r.master_seed, r.run_id)) {
            return Err(Error::option("results", format!("run {} of master seed {} appears twice", r.run_id, r.master_seed)));
        }
    }
    let l = results.first().map_or(0, |r| r.vaf.len());
    if results.is_empty() || results.iter().any(|r| r.vaf.len() != l) {
        return Err(Error::option("results", "no runs, or runs with different numbers of outputs"));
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
    Ok(Summary { runs: results.len(), mean, median, std, min, max })
}
