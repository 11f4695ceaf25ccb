//! The primal regressor without its exactly dependent rows (`Reduction`):
//! on §4.8.1's scheduling, whose sines and cosines at neighbouring times
//! make the scheduling products dependent, the reduced regressor holds all
//! of the full one's energy, its Gram is the full Gram in the new basis,
//! the basis is orthonormal, and the regularised coefficients it gives are
//! the full regression's. On scheduling without such dependencies nothing
//! is reduced.
//!
//! Tolerances: the Grams are sums of ~300 products of O(1) entries, so
//! they agree to f64 rounding of the sum (1e-12 relative to the largest
//! entry); the solves choose λ by the same golden-section search on the
//! same GCV function up to rounding, which stops at 1e-5 relative in log λ
//! (a rounding-level difference in one comparison moves its path within
//! that), so λ agrees to 1e-6 relative and the coefficients, smooth in λ,
//! to 1e-5 relative.

use faer::Mat;
use lpvsid::cases::Verdult;
use lpvsid::kernel::{primal_gram_cpu, FeedThrough, KernelData, PrimalLayout, PrimalSpec, Reduction};
use lpvsid::solve::{solve_gram_eigen, Regularisation};

fn specs() -> Vec<PrimalSpec> {
    let mut out = Vec::new();
    for window in [2, 3] {
        for (const_u, const_y, c_factor) in [(true, true, false), (false, false, false), (false, true, true)] {
            for feedthrough in [FeedThrough::None, FeedThrough::Constant, FeedThrough::Varying] {
                out.push(PrimalSpec { window, const_u, const_y, c_factor, feedthrough, targets: true });
            }
        }
    }
    out
}

fn max_abs(m: &Mat<f64>) -> f64 {
    (0..m.ncols()).flat_map(|j| (0..m.nrows()).map(move |i| (i, j))).map(|(i, j)| m[(i, j)].abs()).fold(0.0, f64::max)
}

