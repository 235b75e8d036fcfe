//! Wave propagation in uniaxial strain: elastic wave speed and the
//! hydrodynamic plate-impact Hugoniot state.

#![allow(clippy::needless_range_loop)]

use materials::{Eos, MaterialLibrary, Strength};
use micro::hex::{box_mesh, BodySpec, HexModel, HexModelSpec, PrescribedVelocity, SymmetryPlane};
use micro::FeModel;

fn lib() -> MaterialLibrary {
    MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials")).unwrap()
}

/// Roller planes on the four sides of a column along z of section `w × w`.
fn rollers(w: f64) -> Vec<SymmetryPlane> {
    vec![
        SymmetryPlane {
            axis: 0,
            coord: 0.0,
        },
        SymmetryPlane { axis: 0, coord: w },
        SymmetryPlane {
            axis: 1,
            coord: 0.0,
        },
        SymmetryPlane { axis: 1, coord: w },
    ]
}

/// First time a sampled signal crosses `level` (linear interpolation).
fn crossing(series: &[(f64, f64)], level: f64) -> Option<f64> {
    series.windows(2).find_map(|w| {
        let ((t0, a), (t1, b)) = (w[0], w[1]);
        if (a - level) * (b - level) <= 0.0 && a != b {
            Some(t0 + (level - a) / (b - a) * (t1 - t0))
        } else {
            None
        }
    })
}

fn node_at(m: &HexModel, z: f64) -> usize {
    let x0 = m.initial_positions();
    (0..x0.len())
        .min_by(|&a, &b| {
            let da = x0[a][0].abs() + x0[a][1].abs() + (x0[a][2] - z).abs();
            let db = x0[b][0].abs() + x0[b][1].abs() + (x0[b][2] - z).abs();
            da.total_cmp(&db)
        })
        .unwrap()
}

#[test]
fn elastic_wave_speed() {
    let lib = lib();
    let mat = lib
        .get("literature.crmo4_42")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic);
    let (w, len, nz) = (0.5e-3, 0.1, 200);
    let mesh = box_mesh(1, 1, nz, [[0.0, w], [0.0, w], [0.0, len]]);
    let ne = mesh.elems.len();
    let driven = mesh.nodes_where(|p| p[2] == 0.0);
    let body = BodySpec {
        name: "column".into(),
        material: mat.clone(),
        velocity: [0.0; 3],
        temperature: 293.15,
    };
    let mut spec = HexModelSpec::new(mesh, vec![0; ne], vec![body]);
    spec.symmetry = rollers(w);
    spec.prescribed_velocity = vec![PrescribedVelocity {
        nodes: driven,
        velocity: [0.0, 0.0, 1.0],
        until: f64::INFINITY,
    }];
    let mut m = HexModel::new(spec).unwrap();
    let (z1, z2) = (0.25 * len, 0.75 * len);
    let (n1, n2) = (node_at(&m, z1), node_at(&m, z2));
    let c = (mat.elastic.p_wave_modulus() / mat.density).sqrt();
    let mut s1 = Vec::new();
    let mut s2 = Vec::new();
    while m.time() < 0.85 * len / c {
        m.step().unwrap();
        let t_half = m.time() - 0.5 * m.stable_dt().min(m.time());
        s1.push((t_half, m.velocities()[n1][2]));
        s2.push((t_half, m.velocities()[n2][2]));
    }
    let t1 = crossing(&s1, 0.5).unwrap();
    let t2 = crossing(&s2, 0.5).unwrap();
    let c_num = (z2 - z1) / (t2 - t1);
    let err = (c_num - c).abs() / c;
    let e = m.energy();
    println!(
        "elastic wave: c = {c_num:.1} m/s vs sqrt((K+4G/3)/rho) = {c:.1} m/s, error {:.3} % (tol 1 %); {} steps; energy error {:.2e}",
        100.0 * err,
        m.steps(),
        e.error_rel()
    );
    assert!(err < 0.01);
    assert!(e.error_rel() < 0.01);
}

struct PlateResult {
    us: f64,
    plateau: f64,
    energy_error: f64,
}

