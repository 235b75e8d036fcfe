//! Checkpoint and restart: save at step k, continue; a model rebuilt from the
//! same scene and restored continues bitwise identically (the neighbour
//! lists, cell grid and derived stress arrays are rebuilt, not stored).

mod common;
use nano::{Agglomerate, AgglomerateSpec, Fill, Params, ParticleFields, SceneBuilder, Shape, Wall};

/// Agglomerate with cohesion, XSPH and variable h onto a lattice bed on a wall:
/// SPH pairs, inter-primary contacts and a surface all act.
fn scene() -> nano::SphModel {
    scene_p(Params {
        surface_energy: 1.0,
        xsph_eps: 0.5,
        variable_h: true,
        ..Params::default()
    })
}

fn scene_p(p: Params) -> nano::SphModel {
    let lib = common::lib();
    let fe = lib.get("paper.fe").unwrap().clone();
    let al = lib.get("paper.al2024").unwrap().clone();
    let mut b = SceneBuilder::new(p);
    let m_fe = b.add_material(fe);
    let m_al = b.add_material(al);
    let agg = Agglomerate::generate(&AgglomerateSpec {
        shape: Shape::Sphere {
            centre: [0.0; 3],
            diameter: 8e-6,
        },
        seed: 3,
        ..AgglomerateSpec::default()
    })
    .unwrap();
    b.add_agglomerate(
        &agg,
        Fill::Across(2),
        m_fe,
        [0.0, 0.0, 4.6e-6],
        [0.0, 0.0, -600.0],
        500.0,
        0,
    );
    b.add_lattice_body(
        |_| true,
        [-6e-6, -6e-6, -3e-6],
        [6e-6, 6e-6, 0.0],
        1e-6,
        m_al,
        [0.0; 3],
        300.0,
        1,
    );
    b.add_surface(Box::new(Wall::floor(-3e-6, 1e13, 0.3)));
    b.build().unwrap()
}

fn bits3(v: &[[f64; 3]]) -> Vec<u64> {
    v.iter().flatten().map(|c| c.to_bits()).collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|c| c.to_bits()).collect()
}

/// Names of the fields that differ bitwise.
fn differing(a: &ParticleFields, b: &ParticleFields) -> Vec<&'static str> {
    let mut d = Vec::new();
    if a.time.to_bits() != b.time.to_bits() || a.step != b.step {
        d.push("clock");
    }
    if bits3(&a.positions) != bits3(&b.positions) {
        d.push("positions");
    }
    if bits3(&a.velocity) != bits3(&b.velocity) {
        d.push("velocity");
    }
    for (name, x, y) in [
        ("density", &a.density, &b.density),
        ("smoothing_length", &a.smoothing_length, &b.smoothing_length),
        ("eps_p", &a.eps_p, &b.eps_p),
        ("temperature", &a.temperature, &b.temperature),
        ("pressure", &a.pressure, &b.pressure),
        ("damage", &a.damage, &b.damage),
    ] {
        if bits(x) != bits(y) {
            d.push(name);
        }
    }
    d
}

#[test]
fn restored_run_continues_bitwise_identically() {
    let (k, more) = (60, 90);
    let mut a = scene();
    for _ in 0..k {
        a.step().unwrap();
    }
    let saved = a.save_state();
    let builds_at_k = a.neighbour_builds();
    for _ in 0..more {
        a.step().unwrap();
    }
    // The restored model starts from a fresh build that has taken other
    // steps, so nothing of its own history may leak into the result.
    let mut b = scene();
    for _ in 0..7 {
        b.step().unwrap();
    }
    b.restore_state(&saved).unwrap();
    for _ in 0..more {
        b.step().unwrap();
    }
    let (fa, fb) = (a.fields(), b.fields());
    let diff = differing(&fa, &fb);
    let (ea, eb) = (a.energy(), b.energy());
    let energy_same = ea.total().to_bits() == eb.total().to_bits()
        && ea.initial.to_bits() == eb.initial.to_bits();
    println!(
        "{} particles: saved at step {k} (after {builds_at_k} list builds), {more} more steps; \
         uninterrupted {} list builds, restored {} (lists rebuilt at restore): \
         differing fields {diff:?} (tol: none), energy account identical = {energy_same}; energy error {:.2e}",
        fa.positions.len(),
        a.neighbour_builds(),
        b.neighbour_builds(),
        ea.error_rel()
    );
    assert!(
        builds_at_k > 1 && a.neighbour_builds() > builds_at_k,
        "lists rebuilt mid-run"
    );
    assert!(diff.is_empty());
    assert!(energy_same);
}

#[test]
fn restore_refuses_a_different_scene_and_leaves_the_model_alone() {
    let mut a = scene();
    a.step().unwrap();
    let saved = a.save_state();
    let mut other = nano::bench_model(1000);
    let before = other.fields();
    let err = other.restore_state(&saved).unwrap_err();
    println!("refused: {err}");
    assert!(err.contains("checkpoint"));
    assert!(differing(&before, &other.fields()).is_empty());
    // A truncated array is refused too.
    let mut bad = saved.clone();
    bad.f64s[0].1.pop();
    let mut b = scene();
    let err = b.restore_state(&bad).unwrap_err();
    println!("refused: {err}");
    assert!(err.contains("sph.x"));
}
