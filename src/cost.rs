//! What work costs: the sustained rates the planners price routes and
//! refinement steps at, and the default memory limit they refuse above.
//! Its own module so that identification (which runs the refinement as a
//! stage) and the refinement (which prices its steps) share them without
//! depending on each other. Re-exported as `identify::Rates` and
//! `identify::DEFAULT_MEMORY_LIMIT`.

/// Default memory limit for one identification: 8 GiB.
pub const DEFAULT_MEMORY_LIMIT: u64 = 8 << 30;

/// Sustained rates of the kinds of work the routes do, in flop/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    /// Large f64 GEMM (faer, all cores).
    pub gemm: f64,
    /// Kernel entries and regressor entries: short scalar dot products and
    /// running products.
    pub entry: f64,
    /// Kernel entries one kernel row at a time (the low-rank factor's
    /// pivots), counted as `entry` counts them.
    pub row_entry: f64,
    /// Entries of the primal regressor, filled column by column (the
    /// signals and their Kronecker products with the scheduling), counted
    /// as the planner counts them: (w + 2) per entry.
    pub fill: f64,
    /// The same of a reduced regressor ([`crate::kernel::Reduction`]: its
    /// exactly dependent rows dropped), which runs its scheduling products
    /// once for all its rows, counted the same way.
    pub fill_reduced: f64,
    /// Dense symmetric eigendecomposition with eigenvectors, and SVD, at
    /// 600 rows.
    pub eig: f64,
    /// The same at 1000 rows, the rate larger eigendecompositions are
    /// priced from (faer's reductions run more of their work in matrix
    /// products as they grow).
    pub eig_large: f64,
    /// The same below 512 rows, where it runs on one thread and its
    /// rate is lower (the low-rank route's M × M solve).
    pub eig_small: f64,
    /// Householder tridiagonalisation (GCV without eigenvectors).
    pub tridiag: f64,
    /// The tridiagonalisation's matrix-vector products while the trailing
    /// matrix is larger than the last-level cache, which they then stream
    /// from main memory for every column: 2j² flops for a trailing matrix of
    /// j rows while 8j² bytes exceed the cache.
    pub tridiag_stream: f64,
    /// Tikhonov + GCV by the tridiagonal route below 512 rows, where the
    /// reduction runs on one thread and the search's ~160 evaluations of
    /// O(n) each are a visible share: the whole solve, counted as 4/3·n³.
    pub tridiag_small: f64,
    /// Vector updates whose operands sit in the cache (y += a·x over
    /// 2²⁰ entries).
    pub axpy: f64,
    /// The low-rank kernel factor's column updates where the factor
    /// outgrows the last-level cache: every update streams the
    /// earlier columns from main memory, 2 flops per entry read.
    pub stream: f64,
    /// Seconds per sample of the work every route shares (loading the data
    /// into kernel layout, the SVD of Γ·K·Z0 and the realisation), up to
    /// `knee` samples: records held whole.
    pub per_sample: f64,
    /// The same per sample past `knee` (on dev-2c-zen lower: long records
    /// run these stages by blocks).
    pub per_sample_long: f64,
    /// Samples where `per_sample_long` takes over.
    pub knee: f64,
    /// Seconds every identification costs whatever its size (thread-pool
    /// wake-ups, the small decompositions of the realisation).
    pub fixed: f64,
}

impl Rates {
    /// Seconds of the work every route shares at `samples` samples:
    /// `fixed`, then `per_sample` a sample up to `knee` and
    /// `per_sample_long` a sample past it.
    pub fn shared_seconds(&self, samples: usize) -> f64 {
        let n = samples as f64;
        self.fixed + self.per_sample * n.min(self.knee) + self.per_sample_long * (n - self.knee).max(0.0)
    }

    /// Measured on the 2-core development machine (BENCHMARKS.md, "Route
    /// planner"); `tridiag_small` and `fill` were not measured apart there
    /// and are `tridiag` and `entry`, nor were `fill_reduced` (`fill`),
    /// `eig_small` (`eig`),
    /// `eig_large` (`eig` by the √(n/600) growth the planner assumed then:
    /// 2.6·10¹⁰) and `tridiag_stream` (`tridiag`);
    /// `stream` is its successor's (dev-2c-zen, 2.7–3.7 Gflop/s) and
    /// `row_entry` half its `entry`, as on dev-2c-zen: both came later; nor
    /// was the shared work per sample of long records apart from short
    /// ones (`per_sample_long` is `per_sample`).
    pub const DEV_2C: Rates = Rates {
        gemm: 5.0e10,
        entry: 3.0e9,
        row_entry: 1.5e9,
        fill: 3.0e9,
        fill_reduced: 3.0e9,
        eig: 2.0e10,
        eig_large: 2.6e10,
        eig_small: 2.0e10,
        tridiag: 1.0e10,
        tridiag_stream: 1.0e10,
        tridiag_small: 1.0e10,
        axpy: 6.0e9,
        stream: 2.5e9,
        per_sample: 2.0e-6,
        per_sample_long: 2.0e-6,
        knee: 16_000.0,
        fixed: 0.025,
    };
}

/// Whether a matrix of `bytes` streams from main memory when it is read
/// whole once per step: when it is larger than the last-level cache. The
/// cache's size is the system's (Linux:
/// `/sys/devices/system/cpu/cpu0/cache/index3/size`), else 32 MiB.
pub fn factor_streams(bytes: u64) -> bool {
    bytes > last_level_cache()
}

/// The flops of an n-row Householder tridiagonalisation that stream the
/// trailing matrix from main memory: its matrix-vector products (2j² for a
/// trailing matrix of j rows, half the 4/3·n³) while 8j² bytes exceed the
/// last-level cache, 2/3·(n³ − c³) with c = √(cache / 8).
pub fn tridiag_streamed_flops(n: f64) -> f64 {
    let c = (last_level_cache() as f64 / 8.0).sqrt();
    if n > c {
        2.0 / 3.0 * (n * n * n - c * c * c)
    } else {
        0.0
    }
}

fn last_level_cache() -> u64 {
    static SIZE: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *SIZE.get_or_init(|| {
        let read = || -> Option<u64> {
            let text = std::fs::read_to_string("/sys/devices/system/cpu/cpu0/cache/index3/size").ok()?;
            let t = text.trim();
            let (digits, unit) = t.split_at(t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len()));
            let n: u64 = digits.parse().ok()?;
            Some(match unit {
                "K" => n << 10,
                "M" => n << 20,
                "G" => n << 30,
                _ => n,
            })
        };
        read().filter(|&b| b > 0).unwrap_or(32 << 20)
    })
}
