//! Kernel normalisation and gradient sums on interior lattice particles.

use nano::CubicSpline;

/// Bands of h/Δx (step 0.01 over [1, 2]) where |Σ V W − 1| ≤ 1e-3.
fn bands(ok: &[(f64, bool)]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<(f64, f64)> = None;
    for &(h, good) in ok {
        open = match (open, good) {
            (None, true) => Some((h, h)),
            (Some((a, _)), true) => Some((a, h)),
            (Some(b), false) => {
                out.push(b);
                None
            }
            (None, false) => None,
        };
    }
    out.extend(open);
    out
}

/// Σ V_j W_ij = 1 within 1e-3 and Σ V_j ∇W_ij = 0 within 1e-6 at interior
/// particles of the simple cubic (square, uniform) lattice the scene builder
/// fills. The partition-of-unity error of the cubic spline oscillates with
/// h/Δx; the sweep prints it over h/Δx ∈ [1, 2] in each dimension with the
/// bands that meet 1e-3, and checks that the solver's default h lies in one.
#[test]
fn kernel_partition_of_unity_and_zero_gradient() {
    let mut found = Vec::new();
    for dim in 1..=3 {
        let k = CubicSpline::new(dim);
        let mut ok = Vec::new();
        let mut row = String::new();
        let mut g_max = 0.0f64;
        for step in 0..=100 {
            let hdx = 1.0 + step as f64 * 0.01;
            let (s, g) = k.lattice_sums(hdx);
            g_max = g_max.max(g);
            ok.push((hdx, (s - 1.0).abs() <= 1e-3));
            if step % 5 == 0 {
                row.push_str(&format!(" {hdx:.2}:{:+.1e}", s - 1.0));
            }
        }
        let b = bands(&ok);
        println!("dim {dim}: sum V W - 1 at h/dx ={row}");
        println!(
            "dim {dim}: |1 - sum V W| <= 1e-3 for h/dx in {:?}; max |sum V grad W|*dx over the sweep {g_max:.1e} (tol 1e-6)",
            b
        );
        assert!(g_max <= 1e-6);
        let h0 = nano::default_h_factor(dim);
        let builder_h = nano::SceneBuilder::new(nano::Params {
            dim,
            ..Default::default()
        })
        .h_factor;
        let (s0, g0) = k.lattice_sums(h0);
        println!(
            "dim {dim}: solver default h = {builder_h} dx: sum V W = {s0:.6} (tol |1 - s| <= 1e-3), |sum V grad W|*dx = {g0:.1e} (tol 1e-6)"
        );
        assert_eq!(builder_h, h0);
        assert!((s0 - 1.0).abs() <= 1e-3 && g0 <= 1e-6);
        found.push(b);
    }
    // The bands the scene-builder doc quotes (the 3D 1.25-1.3 of an earlier
    // default is outside: -1.5e-3 and -2.7e-3).
    let inside = |d: usize, a: f64, b: f64| {
        found[d - 1]
            .iter()
            .any(|&(lo, hi)| lo <= a + 1e-9 && b <= hi + 1e-9)
    };
    assert!(inside(1, 1.0, 1.15) && inside(1, 1.72, 2.0));
    assert!(inside(2, 1.15, 1.35) && inside(2, 1.78, 2.0));
    assert!(inside(3, 1.2, 1.23) && inside(3, 1.41, 1.46) && inside(3, 1.77, 2.0));
    assert!(!inside(3, 1.25, 1.25) && !inside(3, 1.3, 1.3));
}

#[test]
fn kernel_integrates_to_one() {
    // Midpoint quadrature of the radial integral.
    for dim in 1..=3 {
        let k = CubicSpline::new(dim);
        let h = 1.0;
        let n = 200_000;
        let dr = 2.0 * h / n as f64;
        let mut s = 0.0;
        for i in 0..n {
            let r = (i as f64 + 0.5) * dr;
            let shell = match dim {
                1 => 2.0,
                2 => 2.0 * std::f64::consts::PI * r,
                _ => 4.0 * std::f64::consts::PI * r * r,
            };
            s += shell * k.w(r, h) * dr;
        }
        println!("dim {dim}: integral of W = {s:.8} (tol 1e-6)");
        assert!((s - 1.0).abs() < 1e-6);
        // dW/dr matches a finite difference.
        let r = 0.7;
        let fd = (k.w(r + 1e-6, h) - k.w(r - 1e-6, h)) / 2e-6;
        assert!((fd - k.dw_dr(r, h)).abs() < 1e-6 * fd.abs().max(1.0));
    }
}
