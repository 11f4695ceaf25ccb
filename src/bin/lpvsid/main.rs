//! The `lpvsid` command line: a thin layer over the library, one file per
//! command. Every error is one line on stderr and exit code 2.

use clap::{Args, Parser, Subcommand};
use lpvsid::cases::{Bilinear, ClosedLoopLti, Experiment, Verdult};
use lpvsid::data::{CsvColumns, CsvLoad};
use lpvsid::identify::{LpvParams, Method, Order, Params};
use lpvsid::kernel::gpu::{select_backend, BackendChoice};
use lpvsid::score::{eigenvalue_errors, vaf};
use lpvsid::solve::Regularisation;
use lpvsid::{Dataset, Error, LpvModel, Result};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

mod alloc;
mod bench;
mod demo;

#[global_allocator]
static ALLOCATOR: alloc::Counting = alloc::Counting;
mod export;
mod flags;
mod identify;
mod plot;
mod report;
mod study;
mod validate;

use bench::{bench_cmd, BenchArgs};
use demo::{demo_cmd, DemoArgs};
use export::{export_cmd, ExportArgs};
use flags::{IdentifyFlags, StudyFlags};
use identify::{identify_cmd, IdentifyArgs};
use plot::{plot_cmd, PlotArgs};
use report::{report_cmd, ReportArgs};
use study::{generate_cmd, montecarlo_cmd, summarize_cmd, GenerateArgs, MonteCarloArgs, SummarizeArgs};
use validate::{refine_cmd, simulate_cmd, validate_cmd, RefineArgs, SimulateArgs, ValidateArgs};

#[derive(Parser)]
#[command(name = "lpvsid", version, about = "Predictor-based subspace identification of LTI and LPV state-space models (PBSID / PBSIDopt)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Identify a model from a CSV data set and write it as JSON.
    Identify(IdentifyArgs),
    /// Score a model on a data set (VAF per output, simulated from the inputs).
    Validate(ValidateArgs),
    /// Simulate a model's outputs (noise-free) for the inputs of a data set.
    Simulate(SimulateArgs),
    /// Refine a model on a data set by the prediction error (pem) or the output error (oe), keeping its structure.
    Refine(RefineArgs),
    /// Run the main job on built-in data: generate, identify, validate, print a table.
    Demo(DemoArgs),
    /// Time kernel LPV-PBSIDopt + Tikhonov/GCV on Verdult's benchmark over N, routes and backends.
    Bench(BenchArgs),
    /// List the built-in cases of the thesis.
    Cases,
    /// Write a case's identification and validation data (CSV) and true model (JSON).
    Generate(GenerateArgs),
    /// Run a seeded Monte-Carlo study of a case, one JSON line per run.
    Montecarlo(MonteCarloArgs),
    /// Merge results files (shards) and print mean / median / spread per output.
    Summarize(SummarizeArgs),
    /// Plot results files (or a model) as SVG or PNG, by the --out extension.
    Plot(PlotArgs),
    /// Write a model for MATLAB (.mat), NumPy (.npz) or python-control (.py).
    Export(ExportArgs),
    /// One self-contained HTML page of a study's results files, or of a model (--model) on validation data.
    Report(ReportArgs),
}

/// A data file and the columns to read from it, for every command that
/// reads data.
#[derive(Args, Clone, Default)]
struct DataArgs {
    /// The data (CSV with a header row, NumPy .npz or MATLAB .mat); repeat for several experiments (records with the same channels, no window spans two of them).
    #[arg(long = "data", required = true, value_name = "FILE")]
    paths: Vec<PathBuf>,
    /// Input columns, comma separated (default: every u<k>; "" for none).
    #[arg(long, value_delimiter = ',')]
    inputs: Option<Vec<String>>,
    /// Output columns, comma separated (default: every y<k>).
    #[arg(long, value_delimiter = ',')]
    outputs: Option<Vec<String>>,
    /// Scheduling columns, comma separated (default: every mu<k>; "" for none).
    #[arg(long, value_delimiter = ',')]
    scheduling: Option<Vec<String>>,
}

