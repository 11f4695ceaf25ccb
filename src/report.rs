//! One self-contained HTML page to share: a Monte-Carlo study's results
//! ([`study`]) or one model on validation data ([`model`]). The page has no
//! external asset and needs no network: the plots are inline SVG, the
//! style is in the page, and nothing is scripted.
//!
//! A study's page holds its provenance (case, seeds, method, windows,
//! structure, regularisation, route), the summary table per output (the
//! numbers [`crate::study::summarize_results`] gives, each cell also
//! carrying its full-precision value in a `data-value` attribute), the VAF
//! histogram, the eigenvalues against the truth, the Bode magnitude and
//! phase against the truth where the case has one and the results hold
//! models, the singular values, and the failed and flagged runs with their
//! reasons. A model's page holds its dimensions and provenance, the
//! validation VAF on the data given, the singular values with the chosen
//! order, the GCV or L-curve curves, and each regression's λ or rank.

use crate::error::Result;
use crate::plot::results as plots;
use crate::study::{Results, RunResult, Summary};
use crate::{Dataset, LpvModel, LtiModel};
use std::fmt::Write as _;

/// `text` with `&`, `<`, `>`, `"` and `'` escaped for HTML.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em}h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;margin:0.5em 0}th,td{padding:0.25em 0.7em;border-bottom:1px solid #e4e4e4}\
th{text-align:left}td.num{text-align:right;font-variant-numeric:tabular-nums}\
figure{margin:1em 0}figure svg{max-width:100%;height:auto}figcaption{font-size:0.9em;color:#555}\
p.note{color:#555}";

/// The page around `body`.
fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\"/>\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n<p class=\"note\">Written by lpvsid {}.</p>\n{body}</body>\n</html>\n",
        escape(title),
        escape(title),
        crate::VERSION
    )
}

/// A two-column table of (name, value) rows.
fn key_values(id: &str, rows: &[(String, String)]) -> String {
    let mut out = format!("<table id=\"{id}\">\n");
    for (k, v) in rows {
        let _ = writeln!(out, "<tr><th>{}</th><td>{}</td></tr>", escape(k), escape(v));
    }
    out.push_str("</table>\n");
    out
}

/// A figure of an SVG drawn by `draw`, or a note saying why there is none.
fn figure(caption: &str, draw: impl FnOnce(&mut String) -> Result<()>) -> String {
    let mut svg = String::new();
    match draw(&mut svg) {
        Ok(()) => {
            // The SVG document's own XML declaration has no place inside HTML.
            let start = svg.find("<svg").unwrap_or(0);
            format!("<figure>\n{}\n<figcaption>{}</figcaption>\n</figure>\n", &svg[start..], escape(caption))
        }
        Err(e) => format!("<p class=\"note\">{}: not drawn ({}).</p>\n", escape(caption), escape(&e.to_string())),
    }
}

/// The distinct values of `f` over the runs, in first-seen order, as text
/// ("—" where none is recorded).
fn distinct(runs: &[RunResult], f: impl Fn(&RunResult) -> Option<String>) -> String {
    let mut seen: Vec<String> = Vec::new();
    for r in runs {
        if let Some(v) = f(r) {
            if !seen.contains(&v) {
                seen.push(v);
            }
        }
    }
    match seen.len() {
        0 => "—".to_string(),
        1..=6 => seen.join("; "),
        n => format!("{} values: {} …", n, seen[..6].join("; ")),
    }
}

/// A model field of the run's recorded provenance, as text.
fn recorded(r: &RunResult, key: &str) -> Option<String> {
    match r.model.pointer(&format!("/method/{key}"))? {
        serde_json::Value::Null => None,
        serde_json::Value::String(s) => Some(s.clone()),
        other => Some(other.to_string()),
    }
}

/// The summary table of `summarize`: one row per output with mean, median,
/// std, min, max (three decimals, as `lpvsid summarize` prints them, with
/// the full value in `data-value`) and the count below 90 %.
fn summary_table(id: &str, s: &Summary) -> String {
    let mut out = format!(
        "<table id=\"{id}\" class=\"summary\">\n<tr><th>output</th><th>mean</th><th>median</th><th>std</th><th>min</th><th>max</th><th>&lt; 90 %</th></tr>\n"
    );
    let cell = |v: f64| format!("<td class=\"num\" data-value=\"{v:?}\">{v:.3}</td>");
    for i in 0..s.mean.len() {
        let _ = writeln!(
            out,
            "<tr><th>y{}</th>{}{}{}{}{}<td class=\"num\" data-value=\"{}\">{}</td></tr>",
            i + 1,
            cell(s.mean[i]),
            cell(s.median[i]),
            cell(s.std[i]),
            cell(s.min[i]),
            cell(s.max[i]),
            s.below_90[i],
            s.below_90[i]
        );
    }
    out.push_str("</table>\n");
    out
}

