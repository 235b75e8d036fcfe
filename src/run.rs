//! The run loop: step the model, sample metrics and probes, write frames,
//! and leave either complete output or output clearly marked failed.

use crate::metrics::MetricsTracker;
use crate::output::h5::FieldWriter;
use crate::output::history::History;
use crate::output::summary::{peak_rss_bytes, Cost, EnergySummary, Summary};
use micro::{FeModel, Fields};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A probe: a named cell whose T, p and εp go to history.csv.
#[derive(Debug, Clone)]
pub struct Probe {
    pub name: String,
    pub cell: usize,
}

/// A model ready to run, with what the output needs to know about it.
pub struct BuiltScene {
    pub case_name: String,
    pub model: Box<dyn FeModel>,
    pub metrics: MetricsTracker,
    pub probes: Vec<Probe>,
    pub end_time: f64,
    pub frames: usize,
    /// Sample metrics every step (wave gauges need it); else ~400 samples a run.
    pub sample_every_step: bool,
    pub plan: BTreeMap<String, String>,
}

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    pub threads: usize,
    pub progress: bool,
}

/// Why a run ended early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad input or an unwritable output folder: exit 2.
    #[error("{0}")]
    Input(String),
    /// The solver stopped on a numerical failure; output holds the last good state: exit 1.
    #[error("numerical failure: {0}")]
    Numerical(String),
    #[error("output error: {0}")]
    Output(String),
}

fn out_err<E: std::fmt::Display>(e: E) -> RunError {
    RunError::Output(e.to_string())
}

/// Make sure the output folder exists and can be written, before any work.
pub fn prepare_out_dir(dir: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(dir).map_err(|e| {
        RunError::Input(format!(
            "{}: output folder cannot be created: {e}",
            dir.display()
        ))
    })?;
    let probe = dir.join(".splat-write-test");
    std::fs::write(&probe, b"ok").map_err(|e| {
        RunError::Input(format!(
            "{}: output folder cannot be written: {e}",
            dir.display()
        ))
    })?;
    let _ = std::fs::remove_file(probe);
    // A previous run's results must not survive to look like this run's.
    for f in ["summary.json", "fields.h5", "fields.xdmf", "history.csv"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    Ok(())
}

fn history_columns(probes: &[Probe]) -> Vec<String> {
    let mut c: Vec<String> = [
        "time_s",
        "step",
        "dt_s",
        "kinetic_j",
        "internal_j",
        "hourglass_j",
        "contact_j",
        "eroded_j",
        "boundary_j",
        "external_work_j",
        "energy_error_rel",
        "live_elements",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for p in probes {
        for q in ["temperature_k", "pressure_pa", "eps_p"] {
            c.push(format!("{}.{q}", p.name));
        }
    }
    c
}

fn history_row(model: &dyn FeModel, f: &Fields, probes: &[Probe]) -> Vec<f64> {
    let e = model.energy();
    let mut r = vec![
        model.time(),
        model.steps() as f64,
        model.stable_dt(),
        e.kinetic,
        e.internal,
        e.hourglass,
        e.contact,
        e.eroded,
        e.boundary,
        e.external_work,
        e.error_rel(),
        model.live_elements() as f64,
    ];
    for p in probes {
        r.extend([f.temperature[p.cell], f.pressure[p.cell], f.eps_p[p.cell]]);
    }
    r
}

pub fn run(mut scene: BuiltScene, opts: &RunOptions) -> Result<Summary, RunError> {
    prepare_out_dir(&opts.out)?;
    let start = Instant::now();
    let elements = scene.model.live_elements();
    let mut summary = Summary {
        case: scene.case_name.clone(),
        status: "running".into(),
        plan: scene.plan.clone(),
        ..Default::default()
    };
    summary.write(&opts.out).map_err(out_err)?;

    let f0 = scene.model.fields();
    let mut writer = FieldWriter::create(&opts.out, &scene.case_name, &f0).map_err(out_err)?;
    writer.write_frame(&f0).map_err(out_err)?;
    let mut history =
        History::create(&opts.out, &history_columns(&scene.probes)).map_err(out_err)?;
    scene.metrics.sample(&f0);
    history
        .row(&history_row(scene.model.as_ref(), &f0, &scene.probes))
        .map_err(out_err)?;

    let end = scene.end_time;
    let est_steps = (end / scene.model.stable_dt()).ceil().max(1.0) as u64;
    let sample_every = if scene.sample_every_step {
        1
    } else {
        (est_steps / 400).max(1)
    };
    let frame_dt = end / scene.frames as f64;
    let mut next_frame = frame_dt;
    let bar = progress_bar(opts.progress, end);
    let mut failure: Option<String> = None;
    let mut last = f0;
    while scene.model.time() < end * (1.0 - 1e-12) {
        if let Err(e) = scene.model.step() {
            failure = Some(e.to_string());
            break;
        }
        let t = scene.model.time();
        let steps = scene.model.steps();
        let frame_due = t >= next_frame * (1.0 - 1e-12);
        if steps % sample_every == 0 || frame_due || t >= end {
            last = scene.model.fields();
            scene.metrics.sample(&last);
            history
                .row(&history_row(scene.model.as_ref(), &last, &scene.probes))
                .map_err(out_err)?;
            if frame_due {
                writer.write_frame(&last).map_err(out_err)?;
                next_frame += frame_dt;
            }
        }
        if let Some(b) = &bar {
            if steps % 50 == 0 {
                b.set_position((t / end * 1e6) as u64);
                let rate = steps as f64 / start.elapsed().as_secs_f64().max(1e-9);
                b.set_message(format!("t = {t:.3e} s, step {steps}, {rate:.0} steps/s"));
            }
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // The model is still at its last good step: write it as the final frame.
    let final_fields = scene.model.fields();
    if final_fields.step != last.step || failure.is_some() {
        scene.metrics.sample(&final_fields);
        writer.write_frame(&final_fields).map_err(out_err)?;
        history
            .row(&history_row(
                scene.model.as_ref(),
                &final_fields,
                &scene.probes,
            ))
            .map_err(out_err)?;
    }
    history.finish().map_err(out_err)?;
    let status = if failure.is_some() {
        "failed"
    } else {
        "complete"
    };
    writer.finish(status).map_err(out_err)?;

    let wall = start.elapsed().as_secs_f64();
    let steps = scene.model.steps();
    let e = scene.model.energy();
    summary.status = status.into();
    summary.reason = failure.clone();
    summary.metrics = scene.metrics.finish(&final_fields);
    summary.cost = Cost {
        wall_s: wall,
        steps,
        threads: opts.threads,
        elements,
        ns_per_element_cycle: wall * 1e9 / (steps.max(1) as f64 * elements.max(1) as f64),
        peak_rss_bytes: peak_rss_bytes(),
    };
    summary.energy = EnergySummary {
        error_rel: e.error_rel(),
        hourglass_over_internal: e.hourglass_over_internal(),
        account: e,
    };
    summary.write(&opts.out).map_err(out_err)?;
    match failure {
        Some(reason) => Err(RunError::Numerical(format!(
            "{reason}; the last good state (t = {:.6e} s) is in {}",
            final_fields.time,
            opts.out.join("fields.h5").display()
        ))),
        None => Ok(summary),
    }
}

fn progress_bar(enabled: bool, end: f64) -> Option<indicatif::ProgressBar> {
    if !enabled || !std::io::stdout().is_terminal() {
        return None;
    }
    let b = indicatif::ProgressBar::new(1_000_000);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {percent:>3}% {msg} [{elapsed_precise}, ETA {eta_precise}]",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_message(format!("to {end:.3e} s"));
    Some(b)
}
