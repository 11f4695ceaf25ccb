//! Periodic-scheduling LPV identification (thesis chapter 3, Algorithms 3.1
//! and 3.2): the data are batched by phase (eq. 3.7–3.8), each phase is an
//! LTI ARX problem (3.9), Γ_k·K_k·Z_k is built by (3.10) (PBSID) or (3.11)
//! (PBSIDopt, reusing the i = 0 solutions of the following phases), and each
//! phase's SVD (3.12) gives its states in its own basis. The common basis
//! comes from the regularised canonical-correlation problem of Theorem 3.2
//! with the kernel Θ = M Mᵀ (§3.4.2, §3.5); the interleaved states are then
//! realised with model (3.1): A, B, C, D varying, K constant.

use super::{Options, Projection};
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::linalg::lstsq_rows;
use crate::solve::SolveReport;
use faer::{Mat, MatRef, Side};

/// One phase's projection: the left singular vectors, singular values and
/// right singular vectors of Γ_k·K_k·Z_k (f·l × Π_k).
#[derive(Clone, Debug)]
struct Phase {
    u: Mat<f64>,
    s: Vec<f64>,
    v: Mat<f64>,
}

/// The order-independent part of a periodic identification.
#[derive(Clone, Debug)]
pub(crate) struct PeriodicParts {
    period: usize,
    phases: Vec<Phase>,
    /// Θ = M Mᵀ (l·f·π square, Theorem 3.2).
    theta: Mat<f64>,
    nu1: f64,
    nu2: f64,
    columns: usize,
}

/// z_k = [u_k; y_k] at sample t.
fn z_at(data: &Dataset, t: usize, i: usize) -> f64 {
    let r = data.inputs();
    if i < r {
        data.u()[(i, t)]
    } else {
        data.y()[(i - r, t)]
    }
}

/// Columns τ of phase k: the sample k + τπ starts a full window.
fn phase_columns(k: usize, period: usize, nt: usize) -> usize {
    if k >= nt {
        0
    } else {
        (nt - 1 - k) / period + 1
    }
}

