//! Criterion benchmarks of one explicit step on the ~100k-element impact
//! scenes (hex quarter model and axisymmetric quad), with 1 and 2 threads.
//! `splat bench` reports the same figures as ns per element-cycle.

use criterion::{criterion_group, criterion_main, Criterion};
use micro::FeModel;

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("fe_step_100k");
    group.sample_size(10);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut hex = micro::hex::bench_model(100_000);
        let n = hex.live_elements();
        group.bench_function(format!("hex_{n}_elements_{threads}_threads"), |b| {
            b.iter(|| pool.install(|| hex.step().unwrap()))
        });
        let mut axi = micro::axi::bench_model(100_000);
        let n = axi.live_elements();
        group.bench_function(format!("axi_{n}_elements_{threads}_threads"), |b| {
            b.iter(|| pool.install(|| axi.step().unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
