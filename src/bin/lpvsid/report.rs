//! `lpvsid report`: one self-contained HTML page of a study's results, or
//! of one model on validation data.

use super::*;

#[derive(Args)]
pub(crate) struct ReportArgs {
    /// Results files (JSON lines from `montecarlo`), e.g. one per shard: the study's page.
    pub(crate) files: Vec<PathBuf>,
    /// A model (JSON or .mat) for its own page instead: its validation on --data, singular values and GCV or L-curve.
    #[arg(long, conflicts_with = "files")]
    pub(crate) model: Option<PathBuf>,
    /// --model: the validation data (CSV, .npz or .mat); repeat for several experiments.
    #[arg(long = "data", value_name = "FILE", requires = "model")]
    pub(crate) data: Vec<PathBuf>,
    /// The true model (JSON) of a study; default: the results' case's true system.
    #[arg(long)]
    pub(crate) truth: Option<PathBuf>,
    /// Where to write the page (.html).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

pub(crate) fn report_cmd(a: &ReportArgs) -> Result<()> {
    lpvsid::output::check_writable(&a.out)?;
    let page = match &a.model {
        Some(m) => {
            let model = LpvModel::load(m)?;
            let data = if a.data.is_empty() {
                None
            } else {
                let args = DataArgs { paths: a.data.clone(), ..Default::default() };
                Some((args.load(&model_columns(&model, &args))?, args.source()))
            };
            lpvsid::report::model(&model, &m.display().to_string(), data.as_ref().map(|(d, n)| (d, n.as_str())))?
        }
        None => {
            if a.files.is_empty() {
                return Err(Error::InvalidOption {
                    option: "files".into(),
                    message: "give one or more results files (from `lpvsid montecarlo`), or --model M.json --data V.csv".into(),
                });
            }
            let results = lpvsid::study::read_results(&a.files)?;
            for w in &results.warnings {
                eprintln!("warning: {}", cli_words(w));
            }
            if results.runs.is_empty() {
                return Err(Error::InvalidOption { option: "files".into(), message: "the results files hold no finished run".into() });
            }
            let case = results.runs[0].case.parse::<lpvsid::study::Case>().ok().filter(|_| a.truth.is_none());
            let given = a.truth.as_deref().map(LpvModel::load).transpose()?;
            let truth_model = match (&given, case) {
                (Some(t), _) => Some(t.clone()),
                (None, Some(c)) => Some(c.truth()?),
                (None, None) => None,
            };
            // The exact frozen truth of a built-in case (the airfoil's is not its affine fit).
            let frozen = |mu: &[f64]| -> Result<Option<lpvsid::LtiModel>> {
                match (case, &truth_model) {
                    (Some(c), _) => c.frozen_truth(mu).map(Some),
                    (None, Some(t)) => t.frozen(mu).map(Some),
                    (None, None) => Ok(None),
                }
            };
            let sources: Vec<String> = a.files.iter().map(|f| f.display().to_string()).collect();
            lpvsid::report::study(&results, &sources, &lpvsid::report::Truth { model: truth_model.as_ref(), frozen: &frozen })?
        }
    };
    lpvsid::output::atomic_write(&a.out, |w| w.write_all(page.as_bytes()))?;
    println!("report written to {}", a.out.display());
    Ok(())
}
