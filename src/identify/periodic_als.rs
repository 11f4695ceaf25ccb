//! The common-basis refinement for large problems: alternating least
//! squares on the local-model misfit of `periodic.rs`, for n²π unknowns
//! beyond what the numeric-Jacobian Levenberg–Marquardt can afford (the §3.9
//! wind turbine has n²π = 1715).
//!
//! With T_0 = I (which fixes the common similarity transformation), the
//! residuals
//!
//! ```text
//! A'_k T_k − T_{k+1} A(µ_k),   B'_k − T_{k+1} B(µ_k),   K'_k − T_{k+1} K,   C'_k T_k − C(µ_k)
//! ```
//!
//! are linear in the LPV matrices for fixed T and linear in T_1 … T_{π−1}
//! for fixed LPV matrices. Each half-step is an exact least-squares solve,
//! so the sum of squares never increases. The T-step's normal equations are
//! block-cyclic-tridiagonal in blocks of n² and are assembled blockwise and
//! solved by one Cholesky factorisation of (π − 1) n² unknowns.

use crate::error::{Error, Result};
use crate::linalg::lstsq_rows;
use faer::{Mat, MatRef, Side};

/// The local models of every phase (in the phases' own bases).
pub(super) struct Local<'a> {
    pub a: &'a [Mat<f64>],
    pub b: &'a [Mat<f64>],
    pub k: &'a [Mat<f64>],
    pub c: &'a [Mat<f64>],
    pub sched: &'a [Vec<f64>],
}

/// LPV matrices of model 3.1 for the misfit (A, B, C varying; K constant).
struct Lpv {
    a: Vec<Mat<f64>>,
    b: Vec<Mat<f64>>,
    k: Mat<f64>,
    c: Vec<Mat<f64>>,
}

fn kron(p: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Mat<f64> {
    let (a, b, c, d) = (p.nrows(), p.ncols(), q.nrows(), q.ncols());
    Mat::from_fn(a * c, b * d, |r, s| p[(r / c, s / d)] * q[(r % c, s % d)])
}

fn vec_of(m: MatRef<'_, f64>) -> Vec<f64> {
    (0..m.ncols()).flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)])).collect()
}

/// Σ_i µ_i X_i over every part, also for a single one (unlike
/// `model::combine`, which reads a one-element list as a constant matrix):
/// the LPV fit above weights each part by its µ component.
fn combine(parts: &[Mat<f64>], mu: &[f64]) -> Mat<f64> {
    let mut out = Mat::zeros(parts[0].nrows(), parts[0].ncols());
    for (p, &w) in parts.iter().zip(mu) {
        out += faer::Scale(w) * p;
    }
    out
}

/// Least squares min ‖M x − v‖ for M given by rows (rows × unknowns).
fn solve_rows(m: &Mat<f64>, v: &[f64], what: &str) -> Result<Vec<f64>> {
    let vt = Mat::from_fn(1, v.len(), |_, j| v[j]);
    let th = lstsq_rows(m.transpose(), vt.as_ref(), what)?.theta;
    Ok((0..th.ncols()).map(|j| th[(0, j)]).collect())
}

