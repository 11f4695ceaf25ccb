//! The wind-turbine case study of thesis §3.9: the 7-state rotational model
//! of a three-bladed horizontal-axis wind turbine (eq. 3.24, Table 3.2),
//! azimuth scheduling, zero-order hold at 0.1 s, in closed loop with a
//! collective-pitch controller. Parameters, the experiment and every choice
//! the text leaves open are in `reference/wind-turbine-3-9.json`.

use super::{stream, white_noise, Experiment};
use crate::data::Dataset;
use crate::error::Result;
use crate::linalg::zoh;
use crate::model::LpvModel;
use faer::Mat;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Deserialize)]
struct Reference {
    parameters: BTreeMap<String, f64>,
    experiment: ExperimentSettings,
}

/// The experiment of §3.9.2 as the reference file sets it.
#[derive(Clone, Debug, Deserialize)]
pub struct ExperimentSettings {
    /// Sample time in seconds (0.1).
    pub sample_time_s: f64,
    /// Samples per rotor revolution, the scheduling period (35).
    pub rotor_period_samples: usize,
    /// Periods Π of the identification data (1000).
    pub periods: usize,
    /// Past window p of the thesis (10).
    pub past: usize,
    /// Future window f of the thesis (16).
    pub future: usize,
    /// The thesis's method ("periodic-pbsid").
    pub method: String,
    /// Standard deviation of the per-blade pitch excitation (deg).
    pub pitch_noise_std_deg: f64,
    /// Standard deviation of the generator-torque excitation (Nm).
    pub generator_torque_noise_std_nm: f64,
    /// Standard deviation of the per-blade wind disturbance (m/s).
    pub wind_std_m_per_s: f64,
    /// Collective-pitch gain on the generator speed (deg per rad/s).
    pub collective_pitch_gain_deg_per_rad_per_s: f64,
}

/// The §3.9 wind turbine: the discrete LPV model in µ = [1, φ1, φ2] (the
/// true system of the identification), its wind-disturbance matrices and
/// the collective-pitch controller. See the reference file's `choices` for
/// what the text leaves open (the sign of the fore-aft aerodynamic damping,
/// the side-ward velocity output, the controller, the noise variances).
#[derive(Clone, Debug)]
pub struct WindTurbine {
    /// The true system: A constant (A_2 = A_3 = 0), B and C varying with
    /// the azimuth, D constant, K = 0 (the wind enters through `wind_state`
    /// and `wind_output`, not as an innovation).
    pub system: LpvModel,
    /// Wind input matrices of the state equation, one per µ component (7 × 3).
    pub wind_state: Vec<Mat<f64>>,
    /// Wind feed-through to the outputs (6 × 3, constant).
    pub wind_output: Mat<f64>,
    /// The experiment settings.
    pub experiment: ExperimentSettings,
    /// The continuous-time A of eq. (3.24a) (7 × 7), before the zero-order hold.
    pub continuous_a: Mat<f64>,
}

/// Reads `name` from the parameter table (the reference file is built in,
/// so a missing name is a programming error).
fn param(p: &BTreeMap<String, f64>, name: &str) -> f64 {
    *p.get(name).unwrap_or_else(|| panic!("reference/wind-turbine-3-9.json: parameter {name}"))
}

