//! Identification methods. Each method turns a [`Dataset`] into a
//! [`Projection`] (Γ·K·Z0, its singular values and the states); the order
//! is then chosen (given, or the largest gap) and [`realise`] regresses the
//! system matrices for the chosen [`Structure`]. The pipeline is split
//! where users stop and look: project once, inspect the singular values,
//! realise for one or several orders.
//!
//! Implemented: LTI PBSID and PBSIDopt (appendix B, primal least squares),
//! LPV PBSID and PBSIDopt for arbitrary scheduling (chapter 4, appendix C)
//! in kernel and primal form, every structure of appendix C's table, and the
//! periodic methods of chapter 3. Before any work, [`plan`] estimates the
//! flops and peak bytes of every exact route of the regressions (streamed
//! primal Gram, dense kernel, low-rank kernel; least squares for LTI, per
//! phase for the periodic methods) and takes the fastest that fits the
//! memory limit ([`Form::Auto`], the default).

mod lpv;
mod lti;
mod periodic;
mod periodic_joint;
mod plan;
mod projection;
mod realise;
mod select;

pub use periodic::{PeriodicReport, EXPLICIT_M_MAX_COLUMNS};
pub use plan::{plan, Plan, Rates, Route, RouteEstimate};
pub use projection::Projection;
pub use realise::{realise, realise_at};

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{CpuBackend, KernelBackend};
use crate::model::{LpvModel, Structure};
use crate::solve::Regularisation;
use faer::Mat;
use std::borrow::Cow;
use std::fmt;
use std::str::FromStr;

/// An identification method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// LTI PBSID (Algorithm B.2): one ARX regression per future block row,
    /// Γ·K by eq. (B.4).
    LtiPbsid,
    /// LTI PBSIDopt (Algorithm B.1): one ARX regression, Γ·K by the
    /// block-triangular eq. (B.5).
    LtiPbsidOpt,
    /// LPV-PBSID (Algorithm 4.4 / Theorem 4.2, eq. 4.16): f regressions.
    LpvPbsid,
    /// LPV-PBSIDopt (Algorithm 4.3 / Theorem 4.1, eq. 4.15): one regression.
    LpvPbsidOpt,
    /// Periodic LPV-PBSID (Algorithm 3.2): f ARX problems per phase, (3.10).
    PeriodicPbsid,
    /// Periodic LPV-PBSIDopt (Algorithm 3.1): one ARX problem per phase, (3.11).
    PeriodicPbsidOpt,
}

impl Method {
    /// The method names the CLI accepts, in the order of [`Method::ALL`].
    pub const NAMES: &'static [&'static str] =
        &["lti-pbsid", "lti-pbsid-opt", "lpv-pbsid", "lpv-pbsid-opt", "periodic-pbsid", "periodic-pbsid-opt"];
    /// Every method.
    pub const ALL: &'static [Method] =
        &[Method::LtiPbsid, Method::LtiPbsidOpt, Method::LpvPbsid, Method::LpvPbsidOpt, Method::PeriodicPbsid, Method::PeriodicPbsidOpt];

    /// The method's CLI name.
    pub fn name(self) -> &'static str {
        Method::NAMES[Method::ALL.iter().position(|&m| m == self).expect("every method is in ALL")]
    }

    /// Whether the method builds Γ·K by the PBSIDopt (shifted, block
    /// triangular) construction, which needs f ≤ p.
    pub fn is_opt(self) -> bool {
        matches!(self, Method::LtiPbsidOpt | Method::LpvPbsidOpt | Method::PeriodicPbsidOpt)
    }

    /// Whether the method is one of chapter 3's periodic-scheduling methods.
    pub fn is_periodic(self) -> bool {
        matches!(self, Method::PeriodicPbsid | Method::PeriodicPbsidOpt)
    }

    /// Whether the method is one of chapter 4's arbitrary-scheduling methods.
    pub fn is_lpv(self) -> bool {
        matches!(self, Method::LpvPbsid | Method::LpvPbsidOpt)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Method::NAMES
            .iter()
            .position(|&n| n == s)
            .map(|i| Method::ALL[i])
            .ok_or_else(|| Error::UnknownMethod { name: s.to_string(), expected: Method::NAMES.join(", ") })
    }
}

/// How the LPV regressions are formed (`--form`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// The route planner's choice ([`plan`]): the fastest exact route that
    /// fits the memory limit, primal or kernel (the default).
    Auto,
    /// Dual form: Ñ×Ñ kernel matrices (Theorems 4.1, 4.2), dense or low
    /// rank as [`LowRank`] says, any p.
    Kernel,
    /// Explicit Kronecker regressors (eq. 4.7c), streamed over blocks of
    /// samples: q = (r+l)·Σ m^j rows, small p only.
    Primal,
}

