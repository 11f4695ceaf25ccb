//! The parameters of every method, typed and checked before any work.
//!
//! [`LtiParams`], [`LpvParams`] and [`PeriodicParams`] hold only what their
//! methods use, with builder setters and the defaults of the command line;
//! [`Params`] is any of them, built from a method name (and set by name
//! through the table of `settings.rs`). [`ParamGuard::check`]
//! turns each into [`Checked`] parameters, the one record the pipeline's
//! stages read. A parameter that does not apply to a method cannot be
//! written into its type, and [`Params::set`] refuses it by name.

use crate::choice::named_choices;
use crate::error::{Error, Result};
use crate::kernel::BackendChoice;
use crate::model::{Dependence, Structure};
use crate::solve::Regularisation;
use std::fmt;
use std::str::FromStr;

/// An identification method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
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

    /// The method's construction of Γ·K: PBSID or PBSIDopt.
    pub fn variant(self) -> Variant {
        if self.is_opt() {
            Variant::Opt
        } else {
            Variant::Pbsid
        }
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
    /// The route planner's choice: the fastest exact route that fits the
    /// memory limit, primal or kernel (the default).
    Auto,
    /// Dual form: Ñ×Ñ kernel matrices (Theorems 4.1, 4.2), dense or low
    /// rank as [`LowRank`] says, any p.
    Kernel,
    /// Explicit Kronecker regressors (eq. 4.7c), streamed over blocks of
    /// samples: q = (r+l)·Σ m^j rows, small p only.
    Primal,
}

named_choices!(Form, "form", { Auto => "auto", Kernel => "kernel", Primal => "primal" });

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

named_choices!(LowRank, "low_rank", { Auto => "auto", Off => "off", Always => "always" });

/// Whether the data's operating point is removed before identification
/// (`--offsets`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OffsetMode {
    /// The signals as given (a linear model carries any mean through its dynamics).
    None,
    /// The means of u and y removed, and recorded in the model
    /// ([`crate::model::Offsets`]), which adds them back when it simulates.
    Estimate,
}

named_choices!(OffsetMode, "offsets", { None => "none", Estimate => "estimate" });

/// How the periodic methods fix the common state basis (`--basis`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    /// The thesis's regularised CCA (§3.4.2) alone.
    Cca,
    /// The CCA, then the misfit of the local periodic models to one LPV
    /// model minimised over the transformations (see the periodic module's
    /// documentation); kept only where it lowers the misfit.
    Refined,
    /// Both, and the other CCA candidates; keep the model whose one-period
    /// transition radius agrees with the local models' and, among those,
    /// that simulates the identification data best where the data's
    /// transition contracts (radius ≤ 0.95), or has the lowest misfit where
    /// it does not (the refinement helps where the CCA is ambiguous, e.g.
    /// §3.8.1, and can hurt where the local models are biased by a short
    /// past window, e.g. §3.8.2).
    Auto,
}

named_choices!(Basis, "basis", { Cca => "cca", Refined => "refined", Auto => "auto" });

/// Which form of the intersection problem the periodic methods solve (`--cca`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CcaForm {
    /// Theorem 3.2: the kernel Θ = M Mᵀ (l·f·π square).
    Kernel,
    /// Theorem 3.1: the explicit M (q = l Σ m^j columns; small f and m only).
    Explicit,
}

named_choices!(CcaForm, "cca", { Kernel => "kernel", Explicit => "explicit" });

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
    a: crate::model::Dependence::Varying,
    b: crate::model::Dependence::Varying,
    c: crate::model::Dependence::Varying,
    d: crate::model::Dependence::Varying,
    k: crate::model::Dependence::Constant,
};

/// Largest magnitude accepted without `scale`: products of up to ~20 such
/// values (a window's Gram entries) stay far from f64's 1.8e308.
pub const HUGE_VALUE: f64 = 1e15;

