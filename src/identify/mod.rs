//! Identification methods. Each method turns a [`Dataset`] into a
//! [`Projection`] (Γ·K·Z0, its singular values and the states); the order
//! is then chosen (given, or the largest gap) and [`realise`] regresses the
//! system matrices for the chosen [`Structure`](crate::Structure). The pipeline is split
//! where users stop and look: project once, inspect the singular values,
//! realise for one or several orders.
//!
//! Implemented: LTI PBSID and PBSIDopt (appendix B, primal least squares),
//! LPV PBSID and PBSIDopt for arbitrary scheduling (chapter 4, appendix C)
//! in kernel and primal form, every structure of appendix C's table, and the
//! periodic methods of chapter 3. Before any work, [`plan`] estimates the
//! flops and peak bytes of every exact route of the regressions (streamed
//! primal Gram, dense kernel, low-rank kernel; least squares for LTI, per
//! phase for the periodic methods) and takes the fastest that fits the
//! memory limit ([`Form::Auto`], the default).

mod lpv;
mod lti;
mod params;
mod periodic;
mod plan;
mod prepare;
mod projection;
mod realise;

pub use params::{
    quiet, Basis, CcaForm, Checked, Common, Form, LowRank, LpvParams, LtiParams, Method, Order, ParamGuard, Params, PeriodicParams, Route,
    Selection, Setting, Stage, Variant, Windows, DEFAULT_MEMORY_LIMIT, DEFAULT_NU1, DEFAULT_NU2, HUGE_VALUE, PERIODIC_STRUCTURE,
};
pub use periodic::{PeriodicReport, EXPLICIT_M_MAX_COLUMNS};
pub use plan::{plan, Plan, Rates, RouteEstimate};
pub use projection::Projection;
pub use realise::{realise, realise_at};

use crate::data::Dataset;
use crate::error::Result;
use crate::kernel::{CpuBackend, KernelBackend, SelectedBackend};
use crate::model::LpvModel;
use projection::Bound;

/// The planner's estimate of an identification's peak memory: the route
/// [`plan`] chooses and its estimated bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct MemoryPlan {
    /// The route's name ([`Route::name`]): "primal", "dense kernel",
    /// "low-rank kernel", "selected rows", "least squares",
    /// "per-phase least squares".
    pub path: &'static str,
    /// Estimated peak bytes.
    pub bytes: u64,
}

/// Estimates the peak memory of `identify(data, params)` (the chosen route of
/// [`plan`]).
pub fn memory_plan(data: &Dataset, params: &impl ParamGuard) -> Result<MemoryPlan> {
    let p = plan(data, params)?;
    Ok(MemoryPlan { path: p.chosen.route.name(), bytes: p.chosen.bytes })
}

/// The result of a full identification.
#[derive(Clone, Debug)]
pub struct Identified {
    /// The model.
    pub model: LpvModel,
    /// The projection it was realised from (singular values, states).
    pub projection: Projection,
    /// The order used.
    pub order: usize,
    /// For the periodic methods, what the common-basis step found (also in
    /// the model's `method.periodic`); `None` for the other methods.
    pub periodic: Option<PeriodicReport>,
    /// Warnings about the result, one line each: a regression that is
    /// underdetermined by a wide margin (more parameters than equations),
    /// whose model fits the noise of these data and little else.
    pub warnings: Vec<String>,
    /// The checked parameters it was identified with.
    pub params: Checked,
}

/// How many regression reports [`Identified::summary`] lists (the periodic
/// methods solve π·f regressions, 126 for §3.8.2).
pub const SUMMARY_REGRESSIONS: usize = 12;

impl Identified {
    /// The one-line verdict on a periodic model's common basis: `Some` when
    /// the quality checks found it doubtful, naming what failed and what to
    /// try (`lpvsid identify` prints it last, on stderr).
    pub fn basis_doubt(&self) -> Option<String> {
        let q = self.periodic.as_ref()?.quality.as_ref()?;
        let other_basis = if self.params.basis() == Basis::Auto { "" } else { "--basis auto, " };
        (!q.doubts.is_empty())
            .then(|| format!("basis doubtful: {}; try {other_basis}another --nu2, a larger --past, or more data", q.doubts.join("; ")))
    }

