//! The nano SPH model as a coupling child. Uses only the public API of
//! `nano::SphModel` and its `coupling_*` hooks. The handshake points are
//! the particles whose initial position lies in the overlap; they are
//! slaved (velocity linear in time over each sub-step, positions by the
//! trapezoid rule, temperature imposed). The impulse the SPH delivers to
//! them is the trapezoid of m·a over each sub-step, which is exactly what
//! leapfrog gives the free particles, so momentum balances pair by pair.
//! Heat: a slaved particle's temperature is the FE's, imposed after every
//! sub-step; what the SPH physics raised it by in that sub-step (times
//! its heat capacity m c) is the heat it generated there. That heat is
//! handed to the parent (window sums, spread to the FE nodes by the
//! transpose map) and taken out of the particle's internal energy, so it
//! is counted once.
//!
//! With a [`SurfaceLink`] the particles also meet an FE surface of the
//! parent ([`crate::surface`]); the reaction impulse is integrated with
//! the same trapezoid the leapfrog gives the particles, so the parent gets
//! exactly the impulse they lost. The reaction of each force pass is
//! evaluated from the probes that pass saw: the new positions and the
//! half-step velocities, taken before the step as the kick makes them
//! (the damping depends on them). The energy the contact damping takes
//! out is the work its forces do as the leapfrog books the kicks: each
//! pass's force on the half-step velocities before and after it.

use nano::{ContactLaw, Probe, SphModel};

use crate::participant::{Blend, Child, CouplingError, Participant};
use crate::surface::{damping_power, FaceSurface};

/// An FE surface of the parent the child's particles meet.
#[derive(Debug)]
pub struct SurfaceLink {
    pub surface: FaceSurface,
    /// Contact radius per particle (store order) and (1 − ν²)/E of the
    /// child's material (one lattice body).
    pub radius: Vec<f64>,
    pub compliance: f64,
    /// Reaction at the last force evaluation (3 per surface node).
    r_prev: Vec<f64>,
    r_new: Vec<f64>,
    impulse: Vec<f64>,
    /// The particles' contact law.
    law: ContactLaw,
    /// Half-step velocities and probe masses of the coming force pass.
    v_half: Vec<[f64; 3]>,
    mass: Vec<f64>,
    probes: Vec<Probe>,
    /// Per particle, the damping of the last force pass (c·vn·n and the
    /// surface velocity, [`crate::surface::Touch`]) and of this one; the
    /// energy the damping has taken out so far, J.
    damp_prev: Vec<[f64; 6]>,
    damp_new: Vec<[f64; 6]>,
    dissipated: f64,
}

impl SurfaceLink {
    pub fn new(surface: FaceSurface, radius: Vec<f64>, compliance: f64) -> Self {
        SurfaceLink {
            surface,
            radius,
            compliance,
            r_prev: Vec::new(),
            r_new: Vec::new(),
            impulse: Vec::new(),
            law: ContactLaw::new(1.0, 0.0),
            v_half: Vec::new(),
            mass: Vec::new(),
            probes: Vec::new(),
            damp_prev: Vec::new(),
            damp_new: Vec::new(),
            dissipated: 0.0,
        }
    }

    /// Before a step: what its force pass will see of the particles.
    fn prepare(&mut self, model: &SphModel) {
        model.coupling_contact_probes(&mut self.v_half, &mut self.mass);
    }

    fn fill_probes(&mut self, x: &[[f64; 3]]) {
        self.probes.clear();
        for (i, p) in x.iter().enumerate() {
            self.probes.push(Probe {
                x: *p,
                v: self.v_half[i],
                radius: self.radius[i],
                mass: self.mass[i],
                compliance: self.compliance,
            });
        }
    }

    /// The reaction of the force pass at positions `x` (after
    /// [`prepare`](Self::prepare)) into `r_new`, its damping into
    /// `damp_new`.
    fn evaluate(&mut self, x: &[[f64; 3]]) {
        self.fill_probes(x);
        let g = self.surface.geometry.read().expect("surface lock");
        g.reaction(&self.probes, &self.law, &mut self.r_new, &mut self.damp_new);
    }

    /// The probes of the particles as they are now (positions, and the
    /// half-step velocities of the coming step).
    fn probes_now(&self, model: &SphModel) -> Vec<Probe> {
        let (mut v, mut m) = (Vec::new(), Vec::new());
        model.coupling_contact_probes(&mut v, &mut m);
        model
            .coupling_positions()
            .iter()
            .enumerate()
            .map(|(i, x)| Probe {
                x: *x,
                v: v[i],
                radius: self.radius[i],
                mass: m[i],
                compliance: self.compliance,
            })
            .collect()
    }