pub use crate::cost::DEFAULT_MEMORY_LIMIT;

/// How an identification's regressions are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Route {
    /// The primal form, streamed: Gram matrices of the Kronecker regressors
    /// summed over blocks of samples (LPV methods).
    Primal,
    /// The dense Ñ×Ñ kernel (LPV methods, dual form).
    DenseKernel,
    /// The kernel through its pivoted Cholesky factor G = L Lᵀ to rounding
    /// level, with every product through the pivot rows (LPV methods).
    LowRankKernel,
    /// Kernel row selection (§4.7): approximate, explicit only.
    SelectedRows,
    /// The stored ARX regressors by an SVD least squares (LTI methods).
    LeastSquares,
    /// One stored least-squares regression per phase (periodic methods).
    PerPhase,
}

impl Route {
    /// The route's name in messages and model records.
    pub fn name(self) -> &'static str {
        match self {
            Route::Primal => "primal",
            Route::DenseKernel => "dense kernel",
            Route::LowRankKernel => "low-rank kernel",
            Route::SelectedRows => "selected rows",
            Route::LeastSquares => "least squares",
            Route::PerPhase => "per-phase least squares",
        }
    }
}

/// A stage observer: called with a short description as a long
/// identification enters each stage (the CLI shows it on a spinner).
pub(crate) type Stage<'a> = &'a (dyn Fn(&str) + Sync);

/// The observer that ignores every stage.
pub(crate) fn quiet(_: &str) {}

/// Which construction of Γ·K a method uses: PBSID (one regression per
/// future block row, any f) or PBSIDopt (one regression, the shifted
/// block-triangular construction, f ≤ p).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// PBSID (Algorithms B.2, 4.4, 3.2).
    Pbsid,
    /// PBSIDopt (Algorithms B.1, 4.3, 3.1).
    Opt,
}

/// The windows every method shares: the past window p (ARX order), the
/// future window f (block rows of Γ·K·Z0; f·l bounds the order), how the
/// order is chosen, and whether the feed-through D is estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Windows {
    /// Past window p (≥ 1).
    pub past: usize,
    /// Future window f (≥ 1; ≤ p for the PBSIDopt variants).
    pub future: usize,
    /// Model order (default: the largest gap in the singular values).
    pub order: Order,
    /// Estimate the feed-through D (default; false: D = 0, strictly proper).
    pub feedthrough: bool,
}

impl Windows {
    /// Windows p, f, the order by the largest gap, with feed-through.
    pub fn new(past: usize, future: usize) -> Self {
        Windows { past, future, order: Order::LargestGap, feedthrough: true }
    }

    /// The windows of the predictor regressions: p (PBSIDopt, one
    /// regression) or p, …, p + f − 1 (PBSID, one per future block row).
    pub fn regressions(&self, variant: Variant) -> std::ops::Range<usize> {
        match variant {
            Variant::Opt => self.past..self.past + 1,
            Variant::Pbsid => self.past..self.past + self.future,
        }
    }

    /// The checks that need no data: p, f ≥ 1, f ≤ p for PBSIDopt, n ≥ 1.
    fn check(&self, variant: Variant, method: Method) -> Result<()> {
        // The windows themselves first: p = 0 is reported as itself, not as f > p.
        if self.past == 0 {
            return Err(Error::param("past", "past window p = 0: must be ≥ 1"));
        }
        if self.future == 0 {
            return Err(Error::param("future", "future window f = 0: must be ≥ 1"));
        }
        if variant == Variant::Opt && self.future > self.past {
            return Err(Error::param(
                "future",
                format!(
                    "{method} needs f ≤ p (block rows i ≥ p vanish under the PBSIDopt approximation); got f = {} > p = {}",
                    self.future, self.past
                ),
            ));
        }
        if self.order == Order::Fixed(0) {
            return Err(Error::param("order", "order n = 0: must be ≥ 1"));
        }
        Ok(())
    }
}

