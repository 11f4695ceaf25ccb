//! The regularised solves: the spectral GCV formula against the direct
//! influence-matrix definition, dual against primal, and option parsing.

use faer::{Mat, Side};
use lpvsid::cases::{stream, white_noise};
use lpvsid::solve::{solve_dual, solve_dual_eigen, solve_primal, Regularisation};

fn problem(q: usize, n: usize, seed: u64) -> (Mat<f64>, Mat<f64>) {
    let mut rng = stream(seed, 9);
    let phi = white_noise(&mut rng, q, n);
    let theta = white_noise(&mut rng, 2, q);
    let noise = white_noise(&mut rng, 2, n);
    let y = &theta * &phi + faer::Scale(0.3) * &noise;
    (phi, y)
}

/// GCV(λ) = ‖(I − A(λ)) Yᵀ‖² / tr(I − A(λ))² with the influence matrix
/// A(λ) = G (G + λI)⁻¹, computed directly (no eigendecomposition).
fn gcv_direct(g: &Mat<f64>, y: &Mat<f64>, lambda: f64) -> f64 {
    let n = g.nrows();
    let mut gl = g.clone();
    for i in 0..n {
        gl[(i, i)] += lambda;
    }
    use faer::prelude::*;
    let inv = gl.llt(Side::Lower).unwrap().solve(Mat::<f64>::identity(n, n));
    let a = g * &inv;
    let i_a = Mat::<f64>::identity(n, n) - &a;
    let resid = y * i_a.transpose();
    let tr: f64 = (0..n).map(|i| i_a[(i, i)]).sum();
    resid.squared_norm_l2() / (tr * tr)
}

/// The chosen λ is a minimum of the directly computed GCV (checked at
/// ±1 % around it), and the dual solution equals the Cholesky solve at
/// that λ (rounding: 1e-9 relative).
#[test]
fn gcv_lambda_minimises_the_direct_gcv() {
    for (q, n, seed) in [(30, 60, 1), (50, 120, 2)] {
        let (phi, y) = problem(q, n, seed);
        let g = phi.transpose() * &phi;
        let sol = solve_dual(g.as_ref(), y.as_ref(), &Regularisation::TIKHONOV_GCV).unwrap();
        let lambda = sol.report.lambda.unwrap();
        let at = gcv_direct(&g, &y, lambda);
        assert!(
            at <= gcv_direct(&g, &y, lambda * 1.01) && at <= gcv_direct(&g, &y, lambda / 1.01),
            "q={q}: λ = {lambda} is not a local minimum"
        );
        // The curve's values are the same function.
        let (l0, g0) = sol.report.gcv_curve[40];
        let rel = (g0 - gcv_direct(&g, &y, l0)).abs() / g0;
        assert!(rel < 1e-8, "spectral and direct GCV differ by {rel}");
        let fixed = solve_dual(g.as_ref(), y.as_ref(), &Regularisation::tikhonov(lambda)).unwrap();
        let d = (&sol.coefficients - &fixed.coefficients).norm_l2() / fixed.coefficients.norm_l2();
        assert!(d < 1e-9, "eigen route vs Cholesky at the same λ: {d}");
    }
}

/// Dual and primal forms give the same predictor α·G = Θ·Φ and choose the
/// same λ / rank (they are the same spectrum seen from two sides).
#[test]
fn dual_and_primal_agree() {
    let (phi, y) = problem(20, 70, 3);
    let g = phi.transpose() * &phi;
    for reg in [
        Regularisation::NONE,
        Regularisation::tikhonov(0.5),
        Regularisation::TIKHONOV_GCV,
        Regularisation::tsvd(12),
        Regularisation::TSVD_GCV,
    ] {
        let d = solve_dual(g.as_ref(), y.as_ref(), &reg).unwrap();
        let p = solve_primal(phi.as_ref(), y.as_ref(), &reg).unwrap();
        let fit_d = &d.coefficients * &g;
        let fit_p = &p.coefficients * &phi;
        let diff = (&fit_d - &fit_p).norm_l2() / fit_p.norm_l2();
        assert!(diff < 1e-9, "{reg}: fits differ by {diff}");
        if let (Some(a), Some(b)) = (d.report.lambda, p.report.lambda) {
            // The minimiser of a smooth minimum is fixed only to about
            // √(rounding of GCV) relative: the two routes round differently.
            assert!((a - b).abs() < 1e-5 * b, "{reg}: λ {a} vs {b}");
        }
        assert_eq!(d.report.rank, p.report.rank, "{reg}");
    }
}