impl Local<'_> {
    fn dims(&self) -> (usize, usize, usize, usize, usize) {
        (self.a.len(), self.a[0].nrows(), self.b[0].ncols(), self.c[0].nrows(), self.sched[0].len())
    }

    /// The LPV matrices that fit the local models best for fixed T.
    fn lpv_for(&self, t: &[Mat<f64>]) -> Result<Lpv> {
        let (pi, n, r, l, m) = self.dims();
        // T_{k+1} Σ_i µ_i X_i = Y_k for X = A (Y = A'_k T_k), B (Y = B'_k): vec form
        // Σ_i µ_i (I ⊗ T_{k+1}) vec X_i.
        let fit_right = |cols: usize, target: &dyn Fn(usize) -> Mat<f64>, varying: bool| -> Result<Vec<Mat<f64>>> {
            let parts = if varying { m } else { 1 };
            let rows_per = n * cols;
            let mut mm = Mat::zeros(pi * rows_per, parts * rows_per);
            let mut v = Vec::with_capacity(pi * rows_per);
            for k in 0..pi {
                let big = kron(Mat::<f64>::identity(cols, cols).as_ref(), t[(k + 1) % pi].as_ref());
                for i in 0..parts {
                    let w = if varying { self.sched[k][i] } else { 1.0 };
                    mm.as_mut().submatrix_mut(k * rows_per, i * rows_per, rows_per, rows_per).copy_from(faer::Scale(w) * &big);
                }
                v.extend(vec_of(target(k).as_ref()));
            }
            let x = solve_rows(&mm, &v, "common-basis refinement (LPV matrices)")?;
            Ok((0..parts).map(|i| Mat::from_fn(n, cols, |a, b| x[i * rows_per + b * n + a])).collect())
        };
        let a = fit_right(n, &|k| &self.a[k] * &t[k], true)?;
        let b = fit_right(r, &|k| self.b[k].clone(), true)?;
        let k = fit_right(l, &|k| self.k[k].clone(), false)?.remove(0);
        // Σ µ_i C_i = C'_k T_k: entrywise regression on µ_k.
        let reg = Mat::from_fn(m, pi, |i, k| self.sched[k][i]);
        let tgt = Mat::from_fn(l * n, pi, |e, k| (&self.c[k] * &t[k])[(e % l, e / l)]);
        let th = lstsq_rows(reg.as_ref(), tgt.as_ref(), "common-basis refinement (C)")?.theta;
        let c = (0..m).map(|i| Mat::from_fn(l, n, |a, b| th[(b * l + a, i)])).collect();
        Ok(Lpv { a, b, k, c })
    }

    /// The sum of squared residuals.
    fn cost(&self, t: &[Mat<f64>], x: &Lpv) -> f64 {
        let pi = self.a.len();
        (0..pi)
            .map(|k| {
                let (mu, t1) = (&self.sched[k], &t[(k + 1) % pi]);
                (&self.a[k] * &t[k] - t1 * combine(&x.a, mu)).squared_norm_l2()
                    + (&self.b[k] - t1 * combine(&x.b, mu)).squared_norm_l2()
                    + (&self.k[k] - t1 * &x.k).squared_norm_l2()
                    + (&self.c[k] * &t[k] - combine(&x.c, mu)).squared_norm_l2()
            })
            .sum()
    }

    /// T_1 … T_{π−1} (T_0 = I) that fit the local models best for fixed LPV matrices.
    fn t_for(&self, x: &Lpv) -> Result<Vec<Mat<f64>>> {
        let (pi, n, _, _, _) = self.dims();
        let nn = n * n;
        let unknowns = (pi - 1) * nn;
        let mut normal = Mat::<f64>::zeros(unknowns, unknowns);
        let mut rhs = vec![0.0; unknowns];
        let eye = Mat::<f64>::identity(n, n);
        // One residual block Σ_s M_s vec T_{k_s} − c: accumulate MᵀM and Mᵀc;
        // terms in T_0 = I move to the constant.
        let mut add = |terms: &[(usize, Mat<f64>)], c: Vec<f64>| {
            let mut c = c;
            let vec_eye = vec_of(eye.as_ref());
            for (k, m) in terms {
                if *k == 0 {
                    for (i, ci) in c.iter_mut().enumerate() {
                        *ci -= (0..nn).map(|j| m[(i, j)] * vec_eye[j]).sum::<f64>();
                    }
                }
            }
            for (ka, ma) in terms.iter().filter(|(k, _)| *k != 0) {
                let oa = (ka - 1) * nn;
                for (kb, mb) in terms.iter().filter(|(k, _)| *k != 0) {
                    let ob = (kb - 1) * nn;
                    let block = ma.transpose() * mb;
                    let mut dst = normal.as_mut().submatrix_mut(oa, ob, nn, nn);
                    dst += &block;
                }
                for j in 0..nn {
                    rhs[oa + j] += (0..c.len()).map(|i| ma[(i, j)] * c[i]).sum::<f64>();
                }
            }
        };
        for k in 0..pi {
            let (mu, k1) = (&self.sched[k], (k + 1) % pi);
            let (a, b, c) = (combine(&x.a, mu), combine(&x.b, mu), combine(&x.c, mu));
            // A'_k T_k − T_{k+1} A_k = 0.
            add(&[(k, kron(eye.as_ref(), self.a[k].as_ref())), (k1, faer::Scale(-1.0) * kron(a.transpose(), eye.as_ref()))], vec![0.0; nn]);
            // T_{k+1} B_k = B'_k; T_{k+1} K = K'_k; C'_k T_k = C_k.
            add(&[(k1, kron(b.transpose(), eye.as_ref()))], vec_of(self.b[k].as_ref()));
            add(&[(k1, kron(x.k.transpose(), eye.as_ref()))], vec_of(self.k[k].as_ref()));
            add(&[(k, kron(eye.as_ref(), self.c[k].as_ref()))], vec_of(c.as_ref()));
        }
        // A tiny ridge keeps the factorisation defined where a T is unobserved.
        let ridge = 1e-12 * (0..unknowns).map(|i| normal[(i, i)]).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        for i in 0..unknowns {
            normal[(i, i)] += ridge;
        }
        let chol = normal.llt(Side::Lower).map_err(|_| Error::Numerical("common-basis refinement: normal equations of T".into()))?;
        use faer::prelude::*;
        let sol = chol.solve(Mat::from_fn(unknowns, 1, |i, _| rhs[i]));
        let mut t = vec![eye.clone()];
        for k in 1..pi {
            t.push(Mat::from_fn(n, n, |a, b| sol[((k - 1) * nn + b * n + a, 0)]));
        }
        Ok(t)
    }

    /// A start that assumes C and K nearly constant: C'_k T_k = C'_0 and
    /// T_k K = K'_{k−1} with K = K'_{π−1} (so that T_0 = I).
    pub fn output_start(&self) -> Result<Vec<Mat<f64>>> {
        let (pi, n, _, _, _) = self.dims();
        let eye = Mat::<f64>::identity(n, n);
        let kbar = &self.k[pi - 1];
        let mut t = vec![eye.clone()];
        for k in 1..pi {
            let m1 = kron(eye.as_ref(), self.c[k].as_ref());
            let m2 = kron(kbar.transpose(), eye.as_ref());
            let mut mm = Mat::zeros(m1.nrows() + m2.nrows(), n * n);
            mm.as_mut().subrows_mut(0, m1.nrows()).copy_from(&m1);
            mm.as_mut().subrows_mut(m1.nrows(), m2.nrows()).copy_from(&m2);
            let mut v = vec_of(self.c[0].as_ref());
            v.extend(vec_of(self.k[k - 1].as_ref()));
            let x = solve_rows(&mm, &v, "common-basis refinement (start)")?;
            t.push(Mat::from_fn(n, n, |a, b| x[b * n + a]));
        }
        Ok(t)
    }

    /// Alternating least squares from `start` (any gauge: normalised to
    /// T_0 = I first); stops when a sweep lowers the sum of squares by less
    /// than `tol` relative, or after `max_sweeps`.
    pub fn refine(&self, start: &[Mat<f64>], tol: f64, max_sweeps: usize) -> Result<Vec<Mat<f64>>> {
        use faer::prelude::*;
        let t0 = start[0].partial_piv_lu();
        let n = start[0].nrows();
        let t0_inv = t0.solve(Mat::<f64>::identity(n, n));
        if !t0_inv.norm_max().is_finite() {
            return Err(Error::Numerical("common-basis refinement: the start's T_0 is singular".into()));
        }
        let mut t: Vec<Mat<f64>> = start.iter().map(|tk| tk * &t0_inv).collect();
        let mut x = self.lpv_for(&t)?;
        let mut cost = self.cost(&t, &x);
        for _ in 0..max_sweeps {
            let tn = self.t_for(&x)?;
            let xn = self.lpv_for(&tn)?;
            let cn = self.cost(&tn, &xn);
            let improved = cn < cost;
            let rel = if cost > 0.0 { (cost - cn) / cost } else { 0.0 };
            if improved {
                t = tn;
                x = xn;
                cost = cn;
            }
            if !improved || rel < tol {
                break;
            }
        }
        Ok(t)
    }
}
