//! `splat`: multiscale simulation of metal particle deposition in thermal spraying.

use splat::{bench, case, converge, output, run, scene, stress, units};

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "splat",
    version,
    about = "Multiscale simulation of metal particle deposition in thermal spraying"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case (the built-in default case when none is given).
    Run {
        case: Option<PathBuf>,
        /// Output folder (default runs/<case name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (results are bitwise identical for any count).
        #[arg(long, default_value_t = default_threads())]
        threads: usize,
        /// Override a case value, e.g. --set particle.velocity=700.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Write a checkpoint every T of simulated time (e.g. "5 ns"); the last two are kept.
        #[arg(long, value_name = "T")]
        checkpoint_every: Option<String>,
        /// Continue the run in DIR from its newest valid checkpoint.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["case", "out", "sets"])]
        resume: Option<PathBuf>,
    },
    /// Validate a case and print its model plan.
    Check {
        case: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Run a case at N successive refinements: observed order, Richardson
    /// extrapolation and error against cost, per metric.
    Converge {
        case: PathBuf,
        /// Number of refinement levels (≥ 2; ≥ 3 for an observed order).
        #[arg(long, default_value_t = 3)]
        levels: usize,
        /// Refinement ratio between levels.
        #[arg(long, default_value_t = 2.0)]
        ratio: f64,
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, default_value_t = default_threads())]
        threads: usize,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Rerun SPH sub-domain K of a coupled run alone, driven by the
    /// handshake data it recorded (bitwise identical at --refine 1).
    Replay {
        run_dir: PathBuf,
        #[arg(long)]
        subdomain: usize,
        /// Refine the SPH spacing by this factor.
        #[arg(long, default_value_t = 1)]
        refine: usize,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = default_threads())]
        threads: usize,
    },
    /// Run a case at the extremes (velocity, T0, CFL, resolution, soft
    /// material), one factor at a time; exit 1 if any run ends in a silent
    /// NaN, an energy error above 2 %, a crash or a hang.
    StressTest {
        case: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// End points of each factor only (the CI sweep).
        #[arg(long)]
        reduced: bool,
        /// Wall-clock limit of one run, seconds; a run still going is a hang.
        #[arg(long, default_value_t = 900.0)]
        timeout: f64,
        #[arg(long, default_value_t = default_threads())]
        threads: usize,
        /// Overrides applied to every run (e.g. a coarse mesh).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Benchmark the kernels: FE ns per element-cycle, SPH ns per particle-step, and peak memory.
    Bench {
        /// Target element count of the FE impact scenes and particle count of the SPH block.
        #[arg(long, default_value_t = 100_000)]
        elements: usize,
        /// Steps to time per measurement.
        #[arg(long, default_value_t = 20)]
        steps: u64,
        /// Thread counts to measure.
        #[arg(long, value_delimiter = ',', default_values_t = vec![1, 2])]
        threads: Vec<usize>,
        /// Kernels to measure.
        #[arg(long, value_delimiter = ',', value_enum, default_values_t = vec![bench::Kernel::Hex, bench::Kernel::Axi, bench::Kernel::Sph])]
        kernels: Vec<bench::Kernel>,
    },
}

fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn main() -> ExitCode {
    // A closed pipe (`splat check CASE | head`) ends the program quietly, as
    // Unix tools do, instead of panicking in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal at start-up,
    // before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match cli.command {
        Command::Run {
            case,
            out,
            threads,
            sets,
            quiet,
            checkpoint_every,
            resume,
        } => {
            let every = match checkpoint_every.as_deref().map(parse_time).transpose() {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("error: --checkpoint-every: {e}");
                    return ExitCode::from(2);
                }
            };
            match resume {
                Some(dir) => cmd_resume(&dir, threads, !quiet),
                None => cmd_run(case.as_deref(), out, threads, &sets, !quiet, every),
            }
        }
        Command::Check { case, sets } => cmd_check(&case, &sets),
        Command::Converge {
            case,
            levels,
            ratio,
            out,
            threads,
            sets,
        } => {
            let loaded = match case::load_case(Some(&case), &sets) {
                Ok(l) => l,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let out = out.unwrap_or_else(|| converge::default_out(&loaded.case));
            match converge::converge(&loaded, Some(&case), &sets, levels, ratio, &out, threads) {
                Ok(study) => {
                    converge::print(&study);
                    println!("output: {}", out.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::StressTest {
            case,
            out,
            reduced,
            timeout,
            threads,
            sets,
        } => cmd_stress(&case, &out, reduced, timeout, threads, &sets),
        Command::Bench {
            elements,
            steps,
            threads,
            kernels,
        } => bench::bench(elements, steps, &threads, &kernels),
        Command::Replay {
            run_dir,
            subdomain,
            refine,
            out,
            threads,
        } => cmd_replay(&run_dir, subdomain, refine, &out, threads),
    }
}

fn cmd_replay(
    run_dir: &std::path::Path,
    k: usize,
    refine: usize,
    out: &std::path::Path,
    threads: usize,
) -> ExitCode {
    if let Err(e) = init_threads(threads) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    match splat::replay::replay(run_dir, k, refine, out) {
        Ok(r) => {
            println!(
                "replay of sub-domain {k} ('{}') at refine {}: {} windows, {} mismatched, max force difference {:.3e} (relative)",
                r.subdomain, r.refine, r.windows, r.mismatched_windows, r.max_force_rel
            );
            println!("output: {}", out.display());
            ExitCode::SUCCESS
        }
        Err(run::RunError::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn init_threads(threads: usize) -> Result<(), String> {
    if threads == 0 || threads > 1024 {
        return Err(format!(
            "--threads: {threads} is out of range; allowed: 1 to 1024"
        ));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|e| e.to_string())
}

/// What `--resume` needs to rebuild the same model: written as DIR/run.json.
#[derive(serde::Serialize, serde::Deserialize)]
struct RunMeta {
    case: Option<PathBuf>,
    sets: Vec<String>,
    checkpoint_every: Option<f64>,
}

fn parse_time(s: &str) -> Result<f64, String> {
    let v: units::Time = toml::from_str::<toml::Table>(&format!("t = {s}"))
        .or_else(|_| toml::from_str::<toml::Table>(&format!("t = \"{s}\"")))
        .map_err(|e| e.to_string())?
        .remove("t")
        .ok_or("no value")?
        .try_into()
        .map_err(|e: toml::de::Error| e.to_string())?;
    if v.0.is_finite() && v.0 > 0.0 {
        Ok(v.0)
    } else {
        Err(format!("{} s is out of range; allowed: > 0", v.0))
    }
}

fn report(
    result: Result<run::Ended, run::RunError>,
    out: &std::path::Path,
    threads: usize,
) -> ExitCode {
    match result {
        Ok(run::Ended::Complete(summary)) => {
            let rate = match summary.metrics.get("ns_per_particle_step") {
                Some(ns) => format!("{ns:.1} ns per particle-step"),
                None => format!(
                    "{:.1} ns per element-cycle",
                    summary.cost.ns_per_element_cycle
                ),
            };
            println!(
                "status: complete, {} steps in {:.2} s ({rate}, {threads} threads)",
                summary.cost.steps, summary.cost.wall_s
            );
            println!(
                "energy error {:.3e}, hourglass/internal {:.3e}",
                summary.energy.error_rel, summary.energy.hourglass_over_internal
            );
            for (k, v) in &summary.metrics {
                println!("  {k:<32} {v:.6e}");
            }
            println!("output: {}", out.display());
            ExitCode::SUCCESS
        }
        Ok(run::Ended::Interrupted { checkpoint }) => {
            eprintln!(
                "interrupted: checkpoint {} written; continue with `splat run --resume {}`",
                checkpoint.display(),
                out.display()
            );
            ExitCode::from(130)
        }
        Err(run::RunError::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn cmd_run(
    path: Option<&std::path::Path>,
    out: Option<PathBuf>,
    threads: usize,
    sets: &[String],
    progress: bool,
    checkpoint_every: Option<f64>,
) -> ExitCode {
    if let Err(e) = init_threads(threads) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let loaded = match case::load_case(path, sets) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&loaded.case.name));
    // A coupled run keeps a handle on its state for handshake.h5 and the
    // sub-domain metrics after the loop.
    let mut coupled = None;
    let built = if loaded.case.kind == case::Kind::Coupled {
        splat::coupled::build_scene(&loaded).map(|(s, h)| {
            coupled = Some(h);
            s
        })
    } else {
        scene::build(&loaded)
    };
    let scene = match built {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    print_plan(&scene.plan);
    if let Err(e) = run::prepare_out_dir(&out) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let meta = RunMeta {
        case: path.map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())),
        sets: sets.to_vec(),
        checkpoint_every,
    };
    let json = serde_json::to_string_pretty(&meta).unwrap_or_default();
    if let Err(e) = output::write_atomic(&out.join("run.json"), json.as_bytes()) {
        eprintln!(
            "error: {}: output folder cannot be written: {e}",
            out.display()
        );
        return ExitCode::from(2);
    }
    let opts = run::RunOptions {
        out: out.clone(),
        threads,
        progress,
        checkpoint_every,
        energy_error_limit: energy_limit(&loaded.case),
        step_budget: loaded
            .case
            .solver
            .step_budget
            .unwrap_or(splat::validate::DEFAULT_STEP_BUDGET),
    };
    let result = run::run(scene, &opts);
    let result = match &coupled {
        Some(h) => splat::coupled::finish(h, result, &out),
        None => result,
    };
    report(result, &out, threads)
}

fn cmd_resume(dir: &std::path::Path, threads: usize, progress: bool) -> ExitCode {
    if let Err(e) = init_threads(threads) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let meta_path = dir.join("run.json");
    let meta: RunMeta = match std::fs::read_to_string(&meta_path)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {}: cannot resume: {e}", meta_path.display());
            return ExitCode::from(2);
        }
    };
    let loaded = match case::load_case(meta.case.as_deref(), &meta.sets) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let scene = match scene::build(&loaded) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let opts = run::RunOptions {
        out: dir.to_path_buf(),
        threads,
        progress,
        checkpoint_every: meta.checkpoint_every,
        energy_error_limit: energy_limit(&loaded.case),
        step_budget: loaded
            .case
            .solver
            .step_budget
            .unwrap_or(splat::validate::DEFAULT_STEP_BUDGET),
    };
    report(run::resume(scene, &opts), dir, threads)
}

fn energy_limit(c: &case::Case) -> f64 {
    c.solver
        .energy_error_limit
        .unwrap_or(splat::validate::DEFAULT_ENERGY_ERROR_LIMIT)
}

fn print_plan(plan: &std::collections::BTreeMap<String, String>) {
    println!("model plan:");
    for (k, v) in plan {
        println!("  {k:<24} {v}");
    }
}

fn cmd_check(path: &std::path::Path, sets: &[String]) -> ExitCode {
    let loaded = match case::load_case(Some(path), sets) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    match scene::build(&loaded) {
        Ok(s) => {
            println!("{}: ok", path.display());
            print_plan(&s.plan);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn cmd_stress(
    case: &std::path::Path,
    out: &std::path::Path,
    reduced: bool,
    timeout: f64,
    threads: usize,
    sets: &[String],
) -> ExitCode {
    if !(timeout.is_finite() && timeout > 0.0) {
        eprintln!("error: --timeout: must be a positive number of seconds, got {timeout}");
        return ExitCode::from(2);
    }
    let loaded = match case::load_case(Some(case), sets) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let limit = std::time::Duration::from_secs_f64(timeout);
    match stress::stress_test(&loaded, case, sets, reduced, out, threads, limit) {
        Ok(results) => {
            let bad = results
                .iter()
                .filter(|o| o.verdict == stress::Verdict::Violation)
                .count();
            println!(
                "{} runs, {bad} violations; table: {}",
                results.len(),
                out.join("stress.md").display()
            );
            if bad == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
