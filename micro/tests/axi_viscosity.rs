//! Bulk-viscosity length of the axisymmetric quad: √A for ordinary
//! elements, a few thicknesses for a sliver (issue 2: crushed rim slivers at
//! 900 m/s fed their q work back as energy from nothing).

use micro::axi::element::{bulk_viscosity, char_length, geometry, viscosity_length};

/// Rectangle a (along r) × b (along z) at radius r0, counter-clockwise.
fn rect(r0: f64, a: f64, b: f64) -> [[f64; 2]; 4] {
    [[r0, 0.0], [r0 + a, 0.0], [r0 + a, b], [r0, b]]
}

#[test]
fn ordinary_elements_keep_sqrt_area() {
    // Every rectangle up to aspect ratio 7.9 keeps l = √A exactly (so the
    // viscosity of ordinary meshes is unchanged, bitwise).
    for k in [1.0, 1.5, 2.0, 4.0, 7.0, 7.8] {
        let x = rect(5e-6, k * 0.5e-6, 0.5e-6);
        let g = geometry(&x);
        let l = viscosity_length(g.area, char_length(&x, g.area));
        println!(
            "aspect {k}: l_q / √A = {} (tol: exactly 1)",
            l / g.area.sqrt()
        );
        assert_eq!(l.to_bits(), g.area.sqrt().to_bits());
    }
}

#[test]
fn sliver_viscosity_scales_with_its_thickness() {
    // A 1D von Neumann–Richtmyer viscosity of an element crushed across its
    // thickness h with a velocity jump Δu is q = q2 ρ Δu². A sliver 40 h long
    // with l = √A would get 40 times that; the limited length keeps it within
    // (2√2)² = 8 times, whatever the aspect ratio.
    let (rho, c, q2, h, du) = (7870.0, 4600.0, 1.5, 25e-9, 1000.0);
    for k in [10.0, 40.0, 200.0] {
        let x = rect(9e-6, k * h, h);
        let g = geometry(&x);
        let l = viscosity_length(g.area, char_length(&x, g.area));
        let rate = -du / h; // volume rate of the crushing (1/s)
        let q = bulk_viscosity(0.0, q2, rho, c, l, rate);
        let q_sqrt_a = bulk_viscosity(0.0, q2, rho, c, g.area.sqrt(), rate);
        let q_1d = q2 * rho * du * du;
        println!(
            "aspect {k}: q / q_1D = {:.3} (tol ≤ 8), with l = √A it would be {:.1}",
            q / q_1d,
            q_sqrt_a / q_1d
        );
        assert!(q / q_1d <= 8.0 + 1e-9 && q / q_1d > 7.0);
        assert!((q_sqrt_a / q_1d - k).abs() < 1e-6 * k);
    }
}
