//! `lpvsid plot` (issue #6): every plot kind writes a non-empty, well-formed
//! SVG (parsed as XML) holding the drawn marks and the title, PNG output is a
//! PNG, and bad requests are one-line errors naming the option.

mod common;

use common::temp_file;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lpvsid(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lpvsid")).args(args).output().expect("the binary runs")
}

fn ok(out: Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn failure(out: Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    err
}

/// Two small studies of §4.8.1 (p = 2 and p = 3), once per test binary.
fn results() -> (PathBuf, PathBuf) {
    static R: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    R.get_or_init(|| {
        let files = (temp_file("plot-p3.jsonl", ""), temp_file("plot-p2.jsonl", ""));
        for (p, f) in [("3", &files.0), ("2", &files.1)] {
            ok(lpvsid(&["montecarlo", "--case", "verdult", "--runs", "4", "--samples", "600", "--past", p, "--future", p, "--out", f.to_str().unwrap()]));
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
    let out = |name: &str| temp_file(name, "").to_str().unwrap().to_string();
    // 4 runs × 3 outputs; 4 runs × 4 local models × 4 eigenvalues markers
    // plus the true ones; 4 estimated curves and the truth; 2 values of p.
    let cases: [(&str, Vec<&str>, &str, usize); 5] = [
        ("histogram", vec![p3], "validation VAF", 3),
        ("eigenvalues", vec![p3], "eigenvalues", 4 * 4 * 4),
        ("bode", vec![p3], "|H| from u1 to y1", 5),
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
    ok(lpvsid(&["identify", "--data", dir.join("train.csv").to_str().unwrap(), "--method", "lpv-pbsid-opt", "--past", "3", "--future", "3", "--order", "4", "--out", model.to_str().unwrap()]));
    let svg = dir.join("sv.svg");
    ok(lpvsid(&["plot", "singular-values", "--model", model.to_str().unwrap(), "--out", svg.to_str().unwrap()]));
    check_svg(&svg, "singular values", 1);
    // The true model was not identified: no singular values to plot.
    let err = failure(lpvsid(&["plot", "singular-values", "--model", dir.join("true-model.json").to_str().unwrap(), "--out", svg.to_str().unwrap()]));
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
