//! Non-finite state is reported with the particle, the time and the cause,
//! and the model stays at the last good step.

mod common;
use nano::{Params, SceneBuilder, StepError};

#[test]
fn nan_velocity_is_reported_and_state_kept() {
    let mat = common::elastic_material("e", 7800.0, 200e9, 0.3);
    let mut b = SceneBuilder::new(Params::default());
    let m = b.add_material(mat);
    let dx = 1e-4;
    b.add_lattice_body(
        |_| true,
        [0.0; 3],
        [1e-3, 1e-3, 1e-3],
        dx,
        m,
        [1.0, 0.0, 0.0],
        300.0,
        0,
    );
    let mut model = b.build().unwrap();
    for _ in 0..5 {
        model.step().unwrap();
    }
    let before = model.fields();
    model.set_particle_velocity(123, [f64::NAN, 0.0, 0.0]);
    let err = model.step().unwrap_err();
    println!("error: {err}");
    match err {
        StepError::NonFinite { particle, time, .. } => {
            assert_eq!(particle, 123);
            assert_eq!(time, before.time);
        }
        other => panic!("unexpected {other:?}"),
    }
    let after = model.fields();
    assert_eq!(after.step, before.step);
    assert_eq!(after.positions, before.positions);
    assert_eq!(after.pressure, before.pressure);
}
