//! `lpvsid plot` (issue #6): every plot kind writes a non-empty, well-formed
//! SVG (parsed as XML) holding the drawn marks and the title, PNG output is a
//! PNG, and bad requests are one-line errors naming the option.

mod common;

use common::{failure, lpvsid, ok, temp_file};
use std::path::{Path, PathBuf};

/// Two small studies of §4.8.1 (p = 2 and p = 3), once per test binary.
fn results() -> (PathBuf, PathBuf) {
    static R: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    R.get_or_init(|| {
        // Made once for the whole run (a static is never dropped), so in
        // cargo's per-target scratch directory rather than /tmp.
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
        let files = (dir.join("plot-p3.jsonl"), dir.join("plot-p2.jsonl"));
        for (p, f) in [("3", &files.0), ("2", &files.1)] {
            ok(lpvsid(&[
                "montecarlo",
                "--case",
                "verdult",
                "--runs",
                "4",
                "--samples",
                "600",
                "--past",
                p,
                "--future",
                p,
                "--out",
                f.to_str().unwrap(),
            ]));
        }
        files
    })
    .clone()
}

/// Parses the SVG, checks the root and the title, and counts the drawing
/// elements (a plot with no marks is an empty frame, not a plot).
fn check_svg(path: &Path, title_part: &str, min_marks: usize) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(!text.is_empty(), "{} is empty", path.display());
    let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{} is not well-formed XML: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let marks = doc.descendants().filter(|n| matches!(n.tag_name().name(), "polyline" | "path" | "rect" | "circle" | "line")).count();
    assert!(marks >= min_marks, "{}: {marks} drawing elements, expected ≥ {min_marks}", path.display());
    let texts: String = doc.descendants().filter(|n| n.tag_name().name() == "text").filter_map(|n| n.text()).collect::<Vec<_>>().join(" ");
    assert!(texts.contains(title_part), "{}: title part '{title_part}' not in the text: {texts}", path.display());
}

#[test]
fn every_plot_kind_writes_a_well_formed_svg() {
    let (p3, p2) = results();
    let (p3, p2) = (p3.to_str().unwrap(), p2.to_str().unwrap());
    let scratch = tempfile::tempdir().unwrap();
    let out = |name: &str| scratch.path().join(name).to_str().unwrap().to_string();
    // 4 runs × 3 outputs; 4 runs × 4 local models × 4 eigenvalues markers
    // plus the true ones; 4 estimated curves and the truth; 2 values of p.
    let cases: [(&str, Vec<&str>, &str, usize); 5] = [
        ("histogram", vec![p3], "validation VAF", 3),
        ("eigenvalues", vec![p3], "eigenvalues", 4 * 4 * 4),
        ("bode", vec![p3], "H from u1 to y1", 5),
        ("vaf-vs-past", vec![p3, p2], "VAF against p", 3),
        ("singular-values", vec![p3], "singular values", 3),
    ];
    for (kind, files, title, marks) in cases {
        let path = out(&format!("plot-{kind}.svg"));
        let mut args = vec!["plot", kind];
        args.extend(files);
        args.extend(["--out", &path]);
        let stdout = ok(lpvsid(&args));
        assert!(stdout.contains("plot written to"), "{stdout}");
        check_svg(Path::new(&path), title, marks);
    }
}

#[test]
fn png_output_and_a_models_singular_values() {
    let (p3, _) = results();
    let png = temp_file("plot-hist.png", "");
    ok(lpvsid(&["plot", "histogram", p3.to_str().unwrap(), "--out", png.to_str().unwrap()]));
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.len() > 1000 && bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{} bytes, not a PNG", bytes.len());

    // A model identified by lpvsid records its singular values.
    let dir = temp_file("plot-gen", "");
    std::fs::remove_file(&dir).ok();
    ok(lpvsid(&["generate", "--case", "verdult", "--samples", "600", "--out", dir.to_str().unwrap()]));
    let model = dir.join("model.json");
    ok(lpvsid(&[
        "identify",
        "--data",
        dir.join("train.csv").to_str().unwrap(),
        "--method",
        "lpv-pbsid-opt",
        "--past",
        "3",
        "--future",
        "3",
        "--order",
        "4",
        "--out",
        model.to_str().unwrap(),
    ]));
    let svg = dir.join("sv.svg");
    ok(lpvsid(&["plot", "singular-values", "--model", model.to_str().unwrap(), "--out", svg.to_str().unwrap()]));
    check_svg(&svg, "singular values", 1);
    // The true model was not identified: no singular values to plot.
    let err = failure(lpvsid(&[
        "plot",
        "singular-values",
        "--model",
        dir.join("true-model.json").to_str().unwrap(),
        "--out",
        svg.to_str().unwrap(),
    ]));
    assert!(err.contains("--model") && err.contains("no singular values"), "{err}");
}

