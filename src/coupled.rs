//! The coupled micro/nano impact as a [`Simulation`]: the hex FE impact is
//! the parent, each `[[coupling.subdomains]]` an SPH child (see
//! `scene_coupled::parts`), stepped one coupling window (= one FE step) at
//! a time by `coupling::Hierarchy`.
//!
//! Output beyond the FE run's: `handshake.h5` (every window's handshake
//! data) and, in `summary.json`, per
//! sub-domain `subdomain.<name>.{area_ratio, interface_layer_thickness_m,
//! max_interface_temperature_k}` and the coupled momentum.
//!
//! Sub-domain metrics (s = SPH spacing, L = box edge, the substrate surface
//! is the deformed FE surface):
//! - area_ratio: A/A0 of the box's material: lateral s × s cells (anchored
//!   at the box's low corner, so that the lattice starts at cell centres)
//!   holding a child particle within one spacing of the surface, times s²,
//!   over the box's cross-section L² (above 1 when the material flattens
//!   beyond the box);
//! - interface_layer_thickness_m: as `nano::metrics` (slabs of height s over
//!   the child's lateral cells where particle and substrate volume fractions
//!   both exceed 10 %), with the substrate volume taken from the FE surface
//!   height in each cell;
//! - max_interface_temperature_k: the largest temperature of a child particle
//!   within one spacing of the surface, sampled every 10 windows and at the end.
//!
//! Energy account of the whole coupled system: FE kinetic energy of its
//! own (weighted) mass, weighted internal and hourglass energy, the FE's
//! contact/erosion/boundary terms, plus each child's kinetic, internal,
//! artificial-stress and contact terms; the SPH–FE surface penalty enters
//! `contact` as the energy stored in it.
//!
//! Recording: the windows are kept in memory only until
//! `[coupling] record_segment_mib` of them have piled up; then they go to
//! a segment file `handshake.seg-NNNNNN.h5` (written `.tmp`, renamed when
//! whole). At the end the segments are merged, one group each, into
//! `handshake.h5.partial`, renamed `handshake.h5` when complete, and
//! removed. A checkpoint first writes what is in memory as a segment and
//! stores the segment count; a resumed run drops the segments written
//! after it. So peak memory holds one segment, and a SIGKILL never leaves
//! a half-written segment that a resume would read.
//!
//! Checkpoints hold the FE parent (`p.` + the hex model's arrays and the
//! weighted hourglass work), each child (`cK.` + the SPH model's arrays,
//! its slaves' velocity, its contact surface's node positions and last
//! reaction), the window counter, the running interface maxima and the
//! recording position, all at a window boundary.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard};

use coupling::hex::HexParent;
use coupling::sph::SphChild;
use coupling::{Hierarchy, Participant, SubdomainRecording};
use micro::{EnergyAccount, StateBlob};

use crate::case::{CaseError, LoadedCase};
use crate::metrics::{MetricKind, MetricsTracker};
use crate::output::h5::{file_len, read_all};
use crate::run::{BuiltScene, Ended, RunError};
use crate::scene::Assembled;
use crate::sim::{Simulation, Snapshot};

/// Per sub-domain facts for metrics and output.
#[derive(Debug, Clone)]
pub struct SubInfo {
    pub name: String,
    pub spacing: f64,
    /// The sub-domain's box (its x/y sides anchor the metric cells).
    pub region: coupling::subdomain::BoxRegion,
    pub max_interface_t: f64,
}

pub struct CoupledState {
    pub h: Hierarchy<HexParent, SphChild>,
    pub subs: Vec<SubInfo>,
    /// Total energy at t = 0, J.
    pub initial: f64,
    /// Total momentum at t = 0, kg·m/s.
    pub p0: [f64; 3],
    pub case_name: String,
    pub recorder: Recorder,
}

/// Where the recording goes: segment files in the run's output folder.
#[derive(Debug, Clone, Default)]
pub struct Recorder {
    pub out: Option<std::path::PathBuf>,
    /// Segment files written so far.
    pub segments: u64,
    /// Write a segment when this many bytes are buffered.
    pub segment_bytes: usize,
}

/// Sub-domain metrics of one child.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SubMetrics {
    pub area_ratio: f64,
    pub interface_layer_thickness_m: f64,
    pub interface_temperature_k: f64,
}

/// Lateral cell of `x`: cells of edge `s` anchored at the box's low
/// corner `o`, so that the lattice (aligned with the box sides at half a
/// spacing) starts at cell centres, not on cell edges.
fn cell(x: &[f64; 3], o: [f64; 3], s: f64) -> (i64, i64) {
    (
        ((x[0] - o[0]) / s).floor() as i64,
        ((x[1] - o[1]) / s).floor() as i64,
    )
}

/// The metrics of child `c` (spacing `s`, box `b`) now.
pub fn sub_metrics(c: &SphChild, s: f64, b: &coupling::subdomain::BoxRegion) -> SubMetrics {
    sub_metrics_of(c, s, b, None)
}

