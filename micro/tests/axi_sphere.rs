//! Smoke test of the impact scene: a 20 µm `paper.fe` sphere (500 K) at
//! 500 m/s on a graded `paper.al2024` substrate (300 K), frictionless
//! contact, non-reflecting side and base, to 40 ns.

use micro::axi::{AxiModel, SphereImpact};
use micro::FeModel;

#[test]
fn sphere_on_substrate_is_stable() {
    let lib = materials::MaterialLibrary::load_dir(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/materials"
    ))
    .unwrap();
    let fe = lib.get("paper.fe").unwrap().clone();
    let al = lib.get("paper.al2024").unwrap().clone();
    let mut scene = SphereImpact::new(fe, al, 20e-6, 500.0);
    scene.elems_per_radius = 16;
    let mut m = AxiModel::new(scene.spec()).unwrap();
    let r0 = 10e-6;
    println!("sphere on substrate: {} elements", m.live_elements());
    // The frictionless particle rebounds before 40 ns, so contact is
    // sampled over the run.
    let mut contact_max = 0;
    while m.time() < 40e-9 {
        m.step().unwrap();
        if m.steps().is_multiple_of(200) {
            let n = m.fields().node_contact.iter().filter(|&&c| c).count();
            contact_max = contact_max.max(n);
            let e = m.energy();
            println!("  t {:.1} ns  KE {:.3e} IE {:.3e} HG {:.3e} contact {:.3e} boundary {:.3e} eroded {:.3e} err {:.2e}",
                m.time() * 1e9, e.kinetic, e.internal, e.hourglass, e.contact, e.boundary, e.eroded, e.error_rel());
        }
    }
    let f = m.fields();
    let rmax = (0..f.coords.len())
        .filter(|&i| f.node_body[i] == 0)
        .fold(0.0_f64, |a, i| a.max(f.coords[i][0]));
    let ep_max = f.eps_p.iter().fold(0.0_f64, |a, &b| a.max(b));
    let t_max = f.temperature.iter().fold(0.0_f64, |a, &b| a.max(b));
    let in_contact = f.node_contact.iter().filter(|&&c| c).count();
    let e = m.energy();
    println!(
        "  t = {:.1} ns, {} steps, {} live elements",
        m.time() * 1e9,
        m.steps(),
        m.live_elements()
    );
    println!("  flattening r_max/R0 = {:.3}, max eps_p {ep_max:.3}, max T {t_max:.1} K, {in_contact} contact nodes at the end, {contact_max} at most (> 0)", rmax / r0);
    println!(
        "  energy error {:.2e} (tol 2e-2), hourglass/internal {:.2e}",
        e.error_rel(),
        e.hourglass_over_internal()
    );
    let eroded = f.eroded.iter().filter(|&&x| x).count();
    println!(
        "  eroded {eroded} elements: {:.3e} kg, {:.3e} J booked",
        m.eroded_mass(),
        e.eroded
    );
    assert!(eroded == 0 || (e.eroded > 0.0 && m.eroded_mass() > 0.0));
    assert!(e.error_rel() <= 0.02);
    assert!(rmax / r0 > 1.0 && rmax / r0 < 2.0);
    assert!(contact_max > 0);
}
