//! The parameters that can be set by name, written once: for each, its
//! field name (what the library's errors and the Python keywords say), the
//! command line's flag, the families that have it, its doc line, how its
//! value is read from text, where it is stored in each family's parameters,
//! and where its default is read from. One table, [`parameters!`], makes
//! the [`Setting`] enum, [`Setting::parse`], [`Params::set`] (which refuses,
//! by name, a parameter the method does not have) and [`PARAMETERS`], from
//! which the command line maps fields to flags, the Python package lists
//! its keywords and the guide's defaults are checked.
//!
//! Adding a parameter is a field in its family's parameter type (with its
//! default in that type's `new`) and one entry here.

use super::params::OffsetMode;
use super::params::{Basis, CcaForm, Form, LowRank, LpvParams, Method, Order, Params, PeriodicParams, Variant, Windows};
use crate::error::{Error, Result};
use crate::kernel::BackendChoice;
use crate::model::{Dependence, Structure};
use crate::refine::{InitialState, RefineWeight, Refinement};
use crate::solve::Regularisation;

/// A family of methods, as the table names the families a parameter
/// applies to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FamilyName {
    /// The LTI methods (appendix B).
    Lti,
    /// The LPV methods for arbitrary scheduling (chapter 4).
    Lpv,
    /// The periodic-scheduling methods (chapter 3).
    Periodic,
}

/// One parameter that can be set by name.
#[derive(Clone, Copy, Debug)]
pub struct Parameter {
    /// The field name: the library's errors and the Python keyword.
    pub name: &'static str,
    /// The command line's flag.
    pub flag: &'static str,
    /// How the command line's flag takes its value.
    pub takes: Takes,
    /// The families whose methods have it.
    pub families: &'static [FamilyName],
    /// One line on what it does.
    pub doc: &'static str,
    /// Its default as text, read from the parameter types' constructors.
    pub default: fn() -> String,
}

/// How the command line's flag of a parameter takes its value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Takes {
    /// A value as text, read by [`Setting::parse`].
    Value,
    /// A switch: given, it sets the parameter true.
    Switch,
    /// A switch that turns the parameter off (`--no-feedthrough`).
    SwitchOff,
    /// A positive number of GiB, for a parameter counted in bytes.
    Gib,
}

/// The kind of flag a table entry names.
macro_rules! takes {
    (value) => {
        Takes::Value
    };
    (switch) => {
        Takes::Switch
    };
    (switch_off) => {
        Takes::SwitchOff
    };
    (gib) => {
        Takes::Gib
    };
}

/// Text readers for the table's values.
mod read {
    use crate::error::{Error, Result};

    fn bad(name: &str, value: &str, what: &str) -> Error {
        Error::param(name, format!("'{value}': expected {what}"))
    }

    pub(super) fn count(name: &str, value: &str) -> Result<usize> {
        value.trim().parse().map_err(|_| bad(name, value, "a whole number"))
    }

    pub(super) fn bytes(name: &str, value: &str) -> Result<u64> {
        value.trim().parse().map_err(|_| bad(name, value, "a number of bytes"))
    }

    pub(super) fn real(name: &str, value: &str) -> Result<f64> {
        value.trim().parse().map_err(|_| bad(name, value, "a number"))
    }

    pub(super) fn flag(name: &str, value: &str) -> Result<bool> {
        match value.trim() {
            "true" | "True" | "1" => Ok(true),
            "false" | "False" | "0" => Ok(false),
            _ => Err(bad(name, value, "true or false")),
        }
    }

    /// A value by its `FromStr`, whose errors name the field themselves.
    pub(super) fn named<T: std::str::FromStr<Err = Error>>(value: &str) -> Result<T> {
        value.trim().parse()
    }
}

/// Defaults as the constructors set them.
fn lpv() -> LpvParams {
    LpvParams::new(Variant::Opt, 1, 1)
}
fn periodic() -> PeriodicParams {
    PeriodicParams::new(Variant::Opt, 1, 1)
}
fn common() -> super::params::Common {
    super::params::Common::default()
}
fn windows() -> Windows {
    Windows::new(1, 1)
}
fn on_off(on: bool) -> String {
    if on { "on" } else { "off" }.to_string()
}

