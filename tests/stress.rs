//! Stability at the extremes (issue 6): the reduced `splat stress-test`
//! sweep on the seed's FE–FE and SPH–FE cases at CI resolution. Every run
//! must complete with energy error ≤ 2 % or stop with a named cause; a
//! silent NaN, a larger energy error, a crash or a hang fails the test.

mod common;
use common::*;

fn sweep(case_rel: &str, tag: &str, sets: &[&str]) {
    let out = out_dir(tag);
    let c = case(case_rel);
    let mut args = vec![
        "stress-test",
        c.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--reduced",
        "--timeout",
        "300",
        "--threads",
        "2",
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = splat(&args);
    let table = std::fs::read_to_string(out.join("stress.md")).unwrap_or_default();
    println!("{table}");
    assert!(
        o.status.success(),
        "{case_rel}: a run ended in a violation (tolerance: energy error ≤ 2 %, no NaN, no crash, no hang):\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let runs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stress.json")).unwrap()).unwrap();
    let n = runs.as_array().unwrap().len();
    assert!(
        n >= 6,
        "the reduced sweep should vary every factor, got {n} runs"
    );
    // The sweep must be able to fail: the classification is checked against
    // each run's own summary, not assumed.
    for r in runs.as_array().unwrap() {
        let v = r["verdict"].as_str().unwrap();
        assert_ne!(v, "violation", "{r}");
        if v == "complete" {
            assert!(r["energy_error"].as_f64().unwrap() <= 0.02, "{r}");
        }
        if v == "stopped" {
            assert!(
                !r["detail"].as_str().unwrap().is_empty(),
                "a stop must name its cause: {r}"
            );
        }
    }
}

#[test]
fn fe_fe_extremes_reduced() {
    sweep(
        "cases/seed/fe_fe_single_500.toml",
        "stress_fe",
        &[
            "particle.elements_across=16",
            "substrate.fine_size=\"1.25 um\"",
        ],
    );
}

#[test]
fn sph_fe_extremes_reduced() {
    sweep(
        "cases/verification/sph_wall_agglomerate_500.toml",
        "stress_sph",
        &[
            "agglomerate.primary_mean_diameter=\"4 um\"",
            "agglomerate.particles_across_primary=1",
            "end_time=\"20 ns\"",
        ],
    );
}

#[test]
fn stress_test_refuses_a_bad_timeout() {
    let c = case("cases/seed/fe_fe_single_500.toml");
    let out = out_dir("stress_bad");
    let o = splat(&[
        "stress-test",
        c.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--timeout",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--timeout"), "{e}");
}