pub(super) fn project(data: &Dataset, opts: &Options) -> Result<Projection> {
    let (p, f, l, r) = (opts.past, opts.future, data.outputs(), data.inputs());
    let period = opts.period.ok_or_else(|| Error::option("--period", "the periodic methods need the scheduling period in samples"))?;
    if period == 0 {
        return Err(Error::option("--period", "the period must be at least 1 sample"));
    }
    if data.scheduling() == 0 {
        return Err(Error::option("--scheduling", "the periodic methods need the scheduling columns (for Θ and the realisation)"));
    }
    for (name, v) in [("--nu1", opts.nu1), ("--nu2", opts.nu2)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::option(name, format!("the CCA regularisation must be positive, got {v}")));
        }
    }
    let nz = r + l;
    let widest = if opts.method.is_opt() { p } else { p + f - 1 };
    let q = widest * nz + if opts.feedthrough { r } else { 0 };
    // Every phase needs at least q columns (its ARX problem determined) and
    // the data at least p + f + 1 periods.
    let periods_needed = (p + f + 1).max(q);
    let minimum = periods_needed * period + p + f - 1;
    let nt = data.check_windows(p, f, periods_needed * period, &format!("the periodic methods need at least {periods_needed} periods of {period} samples per phase ({q} regressors per phase ARX problem, and p + f + 1 periods)"))?;
    debug_assert!(data.samples() >= minimum);
    for k in 0..period {
        let t0 = k + p;
        let mu0: Vec<f64> = (0..data.scheduling()).map(|i| data.mu()[(i, t0)]).collect();
        let mut t = t0 + period;
        while t < data.samples() {
            for (i, &v) in mu0.iter().enumerate() {
                let w = data.mu()[(i, t)];
                if (w - v).abs() > 1e-9 * (1.0 + v.abs()) {
                    return Err(Error::option("--period", format!("the scheduling is not periodic with period {period}: {} at sample {t} is {w}, at sample {t0} it is {v}", data.scheduling_names()[i])));
                }
            }
            t += period;
        }
    }

    // Per phase k and regression i: θ_{k,i} of (3.9), columns τ with k + τπ < Ñ.
    let regress = |k: usize, i: usize| -> Result<(Mat<f64>, usize)> {
        let cols = phase_columns(k, period, nt);
        let w = p + i;
        let rows = w * nz + if opts.feedthrough { r } else { 0 };
        let reg = Mat::from_fn(rows, cols, |row, tau| {
            let t = k + tau * period;
            if row < w * nz {
                z_at(data, t + row / nz, row % nz)
            } else {
                data.u()[(row - w * nz, t + w)]
            }
        });
        let y = Mat::from_fn(l, cols, |o, tau| data.y()[(o, k + tau * period + w)]);
        let ls = lstsq_rows(reg.as_ref(), y.as_ref(), "periodic ARX (3.9)")?;
        Ok((ls.theta, ls.rank))
    };
    let mut reports = Vec::new();
    let first_rows: Vec<Mat<f64>> = if opts.method.is_opt() {
        (0..period)
            .map(|k| {
                let (theta, rank) = regress(k, 0)?;
                reports.push(SolveReport::least_squares(rank));
                Ok(theta)
            })
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    let mut phases = Vec::with_capacity(period);
    let mut gkz_all = Mat::zeros(f * l, nt);
    for k in 0..period {
        // Γ_k K_k (f·l × p·(r+l)), by (3.11) or (3.10).
        let mut gk = Mat::zeros(f * l, p * nz);
        for i in 0..f {
            if opts.method.is_opt() {
                // Block row i: [0 (i blocks), first p − i blocks of C K^p of phase k + i].
                let theta = &first_rows[(k + i) % period];
                gk.as_mut().submatrix_mut(i * l, i * nz, l, (p - i) * nz).copy_from(theta.as_ref().subcols(0, (p - i) * nz));
            } else {
                let (theta, rank) = regress(k, i)?;
                reports.push(SolveReport::least_squares(rank));
                gk.as_mut().submatrix_mut(i * l, 0, l, p * nz).copy_from(theta.as_ref().subcols(0, p * nz));
            }
        }
        let cols = phase_columns(k, period, nt);
        let zk = Mat::from_fn(p * nz, cols, |row, tau| z_at(data, k + tau * period + row / nz, row % nz));
        let gkz = &gk * &zk;
        for tau in 0..cols {
            gkz_all.as_mut().col_mut(k + tau * period).copy_from(gkz.col(tau));
        }
        let svd = gkz.thin_svd().map_err(|_| Error::Numerical(format!("SVD of Γ·K·Z of phase {k} (3.12)")))?;
        phases.push(Phase { u: svd.U().to_owned(), s: svd.S().column_vector().iter().copied().collect(), v: svd.V().to_owned() });
    }
    let theta = theta_kernel(data, period, p, f);
    // Singular values for order selection: the mean over the phases.
    let count = phases.iter().map(|ph| ph.s.len()).min().unwrap_or(0);
    let mean_s: Vec<f64> = (0..count).map(|j| phases.iter().map(|ph| ph.s[j]).sum::<f64>() / period as f64).collect();
    let parts = PeriodicParts { period, phases, theta, nu1: opts.nu1, nu2: opts.nu2, columns: nt };
    Projection::periodic(gkz_all, mean_s, p, f, l, reports, parts)
}

/// Θ = M Mᵀ of Theorem 3.2: block (k, k'), row block j = 1..f:
/// Π_{t=0}^{j-1} (mu_{k+p+t}ᵀ mu_{k'+p+t}) · I_l.
fn theta_kernel(data: &Dataset, period: usize, p: usize, f: usize) -> Mat<f64> {
    let l = data.outputs();
    let mu = data.mu();
    let dot = |a: usize, b: usize| (0..mu.nrows()).map(|i| mu[(i, a)] * mu[(i, b)]).sum::<f64>();
    let size = l * f * period;
    let mut theta = Mat::zeros(size, size);
    for k in 0..period {
        for k2 in 0..period {
            let mut prod = 1.0;
            for j in 0..f {
                prod *= dot(k + p + j, k2 + p + j);
                for o in 0..l {
                    theta[(k * f * l + j * l + o, k2 * f * l + j * l + o)] = prod;
                }
            }
        }
    }
    theta
}

