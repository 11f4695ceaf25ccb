//! The route planner: before any work, the flops and peak bytes of every
//! exact way to compute an identification's regressions, and the choice of
//! the cheapest one that fits the memory limit.
//!
//! The LPV regressions can be solved three exact ways, which give the same
//! predictor (the primal Gram ΦΦᵀ and the dual kernel ΦᵀΦ share their
//! nonzero spectrum):
//!
//! | route | work | peak memory |
//! |---|---|---|
//! | primal (streamed) | (q+l)²·Ñ GEMM flops for the Gram, 9q³ for its eigendecomposition | O(q² + Ñ·(r+l+m)) |
//! | dense kernel | Ñ²/2 kernel entries, 4/3·Ñ³ (GCV) or 9Ñ³ (eigenvectors) | 2–4 Ñ² |
//! | low-rank kernel | M·Ñ kernel entries, Ñ·M² for the factor, M ≤ min(q, Ñ) | 2·Ñ·M |
//!
//! with q the regressor rows of the widest regression (Table 4.2's curse of
//! dimensionality: (r+l)·Σ_j m^j). The primal route wins while q ≪ Ñ; the
//! kernel routes win when q exceeds Ñ (long windows, many scheduling
//! signals). Row selection (§4.7) is approximate and only taken when asked
//! for. The time of each route is its flop count over a rate per kind of
//! work, measured on the 2-core development machine ([`Rates::DEV_2C`];
//! BENCHMARKS.md records how well the estimates do).

use super::lpv::{self, Parts};
use super::lti;
use super::params::{Checked, Form, LowRank, Method, Order, ParamGuard, Route, Selection};
use crate::data::Dataset;
use crate::error::{human_bytes, Error, Result};
use crate::kernel::primal_rows;
use crate::solve::Regularisation;

/// Sustained rates of the kinds of work the routes do, in flop/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    /// Large f64 GEMM (faer, all cores).
    pub gemm: f64,
    /// Kernel entries and regressor entries: short scalar dot products and
    /// running products.
    pub entry: f64,
    /// Dense symmetric eigendecomposition with eigenvectors, and SVD.
    pub eig: f64,
    /// Householder tridiagonalisation (GCV without eigenvectors).
    pub tridiag: f64,
    /// Vector updates that stream through memory (pivoted Cholesky).
    pub axpy: f64,
    /// Seconds per sample of the work every route shares: loading the data
    /// into kernel layout, the SVD of Γ·K·Z0 and the realisation.
    pub per_sample: f64,
    /// Seconds every identification costs whatever its size (thread-pool
    /// wake-ups, the small decompositions of the realisation).
    pub fixed: f64,
}

impl Rates {
    /// Measured on the 2-core development machine (BENCHMARKS.md, "Route
    /// planner").
    pub const DEV_2C: Rates =
        Rates { gemm: 5.0e10, entry: 3.0e9, eig: 2.0e10, tridiag: 1.0e10, axpy: 6.0e9, per_sample: 2.0e-6, fixed: 0.025 };
}

/// One route's estimate.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RouteEstimate {
    /// The route.
    pub route: Route,
    /// Estimated peak bytes of the whole identification.
    pub bytes: u64,
    /// Estimated floating-point operations.
    pub flops: f64,
    /// Estimated seconds ([`Rates::DEV_2C`]).
    pub seconds: f64,
    /// Whether `bytes` is within the memory limit.
    pub fits: bool,
    /// The sizes behind the estimate, for the user.
    pub detail: String,
}

impl RouteEstimate {
    /// "primal (q = 422 rows): about 0.05 s, 12.0 MiB".
    pub fn describe(&self) -> String {
        format!("{} ({}): about {}, {}", self.route.name(), self.detail, human_seconds(self.seconds), human_bytes(self.bytes))
    }
}

fn human_seconds(s: f64) -> String {
    if s < 1.0 {
        format!("{:.0} ms", (s * 1e3).max(1.0))
    } else if s < 600.0 {
        format!("{s:.1} s")
    } else {
        format!("{:.0} min", s / 60.0)
    }
}