/// [`sub_metrics`] over the particles whose insertion id `i` has
/// `keep[i]` (all when `None`): a part of a larger SPH body. The area
/// ratio is A/A0 of that material: its footprint over its initial
/// footprint, the box's cross-section L².
pub fn sub_metrics_of(
    c: &SphChild,
    s: f64,
    b: &coupling::subdomain::BoxRegion,
    keep: Option<&[bool]>,
) -> SubMetrics {
    let o = b.lo;
    let l = b.hi[0] - b.lo[0];
    let mut f = c.model.fields();
    if let Some(keep) = keep {
        let idx: Vec<usize> = (0..f.id.len())
            .filter(|&i| keep[f.id[i] as usize])
            .collect();
        f.positions = idx.iter().map(|&i| f.positions[i]).collect();
        f.temperature = idx.iter().map(|&i| f.temperature[i]).collect();
        f.volume = idx.iter().map(|&i| f.volume[i]).collect();
    }
    let Some(link) = c.surface.as_ref() else {
        return SubMetrics::default();
    };
    let g = link.surface.geometry.read().expect("surface lock");
    let mut foot = std::collections::BTreeSet::new();
    let mut cells = std::collections::BTreeSet::new();
    let mut t_max: f64 = 0.0;
    for (i, x) in f.positions.iter().enumerate() {
        cells.insert(cell(x, o, s));
        if let Some((_, gap, _)) = g.gap(x, s) {
            if gap < s {
                foot.insert(cell(x, o, s));
                t_max = t_max.max(f.temperature[i]);
            }
        }
    }
    // Slabs of height s from z = 0 (the substrate's initial top).
    let mut slabs: BTreeMap<i64, (f64, f64)> = BTreeMap::new();
    for (i, x) in f.positions.iter().enumerate() {
        let k = (x[2] / s).floor() as i64;
        slabs.entry(k).or_insert((0.0, 0.0)).0 += f.volume[i];
    }
    let heights: Vec<f64> = cells
        .iter()
        .filter_map(|&(i, j)| g.height_at(o[0] + (i as f64 + 0.5) * s, o[1] + (j as f64 + 0.5) * s))
        .collect();
    let (kmin, kmax) = match (slabs.keys().next(), slabs.keys().next_back()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => (0, -1),
    };
    for k in kmin..=kmax {
        let z0 = k as f64 * s;
        let vs: f64 = heights.iter().map(|h| s * s * (h - z0).clamp(0.0, s)).sum();
        slabs.entry(k).or_insert((0.0, 0.0)).1 += vs;
    }
    let slab_vol = cells.len() as f64 * s * s * s;
    let count = slabs
        .values()
        .filter(|(vp, vs)| vp / slab_vol > 0.1 && vs / slab_vol > 0.1)
        .count();
    SubMetrics {
        area_ratio: foot.len() as f64 * s * s / (l * l),
        interface_layer_thickness_m: count as f64 * s,
        interface_temperature_k: t_max,
    }
}

impl CoupledState {
    /// Energy account of the whole coupled system.
    pub fn account(&self) -> EnergyAccount {
        let mut a = self.h.parent.account();
        for c in &self.h.children {
            let e = c.model.energy();
            a.kinetic += e.kinetic;
            a.internal += e.internal;
            a.hourglass += e.artificial;
            // The surface penalty enters as its stored energy (the SPH's own
            // `boundary` term is its work on the moving surface).
            a.contact += e.total() - e.kinetic - e.internal - e.artificial - e.boundary;
            if let Some(s) = c.surface.as_ref() {
                // Stored in the penalty, and taken out by its damping.
                a.contact += s.potential(&c.model) + s.dissipated();
            }
        }
        a.initial = self.initial;
        a
    }

    /// Total momentum, kg·m/s.
    pub fn momentum(&self) -> [f64; 3] {
        let mut p = self.h.parent.momentum();
        for c in &self.h.children {
            let q = c.model.momentum();
            for a in 0..3 {
                p[a] += q[a];
            }
        }
        p
    }

    /// Sample the interface temperatures into the running maxima.
    pub fn sample(&mut self) -> Vec<SubMetrics> {
        let mut out = Vec::new();
        for (c, s) in self.h.children.iter().zip(self.subs.iter_mut()) {
            let m = sub_metrics(c, s.spacing, &s.region);
            s.max_interface_t = s.max_interface_t.max(m.interface_temperature_k);
            out.push(m);
        }
        out
    }

    pub fn sph_particles(&self) -> usize {
        self.h.children.iter().map(|c| c.model.len()).sum()
    }

    /// The FE element-steps and SPH particle-steps per second of simulated
    /// time, the FE stepping at `window` (each child sub-cycles at its own
    /// stable step).
    pub fn work_rate(&self, window: f64) -> crate::sim::WorkRate {
        let particle_steps = self
            .h
            .children
            .iter()
            .map(|c| c.model.live() as f64 / c.model.stable_dt().min(window))
            .sum();
        crate::sim::WorkRate {
            element_steps: micro::FeModel::live_elements(&self.h.parent.model) as f64 / window,
            particle_steps,
        }
    }
}

