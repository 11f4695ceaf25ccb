//! LTI PBSID and PBSIDopt (thesis appendix B): the ARX regressions (B.3) on
//! the stacked data matrices (B.2a–c) and Γ·K·Z0 by (B.4) or (B.5).

use super::family::{shared_provenance, Family};
use super::params::{LpvChecked, LpvParams, LtiChecked, Route, Stage};
use super::plan::{Dims, Plan, Prepared, Rates, RouteEstimate};
use super::projection::Projection;
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{CpuBackend, KernelBackend, SelectedBackend};
use crate::linalg::lstsq_rows;
use crate::model::{Provenance, Structure};
use crate::solve::SolveReport;
use faer::Mat;
use std::borrow::Cow;

/// z_k = [u_k; y_k] for every sample ((r+l) × N).
fn stacked_z(data: &Dataset) -> Mat<f64> {
    let (r, l) = (data.inputs(), data.outputs());
    Mat::from_fn(r + l, data.samples(), |i, k| if i < r { data.u()[(i, k)] } else { data.y()[(i - r, k)] })
}

/// The regressor of regression i: Z_i (eq. B.2c: z_k … z_{k+p+i-1} stacked,
/// earliest first) on top of U_i (u_{k+p+i}, when D is estimated), one column
/// per window start k of `starts` (k = 0..Ñ-1 for a single record; the
/// experiments' own windows for several).
fn regressor(z: &Mat<f64>, u: faer::MatRef<'_, f64>, window: usize, starts: &[usize], feedthrough: bool) -> Mat<f64> {
    let nz = z.nrows();
    let r = if feedthrough { u.nrows() } else { 0 };
    Mat::from_fn(window * nz + r, starts.len(), |row, c| {
        let k = starts[c];
        if row < window * nz {
            z[(row % nz, k + row / nz)]
        } else {
            u[(row - window * nz, k + window)]
        }
    })
}

/// The columns of `m` at `starts` shifted by `lag`.
fn gather(m: faer::MatRef<'_, f64>, starts: &[usize], lag: usize) -> Mat<f64> {
    Mat::from_fn(m.nrows(), starts.len(), |a, c| m[(a, starts[c] + lag)])
}

/// Every window start of the regressions, experiment after experiment.
fn window_starts(data: &Dataset, p: usize, f: usize) -> Vec<usize> {
    data.window_columns(p, f).into_iter().flatten().collect()
}

/// The number of regression columns Ñ needs, at least, for the largest ARX
/// regression to be determined: (p + i_max)(r + l) + r.
pub(crate) fn regressors(data: &Dataset, opts: &LtiChecked) -> usize {
    let window = opts.windows.regressions(opts.variant).end - 1;
    window * (data.inputs() + data.outputs()) + if opts.windows.feedthrough { data.inputs() } else { 0 }
}

/// The same regressions along the streamed primal route (Gram matrices of
/// the ARX regressors summed over blocks of samples; the LPV regressor with
/// µ ≡ 1 is exactly (B.2c)'s, lag by lag u then y, then u_{k+w}): for
/// records whose stored regressor would not fit the memory limit.
fn project_streamed(data: &Dataset, opts: &LtiChecked, backend: &dyn KernelBackend, stage: Stage<'_>) -> Result<Projection> {
    let (p, f, l) = (opts.past(), opts.future(), data.outputs());
    let q = regressors(data, opts);
    let nt = data.check_windows(p, f, q, &format!("the largest ARX regression of {} has {q} regressors", opts.method()))?;
    let kd = crate::kernel::KernelData::new(data);
    let lpv = as_lpv(opts);
    let joined = super::lpv::Joined::of(data, p, f, backend);
    let job = super::lpv::Job {
        kd: &kd,
        parts: &super::lpv::Parts::new(&lpv),
        opts: &lpv,
        nt,
        backend: joined.backend(backend),
        starts: joined.starts(),
        // Not looked for while planning (m = 1: nothing to reduce).
        reductions: &[],
    };
    let (gkz, reports) = super::lpv::primal_form(job, stage)?;
    Ok(Projection::from_packed(gkz, p, f, l, reports)?.with_columns(joined.into_starts()))
}

