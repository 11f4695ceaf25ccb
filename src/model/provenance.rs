//! What produced a model (its `method` field in the `lpvsid-model-1`
//! file): the method, its windows and options, the route and the backend,
//! each regression's λ or rank (with the GCV curve where GCV chose it), and
//! the periodic methods' common-basis report. Files written before this
//! type existed hold the same keys and load into it; keys it does not know
//! are kept in [`Provenance::other`].

use serde::{Deserialize, Serialize};

/// One regression of the projection: the λ (Tikhonov) or rank used, and
/// the GCV curve when GCV chose it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SolveRecord {
    /// λ used (Tikhonov), `None` otherwise.
    pub lambda: Option<f64>,
    /// Rank used (numerical rank, or the TSVD rank kept).
    pub rank: Option<usize>,
    /// (λ or rank, GCV) over the grid searched, where GCV chose; (λ or
    /// rank, curvature) where the L-curve rule chose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gcv: Option<Vec<[f64; 2]>>,
}

/// What the common-basis step found (see `identify::Identified::periodic`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PeriodicReport {
    /// Samples (window starts) per phase.
    pub groups: Vec<usize>,
    /// Window starts that matched no phase (almost-periodic grouping only).
    pub unassigned: usize,
    /// The n largest canonical correlations of the CCA (near 1: that
    /// direction of the intersection is well determined) and, after them,
    /// the next ones up to 2n (one near 1 beyond the n-th: the intersection
    /// is larger than n and the CCA alone cannot fix the basis).
    pub canonical_correlations: Vec<f64>,
    /// Relative misfit of the local models to one LPV model, in the CCA's
    /// basis.
    pub misfit_cca: f64,
    /// The same after the refinement (equal to `misfit_cca` without it).
    pub misfit_refined: f64,
    /// The checks of the common basis (absent in files written before them,
    /// and in `Projection::periodic_report`, which has no model to check).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<BasisQuality>,
    /// The basis the model was realised in: "cca", "refined" or, with
    /// `--basis auto`, the candidate whose model simulates the
    /// identification data best (also "cca without canonical direction i").
    pub chosen: String,
}

/// The checks of a periodic model's common basis: whether the refinement
/// reached what the noise allows, how the starts fared, whether the model's
/// one-period transition agrees with the data's, and how the model fits the
/// data it was identified from. `doubts` lists what failed; empty, the basis
/// passed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BasisQuality {
    /// The misfit the local models' estimation error alone accounts for in
    /// the chosen basis: the misfit of half the difference of the local
    /// models fitted on alternate periods.
    pub noise_floor: f64,
    /// The misfit reached from each refinement start tried, in order (null:
    /// the start failed). A start of the refinement on T alone that came
    /// close to a minimum an earlier start had reached stopped there, so
    /// its value is where it stopped, a little above that minimum's.
    pub start_misfits: Vec<Option<f64>>,
    /// The largest condition number of the per-phase transformations T_k
    /// (reported, not judged: on §3.8.2 the runs that fail have a
    /// near-singular T_1, condition 50–200, where a good run's stay near
    /// 10–40).
    pub transformation_condition: f64,
    /// Phases left out of the realisation because their T_k is far worse
    /// conditioned than the others'.
    pub phases_left_out: Vec<usize>,
    /// Starts not tried because an earlier one reached the noise floor.
    pub starts_skipped: usize,
    /// Spectral radius of the local models' one-period transition
    /// A'_{π−1} ⋯ A'_0 (basis-free: the data's own).
    pub local_transition_radius: Option<f64>,
    /// Spectral radius of the identified model's one-period transition
    /// A(µ_{π−1}) ⋯ A(µ_0).
    pub model_transition_radius: Option<f64>,
    /// Per output, the variance of the local output equations' residuals
    /// (working, i.e. scaled, units).
    pub innovation_variance: Vec<f64>,
    /// Simulation VAF [%] per output on the identification data.
    pub identification_fit: Vec<f64>,
    /// Per output, the VAF [%] that the innovation alone leaves possible on
    /// the identification data: 100 (1 − σ̂²_e / var y), with σ̂²_e the
    /// local output equations' residual variance (an upper bound: coloured
    /// noise lowers the attainable simulation fit further).
    pub attainable_fit: Vec<f64>,
    /// What failed, one phrase each; empty: no doubt.
    pub doubts: Vec<String>,
}

