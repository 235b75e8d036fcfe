//! Mesher checks: volumes, positive Jacobians, exact symmetry planes,
//! grading, element quality.

#![allow(clippy::needless_range_loop)]

use micro::hex::element::b_matrix;
use micro::hex::mesh::corner_jacobians;
use micro::hex::{box_mesh, cylinder, graded_block, hex_sphere, HexMesh, Part};
use std::f64::consts::PI;

/// Smallest scaled corner Jacobian (1 for a cube, → 0 when degenerate).
fn min_scaled_jacobian(m: &HexMesh) -> f64 {
    let mut worst = f64::INFINITY;
    for e in 0..m.elems.len() {
        let x = m.element_coords(e);
        let j = corner_jacobians(&x);
        let (_, vol) = b_matrix(&x);
        for v in j {
            worst = worst.min(v / vol);
        }
    }
    worst
}

fn max_edge_ratio(m: &HexMesh) -> f64 {
    const EDGES: [[usize; 2]; 12] = [
        [0, 1],
        [1, 2],
        [2, 3],
        [3, 0],
        [4, 5],
        [5, 6],
        [6, 7],
        [7, 4],
        [0, 4],
        [1, 5],
        [2, 6],
        [3, 7],
    ];
    let mut worst = 0.0_f64;
    for e in 0..m.elems.len() {
        let x = m.element_coords(e);
        let l: Vec<f64> = EDGES
            .iter()
            .map(|[a, b]| {
                (0..3)
                    .map(|c| (x[*a][c] - x[*b][c]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let lo = l.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = l.iter().cloned().fold(0.0, f64::max);
        worst = worst.max(hi / lo);
    }
    worst
}

#[test]
fn sphere_volume_quality_and_cuts() {
    let r = 10e-6;
    let c = [1e-6, -2e-6, 12e-6];
    let full = hex_sphere(c, r, 8, Part::Full);
    full.check_jacobians().unwrap();
    let v = full.total_volume();
    let v_exact = 4.0 / 3.0 * PI * r.powi(3);
    let sj = min_scaled_jacobian(&full);
    let ar = max_edge_ratio(&full);
    println!(
        "sphere n=8: {} elements, volume {:.4} % of 4/3 pi r^3 (tol 2 %), min scaled Jacobian {sj:.3} (> 0.3), max edge ratio {ar:.2} (< 3)",
        full.elems.len(),
        100.0 * v / v_exact
    );
    assert!((v / v_exact - 1.0).abs() < 0.02);
    assert!(sj > 0.3 && ar < 3.0);
    for part in [Part::Half, Part::Quarter] {
        let m = hex_sphere(c, r, 8, part);
        m.check_jacobians().unwrap();
        let frac = if part == Part::Half { 0.5 } else { 0.25 };
        let rel = m.total_volume() / (frac * v) - 1.0;
        // Nodes near a cut plane lie exactly on it; nothing is on the wrong side.
        let on_x = m.nodes.iter().filter(|p| p[0] == c[0]).count();
        let near_x = m
            .nodes
            .iter()
            .filter(|p| (p[0] - c[0]).abs() < 1e-3 * r)
            .count();
        assert!(m.nodes.iter().all(|p| p[0] >= c[0]));
        if part == Part::Quarter {
            assert!(m.nodes.iter().all(|p| p[1] >= c[1]));
            let near_y = m
                .nodes
                .iter()
                .filter(|p| (p[1] - c[1]).abs() < 1e-3 * r)
                .count();
            let on_y = m.nodes.iter().filter(|p| p[1] == c[1]).count();
            assert_eq!(near_y, on_y);
        }
        println!(
            "sphere {part:?}: {} elements, volume vs fraction of full {rel:.2e}, {on_x} nodes exactly on x = cx",
            m.elems.len()
        );
        assert!(rel.abs() < 1e-12);
        assert_eq!(on_x, near_x);
        assert!(on_x > 0);
    }
}

#[test]
fn cylinder_volume_and_quality() {
    let (r, l) = (3.2e-3, 32.4e-3);
    for part in [Part::Full, Part::Quarter] {
        let m = cylinder(r, l, 6, 20, part);
        m.check_jacobians().unwrap();
        let frac = if part == Part::Full { 1.0 } else { 0.25 };
        let v = m.total_volume() / (frac * PI * r * r * l);
        let sj = min_scaled_jacobian(&m);
        println!(
            "cylinder {part:?}: {} elements, volume {:.3} % of exact (tol 1.5 %), min scaled Jacobian {sj:.3}",
            m.elems.len(),
            100.0 * v
        );
        assert!((v - 1.0).abs() < 0.015);
        assert!(sj > 0.3);
    }
}

#[test]
fn graded_block_sizes() {
    let (fine, ext, g) = (0.5e-6, 10e-6, 1.2);
    let m = graded_block(
        [0.0, 30e-6],
        [0.0, 30e-6],
        [-30e-6, 0.0],
        fine,
        ext,
        g,
        Part::Quarter,
    );
    m.check_jacobians().unwrap();
    let v = m.total_volume();
    assert!((v / 27e-15 - 1.0).abs() < 1e-9);
    // The element at the impact corner has the fine size; the far corner is coarse.
    let near = (0..m.elems.len())
        .min_by(|&a, &b| {
            let ca = m.centroid(a);
            let cb = m.centroid(b);
            (ca[0] + ca[1] - ca[2]).total_cmp(&(cb[0] + cb[1] - cb[2]))
        })
        .unwrap();
    let h_near = m.volume(near).cbrt();
    let h_max = (0..m.elems.len())
        .map(|e| m.volume(e).cbrt())
        .fold(0.0, f64::max);
    // Size ratio of neighbours along the axes stays at the growth factor.
    let xs: Vec<f64> = {
        let mut xs: Vec<f64> = m.nodes.iter().map(|p| p[0]).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        xs
    };
    let worst_ratio = xs
        .windows(3)
        .map(|w| (w[2] - w[1]) / (w[1] - w[0]))
        .fold(0.0, f64::max);
    println!(
        "graded block: {} elements, impact element {:.3} um (fine {:.3}), largest {:.2} um, worst neighbour ratio {worst_ratio:.3} (<= {g} + 5 %)",
        m.elems.len(),
        h_near * 1e6,
        fine * 1e6,
        h_max * 1e6
    );
    assert!((h_near / fine - 1.0).abs() < 1e-6);
    assert!(h_max > 5.0 * fine);
    assert!(worst_ratio <= g * 1.05 + 1e-9);
    let b = box_mesh(2, 3, 4, [[0.0, 1.0], [0.0, 2.0], [0.0, 3.0]]);
    b.check_jacobians().unwrap();
    assert!((b.total_volume() - 6.0).abs() < 1e-12);
}
