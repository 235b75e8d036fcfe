//! 3D Taylor bar (DynELA/Abaqus code-to-code benchmark, references.md §4):
//! quarter model, two symmetry planes, rigid frictionless wall at z = 0.

#![allow(clippy::needless_range_loop)]

use materials::MaterialLibrary;
use micro::hex::{cylinder, BodySpec, HexModel, HexModelSpec, Part, RigidWall, SymmetryPlane};
use micro::FeModel;

#[test]
fn taylor_bar_42crmo4_3d() {
    let lib = MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .unwrap();
    let mat = lib.get("literature.crmo4_42").unwrap().clone();
    let (r0, l0, v0) = (3.2e-3, 32.4e-3, 287.0);
    let mesh = cylinder(r0, l0, 6, 54, Part::Quarter);
    let ne = mesh.elems.len();
    let body = BodySpec {
        name: "bar".into(),
        material: mat,
        velocity: [0.0, 0.0, -v0],
        temperature: 293.15,
    };
    let mut spec = HexModelSpec::new(mesh, vec![0; ne], vec![body]);
    spec.symmetry = vec![
        SymmetryPlane {
            axis: 0,
            coord: 0.0,
        },
        SymmetryPlane {
            axis: 1,
            coord: 0.0,
        },
    ];
    spec.rigid_walls = vec![RigidWall {
        axis: 2,
        coord: 0.0,
        normal_sign: 1.0,
    }];
    let mut m = HexModel::new(spec).unwrap();
    let t0 = std::time::Instant::now();
    while m.time() < 80e-6 {
        m.step().unwrap();
    }
    let wall = t0.elapsed().as_secs_f64();
    let x = m.positions();
    // The bar may have lifted off the wall by 80 µs: measure from its foot.
    let z_min = x.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
    let length = x.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max) - z_min;
    let r_max = x
        .iter()
        .filter(|p| p[2] < z_min + 1e-6)
        .map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt())
        .fold(0.0, f64::max);
    let f = m.fields();
    let eps_max = f.eps_p.iter().cloned().fold(0.0, f64::max);
    let t_max = f.temperature.iter().cloned().fold(0.0, f64::max) - 273.15;
    let e = m.energy();
    let el = (length * 1e3 - 26.52).abs() / 26.52;
    let ed = (2.0 * r_max * 1e3 - 11.15).abs() / 11.15;
    println!(
        "Taylor bar 3D (quarter, {ne} elements, {} steps, {wall:.1} s, foot at z = {:.3} mm): L = {:.3} mm vs 26.52 ({:.2} %, tol 1 %), \
         D = {:.3} mm vs 11.15 ({:.2} %, tol 2 %); eps_p max {eps_max:.3} (DynELA/Abaqus 1.78–1.84); \
         T max {t_max:.0} °C (582–597); energy error {:.3} % (tol 1 %); hourglass/internal {:.2} % (tol 5 %)",
        m.steps(),
        z_min * 1e3,
        length * 1e3,
        100.0 * el,
        2.0 * r_max * 1e3,
        100.0 * ed,
        100.0 * e.error_rel(),
        100.0 * e.hourglass_over_internal()
    );
    assert!(el < 0.01);
    assert!(ed < 0.02);
    assert!(e.error_rel() < 0.01);
    assert!(e.hourglass_over_internal() < 0.05);
}
