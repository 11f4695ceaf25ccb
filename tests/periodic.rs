//! Periodic-scheduling identification (thesis chapter 3, issue #5): the
//! §3.8.1 and §3.8.2 examples, Theorem 3.1 against Theorem 3.2,
//! almost-periodic grouping and the bad-input errors.

use faer::Mat;
use lpvsid::cases::{Flapping, Mimo3, Mimo3Scheduling};
use lpvsid::identify::{fit, identify, Basis, CcaForm, Method, Order};
use lpvsid::identify::{Params, PeriodicParams, Setting};
use lpvsid::score::vaf;
use lpvsid::study::run_seed;
use lpvsid::{Dataset, Error, LpvModel};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Validation VAF per output; a model that diverges on the validation data scores 0.
fn validation_vaf(model: &LpvModel, data: &Dataset) -> Vec<f64> {
    match model.simulate(data, None) {
        Ok(y) => vaf(data.y(), y.as_ref()).unwrap(),
        Err(_) => vec![0.0; data.outputs()],
    }
}

/// Mean absolute eigenvalue error of the local A_i against the truth, each
/// estimated eigenvalue paired with the nearest unused true one.
fn mean_abs_eig_error(model: &LpvModel, truth: &LpvModel) -> f64 {
    let (est, tru) = (model.local_eigenvalues().unwrap(), truth.local_eigenvalues().unwrap());
    let mut errs = Vec::new();
    for (e, t) in est.iter().zip(&tru) {
        let mut used = vec![false; t.len()];
        for z in e {
            let (j, d) = t
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .map(|(j, w)| (j, (z - w).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            used[j] = true;
            errs.push(d);
        }
    }
    mean(&errs)
}

fn flapping_opts(method: Method) -> PeriodicParams {
    PeriodicParams::new(method.variant(), 8, 8).order(Order::Fixed(2)).period(Flapping::PERIOD)
}

/// §3.8.1: Π = 500 periods of 10, p = f = 8, 10 dB, 20 seeded runs per
/// method. The thesis shows the VAF histogram (Fig. 3.4) and the eigenvalue
/// scatter (Fig. 3.3); the PBSID toolbox reached 71 % on one data set. The
/// bound is the issue's: median validation VAF ≥ 70 %. The thesis's CCA
/// alone cannot fix the basis for this system (condition 3.19 fails): with
/// `--basis cca` the median is far lower, which this test also checks, so
/// that the refinement is shown to be what makes the difference.
#[test]
fn flapping_3_8_1_at_10_db() {
    let system = Flapping::builtin();
    for method in [Method::PeriodicPbsid, Method::PeriodicPbsidOpt] {
        let (mut vafs, mut eig, mut cca_vafs) = (Vec::new(), Vec::new(), Vec::new());
        let mut cca_flagged = 0;
        for run in 0..20 {
            let exp = system.generate(5000, Some(10.0), run_seed(381, run)).unwrap();
            let id = identify(&exp.train, &flapping_opts(method)).unwrap();
            let v = validation_vaf(&id.model, &exp.validation)[0];
            // Issue #17: a run below 90 % must say so; a good one (≥ 95 %)
            // must not. Between the two the check may go either way: it
            // judges the fit on noisy identification data (attainable 91 %
            // at 10 dB) against a share of 0.92, with run-to-run spread.
            let doubt = id.basis_doubt();
            assert!(v >= 90.0 || doubt.is_some(), "{method}, run {run} (seed 381): VAF {v:.2} % and not flagged");
            assert!(v < 95.0 || doubt.is_none(), "{method}, run {run} (seed 381): VAF {v:.2} % but flagged: {doubt:?}");
            vafs.push(v);
            eig.push(mean_abs_eig_error(&id.model, &exp.truth));
            let cca = identify(&exp.train, &flapping_opts(method).basis(Basis::Cca));
            // The CCA basis alone is the deliberately wrong one here (≈ 0 %): the flag must fire.
            if let Ok(cca) = &cca {
                let vc = validation_vaf(&cca.model, &exp.validation)[0];
                assert!(vc >= 90.0 || cca.basis_doubt().is_some(), "{method}, run {run}: CCA basis at {vc:.2} % not flagged");
                cca_flagged += usize::from(cca.basis_doubt().is_some());
            }
            cca_vafs.push(cca.map_or(0.0, |id| validation_vaf(&id.model, &exp.validation)[0]));
        }
        println!("{method}: CCA basis flagged in {cca_flagged} of 20 runs");
        let (med, med_cca) = (median(vafs.clone()), median(cca_vafs.clone()));
        println!(
            "{method}: validation VAF median {med:.2} %, mean {:.2} %, min {:.2} %, max {:.2} %; mean abs eigenvalue error {:.4} (median {:.4}); CCA only: median VAF {med_cca:.2} %",
            mean(&vafs),
            vafs.iter().copied().fold(f64::MAX, f64::min),
            vafs.iter().copied().fold(0.0, f64::max),
            mean(&eig),
            median(eig.clone())
        );
        assert!(med >= 70.0, "{method}: median VAF {med:.2} < 70 (runs: {vafs:?})");
        assert!(med_cca < med - 20.0, "{method}: the CCA basis alone gave median {med_cca:.2} vs {med:.2} refined");
    }
}

/// Noise-free §3.8.1: the intersection of Theorem 3.1 is larger than n —
/// the (n+1)-th canonical correlation is 1 to within 1e-5 (the truncation of
/// the predictor after p = 8 samples, not noise) — and the refined basis
/// still recovers the system: the misfit of the local models to one LPV
/// model falls by more than 1000× from the CCA's basis and the validation
/// VAF exceeds 99.9 %.
#[test]
fn flapping_noise_free_ambiguous_intersection_is_resolved() {
    let exp = Flapping::builtin().generate(5000, None, 3).unwrap();
    let opts = flapping_opts(Method::PeriodicPbsidOpt).basis(Basis::Refined);
    let proj = fit(&exp.train, &opts).unwrap();
    let report = proj.periodic_report(2).unwrap().unwrap();
    println!(
        "noise-free: canonical correlations {:?}, misfit CCA {:.3e}, refined {:.3e}",
        report.canonical_correlations, report.misfit_cca, report.misfit_refined
    );
    assert!(report.canonical_correlations[2] > 1.0 - 1e-5, "third correlation {}", report.canonical_correlations[2]);
    assert!(report.misfit_refined < 1e-3 * report.misfit_cca, "{report:?}");
    let model = proj.realise(2).unwrap();
    let v = validation_vaf(&model, &exp.validation)[0];
    assert!(v > 99.9, "VAF {v}");
}

fn mimo3_opts(method: Method, nu2: f64) -> PeriodicParams {
    PeriodicParams::new(method.variant(), 7, 7).order(Order::Fixed(3)).period(Mimo3::PERIOD).nu2(nu2)
}

/// Mean validation VAF per output over `runs` seeded runs (in parallel; the
/// runs are independent and each seed fixed, so the result is too).
fn mimo3_study(which: Mimo3Scheduling, opts: &PeriodicParams, runs: u64) -> Vec<f64> {
    use rayon::prelude::*;
    let system = Mimo3::builtin();
    let vafs: Vec<Vec<f64>> = (0..runs)
        .into_par_iter()
        .map(|run| {
            let exp = system.generate_with(which, 18000, Some(30.0), run_seed(382, run)).unwrap();
            identify(&exp.train, opts).map_or(vec![0.0; 2], |id| validation_vaf(&id.model, &exp.validation))
        })
        .collect();
    (0..2).map(|i| mean(&vafs.iter().map(|r| r[i]).collect::<Vec<_>>())).collect()
}

/// §3.8.2 with µ_{k,2}, ν2 = 1e-4 (the thesis's choice), Π = 1000 periods of
/// 18, p = f = 7, 30 dB, validated on the NON-periodic scheduling: mean
/// validation VAF ≥ 95 % on both outputs over 50 runs (the thesis's count
/// for Fig. 3.5), periodic PBSID with the default options (basis auto).
/// Measured: 99.84 / 99.85 % since `--basis auto` also weighs the
/// alternating-least-squares refinement (95.3 / 96.7 % with the CCA
/// candidates and Levenberg–Marquardt alone; 95.7 / 97.6 % with the CCA
/// basis only). Periodic PBSIDopt, the case's default method, measured
/// 98.5 / 98.3 % over 20 runs (it was ≈ 24 % before the ALS candidate: with
/// p = 7 its truncation hurts some phases, and the LM basis did not cope).
#[test]
fn mimo3_3_8_2_mu2_nu2_1e4() {
    let m = mimo3_study(Mimo3Scheduling::Mu2, &mimo3_opts(Method::PeriodicPbsid, 1e-4), 50);
    println!("mimo3 µ_k,2, ν2 = 1e-4, periodic-pbsid, 50 runs: mean VAF {m:?}");
    assert!(m.iter().all(|&v| v >= 95.0), "mean VAF {m:?}");
}

/// The printed µ_{k,1} cannot be the thesis's experiment: with the printed
/// matrices the system is periodically unstable along it (the product of
/// A(µ_k) over one period has spectral radius > 1, measured 1.082), so its
/// data grow without bound. Its companion for Fig. 3.5 is
/// [`Mimo3Scheduling::Mu1Centred`].
#[test]
fn printed_mu1_is_periodically_unstable() {
    let system = Mimo3::builtin().system;
    let rho_over_period = |which| {
        let mu = Mimo3::scheduling(which, Mimo3::PERIOD);
        let mut phi = Mat::<f64>::identity(3, 3);
        for k in 0..Mimo3::PERIOD {
            let a = Mat::from_fn(3, 3, |i, j| (0..2).map(|s| mu[(s, k)] * system.a()[s][(i, j)]).sum::<f64>());
            phi = &a * &phi;
        }
        lpvsid::linalg::eigenvalues(phi.as_ref()).unwrap().iter().map(|e| e.norm()).fold(0.0, f64::max)
    };
    let (mu1, mu2, centred) =
        (rho_over_period(Mimo3Scheduling::Mu1), rho_over_period(Mimo3Scheduling::Mu2), rho_over_period(Mimo3Scheduling::Mu1Centred));
    println!("spectral radius of the one-period transition: µ_k,1 {mu1:.4}, µ_k,2 {mu2:.3e}, µ_k,1 centred {centred:.3e}");
    assert!(mu1 > 1.0, "µ_k,1: {mu1}");
    assert!(mu2 < 1.0 && centred < 1.0, "µ_k,2: {mu2}, centred: {centred}");
}

/// Fig. 3.5's message — a periodic scheduling of small amplitude needs much
/// more CCA regularisation than a wide one — on µ_{k,1}'s amplitude (0.2)
/// around 0.5 (see [`printed_mu1_is_periodically_unstable`]). With the
/// thesis's CCA basis (`--basis cca`, so that ν2 is the only thing that
/// differs) over 20 runs: the small-amplitude scheduling fails at ν2 = 1e-4
/// (measured mean 40.7 / 37.1 %) and identifies at ν2 = 1e-1 (97.7 / 97.7 %),
/// while µ_{k,2} does the opposite (96.1 / 97.8 % at 1e-4, 54.5 / 69.3 % at
/// 1e-1, same 20 runs). Bounds: 30 points between the two ν2 for the small
/// amplitude (measured 57 / 61) and 20 for µ_{k,2} (measured 42 / 29), twice
/// the ±10-point standard error of a 20-run mean at the measured spreads
/// (std 16–45 points).
#[test]
fn mimo3_small_amplitude_needs_a_larger_nu2() {
    let cca = |nu2| mimo3_opts(Method::PeriodicPbsid, nu2).basis(Basis::Cca);
    let small_lo = mimo3_study(Mimo3Scheduling::Mu1Centred, &cca(1e-4), 20);
    let small_hi = mimo3_study(Mimo3Scheduling::Mu1Centred, &cca(1e-1), 20);
    let wide_lo = mimo3_study(Mimo3Scheduling::Mu2, &cca(1e-4), 20);
    let wide_hi = mimo3_study(Mimo3Scheduling::Mu2, &cca(1e-1), 20);
    println!("mean VAF, amplitude 0.2: {small_lo:?} at ν2 = 1e-4, {small_hi:?} at 1e-1; µ_k,2: {wide_lo:?} at 1e-4, {wide_hi:?} at 1e-1");
    for o in 0..2 {
        assert!(
            small_hi[o] > 90.0 && small_hi[o] > small_lo[o] + 30.0,
            "amplitude 0.2, output {o}: {small_hi:?} (1e-1) vs {small_lo:?} (1e-4)"
        );
        assert!(wide_lo[o] > wide_hi[o] + 20.0, "µ_k,2, output {o}: {wide_lo:?} (1e-4) vs {wide_hi:?} (1e-1)");
    }
}

/// Theorem 3.1 (explicit M, q = Σ 2^j = 510 columns) and Theorem 3.2 (kernel
/// Θ) pose the same intersection: as ν → 0 the canonical correlations agree.
/// With ν2 > 0 they differ by the regularisation itself (ν2 I is added to
/// MᵀM in one and to ΘᵀΘ = M MᵀM Mᵀ in the other), so the comparison uses
/// ν1 = 1e-12, ν2 = 1e-9 and allows 1e-6 (the bias of that ν2 against the
/// smallest retained eigenvalues, not rounding). The same holds for the
/// constant-A forms (`--constant-a`: one µ factor per row block, q = l f m).
#[test]
fn explicit_m_and_kernel_theta_agree() {
    let exp = Flapping::builtin().generate(5000, Some(20.0), 5).unwrap();
    for constant_a in [false, true] {
        let report = |cca| {
            fit(&exp.train, &flapping_opts(Method::PeriodicPbsidOpt).cca(cca).constant_a(constant_a).basis(Basis::Cca).nu1(1e-12).nu2(1e-9))
                .unwrap()
                .periodic_report(2)
                .unwrap()
                .unwrap()
        };
        let (k, e) = (report(CcaForm::Kernel), report(CcaForm::Explicit));
        println!("constant A {constant_a}: kernel {:?}\nexplicit {:?}", k.canonical_correlations, e.canonical_correlations);
        for (a, b) in k.canonical_correlations.iter().zip(&e.canonical_correlations) {
            assert!((a - b).abs() < 1e-6, "constant A {constant_a}: {a} vs {b}");
        }
    }
}

/// Almost-periodic grouping (§3.7.1): scheduling perturbed by up to 1e-4
/// (a rotor-speed jitter) is refused as periodic, with the sample named;
/// with `--almost-periodic 1e-3` every window joins its phase, and the model
/// validates as well as on the exact data (within 1 point: the perturbation
/// is 1e-4 of the scheduling, far below the 10 dB noise). A tolerance below
/// the jitter leaves the phases too small, and that is refused by name.
#[test]
fn almost_periodic_grouping() {
    let exp = Flapping::builtin().generate(5000, Some(10.0), 8).unwrap();
    let mu = exp.train.mu();
    let jitter = Mat::from_fn(mu.nrows(), mu.ncols(), |i, k| if i == 0 { 1.0 } else { mu[(i, k)] + 1e-4 * ((k as f64) * 0.7).sin() });
    let jittered = exp.train.with_scheduling(jitter).unwrap();
    let opts = flapping_opts(Method::PeriodicPbsidOpt);
    let err = identify(&jittered, &opts).unwrap_err().to_string();
    assert!(err.contains("`period`") && err.contains("not periodic") && err.contains("sample"), "{err}");
    let almost = opts.clone().almost_periodic(1e-3);
    let id = identify(&jittered, &almost).unwrap();
    let report = id.projection.periodic_report(2).unwrap().unwrap();
    assert_eq!(report.unassigned, 0);
    assert_eq!(report.groups.iter().sum::<usize>(), 5000 - 16 + 1);
    let exact = identify(&exp.train, &opts).unwrap();
    let (a, b) = (validation_vaf(&id.model, &exp.validation)[0], validation_vaf(&exact.model, &exp.validation)[0]);
    println!("almost-periodic VAF {a:.3} vs exact {b:.3}");
    assert!((a - b).abs() < 1.0, "{a} vs {b}");
    let err = identify(&jittered, &opts.clone().almost_periodic(1e-6)).unwrap_err().to_string();
    assert!(err.contains("`almost_periodic`") && err.contains("phase") && err.contains("matched only"), "{err}");
}

/// Bad input: too few periods, ν ≤ 0, periodic options on other methods,
/// missing period.
#[test]
fn periodic_bad_input() {
    let exp = Flapping::builtin().generate(5000, Some(10.0), 9).unwrap();
    let short = Flapping::builtin().generate(150, Some(10.0), 9).unwrap();
    let opts = flapping_opts(Method::PeriodicPbsid);
    match identify(&short.train, &opts) {
        Err(Error::TooFewSamples { samples, minimum, reason, .. }) => {
            assert_eq!(samples, 150);
            assert!(minimum > 150 && reason.contains("periods of 10 samples"), "{reason}");
        }
        other => panic!("expected TooFewSamples, got {other:?}"),
    }
    for (nu1, nu2, name) in [(0.0, 1e-4, "`nu1`"), (1e-10, -1.0, "`nu2`"), (1e-10, f64::NAN, "`nu2`")] {
        let err = identify(&exp.train, &opts.clone().nu1(nu1).nu2(nu2)).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains("positive"), "{err}");
    }
    let err = identify(&exp.train, &PeriodicParams { period: None, ..opts.clone() }).unwrap_err().to_string();
    assert!(err.contains("`period`"), "{err}");
    let err = Params::new(Method::LpvPbsidOpt, 3, 3).set(Setting::Period(10)).unwrap_err().to_string();
    assert!(err.contains("`period`") && err.contains("periodic methods"), "{err}");
    let err = identify(&exp.train, &opts.clone().period(7)).unwrap_err().to_string();
    assert!(err.contains("not periodic with period 7"), "{err}");
    // A constant A: the periodic methods only, and µ_1 must be constant to carry it.
    let err = Params::new(Method::LpvPbsidOpt, 3, 3).set(Setting::ConstantA(true)).unwrap_err().to_string();
    assert!(err.contains("`constant_a`") && err.contains("periodic methods"), "{err}");
    let d = &exp.train;
    let swapped = faer::Mat::from_fn(d.scheduling(), d.samples(), |i, k| d.mu()[(d.scheduling() - 1 - i, k)]);
    let swapped = lpvsid::Dataset::new(d.u().to_owned(), d.y().to_owned(), Some(swapped)).unwrap();
    let err = identify(&swapped, &opts.clone().constant_a(true)).unwrap_err().to_string();
    assert!(err.contains("`constant_a`") && err.contains("first scheduling column"), "{err}");
}

/// Issue #17: run 0 of `lpvsid montecarlo --case mimo3-periodic --seed 382`
/// (the case's defaults: periodic PBSIDopt, p = f = 7, ν2 = 1e-4) validated
/// at 59.8 / 40.8 % before the issue. Its refined bases have a near-singular
/// T_1 and T_8 (condition 190–900 where the other phases' stay near 10), so
/// the states T_k⁻¹ Z_k of those two phases carry amplified noise; they are
/// now left out of the realisation and the run validates at 99.7 / 99.7 %.
/// The bound is the issue's §3.8.2 acceptance, min ≥ 95 %.
#[test]
fn mimo3_seed_382_run_0_no_longer_fails() {
    let case = lpvsid::study::Case::Mimo3Periodic;
    let (samples, snr) = case.default_experiment();
    let exp = case.generate(samples, snr, run_seed(382, 0)).unwrap();
    let id = lpvsid::identify::identify(&exp.train, &case.default_params()).unwrap();
    let v = validation_vaf(&id.model, &exp.validation);
    let q = id.periodic.as_ref().and_then(|p| p.quality.clone()).expect("quality report");
    println!("validation VAF {v:?}; phases left out {:?}, largest T_k condition {:.1}", q.phases_left_out, q.transformation_condition);
    assert!(v.iter().all(|&x| x >= 95.0), "{v:?}");
    assert!(!q.phases_left_out.is_empty(), "{q:?}");
    assert!(id.basis_doubt().is_none(), "{:?}", id.basis_doubt());
}
