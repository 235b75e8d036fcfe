//! The coupling with the real solvers: a micro hex FE block (parent) and a
//! nano SPH lattice box (child) continuing it along x, overlapping by two
//! FE elements.

use coupling::hex::HexParent;
use coupling::sph::SphChild;
use coupling::{replay_child, Blend, Coupler, Participant};
use materials::{Material, MaterialLibrary};
use micro::hex::{box_mesh, BodySpec, HexModel, HexModelSpec};
use nano::{Params, SceneBuilder};

const H: f64 = 1e-6;
const B: f64 = 3e-6;
const FE_X: f64 = 8e-6;
const OVERLAP: f64 = 2e-6;
const SPH_X: f64 = 8e-6;
const DX: f64 = 0.5e-6;

fn iron() -> Material {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials");
    MaterialLibrary::load_dir(dir)
        .unwrap()
        .get("paper.fe")
        .unwrap()
        .clone()
}

fn blend() -> Blend {
    Blend {
        axis: 0,
        start: FE_X - OVERLAP,
        width: OVERLAP,
        sign: 1.0,
    }
}

fn parent(mat: &Material, v: [f64; 3]) -> HexParent {
    let n = [(FE_X / H) as usize, (B / H) as usize, (B / H) as usize];
    let mesh = box_mesh(n[0], n[1], n[2], [[0.0, FE_X], [0.0, B], [0.0, B]]);
    let ne = mesh.elems.len();
    let spec = HexModelSpec::new(
        mesh,
        vec![0; ne],
        vec![BodySpec {
            name: "fe".into(),
            material: mat.clone(),
            velocity: v,
            temperature: 500.0,
        }],
    );
    HexParent::new(HexModel::new(spec).unwrap())
}

fn child(mat: &Material, v: [f64; 3]) -> SphChild {
    let mut sb = SceneBuilder::new(Params::default());
    let m = sb.add_material(mat.clone());
    let lo = [FE_X - OVERLAP, 0.0, 0.0];
    let hi = [FE_X - OVERLAP + SPH_X, B, B];
    sb.add_lattice_body(|_| true, lo, hi, DX, m, v, 500.0, 0);
    SphChild::new(sb.build().unwrap())
}

fn momentum(c: &Coupler<HexParent, SphChild>) -> [f64; 3] {
    let p = c.parent.momentum();
    let q = c.child.model.momentum();
    [p[0] + q[0], p[1] + q[1], p[2] + q[2]]
}

#[test]
fn rigid_translation_3d() {
    let mat = iron();
    let v0 = [25.0, -10.0, 5.0];
    let (p, c) = (parent(&mat, v0), child(&mat, v0));
    let w = 0.8 * p.stable_dt();
    let mut cp = Coupler::new(p, c, blend(), w, false).unwrap();
    for _ in 0..40 {
        cp.step().unwrap();
    }
    let vmax = 25.0f64;
    let fe = cp.parent.model.velocities();
    let sph = cp.child.model.fields().velocity;
    let dv = fe
        .iter()
        .chain(&sph)
        .map(|v| (0..3).map(|a| (v[a] - v0[a]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    println!(
        "3D hex/SPH rigid translation: {} handshake particles, max |v − v0|/|v0|max = {:.2e} (tol 1e-10)",
        cp.map.points(),
        dv / vmax
    );
    assert!(dv / vmax <= 1e-10);
}

/// A velocity pulse in the FE block (x < 3 µm) travels into the SPH box.
fn pulse_run(record: bool) -> Coupler<HexParent, SphChild> {
    let mat = iron();
    let (mut p, c) = (parent(&mat, [0.0; 3]), child(&mat, [0.0; 3]));
    let x0 = p.model.initial_positions().to_vec();
    let nodes: Vec<u32> = (0..x0.len() as u32)
        .filter(|&n| x0[n as usize][0] < 3e-6)
        .collect();
    let dv: Vec<f64> = nodes
        .iter()
        .flat_map(|&n| {
            let x = x0[n as usize][0];
            [
                20.0 * (std::f64::consts::PI * x / 6e-6).cos().powi(2),
                0.0,
                0.0,
            ]
        })
        .collect();
    p.model.coupling_add_velocity(&nodes, &dv);
    let w = 0.8 * p.stable_dt();
    Coupler::new(p, c, blend(), w, record).unwrap()
}

#[test]
fn momentum_and_energy_3d() {
    let mut cp = pulse_run(false);
    let p0 = momentum(&cp);
    let e0 = cp.parent.energy() + cp.child.model.energy().total();
    let pscale = p0[0].abs();
    let t_end = 2.5e-9;
    cp.run_until(t_end).unwrap();
    let p1 = momentum(&cp);
    let e1 = cp.parent.energy() + cp.child.model.energy().total();
    let dp = (0..3).map(|a| (p1[a] - p0[a]).abs()).fold(0.0, f64::max) / pscale;
    let de = (e1 - e0).abs() / e0;
    let sph_p = cp.child.model.momentum()[0] / p0[0];
    println!(
        "  energy: FE {:.4e} J, SPH {:.4e} J ({:?}), initial {e0:.4e} J",
        cp.parent.energy(),
        cp.child.model.energy().total(),
        cp.child.model.energy()
    );
    println!(
        "3D hex/SPH pulse: {} windows, {:.1} SPH sub-steps per window, momentum error {dp:.2e} (tol 1e-10), energy error {de:.2e} (tol 1e-2), momentum share in SPH {sph_p:.3}",
        cp.windows(),
        cp.child.model.steps() as f64 / cp.windows() as f64
    );
    let t = cp.timing;
    println!(
        "  timing: parent {:.3} s, child {:.3} s, mapping {:.4} s, overhead {:.1} %",
        t.parent,
        t.child,
        t.mapping,
        100.0 * t.overhead_fraction()
    );
    assert!(dp <= 1e-10);
    assert!(de <= 1e-2);
    assert!(sph_p > 0.05, "the pulse must reach the SPH box");
}

#[test]
fn replay_real_sph_bitwise() {
    let mut cp = pulse_run(true);
    cp.run_until(1.0e-9).unwrap();
    let rec = cp.recording.take().unwrap();
    let mut fresh = child(&iron(), [0.0; 3]);
    let rep = replay_child(&mut fresh, &blend(), &rec).unwrap();
    let a = cp.child.model.fields();
    let b = fresh.model.fields();
    let same_state = a
        .positions
        .iter()
        .zip(&b.positions)
        .chain(a.velocity.iter().zip(&b.velocity))
        .all(|(x, y)| (0..3).all(|k| x[k].to_bits() == y[k].to_bits()));
    println!(
        "replay of the SPH sub-domain: {} windows, {} mismatched, final state bitwise equal: {same_state} (tol: 0 mismatches)",
        rep.windows,
        rep.mismatched.len()
    );
    assert!(rep.mismatched.is_empty() && same_state && rep.windows > 5);
}
