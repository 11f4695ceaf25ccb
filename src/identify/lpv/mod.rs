//! LPV-PBSIDopt and LPV-PBSID for arbitrary scheduling (thesis chapter 4,
//! appendix C), in kernel form (Theorems 4.1, 4.2; eq. C.1–C.5) and primal
//! form (explicit Kronecker regressors, Definitions 4.4–4.5, eq. 4.7c).
//!
//! Both forms produce the same Γ·K·Z0 (f·l × Ñ); the primal form is the
//! independent oracle of the kernel algebra on small problems.

pub(super) mod estimate;
mod family;
mod select;
pub(crate) use select::update_column;

use super::params::{LpvChecked, Route, Selection, Stage};
use super::plan::Prepared;
use super::projection::Projection;
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{primal_rows, FeedThrough, KernelBackend, KernelData, KernelSpec, PrimalLayout, PrimalSpec, Reduction, Segmented};
use crate::model::{Dependence, Structure};
use crate::solve::{solve_dual, solve_dual_low_rank, solve_primal, Solution, SolveReport};
use faer::Mat;
use rayon::prelude::*;
use select::select_rows;

/// The structure as the kernels see it (eq. C.1–C.4): the one
/// [`Structure`] and whether D is estimated, with the kernel flags derived
/// from them.
#[derive(Clone, Copy, Debug)]
pub(super) struct Parts {
    structure: Structure,
    with_d: bool,
}

impl Parts {
    pub(crate) fn new(opts: &LpvChecked) -> Self {
        Parts { structure: opts.resolved_structure(), with_d: opts.windows.feedthrough }
    }

    /// The u part drops the factor at its own time: in predictor form the
    /// u-part matrix is B̃ = B − K D, constant only when B is and K D is (K
    /// constant or no D).
    fn const_u(&self) -> bool {
        !self.structure.b.varies() && (!self.structure.k.varies() || !self.with_d)
    }

    /// The y part drops it: K constant.
    fn const_y(&self) -> bool {
        !self.structure.k.varies()
    }

    /// Parameter-varying output equation: a factor µ_{k+w}.
    fn c_factor(&self) -> bool {
        self.structure.c.varies()
    }

    /// The feed-through term.
    fn feedthrough(&self) -> FeedThrough {
        match (self.with_d, self.structure.d) {
            (false, _) => FeedThrough::None,
            (true, Dependence::Constant) => FeedThrough::Constant,
            (true, Dependence::Varying) => FeedThrough::Varying,
        }
    }

    /// The regression kernel of window w (Z_iᵀZ_i + Q_iᵀQ_i, eq. C.2–C.4).
    fn regression(&self, w: usize, size: usize) -> KernelSpec {
        KernelSpec {
            window: w,
            col_shift: 0,
            const_u: self.const_u(),
            const_y: self.const_y(),
            c_factor: self.c_factor(),
            feedthrough: self.feedthrough(),
            size,
        }
    }

    /// The state kernel Z0ᵀZ0 of window p: the regressor of x_{k+p}, without
    /// the output equation's factor or feed-through.
    fn state(&self, p: usize, size: usize) -> KernelSpec {
        KernelSpec {
            window: p,
            col_shift: 0,
            const_u: self.const_u(),
            const_y: self.const_y(),
            c_factor: false,
            feedthrough: FeedThrough::None,
            size,
        }
    }

    /// Σ_{j=i}^{p-1} H_{i,j} of Lemma 4.2 / eq. C.1, written as a window
    /// p − i kernel with column shift i (substitute j' = j − i).
    fn shifted(&self, p: usize, i: usize, size: usize) -> KernelSpec {
        KernelSpec {
            window: p - i,
            col_shift: i,
            const_u: self.const_u(),
            const_y: self.const_y(),
            c_factor: false,
            feedthrough: FeedThrough::None,
            size,
        }
    }

    /// The primal regressor of window w (with the output equation's factor
    /// and the feed-through rows, and the targets y_{k+w}: a regression), or
    /// the state regressor of window p (without them).
    pub(super) fn primal(&self, w: usize, regression: bool) -> PrimalSpec {
        PrimalSpec {
            window: w,
            const_u: self.const_u(),
            const_y: self.const_y(),
            c_factor: regression && self.c_factor(),
            feedthrough: if regression { self.feedthrough() } else { FeedThrough::None },
            targets: regression,
        }
    }
}

/// The windows of the regressions: p (PBSIDopt) or p, …, p + f − 1 (PBSID).
pub(super) fn windows(opts: &LpvChecked) -> std::ops::Range<usize> {
    opts.windows.regressions(opts.variant)
}

