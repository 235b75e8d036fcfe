//! Rubber rings (Gray, Monaghan & Swift 2001; references.md §5), 2D plane strain at
//! dx = 1 mm: with artificial stress the rings bounce and stay whole; without it
//! the tensile instability tears them.

mod common;
use nano::{metrics, Params, SceneBuilder};

struct Outcome {
    fragments: [usize; 2],
    v_left: f64,
    v0: f64,
    energy_err: f64,
    max_gap: f64,
}

fn run(art_eps: f64) -> Outcome {
    let (e, nu, rho) = (1e7, 0.3975, 1.0);
    let mat = common::elastic_material("rubber", rho, e, nu);
    let c0 = (mat.elastic.bulk / rho).sqrt();
    let v0 = 0.059 * c0;
    let p = Params {
        dim: 2,
        art_stress_eps: art_eps,
        xsph_eps: 0.5,
        ..Params::default()
    };
    let mut b = SceneBuilder::new(p);
    b.h_factor = 1.5;
    let m = b.add_material(mat);
    let dx: f64 = std::env::var("NANO_RINGS_DX")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2e-3);
    let (ri, ro, xc) = (0.03, 0.04, 0.041);
    for (k, s) in [-1.0f64, 1.0].iter().enumerate() {
        let cx = s * xc;
        b.add_lattice_body(
            move |x| {
                let r = ((x[0] - cx).powi(2) + x[1].powi(2)).sqrt();
                r >= ri && r <= ro
            },
            [cx - ro, -ro, 0.0],
            [cx + ro, ro, 0.0],
            dx,
            m,
            [-s * v0, 0.0, 0.0],
            300.0,
            k as u32,
        );
    }
    let mut model = b.build().unwrap();
    model
        .run_until(
            std::env::var("NANO_RINGS_T")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(250e-6),
        )
        .unwrap();
    let f = model.fields();
    let mut fragments = [0; 2];
    let mut vsum = (0.0, 0.0);
    let mut max_gap = 0.0_f64;
    for body in 0..2u32 {
        let idx: Vec<usize> = (0..f.positions.len())
            .filter(|&i| f.body[i] == body)
            .collect();
        fragments[body as usize] = metrics::fragment_count(&f, &idx, 1.5);
        if body == 0 {
            for &i in &idx {
                vsum.0 += f.mass[i] * f.velocity[i][0];
                vsum.1 += f.mass[i];
            }
        }
    }
    // Largest nearest-neighbour distance inside a ring, in spacings.
    for i in 0..f.positions.len() {
        let mut dmin = f64::INFINITY;
        for j in 0..f.positions.len() {
            if i != j && f.body[i] == f.body[j] {
                let d = ((f.positions[i][0] - f.positions[j][0]).powi(2)
                    + (f.positions[i][1] - f.positions[j][1]).powi(2))
                .sqrt();
                dmin = dmin.min(d);
            }
        }
        max_gap = max_gap.max(dmin / dx);
    }
    Outcome {
        fragments,
        v_left: vsum.0 / vsum.1,
        v0,
        energy_err: model.energy().error_rel(),
        max_gap,
    }
}

#[test]
fn rubber_rings_artificial_stress_keeps_them_whole() {
    let with = run(0.3);
    let without = run(0.0);
    for (name, o) in [("with artificial stress", &with), ("without", &without)] {
        println!(
            "rings {name}: fragments {:?}, left ring vx {:.1} m/s (launched +{:.1}), max nearest-neighbour gap {:.2} dx, energy error {:.2e}",
            o.fragments, o.v_left, o.v0, o.max_gap, o.energy_err
        );
    }
    // Bounce: the left ring now moves left; whole: one fragment each.
    assert!(with.v_left < 0.0, "rings did not bounce");
    assert_eq!(with.fragments, [1, 1]);
    assert!(
        without.fragments.iter().sum::<usize>() > 2,
        "expected fracture without artificial stress"
    );
}
