//! Periodic-scheduling LPV identification (thesis chapter 3, Algorithms 3.1
//! and 3.2). This file holds the projection; the steps below live in
//! `grouping.rs` (1), `theta.rs` (Θ and M of step 3), `cca.rs` (3),
//! `local.rs` (the local models and their misfit, step 4), `basis.rs` (the
//! candidates and the refinement on T, step 4), `joint.rs` (the joint
//! refinement) and `monodromy.rs` (the constant-A start).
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
//!    bilinear residuals (`joint.rs`).
//! 5. The states, put in the common basis and interleaved in time, are
//!    realised with model (3.1): A, B, C, D varying, K constant — or the
//!    structure given (`--structure`, and `--constant-a` for a constant A),
//!    which the misfit of step 4 then uses too.

mod basis;
mod cca;
mod family;
mod grouping;
mod joint;
mod local;
mod misfit;
mod monodromy;
mod theta;

use super::params::{Basis, CcaForm, PeriodicChecked};
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::KernelBackend;
use crate::linalg::nested_lstsq;
use crate::model::{BasisQuality, Structure};
use crate::solve::SolveReport;
use faer::Mat;
use grouping::group;
use rayon::prelude::*;
pub use theta::EXPLICIT_M_MAX_COLUMNS;
use theta::{explicit_m, theta_constant_a, theta_kernel};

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
    /// Θ = M Mᵀ (Theorem 3.2) or M (Theorem 3.1), whitened on the right
    /// for the CCA (`cca.rs`), and its number of columns.
    whitened: cca::Whitened,
    target_cols: usize,
    /// Scheduling at the state time of each phase's template: µ_{k+p}.
    sched: Vec<Vec<f64>>,
    /// Inputs and outputs (r + l rows) at each window start's state time.
    z_state: Mat<f64>,
    /// (phase, column) of each window start, if grouped.
    slot: Vec<Option<(usize, usize)>>,
    unassigned: usize,
    nu1: f64,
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
    /// The report, its quality still `None` (the realisation completes it
    /// from `findings`).
    pub report: PeriodicReport,
    pub findings: BasisFindings,
}

/// The primary candidate basis's states and the other candidates, named.
pub(crate) type PeriodicCandidates = (PeriodicStates, Vec<(String, Result<PeriodicStates>)>);

/// Per output, the VAF [%] the innovation alone leaves attainable on the
/// data y: 100 (1 − σ̂²_e / var y), 0 for a constant output.
fn attainable_fit(y: faer::MatRef<'_, f64>, innovation_variance: &[f64]) -> Vec<f64> {
    (0..y.nrows())
        .map(|o| {
            let row = y.row(o);
            let mean = row.iter().sum::<f64>() / row.ncols().max(1) as f64;
            let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / row.ncols().max(1) as f64;
            let e = innovation_variance.get(o).copied().unwrap_or(0.0);
            if var > 0.0 {
                100.0 * (1.0 - e / var).max(0.0)
            } else {
                0.0
            }
        })
        .collect()
}

impl PeriodicParts {
    /// The identified model's one-period transition radius along the
    /// phases' scheduling µ_{k+p}, k = 0 … π − 1.
    pub(crate) fn model_transition_radius(&self, model: &crate::model::LpvModel) -> Result<f64> {
        model.transition_radius(&self.sched)
    }
}

/// A stable model whose simulation on the identification data reaches less
/// than this share of the attainable fit on some output makes the basis
/// doubtful. The share is roughly the validation VAF to expect: on §3.8.1
/// at 10 dB (100 runs, seed 5) the runs below 90 % validation VAF fit the
/// identification data at 84–90 % of the attainable fit, the others at
/// 92 % and more; a wrong basis fits at 0–60 %.
pub(crate) const DOUBT_FIT_SHARE: f64 = 0.92;

/// The one-period transition radius below which open-loop simulation is a
/// fair test of a model (§3.8.1: 0.02, §3.8.2: 0.001).
pub(crate) const CONTRACTING_RADIUS: f64 = 0.95;

/// The largest difference between the model's one-period transition
/// radius and the local models' that passes: the two estimate the same
/// spectral radius, from the realised model and from the phases' own fits.
pub(crate) const RADIUS_MISMATCH: f64 = 0.1;

