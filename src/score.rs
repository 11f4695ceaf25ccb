//! Scores exactly as the thesis defines them (eq. 2.5, §3.8.1, §4.8.1), and
//! basis-free comparison of eigenvalues.

use crate::error::{Error, Result};
use faer::{c64, MatRef};

/// Population variance of one row.
pub(crate) fn row_variance(m: MatRef<'_, f64>, i: usize) -> f64 {
    let n = m.ncols() as f64;
    let mean = (0..m.ncols()).map(|k| m[(i, k)]).sum::<f64>() / n;
    (0..m.ncols()).map(|k| (m[(i, k)] - mean).powi(2)).sum::<f64>() / n
}

/// Variance-Accounted-For per output channel (thesis eq. 2.5):
/// VAF = max(1 − var(y − ŷ)/var(y), 0) · 100 %, with ŷ simulated from the
/// identified model on fresh data. A constant measured channel scores 100
/// when reproduced exactly, 0 otherwise.
pub fn vaf(y: MatRef<'_, f64>, y_hat: MatRef<'_, f64>) -> Result<Vec<f64>> {
    same_shape("VAF: simulated output", y, y_hat)?;
    if y.ncols() == 0 {
        return Err(Error::dims("VAF", "at least one sample", 0));
    }
    let diff = y - y_hat;
    Ok((0..y.nrows())
        .map(|i| {
            let vy = row_variance(y, i);
            let ve = row_variance(diff.as_ref(), i);
            if vy == 0.0 {
                return if ve == 0.0 { 100.0 } else { 0.0 };
            }
            (1.0 - ve / vy).max(0.0) * 100.0
        })
        .collect())
}

/// Signal-to-noise ratio per channel, SNR = 10 log10(var(y)/var(e)) dB.
pub fn snr_db(signal: MatRef<'_, f64>, noise: MatRef<'_, f64>) -> Result<Vec<f64>> {
    same_shape("SNR: noise", signal, noise)?;
    Ok((0..signal.nrows()).map(|i| 10.0 * (row_variance(signal, i) / row_variance(noise, i)).log10()).collect())
}

/// Relative errors |λ̂ − λ| / |λ| of estimated eigenvalues against true ones,
/// after pairing them so that the largest error is smallest (exhaustive for
/// up to 8 eigenvalues, greedy beyond). One entry per true eigenvalue, in
/// the order given. The two lists must have the same length.
pub fn eigenvalue_errors(estimated: &[c64], truth: &[c64]) -> Result<Vec<f64>> {
    if estimated.len() != truth.len() {
        return Err(Error::dims("eigenvalue comparison", truth.len(), estimated.len()));
    }
    let n = truth.len();
    let rel = |e: c64, t: c64| (e - t).norm() / t.norm().max(f64::MIN_POSITIVE);
    if n <= 8 {
        let mut perm: Vec<usize> = (0..n).collect();
        let mut best: Option<(f64, Vec<usize>)> = None;
        permute(&mut perm, 0, &mut |p| {
            let worst = (0..n).map(|i| rel(estimated[p[i]], truth[i])).fold(0.0, f64::max);
            if best.as_ref().is_none_or(|(b, _)| worst < *b) {
                best = Some((worst, p.to_vec()));
            }
        });
        let p = best.map(|b| b.1).unwrap_or_default();
        return Ok((0..n).map(|i| rel(estimated[p[i]], truth[i])).collect());
    }
    let mut free: Vec<bool> = vec![true; n];
    Ok(truth
        .iter()
        .map(|&t| {
            let (j, e) = (0..n).filter(|&j| free[j]).map(|j| (j, rel(estimated[j], t))).min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
            free[j] = false;
            e
        })
        .collect())
}

fn permute(p: &mut Vec<usize>, k: usize, f: &mut impl FnMut(&[usize])) {
    if k == p.len() {
        f(p);
        return;
    }
    for i in k..p.len() {
        p.swap(k, i);
        permute(p, k + 1, f);
        p.swap(k, i);
    }
}

/// `b` has the shape of `a` (`what` names `b` in the error).
fn same_shape(what: &str, a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Result<()> {
    if a.shape() != b.shape() {
        return Err(Error::dims(what, format!("{}×{}", a.nrows(), a.ncols()), format!("{}×{}", b.nrows(), b.ncols())));
    }
    Ok(())
}
