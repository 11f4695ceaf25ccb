//! Kernel LPV-PBSIDopt on Verdult's benchmark (§4.8.1, p = f = 3): the
//! kernel build alone and the whole identification with Tikhonov + GCV.
//! Flop counts and floors are in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion};
use lpvsid::cases::Verdult;
use lpvsid::identify::LpvParams;
use lpvsid::identify::{identify, Order};
use lpvsid::kernel::{CpuBackend, KernelBackend, KernelData, KernelSpec};
use lpvsid::solve::Regularisation;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let case = Verdult::builtin();
    for n in [1000, 2000, 4000] {
        let exp = case.generate(n, Some(40.0), 1).unwrap();
        let data = KernelData::new(&exp.train);
        let spec = KernelSpec::varying(3, n - 5);
        c.bench_function(&format!("kernel G0 build cpu-f64 N={n} p=3"), |b| b.iter(|| CpuBackend.full(black_box(&data), &spec).unwrap()));
        if n <= 2000 {
            let opts = LpvParams::opt(3, 3).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV);
            c.bench_function(&format!("kernel lpv-pbsid-opt tikhonov:gcv N={n} p=f=3"), |b| {
                b.iter(|| identify(black_box(&exp.train), &opts).unwrap())
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
