//! The common-basis misfit (the cost of step 4's refinement) and its exact
//! Jacobian with respect to the stacked transformations.
//!
//! For the stacked transformations T (n π × n, used through Q, the Q of
//! its thin QR) the misfit fits four targets R by least squares on a
//! regression matrix Φ, the LPV matrices eliminated (variable projection):
//!
//! | piece | block row k of R | block row k of Φ (one column block per part i) |
//! |---|---|---|
//! | A | A'_k Q_k | µ_{k,i} Q_{k+1}, or Q_{k+1} for a constant A |
//! | B | B'_k     | as for A, by B's dependence |
//! | K | K'_k     | as for A, by K's dependence |
//! | C | C'_k Q_k | µ_{k,i} I_l, or I_l for a constant C |
//!
//! and the residual of each piece is r = R − Φ W with W = Φ⁺ R, taken column
//! by column, A, B, K, C in turn.
//!
//! **Jacobian.** Along a change dQ of Q (Golub and Pereyra's derivative of
//! a variable projection; Φ of full column rank, G = ΦᵀΦ):
//!
//! dr = P⊥ (dR − dΦ W) − Φ G⁻¹ dΦᵀ r = v − Φ G⁻¹ (Φᵀ v + dΦᵀ r),  v = dR − dΦ W.
//!
//! For a unit change of one entry (ρ, b) of Q, ρ = k n + a, dR has one
//! column (b) of block row k nonzero (A'_k's or C'_k's column a), dΦ one
//! row (row a of block row k − 1, the one built from Q_k), so v and dΦᵀ r
//! are sparse and all n²π directions share one factor of G (or one SVD of
//! an ill-conditioned Φ) and, per column of R, one product Φᵀ V and one
//! product Φ X, made in place in the Jacobian. That gives J_Q, the Jacobian
//! with respect to Q. The thin QR T = Q R_T moves by dQ = (I − QQᵀ) E R_T⁻¹ + Q Ω for a
//! change E of T, with Ω the skew-symmetric matrix whose strictly lower
//! part is that of Qᵀ E R_T⁻¹. For E the unit change of entry (ρ, c) of T,
//! with q = row ρ of Q and w = row c of R_T⁻¹, this gives the chain rule
//!
//! J_T e_(ρ,c) = Σ_b w_b [ G_b e_ρ − Σ_a q_a H_ab + Σ_{a>b} q_a (H_ab − H_ba) ],
//!
//! where G_b holds the columns (·, b) of J_Q and H_ab = G_b Q e_a. A
//! forward-difference Jacobian costs one misfit per unknown (n²π: 162 on
//! §3.8.2); this one costs about three.

use super::local::LocalModels;
use super::PeriodicParts;
use crate::error::Result;
use crate::linalg::{lstsq_rows, mul_seq};
use crate::model::Structure;
use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
use faer::{Mat, MatRef, Par};

/// Q of a thin QR: an orthonormal basis of the columns (the misfit is
/// invariant to T → T S, so only the column space matters; this fixes scale).
pub(super) fn orthonormal(t: MatRef<'_, f64>) -> Mat<f64> {
    t.qr().compute_thin_Q()
}

/// The Cholesky factor of ΦᵀΦ where Φ is well conditioned (every pivot
/// above 1e-10 of the largest diagonal entry of ΦᵀΦ, so cond(Φ) below 1e5
/// and the normal equations lose at most 10 of f64's 16 digits), or None
/// (then [`push_residual`] takes the minimum-norm SVD solve, and the
/// Jacobian projects through Φ's SVD, [`Projector`]). The misfit is evaluated
/// thousands of times per identification on Φ of a few dozen rows and a
/// handful of columns, where an SVD per evaluation cost 40 % of §3.8.2's time.
fn gram_factor(phi: MatRef<'_, f64>) -> Option<Mat<f64>> {
    if phi.ncols() == 0 || phi.nrows() < phi.ncols() {
        return None;
    }
    let g = phi.transpose() * phi;
    let max = (0..g.ncols()).map(|i| g[(i, i)]).fold(0.0, f64::max);
    let l = g.llt(faer::Side::Lower).ok()?.L().to_owned();
    (0..l.ncols()).all(|i| l[(i, i)] * l[(i, i)] > 1e-10 * max).then_some(l)
}

/// G⁻¹ X in place, for G = L Lᵀ.
fn solve_gram(l: MatRef<'_, f64>, x: faer::MatMut<'_, f64>) {
    let mut x = x;
    solve_lower_triangular_in_place(l, x.as_mut(), Par::Seq);
    solve_upper_triangular_in_place(l.transpose(), x, Par::Seq);
}

