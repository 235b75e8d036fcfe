//! Determinism and restart of coupled FE/SPH runs (issue 7) through the
//! CLI, on the CI-scale coupled case: `--threads 1` and `--threads 2` give
//! bitwise-identical fields.h5, handshake.h5 and metrics; a run killed with
//! SIGKILL after two checkpoints and resumed ends bitwise identical to an
//! uninterrupted one (fields, the whole handshake recording, metrics).

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const CASE: &str = "cases/coupled/fe_sph_small.toml";
const END: &str = "end_time=\"2.5 ns\"";

fn args(out: &Path, threads: usize, checkpoint: bool) -> Vec<String> {
    let mut a: Vec<String> = vec![
        "run".into(),
        case(CASE).display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--threads".into(),
        threads.to_string(),
        "--quiet".into(),
        "--set".into(),
        END.into(),
    ];
    if checkpoint {
        a.extend(["--checkpoint-every", "0.5 ns"].map(String::from));
    }
    a
}

fn checkpoints(dir: &Path) -> Vec<PathBuf> {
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

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// Every dataset under `g` (recursively), as raw bits, by path.
fn walk(g: &hdf5::Group, prefix: &str, out: &mut Vec<(String, Vec<u64>)>) {
    let mut names = g.member_names().unwrap();
    names.sort();
    for n in names {
        let path = format!("{prefix}/{n}");
        if let Ok(sub) = g.group(&n) {
            walk(&sub, &path, out);
            continue;
        }
        let d = g.dataset(&n).unwrap();
        let bits: Vec<u64> = match d.dtype().unwrap().size() {
            8 => d
                .read_raw::<f64>()
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect(),
            4 => d
                .read_raw::<u32>()
                .unwrap()
                .iter()
                .map(|&v| v as u64)
                .collect(),
            _ => d
                .read_raw::<u8>()
                .unwrap()
                .iter()
                .map(|&v| v as u64)
                .collect(),
        };
        out.push((path, bits));
    }
}

fn bits(path: &Path, group: &str) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(path).unwrap();
    let mut out = Vec::new();
    walk(&f.group(group).unwrap(), group, &mut out);
    out
}

/// (datasets compared, values compared, names of those that differ).
fn differing(a: &Path, b: &Path, file: &str, group: &str) -> (usize, usize, Vec<String>) {
    let fa = bits(&a.join(file), group);
    let fb = bits(&b.join(file), group);
    let names = |f: &[(String, Vec<u64>)]| f.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fa), names(&fb), "{file}: the datasets differ");
    let values = fa.iter().map(|x| x.1.len()).sum();
    let d = fa
        .iter()
        .zip(&fb)
        .filter(|(x, y)| x.1 != y.1)
        .map(|(x, _)| x.0.clone())
        .collect();
    (fa.len(), values, d)
}

/// summary.json metrics without the wall-clock split of the coupling.
fn metrics(dir: &Path) -> serde_json::Value {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let mut m = s["metrics"].clone();
    if let Some(m) = m.as_object_mut() {
        for k in [
            "coupling_overhead_fraction",
            "coupling_parent_s",
            "coupling_child_s",
            "coupling_mapping_s",
            "coupling_recording_s",
        ] {
            assert!(m.remove(k).is_some(), "{k} missing");
        }
    }
    m
}

/// Compare two finished coupled runs bitwise; prints and returns the
/// number of differing datasets.
fn compare(what: &str, a: &Path, b: &Path) -> usize {
    let (nf, vf, df) = differing(a, b, "fields.h5", "frames");
    let (nh, vh, dh) = differing(a, b, "handshake.h5", "/");
    let (ma, mb) = (metrics(a), metrics(b));
    println!(
        "{what}: fields.h5 {nf} datasets ({vf} values) compared bitwise, {} differ {df:?}; \
         handshake.h5 {nh} datasets ({vh} values), {} differ {dh:?} (tol: none); metrics identical = {} \
         ({} recording segments, max interface T {} K)",
        df.len(),
        dh.len(),
        ma == mb,
        ma["coupling_record_segments"],
        ma["subdomain.pole.max_interface_temperature_k"]
    );
    assert_eq!(ma, mb, "{what}: metrics differ");
    df.len() + dh.len()
}

fn no_segments_left(dir: &Path) -> bool {
    std::fs::read_dir(dir).unwrap().all(|e| {
        !e.unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with("handshake.seg-")
    })
}

#[test]
fn coupled_one_and_two_threads_are_bitwise_identical() {
    let a = out_dir("coupled_threads_1");
    let b = out_dir("coupled_threads_2");
    for (dir, t) in [(&a, 1), (&b, 2)] {
        let t0 = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_splat"))
            .args(args(dir, t, false))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        println!("--threads {t}: {:.1} s", t0.elapsed().as_secs_f64());
        assert!(
            no_segments_left(dir),
            "segment files left in {}",
            dir.display()
        );
    }
    assert_eq!(compare(&format!("{CASE} --threads 1 vs 2"), &a, &b), 0);
    let segs = metrics(&a)["coupling_record_segments"].as_f64().unwrap();
    assert!(
        segs >= 2.0,
        "the recording was written in {segs} segment(s)"
    );
}

#[test]
fn coupled_sigkill_then_resume_is_bitwise_identical() {
    let whole = out_dir("coupled_restart_whole");
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args(&whole, 2, true))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    println!("uninterrupted run: {:.2} s", t0.elapsed().as_secs_f64());

    let cut = out_dir("coupled_restart_cut");
    let mut child = Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(args(&cut, 2, true))
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let mut seen = std::collections::BTreeSet::new();
    loop {
        seen.extend(checkpoints(&cut));
        if seen.len() >= 2 || t0.elapsed() > Duration::from_secs(300) {
            break;
        }
        if let Some(st) = child.try_wait().unwrap() {
            panic!("the run finished ({st}) before it could be interrupted");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    unsafe { libc_kill(child.id() as i32, 9) };
    let st = child.wait().unwrap();
    println!(
        "killed after {} checkpoints ({:.2} s): {st}",
        seen.len(),
        t0.elapsed().as_secs_f64()
    );
    assert!(!st.success());
    assert!(
        !cut.join("fields.h5").exists() && !cut.join("handshake.h5").exists(),
        "a killed run must not leave complete-looking output"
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
    assert!(no_segments_left(&cut));
    assert!(
        checkpoints(&cut).is_empty(),
        "checkpoints removed on completion"
    );
    assert_eq!(
        compare(
            "coupled resume after SIGKILL vs uninterrupted",
            &whole,
            &cut
        ),
        0
    );
}
