//! The low-rank kernel route (G = L Lᵀ by pivoted partial Cholesky to
//! rounding level, solves in O(Ñ·M²)) against the dense f64 route.

use lpvsid::cases::Verdult;
use lpvsid::identify::LpvParams;
use lpvsid::identify::{fit, Form, LowRank, Method};
use lpvsid::solve::Regularisation;

/// Verdult's kernel at p = 3 has rank ≤ q = 422 (we find ≈ 240) for Ñ = 1595:
/// the factor reproduces G to rounding, so every regularisation gives the
/// dense route's Γ·K·Z0 to the conditioning of the solve (bound 1e-6;
/// Tikhonov/TSVD, measured ~1e-10) and the same λ (GCV: the same function
/// on the same spectrum, 1e-5 for the flat minimum). Γ·K·Z0 comes from the
/// pivot rows in O(Ñ·M) (β = α L L11⁻¹), not from the Ñ×Ñ products: the
/// same bound holds, since the pivot columns span the regressor's columns
/// to the factor's rounding level.
#[test]
fn low_rank_route_matches_dense() {
    let exp = Verdult::builtin().generate(1600, Some(40.0), 6).unwrap();
    for method in [Method::LpvPbsidOpt, Method::LpvPbsid] {
        for reg in [Regularisation::NONE, Regularisation::tikhonov(1.0), Regularisation::TIKHONOV_GCV, Regularisation::tsvd(100)] {
            let base = LpvParams::new(method.variant(), 3, 3).regularisation(reg).form(Form::Kernel);
            let dense = fit(&exp.train, &base.clone().low_rank(LowRank::Off)).unwrap();
            let low = fit(&exp.train, &base.clone().low_rank(LowRank::Always)).unwrap();
            let m = low.reports()[0].low_rank.expect("the low-rank route reports its rank");
            assert_eq!(low.route(), Some("low-rank kernel"));
            assert!(dense.reports()[0].low_rank.is_none());
            let d = (dense.gamma_k_z0() - low.gamma_k_z0()).norm_l2() / dense.gamma_k_z0().norm_l2();
            eprintln!("{method} {reg}: rank {m}, relative difference {d:e}");
            assert!(m < 1595 / 4, "{m}");
            assert!(d < 1e-6, "{method} {reg}: {d}");
            if let (Some(a), Some(b)) = (dense.reports()[0].lambda, low.reports()[0].lambda) {
                assert!((a - b).abs() <= 1e-5 * a, "{method} {reg}: λ {a} vs {b}");
            }
        }
    }
}

#[test]
fn low_rank_option_strings() {
    assert_eq!("auto".parse::<LowRank>().unwrap(), LowRank::Auto);
    assert_eq!("off".parse::<LowRank>().unwrap(), LowRank::Off);
    assert_eq!("always".parse::<LowRank>().unwrap(), LowRank::Always);
    assert!("sometimes".parse::<LowRank>().is_err());
}
