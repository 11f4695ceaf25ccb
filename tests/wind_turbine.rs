//! The §3.9 wind-turbine case (issue #6): the discretisation and the
//! controller checked on basis-free quantities, and one identification that
//! must reach the thesis's blade-root-moment VAF (Fig. 3.9: 98–100 %).

use faer::Mat;
use lpvsid::cases::WindTurbine;
use lpvsid::identify::identify;
use lpvsid::linalg::eigenvalues;
use lpvsid::score::vaf;
use lpvsid::study::Case;

/// Zero-order hold maps every continuous eigenvalue λ to e^{λT}: compared
/// as sorted moduli and arguments to 1e-12 (f64 rounding of a 14 × 14
/// exponential with entries up to ~140·0.1).
#[test]
fn zero_order_hold_maps_the_eigenvalues() {
    let wt = WindTurbine::builtin();
    let dt = wt.experiment.sample_time_s;
    let mut cont: Vec<(f64, f64)> = eigenvalues(wt.continuous_a.as_ref()).unwrap().iter().map(|l| ((l.re * dt).exp(), l.im * dt)).collect();
    let mut disc: Vec<(f64, f64)> = eigenvalues(wt.system.a()[0].as_ref()).unwrap().iter().map(|z| (z.norm(), z.im.atan2(z.re))).collect();
    let key = |v: &mut Vec<(f64, f64)>| v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.total_cmp(&b.0)));
    key(&mut cont);
    key(&mut disc);
    for (c, d) in cont.iter().zip(&disc) {
        assert!((c.0 - d.0).abs() < 1e-12 && (c.1 - d.1).abs() < 1e-12, "{cont:?} vs {disc:?}");
    }
    // The rotor integrator: one continuous eigenvalue at 0, one discrete at 1.
    assert!(disc.iter().any(|d| (d.0 - 1.0).abs() < 1e-12 && d.1.abs() < 1e-12));
}

/// The collective-pitch loop θ_c = K δΩ_ge is LTI (the azimuth parts of B
/// cancel for equal pitch on the three blades) and stable: the discrete
/// closed-loop eigenvalues lie inside the unit circle.
#[test]
fn collective_pitch_loop_is_stable() {
    let wt = WindTurbine::builtin();
    let (a, b, c) = (&wt.system.a()[0], wt.system.b(), wt.system.c());
    let k = wt.experiment.collective_pitch_gain_deg_per_rad_per_s;
    let collective = Mat::from_fn(4, 1, |i, _| if i < 3 { 1.0 } else { 0.0 });
    // The azimuth parts (µ components 2 and 3) give no collective effect.
    for part in &b[1..] {
        assert!((part * &collective).norm_max() < 1e-15 * (&b[0] * &collective).norm_max());
    }
    let closed = a + &b[0] * &collective * faer::Scale(k) * c[0].as_ref().subrows(0, 1);
    let rho = eigenvalues(closed.as_ref()).unwrap().iter().map(|z| z.norm()).fold(0.0, f64::max);
    let open = eigenvalues(a.as_ref()).unwrap().iter().map(|z| z.norm()).fold(0.0, f64::max);
    println!("spectral radius: open loop {open:.6}, closed loop {rho:.6}");
    assert!((open - 1.0).abs() < 1e-12, "the open loop has the integrator");
    assert!(rho < 1.0, "closed loop {rho}");
}

