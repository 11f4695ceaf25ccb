//! The identification parameters' flags, made from the library's table of
//! parameters (`identify::PARAMETERS`): each entry's flag, how it takes its
//! value, its families, doc line and default become one clap argument, so
//! a parameter added to the table is a flag of `identify` and `montecarlo`
//! with no edit here.

use clap::{Arg, ArgAction, ArgMatches, Args, Command, FromArgMatches};
use lpvsid::identify::{FamilyName, Parameter, Params, Setting, Takes, PARAMETERS};
use lpvsid::{Error, Result};

/// The parameter flags given on a command line, as the table's entries
/// with their text (none for a switch). `STUDY`: the flags of
/// `montecarlo`, whose runs are on the CPU backend, so `--backend` is no
/// flag there.
#[derive(Clone, Debug, Default)]
pub(crate) struct ParamFlags<const STUDY: bool> {
    given: Vec<(&'static Parameter, Option<String>)>,
}

/// The flags of `identify`.
pub(crate) type IdentifyFlags = ParamFlags<false>;
/// The flags of `montecarlo`: every parameter but the backend.
pub(crate) type StudyFlags = ParamFlags<true>;

impl<const STUDY: bool> ParamFlags<STUDY> {
    fn parameters() -> impl Iterator<Item = &'static Parameter> {
        PARAMETERS.iter().filter(|p| !(STUDY && p.name == "backend"))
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

/// The help line of a parameter's flag: which methods have it, what it
/// does, and its default.
fn help(p: &Parameter) -> String {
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
    format!("{who}{doc} [default: {}]", (p.default)())
}

impl<const STUDY: bool> Args for ParamFlags<STUDY> {
    fn augment_args(mut cmd: Command) -> Command {
        for p in Self::parameters() {
            let long = p.flag.trim_start_matches("--");
            let arg = Arg::new(p.name).long(long).help(help(p)).help_heading("Identification parameters");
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

impl<const STUDY: bool> FromArgMatches for ParamFlags<STUDY> {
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
