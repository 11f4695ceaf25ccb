//! The `lpvsid bench` study: LPV-PBSIDopt with Tikhonov + GCV on Verdult's
//! benchmark (§4.8.1, m = 4, r = 2, l = 3) over sample counts, routes
//! (the planner's choice, primal, dense, low-rank, selected rows) and
//! backends. Each row records the time of the identification, its peak
//! memory, the planner's estimates of both and its flop count, and the
//! floor that flop count sets at this machine's measured GEMM rate. It uses
//! the library as any user would; BENCHMARKS.md records its output.

use crate::cases::Verdult;
use crate::error::Result;
use crate::identify::{plan, Form, LowRank, LpvParams, Order, ParamGuard, Selection};
use crate::kernel::KernelBackend;
use crate::score::vaf;
use crate::solve::Regularisation;
use std::time::Instant;

/// One measured configuration.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchRow {
    /// Samples N.
    pub samples: usize,
    /// Past = future window.
    pub past: usize,
    /// The route taken (the planner's name).
    pub route: String,
    /// Backend name.
    pub backend: String,
    /// Wall-clock seconds of the identification (projection + realisation).
    pub seconds: f64,
    /// The planner's estimate of the seconds, at its built-in rates
    /// ([`crate::identify::Rates::DEV_2C`]).
    pub estimated_seconds: f64,
    /// The same estimate at this machine's rates, where they were measured
    /// and installed ([`measure_rates`], [`set_machine_rates`]).
    pub estimated_seconds_here: Option<f64>,
    /// The planner's flop count of the route.
    pub flops: f64,
    /// The identification's peak memory (bytes): the most heap bytes it
    /// held at once, where an [`AllocationMeter`] is installed (the
    /// `lpvsid` binary installs one); otherwise the growth of the
    /// process's peak resident memory, which reads low where the allocator
    /// reuses memory an earlier row freed (`None` where /proc is not
    /// available).
    pub peak_bytes: Option<u64>,
    /// The planner's estimate of the peak bytes.
    pub estimated_bytes: u64,
    /// Rank of the low-rank factor or rows kept, if that route ran.
    pub rank: Option<usize>,
    /// Validation VAF per output.
    pub vaf: Vec<f64>,
    /// Seconds from each stage the identification announced to the next
    /// (the first from the start: binding, the data checks and the plan),
    /// in order.
    pub stages: Vec<(String, f64)>,
}

/// The route of a bench run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Route {
    /// The planner's choice (the default flags).
    Auto,
    /// The streamed primal form.
    Primal,
    /// The dense Ñ×Ñ kernel (tridiagonal GCV).
    Dense,
    /// G = L Lᵀ to rounding level, the O(Ñ·M²) spectral solve and Γ·K·Z0
    /// from the pivot rows.
    LowRank,
    /// Row selection (§4.7) to 1e-10: approximate.
    Selected,
}

impl Route {
    /// The name `--routes` takes.
    pub fn name(self) -> &'static str {
        match self {
            Route::Auto => "auto",
            Route::Primal => "primal",
            Route::Dense => "dense",
            Route::LowRank => "low-rank",
            Route::Selected => "selected",
        }
    }
}

impl std::str::FromStr for Route {
    type Err = crate::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Route::Auto),
            "primal" => Ok(Route::Primal),
            "dense" => Ok(Route::Dense),
            "low-rank" => Ok(Route::LowRank),
            "selected" => Ok(Route::Selected),
            other => Err(crate::Error::param("routes", format!("'{other}': expected auto, primal, dense, low-rank or selected"))),
        }
    }
}

/// The options of a bench run: p = f = `past`, order 4, Tikhonov + GCV.
pub fn options(past: usize, route: Route) -> LpvParams {
    let base = LpvParams::opt(past, past).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV).memory_limit(16 << 30);
    match route {
        Route::Auto => base,
        Route::Primal => base.form(Form::Primal),
        Route::Dense => base.form(Form::Kernel).low_rank(LowRank::Off),
        Route::LowRank => base.form(Form::Kernel).low_rank(LowRank::Always),
        Route::Selected => base.form(Form::Kernel).selection(Selection::Tolerance(1e-10)),
    }
}

/// The bench's data: Verdult's system, `samples` samples, 40 dB, seed 1.
pub fn data(samples: usize) -> Result<crate::cases::Experiment> {
    Verdult::builtin().generate(samples, Some(40.0), 1)
}

