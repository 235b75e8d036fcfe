//! A small Fe agglomerate (paper.fe, 500 K, 500 m/s) hitting (a) a disperse
//! Al-2024 bed and (b) an elastic Al half-space wall: runs to completion and
//! reports the deposit metrics.

mod common;
use nano::{Agglomerate, AgglomerateSpec, Fill, MetricsSpec, Params, SceneBuilder, Shape, Wall};

const D_PRIMARY: f64 = 2.5e-6;
const R0: f64 = 10e-6;

fn agglomerate(b: &mut SceneBuilder, m_fe: u32) -> usize {
    let agg = Agglomerate::generate(&AgglomerateSpec {
        primary_mean_diameter: D_PRIMARY,
        seed: 42,
        ..AgglomerateSpec::default()
    })
    .unwrap();
    b.add_agglomerate(
        &agg,
        Fill::Across(2),
        m_fe,
        [0.0, 0.0, R0 + 0.3e-6],
        [0.0, 0.0, -500.0],
        500.0,
        0,
    )
}

fn run_and_report(mut model: nano::SphModel, spec: MetricsSpec, name: &str) {
    let t_end = 40e-9;
    let res = model.run_until(t_end);
    let m = model.metrics(&spec);
    let e = model.energy();
    println!(
        "{name}: {} particles, {} steps to {:.1} ns, result {:?}\n  metrics {}\n  energy: kinetic {:.3e}, internal {:.3e}, contact {:.3e}, boundary {:.3e}, artificial {:.3e}, initial {:.3e}, error {:.2e}",
        model.len(),
        model.steps(),
        model.time() * 1e9,
        res.as_ref().map(|_| "ok"),
        serde_json::to_string(&m).unwrap(),
        e.kinetic,
        e.internal,
        e.contact,
        e.boundary,
        e.artificial,
        e.initial,
        e.error_rel()
    );
    res.unwrap();
    assert!(m.area_ratio > 0.0 && m.area_ratio.is_finite());
    assert!((0.0..=1.0).contains(&m.splash_fraction));
    assert!(m.max_plastic_strain > 0.0 && m.mean_plastic_strain > 0.0);
    assert!(m.fragment_count >= 1);
    assert!(e.error_rel() < 0.05, "energy error {:.3e}", e.error_rel());
}

#[test]
fn agglomerate_on_disperse_bed() {
    let lib = common::lib();
    let mut b = SceneBuilder::new(Params::default());
    let m_fe = b.add_material(lib.get("paper.fe").unwrap().clone());
    let m_al = b.add_material(lib.get("paper.al2024").unwrap().clone());
    let n_agg = agglomerate(&mut b, m_fe);
    let bed = Agglomerate::generate(&AgglomerateSpec {
        shape: Shape::Box {
            lo: [-16e-6, -16e-6, -6e-6],
            hi: [16e-6, 16e-6, 0.0],
        },
        primary_mean_diameter: D_PRIMARY,
        seed: 43,
        ..AgglomerateSpec::default()
    })
    .unwrap();
    b.add_agglomerate(&bed, Fill::Across(2), m_al, [0.0; 3], [0.0; 3], 300.0, 1);
    b.add_surface(Box::new(Wall::floor(-6e-6, 1e13, 0.3)));
    let model = b.build().unwrap();
    assert!(n_agg < 5000);
    let mut spec = MetricsSpec::new(0, 0.0, R0, 0.5 * D_PRIMARY);
    spec.substrate_body = Some(1);
    run_and_report(
        model,
        spec,
        &format!("agglomerate ({n_agg} particles) on disperse Al bed"),
    );
}

#[test]
fn agglomerate_on_wall() {
    let lib = common::lib();
    let mut b = SceneBuilder::new(Params::default());
    let m_fe = b.add_material(lib.get("paper.fe").unwrap().clone());
    let n_agg = agglomerate(&mut b, m_fe);
    let al = lib.get("paper.al2024").unwrap();
    b.add_surface(Box::new(Wall::floor(
        0.0,
        al.elastic.youngs(),
        al.elastic.poisson(),
    )));
    let model = b.build().unwrap();
    let spec = MetricsSpec::new(0, 0.0, R0, 0.5 * D_PRIMARY);
    run_and_report(
        model,
        spec,
        &format!("agglomerate ({n_agg} particles) on Al wall"),
    );
}
