//! `lpvsid generate`, `montecarlo` and `summarize`: data of the built-in
//! cases, Monte-Carlo studies and their summaries.

use super::*;

/// A case's experiment: which case, how many samples, the noise and the seed.
#[derive(Args)]
pub(crate) struct CaseArgs {
    /// The case (see `lpvsid cases`).
    #[arg(long, value_parser = parse_case)]
    pub(crate) case: lpvsid::study::Case,
    /// Samples per data set (default: the case's).
    #[arg(long)]
    pub(crate) samples: Option<usize>,
    /// SNR in dB (default: the case's; "inf" for noise-free).
    #[arg(allow_negative_numbers = true, long)]
    pub(crate) snr: Option<String>,
    /// Seed; of a study (montecarlo, generate --run) the master seed: run r draws from a stream that depends only on (seed, r).
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Records per run, each of --samples samples, identified together as several experiments (generate writes train-1.csv … train-K.csv).
    #[arg(long, default_value_t = 1)]
    pub(crate) experiments: usize,
}

impl CaseArgs {
    /// The samples and SNR asked for, or the case's.
    fn experiment(&self) -> Result<(usize, Option<f64>)> {
        if self.experiments == 0 {
            return Err(Error::InvalidOption {
                option: "--experiments".into(),
                message: "the number of records must be at least 1".into(),
            });
        }
        let (n0, snr0) = self.case.default_experiment();
        Ok((self.samples.unwrap_or(n0), parse_snr(&self.snr, snr0)?))
    }
}