/// The planner's estimate (seconds, bytes) of a bench configuration, without
/// running it.
pub fn estimate(exp: &crate::cases::Experiment, past: usize, route: Route) -> Result<(f64, u64)> {
    let p = plan(&exp.train, &options(past, route))?;
    Ok((p.chosen.seconds, p.chosen.bytes))
}

/// The flops the planner counts for one run of the §4.8.1 study
/// ([`montecarlo_seconds`]: N = 1000, p = f = 3, Tikhonov + GCV, the
/// primal route it takes): the study's floor is the GEMM rate over them.
pub fn study_run_flops() -> Result<f64> {
    use crate::study::Case;
    let case = Case::Verdult;
    let (samples, _) = case.default_experiment();
    let exp = data(samples)?;
    Ok(plan(&exp.train, &case.default_params())?.chosen.flops)
}

/// A heap-allocation counter a program installs (a counting global
/// allocator; a library cannot choose the process's allocator): `start`
/// begins counting from zero, `peak` returns the most bytes held at once
/// since then, above the level at `start`, and stops counting.
#[derive(Clone, Copy, Debug)]
pub struct AllocationMeter {
    /// Starts counting.
    pub start: fn(),
    /// The peak since `start`, in bytes; stops counting.
    pub peak: fn() -> u64,
}

static METER: std::sync::OnceLock<AllocationMeter> = std::sync::OnceLock::new();

static MACHINE_RATES: std::sync::OnceLock<crate::identify::Rates> = std::sync::OnceLock::new();

/// Installs this machine's rates ([`measure_rates`]), at which [`run`]
/// also prices each row (once per process; false where set already).
pub fn set_machine_rates(rates: crate::identify::Rates) -> bool {
    MACHINE_RATES.set(rates).is_ok()
}

/// Installs the meter [`run`] measures peak memory with (once per process;
/// false where one is installed already).
pub fn set_allocation_meter(meter: AllocationMeter) -> bool {
    METER.set(meter).is_ok()
}

fn status_kib(key: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse().ok()
}

/// One unmeasured identification (N = 1000, p = 3, primal route): the
/// process's one-off allocations (faer's per-thread packing buffers for
/// its matrix products, 64 MiB per thread on the development machine; the
/// thread pool) are then made before the first measured row, whose time
/// and peak are its own.
pub fn warm_up(backend: &dyn KernelBackend) -> Result<()> {
    run(&data(1000)?, 3, Route::Primal, backend)?;
    // Which thread runs which piece of a parallel product varies from run
    // to run (work stealing), and the decompositions of small matrices run
    // on the calling thread alone: a product on every thread of the pool
    // and on this one, each on its own thread, makes every thread's
    // packing buffer now rather than in a measured row.
    let product = || {
        let a = faer::Mat::<f64>::from_fn(256, 256, |i, j| ((i + 2 * j) % 7) as f64);
        let mut c = faer::Mat::<f64>::zeros(256, 256);
        faer::linalg::matmul::matmul(c.as_mut(), faer::Accum::Replace, a.as_ref(), a.as_ref(), 1.0, faer::Par::Seq);
        std::hint::black_box(&c);
    };
    rayon::broadcast(|_| product());
    product();
    Ok(())
}

