//! `splat stress-test`: run a case at the extremes, one factor at a time, and
//! classify each run. Every run must either complete with an energy error
//! ≤ 2 % and finite metrics, or stop early with a named cause (or be refused
//! as bad input). A silent NaN, a larger energy error, a crash or a hang is a
//! violation, and the command then exits 1.
//!
//! Each run is a child `splat run` process with a wall-clock limit, so that a
//! hang or a panic is observed from outside instead of taking the sweep down.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::case::{Kind, LoadedCase};

/// Largest energy-balance error a completed run may have.
pub const ENERGY_TOL: f64 = 0.02;

/// One point of the sweep: the factor varied and the overrides that set it.
#[derive(Debug, Clone, Serialize)]
pub struct Variant {
    pub axis: String,
    pub value: String,
    pub sets: Vec<String>,
}

#[derive(Debug, Clone, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Completed, energy error within tolerance, metrics finite.
    Complete,
    /// Stopped early with a named cause (exit 1, summary says why).
    Stopped,
    /// Refused as bad input (exit 2) with a message.
    Refused,
    /// Anything else: silent NaN, energy error, crash, hang.
    Violation,
}

#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    pub variant: Variant,
    pub verdict: Verdict,
    pub detail: String,
    pub energy_error: Option<f64>,
    pub wall_s: f64,
}

/// The sweep for a case: each extreme on its own around the case's values.
/// `reduced` keeps the end points only (the CI sweep).
pub fn variants(lc: &LoadedCase, reduced: bool) -> Vec<Variant> {
    let c = &lc.case;
    let mut out = Vec::new();
    let mut add = |axis: &str, value: String, sets: Vec<String>| {
        out.push(Variant {
            axis: axis.into(),
            value,
            sets,
        })
    };
    let pick = |all: &[f64], ends: &[f64]| -> Vec<f64> {
        if reduced {
            ends.to_vec()
        } else {
            all.to_vec()
        }
    };
    let melt = |key: &str| {
        lc.library
            .get(key)
            .and_then(|m| m.melt_temperature())
            .unwrap_or(f64::NAN)
    };
    let (body, velocity_key) = match c.kind {
        Kind::AgglomerateImpact => ("agglomerate", "agglomerate.velocity"),
        _ => ("particle", "particle.velocity"),
    };
    for v in pick(&[50.0, 300.0, 900.0, 1500.0], &[50.0, 1500.0]) {
        add(
            "velocity",
            format!("{v} m/s"),
            vec![format!("{velocity_key}={v}")],
        );
    }
    let tm = match c.kind {
        Kind::AgglomerateImpact => c.agglomerate.as_ref().map(|a| melt(&a.material)),
        _ => c.particle.as_ref().map(|p| melt(&p.material)),
    };
    if let Some(tm) = tm.filter(|t| t.is_finite()) {
        for f in pick(&[0.5, 0.95], &[0.95]) {
            let t = (f * tm).round();
            add(
                "T0",
                format!("{f}·Tm = {t} K"),
                vec![format!("{body}.temperature=\"{t} K\"")],
            );
        }
        add(
            "T0",
            "300 K".into(),
            vec![format!("{body}.temperature=\"300 K\"")],
        );
    }
    match c.kind {
        Kind::AgglomerateImpact => {
            for cfl in pick(&[0.1, 0.6, 1.0], &[1.0]) {
                add(
                    "CFL",
                    format!("sph.cfl {cfl}"),
                    vec![format!("sph.cfl={cfl}")],
                );
            }
            if let Some(a) = &c.agglomerate {
                let n = a.particles_across_primary;
                let levels: Vec<usize> = if reduced { vec![1] } else { vec![1, n + 1] };
                for k in levels {
                    add(
                        "resolution",
                        format!("{k} particles across a primary"),
                        vec![format!("agglomerate.particles_across_primary={k}")],
                    );
                }
            }
            if c.wall.is_some() {
                add(
                    "material",
                    "very soft wall (extreme.soft_al)".into(),
                    vec!["wall.material=\"extreme.soft_al\"".into()],
                );
            }
        }
        _ => {
            for s in pick(&[0.3, 0.6, 1.0], &[0.3, 1.0]) {
                add(
                    "CFL",
                    format!("dt safety {s}"),
                    vec![format!("solver.dt_safety={s}")],
                );
            }
            if let (Some(p), Some(s)) = (&c.particle, &c.substrate) {
                let factors: &[f64] = if reduced { &[0.5] } else { &[0.5, 1.5] };
                for &f in factors {
                    let across = ((p.elements_across as f64 * f).round() as usize).max(4);
                    let fine = s.fine_size.0 / f;
                    add(
                        "resolution",
                        format!("{across} elements across, fine {:.3} µm", fine * 1e6),
                        vec![
                            format!("particle.elements_across={across}"),
                            format!("substrate.fine_size=\"{} um\"", fine * 1e6),
                        ],
                    );
                }
                add(
                    "material",
                    "very soft substrate (extreme.soft_al)".into(),
                    vec!["substrate.material=\"extreme.soft_al\"".into()],
                );
                if c.kind == Kind::Coupled {
                    handshake_variants(c, reduced, &mut add);
                }
                let tm_sub = melt(&s.material);
                if tm_sub.is_finite() && !reduced {
                    let t = (0.95 * tm_sub).round();
                    add(
                        "T0",
                        format!("substrate 0.95·Tm = {t} K"),
                        vec![format!("substrate.temperature=\"{t} K\"")],
                    );
                }
            }
        }
    }
    out
}

