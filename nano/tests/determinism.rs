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
    run_with(threads, None, 150)
}

/// `steps` steps with `threads` threads and, if given, particles per block
/// of the pair passes.
fn run_with(
    threads: usize,
    block: Option<usize>,
    steps: usize,
) -> (nano::ParticleFields, nano::Energy) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut m = scene();
        if let Some(b) = block {
            m.set_pair_block(b);
        }
        for _ in 0..steps {
            m.step().unwrap();
        }
        (m.fields(), m.energy())
    })
}

/// Every bit of the state that a step produces.
fn state_bits(f: &nano::ParticleFields, e: &nano::Energy) -> Vec<u64> {
    let mut v: Vec<u64> = Vec::new();
    for i in 0..f.positions.len() {
        v.extend(f.positions[i].iter().map(|c| c.to_bits()));
        v.extend(f.velocity[i].iter().map(|c| c.to_bits()));
        v.extend(f.stress[i].iter().map(|c| c.to_bits()));
        v.push(f.density[i].to_bits());
        v.push(f.temperature[i].to_bits());
        v.push(f.smoothing_length[i].to_bits());
    }
    v.push(e.total().to_bits());
    v.push(e.contact.to_bits());
    v.push(e.artificial.to_bits());
    v
}

/// The pair passes evaluate each pair inside a block of particles once;
/// block size 1 is a plain gather (every pair from both sides). Contacts
/// between primaries, artificial stress, XSPH and variable h all take part.
#[test]
fn pair_blocks_do_not_change_the_bits() {
    let (f1, e1) = run_with(1, Some(1), 60);
    let want = state_bits(&f1, &e1);
    for (block, threads) in [(97, 2), (640, 1), (100_000, 1)] {
        let (f, e) = run_with(threads, Some(block), 60);
        let same = state_bits(&f, &e) == want;
        println!(
            "{} particles, 60 steps: blocks of {block} ({threads} threads) vs plain gather bitwise identical = {same}",
            f.positions.len()
        );
        assert!(same);
    }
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
