//! `lpvsid plot`: plots of results files and models.

use super::*;

/// The plots of `lpvsid plot`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum PlotKind {
    /// Validation VAF histogram per output, range fitted to the data (--bins thesis: Fig. 3.4, 3.9's 2 % bins over 0–100 %).
    Histogram,
    /// Eigenvalues of the local A_i of every run against the true ones (Fig. 3.3, 4.3).
    Eigenvalues,
    /// Frozen-scheduling Bode magnitude and phase of every run's model against the truth (Fig. 3.10, 4.8).
    Bode,
    /// Mean VAF against the past window p, over studies with different --past (Fig. 4.4).
    VafVsPast,
    /// Singular values for the order choice, the chosen order marked (median and range over runs, or of --model).
    SingularValues,
    /// A model's GCV curves (--model; one per regression, the chosen λ or rank marked).
    Gcv,
}

#[derive(Args)]
pub(crate) struct PlotArgs {
    /// What to plot.
    #[arg(value_enum)]
    pub(crate) kind: PlotKind,
    /// Results files (JSON lines from `montecarlo`), e.g. one per shard.
    pub(crate) files: Vec<PathBuf>,
    /// singular-values: plot this model's singular values instead of results; gcv: the model.
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// histogram: "fitted" (about 20 bins over the data's range), "thesis" (2 % bins over 0–100 %), or a bin width in %.
    #[arg(long, default_value = "fitted", value_parser = parse_bins)]
    pub(crate) bins: lpvsid::plot::results::Bins,
    /// The true model (JSON); default: the results' case's true system.
    #[arg(long)]
    pub(crate) truth: Option<PathBuf>,
    /// Draw no true system.
    #[arg(long, conflicts_with = "truth")]
    pub(crate) no_truth: bool,
    /// bode: the frozen scheduling µ (comma separated, m values); default the first local model, µ = [1, 0, …].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub(crate) mu: Option<Vec<f64>>,
    /// bode: input channel (1-based).
    #[arg(long, default_value_t = 1)]
    pub(crate) input: usize,
    /// bode: output channel (1-based).
    #[arg(long, default_value_t = 1)]
    pub(crate) output: usize,
    /// Title (default: from the kind and the case).
    #[arg(long)]
    pub(crate) title: Option<String>,
    /// Where to write the plot: a .svg or .png file.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

pub(crate) fn parse_bins(s: &str) -> std::result::Result<lpvsid::plot::results::Bins, String> {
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

pub(crate) fn plot_cmd(a: &PlotArgs) -> Result<()> {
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
            plots::bode(&results, &frozen, &mu, i, o, &a.out, &title(&format!("H from u{} to y{} at µ = [{label}]", i + 1, o + 1)))?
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
