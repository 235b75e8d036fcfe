//! The hex penalty contact must not release energy it never stored: a node
//! found behind a face (at the start, behind a face erosion has just
//! exposed, or deeper than one step could take it) is not pushed out; it is
//! resisted only beyond that initial penetration. Unit level (the contact
//! alone, nodes moved by hand) and impact level (a coarse quarter impact
//! whose substrate erodes).

use materials::MaterialLibrary;
use micro::hex::contact::{Contact, ContactInput};
use micro::hex::mesh::face_neighbours;
use micro::hex::{box_mesh, HexMesh, HexModel, ImpactScene};
use micro::{FeModel, StateBlob};

fn lib() -> MaterialLibrary {
    MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials")).unwrap()
}

const H: f64 = 1e-6;
const BULK: f64 = 1.6e11;
const PENALTY: f64 = 0.1;

/// A small cube (body 0, half an element wide, its bottom at `z0`) over the
/// centre of a 3 × 3 × `n_col` block of unit elements (body 1, top at z = 0,
/// its sides and bottom more than one element from the cube). The cube's
/// four bottom nodes are the slaves that meet the centre element's top face.
struct Rig {
    conn: Vec<[u32; 8]>,
    elem_body: Vec<u32>,
    neighbours: Vec<[u32; 6]>,
    x: Vec<[f64; 3]>,
    live: Vec<bool>,
    slaves: Vec<usize>,
    contact: Contact,
}

impl Rig {
    fn new(n_col: usize, z0: f64) -> Rig {
        let cube = box_mesh(
            1,
            1,
            1,
            [
                [1.25 * H, 1.75 * H],
                [1.25 * H, 1.75 * H],
                [z0, z0 + 0.5 * H],
            ],
        );
        let column = box_mesh(
            3,
            3,
            n_col,
            [[0.0, 3.0 * H], [0.0, 3.0 * H], [-(n_col as f64) * H, 0.0]],
        );
        let (mesh, elem_body): (HexMesh, Vec<u32>) = HexMesh::merge(&[&cube, &column]);
        let slaves = (0..cube.nodes.len())
            .filter(|&n| cube.nodes[n][2] == z0)
            .collect();
        let mut contact = Contact::new(vec![(0, 1)]);
        contact.node_scale = vec![1.0; mesh.nodes.len()];
        let mut rig = Rig {
            neighbours: face_neighbours(&mesh.elems),
            live: vec![true; mesh.elems.len()],
            conn: mesh.elems,
            elem_body,
            x: mesh.nodes,
            slaves,
            contact,
        };
        rig.rebuild();
        rig
    }

    fn rebuild(&mut self) {
        let live = |e: usize| self.live[e];
        let no_symmetry = |_: &[u32; 4]| false;
        let inp = ContactInput {
            conn: &self.conn,
            elem_body: &self.elem_body,
            live: &live,
            neighbours: &self.neighbours,
            x: &self.x,
            bulk: &[BULK, BULK],
            penalty: PENALTY,
            on_symmetry: &no_symmetry,
        };
        self.contact.rebuild_surfaces(&inp);
    }

    /// Move the cube rigidly by `dz`, telling the contact how far nodes
    /// moved in the step, as the solver does.
    fn shift(&mut self, dz: f64) {
        // The cube's nodes come first in the merged mesh.
        for p in &mut self.x[..8] {
            p[2] += dz;
        }
        let x = self.x.clone();
        self.contact.advance(dz.abs(), &x);
    }

    /// Contact force on the cube along +z, N.
    fn force_z(&mut self) -> f64 {
        let mut f = vec![[0.0; 3]; self.x.len()];
        let mut flag = vec![false; self.x.len()];
        self.contact.compute(&self.x, &mut f, &mut flag);
        (0..8).map(|n| f[n][2]).sum()
    }

    /// Penetration of the slaves below the plane z = `top`.
    fn pen(&self, top: f64) -> f64 {
        top - self.x[self.slaves[0]][2]
    }

    /// Penalty stiffness of a unit face of a unit element, per slave node.
    fn k() -> f64 {
        // A²/V = H⁴/H³.
        PENALTY * BULK * H
    }
}

/// Drives the cube to penetration `target` below z = `top` in steps of
/// `step`, summing the work the contact does on it (trapezoid in the
/// force, exact for the piecewise linear law). Returns (work, last force).
fn drive(rig: &mut Rig, top: f64, target: f64, step: f64, work: &mut f64) -> f64 {
    let mut f = rig.force_z();
    while (rig.pen(top) - target).abs() > 1e-3 * step {
        let dz = (rig.pen(top) - target).clamp(-step, step);
        rig.shift(dz);
        let f_new = rig.force_z();
        *work += 0.5 * (f + f_new) * dz;
        f = f_new;
    }
    f
}

