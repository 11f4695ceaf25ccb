//! `lpvsid report`: one self-contained HTML page per study or model. The
//! page is parsed (it is well-formed XML, inline SVG included) and its
//! tables are checked against `lpvsid summarize --json` and `lpvsid
//! validate --json`: the same numbers, to the last bit in the cells'
//! `data-value` and to the three decimals `summarize` prints in their text.

mod common;

use common::{failure, lpvsid, ok, temp_file};
use std::path::Path;

/// The page parsed, with the checks every page passes: no external
/// reference of any kind (no src, no href but in-page anchors, no link, no
/// script, no url(…)), and the only "http" is the SVG namespace's name.
fn page(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse_with_options(&text, roxmltree::ParsingOptions { allow_dtd: true, ..Default::default() })
        .unwrap_or_else(|e| panic!("{}: not well-formed: {e}", path.display()));
    for n in doc.descendants().filter(|n| n.is_element()) {
        let tag = n.tag_name().name();
        assert!(!["link", "script", "img", "iframe", "object", "embed"].contains(&tag), "an external asset's element: <{tag}>");
        for a in n.attributes() {
            let external = (a.name() == "src") || (a.name() == "href" && !a.value().starts_with('#'));
            assert!(!external, "<{tag} {}=\"{}\">", a.name(), a.value());
        }
    }
    assert!(!text.contains("url("), "a CSS url()");
    assert_eq!(
        text.matches("http").count(),
        text.matches("http://www.w3.org/2000/svg").count(),
        "an http address besides the SVG namespace"
    );
    text
}

/// The rows of the table with this id: each row's cells as (text, data-value).
fn table(text: &str, id: &str) -> Vec<Vec<(String, Option<String>)>> {
    let doc = roxmltree::Document::parse_with_options(text, roxmltree::ParsingOptions { allow_dtd: true, ..Default::default() }).unwrap();
    let t = doc
        .descendants()
        .find(|n| n.tag_name().name() == "table" && n.attribute("id") == Some(id))
        .unwrap_or_else(|| panic!("no table {id}"));
    t.children()
        .filter(|r| r.tag_name().name() == "tr")
        .map(|r| {
            r.children()
                .filter(|c| c.is_element())
                .map(|c| (c.text().unwrap_or("").to_string(), c.attribute("data-value").map(str::to_string)))
                .collect()
        })
        .collect()
}

fn svgs(text: &str) -> usize {
    text.matches("<svg").count()
}

