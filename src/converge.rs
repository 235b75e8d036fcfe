//! `splat converge CASE --levels N`: the case at N successive refinements,
//! each run in its own process (so cost and peak memory are its own), then
//! per metric the observed order, the Richardson-extrapolated value and the
//! estimated error. Writes convergence.json, convergence.csv and
//! convergence.png (relative error against wall time, log–log).

use crate::case::{Case, CaseError, Kind, LoadedCase};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Base overrides with the refinement's keys replaced by the refined values.
fn merged(base: &[String], refine: Vec<String>) -> Vec<String> {
    let key = |s: &String| s.split('=').next().unwrap_or("").trim().to_string();
    let refined: Vec<String> = refine.iter().map(key).collect();
    let mut out: Vec<String> = base
        .iter()
        .filter(|s| !refined.contains(&key(s)))
        .cloned()
        .collect();
    out.extend(refine);
    out
}

/// The FE particle and substrate of an impact at refinement `factor`.
/// A count scaled by the refinement factor, at least 1.
fn scaled_count(n: usize, factor: f64) -> usize {
    ((n as f64 * factor).round() as usize).max(1)
}

fn impact_sets(case: &Case, factor: f64) -> Vec<String> {
    let mut s = Vec::new();
    if let Some(p) = &case.particle {
        let n = scaled_count(p.elements_across, factor);
        s.push(format!("particle.elements_across={n}"));
    }
    if let Some(sub) = &case.substrate {
        s.push(format!(
            "substrate.fine_size={:e}",
            sub.fine_size.0 / factor
        ));
    }
    s
}

/// `--set` overrides that put a case at refinement `factor` (1 = as written).
pub fn refinement_sets(case: &Case, factor: f64) -> Vec<String> {
    let scale = |n: usize| scaled_count(n, factor);
    let mut s = Vec::new();
    match case.kind {
        Kind::Impact => s.extend(impact_sets(case, factor)),
        Kind::Taylor => {
            if let Some(b) = &case.bar {
                s.push(format!("bar.elements_radial={}", scale(b.elements_radial)));
                s.push(format!("bar.elements_axial={}", scale(b.elements_axial)));
            }
        }
        Kind::PlateImpact => {
            if let (Some(f), Some(t)) = (&case.flyer, &case.target) {
                s.push(format!("flyer.elements={}", scale(f.elements)));
                s.push(format!("target.elements={}", scale(t.elements)));
            }
        }
        Kind::ElasticWave => {
            if let Some(c) = &case.column {
                s.push(format!("column.elements={}", scale(c.elements)));
            }
        }
        Kind::AgglomerateImpact => {
            if let Some(a) = &case.agglomerate {
                s.push(format!(
                    "agglomerate.particles_across_primary={}",
                    scale(a.particles_across_primary)
                ));
            }
            if let Some(b) = &case.bed {
                s.push(format!(
                    "bed.particles_across_primary={}",
                    scale(b.particles_across_primary)
                ));
            }
        }
        Kind::Coupled => {
            // The FE parent and every SPH sub-domain together, so the ratio
            // of SPH spacing to FE element size stays as written.
            s.extend(impact_sets(case, factor));
            for (k, spacing) in subdomain_spacings(case).into_iter().enumerate() {
                s.push(format!(
                    "coupling.subdomains.{k}.spacing={:e}",
                    spacing / factor
                ));
            }
        }
    }
    s
}

