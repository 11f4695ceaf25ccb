//! The innovation-form predictor of a model as a function of its free
//! entries θ: the residuals e_k, and the sensitivities ∂e_k/∂θ by the
//! predictor's own recursion, summed block by block into the
//! Gauss–Newton normal equations, so no Jacobian of N·l rows is stored.
//!
//! With Ā_k = A(µ_k) − K(µ_k) C(µ_k), the predictor is
//!
//! ```text
//! e_k     = y_k − C(µ_k) x̂_k − D(µ_k) u_k
//! x̂_{k+1} = A(µ_k) x̂_k + B(µ_k) u_k + K(µ_k) e_k
//! ```
//!
//! and a parameter θ_j moves it by
//!
//! ```text
//! ∂e_k     = −C(µ_k) ∂x̂_k − (∂C(µ_k) x̂_k + ∂D(µ_k) u_k)
//! ∂x̂_{k+1} = A(µ_k) ∂x̂_k + K(µ_k) ∂e_k + ∂A(µ_k) x̂_k + ∂B(µ_k) u_k + ∂K(µ_k) e_k
//! ```
//!
//! from ∂x̂_0 = 0, or the unit vector where θ_j is an entry of x̂_0. Data
//! of several experiments restart the recursion at each one's first
//! sample, from that experiment's own x̂_0 (each one a parameter where the
//! initial state is estimated, zero otherwise). An
//! entry (a, b) of the i-th local matrix of a varying part enters with
//! weight µ_k^(i); a constant part's single matrix with weight 1.

use crate::data::Dataset;
use faer::{Mat, MatRef};

/// Which entries of a model are free, and where each sits in θ.
#[derive(Clone, Debug)]
pub(super) struct Layout {
    pub(super) n: usize,
    pub(super) r: usize,
    pub(super) l: usize,
    /// Per part (A, B, C, D, K), where each stored matrix's block starts in
    /// θ, or `None` for a matrix held as it is (a structural zero).
    pub(super) blocks: [Vec<Option<usize>>; 5],
    /// Where the initial states' block starts (n entries per
    /// experiment), if the initial state is a parameter.
    pub(super) x0: Option<usize>,
    /// The number of parameters.
    pub(super) len: usize,
}
/// A model's matrices and initial states, as θ holds them.
#[derive(Clone, Debug)]
pub(super) struct System {
    pub(super) parts: [Vec<Mat<f64>>; 5],
    /// x̂_0 of each experiment, one after the other (n entries each).
    pub(super) x0: Vec<f64>,
}

impl Layout {
    /// The layout of `s`'s matrices: each one is free unless every entry
    /// is exactly zero (D without a feed-through, the other local parts of
    /// a constant A, the K that the output-error criterion sets to zero).
    pub(super) fn new(s: &System, x0: bool) -> Layout {
        let (n, r, l) = (s.parts[0][0].nrows(), s.parts[1][0].ncols(), s.parts[2][0].nrows());
        let mut at = 0;
        let blocks = std::array::from_fn(|part| {
            s.parts[part]
                .iter()
                .map(|m| {
                    let zero = (0..m.nrows()).all(|i| (0..m.ncols()).all(|j| m[(i, j)] == 0.0));
                    (!zero).then(|| {
                        at += m.nrows() * m.ncols();
                        at - m.nrows() * m.ncols()
                    })
                })
                .collect()
        });
        let x0 = x0.then(|| {
            at += s.x0.len();
            at - s.x0.len()
        });
        Layout { n, r, l, blocks, x0, len: at }
    }

    /// Rows and columns of part `p`'s matrices.
    pub(super) fn shape(&self, part: usize) -> (usize, usize) {
        let (n, r, l) = (self.n, self.r, self.l);
        [(n, n), (n, r), (l, n), (l, r), (n, l)][part]
    }

    /// The free matrices of a part: (index in the list, block start).
    pub(super) fn free(&self, part: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.blocks[part].iter().enumerate().filter_map(|(i, b)| b.map(|b| (i, b)))
    }

