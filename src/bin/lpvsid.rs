//! The `lpvsid` command line: a thin layer over the library. Every error is
//! one line on stderr and exit code 2.

use clap::{Args, Parser, Subcommand};
use lpvsid::cases::{Bilinear, ClosedLoopLti, Experiment, Verdult};
use lpvsid::data::{CsvColumns, CsvLoad};
use lpvsid::identify::{self, Basis, CcaForm, Form, LowRank, Method, Options, Order, Selection};
use lpvsid::kernel::gpu::{select_backend, select_backend_for, BackendChoice};
use lpvsid::score::{eigenvalue_errors, vaf};
use lpvsid::solve::Regularisation;
use lpvsid::Structure;
use lpvsid::{Dataset, Error, LpvModel, Result};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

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
}

/// The plots of `lpvsid plot`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum PlotKind {
    /// Validation VAF histogram per output, range fitted to the data (--bins thesis: Fig. 3.4, 3.9's 2 % bins over 0–100 %).
    Histogram,
    /// Eigenvalues of the local A_i of every run against the true ones (Fig. 3.3, 4.3).
    Eigenvalues,
    /// Frozen-scheduling Bode magnitude of every run's model against the truth (Fig. 3.10, 4.8).
    Bode,
    /// Mean VAF against the past window p, over studies with different --past (Fig. 4.4).
    VafVsPast,
    /// Singular values for the order choice, the chosen order marked (median and range over runs, or of --model).
    SingularValues,
    /// A model's GCV curves (--model; one per regression, the chosen λ or rank marked).
    Gcv,
}

