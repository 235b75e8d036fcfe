//! One parent with several child sub-domains, windows of variable length.
//!
//! The window algorithm is that of [`crate::window`] (predict with the
//! child's forces now, parent step, child sub-cycles with targets linear in
//! time, correct with the window-average force), applied to every child
//! with one parent step per window; the window is the parent's stable step
//! (or `subcycles` × the children's smallest stable step, if shorter).
//! Children may also meet a contact surface of the parent: its node
//! positions are interpolated linearly in time across the window like the
//! imposed velocities; the reaction goes back like the handshake forces
//! (predicted as the reaction now, held over the window, corrected at the
//! window end so that the parent receives exactly the impulse the
//! particles delivered).
//!
//! Everything a child sees is recorded per window ([`SubdomainRecording`]),
//! so [`replay_window`] can rerun it alone, bit for bit.

use std::time::Instant;

use crate::map::HandshakeMap;
use crate::participant::{Child, CouplingError, Parent};
use crate::window::{advance_clipped, Timing};

/// What one child saw and did in one window.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WindowData {
    pub index: u64,
    pub dt: f64,
    pub substeps: u32,
    /// Parent values at the child's map nodes: start, trial end, after the
    /// correction (3 per node for velocity, 1 for temperature).
    pub node_v_start: Vec<f64>,
    pub node_v_end: Vec<f64>,
    pub node_v_final: Vec<f64>,
    pub node_t_start: Vec<f64>,
    pub node_t_end: Vec<f64>,
    pub node_t_final: Vec<f64>,
    /// Contact-surface node positions at the window start and end.
    pub surface_start: Vec<f64>,
    pub surface_end: Vec<f64>,
    /// At each handshake point at the window end: position, velocity and
    /// temperature (after the correction), window-average force of the
    /// child on it (N) and heat (J).
    pub positions: Vec<f64>,
    pub velocity: Vec<f64>,
    pub temperature: Vec<f64>,
    pub force_mean: Vec<f64>,
    pub heat: Vec<f64>,
    /// Reaction impulse on the surface nodes, N·s.
    pub surface_impulse: Vec<f64>,
}

