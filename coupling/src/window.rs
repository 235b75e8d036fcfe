//! The coupling window: one parent macro step with the child sub-cycling
//! inside it.
//!
//! Constraint: the child's handshake points are *slaved* to the parent —
//! their velocity and temperature are the FE interpolation. This is the
//! Lagrange-multiplier constraint solved exactly: with lumped masses the
//! multiplier of each point is its reaction impulse, which the child
//! returns. A penalty would add a stiffness that shrinks the stable dt and
//! leaves a constraint residual proportional to the load, which would show
//! up as a spurious force in the patch tests.
//!
//! One window [t0, t1], W = t1 − t0:
//! 1. predict: the child's forces on its handshake points now, F⁰, go to the
//!    parent (conservative map) as a load held over the window; the slaved
//!    mass and heat capacity were added to the parent nodes once;
//! 2. the parent advances over the window (its own steps, last one clipped);
//! 3. the child sub-cycles with its own stable dt, the last sub-step
//!    clipped to t1; the targets are the parent values at t0 and t1
//!    interpolated linearly in time;
//! 4. correct: the child returns the impulse G its physics delivered to the
//!    points (window average F̄ = G/W) and its heat; the parent receives the
//!    difference W(F̄ − F⁰) as an impulse at t1 (so the impulse it felt is
//!    exactly W F̄) and the heat;
//! 5. the points take the corrected parent values at t1.
//!
//! Momentum: the parent plus its slaved points gain exactly what the free
//! child particles lose (Σ N = 1), so the total is conserved to round-off.

use std::time::Instant;

use crate::map::HandshakeMap;
use crate::participant::{Blend, Child, CouplingError, Parent};
use crate::record::{Recording, WindowRecord};

/// Wall-clock split of a coupled run, s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timing {
    pub parent: f64,
    pub child: f64,
    /// Interpolation, spreading, sampling, bookkeeping.
    pub mapping: f64,
    pub recording: f64,
}

impl Timing {
    /// (mapping + recording) / total.
    pub fn overhead_fraction(&self) -> f64 {
        let total = self.parent + self.child + self.mapping + self.recording;
        (self.mapping + self.recording) / total.max(1e-300)
    }
}

/// The next sub-step of a window with `rem` left, from the participant's
/// stable step `dt_s` (checked here; `who` and `time` name a bad one). The
/// last sub-step is clipped to the window end, and the last two are split
/// evenly rather than leave a sliver. Returns (dt, last).
pub fn clipped_substep(
    dt_s: f64,
    rem: f64,
    who: &str,
    time: f64,
) -> Result<(f64, bool), CouplingError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(CouplingError::Step {
            who: who.into(),
            time,
            cause: format!("stable dt {dt_s:e}"),
        });
    }
    let last = dt_s >= rem;
    let dt = if last {
        rem
    } else if rem < 2.0 * dt_s {
        0.5 * rem
    } else {
        dt_s
    };
    Ok((dt, last))
}

/// Advance `p` by exactly `w` in steps of its stable dt, the last clipped.
/// Returns the number of steps.
pub fn advance_clipped(
    p: &mut dyn crate::participant::Participant,
    w: f64,
    mut before_step: impl FnMut(&mut dyn crate::participant::Participant, f64, f64),
) -> Result<u32, CouplingError> {
    let mut elapsed = 0.0;
    let mut n = 0;
    loop {
        let rem = w - elapsed;
        if rem <= 0.0 {
            break;
        }
        let (dt, last) = clipped_substep(p.stable_dt(), rem, "sub-cycle", p.time())?;
        let end = if last { w } else { elapsed + dt };
        before_step(p, dt, end / w);
        p.advance(dt)?;
        n += 1;
        elapsed = end;
        if last {
            break;
        }
    }
    Ok(n)
}

