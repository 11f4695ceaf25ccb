//! The study plots of `lpvsid plot` and the demo, drawn from Monte-Carlo
//! results ([`crate::study::RunResult`]) and, where the plot compares with
//! the truth, the case's true system.

use super::{BodeSpread, EigenScatter, Histogram, Lines};
use crate::error::{Error, Result};
use crate::study::RunResult;
use crate::LpvModel;
use std::path::Path;

fn need(results: &[RunResult]) -> Result<()> {
    if results.is_empty() {
        return Err(Error::option("results", "no runs to plot"));
    }
    Ok(())
}

fn outputs(results: &[RunResult]) -> usize {
    results.iter().map(|r| r.vaf.len()).max().unwrap_or(0)
}

/// Histogram of the validation VAF, one bar series per output, 2 % bins
/// (thesis Fig. 3.4 and 3.9).
pub fn vaf_histogram(results: &[RunResult], path: &Path, title: &str) -> Result<()> {
    need(results)?;
    let series: Vec<(String, Vec<f64>)> = (0..outputs(results)).map(|o| (format!("y{}", o + 1), results.iter().filter_map(|r| r.vaf.get(o).copied()).collect())).collect();
    super::histogram(path, &Histogram { title, series: &series, bin: 2.0 })
}

/// Eigenvalues of every run's local A_i (one colour per i) against the
/// true system's (thesis Fig. 3.3, 3.8, 4.3).
pub fn eigenvalues(results: &[RunResult], truth: Option<&LpvModel>, path: &Path, title: &str) -> Result<()> {
    need(results)?;
    let m = results.iter().map(|r| r.eigenvalues.len()).max().unwrap_or(0);
    let estimated: Vec<(String, Vec<[f64; 2]>)> = (0..m).map(|i| (format!("A{} identified", i + 1), results.iter().filter_map(|r| r.eigenvalues.get(i)).flatten().copied().collect())).collect();
    let truth: Vec<[f64; 2]> = match truth {
        Some(t) => t.local_eigenvalues()?.into_iter().flatten().map(|z| [z.re, z.im]).collect(),
        None => Vec::new(),
    };
    super::eigen_scatter(path, &EigenScatter { title, estimated: &estimated, truth: &truth })
}

/// The frozen-scheduling magnitude response |H(e^{jω})| in dB from input
/// `input` to output `output` (0-based) at scheduling `mu`, for every run
/// whose model the results hold, against the true model frozen there,
/// `truth(mu)` (thesis Fig. 3.10, 4.8; asked for only once the results are
/// known to hold models). Frequencies: 200 points from 1e-3 to 0.98π rad/sample, in Hz when the
/// models know their sample time.
pub fn bode(results: &[RunResult], truth: &dyn Fn(&[f64]) -> Result<Option<crate::LtiModel>>, mu: &[f64], input: usize, output: usize, path: &Path, title: &str) -> Result<()> {
    need(results)?;
    let models: Vec<LpvModel> = results.iter().map(|r| r.identified_model()).collect::<Result<Vec<_>>>()?.into_iter().flatten().collect();
    if models.is_empty() {
        return Err(Error::option("results", "these results hold no identified models (written before models were recorded): rerun the study"));
    }
    let first = &models[0];
    if input >= first.inputs() {
        return Err(Error::option("--input", format!("input {} does not exist: the models have {} inputs", input + 1, first.inputs())));
    }
    if output >= first.outputs() {
        return Err(Error::option("--output", format!("output {} does not exist: the models have {} outputs", output + 1, first.outputs())));
    }
    let omega = super::log_grid(1e-3, 0.98 * std::f64::consts::PI, 200);
    let magnitude = |m: &crate::LtiModel| -> Result<Vec<f64>> {
        let h = m.frequency_response(&omega)?;
        Ok(h.iter().map(|hw| 20.0 * hw[(output, input)].norm().max(1e-300).log10()).collect())
    };
    let estimates: Vec<Vec<f64>> = models.iter().map(|m| magnitude(&m.frozen(mu)?)).collect::<Result<_>>()?;
    let truth_mag = truth(mu)?.as_ref().map(&magnitude).transpose()?;
    let (frequency, x_label) = match first.sample_time {
        Some(dt) if dt > 0.0 => (omega.iter().map(|w| w / (2.0 * std::f64::consts::PI * dt)).collect(), "frequency (Hz)"),
        _ => (omega.clone(), "frequency (rad/sample)"),
    };
    super::bode_spread(path, &BodeSpread { title, frequency: &frequency, x_label, estimates: &estimates, truth: truth_mag.as_deref() })
}

/// Validation VAF per output against the past window p — the mean with the
/// smallest and largest run — over results of studies run with different
/// `--past` (thesis Fig. 4.4).
pub fn vaf_against_past(results: &[RunResult], path: &Path, title: &str) -> Result<()> {
    need(results)?;
    let mut pasts: Vec<usize> = results.iter().map(|r| r.past).collect();
    pasts.sort_unstable();
    pasts.dedup();
    if pasts == [0] {
        return Err(Error::option("results", "these results do not record the past window (written before it was recorded): rerun the studies"));
    }
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for o in 0..outputs(results) {
        let at = |p: usize| -> Vec<f64> { results.iter().filter(|r| r.past == p).filter_map(|r| r.vaf.get(o).copied()).collect() };
        let stat = |f: &dyn Fn(&[f64]) -> f64| -> Vec<(f64, f64)> { pasts.iter().map(|&p| (p as f64, f(&at(p)))).collect() };
        series.push((format!("y{} mean", o + 1), stat(&|v| v.iter().sum::<f64>() / v.len().max(1) as f64)));
        series.push((format!("y{} min", o + 1), stat(&|v| v.iter().copied().fold(f64::INFINITY, f64::min))));
        series.push((format!("y{} max", o + 1), stat(&|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max))));
    }
    super::lines(path, &Lines { title, x_label: "past window p", y_label: "VAF (%)", series: &series, log_x: false, log_y: false, markers: true })
}

/// Singular values (log scale) against their index for the order choice:
/// the median over the runs with the smallest and largest.
pub fn singular_values(results: &[RunResult], path: &Path, title: &str) -> Result<()> {
    need(results)?;
    let len = results.iter().map(|r| r.singular_values.len()).min().unwrap_or(0);
    if len == 0 {
        return Err(Error::option("results", "these results do not record singular values (written before they were recorded): rerun the study"));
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
    super::lines(path, &Lines { title, x_label: "index", y_label: "singular value", series: &series, log_x: false, log_y: true, markers: true })
}

/// The singular values of one model (its `singular_values`), log scale.
pub fn model_singular_values(model: &LpvModel, path: &Path, title: &str) -> Result<()> {
    if model.singular_values.is_empty() {
        return Err(Error::option("--model", "the model records no singular values (it was not identified by lpvsid)"));
    }
    let pts: Vec<(f64, f64)> = model.singular_values.iter().enumerate().map(|(i, &s)| ((i + 1) as f64, s)).collect();
    super::lines(path, &Lines { title, x_label: "index", y_label: "singular value", series: &[("singular values".to_string(), pts)], log_x: false, log_y: true, markers: true })
}
