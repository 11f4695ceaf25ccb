//! Built-in example systems and the experiments that generate their data.
//! They use the library as any user would: the LTI closed-loop example of
//! the demo (`reference/lti-closed-loop.json`), the periodic examples of
//! §3.8.1 and §3.8.2, the wind turbine of §3.9 ([`WindTurbine`]), Verdult's
//! benchmark of §4.8.1, the closed-loop flapping model of §4.8.2 and the
//! bilinear system of §4.8.3, each with its file in `reference/`.,
//! and the smart airfoil of §4.9 ([`SmartAirfoil`]).

mod smart_airfoil;
mod wind_turbine;

pub use smart_airfoil::{AirfoilExperiment, SmartAirfoil};
pub use wind_turbine::{ExperimentSettings, WindTurbine};

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::linalg::mat_from_rows;
use crate::model::LpvModel;
use crate::score::row_variance;
use faer::{Mat, MatRef};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Identification and validation data of one generated experiment.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// Identification data.
    pub train: Dataset,
    /// Fresh validation data: a new input realisation, noise-free outputs.
    pub validation: Dataset,
    /// The system that generated the data.
    pub truth: LpvModel,
    /// Standard deviation of the innovation on each output.
    pub noise_std: Vec<f64>,
    /// The static output feedback F (inputs × outputs) of the validation
    /// run's loop, u = r + F y, for a plant that is not stable on its own
    /// (§3.9: the rotor integrator): models are then validated in closed loop
    /// with it ([`Experiment::validate`]). `None`: open-loop simulation.
    pub validation_feedback: Option<Mat<f64>>,
}

impl Experiment {
    /// A model's simulated validation outputs: open-loop from the recorded
    /// inputs, or, with [`Experiment::validation_feedback`], in closed loop
    /// with that feedback and the excitation r = u − F y recovered from the
    /// recorded run.
    pub fn validate(&self, model: &LpvModel) -> Result<Mat<f64>> {
        let v = &self.validation;
        match &self.validation_feedback {
            None => model.simulate(v, None),
            Some(f) => {
                let r = v.u() - f * v.y();
                Ok(model.simulate_closed_loop(r.as_ref(), v.mu(), f.as_ref())?.0)
            }
        }
    }
}

/// White Gaussian noise (rows × cols) from `rng`.
pub fn white_noise(rng: &mut ChaCha8Rng, rows: usize, cols: usize) -> Mat<f64> {
    // Column-major draw order (sample by sample), so the first samples of a
    // longer record equal a shorter one's.
    let mut m = Mat::zeros(rows, cols);
    for k in 0..cols {
        for i in 0..rows {
            m[(i, k)] = rng.sample::<f64, _>(StandardNormal);
        }
    }
    m
}

/// The random stream of one experiment: ChaCha8 seeded by `seed`, with a
/// separate stream per purpose so train and validation data never share
/// numbers.
pub fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// The demo's LTI system in closed loop: a 4-state, 2-input, 2-output
/// innovation model under static output feedback u_k = r_k − F y_k.
#[derive(Clone, Debug)]
pub struct ClosedLoopLti {
    /// The plant (D = 0).
    pub plant: LpvModel,
    /// The output-feedback gain F (r × l).
    pub feedback: Mat<f64>,
}

#[derive(serde::Deserialize)]
struct ClosedLoopFile {
    plant: serde_json::Value,
    feedback: Vec<Vec<f64>>,
}

impl ClosedLoopLti {
    /// The built-in system of `reference/lti-closed-loop.json`.
    pub fn builtin() -> Self {
        let file: ClosedLoopFile = serde_json::from_str(include_str!("../../reference/lti-closed-loop.json"))
            .expect("reference/lti-closed-loop.json is valid JSON");
        let plant = LpvModel::from_json(&file.plant.to_string()).expect("the built-in plant follows lpvsid-model-1");
        let feedback = mat_from_rows(&file.feedback, plant.outputs(), "feedback").expect("the built-in feedback is finite");
        ClosedLoopLti { plant, feedback }
    }