    /// The quality report of a periodic model's basis, as `lpvsid identify`
    /// prints it on stderr (empty for the other methods).
    pub fn quality_summary(&self) -> Vec<String> {
        let Some(report) = &self.periodic else { return Vec::new() };
        let Some(q) = &report.quality else { return Vec::new() };
        let misfit = report.misfit_refined;
        let list = |v: &[f64], digits: usize| v.iter().map(|x| format!("{x:.digits$}")).collect::<Vec<_>>().join(" ");
        vec![
            format!(
                "basis quality: misfit {misfit:.3e} = {:.1}× its noise floor {:.3e}; starts tried {} (misfits {}), {} skipped at the floor",
                misfit / q.noise_floor,
                q.noise_floor,
                q.start_misfits.len(),
                q.start_misfits.iter().map(|m| m.map_or("failed".to_string(), |m| format!("{m:.3e}"))).collect::<Vec<_>>().join(" "),
                q.starts_skipped
            ),
            format!(
            "basis quality: one-period transition radius {:.4} (model) vs {:.4} (local models); largest condition of a T_k {:.1}; identification fit {} % of attainable {} %",
            q.model_transition_radius.unwrap_or(f64::NAN),
            q.local_transition_radius.unwrap_or(f64::NAN),
            q.transformation_condition,
            list(&q.identification_fit, 1),
            list(&q.attainable_fit, 1)
        ),
        ]
    }

    /// What the identification found, one line each, as `lpvsid identify`
    /// prints it: the singular values, the order and how it was chosen, the
    /// structure and route (LPV) or the common-basis report (periodic), and
    /// what each regression chose (the first [`SUMMARY_REGRESSIONS`]).
    pub fn summary(&self) -> Vec<String> {
        let fmt_list = |v: &[f64]| v.iter().map(|x| format!("{x:.4e}")).collect::<Vec<_>>().join(" ");
        let p = &self.params;
        let mut out = vec![
            format!("singular values: {}", fmt_list(self.projection.singular_values())),
            format!("order: {} ({})", self.order, if matches!(p.order, Order::Fixed(_)) { "given" } else { "largest gap" }),
        ];
        if p.method.is_lpv() {
            out.push(format!("structure: {}, route: {}", p.resolved_structure(), self.projection.route().unwrap_or("-")));
        }
        if let Some(report) = &self.periodic {
            let note = if p.structure_given() { "" } else { " (model 3.1)" };
            out.push(format!("structure: {}{note}", p.resolved_structure()));
            out.push(format!(
                "phase groups: {} window starts per phase ({} unassigned)",
                report.groups.iter().map(|g| g.to_string()).collect::<Vec<_>>().join(" "),
                report.unassigned
            ));
            out.push(format!(
                "canonical correlations (first {} of 2n): {}",
                self.order,
                report.canonical_correlations.iter().map(|c| format!("{c:.6}")).collect::<Vec<_>>().join(" ")
            ));
            out.push(format!("common basis ({}): LPV misfit of the local models {:.3e} after the CCA, {:.3e} after the refinement; model realised in the {} basis", p.basis, report.misfit_cca, report.misfit_refined, report.chosen));
        }
        let reports = self.projection.reports();
        if reports.len() > SUMMARY_REGRESSIONS {
            let ranks: Vec<usize> = reports.iter().filter_map(|r| r.rank).collect();
            if let (Some(lo), Some(hi)) = (ranks.iter().min(), ranks.iter().max()) {
                out.push(format!(
                    "{} regressions: {}, ranks {lo}–{hi}; the first {SUMMARY_REGRESSIONS}:",
                    reports.len(),
                    reports[0].regularisation
                ));
            }
        }
        for (i, r) in reports.iter().enumerate().take(SUMMARY_REGRESSIONS) {
            out.push(format!("regression {i}: {}", r.summary()));
            if let Some(curve) = r.gcv_summary() {
                out.push(format!("  {curve}"));
            }
        }
        out
    }
}

/// Step 1 of every method: the projection Γ·K·Z0 and its SVD, with kernels
/// from the CPU f64 backend. Checks the parameters against the data first.
/// The projection holds no data: realise it with [`Projection::realise_with`],
/// or make it with [`fit`], which keeps them.
pub fn project(data: &Dataset, params: &impl ParamGuard) -> Result<Projection> {
    project_with(data, params, &CpuBackend)
}