impl DataArgs {
    /// The files read with `columns`, as one data set: several `--data`
    /// are several experiments, each named by its file.
    fn load(&self, columns: &CsvColumns) -> Result<Dataset> {
        let parts = self.paths.iter().map(|p| load(p, columns.clone())).collect::<Result<Vec<_>>>()?;
        if parts.len() == 1 {
            return Ok(parts.into_iter().next().expect("one part"));
        }
        let named: Vec<Dataset> = parts.into_iter().zip(&self.paths).map(|(d, p)| d.with_name(p.display().to_string())).collect();
        Dataset::join(&named)
    }

    /// The data's name in messages: the file, or the files.
    fn source(&self) -> String {
        self.paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    }

    fn to_columns(&self) -> CsvColumns {
        let clean =
            |v: &Option<Vec<String>>| v.as_ref().map(|l| l.iter().map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect());
        CsvColumns {
            inputs: clean(&self.inputs),
            outputs: clean(&self.outputs),
            scheduling: clean(&self.scheduling),
            outputs_optional: false,
        }
    }
}

fn parse_case(s: &str) -> std::result::Result<lpvsid::study::Case, String> {
    s.parse::<lpvsid::study::Case>().map_err(|e| e.to_string())
}

fn parse_snr(s: &Option<String>, default: Option<f64>) -> Result<Option<f64>> {
    match s.as_deref() {
        None => Ok(default),
        Some("inf") | Some("∞") => Ok(None),
        Some(v) => v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .map(Some)
            .ok_or_else(|| Error::InvalidOption { option: "--snr".into(), message: format!("'{v}': a number of dB or inf") }),
    }
}

/// Names the data's file(s) in front of an error about the data
/// ([`Error::in_file`]: an error about one experiment of several names it
/// already).
fn data_error(source: &str) -> impl Fn(Error) -> Error + '_ {
    move |e| if e.is_data_error() { e.in_file(source) } else { e }
}

fn load(path: &Path, columns: CsvColumns) -> Result<Dataset> {
    // Every error about a file's contents names the file.
    // CSV, NumPy .npz or MATLAB .mat, told apart by the first bytes.
    // Where no scheduling columns are asked for (LTI and bilinear methods,
    // or `--scheduling ""`), the file's `mu<k>` columns are left out as
    // expected: no note for them.
    let no_scheduling = columns.scheduling.as_ref().is_some_and(|s| s.is_empty());
    let (CsvLoad { data, ignored, time_column }, orientation) = Dataset::read_file(path, &columns).map_err(|e| match e {
        Error::Io { .. } | Error::DataFile { .. } => e,
        e => e.in_file(&path.display().to_string()),
    })?;
    if let Some(note) = orientation {
        eprintln!("note: {}: {}", path.display(), cli_words(&note));
    }
    let is_mu = |c: &str| c.strip_prefix("mu").is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()));
    let noted: Vec<&str> = ignored.iter().map(String::as_str).filter(|c| !(no_scheduling && is_mu(c))).collect();
    if !noted.is_empty() {
        eprintln!("note: {}: ignoring columns {}", path.display(), noted.join(", "));
    }
    if let (Some(t), Some(dt)) = (time_column, data.sample_time()) {
        eprintln!("note: {}: sample time {dt} s from column '{t}'", path.display());
    }
    Ok(data)
}

/// Columns for data a model is applied to: an LTI model (m = 1) reads no
/// scheduling unless asked to.
fn model_columns(model: &LpvModel, args: &DataArgs) -> CsvColumns {
    let mut c = args.to_columns();
    if model.scheduling() == 1 && c.scheduling.is_none() {
        c.scheduling = Some(vec![]);
    }
    c
}

/// The library names its parameters as fields (`past`, `regularisation`),
/// in backticks; the command line's messages name the flags instead. The
/// identification parameters' flags are in the library's table
/// (`identify::PARAMETERS`); this one maps the other fields.
const OTHER_FLAGS: &[(&str, &str)] = &[
    ("past", "--past"),
    ("future", "--future"),
    ("method", "--method"),
    ("inputs", "--inputs"),
    ("outputs", "--outputs"),
    ("scheduling", "--scheduling"),
    ("routes", "--routes"),
    ("input", "--input"),
    ("output", "--output"),
    ("model", "--model"),
    ("out", "--out"),
    ("mu", "--mu"),
    ("case", "--case"),
    ("shard", "--shard"),
    ("resume", "--resume"),
    // Parameters with no flag of their own, named as words.
    ("results", "results"),
    ("sample time", "sample time"),
    ("scheduling range", "scheduling range"),
    ("plant", "plant"),
    ("frequency", "frequency"),
];

