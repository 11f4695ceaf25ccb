//! The kernel form (Theorems 4.1, 4.2, appendix C) against the primal form
//! (explicit Kronecker regressors, eq. 4.7c) on seeded random problems, and
//! the LPV methods with m = 1 against the LTI methods of appendix B.
//!
//! Tolerance: unregularised full-rank regressions solve the same least
//! squares problem; the kernel route squares the regressor's condition
//! number (G = ΦᵀΦ), so agreement is ~κ(Φ)²·ε ≈ 1e-12 for these random,
//! well-conditioned data; 1e-9 (the acceptance bound) leaves room for that
//! while any error in the Kronecker algebra gives O(1) differences.

use faer::Mat;
use lpvsid::cases::{stream, white_noise};
use lpvsid::identify::{fit, Form, Method};
use lpvsid::identify::{LpvParams, Params};
use lpvsid::model::{Dependence, Structure};
use lpvsid::{Dataset, LpvModel};

/// Random affine data: mu = [1; uniform(-1, 1) …], u and y white noise
/// (the algebra needs no system: any data must give equal Γ·K·Z0).
fn random_data(m: usize, r: usize, l: usize, n: usize, seed: u64) -> Dataset {
    let mut rng = stream(seed, 3);
    let u = white_noise(&mut rng, r, n);
    let y = white_noise(&mut rng, l, n);
    let w = white_noise(&mut rng, m, n);
    let mu = Mat::from_fn(m, n, |i, k| if i == 0 { 1.0 } else { w[(i, k)].tanh() });
    Dataset::new(u, y, if m > 1 { Some(mu) } else { None }).unwrap()
}

fn rel_diff(a: faer::MatRef<'_, f64>, b: faer::MatRef<'_, f64>) -> f64 {
    (a - b).norm_l2() / a.norm_l2()
}

