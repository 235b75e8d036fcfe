//! Element checks: patch test on a distorted mesh, zero hourglass force for
//! linear fields, objectivity under rigid rotation.

#![allow(clippy::needless_range_loop)]

use materials::{MaterialLibrary, PointState, Strength};
use micro::hex::element::{
    add_hourglass, b_matrix, gamma_vectors, update_element, velocity_gradient, ElemParams,
    ElemState,
};
use micro::hex::{box_mesh, BodySpec, HexModel, HexModelSpec, PrescribedVelocity};
use micro::FeModel;

fn elastic() -> materials::Material {
    MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .unwrap()
        .get("literature.crmo4_42")
        .unwrap()
        .clone()
        .with_strength(Strength::Elastic)
}

const A: [[f64; 3]; 3] = [
    [300.0, -120.0, 80.0],
    [50.0, -200.0, 140.0],
    [-90.0, 60.0, 250.0],
];

fn lin(x: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| (0..3).map(|c| A[r][c] * x[c]).sum::<f64>() + [1.0, -2.0, 0.5][r])
}

/// A 3×3×3 box with its interior nodes moved off the grid.
fn distorted_box() -> micro::hex::HexMesh {
    let mut m = box_mesh(3, 3, 3, [[0.0, 3e-3], [0.0, 3e-3], [0.0, 3e-3]]);
    for (i, p) in m.nodes.iter_mut().enumerate() {
        let interior = p.iter().all(|&c| c > 1e-9 && c < 3e-3 - 1e-9);
        if interior {
            let s = (i as f64 * 0.7).sin();
            p[0] += 0.25e-3 * s;
            p[1] += 0.2e-3 * (i as f64 * 1.3).cos();
            p[2] -= 0.22e-3 * s;
        }
    }
    m
}

#[test]
fn linear_field_patch_and_hourglass() {
    let m = distorted_box();
    m.check_jacobians().unwrap();
    // Element level: exact gradient, zero hourglass force.
    let mut worst_l = 0.0_f64;
    let mut worst_hg = 0.0_f64;
    for e in 0..m.elems.len() {
        let x = m.element_coords(e);
        let v: [[f64; 3]; 8] = std::array::from_fn(|i| lin(x[i]));
        let (b, vol) = b_matrix(&x);
        let l = velocity_gradient(&v, &b, vol);
        for r in 0..3 {
            for c in 0..3 {
                worst_l = worst_l.max((l[r][c] - A[r][c]).abs() / 300.0);
            }
        }
        let g = gamma_vectors(&x, &b, vol);
        let mut f = [[0.0; 3]; 8];
        let p = add_hourglass(&g, &v, 1.0, &mut f);
        let vscale = v.iter().flatten().fold(0.0_f64, |a, b| a.max(b.abs()));
        worst_hg = worst_hg.max(f.iter().flatten().fold(0.0_f64, |a, b| a.max(b.abs())) / vscale);
        assert!(p.abs() <= 1e-20 * vscale * vscale);
    }
    println!(
        "patch (element level): gradient error {worst_l:.2e} (tol 1e-12), hourglass force/|v| {worst_hg:.2e} (tol 1e-12)"
    );
    assert!(worst_l < 1e-12 && worst_hg < 1e-12);

    // Model level: every node driven with v = A x0 + b; all elements carry
    // the same stress and no hourglass work is done.
    let ne = m.elems.len();
    let presc: Vec<PrescribedVelocity> = (0..m.nodes.len())
        .map(|n| PrescribedVelocity {
            nodes: vec![n as u32],
            velocity: lin(m.nodes[n]),
            until: f64::INFINITY,
        })
        .collect();
    let body = BodySpec {
        name: "patch".into(),
        material: elastic(),
        velocity: [0.0; 3],
        temperature: 293.15,
    };
    let mut spec = HexModelSpec::new(m, vec![0; ne], vec![body]);
    spec.prescribed_velocity = presc;
    let mut model = HexModel::new(spec).unwrap();
    for _ in 0..20 {
        model.step().unwrap();
    }
    let st: Vec<[f64; 4]> = model
        .element_states()
        .iter()
        .map(|s| [s.pt.s[0], s.pt.s[3], s.pt.s[5], s.pt.p])
        .collect();
    let scale = st[0].iter().fold(0.0_f64, |a, b| a.max(b.abs()));
    let first = st[0];
    let spread = st
        .iter()
        .flat_map(|s| (0..4).map(move |k| (s[k] - first[k]).abs()))
        .fold(0.0, f64::max);
    let e = model.energy();
    println!(
        "patch (model, {} steps): stress spread / max {:.2e} (tol 1e-9), |σ| {:.3e} Pa, hourglass work {:.2e} J vs internal {:.3e} J",
        model.steps(),
        spread / scale,
        scale,
        e.hourglass,
        e.internal
    );
    assert!(scale > 1e5);
    assert!(spread / scale < 1e-9);
    assert!(e.hourglass.abs() < 1e-12 * e.internal.abs());
}

