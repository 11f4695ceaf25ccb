//! Step 3 of the periodic methods: the regularised canonical correlation
//! analysis of §3.4.2 between the phases' observability bases and Θ (or M).

use super::PeriodicParts;
use crate::error::{Error, Result};
use faer::{Mat, MatRef, Side};

/// Inverse of a lower-triangular Cholesky factor applied from the left: L⁻¹ B.
fn lower_solve(l: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut x = b.to_owned();
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(l, x.as_mut(), faer::Par::Seq);
    x
}

impl PeriodicParts {
    /// The regularised CCA of §3.4.2 by whitening with the Cholesky factors
    /// of UᵀU + ν1 I and TᵀT + ν2 I (T = Θ or M) and an SVD (the singular
    /// values are the canonical correlations). Returns φ (n π × n, stacking
    /// T_0 … T_{π-1}) and the 2n largest correlations.
    pub(super) fn cca(&self, n: usize, subset: &[usize]) -> Result<(Mat<f64>, Vec<f64>)> {
        let (pi, fl) = (self.period, self.phases[0].u.nrows());
        let mut u = Mat::zeros(fl * pi, n * pi);
        for (k, ph) in self.phases.iter().enumerate() {
            u.as_mut().submatrix_mut(k * fl, k * n, fl, n).copy_from(ph.u.as_ref().subcols(0, n));
        }
        let mut cuu = u.transpose() * &u;
        for i in 0..cuu.nrows() {
            cuu[(i, i)] += self.nu1;
        }
        let mut ctt = self.target.transpose() * &self.target;
        for i in 0..ctt.nrows() {
            ctt[(i, i)] += self.nu2;
        }
        let lu = cuu.llt(Side::Lower).map_err(|e| Error::decomposition("Cholesky of UᵀU + ν1 I (CCA)", e))?;
        let lt = ctt.llt(Side::Lower).map_err(|e| Error::decomposition("Cholesky of ΘᵀΘ + ν2 I (CCA); raise `nu2`", e))?;
        let cut = u.transpose() * &self.target;
        let a = lower_solve(lu.L(), cut.as_ref());
        let k = lower_solve(lt.L(), a.transpose()).transpose().to_owned();
        let svd = k.thin_svd().map_err(|e| Error::decomposition("SVD of the whitened CCA matrix", e))?;
        let corr: Vec<f64> = svd.S().column_vector().iter().take(2 * n).copied().collect();
        let mut phi = Mat::from_fn(svd.U().nrows(), subset.len(), |i, j| svd.U()[(i, subset[j])]);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(lu.L().transpose(), phi.as_mut(), faer::Par::Seq);
        Ok((phi, corr))
    }
}
