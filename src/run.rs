//! The run loop: step the model, sample metrics and probes, write frames,
//! and leave either complete output or output clearly marked failed.

use crate::metrics::MetricsTracker;
use crate::output::h5::FieldWriter;
use crate::output::history::History;
use crate::output::summary::{peak_rss_bytes, Cost, EnergySummary, Summary};
use crate::sim::{Simulation, Snapshot};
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
    pub model: Box<dyn Simulation>,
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
    /// Simulated time between checkpoints.
    pub checkpoint_every: Option<f64>,
    /// Stop when the energy balance error exceeds this (`solver.energy_error_limit`).
    pub energy_error_limit: f64,
    /// Stop when the projected step count exceeds this multiple of the
    /// first step's estimate (`solver.step_budget`).
    pub step_budget: f64,
}

/// Steps over which the progress guard takes the mean time step: long
/// enough that one crushed element's brief dip does not stop a run.
pub const PROGRESS_WINDOW: u64 = 500;

/// First step at which the energy-balance guard applies.
pub const ENERGY_GUARD_FROM_STEP: u64 = 100;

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

/// A frame of fields.h5: the snapshot and, beside SPH particles on an FE
/// block, the block's fields at the same time.
fn write_frame(
    writer: &mut FieldWriter,
    model: &dyn Simulation,
    snap: &Snapshot,
) -> crate::output::h5::H5Result<()> {
    writer.write_frame(snap)?;
    match model.substrate_fields() {
        Some(s) => writer.write_substrate_frame(&s),
        None => Ok(()),
    }
}

fn history_row(model: &dyn Simulation, snap: &Snapshot, probes: &[Probe]) -> Vec<f64> {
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
        model.live() as f64,
    ];
    if let Some(f) = snap.fe() {
        for p in probes {
            r.extend([f.temperature[p.cell], f.pressure[p.cell], f.eps_p[p.cell]]);
        }
    }
    r
}

/// Where the loop is, beyond the model: restored exactly on resume.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LoopState {
    pub next_frame: f64,
    pub frame_dt: f64,
    pub sample_every: u64,
    pub last_sampled_step: u64,
    pub frames_written: usize,
    pub history_rows: usize,
    pub wall_before_s: f64,
    pub metrics: MetricsTracker,
    /// The first step's stable dt, s: the step budget's base (0 in
    /// checkpoints written before the guard: resume takes the current dt).
    #[serde(default)]
    pub first_dt: f64,
    /// Time and step at the start of the progress guard's current window.
    #[serde(default)]
    pub window_start: (f64, u64),
}

/// How a run ended without a numerical failure.
pub enum Ended {
    Complete(Box<Summary>),
    /// SIGINT/SIGTERM: a checkpoint was written; outputs stay marked partial.
    Interrupted {
        checkpoint: PathBuf,
    },
}

pub fn run(mut scene: BuiltScene, opts: &RunOptions) -> Result<Ended, RunError> {
    if opts.checkpoint_every.is_some() {
        if let Err(e) = scene.model.save_state() {
            return Err(RunError::Input(format!(
                "--checkpoint-every: {e} (supported: axisymmetric and hex FE, SPH and coupled models)"
            )));
        }
    }
    prepare_out_dir(&opts.out)?;
    crate::checkpoint::clear(&opts.out);
    scene
        .model
        .attach_output(&opts.out, false)
        .map_err(RunError::Output)?;
    let summary = Summary {
        case: scene.case_name.clone(),
        status: "running".into(),
        plan: scene.plan.clone(),
        ..Default::default()
    };
    summary.write(&opts.out).map_err(out_err)?;
    let f0 = scene.model.snapshot();
    let mut writer = FieldWriter::create(&opts.out, &scene.case_name, &f0).map_err(out_err)?;
    if let Some(s) = scene.model.substrate_fields() {
        writer.add_substrate(&s).map_err(out_err)?;
    }
    write_frame(&mut writer, scene.model.as_ref(), &f0).map_err(out_err)?;
    let mut history =
        History::create(&opts.out, &history_columns(&scene.probes)).map_err(out_err)?;
    let mut metrics = scene.metrics.clone();
    metrics.sample(&f0);
    history
        .row(&history_row(scene.model.as_ref(), &f0, &scene.probes))
        .map_err(out_err)?;
    let first_dt = scene.model.stable_dt();
    let est_steps = (scene.end_time / first_dt).ceil().max(1.0) as u64;
    let frame_dt = scene.end_time / scene.frames as f64;
    let state = LoopState {
        next_frame: frame_dt,
        frame_dt,
        sample_every: if scene.sample_every_step {
            1
        } else {
            (est_steps / 400).max(1)
        },
        last_sampled_step: 0,
        frames_written: 1,
        history_rows: 1,
        wall_before_s: 0.0,
        metrics,
        first_dt,
        window_start: (scene.model.time(), scene.model.steps()),
    };
    drive(scene, opts, writer, history, state)
}

