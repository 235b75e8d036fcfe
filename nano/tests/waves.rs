//! 1D uniaxial-strain checks: elastic wave speed and the Fe-on-Fe plate impact.

mod common;
use materials::Strength;
use nano::{Params, SceneBuilder};

/// Largest x where |σxx| exceeds `level` (the right-going front).
fn front(f: &nano::ParticleFields, level: f64) -> f64 {
    let mut xf = f64::NEG_INFINITY;
    for (x, s) in f.positions.iter().zip(&f.stress) {
        if s[0].abs() > level && x[0] > xf {
            xf = x[0];
        }
    }
    xf
}

/// h/Δx for the 1D runs. The lattice moment Σ V_j (x_j − x_i) ∂W/∂x_i that
/// scales every SPH gradient is 1 exactly at h = Δx in 1D (1.022 at 1.2 Δx,
/// which would make waves 2.2 % fast), so the 1D checks use h = Δx.
fn h_factor() -> f64 {
    std::env::var("NANO_H1D")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0)
}

#[test]
fn elastic_wave_speed_1d() {
    let lib = common::lib();
    let mat = lib
        .get("literature.crmo4_42")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic);
    let el = mat.elastic;
    let rho = mat.density;
    let c_l = (el.p_wave_modulus() / rho).sqrt();
    let p = Params {
        dim: 1,
        ..Params::default()
    };
    let mut b = SceneBuilder::new(p);
    let m = b.add_material(mat);
    let dx = 10e-6;
    b.h_factor = h_factor();
    b.add_lattice_body(
        |_| true,
        [0.0; 3],
        [12e-3, 0.0, 0.0],
        dx,
        m,
        [0.0; 3],
        293.15,
        0,
    );
    let v0 = 1.0;
    // A 3 mm block moving into the bar: a 6 mm square compression pulse.
    b.set_velocity_where(|x| x[0] < 3e-3, [v0, 0.0, 0.0]);
    let mut model = b.build().unwrap();
    let sigma = rho * c_l * 0.5 * v0;
    let (t1, t2) = (0.4e-6, 1.2e-6);
    model.run_until(t1).unwrap();
    let (ta, xa) = (model.time(), front(&model.fields(), 0.5 * sigma));
    model.run_until(t2).unwrap();
    let f = model.fields();
    let (tb, xb) = (model.time(), front(&f, 0.5 * sigma));
    let c = (xb - xa) / (tb - ta);
    // Plateau: mean σxx between the piston edge and the front.
    let (mut s, mut k) = (0.0, 0);
    for (x, st) in f.positions.iter().zip(&f.stress) {
        if x[0] > xb - 5.0e-3 && x[0] < xb - 1.0e-3 {
            s += st[0];
            k += 1;
        }
    }
    let plateau = -s / k as f64;
    let err = (c - c_l).abs() / c_l;
    let errs = (plateau - sigma).abs() / sigma;
    println!(
        "1D elastic wave: c = {c:.1} m/s vs sqrt((K+4G/3)/rho) = {c_l:.1} m/s, error {:.3} % (tol 2 %); plateau {:.4e} vs rho c v/2 = {:.4e} Pa, error {:.3} % (tol 2 %)",
        100.0 * err,
        plateau,
        sigma,
        100.0 * errs
    );
    assert!(err < 0.02);
    assert!(errs < 0.02);
    let e = model.energy();
    println!("energy error {:.3e} (tol 1e-2)", e.error_rel());
    assert!(e.error_rel() < 1e-2);
}

#[test]
fn plate_impact_fe_on_fe_500() {
    let lib = common::lib();
    let mat = lib
        .get("paper.fe")
        .unwrap()
        .clone()
        .with_strength(Strength::Hydrodynamic);
    let rho0 = mat.density;
    let p = Params {
        dim: 1,
        ..Params::default()
    };
    let mut b = SceneBuilder::new(p);
    let m = b.add_material(mat);
    let dx = 5e-6;
    let l = 4e-3;
    b.h_factor = h_factor();
    b.add_lattice_body(
        |_| true,
        [-l, 0.0, 0.0],
        [l, 0.0, 0.0],
        dx,
        m,
        [0.0; 3],
        300.0,
        0,
    );
    let up = 250.0;
    b.set_velocity_where(|x| x[0] < 0.0, [up, 0.0, 0.0]);
    b.set_velocity_where(|x| x[0] > 0.0, [-up, 0.0, 0.0]);
    let mut model = b.build().unwrap();
    let us_ref = 4569.0 + 1.49 * up;
    let p_ref = rho0 * us_ref * up;
    let shock = |f: &nano::ParticleFields| {
        let mut xs = f64::NEG_INFINITY;
        for (x, pr) in f.positions.iter().zip(&f.pressure) {
            if *pr > 0.5 * p_ref && x[0] > xs {
                xs = x[0];
            }
        }
        xs
    };
    let (t1, t2) = (0.2e-6, 0.5e-6);
    model.run_until(t1).unwrap();
    let (ta, xa) = (model.time(), shock(&model.fields()));
    model.run_until(t2).unwrap();
    let f = model.fields();
    let (tb, xb) = (model.time(), shock(&f));
    // Lab-frame front speed + the speed of the material ahead of it.
    let us = (xb - xa) / (tb - ta) + up;
    let (mut s, mut k) = (0.0, 0);
    for (x, pr) in f.positions.iter().zip(&f.pressure) {
        if x[0] > 0.3 * xb && x[0] < 0.7 * xb {
            s += pr;
            k += 1;
        }
    }
    let p_plateau = s / k as f64;
    let e = model.energy();
    let mom = model.momentum();
    println!(
        "plate impact Fe/Fe 500 m/s: us = {us:.1} m/s vs {us_ref:.1} ({:.3} %, tol 3 %), P = {:.4} GPa vs {:.4} ({:.3} %, tol 3 %), energy error {:.3e} (tol 1e-2), steps {}, momentum {:.3e}",
        100.0 * (us - us_ref).abs() / us_ref,
        p_plateau / 1e9,
        p_ref / 1e9,
        100.0 * (p_plateau - p_ref).abs() / p_ref,
        e.error_rel(),
        model.steps(),
        mom[0]
    );
    assert!((us - us_ref).abs() / us_ref < 0.03);
    assert!((p_plateau - p_ref).abs() / p_ref < 0.03);
    assert!(e.error_rel() < 1e-2);
}