#[test]
fn node_behind_face_at_first_detection_is_not_expelled() {
    let k4 = 4.0 * Rig::k();
    let step = 1e-3 * H;
    let tol_f = 1e-9;

    // A: initial penetration 0.2 h at t = 0.
    let d0 = 0.2 * H;
    let mut rig = Rig::new(1, -d0);
    let f0 = rig.force_z();
    let mut w = 0.0;
    // Out to 0.1 h: the offset follows, no force.
    let f_out = drive(&mut rig, 0.0, 0.1 * H, step, &mut w);
    let w_out = w;
    // In to 0.3 h: resisted beyond the 0.1 h left of the offset.
    let f_in = drive(&mut rig, 0.0, 0.3 * H, step, &mut w);
    let expect_in = k4 * 0.2 * H;
    // All the way out.
    drive(&mut rig, 0.0, -0.05 * H, step, &mut w);
    let old_release = 0.5 * k4 * d0 * d0;
    println!(
        "A, initial penetration {:.2} h: force at detection {f0:.3e} N (tol 0), out to 0.1 h: force {f_out:.3e} N, contact energy {:.3e} J; \
         in to 0.3 h: force {f_in:.6e} N vs 4k(0.3h - 0.1h) {expect_in:.6e} N (rel tol {tol_f:.0e}); cycle contact energy {:.3e} J \
         (tol >= -1e-9 of {old_release:.3e} J, what a plain penalty releases pushing the node out from {:.2} h)",
        d0 / H,
        0.0 - w_out,
        0.0 - w,
        d0 / H
    );
    assert!(f0 == 0.0 && f_out == 0.0);
    assert!((f_in - expect_in).abs() <= tol_f * expect_in);
    assert!(-w >= -1e-9 * old_release && -w_out >= -1e-9 * old_release);
    let st = rig.contact.save();
    assert!(rig.contact.initial_pairs >= 4 && st.track_offsets.is_empty());

    // B: a face exposed by erosion, 0.15 h in front of nodes that sat
    // 1.15 h deep in the eroded element (beyond its face's depth, unseen).
    let mut rig = Rig::new(3, -1.15 * H);
    let f_before = rig.force_z();
    // The column's top centre element: centroid at (1.5, 1.5, -0.5) h.
    let centroid = |e: usize| -> [f64; 3] {
        std::array::from_fn(|c| {
            rig.conn[e]
                .iter()
                .map(|&n| rig.x[n as usize][c])
                .sum::<f64>()
                / 8.0
        })
    };
    let eroded = (0..rig.conn.len())
        .find(|&e| {
            let c = centroid(e);
            rig.elem_body[e] == 1
                && (c[0] - 1.5 * H).abs() < 0.1 * H
                && (c[1] - 1.5 * H).abs() < 0.1 * H
                && (c[2] + 0.5 * H).abs() < 0.1 * H
        })
        .unwrap();
    rig.live[eroded] = false;
    rig.rebuild();
    let f_exposed = rig.force_z();
    let mut w = 0.0;
    let f_deeper = drive(&mut rig, -H, 0.25 * H, step, &mut w);
    let expect_deeper = k4 * 0.1 * H;
    let f_back = drive(&mut rig, -H, 0.05 * H, step, &mut w);
    drive(&mut rig, -H, -0.05 * H, step, &mut w);
    let old_push = k4 * 0.15 * H;
    println!(
        "B, erosion exposes a face 0.15 h above the nodes: force before {f_before:.3e} N, after the rebuild {f_exposed:.3e} N (tol 0; a plain penalty: {old_push:.3e} N); \
         in to 0.25 h: {f_deeper:.6e} N vs 4k(0.25h - 0.15h) {expect_deeper:.6e} N (rel tol {tol_f:.0e}); back at 0.05 h: {f_back:.3e} N (tol 0); cycle contact energy {:.3e} J (tol >= -1e-9 of {:.3e} J)",
        -w,
        0.5 * k4 * (0.15 * H).powi(2)
    );
    assert!(f_before == 0.0 && f_exposed == 0.0 && f_back == 0.0);
    assert!((f_deeper - expect_deeper).abs() <= tol_f * expect_deeper);
    assert!(-w >= -1e-9 * 0.5 * k4 * (0.15 * H).powi(2));

    // C: an ordinary approach from outside gets the plain penalty force.
    let mut rig = Rig::new(1, 0.01 * H);
    let mut w = 0.0;
    let f_c = drive(&mut rig, 0.0, 0.1 * H, step, &mut w);
    let expect_c = k4 * 0.1 * H;
    let stored = 0.5 * k4 * (0.1 * H).powi(2);
    println!(
        "C, approach from a 0.01 h gap to 0.1 h: force {f_c:.6e} N vs 4k(0.1h) {expect_c:.6e} N (rel tol {tol_f:.0e}); contact energy {:.6e} J vs 2k(0.1h)^2 {stored:.6e} J (rel tol 1e-3: the step that crosses the face)",
        -w
    );
    assert!((f_c - expect_c).abs() <= tol_f * expect_c);
    assert!((-w - stored).abs() <= 1e-3 * stored);

    // D: first found deeper than one step's approach (it entered the
    // face's depth band from below): resisted only by what one step
    // allows, not pushed out from 0.95 h.
    let mut rig = Rig::new(3, -1.2 * H);
    let f_unseen = rig.force_z();
    let mut w = 0.0;
    let f_d = drive(&mut rig, 0.0, 0.95 * H, 0.01 * H, &mut w);
    let allowance = k4 * 5.0 * 0.01 * H;
    let old_d = k4 * 0.95 * H;
    println!(
        "D, node enters the top face's depth band from 1.2 h: force beyond the band {f_unseen:.3e} N (tol 0), first found at 0.95 h: {f_d:.3e} N (tol <= 4k * 5 steps = {allowance:.3e} N; a plain penalty: {old_d:.3e} N)"
    );
    assert!(f_unseen == 0.0 && f_d.abs() <= allowance * (1.0 + 1e-9));
}

