//! `lpvsid identify`: identify a model from a CSV data set and write it.

use super::*;

#[derive(Args)]
pub(crate) struct IdentifyArgs {
    #[command(flatten)]
    pub(crate) data: DataArgs,
    /// The identification method.
    #[arg(long, value_enum)]
    pub(crate) method: Method,
    /// Past window p, or auto: the p in 2..8 whose model, identified on the first three quarters of the data (of each experiment), best simulates the last quarter (each candidate's score is printed).
    #[arg(long, value_name = "P|auto")]
    pub(crate) past: String,
    /// Future window f (PBSIDopt needs f ≤ p), or auto: f = p (of --past auto, each candidate's p).
    #[arg(long, value_name = "F|auto")]
    pub(crate) future: String,
    #[command(flatten)]
    pub(crate) params: IdentifyFlags,
    /// Where to write the model (JSON, schema lpvsid-model-1).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Also print what each regression chose, with its GCV curve.
    #[arg(long)]
    pub(crate) verbose: bool,
}

pub(crate) fn identify_cmd(a: &IdentifyArgs) -> Result<()> {
    // The flags given, as the library's settings: the library refuses, by
    // name, those that the method does not have.
    let window = |flag: &str, value: &str| -> Result<Option<usize>> {
        match value {
            "auto" => Ok(None),
            v => v.parse::<usize>().map(Some).map_err(|_| Error::InvalidOption {
                option: format!("--{flag}"),
                message: format!("'{v}' is neither a whole number nor auto"),
            }),
        }
    };
    let (past, future) = (window("past", &a.past)?, window("future", &a.future)?);
    // With --past auto the windows are placeholders until chosen.
    let p = past.unwrap_or_else(|| lpvsid::identify::placeholder_past(future));
    let mut params = Params::new(a.method, p, future.unwrap_or(p));
    a.params.apply(&mut params)?;
    let bilinear = matches!(&params, Params::Lpv(l) if l.bilinear);
    let opts = lpvsid::identify::ParamGuard::check(&params)?;
    // An unwritable --out is reported before any work, not after it.
    lpvsid::output::check_writable(&a.out)?;
    let mut columns = a.data.to_columns();
    if columns.scheduling.is_none() && ((!a.method.is_lpv() && !a.method.is_periodic()) || bilinear) {
        columns.scheduling = Some(vec![]); // these methods use no scheduling columns
    }
    let data = a.data.load(&columns)?;
    let source = a.data.source();
    let opts = match past {
        Some(_) => opts,
        None => {
            let candidates: Vec<usize> = lpvsid::identify::AUTO_PAST.collect();
            let choice = lpvsid::identify::choose_past(&data, &params, &candidates, future).map_err(data_error(&source))?;
            for line in choice.summary() {
                println!("{}", cli_words(&line));
            }
            choice.apply(&mut params);
            lpvsid::identify::ParamGuard::check(&params)?
        }
    };
    let problem = opts.bind(&data).map_err(data_error(&source))?;
    let plan = problem.plan();
    println!("{}", plan.summary());
    let kernel_form = a.method.is_lpv() && plan.chosen.route != lpvsid::identify::Route::Primal;
    if kernel_form && !problem.params().common().scale && data.scheduling() > 0 {
        let big = data.mu().norm_max();
        if big > 10.0 {
            eprintln!("note: the scheduling reaches {big:.3e}; the kernel's Gram products square its scale window by window and can lose the fit: consider --scale");
        }
    }
    let problem = problem.choose_backend()?;
    // The adapter only when it is used (or the user asked).
    if a.params.has("backend") || problem.backend_name().is_some_and(|n| n.starts_with("gpu")) {
        println!("backend: {}", problem.backend_reason().unwrap_or("-"));
    }
    let stage_bar = Stage::new();
    let observer = stage_bar.clone();
    let id = problem.with_observer(move |s: &str| observer.set(s)).identify();
    stage_bar.finish();
    let id = id.map_err(data_error(&source))?;
    for w in &id.warnings {
        eprintln!("warning: {}", cli_words(w));
    }
    for line in id.summary() {
        println!("{line}");
    }
    if a.verbose {
        for line in id.regressions() {
            println!("{line}");
        }
    }
    for line in id.quality_summary() {
        eprintln!("{line}");
    }
    if let Some(doubt) = id.basis_doubt() {
        eprintln!("warning: {}", cli_words(&doubt));
    }
    id.model.save(&a.out)?;
    println!("model written to {}", a.out.display());
    Ok(())
}