/// The validation run is closed loop; a model is validated in that loop
/// (`Experiment::validate`). The check that this is the same loop: the true
/// system under the case's feedback, driven by the excitation recovered
/// from the recorded run (r = u − F y), reproduces the recorded outputs and
/// inputs to f64 rounding (1e-9 relative: 35 000 samples of a recursion
/// with a pole at 0.99911).
#[test]
fn closed_loop_validation_reproduces_the_recorded_run() {
    let case = Case::WindTurbine;
    let exp = case.generate(3500, None, 2).unwrap();
    let f = exp.validation_feedback.as_ref().expect("the turbine is validated in closed loop");
    let r = exp.validation.u() - f * exp.validation.y();
    let (y, u) = exp.truth.simulate_closed_loop(r.as_ref(), exp.validation.mu(), f.as_ref()).unwrap();
    let rel = |a: faer::MatRef<'_, f64>, b: faer::MatRef<'_, f64>| (a - b).norm_l2() / b.norm_l2();
    assert!(rel(y.as_ref(), exp.validation.y()) < 1e-9, "outputs {}", rel(y.as_ref(), exp.validation.y()));
    assert!(rel(u.as_ref(), exp.validation.u()) < 1e-9, "inputs {}", rel(u.as_ref(), exp.validation.u()));
    // Open-loop simulation of the truth from the recorded inputs also holds
    // (the truth's integrator is exact); an identified pole at 1.001 is not.
    let open = exp.truth.simulate(&exp.validation, None).unwrap();
    assert!(rel(open.as_ref(), exp.validation.y()) < 1e-9);
}