#[test]
fn tsvd_gcv_picks_the_signal_rank() {
    // Targets that live on 5 directions of a well-separated spectrum plus
    // small noise: GCV(k) must find k = 5. (GCV(k) = resid/(Ñ−k)² can be
    // fooled at k → Ñ, where one direction's noise energy can be tiny; with
    // Ñ = 200 that needs a χ²₁ draw below ~1/200.)
    let n = 200;
    let mut rng = stream(4, 1);
    let q = white_noise(&mut rng, n, n);
    let qr = q.qr();
    let basis = qr.compute_thin_Q();
    let vals: Vec<f64> = (0..n).map(|i| if i < 5 { 100.0 } else { 1e-3 }).collect();
    let g = Mat::from_fn(n, n, |i, j| (0..n).map(|k| basis[(i, k)] * vals[k] * basis[(j, k)]).sum());
    let coef = white_noise(&mut rng, 1, 5);
    let noise = white_noise(&mut rng, 1, n);
    let y = Mat::from_fn(1, n, |_, j| (0..5).map(|k| coef[(0, k)] * basis[(j, k)]).sum::<f64>() * 10.0 + 1e-3 * noise[(0, j)]);
    let sol = solve_dual(g.as_ref(), y.as_ref(), &Regularisation::TSVD_GCV).unwrap();
    assert_eq!(sol.report.rank, Some(5), "{:?}", &sol.report.gcv_curve[..8]);
}

#[test]
fn regularisation_strings() {
    assert_eq!("none".parse::<Regularisation>().unwrap(), Regularisation::NONE);
    assert_eq!("tikhonov:0.5".parse::<Regularisation>().unwrap(), Regularisation::tikhonov(0.5));
    assert_eq!("tikhonov:gcv".parse::<Regularisation>().unwrap(), Regularisation::TIKHONOV_GCV);
    assert_eq!("tsvd:7".parse::<Regularisation>().unwrap(), Regularisation::tsvd(7));
    assert_eq!("tsvd:gcv".parse::<Regularisation>().unwrap(), Regularisation::TSVD_GCV);
    for (text, reg) in [("tikhonov:lcurve", Regularisation::TIKHONOV_LCURVE), ("tsvd:lcurve", Regularisation::TSVD_LCURVE)] {
        assert_eq!(text.parse::<Regularisation>().unwrap(), reg);
        assert_eq!(reg.to_string(), text);
    }
    for bad in ["ridge", "tikhonov", "tikhonov:-1", "tikhonov:nan", "tsvd:0", "tsvd:1.5", "none:1", "", "lcurve", "none:lcurve"] {
        let err = bad.parse::<Regularisation>().unwrap_err().to_string();
        assert!(err.contains("`regularisation`"), "{bad}: {err}");
    }
}

/// The tridiagonal GCV route (no eigenvectors) against the eigendecomposition
/// route: the GCV function is the same (1e-9 relative against the direct
/// definition wherever that one is accurate: λ ≥ 1e-6·λ_max, since the direct
/// Cholesky of G + λI loses cond(G + λI)·ε below); both routes search the
/// same grid (Λ_max from Sturm bisection equals the eigenvalue to rounding),
/// so the chosen λ and α agree to 1e-8 relative (issue #7's bound).
#[test]
fn tridiagonal_gcv_matches_the_eigen_route() {
    use lpvsid::solve::tikhonov_gcv_tridiagonal;
    for (q, n, seed) in [(30, 60, 1), (50, 120, 2), (200, 90, 3)] {
        let (phi, y) = problem(q, n, seed);
        let g = phi.transpose() * &phi;
        let eig = solve_dual_eigen(g.as_ref(), y.as_ref(), &Regularisation::TIKHONOV_GCV).unwrap();
        let tri = tikhonov_gcv_tridiagonal(g.as_ref(), y.as_ref()).unwrap();
        let lmax = tri.report.gcv_curve.last().unwrap().0 / 10.0;
        for &(l, v) in tri.report.gcv_curve.iter().step_by(10).filter(|(l, _)| *l >= 1e-6 * lmax) {
            let direct = gcv_direct(&g, &y, l);
            assert!((v - direct).abs() <= 1e-9 * direct, "q={q}: GCV({l}) {v} vs direct {direct}");
        }
        let (a, b) = (eig.report.lambda.unwrap(), tri.report.lambda.unwrap());
        let da = (&eig.coefficients - &tri.coefficients).norm_l2() / eig.coefficients.norm_l2();
        eprintln!("q={q} n={n}: λ eigen {a:e}, tridiagonal {b:e} (rel {:e}), α rel {da:e}", (a - b).abs() / a);
        // With q > Ñ the kernel is full rank and GCV is flat as λ → 0: λ is
        // then not determined (we see 8 % apart at ~5e-10) while α is (1e-12).
        if q < n {
            assert!((a - b).abs() <= 1e-8 * a, "λ {a} vs {b}");
        }
        assert!(da <= 1e-8, "α differs by {da}");
    }
}