/// Runs one configuration on data from [`data`].
pub fn run(exp: &crate::cases::Experiment, past: usize, route: Route, backend: &dyn KernelBackend) -> Result<BenchRow> {
    let samples = exp.train.samples();
    let opts = options(past, route).check()?;
    // Reset the peak-RSS counter (Linux: clear_refs 5) so VmHWM is this
    // run's, unless allocations are counted.
    let meter = METER.get();
    let reset = meter.is_none() && std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let before = status_kib("VmRSS:");
    if let Some(m) = meter {
        (m.start)();
    }
    let (mut seconds, mut stages, id, estimated_seconds_here) = timed(&opts, exp, backend)?;
    let counted = meter.map(|m| (m.peak)());
    let peak_bytes = match (counted, reset, before, status_kib("VmHWM:")) {
        (Some(bytes), ..) => Some(bytes),
        (None, true, Some(b), Some(h)) => Some(h.saturating_sub(b) * 1024),
        _ => None,
    };
    // A short row is timed twice more and keeps its fastest run (time and
    // stages; the peak is the first run's): one run of 10 ms varied by up
    // to 2× between two identical rows, measured, from the other work on
    // the machine.
    if seconds < SHORT_ROW_SECONDS {
        for _ in 0..2 {
            let (again, again_stages, ..) = timed(&opts, exp, backend)?;
            if again < seconds {
                (seconds, stages) = (again, again_stages);
            }
        }
    }
    let p = id.projection.plan();
    let y_hat = id.model.simulate(&exp.validation, None)?;
    let report = &id.projection.reports()[0];
    Ok(BenchRow {
        samples,
        past,
        route: p.chosen.route.name().into(),
        backend: backend.name(),
        seconds,
        estimated_seconds: p.chosen.seconds,
        estimated_seconds_here,
        flops: p.chosen.flops,
        peak_bytes,
        estimated_bytes: p.chosen.bytes,
        rank: report.low_rank.or(report.selected_rows),
        vaf: vaf(exp.validation.y(), y_hat.as_ref())?,
        stages,
    })
}

/// Rows whose identification takes less than this many seconds are timed
/// three times ([`run`]), the fastest kept.
pub const SHORT_ROW_SECONDS: f64 = 0.2;

/// [`timed`]'s result: seconds, stages, the identification, the estimate here.
type Timed = (f64, Vec<(String, f64)>, crate::identify::Identified, Option<f64>);

/// One timed identification: its seconds, its stages' seconds (each from
/// its announcement to the next; the first, "binding", from the start:
/// the data checks, the working data and the plan), the result, and the
/// planner's estimate at this machine's rates.
fn timed(opts: &crate::identify::LpvChecked, exp: &crate::cases::Experiment, backend: &dyn KernelBackend) -> Result<Timed> {
    let t0 = Instant::now();
    let marks = std::sync::Arc::new(std::sync::Mutex::new(vec![("binding".to_string(), t0)]));
    let seen = marks.clone();
    // Binding (the data checks, the working data, the plan) is part of
    // what an identification costs.
    let problem = opts.clone().bind(&exp.train)?;
    let estimated_seconds_here = MACHINE_RATES.get().and_then(|rates| problem.estimate_at(rates)).map(|e| e.seconds);
    let id = problem
        .with_backend(backend)
        .with_observer(move |stage| seen.lock().expect("the stage marks' lock").push((stage.to_string(), Instant::now())))
        .identify()?;
    let end = Instant::now();
    let seconds = end.duration_since(t0).as_secs_f64();
    let marks = marks.lock().expect("the stage marks' lock").clone();
    let stages = marks
        .iter()
        .enumerate()
        .map(|(i, (name, at))| (name.clone(), marks.get(i + 1).map_or(end, |next| next.1).duration_since(*at).as_secs_f64()))
        .collect();
    Ok((seconds, stages, id, estimated_seconds_here))
}

/// This machine's sustained f64 GEMM rate (flop/s): the best of three
/// 2000 × 2000 products with faer's global parallelism.
pub fn gemm_rate() -> f64 {
    let n = 2000;
    let a = faer::Mat::<f64>::from_fn(n, n, |i, j| ((i * 31 + j * 17) % 97) as f64 / 97.0);
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        let c = &a * &a;
        std::hint::black_box(&c);
        best = best.min(t.elapsed().as_secs_f64());
    }
    2.0 * (n as f64).powi(3) / best
}

/// Monte-Carlo throughput: seconds for `runs` identifications of the §4.8.1
/// study (N = 1000, p = f = 3, Tikhonov + GCV) with validation, on the
/// current thread pool.
pub fn montecarlo_seconds(runs: usize) -> Result<f64> {
    use crate::study::{run_study, Case};
    let case = Case::Verdult;
    let (samples, snr) = case.default_experiment();
    let ids: Vec<u64> = (0..runs as u64).collect();
    let t = Instant::now();
    run_study(case, 1, &ids, samples, snr, &case.default_params())?;
    Ok(t.elapsed().as_secs_f64())
}

