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

/// x̂₀ from a noise-free record of the true §4.8.1 system started at a
/// known state: the least squares is exact up to f64 rounding (its free
/// response matrix is well conditioned: the system is stable, not slow),
/// so 1e-8 relative leaves a wide margin.
#[test]
fn the_initial_state_of_a_noise_free_record_is_recovered() {
    let case = lpvsid::cases::Verdult::builtin();
    let exp = case.generate(400, None, 5).unwrap();
    let x0 = [0.7, -1.3, 2.1, 0.4];
    let y = case.system.simulate(&exp.validation, Some(&x0)).unwrap();
    let data = Dataset::new(exp.validation.u().to_owned(), y, Some(exp.validation.mu().to_owned())).unwrap();
    let e = case.system.estimate_initial_state(&data).unwrap();
    assert!(e.samples <= 400 && e.samples * 3 >= 4, "{}", e.samples);
    for (got, want) in e.x0.iter().zip(x0) {
        assert!((got - want).abs() < 1e-8 * 2.1, "x̂₀ = {:?}, x₀ = {x0:?}", e.x0);
    }
    // Fewer output values than states: one clear line, not a guess.
    let one = data.samples_range(0..1).unwrap();
    let err = case.system.estimate_initial_state(&one).unwrap_err().to_string();
    assert!(err.contains("estimating the initial state") && err.contains("at least 4"), "{err}");
}

/// A validation record that starts mid-run (the first 300 of 1000 samples
/// removed, §4.8.1 at 40 dB): from x₀ = 0 the model is blamed for the
/// transient; from the estimated x₀ it scores as on the whole record, within
/// the 0.1 points the issue asks (one seed: the bound is on this record,
/// not a Monte-Carlo spread).
#[test]
fn a_record_cut_from_the_middle_of_a_run_scores_from_the_estimated_state() {
    use lpvsid::identify::{identify, LpvParams, Order};
    use lpvsid::solve::Regularisation;
    use lpvsid::validate::validate_from;
    let exp = lpvsid::cases::Verdult::builtin().generate(1000, Some(40.0), 1).unwrap();
    let params = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV);
    let model = identify(&exp.train, &params).unwrap().model;
    let whole = validate(&model, &exp.validation, Loop::Open).unwrap().vaf;
    let cut = exp.validation.samples_range(300..1000).unwrap();
    let zero = validate(&model, &cut, Loop::Open).unwrap().vaf;
    let x0 = model.estimate_initial_state(&cut).unwrap().x0;
    let estimated = validate_from(&model, &cut, Loop::Open, Some(&x0)).unwrap().vaf;
    for i in 0..3 {
        assert!(estimated[i] > zero[i], "output {i}: {estimated:?} from x̂₀, {zero:?} from 0");
        assert!((estimated[i] - whole[i]).abs() < 0.1, "output {i}: {estimated:?} cut, {whole:?} whole");
    }
}

