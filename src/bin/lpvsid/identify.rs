//! `lpvsid identify`: identify a model from a CSV data set and write it.

use super::*;

#[derive(Args)]
pub(crate) struct IdentifyArgs {
    /// Identification data (CSV with a header row).
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Method: lti-pbsid, lti-pbsid-opt, lpv-pbsid, lpv-pbsid-opt,
    /// periodic-pbsid or periodic-pbsid-opt.
    #[arg(long, value_parser = parse_method)]
    pub(crate) method: Method,
    #[command(flatten)]
    pub(crate) periodic: PeriodicArgs,
    /// LPV methods: auto (default: the route planner takes the fastest exact
    /// route that fits --memory-limit-gib), kernel or primal.
    #[arg(long, value_parser = parse_form)]
    pub(crate) form: Option<Form>,
    /// LPV methods: none, tikhonov:VALUE, tikhonov:gcv, tsvd:RANK or tsvd:gcv.
    #[arg(long = "reg", value_parser = parse_reg, default_value = "none")]
    pub(crate) regularisation: Regularisation,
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
    #[arg(long, value_parser = parse_low_rank)]
    pub(crate) low_rank: Option<LowRank>,
    /// Backend of the kernel and primal Gram matrices (LPV methods) and of Θ (periodic methods): auto (default: a hardware GPU with f64 shaders for large work, else the CPU), cpu or gpu.
    #[arg(long, value_parser = parse_backend)]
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
}

pub(crate) fn identify_cmd(a: &IdentifyArgs) -> Result<()> {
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
    let plan = lpvsid::identify::plan(&data, &opts).map_err(data_error(&a.data))?;
    println!("{}", plan.summary());
    let route = plan.chosen.route;
    let kernel_form = a.method.is_lpv() && route != lpvsid::identify::Route::Primal;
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
            lpvsid::identify::identify_planned(&data, &opts, chosen.backend.as_ref(), &plan, &|s: &str| stage_bar.set(s))
        }
        None => lpvsid::identify::identify_planned(&data, &opts, &lpvsid::kernel::CpuBackend, &plan, &|s: &str| stage_bar.set(s)),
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