/// The run loop's handle; the state stays reachable after the loop ends.
pub struct CoupledSim {
    pub state: Arc<Mutex<CoupledState>>,
}

impl CoupledSim {
    fn lock(&self) -> MutexGuard<'_, CoupledState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The shared state of a coupled run.
pub type Handle = Arc<Mutex<CoupledState>>;

impl Simulation for CoupledSim {
    fn time(&self) -> f64 {
        self.lock().h.parent.time()
    }
    fn steps(&self) -> u64 {
        self.lock().h.windows()
    }
    fn stable_dt(&self) -> f64 {
        self.lock().h.window()
    }
    fn step(&mut self) -> Result<(), String> {
        let mut st = self.lock();
        st.h.step().map_err(|e| e.to_string())?;
        if st.h.windows().is_multiple_of(10) {
            st.sample();
        }
        if st.recorder.out.is_some() && st.h.buffered_bytes() >= st.recorder.segment_bytes {
            st.write_segment()?;
        }
        Ok(())
    }
    fn energy(&self) -> EnergyAccount {
        self.lock().account()
    }
    fn live(&self) -> usize {
        let st = self.lock();
        micro::FeModel::live_elements(&st.h.parent.model) + st.sph_particles()
    }
    fn snapshot(&self) -> Snapshot {
        Snapshot::Fe(micro::FeModel::fields(&self.lock().h.parent.model))
    }
    fn save_state(&self) -> Result<StateBlob, String> {
        self.lock().save_state()
    }
    fn restore_state(&mut self, s: &StateBlob) -> Result<(), String> {
        self.lock().restore_state(s)
    }
    fn unit(&self) -> &'static str {
        "element"
    }
    fn work_rate(&self) -> crate::sim::WorkRate {
        let st = self.lock();
        st.work_rate(st.h.window())
    }
    fn zones(&self) -> (usize, usize) {
        let st = self.lock();
        (
            micro::FeModel::live_elements(&st.h.parent.model),
            st.sph_particles(),
        )
    }
    fn attach_output(&mut self, out: &Path, resumed: bool) -> Result<(), String> {
        self.lock().attach(out, resumed)
    }
    fn finish_output(&mut self, out: &Path, status: &str) -> Result<BTreeMap<String, f64>, String> {
        self.lock().finish(out, status)
    }
}

fn segment_path(out: &Path, k: u64) -> std::path::PathBuf {
    out.join(format!("handshake.seg-{k:06}.h5"))
}

