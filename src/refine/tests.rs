use super::predictor::{self, Layout, Signals, System};
use super::*;
use crate::data::Dataset;
use crate::model::LpvModel;
use faer::Mat;

/// A small deterministic generator (the tests need no distribution, only
/// values spread over [−1, 1)).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    fn mat(&mut self, r: usize, c: usize, scale: f64) -> Mat<f64> {
        Mat::from_fn(r, c, |_, _| scale * self.next())
    }
}

/// A model of n states, r inputs, l outputs and m local models, with the
/// parts that vary as `vary` (A, B, C, D, K) says; A's local matrices are
/// small enough for every frozen A(µ) to be stable on µ in [−1, 1].
fn model(g: &mut Lcg, (n, r, l, m): (usize, usize, usize, usize), vary: [bool; 5], feedthrough: bool) -> LpvModel {
    let mut list = |vary: bool, rows: usize, cols: usize, scale: f64| -> Vec<Mat<f64>> {
        (0..if vary { m } else { 1 }).map(|_| g.mat(rows, cols, scale)).collect()
    };
    let a = list(vary[0], n, n, 0.35 / n as f64 * 2.0);
    let b = list(vary[1], n, r, 1.0);
    let c = list(vary[2], l, n, 1.0);
    let d = if feedthrough { list(vary[3], l, r, 0.5) } else { list(vary[3], l, r, 0.0) };
    let k = list(vary[4], n, l, 0.3);
    LpvModel::new(a, b, c, d, k).unwrap()
}

/// Data of `truth` with white inputs, innovations of standard deviation
/// `noise` and the scheduling `mu` (m × N, first row ones).
fn data(g: &mut Lcg, truth: &LpvModel, mu: Mat<f64>, noise: f64) -> Dataset {
    let n = mu.ncols();
    let u = g.mat(truth.inputs(), n, 1.0);
    let e = g.mat(truth.outputs(), n, noise);
    let (y, _) = truth.simulate_with_noise(u.as_ref(), mu.as_ref(), e.as_ref(), None).unwrap();
    Dataset::new(u, y, (mu.nrows() > 1).then_some(mu)).unwrap()
}

fn random_scheduling(g: &mut Lcg, m: usize, n: usize) -> Mat<f64> {
    Mat::from_fn(m, n, |i, _| if i == 0 { 1.0 } else { g.next() })
}

/// An LPV model with the parts `vary` says varying and its data on a
/// random scheduling: the generator after them, the model, the data.
fn lpv_case(
    seed: u64,
    dims: (usize, usize, usize, usize),
    vary: [bool; 5],
    feedthrough: bool,
    samples: usize,
    noise: f64,
) -> (Lcg, LpvModel, Dataset) {
    let mut g = Lcg(seed);
    let m = model(&mut g, dims, vary, feedthrough);
    let mu = random_scheduling(&mut g, dims.3, samples);
    let d = data(&mut g, &m, mu, noise);
    (g, m, d)
}

fn periodic_scheduling(n: usize) -> Mat<f64> {
    Mat::from_fn(2, n, |i, k| if i == 0 { 1.0 } else { (2.0 * std::f64::consts::PI * k as f64 / 10.0).cos() })
}

fn system_of(model: &LpvModel, x0: &[f64]) -> System {
    System { parts: [model.a().to_vec(), model.b().to_vec(), model.c().to_vec(), model.d().to_vec(), model.k().to_vec()], x0: x0.to_vec() }
}