impl FromStr for Form {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Form::Auto),
            "kernel" => Ok(Form::Kernel),
            "primal" => Ok(Form::Primal),
            other => Err(Error::param("form", format!("'{other}': expected auto, kernel or primal"))),
        }
    }
}

impl fmt::Display for Form {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Form::Auto => "auto",
            Form::Kernel => "kernel",
            Form::Primal => "primal",
        })
    }
}

/// A stage observer: called with a short description as a long
/// identification enters each stage (the CLI shows it on a spinner).
pub type Stage<'a> = &'a (dyn Fn(&str) + Sync);

/// The observer that ignores every stage.
pub fn quiet(_: &str) {}

/// Kernel row selection (thesis §4.7, Algorithm 4.5), done stably by a
/// pivoted partial Cholesky factorisation of the kernel: only the diagonal
/// and the pivot rows are ever evaluated (M × Ñ entries, never Ñ × Ñ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Selection {
    /// Use the whole kernel.
    All,
    /// Keep exactly this many rows (fewer if the kernel's rank is exhausted
    /// first, at 1e-13 of its largest diagonal entry) (`--select M`).
    Count(usize),
    /// Keep rows until the largest residual diagonal entry falls below this
    /// fraction of the largest diagonal entry (`--select-tol EPS`).
    Tolerance(f64),
}

/// Whether the kernel form factors the kernel as G ≈ L Lᵀ (pivoted partial
/// Cholesky to rounding level) and solves in O(Ñ·M²) instead of O(Ñ³), with
/// Γ·K·Z0 from the M pivot rows in O(Ñ·M) (`--low-rank`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LowRank {
    /// When the planner estimates it faster than the dense kernel, with the
    /// rank bounded by min(q, Ñ) (the kernel is ΦᵀΦ with Φ of q rows).
    Auto,
    /// Never: always the dense kernel.
    Off,
    /// Always (up to rank Ñ): for testing and for known low-rank kernels.
    Always,
}

impl FromStr for LowRank {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(LowRank::Auto),
            "off" => Ok(LowRank::Off),
            "always" => Ok(LowRank::Always),
            other => Err(Error::param("low_rank", format!("'{other}': expected auto, off or always"))),
        }
    }
}

/// How the periodic methods fix the common state basis (`--basis`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    /// The thesis's regularised CCA (§3.4.2) alone.
    Cca,
    /// The CCA, then the misfit of the local periodic models to one LPV
    /// model minimised over the transformations (see the periodic module's
    /// documentation); kept only where it lowers the misfit.
    Refined,
    /// Both; keep the model with the higher mean simulation VAF on the
    /// identification data (the refinement helps where the CCA is
    /// ambiguous, e.g. §3.8.1, and can hurt where the local models are
    /// biased by a short past window, e.g. §3.8.2).
    Auto,
}

impl FromStr for Basis {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cca" => Ok(Basis::Cca),
            "refined" => Ok(Basis::Refined),
            "auto" => Ok(Basis::Auto),
            other => Err(Error::param("basis", format!("'{other}': expected cca, refined or auto"))),
        }
    }
}

impl fmt::Display for Basis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Basis::Cca => "cca",
            Basis::Refined => "refined",
            Basis::Auto => "auto",
        })
    }
}

/// Which form of the intersection problem the periodic methods solve (`--cca`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CcaForm {
    /// Theorem 3.2: the kernel Θ = M Mᵀ (l·f·π square).
    Kernel,
    /// Theorem 3.1: the explicit M (q = l Σ m^j columns; small f and m only).
    Explicit,
}

impl FromStr for CcaForm {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "kernel" => Ok(CcaForm::Kernel),
            "explicit" => Ok(CcaForm::Explicit),
            other => Err(Error::param("cca", format!("'{other}': expected kernel or explicit"))),
        }
    }
}

impl fmt::Display for CcaForm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CcaForm::Kernel => "kernel",
            CcaForm::Explicit => "explicit",
        })
    }
}

/// How the model order n is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// Exactly this order.
    Fixed(usize),
    /// The largest gap (ratio) between consecutive singular values of Γ·K·Z0.
    LargestGap,
}

/// Default ν1: the thesis found ν1 of little effect and used 0 (§3.8.2); it
/// must be positive here, so a value far below UᵀU = I.
pub const DEFAULT_NU1: f64 = 1e-10;
/// Default ν2: the value the thesis chose for its well-behaved scheduling
/// µ_{k,2} in §3.8.2.
pub const DEFAULT_NU2: f64 = 1e-4;

