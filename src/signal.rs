//! Signal generation helpers for the thesis's experiments: digital
//! Butterworth low-pass design (bilinear transform with pre-warping, as in
//! the usual `butter` of MATLAB/SciPy) and a direct-form IIR filter.

use faer::c64;

/// Digital Butterworth low-pass filter of `order` with cut-off `wn` as a
/// fraction of the Nyquist frequency (0 < wn < 1). Returns (b, a) with
/// `a[0] = 1`.
pub fn butterworth_lowpass(order: usize, wn: f64) -> (Vec<f64>, Vec<f64>) {
    assert!(order >= 1 && wn > 0.0 && wn < 1.0, "Butterworth design needs order ≥ 1 and 0 < wn < 1");
    // Analog prototype poles, pre-warped cut-off (sampling frequency 2, as
    // frequencies are normalised to Nyquist), bilinear transform s → 4 (z−1)/(z+1).
    let warped = 4.0 * (std::f64::consts::PI * wn / 2.0).tan();
    let n = order as f64;
    let poles: Vec<c64> = (1..=order)
        .map(|k| {
            let theta = std::f64::consts::PI * (2.0 * k as f64 + n - 1.0) / (2.0 * n);
            c64::new(theta.cos(), theta.sin()) * warped
        })
        .collect();
    let four = c64::new(4.0, 0.0);
    let zpoles: Vec<c64> = poles.iter().map(|&p| (four + p) / (four - p)).collect();
    let denom: c64 = poles.iter().fold(c64::new(1.0, 0.0), |acc, &p| acc * (four - p));
    let gain = (c64::new(warped.powi(order as i32), 0.0) / denom).re;
    // b = gain · (z + 1)^order, a = Π (z − z_k).
    let mut b = vec![1.0];
    for _ in 0..order {
        let mut next = vec![0.0; b.len() + 1];
        for (i, &c) in b.iter().enumerate() {
            next[i] += c;
            next[i + 1] += c;
        }
        b = next;
    }
    let b = b.into_iter().map(|c| c * gain).collect();
    let mut a = vec![c64::new(1.0, 0.0)];
    for &z in &zpoles {
        let mut next = vec![c64::new(0.0, 0.0); a.len() + 1];
        for (i, &c) in a.iter().enumerate() {
            next[i] += c;
            next[i + 1] -= c * z;
        }
        a = next;
    }
    (b, a.into_iter().map(|c| c.re).collect())
}

/// Filters `x` by b(q⁻¹)/a(q⁻¹) from rest (zero initial conditions).
pub fn lfilter(b: &[f64], a: &[f64], x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; x.len()];
    for k in 0..x.len() {
        let mut acc = 0.0;
        for (i, &bi) in b.iter().enumerate() {
            if k >= i {
                acc += bi * x[k - i];
            }
        }
        for (i, &ai) in a.iter().enumerate().skip(1) {
            if k >= i {
                acc -= ai * y[k - i];
            }
        }
        y[k] = acc / a[0];
    }
    y
}
