//! Several experiments in one identification: no data window spans the
//! joint between two records, every method and route takes them, the
//! validation scores each one and the pooled VAF, and the messages name the
//! experiment at fault.

mod common;

use common::{max_eig_error, open_loop_noise_free};
use faer::Mat;
use lpvsid::cases::{stream, white_noise};
use lpvsid::identify::{fit, identify, Form, LpvParams, LtiParams, Order};
use lpvsid::study::Case;
use lpvsid::validate::{validate, validate_each, Loop};
use lpvsid::{Dataset, Error};

/// The pieces `cuts` of `data`, joined as experiments.
fn pieces(data: &Dataset, cuts: &[(usize, usize)]) -> Dataset {
    let parts: Vec<Dataset> = cuts.iter().map(|&(a, b)| data.samples_range(a..b).unwrap()).collect();
    Dataset::join(&parts).unwrap()
}

/// The same pieces one after the other as a single record: the windows
/// that straddle the cuts mix samples that never followed each other.
fn concatenated(data: &Dataset, cuts: &[(usize, usize)]) -> Dataset {
    let joined = pieces(data, cuts);
    Dataset::new(joined.u().to_owned(), joined.y().to_owned(), Some(joined.mu().to_owned())).unwrap()
}

/// Three pieces of a 1000-sample record with 50 samples dropped at each cut.
const THIRDS: [(usize, usize); 3] = [(0, 300), (350, 650), (700, 1000)];

#[test]
fn a_record_cut_in_three_validates_as_the_whole_record() {
    // §4.8.1 at its defaults (N = 1000, 40 dB, p = f = 3, Tikhonov + GCV, n = 4).
    let case = Case::Verdult;
    let params = case.default_params();
    let ex = case.generate(1000, Some(40.0), 11).unwrap();
    let split = pieces(&ex.train, &THIRDS);
    assert_eq!(split.experiments().len(), 3);
    assert_eq!(split.samples(), 900);
    let whole = identify(&ex.train, &params).unwrap();
    let cut = identify(&split, &params).unwrap();
    let v_whole = validate(&whole.model, &ex.validation, Loop::Open).unwrap();
    let v_cut = validate(&cut.model, &ex.validation, Loop::Open).unwrap();
    // Acceptance: within 0.05 points of the whole record's (10 % fewer
    // samples at 40 dB move the VAF by a few thousandths of a point).
    for (i, (a, b)) in v_whole.vaf.iter().zip(&v_cut.vaf).enumerate() {
        assert!((a - b).abs() < 0.05, "y{}: whole {a:.4} %, three experiments {b:.4} %", i + 1);
    }
}

#[test]
fn the_regression_has_each_experiments_own_columns() {
    let (p, f) = (3, 3);
    let ex = Case::Verdult.generate(1000, Some(40.0), 12).unwrap();
    let split = pieces(&ex.train, &THIRDS);
    let params = LpvParams::opt(p, f).order(Order::Fixed(4));
    let own: usize = (0..3).map(|k| fit(&split.experiment(k).unwrap(), &params).unwrap().gamma_k_z0().ncols()).sum();
    for form in [Form::Primal, Form::Kernel] {
        let mut o = params.clone();
        o.form = form;
        let joined = fit(&split, &o).unwrap();
        assert_eq!(joined.gamma_k_z0().ncols(), own, "{form:?}");
    }
    // Each experiment of L samples has L − p − f + 1 windows; a single
    // record of the same 900 samples would have 2·(p + f − 1) more.
    assert_eq!(own, 3 * (300 - p - f + 1));
    let single = fit(&concatenated(&ex.train, &THIRDS), &params).unwrap();
    assert_eq!(single.gamma_k_z0().ncols(), own + 2 * (p + f - 1));
}

