//! Material definitions and the library read from `cases/materials/*.toml`.
//!
//! A library file holds one table per material. Every group of constants
//! (`density`, `elastic`, `strength`, …) must name its source in the
//! material's `sources` table; loading fails otherwise, so no constant in
//! splat is of unknown origin.

use crate::elastic::{Elastic, ElasticInput};
use crate::eos::{Eos, MieGruneisen};
use crate::jc::JohnsonCook;
use crate::thermal::DEFAULT_TAYLOR_QUINNEY;
use crate::JcDamage;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Deviatoric strength model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Strength {
    /// No deviatoric stress at all (a fluid under shock).
    Hydrodynamic,
    /// Hypoelastic, never yields.
    Elastic,
    JohnsonCook(JohnsonCook),
}

/// A resolved material, all SI.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: String,
    pub density: f64,
    pub elastic: Elastic,
    pub strength: Strength,
    pub damage: Option<JcDamage>,
    pub eos: Eos,
    /// Most tensile pressure allowed (spall cutoff), Pa; `-inf` for none.
    pub pressure_cutoff: f64,
    pub specific_heat: f64,
    pub taylor_quinney: f64,
    /// Thermal conductivity, W/(m·K), for optional conduction.
    pub conductivity: Option<f64>,
    pub description: String,
    /// Where each group of constants came from.
    pub sources: BTreeMap<String, String>,
}

impl Material {
    /// Longitudinal wave speed sqrt((K_t + 4G/3)/ρ) at density ρ and energy E.
    pub fn wave_speed(&self, rho: f64, e_int: f64) -> f64 {
        let g = match self.strength {
            Strength::Hydrodynamic => 0.0,
            _ => self.elastic.shear,
        };
        let k = self
            .eos
            .tangent_bulk(rho, e_int)
            .max(self.elastic.bulk * 1e-3);
        ((k + 4.0 * g / 3.0) / rho).sqrt()
    }

    /// Melt temperature if the strength model has one.
    pub fn melt_temperature(&self) -> Option<f64> {
        match self.strength {
            Strength::JohnsonCook(jc) => Some(jc.t_melt),
            _ => None,
        }
    }

    /// The same material with JC thermal softening switched on or off.
    pub fn with_thermal_softening(mut self, on: bool) -> Self {
        if let Strength::JohnsonCook(jc) = &mut self.strength {
            jc.thermal_softening = on;
        }
        self
    }

    /// The same material with its strength replaced (e.g. hydrodynamic).
    pub fn with_strength(mut self, strength: Strength) -> Self {
        self.strength = strength;
        self
    }
}

