//! Kernel construction, CPU (1 and 2 threads) against GPU (f32, f64), for
//! N = 1000 … 8000, m = 4, r + l = 5 (Verdult's signals), p = 3 and 5; and
//! end-to-end identification on both backends. GPU rows run on whatever
//! adapter is present (lavapipe here; its name is printed) and are skipped
//! without one. Also the primal route's reduced regressor of §4.8.1 (p = 3,
//! 245 of 425 rows) over 10⁵ columns on one thread: its fill, block by
//! block as the Gram and Γ·K·Z0 take it, and the search for its dependent
//! rows. Flop counts are in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion};
use lpvsid::cases::Verdult;
use lpvsid::identify::LpvParams;
use lpvsid::identify::{Order, ParamGuard};
use lpvsid::kernel::gpu::{GpuBackend, GpuContext, Precision};
use lpvsid::kernel::{CpuBackend, FeedThrough, KernelBackend, KernelData, KernelSpec, PrimalLayout, PrimalSpec, Reduction};
use lpvsid::solve::Regularisation;
use std::hint::black_box;
use std::sync::Arc;

fn bench(c: &mut Criterion) {
    let case = Verdult::builtin();
    let gpu = GpuContext::new().ok().map(Arc::new);
    match &gpu {
        Some(ctx) => eprintln!("GPU adapter: {} (software: {}, f64: {})", ctx.adapter_name(), ctx.is_software(), ctx.supports_f64()),
        None => eprintln!("no GPU adapter: GPU rows skipped"),
    }
    let sizes: Vec<usize> = std::env::var("LPVSID_BENCH_N")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or(vec![1000, 2000, 4000, 8000]);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for &n in &sizes {
        let data = KernelData::new(&case.generate(n + 10, Some(40.0), 1).unwrap().train);
        for p in [3usize, 5] {
            let spec = KernelSpec {
                window: p,
                col_shift: 0,
                const_u: false,
                const_y: false,
                c_factor: false,
                feedthrough: FeedThrough::Constant,
                size: n,
            };
            let mut g = c.benchmark_group(format!("kernel N={n} p={p}"));
            g.sample_size(10);
            g.bench_function("cpu-f64 1 thread", |b| b.iter(|| one.install(|| CpuBackend.full(black_box(&data), &spec).unwrap())));
            g.bench_function("cpu-f64 2 threads", |b| b.iter(|| two.install(|| CpuBackend.full(black_box(&data), &spec).unwrap())));
            if let Some(ctx) = &gpu {
                for precision in [Precision::F32, Precision::F64] {
                    if precision == Precision::F64 && !ctx.supports_f64() {
                        continue;
                    }
                    let backend = GpuBackend::new(ctx.clone(), Some(precision)).unwrap();
                    g.bench_function(format!("gpu-{}", precision.name()), |b| b.iter(|| backend.full(black_box(&data), &spec).unwrap()));
                }
            }
            g.finish();
        }
    }
    // The reduced primal regressor: fill and search, one thread.
    {
        let n = 100_000;
        let data = KernelData::new(&case.generate(n, Some(40.0), 1).unwrap().train);
        let spec =
            PrimalSpec { window: 3, const_u: false, const_y: false, c_factor: false, feedthrough: FeedThrough::Constant, targets: true };
        let layout = PrimalLayout::new(&data, &spec, usize::MAX).unwrap();
        let reduction = Reduction::find(&data, &layout).unwrap().expect("§4.8.1's products are dependent");
        let block = 4096;
        let mut out = faer::Mat::<f64>::zeros(reduction.rows(), block);
        let mut g = c.benchmark_group(format!("reduced regressor N={n} p=3"));
        g.sample_size(10);
        g.bench_function("fill, 1 thread", |b| {
            b.iter(|| {
                for first in (0..n - layout.span - block).step_by(block) {
                    reduction.block_into_seq(black_box(&data), &layout, first, out.as_mut());
                }
            })
        });
        g.bench_function("dependent-row search, 1 thread", |b| {
            b.iter(|| one.install(|| Reduction::find(black_box(&data), &layout).unwrap()))
        });
        // The Gram of a study's run (995 columns, on the calling thread, as
        // a study runs it) and of the whole record (both threads, by groups).
        let par = faer::get_global_parallelism();
        faer::set_global_parallelism(faer::Par::Seq);
        g.bench_function("Gram of 995 columns, 1 thread", |b| {
            b.iter(|| one.install(|| reduction.gram_cpu(black_box(&data), &layout, 0..995).unwrap()))
        });
        faer::set_global_parallelism(par);
        g.bench_function("Gram of all columns, 2 threads", |b| {
            b.iter(|| two.install(|| reduction.gram_cpu(black_box(&data), &layout, 0..n - layout.span).unwrap()))
        });
        g.finish();
    }
    // End to end: kernel LPV-PBSIDopt, Tikhonov + GCV, Verdult N = 2000, p = f = 3.
    let exp = case.generate(2000, Some(40.0), 1).unwrap();
    let opts = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV);
    let mut g = c.benchmark_group("identify N=2000 p=f=3 tikhonov:gcv");
    g.sample_size(10);
    g.bench_function("cpu-f64", |b| {
        b.iter(|| opts.check().unwrap().bind(black_box(&exp.train)).unwrap().with_backend(&CpuBackend).identify().unwrap())
    });
    if let Some(ctx) = &gpu {
        let backend = GpuBackend::new(ctx.clone(), None).unwrap();
        g.bench_function(backend.name(), |b| {
            b.iter(|| opts.check().unwrap().bind(black_box(&exp.train)).unwrap().with_backend(&backend).identify().unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
