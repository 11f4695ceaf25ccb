//! The method-family trait: what every family of methods (LTI, LPV for
//! arbitrary scheduling, periodic scheduling) does at each stage of the
//! pipeline, and the stages every family shares.
//!
//! A family is its checked parameters: `LtiChecked` (`lti.rs`),
//! `LpvChecked` (`lpv/`) and `PeriodicChecked` (`periodic/family.rs`)
//! implement [`Family`], and [`Checked::family`] dispatches to them. The
//! [`Problem`](super::Problem) calls the stages in order: the data checks
//! and the shaping once when it is bound, the route estimates once for the
//! plan, then the projection, the realisation and the refinement. Shared
//! here: the data checks every family needs, the model record's common
//! fields, and the finishing of a realised model (its provenance, the
//! scales undone).

use super::params::{Checked, Order, Route, Shared, Stage, HUGE_VALUE};
use super::periodic::PeriodicReport;
use super::plan::{Dims, Plan, Prepared, Rates, RouteEstimate};
use super::prepare::unscale;
use super::projection::Projection;
use super::realise::realise_at;
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{KernelBackend, SelectedBackend};
use crate::model::{LpvModel, Provenance, RefineReport, SolveRecord, Structure};
use crate::refine::Refinement;
use std::borrow::Cow;

/// A realised model and, for the periodic methods, what the common-basis
/// step found.
pub(crate) type Realised = (LpvModel, Option<PeriodicReport>);

/// One family of methods, stage by stage. Implemented by the checked
/// parameters of each family, so a stage can read every parameter of its
/// family and none of another's.
pub(crate) trait Family: Shared + Sync {
    /// The structure realised: the one given, or the family's default.
    fn structure(&self) -> Structure;

    /// The checks of the data that only this family needs (the shared ones
    /// are [`check_data`]).
    fn check_data(&self, _data: &Dataset) -> Result<()> {
        Ok(())
    }

    /// The data as the method sees them, before any scaling.
    fn shape<'a>(&self, data: &'a Dataset) -> Result<Cow<'a, Dataset>>;

    /// The estimate of every route this family can take on data of these
    /// sizes (the planner picks among them).
    fn estimates(&self, dims: &Dims, work: &Dataset, prepared: &Prepared, rates: &Rates) -> Vec<RouteEstimate>;

    /// What planning computes from the working data for the route to reuse
    /// (nothing, by default).
    fn prepare(&self, _work: &Dataset) -> Result<Prepared> {
        Ok(Prepared::default())
    }

    /// Rows q of the widest predictor regression over all samples, where
    /// the family has one ([`Plan::parameters`]).
    fn regression_rows(&self, dims: &Dims, work: &Dataset) -> Option<usize>;

    /// Ways of making a refused problem fit the memory limit that are this
    /// family's own (the planner adds fewer samples and a larger limit).
    fn what_would_fit(&self, _dims: &Dims) -> Vec<String> {
        Vec::new()
    }

    /// The kernel backend the parameters ask for, sized as the plan says.
    fn select_backend(&self, plan: &Plan) -> Result<SelectedBackend>;

    /// The projection Γ·K·Z0 and its SVD along the planned route.
    fn project(
        &self,
        work: &Dataset,
        prepared: &Prepared,
        backend: &dyn KernelBackend,
        route: Route,
        stage: Stage<'_>,
    ) -> Result<Projection>;

    /// The model of order `n` in the working data's units: by default the
    /// shared least squares from the projection's states.
    fn realise(&self, projection: &Projection, work: &Dataset, n: usize) -> Result<Realised> {
        Ok((
            realise_at(work, projection.states(n)?.as_ref(), &projection.state_times(), self.structure(), self.windows().feedthrough)?,
            None,
        ))
    }

    /// The refinement after the realisation, on the working data: the
    /// prediction-error or output-error fit of [`crate::refine`] where the
    /// parameters ask for one (the same for every family: the model's
    /// structure says what is free).
    fn refine(&self, model: LpvModel, work: &Dataset) -> Result<(LpvModel, Option<RefineReport>)> {
        let settings = &self.common().refine;
        if settings.criterion == Refinement::None {
            return Ok((model, None));
        }
        let (model, report) = crate::refine::refine(&model, work, settings, self.common().memory_limit)?;
        Ok((model, Some(report)))
    }

    /// The parameters as the model records them ([`shared_provenance`]
    /// and the family's own fields).
    fn provenance(&self, order: usize) -> Provenance;
}