/// The least-squares solution W = Φ⁺ R through the factor of ΦᵀΦ.
fn solve_with(phi: MatRef<'_, f64>, l: MatRef<'_, f64>, target: MatRef<'_, f64>) -> Mat<f64> {
    let mut w = mul_seq(phi.transpose(), target);
    solve_gram(l, w.as_mut());
    w
}

/// Appends `m` column by column.
fn extend_cols(out: &mut Vec<f64>, m: MatRef<'_, f64>) {
    out.extend(m.col_iter().flat_map(|c| c.iter().copied()));
}

/// R − Φ Φ⁺ R (the least-squares residual of fitting R by Φ·W), appended
/// column by column to `out`; `factor` is [`gram_factor`] of Φ.
fn push_residual(out: &mut Vec<f64>, phi: MatRef<'_, f64>, factor: Option<&Mat<f64>>, r: MatRef<'_, f64>) -> Result<()> {
    let res = match factor {
        Some(l) => r - mul_seq(phi, solve_with(phi, l.as_ref(), r).as_ref()),
        None => {
            let ls = lstsq_rows(phi.transpose(), r.transpose(), "common-basis refinement")?;
            (r.transpose() - &ls.theta * phi.transpose()).transpose().to_owned()
        }
    };
    extend_cols(out, res.as_ref());
    Ok(())
}

/// How the Jacobian projects a piece's directions onto Φ's orthogonal
/// complement: through the Cholesky factor of ΦᵀΦ where Φ is well
/// conditioned ([`gram_factor`]), else through Φ's thin SVD (the same
/// least-squares solution as [`push_residual`]'s SVD solve, accurate to
/// cond(Φ)·ε instead of cond(Φ)²·ε).
enum Projector<'a> {
    Gram(MatRef<'a, f64>),
    Svd { u: Mat<f64>, s: Vec<f64>, v: Mat<f64> },
}

impl Projector<'_> {
    /// The SVD form, or None where Φ is rank deficient by [`lstsq_rows`]'s
    /// tolerance (its minimum-norm solution's derivative is not this one).
    fn svd(phi: MatRef<'_, f64>) -> Option<Self> {
        let (u, s, v) = crate::linalg::thin_svd(phi).ok()?;
        (crate::linalg::rank_of(&s, phi.nrows(), phi.ncols()) == phi.ncols()).then_some(Projector::Svd { u, s, v })
    }

    /// W = Φ⁺ R.
    fn solve(&self, phi: MatRef<'_, f64>, target: MatRef<'_, f64>) -> Mat<f64> {
        match self {
            Projector::Gram(l) => solve_with(phi, *l, target),
            Projector::Svd { u, s, v } => {
                let mut y = mul_seq(u.transpose(), target);
                divide_rows(&mut y, s);
                mul_seq(v.as_ref(), y.as_ref())
            }
        }
    }

    /// V ← V − Φ G⁻¹ (Φᵀ V + E), G = ΦᵀΦ.
    fn project_out(&self, phi: MatRef<'_, f64>, vc: faer::MatMut<'_, f64>, e: Mat<f64>) {
        match self {
            Projector::Gram(l) => {
                let mut x = mul_seq(phi.transpose(), vc.as_ref()) + e;
                solve_gram(*l, x.as_mut());
                faer::linalg::matmul::matmul(vc, faer::Accum::Add, phi, x.as_ref(), -1.0, Par::Seq);
            }
            Projector::Svd { u, s, v } => {
                // Φ G⁻¹ (Φᵀ V + E) = U (Uᵀ V + S⁻¹ Vᵀ E).
                let mut y = mul_seq(v.transpose(), e.as_ref());
                divide_rows(&mut y, s);
                faer::linalg::matmul::matmul(y.as_mut(), faer::Accum::Add, u.transpose(), vc.as_ref(), 1.0, Par::Seq);
                faer::linalg::matmul::matmul(vc, faer::Accum::Add, u.as_ref(), y.as_ref(), -1.0, Par::Seq);
            }
        }
    }
}

/// S⁻¹ Y: row i of `y` divided by s_i.
fn divide_rows(y: &mut Mat<f64>, s: &[f64]) {
    for (i, si) in s.iter().enumerate() {
        y.as_mut().row_mut(i).iter_mut().for_each(|x| *x /= si);
    }
}