#[test]
fn bad_plot_requests_are_one_line_errors() {
    let (p3, _) = results();
    let p3 = p3.to_str().unwrap();
    let err = failure(lpvsid(&["plot", "histogram", p3, "--out", temp_file("plot.pdf", "").to_str().unwrap()]));
    assert!(err.contains("--out") && err.contains(".svg or .png"), "{err}");
    let err = failure(lpvsid(&["plot", "bode", p3, "--output", "9", "--out", temp_file("plot-b.svg", "").to_str().unwrap()]));
    assert!(err.contains("--output") && err.contains("3 outputs"), "{err}");
    let err = failure(lpvsid(&["plot", "bode", p3, "--mu", "1,0", "--out", temp_file("plot-b.svg", "").to_str().unwrap()]));
    assert!(err.contains("mu") || err.contains("µ") || err.contains("scheduling"), "{err}");
    let err = failure(lpvsid(&["plot", "histogram", "--out", temp_file("plot-h.svg", "").to_str().unwrap()]));
    assert!(err.contains("results files"), "{err}");
    // Results written before models were recorded cannot give a Bode plot.
    let old: String = std::fs::read_to_string(p3)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("model");
            v.to_string() + "\n"
        })
        .collect();
    let old_file = temp_file("plot-old.jsonl", &old);
    let err = failure(lpvsid(&["plot", "bode", old_file.to_str().unwrap(), "--out", temp_file("plot-b.svg", "").to_str().unwrap()]));
    assert!(err.contains("no identified models"), "{err}");
}

/// The polylines of an SVG: (stroke colour, stroke width, points).
type Polyline = (String, String, Vec<(f64, f64)>);

fn polylines(doc: &roxmltree::Document<'_>) -> Vec<Polyline> {
    doc.descendants()
        .filter(|n| n.tag_name().name() == "polyline")
        .map(|n| {
            let pts = n
                .attribute("points")
                .unwrap_or("")
                .split_whitespace()
                .filter_map(|p| p.split_once(','))
                .map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap()))
                .collect();
            (n.attribute("stroke").unwrap_or("").to_string(), n.attribute("stroke-width").unwrap_or("").to_string(), pts)
        })
        .collect()
}

/// The texts of an SVG: (text, anchor, rotated).
fn texts(doc: &roxmltree::Document<'_>) -> Vec<(String, String, bool)> {
    doc.descendants()
        .filter(|n| n.tag_name().name() == "text")
        .map(|n| {
            (
                n.text().unwrap_or("").trim().to_string(),
                n.attribute("text-anchor").unwrap_or("").to_string(),
                n.attribute("transform").is_some(),
            )
        })
        .collect()
}

/// Tick labels of the x axis (centred, not rotated, numeric) and the y axis
/// (right-aligned, numeric).
fn ticks(doc: &roxmltree::Document<'_>) -> (Vec<String>, Vec<String>) {
    let numeric = |t: &str| t.parse::<f64>().is_ok();
    let all = texts(doc);
    let x = all.iter().filter(|t| t.1 == "middle" && !t.2 && numeric(&t.0)).map(|t| t.0.clone()).collect();
    let y = all.iter().filter(|t| t.1 == "end" && numeric(&t.0)).map(|t| t.0.clone()).collect();
    (x, y)
}

fn svg(args: &[&str], name: &str) -> String {
    let path = temp_file(name, "");
    let mut a = args.to_vec();
    a.extend(["--out", path.to_str().unwrap()]);
    ok(lpvsid(&a));
    std::fs::read_to_string(&path).unwrap()
}

