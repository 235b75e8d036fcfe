//! Every seed case runs through the CLI to completion, at a resolution CI
//! can afford; the printed tables go in the issue notes.

mod common;
use common::*;

fn complete(case_rel: &str, tag: &str, sets: &[&str]) -> serde_json::Value {
    let out = out_dir(tag);
    let (o, s) = run_case(case_rel, &out, 2, sets);
    assert!(
        o.status.success(),
        "{case_rel} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(s["status"], "complete");
    s
}

const FE: &str = "cases/seed/fe_fe_single_500.toml";
const COARSE_AXI: [&str; 2] = [
    "particle.elements_across=20",
    "substrate.fine_size=\"1 um\"",
];

#[test]
fn fe_fe_velocity_sweep_axisymmetric() {
    println!("| v m/s | flattening | area ratio | compression | crater µm | max εp | mean εp | max T_int K | angle ° | rebound m/s | energy err |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut craters = Vec::new();
    for v in [300, 400, 500, 600, 700, 900] {
        let vel = format!("particle.velocity={v}");
        let mut sets: Vec<&str> = COARSE_AXI.to_vec();
        sets.push(&vel);
        let s = complete(FE, &format!("sweep_{v}"), &sets);
        let m = |k: &str| metric(&s, k);
        let err = s["energy"]["error_rel"].as_f64().unwrap();
        println!(
            "| {v} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {:.3} | {:.0} | {:.0} | {:.1} | {:.2e} |",
            m("flattening_ratio"),
            m("area_ratio"),
            m("compression_ratio"),
            m("crater_depth_m") * 1e6,
            m("max_plastic_strain"),
            m("mean_plastic_strain"),
            m("max_interface_temperature_k"),
            m("max_temperature_angle_deg"),
            m("rebound_velocity_m_s"),
            err
        );
        assert!(err <= 0.02, "energy error {err} at {v} m/s (tol 2e-2)");
        craters.push(m("crater_depth_m"));
    }
    // Deeper craters at higher speed: the one trend every impact code must show.
    // Over the whole range: where erosion opens the pole at 700–900 m/s the
    // crater floor is the particle's bottom (see `crater_depth_m`).
    assert!(
        craters.windows(2).all(|w| w[1] > w[0]),
        "crater depth not increasing with velocity over 300–900 m/s: {craters:?}"
    );
}

#[test]
fn fe_fe_single_quarter_3d() {
    let s = complete(
        FE,
        "seed_quarter",
        &[
            "geometry=\"quarter\"",
            "particle.elements_across=12",
            "substrate.fine_size=\"1.6 um\"",
            "substrate.half_width=\"40 um\"",
            "substrate.depth=\"40 um\"",
        ],
    );
    println!("quarter 3D 500 m/s: {}", s["metrics"]);
    // The hourglass share (≤ 5 %) is a verification-case criterion; at this
    // coarse impact mesh it is printed, and the energy balance is checked.
    let err = s["energy"]["error_rel"].as_f64().unwrap();
    println!(
        "quarter 3D: energy error {err:.3e} (tol 2e-2), hourglass/internal {}",
        s["energy"]["hourglass_over_internal"]
    );
    assert!(err <= 0.02);
}

#[test]
fn fe_fe_two_particles_half_3d() {
    let c = "cases/seed/fe_fe_two_particles_500.toml";
    let s = complete(
        c,
        "two_particles",
        &[
            "particle.elements_across=8",
            "substrate.fine_size=\"2.5 um\"",
            "end_time=\"70 ns\"",
        ],
    );
    println!("two particles: {}", s["metrics"]);
    assert!(s["energy"]["error_rel"].as_f64().unwrap() <= 0.03);
}

#[test]
fn fe_fe_table4_configuration_runs() {
    // The full Table 4 mesh is in the benchmark; CI runs it coarser and shorter.
    let c = "cases/seed/fe_fe_table4_500.toml";
    let check = splat(&["check", case(c).to_str().unwrap()]);
    assert!(check.status.success());
    let plan = String::from_utf8_lossy(&check.stdout);
    assert!(plan.contains("elements_particle"), "{plan}");
    let s = complete(
        c,
        "table4",
        &[
            "particle.elements_across=8",
            "substrate.fine_size=\"2.5 um\"",
            "end_time=\"10 ns\"",
        ],
    );
    println!("table4 (coarse, 10 ns): {}", s["cost"]);
}

#[test]
fn sph_fe_agglomerate_cases_run() {
    // Seed state 2 on the FE substrate: 4 µm primaries of two SPH particles
    // across (1 µm radius) on 2 µm substrate elements. Particles larger than
    // the elements they press on (the DEM limit of 4 µm primaries on the
    // case's 1 µm elements) span several facets and do not close the
    // energy balance (tests/state2_fe.rs).
    println!("| v m/s | area ratio | flattening | splash | rebound m/s | layer µm | crater µm | max εp | mean εp | substrate max εp | fragments | particles | energy err |");
    for (v, c) in [
        (300, "cases/seed/sph_fe_agglomerate_300.toml"),
        (400, "cases/seed/sph_fe_agglomerate_400.toml"),
        (500, "cases/seed/sph_fe_agglomerate_500.toml"),
        (700, "cases/seed/sph_fe_agglomerate_700.toml"),
    ] {
        let s = complete(
            c,
            &format!("sphfe_{v}"),
            &[
                "agglomerate.primary_mean_diameter=\"4 um\"",
                "agglomerate.particles_across_primary=2",
                "substrate.fine_size=\"2 um\"",
                "end_time=\"40 ns\"",
            ],
        );
        let m = |k: &str| metric(&s, k);
        let err = s["energy"]["error_rel"].as_f64().unwrap();
        println!(
            "| {v} | {:.3} | {:.3} | {:.3} | {:.1} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} | {:.0} | {err:.2e} |",
            m("area_ratio"),
            m("flattening_ratio"),
            m("splash_fraction"),
            m("rebound_velocity_m_s"),
            m("interface_layer_thickness_m") * 1e6,
            m("crater_depth_m") * 1e6,
            m("max_plastic_strain"),
            m("mean_plastic_strain"),
            m("substrate_max_plastic_strain"),
            m("fragment_count"),
            m("particles"),
        );
        assert!(err <= 0.02, "energy error {err} at {v} m/s (tol 2e-2)");
    }
}

#[test]
fn sph_sph_agglomerate_cases_run() {
    println!("| v m/s | area ratio | splash | rebound m/s | layer µm | max εp | mean εp | fragments | particles | energy err |");
    for (v, c) in [
        (400, "cases/seed/sph_sph_agglomerate_400.toml"),
        (500, "cases/seed/sph_sph_agglomerate_500.toml"),
        (700, "cases/seed/sph_sph_agglomerate_700.toml"),
    ] {
        let s = complete(
            c,
            &format!("sphsph_{v}"),
            &[
                "agglomerate.primary_mean_diameter=\"4 um\"",
                "agglomerate.particles_across_primary=1",
                "bed.primary_mean_diameter=\"4 um\"",
                "bed.particles_across_primary=1",
                "end_time=\"40 ns\"",
            ],
        );
        let m = |k: &str| metric(&s, k);
        println!(
            "| {v} | {:.3} | {:.3} | {:.1} | {:.3} | {:.3} | {:.3} | {:.0} | {:.0} | {:.2e} |",
            m("area_ratio"),
            m("splash_fraction"),
            m("rebound_velocity_m_s"),
            m("interface_layer_thickness_m") * 1e6,
            m("max_plastic_strain"),
            m("mean_plastic_strain"),
            m("fragment_count"),
            m("particles"),
            s["energy"]["error_rel"].as_f64().unwrap()
        );
    }
}

#[test]
fn default_case_is_the_seed_500_case() {
    // `splat run` with no case uses the built-in copy of cases/seed/fe_fe_single_500.toml.
    let builtin = include_str!("../cases/seed/fe_fe_single_500.toml");
    let on_disk = std::fs::read_to_string(case(FE)).unwrap();
    assert_eq!(builtin, on_disk);
    let out = out_dir("default_check");
    let o = splat(&[
        "run",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "end_time=\"2 ns\"",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["case"], "fe_fe_single_500");
}