/// A 100-run §4.8.1 study's page: its table is `summarize`'s, its
/// provenance the study's, with the four plots inline; a failed run is
/// listed with its reason.
#[test]
fn a_studys_page_holds_summarizes_table() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("r.jsonl");
    ok(lpvsid(&["montecarlo", "--case", "verdult", "--runs", "100", "--seed", "1", "--out", results.to_str().unwrap()]));
    let out = dir.path().join("report.html");
    ok(lpvsid(&["report", results.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    let text = page(&out);
    let want: serde_json::Value = serde_json::from_str(&ok(lpvsid(&["summarize", "--json", results.to_str().unwrap()]))).unwrap();
    let rows = table(&text, "summary");
    assert_eq!(rows.len(), 1 + 3, "a header and three outputs");
    assert_eq!(rows[0].iter().map(|c| c.0.as_str()).collect::<Vec<_>>(), ["output", "mean", "median", "std", "min", "max", "< 90 %"]);
    for (i, row) in rows[1..].iter().enumerate() {
        assert_eq!(row[0].0, format!("y{}", i + 1));
        for (k, key) in ["mean", "median", "std", "min", "max"].iter().enumerate() {
            let v = want[key][i].as_f64().unwrap();
            let (shown, exact) = &row[1 + k];
            assert_eq!(exact.as_deref().unwrap().parse::<f64>().unwrap(), v, "{key} of y{}", i + 1);
            assert_eq!(shown, &format!("{v:.3}"), "{key} of y{} as summarize prints it", i + 1);
        }
        assert_eq!(row[6].0, want["below_90"][i].to_string());
    }
    let provenance: Vec<(String, String)> = table(&text, "provenance").into_iter().map(|r| (r[0].0.clone(), r[1].0.clone())).collect();
    let get = |k: &str| provenance.iter().find(|p| p.0 == k).map(|p| p.1.clone()).unwrap_or_else(|| panic!("no {k} in {provenance:?}"));
    assert_eq!(get("case"), "verdult");
    assert_eq!(get("master seed"), "1");
    assert_eq!(get("runs"), "100 finished, 0 failed");
    assert_eq!(get("method"), "lpv-pbsid-opt");
    assert_eq!(get("windows"), "p = 3, f = 3");
    assert_eq!(get("regularisation"), "tikhonov:gcv");
    assert_eq!(get("structure"), "B=pv,C=const,D=const,K=pv");
    assert!(["primal", "kernel", "low-rank"].iter().any(|r| get("route").starts_with(r)), "{}", get("route"));
    // Histogram, eigenvalues, Bode against the case's truth, singular values.
    assert_eq!(svgs(&text), 4);
    assert!(text.contains("magnitude (dB)") && text.contains("phase (degrees)") && text.contains("true (dashed)"));
    assert!(text.contains("No run failed.") && text.contains("No run flagged."));

    // A failed run (a results file's failure line) is listed with its reason.
    let mut lines = std::fs::read_to_string(&results).unwrap();
    lines.push_str("{\"case\":\"verdult\",\"master_seed\":1,\"run_id\":100,\"error\":\"invalid `past`: a <test> failure\"}\n");
    let with_failure = dir.path().join("f.jsonl");
    std::fs::write(&with_failure, lines).unwrap();
    ok(lpvsid(&["report", with_failure.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    let text = page(&out);
    let failed = table(&text, "failed");
    assert_eq!(failed.len(), 2);
    assert_eq!((failed[1][0].0.as_str(), failed[1][2].0.as_str()), ("100", "invalid `past`: a <test> failure"));
    assert_eq!(table(&text, "provenance").iter().find(|r| r[0].0 == "runs").unwrap()[1].0, "100 finished, 1 failed");
}

/// A model's page: the validation VAF is `validate`'s, the regressions'
/// λ are the model file's, and the singular values and GCV are drawn.
#[test]
fn a_models_page_holds_validates_vaf() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(lpvsid(&["generate", "--case", "verdult", "--samples", "800", "--seed", "5", "--out", d.to_str().unwrap()]));
    let model = d.join("m.json");
    let train = d.join("train.csv");
    ok(lpvsid(&[
        "identify",
        "--data",
        train.to_str().unwrap(),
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
    let validation = d.join("validation.csv");
    let out = d.join("model.html");
    ok(lpvsid(&["report", "--model", model.to_str().unwrap(), "--data", validation.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    let text = page(&out);
    let want: serde_json::Value = serde_json::from_str(&ok(lpvsid(&[
        "validate",
        "--model",
        model.to_str().unwrap(),
        "--data",
        validation.to_str().unwrap(),
        "--json",
    ])))
    .unwrap();
    let rows = table(&text, "validation");
    assert_eq!(rows.len(), 4);
    for (i, row) in rows[1..].iter().enumerate() {
        let v = want["vaf"][i].as_f64().unwrap();
        assert_eq!(row[1].1.as_deref().unwrap().parse::<f64>().unwrap(), v);
        assert_eq!(row[1].0, format!("{v:.3}"));
    }
    let m = lpvsid::LpvModel::load(&model).unwrap();
    let solves = table(&text, "solves");
    assert_eq!(solves[1][1].0, format!("{:.4e}", m.method.as_ref().unwrap().solves[0].lambda.unwrap()));
    assert_eq!(svgs(&text), 2, "singular values and GCV");
    assert!(text.contains("order n = 4") && text.contains("regression 0: chosen λ"));
    // A model without recorded curves (the true system) still gets a page,
    // saying what is not drawn and why.
    ok(lpvsid(&["report", "--model", d.join("true-model.json").to_str().unwrap(), "--out", out.to_str().unwrap()]));
    let text = page(&out);
    assert_eq!(svgs(&text), 0);
    assert!(text.contains("not drawn (") && text.contains("records no singular values"), "{text}");
}

#[test]
fn bad_report_requests_are_one_line_errors() {
    let out = temp_file("r.html", "");
    let err = failure(lpvsid(&["report", "--out", out.as_ref().to_str().unwrap()]));
    assert!(err.contains("give one or more results files"), "{err}");
    let missing = failure(lpvsid(&["report", "/nonexistent/r.jsonl", "--out", out.as_ref().to_str().unwrap()]));
    assert!(missing.contains("/nonexistent/r.jsonl"), "{missing}");
    let out2 = lpvsid(&["report", "--data", "v.csv", "--out", out.as_ref().to_str().unwrap()]);
    assert!(!out2.status.success());
}