/// The plots as a control engineer reads them (each was also rendered as
/// PNG and looked at): a colour per output, a round unit circle with the
/// truth per local model, whole ticks on whole axes, a histogram fitted to
/// the data, the truth dashed over the Bode spread, the chosen order marked,
/// and a model's GCV curve.
#[test]
fn plots_read_as_a_control_engineer_reads_them() {
    let (p3, p2) = results();
    let (p3, p2) = (p3.to_str().unwrap(), p2.to_str().unwrap());

    // vaf-vs-past, 3 outputs: the three means in three colours; p ticks whole.
    let text = svg(&["plot", "vaf-vs-past", p3, p2], "read-vafp.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let mut means: Vec<String> = polylines(&doc).into_iter().filter(|l| l.1 == "2").map(|l| l.0).collect();
    means.sort();
    means.dedup();
    assert_eq!(means.len(), 3, "one colour per output: {means:?}");
    let (x, _) = ticks(&doc);
    assert!(!x.is_empty() && x.iter().all(|t| !t.contains('.')), "whole p ticks: {x:?}");

    // Eigenvalues: the unit circle is round (1:1 axes), the truth is per A_i.
    let text = svg(&["plot", "eigenvalues", p3], "read-eig.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let circle = polylines(&doc).into_iter().find(|l| l.2.len() > 300).expect("the unit circle");
    let (xs, ys): (Vec<f64>, Vec<f64>) = circle.2.iter().copied().unzip();
    let span = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max) - v.iter().copied().fold(f64::INFINITY, f64::min);
    assert!((span(&xs) - span(&ys)).abs() <= 2.0, "circle {} × {} px", span(&xs), span(&ys));
    let labels: Vec<String> = texts(&doc).into_iter().map(|t| t.0).collect();
    for i in 1..=4 {
        assert!(labels.contains(&format!("A{i} identified")), "{labels:?}");
    }
    // The truth beneath, in thin black crosses (two strokes each) that the
    // runs' coloured dots cover at their centres; A2 … A4, within 0.47 of
    // the origin, get a zoomed panel of their own.
    assert!(labels.contains(&"true".to_string()) && labels.contains(&"the whole plane".to_string()), "{labels:?}");
    assert!(labels.iter().any(|l| l.starts_with("zoom on A2 … A4")), "{labels:?}");
    let crosses = doc.descendants().filter(|n| n.tag_name().name() == "line" && n.attribute("stroke") == Some("#000000")).count();
    assert!(crosses >= 2 * 16, "{crosses} black cross strokes for 16 true eigenvalues");

    // Histogram: fitted to runs at 99.6–100 % (not 0–100), whole counts.
    let text = svg(&["plot", "histogram", p3], "read-hist.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let (x, y) = ticks(&doc);
    let x: Vec<f64> = x.iter().map(|t| t.parse().unwrap()).collect();
    let runs = lpvsid::study::read_results(&[p3.into()]).unwrap().runs;
    let lowest = runs.iter().flat_map(|r| r.vaf.iter().copied()).fold(f64::INFINITY, f64::min);
    assert!(lowest > 99.0, "the study is accurate: {lowest}");
    assert!(x.iter().all(|&t| t >= lowest - 1.0), "fitted range, ticks {x:?} for VAF ≥ {lowest}");
    assert!(y.iter().all(|t| !t.contains('.')), "whole counts: {y:?}");
    // The right-most tick label ("100.00") lies inside the canvas, with room
    // for its half-width (6 characters of 12 px type: under 40 px).
    let width: f64 = doc.root_element().attribute("width").unwrap().parse().unwrap();
    let right = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "text" && n.attribute("text-anchor") == Some("middle"))
        .filter(|n| n.text().is_some_and(|t| t.trim().parse::<f64>().is_ok()))
        .filter_map(|n| n.attribute("x").and_then(|x| x.parse::<f64>().ok()))
        .fold(0.0f64, f64::max);
    assert!(right + 20.0 < width, "the last tick label is centred at {right} px of {width}");
    // The thesis's layout on request: 2 % bins over 0–100 %.
    let text = svg(&["plot", "histogram", p3, "--bins", "thesis"], "read-hist-thesis.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let (x, _) = ticks(&doc);
    assert!(x.contains(&"0".to_string()) && x.contains(&"100".to_string()), "{x:?}");
    assert!(texts(&doc).iter().any(|t| t.0 == "VAF (%), bins of 2 %"));

    // Bode: the truth is dashed (many short black segments), over the runs.
    let text = svg(&["plot", "bode", p3], "read-bode.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let dashes = polylines(&doc).into_iter().filter(|l| l.0 == "#000000" && l.1 == "2").count();
    assert!(dashes > 20, "{dashes} black segments");
    assert!(texts(&doc).iter().any(|t| t.0 == "true (dashed)"));
    // Magnitude over phase.
    assert!(texts(&doc).iter().any(|t| t.0 == "magnitude (dB)") && texts(&doc).iter().any(|t| t.0 == "phase (degrees)"));

    // Singular values: the chosen order marked, whole index ticks.
    let text = svg(&["plot", "singular-values", p3], "read-sv.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    assert!(texts(&doc).iter().any(|t| t.0 == "order n = 4"));
    let (x, _) = ticks(&doc);
    assert!(!x.is_empty() && x.iter().all(|t| !t.contains('.')), "{x:?}");
    // The smallest run dashed and the largest dotted, in the plot and in the
    // legend alike: short segments of about 7-8 px (dashes) and 2 px (dots).
    let blue = "#1F77B4";
    let lengths: Vec<f64> = polylines(&doc)
        .into_iter()
        .filter(|l| l.0.eq_ignore_ascii_case(blue) && l.2.len() == 2)
        .map(|l| ((l.2[1].0 - l.2[0].0).powi(2) + (l.2[1].1 - l.2[0].1).powi(2)).sqrt())
        .collect();
    let dots = lengths.iter().filter(|&&d| d <= 2.5).count();
    let dashes = lengths.iter().filter(|&&d| (6.5..=8.5).contains(&d)).count();
    assert!(dots > 20 && dashes > 20, "{dots} dots and {dashes} dashes of {} segments", lengths.len());

    // plot gcv: a model identified with Tikhonov + GCV records its curve.
    let dir = temp_file("plot-gcv", "");
    std::fs::remove_file(&dir).ok();
    ok(lpvsid(&["generate", "--case", "verdult", "--samples", "600", "--out", dir.to_str().unwrap()]));
    let model = dir.join("m.json");
    ok(lpvsid(&[
        "identify",
        "--data",
        dir.join("train.csv").to_str().unwrap(),
        "--method",
        "lpv-pbsid-opt",
        "--past",
        "3",
        "--future",
        "3",
        "--order",
        "4",
        "--reg",
        "tikhonov:gcv",
        "--out",
        model.to_str().unwrap(),
    ]));
    let text = svg(&["plot", "gcv", "--model", model.to_str().unwrap()], "read-gcv.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let m = lpvsid::LpvModel::load(&model).unwrap();
    let lambda = m.method.as_ref().unwrap().solves[0].lambda.unwrap();
    // Numbered from 0, as `identify --verbose` prints the regressions.
    assert!(texts(&doc).iter().any(|t| t.0 == format!("regression 0: chosen λ = {lambda:.3e}")), "{:?}", texts(&doc));
    // One notation on the log axes: e-notation for every tick (1e-7 … 1e5).
    let (x, y) = ticks(&doc);
    let exp = |t: &String| t.split_once('e').is_some_and(|(m, e)| m.parse::<f64>().is_ok() && e.parse::<i32>().is_ok());
    assert!(x.len() >= 4 && y.len() >= 3, "{x:?} {y:?}");
    assert!(x.iter().chain(&y).all(exp), "plain and e-notation mixed: {x:?} {y:?}");
    let err = failure(lpvsid(&[
        "plot",
        "gcv",
        "--model",
        dir.join("true-model.json").to_str().unwrap(),
        "--out",
        temp_file("g.svg", "").to_str().unwrap(),
    ]));
    assert!(err.contains("records no GCV curve"), "{err}");
    let err = failure(lpvsid(&["plot", "gcv", p3, "--out", temp_file("g.svg", "").to_str().unwrap()]));
    assert!(err.contains("give --model"), "{err}");
}