/// What the misfit needs of a periodic identification.
pub(super) struct Misfit<'a> {
    /// µ at each phase's state time (π rows of m).
    pub(super) sched: &'a [Vec<f64>],
    /// Which of A, B, C, K vary with the scheduling.
    pub(super) varying: Structure,
    pub(super) inputs: usize,
    pub(super) outputs: usize,
}

/// The regression matrices Φ (the state equation's for a constant and a
/// varying matrix, the output equation's), their factors, and the four
/// pieces' targets at one orthonormal Q.
struct Setup<'a> {
    phi: [Mat<f64>; 3],
    factor: [Option<Mat<f64>>; 3],
    pieces: Vec<Piece<'a>>,
}

/// One piece of the misfit: its target R, the index of its Φ, and for A
/// and C the local matrices whose product with Q_k is R's block row k.
struct Piece<'a> {
    phi: usize,
    target: Mat<f64>,
    times_q: Option<&'a [Mat<f64>]>,
}

impl PeriodicParts {
    /// The misfit's view of these parts.
    pub(super) fn misfit_of(&self) -> Misfit<'_> {
        Misfit { sched: &self.sched, varying: self.varying, inputs: self.inputs, outputs: self.outputs }
    }

    /// Residual of the local models against one LPV model for the stacked
    /// transformations `t` (n π × n, orthonormalised first), the LPV
    /// matrices eliminated by least squares.
    pub(super) fn misfit(&self, lm: &LocalModels, t: MatRef<'_, f64>) -> Result<Vec<f64>> {
        self.misfit_of().residual(lm, t)
    }
}