/// The primal Gram route's tridiagonal GCV (no eigenvectors) against the
/// Gram eigendecomposition route and the direct GCV of the dual kernel
/// ΦᵀΦ: the same function (Q is orthogonal; the Gram's and the kernel's
/// nonzero spectra coincide), so GCV to 1e-9 of itself on the grid (f64
/// rounding of the O(q) sums, where λ is above 1e-6 of Λ_max) and Θ to 1e-8
/// relative. λ itself is compared through the function it minimises: GCV is
/// flat to second order at its minimum, so the two λ (measured 1e-7 to 1e-6
/// apart, with Θ 5e-11 to 6e-10 apart) must give the same direct GCV to
/// 1e-10 of its value. With q < Ñ (the primal route's use) and q > Ñ.
#[test]
fn primal_gram_tridiagonal_gcv_matches_the_eigen_route() {
    use lpvsid::solve::{solve_gram_eigen, tikhonov_gcv_gram_tridiagonal};
    for (q, n, seed) in [(30, 400, 4), (80, 300, 5), (120, 90, 6)] {
        let (phi, y) = problem(q, n, seed);
        let g = &phi * phi.transpose();
        let c = &y * phi.transpose();
        let energy = y.squared_norm_l2();
        let eig = solve_gram_eigen(g.as_ref(), c.as_ref(), energy, n, &Regularisation::TIKHONOV_GCV).unwrap();
        let tri = tikhonov_gcv_gram_tridiagonal(g.as_ref(), c.as_ref(), energy, n).unwrap();
        let kernel = phi.transpose() * &phi;
        let lmax = tri.report.gcv_curve.last().unwrap().0 / 10.0;
        // With q > Ñ the Gram has q − Ñ null directions, which the reduction
        // holds at rounding level (~1e-13·Λ_max), not at zero: each adds
        // λ/(ε + λ) ≈ 1 − ε/λ to the trace, so GCV is compared only where
        // λ ≥ 1e-3·Λ_max makes that error < 1e-9.
        let floor = if q < n { 1e-6 } else { 1e-3 };
        for &(l, v) in tri.report.gcv_curve.iter().step_by(10).filter(|(l, _)| *l >= floor * lmax) {
            let direct = gcv_direct(&kernel, &y, l);
            assert!((v - direct).abs() <= 1e-9 * direct, "q={q}: GCV({l}) {v} vs direct {direct}");
        }
        let (a, b) = (eig.report.lambda.unwrap(), tri.report.lambda.unwrap());
        let dt = (&eig.coefficients - &tri.coefficients).norm_l2() / eig.coefficients.norm_l2();
        eprintln!("q={q} n={n}: λ eigen {a:e}, tridiagonal {b:e}, Θ rel {dt:e}");
        if q < n {
            let (ga, gb) = (gcv_direct(&kernel, &y, a), gcv_direct(&kernel, &y, b));
            assert!((ga - gb).abs() <= 1e-10 * ga, "GCV at λ {a}: {ga}, at λ {b}: {gb}");
        }
        assert!(dt <= 1e-8, "Θ differs by {dt}");
    }
}