/// The most primal regressor rows whose dependencies planning looks for:
/// above it the row table alone is large, and the q × q Gram would not fit
/// any machine this runs on (2^16 rows: 32 GiB).
const MOST_PREPARED_ROWS: usize = 1 << 16;

/// The LPV methods' [`Prepared`]: the data in kernel layout and each
/// regression's [`Reduction`], where the primal route is allowed, with a
/// penalty that allows it ([`reduces_rows`]), on scheduled data whose
/// regressors have at most [`MOST_PREPARED_ROWS`] rows.
pub(super) fn prepare(opts: &LpvChecked, data: &Dataset) -> Result<Prepared> {
    // The primal route drops the rows the search finds; the low-rank
    // kernel's rank is bounded by their count, which its plan and its
    // factor's reservation use.
    let routes = estimate::routes(opts);
    let uses = routes.contains(&Route::Primal) || routes.contains(&Route::LowRankKernel);
    if data.scheduling() == 0 || !uses || !reduces_rows(opts) {
        return Ok(Prepared::default());
    }
    let parts = Parts::new(opts);
    let (r, l, m) = (data.inputs(), data.outputs(), data.scheduling());
    if windows(opts).any(|w| primal_rows(r, l, m, &parts.primal(w, true)).is_none_or(|q| q > MOST_PREPARED_ROWS)) {
        return Ok(Prepared::default());
    }
    let kd = KernelData::new(data);
    let layouts = windows(opts).map(|w| PrimalLayout::new(&kd, &parts.primal(w, true), usize::MAX)).collect::<Result<Vec<_>>>()?;
    // The search is skipped where even its bound (no dependency found at
    // any step) would cost more than half the cheapest route as planned
    // without it: long windows of independent scheduling (bilinear p = 14:
    // 10 Gflop against a 0.15 s dense kernel) gain nothing from it.
    let columns = data.samples();
    let bound: f64 = layouts.iter().map(|layout| Reduction::search_bound(m, layout, columns)).sum();
    let dims = super::plan::Dims::new(data, &opts.windows);
    let rates = super::plan::Rates::DEV_2C;
    let cheapest = estimate::routes(opts)
        .into_iter()
        .map(|route| estimate::estimate(route, &dims, opts, &rates, &estimate::Independent::default()).seconds)
        .fold(f64::INFINITY, f64::min);
    if bound / rates.axpy > 0.5 * cheapest {
        return Ok(Prepared::default());
    }
    let found = layouts.iter().map(|layout| Reduction::find_counted(&kd, layout)).collect::<Result<Vec<_>>>()?;
    let search_flops = found.iter().map(|(_, f)| f).sum();
    let reductions = found.into_iter().map(|(r, _)| r).collect();
    Ok(Prepared { kernel_data: Some(std::sync::Arc::new(kd)), reductions, search_flops })
}

pub(super) fn project(
    data: &Dataset,
    opts: &LpvChecked,
    prepared: &Prepared,
    backend: &dyn KernelBackend,
    route: Route,
    stage: Stage<'_>,
) -> Result<Projection> {
    let (p, f, l) = (opts.past(), opts.future(), data.outputs());
    if data.scheduling() > 0 {
        data.check_affine()?;
        data.check_scheduling_rank(0, data.samples() - 1)?;
    }
    let nt = data.check_windows(p, f, f * l + 1, "Γ·K·Z0 has f·l rows and needs more regression columns than that")?;
    stage("checked the scheduling");
    let parts = Parts::new(opts);
    let owned;
    let kd = match &prepared.kernel_data {
        Some(kd) => kd.as_ref(),
        None => {
            owned = KernelData::new(data);
            &owned
        }
    };
    let joined = Joined::of(data, p, f, backend);
    let gathered = joined.targets(data, p, f);
    let target = |i: usize| match &gathered {
        Some(t) => t[i].as_ref(),
        None => data.y().subcols(p + i, nt),
    };
    let job =
        Job { kd, parts: &parts, opts, nt, backend: joined.backend(backend), starts: joined.starts(), reductions: &prepared.reductions };
    let (gkz, reports) = match route {
        Route::SelectedRows => packed(selected_form(job, target)?),
        Route::DenseKernel | Route::LowRankKernel => packed(kernel_form(job, target, route == Route::LowRankKernel, stage)?),
        Route::Primal => primal_form(job, stage)?,
        other => return Err(Error::Numerical(format!("the LPV methods have no {} route", other.name()))),
    };
    stage("SVD of Γ·K·Z0");
    let projection = Projection::from_packed(gkz, p, f, l, reports)?.with_columns(joined.into_starts());
    Ok(projection.with_backend(backend.name()).with_route(route.name()))
}

