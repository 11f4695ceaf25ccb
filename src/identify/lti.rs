//! LTI PBSID and PBSIDopt (thesis appendix B): the ARX regressions (B.3) on
//! the stacked data matrices (B.2a–c) and Γ·K·Z0 by (B.4) or (B.5).

use super::params::{Checked, Stage};
use super::projection::Projection;
use crate::data::Dataset;
use crate::error::Result;
use crate::linalg::lstsq_rows;
use crate::solve::SolveReport;
use faer::Mat;

/// z_k = [u_k; y_k] for every sample ((r+l) × N).
fn stacked_z(data: &Dataset) -> Mat<f64> {
    let (r, l) = (data.inputs(), data.outputs());
    Mat::from_fn(r + l, data.samples(), |i, k| if i < r { data.u()[(i, k)] } else { data.y()[(i - r, k)] })
}

/// The regressor of regression i: Z_i (eq. B.2c: z_k … z_{k+p+i-1} stacked,
/// earliest first) on top of U_i (u_{k+p+i}, when D is estimated), one column
/// per k = 0..Ñ-1.
fn regressor(z: &Mat<f64>, u: faer::MatRef<'_, f64>, window: usize, ncols: usize, feedthrough: bool) -> Mat<f64> {
    let nz = z.nrows();
    let r = if feedthrough { u.nrows() } else { 0 };
    Mat::from_fn(
        window * nz + r,
        ncols,
        |row, k| {
            if row < window * nz {
                z[(row % nz, k + row / nz)]
            } else {
                u[(row - window * nz, k + window)]
            }
        },
    )
}

/// The number of regression columns Ñ needs, at least, for the largest ARX
/// regression to be determined: (p + i_max)(r + l) + r.
pub(crate) fn regressors(data: &Dataset, opts: &Checked) -> usize {
    let window = if opts.method.is_opt() { opts.past } else { opts.past + opts.future - 1 };
    window * (data.inputs() + data.outputs()) + if opts.feedthrough { data.inputs() } else { 0 }
}

/// The same regressions along the streamed primal route (Gram matrices of
/// the ARX regressors summed over blocks of samples; the LPV regressor with
/// µ ≡ 1 is exactly (B.2c)'s, lag by lag u then y, then u_{k+w}): for
/// records whose stored regressor would not fit the memory limit.
pub(super) fn project_streamed(
    data: &Dataset,
    opts: &Checked,
    backend: &dyn crate::kernel::KernelBackend,
    stage: Stage<'_>,
) -> Result<Projection> {
    let (p, f, l) = (opts.past, opts.future, data.outputs());
    let q = regressors(data, opts);
    let nt = data.check_windows(p, f, q, &format!("the largest ARX regression of {} has {q} regressors", opts.method))?;
    let kd = crate::kernel::KernelData::new(data);
    let (gkz, reports) = super::lpv::primal_form(&kd, &super::lpv::Parts::new(opts), opts, nt, backend, stage)?;
    Projection::new(gkz, p, f, l, reports)
}

pub(super) fn project(data: &Dataset, opts: &Checked) -> Result<Projection> {
    let (p, f, l) = (opts.past, opts.future, data.outputs());
    let q = regressors(data, opts);
    let nt = data.check_windows(p, f, q, &format!("the largest ARX regression of {} has {q} regressors", opts.method))?;
    let z = stacked_z(data);
    let nz = z.nrows();
    let target = |i: usize| data.y().subcols(p + i, nt);
    let mut gkz = Mat::zeros(f * l, nt);
    let mut ranks = Vec::new();
    if opts.method.is_opt() {
        // (B.3) for i = 0, then (B.5): block row i applies the Markov
        // parameters of row 0 shifted by i blocks, [ΓKZ0]_i = Σ_{j=i}^{p-1} θ_{j-i} z_{k+j}.
        let ls = lstsq_rows(regressor(&z, data.u(), p, nt, opts.feedthrough).as_ref(), target(0), "ARX (B.3)")?;
        ranks.push(SolveReport::least_squares(ls.rank));
        for i in 0..f {
            let mut block = gkz.as_mut().subrows_mut(i * l, l);
            for j in i..p {
                let theta = ls.theta.as_ref().subcols((j - i) * nz, nz);
                block += theta * z.as_ref().subcols(j, nt);
            }
        }
    } else {
        // (B.3) for every i with window p + i, then (B.4): block row i is the
        // first p blocks of C·K_{p+i} applied to Z0.
        let z0 = regressor(&z, data.u(), p, nt, false);
        for i in 0..f {
            let ls = lstsq_rows(regressor(&z, data.u(), p + i, nt, opts.feedthrough).as_ref(), target(i), "ARX (B.3)")?;
            ranks.push(SolveReport::least_squares(ls.rank));
            let ck = ls.theta.as_ref().subcols(0, p * nz);
            gkz.as_mut().subrows_mut(i * l, l).copy_from(ck * &z0);
        }
    }
    Projection::new(gkz, p, f, l, ranks)
}
