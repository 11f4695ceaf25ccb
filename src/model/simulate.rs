//! Time-domain evaluation of an [`LpvModel`]: noise-free simulation,
//! simulation with a given innovation sequence (how data are generated), and
//! one-step-ahead prediction through the innovation form.

use super::LpvModel;
use crate::data::Dataset;
use crate::error::{Error, Result};
use faer::{Mat, MatRef};

/// A model's five matrix lists (A, B, C, D, K) laid out for the per-sample
/// combination. The varying lists (one part per scheduling signal) are
/// combined as one: part i of each, column-major, side by side at
/// `parts[i·size..(i + 1)·size]`. `now` holds every list's matrix at the
/// current scheduling point at its offset, the varying ones first (Σ_i µ_i
/// M_i), then the constant ones (their one matrix, never recombined).
struct Flat {
    parts: Vec<f64>,
    m: usize,
    /// Entries of the varying lists together.
    size: usize,
    now: Vec<f64>,
    /// Per list: its offset in `now`, rows and entries.
    at: [(usize, usize, usize); 5],
}

impl Flat {
    fn new(lists: [&[Mat<f64>]; 5]) -> Self {
        let m = lists.iter().map(|l| l.len()).max().unwrap_or(1);
        let varying = |l: &[Mat<f64>]| m > 1 && l.len() == m;
        let entries = |l: &[Mat<f64>]| l[0].nrows() * l[0].ncols();
        let size: usize = lists.iter().filter(|l| varying(l)).map(|l| entries(l)).sum();
        let total: usize = lists.iter().map(|l| entries(l)).sum();
        // (With m = 1 no list is varying: `parts` stays empty.)
        let mut parts = Vec::with_capacity(size * m);
        for i in 0..m {
            for list in lists.iter().filter(|l| varying(l)) {
                for j in 0..list[i].ncols() {
                    parts.extend_from_slice(list[i].col_as_slice(j));
                }
            }
        }
        let mut now = vec![0.0; total];
        let mut at = [(0, 0, 0); 5];
        let (mut var_at, mut const_at) = (0, size);
        for (slot, list) in at.iter_mut().zip(lists) {
            let len = entries(list);
            let offset = if varying(list) {
                var_at += len;
                var_at - len
            } else {
                for j in 0..list[0].ncols() {
                    let rows = list[0].nrows();
                    now[const_at + j * rows..const_at + (j + 1) * rows].copy_from_slice(list[0].col_as_slice(j));
                }
                const_at += len;
                const_at - len
            };
            *slot = (offset, list[0].nrows(), len);
        }
        Flat { parts, m, size, now, at }
    }

    /// The varying lists' `now` = Σ_i µ_i M_i, entry by entry ((µ_0 M_0 +
    /// µ_1 M_1) + …) + …, the sum [`super::combine`] takes in the same order
    /// (its iterator sum starts from −0.0, which leaves the first term
    /// exact), so the same bits; one part at a time, in vector lanes, over
    /// all the varying lists at once.
    #[inline]
    fn combine(&mut self, mu: &[f64]) {
        if self.m == 1 || self.size == 0 {
            return;
        }
        let now = &mut self.now[..self.size];
        let mut parts = self.parts.chunks_exact(self.size).zip(mu);
        let (first, &w0) = parts.next().expect("a varying list has parts");
        for (d, &v) in now.iter_mut().zip(first) {
            *d = w0 * v;
        }
        for (part, &w) in parts {
            for (d, &v) in now.iter_mut().zip(part) {
                *d += w * v;
            }
        }
    }

    /// out += M x for list `list` (0 A, 1 B, 2 C, 3 D, 4 K), column by
    /// column, skipping a zero entry of x.
    #[inline]
    fn gemv_acc(&self, list: usize, x: &[f64], out: &mut [f64]) {
        let (offset, rows, len) = self.at[list];
        if rows == 0 {
            return;
        }
        for (col, &xj) in self.now[offset..offset + len].chunks_exact(rows).zip(x) {
            if xj != 0.0 {
                for (o, &v) in out.iter_mut().zip(col) {
                    *o += v * xj;
                }
            }
        }
    }
}

impl LpvModel {
    fn check_signals(&self, u: MatRef<'_, f64>, mu: MatRef<'_, f64>, what: &str) -> Result<()> {
        if u.nrows() != self.inputs() {
            return Err(Error::dims(format!("{what}: inputs"), format!("{} (as the model)", self.inputs()), u.nrows()));
        }
        if self.scheduling() > 1 && mu.nrows() != self.scheduling() {
            return Err(Error::dims(format!("{what}: scheduling signals"), format!("{} (as the model)", self.scheduling()), mu.nrows()));
        }
        if self.scheduling() > 1 && mu.ncols() != u.ncols() {
            return Err(Error::dims(format!("{what}: scheduling samples"), u.ncols(), mu.ncols()));
        }
        Ok(())
    }