/// A route's Γ·K·Z0 packed, with its reports.
fn packed((gkz, reports): (Mat<f64>, Vec<SolveReport>)) -> (crate::data::Packed, Vec<SolveReport>) {
    (crate::data::Packed::from_mat(gkz.as_ref()), reports)
}

/// The regression columns of several experiments (the union of each
/// one's windows): the backend that maps columns to window starts, and
/// each column's window start. Nothing for a single record, whose columns
/// are the window starts 0..Ñ themselves.
pub(crate) struct Joined<'a> {
    joined: Option<(Segmented<'a>, Vec<usize>)>,
}

impl<'a> Joined<'a> {
    pub(crate) fn of(data: &Dataset, p: usize, f: usize, backend: &'a dyn KernelBackend) -> Self {
        if data.experiments().len() < 2 {
            return Joined { joined: None };
        }
        let seg = Segmented::new(backend, data.window_columns(p, f));
        let starts = (0..seg.columns()).map(|c| seg.start(c)).collect();
        Joined { joined: Some((seg, starts)) }
    }

    /// The backend the regressions use: the wrapped one for several experiments.
    pub(crate) fn backend<'s>(&'s self, plain: &'s dyn KernelBackend) -> &'s dyn KernelBackend {
        match &self.joined {
            Some((seg, _)) => seg,
            None => plain,
        }
    }

    /// Each column's window start, for several experiments.
    pub(crate) fn starts(&self) -> Option<&[usize]> {
        self.joined.as_ref().map(|(_, s)| s.as_slice())
    }

    pub(crate) fn into_starts(self) -> Option<Vec<usize>> {
        self.joined.map(|(_, s)| s)
    }

    /// The targets y_{k+p+i} (i < f) gathered at the columns' window
    /// starts, for several experiments (a single record's are views).
    fn targets(&self, data: &Dataset, p: usize, f: usize) -> Option<Vec<Mat<f64>>> {
        let starts = self.starts()?;
        let y = data.y();
        Some((0..f).map(|i| Mat::from_fn(y.nrows(), starts.len(), |a, c| y[(a, starts[c] + p + i)])).collect())
    }
}

/// Dense Ñ×Ñ matrices alive at the peak of the dense route: the kernel and
/// the tridiagonalisation's copy (Tikhonov + GCV), the Cholesky copy (fixed
/// λ), or the kernel, its eigenvectors, their reordered copy and the
/// eigensolver's tridiagonal copy (minimum norm, TSVD).
pub(super) fn dense_copies(opts: &LpvChecked) -> u64 {
    match opts.regularisation {
        crate::solve::Regularisation { penalty: crate::solve::Penalty::Tikhonov, .. } => 2,
        _ => 4,
    }
}

/// Bytes of the dense route's peak (see [`dense_copies`]).
pub(super) fn dense_bytes(opts: &LpvChecked, nt: usize) -> u64 {
    8 * (nt as u64).pow(2) * dense_copies(opts)
}

/// Bytes of the selected route's peak with `rows` kept rows.
pub(super) fn selected_bytes(nt: usize, rows: usize) -> u64 {
    8 * SELECTED_COPIES * nt as u64 * rows as u64
}

/// Ñ × M matrices alive at the low-rank route's peak: the factor, built in
/// place ([`select_rows`]); the solve and the products through the pivots
/// hold only M × M matrices and blocks of kernel rows beside it.
pub(super) const LOW_RANK_COPIES: u64 = 1;

/// Bytes of the low-rank route's peak with a factor of rank `rank`.
pub(super) fn low_rank_bytes(nt: usize, rank: usize) -> u64 {
    (8 * LOW_RANK_COPIES).saturating_mul(nt as u64).saturating_mul(rank as u64)
}

/// The largest rank the low-rank route may reach: the kernel G = ΦᵀΦ has
/// rank at most q (the primal regressor's rows) and Ñ.
pub(super) fn low_rank_cap(kd_rows: Option<usize>, nt: usize) -> usize {
    kd_rows.map_or(nt, |q| q.min(nt))
}

/// What every route's regressions work on: the signals, the regressors'
/// parts, the parameters, the Ñ regression columns and the backend.
#[derive(Clone, Copy)]
pub(super) struct Job<'a> {
    pub(super) kd: &'a KernelData,
    pub(super) parts: &'a Parts,
    pub(super) opts: &'a LpvChecked,
    pub(super) nt: usize,
    pub(super) backend: &'a dyn KernelBackend,
    /// Each column's window start where the data hold several
    /// experiments (`None`: column k starts at sample k).
    pub(super) starts: Option<&'a [usize]>,
    /// Per regression window, its primal regressor's reduction as planning
    /// found it (empty: not looked for).
    pub(super) reductions: &'a [Option<Reduction>],
}

