//! A start of the refinement for a constant A, from the monodromy matrix of
//! the local models (the §3.9 turbine's structure).

use super::joint::Local;
use crate::error::{Error, Result};
use faer::{c64, Mat, Side};

impl Local<'_> {
    /// A start for a constant A (`varying.a` constant) from the monodromy
    /// matrix Φ = A'_{π−1} ⋯ A'_0 of the local models. With T_0 = I the
    /// residuals A'_k T_k − T_{k+1} A vanish exactly for T_k = Φ_k A^{−k}
    /// (Φ_k = A'_{k−1} ⋯ A'_0) and A^π = Φ, so A is a π-th root of Φ:
    /// A = V diag(a) V⁻¹ from the eigenvectors V of Φ, each a_j one of the π
    /// roots of λ_j. The roots of one λ_j differ by ω^m, ω = e^{2πi/π}, and
    /// in the modal coordinates of A the sequences over the phases that B,
    /// K and C must fit,
    ///
    /// ```text
    /// C(µ_k) v_j = a_j^{−k} C'_k Φ_k v_j,   e_jᵀ V⁻¹ B(µ_k) = a_j^{k+1} e_jᵀ V⁻¹ Φ_{k+1}⁻¹ B'_k,
    /// ```
    ///
    /// are modulated by ω^{∓mk}: the right root is the one whose sequences
    /// are best fitted by the scheduling (affine in µ_k where the matrix
    /// varies, constant where not), which is chosen for each eigenvalue on
    /// its own. On the §3.9 turbine the tower modes turn 9.8 rad and the
    /// blade mode 41 rad per revolution, so the principal root is wrong for
    /// every complex pair.
    /// The spectral radius of the local models' one-period transition
    /// A'_{π−1} ⋯ A'_0: each A'_k maps phase k's basis to phase k + 1's, so
    /// the product's eigenvalues are those of the system's monodromy matrix
    /// whatever the bases (the data's own, for checking a model against).
    pub fn transition_radius(&self) -> Result<f64> {
        let n = self.a[0].nrows();
        let mut phi = Mat::<f64>::identity(n, n);
        for a in self.a {
            phi = a * &phi;
        }
        crate::model::spectral_radius(phi.as_ref())
    }

    #[cfg(test)]
    pub fn monodromy_start(&self) -> Result<Vec<Mat<f64>>> {
        Ok(self.monodromy_starts()?.swap_remove(0))
    }

    /// [`Local::monodromy_start`] and, after it, one start per complex mode
    /// whose second-best π-th root scores within [`ROOT_TIE`] of its best:
    /// that mode with the other root. Where a mode barely modulates B, K and
    /// C (the §3.9 blade mode), noise can make the wrong root score best,
    /// and the misfit after refinement tells the two apart only by ~1 %.
    pub fn monodromy_starts(&self) -> Result<Vec<Vec<Mat<f64>>>> {
        let (pi, n, _, _, _) = self.dims();
        if self.varying.a.varies() {
            return Err(Error::Numerical("the monodromy start needs a constant A".into()));
        }
        let mut phis = vec![Mat::<f64>::identity(n, n)];
        for k in 0..pi {
            let next = &self.a[k] * &phis[k];
            phis.push(next);
        }
        let modal = Modal::of(&phis[pi])?;
        let fit = self.root_fit(&phis)?;
        let (mut modes, mut alternatives, done) = complex_modes(&fit, &modal);
        // Real eigenvalues of Φ: each its real root, unless two of them are
        // a complex pair of A that Φ maps near the real axis (a mode turning
        // close to a multiple of π per period, as the turbine's blade mode
        // does: 40.8 rad), which noise splits into two real eigenvalues.
        // Then A's eigenvector in their plane is e_1 + w e_2 for some complex
        // w that Φ no longer tells; it is searched for with the root.
        let reals: Vec<usize> = (0..n).filter(|&j| !done[j]).collect();
        let left = paired_modes(&fit, &modal, reals, &mut modes, &mut alternatives);
        for j in left {
            // Without a real root (π even, λ < 0) the magnitude is kept and
            // the refinement has to do the rest.
            let a = real_root(modal.lam[j], pi).unwrap_or(c64::new(modal.lam[j].norm().powf(1.0 / pi as f64), 0.0));
            modes.push((re_of(modal.col(j)).into_iter().map(|x| c64::new(x, 0.0)).collect(), a));
        }
        let mut out = vec![self.start_from_modes(&modes)?];
        for (at, a2, ratio) in alternatives {
            let paired = at + 1 < modes.len() && (modes[at + 1].1 - modes[at].1.conj()).norm() <= 1e-12 * modes[at].1.norm();
            if ratio <= ROOT_TIE && paired {
                let mut other = modes.clone();
                other[at].1 = a2;
                other[at + 1].1 = a2.conj();
                if let Ok(t) = self.start_from_modes(&other) {
                    out.push(t);
                }
            }
        }
        Ok(out)
    }

    /// What the choice of the roots reads, per phase: g_k = C'_k Φ_k (l × n)
    /// and h_k = Φ_{k+1}⁻¹ [B'_k K'_k] (n × (r + l)), and the projectors
    /// onto what each sequence may be (the span of µ_k over the phases, or
    /// the constants).
    fn root_fit(&self, phis: &[Mat<f64>]) -> Result<RootFit> {
        use faer::prelude::*;
        let (pi, n, r, l, m) = self.dims();
        let mut g = Vec::with_capacity(pi);
        let mut h = Vec::with_capacity(pi);
        for k in 0..pi {
            g.push(&self.c[k] * &phis[k]);
            let inv = phis[k + 1].partial_piv_lu().solve(Mat::<f64>::identity(n, n));
            if !inv.norm_max().is_finite() {
                return Err(singular());
            }
            h.push(inv * Mat::from_fn(n, r + l, |i, c| if c < r { self.b[k][(i, c)] } else { self.k[k][(i, c - r)] }));
        }
        let projector = |varying: bool| -> Result<Mat<f64>> {
            let parts = if varying { m } else { 1 };
            let reg = Mat::from_fn(pi, parts, |k, i| if varying { self.sched[k][i] } else { 1.0 });
            let gram = reg.transpose() * &reg;
            let chol = gram.llt(Side::Lower).map_err(|e| Error::decomposition("the scheduling over one period is rank-deficient", e))?;
            Ok(&reg * chol.solve(reg.transpose()))
        };
        let (pc, pb, pk) = (projector(self.varying.c.varies())?, projector(self.varying.b.varies())?, projector(self.varying.k.varies())?);
        let cx = |x: &Mat<f64>| Mat::from_fn(x.nrows(), x.ncols(), |i, j| c64::new(x[(i, j)], 0.0));
        Ok(RootFit { pi, n, r, l, g, h, pc: cx(&pc), pb: cx(&pb), pk: cx(&pk) })
    }

    /// The start T_0 = I, T_{k+1} = A'_k T_k A⁻¹ for the A whose modes
    /// (eigenvector, eigenvalue) are given.
    fn start_from_modes(&self, modes: &[(Vec<c64>, c64)]) -> Result<Vec<Mat<f64>>> {
        use faer::prelude::*;
        let (pi, n, _, _, _) = self.dims();
        let vm = Mat::from_fn(n, n, |i, j| modes[j].0[i]);
        let vm_inv = vm.partial_piv_lu().solve(Mat::<c64>::identity(n, n));
        if !vm_inv.norm_max().is_finite() {
            return Err(singular());
        }
        let ac = Mat::from_fn(n, n, |i, j| vm[(i, j)] * modes[j].1) * &vm_inv;
        let a_real = Mat::from_fn(n, n, |i, j| ac[(i, j)].re);
        let a_inv = a_real.partial_piv_lu().solve(Mat::<f64>::identity(n, n));
        if !a_inv.norm_max().is_finite() {
            return Err(singular());
        }
        let mut t = vec![Mat::<f64>::identity(n, n)];
        for k in 0..pi - 1 {
            let next = &self.a[k] * &t[k] * &a_inv;
            t.push(next);
        }
        Ok(t)
    }
}