    /// θ of a system.
    pub(super) fn pack(&self, s: &System) -> Vec<f64> {
        let mut theta = vec![0.0; self.len];
        for part in 0..5 {
            let (rows, cols) = self.shape(part);
            for (i, at) in self.free(part) {
                let m = &s.parts[part][i];
                for a in 0..rows {
                    for b in 0..cols {
                        theta[at + a * cols + b] = m[(a, b)];
                    }
                }
            }
        }
        if let Some(at) = self.x0 {
            theta[at..at + s.x0.len()].copy_from_slice(&s.x0);
        }
        theta
    }

    /// The system of θ; the matrices that are not free are taken from `base`.
    pub(super) fn unpack(&self, theta: &[f64], base: &System) -> System {
        let mut s = base.clone();
        for part in 0..5 {
            let (rows, cols) = self.shape(part);
            for (i, at) in self.free(part) {
                s.parts[part][i] = Mat::from_fn(rows, cols, |a, b| theta[at + a * cols + b]);
            }
        }
        if let Some(at) = self.x0 {
            let count = s.x0.len();
            s.x0.copy_from_slice(&theta[at..at + count]);
        }
        s
    }

    /// The directions of θ along which a change of state basis moves the
    /// system (one column per entry (a, b) of δT: δA_i = δT A_i − A_i δT,
    /// δB_i = δT B_i, δC_i = −C_i δT, δK_i = δT K_i, δx̂_0 = δT x̂_0 for each
    /// experiment's x̂_0; D does
    /// not move). The predictor's residuals are the same along them.
    pub(super) fn similarity_tangent(&self, s: &System) -> Mat<f64> {
        let (n, l) = (self.n, self.l);
        let mut t = Mat::<f64>::zeros(self.len, n * n);
        for a in 0..n {
            for b in 0..n {
                let col = a * n + b;
                // δT = E_ab: row a of δT·X is row b of X; column b of X·δT is column a of X.
                for part in [0usize, 1, 4] {
                    let (_, cols) = self.shape(part);
                    for (i, at) in self.free(part) {
                        for c in 0..cols {
                            t[(at + a * cols + c, col)] += s.parts[part][i][(b, c)];
                        }
                    }
                }
                for (i, at) in self.free(0) {
                    for c in 0..n {
                        t[(at + c * n + b, col)] -= s.parts[0][i][(c, a)];
                    }
                }
                for (i, at) in self.free(2) {
                    for c in 0..l {
                        t[(at + c * n + b, col)] -= s.parts[2][i][(c, a)];
                    }
                }
                if let Some(at) = self.x0 {
                    for (e, x0) in s.x0.chunks(n).enumerate() {
                        t[(at + e * n + a, col)] += x0[b];
                    }
                }
            }
        }
        t
    }
}

/// The data a predictor runs on, with µ ≡ 1 for an LTI model, and the
/// later experiments' first samples, where the predictor starts again
/// from that experiment's x̂_0.
pub(super) struct Signals<'a> {
    pub(super) u: MatRef<'a, f64>,
    pub(super) y: MatRef<'a, f64>,
    pub(super) mu: Option<MatRef<'a, f64>>,
    pub(super) restarts: Vec<usize>,
}

impl<'a> Signals<'a> {
    pub(super) fn of(data: &'a Dataset, scheduled: bool) -> Signals<'a> {
        Signals { u: data.u(), y: data.y(), mu: scheduled.then(|| data.mu()), restarts: data.joints() }
    }

    /// The experiment (1, 2, …) whose first sample k is, where the
    /// predictor starts again.
    #[inline]
    fn restarts_at(&self, k: usize) -> Option<usize> {
        if self.restarts.is_empty() {
            return None;
        }
        self.restarts.binary_search(&k).ok().map(|i| i + 1)
    }

    pub(super) fn samples(&self) -> usize {
        self.y.ncols()
    }

    /// The weight of the i-th of `count` matrices at sample k.
    #[inline]
    fn weight(&self, count: usize, i: usize, k: usize) -> f64 {
        match self.mu {
            Some(mu) if count > 1 => mu[(i, k)],
            _ => 1.0,
        }
    }
}

/// Row-major frozen matrices at one sample, mixed from the local
/// matrices, which are kept row-major too (the mix runs at every sample of
/// every predictor run).
struct Frozen {
    m: [Vec<f64>; 5],
    local: [Vec<Vec<f64>>; 5],
}

impl Frozen {
    fn new(layout: &Layout, s: &System) -> Frozen {
        let size = |p: usize| {
            let (r, c) = layout.shape(p);
            vec![0.0; r * c]
        };
        let local = std::array::from_fn(|part| {
            s.parts[part]
                .iter()
                .map(|m| (0..m.nrows()).flat_map(|a| (0..m.ncols()).map(move |b| (a, b))).map(|(a, b)| m[(a, b)]).collect())
                .collect()
        });
        Frozen { m: [size(0), size(1), size(2), size(3), size(4)], local }
    }

