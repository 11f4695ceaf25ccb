//! Realisation (thesis eq. 4.11–4.12, appendix B step 5): with the states
//! known, two least-squares problems give C, D and the innovations, then A,
//! B, K, each regressed with exactly the chosen [`Structure`].

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::linalg::lstsq_rows;
use crate::model::{Dependence, LpvModel, Structure};
use faer::{Mat, MatRef};

/// Appends rows for signal `s` (rows × samples, column k ↔ time `first + k`)
/// to `rows`: mu_t ⊗ s_t when `dep` is varying (row i·dim + a holds
/// mu^(i)_t s^(a)_t), s_t itself otherwise.
fn push_block(rows: &mut Vec<Vec<f64>>, s: MatRef<'_, f64>, mu: &Mat<f64>, times: &[usize], dep: Dependence) {
    let ncols = times.len();
    let m = if dep == Dependence::Varying { mu.nrows() } else { 1 };
    for i in 0..m {
        for a in 0..s.nrows() {
            rows.push(
                (0..ncols)
                    .map(|k| if dep == Dependence::Varying { mu[(i, times[k])] * s[(a, k)] } else { s[(a, k)] })
                    .collect(),
            );
        }
    }
}

/// Splits the columns of θ into `count` matrices of `cols` columns each.
fn split(theta: MatRef<'_, f64>, start: usize, count: usize, cols: usize) -> Vec<Mat<f64>> {
    (0..count).map(|i| theta.subcols(start + i * cols, cols).to_owned()).collect()
}

/// Regresses the system matrices from a state sequence.
///
/// `states` is n × Ñ with column k holding x_t for t = `first` + k. The
/// data's scheduling is used for the varying matrices (none or a single
/// signal: mu ≡ 1, an LTI model). Step 1: y_t = C(mu_t) x_t + D(mu_t) u_t +
/// e_t over all state columns gives C, D and ê_t. Step 2: x_{t+1} =
/// Σ_i mu_t^(i)(A_i x_t + B_i u_t + K_i ê_t) over the columns whose successor
/// is known. With `feedthrough = false`, D = 0.
pub fn realise(data: &Dataset, states: MatRef<'_, f64>, first: usize, structure: Structure, feedthrough: bool) -> Result<LpvModel> {
    let times: Vec<usize> = (first..first + states.ncols()).collect();
    realise_at(data, states, &times, structure, feedthrough)
}

/// [`realise`] for states at the given (increasing) sample times: column j
/// holds x at `times[j]`. The output equation uses every column, the state
/// equation the columns whose successor sample is also present (gaps come
/// from almost-periodic grouping, which leaves unmatched samples out).
pub fn realise_at(data: &Dataset, states: MatRef<'_, f64>, times: &[usize], structure: Structure, feedthrough: bool) -> Result<LpvModel> {
    realise_periodic(data, states, times, structure, feedthrough, false)
}