/// Stores a setting's value in one family's parameters, or does nothing
/// when `params` is of another family.
macro_rules! store {
    ($params:ident, all, $value:ident, $p:ident, $v:ident, $body:block) => {{
        let $p = &mut *$params;
        let $v = $value;
        $body
        return Ok(());
    }};
    ($params:ident, lti, $value:ident, $p:ident, $v:ident, $body:block) => {
        if let Params::Lti($p) = $params {
            let $v = $value;
            $body
            return Ok(());
        }
    };
    ($params:ident, lpv, $value:ident, $p:ident, $v:ident, $body:block) => {
        if let Params::Lpv($p) = $params {
            let $v = $value;
            $body
            return Ok(());
        }
    };
    ($params:ident, periodic, $value:ident, $p:ident, $v:ident, $body:block) => {
        if let Params::Periodic($p) = $params {
            let $v = $value;
            $body
            return Ok(());
        }
    };
}

/// The families a table entry names.
macro_rules! families {
    (all) => { &[FamilyName::Lti, FamilyName::Lpv, FamilyName::Periodic] };
    ($($fam:ident)+) => { &[$(families!(@one $fam)),+] };
    (@one lti) => { FamilyName::Lti };
    (@one lpv) => { FamilyName::Lpv };
    (@one periodic) => { FamilyName::Periodic };
}

