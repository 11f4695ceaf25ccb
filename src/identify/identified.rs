//! [`Identified`]: what a whole identification returns (the model, the
//! projection it came from, the order, the periodic methods' report) and
//! what it says about itself, one line each.

use super::params::{Basis, Checked, Order};
use super::periodic::PeriodicReport;
use super::plan::Plan;
use super::projection::Projection;
use crate::model::{Dependence, LpvModel};

/// The result of a full identification.
#[derive(Clone, Debug)]
pub struct Identified {
    /// The model.
    pub model: LpvModel,
    /// The projection it was realised from (singular values, states).
    pub projection: Projection,
    /// The order used.
    pub order: usize,
    /// For the periodic methods, what the common-basis step found (also in
    /// the model's `method.periodic`); `None` for the other methods.
    pub periodic: Option<PeriodicReport>,
    /// Warnings about the result, one line each: an input that never
    /// moves on the data (identically zero or constant: B and D cannot be
    /// identified for it), a regression that is underdetermined by a wide
    /// margin (more parameters than equations), whose model fits the noise
    /// of these data and little else.
    pub warnings: Vec<String>,
}

/// How many regression reports [`Identified::regressions`] lists (the
/// periodic methods solve π·f regressions, 126 for §3.8.2).
pub const SUMMARY_REGRESSIONS: usize = 12;

impl Identified {
    /// The checked parameters it was identified with.
    pub fn params(&self) -> &Checked {
        self.projection.params()
    }

    /// The one-line verdict on a periodic model's common basis: `Some` when
    /// the quality checks found it doubtful, naming what failed and which
    /// parameters to try (`lpvsid identify` prints it last, on stderr,
    /// with the fields as its flags).
    pub fn basis_doubt(&self) -> Option<String> {
        let q = self.periodic.as_ref()?.quality.as_ref()?;
        let other_basis = if self.params().basis() == Some(Basis::Auto) { "" } else { "`basis = auto`, " };
        (!q.doubts.is_empty())
            .then(|| format!("basis doubtful: {}; try {other_basis}another `nu2`, a larger `past`, or more data", q.doubts.join("; ")))
    }

    /// The quality report of a periodic model's basis, as `lpvsid identify`
    /// prints it on stderr (empty for the other methods).
    pub fn quality_summary(&self) -> Vec<String> {
        let Some(report) = &self.periodic else { return Vec::new() };
        let Some(q) = &report.quality else { return Vec::new() };
        let misfit = report.misfit_refined;
        let list = |v: &[f64], digits: usize| v.iter().map(|x| format!("{x:.digits$}")).collect::<Vec<_>>().join(" ");
        vec![
            format!(
                "basis quality: misfit {misfit:.3e} = {:.1}× its noise floor {:.3e}; starts tried {} (misfits {}), {} skipped at the floor",
                misfit / q.noise_floor,
                q.noise_floor,
                q.start_misfits.len(),
                q.start_misfits.iter().map(|m| m.map_or("failed".to_string(), |m| format!("{m:.3e}"))).collect::<Vec<_>>().join(" "),
                q.starts_skipped
            ),
            format!(
            "basis quality: one-period transition radius {:.4} (model) vs {:.4} (local models); largest condition of a T_k {:.1}; identification fit {} % of attainable {} %",
            q.model_transition_radius.unwrap_or(f64::NAN),
            q.local_transition_radius.unwrap_or(f64::NAN),
            q.transformation_condition,
            list(&q.identification_fit, 1),
            list(&q.attainable_fit, 1)
        ),
        ]
    }