#[test]
fn noise_free_experiments_identify_exactly_and_the_concatenation_does_not() {
    // A noise-free LTI plant: with no window across a gap every regression
    // equation holds exactly, so the singular values past the true order
    // are at rounding level (as on one unbroken record, tests/lti.rs); the
    // same pieces concatenated put 2·(p + f − 1) false windows in.
    let (plant, train) = open_loop_noise_free(1200, 21);
    let cuts = [(0, 400), (450, 800), (850, 1200)];
    let o = LtiParams::opt(10, 10).order(Order::Fixed(4));
    let split = pieces(&train, &cuts);
    let id = identify(&split, &o).unwrap();
    let s = id.projection.singular_values();
    assert!(s[4] < 1e-9 * s[0], "σ5/σ1 = {:e}", s[4] / s[0]);
    let err = max_eig_error(&id.model, &plant);
    assert!(err < 1e-6, "eigenvalue error {err:e}");
    let glued = Dataset::new(split.u().to_owned(), split.y().to_owned(), None).unwrap();
    let wrong = identify(&glued, &o).unwrap();
    let s = wrong.projection.singular_values();
    assert!(s[4] > 1e-6 * s[0], "the false windows must show: σ5/σ1 = {:e}", s[4] / s[0]);
}

#[test]
fn kernel_and_primal_agree_on_several_experiments() {
    // Random affine data cut into four experiments of unequal length: the
    // kernel route's windows (the union of each experiment's) and the
    // primal route's Gram (summed per experiment) solve the same
    // full-rank least squares; 1e-9 as tests/lpv_forms.rs argues.
    let (m, r, l, n) = (3, 2, 2, 1000);
    let mut rng = stream(5, 3);
    let u = white_noise(&mut rng, r, n);
    let y = white_noise(&mut rng, l, n);
    let w = white_noise(&mut rng, m, n);
    let mu = Mat::from_fn(m, n, |i, k| if i == 0 { 1.0 } else { w[(i, k)].tanh() });
    let data = Dataset::new(u, y, Some(mu)).unwrap();
    let split = pieces(&data, &[(0, 180), (200, 520), (530, 700), (710, 1000)]);
    for method in [lpvsid::identify::Method::LpvPbsidOpt, lpvsid::identify::Method::LpvPbsid] {
        let mut o = LpvParams::new(method.variant(), 2, 2);
        o.form = Form::Kernel;
        let kernel = fit(&split, &o).unwrap();
        o.form = Form::Primal;
        let primal = fit(&split, &o).unwrap();
        let d = (kernel.gamma_k_z0() - primal.gamma_k_z0()).norm_l2() / primal.gamma_k_z0().norm_l2();
        assert!(d < 1e-9, "{method}: relative difference {d:e}");
    }
}

#[test]
fn periodic_experiments_keep_their_own_phase() {
    // §3.8.1 (period 10, p = f = 8, n = 2), noise-free, cut with 37 and 23
    // samples dropped, so the second and third records start at other
    // phases than the first: each record's phase is matched on its own.
    // With every window at its true phase the regressions hold exactly:
    // σ3/σ1 at rounding level, and the model simulates the validation
    // data to rounding (a noisy draw is no sharp test here: at 10 dB one
    // draw's validation VAF ranges 93–99.9 % from seed to seed).
    let case = Case::FlappingPeriodic;
    let params = case.default_params();
    let ex = case.generate(5000, None, 3).unwrap();
    let cuts = [(0, 1600), (1637, 3300), (3323, 5000)];
    let cut = identify(&pieces(&ex.train, &cuts), &params).unwrap();
    let s = cut.projection.singular_values();
    assert!(s[2] < 1e-9 * s[0], "σ3/σ1 = {:e}", s[2] / s[0]);
    let v = validate(&cut.model, &ex.validation, Loop::Open).unwrap().vaf;
    assert!(v[0] > 100.0 - 1e-6, "validation VAF {} %", v[0]);
    // The almost-periodic grouping matches every record's windows against
    // the first record's period too: the same exact fit.
    let almost = lpvsid::identify::PeriodicParams::opt(8, 8, 10).order(Order::Fixed(2)).almost_periodic(1e-6);
    let grouped = identify(&pieces(&ex.train, &cuts), &almost).unwrap();
    let s = grouped.projection.singular_values();
    assert!(s[2] < 1e-9 * s[0], "almost-periodic: σ3/σ1 = {:e}", s[2] / s[0]);
    // Glued into one record, the later records' phases contradict the
    // first's period grid, and the periodic methods say so.
    let e = identify(&concatenated(&ex.train, &cuts), &params).unwrap_err().to_string();
    assert!(e.starts_with("invalid `period`: the scheduling is not periodic with period 10: mu2 is"), "{e}");
}

