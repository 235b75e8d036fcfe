//! Coupled micro/nano scenes: an FE parent (the `[particle]`/`[substrate]`
//! impact, 3D) with SPH sub-domains exchanging data through handshake
//! regions (the `coupling` crate).
//!
//! State of this file: the `[coupling]` table is parsed strictly and checked
//! (each failure names its field); assembling and running the coupled
//! impact is not available yet, and `build` refuses with a clear message.

use serde::Deserialize;

use crate::case::{Case, CaseError, Geometry, Kind, LoadedCase};
use crate::units::Length;
use crate::validate::num;

/// Rough memory per SPH particle (state, trial buffers, ~55 neighbours), bytes.
pub const BYTES_PER_PARTICLE: f64 = 1200.0;

/// `[coupling]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingInput {
    /// Window length in FE steps. The SPH forces reach the FE as a load held
    /// over the window (explicit), so only 1 is stable.
    #[serde(default = "one")]
    pub window_fe_steps: usize,
    /// Record every window's handshake data into the run's HDF5.
    #[serde(default = "yes")]
    pub record: bool,
    /// Memory budget of one sub-domain, MiB.
    #[serde(default = "default_budget")]
    pub subdomain_memory_mib: f64,
    pub subdomains: Vec<SubdomainInput>,
}

/// `[[coupling.subdomains]]`: an SPH box on the contact interface.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubdomainInput {
    pub name: String,
    /// Position on the interface: angle off the impact axis (0 = pole).
    pub angle_deg: f64,
    /// Edge of the cubic box.
    pub size: Length,
    /// SPH lattice spacing.
    pub spacing: Length,
    /// Width of the handshake (overlap) shell inside the box.
    pub handshake_width: Length,
}

fn one() -> usize {
    1
}
fn yes() -> bool {
    true
}
fn default_budget() -> f64 {
    2048.0
}

/// Parse `[coupling]` strictly.
pub fn parse(lc: &LoadedCase) -> Result<CouplingInput, CaseError> {
    let file = lc.file();
    let table = lc.case.coupling.clone().ok_or_else(|| {
        CaseError::new(
            &file,
            "coupling",
            "a coupled case needs a [coupling] table with [[coupling.subdomains]]",
        )
    })?;
    CouplingInput::deserialize(toml::Value::Table(table)).map_err(|e| {
        // serde names the offending key in its message.
        let msg = e.to_string();
        let field = msg
            .split('`')
            .nth(1)
            .map(|k| format!("coupling.{k}"))
            .unwrap_or_else(|| "coupling".into());
        CaseError::new(
            &file,
            field,
            format!("{msg}; allowed: window_fe_steps, record, subdomain_memory_mib, subdomains (name, angle_deg, size, spacing, handshake_width)"),
        )
    })
}

/// Particles of a cubic sub-domain.
fn particles(s: &SubdomainInput) -> f64 {
    (s.size.0 / s.spacing.0).powi(3)
}

