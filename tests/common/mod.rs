//! Helpers shared by the CLI integration tests: run the real binary on a
//! real case file and read what it wrote.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn case(rel: &str) -> PathBuf {
    root().join(rel)
}

/// A fresh output folder under the target dir.
pub fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

pub fn splat(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args)
        .output()
        .expect("run splat");
    println!(
        "$ splat {}\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout)
    );
    eprintln!("{}", String::from_utf8_lossy(&out.stderr));
    out
}

/// Run a case and return its summary.json.
pub fn run_case(
    case_rel: &str,
    out: &Path,
    threads: usize,
    sets: &[&str],
) -> (Output, serde_json::Value) {
    let c = case(case_rel);
    let t = threads.to_string();
    let mut args = vec![
        "run",
        c.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--threads",
        &t,
        "--quiet",
    ];
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    let o = splat(&args);
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .map(|s| serde_json::from_str(&s).unwrap())
        .unwrap_or(serde_json::Value::Null);
    (o, summary)
}

pub fn metric(summary: &serde_json::Value, name: &str) -> f64 {
    summary["metrics"][name]
        .as_f64()
        .unwrap_or_else(|| panic!("metric {name} missing in {summary}"))
}

/// The case's `[[expect]]` entries: (metric, reference, rel_tol, note).
pub fn expectations(case_rel: &str) -> Vec<(String, f64, f64, String)> {
    let text = std::fs::read_to_string(case(case_rel)).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    doc.get("expect")
        .and_then(|e| e.as_array())
        .map(|a| {
            a.iter()
                .map(|e| {
                    (
                        e["metric"].as_str().unwrap().to_string(),
                        e["reference"].as_float().unwrap(),
                        e["rel_tol"].as_float().unwrap(),
                        e.get("note")
                            .and_then(|n| n.as_str())
                            .unwrap_or("")
                            .to_string(),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Check every expectation of a case against its summary, printing each.
pub fn check_expectations(case_rel: &str, summary: &serde_json::Value) {
    let exp = expectations(case_rel);
    assert!(!exp.is_empty(), "{case_rel} has no [[expect]] entries");
    let mut failed = Vec::new();
    for (m, reference, tol, note) in exp {
        let got = metric(summary, &m);
        let rel = (got - reference).abs() / reference.abs();
        println!("{case_rel}: {m} = {got:.6e}, reference {reference:.6e} ({note}), rel err {rel:.3e}, tol {tol:.1e}");
        if rel.is_nan() || rel > tol {
            failed.push(format!(
                "{m}: {got:.6e} vs {reference:.6e} (rel {rel:.3e} > {tol})"
            ));
        }
    }
    assert!(failed.is_empty(), "{case_rel}: {}", failed.join("; "));
}

/// Energy balance ≤ 1 % and hourglass ≤ 5 % of internal, printed.
pub fn check_energy(case_rel: &str, summary: &serde_json::Value, tol: f64) {
    let err = summary["energy"]["error_rel"].as_f64().unwrap();
    let hg = summary["energy"]["hourglass_over_internal"]
        .as_f64()
        .unwrap();
    println!("{case_rel}: energy error {err:.3e} (tol {tol:.0e}), hourglass/internal {hg:.3e} (tol 5e-2)");
    assert!(err <= tol, "{case_rel}: energy error {err}");
    assert!(hg <= 0.05, "{case_rel}: hourglass/internal {hg}");
}

/// The checkpoint files of a run folder (not their fields copies), oldest first.
pub fn checkpoints(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .map(|r| {
            r.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    let name = p.file_name().unwrap().to_string_lossy().to_string();
                    name.starts_with("checkpoint-")
                        && name.ends_with(".h5")
                        && !name.ends_with(".fields.h5")
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Send `signal` to process `pid` (SIGKILL 9, SIGTERM 15).
pub fn send_signal(pid: u32, signal: i32) {
    extern "C" {
        fn kill(pid: i32, sig: i32) -> i32;
    }
    // SAFETY: kill(2) on a child this test started.
    unsafe { kill(pid as i32, signal) };
}

/// The FE fields of every frame of a fields.h5, as raw bits.
pub fn fe_frame_bits(path: &Path) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(path).unwrap();
    let frames = f.group("frames").unwrap();
    let mut names = frames.member_names().unwrap();
    names.sort();
    let mut out = Vec::new();
    for fr in names {
        let g = frames.group(&fr).unwrap();
        for d in [
            "coords",
            "velocity",
            "eps_p",
            "temperature",
            "pressure",
            "damage",
        ] {
            let v = g.dataset(d).unwrap().read_raw::<f64>().unwrap();
            out.push((format!("{fr}/{d}"), v.iter().map(|x| x.to_bits()).collect()));
        }
    }
    out
}

/// Every dataset of every frame of a fields.h5, as raw bits (f64 bits;
/// smaller elements as their u8 values).
pub fn frame_bits(path: &Path) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(path).unwrap();
    let frames = f.group("frames").unwrap();
    let mut names = frames.member_names().unwrap();
    names.sort();
    let mut out = Vec::new();
    for fr in names {
        group_bits(&frames.group(&fr).unwrap(), &fr, &mut out);
    }
    out
}

/// The datasets of `g` and of its subgroups (a frame's `substrate`).
fn group_bits(g: &hdf5::Group, prefix: &str, out: &mut Vec<(String, Vec<u64>)>) {
    let mut ds = g.datasets().unwrap();
    ds.sort_by_key(|d| d.name());
    for data in ds {
        let bits: Vec<u64> = if data.dtype().unwrap().size() == 8 {
            data.read_raw::<f64>()
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect()
        } else {
            data.read_raw::<u8>()
                .unwrap()
                .iter()
                .map(|&v| v as u64)
                .collect()
        };
        let name = data.name();
        let leaf = name.rsplit('/').next().unwrap_or(&name);
        out.push((format!("{prefix}/{leaf}"), bits));
    }
    let mut groups = g.groups().unwrap();
    groups.sort_by_key(|s| s.name());
    for sub in groups {
        let name = sub.name();
        let leaf = name.rsplit('/').next().unwrap_or(&name).to_string();
        group_bits(&sub, &format!("{prefix}/{leaf}"), out);
    }
}
