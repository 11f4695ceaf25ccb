//! Validation that says when it cannot score: an unstable or divergent
//! open-loop simulation is refused with one line (the VAF would be 0 or
//! close to it whatever the model), closed-loop cases are validated with the
//! controller and excitation that `generate` writes, `simulate` writes no
//! non-finite values, and `identify` warns when its regressions are
//! underdetermined.

mod common;

use common::temp_file;
use faer::Mat;
use lpvsid::validate::{validate, Loop, Problem};
use lpvsid::{Dataset, LpvModel};
use std::process::{Command, Output};

fn lpvsid(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lpvsid")).args(args).output().expect("the binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A first-order LTI model x⁺ = a x + u, y = x.
fn first_order(a: f64) -> LpvModel {
    let m = |v: f64| Mat::from_fn(1, 1, |_, _| v);
    LpvModel::new(vec![m(a)], vec![m(1.0)], vec![m(1.0)], vec![m(0.0)], vec![m(0.0)]).unwrap()
}

/// 500 samples of a constant input with outputs of magnitude 1.
fn unit_data() -> Dataset {
    let u = Mat::from_fn(1, 500, |_, _| 1.0);
    let y = Mat::from_fn(1, 500, |_, k| (k as f64 * 0.1).sin());
    Dataset::new(u, y, None).unwrap()
}

#[test]
fn unstable_and_divergent_models_are_not_scored() {
    let data = unit_data();
    // |λ| = 1.02: unstable; its simulation grows as 1.02^k (to ~4e5 here).
    let v = validate(&first_order(1.02), &data, Loop::Open).unwrap();
    assert!(matches!(v.problems[0], Problem::Unstable { max_abs, sample: 0 } if (max_abs - 1.02).abs() < 1e-12), "{:?}", v.problems);
    assert_eq!(
        v.explanation().unwrap(),
        "the model is unstable in open loop on these data (frozen max |λ| = 1.020000 at sample 0); this VAF is not meaningful"
    );
    // An integrator (|λ| = 1 exactly) passes the frozen check, but its
    // open-loop simulation of a constant input ramps to 499: divergent.
    let v = validate(&first_order(1.0), &data, Loop::Open).unwrap();
    assert_eq!(v.problems.len(), 1, "{:?}", v.problems);
    assert!(v.explanation().unwrap().starts_with("the model's open-loop simulation diverges (|ŷ1| reaches 4.990e2, 499 times the data's largest |y1|; frozen max |λ| = 1.000000)"), "{:?}", v.explanation());
    // A stable model is scored (its VAF is poor but meaningful: no problem).
    let v = validate(&first_order(0.5), &data, Loop::Open).unwrap();
    assert!(v.problems.is_empty() && v.explanation().is_none());
    assert!((v.spectral_radius.0 - 0.5).abs() < 1e-15);

    // The CLI refuses with the one line and exit 2, unless asked.
    let csv = temp_file("val-unit.csv", "");
    data.write_csv(&csv).unwrap();
    let model = temp_file("val-unstable.json", "");
    first_order(1.02).save(&model).unwrap();
    let o = lpvsid(&["validate", "--model", model.to_str().unwrap(), "--data", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty());
    assert_eq!(
        text(&o.stderr).trim(),
        "lpvsid: the model is unstable in open loop on these data (frozen max |λ| = 1.020000 at sample 0); this VAF is not meaningful: validate in closed loop with the experiment's controller (--closed-loop controller.json, which `lpvsid generate` writes for closed-loop cases), or pass --score-anyway to print it regardless"
    );
    let o = lpvsid(&["validate", "--model", model.to_str().unwrap(), "--data", csv.to_str().unwrap(), "--score-anyway", "--json"]);
    assert!(o.status.success());
    assert!(text(&o.stderr).starts_with("warning: the model is unstable in open loop"));
    let j: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).unwrap();
    assert_eq!(j["meaningful"], false);
    assert_eq!(j["vaf"][0], 0.0);

    // simulate writes the growing outputs with a warning, and refuses (and
    // writes nothing) once the simulation is no longer finite.
    let sim = temp_file("val-sim.csv", "");
    let _ = std::fs::remove_file(&sim);
    let o = lpvsid(&["simulate", "--model", model.to_str().unwrap(), "--data", csv.to_str().unwrap(), "--out", sim.to_str().unwrap()]);
    assert!(o.status.success());
    assert!(text(&o.stderr).starts_with("warning: the model is unstable in open loop on these data (frozen max |λ| = 1.020000 at sample 0): the simulated outputs grow without bound (largest |ŷ| = "), "{}", text(&o.stderr));
    std::fs::remove_file(&sim).unwrap();
    first_order(1e200).save(&model).unwrap();
    let o = lpvsid(&["simulate", "--model", model.to_str().unwrap(), "--data", csv.to_str().unwrap(), "--out", sim.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(text(&o.stderr).trim(), "lpvsid: simulation diverged at sample 2: the model is unstable on these data");
    assert!(!sim.exists(), "nothing is written");
    let o = lpvsid(&["validate", "--model", model.to_str().unwrap(), "--data", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).starts_with("lpvsid: the model is unstable in open loop on these data (frozen max |λ| = 1.000e200"),
        "{}",
        text(&o.stderr)
    );
}

/// `generate` writes the closed-loop validation run's controller and
/// excitation; the true turbine validated through them reproduces the
/// recorded outputs (VAF 100 % to f64 rounding of 3500 samples of a loop
/// with a pole at 0.99911, as in tests/wind_turbine.rs). `--run R` writes
/// the data of run R of a study.
#[test]
fn generate_writes_the_closed_loop_and_validate_uses_it() {
    let scratch = tempfile::tempdir().unwrap();
    let dir = scratch.path().join("generated");
    let d = dir.to_str().unwrap();
    let o = lpvsid(&["generate", "--case", "wind-turbine", "--samples", "3500", "--seed", "2", "--run", "5", "--out", d]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).starts_with(&format!("wind-turbine: 3500 samples (run 5 of master seed 2) written to {d}: train.csv, validation.csv, true-model.json, validation-reference.csv, controller.json")), "{}", text(&o.stdout));
    let exp = lpvsid::study::Case::WindTurbine.generate(3500, None, lpvsid::study::run_seed(2, 5)).unwrap();
    let read = |name: &str| Dataset::read_csv(&dir.join(name), &Default::default()).unwrap().data;
    assert_eq!(read("validation.csv").y(), exp.validation.y(), "the data of run 5 of the study");
    let feedback = lpvsid::validate::Feedback::load(&dir.join("controller.json")).unwrap();
    assert_eq!(&feedback.gain, exp.validation_feedback.as_ref().unwrap());
    let (model, val, ctl, refr) = (
        format!("{d}/true-model.json"),
        format!("{d}/validation.csv"),
        format!("{d}/controller.json"),
        format!("{d}/validation-reference.csv"),
    );
    for extra in [vec!["--reference", refr.as_str()], vec![]] {
        let mut args = vec!["validate", "--model", &model, "--data", &val, "--closed-loop", &ctl, "--json"];
        args.extend(extra);
        let o = lpvsid(&args);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let j: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).unwrap();
        assert_eq!(j["closed_loop"], true);
        assert!(j["vaf"].as_array().unwrap().iter().all(|v| v.as_f64().unwrap() > 100.0 - 1e-9), "{j}");
    }
    // A reference of the wrong length is refused, naming the file.
    let short = temp_file("val-short-ref.csv", "r1,r2,r3,r4\n1,2,3,4\n");
    let o = lpvsid(&["validate", "--model", &model, "--data", &val, "--closed-loop", &ctl, "--reference", short.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("val-short-ref.csv: reference samples: expected 3500"), "{}", text(&o.stderr));
    // Open-loop cases write no controller.
    let o = lpvsid(&["generate", "--case", "verdult", "--samples", "300", "--out", &format!("{d}-verdult")]);
    assert!(o.status.success());
    assert!(!std::path::Path::new(&format!("{d}-verdult/controller.json")).exists());
}

/// 30 samples for p = f = 3 on Verdult's system: 422 regressor rows against
/// 25 equations, and a realisation with 36 parameters per state row against
/// 24 equations. identify warns with the numbers; an unwritable --out is
/// reported before any work.
#[test]
fn identify_warns_when_underdetermined_and_checks_out_first() {
    let exp = lpvsid::cases::Verdult::builtin().generate(30, Some(40.0), 2).unwrap();
    let train = temp_file("val-30.csv", "");
    exp.train.write_csv(&train).unwrap();
    let out = temp_file("val-30.json", "");
    let o = lpvsid(&[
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
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let err = text(&o.stderr);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines, [
        "warning: the predictor regression is underdetermined: 422 parameters per output against 25 equations (16.9× as many), with no regularisation; its minimum-norm solution fits the noise: use more samples, a smaller past window, or Tikhonov regularisation",
        "warning: the realisation's state equation is underdetermined: 36 parameters per row against 24 equations: the model is not determined by these data; use more samples or a lower order",
    ]);
    // 1000 samples: no warning.
    let exp = lpvsid::cases::Verdult::builtin().generate(1000, Some(40.0), 2).unwrap();
    exp.train.write_csv(&train).unwrap();
    let o = lpvsid(&[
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
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success() && o.stderr.is_empty(), "{}", text(&o.stderr));
    let o = lpvsid(&[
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
        "--out",
        "/nonexistent-dir/m.json",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty(), "nothing ran: {}", text(&o.stdout));
    assert_eq!(text(&o.stderr).trim(), "lpvsid: /nonexistent-dir/m.json: cannot write: directory /nonexistent-dir does not exist");
}
