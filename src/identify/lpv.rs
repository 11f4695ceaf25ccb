//! LPV-PBSIDopt and LPV-PBSID for arbitrary scheduling (thesis chapter 4,
//! appendix C), in kernel form (Theorems 4.1, 4.2; eq. C.1–C.5) and primal
//! form (explicit Kronecker regressors, Definitions 4.4–4.5, eq. 4.7c).
//!
//! Both forms produce the same Γ·K·Z0 (f·l × Ñ); the primal form is the
//! independent oracle of the kernel algebra on small problems.

use super::select::select_rows;
use super::{Form, LowRank, Options, Projection, Selection, LOW_RANK_MIN_SIZE};
use crate::data::Dataset;
use crate::error::{human_bytes, Error, Result};
use crate::kernel::{FeedThrough, KernelBackend, KernelData, KernelSpec};
use crate::model::Dependence;
use crate::solve::{solve_dual, solve_dual_low_rank, solve_primal, Solution, SolveReport};
use faer::Mat;

/// The kernel-side description of the structure (eq. C.1–C.4).
#[derive(Clone, Copy, Debug)]
struct Parts {
    /// The u part drops the factor at its own time: B̃ = B − K D constant.
    const_u: bool,
    /// The y part drops it: K constant.
    const_y: bool,
    /// Parameter-varying output equation: a factor mu_{k+w}.
    c_factor: bool,
    feedthrough: FeedThrough,
}

impl Parts {
    fn new(opts: &Options) -> Self {
        let s = opts.resolved_structure();
        let k_const = s.k == Dependence::Constant;
        // In predictor form the u-part matrix is B̃ = B − K D: constant only
        // when B is, and K D is (K constant or no D).
        let const_u = s.b == Dependence::Constant && (k_const || !opts.feedthrough);
        let feedthrough = match (opts.feedthrough, s.d) {
            (false, _) => FeedThrough::None,
            (true, Dependence::Constant) => FeedThrough::Constant,
            (true, Dependence::Varying) => FeedThrough::Varying,
        };
        Parts { const_u, const_y: k_const, c_factor: s.c == Dependence::Varying, feedthrough }
    }

    /// The regression kernel of window w (Z_iᵀZ_i + Q_iᵀQ_i, eq. C.2–C.4).
    fn regression(&self, w: usize, size: usize) -> KernelSpec {
        KernelSpec { window: w, col_shift: 0, const_u: self.const_u, const_y: self.const_y, c_factor: self.c_factor, feedthrough: self.feedthrough, size }
    }

    /// The state kernel Z0ᵀZ0 of window p: the regressor of x_{k+p}, without
    /// the output equation's factor or feed-through.
    fn state(&self, p: usize, size: usize) -> KernelSpec {
        KernelSpec { window: p, col_shift: 0, const_u: self.const_u, const_y: self.const_y, c_factor: false, feedthrough: FeedThrough::None, size }
    }

    /// Σ_{j=i}^{p-1} H_{i,j} of Lemma 4.2 / eq. C.1, written as a window
    /// p − i kernel with column shift i (substitute j' = j − i).
    fn shifted(&self, p: usize, i: usize, size: usize) -> KernelSpec {
        KernelSpec { window: p - i, col_shift: i, const_u: self.const_u, const_y: self.const_y, c_factor: false, feedthrough: FeedThrough::None, size }
    }
}