impl WindTurbine {
    /// Builds the model of `reference/wind-turbine-3-9.json`.
    pub fn builtin() -> Self {
        let file: Reference =
            serde_json::from_str(include_str!("../../reference/wind-turbine-3-9.json")).expect("reference/wind-turbine-3-9.json is valid");
        let p = &file.parameters;
        let g = |n: &str| param(p, n);
        let (h, r) = (g("H"), g("R"));
        let (jge, jro, kro, dro) = (g("J_ge"), g("J_ro"), g("k_ro"), g("d_ro"));
        let (mto, kto, dto) = (g("m_to"), g("k_to"), g("d_to"));
        let (hmx, hfx, hmz, hfz) = (g("h_Mx"), g("h_Fx"), g("h_Mz"), g("h_Fz"));
        let (kmx, kfx, kmz, kfz) = (g("k_Mx"), g("k_Fx"), g("k_Mz"), g("k_Fz"));
        // Continuous A (eq. 3.24 as printed, with the fore-aft aerodynamic
        // damping's sign as chosen in the reference file).
        let q1 = 81.0 * r / (32.0 * h * h) * hmz / mto - dto / mto - 3.0 * hfx / mto;
        let c = (jro + jge) / (jro * jge);
        let mut a = Mat::<f64>::zeros(7, 7);
        a[(0, 2)] = -3.0 * hmx / jro;
        a[(0, 5)] = -kro / jro;
        a[(0, 6)] = -dro / jro;
        a[(1, 2)] = 1.0;
        a[(2, 1)] = -kto / mto;
        a[(2, 2)] = q1;
        a[(3, 4)] = 1.0;
        a[(4, 2)] = -27.0 * r / (16.0 * h * h) * hfz / mto;
        a[(4, 3)] = -kto / mto;
        a[(4, 4)] = -dto / mto;
        a[(5, 6)] = 1.0;
        a[(6, 2)] = -3.0 * hmx / jro;
        a[(6, 5)] = -c * kro;
        a[(6, 6)] = -c * dro;
        // B(0) and the azimuth parts B(i+1), i = 1..3 (column i only).
        let mut b0 = Mat::<f64>::zeros(7, 4);
        for j in 0..3 {
            b0[(0, j)] = kmx / jro;
            b0[(2, j)] = kfx / mto;
            b0[(6, j)] = kmx / jro;
        }
        b0[(4, 3)] = 1.5 / h / mto;
        b0[(6, 3)] = 1.0 / jge;
        let bi = |i: usize| {
            let mut m = Mat::<f64>::zeros(7, 4);
            m[(2, i)] = 1.5 / h * kmz / mto;
            m[(4, i)] = -kfz / mto;
            m
        };
        let mut f0 = Mat::<f64>::zeros(7, 3);
        for j in 0..3 {
            f0[(0, j)] = hmx / jro;
            f0[(2, j)] = hfx / mto;
            f0[(6, j)] = hmx / jro;
        }
        let fi = |i: usize| {
            let mut m = Mat::<f64>::zeros(7, 3);
            m[(2, i)] = 1.5 / h * hmz / mto;
            m[(4, i)] = -hfz / mto;
            m
        };
        let mut c0 = Mat::<f64>::zeros(6, 7);
        c0[(0, 0)] = 1.0;
        c0[(0, 6)] = -1.0;
        c0[(1, 2)] = 1.0;
        c0[(2, 4)] = 1.0;
        for i in 0..3 {
            c0[(3 + i, 2)] = -hmz;
        }
        let ci = |i: usize| {
            let mut m = Mat::<f64>::zeros(6, 7);
            m[(3 + i, 2)] = 9.0 * r * hmz / (8.0 * h);
            m
        };
        let mut d = Mat::<f64>::zeros(6, 4);
        let mut gw = Mat::<f64>::zeros(6, 3);
        for i in 0..3 {
            d[(3 + i, i)] = kmz;
            gw[(3 + i, i)] = hmz;
        }
        // φ3 = −φ1 − φ2: the model in µ = [1, φ1, φ2] has the parts X(2) − X(4), X(3) − X(4).
        let in_mu = |x0: Mat<f64>, xi: &dyn Fn(usize) -> Mat<f64>| vec![x0, &xi(0) - &xi(2), &xi(1) - &xi(2)];
        let (ad, gamma) = zoh(a.as_ref(), file.experiment.sample_time_s).expect("the turbine's A is finite");
        let continuous_a = a;
        let disc = |v: Vec<Mat<f64>>| v.into_iter().map(|m| &gamma * &m).collect::<Vec<_>>();
        let bd = disc(in_mu(b0, &bi));
        let fd = disc(in_mu(f0, &fi));
        let cd = in_mu(c0, &ci);
        let zero = Mat::<f64>::zeros(7, 7);
        let mut system = LpvModel::new(vec![ad, zero.clone(), zero], bd, cd, vec![d], vec![Mat::zeros(7, 6)]).expect("consistent shapes");
        system.sample_time = Some(file.experiment.sample_time_s);
        WindTurbine { system, wind_state: fd, wind_output: gw, experiment: file.experiment, continuous_a }
    }