    fn fill(&mut self, sig: &Signals<'_>, k: usize) {
        for (out, local) in self.m.iter_mut().zip(&self.local) {
            let count = local.len();
            if count == 1 {
                out.copy_from_slice(&local[0]);
                continue;
            }
            out.iter_mut().for_each(|v| *v = 0.0);
            for (i, m) in local.iter().enumerate() {
                let w = sig.weight(count, i, k);
                if w != 0.0 {
                    out.iter_mut().zip(m).for_each(|(o, v)| *o += w * v);
                }
            }
        }
    }
}

/// out += M v for a row-major `rows × v.len()` matrix M.
#[inline]
fn mul_add(m: &[f64], v: &[f64], out: &mut [f64]) {
    let cols = v.len();
    for (a, o) in out.iter_mut().enumerate() {
        let row = &m[a * cols..(a + 1) * cols];
        *o += row.iter().zip(v).map(|(x, y)| x * y).sum::<f64>();
    }
}

/// The predictor's state at one sample: the frozen matrices, x̂_k, u_k and
/// e_k, shared by the residuals and the normal equations.
struct Step {
    f: Frozen,
    x: Vec<f64>,
    xn: Vec<f64>,
    u: Vec<f64>,
    e: Vec<f64>,
    yhat: Vec<f64>,
}

impl Step {
    fn new(layout: &Layout, s: &System) -> Step {
        let (n, r, l) = (layout.n, layout.r, layout.l);
        Step { f: Frozen::new(layout, s), x: s.x0[..n].to_vec(), xn: vec![0.0; n], u: vec![0.0; r], e: vec![0.0; l], yhat: vec![0.0; l] }
    }

    /// The frozen matrices, u_k and e_k = y_k − C x̂_k − D u_k at sample k.
    fn residual(&mut self, sig: &Signals<'_>, k: usize) {
        self.f.fill(sig, k);
        for (i, v) in self.u.iter_mut().enumerate() {
            *v = sig.u[(i, k)];
        }
        self.yhat.iter_mut().for_each(|v| *v = 0.0);
        mul_add(&self.f.m[2], &self.x, &mut self.yhat);
        mul_add(&self.f.m[3], &self.u, &mut self.yhat);
        for (i, (ei, yi)) in self.e.iter_mut().zip(&self.yhat).enumerate() {
            *ei = sig.y[(i, k)] - yi;
        }
    }

