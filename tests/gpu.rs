//! The wgpu backend against the CPU f64 reference, on whatever Vulkan adapter
//! is present (Mesa's lavapipe in CI). With LPVSID_REQUIRE_GPU=1 (set by
//! .ci/run) a missing adapter fails these tests; otherwise they skip with a
//! printed reason.

mod common;

use common::backend_suite::{all_specs, data, rel, suite};
use lpvsid::cases::Verdult;
use lpvsid::identify::{identify, Order, ParamGuard};
use lpvsid::identify::{LpvParams, PeriodicParams, Variant};
use lpvsid::kernel::gpu::{GpuBackend, GpuContext, Precision};
use lpvsid::kernel::{CpuBackend, KernelBackend};
use lpvsid::score::vaf;
use lpvsid::solve::Regularisation;
use std::sync::{Arc, OnceLock};

fn required() -> bool {
    std::env::var("LPVSID_REQUIRE_GPU").is_ok_and(|v| v == "1")
}

/// A fresh context, or None (skip) when there is no adapter and none is required.
fn new_context() -> Option<Arc<GpuContext>> {
    match GpuContext::new() {
        Ok(c) => Some(Arc::new(c)),
        Err(e) if required() => panic!("LPVSID_REQUIRE_GPU=1 but {e}"),
        Err(e) => {
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}

/// One context shared by the tests that do not change its settings.
fn shared() -> Option<Arc<GpuContext>> {
    static CTX: OnceLock<Option<Arc<GpuContext>>> = OnceLock::new();
    CTX.get_or_init(new_context).clone()
}

fn f64_backend(ctx: &Arc<GpuContext>) -> Option<GpuBackend> {
    if !ctx.supports_f64() {
        assert!(!required() || !ctx.is_software(), "lavapipe exposes SHADER_F64; '{}' does not", ctx.adapter_name());
        eprintln!("skipping f64 GPU test: '{}' has no SHADER_F64", ctx.adapter_name());
        return None;
    }
    Some(GpuBackend::new(ctx.clone(), Some(Precision::F64)).unwrap())
}

/// f64 shaders perform the CPU's operations in the CPU's order: equal to
/// rounding (FMA contraction by the driver may change the last bit), so
/// 1e-13 relative Frobenius (the acceptance bound) is generous.
#[test]
fn gpu_f64_matches_cpu() {
    let Some(ctx) = shared() else { return };
    eprintln!("adapter: {} (software: {}, f64: {})", ctx.adapter_name(), ctx.is_software(), ctx.supports_f64());
    let Some(b) = f64_backend(&ctx) else { return };
    suite(&b, 1e-13);
}

/// f32 kernels: each entry sums ~3·(2+3+4) products of O(1) numbers, so the
/// relative error is a few f32 ulps (~1e-7); 1e-5 is the acceptance bound.
#[test]
fn gpu_f32_matches_cpu() {
    let Some(ctx) = shared() else { return };
    let b = GpuBackend::new(ctx, Some(Precision::F32)).unwrap();
    suite(&b, 1e-5);
}

/// The largest size the acceptance names (N = 2000) for every structure of
/// the full kernel, in both precisions.
#[test]
fn gpu_full_kernels_at_n_2000() {
    let Some(ctx) = shared() else { return };
    let d = data(2008);
    let specs = all_specs(2000);
    for precision in [Precision::F64, Precision::F32] {
        if precision == Precision::F64 && !ctx.supports_f64() {
            continue;
        }
        let gpu = GpuBackend::new(ctx.clone(), Some(precision)).unwrap();
        let tol = if precision == Precision::F64 { 1e-13 } else { 1e-5 };
        // Every (const_u, const_y, c_factor) combination with a varying D.
        for spec in specs.iter().filter(|s| s.window == 3 && s.feedthrough == lpvsid::kernel::FeedThrough::Varying) {
            let e = rel(gpu.full(&d, spec).unwrap().as_ref(), CpuBackend.full(&d, spec).unwrap().as_ref());
            assert!(e <= tol, "{precision:?} {spec:?}: {e:e}");
        }
    }
}

/// Outputs larger than the binding limit are computed in bands: force a
/// limit of 8 KiB (≈ 5 columns of 200 f64 rows per band) and compare.
#[test]
fn banding_assembles_the_whole_matrix() {
    let Some(ctx) = new_context() else { return };
    let precision = if ctx.supports_f64() { Precision::F64 } else { Precision::F32 };
    let tol = if precision == Precision::F64 { 1e-13 } else { 1e-5 };
    ctx.set_binding_limit(8 << 10);
    assert_eq!(ctx.binding_limit(), 8 << 10);
    let gpu = GpuBackend::new(ctx, Some(precision)).unwrap();
    let d = data(260);
    for spec in all_specs(200).into_iter().step_by(5) {
        let e = rel(gpu.full(&d, &spec).unwrap().as_ref(), CpuBackend.full(&d, &spec).unwrap().as_ref());
        assert!(e <= tol, "banded {spec:?}: {e:e}");
        let rows: Vec<usize> = (0..200).rev().step_by(3).collect();
        let got = gpu.gram_rows(&d, &spec, &rows, 0..200).unwrap();
        let want = CpuBackend.gram_rows(&d, &spec, &rows, 0..200).unwrap();
        assert!(rel(got.as_ref(), want.as_ref()) <= tol, "banded rows {spec:?}");
        let alpha = faer::Mat::from_fn(9, 200, |i, k| ((i + 3 * k) % 7) as f64 - 3.0);
        let got = gpu.apply(&d, &spec, alpha.as_ref()).unwrap();
        let want = CpuBackend.apply(&d, &spec, alpha.as_ref()).unwrap();
        assert!(rel(got.as_ref(), want.as_ref()) <= tol, "banded product {spec:?}");
    }
}

/// The caller's own device (through the wgpu that `lpvsid::kernel::gpu`
/// re-exports), or `None` with the reason printed when there is none.
fn own_device() -> Option<(lpvsid::kernel::gpu::wgpu::Device, lpvsid::kernel::gpu::wgpu::Queue, lpvsid::kernel::gpu::wgpu::AdapterInfo)> {
    use lpvsid::kernel::gpu::wgpu;
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())) {
        Ok(a) => a,
        Err(e) if required() => panic!("LPVSID_REQUIRE_GPU=1 but no adapter: {e}"),
        Err(e) => {
            eprintln!("skipping GPU test: no adapter ({e})");
            return None;
        }
    };
    let features = adapter.features() & wgpu::Features::SHADER_F64;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("the caller's device"),
        required_features: features,
        required_limits: adapter.limits(),
        ..Default::default()
    }))
    .unwrap();
    Some((device, queue, adapter.get_info()))
}