/// One run of the case with its defaults — the thesis's periodic LPV-PBSID
/// (p = 10, f = 16, π = 35, Π = 1000 periods, N = 35 000 closed-loop samples
/// with wind), A held constant, K varying with the azimuth, channels scaled —
/// validated in closed loop on the wind-free validation run. Over the
/// README's 100-run study every run reaches the refined misfit's noise
/// floor (0.0134–0.0156) and every moment is ≥ 99.86 %; ẋ_sw spreads most
/// (82.2–99.5 %), so seed 1's bounds below would not hold for every seed.
///
/// Measured (seed 1): VAF [Ω_ge, ẋ_fa, ẋ_sw, M1, M2, M3] = 96.4, 99.5,
/// 98.2, 99.94, 99.92, 99.90 %; every true pole matched within 1.3e-3
/// (the rotor integrator, identified at 1.0013).
/// Bounds: the blade root moments ≥ 98 % (the thesis's lower edge, Fig.
/// 3.9) and above the true feed-through k_Mz θ_i alone (99.74 %, so the
/// bound is not met by D alone); the tower velocities and the generator
/// speed ≥ 90 % (the thesis calls them "satisfactory"; a 2-run study with
/// seed 7 gave ẋ_sw 92.6 and 95.4 %, Ω_ge 98.8 and 99.3 %, so the bound
/// leaves room for the wind realisation); each true
/// pole within 3e-3 of an identified one, a third of the distance between
/// the two tower pole pairs (0.9515 ± 0.2743i, 0.9600 ± 0.2769i), so the
/// modes are told apart.
#[test]
fn wind_turbine_is_identified_by_periodic_pbsid() {
    let case = Case::WindTurbine;
    let (samples, snr) = case.default_experiment();
    let exp = case.generate(samples, snr, 1).unwrap();
    let id = identify(&exp.train, &case.default_params()).unwrap();
    let v = vaf(exp.validation.y(), exp.validate(&id.model).unwrap().as_ref()).unwrap();
    println!("closed-loop validation VAF [Ω_ge, ẋ_fa, ẋ_sw, M1, M2, M3]: {v:?}");
    // Issue #17: the basis is not doubted (the rotor integrator puts the
    // one-period transition at radius ≈ 1, where the simulation checks do
    // not judge). The search over starts: the monodromy start's best root
    // for the blade mode is the wrong one on these data (0.22 ± 0.97i for
    // 0.39 ± 0.91i, 1.81× the noise floor), its second root (a start of its
    // own) the right one; the search ends within the monodromy family.
    let q = id.periodic.as_ref().and_then(|p| p.quality.clone()).expect("a periodic quality report");
    println!("basis quality: {q:?}");
    assert!(id.basis_doubt().is_none(), "{:?}", id.basis_doubt());
    let d = &exp.truth.d()[0];
    let feedthrough = Mat::from_fn(6, exp.validation.samples(), |o, k| (0..4).map(|i| d[(o, i)] * exp.validation.u()[(i, k)]).sum::<f64>());
    let baseline = vaf(exp.validation.y(), feedthrough.as_ref()).unwrap();
    println!("the true feed-through D u alone: {baseline:?}");
    for o in 3..6 {
        assert!(v[o] >= 98.0 && v[o] > baseline[o], "blade root moment {}: {} (feed-through alone {})", o - 2, v[o], baseline[o]);
    }
    assert!(v[1] >= 90.0 && v[2] >= 90.0, "tower velocities {v:?}");
    assert!(v[0] >= 90.0, "generator speed {v:?}");
    let truth = eigenvalues(exp.truth.a()[0].as_ref()).unwrap();
    let found = eigenvalues(id.model.a()[0].as_ref()).unwrap();
    let worst = truth.iter().map(|t| found.iter().map(|f| (f - t).norm()).fold(f64::INFINITY, f64::min)).fold(0.0, f64::max);
    println!("largest distance of a true pole to the nearest identified one: {worst:.2e}");
    assert!(worst < 3e-3, "true {truth:?}, identified {found:?}");
    // Fig. 3.10: the frozen Bode magnitude from the first blade's pitch to
    // the generator speed at azimuth 0 (µ = [1, 0, sin 120°]), 0.01–3.1
    // rad/sample. Measured: 0.65 dB mean |Δ|; the bound, 3 dB, leaves room
    // for the wind realisation and is far below what the kernel route gave
    // (30–50 dB). The torque → speed response is printed, not bounded: its
    // low frequencies hinge on the integrator's pole (thesis: "a large
    // variance"; measured 18 dB mean, 38 dB over the lowest decade).
    let mu = [1.0, 0.0, (2.0 * std::f64::consts::PI / 3.0).sin()];
    let w: Vec<f64> = (0..60).map(|i| 10f64.powf(-2.0 + 2.5 * i as f64 / 59.0)).filter(|&x| x < 3.1).collect();
    let hi = id.model.frozen(&mu).unwrap().frequency_response(&w).unwrap();
    let ht = exp.truth.frozen(&mu).unwrap().frequency_response(&w).unwrap();
    let mean_db = |input: usize| {
        hi.iter().zip(&ht).map(|(a, b)| (20.0 * (a[(0, input)].norm() / b[(0, input)].norm()).log10()).abs()).sum::<f64>() / w.len() as f64
    };
    println!("frozen Bode mean |Δ dB| to the generator speed: pitch 1 {:.2}, generator torque {:.2}", mean_db(0), mean_db(3));
    assert!(mean_db(0) < 3.0, "pitch → generator speed {:.2} dB", mean_db(0));
    assert!(id.model.a()[1..].iter().all(|a| a.norm_max() == 0.0), "A is held constant");

    // The library's validation in the experiment's loop gives the same
    // VAF; in open loop it refuses to score (the identified integrator
    // lies just outside the unit circle, or the drift diverges).
    use lpvsid::validate::{validate, Feedback, Loop};
    let feedback = Feedback { gain: exp.validation_feedback.clone().unwrap() };
    let closed = validate(&id.model, &exp.validation, Loop::Closed { feedback: &feedback, reference: None }).unwrap();
    assert_eq!(closed.vaf, v);
    assert!(closed.problems.is_empty());
    let open = validate(&id.model, &exp.validation, Loop::Open).unwrap();
    let why = open.explanation().expect("open-loop validation of the turbine is refused");
    println!("open loop: {why}");
    // The CLI on `generate`d data of the same seed: `validate --closed-loop`
    // scores the model at this VAF (within 0.1 points: the model's JSON
    // round trip is exact, so it is equal here); plain `validate` exits 2
    // with the one-line explanation.
    let scratch = tempfile::tempdir().unwrap();
    let dir = scratch.path().join("wt");
    let run = |args: &[&str]| std::process::Command::new(env!("CARGO_BIN_EXE_lpvsid")).args(args).output().unwrap();
    let d = dir.to_str().unwrap();
    assert!(run(&["generate", "--case", "wind-turbine", "--seed", "1", "--out", d]).status.success());
    let model = dir.join("identified.json");
    id.model.save(&model).unwrap();
    let (m, val) = (model.to_str().unwrap(), format!("{d}/validation.csv"));
    let o = run(&[
        "validate",
        "--model",
        m,
        "--data",
        &val,
        "--closed-loop",
        &format!("{d}/controller.json"),
        "--reference",
        &format!("{d}/validation-reference.csv"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    let cli: Vec<f64> = j["vaf"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!(cli.iter().zip(&v).all(|(a, b)| (a - b).abs() < 0.1), "CLI {cli:?} vs study {v:?}");
    let o = run(&["validate", "--model", m, "--data", &val]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("note: ")).collect();
    assert!(
        lines.len() == 1 && lines[0].starts_with(&format!("lpvsid: {why}: validate in closed loop with the experiment's controller")),
        "{err}"
    );
}

/// With 9 100 samples (260 periods) each phase's ARX problems of PBSID are
/// nearly square (259 window starts for up to 254 regressors), and faer's
/// SVD of one such regressor (259 × 174, phase 30 of seed 1 run 0)
/// returned NaN without an error, so `identify` failed with "SVD of Γ·K·Z
/// of phase 30". `linalg::thin_svd` now checks the factors and takes the
/// same SVD through a QR, so the identification completes. Its model is
/// poor (the generator speed and tower velocities validate at 0 %: too
/// few periods for the thesis's p = 10, f = 16), and the quality checks
/// say so: the model's one-period transition radius (≈ 0) is far from the
/// local models' (≈ 0.985).
#[test]
fn too_few_periods_give_a_doubted_model_not_a_failure() {
    let case = Case::WindTurbine;
    let exp = case.generate(9100, None, lpvsid::study::run_seed(1, 0)).unwrap();
    let id = identify(&exp.train, &case.default_params()).expect("the identification completes");
    let v = vaf(exp.validation.y(), exp.validate(&id.model).unwrap().as_ref()).unwrap();
    println!("closed-loop validation VAF: {v:?}; {:?}", id.basis_doubt());
    let doubt = id.basis_doubt().expect("the basis is doubted");
    assert!(doubt.contains("transition radius"), "{doubt}");
}

/// `--basis auto` (the command line's default) on the §3.9 data: the
/// candidates' open-loop simulations of the closed-loop identification
/// data fit the generator speed and tower velocities at 0 % whatever the
/// basis (the rotor integrator), so ranking them by that fit chose, on
/// seed 1 run 0, the CCA basis without canonical direction 5, whose model
/// has a one-period transition radius of 0.000 against the data's 1.012
/// and validates at 0 % on those three outputs. Where the data's transition
/// does not contract, the candidates are now ranked by the misfit, after
/// the radius check: the refined basis is chosen, as with `--basis
/// refined`, and the blade root moments validate ≥ 98 % (Fig. 3.9).
#[test]
fn basis_auto_is_not_fooled_by_open_loop_simulation_of_closed_loop_data() {
    use lpvsid::identify::{Basis, Params};
    let case = Case::WindTurbine;
    let (samples, snr) = case.default_experiment();
    let exp = case.generate(samples, snr, lpvsid::study::run_seed(1, 0)).unwrap();
    let Params::Periodic(p) = case.default_params() else { panic!("the turbine is a periodic case") };
    let id = identify(&exp.train, &Params::Periodic(p.basis(Basis::Auto))).unwrap();
    let v = vaf(exp.validation.y(), exp.validate(&id.model).unwrap().as_ref()).unwrap();
    let chosen = id.periodic.as_ref().map(|p| p.chosen.clone()).unwrap_or_default();
    println!("basis auto chose {chosen}; closed-loop VAF {v:?}");
    assert!(chosen.starts_with("refined"), "{chosen}");
    assert!(id.basis_doubt().is_none(), "{:?}", id.basis_doubt());
    assert!(v[3..].iter().all(|&m| m >= 98.0), "{v:?}");
}
