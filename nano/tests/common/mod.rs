#![allow(dead_code)]
use materials::{Elastic, Eos, Material, MaterialLibrary, Strength};
use std::collections::BTreeMap;

pub fn lib() -> MaterialLibrary {
    MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials")).unwrap()
}

/// A linear-elastic material with a linear EOS (K from E, ν).
pub fn elastic_material(name: &str, rho: f64, e: f64, nu: f64) -> Material {
    let el = Elastic::from_e_nu(e, nu);
    Material {
        name: name.into(),
        density: rho,
        elastic: el,
        strength: Strength::Elastic,
        damage: None,
        eos: Eos::Linear {
            rho0: rho,
            bulk: el.bulk,
        },
        pressure_cutoff: f64::NEG_INFINITY,
        specific_heat: 1000.0,
        taylor_quinney: 0.9,
        conductivity: None,
        description: "test elastic material".into(),
        sources: BTreeMap::new(),
    }
}
