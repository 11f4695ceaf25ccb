//! One identification summed over records (`identify::summed`): eight
//! §4.8.1 records, their shares merged, give the model of the one-machine
//! primal route on the records joined as experiments. Compared basis-free:
//! the singular values, each regression's λ and the simulated validation
//! outputs, each to 1e-10 relative. The sums are the same sums in another
//! order (the Gram matrices are the same to the bit when merged in record
//! order), the singular values of Γ·K·Z0 come from the eigenvalues of
//! W·Z0·Z0ᵀ·Wᵀ and the realisation's least squares through merged QR
//! factors: rounding-level differences (observed below 2e-14), far inside
//! 1e-10.

use lpvsid::cases::Verdult;
use lpvsid::identify::summed::{identify_summed, PartialGram, PartialLeastSquares, SummedProjection};
use lpvsid::identify::{identify, Params, Setting};
use lpvsid::{Dataset, LpvModel};

fn params(method: &str, settings: &[(&str, &str)]) -> Params {
    // LPV-PBSID's f regressions of windows p … p + f − 1, and a varying C's
    // factor µ on every row: p = f = 2 keeps their primal regressors small.
    let varying_c = settings.iter().any(|(k, v)| *k == "structure" && v.contains("C=pv"));
    let w = if method == "lpv-pbsid" || varying_c { 2 } else { 3 };
    let mut p = Params::new(method.parse().unwrap(), w, w);
    p.set_all(settings.iter().map(|(k, v)| Setting::parse(k, v).unwrap())).unwrap();
    p
}

/// Eight records of §4.8.1 (40 dB, 400 samples each, seeds 1..8), and one
/// validation record.
fn records() -> (Vec<Dataset>, Dataset) {
    let v = Verdult::builtin();
    let recs = (1..=8).map(|s| v.generate(400, Some(40.0), s).unwrap().train).collect();
    (recs, v.generate(1000, Some(40.0), 99).unwrap().validation)
}

/// ‖a − b‖ / ‖b‖ (0 for two zero vectors, as unregularised solves' λ).
fn relative(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let norm = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    if d == 0.0 {
        0.0
    } else {
        d / norm
    }
}

fn simulated(m: &LpvModel, v: &Dataset) -> Vec<f64> {
    // A bilinear model is scheduled by µ = [1; u].
    let bilinear;
    let v = if m.scheduling() == v.inputs() + 1 && v.scheduling() != m.scheduling() {
        let u = v.u();
        bilinear =
            v.with_scheduling(faer::Mat::from_fn(u.nrows() + 1, v.samples(), |i, k| if i == 0 { 1.0 } else { u[(i - 1, k)] })).unwrap();
        &bilinear
    } else {
        v
    };
    let y = m.simulate(v, None).unwrap();
    (0..y.ncols()).flat_map(|k| (0..y.nrows()).map(move |i| (i, k))).map(|(i, k)| y[(i, k)]).collect()
}

/// The summed model against the one-machine primal model, printed and
/// checked to `tol` (λ, singular values, simulated outputs; relative).
fn compare(summed: &LpvModel, p: &Params, recs: &[Dataset], v: &Dataset, tol: f64) {
    let mut p = p.clone();
    p.set(Setting::parse("form", "primal").unwrap()).unwrap();
    let joined = Dataset::join(recs).unwrap();
    let one = identify(&joined, &p).unwrap().model;
    let sv = relative(&summed.singular_values, &one.singular_values);
    let lambdas = |m: &LpvModel| m.method.as_ref().unwrap().solves.iter().map(|s| s.lambda.unwrap_or(0.0)).collect::<Vec<_>>();
    let lambda = relative(&lambdas(summed), &lambdas(&one));
    let y = relative(&simulated(summed, v), &simulated(&one, v));
    // Each singular value on its own: the summed ones come from the
    // eigenvalues of W Z0 Z0ᵀ Wᵀ, so a small σ_i carries rounding of the
    // largest's square, ε·(σ_1/σ_i)²; the model's own n are checked to 1e-10.
    let each: Vec<f64> = summed.singular_values.iter().zip(&one.singular_values).map(|(a, b)| ((a - b) / b).abs()).collect();
    let top = each[..one.order()].iter().copied().fold(0.0, f64::max);
    let all = each.iter().copied().fold(0.0, f64::max);
    println!(
        "singular values {sv:.2e} (each of the n: {top:.2e}, worst of all: {all:.2e}), λ {lambda:.2e}, simulated outputs {y:.2e} relative"
    );
    assert!(top <= tol, "σ_1..σ_n {top:e}");
    assert!(sv <= tol && lambda <= tol && y <= tol, "sv {sv:e}, λ {lambda:e}, y {y:e} against {tol:e}");
    assert_eq!(summed.order(), one.order());
    let route = summed.method.as_ref().unwrap().route.clone().unwrap();
    assert_eq!(route, format!("primal, summed over {} records", recs.len()));
}