/// What every method's parameters share besides the windows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Common {
    /// Scale every channel to unit variance for the identification and
    /// return the model in the data's units (see [`Checked`]'s `scale`).
    pub scale: bool,
    /// Refuse problems whose estimated peak memory exceeds this many bytes
    /// (default [`DEFAULT_MEMORY_LIMIT`]).
    pub memory_limit: u64,
    /// The prediction-error refinement after the realisation (default none).
    pub refine: crate::refine::RefineSettings,
    /// The operating point: the signals as given, or their means removed (default none).
    pub offsets: OffsetMode,
}

impl Default for Common {
    fn default() -> Self {
        Common { scale: false, memory_limit: DEFAULT_MEMORY_LIMIT, refine: Default::default(), offsets: OffsetMode::None }
    }
}

impl Common {
    fn check(&self) -> Result<()> {
        if self.memory_limit == 0 {
            return Err(Error::param("memory_limit", "the memory limit must be positive"));
        }
        self.refine.check()
    }
}

/// Parameters of the LTI methods (appendix B: plain least squares).
///
/// ```
/// use lpvsid::identify::{LtiParams, Order};
/// let params = LtiParams::opt(10, 10).order(Order::Fixed(4));
/// assert_eq!(params.windows.past, 10);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct LtiParams {
    /// PBSID or PBSIDopt.
    pub variant: Variant,
    /// Windows, order and feed-through.
    pub windows: Windows,
    /// Scaling and the memory limit.
    pub common: Common,
}

/// Parameters of the LPV methods for arbitrary scheduling (chapter 4).
#[derive(Clone, Debug, PartialEq)]
pub struct LpvParams {
    /// LPV-PBSID or LPV-PBSIDopt.
    pub variant: Variant,
    /// Windows, order and feed-through.
    pub windows: Windows,
    /// Scaling and the memory limit.
    pub common: Common,
    /// Which of B, C, D, K vary (A always does). `None`: the chapter-4
    /// default (A, B, K varying), or for bilinear data every matrix but A
    /// constant.
    pub structure: Option<Structure>,
    /// The planner's choice, kernel or primal form.
    pub form: Form,
    /// Regularisation of the regressions.
    pub regularisation: Regularisation,
    /// Bilinear identification: the scheduling is built as µ_k = [1; u_k]
    /// (eq. 4.22) and any scheduling in the data is ignored.
    pub bilinear: bool,
    /// Kernel row selection (kernel form).
    pub selection: Selection,
    /// Low-rank kernel factorisation (kernel form without row selection).
    pub low_rank: LowRank,
    /// The backend of the kernel and primal Gram matrices.
    pub backend: BackendChoice,
}

/// Parameters of the periodic-scheduling methods (chapter 3).
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicParams {
    /// Periodic PBSID or PBSIDopt.
    pub variant: Variant,
    /// Windows, order and feed-through.
    pub windows: Windows,
    /// Scaling and the memory limit.
    pub common: Common,
    /// The scheduling period π in samples (required).
    pub period: Option<usize>,
    /// Which matrices vary. `None`: model 3.1 ([`PERIODIC_STRUCTURE`]: A,
    /// B, C, D varying, K constant). A constant A (`Structure::a`) fits a
    /// rotor whose dynamics are time-invariant while its input and output
    /// maps turn with the azimuth (§3.9).
    pub structure: Option<Structure>,
    /// CCA regularisation ν1 > 0 on UᵀU (§3.4.2).
    pub nu1: f64,
    /// CCA regularisation ν2 > 0 on ΘᵀΘ (§3.4.2).
    pub nu2: f64,
    /// Almost-periodic grouping tolerance (§3.7.1): window starts join the
    /// phase whose template window matches within this max-abs distance;
    /// `None`: exactly periodic.
    pub almost_periodic: Option<f64>,
    /// How the common state basis is fixed.
    pub basis: Basis,
    /// Theorem 3.2 (kernel Θ) or Theorem 3.1 (explicit M).
    pub cca: CcaForm,
    /// The backend of Θ.
    pub backend: BackendChoice,
}