/// [`project`] with a chosen kernel backend (used by the kernel form of the
/// LPV methods and for Θ of the periodic methods).
pub fn project_with(data: &Dataset, params: &impl ParamGuard, backend: &dyn KernelBackend) -> Result<Projection> {
    let checked = params.check()?;
    project_planned(data, &checked, backend, &plan(data, &checked)?, &quiet)
}

/// [`project_with`] along a plan made by [`plan`] for these data and
/// parameters, reporting each stage to `stage`.
pub fn project_planned(
    data: &Dataset,
    params: &impl ParamGuard,
    backend: &dyn KernelBackend,
    plan: &Plan,
    stage: Stage<'_>,
) -> Result<Projection> {
    let opts = params.check()?;
    opts.check_data(data)?;
    let work = opts.working_data(data)?;
    project_work(&work, &opts, backend, plan, stage)
}

/// [`project_planned`] on the working (shaped and scaled) data.
fn project_work(work: &Dataset, opts: &Checked, backend: &dyn KernelBackend, plan: &Plan, stage: Stage<'_>) -> Result<Projection> {
    match opts.method {
        // Every projection records the backend that did its work: the
        // given one where it built Gram matrices or Θ, the CPU where the
        // stored least squares or the explicit M ran on faer alone.
        Method::LtiPbsid | Method::LtiPbsidOpt if plan.chosen.route == Route::Primal => {
            Ok(lti::project_streamed(work, opts, backend, stage)?.with_route(plan.chosen.route.name()).with_backend(backend.name()))
        }
        Method::LtiPbsid | Method::LtiPbsidOpt => {
            Ok(lti::project(work, opts)?.with_route(plan.chosen.route.name()).with_backend(crate::kernel::CpuBackend.name()))
        }
        Method::LpvPbsid | Method::LpvPbsidOpt => lpv::project(work, opts, backend, plan.chosen.route, stage),
        Method::PeriodicPbsid | Method::PeriodicPbsidOpt => {
            let used = if opts.cca == CcaForm::Kernel { backend.name() } else { crate::kernel::CpuBackend.name() };
            Ok(Projection::periodic(periodic::project(work, opts, backend)?, opts.past, opts.future, work.outputs())
                .with_route(plan.chosen.route.name())
                .with_backend(used))
        }
    }
}

/// The kernel backend that the parameters' `backend` asks for, sized as the
/// plan says: by the CPU seconds of the LPV methods' Gram work, by the
/// period for Θ of the periodic methods. The LTI methods' least squares
/// always runs on the CPU.
pub fn choose_backend(params: &impl ParamGuard, plan: &Plan) -> Result<SelectedBackend> {
    let opts = params.check()?;
    match opts.method {
        // The periodic methods' Θ is (l f π)² entries, not Ñ²: size it so.
        m if m.is_periodic() => crate::kernel::select_backend(opts.backend, opts.period.unwrap_or(0)),
        m if m.is_lpv() => crate::kernel::select_backend_for(opts.backend, plan.chosen.seconds),
        _ => Ok(SelectedBackend { backend: Box::new(CpuBackend), reason: "cpu-f64 (least squares)".into() }),
    }
}

/// The whole pipeline: check, plan, choose the backend the parameters ask
/// for ([`choose_backend`]), project, choose the order, realise (C, D, then
/// A, B, K).
pub fn identify(data: &Dataset, params: &impl ParamGuard) -> Result<Identified> {
    let checked = params.check()?;
    let plan = plan(data, &checked)?;
    let chosen = choose_backend(&checked, &plan)?;
    identify_planned(data, &checked, chosen.backend.as_ref(), &plan, &quiet)
}

/// [`identify`] with a given kernel backend (the parameters' `backend` is
/// not consulted).
pub fn identify_with(data: &Dataset, params: &impl ParamGuard, backend: &dyn KernelBackend) -> Result<Identified> {
    let checked = params.check()?;
    identify_planned(data, &checked, backend, &plan(data, &checked)?, &quiet)
}

