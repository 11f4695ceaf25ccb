//! # lpvsid
//!
//! Predictor-based subspace identification of linear parameter-varying
//! (LPV) and LTI state-space models from measured input, output and
//! scheduling data, after J.W. van Wingerden, *Control of wind turbines with
//! 'smart' rotors: proof of concept & LPV subspace identification* (TU
//! Delft, 2008).
//!
//! The pipeline runs in one direction:
//!
//! ```text
//! Dataset ──► identify::project ──► Projection ──► states(n) ──► realise ──► LpvModel
//!                                   (Γ·K·Z0, singular values)                simulate · predict · VAF · frozen LTI · Bode
//! ```
//!
//! Layout everywhere: matrices have one row per channel and one column per
//! sample (u is r×N, y is l×N, mu is m×N).
//!
//! ```
//! use lpvsid::{cases::ClosedLoopLti, identify::{identify, LtiParams, Order}, score::vaf};
//! let exp = ClosedLoopLti::builtin().generate(2000, Some(30.0), 7)?;
//! let params = LtiParams::opt(10, 10).order(Order::Fixed(4));
//! let id = identify(&exp.train, &params)?;
//! let y_hat = id.model.simulate(&exp.validation, None)?;
//! let scores = vaf(exp.validation.y(), y_hat.as_ref())?;
//! assert!(scores.iter().all(|&v| v > 95.0));
//! # Ok::<(), lpvsid::Error>(())
//! ```
#![warn(missing_docs)]
// `!(x > 0.0)` and the like are deliberate: they reject NaN along with the
// out-of-range values, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

#[cfg(feature = "cases")]
pub mod bench;
#[cfg(feature = "cases")]
pub mod cases;
mod choice;
mod cost;
pub mod data;
mod error;
/// The wgpu backend, at its old path (it lives in [`kernel::gpu`]).
#[cfg(feature = "gpu")]
pub use kernel::gpu;
pub mod identify;
pub mod kernel;
pub mod linalg;
pub mod model;
pub mod output;
#[cfg(feature = "plot")]
pub mod plot;
pub mod refine;
#[cfg(all(feature = "plot", feature = "cases"))]
pub mod report;
pub mod score;
pub mod signal;
pub mod solve;
#[cfg(feature = "cases")]
pub mod study;
pub mod validate;

pub use data::Dataset;
pub use error::{Error, Result};
pub use identify::{fit, identify, Problem};
pub use model::{LpvModel, LtiModel, Structure};

/// The library's version (the crate's, from Cargo.toml): what `lpvsid
/// --version` prints and the Python package's `__version__`.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The README's code examples, compiled and run as doctests so the README
/// cannot drift from the API.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

#[doc = include_str!("../docs/guide.md")]
#[cfg(doctest)]
pub struct GuideDoctests;