/// Coupled cases: the handshake shell from 1 to 4 SPH layers (every
/// sub-domain at once; the reduced sweep keeps the thinnest), and the
/// sub-cycle ratio from 1 to 64 (the reduced sweep keeps 64).
fn handshake_variants(
    c: &crate::case::Case,
    reduced: bool,
    add: &mut impl FnMut(&str, String, Vec<String>),
) {
    let spacings = crate::converge::subdomain_spacings(c);
    let layers: &[usize] = if reduced { &[1] } else { &[1, 2, 4] };
    for &n in layers {
        let sets = spacings
            .iter()
            .enumerate()
            .map(|(k, dx)| {
                format!(
                    "coupling.subdomains.{k}.handshake_width={:e}",
                    n as f64 * dx
                )
            })
            .collect();
        add("handshake", format!("{n} SPH layers"), sets);
    }
    let ratios: &[u32] = if reduced { &[64] } else { &[1, 4, 16, 64] };
    for &r in ratios {
        add(
            "sub-cycles",
            format!("{r} SPH steps per window"),
            vec![format!("coupling.subcycles={r}")],
        );
    }
}

/// Run one variant as a child process and classify what happened.
pub fn run_one(
    exe: &Path,
    case: &Path,
    base_sets: &[String],
    v: &Variant,
    dir: &Path,
    threads: usize,
    limit: Duration,
) -> Outcome {
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg(case)
        .arg("--out")
        .arg(dir)
        .arg("--quiet")
        .arg("--threads")
        .arg(threads.to_string());
    for s in base_sets.iter().chain(&v.sets) {
        cmd.arg("--set").arg(s);
    }
    let clock = Instant::now();
    let outcome = |verdict, detail: String, energy_error| Outcome {
        variant: v.clone(),
        verdict,
        detail,
        energy_error,
        wall_s: clock.elapsed().as_secs_f64(),
    };
    let mut child = match cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn() {
        Ok(c) => c,
        Err(e) => return outcome(Verdict::Violation, format!("cannot start: {e}"), None),
    };
    // Drain stderr on a thread so a chatty child cannot block on a full pipe.
    let mut err_pipe = child.stderr.take();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(p) = err_pipe.as_mut() {
            let _ = std::io::Read::read_to_string(p, &mut s);
        }
        s
    });
    let status = loop {
        match child.try_wait() {
            Ok(Some(st)) => break Some(st),
            Ok(None) if clock.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(_) => break None,
        }
    };
    let stderr = reader.join().unwrap_or_default();
    let last_line = stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .to_string();
    let Some(status) = status else {
        return outcome(
            Verdict::Violation,
            format!("hang: killed after {:.0} s", limit.as_secs_f64()),
            None,
        );
    };
    let summary: Option<serde_json::Value> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let energy = summary
        .as_ref()
        .and_then(|s| s["energy"]["error_rel"].as_f64());
    match status.code() {
        Some(0) => {
            let Some(s) = summary else {
                return outcome(
                    Verdict::Violation,
                    "exit 0 without summary.json".into(),
                    None,
                );
            };
            let non_finite: Vec<String> = s["metrics"]
                .as_object()
                .map(|m| {
                    m.iter()
                        .filter(|(_, v)| !v.as_f64().is_some_and(f64::is_finite))
                        .map(|(k, _)| k.clone())
                        .collect()
                })
                .unwrap_or_default();
            if s["status"] != "complete" {
                outcome(
                    Verdict::Violation,
                    format!("exit 0 but status {}", s["status"]),
                    energy,
                )
            } else if !non_finite.is_empty() {
                outcome(
                    Verdict::Violation,
                    format!("silent non-finite metrics: {}", non_finite.join(", ")),
                    energy,
                )
            } else if !energy.is_some_and(|e| e <= ENERGY_TOL) {
                outcome(
                    Verdict::Violation,
                    format!(
                        "energy error {:.3e} above {ENERGY_TOL}",
                        energy.unwrap_or(f64::NAN)
                    ),
                    energy,
                )
            } else {
                outcome(Verdict::Complete, String::new(), energy)
            }
        }
        Some(1) => {
            let reason = summary
                .as_ref()
                .and_then(|s| s["reason"].as_str().map(str::to_string));
            match reason {
                Some(r) if summary.as_ref().is_some_and(|s| s["status"] == "failed") => {
                    outcome(Verdict::Stopped, r, energy)
                }
                _ => outcome(
                    Verdict::Violation,
                    format!("exit 1 without a failed summary: {last_line}"),
                    energy,
                ),
            }
        }
        Some(2) => outcome(Verdict::Refused, last_line, None),
        Some(c) => outcome(Verdict::Violation, format!("exit {c}: {last_line}"), energy),
        None => outcome(
            Verdict::Violation,
            format!("killed by a signal: {last_line}"),
            energy,
        ),
    }
}