#[test]
fn validation_scores_each_experiment_and_the_pool() {
    let case = Case::Verdult;
    let ex = case.generate(1000, Some(40.0), 13).unwrap();
    let model = identify(&ex.train, &case.default_params()).unwrap().model;
    let val = pieces(&ex.validation, &THIRDS);
    let v = validate_each(&model, &val, Loop::Open, &[None, None, None]).unwrap();
    assert_eq!(v.experiments.len(), 3);
    // Each experiment's VAF is the VAF of that record validated alone.
    for (k, e) in v.experiments.iter().enumerate() {
        let alone = validate(&model, &val.experiment(k).unwrap(), Loop::Open).unwrap();
        for (a, b) in e.vaf.iter().zip(&alone.vaf) {
            assert!((a - b).abs() < 1e-12, "experiment {}: {a} against {b}", k + 1);
        }
        assert_eq!(e.name, format!("experiment {}", k + 1));
    }
    // The pooled VAF is eq. 2.5 over all samples, 1 − var(y − ŷ) / var(y),
    // with each experiment's simulation started on its own.
    let (y, y_hat) = (val.y(), v.y_hat.as_ref());
    let variance = |x: &dyn Fn(usize) -> f64| {
        let n = val.samples() as f64;
        let mean = (0..val.samples()).map(x).sum::<f64>() / n;
        (0..val.samples()).map(|k| (x(k) - mean).powi(2)).sum::<f64>() / n
    };
    for i in 0..val.outputs() {
        let err = variance(&|k| y[(i, k)] - y_hat[(i, k)]);
        let want = 100.0 * (1.0 - err / variance(&|k| y[(i, k)]));
        assert!((v.vaf[i] - want).abs() < 1e-9, "y{}: pooled {} against {want}", i + 1, v.vaf[i]);
    }
    // Estimated initial states lift the later experiments, which start mid-run.
    let x0s: Vec<Option<Vec<f64>>> = model.estimate_initial_states(&val).unwrap().into_iter().map(|e| Some(e.x0)).collect();
    let from = validate_each(&model, &val, Loop::Open, &x0s).unwrap();
    for k in 1..3 {
        let (z, e) = (&v.experiments[k].vaf, &from.experiments[k].vaf);
        assert!(e.iter().sum::<f64>() > z.iter().sum::<f64>(), "experiment {}: {e:?} against {z:?}", k + 1);
    }
    assert!(matches!(validate_each(&model, &val, Loop::Open, &[None]), Err(Error::DimensionMismatch { .. })));
}

#[test]
fn the_messages_name_the_experiment() {
    let ex = Case::Verdult.generate(600, Some(40.0), 14).unwrap();
    let a = ex.train.samples_range(0..300).unwrap().with_name("a.csv");
    let short = ex.train.samples_range(300..305).unwrap().with_name("b.csv");
    let joined = Dataset::join(&[a.clone(), short]).unwrap();
    let e = identify(&joined, &LpvParams::opt(3, 3)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "experiment `b.csv` is too short: 5 samples, but past window 3 and future window 3 need at least 6 in every experiment (no window spans two experiments)"
    );
    // Another number of outputs.
    let fewer = Dataset::new(ex.train.u().to_owned(), ex.train.y().subrows(0, 2).to_owned(), Some(ex.train.mu().to_owned()))
        .unwrap()
        .with_name("c.csv");
    let e = Dataset::join(&[a.clone(), fewer]).unwrap_err();
    assert_eq!(e.to_string(), "experiment `c.csv` has 2 outputs where experiment `a.csv` has 3: every experiment needs the same channels");
    // The join keeps every sample and its experiment's name.
    let b = ex.train.samples_range(300..600).unwrap().with_name("b.csv");
    let both = Dataset::join(&[a, b]).unwrap();
    assert_eq!(both.samples(), 600);
    assert_eq!(both.y(), ex.train.y());
    assert_eq!(both.joints(), vec![300]);
    assert_eq!(both.experiments()[1].name.as_deref(), Some("b.csv"));
}