/// `grid_edge` on reports by hand: λ within the grid's last step of either
/// end, TSVD at the fewest directions it searched, nothing for an
/// interior choice or a fixed level (no curve).
#[test]
fn grid_edges_are_the_ends_of_the_searched_grid() {
    use lpvsid::solve::{GridEdge, SolveReport};
    let curve: Vec<(f64, f64)> = (0..5).map(|i| (10f64.powi(i), 1.0)).collect();
    let report = |lambda: Option<f64>, rank: Option<usize>, curve: Vec<(f64, f64)>| SolveReport {
        regularisation: "tikhonov:gcv".into(),
        lambda,
        rank,
        gcv_curve: curve,
        selected_rows: None,
        low_rank: None,
        zeros: None,
    };
    assert_eq!(report(Some(2e3), None, curve.clone()).grid_edge(), Some(GridEdge::Largest));
    assert_eq!(report(Some(5.0), None, curve.clone()).grid_edge(), Some(GridEdge::Smallest));
    assert_eq!(report(Some(100.0), None, curve.clone()).grid_edge(), None);
    assert_eq!(report(Some(1e4), None, vec![]).grid_edge(), None, "a fixed λ has no grid");
    let ranks: Vec<(f64, f64)> = (1..=6).map(|k| (k as f64, 1.0)).collect();
    assert_eq!(report(None, Some(1), ranks.clone()).grid_edge(), Some(GridEdge::Largest));
    assert_eq!(report(None, Some(6), ranks).grid_edge(), None, "keeping every direction is no regularisation, not an edge");
}

/// The L-curve rule on a regression with a decaying spectrum (rows of Φ
/// scaled over six decades, so the curve has a corner): the dense dual
/// kernel, the primal Gram and the low-rank factor give the same λ and the
/// same TSVD rank. Their spectra agree to rounding and the rule drops the
/// same sub-tolerance directions; the corner's curvature is flat to second
/// order, so λ (golden section on κ) is determined to ~√ε relative, and
/// 1e-6 leaves margin. The recorded curvature is also checked against an
/// independent one: central differences (h = 1e-3 in ln λ, error O(h²) ≈
/// 1e-6 of the curvature's scale) of ½ ln ‖Y − ΘΦ‖² and ½ ln ‖Θ‖² from
/// fixed-λ Cholesky solves, on the grid points above 1e-6·Λ_max (below, the
/// Cholesky of ΦΦᵀ + λI loses cond·ε); 1e-3 of max |κ| bounds both errors.
#[test]
fn the_lcurve_corner_is_the_same_on_every_route() {
    use lpvsid::solve::{solve_dual_low_rank, solve_gram_eigen};
    let (q, n) = (40, 300);
    let (mut phi, _) = problem(q, n, 12);
    for i in 0..q {
        let s = 10f64.powf(-6.0 * i as f64 / q as f64);
        for k in 0..n {
            phi[(i, k)] *= s;
        }
    }
    let mut rng = stream(13, 9);
    let theta = white_noise(&mut rng, 2, q);
    let y = &theta * &phi + faer::Scale(1e-3) * white_noise(&mut rng, 2, n);
    let (g_dual, g_primal, c) = (phi.transpose() * &phi, &phi * phi.transpose(), &y * phi.transpose());
    let low = phi.transpose().to_owned();
    for reg in [Regularisation::TIKHONOV_LCURVE, Regularisation::TSVD_LCURVE] {
        let dense = solve_dual_eigen(g_dual.as_ref(), y.as_ref(), &reg).unwrap().report;
        let primal = solve_gram_eigen(g_primal.as_ref(), c.as_ref(), y.squared_norm_l2(), n, &reg).unwrap().report;
        let low_rank = solve_dual_low_rank(low.as_ref(), y.as_ref(), &reg).unwrap().report;
        if reg.penalty == lpvsid::solve::Penalty::Tsvd {
            let k = dense.rank.unwrap();
            assert!(k > 1 && k < q, "an interior corner: rank {k}");
            assert_eq!((primal.rank, low_rank.rank), (Some(k), Some(k)));
            continue;
        }
        let l = dense.lambda.unwrap();
        for other in [primal.lambda.unwrap(), low_rank.lambda.unwrap()] {
            assert!((other - l).abs() <= 1e-6 * l, "λ {l:e} (dense) vs {other:e}");
        }
        assert!(dense.grid_edge().is_none(), "an interior corner: λ = {l:e}");
        let norms = |lambda: f64| {
            let s = solve_primal(phi.as_ref(), y.as_ref(), &Regularisation::tikhonov(lambda)).unwrap();
            let r = &y - &s.coefficients * &phi;
            (0.5 * r.squared_norm_l2().ln(), 0.5 * s.coefficients.squared_norm_l2().ln())
        };
        let lmax = primal.gcv_curve.last().unwrap().0 / 10.0;
        let scale = primal.gcv_curve.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        let h: f64 = 1e-3;
        for &(lambda, kappa) in primal.gcv_curve.iter().filter(|p| p.0 >= 1e-6 * lmax) {
            let (m, z, p) = (norms(lambda * (-h).exp()), norms(lambda), norms(lambda * h.exp()));
            let (x1, y1) = ((p.0 - m.0) / (2.0 * h), (p.1 - m.1) / (2.0 * h));
            let (x2, y2) = ((p.0 - 2.0 * z.0 + m.0) / (h * h), (p.1 - 2.0 * z.1 + m.1) / (h * h));
            let fd = (x1 * y2 - x2 * y1) / (x1 * x1 + y1 * y1).powf(1.5);
            assert!((fd - kappa).abs() <= 1e-3 * scale, "κ({lambda:e}) {kappa} vs differences {fd} (scale {scale})");
        }
    }
}

