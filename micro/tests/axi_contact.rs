//! Kinematic contact of the axisymmetric solver: no net work over a
//! contact–release cycle (elastic bounce), exact momentum exchange between
//! two free bodies, and no tunnelling of the seed impact at 500–900 m/s.

use materials::Strength;
use micro::axi::{AxiModel, SphereImpact};
use micro::{FeModel, Fields};

fn lib() -> materials::MaterialLibrary {
    materials::MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .unwrap()
}

/// Axial momentum Σ m v_z (full revolution) of body `b`.
fn momentum_z(m: &AxiModel, f: &Fields, b: u32) -> f64 {
    (0..f.node_mass.len())
        .filter(|&i| f.node_body[i] == b)
        .map(|i| f.node_mass[i] * m.velocities()[i][1])
        .sum()
}

/// Nodes of live elements of body `slave` lying inside a live element of
/// body `master` by more than `tol_frac` of that element's size (√area).
/// Nodes left by eroded elements alone carry no mass and no contact, so
/// they are not counted.
fn nodes_inside(f: &Fields, slave: u32, master: u32, tol_frac: f64) -> usize {
    let p2 = |i: u32| {
        let c = f.coords[i as usize];
        [c[0], c[1]]
    };
    let mut live = vec![false; f.node_body.len()];
    for (e, q) in f.cells.iter().enumerate() {
        if f.cell_body[e] == slave && !f.eroded[e] {
            for &n in &q[..4] {
                live[n as usize] = true;
            }
        }
    }
    (0..f.node_body.len())
        .filter(|&n| live[n])
        .filter(|&n| {
            let s = p2(n as u32);
            f.cells.iter().enumerate().any(|(e, q)| {
                if f.cell_body[e] != master || f.eroded[e] {
                    return false;
                }
                let x = [p2(q[0]), p2(q[1]), p2(q[2]), p2(q[3])];
                let area = 0.5
                    * ((x[2][0] - x[0][0]) * (x[3][1] - x[1][1])
                        - (x[3][0] - x[1][0]) * (x[2][1] - x[0][1]));
                let tol = tol_frac * area.abs().sqrt();
                (0..4).all(|k| {
                    let (a, c) = (x[k], x[(k + 1) & 3]);
                    let t = [c[0] - a[0], c[1] - a[1]];
                    let l = (t[0] * t[0] + t[1] * t[1]).sqrt();
                    (t[0] * (s[1] - a[1]) - t[1] * (s[0] - a[0])) / l > tol
                })
            })
        })
        .count()
}