    /// The core recursion. `e` (l×N) is the innovation (None: zero);
    /// `y_meas` switches to prediction: e_k = y_k − ŷ_k. The state starts
    /// again at every sample of `restarts` (the first samples of a data
    /// set's later experiments), from the state given with it or zero.
    /// Returns (outputs, states x_0..x_{N-1}).
    fn run(
        &self,
        u: MatRef<'_, f64>,
        mu: MatRef<'_, f64>,
        e: Option<MatRef<'_, f64>>,
        y_meas: Option<MatRef<'_, f64>>,
        x0: Option<&[f64]>,
        restarts: &[(usize, Option<&[f64]>)],
    ) -> Result<(Mat<f64>, Mat<f64>)> {
        let (n, l, nsamp) = (self.order(), self.outputs(), u.ncols());
        if let Some(bad) = restarts.iter().find_map(|(_, x)| x.filter(|x| x.len() != n)) {
            return Err(Error::dims("initial state", n, bad.len()));
        }
        let mut restarts = restarts.iter().peekable();
        let mut x = match x0 {
            Some(x0) if x0.len() != n => return Err(Error::dims("initial state", n, x0.len())),
            Some(x0) => x0.to_vec(),
            None => vec![0.0; n],
        };
        let lti = self.scheduling() == 1;
        // The matrices at the current scheduling point; LTI models fill them once.
        let mut flat = Flat::new([&self.a, &self.b, &self.c, &self.d, &self.k]);
        const A: usize = 0;
        const B: usize = 1;
        const C: usize = 2;
        const D: usize = 3;
        const K: usize = 4;
        // (An LTI model's lists have one matrix each: `now` is it.)

        let mut y = Mat::zeros(l, nsamp);
        let mut states = Mat::zeros(n, nsamp);
        let (mut xn, mut yk, mut ek) = (vec![0.0; n], vec![0.0; l], vec![0.0; l]);
        let mut uk = vec![0.0; u.nrows()];
        let mut muk = vec![1.0; self.scheduling()];
        // The recursion runs in deviations from the operating point.
        let zero_u = vec![0.0; u.nrows()];
        let zero_y = vec![0.0; l];
        let (u0, y0) = self.offsets().map_or((&zero_u[..], &zero_y[..]), |o| (&o.u[..], &o.y[..]));
        for k in 0..nsamp {
            if let Some((_, start)) = restarts.next_if(|(at, _)| *at == k) {
                match start {
                    Some(s) => x.copy_from_slice(s),
                    None => x.iter_mut().for_each(|v| *v = 0.0),
                }
            }
            for i in 0..uk.len() {
                uk[i] = u[(i, k)] - u0[i];
            }
            if !lti {
                for i in 0..muk.len() {
                    muk[i] = mu[(i, k)];
                }
            }
            if !lti {
                flat.combine(&muk);
            }
            yk.iter_mut().for_each(|v| *v = 0.0);
            flat.gemv_acc(C, &x, &mut yk);
            flat.gemv_acc(D, &uk, &mut yk);
            match (e, y_meas) {
                (_, Some(ym)) => {
                    for i in 0..l {
                        ek[i] = ym[(i, k)] - y0[i] - yk[i];
                    }
                }
                (Some(e), None) => {
                    for i in 0..l {
                        ek[i] = e[(i, k)];
                        yk[i] += ek[i];
                    }
                }
                (None, None) => ek.iter_mut().for_each(|v| *v = 0.0),
            }
            for i in 0..l {
                y[(i, k)] = yk[i] + y0[i];
            }
            for i in 0..n {
                states[(i, k)] = x[i];
            }
            xn.iter_mut().for_each(|v| *v = 0.0);
            flat.gemv_acc(A, &x, &mut xn);
            flat.gemv_acc(B, &uk, &mut xn);
            flat.gemv_acc(K, &ek, &mut xn);
            std::mem::swap(&mut x, &mut xn);
            if x.iter().any(|v| !v.is_finite()) {
                return Err(Error::SimulationDiverged { sample: k });
            }
        }
        Ok((y, states))
    }

    /// Noise-free simulation ŷ from the inputs and scheduling of `data`
    /// (its outputs are not used), from x0 (zero if `None`). For m = 1 the
    /// scheduling is ignored. Over several experiments the simulation
    /// starts again at each one's first sample, from zero (x0 is the first
    /// experiment's).
    pub fn simulate(&self, data: &Dataset, x0: Option<&[f64]>) -> Result<Mat<f64>> {
        self.check_signals(data.u(), data.mu(), "simulate")?;
        Ok(self.run(data.u(), data.mu(), None, None, x0, &zero_restarts(data))?.0)
    }

