//! Coupled cases (issue 4): the shipped cases validate, and bad `[coupling]`
//! input exits 2 naming the field.

use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn coupled_cases_validate() {
    for case in [
        "cases/coupled/fe_sph_agglomerate_400.toml",
        "cases/coupled/fe_sph_agglomerate_500.toml",
        "cases/coupled/fe_sph_agglomerate_700.toml",
    ] {
        let p = root().join(case);
        let lc = splat::case::load_case(Some(&p), &[]).unwrap();
        let r = splat::validate::validate(&lc);
        println!(
            "{}: validate → {:?} (expected Ok)",
            p.display(),
            r.as_ref().err()
        );
        assert!(r.is_ok());
    }
}

#[test]
fn bad_coupling_input_exits_2_naming_the_field() {
    let base =
        std::fs::read_to_string(root().join("cases/coupled/fe_sph_agglomerate_500.toml")).unwrap();
    let mats = root().join("cases/materials");
    let bad = [
        (
            "size = \"4 um\"",
            "size = \"12 um\"",
            "coupling.subdomains[0].size",
            "outside the body",
        ),
        (
            "handshake_width = \"1 um\"",
            "handshake_width = \"2.5 um\"",
            "coupling.subdomains[0].handshake_width",
            "wider than its sub-domain",
        ),
        (
            "spacing = \"0.25 um\"",
            "spacing = \"0.02 um\"",
            "coupling.subdomains[0].spacing",
            "memory budget",
        ),
        (
            "window_fe_steps = 1",
            "window_fe_steps = 4",
            "coupling.window_fe_steps",
            "allowed: 1",
        ),
        (
            "record = true",
            "record = true\nbogus = 1",
            "coupling.bogus",
            "unknown field",
        ),
        (
            "angle_deg = 30.0",
            "angle_deg = 75.0",
            "coupling.subdomains[1].angle_deg",
            "0–60",
        ),
    ];
    let dir = std::env::temp_dir().join(format!("splat_coupling_cases_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut failures = 0;
    for (k, (from, to, field, phrase)) in bad.iter().enumerate() {
        assert!(base.contains(from), "{from}");
        let text = format!(
            "materials_dir = \"{}\"\n{}",
            mats.display(),
            base.replacen(from, to, 1)
        );
        let f = dir.join(format!("bad_{k}.toml"));
        std::fs::write(&f, text).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_splat"))
            .arg("check")
            .arg(&f)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let ok = out.status.code() == Some(2) && err.contains(field) && err.contains(phrase);
        println!("{field:<42} exit {:?}  {}", out.status.code(), err.trim());
        if !ok {
            failures += 1;
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(failures, 0);
}

fn small_case(sets: &[&str]) -> splat::case::LoadedCase {
    let p = root().join("cases/coupled/fe_sph_small.toml");
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    splat::case::load_case(Some(&p), &sets).unwrap()
}

#[test]
fn debug_energy_components() {
    let lc = small_case(&[]);
    let (mut st, _) = splat::coupled::state(&lc, 0).unwrap();
    let mut seen = 0;
    for w in 0..80 {
        st.h.step().unwrap();
        let m = &st.h.parent.model;
        let f = micro::FeModel::fields(m);
        let er: Vec<usize> = (0..f.eroded.len()).filter(|&e| f.eroded[e]).collect();
        if er.len() > seen {
            seen = er.len();
            let x0 = m.initial_positions();
            for &e in er.iter().take(6) {
                let el = m.elements()[e];
                let c: Vec<f64> = (0..3)
                    .map(|a| el.iter().map(|&n| x0[n as usize][a]).sum::<f64>() / 8.0)
                    .collect();
                println!(
                    "   w {w} t {:.3e} eroded elem {e} body {} centroid {c:?} damage {}",
                    f.time,
                    m.element_body()[e],
                    f.damage[e]
                );
            }
        }
        if (15..=22).contains(&w) {
            let pf = st.h.children[0].model.fields();
            let (mut rmax, mut zmin, mut vmax) = (0.0f64, 1.0f64, 0.0f64);
            for (i, x) in pf.positions.iter().enumerate() {
                rmax = rmax.max((x[0] * x[0] + x[1] * x[1]).sqrt());
                zmin = zmin.min(x[2]);
                let v = pf.velocity[i];
                vmax = vmax.max((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
            }
            let fv = micro::FeModel::fields(&st.h.parent.model).velocity;
            let fvmax = fv
                .iter()
                .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
                .fold(0.0, f64::max);
            let fvarg = fv
                .iter()
                .position(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() == fvmax)
                .unwrap();
            println!("  w {w}: SPH rmax {rmax:.3e} zmin {zmin:.3e} vmax {vmax:.1} | FE vmax {fvmax:.1} at node {fvarg} x0 {:?} body {}", st.h.parent.model.initial_positions()[fvarg], micro::FeModel::fields(&st.h.parent.model).node_body[fvarg]);
        }
        if w % 10 == 0 {
            let a = st.h.parent.account();
            println!(
                "w {w} FE con {:.3e} hg {:.3e} err {:.3e}",
                a.contact,
                a.hourglass,
                st.account().error_rel()
            );
        }
    }
}
