//! Symmetric plate impact, hydrodynamic Fe on Fe at 500 m/s, in uniaxial
//! strain: shock speed and plateau pressure against the Rankine–Hugoniot
//! state (up = 250 m/s, us = C0 + S1 up = 4941 m/s, P = ρ0 us up = 9.70 GPa).

use materials::Strength;
use micro::axi::{plate_column, AxiModel};
use micro::{FeModel, Params};

fn crossing(times: &[f64], vz: &[f64], level: f64) -> f64 {
    for k in 1..vz.len() {
        if vz[k] <= level && vz[k - 1] > level {
            let s = (level - vz[k - 1]) / (vz[k] - vz[k - 1]);
            return times[k - 1] + s * (times[k] - times[k - 1]);
        }
    }
    f64::NAN
}

#[test]
fn plate_impact_fe_on_fe_hydrodynamic() {
    let lib = materials::MaterialLibrary::load_dir(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/materials"
    ))
    .unwrap();
    let fe = lib
        .get("paper.fe")
        .unwrap()
        .clone()
        .with_strength(Strength::Hydrodynamic);
    let h = 20e-6;
    // One column of elements: every node is on the axis or the outer roller,
    // so the state is exactly uniaxial (a 2-column purely hydrodynamic column
    // has free shear modes at the frictionless interface; see the report).
    let spec = plate_column(
        fe.clone(),
        fe.clone(),
        6e-3,
        8e-3,
        500.0,
        h,
        1,
        Params::default(),
    );
    let mut m = AxiModel::new(spec).unwrap();
    let x0 = m.positions().to_vec();
    let station = |z: f64| {
        x0.iter()
            .enumerate()
            .position(|(i, p)| p[0] == 0.0 && (p[1] - z).abs() < 1e-9 && m.node_body()[i] == 1)
            .unwrap()
    };
    let (s1, s2) = (station(-1.5e-3), station(-4.5e-3));
    let (mut t, mut v1, mut v2) = (vec![], vec![], vec![]);
    let t_end = 1.1e-6;
    while m.time() < t_end {
        m.step().unwrap();
        t.push(m.time());
        v1.push(m.velocities()[s1][1]);
        v2.push(m.velocities()[s2][1]);
    }
    let us = 3e-3 / (crossing(&t, &v2, -125.0) - crossing(&t, &v1, -125.0));
    // Plateau: target elements between 1 and 4 mm deep (shocked, not yet released).
    let f = m.fields();
    let mut p_sum = 0.0;
    let mut n = 0;
    for (e, q) in f.cells.iter().enumerate() {
        let zc = 0.25 * (0..4).map(|a| f.coords[q[a] as usize][1]).sum::<f64>();
        if f.cell_body[e] == 1 && zc < -1e-3 && zc > -4e-3 {
            p_sum += f.pressure[e];
            n += 1;
        }
    }
    let p = p_sum / n as f64;
    let mg = match fe.eos {
        materials::Eos::MieGruneisen(mg) => mg,
        _ => unreachable!(),
    };
    let (_, _, p_rh) = mg.hugoniot(250.0);
    let us_rh = mg.c0 + mg.s1 * 250.0;
    let e = m.energy();
    println!(
        "plate impact Fe/Fe 500 m/s: us = {us:.1} m/s vs {us_rh:.1} ({:.2} %, tol 2 %)",
        100.0 * (us / us_rh - 1.0)
    );
    println!(
        "  plateau P = {:.3} GPa vs {:.3} GPa ({:.2} %, tol 2 %)",
        p / 1e9,
        p_rh / 1e9,
        100.0 * (p / p_rh - 1.0)
    );
    println!("  energy error {:.2e} (tol 1e-2), {e:?}", e.error_rel());
    assert!((us / us_rh - 1.0).abs() <= 0.02);
    assert!((p / p_rh - 1.0).abs() <= 0.02);
    assert!(e.error_rel() <= 0.01);
}