/// [`realise_at`], with A optionally held constant (the periodic methods'
/// `constant_a`): the state equation then regresses on x_k itself instead
/// of µ_k ⊗ x_k, and A^(i) = 0 for i > 1.
pub(crate) fn realise_periodic(data: &Dataset, states: MatRef<'_, f64>, times: &[usize], structure: Structure, feedthrough: bool, constant_a: bool) -> Result<LpvModel> {
    let (n, nt) = (states.nrows(), states.ncols());
    let (r, l) = (data.inputs(), data.outputs());
    if times.len() != nt {
        return Err(Error::dims("realise: state times", nt, times.len()));
    }
    if times.windows(2).any(|w| w[1] <= w[0]) {
        return Err(Error::dims("realise: state times", "strictly increasing", "unordered"));
    }
    if times.last().is_some_and(|&t| t >= data.samples()) {
        return Err(Error::dims("realise: state columns", format!("sample times below {}", data.samples()), times[nt - 1]));
    }
    if nt < 2 {
        return Err(Error::dims("realise: state columns", "at least 2", nt));
    }
    let mu = if data.scheduling() <= 1 { Mat::from_fn(1, data.samples(), |_, _| 1.0) } else { data.mu().to_owned() };
    let m = mu.nrows();
    let structure = if m == 1 { Structure::CONSTANT } else { structure };
    let u = Mat::from_fn(r, nt, |i, j| data.u()[(i, times[j])]);
    let y = Mat::from_fn(l, nt, |i, j| data.y()[(i, times[j])]);

    // Step 1: C and D.
    let mut rows = Vec::new();
    push_block(&mut rows, states, &mu, times, structure.c);
    if feedthrough {
        push_block(&mut rows, u.as_ref(), &mu, times, structure.d);
    }
    let reg = Mat::from_fn(rows.len(), nt, |i, k| rows[i][k]);
    let cd = lstsq_rows(reg.as_ref(), y.as_ref(), "output equation")?.theta;
    let mut e_hat = &y - &cd * &reg;
    // Noise-free data leave a residual at rounding level; regressing on it
    // would turn rounding noise into an arbitrary K. Below 1e-10 of the
    // output (far under any measurement noise, far over f64 rounding of an
    // exact fit) the innovation is taken as zero, and K comes out zero.
    if e_hat.norm_l2() <= 1e-10 * y.norm_l2() {
        e_hat.fill(0.0);
    }
    let mc = if structure.c == Dependence::Varying { m } else { 1 };
    let md = if structure.d == Dependence::Varying { m } else { 1 };
    let c = split(cd.as_ref(), 0, mc, n);
    let d = if feedthrough { split(cd.as_ref(), mc * n, md, r) } else { vec![Mat::zeros(l, r)] };

    // Step 2: A, B, K over the columns whose successor is present.
    let cur: Vec<usize> = (0..nt - 1).filter(|&j| times[j + 1] == times[j] + 1).collect();
    if cur.is_empty() {
        return Err(Error::dims("realise: consecutive state pairs", "at least 1", 0));
    }
    let pick = |x: MatRef<'_, f64>, shift: usize| Mat::from_fn(x.nrows(), cur.len(), |i, j| x[(i, cur[j] + shift)]);
    let t_cur: Vec<usize> = cur.iter().map(|&j| times[j]).collect();
    let mut rows = Vec::new();
    let a_dep = if constant_a { Dependence::Constant } else { Dependence::Varying };
    push_block(&mut rows, pick(states, 0).as_ref(), &mu, &t_cur, a_dep);
    push_block(&mut rows, pick(u.as_ref(), 0).as_ref(), &mu, &t_cur, structure.b);
    push_block(&mut rows, pick(e_hat.as_ref(), 0).as_ref(), &mu, &t_cur, structure.k);
    let reg = Mat::from_fn(rows.len(), cur.len(), |i, k| rows[i][k]);
    let abk = lstsq_rows(reg.as_ref(), pick(states, 1).as_ref(), "state equation")?.theta;
    let mb = if structure.b == Dependence::Varying { m } else { 1 };
    let mk = if structure.k == Dependence::Varying { m } else { 1 };
    let ma = if constant_a { 1 } else { m };
    let mut a = split(abk.as_ref(), 0, ma, n);
    if constant_a && m > 1 {
        // The model keeps one A part per µ component, A(µ) = Σ µ_i A_i: a
        // constant A is A_1 = A / µ_1 where the first column is constant.
        let first = mu[(0, 0)];
        if !(first != 0.0 && mu.row(0).iter().all(|&v| v == first)) {
            return Err(Error::option("--constant-a", "the first scheduling column must be constant (e.g. 1) to carry the constant A"));
        }
        a[0] = faer::Scale(1.0 / first) * &a[0];
        a.resize_with(m, || Mat::zeros(n, n));
    }
    let b = split(abk.as_ref(), ma * n, mb, r);
    let k = split(abk.as_ref(), ma * n + mb * r, mk, l);
    LpvModel::new(a, b, c, d, k)
}