/// [`identify_with`] along a plan made by [`plan`] for these data and
/// parameters, reporting each stage to `stage`.
pub fn identify_planned(
    data: &Dataset,
    params: &impl ParamGuard,
    backend: &dyn KernelBackend,
    plan: &Plan,
    stage: Stage<'_>,
) -> Result<Identified> {
    let opts = params.check()?;
    let projection = project_planned(data, &opts, backend, plan, stage)?;
    stage("realising the model");
    let order = match opts.order {
        Order::Fixed(n) => n,
        Order::LargestGap => projection.largest_gap_order(),
    };
    let (model, periodic) = projection.realise_reporting(data, order, &opts)?;
    let warnings = underdetermined(plan, &opts, &model);
    Ok(Identified { model, projection, order, periodic, warnings, params: opts })
}

/// How far past its equations a regression may have parameters before
/// identify warns: twice as many is no longer a near-square problem that
/// the numerical rank rescues, but a minimum-norm solution that fits noise.
pub const UNDERDETERMINED_RATIO: f64 = 2.0;

/// The warnings of [`Identified::warnings`]: the predictor regression
/// (unregularised, q > [`UNDERDETERMINED_RATIO`]·Ñ; a regularised one is
/// the kernel form's design and is left to its λ) and the realisation's
/// state and output equations (more parameters per row than equations).
fn underdetermined(plan: &Plan, opts: &Checked, model: &LpvModel) -> Vec<String> {
    let mut out = Vec::new();
    let eq = plan.equations;
    if let (Some(q), crate::solve::Regularisation::None) = (plan.parameters, &opts.regularisation) {
        if q as f64 > UNDERDETERMINED_RATIO * eq as f64 {
            out.push(format!("the predictor regression is underdetermined: {q} parameters per output against {eq} equations ({:.1}× as many), with no regularisation; its minimum-norm solution fits the noise: use more samples, a smaller past window, or Tikhonov regularisation", q as f64 / eq as f64));
        }
    }
    let (n, r, l) = (model.order(), model.inputs(), model.outputs());
    let count = |list: usize, size: usize| list * size;
    let state = count(model.a().len().min(if opts.constant_a() { 1 } else { usize::MAX }), n)
        + count(model.b().len(), r)
        + count(model.k().len(), l);
    let output = count(model.c().len(), n) + if opts.feedthrough { count(model.d().len(), r) } else { 0 };
    for (what, p, e) in [("state equation", state, eq.saturating_sub(1)), ("output equation", output, eq)] {
        if p > e {
            out.push(format!("the realisation's {what} is underdetermined: {p} parameters per row against {e} equations: the model is not determined by these data; use more samples or a lower order"));
        }
    }
    out
}

/// Step 1 of every method, bound to its data: the projection Γ·K·Z0 and its
/// SVD (CPU f64 backend), keeping the working data, scales and options, so
/// that [`Projection::realise`] needs only the order. Validates and plans
/// first, as [`identify`] does.
///
/// ```
/// # use lpvsid::{cases::Verdult, identify::LpvParams};
/// let exp = Verdult::builtin().generate(600, Some(40.0), 1)?;
/// let proj = lpvsid::fit(&exp.train, &LpvParams::opt(3, 3))?;
/// let sv = proj.singular_values();
/// let model = proj.realise(4)?;
/// assert_eq!((model.order(), sv.len()), (4, 9));
/// # Ok::<(), lpvsid::Error>(())
/// ```
pub fn fit(data: &Dataset, params: &impl ParamGuard) -> Result<Projection> {
    let checked = params.check()?;
    let plan = plan(data, &checked)?;
    let chosen = choose_backend(&checked, &plan)?;
    fit_planned(data, &checked, chosen.backend.as_ref(), &plan)
}

/// [`fit`] with a given kernel backend (the parameters' `backend` is not
/// consulted).
pub fn fit_with(data: &Dataset, params: &impl ParamGuard, backend: &dyn KernelBackend) -> Result<Projection> {
    let checked = params.check()?;
    let plan = plan(data, &checked)?;
    fit_planned(data, &checked, backend, &plan)
}

/// [`fit`] along a plan (which checked the data).
fn fit_planned(data: &Dataset, opts: &Checked, backend: &dyn KernelBackend, plan: &Plan) -> Result<Projection> {
    let (work, scales) = opts.working_data_and_scales(data)?;
    let proj = project_work(&work, opts, backend, plan, &quiet)?;
    Ok(proj.bind(Bound { work: work.into_owned(), scales, sample_time: data.sample_time(), opts: opts.clone() }))
}
