//! Checkpoint and restart of the hex model: a model restored from a state
//! saved at step k continues bitwise identically to an uninterrupted run,
//! with contact active and across (and after) element erosion.

use materials::{JcDamage, MaterialLibrary};
use micro::hex::{HexModel, ImpactScene};
use micro::{FeModel, StateBlob};

fn lib() -> MaterialLibrary {
    MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials")).unwrap()
}

/// A coarse quarter impact with a brittle substrate, so that elements erode
/// within a few hundred steps while the bodies are in contact.
fn eroding_scene() -> ImpactScene {
    let mut s = ImpactScene::cold_spray(&lib());
    s.sphere_n = 6;
    s.block_half_width = 2.0;
    s.block_depth = 2.0;
    s.growth = 1.3;
    s.speed = 800.0;
    s.substrate.damage = Some(JcDamage {
        d1: 0.05,
        d2: 0.0,
        d3: 0.0,
        d4: 0.0,
        d5: 0.0,
    });
    s
}

/// Every float the model exposes, as bits.
fn bits(m: &HexModel) -> Vec<u64> {
    let mut b = Vec::new();
    let f = m.fields();
    for p in f.coords.iter().chain(&f.velocity) {
        b.extend(p.map(f64::to_bits));
    }
    for v in [
        &f.node_mass,
        &f.eps_p,
        &f.temperature,
        &f.damage,
        &f.pressure,
        &f.von_mises,
        &f.volume,
    ] {
        b.extend(v.iter().map(|x| x.to_bits()));
    }
    b.extend(f.eroded.iter().map(|&e| e as u64));
    b.extend(f.node_contact.iter().map(|&e| e as u64));
    for e in 0..m.elements().len() {
        let s = m.element_state(e);
        b.extend(s.pt.s.map(f64::to_bits));
        b.extend(
            [
                s.pt.eps_dot_p,
                s.pt.e_int,
                s.pt.yield_stress,
                s.c,
                s.q,
                s.dt,
                s.hg_work,
            ]
            .map(f64::to_bits),
        );
        for fa in m.element_forces(e) {
            b.extend(fa.map(f64::to_bits));
        }
    }
    let en = m.energy();
    b.extend(
        [
            en.kinetic,
            en.internal,
            en.hourglass,
            en.contact,
            en.eroded,
            en.boundary,
            en.external_work,
            en.initial,
            m.time(),
            m.stable_dt(),
            m.eroded_mass(),
        ]
        .map(f64::to_bits),
    );
    b.push(m.steps());
    b.push(m.live_elements() as u64);
    b
}

/// Runs the scene to `n_end` steps, saving at each step of `save_at`.
/// Returns the final model, the saved states, and the eroded and contact
/// counts at each save.
fn run_saving(
    scene: &ImpactScene,
    n_end: u64,
    save_at: &[u64],
) -> (HexModel, Vec<StateBlob>, Vec<(usize, usize)>) {
    let mut m = scene.build().unwrap();
    let n0 = m.live_elements();
    let mut saved = Vec::new();
    let mut info = Vec::new();
    while m.steps() < n_end {
        if save_at.contains(&m.steps()) {
            saved.push(m.save_state().unwrap());
            info.push((n0 - m.live_elements(), m.contact_nodes()));
        }
        m.step().unwrap();
    }
    (m, saved, info)
}

#[test]
fn restored_hex_model_continues_bitwise() {
    let scene = eroding_scene();
    // Find when contact starts and when the first elements erode.
    let mut probe = scene.build().unwrap();
    let n0 = probe.live_elements();
    let (mut first_contact, mut first_erosion) = (None, None);
    while first_erosion.is_none() && probe.steps() < 3000 {
        probe.step().unwrap();
        if first_contact.is_none() && probe.contact_nodes() > 0 {
            first_contact = Some(probe.steps());
        }
        if probe.live_elements() < n0 {
            first_erosion = Some(probe.steps());
        }
    }
    let (c, e) = (first_contact.unwrap(), first_erosion.unwrap());
    // Saves: in contact before erosion, right after the first erosion, and
    // well after it; the run continues through more erosion.
    let save_at = [c + 5, e, e + 40];
    let n_end = e + 120;
    let (whole, saved, info) = run_saving(&scene, n_end, &save_at);
    let eroded_end = n0 - whole.live_elements();
    println!(
        "contact from step {c}, first erosion at step {e}; {eroded_end} of {n0} elements eroded by step {n_end}"
    );
    assert!(
        eroded_end > info[2].0,
        "erosion continues after the last save"
    );
    let reference = bits(&whole);
    for (k, (blob, (eroded, contact))) in saved.iter().zip(&info).enumerate() {
        // Restore into a fresh model and into one that has already run: no
        // stale state may survive a restore.
        for pre_steps in [0, 37] {
            let mut m = scene.build().unwrap();
            for _ in 0..pre_steps {
                m.step().unwrap();
            }
            m.restore_state(blob).unwrap();
            assert_eq!(m.steps(), save_at[k]);
            while m.steps() < n_end {
                m.step().unwrap();
            }
            let got = bits(&m);
            let differ = got.iter().zip(&reference).filter(|(a, b)| a != b).count();
            println!(
                "restart at step {} ({eroded} eroded, {contact} contact nodes, restored after {pre_steps} steps): \
                 {} values compared bitwise at step {n_end}, {differ} differ (tol 0)",
                save_at[k],
                reference.len(),
            );
            assert_eq!(got.len(), reference.len());
            assert_eq!(differ, 0);
        }
    }
    assert!(info[0].1 > 0, "the first save is taken in contact");
    assert!(info[1].0 > 0 && info[2].0 > 0, "later saves follow erosion");
}

#[test]
fn save_restore_save_round_trips() {
    let scene = eroding_scene();
    let mut m = scene.build().unwrap();
    for _ in 0..200 {
        m.step().unwrap();
    }
    let a = m.save_state().unwrap();
    let mut r = scene.build().unwrap();
    r.restore_state(&a).unwrap();
    let b = r.save_state().unwrap();
    println!(
        "round trip: {} float arrays, {} integer arrays, identical: {}",
        a.f64s.len(),
        a.u64s.len(),
        a == b
    );
    assert!(a == b);
}

#[test]
fn mismatched_checkpoint_is_refused() {
    let scene = eroding_scene();
    let m = scene.build().unwrap();
    let blob = m.save_state().unwrap();
    let mut other_scene = eroding_scene();
    other_scene.sphere_n = 4;
    let mut other = other_scene.build().unwrap();
    let err = other.restore_state(&blob).unwrap_err();
    println!("restore into a different mesh: {err}");
    assert!(err.contains("hex.x"));
    let mut broken = blob.clone();
    broken.u64s.retain(|(n, _)| n != "hex.status");
    let mut same = scene.build().unwrap();
    let err = same.restore_state(&broken).unwrap_err();
    println!("restore without element status: {err}");
    assert!(err.contains("hex.status"));
}