fn project(data: &Dataset, opts: &LtiChecked) -> Result<Projection> {
    let (p, f, l) = (opts.past(), opts.future(), data.outputs());
    let q = regressors(data, opts);
    let nt = data.check_windows(p, f, q, &format!("the largest ARX regression of {} has {q} regressors", opts.method()))?;
    let z = stacked_z(data);
    let nz = z.nrows();
    let starts = window_starts(data, p, f);
    debug_assert_eq!(starts.len(), nt);
    let target = |i: usize| gather(data.y(), &starts, p + i);
    let mut gkz = Mat::zeros(f * l, nt);
    let mut ranks = Vec::new();
    if opts.method().is_opt() {
        // (B.3) for i = 0, then (B.5): block row i applies the Markov
        // parameters of row 0 shifted by i blocks, [ΓKZ0]_i = Σ_{j=i}^{p-1} θ_{j-i} z_{k+j}.
        let ls = lstsq_rows(regressor(&z, data.u(), p, &starts, opts.windows.feedthrough).as_ref(), target(0).as_ref(), "ARX (B.3)")?;
        ranks.push(SolveReport::least_squares(ls.rank));
        for i in 0..f {
            let mut block = gkz.as_mut().subrows_mut(i * l, l);
            for j in i..p {
                let theta = ls.theta.as_ref().subcols((j - i) * nz, nz);
                block += theta * gather(z.as_ref(), &starts, j);
            }
        }
    } else {
        // (B.3) for every i with window p + i, then (B.4): block row i is the
        // first p blocks of C·K_{p+i} applied to Z0.
        let z0 = regressor(&z, data.u(), p, &starts, false);
        for i in 0..f {
            let ls =
                lstsq_rows(regressor(&z, data.u(), p + i, &starts, opts.windows.feedthrough).as_ref(), target(i).as_ref(), "ARX (B.3)")?;
            ranks.push(SolveReport::least_squares(ls.rank));
            let ck = ls.theta.as_ref().subcols(0, p * nz);
            gkz.as_mut().subrows_mut(i * l, l).copy_from(ck * &z0);
        }
    }
    let several = data.experiments().len() > 1;
    Ok(Projection::new(gkz, p, f, l, ranks)?.with_columns(several.then_some(starts)))
}

/// The LPV view of the LTI parameters, for the streamed primal route: µ ≡ 1,
/// every matrix constant, no regularisation.
fn as_lpv(opts: &LtiChecked) -> LpvChecked {
    let p = LpvParams::new(opts.variant, opts.past(), opts.future());
    LpvChecked(LpvParams { windows: opts.windows, common: opts.common, structure: Some(Structure::CONSTANT), ..p })
}

/// The stored regressors by an SVD least squares.
fn least_squares(d: &Dims, opts: &LtiChecked, work: &Dataset, rates: &Rates) -> RouteEstimate {
    let q = regressors(work, opts) as f64;
    let nt = d.nt as f64;
    let regressions = opts.windows.regressions(opts.variant).len() as f64;
    let flops = regressions * 6.0 * nt * q * q;
    let bytes = 8 * (q as u64) * (3 * d.nt as u64 + q as u64) + 8 * (d.samples * (d.r + d.l)) as u64 + d.common_bytes(opts.future());
    RouteEstimate::least_squares(Route::LeastSquares, d, rates, bytes, flops, format!("q = {q} regressors"))
}

impl Family for LtiChecked {
    fn structure(&self) -> Structure {
        Structure::CONSTANT
    }

    /// The data without scheduling.
    fn shape<'a>(&self, data: &'a Dataset) -> Result<Cow<'a, Dataset>> {
        Ok(Cow::Owned(data.without_scheduling()))
    }

    /// The stored least squares, or the streamed primal Gram for records
    /// too long to store.
    fn estimates(&self, dims: &Dims, work: &Dataset, _prepared: &Prepared, rates: &Rates) -> Vec<RouteEstimate> {
        vec![least_squares(dims, self, work, rates), super::lpv::estimate::primal(dims, &as_lpv(self), rates, &Default::default())]
    }

    fn regression_rows(&self, _dims: &Dims, work: &Dataset) -> Option<usize> {
        Some(regressors(work, self))
    }

    /// The CPU: the least squares runs on faer.
    fn select_backend(&self, _plan: &Plan) -> Result<SelectedBackend> {
        Ok(SelectedBackend { backend: Box::new(CpuBackend), reason: "cpu-f64 (least squares)".into() })
    }

    /// Records the backend that did the work: the given one where it built
    /// the primal Gram, the CPU where the stored least squares ran on faer.
    fn project(
        &self,
        work: &Dataset,
        _prepared: &Prepared,
        backend: &dyn KernelBackend,
        route: Route,
        stage: Stage<'_>,
    ) -> Result<Projection> {
        match route {
            Route::Primal => Ok(project_streamed(work, self, backend, stage)?.with_route(route.name()).with_backend(backend.name())),
            Route::LeastSquares => Ok(project(work, self)?.with_route(route.name()).with_backend(CpuBackend.name())),
            other => Err(Error::Numerical(format!("the LTI methods have no {} route", other.name()))),
        }
    }

    fn provenance(&self, order: usize) -> Provenance {
        shared_provenance(self, order)
    }
}
