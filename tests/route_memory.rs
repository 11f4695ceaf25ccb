//! The planner's peak-memory estimate against the measured peak of every
//! route. A counting global allocator records the heap's high-water mark
//! (every allocation of faer, rayon's workers and ours goes through it), so
//! the measured peak is this identification's, not the process's; the
//! tests of this binary take turns on a lock so that one's allocations do
//! not count in another's peak.
//!
//! Bound: within a factor 2 either way (the acceptance bound). The
//! estimates count the dominant matrices of each route (the Gram and its
//! eigenvectors, the dense kernels, the Cholesky factor) plus the data
//! copies and Γ·K·Z0 that every route holds.

use lpvsid::cases::Verdult;
use lpvsid::identify::{identify, plan, Form, LowRank, Order, Selection};
use lpvsid::identify::{LpvParams, LtiParams, Params};
use lpvsid::solve::Regularisation;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

struct Counting;

static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size > layout.size() {
                let now = CURRENT.fetch_add(new_size - layout.size(), Ordering::Relaxed) + new_size - layout.size();
                PEAK.fetch_max(now, Ordering::Relaxed);
            } else {
                CURRENT.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
            }
        }
        p
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

static TURN: Mutex<()> = Mutex::new(());

/// Identifies with `opts` on Verdult data of `n` samples and returns
/// (estimated bytes, measured peak growth in bytes, route name).
fn measure(n: usize, opts: &Params) -> (u64, f64, &'static str) {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    // Warm up: the first decompositions of a process allocate per-thread
    // GEMM packing buffers once (~1 GiB of allocation on this machine,
    // measured, most of it never touched); they are not the route's. Every
    // worker of the pool warms up, not only those one identification
    // happens to use: under load, work is stolen by a worker whose buffers
    // are not there yet (this test once measured 1 GiB that way).
    let warm = Verdult::builtin().generate(800, Some(40.0), 1).unwrap().train;
    let warm_opts = opts.clone().memory_limit(u64::MAX);
    identify(&warm, &warm_opts).ok();
    rayon::broadcast(|_| {
        identify(&warm, &warm_opts).ok();
    });
    let exp = Verdult::builtin().generate(n, Some(40.0), 2).unwrap();
    let p = plan(&exp.train, opts).unwrap();
    let before = CURRENT.load(Ordering::SeqCst);
    PEAK.store(before, Ordering::SeqCst);
    let id = identify(&exp.train, opts).unwrap();
    let peak = PEAK.load(Ordering::SeqCst);
    assert_eq!(id.projection.route(), Some(p.chosen.route.name()));
    (p.chosen.bytes, (peak - before) as f64, p.chosen.route.name())
}

fn check(n: usize, opts: impl Into<Params>, route: &str) {
    let (est, used, name) = measure(n, &opts.into());
    assert_eq!(name, route);
    let ratio = used / est as f64;
    eprintln!("{route}, N = {n}: estimate {:.1} MiB, measured {:.1} MiB (ratio {ratio:.2})", est as f64 / 1048576.0, used / 1048576.0);
    assert!((0.5..=2.0).contains(&ratio), "{route}: estimate {est} bytes, measured {used} bytes");
}

fn base() -> LpvParams {
    LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV)
}

#[test]
fn primal_route_estimate_within_2x() {
    check(40_000, base().form(Form::Primal), "primal");
}

#[test]
fn primal_route_estimate_within_2x_pbsid() {
    // PBSID with p = f = 2: two regressions, windows 2 and 3 (q = 422).
    let opts = LpvParams::pbsid(2, 2).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV).form(Form::Primal);
    check(40_000, opts, "primal");
}

#[test]
fn dense_kernel_estimate_within_2x() {
    check(2_000, base().form(Form::Kernel).low_rank(LowRank::Off), "dense kernel");
}

#[test]
fn low_rank_kernel_estimate_within_2x() {
    check(12_000, base().form(Form::Kernel).low_rank(LowRank::Always), "low-rank kernel");
}

#[test]
fn selected_rows_estimate_within_2x() {
    check(6_000, base().form(Form::Kernel).selection(Selection::Count(300)), "selected rows");
}

#[test]
fn least_squares_estimate_within_2x() {
    let opts = LtiParams::opt(10, 10).order(Order::Fixed(4));
    check(40_000, opts, "least squares");
}