    /// Energy stored in the surface penalty now, J.
    pub fn potential(&self, model: &SphModel) -> f64 {
        let g = self.surface.geometry.read().expect("surface lock");
        g.potential(&self.probes_now(model), &self.law)
    }

    /// Σ (barycentric weight × tangent stiffness) of the contacts on each
    /// surface node now (local order), N/m.
    pub fn node_stiffness(&self, model: &SphModel) -> Vec<f64> {
        let g = self.surface.geometry.read().expect("surface lock");
        let mut k = vec![0.0; g.nodes.len()];
        for p in &self.probes_now(model) {
            if p.x[2] - p.radius > g.zmax() {
                continue;
            }
            if let Some(t) = g.touch(p, &self.law) {
                for (j, &n) in g.tris[t.tri as usize].iter().enumerate() {
                    k[n as usize] += t.weights[j] * t.stiffness;
                }
            }
        }
        k
    }

    /// Per particle, the power the damping of the last force pass takes
    /// out at that pass's velocities, W (a diagnostic of where the
    /// dissipation goes).
    pub fn damping_power_by_particle(&self) -> Vec<f64> {
        self.damp_prev
            .iter()
            .zip(&self.probes)
            .map(|(d, p)| damping_power(std::slice::from_ref(d), std::slice::from_ref(p)))
            .collect()
    }

    /// Energy the contact damping has taken out so far, J.
    pub fn dissipated(&self) -> f64 {
        self.dissipated
    }

    pub fn nodes(&self) -> Vec<u32> {
        self.surface
            .geometry
            .read()
            .expect("surface lock")
            .nodes
            .clone()
    }
}

pub struct SphChild {
    pub model: SphModel,
    x_ref: Vec<[f64; 3]>,
    slaves: Vec<u32>,
    cur_v: Vec<f64>,
    target_v: Vec<f64>,
    target_t: Vec<f64>,
    /// Temperature imposed on the slaves at the start of the sub-step, and
    /// their heat capacity m c, J/K.
    cur_t: Vec<f64>,
    cap: Vec<f64>,
    impulse: Vec<f64>,
    heat: Vec<f64>,
    mid: Vec<f64>,
    dq: Vec<f64>,
    pub surface: Option<SurfaceLink>,
}

impl SphChild {
    pub fn new(model: SphModel) -> Self {
        SphChild {
            surface: None,
            x_ref: model.coupling_positions().to_vec(),
            model,
            slaves: Vec::new(),
            cur_v: Vec::new(),
            target_v: Vec::new(),
            target_t: Vec::new(),
            cur_t: Vec::new(),
            cap: Vec::new(),
            impulse: Vec::new(),
            heat: Vec::new(),
            mid: Vec::new(),
            dq: Vec::new(),
        }
    }

    pub fn slaves(&self) -> &[u32] {
        &self.slaves
    }

    /// Slave the particles `idx` (store order) instead of a planar blend.
    pub fn set_slaves(&mut self, idx: Vec<u32>) {
        let n = idx.len();
        self.slaves = idx;
        self.cur_v = vec![0.0; 3 * n];
        self.target_v = vec![0.0; 3 * n];
        self.target_t = vec![0.0; n];
        self.cur_t = self.model.coupling_temperatures(&self.slaves);
        self.cap = self.model.coupling_inertia(&self.slaves).1;
        self.impulse = vec![0.0; 3 * n];
        self.heat = vec![0.0; n];
    }

    /// Let the particles meet `link`'s surface from now on.
    pub fn attach_surface(&mut self, mut link: SurfaceLink) {
        let reach = link.radius.iter().copied().fold(0.0, f64::max);
        link.surface
            .geometry
            .write()
            .expect("surface lock")
            .set_index_reach(reach);
        self.model.add_surface(Box::new(link.surface.clone()));
        link.law = self.model.coupling_contact_law();
        // The model's first force pass saw its initial velocities; the
        // probes here carry v + dt/2 a (equal but where a surface damps a
        // particle already touching at the start).
        link.prepare(&self.model);
        link.evaluate(self.model.coupling_positions());
        std::mem::swap(&mut link.r_prev, &mut link.r_new);
        std::mem::swap(&mut link.damp_prev, &mut link.damp_new);
        link.impulse = vec![0.0; link.r_prev.len()];
        self.surface = Some(link);
    }
}