/// The true system a study's page compares with: the case's (or a given
/// model), and its exact frozen models for the Bode plot.
pub struct Truth<'a> {
    /// The true LPV model, for the eigenvalue plot.
    pub model: Option<&'a LpvModel>,
    /// The true system frozen at µ, for the Bode plot (None: no truth).
    pub frozen: &'a dyn Fn(&[f64]) -> Result<Option<LtiModel>>,
}

/// The HTML page of a study's results (`sources` names the results files).
pub fn study(results: &Results, sources: &[String], truth: &Truth<'_>) -> Result<String> {
    results.check_unique()?;
    let runs = &results.runs;
    let summary = crate::study::summarize_results(results)?;
    let case = distinct(runs, |r| Some(r.case.clone()));
    let mut body = String::new();
    body.push_str("<h2>Provenance</h2>\n");
    let rows = vec![
        ("case".to_string(), case.clone()),
        ("master seed".to_string(), distinct(runs, |r| Some(r.master_seed.to_string()))),
        ("runs".to_string(), format!("{} finished, {} failed", runs.len(), results.failed.len())),
        ("method".to_string(), distinct(runs, |r| Some(r.method.clone()).filter(|m| !m.is_empty()))),
        ("windows".to_string(), distinct(runs, |r| (r.past > 0).then(|| format!("p = {}, f = {}", r.past, r.future)))),
        ("order".to_string(), distinct(runs, |r| recorded(r, "order"))),
        ("structure".to_string(), distinct(runs, |r| recorded(r, "structure"))),
        ("regularisation".to_string(), distinct(runs, |r| recorded(r, "regularisation"))),
        ("route".to_string(), distinct(runs, |r| recorded(r, "route"))),
        ("refinement".to_string(), distinct(runs, |r| Some(r.refinement().to_string()))),
        ("records per run".to_string(), distinct(runs, |r| Some(r.records.to_string()))),
        ("results files".to_string(), sources.join(", ")),
    ];
    body.push_str(&key_values("provenance", &rows));

    body.push_str("<h2>Validation VAF per output (%)</h2>\n");
    body.push_str(&summary_table("summary", &summary));
    let groups = crate::study::summaries_by_refinement(results)?;
    if groups.len() > 1 {
        for (name, g) in &groups {
            let _ = writeln!(body, "<h3>refinement {}: {} runs</h3>", escape(name), g.runs);
            body.push_str(&summary_table(&format!("summary-{}", escape(name)), g));
        }
    }

    let n = runs.len();
    body.push_str("<h2>Plots</h2>\n");
    body.push_str(&figure(&format!("Validation VAF per output, {n} runs."), |s| {
        plots::vaf_histogram(runs, s, &format!("{case}: validation VAF ({n} runs)"), plots::Bins::Fitted)
    }));
    let truth_note = if truth.model.is_some() { ", the truth as black crosses" } else { "" };
    body.push_str(&figure(&format!("Eigenvalues of every run's local A_i{truth_note}."), |s| {
        plots::eigenvalues(runs, truth.model, s, &format!("{case}: eigenvalues ({n} runs)"))
    }));
    let m = runs.iter().find_map(|r| r.identified_model().ok().flatten()).map_or(1, |m| m.scheduling());
    let mu: Vec<f64> = (0..m).map(|j| if j == 0 { 1.0 } else { 0.0 }).collect();
    if truth.model.is_some() {
        let label = mu.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(", ");
        body.push_str(&figure(
            &format!("Frozen Bode response from u1 to y1 at µ = [{label}], every run against the truth (dashed)."),
            |s| plots::bode(runs, truth.frozen, &mu, 0, 0, s, &format!("{case}: H from u1 to y1 at µ = [{label}] ({n} runs)")),
        ));
    } else {
        body.push_str("<p class=\"note\">No Bode plot: the results' case has no known true system.</p>\n");
    }
    body.push_str(&figure("Singular values for the order choice: the median run, the smallest (dashed) and the largest (dotted).", |s| {
        plots::singular_values(runs, s, &format!("{case}: singular values ({n} runs)"))
    }));

    body.push_str("<h2>Failed and flagged runs</h2>\n");
    if results.failed.is_empty() {
        body.push_str("<p id=\"failed\">No run failed.</p>\n");
    } else {
        body.push_str("<table id=\"failed\">\n<tr><th>run</th><th>master seed</th><th>error</th></tr>\n");
        for f in &results.failed {
            let _ = writeln!(
                body,
                "<tr><td class=\"num\">{}</td><td class=\"num\">{}</td><td>{}</td></tr>",
                f.run_id,
                f.master_seed,
                escape(&f.error)
            );
        }
        body.push_str("</table>\n");
    }
    let flagged: Vec<&RunResult> = runs.iter().filter(|r| r.basis_doubtful == Some(true)).collect();
    if flagged.is_empty() {
        body.push_str("<p id=\"flagged\">No run flagged.</p>\n");
    } else {
        body.push_str("<table id=\"flagged\">\n<tr><th>run</th><th>why the periodic basis is doubtful</th></tr>\n");
        for r in flagged {
            let _ = writeln!(body, "<tr><td class=\"num\">{}</td><td>{}</td></tr>", r.run_id, escape(&r.basis_doubts.join("; ")));
        }
        body.push_str("</table>\n");
    }
    for w in &results.warnings {
        let _ = writeln!(body, "<p class=\"note\">{}</p>", escape(w));
    }
    Ok(page(&format!("lpvsid study: {case}"), &body))
}

