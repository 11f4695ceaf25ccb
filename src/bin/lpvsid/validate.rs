//! `lpvsid validate` and `lpvsid simulate`: score a model, or simulate it.

use super::*;

/// A model and the data it is applied to.
#[derive(Args)]
pub(crate) struct ModelOnData {
    /// The model: JSON (lpvsid-model-1), or a .mat file in the PBSID toolbox's layout (as `export --to mat` writes it)
    #[arg(long)]
    pub(crate) model: PathBuf,
    #[command(flatten)]
    pub(crate) data: DataArgs,
}

impl ModelOnData {
    /// The model, and the data read with its columns (`outputs`: whether
    /// the data must have outputs).
    fn load(&self, outputs: bool) -> Result<(LpvModel, Dataset)> {
        let model = LpvModel::load(&self.model)?;
        let mut columns = model_columns(&model, &self.data);
        columns.outputs_optional = !outputs;
        let data = self.data.load(&columns)?;
        Ok((model, data))
    }
}

#[derive(Args)]
pub(crate) struct ValidateArgs {
    #[command(flatten)]
    pub(crate) on: ModelOnData,
    /// Validate in closed loop with this controller (JSON, u = r + F y, as `lpvsid generate` writes it for closed-loop cases).
    #[arg(long, value_name = "CONTROLLER")]
    pub(crate) closed_loop: Option<PathBuf>,
    /// --closed-loop: the excitation r (CSV, columns r1, r2, ...); default r = u − F y from the data.
    #[arg(long, requires = "closed_loop")]
    pub(crate) reference: Option<PathBuf>,
    /// Print the VAF even when it is not meaningful (unstable or divergent simulation), with a warning.
    #[arg(long)]
    pub(crate) score_anyway: bool,
    /// The initial state: zero, estimate (least squares on the model's free response over the first samples; open loop; each experiment's own) or a file of n numbers (JSON array, or separated by commas or white space; the first experiment's, or n·K numbers for K experiments, one state each).
    #[arg(long, default_value = "zero", value_name = "zero|estimate|FILE")]
    pub(crate) x0: String,
    /// Print {"vaf": [...], "closed_loop": …, "meaningful": …, "x0": …} instead of a table.
    #[arg(long)]
    pub(crate) json: bool,
}

/// Where `--x0` says the simulation starts.
enum StartFrom {
    Zero,
    Estimate,
    Given(Vec<f64>),
}

impl StartFrom {
    fn parse(value: &str) -> Result<StartFrom> {
        match value {
            "zero" => Ok(StartFrom::Zero),
            "estimate" => Ok(StartFrom::Estimate),
            path => {
                let text = std::fs::read_to_string(path).map_err(|e| Error::InvalidOption {
                    option: "--x0".into(),
                    message: format!("must be zero, estimate or a file of numbers; {path}: {e}"),
                })?;
                let x0 = text
                    .split(|c: char| c == ',' || c == '[' || c == ']' || c.is_whitespace())
                    .filter(|t| !t.is_empty())
                    .map(|t| {
                        t.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| Error::InvalidOption {
                            option: "--x0".into(),
                            message: format!("{path}: '{t}' is not a finite number"),
                        })
                    })
                    .collect::<Result<Vec<f64>>>()?;
                Ok(StartFrom::Given(x0))
            }
        }
    }

    /// The initial state of each experiment of `data` for `model` (None:
    /// zero); a file of n numbers is the first experiment's state, one of
    /// n·K numbers gives each of the K experiments its own; an estimate is
    /// each one's and is reported on stderr.
    fn resolve(&self, model: &LpvModel, data: &Dataset) -> Result<Vec<Option<Vec<f64>>>> {
        let count = data.experiments().len();
        match self {
            StartFrom::Zero => Ok(vec![None; count]),
            StartFrom::Given(x0) => {
                let n = model.order();
                if x0.len() == n * count && count > 1 {
                    // One state per experiment, in order (as `--json` writes them).
                    return Ok(x0.chunks(n).map(|c| Some(c.to_vec())).collect());
                }
                if x0.len() != n {
                    let each =
                        if count > 1 { format!(" (or {} for its {count} experiments, one state each)", n * count) } else { String::new() };
                    return Err(Error::InvalidOption {
                        option: "--x0".into(),
                        message: format!("the file holds {} numbers; the model has {n} states{each}", x0.len()),
                    });
                }
                let mut all = vec![None; count];
                all[0] = Some(x0.clone());
                Ok(all)
            }
            StartFrom::Estimate => {
                let each = model.estimate_initial_states(data)?;
                for (k, e) in each.iter().enumerate() {
                    let values: Vec<String> = e.x0.iter().map(|x| format!("{x:.6e}")).collect();
                    let of = if count > 1 { format!(" of experiment {}", data.experiments()[k].label(k)) } else { String::new() };
                    eprintln!("initial state{of} estimated from the first {} samples: x0 = [{}]", e.samples, values.join(", "));
                }
                Ok(each.into_iter().map(|e| Some(e.x0)).collect())
            }
        }
    }
}