/// The model structure of chapter 3 (eq. 3.1): A, B, C, D varying, K constant.
pub const PERIODIC_STRUCTURE: Structure = Structure {
    b: crate::model::Dependence::Varying,
    c: crate::model::Dependence::Varying,
    d: crate::model::Dependence::Varying,
    k: crate::model::Dependence::Constant,
};

/// Largest magnitude accepted without `scale`: products of up to ~20 such
/// values (a window's Gram entries) stay far from f64's 1.8e308.
pub const HUGE_VALUE: f64 = 1e15;

/// Default memory limit for one identification: 8 GiB.
pub const DEFAULT_MEMORY_LIMIT: u64 = 8 << 30;

/// Options of one identification. Validated against the data by
/// [`project`] before any work is done.
#[derive(Clone, Debug)]
pub struct Options {
    /// The method.
    pub method: Method,
    /// Past window p (ARX order).
    pub past: usize,
    /// Future window f (block rows of Γ·K·Z0; f·l bounds the order).
    pub future: usize,
    /// Model order.
    pub order: Order,
    /// Estimate the feed-through D (false: D = 0, a strictly proper model).
    pub feedthrough: bool,
    /// Which of B, C, D, K vary (LPV methods). `None`: the chapter-4
    /// default (A, B, K varying), or for bilinear data B, C, D, K constant.
    pub structure: Option<Structure>,
    /// The planner's choice, kernel or primal form (LPV methods).
    pub form: Form,
    /// Regularisation of the regressions (LPV methods).
    pub regularisation: Regularisation,
    /// Bilinear identification: the scheduling is built as mu_k = [1; u_k]
    /// (eq. 4.22) and any scheduling in the data is ignored.
    pub bilinear: bool,
    /// Scale every input and output channel to unit variance for the
    /// identification (`--scale`) and return the model in the data's units
    /// (B S_u⁻¹, S_y C, S_y D S_u⁻¹, K S_y⁻¹). For data whose channels
    /// differ by orders of magnitude (Nm against m/s), where the largest
    /// channels would otherwise decide the kernels, row selection and SVDs.
    /// Non-constant scheduling channels are scaled too (a reparametrisation
    /// of the same affine model: the local parts X_i are divided by the
    /// scale of µ_i on return); the Gram products of the kernel form square
    /// the scheduling's magnitude window by window, so µ = [1, V, V²] with V
    /// up to 12 loses the fit without it. With `bilinear` µ = [1; u] is
    /// built from the unscaled inputs, then scaled.
    pub scale: bool,
    /// Kernel row selection (kernel form of the LPV methods).
    pub selection: Selection,
    /// Low-rank kernel factorisation (kernel form without row selection).
    pub low_rank: LowRank,
    /// Scheduling period in samples (periodic methods, `--period`).
    pub period: Option<usize>,
    /// CCA regularisation ν1 on UᵀU (periodic methods, §3.4.2; > 0).
    pub nu1: f64,
    /// CCA regularisation ν2 on ΘᵀΘ (periodic methods, §3.4.2; > 0).
    pub nu2: f64,
    /// Almost-periodic grouping tolerance (periodic methods,
    /// `--almost-periodic`): window starts join the phase whose template
    /// window matches within this max-abs distance; `None`: exactly periodic.
    pub almost_periodic: Option<f64>,
    /// How the periodic methods fix the common basis.
    pub basis: Basis,
    /// Periodic methods only: A does not vary with the scheduling
    /// (A(µ_k) = A), as in a rotor whose dynamics are time-invariant while
    /// its input and output maps turn with the azimuth (§3.9). Θ then has
    /// one µ factor per row block (the C(µ) at that time; eq. 3.14 with
    /// A^(i) = 0 for i > 1), the common-basis misfit and the realisation fit
    /// one A. On such a system the general Θ's intersection is far larger
    /// than n, because products of one smooth periodic µ along a window span
    /// few directions.
    pub constant_a: bool,
    /// Theorem 3.2 (kernel Θ) or Theorem 3.1 (explicit M).
    pub cca: CcaForm,
    /// Refuse problems whose estimated peak memory exceeds this many bytes.
    pub memory_limit: u64,
}

impl Options {
    /// Options with the given method and windows: order by the largest gap,
    /// with feed-through, default structure, the planner's form, no
    /// regularisation.
    pub fn new(method: Method, past: usize, future: usize) -> Self {
        Options {
            method,
            past,
            future,
            order: Order::LargestGap,
            feedthrough: true,
            structure: None,
            form: Form::Auto,
            regularisation: Regularisation::None,
            bilinear: false,
            scale: false,
            selection: Selection::All,
            low_rank: LowRank::Auto,
            period: None,
            nu1: DEFAULT_NU1,
            nu2: DEFAULT_NU2,
            almost_periodic: None,
            basis: Basis::Auto,
            constant_a: false,
            cca: CcaForm::Kernel,
            memory_limit: DEFAULT_MEMORY_LIMIT,
        }
    }