impl Participant for SphChild {
    fn time(&self) -> f64 {
        self.model.time()
    }
    fn stable_dt(&self) -> f64 {
        self.model.stable_dt()
    }
    fn advance(&mut self, dt: f64) -> Result<(), CouplingError> {
        let f_old = self.model.coupling_forces(&self.slaves);
        self.mid.clear();
        self.mid.extend(
            self.cur_v
                .iter()
                .zip(&self.target_v)
                .map(|(a, b)| 0.5 * (a + b)),
        );
        self.model.coupling_clip_dt(dt);
        self.model.coupling_pre_slave(&self.slaves, &self.mid, dt);
        if let Some(s) = self.surface.as_mut() {
            s.prepare(&self.model);
        }
        let t0 = self.model.time();
        self.model.step().map_err(|e| CouplingError::Step {
            who: "SPH child".into(),
            time: t0,
            cause: e.to_string(),
        })?;
        // Heat the SPH generated at the slaves in this sub-step, handed on.
        let t_sph = self.model.coupling_temperatures(&self.slaves);
        self.dq.clear();
        for (k, t) in t_sph.iter().enumerate() {
            let q = self.cap[k] * (t - self.cur_t[k]);
            self.heat[k] += q;
            self.dq.push(-q);
        }
        self.model.coupling_add_energy(&self.slaves, &self.dq);
        self.model
            .coupling_set_state(&self.slaves, &self.target_v, &self.target_t);
        self.cur_v.copy_from_slice(&self.target_v);
        self.cur_t.copy_from_slice(&self.target_t);
        let f_new = self.model.coupling_forces(&self.slaves);
        for k in 0..f_new.len() {
            self.impulse[k] += 0.5 * dt * (f_old[k] + f_new[k]);
        }
        if let Some(s) = self.surface.as_mut() {
            // The energy the damping takes out as the leapfrog books the
            // work of the particles' kicks: the last pass's force on the
            // half-step velocities of this step (its second half-kick),
            // then this pass's force on the same velocities (its first).
            // A trapezoid of c·vn² would book dissipation for a contact
            // whose velocity flips sign step to step, where the force
            // does no such work.
            s.evaluate(self.model.coupling_positions());
            let (lagged, now) = (
                damping_power(&s.damp_prev, &s.probes),
                damping_power(&s.damp_new, &s.probes),
            );
            s.dissipated += 0.5 * dt * (lagged + now);
            for k in 0..s.impulse.len() {
                s.impulse[k] += 0.5 * dt * (s.r_prev[k] + s.r_new[k]);
            }
            std::mem::swap(&mut s.r_prev, &mut s.r_new);
            std::mem::swap(&mut s.damp_prev, &mut s.damp_new);
        }
        Ok(())
    }
}

impl Child for SphChild {
    fn set_blending(&mut self, blend: &Blend) {
        let tol = 1e-12;
        self.slaves = (0..self.x_ref.len() as u32)
            .filter(|&i| blend.in_overlap(&self.x_ref[i as usize], tol))
            .collect();
        let slaves = std::mem::take(&mut self.slaves);
        self.set_slaves(slaves);
    }
    fn handshake_points(&self) -> Vec<[f64; 3]> {
        self.slaves
            .iter()
            .map(|&i| self.x_ref[i as usize])
            .collect()
    }
    fn handshake_positions(&self) -> Vec<[f64; 3]> {
        let x = self.model.coupling_positions();
        self.slaves.iter().map(|&i| x[i as usize]).collect()
    }
    fn handshake_inertia(&self) -> (Vec<f64>, Vec<f64>) {
        self.model.coupling_inertia(&self.slaves)
    }
    fn handshake_forces(&self) -> Vec<f64> {
        self.model.coupling_forces(&self.slaves)
    }
    fn set_targets(&mut self, velocity: &[f64], temperature: &[f64]) {
        self.target_v.copy_from_slice(velocity);
        self.target_t.copy_from_slice(temperature);
    }
    fn take_window_sums(&mut self) -> (Vec<f64>, Vec<f64>) {
        let n = self.slaves.len();
        (
            std::mem::replace(&mut self.impulse, vec![0.0; 3 * n]),
            std::mem::replace(&mut self.heat, vec![0.0; n]),
        )
    }
    fn set_state(&mut self, velocity: &[f64], temperature: &[f64]) {
        self.model
            .coupling_set_state(&self.slaves, velocity, temperature);
        self.cur_v.copy_from_slice(velocity);
        self.cur_t.copy_from_slice(temperature);
    }
    fn surface_nodes(&self) -> Vec<u32> {
        self.surface.as_ref().map_or(Vec::new(), |s| s.nodes())
    }
    fn set_surface(&mut self, positions: &[f64], velocities: &[f64]) {
        if let Some(s) = &self.surface {
            s.surface.set_positions(positions);
            s.surface.set_velocities(velocities);
        }
    }
    fn surface_positions(&self) -> Vec<f64> {
        self.surface.as_ref().map_or(Vec::new(), |s| {
            let g = s.surface.geometry.read().expect("surface lock");
            g.positions().iter().flatten().copied().collect()
        })
    }
    fn surface_reaction(&self) -> Vec<f64> {
        self.surface
            .as_ref()
            .map_or(Vec::new(), |s| s.r_prev.clone())
    }
    fn take_surface_impulse(&mut self) -> Vec<f64> {
        self.surface.as_mut().map_or(Vec::new(), |s| {
            let n = s.impulse.len();
            std::mem::replace(&mut s.impulse, vec![0.0; n])
        })
    }
}

