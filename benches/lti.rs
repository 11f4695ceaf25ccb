//! LTI PBSID / PBSIDopt end to end (projection + realisation) on the demo's
//! closed-loop system. Flop counts and the floor are in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion};
use lpvsid::cases::ClosedLoopLti;
use lpvsid::identify::Params;
use lpvsid::identify::{identify, Method, Order};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let case = ClosedLoopLti::builtin();
    for samples in [5_000, 20_000] {
        let exp = case.generate(samples, Some(20.0), 1).unwrap();
        for method in [Method::LtiPbsidOpt, Method::LtiPbsid] {
            let opts = Params::new(method, 10, 10).order(Order::Fixed(4));
            c.bench_function(&format!("{method} N={samples} p=f=10"), |b| b.iter(|| identify(black_box(&exp.train), &opts).unwrap()));
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