#[test]
fn kernel_equals_primal_for_every_structure_and_method() {
    // (m, r, l, p, f, N): SISO and MIMO, several scheduling dimensions.
    let shapes = [(2, 1, 1, 2, 2, 500), (3, 1, 2, 2, 2, 700), (2, 2, 1, 3, 2, 900), (4, 2, 3, 1, 1, 300)];
    let mut checked = 0;
    for (si, &(m, r, l, p, f, n)) in shapes.iter().enumerate() {
        let data = random_data(m, r, l, n, 100 + si as u64);
        for structure in Structure::TABLE {
            for method in [Method::LpvPbsidOpt, Method::LpvPbsid] {
                for feedthrough in [true, false] {
                    let mut o = LpvParams::new(method.variant(), p, f);
                    o.structure = Some(structure);
                    o.windows.feedthrough = feedthrough;
                    o.form = Form::Kernel;
                    let kernel = fit(&data, &o).unwrap();
                    o.form = Form::Primal;
                    let primal = fit(&data, &o).unwrap();
                    for rep in primal.reports() {
                        let q = rep.rank.unwrap();
                        assert!(q < n - p - f + 1, "the test must be a full-rank case: rank {q}");
                    }
                    let d = rel_diff(kernel.gamma_k_z0(), primal.gamma_k_z0());
                    assert!(d < 1e-9, "m={m} r={r} l={l} p={p} f={f} {method} {structure} D={feedthrough}: relative difference {d}");
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 4 * 6 * 2 * 2);
}

#[test]
fn bilinear_kernel_equals_primal() {
    let data = random_data(1, 2, 1, 600, 7);
    for method in [Method::LpvPbsidOpt, Method::LpvPbsid] {
        let mut o = LpvParams::new(method.variant(), 2, 2);
        o.bilinear = true;
        o.form = Form::Kernel;
        let kernel = fit(&data, &o).unwrap();
        o.form = Form::Primal;
        let primal = fit(&data, &o).unwrap();
        let d = rel_diff(kernel.gamma_k_z0(), primal.gamma_k_z0());
        assert!(d < 1e-9, "{method}: {d}");
    }
}

/// With no scheduling (m = 1, mu ≡ 1) the LPV methods are the LTI methods:
/// same least squares, so Γ·K·Z0 agrees to rounding (same κ² argument).
#[test]
fn lpv_with_m1_reproduces_lti() {
    let data = random_data(1, 2, 2, 800, 11);
    for (lpv, lti) in [(Method::LpvPbsidOpt, Method::LtiPbsidOpt), (Method::LpvPbsid, Method::LtiPbsid)] {
        let a = fit(&data, &Params::new(lpv, 5, 4)).unwrap();
        let b = fit(&data, &Params::new(lti, 5, 4)).unwrap();
        let d = rel_diff(a.gamma_k_z0(), b.gamma_k_z0());
        assert!(d < 1e-9, "{lpv} vs {lti}: {d}");
        for (x, y) in a.singular_values().iter().zip(b.singular_values()) {
            assert!((x - y).abs() <= 1e-9 * b.singular_values()[0], "{x} vs {y}");
        }
    }
}

#[test]
fn structure_strings_and_table() {
    let s = Structure::parse("C=pv,D=pv,K=const", Structure::CHAPTER4).unwrap();
    assert_eq!(
        s,
        Structure {
            a: Dependence::Varying,
            b: Dependence::Varying,
            c: Dependence::Varying,
            d: Dependence::Varying,
            k: Dependence::Constant
        }
    );
    s.check_table().unwrap();
    assert!(Structure::parse("B=maybe", Structure::CHAPTER4).is_err());
    assert!(Structure::parse("X=pv", Structure::CHAPTER4).is_err());
    assert!(Structure::parse("B=pv,B=const", Structure::CHAPTER4).is_err());
    assert!(Structure::parse("B pv", Structure::CHAPTER4).is_err());
    let not_in_table = Structure::parse("C=pv", Structure::CHAPTER4).unwrap();
    let err = not_in_table.check_table().unwrap_err().to_string();
    assert!(err.contains("C and D"), "{err}");
}

/// B varying with K constant and a constant output equation (the
/// combination appendix C's rows leave out) on §4.8.1's data at 40 dB: the
/// benchmark's true K is constant (one part), so this structure holds the
/// system exactly. Both forms identify it and give the same model: their
/// frozen eigenvalues agree to 1e-6 (the regressions agree to ~κ²ε on
/// Γ·K·Z0, amplified by the SVD and realisation by no more than the
/// inverse singular-value gap). p = 5: with K constant the regressor is a
/// subset of the K-varying one and has no terms that absorb the truncated
/// past Ã^p x_k, so short windows leave a bias (near noise-free, measured:
/// 78 / 96 / 99.7 % at p = 3 / 4 / 5, where K varying gets 99.997 % at
/// p = 3); at p = 5 the model validates above 99.5 % on fresh data.
#[test]
fn b_varying_with_k_constant_identifies_on_both_forms() {
    use lpvsid::cases::Verdult;
    use lpvsid::identify::{identify, Order};
    let case = Verdult::builtin();
    assert_eq!(case.system.k().len(), 1, "the benchmark's K is constant");
    let exp = case.generate(2000, Some(40.0), 61).unwrap();
    let structure = Structure::parse("B=pv,C=const,D=const,K=const", Structure::CHAPTER4).unwrap();
    let mut eig = Vec::new();
    for form in [Form::Kernel, Form::Primal] {
        let mut o = LpvParams::opt(5, 5).order(Order::Fixed(4));
        o.structure = Some(structure);
        o.form = form;
        let model: LpvModel = identify(&exp.train, &o).unwrap().model;
        assert_eq!((model.k().len(), model.b().len(), model.c().len()), (1, 4, 1), "{form:?}");
        let y_hat = model.simulate(&exp.validation, None).unwrap();
        let vaf = lpvsid::score::vaf(exp.validation.y(), y_hat.as_ref()).unwrap();
        assert!(vaf.iter().all(|&v| v > 99.5), "{form:?}: {vaf:?}");
        let mut ev: Vec<(f64, f64)> =
            model.frozen(&[1.0, 0.3, -0.2, 0.1]).unwrap().eigenvalues().unwrap().iter().map(|z| (z.re, z.im)).collect();
        ev.sort_by(|a, b| a.partial_cmp(b).unwrap());
        eig.push(ev);
    }
    for (a, b) in eig[0].iter().zip(&eig[1]) {
        assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6, "kernel {:?} primal {:?}", eig[0], eig[1]);
    }
}
