//! `lpvsid demo`: the main job on built-in data.

use super::*;

#[derive(Args)]
pub(crate) struct DemoArgs {
    /// Seed of the generated data.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Samples per data set.
    #[arg(long, default_value_t = 5000)]
    pub(crate) samples: usize,
    /// Also write the 20 dB data set (train.csv, validation.csv) and the true
    /// model (true-model.json) into this folder.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Folder for the small §4.8.1 / §4.8.3 study's plots (SVG).
    #[arg(long, default_value = "demo-plots")]
    pub(crate) plots: PathBuf,
    /// Skip the study and its plots.
    #[arg(long)]
    pub(crate) no_plots: bool,
}

pub(crate) fn demo_cmd(a: &DemoArgs) -> Result<()> {
    println!("lpvsid demo (seed {}): identify built-in systems, validate on fresh data (VAF of the simulated model output)\n", a.seed);
    println!(
        "{:<26} {:<15} {:>6} {:>5} {:<13} {:>5} {:>12} {:<24} {:>8}  route",
        "case", "method", "SNR", "p/f", "reg", "order", "max|Δλ|/|λ|", "VAF per output [%]", "time"
    );
    let row = |case: &str, exp: &Experiment, params: &Params, snr: Option<f64>| -> Result<()> {
        let t0 = Instant::now();
        let id = lpvsid::identify::ParamGuard::check(params)?.bind(&exp.train)?.with_backend(&lpvsid::kernel::CpuBackend).identify()?;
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
        let pf = format!("{}/{}", params.windows().past, params.windows().future);
        let reg = match params {
            Params::Lpv(p) => p.regularisation,
            _ => Regularisation::NONE,
        };
        let route = id.projection.route().unwrap_or("-");
        println!(
            "{case:<26} {:<15} {snr_s:>6} {pf:>5} {:<13} {:>5} {eig:>12} {vs:<24} {:>6.0}ms  {route}",
            params.method().name(),
            reg.to_string(),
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
            row("LTI closed loop (demo)", &exp, &Params::new(method, 10, 10), snr)?;
        }
    }
    let verdult = Verdult::builtin();
    for snr in [None, Some(40.0)] {
        let exp = verdult.generate(1000, snr, a.seed)?;
        for reg in [Regularisation::NONE, Regularisation::TIKHONOV_GCV] {
            let params = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(reg).into();
            row("Verdult §4.8.1, N=1000", &exp, &params, snr)?;
        }
    }
    let bilinear = Bilinear::builtin();
    let exp = bilinear.generate(1000, None, a.seed)?;
    for p in [2, 5, 14] {
        let params = LpvParams::opt(p, 2).order(Order::Fixed(2)).bilinear(true).into();
        row("bilinear §4.8.3, N=1000", &exp, &params, None)?;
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
pub(crate) fn demo_study(a: &DemoArgs) -> Result<()> {
    use lpvsid::plot::results as plots;
    use lpvsid::study::{run_study, Case};
    let t0 = Instant::now();
    let case = Case::Verdult;
    let (samples, snr) = case.default_experiment();
    let ids: Vec<u64> = (0..20).collect();
    let runs = run_study(case, a.seed, &ids, samples, snr, &case.default_params())?;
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
        let mut params = bilinear.default_params();
        params.windows_mut().past = p;
        let ids: Vec<u64> = (0..10).collect();
        over_p.extend(run_study(bilinear, a.seed, &ids, 1000, Some(20.0), &params)?);
    }
    plots::vaf_against_past(
        &over_p,
        &dir.join("bilinear-vaf-vs-p.svg"),
        "§4.8.3 bilinear: VAF against p (10 runs per p, N = 1000, 20 dB)",
    )?;
    println!("plots (SVG) written to {}/ in {:.1} s: verdult-vaf-histogram, verdult-eigenvalues, verdult-bode-u1-y1, verdult-singular-values, bilinear-vaf-vs-p", dir.display(), t0.elapsed().as_secs_f64());
    Ok(())
}