/// Continue a run from its newest valid checkpoint.
pub fn resume(mut scene: BuiltScene, opts: &RunOptions) -> Result<Ended, RunError> {
    let (path, ck) = crate::checkpoint::newest_valid(&opts.out).map_err(RunError::Input)?;
    scene
        .model
        .restore_state(&ck.model)
        .map_err(|e| RunError::Input(format!("{}: {e}", path.display())))?;
    scene
        .model
        .attach_output(&opts.out, true)
        .map_err(|e| RunError::Input(format!("{}: cannot resume: {e}", path.display())))?;
    // The fields file as it was at the checkpoint, checked before HDF5 sees it.
    let copy = crate::checkpoint::fields_copy(&path);
    crate::checkpoint::verify_sum(&copy)
        .map_err(|e| RunError::Input(format!("{}: cannot resume: {e}", copy.display())))?;
    std::fs::copy(&copy, opts.out.join("fields.h5.partial"))
        .map_err(|e| RunError::Input(format!("{}: {e}", copy.display())))?;
    let writer = FieldWriter::reopen_checked(&opts.out, ck.state.frames_written)
        .map_err(|e| RunError::Input(format!("cannot resume: {e}")))?;
    let history = History::reopen(&opts.out, ck.state.history_rows).map_err(|e| {
        RunError::Input(format!(
            "{}: cannot resume: {e}",
            opts.out.join("history.csv.partial").display()
        ))
    })?;
    eprintln!(
        "resuming from {} (t = {:.6e} s, step {})",
        path.display(),
        scene.model.time(),
        scene.model.steps()
    );
    drive(scene, opts, writer, history, ck.state)
}