pub(super) fn project(data: &Dataset, opts: &Options, backend: &dyn KernelBackend) -> Result<Projection> {
    let (p, f, l) = (opts.past, opts.future, data.outputs());
    if data.scheduling() > 0 {
        data.check_affine()?;
        data.check_scheduling_rank(0, data.samples() - 1)?;
    }
    let nt = data.check_windows(p, f, f * l + 1, "Γ·K·Z0 has f·l rows and needs more regression columns than that")?;
    let parts = Parts::new(opts);
    let kd = KernelData::new(data);
    let target = |i: usize| data.y().subcols(p + i, nt);
    let (gkz, reports) = match opts.form {
        Form::Kernel if opts.selection != Selection::All => selected_form(&kd, &parts, opts, nt, backend, target)?,
        Form::Kernel => {
            if opts.low_rank == LowRank::Off {
                check_dense_memory(opts, nt)?;
            }
            kernel_form(&kd, &parts, opts, nt, backend, target)?
        }
        Form::Primal => primal_form(&kd, &parts, opts, nt, target)?,
    };
    let projection = Projection::new(gkz, p, f, l, reports)?;
    Ok(if opts.form == Form::Kernel { projection.with_backend(backend.name()) } else { projection })
}

/// Refuses the dense kernel route when its matrices would not fit.
/// Dense Ñ×Ñ matrices alive at the peak of the dense route: the kernel and
/// the tridiagonalisation's copy (Tikhonov + GCV), the Cholesky copy (fixed
/// λ), or the kernel, its eigenvectors, their reordered copy and the
/// eigensolver's tridiagonal copy (minimum norm, TSVD).
pub(super) fn dense_copies(opts: &Options) -> u64 {
    match opts.regularisation {
        crate::solve::Regularisation::TikhonovGcv | crate::solve::Regularisation::Tikhonov(_) => 2,
        _ => 4,
    }
}

/// Bytes of the dense route's peak (see [`dense_copies`]).
pub(super) fn dense_bytes(opts: &Options, nt: usize) -> u64 {
    8 * (nt as u64).pow(2) * dense_copies(opts)
}

/// Bytes of the selected route's peak with `rows` kept rows.
pub(super) fn selected_bytes(nt: usize, rows: usize) -> u64 {
    8 * SELECTED_COPIES * nt as u64 * rows as u64
}

fn check_dense_memory(opts: &Options, nt: usize) -> Result<()> {
    let copies = dense_copies(opts);
    let bytes = dense_bytes(opts, nt);
    if bytes > opts.memory_limit {
        return Err(Error::TooBig {
            what: format!("the kernel form with Ñ = {nt} ({copies} dense Ñ×Ñ matrices)"),
            bytes,
            limit: opts.memory_limit,
            hint: "use fewer samples, row selection (--select / --select-tol), or raise the memory limit".into(),
        });
    }
    Ok(())
}

fn kernel_form<'a>(
    kd: &KernelData,
    parts: &Parts,
    opts: &Options,
    nt: usize,
    backend: &dyn KernelBackend,
    target: impl Fn(usize) -> faer::MatRef<'a, f64>,
) -> Result<(Mat<f64>, Vec<SolveReport>)> {
    let (p, f) = (opts.past, opts.future);
    let l = target(0).nrows();
    let mut gkz = Mat::zeros(f * l, nt);
    let mut reports = Vec::new();
    // One regression's dual solve: through a low-rank factor when it pays,
    // else the dense kernel.
    let dual = |spec: &KernelSpec, y: faer::MatRef<'_, f64>| -> Result<Solution> {
        let cap = match opts.low_rank {
            LowRank::Off => 0,
            LowRank::Auto if nt < LOW_RANK_MIN_SIZE => 0,
            LowRank::Auto => nt / 4,
            LowRank::Always => nt,
        }
        .min((opts.memory_limit / (8 * 3 * nt as u64)) as usize);
        if cap > 0 {
            let sel = select_rows(kd, spec, backend, Selection::Tolerance(LOW_RANK_TOL), cap)?;
            if !sel.capped {
                return solve_dual_low_rank(sel.factor.as_ref(), y, &opts.regularisation);
            }
        }
        check_dense_memory(opts, nt)?;
        let g = backend.full(kd, spec)?;
        solve_dual(g.as_ref(), y, &opts.regularisation)
    };
    if opts.method.is_opt() {
        // Theorem 4.1: α0 from the window-p regression, then block row i is
        // α0 · Σ_j H_{i,j}, evaluated on the fly (no Ñ×Ñ H stored).
        let sol = dual(&parts.regression(p, nt), target(0))?;
        for i in 0..f {
            let block = backend.apply(kd, &parts.shifted(p, i, nt), sol.coefficients.as_ref())?;
            gkz.as_mut().subrows_mut(i * l, l).copy_from(&block);
        }
        reports.push(sol.report);
    } else {
        // Theorem 4.2: α_i from the window-(p+i) regressions, Γ·K·Z0 = [α_i] · Z0ᵀZ0.
        let mut alphas = Mat::zeros(f * l, nt);
        for i in 0..f {
            let sol = dual(&parts.regression(p + i, nt), target(i))?;
            alphas.as_mut().subrows_mut(i * l, l).copy_from(&sol.coefficients);
            reports.push(sol.report);
        }
        gkz = backend.apply(kd, &parts.state(p, nt), alphas.as_ref())?;
    }
    Ok((gkz, reports))
}

