//! nalgebra at the API's edge (the `nalgebra` feature): data sets from
//! `DMatrix` and a model's matrices as `DMatrix`. The algorithms never see
//! nalgebra; these are exact element copies (faer's own nalgebra interop
//! lives in a separate crate, `faer-ext`, whose releases follow faer's and
//! nalgebra's own; a copy ties lpvsid to neither).

use super::Dataset;
use crate::error::Result;
use crate::model::LpvModel;
use faer::{Mat, MatRef};
use nalgebra::DMatrix;

/// A nalgebra matrix as a faer one (an exact copy).
pub fn from_nalgebra(m: &DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// A faer matrix as a nalgebra one (an exact copy).
pub fn to_nalgebra(m: MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

impl Dataset {
    /// A data set from nalgebra matrices in the library's layout: one row
    /// per channel, one column per sample (u is r × N, y is l × N, µ is
    /// m × N). The checks of [`Dataset::new`] apply.
    pub fn from_nalgebra(u: &DMatrix<f64>, y: &DMatrix<f64>, mu: Option<&DMatrix<f64>>) -> Result<Dataset> {
        Dataset::new(from_nalgebra(u), from_nalgebra(y), mu.map(from_nalgebra))
    }
}

/// A model's local matrices as nalgebra matrices.
#[derive(Clone, Debug, PartialEq)]
pub struct NalgebraParts {
    /// A_1 … A_m.
    pub a: Vec<DMatrix<f64>>,
    /// B_i (one when constant).
    pub b: Vec<DMatrix<f64>>,
    /// C_i.
    pub c: Vec<DMatrix<f64>>,
    /// D_i.
    pub d: Vec<DMatrix<f64>>,
    /// K_i.
    pub k: Vec<DMatrix<f64>>,
}

impl LpvModel {
    /// The local matrices as nalgebra `DMatrix`es.
    pub fn to_nalgebra(&self) -> NalgebraParts {
        let all = |list: &[Mat<f64>]| list.iter().map(|m| to_nalgebra(m.as_ref())).collect();
        NalgebraParts { a: all(self.a()), b: all(self.b()), c: all(self.c()), d: all(self.d()), k: all(self.k()) }
    }
}