/// The one machine's primal route drops the regressor rows that are exact
/// combinations of others before its Gram (an orthonormal change of basis,
/// `kernel::Reduction`; the sum keeps every row), so its Gram differs from
/// the summed one at rounding level. With a fixed λ the model follows to
/// rounding: 1e-10. GCV's flat minimum moves λ by up to 7e-7 relative under
/// such a change (seen) and the singular values by up to 5e-9: checked to
/// 1e-5, the search's own tolerance. Without dependent rows (bilinear,
/// µ = [1; u]) the two agree to rounding whatever the penalty.
#[test]
fn eight_records_summed_are_the_one_machine_model() {
    let (recs, v) = records();
    for (method, settings) in [
        ("lpv-pbsid-opt", vec![("order", "4"), ("regularisation", "tikhonov:gcv")]),
        ("lpv-pbsid-opt", vec![("order", "4"), ("regularisation", "tikhonov:5")]),
        ("lpv-pbsid", vec![("regularisation", "tikhonov:gcv")]),
        ("lpv-pbsid-opt", vec![("order", "4"), ("feedthrough", "false"), ("structure", "B=pv,C=const,D=const,K=const")]),
        // C varying: the state regressor's rows do not lead the regression's,
        // so each share carries Z0 Z0ᵀ of its own.
        ("lpv-pbsid-opt", vec![("order", "4"), ("structure", "B=pv,C=pv,D=pv,K=pv"), ("regularisation", "tikhonov:gcv")]),
        // Bilinear: µ = [1; u] built from each record's inputs.
        ("lpv-pbsid-opt", vec![("order", "4"), ("bilinear", "true"), ("regularisation", "tikhonov:gcv")]),
    ] {
        println!("{method} {settings:?}");
        let p = params(method, &settings);
        let gcv = settings.contains(&("regularisation", "tikhonov:gcv")) && !settings.contains(&("bilinear", "true"));
        compare(&identify_summed(&recs, &p).unwrap(), &p, &recs, &v, if gcv { 1e-5 } else { 1e-10 });
    }
}