    /// [`LpvModel::simulate`] with each experiment's own initial state
    /// (`x0s[i]` for experiment i, zero where `None`; one per experiment).
    pub fn simulate_each(&self, data: &Dataset, x0s: &[Option<Vec<f64>>]) -> Result<Mat<f64>> {
        self.check_signals(data.u(), data.mu(), "simulate")?;
        let experiments = data.experiments();
        if x0s.len() != experiments.len() {
            return Err(Error::dims("initial states (one per experiment)", experiments.len(), x0s.len()));
        }
        let restarts: Vec<(usize, Option<&[f64]>)> =
            experiments.iter().zip(x0s).skip(1).map(|(e, x)| (e.samples.start, x.as_deref())).collect();
        Ok(self.run(data.u(), data.mu(), None, None, x0s[0].as_deref(), &restarts)?.0)
    }

    /// Simulation driven by a given innovation sequence `e` (l×N): the way
    /// identification data are generated. Returns (y, x).
    pub fn simulate_with_noise(
        &self,
        u: MatRef<'_, f64>,
        mu: MatRef<'_, f64>,
        e: MatRef<'_, f64>,
        x0: Option<&[f64]>,
    ) -> Result<(Mat<f64>, Mat<f64>)> {
        self.check_signals(u, mu, "simulate")?;
        if e.nrows() != self.outputs() || e.ncols() != u.ncols() {
            return Err(Error::dims(
                "innovation sequence",
                format!("{}×{}", self.outputs(), u.ncols()),
                format!("{}×{}", e.nrows(), e.ncols()),
            ));
        }
        self.run(u, mu, Some(e), None, x0, &[])
    }

    /// One-step-ahead prediction through the innovation form:
    /// ŷ_k = C(mu_k) x̂_k + D(mu_k) u_k,
    /// x̂_{k+1} = Σ_i mu_k^(i) (A_i x̂_k + B_i u_k + K_i (y_k − ŷ_k)).
    /// Over several experiments x̂ starts again from zero at each one's
    /// first sample (x0 is the first experiment's).
    pub fn predict(&self, data: &Dataset, x0: Option<&[f64]>) -> Result<Mat<f64>> {
        self.check_signals(data.u(), data.mu(), "predict")?;
        if data.outputs() != self.outputs() {
            return Err(Error::dims("predict: outputs", self.outputs(), data.outputs()));
        }
        Ok(self.run(data.u(), data.mu(), None, Some(data.y()), x0, &zero_restarts(data))?.0)
    }

    /// Noise-free simulation in closed loop with a static output feedback
    /// u_k = r_k + F y_k (F: inputs × outputs), from x0 = 0: how a model of
    /// a plant that is not stable on its own (the §3.9 turbine's rotor
    /// integrator) is validated against closed-loop data, where open-loop
    /// simulation from the recorded inputs drifts with any error in the
    /// integrator's pole. A feed-through D closes an algebraic loop, solved
    /// per sample: (I − D F) y_k = C x_k + D r_k. Returns (y, u).
    pub fn simulate_closed_loop(&self, r: MatRef<'_, f64>, mu: MatRef<'_, f64>, feedback: MatRef<'_, f64>) -> Result<(Mat<f64>, Mat<f64>)> {
        use faer::prelude::*;
        self.check_signals(r, mu, "closed-loop simulation")?;
        let (n, l, m, nsamp) = (self.order(), self.outputs(), self.inputs(), r.ncols());
        if feedback.nrows() != m || feedback.ncols() != l {
            return Err(Error::dims(
                "closed-loop simulation: feedback gain",
                format!("{m}×{l} (inputs × outputs)"),
                format!("{}×{}", feedback.nrows(), feedback.ncols()),
            ));
        }
        let f = feedback.to_owned();
        // Around an operating point the loop runs in deviations:
        // u − u₀ = (r + F y₀ − u₀) + F (y − y₀).
        let (u0, y0) = match self.offsets() {
            Some(o) => (Mat::from_fn(m, 1, |i, _| o.u[i]), Mat::from_fn(l, 1, |i, _| o.y[i])),
            None => (Mat::zeros(m, 1), Mat::zeros(l, 1)),
        };
        let shift = &f * &y0 - &u0;
        let mut x = Mat::<f64>::zeros(n, 1);
        let (mut y, mut u) = (Mat::zeros(l, nsamp), Mat::zeros(m, nsamp));
        let mut muk = vec![1.0; self.scheduling()];
        for k in 0..nsamp {
            if self.scheduling() > 1 {
                for (i, v) in muk.iter_mut().enumerate() {
                    *v = mu[(i, k)];
                }
            }
            let cur = self.frozen(&muk)?;
            let rk = r.subcols(k, 1).to_owned() + &shift;
            let loop_gain = Mat::<f64>::identity(l, l) - &cur.d * &f;
            let yk = loop_gain.partial_piv_lu().solve(&cur.c * &x + &cur.d * &rk);
            if !yk.norm_max().is_finite() {
                return Err(Error::LoopDiverged { sample: k });
            }
            let uk = &rk + &f * &yk;
            y.as_mut().col_mut(k).copy_from((&yk + &y0).col(0));
            u.as_mut().col_mut(k).copy_from((&uk + &u0).col(0));
            x = &cur.a * &x + &cur.b * &uk;
        }
        Ok((y, u))
    }
}

