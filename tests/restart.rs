//! Checkpoint and restart: a run killed with SIGKILL part-way and resumed
//! ends with fields bitwise identical to an uninterrupted run; SIGTERM
//! writes a checkpoint before exiting; a corrupt checkpoint is refused.

mod common;
use common::*;
use std::process::Command;
use std::time::{Duration, Instant};

const CASE: &str = "cases/seed/fe_fe_single_500.toml";
const SETS: [&str; 3] = [
    "particle.elements_across=24",
    "substrate.fine_size=\"0.83 um\"",
    "end_time=\"30 ns\"",
];

fn args(out: &std::path::Path) -> Vec<String> {
    let mut a: Vec<String> = vec![
        "run".into(),
        case(CASE).display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    a.extend(["--threads", "2", "--quiet", "--checkpoint-every", "3 ns"].map(String::from));
    for s in SETS {
        a.push("--set".into());
        a.push(s.into());
    }
    a
}

/// Start a run, wait for its `n`-th checkpoint, then send `signal`.
fn interrupt_after_checkpoints(
    out: &std::path::Path,
    n: usize,
    signal: i32,
) -> std::process::ExitStatus {
    let mut child = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args(out))
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let mut seen = std::collections::BTreeSet::new();
    loop {
        for c in checkpoints(out) {
            seen.insert(c);
        }
        if seen.len() >= n || t0.elapsed() > Duration::from_secs(600) {
            break;
        }
        if let Some(st) = child.try_wait().unwrap() {
            panic!("the run finished ({st}) before it could be interrupted");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    send_signal(child.id(), signal);
    child.wait().unwrap()
}

#[test]
fn sigkill_then_resume_is_bitwise_identical() {
    let whole = out_dir("restart_whole");
    let o = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args(&whole))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let cut = out_dir("restart_cut");
    let st = interrupt_after_checkpoints(&cut, 2, 9);
    println!("killed: {st}");
    assert!(!st.success());
    assert!(
        !cut.join("fields.h5").exists(),
        "a killed run must not leave a complete-looking fields.h5"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["status"], "running",
        "a killed run's summary stays marked incomplete"
    );
    let o = splat(&[
        "run",
        "--resume",
        cut.to_str().unwrap(),
        "--threads",
        "2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let a = fe_frame_bits(&whole.join("fields.h5"));
    let b = fe_frame_bits(&cut.join("fields.h5"));
    assert_eq!(a.len(), b.len(), "frame count differs");
    let differing: Vec<_> = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x.1 != y.1)
        .map(|(x, _)| x.0.clone())
        .collect();
    println!(
        "resume after SIGKILL: {} datasets compared bitwise, {} differ {:?}",
        a.len(),
        differing.len(),
        differing
    );
    assert!(differing.is_empty());
    let sa: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("summary.json")).unwrap())
            .unwrap();
    let sb: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("summary.json")).unwrap()).unwrap();
    assert_eq!(sa["metrics"], sb["metrics"]);
    assert!(
        checkpoints(&cut).is_empty(),
        "checkpoints are removed once the run completes"
    );
}

#[test]
fn sigterm_writes_a_checkpoint_and_keeps_two() {
    let out = out_dir("restart_term");
    let st = interrupt_after_checkpoints(&out, 3, 15);
    println!("terminated: {st:?}");
    assert_eq!(st.code(), Some(130));
    let c = checkpoints(&out);
    println!("checkpoints kept: {c:?}");
    assert!(!c.is_empty() && c.len() <= 2, "keeps the last two");
}

#[test]
fn corrupt_checkpoint_is_refused_with_exit_2() {
    let out = out_dir("restart_corrupt");
    let st = interrupt_after_checkpoints(&out, 1, 9);
    assert!(!st.success());
    for c in checkpoints(&out) {
        let bytes = std::fs::read(&c).unwrap();
        std::fs::write(&c, &bytes[..bytes.len() / 3]).unwrap();
    }
    let o = splat(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    println!("{stderr}");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr.contains("checkpoint") && !stderr.contains("panicked"));
}
