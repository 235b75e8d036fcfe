//! SPH checkpoint/restart and determinism through the CLI: an SPH seed case
//! killed with SIGKILL part-way after a checkpoint and resumed ends with
//! fields bitwise identical to an uninterrupted run; `--threads 1` and
//! `--threads 2` agree bitwise; `solver.erode_on_failure` reaches the SPH
//! solver.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// Seed state 2's SPH-only stand-in (the agglomerate on the Hertz wall) at a
/// resolution CI affords: 4 µm primaries, two SPH particles across each, so
/// both the SPH continuum inside primaries and the contacts between them act.
const CASE: &str = "cases/verification/sph_wall_agglomerate_500.toml";
const SETS: [&str; 4] = [
    "agglomerate.primary_mean_diameter=\"4 um\"",
    "agglomerate.particles_across_primary=2",
    "end_time=\"30 ns\"",
    "frames=5",
];

fn args(out: &Path, threads: usize, checkpoint: bool) -> Vec<String> {
    args_of(CASE, &SETS, out, threads, checkpoint)
}

fn args_of(
    case_rel: &str,
    sets: &[&str],
    out: &Path,
    threads: usize,
    checkpoint: bool,
) -> Vec<String> {
    let mut a: Vec<String> = vec![
        "run".into(),
        case(case_rel).display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--threads".into(),
        threads.to_string(),
        "--quiet".into(),
    ];
    if checkpoint {
        a.extend(["--checkpoint-every", "2 ns"].map(String::from));
    }
    for s in sets {
        a.push("--set".into());
        a.push(s.to_string());
    }
    a
}

/// summary.json, with the wall-clock figures dropped from the metrics (the
/// cost per particle-step and the coupling's time split: the only fields
/// that may differ between identical runs).
fn summary(dir: &Path) -> serde_json::Value {
    let mut s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    if let Some(m) = s["metrics"].as_object_mut() {
        m.retain(|k, _| {
            !k.starts_with("ns_per")
                && k != "coupling_overhead_fraction"
                && !(k.starts_with("coupling_") && k.ends_with("_s"))
        });
    }
    s
}

/// Names of the datasets that differ bitwise (and checks the counts match).
fn differing(a: &Path, b: &Path) -> (usize, Vec<String>) {
    let fa = frame_bits(&a.join("fields.h5"));
    let fb = frame_bits(&b.join("fields.h5"));
    assert_eq!(fa.len(), fb.len(), "dataset count differs");
    let d = fa
        .iter()
        .zip(&fb)
        .filter(|(x, y)| x.0 != y.0 || x.1 != y.1)
        .map(|(x, _)| x.0.clone())
        .collect();
    (fa.len(), d)
}

#[test]
fn sph_sigkill_then_resume_is_bitwise_identical() {
    sigkill_then_resume(CASE, &SETS, "restart_sph");
}

/// Seed state 2 on the FE substrate (the agglomerate as the SPH child of
/// the FE block), at the CI resolution of tests/state2_fe.rs.
#[test]
fn state2_on_fe_sigkill_then_resume_is_bitwise_identical() {
    sigkill_then_resume(
        "cases/seed/sph_fe_agglomerate_500.toml",
        &[
            "agglomerate.primary_mean_diameter=\"4 um\"",
            "agglomerate.particles_across_primary=2",
            "substrate.fine_size=\"2 um\"",
            "end_time=\"40 ns\"",
            "frames=4",
        ],
        "restart_state2",
    );
}

fn sigkill_then_resume(case_rel: &str, sets: &[&str], tag: &str) {
    let whole = out_dir(&format!("{tag}_whole"));
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args_of(case_rel, sets, &whole, 2, true))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    println!("uninterrupted run: {:.2} s", t0.elapsed().as_secs_f64());

    let cut = out_dir(&format!("{tag}_cut"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args_of(case_rel, sets, &cut, 2, true))
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let mut seen = std::collections::BTreeSet::new();
    loop {
        seen.extend(checkpoints(&cut));
        if seen.len() >= 2 || t0.elapsed() > Duration::from_secs(600) {
            break;
        }
        if let Some(st) = child.try_wait().unwrap() {
            panic!("the run finished ({st}) before it could be interrupted");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    send_signal(child.id(), 9);
    let st = child.wait().unwrap();
    println!("killed after {} checkpoints: {st}", seen.len());
    assert!(!st.success());
    assert!(
        !cut.join("fields.h5").exists(),
        "a killed run must not leave a complete-looking fields.h5"
    );
    assert_eq!(summary(&cut)["status"], "running");
    let o = splat(&[
        "run",
        "--resume",
        cut.to_str().unwrap(),
        "--threads",
        "2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (n, diff) = differing(&whole, &cut);
    let (sa, sb) = (summary(&whole), summary(&cut));
    println!(
        "{case_rel}: resume after SIGKILL: {n} datasets compared bitwise, {} differ {diff:?} (tol: none); \
         metrics identical = {}; particles {}, energy error {}",
        diff.len(),
        sa["metrics"] == sb["metrics"],
        sa["metrics"]["particles"],
        sa["energy"]["error_rel"]
    );
    assert!(diff.is_empty());
    assert_eq!(sa["metrics"], sb["metrics"]);
    assert!(
        checkpoints(&cut).is_empty(),
        "checkpoints removed on completion"
    );
}

#[test]
fn sph_one_and_two_threads_are_bitwise_identical() {
    let a = out_dir("sph_threads_1");
    let b = out_dir("sph_threads_2");
    for (dir, t) in [(&a, 1), (&b, 2)] {
        let o = Command::new(env!("CARGO_BIN_EXE_splat"))
            .args(args(dir, t, false))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (n, diff) = differing(&a, &b);
    let (sa, sb) = (summary(&a), summary(&b));
    println!(
        "{CASE} (coarse): {n} datasets compared bitwise between --threads 1 and 2, {} differ {diff:?} (tol: none); \
         metrics identical = {}",
        diff.len(),
        sa["metrics"] == sb["metrics"]
    );
    assert!(diff.is_empty());
    assert_eq!(sa["metrics"], sb["metrics"]);
}

#[test]
fn sph_case_reads_erode_on_failure() {
    // The switch is accepted for SPH cases and the run completes (the
    // erosion itself is tested in nano/tests/failure.rs).
    let out = out_dir("sph_erode_switch");
    let (o, s) = run_case(
        CASE,
        &out,
        2,
        &[
            SETS[0],
            SETS[1],
            "end_time=\"5 ns\"",
            "solver.erode_on_failure=true",
        ],
    );
    println!("status {} live {}", s["status"], s["metrics"]["particles"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(s["status"], "complete");
}
