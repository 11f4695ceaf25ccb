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
//! | low-rank kernel | M·Ñ kernel entries, Ñ·M² for the factor, M ≤ min(q, Ñ) | Ñ·M + 3M² |
//!
//! with q the regressor rows of the widest regression (Table 4.2's curse of
//! dimensionality: (r+l)·Σ_j m^j), or its independent rows where the
//! search for exactly dependent rows found fewer (they bound the kernel's
//! rank M as well). The primal route wins while q ≪ Ñ; the
//! kernel routes win when q exceeds Ñ (long windows, many scheduling
//! signals). Row selection (§4.7) is approximate and only taken when asked
//! for. The time of each route is its flop count over a rate per kind of
//! work, measured on the 2-core development machine ([`Rates::DEV_2C`];
//! BENCHMARKS.md records how well the estimates do).

use super::params::{Order, Route, Windows};
pub use crate::cost::Rates;
use crate::data::Dataset;
use crate::error::{human_bytes, human_seconds, Error, Result};
use crate::solve::{Level, Penalty, Regularisation};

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
    /// An estimate of the stored least squares of the LTI or periodic
    /// methods: `flops` at the eigendecomposition rate over the work every
    /// route pays (not yet held to the memory limit).
    pub(crate) fn least_squares(route: Route, d: &Dims, rates: &Rates, bytes: u64, flops: f64, detail: String) -> Self {
        let seconds = rates.shared_seconds(d.samples) + flops / rates.eig;
        RouteEstimate { route, bytes, flops, seconds, fits: false, detail }
    }

    /// "primal (q = 422 rows): about 0.05 s, 12.0 MiB".
    pub fn describe(&self) -> String {
        format!("{} ({}): about {}, {}", self.route.name(), self.detail, human_seconds(self.seconds), human_bytes(self.bytes))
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
pub(crate) struct Dims {
    /// Inputs.
    pub r: usize,
    /// Outputs.
    pub l: usize,
    /// Scheduling signals (1 without scheduling).
    pub m: usize,
    /// Samples N.
    pub samples: usize,
    /// Regression columns Ñ = N − p − f + 1.
    pub nt: usize,
    /// The order realised (the given one, or its bound f·l).
    pub order: usize,
}

impl Dims {
    /// Bytes every route holds at its peak besides its own matrices: the
    /// working data and their kernel layout (2 copies of N·(r+l+m)), and the
    /// larger of Γ·K·Z0 with its SVD (3 × f·l·Ñ: the matrix, its packed copy
    /// and V) and the realisation's regressor kron(µ, [x; u; ê]) with its
    /// target and the least squares' right-hand side (1.5 × (n+r+l)·m·Ñ).
    ///
    /// Above `linalg::BLOCKED_ABOVE` columns the SVD and both regressions go
    /// by blocks: no V and no regressor is held, only Γ·K·Z0 packed (with,
    /// while it is packed, the f·l × Ñ matrix of a kernel route, its columns
    /// padded to 8 values as faer stores them), then the states and the
    /// innovations (padded alike). `packed`: the route hands Γ·K·Z0 over
    /// packed (the primal one).
    pub(crate) fn common_bytes(&self, f: usize) -> u64 {
        let (data, after) = self.common_parts(f, false);
        data + after
    }

    /// [`Self::common_bytes`] in two parts, for a route that hands Γ·K·Z0
    /// over packed or not: the working data, held
    /// throughout, and what the projection and the realisation hold after
    /// the route's own matrices.
    pub(crate) fn common_parts(&self, f: usize, packed: bool) -> (u64, u64) {
        let data = 8 * (2 * self.samples * (self.r + self.l + self.m)) as u64;
        let fl = f * self.l;
        if self.nt <= crate::linalg::BLOCKED_ABOVE {
            let projection = 3 * fl * self.nt;
            let realisation = 3 * (self.order + self.r + self.l) * self.m * self.nt / 2;
            return (data, 8 * projection.max(realisation) as u64);
        }
        let pad = |x: usize| x.div_ceil(8) * 8;
        let unpacked = if packed { 0 } else { pad(fl) };
        (data, 8 * ((fl + unpacked.max(pad(self.order) + pad(self.l))) * self.nt) as u64)
    }

    /// Flops of one kernel entry of window w: per lag the dots of u, y and
    /// µ and the running product, plus the feed-through term.
    pub(crate) fn entry_flops(&self, w: usize) -> f64 {
        (w * (2 * (self.r + self.l + self.m) + 5) + 2 * (self.r + self.m)) as f64
    }
}

impl Dims {
    /// The sizes of the working data `work` under windows `w`.
    pub(crate) fn new(work: &Dataset, w: &Windows) -> Self {
        Dims {
            r: work.inputs(),
            l: work.outputs(),
            m: work.scheduling().max(1),
            samples: work.samples(),
            nt: work.window_columns(w.past, w.future).iter().map(|r| r.len()).sum::<usize>().max(1),
            order: match w.order {
                Order::Fixed(n) => n,
                Order::LargestGap => w.future * work.outputs(),
            },
        }
    }
}

impl Plan {
    /// The plan among a family's route estimates (see the module
    /// documentation): the fastest that fits `limit`, the stored LTI least
    /// squares whenever it fits. Refuses, before any work, a problem whose
    /// cheapest exact route is over the limit, naming the route, its
    /// estimate and what would fit (the family's `ways`, then fewer samples
    /// or a larger limit).
    pub(crate) fn choose(
        mut candidates: Vec<RouteEstimate>,
        limit: u64,
        parameters: Option<usize>,
        equations: usize,
        ways: impl FnOnce() -> Vec<String>,
    ) -> Result<Plan> {
        for c in &mut candidates {
            c.fits = c.bytes <= limit;
        }
        candidates.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        // The LTI least squares works on the regressor itself, not its Gram
        // (the condition number is not squared): taken whenever it fits, the
        // streamed Gram only for records too long to store.
        let preferred = candidates.iter().find(|c| c.fits && c.route == Route::LeastSquares);
        match preferred.or_else(|| candidates.iter().find(|c| c.fits)) {
            Some(chosen) => Ok(Plan { chosen: chosen.clone(), candidates, limit, parameters, equations }),
            None => {
                let cheapest = candidates.iter().min_by_key(|c| c.bytes).expect("every method has a route").clone();
                let mut ways = ways();
                ways.push("fewer samples".into());
                ways.push("a larger `memory_limit`".into());
                Err(Error::TooBig {
                    what: format!(
                        "the cheapest exact route, {} ({}, about {})",
                        cheapest.route.name(),
                        cheapest.detail,
                        human_seconds(cheapest.seconds)
                    ),
                    bytes: cheapest.bytes,
                    limit,
                    hint: format!("would fit: {}", ways.join(", or ")),
                })
            }
        }
    }
}

/// The cost of one regularised solve of size n: its flops (what the
/// floor counts at the GEMM rate) and its seconds at `rates`.
pub(crate) fn solve_cost(n: f64, reg: &Regularisation, rates: &Rates) -> (f64, f64) {
    match reg {
        Regularisation { penalty: Penalty::Tikhonov, level: Level::Fixed(_) } => {
            let flops = n * n * n / 3.0;
            (flops, flops / rates.gemm)
        }
        Regularisation { penalty: Penalty::Tikhonov, level: Level::Gcv } => {
            let flops = 4.0 / 3.0 * n * n * n;
            if n < crate::solve::DECOMPOSE_ALONE_BELOW as f64 {
                return (flops, flops / rates.tridiag_small);
            }
            // The matrix-vector half streams the trailing matrix once it
            // outgrows the cache.
            let streamed = crate::cost::tridiag_streamed_flops(n);
            (flops, (flops - streamed) / rates.tridiag + streamed / rates.tridiag_stream)
        }
        // Coordinate descent down the λ path: ~30 sweeps of 2n² per point (measured on §4.8.1: 10 to 60), per output.
        Regularisation { penalty: Penalty::Bpdn, .. } => {
            let flops = crate::solve::lasso::PATH_POINTS as f64 * 30.0 * 2.0 * n * n;
            (flops, flops / rates.axpy)
        }
        _ => eigen_cost(n, rates),
    }
}

/// A symmetric eigendecomposition with vectors of size n, counted as 9n³:
/// at the one-thread rate below [`crate::solve::DECOMPOSE_ALONE_BELOW`]
/// rows, where it runs on one thread; from there to 600 rows at the rate
/// of 600 (`Rates::eig`); between 600 and 1000 rows log-linearly between
/// that and the rate of 1000 (`Rates::eig_large`); above, at the rate of
/// 1000 rows times √(n/1000), at most 1.6 times it. faer's blocked
/// reductions do more of their work in matrix products as n grows: 82,
/// 122, 150 and 164 Gflop/s at 600, 1000, 1602 and 2000 rows on the 2-core
/// machine one day, 52–74, 60–78, 79–94 and 79–110 another (three rounds);
/// the growth from 600 to 1000 rows varied most between the days (×1.5
/// and ×1.05–1.17), so both ends are measured.
pub(crate) fn eigen_cost(n: f64, rates: &Rates) -> (f64, f64) {
    let flops = 9.0 * n * n * n;
    let rate = if n < crate::solve::DECOMPOSE_ALONE_BELOW as f64 {
        rates.eig_small
    } else if n <= EIG_RATE_ROWS {
        rates.eig
    } else if n < EIG_LARGE_RATE_ROWS {
        let t = (n / EIG_RATE_ROWS).ln() / (EIG_LARGE_RATE_ROWS / EIG_RATE_ROWS).ln();
        rates.eig * (rates.eig_large / rates.eig).powf(t)
    } else {
        rates.eig_large * (n / EIG_LARGE_RATE_ROWS).sqrt().min(1.6)
    };
    (flops, flops / rate)
}

/// The rows `Rates::eig` is measured at (`bench::measure_rates`).
pub(crate) const EIG_RATE_ROWS: f64 = 600.0;

/// The rows `Rates::eig_large` is measured at (`bench::measure_rates`).
pub(crate) const EIG_LARGE_RATE_ROWS: f64 = 1000.0;

/// What a family computes from the working data while planning, for its
/// route to reuse: the LPV methods' kernel layout of the data and, per
/// regression window, the exactly dependent rows of its primal regressor
/// (empty where not computed; the route then finds them itself).
#[derive(Clone, Default)]
pub(crate) struct Prepared {
    /// The data in kernel layout.
    pub(crate) kernel_data: Option<std::sync::Arc<crate::kernel::KernelData>>,
    /// Per regression window (from the first), its regressor's reduction.
    pub(crate) reductions: Vec<Option<crate::kernel::Reduction>>,
    /// The flops the search for those reductions took while binding (every
    /// route pays them).
    pub(crate) search_flops: f64,
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("kernel_data", &self.kernel_data.is_some())
            .field(
                "reduced_rows",
                &self.reductions.iter().map(|r| r.as_ref().map(crate::kernel::Reduction::regressors)).collect::<Vec<_>>(),
            )
            .finish()
    }
}