/// Residual tolerance of the low-rank factorisation, relative to the largest
/// kernel diagonal entry: rounding level (the selection's own floor), so the
/// factor reproduces G as well as f64 holds it.
const LOW_RANK_TOL: f64 = 1e-13;

/// Bytes per kept kernel row: the row itself, its Cholesky column, and the
/// least-squares copies of the M × Ñ regressor (SVD factors).
const SELECTED_COPIES: u64 = 5;

/// The kernel form with row selection (§4.7): per regression, pivoted rows
/// G_sel (M × Ñ), α = argmin ‖Y − α G_sel‖ (l × M, regularised as asked), and
/// Γ·K·Z0 from the same rows of Σ_j H_{i,j} (PBSIDopt, eq. 4.15 restricted)
/// or of Z0ᵀZ0 (PBSID, eq. 4.16 restricted).
fn selected_form<'a>(
    kd: &KernelData,
    parts: &Parts,
    opts: &Options,
    nt: usize,
    backend: &dyn KernelBackend,
    target: impl Fn(usize) -> faer::MatRef<'a, f64>,
) -> Result<(Mat<f64>, Vec<SolveReport>)> {
    let (p, f) = (opts.past, opts.future);
    let l = target(0).nrows();
    let per_row = selected_bytes(nt, 1);
    let max_rows = (opts.memory_limit / per_row).min(nt as u64) as usize;
    if let Selection::Count(m) = opts.selection {
        if m.min(nt) > max_rows {
            return Err(Error::TooBig {
                what: format!("row selection of {m} kernel rows × Ñ = {nt}"),
                bytes: per_row * m as u64,
                limit: opts.memory_limit,
                hint: "select fewer rows, or raise the memory limit".into(),
            });
        }
    }
    if max_rows == 0 {
        return Err(Error::TooBig { what: format!("one kernel row of Ñ = {nt}"), bytes: per_row, limit: opts.memory_limit, hint: "raise the memory limit".into() });
    }
    let mut gkz = Mat::zeros(f * l, nt);
    let mut reports = Vec::new();
    let mut solve = |spec: &KernelSpec, y: faer::MatRef<'_, f64>| -> Result<(Vec<usize>, Mat<f64>)> {
        let sel = select_rows(kd, spec, backend, opts.selection, max_rows)?;
        let sol = solve_primal(sel.rows.as_ref(), y, &opts.regularisation)?;
        let mut report = sol.report;
        report.selected_rows = Some(sel.pivots.len());
        if sel.capped {
            report.regularisation += &format!(" (selection stopped at {} rows by the memory limit)", sel.pivots.len());
        }
        reports.push(report);
        Ok((sel.pivots, sol.coefficients))
    };
    if opts.method.is_opt() {
        let (pivots, alpha) = solve(&parts.regression(p, nt), target(0))?;
        for i in 0..f {
            let h = backend.gram_rows(kd, &parts.shifted(p, i, nt), &pivots, 0..nt)?;
            gkz.as_mut().subrows_mut(i * l, l).copy_from(&alpha * &h);
        }
    } else {
        for i in 0..f {
            let (pivots, alpha) = solve(&parts.regression(p + i, nt), target(i))?;
            let g = backend.gram_rows(kd, &parts.state(p, nt), &pivots, 0..nt)?;
            gkz.as_mut().subrows_mut(i * l, l).copy_from(&alpha * &g);
        }
    }
    Ok((gkz, reports))
}