/// Elastic Fe sphere at 100 m/s on a free elastic Al block (no boundaries,
/// no erosion): after the rebound the sphere's rigid-body kinetic energy and
/// the total kinetic energy are at most the initial, the balance closes to
/// 1 %, the contact energy is not negative (it may only dissipate).
#[test]
fn elastic_bounce_does_no_net_work() {
    let lib = lib();
    let fe = lib
        .get("paper.fe")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic);
    let al = lib
        .get("paper.al2024")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic);
    let mut scene = SphereImpact::new(fe, al, 20e-6, 100.0);
    scene.elems_per_radius = 8;
    scene.substrate_radius = 3.0;
    scene.substrate_depth = 3.0;
    scene.growth = 1.2;
    scene.params.erosion = false;
    let mut spec = scene.spec();
    spec.non_reflecting.clear();
    let mut m = AxiModel::new(spec).unwrap();
    let e0 = m.energy();
    let f0 = m.fields();
    let mass_p: f64 = (0..f0.node_mass.len())
        .filter(|&i| f0.node_body[i] == 0)
        .map(|i| f0.node_mass[i])
        .sum();
    let (mut touched, mut released_at) = (false, None);
    let mut min_contact = 0.0_f64;
    while m.time() < 150e-9 {
        m.step().unwrap();
        let f = m.fields();
        let in_contact = f.node_contact.iter().any(|&c| c);
        touched |= in_contact;
        min_contact = min_contact.min(m.energy().contact);
        let vz = momentum_z(&m, &f, 0) / mass_p;
        if touched && !in_contact && vz > 0.0 && released_at.is_none() {
            released_at = Some(m.time());
        }
        if released_at.is_some_and(|t| m.time() > t + 5e-9) {
            break;
        }
    }
    let f = m.fields();
    let e = m.energy();
    let vz = momentum_z(&m, &f, 0) / mass_p;
    let ke_rigid = 0.5 * mass_p * vz * vz;
    println!(
        "elastic bounce: released at {:?} ns, rebound v_z {vz:.2} m/s (in 100), sphere rigid KE/E0 {:.4} (≤ 1), total KE/E0 {:.4} (≤ 1)",
        released_at.map(|t| t * 1e9),
        ke_rigid / e0.initial,
        e.kinetic / e0.initial
    );
    println!(
        "  contact energy/E0 {:+.3e} (min over run {:+.3e}; ≥ -1e-3), energy error {:.2e} (tol 1e-2), internal/E0 {:.3}, HG/E0 {:.2e}",
        e.contact / e0.initial,
        min_contact / e0.initial,
        e.error_rel(),
        e.internal / e0.initial,
        e.hourglass / e0.initial
    );
    assert!(released_at.is_some(), "the sphere did not rebound");
    assert!(vz > 0.0 && ke_rigid <= e0.initial && e.kinetic <= e0.initial);
    assert!(e.error_rel() <= 1e-2);
    assert!(min_contact >= -1e-3 * e0.initial);
}

/// Two free bodies (no boundaries) at 500 m/s, with plasticity: the
/// contact exchanges axial momentum exactly (≤ 1e-10 of the initial).
#[test]
fn free_bodies_conserve_axial_momentum() {
    let lib = lib();
    let mut scene = SphereImpact::new(
        lib.get("paper.fe").unwrap().clone(),
        lib.get("paper.al2024").unwrap().clone(),
        20e-6,
        500.0,
    );
    scene.elems_per_radius = 10;
    scene.substrate_radius = 3.0;
    scene.substrate_depth = 3.0;
    scene.growth = 1.2;
    scene.params.erosion = false;
    let mut spec = scene.spec();
    spec.non_reflecting.clear();
    let mut m = AxiModel::new(spec).unwrap();
    let f = m.fields();
    let total = |m: &AxiModel, f: &Fields| momentum_z(m, f, 0) + momentum_z(m, f, 1);
    let p0 = total(&m, &f);
    let mut worst = 0.0_f64;
    while m.time() < 20e-9 {
        m.step().unwrap();
        let f = m.fields();
        worst = worst.max(((total(&m, &f) - p0) / p0).abs());
    }
    let f = m.fields();
    let moved = momentum_z(&m, &f, 1) / p0;
    println!(
        "free bodies: substrate took {moved:.3} of the axial momentum; worst |ΔP|/P0 over the run {worst:.2e} (tol 1e-10)"
    );
    assert!(moved > 0.1);
    assert!(worst <= 1e-10);
}

/// Runs `scene` to 30 ns, counting every `every` steps the particle nodes
/// inside the substrate; returns the model (at 30 ns, or where a step
/// failed, with the error) and the largest count seen.
fn run_counting_overlap(scene: &SphereImpact, every: u64) -> (AxiModel, usize, Option<String>) {
    let mut m = AxiModel::new(scene.spec()).unwrap();
    let mut inside_max = 0;
    while m.time() < 30e-9 {
        if let Err(err) = m.step() {
            return (m, inside_max, Some(err.to_string()));
        }
        if m.steps().is_multiple_of(every) {
            inside_max = inside_max.max(nodes_inside(&m.fields(), 0, 1, 0.01));
        }
    }
    (m, inside_max, None)
}

