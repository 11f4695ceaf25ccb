//! Periodic-scheduling LPV identification (thesis chapter 3, Algorithms 3.1
//! and 3.2).
//!
//! 1. The window starts t (regressor z_t … z_{t+p-1}, state x_{t+p}) are
//!    grouped by phase (eq. 3.7–3.8): t mod π for periodic scheduling, or —
//!    for almost-periodic scheduling (§3.7.1) — the phase k whose template
//!    window µ_k … µ_{k+p+f-1} (taken from the first period) matches
//!    µ_t … µ_{t+p+f-1} within a tolerance.
//! 2. Each phase is an LTI ARX problem (3.9); Γ_k·K_k·Z_k is built by (3.10)
//!    (PBSID) or (3.11) (PBSIDopt, reusing the i = 0 solutions of phases
//!    k+1, k+2, …), and its SVD (3.12) gives the phase's states Z_k in the
//!    phase's own basis.
//! 3. Common basis: the regularised canonical-correlation problem of §3.4.2
//!    between U = blockdiag(U_k) and Θ = M Mᵀ (Theorem 3.2) or M itself
//!    (Theorem 3.1), with ν1, ν2 > 0.
//! 4. Optional refinement (`--basis refined`, or `auto`: the CCA candidates
//!    and both refinements are realised and the model that simulates the
//!    identification data best is kept): the intersection of Theorem 3.1 is not
//!    always n-dimensional (condition 3.19 fails for the §3.8.1 flapping
//!    system: with the exact observability matrices rank Θ = 60 and
//!    rank [Γ, Θ] = 76 for n π = 20, a 4-dimensional intersection), and then
//!    the canonical directions mix the phases' bases. The refinement starts
//!    from the CCA's transformations T_k and minimises, by Levenberg–Marquardt
//!    with variable projection, the misfit of the local periodic models
//!    (C'_k, D_k: y on Z_k, u; A'_k, B'_k, K'_k: Z_{k+1} on Z_k, u, ê) to
//!    model 3.1 in one basis: A'_k T_k = T_{k+1} A(µ_k), B'_k = T_{k+1} B(µ_k),
//!    K'_k = T_{k+1} K, C'_k T_k = C(µ_k) — the LPV matrices eliminated by
//!    least squares for every T. On exact data the true bases are the only
//!    zero of this misfit where the CCA alone is ambiguous. Beyond
//!    n²π = 500 unknowns (and as a further candidate below it) the same
//!    misfit is minimised jointly over T_1 … T_{π−1} (T_0 = I) and the LPV
//!    matrices by Levenberg–Marquardt with the analytic Jacobian of the
//!    bilinear residuals (`periodic_joint.rs`).
//! 5. The states, put in the common basis and interleaved in time, are
//!    realised with model (3.1): A, B, C, D varying, K constant — or the
//!    structure given (`--structure`, and `--constant-a` for a constant A),
//!    which the misfit of step 4 then uses too.

use super::{Basis, CcaForm, Checked, Projection};
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{KernelBackend, KernelData};
use crate::linalg::lstsq_rows;
use crate::model::Structure;
use crate::solve::SolveReport;
use faer::{Mat, MatRef, Side};
use rayon::prelude::*;

/// Largest q = l Σ_j m^j for which the explicit M of Theorem 3.1 is built.
pub const EXPLICIT_M_MAX_COLUMNS: usize = 20_000;

/// One phase: its window starts, the SVD of Γ_k·K_k·Z_k (f·l × columns),
/// and the inputs and outputs at its state times t + p.
#[derive(Clone, Debug)]
struct Phase {
    starts: Vec<usize>,
    u: Mat<f64>,
    s: Vec<f64>,
    v: Mat<f64>,
}

pub use crate::model::PeriodicReport;

/// The order-independent part of a periodic identification.
#[derive(Clone, Debug)]
pub(crate) struct PeriodicParts {
    period: usize,
    past: usize,
    phases: Vec<Phase>,
    /// Θ = M Mᵀ (Theorem 3.2) or M (Theorem 3.1), l·f·π rows.
    target: Mat<f64>,
    /// Scheduling at the state time of each phase's template: µ_{k+p}.
    sched: Vec<Vec<f64>>,
    /// Inputs and outputs (r + l rows) at each window start's state time.
    z_state: Mat<f64>,
    /// (phase, column) of each window start, if grouped.
    slot: Vec<Option<(usize, usize)>>,
    unassigned: usize,
    nu1: f64,
    nu2: f64,
    basis: Basis,
    inputs: usize,
    outputs: usize,
    feedthrough: bool,
    /// Which of A, B, C, K the common-basis misfit lets vary (the structure realised).
    varying: Structure,
}

/// The common-basis states of order n.
pub(crate) struct PeriodicStates {
    /// n × (assigned window starts): x_{t+p} in the common basis, in time order.
    pub states: Mat<f64>,
    /// The state time t + p of each column.
    pub times: Vec<usize>,
    pub report: PeriodicReport,
}

/// z_k = [u_k; y_k] at sample t.
fn z_at(data: &Dataset, t: usize, i: usize) -> f64 {
    let r = data.inputs();
    if i < r {
        data.u()[(i, t)]
    } else {
        data.y()[(i - r, t)]
    }
}