/// Where one signal part of one lag sits in a primal regressor.
#[derive(Clone, Copy, Debug)]
struct Block {
    offset: usize,
    dim: usize,
}

/// An explicit Kronecker regressor (one column per k) with its layout:
/// `blocks[j] = (u block, y block)` for lag j.
struct Regressor {
    phi: Mat<f64>,
    blocks: Vec<(Block, Block)>,
}

/// Row count of the window-w regressor (the "curse of dimensionality",
/// Table 4.2): Σ_j r·m^{F_u(j)} + l·m^{F_y(j)} (+ the feed-through rows).
fn regressor_rows(kd: &KernelData, parts: &Parts, w: usize, with_output_terms: bool) -> Option<usize> {
    let cf = usize::from(with_output_terms && parts.c_factor);
    let mut q: usize = 0;
    for j in 0..w {
        let fu = (w - j - usize::from(parts.const_u)) + cf;
        let fy = (w - j - usize::from(parts.const_y)) + cf;
        q = q.checked_add(kd.r.checked_mul(kd.m.checked_pow(fu as u32)?)?)?;
        q = q.checked_add(kd.l.checked_mul(kd.m.checked_pow(fy as u32)?)?)?;
    }
    if with_output_terms {
        q = q.checked_add(match parts.feedthrough {
            FeedThrough::None => 0,
            FeedThrough::Constant => kd.r,
            FeedThrough::Varying => kd.r * kd.m,
        })?;
    }
    Some(q)
}

/// kron(mu_{t_last}, …, kron(mu_{t_first}, base)): the latest time is the
/// outermost factor (ALGORITHMS.md, eq. 4.7c).
fn kron_column(kd: &KernelData, times: impl Iterator<Item = usize>, base: &[f64]) -> Vec<f64> {
    let mut s = base.to_vec();
    for t in times {
        let mu = &kd.mu[t * kd.m..(t + 1) * kd.m];
        let mut next = Vec::with_capacity(s.len() * kd.m);
        for &c in mu {
            next.extend(s.iter().map(|v| c * v));
        }
        s = next;
    }
    s
}

/// Builds the window-w regressor Z (with the output equation's factor and
/// the feed-through rows when `with_output_terms`) for columns k = 0..Ñ-1.
fn build_regressor(kd: &KernelData, parts: &Parts, w: usize, nt: usize, with_output_terms: bool) -> Regressor {
    let q = regressor_rows(kd, parts, w, with_output_terms).expect("checked by the memory estimate");
    let cf = with_output_terms && parts.c_factor;
    let mut phi = Mat::zeros(q, nt);
    let mut blocks = Vec::new();
    for k in 0..nt {
        let mut col = Vec::with_capacity(q);
        for j in 0..w {
            let t = k + j;
            for (part, (sig, dim, konst)) in [(&kd.u, kd.r, parts.const_u), (&kd.y, kd.l, parts.const_y)].into_iter().enumerate() {
                let first = t + usize::from(konst);
                let times = (first..k + w).chain(cf.then_some(k + w));
                let offset = col.len();
                col.extend(kron_column(kd, times, &sig[t * dim..(t + 1) * dim]));
                if k == 0 {
                    let b = Block { offset, dim: col.len() - offset };
                    if part == 0 {
                        blocks.push((b, b));
                    } else {
                        blocks.last_mut().expect("u block pushed first").1 = b;
                    }
                }
            }
        }
        if with_output_terms {
            let t = k + w;
            let u = &kd.u[t * kd.r..(t + 1) * kd.r];
            match parts.feedthrough {
                FeedThrough::None => {}
                FeedThrough::Constant => col.extend_from_slice(u),
                FeedThrough::Varying => col.extend(kron_column(kd, std::iter::once(t), u)),
            }
        }
        debug_assert_eq!(col.len(), q);
        for (i, v) in col.into_iter().enumerate() {
            phi[(i, k)] = v;
        }
    }
    Regressor { phi, blocks }
}