/// A device that fails under the backend (here: destroyed by its owner, as
/// a lost device is) gives an error, never a buffer of zeros and never a
/// panic; a context on a working device is unaffected. The failure comes
/// from the device itself, through a context made on it, not from a hook
/// in the backend.
#[test]
fn a_failing_device_is_an_error() {
    let Some((device, queue, info)) = own_device() else { return };
    let ctx = Arc::new(GpuContext::from_device(device.clone(), queue, info).unwrap());
    let gpu = GpuBackend::new(ctx.clone(), None).unwrap();
    let d = data(260);
    let spec = all_specs(200)[0];
    let good = gpu.full(&d, &spec).unwrap();
    assert!(good.norm_max() > 0.0);
    device.destroy();
    let err = gpu.full(&d, &spec).unwrap_err();
    eprintln!("{err}");
    assert!(matches!(err, lpvsid::Error::Gpu(_)) && err.to_string().contains("kernel"), "{err:?}");
    let Some(other) = shared() else { return };
    assert!(GpuBackend::new(other, None).unwrap().full(&d, &spec).is_ok(), "another context still works");
}

/// §4.8.1 through the GPU path gives the CPU path's model: VAF equal to
/// 0.1 points (the acceptance bound; f64 agrees to ~1e-10).
#[test]
fn verdult_identified_through_the_gpu_path() {
    let Some(ctx) = shared() else { return };
    let exp = Verdult::builtin().generate(1000, Some(40.0), 8).unwrap();
    let opts = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV);
    let score = |m: &lpvsid::LpvModel| vaf(exp.validation.y(), m.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
    let cpu = score(&identify(&exp.train, &opts).unwrap().model);
    for precision in [Precision::F64, Precision::F32] {
        if precision == Precision::F64 && !ctx.supports_f64() {
            continue;
        }
        let gpu = GpuBackend::new(ctx.clone(), Some(precision)).unwrap();
        let id = opts.check().unwrap().bind(&exp.train).unwrap().with_backend(&gpu).identify().unwrap();
        let v = score(&id.model);
        eprintln!("{}: VAF {v:?} (CPU {cpu:?})", gpu.name());
        for i in 0..3 {
            assert!((v[i] - cpu[i]).abs() <= 0.1, "{precision:?} output {}: {} vs CPU {}", i + 1, v[i], cpu[i]);
        }
        assert_eq!(id.model.method.as_ref().and_then(|m| m.backend.clone()), Some(gpu.name()));
    }
}

