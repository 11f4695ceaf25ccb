//! The common-basis refinement for large problems: the local-model misfit
//! of `local.rs` minimised jointly over the transformations and the LPV
//! matrices, for n²π unknowns beyond what the numeric-Jacobian
//! Levenberg–Marquardt on T alone can afford (the §3.9 wind turbine has
//! n²π = 1715).
//!
//! With T_0 = I (which fixes the common similarity transformation), the
//! residuals
//!
//! ```text
//! A'_k T_k − T_{k+1} A(µ_k),   B'_k − T_{k+1} B(µ_k),   K'_k − T_{k+1} K(µ_k),   C'_k T_k − C(µ_k)
//! ```
//!
//! are bilinear: linear in the LPV matrices for fixed T and in T_1 … T_{π−1}
//! for fixed LPV matrices. Alternating the two exact least-squares half-steps
//! (tried first) crawls along the misfit's flat valleys: on the noise-free
//! §3.9 turbine it went from 0.29 to 0.09 in 800 sweeps where the true basis
//! has 1e-14. Levenberg–Marquardt on both at once, with the analytic
//! Jacobian assembled phase by phase (each phase's residuals touch T_k,
//! T_{k+1} and the LPV parts only), reaches 2e-5 in 100 iterations there.

use crate::error::{Error, Result};
use crate::linalg::lstsq_rows;
use crate::model::Structure;
use crate::solve::lm::{levenberg_marquardt, LmProblem, LmSettings};
use faer::{Mat, MatRef};

/// The local models of every phase (in the phases' own bases).
pub(super) struct Local<'a> {
    pub a: &'a [Mat<f64>],
    pub b: &'a [Mat<f64>],
    pub k: &'a [Mat<f64>],
    pub c: &'a [Mat<f64>],
    pub sched: &'a [Vec<f64>],
    /// Which of A, B, C, K vary with µ in the LPV model fitted (model 3.1:
    /// A, B and C, not K); D plays no part in the misfit.
    pub varying: Structure,
}