/// How `--basis auto` ranks a candidate basis's model (higher is better,
/// compared as a pair). First whether its one-period transition radius
/// agrees with the local models' (within [`RADIUS_MISMATCH`]). Then, where
/// the data's transition contracts clearly (local radius ≤
/// [`CONTRACTING_RADIUS`]), the mean simulation VAF on the identification
/// data; where it does not (the §3.9 rotor integrator, closed loop), open-
/// loop simulation says nothing about the model (every candidate fits the
/// tower velocities at 0 %), so the lower misfit of the local models wins.
/// Ranking by simulation alone there chose a CCA candidate with radius
/// 0.000 against the data's 1.012 on §3.9 seed 1 run 0 (0 % VAF in closed
/// loop on three outputs).
pub(crate) fn candidate_rank(local_radius: Option<f64>, model_radius: Option<f64>, mean_fit: f64, misfit: f64) -> (bool, f64) {
    let (rl, rm) = (local_radius.unwrap_or(f64::NAN), model_radius.unwrap_or(f64::NAN));
    let consistent = (rm - rl).abs() <= RADIUS_MISMATCH;
    let score = if rl <= CONTRACTING_RADIUS { mean_fit } else { -misfit };
    (consistent, if score.is_nan() { f64::NEG_INFINITY } else { score })
}

/// What the quality checks find doubtful about a periodic model's basis,
/// one phrase each (empty: nothing). The misfit's ratio to its noise floor
/// is reported but not judged: the floor leaves out the phases' state
/// errors, and right bases sit at 1.7× (§3.9) to 21× (§3.8.2) of it.
///
/// Three checks are judged. The model's one-period transition radius must
/// agree with the local models' within [`RADIUS_MISMATCH`], at any radius.
/// The other two need the data's one-period transition to contract clearly
/// (radius of the local models' ≤ [`CONTRACTING_RADIUS`]): the model must
/// be stable over one period, and its simulation must fit the
/// identification data. With a (near) integrator, as the §3.9 rotor's
/// (radius 1.00–1.01), open-loop simulation of closed-loop data says
/// nothing about the basis.
pub(crate) fn doubts(q: &crate::model::BasisQuality) -> Vec<String> {
    let mut out = Vec::new();
    let (rm, rl) = (q.model_transition_radius.unwrap_or(f64::NAN), q.local_transition_radius.unwrap_or(f64::NAN));
    // The model's one-period transition against the data's own (the local
    // models', basis-free), judged at any radius: a right basis reproduces
    // it (§3.9: 1.011 against 1.012, §3.8.2: 0.0010 against 0.0010).
    if (rm - rl).abs() > RADIUS_MISMATCH {
        out.push(format!("the model's one-period transition radius {rm:.3} differs from the local models' {rl:.3}"));
    }
    if !(rl <= CONTRACTING_RADIUS) {
        return out;
    }
    if !(rm < 1.0) && out.is_empty() {
        out.push(format!("the model is unstable over one period (spectral radius {rm:.3}) where the local models are stable ({rl:.3})"));
    }
    if rm <= CONTRACTING_RADIUS {
        for (o, (fit, att)) in q.identification_fit.iter().zip(&q.attainable_fit).enumerate() {
            if !(*fit >= DOUBT_FIT_SHARE * att) {
                out.push(format!("output {} simulates the identification data at {fit:.1} % VAF of an attainable {att:.1} %", o + 1));
            }
        }
    }
    out
}

/// What the search for a basis finds, before the model is realised: the
/// half of [`BasisQuality`] that does not need the model
/// ([`BasisFindings::into_quality`] adds the other).
#[derive(Clone, Debug)]
pub(crate) struct BasisFindings {
    pub(super) noise_floor: f64,
    pub(super) start_misfits: Vec<Option<f64>>,
    pub(super) starts_skipped: usize,
    pub(crate) local_transition_radius: Option<f64>,
    pub(super) innovation_variance: Vec<f64>,
    pub(super) transformation_condition: f64,
    pub(super) phases_left_out: Vec<usize>,
}