#[derive(Args)]
pub(crate) struct GenerateArgs {
    #[command(flatten)]
    pub(crate) experiment: CaseArgs,
    /// Write the data of run R of a `montecarlo` study with master seed --seed.
    #[arg(long)]
    pub(crate) run: Option<u64>,
    /// Output folder (train.csv, or train-1.csv … train-K.csv with --experiments K, validation.csv, true-model.json; for closed-loop validation also controller.json and validation-reference.csv).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(Args)]
pub(crate) struct MonteCarloArgs {
    #[command(flatten)]
    pub(crate) experiment: CaseArgs,
    /// Number of runs in the whole study.
    #[arg(long)]
    pub(crate) runs: u64,
    /// Run only shard K of N (0-based, runs with id ≡ K mod N), e.g. --shard $SLURM_ARRAY_TASK_ID/$N.
    #[arg(long)]
    pub(crate) shard: Option<String>,
    /// Override the case's method.
    #[arg(long, value_enum)]
    pub(crate) method: Option<Method>,
    /// Override the past window.
    #[arg(long)]
    pub(crate) past: Option<usize>,
    /// Override the future window.
    #[arg(long)]
    pub(crate) future: Option<usize>,
    #[command(flatten)]
    pub(crate) params: StudyFlags,
    /// Stop at the first failed run (default: record it as an error line and go on).
    #[arg(long)]
    pub(crate) fail_fast: bool,
    /// Keep the complete lines of an interrupted study (OUT.part, or OUT) and run only the missing runs.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Results file (JSON lines), written as OUT.part while the study runs and renamed when it is complete.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(Args)]
pub(crate) struct SummarizeArgs {
    /// Results files (JSON lines), e.g. one per shard.
    #[arg(required = true)]
    pub(crate) files: Vec<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn generate_cmd(a: &GenerateArgs) -> Result<()> {
    let (samples, snr) = a.experiment.experiment()?;
    lpvsid::output::check_writable_dir(&a.out)?;
    // Run R of a study draws from the stream of (master seed, R).
    let seed = match a.run {
        Some(r) => lpvsid::study::run_seed(a.experiment.seed, r),
        None => a.experiment.seed,
    };
    let records = a.experiment.experiments;
    let exp = a.experiment.case.generate_records(samples, records, snr, seed)?;
    let mut written: Vec<String> = Vec::new();
    if records == 1 {
        exp.train.write_csv(&a.out.join("train.csv"))?;
        written.push("train.csv".into());
    } else {
        for k in 0..records {
            let name = format!("train-{}.csv", k + 1);
            exp.train.experiment(k)?.write_csv(&a.out.join(&name))?;
            written.push(name);
        }
    }
    exp.validation.write_csv(&a.out.join("validation.csv"))?;
    exp.truth.save(&a.out.join("true-model.json"))?;
    written.extend(["validation.csv".into(), "true-model.json".into()]);
    if let Some(f) = &exp.validation_feedback {
        // The validation run's loop: its controller and its excitation, so
        // that `validate --closed-loop` scores models as the study does.
        let feedback = lpvsid::validate::Feedback { gain: f.clone() };
        let r = feedback.reference(&exp.validation)?;
        let names = (1..=r.nrows()).map(|i| format!("r{i}")).collect();
        Dataset::outputs_only(r, names, exp.validation.sample_time())?.write_csv(&a.out.join("validation-reference.csv"))?;
        feedback.save(&a.out.join("controller.json"))?;
        written.extend(["validation-reference.csv".into(), "controller.json".into()]);
    }
    let run = a.run.map_or(String::new(), |r| format!(" (run {r} of master seed {})", a.experiment.seed));
    let each = if records > 1 { format!(" in each of {records} records") } else { String::new() };
    let samples = exp.train.experiments()[0].samples.len();
    println!("{}: {samples} samples{each}{run} written to {}: {}", a.experiment.case.name(), a.out.display(), written.join(", "));
    if exp.validation_feedback.is_some() {
        println!("the validation run is closed loop: lpvsid validate --closed-loop {0}/controller.json --reference {0}/validation-reference.csv --data {0}/validation.csv --model …", a.out.display());
    }
    Ok(())
}

pub(crate) fn montecarlo_cmd(a: &MonteCarloArgs) -> Result<()> {
    let (samples, snr) = a.experiment.experiment()?;
    let mut params = a.experiment.case.default_params();
    if let Some(m) = a.method {
        params = params.with_method(m);
    }
    let w = params.windows_mut();
    w.past = a.past.unwrap_or(w.past);
    w.future = a.future.unwrap_or(w.future);
    a.params.apply(&mut params)?;
    // Every parameter is checked before the first run starts.
    lpvsid::identify::ParamGuard::check(&params)?;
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
        bar.set_prefix(a.experiment.case.name());
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let study = lpvsid::study::StudyId { case: a.experiment.case.name(), master_seed: a.experiment.seed };
    let mode = lpvsid::study::StudyFile { fail_fast: a.fail_fast, resume: a.resume };
    let report = lpvsid::study::write_study(
        &a.out,
        study,
        &ids,
        mode,
        &|id| lpvsid::study::run_one(a.experiment.case, a.experiment.seed, id, samples, a.experiment.experiments, snr, &params),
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
    println!("{total} runs of {} (shard {k}/{n}) written to {}{kept}", a.experiment.case.name(), a.out.display());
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

pub(crate) fn summarize_cmd(a: &SummarizeArgs) -> Result<()> {
    let results = lpvsid::study::read_results(&a.files)?;
    for w in &results.warnings {
        eprintln!("warning: {}", cli_words(w));
    }
    let s = lpvsid::study::summarize_results(&results)?;
    let groups = lpvsid::study::summaries_by_refinement(&results)?;
    let comparisons = lpvsid::study::compare_refinements(&results);
    if a.json {
        let text = if groups.len() > 1 {
            let by: serde_json::Map<String, serde_json::Value> =
                groups.iter().map(|(n, g)| (n.clone(), serde_json::to_value(g).expect("summary serialises"))).collect();
            serde_json::json!({ "by_refinement": by, "comparisons": comparisons }).to_string()
        } else {
            serde_json::to_string(&s).expect("summary serialises")
        };
        println!("{text}");
        return Ok(());
    }
    println!("{} runs", s.runs);
    if let Some(note) = results.failure_note() {
        println!("{}", cli_words(&note));
    }
    for (name, g) in &groups {
        if groups.len() > 1 {
            println!("\n--refine {name}: {} runs", g.runs);
        }
        print_table(g);
    }
    for c in &comparisons {
        println!("\n--refine {} against the unrefined runs, {} pairs:", c.refinement, c.pairs);
        println!("{:<8} {:>12} {:>12} {:>12} {:>9} {:>9}", "output", "mean change", "min before", "min after", "better", "worse");
        for q in 0..c.mean_change.len() {
            println!(
                "{:<8} {:>+12.3} {:>12.3} {:>12.3} {:>9} {:>9}",
                format!("y{}", q + 1),
                c.mean_change[q],
                c.min_before_after[q][0],
                c.min_before_after[q][1],
                c.improved[q],
                c.worse[q]
            );
        }
    }
    if results.runs.iter().any(|r| r.basis_doubtful.is_some()) {
        let ids = s.flagged.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(" ");
        println!(
            "basis doubtful (flagged): {} of {} runs{}",
            s.flagged.len(),
            s.runs,
            if ids.is_empty() { String::new() } else { format!(": {ids}") }
        );
    }
    Ok(())
}

/// The summary's table: mean, median, spread and the count below 90 % per output.
fn print_table(s: &lpvsid::study::Summary) {
    println!("{:<8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}", "output", "mean", "median", "std", "min", "max", "< 90 %");
    for i in 0..s.mean.len() {
        println!(
            "{:<8} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9}",
            format!("y{}", i + 1),
            s.mean[i],
            s.median[i],
            s.std[i],
            s.min[i],
            s.max[i],
            s.below_90[i]
        );
    }
}
