//! Elastic wave in a column in uniaxial strain (radial rollers on the axis
//! and the outer radius): the front travels at sqrt((K + 4G/3)/ρ).

use materials::Strength;
use micro::axi::{AxiMesh, AxiModel, AxiModelSpec, BodySpec, Line, PrescribedVelocity};
use micro::{FeModel, Params};

/// Time at which `v_z` of `node` first reaches `level` (linear interpolation).
fn crossing(times: &[f64], vz: &[f64], level: f64) -> f64 {
    for k in 1..vz.len() {
        if vz[k] <= level && vz[k - 1] > level {
            let s = (level - vz[k - 1]) / (vz[k] - vz[k - 1]);
            return times[k - 1] + s * (times[k] - times[k - 1]);
        }
    }
    f64::NAN
}

#[test]
fn elastic_wave_speed_in_uniaxial_strain() {
    let lib = materials::MaterialLibrary::load_dir(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/materials"
    ))
    .unwrap();
    let mat = lib
        .get("literature.crmo4_42")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic);
    let (h, nz, nr) = (50e-6, 400, 2);
    let len = h * nz as f64;
    let mesh = AxiMesh::rect(nr, nz, nr as f64 * h, 0.0, len);
    let top = mesh.nodes_on(1, len, 1e-12);
    let mut spec = AxiModelSpec::new(
        std::slice::from_ref(&mesh),
        vec![BodySpec {
            name: "column".into(),
            material: mat.clone(),
            velocity: [0.0; 2],
            temperature: 293.15,
        }],
    );
    spec.symmetry = vec![Line::R(nr as f64 * h)];
    let v_in = -1.0;
    spec.prescribed = vec![PrescribedVelocity {
        nodes: top,
        velocity: [0.0, v_in],
        until_time: f64::INFINITY,
    }];
    spec.params = Params::default();
    let mut m = AxiModel::new(spec).unwrap();
    // Stations 5 mm and 15 mm below the top, on the axis.
    let station = |z: f64| {
        mesh.nodes
            .iter()
            .position(|p| p[0] == 0.0 && (p[1] - z).abs() < 1e-9)
            .unwrap()
    };
    let (s1, s2) = (station(len - 5e-3), station(len - 15e-3));
    let (mut t, mut v1, mut v2) = (vec![], vec![], vec![]);
    while m.time() < 2.6e-6 {
        m.step().unwrap();
        t.push(m.time());
        v1.push(m.velocities()[s1][1]);
        v2.push(m.velocities()[s2][1]);
    }
    let (t1, t2) = (crossing(&t, &v1, 0.5 * v_in), crossing(&t, &v2, 0.5 * v_in));
    let c = 10e-3 / (t2 - t1);
    let k = mat.elastic.bulk;
    let g = mat.elastic.shear;
    let c_exact = ((k + 4.0 * g / 3.0) / mat.density).sqrt();
    let err = c / c_exact - 1.0;
    let e = m.energy();
    println!("elastic wave: c = {c:.1} m/s vs sqrt((K+4G/3)/rho) = {c_exact:.1} m/s, error {:.3} % (tol 1 %)", 100.0 * err);
    println!(
        "  energy error {:.2e} (with prescribed-velocity work {:.3e} J)",
        e.error_rel(),
        e.external_work
    );
    assert!(err.abs() <= 0.01);
    assert!(e.error_rel() <= 0.01);
}

/// A pulse leaving through a non-reflecting base: what stays in the column
/// after the pulse has passed is small (Lysmer dashpot, normal incidence).
#[test]
fn non_reflecting_base_absorbs_a_pulse() {
    let lib = materials::MaterialLibrary::load_dir(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/materials"
    ))
    .unwrap();
    let mat = lib
        .get("literature.crmo4_42")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic);
    let (h, nz, nr) = (50e-6, 200, 2);
    let len = h * nz as f64;
    let mesh = AxiMesh::rect(nr, nz, nr as f64 * h, 0.0, len);
    let top = mesh.nodes_on(1, len, 1e-12);
    let mut spec = AxiModelSpec::new(
        std::slice::from_ref(&mesh),
        vec![BodySpec {
            name: "column".into(),
            material: mat.clone(),
            velocity: [0.0; 2],
            temperature: 293.15,
        }],
    );
    spec.symmetry = vec![Line::R(nr as f64 * h)];
    spec.non_reflecting = vec![Line::Z(0.0)];
    // 0.3 µs pulse (about 36 elements long), then the top is free.
    spec.prescribed = vec![PrescribedVelocity {
        nodes: top,
        velocity: [0.0, -1.0],
        until_time: 0.3e-6,
    }];
    let mut m = AxiModel::new(spec).unwrap();
    let c = mat.wave_speed(mat.density, 0.0);
    let mut peak = 0.0_f64;
    while m.time() < 0.3e-6 + 2.0 * len / c {
        m.step().unwrap();
        let e = m.energy();
        peak = peak.max(e.kinetic + e.internal);
    }
    let e = m.energy();
    // What stays is the bulk-viscosity heat of the pulse fronts (internal
    // energy at rest); the wave itself must leave through the base.
    let absorbed = e.boundary / e.external_work;
    let ke_left = e.kinetic / peak;
    println!(
        "non-reflecting base: absorbed {:.2} % of the injected work (tol >= 90 %), kinetic energy left {:.1e} of peak (tol 1e-3), heat left {:.2} %, error {:.1e}",
        100.0 * absorbed,
        ke_left,
        100.0 * e.internal / e.external_work,
        e.error_rel()
    );
    assert!(absorbed >= 0.9);
    assert!(ke_left < 1e-3);
    assert!(e.error_rel() < 0.01);
}