    /// The scheduling µ_k = [1, φ_k,1, φ_k,2], φ_k,i = sin(2πk/35 + 2π(i−1)/3).
    pub fn scheduling(&self, samples: usize) -> Mat<f64> {
        let period = self.experiment.rotor_period_samples as f64;
        Mat::from_fn(
            3,
            samples,
            |i, k| {
                if i == 0 {
                    1.0
                } else {
                    (2.0 * std::f64::consts::PI * (k as f64 / period + (i - 1) as f64 / 3.0)).sin()
                }
            },
        )
    }

    /// One closed-loop run: u = [θ_c + n_1, θ_c + n_2, θ_c + n_3, T_ge] with
    /// θ_c = K δΩ_ge, white pitch and torque excitation, and white wind
    /// (zero for `wind = false`).
    fn run(&self, seed: u64, stream_id: u64, samples: usize, wind: bool) -> Result<Dataset> {
        let mut rng = stream(seed, stream_id);
        let ex = &self.experiment;
        let excite = white_noise(&mut rng, 4, samples);
        let v = white_noise(&mut rng, 3, samples);
        let mu = self.scheduling(samples);
        let (a, b, c, d) = (&self.system.a()[0], self.system.b(), self.system.c(), &self.system.d()[0]);
        let (mut u, mut y) = (Mat::zeros(4, samples), Mat::zeros(6, samples));
        let mut x = Mat::<f64>::zeros(7, 1);
        let wind_std = if wind { ex.wind_std_m_per_s } else { 0.0 };
        for k in 0..samples {
            let m = [mu[(0, k)], mu[(1, k)], mu[(2, k)]];
            let (bk, ck, fk) = (crate::model::combine(b, &m), crate::model::combine(c, &m), crate::model::combine(&self.wind_state, &m));
            let vk = Mat::from_fn(3, 1, |i, _| wind_std * v[(i, k)]);
            // The generator speed has no feed-through (D and G rows 1 are 0):
            // the controller reads it before the inputs are set.
            let speed: f64 = (0..7).map(|j| ck[(0, j)] * x[(j, 0)]).sum();
            let pitch = ex.collective_pitch_gain_deg_per_rad_per_s * speed;
            let uk = Mat::from_fn(4, 1, |i, _| {
                if i < 3 {
                    pitch + ex.pitch_noise_std_deg * excite[(i, k)]
                } else {
                    ex.generator_torque_noise_std_nm * excite[(3, k)]
                }
            });
            let yk = &ck * &x + d * &uk + &self.wind_output * &vk;
            u.as_mut().col_mut(k).copy_from(uk.col(0));
            y.as_mut().col_mut(k).copy_from(yk.col(0));
            x = a * &x + &bk * &uk + &fk * &vk;
        }
        Dataset::new(u, y, Some(mu))?.with_sample_time(ex.sample_time_s)
    }

    /// The collective-pitch loop as a static output feedback u = r + F y
    /// (4 × 6): each blade's pitch gets K times the generator speed.
    pub fn feedback(&self) -> Mat<f64> {
        let k = self.experiment.collective_pitch_gain_deg_per_rad_per_s;
        Mat::from_fn(4, 6, |i, o| if i < 3 && o == 0 { k } else { 0.0 })
    }

    /// Closed-loop identification data with wind, and a fresh closed-loop
    /// validation run (new pitch and torque excitation) without wind.
    pub fn generate(&self, samples: usize, seed: u64) -> Result<Experiment> {
        let train = self.run(seed, 0, samples, true)?;
        let validation = self.run(seed, 1, samples, false)?;
        let noise_std = (0..6)
            .map(|o| (0..3).map(|i| (self.wind_output[(o, i)] * self.experiment.wind_std_m_per_s).powi(2)).sum::<f64>().sqrt())
            .collect();
        Ok(Experiment { train, validation, truth: self.system.clone(), noise_std, validation_feedback: Some(self.feedback()) })
    }
}
