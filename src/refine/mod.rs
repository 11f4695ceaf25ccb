//! Prediction-error refinement: the subspace model as the start of a
//! maximum-likelihood fit of the same model class on the same data.
//!
//! The criterion is the Gaussian likelihood of the innovations with an
//! unknown covariance: log det Σ_e, Σ_e = (1/N) Σ_k e_k e_kᵀ, the e_k the
//! residuals of the one-step-ahead predictor (see `predictor`). It is
//! minimised by Levenberg–Marquardt on Σ_k e_kᵀ W e_k with W = Σ_e⁻¹ of
//! the last accepted model (its eigenvalues floored, [`DEFAULT_FLOOR`]),
//! re-estimated after every accepted step: a step
//! that lowers that weighted sum below N·l lowers log det Σ_e too (for
//! X = W^½ Σ_new W^½, log det X ≤ tr X − l), so each accepted step
//! lowers the criterion.
//!
//! - [`Refinement::Pem`] refines every entry of A, B, C, D, K (as the
//!   model's structure stores them: a constant part stays constant, D = 0
//!   stays zero) through the innovation-form predictor. It is valid in
//!   closed loop, where the predictor's residuals are the innovations.
//! - [`Refinement::Oe`] holds K at zero: the predictor is the simulation
//!   and the criterion the output error. In closed loop the output error
//!   is correlated with the input through the feedback, and the estimate is
//!   biased; use it on open-loop data.
//!
//! The state basis is free: any invertible T gives the same predictor, so
//! the cost is flat along n² directions of θ. Each step is taken in the
//! orthogonal complement of those directions at the current model (data-
//! driven local coordinates, as McKelvey and Verdult use for LPV models),
//! with the complement taken in the damping's metric (θ scaled by the
//! Jacobian's column norms; `solve::lm`'s gauge frame), which keeps the
//! Gauss–Newton matrix as well conditioned as the data allow and the
//! search independent of the parameters' units. Each step carries geodesic acceleration (the residuals'
//! second derivative along the step, by differences of two predictor runs,
//! brought back through the predictor's adjoint): the innovation gain
//! enters the residuals through A − KC, and the cost's valleys along K are
//! curved, where plain damped Gauss–Newton steps crawl. The initial state x̂_0 (of each experiment, where the data hold
//! several) is estimated with the other parameters unless asked to be
//! zero.

mod predictor;

use crate::choice::named_choices;
use crate::cost::Rates;
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::model::LpvModel;
pub use crate::model::RefineReport;
use crate::solve::lm::{levenberg_marquardt_traced, LmProblem, LmSettings, LmStop};
use faer::{Mat, MatRef};
use predictor::{Layout, Signals, System};
use std::cell::RefCell;

/// What the refinement minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refinement {
    /// No refinement: the subspace model as it is.
    None,
    /// The one-step-ahead prediction error of the innovation form
    /// (maximum likelihood; valid in closed loop).
    Pem,
    /// The simulation (output) error, K held at zero (open-loop data).
    Oe,
}

named_choices!(Refinement, "refine", { None => "none", Pem => "pem", Oe => "oe" });

/// The refinement's initial state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InitialState {
    /// x̂_0 = 0.
    Zero,
    /// x̂_0 estimated with the model's entries.
    Estimate,
}

named_choices!(InitialState, "initial_state", { Zero => "zero", Estimate => "estimate" });

/// The output weight W of the prediction error Σ_k e_kᵀ W e_k.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RefineWeight {
    /// W = Σ_e⁻¹ re-estimated after every accepted step: the maximum
    /// likelihood (log det Σ_e). Where some outputs are noise-free, Σ_e
    /// tends to singular and the criterion to fitting those outputs alone.
    Ml,
    /// W = Σ_e⁻¹ of the start's residuals, held: a consistent, less
    /// efficient prediction error that does not chase noise-free outputs.
    Start,
}

named_choices!(RefineWeight, "refine_weight", { Ml => "ml", Start => "start" });

/// How the refinement runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineSettings {
    /// The criterion (default none).
    pub criterion: Refinement,
    /// At most this many accepted steps (default 50).
    pub max_iterations: usize,
    /// Stop when a step lowers the weighted cost by less than this fraction
    /// of it (default 1e-4).
    pub tolerance: f64,
    /// The initial state (default estimated).
    pub initial_state: InitialState,
    /// The output weight (default ml; the output error holds it too).
    pub weight: RefineWeight,
    /// The weight's eigenvalue floor: the residuals' covariance, in the
    /// outputs' own scale, counts no eigenvalue below this fraction of its
    /// largest (default 1e-3; see [`DEFAULT_FLOOR`]).
    pub floor: f64,
}