impl WindowData {
    /// Values held (f64 count, roughly).
    pub fn len(&self) -> usize {
        self.node_v_start.len() * 3
            + self.node_t_start.len() * 3
            + self.surface_start.len() * 2
            + self.positions.len() * 2
            + self.temperature.len()
            + self.force_mean.len()
            + self.heat.len()
            + self.surface_impulse.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The record of one child: enough to rerun it alone.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SubdomainRecording {
    /// Fixed sub-steps per window (0: the child's own stable dt).
    pub subcycles: u32,
    pub map_nodes: Vec<u32>,
    pub surface_nodes: Vec<u32>,
    /// Reference positions of the handshake points.
    pub points: Vec<[f64; 3]>,
    pub initial_node_v: Vec<f64>,
    pub initial_node_t: Vec<f64>,
    /// Contact-surface node positions at t = 0 (3 per node).
    pub initial_surface: Vec<f64>,
    pub windows: Vec<WindowData>,
}

#[derive(Debug, Default)]
struct Scratch {
    nv0: Vec<f64>,
    nt0: Vec<f64>,
    nv1: Vec<f64>,
    nt1: Vec<f64>,
    v0: Vec<f64>,
    v1: Vec<f64>,
    t0: Vec<f64>,
    t1: Vec<f64>,
    vt: Vec<f64>,
    tt: Vec<f64>,
    xs: Vec<f64>,
    sx0: Vec<f64>,
    sx1: Vec<f64>,
    /// Surface node velocities at the window start.
    sv0: Vec<f64>,
    f0: Vec<f64>,
    r0: Vec<f64>,
    nodal: Vec<f64>,
    nodal_h: Vec<f64>,
}

/// Sub-cycle one child through a window: `fixed` equal sub-steps, or its
/// own stable dt with the last sub-step clipped (the last two split evenly
/// rather than leave a sliver). Targets and surface positions are linear in
/// time between the window's start and end values.
#[allow(clippy::too_many_arguments)]
pub fn drive_window<C: Child>(
    child: &mut C,
    w: f64,
    fixed: u32,
    (v0, v1): (&[f64], &[f64]),
    (t0, t1): (&[f64], &[f64]),
    (sx0, sx1): (&[f64], &[f64]),
    vt: &mut Vec<f64>,
    tt: &mut Vec<f64>,
    xs: &mut Vec<f64>,
) -> Result<u32, CouplingError> {
    let mut n = 0u32;
    let mut elapsed = 0.0;
    // The surface moves linearly over the window.
    let sv: Vec<f64> = sx0.iter().zip(sx1).map(|(a, b)| (b - a) / w).collect();
    loop {
        let rem = w - elapsed;
        if rem <= 0.0 {
            break;
        }
        let (dt, last) = if fixed > 0 {
            let last = n + 1 >= fixed;
            (if last { rem } else { w / fixed as f64 }, last)
        } else {
            crate::window::clipped_substep(child.stable_dt(), rem, "SPH child", child.time())?
        };
        let end = if last { w } else { elapsed + dt };
        let s = end / w;
        let lerp = |out: &mut Vec<f64>, a: &[f64], b: &[f64]| {
            out.clear();
            out.extend(a.iter().zip(b).map(|(a, b)| a + s * (b - a)));
        };
        lerp(vt, v0, v1);
        lerp(tt, t0, t1);
        child.set_targets(vt, tt);
        if !sx0.is_empty() {
            if last {
                // Exactly the end value: the next window starts from it.
                xs.clear();
                xs.extend_from_slice(sx1);
            } else {
                lerp(xs, sx0, sx1);
            }
            child.set_surface(xs, &sv);
        }
        child.advance(dt)?;
        n += 1;
        elapsed = end;
        if last {
            break;
        }
    }
    Ok(n)
}

/// A parent and its children.
pub struct Hierarchy<P: Parent, C: Child> {
    pub parent: P,
    pub children: Vec<C>,
    pub maps: Vec<HandshakeMap>,
    pub surface_nodes: Vec<Vec<u32>>,
    /// Fixed sub-steps per window (0: each child's own stable dt).
    pub subcycles: u32,
    /// Cap the window at this many children's stable steps (0: at
    /// `subcycles` of them when those are fixed, else no cap).
    pub window_limit: u32,
    pub timing: Timing,
    pub records: Option<Vec<SubdomainRecording>>,
    /// Union of the children's map nodes, and each map node's place in it.
    union: Vec<u32>,
    union_of: Vec<Vec<u32>>,
    /// Nodes loaded over a window (map and surface nodes) and the place of
    /// each child's map and surface nodes in that list.
    load_nodes: Vec<u32>,
    load_of_map: Vec<Vec<u32>>,
    load_of_surface: Vec<Vec<u32>>,
    scratch: Vec<Scratch>,
    load: Vec<f64>,
    windows: u64,
}

fn gather(src: &[f64], idx: &[u32], dim: usize, out: &mut Vec<f64>) {
    out.clear();
    for &i in idx {
        out.extend_from_slice(&src[dim * i as usize..dim * (i as usize + 1)]);
    }
}

impl<P: Parent, C: Child> Hierarchy<P, C> {
    /// The children's handshake points must already be chosen and the
    /// parent's weights set; builds the maps and slaves the points.
    pub fn new(
        mut parent: P,
        mut children: Vec<C>,
        subcycles: u32,
        record: bool,
    ) -> Result<Self, CouplingError> {
        let mut maps = Vec::new();
        let mut surface_nodes = Vec::new();
        for (k, c) in children.iter().enumerate() {
            let points = c.handshake_points();
            // A child may meet the parent through a contact surface only.
            if points.is_empty() && c.surface_nodes().is_empty() {
                return Err(CouplingError::Setup(format!(
                    "sub-domain {k}: no handshake points and no contact surface"
                )));
            }
            let map = HandshakeMap::new(&parent.stencils(&points), &points)?;
            let (m, cap) = c.handshake_inertia();
            let (mut nm, mut nc) = (Vec::new(), Vec::new());
            map.spread(&m, 1, &mut nm);
            map.spread(&cap, 1, &mut nc);
            parent.add_slave_inertia(&map.nodes, &nm, &nc);
            maps.push(map);
            surface_nodes.push(c.surface_nodes());
        }
        let mut union: Vec<u32> = maps.iter().flat_map(|m| m.nodes.clone()).collect();
        union.sort_unstable();
        union.dedup();
        let union_of = maps
            .iter()
            .map(|m| {
                m.nodes
                    .iter()
                    .map(|n| union.binary_search(n).unwrap() as u32)
                    .collect()
            })
            .collect();
        let mut load_nodes = union.clone();
        load_nodes.extend(surface_nodes.iter().flatten().copied());
        load_nodes.sort_unstable();
        load_nodes.dedup();
        let place = |v: &[u32]| -> Vec<u32> {
            v.iter()
                .map(|n| load_nodes.binary_search(n).unwrap() as u32)
                .collect()
        };
        let load_of_map = maps.iter().map(|m| place(&m.nodes)).collect();
        let load_of_surface = surface_nodes.iter().map(|s| place(s)).collect();
        let mut h = Hierarchy {
            load_nodes,
            load_of_map,
            load_of_surface,
            parent,
            scratch: (0..children.len()).map(|_| Scratch::default()).collect(),
            maps,
            surface_nodes,
            subcycles,
            window_limit: 0,
            timing: Timing::default(),
            records: None,
            union,
            union_of,
            load: Vec::new(),
            windows: 0,
            children: Vec::new(),
        };
        // Start consistent: the points take the parent's values.
        let (uv, ut) = h.parent.sample(&h.union);
        let mut recs = Vec::new();
        for (k, c) in children.iter_mut().enumerate() {
            let s = &mut h.scratch[k];
            gather(&uv, &h.union_of[k], 3, &mut s.nv0);
            gather(&ut, &h.union_of[k], 1, &mut s.nt0);
            h.maps[k].interpolate(&s.nv0, 3, &mut s.v0);
            h.maps[k].interpolate(&s.nt0, 1, &mut s.t0);
            c.set_state(&s.v0, &s.t0);
            recs.push(SubdomainRecording {
                subcycles,
                map_nodes: h.maps[k].nodes.clone(),
                surface_nodes: h.surface_nodes[k].clone(),
                points: c.handshake_points(),
                initial_node_v: s.nv0.clone(),
                initial_node_t: s.nt0.clone(),
                initial_surface: h.parent.positions(&h.surface_nodes[k]),
                windows: Vec::new(),
            });
        }
        h.children = children;
        if record {
            h.records = Some(recs);
        }
        Ok(h)
    }

    pub fn windows(&self) -> u64 {
        self.windows
    }

    /// Set the window counter (a restored checkpoint).
    pub fn set_windows(&mut self, n: u64) {
        self.windows = n;
    }

    /// Bytes of window data recorded and not yet taken.
    pub fn buffered_bytes(&self) -> usize {
        self.records.as_ref().map_or(0, |r| {
            r.iter().flat_map(|s| &s.windows).map(|w| 8 * w.len()).sum()
        })
    }

    /// Take the recorded windows of every child (oldest first), leaving
    /// the records' static data in place.
    pub fn take_windows(&mut self) -> Vec<Vec<WindowData>> {
        self.records.as_mut().map_or(Vec::new(), |r| {
            r.iter_mut()
                .map(|s| std::mem::take(&mut s.windows))
                .collect()
        })
    }

    /// The next window's length.
    pub fn window(&self) -> f64 {
        let mut w = self.parent.stable_dt();
        let cap = if self.window_limit > 0 {
            self.window_limit
        } else {
            self.subcycles
        };
        if cap > 0 {
            for c in &self.children {
                w = w.min(cap as f64 * c.stable_dt());
            }
        }
        w
    }

    /// One window. On error the parent may have advanced (the coupled state
    /// is then not a consistent restart point; the error names the time).
    pub fn step(&mut self) -> Result<(), CouplingError> {
        let w = self.window();
        if !(w.is_finite() && w > 0.0) {
            return Err(CouplingError::Step {
                who: "coupled window".into(),
                time: self.parent.time(),
                cause: format!("window {w:e} s"),
            });
        }
        let clock = Instant::now();
        // 1. Predict: the children's forces now, as a load over the window.
        self.load.clear();
        self.load.resize(3 * self.load_nodes.len(), 0.0);
        let (uv, ut) = self.parent.sample(&self.union);
        for (k, c) in self.children.iter_mut().enumerate() {
            let s = &mut self.scratch[k];
            s.f0 = c.handshake_forces();
            self.maps[k].spread(&s.f0, 3, &mut s.nodal);
            for (j, &u) in self.load_of_map[k].iter().enumerate() {
                for a in 0..3 {
                    self.load[3 * u as usize + a] += s.nodal[3 * j + a];
                }
            }
            s.r0 = c.surface_reaction();
            for (j, &u) in self.load_of_surface[k].iter().enumerate() {
                for a in 0..3 {
                    self.load[3 * u as usize + a] += s.r0[3 * j + a];
                }
            }
            gather(&uv, &self.union_of[k], 3, &mut s.nv0);
            gather(&ut, &self.union_of[k], 1, &mut s.nt0);
            self.maps[k].interpolate(&s.nv0, 3, &mut s.v0);
            self.maps[k].interpolate(&s.nt0, 1, &mut s.t0);
            // The surface where the child has it (see step 2).
            s.sx0 = c.surface_positions();
            s.sv0 = self.parent.sample(&self.surface_nodes[k]).0;
        }
        self.parent.set_window_load(&self.load_nodes, &self.load);
        let c1 = Instant::now();
        // 2. Parent.
        advance_clipped(&mut self.parent, w, |_, _, _| {})?;
        let c2 = Instant::now();
        let (uv, ut) = self.parent.sample(&self.union);
        for k in 0..self.children.len() {
            let s = &mut self.scratch[k];
            gather(&uv, &self.union_of[k], 3, &mut s.nv1);
            gather(&ut, &self.union_of[k], 1, &mut s.nt1);
            self.maps[k].interpolate(&s.nv1, 3, &mut s.v1);
            self.maps[k].interpolate(&s.nt1, 1, &mut s.t1);
            // The child's surface moves by the window times the mean of
            // the nodes' velocities at its start and end, as the slaves
            // do (the map of the same velocities, `drive_window`). The
            // parent is central-difference: its nodes move at the end
            // velocity through the step, but the energy a load held over
            // the step gives it is the load times the mean velocity. With
            // the surface moving at the end velocity the child's work on
            // it exceeds what the parent receives by F·(v1 − v0)·w/2 a
            // window, one-signed where the stiff penalty drives the nodes
            // (F and the nodes' acceleration in phase): 1.1 % of the
            // energy lost over the 40 ns of the 500 m/s coupled case. The
            // child's surface then trails the parent's by w·(v1 − v0)/2,
            // which does not accumulate (the sum telescopes).
            let sv1 = self.parent.sample(&self.surface_nodes[k]).0;
            s.sx1.clear();
            s.sx1.extend(
                s.sx0
                    .iter()
                    .zip(s.sv0.iter().zip(&sv1))
                    .map(|(x, (a, b))| x + w * (0.5 * (a + b))),
            );
        }
        let c3 = Instant::now();
        // 3. Children sub-cycle.
        let mut substeps = vec![0u32; self.children.len()];
        for (k, c) in self.children.iter_mut().enumerate() {
            let s = &mut self.scratch[k];
            substeps[k] = drive_window(
                c,
                w,
                self.subcycles,
                (&s.v0, &s.v1),
                (&s.t0, &s.t1),
                (&s.sx0, &s.sx1),
                &mut s.vt,
                &mut s.tt,
                &mut s.xs,
            )?;
        }
        let c4 = Instant::now();
        // 4. Correct with the window-average forces; surface reactions.
        let mut sums = Vec::with_capacity(self.children.len());
        for (k, c) in self.children.iter_mut().enumerate() {
            let s = &mut self.scratch[k];
            let (g, heat) = c.take_window_sums();
            let corr: Vec<f64> = g.iter().zip(&s.f0).map(|(gi, fi)| gi - w * fi).collect();
            self.maps[k].spread(&corr, 3, &mut s.nodal);
            self.maps[k].spread(&heat, 1, &mut s.nodal_h);
            self.parent
                .apply_correction(&self.maps[k].nodes, &s.nodal, &s.nodal_h);
            let j = c.take_surface_impulse();
            if !j.is_empty() {
                let nodes = &self.surface_nodes[k];
                let corr: Vec<f64> = j.iter().zip(&s.r0).map(|(ji, ri)| ji - w * ri).collect();
                self.parent
                    .apply_correction(nodes, &corr, &vec![0.0; nodes.len()]);
            }
            sums.push((g, heat, j));
        }
        // 5. Points follow the corrected parent.
        let (uv, ut) = self.parent.sample(&self.union);
        let mut finals = Vec::with_capacity(self.children.len());
        for (k, c) in self.children.iter_mut().enumerate() {
            let s = &mut self.scratch[k];
            let (mut nvf, mut ntf) = (Vec::new(), Vec::new());
            gather(&uv, &self.union_of[k], 3, &mut nvf);
            gather(&ut, &self.union_of[k], 1, &mut ntf);
            self.maps[k].interpolate(&nvf, 3, &mut s.v1);
            self.maps[k].interpolate(&ntf, 1, &mut s.t1);
            c.set_state(&s.v1, &s.t1);
            finals.push((nvf, ntf));
        }
        let c5 = Instant::now();
        if let Some(recs) = self.records.as_mut() {
            for (k, ((g, heat, j), (nvf, ntf))) in sums.into_iter().zip(finals).enumerate() {
                let s = &self.scratch[k];
                recs[k].windows.push(WindowData {
                    index: self.windows,
                    dt: w,
                    substeps: substeps[k],
                    node_v_start: s.nv0.clone(),
                    node_v_end: s.nv1.clone(),
                    node_v_final: nvf,
                    node_t_start: s.nt0.clone(),
                    node_t_end: s.nt1.clone(),
                    node_t_final: ntf,
                    surface_start: s.sx0.clone(),
                    surface_end: s.sx1.clone(),
                    positions: self.children[k]
                        .handshake_positions()
                        .iter()
                        .flat_map(|p| p.iter().copied())
                        .collect(),
                    velocity: s.v1.clone(),
                    temperature: s.t1.clone(),
                    force_mean: g.iter().map(|gi| gi / w).collect(),
                    heat,
                    surface_impulse: j,
                });
            }
        }
        let c6 = Instant::now();
        let sec = |a: Instant, b: Instant| (b - a).as_secs_f64();
        self.timing.mapping += sec(clock, c1) + sec(c2, c3) + sec(c4, c5);
        self.timing.parent += sec(c1, c2);
        self.timing.child += sec(c3, c4);
        self.timing.recording += sec(c5, c6);
        self.windows += 1;
        Ok(())
    }
}

/// Outcome of rerunning one window alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowReplay {
    pub substeps: u32,
    /// The child's outputs equal the record bit for bit.
    pub identical: bool,
    /// max |F − F_rec| and max |F_rec| over the window's points.
    pub force_diff: f64,
    pub force_max: f64,
}

/// Rerun `child` through one recorded window. `map` interpolates the
/// recorded node values onto the child's points (the coupled run's map at
/// the recorded resolution; a refined child's own map otherwise).
pub fn replay_window<C: Child>(
    child: &mut C,
    map: &HandshakeMap,
    subcycles: u32,
    w: &WindowData,
) -> Result<WindowReplay, CouplingError> {
    let (mut v0, mut v1, mut t0, mut t1) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    map.interpolate(&w.node_v_start, 3, &mut v0);
    map.interpolate(&w.node_v_end, 3, &mut v1);
    map.interpolate(&w.node_t_start, 1, &mut t0);
    map.interpolate(&w.node_t_end, 1, &mut t1);
    let (mut vt, mut tt, mut xs) = (Vec::new(), Vec::new(), Vec::new());
    let n = drive_window(
        child,
        w.dt,
        subcycles,
        (&v0, &v1),
        (&t0, &t1),
        (&w.surface_start, &w.surface_end),
        &mut vt,
        &mut tt,
        &mut xs,
    )?;
    let (g, heat) = child.take_window_sums();
    let j = child.take_surface_impulse();
    map.interpolate(&w.node_v_final, 3, &mut v1);
    map.interpolate(&w.node_t_final, 1, &mut t1);
    child.set_state(&v1, &t1);
    let force: Vec<f64> = g.iter().map(|gi| gi / w.dt).collect();
    let bits = |a: &[f64], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    };
    let pos: Vec<f64> = child
        .handshake_positions()
        .iter()
        .flat_map(|p| p.iter().copied())
        .collect();
    let identical = n == w.substeps
        && bits(&force, &w.force_mean)
        && bits(&heat, &w.heat)
        && bits(&j, &w.surface_impulse)
        && bits(&pos, &w.positions);
    let (mut fd, mut fm) = (0.0f64, 0.0f64);
    for (a, b) in force.iter().zip(&w.force_mean) {
        fd = fd.max((a - b).abs());
        fm = fm.max(b.abs());
    }
    Ok(WindowReplay {
        substeps: n,
        identical,
        force_diff: fd,
        force_max: fm,
    })
}
