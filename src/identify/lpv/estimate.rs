//! The planner's estimates of the LPV routes (see `plan.rs` for the table
//! of their costs): the streamed primal Gram, the dense and the low-rank
//! kernel, and kernel row selection; what the options allow; and what would
//! fit a refused problem.

use super::super::params::{Form, LowRank, LpvChecked, Order, Route, Selection};
use super::super::plan::{eigen_cost, solve_cost, Dims, Prepared, Rates, RouteEstimate};
use super::{dense_bytes, dense_copies, low_rank_bytes, low_rank_cap, selected_bytes, windows, Parts};
use crate::kernel::primal_rows;
use crate::solve::Regularisation;

/// Rows of each regression's primal regressor that are not exact
/// combinations of others (`kernel::Reduction`), where planning found
/// them: the primal route's Gram and solve are that size, and they bound
/// the kernel's rank.
#[derive(Clone, Debug, Default)]
pub(crate) struct Independent {
    rows: Vec<Option<usize>>,
    /// The flops the search took while binding.
    search_flops: f64,
}

impl Independent {
    pub(crate) fn of(prepared: &Prepared) -> Self {
        Independent {
            rows: prepared.reductions.iter().map(|r| r.as_ref().map(|r| r.regressors())).collect(),
            search_flops: prepared.search_flops,
        }
    }

    /// Rows of window `w`'s regressor after the reduction (the full count
    /// where none was found or looked for); `None` on overflow.
    fn rows(&self, d: &Dims, opts: &LpvChecked, w: usize) -> Option<usize> {
        let first = windows(opts).start;
        match self.rows.get(w - first) {
            Some(Some(q)) => Some(*q),
            _ => primal_rows(d.r, d.l, d.m, &Parts::new(opts).primal(w, true)),
        }
    }
}

/// The estimate of one LPV route.
pub(crate) fn estimate(route: Route, d: &Dims, opts: &LpvChecked, rates: &Rates, rows: &Independent) -> RouteEstimate {
    let mut e = match route {
        Route::Primal => primal(d, opts, rates, rows),
        Route::DenseKernel => dense(d, opts, rates),
        Route::LowRankKernel => low_rank(d, opts, rates, rows),
        _ => selected(d, opts, rates),
    };
    e.flops += shared_flops(d, opts) + rows.search_flops;
    // The search for dependent rows, small Grams of the scheduling
    // products streamed over the data: at about the vector-update rate
    // (2.8 Mflop in 0.3 ms on §4.8.1 at N = 1000, p = 3, measured).
    // On long records its blocks run in parallel (`Reduction::find`).
    let workers = if d.samples > crate::kernel::FIND_BLOCK { rayon::current_num_threads().max(1) as f64 } else { 1.0 };
    e.seconds += rows.search_flops / (rates.axpy * workers);
    e
}

/// Flops every LPV route shares after its own work, counted in the floor
/// (their seconds are in the per-sample part): the QR of (Γ·K·Z0)ᵀ (f·l
/// columns) and the realisation's two least squares, each the QR of its
/// regressor beside its targets, 2·Ñ·columns² apiece.
pub(crate) fn shared_flops(d: &Dims, opts: &LpvChecked) -> f64 {
    use crate::model::Dependence;
    let s = opts.resolved_structure();
    let parts = |dep: Dependence| if dep == Dependence::Varying { d.m } else { 1 };
    let n = d.order;
    let fl = opts.future() * d.l;
    let output = n * parts(s.c) + if opts.windows.feedthrough { d.r * parts(s.d) } else { 0 } + d.l;
    let state = n * parts(s.a) + d.r * parts(s.b) + d.l * parts(s.k) + n;
    2.0 * d.nt as f64 * ((fl * fl + output * output + state * state) as f64)
}

/// The routes the options allow for an LPV method.
pub(crate) fn routes(opts: &LpvChecked) -> Vec<Route> {
    if opts.selection != Selection::All {
        return vec![Route::SelectedRows];
    }
    let kernel = match opts.low_rank {
        LowRank::Off => vec![Route::DenseKernel],
        LowRank::Always => vec![Route::LowRankKernel],
        LowRank::Auto => vec![Route::DenseKernel, Route::LowRankKernel],
    };
    if opts.regularisation.penalty == crate::solve::Penalty::Bpdn {
        // ℓ1 coefficients are the primal regressor's: the kernel routes have none.
        return vec![Route::Primal];
    }
    match opts.form {
        Form::Primal => vec![Route::Primal],
        Form::Kernel => kernel,
        Form::Auto => std::iter::once(Route::Primal).chain(kernel).collect(),
    }
}