fn singular() -> Error {
    Error::Numerical("common-basis refinement: the monodromy matrix of the local models is singular".into())
}

/// The eigendecomposition of the monodromy matrix Φ = V diag(λ) V⁻¹.
struct Modal {
    v: Mat<c64>,
    vinv: Mat<c64>,
    lam: Vec<c64>,
}

impl Modal {
    fn of(phi: &Mat<f64>) -> Result<Modal> {
        use faer::prelude::*;
        let n = phi.nrows();
        let eig = phi.eigen().map_err(|e| Error::decomposition("eigendecomposition of the monodromy matrix", e))?;
        let v = eig.U().to_owned();
        let lam: Vec<c64> = (0..n).map(|j| eig.S().column_vector()[j]).collect();
        let vinv = v.partial_piv_lu().solve(Mat::<c64>::identity(n, n));
        if !vinv.norm_max().is_finite() || lam.iter().any(|z| !(z.norm() > 0.0)) {
            return Err(singular());
        }
        Ok(Modal { v, vinv, lam })
    }

    /// Right eigenvector j.
    fn col(&self, j: usize) -> Vec<c64> {
        (0..self.v.nrows()).map(|i| self.v[(i, j)]).collect()
    }

    /// Left eigenvector j (row j of V⁻¹).
    fn row(&self, j: usize) -> Vec<c64> {
        (0..self.v.nrows()).map(|i| self.vinv[(j, i)]).collect()
    }
}