/// The parameters of any method: what the command line and the study
/// runner build from a method name.
#[derive(Clone, Debug, PartialEq)]
pub enum Params {
    /// An LTI method.
    Lti(LtiParams),
    /// An LPV method.
    Lpv(LpvParams),
    /// A periodic method.
    Periodic(PeriodicParams),
}

/// The constructors of a family's two variants with windows p, f and
/// defaults, and the method the parameters run.
macro_rules! variants {
    ($(#[doc = $pdoc:literal])* pbsid => $pbsid:ident, $(#[doc = $odoc:literal])* opt => $opt:ident) => {
        $(#[doc = $pdoc])*
        pub fn pbsid(past: usize, future: usize) -> Self {
            Self::new(Variant::Pbsid, past, future)
        }
        $(#[doc = $odoc])*
        pub fn opt(past: usize, future: usize) -> Self {
            Self::new(Variant::Opt, past, future)
        }
        /// The method these parameters run.
        pub fn method(&self) -> Method {
            match self.variant {
                Variant::Pbsid => Method::$pbsid,
                Variant::Opt => Method::$opt,
            }
        }
    };
}

/// Builder setters of parameter fields: `name: Type` sets the field,
/// `name: Some(Type)` sets an optional one.
macro_rules! setters {
    () => {};
    ($(#[doc = $doc:literal])* $name:ident: Some($ty:ty), $($rest:tt)*) => {
        $(#[doc = $doc])*
        pub fn $name(mut self, value: $ty) -> Self {
            self.$name = Some(value);
            self
        }
        setters! { $($rest)* }
    };
    ($(#[doc = $doc:literal])* $name:ident: $ty:ty, $($rest:tt)*) => {
        $(#[doc = $doc])*
        pub fn $name(mut self, value: $ty) -> Self {
            self.$name = value;
            self
        }
        setters! { $($rest)* }
    };
}

/// Builder setters that store through an accessor: `name(Type) =>
/// slot.field;` sets `self.slot().field`.
macro_rules! slot_setters {
    ($($(#[doc = $doc:literal])* $name:ident($ty:ty) => $slot:ident.$field:ident;)*) => {$(
        $(#[doc = $doc])*
        pub fn $name(mut self, value: $ty) -> Self {
            self.$slot().$field = value;
            self
        }
    )*};
}

/// Builder setters shared by every parameter type, through the type's
/// `windows_slot` and `common_slot` (made here for the typed parameters).
macro_rules! common_setters {
    () => {
        fn windows_slot(&mut self) -> &mut Windows {
            &mut self.windows
        }
        fn common_slot(&mut self) -> &mut Common {
            &mut self.common
        }
        common_setters!(setters);
    };
    (setters) => {
        slot_setters! {
            /// Sets the model order.
            order(Order) => windows_slot.order;
            /// Sets whether the feed-through D is estimated.
            feedthrough(bool) => windows_slot.feedthrough;
            /// Sets channel scaling.
            scale(bool) => common_slot.scale;
            /// Sets the memory limit in bytes.
            memory_limit(u64) => common_slot.memory_limit;
        }
    };
}

impl LtiParams {
    /// LTI parameters of the given variant and windows, with defaults.
    pub fn new(variant: Variant, past: usize, future: usize) -> Self {
        LtiParams { variant, windows: Windows::new(past, future), common: Common::default() }
    }
    variants!(
        /// LTI PBSID (Algorithm B.2).
        pbsid => LtiPbsid,
        /// LTI PBSIDopt (Algorithm B.1).
        opt => LtiPbsidOpt
    );

    /// The checks that need no data.
    fn valid(&self) -> Result<()> {
        self.windows.check(self.variant, self.method())?;
        self.common.check()
    }
    common_setters!();
}

impl LpvParams {
    /// LPV parameters of the given variant and windows, with defaults: the
    /// planner's form, no regularisation, the whole kernel, the chapter-4
    /// structure, the automatic backend.
    pub fn new(variant: Variant, past: usize, future: usize) -> Self {
        LpvParams {
            variant,
            windows: Windows::new(past, future),
            common: Common::default(),
            structure: None,
            form: Form::Auto,
            regularisation: Regularisation::NONE,
            bilinear: false,
            selection: Selection::All,
            low_rank: LowRank::Auto,
            backend: BackendChoice::Auto,
        }
    }
    variants!(
        /// LPV-PBSID (Algorithm 4.4).
        pbsid => LpvPbsid,
        /// LPV-PBSIDopt (Algorithm 4.3).
        opt => LpvPbsidOpt
    );
    /// The structure used: the one given, or the default for bilinear or
    /// chapter-4 data.
    pub fn resolved_structure(&self) -> Structure {
        self.structure.unwrap_or(if self.bilinear { Structure::BILINEAR } else { Structure::CHAPTER4 })
    }
    common_setters!();
    setters! {
        /// Sets the structure.
        structure: Some(Structure),
        /// Sets the form.
        form: Form,
        /// Sets the regularisation.
        regularisation: Regularisation,
        /// Sets bilinear identification.
        bilinear: bool,
        /// Sets the kernel row selection.
        selection: Selection,
        /// Sets the low-rank policy.
        low_rank: LowRank,
        /// Sets the backend.
        backend: BackendChoice,
    }

    /// The checks that need no data.
    fn valid(&self) -> Result<()> {
        let method = self.method();
        self.windows.check(self.variant, method)?;
        self.common.check()?;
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
        self.regularisation.check()?;
        if self.regularisation.penalty == crate::solve::Penalty::Bpdn {
            // The toolbox takes the kernel form only when the regularisation is not bpdn; so do we.
            let kernel = if self.form == Form::Kernel {
                Some("form = kernel")
            } else if self.selection != Selection::All {
                Some("a kernel row selection")
            } else if self.low_rank == LowRank::Always {
                Some("low_rank = always")
            } else {
                None
            };
            if let Some(what) = kernel {
                return Err(Error::param("regularisation", format!("bpdn (sparse coefficients) is solved on the primal form's Gram, which {what} does not build: leave the form to the planner or set form = primal")));
            }
        }
        Ok(())
    }
}

impl PeriodicParams {
    /// Periodic parameters of the given variant and windows, with defaults
    /// (ν1 = [`DEFAULT_NU1`], ν2 = [`DEFAULT_NU2`], `--basis auto`, kernel
    /// Θ, model 3.1); the period must be set.
    pub fn new(variant: Variant, past: usize, future: usize) -> Self {
        PeriodicParams {
            variant,
            windows: Windows::new(past, future),
            common: Common::default(),
            period: None,
            structure: None,
            nu1: DEFAULT_NU1,
            nu2: DEFAULT_NU2,
            almost_periodic: None,
            basis: Basis::Auto,
            cca: CcaForm::Kernel,
            backend: BackendChoice::Auto,
        }
    }
    /// Periodic PBSID (Algorithm 3.2) with period π.
    pub fn pbsid(past: usize, future: usize, period: usize) -> Self {
        Self::new(Variant::Pbsid, past, future).period(period)
    }
    /// Periodic PBSIDopt (Algorithm 3.1) with period π.
    pub fn opt(past: usize, future: usize, period: usize) -> Self {
        Self::new(Variant::Opt, past, future).period(period)
    }
    /// The method these parameters run.
    pub fn method(&self) -> Method {
        match self.variant {
            Variant::Pbsid => Method::PeriodicPbsid,
            Variant::Opt => Method::PeriodicPbsidOpt,
        }
    }
    /// The structure used: the one given, or model 3.1.
    pub fn resolved_structure(&self) -> Structure {
        self.structure.unwrap_or(PERIODIC_STRUCTURE)
    }
    common_setters!();
    setters! {
        /// Sets the period.
        period: Some(usize),
        /// Sets the structure.
        structure: Some(Structure),
        /// Sets ν1.
        nu1: f64,
        /// Sets ν2.
        nu2: f64,
        /// Sets the almost-periodic grouping tolerance.
        almost_periodic: Some(f64),
        /// Sets the common-basis choice.
        basis: Basis,
        /// Sets the CCA form.
        cca: CcaForm,
        /// Sets the backend of Θ.
        backend: BackendChoice,
    }
    /// Holds A constant (`Structure::a`), or lets it vary (model 3.1).
    pub fn constant_a(mut self, on: bool) -> Self {
        let mut s = self.resolved_structure();
        s.a = if on { Dependence::Constant } else { Dependence::Varying };
        self.structure = Some(s);
        self
    }

    /// The checks that need no data.
    fn valid(&self) -> Result<()> {
        self.windows.check(self.variant, self.method())?;
        self.common.check()?;
        match self.period {
            None => return Err(Error::param("period", "the periodic methods need the scheduling period in samples")),
            Some(0) => return Err(Error::param("period", "the period must be at least 1 sample")),
            Some(_) => {}
        }
        for (name, v) in [("nu1", self.nu1), ("nu2", self.nu2)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(name, format!("the CCA regularisation must be positive, got {v}")));
            }
        }
        if let Some(tol) = self.almost_periodic {
            if !(tol.is_finite() && tol >= 0.0) {
                return Err(Error::param("almost_periodic", format!("the matching tolerance must be a finite number ≥ 0, got {tol}")));
            }
        }
        Ok(())
    }
}

impl Params {
    /// The default parameters of `method` with windows p, f.
    pub fn new(method: Method, past: usize, future: usize) -> Self {
        let variant = method.variant();
        if method.is_lpv() {
            Params::Lpv(LpvParams::new(variant, past, future))
        } else if method.is_periodic() {
            Params::Periodic(PeriodicParams::new(variant, past, future))
        } else {
            Params::Lti(LtiParams::new(variant, past, future))
        }
    }

    /// The method.
    pub fn method(&self) -> Method {
        match self {
            Params::Lti(p) => p.method(),
            Params::Lpv(p) => p.method(),
            Params::Periodic(p) => p.method(),
        }
    }

    /// The windows.
    pub fn windows(&self) -> &Windows {
        match self {
            Params::Lti(p) => &p.windows,
            Params::Lpv(p) => &p.windows,
            Params::Periodic(p) => &p.windows,
        }
    }

    fn windows_slot(&mut self) -> &mut Windows {
        self.windows_mut()
    }
    fn common_slot(&mut self) -> &mut Common {
        self.common_mut()
    }
    common_setters!(setters);

    /// The same parameters for another method: within a family (LTI, LPV,
    /// periodic) only the variant changes; across families the windows and
    /// the common parameters are kept and the rest take their defaults.
    pub fn with_method(&self, method: Method) -> Params {
        let variant = method.variant();
        match (self.clone(), Params::new(method, 0, 0)) {
            (Params::Lti(mut p), Params::Lti(_)) => {
                p.variant = variant;
                Params::Lti(p)
            }
            (Params::Lpv(mut p), Params::Lpv(_)) => {
                p.variant = variant;
                Params::Lpv(p)
            }
            (Params::Periodic(mut p), Params::Periodic(_)) => {
                p.variant = variant;
                Params::Periodic(p)
            }
            (old, mut new) => {
                *new.windows_mut() = *old.windows();
                *new.common_mut() = *old.common();
                new
            }
        }
    }

    /// The parameters every method shares besides the windows.
    pub fn common(&self) -> &Common {
        match self {
            Params::Lti(p) => &p.common,
            Params::Lpv(p) => &p.common,
            Params::Periodic(p) => &p.common,
        }
    }

    /// The windows, to change (every method has them).
    pub fn windows_mut(&mut self) -> &mut Windows {
        match self {
            Params::Lti(p) => &mut p.windows,
            Params::Lpv(p) => &mut p.windows,
            Params::Periodic(p) => &mut p.windows,
        }
    }

    /// The parameters every method shares besides the windows, to change.
    pub(crate) fn common_mut(&mut self) -> &mut Common {
        match self {
            Params::Lti(p) => &mut p.common,
            Params::Lpv(p) => &mut p.common,
            Params::Periodic(p) => &mut p.common,
        }
    }
}

impl From<LtiParams> for Params {
    fn from(p: LtiParams) -> Self {
        Params::Lti(p)
    }
}

impl From<LpvParams> for Params {
    fn from(p: LpvParams) -> Self {
        Params::Lpv(p)
    }
}

impl From<PeriodicParams> for Params {
    fn from(p: PeriodicParams) -> Self {
        Params::Periodic(p)
    }
}

#[cfg(test)]
thread_local! {
    /// How many parameter checks this thread has run (a test counts them).
    pub(crate) static CHECKS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Counts one check in test builds.
fn counted() {
    #[cfg(test)]
    CHECKS.with(|c| c.set(c.get() + 1));
}

/// Parameters that check themselves before any work, as linfa's
/// `ParamGuard` does: [`ParamGuard::check`] turns them into their family's
/// checked parameters ([`LtiChecked`], [`LpvChecked`], [`PeriodicChecked`],
/// or [`Checked`] for [`Params`]), which `bind` binds to the data
/// ([`Problem`](super::Problem)). The checks that need no data run here;
/// those that do (the order against f·l, the scheduling a constant A
/// needs) run when the data are bound.
pub trait ParamGuard {
    /// The checked parameters of this family.
    type Checked: Into<Checked>;
    /// The checked parameters, or the first problem, naming its field.
    fn check(&self) -> Result<Self::Checked>;
}

/// What the checked parameters of every family have: the method, the
/// windows and the common parameters (the stages read them through the
/// method-family trait, of which this is the part the parameters give).
pub(crate) trait Shared {
    /// The method.
    fn method(&self) -> Method;
    /// The windows, order and feed-through.
    fn windows(&self) -> &Windows;
    /// Scaling and the memory limit.
    fn common(&self) -> &Common;
}

/// Checked parameters of the families, each a newtype over parameters
/// that passed their checks (linfa-elasticnet's `ElasticNetValidParams`
/// pattern): they read as the parameters they hold, and cannot be changed.
macro_rules! checked_type {
    ($(#[$doc:meta])* $name:ident, $params:ty, $variant:ident) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq)]
        pub struct $name(pub(crate) $params);

        impl std::ops::Deref for $name {
            type Target = $params;
            fn deref(&self) -> &$params {
                &self.0
            }
        }

        impl $name {
            /// Past window p.
            pub fn past(&self) -> usize {
                self.0.windows.past
            }
            /// Future window f.
            pub fn future(&self) -> usize {
                self.0.windows.future
            }
        }

        impl Shared for $name {
            fn method(&self) -> Method {
                self.0.method()
            }
            fn windows(&self) -> &Windows {
                &self.0.windows
            }
            fn common(&self) -> &Common {
                &self.0.common
            }
        }

        impl From<$name> for Checked {
            fn from(c: $name) -> Checked {
                Checked::$variant(c)
            }
        }

        impl ParamGuard for $params {
            type Checked = $name;
            fn check(&self) -> Result<$name> {
                counted();
                <$params>::valid(self)?;
                Ok($name(self.clone()))
            }
        }

        impl ParamGuard for $name {
            type Checked = $name;
            /// Already checked: the same parameters.
            fn check(&self) -> Result<$name> {
                Ok(self.clone())
            }
        }
    };
}

checked_type!(
    /// Checked parameters of the LTI methods ([`LtiParams::check`](ParamGuard::check)).
    LtiChecked,
    LtiParams,
    Lti
);
checked_type!(
    /// Checked parameters of the LPV methods ([`LpvParams::check`](ParamGuard::check)).
    LpvChecked,
    LpvParams,
    Lpv
);
checked_type!(
    /// Checked parameters of the periodic methods ([`PeriodicParams::check`](ParamGuard::check)):
    /// the period is set.
    PeriodicChecked,
    PeriodicParams,
    Periodic
);

impl PeriodicChecked {
    /// The scheduling period π in samples (set: the check requires it).
    pub fn period(&self) -> usize {
        self.0.period.expect("a checked periodic parameter set has a period")
    }

    /// Whether A is constant ([`Structure::a`]).
    pub fn constant_a(&self) -> bool {
        self.0.resolved_structure().a == Dependence::Constant
    }
}

/// Checked parameters of any method: what [`Params`] checks into, one
/// family's checked parameters.
#[derive(Clone, Debug, PartialEq)]
pub enum Checked {
    /// An LTI method's.
    Lti(LtiChecked),
    /// An LPV method's.
    Lpv(LpvChecked),
    /// A periodic method's.
    Periodic(PeriodicChecked),
}

impl Checked {
    fn shared(&self) -> &dyn Shared {
        match self {
            Checked::Lti(p) => p,
            Checked::Lpv(p) => p,
            Checked::Periodic(p) => p,
        }
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.shared().method()
    }

    /// The windows, order and feed-through.
    pub fn windows(&self) -> &Windows {
        self.shared().windows()
    }

    /// Scaling and the memory limit.
    pub fn common(&self) -> &Common {
        self.shared().common()
    }

    /// The structure used: the one given, or the method's default (every
    /// matrix constant for LTI).
    pub fn structure(&self) -> Structure {
        match self {
            Checked::Lti(_) => Structure::CONSTANT,
            Checked::Lpv(p) => p.resolved_structure(),
            Checked::Periodic(p) => p.resolved_structure(),
        }
    }

    /// Whether a structure was given (not the method's default).
    pub fn structure_given(&self) -> bool {
        match self {
            Checked::Lti(_) => false,
            Checked::Lpv(p) => p.structure.is_some(),
            Checked::Periodic(p) => p.structure.is_some(),
        }
    }

    /// The regularisation of the predictor regressions (none but for the
    /// LPV methods).
    pub fn regularisation(&self) -> Regularisation {
        match self {
            Checked::Lpv(p) => p.regularisation,
            _ => Regularisation::NONE,
        }
    }

    /// The common-basis choice of a periodic method.
    pub fn basis(&self) -> Option<Basis> {
        match self {
            Checked::Periodic(p) => Some(p.basis),
            _ => None,
        }
    }

    /// The backend choice (the LTI methods' least squares runs on the CPU).
    pub fn backend(&self) -> BackendChoice {
        match self {
            Checked::Lti(_) => BackendChoice::Cpu,
            Checked::Lpv(p) => p.backend,
            Checked::Periodic(p) => p.backend,
        }
    }
}

impl ParamGuard for Params {
    type Checked = Checked;
    fn check(&self) -> Result<Checked> {
        Ok(match self {
            Params::Lti(p) => ParamGuard::check(p)?.into(),
            Params::Lpv(p) => ParamGuard::check(p)?.into(),
            Params::Periodic(p) => ParamGuard::check(p)?.into(),
        })
    }
}

impl ParamGuard for Checked {
    type Checked = Checked;
    /// Already checked: the same parameters.
    fn check(&self) -> Result<Checked> {
        Ok(self.clone())
    }
}