/// Segment files in `out` (index, path), sorted; `.tmp` leftovers included
/// with index `u64::MAX`.
fn segment_files(out: &Path) -> Vec<(u64, std::path::PathBuf)> {
    let mut v: Vec<(u64, std::path::PathBuf)> = std::fs::read_dir(out)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter_map(|p| {
                    let n = p.file_name()?.to_str()?.to_string();
                    let rest = n.strip_prefix("handshake.seg-")?;
                    if let Some(i) = rest.strip_suffix(".h5") {
                        return Some((i.parse().ok()?, p));
                    }
                    rest.ends_with(".tmp").then_some((u64::MAX, p))
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

impl CoupledState {
    /// The whole coupled state at a window boundary; what is recorded so
    /// far goes to a segment file first.
    pub fn save_state(&mut self) -> Result<StateBlob, String> {
        if self.h.buffered_bytes() > 0 {
            if self.recorder.out.is_none() {
                return Err("the recording has no output folder yet".into());
            }
            self.write_segment()?;
        }
        let mut b = StateBlob::default();
        self.h.parent.save_state("p.", &mut b)?;
        for (k, c) in self.h.children.iter().enumerate() {
            c.save_state(&format!("c{k}."), &mut b);
        }
        let t = self.h.timing;
        b.put_f64(
            "coupled.scalars",
            vec![t.parent, t.child, t.mapping, t.recording],
        );
        b.put_f64(
            "coupled.max_interface_t",
            self.subs.iter().map(|s| s.max_interface_t).collect(),
        );
        b.put_u64(
            "coupled.counters",
            vec![self.h.windows(), self.recorder.segments],
        );
        Ok(b)
    }

    /// Restore [`save_state`](Self::save_state)'s blob into a state built
    /// from the same case.
    pub fn restore_state(&mut self, b: &StateBlob) -> Result<(), String> {
        let sc = b.f64("coupled.scalars", 4)?.to_vec();
        let tmax = b.f64("coupled.max_interface_t", self.subs.len())?.to_vec();
        let counters = b.u64("coupled.counters", 2)?.to_vec();
        self.h.parent.restore_state("p.", b)?;
        for (k, c) in self.h.children.iter_mut().enumerate() {
            c.restore_state(&format!("c{k}."), b)
                .map_err(|e| format!("sub-domain {k}: {e}"))?;
        }
        self.h.timing = coupling::Timing {
            parent: sc[0],
            child: sc[1],
            mapping: sc[2],
            recording: sc[3],
        };
        for (s, t) in self.subs.iter_mut().zip(tmax) {
            s.max_interface_t = t;
        }
        self.h.set_windows(counters[0]);
        self.h.take_windows();
        self.recorder.segments = counters[1];
        Ok(())
    }

    /// Start (or, resumed, continue) recording into `out`.
    fn attach(&mut self, out: &Path, resumed: bool) -> Result<(), String> {
        for f in ["handshake.h5", "handshake.h5.sum", "handshake.h5.partial"] {
            let _ = std::fs::remove_file(out.join(f));
        }
        for (k, p) in segment_files(out) {
            if !resumed || k >= self.recorder.segments {
                let _ = std::fs::remove_file(p);
            }
        }
        if resumed {
            for k in 0..self.recorder.segments {
                let p = segment_path(out, k);
                if !p.is_file() {
                    return Err(format!(
                        "{}: recording segment missing (the checkpoint expects {})",
                        p.display(),
                        self.recorder.segments
                    ));
                }
            }
        } else {
            self.recorder.segments = 0;
        }
        self.recorder.out = Some(out.to_path_buf());
        Ok(())
    }

    /// The buffered windows into the next segment file.
    fn write_segment(&mut self) -> Result<(), String> {
        let Some(out) = self.recorder.out.clone() else {
            return Ok(());
        };
        let clock = std::time::Instant::now();
        let windows = self.h.take_windows();
        if windows.iter().all(|w| w.is_empty()) {
            return Ok(());
        }
        let path = segment_path(&out, self.recorder.segments);
        let tmp = path.with_extension("h5.tmp");
        let write = || -> hdf5::Result<()> {
            let file = hdf5::File::create(&tmp)?;
            for (k, w) in windows.iter().enumerate() {
                write_windows(&file.create_group(&format!("subdomain_{k}"))?, w)?;
            }
            file.flush()?;
            file.close()
        };
        write().map_err(|e| format!("{}: {e}", tmp.display()))?;
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|_| std::fs::rename(&tmp, &path))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        self.recorder.segments += 1;
        self.h.timing.recording += clock.elapsed().as_secs_f64();
        Ok(())
    }

    /// After the run loop: merge the recording into `handshake.h5` and
    /// return the sub-domain metrics.
    fn finish(&mut self, out: &Path, status: &str) -> Result<BTreeMap<String, f64>, String> {
        let mut extra = BTreeMap::new();
        let now = self.sample();
        for (s, m) in self.subs.iter().zip(&now) {
            let k = |q: &str| format!("subdomain.{}.{q}", s.name);
            extra.insert(k("area_ratio"), m.area_ratio);
            extra.insert(
                k("interface_layer_thickness_m"),
                m.interface_layer_thickness_m,
            );
            extra.insert(k("max_interface_temperature_k"), s.max_interface_t);
        }
        let p = self.momentum();
        let scale = self
            .p0
            .iter()
            .map(|v| v.abs())
            .fold(0.0, f64::max)
            .max(1e-300);
        let dp = (0..3)
            .map(|a| (p[a] - self.p0[a]).abs())
            .fold(0.0, f64::max)
            / scale;
        extra.insert("coupled_momentum_change_rel".into(), dp);
        extra.insert(
            "coupling_retired_handshake_elements".into(),
            self.h.parent.retired() as f64,
        );
        if self.h.records.is_some() {
            self.write_segment()?;
            let clock = std::time::Instant::now();
            let done = out.join("handshake.h5");
            write_handshake(self, out, status).map_err(|e| format!("{}: {e}", done.display()))?;
            // Replay checks the file against this before HDF5 parses it:
            // libhdf5 crashes on some damaged files (fuzz/README.md).
            crate::checkpoint::write_sum(&done).map_err(|e| format!("{}: {e}", done.display()))?;
            for (_, p) in segment_files(out) {
                let _ = std::fs::remove_file(p);
            }
            self.h.timing.recording += clock.elapsed().as_secs_f64();
        }
        let t = self.h.timing;
        extra.insert("coupling_overhead_fraction".into(), t.overhead_fraction());
        extra.insert("coupling_parent_s".into(), t.parent);
        extra.insert("coupling_child_s".into(), t.child);
        extra.insert("coupling_mapping_s".into(), t.mapping);
        extra.insert("coupling_recording_s".into(), t.recording);
        extra.insert(
            "coupling_record_segments".into(),
            self.recorder.segments as f64,
        );
        Ok(extra)
    }
}

/// Build the coupled state from a case, with `subcycles` SPH sub-steps per
/// window (0: the case's `coupling.subcycles`).
pub fn state(
    lc: &LoadedCase,
    subcycles: u32,
) -> Result<(CoupledState, BTreeMap<String, String>), CaseError> {
    let parts = crate::scene_coupled::parts(lc, 1)?;
    let subcycles = if subcycles > 0 {
        subcycles
    } else {
        parts.input.subcycles
    };
    let record = parts.input.record;
    let subs = parts
        .input
        .subdomains
        .iter()
        .zip(&parts.boxes)
        .map(|(sd, b)| SubInfo {
            name: sd.name.clone(),
            spacing: sd.spacing.0,
            region: *b,
            max_interface_t: 0.0,
        })
        .collect();
    let h = Hierarchy::new(parts.parent, parts.children, subcycles, record)
        .map_err(|e| CaseError::new(lc.file(), "coupling", e.to_string()))?;
    // Only now are the handshake masses all added to the FE nodes.
    if let Some(e) = h.parent.setup_error() {
        return Err(CaseError::new(
            lc.file(),
            "coupling.subdomains",
            format!("{e}; allowed: a finer spacing or a wider handshake_width, so that every FE node in a sub-domain's handshake shell has SPH particles around it"),
        ));
    }
    let mut st = CoupledState {
        h,
        subs,
        initial: 0.0,
        p0: [0.0; 3],
        case_name: lc.case.name.clone(),
        recorder: Recorder {
            out: None,
            segments: 0,
            segment_bytes: (parts.input.record_segment_mib * 1048576.0) as usize,
        },
    };
    st.initial = st.account().total();
    st.p0 = st.momentum();
    st.sample();
    Ok((st, parts.plan))
}

/// The model for the run loop and `splat check`.
pub fn assemble(lc: &LoadedCase) -> Result<(Assembled, Handle), CaseError> {
    let (st, mut plan) = state(lc, 0)?;
    let p = lc.case.particle.as_ref().unwrap();
    plan.insert(
        "coupling".into(),
        format!(
            "{} sub-domain(s), one window per FE step, SPH sub-cycling {}; record: {}",
            st.subs.len(),
            match st.h.subcycles {
                0 => "at its own dt (coupling.subcycles = 0)".to_string(),
                r => format!("in {r} equal steps per window (coupling.subcycles)"),
            },
            st.h.records.is_some()
        ),
    );
    let handle = Arc::new(Mutex::new(st));
    let model = CoupledSim {
        state: handle.clone(),
    };
    Ok((
        Assembled {
            model: Box::new(model),
            metrics: MetricKind::Impact {
                particle_body: 0,
                substrate_body: 1,
                d0: p.diameter.0,
            },
            plan,
            sample_every_step: false,
        },
        handle,
    ))
}

/// The scene for `splat run`, with the handle [`finish`] needs.
pub fn build_scene(lc: &LoadedCase) -> Result<(BuiltScene, Handle), CaseError> {
    let (a, h) = assemble(lc)?;
    let mut plan = a.plan;
    let dt = a.model.stable_dt();
    plan.insert("dt_initial".into(), format!("{dt:.3e} s"));
    plan.insert(
        "steps_estimated".into(),
        format!(
            "{:.0} windows (before deformation shrinks dt)",
            (lc.case.end_time.0 / dt).ceil()
        ),
    );
    if !lc.case.probes.is_empty() {
        return Err(CaseError::new(
            lc.file(),
            "probes",
            "coupled runs have no probes yet; allowed: none",
        ));
    }
    Ok((
        BuiltScene {
            case_name: lc.case.name.clone(),
            model: a.model,
            metrics: MetricsTracker::new(a.metrics),
            probes: Vec::new(),
            end_time: lc.case.end_time.0,
            frames: lc.case.frames,
            sample_every_step: false,
            plan,
        },
        h,
    ))
}

/// After the run loop. The recording and the sub-domain metrics are
/// finished by the model itself (`Simulation::finish_output`, so resumed
/// runs get them too); this only hands the result on.
pub fn finish(
    _h: &Handle,
    result: Result<Ended, RunError>,
    _out: &Path,
) -> Result<Ended, RunError> {
    result
}

// ---- handshake.h5 -------------------------------------------------------

/// Per-window fields written to file (windows × values each). The window
/// start values are not written: a window starts where the previous one
/// ended (node values after its correction, surface at its end; the
/// first window at `initial_node_*`/`initial_surface`), so the reader
/// rebuilds them. Nor are the handshake points' velocity and temperature:
/// they are the map of `node_v_final`/`node_t_final`.
pub const WINDOW_FIELDS: [&str; 9] = [
    "node_v_end",
    "node_v_final",
    "node_t_end",
    "node_t_final",
    "surface_end",
    "positions",
    "force_mean",
    "heat",
    "surface_impulse",
];

fn field<'a>(w: &'a coupling::WindowData, name: &str) -> &'a [f64] {
    match name {
        "node_v_end" => &w.node_v_end,
        "node_v_final" => &w.node_v_final,
        "node_t_end" => &w.node_t_end,
        "node_t_final" => &w.node_t_final,
        "surface_end" => &w.surface_end,
        "positions" => &w.positions,
        "force_mean" => &w.force_mean,
        "heat" => &w.heat,
        _ => &w.surface_impulse,
    }
}