/// Products α·G over kernels larger than one product dispatch sums over
/// (1024 rows), at N = 2000 and 5000, f64 and f32.
#[test]
fn gpu_products_at_large_n() {
    let Some(ctx) = shared() else { return };
    let spec0 = all_specs(10)[1];
    for n in [2000usize, 5000] {
        let d = data(n + 10);
        let spec = lpvsid::kernel::KernelSpec { size: n, ..spec0 };
        let alpha = faer::Mat::from_fn(6, n, |i, k| ((i * 7 + k * 3) % 11) as f64 / 11.0 - 0.5);
        let want = CpuBackend.apply(&d, &spec, alpha.as_ref()).unwrap();
        for precision in [Precision::F64, Precision::F32] {
            if precision == Precision::F64 && !ctx.supports_f64() {
                continue;
            }
            let gpu = GpuBackend::new(ctx.clone(), Some(precision)).unwrap();
            let tol = if precision == Precision::F64 { 1e-13 } else { 1e-5 };
            let e = rel(gpu.apply(&d, &spec, alpha.as_ref()).unwrap().as_ref(), want.as_ref());
            assert!(e <= tol, "{precision:?} N = {n}: {e:e}");
        }
    }
}

/// Θ of Theorem 3.2 (running products of shifted scheduling Gram matrices)
/// on the device against the CPU reference, on the §3.8.2 scheduling
/// (π = 18 starts, depth f = 7): f64 to rounding (1e-13 relative Frobenius,
/// as for the other kernels); f32 to 1e-6 (each entry is a product of 7
/// two-term dot products: ~15 f32 roundings of 6e-8).
#[test]
fn gpu_theta_products_match_cpu() {
    let Some(ctx) = shared() else { return };
    let exp = lpvsid::cases::Mimo3::builtin().generate_with(lpvsid::cases::Mimo3Scheduling::Mu2, 18 * 40, Some(30.0), 3).unwrap();
    let data = lpvsid::kernel::KernelData::new(&exp.train);
    let starts: Vec<usize> = (7..25).collect();
    let cpu = CpuBackend.scheduling_products(&data, &starts, 7).unwrap();
    for (precision, tol) in [(Precision::F64, 1e-13), (Precision::F32, 1e-6)] {
        if precision == Precision::F64 && !ctx.supports_f64() {
            continue;
        }
        let gpu = GpuBackend::new(ctx.clone(), Some(precision)).unwrap().scheduling_products(&data, &starts, 7).unwrap();
        assert_eq!(gpu.len(), 7);
        for (j, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
            let e = rel(g.as_ref(), c.as_ref());
            assert!(e <= tol, "{precision:?} block {j}: relative error {e:e}");
        }
    }
    // Reading past the data is an error, not a wrong answer.
    assert!(GpuBackend::new(ctx, Some(Precision::F32)).unwrap().scheduling_products(&data, &[18 * 40 - 3], 7).is_err());
}

