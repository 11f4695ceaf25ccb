//! LTI PBSID and PBSIDopt (thesis appendix B) end to end.

mod common;

use common::{max_eig_error, open_loop_noise_free};
use lpvsid::cases::ClosedLoopLti;
use lpvsid::identify::LtiParams;
use lpvsid::identify::{fit, identify, Method, Order};
use lpvsid::score::vaf;

fn opts(method: Method, p: usize, f: usize, n: Option<usize>) -> LtiParams {
    let mut o = LtiParams::new(method.variant(), p, f);
    if let Some(n) = n {
        o.windows.order = Order::Fixed(n);
    }
    o
}

/// Noise-free open-loop data: an exact ARX predictor exists (a deadbeat
/// observer), so both methods must recover the eigenvalues to rounding-level
/// accuracy. 1e-6 relative is the acceptance bound; what we see is ~1e-14,
/// the bound leaves room for platform differences in the SVDs.
#[test]
fn noise_free_open_loop_recovers_eigenvalues_and_vaf() {
    let (plant, train) = open_loop_noise_free(2000, 1);
    let (_, val) = open_loop_noise_free(2000, 2);
    for method in [Method::LtiPbsidOpt, Method::LtiPbsid] {
        let id = identify(&train, &opts(method, 10, 10, None)).unwrap();
        assert_eq!(id.order, 4, "{method}: the largest gap must sit at the true order");
        let err = max_eig_error(&id.model, &plant);
        assert!(err < 1e-6, "{method}: eigenvalue error {err}");
        let y_hat = id.model.simulate(&val, None).unwrap();
        for (i, v) in vaf(val.y(), y_hat.as_ref()).unwrap().iter().enumerate() {
            assert!(*v >= 99.99, "{method}: VAF of y{} is {v}", i + 1);
        }
        // The singular values past the order are at rounding level.
        let s = id.projection.singular_values();
        assert!(s[4] < 1e-9 * s[0], "{method}: σ5/σ1 = {}", s[4] / s[0]);
    }
}

/// Closed-loop data (u = r − F y, innovation noise at 20 dB, N = 5000):
/// predictor-based methods stay consistent. 2 % is the acceptance bound;
/// the three seeds below give a largest error of 1.0–1.6 % (measured), the
/// spread of one noise realisation at this N.
#[test]
fn closed_loop_eigenvalues_within_two_percent() {
    let case = ClosedLoopLti::builtin();
    for seed in [11, 12, 13] {
        let exp = case.generate(5000, Some(20.0), seed).unwrap();
        for method in [Method::LtiPbsidOpt, Method::LtiPbsid] {
            let id = identify(&exp.train, &opts(method, 10, 10, Some(4))).unwrap();
            let err = max_eig_error(&id.model, &exp.truth);
            assert!(err < 0.02, "{method}, seed {seed}: eigenvalue error {err}");
        }
    }
}

/// The projection is order independent: realising several orders from one
/// projection equals identifying each order from scratch.
#[test]
fn projection_is_reused_across_orders() {
    let exp = ClosedLoopLti::builtin().generate(1500, Some(30.0), 5).unwrap();
    let o = opts(Method::LtiPbsidOpt, 8, 8, None);
    let proj = fit(&exp.train, &o).unwrap();
    for n in [2, 3, 4, 5] {
        let from_proj = proj.realise(n).unwrap();
        let direct = identify(&exp.train, &opts(Method::LtiPbsidOpt, 8, 8, Some(n))).unwrap().model;
        assert_eq!(from_proj.order(), n);
        let a = from_proj.local_eigenvalues().unwrap();
        let b = direct.local_eigenvalues().unwrap();
        assert_eq!(a, b, "order {n}");
    }
}

/// PBSIDopt's block rows are shifted copies of the first (eq. B.5): block
/// row i uses only z_{k+i} … z_{k+p-1}. So with f = 1 both methods build the
/// same Γ·K·Z0 (one regression, i = 0) — to rounding.
#[test]
fn pbsid_and_opt_agree_for_one_block_row() {
    let exp = ClosedLoopLti::builtin().generate(1000, Some(20.0), 3).unwrap();
    let a = fit(&exp.train, &opts(Method::LtiPbsid, 6, 1, None)).unwrap();
    let b = fit(&exp.train, &opts(Method::LtiPbsidOpt, 6, 1, None)).unwrap();
    let diff = (a.gamma_k_z0() - b.gamma_k_z0()).norm_l2() / a.gamma_k_z0().norm_l2();
    assert!(diff < 1e-12, "relative difference {diff}");
}

/// Without a feed-through the model has D = 0 exactly.
#[test]
fn no_feedthrough_gives_zero_d() {
    let exp = ClosedLoopLti::builtin().generate(2000, Some(30.0), 4).unwrap();
    let mut o = opts(Method::LtiPbsidOpt, 8, 8, Some(4));
    o.windows.feedthrough = false;
    let id = identify(&exp.train, &o).unwrap();
    assert_eq!(id.model.d()[0].norm_max(), 0.0);
    assert!(max_eig_error(&id.model, &exp.truth) < 0.05);
}