    /// The structure used: the one given, or the default for the data.
    pub fn resolved_structure(&self) -> Structure {
        if self.method.is_periodic() {
            return self.structure.unwrap_or(PERIODIC_STRUCTURE);
        }
        if !self.method.is_lpv() {
            return Structure::CONSTANT;
        }
        self.structure.unwrap_or(if self.bilinear { Structure::BILINEAR } else { Structure::CHAPTER4 })
    }

    /// The options as recorded in the model's `method` field (the route,
    /// backend and solves are added by the realisation).
    pub fn to_provenance(&self, order: usize) -> crate::model::Provenance {
        let mut p = crate::model::Provenance {
            name: self.method.name().to_string(),
            past: self.past,
            future: self.future,
            order,
            order_choice: match self.order {
                Order::Fixed(_) => "given",
                Order::LargestGap => "largest-gap",
            }
            .to_string(),
            feedthrough: self.feedthrough,
            scale: self.scale,
            ..Default::default()
        };
        if self.method.is_periodic() {
            p.structure = Some(self.resolved_structure().to_string());
            p.period = self.period;
            p.nu1 = Some(self.nu1);
            p.nu2 = Some(self.nu2);
            p.almost_periodic = self.almost_periodic;
            p.basis = Some(self.basis.to_string());
            p.constant_a = Some(self.constant_a);
            p.cca = Some(self.cca.to_string());
        }
        if self.method.is_lpv() {
            p.structure = Some(self.resolved_structure().to_string());
            p.form = Some(self.form.to_string());
            p.regularisation = Some(self.regularisation.to_string());
            p.bilinear = Some(self.bilinear);
            p.selection = Some(match self.selection {
                Selection::All => "all".into(),
                Selection::Count(m) => format!("count:{m}"),
                Selection::Tolerance(e) => format!("tol:{e}"),
            });
        }
        p
    }

    fn validate(&self, data: &Dataset) -> Result<()> {
        if data.outputs() == 0 {
            return Err(Error::NoOutputs);
        }
        // Values whose Gram products overflow f64 (a kernel entry multiplies
        // up to w + 2 of them) fail deep inside a decomposition: say so
        // first, with the remedy.
        if !self.scale {
            let big = [data.u(), data.y(), data.mu()].iter().map(|m| m.norm_max()).fold(0.0, f64::max);
            if big > HUGE_VALUE {
                return Err(Error::DataTooLarge { max: big });
            }
        }
        // The windows themselves first: p = 0 is reported as itself, not as
        // f > p.
        if self.past == 0 {
            return Err(Error::param("past", "past window p = 0: must be ≥ 1"));
        }
        if self.future == 0 {
            return Err(Error::param("future", "future window f = 0: must be ≥ 1"));
        }
        if self.method.is_opt() && self.future > self.past {
            return Err(Error::param(
                "future",
                format!(
                    "{} needs f ≤ p (block rows i ≥ p vanish under the PBSIDopt approximation); got f = {} > p = {}",
                    self.method, self.future, self.past
                ),
            ));
        }
        if let Order::Fixed(n) = self.order {
            if n == 0 {
                return Err(Error::param("order", "order n = 0: must be ≥ 1"));
            }
            if n > self.future * data.outputs() {
                return Err(Error::OrderTooLarge {
                    order: n,
                    max: self.future * data.outputs(),
                    future: self.future,
                    outputs: data.outputs(),
                });
            }
        }
        if !self.method.is_periodic() {
            let periodic_only = |what: &str| {
                Error::param(what, format!("applies to the periodic methods (periodic-pbsid, periodic-pbsid-opt), not {}", self.method))
            };
            if self.period.is_some() {
                return Err(periodic_only("period"));
            }
            if self.almost_periodic.is_some() {
                return Err(periodic_only("almost_periodic"));
            }
            if self.constant_a {
                return Err(periodic_only("constant_a"));
            }
        }
        if self.method.is_periodic() {
            if self.constant_a && data.scheduling() > 1 {
                let first = data.mu()[(0, 0)];
                if !(first != 0.0 && data.mu().row(0).iter().all(|&v| v == first)) {
                    return Err(Error::param(
                        "constant_a",
                        "the first scheduling column must be constant (e.g. 1): it carries the constant A (A(µ) = µ_1 A_1)",
                    ));
                }
            }
            let not_here = |what: &str| Error::param(what, format!("does not apply to {} (least squares per phase)", self.method));
            if self.regularisation != Regularisation::None {
                return Err(not_here("regularisation"));
            }
            if self.selection != Selection::All {
                return Err(not_here("selection"));
            }
            if self.bilinear {
                return Err(not_here("bilinear"));
            }
        } else if !self.method.is_lpv() {
            let lpv_only = |what: &str| {
                Error::param(what, format!("applies to the LPV methods; {} is the plain least-squares LTI method (for a regularised or kernel LTI model use lpv-pbsid-opt or lpv-pbsid on data without scheduling columns)", self.method))
            };
            if self.regularisation != Regularisation::None {
                return Err(lpv_only("regularisation"));
            }
            if self.structure.is_some() {
                return Err(lpv_only("structure"));
            }
            if self.bilinear {
                return Err(lpv_only("bilinear"));
            }
            if self.selection != Selection::All {
                return Err(lpv_only("selection"));
            }
        } else {
            self.resolved_structure().check_table()?;
            match self.selection {
                Selection::Count(0) => return Err(Error::param("selection", "keep at least one kernel row")),
                Selection::Tolerance(e) if !(e > 0.0 && e < 1.0) => {
                    return Err(Error::param(
                        "selection_tolerance",
                        format!("the row-selection tolerance must lie strictly between 0 and 1, got {e}"),
                    ))
                }
                Selection::All => {}
                _ if self.form == Form::Primal => return Err(Error::param("selection", "row selection applies to the kernel form")),
                _ => {}
            }
            if let Regularisation::Tsvd(k) = self.regularisation {
                if k == 0 {
                    return Err(Error::param("regularisation", "the TSVD rank must be at least 1"));
                }
            }
        }
        Ok(())
    }

