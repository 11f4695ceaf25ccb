//! The study plots of `lpvsid plot` and the demo, drawn from Monte-Carlo
//! results ([`crate::study::RunResult`]) and, where the plot compares with
//! the truth, the case's true system.

use super::{BodeSpread, EigenScatter, Histogram, Lines, Style, Target};
use crate::error::{Error, Result};
use crate::study::RunResult;
use crate::LpvModel;

fn need(results: &[RunResult]) -> Result<()> {
    if results.is_empty() {
        return Err(Error::param("results", "no runs to plot"));
    }
    Ok(())
}

fn outputs(results: &[RunResult]) -> usize {
    results.iter().map(|r| r.vaf.len()).max().unwrap_or(0)
}

/// The bins of [`vaf_histogram`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Bins {
    /// About 20 bins of a 1-2-5 width over the range of the data.
    #[default]
    Fitted,
    /// The thesis's figures (Fig. 3.4, 3.9): 2 % bins over 0–100 %.
    Thesis,
    /// Bins of this width (percentage points) over the range of the data.
    Width(f64),
}

/// Histogram of the validation VAF, one bar series per output (thesis
/// Fig. 3.4 and 3.9), with the range fitted to the data unless `bins` asks
/// for the thesis's layout.
pub fn vaf_histogram<'a>(results: &[RunResult], out: impl Into<Target<'a>>, title: &str, bins: Bins) -> Result<()> {
    need(results)?;
    let series: Vec<(String, Vec<f64>)> =
        (0..outputs(results)).map(|o| (format!("y{}", o + 1), results.iter().filter_map(|r| r.vaf.get(o).copied()).collect())).collect();
    let (bin, range) = match bins {
        Bins::Fitted => (None, None),
        Bins::Thesis => (Some(2.0), Some((0.0, 100.0))),
        Bins::Width(w) => (Some(w), None),
    };
    super::histogram(out, &Histogram { title, series: &series, bin, range })
}

/// Eigenvalues of every run's local A_i (one colour per i) against the
/// true system's (thesis Fig. 3.3, 3.8, 4.3).
pub fn eigenvalues<'a>(results: &[RunResult], truth: Option<&LpvModel>, out: impl Into<Target<'a>>, title: &str) -> Result<()> {
    need(results)?;
    let m = results.iter().map(|r| r.eigenvalues.len()).max().unwrap_or(0);
    let estimated: Vec<(String, Vec<[f64; 2]>)> = (0..m)
        .map(|i| (format!("A{} identified", i + 1), results.iter().filter_map(|r| r.eigenvalues.get(i)).flatten().copied().collect()))
        .collect();
    let truth: Vec<(String, Vec<[f64; 2]>)> = match truth {
        Some(t) => t
            .local_eigenvalues()?
            .into_iter()
            .enumerate()
            .map(|(i, ev)| (format!("A{} true", i + 1), ev.into_iter().map(|z| [z.re, z.im]).collect()))
            .collect(),
        None => Vec::new(),
    };
    super::eigen_scatter(out, &EigenScatter { title, estimated: &estimated, truth: &truth })
}

/// The frozen-scheduling response H(e^{jω}), magnitude in dB over phase in
/// degrees, from input
/// `input` to output `output` (0-based) at scheduling `mu`, for every run
/// whose model the results hold, against the true model frozen there,
/// `truth(mu)` (thesis Fig. 3.10, 4.8; asked for only once the results are
/// known to hold models). Frequencies: 200 points from 1e-3 to 0.98π rad/sample, in Hz when the
/// models know their sample time.
pub fn bode<'a>(
    results: &[RunResult],
    truth: &dyn Fn(&[f64]) -> Result<Option<crate::LtiModel>>,
    mu: &[f64],
    input: usize,
    output: usize,
    out: impl Into<Target<'a>>,
    title: &str,
) -> Result<()> {
    need(results)?;
    let models: Vec<LpvModel> = results.iter().map(|r| r.identified_model()).collect::<Result<Vec<_>>>()?.into_iter().flatten().collect();
    if models.is_empty() {
        return Err(Error::param(
            "results",
            "these results hold no identified models (written before models were recorded): rerun the study",
        ));
    }
    let first = &models[0];
    if input >= first.inputs() {
        return Err(Error::param("input", format!("input {} does not exist: the models have {} inputs", input + 1, first.inputs())));
    }
    if output >= first.outputs() {
        return Err(Error::param("output", format!("output {} does not exist: the models have {} outputs", output + 1, first.outputs())));
    }
    let omega = super::log_grid(1e-3, 0.98 * std::f64::consts::PI, 200);
    // Magnitude (dB) and unwrapped phase (degrees) of one frozen model.
    let response = |m: &crate::LtiModel| -> Result<(Vec<f64>, Vec<f64>)> {
        let h = m.frequency_response(&omega)?;
        let magnitude = h.iter().map(|hw| 20.0 * hw[(output, input)].norm().max(1e-300).log10()).collect();
        let phase = super::unwrap_degrees(h.iter().map(|hw| hw[(output, input)].arg()));
        Ok((magnitude, phase))
    };
    let (estimates, phases): (Vec<Vec<f64>>, Vec<Vec<f64>>) =
        models.iter().map(|m| response(&m.frozen(mu)?)).collect::<Result<Vec<_>>>()?.into_iter().unzip();
    let (truth_mag, truth_phase) = match truth(mu)?.as_ref().map(&response).transpose()? {
        Some((m, p)) => (Some(m), Some(p)),
        None => (None, None),
    };
    let (frequency, x_label) = match first.sample_time {
        Some(dt) if dt > 0.0 => (omega.iter().map(|w| w / (2.0 * std::f64::consts::PI * dt)).collect(), "frequency (Hz)"),
        _ => (omega.clone(), "frequency (rad/sample)"),
    };
    super::bode_spread(
        out,
        &BodeSpread {
            title,
            frequency: &frequency,
            x_label,
            estimates: &estimates,
            truth: truth_mag.as_deref(),
            estimates_phase: &phases,
            truth_phase: truth_phase.as_deref(),
        },
    )
}