/// The shares merged as a tree (as a cluster's reduction may merge them)
/// and passed through bytes. The Gram matrices then differ from the
/// one-machine ones at rounding level (other sums in another order). With
/// a fixed λ the model follows to rounding: 1e-10. GCV's minimum is flat
/// (its λ is found to ~1e-10 decades of a function that rounding moves by
/// ~1e-16 relative), so rounding-level changes move λ by up to ~1e-5
/// relative and the outputs by ~1e-9 (5e-10 seen): checked to 1e-4 and
/// 1e-8. A merge in record order (what `identify_summed` and the Python
/// helper do) is the one machine's to the bit in its Grams.
#[test]
fn a_tree_of_merges_through_bytes_is_the_same_model() {
    let (recs, v) = records();
    for (reg, tol) in [("tikhonov:5", 1e-10), ("tikhonov:gcv", 1e-4)] {
        let p = params("lpv-pbsid-opt", &[("order", "4"), ("regularisation", reg)]);
        let through = |g: PartialGram| PartialGram::from_bytes(&g.to_bytes()).unwrap();
        let mut parts: Vec<PartialGram> = recs.iter().map(|r| through(PartialGram::of(r, &p).unwrap())).collect();
        while parts.len() > 1 {
            parts = parts
                .chunks(2)
                .map(|c| {
                    let mut a = c[0].clone();
                    if let Some(b) = c.get(1) {
                        a.merge(b).unwrap();
                    }
                    through(a)
                })
                .collect();
        }
        assert_eq!((parts[0].records(), parts[0].columns()), (8, 8 * (400 - 3 - 3 + 1)));
        let proj = SummedProjection::from_bytes(&parts[0].finish().unwrap().to_bytes()).unwrap();
        let n = proj.order();
        let ls = |f: &dyn Fn(&Dataset) -> PartialLeastSquares| {
            recs.iter().map(|r| PartialLeastSquares::from_bytes(&f(r).to_bytes()).unwrap()).reduce(|mut a, b| {
                a.merge(&b).unwrap();
                a
            })
        };
        let out = proj.output_equation(n, &ls(&|r| proj.output_part(r, n).unwrap()).unwrap()).unwrap();
        let out = lpvsid::identify::summed::OutputEquation::from_bytes(&out.to_bytes()).unwrap();
        let state = ls(&|r| proj.state_part(r, n, &out).unwrap()).unwrap();
        assert_eq!(state.records(), 8);
        println!("{reg}, merged as a tree:");
        compare(&proj.model(n, &out, &state).unwrap(), &p, &recs, &v, tol);
    }
}

#[test]
fn what_a_sum_cannot_do_is_refused_by_name() {
    let (recs, _) = records();
    let message = |p: &Params| PartialGram::of(&recs[0], p).unwrap_err().to_string();
    for (name, settings) in [
        ("scale", vec![("scale", "true")]),
        ("offsets", vec![("offsets", "estimate")]),
        ("refine", vec![("refine", "pem")]),
        ("regularisation", vec![("regularisation", "bpdn:cv")]),
        ("form", vec![("form", "kernel")]),
    ] {
        let e = message(&params("lpv-pbsid-opt", &settings));
        assert!(e.contains(&format!("`{name}`")) && e.contains("summed over records"), "{e}");
    }
    let e = message(&params("lti-pbsid-opt", &[]));
    assert!(e.contains("`method`") && e.contains("LPV methods"), "{e}");
    // Parts of two identifications do not merge: the message names the field.
    let mut a = PartialGram::of(&recs[0], &params("lpv-pbsid-opt", &[("order", "4")])).unwrap();
    let b = PartialGram::of(&recs[1], &params("lpv-pbsid-opt", &[("order", "3")])).unwrap();
    let e = a.merge(&b).unwrap_err().to_string();
    assert!(e.contains("order is 4 here and 3 there"), "{e}");
    // A record of other channels, a joined record, bytes of another kind.
    let p = params("lpv-pbsid-opt", &[("order", "4")]);
    let two = Dataset::join(&recs[..2]).unwrap();
    assert!(PartialGram::of(&two, &p).unwrap_err().to_string().contains("2 experiments"));
    let proj = PartialGram::of(&recs[0], &p).unwrap().finish().unwrap();
    let fewer = Dataset::new(recs[1].u().subrows(0, 1).to_owned(), recs[1].y().to_owned(), Some(recs[1].mu().to_owned())).unwrap();
    let e = proj.output_part(&fewer, 4).unwrap_err().to_string();
    assert!(e.contains("channels") && e.contains("(2, 3, 4)"), "{e}");
    let bytes = proj.to_bytes();
    let e = PartialGram::from_bytes(&bytes).unwrap_err().to_string();
    assert!(e.contains("not an lpvsid partial-gram"), "{e}");
    let e = SummedProjection::from_bytes(&bytes[..bytes.len() - 3]).unwrap_err().to_string();
    assert!(e.contains("end early"), "{e}");
    assert!(identify_summed(&[], &p).unwrap_err().to_string().contains("no records"));
}