/// Check the `[coupling]` tables of a coupled case.
pub fn validate(lc: &LoadedCase) -> Result<(), CaseError> {
    let file = lc.file();
    let case = &lc.case;
    let bad = |field: String, msg: String| Err(CaseError::new(&file, field, msg));
    if case.geometry == Geometry::Axisymmetric {
        return bad(
            "geometry".into(),
            "sub-domains are 3D boxes; allowed: quarter, half, full".into(),
        );
    }
    let (Some(p), Some(s)) = (&case.particle, &case.substrate) else {
        return bad(
            "particle".into(),
            "the FE parent needs [particle] and [substrate]".into(),
        );
    };
    lc.material(&p.material, "particle.material")?;
    lc.material(&s.material, "substrate.material")?;
    let c = parse(lc)?;
    if c.window_fe_steps != 1 {
        return bad(
            "coupling.window_fe_steps".into(),
            format!(
                "{}: the handshake load is explicit and a window longer than the FE step is unstable; allowed: 1",
                c.window_fe_steps
            ),
        );
    }
    if !(c.subdomain_memory_mib.is_finite() && c.subdomain_memory_mib > 0.0) {
        return bad(
            "coupling.subdomain_memory_mib".into(),
            format!("{}; allowed: > 0", c.subdomain_memory_mib),
        );
    }
    if c.subdomains.is_empty() {
        return bad(
            "coupling.subdomains".into(),
            "no sub-domain; allowed: one or more [[coupling.subdomains]]".into(),
        );
    }
    let r = 0.5 * p.diameter.0;
    let h_fe = p.diameter.0 / p.elements_across.max(1) as f64;
    for (k, sd) in c.subdomains.iter().enumerate() {
        let f = |name: &str| format!("coupling.subdomains[{k}].{name}");
        if !(0.0..=60.0).contains(&sd.angle_deg) {
            return bad(
                f("angle_deg"),
                format!(
                    "{}°: the sub-domain must sit on the contact interface; allowed: 0–60°",
                    sd.angle_deg
                ),
            );
        }
        for (name, v) in [
            ("size", sd.size.0),
            ("spacing", sd.spacing.0),
            ("handshake_width", sd.handshake_width.0),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f(name), format!("{}; allowed: > 0 m", num(v)));
            }
        }
        // The box hangs from the interface point into the particle: it must
        // stay inside the body (edge ≤ radius keeps it below the centre).
        if sd.size.0 > r {
            return bad(
                f("size"),
                format!(
                    "sub-domain outside the body: edge {} m exceeds the particle radius {} m; allowed: ≤ {} m",
                    num(sd.size.0),
                    num(r),
                    num(r)
                ),
            );
        }
        if 2.0 * sd.handshake_width.0 >= sd.size.0 {
            return bad(
                f("handshake_width"),
                format!(
                    "handshake wider than its sub-domain: 2 × {} m ≥ edge {} m; allowed: < {} m",
                    num(sd.handshake_width.0),
                    num(sd.size.0),
                    num(0.5 * sd.size.0)
                ),
            );
        }
        if sd.handshake_width.0 < h_fe {
            return bad(
                f("handshake_width"),
                format!(
                    "{} m is thinner than one FE element ({} m): FE nodes in it would get no handshake particle; allowed: ≥ {} m",
                    num(sd.handshake_width.0),
                    num(h_fe),
                    num(h_fe)
                ),
            );
        }
        if sd.spacing.0 > 0.5 * h_fe {
            return bad(
                f("spacing"),
                format!(
                    "{} m is not finer than the FE elements ({} m); allowed: ≤ {} m",
                    num(sd.spacing.0),
                    num(h_fe),
                    num(0.5 * h_fe)
                ),
            );
        }
        let need = particles(sd) * BYTES_PER_PARTICLE / 1048576.0;
        if need > c.subdomain_memory_mib {
            return bad(
                f("spacing"),
                format!(
                    "sub-domain finer than its memory budget: {:.0} particles need {:.0} MiB > coupling.subdomain_memory_mib = {} MiB; allowed: spacing ≥ {} m",
                    particles(sd),
                    need,
                    c.subdomain_memory_mib,
                    num(sd.size.0 * (BYTES_PER_PARTICLE / (c.subdomain_memory_mib * 1048576.0)).cbrt())
                ),
            );
        }
    }
    Ok(())
}

/// Build a coupled scene.
pub fn build(lc: &LoadedCase) -> Result<Assembled, CaseError> {
    validate(lc)?;
    Err(CaseError::new(
        lc.file(),
        "kind",
        "the coupled impact is not assembled in this build yet (the coupling itself is verified in the coupling crate's tests); allowed here: splat validate",
    ))
}

use crate::scene::Assembled;

/// Element + particle count estimate (memory check).
pub fn estimate_size(case: &Case) -> usize {
    let mut fe = case.clone();
    fe.kind = Kind::Impact;
    let n_fe = crate::scene::estimate_elements(&fe);
    let n_sph: f64 = case
        .coupling
        .clone()
        .and_then(|t| CouplingInput::deserialize(toml::Value::Table(t)).ok())
        .map_or(0.0, |c| c.subdomains.iter().map(particles).sum());
    n_fe + (n_sph * BYTES_PER_PARTICLE / crate::validate::BYTES_PER_ELEMENT) as usize
}