/// Symmetric Fe-on-Fe impact at 500 m/s in uniaxial strain: flyer z > 20 mm
/// moving −z, target z < 20 mm at rest, one mesh (the interface node starts
/// at the momentum-weighted 250 m/s).
fn plate_impact(strength: Option<Strength>) -> PlateResult {
    let lib = lib();
    let mut mat = lib.get("paper.fe").unwrap().clone();
    if let Some(s) = strength {
        mat = mat.with_strength(s);
    }
    let (w, zi, zt) = (0.1e-3, 20e-3, 30e-3);
    let nz = 300;
    let mesh = box_mesh(1, 1, nz, [[0.0, w], [0.0, w], [0.0, zt]]);
    let elem_body: Vec<u32> = (0..mesh.elems.len())
        .map(|e| u32::from(mesh.centroid(e)[2] > zi))
        .collect();
    let body = |name: &str, v: f64| BodySpec {
        name: name.into(),
        material: mat.clone(),
        velocity: [0.0, 0.0, v],
        temperature: 300.0,
    };
    let mut spec = HexModelSpec::new(
        mesh,
        elem_body,
        vec![body("target", 0.0), body("flyer", -500.0)],
    );
    spec.symmetry = rollers(w);
    let mut m = HexModel::new(spec).unwrap();
    let (d1, d2) = (5e-3, 15e-3);
    let (n1, n2) = (node_at(&m, zi - d1), node_at(&m, zi - d2));
    let mut s1 = Vec::new();
    let mut s2 = Vec::new();
    let t_end = 3.3e-6;
    while m.time() < t_end {
        m.step().unwrap();
        let t_half = m.time() - 0.5 * m.stable_dt();
        s1.push((t_half, m.velocities()[n1][2]));
        s2.push((t_half, m.velocities()[n2][2]));
    }
    let t1 = crossing(&s1, -125.0).unwrap();
    let t2 = crossing(&s2, -125.0).unwrap();
    let us = (d2 - d1) / (t2 - t1);
    // Plateau: mean pressure over target elements 2–12 mm behind the interface.
    let f = m.fields();
    let mut sum = 0.0;
    let mut cnt = 0.0;
    for (e, cell) in f.cells.iter().enumerate() {
        let zc: f64 = cell.iter().map(|&n| f.coords0[n as usize][2]).sum::<f64>() / 8.0;
        let depth = zi - zc;
        if (2e-3..12e-3).contains(&depth) {
            sum += f.pressure[e];
            cnt += 1.0;
        }
    }
    PlateResult {
        us,
        plateau: sum / cnt,
        energy_error: m.energy().error_rel(),
    }
}

#[test]
fn plate_impact_hydrodynamic_hugoniot() {
    let r = plate_impact(Some(Strength::Hydrodynamic));
    let lib = lib();
    let mg = match lib.get("paper.fe").unwrap().eos {
        Eos::MieGruneisen(mg) => mg,
        _ => unreachable!(),
    };
    let (_, _, p_rh) = mg.hugoniot(250.0);
    let us_rh = mg.c0 + mg.s1 * 250.0;
    let eu = (r.us - 4941.0).abs() / 4941.0;
    let ep = (r.plateau - 9.70e9).abs() / 9.70e9;
    println!(
        "plate impact (hydro) Fe/Fe 500 m/s: us = {:.1} m/s vs 4941 (RH {us_rh:.1}), error {:.2} % (tol 2 %); \
         plateau p = {:.3} GPa vs 9.70 (RH {:.3}), error {:.2} % (tol 2 %); energy error {:.3} % (tol 1 %)",
        r.us,
        100.0 * eu,
        r.plateau / 1e9,
        p_rh / 1e9,
        100.0 * ep,
        100.0 * r.energy_error
    );
    assert!(eu < 0.02);
    assert!(ep < 0.02);
    assert!(r.energy_error < 0.01);
}

#[test]
fn plate_impact_with_strength_reported() {
    let r = plate_impact(None);
    println!(
        "plate impact (JC strength) Fe/Fe 500 m/s: plastic wave us = {:.1} m/s, plateau p = {:.3} GPa, energy error {:.3} % (tol 1 %)",
        r.us,
        r.plateau / 1e9,
        100.0 * r.energy_error
    );
    assert!(r.us.is_finite() && r.plateau > 0.0);
    assert!(r.energy_error < 0.01);
}

/// A square pulse runs down a column into a non-reflecting (Lysmer) end:
/// almost all of its energy leaves through the boundary.
#[test]
fn non_reflecting_end_absorbs_pulse() {
    let lib = lib();
    let mat = lib
        .get("literature.crmo4_42")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic);
    let (w, len, nz) = (0.5e-3, 0.05, 100);
    let mesh = box_mesh(1, 1, nz, [[0.0, w], [0.0, w], [0.0, len]]);
    let ne = mesh.elems.len();
    let driven = mesh.nodes_where(|p| p[2] == 0.0);
    let far = mesh.faces_where(|p| p[2] == len);
    let body = BodySpec {
        name: "column".into(),
        material: mat.clone(),
        velocity: [0.0; 3],
        temperature: 293.15,
    };
    let mut spec = HexModelSpec::new(mesh, vec![0; ne], vec![body]);
    spec.symmetry = rollers(w);
    spec.non_reflecting = far;
    let t_pulse = 2e-6;
    spec.prescribed_velocity = vec![PrescribedVelocity {
        nodes: driven,
        velocity: [0.0, 0.0, 1.0],
        until: t_pulse,
    }];
    let mut m = HexModel::new(spec).unwrap();
    let c = (mat.elastic.p_wave_modulus() / mat.density).sqrt();
    let t_end = t_pulse + 1.3 * len / c;
    while m.time() < t_end {
        m.step().unwrap();
    }
    let e = m.energy();
    // Motion left in the column measures the reflection; the internal
    // energy left is mostly bulk-viscosity heat from the square fronts.
    let ke_left = e.kinetic / e.external_work;
    println!(
        "non-reflecting end: kinetic energy left {:.3} % of the pulse's (tol 1 %), internal left {:.2} %, \
         absorbed {:.2} %, energy error {:.2} % (tol 8 %: known O(dt) account error for a square front leaving through the dashpot)",
        100.0 * ke_left,
        100.0 * e.internal / e.external_work,
        100.0 * e.boundary / e.external_work,
        100.0 * e.error_rel()
    );
    assert!(ke_left < 0.01);
    assert!(e.boundary > 0.9 * e.external_work);
    assert!(e.error_rel() < 0.08);
}