/// An error in a material file, naming the file, the field and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {field}: {message}")]
pub struct MaterialError {
    pub file: String,
    pub field: String,
    pub message: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialInput {
    description: String,
    density: f64,
    specific_heat: f64,
    #[serde(default)]
    taylor_quinney: Option<f64>,
    #[serde(default)]
    conductivity: Option<f64>,
    elastic: ElasticInput,
    strength: StrengthInput,
    #[serde(default)]
    damage: Option<DamageInput>,
    eos: EosInput,
    #[serde(default)]
    pressure_cutoff: Option<f64>,
    sources: BTreeMap<String, String>,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
enum StrengthInput {
    Hydrodynamic,
    Elastic,
    JohnsonCook {
        a: f64,
        b: f64,
        n: f64,
        c: f64,
        m: f64,
        t_ref: f64,
        t_melt: f64,
        eps_dot0: f64,
        #[serde(default = "yes")]
        thermal_softening: bool,
    },
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DamageInput {
    d1: f64,
    d2: f64,
    d3: f64,
    d4: f64,
    d5: f64,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
enum EosInput {
    /// p = K μ with K from the elastic constants.
    Linear,
    MieGruneisen {
        c0: f64,
        s1: f64,
        #[serde(default)]
        s2: f64,
        #[serde(default)]
        s3: f64,
        gamma0: f64,
        a: f64,
    },
}

/// Check `lo < v < hi` style ranges and say what is allowed.
fn check(
    file: &str,
    field: &str,
    v: f64,
    ok: impl Fn(f64) -> bool,
    allowed: &str,
) -> Result<(), MaterialError> {
    if v.is_finite() && ok(v) {
        Ok(())
    } else {
        Err(MaterialError {
            file: file.into(),
            field: field.into(),
            message: format!("{v} is out of range; allowed: {allowed}"),
        })
    }
}

impl MaterialInput {
    fn resolve(self, file: &str, name: &str) -> Result<Material, MaterialError> {
        let f = |k: &str| format!("{name}.{k}");
        check(
            file,
            &f("density"),
            self.density,
            |v| v > 0.0,
            "density > 0 kg/m³",
        )?;
        check(
            file,
            &f("specific_heat"),
            self.specific_heat,
            |v| v > 0.0,
            "> 0 J/(kg·K)",
        )?;
        let beta = self.taylor_quinney.unwrap_or(DEFAULT_TAYLOR_QUINNEY);
        check(
            file,
            &f("taylor_quinney"),
            beta,
            |v| (0.0..=1.0).contains(&v),
            "0 ≤ β ≤ 1",
        )?;
        if let Some(k) = self.conductivity {
            check(file, &f("conductivity"), k, |v| v >= 0.0, "≥ 0 W/(m·K)")?;
        }
        match self.elastic {
            ElasticInput::YoungPoisson {
                youngs_modulus,
                poisson_ratio,
            } => {
                check(
                    file,
                    &f("elastic.youngs_modulus"),
                    youngs_modulus,
                    |v| v > 0.0,
                    "> 0 Pa",
                )?;
                check(
                    file,
                    &f("elastic.poisson_ratio"),
                    poisson_ratio,
                    |v| v > -1.0 && v < 0.5,
                    "-1 < ν < 0.5",
                )?;
            }
            ElasticInput::BulkShear {
                bulk_modulus,
                shear_modulus,
            } => {
                check(
                    file,
                    &f("elastic.bulk_modulus"),
                    bulk_modulus,
                    |v| v > 0.0,
                    "> 0 Pa",
                )?;
                check(
                    file,
                    &f("elastic.shear_modulus"),
                    shear_modulus,
                    |v| v > 0.0,
                    "> 0 Pa",
                )?;
            }
        }
        let elastic = self.elastic.resolve();
        let strength = match self.strength {
            StrengthInput::Hydrodynamic => Strength::Hydrodynamic,
            StrengthInput::Elastic => Strength::Elastic,
            StrengthInput::JohnsonCook {
                a,
                b,
                n,
                c,
                m,
                t_ref,
                t_melt,
                eps_dot0,
                thermal_softening,
            } => {
                check(file, &f("strength.a"), a, |v| v > 0.0, "A > 0 Pa")?;
                check(file, &f("strength.b"), b, |v| v >= 0.0, "B ≥ 0 Pa")?;
                check(
                    file,
                    &f("strength.n"),
                    n,
                    |v| v > 0.0 && v <= 1.5,
                    "0 < n ≤ 1.5",
                )?;
                check(
                    file,
                    &f("strength.c"),
                    c,
                    |v| (0.0..1.0).contains(&v),
                    "0 ≤ C < 1",
                )?;
                check(
                    file,
                    &f("strength.m"),
                    m,
                    |v| v > 0.0 && v <= 5.0,
                    "0 < m ≤ 5",
                )?;
                check(file, &f("strength.t_ref"), t_ref, |v| v > 0.0, "> 0 K")?;
                check(
                    file,
                    &f("strength.t_melt"),
                    t_melt,
                    |v| v > t_ref,
                    "t_melt > t_ref",
                )?;
                check(
                    file,
                    &f("strength.eps_dot0"),
                    eps_dot0,
                    |v| v > 0.0,
                    "> 0 1/s",
                )?;
                Strength::JohnsonCook(JohnsonCook {
                    a,
                    b,
                    n,
                    c,
                    m,
                    t_ref,
                    t_melt,
                    eps_dot0,
                    thermal_softening,
                })
            }
        };
        let damage = self.damage.map(|d| JcDamage {
            d1: d.d1,
            d2: d.d2,
            d3: d.d3,
            d4: d.d4,
            d5: d.d5,
        });
        if let Some(d) = &damage {
            for (k, v) in [
                ("d1", d.d1),
                ("d2", d.d2),
                ("d3", d.d3),
                ("d4", d.d4),
                ("d5", d.d5),
            ] {
                check(
                    file,
                    &f(&format!("damage.{k}")),
                    v,
                    |v| v.abs() < 100.0,
                    "|D| < 100",
                )?;
            }
        }
        let eos = match self.eos {
            EosInput::Linear => Eos::Linear {
                rho0: self.density,
                bulk: elastic.bulk,
            },
            EosInput::MieGruneisen {
                c0,
                s1,
                s2,
                s3,
                gamma0,
                a,
            } => {
                check(file, &f("eos.c0"), c0, |v| v > 0.0, "> 0 m/s")?;
                check(
                    file,
                    &f("eos.s1"),
                    s1,
                    |v| (0.0..5.0).contains(&v),
                    "0 ≤ S1 < 5",
                )?;
                check(
                    file,
                    &f("eos.gamma0"),
                    gamma0,
                    |v| (0.0..10.0).contains(&v),
                    "0 ≤ γ0 < 10",
                )?;
                Eos::MieGruneisen(MieGruneisen {
                    rho0: self.density,
                    c0,
                    s1,
                    s2,
                    s3,
                    gamma0,
                    a,
                })
            }
        };
        let pressure_cutoff = self.pressure_cutoff.unwrap_or(f64::NEG_INFINITY);
        if self.pressure_cutoff.is_some() {
            check(
                file,
                &f("pressure_cutoff"),
                pressure_cutoff,
                |v| v <= 0.0,
                "≤ 0 Pa (tension)",
            )?;
        }
        // Every group of constants present must name where it came from.
        let mut groups = vec!["density", "specific_heat", "elastic", "strength", "eos"];
        if damage.is_some() {
            groups.push("damage");
        }
        if self.pressure_cutoff.is_some() {
            groups.push("pressure_cutoff");
        }
        if self.taylor_quinney.is_some() {
            groups.push("taylor_quinney");
        }
        if self.conductivity.is_some() {
            groups.push("conductivity");
        }
        for g in groups {
            if !self.sources.contains_key(g) {
                return Err(MaterialError {
                    file: file.into(),
                    field: f(&format!("sources.{g}")),
                    message: "missing: every constant group must record its source".into(),
                });
            }
        }
        Ok(Material {
            name: name.into(),
            density: self.density,
            elastic,
            strength,
            damage,
            eos,
            pressure_cutoff,
            specific_heat: self.specific_heat,
            taylor_quinney: beta,
            conductivity: self.conductivity,
            description: self.description,
            sources: self.sources,
        })
    }
}

/// 1-based line and column of a byte offset, for error messages.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// Format a TOML error as `file:line:col: message`.
pub fn toml_error(file: &str, text: &str, err: &toml::de::Error) -> String {
    match err.span() {
        Some(span) => {
            let (l, c) = line_col(text, span.start);
            format!("{file}:{l}:{c}: {}", err.message())
        }
        None => format!("{file}: {}", err.message()),
    }
}

/// Materials keyed `file_stem.table` (e.g. `paper.fe`, `literature.ofhc_cu`).
#[derive(Debug, Clone, Default)]
pub struct MaterialLibrary {
    pub materials: BTreeMap<String, Material>,
    pub dir: PathBuf,
}

impl MaterialLibrary {
    /// Parse one library file's text; `stem` prefixes the keys.
    pub fn parse(&mut self, file: &str, stem: &str, text: &str) -> Result<(), MaterialError> {
        let table: BTreeMap<String, MaterialInput> =
            toml::from_str(text).map_err(|e| MaterialError {
                file: file.into(),
                field: String::new(),
                message: toml_error(file, text, &e),
            })?;
        for (name, input) in table {
            let key = format!("{stem}.{name}");
            let mat = input.resolve(file, &key)?;
            self.materials.insert(key, mat);
        }
        Ok(())
    }

    /// Load every `*.toml` in `dir`, in name order.
    pub fn load_dir(dir: impl AsRef<Path>) -> Result<Self, MaterialError> {
        let dir = dir.as_ref();
        let mut lib = MaterialLibrary {
            dir: dir.to_path_buf(),
            ..Default::default()
        };
        let io_err = |e: std::io::Error| MaterialError {
            file: dir.display().to_string(),
            field: String::new(),
            message: e.to_string(),
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io_err)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        for path in files {
            let text = std::fs::read_to_string(&path).map_err(io_err)?;
            let stem = path
                .file_stem()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            lib.parse(&path.display().to_string(), &stem, &text)?;
        }
        Ok(lib)
    }

    pub fn get(&self, key: &str) -> Option<&Material> {
        self.materials.get(key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials");

    #[test]
    fn library_loads_every_set_with_sources() {
        let lib = MaterialLibrary::load_dir(DIR).unwrap();
        for key in [
            "paper.fe",
            "paper.al2024",
            "literature.steel_4340",
            "literature.armco_iron",
            "literature.steel_1006",
            "literature.ofhc_cu",
            "literature.al_2024_t351",
            "literature.crmo4_42",
        ] {
            let m = lib.get(key).unwrap_or_else(|| panic!("missing {key}"));
            println!(
                "{key}: ρ {} c_L {:.0} m/s — {}",
                m.density,
                m.wave_speed(m.density, 0.0),
                m.description
            );
            assert!(!m.sources.is_empty());
        }
    }

    #[test]
    fn missing_source_is_an_error() {
        let text = r#"
[x]
description = "t"
density = 1000.0
specific_heat = 100.0
elastic = { youngs_modulus = 1e9, poisson_ratio = 0.3 }
strength = { model = "elastic" }
eos = { model = "linear" }
[x.sources]
density = "a"
specific_heat = "a"
elastic = "a"
strength = "a"
"#;
        let err = MaterialLibrary::default()
            .parse("t.toml", "t", text)
            .unwrap_err();
        println!("{err}");
        assert_eq!(err.field, "t.x.sources.eos");
    }

    #[test]
    fn poisson_half_is_rejected() {
        let text = r#"
[x]
description = "t"
density = 1000.0
specific_heat = 100.0
elastic = { youngs_modulus = 1e9, poisson_ratio = 0.5 }
strength = { model = "elastic" }
eos = { model = "linear" }
sources = { density = "a", specific_heat = "a", elastic = "a", strength = "a", eos = "a" }
"#;
        let err = MaterialLibrary::default()
            .parse("t.toml", "t", text)
            .unwrap_err();
        println!("{err}");
        assert!(err.to_string().contains("poisson_ratio") && err.to_string().contains("0.5"));
    }
}
