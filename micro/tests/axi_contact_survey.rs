//! Seed impact survey (ignored; run with `--ignored --nocapture`): 20 µm
//! `paper.fe` (500 K) on `paper.al2024` (300 K) at 300–900 m/s, 20 elements
//! per radius, 50 ns. Prints energy error, contact, eroded and hourglass
//! energies, flattening r_max/R0, crater depth and the number of particle
//! nodes inside live substrate elements.

use micro::axi::{AxiModel, SphereImpact};
use micro::{FeModel, Fields};

/// Nodes of body `slave` lying inside a live element of body `master` by
/// more than `tol_frac` of that element's size.
pub fn nodes_inside(f: &Fields, slave: u32, master: u32, tol_frac: f64) -> usize {
    let p2 = |i: u32| {
        let c = f.coords[i as usize];
        [c[0], c[1]]
    };
    let mut count = 0;
    for (n, &b) in f.node_body.iter().enumerate() {
        if b != slave {
            continue;
        }
        let s = p2(n as u32);
        let inside = f.cells.iter().enumerate().any(|(e, q)| {
            if f.cell_body[e] != master || f.eroded[e] {
                return false;
            }
            let x = [p2(q[0]), p2(q[1]), p2(q[2]), p2(q[3])];
            let area = 0.5
                * ((x[2][0] - x[0][0]) * (x[3][1] - x[1][1])
                    - (x[3][0] - x[1][0]) * (x[2][1] - x[0][1]));
            let tol = tol_frac * area.abs().sqrt();
            (0..4).all(|k| {
                let (a, c) = (x[k], x[(k + 1) & 3]);
                let t = [c[0] - a[0], c[1] - a[1]];
                let l = (t[0] * t[0] + t[1] * t[1]).sqrt();
                (t[0] * (s[1] - a[1]) - t[1] * (s[0] - a[0])) / l > tol
            })
        });
        count += inside as usize;
    }
    count
}

#[test]
#[ignore]
fn seed_impact_survey() {
    let lib = materials::MaterialLibrary::load_dir(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/materials"
    ))
    .unwrap();
    let fe = lib.get("paper.fe").unwrap().clone();
    let al = lib.get("paper.al2024").unwrap().clone();
    let erosion = std::env::var("SURVEY_NO_EROSION").is_err();
    let r0 = 10e-6;
    println!("v m/s | err | contact/E0 | eroded/E0 | HG/IE | r_max/R0 | crater µm | inside(0.01h) | particle | status");
    for v in [300.0, 500.0, 700.0, 900.0] {
        let mut scene = SphereImpact::new(fe.clone(), al.clone(), 20e-6, v);
        scene.elems_per_radius = 20;
        scene.params.erosion = erosion;
        let mut m = AxiModel::new(scene.spec()).unwrap();
        let mut status = "ok".to_string();
        while m.time() < 50e-9 {
            if let Err(e) = m.step() {
                status = format!("{e}");
                break;
            }
        }
        let f = m.fields();
        let e = m.energy();
        // Only nodes still attached to a live element.
        let mut live = vec![false; f.coords.len()];
        for (e, q) in f.cells.iter().enumerate() {
            if !f.eroded[e] {
                q[..4].iter().for_each(|&n| live[n as usize] = true);
            }
        }
        let rmax = (0..f.coords.len())
            .filter(|&i| f.node_body[i] == 0 && live[i])
            .fold(0.0_f64, |a, i| a.max(f.coords[i][0]));
        // Crater depth: the lowest node on the free surface of the live
        // substrate (edges of one live substrate element) within r < R0,
        // above z = −2 R0 (so the base is excluded).
        let mut edges = std::collections::HashMap::new();
        for (e, q) in f.cells.iter().enumerate() {
            if f.cell_body[e] == 1 && !f.eroded[e] {
                for k in 0..4 {
                    let (a, b) = (q[k], q[(k + 1) & 3]);
                    *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                }
            }
        }
        let mut crater = 0.0_f64;
        for (&(a, b), &c) in &edges {
            if f.coords0[a as usize][0] < 1e-12 && f.coords0[b as usize][0] < 1e-12 {
                continue; // on the axis
            }
            for n in [a, b] {
                let p = f.coords[n as usize];
                if c == 1 && p[0] < r0 && p[1] > -2.0 * r0 {
                    crater = crater.max(-p[1]);
                }
            }
        }
        let inside = nodes_inside(&f, 0, 1, 0.01);
        let (mut pz, mut mp) = (0.0, 0.0);
        for i in 0..f.coords.len() {
            if f.node_body[i] == 0 {
                pz += f.node_mass[i] * f.velocity[i][1];
                mp += f.node_mass[i];
            }
        }
        let n_contact = f.node_contact.iter().filter(|&&c| c).count();
        println!(
            "{v:.0} | {:.2e} | {:+.3e} | {:.3e} | {:.3} | {:.3} | {:.3} | {inside} | v_com {:.1} m/s, {n_contact} contact nodes, t={:.1} ns {status}",
            e.error_rel(),
            e.contact / e.initial,
            e.eroded / e.initial,
            e.hourglass_over_internal(),
            rmax / r0,
            crater * 1e6,
            pz / mp,
            m.time() * 1e9
        );
    }
}
