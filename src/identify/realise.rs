//! Realisation (thesis eq. 4.11–4.12, appendix B step 5): with the states
//! known, two least-squares problems give C, D and the innovations, then A,
//! B, K, each regressed with exactly the chosen [`Structure`]. Every family
//! realises through it; none is named here.

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::linalg::lstsq_blocks;
use crate::model::{Dependence, LpvModel, Structure};
use faer::{Mat, MatMut, MatRef};
use std::ops::Range;

/// One block of a realisation regressor: signal `s` (rows × samples,
/// column k ↔ time `times[k]`), times the scheduling when `dep` is varying.
pub(super) struct Part<'a> {
    pub(super) s: MatRef<'a, f64>,
    pub(super) dep: Dependence,
}

/// The regressor of `parts` in sample-major layout (Ñ × q, one column per
/// regressor row): mu_t ⊗ s_t for a varying part (row i·dim + a holds
/// mu^(i)_t s^(a)_t), s_t itself otherwise, parts one after the other, at
/// the signal columns `cols` (column k of the regressor reads column
/// `cols[k]` of each part; all when `None`).
pub(super) fn regressor_cols_at(parts: &[Part<'_>], mu: MatRef<'_, f64>, times: &[usize], cols: Option<&[usize]>) -> Mat<f64> {
    let mut at = Mat::zeros(times.len(), width(parts, mu.nrows()));
    regressor_into(parts, mu, times, cols, at.as_mut());
    at
}

/// [`regressor_cols_at`] written into the first columns of `out` (rows =
/// `times.len()`). The scheduling rows and each part's signal rows at the
/// block's times are gathered once into contiguous rows, so every column
/// is one vector product (the same products as entry by entry).
fn regressor_into(parts: &[Part<'_>], mu: MatRef<'_, f64>, times: &[usize], cols: Option<&[usize]>, mut out: MatMut<'_, f64>) {
    let len = times.len();
    let m = mu.nrows();
    let varying = parts.iter().any(|p| p.dep == Dependence::Varying);
    let mus = if varying { rows_at(mu, times) } else { Mat::zeros(0, 0) };
    let mut col = 0;
    for p in parts {
        let signal = match cols {
            Some(c) => rows_at(p.s, c),
            None => p.s.subcols(0, len).transpose().to_owned(),
        };
        // One pass over the signal rows for a constant part, one per
        // scheduling row for a varying one.
        let weights: Vec<Option<&[f64]>> =
            if p.dep == Dependence::Varying { (0..m).map(|i| Some(mus.col_as_slice(i))).collect() } else { vec![None] };
        for w in weights {
            for s in (0..signal.ncols()).map(|a| signal.col_as_slice(a)) {
                let dst = out.as_mut().col_mut(col).try_as_col_major_mut().expect("a column of a matrix is contiguous").as_slice_mut();
                match w {
                    Some(w) => {
                        for ((d, &w), &v) in dst.iter_mut().zip(w).zip(s) {
                            *d = w * v;
                        }
                    }
                    None => dst.copy_from_slice(s),
                }
                col += 1;
            }
        }
    }
}

/// The rows of `s` at the columns `at`, one column of the result per row
/// (len × rows): a run of consecutive columns as one transposed copy, others
/// column by column.
fn rows_at(s: MatRef<'_, f64>, at: &[usize]) -> Mat<f64> {
    let len = at.len();
    if len > 0 && at[len - 1] - at[0] == len - 1 {
        return s.subcols(at[0], len).transpose().to_owned();
    }
    let mut out = Mat::zeros(len, s.nrows());
    for (k, &c) in at.iter().enumerate() {
        for a in 0..s.nrows() {
            out[(k, a)] = s[(a, c)];
        }
    }
    out
}

/// `parts` restricted to the signal columns `range`.
fn sub<'s>(parts: &[Part<'s>], range: &Range<usize>) -> Vec<Part<'s>> {
    parts.iter().map(|p| Part { s: p.s.subcols(range.start, range.len()), dep: p.dep }).collect()
}

