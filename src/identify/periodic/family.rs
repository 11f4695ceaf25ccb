//! The periodic methods as a family of the pipeline: the per-phase route's
//! estimate, the projection, and the realisation that lets the candidate
//! common bases compete (`basis = auto`) and completes the winner's quality
//! report.

use super::super::family::{shared_provenance, Family, Realised};
use super::super::params::{CcaForm, PeriodicChecked, Route, Stage};
use super::super::plan::{Dims, Plan, Prepared, Rates, RouteEstimate};
use super::super::projection::Projection;
use super::super::realise::realise_at;
use super::{candidate_rank, project, PeriodicCandidates, PeriodicStates};
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{CpuBackend, KernelBackend, SelectedBackend};
use crate::model::{LpvModel, Provenance, Structure};
use std::borrow::Cow;

/// One stored least-squares regression per phase, and the CCA.
fn per_phase(d: &Dims, opts: &PeriodicChecked, rates: &Rates) -> RouteEstimate {
    // Per phase: the ARX regressor (q × Ñ/π) and its SVD; all phases'
    // Γ_k·K_k·Z_k (f·l × Ñ) and right singular vectors; Θ or M.
    let nz = (d.r + d.l) as u64;
    let regressions = opts.windows.regressions(opts.variant);
    let widest = regressions.end as u64 - 1;
    let pi = opts.period() as u64;
    let q = widest * nz + d.r as u64;
    let cols = d.nt as u64 / pi + 1;
    let fl = (opts.future() * d.l) as u64;
    let side = fl * pi;
    let bytes = 8 * (q * (3 * cols + q) + 3 * fl * d.nt as u64 + 4 * side * side);
    let flops = 6.0 * (d.nt as f64) * (q as f64).powi(2) * regressions.len() as f64 + 9.0 * (side as f64).powi(3);
    RouteEstimate::least_squares(Route::PerPhase, d, rates, bytes, flops, format!("π = {pi} phases of q = {q} regressors"))
}

/// The primary common-basis states of order n and, with `basis = auto`,
/// the other candidates (named) to compare them with; the candidates share
/// the order's local models and CCA.
fn candidates(projection: &Projection, n: usize) -> Result<PeriodicCandidates> {
    let parts =
        projection.periodic_parts().ok_or_else(|| Error::Numerical("a periodic method's projection has no periodic parts".into()))?;
    projection.check_order(n)?;
    let order = parts.order(n)?;
    let primary = parts.states(&order)?;
    let others = if parts.compare_bases() { parts.alternatives(&order) } else { Vec::new() };
    Ok((primary, others))
}

/// The model of each candidate basis, ranked by [`candidate_rank`]: the
/// simulation on the identification data (a diverging model scores 0)
/// where that is a fair test, the misfit where not, and a transition
/// radius unlike the data's last. The winner's report names it and carries
/// its quality.
fn compete(opts: &PeriodicChecked, projection: &Projection, work: &Dataset, n: usize) -> Result<Realised> {
    let (ps, others) = candidates(projection, n)?;
    let parts = projection.periodic_parts().expect("candidates come from periodic parts");
    let structure = opts.resolved_structure();
    let with_d = opts.windows.feedthrough;
    let vafs = |m: &LpvModel| m.simulate(work, None).ok().and_then(|y| crate::score::vaf(work.y(), y.as_ref()).ok());
    let mean = |v: &Option<Vec<f64>>| v.as_ref().map_or(0.0, |v| v.iter().sum::<f64>() / v.len().max(1) as f64);
    // (rank, model, states, fit, the model's transition radius, name).
    let score = |m: LpvModel, st: PeriodicStates, name: String| {
        let (fit, radius) = (vafs(&m), parts.model_transition_radius(&m).ok());
        let rank = candidate_rank(st.findings.local_transition_radius, radius, mean(&fit), st.report.misfit_refined);
        (rank, m, st, fit, radius, name)
    };
    let primary_name = ps.report.chosen.clone();
    let model = realise_at(work, ps.states.as_ref(), &ps.times, structure, with_d)?;
    let mut best = score(model, ps, primary_name);
    for (name, alt) in others {
        // A candidate whose basis is singular is skipped, not fatal.
        let Ok(alt) = alt else { continue };
        let Ok(other) = realise_at(work, alt.states.as_ref(), &alt.times, structure, with_d) else {
            continue;
        };
        let scored = score(other, alt, name);
        if scored.0 > best.0 {
            best = scored;
        }
    }
    let (_, model, chosen, fit, radius, name) = best;
    let mut report = chosen.report;
    report.quality = Some(chosen.findings.into_quality(radius, fit.unwrap_or_else(|| vec![0.0; work.outputs()]), work.y()));
    report.chosen = name;
    Ok((model, Some(report)))
}

impl Family for PeriodicChecked {
    fn structure(&self) -> Structure {
        self.resolved_structure()
    }

    /// A constant A needs a constant first scheduling column to carry it
    /// (A(µ) = µ_1 A_1).
    fn check_data(&self, data: &Dataset) -> Result<()> {
        if self.constant_a() && data.scheduling() > 1 {
            let first = data.mu()[(0, 0)];
            if !(first != 0.0 && data.mu().row(0).iter().all(|&v| v == first)) {
                return Err(Error::param(
                    "constant_a",
                    "the first scheduling column must be constant (e.g. 1): it carries the constant A (A(µ) = µ_1 A_1)",
                ));
            }
        }
        // Before the planner: a period too long for the data is that, not a
        // memory estimate for phases that could never be filled.
        super::check_periods(data, self).map(|_| ())
    }

    /// The data as given.
    fn shape<'a>(&self, data: &'a Dataset) -> Result<Cow<'a, Dataset>> {
        Ok(Cow::Borrowed(data))
    }

    fn estimates(&self, dims: &Dims, _work: &Dataset, _prepared: &Prepared, rates: &Rates) -> Vec<RouteEstimate> {
        vec![per_phase(dims, self, rates)]
    }

    /// None over all samples: the per-phase regressions are checked when
    /// the data are projected.
    fn regression_rows(&self, _dims: &Dims, _work: &Dataset) -> Option<usize> {
        None
    }

    /// Θ is (l f π)² entries, not Ñ²: sized by the period.
    fn select_backend(&self, _plan: &Plan) -> Result<SelectedBackend> {
        crate::kernel::select_backend(self.backend, self.period())
    }

    /// Records the backend that did the work: the given one where it built
    /// Θ, the CPU where the explicit M ran on faer alone.
    fn project(
        &self,
        work: &Dataset,
        _prepared: &Prepared,
        backend: &dyn KernelBackend,
        route: Route,
        _stage: Stage<'_>,
    ) -> Result<Projection> {
        let used = if self.cca == CcaForm::Kernel { backend.name() } else { CpuBackend.name() };
        Ok(Projection::periodic(project(work, self, backend)?, self.past(), self.future(), work.outputs())
            .with_route(route.name())
            .with_backend(used))
    }

    fn realise(&self, projection: &Projection, work: &Dataset, n: usize) -> Result<Realised> {
        compete(self, projection, work, n)
    }

    fn provenance(&self, order: usize) -> Provenance {
        let mut p = shared_provenance(self, order);
        p.structure = Some(self.resolved_structure().to_string());
        p.period = self.period;
        p.nu1 = Some(self.nu1);
        p.nu2 = Some(self.nu2);
        p.almost_periodic = self.almost_periodic;
        p.basis = Some(self.basis.to_string());
        p.constant_a = Some(self.constant_a());
        p.cca = Some(self.cca.to_string());
        p
    }
}
