//! The §4.9 smart-airfoil case (issue #6): the Tustin discretisation and the
//! flutter checked on basis-free quantities, and the identified frozen-V
//! Bode magnitudes against the true ones (Fig. 4.8–4.9).

use lpvsid::cases::SmartAirfoil;
use lpvsid::identify::identify;
use lpvsid::linalg::eigenvalues;
use lpvsid::study::{run_seed, Case};

/// The balanced Tustin transform keeps the transfer function:
/// H_d(e^{jωT}) = H_c(j (2/T) tan(ωT/2)). Checked at V = 6 on six
/// frequencies to 1e-11 relative (a 4 × 4 complex solve in f64 on both
/// sides).
#[test]
fn tustin_preserves_the_transfer_function() {
    let af = SmartAirfoil::builtin();
    let t = af.experiment.sample_time_s;
    let (a, b) = af.continuous(6.0);
    let d = af.frozen(6.0).unwrap();
    for w in [0.5, 2.0, 7.0, 10.0, 20.0, 35.0] {
        let hd = d.frequency_response(&[w * t]).unwrap().remove(0);
        let s = faer::c64::new(0.0, 2.0 / t * (w * t / 2.0).tan());
        let n = 4;
        let m = faer::Mat::from_fn(n, n, |i, j| if i == j { s } else { faer::c64::new(0.0, 0.0) } - faer::c64::new(a[(i, j)], 0.0));
        let bc = faer::Mat::from_fn(n, 1, |i, _| faer::c64::new(b[(i, 0)], 0.0));
        use faer::prelude::*;
        let x = m.partial_piv_lu().solve(&bc);
        for o in 0..2 {
            let hc = x[(o, 0)]; // C = [I 0]
            assert!((hd[(o, 0)] - hc).norm() <= 1e-11 * hc.norm(), "ω = {w}, output {o}: {} vs {}", hd[(o, 0)], hc);
        }
    }
}

/// Fig. 4.6: the airfoil is stable at low wind speed and flutters by
/// V = 14 m/s (a pair of continuous poles in the right half-plane).
#[test]
fn the_airfoil_flutters_by_14_m_per_s() {
    let af = SmartAirfoil::builtin();
    let max_re = |v: f64| eigenvalues(af.continuous(v).0.as_ref()).unwrap().iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    for v in [0.0, 2.0, 6.0, 10.0] {
        assert!(max_re(v) < 0.0, "V = {v}: {}", max_re(v));
    }
    assert!(max_re(14.0) > 0.0, "V = 14: {}", max_re(14.0));
}

/// Mean absolute magnitude error in dB of the identified frozen model
/// against the exact Tustin model at wind speed `v`, over 40 frequencies
/// from 1 to 30 rad/s (the thesis's axis is 1–100 rad/s; Nyquist is 39),
/// for the flap → h (0) and flap → α (1) channels.
fn bode_error(model: &lpvsid::LpvModel, af: &SmartAirfoil, v: f64) -> [f64; 2] {
    let t = af.experiment.sample_time_s;
    let omega: Vec<f64> = lpvsid::plot::log_grid(1.0, 30.0, 40).iter().map(|w| w * t).collect();
    let truth = af.frozen(v).unwrap().frequency_response(&omega).unwrap();
    let mu: &[f64] = if model.scheduling() == 1 { &[1.0] } else { &[1.0, v, v * v] };
    let est = model.frozen(mu).unwrap().frequency_response(&omega).unwrap();
    let err = |o: usize| {
        truth.iter().zip(&est).map(|(a, b)| (20.0 * (b[(o, 0)].norm() / a[(o, 0)].norm()).log10()).abs()).sum::<f64>() / omega.len() as f64
    };
    [err(0), err(1)]
}

/// 10 seeded runs of the case's defaults (N = 2500, 40 dB process and
/// measurement noise, closed loop): the median over runs of the mean dB
/// error at each frozen V. Measured: 0.62 / 0.85 dB at V = 2, 0.78 / 1.03
/// at 6, 1.89 / 1.79 at 10, 4.67 / 3.80 at 14 (flap → h / flap → α). Bounds
/// about twice those, for the Monte-Carlo spread; at V = 14 the model
/// extrapolates (the record's wind rarely exceeds 12 m/s). That the bounds
/// can fail: an LTI model identified from the same data (no scheduling) is
/// off by 13.7 dB at V = 2 (asserted > 4).
#[test]
fn frozen_bode_follows_the_truth() {
    let af = SmartAirfoil::builtin();
    let case = Case::SmartAirfoil;
    let (samples, snr) = case.default_experiment();
    let speeds = af.experiment.bode_wind_speeds.clone();
    let errors: Vec<Vec<[f64; 2]>> = (0..10u64)
        .map(|run| {
            let exp = case.generate(samples, snr, run_seed(49, run)).unwrap();
            let id = identify(&exp.train, &case.default_params()).unwrap();
            speeds.iter().map(|&v| bode_error(&id.model, &af, v)).collect()
        })
        .collect();
    for (i, &v) in speeds.iter().enumerate() {
        let med = |o: usize| {
            let mut e: Vec<f64> = errors.iter().map(|r| r[i][o]).collect();
            e.sort_by(f64::total_cmp);
            0.5 * (e[4] + e[5])
        };
        println!("V = {v}: median mean |ΔdB| flap→h {:.2}, flap→α {:.2}", med(0), med(1));
        let bound = match v as i64 {
            0..=6 => 2.0,
            7..=10 => 3.5,
            _ => 8.0,
        };
        assert!(med(0) < bound && med(1) < bound, "V = {v}: {:.2} / {:.2} dB (bound {bound})", med(0), med(1));
    }
    let exp = case.generate(samples, snr, run_seed(49, 0)).unwrap();
    let lti = identify(&exp.train, &lpvsid::identify::LtiParams::opt(3, 3).order(lpvsid::identify::Order::Fixed(4)).scale(true)).unwrap();
    let (lo, hi) = (bode_error(&lti.model, &af, 2.0), bode_error(&lti.model, &af, 14.0));
    println!("LTI model: {lo:?} dB at V = 2, {hi:?} at V = 14");
    assert!(
        lo.iter().all(|&e| e > 4.0),
        "the LTI model must miss the V = 2 response by far more than the LPV bound, or the test means little: {lo:?} {hi:?}"
    );
}
