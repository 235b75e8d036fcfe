//! Contact, determinism and failure handling: two free bodies (cube on cube,
//! sphere on sphere), the sphere-on-block impact scene with 1 and 2 threads,
//! erosion, and a forced failure.

#![allow(clippy::needless_range_loop)]

use materials::{JcDamage, Material, MaterialLibrary, Strength};
use micro::hex::{
    box_mesh, hex_sphere, BodySpec, HexMesh, HexModel, HexModelSpec, ImpactScene, Part,
};
use micro::{FeModel, StepError};

fn lib() -> MaterialLibrary {
    MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials")).unwrap()
}

fn elastic() -> Material {
    lib()
        .get("literature.crmo4_42")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic)
}

fn two_bodies(a: &HexMesh, b: &HexMesh, va: [f64; 3], vb: [f64; 3]) -> HexModel {
    let (mesh, elem_body) = HexMesh::merge(&[a, b]);
    let body = |name: &str, v: [f64; 3]| BodySpec {
        name: name.into(),
        material: elastic(),
        velocity: v,
        temperature: 293.15,
    };
    let mut spec = HexModelSpec::new(mesh, elem_body, vec![body("a", va), body("b", vb)]);
    spec.contact = vec![(0, 1)];
    HexModel::new(spec).unwrap()
}