/// Groups the window starts 0..nt by phase. Periodic: t mod π, after
/// checking that the scheduling repeats. Almost periodic: nearest template
/// window within `tol` (max-abs over the p + f samples and all signals).
fn group(data: &Dataset, period: usize, window: usize, nt: usize, tol: Option<f64>) -> Result<(Vec<Vec<usize>>, usize)> {
    let mu = data.mu();
    let m = mu.nrows();
    let mut groups = vec![Vec::new(); period];
    let mut unassigned = 0;
    match tol {
        None => {
            for t in period..data.samples() {
                let t0 = t % period;
                for i in 0..m {
                    let (w, v) = (mu[(i, t)], mu[(i, t0)]);
                    if (w - v).abs() > 1e-9 * (1.0 + v.abs()) {
                        return Err(Error::param("period",
                            format!(
                                "the scheduling is not periodic with period {period}: {} is {w} at sample {t} but {v} at sample {t0} (for variable-speed data use `almost_periodic = TOL`)",
                                data.scheduling_names()[i]
                            ),
                        ));
                    }
                }
            }
            for t in 0..nt {
                groups[t % period].push(t);
            }
        }
        Some(tol) => {
            for t in 0..nt {
                let mut best: Option<(usize, f64)> = None;
                for k in 0..period {
                    let mut d = 0.0f64;
                    for s in 0..window {
                        for i in 0..m {
                            d = d.max((mu[(i, t + s)] - mu[(i, k + s)]).abs());
                        }
                        if d > tol {
                            break;
                        }
                    }
                    if d <= tol && best.is_none_or(|(_, b)| d < b) {
                        best = Some((k, d));
                    }
                }
                match best {
                    Some((k, _)) => groups[k].push(t),
                    None => unassigned += 1,
                }
            }
        }
    }
    Ok((groups, unassigned))
}

pub(super) fn project(data: &Dataset, opts: &Checked, backend: &dyn KernelBackend) -> Result<Projection> {
    let (p, f, l, r) = (opts.past, opts.future, data.outputs(), data.inputs());
    let period = opts.period.ok_or_else(|| Error::param("period", "the periodic methods need the scheduling period in samples"))?;
    if period == 0 {
        return Err(Error::param("period", "the period must be at least 1 sample"));
    }
    if data.scheduling() == 0 {
        return Err(Error::param("scheduling", "the periodic methods need the scheduling columns (for Θ and the realisation)"));
    }
    for (name, v) in [("nu1", opts.nu1), ("nu2", opts.nu2)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::param(name, format!("the CCA regularisation must be positive, got {v}")));
        }
    }
    if let Some(tol) = opts.almost_periodic {
        if !(tol.is_finite() && tol >= 0.0) {
            return Err(Error::param("almost_periodic", format!("the matching tolerance must be a finite number ≥ 0, got {tol}")));
        }
    }
    let nz = r + l;
    let widest = if opts.method.is_opt() { p } else { p + f - 1 };
    let q = widest * nz + if opts.feedthrough { r } else { 0 };
    // Every phase needs more columns than regressors (its ARX problem
    // overdetermined), and the data at least p + f + 1 periods.
    let periods_needed = (p + f + 1).max(q + 1);
    let nt = data.check_windows(
        p,
        f,
        periods_needed * period,
        &format!("the periodic methods need at least {periods_needed} periods of {period} samples (p + f + 1 = {}, and more than the {q} regressors of each phase's ARX problem)", p + f + 1),
    )?;
    let (starts, unassigned) = group(data, period, p + f, nt, opts.almost_periodic)?;
    for (k, g) in starts.iter().enumerate() {
        if g.len() < periods_needed {
            return Err(Error::param("almost_periodic",
                format!("phase {k} matched only {} window starts; each phase needs at least {periods_needed} (raise the tolerance, or record more data)", g.len()),
            ));
        }
    }

    // θ_{k,i} of (3.9) for phase k and regression i.
    let regress = |k: usize, i: usize| -> Result<(Mat<f64>, usize)> {
        let cols = &starts[k];
        let w = p + i;
        let rows = w * nz + if opts.feedthrough { r } else { 0 };
        let reg = Mat::from_fn(rows, cols.len(), |row, c| {
            let t = cols[c];
            if row < w * nz {
                z_at(data, t + row / nz, row % nz)
            } else {
                data.u()[(row - w * nz, t + w)]
            }
        });
        let y = Mat::from_fn(l, cols.len(), |o, c| data.y()[(o, cols[c] + w)]);
        let ls = lstsq_rows(reg.as_ref(), y.as_ref(), &format!("periodic ARX (3.9) of phase {k}"))?;
        Ok((ls.theta, ls.rank))
    };
    let mut reports = Vec::new();
    let first_rows: Vec<Mat<f64>> = if opts.method.is_opt() {
        (0..period)
            .map(|k| {
                let (theta, rank) = regress(k, 0)?;
                reports.push(SolveReport::least_squares(rank));
                Ok(theta)
            })
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    let mut phases = Vec::with_capacity(period);
    let mut gkz_all = Mat::zeros(f * l, nt);
    for (k, cols) in starts.iter().enumerate() {
        // Γ_k K_k (f·l × p·(r+l)), by (3.11) or (3.10).
        let mut gk = Mat::zeros(f * l, p * nz);
        for i in 0..f {
            if opts.method.is_opt() {
                // Block row i: [0 (i blocks), first p − i blocks of C K^p of phase k + i].
                let theta = &first_rows[(k + i) % period];
                gk.as_mut().submatrix_mut(i * l, i * nz, l, (p - i) * nz).copy_from(theta.as_ref().subcols(0, (p - i) * nz));
            } else {
                let (theta, rank) = regress(k, i)?;
                reports.push(SolveReport::least_squares(rank));
                gk.as_mut().submatrix_mut(i * l, 0, l, p * nz).copy_from(theta.as_ref().subcols(0, p * nz));
            }
        }
        let zk = Mat::from_fn(p * nz, cols.len(), |row, c| z_at(data, cols[c] + row / nz, row % nz));
        let gkz = &gk * &zk;
        for (c, &t) in cols.iter().enumerate() {
            gkz_all.as_mut().col_mut(t).copy_from(gkz.col(c));
        }
        let svd = gkz.thin_svd().map_err(|e| Error::decomposition(format!("SVD of Γ·K·Z of phase {k} (3.12)"), e))?;
        phases.push(Phase {
            starts: cols.clone(),
            u: svd.U().to_owned(),
            s: svd.S().column_vector().iter().copied().collect(),
            v: svd.V().to_owned(),
        });
    }
    let templates: Vec<usize> = (0..period).collect();
    let target = match opts.cca {
        CcaForm::Kernel if opts.constant_a() => theta_constant_a(data, &templates, p, f),
        CcaForm::Kernel => theta_kernel(data, backend, &templates, p, f)?,
        CcaForm::Explicit => explicit_m(data, &templates, p, f, opts.constant_a())?,
    };
    let sched: Vec<Vec<f64>> = (0..period).map(|k| (0..data.scheduling()).map(|i| data.mu()[(i, k + p)]).collect()).collect();
    let z_state = Mat::from_fn(nz, nt, |i, t| z_at(data, t + p, i));
    let mut slot = vec![None; nt];
    for (k, cols) in starts.iter().enumerate() {
        for (c, &t) in cols.iter().enumerate() {
            slot[t] = Some((k, c));
        }
    }
    // Singular values for order selection: the mean over the phases.
    let count = phases.iter().map(|ph| ph.s.len()).min().unwrap_or(0);
    let mean_s: Vec<f64> = (0..count).map(|j| phases.iter().map(|ph| ph.s[j]).sum::<f64>() / period as f64).collect();
    let parts = PeriodicParts {
        period,
        past: p,
        phases,
        target,
        sched,
        z_state,
        slot,
        unassigned,
        nu1: opts.nu1,
        nu2: opts.nu2,
        basis: opts.basis,
        inputs: r,
        outputs: l,
        feedthrough: opts.feedthrough,
        varying: opts.resolved_structure(),
    };
    Projection::periodic(gkz_all, mean_s, p, f, l, reports, parts)
}

