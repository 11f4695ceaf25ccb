//! [`Problem`]: checked parameters bound to their data. Binding validates
//! the data against the parameters, shapes and scales them once, and plans
//! the route once; the problem then holds the working data, the scales,
//! the plan and the kernel backend, and every later stage reads them from
//! it.
//!
//! ```
//! # use lpvsid::{cases::Verdult, identify::{LpvParams, ParamGuard}};
//! let exp = Verdult::builtin().generate(600, Some(40.0), 1)?;
//! let problem = LpvParams::opt(3, 3).check()?.bind(&exp.train)?;
//! println!("{}", problem.plan().summary());
//! let projection = problem.project()?;
//! let model = projection.realise(4)?;
//! assert_eq!(model.order(), 4);
//! # Ok::<(), lpvsid::Error>(())
//! ```

use super::family::check_data;
use super::identified::{underdetermined, Identified};
use super::params::{quiet, Checked, LpvChecked, LtiChecked, Order, PeriodicChecked, Stage};
use super::plan::{Dims, Plan, Rates};
use super::prepare::scaled;
use super::projection::{Bound, Projection};
use crate::data::Dataset;
use crate::error::Result;
use crate::kernel::KernelBackend;
use std::fmt;
use std::sync::Arc;

/// Checked parameters bound to their data: made by `check()?.bind(&data)`
/// (or inside [`identify`](super::identify()), [`fit`](super::fit()) and
/// [`plan`](super::plan())).
#[derive(Clone)]
pub struct Problem<'b> {
    bound: Bound,
    backend: Option<(Backend<'b>, String)>,
    observer: Option<Observer>,
}

/// A stage observer the problem keeps (see [`Problem::with_observer`]).
type Observer = Arc<dyn Fn(&str) + Send + Sync>;

/// The kernel backend of a problem: one the caller lends, or the one the
/// parameters chose.
#[derive(Clone)]
enum Backend<'b> {
    Lent(&'b dyn KernelBackend),
    Chosen(Arc<dyn KernelBackend>),
}

impl Backend<'_> {
    fn get(&self) -> &dyn KernelBackend {
        match self {
            Backend::Lent(b) => *b,
            Backend::Chosen(b) => b.as_ref(),
        }
    }
}