/// Run the child through one window: targets linear in time from
/// (v0, T0) at the window start to (v1, T1) at its end.
#[allow(clippy::too_many_arguments)]
pub fn drive_child_window<C: Child>(
    child: &mut C,
    w: f64,
    v0: &[f64],
    v1: &[f64],
    temp0: &[f64],
    temp1: &[f64],
    vt: &mut Vec<f64>,
    tt: &mut Vec<f64>,
) -> Result<u32, CouplingError> {
    let mut n = 0;
    let mut elapsed = 0.0;
    loop {
        let rem = w - elapsed;
        if rem <= 0.0 {
            break;
        }
        let (dt, last) = clipped_substep(child.stable_dt(), rem, "child", child.time())?;
        let end = if last { w } else { elapsed + dt };
        let s = end / w;
        vt.clear();
        vt.extend(v0.iter().zip(v1).map(|(a, b)| a + s * (b - a)));
        tt.clear();
        tt.extend(temp0.iter().zip(temp1).map(|(a, b)| a + s * (b - a)));
        child.set_targets(vt, tt);
        child.advance(dt)?;
        n += 1;
        elapsed = end;
        if last {
            break;
        }
    }
    Ok(n)
}

/// A parent with one child sub-domain (more children: one `Coupler` each
/// sharing the parent is future work; the algorithm is per child).
pub struct Coupler<P: Parent, C: Child> {
    pub parent: P,
    pub child: C,
    pub map: HandshakeMap,
    pub window: f64,
    pub timing: Timing,
    pub recording: Option<Recording>,
    // Scratch, reused every window (no allocation in the loop).
    nv: Vec<f64>,
    nt: Vec<f64>,
    v0: Vec<f64>,
    v1: Vec<f64>,
    t0: Vec<f64>,
    t1: Vec<f64>,
    vt: Vec<f64>,
    tt: Vec<f64>,
    nodal: Vec<f64>,
    nodal_h: Vec<f64>,
    f0: Vec<f64>,
    windows: u64,
}

impl<P: Parent, C: Child> Coupler<P, C> {
    /// Blend both models, build the map, slave the points.
    pub fn new(
        mut parent: P,
        mut child: C,
        blend: Blend,
        window: f64,
        record: bool,
    ) -> Result<Self, CouplingError> {
        if !(window.is_finite() && window > 0.0) {
            return Err(CouplingError::Setup(format!("window {window:e} s")));
        }
        parent.set_blending(&blend);
        child.set_blending(&blend);
        let points = child.handshake_points();
        if points.is_empty() {
            return Err(CouplingError::Setup(
                "no handshake points in the overlap".into(),
            ));
        }
        let map = HandshakeMap::new(&parent.stencils(&points), &points)?;
        let (m, cap) = child.handshake_inertia();
        let mut nm = Vec::new();
        let mut nc = Vec::new();
        map.spread(&m, 1, &mut nm);
        map.spread(&cap, 1, &mut nc);
        parent.add_slave_inertia(&map.nodes, &nm, &nc);
        let mut c = Coupler {
            parent,
            child,
            map,
            window,
            timing: Timing::default(),
            recording: None,
            nv: Vec::new(),
            nt: Vec::new(),
            v0: Vec::new(),
            v1: Vec::new(),
            t0: Vec::new(),
            t1: Vec::new(),
            vt: Vec::new(),
            tt: Vec::new(),
            nodal: Vec::new(),
            nodal_h: Vec::new(),
            f0: Vec::new(),
            windows: 0,
        };
        // Start consistent: the points take the parent's values.
        c.sample_parent_at_points(true);
        c.child.set_state(&c.v0, &c.t0);
        if record {
            c.recording = Some(Recording {
                window,
                points: points.clone(),
                initial_velocity: c.v0.clone(),
                initial_temperature: c.t0.clone(),
                windows: Vec::new(),
            });
        }
        Ok(c)
    }