/// Θ = M Mᵀ of Theorem 3.2 for the template windows starting at `templates`:
/// block (k, k'), row block j = 0..f-1: Π_{t=0}^{j} (µ_{k+p+t}ᵀ µ_{k'+p+t}) · I_l.
pub(crate) fn theta_kernel(data: &Dataset, backend: &dyn KernelBackend, templates: &[usize], p: usize, f: usize) -> Result<Mat<f64>> {
    let l = data.outputs();
    let pi = templates.len();
    let starts: Vec<usize> = templates.iter().map(|&k| k + p).collect();
    // The products run over the scheduling only: the kernel data need no signals.
    let products = backend.scheduling_products(&KernelData::new(data), &starts, f)?;
    let size = l * f * pi;
    let mut theta = Mat::zeros(size, size);
    for (j, prod) in products.iter().enumerate() {
        for k in 0..pi {
            for k2 in 0..pi {
                for o in 0..l {
                    theta[(k * f * l + j * l + o, k2 * f * l + j * l + o)] = prod[(k, k2)];
                }
            }
        }
    }
    Ok(theta)
}

/// Θ for a constant A: row block j of the observability is C(µ_{k+p+j}) A^j
/// = (µ_{k+p+j}ᵀ ⊗ I_l)[C_i A^j]_i, so block (k, k'), row block j, is
/// (µ_{k+p+j}ᵀ µ_{k'+p+j}) · I_l: one factor instead of j + 1. Computed
/// here on the CPU (l f π entries per row, one m-term dot product each).
pub(crate) fn theta_constant_a(data: &Dataset, templates: &[usize], p: usize, f: usize) -> Mat<f64> {
    let (l, m) = (data.outputs(), data.scheduling());
    let pi = templates.len();
    let mu = data.mu();
    let size = l * f * pi;
    let mut theta = Mat::zeros(size, size);
    for j in 0..f {
        for (k, &a) in templates.iter().enumerate() {
            for (k2, &b) in templates.iter().enumerate() {
                let dot: f64 = (0..m).map(|i| mu[(i, a + p + j)] * mu[(i, b + p + j)]).sum();
                for o in 0..l {
                    theta[(k * f * l + j * l + o, k2 * f * l + j * l + o)] = dot;
                }
            }
        }
    }
    theta
}

