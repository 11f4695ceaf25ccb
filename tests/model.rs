//! LpvModel: JSON round trip, simulation, prediction, frozen LTI model,
//! eigenvalues, frequency response, and the realisation step for LPV
//! structures.

mod common;

use faer::{c64, Mat};
use lpvsid::cases::{stream, white_noise, ClosedLoopLti};
use lpvsid::identify::LtiParams;
use lpvsid::identify::{identify, realise, Order};
use lpvsid::model::{Dependence, Structure};
use lpvsid::{Dataset, LpvModel};

fn m(rows: &[&[f64]]) -> Mat<f64> {
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// An LPV model with m = 2, every matrix varying.
fn lpv_model() -> LpvModel {
    LpvModel::new(
        vec![m(&[&[0.5, 0.2], &[-0.1, 0.3]]), m(&[&[0.1, 0.0], &[0.05, -0.2]])],
        vec![m(&[&[1.0], &[0.5]]), m(&[&[0.2], &[-0.3]])],
        vec![m(&[&[1.0, 0.0]]), m(&[&[0.1, 0.4]])],
        vec![m(&[&[0.0]]), m(&[&[0.3]])],
        vec![m(&[&[0.2], &[0.1]]), m(&[&[0.05], &[0.0]])],
    )
    .unwrap()
}

fn lpv_data(model: &LpvModel, samples: usize, seed: u64, noise: f64) -> (Dataset, Mat<f64>, Mat<f64>) {
    let mut rng = stream(seed, 0);
    let u = white_noise(&mut rng, 1, samples);
    let w = white_noise(&mut rng, 2, samples);
    let mu = Mat::from_fn(2, samples, |i, k| if i == 0 { 1.0 } else { 0.8 * w[(1, k)].tanh() });
    let e = Mat::from_fn(1, samples, |_, k| noise * w[(0, k)]);
    let (y, x) = model.simulate_with_noise(u.as_ref(), mu.as_ref(), e.as_ref(), None).unwrap();
    (Dataset::new(u, y, Some(mu)).unwrap(), x, e)
}

#[test]
fn json_round_trip_simulates_bit_identically() {
    let exp = ClosedLoopLti::builtin().generate(1500, Some(20.0), 9).unwrap();
    let mut o = LtiParams::opt(8, 8);
    o.windows.order = Order::Fixed(4);
    let model = identify(&exp.train, &o).unwrap().model;
    let back = LpvModel::from_json(&model.to_json()).unwrap();
    assert_eq!(model, back, "every matrix entry, the method record and the singular values survive");
    let a = model.simulate(&exp.validation, None).unwrap();
    let b = back.simulate(&exp.validation, None).unwrap();
    for k in 0..a.ncols() {
        for i in 0..a.nrows() {
            assert_eq!(a[(i, k)].to_bits(), b[(i, k)].to_bits());
        }
    }
    // And through a file, for an LPV model too.
    let lpv = lpv_model();
    let path = common::temp_file("lpv.json", "");
    lpv.save(&path).unwrap();
    assert_eq!(LpvModel::load(&path).unwrap(), lpv);
}

#[test]
fn json_schema_fields_are_as_documented() {
    let v: serde_json::Value = serde_json::from_str(&lpv_model().to_json()).unwrap();
    assert_eq!(v["format"], "lpvsid-model-1");
    assert_eq!(
        (v["n"].as_u64(), v["inputs"].as_u64(), v["outputs"].as_u64(), v["scheduling"].as_u64()),
        (Some(2), Some(1), Some(1), Some(2))
    );
    assert_eq!(v["A"].as_array().unwrap().len(), 2);
    assert_eq!(v["A"][1][1][1], -0.2, "A[1] row 1 column 1: arrays of rows");
    assert!(v["sample_time"].is_null());
    let bad = v.to_string().replace("lpvsid-model-1", "other-format");
    assert!(matches!(LpvModel::from_json(&bad), Err(lpvsid::Error::ModelFormat(_))));
    let mut wrong = v.clone();
    wrong["B"] = serde_json::json!([[[1.0], [0.5]], [[0.2], [-0.3]], [[0.0], [0.0]]]);
    let err = LpvModel::from_json(&wrong.to_string()).unwrap_err().to_string();
    assert!(err.contains("B"), "{err}");
}

/// With the true model, one-step-ahead prediction reproduces the innovation
/// exactly (to rounding): y − ŷ = e. This checks the innovation form of the
/// predictor against the generator independently of identification.
#[test]
fn prediction_recovers_the_innovation() {
    let model = lpv_model();
    let (data, _, e) = lpv_data(&model, 400, 3, 0.3);
    let y_hat = model.predict(&data, None).unwrap();
    let err = (data.y() - &y_hat - &e).norm_max();
    assert!(err < 1e-12, "{err}");
}

#[test]
fn frozen_model_eigenvalues_and_frequency_response() {
    let model = lpv_model();
    let f = model.frozen(&[1.0, 0.5]).unwrap();
    // A(mu) = A1 + 0.5 A2 by hand.
    let a = m(&[&[0.55, 0.2], &[-0.075, 0.2]]);
    assert!((&f.a - &a).norm_max() < 1e-15);
    // Eigenvalues: roots of z² − tr z + det.
    let (tr, det): (f64, f64) = (0.75, 0.55 * 0.2 + 0.2 * 0.075);
    let disc = tr * tr - 4.0 * det;
    let ev = f.eigenvalues().unwrap();
    let expect = [(tr - disc.sqrt()) / 2.0, (tr + disc.sqrt()) / 2.0];
    for (e, x) in ev.iter().zip(expect) {
        assert!((e.re - x).abs() < 1e-12 && e.im.abs() < 1e-12, "{e:?} vs {x}");
    }
    // H(e^{jω}) against the explicit 2×2 inverse.
    let w = 0.7;
    let h = f.frequency_response(&[w]).unwrap().remove(0);
    let z = c64::new(w.cos(), w.sin());
    let (a11, a12, a21, a22) = (z - f.a[(0, 0)], c64::new(-f.a[(0, 1)], 0.0), c64::new(-f.a[(1, 0)], 0.0), z - f.a[(1, 1)]);
    let det = a11 * a22 - a12 * a21;
    let (b1, b2) = (f.b[(0, 0)], f.b[(1, 0)]);
    let x1 = (a22 * b1 - a12 * b2) / det;
    let x2 = (a11 * b2 - a21 * b1) / det;
    let expect = x1 * f.c[(0, 0)] + x2 * f.c[(0, 1)] + f.d[(0, 0)];
    assert!((h[(0, 0)] - expect).norm() < 1e-12);
    assert!(model.frozen(&[1.0]).is_err(), "a frozen point needs m values");
}

/// Realisation with the true states (so the basis is the true one): every
/// structure recovers A, B, C, D to rounding from noise-free data. With no
/// noise the estimated innovation is zero, so K must come out exactly zero
/// (the minimum-norm solution for an all-zero regressor block).
#[test]
fn realise_recovers_every_structure_from_true_states() {
    let full = lpv_model();
    let dep = |v: bool| if v { Dependence::Varying } else { Dependence::Constant };
    for bits in 0..16u32 {
        let s = Structure {
            a: Dependence::Varying,
            b: dep(bits & 1 != 0),
            c: dep(bits & 2 != 0),
            d: dep(bits & 4 != 0),
            k: dep(bits & 8 != 0),
        };
        let truth = with_structure(&full, s);
        let (data, x, _) = lpv_data(&truth, 300, 4, 0.0);
        let est = realise(&data, x.as_ref(), 0, s, true).unwrap();
        assert_eq!(est.structure(), s);
        for (name, a, b) in [("A", est.a(), truth.a()), ("B", est.b(), truth.b()), ("C", est.c(), truth.c()), ("D", est.d(), truth.d())] {
            for (ea, ta) in a.iter().zip(b) {
                let err = (ea - ta).norm_max();
                assert!(err < 1e-9, "structure {s:?}: {name} error {err}");
            }
        }
        assert!(est.k().iter().all(|k| k.norm_max() == 0.0), "structure {s:?}: K must be zero without noise");
    }
}

/// With innovation noise the residual of step 1 estimates e, and K is
/// consistent: at N = 20 000 its error is a few times 1/√N (0.007); 0.05
/// bounds the Monte-Carlo spread with a wide margin yet fails for a K
/// regressed against the wrong scheduling or the wrong time shift.
#[test]
fn realise_estimates_k_consistently_from_noisy_data() {
    for s in [Structure::CHAPTER4, Structure::CONSTANT] {
        let truth = with_structure(&lpv_model(), s);
        let (data, x, _) = lpv_data(&truth, 20_000, 5, 0.3);
        let est = realise(&data, x.as_ref(), 0, s, true).unwrap();
        for (ek, tk) in est.k().iter().zip(truth.k()) {
            let err = (ek - tk).norm_max();
            assert!(err < 0.05, "structure {s:?}: K error {err}");
        }
    }
}

fn with_structure(full: &LpvModel, s: Structure) -> LpvModel {
    let pick = |list: &[Mat<f64>], d: Dependence| if d == Dependence::Varying { list.to_vec() } else { vec![list[0].clone()] };
    LpvModel::new(full.a().to_vec(), pick(full.b(), s.b), pick(full.c(), s.c), pick(full.d(), s.d), pick(full.k(), s.k)).unwrap()
}

#[test]
fn simulation_checks_its_inputs() {
    let model = lpv_model();
    let data = Dataset::from_rows(&[vec![0.0; 5], vec![0.0; 5]], &[vec![0.0; 5]], &[vec![1.0; 5], vec![0.0; 5]]).unwrap();
    let err = model.simulate(&data, None).unwrap_err().to_string();
    assert!(err.contains("inputs"), "{err}");
    let data = Dataset::from_rows(&[vec![0.0; 5]], &[vec![0.0; 5]], &[]).unwrap();
    let err = model.simulate(&data, None).unwrap_err().to_string();
    assert!(err.contains("scheduling"), "{err}");
    let ok = Dataset::from_rows(&[vec![0.0; 5]], &[vec![0.0; 5]], &[vec![1.0; 5], vec![0.0; 5]]).unwrap();
    assert!(model.simulate(&ok, Some(&[1.0])).is_err(), "x0 of the wrong length");
}

/// A model file written by lpvsid before the provenance was typed (schema
/// `lpvsid-model-1`, checked in as `tests/data/model-v1-verdult.json`, with
/// the inputs it was simulated on and the outputs `lpvsid simulate` wrote
/// then) still loads and simulates bit for bit, and saving it again keeps
/// every matrix entry's bits and the provenance.
#[test]
fn old_model_files_load_and_simulate_bit_identically() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let model = LpvModel::load(&dir.join("model-v1-verdult.json")).unwrap();
    let cols = lpvsid::data::CsvColumns { outputs_optional: true, ..Default::default() };
    let inputs = Dataset::read_csv(&dir.join("model-v1-inputs.csv"), &cols).unwrap().data;
    let then = Dataset::read_csv(&dir.join("model-v1-simulated.csv"), &Default::default()).unwrap().data;
    let now = model.simulate(&inputs, None).unwrap();
    assert_eq!(now.as_ref(), then.y(), "the simulation of an old model file changed");
    let again = common::temp_file("model-v1-resaved.json", "");
    model.save(&again).unwrap();
    let back = LpvModel::load(&again).unwrap();
    for (a, b) in model
        .a()
        .iter()
        .chain(model.b())
        .chain(model.c())
        .chain(model.d())
        .chain(model.k())
        .zip(back.a().iter().chain(back.b()).chain(back.c()).chain(back.d()).chain(back.k()))
    {
        assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                assert_eq!(a[(i, j)].to_bits(), b[(i, j)].to_bits());
            }
        }
    }
    assert_eq!(back.method, model.method);
    assert_eq!(back.singular_values, model.singular_values);
}
