//! Preparing the data a method works on, after its family has shaped them
//! (no scheduling for the LTI methods, µ = [1; u] for bilinear
//! identification): the optional per-channel scaling, with its inverse for
//! the identified model. The user's data are never modified.

use crate::data::Dataset;
use crate::error::Result;
use crate::model::LpvModel;
use faer::Mat;
use std::borrow::Cow;

/// The working data from the shaped data: as they are, or with every
/// channel divided by its standard deviation when `scale` is set, and the
/// scales it divided by (for returning the model in the data's units).
/// The user's data are never modified.
pub(crate) fn scaled(work: Cow<'_, Dataset>, scale: bool) -> Result<(Dataset, Option<Scales>)> {
    if !scale {
        return Ok((work.into_owned(), None));
    }
    let (su, sy, sm) = channel_scales(&work);
    let u = Mat::from_fn(work.inputs(), work.samples(), |i, k| work.u()[(i, k)] / su[i]);
    let y = Mat::from_fn(work.outputs(), work.samples(), |i, k| work.y()[(i, k)] / sy[i]);
    let mu =
        if work.scheduling() == 0 { None } else { Some(Mat::from_fn(work.scheduling(), work.samples(), |i, k| work.mu()[(i, k)] / sm[i])) };
    let mut scaled = Dataset::new(u, y, mu)?;
    if let Some(dt) = work.sample_time() {
        scaled = scaled.with_sample_time(dt)?;
    }
    Ok((scaled, Some((su, sy, sm))))
}

/// The data with the means of u and y removed, and those means (the
/// scheduling is left as it is: its first channel is the affine 1).
pub(crate) fn centred(data: &Dataset) -> Result<(Dataset, crate::model::Offsets)> {
    let mean = |m: faer::MatRef<'_, f64>, i: usize| m.row(i).iter().sum::<f64>() / m.ncols() as f64;
    let u0: Vec<f64> = (0..data.inputs()).map(|i| mean(data.u(), i)).collect();
    let y0: Vec<f64> = (0..data.outputs()).map(|i| mean(data.y(), i)).collect();
    let centred = data.less_offsets(&u0, &y0)?;
    Ok((centred, crate::model::Offsets { u: u0, y: y0 }))
}

/// Per-channel scales of the inputs, outputs and scheduling.
pub(crate) type Scales = (Vec<f64>, Vec<f64>, Vec<f64>);

/// Standard deviations of the input, output and scheduling channels (1 for
/// a constant channel, such as the affine µ = 1, which scaling leaves alone).
fn channel_scales(data: &Dataset) -> Scales {
    // Where the variance itself overflows (data near 1e200), the standard
    // deviation of x/max|x| times max|x|; the direct formula otherwise, so
    // that ordinary data scale exactly as before.
    let sd = |m: faer::MatRef<'_, f64>, i: usize| {
        let mut s = crate::score::row_variance(m, i).sqrt();
        if s.is_infinite() {
            let big = m.row(i).iter().fold(0.0f64, |a, &v| a.max(v.abs()));
            let row = Mat::from_fn(1, m.ncols(), |_, k| m[(i, k)] / big);
            s = crate::score::row_variance(row.as_ref(), 0).sqrt() * big;
        }
        if s > 0.0 && s.is_finite() {
            s
        } else {
            1.0
        }
    };
    let all = |m: faer::MatRef<'_, f64>| (0..m.nrows()).map(|i| sd(m, i)).collect::<Vec<_>>();
    (all(data.u()), all(data.y()), all(data.mu()))
}

/// A model identified on scaled data, in the data's units: a varying
/// matrix's local parts X_i are divided by the scale of µ_i as well.
pub(crate) fn unscale(model: &LpvModel, su: &[f64], sy: &[f64], sm: &[f64]) -> Result<LpvModel> {
    let m = model.scheduling();
    let each = |list: &[Mat<f64>], f: &dyn Fn(usize, usize) -> f64| -> Vec<Mat<f64>> {
        let varying = list.len() == m && m == sm.len();
        list.iter()
            .enumerate()
            .map(|(part, x)| {
                let s = if varying { 1.0 / sm[part] } else { 1.0 };
                Mat::from_fn(x.nrows(), x.ncols(), |i, j| x[(i, j)] * f(i, j) * s)
            })
            .collect()
    };
    let mut out = LpvModel::new(
        each(model.a(), &|_, _| 1.0),
        each(model.b(), &|_, j| 1.0 / su[j]),
        each(model.c(), &|i, _| sy[i]),
        each(model.d(), &|i, j| sy[i] / su[j]),
        each(model.k(), &|_, j| 1.0 / sy[j]),
    )?;
    out.sample_time = model.sample_time;
    out.method = model.method.clone();
    out.singular_values = model.singular_values.clone();
    Ok(out)
}
