//! nalgebra at the API's edge (the `nalgebra` feature): data sets from
//! `DMatrix` and a model's matrices as `DMatrix`. The algorithms never see
//! nalgebra. The conversions go through faer's published interop,
//! `faer-ext` 0.8 (the release for faer 0.24 and nalgebra 0.34): views of
//! the same numbers, copied once into owned matrices.

use super::Dataset;
use crate::error::Result;
use faer::{Mat, MatRef};
use faer_ext::{IntoFaer, IntoNalgebra};
use nalgebra::DMatrix;

/// A nalgebra matrix as a faer one (an exact copy).
pub fn from_nalgebra(m: &DMatrix<f64>) -> Mat<f64> {
    m.as_view::<nalgebra::Dyn, nalgebra::Dyn, nalgebra::U1, nalgebra::Dyn>().into_faer().to_owned()
}

/// A faer matrix as a nalgebra one (an exact copy).
pub fn to_nalgebra(m: MatRef<'_, f64>) -> DMatrix<f64> {
    m.into_nalgebra().into_owned()
}

impl Dataset {
    /// A data set from nalgebra matrices in the library's layout: one row
    /// per channel, one column per sample (u is r × N, y is l × N, µ is
    /// m × N). The checks of [`Dataset::new`] apply.
    pub fn from_nalgebra(u: &DMatrix<f64>, y: &DMatrix<f64>, mu: Option<&DMatrix<f64>>) -> Result<Dataset> {
        Dataset::new(from_nalgebra(u), from_nalgebra(y), mu.map(from_nalgebra))
    }
}
