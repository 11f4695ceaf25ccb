//! The kernel-backend contract as one generic suite: every backend runs the
//! same cases with a tolerance that states its precision.

use faer::{Mat, MatRef};
use lpvsid::cases::Verdult;
use lpvsid::kernel::{FeedThrough, KernelBackend, KernelData, KernelSpec};

/// ‖a − b‖_F / ‖b‖_F.
pub fn rel(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    (a - b).norm_l2() / b.norm_l2()
}

/// Every structure combination the kernels can express (the u part with or
/// without its own-time factor, likewise y, with or without the output
/// equation's factor, each feed-through), at window 3, plus a longer window
/// and the shifted (PBSIDopt H) kernels.
pub fn all_specs(size: usize) -> Vec<KernelSpec> {
    let mut v = Vec::new();
    for const_u in [false, true] {
        for const_y in [false, true] {
            for c_factor in [false, true] {
                for feedthrough in [FeedThrough::None, FeedThrough::Constant, FeedThrough::Varying] {
                    v.push(KernelSpec { window: 3, col_shift: 0, const_u, const_y, c_factor, feedthrough, size });
                }
            }
        }
    }
    let base = v[0];
    v.push(KernelSpec { window: 5, ..base });
    v.push(KernelSpec { window: 2, col_shift: 1, ..base });
    v.push(KernelSpec { window: 1, col_shift: 2, const_u: true, ..base });
    v
}

/// Verdult data (m = 4, r = 2, l = 3): `samples` long.
pub fn data(samples: usize) -> KernelData {
    KernelData::new(&Verdult::builtin().generate(samples, Some(30.0), 4).unwrap().train)
}

/// Full kernels, rectangles, selected rows and α·G products of `backend`
/// against the f64 entry formula (the CPU reference), to relative
/// Frobenius `tol`; out-of-range requests must fail.
pub fn suite(backend: &dyn KernelBackend, tol: f64) {
    let d = data(260);
    let size = 200;
    let check = |what: &str, got: MatRef<'_, f64>, want: MatRef<'_, f64>, spec: &KernelSpec| {
        let e = rel(got, want);
        assert!(e <= tol, "{}: {what} of {spec:?}: relative Frobenius error {e:e} > {tol:e}", backend.name());
    };
    for spec in all_specs(size) {
        let direct = Mat::from_fn(size, size, |a, b| d.entry(&spec, a, b));
        let full = backend.full(&d, &spec).unwrap();
        check("full kernel", full.as_ref(), direct.as_ref(), &spec);
        let block = backend.gram(&d, &spec, 10..60, 100..130).unwrap();
        check("rectangle", block.as_ref(), direct.as_ref().submatrix(10, 100, 50, 30), &spec);
        let rows = [3usize, 150, 7, 199, 7];
        let sel = backend.gram_rows(&d, &spec, &rows, 20..size).unwrap();
        let want = Mat::from_fn(rows.len(), size - 20, |i, b| direct[(rows[i], 20 + b)]);
        check("selected rows", sel.as_ref(), want.as_ref(), &spec);
        let alpha = Mat::from_fn(11, size, |i, k| ((i * 31 + k * 17) % 13) as f64 / 13.0 - 0.5);
        let prod = backend.apply(&d, &spec, alpha.as_ref()).unwrap();
        check("alpha·G", prod.as_ref(), (&alpha * &direct).as_ref(), &spec);
    }
    let spec = all_specs(200)[0];
    assert!(backend.full(&d, &KernelSpec { size: 259, ..spec }).is_err(), "a kernel reading past the data must fail");
    assert!(backend.gram(&d, &spec, 0..10, 190..201).is_err());
    assert!(backend.gram_rows(&d, &spec, &[200], 0..10).is_err());
    assert!(backend.apply(&d, &spec, Mat::zeros(2, 199).as_ref()).is_err());
}