/// Validation VAF per output against the past window p — the mean with the
/// smallest and largest run — over results of studies run with different
/// `--past` (thesis Fig. 4.4).
pub fn vaf_against_past<'a>(results: &[RunResult], out: impl Into<Target<'a>>, title: &str) -> Result<()> {
    need(results)?;
    let mut pasts: Vec<usize> = results.iter().map(|r| r.past).collect();
    pasts.sort_unstable();
    pasts.dedup();
    if pasts == [0] {
        return Err(Error::param(
            "results",
            "these results do not record the past window (written before it was recorded): rerun the studies",
        ));
    }
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut styles = Vec::new();
    for o in 0..outputs(results) {
        // One colour per output; the mean solid with markers, the smallest
        // run dashed and the largest dotted.
        styles.extend([Style::solid(o), Style::dashed(o), Style::dotted(o)]);
        let at = |p: usize| -> Vec<f64> { results.iter().filter(|r| r.past == p).filter_map(|r| r.vaf.get(o).copied()).collect() };
        let stat = |f: &dyn Fn(&[f64]) -> f64| -> Vec<(f64, f64)> { pasts.iter().map(|&p| (p as f64, f(&at(p)))).collect() };
        series.push((format!("y{} mean", o + 1), stat(&|v| v.iter().sum::<f64>() / v.len().max(1) as f64)));
        series.push((format!("y{} min", o + 1), stat(&|v| v.iter().copied().fold(f64::INFINITY, f64::min))));
        series.push((format!("y{} max", o + 1), stat(&|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max))));
    }
    super::lines(
        out,
        &Lines {
            title,
            x_label: "past window p",
            y_label: "VAF (%)",
            series: &series,
            styles: &styles,
            log_x: false,
            log_y: false,
            markers: true,
            integer_x: true,
            mark_x: None,
        },
    )
}

/// Singular values (log scale) against their index for the order choice:
/// the median over the runs with the smallest and largest.
pub fn singular_values<'a>(results: &[RunResult], out: impl Into<Target<'a>>, title: &str) -> Result<()> {
    need(results)?;
    let len = results.iter().map(|r| r.singular_values.len()).min().unwrap_or(0);
    if len == 0 {
        return Err(Error::param(
            "results",
            "these results do not record singular values (written before they were recorded): rerun the study",
        ));
    }
    let stat = |pick: fn(&[f64]) -> f64| -> Vec<(f64, f64)> {
        (0..len)
            .map(|i| {
                let mut v: Vec<f64> = results.iter().map(|r| r.singular_values[i]).collect();
                v.sort_by(f64::total_cmp);
                ((i + 1) as f64, pick(&v))
            })
            .collect()
    };
    let series = vec![
        ("median".to_string(), stat(|v| v[v.len() / 2])),
        ("smallest".to_string(), stat(|v| v[0])),
        ("largest".to_string(), stat(|v| v[v.len() - 1])),
    ];
    // The order the runs' models were realised with (the most common one).
    let mut orders: Vec<u64> = results.iter().filter_map(|r| r.model.get("n").and_then(|n| n.as_u64())).collect();
    orders.sort_unstable();
    let chosen = orders.chunk_by(|a, b| a == b).max_by_key(|c| c.len()).map(|c| c[0]);
    let styles = [Style::solid(0), Style::dashed(0), Style::dotted(0)];
    singular_value_lines(out.into(), title, &series, &styles, chosen.map(|n| n as usize))
}

