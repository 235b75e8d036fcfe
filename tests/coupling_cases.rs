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