/// Rows q of the widest predictor regression (`Plan::parameters`).
pub(crate) fn regression_rows(d: &Dims, opts: &LpvChecked) -> Option<usize> {
    let parts = Parts::new(opts);
    windows(opts).map(|w| primal_rows(d.r, d.l, d.m, &parts.primal(w, true))).try_fold(0, |acc, q| q.map(|q| acc.max(q)))
}

pub(crate) fn primal(d: &Dims, opts: &LpvChecked, rates: &Rates, rows: &Independent) -> RouteEstimate {
    let parts = Parts::new(opts);
    let (nt, l) = (d.nt as f64, d.l as f64);
    let mut seconds = rates.shared_seconds(d.samples);
    let mut flops = 0.0;
    let mut peak: u64 = 0;
    let (mut widest, mut widest_full) = (0, 0);
    let mut overflow = false;
    for w in windows(opts) {
        let Some(q) = rows.rows(d, opts, w) else {
            overflow = true;
            break;
        };
        widest = widest.max(q);
        let full = primal_rows(d.r, d.l, d.m, &parts.primal(w, true)).unwrap_or(q);
        widest_full = widest_full.max(full);
        let (qf, qa) = (q as f64, q as f64 + l);
        let gram = qa * qa * nt;
        let build = qa * nt * (w + 2) as f64;
        // Tikhonov + GCV with q ≥ Ñ regressor rows goes through the
        // eigendecomposition (`solve::solve_gram`), priced as such.
        let eigen_route = opts.regularisation == crate::solve::Regularisation::TIKHONOV_GCV && !crate::solve::gram_reduces(q, d.nt);
        let (solve, solve_seconds) = if eigen_route { eigen_cost(qf, rates) } else { solve_cost(qf, &opts.regularisation, rates) };
        flops += gram + build + solve;
        let fill_rate = if q < full { rates.fill_reduced } else { rates.fill };
        seconds += gram / rates.gemm + build / fill_rate + solve_seconds;
        // The Gram, and the larger of what summing it holds beside it (a
        // block of the regressor, or partial Grams and blocks) and the
        // solve's own matrices (after).
        let regressor = crate::kernel::gram_scratch_bytes(q + d.l, d.nt);
        let bytes =
            (8u64.saturating_mul(qa as u64).saturating_mul(qa as u64)).saturating_add(regressor.max(solve_bytes(q, eigen_route, opts)));
        peak = peak.max(bytes);
    }
    if overflow {
        return RouteEstimate {
            route: Route::Primal,
            bytes: u64::MAX,
            flops: f64::INFINITY,
            seconds: f64::INFINITY,
            fits: false,
            detail: "more than 2^64 regressor rows".into(),
        };
    }
    let qs = primal_rows(d.r, d.l, d.m, &parts.primal(opts.past(), false)).unwrap_or(usize::MAX) as f64;
    // Z0 drops the rows its regression dropped (the same scheduling runs):
    // its reduced size taken in the regressions' proportion.
    let qs = if widest < widest_full { qs * widest as f64 / widest_full as f64 } else { qs };
    let fl = (opts.future() * d.l) as f64;
    let state = qs * nt * (opts.past() + 1) as f64;
    flops += state + 2.0 * fl * qs * nt;
    // W·Z0: a reduced long record's through faer's GEMM, at its rate;
    // otherwise column by column, at a quarter of it.
    let product_rate = if widest < widest_full && d.nt > crate::linalg::BLOCKED_ABOVE { rates.gemm } else { rates.gemm / 4.0 };
    let fill_rate = if widest < widest_full { rates.fill_reduced } else { rates.fill };
    seconds += state / fill_rate + 2.0 * fl * qs * nt / product_rate;
    // On long records the realisation's matrices come after the Gram's are
    // freed (blocked SVD and regressions); on short ones they are counted
    // on top, as before.
    let (data, after) = d.common_parts(opts.future(), true);
    let bytes = if d.nt > crate::linalg::BLOCKED_ABOVE { data.saturating_add(peak.max(after)) } else { peak.saturating_add(data + after) };
    let detail = if widest < widest_full {
        format!("q = {widest_full} regressor rows, {widest} independent")
    } else {
        format!("q = {widest} regressor rows")
    };
    RouteEstimate { route: Route::Primal, bytes, flops, seconds, fits: false, detail }
}

