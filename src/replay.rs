//! `splat replay RUN_DIR --subdomain K [--refine R] --out DIR`: rerun SPH
//! sub-domain K of a coupled run alone, driven by the handshake data the
//! run recorded (`RUN_DIR/handshake.h5`). The case is rebuilt from
//! `RUN_DIR/run.json` (the FE mesh gives the stencils; it is not stepped).
//!
//! At R = 1 the child sees exactly the calls and values it saw in the
//! coupled run, so its fields are bitwise identical; at R > 1 the child is
//! rebuilt at spacing/R and the recorded FE node values are interpolated
//! onto its own handshake points.
//!
//! Output: `DIR/fields.h5` (first and last frame of the child),
//! `DIR/replay.h5` (`final/…`, as in handshake.h5) and `DIR/summary.json`.

use std::path::{Path, PathBuf};

use coupling::{Child, HandshakeMap, Parent};

use crate::output::h5::FieldWriter;
use crate::run::RunError;
use crate::sim::Snapshot;

/// What a replay found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayOutcome {
    pub subdomain: String,
    pub refine: usize,
    pub windows: usize,
    /// Windows whose outputs differ bitwise from the record (R = 1 only).
    pub mismatched_windows: usize,
    /// max |F − F_rec| / max |F_rec| over all windows and points.
    pub max_force_rel: f64,
    pub area_ratio: f64,
    pub interface_layer_thickness_m: f64,
    pub interface_temperature_k: f64,
    pub particles: usize,
    pub wall_s: f64,
}

fn input<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> RunError + '_ {
    move |e| RunError::Input(format!("{}: {e}", path.display()))
}

pub fn replay(
    run_dir: &Path,
    k: usize,
    refine: usize,
    out: &Path,
) -> Result<ReplayOutcome, RunError> {
    let clock = std::time::Instant::now();
    if refine == 0 {
        return Err(RunError::Input("--refine: 0; allowed: ≥ 1".into()));
    }
    let meta_path = run_dir.join("run.json");
    let meta: serde_json::Value = std::fs::read_to_string(&meta_path)
        .map_err(input(&meta_path))
        .and_then(|t| serde_json::from_str(&t).map_err(input(&meta_path)))?;
    let case: Option<PathBuf> = meta.get("case").and_then(|c| c.as_str()).map(PathBuf::from);
    let sets: Vec<String> = meta
        .get("sets")
        .and_then(|s| s.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    let lc = crate::case::load_case(case.as_deref(), &sets)
        .map_err(|e| RunError::Input(e.to_string()))?;
    let hs = run_dir.join("handshake.h5");
    let mut reader = crate::coupled::HandshakeReader::open(&hs, k).map_err(RunError::Input)?;
    let name = reader.name.clone();
    let rec = reader.recording.clone();
    let mut parts =
        crate::scene_coupled::parts(&lc, refine).map_err(|e| RunError::Input(e.to_string()))?;
    if k >= parts.children.len() {
        return Err(RunError::Input(format!(
            "--subdomain {k}: the case has {} sub-domain(s)",
            parts.children.len()
        )));
    }
    let mut child = parts.children.swap_remove(k);
    let sd = &parts.input.subdomains[k];
    let mismatch = |what: &str| {
        RunError::Input(format!(
            "{}: sub-domain {k} does not match the case in {}: {what}",
            hs.display(),
            meta_path.display()
        ))
    };
    if child.surface_nodes() != rec.surface_nodes {
        return Err(mismatch("contact-surface nodes differ"));
    }
    // The child's own map, over the recorded node list.
    let points = child.handshake_points();
    if refine == 1 && points != rec.points {
        return Err(mismatch("handshake points differ"));
    }
    let own = HandshakeMap::new(&parts.parent.stencils(&points), &points)
        .map_err(|e| RunError::Input(e.to_string()))?;
    let mut entries = Vec::with_capacity(own.entries.len());
    for e in &own.entries {
        let mut row = Vec::with_capacity(e.len());
        for &(a, w) in e {
            let node = own.nodes[a as usize];
            let j = rec
                .map_nodes
                .binary_search(&node)
                .map_err(|_| mismatch(&format!("FE node {node} is not in the record")))?;
            row.push((j as u32, w));
        }
        entries.push(row);
    }
    let map = HandshakeMap {
        nodes: rec.map_nodes.clone(),
        entries,
    };
    let (mut v, mut t) = (Vec::new(), Vec::new());
    map.interpolate(&rec.initial_node_v, 3, &mut v);
    map.interpolate(&rec.initial_node_t, 1, &mut t);
    child.set_state(&v, &t);
    crate::run::prepare_out_dir(out)?;
    let first = Snapshot::Sph(child.model.fields());
    let out_err = |e: hdf5::Error| RunError::Output(e.to_string());
    let mut writer = FieldWriter::create(out, &format!("{}_replay_{name}", lc.case.name), &first)
        .map_err(out_err)?;
    writer.write_frame(&first).map_err(out_err)?;
    let subcycles = rec.subcycles * refine as u32;
    let (mut mismatched, mut fd, mut fm) = (0usize, 0.0f64, 0.0f64);
    let mut failure = None;
    let mut windows = 0usize;
    // One recording segment in memory at a time.
    'segments: while let Some(seg) = reader.next_segment().map_err(RunError::Input)? {
        for w in &seg {
            match coupling::replay_window(&mut child, &map, subcycles, w) {
                Ok(r) => {
                    if !r.identical {
                        mismatched += 1;
                    }
                    fd = fd.max(r.force_diff);
                    fm = fm.max(r.force_max);
                    windows += 1;
                }
                Err(e) => {
                    failure = Some(e.to_string());
                    break 'segments;
                }
            }
        }
    }
    if failure.is_none() && windows as u64 != reader.windows {
        return Err(RunError::Input(format!(
            "{}: holds {windows} windows of sub-domain {k}, its header says {}",
            hs.display(),
            reader.windows
        )));
    }
    let last = Snapshot::Sph(child.model.fields());
    writer.write_frame(&last).map_err(out_err)?;
    writer
        .finish(if failure.is_some() {
            "failed"
        } else {
            "complete"
        })
        .map_err(out_err)?;
    {
        let partial = out.join("replay.h5.partial");
        let file = hdf5::File::create(&partial).map_err(out_err)?;
        let g = file.create_group("final").map_err(out_err)?;
        crate::coupled::write_final(&g, &child.model.fields()).map_err(out_err)?;
        file.close().map_err(out_err)?;
        std::fs::rename(&partial, out.join("replay.h5"))
            .map_err(|e| RunError::Output(e.to_string()))?;
    }
    let m = crate::coupled::sub_metrics(&child, sd.spacing.0 / refine as f64, &parts.boxes[k]);
    let outcome = ReplayOutcome {
        subdomain: name,
        refine,
        windows,
        mismatched_windows: if refine == 1 { mismatched } else { 0 },
        max_force_rel: if fm > 0.0 { fd / fm } else { fd },
        area_ratio: m.area_ratio,
        interface_layer_thickness_m: m.interface_layer_thickness_m,
        interface_temperature_k: m.interface_temperature_k,
        particles: child.model.len(),
        wall_s: clock.elapsed().as_secs_f64(),
    };
    let json =
        serde_json::to_string_pretty(&outcome).map_err(|e| RunError::Output(e.to_string()))?;
    crate::output::write_atomic(&out.join("summary.json"), json.as_bytes())
        .map_err(|e| RunError::Output(e.to_string()))?;
    match failure {
        Some(f) => Err(RunError::Numerical(f)),
        None => Ok(outcome),
    }
}