impl Checked {
    /// The family of these parameters, for the stages.
    pub(crate) fn family(&self) -> &dyn Family {
        match self {
            Checked::Lti(p) => p,
            Checked::Lpv(p) => p,
            Checked::Periodic(p) => p,
        }
    }
}

/// The checks of the data every family needs: outputs present, magnitudes
/// that the Gram products cannot overflow (unless scaled), the order
/// against f·l; then the family's own.
pub(crate) fn check_data(family: &dyn Family, data: &Dataset) -> Result<()> {
    if data.outputs() == 0 {
        return Err(Error::NoOutputs);
    }
    // Values whose Gram products overflow f64 (a kernel entry multiplies
    // up to w + 2 of them) fail deep inside a decomposition: say so
    // first, with the remedy.
    if !family.common().scale {
        // Column by column over the slices (faer's norm_max of a 3 × 10⁶
        // matrix reduced each 3-entry column on its own: 30 ms of a 10⁶-sample
        // binding, measured); NaN-free data are checked before this.
        let largest =
            |m: faer::MatRef<'_, f64>| (0..m.ncols()).map(|j| m.col(j).iter().fold(0.0f64, |a, v| a.max(v.abs()))).fold(0.0, f64::max);
        let big = [data.u(), data.y(), data.mu()].into_iter().map(largest).fold(0.0, f64::max);
        if big > HUGE_VALUE {
            return Err(Error::DataTooLarge { max: big });
        }
    }
    let w = family.windows();
    if let Order::Fixed(n) = w.order {
        if n > w.future * data.outputs() {
            return Err(Error::OrderTooLarge { order: n, max: w.future * data.outputs(), future: w.future, outputs: data.outputs() });
        }
    }
    family.check_data(data)
}

/// The model record's fields every family has: the method, windows, order
/// and how it was chosen, feed-through and scaling.
pub(crate) fn shared_provenance(family: &dyn Family, order: usize) -> Provenance {
    let w = family.windows();
    Provenance {
        name: family.method().name().to_string(),
        past: w.past,
        future: w.future,
        order,
        order_choice: match w.order {
            Order::Fixed(_) => "given",
            Order::LargestGap => "largest-gap",
        }
        .to_string(),
        feedthrough: w.feedthrough,
        scale: family.common().scale,
        ..Default::default()
    }
}

impl Projection {
    /// Realises the model of order `n` (step 2 of the pipeline; call it for
    /// several orders without projecting again): the family's realisation
    /// on the working data, its refinement, the record of how it was made,
    /// and the model in the data's units.
    pub fn realise(&self, n: usize) -> Result<LpvModel> {
        Ok(self.realise_reporting(n)?.0)
    }

    /// [`Projection::realise`], with the periodic methods' common-basis report.
    pub(crate) fn realise_reporting(&self, n: usize) -> Result<Realised> {
        let bound = self.bound();
        let family = bound.params.family();
        let (model, report) = family.realise(self, &bound.work, n)?;
        let (mut model, refinement) = family.refine(model, &bound.work)?;
        let mut method = family.provenance(n);
        method.refinement = refinement;
        method.backend = self.backend().map(String::from);
        method.route = self.route().map(String::from);
        method.solves = self
            .reports()
            .iter()
            .map(|r| SolveRecord {
                lambda: r.lambda,
                rank: r.rank,
                // For `lpvsid plot gcv`: (λ or rank, GCV) over the grid searched.
                gcv: (!r.gcv_curve.is_empty()).then(|| r.gcv_curve.iter().map(|&(x, g)| [x, g]).collect()),
            })
            .collect();
        if let Some(r) = &report {
            method.basis_chosen = Some(r.chosen.clone());
            method.periodic = Some(r.clone());
        }
        model.method = Some(method);
        model.singular_values = self.singular_values().to_vec();
        model.sample_time = bound.sample_time;
        if let Some((su, sy, sm)) = &bound.scales {
            model = unscale(&model, su, sy, sm)?;
        }
        let model = model.with_offsets(bound.offsets.clone())?;
        Ok((model, report))
    }
}
