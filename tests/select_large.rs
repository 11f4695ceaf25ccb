//! Row selection at N = 50 000 on periodic data: no N×N matrix is formed
//! (one would be 20 GB); the process's peak memory is measured and must
//! stay under 1 GB. Its own test binary, so the peak is this test's alone.

use lpvsid::cases::Flapping;
use lpvsid::identify::LpvParams;
use lpvsid::identify::{identify, Order, Selection};
use lpvsid::score::vaf;

fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn row_selection_at_n_50000_stays_under_1_gb() {
    let exp = Flapping::builtin().generate(50_000, Some(10.0), 2).unwrap();
    let o = LpvParams::opt(8, 8).order(Order::Fixed(2)).selection(Selection::Tolerance(1e-10));
    let id = identify(&exp.train, &o).unwrap();
    let v = vaf(exp.validation.y(), id.model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
    let m = id.projection.reports()[0].selected_rows.unwrap();
    let Some(peak) = peak_rss_kib() else {
        eprintln!("no /proc/self/status: peak memory not measured");
        return;
    };
    eprintln!("N = 50000: {m} kernel rows, validation VAF {v:?}, peak memory {:.0} MiB", peak as f64 / 1024.0);
    assert!(peak < 1 << 20, "peak memory {peak} KiB ≥ 1 GiB");
    // A sanity bound that the model is useful, not a target: 10 dB data (Fig.
    // 3.4 shows runs between ~60 and ~90 % at N = 5000); we measure 93 %.
    assert!(v[0] > 80.0, "VAF {v:?}");
}