/// Inverse of a lower-triangular Cholesky factor applied from the left:
/// L⁻¹ B.
fn lower_solve(l: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut x = b.to_owned();
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(l, x.as_mut(), faer::Par::Seq);
    x
}

impl PeriodicParts {
    /// The common-basis states for order n (§3.4.2): the regularised CCA of
    /// U = blockdiag(U_k[:, :n]) against Θ, solved by whitening with the
    /// Cholesky factors of UᵀU + ν1 I and ΘᵀΘ + ν2 I and an SVD (equivalent
    /// to the generalised eigenproblem of §3.4.2; the singular values are the
    /// canonical correlations). Returns the n × Ñ states (x_{p+t} in column t)
    /// and the n largest canonical correlations.
    pub(crate) fn states(&self, n: usize) -> Result<(Mat<f64>, Vec<f64>)> {
        let (pi, fl) = (self.period, self.phases[0].u.nrows());
        if let Some((k, ph)) = self.phases.iter().enumerate().find(|(_, ph)| ph.s.len() < n) {
            return Err(Error::option("--order", format!("order {n} exceeds the {} singular values of phase {k}", ph.s.len())));
        }
        let mut u = Mat::zeros(fl * pi, n * pi);
        for (k, ph) in self.phases.iter().enumerate() {
            u.as_mut().submatrix_mut(k * fl, k * n, fl, n).copy_from(ph.u.as_ref().subcols(0, n));
        }
        let mut cuu = u.transpose() * &u;
        for i in 0..cuu.nrows() {
            cuu[(i, i)] += self.nu1;
        }
        let mut ctt = self.theta.transpose() * &self.theta;
        for i in 0..ctt.nrows() {
            ctt[(i, i)] += self.nu2;
        }
        let lu = cuu.llt(Side::Lower).map_err(|_| Error::Numerical("Cholesky of UᵀU + ν1 I (CCA)".into()))?;
        let lt = ctt.llt(Side::Lower).map_err(|_| Error::Numerical("Cholesky of ΘᵀΘ + ν2 I (CCA); raise --nu2".into()))?;
        let cut = u.transpose() * &self.theta; // nπ × lfπ
        // K = Lu⁻¹ Cut Lt⁻ᵀ.
        let a = lower_solve(lu.L(), cut.as_ref()); // Lu⁻¹ Cut
        let k = lower_solve(lt.L(), a.transpose()).transpose().to_owned(); // (Lt⁻¹ (Lu⁻¹Cut)ᵀ)ᵀ
        let svd = k.thin_svd().map_err(|_| Error::Numerical("SVD of the whitened CCA matrix".into()))?;
        let corr: Vec<f64> = svd.S().column_vector().iter().take(n).copied().collect();
        // φ = Lu⁻ᵀ P_n: stacks T_0 … T_{π−1}.
        let pn = svd.U().subcols(0, n).to_owned();
        let mut phi = pn;
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(lu.L().transpose(), phi.as_mut(), faer::Par::Seq);
        // x (common basis) = T_k⁻¹ Σ_n V_nᵀ for every column of phase k.
        let mut states = Mat::zeros(n, self.columns);
        for (kk, ph) in self.phases.iter().enumerate() {
            let tk = phi.as_ref().subrows(kk * n, n).to_owned();
            let xk = Mat::from_fn(n, ph.v.nrows(), |i, tau| ph.s[i] * ph.v[(tau, i)]);
            let lu_t = tk.partial_piv_lu();
            use faer::prelude::*;
            let x = lu_t.solve(&xk);
            if x.col_iter().any(|c| c.iter().any(|v| !v.is_finite())) {
                return Err(Error::Numerical(format!("the common-basis transformation of phase {kk} is singular: the intersection is not determined (try a larger --nu2)")));
            }
            for tau in 0..ph.v.nrows() {
                states.as_mut().col_mut(kk + tau * self.period).copy_from(x.col(tau));
            }
        }
        Ok((states, corr))
    }
}