impl fmt::Debug for Problem<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Problem")
            .field("params", &self.bound.params)
            .field("plan", &self.bound.plan)
            .field("backend", &self.backend.as_ref().map(|(b, _)| b.get().name()))
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
thread_local! {
    /// How many problems this thread has bound (the only place working data are made).
    pub(crate) static BOUND: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

impl<'b> Problem<'b> {
    /// Binds checked parameters to data: the data checks, the working
    /// (shaped and scaled) data and the plan, each once. Refuses, before
    /// any work, a problem whose cheapest exact route is over the memory
    /// limit.
    fn new(params: Checked, data: &Dataset) -> Result<Self> {
        #[cfg(test)]
        BOUND.with(|b| b.set(b.get() + 1));
        let family = params.family();
        check_data(family, data)?;
        let shaped = family.shape(data)?;
        let (shaped, offsets) = match family.common().offsets {
            super::params::OffsetMode::None => (shaped, None),
            super::params::OffsetMode::Estimate => {
                let (centred, offsets) = super::prepare::centred(&shaped)?;
                (std::borrow::Cow::Owned(centred), Some(offsets))
            }
        };
        let (work, scales) = scaled(shaped, family.common().scale)?;
        let dims = Dims::new(&work, family.windows());
        let prepared = family.prepare(&work)?;
        let plan = Plan::choose(
            family.estimates(&dims, &work, &prepared, &Rates::DEV_2C),
            family.common().memory_limit,
            family.regression_rows(&dims, &work),
            dims.nt,
            || family.what_would_fit(&dims),
        )?;
        let data_warnings = super::identified::data_warnings(data, offsets.is_none());
        let bound = Bound { work, scales, sample_time: data.sample_time(), plan, params, data_warnings, offsets, prepared };
        Ok(Problem { bound, backend: None, observer: None })
    }

    /// The checked parameters.
    pub fn params(&self) -> &Checked {
        &self.bound.params
    }

    /// The plan: the route taken, its estimate, and the routes considered.
    pub fn plan(&self) -> &Plan {
        &self.bound.plan
    }

    /// The chosen route priced at other rates (a machine's own, as
    /// [`crate::bench::measure_rates`] measures them): the route, its flops
    /// and bytes as planned, its seconds at `rates`.
    pub fn estimate_at(&self, rates: &Rates) -> Option<super::plan::RouteEstimate> {
        let family = self.bound.params.family();
        let dims = Dims::new(&self.bound.work, family.windows());
        family.estimates(&dims, &self.bound.work, &self.bound.prepared, rates).into_iter().find(|e| e.route == self.bound.plan.chosen.route)
    }

    /// The working data: shaped for the method (no scheduling for the LTI
    /// methods, µ = [1; u] for bilinear identification) and scaled to unit
    /// variance per channel when `scale` is set.
    pub fn data(&self) -> &Dataset {
        &self.bound.work
    }

    /// Runs the kernels on this backend instead of the one the parameters'
    /// `backend` asks for (studies pin the CPU f64 backend this way).
    pub fn with_backend(mut self, backend: &'b dyn KernelBackend) -> Self {
        let reason = format!("{} (given)", backend.name());
        self.backend = Some((Backend::Lent(backend), reason));
        self
    }

    /// Chooses the backend the parameters' `backend` asks for, sized as the
    /// plan says (by the CPU seconds of the LPV methods' Gram work, by the
    /// period for Θ of the periodic methods; the LTI methods' least squares
    /// runs on the CPU), unless one was given. [`Problem::project`] does it
    /// when it has not been done.
    pub fn choose_backend(mut self) -> Result<Self> {
        if self.backend.is_none() {
            let chosen = self.bound.params.family().select_backend(&self.bound.plan)?;
            self.backend = Some((Backend::Chosen(Arc::from(chosen.backend)), chosen.reason));
        }
        Ok(self)
    }

    /// The name of the backend chosen or given (`None` before
    /// [`Problem::choose_backend`]).
    pub fn backend_name(&self) -> Option<String> {
        self.backend.as_ref().map(|(b, _)| b.get().name())
    }

    /// One line on the backend chosen: its name, adapter and precision, and
    /// why (`None` before [`Problem::choose_backend`]).
    pub fn backend_reason(&self) -> Option<&str> {
        self.backend.as_ref().map(|(_, r)| r.as_str())
    }

    /// Calls `observer` with a short description as a long identification
    /// enters each stage (the CLI shows it on a spinner).
    pub fn with_observer(mut self, observer: impl Fn(&str) + Send + Sync + 'static) -> Self {
        self.observer = Some(Arc::new(observer));
        self
    }

    /// Step 1 of every method: the projection Γ·K·Z0 and its SVD along the
    /// planned route. The projection owns the problem, so that
    /// [`Projection::realise`] needs only the order.
    pub fn project(self) -> Result<Projection> {
        let observer = self.observer.clone();
        self.project_observed(stage_of(&observer))
    }

    fn project_observed(self, stage: Stage<'_>) -> Result<Projection> {
        let problem = self.choose_backend()?;
        let (backend, _) = problem.backend.as_ref().expect("choose_backend sets the backend");
        let mut bound = problem.bound;
        // What planning prepared goes with the projection: its kernel
        // layout is a copy of the data (72 MB at §4.8.1's N = 10⁶), not to
        // be held through the realisation.
        let prepared = std::mem::take(&mut bound.prepared);
        let projection = bound.params.family().project(&bound.work, &prepared, backend.get(), bound.plan.chosen.route, stage)?;
        drop(prepared);
        Ok(projection.bind(bound))
    }

    /// The whole pipeline from the bound data: project, choose the order
    /// (given, or the largest gap), realise (C, D, then A, B, K), refine.
    pub fn identify(self) -> Result<Identified> {
        let observer = self.observer.clone();
        let stage = stage_of(&observer);
        let projection = self.project_observed(stage)?;
        stage("realising the model");
        let order = match projection.params().family().windows().order {
            Order::Fixed(n) => n,
            Order::LargestGap => projection.largest_gap_order(),
        };
        let (model, periodic) = projection.realise_reporting(order)?;
        let mut warnings = projection.bound().data_warnings.clone();
        warnings.extend(super::identified::regularisation_edges(projection.reports()));
        warnings.extend(underdetermined(projection.plan(), projection.params(), &model));
        Ok(Identified { model, projection, order, periodic, warnings })
    }
}

/// The stage observer a problem was given, or the one that ignores stages.
fn stage_of(observer: &Option<Observer>) -> Stage<'_> {
    match observer {
        Some(f) => f.as_ref(),
        None => &quiet,
    }
}