impl SphChild {
    /// The SPH model's checkpoint arrays (named `prefix` + the model's
    /// name), the slaves' current velocity, and the contact surface's node
    /// positions and last reaction, into `b`. Call at a window boundary
    /// (the window sums are then zero).
    pub fn save_state(&self, prefix: &str, b: &mut micro::StateBlob) {
        let s = self.model.save_state();
        for (n, v) in s.f64s {
            b.put_f64(&format!("{prefix}{n}"), v);
        }
        for (n, v) in s.u64s {
            b.put_u64(&format!("{prefix}{n}"), v);
        }
        b.put_f64(&format!("{prefix}coupling.cur_v"), self.cur_v.clone());
        if let Some(s) = &self.surface {
            let g = s.surface.geometry.read().expect("surface lock");
            let x: Vec<f64> = g.positions().iter().flatten().copied().collect();
            b.put_f64(&format!("{prefix}coupling.surface_x"), x);
            b.put_f64(&format!("{prefix}coupling.surface_r"), s.r_prev.clone());
            b.put_f64(
                &format!("{prefix}coupling.surface_loss"),
                vec![s.dissipated],
            );
            let d: Vec<f64> = s.damp_prev.iter().flatten().copied().collect();
            b.put_f64(&format!("{prefix}coupling.surface_damping"), d);
        }
    }

    /// Restore what [`save_state`](Self::save_state) wrote into a child
    /// built from the same case.
    pub fn restore_state(&mut self, prefix: &str, b: &micro::StateBlob) -> Result<(), String> {
        let cur_v = b
            .f64(&format!("{prefix}coupling.cur_v"), self.cur_v.len())?
            .to_vec();
        let surf = match &self.surface {
            Some(s) => {
                let n = s.r_prev.len();
                Some((
                    b.f64(&format!("{prefix}coupling.surface_x"), n)?.to_vec(),
                    b.f64(&format!("{prefix}coupling.surface_r"), n)?.to_vec(),
                    b.f64(&format!("{prefix}coupling.surface_loss"), 1)?
                        .to_vec(),
                    b.f64(
                        &format!("{prefix}coupling.surface_damping"),
                        6 * s.damp_prev.len(),
                    )?
                    .chunks_exact(6)
                    .map(|c| std::array::from_fn(|k| c[k]))
                    .collect::<Vec<[f64; 6]>>(),
                ))
            }
            None => None,
        };
        let mut st = nano::SphState::default();
        for (n, v) in &b.f64s {
            if let Some(k) = n.strip_prefix(prefix) {
                if !k.starts_with("coupling.") {
                    st.put_f64(k, v.clone());
                }
            }
        }
        for (n, v) in &b.u64s {
            if let Some(k) = n.strip_prefix(prefix) {
                st.put_u64(k, v.clone());
            }
        }
        if let (Some(s), Some((x, r, loss, damp))) = (self.surface.as_mut(), surf) {
            s.surface.set_positions(&x);
            s.r_prev = r;
            s.dissipated = loss[0];
            s.damp_prev = damp;
            s.impulse.iter_mut().for_each(|j| *j = 0.0);
        }
        self.model.restore_state(&st)?;
        self.cur_v = cur_v;
        // At a window boundary the slaves hold the imposed temperature.
        self.cur_t = self.model.coupling_temperatures(&self.slaves);
        self.impulse.iter_mut().for_each(|j| *j = 0.0);
        self.heat.iter_mut().for_each(|j| *j = 0.0);
        Ok(())
    }
}
