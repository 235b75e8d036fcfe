//! Range checks on a parsed case. Each failure names the field and what is allowed.

use crate::case::{CaseError, Geometry, Kind, LoadedCase};

/// Rough memory per FE element (state, forces, mesh), bytes; used to refuse
/// resolutions that cannot fit before any allocation happens.
/// Default `solver.energy_error_limit`: a run whose energy balance error
/// passes 5 % has gone unstable, whatever it looks like.
pub const DEFAULT_ENERGY_ERROR_LIMIT: f64 = 0.05;

/// Default `solver.step_budget`: a run stops when, at the mean step of its
/// last [`crate::run::PROGRESS_WINDOW`] steps, it would need more than this
/// many times the steps its first step promised. Impacts shrink the step
/// two to five times as elements compress; a run at 1/50 of its first step
/// is stuck, not slow (the very soft substrate of docs/stress.md ran for
/// 900 s at about 1/100 without reaching its end).
pub const DEFAULT_STEP_BUDGET: f64 = 50.0;

pub const BYTES_PER_ELEMENT: f64 = 1024.0;

/// Short, readable numbers in messages: 2e-5 rather than 0.000019999999999999998.
pub fn num(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-3 || v.abs() >= 1e6) {
        let s = format!("{v:.4e}");
        // Trim trailing zeros of the mantissa: 2.0000e-5 → 2e-5.
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.')),
            None => s,
        }
    } else {
        format!("{}", (v * 1e6).round() / 1e6)
    }
}

struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn range(&self, field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), CaseError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(CaseError::new(
                self.file,
                field,
                format!(
                    "{} is out of range; allowed: {} ≤ value ≤ {} {unit}",
                    num(v),
                    num(lo),
                    num(hi)
                ),
            ))
        }
    }

    fn positive(&self, field: &str, v: f64, unit: &str) -> Result<(), CaseError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(CaseError::new(
                self.file,
                field,
                format!("{} is out of range; allowed: > 0 {unit}", num(v)),
            ))
        }
    }

    fn count(&self, field: &str, v: usize, lo: usize, hi: usize) -> Result<(), CaseError> {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(CaseError::new(
                self.file,
                field,
                format!("{v} is out of range; allowed: {lo} to {hi}"),
            ))
        }
    }

    fn missing(&self, section: &str, kind: &str) -> CaseError {
        CaseError::new(
            self.file,
            section,
            format!("missing: a '{kind}' case needs a [{section}] table"),
        )
    }
}

/// Bytes of physical memory, from /proc/meminfo (falls back to 24 GiB).
pub fn machine_memory_bytes() -> f64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(24.0 * 1024.0 * 1024.0 * 1024.0, |kb| kb * 1024.0)
}