/// This machine's rates of the kinds of work the planner prices
/// ([`Rates`](crate::identify::Rates)), each measured on a small instance of that work, so that
/// `lpvsid bench` can set the planner's estimates beside the measured times
/// of the machine it runs on ([`Rates::DEV_2C`](crate::identify::Rates::DEV_2C) are one machine's):
///
/// - `gemm`: given (the bench measures it first, [`gemm_rate`]);
/// - `tridiag`: faer's Householder tridiagonalisation of a 1000 × 1000
///   matrix, 4/3·n³ flops (the best of five);
/// - `tridiag_stream`: the same of a 2560 × 2560 matrix (52 MB), the
///   faster of two:
///   its streamed flops (the matrix-vector products while the trailing
///   matrix exceeds the last-level cache) over
///   what the in-cache rate leaves of its time;
/// - `tridiag_small`: the whole primal Tikhonov + GCV solve (reduction and
///   search, one thread) of the default rows' 422-row regressor over 550
///   columns of a 600-sample record, counted as 4/3·q³ flops (the best of
///   five);
/// - `eig`: the eigendecomposition with vectors of a 600 × 600 matrix,
///   9·n³ flops (the planner's count), the best of three;
/// - `eig_large`: the same of a 1000 × 1000 matrix (0.1–0.15 s each);
/// - `eig_small`: the same of a 242 × 242 matrix, as the solves run it
///   (one thread below 512 rows);
/// - `entry`: the CPU's dense kernel of §4.8.1 data (N = 1000, p = 3),
///   counted as the planner counts it (Ñ²/2 entries of
///   w·(2(r + l + m) + 5) + 2(r + m) flops);
/// - `row_entry`: 64 single rows of the same kernel, one at a time;
/// - `axpy`: y += a·x over 2²⁰ entries on one thread, 2 flops an entry;
/// - `stream`: the low-rank factor's column update with 8 earlier columns
///   of 2²¹ entries (128 MiB), 2 flops an entry read, on every thread as
///   the factor runs it;
/// - `fill`: the primal regressor of the default rows (p = 3) over 900
///   columns, (w + 2) flops an entry as the planner counts them;
/// - `fill_reduced`: the same columns of its reduced regressor (245 of
///   425 rows), the best of five;
/// - `fixed`, `per_sample`, `per_sample_long` and `knee`: what three
///   primal identifications (p = f = 2, N = 2000, 16 000 and 100 000, the
///   fastest of five, five and two runs: windows the default rows do not use) take in
///   the stages every route shares (binding and the data checks before the
///   route's own work, the SVD of Γ·K·Z0 and the realisation after it),
///   split into a part per identification and a part per sample below and
///   above the knee at 16 000 (each at least zero): a record held whole
///   costs more per sample than one run by blocks.
///
/// About 2.5 s on the 2-core machine (the two 2560-row reductions, 0.7 s
/// each, are most of it).
pub fn measure_rates(gemm: f64) -> Result<crate::identify::Rates> {
    use crate::kernel::{FeedThrough, KernelBackend, KernelData, KernelSpec};
    use faer::dyn_stack::{MemBuffer, MemStack};
    let best = |reps: usize, f: &mut dyn FnMut()| {
        let mut b = f64::INFINITY;
        for _ in 0..reps {
            let t = Instant::now();
            f();
            b = b.min(t.elapsed().as_secs_f64());
        }
        b
    };
    let spd = |n: usize| {
        let x = faer::Mat::<f64>::from_fn(n, n, |i, j| (((i * 7919 + j * 104_729) % 1009) as f64 / 1009.0) - 0.5);
        &x * x.transpose()
    };
    let par = faer::get_global_parallelism();
    // faer's Householder tridiagonalisation of n rows, the best of `reps`.
    let reduction = |n: usize, reps: usize| {
        let g = spd(n);
        best(reps, &mut || {
            let mut a = g.clone();
            let bs = faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n, n).max(1);
            let mut hh = faer::Mat::<f64>::zeros(bs, n - 1);
            let mut buf = MemBuffer::new(faer::linalg::evd::tridiag::tridiag_in_place_scratch::<f64>(n, par, Default::default()));
            faer::linalg::evd::tridiag::tridiag_in_place(a.as_mut(), hh.as_mut(), par, MemStack::new(&mut buf), Default::default());
            std::hint::black_box(&a);
        })
    };
    // Each rate is the best of several runs: one slow moment of the host in
    // a single calibration put a whole route's estimates 1.5× off (the
    // in-cache rate once measured at half its usual 40 Gflop/s).
    let n = 1000usize;
    let tridiag = 4.0 / 3.0 * (n as f64).powi(3) / reduction(n, 5);
    // Twice, at 2560 rows (52 MB, more than a cache holds): 0.7 s each here.
    let n = 2560usize;
    let seconds = reduction(n, 2);
    // Its streamed flops take what the in-cache rate leaves of the time (the
    // in-cache rate where the cache holds the whole matrix, or where noise
    // would make streaming the faster).
    let (all, streamed) = (4.0 / 3.0 * (n as f64).powi(3), crate::cost::tridiag_streamed_flops(n as f64));
    let left = seconds - (all - streamed) / tridiag;
    let tridiag_stream = if streamed > 0.0 && left > 0.0 { (streamed / left).min(tridiag) } else { tridiag };

    // faer's eigendecomposition with vectors of n rows, the best of three.
    let eigen_rate = |n: f64| {
        let g = spd(n as usize);
        let seconds = best(3, &mut || {
            std::hint::black_box(g.self_adjoint_eigen(faer::Side::Lower).ok());
        });
        9.0 * n.powi(3) / seconds
    };
    let eig = eigen_rate(crate::identify::EIG_RATE_ROWS);
    let eig_large = eigen_rate(crate::identify::EIG_LARGE_RATE_ROWS);
    let (n, g) = (242usize, spd(242));
    let seconds = best(3, &mut || {
        std::hint::black_box(crate::solve::symmetric_eigen(g.as_ref(), "calibration").ok());
    });
    let eig_small = 9.0 * (n as f64).powi(3) / seconds;
    let exp = data(1000)?;
    let kd = KernelData::new(&exp.train);
    let (w, nt) = (3usize, exp.train.samples() - 4);
    let spec = KernelSpec::varying(w, nt);
    let (r, l, m) = (exp.train.inputs(), exp.train.outputs(), exp.train.scheduling());
    let mut failed = None;
    let seconds = best(3, &mut || {
        if let Err(e) = crate::kernel::CpuBackend.gram(&kd, &spec, 0..nt, 0..nt) {
            failed = Some(e);
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let entry = (nt * nt) as f64 / 2.0 * (w * (2 * (r + l + m) + 5) + 2 * (r + m)) as f64 / seconds;
    // The same kernel one row at a time, as the low-rank factor asks for
    // its pivots: 64 rows.
    let seconds = best(3, &mut || {
        for j in 0..64 {
            if let Err(e) = crate::kernel::CpuBackend.gram_rows(&kd, &spec, &[j * 15], 0..nt) {
                failed = Some(e);
            }
        }
    });
    if let Some(e) = failed.take() {
        return Err(e);
    }
    let row_entry = (64 * nt) as f64 * (w * (2 * (r + l + m) + 5) + 2 * (r + m)) as f64 / seconds;
    // The primal regressor of the default rows (p = 3, B and K varying, C
    // and D constant, targets appended) over 900 columns.
    let spec = crate::kernel::PrimalSpec {
        window: w,
        const_u: false,
        const_y: false,
        c_factor: false,
        feedthrough: FeedThrough::Constant,
        targets: true,
    };
    let layout = crate::kernel::PrimalLayout::new(&kd, &spec, usize::MAX)?;
    let cols = 900;
    let mut failed = None;
    let seconds = best(3, &mut || match layout.block(&kd, 0..cols) {
        Ok(b) => {
            std::hint::black_box(&b);
        }
        Err(e) => failed = Some(e),
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let fill = (layout.rows() * cols * (w + 2)) as f64 / seconds;
    // The same columns of its reduction (the exactly dependent rows dropped,
    // as the primal route fills §4.8.1's), into one buffer.
    let fill_reduced = match crate::kernel::Reduction::find(&kd, &layout)? {
        Some(red) => {
            let mut out = faer::Mat::<f64>::zeros(red.rows(), cols);
            let seconds = best(5, &mut || {
                red.block_into(&kd, &layout, 0, out.as_mut());
                std::hint::black_box(&out);
            });
            (red.rows() * cols * (w + 2)) as f64 / seconds
        }
        None => fill,
    };
    let (x, mut y) = (vec![1.0f64; 1 << 20], vec![0.5f64; 1 << 20]);
    let seconds = best(5, &mut || {
        let a = std::hint::black_box(1.0001);
        y.iter_mut().zip(&x).for_each(|(y, x)| *y += a * x);
        std::hint::black_box(&y);
    });
    let axpy = 2.0 * (1 << 20) as f64 / seconds;
    // The low-rank factor's column update (`identify::update_column`) with 8
    // earlier columns of 2²¹ entries, 128 MiB: more than a cache holds.
    let (rows, cols) = (1usize << 21, 8usize);
    let earlier = vec![0.5f64; rows * cols];
    let weights = vec![1e-3f64; cols];
    let (mut column, mut diagonal) = (vec![1.0f64; rows], vec![2.0f64; rows]);
    let seconds = best(3, &mut || {
        crate::identify::update_column(&earlier, rows, &weights, 1.0, &mut column, &mut diagonal);
        std::hint::black_box((&column, &diagonal));
    });
    let stream = 2.0 * (rows * cols) as f64 / seconds;
    drop(earlier);
    // The whole primal Tikhonov + GCV solve (reduction and search) of the
    // default rows' regressor (p = 3, 422 rows, 242 of them independent)
    // over 550 columns of a 600-sample §4.8.1 record, a size no row uses,
    // as the primal route solves it: its exactly dependent rows dropped
    // first (`kernel::Reduction`), so the Gram has full rank 242.
    let small = data(600)?;
    let kd_small = KernelData::new(&small.train);
    let layout_small = crate::kernel::PrimalLayout::new(&kd_small, &spec, usize::MAX)?;
    let (g, q) = match crate::kernel::Reduction::find(&kd_small, &layout_small)? {
        Some(red) => (red.gram_cpu(&kd_small, &layout_small, 0..550)?, red.regressors()),
        None => (crate::kernel::primal_gram_cpu(&kd_small, &layout_small, 0..550)?, layout_small.regressors),
    };
    let energy: f64 = (0..l).map(|i| g[(q + i, q + i)]).sum();
    let mut failed = None;
    let seconds = best(5, &mut || {
        let (gq, c) = (g.as_ref().submatrix(0, 0, q, q), g.as_ref().submatrix(q, 0, l, q));
        if let Err(e) = crate::solve::solve_gram_with(gq, c, energy, 550, &crate::solve::Regularisation::TIKHONOV_GCV, true) {
            failed = Some(e);
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let tridiag_small = 4.0 / 3.0 * (q as f64).powi(3) / seconds;
    let mut rates = crate::identify::Rates {
        gemm,
        entry,
        row_entry,
        fill,
        fill_reduced,
        eig,
        eig_large,
        eig_small,
        tridiag,
        tridiag_stream,
        tridiag_small,
        axpy,
        stream,
        per_sample: 0.0,
        per_sample_long: 0.0,
        knee: 0.0,
        fixed: 0.0,
    };
    // The rest, from two identifications the bench rows do not repeat.
    let mut left = Vec::new();
    // What the rates above do not price is what every route shares: the
    // stages before the route's own (binding, the data checks) and after
    // it (the SVD of Γ·K·Z0, the realisation), timed as the stages say.
    let shared = ["binding", "checked the scheduling", "SVD of Γ·K·Z0", "realising the model"];
    for samples in [2000usize, 16_000, 100_000] {
        let exp = data(samples)?;
        let opts = options(2, Route::Primal).check()?;
        let mut fastest = f64::INFINITY;
        // The per-identification part is the small difference of the two
        // short ones: each their fastest of five (a few ms each), which a
        // slow moment set to 0 as the faster of two.
        for _ in 0..if samples < 100_000 { 5 } else { 2 } {
            let (_, stages, ..) = timed(&opts, &exp, &crate::kernel::CpuBackend)?;
            let t: f64 = stages.iter().filter(|(name, _)| shared.contains(&name.as_str())).map(|(_, s)| s).sum();
            fastest = fastest.min(t);
        }
        left.push((samples as f64, fastest));
    }
    let slope = |a: (f64, f64), b: (f64, f64)| ((b.1 - a.1) / (b.0 - a.0)).max(0.0);
    let per_sample = slope(left[0], left[1]);
    rates.per_sample = per_sample;
    rates.per_sample_long = slope(left[1], left[2]);
    rates.knee = left[1].0;
    rates.fixed = (left[0].1 - per_sample * left[0].0).max(0.0);
    Ok(rates)
}