/// The default most steps.
pub const DEFAULT_ITERATIONS: usize = 50;
/// The default relative decrease below which the search stops.
pub const DEFAULT_TOLERANCE: f64 = 1e-4;
/// The default floor of the weight's eigenvalues, as a fraction of the
/// largest, in the outputs' own scale (each output divided by its RMS).
///
/// The likelihood with an unknown covariance is unbounded where some
/// outputs carry no noise (the covariance tends to singular, and its
/// inverse rewards those outputs' one-step prediction without end).
/// With the floor the criterion is the likelihood under a covariance whose
/// eigenvalues are at least `floor` times the largest: for given residuals
/// its maximiser is the residuals' covariance with the eigenvalues below
/// the floor raised to it, and where every eigenvalue is above the floor it
/// is the likelihood itself. 10⁻³ is an innovation 30 dB below the
/// largest. On the §3.9 wind turbine (three noise-free outputs, their
/// start's eigenvalues 3·10⁻⁴ to 7·10⁻³ of the largest) it converges in
/// 3–6 steps where 10⁻¹² takes 13–50, and 10⁻² weights those outputs below
/// the start's own weight (BENCHMARKS.md, "fourth stage").
pub const DEFAULT_FLOOR: f64 = 1e-3;

impl Default for RefineSettings {
    fn default() -> Self {
        RefineSettings {
            criterion: Refinement::None,
            max_iterations: DEFAULT_ITERATIONS,
            tolerance: DEFAULT_TOLERANCE,
            initial_state: InitialState::Estimate,
            weight: RefineWeight::Ml,
            floor: DEFAULT_FLOOR,
        }
    }
}

impl RefineSettings {
    /// The checks that need no data.
    pub fn check(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(Error::param("refine_iterations", "must be at least 1"));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(Error::param("refine_tolerance", format!("must lie in (0, 1), got {}", self.tolerance)));
        }
        if !(self.floor.is_finite() && self.floor > 0.0 && self.floor < 1.0) {
            return Err(Error::param("refine_floor", format!("must lie in (0, 1), got {}", self.floor)));
        }
        Ok(())
    }
}

/// Residuals this many times the outputs' norm: the predictor has diverged.
const DIVERGED: f64 = 1e6;

/// Refines `model` on `data` (see the module documentation): the model
/// returned has the same structure, and its criterion is never above the
/// start's; where no step lowers it, or where the predictor diverges on the
/// data at the start, the start comes back and the report says why. A
/// matrix of the model that is exactly zero stays zero: D without a
/// feed-through, the local parts i > 1 of a constant A.
///
/// Before any work the refinement's peak memory and time per iteration are
/// estimated ([`estimate`]); a refinement over `memory_limit` bytes is
/// refused.
pub fn refine(model: &LpvModel, data: &Dataset, settings: &RefineSettings, memory_limit: u64) -> Result<(LpvModel, RefineReport)> {
    // A model around an operating point is refined in deviations from it
    // and keeps it.
    let Some(offsets) = model.offsets() else {
        return refine_deviations(model, data, settings, memory_limit);
    };
    check_dimensions(model, data)?;
    let deviations = data.less_offsets(&offsets.u, &offsets.y)?;
    let (refined, report) = refine_deviations(&model.clone().with_offsets(None)?, &deviations, settings, memory_limit)?;
    Ok((refined.with_offsets(Some(offsets.clone()))?, report))
}

