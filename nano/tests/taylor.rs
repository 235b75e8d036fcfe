//! SPH Taylor bar: 42CrMo4 at 287 m/s on a rigid wall (DynELA benchmark,
//! references.md §4: final length 26.52 mm, foot diameter 11.15 mm at 80 µs).
//! Coarse 3D run; the lead compares with FE (3 % length / 5 % diameter).

mod common;
use nano::{Params, SceneBuilder, Wall};

struct Result {
    length: f64,
    diameter: f64,
    energy_err: f64,
}

fn run(art: f64) -> Result {
    let lib = common::lib();
    let mat = lib.get("literature.crmo4_42").unwrap().clone();
    let dx: f64 = std::env::var("NANO_TAYLOR_DX")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.8e-3);
    let t_end: f64 = std::env::var("NANO_TAYLOR_T")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(80e-6);
    let (l0, r0, v0) = (32.4e-3, 3.2e-3, 287.0);
    let mut b = SceneBuilder::new(Params {
        art_stress_eps: art,
        ..Params::default()
    });
    let m = b.add_material(mat);
    let gap = 1e-3 * dx;
    let (_, n) = b.add_lattice_body(
        |x| x[0] * x[0] + x[1] * x[1] <= r0 * r0,
        [-r0, -r0, gap],
        [r0, r0, gap + l0],
        dx,
        m,
        [0.0, 0.0, -v0],
        293.15,
        0,
    );
    // Rigid, frictionless and elastic (no contact damping), as in the FE benchmark.
    b.add_surface(Box::new(Wall::floor(0.0, 1e15, 0.3).with_restitution(1.0)));
    let mut model = b.build().unwrap();
    model.run_until(t_end).unwrap();
    let f = model.fields();
    let top = f
        .positions
        .iter()
        .map(|p| p[2])
        .fold(f64::NEG_INFINITY, f64::max)
        + 0.5 * dx;
    let zmin = f
        .positions
        .iter()
        .map(|p| p[2])
        .fold(f64::INFINITY, f64::min);
    let foot = f
        .positions
        .iter()
        .filter(|p| p[2] < zmin + 0.5 * dx)
        .map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt())
        .fold(0.0, f64::max)
        + 0.5 * dx;
    let length = top;
    let diameter = 2.0 * foot;
    let ep_max = f.eps_p.iter().cloned().fold(0.0, f64::max);
    let t_max = f.temperature.iter().cloned().fold(0.0, f64::max);
    let e = model.energy();
    let (dl, dd) = (
        (length - 26.52e-3) / 26.52e-3,
        (diameter - 11.15e-3) / 11.15e-3,
    );
    println!(
        "SPH Taylor bar, artificial stress eps {art}, dx {:.2} mm ({n} particles, {} steps): L = {:.2} mm (ref 26.52, {:+.1} %), D = {:.2} mm (ref 11.15, {:+.1} %), eps_p max {ep_max:.2} (ref 1.78), T max {:.0} K (ref 855), energy error {:.2e}, KE left {:.2e}, viscous heat {:.3}, wall {:.3}, artificial {:.3} of initial",
        dx * 1e3,
        model.steps(),
        length * 1e3,
        100.0 * dl,
        diameter * 1e3,
        100.0 * dd,
        t_max,
        e.error_rel(),
        e.kinetic / e.initial,
        e.viscous / e.initial,
        e.boundary / e.initial,
        e.artificial / e.initial
    );
    Result {
        length,
        diameter,
        energy_err: e.error_rel(),
    }
}

/// Run with and without artificial stress: in this compression-dominated
/// plastic flow the Gray–Monaghan–Swift term does net work on the bar (booked
/// as `artificial`, dissipated again by the viscosity), so both are reported.
#[test]
fn taylor_bar_42crmo4_287() {
    for art in [0.0, 0.3] {
        let r = run(art);
        let (dl, dd) = (
            (r.length - 26.52e-3) / 26.52e-3,
            (r.diameter - 11.15e-3) / 11.15e-3,
        );
        // Coarse-resolution sanity bounds (3 % length, 10 % foot diameter at 8
        // particles across); the 3 % / 5 % comparison with FE is the lead's.
        assert!(dl.abs() < 0.03, "length off by {:.1} %", 100.0 * dl);
        assert!(dd.abs() < 0.10, "diameter off by {:.1} %", 100.0 * dd);
        assert!(r.energy_err < 0.01);
    }
}
