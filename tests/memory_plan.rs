//! The memory planner against the measured peak of a dense-kernel
//! identification. Its own test binary (one test), so the process's peak
//! resident memory (VmHWM) is this problem's.

use lpvsid::cases::Verdult;
use lpvsid::identify::LpvParams;
use lpvsid::identify::{identify, plan, Form, LowRank, Order};
use lpvsid::solve::Regularisation;

fn status_kib(key: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse().ok()
}

/// Dense kernel, Tikhonov + GCV, Ñ = 2995: the plan counts the kernel and the
/// tridiagonalisation's copy (2 × 72 MB). The measured growth of the peak
/// over the resident size before the run must be within a factor 2 of it.
#[test]
fn planner_estimate_is_within_2x_of_the_measured_peak() {
    let exp = Verdult::builtin().generate(3000, Some(40.0), 2).unwrap();
    let opts =
        LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV).low_rank(LowRank::Off).form(Form::Kernel);
    let plan = plan(&exp.train, &opts).unwrap().chosen;
    assert_eq!(plan.route.name(), "dense kernel");
    let (Some(before), Some(_)) = (status_kib("VmRSS:"), status_kib("VmHWM:")) else {
        eprintln!("no /proc/self/status: peak memory not measured");
        return;
    };
    identify(&exp.train, &opts).unwrap();
    let peak = status_kib("VmHWM:").unwrap();
    let used = (peak.saturating_sub(before)) as f64 * 1024.0;
    let ratio = used / plan.bytes as f64;
    eprintln!("plan {:.1} MiB, measured peak growth {:.1} MiB (ratio {ratio:.2})", plan.bytes as f64 / 1048576.0, used / 1048576.0);
    assert!((0.5..=2.0).contains(&ratio), "estimate {} bytes, measured {used} bytes", plan.bytes);
}