/// Basis-pursuit denoising against its optimality (KKT) conditions, an
/// independent check of the coordinate descent: at the solution θ of
/// ½θᵀGθ − cᵀθ + λ‖θ‖₁ the gradient g = c − Gθ is λ·sign θ_j where θ_j ≠ 0
/// and at most λ in size where θ_j = 0. A well-conditioned random problem
/// (white regressors, q = 30 < Ñ = 400) converges to the sweep tolerance
/// (1e-6 of the largest step), so 1e-5·λ_max bounds the residual. The
/// sparsity is reported, λ ≥ λ_max gives Θ = 0, and bpdn:cv picks a λ on
/// its path.
#[test]
fn bpdn_meets_its_optimality_conditions() {
    use lpvsid::solve::{bpdn_gram, bpdn_gram_cv};
    let (phi, y) = problem(30, 400, 21);
    let (g, c) = (&phi * phi.transpose(), &y * phi.transpose());
    let lmax = c.col_iter().flat_map(|col| col.iter().copied()).fold(0.0f64, |m, v| m.max(v.abs()));
    for lambda in [0.3 * lmax, 0.05 * lmax, 1e-3 * lmax] {
        let (theta, report) = bpdn_gram(g.as_ref(), c.as_ref(), lambda).unwrap();
        let grad = &c - &theta * &g;
        for i in 0..2 {
            for j in 0..30 {
                let (t, gr) = (theta[(i, j)], grad[(i, j)]);
                let residual = if t != 0.0 { (gr - lambda * t.signum()).abs() } else { (gr.abs() - lambda).max(0.0) };
                assert!(residual <= 1e-5 * lmax, "λ = {lambda:e}: θ[{i},{j}] = {t:e}, gradient {gr:e}");
            }
        }
        let zero = theta.col_iter().flat_map(|col| col.iter().copied()).filter(|v| *v == 0.0).count();
        assert_eq!(report.zeros, Some((zero, 60)));
        assert_eq!(report.lambda, Some(lambda));
    }
    let (theta, _) = bpdn_gram(g.as_ref(), c.as_ref(), lmax).unwrap();
    assert_eq!(theta.norm_max(), 0.0, "λ_max gives Θ = 0");
    let split = 300;
    let (pf, ph) = (phi.subcols(0, split), phi.subcols(split, 100));
    let (yf, yh) = (y.subcols(0, split), y.subcols(split, 100));
    let (_, report) = bpdn_gram_cv(
        (pf * pf.transpose()).as_ref(),
        (yf * pf.transpose()).as_ref(),
        (ph * ph.transpose()).as_ref(),
        (yh * ph.transpose()).as_ref(),
        yh.squared_norm_l2(),
    )
    .unwrap();
    let chosen = report.lambda.unwrap();
    let best = report.gcv_curve.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(chosen, best.0, "cv picks its path's least held-out error");
    assert_eq!(report.regularisation, "bpdn:cv");
}