/// LPV matrices for the misfit: one part per µ component where the matrix
/// varies, a single constant part where it does not.
pub(super) struct Lpv {
    pub(super) a: Vec<Mat<f64>>,
    pub(super) b: Vec<Mat<f64>>,
    pub(super) k: Vec<Mat<f64>>,
    pub(super) c: Vec<Mat<f64>>,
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
pub(super) fn combine(parts: &[Mat<f64>], mu: &[f64], varying: bool) -> Mat<f64> {
    if !varying {
        return parts[0].clone();
    }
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
    pub(super) fn dims(&self) -> (usize, usize, usize, usize, usize) {
        (self.a.len(), self.a[0].nrows(), self.b[0].ncols(), self.c[0].nrows(), self.sched[0].len())
    }

    /// The LPV matrices that fit the local models best for fixed T.
    pub(super) fn lpv_for(&self, t: &[Mat<f64>]) -> Result<Lpv> {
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
        let v = self.varying;
        let a = fit_right(n, &|k| &self.a[k] * &t[k], v.a.varies())?;
        let b = fit_right(r, &|k| self.b[k].clone(), v.b.varies())?;
        let k = fit_right(l, &|k| self.k[k].clone(), v.k.varies())?;
        // Σ µ_i C_i = C'_k T_k (or one constant C): entrywise regression on µ_k.
        let m = if v.c.varies() { m } else { 1 };
        let reg = Mat::from_fn(m, pi, |i, k| if v.c.varies() { self.sched[k][i] } else { 1.0 });
        let tgt = Mat::from_fn(l * n, pi, |e, k| (&self.c[k] * &t[k])[(e % l, e / l)]);
        let th = lstsq_rows(reg.as_ref(), tgt.as_ref(), "common-basis refinement (C)")?.theta;
        let c = (0..m).map(|i| Mat::from_fn(l, n, |a, b| th[(b * l + a, i)])).collect();
        Ok(Lpv { a, b, k, c })
    }

    /// The sum of squared residuals.
    pub(super) fn cost(&self, t: &[Mat<f64>], x: &Lpv) -> f64 {
        let (pi, v) = (self.a.len(), self.varying);
        (0..pi)
            .map(|k| {
                let (mu, t1) = (&self.sched[k], &t[(k + 1) % pi]);
                (&self.a[k] * &t[k] - t1 * combine(&x.a, mu, v.a.varies())).squared_norm_l2()
                    + (&self.b[k] - t1 * combine(&x.b, mu, v.b.varies())).squared_norm_l2()
                    + (&self.k[k] - t1 * combine(&x.k, mu, v.k.varies())).squared_norm_l2()
                    + (&self.c[k] * &t[k] - combine(&x.c, mu, v.c.varies())).squared_norm_l2()
            })
            .sum()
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
}

/// Where each unknown of the joint problem sits in the parameter vector:
/// T_1 … T_{π−1} (n² each, column-major), then the parts of A, B, K, C.
struct Layout {
    n: usize,
    r: usize,
    l: usize,
    pi: usize,
    parts_a: usize,
    parts_b: usize,
    parts_k: usize,
    parts_c: usize,
}

impl Layout {
    fn t(&self, k: usize) -> Option<usize> {
        (k != 0).then(|| (k - 1) * self.n * self.n)
    }
    fn a(&self) -> usize {
        (self.pi - 1) * self.n * self.n
    }
    fn b(&self) -> usize {
        self.a() + self.parts_a * self.n * self.n
    }
    fn k(&self) -> usize {
        self.b() + self.parts_b * self.n * self.r
    }
    fn c(&self) -> usize {
        self.k() + self.parts_k * self.n * self.l
    }
    fn len(&self) -> usize {
        self.c() + self.parts_c * self.l * self.n
    }
}

impl Local<'_> {
    fn layout(&self) -> Layout {
        let (pi, n, r, l, m) = self.dims();
        let v = self.varying;
        let p = |var: bool| if var { m } else { 1 };
        Layout { n, r, l, pi, parts_a: p(v.a.varies()), parts_b: p(v.b.varies()), parts_k: p(v.k.varies()), parts_c: p(v.c.varies()) }
    }

    fn pack(&self, t: &[Mat<f64>], x: &Lpv) -> Vec<f64> {
        let mut out: Vec<f64> = t[1..].iter().flat_map(|m| vec_of(m.as_ref())).collect();
        for parts in [&x.a, &x.b, &x.k, &x.c] {
            out.extend(parts.iter().flat_map(|m| vec_of(m.as_ref())));
        }
        out
    }

    fn unpack(&self, th: &[f64]) -> (Vec<Mat<f64>>, Lpv) {
        let lay = self.layout();
        let (n, r, l) = (lay.n, lay.r, lay.l);
        let mat = |off: usize, rows: usize, cols: usize| Mat::from_fn(rows, cols, |a, b| th[off + b * rows + a]);
        let mut t = vec![Mat::<f64>::identity(n, n)];
        for k in 1..lay.pi {
            t.push(mat(lay.t(k).expect("k > 0"), n, n));
        }
        let parts = |off: usize, count: usize, rows: usize, cols: usize| {
            (0..count).map(|i| mat(off + i * rows * cols, rows, cols)).collect::<Vec<_>>()
        };
        let x = Lpv {
            a: parts(lay.a(), lay.parts_a, n, n),
            b: parts(lay.b(), lay.parts_b, n, r),
            k: parts(lay.k(), lay.parts_k, n, l),
            c: parts(lay.c(), lay.parts_c, l, n),
        };
        (t, x)
    }

    /// Gauss–Newton normal equations JᵀJ and Jᵀr of the joint problem at
    /// (t, x), assembled phase by phase: every residual block of phase k
    /// depends only on T_k, T_{k+1} and the LPV parts, and every Jacobian
    /// piece is a scaled Kronecker product s (P ⊗ Q), so a block of JᵀJ is
    /// s s' (PᵀP') ⊗ (QᵀQ') and a block of Jᵀr is vec(Qᵀ R P): n × n products
    /// instead of n² × n² ones.
    fn normal_equations(&self, t: &[Mat<f64>], x: &Lpv) -> (Mat<f64>, Vec<f64>) {
        let lay = self.layout();
        let (pi, n, r, l) = (lay.pi, lay.n, lay.r, lay.l);
        let v = self.varying;
        let total = lay.len();
        let mut normal = Mat::<f64>::zeros(total, total);
        let mut grad = vec![0.0; total];
        for k in 0..pi {
            let (mu, k1) = (&self.sched[k], (k + 1) % pi);
            let w = |var: bool, i: usize| if var { mu[i] } else { 1.0 };
            let (ak, bk, kk, ck) = (
                combine(&x.a, mu, v.a.varies()),
                combine(&x.b, mu, v.b.varies()),
                combine(&x.k, mu, v.k.varies()),
                combine(&x.c, mu, v.c.varies()),
            );
            // Residual blocks (as matrices) with their Jacobian pieces.
            let mut blocks: Vec<(Mat<f64>, Vec<Piece>)> = Vec::new();
            // A'_k T_k − T_{k+1} A_k.
            let mut jac = Vec::new();
            if let Some(o) = lay.t(k) {
                jac.push(Piece { off: o, s: 1.0, p: Factor::Eye(n), q: Factor::M(self.a[k].clone()) });
            }
            if let Some(o) = lay.t(k1) {
                jac.push(Piece { off: o, s: -1.0, p: Factor::M(ak.transpose().to_owned()), q: Factor::Eye(n) });
            }
            for i in 0..lay.parts_a {
                jac.push(Piece { off: lay.a() + i * n * n, s: -w(v.a.varies(), i), p: Factor::Eye(n), q: Factor::M(t[k1].clone()) });
            }
            blocks.push((&self.a[k] * &t[k] - &t[k1] * &ak, jac));
            // B'_k − T_{k+1} B_k and K'_k − T_{k+1} K_k.
            for (target, value, off, parts, var, cols) in
                [(&self.b[k], &bk, lay.b(), lay.parts_b, v.b.varies(), r), (&self.k[k], &kk, lay.k(), lay.parts_k, v.k.varies(), l)]
            {
                let mut jac = Vec::new();
                if let Some(o) = lay.t(k1) {
                    jac.push(Piece { off: o, s: -1.0, p: Factor::M(value.transpose().to_owned()), q: Factor::Eye(n) });
                }
                for i in 0..parts {
                    jac.push(Piece { off: off + i * n * cols, s: -w(var, i), p: Factor::Eye(cols), q: Factor::M(t[k1].clone()) });
                }
                blocks.push((target - &t[k1] * value, jac));
            }
            // C'_k T_k − C_k.
            let mut jac = Vec::new();
            if let Some(o) = lay.t(k) {
                jac.push(Piece { off: o, s: 1.0, p: Factor::Eye(n), q: Factor::M(self.c[k].clone()) });
            }
            for i in 0..lay.parts_c {
                jac.push(Piece { off: lay.c() + i * l * n, s: -w(v.c.varies(), i), p: Factor::Eye(n), q: Factor::Eye(l) });
            }
            blocks.push((&self.c[k] * &t[k] - &ck, jac));
            for (res, jac) in &blocks {
                for a in jac {
                    for b in jac {
                        let (pp, qq) = (a.p.tmul(&b.p), a.q.tmul(&b.q));
                        let rows = a.p.cols() * a.q.cols();
                        let cols = b.p.cols() * b.q.cols();
                        add_kron(normal.as_mut().submatrix_mut(a.off, b.off, rows, cols), a.s * b.s, &pp, &qq);
                    }
                    // (P ⊗ Q)ᵀ vec(R) = vec(Qᵀ R P).
                    let g = a.p.apply_right(&a.q.apply_left_t(res));
                    for c in 0..g.ncols() {
                        for i in 0..g.nrows() {
                            grad[a.off + c * g.nrows() + i] += a.s * g[(i, c)];
                        }
                    }
                }
            }
        }
        (normal, grad)
    }

    /// The damped Gauss–Newton step by the structure of JᵀJ: the T unknowns
    /// T_1 … T_{π−1} (n² each) couple only with their neighbours (phase k's
    /// A residual holds T_k and T_{k+1}; T_0 = I is fixed), so their block
    /// is block tridiagonal, bordered by the dense LPV unknowns. A block
    /// Cholesky of the tridiagonal part, the border's Schur complement and
    /// its Cholesky: (π−1)(n²)³ + c²(π−1)n² flops for c LPV unknowns instead
    /// of ((π−1)n² + c)³/3 (§3.9: 0.5 against 2.4 Gflop). `None` where a
    /// pivot block is not positive definite.
    fn block_arrow_step(&self, normal: &Mat<f64>, grad: &Mat<f64>, lambda: f64) -> Option<Mat<f64>> {
        use faer::linalg::triangular_solve::{solve_lower_triangular_in_place as lower, solve_upper_triangular_in_place as upper};
        use faer::Par::Seq;
        let lay = self.layout();
        let (s, b) = (lay.n * lay.n, lay.pi - 1);
        let total = normal.nrows();
        let c = total - b * s;
        let damp = |m: &mut Mat<f64>, at: usize| {
            for i in 0..m.nrows() {
                m[(i, i)] += lambda * normal[(at + i, at + i)].max(1e-12);
            }
        };
        let mut lkk: Vec<Mat<f64>> = Vec::with_capacity(b); // L_kk
        let mut lsub: Vec<Mat<f64>> = Vec::with_capacity(b); // L_{k+1,k}
        let mut gk: Vec<Mat<f64>> = Vec::with_capacity(b); // G_k = (E_k − G_{k−1} L_{k,k−1}ᵀ) L_kk⁻ᵀ
        for k in 0..b {
            let mut d = normal.as_ref().submatrix(k * s, k * s, s, s).to_owned();
            damp(&mut d, k * s);
            let mut e = normal.as_ref().submatrix(b * s, k * s, c, s).to_owned();
            if k > 0 {
                d -= &lsub[k - 1] * lsub[k - 1].transpose();
                e -= &gk[k - 1] * lsub[k - 1].transpose();
            }
            let l = d.llt(faer::Side::Lower).ok()?.L().to_owned();
            // X L⁻ᵀ = (L⁻¹ Xᵀ)ᵀ.
            let right = |x: Mat<f64>| {
                let mut xt = x.transpose().to_owned();
                lower(l.as_ref(), xt.as_mut(), Seq);
                xt.transpose().to_owned()
            };
            if k + 1 < b {
                lsub.push(right(normal.as_ref().submatrix((k + 1) * s, k * s, s, s).to_owned()));
            }
            gk.push(right(e));
            lkk.push(l);
        }
        let mut schur = normal.as_ref().submatrix(b * s, b * s, c, c).to_owned();
        damp(&mut schur, b * s);
        for g in &gk {
            schur -= g * g.transpose();
        }
        let ls = schur.llt(faer::Side::Lower).ok()?.L().to_owned();
        // Forward: y_k = L_kk⁻¹ (g_k − L_{k,k−1} y_{k−1}); y_F = L_S⁻¹ (g_F − Σ G_k y_k).
        let mut y: Vec<Mat<f64>> = Vec::with_capacity(b);
        for k in 0..b {
            let mut yk = grad.as_ref().subrows(k * s, s).to_owned();
            if k > 0 {
                yk -= &lsub[k - 1] * &y[k - 1];
            }
            lower(lkk[k].as_ref(), yk.as_mut(), Seq);
            y.push(yk);
        }
        let mut yf = grad.as_ref().subrows(b * s, c).to_owned();
        for (g, yk) in gk.iter().zip(&y) {
            yf -= g * yk;
        }
        lower(ls.as_ref(), yf.as_mut(), Seq);
        // Backward: x_F = L_S⁻ᵀ y_F; x_k = L_kk⁻ᵀ (y_k − L_{k+1,k}ᵀ x_{k+1} − G_kᵀ x_F).
        upper(ls.transpose(), yf.as_mut(), Seq);
        let mut step = Mat::zeros(total, 1);
        step.as_mut().subrows_mut(b * s, c).copy_from(&yf);
        let mut next: Option<Mat<f64>> = None;
        for k in (0..b).rev() {
            let mut xk = y[k].clone() - gk[k].transpose() * &yf;
            if let Some(xn) = &next {
                xk -= lsub[k].transpose() * xn;
            }
            upper(lkk[k].transpose(), xk.as_mut(), Seq);
            step.as_mut().subrows_mut(k * s, s).copy_from(&xk);
            next = Some(xk);
        }
        Some(step)
    }

    /// Levenberg–Marquardt on T_1 … T_{π−1} and the LPV matrices jointly
    /// from `start` (any gauge: normalised to T_0 = I first), with the
    /// analytic Jacobian of the bilinear residuals; stops when a step lowers
    /// the sum of squares by less than `tol` relative, or after
    /// `max_iterations`.
    pub fn refine_joint(&self, start: &[Mat<f64>], tol: f64, max_iterations: usize) -> Result<Vec<Mat<f64>>> {
        use faer::prelude::*;
        if start.len() < 2 {
            return Ok(start.to_vec());
        }
        let t0_inv = start[0].partial_piv_lu().solve(Mat::<f64>::identity(start[0].nrows(), start[0].nrows()));
        if !t0_inv.norm_max().is_finite() {
            return Err(Error::Numerical("common-basis refinement: the start's T_0 is singular".into()));
        }
        let t: Vec<Mat<f64>> = start.iter().map(|tk| tk * &t0_inv).collect();
        let x = self.lpv_for(&t)?;
        let settings = LmSettings {
            initial_lambda: 1e-3,
            shrink: 10.0,
            min_lambda: 1e-15,
            max_tries: 12,
            max_lambda: f64::INFINITY,
            relative_decrease: tol,
            max_iterations,
        };
        // The start's cost with its own T_0 (I up to rounding), as θ cannot hold it.
        let problem = Joint { local: self, start_cost: self.cost(&t, &x) };
        let theta = levenberg_marquardt(&problem, self.pack(&t, &x), &settings)?;
        Ok(self.unpack(&theta).0)
    }
}

/// One factor of a Kronecker product in the joint Jacobian.
enum Factor {
    /// The identity of this size.
    Eye(usize),
    M(Mat<f64>),
}

impl Factor {
    fn cols(&self) -> usize {
        match self {
            Factor::Eye(k) => *k,
            Factor::M(m) => m.ncols(),
        }
    }

