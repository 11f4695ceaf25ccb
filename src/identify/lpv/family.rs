//! The LPV methods as a family of the pipeline: the bilinear shaping, the
//! routes the options allow and their estimates, the backend sized by the
//! Gram work, the projection and the model record.

use super::super::family::{shared_provenance, Family};
use super::super::params::{LpvChecked, Route, Selection, Stage};
use super::super::plan::{Dims, Plan, Prepared, Rates, RouteEstimate};
use super::super::projection::Projection;
use super::estimate;
use super::project;
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{KernelBackend, SelectedBackend};
use crate::model::{Provenance, Structure};
use faer::Mat;
use std::borrow::Cow;

impl Family for LpvChecked {
    fn structure(&self) -> Structure {
        self.resolved_structure()
    }

    /// The data as given, or with µ = [1; u] for bilinear identification
    /// (eq. 4.22; any scheduling in the data is ignored).
    fn shape<'a>(&self, data: &'a Dataset) -> Result<Cow<'a, Dataset>> {
        if !self.bilinear {
            return Ok(Cow::Borrowed(data));
        }
        if data.inputs() == 0 {
            return Err(Error::param("bilinear", "bilinear identification schedules on the inputs; the data have none"));
        }
        if self.common.offsets == super::super::params::OffsetMode::Estimate {
            return Err(Error::param(
                "offsets",
                "bilinear identification schedules on the inputs themselves: their mean cannot be removed (`offsets = none`)",
            ));
        }
        let u = data.u();
        let mu = Mat::from_fn(u.nrows() + 1, data.samples(), |i, k| if i == 0 { 1.0 } else { u[(i - 1, k)] });
        Ok(Cow::Owned(data.with_scheduling(mu)?))
    }

    fn estimates(&self, dims: &Dims, _work: &Dataset, prepared: &Prepared, rates: &Rates) -> Vec<RouteEstimate> {
        let rows = estimate::Independent::of(prepared);
        estimate::routes(self).into_iter().map(|route| estimate::estimate(route, dims, self, rates, &rows)).collect()
    }

    /// The kernel layout of the data and each regression's exactly
    /// dependent rows, where the primal route may be taken with a penalty
    /// that allows dropping them (and its regressor table is of a size the
    /// route could hold).
    fn prepare(&self, work: &Dataset) -> Result<Prepared> {
        super::prepare(self, work)
    }

    fn regression_rows(&self, dims: &Dims, _work: &Dataset) -> Option<usize> {
        estimate::regression_rows(dims, self)
    }

    fn what_would_fit(&self, dims: &Dims) -> Vec<String> {
        estimate::what_would_fit(dims, self)
    }

    /// Sized by the CPU seconds of the Gram work.
    fn select_backend(&self, plan: &Plan) -> Result<SelectedBackend> {
        crate::kernel::select_backend_for(self.backend, plan.chosen.seconds)
    }

    fn project(
        &self,
        work: &Dataset,
        prepared: &Prepared,
        backend: &dyn KernelBackend,
        route: Route,
        stage: Stage<'_>,
    ) -> Result<Projection> {
        project(work, self, prepared, backend, route, stage)
    }

    fn provenance(&self, order: usize) -> Provenance {
        let mut p = shared_provenance(self, order);
        p.structure = Some(self.resolved_structure().to_string());
        p.form = Some(self.form.to_string());
        p.regularisation = Some(self.regularisation.to_string());
        p.bilinear = Some(self.bilinear);
        p.selection = Some(match self.selection {
            Selection::All => "all".into(),
            Selection::Count(m) => format!("count:{m}"),
            Selection::Tolerance(e) => format!("tol:{e}"),
        });
        p
    }
}
