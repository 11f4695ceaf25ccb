//! The LTI model at a frozen scheduling point, with its eigenvalues and
//! frequency response.

use crate::error::{Error, Result};
use faer::prelude::*;
use faer::{c64, Mat};

/// An LTI innovation model x_{k+1} = A x_k + B u_k + K e_k,
/// y_k = C x_k + D u_k + e_k (e.g. an LPV model at a frozen scheduling point).
#[derive(Clone, Debug, PartialEq)]
pub struct LtiModel {
    /// State matrix (n×n).
    pub a: Mat<f64>,
    /// Input matrix (n×r).
    pub b: Mat<f64>,
    /// Output matrix (l×n).
    pub c: Mat<f64>,
    /// Feed-through (l×r).
    pub d: Mat<f64>,
    /// Innovation gain (n×l).
    pub k: Mat<f64>,
}

impl LtiModel {
    /// Eigenvalues of A, sorted by real then imaginary part.
    pub fn eigenvalues(&self) -> Result<Vec<c64>> {
        crate::linalg::eigenvalues(self.a.as_ref())
    }

    /// Frequency response from u to y, H(e^{jω}) = C (e^{jω} I − A)⁻¹ B + D,
    /// at normalised frequencies ω in rad/sample (ω = 2π f T for a frequency
    /// f in Hz and sample time T). One l×r complex matrix per frequency.
    pub fn frequency_response(&self, omegas: &[f64]) -> Result<Vec<Mat<c64>>> {
        let n = self.a.nrows();
        let to_c = |m: &Mat<f64>| Mat::from_fn(m.nrows(), m.ncols(), |i, j| c64::new(m[(i, j)], 0.0));
        let (b, c, d) = (to_c(&self.b), to_c(&self.c), to_c(&self.d));
        omegas
            .iter()
            .map(|&w| {
                if !w.is_finite() {
                    return Err(Error::param("frequency", format!("{w} is not finite")));
                }
                let z = c64::new(w.cos(), w.sin());
                let zi_a = Mat::from_fn(n, n, |i, j| {
                    let diag = if i == j { z } else { c64::new(0.0, 0.0) };
                    diag - c64::new(self.a[(i, j)], 0.0)
                });
                let x = zi_a.partial_piv_lu().solve(&b);
                if x.col_iter().any(|col| col.iter().any(|v| !(v.re.is_finite() && v.im.is_finite()))) {
                    return Err(Error::Numerical(format!("frequency response at ω = {w}: A has an eigenvalue on the unit circle there")));
                }
                Ok(&c * &x + &d)
            })
            .collect()
    }
}
