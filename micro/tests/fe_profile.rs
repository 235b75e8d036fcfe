//! Per-phase cost of the ~100k-element benchmark scenes, for profiling (the
//! CPU time per element-cycle is less sensitive to a loaded machine than the
//! wall time). Ignored by default:
//! `FE_PROFILE_THREADS=1 FE_PROFILE_STEPS=40 cargo test -p micro --release --test fe_profile -- --ignored --nocapture`.

use micro::FeModel;
use std::time::Instant;

fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn env(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Times `steps` steps after a warm-up; returns (wall ns, CPU ns) per element-cycle.
fn time(m: &mut dyn FeModel, steps: usize) -> (f64, f64) {
    for _ in 0..5 {
        m.step().unwrap();
    }
    let n = m.live_elements() as f64;
    let (t0, c0) = (Instant::now(), cpu_seconds());
    for _ in 0..steps {
        m.step().unwrap();
    }
    let cycles = steps as f64 * n;
    (
        t0.elapsed().as_secs_f64() * 1e9 / cycles,
        (cpu_seconds() - c0) * 1e9 / cycles,
    )
}

#[test]
#[ignore]
fn profile_hex_and_axi() {
    let threads = env("FE_PROFILE_THREADS", 1);
    let steps = env("FE_PROFILE_STEPS", 40);
    let which = std::env::var("FE_PROFILE_KIND").unwrap_or_else(|_| "hex,axi".into());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        if which.contains("hex") {
            let mut m = micro::hex::bench_model(100_000);
            let ne = m.elements().len();
            let (wall, cpu) = time(&mut m, steps);
            let p = m.phase_seconds();
            let per = |t: f64| t * 1e9 / ((steps + 5) as f64 * ne as f64);
            println!(
                "hex {ne} elements, {threads} thread(s): {wall:.1} ns wall, {cpu:.1} ns CPU per element-cycle; \
                 phases (wall ns/el-cycle) contact {:.1}, nodes {:.1}, elements {:.1}, rest {:.1}; {} contact rebuilds",
                per(p[0]),
                per(p[1]),
                per(p[2]),
                per(p[3]),
                m.contact_rebuilds()
            );
        }
        if which.contains("axi") {
            let mut m = micro::axi::bench_model(100_000);
            let ne = m.live_elements();
            let (wall, cpu) = time(&mut m, steps);
            let p = m.phase_times();
            let per = |t: f64| t * 1e9 / ((steps + 5) as f64 * ne as f64);
            println!(
                "axi {ne} elements, {threads} thread(s): {wall:.1} ns wall, {cpu:.1} ns CPU per element-cycle; \
                 phases (wall ns/el-cycle) external {:.1}, nodes {:.1}, elements {:.1}, gather {:.1}",
                per(p[0]),
                per(p[1]),
                per(p[2]),
                per(p[3])
            );
        }
    });
}
