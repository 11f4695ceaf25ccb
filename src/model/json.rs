//! The `lpvsid-model-1` JSON schema:
//!
//! ```text
//! {"format": "lpvsid-model-1", "n": 4, "inputs": 2, "outputs": 3, "scheduling": 4,
//!  "A": [m matrices n×n], "B": [1 or m matrices n×r], "C": [1 or m matrices l×n],
//!  "D": [1 or m matrices l×r], "K": [1 or m matrices n×l],
//!  "sample_time": null, "method": {...}, "singular_values": [...],
//!  "offsets": {"u": [r values], "y": [l values]}}
//! ```
//!
//! `offsets` is there only for a model with an operating point.
//!
//! A matrix is an array of rows. Numbers are written in shortest round-trip
//! form and parsed exactly, so a model read back is bit-identical.

use super::LpvModel;
use crate::error::{Error, Result};
use crate::linalg::{mat_from_rows, mat_to_rows};
use faer::Mat;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The schema's format tag.
pub const FORMAT: &str = "lpvsid-model-1";

#[derive(Serialize, Deserialize)]
struct ModelFile {
    format: String,
    n: usize,
    inputs: usize,
    outputs: usize,
    scheduling: usize,
    #[serde(rename = "A")]
    a: Vec<Vec<Vec<f64>>>,
    #[serde(rename = "B")]
    b: Vec<Vec<Vec<f64>>>,
    #[serde(rename = "C")]
    c: Vec<Vec<Vec<f64>>>,
    #[serde(rename = "D")]
    d: Vec<Vec<Vec<f64>>>,
    #[serde(rename = "K")]
    k: Vec<Vec<Vec<f64>>>,
    #[serde(default)]
    sample_time: Option<f64>,
    #[serde(default)]
    method: Option<super::Provenance>,
    #[serde(default)]
    singular_values: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    offsets: Option<super::Offsets>,
}

fn to_rows(list: &[Mat<f64>]) -> Vec<Vec<Vec<f64>>> {
    list.iter().map(|m| mat_to_rows(m.as_ref())).collect()
}

fn from_rows(name: &str, list: &[Vec<Vec<f64>>], rows: usize, cols: usize) -> Result<Vec<Mat<f64>>> {
    list.iter()
        .enumerate()
        .map(|(i, m)| {
            if m.len() != rows {
                return Err(Error::ModelFormat(format!("{name}[{i}] has {} rows, expected {rows}", m.len())));
            }
            mat_from_rows(m, cols, &format!("{name}[{i}]")).map_err(|e| Error::ModelFormat(e.to_string()))
        })
        .collect()
}

impl LpvModel {
    /// The model as `lpvsid-model-1` JSON text (pretty-printed).
    pub fn to_json(&self) -> String {
        let file = ModelFile {
            format: FORMAT.into(),
            n: self.order(),
            inputs: self.inputs(),
            outputs: self.outputs(),
            scheduling: self.scheduling(),
            a: to_rows(&self.a),
            b: to_rows(&self.b),
            c: to_rows(&self.c),
            d: to_rows(&self.d),
            k: to_rows(&self.k),
            sample_time: self.sample_time,
            method: self.method.clone(),
            singular_values: self.singular_values.clone(),
            offsets: self.offsets().cloned(),
        };
        serde_json::to_string_pretty(&file).expect("a model of finite numbers always serialises")
    }

    /// Reads a model from `lpvsid-model-1` JSON text; every shape is checked
    /// against the declared n, inputs, outputs and scheduling.
    pub fn from_json(text: &str) -> Result<Self> {
        let f: ModelFile = serde_json::from_str(text).map_err(|e| Error::ModelFormat(e.to_string()))?;
        if f.format != FORMAT {
            return Err(Error::ModelFormat(format!("format is '{}', expected '{FORMAT}'", f.format)));
        }
        if f.a.len() != f.scheduling {
            return Err(Error::ModelFormat(format!("A holds {} matrices but scheduling = {}", f.a.len(), f.scheduling)));
        }
        let (n, r, l) = (f.n, f.inputs, f.outputs);
        let mut model = LpvModel::new(
            from_rows("A", &f.a, n, n)?,
            from_rows("B", &f.b, n, r)?,
            from_rows("C", &f.c, l, n)?,
            from_rows("D", &f.d, l, r)?,
            from_rows("K", &f.k, n, l)?,
        )?;
        if let Some(dt) = f.sample_time {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(Error::ModelFormat(format!("sample_time must be positive, got {dt}")));
            }
        }
        model.sample_time = f.sample_time;
        model.method = f.method;
        model.singular_values = f.singular_values;
        model.with_offsets(f.offsets)
    }

    /// Writes the model to a JSON file (atomically: a temporary file in the
    /// same directory, renamed over `path`).
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::output::save_json(path, self.to_json())
    }

    /// Reads a model from a file: JSON (lpvsid-model-1), or with the
    /// `formats` feature a `.mat` file in the toolbox's layout
    /// ([`LpvModel::from_mat`]).
    pub fn load(path: &Path) -> Result<Self> {
        #[cfg(feature = "formats")]
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mat")) {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            return LpvModel::from_mat(&bytes, &path.display().to_string());
        }
        crate::output::load_json(path, LpvModel::from_json)
    }
}
