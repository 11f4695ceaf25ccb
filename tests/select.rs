//! Kernel row selection (thesis §4.7) by pivoted partial Cholesky, on the
//! periodic-scheduling flapping data of §3.8.1 whose kernel is rank deficient.

use lpvsid::cases::Flapping;
use lpvsid::identify::{project, Method, Options, Order, Selection};
use lpvsid::Error;

fn opts(method: Method, selection: Selection) -> Options {
    Options { order: Order::Fixed(2), selection, ..Options::new(method, 8, 8) }
}

/// With a tolerance at rounding level the selected rows span the kernel's
/// row space, so the selected least squares has the same minimum-norm
/// predictor as the full kernel: Γ·K·Z0 agrees to the conditioning of the
/// kernel (measured ~2e-11; bound 1e-8), from M ≪ Ñ rows (periodic
/// scheduling with period 10 makes the rank ≈ 120).
#[test]
fn selected_rows_reproduce_the_full_kernel() {
    let exp = Flapping::builtin().generate(1500, Some(10.0), 1).unwrap();
    for method in [Method::LpvPbsidOpt, Method::LpvPbsid] {
        let full = project(&exp.train, &opts(method, Selection::All)).unwrap();
        let sel = project(&exp.train, &opts(method, Selection::Tolerance(1e-10))).unwrap();
        let d = (full.gamma_k_z0() - sel.gamma_k_z0()).norm_l2() / full.gamma_k_z0().norm_l2();
        let m = sel.reports()[0].selected_rows.unwrap();
        eprintln!("{method}: {m} of {} rows, relative difference {d:e}", exp.train.samples() - 15);
        assert!(d < 1e-8, "{method}: {d}");
        assert!(m < 200, "{method}: {m} rows selected");
    }
}

#[test]
fn a_fixed_count_keeps_that_many_rows() {
    let exp = Flapping::builtin().generate(800, Some(10.0), 2).unwrap();
    let p = project(&exp.train, &opts(Method::LpvPbsidOpt, Selection::Count(37))).unwrap();
    assert_eq!(p.reports()[0].selected_rows, Some(37));
    // More rows than the kernel's rank: selection stops when the rank is exhausted.
    let p = project(&exp.train, &opts(Method::LpvPbsidOpt, Selection::Count(700))).unwrap();
    let m = p.reports()[0].selected_rows.unwrap();
    assert!(m < 200, "{m}");
}

#[test]
fn bad_selection_options() {
    let exp = Flapping::builtin().generate(300, Some(10.0), 3).unwrap();
    let bad = |o: Options| project(&exp.train, &o).unwrap_err();
    assert!(matches!(bad(opts(Method::LpvPbsidOpt, Selection::Count(0))), Error::InvalidOption { option, .. } if option == "--select"));
    assert!(matches!(bad(opts(Method::LpvPbsidOpt, Selection::Tolerance(1.5))), Error::InvalidOption { option, .. } if option == "--select-tol"));
    assert!(matches!(bad(opts(Method::LpvPbsidOpt, Selection::Tolerance(0.0))), Error::InvalidOption { .. }));
    let primal = Options { form: lpvsid::identify::Form::Primal, ..opts(Method::LpvPbsidOpt, Selection::Count(5)) };
    assert!(matches!(bad(primal), Error::InvalidOption { .. }));
    let lti = Options { selection: Selection::Count(5), ..Options::new(Method::LtiPbsidOpt, 3, 3) };
    assert!(matches!(bad(lti), Error::InvalidOption { .. }));
    let tight = Options { memory_limit: 1 << 20, ..opts(Method::LpvPbsidOpt, Selection::Count(100)) };
    assert!(matches!(bad(tight), Error::TooBig { .. }));
}
