//! Model only what the scene requires: the decisions `splat check` prints,
//! each with its reason and the case field that overrides it.

use std::collections::BTreeMap;

use crate::case::{Geometry, Kind, LoadedCase};

/// Fourier number above which conduction over a length matters in the run.
/// Measured (tests/model_reduction.rs): below it the mechanical metrics move
/// by < 1e-3 with conduction, but the peak interface temperature by ~1.2 %
/// even at Fo = 0.03, since the hottest elements are sheared far thinner
/// than the finest element the number is taken over.
pub const FOURIER_MATTERS: f64 = 0.1;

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
        // Conduction: Fourier numbers over the particle radius and the finest element.
        let mut worst: Option<(f64, f64, String)> = None;
        for (key, name) in [(&p.material, "particle"), (&s.material, "substrate")] {
            let Some(m) = lc.library.get(key) else {
                continue;
            };
            let Some(k) = m.conductivity else { continue };
            let alpha = k / (m.density * m.specific_heat);
            let fo_r = alpha * t_end / (0.5 * p.diameter.0).powi(2);
            let fo_e = alpha * t_end / s.fine_size.0.powi(2);
            if worst.as_ref().is_none_or(|w| fo_r > w.0) {
                worst = Some((fo_r, fo_e, name.to_string()));
            }
        }
        if let Some((fo_r, fo_e, name)) = worst {
            let on = lc.case.solver.conduction == Some(true);
            let verdict = match (on, fo_r < FOURIER_MATTERS, fo_e < FOURIER_MATTERS) {
                (true, _, true) => "implicit conduction within each body (solver.conduction = true), though the Fourier number says adiabatic would do",
                (true, _, false) => "implicit conduction within each body (solver.conduction = true): it smooths the interface temperature peaks at the finest elements",
                (false, true, true) => "adiabatic, as the seed: heat stays where plastic work makes it",
                (false, true, false) => "adiabatic, as the seed: heat stays where it is made at the particle scale, but at the finest element conduction smooths the interface temperature peaks, which are therefore upper bounds; solver.conduction = true models it (axisymmetric FE)",
                (false, false, _) => "WARNING: adiabatic, but conduction matters at the particle scale: set solver.conduction = true (axisymmetric FE)",
            };
            plan.insert(
                "decision_conduction".into(),
                format!(
                    "{verdict} (Fourier number over {:.0} ns in the {name}: {fo_r:.3} over the particle radius, {fo_e:.2} over the finest element; conduction matters above {FOURIER_MATTERS})",
                    t_end * 1e9
                ),
            );
        }
    }
    let sph = match c.kind {
        Kind::Coupled => "only inside the coupling sub-domains; FE everywhere else",
        Kind::AgglomerateImpact => "the whole agglomerate (an SPH-only scene)",
        _ => "none: the scene has no agglomerate",
    };
    plan.insert("decision_sph".into(), sph.into());
}