/// See [`Local::root_fit`].
struct RootFit {
    pi: usize,
    n: usize,
    r: usize,
    l: usize,
    g: Vec<Mat<f64>>,
    h: Vec<Mat<f64>>,
    pc: Mat<c64>,
    pb: Mat<c64>,
    pk: Mat<c64>,
}

impl RootFit {
    /// How badly the mode with right eigenvector `ve`, left eigenvector
    /// `ue` and eigenvalue a of A misses the scheduling's span.
    fn score(&self, ve: &[c64], ue: &[c64], a: c64) -> f64 {
        let (n, r, l) = (self.n, self.r, self.l);
        let sc = Mat::from_fn(self.pi, l, |k, o| (0..n).map(|i| ve[i] * self.g[k][(o, i)]).sum::<c64>() * pow(a, -(k as i32)));
        let shk = Mat::from_fn(self.pi, r + l, |k, c| (0..n).map(|i| ue[i] * self.h[k][(i, c)]).sum::<c64>() * pow(a, k as i32 + 1));
        miss(&self.pc, &sc)
            + miss(&self.pb, &shk.as_ref().subcols(0, r).to_owned())
            + miss(&self.pk, &shk.as_ref().subcols(r, l).to_owned())
    }

    /// The two best roots by score (the second: infinitely bad for π = 1).
    fn two_roots(&self, ve: &[c64], ue: &[c64], z: c64) -> ((f64, c64), (f64, c64)) {
        let pi = self.pi;
        let mut all: Vec<(f64, c64)> = (0..pi).map(|b| (self.score(ve, ue, root(z, b, pi)), root(z, b, pi))).collect();
        all.sort_by(|x, y| x.0.total_cmp(&y.0));
        (all[0], all.get(1).copied().unwrap_or((f64::INFINITY, all[0].1)))
    }

    fn best_root(&self, ve: &[c64], ue: &[c64], z: c64) -> (f64, c64) {
        self.two_roots(ve, ue, z).0
    }

    fn real_score(&self, modal: &Modal, j: usize) -> f64 {
        real_root(modal.lam[j], self.pi).map_or(f64::INFINITY, |a| self.score(&modal.col(j), &modal.row(j), a))
    }
}

/// Fraction of a sequence (π × cols, complex) the projector misses.
fn miss(p: &Mat<c64>, s: &Mat<c64>) -> f64 {
    let energy = s.squared_norm_l2();
    if !(energy > 0.0) {
        return 0.0;
    }
    (s - p * s).squared_norm_l2() / energy
}

fn pow(a: c64, e: i32) -> c64 {
    let (mag, arg) = (a.norm().powi(e), a.arg() * e as f64);
    c64::new(mag * arg.cos(), mag * arg.sin())
}

/// The π-th root of z on `branch`.
fn root(z: c64, branch: usize, pi: usize) -> c64 {
    let arg = (z.arg() + 2.0 * std::f64::consts::PI * branch as f64) / pi as f64;
    c64::new(arg.cos(), arg.sin()) * z.norm().powf(1.0 / pi as f64)
}