#[test]
fn dependent_scheduling_products_are_dropped_without_loss() {
    let exp = Verdult::builtin().generate(300, Some(40.0), 3).unwrap();
    let kd = KernelData::new(&exp.train);
    let (mut reduced, mut solved) = (0, 0);
    for spec in specs() {
        let layout = PrimalLayout::new(&kd, &spec, usize::MAX).unwrap();
        let cols = 0..300 - layout.span;
        let Some(red) = Reduction::find(&kd, &layout).unwrap() else { continue };
        reduced += 1;
        let (q, qr, l) = (layout.regressors, red.regressors(), layout.targets);
        assert!(qr < q, "{spec:?}: {qr} of {q}");
        // T orthonormal: Tᵀ = expand(I) has orthonormal rows.
        let tt = red.expand(Mat::<f64>::identity(qr, qr).as_ref());
        let gram = &tt * tt.transpose();
        let off = max_abs(&(&gram - Mat::<f64>::identity(qr, qr)));
        assert!(off < 1e-12, "{spec:?}: TᵀT − I = {off:e}");
        // The reduced Gram is Tᵀ G T, and T loses none of G's energy: the
        // trace of a PSD Gram outside range(T) is tr G − tr TᵀGT ≥ 0.
        let full = primal_gram_cpu(&kd, &layout, cols.clone()).unwrap();
        let direct = red.gram_cpu(&kd, &layout, cols.clone()).unwrap();
        let projected = red.project(full.as_ref());
        let scale = max_abs(&full);
        let diff = max_abs(&(&direct - &projected));
        assert!(diff < 1e-12 * scale, "{spec:?}: reduced Gram vs TᵀGT {diff:e} of {scale:e}");
        let trace = |g: &Mat<f64>, n: usize| (0..n).map(|i| g[(i, i)]).sum::<f64>();
        let lost = trace(&full, q) - trace(&direct, qr);
        assert!(lost.abs() < 1e-12 * trace(&full, q), "{spec:?}: energy outside the reduced rows {lost:e}");
        // The targets' block is untouched.
        for a in 0..l {
            for b in 0..l {
                assert!((direct[(qr + a, qr + b)] - full[(q + a, q + b)]).abs() <= 1e-12 * scale);
            }
        }
        // Tikhonov at a fixed λ on both: the same coefficients (f64 rounding
        // of a solve whose condition number is below 1e8 at this λ).
        let ye: f64 = (0..l).map(|c| full[(q + c, q + c)]).sum();
        let solve = |g: &Mat<f64>, n: usize, reg: &Regularisation| {
            solve_gram_eigen(g.as_ref().submatrix(0, 0, n, n), g.as_ref().submatrix(n, 0, l, n), ye, cols.len(), reg).unwrap()
        };
        let fixed = Regularisation::tikhonov(1e-6 * trace(&full, q));
        let (whole, small) = (solve(&full, q, &fixed), solve(&direct, qr, &fixed));
        let diff = max_abs(&(&red.expand(small.coefficients.as_ref()) - &whole.coefficients));
        let size = max_abs(&whole.coefficients);
        assert!(diff <= 1e-8 * size, "{spec:?}: Θ at fixed λ differs by {diff:e} of {size:e}");
        // Tikhonov + GCV where the regression is over-determined (q_r < Ñ;
        // with more rows than columns both interpolate and GCV's minimum
        // sits where rounding-level eigenvalues decide): the same λ and the
        // same coefficients.
        if qr < cols.len() {
            let reg = Regularisation::TIKHONOV_GCV;
            let (whole, small) = (solve(&full, q, &reg), solve(&direct, qr, &reg));
            let (lw, ls) = (whole.report.lambda.unwrap(), small.report.lambda.unwrap());
            assert!((lw - ls).abs() <= 1e-6 * lw, "{spec:?}: λ {lw} vs {ls}");
            let diff = max_abs(&(&red.expand(small.coefficients.as_ref()) - &whole.coefficients));
            let size = max_abs(&whole.coefficients);
            assert!(diff <= 1e-5 * size, "{spec:?}: Θ differs by {diff:e} of {size:e}");
            solved += 1;
        }
    }
    // Every structure with products of two or more times has dependencies here.
    assert!(reduced >= 12, "only {reduced} of {} structures reduced", specs().len());
    assert!(solved >= 9, "GCV compared on {solved} structures only");
}

#[test]
fn the_thesis_regressor_keeps_242_of_422_rows() {
    // §4.8.1 at p = 3 (every matrix varying, constant D): the full Gram's
    // numerical rank, counted from its eigenvalues, is the reduced row count.
    let exp = Verdult::builtin().generate(1000, Some(40.0), 1).unwrap();
    let kd = KernelData::new(&exp.train);
    let spec = PrimalSpec { window: 3, const_u: false, const_y: false, c_factor: false, feedthrough: FeedThrough::Constant, targets: true };
    let layout = PrimalLayout::new(&kd, &spec, usize::MAX).unwrap();
    let red = Reduction::find(&kd, &layout).unwrap().expect("dependent products");
    let q = layout.regressors;
    let full = primal_gram_cpu(&kd, &layout, 0..1000 - layout.span).unwrap();
    let vals = full.as_ref().submatrix(0, 0, q, q).self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
    let top = vals.iter().copied().fold(0.0, f64::max);
    let rank = vals.iter().filter(|&&v| v > 1e-9 * top).count();
    assert_eq!((q, red.regressors()), (422, rank));
}

#[test]
fn independent_scheduling_is_left_whole() {
    let exp = Verdult::builtin().generate(400, Some(40.0), 4).unwrap();
    // i.i.d. scheduling entries: no product is a combination of others.
    let mut state = 12345u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mu = Mat::from_fn(4, 400, |i, _| if i == 0 { 1.0 } else { next() });
    let data = exp.train.with_scheduling(mu).unwrap();
    let kd = KernelData::new(&data);
    for spec in specs() {
        let layout = PrimalLayout::new(&kd, &spec, usize::MAX).unwrap();
        assert!(Reduction::find(&kd, &layout).unwrap().is_none(), "{spec:?} reduced");
    }
}