/// The planner's decision.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Plan {
    /// The route taken: the fastest estimate within the memory limit.
    pub chosen: RouteEstimate,
    /// Every route considered, fastest first.
    pub candidates: Vec<RouteEstimate>,
    /// The memory limit in force.
    pub limit: u64,
    /// Parameters per output of the widest predictor regression (q rows of
    /// its regressor), where the method has one over all samples (LTI and
    /// LPV; `None` for the periodic methods, whose per-phase regressions
    /// are checked when the options are validated, or when q overflows).
    pub parameters: Option<usize>,
    /// Equations of each regression: the Ñ = N − p − f + 1 windowed samples.
    pub equations: usize,
}

impl Plan {
    /// The next-fastest route considered, if any.
    pub fn runner_up(&self) -> Option<&RouteEstimate> {
        self.candidates.iter().find(|c| c.route != self.chosen.route)
    }

    /// One line for the user: the choice, its estimate and the runner-up.
    pub fn summary(&self) -> String {
        let mut s = format!("route: {}", self.chosen.describe());
        if let Some(r) = self.runner_up() {
            s += &format!("; runner-up: {}{}", r.describe(), if r.fits { "" } else { " (over the memory limit)" });
        }
        s
    }
}

/// Sizes every estimate uses.
#[derive(Clone, Copy)]
struct Dims {
    r: usize,
    l: usize,
    m: usize,
    samples: usize,
    nt: usize,
    /// The order realised (the given one, or its bound f·l).
    order: usize,
}

impl Dims {
    /// Bytes every route holds at its peak besides its own matrices: the
    /// working data and their kernel layout (2 copies of N·(r+l+m)), and the
    /// larger of Γ·K·Z0 with its SVD (3 × f·l·Ñ: the matrix, its packed copy
    /// and V) and the realisation's regressor kron(µ, [x; u; ê]) with its
    /// target and the least squares' right-hand side (1.5 × (n+r+l)·m·Ñ).
    fn common_bytes(&self, f: usize) -> u64 {
        let projection = 3 * f * self.l * self.nt;
        let realisation = 3 * (self.order + self.r + self.l) * self.m * self.nt / 2;
        8 * (2 * self.samples * (self.r + self.l + self.m) + projection.max(realisation)) as u64
    }

    /// Flops of one kernel entry of window w: per lag the dots of u, y and
    /// µ and the running product, plus the feed-through term.
    fn entry_flops(&self, w: usize) -> f64 {
        (w * (2 * (self.r + self.l + self.m) + 5) + 2 * (self.r + self.m)) as f64
    }
}

/// Plans `identify(data, params)` (see the module documentation). Validates
/// the options first; refuses, before any work, a problem whose cheapest
/// exact route is over `opts.memory_limit`, naming the route, its estimate
/// and what would fit.
pub fn plan(data: &Dataset, params: &impl ParamGuard) -> Result<Plan> {
    let checked = params.check()?;
    let opts = &checked;
    opts.check_data(data)?;
    let work = opts.working_data(data)?;
    let d = Dims {
        r: work.inputs(),
        l: work.outputs(),
        m: work.scheduling().max(1),
        samples: work.samples(),
        nt: (work.samples() + 1).saturating_sub(opts.past + opts.future).max(1),
        order: match opts.order {
            Order::Fixed(n) => n,
            Order::LargestGap => opts.future * work.outputs(),
        },
    };
    let rates = Rates::DEV_2C;
    let mut candidates = match opts.method {
        Method::LtiPbsid | Method::LtiPbsidOpt => vec![least_squares(&d, opts, &work, &rates), primal(&d, opts, &rates)],
        Method::PeriodicPbsid | Method::PeriodicPbsidOpt => vec![per_phase(&d, opts, &rates)],
        Method::LpvPbsid | Method::LpvPbsidOpt => lpv_routes(opts).into_iter().map(|route| lpv_estimate(route, &d, opts, &rates)).collect(),
    };
    for c in &mut candidates {
        c.fits = c.bytes <= opts.memory_limit;
    }
    candidates.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
    let limit = opts.memory_limit;
    // The LTI least squares works on the regressor itself, not its Gram
    // (the condition number is not squared): taken whenever it fits, the
    // streamed Gram only for records too long to store.
    let preferred = candidates.iter().find(|c| c.fits && c.route == Route::LeastSquares);
    match preferred.or_else(|| candidates.iter().find(|c| c.fits)) {
        Some(chosen) => {
            Ok(Plan { chosen: chosen.clone(), candidates, limit, parameters: regression_rows(&d, opts, &work), equations: d.nt })
        }
        None => {
            let cheapest = candidates.iter().min_by_key(|c| c.bytes).expect("every method has a route").clone();
            Err(Error::TooBig {
                what: format!(
                    "the cheapest exact route, {} ({}, about {})",
                    cheapest.route.name(),
                    cheapest.detail,
                    human_seconds(cheapest.seconds)
                ),
                bytes: cheapest.bytes,
                limit,
                hint: what_would_fit(&d, opts),
            })
        }
    }
}