/// What a prediction-error refinement did (`lpvsid::refine`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefineReport {
    /// The criterion, "pem" or "oe", followed by " --refine-weight start"
    /// where the weight was the start's and by " --refine-floor F" where the
    /// weight's floor was not the default.
    pub criterion: String,
    /// log det of the residuals' covariance at the start (its eigenvalues
    /// floored as the weight's are).
    #[serde(with = "infinite_as_null")]
    pub start_cost: f64,
    /// log det of the residuals' covariance of the model returned (never above the start's).
    #[serde(with = "infinite_as_null")]
    pub final_cost: f64,
    /// Accepted steps.
    pub iterations: usize,
    /// Why it stopped: "converged", "iteration limit", "no step lowers the
    /// cost", or "the predictor diverges on the data at the start".
    pub stop: String,
    /// Free parameters, less the n² directions of the state basis.
    pub parameters: usize,
    /// The residuals' covariance Σ_e of the model returned (l × l, rows).
    pub innovation_covariance: Vec<Vec<f64>>,
    /// The largest frozen |λ(A(µ_k) − K(µ_k) C(µ_k))| along the data: the
    /// predictor's stability (below 1 at every sample is sufficient for a
    /// bounded predictor of a slowly varying scheduling, not necessary).
    pub predictor_radius: f64,
    /// The seconds per step estimated before the refinement started, at
    /// the development machine's rates (`refine::RefineEstimate`).
    #[serde(default)]
    pub estimated_seconds_per_step: f64,
}

/// A cost that is infinite where the refinement was not done: JSON has no
/// infinity, so the file holds null, read back as +∞.
mod infinite_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

impl RefineReport {
    /// What `identify` and `refine` print: the criterion's start and end,
    /// the steps and why they stopped, the estimated time per step and the
    /// predictor's stability; then the innovations' covariance.
    pub fn summary(&self) -> Vec<String> {
        if !self.start_cost.is_finite() {
            return vec![format!("refinement ({}): not done: {}; the start is returned", self.criterion, self.stop)];
        }
        let mut out = vec![format!(
            "refinement ({}): log det of the residuals' covariance {:.4} → {:.4} in {} steps ({}, {} parameters, about {} per step estimated); the predictor's largest frozen |λ(A − KC)| {:.4}",
            self.criterion,
            self.start_cost,
            self.final_cost,
            self.iterations,
            self.stop,
            self.parameters,
            crate::error::human_seconds(self.estimated_seconds_per_step),
            self.predictor_radius
        )];
        if !self.innovation_covariance.is_empty() {
            let rows: Vec<String> =
                self.innovation_covariance.iter().map(|row| row.iter().map(|v| format!("{v:.4e}")).collect::<Vec<_>>().join(" ")).collect();
            out.push(format!("innovations' covariance (rows): {}", rows.join("; ")));
        }
        out
    }
}

/// The provenance of an identified model. Field names are the file's keys
/// (in alphabetical order, as the file has always listed them); options
/// that do not apply to the method are absent.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Provenance {
    /// Periodic methods: the almost-periodic matching tolerance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub almost_periodic: Option<f64>,
    /// The backend that did the projection's work, e.g. "cpu-f64".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backend: Option<String>,
    /// Periodic methods: the common-basis choice asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub basis: Option<String>,
    /// Periodic methods: the basis the model was realised in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub basis_chosen: Option<String>,
    /// LPV methods: bilinear identification (µ = [1; u]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bilinear: Option<bool>,
    /// Periodic methods: the form of the intersection (kernel Θ or explicit M).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cca: Option<String>,
    /// Periodic methods: A held constant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub constant_a: Option<bool>,
    /// Whether a feed-through D was estimated.
    pub feedthrough: bool,
    /// LPV methods: the form asked for (auto, kernel, primal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub form: Option<String>,
    /// Future window f.
    pub future: usize,
    /// The method's name, e.g. "lpv-pbsid-opt".
    pub name: String,
    /// Periodic methods: CCA regularisation ν1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nu1: Option<f64>,
    /// Periodic methods: CCA regularisation ν2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nu2: Option<f64>,
    /// The order n realised.
    pub order: usize,
    /// How the order was chosen: "given" or "largest-gap".
    pub order_choice: String,
    /// Past window p.
    pub past: usize,
    /// Periodic methods: the scheduling period π.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<usize>,
    /// Periodic methods: what the common-basis step found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub periodic: Option<PeriodicReport>,
    /// The prediction-error refinement, where one ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refinement: Option<RefineReport>,
    /// LPV methods: the regularisation, e.g. "tikhonov:gcv".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub regularisation: Option<String>,
    /// The route the planner chose, e.g. "primal".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub route: Option<String>,
    /// Whether the channels were scaled to unit variance.
    pub scale: bool,
    /// LPV methods: the kernel row selection ("all", "count:M", "tol:EPS").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection: Option<String>,
    /// Each regression's λ or rank.
    pub solves: Vec<SolveRecord>,
    /// Which matrices vary, e.g. "B=pv,C=const,D=const,K=pv".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub structure: Option<String>,
    /// Keys this version does not know (kept, and written back).
    #[serde(flatten)]
    pub other: serde_json::Map<String, serde_json::Value>,
}