/// The real π-th root of a real z, where there is one.
fn real_root(z: c64, pi: usize) -> Option<c64> {
    let mag = z.norm().powf(1.0 / pi as f64);
    match (z.re > 0.0, pi % 2 == 1) {
        (true, _) => Some(c64::new(mag, 0.0)),
        (false, true) => Some(c64::new(-mag, 0.0)),
        (false, false) => None,
    }
}

fn re_of(x: Vec<c64>) -> Vec<f64> {
    x.iter().map(|z| z.re).collect()
}

/// One of Φ's modes for A: (right eigenvector, eigenvalue).
type Mode = (Vec<c64>, c64);
/// A pair's alternative root: (index in the modes of its first mode, the
/// other root, the score ratio).
type Alternative = (usize, c64, f64);

/// The modes of A from Φ's complex eigenvalues (conjugates included, each
/// pair with the conjugate root), the pairs' second roots, and which of
/// Φ's eigenvalues they used.
fn complex_modes(fit: &RootFit, modal: &Modal) -> (Vec<Mode>, Vec<Alternative>, Vec<bool>) {
    let n = fit.n;
    let lam = &modal.lam;
    let real = |z: c64| z.im.abs() <= 1e-10 * z.norm();
    let mut alternatives: Vec<Alternative> = Vec::new();
    let mut modes: Vec<Mode> = Vec::with_capacity(n);
    let mut done = vec![false; n];
    for j in 0..n {
        if done[j] || real(lam[j]) {
            continue;
        }
        let ((s1, a), (s2, a2)) = fit.two_roots(&modal.col(j), &modal.row(j), lam[j]);
        done[j] = true;
        alternatives.push((modes.len(), a2, s2 / s1.max(f64::MIN_POSITIVE)));
        modes.push((modal.col(j), a));
        // Its conjugate partner takes the conjugate root.
        if let Some(p) =
            (0..n).filter(|&p| !done[p]).min_by(|&x, &y| (lam[x] - lam[j].conj()).norm().total_cmp(&(lam[y] - lam[j].conj()).norm()))
        {
            done[p] = true;
            modes.push((modal.col(p), a.conj()));
        }
    }
    (modes, alternatives, done)
}

