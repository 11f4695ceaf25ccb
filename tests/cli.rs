//! The `lpvsid` binary: the workflow identify → validate → simulate, and
//! exit code 2 with a single stderr line for every bad input.

mod common;

use common::temp_file;
use lpvsid::cases::ClosedLoopLti;
use lpvsid::data::CsvColumns;
use lpvsid::identify::{PeriodicParams, Variant};
use lpvsid::{Dataset, LpvModel};
use std::process::{Command, Output};

fn lpvsid(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lpvsid")).args(args).output().expect("the binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn identify_validate_simulate_workflow() {
    let exp = ClosedLoopLti::builtin().generate(3000, Some(30.0), 21).unwrap();
    let train = temp_file("cli-train.csv", "");
    let val = temp_file("cli-val.csv", "");
    exp.train.write_csv(&train).unwrap();
    exp.validation.write_csv(&val).unwrap();
    let model = temp_file("cli-model.json", "");
    let out = lpvsid(&[
        "identify",
        "--data",
        train.to_str().unwrap(),
        "--method",
        "lti-pbsid-opt",
        "--past",
        "10",
        "--future",
        "10",
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("singular values:") && stdout.contains("order: 4 (largest gap)"), "{stdout}");

    let out = lpvsid(&["validate", "--model", model.to_str().unwrap(), "--data", val.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(text(&out.stdout).trim()).unwrap();
    let vafs: Vec<f64> = v["vaf"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(vafs.len(), 2);
    assert!(vafs.iter().all(|&x| x > 99.0), "{vafs:?}");

    let sim = temp_file("cli-sim.csv", "");
    let out = lpvsid(&["simulate", "--model", model.to_str().unwrap(), "--data", val.to_str().unwrap(), "--out", sim.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let simulated = Dataset::read_csv(&sim, &CsvColumns::default()).unwrap().data;
    let m = LpvModel::load(&model).unwrap();
    let direct = m.simulate(&exp.validation, None).unwrap();
    assert_eq!(simulated.y(), direct.as_ref(), "the CLI writes exactly what the library simulates");

    // A file with inputs only simulates too.
    let inputs_only = temp_file("cli-inputs.csv", "u1,u2\n1,0\n0,1\n0.5,0.5\n");
    let out =
        lpvsid(&["simulate", "--model", model.to_str().unwrap(), "--data", inputs_only.to_str().unwrap(), "--out", sim.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

/// Each bad input: exit code 2, exactly one line on stderr naming the
/// problem, and no panic.
#[test]
fn bad_input_exits_2_with_one_line() {
    let good = ClosedLoopLti::builtin().generate(300, Some(20.0), 1).unwrap();
    let train = temp_file("cli-good.csv", "");
    good.train.write_csv(&train).unwrap();
    let t = train.to_str().unwrap();
    let ragged = temp_file("cli-ragged.csv", "u1,u2,y1,y2\n1,2,3,4\n1,2,3\n");
    let nan = temp_file("cli-nan.csv", "u1,u2,y1,y2\n1,2,3,4\n1,2,NaN,4\n");
    let garbage = temp_file("cli-garbage.json", "{\"format\": \"lpvsid-model-1\"}");
    let out = temp_file("cli-out.json", "");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["identify", "--data", "/nonexistent.csv", "--method", "lti-pbsid", "--past", "5", "--future", "5", "--out", o],
            "/nonexistent.csv",
        ),
        (
            vec!["identify", "--data", t, "--method", "moesp", "--past", "5", "--future", "5", "--out", o],
            "invalid value 'moesp' for '--method <METHOD>' [possible values: lti-pbsid, lti-pbsid-opt",
        ),
        (
            vec!["identify", "--data", ragged.to_str().unwrap(), "--method", "lti-pbsid", "--past", "5", "--future", "5", "--out", o],
            "line 3",
        ),
        (vec!["identify", "--data", nan.to_str().unwrap(), "--method", "lti-pbsid", "--past", "5", "--future", "5", "--out", o], "y1"),
        (vec!["identify", "--data", t, "--method", "lti-pbsid", "--past", "100", "--future", "100", "--out", o], "too few samples"),
        (vec!["identify", "--data", t, "--method", "lti-pbsid", "--past", "5", "--future", "2", "--order", "9", "--out", o], "order 9"),
        (vec!["identify", "--data", t, "--method", "lti-pbsid-opt", "--past", "3", "--future", "5", "--out", o], "--future"),
        (vec!["identify", "--data", t, "--method", "lti-pbsid", "--past", "5", "--future", "5", "--inputs", "u7", "--out", o], "u7"),
        (vec!["identify", "--data", t, "--method", "lti-pbsid", "--future", "5", "--out", o], "--past"),
        (vec!["identify", "--data", t, "--method", "lti-pbsid", "--past", "-3", "--future", "5", "--out", o], "'-3'"),
        (vec!["identify", "--data", t, "--method", "lti-pbsid", "--past", "abc", "--future", "5", "--out", o], "--past"),
        (vec!["validate", "--model", garbage.to_str().unwrap(), "--data", t], "model"),
        (vec!["frobnicate"], "frobnicate"),
        (
            vec!["montecarlo", "--case", "verdult", "--runs", "2", "--samples", "600", "--out", "/nonexistent-dir/r.jsonl"],
            "/nonexistent-dir/r.jsonl",
        ),
    ];
    for (args, needle) in cases {
        let out = lpvsid(&args);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: one line expected, got {err:?}");
        assert!(err.contains(needle), "{args:?}: '{needle}' not in {err:?}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn demo_prints_its_table() {
    let out = lpvsid(&["demo", "--samples", "2000"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(s.contains("lti-pbsid-opt") && s.contains("lti-pbsid ") && s.contains("lpv-pbsid-opt") && s.contains("VAF per output"), "{s}");
    assert!(s.contains("Verdult") && s.contains("bilinear"), "{s}");
}

#[test]
fn lpv_identify_with_gcv_reports_lambda_and_validates() {
    let exp = lpvsid::cases::Verdult::builtin().generate(600, Some(40.0), 3).unwrap();
    let train = temp_file("cli-lpv-train.csv", "");
    let val = temp_file("cli-lpv-val.csv", "");
    exp.train.write_csv(&train).unwrap();
    exp.validation.write_csv(&val).unwrap();
    let model = temp_file("cli-lpv-model.json", "");
    let args = [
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
    ];
    let out = lpvsid(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // A successful run says what it did in a few lines: the GCV curve is in
    // the model file (for `plot gcv`) and behind --verbose.
    let s = text(&out.stdout);
    assert!(s.contains("λ =") && !s.contains("GCV curve") && s.contains("structure: B=pv,C=const,D=const,K=pv"), "{s}");
    assert!(s.lines().count() + text(&out.stderr).lines().count() <= 10, "{s}");
    let out = lpvsid(&[&args[..], &["--verbose"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v = text(&out.stdout);
    assert!(v.contains("regression 0: tikhonov:gcv, λ =") && v.contains("GCV curve"), "{v}");
    let m = LpvModel::load(&model).unwrap();
    assert_eq!(m.scheduling(), 4);
    let method = m.method.as_ref().unwrap();
    assert_eq!(method.regularisation.as_deref(), Some("tikhonov:gcv"));
    assert!(method.solves[0].lambda.unwrap() > 0.0);
    let out = lpvsid(&["validate", "--model", model.to_str().unwrap(), "--data", val.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(text(&out.stdout).trim()).unwrap();
    assert!(v["vaf"].as_array().unwrap().iter().all(|x| x.as_f64().unwrap() > 99.0), "{v}");

    // Bilinear from the CLI: scheduling built from the inputs.
    let bil = lpvsid::cases::Bilinear::builtin().generate(600, None, 2).unwrap();
    let btrain = temp_file("cli-bil.csv", "");
    bil.train.without_scheduling().write_csv(&btrain).unwrap();
    let out = lpvsid(&[
        "identify",
        "--data",
        btrain.to_str().unwrap(),
        "--method",
        "lpv-pbsid",
        "--past",
        "4",
        "--future",
        "2",
        "--order",
        "2",
        "--bilinear",
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(LpvModel::load(&model).unwrap().scheduling(), 2);
}

#[test]
fn lpv_bad_options_exit_2_with_one_line() {
    let exp = lpvsid::cases::Verdult::builtin().generate(300, Some(40.0), 3).unwrap();
    let train = temp_file("cli-lpv-bad.csv", "");
    exp.train.write_csv(&train).unwrap();
    let t = train.to_str().unwrap();
    let o = temp_file("cli-lpv-bad.json", "");
    let o = o.to_str().unwrap();
    let base = |extra: &[&'static str]| {
        let mut v: Vec<String> = ["identify", "--data", t, "--method", "lpv-pbsid-opt", "--past", "3", "--future", "3", "--out", o]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (base(&["--reg", "ridge:1"]), "--reg"),
        (base(&["--structure", "B=sometimes"]), "--structure"),
        (base(&["--structure", "C=pv"]), "appendix C"),
        (base(&["--form", "dual"]), "--form"),
        (base(&["--constant-a"]), "--constant-a"),
        (
            ["identify", "--data", t, "--method", "lpv-pbsid-opt", "--past", "9", "--future", "3", "--form", "primal", "--out", o]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            "--form kernel",
        ),
        (base(&["--order", "12"]), "order 12"),
        (
            vec![
                "identify".into(),
                "--data".into(),
                t.into(),
                "--method".into(),
                "lti-pbsid".into(),
                "--past".into(),
                "3".into(),
                "--future".into(),
                "3".into(),
                "--form".into(),
                "primal".into(),
                "--out".into(),
                o.into(),
            ],
            "--form",
        ),
    ];
    for (args, needle) in cases {
        let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let out = lpvsid(&args);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err:?}");
        assert!(err.contains(needle), "{args:?}: '{needle}' not in {err:?}");
    }
}

/// `--backend gpu` without any Vulkan driver (the loader is pointed at a
/// file that does not exist) is a clear error, exit 2; `cpu` still works.
#[test]
fn backend_gpu_without_adapter_is_a_clear_error() {
    let exp = lpvsid::cases::Verdult::builtin().generate(300, Some(40.0), 3).unwrap();
    let train = temp_file("cli-backend.csv", "");
    exp.train.write_csv(&train).unwrap();
    let model = temp_file("cli-backend.json", "");
    let run = |backend: &str| {
        Command::new(env!("CARGO_BIN_EXE_lpvsid"))
            .args([
                "identify",
                "--data",
                train.to_str().unwrap(),
                "--method",
                "lpv-pbsid-opt",
                "--past",
                "2",
                "--future",
                "2",
                "--order",
                "4",
            ])
            .args(["--backend", backend, "--out", model.to_str().unwrap()])
            .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
            .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
            .output()
            .unwrap()
    };
    let out = run("gpu");
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no usable GPU") && err.trim_end().lines().count() == 1, "{err}");
    let out = run("cpu");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("backend: cpu-f64"));
    let out = run("auto");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("backend: cpu-f64 (auto"), "{}", text(&out.stdout));
    let out = run("tpu");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("--backend"));
}

#[test]
fn bench_command_prints_its_table() {
    let out = lpvsid(&["bench", "--samples", "400", "--routes", "dense,low-rank,selected", "--stages"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(s.contains("dense") && s.contains("low-rank") && s.contains("selected") && s.contains("Gflop/s"), "{s}");
    // The machine's rates are measured and printed, and each row's stages
    // follow it in the order the identification announces them.
    assert!(s.contains("rates measured here") && s.contains("µs a sample"), "{s}");
    let stages = s.lines().filter(|l| l.trim_start().starts_with("stages: binding")).collect::<Vec<_>>();
    assert_eq!(stages.len(), 3, "{s}");
    let (kernel, solve) = (stages[0].find("dense kernel").unwrap_or(usize::MAX), stages[0].find("dense solve").unwrap_or(0));
    assert!(kernel < solve && stages[0].contains("realising the model"), "{}", stages[0]);
    // The peak is the identification's counted heap peak: the dense
    // kernel route holds its two Ñ×Ñ kernels (2 × 395² × 8 bytes = 2.4 MiB)
    // and a few Ñ-long vectors, so the count lies between that and twice
    // the planner's estimate (which counts the same matrices).
    let dense = s.lines().find(|l| l.contains("dense kernel")).expect("a dense row");
    let cols: Vec<&str> = dense.split_whitespace().collect();
    let (peak, est): (f64, f64) = (cols[9].parse().unwrap(), cols[10].parse().unwrap());
    assert!(peak >= 2.4 && peak <= 2.0 * est, "peak {peak} MiB against the estimate {est} MiB: {dense}");
    let out = lpvsid(&["bench", "--samples", "400", "--routes", "sparse"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("--routes"));
}

/// A default run whose work is large enough for `--backend auto` to probe
/// Vulkan prints nothing on stderr: not the driver's complaints about a
/// missing XDG_RUNTIME_DIR (the probe runs with stderr silenced), not the
/// stage spinner (stderr is not a terminal here). The route and its
/// runner-up are on stdout; the backend line only when a device is used.
#[test]
fn default_run_prints_nothing_from_the_device_probe() {
    let exp = lpvsid::cases::Verdult::builtin().generate(2500, Some(40.0), 3).unwrap();
    let train = temp_file("cli-probe.csv", "");
    exp.train.write_csv(&train).unwrap();
    let model = temp_file("cli-probe.json", "");
    let out = Command::new(env!("CARGO_BIN_EXE_lpvsid"))
        .args(["identify", "--data", train.to_str().unwrap(), "--method", "lpv-pbsid-opt", "--past", "3", "--future", "3", "--order", "4"])
        .args(["--reg", "tikhonov:gcv", "--form", "kernel", "--low-rank", "off", "--out", model.to_str().unwrap()])
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let first = stdout.lines().next().unwrap_or("");
    assert!(first.starts_with("route: dense kernel"), "{stdout}");
    let secs: f64 = first.split("about ").nth(1).and_then(|s| s.split(' ').next()).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    assert!(
        first.contains(" s,") && secs >= lpvsid::kernel::gpu::AUTO_GPU_MIN_SECONDS,
        "the estimate must be large enough to probe: {first}"
    );
    assert_eq!(text(&out.stderr), "", "stderr must be empty");
    if !stdout.contains("backend: gpu") {
        assert!(!stdout.contains("backend:"), "{stdout}");
    }
}

/// Negative numbers are values of numeric options (`--snr -40`, not only
/// `--snr=-40`), and a zero past window is reported as itself.
#[test]
fn negative_numbers_and_a_zero_past_window() {
    let scratch = tempfile::tempdir().unwrap();
    let dir = scratch.path().join("cli-negative-dir");
    let out = lpvsid(&["generate", "--case", "verdult", "--samples", "300", "--snr", "-40", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let train = dir.join("train.csv");
    let model = temp_file("cli-negative.json", "");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "identify",
            "--data",
            train.to_str().unwrap(),
            "--method",
            "lpv-pbsid-opt",
            "--order",
            "2",
            "--out",
            model.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        lpvsid(&args)
    };
    let out = run(&["--past", "3", "--future", "3", "--memory-limit-gib", "-1"]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--memory-limit-gib") && err.contains("must be positive, got -1"), "{err}");
    let out = run(&["--past", "0", "--future", "3"]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--past") && err.contains("p = 0") && !err.contains("f = 3 > p"), "{err}");
}

/// Every error about a data file's contents names the file: the reader's
/// (a missing column, no outputs) and the identification's (too few
/// samples for the windows).
#[test]
fn data_errors_name_the_file() {
    let tiny = temp_file("named-tiny.csv", "u1,y1\n1,2\n3,4\n");
    let noout = temp_file("named-noout.csv", "u1,u2\n1,2\n3,4\n");
    let out = temp_file("named.json", "");
    let t = tiny.to_str().unwrap();
    let cases: [(Vec<&str>, String); 3] = [
        (
            vec!["--data", t, "--past", "3", "--future", "3"],
            format!("lpvsid: {t}: too few samples: 2 given, but past window 3 and future window 3 need at least 12"),
        ),
        (
            vec!["--data", t, "--past", "3", "--future", "3", "--outputs", "y9"],
            format!("lpvsid: {t}: column 'y9' (from --outputs) is not in the header; the header has: u1, y1"),
        ),
        (
            vec!["--data", noout.to_str().unwrap(), "--past", "3", "--future", "3"],
            format!("lpvsid: {}: no output channels: name them with --outputs or call the columns y1, y2, ...", noout.display()),
        ),
    ];
    for (args, expected) in cases {
        let mut all = vec!["identify", "--method", "lti-pbsid-opt", "--out", out.to_str().unwrap()];
        all.extend(args);
        let o = lpvsid(&all);
        assert_eq!(o.status.code(), Some(2));
        let err = text(&o.stderr);
        assert!(err.trim().starts_with(&expected) && err.trim().lines().count() == 1, "{err}\nexpected: {expected}");
    }
}

/// The help texts state the library's defaults: every parameter of the
/// library's table is a flag of `identify` (and, but the backend, of
/// `montecarlo`) whose help gives the default the table reads from the
/// parameter types' constructors; spot checks hold those to the constants,
/// so a changed default breaks this test until the help says it.
#[test]
fn help_texts_state_the_code_defaults() {
    use lpvsid::identify::{Basis, CcaForm, Form, LowRank, LpvParams, Parameter, DEFAULT_NU1, DEFAULT_NU2, PARAMETERS};
    let words = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let help = words(&text(&lpvsid(&["identify", "--help"]).stdout));
    let study = words(&text(&lpvsid(&["montecarlo", "--help"]).stdout));
    for p in PARAMETERS {
        let entry = help.split(&format!("{} ", p.flag)).nth(1).unwrap_or_else(|| panic!("identify --help has no {}: {help}", p.flag));
        let entry = entry.split(" --").next().unwrap_or("");
        assert!(
            entry.contains(&format!("[default: {}]", (p.default)())),
            "identify --help's {} lacks its default '{}': {entry}",
            p.flag,
            (p.default)()
        );
        assert_eq!(study.contains(&format!("{} ", p.flag)), p.name != "backend", "montecarlo --help and {}", p.flag);
    }
    let o = PeriodicParams::new(Variant::Pbsid, 3, 3);
    let l = LpvParams::new(Variant::Pbsid, 3, 3);
    assert_eq!((o.basis, o.cca, l.form, l.low_rank), (Basis::Auto, CcaForm::Kernel, Form::Auto, LowRank::Auto));
    let default = |name: &str| (Parameter::named(name).unwrap().default)();
    assert_eq!((default("nu1"), default("nu2")), (format!("{DEFAULT_NU1:e}"), format!("{DEFAULT_NU2:e}")));
    assert_eq!([default("basis"), default("cca"), default("form"), default("low_rank")], ["auto", "kernel", "auto", "auto"]);
    assert_eq!(default("memory_limit"), format!("{} GiB", o.common.memory_limit >> 30));
    assert_eq!(default("regularisation"), "none");
}

/// A refined study beside the unrefined one: `summarize` of both files
/// gives each its table and compares them pair by pair, and every refined
/// run's criterion is at most its start's (the refinement never returns a
/// worse model than the subspace one).
#[test]
fn summarize_compares_a_refined_study_with_the_unrefined_one() {
    let scratch = tempfile::tempdir().unwrap();
    let (plain, refined) = (scratch.path().join("plain.jsonl"), scratch.path().join("pem.jsonl"));
    let study = ["montecarlo", "--case", "verdult", "--runs", "3", "--seed", "9", "--samples", "600", "--snr", "20"];
    let out = lpvsid(&[&study[..], &["--out", plain.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = lpvsid(&[&study[..], &["--refine", "pem", "--refine-iterations", "4", "--out", refined.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    for line in std::fs::read_to_string(&refined).unwrap().lines() {
        let run: serde_json::Value = serde_json::from_str(line).unwrap();
        let r = &run["model"]["method"]["refinement"];
        assert!(r["final_cost"].as_f64().unwrap() <= r["start_cost"].as_f64().unwrap(), "{r}");
    }
    let out = lpvsid(&["summarize", plain.to_str().unwrap(), refined.to_str().unwrap()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for needle in ["6 runs", "--refine none: 3 runs", "--refine pem: 3 runs", "--refine pem against the unrefined runs, 3 pairs"] {
        assert!(stdout.contains(needle), "summarize lacks '{needle}':\n{stdout}");
    }
    // The same file twice is still refused.
    let out = lpvsid(&["summarize", refined.to_str().unwrap(), refined.to_str().unwrap()]);
    assert!(!out.status.success() && text(&out.stderr).contains("appears twice"), "{}", text(&out.stderr));
}

/// `refine` on a model from `identify` and its data: the refined model's
/// provenance records a criterion no higher than the start's; a model whose
/// channels do not match the data, data too short for its parameters and
/// the criterion `none` are each one clear line with exit status 2; the
/// help states the library's defaults.
#[test]
fn refine_command_refines_a_model_and_refuses_bad_input() {
    let scratch = tempfile::tempdir().unwrap();
    let dir = scratch.path().join("v");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let out = lpvsid(&["generate", "--case", "verdult", "--seed", "31", "--samples", "600", "--snr", "20", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let (train, start, refined) = (path("train.csv"), path("start.json"), path("refined.json"));
    let out = lpvsid(&[
        "identify",
        "--data",
        &train,
        "--method",
        "lpv-pbsid-opt",
        "--past",
        "3",
        "--future",
        "3",
        "--order",
        "4",
        "--out",
        &start,
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = lpvsid(&["refine", "--model", &start, "--data", &train, "--refine-iterations", "5", "--out", &refined]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("innovations' covariance"), "{}", text(&out.stderr));
    let model: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&refined).unwrap()).unwrap();
    let r = &model["method"]["refinement"];
    assert!(r["final_cost"].as_f64().unwrap() <= r["start_cost"].as_f64().unwrap(), "{r}");
    assert_eq!(r["criterion"], "pem");
    let short = path("short.csv");
    let lines: Vec<String> = std::fs::read_to_string(&train).unwrap().lines().take(40).map(String::from).collect();
    std::fs::write(&short, lines.join("\n") + "\n").unwrap();
    for (args, needle) in [
        (vec!["--data", train.as_str(), "--inputs", "u1"], "inputs"),
        (vec!["--data", short.as_str()], "too few samples to refine"),
        (vec!["--data", train.as_str(), "--refine", "none"], "--refine"),
    ] {
        let out = lpvsid(&[&["refine", "--model", start.as_str(), "--out", refined.as_str()][..], &args[..]].concat());
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.trim().lines().last().unwrap().contains(needle), "{args:?}: {err}");
    }
    let help = text(&lpvsid(&["refine", "--help"]).stdout).split_whitespace().collect::<Vec<_>>().join(" ");
    for default in [
        format!("[default: {}]", lpvsid::refine::DEFAULT_ITERATIONS),
        format!("[default: {:e}]", lpvsid::refine::DEFAULT_TOLERANCE),
        format!("[default: {:e}]", lpvsid::refine::DEFAULT_FLOOR),
        "[default: pem]".into(),
        "[default: estimate]".into(),
        "[default: ml]".into(),
    ] {
        assert!(help.contains(&default), "refine --help lacks {default}: {help}");
    }
}

/// `--past auto` prints its criterion per p and the choice, and every
/// misuse is one line: a window that is neither a number nor auto, a given
/// f that rules out the short candidates (their reason printed), and no
/// candidate that fits (each one's reason named).
#[test]
fn past_auto_reports_each_candidate_and_refuses_clearly() {
    let exp = lpvsid::cases::Verdult::builtin().generate(600, Some(40.0), 5).unwrap();
    let train = temp_file("cli-auto-train.csv", "");
    exp.train.write_csv(&train).unwrap();
    let model = temp_file("cli-auto-model.json", "");
    let (t, m) = (train.to_str().unwrap(), model.to_str().unwrap());
    let base = ["identify", "--data", t, "--method", "lpv-pbsid-opt", "--order", "4", "--reg", "tikhonov:gcv", "--out", m];
    let out = lpvsid(&[&base[..], &["--past", "auto", "--future", "auto"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.starts_with("past window: ")
            && stdout
                .contains("by the held-out simulation VAF (identified on the first three quarters, 450 samples, scored on the rest, 150)"),
        "{stdout}"
    );
    for p in 2..=8 {
        assert!(stdout.contains(&format!("  p = {p}, f = {p}: ")), "p = {p}: {stdout}");
    }
    assert_eq!(stdout.matches(" ←").count(), 1, "{stdout}");
    let out = lpvsid(&[&base[..], &["--past", "auto", "--future", "4"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("  p = 3, f = 4: skipped: f = 4 > p (the PBSIDopt variants need f ≤ p)"), "{}", text(&out.stdout));
    for (args, needle) in [
        (vec!["--past", "x", "--future", "3"], "invalid --past: 'x' is neither a whole number nor auto"),
        (vec!["--past", "3", "--future", "three"], "invalid --future: 'three' is neither a whole number nor auto"),
        (
            vec!["--past", "auto", "--future", "auto", "--memory-limit-gib", "0.0001"],
            "auto: no candidate window fits: p = 2: the cheapest exact route",
        ),
    ] {
        let out = lpvsid(&[&base[..], &args[..]].concat());
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle) && (args[1] != "auto" || err.contains("p = 8: ")), "{args:?}: {err}");
    }
}

#[test]
fn repeated_data_are_several_experiments() {
    // §4.8.1 cut in three files (50 samples dropped at each cut): identify
    // takes them as experiments, validate scores each and the pool, and
    // the messages name the file at fault.
    let ex = lpvsid::study::Case::Verdult.generate(1000, Some(40.0), 16).unwrap();
    let parts: Vec<_> = [(0, 300), (350, 650), (700, 1000)]
        .iter()
        .enumerate()
        .map(|(k, &(a, b))| {
            let path = temp_file(&format!("cli-part{k}.csv"), "");
            ex.train.samples_range(a..b).unwrap().write_csv(&path).unwrap();
            path
        })
        .collect();
    let names: Vec<&str> = parts.iter().map(|p| p.to_str().unwrap()).collect();
    let model = temp_file("cli-parts-model.json", "");
    // identify on two files as two experiments, p = f = 3, into `model`.
    let identify_two = |a: &str, b: &str| {
        lpvsid(&[
            "identify",
            "--data",
            a,
            "--data",
            b,
            "--method",
            "lpv-pbsid-opt",
            "--past",
            "3",
            "--future",
            "3",
            "--out",
            model.to_str().unwrap(),
        ])
    };
    let mut args = vec!["identify"];
    for n in &names {
        args.extend(["--data", n]);
    }
    args.extend(["--method", "lpv-pbsid-opt", "--past", "3", "--future", "3", "--order", "4", "--out", model.to_str().unwrap()]);
    let out = lpvsid(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // The same model as the library's on the joined experiments.
    let joined = Dataset::join(
        &names.iter().map(|n| Dataset::read_csv(std::path::Path::new(n), &CsvColumns::default()).unwrap().data).collect::<Vec<_>>(),
    )
    .unwrap();
    let direct = lpvsid::identify(&joined, &lpvsid::identify::LpvParams::opt(3, 3).order(lpvsid::identify::Order::Fixed(4))).unwrap();
    assert_eq!(LpvModel::load(&model).unwrap().a(), direct.model.a());

    let mut args = vec!["validate", "--model", model.to_str().unwrap(), "--json", "--x0", "estimate"];
    for n in &names {
        args.extend(["--data", n]);
    }
    let out = lpvsid(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(text(&out.stdout).trim()).unwrap();
    let each = v["experiments"].as_array().unwrap();
    assert_eq!(each.len(), 3);
    assert_eq!(each[1]["name"], names[1]);
    assert_eq!(v["x0"].as_array().unwrap().len(), 3, "one estimated state per experiment");
    let stderr = text(&out.stderr);
    assert!(stderr.contains(&format!("initial state of experiment `{}` estimated from the first", names[2])), "{stderr}");
    // The states --json printed, given back as a file, score the same.
    let states = temp_file("cli-parts-x0.json", &v["x0"].to_string());
    let mut args = vec!["validate", "--model", model.to_str().unwrap(), "--json", "--x0", states.to_str().unwrap()];
    for n in &names {
        args.extend(["--data", n]);
    }
    let out = lpvsid(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let again: serde_json::Value = serde_json::from_str(text(&out.stdout).trim()).unwrap();
    assert_eq!(again["vaf"], v["vaf"]);
    let one = temp_file("cli-parts-x0-short.json", "[1, 2, 3]");
    let out =
        lpvsid(&["validate", "--model", model.to_str().unwrap(), "--data", names[0], "--data", names[1], "--x0", one.to_str().unwrap()]);
    assert_eq!(
        text(&out.stderr).trim(),
        "lpvsid: invalid --x0: the file holds 3 numbers; the model has 4 states (or 8 for its 2 experiments, one state each)"
    );
    // The table: one column per experiment and the pooled VAF.
    let out = lpvsid(&["validate", "--model", model.to_str().unwrap(), "--data", names[0], "--data", names[1]]);
    let stdout = text(&out.stdout);
    assert!(stdout.contains("exp 1        exp 2   pooled [%]"), "{stdout}");

    // A file too short for the windows, and one with another number of outputs.
    let short = temp_file("cli-short.csv", "");
    ex.train.samples_range(0..5).unwrap().write_csv(&short).unwrap();
    let out = identify_two(names[0], short.to_str().unwrap());
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        text(&out.stderr).trim(),
        format!("lpvsid: experiment `{}` is too short: 5 samples, but past window 3 and future window 3 need at least 6 in every experiment (no window spans two experiments)", short.to_str().unwrap())
    );
    let two = temp_file("cli-two-outputs.csv", "");
    let d = ex.train.samples_range(0..300).unwrap();
    Dataset::new(d.u().to_owned(), d.y().subrows(0, 2).to_owned(), Some(d.mu().to_owned())).unwrap().write_csv(&two).unwrap();
    let out = identify_two(names[0], two.to_str().unwrap());
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        text(&out.stderr).trim(),
        format!(
            "lpvsid: experiment `{}` has 2 outputs where experiment `{}` has 3: every experiment needs the same channels",
            two.to_str().unwrap(),
            names[0]
        )
    );

    // A case's several records: one file each, which identify together.
    let dir = tempfile::tempdir().unwrap();
    let out = lpvsid(&["generate", "--case", "verdult", "--samples", "300", "--experiments", "2", "--out", dir.path().to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).starts_with("verdult: 300 samples in each of 2 records written to"), "{}", text(&out.stdout));
    let (t1, t2) = (dir.path().join("train-1.csv"), dir.path().join("train-2.csv"));
    let out = identify_two(t1.to_str().unwrap(), t2.to_str().unwrap());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = lpvsid(&[
        "montecarlo",
        "--case",
        "verdult",
        "--runs",
        "1",
        "--experiments",
        "0",
        "--out",
        dir.path().join("r.jsonl").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(text(&out.stderr).trim(), "lpvsid: invalid --experiments: the number of records must be at least 1");
}