impl BasisFindings {
    /// The quality report of the model realised in this basis: its
    /// one-period transition radius and its simulation fit on the
    /// identification data `y`, against the fit attainable there; the
    /// doubts follow.
    pub(crate) fn into_quality(
        self,
        model_transition_radius: Option<f64>,
        identification_fit: Vec<f64>,
        y: faer::MatRef<'_, f64>,
    ) -> BasisQuality {
        let attainable_fit = attainable_fit(y, &self.innovation_variance);
        let mut q = BasisQuality {
            noise_floor: self.noise_floor,
            start_misfits: self.start_misfits,
            transformation_condition: self.transformation_condition,
            phases_left_out: self.phases_left_out,
            starts_skipped: self.starts_skipped,
            local_transition_radius: self.local_transition_radius,
            model_transition_radius,
            innovation_variance: self.innovation_variance,
            identification_fit,
            attainable_fit,
            doubts: Vec::new(),
        };
        q.doubts = doubts(&q);
        q
    }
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

/// What the periodic projection hands the pipeline: Γ·K·Z0 with the
/// phases interleaved in time (each column in its phase's basis), the mean
/// of the phases' singular values, the regressions' reports and the
/// order-independent parts the common basis needs.
pub(crate) struct Projected {
    pub gamma_k_z0: Mat<f64>,
    pub s: Vec<f64>,
    pub reports: Vec<SolveReport>,
    pub parts: PeriodicParts,
}

/// Checks that `data` hold enough periods for every phase's ARX problem
/// (more window starts per phase than its q regressors, and at least
/// p + f + 1 periods), and returns the window count. The message names the
/// largest period that would fit, and says when the period is longer than
/// the data themselves. Also returns the periods each phase needs.
pub(crate) fn check_periods(data: &Dataset, opts: &PeriodicChecked) -> Result<(usize, usize)> {
    let (p, f, l, r) = (opts.past(), opts.future(), data.outputs(), data.inputs());
    let period = opts.period();
    let widest = if opts.method().is_opt() { p } else { p + f - 1 };
    let q = widest * (r + l) + if opts.windows.feedthrough { r } else { 0 };
    // Every phase needs more columns than regressors (its ARX problem
    // overdetermined), and the data at least p + f + 1 periods.
    let periods_needed = (p + f + 1).max(q + 1);
    let samples = data.samples();
    let longest = (samples + 1).saturating_sub(p + f) / periods_needed;
    let fits =
        if longest == 0 { "no period fits these windows".to_string() } else { format!("a period of at most {longest} fits these data") };
    let longer = if period >= samples { format!("the period {period} is longer than the data; ") } else { String::new() };
    data.check_windows(
        p,
        f,
        periods_needed * period,
        &format!("{longer}the periodic methods need at least {periods_needed} periods of {period} samples (p + f + 1 = {}, and more than the {q} regressors of each phase's ARX problem); {fits}", p + f + 1),
    )
    .map(|nt| (nt, periods_needed))
}

pub(crate) fn project(data: &Dataset, opts: &PeriodicChecked, backend: &dyn KernelBackend) -> Result<Projected> {
    let (p, f, l, r) = (opts.past(), opts.future(), data.outputs(), data.inputs());
    let period = opts.period();
    if data.scheduling() == 0 {
        return Err(Error::param("scheduling", "the periodic methods need the scheduling columns (for Θ and the realisation)"));
    }
    let nz = r + l;
    let (_, periods_needed) = check_periods(data, opts)?;
    // The columns are indexed by window start in the joined record: for
    // several experiments, the starts of windows across a joint belong to
    // no phase (like the unmatched starts of almost-periodic grouping).
    let columns = data.window_columns(p, f);
    let nt = columns.last().map_or(0, |r| r.end);
    let (starts, unassigned) = group(data, period, p + f, &columns, opts.almost_periodic)?;
    for (k, g) in starts.iter().enumerate() {
        if g.len() < periods_needed {
            let (name, remedy) = match opts.almost_periodic {
                Some(_) => ("almost_periodic", "raise the tolerance, or record more data"),
                None => ("period", "record more data, or longer experiments"),
            };
            return Err(Error::param(
                name,
                format!("phase {k} matched only {} window starts; each phase needs at least {periods_needed} ({remedy})", g.len()),
            ));
        }
    }

    let thetas = phase_regressions(data, opts, &starts)?;
    let reports: Vec<SolveReport> = thetas.iter().flat_map(|th| th.iter().map(|(_, rank)| SolveReport::least_squares(*rank))).collect();
    let (gkz_all, phases) = phase_projections(data, opts, &starts, &thetas, nt)?;
    // Each phase's template window: its first window start (k itself in a
    // single record); almost-periodic grouping matched against 0..π.
    let templates: Vec<usize> = match opts.almost_periodic {
        None => starts.iter().map(|g| g[0]).collect(),
        Some(_) => (0..period).collect(),
    };
    let target = match opts.cca {
        CcaForm::Kernel if opts.constant_a() => theta_constant_a(data, &templates, p, f),
        CcaForm::Kernel => theta_kernel(data, backend, &templates, p, f)?,
        CcaForm::Explicit => explicit_m(data, &templates, p, f, opts.constant_a())?,
    };
    let sched: Vec<Vec<f64>> = templates.iter().map(|&k| (0..data.scheduling()).map(|i| data.mu()[(i, k + p)]).collect()).collect();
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
        whitened: cca::Whitened::new(&target, opts.nu2)?,
        target_cols: target.ncols(),
        sched,
        z_state,
        slot,
        unassigned,
        nu1: opts.nu1,
        basis: opts.basis,
        inputs: r,
        outputs: l,
        feedthrough: opts.windows.feedthrough,
        varying: opts.resolved_structure(),
    };
    Ok(Projected { gamma_k_z0: gkz_all, s: mean_s, reports, parts })
}

