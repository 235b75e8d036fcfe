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

fn block(erode: bool) -> nano::SphModel {
    let mat = common::elastic_material("e", 7800.0, 200e9, 0.3);
    let mut b = SceneBuilder::new(Params {
        erode_on_failure: erode,
        ..Params::default()
    });
    let m = b.add_material(mat);
    b.add_lattice_body(
        |_| true,
        [0.0; 3],
        [1e-3, 1e-3, 1e-3],
        1e-4,
        m,
        [1.0, 0.0, 0.0],
        300.0,
        0,
    );
    b.build().unwrap()
}

/// Kinetic energy of the particle with insertion index `id` (its internal
/// energy is ~0 in this elastic block a few steps in, and counted apart).
fn particle_energy(f: &nano::ParticleFields, id: u32) -> f64 {
    let i = f.id.iter().position(|&k| k == id).unwrap();
    let v = f.velocity[i];
    0.5 * f.mass[i] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
}

#[test]
fn nan_particle_is_eroded_and_the_run_carries_on_when_asked() {
    // Without the option: stop (the test above). With it: erode and go on.
    let mut model = block(true);
    for _ in 0..5 {
        model.step().unwrap();
    }
    let n = model.len();
    // The energy the particle carried before it was poisoned: lost with it.
    let lost = particle_energy(&model.fields(), 123);
    model.set_particle_velocity(123, [f64::NAN, 0.0, 0.0]);
    for _ in 0..20 {
        model.step().unwrap();
    }
    let f = model.fields();
    let i = f.id.iter().position(|&k| k == 123).unwrap();
    let finite = f
        .positions
        .iter()
        .chain(&f.velocity)
        .all(|p| p.iter().all(|c| c.is_finite()));
    let e = model.energy();
    // The NaN particle's energy is unknowable (booked 0); the rest of the
    // account closes once the energy it carried before the poison is counted.
    let rest = (e.total() + lost - e.initial).abs() / e.initial;
    println!(
        "NaN particle 123: eroded = {}, live {} of {n}, remaining state finite = {finite}, \
         eroded energy {:.3e} J (a NaN particle carries none); energy error {:.2e} = its lost share, \
         account without it {rest:.1e} (tol 1e-9)",
        !f.active[i],
        model.live(),
        e.eroded,
        e.error_rel()
    );
    assert!(!f.active[i] && model.live() == n - 1 && finite);
    assert_eq!(f.velocity[i], [0.0; 3]);
    assert!(rest < 1e-9, "{e:?}");
}

#[test]
fn runaway_particle_is_eroded_with_its_energy_booked() {
    // A particle at 1e9 m/s collapses dt (h / |v| ≪ dt0): without the
    // option the run stops naming it; with it the particle is eroded, its
    // kinetic + internal energy is booked as eroded, and the run carries on.
    for erode in [false, true] {
        let mut model = block(erode);
        for _ in 0..5 {
            model.step().unwrap();
        }
        model.set_particle_velocity(77, [1e9, 0.0, 0.0]);
        let f0 = model.fields();
        let e0 = model.energy();
        let expected = particle_energy(&f0, 77);
        if !erode {
            let err = model.step().unwrap_err();
            println!("without erode_on_failure: {err}");
            match err {
                StepError::DtCollapse { particle, time, .. } => {
                    assert_eq!(particle, 77);
                    assert_eq!(time, f0.time);
                }
                other => panic!("unexpected {other:?}"),
            }
            assert_eq!(
                model.fields().positions,
                f0.positions,
                "last good state kept"
            );
            continue;
        }
        for _ in 0..20 {
            model.step().unwrap();
        }
        let e = model.energy();
        let i = f0.id.iter().position(|&k| k == 77).unwrap();
        let rel = (e.eroded - expected).abs() / expected;
        // The injected energy stays in the account: total = initial + injected.
        let injected = e0.total() - e0.initial;
        let err = ((e.total() - e.initial) - injected).abs() / injected;
        println!(
            "with erode_on_failure: particle 77 eroded = {}, booked {:.6e} J vs its KE+IE {:.6e} J (rel {rel:.1e}, tol 1e-9); \
             account drift over 20 steps {err:.1e} of the injected energy (tol 1e-6); dt {:.3e} s",
            !model.fields().active[i],
            e.eroded,
            expected,
            model.stable_dt()
        );
        assert!(!model.fields().active[i]);
        assert!(rel < 1e-9);
        assert!(err < 1e-6);
    }
}
