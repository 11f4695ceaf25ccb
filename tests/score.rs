//! VAF and SNR exactly as the thesis defines them (eq. 2.5, §3.8.1).

use faer::Mat;
use lpvsid::score::{eigenvalue_errors, snr_db, vaf};

fn row(v: &[f64]) -> Mat<f64> {
    Mat::from_fn(1, v.len(), |_, k| v[k])
}

#[test]
fn vaf_follows_the_variance_definition() {
    let y = row(&[1.0, 2.0, 3.0, 4.0, 2.0]);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(close(vaf(y.as_ref(), y.as_ref()).unwrap()[0], 100.0));
    // A constant offset has no variance: the thesis's VAF ignores it.
    let shifted = Mat::from_fn(1, 5, |_, k| y[(0, k)] + 3.0);
    assert!(close(vaf(y.as_ref(), shifted.as_ref()).unwrap()[0], 100.0));
    // ŷ = y/2: var(y/2)/var(y) = 1/4, VAF = 75 %.
    let half = Mat::from_fn(1, 5, |_, k| 0.5 * y[(0, k)]);
    assert!(close(vaf(y.as_ref(), half.as_ref()).unwrap()[0], 75.0));
    // ŷ = −y: 1 − 4 < 0, clipped to 0.
    let neg = Mat::from_fn(1, 5, |_, k| -y[(0, k)]);
    assert_eq!(vaf(y.as_ref(), neg.as_ref()).unwrap()[0], 0.0);
    assert!(vaf(y.as_ref(), row(&[1.0]).as_ref()).is_err());
}

#[test]
fn snr_is_ten_log_variance_ratio() {
    let s = row(&[1.0, -1.0, 2.0, -2.0]);
    let n = Mat::from_fn(1, 4, |_, k| 0.1 * s[(0, k)]);
    assert!((snr_db(s.as_ref(), n.as_ref()).unwrap()[0] - 20.0).abs() < 1e-12);
}

#[test]
fn eigenvalue_pairing_is_order_free() {
    use faer::c64;
    let t = [c64::new(0.5, 0.1), c64::new(0.5, -0.1), c64::new(-0.3, 0.0)];
    let e = [c64::new(-0.3, 0.0), c64::new(0.5, -0.1), c64::new(0.51, 0.1)];
    let err = eigenvalue_errors(&e, &t).unwrap();
    assert!(err[1] == 0.0 && err[2] == 0.0);
    assert!((err[0] - 0.01 / (0.26f64).sqrt()).abs() < 1e-12);
}