    /// The data the method works on: without scheduling for LTI methods,
    /// with mu = [1; u] for bilinear identification, as given otherwise.
    /// The user's data are never modified.
    pub fn working_data<'a>(&self, data: &'a Dataset) -> Result<Cow<'a, Dataset>> {
        Ok(self.working_data_and_scales(data)?.0)
    }

    /// [`Options::working_data`] with the channel scales it divided by
    /// (`None` without `scale`), for returning the model in the data's units.
    fn working_data_and_scales<'a>(&self, data: &'a Dataset) -> Result<(Cow<'a, Dataset>, Option<Scales>)> {
        let work = self.shaped_data(data)?;
        if !self.scale {
            return Ok((work, None));
        }
        let (su, sy, sm) = channel_scales(&work);
        let u = Mat::from_fn(work.inputs(), work.samples(), |i, k| work.u()[(i, k)] / su[i]);
        let y = Mat::from_fn(work.outputs(), work.samples(), |i, k| work.y()[(i, k)] / sy[i]);
        let mu = if work.scheduling() == 0 {
            None
        } else {
            Some(Mat::from_fn(work.scheduling(), work.samples(), |i, k| work.mu()[(i, k)] / sm[i]))
        };
        let mut scaled = Dataset::new(u, y, mu)?;
        if let Some(dt) = work.sample_time() {
            scaled = scaled.with_sample_time(dt)?;
        }
        Ok((Cow::Owned(scaled), Some((su, sy, sm))))
    }

    /// The data as the method sees them, before any scaling.
    fn shaped_data<'a>(&self, data: &'a Dataset) -> Result<Cow<'a, Dataset>> {
        if self.method.is_periodic() {
            return Ok(Cow::Borrowed(data));
        }
        if !self.method.is_lpv() {
            return Ok(Cow::Owned(data.without_scheduling()));
        }
        if self.bilinear {
            if data.inputs() == 0 {
                return Err(Error::param("bilinear", "bilinear identification schedules on the inputs; the data have none"));
            }
            let u = data.u();
            let mu = Mat::from_fn(u.nrows() + 1, data.samples(), |i, k| if i == 0 { 1.0 } else { u[(i - 1, k)] });
            return Ok(Cow::Owned(data.with_scheduling(mu)?));
        }
        Ok(Cow::Borrowed(data))
    }
}

/// Per-channel scales of the inputs, outputs and scheduling.
type Scales = (Vec<f64>, Vec<f64>, Vec<f64>);

/// Standard deviations of the input, output and scheduling channels (1 for
/// a constant channel, such as the affine µ = 1, which scaling leaves alone).
fn channel_scales(data: &Dataset) -> Scales {
    // Where the variance itself overflows (data near 1e200), the standard
    // deviation of x/max|x| times max|x|; the direct formula otherwise, so
    // that ordinary data scale exactly as before.
    let sd = |m: faer::MatRef<'_, f64>, i: usize| {
        let mut s = crate::score::row_variance(m, i).sqrt();
        if s.is_infinite() {
            let big = m.row(i).iter().fold(0.0f64, |a, &v| a.max(v.abs()));
            let row = Mat::from_fn(1, m.ncols(), |_, k| m[(i, k)] / big);
            s = crate::score::row_variance(row.as_ref(), 0).sqrt() * big;
        }
        if s > 0.0 && s.is_finite() {
            s
        } else {
            1.0
        }
    };
    let all = |m: faer::MatRef<'_, f64>| (0..m.nrows()).map(|i| sd(m, i)).collect::<Vec<_>>();
    (all(data.u()), all(data.y()), all(data.mu()))
}

