//! `lpvsid identify`: identify a model from a CSV data set and write it.

use super::*;

#[derive(Args)]
pub(crate) struct IdentifyArgs {
    /// Identification data (CSV with a header row).
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// The identification method.
    #[arg(long, value_enum)]
    pub(crate) method: Method,
    #[command(flatten)]
    pub(crate) periodic: PeriodicArgs,
    /// LPV methods: auto (default: the route planner takes the fastest exact
    /// route that fits --memory-limit-gib), kernel or primal.
    #[arg(long, value_enum)]
    pub(crate) form: Option<Form>,
    /// LPV methods: none (default), tikhonov:VALUE, tikhonov:gcv, tsvd:RANK or tsvd:gcv.
    #[arg(long = "reg", value_parser = parse_reg)]
    pub(crate) regularisation: Option<Regularisation>,
    /// LPV and periodic methods: which of B, C, D, K vary, e.g. B=pv,C=const,D=const,K=pv
    /// (keys not given keep the method's default: LPV B, K pv and C, D const (chapter 4);
    /// bilinear all const; periodic B, C, D pv and K const (model 3.1)).
    #[arg(long)]
    pub(crate) structure: Option<String>,
    /// LPV methods: bilinear identification, scheduling mu = [1; u] from the inputs.
    #[arg(long)]
    pub(crate) bilinear: bool,
    /// Scale every input and output to unit variance for the identification (model returned in the data's units).
    #[arg(long)]
    pub(crate) scale: bool,
    /// Kernel form: keep M kernel rows chosen by pivoted Cholesky (§4.7).
    #[arg(long, conflicts_with = "select_tol")]
    pub(crate) select: Option<usize>,
    /// Kernel form: keep kernel rows until the residual falls below EPS of the largest diagonal.
    #[arg(allow_negative_numbers = true, long)]
    pub(crate) select_tol: Option<f64>,
    /// Kernel routes: low-rank factorisation G ≈ L Lᵀ: auto (default: when the planner estimates it faster), off or always.
    #[arg(long, value_enum)]
    pub(crate) low_rank: Option<LowRank>,
    /// Backend of the kernel and primal Gram matrices (LPV methods) and of Θ (periodic methods): auto (default: a hardware GPU with f64 shaders for large work, else the CPU), cpu or gpu.
    #[arg(long, value_enum)]
    pub(crate) backend: Option<BackendChoice>,
    /// Refuse problems estimated to need more memory than this many GiB.
    #[arg(allow_negative_numbers = true, long, default_value_t = 8.0)]
    pub(crate) memory_limit_gib: f64,
    /// Past window p.
    #[arg(long)]
    pub(crate) past: usize,
    /// Future window f (PBSIDopt needs f ≤ p).
    #[arg(long)]
    pub(crate) future: usize,
    /// Model order n (default: the largest gap in the singular values).
    #[arg(long)]
    pub(crate) order: Option<usize>,
    /// Do not estimate a feed-through: D = 0.
    #[arg(long)]
    pub(crate) no_feedthrough: bool,
    #[command(flatten)]
    pub(crate) columns: ColumnArgs,
    /// Where to write the model (JSON, schema lpvsid-model-1).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Also print what each regression chose, with its GCV curve.
    #[arg(long)]
    pub(crate) verbose: bool,
}

pub(crate) fn identify_cmd(a: &IdentifyArgs) -> Result<()> {
    if !(a.memory_limit_gib.is_finite() && a.memory_limit_gib > 0.0) {
        return Err(Error::InvalidOption {
            option: "--memory-limit-gib".into(),
            message: format!("must be positive, got {}", a.memory_limit_gib),
        });
    }
    // The flags given, as the library's settings: the library refuses, by
    // name, those that the method does not have.
    let mut params = Params::new(a.method, a.past, a.future);
    let given = [
        a.order.map(|n| Setting::Order(Order::Fixed(n))),
        a.no_feedthrough.then_some(Setting::Feedthrough(false)),
        a.form.map(Setting::Form),
        a.regularisation.map(Setting::Regularisation),
        a.bilinear.then_some(Setting::Bilinear(true)),
        a.scale.then_some(Setting::Scale(true)),
        a.low_rank.map(Setting::LowRank),
        a.select.map(Setting::Selection),
        a.select_tol.filter(|_| a.select.is_none()).map(Setting::SelectionTolerance),
        a.backend.map(Setting::Backend),
        Some(Setting::MemoryLimit((a.memory_limit_gib * (1u64 << 30) as f64) as u64)),
    ];
    for setting in given.into_iter().flatten() {
        params.set(setting)?;
    }
    // The structure after bilinear: its keys not given keep that default.
    if let Some(s) = &a.structure {
        params.set(Setting::Structure(s.clone()))?;
    }
    a.periodic.apply(&mut params)?;
    let opts = lpvsid::identify::ParamGuard::check(&params)?;
    // An unwritable --out is reported before any work, not after it.
    lpvsid::output::check_writable(&a.out)?;
    let mut columns = a.columns.to_columns();
    if columns.scheduling.is_none() && ((!a.method.is_lpv() && !a.method.is_periodic()) || a.bilinear) {
        columns.scheduling = Some(vec![]); // these methods use no scheduling columns
    }
    let data = load(&a.data, columns)?;
    let problem = opts.bind(&data).map_err(data_error(&a.data))?;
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
    if a.backend.is_some() || problem.backend_name().is_some_and(|n| n.starts_with("gpu")) {
        println!("backend: {}", problem.backend_reason().unwrap_or("-"));
    }
    let stage_bar = Stage::new();
    let observer = stage_bar.clone();
    let id = problem.with_observer(move |s: &str| observer.set(s)).identify();
    stage_bar.finish();
    let id = id.map_err(data_error(&a.data))?;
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
