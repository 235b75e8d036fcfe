//! Cost of one SPH step on the ~100k-particle benchmark scene
//! (`nano::bench_model`), plus a fingerprint of the final state so that a
//! change meant to be bitwise neutral can be checked.
//!
//! `cargo bench -p nano --bench sph_step`; environment: `NANO_BENCH_N`
//! (particles, 100000), `NANO_BENCH_THREADS` (comma list, "1,2"),
//! `NANO_BENCH_STEPS` (timed steps, 20), `NANO_BENCH_WARMUP` (5),
//! `NANO_BENCH_BLOCK` (particles per block of the pair passes; the default
//! if unset; the state does not depend on it).
//!
//! The machine may be shared, so besides wall time the process CPU time per
//! particle-step is printed; for a load-independent count run the binary
//! under `valgrind --tool=callgrind --toggle-collect='*SphModel>::step'`
//! (instructions of the warm-up plus timed steps; difference two step counts).

use std::time::Instant;

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// utime + stime of this process, s (Linux /proc; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit_once(')').map(|p| p.1).unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Resident memory now (VmRSS), bytes (Linux /proc; 0 elsewhere): the
/// growth over building the model is what `splat bench` reports per particle.
fn rss_bytes() -> u64 {
    nano::bench::proc_status_bytes("VmRSS")
}

/// FNV-1a over the bits of the state a step produces.
fn fingerprint(m: &nano::SphModel) -> u64 {
    let f = m.fields();
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    let mut eat = |v: f64| {
        for b in v.to_bits().to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for i in 0..f.positions.len() {
        f.positions[i].iter().for_each(|&c| eat(c));
        f.velocity[i].iter().for_each(|&c| eat(c));
        f.stress[i].iter().for_each(|&c| eat(c));
        eat(f.density[i]);
        eat(f.temperature[i]);
        eat(f.eps_p[i]);
    }
    eat(m.stable_dt());
    h
}

fn main() {
    let n_req: usize = env("NANO_BENCH_N", 100_000);
    let steps: usize = env("NANO_BENCH_STEPS", 20);
    let warmup: usize = env("NANO_BENCH_WARMUP", 5);
    let threads: String = env("NANO_BENCH_THREADS", "1,2".to_string());
    for t in threads
        .split(',')
        .filter_map(|s| s.trim().parse::<usize>().ok())
    {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .expect("thread pool");
        pool.install(|| {
            let rss0 = rss_bytes();
            let mut m = nano::bench_model(n_req);
            let rss = rss_bytes().saturating_sub(rss0) as f64 / m.len() as f64;
            if let Some(b) = std::env::var("NANO_BENCH_BLOCK")
                .ok()
                .and_then(|s| s.parse().ok())
            {
                m.set_pair_block(b);
            }
            for _ in 0..warmup {
                m.step().expect("warm-up step");
            }
            let builds0 = m.neighbour_builds();
            let (t0, c0) = (Instant::now(), cpu_seconds());
            for _ in 0..steps {
                m.step().expect("timed step");
            }
            let wall = t0.elapsed().as_secs_f64();
            let cpu = cpu_seconds() - c0;
            let ps = (m.len() * steps.max(1)) as f64;
            println!(
                "sph_step: {} particles, {t} threads, {steps} steps ({} list builds), {:.1} neighbours in support, {:.1} per list: wall {:.0} ns, CPU {:.0} ns (CPU/threads {:.0}) per particle-step; {:.0} B/particle ({rss:.0} B resident growth over the build); state {:016x}",
                m.len(),
                m.neighbour_builds() - builds0,
                m.neighbours_mean(),
                m.list_len_mean(),
                wall * 1e9 / ps,
                cpu * 1e9 / ps,
                cpu * 1e9 / ps / t as f64,
                m.memory_bytes() as f64 / m.len() as f64,
                fingerprint(&m),
            );
        });
    }
}
