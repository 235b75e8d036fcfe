//! Model only what the scene requires: the decisions `splat check` prints,
//! each with its reason and the case field that overrides it.

use std::collections::BTreeMap;

use crate::case::{Conduction, Geometry, Kind, LoadedCase};

/// Fourier number above which conduction over a length matters in the run.
/// Measured (tests/model_reduction.rs): below it the mechanical metrics move
/// by < 1e-3 with conduction, but the peak interface temperature by ~1.2 %
/// even at Fo = 0.03, since the hottest elements are sheared far thinner
/// than the finest element the number is taken over.
pub const FOURIER_MATTERS: f64 = 0.1;

/// Fourier numbers α·t_end/L² of an impact case, in the body where they are
/// largest: over the particle radius and over the finest element.
pub struct Fourier {
    pub over_radius: f64,
    pub over_finest: f64,
    pub body: &'static str,
}

/// None for scenes without a particle and a substrate, or without
/// conductivities.
pub fn fourier(lc: &LoadedCase) -> Option<Fourier> {
    let c = &lc.case;
    let s = c.substrate.as_ref()?;
    // An agglomerate's SPH does not conduct: the FE block alone counts.
    let (diameter, bodies) = match (&c.particle, &c.agglomerate) {
        (Some(p), _) => (
            p.diameter.0,
            vec![(&p.material, "particle"), (&s.material, "substrate")],
        ),
        (None, Some(a)) => (a.diameter.0, vec![(&s.material, "substrate")]),
        (None, None) => return None,
    };
    let mut worst: Option<Fourier> = None;
    for (key, body) in bodies {
        let Some(m) = lc.library.get(key) else {
            continue;
        };
        let Some(k) = m.conductivity else { continue };
        let alpha = k / (m.density * m.specific_heat);
        let f = Fourier {
            over_radius: alpha * c.end_time.0 / (0.5 * diameter).powi(2),
            over_finest: alpha * c.end_time.0 / s.fine_size.0.powi(2),
            body,
        };
        if worst.as_ref().is_none_or(|w| f.over_radius > w.over_radius) {
            worst = Some(f);
        }
    }
    worst
}

/// Whether conduction changes the results (the peak interface temperature
/// first) by more than the reductions allow: `solver.conduction = "auto"`
/// turns it on then.
pub fn conduction_matters(lc: &LoadedCase) -> bool {
    fourier(lc).is_some_and(|f| f.over_finest >= FOURIER_MATTERS)
}

/// A time in ns with the digits that matter (50, 0.25).
fn ns_short(t: f64) -> String {
    let ns = t * 1e9;
    if ns >= 10.0 {
        format!("{ns:.0}")
    } else {
        format!("{}", (ns * 100.0).round() / 100.0)
    }
}

fn conduction_line(lc: &LoadedCase, f: &Fourier) -> String {
    let mode = lc.case.solver.conduction.unwrap_or(Conduction::Auto);
    let on = crate::scene::conduction_on(lc);
    let (matters_r, matters_e) = (
        f.over_radius >= FOURIER_MATTERS,
        f.over_finest >= FOURIER_MATTERS,
    );
    let verdict = match (mode, on) {
        (Conduction::Auto, true) => "implicit conduction within each body (auto: it smooths the interface temperature peaks at the finest elements); override with solver.conduction = false (adiabatic, as the seed)",
        (Conduction::On, _) if !matters_e => "implicit conduction within each body (solver.conduction = true), though the Fourier number says adiabatic would do",
        (Conduction::On, _) => "implicit conduction within each body (solver.conduction = true): it smooths the interface temperature peaks at the finest elements",
        (Conduction::Auto, false) if !matters_e => "adiabatic (auto): heat stays where plastic work makes it; override with solver.conduction = true",
        (Conduction::Auto, false) => "WARNING: adiabatic, though conduction matters at the finest elements: only FE bodies model it, so the interface temperature peaks are upper bounds",
        (Conduction::Off, _) if !matters_e => "adiabatic (solver.conduction = false), as the Fourier number allows",
        (Conduction::Off, _) if !matters_r => "adiabatic (solver.conduction = false, as the seed): heat stays where it is made at the particle scale, but at the finest element conduction smooths the interface temperature peaks, which are therefore upper bounds; true or \"auto\" models it",
        (Conduction::Off, _) => "WARNING: adiabatic (solver.conduction = false), but conduction matters at the particle scale",
    };
    format!(
        "{verdict} (Fourier number over {} ns in the {}: {:.3} over the particle radius, {:.2} over the finest element; conduction matters above {FOURIER_MATTERS})",
        ns_short(lc.case.end_time.0),
        f.body,
        f.over_radius,
        f.over_finest
    )
}