fn primal_form<'a>(kd: &KernelData, parts: &Parts, opts: &Options, nt: usize, target: impl Fn(usize) -> faer::MatRef<'a, f64>) -> Result<(Mat<f64>, Vec<SolveReport>)> {
    let (p, f) = (opts.past, opts.future);
    let l = target(0).nrows();
    let widest = if opts.method.is_opt() { p } else { p + f - 1 };
    let q = regressor_rows(kd, parts, widest, true);
    // The regressor, the SVD's copy and factors, and the q×q Gram matrix.
    let bytes = q.map(|q| 8 * (q as u64) * (3 * nt as u64 + q as u64));
    match (q, bytes) {
        (Some(q), Some(b)) if b <= opts.memory_limit => {
            let _ = q;
        }
        _ => {
            return Err(Error::TooBig {
                what: format!(
                    "the primal form with p = {p}{} ({} regressor rows × Ñ = {nt})",
                    if opts.method.is_opt() { String::new() } else { format!(", window up to p + f − 1 = {widest}") },
                    q.map_or("more than 2^64".to_string(), |q| q.to_string())
                ),
                bytes: bytes.unwrap_or(u64::MAX),
                limit: opts.memory_limit,
                hint: format!("use --form kernel (memory {} for Ñ = {nt})", human_bytes(8 * 3 * (nt as u64).pow(2))),
            });
        }
    }
    let state = build_regressor(kd, parts, p, nt, false);
    let state_block = |j: usize, part: usize| if part == 0 { state.blocks[j].0 } else { state.blocks[j].1 };
    let mut gkz = Mat::zeros(f * l, nt);
    let mut reports = Vec::new();
    // Block row i = Σ_j θ[:, first rows of the regression block of lag j − shift]
    // · (state block of lag j): the selected rows have scheduling index 1 in the
    // i latest (and the output equation's) factors, i.e. they are the leading
    // rows of the block (latest factor outermost), and mu^(1) = 1.
    let mut accumulate = |row: usize, theta: &Mat<f64>, reg: &Regressor, lags: std::ops::Range<usize>, shift: usize| {
        let mut out = gkz.as_mut().subrows_mut(row * l, l);
        for j in lags {
            for part in 0..2 {
                let sb = state_block(j, part);
                let rb = if part == 0 { reg.blocks[j - shift].0 } else { reg.blocks[j - shift].1 };
                let coef = theta.as_ref().subcols(rb.offset, sb.dim);
                out += coef * state.phi.as_ref().subrows(sb.offset, sb.dim);
            }
        }
    };
    if opts.method.is_opt() {
        let reg = build_regressor(kd, parts, p, nt, true);
        let sol = solve_primal(reg.phi.as_ref(), target(0), &opts.regularisation)?;
        for i in 0..f {
            accumulate(i, &sol.coefficients, &reg, i..p, i);
        }
        reports.push(sol.report);
    } else {
        for i in 0..f {
            let reg = build_regressor(kd, parts, p + i, nt, true);
            let sol = solve_primal(reg.phi.as_ref(), target(i), &opts.regularisation)?;
            accumulate(i, &sol.coefficients, &reg, 0..p, 0);
            reports.push(sol.report);
        }
    }
    Ok((gkz, reports))
}
