//! Step 1 of the periodic methods: grouping the window starts by phase
//! (eq. 3.7–3.8), exactly periodic or almost periodic (§3.7.1).

use crate::data::Dataset;
use crate::error::{Error, Result};
use std::ops::Range;

/// Groups the window starts by phase: those of `columns` (one range per
/// experiment, [`Dataset::window_columns`], so no window spans a joint).
/// Periodic: the phase of sample t is t mod π in the first experiment and
/// (o + t − start) mod π in a later one, with o its own phase offset (the
/// phase at which its scheduling matches the first experiment's first
/// period), after checking that the scheduling repeats. Almost periodic:
/// nearest template window (the first experiment's windows starting at
/// 0..π) within `tol` (max-abs over the p + f samples and all signals).
pub(super) fn group(
    data: &Dataset,
    period: usize,
    window: usize,
    columns: &[Range<usize>],
    tol: Option<f64>,
) -> Result<(Vec<Vec<usize>>, usize)> {
    let mu = data.mu();
    let m = mu.nrows();
    let mut groups = vec![Vec::new(); period];
    let mut unassigned = 0;
    let experiments = data.experiments();
    let first = experiments.first().map_or(0, |e| e.samples.len());
    let several = experiments.len() > 1;
    match tol {
        None => {
            if several && first < period {
                return Err(Error::param(
                    "period",
                    format!(
                        "the first experiment ({}) has {first} samples, fewer than one period of {period}: the phases of the others are found against its first period",
                        experiments[0].label(0)
                    ),
                ));
            }
            let same = |t: usize, t0: usize| (0..m).find(|&i| (mu[(i, t)] - mu[(i, t0)]).abs() > 1e-9 * (1.0 + mu[(i, t0)].abs()));
            let mut phase = vec![0usize; data.samples()];
            for (e, exp) in experiments.iter().enumerate() {
                let (start, len) = (exp.samples.start, exp.samples.len());
                let offset = if e == 0 {
                    0
                } else {
                    (0..period).find(|&o| (0..len.min(period)).all(|s| same(start + s, (o + s) % period).is_none())).ok_or_else(|| {
                        Error::param(
                            "period",
                            format!(
                                "the scheduling of experiment {} matches no phase of the first experiment's period {period} (are the experiments at the same period?)",
                                exp.label(e)
                            ),
                        )
                    })?
                };
                for t in exp.samples.clone() {
                    let t0 = (offset + t - start) % period;
                    phase[t] = t0;
                    if let Some(i) = same(t, t0) {
                        let (w, v) = (mu[(i, t)], mu[(i, t0)]);
                        let place = if several { format!(" of experiment {}", exp.label(e)) } else { String::new() };
                        return Err(Error::param("period",
                            format!(
                                "the scheduling is not periodic with period {period}: {} is {w} at sample {t}{place} but {v} at sample {t0} (for variable-speed data use `almost_periodic = TOL`)",
                                data.scheduling_names()[i]
                            ),
                        ));
                    }
                }
            }
            for t in columns.iter().cloned().flatten() {
                groups[phase[t]].push(t);
            }
        }
        Some(tol) => {
            if several && first + 1 < period + window {
                return Err(Error::param(
                    "almost_periodic",
                    format!(
                        "the first experiment ({}) has {first} samples: its windows starting at 0..{period} are the phases' templates, which needs at least {} (one period and one window)",
                        experiments[0].label(0),
                        period + window - 1
                    ),
                ));
            }
            for t in columns.iter().cloned().flatten() {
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
