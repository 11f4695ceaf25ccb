//! `--scale` (`Common::scale`): identification on unit-variance channels,
//! the model returned in the data's units. Rescaling a channel of the data
//! (input, output or scheduling) then changes nothing but the model's
//! units: the frozen frequency responses transform as H → S_y H S_u⁻¹ at
//! the correspondingly scaled µ, and the VAFs are unchanged.

use faer::Mat;
use lpvsid::cases::Verdult;
use lpvsid::identify::LpvParams;
use lpvsid::identify::{identify, Order};
use lpvsid::score::vaf;
use lpvsid::solve::Regularisation;
use lpvsid::Dataset;

/// The scheduling channels' factors (the first, µ = 1, stays).
const SM: [f64; 4] = [1.0, 3.0, 0.5, 1.0];

fn rescaled(d: &Dataset, su: &[f64], sy: &[f64]) -> Dataset {
    let u = Mat::from_fn(d.inputs(), d.samples(), |i, k| d.u()[(i, k)] * su[i]);
    let y = Mat::from_fn(d.outputs(), d.samples(), |i, k| d.y()[(i, k)] * sy[i]);
    let mu = Mat::from_fn(d.scheduling(), d.samples(), |i, k| d.mu()[(i, k)] * SM[i]);
    Dataset::new(u, y, Some(mu)).unwrap()
}

/// Tolerances: the scaled problems differ only by the rounding of x·s/std(x·s)
/// against x/std(x) (a few ulps), which the identification amplifies by the
/// conditioning of its solves; 1e-6 relative on H and 1e-6 points of VAF
/// leave room for that and would catch any wrong unscaling (which is off by
/// the factors 1e4 and 1e-3 themselves).
#[test]
fn scaled_identification_is_unit_invariant() {
    let exp = Verdult::builtin().generate(1000, Some(40.0), 5).unwrap();
    let opts = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV).scale(true);
    let (su, sy) = ([1.0, 1e-3], [1e4, 1.0, 1.0]);
    let a = identify(&exp.train, &opts).unwrap().model;
    let b = identify(&rescaled(&exp.train, &su, &sy), &opts).unwrap().model;
    let va = vaf(exp.validation.y(), a.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
    let val_b = rescaled(&exp.validation, &su, &sy);
    let vb = vaf(val_b.y(), b.simulate(&val_b, None).unwrap().as_ref()).unwrap();
    for (x, y) in va.iter().zip(&vb) {
        assert!((x - y).abs() < 1e-6, "{va:?} vs {vb:?}");
    }
    assert!(va.iter().all(|&v| v > 99.0), "{va:?}");
    let omega = [0.01, 0.3, 1.0, 2.5];
    let mu = [1.0, 0.3, -0.2, 0.1];
    let ha = a.frozen(&mu).unwrap().frequency_response(&omega).unwrap();
    let mu_b: Vec<f64> = mu.iter().zip(SM).map(|(m, s)| m * s).collect();
    let hb = b.frozen(&mu_b).unwrap().frequency_response(&omega).unwrap();
    for (x, y) in ha.iter().zip(&hb) {
        for i in 0..3 {
            for j in 0..2 {
                let expect = x[(i, j)] * (sy[i] / su[j]);
                let err = (y[(i, j)] - expect).norm() / expect.norm().max(1e-300);
                assert!(err < 1e-6, "H[{i},{j}]: {} vs {}", y[(i, j)], expect);
            }
        }
    }
    // Without scaling the same rescaled data give a different (worse
    // conditioned) problem: the option is not a no-op.
    let plain = identify(&rescaled(&exp.train, &su, &sy), &opts.clone().scale(false)).unwrap().model;
    assert_ne!(plain.b()[0][(0, 0)], b.b()[0][(0, 0)]);
    assert!(a.method.as_ref().unwrap().scale);
}
