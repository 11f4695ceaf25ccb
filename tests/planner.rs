//! The route planner: which route it takes, that every exact route gives
//! the dense kernel's answer, and that a problem over the memory limit is
//! refused by the estimate, before any work.

use lpvsid::cases::Verdult;
use lpvsid::identify::{fit, identify, plan, Form, LowRank, Method, Order, Route};
use lpvsid::identify::{LpvParams, LtiParams};
use lpvsid::score::vaf;
use lpvsid::solve::Regularisation;
use lpvsid::Error;

fn opts(p: usize) -> LpvParams {
    LpvParams::opt(p, p).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV)
}

/// Verdult p = 3: q = 422 regressor rows against Ñ = 3995 columns.
#[test]
fn planner_takes_primal_when_q_is_much_smaller_than_n() {
    let exp = Verdult::builtin().generate(4000, Some(40.0), 1).unwrap();
    let plan = plan(&exp.train, &opts(3)).unwrap();
    assert_eq!(plan.chosen.route, Route::Primal, "{}", plan.summary());
    assert!(plan.chosen.detail.contains("q = 422"), "{}", plan.chosen.detail);
    let runner = plan.runner_up().expect("the kernel routes were considered");
    assert!(matches!(runner.route, Route::LowRankKernel | Route::DenseKernel));
    assert!(plan.summary().contains("runner-up"), "{}", plan.summary());
}

/// Verdult p = 5: q = 5·(4 + … + 4⁵) + 2 = 6822 rows against Ñ = 991.
#[test]
fn planner_takes_a_kernel_route_when_q_exceeds_n() {
    let exp = Verdult::builtin().generate(1000, Some(40.0), 1).unwrap();
    let plan = plan(&exp.train, &opts(5)).unwrap();
    assert!(matches!(plan.chosen.route, Route::DenseKernel | Route::LowRankKernel), "{}", plan.summary());
    let primal = plan.candidates.iter().find(|c| c.route == Route::Primal).unwrap();
    assert!(primal.detail.contains("6822"), "{}", primal.detail);
    assert!(primal.seconds > plan.chosen.seconds);
}