/// The SPH spacing (m) of each `[[coupling.subdomains]]`, in order.
pub(crate) fn subdomain_spacings(case: &Case) -> Vec<f64> {
    crate::scene_coupled::lenient_input(case).map_or_else(Vec::new, |c| {
        c.subdomains.iter().map(|sd| sd.spacing.0).collect()
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct Level {
    pub level: usize,
    pub factor: f64,
    pub sets: Vec<String>,
    pub status: String,
    pub wall_s: f64,
    pub steps: f64,
    pub size: f64,
    pub peak_rss_bytes: f64,
    pub metrics: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct MetricStudy {
    pub values: Vec<f64>,
    /// From the three finest levels; null when the changes do not shrink monotonically.
    pub observed_order: Option<f64>,
    pub extrapolated: Option<f64>,
    /// |extrapolated − finest| (or the last change when no order is available).
    pub error_estimate: f64,
    /// |value − extrapolated| / |extrapolated| at each level.
    pub error_rel: Vec<Option<f64>>,
    /// Whether the changes shrink with refinement at every level.
    pub changes_shrink: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Study {
    pub case: String,
    pub ratio: f64,
    pub levels: Vec<Level>,
    pub metrics: BTreeMap<String, MetricStudy>,
}

/// Observed order and Richardson extrapolation from the three finest values.
pub fn richardson(values: &[f64], ratio: f64) -> MetricStudy {
    let n = values.len();
    let diffs: Vec<f64> = values.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    let changes_shrink = diffs.windows(2).all(|d| d[1] < d[0]);
    let (mut order, mut ext) = (None, None);
    if n >= 3 {
        let (f1, f2, f3) = (values[n - 3], values[n - 2], values[n - 1]);
        let (d1, d2) = (f2 - f1, f3 - f2);
        if d1 != 0.0 && d2 != 0.0 && d1.signum() == d2.signum() && d2.abs() < d1.abs() {
            let p = (d1 / d2).ln() / ratio.ln();
            order = Some(p);
            ext = Some(f3 + d2 / (ratio.powf(p) - 1.0));
        } else if d2 == 0.0 {
            ext = Some(f3);
        }
    }
    let error_estimate = match ext {
        Some(e) => (e - values[n - 1]).abs(),
        None => diffs.last().copied().unwrap_or(0.0),
    };
    let error_rel = values
        .iter()
        .map(|v| ext.filter(|e| *e != 0.0).map(|e| (v - e).abs() / e.abs()))
        .collect();
    MetricStudy {
        values: values.to_vec(),
        observed_order: order,
        extrapolated: ext,
        error_estimate,
        error_rel,
        changes_shrink,
    }
}

fn num(v: &serde_json::Value, path: &[&str]) -> f64 {
    let mut x = v;
    for p in path {
        x = &x[*p];
    }
    x.as_f64().unwrap_or(f64::NAN)
}

/// Run the study. Input errors (levels < 2, a refinement that cannot fit) exit 2 via `CaseError`.
pub fn converge(
    lc: &LoadedCase,
    case_path: Option<&Path>,
    base_sets: &[String],
    levels: usize,
    ratio: f64,
    out: &Path,
    threads: usize,
) -> Result<Study, CaseError> {
    if levels < 2 {
        return Err(CaseError::new(
            "--levels",
            "levels",
            format!("{levels} is out of range; allowed: ≥ 2 (≥ 3 for an observed order)"),
        ));
    }
    if !(ratio > 1.0 && ratio <= 4.0) {
        return Err(CaseError::new(
            "--ratio",
            "ratio",
            format!("{ratio} is out of range; allowed: 1 < ratio ≤ 4"),
        ));
    }
    // The finest level must fit before anything runs.
    let finest = ratio.powi(levels as i32 - 1);
    let sets = merged(base_sets, refinement_sets(&lc.case, finest));
    crate::case::load_case(case_path, &sets).map_err(|e| {
        CaseError::new(
            e.location,
            e.field,
            format!("the finest level (×{finest:.2}) is refused: {}", e.message),
        )
    })?;
    std::fs::create_dir_all(out).map_err(|e| {
        CaseError::new(
            out.display().to_string(),
            "",
            format!("output folder cannot be created: {e}"),
        )
    })?;
    let exe = std::env::current_exe().map_err(|e| CaseError::new("splat", "", e.to_string()))?;
    let mut runs = Vec::new();
    for k in 0..levels {
        let factor = ratio.powi(k as i32);
        let sets = merged(base_sets, refinement_sets(&lc.case, factor));
        let dir = out.join(format!("level-{k}"));
        let mut cmd = Command::new(&exe);
        cmd.arg("run");
        if let Some(p) = case_path {
            cmd.arg(p);
        }
        cmd.args([
            "--out",
            &dir.display().to_string(),
            "--quiet",
            "--threads",
            &threads.to_string(),
        ]);
        for s in &sets {
            cmd.args(["--set", s]);
        }
        eprintln!("level {k}: ×{factor:.3} {}", sets.join(" "));
        let status = cmd
            .output()
            .map_err(|e| CaseError::new("splat", "", e.to_string()))?;
        let summary: serde_json::Value = std::fs::read_to_string(dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(serde_json::Value::Null);
        let metrics: BTreeMap<String, f64> = summary["metrics"]
            .as_object()
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| v.as_f64().map(|x| (k.clone(), x)))
                    .collect()
            })
            .unwrap_or_default();
        runs.push(Level {
            level: k,
            factor,
            sets,
            status: summary["status"]
                .as_str()
                .unwrap_or(if status.status.success() {
                    "complete"
                } else {
                    "failed"
                })
                .to_string(),
            wall_s: num(&summary, &["cost", "wall_s"]),
            steps: num(&summary, &["cost", "steps"]),
            size: num(&summary, &["cost", "elements"]),
            peak_rss_bytes: num(&summary, &["cost", "peak_rss_bytes"]),
            metrics,
        });
    }
    // A level that stopped early has the metrics of a shorter run: the study
    // uses the complete levels before the first one that did not complete.
    let complete = runs
        .iter()
        .position(|r| r.status != "complete")
        .unwrap_or(runs.len());
    if complete < runs.len() {
        eprintln!(
            "level {complete} did not complete ({}); the study uses levels 0..{complete}",
            runs[complete].status
        );
    }
    let used = if complete >= 2 {
        &runs[..complete]
    } else {
        &runs[..0]
    };
    let mut metrics = BTreeMap::new();
    if let Some(first) = used.first() {
        for name in first.metrics.keys() {
            // Cost and bookkeeping figures are not solution metrics.
            let bookkeeping = name.starts_with("ns_per")
                || name.starts_with("coupling_")
                || name.ends_with("_change_rel")
                || name == "particles"
                || name == "neighbours_mean";
            if bookkeeping {
                continue;
            }
            let values: Vec<f64> = used
                .iter()
                .map(|r| r.metrics.get(name).copied().unwrap_or(f64::NAN))
                .collect();
            if values.iter().all(|v| v.is_finite()) {
                metrics.insert(name.clone(), richardson(&values, ratio));
            }
        }
    }
    let study = Study {
        case: lc.case.name.clone(),
        ratio,
        levels: runs,
        metrics,
    };
    write_outputs(&study, out).map_err(|e| CaseError::new(out.display().to_string(), "", e))?;
    Ok(study)
}

fn write_outputs(study: &Study, out: &Path) -> Result<(), String> {
    let json = serde_json::to_string_pretty(study).map_err(|e| e.to_string())?;
    crate::output::write_atomic(&out.join("convergence.json"), json.as_bytes())
        .map_err(|e| e.to_string())?;
    let names: Vec<&String> = study.metrics.keys().collect();
    let mut csv = String::from("level,factor,size,steps,wall_s,peak_rss_bytes");
    for n in &names {
        csv += &format!(",{n},{n}.error_rel");
    }
    csv.push('\n');
    for (i, l) in study.levels.iter().enumerate() {
        csv += &format!(
            "{},{},{},{},{:.6},{}",
            l.level, l.factor, l.size, l.steps, l.wall_s, l.peak_rss_bytes
        );
        for n in &names {
            // Levels after the first incomplete one are not in the study.
            let m = &study.metrics[*n];
            let value = m
                .values
                .get(i)
                .map_or(String::new(), |v| format!("{v:.9e}"));
            let err = m.error_rel.get(i).copied().flatten();
            csv += &format!(
                ",{value},{}",
                err.map_or(String::new(), |e| format!("{e:.6e}"))
            );
        }
        csv.push('\n');
    }
    crate::output::write_atomic(&out.join("convergence.csv"), csv.as_bytes())
        .map_err(|e| e.to_string())?;
    crate::plot::error_vs_cost(study, &out.join("convergence.png"))
}

/// A one-line-per-metric table for the terminal.
pub fn print(study: &Study) {
    println!(
        "{:<30} {:>12} {:>14} {:>12}  values (coarse → fine)",
        "metric", "order", "extrapolated", "error est"
    );
    for (name, m) in &study.metrics {
        let vals: Vec<String> = m.values.iter().map(|v| format!("{v:.5e}")).collect();
        println!(
            "{name:<30} {:>12} {:>14} {:>12.3e}  {}",
            m.observed_order.map_or("-".into(), |p| format!("{p:.2}")),
            m.extrapolated.map_or("-".into(), |e| format!("{e:.5e}")),
            m.error_estimate,
            vals.join("  ")
        );
    }
    for l in &study.levels {
        println!(
            "level {}: ×{:.3}, {} cells/particles, {} steps, {:.2} s, {:.1} MiB peak, {}",
            l.level,
            l.factor,
            l.size,
            l.steps,
            l.wall_s,
            l.peak_rss_bytes / 1048576.0,
            l.status
        );
    }
}

pub fn default_out(case: &Case) -> PathBuf {
    PathBuf::from("runs").join(format!("{}-convergence", case.name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn richardson_recovers_a_second_order_sequence() {
        // f(h) = 1 + 3 h², h = 1, 1/2, 1/4: order 2, limit 1.
        let v = [4.0, 1.75, 1.1875];
        let m = richardson(&v, 2.0);
        let p = m.observed_order.unwrap();
        let e = m.extrapolated.unwrap();
        println!("observed order {p:.6} (exact 2), extrapolated {e:.6} (exact 1)");
        assert!((p - 2.0).abs() < 1e-12 && (e - 1.0).abs() < 1e-12);
        assert!(m.changes_shrink);
    }

    #[test]
    fn a_coupled_case_refines_its_fe_parent_and_every_subdomain_together() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/coupled/fe_sph_small.toml");
        let lc = crate::case::load_case(Some(&path), &[]).unwrap();
        let sets = refinement_sets(&lc.case, 1.5);
        println!("{sets:?}");
        assert_eq!(
            sets,
            [
                "particle.elements_across=24",
                "substrate.fine_size=6.666666666666666e-7",
                "coupling.subdomains.0.spacing=2e-7",
            ]
        );
        // The refined case loads, with the spacing it was given.
        let refined = crate::case::load_case(Some(&path), &sets).unwrap();
        assert_eq!(subdomain_spacings(&refined.case), [2e-7]);
    }

    #[test]
    fn oscillating_sequence_has_no_order() {
        let m = richardson(&[1.0, 2.0, 1.5], 2.0);
        assert!(m.observed_order.is_none());
    }
}