fn drive(
    mut scene: BuiltScene,
    opts: &RunOptions,
    mut writer: FieldWriter,
    mut history: History,
    mut st: LoopState,
) -> Result<Ended, RunError> {
    let start = Instant::now();
    let elements = scene.model.live();
    let end = scene.end_time;
    let bar = progress_bar(opts.progress, end);
    let stop = crate::checkpoint::stop_flag();
    let mut next_checkpoint = opts
        .checkpoint_every
        .map(|dt| (scene.model.time() / dt).floor() * dt + dt);
    let mut failure: Option<String> = None;
    let steps0 = scene.model.steps();
    if st.first_dt <= 0.0 {
        st.first_dt = scene.model.stable_dt();
        st.window_start = (scene.model.time(), steps0);
    }
    while scene.model.time() < end * (1.0 - 1e-12) {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            // Outputs stay `.partial` and summary.json says `running`: never complete-looking.
            return match checkpoint_now(&scene, opts, &mut writer, &mut history, &st, start) {
                Ok(path) => Ok(Ended::Interrupted { checkpoint: path }),
                Err(e) => Err(RunError::Output(format!(
                    "interrupted without a checkpoint: {e}"
                ))),
            };
        }
        if let Err(e) = scene.model.step() {
            failure = Some(e.to_string());
            break;
        }
        let t = scene.model.time();
        // An unstable solution creates energy long before it goes non-finite:
        // stop while the state is still finite and say so.
        // From step 100 on: in the first steps of a driven run (prescribed
        // velocity) the balance is a ratio of tiny numbers, and the half-step
        // offset of the kinetic energy alone makes it O(1).
        let err = scene.model.energy().error_rel();
        if scene.model.steps() >= ENERGY_GUARD_FROM_STEP && err > opts.energy_error_limit {
            failure = Some(format!(
                "energy balance error {err:.3e} exceeds solver.energy_error_limit = {} at t = {t:.6e} s (step {}): the solution has gone unstable; try a smaller solver.dt_safety or a coarser mesh where elements are crushed",
                opts.energy_error_limit,
                scene.model.steps()
            ));
            break;
        }
        if let Some(cause) = stalled(&mut st, scene.model.steps(), t, end, opts.step_budget) {
            failure = Some(cause);
            break;
        }
        let steps = scene.model.steps();
        let frame_due = t >= st.next_frame * (1.0 - 1e-12);
        if steps.is_multiple_of(st.sample_every) || frame_due || t >= end {
            let f = scene.model.snapshot();
            st.metrics.sample(&f);
            history
                .row(&history_row(scene.model.as_ref(), &f, &scene.probes))
                .map_err(out_err)?;
            st.history_rows += 1;
            st.last_sampled_step = steps;
            if frame_due {
                write_frame(&mut writer, scene.model.as_ref(), &f).map_err(out_err)?;
                st.frames_written += 1;
                st.next_frame += st.frame_dt;
            }
        }
        if let Some(tc) = next_checkpoint {
            if t >= tc && t < end {
                checkpoint_now(&scene, opts, &mut writer, &mut history, &st, start)?;
                next_checkpoint = Some(tc + opts.checkpoint_every.unwrap_or(f64::INFINITY));
            }
        }
        if let Some(b) = &bar {
            if steps.is_multiple_of(50) {
                let rate = (steps - steps0) as f64 / start.elapsed().as_secs_f64().max(1e-9);
                b.set_position((t / end * 1e6) as u64);
                b.set_message(format!("t = {t:.3e} s, step {steps}, {rate:.0} steps/s"));
            }
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // The model is still at its last good step: write it as the final frame.
    let final_fields = scene.model.snapshot();
    if final_fields.step() != st.last_sampled_step || failure.is_some() {
        st.metrics.sample(&final_fields);
        write_frame(&mut writer, scene.model.as_ref(), &final_fields).map_err(out_err)?;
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
    crate::checkpoint::clear(&opts.out);

    let wall = st.wall_before_s + start.elapsed().as_secs_f64();
    let steps = scene.model.steps();
    let e = scene.model.energy();
    let mut summary = Summary {
        case: scene.case_name.clone(),
        status: status.into(),
        reason: failure.clone(),
        metrics: st
            .metrics
            .finish(&final_fields, scene.model.neighbours_mean()),
        cost: Cost {
            wall_s: wall,
            steps,
            threads: opts.threads,
            elements,
            ns_per_element_cycle: wall * 1e9 / (steps.max(1) as f64 * elements.max(1) as f64),
            peak_rss_bytes: peak_rss_bytes(),
        },
        energy: EnergySummary {
            error_rel: e.error_rel(),
            hourglass_over_internal: e.hourglass_over_internal(),
            account: e,
        },
        plan: scene.plan.clone(),
    };
    let extra = scene
        .model
        .finish_output(&opts.out, status)
        .map_err(RunError::Output)?;
    summary.metrics.extend(extra);
    if scene.model.unit() == "particle" {
        // A model that sub-cycles gave its own figure.
        let ns = summary.cost.ns_per_element_cycle;
        summary
            .metrics
            .entry("ns_per_particle_step".into())
            .or_insert(ns);
    }
    summary.write(&opts.out).map_err(out_err)?;
    match failure {
        Some(reason) => Err(RunError::Numerical(format!(
            "{reason}; the last good state (t = {:.6e} s) is in {}",
            final_fields.time(),
            opts.out.join("fields.h5").display()
        ))),
        None => Ok(Ended::Complete(Box::new(summary))),
    }
}

/// The progress guard: at the end of each window of [`PROGRESS_WINDOW`]
/// steps, the steps still needed at the window's mean dt, plus those taken,
/// against `budget` times the first step's estimate. Simulated time and
/// step counts only, so a restart stops at the same step.
fn stalled(st: &mut LoopState, steps: u64, t: f64, end: f64, budget: f64) -> Option<String> {
    let (t0, s0) = st.window_start;
    // A model with no step limit of its own (nothing to integrate) has no budget.
    if steps < s0 + PROGRESS_WINDOW || !(st.first_dt > 0.0 && st.first_dt.is_finite()) {
        return None;
    }
    st.window_start = (t, steps);
    let dt_mean = (t - t0) / (steps - s0) as f64;
    let promised = end / st.first_dt;
    let projected = steps as f64 + (end - t).max(0.0) / dt_mean;
    (projected > budget * promised).then(|| {
        format!(
            "no progress: the mean time step of the last {PROGRESS_WINDOW} steps is {dt_mean:.3e} s ({:.2e} of the first, {:.3e} s); at that rate the run needs {projected:.3e} steps in all, over solver.step_budget = {budget} times the {promised:.3e} its first step promised (t = {t:.6e} s, step {steps}); raise solver.step_budget to let it go on, or coarsen the mesh where elements are crushed",
            dt_mean / st.first_dt,
            st.first_dt
        )
    })
}

fn checkpoint_now(
    scene: &BuiltScene,
    opts: &RunOptions,
    writer: &mut FieldWriter,
    history: &mut History,
    st: &LoopState,
    start: Instant,
) -> Result<PathBuf, RunError> {
    writer.flush().map_err(out_err)?;
    history.flush().map_err(out_err)?;
    let model = scene.model.save_state().map_err(RunError::Output)?;
    let mut state = st.clone();
    state.wall_before_s += start.elapsed().as_secs_f64();
    crate::checkpoint::write(
        &opts.out,
        scene.model.steps(),
        scene.model.time(),
        &model,
        &state,
    )
    .map_err(out_err)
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