/// The singular values of one model (its `singular_values`), log scale.
pub fn model_singular_values<'a>(model: &LpvModel, out: impl Into<Target<'a>>, title: &str) -> Result<()> {
    if model.singular_values.is_empty() {
        return Err(Error::param("model", "the model records no singular values (it was not identified by lpvsid)"));
    }
    let pts: Vec<(f64, f64)> = model.singular_values.iter().enumerate().map(|(i, &s)| ((i + 1) as f64, s)).collect();
    singular_value_lines(out.into(), title, &[("singular values".to_string(), pts)], &[], Some(model.order()))
}

/// Singular values against their index, log scale, the chosen order
/// marked between σ_n and σ_{n+1}.
fn singular_value_lines(
    out: Target<'_>,
    title: &str,
    series: &[(String, Vec<(f64, f64)>)],
    styles: &[Style],
    order: Option<usize>,
) -> Result<()> {
    let mark_x = order.map(|n| (n as f64 + 0.5, format!("order n = {n}")));
    super::lines(
        out,
        &Lines {
            title,
            x_label: "index",
            y_label: "singular value",
            series,
            styles,
            log_x: false,
            log_y: true,
            markers: true,
            integer_x: true,
            mark_x,
        },
    )
}

/// The GCV curves a model records (`method.solves[i].gcv`, one per
/// regression: GCV against λ for Tikhonov, against the rank kept for
/// TSVD), each with its minimum marked: the value the identification chose.
/// A model identified by the L-curve rule records the curvature instead,
/// plotted on a linear axis with its maximum (the corner) marked.
pub fn gcv<'a>(model: &LpvModel, out: impl Into<Target<'a>>, title: &str) -> Result<()> {
    let solves = model.method.as_ref().map(|m| m.solves.clone()).unwrap_or_default();
    let curves: Vec<(usize, Vec<(f64, f64)>)> = solves
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let pts: Vec<(f64, f64)> = s.gcv.as_ref()?.iter().map(|p| (p[0], p[1])).collect();
            (!pts.is_empty()).then_some((i, pts))
        })
        .collect();
    if curves.is_empty() {
        return Err(Error::param(
            "model",
            "the model records no GCV curve: it was identified without GCV or the L-curve (tikhonov:gcv, tsvd:gcv, tikhonov:lcurve, tsvd:lcurve), or before the curves were recorded",
        ));
    }
    let rule = model.method.as_ref().and_then(|m| m.regularisation.as_deref()).unwrap_or("");
    let by_rank = rule.starts_with("tsvd");
    // The L-curve rule records its curvature (signed; the corner is its
    // maximum) where GCV records its function (positive; the minimum).
    let lcurve = rule.ends_with(":lcurve");
    let mut series = Vec::new();
    let mut styles = Vec::new();
    for (k, (i, pts)) in curves.iter().enumerate() {
        // The value the identification used (λ or rank), at its grid point;
        // the grid's minimum where the model does not record it.
        let used = if by_rank { solves[*i].rank.map(|r| r as f64) } else { solves[*i].lambda };
        let nearest =
            |x: f64| pts.iter().copied().min_by(|a, b| (a.0.ln() - x.ln()).abs().total_cmp(&(b.0.ln() - x.ln()).abs())).map(|p| (x, p.1));
        let best = used.filter(|x| *x > 0.0).and_then(nearest).or_else(|| {
            let finite = pts.iter().copied().filter(|p| p.1.is_finite());
            if lcurve {
                finite.max_by(|a, b| a.1.total_cmp(&b.1))
            } else {
                finite.min_by(|a, b| a.1.total_cmp(&b.1))
            }
        });
        // Numbered from 0, as `identify --verbose` and the model file's solves.
        series.push((format!("regression {i}"), pts.clone()));
        styles.push(Style { colour: k, dashed: false, dotted: false, width: 2, markers: false });
        if let Some(b) = best {
            series.push((
                format!(
                    "regression {}: chosen {} = {}",
                    i,
                    if by_rank { "rank" } else { "λ" },
                    if by_rank { format!("{}", b.0) } else { format!("{:.3e}", b.0) }
                ),
                vec![b],
            ));
            styles.push(Style { colour: k, dashed: false, dotted: false, width: 0, markers: true });
        }
    }
    let x_label = if by_rank { "rank kept" } else { "λ" };
    super::lines(
        out,
        &Lines {
            title,
            x_label,
            y_label: if lcurve { "L-curve curvature κ" } else { "GCV" },
            series: &series,
            styles: &styles,
            log_x: !by_rank,
            log_y: !lcurve,
            markers: false,
            integer_x: by_rank,
            mark_x: None,
        },
    )
}
