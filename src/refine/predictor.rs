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

/// Row-major frozen matrices at one sample.
struct Frozen {
    m: [Vec<f64>; 5],
}

impl Frozen {
    fn new(layout: &Layout) -> Frozen {
        let size = |p: usize| {
            let (r, c) = layout.shape(p);
            vec![0.0; r * c]
        };
        Frozen { m: [size(0), size(1), size(2), size(3), size(4)] }
    }

    fn fill(&mut self, layout: &Layout, s: &System, sig: &Signals<'_>, k: usize) {
        for part in 0..5 {
            let (rows, cols) = layout.shape(part);
            let out = &mut self.m[part];
            out.iter_mut().for_each(|v| *v = 0.0);
            for (i, m) in s.parts[part].iter().enumerate() {
                let w = sig.weight(s.parts[part].len(), i, k);
                if w == 0.0 {
                    continue;
                }
                for a in 0..rows {
                    for b in 0..cols {
                        out[a * cols + b] += w * m[(a, b)];
                    }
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
        Step { f: Frozen::new(layout), x: s.x0[..n].to_vec(), xn: vec![0.0; n], u: vec![0.0; r], e: vec![0.0; l], yhat: vec![0.0; l] }
    }

    /// The frozen matrices, u_k and e_k = y_k − C x̂_k − D u_k at sample k.
    fn residual(&mut self, layout: &Layout, s: &System, sig: &Signals<'_>, k: usize) {
        self.f.fill(layout, s, sig, k);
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
    let mut st = Step::new(layout, s);
    for k in 0..sig.samples() {
        if let Some(e) = sig.restarts_at(k) {
            st.x.copy_from_slice(&s.x0[e * layout.n..(e + 1) * layout.n]);
        }
        st.residual(layout, s, sig, k);
        for (i, e) in st.e.iter().enumerate() {
            e_all[(i, k)] = *e;
        }
        if !st.advance() {
            return None;
        }
    }
    Some(e_all)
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
    let mut h = Mat::<f64>::zeros(p, p);
    let mut g = Mat::<f64>::zeros(p, 1);
    // A block of J's rows, stored as the columns of a p × (BLOCK·l) matrix.
    let mut jt = vec![0.0; p * BLOCK * l];
    let mut rb = vec![0.0; BLOCK * l];
    let mut rows = 0;
    // The product's threads pay from about a hundred parameters on (a
    // study sets the global parallelism to one thread: its runs are the
    // parallel work).
    let par = if p >= PARALLEL_FROM { faer::get_global_parallelism() } else { faer::Par::Seq };
    let flush = |jt: &[f64], rb: &[f64], rows: usize, h: &mut Mat<f64>, g: &mut Mat<f64>| {
        let j = MatRef::from_column_major_slice(&jt[..p * rows], p, rows);
        let rv = MatRef::from_column_major_slice(&rb[..rows], rows, 1);
        use faer::linalg::matmul::triangular::{matmul, BlockStructure};
        let rect = BlockStructure::Rectangular;
        matmul(h.as_mut(), BlockStructure::TriangularLower, faer::Accum::Add, j, rect, j.transpose(), rect, 1.0, par);
        faer::linalg::matmul::matmul(g.as_mut(), faer::Accum::Add, j, rv, 1.0, faer::Par::Seq);
    };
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
        st.residual(layout, s, sig, k);
        let (f, x, uk, e) = (&st.f, &st.x, &st.u, &st.e);
        // ∂e = −C ∂x̂, then the entries of C and D.
        de.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..l {
            for b in 0..n {
                let w = f.m[2][c * n + b];
                if w != 0.0 {
                    let (src, dst) = (&dx[b * p..(b + 1) * p], &mut de[c * p..(c + 1) * p]);
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d -= w * s);
                }
            }
        }
        direct(layout, s, sig, k, 2, x, |a, j, v| de[a * p + j] -= v);
        direct(layout, s, sig, k, 3, uk, |a, j, v| de[a * p + j] -= v);
        // The block's rows: W^½ ∂e and W^½ e.
        for q in 0..l {
            let col = &mut jt[(rows + q) * p..(rows + q + 1) * p];
            col.iter_mut().for_each(|v| *v = 0.0);
            let mut rq = 0.0;
            for c in 0..l {
                let w = w_half[(q, c)];
                if w != 0.0 {
                    col.iter_mut().zip(&de[c * p..(c + 1) * p]).for_each(|(d, s)| *d += w * s);
                    rq += w * e[c];
                }
            }
            rb[rows + q] = rq;
        }
        rows += l;
        if rows == BLOCK * l {
            flush(&jt, &rb, rows, &mut h, &mut g);
            rows = 0;
        }
        // ∂x̂_{k+1} = A ∂x̂ + K ∂e, then the entries of A, B and K.
        dxn.iter_mut().for_each(|v| *v = 0.0);
        for a in 0..n {
            let dst = &mut dxn[a * p..(a + 1) * p];
            for b in 0..n {
                let w = f.m[0][a * n + b];
                if w != 0.0 {
                    dst.iter_mut().zip(&dx[b * p..(b + 1) * p]).for_each(|(d, s)| *d += w * s);
                }
            }
            for c in 0..l {
                let w = f.m[4][a * l + c];
                if w != 0.0 {
                    dst.iter_mut().zip(&de[c * p..(c + 1) * p]).for_each(|(d, s)| *d += w * s);
                }
            }
        }
        direct(layout, s, sig, k, 0, x, |a, j, v| dxn[a * p + j] += v);
        direct(layout, s, sig, k, 1, uk, |a, j, v| dxn[a * p + j] += v);
        direct(layout, s, sig, k, 4, e, |a, j, v| dxn[a * p + j] += v);
        std::mem::swap(&mut dx, &mut dxn);
        if !st.advance() || !dx.iter().all(|v| v.is_finite()) {
            return None;
        }
    }
    if rows > 0 {
        flush(&jt, &rb, rows, &mut h, &mut g);
    }
    // The lower triangle was summed; JᵀJ is symmetric.
    for j in 0..p {
        for i in 0..j {
            h[(i, j)] = h[(j, i)];
        }
    }
    Some((h, g))
}

/// The direct term of part `part`'s entries at sample k: entry (a, b) of
/// its i-th matrix adds weight·v[b] to row a of its own column j, passed
/// to `add(a, j, value)`.
#[inline]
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