fn field_mut<'a>(w: &'a mut coupling::WindowData, name: &str) -> &'a mut Vec<f64> {
    match name {
        "node_v_end" => &mut w.node_v_end,
        "node_v_final" => &mut w.node_v_final,
        "node_t_end" => &mut w.node_t_end,
        "node_t_final" => &mut w.node_t_final,
        "surface_end" => &mut w.surface_end,
        "positions" => &mut w.positions,
        "force_mean" => &mut w.force_mean,
        "heat" => &mut w.heat,
        _ => &mut w.surface_impulse,
    }
}

fn h5e<E: std::fmt::Display>(e: E) -> hdf5::Error {
    hdf5::Error::from(e.to_string().as_str())
}

fn str_attr(loc: &hdf5::Location, name: &str, value: &str) -> hdf5::Result<()> {
    let v: hdf5::types::VarLenUnicode = value.parse().map_err(h5e)?;
    loc.new_attr::<hdf5::types::VarLenUnicode>()
        .create(name)?
        .write_scalar(&v)
}

fn f64s_2d(g: &hdf5::Group, name: &str, v: &[f64], cols: usize) -> hdf5::Result<()> {
    let rows = v.len().checked_div(cols).unwrap_or(0);
    g.new_dataset::<f64>()
        .shape((rows, cols))
        .create(name)?
        .write_raw(v)
}