/// Runs to `t_end`; returns (worst relative momentum drift, max energy error,
/// peak contact node count).
fn run_free(m: &mut HexModel, t_end: f64) -> (f64, f64, usize) {
    let p0 = m.momentum();
    // Scale: the sum of the nodes' momentum magnitudes.
    let v = m.velocities();
    let scale: f64 = m
        .node_mass()
        .iter()
        .zip(v)
        .map(|(mass, v)| mass * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .sum();
    let (mut drift, mut err, mut peak) = (0.0_f64, 0.0_f64, 0);
    while m.time() < t_end {
        m.step().unwrap();
        let p = m.momentum();
        let d = ((p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2) + (p[2] - p0[2]).powi(2)).sqrt();
        drift = drift.max(d / scale);
        err = err.max(m.energy().error_rel());
        peak = peak.max(m.contact_nodes());
    }
    (drift, err, peak)
}

fn body_momentum(m: &HexModel, body: u32) -> [f64; 3] {
    let f = m.fields();
    let mut p = [0.0; 3];
    for n in 0..f.coords.len() {
        if f.node_body[n] == body {
            for a in 0..3 {
                p[a] += f.node_mass[n] * f.velocity[n][a];
            }
        }
    }
    p
}

#[test]
fn cube_on_cube_conserves_momentum() {
    let h = 1e-3;
    let a = box_mesh(4, 4, 4, [[0.0, 4.0 * h], [0.0, 4.0 * h], [0.0, 4.0 * h]]);
    // Offset laterally so the faces overlap only in part.
    let b = box_mesh(
        5,
        5,
        5,
        [[4.02 * h, 9.02 * h], [1.3 * h, 6.3 * h], [0.7 * h, 5.7 * h]],
    );
    let mut m = two_bodies(&a, &b, [50.0, 0.0, 0.0], [-10.0, 0.0, 0.0]);
    let (drift, err, peak) = run_free(&mut m, 6e-6);
    let pb = body_momentum(&m, 1);
    println!(
        "cube on cube: momentum drift {drift:.2e} (tol 1e-12), max energy error {:.3} % (tol 1 %), {peak} contact nodes at peak, body b px {:.3e} (started negative)",
        100.0 * err,
        pb[0]
    );
    assert!(peak > 0 && pb[0] > 0.0);
    assert!(drift < 1e-12);
    assert!(err < 0.01);
}

#[test]
fn sphere_on_sphere_conserves_momentum() {
    let r = 1e-3;
    let a = hex_sphere([0.0, 0.0, 0.0], r, 6, Part::Full);
    let b = hex_sphere([2.02 * r, 0.5 * r, 0.0], r, 6, Part::Full);
    let mut m = two_bodies(&a, &b, [100.0, 0.0, 0.0], [-100.0, 0.0, 0.0]);
    let p0 = body_momentum(&m, 0);
    let (drift, err, peak) = run_free(&mut m, 2e-6);
    let pa = body_momentum(&m, 0);
    let total0 = m.energy().initial;
    println!(
        "sphere on sphere (oblique): momentum drift {drift:.2e} (tol 1e-12), max energy error {:.3} % (tol 1 %), {peak} contact nodes, p_a.x {:.3e} -> {:.3e}, p_a.y {:.3e}; E0 {total0:.3e} J",
        100.0 * err,
        p0[0],
        pa[0],
        pa[1]
    );
    assert!(peak > 0);
    assert!(pa[0] < p0[0] && pa[1] < 0.0);
    assert!(drift < 1e-12);
    assert!(err < 0.01);
}

fn small_scene() -> ImpactScene {
    let mut s = ImpactScene::cold_spray(&lib());
    s.sphere_n = 6;
    s.block_half_width = 2.0;
    s.block_depth = 2.0;
    s.growth = 1.3;
    s
}

#[test]
fn impact_scene_energy_and_penetration() {
    let scene = small_scene();
    let mut m = scene.build().unwrap();
    let ne = m.elements().len();
    let t0 = std::time::Instant::now();
    let mut peak = 0;
    while m.time() < 25e-9 {
        m.step().unwrap();
        peak = peak.max(m.contact_nodes());
    }
    let e = m.energy();
    let f = m.fields();
    // Deepest point of the substrate's original top surface.
    let crater = (0..f.coords.len())
        .filter(|&n| f.node_body[n] == 1 && f.coords0[n][2] == 0.0)
        .map(|n| f.coords[n][2])
        .fold(0.0, f64::min);
    let eps_max = f
        .eps_p
        .iter()
        .zip(&f.cell_body)
        .filter(|(_, &b)| b == 1)
        .map(|(e, _)| *e)
        .fold(0.0, f64::max);
    println!(
        "Fe on Al 500 m/s, quarter, {ne} elements, {} steps in {:.2} s: crater depth {:.2} um, substrate eps_p max {eps_max:.2}, \
         KE {:.1} % of initial, energy error {:.3} % (tol 1 %), hourglass/internal {:.2} %, contact energy {:.2e} J, boundary {:.2e} J, {peak} contact nodes",
        m.steps(),
        t0.elapsed().as_secs_f64(),
        -crater * 1e6,
        100.0 * e.kinetic / e.initial,
        100.0 * e.error_rel(),
        100.0 * e.hourglass_over_internal(),
        e.contact,
        e.boundary
    );
    assert!(peak > 0);
    assert!(crater < -1e-6);
    assert!(e.kinetic < 0.8 * e.initial);
    assert!(e.error_rel() < 0.01);
}

#[test]
fn results_identical_for_one_and_two_threads() {
    let scene = small_scene();
    let run = |threads: usize| -> HexModel {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut m = scene.build().unwrap();
            for _ in 0..150 {
                m.step().unwrap();
            }
            m
        })
    };
    let a = run(1);
    let b = run(2);
    let same_x = a
        .positions()
        .iter()
        .zip(b.positions())
        .all(|(p, q)| p.map(f64::to_bits) == q.map(f64::to_bits));
    let same_v = a
        .velocities()
        .iter()
        .zip(b.velocities())
        .all(|(p, q)| p.map(f64::to_bits) == q.map(f64::to_bits));
    let same_s = a
        .element_states()
        .iter()
        .zip(b.element_states())
        .all(|(p, q)| {
            p.pt.s.map(f64::to_bits) == q.pt.s.map(f64::to_bits)
                && p.pt.p.to_bits() == q.pt.p.to_bits()
        });
    let (ea, eb) = (a.energy(), b.energy());
    println!(
        "1 vs 2 threads after 150 steps (t = {:.2e} s, {} contact nodes): positions {same_x}, velocities {same_v}, stresses {same_s}, energy {} (bitwise)",
        a.time(),
        a.contact_nodes(),
        ea == eb
    );
    assert!(a.contact_nodes() > 0);
    assert!(same_x && same_v && same_s && ea == eb);
}

#[test]
fn erosion_books_energy_and_mass() {
    let mut scene = small_scene();
    // A brittle substrate so that elements fail quickly.
    scene.substrate.damage = Some(JcDamage {
        d1: 0.05,
        d2: 0.0,
        d3: 0.0,
        d4: 0.0,
        d5: 0.0,
    });
    scene.speed = 800.0;
    let mut m = scene.build().unwrap();
    let n0 = m.live_elements();
    let mut err = 0.0_f64;
    while m.time() < 20e-9 {
        m.step().unwrap();
        err = err.max(m.energy().error_rel());
    }
    let e = m.energy();
    println!(
        "erosion: {} of {n0} elements eroded, eroded energy {:.3e} J ({:.2} % of initial), eroded node mass {:.3e} kg, max energy error {:.3} % (tol 1 %)",
        n0 - m.live_elements(),
        e.eroded,
        100.0 * e.eroded / e.initial,
        m.eroded_mass(),
        100.0 * err
    );
    assert!(m.live_elements() < n0);
    assert!(e.eroded > 0.0);
    assert!(err < 0.01);
}

