//! Cost per particle-step of the 3D benchmark scene (run with --ignored).
//!
//! The machine is shared, so besides wall time this reports the process CPU
//! time per particle-step; CPU/threads is the wall time on idle cores.

/// utime + stime of this process, s (Linux /proc).
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit_once(')').map(|p| p.1).unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = 100.0;
    let u: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let k: f64 = f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    (u + k) / tick
}

#[test]
#[ignore]
fn bench_ns_per_particle_step() {
    let n_req: usize = std::env::var("NANO_BENCH_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let threads: usize = std::env::var("NANO_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let t0 = std::time::Instant::now();
        let mut m = nano::bench_model(n_req);
        let build = t0.elapsed().as_secs_f64();
        for _ in 0..5 {
            m.step().unwrap();
        }
        let steps: usize = std::env::var("NANO_BENCH_STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(40);
        let t1 = std::time::Instant::now();
        let c1 = cpu_seconds();
        for _ in 0..steps {
            m.step().unwrap();
        }
        let el = t1.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - c1;
        let n = m.len();
        let ns = el * 1e9 / (n as f64 * steps.max(1) as f64);
        let ns_cpu = cpu * 1e9 / (n as f64 * steps.max(1) as f64);
        let bytes = m.memory_bytes() as f64 / n as f64;
        println!(
            "bench: {n} particles, {threads} threads, {:.1} neighbours inside the support ({:.1} per list), {} list builds: wall {ns:.0} ns per particle-step, CPU {ns_cpu:.0} ns -> CPU/threads {:.0} ns (target <= 700), {bytes:.0} B per particle (target <= 1024), build {build:.2} s",
            m.neighbours_mean(),
            m.list_len_mean(),
            m.neighbour_builds(),
            ns_cpu / threads as f64
        );
    });
}