/// `--x0` on validate and simulate: estimate reports x̂₀ and scores from it,
/// a file gives it, and every misuse is one line naming --x0.
#[test]
fn validate_and_simulate_take_the_initial_state() {
    let case = lpvsid::cases::Verdult::builtin();
    let exp = case.generate(500, None, 9).unwrap();
    let x0 = [0.5, -1.0, 1.5, 0.25];
    let y = case.system.simulate(&exp.validation, Some(&x0)).unwrap();
    let data = Dataset::new(exp.validation.u().to_owned(), y, Some(exp.validation.mu().to_owned())).unwrap();
    let (csv, model) = (temp_file("x0-val.csv", ""), temp_file("x0-model.json", ""));
    data.write_csv(&csv).unwrap();
    case.system.save(&model).unwrap();
    let (csv, model) = (csv.to_str().unwrap(), model.to_str().unwrap());
    let vafs = |o: &Output| -> Vec<f64> {
        let j: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).unwrap();
        j["vaf"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
    };
    let zero = lpvsid(&["validate", "--model", model, "--data", csv, "--json"]);
    assert!(zero.status.success(), "{}", text(&zero.stderr));
    let est = lpvsid(&["validate", "--model", model, "--data", csv, "--json", "--x0", "estimate"]);
    assert!(est.status.success(), "{}", text(&est.stderr));
    assert!(text(&est.stderr).starts_with("initial state estimated from the first "), "{}", text(&est.stderr));
    // The true model from the true state: 100 % to f64 rounding.
    assert!(vafs(&est).iter().zip(vafs(&zero)).all(|(e, z)| *e > 100.0 - 1e-9 && *e > z), "{:?} {:?}", vafs(&est), vafs(&zero));
    let file = temp_file("x0.json", "[0.5, -1.0, 1.5, 0.25]\n");
    let out = temp_file("x0-sim.csv", "");
    let o = lpvsid(&["simulate", "--model", model, "--data", csv, "--x0", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let simulated = Dataset::read_csv(&out, &Default::default()).unwrap().data;
    let worst = (0..500)
        .flat_map(|k| (0..3).map(move |i| (i, k)))
        .map(|(i, k)| (simulated.y()[(i, k)] - data.y()[(i, k)]).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "simulate --x0 FILE starts where the file says: {worst:e}");
    let inputs_only = temp_file("x0-inputs.csv", "u1,u2,mu1,mu2,mu3,mu4\n1,0,1,0.5,0.2,0.1\n");
    let three = temp_file("x0-three.txt", "1 2 3\n");
    let bad = temp_file("x0-bad.txt", "1, 2, x, 4\n");
    let ctl = temp_file("x0-ctl.json", "{}");
    for (args, needle) in [
        (vec!["validate", "--data", csv, "--x0", three.to_str().unwrap()], "--x0: the file holds 3 numbers; the model has 4 states"),
        (vec!["validate", "--data", csv, "--x0", bad.to_str().unwrap()], "'x' is not a finite number"),
        (vec!["validate", "--data", csv, "--x0", "no-such-file"], "--x0: must be zero, estimate or a file of numbers"),
        (vec!["validate", "--data", csv, "--x0", "estimate", "--closed-loop", ctl.to_str().unwrap()], "--x0: is for open-loop validation"),
        (vec!["simulate", "--data", inputs_only.to_str().unwrap(), "--x0", "estimate", "--out", out.to_str().unwrap()], "y1"),
    ] {
        let o = lpvsid(&[&args[..], &["--model", model]].concat());
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// §4.8.1's records around an operating point (u₀ = [3, −2], y₀ = [5, 1,
/// −4] added, means 1–2× the signals' spread). As given, identify warns
/// about each such signal and the model cannot follow the offsets (it
/// validates far lower); with `offsets = estimate` the means are removed,
/// recorded exactly (the sample means, to f64 rounding of the sums) and
/// added back by simulation, and the model validates above 99.9 % on the
/// offset validation record (the original record gives 99.99 %: removing
/// the sample means, not the true operating point, leaves a small
/// residual). Simulation with offsets is simulation of the deviations plus
/// y₀, the JSON round trip keeps them, the refinement keeps them, and a
/// closed loop with F = 0 is the open-loop simulation.
#[test]
fn offsets_are_estimated_recorded_and_applied() {
    use lpvsid::identify::{identify, LpvParams, OffsetMode, Order};
    use lpvsid::solve::Regularisation;
    let exp = lpvsid::cases::Verdult::builtin().generate(1000, Some(40.0), 3).unwrap();
    let (u0, y0) = ([3.0, -2.0], [5.0, 1.0, -4.0]);
    let shift = |d: &Dataset| {
        let u = Mat::from_fn(2, d.samples(), |i, k| d.u()[(i, k)] + u0[i]);
        let y = Mat::from_fn(3, d.samples(), |i, k| d.y()[(i, k)] + y0[i]);
        Dataset::new(u, y, Some(d.mu().to_owned())).unwrap()
    };
    let (train, val) = (shift(&exp.train), shift(&exp.validation));
    let mut params = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV);
    let given = identify(&train, &params).unwrap();
    for name in ["u1", "u2", "y1"] {
        assert!(
            given.warnings.iter().any(|w| w.starts_with(&format!("{name} has a mean of")) && w.contains("`offsets = estimate`")),
            "{name}: {:?}",
            given.warnings
        );
    }
    params.common.offsets = OffsetMode::Estimate;
    let id = identify(&train, &params).unwrap();
    assert!(id.warnings.iter().all(|w| !w.contains("has a mean of")), "{:?}", id.warnings);
    let o = id.model.offsets().expect("recorded").clone();
    let mean = |m: faer::MatRef<'_, f64>, i: usize| m.row(i).iter().sum::<f64>() / m.ncols() as f64;
    for i in 0..2 {
        assert!((o.u[i] - mean(train.u(), i)).abs() <= 1e-12 * (1.0 + o.u[i].abs()), "{o:?}");
    }
    for i in 0..3 {
        assert!((o.y[i] - mean(train.y(), i)).abs() <= 1e-12 * (1.0 + o.y[i].abs()), "{o:?}");
    }
    let with = validate(&id.model, &val, Loop::Open).unwrap().vaf;
    let without = validate(&given.model, &val, Loop::Open).map(|v| v.vaf).unwrap_or(vec![0.0; 3]);
    assert!(with.iter().zip(&without).all(|(w, g)| *w > 99.9 && w - g > 1.0), "estimate {with:?}, as given {without:?}");
    // Simulation around the operating point is the deviations' simulation plus y₀.
    let bare = id.model.clone().with_offsets(None).unwrap();
    let deviations = {
        let u = Mat::from_fn(2, val.samples(), |i, k| val.u()[(i, k)] - o.u[i]);
        Dataset::new(u, val.y().to_owned(), Some(val.mu().to_owned())).unwrap()
    };
    let (a, b) = (id.model.simulate(&val, None).unwrap(), bare.simulate(&deviations, None).unwrap());
    assert!((0..3).all(|i| (0..val.samples()).all(|k| a[(i, k)] == b[(i, k)] + o.y[i])));
    let (closed, _) = id.model.simulate_closed_loop(val.u(), val.mu(), Mat::<f64>::zeros(2, 3).as_ref()).unwrap();
    let worst =
        (0..3).flat_map(|i| (0..val.samples()).map(move |k| (i, k))).map(|(i, k)| (closed[(i, k)] - a[(i, k)]).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "closed loop with F = 0 against open loop: {worst:e}");
    let back = LpvModel::from_json(&id.model.to_json()).unwrap();
    assert_eq!(back.offsets(), Some(&o));
    let settings = lpvsid::refine::RefineSettings { max_iterations: 2, ..Default::default() };
    let (refined, report) =
        id.model.refine(&train, &lpvsid::refine::RefineSettings { criterion: lpvsid::refine::Refinement::Pem, ..settings }).unwrap();
    assert_eq!(refined.offsets(), Some(&o));
    assert!(report.final_cost <= report.start_cost, "{report:?}");
    let err = bare.with_offsets(Some(lpvsid::model::Offsets { u: vec![1.0], y: vec![0.0; 3] })).unwrap_err().to_string();
    assert!(err.contains("offsets.u: 1 values, expected 2"), "{err}");
}
