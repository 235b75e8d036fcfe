//! Cost per element-cycle of the ~100k-element impact scene with 2 threads.
//! Run with `cargo test -p micro --release --test axi_bench -- --ignored --nocapture`.

use micro::axi::bench_model;
use micro::FeModel;
use std::time::Instant;

/// CPU time of this process (all threads), s, from /proc (Linux).
fn cpu_time() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

#[test]
#[ignore]
fn axi_ns_per_element_cycle() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let mut m = bench_model(100_000);
        let n = m.live_elements();
        for _ in 0..5 {
            m.step().unwrap();
        }
        let steps = 60;
        let t0 = Instant::now();
        let c0 = cpu_time();
        for _ in 0..steps {
            m.step().unwrap();
        }
        let ns = t0.elapsed().as_secs_f64() * 1e9 / (steps as f64 * n as f64);
        let cpu = (cpu_time() - c0) * 1e9 / (steps as f64 * n as f64);
        println!(
            "  CPU time {cpu:.1} ns per element-cycle (all threads): {:.1} ns with 2 threads on idle cores",
            cpu / 2.0
        );
        let per = |t: f64| t * 1e9 / ((steps + 5) as f64 * n as f64);
        let p = m.phase_times();
        println!("axi bench: {n} elements, {ns:.1} ns per element-cycle with 2 threads (target 60)");
        println!(
            "  phases (ns/element-cycle): external {:.1}, nodes {:.1}, elements {:.1}, gather {:.1}",
            per(p[0]), per(p[1]), per(p[2]), per(p[3])
        );
    });
}
