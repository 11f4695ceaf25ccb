//! The identification parameters' flags, made from the library's table of
//! parameters (`identify::PARAMETERS`): each entry's flag, how it takes its
//! value, its families, doc line and default become one clap argument, so
//! a parameter added to the table is a flag of `identify` and `montecarlo`
//! (and, a refinement setting, of `refine`) with no edit here.

use clap::{Arg, ArgAction, ArgMatches, Args, Command, FromArgMatches};
use lpvsid::identify::{FamilyName, Parameter, Params, Setting, Takes, PARAMETERS};
use lpvsid::{Error, Result};

/// The parameter flags given on a command line, as the table's entries
/// with their text (none for a switch). `WHICH` says which of the table's
/// entries are flags: [`IDENTIFY`], [`STUDY`] or [`REFINE`].
#[derive(Clone, Debug, Default)]
pub(crate) struct ParamFlags<const WHICH: u8> {
    given: Vec<(&'static Parameter, Option<String>)>,
}

/// Every parameter (`identify`).
const IDENTIFY: u8 = 0;
/// Every parameter but the backend (`montecarlo`, whose runs are on the
/// CPU backend).
const STUDY: u8 = 1;
/// The refinement's settings (`refine`, which refines a model it is given).
const REFINE: u8 = 2;

/// The flags of `identify`.
pub(crate) type IdentifyFlags = ParamFlags<IDENTIFY>;
/// The flags of `montecarlo`: every parameter but the backend.
pub(crate) type StudyFlags = ParamFlags<STUDY>;
/// The flags of `refine`: the refinement's settings.
pub(crate) type RefineFlags = ParamFlags<REFINE>;

/// Whether a table entry is one of the refinement's settings
/// ([`RefineSettings`](lpvsid::refine::RefineSettings)'s fields).
fn of_refinement(p: &Parameter) -> bool {
    p.name.starts_with("refine") || p.name == "initial_state"
}

impl<const WHICH: u8> ParamFlags<WHICH> {
    fn parameters() -> impl Iterator<Item = &'static Parameter> {
        PARAMETERS.iter().filter(|p| match WHICH {
            STUDY => p.name != "backend",
            REFINE => of_refinement(p),
            _ => true,
        })
    }

    /// Sets the parameters given on `params`, in the table's order; the
    /// library refuses, by name, those the method does not have.
    pub(crate) fn apply(&self, params: &mut Params) -> Result<()> {
        let settings = self.given.iter().map(|(p, text)| setting(p, text.as_deref())).collect::<Result<Vec<_>>>()?;
        params.set_all(settings)
    }

    /// Whether the flag of field `name` was given.
    pub(crate) fn has(&self, name: &str) -> bool {
        self.given.iter().any(|(p, _)| p.name == name)
    }
}

/// The setting a flag stands for.
fn setting(p: &Parameter, text: Option<&str>) -> Result<Setting> {
    match (p.takes, text) {
        (Takes::Switch, _) => Setting::parse(p.name, "true"),
        (Takes::SwitchOff, _) => Setting::parse(p.name, "false"),
        (Takes::Gib, Some(t)) => {
            let gib = t.trim().parse::<f64>().ok().filter(|g| g.is_finite() && *g > 0.0);
            let gib = gib.ok_or_else(|| Error::InvalidOption { option: p.flag.into(), message: format!("must be positive, got {t}") })?;
            Setting::parse(p.name, &((gib * (1u64 << 30) as f64) as u64).to_string())
        }
        (Takes::Value, Some(t)) => Setting::parse(p.name, t),
        (_, None) => Err(Error::InvalidOption { option: p.flag.into(), message: "needs a value".into() }),
    }
}

impl RefineFlags {
    /// The refinement's settings as given, the rest at their defaults; the
    /// criterion, which `refine` needs, is pem unless given.
    pub(crate) fn settings(&self) -> Result<lpvsid::refine::RefineSettings> {
        let mut params = Params::Lti(lpvsid::identify::LtiParams::new(lpvsid::identify::Variant::Opt, 1, 1));
        if !self.has("refine") {
            params.set(Setting::Refine(lpvsid::refine::Refinement::Pem))?;
        }
        self.apply(&mut params)?;
        Ok(params.common().refine)
    }
}

/// The help line of a parameter's flag: which methods have it, what it
/// does, and its default (`refine`'s own default for the criterion, where
/// `refine` is the command).
fn help(p: &Parameter, which: u8) -> String {
    let who = match p.families {
        [FamilyName::Lpv] => "LPV methods: ",
        [FamilyName::Periodic] => "Periodic methods: ",
        [FamilyName::Lpv, FamilyName::Periodic] => "LPV and periodic methods: ",
        _ => "",
    };
    let doc = p.doc.trim().trim_end_matches('.');
    let doc = match p.takes {
        Takes::SwitchOff => format!("{doc}; the flag sets it false"),
        Takes::Gib => doc.replacen(" in bytes", " in GiB", 1),
        _ => doc.to_string(),
    };
    // After "LPV methods: " the doc line goes on in lower case.
    let doc = match doc.chars().next() {
        Some(c) if !who.is_empty() => c.to_lowercase().chain(doc.chars().skip(1)).collect(),
        _ => doc,
    };
    let default = if which == REFINE && p.name == "refine" { "pem".to_string() } else { (p.default)() };
    format!("{who}{doc} [default: {default}]")
}

impl<const WHICH: u8> Args for ParamFlags<WHICH> {
    fn augment_args(mut cmd: Command) -> Command {
        for p in Self::parameters() {
            let long = p.flag.trim_start_matches("--");
            let heading = if WHICH == REFINE { "Refinement settings" } else { "Identification parameters" };
            let arg = Arg::new(p.name).long(long).help(help(p, WHICH)).help_heading(heading);
            let arg = match p.takes {
                Takes::Switch | Takes::SwitchOff => arg.action(ArgAction::SetTrue),
                Takes::Value | Takes::Gib => {
                    arg.action(ArgAction::Set).allow_negative_numbers(true).value_name(long.replace('-', "_").to_uppercase())
                }
            };
            cmd = cmd.arg(arg);
        }
        cmd
    }

    fn augment_args_for_update(cmd: Command) -> Command {
        Self::augment_args(cmd)
    }
}

impl<const WHICH: u8> FromArgMatches for ParamFlags<WHICH> {
    fn from_arg_matches(m: &ArgMatches) -> std::result::Result<Self, clap::Error> {
        let mut flags = ParamFlags { given: Vec::new() };
        flags.update_from_arg_matches(m)?;
        Ok(flags)
    }

    fn update_from_arg_matches(&mut self, m: &ArgMatches) -> std::result::Result<(), clap::Error> {
        for p in Self::parameters() {
            let value = match p.takes {
                Takes::Switch | Takes::SwitchOff => m.get_flag(p.name).then_some(None),
                Takes::Value | Takes::Gib => m.get_one::<String>(p.name).map(|t| Some(t.clone())),
            };
            if let Some(value) = value {
                self.given.retain(|(q, _)| q.name != p.name);
                self.given.push((p, value));
            }
        }
        Ok(())
    }
}