fn refine_deviations(model: &LpvModel, data: &Dataset, settings: &RefineSettings, memory_limit: u64) -> Result<(LpvModel, RefineReport)> {
    settings.check()?;
    let pem = match settings.criterion {
        Refinement::None => return Err(Error::param("refine", "'none' asks for no refinement")),
        Refinement::Pem => true,
        Refinement::Oe => false,
    };
    check_dimensions(model, data)?;
    let mut start = System {
        parts: [model.a().to_vec(), model.b().to_vec(), model.c().to_vec(), model.d().to_vec(), model.k().to_vec()],
        x0: vec![0.0; model.order() * data.experiments().len()],
    };
    if !pem {
        start.parts[4].iter_mut().for_each(|k| *k = Mat::zeros(k.nrows(), k.ncols()));
    }
    let layout = Layout::new(&start, settings.initial_state == InitialState::Estimate);
    let directions = layout.len.saturating_sub(layout.n * layout.n);
    let planned = RefineEstimate::of(&layout, model.scheduling(), data.samples(), &Rates::DEV_2C);
    if planned.bytes > memory_limit {
        return Err(Error::TooBig {
            what: format!("the refinement ({} parameters, {} samples)", layout.len, data.samples()),
            bytes: planned.bytes,
            limit: memory_limit,
            hint: "raise --memory-limit-gib, or refine on fewer samples".into(),
        });
    }
    if data.samples() * data.outputs() <= 2 * directions {
        return Err(Error::TooShortToRefine {
            samples: data.samples(),
            parameters: directions,
            minimum: 2 * directions / data.outputs() + 1,
        });
    }
    let sig = Signals::of(data, model.scheduling() > 1);
    // The weight joins the criterion's name where it is not the default,
    // as the command line gives it (a study's summary groups runs by it).
    let mut criterion = match settings.weight {
        RefineWeight::Ml => settings.criterion.to_string(),
        RefineWeight::Start => format!("{} --refine-weight start", settings.criterion),
    };
    if settings.floor != DEFAULT_FLOOR {
        criterion += &format!(" --refine-floor {:e}", settings.floor);
    }
    // A predictor whose residuals dwarf the outputs has diverged on the data.
    let bounded = |e: &Mat<f64>| e.norm_l2() <= DIVERGED * data.y().norm_l2().max(f64::MIN_POSITIVE);
    let Some(e0) = predictor::residuals(&layout, &start, &sig).filter(bounded) else {
        let report = RefineReport {
            criterion,
            start_cost: f64::INFINITY,
            final_cost: f64::INFINITY,
            iterations: 0,
            stop: "the predictor diverges on the data at the start".into(),
            parameters: directions,
            innovation_covariance: Vec::new(),
            predictor_radius: predictor_radius(model, data)?,
            estimated_seconds_per_step: planned.seconds_per_iteration,
        };
        return Ok((model.clone(), report));
    };
    let scale = output_scale(data);
    let w0 = Weight::of(e0.as_ref(), &scale, settings.floor)?;
    let problem = Problem {
        layout: &layout,
        base: &start,
        sig: &sig,
        weight: RefCell::new(w0.clone()),
        scale: scale.clone(),
        floor: settings.floor,
        reweight: settings.weight == RefineWeight::Ml,
        last: RefCell::new(None),
        centre: RefCell::new(None),
    };
    let lm = LmSettings {
        initial_lambda: 1e-3,
        shrink: 3.0,
        // λ is relative to the unit diagonal of the scaled normal matrix:
        // below 1e-7 it no longer damps, and after a long run of accepted
        // steps a refused one climbs back by a factor 4 a try (from 1e-10
        // it took 8 tries on §4.8.1 at 40 dB).
        min_lambda: 1e-7,
        max_tries: 16,
        max_lambda: 1e10,
        relative_decrease: settings.tolerance,
        max_iterations: settings.max_iterations,
    };
    let trace = levenberg_marquardt_traced(&problem, layout.pack(&start), &lm)?;
    let best = layout.unpack(&trace.theta, &start);
    let e = predictor::residuals(&layout, &best, &sig).ok_or_else(|| Error::Numerical("the refined predictor diverges".into()))?;
    let w = Weight::of(e.as_ref(), &scale, settings.floor)?;
    let mut refined = with_system(model, &best)?;
    let (stop, final_cost, covariance) = if w.log_det <= w0.log_det {
        let stop = match trace.stop {
            LmStop::Converged => "converged",
            LmStop::IterationLimit => "iteration limit",
            LmStop::NoDescent if trace.steps == 0 => "no step lowers the cost",
            LmStop::NoDescent => "converged",
        };
        (stop, w.log_det, w.covariance)
    } else {
        refined = model.clone();
        ("no step lowers the cost", w0.log_det, w0.covariance)
    };
    let report = RefineReport {
        criterion,
        start_cost: w0.log_det,
        final_cost,
        iterations: trace.steps,
        stop: stop.into(),
        parameters: directions,
        innovation_covariance: crate::linalg::mat_to_rows(covariance.as_ref()),
        predictor_radius: predictor_radius(&refined, data)?,
        estimated_seconds_per_step: planned.seconds_per_iteration,
    };
    Ok((refined, report))
}