#[test]
fn the_refinement_restarts_each_experiment_from_its_own_state() {
    use lpvsid::refine::{RefineSettings, Refinement};
    // The prediction-error refinement over three experiments estimates one
    // initial state per experiment (n = 4 more parameters for each later
    // one) and, on the 900 samples, lowers the cost about as far as on the
    // whole 1000-sample record (the log det of the innovations' covariance
    // is −2·ln(σ) summed over outputs: 40 dB gives about −18; 1.0 is a
    // third of the spread between the draws' and the start's costs).
    let case = Case::Verdult;
    let ex = case.generate(1000, Some(40.0), 15).unwrap();
    let model = identify(&ex.train, &case.default_params()).unwrap().model;
    let settings = RefineSettings { criterion: Refinement::Pem, max_iterations: 30, ..Default::default() };
    let (_, one) = model.refine(&ex.train, &settings).unwrap();
    let split = pieces(&ex.train, &THIRDS);
    let (refined, three) = model.refine(&split, &settings).unwrap();
    assert_eq!(three.parameters, one.parameters + 2 * model.order());
    assert!(three.final_cost < three.start_cost - 1.0, "{three:?}");
    assert!(
        (three.final_cost - one.final_cost).abs() < 1.0,
        "three experiments {} against one record {}",
        three.final_cost,
        one.final_cost
    );
    // Zero initial states for the later experiments would leave their
    // start-up transients in the residuals: a higher cost.
    let zero = RefineSettings { initial_state: lpvsid::refine::InitialState::Zero, ..settings };
    let (_, at_zero) = model.refine(&split, &zero).unwrap();
    assert!(three.final_cost < at_zero.final_cost, "estimated {} against zero {}", three.final_cost, at_zero.final_cost);
    let v = validate(&refined, &ex.validation, Loop::Open).unwrap().vaf;
    assert!(v.iter().all(|x| *x > 99.9), "{v:?}");
}

#[test]
fn segmented_kernels_are_the_experiments_own_windows() {
    use lpvsid::kernel::{CpuBackend, FeedThrough, KernelBackend, KernelData, KernelSpec, PrimalLayout, PrimalSpec, Segmented};
    // Two pieces of a Verdult record (20 samples dropped between them).
    // Column c of the segmented kernels is the c-th window start inside
    // one experiment; every entry must be the entry formula's at those
    // starts (f64 rounding of the same sums: 1e-13), and the primal Gram
    // the sum of the two experiments' own.
    let train = lpvsid::cases::Verdult::builtin().generate(260, Some(30.0), 4).unwrap().train;
    let joined = pieces(&train, &[(0, 100), (120, 260)]);
    let d = KernelData::new(&joined);
    let ranges = joined.window_columns(3, 3);
    let starts: Vec<usize> = ranges.iter().flat_map(|r| r.clone()).collect();
    assert_eq!(starts.len(), (100 - 5) + (140 - 5));
    let seg = Segmented::new(&CpuBackend, ranges);
    let n = starts.len();
    for (window, col_shift) in [(3, 0), (2, 1)] {
        let spec =
            KernelSpec { window, col_shift, const_u: false, const_y: false, c_factor: true, feedthrough: FeedThrough::Varying, size: n };
        let full = seg.full(&d, &spec).unwrap();
        let want = Mat::from_fn(n, n, |a, b| d.entry(&spec, starts[a], starts[b]));
        let e = (full.as_ref() - want.as_ref()).norm_l2() / want.norm_l2();
        assert!(e < 1e-13, "window {window}: relative error {e:e}");
    }
    let spec = PrimalSpec { window: 3, const_u: false, const_y: false, c_factor: false, feedthrough: FeedThrough::Constant, targets: true };
    let layout = PrimalLayout::new(&d, &spec, usize::MAX).unwrap();
    let gram = seg.primal_gram(&d, &layout, 0..n).unwrap();
    let mut sum = Mat::<f64>::zeros(gram.nrows(), gram.ncols());
    for k in 0..2 {
        let own = KernelData::new(&joined.experiment(k).unwrap());
        let cols = joined.experiment(k).unwrap().window_columns(3, 3).remove(0);
        sum += CpuBackend.primal_gram(&own, &PrimalLayout::new(&own, &spec, usize::MAX).unwrap(), cols).unwrap();
    }
    let e = (gram.as_ref() - sum.as_ref()).norm_l2() / sum.norm_l2();
    assert!(e < 1e-13, "primal Gram: relative error {e:e}");
}