/// Rows q of the widest predictor regression (see [`Plan::parameters`]).
fn regression_rows(d: &Dims, opts: &Checked, work: &Dataset) -> Option<usize> {
    match opts.method {
        Method::LtiPbsid | Method::LtiPbsidOpt => Some(super::lti::regressors(work, opts)),
        Method::PeriodicPbsid | Method::PeriodicPbsidOpt => None,
        Method::LpvPbsid | Method::LpvPbsidOpt => {
            let parts = Parts::new(opts);
            lpv::windows(opts).map(|w| primal_rows(d.r, d.l, d.m, &parts.primal(w, true))).try_fold(0, |acc, q| q.map(|q| acc.max(q)))
        }
    }
}

/// The estimate of one LPV route.
fn lpv_estimate(route: Route, d: &Dims, opts: &Checked, rates: &Rates) -> RouteEstimate {
    match route {
        Route::Primal => primal(d, opts, rates),
        Route::DenseKernel => dense(d, opts, rates),
        Route::LowRankKernel => low_rank(d, opts, rates),
        _ => selected(d, opts, rates),
    }
}

/// The routes the options allow for an LPV method.
fn lpv_routes(opts: &Checked) -> Vec<Route> {
    if opts.selection != Selection::All {
        return vec![Route::SelectedRows];
    }
    let kernel = match opts.low_rank {
        LowRank::Off => vec![Route::DenseKernel],
        LowRank::Always => vec![Route::LowRankKernel],
        LowRank::Auto => vec![Route::DenseKernel, Route::LowRankKernel],
    };
    match opts.form {
        Form::Primal => vec![Route::Primal],
        Form::Kernel => kernel,
        Form::Auto => std::iter::once(Route::Primal).chain(kernel).collect(),
    }
}

fn solve_flops(n: f64, reg: &Regularisation, rates: &Rates) -> f64 {
    // Seconds-equivalent expressed in GEMM flops, so one rate converts.
    match reg {
        Regularisation::Tikhonov(_) => n * n * n / 3.0,
        Regularisation::TikhonovGcv => 4.0 / 3.0 * n * n * n * rates.gemm / rates.tridiag,
        _ => 9.0 * n * n * n * rates.gemm / rates.eig,
    }
}