/// A low-rank solve's pivot rows and its coefficients β in their basis.
type Pivoted = (Vec<usize>, Mat<f64>);

fn kernel_form<'a>(
    job: Job<'_>,
    target: impl Fn(usize) -> faer::MatRef<'a, f64>,
    low_rank: bool,
    stage: Stage<'_>,
) -> Result<(Mat<f64>, Vec<SolveReport>)> {
    let Job { kd, parts, opts, nt, backend, reductions, .. } = job;
    let first = windows(opts).start;
    let (p, f) = (opts.past(), opts.future());
    let l = target(0).nrows();
    let mut gkz = Mat::zeros(f * l, nt);
    let mut reports = Vec::new();
    // One regression's dual solve. Low rank: G ≈ L Lᵀ by pivoted Cholesky
    // up to the rank bound q (the plan's estimate), and the coefficients
    // in the pivot basis, β = α L L11⁻¹ (L11 = L[pivots, :]), so that
    // α·K = β·K[pivots, :] for every kernel K = Φᵀ S Ψ that is linear in the
    // regression's features (see [`pivot_coefficients`]).
    let dual = |spec: &KernelSpec, y: faer::MatRef<'_, f64>| -> Result<(Solution, Option<Pivoted>)> {
        if low_rank {
            let q = primal_rows(kd.r, kd.l, kd.m, &parts.primal(spec.window, true));
            let cap = low_rank_cap(q, nt);
            // The rank the factor is expected to reach: the regressor's
            // independent rows where the search found them.
            let independent = reductions.get(spec.window - first).and_then(|r| r.as_ref().map(Reduction::regressors));
            let expected = independent.map_or(cap, |q| q.min(cap));
            stage(&format!("low-rank kernel factor (rank ≤ {expected})"));
            let sel = select_rows(kd, spec, backend, Selection::Tolerance(LOW_RANK_TOL), cap, expected, false)?;
            if !sel.capped {
                stage("low-rank solve");
                let sol = solve_dual_low_rank(sel.factor(), y, &opts.regularisation)?;
                let beta = pivot_coefficients(sol.coefficients.as_ref(), &sel)?;
                return Ok((sol, Some((sel.pivots, beta))));
            }
            // Not exhausted at the rank bound (rounding): the dense kernel, if it fits.
            check_dense_memory(opts, nt)?;
        }
        stage("dense kernel");
        let g = backend.full(kd, spec)?;
        stage("dense solve");
        Ok((solve_dual(g.as_ref(), y, &opts.regularisation)?, None))
    };
    // α·K for the kernel `spec`: O(Ñ·M) through the pivots, else on the fly (O(Ñ²)).
    let product = |spec: &KernelSpec, alpha: faer::MatRef<'_, f64>, pivots: &Option<Pivoted>| -> Result<Mat<f64>> {
        match pivots {
            Some((rows, beta)) => times_kernel_rows(backend, kd, spec, rows, beta.as_ref(), nt, kernel_rows_step(rows.len())),
            None => backend.apply(kd, spec, alpha),
        }
    };
    if opts.method().is_opt() {
        // Theorem 4.1: α0 from the window-p regression, then block row i is
        // α0 · Σ_j H_{i,j}, evaluated on the fly (no Ñ×Ñ H stored).
        let (sol, pivots) = dual(&parts.regression(p, nt), target(0))?;
        stage("Γ·K·Z0");
        for i in 0..f {
            let block = product(&parts.shifted(p, i, nt), sol.coefficients.as_ref(), &pivots)?;
            gkz.as_mut().subrows_mut(i * l, l).copy_from(&block);
        }
        reports.push(sol.report);
    } else {
        // Theorem 4.2: α_i from the window-(p+i) regressions, Γ·K·Z0 = [α_i] · Z0ᵀZ0.
        // Z0 selects rows of each regression's features (µ^(1) = 1), so the
        // pivot route applies to Z0ᵀZ0 row block by row block.
        let mut alphas = Mat::zeros(f * l, nt);
        let mut all_pivots = true;
        let mut blocks = Vec::new();
        for i in 0..f {
            let (sol, pivots) = dual(&parts.regression(p + i, nt), target(i))?;
            alphas.as_mut().subrows_mut(i * l, l).copy_from(&sol.coefficients);
            all_pivots &= pivots.is_some();
            blocks.push(pivots);
            reports.push(sol.report);
        }
        stage("Γ·K·Z0");
        if all_pivots {
            for (i, pivots) in blocks.iter().enumerate() {
                let block = product(&parts.state(p, nt), alphas.as_ref().subrows(i * l, l), pivots)?;
                gkz.as_mut().subrows_mut(i * l, l).copy_from(&block);
            }
        } else {
            gkz = backend.apply(kd, &parts.state(p, nt), alphas.as_ref())?;
        }
    }
    Ok((gkz, reports))
}