fn rot_z(theta: f64, p: [f64; 3]) -> [f64; 3] {
    let (s, c) = theta.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
}

#[test]
fn rigid_rotation_is_objective() {
    let mat = elastic();
    let m = distorted_box();
    let x0 = m.element_coords(13);
    let prm = ElemParams {
        q_lin: 0.06,
        q_quad: 1.5,
        hourglass: 0.1,
    };
    let (_, vol0) = b_matrix(&x0);
    let c0 = mat.wave_speed(mat.density, 0.0);
    let run = |s0: [f64; 6]| -> (ElemState, f64) {
        let mut st = ElemState {
            pt: PointState {
                s: s0,
                ..PointState::new(293.15)
            },
            vol: vol0,
            c: c0,
            ..Default::default()
        };
        let n = 2000;
        let dt = 1e-8;
        let dtheta = std::f64::consts::FRAC_PI_2 / n as f64;
        let mut fmax = 0.0_f64;
        for k in 0..n {
            let xa = x0.map(|p| rot_z(k as f64 * dtheta, p));
            let xb = x0.map(|p| rot_z((k + 1) as f64 * dtheta, p));
            let v: [[f64; 3]; 8] =
                std::array::from_fn(|i| std::array::from_fn(|c| (xb[i][c] - xa[i][c]) / dt));
            let mut f = [[0.0; 3]; 8];
            let prev = st;
            update_element(&mat, &prm, vol0, &prev, &mut st, &xb, &v, dt, &mut f);
            if s0 == [0.0; 6] {
                fmax = fmax.max(f.iter().flatten().fold(0.0_f64, |a, b| a.max(b.abs())));
            }
        }
        (st, fmax)
    };
    let (st, _) = run([0.0; 6]);
    let vm = st.pt.von_mises();
    println!(
        "rigid rotation 90°, no prestress: von Mises {vm:.2e} Pa, p {:.2e} Pa (tol 1 Pa)",
        st.pt.p
    );
    assert!(vm < 1.0 && st.pt.p.abs() < 1.0);
    // A deviatoric prestress s_xx = 2a, s_yy = s_zz = −a is carried round:
    // after 90° about z it becomes s_yy = 2a.
    let a = 100e6;
    let (st, _) = run([2.0 * a, -a, -a, 0.0, 0.0, 0.0]);
    let s = st.pt.s;
    let err =
        ((s[0] + a).abs() + (s[1] - 2.0 * a).abs() + (s[2] + a).abs() + s[3].abs()) / (2.0 * a);
    println!(
        "rigid rotation 90° with prestress: s = [{:.4e}, {:.4e}, {:.4e}, {:.2e}] vs [-1e8, 2e8, -1e8, 0], rel error {err:.2e} (tol 1e-2)",
        s[0], s[1], s[2], s[3]
    );
    assert!(err < 1e-2);
}