/// The whole sweep, written to `out/stress.json` and `out/stress.md`.
pub fn stress_test(
    lc: &LoadedCase,
    case: &Path,
    base_sets: &[String],
    reduced: bool,
    out: &Path,
    threads: usize,
    limit: Duration,
) -> Result<Vec<Outcome>, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the splat binary: {e}"))?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut results = Vec::new();
    let list = variants(lc, reduced);
    for (k, v) in list.iter().enumerate() {
        let dir: PathBuf = out.join(format!("run_{k:02}"));
        let o = run_one(&exe, case, base_sets, v, &dir, threads, limit);
        println!(
            "[{}/{}] {} = {}: {:?} {} ({:.1} s)",
            k + 1,
            list.len(),
            v.axis,
            v.value,
            o.verdict,
            o.detail,
            o.wall_s
        );
        results.push(o);
    }
    write_reports(lc, &results, out)?;
    Ok(results)
}

fn write_reports(lc: &LoadedCase, results: &[Outcome], out: &Path) -> Result<(), String> {
    let io = |e: std::io::Error| format!("{}: {e}", out.display());
    let mut md = format!(
        "# Stress test of `{}`\n\nEach row varies one factor from the case. Pass: complete with energy error ≤ {ENERGY_TOL}, or stopped with a named cause, or refused as bad input.\n\n| factor | value | outcome | energy error | wall s | cause |\n|---|---|---|---|---|---|\n",
        lc.case.name
    );
    for o in results {
        md.push_str(&format!(
            "| {} | {} | {:?} | {} | {:.1} | {} |\n",
            o.variant.axis,
            o.variant.value,
            o.verdict,
            o.energy_error.map_or("–".into(), |e| format!("{e:.2e}")),
            o.wall_s,
            o.detail.replace('|', "/")
        ));
    }
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for o in results {
        *counts.entry(format!("{:?}", o.verdict)).or_default() += 1;
    }
    md.push_str(&format!("\nTotals: {counts:?}\n"));
    let write = |name: &str, text: &str| -> Result<(), String> {
        let tmp = out.join(format!("{name}.partial"));
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(text.as_bytes()).map_err(io)?;
        std::fs::rename(&tmp, out.join(name)).map_err(io)
    };
    write("stress.md", &md)?;
    let json = serde_json::to_string_pretty(results).map_err(|e| e.to_string())?;
    write("stress.json", &json)
}