    /// x̂_{k+1} = A x̂_k + B u_k + K e_k; false where it is not finite.
    fn advance(&mut self) -> bool {
        self.xn.iter_mut().for_each(|v| *v = 0.0);
        mul_add(&self.f.m[0], &self.x, &mut self.xn);
        mul_add(&self.f.m[1], &self.u, &mut self.xn);
        mul_add(&self.f.m[4], &self.e, &mut self.xn);
        std::mem::swap(&mut self.x, &mut self.xn);
        self.x.iter().all(|v| v.is_finite())
    }
}

/// The residuals e_k (l × N) of the predictor of `s`, or `None` where the
/// predictor diverges on the data (a non-finite state).
pub(super) fn residuals(layout: &Layout, s: &System, sig: &Signals<'_>) -> Option<Mat<f64>> {
    let mut e_all = Mat::<f64>::zeros(layout.l, sig.samples());
    predict(layout, s, sig, |k, _, e| e.iter().enumerate().for_each(|(i, v)| e_all[(i, k)] = *v))?;
    Some(e_all)
}

/// The predictor of `s` over the data, restarting at each experiment from
/// its own x̂_0: `visit(k, x̂_k, e_k)` at every sample. `None` where it
/// diverges (a non-finite state).
fn predict(layout: &Layout, s: &System, sig: &Signals<'_>, mut visit: impl FnMut(usize, &[f64], &[f64])) -> Option<()> {
    let mut st = Step::new(layout, s);
    for k in 0..sig.samples() {
        if let Some(e) = sig.restarts_at(k) {
            st.x.copy_from_slice(&s.x0[e * layout.n..(e + 1) * layout.n]);
        }
        st.residual(sig, k);
        visit(k, &st.x, &st.e);
        if !st.advance() {
            return None;
        }
    }
    Some(())
}

/// Jᵀq for a record q (l × N) in the weighted residuals' units, by the
/// adjoint of the predictor: one backward n-vector recursion instead of
/// the sensitivities' p columns. With z_k = (W^½)ᵀ q_k and λ_N = 0,
///
/// ```text
/// ν_k = z_k + K(µ_k)ᵀ λ_{k+1}
/// λ_k = A(µ_k)ᵀ λ_{k+1} − C(µ_k)ᵀ ν_k
/// ```
///
/// and an entry (a, b) of the i-th local matrix collects µ_k^(i) times
/// λ_{k+1,a} x̂_{k,b} (A), λ_{k+1,a} u_{k,b} (B), λ_{k+1,a} e_{k,b} (K),
/// −ν_{k,a} x̂_{k,b} (C) or −ν_{k,a} u_{k,b} (D); x̂_0 of an experiment
/// collects λ at its first sample, where the recursion starts again from
/// λ = 0 for the experiment before. `None` where the predictor diverges.
pub(super) fn adjoint_gradient(
    layout: &Layout,
    s: &System,
    sig: &Signals<'_>,
    w_half: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
) -> Option<Mat<f64>> {
    let (n, l, r, big_n) = (layout.n, layout.l, layout.r, sig.samples());
    // The forward run's states and residuals.
    let mut xs = vec![0.0; n * big_n];
    let mut es = vec![0.0; l * big_n];
    predict(layout, s, sig, |k, x, e| {
        xs[k * n..(k + 1) * n].copy_from_slice(x);
        es[k * l..(k + 1) * l].copy_from_slice(e);
    })?;
    let mut g = Mat::<f64>::zeros(layout.len, 1);
    let mut lam = vec![0.0; n];
    let mut lam_prev = vec![0.0; n];
    let mut nu = vec![0.0; l];
    let mut uk = vec![0.0; r];
    let mut f = Frozen::new(layout, s);
    for k in (0..big_n).rev() {
        f.fill(sig, k);
        for (i, v) in uk.iter_mut().enumerate() {
            *v = sig.u[(i, k)];
        }
        let (x, e) = (&xs[k * n..(k + 1) * n], &es[k * l..(k + 1) * l]);
        for (c, v) in nu.iter_mut().enumerate() {
            *v = (0..l).map(|j| w_half[(j, c)] * q[(j, k)]).sum::<f64>() + (0..n).map(|a| f.m[4][a * l + c] * lam[a]).sum::<f64>();
        }
        direct(layout, s, sig, k, 0, x, |a, j, v| g[(j, 0)] += lam[a] * v);
        direct(layout, s, sig, k, 1, &uk, |a, j, v| g[(j, 0)] += lam[a] * v);
        direct(layout, s, sig, k, 4, e, |a, j, v| g[(j, 0)] += lam[a] * v);
        direct(layout, s, sig, k, 2, x, |a, j, v| g[(j, 0)] -= nu[a] * v);
        direct(layout, s, sig, k, 3, &uk, |a, j, v| g[(j, 0)] -= nu[a] * v);
        for (b, v) in lam_prev.iter_mut().enumerate() {
            *v = (0..n).map(|a| f.m[0][a * n + b] * lam[a]).sum::<f64>() - (0..l).map(|c| f.m[2][c * n + b] * nu[c]).sum::<f64>();
        }
        std::mem::swap(&mut lam, &mut lam_prev);
        let experiment = if k == 0 { Some(0) } else { sig.restarts_at(k) };
        if let Some(ex) = experiment {
            if let Some(at) = layout.x0 {
                for a in 0..n {
                    g[(at + ex * n + a, 0)] += lam[a];
                }
            }
            lam.iter_mut().for_each(|v| *v = 0.0);
        }
    }
    let finite = g.col(0).iter().all(|v| v.is_finite());
    finite.then_some(g)
}

/// Parameters from which the normal equations' products take the global
/// parallelism.
const PARALLEL_FROM: usize = 96;

/// Samples per block of the normal equations' products.
pub(super) const BLOCK: usize = 128;

/// The Gauss–Newton normal equations of ‖W^½ e(θ)‖² summed over the
/// samples: JᵀJ (whole, p × p; its lower triangle is summed, then mirrored) and Jᵀr (p × 1), with r_k = W^½ e_k and
/// J_k = ∂r_k/∂θ = W^½ ∂e_k/∂θ. `None` where the predictor diverges.
pub(super) fn normal_equations(layout: &Layout, s: &System, sig: &Signals<'_>, w_half: MatRef<'_, f64>) -> Option<(Mat<f64>, Mat<f64>)> {
    sensitivity_pass(layout, s, sig, w_half, None, faer::get_global_parallelism().degree(), None)
}

/// [`normal_equations`] as `threads` threads sum them, the calling one
/// taking `share` of the products where they overlap (the tests' check
/// that every way of summing agrees).
#[cfg(test)]
pub(super) fn normal_equations_on(
    layout: &Layout,
    s: &System,
    sig: &Signals<'_>,
    w_half: MatRef<'_, f64>,
    threads: usize,
    share: f64,
) -> Option<(Mat<f64>, Mat<f64>)> {
    sensitivity_pass(layout, s, sig, w_half, None, threads, Some(share))
}

/// Jᵀq (p × 1) for a record q (l × N) in the weighted residuals' units
/// (q_k = W^½ times something with e_k's shape): the sensitivity
/// recursion without JᵀJ (the tests' check of [`adjoint_gradient`]).
/// `None` where the predictor diverges.
#[cfg(test)]
pub(super) fn gradient_of(layout: &Layout, s: &System, sig: &Signals<'_>, w_half: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Option<Mat<f64>> {
    sensitivity_pass(layout, s, sig, w_half, Some(q), 1, None).map(|(_, g)| g)
}

/// The sensitivity recursion summed into JᵀJ and Jᵀr (r_k = W^½ e_k), or,
/// given `q`, into Jᵀq alone (JᵀJ is then an empty matrix).
fn sensitivity_pass(
    layout: &Layout,
    s: &System,
    sig: &Signals<'_>,
    w_half: MatRef<'_, f64>,
    q_given: Option<MatRef<'_, f64>>,
    threads: usize,
    share: Option<f64>,
) -> Option<(Mat<f64>, Mat<f64>)> {
    let p = layout.len;
    let gram = q_given.is_none();
    // Sums a block of J's rows (the columns of a p × rows matrix) and of
    // r into JᵀJ's lower triangle from row `from` on (the rows above are
    // summed elsewhere, see below) and Jᵀr.
    use faer::linalg::matmul::triangular::{matmul as triangle, BlockStructure};
    let rect = BlockStructure::Rectangular;
    let sum = |par: faer::Par, from: usize, jt: &[f64], rb: &[f64], rows: usize, h: &mut Mat<f64>, g: &mut Mat<f64>| {
        let j = MatRef::from_column_major_slice(&jt[..p * rows], p, rows);
        let rv = MatRef::from_column_major_slice(&rb[..rows], rows, 1);
        if gram {
            let (top, below) = j.split_at_row(from);
            let (left, right) = h.as_mut().subrows_mut(from, p - from).split_at_col_mut(from);
            faer::linalg::matmul::matmul(left, faer::Accum::Add, below, top.transpose(), 1.0, par);
            triangle(right, BlockStructure::TriangularLower, faer::Accum::Add, below, rect, below.transpose(), rect, 1.0, par);
        }
        faer::linalg::matmul::matmul(g.as_mut(), faer::Accum::Add, j, rv, 1.0, faer::Par::Seq);
    };
    let fresh = || (if gram { Mat::<f64>::zeros(p, p) } else { Mat::<f64>::zeros(0, 0) }, Mat::<f64>::zeros(p, 1));
    let buffer = || (vec![0.0; p * BLOCK * layout.l], vec![0.0; BLOCK * layout.l]);
    // Compiled for the widest vector instructions the processor has (the
    // recursion's rows are sums of p-entry rows, see `combine`).
    let run = |emit: &mut Emit<'_>| pulp::Arch::new().dispatch(Pass { layout, s, sig, w_half, q_given, buffers: buffer(), emit });
    let (mut h, g) = if gram && threads >= 2 && (share.is_some() || overlap_pays(layout, threads)) {
        // The recursion is sequential in the samples; JᵀJ's products are
        // not. The products of one block run on the other threads while
        // this one computes the next block (two blocks in turn), so a pass
        // costs about the larger of the two, not their sum.
        let par = if p >= PARALLEL_FROM && threads > 2 { faer::Par::rayon(threads - 1) } else { faer::Par::Seq };
        // Where the products take longer than the recursion, this thread
        // also sums the first m rows' triangle of each block before it
        // hands the block on: m²/p² of the products, the share that
        // evens the two threads' work.
        let (rec_s, tri_s) = pass_seconds_per_sample(layout);
        let others = (threads - 1) as f64;
        let share = share.unwrap_or((tri_s / others - rec_s) / (tri_s * threads as f64 / others)).clamp(0.0, 0.5);
        let m = ((p as f64) * share.sqrt()).round() as usize;
        let mut top = Mat::<f64>::zeros(m, m);
        let sums = std::thread::scope(|scope| {
            let (full_tx, full_rx) = std::sync::mpsc::sync_channel::<(Vec<f64>, Vec<f64>, usize)>(1);
            let (spare_tx, spare_rx) = std::sync::mpsc::channel::<(Vec<f64>, Vec<f64>)>();
            spare_tx.send(buffer()).ok()?;
            let products = scope.spawn(move || {
                let (mut h, mut g) = fresh();
                for (jt, rb, rows) in full_rx {
                    sum(par, m, &jt, &rb, rows, &mut h, &mut g);
                    // The producer may have stopped (a diverging predictor).
                    let _ = spare_tx.send((jt, rb));
                }
                (h, g)
            });
            let finished = run(&mut |jt, rb, rows| {
                let j = MatRef::from_column_major_slice(&jt[..p * rows], p, rows).subrows(0, m);
                triangle(
                    top.as_mut(),
                    BlockStructure::TriangularLower,
                    faer::Accum::Add,
                    j,
                    rect,
                    j.transpose(),
                    rect,
                    1.0,
                    faer::Par::Seq,
                );
                if let Ok((nj, nr)) = spare_rx.recv() {
                    let (fj, fr) = (std::mem::replace(jt, nj), std::mem::replace(rb, nr));
                    let _ = full_tx.send((fj, fr, rows));
                }
            });
            drop(full_tx);
            let sums = products.join().expect("the products' thread does not panic");
            finished.map(|()| sums)
        });
        let (mut h, g) = sums?;
        for j in 0..m {
            for i in j..m {
                h[(i, j)] += top[(i, j)];
            }
        }
        (h, g)
    } else {
        let (mut h, mut g) = fresh();
        let par = if p >= PARALLEL_FROM && threads > 1 { faer::Par::rayon(threads) } else { faer::Par::Seq };
        run(&mut |jt, rb, rows| sum(par, 0, jt, rb, rows, &mut h, &mut g))?;
        (h, g)
    };
    // The lower triangle was summed; JᵀJ is symmetric.
    for j in 0..h.ncols() {
        for i in 0..j {
            h[(i, j)] = h[(j, i)];
        }
    }
    Some((h, g))
}

/// Takes a full block of J's rows (J's columns in the first buffer, r in
/// the second, the row count) and may swap in empty buffers.
type Emit<'a> = dyn FnMut(&mut Vec<f64>, &mut Vec<f64>, usize) + 'a;

/// The sensitivity recursion's rate on one thread, flop/s (dev-2c, vector
/// instructions, register-blocked rows: about 7.7 Gflop/s on a §4.8.1-sized
/// pass).
pub(super) const RECURSION_RATE: f64 = 8.0e9;

/// The lower-triangle product JᵀJ's rate on one thread, counted as
/// l·p²/2 flops per sample (dev-2c: about 15 Gflop/s for p = 166 and 464).
pub(super) const TRIANGLE_RATE: f64 = 1.5e10;

/// Whether overlapping the recursion (one thread) with JᵀJ's products
/// (the other threads) beats running them one after the other, the
/// products on every thread: per sample the recursion costs
/// 2·p·(2·l·n + l² + n²) flops and the lower triangle l·p²/2.
pub(super) fn overlap_pays(layout: &Layout, threads: usize) -> bool {
    threads >= 2 && {
        let (recursion, products) = pass_seconds_per_sample(layout);
        let t = threads as f64;
        recursion.max(products / (t - 1.0)) < recursion + products / t
    }
}

/// One thread's seconds per sample of the recursion and of JᵀJ's lower
/// triangle, at [`RECURSION_RATE`] and [`TRIANGLE_RATE`].
pub(super) fn pass_seconds_per_sample(layout: &Layout) -> (f64, f64) {
    let (n, l, p) = (layout.n as f64, layout.l as f64, layout.len as f64);
    (2.0 * p * (2.0 * l * n + l * l + n * n) / RECURSION_RATE, l * p * p / 2.0 / TRIANGLE_RATE)
}

/// [`sensitivity_pass_body`]'s arguments, for `pulp`'s dispatch: a
/// function inlined (always) into `with_simd` is compiled with the
/// processor's vector instructions, which a closure is not.
struct Pass<'a, 'b> {
    layout: &'a Layout,
    s: &'a System,
    sig: &'a Signals<'b>,
    w_half: MatRef<'a, f64>,
    q_given: Option<MatRef<'a, f64>>,
    buffers: (Vec<f64>, Vec<f64>),
    emit: &'a mut Emit<'a>,
}

impl pulp::WithSimd for Pass<'_, '_> {
    type Output = Option<()>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Option<()> {
        sensitivity_pass_body(self.layout, self.s, self.sig, self.w_half, self.q_given, self.buffers, self.emit)
    }
}

/// The recursion of [`sensitivity_pass`]: each full block of J's rows
/// (and the last, partial one) goes to `emit`, which may swap the buffers.
#[inline(always)]
fn sensitivity_pass_body(
    layout: &Layout,
    s: &System,
    sig: &Signals<'_>,
    w_half: MatRef<'_, f64>,
    q_given: Option<MatRef<'_, f64>>,
    (mut jt, mut rb): (Vec<f64>, Vec<f64>),
    emit: &mut Emit<'_>,
) -> Option<()> {
    let (n, l, p) = (layout.n, layout.l, layout.len);
    let mut st = Step::new(layout, s);
    // ∂x̂ (n × p) and ∂e (l × p), row-major: one row per state or output.
    let mut dx = vec![0.0; n * p];
    let mut dxn = vec![0.0; n * p];
    let mut de = vec![0.0; l * p];
    if let Some(at) = layout.x0 {
        for a in 0..n {
            dx[a * p + at + a] = 1.0;
        }
    }
    let mut rows = 0;
    for k in 0..sig.samples() {
        if let Some(ex) = sig.restarts_at(k) {
            // A later experiment starts from its own x̂_0: the earlier
            // parameters do not move it, its own initial state does.
            st.x.copy_from_slice(&s.x0[ex * n..(ex + 1) * n]);
            dx.iter_mut().for_each(|v| *v = 0.0);
            if let Some(at) = layout.x0 {
                for a in 0..n {
                    dx[a * p + at + ex * n + a] = 1.0;
                }
            }
        }
        st.residual(sig, k);
        let (f, x, uk, e) = (&st.f, &st.x, &st.u, &st.e);
        // ∂e = −C ∂x̂, then the entries of C and D.
        for c in 0..l {
            combine(&mut de[c * p..(c + 1) * p], (0..n).map(|b| (-f.m[2][c * n + b], &dx[b * p..(b + 1) * p])));
        }
        direct(layout, s, sig, k, 2, x, |a, j, v| de[a * p + j] -= v);
        direct(layout, s, sig, k, 3, uk, |a, j, v| de[a * p + j] -= v);
        // The block's rows: W^½ ∂e and W^½ e.
        for q in 0..l {
            combine(&mut jt[(rows + q) * p..(rows + q + 1) * p], (0..l).map(|c| (w_half[(q, c)], &de[c * p..(c + 1) * p])));
            let rq = (0..l).map(|c| w_half[(q, c)] * e[c]).sum::<f64>();
            rb[rows + q] = match q_given {
                Some(given) => given[(q, k)],
                None => rq,
            };
        }
        rows += l;
        if rows == BLOCK * l {
            // A sensitivity that overflowed is not finite from there on:
            // checked once a block.
            if !dx.iter().all(|v| v.is_finite()) {
                return None;
            }
            emit(&mut jt, &mut rb, rows);
            rows = 0;
        }
        // ∂x̂_{k+1} = A ∂x̂ + K ∂e, then the entries of A, B and K.
        for a in 0..n {
            let from_state = (0..n).map(|b| (f.m[0][a * n + b], &dx[b * p..(b + 1) * p]));
            let from_error = (0..l).map(|c| (f.m[4][a * l + c], &de[c * p..(c + 1) * p]));
            combine(&mut dxn[a * p..(a + 1) * p], from_state.chain(from_error));
        }
        direct(layout, s, sig, k, 0, x, |a, j, v| dxn[a * p + j] += v);
        direct(layout, s, sig, k, 1, uk, |a, j, v| dxn[a * p + j] += v);
        direct(layout, s, sig, k, 4, e, |a, j, v| dxn[a * p + j] += v);
        std::mem::swap(&mut dx, &mut dxn);
        if !st.advance() {
            return None;
        }
    }
    if !dx.iter().all(|v| v.is_finite()) {
        return None;
    }
    if rows > 0 {
        emit(&mut jt, &mut rb, rows);
    }
    Some(())
}

/// dst = Σ w·src over the terms with w ≠ 0 (zero where there is none),
/// eight entries at a time with the sums held in registers: each source
/// is read once and dst written once, where term-by-term updates read and
/// wrote dst once per term (the recursion's rows are rewritten at every
/// sample, from n + l terms at most).
#[inline(always)]
fn combine<'a>(dst: &mut [f64], terms: impl Iterator<Item = (f64, &'a [f64])>) {
    const MOST: usize = 32;
    const LANES: usize = 8;
    let mut kept: [(f64, &[f64]); MOST] = [(0.0, &[]); MOST];
    let (mut count, mut overflow) = (0, false);
    for (w, src) in terms.filter(|(w, _)| *w != 0.0) {
        if count < MOST {
            kept[count] = (w, src);
            count += 1;
            continue;
        }
        // More terms than held: the rest are summed one by one first.
        if !overflow {
            dst.fill(0.0);
            overflow = true;
        }
        dst.iter_mut().zip(src).for_each(|(d, s)| *d += w * s);
    }
    if count == 0 {
        dst.fill(0.0);
        return;
    }
    let kept = &kept[..count];
    let len = dst.len();
    let mut j = 0;
    while j + LANES <= len {
        let mut acc = [0.0f64; LANES];
        for &(w, src) in kept {
            let src = &src[j..j + LANES];
            for t in 0..LANES {
                acc[t] += w * src[t];
            }
        }
        let out = &mut dst[j..j + LANES];
        if overflow {
            out.iter_mut().zip(acc).for_each(|(d, a)| *d += a);
        } else {
            out.copy_from_slice(&acc);
        }
        j += LANES;
    }
    for (i, d) in dst.iter_mut().enumerate().skip(j) {
        let sum = kept.iter().map(|(w, src)| w * src[i]).sum::<f64>();
        *d = if overflow { *d + sum } else { sum };
    }
}

/// The direct term of part `part`'s entries at sample k: entry (a, b) of
/// its i-th matrix adds weight·v[b] to row a of its own column j, passed
/// to `add(a, j, value)`.
#[inline(always)]
fn direct(layout: &Layout, s: &System, sig: &Signals<'_>, k: usize, part: usize, v: &[f64], mut add: impl FnMut(usize, usize, f64)) {
    let (rows, cols) = layout.shape(part);
    let count = s.parts[part].len();
    for (i, at) in layout.free(part) {
        let w = sig.weight(count, i, k);
        if w == 0.0 {
            continue;
        }
        for a in 0..rows {
            for (b, vb) in v.iter().enumerate().take(cols) {
                if *vb != 0.0 {
                    add(a, at + a * cols + b, w * vb);
                }
            }
        }
    }
}