    /// selfᵀ · other.
    fn tmul(&self, other: &Factor) -> Factor {
        match (self, other) {
            (Factor::Eye(k), Factor::Eye(_)) => Factor::Eye(*k),
            (Factor::Eye(_), Factor::M(m)) => Factor::M(m.clone()),
            (Factor::M(m), Factor::Eye(_)) => Factor::M(m.transpose().to_owned()),
            (Factor::M(a), Factor::M(b)) => Factor::M(a.transpose() * b),
        }
    }

    /// selfᵀ · r.
    fn apply_left_t(&self, r: &Mat<f64>) -> Mat<f64> {
        match self {
            Factor::Eye(_) => r.clone(),
            Factor::M(m) => m.transpose() * r,
        }
    }

    /// r · self.
    fn apply_right(&self, r: &Mat<f64>) -> Mat<f64> {
        match self {
            Factor::Eye(_) => r.clone(),
            Factor::M(m) => r * m,
        }
    }

    fn at(&self, i: usize, j: usize) -> f64 {
        match self {
            Factor::Eye(_) => f64::from(u8::from(i == j)),
            Factor::M(m) => m[(i, j)],
        }
    }

    fn rows(&self) -> usize {
        match self {
            Factor::Eye(k) => *k,
            Factor::M(m) => m.nrows(),
        }
    }
}

/// A Jacobian piece s (P ⊗ Q) on the unknowns from `off`.
struct Piece {
    off: usize,
    s: f64,
    p: Factor,
    q: Factor,
}

/// dst += s (P ⊗ Q), skipping the zeros of identity factors.
fn add_kron(mut dst: faer::MatMut<'_, f64>, s: f64, p: &Factor, q: &Factor) {
    let (qr, qc) = (q.rows(), q.cols());
    for pj in 0..p.cols() {
        for pi in 0..p.rows() {
            let w = s * p.at(pi, pj);
            if w == 0.0 {
                continue;
            }
            match q {
                Factor::Eye(_) => {
                    for d in 0..qr {
                        dst[(pi * qr + d, pj * qc + d)] += w;
                    }
                }
                Factor::M(m) => {
                    for qj in 0..qc {
                        for qi in 0..qr {
                            dst[(pi * qr + qi, pj * qc + qj)] += w * m[(qi, qj)];
                        }
                    }
                }
            }
        }
    }
}

/// The joint problem as a [`LmProblem`]: θ packs T_1 … T_{π−1} and the LPV
/// parts.
struct Joint<'a, 'b> {
    local: &'a Local<'b>,
    start_cost: f64,
}

impl LmProblem for Joint<'_, '_> {
    fn cost(&self, theta: &[f64]) -> Result<f64> {
        let (t, x) = self.local.unpack(theta);
        Ok(self.local.cost(&t, &x))
    }

    fn start_cost(&self, _theta: &[f64]) -> Result<f64> {
        Ok(self.start_cost)
    }

    fn normal_equations(&self, theta: &[f64]) -> Result<(Mat<f64>, Mat<f64>)> {
        let (t, x) = self.local.unpack(theta);
        let (normal, grad) = self.local.normal_equations(&t, &x);
        Ok((normal, Mat::from_fn(grad.len(), 1, |i, _| grad[i])))
    }

    fn damped_step(&self, normal: &Mat<f64>, grad: &Mat<f64>, lambda: f64) -> Option<Mat<f64>> {
        self.local.block_arrow_step(normal, grad, lambda)
    }
}
