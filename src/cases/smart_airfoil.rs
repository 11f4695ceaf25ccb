//! The 'smart' airfoil case study of thesis §4.9: plunge and pitch of a 2-D
//! airfoil with a trailing-edge flap, quasi-steady aerodynamics, scheduled
//! by the free-stream velocity V (eq. 4.23–4.25, Table 4.4), Tustin at
//! 0.08 s, flutter above a critical V, in closed loop with a time-varying
//! state feedback. Parameters, the experiment and every reading of the text
//! are in `reference/smart-airfoil-4-9.json`.

use super::{stream, white_noise, Experiment};
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::model::{LpvModel, LtiModel};
use faer::prelude::*;
use faer::Mat;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Deserialize)]
struct Reference {
    parameters: BTreeMap<String, f64>,
    experiment: AirfoilExperiment,
}

/// A discrete state-space model (A, B, C, D).
pub type Abcd = (Mat<f64>, Mat<f64>, Mat<f64>, Mat<f64>);

/// The experiment of §4.9.3 as the reference file sets it.
#[derive(Clone, Debug, Deserialize)]
pub struct AirfoilExperiment {
    /// Sample time in seconds (0.08).
    pub sample_time_s: f64,
    /// Samples per trial (2500).
    pub samples: usize,
    /// SNR of the process and measurement noise in dB (40).
    pub snr_db: f64,
    /// Past (and future) window p of the thesis (3).
    pub past: usize,
    /// Kernel rows the thesis selects (140).
    pub selected_rows: usize,
    /// LQR state weight (Q = q I).
    pub lqr_state_weight: f64,
    /// LQR input weight (R = r).
    pub lqr_input_weight: f64,
    /// The frozen wind speeds of Fig. 4.8–4.9 (m/s).
    pub bode_wind_speeds: Vec<f64>,
}

/// The §4.9 airfoil: continuous A(V) = A1 + V A2 + V² A3, B(V) = V² B3,
/// C = [I 0], discretised per sample by the balanced Tustin transform.
#[derive(Clone, Debug)]
pub struct SmartAirfoil {
    /// A1, A2, A3 (4 × 4).
    pub a: [Mat<f64>; 3],
    /// B3 (4 × 1).
    pub b3: Mat<f64>,
    /// C1 (2 × 4).
    pub c: Mat<f64>,
    /// The experiment settings.
    pub experiment: AirfoilExperiment,
}

fn param(p: &BTreeMap<String, f64>, name: &str) -> f64 {
    *p.get(name).unwrap_or_else(|| panic!("reference/smart-airfoil-4-9.json: parameter {name}"))
}

impl SmartAirfoil {
    /// Builds the model of `reference/smart-airfoil-4-9.json`.
    pub fn builtin() -> Self {
        let file: Reference = serde_json::from_str(include_str!("../../reference/smart-airfoil-4-9.json"))
            .expect("reference/smart-airfoil-4-9.json is valid");
        let g = |n: &str| param(&file.parameters, n);
        let (b, a) = (g("b"), g("a"));
        let (kh, ka, ch, ca) = (g("k_h"), g("k_alpha"), g("c_h"), g("c_alpha"));
        let (cma, cla, cmb, clb) = (g("c_m_alpha"), g("c_l_alpha"), g("c_m_beta"), g("c_l_beta"));
        let (mw, mt, ia, xa) = (g("m_w"), g("m_t"), g("I_alpha"), g("x_alpha"));
        let (rho, sp) = (g("rho"), g("s_p"));
        let q1 = -mt * ia + mw * mw * xa * xa * b * b;
        let (q2, q3, q4, q5, q6) = (rho * b * sp * cla, rho * b * clb * sp, rho * b * b * sp * cma, rho * b * b * cmb * sp, (0.5 - a) * b);
        let mxb = mw * xa * b;
        // Rows 3 and 4 map [−L; M] through M_s⁻¹ = −(1/q1)[[I_α, −m_w x_α b], [−m_w x_α b, m_t]].
        let (r3l, r3m) = (ia / q1, mxb / q1); // row 3: coefficient of L (through −L) and of M
        let (r4l, r4m) = (-mxb / q1, -mt / q1);
        let mut a1 = Mat::<f64>::zeros(4, 4);
        a1[(0, 2)] = 1.0;
        a1[(1, 3)] = 1.0;
        a1[(2, 0)] = ia / q1 * kh;
        a1[(2, 1)] = -mxb / q1 * ka;
        a1[(2, 2)] = ia / q1 * ch;
        a1[(2, 3)] = -mxb / q1 * ca;
        a1[(3, 0)] = -mxb / q1 * kh;
        a1[(3, 1)] = mt / q1 * ka;
        a1[(3, 2)] = -mxb / q1 * ch;
        a1[(3, 3)] = mt / q1 * ca;
        let (f3, f4) = (r3l * q2 + r3m * q4, r4l * q2 + r4m * q4);
        let mut a2 = Mat::<f64>::zeros(4, 4);
        a2[(2, 2)] = f3;
        a2[(2, 3)] = f3 * q6;
        a2[(3, 2)] = f4;
        a2[(3, 3)] = f4 * q6;
        let mut a3 = Mat::<f64>::zeros(4, 4);
        a3[(2, 1)] = f3;
        a3[(3, 1)] = f4;
        let b3 = Mat::from_fn(4, 1, |i, _| match i {
            2 => r3l * q3 + r3m * q5,
            3 => r4l * q3 + r4m * q5,
            _ => 0.0,
        });
        let c = Mat::from_fn(2, 4, |i, j| if i == j { 1.0 } else { 0.0 });
        SmartAirfoil { a: [a1, a2, a3], b3, c, experiment: file.experiment }
    }

