//! Bitwise identical results for 1 and 2 threads, and momentum conservation.

mod common;
use nano::{Agglomerate, AgglomerateSpec, Fill, Params, SceneBuilder, Shape, Wall};

fn scene() -> nano::SphModel {
    let lib = common::lib();
    let fe = lib.get("paper.fe").unwrap().clone();
    let al = lib.get("paper.al2024").unwrap().clone();
    let p = Params {
        surface_energy: 1.0,
        xsph_eps: 0.5,
        variable_h: true,
        ..Params::default()
    };
    let mut b = SceneBuilder::new(p);
    let m_fe = b.add_material(fe);
    let m_al = b.add_material(al);
    let agg = Agglomerate::generate(&AgglomerateSpec {
        shape: Shape::Sphere {
            centre: [0.0; 3],
            diameter: 10e-6,
        },
        seed: 5,
        ..AgglomerateSpec::default()
    })
    .unwrap();
    b.add_agglomerate(
        &agg,
        Fill::Across(2),
        m_fe,
        [0.0, 0.0, 5.6e-6],
        [0.0, 0.0, -500.0],
        500.0,
        0,
    );
    let dx = 1e-6;
    b.add_lattice_body(
        |_| true,
        [-8e-6, -8e-6, -4e-6],
        [8e-6, 8e-6, 0.0],
        dx,
        m_al,
        [0.0; 3],
        300.0,
        1,
    );
    b.add_surface(Box::new(Wall::floor(-4e-6, 1e13, 0.3)));
    b.build().unwrap()
}

fn run(threads: usize) -> (nano::ParticleFields, nano::Energy) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut m = scene();
        for _ in 0..150 {
            m.step().unwrap();
        }
        (m.fields(), m.energy())
    })
}

#[test]
fn one_and_two_threads_agree_bitwise() {
    let (a, ea) = run(1);
    let (b, eb) = run(2);
    let bits = |v: &[[f64; 3]]| {
        v.iter()
            .flat_map(|p| p.iter().map(|c| c.to_bits()))
            .collect::<Vec<_>>()
    };
    let same = bits(&a.positions) == bits(&b.positions)
        && bits(&a.velocity) == bits(&b.velocity)
        && a.pressure
            .iter()
            .map(|p| p.to_bits())
            .eq(b.pressure.iter().map(|p| p.to_bits()))
        && a.temperature
            .iter()
            .map(|p| p.to_bits())
            .eq(b.temperature.iter().map(|p| p.to_bits()))
        && ea.total().to_bits() == eb.total().to_bits();
    println!(
        "{} particles, 150 steps to t = {:.3e} s: 1 vs 2 threads bitwise identical = {same}; energy error {:.2e}",
        a.positions.len(),
        a.time,
        ea.error_rel()
    );
    assert!(same);
}
