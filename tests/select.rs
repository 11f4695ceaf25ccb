//! Kernel row selection (thesis §4.7) by pivoted partial Cholesky, on the
//! periodic-scheduling flapping data of §3.8.1 whose kernel is rank deficient.

use lpvsid::cases::Flapping;
use lpvsid::identify::{fit, Method, Order, Selection};
use lpvsid::identify::{LpvParams, Params, Setting};
use lpvsid::Error;

fn opts(method: Method, selection: Selection) -> LpvParams {
    LpvParams::new(method.variant(), 8, 8).order(Order::Fixed(2)).selection(selection)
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
        let full = fit(&exp.train, &opts(method, Selection::All)).unwrap();
        let sel = fit(&exp.train, &opts(method, Selection::Tolerance(1e-10))).unwrap();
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
    let p = fit(&exp.train, &opts(Method::LpvPbsidOpt, Selection::Count(37))).unwrap();
    assert_eq!(p.reports()[0].selected_rows, Some(37));
    // More rows than the kernel's rank: selection stops when the rank is exhausted.
    let p = fit(&exp.train, &opts(Method::LpvPbsidOpt, Selection::Count(700))).unwrap();
    let m = p.reports()[0].selected_rows.unwrap();
    assert!(m < 200, "{m}");
}

#[test]
fn bad_selection_options() {
    let exp = Flapping::builtin().generate(300, Some(10.0), 3).unwrap();
    let bad = |o: LpvParams| fit(&exp.train, &o).unwrap_err();
    assert!(matches!(bad(opts(Method::LpvPbsidOpt, Selection::Count(0))), Error::InvalidParameter { param, .. } if param == "selection"));
    assert!(
        matches!(bad(opts(Method::LpvPbsidOpt, Selection::Tolerance(1.5))), Error::InvalidParameter { param, .. } if param == "selection_tolerance")
    );
    assert!(matches!(bad(opts(Method::LpvPbsidOpt, Selection::Tolerance(0.0))), Error::InvalidParameter { .. }));
    let primal = opts(Method::LpvPbsidOpt, Selection::Count(5)).form(lpvsid::identify::Form::Primal);
    assert!(matches!(bad(primal), Error::InvalidParameter { .. }));
    // Row selection cannot be written into an LTI method's parameters; set by name, it is refused.
    let lti = Params::new(Method::LtiPbsidOpt, 3, 3).set(Setting::Selection(5));
    assert!(matches!(lti, Err(Error::InvalidParameter { param, .. }) if param == "selection"));
    let tight = opts(Method::LpvPbsidOpt, Selection::Count(100)).memory_limit(1 << 18);
    assert!(matches!(bad(tight), Error::TooBig { .. }));
}

/// §4.8.2 (Fig. 4.1): the flapping model with C = I under a periodic LQR
/// state feedback, N = 2000, p = f = 8, kernel LPV-PBSIDopt with M = 100
/// selected rows and no regularisation: validation VAF ≥ 90 % on both
/// channels (mean of 5 seeded runs; we measure ≈ 92 / 92, and ≈ 99.8 / 99.7
/// with all 180 rows of the kernel's rank). D = 0 is imposed
/// (--no-feedthrough): the plant is strictly proper, and with u_k fed back
/// from y_k a feed-through cannot be estimated consistently in closed loop.
#[test]
fn closed_loop_periodic_feedback_with_100_selected_rows() {
    let case = lpvsid::cases::FlappingClosedLoop::builtin();
    let runs = 5;
    let mut mean = [0.0; 2];
    for seed in 0..runs {
        let exp = case.generate(2000, 10 + seed).unwrap();
        let o = opts(Method::LpvPbsidOpt, Selection::Count(100)).feedthrough(false);
        let id = lpvsid::identify::identify(&exp.train, &o).unwrap();
        assert_eq!(id.projection.reports()[0].selected_rows, Some(100));
        let v = lpvsid::score::vaf(exp.validation.y(), id.model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
        for i in 0..2 {
            mean[i] += v[i] / runs as f64;
        }
    }
    eprintln!("§4.8.2, M = 100: mean validation VAF {mean:?}");
    assert!(mean.iter().all(|&v| v >= 90.0), "{mean:?}");
}
