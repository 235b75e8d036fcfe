//! Declarative case files (TOML). Unknown keys are rejected; every error
//! names the file, the field (with line and column where there is one) and
//! what is allowed, and the CLI exits 2 on it.

use crate::units::{Length, Speed, SurfaceEnergy, Temperature, Time};
use materials::library::{line_col, MaterialLibrary};
use materials::Material;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A bad case: exit code 2.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{location}: {field}{sep}{message}", sep = if field.is_empty() { "" } else { ": " })]
pub struct CaseError {
    /// `file` or `file:line:col`.
    pub location: String,
    pub field: String,
    pub message: String,
}

impl CaseError {
    pub fn new(
        location: impl Into<String>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        CaseError {
            location: location.into(),
            field: field.into(),
            message: message.into(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// Particle(s) on a substrate.
    Impact,
    /// Taylor bar on a rigid wall.
    Taylor,
    /// Flyer plate on a target in uniaxial strain.
    PlateImpact,
    /// Elastic wave in a column in uniaxial strain.
    ElasticWave,
    /// SPH agglomerate onto the FE substrate (`[substrate]`, state 2), a
    /// wall (its Hertz half-space stand-in) or a disperse bed (state 3).
    AgglomerateImpact,
    /// Micro FE parent with nano SPH sub-domains (see `scene_coupled`).
    Coupled,
}

/// Model reduction: the cheapest geometry the scene's symmetry allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Geometry {
    Axisymmetric,
    Quarter,
    Half,
    Full,
    /// The cheapest the scene allows; resolved when the case is parsed, so no
    /// solver ever sees it (see [`pick_geometry`]).
    Auto,
}

/// The cheapest geometry the scene's symmetry allows, and why.
pub fn pick_geometry(case: &Case) -> (Geometry, &'static str) {
    match case.kind {
        Kind::Impact if case.second_particle.is_some() => (
            Geometry::Half,
            "two particles whose axes lie in one plane: that plane is a symmetry plane",
        ),
        Kind::Impact => (
            Geometry::Axisymmetric,
            "one particle on the impact axis: the scene is axisymmetric",
        ),
        Kind::Taylor => (
            Geometry::Axisymmetric,
            "a cylinder striking a wall along its axis: the scene is axisymmetric",
        ),
        Kind::PlateImpact | Kind::ElasticWave => (
            Geometry::Axisymmetric,
            "uniaxial strain: a column of axisymmetric quads carries it",
        ),
        Kind::AgglomerateImpact => (
            Geometry::Full,
            "a random packing of primaries has no symmetry plane",
        ),
        Kind::Coupled => (
            Geometry::Full,
            "SPH sub-domains cannot honour symmetry planes (no mirror particles)",
        ),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StrengthOverride {
    /// As the material file says.
    Material,
    Hydrodynamic,
    Elastic,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub kind: Kind,
    /// Absent or "auto": the cheapest the scene allows.
    #[serde(default = "auto_geometry")]
    pub geometry: Geometry,
    /// Set when the geometry was picked (absent or "auto"): the reason.
    #[serde(skip)]
    pub geometry_picked: Option<&'static str>,
    pub end_time: Time,
    /// Number of field frames written to fields.h5 (besides t = 0).
    #[serde(default = "default_frames")]
    pub frames: usize,
    /// Folder of material libraries, relative to the case file.
    #[serde(default)]
    pub materials_dir: Option<PathBuf>,
    #[serde(default)]
    pub solver: SolverInput,
    #[serde(default)]
    pub particle: Option<ParticleInput>,
    #[serde(default)]
    pub second_particle: Option<SecondParticleInput>,
    #[serde(default)]
    pub substrate: Option<SubstrateInput>,
    #[serde(default)]
    pub bar: Option<BarInput>,
    #[serde(default)]
    pub flyer: Option<PlateInput>,
    #[serde(default)]
    pub target: Option<PlateInput>,
    #[serde(default)]
    pub column: Option<ColumnInput>,
    #[serde(default)]
    pub agglomerate: Option<AgglomerateInput>,
    #[serde(default)]
    pub bed: Option<BedInput>,
    #[serde(default)]
    pub wall: Option<WallInput>,
    #[serde(default)]
    pub sph: SphInput,
    /// The coupling tables (`[coupling]`, `[[coupling.subdomains]]`), parsed
    /// strictly by `scene_coupled`.
    #[serde(default)]
    pub coupling: Option<toml::Table>,
    #[serde(default)]
    pub probes: Vec<ProbeInput>,
    /// Acceptance checks a test (or `splat check --expect`) applies to summary metrics.
    #[serde(default)]
    pub expect: Vec<Expectation>,
}

fn auto_geometry() -> Geometry {
    Geometry::Auto
}

fn default_frames() -> usize {
    10
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SolverInput {
    pub dt_safety: Option<f64>,
    pub bulk_q_linear: Option<f64>,
    pub bulk_q_quadratic: Option<f64>,
    pub hourglass: Option<f64>,
    pub contact_penalty: Option<f64>,
    pub erosion: Option<bool>,
    pub erode_on_failure: Option<bool>,
    pub thermal_softening: Option<bool>,
    /// Stop the run when the energy balance error exceeds this fraction.
    pub energy_error_limit: Option<f64>,
    /// Stop the run when, at its recent mean step, it would need more than
    /// this many times the steps its first step promised (end_time / first
    /// dt): a time step that has shrunk far but not to the collapse ratio.
    pub step_budget: Option<f64>,
    /// Implicit heat conduction within each FE body (`scene::has_fe`):
    /// true, false (adiabatic, as the seed) or "auto" (the default: on where
    /// the Fourier number says it matters, `reduction::conduction_matters`).
    pub conduction: Option<Conduction>,
    /// Mechanical steps per conduction solve (default
    /// `scene::DEFAULT_CONDUCTION_EVERY`).
    pub conduction_every_steps: Option<u32>,
}

/// `solver.conduction`: a switch, or "auto" for the model plan to decide.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Conduction {
    Off,
    On,
    Auto,
}

impl<'de> Deserialize<'de> for Conduction {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Switch;
        impl serde::de::Visitor<'_> for Switch {
            type Value = Conduction;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("true, false or \"auto\"")
            }
            fn visit_bool<E: serde::de::Error>(self, on: bool) -> Result<Conduction, E> {
                Ok(if on { Conduction::On } else { Conduction::Off })
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Conduction, E> {
                match v {
                    "auto" => Ok(Conduction::Auto),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(Switch)
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleInput {
    pub material: String,
    pub diameter: Length,
    pub velocity: Speed,
    pub temperature: Temperature,
    /// Elements across the diameter.
    pub elements_across: usize,
    /// Gap between the particle and the substrate at t = 0.
    #[serde(default)]
    pub gap: Length,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SecondParticleInput {
    /// Lateral offset of its axis from the first particle's axis.
    pub offset: Length,
    /// Gap above the first particle's top at t = 0.
    pub gap: Length,
    #[serde(default)]
    pub velocity: Option<Speed>,
    #[serde(default)]
    pub temperature: Option<Temperature>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubstrateInput {
    pub material: String,
    pub temperature: Temperature,
    /// Half-width (radius for axisymmetric) of the modelled block.
    pub half_width: Length,
    pub depth: Length,
    /// Element size under the impact.
    pub fine_size: Length,
    /// Extent of the fine zone from the impact axis and the surface.
    pub fine_extent: Length,
    #[serde(default = "default_growth")]
    pub growth: f64,
    #[serde(default = "yes")]
    pub non_reflecting: bool,
}

fn default_growth() -> f64 {
    1.15
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarInput {
    pub material: String,
    pub radius: Length,
    pub length: Length,
    pub velocity: Speed,
    pub temperature: Temperature,
    pub elements_radial: usize,
    pub elements_axial: usize,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlateInput {
    pub material: String,
    pub thickness: Length,
    #[serde(default)]
    pub velocity: Speed,
    #[serde(default = "room")]
    pub temperature: Temperature,
    #[serde(default = "strength_default")]
    pub strength: StrengthOverride,
    pub elements: usize,
}

fn room() -> Temperature {
    Temperature(293.15)
}

fn strength_default() -> StrengthOverride {
    StrengthOverride::Material
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColumnInput {
    pub material: String,
    pub length: Length,
    pub elements: usize,
    /// Velocity imposed on the loaded end for `pulse_duration`.
    pub pulse_velocity: Speed,
    pub pulse_duration: Time,
    #[serde(default = "elastic_strength")]
    pub strength: StrengthOverride,
}

fn elastic_strength() -> StrengthOverride {
    StrengthOverride::Elastic
}

/// The agglomerate: a seeded cluster of primary nanoparticles.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgglomerateInput {
    pub material: String,
    pub diameter: Length,
    pub primary_mean_diameter: Length,
    /// Standard deviation of ln(primary diameter).
    #[serde(default = "sigma_default")]
    pub primary_sigma_ln: f64,
    pub porosity: f64,
    #[serde(default = "seed_default")]
    pub seed: u64,
    /// SPH particles across each primary: 1 is the DEM limit.
    pub particles_across_primary: usize,
    pub velocity: Speed,
    pub temperature: Temperature,
    #[serde(default)]
    pub gap: Length,
}

fn sigma_default() -> f64 {
    0.25
}

fn seed_default() -> u64 {
    1
}

/// A disperse substrate: a packed bed of primaries (seed state 3).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BedInput {
    pub material: String,
    pub temperature: Temperature,
    pub half_width: Length,
    pub depth: Length,
    pub primary_mean_diameter: Length,
    #[serde(default = "sigma_default")]
    pub primary_sigma_ln: f64,
    pub porosity: f64,
    #[serde(default = "seed_default")]
    pub seed: u64,
    pub particles_across_primary: usize,
}

/// A continuous substrate as an elastic half-space wall (Hertz contact with
/// the wall material's E and ν): the stand-in for the FE substrate
/// (`[substrate]` in an agglomerate_impact case), kept for the DEM-limit
/// comparison with LAMMPS (validation/).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallInput {
    pub material: String,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SphInput {
    /// Only "cubic_spline" (seed Eq 7).
    pub kernel: Option<String>,
    pub cfl: Option<f64>,
    pub av_alpha: Option<f64>,
    pub av_beta: Option<f64>,
    pub artificial_stress: Option<f64>,
    pub xsph: Option<f64>,
    /// "continuity" or "summation" (seed Eq 6).
    pub density: Option<String>,
    /// h / particle spacing.
    pub h_factor: Option<f64>,
    pub restitution: Option<f64>,
    pub surface_energy: Option<SurfaceEnergy>,
}

/// A named point whose element history goes to history.csv.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeInput {
    pub name: String,
    /// `particle`, `substrate`, `bar`, `flyer`, `target` or `column`.
    pub body: String,
    /// Polar angle from the impact axis, measured at the particle centre,
    /// for a point on the particle's (or the substrate's) surface.
    #[serde(default)]
    pub angle_deg: Option<f64>,
    /// Or an explicit initial position (r, z) / (x, y, z) in m.
    #[serde(default)]
    pub position: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Expectation {
    pub metric: String,
    pub reference: f64,
    /// Relative tolerance.
    pub rel_tol: f64,
    #[serde(default)]
    pub note: String,
}

/// A loaded case with its materials resolved.
#[derive(Debug, Clone)]
pub struct LoadedCase {
    pub case: Case,
    pub path: PathBuf,
    pub library: MaterialLibrary,
}

/// Apply `key.path=value` overrides to a parsed TOML document.
pub fn apply_overrides(doc: &mut toml::Table, sets: &[String]) -> Result<(), CaseError> {
    for set in sets {
        let (key, raw) = set.split_once('=').ok_or_else(|| {
            CaseError::new(
                "--set",
                set.clone(),
                "expected KEY=VALUE, e.g. particle.velocity=700",
            )
        })?;
        let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.to_string()));
        let parts: Vec<&str> = key.trim().split('.').collect();
        set_path(doc, &parts, value, key)?;
    }
    Ok(())
}

/// Set `parts` (table keys, or indices into arrays of tables such as
/// `coupling.subdomains.0.spacing`) to `value`, creating missing tables.
fn set_path(
    table: &mut toml::Table,
    parts: &[&str],
    value: toml::Value,
    key: &str,
) -> Result<(), CaseError> {
    let (part, rest) = (parts[0], &parts[1..]);
    if rest.is_empty() {
        table.insert(part.to_string(), value);
        return Ok(());
    }
    let entry = table
        .entry(part.to_string())
        .or_insert_with(|| toml::Value::Table(Default::default()));
    let not_table = |p: &str| CaseError::new("--set", key, format!("'{p}' is not a table"));
    match entry {
        toml::Value::Table(t) => set_path(t, rest, value, key),
        toml::Value::Array(items) => {
            let n = items.len();
            let idx: usize = rest[0].parse().map_err(|_| {
                CaseError::new(
                    "--set",
                    key,
                    format!("'{part}' is an array: index it, e.g. {part}.0"),
                )
            })?;
            let item = items.get_mut(idx).ok_or_else(|| {
                CaseError::new(
                    "--set",
                    key,
                    format!("'{part}' has {n} entries (index 0..{n})"),
                )
            })?;
            match (item, rest.len()) {
                (item, 1) => {
                    *item = value;
                    Ok(())
                }
                (toml::Value::Table(t), _) => set_path(t, &rest[1..], value, key),
                _ => Err(not_table(rest[0])),
            }
        }
        _ => Err(not_table(part)),
    }
}

/// Find the material library: the case's `materials_dir`, else the nearest
/// `cases/materials` or `materials` folder above the case file.
fn materials_dir(case: &Case, path: &Path) -> PathBuf {
    let base = path.parent().unwrap_or(Path::new("."));
    if let Some(dir) = &case.materials_dir {
        return base.join(dir);
    }
    for anc in base.ancestors() {
        for cand in [anc.join("materials"), anc.join("cases/materials")] {
            if cand.join("literature.toml").is_file() || cand.join("paper.toml").is_file() {
                return cand;
            }
        }
    }
    base.join("materials")
}

/// Parse a case's text (with overrides) and check it.
pub fn parse_case(file: &str, text: &str, sets: &[String]) -> Result<Case, CaseError> {
    let mut doc: toml::Table = toml::from_str(text).map_err(|e| toml_case_error(file, text, &e))?;
    apply_overrides(&mut doc, sets)?;
    // Re-serialise so spans from the deserializer still point into a text.
    let merged = if sets.is_empty() {
        text.to_string()
    } else {
        toml::to_string(&doc).unwrap_or_default()
    };
    let mut case: Case = toml::from_str(&merged).map_err(|e| {
        let mut err = toml_case_error(file, &merged, &e);
        if !sets.is_empty() {
            err.location = format!("{file} (with --set)");
        }
        err
    })?;
    if case.geometry == Geometry::Auto {
        let (g, why) = pick_geometry(&case);
        case.geometry = g;
        case.geometry_picked = Some(why);
    }
    Ok(case)
}

fn toml_case_error(file: &str, text: &str, e: &toml::de::Error) -> CaseError {
    let location = match e.span() {
        Some(span) => {
            let (l, c) = line_col(text, span.start);
            format!("{file}:{l}:{c}")
        }
        None => file.to_string(),
    };
    let field = e
        .span()
        .map(|sp| field_at(text, sp.start))
        .unwrap_or_default();
    CaseError::new(location, field, e.message().trim().to_string())
}

/// The built-in default case and material library, so `splat run` works from any folder.
pub const BUILTIN_CASE: &str = include_str!("../cases/seed/fe_fe_single_500.toml");
const BUILTIN_MATERIALS: [(&str, &str); 3] = [
    ("paper", include_str!("../cases/materials/paper.toml")),
    (
        "literature",
        include_str!("../cases/materials/literature.toml"),
    ),
    ("extreme", include_str!("../cases/materials/extreme.toml")),
];

fn builtin_library() -> Result<MaterialLibrary, CaseError> {
    let mut lib = MaterialLibrary::default();
    for (stem, text) in BUILTIN_MATERIALS {
        lib.parse(&format!("builtin:{stem}.toml"), stem, text)
            .map_err(|e| CaseError::new(e.file.clone(), e.field.clone(), e.message.clone()))?;
    }
    Ok(lib)
}

/// The dotted key path (`table.key`) of the line holding byte `offset`.
fn field_at(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    let key = match line.split_once('=') {
        Some((k, _)) if !line.trim_start().starts_with('[') => {
            k.trim().trim_matches('"').to_string()
        }
        _ => {
            return line
                .trim()
                .trim_matches(|c| c == '[' || c == ']')
                .to_string()
        }
    };
    let table = before[..line_start]
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('['))
        .map(|l| l.trim().trim_matches(|c| c == '[' || c == ']').to_string());
    match table {
        Some(t) if !t.is_empty() => format!("{t}.{key}"),
        _ => key,
    }
}

/// The built-in material library (for the fuzz entry points).
pub fn builtin_library_for_fuzz() -> MaterialLibrary {
    builtin_library().unwrap_or_default()
}

/// Load a case file, apply overrides, resolve and validate materials and ranges.
/// `None` loads the built-in default case.
pub fn load_case(path: Option<&Path>, sets: &[String]) -> Result<LoadedCase, CaseError> {
    let (file, text) = match path {
        Some(p) => {
            let file = p.display().to_string();
            let text = std::fs::read_to_string(p).map_err(|e| {
                CaseError::new(file.clone(), "", format!("cannot read the case file: {e}"))
            })?;
            (file, text)
        }
        None => (
            "builtin:fe_fe_single_500.toml".to_string(),
            BUILTIN_CASE.to_string(),
        ),
    };
    let case = parse_case(&file, &text, sets)?;
    let path_buf = path.map_or_else(|| PathBuf::from(&file), Path::to_path_buf);
    let dir = path.map(|p| materials_dir(&case, p));
    let library = match dir {
        Some(d) if d.is_dir() => MaterialLibrary::load_dir(&d)
            .map_err(|e| CaseError::new(e.file.clone(), e.field.clone(), e.message.clone()))?,
        Some(d) if case.materials_dir.is_some() => {
            return Err(CaseError::new(
                file,
                "materials_dir",
                format!("cannot find the material library folder {}", d.display()),
            ))
        }
        _ => builtin_library()?,
    };
    let loaded = LoadedCase {
        case,
        path: path_buf,
        library,
    };
    crate::validate::validate(&loaded)?;
    Ok(loaded)
}

impl LoadedCase {
    pub fn file(&self) -> String {
        self.path.display().to_string()
    }

    /// Resolve a material key named by `field`, applying the solver's thermal-softening switch.
    pub fn material(&self, key: &str, field: &str) -> Result<Material, CaseError> {
        let mat = self.library.get(key).cloned().ok_or_else(|| {
            let known: Vec<&str> = self.library.materials.keys().map(|s| s.as_str()).collect();
            CaseError::new(
                self.file(),
                field,
                format!("unknown material '{key}'; known: {}", known.join(", ")),
            )
        })?;
        Ok(match self.case.solver.thermal_softening {
            Some(on) => mat.with_thermal_softening(on),
            None => mat,
        })
    }
}
