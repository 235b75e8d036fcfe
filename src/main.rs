//! `splat`: multiscale simulation of metal particle deposition in thermal spraying.

mod bench;
mod case;
mod metrics;
mod output;
mod run;
mod scene;
mod units;
mod validate;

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
    },
    /// Validate a case and print its model plan.
    Check {
        case: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Benchmark the FE kernels: ns per element-cycle and peak memory.
    Bench {
        /// Target element count of the benchmark impact scene.
        #[arg(long, default_value_t = 100_000)]
        elements: usize,
        /// Steps to time per measurement.
        #[arg(long, default_value_t = 20)]
        steps: u64,
        /// Thread counts to measure.
        #[arg(long, value_delimiter = ',', default_values_t = vec![1, 2])]
        threads: Vec<usize>,
    },
}

fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn main() -> ExitCode {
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
        } => cmd_run(case.as_deref(), out, threads, &sets, !quiet),
        Command::Check { case, sets } => cmd_check(&case, &sets),
        Command::Bench {
            elements,
            steps,
            threads,
        } => bench::bench(elements, steps, &threads),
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

fn cmd_run(
    path: Option<&std::path::Path>,
    out: Option<PathBuf>,
    threads: usize,
    sets: &[String],
    progress: bool,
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
    let scene = match scene::build(&loaded) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    print_plan(&scene.plan);
    let opts = run::RunOptions {
        out: out.clone(),
        threads,
        progress,
    };
    match run::run(scene, &opts) {
        Ok(summary) => {
            println!(
                "status: complete, {} steps in {:.2} s ({:.1} ns per element-cycle, {} threads)",
                summary.cost.steps, summary.cost.wall_s, summary.cost.ns_per_element_cycle, threads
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