/// The complex pair of A that two real eigenvalues i, j of Φ may be: the
/// eigenvector e_1 + w e_2 in their plane and the root that fit the
/// scheduling's span best (a grid, then a pattern search on w).
fn pair_search(fit: &RootFit, modal: &Modal, i: usize, j: usize) -> PairFit {
    let n = fit.n;
    let (e1, e2, f1, f2) = (re_of(modal.col(i)), re_of(modal.col(j)), re_of(modal.row(i)), re_of(modal.row(j)));
    let z = (modal.lam[i] + modal.lam[j]) * 0.5;
    let vecs = |w: c64| -> (Vec<c64>, Vec<c64>) {
        let ve = (0..n).map(|q| c64::new(e1[q], 0.0) + w * e2[q]).collect();
        let d = w.conj() - w;
        let ue = (0..n).map(|q| (w.conj() * f1[q] - c64::new(f2[q], 0.0)) / d).collect();
        (ve, ue)
    };
    let eval = |w: c64| -> (f64, c64) {
        let (ve, ue) = vecs(w);
        fit.best_root(&ve, &ue, z)
    };
    let mut best = (f64::INFINITY, c64::new(0.0, 1.0), c64::new(0.0, 0.0));
    for x in [-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0] {
        for y in [0.2, 0.5, 1.0, 2.0, 5.0] {
            let w = c64::new(x, y);
            let (sc, a) = eval(w);
            if sc < best.0 {
                best = (sc, w, a);
            }
        }
    }
    // Pattern search on w from the best grid point.
    let mut step = 0.25;
    while step > 1e-9 {
        let w0 = best.1;
        let mut moved = false;
        for dw in [c64::new(step, 0.0), c64::new(-step, 0.0), c64::new(0.0, step), c64::new(0.0, -step)] {
            let w = w0 + dw * w0.im.abs().max(1e-3);
            if w.im <= 0.0 {
                continue;
            }
            let (sc, a) = eval(w);
            if sc < best.0 {
                best = (sc, w, a);
                moved = true;
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    let (ve, ue) = vecs(best.1);
    let ((s1, _), (s2, a2)) = fit.two_roots(&ve, &ue, z);
    PairFit { score: 2.0 * best.0, vector: ve, root: best.2, second_root: a2, ratio: s2 / s1.max(f64::MIN_POSITIVE) }
}

/// Every same-sign pair of Φ's real eigenvalues `reals` whose score is
/// under half that of two real roots, taken greedily by gain (a pair's
/// score does not depend on the others, so each is searched once), as
/// modes of A; the real eigenvalues left.
fn paired_modes(fit: &RootFit, modal: &Modal, reals: Vec<usize>, modes: &mut Vec<Mode>, alternatives: &mut Vec<Alternative>) -> Vec<usize> {
    let lam = &modal.lam;
    // (gain over two real roots, i, j, the pair's fit)
    let mut pairs: Vec<(f64, usize, usize, PairFit)> = Vec::new();
    for (x, &i) in reals.iter().enumerate() {
        for &j in &reals[x + 1..] {
            if (lam[i].re > 0.0) != (lam[j].re > 0.0) {
                continue;
            }
            let pair = pair_search(fit, modal, i, j);
            let alone = fit.real_score(modal, i) + fit.real_score(modal, j);
            if pair.score < 0.5 * alone {
                pairs.push((alone - pair.score, i, j, pair));
            }
        }
    }
    pairs.sort_by(|p, q| q.0.total_cmp(&p.0));
    let mut left = reals;
    for (_, i, j, pair) in pairs {
        if !(left.contains(&i) && left.contains(&j)) {
            continue;
        }
        left.retain(|&q| q != i && q != j);
        let conj: Vec<c64> = pair.vector.iter().map(|z| z.conj()).collect();
        alternatives.push((modes.len(), pair.second_root, pair.ratio));
        modes.push((pair.vector, pair.root));
        modes.push((conj, pair.root.conj()));
    }
    left
}

/// The best fit of a complex mode to two real eigenvalues of the monodromy
/// (noise split the pair): A's eigenvector in their plane and its π-th roots.
struct PairFit {
    /// Twice the best root's score (comparable with two real roots' scores).
    score: f64,
    /// A's eigenvector of the mode (its conjugate is the pair's other).
    vector: Vec<c64>,
    /// The best-scoring π-th root.
    root: c64,
    /// The second-best π-th root ...
    second_root: c64,
    /// ... and its score over the best one's.
    ratio: f64,
}

/// A complex mode's second-best π-th root gets a start of its own when its
/// score is at most this multiple of the best one's.
const ROOT_TIE: f64 = 3.0;

#[cfg(all(test, feature = "cases"))]
mod tests {
    use super::super::joint::combine;
    use super::*;
    use crate::model::{Dependence, Structure};
    use faer::c64;

    /// Local models of an exact constant-A LPV model (the §3.9 turbine's B(µ)
    /// and C(µ), π = 35, a pseudo-random K(µ)) seen through pseudo-random
    /// per-phase bases; checks that the monodromy start recovers the common
    /// basis (misfit at rounding level) and A's eigenvalues, and that the
    /// principal roots would not have.
    fn check_monodromy_start(a0: &Mat<f64>, tol: f64) {
        let wt = crate::cases::WindTurbine::builtin();
        let sys = &wt.system;
        let (pi, n) = (35usize, 7usize);
        let sched: Vec<Vec<f64>> = (0..pi)
            .map(|k| {
                let psi = 2.0 * std::f64::consts::PI * k as f64 / pi as f64;
                vec![1.0, psi.sin(), (psi + 2.0 * std::f64::consts::PI / 3.0).sin()]
            })
            .collect();
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let t: Vec<Mat<f64>> = (0..pi).map(|_| Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 } + 0.4 * next())).collect();
        let kpart: Vec<Mat<f64>> = (0..3).map(|_| Mat::from_fn(n, 6, |_, _| 0.1 * next())).collect();
        let inv = |m: &Mat<f64>| {
            use faer::prelude::*;
            m.partial_piv_lu().solve(Mat::<f64>::identity(n, n))
        };
        let at = |parts: &[Mat<f64>], mu: &[f64]| combine(parts, mu, parts.len() > 1);
        let a: Vec<Mat<f64>> = (0..pi).map(|k| &t[(k + 1) % pi] * a0 * inv(&t[k])).collect();
        let b: Vec<Mat<f64>> = (0..pi).map(|k| &t[(k + 1) % pi] * at(sys.b(), &sched[k])).collect();
        let kk: Vec<Mat<f64>> = (0..pi).map(|k| &t[(k + 1) % pi] * at(&kpart, &sched[k])).collect();
        let c: Vec<Mat<f64>> = (0..pi).map(|k| at(sys.c(), &sched[k]) * inv(&t[k])).collect();
        let local =
            Local { a: &a, b: &b, k: &kk, c: &c, sched: &sched, varying: Structure { a: Dependence::Constant, ..Structure::TABLE[2] } };
        let start = local.monodromy_start().expect("monodromy start");
        let x = local.lpv_for(&start).expect("LPV fit");
        let size: f64 = a.iter().chain(&b).chain(&kk).chain(&c).map(|m| m.squared_norm_l2()).sum();
        let rel = (local.cost(&start, &x) / size).sqrt();
        assert!(rel < tol, "relative misfit {rel:e}");
        let mut got = crate::linalg::eigenvalues(x.a[0].as_ref()).unwrap();
        let mut want = crate::linalg::eigenvalues(a0.as_ref()).unwrap();
        for v in [&mut got, &mut want] {
            v.sort_by(|p, q| p.re.total_cmp(&q.re).then(p.im.total_cmp(&q.im)));
        }
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).norm() < tol, "eigenvalue {g} against {w}");
        }
        // The principal roots are wrong here: the test could not pass with them.
        let mut phi = Mat::<f64>::identity(n, n);
        for ak in &a {
            phi = ak * &phi;
        }
        let principal: Vec<c64> = crate::linalg::eigenvalues(phi.as_ref()).unwrap().iter().map(|z| z.powf(1.0 / pi as f64)).collect();
        let off = want.iter().map(|w| principal.iter().map(|p| (p - w).norm()).fold(f64::INFINITY, f64::min)).fold(0.0, f64::max);
        assert!(off > 0.1, "principal roots would already be right ({off})");
    }

    /// The turbine's own A: its modes turn up to 41 rad per period. 35
    /// products and inverses of 7×7 matrices with condition numbers of a
    /// few tens: rounding grows to ~1e-12 relative, far below the O(1)
    /// misfit of a wrong root.
    #[test]
    fn monodromy_start_recovers_a_constant_a_basis() {
        let wt = crate::cases::WindTurbine::builtin();
        check_monodromy_start(&wt.system.a()[0], 1e-8);
    }

    /// The blade mode turned to exactly 13π per period (from 40.80 to 40.84
    /// rad): Φ then has a double real eigenvalue, Φ's eigenvectors no longer
    /// tell A's in that plane, and the start has to find them (with the root)
    /// from B, K and C. The search stops at steps of 1e-9 relative in w,
    /// hence the looser tolerance.
    #[test]
    fn monodromy_start_resolves_a_pair_that_the_period_maps_to_the_real_axis() {
        use faer::prelude::*;
        let wt = crate::cases::WindTurbine::builtin();
        let a0 = &wt.system.a()[0];
        let n = a0.nrows();
        let eig = a0.eigen().unwrap();
        let (v, s) = (eig.U().to_owned(), eig.S().column_vector().to_owned());
        let turn = 13.0 * std::f64::consts::PI / 35.0;
        let lam: Vec<c64> = (0..n)
            .map(|j| {
                let z = s[j];
                if z.im.abs() > 0.5 {
                    c64::new(turn.cos(), turn.sin().copysign(z.im)) * z.norm()
                } else {
                    z
                }
            })
            .collect();
        let vinv = v.partial_piv_lu().solve(Mat::<c64>::identity(n, n));
        let ac = Mat::from_fn(n, n, |i, j| v[(i, j)] * lam[j]) * &vinv;
        let a = Mat::from_fn(n, n, |i, j| ac[(i, j)].re);
        let mut a35 = Mat::<f64>::identity(n, n);
        for _ in 0..35 {
            a35 = &a * &a35;
        }
        let doubled = crate::linalg::eigenvalues(a35.as_ref()).unwrap().iter().filter(|z| z.re < 0.0 && z.im.abs() < 1e-6).count();
        assert_eq!(doubled, 2, "the blade mode maps to one negative real eigenvalue of Φ");
        check_monodromy_start(&a, 1e-6);
    }
}