/// The refinement's size, estimated before it starts: its peak memory
/// and the work of one Levenberg–Marquardt iteration. Per iteration, with
/// p parameters, N samples, n states, l outputs, r inputs and s scheduling
/// signals (BENCHMARKS.md compares it with measured times):
///
/// | step | flops | rate |
/// |---|---|---|
/// | the sensitivity recursion | 2·N·p·(2·l·n + l² + n²) | the recursion's, one thread |
/// | JᵀJ, lower triangle | N·l·p²/2 | the triangle's, one thread or all |
/// | the basis complement and QᵀJᵀJQ, the Cholesky | 4·p³ | decompositions |
/// | six predictor runs (the cost, the curvature's three, the adjoint's two) | 12·N·s·(n + l)·(n + r + l) | scalar entries |
///
/// With two threads or more the recursion and the products overlap where
/// that pays (the pass then costs the larger of the two).
///
/// Memory: three l × N residual records, five p × p matrices, a block of
/// J's rows (p × 128·l) and the sensitivities (p × (2n + l)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineEstimate {
    /// Free entries and x̂_0 (the state basis's directions included).
    pub parameters: usize,
    /// Peak bytes the refinement holds besides the data.
    pub bytes: u64,
    /// Floating-point operations of one iteration.
    pub flops_per_iteration: f64,
    /// Seconds of one iteration at the given rates.
    pub seconds_per_iteration: f64,
}

impl RefineEstimate {
    fn of(layout: &Layout, scheduling: usize, samples: usize, rates: &Rates) -> RefineEstimate {
        let (n, r, l, p) = (layout.n as f64, layout.r as f64, layout.l as f64, layout.len as f64);
        let (big_n, s) = (samples as f64, scheduling.max(1) as f64);
        let recursion = 2.0 * big_n * p * (2.0 * l * n + l * l + n * n);
        let predictor = 12.0 * big_n * s * (n + l) * (n + r + l);
        let gram = big_n * l * p * p / 2.0;
        let dense = 4.0 * p * p * p;
        let threads = faer::get_global_parallelism().degree().max(1);
        let (rec_s, tri_s) = predictor::pass_seconds_per_sample(layout);
        let pass =
            if predictor::overlap_pays(layout, threads) { rec_s.max(tri_s / (threads - 1) as f64) } else { rec_s + tri_s / threads as f64 }
                * big_n;
        let bytes = 8.0 * (3.0 * l * big_n + 5.0 * p * p + p * (predictor::BLOCK as f64 * l + 2.0 * n + l));
        RefineEstimate {
            parameters: layout.len,
            bytes: bytes as u64,
            flops_per_iteration: recursion + predictor + gram + dense,
            seconds_per_iteration: pass + predictor / rates.entry + dense / rates.eig,
        }
    }
}

/// The refinement's estimate for `model` on `samples` samples (see
/// [`RefineEstimate`]), at the development machine's rates.
pub fn estimate(model: &LpvModel, samples: usize, settings: &RefineSettings) -> RefineEstimate {
    let mut start = System {
        parts: [model.a().to_vec(), model.b().to_vec(), model.c().to_vec(), model.d().to_vec(), model.k().to_vec()],
        x0: vec![0.0; model.order()],
    };
    if settings.criterion == Refinement::Oe {
        start.parts[4].iter_mut().for_each(|k| *k = Mat::zeros(k.nrows(), k.ncols()));
    }
    let layout = Layout::new(&start, settings.initial_state == InitialState::Estimate);
    RefineEstimate::of(&layout, model.scheduling(), samples, &Rates::DEV_2C)
}

impl LpvModel {
    /// This model refined on `data` ([`refine`], within the default memory
    /// limit): the refined model, whose provenance (where the model has
    /// one) records the refinement, and the report.
    pub fn refine(&self, data: &Dataset, settings: &RefineSettings) -> Result<(LpvModel, RefineReport)> {
        let (mut model, report) = refine(self, data, settings, crate::cost::DEFAULT_MEMORY_LIMIT)?;
        if let Some(method) = model.method.as_mut() {
            method.refinement = Some(report.clone());
        }
        Ok((model, report))
    }
}