/// The later experiments' first samples, where a recursion starts again from zero.
fn zero_restarts(data: &Dataset) -> Vec<(usize, Option<&'static [f64]>)> {
    data.joints().into_iter().map(|k| (k, None)).collect()
}

/// An initial state estimated from data ([`LpvModel::estimate_initial_state`]).
#[derive(Clone, Debug, PartialEq)]
pub struct InitialStateEstimate {
    /// x̂₀.
    pub x0: Vec<f64>,
    /// The samples its least squares used: until the free response has
    /// decayed to 10⁻¹² of its start, or all of them.
    pub samples: usize,
}

/// The free response counts as decayed below this fraction of its start.
const FREE_RESPONSE_DECAYED: f64 = 1e-12;

impl LpvModel {
    /// The initial state that makes the noise-free simulation fit `data`'s
    /// outputs best: the least squares of y_k − ŷ_k(x₀ = 0) on the model's
    /// free response C(µ_k) Φ_k x₀ (Φ_{k+1} = A(µ_k) Φ_k, Φ_0 = I), over
    /// the samples until that response has decayed. A validation record
    /// cut from the middle of a run then starts where the system was. Of
    /// several experiments, the first's ([`LpvModel::estimate_initial_states`]
    /// gives each one's).
    pub fn estimate_initial_state(&self, data: &Dataset) -> Result<InitialStateEstimate> {
        if data.experiments().len() > 1 {
            return self.estimate_initial_state(&data.experiment(0)?);
        }
        self.check_signals(data.u(), data.mu(), "estimating the initial state")?;
        if data.outputs() != self.outputs() {
            return Err(Error::dims("data outputs", format!("{} (as the model)", self.outputs()), data.outputs()));
        }
        let (n, l, samples) = (self.order(), self.outputs(), data.samples());
        if n == 0 {
            return Ok(InitialStateEstimate { x0: vec![], samples: 0 });
        }
        if samples * l < n {
            return Err(Error::dims(
                "estimating the initial state: output values (samples × outputs)",
                format!("at least {n}, one per state"),
                samples * l,
            ));
        }
        let forced = self.simulate(data, None)?;
        let mu = data.mu();
        let point = |k: usize| (0..mu.nrows()).map(|i| mu[(i, k)]).collect::<Vec<_>>();
        let mut phi = Mat::<f64>::identity(n, n);
        let start = phi.norm_l2();
        // Ψᵀ (n × M·l) and the residual r (1 × M·l), for lstsq_rows.
        let mut psi_t: Vec<f64> = Vec::new();
        let mut r: Vec<f64> = Vec::new();
        let mut used = 0;
        for k in 0..samples {
            let f = self.frozen(&point(k))?;
            let cphi = &f.c * &phi;
            for i in 0..l {
                psi_t.extend((0..n).map(|j| cphi[(i, j)]));
                r.push(data.y()[(i, k)] - forced[(i, k)]);
            }
            used = k + 1;
            phi = &f.a * &phi;
            let size = phi.norm_l2();
            if !size.is_finite() {
                return Err(Error::SimulationDiverged { sample: k });
            }
            if size < FREE_RESPONSE_DECAYED * start && used * l >= n {
                break;
            }
        }
        let rows = used * l;
        let a = MatRef::from_column_major_slice(&psi_t, n, rows);
        let b = MatRef::from_row_major_slice(&r, 1, rows);
        let fit = crate::linalg::lstsq_rows(a, b, "initial state")?;
        Ok(InitialStateEstimate { x0: (0..n).map(|j| fit.theta[(0, j)]).collect(), samples: used })
    }

    /// [`LpvModel::estimate_initial_state`] of every experiment, in order.
    pub fn estimate_initial_states(&self, data: &Dataset) -> Result<Vec<InitialStateEstimate>> {
        (0..data.experiments().len()).map(|i| self.estimate_initial_state(&data.experiment(i)?)).collect()
    }
}