/// The explicit M of Theorem 3.1 / eq. (3.14): row block j of phase k is
/// (µ_{k+p} ⊗ … ⊗ µ_{k+p+j})ᵀ ⊗ I_l; q = l Σ_{j=1}^{f} m^j columns. With a
/// constant A, row block j is µ_{k+p+j}ᵀ ⊗ I_l (q = l f m).
pub(crate) fn explicit_m(data: &Dataset, templates: &[usize], p: usize, f: usize, constant_a: bool) -> Result<Mat<f64>> {
    let (l, m) = (data.outputs(), data.scheduling());
    if constant_a {
        let pi = templates.len();
        let mut out = Mat::zeros(l * f * pi, l * f * m);
        for (k, &a) in templates.iter().enumerate() {
            for j in 0..f {
                for i in 0..m {
                    for o in 0..l {
                        out[(k * f * l + j * l + o, j * m * l + i * l + o)] = data.mu()[(i, a + p + j)];
                    }
                }
            }
        }
        return Ok(out);
    }
    let mut q = 0usize;
    let mut offsets = Vec::with_capacity(f);
    let mut width = 1usize;
    for _ in 0..f {
        width = width.saturating_mul(m);
        offsets.push(q);
        q = q.saturating_add(width.saturating_mul(l));
    }
    if q > EXPLICIT_M_MAX_COLUMNS {
        return Err(Error::param("cca",
            format!(
                "the explicit M of Theorem 3.1 would have q = {q} columns (limit {EXPLICIT_M_MAX_COLUMNS}); use `cca = kernel` (Theorem 3.2)"
            ),
        ));
    }
    let pi = templates.len();
    let mut out = Mat::zeros(l * f * pi, q);
    for (k, &a) in templates.iter().enumerate() {
        let mut kron = vec![1.0];
        for j in 0..f {
            let mu_t: Vec<f64> = (0..m).map(|i| data.mu()[(i, a + p + j)]).collect();
            kron = kron.iter().flat_map(|&x| mu_t.iter().map(move |&y| x * y)).collect();
            for (c, &v) in kron.iter().enumerate() {
                for o in 0..l {
                    out[(k * f * l + j * l + o, offsets[j] + c * l + o)] = v;
                }
            }
        }
    }
    Ok(out)
}

/// Inverse of a lower-triangular Cholesky factor applied from the left: L⁻¹ B.
fn lower_solve(l: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut x = b.to_owned();
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(l, x.as_mut(), faer::Par::Seq);
    x
}

/// The local periodic models in the phases' own bases: for phase k,
/// y ≈ C'_k Z_k (+ D_k u) + ê and Z_{k+1} ≈ A'_k Z_k + B'_k u + K'_k ê.
struct LocalModels {
    a: Vec<Mat<f64>>,
    b: Vec<Mat<f64>>,
    k: Vec<Mat<f64>>,
    c: Vec<Mat<f64>>,
}

/// R − Q Q⁺ R (the least-squares residual of fitting R by Q·X), appended
/// column by column to `out`.
fn push_residual(out: &mut Vec<f64>, q: MatRef<'_, f64>, r: MatRef<'_, f64>) -> Result<()> {
    let ls = lstsq_rows(q.transpose(), r.transpose(), "common-basis refinement")?;
    let res = r.transpose() - &ls.theta * q.transpose();
    out.extend(res.col_iter().flat_map(|c| c.iter().copied().collect::<Vec<_>>()));
    Ok(())
}

impl PeriodicParts {
    fn local_states(&self, n: usize) -> Vec<Mat<f64>> {
        self.phases.iter().map(|ph| Mat::from_fn(n, ph.v.nrows(), |i, c| ph.s[i] * ph.v[(c, i)])).collect()
    }