/// Bytes of kernel rows [`times_kernel_rows`] holds at a time.
const KERNEL_ROWS_BLOCK_BYTES: usize = 32 << 20;

/// Columns per block of [`times_kernel_rows`] for `rows` kernel rows.
fn kernel_rows_step(rows: usize) -> usize {
    (KERNEL_ROWS_BLOCK_BYTES / (8 * rows.max(1))).max(1024)
}

/// coef · G[rows, 0..Ñ] for the kernel `spec` (coef: l × rows), `step`
/// columns at a time ([`kernel_rows_step`]), so that the rows × Ñ kernel
/// block is never held whole (1.9 GB for 242 rows of a million samples).
fn times_kernel_rows(
    backend: &dyn KernelBackend,
    kd: &KernelData,
    spec: &KernelSpec,
    rows: &[usize],
    coef: faer::MatRef<'_, f64>,
    nt: usize,
    step: usize,
) -> Result<Mat<f64>> {
    let mut out = Mat::zeros(coef.nrows(), nt);
    for start in (0..nt).step_by(step) {
        let end = (start + step).min(nt);
        let g = backend.gram_rows(kd, spec, rows, start..end)?;
        out.as_mut().subcols_mut(start, end - start).copy_from(coef * &g);
    }
    Ok(out)
}

/// β = α L L11⁻¹ (l × M), with L the pivoted Cholesky factor (Ñ × M) and
/// L11 = L[pivots, :], lower triangular in pivot order. When the pivot
/// columns of the regressor Φ span its columns (the factorisation reached
/// rounding level), Φ = Φ_P C with Cᵀ = G[:, P] G_PP⁻¹ = L L11⁻¹, so
/// α Φᵀ = β Φ_Pᵀ and α·K = β·K[P, :] for K = Φᵀ S Ψ.
fn pivot_coefficients(alpha: faer::MatRef<'_, f64>, sel: &select::Selected) -> Result<Mat<f64>> {
    let (m, factor) = (sel.pivots.len(), sel.factor());
    let l11 = Mat::from_fn(m, m, |i, k| if k <= i { factor[(sel.pivots[i], k)] } else { 0.0 });
    // β L11 = α L  ⇔  L11ᵀ βᵀ = (α L)ᵀ.
    let mut bt = (alpha * factor).transpose().to_owned();
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(l11.transpose(), bt.as_mut(), faer::get_global_parallelism());
    if !bt.as_ref().is_all_finite() {
        return Err(Error::Numerical("low-rank kernel: the pivot block of the factor is singular".into()));
    }
    Ok(bt.transpose().to_owned())
}

fn check_dense_memory(opts: &LpvChecked, nt: usize) -> Result<()> {
    let copies = dense_copies(opts);
    let bytes = dense_bytes(opts, nt);
    if bytes > opts.common.memory_limit {
        return Err(Error::TooBig {
            what: format!("the dense kernel route with Ñ = {nt} ({copies} dense Ñ×Ñ matrices)"),
            bytes,
            limit: opts.common.memory_limit,
            hint: "use fewer samples, row selection (`selection` / `selection_tolerance`), or raise `memory_limit`".into(),
        });
    }
    Ok(())
}

/// Residual tolerance of the low-rank factorisation, relative to the largest
/// kernel diagonal entry: rounding level (the selection's own floor), so the
/// factor reproduces G as well as f64 holds it.
const LOW_RANK_TOL: f64 = 1e-13;

/// Bytes per kept kernel row, in Ñ-long f64 vectors: the row itself and its
/// Cholesky column, then the least-squares copy of the M × Ñ regressor
/// (measured: 2.4 per row at M = 300, Ñ = 5995, tests/route_memory.rs).
const SELECTED_COPIES: u64 = 3;

