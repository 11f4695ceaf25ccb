//! Built-in example systems and the experiments that generate their data.
//! They use the library as any user would. Issue by issue this grows into
//! every example of the thesis; today it holds the LTI closed-loop example
//! of the demo (`reference/lti-closed-loop.json`).

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::linalg::mat_from_rows;
use crate::model::LpvModel;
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
        let file: ClosedLoopFile = serde_json::from_str(include_str!("../../reference/lti-closed-loop.json")).expect("reference/lti-closed-loop.json is valid JSON");
        let plant = LpvModel::from_json(&file.plant.to_string()).expect("the built-in plant follows lpvsid-model-1");
        let feedback = mat_from_rows(&file.feedback, plant.outputs(), "feedback").expect("the built-in feedback is finite");
        ClosedLoopLti { plant, feedback }
    }

    /// Simulates the closed loop for references `r` (r×N) and innovations
    /// `e` (l×N); returns (u, y). Needs D = 0 (no algebraic loop).
    pub fn simulate(&self, r: MatRef<'_, f64>, e: MatRef<'_, f64>) -> Result<(Mat<f64>, Mat<f64>)> {
        let p = self.plant.frozen(&[])?;
        if p.d.norm_max() != 0.0 {
            return Err(Error::option("plant", "closed-loop simulation needs D = 0"));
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
            Some(snr) => (0..ny)
                .map(|i| {
                    let row = y_clean.as_ref().row(i);
                    let mean = row.iter().sum::<f64>() / samples as f64;
                    let var = row.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / samples as f64;
                    (var / 10f64.powf(snr / 10.0)).sqrt()
                })
                .collect(),
        };
        let e = Mat::from_fn(ny, samples, |i, k| noise_std[i] * w[(i, k)]);
        let (u, y) = self.simulate(r.as_ref(), e.as_ref())?;
        let train = Dataset::new(u, y, None)?;

        let mut vrng = stream(seed, 1);
        let uv = white_noise(&mut vrng, nu, samples);
        let (yv, _) = self.plant.simulate_with_noise(uv.as_ref(), Mat::zeros(0, samples).as_ref(), Mat::zeros(ny, samples).as_ref(), None)?;
        let validation = Dataset::new(uv, yv, None)?;
        Ok(Experiment { train, validation, truth: self.plant.clone(), noise_std })
    }
}