    fn local_models(&self, z: &[Mat<f64>]) -> Result<LocalModels> {
        let (n, r, l, pi) = (z[0].nrows(), self.inputs, self.outputs, self.period);
        let mut out = LocalModels { a: vec![], b: vec![], k: vec![], c: vec![] };
        let mut e_power = vec![0.0; l];
        let mut e_count = 0usize;
        for (kk, ph) in self.phases.iter().enumerate() {
            // Transitions t → t + 1 with t + 1 grouped in phase k + 1.
            let pairs: Vec<(usize, usize)> = ph
                .starts
                .iter()
                .enumerate()
                .filter_map(|(c, &t)| match self.slot.get(t + 1).copied().flatten() {
                    Some((k1, c1)) if k1 == (kk + 1) % pi => Some((c, c1)),
                    _ => None,
                })
                .collect();
            if pairs.len() <= n + r + l {
                return Err(Error::param(
                    "almost_periodic",
                    format!(
                        "phase {kk} has only {} transitions into phase {}; the local model needs more than {}",
                        pairs.len(),
                        (kk + 1) % pi,
                        n + r + l
                    ),
                ));
            }
            // Output equation first (y = C'_k Z_k + D_k u + e), then the state
            // equation on the innovation estimate ê, as in the realisation:
            // regressing on y itself would be rank deficient on noise-free
            // data (y a linear function of Z_k and u) and leave A'_k undetermined.
            let cols = ph.starts.len();
            let rows = n + if self.feedthrough { r } else { 0 };
            let reg = Mat::from_fn(rows, cols, |i, c| if i < n { z[kk][(i, c)] } else { self.z_state[(i - n, ph.starts[c])] });
            let y = Mat::from_fn(l, cols, |o, c| self.z_state[(r + o, ph.starts[c])]);
            let cd = lstsq_rows(reg.as_ref(), y.as_ref(), &format!("local output equation of phase {kk}"))?.theta;
            let mut e_hat = &y - &cd * &reg;
            if e_hat.norm_l2() <= 1e-10 * y.norm_l2() {
                e_hat.fill(0.0);
            }
            for (o, p) in e_power.iter_mut().enumerate() {
                *p += e_hat.row(o).squared_norm_l2();
            }
            e_count += cols;
            let next = &z[(kk + 1) % pi];
            let reg = Mat::from_fn(n + r + l, pairs.len(), |i, j| {
                let (c, _) = pairs[j];
                if i < n {
                    z[kk][(i, c)]
                } else if i < n + r {
                    self.z_state[(i - n, ph.starts[c])]
                } else {
                    e_hat[(i - n - r, c)]
                }
            });
            let tgt = Mat::from_fn(n, pairs.len(), |i, j| next[(i, pairs[j].1)]);
            let abk = lstsq_rows(reg.as_ref(), tgt.as_ref(), &format!("local state equation of phase {kk}"))?.theta;
            out.a.push(abk.subcols(0, n).to_owned());
            out.b.push(abk.subcols(n, r).to_owned());
            out.k.push(abk.subcols(n + r, l).to_owned());
            out.c.push(cd.subcols(0, n).to_owned());
        }
        // K'_k's columns weighted by each innovation channel's RMS relative
        // to their mean: the misfit then measures K ê, the state change the
        // innovations cause, instead of gains on channels whose innovation
        // is (nearly) zero — noise-free outputs, where the gain is neither
        // determined nor of any effect (§3.9: generator speed and tower
        // velocities are measured without noise).
        let mean = e_power.iter().sum::<f64>() / (l * e_count.max(1)) as f64;
        if mean > 0.0 {
            let w: Vec<f64> = e_power.iter().map(|p| (p / e_count as f64 / mean).sqrt()).collect();
            for k in &mut out.k {
                for (j, wj) in w.iter().enumerate() {
                    k.as_mut().col_mut(j).iter_mut().for_each(|x| *x *= wj);
                }
            }
        }
        Ok(out)
    }

    /// Residual of the local models against one LPV model for the stacked
    /// transformations `t` (n π × n, orthonormalised first), the LPV
    /// matrices eliminated by least squares.
    fn misfit(&self, lm: &LocalModels, t: MatRef<'_, f64>) -> Result<Vec<f64>> {
        let (pi, n) = (self.period, t.ncols());
        let (r, l, m) = (self.inputs, self.outputs, self.sched[0].len());
        let t = orthonormal(t);
        let tk = |k: usize| t.as_ref().subrows((k % pi) * n, n);
        let mut res = Vec::new();
        let v = self.varying;
        // T_{k+1} Σ µ X^(i) (or T_{k+1} X for a constant X) as rows k·n …
        // of a regression on the stacked X parts.
        let q_next = |varying: bool| {
            let parts = if varying { m } else { 1 };
            Mat::from_fn(pi * n, parts * n, |row, col| {
                let (k, a) = (row / n, row % n);
                let (i, b) = (col / n, col % n);
                (if varying { self.sched[k][i] } else { 1.0 }) * tk(k + 1)[(a, b)]
            })
        };
        // A'_k T_k = T_{k+1} Σ µ A^(i);  B'_k = T_{k+1} B(µ_k);  K'_k = T_{k+1} K(µ_k).
        let mut ra = Mat::zeros(pi * n, n);
        let mut rb = Mat::zeros(pi * n, r);
        let mut rk = Mat::zeros(pi * n, l);
        for k in 0..pi {
            ra.as_mut().submatrix_mut(k * n, 0, n, n).copy_from(&lm.a[k] * tk(k));
            rb.as_mut().submatrix_mut(k * n, 0, n, r).copy_from(&lm.b[k]);
            rk.as_mut().submatrix_mut(k * n, 0, n, l).copy_from(&lm.k[k]);
        }
        push_residual(&mut res, q_next(v.a.varies()).as_ref(), ra.as_ref())?;
        push_residual(&mut res, q_next(v.b.varies()).as_ref(), rb.as_ref())?;
        push_residual(&mut res, q_next(v.k.varies()).as_ref(), rk.as_ref())?;
        // C'_k T_k = C(µ_k).
        let parts = if v.c.varies() { m } else { 1 };
        let qc = Mat::from_fn(pi * l, parts * l, |row, col| {
            if row % l == col % l {
                if v.c.varies() {
                    self.sched[row / l][col / l]
                } else {
                    1.0
                }
            } else {
                0.0
            }
        });
        let mut rc = Mat::zeros(pi * l, n);
        for k in 0..pi {
            rc.as_mut().submatrix_mut(k * l, 0, l, n).copy_from(&lm.c[k] * tk(k));
        }
        push_residual(&mut res, qc.as_ref(), rc.as_ref())?;
        Ok(res)
    }

