//! Step timing of the ~100k-element bench scenes without building the CLI:
//! `cargo run --release -p micro --example step_bench -- hex|axi ELEMENTS STEPS THREADS`.
//! Prints wall and process CPU time per element-cycle (CPU time is less
//! sensitive to other load on a shared machine). With STEPS = 0 only the
//! model is built, so `valgrind --tool=callgrind` runs with STEPS = N and 0
//! give instructions per element-cycle by difference.

use micro::FeModel;
use std::time::Instant;

/// User + system CPU time of the process, s (from /proc/self/stat).
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields 14 and 15 (utime, stime) are 11 and 12 after the ')'.
    (ticks(11) + ticks(12)) / 100.0
}

/// FNV-1a over the bits of the node and element fields: equal fingerprints
/// mean bitwise equal states (to check that a speed-up changed nothing).
fn fingerprint(f: &micro::Fields) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    let mut eat = |v: f64| {
        for b in v.to_bits().to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for p in f.coords.iter().chain(&f.velocity) {
        p.iter().for_each(|&c| eat(c));
    }
    for a in [
        &f.eps_p,
        &f.temperature,
        &f.pressure,
        &f.von_mises,
        &f.volume,
    ] {
        a.iter().for_each(|&c| eat(c));
    }
    h
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let kind = a.get(1).map_or("hex", |s| s.as_str()).to_string();
    let n: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let steps: u64 = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(20);
    let threads: usize = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let t = Instant::now();
        let mut hex = None;
        let mut axi = None;
        let model: &mut dyn FeModel = match kind.as_str() {
            "hex" => hex.insert(micro::hex::bench_model(n)),
            _ => axi.insert(micro::axi::bench_model(n)),
        };
        let build = t.elapsed().as_secs_f64();
        let ne = model.live_elements();
        if steps == 0 {
            println!("{kind}: {ne} elements, built in {build:.2} s");
            return;
        }
        for _ in 0..2 {
            model.step().unwrap();
        }
        let (t, c) = (Instant::now(), cpu_seconds());
        // Per-step wall times: on a loaded machine the fastest steps are the
        // best estimate of the unloaded speed.
        let mut each = Vec::with_capacity(steps as usize);
        for _ in 0..steps {
            let s = Instant::now();
            model.step().unwrap();
            each.push(s.elapsed().as_secs_f64());
        }
        let wall = t.elapsed().as_secs_f64();
        each.sort_by(f64::total_cmp);
        let cpu = cpu_seconds() - c;
        let per = 1e9 / (steps as f64 * ne as f64);
        println!(
            "{kind}: {ne} elements, {threads} threads, {steps} steps: {:.1} ns/el-cycle wall, {:.1} ns CPU (build {build:.2} s), energy {:?}",
            wall * per,
            cpu * per,
            model.energy()
        );
        let q = |f: f64| each[((each.len() - 1) as f64 * f) as usize] * 1e9 / ne as f64;
        println!(
            "per step (ns/el-cycle): min {:.1}, 10th percentile {:.1}, median {:.1}",
            q(0.0),
            q(0.1),
            q(0.5)
        );
        println!("state fingerprint {:016x}", fingerprint(&model.fields()));
        let ph = match (&hex, &axi) {
            (Some(h), _) => h.phase_seconds(),
            (_, Some(a)) => a.phase_times(),
            _ => [0.0; 4],
        };
        let total = (steps + 2) as f64 * ne as f64 * 1e-9;
        println!(
            "phases (ns/el-cycle, incl. warm-up): contact {:.1}, nodes {:.1}, elements {:.1}, rest {:.1}",
            ph[0] / total,
            ph[1] / total,
            ph[2] / total,
            ph[3] / total
        );
    });
}
