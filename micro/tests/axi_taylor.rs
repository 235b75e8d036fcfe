//! Taylor bar, axisymmetric 5 × 50: the DynELA / Abaqus benchmark
//! (references.md §4), 42CrMo4 at 287 m/s on a rigid frictionless wall.

use micro::axi::{taylor_bar, AxiModel};
use micro::{FeModel, Params};

#[test]
fn taylor_bar_42crmo4_matches_dynela() {
    let lib = materials::MaterialLibrary::load_dir(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/materials"
    ))
    .unwrap();
    let mat = lib.get("literature.crmo4_42").unwrap().clone();
    let spec = taylor_bar(
        mat,
        3.2e-3,
        32.4e-3,
        5,
        50,
        287.0,
        293.15,
        Params::default(),
    );
    let mut m = AxiModel::new(spec).unwrap();
    m.run_to(80e-6).unwrap();
    let x = m.positions();
    let zmax = x.iter().fold(f64::NEG_INFINITY, |a, p| a.max(p[1]));
    let zmin = x.iter().fold(f64::INFINITY, |a, p| a.min(p[1]));
    let rmax = x.iter().fold(0.0_f64, |a, p| a.max(p[0]));
    let f = m.fields();
    let ep = f.eps_p.iter().fold(0.0_f64, |a, &b| a.max(b));
    let tmax = f.temperature.iter().fold(0.0_f64, |a, &b| a.max(b));
    let e = m.energy();
    let len = (zmax - zmin) * 1e3;
    let dia = 2.0 * rmax * 1e3;
    println!(
        "Taylor bar 5x50 at t = {:.1} us ({} steps)",
        m.time() * 1e6,
        m.steps()
    );
    println!(
        "  final length {len:.3} mm (DynELA 26.52, tol 1 %: {:.2} %)",
        100.0 * (len / 26.52 - 1.0)
    );
    println!(
        "  final diameter {dia:.3} mm (DynELA 11.15, tol 2 %: {:.2} %)",
        100.0 * (dia / 11.15 - 1.0)
    );
    println!("  max eps_p {ep:.3} (DynELA 1.78, Abaqus 1.81)");
    println!("  max T {:.1} C (DynELA 582, Abaqus 591)", tmax - 273.15);
    println!(
        "  energy error {:.3e} (tol 1e-2); hourglass/internal {:.3e} (tol 5e-2)",
        e.error_rel(),
        e.hourglass_over_internal()
    );
    println!("  {e:?}");
    assert!((len / 26.52 - 1.0).abs() <= 0.01);
    assert!((dia / 11.15 - 1.0).abs() <= 0.02);
    assert!(e.error_rel() <= 0.01);
    assert!(e.hourglass_over_internal() <= 0.05);
}