    /// The regularised CCA of §3.4.2 by whitening with the Cholesky factors
    /// of UᵀU + ν1 I and TᵀT + ν2 I (T = Θ or M) and an SVD (the singular
    /// values are the canonical correlations). Returns φ (n π × n, stacking
    /// T_0 … T_{π-1}) and the 2n largest correlations.
    fn cca(&self, n: usize, subset: &[usize]) -> Result<(Mat<f64>, Vec<f64>)> {
        let (pi, fl) = (self.period, self.phases[0].u.nrows());
        let mut u = Mat::zeros(fl * pi, n * pi);
        for (k, ph) in self.phases.iter().enumerate() {
            u.as_mut().submatrix_mut(k * fl, k * n, fl, n).copy_from(ph.u.as_ref().subcols(0, n));
        }
        let mut cuu = u.transpose() * &u;
        for i in 0..cuu.nrows() {
            cuu[(i, i)] += self.nu1;
        }
        let mut ctt = self.target.transpose() * &self.target;
        for i in 0..ctt.nrows() {
            ctt[(i, i)] += self.nu2;
        }
        let lu = cuu.llt(Side::Lower).map_err(|e| Error::decomposition("Cholesky of UᵀU + ν1 I (CCA)", e))?;
        let lt = ctt.llt(Side::Lower).map_err(|e| Error::decomposition("Cholesky of ΘᵀΘ + ν2 I (CCA); raise `nu2`", e))?;
        let cut = u.transpose() * &self.target;
        let a = lower_solve(lu.L(), cut.as_ref());
        let k = lower_solve(lt.L(), a.transpose()).transpose().to_owned();
        let svd = k.thin_svd().map_err(|e| Error::decomposition("SVD of the whitened CCA matrix", e))?;
        let corr: Vec<f64> = svd.S().column_vector().iter().take(2 * n).copied().collect();
        let mut phi = Mat::from_fn(svd.U().nrows(), subset.len(), |i, j| svd.U()[(i, subset[j])]);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(lu.L().transpose(), phi.as_mut(), faer::Par::Seq);
        Ok((phi, corr))
    }

    /// The common-basis states for order n: the CCA basis (`--basis cca`),
    /// or the refined one — by Levenberg–Marquardt on T alone where n²π is
    /// small enough, jointly on T and the LPV matrices beyond.
    pub(crate) fn states(&self, n: usize) -> Result<PeriodicStates> {
        let refine = match self.basis {
            Basis::Cca => Refine::No,
            _ if n * n * self.period <= LM_MAX_UNKNOWNS => Refine::Lm,
            _ => Refine::Joint,
        };
        self.states_from(n, refine, &(0..n).collect::<Vec<_>>())
    }

    /// Whether [`Basis::Auto`] asks for both bases to be realised and compared.
    pub(crate) fn compare_bases(&self) -> bool {
        self.basis == Basis::Auto
    }

    /// With `--basis auto`, the other candidates, each with its name: the
    /// CCA basis from n of the n + 1 leading canonical directions (each of
    /// the n leading ones left out in turn; where the intersection is larger
    /// than n the n-th and (n+1)-th correlations are both near 1 and the
    /// leading n need not be the right ones), unrefined; and, where the
    /// primary refinement was Levenberg–Marquardt on T alone, the joint one
    /// (the two minimise the misfit in different gauges and reach different
    /// minima: on §3.8.2 the joint gauge T_0 = I gave mean VAF 99.8 % where
    /// LM on the orthonormalised T gave 95 %, on §3.8.1 the reverse).
    pub(crate) fn alternatives(&self, n: usize) -> Vec<(String, Result<PeriodicStates>)> {
        let leading: Vec<usize> = (0..n).collect();
        let mut out = vec![("cca".to_string(), self.states_from(n, Refine::No, &leading))];
        let dirs = self.phases[0].u.ncols().min(self.target.ncols()).min(n * self.period);
        if dirs > n {
            for skip in 0..n {
                let subset: Vec<usize> = (0..=n).filter(|&j| j != skip).collect();
                out.push((format!("cca without canonical direction {}", skip + 1), self.states_from(n, Refine::No, &subset)));
            }
        }
        if n * n * self.period <= LM_MAX_UNKNOWNS {
            out.push((JOINT_NAME.to_string(), self.states_from(n, Refine::Joint, &leading)));
        }
        out
    }