/// A model identified on scaled data, in the data's units: a varying
/// matrix's local parts X_i are divided by the scale of µ_i as well.
fn unscale(model: &LpvModel, su: &[f64], sy: &[f64], sm: &[f64]) -> Result<LpvModel> {
    let m = model.scheduling();
    let each = |list: &[Mat<f64>], f: &dyn Fn(usize, usize) -> f64| -> Vec<Mat<f64>> {
        let varying = list.len() == m && m == sm.len();
        list.iter()
            .enumerate()
            .map(|(part, x)| {
                let s = if varying { 1.0 / sm[part] } else { 1.0 };
                Mat::from_fn(x.nrows(), x.ncols(), |i, j| x[(i, j)] * f(i, j) * s)
            })
            .collect()
    };
    let mut out = LpvModel::new(
        each(model.a(), &|_, _| 1.0),
        each(model.b(), &|_, j| 1.0 / su[j]),
        each(model.c(), &|i, _| sy[i]),
        each(model.d(), &|i, j| sy[i] / su[j]),
        each(model.k(), &|_, j| 1.0 / sy[j]),
    )?;
    out.sample_time = model.sample_time;
    out.method = model.method.clone();
    out.singular_values = model.singular_values.clone();
    Ok(out)
}

/// The planner's estimate of an identification's peak memory: the route
/// [`plan`] chooses and its estimated bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct MemoryPlan {
    /// The route's name ([`Route::name`]): "primal", "dense kernel",
    /// "low-rank kernel", "selected rows", "least squares",
    /// "per-phase least squares".
    pub path: &'static str,
    /// Estimated peak bytes.
    pub bytes: u64,
}

/// Estimates the peak memory of `identify(data, opts)` (the chosen route of
/// [`plan`]).
pub fn memory_plan(data: &Dataset, opts: &Options) -> Result<MemoryPlan> {
    let p = plan(data, opts)?;
    Ok(MemoryPlan { path: p.chosen.route.name(), bytes: p.chosen.bytes })
}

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
    /// Warnings about the result, one line each: a regression that is
    /// underdetermined by a wide margin (more parameters than equations),
    /// whose model fits the noise of these data and little else.
    pub warnings: Vec<String>,
}

/// Step 1 of every method: the projection Γ·K·Z0 and its SVD, with kernels
/// from the CPU f64 backend. Validates the options against the data first.
pub fn project(data: &Dataset, opts: &Options) -> Result<Projection> {
    project_with(data, opts, &CpuBackend)
}

/// [`project`] with a chosen kernel backend (used by the kernel form of the
/// LPV methods and for Θ of the periodic methods).
pub fn project_with(data: &Dataset, opts: &Options, backend: &dyn KernelBackend) -> Result<Projection> {
    project_planned(data, opts, backend, &plan(data, opts)?, &quiet)
}

/// [`project_with`] along a plan made by [`plan`] for these data and
/// options, reporting each stage to `stage`.
pub fn project_planned(data: &Dataset, opts: &Options, backend: &dyn KernelBackend, plan: &Plan, stage: Stage<'_>) -> Result<Projection> {
    opts.validate(data)?;
    let work = opts.working_data(data)?;
    project_work(&work, opts, backend, plan, stage)
}

/// [`project_planned`] on the working (shaped and scaled) data.
fn project_work(work: &Dataset, opts: &Options, backend: &dyn KernelBackend, plan: &Plan, stage: Stage<'_>) -> Result<Projection> {
    match opts.method {
        // Every projection records the backend that did its work: the
        // given one where it built Gram matrices or Θ, the CPU where the
        // stored least squares or the explicit M ran on faer alone.
        Method::LtiPbsid | Method::LtiPbsidOpt if plan.chosen.route == Route::Primal => {
            Ok(lti::project_streamed(work, opts, backend, stage)?.with_route(plan.chosen.route.name()).with_backend(backend.name()))
        }
        Method::LtiPbsid | Method::LtiPbsidOpt => {
            Ok(lti::project(work, opts)?.with_route(plan.chosen.route.name()).with_backend(crate::kernel::CpuBackend.name()))
        }
        Method::LpvPbsid | Method::LpvPbsidOpt => lpv::project(work, opts, backend, plan.chosen.route, stage),
        Method::PeriodicPbsid | Method::PeriodicPbsidOpt => {
            let used = if opts.cca == CcaForm::Kernel { backend.name() } else { crate::kernel::CpuBackend.name() };
            Ok(periodic::project(work, opts, backend)?.with_route(plan.chosen.route.name()).with_backend(used))
        }
    }
}

