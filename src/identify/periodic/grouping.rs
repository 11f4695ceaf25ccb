//! Step 1 of the periodic methods: grouping the window starts by phase
//! (eq. 3.7–3.8), exactly periodic or almost periodic (§3.7.1).

use crate::data::Dataset;
use crate::error::{Error, Result};

/// Groups the window starts 0..nt by phase. Periodic: t mod π, after
/// checking that the scheduling repeats. Almost periodic: nearest template
/// window within `tol` (max-abs over the p + f samples and all signals).
pub(super) fn group(data: &Dataset, period: usize, window: usize, nt: usize, tol: Option<f64>) -> Result<(Vec<Vec<usize>>, usize)> {
    let mu = data.mu();
    let m = mu.nrows();
    let mut groups = vec![Vec::new(); period];
    let mut unassigned = 0;
    match tol {
        None => {
            for t in period..data.samples() {
                let t0 = t % period;
                for i in 0..m {
                    let (w, v) = (mu[(i, t)], mu[(i, t0)]);
                    if (w - v).abs() > 1e-9 * (1.0 + v.abs()) {
                        return Err(Error::param("period",
                            format!(
                                "the scheduling is not periodic with period {period}: {} is {w} at sample {t} but {v} at sample {t0} (for variable-speed data use `almost_periodic = TOL`)",
                                data.scheduling_names()[i]
                            ),
                        ));
                    }
                }
            }
            for t in 0..nt {
                groups[t % period].push(t);
            }
        }
        Some(tol) => {
            for t in 0..nt {
                let mut best: Option<(usize, f64)> = None;
                for k in 0..period {
                    let mut d = 0.0f64;
                    for s in 0..window {
                        for i in 0..m {
                            d = d.max((mu[(i, t + s)] - mu[(i, k + s)]).abs());
                        }
                        if d > tol {
                            break;
                        }
                    }
                    if d <= tol && best.is_none_or(|(_, b)| d < b) {
                        best = Some((k, d));
                    }
                }
                match best {
                    Some((k, _)) => groups[k].push(t),
                    None => unassigned += 1,
                }
            }
        }
    }
    Ok((groups, unassigned))
}
