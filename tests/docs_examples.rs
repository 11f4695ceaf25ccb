//! The documentation a newcomer reads works as written: every shell example
//! of README.md and docs/guide.md runs, in order, in one scratch directory
//! (the guide's examples use the files the README's and its own earlier
//! ones wrote), the guide states the code's defaults, and the README keeps
//! its first screen.
//!
//! Blocks tagged `sh` are examples and run; blocks tagged `console` are
//! set-up commands that build, install or test this repository itself
//! (`cargo install`, `bash .ci/run`, `pip install`), shown but not run here.
//! The Rust examples run as doctests (`src/lib.rs` includes both files).

use lpvsid::identify::{Basis, CcaForm, Form, LowRank, LpvParams, PeriodicParams, Variant, DEFAULT_NU1, DEFAULT_NU2};
use std::path::Path;

fn read(rel: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap()
}

/// The bodies of the fenced blocks tagged `tag`, in order.
fn blocks(text: &str, tag: &str) -> Vec<String> {
    let open = format!("```{tag}\n");
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(&open) {
        let body = &rest[i + open.len()..];
        let end = body.find("```").expect("a fenced block is closed");
        out.push(body[..end].to_string());
        rest = &body[end + 3..];
    }
    out
}

#[test]
fn every_shell_example_runs_in_order() {
    let (readme, guide) = (read("README.md"), read("docs/guide.md"));
    let script: Vec<String> = blocks(&readme, "sh").into_iter().chain(blocks(&guide, "sh")).collect();
    // The reader must find the examples, or the test proves nothing.
    assert!(script.len() >= 10, "found {} shell examples", script.len());
    assert!(script.iter().any(|b| b.contains("lpvsid identify")) && script.iter().any(|b| b.contains("lpvsid montecarlo")));
    let scratch = tempfile::tempdir().unwrap();
    let bin = Path::new(env!("CARGO_BIN_EXE_lpvsid")).parent().unwrap().to_path_buf();
    let path =
        std::env::join_paths(std::iter::once(bin).chain(std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()))).unwrap();
    let out = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!("set -euo pipefail\n{}", script.join("\n")))
        .current_dir(scratch.path())
        .env("PATH", path)
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "the examples failed:\n{stdout}\n{stderr}");
    // What they claim to write, they wrote.
    for file in ["model.json", "model.mat", "verdult.json", "flapping.json", "runs.jsonl", "vaf.svg", "eig.png", "p.svg", "gcv.svg"] {
        assert!(scratch.path().join(file).is_file(), "{file} was not written:\n{stdout}");
    }
}

/// The tables of the guide give each parameter's default as the library's
/// table of parameters has it (read from the parameter types'
/// constructors; the help texts are checked against the code in
/// `tests/cli.rs`).
#[test]
fn the_guide_states_the_code_defaults() {
    let guide = read("docs/guide.md");
    let mut checked = 0;
    for p in lpvsid::identify::PARAMETERS {
        let names_it = |l: &&str| {
            let first = l.split(" | ").next().unwrap_or("");
            l.starts_with("| `") && (first.contains(&format!("`{} ", p.flag)) || first.contains(&format!("`{}`", p.flag)))
        };
        let rows: Vec<&str> = guide.lines().filter(names_it).collect();
        assert!(!rows.is_empty(), "the guide has no row for {} ({})", p.flag, p.name);
        for row in rows {
            let default = row.split(" | ").nth(2).unwrap_or_else(|| panic!("the row of {} has no default column: {row}", p.flag));
            assert!(default.contains(&(p.default)()), "the guide's default of {} is '{default}', the code's '{}'", p.flag, (p.default)());
            checked += 1;
        }
    }
    assert!(checked >= lpvsid::identify::PARAMETERS.len());
    // Spot checks against the constants, so the table itself is held to the code.
    let nu2 = lpvsid::identify::Parameter::named("nu2").unwrap();
    assert_eq!((nu2.default)(), format!("{DEFAULT_NU2:e}"));
    let nu1 = lpvsid::identify::Parameter::named("nu1").unwrap();
    assert_eq!((nu1.default)(), format!("{DEFAULT_NU1:e}"));
    let l = LpvParams::new(Variant::Opt, 3, 3);
    let o = PeriodicParams::new(Variant::Opt, 3, 3);
    assert_eq!((l.form, l.low_rank, o.basis, o.cca), (Form::Auto, LowRank::Auto, Basis::Auto, CcaForm::Kernel));
}

#[test]
fn the_readme_is_a_first_screen_and_a_few_more() {
    let readme = read("README.md");
    let lines: Vec<&str> = readme.lines().collect();
    assert!(lines.len() <= 250, "README.md has {} lines", lines.len());
    let head = lines[..40.min(lines.len())].join("\n");
    assert!(
        head.contains("cargo run --release -- demo") && head.contains("bash .ci/run"),
        "the two commands are not in the first 40 lines"
    );
    assert!(head.contains("## Install"), "no install section in the first 40 lines");
    for doc in ["docs/guide.md", "docs/thesis.md", "BENCHMARKS.md", "ARCHITECTURE.md"] {
        assert!(readme.contains(doc) && Path::new(env!("CARGO_MANIFEST_DIR")).join(doc).is_file(), "README links {doc}");
    }
    // The product's docs cite no issue numbers.
    for (name, text) in [("README.md", &readme), ("docs/guide.md", &read("docs/guide.md")), ("docs/thesis.md", &read("docs/thesis.md"))] {
        let cites = text.match_indices("issue #").count() + text.match_indices(" #1").count() + text.match_indices(" #2").count();
        assert_eq!(cites, 0, "{name} cites an issue number");
    }
}