/// The whole pipeline: project, choose the order, realise (C, D, then A, B, K).
pub fn identify(data: &Dataset, opts: &Options) -> Result<Identified> {
    identify_with(data, opts, &CpuBackend)
}

/// [`identify`] with a chosen kernel backend.
pub fn identify_with(data: &Dataset, opts: &Options, backend: &dyn KernelBackend) -> Result<Identified> {
    identify_planned(data, opts, backend, &plan(data, opts)?, &quiet)
}

/// [`identify_with`] along a plan made by [`plan`] for these data and
/// options, reporting each stage to `stage`.
pub fn identify_planned(data: &Dataset, opts: &Options, backend: &dyn KernelBackend, plan: &Plan, stage: Stage<'_>) -> Result<Identified> {
    let projection = project_planned(data, opts, backend, plan, stage)?;
    stage("realising the model");
    let order = match opts.order {
        Order::Fixed(n) => n,
        Order::LargestGap => projection.largest_gap_order(),
    };
    let (model, periodic) = projection.realise_reporting(data, order, opts)?;
    let warnings = underdetermined(plan, opts, &model);
    Ok(Identified { model, projection, order, periodic, warnings })
}

/// How far past its equations a regression may have parameters before
/// identify warns: twice as many is no longer a near-square problem that
/// the numerical rank rescues, but a minimum-norm solution that fits noise.
pub const UNDERDETERMINED_RATIO: f64 = 2.0;

/// The warnings of [`Identified::warnings`]: the predictor regression
/// (unregularised, q > [`UNDERDETERMINED_RATIO`]·Ñ; a regularised one is
/// the kernel form's design and is left to its λ) and the realisation's
/// state and output equations (more parameters per row than equations).
fn underdetermined(plan: &Plan, opts: &Options, model: &LpvModel) -> Vec<String> {
    let mut out = Vec::new();
    let eq = plan.equations;
    if let (Some(q), crate::solve::Regularisation::None) = (plan.parameters, &opts.regularisation) {
        if q as f64 > UNDERDETERMINED_RATIO * eq as f64 {
            out.push(format!("the predictor regression is underdetermined: {q} parameters per output against {eq} equations ({:.1}× as many), with no regularisation; its minimum-norm solution fits the noise: use more samples, a smaller past window, or Tikhonov regularisation", q as f64 / eq as f64));
        }
    }
    let (n, r, l) = (model.order(), model.inputs(), model.outputs());
    let count = |list: usize, size: usize| list * size;
    let state =
        count(model.a().len().min(if opts.constant_a { 1 } else { usize::MAX }), n) + count(model.b().len(), r) + count(model.k().len(), l);
    let output = count(model.c().len(), n) + if opts.feedthrough { count(model.d().len(), r) } else { 0 };
    for (what, p, e) in [("state equation", state, eq.saturating_sub(1)), ("output equation", output, eq)] {
        if p > e {
            out.push(format!("the realisation's {what} is underdetermined: {p} parameters per row against {e} equations: the model is not determined by these data; use more samples or a lower order"));
        }
    }
    out
}

/// What a projection made by [`fit`] keeps to realise models by itself:
/// the working (shaped and scaled) data, the scales to undo, the data's
/// sample time and the options.
#[derive(Clone, Debug)]
pub(crate) struct Bound {
    work: Dataset,
    scales: Option<Scales>,
    sample_time: Option<f64>,
    opts: Options,
}

/// Step 1 of every method, bound to its data: the projection Γ·K·Z0 and its
/// SVD (CPU f64 backend), keeping the working data, scales and options, so
/// that [`Projection::realise`] needs only the order. Validates and plans
/// first, as [`identify`] does.
///
/// ```
/// # use lpvsid::{cases::Verdult, identify::{Method, Options}};
/// let exp = Verdult::builtin().generate(600, Some(40.0), 1)?;
/// let proj = lpvsid::fit(&exp.train, &Options::new(Method::LpvPbsidOpt, 3, 3))?;
/// let sv = proj.singular_values();
/// let model = proj.realise(4)?;
/// assert_eq!((model.order(), sv.len()), (4, 9));
/// # Ok::<(), lpvsid::Error>(())
/// ```
pub fn fit(data: &Dataset, opts: &Options) -> Result<Projection> {
    fit_with(data, opts, &CpuBackend)
}