    /// Simulates the closed loop for references `r` (r×N) and innovations
    /// `e` (l×N); returns (u, y). Needs D = 0 (no algebraic loop).
    pub fn simulate(&self, r: MatRef<'_, f64>, e: MatRef<'_, f64>) -> Result<(Mat<f64>, Mat<f64>)> {
        let p = self.plant.frozen(&[])?;
        if p.d.norm_max() != 0.0 {
            return Err(Error::param("plant", "closed-loop simulation needs D = 0"));
        }
        let (n, nu, ny, ns) = (p.a.nrows(), p.b.ncols(), p.c.nrows(), r.ncols());
        let (mut u, mut y) = (Mat::zeros(nu, ns), Mat::zeros(ny, ns));
        let mut x = Mat::<f64>::zeros(n, 1);
        for k in 0..ns {
            let yk = &p.c * &x + e.subcols(k, 1);
            let uk = r.subcols(k, 1) - &self.feedback * &yk;
            x = &p.a * &x + &p.b * &uk + &p.k * e.subcols(k, 1);
            u.as_mut().subcols_mut(k, 1).copy_from(&uk);
            y.as_mut().subcols_mut(k, 1).copy_from(&yk);
        }
        Ok((u, y))
    }

    /// Closed-loop identification data of `samples` samples with innovation
    /// noise at `snr_db` per output (`None`: noise-free), and open-loop
    /// validation data with a fresh white input and noise-free outputs.
    /// Deterministic in `seed`.
    pub fn generate(&self, samples: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        let (nu, ny) = (self.plant.inputs(), self.plant.outputs());
        let mut rng = stream(seed, 0);
        let r = white_noise(&mut rng, nu, samples);
        let w = white_noise(&mut rng, ny, samples);
        let (_, y_clean) = self.simulate(r.as_ref(), Mat::zeros(ny, samples).as_ref())?;
        let noise_std: Vec<f64> = match snr_db {
            None => vec![0.0; ny],
            Some(snr) => (0..ny).map(|i| (row_variance(y_clean.as_ref(), i) / 10f64.powf(snr / 10.0)).sqrt()).collect(),
        };
        let e = Mat::from_fn(ny, samples, |i, k| noise_std[i] * w[(i, k)]);
        let (u, y) = self.simulate(r.as_ref(), e.as_ref())?;
        let train = Dataset::new(u, y, None)?;

        let mut vrng = stream(seed, 1);
        let uv = white_noise(&mut vrng, nu, samples);
        let (yv, _) =
            self.plant.simulate_with_noise(uv.as_ref(), Mat::zeros(0, samples).as_ref(), Mat::zeros(ny, samples).as_ref(), None)?;
        let validation = Dataset::new(uv, yv, None)?;
        Ok(Experiment { train, validation, truth: self.plant.clone(), noise_std, validation_feedback: None })
    }
}

/// Simulates `system` for inputs `u` and scheduling `mu`, with innovation
/// noise scaled per output so that 10 log10(var(y_clean)/var(e)) = `snr_db`
/// (y_clean: the noise-free output; `None`: no noise). Returns (y, noise std).
pub fn simulate_at_snr(
    system: &LpvModel,
    u: MatRef<'_, f64>,
    mu: MatRef<'_, f64>,
    snr_db: Option<f64>,
    rng: &mut ChaCha8Rng,
) -> Result<(Mat<f64>, Vec<f64>)> {
    let (l, n) = (system.outputs(), u.ncols());
    let w = white_noise(rng, l, n);
    let (y_clean, _) = system.simulate_with_noise(u, mu, Mat::zeros(l, n).as_ref(), None)?;
    let Some(snr) = snr_db else { return Ok((y_clean, vec![0.0; l])) };
    let std: Vec<f64> = (0..l).map(|i| (row_variance(y_clean.as_ref(), i) / 10f64.powf(snr / 10.0)).sqrt()).collect();
    let e = Mat::from_fn(l, n, |i, k| std[i] * w[(i, k)]);
    let (y, _) = system.simulate_with_noise(u, mu, e.as_ref(), None)?;
    Ok((y, std))
}