/// Cumulative contact energy (the negative of the work the contact did on
/// the bodies) over a coarse quarter impact that erodes the substrate.
/// Before the offsets, newly exposed faces pushed particle nodes out: the
/// contact energy fell from +2.1 % of KE0 at 21 ns to -8.75 % at 30 ns.
/// A restart saved right after an erosion step, with offsets held, continues
/// bitwise.
#[test]
fn eroding_impact_contact_does_not_generate_energy() {
    let mut s = ImpactScene::cold_spray(&lib());
    s.sphere_n = 6;
    s.block_half_width = 2.0;
    s.block_depth = 2.0;
    s.growth = 1.3;
    s.speed = 900.0;
    let t0 = std::time::Instant::now();
    let mut m = s.build().unwrap();
    let n0 = m.live_elements();
    let ke0 = m.energy().kinetic;
    let (mut min_c, mut t_min, mut err) = (0.0_f64, 0.0, 0.0_f64);
    let mut first_erosion = None;
    let mut saved: Option<(StateBlob, u64, usize, usize)> = None;
    while m.time() < 30e-9 {
        let live = m.live_elements();
        m.step().unwrap();
        let e = m.energy();
        if e.contact / ke0 < min_c {
            min_c = e.contact / ke0;
            t_min = m.time();
        }
        err = err.max(e.error_rel());
        if first_erosion.is_none() && m.live_elements() < n0 {
            first_erosion = Some(m.time());
        }
        if saved.is_none() && m.live_elements() < live {
            let blob = m.save_state().unwrap();
            let count = |name: &str| -> usize {
                let f = blob.f64s.iter().find(|(n, _)| n == name);
                let u = blob.u64s.iter().find(|(n, _)| n == name);
                match (f, u) {
                    (Some((_, v)), _) => v.iter().filter(|&&o| o > 0.0).count(),
                    (_, Some((_, v))) => v.len(),
                    _ => 0,
                }
            };
            let (offsets, fresh) = (
                count("hex.contact.track_offsets"),
                count("hex.contact.fresh_faces"),
            );
            if offsets > 0 && fresh > 0 {
                saved = Some((blob, m.steps(), offsets, fresh));
            }
        }
    }
    let e = m.energy();
    let (pairs, max_offset) = m.contact_initial_pairs();
    println!(
        "900 m/s coarse quarter impact, {n0} elements, {} steps in {:.1} s: {} eroded (first at {:.2} ns), {pairs} pairs began with an offset (largest {:.2} um); \
         contact energy / KE0 at 30 ns {:.4} %, minimum {:.4} % at {:.2} ns (tol >= -0.5 %; -8.75 % before the offsets); max energy error {:.3} % (tol 1 %)",
        m.steps(),
        t0.elapsed().as_secs_f64(),
        n0 - m.live_elements(),
        first_erosion.unwrap_or(f64::NAN) * 1e9,
        max_offset * 1e6,
        100.0 * e.contact / ke0,
        100.0 * min_c,
        t_min * 1e9,
        100.0 * err
    );
    assert!(m.live_elements() < n0 && pairs > 0);
    assert!(min_c >= -0.005);
    assert!(err < 0.01);

    // Restart from the save and compare bitwise at the end.
    let (blob, at, offsets, fresh) = saved.expect("an erosion step with offsets held");
    let mut r = s.build().unwrap();
    r.restore_state(&blob).unwrap();
    while r.steps() < m.steps() {
        r.step().unwrap();
    }
    let bits = |x: &HexModel| -> Vec<u64> {
        let mut b: Vec<u64> = x
            .positions()
            .iter()
            .chain(x.velocities())
            .flat_map(|p| p.map(f64::to_bits))
            .collect();
        let e = x.energy();
        b.extend([e.kinetic, e.internal, e.contact, e.eroded].map(f64::to_bits));
        b.push(x.contact_initial_pairs().0);
        b
    };
    let (a, b) = (bits(&m), bits(&r));
    let differ = a.iter().zip(&b).filter(|(p, q)| p != q).count();
    println!(
        "restart at step {at} (just eroded: {fresh} fresh faces, {offsets} pairs holding offsets) to step {}: {} values compared bitwise, {differ} differ (tol 0)",
        m.steps(),
        a.len()
    );
    assert!(a.len() == b.len() && differ == 0);
}
