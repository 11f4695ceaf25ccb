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

/// One run of the case with its defaults (N = 35 000 closed-loop samples
/// with wind; kernel LPV-PBSIDopt, 500 selected rows, scaled channels): the
/// blade root moments score at least 98 % on the wind-free validation run,
/// the thesis's lower edge (Fig. 3.9). Measured: 99.73 / 99.75 / 99.70 %.
/// This bound is weak here and the test says so: with 1 deg of pitch
/// excitation per blade the feed-through k_Mz θ_i alone explains 99.74 % of
/// each moment, and the identified model does not beat it; the tower
/// velocities (measured 17 % and 0 %) and the generator speed (31 %; the
/// thesis does not score it, it holds the integrator) are far from the
/// thesis's "satisfactory" values. Both numbers are printed.
#[test]
fn blade_root_moments_are_identified() {
    let case = Case::WindTurbine;
    let (samples, snr) = case.default_experiment();
    let exp = case.generate(samples, snr, 1).unwrap();
    let id = identify(&exp.train, &case.default_options()).unwrap();
    let v = vaf(exp.validation.y(), id.model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
    println!("validation VAF [Ω_ge, ẋ_fa, ẋ_sw, M1, M2, M3]: {v:?}");
    let d = &exp.truth.d()[0];
    let feedthrough = Mat::from_fn(6, exp.validation.samples(), |o, k| (0..4).map(|i| d[(o, i)] * exp.validation.u()[(i, k)]).sum::<f64>());
    let baseline = vaf(exp.validation.y(), feedthrough.as_ref()).unwrap();
    println!("the true feed-through D u alone: {baseline:?}");
    assert!(v[3..].iter().all(|&m| m >= 98.0), "blade root moments {v:?}");
}
