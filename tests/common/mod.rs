//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod backend_suite;

use faer::Mat;
use lpvsid::cases::{stream, white_noise, ClosedLoopLti};
use lpvsid::{Dataset, LpvModel};

/// Open-loop data of the built-in 4-state plant: white input, no noise.
pub fn open_loop_noise_free(samples: usize, seed: u64) -> (LpvModel, Dataset) {
    let plant = ClosedLoopLti::builtin().plant;
    let mut rng = stream(seed, 7);
    let u = white_noise(&mut rng, plant.inputs(), samples);
    let e = Mat::zeros(plant.outputs(), samples);
    let (y, _) = plant.simulate_with_noise(u.as_ref(), Mat::zeros(0, samples).as_ref(), e.as_ref(), None).unwrap();
    (plant, Dataset::new(u, y, None).unwrap())
}

/// The largest relative eigenvalue error of `model` against `truth`.
pub fn max_eig_error(model: &LpvModel, truth: &LpvModel) -> f64 {
    let est = model.local_eigenvalues().unwrap().remove(0);
    let tru = truth.local_eigenvalues().unwrap().remove(0);
    lpvsid::score::eigenvalue_errors(&est, &tru).unwrap().into_iter().fold(0.0, f64::max)
}

/// A file in a fresh temporary directory, removed with it when dropped; it
/// reads as its path.
pub struct TempPath {
    path: std::path::PathBuf,
    _dir: tempfile::TempDir,
}

impl std::ops::Deref for TempPath {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.path
    }
}

impl AsRef<std::path::Path> for TempPath {
    fn as_ref(&self) -> &std::path::Path {
        &self.path
    }
}

/// Writes `text` to a file `name` in a fresh temporary directory.
pub fn temp_file(name: &str, text: &str) -> TempPath {
    let dir = tempfile::Builder::new().prefix("lpvsid-test-").tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    TempPath { path, _dir: dir }
}

/// The `lpvsid` binary run with `args`.
pub fn lpvsid(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_lpvsid")).args(args).output().expect("the binary runs")
}

/// Its standard output, after checking it succeeded.
pub fn ok(out: std::process::Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Its one-line error, after checking it failed with exit code 2.
pub fn failure(out: std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    err
}