    /// Parent values interpolated at the points, into v0/t0 (`start`) or v1/t1.
    fn sample_parent_at_points(&mut self, start: bool) {
        let (v, t) = self.parent.sample(&self.map.nodes);
        self.nv = v;
        self.nt = t;
        let (ov, ot) = if start {
            (&mut self.v0, &mut self.t0)
        } else {
            (&mut self.v1, &mut self.t1)
        };
        self.map.interpolate(&self.nv, 3, ov);
        self.map.interpolate(&self.nt, 1, ot);
    }

    pub fn windows(&self) -> u64 {
        self.windows
    }

    /// One coupling window.
    pub fn step(&mut self) -> Result<(), CouplingError> {
        let w = self.window;
        // The child's stiffness reaches the parent as a load held over the
        // window (explicit), so the window must not exceed the parent's
        // own stable step.
        let dt_p = self.parent.stable_dt();
        if w > dt_p * (1.0 + 1e-12) {
            return Err(CouplingError::Setup(format!(
                "window {w:.3e} s exceeds the parent's stable dt {dt_p:.3e} s at t = {:.6e} s",
                self.parent.time()
            )));
        }
        let clock = Instant::now();
        // 1. Predict and read the start values.
        self.f0 = self.child.handshake_forces();
        self.map.spread(&self.f0, 3, &mut self.nodal);
        self.parent.set_window_load(&self.map.nodes, &self.nodal);
        self.sample_parent_at_points(true);
        let c1 = Instant::now();
        // 2. Parent.
        advance_clipped(&mut self.parent, w, |_, _, _| {})?;
        let c2 = Instant::now();
        self.sample_parent_at_points(false);
        let c3 = Instant::now();
        // 3. Child sub-cycles.
        let substeps = drive_child_window(
            &mut self.child,
            w,
            &self.v0,
            &self.v1,
            &self.t0,
            &self.t1,
            &mut self.vt,
            &mut self.tt,
        )?;
        let c4 = Instant::now();
        let trial_end = self
            .recording
            .as_ref()
            .map(|_| (self.v1.clone(), self.t1.clone()));
        // 4. Correct with the window-average force.
        let (g, heat) = self.child.take_window_sums();
        let force_mean: Vec<f64> = g.iter().map(|gi| gi / w).collect();
        let corr: Vec<f64> = g.iter().zip(&self.f0).map(|(gi, fi)| gi - w * fi).collect();
        self.map.spread(&corr, 3, &mut self.nodal);
        self.map.spread(&heat, 1, &mut self.nodal_h);
        self.parent
            .apply_correction(&self.map.nodes, &self.nodal, &self.nodal_h);
        // 5. Points follow the corrected parent.
        self.sample_parent_at_points(false);
        self.child.set_state(&self.v1, &self.t1);
        let c5 = Instant::now();
        if let (Some(rec), Some((v_end, temp_end))) = (self.recording.as_mut(), trial_end) {
            rec.windows.push(WindowRecord {
                index: self.windows,
                substeps,
                v_start: self.v0.clone(),
                v_end,
                temp_start: self.t0.clone(),
                temp_end,
                v_final: self.v1.clone(),
                temp_final: self.t1.clone(),
                force_mean,
                heat,
                positions: self
                    .child
                    .handshake_positions()
                    .iter()
                    .flat_map(|p| p.iter().copied())
                    .collect(),
            });
        }
        let c6 = Instant::now();
        let s = |a: Instant, b: Instant| (b - a).as_secs_f64();
        self.timing.mapping += s(clock, c1) + s(c2, c3) + s(c4, c5);
        self.timing.parent += s(c1, c2);
        self.timing.child += s(c3, c4);
        self.timing.recording += s(c5, c6);
        self.windows += 1;
        Ok(())
    }

    /// Windows until the parent time reaches `t_end`.
    pub fn run_until(&mut self, t_end: f64) -> Result<(), CouplingError> {
        while self.parent.time() < t_end - 1e-9 * self.window {
            self.step()?;
        }
        Ok(())
    }
}
