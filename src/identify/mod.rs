//! Identification methods. Each method turns a [`Dataset`] into a
//! [`Projection`] (Γ·K·Z0, its singular values and the states); the order
//! is then chosen (given, or the largest gap) and [`realise`] regresses the
//! system matrices for the chosen [`Structure`](crate::Structure). The pipeline is split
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

mod family;
mod identified;
mod lpv;
mod lti;
mod params;
mod periodic;
mod plan;
mod prepare;
mod problem;
mod projection;
mod realise;
mod settings;
pub mod summed;
mod windows;

pub use identified::{Identified, OFFSET_RATIO, SUMMARY_REGRESSIONS, UNDERDETERMINED_RATIO};
pub(crate) use lpv::update_column;
pub use params::{
    Basis, CcaForm, Checked, Common, Form, LowRank, LpvChecked, LpvParams, LtiChecked, LtiParams, Method, OffsetMode, Order, ParamGuard,
    Params, PeriodicChecked, PeriodicParams, Route, Selection, Variant, Windows, DEFAULT_MEMORY_LIMIT, DEFAULT_NU1, DEFAULT_NU2,
    HUGE_VALUE, PERIODIC_STRUCTURE,
};
pub use periodic::{PeriodicReport, EXPLICIT_M_MAX_COLUMNS};
pub use plan::{Plan, Rates, RouteEstimate};
pub(crate) use plan::{EIG_LARGE_RATE_ROWS, EIG_RATE_ROWS};
pub use problem::Problem;
pub use projection::Projection;
pub use realise::realise;
pub use settings::{FamilyName, Parameter, Setting, Takes, PARAMETERS};
pub use windows::{choose_past, placeholder_past, WindowCandidate, WindowChoice, WindowCriterion, AUTO_PAST, HELD_OUT};

use crate::data::Dataset;
use crate::error::Result;

/// Checks the parameters and binds them to the data: the [`Problem`] every
/// entry point works on.
fn bind(data: &Dataset, params: &impl ParamGuard) -> Result<Problem<'static>> {
    params.check()?.into().bind(data)
}

/// The whole pipeline: check, bind (shape, scale, plan), choose the backend
/// the parameters ask for, project, choose the order, realise (C, D, then
/// A, B, K). The one-line form of `params.check()?.bind(&data)?.identify()`.
pub fn identify(data: &Dataset, params: &impl ParamGuard) -> Result<Identified> {
    bind(data, params)?.identify()
}

/// Step 1 of every method, bound to its data: the projection Γ·K·Z0 and its
/// SVD, keeping the working data, scales and parameters, so that
/// [`Projection::realise`] needs only the order. The one-line form of
/// `params.check()?.bind(&data)?.project()`.
///
/// ```
/// # use lpvsid::{cases::Verdult, identify::LpvParams};
/// let exp = Verdult::builtin().generate(600, Some(40.0), 1)?;
/// let proj = lpvsid::fit(&exp.train, &LpvParams::opt(3, 3))?;
/// let sv = proj.singular_values();
/// let model = proj.realise(4)?;
/// assert_eq!((model.order(), sv.len()), (4, 9));
/// # Ok::<(), lpvsid::Error>(())
/// ```
pub fn fit(data: &Dataset, params: &impl ParamGuard) -> Result<Projection> {
    bind(data, params)?.project()
}

/// Plans `identify(data, params)` without doing it (see [`Plan`]): the
/// route, its flops, seconds and peak bytes, and the routes considered.
/// Validates the parameters and data first, and refuses, before any work, a
/// problem whose cheapest exact route is over the memory limit, naming the
/// route, its estimate and what would fit.
pub fn plan(data: &Dataset, params: &impl ParamGuard) -> Result<Plan> {
    Ok(bind(data, params)?.plan().clone())
}
