//! Time integration: kick–drift–kick leapfrog (velocity Verlet).
//!
//! 1. v½ = vⁿ + dt/2 aⁿ;  xⁿ⁺¹ = xⁿ + dt (v½ + XSPH)
//! 2. neighbour lists (rebuilt only when needed)
//! 3. pass A: L, ρⁿ⁺¹, constitutive update at the mid-step rate of deformation
//! 4. pass B: aⁿ⁺¹ from σⁿ⁺¹ (viscosity with v½), contacts, walls
//! 5. vⁿ⁺¹ = v½ + dt/2 aⁿ⁺¹; viscous heat into e_int
//!
//! Everything is written to trial buffers and committed only when all of it
//! is finite, so an error leaves the last good state. The work of contact,
//! wall and artificial-stress forces is booked with the same half-step
//! velocities the kicks use (aⁿ·v½ over each half-step), so the energy
//! account closes to the accuracy of the internal-energy update.

use crate::forces::Bad;
use crate::model::{SphModel, StepError};
use rayon::prelude::*;

/// Fixed chunk for deterministic parallel sums.
const SUM_CHUNK: usize = 1024;

#[inline]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Σ f(i) over 0..n, summed in fixed chunks combined in order (thread-count independent).
fn det_sum3<F>(n: usize, f: F) -> [f64; 3]
where
    F: Fn(usize) -> [f64; 3] + Sync,
{
    let parts: Vec<[f64; 3]> = (0..n.div_ceil(SUM_CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut s = [0.0; 3];
            for i in c * SUM_CHUNK..((c + 1) * SUM_CHUNK).min(n) {
                let v = f(i);
                s[0] += v[0];
                s[1] += v[1];
                s[2] += v[2];
            }
            s
        })
        .collect();
    let mut s = [0.0; 3];
    for p in parts {
        s[0] += p[0];
        s[1] += p[1];
        s[2] += p[2];
    }
    s
}

impl SphModel {
    /// Per-particle reach max(2h, 2a) (2h with 2 % margin when h varies) and its maximum.
    fn update_reach(&mut self) -> f64 {
        let margin = if self.params.variable_h { 1.02 } else { 1.0 };
        let mut rmax = 0.0_f64;
        for i in 0..self.len() {
            let r = (2.0 * margin * self.h[i]).max(2.0 * self.radius[i]);
            self.reach[i] = r;
            rmax = rmax.max(r);
        }
        rmax
    }

    fn ensure_neighbours(&mut self, trial: bool) {
        let cutoff = self.update_reach();
        let x = if trial { &self.x_new } else { &self.x };
        if self.nl.needs_rebuild(x, cutoff, Some(&self.reach)) {
            let mean = self.reach.iter().sum::<f64>() / self.len().max(1) as f64;
            let skin = self.params.skin_fraction * mean;
            self.nl
                .build_with_reach(x, Some(&self.reach), cutoff, skin, self.params.dim);
        }
    }

    /// Recompute accelerations and dt from the committed state (used at t = 0
    /// and after external changes). At t = 0 the initial energy is reset.
    pub fn refresh_forces(&mut self) {
        self.x_new.clone_from(&self.x);
        self.v_new.clone_from(&self.v);
        self.rho_new.clone_from(&self.rho);
        self.h_new.clone_from(&self.h);
        self.ensure_neighbours(false);
        self.derive(false);
        let (dt, at) = self.accelerations();
        std::mem::swap(&mut self.a, &mut self.a_new);
        self.dt_next = dt;
        self.dt_at = at;
        if self.steps == 0 {
            self.dt0 = self.dt_next;
            self.e_initial = {
                let e = self.energy();
                e.kinetic + e.internal
            };
        }
    }