/// A library message in the command line's words: `` `name` `` becomes the
/// flag of field `name` and `` `name = value` `` becomes "flag value";
/// backticked text that is no parameter is left as it is.
fn cli_words(msg: &str) -> String {
    // The identification parameters' flags come from the library's table.
    let flag = |name: &str| {
        lpvsid::identify::Parameter::named(name)
            .map(|p| p.flag)
            .or_else(|| OTHER_FLAGS.iter().find(|(f, _)| *f == name).map(|(_, flag)| *flag))
    };
    let mut out = String::with_capacity(msg.len());
    let mut rest = msg;
    while let Some(i) = rest.find('`') {
        let Some(j) = rest[i + 1..].find('`') else { break };
        let span = &rest[i + 1..i + 1 + j];
        let (name, value) = match span.split_once(" = ") {
            Some((n, v)) => (n.trim(), Some(v.trim())),
            None => (span.trim(), None),
        };
        out.push_str(&rest[..i]);
        match flag(name) {
            Some(f) => {
                out.push_str(f);
                if let Some(v) = value {
                    out.push(' ');
                    out.push_str(v);
                }
            }
            None => out.push_str(&rest[i..i + 2 + j]),
        }
        rest = &rest[i + 2 + j..];
    }
    out.push_str(rest);
    out
}

fn run(cli: Cli) -> Result<()> {
    match &cli.command {
        Command::Identify(a) => identify_cmd(a),
        Command::Validate(a) => validate_cmd(a),
        Command::Simulate(a) => simulate_cmd(a),
        Command::Refine(a) => refine_cmd(a),
        Command::Demo(a) => demo_cmd(a),
        Command::Bench(a) => bench_cmd(a),
        Command::Cases => {
            for c in lpvsid::study::Case::ALL {
                println!("{:<22} {}", c.name(), cli_words(c.description()));
            }
            Ok(())
        }
        Command::Generate(a) => generate_cmd(a),
        Command::Montecarlo(a) => montecarlo_cmd(a),
        Command::Summarize(a) => summarize_cmd(a),
        Command::Plot(a) => plot_cmd(a),
        Command::Export(a) => export_cmd(a),
        Command::Report(a) => report_cmd(a),
    }
}

fn main() -> ExitCode {
    alloc::keep_freed_memory();
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        if msg.contains("Broken pipe") {
            // The reader went away (`lpvsid … | head`): stop quietly, as a
            // SIGPIPE would.
            std::process::exit(141);
        }
        eprintln!("lpvsid: internal error (please report): {msg}");
    }));
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand)
            {
                let _ = e.print();
                return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand { ExitCode::from(2) } else { ExitCode::SUCCESS };
            }
            // clap spreads one problem over several lines (the problem, the
            // arguments concerned, a usage line, a hint): join the first part.
            let text = e.to_string();
            let problem: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .filter(|l| !l.is_empty())
                .collect();
            eprintln!("lpvsid: {}", problem.join(" ").trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    match std::panic::catch_unwind(|| run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("lpvsid: {}", cli_words(&e.to_string()));
            ExitCode::from(2)
        }
        Err(_) => ExitCode::from(2),
    }
}

/// The stage of a long identification on a spinner, on a terminal only:
/// nothing is printed when stderr is not a terminal.
#[derive(Clone)]
struct Stage {
    bar: Option<indicatif::ProgressBar>,
}

impl Stage {
    fn new() -> Self {
        if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
            return Stage { bar: None };
        }
        let bar = indicatif::ProgressBar::new_spinner();
        if let Ok(style) = indicatif::ProgressStyle::with_template("{spinner} {msg} ({elapsed})") {
            bar.set_style(style);
        }
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
        Stage { bar: Some(bar) }
    }

    fn set(&self, stage: &str) {
        if let Some(bar) = &self.bar {
            bar.set_message(stage.to_string());
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