    fn states_from(&self, n: usize, refine: Refine, subset: &[usize]) -> Result<PeriodicStates> {
        let pi = self.period;
        if let Some((k, ph)) = self.phases.iter().enumerate().find(|(_, ph)| ph.s.len() < n) {
            return Err(Error::param("order", format!("order {n} exceeds the {} singular values of phase {k}", ph.s.len())));
        }
        let z = self.local_states(n);
        let (phi, corr) = self.cca(n, subset)?;
        let lm = self.local_models(&z)?;
        let scale = {
            let norm = |v: &[Mat<f64>]| v.iter().map(|x| x.squared_norm_l2()).sum::<f64>();
            // The misfit's natural size: the local models themselves.
            (norm(&lm.a) + norm(&lm.b) + norm(&lm.k) + norm(&lm.c)).sqrt().max(f64::MIN_POSITIVE)
        };
        let cost = |t: MatRef<'_, f64>| -> Result<f64> { Ok(self.misfit(&lm, t)?.iter().map(|x| x * x).sum::<f64>().sqrt() / scale) };
        let misfit_cca = cost(phi.as_ref())?;
        let mut t = orthonormal(phi.as_ref());
        let mut misfit_refined = misfit_cca;
        let local = super::periodic_joint::Local { a: &lm.a, b: &lm.b, k: &lm.k, c: &lm.c, sched: &self.sched, varying: self.varying };
        // Per-phase transformations T_0 … T_{π−1} stacked into one nπ × n matrix.
        let stack = |t: &[Mat<f64>]| Mat::from_fn(n * pi, n, |i, j| t[i / n][(i % n, j)]);
        if refine == Refine::Lm {
            // Several starts, as the misfit has local minima: the CCA basis,
            // and fixed combinations of the 2n leading canonical directions
            // (each n of the n + 1 leading ones; then a deterministic
            // pseudo-random mix of all 2n). The lowest misfit wins.
            let wide: Vec<usize> = (0..(2 * n).min(self.phases[0].u.ncols().min(n * pi))).collect();
            let (all, _) = self.cca(n, &wide)?;
            let mut starts = vec![phi.clone()];
            for skip in 0..n.min(wide.len().saturating_sub(n)) {
                let cols: Vec<usize> = (0..=n).filter(|&j| j != skip).collect();
                starts.push(Mat::from_fn(all.nrows(), n, |i, j| all[(i, cols[j])]));
            }
            starts.extend(canonical_mixes(&all, n, 4));
            if !self.varying.a.varies() {
                if let Ok(s) = local.monodromy_start() {
                    starts.push(stack(&s));
                }
            }
            for start in starts {
                let refined = levenberg_marquardt(|g| self.misfit(&lm, g), orthonormal(start.as_ref()).as_ref())?;
                let c = cost(refined.as_ref())?;
                if c < misfit_refined {
                    t = orthonormal(refined.as_ref());
                    misfit_refined = c;
                }
            }
        }
        if refine == Refine::Joint {
            // Joint Levenberg–Marquardt (periodic_joint.rs) from the CCA basis,
            // from the start that takes C and K as nearly constant and, for a
            // constant A, from the monodromy matrix's π-th root.
            let split = |s: &Mat<f64>| (0..pi).map(|k| s.as_ref().subrows(k * n, n).to_owned()).collect::<Vec<_>>();
            let mut starts = vec![split(&phi)];
            if let Ok(s) = local.output_start() {
                starts.push(s);
            }
            let monodromy = if self.varying.a.varies() { None } else { local.monodromy_start().ok() };
            let have_monodromy = monodromy.is_some();
            starts.extend(monodromy);
            if n * n * pi > LM_MAX_UNKNOWNS && !have_monodromy {
                // As the primary refinement without the monodromy start: also
                // fixed pseudo-random mixes of the 3n leading canonical
                // directions. On the §3.9 turbine (solved with a constant A,
                // where the monodromy start is the one that reaches the noise
                // floor) the CCA and output starts ended in a wrong basin in
                // about half the runs, and two of four mixes fixed run 1.
                let wide: Vec<usize> = (0..(3 * n).min(self.phases[0].u.ncols().min(n * pi))).collect();
                let (all, _) = self.cca(n, &wide)?;
                starts.extend(canonical_mixes(&all, n, JOINT_EXTRA_STARTS).iter().map(split));
            }
            for start in starts {
                let Ok(refined) = local.refine_joint(&start, JOINT_RELATIVE_DECREASE, JOINT_MAX_ITERATIONS) else { continue };
                let stacked = stack(&refined);
                let c = cost(stacked.as_ref())?;
                if c < misfit_refined {
                    t = orthonormal(stacked.as_ref());
                    misfit_refined = c;
                }
            }
        }
        let mut states = Mat::zeros(n, 0);
        let mut per_phase = Vec::with_capacity(pi);
        for (kk, zk) in z.iter().enumerate() {
            let tk = t.as_ref().subrows(kk * n, n).to_owned();
            let sv = tk.singular_values().map_err(|e| Error::decomposition("SVD of a common-basis transformation", e))?;
            if sv.is_empty() || !(sv[sv.len() - 1] > 1e-10 * sv[0]) {
                return Err(Error::Numerical(format!(
                    "the common-basis transformation of phase {kk} is singular: the intersection is not determined (try a larger `nu2`)"
                )));
            }
            use faer::prelude::*;
            per_phase.push(tk.partial_piv_lu().solve(zk));
        }
        let times: Vec<usize> = (0..self.slot.len()).filter(|&t| self.slot[t].is_some()).collect();
        states.resize_with(n, times.len(), |_, _| 0.0);
        for (j, &t) in times.iter().enumerate() {
            let (k, c) = self.slot[t].expect("filtered");
            states.as_mut().col_mut(j).copy_from(per_phase[k].col(c));
        }
        let report = PeriodicReport {
            groups: self.phases.iter().map(|ph| ph.starts.len()).collect(),
            unassigned: self.unassigned,
            canonical_correlations: corr,
            misfit_cca,
            misfit_refined,
            chosen: match refine {
                _ if misfit_refined >= misfit_cca => "cca",
                Refine::Joint => JOINT_NAME,
                _ => "refined",
            }
            .to_string(),
        };
        Ok(PeriodicStates { states, times: times.iter().map(|t| t + self.past).collect(), report })
    }
}

