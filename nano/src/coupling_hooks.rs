//! Small, deterministic hooks for the micro → nano coupling (`coupling`
//! crate). They act between steps only; the step itself is untouched.

use super::SphModel;
use crate::contact as nano_law;

impl SphModel {
    /// Clip the next step to at most `dt` (the end of a coupling window).
    /// The last step booked the work of the next step's first half-kick
    /// (artificial, contact and wall terms) at the step it predicted; that
    /// booking is redone at the clipped step, or every clipped step would
    /// leave the account off by the difference (one-signed where a surface
    /// pushes: on the FE substrate of seed state 2, clipped every window,
    /// 3.6 % of the energy in 12 ns).
    ///
    /// Opt-in ([`coupling_rebook_on_clip`](Self::coupling_rebook_on_clip)):
    /// the rebooking reads the force-pass scratch accelerations, which a
    /// checkpoint does not hold, so a run restored from one rebooks its
    /// first clipped step with zeros and is no longer bitwise equal to the
    /// uninterrupted run.
    pub fn coupling_clip_dt(&mut self, dt: f64) {
        if dt < self.dt_next && !self.rebook_on_clip {
            self.dt_next = dt;
        } else if dt < self.dt_next {
            let old = self.work_half(self.dt_next, false);
            let new = self.work_half(dt, false);
            self.e_artificial += new[0] - old[0];
            self.e_contact += new[1] - old[1];
            self.e_boundary += new[2] - old[2];
            self.dt_next = dt;
        }
    }

    /// Before a step of length `dt`: give the slaved particles `idx` the
    /// velocity that makes the leapfrog half-kick land on `v_mid` (3 per
    /// particle), so they drift by dt·v_mid (trapezoid of a velocity linear
    /// in time).
    pub fn coupling_pre_slave(&mut self, idx: &[u32], v_mid: &[f64], dt: f64) {
        for (k, &i) in idx.iter().enumerate() {
            let i = i as usize;
            for c in 0..3 {
                self.v[i][c] = v_mid[3 * k + c] - 0.5 * dt * self.a[i][c];
            }
        }
    }

    /// Let [`coupling_clip_dt`](Self::coupling_clip_dt) rebook the work of
    /// the clipped half-kick (seed state 2 on the FE substrate).
    pub fn coupling_rebook_on_clip(&mut self, on: bool) {
        self.rebook_on_clip = on;
    }

    /// Set velocity (3 per particle) and temperature of particles `idx`.
    pub fn coupling_set_state(&mut self, idx: &[u32], v: &[f64], temp: &[f64]) {
        for (k, &i) in idx.iter().enumerate() {
            let i = i as usize;
            self.v[i] = [v[3 * k], v[3 * k + 1], v[3 * k + 2]];
            self.state[i].temp = temp[k];
        }
    }

    /// Force m·a (3 per particle) the SPH exerts on particles `idx` now.
    pub fn coupling_forces(&self, idx: &[u32]) -> Vec<f64> {
        let mut f = Vec::with_capacity(3 * idx.len());
        for &i in idx {
            let i = i as usize;
            for c in 0..3 {
                f.push(self.mass[i] * self.a[i][c]);
            }
        }
        f
    }

    /// Mass and heat capacity (J/K) of particles `idx`.
    pub fn coupling_inertia(&self, idx: &[u32]) -> (Vec<f64>, Vec<f64>) {
        let m: Vec<f64> = idx.iter().map(|&i| self.mass[i as usize]).collect();
        let c = idx
            .iter()
            .map(|&i| {
                let i = i as usize;
                self.mass[i] * self.materials[self.mat[i] as usize].specific_heat
            })
            .collect();
        (m, c)
    }

    pub fn coupling_positions(&self) -> &[[f64; 3]] {
        &self.x
    }

    /// What a contact surface sees of each particle in the next step's
    /// force pass, before that step is taken (after
    /// [`coupling_clip_dt`](Self::coupling_clip_dt) and
    /// [`coupling_pre_slave`](Self::coupling_pre_slave)): the half-step
    /// velocity v + dt/2 a, computed as the kick computes it (so bitwise
    /// the probe's), and the probe's mass (m, times the thickness in 1D
    /// and 2D). Eroded particles get mass 0: they touch nothing.
    pub fn coupling_contact_probes(&self, v_half: &mut Vec<[f64; 3]>, mass: &mut Vec<f64>) {
        let dt = self.dt_next;
        v_half.clear();
        v_half.extend(self.v.iter().zip(&self.a).map(|(v, a)| {
            let mut vh = [0.0; 3];
            for k in 0..3 {
                vh[k] = v[k] + 0.5 * dt * a[k];
            }
            vh
        }));
        mass.clear();
        mass.extend((0..self.len()).map(|i| {
            if self.active[i] {
                self.mass[i] * crate::pairs::thickness(self.dx0[i], self.params.dim)
            } else {
                0.0
            }
        }));
    }

    /// The particles' contact law (restitution and cohesion).
    pub fn coupling_contact_law(&self) -> nano_law::ContactLaw {
        self.law
    }
}

impl SphModel {
    /// Temperatures of particles `idx`, K.
    pub fn coupling_temperatures(&self, idx: &[u32]) -> Vec<f64> {
        idx.iter().map(|&i| self.state[i as usize].temp).collect()
    }

    /// Add energy `de` (J per particle, any sign) to the internal energy
    /// of particles `idx`: heat handed to (or taken from) another model.
    /// The sound speed is re-derived, as a restore would.
    pub fn coupling_add_energy(&mut self, idx: &[u32], de: &[f64]) {
        for (k, &i) in idx.iter().enumerate() {
            let i = i as usize;
            let m = &self.materials[self.mat[i] as usize];
            self.state[i].e_int += de[k] * m.density / self.mass[i];
            self.c[i] = crate::forces::sound_speed(m, &self.state[i], self.rho[i]);
        }
    }
}
