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
    /// Entries of the primal regressor, filled column by column (the
    /// signals and their Kronecker products with the scheduling), counted
    /// as the planner counts them: (w + 2) per entry.
    pub fill: f64,
    /// Dense symmetric eigendecomposition with eigenvectors, and SVD.
    pub eig: f64,
    /// Householder tridiagonalisation (GCV without eigenvectors).
    pub tridiag: f64,
    /// Tikhonov + GCV by the tridiagonal route below 512 rows, where the
    /// reduction runs on one thread and the search's ~160 evaluations of
    /// O(n) each are a visible share: the whole solve, counted as 4/3·n³.
    pub tridiag_small: f64,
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
    /// planner"); `tridiag_small` and `fill` were not measured apart there
    /// and are `tridiag` and `entry`.
    pub const DEV_2C: Rates = Rates {
        gemm: 5.0e10,
        entry: 3.0e9,
        fill: 3.0e9,
        eig: 2.0e10,
        tridiag: 1.0e10,
        tridiag_small: 1.0e10,
        axpy: 6.0e9,
        per_sample: 2.0e-6,
        fixed: 0.025,
    };
}