/// Windows into `g`: `index` (first window), `dt`, `substeps` and every
/// [`WINDOW_FIELDS`] entry.
fn write_windows(g: &hdf5::Group, w: &[coupling::WindowData]) -> hdf5::Result<()> {
    let first = w.first().map_or(0, |w| w.index);
    g.new_attr::<u64>().create("first")?.write_scalar(&first)?;
    let dt: Vec<f64> = w.iter().map(|w| w.dt).collect();
    f64s_2d(g, "dt", &dt, 1)?;
    let sub: Vec<u32> = w.iter().map(|w| w.substeps).collect();
    g.new_dataset::<u32>()
        .shape(sub.len())
        .create("substeps")?
        .write_raw(&sub)?;
    for name in WINDOW_FIELDS {
        let cols = w.first().map_or(0, |w| field(w, name).len());
        let flat: Vec<f64> = w
            .iter()
            .flat_map(|w| field(w, name).iter().copied())
            .collect();
        f64s_2d(g, name, &flat, cols)?;
    }
    Ok(())
}

/// Layout: `/` attributes `case`, `status`, `subdomains`; one group
/// `/subdomain_K` per child with attributes `name`, `spacing`, `subcycles`,
/// `windows`; datasets `map_nodes`, `surface_nodes` (u32), `points` (N×3),
/// `initial_node_v`, `initial_node_t`, `initial_surface`; the windows in
/// groups `windows/NNNNNN` (one per recording segment, in order, attribute
/// `first` = its first window) holding `dt`, `substeps` and every
/// [`WINDOW_FIELDS`] entry; and the child's final fields `final/{coords,
/// velocity, temperature, eps_p, pressure, density}` in particle insertion
/// order. Written `.partial`, renamed when complete.
fn write_handshake(st: &CoupledState, out: &Path, status: &str) -> hdf5::Result<()> {
    let Some(recs) = st.h.records.as_ref() else {
        return Ok(());
    };
    let partial = out.join("handshake.h5.partial");
    let file = hdf5::File::create(&partial)?;
    str_attr(&file, "case", &st.case_name)?;
    str_attr(&file, "status", status)?;
    str_attr(&file, "units", "SI (m, s, kg, K, N)")?;
    file.new_attr::<u64>()
        .create("subdomains")?
        .write_scalar(&(recs.len() as u64))?;
    let mut groups = Vec::new();
    for (k, rec) in recs.iter().enumerate() {
        let g = file.create_group(&format!("subdomain_{k}"))?;
        str_attr(&g, "name", &st.subs[k].name)?;
        // Readers take the name from these bytes: a variable-length string is
        // read through HDF5's global heap, whose parser crashes (SIGSEGV in
        // H5HG_read, libhdf5 1.10) on a corrupt file; found by `fuzz/run`.
        let name = st.subs[k].name.as_bytes();
        g.new_attr::<u8>()
            .shape(name.len().max(1))
            .create("name_utf8")?
            .write_raw(if name.is_empty() { &[0u8][..] } else { name })?;
        g.new_attr::<f64>()
            .create("spacing")?
            .write_scalar(&st.subs[k].spacing)?;
        g.new_attr::<u32>()
            .create("subcycles")?
            .write_scalar(&rec.subcycles)?;
        g.new_attr::<u64>()
            .create("windows")?
            .write_scalar(&st.h.windows())?;
        let u32s = |name: &str, v: &[u32]| -> hdf5::Result<()> {
            g.new_dataset::<u32>()
                .shape(v.len())
                .create(name)?
                .write_raw(v)
        };
        u32s("map_nodes", &rec.map_nodes)?;
        u32s("surface_nodes", &rec.surface_nodes)?;
        let pts: Vec<f64> = rec.points.iter().flatten().copied().collect();
        f64s_2d(&g, "points", &pts, 3)?;
        f64s_2d(&g, "initial_node_v", &rec.initial_node_v, 3)?;
        f64s_2d(&g, "initial_node_t", &rec.initial_node_t, 1)?;
        f64s_2d(&g, "initial_surface", &rec.initial_surface, 3)?;
        groups.push(g.create_group("windows")?);
        write_final(&g.create_group("final")?, &st.h.children[k].model.fields())?;
    }
    // The segments, one at a time (memory: one segment).
    for s in 0..st.recorder.segments {
        let seg = hdf5::File::open(segment_path(out, s))?;
        for (k, g) in groups.iter().enumerate() {
            let from = seg.group(&format!("subdomain_{k}"))?;
            let to = g.create_group(&format!("{s:06}"))?;
            let first: u64 = from.attr("first")?.read_scalar()?;
            to.new_attr::<u64>().create("first")?.write_scalar(&first)?;
            let sub = from.dataset("substeps")?.read_raw::<u32>()?;
            to.new_dataset::<u32>()
                .shape(sub.len())
                .create("substeps")?
                .write_raw(&sub)?;
            for name in std::iter::once("dt").chain(WINDOW_FIELDS) {
                let d = from.dataset(name)?;
                let v = d.read_raw::<f64>()?;
                to.new_dataset::<f64>()
                    .shape(d.shape())
                    .create(name)?
                    .write_raw(&v)?;
            }
        }
    }
    // HDF5 writes its last metadata when the last handle goes, not at close().
    drop(groups);
    file.flush()?;
    file.close()?;
    std::fs::rename(&partial, out.join("handshake.h5")).map_err(h5e)
}