/// Identification data from stream 0 of `seed` (noise at `snr_db`) and
/// noise-free validation data from stream 1, each from fresh signals (u, mu)
/// drawn by `signals` before the noise.
fn open_loop_experiment(
    system: &LpvModel,
    seed: u64,
    snr_db: Option<f64>,
    signals: impl Fn(&mut ChaCha8Rng, bool) -> (Mat<f64>, Mat<f64>),
) -> Result<Experiment> {
    let mk = |purpose: u64, snr: Option<f64>| -> Result<(Dataset, Vec<f64>)> {
        let mut rng = stream(seed, purpose);
        let (u, mu) = signals(&mut rng, purpose == 1);
        let (y, std) = simulate_at_snr(system, u.as_ref(), mu.as_ref(), snr, &mut rng)?;
        Ok((Dataset::new(u, y, Some(mu))?, std))
    };
    let (train, noise_std) = mk(0, snr_db)?;
    let (validation, _) = mk(1, None)?;
    Ok(Experiment { train, validation, truth: system.clone(), noise_std, validation_feedback: None })
}

#[derive(serde::Deserialize)]
struct CaseFile {
    system: serde_json::Value,
}

fn builtin_system(text: &str, name: &str) -> LpvModel {
    let file: CaseFile = serde_json::from_str(text).unwrap_or_else(|e| panic!("reference/{name} is valid JSON: {e}"));
    LpvModel::from_json(&file.system.to_string()).unwrap_or_else(|e| panic!("reference/{name} follows lpvsid-model-1: {e}"))
}

