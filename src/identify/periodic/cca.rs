//! Step 3 of the periodic methods: the regularised canonical correlation
//! analysis of §3.4.2 between the phases' observability bases and Θ (or M).
//!
//! With U = blockdiag(U_k) (the phases' leading n left singular vectors)
//! and T = Θ or M, the canonical directions are the left singular vectors of
//! K = L_U⁻¹ Uᵀ T L_T⁻ᵀ, where L_U L_Uᵀ = UᵀU + ν1 I and L_T L_Tᵀ = TᵀT + ν2 I,
//! mapped back by L_U⁻ᵀ; the singular values are the canonical correlations.
//! Any factor W with W Wᵀ = TᵀT + ν2 I gives the same left singular vectors
//! and singular values (K changes by an orthogonal factor on the right), so
//! T W⁻ᵀ — the only part that does not depend on the order n — is computed
//! once per identification ([`Whitened`]), block by block for Θ.

use super::theta::Target;
use super::PeriodicParts;
use crate::error::{Error, Result};
use faer::{Mat, MatRef, Side};

/// T W⁻ᵀ for the CCA, built once per identification.
#[derive(Clone, Debug)]
pub(super) enum Whitened {
    /// Θ: B_j = G_j W_j⁻ᵀ with W_j W_jᵀ = G_jᵀ G_j + ν2 I (π × π each), so
    /// (Θ W⁻ᵀ)[(k, j, o), (j, o, k')] = B_j[k, k'].
    Blocks { b: Vec<Mat<f64>>, outputs: usize },
    /// M L_T⁻ᵀ (l f π × q).
    Dense(Mat<f64>),
}

/// X W⁻ᵀ for the lower-triangular Cholesky factor W of `gram`.
fn right_whiten(x: MatRef<'_, f64>, gram: Mat<f64>, what: &str) -> Result<Mat<f64>> {
    let w = gram.llt(Side::Lower).map_err(|e| Error::decomposition(what, e))?;
    // X W⁻ᵀ = (W⁻¹ Xᵀ)ᵀ.
    let mut xt = x.transpose().to_owned();
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(w.L(), xt.as_mut(), faer::Par::Seq);
    Ok(xt.transpose().to_owned())
}

impl Whitened {
    pub(super) fn new(target: &Target, nu2: f64) -> Result<Whitened> {
        let regularised = |x: MatRef<'_, f64>| {
            let mut g = x.transpose() * x;
            for i in 0..g.nrows() {
                g[(i, i)] += nu2;
            }
            g
        };
        const WHAT: &str = "Cholesky of ΘᵀΘ + ν2 I (CCA); raise `nu2`";
        Ok(match target {
            Target::Blocks { g, outputs } => Whitened::Blocks {
                b: g.iter().map(|gj| right_whiten(gj.as_ref(), regularised(gj.as_ref()), WHAT)).collect::<Result<_>>()?,
                outputs: *outputs,
            },
            Target::Dense(m) => Whitened::Dense(right_whiten(m.as_ref(), regularised(m.as_ref()), WHAT)?),
        })
    }
}