/// A child's fields in insertion order (the store is Morton-sorted).
pub fn insertion_order(f: &nano::ParticleFields) -> Vec<usize> {
    let mut order: Vec<usize> = (0..f.id.len()).collect();
    order.sort_by_key(|&i| f.id[i]);
    order
}

/// Final child fields into `g` (insertion order).
pub fn write_final(g: &hdf5::Group, f: &nano::ParticleFields) -> hdf5::Result<()> {
    let order = insertion_order(f);
    let v3 = |v: &[[f64; 3]]| -> Vec<f64> { order.iter().flat_map(|&i| v[i]).collect() };
    let v1 = |v: &[f64]| -> Vec<f64> { order.iter().map(|&i| v[i]).collect() };
    for (name, data, cols) in [
        ("coords", v3(&f.positions), 3),
        ("velocity", v3(&f.velocity), 3),
        ("temperature", v1(&f.temperature), 1),
        ("eps_p", v1(&f.eps_p), 1),
        ("pressure", v1(&f.pressure), 1),
        ("density", v1(&f.density), 1),
    ] {
        g.new_dataset::<f64>()
            .shape((data.len() / cols, cols))
            .create(name)?
            .write_raw(&data[..])?;
    }
    Ok(())
}

/// Sub-domain `k` of a handshake file, read segment by segment.
pub struct HandshakeReader {
    path: std::path::PathBuf,
    group: hdf5::Group,
    segments: Vec<String>,
    /// The static data (no windows).
    pub recording: SubdomainRecording,
    pub name: String,
    /// Windows the file says it holds.
    pub windows: u64,
    next: usize,
    prev: coupling::WindowData,
    /// The file's size in bytes: the bound on every array read from it.
    file_len: u64,
}

impl HandshakeReader {
    /// Open sub-domain `k` of a recording a user hands to replay: the sum
    /// is checked, then the whole sub-domain is read once in a child process
    /// (crate::isolate) before this process reads it.
    pub fn open(path: &Path, k: usize) -> Result<Self, String> {
        crate::checkpoint::verify_sum(path)
            .map_err(|m| format!("{}: not a valid recording: {m}", path.display()))?;
        crate::isolate::trial_read(path, crate::isolate::untrusted(path), || {
            Self::read_through(path, k)
        })?;
        Self::open_in_process(path, k)
    }

    /// Read every segment of sub-domain `k`, for the trial and the fuzzer.
    pub fn read_through(path: &Path, k: usize) -> Result<(), String> {
        let mut reader = Self::open_in_process(path, k)?;
        while reader.next_segment()?.is_some() {}
        Ok(())
    }

