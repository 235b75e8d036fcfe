//! Determinism across thread counts, failure reporting with the last good
//! state, and output that never looks complete when it is not.

mod common;
use common::*;
use std::path::Path;

fn assert_same_runs(case_rel: &str, sets: &[&str], tag: &str) {
    let a = out_dir(&format!("{tag}_t1"));
    let b = out_dir(&format!("{tag}_t2"));
    let (oa, sa) = run_case(case_rel, &a, 1, sets);
    let (ob, sb) = run_case(case_rel, &b, 2, sets);
    assert!(oa.status.success() && ob.status.success());
    let fa = frame_bits(&a.join("fields.h5"));
    let fb = frame_bits(&b.join("fields.h5"));
    assert_eq!(fa.len(), fb.len());
    let mut differing = 0;
    for ((na, va), (nb, vb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        if va != vb {
            differing += 1;
            println!("differs: {na}");
        }
    }
    println!(
        "{case_rel}: {} datasets compared bitwise between --threads 1 and 2, {differing} differ",
        fa.len()
    );
    assert_eq!(differing, 0);
    assert_eq!(
        sa["metrics"], sb["metrics"],
        "metrics differ between thread counts"
    );
}

#[test]
fn axisymmetric_impact_is_bitwise_identical_for_1_and_2_threads() {
    assert_same_runs(
        "cases/seed/fe_fe_single_500.toml",
        &[
            "particle.elements_across=16",
            "end_time=\"15 ns\"",
            "substrate.fine_size=\"1.25 um\"",
        ],
        "det_axi",
    );
}

#[test]
fn hex_impact_is_bitwise_identical_for_1_and_2_threads() {
    assert_same_runs(
        "cases/seed/fe_fe_single_500.toml",
        &[
            "geometry=\"quarter\"",
            "particle.elements_across=10",
            "end_time=\"10 ns\"",
            "substrate.fine_size=\"2 um\"",
            "substrate.half_width=\"30 um\"",
            "substrate.depth=\"30 um\"",
        ],
        "det_hex",
    );
}

#[test]
fn numerical_failure_names_element_time_and_keeps_last_good_state() {
    for geometry in ["axisymmetric", "quarter"] {
        let out = out_dir(&format!("fail_{geometry}"));
        let g = format!("geometry=\"{geometry}\"");
        let (o, s) = run_case(
            "cases/seed/fe_fe_single_500.toml",
            &out,
            2,
            &[
                &g,
                "solver.dt_safety=5.0",
                "particle.elements_across=10",
                "substrate.fine_size=\"2 um\"",
                "substrate.half_width=\"30 um\"",
                "substrate.depth=\"30 um\"",
            ],
        );
        let stderr = String::from_utf8_lossy(&o.stderr);
        println!("{geometry}: exit {:?}: {stderr}", o.status.code());
        assert_eq!(o.status.code(), Some(1), "a numerical failure exits 1");
        assert_eq!(s["status"], "failed");
        let reason = s["reason"].as_str().unwrap();
        assert!(
            reason.contains("element") || reason.contains("node"),
            "{reason}"
        );
        assert!(reason.contains("t = "), "{reason}");
        // The last good state is written, in a file marked failed.
        let h5 = out.join("fields.h5");
        assert!(h5.is_file() && !out.join("fields.h5.partial").exists());
        let f = hdf5::File::open(&h5).unwrap();
        let status: hdf5::types::VarLenUnicode = f.attr("status").unwrap().read_scalar().unwrap();
        assert_eq!(status.as_str(), "failed");
        let frames = f.group("frames").unwrap().member_names().unwrap();
        assert!(frames.len() >= 2, "initial and last good frames written");
        for fr in frames {
            let t = f
                .group("frames")
                .unwrap()
                .group(&fr)
                .unwrap()
                .dataset("temperature")
                .unwrap()
                .read_raw::<f64>()
                .unwrap();
            assert!(
                t.iter().all(|v| v.is_finite()),
                "frame {fr} holds non-finite values"
            );
        }
    }
}

#[test]
fn unwritable_output_folder_exits_2() {
    let (o, _) = run_case(
        "cases/verification/elastic_wave.toml",
        Path::new("/proc/splat-cannot-write"),
        1,
        &[],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr.contains("/proc/splat-cannot-write") && stderr.contains("output folder"),
        "{stderr}"
    );
}

/// The coarse seed case with one guard `setting` tightened: it must stop
/// with exit 1, status failed and the last good state written as a
/// finished fields.h5. Returns the summary.
fn stopped_by_a_guard(tag: &str, setting: &str) -> serde_json::Value {
    let out = out_dir(tag);
    let (o, s) = run_case(
        "cases/seed/fe_fe_single_500.toml",
        &out,
        2,
        &[
            setting,
            "particle.elements_across=10",
            "substrate.fine_size=\"2 um\"",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(s["status"], "failed");
    assert!(out.join("fields.h5").is_file() && !out.join("fields.h5.partial").exists());
    s
}

#[test]
fn energy_balance_guard_stops_an_unstable_run_with_its_cause() {
    // The guard itself: a limit far below the scheme's own error must stop
    // the run at once, with the cause and the time; the default (5 %) never
    // fires on the verification cases.
    let s = stopped_by_a_guard("energy_guard", "solver.energy_error_limit=1e-6");
    let reason = s["reason"].as_str().unwrap();
    println!("guard: {reason}");
    assert!(
        reason.contains("energy balance error") && reason.contains("t = "),
        "{reason}"
    );
    let err = s["energy"]["error_rel"].as_f64().unwrap();
    assert!(
        err > 1e-6 && err < 1e-2,
        "stopped at the first step past the limit: {err}"
    );
}

#[test]
fn progress_guard_stops_a_run_whose_step_has_shrunk() {
    // The guard itself: with a budget of 1.05 times the first step's
    // promise, the impact's own shrinking step (the particle compresses)
    // must stop the run at the end of a 500-step window, with the cause.
    // The default budget (50) never fires on the verification and seed
    // cases (the other tests).
    let s = stopped_by_a_guard("progress_guard", "solver.step_budget=1.05");
    let reason = s["reason"].as_str().unwrap();
    let steps = s["cost"]["steps"].as_u64().unwrap();
    println!("guard at step {steps} (expected a multiple of 500): {reason}");
    assert!(
        reason.contains("no progress") && reason.contains("solver.step_budget = 1.05"),
        "{reason}"
    );
    assert_eq!(steps % splat::run::PROGRESS_WINDOW, 0);
}