/// `count` fixed pseudo-random mixes (I + uniform(−½, ½), xorshift from a
/// fixed seed, so every run gets the same ones) of the canonical directions
/// `all` (n π × d), n columns each: refinement starts beyond the CCA basis.
fn canonical_mixes(all: &Mat<f64>, n: usize, count: usize) -> Vec<Mat<f64>> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..count)
        .map(|_| {
            let mix = Mat::from_fn(all.ncols(), n, |i, j| if i == j { 1.0 } else { 0.0 } + next());
            all * &mix
        })
        .collect()
}

/// Which refinement of the CCA basis a candidate gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Refine {
    No,
    Lm,
    Joint,
}

/// The name of the joint refinement's basis in reports and `basis_chosen`.
const JOINT_NAME: &str = "refined (joint Levenberg-Marquardt)";

/// Q of a thin QR: an orthonormal basis of the columns (the misfit is
/// invariant to T → T S, so only the column space matters; this fixes scale).
fn orthonormal(t: MatRef<'_, f64>) -> Mat<f64> {
    t.qr().compute_thin_Q()
}

/// Levenberg–Marquardt stops when one accepted step lowers the squared
/// misfit by less than this fraction: the misfit is a statistic of noisy
/// local models, and on the §3.8.1/§3.8.2 data the seventh digit is reached
/// after 20–40 iterations while the 1e-12 criterion used before ran a
/// further 100+ iterations without changing the chosen model.
const LM_RELATIVE_DECREASE: f64 = 1e-8;

/// Iteration cap of the Levenberg–Marquardt refinement.
const LM_MAX_ITERATIONS: usize = 150;

/// Beyond this many unknowns (n²π) the refinement is the joint one instead
/// of Levenberg–Marquardt on T alone, whose forward-difference
/// Jacobian costs n²π misfit evaluations per iteration (§3.8.1: 40, §3.8.2:
/// 162, the §3.9 wind turbine: 1715).
const LM_MAX_UNKNOWNS: usize = 500;

/// The joint Levenberg–Marquardt stops when an accepted step lowers the
/// squared misfit by less than this fraction.
const JOINT_RELATIVE_DECREASE: f64 = 1e-10;
/// Iteration cap of the joint refinement: each iteration assembles and
/// factors the normal equations of (π − 1) n² + LPV unknowns (§3.9: 1 936,
/// ~0.3 s); on the §3.9 turbine the misfit is within 1 % of its floor
/// after ~60 iterations.
const JOINT_MAX_ITERATIONS: usize = 100;

/// Extra starts of the joint refinement where it is the primary one.
const JOINT_EXTRA_STARTS: usize = 4;

/// Levenberg–Marquardt on the stacked transformations (forward-difference
/// Jacobian; the problem has n²π unknowns, a few hundred at most).
fn levenberg_marquardt(residual: impl Fn(MatRef<'_, f64>) -> Result<Vec<f64>> + Sync, start: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let (rows, cols) = (start.nrows(), start.ncols());
    let np = rows * cols;
    let mut g = start.to_owned();
    let mut r = residual(g.as_ref())?;
    let sq = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
    let mut cost = sq(&r);
    let mut lambda = 1e-3;
    for _ in 0..LM_MAX_ITERATIONS {
        if cost == 0.0 {
            break;
        }
        // The forward differences are independent: one per unknown, in parallel.
        let columns: Vec<Vec<f64>> = (0..np)
            .into_par_iter()
            .map(|p| {
                let (i, j) = (p % rows, p / rows);
                let h = 1e-7 * (1.0 + g[(i, j)].abs());
                let mut gp = g.clone();
                gp[(i, j)] += h;
                Ok(residual(gp.as_ref())?.iter().zip(&r).map(|(a, b)| (a - b) / h).collect())
            })
            .collect::<Result<_>>()?;
        let jac = Mat::from_fn(r.len(), np, |row, p| columns[p][row]);
        let jtj = jac.transpose() * &jac;
        let rv = Mat::from_fn(r.len(), 1, |i, _| r[i]);
        let jtr = jac.transpose() * &rv;
        let mut improved = false;
        while lambda < 1e12 {
            let mut lhs = jtj.clone();
            for d in 0..np {
                lhs[(d, d)] += lambda * jtj[(d, d)].max(1e-12);
            }
            let Ok(chol) = lhs.llt(Side::Lower) else {
                lambda *= 10.0;
                continue;
            };
            use faer::prelude::*;
            let step = chol.solve(&jtr);
            let gn = Mat::from_fn(rows, cols, |i, j| g[(i, j)] - step[(j * rows + i, 0)]);
            let rn = residual(gn.as_ref())?;
            let cn = sq(&rn);
            if cn < cost {
                let rel = (cost - cn) / cost;
                g = orthonormal(gn.as_ref());
                r = residual(g.as_ref())?;
                cost = sq(&r);
                lambda = (lambda / 3.0).max(1e-12);
                improved = rel > LM_RELATIVE_DECREASE;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    Ok(g)
}