/// One phase's θ_{k,i} of (3.9), i = 0 … (1 or f) − 1, each with its rank.
type PhaseThetas = Vec<(Mat<f64>, usize)>;

/// θ_{k,i} of (3.9) for every phase k (the phases in parallel, collected in
/// phase order) with each regression's numerical rank.
fn phase_regressions(data: &Dataset, opts: &PeriodicChecked, starts: &[Vec<usize>]) -> Result<Vec<PhaseThetas>> {
    let (p, f, l, r) = (opts.past(), opts.future(), data.outputs(), data.inputs());
    let (nz, period) = (r + l, opts.period());
    // θ_{k,i} of (3.9) for phase k, all i at once: regression i regresses
    // y_{t+p+i} on z_t … z_{t+p+i-1} (and u_{t+p+i} with feed-through), a
    // prefix of the phase's window rows z_t … z_{t+p+f-1} followed by its
    // target, so one QR of those rows serves the f regressions
    // (`nested_lstsq`). PBSIDopt needs i = 0 only.
    let count = if opts.method().is_opt() { 1 } else { f };
    let fd = if opts.windows.feedthrough { r } else { 0 };
    let regress = |k: usize| -> Result<Vec<(Mat<f64>, usize)>> {
        let cols = &starts[k];
        let at = Mat::from_fn(cols.len(), (p + count) * nz, |c, row| z_at(data, cols[c] + row / nz, row % nz));
        let problems: Vec<_> = (0..count).map(|i| ((p + i) * nz + fd, (p + i) * nz + r..(p + i) * nz + r + l)).collect();
        let ls = nested_lstsq(at.as_ref(), &problems, &format!("periodic ARX (3.9) of phase {k}"))?;
        Ok(ls.into_iter().map(|ls| (ls.theta, ls.rank)).collect())
    };
    // The phases are independent: in parallel, collected in phase order (so
    // the result does not depend on the number of threads).
    (0..period).into_par_iter().map(regress).collect()
}

/// Each phase's Γ_k·K_k·Z_k by (3.11) or (3.10) and its SVD (the phases in
/// parallel), and all of them interleaved in time (f·l × Ñ).
fn phase_projections(
    data: &Dataset,
    opts: &PeriodicChecked,
    starts: &[Vec<usize>],
    thetas: &[PhaseThetas],
    nt: usize,
) -> Result<(Mat<f64>, Vec<Phase>)> {
    let (p, f, l, r) = (opts.past(), opts.future(), data.outputs(), data.inputs());
    let (nz, period) = (r + l, opts.period());
    let mut gkz_all = Mat::zeros(f * l, nt);
    let phases: Vec<Phase> = (0..period)
        .into_par_iter()
        .map(|k| {
            let cols = &starts[k];
            // Γ_k K_k (f·l × p·(r+l)), by (3.11) or (3.10).
            let mut gk = Mat::zeros(f * l, p * nz);
            for i in 0..f {
                if opts.method().is_opt() {
                    // Block row i: [0 (i blocks), first p − i blocks of C K^p of phase k + i].
                    let theta = &thetas[(k + i) % period][0].0;
                    gk.as_mut().submatrix_mut(i * l, i * nz, l, (p - i) * nz).copy_from(theta.as_ref().subcols(0, (p - i) * nz));
                } else {
                    gk.as_mut().submatrix_mut(i * l, 0, l, p * nz).copy_from(thetas[k][i].0.as_ref().subcols(0, p * nz));
                }
            }
            let zk = Mat::from_fn(p * nz, cols.len(), |row, c| z_at(data, cols[c] + row / nz, row % nz));
            let gkz = &gk * &zk;
            let svd = crate::linalg::thin_svd_checked(gkz.as_ref())
                .map_err(|e| Error::decomposition(format!("SVD of Γ·K·Z of phase {k} (3.12)"), e))?;
            Ok((gkz, svd))
        })
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .zip(starts)
        .map(|((gkz, svd), cols)| {
            for (c, &t) in cols.iter().enumerate() {
                gkz_all.as_mut().col_mut(t).copy_from(gkz.col(c));
            }
            let (u, s, v) = svd;
            Phase { starts: cols.clone(), u, s, v }
        })
        .collect();
    Ok((gkz_all, phases))
}