/// Every exact route against the dense f64 kernel, Tikhonov + GCV, on a
/// small problem where all three run (q = 422 < Ñ): the same predictor, so Γ·K·Z0 agrees
/// to the solve's conditioning (primal: the Gram's eigendecomposition in
/// place of the tridiagonal GCV, 1e-6; low rank: the factor to rounding
/// level, 1e-6), λ to 1e-5 (the flat GCV minimum) and the validation VAF to
/// 0.01 points (the acceptance bound).
#[test]
fn every_route_matches_the_dense_kernel() {
    let exp = Verdult::builtin().generate(1600, Some(40.0), 6).unwrap();
    // PBSID with p = f = 2 (windows 2 and 3, q = 422): at p = f = 3 its
    // widest regression, window 5, has q = 6822 > Ñ rows.
    for (method, p) in [(Method::LpvPbsidOpt, 3), (Method::LpvPbsid, 2)] {
        let base = LpvParams { variant: method.variant(), ..opts(p) };
        let dense_opts = base.clone().form(Form::Kernel).low_rank(LowRank::Off);
        let dense = fit(&exp.train, &dense_opts).unwrap();
        assert_eq!(dense.route(), Some("dense kernel"));
        let dense_vaf =
            vaf(exp.validation.y(), identify(&exp.train, &dense_opts).unwrap().model.simulate(&exp.validation, None).unwrap().as_ref())
                .unwrap();
        for (o, route) in
            [(base.clone().form(Form::Primal), "primal"), (base.clone().form(Form::Kernel).low_rank(LowRank::Always), "low-rank kernel")]
        {
            let other = fit(&exp.train, &o).unwrap();
            assert_eq!(other.route(), Some(route));
            let d = (dense.gamma_k_z0() - other.gamma_k_z0()).norm_l2() / dense.gamma_k_z0().norm_l2();
            eprintln!("{method} {route}: relative difference {d:e}");
            assert!(d < 1e-6, "{method} {route}: {d}");
            for (a, b) in dense.reports().iter().zip(other.reports()) {
                let (a, b) = (a.lambda.unwrap(), b.lambda.unwrap());
                assert!((a - b).abs() <= 1e-5 * a, "{method} {route}: λ {a} vs {b}");
            }
            let v =
                vaf(exp.validation.y(), identify(&exp.train, &o).unwrap().model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
            for (x, y) in dense_vaf.iter().zip(&v) {
                assert!((x - y).abs() < 0.01, "{method} {route}: VAF {x} vs {y}");
            }
        }
    }
}

/// The low-rank route with a small limit: refused by the plan (no work
/// done), naming the route, its estimate and what would fit. Its rank bound
/// is the regressor's independent rows: 242 of §4.8.1's 422 (its scheduling
/// products span fewer functions than they count), one 8-byte factor of
/// 242 × 11 995 entries (22 MiB) and the data, 30 MiB, over a 24 MiB limit.
#[test]
fn over_the_limit_is_refused_before_work_naming_what_fits() {
    let exp = Verdult::builtin().generate(12_000, Some(40.0), 1).unwrap();
    let o = opts(3).form(Form::Kernel).low_rank(LowRank::Always).memory_limit(24 << 20);
    let t = std::time::Instant::now();
    let err = identify(&exp.train, &o).unwrap_err();
    let elapsed = t.elapsed();
    let Error::TooBig { bytes, limit, .. } = &err else { panic!("{err:?}") };
    assert!(bytes > limit);
    let msg = err.to_string();
    eprintln!("{msg} ({elapsed:?})");
    assert!(msg.contains("low-rank kernel") && msg.contains("rank ≤ 242") && msg.contains("MiB"), "{msg}");
    assert!(msg.contains("`selection = ") && msg.contains("`past = "), "{msg}");
    assert!(!msg.contains("--"), "the library names no flag: {msg}");
    // The same problem with what the message offers fits.
    let p = msg
        .split("`past = ")
        .nth(1)
        .and_then(|s| s.split('`').next())
        .and_then(|s| s.parse::<usize>().ok())
        .expect("a past window is offered");
    let mut smaller = o.clone();
    (smaller.windows.past, smaller.windows.future) = (p, p);
    plan(&exp.train, &smaller).unwrap();
}

/// The primal route whose regressor cannot fit points to the kernel form.
#[test]
fn primal_form_over_the_limit_points_to_the_kernel_form() {
    let exp = Verdult::builtin().generate(1000, Some(40.0), 1).unwrap();
    let err = plan(&exp.train, &opts(8).form(Form::Primal)).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("`form = kernel`") && msg.contains("primal"), "{msg}");
}

/// LTI PBSIDopt and PBSID: the stored least squares while it fits, the
/// streamed Gram route when only that fits. Same unregularised least
/// squares; the Gram squares the regressor's condition number (~1e2 for
/// this closed-loop data), so Γ·K·Z0 agrees to ~κ²·ε ≈ 1e-12; 1e-8 bounds it.
#[test]
fn lti_streams_when_the_stored_regressor_does_not_fit() {
    use lpvsid::cases::ClosedLoopLti;
    let exp = ClosedLoopLti::builtin().generate(20_000, Some(30.0), 5).unwrap();
    for method in [Method::LtiPbsidOpt, Method::LtiPbsid] {
        let o = LtiParams::new(method.variant(), 10, 10).order(Order::Fixed(4));
        let stored = fit(&exp.train, &o).unwrap();
        assert_eq!(stored.route(), Some("least squares"));
        let small = o.clone().memory_limit(30 << 20);
        let p = plan(&exp.train, &small).unwrap();
        assert_eq!(p.chosen.route, Route::Primal, "{}", p.summary());
        assert!(p.candidates.iter().any(|c| c.route == Route::LeastSquares && !c.fits));
        let streamed = fit(&exp.train, &small).unwrap();
        assert_eq!(streamed.route(), Some("primal"));
        let d = (stored.gamma_k_z0() - streamed.gamma_k_z0()).norm_l2() / stored.gamma_k_z0().norm_l2();
        eprintln!("{method}: relative difference {d:e}");
        assert!(d < 1e-8, "{method}: {d}");
    }
}
