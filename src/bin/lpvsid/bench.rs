//! `lpvsid bench`: timings over N, routes and backends.

use super::*;

#[derive(Args)]
pub(crate) struct BenchArgs {
    /// Sample counts, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1000usize, 2000, 4000])]
    pub(crate) samples: Vec<usize>,
    /// Past (= future) windows, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![3usize])]
    pub(crate) past: Vec<usize>,
    /// Routes: auto (the planner's choice), primal, dense, low-rank, selected (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec!["auto".to_string(), "primal".to_string(), "dense".to_string(), "low-rank".to_string()])]
    pub(crate) routes: Vec<String>,
    /// Backends: cpu, gpu (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec!["cpu".to_string()])]
    pub(crate) backends: Vec<String>,
    /// Skip runs the planner estimates above this many seconds.
    #[arg(allow_negative_numbers = true, long, default_value_t = 120.0)]
    pub(crate) max_seconds: f64,
    /// Also time this many runs of the §4.8.1 Monte-Carlo study (0: none).
    #[arg(long, default_value_t = 0)]
    pub(crate) montecarlo: usize,
    /// Print under each row the seconds of each stage of its identification.
    #[arg(long)]
    pub(crate) stages: bool,
    /// Write the rows as JSON lines to this file as well.
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
}

pub(crate) fn bench_cmd(a: &BenchArgs) -> Result<()> {
    // Peak memory is the identification's own heap peak, counted by the
    // binary's allocator.
    lpvsid::bench::set_allocation_meter(crate::alloc::METER);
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
    lpvsid::bench::warm_up(&lpvsid::kernel::CpuBackend)?;
    let rates = lpvsid::bench::measure_rates(gemm)?;
    lpvsid::bench::set_machine_rates(rates);
    println!(
        "LPV-PBSIDopt + Tikhonov/GCV, Verdult §4.8.1 (m = 4, r = 2, l = 3), SNR 40 dB, order 4; GEMM rate here {:.1} Gflop/s",
        gemm / 1e9
    );
    println!(
        "rates measured here (est. prices at them; the planner's built-in dev-2c estimate is in the JSON rows): tridiagonal {:.1} (its streamed part {:.1}, GCV solve below 512 rows {:.1}), eigen {:.1} at 600 rows ({:.1} at 1000, below 512 rows {:.1}), kernel entries {:.1} (a row at a time {:.1}), primal fill {:.1} ({:.1} reduced), axpy {:.1}, streamed update {:.1} Gflop/s; {:.2} µs a sample ({:.2} past {:.0} samples), {:.1} ms an identification",
        rates.tridiag / 1e9,
        rates.tridiag_stream / 1e9,
        rates.tridiag_small / 1e9,
        rates.eig / 1e9,
        rates.eig_large / 1e9,
        rates.eig_small / 1e9,
        rates.entry / 1e9,
        rates.row_entry / 1e9,
        rates.fill / 1e9,
        rates.fill_reduced / 1e9,
        rates.axpy / 1e9,
        rates.stream / 1e9,
        rates.per_sample * 1e6,
        rates.per_sample_long * 1e6,
        rates.knee,
        rates.fixed * 1e3
    );
    println!(
        "{:>8} {:>2} {:<16} {:<12} {:>9} {:>9} {:>9} {:>6} {:>10} {:>10} {:>9} {:>5} VAF [%]",
        "N", "p", "route", "backend", "time [s]", "est. [s]", "floor [s]", "×floor", "peak [MiB]", "est. [MiB]", "Gflop", "rank"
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
                        "{:>8} {:>2} {:<16} {:<12} {:>9.4} {:>9.4} {:>9.4} {:>6.2} {:>10} {:>10.1} {:>9.2} {:>5} {v}",
                        n,
                        p,
                        r.route,
                        name,
                        r.seconds,
                        r.estimated_seconds_here.unwrap_or(r.estimated_seconds),
                        r.flops / gemm,
                        r.seconds / (r.flops / gemm),
                        r.peak_bytes.map_or("-".into(), |b| format!("{:.1}", mib(b))),
                        mib(r.estimated_bytes),
                        r.flops / 1e9,
                        r.rank.map_or("-".into(), |m| m.to_string())
                    );
                    if a.stages {
                        let parts = r.stages.iter().map(|(name, t)| format!("{name} {:.1} ms", t * 1e3)).collect::<Vec<_>>();
                        println!("{:>12}stages: {}", "", parts.join("; "));
                    }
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
        let floor = gemm / lpvsid::bench::study_run_flops()?;
        let rate = a.montecarlo as f64 / secs;
        println!(
            "Monte-Carlo §4.8.1 (N = 1000, p = f = 3, Tikhonov/GCV, with validation): {} runs in {secs:.2} s, {rate:.0} runs/s on {} threads ({:.0} % of the floor's {floor:.0} runs/s: the GEMM rate over one run's flops)",
            a.montecarlo,
            rayon::current_num_threads(),
            100.0 * rate / floor
        );
    }
    Ok(())
}