impl Misfit<'_> {
    fn period(&self) -> usize {
        self.sched.len()
    }

    /// µ_{k,i} of part i of a regression (1 for the one part of a constant matrix).
    fn mu(&self, varying: bool, k: usize, i: usize) -> f64 {
        if varying {
            self.sched[k][i]
        } else {
            1.0
        }
    }

    fn setup<'l>(&self, lm: &'l LocalModels, q: MatRef<'_, f64>) -> Setup<'l> {
        let (pi, n) = (self.period(), q.ncols());
        let (r, l, m) = (self.inputs, self.outputs, self.sched[0].len());
        let qk = |k: usize| q.subrows((k % pi) * n, n);
        let v = self.varying;
        // Block row k: [µ_{k,1} Q_{k+1}, …] (or Q_{k+1}).
        let state_phi = |varying: bool| {
            let parts = if varying { m } else { 1 };
            Mat::from_fn(pi * n, parts * n, |row, col| self.mu(varying, row / n, col / n) * qk(row / n + 1)[(row % n, col % n)])
        };
        let parts_c = if v.c.varies() { m } else { 1 };
        let output_phi =
            Mat::from_fn(pi * l, parts_c * l, |row, col| if row % l == col % l { self.mu(v.c.varies(), row / l, col / l) } else { 0.0 });
        // Only the state Φ that some dependence uses is built and factored.
        let used = |varying: bool| [v.a, v.b, v.k].iter().any(|d| d.varies() == varying);
        let phi = [
            if used(false) { state_phi(false) } else { Mat::zeros(0, 0) },
            if used(true) { state_phi(true) } else { Mat::zeros(0, 0) },
            output_phi,
        ];
        let factor = [gram_factor(phi[0].as_ref()), gram_factor(phi[1].as_ref()), gram_factor(phi[2].as_ref())];
        let stacked = |blocks: &[Mat<f64>], times_q: bool, height: usize, cols: usize| {
            let mut out = Mat::zeros(pi * height, cols);
            for (k, b) in blocks.iter().enumerate() {
                let block = if times_q { mul_seq(b.as_ref(), qk(k)) } else { b.clone() };
                out.as_mut().submatrix_mut(k * height, 0, height, cols).copy_from(&block);
            }
            out
        };
        let pieces = vec![
            Piece { phi: usize::from(v.a.varies()), target: stacked(&lm.a, true, n, n), times_q: Some(&lm.a) },
            Piece { phi: usize::from(v.b.varies()), target: stacked(&lm.b, false, n, r), times_q: None },
            Piece { phi: usize::from(v.k.varies()), target: stacked(&lm.k, false, n, l), times_q: None },
            Piece { phi: 2, target: stacked(&lm.c, true, l, n), times_q: Some(&lm.c) },
        ];
        Setup { phi, factor, pieces }
    }

    /// The residual (see the module's table) at the stacked transformations `t`.
    pub(super) fn residual(&self, lm: &LocalModels, t: MatRef<'_, f64>) -> Result<Vec<f64>> {
        let q = orthonormal(t);
        let s = self.setup(lm, q.as_ref());
        let mut res = Vec::new();
        for p in &s.pieces {
            push_residual(&mut res, s.phi[p.phi].as_ref(), s.factor[p.phi].as_ref(), p.target.as_ref())?;
        }
        Ok(res)
    }

    /// The residual at `t` and its Jacobian with respect to t's entries in
    /// column-major order (the module's chain rule), or None where some Φ
    /// or t is rank deficient (the caller then differentiates numerically).
    /// A Φ too ill conditioned for its normal equations (on §3.8.2 some
    /// starts pass through cond(Φ) ≈ 4e5, where forward differences made
    /// two of eight starts cost four times the others) goes through its SVD.
    ///
    /// Everything is built in place in the Jacobian: a piece's residual is
    /// laid out column by column, so the rows of its column c form one
    /// height × n²π block whose columns are the directions' v (column c),
    /// and Φᵀ V and Φ X are one product per column c; the chain rule then
    /// overwrites J_Q's column blocks in order (block c of J_T reads the
    /// blocks b ≥ c of J_Q).
    pub(super) fn residual_and_jacobian(&self, lm: &LocalModels, t: MatRef<'_, f64>) -> Option<(Vec<f64>, Mat<f64>)> {
        let (pi, n) = (self.period(), t.ncols());
        let rows = pi * n;
        let dirs = rows * n;
        let qr = t.qr();
        let q = qr.compute_thin_Q();
        let rt = qr.thin_R().to_owned();
        let diag_max = (0..n).map(|i| rt[(i, i)].abs()).fold(0.0, f64::max);
        if !(0..n).all(|i| rt[(i, i)].abs() > 1e-12 * diag_max) {
            return None;
        }
        let mut rinv = Mat::<f64>::identity(n, n);
        solve_upper_triangular_in_place(rt.as_ref(), rinv.as_mut(), Par::Seq);
        let s = self.setup(lm, q.as_ref());
        let len: usize = s.pieces.iter().map(|p| p.target.nrows() * p.target.ncols()).sum();
        let mut residual = Vec::with_capacity(len);
        // J_Q, piece by piece (rows: the piece's residual entries, from `off`).
        let mut jac = Mat::<f64>::zeros(len, dirs);
        for piece in &s.pieces {
            let off = residual.len();
            let phi = &s.phi[piece.phi];
            let projector = match s.factor[piece.phi].as_ref() {
                Some(l) => Projector::Gram(l.as_ref()),
                None => Projector::svd(phi.as_ref())?,
            };
            let (height, cx) = (piece.target.nrows(), piece.target.ncols());
            let w = projector.solve(phi.as_ref(), piece.target.as_ref());
            let r = &piece.target - mul_seq(phi.as_ref(), w.as_ref());
            extend_cols(&mut residual, r.as_ref());
            let state = piece.phi < 2;
            let varying = piece.phi == 1;
            let parts = phi.ncols() / if state { n } else { self.outputs };
            let mut block = jac.as_mut().subrows_mut(off, height * cx);
            // V: direction p's v in column p, entry (i, c) in row c·height + i.
            for p in 0..dirs {
                let (rho, b) = (p % rows, p / rows);
                let (k, a) = (rho / n, rho % n);
                let mut col = block.as_mut().col_mut(p);
                if let Some(mats) = piece.times_q {
                    let h = mats[k].nrows();
                    for i in 0..h {
                        col[b * height + k * h + i] += mats[k][(i, a)];
                    }
                }
                if state {
                    // Row a of Φ's block row j = k − 1, built from Q_k.
                    let j = (k + pi - 1) % pi;
                    for c in 0..cx {
                        let dphi_w: f64 = (0..parts).map(|i| self.mu(varying, j, i) * w[(i * n + b, c)]).sum();
                        col[c * height + j * n + a] -= dphi_w;
                    }
                }
            }
            for c in 0..cx {
                // dΦᵀ r (column c) for every direction.
                let mut e = Mat::<f64>::zeros(phi.ncols(), dirs);
                if state {
                    for p in 0..dirs {
                        let (rho, b) = (p % rows, p / rows);
                        let (k, a) = (rho / n, rho % n);
                        let j = (k + pi - 1) % pi;
                        for i in 0..parts {
                            e[(i * n + b, p)] += self.mu(varying, j, i) * r[(j * n + a, c)];
                        }
                    }
                }
                projector.project_out(phi.as_ref(), block.as_mut().subrows_mut(c * height, height), e);
            }
        }
        // The chain rule through the QR: F_b = G_b + M_b Qᵀ with G_b J_Q's
        // columns (·, b), H_b = G_b Q and M_b = Δ_b − H_b (Δ_b's column a:
        // H_b e_a − H_a e_b for a > b, else 0); J_T's columns (·, c) =
        // Σ_{b≥c} R_T⁻¹[c, b] F_b.
        let h: Vec<Mat<f64>> = (0..n).map(|b| mul_seq(jac.as_ref().subcols(b * rows, rows), q.as_ref())).collect();
        let m: Vec<Mat<f64>> =
            (0..n).map(|b| Mat::from_fn(len, n, |e, a| if a > b { h[b][(e, a)] - h[a][(e, b)] } else { 0.0 } - h[b][(e, a)])).collect();
        for c in 0..n {
            let mut msum = Mat::<f64>::zeros(len, n);
            for (b, mb) in m.iter().enumerate().skip(c) {
                msum += faer::Scale(rinv[(c, b)]) * mb;
            }
            let (left, right) = jac.as_mut().split_at_col_mut((c + 1) * rows);
            let mut out = left.subcols_mut(c * rows, rows);
            out *= faer::Scale(rinv[(c, c)]);
            for b in c + 1..n {
                out += faer::Scale(rinv[(c, b)]) * right.as_ref().subcols((b - c - 1) * rows, rows);
            }
            faer::linalg::matmul::matmul(out, faer::Accum::Add, msum.as_ref(), q.transpose(), 1.0, Par::Seq);
        }
        Some((residual, jac))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Dependence;

    /// Deterministic test entries in (−1, 1).
    fn entries(rows: usize, cols: usize, seed: usize) -> Mat<f64> {
        Mat::from_fn(rows, cols, |i, j| (((i * 31 + j * 17 + seed * 7) as f64) * 0.618).sin())
    }

    fn local(pi: usize, n: usize, r: usize, l: usize) -> LocalModels {
        LocalModels {
            a: (0..pi).map(|k| entries(n, n, k)).collect(),
            b: (0..pi).map(|k| entries(n, r, 100 + k)).collect(),
            k: (0..pi).map(|k| entries(n, l, 200 + k)).collect(),
            c: (0..pi).map(|k| entries(l, n, 300 + k)).collect(),
            innovation_variance: vec![1.0; l],
        }
    }

    /// The largest difference between the Jacobian `jac` at `t` and
    /// central differences of the residual with step h, relative to the
    /// Jacobian's largest entry.
    fn worst_central_difference(m: &Misfit<'_>, lm: &LocalModels, t: MatRef<'_, f64>, jac: &Mat<f64>, h: f64) -> f64 {
        let scale = jac.norm_max();
        let mut worst = 0.0f64;
        for p in 0..t.nrows() * t.ncols() {
            let (i, j) = (p % t.nrows(), p / t.nrows());
            let (mut plus, mut minus) = (t.to_owned(), t.to_owned());
            plus[(i, j)] += h;
            minus[(i, j)] -= h;
            let (rp, rm) = (m.residual(lm, plus.as_ref()).unwrap(), m.residual(lm, minus.as_ref()).unwrap());
            for e in 0..rp.len() {
                worst = worst.max(((rp[e] - rm[e]) / (2.0 * h) - jac[(e, p)]).abs() / scale);
            }
        }
        worst
    }

    /// The SVD projector (for a Φ too ill conditioned for its normal
    /// equations) gives what the Cholesky one gives on a well-conditioned Φ:
    /// W = Φ⁺ R and V − Φ G⁻¹ (Φᵀ V + E). Φ here has condition ~10, so
    /// both are accurate to ~1e-14 of entries of size ~10; 1e-10 is far
    /// from either and far below any formula error (entries of order 1).
    #[test]
    fn svd_projector_matches_the_normal_equations() {
        let phi = entries(12, 4, 3) + Mat::from_fn(12, 4, |i, j| if i == j { 2.0 } else { 0.0 });
        let l = gram_factor(phi.as_ref()).expect("well conditioned");
        let svd = Projector::svd(phi.as_ref()).expect("full rank");
        let gram = Projector::Gram(l.as_ref());
        let target = entries(12, 3, 5);
        assert!((gram.solve(phi.as_ref(), target.as_ref()) - svd.solve(phi.as_ref(), target.as_ref())).norm_max() < 1e-10);
        let (v, e) = (entries(12, 7, 9), entries(4, 7, 11));
        let (mut a, mut b) = (v.clone(), v.clone());
        gram.project_out(phi.as_ref(), a.as_mut(), e.clone());
        svd.project_out(phi.as_ref(), b.as_mut(), e);
        assert!((&a - &b).norm_max() < 1e-10, "{:?}", (&a - &b).norm_max());
        assert!((&a - &v).norm_max() > 0.1, "the projection changes V");
        let rank_deficient = Mat::from_fn(12, 4, |i, j| if j == 3 { phi[(i, 0)] } else { phi[(i, j)] });
        assert!(Projector::svd(rank_deficient.as_ref()).is_none());
    }

    /// The Jacobian through the SVD projector, where the varying state
    /// regression is too ill conditioned for its normal equations: µ_2 =
    /// 1 + 1e-6 sin(2πk/π) makes Φ's two parts nearly equal (cond ≈ 1e6,
    /// ΦᵀΦ's pivots down to ~1e-12 of its largest). The residual itself is
    /// then computed to only ~cond(Φ)·ε, so central differences carry an
    /// error ~1e-10/h: measured 1.6e-5 of the Jacobian's largest entry at
    /// h = 1e-4, 1.2e-4 at 1e-5 and 1.3e-2 at 1e-7 (growing as 1/h, so
    /// rounding, not the formula). At h = 1e-4 the bound is 1e-4 of that
    /// entry; a wrong projection is off by O(1).
    #[test]
    fn jacobian_matches_central_differences_through_the_svd() {
        let (pi, n, r, l) = (5, 3, 1, 2);
        let sched: Vec<Vec<f64>> =
            (0..pi).map(|k| vec![1.0, 1.0 + 1e-6 * (2.0 * std::f64::consts::PI * k as f64 / pi as f64).sin()]).collect();
        let lm = local(pi, n, r, l);
        let m = Misfit { sched: &sched, varying: Structure::TABLE[1], inputs: r, outputs: l };
        let t = entries(pi * n, n, 7) + Mat::from_fn(pi * n, n, |i, j| if i % n == j { 2.0 } else { 0.0 });
        let setup = m.setup(&lm, orthonormal(t.as_ref()).as_ref());
        assert!(setup.factor[1].is_none(), "the varying state regression takes the SVD path");
        let (_, jac) = m.residual_and_jacobian(&lm, t.as_ref()).expect("full rank");
        let worst = worst_central_difference(&m, &lm, t.as_ref(), &jac, 1e-4);
        assert!(worst <= 1e-4, "largest difference {worst:e} of the Jacobian's largest entry");
    }

    /// The analytic Jacobian against central differences of the residual,
    /// at a T that is not orthonormal (so the chain rule's R_T⁻¹ and Ω
    /// both matter), for model 3.1's structure and for a constant A. The
    /// central differences' truncation error is O(h²) ≈ 1e-10 relative to
    /// the residual's curvature and their rounding O(ε/h) ≈ 1e-10; 1e-6
    /// relative to the Jacobian's largest entry leaves room for both.
    #[test]
    fn jacobian_matches_central_differences() {
        let (pi, n, r, l) = (5, 3, 1, 2);
        let sched: Vec<Vec<f64>> = (0..pi).map(|k| vec![1.0, (2.0 * std::f64::consts::PI * k as f64 / pi as f64).sin()]).collect();
        let lm = local(pi, n, r, l);
        // Model 3.1 (A, B, C, D varying, K constant), and a constant A with
        // B and K varying and C constant: every Φ and both kinds of target.
        let constant_a = Structure { a: Dependence::Constant, ..Structure::CHAPTER4 };
        for varying in [Structure::TABLE[1], constant_a] {
            let constant_a = !varying.a.varies();
            let m = Misfit { sched: &sched, varying, inputs: r, outputs: l };
            let t = entries(pi * n, n, 7) + Mat::from_fn(pi * n, n, |i, j| if i % n == j { 2.0 } else { 0.0 });
            let (res, jac) = m.residual_and_jacobian(&lm, t.as_ref()).expect("well conditioned");
            assert_eq!(res, m.residual(&lm, t.as_ref()).unwrap(), "the same residual as the misfit's");
            let worst = worst_central_difference(&m, &lm, t.as_ref(), &jac, 1e-5);
            assert!(worst <= 1e-6, "constant A {constant_a}: largest difference {worst:e} of the Jacobian's largest entry");
        }
    }
}