pub fn validate(lc: &LoadedCase) -> Result<(), CaseError> {
    let file = lc.file();
    let c = Checker { file: &file };
    let case = &lc.case;
    c.positive("end_time", case.end_time.0, "s")?;
    c.range("end_time", case.end_time.0, 0.0, 1e-2, "s")?;
    c.count("frames", case.frames, 1, 10_000)?;
    let s = &case.solver;
    if let Some(v) = s.dt_safety {
        // Above 1 is allowed on purpose: it is how tests force a failure.
        c.range("solver.dt_safety", v, 0.01, 10.0, "")?;
    }
    if let Some(v) = s.energy_error_limit {
        c.range("solver.energy_error_limit", v, 1e-6, 1.0, "")?;
    }
    if let Some(v) = s.step_budget {
        c.range("solver.step_budget", v, 1.0, 1e6, "")?;
    }
    if let Some(v) = s.conduction_every_steps {
        c.count("solver.conduction_every_steps", v as usize, 1, 100_000)?;
    }
    if let Some(v) = s.bulk_q_linear {
        c.range("solver.bulk_q_linear", v, 0.0, 2.0, "")?;
    }
    if let Some(v) = s.bulk_q_quadratic {
        c.range("solver.bulk_q_quadratic", v, 0.0, 10.0, "")?;
    }
    if let Some(v) = s.hourglass {
        c.range("solver.hourglass", v, 0.0, 0.5, "")?;
    }
    if let Some(v) = s.contact_penalty {
        c.range("solver.contact_penalty", v, 1e-4, 10.0, "")?;
    }
    match case.kind {
        Kind::Impact => {
            let p = case
                .particle
                .as_ref()
                .ok_or_else(|| c.missing("particle", "impact"))?;
            let sub = case
                .substrate
                .as_ref()
                .ok_or_else(|| c.missing("substrate", "impact"))?;
            let pm = lc.material(&p.material, "particle.material")?;
            lc.material(&sub.material, "substrate.material")?;
            c.positive("particle.diameter", p.diameter.0, "m")?;
            c.range("particle.diameter", p.diameter.0, 1e-9, 1.0, "m")?;
            c.range("particle.velocity", p.velocity.0, 0.0, 5000.0, "m/s")?;
            temperature(
                &c,
                "particle.temperature",
                p.temperature.0,
                pm.melt_temperature(),
            )?;
            c.count("particle.elements_across", p.elements_across, 4, 400)?;
            if p.gap.0 < 0.0 {
                return Err(CaseError::new(
                    &file,
                    "particle.gap",
                    format!(
                        "{} m: the particle overlaps the substrate at t = 0; allowed: gap ≥ 0",
                        p.gap.0
                    ),
                ));
            }
            substrate(lc, &c, sub)?;
            if let Some(sp) = &case.second_particle {
                if case.geometry == Geometry::Axisymmetric && sp.offset.0 != 0.0 {
                    return Err(CaseError::new(
                        &file,
                        "second_particle.offset",
                        "a second particle off the axis breaks axisymmetry; use geometry = \"half\" or \"full\"",
                    ));
                }
                if case.geometry == Geometry::Quarter && sp.offset.0 != 0.0 {
                    return Err(CaseError::new(
                        &file,
                        "second_particle.offset",
                        "a second particle off the axis breaks the quarter symmetry; use geometry = \"half\"",
                    ));
                }
                if sp.gap.0 < 0.0 {
                    return Err(CaseError::new(
                        &file,
                        "second_particle.gap",
                        format!(
                            "{} m: the particles overlap at t = 0; allowed: gap ≥ 0",
                            sp.gap.0
                        ),
                    ));
                }
                c.range(
                    "second_particle.offset",
                    sp.offset.0.abs(),
                    0.0,
                    sub.half_width.0,
                    "m",
                )?;
            }
            if p.velocity.0 == 0.0
                && case
                    .second_particle
                    .as_ref()
                    .and_then(|s| s.velocity)
                    .is_none_or(|v| v.0 == 0.0)
            {
                return Err(CaseError::new(
                    &file,
                    "particle.velocity",
                    "no load at all: every body is at rest; allowed: > 0 m/s",
                ));
            }
        }
        Kind::Taylor => {
            let b = case
                .bar
                .as_ref()
                .ok_or_else(|| c.missing("bar", "taylor"))?;
            let m = lc.material(&b.material, "bar.material")?;
            c.positive("bar.radius", b.radius.0, "m")?;
            c.positive("bar.length", b.length.0, "m")?;
            c.range("bar.velocity", b.velocity.0, 0.0, 5000.0, "m/s")?;
            if b.velocity.0 == 0.0 {
                return Err(CaseError::new(
                    &file,
                    "bar.velocity",
                    "no load at all: the bar is at rest; allowed: > 0 m/s",
                ));
            }
            temperature(&c, "bar.temperature", b.temperature.0, m.melt_temperature())?;
            c.count("bar.elements_radial", b.elements_radial, 1, 200)?;
            c.count("bar.elements_axial", b.elements_axial, 2, 2000)?;
        }
        Kind::PlateImpact => {
            let f = case
                .flyer
                .as_ref()
                .ok_or_else(|| c.missing("flyer", "plate_impact"))?;
            let t = case
                .target
                .as_ref()
                .ok_or_else(|| c.missing("target", "plate_impact"))?;
            lc.material(&f.material, "flyer.material")?;
            lc.material(&t.material, "target.material")?;
            c.positive("flyer.thickness", f.thickness.0, "m")?;
            c.positive("target.thickness", t.thickness.0, "m")?;
            c.count("flyer.elements", f.elements, 2, 100_000)?;
            c.count("target.elements", t.elements, 2, 100_000)?;
            if f.velocity.0 == t.velocity.0 {
                return Err(CaseError::new(
                    &file,
                    "flyer.velocity",
                    "no load at all: flyer and target move together",
                ));
            }
        }
        Kind::ElasticWave => {
            let col = case
                .column
                .as_ref()
                .ok_or_else(|| c.missing("column", "elastic_wave"))?;
            lc.material(&col.material, "column.material")?;
            c.positive("column.length", col.length.0, "m")?;
            c.count("column.elements", col.elements, 4, 1_000_000)?;
            c.positive("column.pulse_duration", col.pulse_duration.0, "s")?;
            if col.pulse_velocity.0 == 0.0 {
                return Err(CaseError::new(
                    &file,
                    "column.pulse_velocity",
                    "no load at all; allowed: ≠ 0 m/s",
                ));
            }
        }
        Kind::AgglomerateImpact => validate_agglomerate(lc, &c)?,
        Kind::Coupled => crate::scene_coupled::validate(lc)?,
    }
    let need = crate::scene::estimate_elements(case) as f64 * BYTES_PER_ELEMENT;
    let have = machine_memory_bytes();
    if need > 0.8 * have {
        return Err(CaseError::new(
            &file,
            "resolution",
            format!(
                "needs about {:.1} GiB for {} elements; this machine has {:.1} GiB (allowed: ≤ 80 %)",
                need / 1073741824.0,
                crate::scene::estimate_elements(case),
                have / 1073741824.0
            ),
        ));
    }
    for (i, p) in case.probes.iter().enumerate() {
        if p.angle_deg.is_none() && p.position.is_none() {
            return Err(CaseError::new(
                &file,
                format!("probes[{i}]"),
                "give angle_deg or position",
            ));
        }
        if let Some(a) = p.angle_deg {
            c.range(&format!("probes[{i}].angle_deg"), a, 0.0, 180.0, "degrees")?;
        }
    }
    Ok(())
}