/// A periodic identification (§3.8.2, 100 periods) with Θ from the device
/// gives the CPU's canonical correlations: to 1e-9 with f64 shaders (Θ
/// equal to rounding, the CCA's conditioning at ν2 = 1e-4 amplifies it by
/// at most 1e4) and to 1e-5 with f32 ones (Θ to ~1e-7 relative through the
/// same CCA; measured 4e-8).
#[test]
fn periodic_identified_with_gpu_theta() {
    let Some(ctx) = shared() else { return };
    let exp = lpvsid::cases::Mimo3::builtin().generate_with(lpvsid::cases::Mimo3Scheduling::Mu2, 1800, Some(30.0), 4).unwrap();
    let opts = PeriodicParams::new(Variant::Pbsid, 7, 7).order(Order::Fixed(3)).period(18).nu2(1e-4).basis(lpvsid::identify::Basis::Cca);
    let cpu = identify(&exp.train, &opts).unwrap().periodic.unwrap().canonical_correlations;
    for (precision, tol) in [(Precision::F64, 1e-9), (Precision::F32, 1e-5)] {
        if precision == Precision::F64 && !ctx.supports_f64() {
            continue;
        }
        let gpu = GpuBackend::new(ctx.clone(), Some(precision)).unwrap();
        let id = opts.check().unwrap().bind(&exp.train).unwrap().with_backend(&gpu).identify().unwrap();
        // The model records that Θ was built on the device.
        assert_eq!(id.model.method.as_ref().and_then(|m| m.backend.clone()), Some(gpu.name()));
        let got = id.periodic.unwrap().canonical_correlations;
        eprintln!("{}: canonical correlations {got:?} (CPU {cpu:?})", gpu.name());
        for (g, c) in got.iter().zip(&cpu) {
            assert!((g - c).abs() <= tol, "{precision:?}: {got:?} vs CPU {cpu:?}");
        }
    }
}

/// The primal Gram Φ Φᵀ (augmented with the targets) on the device against
/// the CPU f64 reference, for every structure of appendix C's table, with and
/// without feed-through, over a column range that spans several dispatch
/// chunks and a ragged last chunk. Both sum the same products in f64 in a
/// different order (tiles of 16 and chunks of 1024 on the device, GEMM
/// blocks on the CPU): the difference is rounding of sums of Ñ ≈ 2500 terms,
/// ~Ñ·ε ≈ 5e-13 relative in the worst case, so 1e-12 (the acceptance bound)
/// holds it while any error in the row table gives O(1).
#[test]
fn gpu_primal_gram_matches_cpu() {
    use lpvsid::kernel::{primal_gram_cpu, FeedThrough, KernelData, PrimalLayout, PrimalSpec};
    let Some(ctx) = shared() else { return };
    let Some(b) = f64_backend(&ctx) else { return };
    let exp = Verdult::builtin().generate(2600, Some(40.0), 4).unwrap();
    let kd = KernelData::new(&exp.train);
    let mut checked = 0;
    for (const_u, const_y, c_factor) in [(false, false, false), (true, true, false), (false, true, true), (true, false, true)] {
        for feedthrough in [FeedThrough::None, FeedThrough::Constant, FeedThrough::Varying] {
            let spec = PrimalSpec { window: 2, const_u, const_y, c_factor, feedthrough, targets: true };
            let layout = PrimalLayout::new(&kd, &spec, usize::MAX).unwrap();
            let cols = 3..2590;
            let cpu = primal_gram_cpu(&kd, &layout, cols.clone()).unwrap();
            let gpu = b.primal_gram(&kd, &layout, cols).unwrap();
            let d = rel(cpu.as_ref(), gpu.as_ref());
            assert!(d <= 1e-12, "{spec:?}: relative difference {d:e}");
            checked += 1;
        }
    }
    assert_eq!(checked, 12);
}