    /// The continuous (A(V), B(V)).
    pub fn continuous(&self, v: f64) -> (Mat<f64>, Mat<f64>) {
        let a = &self.a[0] + faer::Scale(v) * &self.a[1] + faer::Scale(v * v) * &self.a[2];
        (a, faer::Scale(v * v) * &self.b3)
    }

    /// The balanced Tustin model at wind speed `v` (§4.9.2): (Ad, Bd, Cd, Dd).
    pub fn discrete(&self, v: f64) -> Result<Abcd> {
        let t = self.experiment.sample_time_s;
        let (a, b) = self.continuous(v);
        let eye = Mat::<f64>::identity(4, 4);
        let minus = &eye - faer::Scale(t / 2.0) * &a;
        let plus = &eye + faer::Scale(t / 2.0) * &a;
        let lu = minus.partial_piv_lu();
        let inv = lu.solve(&eye);
        if !inv.norm_max().is_finite() {
            return Err(Error::Numerical(format!("Tustin at V = {v}: I − T/2 A is singular")));
        }
        let ad = &plus * &inv;
        let bd = faer::Scale(t.sqrt()) * (&inv * &b);
        let cd = faer::Scale(t.sqrt()) * (&self.c * &inv);
        let dd = faer::Scale(t / 2.0) * (&self.c * &inv * &b);
        Ok((ad, bd, cd, dd))
    }

    /// The exact frozen discrete model at wind speed `v` (for Bode plots).
    pub fn frozen(&self, v: f64) -> Result<LtiModel> {
        let (ad, bd, cd, dd) = self.discrete(v)?;
        let m = LpvModel::lti(ad, bd, cd, dd, Mat::zeros(4, 2))?;
        m.frozen(&[1.0])
    }

    /// The wind V_k = 5 + 3 sin(2πkT/10) + 2 cos(12πkT/10) + w_k, w white of variance 1.
    pub fn wind(&self, w: &[f64]) -> Vec<f64> {
        let t = self.experiment.sample_time_s;
        let pi = std::f64::consts::PI;
        w.iter()
            .enumerate()
            .map(|(k, wk)| 5.0 + 3.0 * (2.0 * pi * k as f64 * t / 10.0).sin() + 2.0 * (12.0 * pi * k as f64 * t / 10.0).cos() + wk)
            .collect()
    }

    /// The finite-horizon LQR gains F_k of the time-varying system along
    /// the wind record (backward Riccati recursion from P_N = Q).
    fn lqr(&self, models: &[Abcd]) -> Vec<Mat<f64>> {
        let (q, r) = (self.experiment.lqr_state_weight, self.experiment.lqr_input_weight);
        let qm = faer::Scale(q) * Mat::<f64>::identity(4, 4);
        let mut p = qm.clone();
        let mut gains = vec![Mat::zeros(1, 4); models.len()];
        for k in (0..models.len()).rev() {
            let (a, b) = (&models[k].0, &models[k].1);
            let s = r + (b.transpose() * &p * b)[(0, 0)];
            let f = faer::Scale(1.0 / s) * (b.transpose() * &p * a);
            p = &qm + a.transpose() * &p * a - (a.transpose() * &p * b) * &f;
            gains[k] = f;
        }
        gains
    }