/// The table: `Variant(type) = "field", "--flag" value, [families], default ||
/// text, parse |name, text| value, then per family `fam |params, value|
/// { store }`.
macro_rules! parameters {
    ($(
        $(#[doc = $doc:literal])+
        $variant:ident($ty:ty) = $name:literal, $flag:literal $takes:ident, [$($fam:ident)+],
            default || $default:expr,
            parse |$n:ident, $t:ident| $parse:expr,
            $( $store_fam:ident |$p:ident, $v:ident| $store:block )+
    )*) => {
        /// One parameter, for setting by name where the method is known only
        /// at run time (the command line, a study, the Python package): each
        /// variant is a field of [`LtiParams`](super::LtiParams),
        /// [`LpvParams`] or [`PeriodicParams`], and [`Params::set`] refuses
        /// one that the method does not have.
        #[derive(Clone, Debug, PartialEq)]
        pub enum Setting {
            $( $(#[doc = $doc])+ $variant($ty), )*
        }

        impl Setting {
            /// The field the setting sets, as the library's errors name it.
            pub fn field(&self) -> &'static str {
                match self {
                    $( Setting::$variant(_) => $name, )*
                }
            }

            /// The names [`Setting::parse`] accepts.
            pub const NAMES: &'static [&'static str] = &[$($name),*];

            /// A setting from its field name and a value as text, for callers
            /// that name parameters at run time (the Python package's keyword
            /// arguments): numbers as Rust parses them, booleans as
            /// true/false, the enums by their command-line names
            /// (`tikhonov:gcv`, `kernel`, `B=pv,K=const`).
            pub fn parse(name: &str, value: &str) -> Result<Setting> {
                match name {
                    $( $name => {
                        let ($n, $t) = (name, value);
                        let _ = $n;
                        Ok(Setting::$variant($parse))
                    } )*
                    other => Err(Error::param(other, format!("unknown parameter; expected one of: {}", Setting::NAMES.join(", ")))),
                }
            }
        }

        /// Every parameter that can be set by name, in the order of
        /// [`Setting::NAMES`].
        pub const PARAMETERS: &[Parameter] = &[
            $( Parameter {
                name: $name,
                flag: $flag,
                takes: takes!($takes),
                families: families!($($fam)+),
                doc: concat!($($doc),+),
                default: || $default,
            }, )*
        ];

        impl Params {
            /// Sets one parameter, or refuses it, naming the field, when the
            /// method has no such parameter.
            #[allow(unreachable_code)]
            pub fn set(&mut self, setting: Setting) -> Result<()> {
                let params = self;
                match setting {
                    $( Setting::$variant(value) => {
                        $( store!(params, $store_fam, value, $p, $v, $store); )+
                        Err(refused($name, families!($($fam)+), params.method()))
                    } )*
                }
            }
        }
    };
}

/// The error for a parameter that `method` does not have.
fn refused(name: &str, families: &[FamilyName], method: Method) -> Error {
    let text = match families {
        [FamilyName::Lpv] if !method.is_periodic() => format!("applies to the LPV methods; {method} is the plain least-squares LTI method (for a regularised or kernel LTI model use lpv-pbsid-opt or lpv-pbsid on data without scheduling columns)"),
        [FamilyName::Lpv] => format!("applies to the LPV methods, not {method} (least squares per phase)"),
        [FamilyName::Periodic] => format!("applies to the periodic methods (periodic-pbsid, periodic-pbsid-opt), not {method}"),
        _ => format!("applies to the LPV and periodic methods (those that build kernel or Gram matrices, or Θ), not {method}"),
    };
    Error::param(name, text)
}

parameters! {
    /// The model order n.
    Order(Order) = "order", "--order" value, [all],
        default || "the largest gap in the singular values".to_string(),
        parse |n, t| Order::Fixed(read::count(n, t)?),
        all |p, v| { p.windows_mut().order = v; }

    /// Whether the feed-through D is estimated (false: D = 0).
    Feedthrough(bool) = "feedthrough", "--no-feedthrough" switch_off, [all],
        default || windows().feedthrough.to_string(),
        parse |n, t| read::flag(n, t)?,
        all |p, v| { p.windows_mut().feedthrough = v; }

    /// Every input and output scaled to unit variance for the identification, the model returned in the data's units.
    Scale(bool) = "scale", "--scale" switch, [all],
        default || on_off(lpv().common.scale),
        parse |n, t| read::flag(n, t)?,
        all |p, v| { p.common_mut().scale = v; }

    /// The operating point: none (the signals as given) or estimate (the means of u and y removed for the identification and recorded in the model, which adds them back when it simulates, predicts and validates).
    Offsets(OffsetMode) = "offsets", "--offsets" value, [all],
        default || common().offsets.to_string(),
        parse |_n, t| read::named(t)?,
        all |p, v| { p.common_mut().offsets = v; }

    /// The memory limit in bytes: a problem estimated to need more is refused before any work, naming what would fit.
    MemoryLimit(u64) = "memory_limit", "--memory-limit-gib" gib, [all],
        default || format!("{} GiB", lpv().common.memory_limit >> 30),
        parse |n, t| read::bytes(n, t)?,
        all |p, v| { p.common_mut().memory_limit = v; }

    /// The refinement of the subspace model on the same data: none, pem (the one-step-ahead prediction error, maximum likelihood; valid in closed loop) or oe (the output error, K held at zero; open-loop data).
    Refine(Refinement) = "refine", "--refine" value, [all],
        default || common().refine.criterion.to_string(),
        parse |_n, t| read::named(t)?,
        all |p, v| { p.common_mut().refine.criterion = v; }

    /// The refinement's most accepted steps.
    RefineIterations(usize) = "refine_iterations", "--refine-iterations" value, [all],
        default || common().refine.max_iterations.to_string(),
        parse |n, t| read::count(n, t)?,
        all |p, v| { p.common_mut().refine.max_iterations = v; }

    /// The refinement stops when a step lowers its cost by less than this fraction.
    RefineTolerance(f64) = "refine_tolerance", "--refine-tolerance" value, [all],
        default || format!("{:e}", common().refine.tolerance),
        parse |n, t| read::real(n, t)?,
        all |p, v| { p.common_mut().refine.tolerance = v; }

    /// The refinement's initial state: estimate (with the model's entries) or zero.
    InitialState(InitialState) = "initial_state", "--initial-state" value, [all],
        default || common().refine.initial_state.to_string(),
        parse |_n, t| read::named(t)?,
        all |p, v| { p.common_mut().refine.initial_state = v; }

    /// The prediction-error refinement's output weight: ml (the inverse of the residuals' covariance, re-estimated after every step: maximum likelihood) or start (the inverse of the start's residual covariance, held: robust where outputs are noise-free).
    RefineWeight(RefineWeight) = "refine_weight", "--refine-weight" value, [all],
        default || common().refine.weight.to_string(),
        parse |_n, t| read::named(t)?,
        all |p, v| { p.common_mut().refine.weight = v; }

    /// The refinement weight's eigenvalue floor: the residuals' covariance, each output divided by its RMS, counts no eigenvalue below this fraction of its largest (keeps the likelihood bounded where outputs are noise-free).
    RefineFloor(f64) = "refine_floor", "--refine-floor" value, [all],
        default || format!("{:e}", common().refine.floor),
        parse |n, t| read::real(n, t)?,
        all |p, v| { p.common_mut().refine.floor = v; }

    /// Where the kernel and primal Gram matrices (LPV) and Θ (periodic) are built: auto (a hardware GPU with f64 shaders for large work, else the CPU), cpu or gpu.
    Backend(BackendChoice) = "backend", "--backend" value, [lpv periodic],
        default || lpv().backend.to_string(),
        parse |_n, t| read::named(t)?,
        lpv |p, v| { p.backend = v; }
        periodic |p, v| { p.backend = v; }

    /// How the LPV regressions are formed: auto (the route planner takes the fastest exact route that fits the memory limit), kernel or primal.
    Form(Form) = "form", "--form" value, [lpv],
        default || lpv().form.to_string(),
        parse |_n, t| read::named(t)?,
        lpv |p, v| { p.form = v; }

    /// The regularisation of the LPV regressions: none, tikhonov:VALUE, tikhonov:gcv, tikhonov:lcurve, tsvd:RANK, tsvd:gcv, tsvd:lcurve, bpdn:VALUE or bpdn:cv (GCV: generalised cross-validation, §4.5.3; lcurve: the L-curve's corner; bpdn: ℓ1-penalised, sparse coefficients on the primal form, cv: λ by a held-out quarter).
    Regularisation(Regularisation) = "regularisation", "--reg" value, [lpv],
        default || lpv().regularisation.to_string(),
        parse |_n, t| read::named(t)?,
        lpv |p, v| { p.regularisation = v; }

    /// Bilinear identification: µ = [1; u] built from the inputs (eq. 4.22), B, C, D, K constant by default.
    Bilinear(bool) = "bilinear", "--bilinear" switch, [lpv],
        default || on_off(lpv().bilinear),
        parse |n, t| read::flag(n, t)?,
        lpv |p, v| { p.bilinear = v; }

    /// Kernel row selection (§4.7): keep this many kernel rows, chosen by pivoted Cholesky.
    Selection(usize) = "selection", "--select" value, [lpv],
        default || "the whole kernel".to_string(),
        parse |n, t| read::count(n, t)?,
        lpv |p, v| { p.selection = select(p.selection, super::params::Selection::Count(v))?; }

    /// Kernel row selection (§4.7): keep rows until the residual falls below this fraction of the largest diagonal.
    SelectionTolerance(f64) = "selection_tolerance", "--select-tol" value, [lpv],
        default || "the whole kernel".to_string(),
        parse |n, t| read::real(n, t)?,
        lpv |p, v| { p.selection = select(p.selection, super::params::Selection::Tolerance(v))?; }

    /// The kernel routes' low-rank factorisation G ≈ L Lᵀ: auto (when the planner estimates it faster), off or always.
    LowRank(LowRank) = "low_rank", "--low-rank" value, [lpv],
        default || lpv().low_rank.to_string(),
        parse |_n, t| read::named(t)?,
        lpv |p, v| { p.low_rank = v; }

    /// Which of B, C, D, K vary, as B=pv,C=const,D=const,K=pv; keys not given keep the method's default (LPV: B, K vary, C, D constant; bilinear: all constant; periodic: B, C, D vary, K constant).
    Structure(String) = "structure", "--structure" value, [lpv periodic],
        default || "the method's".to_string(),
        parse |_n, t| t.to_string(),
        lpv |p, v| { p.structure = Some(Structure::parse(&v, p.resolved_structure())?); }
        periodic |p, v| { p.structure = Some(Structure::parse(&v, p.resolved_structure())?); }

    /// The scheduling period in samples.
    Period(usize) = "period", "--period" value, [periodic],
        default || "required".to_string(),
        parse |n, t| read::count(n, t)?,
        periodic |p, v| { p.period = Some(v); }

    /// The CCA regularisation ν1 > 0 on UᵀU (§3.4.2).
    Nu1(f64) = "nu1", "--nu1" value, [periodic],
        default || format!("{:e}", periodic().nu1),
        parse |n, t| read::real(n, t)?,
        periodic |p, v| { p.nu1 = v; }

    /// The CCA regularisation ν2 > 0 on ΘᵀΘ (§3.4.2).
    Nu2(f64) = "nu2", "--nu2" value, [periodic],
        default || format!("{:e}", periodic().nu2),
        parse |n, t| read::real(n, t)?,
        periodic |p, v| { p.nu2 = v; }

    /// The almost-periodic grouping tolerance (§3.7.1): window starts join the phase of the first period whose scheduling window matches within it (max-abs).
    AlmostPeriodic(f64) = "almost_periodic", "--almost-periodic" value, [periodic],
        default || "exactly periodic".to_string(),
        parse |n, t| read::real(n, t)?,
        periodic |p, v| { p.almost_periodic = Some(v); }

    /// How the common state basis is fixed: cca (the thesis's CCA alone), refined (the CCA, then the misfit minimised) or auto (the CCA candidates and both refinements, keeping the model whose one-period transition radius agrees with the local models' and, among those, that simulates the identification data best where the data's transition contracts (radius ≤ 0.95), or has the lowest misfit where it does not).
    Basis(Basis) = "basis", "--basis" value, [periodic],
        default || periodic().basis.to_string(),
        parse |_n, t| read::named(t)?,
        periodic |p, v| { p.basis = v; }

    /// The intersection problem's form: kernel (Theorem 3.2's kernel Θ) or explicit (Theorem 3.1's M; small f and m only).
    Cca(CcaForm) = "cca", "--cca" value, [periodic],
        default || periodic().cca.to_string(),
        parse |_n, t| read::named(t)?,
        periodic |p, v| { p.cca = v; }

    /// A constant A (the structure's A), for a rotor whose input and output maps turn with the azimuth (§3.9).
    ConstantA(bool) = "constant_a", "--constant-a" switch, [periodic],
        default || on_off(periodic().resolved_structure().a == Dependence::Constant),
        parse |n, t| read::flag(n, t)?,
        periodic |p, v| { *p = p.clone().constant_a(v); }
}

/// A kernel row selection, refused where the other kind is already set
/// (a count and a tolerance are exclusive).
fn select(now: super::params::Selection, new: super::params::Selection) -> Result<super::params::Selection> {
    use super::params::Selection;
    match (now, new) {
        (Selection::Count(_), Selection::Tolerance(_)) => {
            Err(Error::param("selection_tolerance", "cannot be set with `selection`: keep a count of rows or a tolerance"))
        }
        (Selection::Tolerance(_), Selection::Count(_)) => {
            Err(Error::param("selection", "cannot be set with `selection_tolerance`: keep a count of rows or a tolerance"))
        }
        _ => Ok(new),
    }
}

impl Params {
    /// Sets several parameters in the table's order, whatever order they
    /// come in: `bilinear` before `structure` (whose keys not given keep
    /// the bilinear default), and `structure` before `constant_a`.
    pub fn set_all(&mut self, settings: impl IntoIterator<Item = Setting>) -> Result<()> {
        let rank = |s: &Setting| Setting::NAMES.iter().position(|n| *n == s.field());
        let mut settings: Vec<Setting> = settings.into_iter().collect();
        settings.sort_by_key(rank);
        settings.into_iter().try_for_each(|s| self.set(s))
    }
}

impl Parameter {
    /// The parameter of this field name.
    pub fn named(name: &str) -> Option<&'static Parameter> {
        PARAMETERS.iter().find(|p| p.name == name)
    }
}
