//! `splat bench`: ns per element-cycle of the FE kernels on a ~100k-element
//! impact and ns per particle-step of the SPH solver on a ~100k-particle
//! block, for each thread count, with peak memory and the machine.

use micro::FeModel;
use std::process::ExitCode;
use std::time::Instant;

/// CPU model name from /proc/cpuinfo.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// Resident memory now (VmRSS), bytes.
fn rss_bytes() -> u64 {
    nano::bench::proc_status_bytes("VmRSS")
}

/// Peak resident memory since the last reset (VmHWM), bytes.
use crate::output::summary::peak_rss_bytes as peak_bytes;

/// One benchmarked solver: FE (per element) or SPH (per particle).
enum Bench {
    Fe(Box<dyn FeModel>),
    Sph(Box<nano::model::SphModel>),
}

impl Bench {
    fn build(kind: &str, size: usize) -> Bench {
        match kind {
            "hex" => Bench::Fe(Box::new(micro::hex::bench_model(size))),
            "axi" => Bench::Fe(Box::new(micro::axi::bench_model(size))),
            _ => Bench::Sph(Box::new(nano::bench::bench_model(size))),
        }
    }

    /// Elements or particles the cost is divided by.
    fn zones(&self) -> usize {
        match self {
            Bench::Fe(m) => m.live_elements(),
            Bench::Sph(m) => m.live(),
        }
    }

    /// The model's own heap, buffer by buffer (SPH only).
    fn heap_breakdown(&self) -> Option<Vec<(&'static str, usize)>> {
        match self {
            Bench::Fe(_) => None,
            Bench::Sph(m) => Some(m.memory_breakdown()),
        }
    }

    fn step(&mut self) -> Result<(), String> {
        match self {
            Bench::Fe(m) => m.step().map_err(|e| e.to_string()),
            Bench::Sph(m) => m.step().map_err(|e| e.to_string()),
        }
    }
}

fn time_steps(model: &mut Bench, steps: u64) -> Result<f64, String> {
    for _ in 0..2 {
        model.step()?;
    }
    let t = Instant::now();
    for _ in 0..steps {
        model.step()?;
    }
    Ok(t.elapsed().as_secs_f64())
}

/// A kernel `splat bench` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kernel {
    /// 3D hexahedral FE impact.
    Hex,
    /// Axisymmetric quad FE impact.
    Axi,
    /// SPH block on a rigid wall.
    Sph,
}

/// Runs the benchmark; `size` is the target element (or particle) count.
pub fn bench(size: usize, steps: u64, threads: &[usize], kernels: &[Kernel]) -> ExitCode {
    println!(
        "machine: {} ({} logical CPUs)",
        cpu_model(),
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!(
        "{:<6} {:>9} {:>8} {:>7} {:>12} {:>12} {:>12}",
        "kernel", "zones", "threads", "steps", "ns/zone-step", "MiB (model)", "B/zone"
    );
    println!("zones are elements (hex, axi: ns per element-cycle) or particles (sph: ns per particle-step)");
    // The process's peak over every reset below.
    let mut process_peak = 0u64;
    for (kernel, kind) in [
        (Kernel::Hex, "hex"),
        (Kernel::Axi, "axi"),
        (Kernel::Sph, "sph"),
    ] {
        if !kernels.contains(&kernel) {
            continue;
        }
        // Build once (on the global pool), so the memory delta is this
        // model's alone. The figure reported is the resident size at its
        // peak while stepping (the neighbour lists and every per-step buffer
        // exist then; the scene builder's temporaries are gone): VmHWM,
        // reset after the build, less the resident size before the build.
        // Without a peak reset, the resident size after the timed steps.
        process_peak = process_peak.max(peak_bytes());
        nano::bench::reset_peak_memory();
        let before = rss_bytes();
        let mut model = Bench::build(kind, size);
        let built = rss_bytes().saturating_sub(before);
        let build_peak = peak_bytes().saturating_sub(before);
        process_peak = process_peak.max(peak_bytes());
        let can_reset = nano::bench::reset_peak_memory();
        let n = model.zones();
        let mut after = 0;
        let mut step_peak = 0;
        for &t in threads {
            // The global pool (which built the model) for its own thread
            // count: a second pool's threads would hold a second set of the
            // per-thread scratch, which no run has.
            let timed = if t == rayon::current_num_threads() {
                time_steps(&mut model, steps)
            } else {
                match rayon::ThreadPoolBuilder::new().num_threads(t).build() {
                    Ok(pool) => pool.install(|| time_steps(&mut model, steps)),
                    Err(e) => {
                        eprintln!("error: --threads {t}: {e}");
                        return ExitCode::from(2);
                    }
                }
            };
            match timed {
                Ok(wall) => {
                    after = rss_bytes().saturating_sub(before);
                    step_peak = if can_reset {
                        peak_bytes().saturating_sub(before)
                    } else {
                        after
                    };
                    let mem = step_peak.max(after);
                    let ns = wall * 1e9 / (steps as f64 * n as f64);
                    println!(
                        "{kind:<6} {n:>9} {t:>8} {steps:>7} {ns:>12.1} {:>12.1} {:>12.0}",
                        mem as f64 / 1048576.0,
                        mem as f64 / n as f64
                    );
                }
                Err(e) => {
                    eprintln!("error: {kind} benchmark failed: {e}");
                    return ExitCode::from(1);
                }
            }
        }
        let per = |b: u64| b as f64 / n.max(1) as f64;
        println!(
            "{kind} resident B/zone: after build {:.0} (build peak {:.0}), after the timed steps {:.0}, peak while stepping {}",
            per(built),
            per(build_peak),
            per(after),
            if can_reset {
                format!("{:.0}", per(step_peak))
            } else {
                "n/a (no peak reset)".into()
            }
        );
        if let Some(parts) = model.heap_breakdown() {
            let total: usize = parts.iter().map(|(_, b)| b).sum();
            println!(
                "{kind} model heap (capacity x element size): {:.0} B/zone, {:.1} MiB",
                per(total as u64),
                total as f64 / 1048576.0
            );
            for (name, bytes) in parts.iter().filter(|(_, b)| *b > 0) {
                println!("  {name:<28} {:>7.1} B/zone", per(*bytes as u64));
            }
        }
    }
    println!(
        "peak RSS {:.1} MiB",
        process_peak.max(peak_bytes()) as f64 / 1048576.0
    );
    ExitCode::SUCCESS
}