/// The workspace of an n × n eigendecomposition with eigenvectors, as faer
/// states it; above 2²⁰ rows, which no machine holds, two n × n matrices
/// stand for it, so that its size is not computed where it would overflow.
fn eigen_workspace_bytes(n: usize) -> u64 {
    if n > 1 << 20 {
        return 16u64.saturating_mul((n as u64).saturating_mul(n as u64));
    }
    let par = crate::solve::decomposition_parallelism(n);
    faer::linalg::evd::self_adjoint_evd_scratch::<f64>(n, faer::linalg::evd::ComputeEigenvectors::Yes, par, Default::default()).size_bytes()
        as u64
}

/// The bytes the primal solve of q regressor rows holds besides the Gram:
/// faer's workspaces as faer states them, and the matrices beside them.
fn solve_bytes(q: usize, eigen_route: bool, opts: &LpvChecked) -> u64 {
    use crate::solve::{Penalty, Regularisation};
    let square = 8u64.saturating_mul(q as u64).saturating_mul(q as u64);
    let par = crate::solve::decomposition_parallelism(q);
    // The eigenvectors, and the workspace (its tridiagonal copy of the
    // matrix included).
    let eigen = || square.saturating_add(eigen_workspace_bytes(q));
    match opts.regularisation {
        _ if eigen_route => eigen(),
        // The reduced copy of the Gram and the reduction's workspace.
        Regularisation::TIKHONOV_GCV => {
            let scratch = faer::linalg::evd::tridiag::tridiag_in_place_scratch::<f64>(q, par, Default::default());
            square.saturating_add(scratch.size_bytes() as u64)
        }
        // The Gram plus λI, factored in place.
        Regularisation { penalty: Penalty::Tikhonov, level: crate::solve::Level::Fixed(_) } => square,
        Regularisation { penalty: Penalty::Bpdn, .. } => square.saturating_mul(2),
        _ => eigen(),
    }
}

pub(crate) fn dense(d: &Dims, opts: &LpvChecked, rates: &Rates) -> RouteEstimate {
    let nt = d.nt as f64;
    let (p, f) = (opts.past(), opts.future());
    let mut entries = 0.0;
    let (mut solve, mut solve_seconds) = (0.0, 0.0);
    for w in windows(opts) {
        entries += nt * nt / 2.0 * d.entry_flops(w);
        let (f, s) = solve_cost(nt, &opts.regularisation, rates);
        solve += f;
        solve_seconds += s;
    }
    let products = if opts.method().is_opt() {
        (0..f).map(|i| nt * nt * (d.entry_flops(p - i) + 2.0 * d.l as f64)).sum::<f64>()
    } else {
        nt * nt * (d.entry_flops(p) + 2.0 * (f * d.l) as f64)
    };
    let seconds = rates.shared_seconds(d.samples) + (entries + products) / rates.entry + solve_seconds;
    let bytes = dense_bytes(opts, d.nt).saturating_add(d.common_bytes(f));
    RouteEstimate {
        route: Route::DenseKernel,
        bytes,
        flops: entries + products + solve,
        seconds,
        fits: false,
        detail: format!("Ñ = {}, {} Ñ×Ñ matrices", d.nt, dense_copies(opts)),
    }
}

pub(crate) fn low_rank(d: &Dims, opts: &LpvChecked, rates: &Rates, rows: &Independent) -> RouteEstimate {
    let nt = d.nt as f64;
    let (p, f) = (opts.past(), opts.future());
    let mut seconds = rates.shared_seconds(d.samples);
    let mut flops = 0.0;
    let mut widest = 0;
    for w in windows(opts) {
        let rank = low_rank_cap(rows.rows(d, opts, w), d.nt);
        widest = widest.max(rank);
        let mf = rank as f64;
        let entries = (mf + 1.0) * nt * d.entry_flops(w);
        let updates = nt * mf * mf;
        let (small, small_seconds) = solve_cost(mf, &Regularisation::NONE, rates);
        let dense = 4.0 * nt * mf * mf + small;
        // Products through the pivot rows: f kernels (PBSIDopt) or one row block (PBSID).
        let products =
            if opts.method().is_opt() { (0..f).map(|k| mf * nt * d.entry_flops(p - k)).sum::<f64>() } else { mf * nt * d.entry_flops(p) }
                + 2.0 * (f * d.l) as f64 * mf * nt;
        flops += entries + updates + dense + products;
        // The updates read the factor's earlier columns once per pivot: from
        // the cache while it fits, else from main memory.
        let update_rate = if crate::cost::factor_streams((d.nt as u64).saturating_mul(rank as u64).saturating_mul(8)) {
            rates.stream
        } else {
            rates.axpy
        };
        seconds +=
            entries / rates.row_entry + products / rates.entry + updates / update_rate + 4.0 * nt * mf * mf / rates.gemm + small_seconds;
    }
    // Beside the factor, the solve holds LᵀL and its eigenvectors (M × M
    // each), and at once either the eigendecomposition's workspace or
    // W = V Λ^(-1/2).
    let square = 8u64.saturating_mul((widest as u64).saturating_mul(widest as u64));
    let solve = square.saturating_mul(2).saturating_add(eigen_workspace_bytes(widest).max(square));
    let bytes = low_rank_bytes(d.nt, widest).saturating_add(solve).saturating_add(d.common_bytes(f));
    RouteEstimate { route: Route::LowRankKernel, bytes, flops, seconds, fits: false, detail: format!("Ñ = {}, rank ≤ {widest}", d.nt) }
}