/// The `[substrate]` block (FE impact, or the FE substrate of an agglomerate impact).
fn substrate(
    lc: &LoadedCase,
    c: &Checker,
    sub: &crate::case::SubstrateInput,
) -> Result<(), CaseError> {
    let sm = lc.material(&sub.material, "substrate.material")?;
    temperature(
        c,
        "substrate.temperature",
        sub.temperature.0,
        sm.melt_temperature(),
    )?;
    c.range("substrate.half_width", sub.half_width.0, 1e-9, 1.0, "m")?;
    c.range("substrate.depth", sub.depth.0, 1e-9, 1.0, "m")?;
    c.range(
        "substrate.fine_size",
        sub.fine_size.0,
        1e-10,
        sub.depth.0.min(sub.half_width.0),
        "m",
    )?;
    c.range(
        "substrate.fine_extent",
        sub.fine_extent.0,
        sub.fine_size.0,
        sub.half_width.0.max(sub.depth.0),
        "m",
    )?;
    c.range("substrate.growth", sub.growth, 1.0, 2.0, "")
}

fn temperature(c: &Checker, field: &str, t: f64, melt: Option<f64>) -> Result<(), CaseError> {
    let hi = melt.unwrap_or(1e5);
    if t.is_finite() && t > 0.0 && t < hi {
        Ok(())
    } else {
        Err(CaseError::new(
            c.file,
            field,
            format!("{t} K is out of range; allowed: 0 < T < {hi} K (melt)"),
        ))
    }
}

