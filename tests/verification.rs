//! Every verification case runs through the CLI and meets the tolerances
//! stated in its `[[expect]]` table, with the energy balance closed.

mod common;
use common::*;

fn verify(case_rel: &str, sets: &[&str], tag: &str) -> serde_json::Value {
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

#[test]
fn elastic_wave_speed_3d() {
    let c = "cases/verification/elastic_wave.toml";
    let s = verify(c, &[], "wave3d");
    check_expectations(c, &s);
    check_energy(c, &s, 0.01);
}

#[test]
fn elastic_wave_speed_axisymmetric() {
    let c = "cases/verification/elastic_wave.toml";
    let s = verify(c, &["geometry=\"axisymmetric\""], "waveaxi");
    check_expectations(c, &s);
    check_energy(c, &s, 0.01);
}

#[test]
fn plate_impact_hydrodynamic_3d() {
    let c = "cases/verification/plate_impact_fe_fe.toml";
    let s = verify(c, &[], "plate3d");
    check_expectations(c, &s);
    check_energy(c, &s, 0.01);
}

#[test]
fn plate_impact_hydrodynamic_axisymmetric() {
    let c = "cases/verification/plate_impact_fe_fe.toml";
    let s = verify(c, &["geometry=\"axisymmetric\""], "plateaxi");
    check_expectations(c, &s);
    check_energy(c, &s, 0.01);
}

#[test]
fn plate_impact_with_strength_runs_and_reports() {
    // With JC strength the elastic precursor and the strength offset change the
    // plateau; report it next to the hydrodynamic reference (no tolerance claimed).
    let c = "cases/verification/plate_impact_fe_fe.toml";
    let s = verify(
        c,
        &[
            "flyer.strength=\"material\"",
            "target.strength=\"material\"",
        ],
        "platejc",
    );
    println!(
        "plate impact with JC strength: shock speed {:.1} m/s, plateau {:.3} GPa (hydrodynamic refs 4941.5 m/s, 9.70 GPa)",
        metric(&s, "shock_speed_m_s"),
        metric(&s, "peak_pressure_pa") / 1e9
    );
    check_energy(c, &s, 0.01);
    assert!(metric(&s, "peak_pressure_pa") > 9.0e9);
}

fn taylor(case_rel: &str, tag: &str) {
    let s = verify(case_rel, &[], tag);
    check_expectations(case_rel, &s);
    println!(
        "{case_rel}: max eps_p {:.3} (DynELA/Abaqus 1.78–1.84), max T {:.0} C (582–597 C)",
        metric(&s, "max_plastic_strain"),
        metric(&s, "max_temperature_k") - 273.15
    );
    check_energy(case_rel, &s, 0.01);
}

#[test]
fn taylor_bar_axisymmetric() {
    taylor("cases/verification/taylor_42crmo4_axi.toml", "tayloraxi");
}

#[test]
fn taylor_bar_3d_quarter() {
    taylor("cases/verification/taylor_42crmo4_3d.toml", "taylor3d");
}