fn check_dimensions(model: &LpvModel, data: &Dataset) -> Result<()> {
    let pairs = [("inputs", model.inputs(), data.inputs()), ("outputs", model.outputs(), data.outputs())];
    for (what, m, d) in pairs {
        if m != d {
            return Err(Error::dims(format!("refine: {what}"), format!("{m} (as the model)"), d));
        }
    }
    if model.scheduling() > 1 && data.scheduling() != model.scheduling() {
        return Err(Error::dims("refine: scheduling signals", format!("{} (as the model)", model.scheduling()), data.scheduling()));
    }
    Ok(())
}

/// Each output's RMS about its mean (1 for a constant output).
fn output_scale(data: &Dataset) -> Vec<f64> {
    let y = data.y();
    (0..y.nrows())
        .map(|i| {
            let n = y.ncols() as f64;
            let mean = (0..y.ncols()).map(|k| y[(i, k)]).sum::<f64>() / n;
            let rms = ((0..y.ncols()).map(|k| (y[(i, k)] - mean).powi(2)).sum::<f64>() / n).sqrt();
            if rms > 0.0 && rms.is_finite() {
                rms
            } else {
                1.0
            }
        })
        .collect()
}

/// The model of a system: its matrices, with the start's record.
fn with_system(model: &LpvModel, s: &System) -> Result<LpvModel> {
    let [a, b, c, d, k] = s.parts.clone();
    let mut out = LpvModel::new(a, b, c, d, k)?;
    out.sample_time = model.sample_time;
    out.method = model.method.clone();
    out.singular_values = model.singular_values.clone();
    Ok(out)
}

/// The largest frozen |λ(A(µ_k) − K(µ_k) C(µ_k))| over the data's samples.
fn predictor_radius(model: &LpvModel, data: &Dataset) -> Result<f64> {
    let mut worst: f64 = 0.0;
    let samples = if model.scheduling() > 1 { data.samples() } else { 1 };
    let mut mu = vec![1.0; model.scheduling()];
    for k in 0..samples {
        if model.scheduling() > 1 {
            for (i, v) in mu.iter_mut().enumerate() {
                *v = data.mu()[(i, k)];
            }
        }
        let f = model.frozen(&mu)?;
        worst = worst.max(crate::model::spectral_radius((&f.a - &f.k * &f.c).as_ref())?);
    }
    Ok(worst)
}

/// The weight W = Σ_e⁻¹ of residuals, as a W^½ with (W^½)ᵀ W^½ = W, and
/// log det Σ_e. The eigenvalues are floored ([`RefineSettings::floor`]) in the outputs' own scale
/// (Σ̃ = S⁻¹ Σ_e S⁻¹, S the outputs' RMS), so a change of output units
/// leaves the weighted problem, and the refined model, as they are.
#[derive(Clone, Debug)]
struct Weight {
    half: Mat<f64>,
    log_det: f64,
    covariance: Mat<f64>,
}

impl Weight {
    fn of(e: MatRef<'_, f64>, scale: &[f64], floor_fraction: f64) -> Result<Weight> {
        let (l, n) = e.shape();
        let covariance = (e * e.transpose()) * faer::Scale(1.0 / n as f64);
        let normalised = Mat::from_fn(l, l, |i, j| covariance[(i, j)] / (scale[i] * scale[j]));
        let evd = normalised
            .self_adjoint_eigen(faer::Side::Lower)
            .map_err(|err| Error::decomposition("eigendecomposition of the residuals' covariance", err))?;
        let s = evd.S().column_vector();
        let top = (0..l).map(|i| s[i]).fold(0.0, f64::max);
        if !(top > 0.0 && top.is_finite()) {
            return Err(Error::Numerical("the residuals are zero or not finite: nothing to refine".into()));
        }
        let floor = |v: f64| v.max(floor_fraction * top);
        let u = evd.U();
        let half = Mat::from_fn(l, l, |i, j| (0..l).map(|q| u[(i, q)] * u[(j, q)] / floor(s[q]).sqrt()).sum::<f64>() / scale[j]);
        let log_det = (0..l).map(|q| floor(s[q]).ln()).sum::<f64>() + 2.0 * scale.iter().map(|v| v.ln()).sum::<f64>();
        Ok(Weight { half, log_det, covariance })
    }
}