/// The kernel form with row selection (§4.7): per regression, pivoted rows
/// G_sel (M × Ñ), α = argmin ‖Y − α G_sel‖ (l × M, regularised as asked), and
/// Γ·K·Z0 from the same rows of Σ_j H_{i,j} (PBSIDopt, eq. 4.15 restricted)
/// or of Z0ᵀZ0 (PBSID, eq. 4.16 restricted).
fn selected_form<'a>(job: Job<'_>, target: impl Fn(usize) -> faer::MatRef<'a, f64>) -> Result<(Mat<f64>, Vec<SolveReport>)> {
    let Job { kd, parts, opts, nt, backend, .. } = job;
    let (p, f) = (opts.past(), opts.future());
    let l = target(0).nrows();
    let per_row = selected_bytes(nt, 1);
    let max_rows = (opts.common.memory_limit / per_row).min(nt as u64) as usize;
    if let Selection::Count(m) = opts.selection {
        if m.min(nt) > max_rows {
            return Err(Error::TooBig {
                what: format!("row selection of {m} kernel rows × Ñ = {nt}"),
                bytes: per_row * m as u64,
                limit: opts.common.memory_limit,
                hint: "select fewer rows, or raise the memory limit".into(),
            });
        }
    }
    if max_rows == 0 {
        return Err(Error::TooBig {
            what: format!("one kernel row of Ñ = {nt}"),
            bytes: per_row,
            limit: opts.common.memory_limit,
            hint: "raise the memory limit".into(),
        });
    }
    let mut gkz = Mat::zeros(f * l, nt);
    let mut reports = Vec::new();
    let mut solve = |spec: &KernelSpec, y: faer::MatRef<'_, f64>| -> Result<(Vec<usize>, Mat<f64>)> {
        // A count is the factor's size; a tolerance's is found as it goes
        // (the factor grows), not reserved at the memory limit.
        let expected = match opts.selection {
            Selection::Count(m) => m,
            _ => 0,
        };
        let sel = select_rows(kd, spec, backend, opts.selection, max_rows, expected, true)?;
        let sol = solve_primal(sel.rows.as_ref(), y, &opts.regularisation)?;
        let mut report = sol.report;
        report.selected_rows = Some(sel.pivots.len());
        if sel.capped {
            report.regularisation += &format!(" (selection stopped at {} rows by the memory limit)", sel.pivots.len());
        }
        reports.push(report);
        Ok((sel.pivots, sol.coefficients))
    };
    if opts.method().is_opt() {
        let (pivots, alpha) = solve(&parts.regression(p, nt), target(0))?;
        for i in 0..f {
            let block =
                times_kernel_rows(backend, kd, &parts.shifted(p, i, nt), &pivots, alpha.as_ref(), nt, kernel_rows_step(pivots.len()))?;
            gkz.as_mut().subrows_mut(i * l, l).copy_from(&block);
        }
    } else {
        for i in 0..f {
            let (pivots, alpha) = solve(&parts.regression(p + i, nt), target(i))?;
            let block = times_kernel_rows(backend, kd, &parts.state(p, nt), &pivots, alpha.as_ref(), nt, kernel_rows_step(pivots.len()))?;
            gkz.as_mut().subrows_mut(i * l, l).copy_from(&block);
        }
    }
    Ok((gkz, reports))
}

/// W of Γ·K·Z0 = W·Z0 from the regressions' coefficients Θ (one per
/// regression, with its row table), gathering the rows of Θ that act on
/// the state's features. Block row i = Σ_j Θ[:, rows of lag j − shift] ·
/// (state block of lag j): the selected rows have scheduling index 1 in
/// the i latest (and the output equation's) factors, i.e. they lead their
/// block (latest factor outermost), and µ^(1) = 1. Every entry of W is
/// written once.
pub(super) fn gather_w(opts: &LpvChecked, state: &PrimalLayout, solved: &[(PrimalLayout, Mat<f64>)], l: usize) -> Mat<f64> {
    let (p, f) = (opts.past(), opts.future());
    let mut w = Mat::<f64>::zeros(f * l, state.regressors);
    let mut gather = |row: usize, theta: &Mat<f64>, reg: &PrimalLayout, lags: std::ops::Range<usize>, shift: usize| {
        for j in lags {
            let (su, sy) = state.blocks[j];
            let (ru, ry) = reg.blocks[j - shift];
            for (sb, rb) in [(su, ru), (sy, ry)] {
                let mut dst = w.as_mut().submatrix_mut(row * l, sb.offset, l, sb.dim);
                dst += theta.as_ref().subcols(rb.offset, sb.dim);
            }
        }
    };
    for (i, (reg, theta)) in solved.iter().enumerate() {
        if opts.method().is_opt() {
            for row in 0..f {
                gather(row, theta, reg, row..p, row);
            }
        } else {
            gather(i, theta, reg, 0..p, 0);
        }
    }
    w
}