impl PeriodicParts {
    /// The regularised CCA of §3.4.2 for order n. Returns φ (n π rows,
    /// stacking T_0 … T_{π-1}; every canonical direction, best first) and
    /// the 2n largest correlations.
    pub(super) fn cca(&self, n: usize) -> Result<(Mat<f64>, Vec<f64>)> {
        let pi = self.period;
        // L_U: UᵀU + ν1 I is block diagonal, one n × n block per phase.
        let lu: Vec<Mat<f64>> = self
            .phases
            .iter()
            .map(|ph| {
                let uk = ph.u.as_ref().subcols(0, n);
                let mut g = uk.transpose() * uk;
                for i in 0..n {
                    g[(i, i)] += self.nu1;
                }
                let l = g.llt(Side::Lower).map_err(|e| Error::decomposition("Cholesky of UᵀU + ν1 I (CCA)", e))?;
                Ok(l.L().to_owned())
            })
            .collect::<Result<_>>()?;
        // Uᵀ T W⁻ᵀ, phase row block by phase row block, then L_U⁻¹ on each.
        let cols = self.target_cols;
        let mut k = Mat::zeros(n * pi, cols);
        for (kk, ph) in self.phases.iter().enumerate() {
            let uk = ph.u.as_ref().subcols(0, n);
            let mut block = match &self.whitened {
                Whitened::Blocks { b, outputs } => {
                    let (l, f) = (*outputs, b.len());
                    // Column (j, o, k'): U_k[j l + o, a] B_j[k, k'].
                    Mat::from_fn(n, cols, |a, c| {
                        let (j, o, k2) = (c / (l * pi), (c / pi) % l, c % pi);
                        debug_assert!(j < f);
                        uk[(j * l + o, a)] * b[j][(kk, k2)]
                    })
                }
                Whitened::Dense(tw) => {
                    let fl = uk.nrows();
                    uk.transpose() * tw.as_ref().subrows(kk * fl, fl)
                }
            };
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(lu[kk].as_ref(), block.as_mut(), faer::Par::Seq);
            k.as_mut().subrows_mut(kk * n, n).copy_from(&block);
        }
        let (mut phi, s, _) =
            crate::linalg::thin_svd_checked(k.as_ref()).map_err(|e| Error::decomposition("SVD of the whitened CCA matrix", e))?;
        let corr: Vec<f64> = s.iter().take(2 * n).copied().collect();
        for (kk, l) in lu.iter().enumerate() {
            faer::linalg::triangular_solve::solve_upper_triangular_in_place(
                l.transpose(),
                phi.as_mut().subrows_mut(kk * n, n),
                faer::Par::Seq,
            );
        }
        Ok((phi, corr))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The block whitening of Θ gives the canonical correlations of the
    /// dense computation (Θ built entry by entry, ΘᵀΘ + ν2 I factored
    /// whole): both are singular values of Uᵀ Θ W⁻ᵀ for some W with
    /// W Wᵀ = ΘᵀΘ + ν2 I. 1e-10 is f64 rounding through two Cholesky
    /// factors of condition ≤ 1e4 (ν2 = 1e-2 against entries of order 1).
    #[test]
    fn block_whitening_matches_the_dense_cca() {
        let (pi, f, l) = (5, 3, 2);
        let entry = |a: usize, b: usize, j: usize| ((a * 7 + b * 7 + j * 3) as f64).sin() + if a == b { 2.0 } else { 0.0 };
        let g: Vec<Mat<f64>> = (0..f).map(|j| Mat::from_fn(pi, pi, |a, b| entry(a.min(b), a.max(b), j))).collect();
        let target = Target::Blocks { g, outputs: l };
        let theta = target.dense();
        let u = Mat::from_fn(l * f * pi, 4, |i, j| ((i * 5 + j * 11) as f64).cos());
        let nu2 = 1e-2;
        let mut ctt = theta.transpose() * &theta;
        for i in 0..ctt.nrows() {
            ctt[(i, i)] += nu2;
        }
        let dense = right_whiten((u.transpose() * &theta).as_ref(), ctt, "test").unwrap();
        let Whitened::Blocks { b, outputs } = Whitened::new(&target, nu2).unwrap() else { panic!("blocks") };
        // Uᵀ Θ W⁻ᵀ from the blocks: column (j, o, k'), row a: Σ_k U[(k, j, o), a] B_j[k, k'].
        let blocks = Mat::from_fn(4, l * f * pi, |a, c| {
            let (j, o, k2) = (c / (outputs * pi), (c / pi) % outputs, c % pi);
            (0..pi).map(|k| u[(k * f * l + j * l + o, a)] * b[j][(k, k2)]).sum::<f64>()
        });
        let (sd, sb) = (dense.singular_values().unwrap(), blocks.singular_values().unwrap());
        for (x, y) in sd.iter().zip(&sb) {
            assert!((x - y).abs() < 1e-10 * sd[0], "{sd:?} vs {sb:?}");
        }
    }
}
