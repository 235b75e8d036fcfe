//! Determinism (1 vs 2 threads, bitwise) and failure reporting.

use micro::axi::{taylor_bar, AxiModel, SphereImpact};
use micro::{FeModel, Params, StepError};

fn lib() -> materials::MaterialLibrary {
    materials::MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .unwrap()
}

fn run_scene(threads: usize) -> micro::Fields {
    let lib = lib();
    let mut scene = SphereImpact::new(
        lib.get("paper.fe").unwrap().clone(),
        lib.get("paper.al2024").unwrap().clone(),
        20e-6,
        700.0,
    );
    scene.elems_per_radius = 12;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut m = AxiModel::new(scene.spec()).unwrap();
        for _ in 0..300 {
            m.step().unwrap();
        }
        m.fields()
    })
}

#[test]
fn one_and_two_threads_are_bitwise_identical() {
    let (a, b) = (run_scene(1), run_scene(2));
    let bits = |v: &[[f64; 3]]| {
        v.iter()
            .flat_map(|p| p.map(f64::to_bits))
            .collect::<Vec<_>>()
    };
    let same = a.time.to_bits() == b.time.to_bits()
        && bits(&a.coords) == bits(&b.coords)
        && bits(&a.velocity) == bits(&b.velocity)
        && a.pressure
            .iter()
            .map(|x| x.to_bits())
            .eq(b.pressure.iter().map(|x| x.to_bits()))
        && a.eps_p
            .iter()
            .map(|x| x.to_bits())
            .eq(b.eps_p.iter().map(|x| x.to_bits()))
        && a.eroded == b.eroded;
    let moved = a
        .coords
        .iter()
        .zip(&a.coords0)
        .fold(0.0_f64, |m, (p, q)| m.max((p[1] - q[1]).abs()));
    println!("determinism: 1 vs 2 threads bitwise identical = {same} (t = {:.3e} s, max |dz| {moved:.3e} m)", a.time);
    assert!(same);
    assert!(moved > 0.0);
}

#[test]
fn unstable_step_reports_element_and_time() {
    let lib = lib();
    let params = Params {
        dt_safety: 5.0,
        ..Params::default()
    };
    let spec = taylor_bar(
        lib.get("literature.crmo4_42").unwrap().clone(),
        3.2e-3,
        32.4e-3,
        5,
        50,
        287.0,
        293.15,
        params,
    );
    let mut m = AxiModel::new(spec).unwrap();
    let mut err = None;
    let mut last_good = (0.0, 0);
    for _ in 0..10_000 {
        last_good = (m.time(), m.steps());
        if let Err(e) = m.step() {
            err = Some(e);
            break;
        }
    }
    let e = err.expect("dt_safety = 5 must fail");
    println!("forced failure (dt_safety 5): {e}");
    let (time, named) = match &e {
        StepError::InvertedElement { time, element, .. }
        | StepError::NonFiniteElement { time, element, .. }
        | StepError::DtCollapse { time, element, .. } => (*time, *element < m.elements().len()),
        StepError::NonFiniteNode { time, node, .. } => (*time, *node < m.positions().len()),
    };
    println!(
        "  failed at t = {time:.3e} s after {} good steps; state kept at t = {:.3e} s",
        last_good.1,
        m.time()
    );
    assert!(named && time > 0.0);
    assert_eq!(m.time(), last_good.0);
    assert_eq!(m.steps(), last_good.1);
    assert!(m
        .positions()
        .iter()
        .all(|p| p[0].is_finite() && p[1].is_finite()));
    assert!(m.fields().pressure.iter().all(|p| p.is_finite()));
}

#[test]
fn checkpoint_restart_is_bitwise() {
    let lib = lib();
    let mut scene = SphereImpact::new(
        lib.get("paper.fe").unwrap().clone(),
        lib.get("paper.al2024").unwrap().clone(),
        20e-6,
        700.0,
    );
    scene.elems_per_radius = 8;
    let mut a = AxiModel::new(scene.spec()).unwrap();
    for _ in 0..600 {
        a.step().unwrap();
    }
    let blob = a.save_state().unwrap();
    let mut b = AxiModel::new(scene.spec()).unwrap();
    b.restore_state(&blob).unwrap();
    for _ in 0..300 {
        a.step().unwrap();
        b.step().unwrap();
    }
    let (fa, fb) = (a.fields(), b.fields());
    let bits = |v: &[[f64; 3]]| {
        v.iter()
            .flat_map(|p| p.map(f64::to_bits))
            .collect::<Vec<_>>()
    };
    let same = bits(&fa.coords) == bits(&fb.coords)
        && bits(&fa.velocity) == bits(&fb.velocity)
        && fa
            .temperature
            .iter()
            .map(|x| x.to_bits())
            .eq(fb.temperature.iter().map(|x| x.to_bits()))
        && a.energy() == b.energy()
        && a.steps() == b.steps();
    println!("checkpoint at step 600, 300 more steps: restarted run bitwise identical = {same} ({} eroded)", fa.eroded.iter().filter(|&&e| e).count());
    assert!(same);
}

#[test]
fn dt_collapse_is_reported() {
    let lib = lib();
    // Any drop of dt below 99.9 % of the first step counts as a collapse here.
    let params = Params {
        dt_collapse_ratio: 0.999,
        ..Params::default()
    };
    let spec = taylor_bar(
        lib.get("literature.crmo4_42").unwrap().clone(),
        3.2e-3,
        32.4e-3,
        5,
        50,
        287.0,
        293.15,
        params,
    );
    let mut m = AxiModel::new(spec).unwrap();
    let err = (0..2000).find_map(|_| m.step().err());
    let e = err.expect("dt must fall below 99.9 % of dt0 during the impact");
    println!("dt collapse: {e}");
    assert!(matches!(e, StepError::DtCollapse { element, .. } if element < m.elements().len()));
}

#[test]
fn erode_on_failure_removes_bad_elements_instead_of_stopping() {
    let lib = lib();
    let params = Params {
        dt_safety: 5.0,
        erode_on_failure: true,
        ..Params::default()
    };
    let spec = taylor_bar(
        lib.get("literature.crmo4_42").unwrap().clone(),
        3.2e-3,
        32.4e-3,
        5,
        50,
        287.0,
        293.15,
        params,
    );
    let mut m = AxiModel::new(spec).unwrap();
    let n0 = m.live_elements();
    let mut result = Ok(());
    for _ in 0..3 {
        result = m.step();
        if result.is_err() {
            break;
        }
    }
    let e = m.energy();
    println!(
        "erode on failure: {} of {n0} elements left after {} steps ({result:?}); eroded energy {:.3e} J, all finite = {}",
        m.live_elements(),
        m.steps(),
        e.eroded,
        m.fields().pressure.iter().all(|p| p.is_finite())
    );
    assert!(
        m.steps() >= 2,
        "the step that inverts elements must erode them, not fail"
    );
    assert!(m.live_elements() < n0);
    assert!(m.fields().pressure.iter().all(|p| p.is_finite()));
}