#[test]
fn forced_failure_names_element_and_time() {
    let mut scene = small_scene();
    scene.params.dt_safety = 5.0;
    let mut m = scene.build().unwrap();
    let mut result = Ok(());
    for _ in 0..2000 {
        result = m.step();
        if result.is_err() {
            break;
        }
    }
    let err = result.unwrap_err();
    let (t_before, steps_before) = (m.time(), m.steps());
    let x_before = m.positions().to_vec();
    println!("dt safety 5: {err}");
    let names = match &err {
        StepError::InvertedElement { element, time, .. }
        | StepError::NonFiniteElement { element, time, .. }
        | StepError::DtCollapse { element, time, .. } => {
            *element < m.elements().len() && *time > 0.0
        }
        StepError::NonFiniteNode { node, time, .. } => *node < m.positions().len() && *time > 0.0,
    };
    assert!(names);
    // The state stays at the last good step and is finite.
    assert_eq!((m.time(), m.steps()), (t_before, steps_before));
    assert!(x_before.iter().flatten().all(|v| v.is_finite()));
    assert!(m.step().is_err());
}

/// Half and full models of the same impact build and agree with the quarter
/// model on the particle's momentum loss (same mesh, other cut planes). They
/// are not bitwise equal: a slave node on a cut plane meets one master face
/// in the cut model but may pick either of two in the full one.
#[test]
fn half_and_full_scenes_match_quarter() {
    let mut pz = Vec::new();
    for part in [Part::Quarter, Part::Half, Part::Full] {
        let mut s = small_scene();
        s.sphere_n = 4;
        s.part = part;
        let mut m = s.build().unwrap();
        let fraction = match part {
            Part::Quarter => 4.0,
            Part::Half => 2.0,
            Part::Full => 1.0,
        };
        let p0 = body_momentum(&m, 0)[2] * fraction;
        while m.time() < 10e-9 {
            m.step().unwrap();
        }
        let p = body_momentum(&m, 0)[2] * fraction;
        let e = m.energy();
        println!(
            "{part:?}: {} elements, particle p_z {:.4e} -> {:.4e} (full-body equivalent), energy error {:.3} %",
            m.elements().len(),
            p0,
            p,
            100.0 * e.error_rel()
        );
        assert!(e.error_rel() < 0.01);
        pz.push(p / p0);
    }
    let spread = pz.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - pz.iter().cloned().fold(f64::INFINITY, f64::min);
    println!("remaining momentum fraction spread over the three cuts: {spread:.2e} (tol 1e-2, coarse 4-element sphere)");
    assert!(spread < 1e-2);
}

/// Finer impact scenes (ignored: a few seconds each): crater depth, plastic
/// strain, hourglass share and energy error against mesh density.
#[test]
#[ignore]
fn impact_scene_mesh_study() {
    for n in [6, 10] {
        let mut s = ImpactScene::cold_spray(&lib());
        s.sphere_n = n;
        let mut m = s.build().unwrap();
        let t0 = std::time::Instant::now();
        while m.time() < 30e-9 {
            m.step().unwrap();
        }
        let f = m.fields();
        let crater = (0..f.coords.len())
            .filter(|&k| f.node_body[k] == 1 && f.coords0[k][2] == 0.0)
            .map(|k| f.coords[k][2])
            .fold(0.0, f64::min);
        let eps = |b: u32| {
            f.eps_p
                .iter()
                .zip(&f.cell_body)
                .filter(|(_, &c)| c == b)
                .map(|(e, _)| *e)
                .fold(0.0, f64::max)
        };
        let t_max = f.temperature.iter().cloned().fold(0.0, f64::max);
        let e = m.energy();
        println!(
            "sphere_n {n}: {} elements, {} steps, {:.1} s: crater {:.2} um, eps_p max particle {:.2} substrate {:.2}, T max {t_max:.0} K, \
             KE {:.1} %, hourglass/internal {:.2} %, energy error {:.3} %; {} eroded, {} contact rebuilds, phases [contact, nodes, elements, rest] {:.2?} s",
            m.elements().len(),
            m.steps(),
            t0.elapsed().as_secs_f64(),
            -crater * 1e6,
            eps(0),
            eps(1),
            100.0 * e.kinetic / e.initial,
            100.0 * e.hourglass_over_internal(),
            100.0 * e.error_rel(),
            m.elements().len() - m.live_elements(),
            m.contact_rebuilds(),
            m.phase_seconds()
        );
    }
}