fn validate_agglomerate(lc: &LoadedCase, c: &Checker) -> Result<(), CaseError> {
    let case = &lc.case;
    let file = c.file;
    if case.geometry != Geometry::Full {
        return Err(CaseError::new(
            file,
            "geometry",
            "SPH agglomerate cases are full 3D; allowed: \"full\"",
        ));
    }
    let a = case
        .agglomerate
        .as_ref()
        .ok_or_else(|| c.missing("agglomerate", "agglomerate_impact"))?;
    let m = lc.material(&a.material, "agglomerate.material")?;
    c.range("agglomerate.diameter", a.diameter.0, 1e-9, 1e-2, "m")?;
    c.range(
        "agglomerate.primary_mean_diameter",
        a.primary_mean_diameter.0,
        1e-10,
        0.5 * a.diameter.0,
        "m (≤ half the agglomerate)",
    )?;
    c.range(
        "agglomerate.primary_sigma_ln",
        a.primary_sigma_ln,
        0.0,
        1.0,
        "",
    )?;
    c.range(
        "agglomerate.porosity",
        a.porosity,
        0.0,
        0.7,
        "(0 ≤ porosity ≤ 0.7; random packings stop near 0.64 solid)",
    )?;
    c.count(
        "agglomerate.particles_across_primary",
        a.particles_across_primary,
        1,
        20,
    )?;
    c.range("agglomerate.velocity", a.velocity.0, 1.0, 5000.0, "m/s")?;
    temperature(
        c,
        "agglomerate.temperature",
        a.temperature.0,
        m.melt_temperature(),
    )?;
    if a.gap.0 < 0.0 {
        return Err(CaseError::new(
            file,
            "agglomerate.gap",
            "the agglomerate overlaps the substrate at t = 0; allowed: gap ≥ 0",
        ));
    }
    // One substrate: a disperse bed (state 3), or a continuous one as the
    // FE hex block (state 2) or its Hertz half-space stand-in.
    match (&case.bed, &case.wall, &case.substrate) {
        (Some(_), Some(_), _) => {
            return Err(CaseError::new(
                file,
                "bed",
                "give either [bed] (disperse) or [wall] (continuous), not both",
            ))
        }
        (_, Some(_), Some(_)) => {
            return Err(CaseError::new(
                file,
                "substrate",
                "[wall] and [substrate] are both a continuous substrate; allowed: one of them ([substrate]: the FE hex block, [wall]: the Hertz elastic half-space)",
            ))
        }
        (Some(_), None, Some(_)) => {
            return Err(CaseError::new(
                file,
                "substrate",
                "[bed] and [substrate] are two substrates; allowed: one of [bed] (disperse), [substrate] (FE) or [wall] (Hertz half-space)",
            ))
        }
        (None, None, None) => {
            return Err(CaseError::new(
                file,
                "substrate",
                "missing: an agglomerate_impact case needs one of [substrate] (FE block), [wall] (Hertz half-space) or [bed] (disperse)",
            ))
        }
        (None, None, Some(sub)) => {
            substrate(lc, c, sub)?;
            // The block's top must hold the whole agglomerate's footprint.
            if sub.half_width.0 < 0.5 * a.diameter.0 {
                return Err(CaseError::new(
                    file,
                    "substrate.half_width",
                    format!(
                        "{} m is narrower than the agglomerate's radius; allowed: ≥ {} m",
                        num(sub.half_width.0),
                        num(0.5 * a.diameter.0)
                    ),
                ));
            }
        }
        (Some(b), None, None) => {
            let bm = lc.material(&b.material, "bed.material")?;
            temperature(c, "bed.temperature", b.temperature.0, bm.melt_temperature())?;
            c.positive("bed.half_width", b.half_width.0, "m")?;
            c.positive("bed.depth", b.depth.0, "m")?;
            c.range(
                "bed.primary_mean_diameter",
                b.primary_mean_diameter.0,
                1e-10,
                b.depth.0,
                "m (≤ the bed depth)",
            )?;
            c.range("bed.primary_sigma_ln", b.primary_sigma_ln, 0.0, 1.0, "")?;
            c.range("bed.porosity", b.porosity, 0.0, 0.7, "(0 ≤ porosity ≤ 0.7)")?;
            c.count(
                "bed.particles_across_primary",
                b.particles_across_primary,
                1,
                20,
            )?;
        }
        (None, Some(w), None) => {
            lc.material(&w.material, "wall.material")?;
        }
    }
    let s = &case.sph;
    if let Some(k) = &s.kernel {
        if k != "cubic_spline" {
            return Err(CaseError::new(
                file,
                "sph.kernel",
                format!("unknown kernel '{k}'; allowed: \"cubic_spline\""),
            ));
        }
    }
    if let Some(d) = &s.density {
        if d != "continuity" && d != "summation" {
            return Err(CaseError::new(
                file,
                "sph.density",
                format!("unknown density mode '{d}'; allowed: \"continuity\", \"summation\""),
            ));
        }
    }
    if let Some(v) = s.h_factor {
        c.range(
            "sph.h_factor",
            v,
            1.0,
            3.0,
            "× particle spacing (below 1 the kernel sees too few neighbours)",
        )?;
    }
    if let Some(v) = s.cfl {
        c.range("sph.cfl", v, 0.01, 1.0, "")?;
    }
    if let Some(v) = s.av_alpha {
        c.range("sph.av_alpha", v, 0.0, 5.0, "")?;
    }
    if let Some(v) = s.av_beta {
        c.range("sph.av_beta", v, 0.0, 5.0, "")?;
    }
    if let Some(v) = s.artificial_stress {
        c.range("sph.artificial_stress", v, 0.0, 1.0, "")?;
    }
    if let Some(v) = s.xsph {
        c.range("sph.xsph", v, 0.0, 1.0, "")?;
    }
    if let Some(v) = s.restitution {
        c.range("sph.restitution", v, 0.01, 1.0, "")?;
    }
    if let Some(v) = s.surface_energy {
        c.range("sph.surface_energy", v.0, 0.0, 100.0, "J/m²")?;
    }
    Ok(())
}