    /// Open without the checks of `open`: only for files known to be good.
    pub fn open_in_process(path: &Path, k: usize) -> Result<Self, String> {
        let f = |e: hdf5::Error| format!("{}: {e}", path.display());
        let file = hdf5::File::open(path).map_err(f)?;
        let len = file_len(path).map_err(f)?;
        let g = file
            .group(&format!("subdomain_{k}"))
            .map_err(|e| format!("{}: no sub-domain {k}: {e}", path.display()))?;
        let name_bytes = g
            .attr("name_utf8")
            .and_then(|a| read_all::<u8>(&a, len))
            .map_err(f)?;
        let name = String::from_utf8(name_bytes)
            .map_err(|e| format!("{}: sub-domain {k} name: {e}", path.display()))?
            .trim_end_matches('\0')
            .to_string();
        let subcycles: u32 = g
            .attr("subcycles")
            .and_then(|a| a.read_scalar())
            .map_err(f)?;
        let windows: u64 = g.attr("windows").and_then(|a| a.read_scalar()).map_err(f)?;
        let u32s = |n: &str| {
            g.dataset(n)
                .and_then(|d| read_all::<u32>(&d, len))
                .map_err(f)
        };
        let f64s = |n: &str| {
            g.dataset(n)
                .and_then(|d| read_all::<f64>(&d, len))
                .map_err(f)
        };
        let pts = f64s("points")?;
        let recording = SubdomainRecording {
            subcycles,
            map_nodes: u32s("map_nodes")?,
            surface_nodes: u32s("surface_nodes")?,
            points: pts.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            initial_node_v: f64s("initial_node_v")?,
            initial_node_t: f64s("initial_node_t")?,
            initial_surface: f64s("initial_surface")?,
            windows: Vec::new(),
        };
        let wg = g.group("windows").map_err(f)?;
        let mut segments = wg.member_names().map_err(f)?;
        segments.sort();
        let prev = coupling::WindowData {
            node_v_final: recording.initial_node_v.clone(),
            node_t_final: recording.initial_node_t.clone(),
            surface_end: recording.initial_surface.clone(),
            ..Default::default()
        };
        Ok(HandshakeReader {
            path: path.to_path_buf(),
            group: wg,
            segments,
            recording,
            name: name.to_string(),
            windows,
            next: 0,
            prev,
            file_len: len,
        })
    }

    /// The next segment's windows (start values rebuilt), or `None` at the end.
    pub fn next_segment(&mut self) -> Result<Option<Vec<coupling::WindowData>>, String> {
        let Some(sname) = self.segments.get(self.next).cloned() else {
            return Ok(None);
        };
        self.next += 1;
        let path = self.path.display().to_string();
        let f = |e: hdf5::Error| format!("{path}: windows/{sname}: {e}");
        let g = self.group.group(&sname).map_err(f)?;
        let len = self.file_len;
        let first: u64 = g.attr("first").and_then(|a| a.read_scalar()).map_err(f)?;
        let dt = g
            .dataset("dt")
            .and_then(|d| read_all::<f64>(&d, len))
            .map_err(f)?;
        let sub = g
            .dataset("substeps")
            .and_then(|d| read_all::<u32>(&d, len))
            .map_err(f)?;
        if sub.len() != dt.len() {
            return Err(format!(
                "{path}: windows/{sname}: dt and substeps differ in length"
            ));
        }
        let n = dt.len();
        let mut out: Vec<coupling::WindowData> = dt
            .iter()
            .zip(&sub)
            .enumerate()
            .map(|(i, (&dt, &substeps))| coupling::WindowData {
                index: first + i as u64,
                dt,
                substeps,
                ..Default::default()
            })
            .collect();
        for name in WINDOW_FIELDS {
            let d = g.dataset(name).map_err(f)?;
            let flat = read_all::<f64>(&d, len).map_err(f)?;
            let shape = d.shape();
            if shape.len() != 2 || shape[0] != n || flat.len() != n * shape[1] {
                return Err(format!(
                    "{path}: dataset windows/{sname}/{name} has shape {shape:?}, expected ({n}, …)"
                ));
            }
            let cols = shape[1];
            for (w, row) in out.iter_mut().zip(flat.chunks(cols.max(1))) {
                *field_mut(w, name) = if cols == 0 { Vec::new() } else { row.to_vec() };
            }
        }
        for w in &mut out {
            w.node_v_start = std::mem::take(&mut self.prev.node_v_final);
            w.node_t_start = std::mem::take(&mut self.prev.node_t_final);
            w.surface_start = std::mem::take(&mut self.prev.surface_end);
            self.prev.node_v_final = w.node_v_final.clone();
            self.prev.node_t_final = w.node_t_final.clone();
            self.prev.surface_end = w.surface_end.clone();
        }
        Ok(Some(out))
    }
}

/// Read a child's final fields (insertion order) from a handshake or replay file.
pub fn read_final(path: &Path, group: &str) -> Result<BTreeMap<String, Vec<f64>>, String> {
    let f = |e: hdf5::Error| format!("{}: {e}", path.display());
    let file = hdf5::File::open(path).map_err(f)?;
    let g = file.group(group).map_err(f)?;
    let mut out = BTreeMap::new();
    for n in [
        "coords",
        "velocity",
        "temperature",
        "eps_p",
        "pressure",
        "density",
    ] {
        out.insert(
            n.to_string(),
            g.dataset(n).and_then(|d| d.read_raw::<f64>()).map_err(f)?,
        );
    }
    Ok(out)
}