impl Checked {
    /// Binds the parameters to their data ([`Problem`]).
    pub fn bind(self, data: &Dataset) -> Result<Problem<'static>> {
        Problem::new(self, data)
    }
}

macro_rules! bind_family {
    ($($t:ty),*) => {$(
        impl $t {
            /// Binds the parameters to their data ([`Problem`]).
            pub fn bind(self, data: &Dataset) -> Result<Problem<'static>> {
                Problem::new(self.into(), data)
            }
        }
    )*};
}
bind_family!(LtiChecked, LpvChecked, PeriodicChecked);

#[cfg(all(test, feature = "cases"))]
mod tests {
    use super::BOUND;
    use crate::identify::params::CHECKS;
    use crate::identify::{LpvParams, Params};

    fn counted(run: impl FnOnce()) -> (usize, usize) {
        let (c0, b0) = (CHECKS.with(|c| c.get()), BOUND.with(|b| b.get()));
        run();
        (CHECKS.with(|c| c.get()) - c0, BOUND.with(|b| b.get()) - b0)
    }

    /// One identification checks its parameters once and makes its working
    /// data once (one bound problem), whatever the family and entry point.
    #[test]
    fn identify_checks_once_and_binds_once() {
        let exp = crate::cases::Verdult::builtin().generate(400, Some(40.0), 3).unwrap();
        let lpv = LpvParams::opt(3, 3).scale(true);
        assert_eq!(counted(|| drop(crate::identify::identify(&exp.train, &lpv).unwrap())), (1, 1));
        assert_eq!(counted(|| drop(crate::identify::fit(&exp.train, &lpv).unwrap().realise(3).unwrap())), (1, 1));
        let lti = Params::new(crate::identify::Method::LtiPbsid, 4, 3);
        assert_eq!(counted(|| drop(crate::identify::identify(&exp.train, &lti).unwrap())), (1, 1));
        let case = crate::study::Case::FlappingPeriodic;
        let exp = case.generate(2000, Some(10.0), 1).unwrap();
        let periodic = case.default_params();
        assert!(periodic.method().is_periodic());
        assert_eq!(counted(|| drop(crate::identify::identify(&exp.train, &periodic).unwrap())), (1, 1));
    }

    /// A long record (N above the blocked threshold) on the primal route:
    /// its Γ·K·Z0 with the dependent rows dropped (the reduced Gram, and
    /// W_r·Z0_r by faer's GEMM) against the same route keeping every row
    /// (the full Gram, W·Z0 column by column), at a fixed λ. Both solve one
    /// regularised regression whose Gram has condition ~1e8 in its kept
    /// directions: agreement to 1e-9 relative is ~κε with room, and far
    /// below a dropped or wrong row (O(1e-3) and up).
    #[test]
    fn a_long_record_projects_the_same_with_and_without_its_dependent_rows() {
        use crate::identify::{Form, Order};
        let exp = crate::cases::Verdult::builtin().generate(crate::linalg::BLOCKED_ABOVE + 7_000, Some(40.0), 5).unwrap();
        let params =
            LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(crate::solve::Regularisation::tikhonov(5.0)).form(Form::Primal);
        let problem = crate::identify::bind(&exp.train, &params).unwrap();
        let bound = &problem.bound;
        let prepared = &bound.prepared;
        assert!(prepared.reductions.iter().any(Option::is_some), "§4.8.1's regressor has dependent rows");
        let whole = super::super::plan::Prepared {
            kernel_data: prepared.kernel_data.clone(),
            reductions: prepared.reductions.iter().map(|_| None).collect(),
            search_flops: 0.0,
        };
        let family = bound.params.family();
        let backend = crate::kernel::CpuBackend;
        let route = bound.plan.chosen.route;
        let reduced = family.project(&bound.work, prepared, &backend, route, &super::quiet).unwrap();
        let full = family.project(&bound.work, &whole, &backend, route, &super::quiet).unwrap();
        let d = (reduced.gamma_k_z0() - full.gamma_k_z0()).norm_l2() / full.gamma_k_z0().norm_l2();
        assert!(d < 1e-9, "Γ·K·Z0 differs by {d:e}");
    }
}
