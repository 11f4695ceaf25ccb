//! The thesis's chapter-4 examples: Verdult's benchmark (§4.8.1, Table 4.3)
//! and the bilinear system (§4.8.3, Fig. 4.4), LPV-PBSIDopt on the route
//! the planner takes (the primal form for these windows, a kernel route for
//! the bilinear system's p = 14).

use lpvsid::cases::{Bilinear, Experiment, Verdult};
use lpvsid::identify::LpvParams;
use lpvsid::identify::{identify, Order};
use lpvsid::score::vaf;
use lpvsid::solve::Regularisation;

fn validation_vaf(exp: &Experiment, opts: &LpvParams) -> Vec<f64> {
    let id = identify(&exp.train, opts).unwrap();
    match id.model.simulate(&exp.validation, None) {
        Ok(y_hat) => vaf(exp.validation.y(), y_hat.as_ref()).unwrap(),
        // A diverging simulation is a VAF of 0, as the thesis's max(·, 0) would give.
        Err(_) => vec![0.0; exp.validation.outputs()],
    }
}

fn verdult_opts(p: usize, reg: Regularisation) -> LpvParams {
    LpvParams::opt(p, p).order(Order::Fixed(4)).regularisation(reg)
}

/// Table 4.3, N = 1000, SNR = ∞, p = 3: the thesis reports 100.0 on every
/// output; the acceptance bound is 99.9 (we measure ≥ 99.9995: an exact
/// predictor exists in noise-free data, the residual is the p = 3 bias).
#[test]
fn verdult_noise_free_vaf() {
    let exp = Verdult::builtin().generate(1000, None, 1).unwrap();
    let v = validation_vaf(&exp, &verdult_opts(3, Regularisation::NONE));
    eprintln!("Verdult N=1000 noise-free p=3: VAF {v:?}");
    assert!(v.iter().all(|&x| x >= 99.9), "{v:?}");
}

/// Table 4.3, N = 1000, SNR = 40 dB, p = 3, Tikhonov + GCV: the thesis's
/// means are 98.4 / 98.4 / 98.5 over 100 runs; the acceptance bound is the
/// thesis minus 1 point over 20 seeded runs. We measure a mean of ≈ 99.98
/// (far better than the thesis, as an independent reproduction found too);
/// the bound is the thesis's, not ours.
#[test]
fn verdult_40db_tikhonov_gcv_mean_vaf() {
    let case = Verdult::builtin();
    let thesis = [98.4, 98.4, 98.5];
    let runs = 20;
    let mut mean = [0.0; 3];
    for seed in 0..runs {
        let exp = case.generate(1000, Some(40.0), 1000 + seed).unwrap();
        let v = validation_vaf(&exp, &verdult_opts(3, Regularisation::TIKHONOV_GCV));
        for i in 0..3 {
            mean[i] += v[i] / runs as f64;
        }
    }
    eprintln!("Verdult N=1000 40 dB p=3 Tikhonov+GCV, mean VAF over {runs} runs: {mean:?} (thesis {thesis:?})");
    for i in 0..3 {
        assert!(mean[i] >= thesis[i] - 1.0, "output {}: mean VAF {} < {} − 1", i + 1, mean[i], thesis[i]);
    }
}

