//! Checkpoint and restart of a 3D (hex) run: the seed case as a quarter
//! model, killed with SIGKILL after its second checkpoint and resumed, ends
//! with fields, metrics and history bitwise identical to an uninterrupted run.

mod common;
use common::*;
use std::process::Command;
use std::time::{Duration, Instant};

const CASE: &str = "cases/seed/fe_fe_single_500.toml";
/// The quarter mesh of the seed test (`tests/seed_cases.rs`), run to 20 ns.
const SETS: [&str; 6] = [
    "geometry=\"quarter\"",
    "particle.elements_across=12",
    "substrate.fine_size=\"1.6 um\"",
    "substrate.half_width=\"40 um\"",
    "substrate.depth=\"40 um\"",
    "end_time=\"20 ns\"",
];

fn args(out: &std::path::Path) -> Vec<String> {
    let mut a: Vec<String> = vec![
        "run".into(),
        case(CASE).display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    a.extend(["--threads", "2", "--quiet", "--checkpoint-every", "4 ns"].map(String::from));
    for s in SETS {
        a.push("--set".into());
        a.push(s.into());
    }
    a
}

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn hex_sigkill_then_resume_is_bitwise_identical() {
    let whole = out_dir("restart_hex_whole");
    let o = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args(&whole))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // Kill the second run once it has written two checkpoints.
    let cut = out_dir("restart_hex_cut");
    let mut child = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args(&cut))
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let mut seen = std::collections::BTreeSet::new();
    while seen.len() < 2 && t0.elapsed() < Duration::from_secs(600) {
        seen.extend(checkpoints(&cut));
        if let Some(st) = child.try_wait().unwrap() {
            panic!("the run finished ({st}) before it could be killed");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    send_signal(child.id(), 9);
    let st = child.wait().unwrap();
    println!("killed after checkpoints {seen:?}: {st}");
    assert!(!st.success());
    assert!(!cut.join("fields.h5").exists());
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

    let a = fe_frame_bits(&whole.join("fields.h5"));
    let b = fe_frame_bits(&cut.join("fields.h5"));
    assert_eq!(a.len(), b.len(), "frame count differs");
    let differing: Vec<_> = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x.1 != y.1)
        .map(|(x, _)| x.0.clone())
        .collect();
    let values: usize = a.iter().map(|d| d.1.len()).sum();
    println!(
        "hex resume after SIGKILL: {} datasets ({values} values) compared bitwise, {} differ {:?} (tol 0)",
        a.len(),
        differing.len(),
        differing
    );
    assert!(differing.is_empty());
    let (sa, sb) = (summary(&whole), summary(&cut));
    println!("metrics: {}", sa["metrics"]);
    assert_eq!(sa["status"], "complete");
    assert_eq!(sb["status"], "complete");
    assert_eq!(sa["metrics"], sb["metrics"]);
    assert_eq!(sa["energy"], sb["energy"]);
    let ha = std::fs::read_to_string(whole.join("history.csv")).unwrap();
    let hb = std::fs::read_to_string(cut.join("history.csv")).unwrap();
    println!(
        "history.csv: {} rows, identical: {}",
        ha.lines().count(),
        ha == hb
    );
    assert_eq!(ha, hb);
    assert!(checkpoints(&cut).is_empty());
}