/// The analytic JᵀJ and Jᵀe (W = I) against those of a central-difference
/// Jacobian. With h = 1e-6 on entries of order one, the difference's
/// truncation error is O(h²) ≈ 1e-12 relative and its rounding about
/// ε·|e|/h ≈ 1e-10; 1e-6 of the norms leaves room for the recursion's
/// growth over the samples and no room for a wrong term (which is O(1)).
fn check_jacobian(model: &LpvModel, data: &Dataset) {
    let n = model.order() * data.experiments().len();
    let s = system_of(model, &(0..n).map(|i| 0.1 * (i as f64 + 1.0)).collect::<Vec<_>>());
    let layout = Layout::new(&s, true);
    let sig = Signals::of(data, model.scheduling() > 1);
    let eye = Mat::<f64>::identity(data.outputs(), data.outputs());
    let (h, g) = predictor::normal_equations(&layout, &s, &sig, eye.as_ref()).unwrap();
    let theta = layout.pack(&s);
    let p = layout.len;
    let e = predictor::residuals(&layout, &s, &sig).unwrap();
    let rows = e.nrows() * e.ncols();
    let vec_of =
        |m: &Mat<f64>| (0..m.ncols()).flat_map(|k| (0..m.nrows()).map(move |i| (i, k))).map(|(i, k)| m[(i, k)]).collect::<Vec<_>>();
    let mut j = Mat::<f64>::zeros(rows, p);
    let step = 1e-6;
    for col in 0..p {
        let at = |delta: f64| {
            let mut t = theta.clone();
            t[col] += delta;
            vec_of(&predictor::residuals(&layout, &layout.unpack(&t, &s), &sig).unwrap())
        };
        let (plus, minus) = (at(step), at(-step));
        for row in 0..rows {
            j[(row, col)] = (plus[row] - minus[row]) / (2.0 * step);
        }
    }
    let ev = Mat::from_fn(rows, 1, |i, _| vec_of(&e)[i]);
    let h_num = j.transpose() * &j;
    let g_num = j.transpose() * &ev;
    let rel = |a: &Mat<f64>, b: &Mat<f64>| (a - b).norm_l2() / b.norm_l2();
    eprintln!("{p} parameters: JᵀJ {:.1e}, Jᵀe {:.1e} off the central differences (relative)", rel(&h, &h_num), rel(&g, &g_num));
    assert!(rel(&h, &h_num) < 1e-6, "JᵀJ off by {:e} ({p} parameters)", rel(&h, &h_num));
    assert!(rel(&g, &g_num) < 1e-6, "Jᵀe off by {:e} ({p} parameters)", rel(&g, &g_num));
    // Summed on one thread, and overlapped with the products on two and
    // three (where this thread also sums the first rows' triangle): the
    // same sums in other orders (f64 rounding, 1e-12).
    let (h1, g1) = predictor::normal_equations_on(&layout, &s, &sig, eye.as_ref(), 1, 0.0).unwrap();
    for (threads, share) in [(2, 0.0), (2, 0.3), (3, 0.5)] {
        let (h2, g2) = predictor::normal_equations_on(&layout, &s, &sig, eye.as_ref(), threads, share).unwrap();
        assert!(rel(&h2, &h1) < 1e-12 && rel(&g2, &g1) < 1e-12, "{threads} threads, share {share}: JᵀJ off by {:e}", rel(&h2, &h1));
    }
    // Jᵀq for another record q, by the forward sensitivities and by the
    // adjoint (the same sums in another order: f64 rounding, 1e-9), and
    // against the central-difference J (the 1e-6 above).
    let q = Mat::from_fn(e.nrows(), e.ncols(), |i, k| ((i * 7 + k * 13) % 11) as f64 / 11.0 - 0.5);
    let qv = Mat::from_fn(rows, 1, |i, _| vec_of(&q)[i]);
    let forward = predictor::gradient_of(&layout, &s, &sig, eye.as_ref(), q.as_ref()).unwrap();
    let adjoint = predictor::adjoint_gradient(&layout, &s, &sig, eye.as_ref(), q.as_ref()).unwrap();
    assert!(rel(&adjoint, &forward) < 1e-9, "adjoint Jᵀq off the forward one by {:e}", rel(&adjoint, &forward));
    assert!(rel(&adjoint, &(j.transpose() * &qv)) < 1e-6, "adjoint Jᵀq off the differences by {:e}", rel(&adjoint, &(j.transpose() * &qv)));
    // The state basis's directions leave the residuals unchanged: J t = 0.
    let t = layout.similarity_tangent(&s);
    let jt = &j * &t;
    assert!(jt.norm_l2() < 1e-6 * j.norm_l2() * t.norm_l2(), "the predictor moves along a change of basis: {:e}", jt.norm_l2());
}

#[test]
fn jacobian_of_an_lti_model_matches_central_differences() {
    let mut g = Lcg(1);
    let m = model(&mut g, (3, 2, 2, 1), [false; 5], true);
    let d = data(&mut g, &m, Mat::zeros(1, 200), 0.1);
    check_jacobian(&m, &d);
}

#[test]
fn jacobian_of_an_lpv_model_with_d_zero_matches_central_differences() {
    // A, B, K varying, C constant, D = 0 (chapter 4 without feed-through).
    let (_, m, d) = lpv_case(2, (3, 2, 2, 3), [true, true, false, false, true], false, 200, 0.1);
    check_jacobian(&m, &d);
    assert!(Layout::new(&system_of(&m, &[0.0; 3]), false).blocks[3] == vec![None], "D = 0 is held");
}

#[test]
fn jacobian_over_several_experiments_matches_central_differences() {
    // Three records: the recursion (forward and adjoint) restarts at each
    // joint from that experiment's own x̂_0.
    let (_, m, d) = lpv_case(5, (2, 1, 2, 2), [true, true, false, true, true], true, 240, 0.1);
    let parts: Vec<Dataset> = [0..70, 70..150, 150..240].into_iter().map(|r| d.samples_range(r).unwrap()).collect();
    check_jacobian(&m, &Dataset::join(&parts).unwrap());
}