/// The HTML page of one model (`source` names its file), with its
/// validation on `data` (open loop, from x₀ = 0) when given.
pub fn model(model: &LpvModel, source: &str, data: Option<(&Dataset, &str)>) -> Result<String> {
    let mut body = String::new();
    body.push_str("<h2>The model</h2>\n");
    let mut rows = vec![
        ("file".to_string(), source.to_string()),
        ("order n".to_string(), model.order().to_string()),
        ("inputs r".to_string(), model.inputs().to_string()),
        ("outputs l".to_string(), model.outputs().to_string()),
        ("scheduling m".to_string(), model.scheduling().to_string()),
        ("sample time".to_string(), model.sample_time.map_or("unknown".to_string(), |t| format!("{t} s"))),
    ];
    if let Some(p) = &model.method {
        rows.push(("method".into(), p.name.clone()));
        if p.past > 0 {
            rows.push(("windows".into(), format!("p = {}, f = {}", p.past, p.future)));
        }
        rows.push(("order chosen by".into(), p.order_choice.clone()));
        for (k, v) in [("structure", &p.structure), ("regularisation", &p.regularisation), ("route", &p.route), ("backend", &p.backend)] {
            if let Some(v) = v {
                rows.push((k.into(), v.clone()));
            }
        }
        if let Some(r) = &p.refinement {
            rows.push(("refinement".into(), r.criterion.clone()));
        }
    }
    body.push_str(&key_values("model", &rows));

    if let Some((data, name)) = data {
        let x0s = vec![None; data.experiments().len()];
        let v = crate::validate::validate_each(model, data, crate::validate::Loop::Open, &x0s)?;
        let _ = writeln!(body, "<h2>Validation on {}</h2>", escape(name));
        body.push_str("<table id=\"validation\">\n<tr><th>output</th><th>VAF (%)</th></tr>\n");
        for (i, x) in v.vaf.iter().enumerate() {
            let _ = writeln!(body, "<tr><th>y{}</th><td class=\"num\" data-value=\"{x:?}\">{x:.3}</td></tr>", i + 1);
        }
        body.push_str("</table>\n");
        match v.explanation() {
            Some(why) => {
                let _ = writeln!(body, "<p class=\"note\">Not meaningful: {}.</p>", escape(&why));
            }
            None => body.push_str("<p class=\"note\">Simulated in open loop from x₀ = 0 (VAF per output, thesis eq. 2.5).</p>\n"),
        }
    }

    body.push_str("<h2>Order and regularisation</h2>\n");
    body.push_str(&figure("The singular values the order was chosen from, the order marked.", |s| {
        plots::model_singular_values(model, s, "singular values")
    }));
    let lcurve = model.method.as_ref().and_then(|m| m.regularisation.as_deref()).is_some_and(|r| r.ends_with(":lcurve"));
    let caption =
        if lcurve { "The L-curve's curvature per regression, the corner chosen." } else { "GCV per regression, the chosen value marked." };
    body.push_str(&figure(caption, |s| plots::gcv(model, s, if lcurve { "L-curve curvature" } else { "GCV against the regularisation" })));
    if let Some(p) = &model.method {
        if !p.solves.is_empty() {
            body.push_str("<table id=\"solves\">\n<tr><th>regression</th><th>λ</th><th>rank</th></tr>\n");
            for (i, s) in p.solves.iter().enumerate() {
                let lambda = s.lambda.map_or("—".to_string(), |l| format!("{l:.4e}"));
                let rank = s.rank.map_or("—".to_string(), |r| r.to_string());
                let _ = writeln!(body, "<tr><td class=\"num\">{i}</td><td class=\"num\">{lambda}</td><td class=\"num\">{rank}</td></tr>");
            }
            body.push_str("</table>\n");
        }
    }
    Ok(page(&format!("lpvsid model: {source}"), &body))
}