    /// Advance one step. On error the state is left at the last good step.
    pub fn step(&mut self) -> Result<(), StepError> {
        let dt = self.dt_next;
        let n = self.len();
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::DtCollapse {
                particle: self.id[self.argmin_dt()] as usize,
                time: self.time,
                dt,
                dt0: self.dt0,
            });
        }
        // 1. Kick and drift into the trial buffers.
        {
            let (x, v, a, xs) = (&self.x, &self.v, &self.a, &self.xsph);
            (&mut self.x_new, &mut self.v_new)
                .into_par_iter()
                .enumerate()
                .for_each(|(i, (xn, vn))| {
                    for k in 0..3 {
                        vn[k] = v[i][k] + 0.5 * dt * a[i][k];
                        xn[k] = x[i][k] + dt * (vn[k] + xs[i][k]);
                    }
                });
        }
        if let Some(i) = (0..n).find(|&i| !self.x_new[i].iter().all(|c| c.is_finite())) {
            return Err(self.fail(Bad {
                particle: i,
                cause: "position".into(),
            }));
        }
        // 2. Neighbours.
        let t0 = std::time::Instant::now();
        self.ensure_neighbours(true);
        let t1 = std::time::Instant::now();
        // 3. Pass A.
        if let Some(bad) = self.rates_and_update(dt) {
            return Err(self.fail(bad));
        }
        let t2 = std::time::Instant::now();
        // 4. Pass B on the trial state.
        self.derive(true);
        let t3 = std::time::Instant::now();
        let (dt_next, dt_at) = self.accelerations();
        let t4 = std::time::Instant::now();
        if self.profile {
            let us = |a: std::time::Instant, b: std::time::Instant| {
                (b - a).as_secs_f64() * 1e9 / n as f64
            };
            eprintln!(
                "ns/particle: neighbours {:.0}, pass A {:.0}, derive {:.0}, pass B {:.0}",
                us(t0, t1),
                us(t1, t2),
                us(t2, t3),
                us(t3, t4)
            );
        }
        // 5. Final kick (into v_new) after booking the first-half work.
        let art_prev = self.work_half(dt, true);
        {
            let a_new = &self.a_new;
            self.v_new.par_iter_mut().enumerate().for_each(|(i, vn)| {
                for k in 0..3 {
                    vn[k] += 0.5 * dt * a_new[i][k];
                }
            });
        }
        // Viscous heat, per initial volume.
        let mut q_total = 0.0;
        for i in 0..n {
            q_total += self.mass[i] * self.heat[i];
        }
        {
            let (heat, mats, mat) = (&self.heat, &self.materials, &self.mat);
            self.state_new
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, st)| {
                    st.e_int += dt * heat[i] * mats[mat[i] as usize].density;
                });
        }
        let bad = (0..n).find_map(|i| {
            let ok = self.v_new[i].iter().all(|c| c.is_finite())
                && self.a_new[i].iter().all(|c| c.is_finite())
                && self.xsph[i].iter().all(|c| c.is_finite())
                && self.state_new[i].e_int.is_finite();
            (!ok).then(|| Bad {
                particle: i,
                cause: "velocity/acceleration".into(),
            })
        });
        if let Some(bad) = bad {
            return Err(self.fail(bad));
        }
        // Commit.
        std::mem::swap(&mut self.x, &mut self.x_new);
        std::mem::swap(&mut self.v, &mut self.v_new);
        std::mem::swap(&mut self.a, &mut self.a_new);
        std::mem::swap(&mut self.rho, &mut self.rho_new);
        std::mem::swap(&mut self.h, &mut self.h_new);
        std::mem::swap(&mut self.state, &mut self.state_new);
        self.time += dt;
        self.steps += 1;
        // Second-half work of aⁿ⁺¹ with next step's v½ = vⁿ⁺¹ + dt'/2 aⁿ⁺¹.
        self.dt_next = dt_next;
        self.dt_at = dt_at;
        let art_next = self.work_half(dt_next, false);
        self.e_artificial += art_prev[0] + art_next[0];
        self.e_contact += art_prev[1] + art_next[1];
        self.e_boundary += art_prev[2] + art_next[2];
        self.e_viscous += dt * q_total;
        if !(dt_next.is_finite() && dt_next >= self.params.dt_collapse_ratio * self.dt0) {
            return Err(StepError::DtCollapse {
                particle: self.id[self.argmin_dt()] as usize,
                time: self.time,
                dt: dt_next,
                dt0: self.dt0,
            });
        }
        Ok(())
    }

    /// Work absorbed over a half-step by the artificial, contact and wall
    /// accelerations (−dt/2 · m a·v½). `trial`: use v½ in v_new (before the
    /// final kick); else the committed vⁿ⁺¹ + dt/2 aⁿ⁺¹.
    fn work_half(&self, dt: f64, trial: bool) -> [f64; 3] {
        let half = 0.5 * dt;
        let (v, a) = if trial {
            (&self.v_new, None)
        } else {
            (&self.v, Some(&self.a))
        };
        let (m, aa, ac, aw) = (&self.mass, &self.a_art, &self.a_con, &self.a_wall);
        let s = det_sum3(self.len(), |i| {
            let vh = match a {
                None => v[i],
                Some(a) => [
                    v[i][0] + half * a[i][0],
                    v[i][1] + half * a[i][1],
                    v[i][2] + half * a[i][2],
                ],
            };
            [
                m[i] * dot(&aa[i], &vh),
                m[i] * dot(&ac[i], &vh),
                m[i] * dot(&aw[i], &vh),
            ]
        });
        [-half * s[0], -half * s[1], -half * s[2]]
    }

    fn argmin_dt(&self) -> usize {
        self.dt_at.min(self.len().saturating_sub(1))
    }

    /// Restore derived arrays of the committed state and build the error.
    fn fail(&mut self, bad: Bad) -> StepError {
        self.derive(false);
        StepError::NonFinite {
            particle: self.id[bad.particle] as usize,
            time: self.time,
            cause: bad.cause,
        }
    }

    /// Run until `t_end` (or an error).
    pub fn run_until(&mut self, t_end: f64) -> Result<(), StepError> {
        while self.time < t_end {
            self.step()?;
        }
        Ok(())
    }
}