/// The least-squares problem in θ for the LM loop.
struct Problem<'a> {
    layout: &'a Layout,
    base: &'a System,
    sig: &'a Signals<'a>,
    weight: RefCell<Weight>,
    /// The outputs' RMS, the scale W's floor is taken in.
    scale: Vec<f64>,
    /// W's eigenvalue floor, a fraction of the largest.
    floor: f64,
    /// Whether W is re-estimated after each accepted step.
    reweight: bool,
    /// The last θ whose cost was evaluated and its residuals, for `accept`
    /// (the LM loop accepts the θ it has just costed).
    last: RefCell<Option<(Vec<f64>, Mat<f64>)>>,
    /// The residuals at the θ the curvature was last asked at.
    centre: RefCell<Option<(Vec<f64>, Mat<f64>)>>,
}

impl Problem<'_> {
    fn weighted(&self, e: MatRef<'_, f64>) -> f64 {
        let w = self.weight.borrow();
        let r = &w.half * e;
        r.squared_norm_l2()
    }
}

impl LmProblem for Problem<'_> {
    fn cost(&self, theta: &[f64]) -> Result<f64> {
        let s = self.layout.unpack(theta, self.base);
        let Some(e) = predictor::residuals(self.layout, &s, self.sig) else { return Ok(f64::INFINITY) };
        let cost = self.weighted(e.as_ref());
        *self.last.borrow_mut() = Some((theta.to_vec(), e));
        Ok(cost)
    }

    fn normal_equations(&self, theta: &[f64]) -> Result<(Mat<f64>, Mat<f64>)> {
        let s = self.layout.unpack(theta, self.base);
        let w = self.weight.borrow();
        let diverged = || Error::Numerical("the predictor diverges at an accepted model".into());
        predictor::normal_equations(self.layout, &s, self.sig, w.half.as_ref()).ok_or_else(diverged)
    }

    /// W re-estimated from the accepted model's residuals; the cost under it.
    fn accept(&self, theta: Vec<f64>, _cost: f64) -> Result<(Vec<f64>, f64)> {
        let e = match self.last.borrow_mut().take() {
            Some((t, e)) if t == theta => e,
            _ => predictor::residuals(self.layout, &self.layout.unpack(&theta, self.base), self.sig)
                .ok_or_else(|| Error::Numerical("the predictor diverges at an accepted model".into()))?,
        };
        if self.reweight {
            *self.weight.borrow_mut() = Weight::of(e.as_ref(), &self.scale, self.floor)?;
        }
        let cost = self.weighted(e.as_ref());
        Ok((theta, cost))
    }

    /// r″ along the step by central differences of the weighted
    /// residuals at θ ± h·step (h = 0.1 of the step, the finite-difference
    /// width Transtrum and Sethna use: r is smooth on that scale, and the
    /// difference is far above the residuals' rounding), then Jᵀr″ by the
    /// predictor's adjoint (one backward n-vector pass, not p columns).
    fn curvature(&self, theta: &[f64], step: &[f64]) -> Result<Option<Mat<f64>>> {
        const H: f64 = 0.1;
        let at = |t: f64| {
            let moved: Vec<f64> = theta.iter().zip(step).map(|(v, s)| v + t * s).collect();
            predictor::residuals(self.layout, &self.layout.unpack(&moved, self.base), self.sig)
        };
        // The residuals at θ serve every try of one iteration.
        let mut cached = self.centre.borrow_mut();
        if cached.as_ref().is_none_or(|(t, _)| t.as_slice() != theta) {
            let Some(e) = at(0.0) else { return Ok(None) };
            *cached = Some((theta.to_vec(), e));
        }
        let mid = &cached.as_ref().expect("just set").1;
        let (Some(plus), Some(minus)) = (at(H), at(-H)) else { return Ok(None) };
        let w = self.weight.borrow();
        let second = &w.half * (&plus - mid * faer::Scale(2.0) + &minus) * faer::Scale(1.0 / (H * H));
        let s = self.layout.unpack(theta, self.base);
        Ok(predictor::adjoint_gradient(self.layout, &s, self.sig, w.half.as_ref(), second.as_ref()))
    }

    /// The state basis's directions.
    fn gauge(&self, theta: &[f64]) -> Result<Option<Mat<f64>>> {
        Ok(Some(self.layout.similarity_tangent(&self.layout.unpack(theta, self.base))))
    }
}

#[cfg(test)]
mod tests;