fn primal(d: &Dims, opts: &Checked, rates: &Rates) -> RouteEstimate {
    let parts = Parts::new(opts);
    let (nt, l) = (d.nt as f64, d.l as f64);
    let mut seconds = rates.fixed + d.samples as f64 * rates.per_sample;
    let mut flops = 0.0;
    let mut peak: u64 = 0;
    let mut widest = 0;
    let mut overflow = false;
    for w in lpv::windows(opts) {
        let Some(q) = primal_rows(d.r, d.l, d.m, &parts.primal(w, true)) else {
            overflow = true;
            break;
        };
        widest = widest.max(q);
        let (qf, qa) = (q as f64, q as f64 + l);
        let gram = qa * qa * nt;
        let build = qa * nt * (w + 2) as f64;
        let solve = solve_flops(qf, &opts.regularisation, rates);
        flops += gram + build + solve;
        seconds += gram / rates.gemm + build / rates.entry + solve / rates.gemm;
        // The Gram, the eigenvectors and the eigensolver's workspace, and
        // one block of the regressor.
        let block = crate::kernel::block_columns(q + d.l) as u64;
        let bytes = (8u64.saturating_mul(qa as u64).saturating_mul(qa as u64))
            .saturating_add(8u64.saturating_mul(3).saturating_mul((q as u64).saturating_mul(q as u64)))
            .saturating_add(8 * (q + d.l) as u64 * block);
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
    let qs = primal_rows(d.r, d.l, d.m, &parts.primal(opts.past, false)).unwrap_or(usize::MAX) as f64;
    let fl = (opts.future * d.l) as f64;
    let state = qs * nt * (opts.past + 1) as f64;
    flops += state + 2.0 * fl * qs * nt;
    seconds += state / rates.entry + 2.0 * fl * qs * nt / (rates.gemm / 4.0);
    RouteEstimate {
        route: Route::Primal,
        bytes: peak.saturating_add(d.common_bytes(opts.future)),
        flops,
        seconds,
        fits: false,
        detail: format!("q = {widest} regressor rows"),
    }
}

fn dense(d: &Dims, opts: &Checked, rates: &Rates) -> RouteEstimate {
    let nt = d.nt as f64;
    let (p, f) = (opts.past, opts.future);
    let mut entries = 0.0;
    let mut solve = 0.0;
    for w in lpv::windows(opts) {
        entries += nt * nt / 2.0 * d.entry_flops(w);
        solve += solve_flops(nt, &opts.regularisation, rates);
    }
    let products = if opts.method.is_opt() {
        (0..f).map(|i| nt * nt * (d.entry_flops(p - i) + 2.0 * d.l as f64)).sum::<f64>()
    } else {
        nt * nt * (d.entry_flops(p) + 2.0 * (f * d.l) as f64)
    };
    let seconds = (rates.fixed + d.samples as f64 * rates.per_sample) + (entries + products) / rates.entry + solve / rates.gemm;
    let bytes = lpv::dense_bytes(opts, d.nt).saturating_add(d.common_bytes(f));
    RouteEstimate {
        route: Route::DenseKernel,
        bytes,
        flops: entries + products + solve,
        seconds,
        fits: false,
        detail: format!("Ñ = {}, {} Ñ×Ñ matrices", d.nt, lpv::dense_copies(opts)),
    }
}

fn low_rank(d: &Dims, opts: &Checked, rates: &Rates) -> RouteEstimate {
    let parts = Parts::new(opts);
    let nt = d.nt as f64;
    let (p, f) = (opts.past, opts.future);
    let mut seconds = rates.fixed + d.samples as f64 * rates.per_sample;
    let mut flops = 0.0;
    let mut widest = 0;
    for w in lpv::windows(opts) {
        let rank = lpv::low_rank_cap(primal_rows(d.r, d.l, d.m, &parts.primal(w, true)), d.nt);
        widest = widest.max(rank);
        let mf = rank as f64;
        let entries = (mf + 1.0) * nt * d.entry_flops(w);
        let updates = nt * mf * mf;
        let dense = 4.0 * nt * mf * mf + solve_flops(mf, &Regularisation::None, rates);
        // Products through the pivot rows: f kernels (PBSIDopt) or one row block (PBSID).
        let products =
            if opts.method.is_opt() { (0..f).map(|k| mf * nt * d.entry_flops(p - k)).sum::<f64>() } else { mf * nt * d.entry_flops(p) }
                + 2.0 * (f * d.l) as f64 * mf * nt;
        flops += entries + updates + dense + products;
        seconds += (entries + products) / rates.entry + updates / rates.axpy + dense / rates.gemm;
    }
    let bytes = lpv::low_rank_bytes(d.nt, widest).saturating_add(24 * (widest as u64).pow(2)).saturating_add(d.common_bytes(f));
    RouteEstimate { route: Route::LowRankKernel, bytes, flops, seconds, fits: false, detail: format!("Ñ = {}, rank ≤ {widest}", d.nt) }
}

fn selected(d: &Dims, opts: &Checked, rates: &Rates) -> RouteEstimate {
    // A tolerance keeps rows until the rule is met or the memory limit
    // stops it (the route then says so): the bound is what fits.
    let rows = match opts.selection {
        Selection::Count(m) => m.min(d.nt),
        _ => {
            d.nt.min((opts.memory_limit.saturating_sub(d.common_bytes(opts.future)) / lpv::selected_bytes(d.nt, 1).max(1)) as usize).max(1)
        }
    };
    let nt = d.nt as f64;
    let mf = rows as f64;
    let windows = lpv::windows(opts).len() as f64;
    let entries = windows * (mf + 1.0) * nt * d.entry_flops(opts.past) * (1.0 + opts.future as f64 / windows);
    let ls = windows * 6.0 * nt * mf * mf;
    let bytes = lpv::selected_bytes(d.nt, rows).saturating_add(d.common_bytes(opts.future));
    let upper = if matches!(opts.selection, Selection::Count(_)) { "" } else { " (upper bound)" };
    RouteEstimate {
        route: Route::SelectedRows,
        bytes,
        flops: entries + ls,
        seconds: (rates.fixed + d.samples as f64 * rates.per_sample) + entries / rates.entry + ls / rates.eig,
        fits: false,
        detail: format!("Ñ = {}, {rows} rows{upper}", d.nt),
    }
}

fn least_squares(d: &Dims, opts: &Checked, work: &Dataset, rates: &Rates) -> RouteEstimate {
    let q = lti::regressors(work, opts) as f64;
    let nt = d.nt as f64;
    let regressions = lpv::windows(opts).len() as f64;
    let flops = regressions * 6.0 * nt * q * q;
    let bytes = 8 * (q as u64) * (3 * d.nt as u64 + q as u64) + 8 * (d.samples * (d.r + d.l)) as u64 + d.common_bytes(opts.future);
    RouteEstimate {
        route: Route::LeastSquares,
        bytes,
        flops,
        seconds: (rates.fixed + d.samples as f64 * rates.per_sample) + flops / rates.eig,
        fits: false,
        detail: format!("q = {q} regressors"),
    }
}

fn per_phase(d: &Dims, opts: &Checked, rates: &Rates) -> RouteEstimate {
    // Per phase: the ARX regressor (q × Ñ/π) and its SVD; all phases'
    // Γ_k·K_k·Z_k (f·l × Ñ) and right singular vectors; Θ or M.
    let nz = (d.r + d.l) as u64;
    let widest = lpv::windows(opts).end as u64 - 1;
    let pi = opts.period.unwrap_or(1).max(1) as u64;
    let q = widest * nz + d.r as u64;
    let cols = d.nt as u64 / pi + 1;
    let fl = (opts.future * d.l) as u64;
    let side = fl * pi;
    let bytes = 8 * (q * (3 * cols + q) + 3 * fl * d.nt as u64 + 4 * side * side);
    let flops = 6.0 * (d.nt as f64) * (q as f64).powi(2) * lpv::windows(opts).len() as f64 + 9.0 * (side as f64).powi(3);
    RouteEstimate {
        route: Route::PerPhase,
        bytes,
        flops,
        seconds: (rates.fixed + d.samples as f64 * rates.per_sample) + flops / rates.eig,
        fits: false,
        detail: format!("π = {pi} phases of q = {q} regressors"),
    }
}

/// What would fit the limit instead: a row selection, a shorter past
/// window, or a larger limit.
fn what_would_fit(d: &Dims, opts: &Checked) -> String {
    let mut ways = Vec::new();
    if opts.method.is_lpv() && opts.form == Form::Primal {
        let kernel = [dense(d, opts, &Rates::DEV_2C), low_rank(d, opts, &Rates::DEV_2C)]
            .into_iter()
            .filter(|c| c.bytes <= opts.memory_limit)
            .min_by(|a, b| a.seconds.total_cmp(&b.seconds));
        if let Some(k) = kernel {
            ways.push(format!("the kernel form (`form = kernel`: {})", k.describe()));
        }
    }
    if opts.method.is_lpv() {
        let rows = opts.memory_limit.saturating_sub(d.common_bytes(opts.future)) / lpv::selected_bytes(d.nt, 1).max(1);
        if rows > 0 {
            ways.push(format!("row selection of at most {} kernel rows (`selection = {}`)", rows.min(d.nt as u64), rows.min(d.nt as u64)));
        }
        let fits = |p: usize| {
            let o = Checked { past: p, future: opts.future.min(p), ..opts.clone() };
            // The order must still fit the f·l rows of Γ·K·Z0.
            if let Order::Fixed(n) = o.order {
                if n > o.future * d.l {
                    return false;
                }
            }
            let dd = Dims { nt: (d.samples + 1).saturating_sub(p + o.future).max(1), ..*d };
            lpv_routes(&o).into_iter().any(|route| lpv_estimate(route, &dd, &o, &Rates::DEV_2C).bytes <= opts.memory_limit)
        };
        if let Some(p) = (1..opts.past).rev().find(|&p| fits(p)) {
            ways.push(format!("a past window of p = {p} (`past = {p}`)"));
        }
    }
    ways.push("fewer samples".into());
    ways.push("a larger `memory_limit`".into());
    format!("would fit: {}", ways.join(", or "))
}