/// The whole primal route with its dependent rows dropped (the regression's
/// Gram and Z0 both) against the dense kernel route, which never forms a
/// regressor, on §4.8.1 data at a fixed λ: the same Γ·K·Z0 to 1e-9
/// relative (both solve the same regularised regression; the kernel's
/// conditioning squares Φ's, ~κ²ε), for PBSIDopt and PBSID, with a
/// constant and a varying C.
#[test]
fn the_reduced_primal_route_gives_the_kernel_routes_projection() {
    use lpvsid::identify::{fit, Form, LowRank, LpvParams, Method, Order};
    let exp = Verdult::builtin().generate(1200, Some(40.0), 7).unwrap();
    for (method, p) in [(Method::LpvPbsidOpt, 3), (Method::LpvPbsid, 2)] {
        for structure in ["default", "B=pv,C=pv,D=pv,K=pv"] {
            let mut base = LpvParams::opt(p, p).order(Order::Fixed(4)).regularisation(Regularisation::tikhonov(5.0));
            base.variant = method.variant();
            if structure != "default" {
                base = base.structure(lpvsid::Structure::parse(structure, lpvsid::Structure::CHAPTER4).unwrap());
            }
            let primal = fit(&exp.train, &base.clone().form(Form::Primal)).unwrap();
            assert_eq!(primal.route(), Some("primal"));
            let dense = fit(&exp.train, &base.form(Form::Kernel).low_rank(LowRank::Off)).unwrap();
            let d = (dense.gamma_k_z0() - primal.gamma_k_z0()).norm_l2() / dense.gamma_k_z0().norm_l2();
            assert!(d < 1e-9, "{method} {structure}: Γ·K·Z0 differs by {d:e}");
        }
    }
}

/// A long record's Grams are summed in groups of blocks, each on one
/// worker, the partials added in order (`gram_groups` > 1): the full and
/// the reduced Gram against Φ Φᵀ of the whole regressor, filled at once and
/// multiplied by one GEMM. Both sum the same 20 000 products per entry in
/// another order: their difference is a few ε·√N of the entries' size
/// (~1e-14 relative), checked to 1e-12 of the Gram's largest entry, far
/// below a block summed twice or left out (≥ 1/20 of it).
#[test]
fn a_long_records_grams_summed_in_groups_are_the_whole_product() {
    use lpvsid::kernel::gram_groups;
    let n = 20_000;
    let exp = Verdult::builtin().generate(n, Some(40.0), 6).unwrap();
    let kd = KernelData::new(&exp.train);
    let spec = PrimalSpec { window: 3, const_u: false, const_y: false, c_factor: false, feedthrough: FeedThrough::Constant, targets: true };
    let layout = PrimalLayout::new(&kd, &spec, usize::MAX).unwrap();
    let cols = 0..n - layout.span;
    let red = Reduction::find(&kd, &layout).unwrap().expect("§4.8.1's products are dependent");
    assert!(gram_groups(red.rows(), cols.len()) > 1, "the reduced Gram is summed in groups");
    assert!(gram_groups(layout.rows(), cols.len()) > 1, "the full Gram is summed in groups");
    let mut phi_r = Mat::<f64>::zeros(red.rows(), cols.len());
    red.block_into(&kd, &layout, cols.start, phi_r.as_mut());
    let whole_r = &phi_r * phi_r.transpose();
    let grouped_r = red.gram_cpu(&kd, &layout, cols.clone()).unwrap();
    let d = max_abs(&(&grouped_r - &whole_r));
    assert!(d < 1e-12 * max_abs(&whole_r), "reduced Gram: {d:e} of {:e}", max_abs(&whole_r));
    // The full regressor from the reduced one: Φ = T Φ_r (targets kept).
    let grouped = primal_gram_cpu(&kd, &layout, cols.clone()).unwrap();
    let projected = red.project(grouped.as_ref());
    let d = max_abs(&(&projected - &whole_r));
    assert!(d < 1e-11 * max_abs(&whole_r), "full Gram projected: {d:e} of {:e}", max_abs(&whole_r));
}