#[test]
fn jacobian_of_a_periodic_model_with_constant_a_matches_central_differences() {
    let mut g = Lcg(3);
    // A and K constant, B, C, D varying (§3.9's structure), periodic µ:
    // the constant A is stored as A_1 = A, A_2 = 0, as the realisation does.
    let m = model(&mut g, (2, 1, 2, 2), [true, true, true, true, false], true);
    let m =
        LpvModel::new(vec![m.a()[0].clone(), Mat::zeros(2, 2)], m.b().to_vec(), m.c().to_vec(), m.d().to_vec(), m.k().to_vec()).unwrap();
    let d = data(&mut g, &m, periodic_scheduling(200), 0.1);
    check_jacobian(&m, &d);
    // The output-error predictor: K held at zero.
    let oe = LpvModel::new(m.a().to_vec(), m.b().to_vec(), m.c().to_vec(), m.d().to_vec(), vec![Mat::zeros(2, 2)]).unwrap();
    check_jacobian(&oe, &d);
}

/// From a perturbed start the refinement reaches the truth's fit: the
/// criterion (log det of the innovations' covariance) falls from the
/// start's to within the Monte-Carlo spread of the truth's (the truth is
/// not the minimum on finite data; the estimate fits the noise a little
/// better, by about p/N in log det).
#[test]
fn refinement_reaches_the_truths_fit_and_never_rises() {
    let (mut g, truth, d) = lpv_case(4, (2, 1, 2, 2), [true, true, false, false, true], true, 2000, 0.2);
    let mut pert = |list: &[Mat<f64>], s: f64| list.iter().map(|x| x + g.mat(x.nrows(), x.ncols(), s)).collect::<Vec<_>>();
    let (a, b, c, dd, k) = (pert(truth.a(), 0.03), pert(truth.b(), 0.1), pert(truth.c(), 0.1), pert(truth.d(), 0.1), pert(truth.k(), 0.1));
    let start = LpvModel::new(a, b, c, dd, k).unwrap();
    let settings = RefineSettings { criterion: Refinement::Pem, ..Default::default() };
    let (refined, report) = refine(&start, &d, &settings, LIMIT).unwrap();
    let (_, at_truth) = refine(&truth, &d, &RefineSettings { max_iterations: 1, ..settings }, LIMIT).unwrap();
    assert!(report.final_cost <= report.start_cost, "{report:?}");
    assert!(report.final_cost <= at_truth.start_cost + 1e-3, "refined {} against the truth's {}", report.final_cost, at_truth.start_cost);
    assert!(
        report.final_cost > at_truth.start_cost - 0.05,
        "refined {} far below the truth's {}: overfitting?",
        report.final_cost,
        at_truth.start_cost
    );
    assert_eq!(refined.structure(), start.structure());
    assert!(report.iterations > 0 && report.predictor_radius < 1.0, "{report:?}");
}

#[test]
fn refinement_refuses_what_it_cannot_do() {
    let mut g = Lcg(5);
    let m = model(&mut g, (2, 1, 1, 1), [false; 5], true);
    let d = data(&mut g, &m, Mat::zeros(1, 8), 0.1);
    let settings = RefineSettings { criterion: Refinement::Pem, ..Default::default() };
    let err = refine(&m, &d, &settings, LIMIT).unwrap_err().to_string();
    assert!(err.contains("too few samples to refine"), "{err}");
    let other = model(&mut g, (2, 2, 1, 1), [false; 5], true);
    let err = refine(&other, &d, &settings, LIMIT).unwrap_err().to_string();
    assert!(err.contains("inputs"), "{err}");
    // A predictor that diverges on the data comes back as it was, said so.
    let long = data(&mut g, &m, Mat::zeros(1, 400), 0.1);
    let unstable = LpvModel::lti(
        Mat::from_fn(2, 2, |i, j| if i == j { 1.5 } else { 0.0 }),
        m.b()[0].clone(),
        m.c()[0].clone(),
        m.d()[0].clone(),
        Mat::zeros(2, 1),
    )
    .unwrap();
    let (back, report) = refine(&unstable, &long, &settings, LIMIT).unwrap();
    assert_eq!(back, unstable);
    assert!(report.stop.contains("diverges"), "{report:?}");
    // Its report (infinite costs) survives the model file.
    let json = serde_json::to_string(&report).unwrap();
    let read: RefineReport = serde_json::from_str(&json).unwrap();
    assert!(read.start_cost.is_infinite() && read.final_cost.is_infinite() && read.stop == report.stop, "{json}");
    // A floor outside (0, 1) is refused, naming the setting.
    for floor in [0.0, 1.0, f64::NAN] {
        let err = refine(&m, &long, &RefineSettings { floor, ..settings }, LIMIT).unwrap_err().to_string();
        assert!(err.contains("refine_floor"), "{err}");
    }
    // Over the memory limit: refused before any work, naming the stage.
    let err = refine(&m, &long, &settings, 1 << 10).unwrap_err().to_string();
    assert!(err.contains("the refinement") && err.contains("memory"), "{err}");
    let planned = estimate(&m, long.samples(), &settings);
    assert!(planned.bytes > 1 << 10 && planned.seconds_per_iteration > 0.0, "{planned:?}");
}