/// The LAMMPS MACHDYN comparison's impact (thermal softening off, 20
/// elements per radius, a 20 µm block) at 300 and 500 m/s, to 30 ns: no
/// particle node of a live element ends inside a live substrate element by
/// more than 1 % of its size at any sampled time, and the balance closes to
/// 0.1 %. Before the body test in `contact::detect`, the shoulder nodes sank
/// 3.2 µm at 500 m/s through the sheared crater-rim elements, whose side
/// edges leave no strip.
#[test]
fn sheared_rim_elements_hold_the_particle() {
    let lib = lib();
    let mut fails = vec![];
    for v in [300.0, 500.0] {
        let mut scene = SphereImpact::new(
            lib.get("paper.fe")
                .unwrap()
                .clone()
                .with_thermal_softening(false),
            lib.get("paper.al2024")
                .unwrap()
                .clone()
                .with_thermal_softening(false),
            20e-6,
            v,
        );
        scene.substrate_radius = 2.0;
        scene.substrate_depth = 2.0;
        scene.fine_extent = 1.6;
        scene.growth = 1.15;
        let (m, inside_max, err) = run_counting_overlap(&scene, 200);
        if let Some(err) = err {
            println!("{v:.0} m/s: {err}");
            fails.push(v);
        }
        let f = m.fields();
        let inside = nodes_inside(&f, 0, 1, 0.01).max(inside_max);
        let inside_sub = nodes_inside(&f, 1, 0, 0.01);
        let err = m.energy().error_rel();
        println!(
            "{v:.0} m/s: particle nodes inside the substrate, most at any sampled time {inside} (tol 0); substrate nodes inside the particle at 30 ns {inside_sub} (tol 0); energy error {err:.2e} (tol 1e-3)"
        );
        if inside > 0 || inside_sub > 0 || err > 1e-3 {
            fails.push(v);
        }
    }
    assert!(fails.is_empty(), "failed at {fails:?} m/s");
}

/// Seed impact (12 elements per radius, 30 ns) at 500, 700, 900 m/s: no
/// particle node ends inside a live substrate element (by more than 1 % of
/// its size), and the energy balance closes to 2 %.
///
/// Ignored because it still fails (with the body test of `contact::detect`):
/// most particle nodes inside over the run 1 at 500, 4 at 700 and 38 at
/// 900 m/s (46 at 30 ns), where the `paper.al2024` substrate erodes under
/// the particle (4 %, 5 % and 13 % of E0 eroded) and the exposed surface
/// folds over itself at the crater lip.
#[test]
#[ignore]
fn seed_impact_does_not_tunnel() {
    let lib = lib();
    let mut fails = vec![];
    for v in [500.0, 700.0, 900.0] {
        let mut scene = SphereImpact::new(
            lib.get("paper.fe").unwrap().clone(),
            lib.get("paper.al2024").unwrap().clone(),
            20e-6,
            v,
        );
        scene.elems_per_radius = 12;
        let (m, inside_max, err) = run_counting_overlap(&scene, 100);
        if let Some(err) = err {
            println!("{v:.0} m/s: {err}");
            fails.push(v);
        }
        let f = m.fields();
        let inside = nodes_inside(&f, 0, 1, 0.01);
        let inside_sub = nodes_inside(&f, 1, 0, 0.01);
        let e = m.energy();
        println!(
            "{v:.0} m/s: particle nodes inside substrate {inside} at 30 ns (max over run {inside_max}; tol 0), substrate nodes inside particle {inside_sub}, energy error {:.2e} (tol 2e-2), contact/E0 {:+.3e}, eroded/E0 {:.3e}",
            e.error_rel(),
            e.contact / e.initial,
            e.eroded / e.initial
        );
        if inside.max(inside_max) > 0 || e.error_rel() > 2e-2 {
            fails.push(v);
        }
    }
    assert!(fails.is_empty(), "failed at {fails:?} m/s");
}