/// A whole identification along the primal route with the device's Gram
/// matrices gives the CPU route's model: Γ·K·Z0 to 1e-7, and the same
/// validation VAF to 1e-6 points. The Gram agrees to ~1e-13. It is rank
/// deficient (the §4.8.1 scheduling's: rank 242 of 422 at N = 1000) and
/// goes through the tridiagonal GCV, whose residual
/// ‖Y‖² − c̃ᵀw − λ‖w‖² is about 1e-4 of ‖Y‖² at 40 dB. That cancellation
/// turns the Gram's difference into ~1e-9 of the GCV function and moves
/// GCV's λ by ~4e-7 (measured on lavapipe: 0.41652606 against 0.41652588).
/// The fixed-λ solve and the SVD then carry this into Γ·K·Z0 at ~1e-8
/// (measured 9.4e-9).
#[test]
fn gpu_primal_route_matches_cpu() {
    use lpvsid::identify::Form;
    let Some(ctx) = shared() else { return };
    let Some(b) = f64_backend(&ctx) else { return };
    let exp = Verdult::builtin().generate(3000, Some(40.0), 8).unwrap();
    let opts = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV).form(Form::Primal);
    let cpu = opts.check().unwrap().bind(&exp.train).unwrap().with_backend(&CpuBackend).project().unwrap();
    let gpu = opts.check().unwrap().bind(&exp.train).unwrap().with_backend(&b).project().unwrap();
    assert_eq!(gpu.route(), Some("primal"));
    let d = rel(cpu.gamma_k_z0(), gpu.gamma_k_z0());
    assert!(d < 1e-7, "Γ·K·Z0 relative difference {d:e}");
    let a = opts.check().unwrap().bind(&exp.train).unwrap().with_backend(&CpuBackend).identify().unwrap();
    let g = opts.check().unwrap().bind(&exp.train).unwrap().with_backend(&b).identify().unwrap();
    let va = vaf(exp.validation.y(), a.model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
    let vg = vaf(exp.validation.y(), g.model.simulate(&exp.validation, None).unwrap().as_ref()).unwrap();
    for (x, y) in va.iter().zip(&vg) {
        assert!((x - y).abs() < 1e-6, "VAF {x} vs {y}");
    }
}

/// A caller can bring its own device: a context made from a device the test
/// opens itself (through the wgpu that `lpvsid::kernel::gpu` re-exports) passes the
/// same contract suite as `GpuContext::new`'s.
#[test]
fn a_context_on_the_callers_own_device() {
    let Some((device, queue, info)) = own_device() else { return };
    let features = device.features() & lpvsid::kernel::gpu::wgpu::Features::SHADER_F64;
    let ctx = Arc::new(GpuContext::from_device(device, queue, info).unwrap());
    assert_eq!(ctx.supports_f64(), features.contains(lpvsid::kernel::gpu::wgpu::Features::SHADER_F64));
    let b = GpuBackend::new(ctx.clone(), Some(Precision::F32)).unwrap();
    suite(&b, 1e-5);
    if let Some(b) = f64_backend(&ctx) {
        suite(&b, 1e-13);
    }
}

/// Several experiments on the GPU: the kernel and primal routes see only
/// each experiment's windows through the same `Segmented` wrapper as the
/// CPU's, so Γ·K·Z0 agrees with the CPU f64 reference to f64 rounding of
/// the same sums (1e-9, as the primal route's test above; the kernel
/// route's solve squares the condition number, as tests/lpv_forms.rs argues).
#[test]
fn gpu_several_experiments_match_cpu() {
    use lpvsid::identify::Form;
    let Some(ctx) = shared() else { return };
    let Some(b) = f64_backend(&ctx) else { return };
    let train = Verdult::builtin().generate(1200, Some(40.0), 9).unwrap().train;
    let parts: Vec<lpvsid::Dataset> =
        [(0, 380), (430, 800), (837, 1200)].iter().map(|&(a, z)| train.samples_range(a..z).unwrap()).collect();
    let joined = lpvsid::Dataset::join(&parts).unwrap();
    for form in [Form::Kernel, Form::Primal] {
        let opts = LpvParams::opt(3, 3).order(Order::Fixed(4)).form(form);
        let cpu = opts.check().unwrap().bind(&joined).unwrap().with_backend(&CpuBackend).project().unwrap();
        let gpu = opts.check().unwrap().bind(&joined).unwrap().with_backend(&b).project().unwrap();
        assert_eq!(gpu.gamma_k_z0().ncols(), (380 - 5) + (370 - 5) + (363 - 5), "{form:?}: each experiment's own windows");
        let d = rel(cpu.gamma_k_z0(), gpu.gamma_k_z0());
        assert!(d < 1e-9, "{form:?}: Γ·K·Z0 relative difference {d:e}");
    }
}