#[derive(Args)]
pub(crate) struct SimulateArgs {
    #[command(flatten)]
    pub(crate) on: ModelOnData,
    /// The initial state: zero, estimate (from the data's outputs, which must then be there) or a file of n numbers (JSON array, or separated by commas or white space; n·K numbers give each of K experiments its own state).
    #[arg(long, default_value = "zero", value_name = "zero|estimate|FILE")]
    pub(crate) x0: String,
    /// Where to write the simulated outputs (CSV).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(Args)]
pub(crate) struct RefineArgs {
    #[command(flatten)]
    pub(crate) on: ModelOnData,
    #[command(flatten)]
    pub(crate) settings: crate::flags::RefineFlags,
    /// Where to write the refined model (JSON).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

pub(crate) fn refine_cmd(a: &RefineArgs) -> Result<()> {
    use lpvsid::refine::Refinement;
    lpvsid::output::check_writable(&a.out)?;
    let settings = a.settings.settings()?;
    if settings.criterion == Refinement::None {
        return Err(Error::InvalidOption { option: "--refine".into(), message: "must be pem or oe here".into() });
    }
    let (model, data) = a.on.load(true)?;
    let (refined, report) = model.refine(&data, &settings)?;
    for line in report.summary() {
        eprintln!("{line}");
    }
    refined.save(&a.out)?;
    eprintln!("model written to {}", a.out.display());
    Ok(())
}

pub(crate) fn validate_cmd(a: &ValidateArgs) -> Result<()> {
    use lpvsid::validate::{validate_each, Feedback, Loop};
    let start = StartFrom::parse(&a.x0)?;
    if a.closed_loop.is_some() && !matches!(start, StartFrom::Zero) {
        return Err(Error::InvalidOption {
            option: "--x0".into(),
            message: "is for open-loop validation; with --closed-loop the model starts at rest (--x0 zero)".into(),
        });
    }
    let (model, data) = a.on.load(true)?;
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
                    expected: format!("{} (as {})", data.samples(), a.on.data.source()),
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
    let x0s = start.resolve(&model, &data)?;
    let v = validate_each(&model, &data, how, &x0s)?;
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
        let x0 = if x0s.len() == 1 { serde_json::json!(x0s[0]) } else { serde_json::json!(x0s) };
        let experiments: Vec<_> = v.experiments.iter().map(|e| serde_json::json!({ "name": e.name, "vaf": e.vaf })).collect();
        println!(
            "{}",
            serde_json::json!({ "vaf": v.vaf, "closed_loop": v.closed_loop, "meaningful": v.problems.is_empty(), "x0": x0, "experiments": experiments })
        );
    } else if v.experiments.is_empty() {
        println!("{:<12} {:>9}", "output", "VAF [%]");
        for (name, x) in data.output_names().iter().zip(&v.vaf) {
            println!("{name:<12} {x:>9.3}");
        }
    } else {
        // One column per experiment, then the pooled VAF over all of them.
        let mut head = format!("{:<12}", "output");
        for (k, e) in v.experiments.iter().enumerate() {
            head.push_str(&format!(" {:>12}", format!("exp {}", k + 1)));
            println!("experiment {}: {}", k + 1, e.name);
        }
        println!("{head} {:>12}", "pooled [%]");
        for (i, name) in data.output_names().iter().enumerate() {
            let mut line = format!("{name:<12}");
            for e in &v.experiments {
                line.push_str(&format!(" {:>12.3}", e.vaf[i]));
            }
            println!("{line} {:>12.3}", v.vaf[i]);
        }
    }
    Ok(())
}

pub(crate) fn simulate_cmd(a: &SimulateArgs) -> Result<()> {
    lpvsid::output::check_writable(&a.out)?;
    let start = StartFrom::parse(&a.x0)?;
    // A file with inputs only must work, unless x0 is estimated from the outputs.
    let (model, data) = a.on.load(matches!(start, StartFrom::Estimate))?;
    lpvsid::validate::check_channels(&model, &data, false)?;
    let x0s = start.resolve(&model, &data)?;
    let y_hat = model.simulate_each(&data, &x0s)?;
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
