//! Patch tests for the axisymmetric quad on a distorted mesh: a uniform
//! rate field is reproduced exactly, linear fields excite no hourglass
//! force, and a uniform hydrostatic stress leaves interior nodes in balance.

use micro::axi::element::{geometry, hourglass_gamma, hourglass_velocity, rates, stress_forces};
use micro::axi::AxiMesh;

/// 4 × 4 mesh on [0, 1 mm] × [0, 1 mm] with interior nodes moved off the grid.
fn distorted() -> AxiMesh {
    let mut m = AxiMesh::rect(4, 4, 1e-3, 0.0, 1e-3);
    for (i, p) in m.nodes.iter_mut().enumerate() {
        let interior = p[0] > 1e-9 && p[0] < 1e-3 - 1e-9 && p[1] > 1e-9 && p[1] < 1e-3 - 1e-9;
        if interior {
            let s = (i as f64 * 1.7).sin();
            let c = (i as f64 * 2.3).cos();
            p[0] += 0.06e-3 * s;
            p[1] += 0.07e-3 * c;
        }
    }
    m.check().unwrap();
    m
}

#[test]
fn uniform_rate_is_exact_and_linear_fields_have_no_hourglass() {
    let m = distorted();
    let (a, b, c) = (1.3e3, -0.7e3, 0.4e3);
    // v_r = a r, v_z = b z + c r: D = (a, b, a, c/2) everywhere.
    let field = |p: [f64; 2]| [a * p[0], b * p[1] + c * p[0]];
    let mut worst_d = 0.0_f64;
    let mut worst_hg = 0.0_f64;
    for q in &m.elems {
        let x = q.map(|i| m.nodes[i as usize]);
        let v = x.map(field);
        let g = geometry(&x);
        let (d, w) = rates(&g, &v);
        let expect = [a, b, a, 0.5 * c];
        for k in 0..4 {
            worst_d = worst_d.max((d[k] - expect[k]).abs() / a.abs());
        }
        assert!((w[0] - (-0.5 * c)).abs() < 1e-9 * a.abs());
        // Any linear field (with z-dependence in v_r too) has no hourglass velocity.
        let lin = x.map(|p| [2.0 + a * p[0] + 0.9e3 * p[1], -1.0 + c * p[0] + b * p[1]]);
        let gam = hourglass_gamma(&g, &x);
        let qh = hourglass_velocity(&gam, &lin);
        let scale = 2.0 + a * 1e-3;
        worst_hg = worst_hg.max(qh[0].abs().max(qh[1].abs()) / scale);
    }
    println!("uniform rate on distorted mesh: worst rel error {worst_d:.2e} (tol 1e-12)");
    println!("linear field hourglass velocity: worst {worst_hg:.2e} of |v| (tol 1e-12)");
    assert!(worst_d < 1e-12);
    assert!(worst_hg < 1e-12);
}

#[test]
fn uniform_hydrostatic_stress_balances_interior_nodes() {
    let m = distorted();
    let p = 1e9;
    let mut f = vec![[0.0_f64; 2]; m.nodes.len()];
    let mut scale = 0.0_f64;
    for q in &m.elems {
        let x = q.map(|i| m.nodes[i as usize]);
        let fe = stress_forces(&geometry(&x), &[-p, -p, -p, 0.0]);
        for a in 0..4 {
            f[q[a] as usize][0] += fe[a][0];
            f[q[a] as usize][1] += fe[a][1];
            scale = scale.max(fe[a][0].abs()).max(fe[a][1].abs());
        }
    }
    let mut worst = 0.0_f64;
    for (i, x) in m.nodes.iter().enumerate() {
        let interior = x[0] > 1e-9 && x[0] < 1e-3 - 1e-9 && x[1] > 1e-9 && x[1] < 1e-3 - 1e-9;
        if interior {
            worst = worst.max(f[i][0].abs().max(f[i][1].abs()) / scale);
        }
    }
    println!("hydrostatic patch: worst interior residual {worst:.2e} of element force (tol 1e-12)");
    assert!(worst < 1e-12);
}