    /// What the identification found, one line each, as `lpvsid identify`
    /// prints it: the singular values, the order and how it was chosen, the
    /// structure and route (LPV) or the common-basis report (periodic), and
    /// one line on what the regressions chose ([`Identified::regressions`]
    /// has a line per regression).
    pub fn summary(&self) -> Vec<String> {
        let fmt_list = |v: &[f64]| v.iter().map(|x| format!("{x:.4e}")).collect::<Vec<_>>().join(" ");
        let p = self.params();
        let mut out = vec![
            format!("singular values: {}", fmt_list(self.projection.singular_values())),
            format!("order: {} ({})", self.order, if matches!(p.windows().order, Order::Fixed(_)) { "given" } else { "largest gap" }),
        ];
        if p.method().is_lpv() {
            out.push(format!("structure: {}, route: {}", p.structure(), self.projection.route().unwrap_or("-")));
        }
        if let Some(report) = &self.periodic {
            let note = if p.structure_given() { "" } else { " (model 3.1)" };
            out.push(format!("structure: {}{note}", p.structure()));
            out.push(format!(
                "phase groups: {} window starts per phase ({} unassigned)",
                report.groups.iter().map(|g| g.to_string()).collect::<Vec<_>>().join(" "),
                report.unassigned
            ));
            out.push(format!(
                "canonical correlations (first {} of 2n): {}",
                self.order,
                report.canonical_correlations.iter().map(|c| format!("{c:.6}")).collect::<Vec<_>>().join(" ")
            ));
            out.push(format!("common basis ({}): LPV misfit of the local models {:.3e} after the CCA, {:.3e} after the refinement; model realised in the {} basis", p.basis().unwrap_or(Basis::Auto), report.misfit_cca, report.misfit_refined, report.chosen));
        }
        out.push(self.regressions_line());
        if let Some(o) = self.model.offsets() {
            out.push(format!(
                "offsets (the data's means, removed and recorded in the model): u0 = [{}], y0 = [{}]",
                fmt_list(&o.u),
                fmt_list(&o.y)
            ));
        }
        if let Some(r) = self.model.method.as_ref().and_then(|m| m.refinement.as_ref()) {
            out.extend(r.summary());
        }
        out
    }

    /// One line on the regressions: the one regression's choice, or how
    /// many there were, their regularisation, and the range of the ranks
    /// or λ they chose.
    fn regressions_line(&self) -> String {
        let reports = self.projection.reports();
        match reports {
            [] => "regressions: none".into(),
            [one] => format!("regression: {}", one.summary()),
            [first, ..] => {
                let range = |v: Vec<f64>, what: &str, int: bool| {
                    let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
                    match (v.is_empty(), int) {
                        (true, _) => String::new(),
                        (false, true) => format!(", {what} {lo}–{hi}"),
                        (false, false) => format!(", {what} {lo:.4e}–{hi:.4e}"),
                    }
                };
                let ranks = range(reports.iter().filter_map(|r| r.rank).map(|k| k as f64).collect(), "ranks", true);
                let lambdas = range(reports.iter().filter_map(|r| r.lambda).collect(), "λ", false);
                format!("{} regressions: {}{ranks}{lambdas}", reports.len(), first.regularisation)
            }
        }
    }

    /// What each regression chose, a line each (the first
    /// [`SUMMARY_REGRESSIONS`]), with its GCV curve where GCV chose
    /// (`lpvsid identify --verbose` prints them).
    pub fn regressions(&self) -> Vec<String> {
        let reports = self.projection.reports();
        let mut out = Vec::new();
        if reports.len() > SUMMARY_REGRESSIONS {
            out.push(format!("the first {SUMMARY_REGRESSIONS} of {} regressions:", reports.len()));
        }
        for (i, r) in reports.iter().enumerate().take(SUMMARY_REGRESSIONS) {
            out.push(format!("regression {i}: {}", r.summary()));
            if let Some(curve) = r.gcv_summary() {
                out.push(format!("  {curve}"));
            }
        }
        out
    }
}

/// How far past its equations a regression may have parameters before
/// identify warns: twice as many is no longer a near-square problem that
/// the numerical rank rescues, but a minimum-norm solution that fits noise.
pub const UNDERDETERMINED_RATIO: f64 = 2.0;

/// The warnings of [`Identified::warnings`] that the data alone give: an
/// input that never moves (identically zero, or constant) carries no
/// information about the columns of B and D that multiply it.
pub(crate) fn data_warnings(data: &crate::Dataset, as_given: bool) -> Vec<String> {
    let mut out = moving(data);
    if as_given {
        out.extend(operating_point(data));
    }
    out
}

/// A mean larger than this many times a signal's spread is an operating point worth a
/// word (`offsets = none`).
pub const OFFSET_RATIO: f64 = 1.0;