#[derive(Args)]
struct PlotArgs {
    /// What to plot.
    #[arg(value_enum)]
    kind: PlotKind,
    /// Results files (JSON lines from `montecarlo`), e.g. one per shard.
    files: Vec<PathBuf>,
    /// singular-values: plot this model's singular values instead of results; gcv: the model.
    #[arg(long)]
    model: Option<PathBuf>,
    /// histogram: "fitted" (about 20 bins over the data's range), "thesis" (2 % bins over 0–100 %), or a bin width in %.
    #[arg(long, default_value = "fitted", value_parser = parse_bins)]
    bins: lpvsid::plot::results::Bins,
    /// The true model (JSON); default: the results' case's true system.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Draw no true system.
    #[arg(long, conflicts_with = "truth")]
    no_truth: bool,
    /// bode: the frozen scheduling µ (comma separated, m values); default the first local model, µ = [1, 0, …].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    mu: Option<Vec<f64>>,
    /// bode: input channel (1-based).
    #[arg(long, default_value_t = 1)]
    input: usize,
    /// bode: output channel (1-based).
    #[arg(long, default_value_t = 1)]
    output: usize,
    /// Title (default: from the kind and the case).
    #[arg(long)]
    title: Option<String>,
    /// Where to write the plot: a .svg or .png file.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct GenerateArgs {
    /// The case (see `lpvsid cases`).
    #[arg(long, value_parser = parse_case)]
    case: lpvsid::study::Case,
    /// Samples (default: the case's).
    #[arg(long)]
    samples: Option<usize>,
    /// SNR in dB (default: the case's; "inf" for noise-free).
    #[arg(allow_negative_numbers = true, long)]
    snr: Option<String>,
    /// Seed (with --run: the study's master seed).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the data of run R of a `montecarlo` study with master seed --seed.
    #[arg(long)]
    run: Option<u64>,
    /// Output folder (train.csv, validation.csv, true-model.json; for closed-loop validation also controller.json and validation-reference.csv).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct MonteCarloArgs {
    /// The case (see `lpvsid cases`).
    #[arg(long, value_parser = parse_case)]
    case: lpvsid::study::Case,
    /// Number of runs in the whole study.
    #[arg(long)]
    runs: u64,
    /// Master seed: run r uses a stream that depends only on (seed, r).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Samples per run (default: the case's).
    #[arg(long)]
    samples: Option<usize>,
    /// SNR in dB (default: the case's; "inf" for noise-free).
    #[arg(allow_negative_numbers = true, long)]
    snr: Option<String>,
    /// Run only shard K of N (0-based, runs with id ≡ K mod N), e.g. --shard $SLURM_ARRAY_TASK_ID/$N.
    #[arg(long)]
    shard: Option<String>,
    /// Override the case's method.
    #[arg(long, value_parser = parse_method)]
    method: Option<Method>,
    /// Override the past window.
    #[arg(long)]
    past: Option<usize>,
    /// Override the future window.
    #[arg(long)]
    future: Option<usize>,
    /// Override the order.
    #[arg(long)]
    order: Option<usize>,
    /// Override the regularisation.
    #[arg(long = "reg", value_parser = parse_reg)]
    regularisation: Option<Regularisation>,
    /// Scale inputs and outputs to unit variance for the identification.
    #[arg(long)]
    scale: bool,
    #[command(flatten)]
    periodic: PeriodicArgs,
    /// Stop at the first failed run (default: record it as an error line and go on).
    #[arg(long)]
    fail_fast: bool,
    /// Keep the complete lines of an interrupted study (OUT.part, or OUT) and run only the missing runs.
    #[arg(long)]
    resume: bool,
    /// Results file (JSON lines), written as OUT.part while the study runs and renamed when it is complete.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct SummarizeArgs {
    /// Results files (JSON lines), e.g. one per shard.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchArgs {
    /// Sample counts, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1000usize, 2000, 4000])]
    samples: Vec<usize>,
    /// Past (= future) windows, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![3usize])]
    past: Vec<usize>,
    /// Routes: auto (the planner's choice), primal, dense, low-rank, selected (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec!["auto".to_string(), "primal".to_string(), "dense".to_string(), "low-rank".to_string()])]
    routes: Vec<String>,
    /// Backends: cpu, gpu (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec!["cpu".to_string()])]
    backends: Vec<String>,
    /// Skip runs the planner estimates above this many seconds.
    #[arg(allow_negative_numbers = true, long, default_value_t = 120.0)]
    max_seconds: f64,
    /// Also time this many runs of the §4.8.1 Monte-Carlo study (0: none).
    #[arg(long, default_value_t = 0)]
    montecarlo: usize,
    /// Write the rows as JSON lines to this file as well.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Column selection shared by every command that reads CSV.
#[derive(Args, Clone, Default)]
struct ColumnArgs {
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

impl ColumnArgs {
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

/// Options of the periodic methods (thesis chapter 3).
#[derive(Args, Clone, Default)]
struct PeriodicArgs {
    /// Periodic methods: the scheduling period π in samples.
    #[arg(long)]
    period: Option<usize>,
    /// Periodic methods: CCA regularisation ν1 > 0 on UᵀU (§3.4.2) [default: 1e-10].
    #[arg(allow_negative_numbers = true, long)]
    nu1: Option<f64>,
    /// Periodic methods: CCA regularisation ν2 > 0 on ΘᵀΘ (§3.4.2) [default: 1e-4].
    #[arg(allow_negative_numbers = true, long)]
    nu2: Option<f64>,
    /// Periodic methods: group samples whose scheduling windows (p + f long)
    /// match a phase of the first period within TOL (max-abs), §3.7.1.
    #[arg(allow_negative_numbers = true, long)]
    almost_periodic: Option<f64>,
    /// Periodic methods: common basis by cca (the thesis's CCA alone), refined (the CCA, then the misfit minimised), or auto (default: both, keeping the higher simulation VAF on the identification data).
    #[arg(long, value_parser = parse_basis)]
    basis: Option<Basis>,
    /// Periodic methods: intersection with kernel Θ (Theorem 3.2, default) or explicit M (Theorem 3.1).
    #[arg(long, value_parser = parse_cca)]
    cca: Option<CcaForm>,
    /// Periodic methods: A does not vary with the scheduling (a rotor whose
    /// input and output maps turn with the azimuth, §3.9).
    #[arg(long)]
    constant_a: bool,
}

impl PeriodicArgs {
    /// Applies the flags to `opts`; refuses them for the other methods.
    fn apply(&self, opts: &mut Options) -> Result<()> {
        if !opts.method.is_periodic() {
            for (set, flag) in [
                (self.nu1.is_some(), "--nu1"),
                (self.nu2.is_some(), "--nu2"),
                (self.basis.is_some(), "--basis"),
                (self.cca.is_some(), "--cca"),
            ] {
                if set {
                    return Err(Error::InvalidOption {
                        option: flag.into(),
                        message: format!("applies to the periodic methods (periodic-pbsid, periodic-pbsid-opt), not {}", opts.method),
                    });
                }
            }
        }
        opts.period = self.period.or(opts.period);
        opts.nu1 = self.nu1.unwrap_or(opts.nu1);
        opts.nu2 = self.nu2.unwrap_or(opts.nu2);
        opts.almost_periodic = self.almost_periodic.or(opts.almost_periodic);
        opts.basis = self.basis.unwrap_or(opts.basis);
        opts.cca = self.cca.unwrap_or(opts.cca);
        // Validated with the rest of the options (refused for the other methods).
        opts.constant_a |= self.constant_a;
        Ok(())
    }
}

fn parse_basis(s: &str) -> std::result::Result<Basis, String> {
    s.parse::<Basis>().map_err(|e| e.to_string())
}

fn parse_cca(s: &str) -> std::result::Result<CcaForm, String> {
    s.parse::<CcaForm>().map_err(|e| e.to_string())
}

#[derive(Args)]
struct IdentifyArgs {
    /// Identification data (CSV with a header row).
    #[arg(long)]
    data: PathBuf,
    /// Method: lti-pbsid, lti-pbsid-opt, lpv-pbsid, lpv-pbsid-opt,
    /// periodic-pbsid or periodic-pbsid-opt.
    #[arg(long, value_parser = parse_method)]
    method: Method,
    #[command(flatten)]
    periodic: PeriodicArgs,
    /// LPV methods: auto (default: the route planner takes the fastest exact
    /// route that fits --memory-limit-gib), kernel or primal.
    #[arg(long, value_parser = parse_form)]
    form: Option<Form>,
    /// LPV methods: none, tikhonov:VALUE, tikhonov:gcv, tsvd:RANK or tsvd:gcv.
    #[arg(long = "reg", value_parser = parse_reg, default_value = "none")]
    regularisation: Regularisation,
    /// LPV and periodic methods: which of B, C, D, K vary, e.g. B=pv,C=const,D=const,K=pv
    /// (keys not given keep the method's default: LPV B, K pv and C, D const (chapter 4);
    /// bilinear all const; periodic B, C, D pv and K const (model 3.1)).
    #[arg(long)]
    structure: Option<String>,
    /// LPV methods: bilinear identification, scheduling mu = [1; u] from the inputs.
    #[arg(long)]
    bilinear: bool,
    /// Scale every input and output to unit variance for the identification (model returned in the data's units).
    #[arg(long)]
    scale: bool,
    /// Kernel form: keep M kernel rows chosen by pivoted Cholesky (§4.7).
    #[arg(long, conflicts_with = "select_tol")]
    select: Option<usize>,
    /// Kernel form: keep kernel rows until the residual falls below EPS of the largest diagonal.
    #[arg(allow_negative_numbers = true, long)]
    select_tol: Option<f64>,
    /// Kernel routes: low-rank factorisation G ≈ L Lᵀ: auto (default: when the planner estimates it faster), off or always.
    #[arg(long, value_parser = parse_low_rank)]
    low_rank: Option<LowRank>,
    /// Backend of the kernel and primal Gram matrices (LPV methods) and of Θ (periodic methods): auto (default: a hardware GPU with f64 shaders for large work, else the CPU), cpu or gpu.
    #[arg(long, value_parser = parse_backend)]
    backend: Option<BackendChoice>,
    /// Refuse problems estimated to need more memory than this many GiB.
    #[arg(allow_negative_numbers = true, long, default_value_t = 8.0)]
    memory_limit_gib: f64,
    /// Past window p.
    #[arg(long)]
    past: usize,
    /// Future window f (PBSIDopt needs f ≤ p).
    #[arg(long)]
    future: usize,
    /// Model order n (default: the largest gap in the singular values).
    #[arg(long)]
    order: Option<usize>,
    /// Do not estimate a feed-through: D = 0.
    #[arg(long)]
    no_feedthrough: bool,
    #[command(flatten)]
    columns: ColumnArgs,
    /// Where to write the model (JSON, schema lpvsid-model-1).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct ValidateArgs {
    /// The model (JSON).
    #[arg(long)]
    model: PathBuf,
    /// Validation data (CSV).
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    columns: ColumnArgs,
    /// Validate in closed loop with this controller (JSON, u = r + F y, as `lpvsid generate` writes it for closed-loop cases).
    #[arg(long, value_name = "CONTROLLER")]
    closed_loop: Option<PathBuf>,
    /// --closed-loop: the excitation r (CSV, columns r1, r2, ...); default r = u − F y from the data.
    #[arg(long, requires = "closed_loop")]
    reference: Option<PathBuf>,
    /// Print the VAF even when it is not meaningful (unstable or divergent simulation), with a warning.
    #[arg(long)]
    score_anyway: bool,
    /// Print {"vaf": [...], "closed_loop": …, "meaningful": …} instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SimulateArgs {
    /// The model (JSON).
    #[arg(long)]
    model: PathBuf,
    /// Inputs (and scheduling) to simulate with (CSV).
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    columns: ColumnArgs,
    /// Where to write the simulated outputs (CSV).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct DemoArgs {
    /// Seed of the generated data.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Samples per data set.
    #[arg(long, default_value_t = 5000)]
    samples: usize,
    /// Also write the 20 dB data set (train.csv, validation.csv) and the true
    /// model (true-model.json) into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for the small §4.8.1 / §4.8.3 study's plots (SVG).
    #[arg(long, default_value = "demo-plots")]
    plots: PathBuf,
    /// Skip the study and its plots.
    #[arg(long)]
    no_plots: bool,
}

fn parse_bins(s: &str) -> std::result::Result<lpvsid::plot::results::Bins, String> {
    use lpvsid::plot::results::Bins;
    match s {
        "fitted" => Ok(Bins::Fitted),
        "thesis" => Ok(Bins::Thesis),
        w => match w.parse::<f64>() {
            Ok(x) if x > 0.0 && x <= 100.0 => Ok(Bins::Width(x)),
            _ => Err(format!("'{w}': expected fitted, thesis, or a bin width in (0, 100] %")),
        },
    }
}

fn parse_method(s: &str) -> std::result::Result<Method, String> {
    s.parse::<Method>().map_err(|e| e.to_string())
}

fn parse_form(s: &str) -> std::result::Result<Form, String> {
    s.parse::<Form>().map_err(|e| e.to_string())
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

fn generate_cmd(a: &GenerateArgs) -> Result<()> {
    let (n0, snr0) = a.case.default_experiment();
    lpvsid::output::check_writable_dir(&a.out)?;
    // Run R of a study draws from the stream of (master seed, R).
    let seed = match a.run {
        Some(r) => lpvsid::study::run_seed(a.seed, r),
        None => a.seed,
    };
    let exp = a.case.generate(a.samples.unwrap_or(n0), parse_snr(&a.snr, snr0)?, seed)?;
    exp.train.write_csv(&a.out.join("train.csv"))?;
    exp.validation.write_csv(&a.out.join("validation.csv"))?;
    exp.truth.save(&a.out.join("true-model.json"))?;
    let mut written = vec!["train.csv", "validation.csv", "true-model.json"];
    if let Some(f) = &exp.validation_feedback {
        // The validation run's loop: its controller and its excitation, so
        // that `validate --closed-loop` scores models as the study does.
        let feedback = lpvsid::validate::Feedback { gain: f.clone() };
        let r = feedback.reference(&exp.validation)?;
        let names = (1..=r.nrows()).map(|i| format!("r{i}")).collect();
        Dataset::outputs_only(r, names, exp.validation.sample_time())?.write_csv(&a.out.join("validation-reference.csv"))?;
        feedback.save(&a.out.join("controller.json"))?;
        written.extend(["validation-reference.csv", "controller.json"]);
    }
    let run = a.run.map_or(String::new(), |r| format!(" (run {r} of master seed {})", a.seed));
    println!("{}: {} samples{run} written to {}: {}", a.case.name(), exp.train.samples(), a.out.display(), written.join(", "));
    if exp.validation_feedback.is_some() {
        println!("the validation run is closed loop: lpvsid validate --closed-loop {0}/controller.json --reference {0}/validation-reference.csv --data {0}/validation.csv --model …", a.out.display());
    }
    Ok(())
}

fn montecarlo_cmd(a: &MonteCarloArgs) -> Result<()> {
    let (n0, snr0) = a.case.default_experiment();
    let samples = a.samples.unwrap_or(n0);
    let snr = parse_snr(&a.snr, snr0)?;
    let mut opts = a.case.default_options();
    if let Some(m) = a.method {
        opts.method = m;
    }
    opts.past = a.past.unwrap_or(opts.past);
    opts.future = a.future.unwrap_or(opts.future);
    if let Some(n) = a.order {
        opts.order = Order::Fixed(n);
    }
    if let Some(r) = a.regularisation {
        opts.regularisation = r;
    }
    opts.scale |= a.scale;
    a.periodic.apply(&mut opts)?;
    let (k, n) = match &a.shard {
        None => (0, 1),
        Some(s) => {
            let bad = || Error::InvalidOption { option: "--shard".into(), message: format!("'{s}': expected K/N, e.g. 3/10") };
            let (k, n) = s.split_once('/').ok_or_else(bad)?;
            (k.trim().parse::<u64>().map_err(|_| bad())?, n.trim().parse::<u64>().map_err(|_| bad())?)
        }
    };
    let ids = lpvsid::study::shard_ids(a.runs, k, n)?;
    // The runs are the parallel work: each run's linear algebra runs on its
    // own thread, so its floating-point operations happen in one order and
    // a study's results are bit-identical on any number of cores, not only
    // for any sharding (faer's threaded reductions otherwise differ in the
    // last bits with the thread count).
    faer::set_global_parallelism(faer::Par::Seq);
    // A progress bar with ETA on stderr, only when a person is watching it.
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let bar = indicatif::ProgressBar::new(ids.len() as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} runs, {elapsed} elapsed, ETA {eta}") {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(a.case.name());
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let study = lpvsid::study::StudyId { case: a.case.name(), master_seed: a.seed };
    let mode = lpvsid::study::StudyFile { fail_fast: a.fail_fast, resume: a.resume };
    let report = lpvsid::study::write_study(
        &a.out,
        study,
        &ids,
        mode,
        &|id| lpvsid::study::run_one(a.case, a.seed, id, samples, snr, &opts),
        &|| bar.inc(1),
    );
    bar.finish_and_clear();
    let report = report?;
    for w in &report.warnings {
        eprintln!("warning: {}", cli_words(w));
    }
    let kept = if report.kept > 0 { format!(" ({} kept from the earlier study)", report.kept) } else { String::new() };
    let total = report.kept + report.finished + report.failed.len();
    if total == 0 {
        println!("no runs in shard {k}/{n} of {} runs: no file written", a.runs);
        return Ok(());
    }
    if report.kept + report.finished == 0 {
        let first = &report.failed[0];
        return Err(Error::AllRunsFailed {
            runs: total,
            path: a.out.display().to_string(),
            first_run: first.run_id,
            first_error: first.error.clone(),
        });
    }
    println!("{total} runs of {} (shard {k}/{n}) written to {}{kept}", a.case.name(), a.out.display());
    if !report.failed.is_empty() {
        let list: Vec<String> = report.failed.iter().take(3).map(|f| format!("run {}: {}", f.run_id, cli_words(&f.error))).collect();
        eprintln!(
            "warning: {} of {total} runs failed, recorded as error lines ({}{})",
            report.failed.len(),
            list.join("; "),
            if report.failed.len() > 3 { "; …" } else { "" }
        );
    }
    Ok(())
}

fn plot_cmd(a: &PlotArgs) -> Result<()> {
    use lpvsid::plot::results as plots;
    lpvsid::output::check_writable(&a.out)?;
    match (a.kind, &a.model) {
        (PlotKind::SingularValues, Some(m)) => {
            let model = LpvModel::load(m)?;
            plots::model_singular_values(&model, &a.out, a.title.as_deref().unwrap_or("singular values"))?;
            println!("plot written to {}", a.out.display());
            return Ok(());
        }
        (PlotKind::Gcv, Some(m)) => {
            let model = LpvModel::load(m)?;
            plots::gcv(&model, &a.out, a.title.as_deref().unwrap_or("GCV against the regularisation"))?;
            println!("plot written to {}", a.out.display());
            return Ok(());
        }
        (PlotKind::Gcv, None) => {
            return Err(Error::InvalidOption {
                option: "--model".into(),
                message: "plot gcv draws a model's GCV curves: give --model M.json".into(),
            })
        }
        _ => {}
    }
    if a.files.is_empty() {
        return Err(Error::InvalidOption {
            option: "files".into(),
            message: "give one or more results files (from `lpvsid montecarlo`)".into(),
        });
    }
    let all = lpvsid::study::read_results(&a.files)?;
    all.check_unique()?;
    for w in &all.warnings {
        eprintln!("warning: {}", cli_words(w));
    }
    if let Some(note) = all.failure_note() {
        eprintln!("note: {}", cli_words(&note));
    }
    let results = all.runs;
    if results.is_empty() {
        return Err(Error::InvalidOption { option: "files".into(), message: "the results files hold no finished run".into() });
    }
    let case = results.first().map(|r| r.case.clone()).unwrap_or_default();
    let known = if a.no_truth || a.truth.is_some() { None } else { case.parse::<lpvsid::study::Case>().ok() };
    // The truth as a file's LPV model, or the case's (built only where a plot draws it).
    let truth = || -> Result<Option<LpvModel>> {
        match (&a.truth, known) {
            _ if a.no_truth => Ok(None),
            (Some(t), _) => LpvModel::load(t).map(Some),
            (None, Some(c)) => c.truth().map(Some),
            (None, None) => Ok(None),
        }
    };
    let n = results.len();
    let title = |what: &str| a.title.clone().unwrap_or_else(|| format!("{case}: {what} ({n} runs)"));
    match a.kind {
        PlotKind::Histogram => plots::vaf_histogram(&results, &a.out, &title("validation VAF"), a.bins)?,
        PlotKind::Eigenvalues => plots::eigenvalues(&results, truth()?.as_ref(), &a.out, &title("eigenvalues"))?,
        PlotKind::Bode => {
            let one = |what: &str, v: usize| {
                if v == 0 {
                    Err(Error::InvalidOption { option: what.into(), message: "channels count from 1".into() })
                } else {
                    Ok(v - 1)
                }
            };
            let (i, o) = (one("--input", a.input)?, one("--output", a.output)?);
            let m = results.iter().find_map(|r| r.identified_model().ok().flatten()).map_or(1, |m| m.scheduling());
            let mu = a.mu.clone().unwrap_or_else(|| (0..m).map(|j| if j == 0 { 1.0 } else { 0.0 }).collect());
            let label = mu.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(", ");
            // The exact frozen truth of a built-in case (the airfoil's is not its affine fit).
            let frozen = |mu: &[f64]| -> Result<Option<lpvsid::LtiModel>> {
                match known {
                    Some(c) => c.frozen_truth(mu).map(Some),
                    None => truth()?.map(|t| t.frozen(mu)).transpose(),
                }
            };
            plots::bode(&results, &frozen, &mu, i, o, &a.out, &title(&format!("|H| from u{} to y{} at µ = [{label}]", i + 1, o + 1)))?
        }
        PlotKind::VafVsPast => plots::vaf_against_past(&results, &a.out, &title("VAF against p"))?,
        PlotKind::SingularValues => plots::singular_values(&results, &a.out, &title("singular values"))?,
        PlotKind::Gcv => {
            return Err(Error::InvalidOption {
                option: "--model".into(),
                message: "plot gcv draws a model's GCV curves: give --model M.json".into(),
            })
        }
    }
    println!("plot written to {}", a.out.display());
    Ok(())
}

fn summarize_cmd(a: &SummarizeArgs) -> Result<()> {
    let results = lpvsid::study::read_results(&a.files)?;
    for w in &results.warnings {
        eprintln!("warning: {}", cli_words(w));
    }
    let s = lpvsid::study::summarize_results(&results)?;
    if a.json {
        println!("{}", serde_json::to_string(&s).expect("summary serialises"));
    } else {
        println!("{} runs", s.runs);
        if let Some(note) = results.failure_note() {
            println!("{}", cli_words(&note));
        }
        println!("{:<8} {:>9} {:>9} {:>9} {:>9} {:>9}", "output", "mean", "median", "std", "min", "max");
        for i in 0..s.mean.len() {
            println!(
                "{:<8} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3}",
                format!("y{}", i + 1),
                s.mean[i],
                s.median[i],
                s.std[i],
                s.min[i],
                s.max[i]
            );
        }
    }
    Ok(())
}

fn parse_low_rank(s: &str) -> std::result::Result<LowRank, String> {
    s.parse::<LowRank>().map_err(|e| e.to_string())
}

fn parse_backend(s: &str) -> std::result::Result<BackendChoice, String> {
    s.parse::<BackendChoice>().map_err(|e| e.to_string())
}

fn parse_reg(s: &str) -> std::result::Result<Regularisation, String> {
    s.parse::<Regularisation>().map_err(|e| e.to_string())
}

/// The data file of an identification error about the data, named in front.
fn data_error(path: &Path) -> impl Fn(Error) -> Error + '_ {
    move |e| if e.is_data_error() { e.in_file(&path.display().to_string()) } else { e }
}

fn load(path: &Path, columns: CsvColumns) -> Result<Dataset> {
    // Every error about a file's contents names the file.
    let CsvLoad { data, ignored, time_column } = Dataset::read_csv(path, &columns).map_err(|e| match e {
        Error::Io { .. } => e,
        e => e.in_file(&path.display().to_string()),
    })?;
    if !ignored.is_empty() {
        eprintln!("note: {}: ignoring columns {}", path.display(), ignored.join(", "));
    }
    if let (Some(t), Some(dt)) = (time_column, data.sample_time()) {
        eprintln!("note: {}: sample time {dt} s from column '{t}'", path.display());
    }
    Ok(data)
}

/// Columns for data a model is applied to: an LTI model (m = 1) reads no
/// scheduling unless asked to.
fn model_columns(model: &LpvModel, args: &ColumnArgs) -> CsvColumns {
    let mut c = args.to_columns();
    if model.scheduling() == 1 && c.scheduling.is_none() {
        c.scheduling = Some(vec![]);
    }
    c
}

fn fmt_list(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.4e}")).collect::<Vec<_>>().join(" ")
}

fn identify_cmd(a: &IdentifyArgs) -> Result<()> {
    let mut columns = a.columns.to_columns();
    if columns.scheduling.is_none() && ((!a.method.is_lpv() && !a.method.is_periodic()) || a.bilinear) {
        columns.scheduling = Some(vec![]); // these methods use no scheduling columns
    }
    if !a.method.is_lpv() && a.form.is_some() {
        return Err(Error::InvalidOption {
            option: "--form".into(),
            message: format!("applies to the LPV methods; {} is the plain least-squares LTI method", a.method),
        });
    }
    if !(a.memory_limit_gib.is_finite() && a.memory_limit_gib > 0.0) {
        return Err(Error::InvalidOption {
            option: "--memory-limit-gib".into(),
            message: format!("must be positive, got {}", a.memory_limit_gib),
        });
    }
    // An unwritable --out is reported before any work, not after it.
    lpvsid::output::check_writable(&a.out)?;
    let data = load(&a.data, columns)?;
    let structure = a
        .structure
        .as_deref()
        .map(|s| {
            let base = if a.method.is_periodic() {
                lpvsid::identify::PERIODIC_STRUCTURE
            } else if a.bilinear {
                Structure::BILINEAR
            } else {
                Structure::CHAPTER4
            };
            Structure::parse(s, base)
        })
        .transpose()?;
    let mut opts = Options {
        order: a.order.map_or(Order::LargestGap, Order::Fixed),
        feedthrough: !a.no_feedthrough,
        structure,
        form: a.form.unwrap_or(Form::Auto),
        regularisation: a.regularisation,
        bilinear: a.bilinear,
        scale: a.scale,
        low_rank: a.low_rank.unwrap_or(LowRank::Auto),
        selection: match (a.select, a.select_tol) {
            (Some(m), _) => Selection::Count(m),
            (None, Some(e)) => Selection::Tolerance(e),
            (None, None) => Selection::All,
        },
        memory_limit: (a.memory_limit_gib * (1u64 << 30) as f64) as u64,
        ..Options::new(a.method, a.past, a.future)
    };
    a.periodic.apply(&mut opts)?;
    let plan = identify::plan(&data, &opts).map_err(data_error(&a.data))?;
    println!("{}", plan.summary());
    let route = plan.chosen.route;
    let kernel_form = a.method.is_lpv() && route != identify::Route::Primal;
    if kernel_form && !opts.scale && data.scheduling() > 0 {
        let big = data.mu().norm_max();
        if big > 10.0 {
            eprintln!("note: the scheduling reaches {big:.3e}; the kernel's Gram products square its scale window by window and can lose the fit: consider --scale");
        }
    }
    if !a.method.is_lpv() && !a.method.is_periodic() && a.backend.is_some() {
        return Err(Error::InvalidOption {
            option: "--backend".into(),
            message: "applies to the methods that build kernel or Gram matrices: the LPV methods and Θ of the periodic ones".into(),
        });
    }
    let choice = a.backend.unwrap_or(BackendChoice::Auto);
    let chosen = if a.method.is_periodic() {
        // The periodic methods' Θ is (l f π)² entries, not Ñ²: size it so.
        Some(select_backend(choice, opts.period.unwrap_or(0))?)
    } else if a.method.is_lpv() {
        Some(select_backend_for(choice, plan.chosen.seconds)?)
    } else {
        None
    };
    let stage_bar = Stage::new();
    let id = match &chosen {
        Some(chosen) => {
            // The adapter only when it is used (or the user asked).
            if a.backend.is_some() || chosen.backend.name().starts_with("gpu") {
                println!("backend: {}", chosen.reason);
            }
            identify::identify_planned(&data, &opts, chosen.backend.as_ref(), &plan, &|s: &str| stage_bar.set(s))
        }
        None => identify::identify_planned(&data, &opts, &lpvsid::kernel::CpuBackend, &plan, &|s: &str| stage_bar.set(s)),
    };
    stage_bar.finish();
    let id = id.map_err(data_error(&a.data))?;
    for w in &id.warnings {
        eprintln!("warning: {}", cli_words(w));
    }
    println!("singular values: {}", fmt_list(id.projection.singular_values()));
    println!("order: {} ({})", id.order, if a.order.is_some() { "given" } else { "largest gap" });
    if a.method.is_lpv() {
        println!("structure: {}, route: {}", opts.resolved_structure(), route.name());
    }
    if let Some(report) = &id.periodic {
        let note = if opts.structure.is_none() { " (model 3.1)" } else { "" };
        println!("structure: {}{note}", opts.resolved_structure());
        println!(
            "phase groups: {} window starts per phase ({} unassigned)",
            report.groups.iter().map(|g| g.to_string()).collect::<Vec<_>>().join(" "),
            report.unassigned
        );
        println!(
            "canonical correlations (first {} of 2n): {}",
            id.order,
            report.canonical_correlations.iter().map(|c| format!("{c:.6}")).collect::<Vec<_>>().join(" ")
        );
        println!("common basis ({}): LPV misfit of the local models {:.3e} after the CCA, {:.3e} after the refinement; model realised in the {} basis", opts.basis, report.misfit_cca, report.misfit_refined, report.chosen);
    }
    let reports = id.projection.reports();
    // The periodic methods solve π·f regressions (126 for §3.8.2): list a few.
    const LISTED: usize = 12;
    if reports.len() > LISTED {
        let ranks: Vec<usize> = reports.iter().filter_map(|r| r.rank).collect();
        let (lo, hi) = (ranks.iter().min(), ranks.iter().max());
        if let (Some(lo), Some(hi)) = (lo, hi) {
            println!("{} regressions: {}, ranks {lo}–{hi}; the first {LISTED}:", reports.len(), reports[0].regularisation);
        }
    }
    for (i, r) in reports.iter().enumerate().take(LISTED) {
        let mut line = format!("regression {i}: {}", r.regularisation);
        if let Some(l) = r.lambda {
            line += &format!(", λ = {l:.4e}");
        }
        if let Some(k) = r.rank {
            line += &format!(", rank {k}");
        }
        if let Some(m) = r.selected_rows {
            line += &format!(", {m} kernel rows selected");
        }
        if let Some(m) = r.low_rank {
            line += &format!(", low-rank kernel of rank {m}");
        }
        println!("{line}");
        if !r.gcv_curve.is_empty() {
            let pts: Vec<String> = r.gcv_curve.iter().map(|(x, g)| format!("{x:.3e}:{g:.4e}")).collect();
            println!("  GCV curve ({}): {}", if r.lambda.is_some() { "λ:GCV" } else { "rank:GCV" }, pts.join(" "));
        }
    }
    id.model.save(&a.out)?;
    println!("model written to {}", a.out.display());
    Ok(())
}

fn check_io(model: &LpvModel, data: &Dataset, needs_outputs: bool) -> Result<()> {
    if data.inputs() != model.inputs() {
        return Err(Error::DimensionMismatch {
            what: "data inputs".into(),
            expected: format!("{} (as the model)", model.inputs()),
            found: data.inputs().to_string(),
        });
    }
    if needs_outputs && data.outputs() != model.outputs() {
        return Err(Error::DimensionMismatch {
            what: "data outputs".into(),
            expected: format!("{} (as the model)", model.outputs()),
            found: data.outputs().to_string(),
        });
    }
    Ok(())
}

fn validate_cmd(a: &ValidateArgs) -> Result<()> {
    use lpvsid::validate::{validate, Feedback, Loop};
    let model = LpvModel::load(&a.model)?;
    let data = load(&a.data, model_columns(&model, &a.columns))?;
    check_io(&model, &data, true)?;
    let feedback = a.closed_loop.as_deref().map(Feedback::load).transpose()?;
    let reference = match &a.reference {
        None => None,
        Some(path) => {
            let columns = CsvColumns {
                inputs: Some(vec![]),
                outputs: Some((1..=model.inputs()).map(|i| format!("r{i}")).collect()),
                scheduling: Some(vec![]),
                outputs_optional: false,
            };
            let r = load(path, columns)?;
            if r.samples() != data.samples() {
                return Err(Error::DimensionMismatch {
                    what: format!("{}: reference samples", path.display()),
                    expected: format!("{} (as {})", data.samples(), a.data.display()),
                    found: r.samples().to_string(),
                });
            }
            Some(r)
        }
    };
    let how = match &feedback {
        None => Loop::Open,
        Some(f) => Loop::Closed { feedback: f, reference: reference.as_ref().map(|r| r.y()) },
    };
    let v = validate(&model, &data, how)?;
    if let Some(why) = v.explanation() {
        let fix = if v.closed_loop {
            "the model does not stabilise with this controller".to_string()
        } else {
            "validate in closed loop with the experiment's controller (--closed-loop controller.json, which `lpvsid generate` writes for closed-loop cases)".to_string()
        };
        if !a.score_anyway {
            return Err(Error::NotScorable(format!("{why}: {fix}, or pass --score-anyway to print it regardless")));
        }
        eprintln!("warning: {why}: {fix}");
    }
    if a.json {
        println!("{}", serde_json::json!({ "vaf": v.vaf, "closed_loop": v.closed_loop, "meaningful": v.problems.is_empty() }));
    } else {
        println!("{:<12} {:>9}", "output", "VAF [%]");
        for (name, x) in data.output_names().iter().zip(&v.vaf) {
            println!("{name:<12} {x:>9.3}");
        }
    }
    Ok(())
}

fn simulate_cmd(a: &SimulateArgs) -> Result<()> {
    lpvsid::output::check_writable(&a.out)?;
    let model = LpvModel::load(&a.model)?;
    let mut columns = model_columns(&model, &a.columns);
    columns.outputs_optional = true; // a file with inputs only must work
    let data = load(&a.data, columns)?;
    check_io(&model, &data, false)?;
    let y_hat = model.simulate(&data, None)?;
    if let Some((k, i)) = (0..y_hat.ncols()).find_map(|k| (0..y_hat.nrows()).find(|&i| !y_hat[(i, k)].is_finite()).map(|i| (k, i))) {
        return Err(Error::SimulationDiverged { sample: k })
            .map_err(|e| Error::NotScorable(format!("{e} (output y{}): nothing written", i + 1)));
    }
    if let Some((radius, at)) = lpvsid::validate::decisively_unstable(&model, data.mu())? {
        eprintln!("warning: the model is unstable in open loop on these data (frozen max |λ| = {} at sample {at}): the simulated outputs grow without bound (largest |ŷ| = {:.3e})", lpvsid::validate::radius(radius), y_hat.norm_max());
    }
    let names = (1..=model.outputs()).map(|i| format!("y{i}")).collect();
    Dataset::outputs_only(y_hat, names, data.sample_time())?.write_csv(&a.out)?;
    println!("{} samples of {} outputs written to {}", data.samples(), model.outputs(), a.out.display());
    Ok(())
}

fn demo_cmd(a: &DemoArgs) -> Result<()> {
    println!("lpvsid demo (seed {}): identify built-in systems, validate on fresh data (VAF of the simulated model output)\n", a.seed);
    println!(
        "{:<26} {:<15} {:>6} {:>5} {:<13} {:>5} {:>12} {:<24} {:>8}  route",
        "case", "method", "SNR", "p/f", "reg", "order", "max|Δλ|/|λ|", "VAF per output [%]", "time"
    );
    let row = |case: &str, exp: &Experiment, opts: &Options, snr: Option<f64>| -> Result<()> {
        let t0 = Instant::now();
        let id = identify::identify(&exp.train, opts)?;
        let secs = t0.elapsed().as_secs_f64();
        let y_hat = id.model.simulate(&exp.validation, None)?;
        let v = vaf(exp.validation.y(), y_hat.as_ref())?;
        let eig = if exp.truth.scheduling() == 1 && id.model.order() == exp.truth.order() {
            let (e, t) = (id.model.local_eigenvalues()?.remove(0), exp.truth.local_eigenvalues()?.remove(0));
            format!("{:.2e}", eigenvalue_errors(&e, &t)?.into_iter().fold(0.0, f64::max))
        } else {
            "-".into()
        };
        let vs = v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" ");
        let snr_s = snr.map_or("∞".to_string(), |s| format!("{s}dB"));
        let pf = format!("{}/{}", opts.past, opts.future);
        let route = id.projection.route().unwrap_or("-");
        println!(
            "{case:<26} {:<15} {snr_s:>6} {pf:>5} {:<13} {:>5} {eig:>12} {vs:<24} {:>6.0}ms  {route}",
            opts.method.name(),
            opts.regularisation.to_string(),
            id.order,
            secs * 1e3
        );
        Ok(())
    };
    let lti = ClosedLoopLti::builtin();
    for snr in [None, Some(20.0)] {
        let exp = lti.generate(a.samples, snr, a.seed)?;
        if let (Some(dir), Some(_)) = (&a.out, snr) {
            std::fs::create_dir_all(dir).map_err(|e| Error::Io { path: dir.display().to_string(), source: e })?;
            exp.train.write_csv(&dir.join("train.csv"))?;
            exp.validation.write_csv(&dir.join("validation.csv"))?;
            exp.truth.save(&dir.join("true-model.json"))?;
        }
        for method in [Method::LtiPbsidOpt, Method::LtiPbsid] {
            row("LTI closed loop (demo)", &exp, &Options::new(method, 10, 10), snr)?;
        }
    }
    let verdult = Verdult::builtin();
    for snr in [None, Some(40.0)] {
        let exp = verdult.generate(1000, snr, a.seed)?;
        for reg in [Regularisation::None, Regularisation::TikhonovGcv] {
            let opts = Options { order: Order::Fixed(4), regularisation: reg, ..Options::new(Method::LpvPbsidOpt, 3, 3) };
            row("Verdult §4.8.1, N=1000", &exp, &opts, snr)?;
        }
    }
    let bilinear = Bilinear::builtin();
    let exp = bilinear.generate(1000, None, a.seed)?;
    for p in [2, 5, 14] {
        let opts = Options { order: Order::Fixed(2), bilinear: true, ..Options::new(Method::LpvPbsidOpt, p, 2) };
        row("bilinear §4.8.3, N=1000", &exp, &opts, None)?;
    }
    println!(
        "\nLTI rows: closed-loop data u = r − F y, order from the largest singular-value gap; LPV rows: the planner's route, order given"
    );
    println!("Table 4.3 (thesis, 100 runs, p = 3, N = 1000): 100.0 (noise-free), 98.0 (40 dB), 98.4 (40 dB, Tikhonov+GCV)");
    if let Some(dir) = &a.out {
        println!("LTI 20 dB data and its true model written to {}", dir.display());
    }
    if !a.no_plots {
        demo_study(a)?;
    }
    Ok(())
}

/// The demo's small study: 20 runs of §4.8.1 (the case's defaults) and the
/// bilinear §4.8.3 over p, with their plots.
fn demo_study(a: &DemoArgs) -> Result<()> {
    use lpvsid::plot::results as plots;
    use lpvsid::study::{run_study, Case};
    let t0 = Instant::now();
    let case = Case::Verdult;
    let (samples, snr) = case.default_experiment();
    let ids: Vec<u64> = (0..20).collect();
    let runs = run_study(case, a.seed, &ids, samples, snr, &case.default_options())?;
    let s = lpvsid::study::summarize(&runs)?;
    let fmt = |v: &[f64]| v.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(" / ");
    println!(
        "
study: §4.8.1, 20 runs, N = {samples}, 40 dB, lpv-pbsid-opt p = f = 3, tikhonov:gcv: mean VAF {} (median {}, min {})",
        fmt(&s.mean),
        fmt(&s.median),
        fmt(&s.min)
    );
    let truth = case.truth()?;
    let dir = &a.plots;
    let title = |what: &str| format!("§4.8.1 Verdult benchmark: {what} (20 runs, 40 dB)");
    plots::vaf_histogram(&runs, &dir.join("verdult-vaf-histogram.svg"), &title("validation VAF"), plots::Bins::Fitted)?;
    plots::eigenvalues(&runs, Some(&truth), &dir.join("verdult-eigenvalues.svg"), &title("eigenvalues of A_i"))?;
    plots::bode(
        &runs,
        &|mu| truth.frozen(mu).map(Some),
        &[1.0, 0.0, 0.0, 0.0],
        0,
        0,
        &dir.join("verdult-bode-u1-y1.svg"),
        &title("|H| u1 → y1 at µ = [1, 0, 0, 0]"),
    )?;
    plots::singular_values(&runs, &dir.join("verdult-singular-values.svg"), &title("singular values"))?;
    // §4.8.3 (Fig. 4.4): the bilinear example's VAF against the past window, 10 runs per p at 20 dB.
    let bilinear = Case::Bilinear;
    let mut over_p = Vec::new();
    for p in 2..=6 {
        let opts = Options { past: p, ..bilinear.default_options() };
        let ids: Vec<u64> = (0..10).collect();
        over_p.extend(run_study(bilinear, a.seed, &ids, 1000, Some(20.0), &opts)?);
    }
    plots::vaf_against_past(
        &over_p,
        &dir.join("bilinear-vaf-vs-p.svg"),
        "§4.8.3 bilinear: VAF against p (10 runs per p, N = 1000, 20 dB)",
    )?;
    println!("plots (SVG) written to {}/ in {:.1} s: verdult-vaf-histogram, verdult-eigenvalues, verdult-bode-u1-y1, verdult-singular-values, bilinear-vaf-vs-p", dir.display(), t0.elapsed().as_secs_f64());
    Ok(())
}

fn bench_cmd(a: &BenchArgs) -> Result<()> {
    let mut backends: Vec<Box<dyn lpvsid::kernel::KernelBackend>> = Vec::new();
    for b in &a.backends {
        match b.as_str() {
            "cpu" => backends.push(Box::new(lpvsid::kernel::CpuBackend)),
            "gpu" => backends.push(select_backend(BackendChoice::Gpu, 0)?.backend),
            other => return Err(Error::InvalidOption { option: "--backends".into(), message: format!("'{other}': expected cpu or gpu") }),
        }
    }
    let routes = a.routes.iter().map(|r| r.parse::<lpvsid::bench::Route>()).collect::<Result<Vec<_>>>()?;
    let gemm = lpvsid::bench::gemm_rate();
    println!(
        "LPV-PBSIDopt + Tikhonov/GCV, Verdult §4.8.1 (m = 4, r = 2, l = 3), SNR 40 dB, order 4; GEMM rate here {:.1} Gflop/s",
        gemm / 1e9
    );
    println!(
        "{:>8} {:>2} {:<16} {:<12} {:>9} {:>9} {:>9} {:>10} {:>10} {:>9} {:>5} VAF [%]",
        "N", "p", "route", "backend", "time [s]", "est. [s]", "floor [s]", "peak [MiB]", "est. [MiB]", "Gflop", "rank"
    );
    if let Some(path) = &a.json {
        lpvsid::output::check_writable(path)?;
    }
    let mut json = match &a.json {
        Some(path) => Some(std::io::BufWriter::new(
            std::fs::File::create(path).map_err(|e| Error::Io { path: path.display().to_string(), source: e })?,
        )),
        None => None,
    };
    for &p in &a.past {
        for &n in &a.samples {
            let exp = lpvsid::bench::data(n)?;
            for &route in &routes {
                for backend in &backends {
                    let (est, _) = match lpvsid::bench::estimate(&exp, p, route) {
                        Ok(e) => e,
                        Err(e) => {
                            println!("{n:>8} {p:>2} {:<16} refused: {e}", route.name());
                            continue;
                        }
                    };
                    if est > a.max_seconds {
                        println!("{n:>8} {p:>2} {:<16} skipped: estimated {est:.0} s (raise --max-seconds)", route.name());
                        continue;
                    }
                    let r = lpvsid::bench::run(&exp, p, route, backend.as_ref())?;
                    let v = r.vaf.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" ");
                    let mib = |b: u64| b as f64 / 1048576.0;
                    let name = if r.backend.starts_with("gpu") { "gpu" } else { "cpu" };
                    println!(
                        "{:>8} {:>2} {:<16} {:<12} {:>9.3} {:>9.3} {:>9.3} {:>10} {:>10.1} {:>9.2} {:>5} {v}",
                        n,
                        p,
                        r.route,
                        name,
                        r.seconds,
                        r.estimated_seconds,
                        r.flops / gemm,
                        r.peak_bytes.map_or("-".into(), |b| format!("{:.1}", mib(b))),
                        mib(r.estimated_bytes),
                        r.flops / 1e9,
                        r.rank.map_or("-".into(), |m| m.to_string())
                    );
                    if let Some(w) = json.as_mut() {
                        use std::io::Write;
                        let line = serde_json::to_string(&r).map_err(|e| Error::Numerical(format!("bench row to JSON: {e}")))?;
                        writeln!(w, "{line}").map_err(|e| Error::Io {
                            path: a.json.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
                            source: e,
                        })?;
                    }
                }
            }
        }
    }
    if a.montecarlo > 0 {
        let secs = lpvsid::bench::montecarlo_seconds(a.montecarlo)?;
        println!(
            "Monte-Carlo §4.8.1 (N = 1000, p = f = 3, Tikhonov/GCV, with validation): {} runs in {secs:.2} s, {:.0} runs/s on {} threads",
            a.montecarlo,
            a.montecarlo as f64 / secs,
            rayon::current_num_threads()
        );
    }
    Ok(())
}

/// The library names its parameters as fields (`past`, `regularisation`),
/// in backticks; the command line's messages name the flags instead. One
/// table, field → flag.
const FLAGS: &[(&str, &str)] = &[
    ("past", "--past"),
    ("future", "--future"),
    ("order", "--order"),
    ("method", "--method"),
    ("form", "--form"),
    ("low_rank", "--low-rank"),
    ("regularisation", "--reg"),
    ("selection", "--select"),
    ("selection_tolerance", "--select-tol"),
    ("bilinear", "--bilinear"),
    ("structure", "--structure"),
    ("scale", "--scale"),
    ("memory_limit", "--memory-limit-gib"),
    ("backend", "--backend"),
    ("period", "--period"),
    ("almost_periodic", "--almost-periodic"),
    ("constant_a", "--constant-a"),
    ("basis", "--basis"),
    ("cca", "--cca"),
    ("nu1", "--nu1"),
    ("nu2", "--nu2"),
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
    let flag = |name: &str| FLAGS.iter().find(|(f, _)| *f == name).map(|(_, flag)| *flag);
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
    }
}

fn main() -> ExitCode {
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