/// What regularisation is for: at p = 5 the regressor has
/// q = (r+l)·Σ 4^j = 6820 rows for Ñ = 991 columns, the unregularised
/// minimum-norm solution interpolates the noise, and Tikhonov + GCV does
/// better (Table 4.3: 17–21 % against 95 %). With our reading of the noise
/// the gap is far smaller: over these 20 runs GCV wins 16–17 runs per output
/// and the medians are ≈ 99.9 % against 99.8 %, while the means are
/// equal within 0.1 point because GCV over-smooths in a few runs. So the
/// test states what holds: on the same data, GCV is better in most runs and
/// in the median, on every output.
#[test]
fn regularisation_beats_minimum_norm_at_p5() {
    let case = Verdult::builtin();
    let runs = 20;
    let (mut none, mut gcv) = (vec![Vec::new(); 3], vec![Vec::new(); 3]);
    for seed in 0..runs {
        let exp = case.generate(1000, Some(40.0), 2000 + seed).unwrap();
        let a = validation_vaf(&exp, &verdult_opts(5, Regularisation::NONE));
        let b = validation_vaf(&exp, &verdult_opts(5, Regularisation::TIKHONOV_GCV));
        for i in 0..3 {
            none[i].push(a[i]);
            gcv[i].push(b[i]);
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(|a, b| a.total_cmp(b));
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    };
    for i in 0..3 {
        let wins = (0..runs as usize).filter(|&k| gcv[i][k] > none[i][k]).count();
        assert!(wins > runs as usize / 2, "output {}: GCV better in only {wins} of {runs} runs", i + 1);
        let (mn, mg) = (median(&none[i]), median(&gcv[i]));
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        eprintln!(
            "output {}: GCV better in {wins}/{runs} runs; median {mg:.3} vs {mn:.3} unregularised; mean {:.3} vs {:.3}",
            i + 1,
            mean(&gcv[i]),
            mean(&none[i])
        );
        assert!(mg > mn, "output {}: median VAF with GCV {mg} ≤ unregularised {mn}", i + 1);
    }
}

/// Fig. 4.4 (middle right: noise-free, N = 1000): the VAF rises from very
/// small p (bias of the truncated predictor) and degrades for large p
/// (minimum-norm solutions once q = 2·Σ 2^j ≫ N). Means over 5 runs; we
/// measure ≈ 87 % at p = 2, 100 % at p = 5, 95 % at p = 14. The margins
/// (5 and 1 points) are far outside the run-to-run spread of the means.
/// f = 2: the order n = 2 needs f·l ≥ 2.
#[test]
fn bilinear_vaf_against_past_window_has_fig_4_4_shape() {
    let case = Bilinear::builtin();
    let mean_vaf = |p: usize| -> f64 {
        (0..5)
            .map(|s| {
                let exp = case.generate(1000, None, 300 + s).unwrap();
                let o = LpvParams::opt(p, 2).order(Order::Fixed(2)).bilinear(true);
                validation_vaf(&exp, &o)[0]
            })
            .sum::<f64>()
            / 5.0
    };
    let (small, mid, large) = (mean_vaf(2), mean_vaf(5), mean_vaf(14));
    eprintln!("bilinear noise-free N=1000, mean VAF over 5 runs: p=2 {small:.2}, p=5 {mid:.2}, p=14 {large:.2}");
    assert!(mid > 99.0, "p = 5: {mid}");
    assert!(small < mid - 5.0, "p = 2 ({small}) should be biased below p = 5 ({mid})");
    assert!(large < mid - 1.0, "p = 14 ({large}) should have degraded from p = 5 ({mid})");
}

/// The L-curve rule on §4.8.1 (N = 1000, 40 dB, p = 3): the primal, dense
/// kernel and low-rank routes choose the same λ (to 1e-6: the curvature's
/// maximum is flat to second order, so λ is set to ~√ε by the golden
/// section, and the three spectra differ by rounding) and the same TSVD
/// rank, and the model validates within 0.1 points of GCV's on every
/// output (the bound asked for; measured at most 0.008 points at seed 3).
#[test]
fn verdult_lcurve_agrees_across_routes_and_with_gcv() {
    use lpvsid::identify::{Form, LowRank};
    use lpvsid::score::vaf;
    let exp = Verdult::builtin().generate(1000, Some(40.0), 3).unwrap();
    let routes = [(Form::Primal, LowRank::Off), (Form::Kernel, LowRank::Off), (Form::Kernel, LowRank::Always)];
    for (rule, gcv) in
        [(Regularisation::TIKHONOV_LCURVE, Regularisation::TIKHONOV_GCV), (Regularisation::TSVD_LCURVE, Regularisation::TSVD_GCV)]
    {
        let reference = validation_vaf(&exp, &verdult_opts(3, gcv));
        let mut levels = Vec::new();
        for (form, low_rank) in routes {
            let mut o = verdult_opts(3, rule);
            o.form = form;
            o.low_rank = low_rank;
            let id = identify(&exp.train, &o).unwrap();
            assert_eq!(id.projection.plan().chosen.route.name().contains("low-rank"), low_rank == LowRank::Always, "{form:?} {low_rank:?}");
            let report = &id.projection.reports()[0];
            levels.push(report.lambda.or(report.rank.map(|k| k as f64)).unwrap());
            let v = vaf(exp.validation.y(), id.model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
            for (a, b) in v.iter().zip(&reference) {
                assert!((a - b).abs() < 0.1, "{rule} on {form:?}/{low_rank:?}: {v:?} against {gcv}'s {reference:?}");
            }
        }
        for l in &levels[1..] {
            assert!((l - levels[0]).abs() <= 1e-6 * levels[0], "{rule}: {levels:?}");
        }
    }
}

/// `--past auto` (the held-out quarter's simulation VAF) against the best
/// p in 2…8 chosen with the validation data, on §4.8.1 at 40 dB (seed 3)
/// and at 10 dB (seed 2, N = 1000): within 0.1 points on every output (the
/// bound asked for; measured: 40 dB picks p = 3 at 99.990/99.991/99.994 %
/// where p = 4 validates at 99.996/99.997/99.997 %, 10 dB picks the best,
/// p = 3).
#[test]
fn past_auto_is_within_a_tenth_of_the_best_window() {
    use lpvsid::identify::{choose_past, Params, AUTO_PAST};
    for (snr, seed) in [(40.0, 3), (10.0, 2)] {
        let exp = Verdult::builtin().generate(1000, Some(snr), seed).unwrap();
        let validated = |p: usize| validation_vaf(&exp, &verdult_opts(p, Regularisation::TIKHONOV_GCV));
        let all: Vec<(usize, Vec<f64>)> = AUTO_PAST.map(|p| (p, validated(p))).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (best, best_vaf) = all.iter().max_by(|a, b| mean(&a.1).total_cmp(&mean(&b.1))).unwrap();
        let params = Params::Lpv(verdult_opts(3, Regularisation::TIKHONOV_GCV));
        let choice = choose_past(&exp.train, &params, &AUTO_PAST.collect::<Vec<_>>(), None).unwrap();
        assert_eq!(choice.candidates.len(), 7);
        assert!(choice.candidates.iter().all(|c| c.vaf.len() == 3 && c.note.is_none()), "{:?}", choice.candidates);
        let chosen = &all.iter().find(|(p, _)| *p == choice.past).unwrap().1;
        for (a, b) in chosen.iter().zip(best_vaf) {
            assert!(b - a < 0.1, "{snr} dB: auto p = {} validates {chosen:?}, p = {best} {best_vaf:?}", choice.past);
        }
    }
}

/// Basis-pursuit denoising (`bpdn:cv`) on §4.8.1 with p = 3: the planner
/// takes the primal form (the only one with ℓ1 coefficients), the model
/// validates within 0.2 points of Tikhonov + GCV on every output (the bound
/// asked for; measured 0.016 points at seed 3), and the report says how
/// many coefficients are zero (1124 of 1266 there).
#[test]
fn verdult_bpdn_cv_is_sparse_and_validates_like_tikhonov() {
    use lpvsid::identify::Route;
    let exp = Verdult::builtin().generate(1000, Some(40.0), 3).unwrap();
    let reference = validation_vaf(&exp, &verdult_opts(3, Regularisation::TIKHONOV_GCV));
    let id = identify(&exp.train, &verdult_opts(3, Regularisation::BPDN_CV)).unwrap();
    assert_eq!(id.projection.plan().chosen.route, Route::Primal);
    let (zeros, total) = id.projection.reports()[0].zeros.unwrap();
    assert!(zeros > total / 2 && zeros < total, "{zeros} of {total} zero");
    let v = vaf(exp.validation.y(), id.model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
    for (a, b) in v.iter().zip(&reference) {
        assert!((a - b).abs() < 0.2, "bpdn:cv {v:?} against tikhonov:gcv {reference:?}");
    }
}