pub(crate) fn selected(d: &Dims, opts: &LpvChecked, rates: &Rates) -> RouteEstimate {
    // A tolerance keeps rows until the rule is met or the memory limit
    // stops it (the route then says so): the bound is what fits.
    let rows = match opts.selection {
        Selection::Count(m) => m.min(d.nt),
        _ => {
            d.nt.min((opts.common.memory_limit.saturating_sub(d.common_bytes(opts.future())) / selected_bytes(d.nt, 1).max(1)) as usize)
                .max(1)
        }
    };
    let nt = d.nt as f64;
    let mf = rows as f64;
    let windows = windows(opts).len() as f64;
    let entries = windows * (mf + 1.0) * nt * d.entry_flops(opts.past()) * (1.0 + opts.future() as f64 / windows);
    let ls = windows * 6.0 * nt * mf * mf;
    let bytes = selected_bytes(d.nt, rows).saturating_add(d.common_bytes(opts.future()));
    let upper = if matches!(opts.selection, Selection::Count(_)) { "" } else { " (upper bound)" };
    RouteEstimate {
        route: Route::SelectedRows,
        bytes,
        flops: entries + ls,
        seconds: rates.shared_seconds(d.samples) + entries / rates.entry + ls / rates.eig,
        fits: false,
        detail: format!("Ñ = {}, {rows} rows{upper}", d.nt),
    }
}

/// What would fit the limit instead: the kernel form, a row selection, a
/// shorter past window (the planner adds fewer samples and a larger limit).
pub(crate) fn what_would_fit(d: &Dims, opts: &LpvChecked) -> Vec<String> {
    let mut ways = Vec::new();
    if opts.form == Form::Primal {
        let kernel = [dense(d, opts, &Rates::DEV_2C), low_rank(d, opts, &Rates::DEV_2C, &Independent::default())]
            .into_iter()
            .filter(|c| c.bytes <= opts.common.memory_limit)
            .min_by(|a, b| a.seconds.total_cmp(&b.seconds));
        if let Some(k) = kernel {
            ways.push(format!("the kernel form (`form = kernel`: {})", k.describe()));
        }
    }
    {
        let rows = opts.common.memory_limit.saturating_sub(d.common_bytes(opts.future())) / selected_bytes(d.nt, 1).max(1);
        if rows > 0 {
            ways.push(format!("row selection of at most {} kernel rows (`selection = {}`)", rows.min(d.nt as u64), rows.min(d.nt as u64)));
        }
        let fits = |p: usize| {
            let mut o = opts.0.clone();
            o.windows.past = p;
            o.windows.future = opts.future().min(p);
            let o = LpvChecked(o);
            // The order must still fit the f·l rows of Γ·K·Z0.
            if let Order::Fixed(n) = o.windows.order {
                if n > o.future() * d.l {
                    return false;
                }
            }
            let dd = Dims { nt: (d.samples + 1).saturating_sub(p + o.future()).max(1), ..*d };
            routes(&o)
                .into_iter()
                .any(|route| estimate(route, &dd, &o, &Rates::DEV_2C, &Independent::default()).bytes <= opts.common.memory_limit)
        };
        if let Some(p) = (1..opts.past()).rev().find(|&p| fits(p)) {
            ways.push(format!("a past window of p = {p} (`past = {p}`)"));
        }
    }
    ways
}