    /// One closed-loop run; noise standard deviations per state and output.
    #[allow(clippy::too_many_arguments)] // the run's signals and settings, each named at the call
    fn simulate(
        &self,
        models: &[Abcd],
        gains: &[Mat<f64>],
        r: &[f64],
        w: &Mat<f64>,
        e: &Mat<f64>,
        sx: &[f64],
        sy: &[f64],
    ) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let n = r.len();
        let (mut u, mut y, mut xs) = (Mat::zeros(1, n), Mat::zeros(2, n), Mat::zeros(4, n));
        let mut x = Mat::<f64>::zeros(4, 1);
        for k in 0..n {
            let (ad, bd, cd, dd) = &models[k];
            let uk = r[k] - (&gains[k] * &x)[(0, 0)];
            let yk = cd * &x + faer::Scale(uk) * dd;
            u[(0, k)] = uk;
            for o in 0..2 {
                y[(o, k)] = yk[(o, 0)] + sy[o] * e[(o, k)];
            }
            xs.as_mut().col_mut(k).copy_from(x.col(0));
            x = ad * &x + faer::Scale(uk) * bd + Mat::from_fn(4, 1, |i, _| sx[i] * w[(i, k)]);
        }
        (u, y, xs)
    }

    fn run(&self, seed: u64, stream_id: u64, samples: usize, snr_db: Option<f64>) -> Result<Dataset> {
        let mut rng = stream(seed, stream_id);
        let gust = white_noise(&mut rng, 1, samples);
        let excite = white_noise(&mut rng, 1, samples);
        let w = white_noise(&mut rng, 4, samples);
        let e = white_noise(&mut rng, 2, samples);
        let v = self.wind(&(0..samples).map(|k| gust[(0, k)]).collect::<Vec<_>>());
        let models = v.iter().map(|&vk| self.discrete(vk)).collect::<Result<Vec<_>>>()?;
        let gains = self.lqr(&models);
        let r: Vec<f64> = (0..samples).map(|k| excite[(0, k)]).collect();
        let (u, y, _) = match snr_db {
            None => self.simulate(&models, &gains, &r, &w, &e, &[0.0; 4], &[0.0; 2]),
            Some(db) => {
                let (_, y0, x0) = self.simulate(&models, &gains, &r, &w, &e, &[0.0; 4], &[0.0; 2]);
                let ratio = 10f64.powf(-db / 20.0);
                let sd = |m: &Mat<f64>, i: usize| crate::score::row_variance(m.as_ref(), i).sqrt() * ratio;
                let sx: Vec<f64> = (0..4).map(|i| sd(&x0, i)).collect();
                let sy: Vec<f64> = (0..2).map(|i| sd(&y0, i)).collect();
                self.simulate(&models, &gains, &r, &w, &e, &sx, &sy)
            }
        };
        let mu = Mat::from_fn(3, samples, |i, k| v[k].powi(i as i32));
        let data = Dataset::new(u, y, Some(mu))?.with_sample_time(self.experiment.sample_time_s)?;
        if data.y().norm_max() > 1e6 {
            return Err(Error::Numerical(format!("the airfoil's closed loop diverged (|y| reached {:.1e})", data.y().norm_max())));
        }
        Ok(data)
    }

    /// The least-squares affine fit in µ = [1, V, V²] of the Tustin models
    /// over V in [0, 14] m/s (an approximation: the true system is not
    /// affine; compare frozen responses with [`SmartAirfoil::frozen`]).
    pub fn affine_fit(&self) -> Result<LpvModel> {
        let speeds: Vec<f64> = (0..=56).map(|i| i as f64 * 0.25).collect();
        let models = speeds.iter().map(|&v| self.discrete(v)).collect::<Result<Vec<_>>>()?;
        // Vandermonde least squares per entry: X(V) ≈ X0 + V X1 + V² X2.
        let vand = Mat::from_fn(3, speeds.len(), |i, j| speeds[j].powi(i as i32));
        let fit = |pick: &dyn Fn(&Abcd) -> Mat<f64>| -> Result<Vec<Mat<f64>>> {
            let (rows, cols) = {
                let m = pick(&models[0]);
                (m.nrows(), m.ncols())
            };
            let target = Mat::from_fn(rows * cols, speeds.len(), |e, j| pick(&models[j])[(e % rows, e / rows)]);
            let theta = crate::linalg::lstsq_rows(vand.as_ref(), target.as_ref(), "affine fit of the airfoil")?.theta;
            Ok((0..3).map(|i| Mat::from_fn(rows, cols, |r, c| theta[(c * rows + r, i)])).collect())
        };
        let mut m = LpvModel::new(
            fit(&|x| x.0.clone())?,
            fit(&|x| x.1.clone())?,
            fit(&|x| x.2.clone())?,
            fit(&|x| x.3.clone())?,
            vec![Mat::zeros(4, 2)],
        )?;
        m.sample_time = Some(self.experiment.sample_time_s);
        Ok(m)
    }

    /// Closed-loop identification data (process and measurement noise at
    /// `snr_db`) and a fresh noise-free closed-loop validation run.
    pub fn generate(&self, samples: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        let train = self.run(seed, 0, samples, snr_db)?;
        let validation = self.run(seed, 1, samples, None)?;
        Ok(Experiment { train, validation, truth: self.affine_fit()?, noise_std: vec![], validation_feedback: None })
    }
}