/// Whether the primal route drops a regressor's exactly dependent rows
/// before its Gram ([`Reduction`]): for every penalty but ℓ1, whose
/// coefficients are the regressor's own.
pub(crate) fn reduces_rows(opts: &LpvChecked) -> bool {
    opts.regularisation.penalty != crate::solve::Penalty::Bpdn
}

/// The primal form, streamed: for each regression, the Gram matrix of the
/// augmented regressor [Φ; Y] is summed over blocks of samples by the
/// backend (Φ, q × Ñ, is never stored), the coefficients Θ come from it
/// ([`crate::solve::solve_gram`]), and Γ·K·Z0 = W·Z0 is formed block by block from the
/// state regressor Z0, with W gathering the rows of Θ that act on the
/// state's features. Block row i = Σ_j Θ[:, rows of lag j − shift] · (state
/// block of lag j): the selected rows have scheduling index 1 in the i
/// latest (and the output equation's) factors, i.e. they lead their block
/// (latest factor outermost), and µ^(1) = 1.
pub(super) fn primal_form(job: Job<'_>, stage: Stage<'_>) -> Result<(crate::data::Packed, Vec<SolveReport>)> {
    let Job { kd, parts, opts, nt, backend, .. } = job;
    let (p, f, l) = (opts.past(), opts.future(), kd.l);
    let state = PrimalLayout::new(kd, &parts.primal(p, false), usize::MAX)?;
    let mut reports = Vec::new();
    let mut solved = Vec::new();
    // The first regression's reduction (window p, whose runs have the
    // state regressor's scheduling times), for Z0.
    let mut first_reduction: Option<Reduction> = None;
    for (i, window) in windows(opts).enumerate() {
        let reg = PrimalLayout::new(kd, &parts.primal(window, true), usize::MAX)?;
        let q = reg.regressors;
        let sol = if opts.regularisation == crate::solve::Regularisation::BPDN_CV {
            stage(&format!("primal Gram of {q} regressor rows over Ñ = {nt}"));
            // λ by the last quarter of the columns, from its own Gram.
            let split = nt - nt / 4;
            let (fit, held) = (backend.primal_gram(kd, &reg, 0..split)?, backend.primal_gram(kd, &reg, split..nt)?);
            stage("primal solve (bpdn, λ by the held-out quarter)");
            let y_held: f64 = (0..l).map(|c| held[(q + c, q + c)]).sum();
            let (coefficients, report) = crate::solve::bpdn_gram_cv(
                fit.as_ref().submatrix(0, 0, q, q),
                fit.as_ref().submatrix(q, 0, l, q),
                held.as_ref().submatrix(0, 0, q, q),
                held.as_ref().submatrix(q, 0, l, q),
                y_held,
            )?;
            Solution { coefficients, report }
        } else {
            // Exactly dependent rows dropped first (every penalty but ℓ1 is
            // blind to an orthonormal change of basis, see `Reduction`).
            let found;
            let reduction = match job.reductions.get(i) {
                Some(planned) => planned.as_ref(),
                None if reduces_rows(opts) => {
                    found = Reduction::find(kd, &reg)?;
                    found.as_ref()
                }
                None => None,
            };
            let (g, q) = match reduction {
                Some(red) => {
                    stage(&format!("primal Gram of {} independent of {q} regressor rows over Ñ = {nt}", red.regressors()));
                    (backend.primal_gram_reduced(kd, &reg, red, 0..nt)?, red.regressors())
                }
                None => {
                    stage(&format!("primal Gram of {q} regressor rows over Ñ = {nt}"));
                    (backend.primal_gram(kd, &reg, 0..nt)?, q)
                }
            };
            let y_energy: f64 = (0..l).map(|c| g[(q + c, q + c)]).sum();
            stage("primal solve");
            let (g, c) = (g.as_ref().submatrix(0, 0, q, q), g.as_ref().submatrix(q, 0, l, q));
            let sol = crate::solve::solve_gram_with(g, c, y_energy, nt, &opts.regularisation, reduction.is_some())?;
            if i == 0 {
                first_reduction = reduction.cloned();
            }
            match reduction {
                Some(red) => Solution { coefficients: red.expand(sol.coefficients.as_ref()), report: sol.report },
                None => sol,
            }
        };
        reports.push(sol.report);
        solved.push((reg, sol.coefficients));
    }
    let w = gather_w(opts, &state, &solved, l);
    stage("Γ·K·Z0");
    // Γ·K·Z0 = W·Z0 column by column, in parallel over blocks of columns:
    // each column of Z0 is filled into a buffer and multiplied by W there
    // (f·l·q_s multiply-adds, four columns at a time in vector lanes, see
    // `times_columns`). Z0 is never stored. (faer's GEMM of f·l = 9 rows by
    // blocks of Z0 ran at < 1 Gflop/s on long records, measured; the plain
    // loop of column after column at about 2 Gflop/s a core.)
    let starts = job.starts;
    let at = |c: usize| starts.map_or(c, |s| s[c]);
    state.check(kd, &(0..at(nt - 1) + 1))?;
    let fl = f * l;
    let mut values = vec![0.0; fl * nt];
    const STEP: usize = 256;
    // On one record whose regression dropped dependent rows, Z0's runs
    // with the same scheduling times drop them too: W·Z0 = (W·T)·Z0_r,
    // Z0_r's columns filled a block at a time (its bases are exact on every
    // column the regression's were found over, which holds Z0's).
    let reduced_state = if starts.is_none() { first_reduction.as_ref().and_then(|r| r.reuse(kd, &state)) } else { None };
    let transposed = |w: &Mat<f64>| -> Vec<f64> { (0..w.ncols()).flat_map(|r| (0..fl).map(move |i| w[(i, r)])).collect() };
    match &reduced_state {
        Some(sr) => {
            // W_r·Z0_r block by block, each worker filling its full-size Z0_r
            // blocks into a buffer it keeps (a fresh zeroed one per block
            // had cost as much as its fill). Long records multiply through
            // faer's GEMM; short ones through the column loop, summed in a
            // fixed order, which keeps their results to the bit.
            let wr = sr.on_reduced(w.as_ref());
            let long = nt > crate::linalg::BLOCKED_ABOVE;
            let wt = if long { Vec::new() } else { transposed(&wr) };
            let qs = sr.rows();
            values.par_chunks_mut(fl * STEP).enumerate().for_each_init(
                || None::<Mat<f64>>,
                |full, (b, out)| {
                    let cols = out.len() / fl;
                    let mut spare = None;
                    let z0 = crate::linalg::block_buffer(full, &mut spare, (qs, cols), (qs, STEP));
                    sr.block_into_seq(kd, &state, b * STEP, z0.as_mut());
                    if long {
                        let dst = faer::MatMut::from_column_major_slice_mut(out, fl, cols);
                        faer::linalg::matmul::matmul(dst, faer::Accum::Replace, wr.as_ref(), z0.as_ref(), 1.0, faer::Par::Seq);
                    } else {
                        let mut fill = |j: usize, z: &mut [f64]| z.copy_from_slice(z0.col_as_slice(j));
                        crate::linalg::times_columns(&wt, fl, cols, &mut fill, out);
                    }
                },
            );
        }
        None => {
            let wt = transposed(&w);
            values.par_chunks_mut(fl * STEP).enumerate().for_each(|(b, out)| {
                let mut fill = |j: usize, z: &mut [f64]| state.fill_column(kd, at(b * STEP + j), z);
                crate::linalg::times_columns(&wt, fl, out.len() / fl, &mut fill, out);
            });
        }
    }
    Ok((crate::data::Packed::from_values(values, fl, nt), reports))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::CpuBackend;

    /// The product through kernel rows, a block of columns at a time, is
    /// the product with the whole block of rows: each column is the same
    /// four-term sum, so they agree to f64 rounding of such sums (1e-13 of
    /// the largest entry leaves room for a different order of the terms).
    #[test]
    fn kernel_rows_product_by_blocks_is_the_whole_product() {
        let exp = crate::cases::Verdult::builtin().generate(300, Some(40.0), 2).unwrap();
        let kd = KernelData::new(&exp.train);
        let nt = exp.train.samples() - 4;
        let spec = KernelSpec::varying(3, nt);
        let rows = [0, 17, 100, 250];
        let coef = Mat::from_fn(3, rows.len(), |i, k| (i + 2 * k) as f64 - 2.5);
        let whole = &coef * CpuBackend.gram_rows(&kd, &spec, &rows, 0..nt).unwrap();
        let scale = whole.norm_max();
        for step in [1, 7, 64, nt - 1, nt, 10 * nt] {
            let blocks = times_kernel_rows(&CpuBackend, &kd, &spec, &rows, coef.as_ref(), nt, step).unwrap();
            assert_eq!((blocks.nrows(), blocks.ncols()), (3, nt));
            let diff = (&blocks - &whole).norm_max();
            assert!(diff <= 1e-13 * scale, "step {step}: {diff:e} of {scale:e}");
        }
    }
}