/// The default identification memory limit.
const LIMIT: u64 = crate::cost::DEFAULT_MEMORY_LIMIT;

/// A noise-free output makes the innovations' covariance singular, and its
/// weight is floored. The floor is taken in the outputs' own scale, so
/// refining the same data in other units of that output (y₂ × 10⁻³, the
/// model's C and D rows and K column rescaled to match) reaches the same
/// fit: log det Σ_e moves by exactly 2·ln 10⁻³, up to the convergence
/// tolerance (both searches run to a relative decrease of 1e-10; the
/// steps themselves are unit-free, as the state basis's complement is
/// taken in the Jacobian's column scaling, but their rounding differs).
#[test]
fn refinement_does_not_depend_on_the_output_units() {
    let (mut g, truth, _) = lpv_case(8, (2, 1, 2, 2), [true, true, false, false, true], true, 10, 0.0);
    let n = 1500;
    let mu = random_scheduling(&mut g, 2, n);
    let u = g.mat(1, n, 1.0);
    // Innovations on the first output only.
    let e = Mat::from_fn(2, n, |i, _| if i == 0 { 0.2 * g.next() } else { 0.0 });
    let (y, _) = truth.simulate_with_noise(u.as_ref(), mu.as_ref(), e.as_ref(), None).unwrap();
    let s = 1e-3;
    let ys = Mat::from_fn(2, n, |i, k| if i == 1 { s * y[(i, k)] } else { y[(i, k)] });
    let d = Dataset::new(u.clone(), y, Some(mu.clone())).unwrap();
    let ds = Dataset::new(u, ys, Some(mu)).unwrap();
    let mut pert = |list: &[Mat<f64>], sc: f64| list.iter().map(|x| x + g.mat(x.nrows(), x.ncols(), sc)).collect::<Vec<_>>();
    let (a, b, c, dd, k) = (pert(truth.a(), 0.03), pert(truth.b(), 0.1), pert(truth.c(), 0.1), pert(truth.d(), 0.1), pert(truth.k(), 0.1));
    let rows = |list: &[Mat<f64>]| {
        list.iter().map(|x| Mat::from_fn(x.nrows(), x.ncols(), |i, j| if i == 1 { s * x[(i, j)] } else { x[(i, j)] })).collect::<Vec<_>>()
    };
    let cols = |list: &[Mat<f64>]| {
        list.iter().map(|x| Mat::from_fn(x.nrows(), x.ncols(), |i, j| if j == 1 { x[(i, j)] / s } else { x[(i, j)] })).collect::<Vec<_>>()
    };
    let start = LpvModel::new(a.clone(), b.clone(), c.clone(), dd.clone(), k.clone()).unwrap();
    let scaled = LpvModel::new(a, b, rows(&c), rows(&dd), cols(&k)).unwrap();
    let settings = RefineSettings { criterion: Refinement::Pem, max_iterations: 300, tolerance: 1e-10, ..Default::default() };
    let (_, r1) = refine(&start, &d, &settings, LIMIT).unwrap();
    let (_, r2) = refine(&scaled, &ds, &settings, LIMIT).unwrap();
    assert!(r1.final_cost < r1.start_cost - 1.0, "the floor should be reached: {r1:?}");
    let shift = r2.final_cost - r1.final_cost - 2.0 * s.ln();
    assert!(shift.abs() < 1e-6 * r1.final_cost.abs(), "log det {} and {} (shift {shift:e})", r1.final_cost, r2.final_cost);
    // The floor binds here: the noise-free output's eigenvalue ends at it,
    // so the floored log det is ln σ₁ + ln(10⁻³ σ₁) in the outputs' scale,
    // and a floor six decades lower lets the likelihood go further (by
    // more than one of those decades: its residuals there shrink below
    // 10⁻⁴ of the first output's) and names itself in the criterion.
    let bare = RefineSettings { floor: 1e-9, ..settings };
    let (_, r3) = refine(&start, &d, &bare, LIMIT).unwrap();
    assert!(r3.final_cost < r1.final_cost - 10f64.ln(), "floored {} against {}", r1.final_cost, r3.final_cost);
    assert!(r3.criterion.contains("--refine-floor 1e-9") && !r1.criterion.contains("floor"), "{} / {}", r1.criterion, r3.criterion);
}
