//! Identification methods. Each method turns a [`Dataset`] into a
//! [`Projection`] (Γ·K·Z0, its singular values and the states); the order
//! is then chosen (given, or the largest gap) and [`realise`] regresses the
//! system matrices for the chosen [`Structure`]. The pipeline is split
//! where users stop and look: project once, inspect the singular values,
//! realise for one or several orders.
//!
//! Implemented here: LTI PBSID and PBSIDopt (thesis appendix B).

mod lti;
mod projection;
mod realise;

pub use projection::Projection;
pub use realise::realise;

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::model::{LpvModel, Structure};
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
}

impl Method {
    /// The method names the CLI accepts, in the order of [`Method::ALL`].
    pub const NAMES: &'static [&'static str] = &["lti-pbsid", "lti-pbsid-opt"];
    /// Every method.
    pub const ALL: &'static [Method] = &[Method::LtiPbsid, Method::LtiPbsidOpt];

    /// The method's CLI name.
    pub fn name(self) -> &'static str {
        Method::NAMES[Method::ALL.iter().position(|&m| m == self).expect("every method is in ALL")]
    }

    /// Whether the method builds Γ·K by the PBSIDopt (shifted, block
    /// triangular) construction, which needs f ≤ p.
    pub fn is_opt(self) -> bool {
        matches!(self, Method::LtiPbsidOpt)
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
            .ok_or_else(|| Error::UnknownMethod(s.to_string()))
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
}

impl Options {
    /// Options with the given method and windows, order by the largest gap,
    /// with feed-through.
    pub fn new(method: Method, past: usize, future: usize) -> Self {
        Options { method, past, future, order: Order::LargestGap, feedthrough: true }
    }

    /// The options as recorded in the model's `method` field.
    pub fn to_json(&self, order: usize) -> serde_json::Value {
        serde_json::json!({
            "name": self.method.name(),
            "past": self.past,
            "future": self.future,
            "order": order,
            "order_choice": match self.order { Order::Fixed(_) => "given", Order::LargestGap => "largest-gap" },
            "feedthrough": self.feedthrough,
        })
    }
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
}

/// Step 1 of every method: the projection Γ·K·Z0 and its SVD. Validates
/// the options against the data first.
pub fn project(data: &Dataset, opts: &Options) -> Result<Projection> {
    if data.outputs() == 0 {
        return Err(Error::NoOutputs);
    }
    if opts.method.is_opt() && opts.future > opts.past {
        return Err(Error::option(
            "--future",
            format!("{} needs f ≤ p (block rows i ≥ p vanish under the PBSIDopt approximation); got f = {} > p = {}", opts.method, opts.future, opts.past),
        ));
    }
    if let Order::Fixed(n) = opts.order {
        if n == 0 {
            return Err(Error::option("--order", "the order must be at least 1"));
        }
        if n > opts.future * data.outputs() {
            return Err(Error::OrderTooLarge { order: n, max: opts.future * data.outputs(), future: opts.future, outputs: data.outputs() });
        }
    }
    match opts.method {
        Method::LtiPbsid | Method::LtiPbsidOpt => lti::project(&data.without_scheduling(), opts),
    }
}

/// The whole pipeline: project, choose the order, realise (C, D, then A, B, K).
pub fn identify(data: &Dataset, opts: &Options) -> Result<Identified> {
    let projection = project(data, opts)?;
    let order = match opts.order {
        Order::Fixed(n) => n,
        Order::LargestGap => projection.largest_gap_order(),
    };
    let model = projection.realise(data, order, opts)?;
    Ok(Identified { model, projection, order })
}

impl Projection {
    /// Realises the model of order `n` from this projection (step 2 of the
    /// pipeline; call it for several orders without projecting again).
    pub fn realise(&self, data: &Dataset, n: usize, opts: &Options) -> Result<LpvModel> {
        let states = self.states(n)?;
        let lti_data = data.without_scheduling();
        let mut model = realise(&lti_data, states.as_ref(), self.first_sample(), Structure::CONSTANT, opts.feedthrough)?;
        model.method = opts.to_json(n);
        model.singular_values = self.singular_values().to_vec();
        model.sample_time = data.sample_time();
        Ok(model)
    }
}