/// A case whose true system is a reference file: the struct, with the
/// system, and its `builtin()` reading the file compiled in.
macro_rules! reference_case {
    ($(#[doc = $doc:literal])* $name:ident, $file:literal, $system_doc:literal) => {
        $(#[doc = $doc])*
        #[derive(Clone, Debug)]
        pub struct $name {
            #[doc = $system_doc]
            pub system: LpvModel,
        }

        impl $name {
            #[doc = concat!("The system of `reference/", $file, "`.")]
            pub fn builtin() -> Self {
                // Parsed once a process: a study asks for it every run.
                static SYSTEM: std::sync::OnceLock<LpvModel> = std::sync::OnceLock::new();
                let system = SYSTEM.get_or_init(|| builtin_system(include_str!(concat!("../../reference/", $file)), $file));
                $name { system: system.clone() }
            }
        }
    };
}

reference_case! {
    /// Verdult's benchmark (thesis §4.8.1): n = 4, m = 4, r = 2, l = 3, open loop.
    ///
    /// Choices where the text is silent (also in the reference file): ρ_k is
    /// U(−√3, √3) (uniform, unit variance); the noise is the innovation e_k
    /// through K, scaled per output to the SNR against the noise-free output;
    /// validation data are a fresh realisation of input and scheduling, noise-free.
    Verdult, "verdult-4-8-1.json", "The true system."
}

impl Verdult {
    /// Scheduling mu_k = [1, ρ_k, ½ sin(2πk/100) ρ_k, ½ cos(2πk/100) ρ_k].
    pub fn scheduling(rng: &mut ChaCha8Rng, samples: usize) -> Mat<f64> {
        let s3 = 3f64.sqrt();
        let rho: Vec<f64> = (0..samples).map(|_| rng.random_range(-s3..s3)).collect();
        Mat::from_fn(4, samples, |i, k| {
            let ph = 2.0 * std::f64::consts::PI * k as f64 / 100.0;
            match i {
                0 => 1.0,
                1 => rho[k],
                2 => 0.5 * ph.sin() * rho[k],
                _ => 0.5 * ph.cos() * rho[k],
            }
        })
    }

    /// Inputs u_k = [G(q) η_k + 4 H(q) ν_k; ξ_k] with G(q) = 0.75 + 1.05 q⁻¹ +
    /// 0.15 q⁻² and H(q) a 2nd-order Butterworth low-pass at fs/5.
    pub fn inputs(rng: &mut ChaCha8Rng, samples: usize) -> Mat<f64> {
        let w = white_noise(rng, 3, samples);
        let row = |i: usize| (0..samples).map(|k| w[(i, k)]).collect::<Vec<_>>();
        let g = crate::signal::lfilter(&[0.75, 1.05, 0.15], &[1.0], &row(0));
        let (b, a) = crate::signal::butterworth_lowpass(2, 0.4);
        let h = crate::signal::lfilter(&b, &a, &row(1));
        let xi = row(2);
        Mat::from_fn(2, samples, |i, k| if i == 0 { g[k] + 4.0 * h[k] } else { xi[k] })
    }

    /// Identification data (N = `samples`, innovation noise at `snr_db`) and
    /// fresh noise-free validation data of the same length.
    pub fn generate(&self, samples: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        open_loop_experiment(&self.system, seed, snr_db, |rng, _| {
            let mu = Verdult::scheduling(rng, samples);
            (Verdult::inputs(rng, samples), mu)
        })
    }
}

reference_case! {
    /// The bilinear system of thesis §4.8.3 (scheduling mu_k = [1; u_k]).
    ///
    /// Choice where the text is silent: the white noise before the 4th-order
    /// Butterworth filter (cut-off 0.8 × Nyquist) has unit variance. The noise
    /// is output noise (K = 0) scaled to the SNR against the noise-free output.
    Bilinear, "bilinear-4-8-3.json", "The true system (m = 2: A1, A2; B, C, D, K constant)."
}

impl Bilinear {
    fn input(rng: &mut ChaCha8Rng, samples: usize) -> Mat<f64> {
        let w = white_noise(rng, 1, samples);
        let (b, a) = crate::signal::butterworth_lowpass(4, 0.8);
        let x: Vec<f64> = (0..samples).map(|k| w[(0, k)]).collect();
        let u = crate::signal::lfilter(&b, &a, &x);
        Mat::from_fn(1, samples, |_, k| u[k])
    }

    /// Identification data (output noise at `snr_db`) and fresh noise-free
    /// validation data. The data sets carry the inputs only; identify with
    /// `Options::bilinear` (the scheduling [1; u] is built from them).
    pub fn generate(&self, samples: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        open_loop_experiment(&self.system, seed, snr_db, |rng, _| {
            let u = Bilinear::input(rng, samples);
            let mu = Mat::from_fn(2, samples, |i, k| if i == 0 { 1.0 } else { u[(0, k)] });
            (u, mu)
        })
    }
}

reference_case! {
    /// The flapping model of thesis §3.8.1 (Felici et al. 2007b): n = 2, one
    /// input, one output, periodic scheduling mu_k = [1, cos(2πk/10)].
    ///
    /// Choices where the text is silent: the innovation e_k through K is scaled
    /// per output to the SNR against the noise-free output; validation data have
    /// the same periodic scheduling, a fresh input and no noise.
    Flapping, "flapping-3-8-1.json", "The true system (A, B, C, D, K varying; the second local B, C, D, K are zero)."
}

impl Flapping {
    /// The period of the scheduling, in samples.
    pub const PERIOD: usize = 10;

    /// mu_k = [1, cos(2πk/10)].
    pub fn scheduling(samples: usize) -> Mat<f64> {
        Mat::from_fn(2, samples, |i, k| if i == 0 { 1.0 } else { (2.0 * std::f64::consts::PI * k as f64 / Self::PERIOD as f64).cos() })
    }

    /// Identification data (u white, mean 10, variance 1; innovation noise at
    /// `snr_db`) and fresh noise-free validation data.
    pub fn generate(&self, samples: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        open_loop_experiment(&self.system, seed, snr_db, |rng, _| {
            let w = white_noise(rng, 1, samples);
            (Mat::from_fn(1, samples, |_, k| 10.0 + w[(0, k)]), Flapping::scheduling(samples))
        })
    }
}

/// The periodic scheduling sequences of thesis §3.8.2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mimo3Scheduling {
    /// µ_{k,1} = [0.2 cos(2πk/18) + 0.8, 0.2 sin(2πk/18) + 0.8] (needs ν2 ≈ 1e-1 in the thesis).
    Mu1,
    /// µ_{k,2} = [0.8 cos(2πk/18) + 0.2, 0.8 sin(2πk/18) + 0.2] (ν2 = 1e-4 in the thesis).
    Mu2,
    /// µ_{k,1}'s amplitude 0.2 around 0.5 instead of 0.8:
    /// [0.2 cos(2πk/18) + 0.5, 0.2 sin(2πk/18) + 0.5]. The printed µ_{k,1}
    /// makes the printed system periodically unstable (the monodromy matrix
    /// over one period has spectral radius 1.082, so the state grows by
    /// about 1e34 over Π = 1000 periods); this variant keeps its small
    /// amplitude, the feature Fig. 3.5 is about, with a stable experiment
    /// (one-period transition spectral radius 0.62¹⁸ ≈ 2e-4).
    Mu1Centred,
}

reference_case! {
    /// The third-order MIMO example of thesis §3.8.2: n = 3, r = 1, l = 2,
    /// m = 2 with A, B, C, D varying and K constant (model 3.1), periodic
    /// scheduling of period 18 for identification and a NON-periodic scheduling
    /// for validation (µ^(1) white, mean 0.5, variance 0.01, µ^(2) = 1 − µ^(1)).
    ///
    /// Choices where the text is silent: u is Gaussian white with variance
    /// √2/2 (the text's "1/2 √2"); µ^(1) of the validation is Gaussian; the
    /// noise is the innovation e_k through K, scaled per output to the SNR
    /// against the noise-free output; validation data are noise-free. Along
    /// the printed µ_{k,1} the printed system is periodically unstable (the
    /// one-period transition has spectral radius 1.082; frozen A(µ) reach 1.20),
    /// so its data grow without bound: [`Mimo3Scheduling::Mu1Centred`] keeps
    /// µ_{k,1}'s small amplitude around 0.5 to show Fig. 3.5's message.
    Mimo3, "mimo3-3-8-2.json", "The true system."
}

impl Mimo3 {
    /// The period of the identification scheduling, in samples.
    pub const PERIOD: usize = 18;

    /// The periodic identification scheduling.
    pub fn scheduling(which: Mimo3Scheduling, samples: usize) -> Mat<f64> {
        let (a, b) = match which {
            Mimo3Scheduling::Mu1 => (0.2, 0.8),
            Mimo3Scheduling::Mu2 => (0.8, 0.2),
            Mimo3Scheduling::Mu1Centred => (0.2, 0.5),
        };
        Mat::from_fn(2, samples, |i, k| {
            let w = 2.0 * std::f64::consts::PI * k as f64 / Self::PERIOD as f64;
            a * if i == 0 { w.cos() } else { w.sin() } + b
        })
    }

    /// Identification data with the periodic scheduling `which` (noise at
    /// `snr_db`) and noise-free validation data with the non-periodic one.
    pub fn generate_with(&self, which: Mimo3Scheduling, samples: usize, snr_db: Option<f64>, seed: u64) -> Result<Experiment> {
        let u_std = (std::f64::consts::SQRT_2 / 2.0).sqrt();
        open_loop_experiment(&self.system, seed, snr_db, |rng, validation| {
            let w = white_noise(rng, 1, samples);
            let u = Mat::from_fn(1, samples, |_, k| u_std * w[(0, k)]);
            let mu = if validation {
                let v = white_noise(rng, 1, samples);
                Mat::from_fn(2, samples, |i, k| {
                    let m1 = 0.5 + 0.1 * v[(0, k)];
                    if i == 0 {
                        m1
                    } else {
                        1.0 - m1
                    }
                })
            } else {
                Mimo3::scheduling(which, samples)
            };
            (u, mu)
        })
    }
}

/// The closed-loop example of thesis §4.8.2: the flapping model of §3.8.1
/// with an identity output matrix (y = x, l = 2), process noise of variance
/// √0.1 on each state, under a periodic state feedback u_k = r_k − F_k y_k
/// from the periodic Riccati equation (LQR with Q = I, R = 1, solved by
/// iterating the Riccati recursion backwards over periods until it is
/// periodic to 1e-12).
///
/// Choices where the text is silent: r_k is white with unit variance; the
/// feedback acts on the measured y_k = x_k. In innovation form the system is
/// x̂_{k+1} = A(mu_k) x̂_k + B(mu_k) u_k + A(mu_k) e_k, y_k = x̂_k + e_k with
/// e_k the process noise of the previous step, so K = A varies (the
/// chapter-4 default structure). Validation: a fresh noise-free closed-loop
/// run; the model is scored by simulating it with the recorded inputs.
#[derive(Clone, Debug)]
pub struct FlappingClosedLoop {
    /// The true system in innovation form (C = I, D = 0, K_i = A_i).
    pub system: LpvModel,
    /// Periodic feedback gains F_0 … F_9 (1 × 2 each).
    pub gains: Vec<Mat<f64>>,
}

impl FlappingClosedLoop {
    /// The system and its periodic LQR gains.
    pub fn builtin() -> Self {
        let open = Flapping::builtin().system;
        let a = open.a().to_vec();
        let b = open.b().to_vec();
        let eye = Mat::<f64>::identity(2, 2);
        let system = LpvModel::new(a.clone(), b.clone(), vec![eye], vec![Mat::zeros(2, 1)], a.clone()).expect("consistent shapes");
        let pi = Flapping::PERIOD;
        let mu = Flapping::scheduling(pi);
        let at = |k: usize| crate::model::combine(&a, &[mu[(0, k)], mu[(1, k)]]);
        let bt = |k: usize| crate::model::combine(&b, &[mu[(0, k)], mu[(1, k)]]);
        // Backward periodic Riccati recursion P_k = Q + AᵀP A − AᵀP B (R + BᵀP B)⁻¹ BᵀP A.
        let mut p = Mat::<f64>::identity(2, 2);
        let mut gains = vec![Mat::zeros(1, 2); pi];
        for sweep in 0..10_000 {
            let start = p.clone();
            for k in (0..pi).rev() {
                let (ak, bk) = (at(k), bt(k));
                let s = 1.0 + (bk.transpose() * &p * &bk)[(0, 0)];
                let f = faer::Scale(1.0 / s) * (bk.transpose() * &p * &ak);
                p = Mat::<f64>::identity(2, 2) + ak.transpose() * &p * &ak - (ak.transpose() * &p * &bk) * &f;
                gains[k] = f;
            }
            if (&p - &start).norm_max() < 1e-12 * p.norm_max() && sweep > 2 {
                break;
            }
        }
        FlappingClosedLoop { system, gains }
    }

    fn run(&self, rng: &mut ChaCha8Rng, samples: usize, noise: bool) -> Result<Dataset> {
        let (a, b) = (self.system.a(), self.system.b());
        let mu = Flapping::scheduling(samples);
        let r = white_noise(rng, 1, samples);
        let w = white_noise(rng, 2, samples);
        let std = if noise { 0.1f64.sqrt().sqrt() } else { 0.0 };
        let (mut u, mut y) = (Mat::zeros(1, samples), Mat::zeros(2, samples));
        let mut x = Mat::<f64>::zeros(2, 1);
        for k in 0..samples {
            let m = [mu[(0, k)], mu[(1, k)]];
            let uk = r[(0, k)] - (&self.gains[k % Flapping::PERIOD] * &x)[(0, 0)];
            y.as_mut().col_mut(k).copy_from(x.col(0));
            u[(0, k)] = uk;
            x = crate::model::combine(a, &m) * &x
                + faer::Scale(uk) * crate::model::combine(b, &m)
                + Mat::from_fn(2, 1, |i, _| std * w[(i, k)]);
        }
        Dataset::new(u, y, Some(mu))
    }

    /// Closed-loop identification data (process noise of variance √0.1) and a
    /// fresh noise-free closed-loop validation run.
    pub fn generate(&self, samples: usize, seed: u64) -> Result<Experiment> {
        let train = self.run(&mut stream(seed, 0), samples, true)?;
        let validation = self.run(&mut stream(seed, 1), samples, false)?;
        let s = 0.1f64.sqrt().sqrt();
        Ok(Experiment { train, validation, truth: self.system.clone(), noise_std: vec![s, s], validation_feedback: None })
    }
}
