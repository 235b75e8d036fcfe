//! DEM limit: two one-particle primaries colliding head-on follow the Hertz law.

mod common;
use nano::{ContactLaw, NewParticle, Params, SceneBuilder};

/// Reference restitution and contact time of the same law, from a 1-DOF
/// RK4 integration with 200k steps per contact (converged to ~1e-9).
fn ode_reference(law: &ContactLaw, m_eff: f64, r_eff: f64, e_eff: f64, v0: f64) -> (f64, f64) {
    let k = 4.0 / 3.0 * e_eff;
    let acc = |d: f64, dd: f64| {
        if d <= 0.0 {
            return 0.0;
        }
        let ka = k * (r_eff * d).sqrt();
        -(ka * d + law.damp * (m_eff * ka).sqrt() * dd) / m_eff
    };
    let dmax = (15.0 * m_eff * v0 * v0 / (16.0 * e_eff * r_eff.sqrt())).powf(0.4);
    let tc_el = 2.9432 * dmax / v0;
    let dt = tc_el / 200_000.0;
    let (mut d, mut dd, mut t) = (0.0_f64, v0, 0.0);
    loop {
        let k1 = (dd, acc(d, dd));
        let k2 = (
            dd + 0.5 * dt * k1.1,
            acc(d + 0.5 * dt * k1.0, dd + 0.5 * dt * k1.1),
        );
        let k3 = (
            dd + 0.5 * dt * k2.1,
            acc(d + 0.5 * dt * k2.0, dd + 0.5 * dt * k2.1),
        );
        let k4 = (dd + dt * k3.1, acc(d + dt * k3.0, dd + dt * k3.1));
        d += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        dd += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        t += dt;
        if d <= 0.0 && t > 0.0 {
            return (-dd / v0, t);
        }
    }
}

fn collide(restitution: f64) -> (f64, f64, f64, f64, f64) {
    let lib = common::lib();
    let mat = lib.get("paper.fe").unwrap().clone();
    let el = mat.elastic;
    let p = Params {
        restitution,
        ..Params::default()
    };
    let mut b = SceneBuilder::new(p);
    let m = b.add_material(mat.clone());
    let r = 1e-6;
    let mass = mat.density * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let v0 = 1.0;
    for (k, s) in [-1.0f64, 1.0].iter().enumerate() {
        b.add_particle(NewParticle {
            x: [s * (r + 0.01 * r), 0.0, 0.0],
            v: [-s * v0, 0.0, 0.0],
            mass,
            h: r,
            spacing: 2.0 * r,
            radius: r,
            temperature: 300.0,
            material: m,
            body: k as u32,
            primary: k as u32,
        });
    }
    let mut model = b.build().unwrap();
    let mut t_contact = 0.0;
    let mut touched = false;
    loop {
        let dt = model.stable_dt();
        model.step().unwrap();
        let f = model.fields();
        let (a, b) = if f.body[0] == 0 { (0, 1) } else { (1, 0) };
        let gap = f.positions[b][0] - f.positions[a][0] - 2.0 * r;
        if gap < 0.0 {
            touched = true;
            t_contact += dt;
        } else if touched {
            break;
        }
        assert!(model.time() < 1e-6, "no rebound");
    }
    let f = model.fields();
    let (a, b) = if f.body[0] == 0 { (0, 1) } else { (1, 0) };
    let e = (f.velocity[b][0] - f.velocity[a][0]) / (2.0 * v0);
    let compl = (1.0 - el.poisson().powi(2)) / el.youngs();
    let e_eff = 1.0 / (2.0 * compl);
    let law = ContactLaw::new(restitution, 0.0);
    let (e_ref, tc_ref) = ode_reference(&law, 0.5 * mass, 0.5 * r, e_eff, 2.0 * v0);
    let mom = model.momentum();
    (e, e_ref, t_contact, tc_ref, mom[0].abs() / (mass * v0))
}

#[test]
fn hertz_head_on_restitution() {
    for e_in in [1.0, 0.8, 0.5] {
        let (e, e_ref, tc, tc_ref, dp) = collide(e_in);
        println!(
            "Hertz head-on, input e {e_in}: e = {e:.5} vs reference {e_ref:.5} ({:.3} %, tol 2 %); contact time {tc:.4e} vs {tc_ref:.4e} s ({:.2} %, tol 5 %); |momentum|/(m v0) {dp:.1e}",
            100.0 * (e - e_ref).abs() / e_ref,
            100.0 * (tc - tc_ref).abs() / tc_ref
        );
        assert!((e - e_ref).abs() / e_ref < 0.02);
        assert!((tc - tc_ref).abs() / tc_ref < 0.05);
        assert!(dp < 1e-10);
    }
}

#[test]
fn elastic_hertz_contact_time_matches_analytic() {
    // e = 1: no damping; Hertz t_c = 2.9432 δmax / v with δmax = (15 m* v²/(16 E* √R*))^(2/5).
    let (e, _, tc, tc_ref, _) = collide(1.0);
    println!("elastic Hertz: e = {e:.6} (tol 1e-3 of 1), t_c = {tc:.4e} vs analytic {tc_ref:.4e} s (tol 3 %)");
    assert!((e - 1.0).abs() < 1e-3);
    assert!((tc - tc_ref).abs() / tc_ref < 0.03);
}