fn geometry_name(g: Geometry) -> &'static str {
    match g {
        Geometry::Axisymmetric => "axisymmetric",
        Geometry::Quarter => "quarter",
        Geometry::Half => "half",
        Geometry::Full => "full",
        Geometry::Auto => "auto",
    }
}

/// Adds `decision_*` lines to the plan.
pub fn decisions(lc: &LoadedCase, plan: &mut BTreeMap<String, String>) {
    let c = &lc.case;
    let (pick, why) = crate::case::pick_geometry(c);
    let line = match c.geometry_picked {
        Some(why) => format!(
            "{} (picked: {why}; override with geometry = \"quarter\" | \"half\" | \"full\")",
            geometry_name(c.geometry)
        ),
        None if pick == c.geometry => format!(
            "{} (set by the case, and the cheapest: {why})",
            geometry_name(c.geometry)
        ),
        None => format!(
            "{} (set by the case; geometry = \"auto\" would pick {}: {why})",
            geometry_name(c.geometry),
            geometry_name(pick)
        ),
    };
    plan.insert("decision_geometry".into(), line);

    let t_end = c.end_time.0;
    if let (Some(s), Some(p)) = (&c.substrate, &c.particle) {
        if let Some(m) = lc.library.get(&s.material) {
            let cl = m.wave_speed(m.density, 0.0);
            let reach = cl * t_end;
            let box_min = s.half_width.0.min(s.depth.0);
            let line = if s.non_reflecting {
                format!(
                    "{:.0} x {:.0} um block with non-reflecting sides and base: waves reach {:.0} um in {:.0} ns and leave through the bounds, so the block only holds the crater and plastic zone ({:.1} particle diameters deep); override with substrate.non_reflecting = false and a block >= {:.0} um",
                    s.half_width.0 * 1e6,
                    s.depth.0 * 1e6,
                    reach * 1e6,
                    t_end * 1e9,
                    s.depth.0 / p.diameter.0,
                    0.5 * reach * 1e6
                )
            } else if box_min < 0.5 * reach {
                format!(
                    "WARNING: free bounds {:.0} um away reflect the waves back by {:.0} ns, before the end ({:.0} ns): set substrate.non_reflecting = true or a block >= {:.0} um",
                    box_min * 1e6,
                    2.0 * box_min / cl * 1e9,
                    t_end * 1e9,
                    0.5 * reach * 1e6
                )
            } else {
                format!(
                    "free bounds {:.0} um away: no reflection returns within {:.0} ns (non_reflecting = true would allow a block of a few particle diameters)",
                    box_min * 1e6,
                    t_end * 1e9
                )
            };
            plan.insert("decision_substrate".into(), line);
        }
    }
    if let Some(f) = fourier(lc) {
        plan.insert("decision_conduction".into(), conduction_line(lc, &f));
    }
    let sph = match c.kind {
        Kind::Coupled => "only inside the coupling sub-domains; FE everywhere else",
        Kind::AgglomerateImpact if c.substrate.is_some() => {
            "the whole agglomerate; the continuous substrate is the FE model (seed state 2)"
        }
        Kind::AgglomerateImpact => "the whole agglomerate (on a Hertz wall or a disperse SPH bed)",
        _ => "none: the scene has no agglomerate",
    };
    plan.insert("decision_sph".into(), sph.into());
}