/// The regressor rows of `parts` with `m` scheduling signals.
fn width(parts: &[Part<'_>], m: usize) -> usize {
    parts.iter().map(|p| p.s.nrows() * if p.dep == Dependence::Varying { m } else { 1 }).sum()
}

/// Splits the columns of θ into `count` matrices of `cols` columns each.
pub(super) fn split(theta: MatRef<'_, f64>, start: usize, count: usize, cols: usize) -> Vec<Mat<f64>> {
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
///
/// A constant A (`structure.a`, the periodic methods' §3.9 structure)
/// regresses the state equation on x_k itself instead of µ_k ⊗ x_k, and
/// gives A^(1) = A / µ_1 and A^(i) = 0 for i > 1, which needs a constant
/// first scheduling column.
pub fn realise_at(data: &Dataset, states: MatRef<'_, f64>, times: &[usize], structure: Structure, feedthrough: bool) -> Result<LpvModel> {
    let constant_a = structure.a == Dependence::Constant;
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
    let ones;
    let mu = if data.scheduling() <= 1 {
        ones = Mat::from_fn(1, data.samples(), |_, _| 1.0);
        ones.as_ref()
    } else {
        data.mu()
    };
    let m = mu.nrows();
    let structure = if m == 1 { Structure::CONSTANT } else { structure };
    // Views of the data where the state times are consecutive (every
    // method but almost-periodic grouping), copies where they are not.
    let contiguous = times.windows(2).all(|w| w[1] == w[0] + 1);
    let (u_own, y_own);
    let (u, y) = if contiguous {
        (data.u().subcols(times[0], nt), data.y().subcols(times[0], nt))
    } else {
        u_own = Mat::from_fn(r, nt, |i, j| data.u()[(i, times[j])]);
        y_own = Mat::from_fn(l, nt, |i, j| data.y()[(i, times[j])]);
        (u_own.as_ref(), y_own.as_ref())
    };

    // Step 1: C and D.
    let mut parts = vec![Part { s: states, dep: structure.c }];
    if feedthrough {
        parts.push(Part { s: u, dep: structure.d });
    }
    // Both regressions go by blocks of samples on long records (see
    // `lstsq_blocks`): neither regressor is ever held whole there.
    let cd = lstsq_blocks(
        nt,
        (width(&parts, m), l),
        |range, mut out| {
            let q = out.ncols() - l;
            regressor_into(&sub(&parts, &range), mu, &times[range.clone()], None, out.as_mut().subcols_mut(0, q));
            out.subcols_mut(q, l).copy_from(y.subcols(range.start, range.len()).transpose());
        },
        "output equation",
    )?
    .theta;
    // ê = y − C(µ)x − D(µ)u, block of columns by block (the regressor is
    // built again per block rather than kept: it is (n+r)·m rows × Ñ).
    let mut e_hat = y.to_owned();
    const BLOCK: usize = 8192;
    let q_cd = width(&parts, m);
    // Blocks in parallel. A worker builds its full-size blocks in one
    // buffer of its own (a fresh 8192 × q regressor per block was zeroed
    // and page-faulted), the last, shorter block in a matrix of its own
    // shape: each product is the same as one block at a time.
    {
        use rayon::prelude::*;
        e_hat.as_mut().par_col_chunks_mut(BLOCK).enumerate().for_each_init(
            || None::<Mat<f64>>,
            |full, (b, mut dst)| {
                let (start, len) = (b * BLOCK, dst.ncols());
                let mut spare = None;
                let reg = crate::linalg::block_buffer(full, &mut spare, (len, q_cd), (BLOCK, q_cd));
                regressor_into(&sub(&parts, &(start..start + len)), mu, &times[start..start + len], None, reg.as_mut());
                // (reg · cdᵀ)ᵀ: the product in its column-major shape (len × l).
                // Written as cd · regᵀ (l × len, a row-major right side) this step
                // took ~15 ms of a §3.8.2 realisation's ~28, against ~4 ms now.
                let fitted = crate::linalg::mul_seq(reg.as_ref(), cd.transpose());
                dst -= fitted.transpose();
            },
        );
    }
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
    let t_cur: Vec<usize> = cur.iter().map(|&j| times[j]).collect();
    let a_dep = if constant_a { Dependence::Constant } else { Dependence::Varying };
    let parts = [Part { s: states, dep: a_dep }, Part { s: u, dep: structure.b }, Part { s: e_hat.as_ref(), dep: structure.k }];
    let abk = lstsq_blocks(
        cur.len(),
        (width(&parts, m), n),
        |range, mut out| {
            let cols = &cur[range.clone()];
            let q = out.ncols() - n;
            regressor_into(&parts, mu, &t_cur[range], Some(cols), out.as_mut().subcols_mut(0, q));
            for (k, &c) in cols.iter().enumerate() {
                for i in 0..n {
                    out[(k, q + i)] = states[(i, c + 1)];
                }
            }
        },
        "state equation",
    )?
    .theta;
    let mb = if structure.b == Dependence::Varying { m } else { 1 };
    let mk = if structure.k == Dependence::Varying { m } else { 1 };
    let ma = if constant_a { 1 } else { m };
    let mut a = split(abk.as_ref(), 0, ma, n);
    if constant_a && m > 1 {
        // The model keeps one A part per µ component, A(µ) = Σ µ_i A_i: a
        // constant A is A_1 = A / µ_1 where the first column is constant.
        let first = mu[(0, 0)];
        if !(first != 0.0 && mu.row(0).iter().all(|&v| v == first)) {
            return Err(Error::param("constant_a", "the first scheduling column must be constant (e.g. 1) to carry the constant A"));
        }
        a[0] = faer::Scale(1.0 / first) * &a[0];
        a.resize_with(m, || Mat::zeros(n, n));
    }
    let b = split(abk.as_ref(), ma * n, mb, r);
    let k = split(abk.as_ref(), ma * n + mb * r, mk, l);
    LpvModel::new(a, b, c, d, k)
}