/// The signals whose mean is more than [`OFFSET_RATIO`] times their
/// spread, when the data are identified as given.
fn operating_point(data: &crate::Dataset) -> Vec<String> {
    let mut out = Vec::new();
    for (m, names) in [(data.u(), data.input_names()), (data.y(), data.output_names())] {
        for (i, name) in names.iter().enumerate().take(m.nrows()) {
            let n = m.ncols() as f64;
            let mean = m.row(i).iter().sum::<f64>() / n;
            let spread = (m.row(i).iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
            if spread > 0.0 && mean.abs() > OFFSET_RATIO * spread {
                out.push(format!(
                    "{name} has a mean of {mean:.4e}, {:.1}× its spread ({spread:.4e}): the model carries it through its dynamics; if it is an operating point (a trim, a sensor bias) rather than excitation, `offsets = estimate` removes the means of u and y and the model adds them back",
                    mean.abs() / spread
                ));
            }
        }
    }
    out
}

/// Inputs that never move.
fn moving(data: &crate::Dataset) -> Vec<String> {
    let u = data.u();
    (0..u.nrows())
        .filter_map(|i| {
            let first = u[(i, 0)];
            if !u.row(i).iter().all(|&v| v == first) {
                return None;
            }
            let how = if first == 0.0 { "identically zero".to_string() } else { format!("constant ({first})") };
            Some(format!(
                "input {} is {how} on these data: the columns of B and D that multiply it cannot be identified from them (they are what the regression's minimum norm or regularisation makes them); leave it out of the inputs, or excite it",
                data.input_names()[i]
            ))
        })
        .collect()
}

/// The warnings of [`Identified::warnings`] that the regressions' GCV
/// gives: a level at an end of its grid, with how many regressions and the
/// numbers (the p = 40 case: λ = 3·10¹⁷ at the top of the grid, every
/// coefficient shrunk ≥ 11×, a model that validates at 0 %).
pub(crate) fn regularisation_edges(reports: &[crate::solve::SolveReport]) -> Vec<String> {
    use crate::solve::GridEdge;
    let mut out = Vec::new();
    for edge in [GridEdge::Largest, GridEdge::Smallest] {
        let hit: Vec<&crate::solve::SolveReport> = reports.iter().filter(|r| r.grid_edge() == Some(edge)).collect();
        let Some(first) = hit.first() else { continue };
        let of = format!("{} of {} regressions", hit.len(), reports.len());
        out.push(match (edge, first.lambda) {
            (GridEdge::Largest, Some(l)) if first.regularisation.starts_with("bpdn") => format!(
                "cv chose λ at the top of bpdn's path in {of} (λ = {l:.3e}, where every coefficient is zero or nearly): the predictor is reduced to nearly nothing; use a shorter past window or more samples, or give λ"
            ),
            (GridEdge::Largest, Some(l)) => format!(
                "GCV chose λ at the top of its grid in {of} (λ = {l:.3e}, the grid ends at 10× the largest eigenvalue, {:.3e}): the predictor is shrunk to nearly nothing (every coefficient by 11× or more) and the model will not validate; use a shorter past window or more samples, or give λ",
                first.gcv_curve.iter().map(|c| c.0).fold(l, f64::max)
            ),
            (GridEdge::Largest, None) => format!(
                "GCV kept {} direction{} in {of}, the fewest it could: the predictor is reduced to nearly nothing; use a shorter past window or more samples, or give the rank",
                first.rank.unwrap_or(1),
                if first.rank == Some(1) { "" } else { "s" }
            ),
            (GridEdge::Smallest, l) => format!(
                "GCV chose λ at the bottom of its grid in {of} (λ = {:.3e}, 10⁻¹² of the largest eigenvalue): in effect no regularisation (as expected on noise-free data); the GCV minimum may lie below the grid",
                l.unwrap_or(0.0)
            ),
        });
    }
    out
}

/// The warnings of [`Identified::warnings`]: the predictor regression
/// (unregularised, q > [`UNDERDETERMINED_RATIO`]·Ñ; a regularised one is
/// the kernel form's design and is left to its λ) and the realisation's
/// state and output equations (more parameters per row than equations).
pub(crate) fn underdetermined(plan: &Plan, opts: &Checked, model: &LpvModel) -> Vec<String> {
    let mut out = Vec::new();
    let eq = plan.equations;
    if let (Some(q), true) = (plan.parameters, opts.regularisation().is_none()) {
        if q as f64 > UNDERDETERMINED_RATIO * eq as f64 {
            out.push(format!("the predictor regression is underdetermined: {q} parameters per output against {eq} equations ({:.1}× as many), with no regularisation; its minimum-norm solution fits the noise: use more samples, a smaller past window, or Tikhonov regularisation", q as f64 / eq as f64));
        }
    }
    let (n, r, l) = (model.order(), model.inputs(), model.outputs());
    let count = |list: usize, size: usize| list * size;
    let state = count(model.a().len().min(if opts.structure().a == Dependence::Constant { 1 } else { usize::MAX }), n)
        + count(model.b().len(), r)
        + count(model.k().len(), l);
    let output = count(model.c().len(), n) + if opts.windows().feedthrough { count(model.d().len(), r) } else { 0 };
    for (what, p, e) in [("state equation", state, eq.saturating_sub(1)), ("output equation", output, eq)] {
        if p > e {
            out.push(format!("the realisation's {what} is underdetermined: {p} parameters per row against {e} equations: the model is not determined by these data; use more samples or a lower order"));
        }
    }
    out
}