/// [`fit`] with a chosen kernel backend.
pub fn fit_with(data: &Dataset, opts: &Options, backend: &dyn KernelBackend) -> Result<Projection> {
    let plan = plan(data, opts)?;
    let (work, scales) = opts.working_data_and_scales(data)?;
    let proj = project_work(&work, opts, backend, &plan, &quiet)?;
    Ok(proj.bind(Bound { work: work.into_owned(), scales, sample_time: data.sample_time(), opts: opts.clone() }))
}

impl Projection {
    /// Realises the model of order `n` from a projection made by [`fit`]
    /// (step 2 of the pipeline; call it for several orders without
    /// projecting again). A projection made by [`project`] holds no data:
    /// use [`Projection::realise_with`] for it.
    pub fn realise(&self, n: usize) -> Result<LpvModel> {
        let b = self.bound().ok_or_else(|| {
            Error::param("order", "this projection holds no data (it was made by `project`): make it with `fit`, or call `realise_with`")
        })?;
        Ok(self.realise_work(&b.work, b.scales.as_ref(), b.sample_time, n, &b.opts)?.0)
    }

    /// Realises the model of order `n` from the data and options this
    /// projection was made with (for a projection made by [`project`]).
    pub fn realise_with(&self, data: &Dataset, n: usize, opts: &Options) -> Result<LpvModel> {
        Ok(self.realise_reporting(data, n, opts)?.0)
    }

    /// [`Projection::realise_with`], with the periodic methods' common-basis report.
    fn realise_reporting(&self, data: &Dataset, n: usize, opts: &Options) -> Result<(LpvModel, Option<PeriodicReport>)> {
        let (work, scales) = opts.working_data_and_scales(data)?;
        self.realise_work(&work, scales.as_ref(), data.sample_time(), n, opts)
    }

    /// The realisation from the working data and the scales to undo.
    fn realise_work(
        &self,
        work: &Dataset,
        scales: Option<&Scales>,
        sample_time: Option<f64>,
        n: usize,
        opts: &Options,
    ) -> Result<(LpvModel, Option<PeriodicReport>)> {
        let mut chosen_basis: Option<String> = None;
        let mut report = None;
        let mut model = match self.periodic_states(n) {
            Some(ps) => {
                let ps = ps?;
                chosen_basis = Some(ps.report.chosen.clone());
                report = Some(ps.report.clone());
                let model = realise::realise_periodic(
                    work,
                    ps.states.as_ref(),
                    &ps.times,
                    opts.resolved_structure(),
                    opts.feedthrough,
                    opts.constant_a,
                )?;
                // The better simulation on the identification data; a diverging model scores 0.
                let fit = |m: &LpvModel| {
                    m.simulate(work, None)
                        .ok()
                        .and_then(|y| crate::score::vaf(work.y(), y.as_ref()).ok())
                        .map_or(0.0, |v| v.iter().sum::<f64>() / v.len().max(1) as f64)
                };
                let mut best = (fit(&model), model);
                for (name, alt) in self.periodic_alternatives(n) {
                    // A candidate whose basis is singular is skipped, not fatal.
                    let Ok(alt) = alt else { continue };
                    let Ok(other) = realise::realise_periodic(
                        work,
                        alt.states.as_ref(),
                        &alt.times,
                        opts.resolved_structure(),
                        opts.feedthrough,
                        opts.constant_a,
                    ) else {
                        continue;
                    };
                    let score = fit(&other);
                    if score > best.0 {
                        chosen_basis = Some(name);
                        best = (score, other);
                    }
                }
                best.1
            }
            None => realise(work, self.states(n)?.as_ref(), self.first_sample(), opts.resolved_structure(), opts.feedthrough)?,
        };
        let mut method = opts.to_provenance(n);
        method.backend = self.backend().map(String::from);
        method.route = self.route().map(String::from);
        method.solves = self
            .reports()
            .iter()
            .map(|r| crate::model::SolveRecord {
                lambda: r.lambda,
                rank: r.rank,
                // For `lpvsid plot gcv`: (λ or rank, GCV) over the grid searched.
                gcv: (!r.gcv_curve.is_empty()).then(|| r.gcv_curve.iter().map(|&(x, g)| [x, g]).collect()),
            })
            .collect();
        if let (Some(b), Some(r)) = (chosen_basis, report.as_mut()) {
            method.basis_chosen = Some(b.clone());
            r.chosen = b;
            method.periodic = Some(r.clone());
        }
        model.method = Some(method);
        model.singular_values = self.singular_values().to_vec();
        model.sample_time = sample_time;
        if let Some((su, sy, sm)) = scales {
            model = unscale(&model, su, sy, sm)?;
        }
        Ok((model, report))
    }
}
