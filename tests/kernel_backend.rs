//! The kernel-backend contract, written once as a generic suite so every
//! backend (CPU f64 today, GPU next) runs the same cases with the same
//! tolerances against a direct evaluation of the entry formula.

use faer::Mat;
use lpvsid::cases::Verdult;
use lpvsid::kernel::{CpuBackend, FeedThrough, KernelBackend, KernelData, KernelSpec};

fn specs(size: usize) -> Vec<KernelSpec> {
    let base = KernelSpec { window: 3, col_shift: 0, const_u: false, const_y: false, c_factor: false, feedthrough: FeedThrough::None, size };
    vec![
        base,
        KernelSpec { feedthrough: FeedThrough::Constant, ..base },
        KernelSpec { c_factor: true, feedthrough: FeedThrough::Varying, const_y: true, ..base },
        KernelSpec { const_u: true, const_y: true, window: 4, ..base },
        KernelSpec { window: 2, col_shift: 1, ..base },
    ]
}

/// Relative tolerance of a backend against the f64 entry formula: `tol`
/// (f64: a few ulps of the largest entry; an f32 backend passes its own).
fn suite(backend: &dyn KernelBackend, tol: f64) {
    let data = KernelData::new(&Verdult::builtin().generate(240, Some(30.0), 4).unwrap().train);
    let size = 200;
    for spec in specs(size) {
        let direct = Mat::from_fn(size, size, |a, b| data.entry(&spec, a, b));
        let scale = direct.norm_max();
        let full = backend.full(&data, &spec).unwrap();
        assert!((&full - &direct).norm_max() <= tol * scale, "{}: full kernel {spec:?}", backend.name());
        if spec.is_symmetric() {
            assert!((&full - full.transpose()).norm_max() == 0.0, "symmetric kernels are mirrored exactly");
        }
        let block = backend.gram(&data, &spec, 10..60, 100..130).unwrap();
        assert!((&block - direct.as_ref().submatrix(10, 100, 50, 30)).norm_max() <= tol * scale, "rectangle {spec:?}");
        let rows = [3usize, 150, 7, 199];
        let sel = backend.gram_rows(&data, &spec, &rows, 0..size).unwrap();
        for (i, &r) in rows.iter().enumerate() {
            for b in 0..size {
                assert!((sel[(i, b)] - direct[(r, b)]).abs() <= tol * scale, "selected row {r}");
            }
        }
        let alpha = Mat::from_fn(3, size, |i, k| ((i * 31 + k * 17) % 13) as f64 / 13.0 - 0.5);
        let prod = backend.apply(&data, &spec, alpha.as_ref()).unwrap();
        let expect = &alpha * &direct;
        assert!((&prod - &expect).norm_max() <= tol * size as f64 * scale, "alpha·G {spec:?}");
    }
    // Out-of-range requests are errors, never truncated results.
    let spec = KernelSpec { size: 240, ..specs(240)[0] };
    assert!(backend.full(&data, &spec).is_err(), "a kernel reading past the data must fail");
    assert!(backend.gram(&data, &specs(size)[0], 0..10, 190..201).is_err());
    assert!(backend.gram_rows(&data, &specs(size)[0], &[200], 0..10).is_err());
}

#[test]
fn cpu_backend_contract() {
    // The CPU backend evaluates the same formula: only summation order in
    // α·G differs, hence ~1e-15 relative.
    suite(&CpuBackend, 1e-13);
}
