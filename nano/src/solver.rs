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

/// Erosions allowed within one step before the failure is reported anyway.
const MAX_ERODE_PER_STEP: usize = 64;

#[inline]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Σ f(i) over 0..n, summed in fixed chunks combined in order (thread-count
/// independent). The fold/reduce keeps each chunk's partial sum in a small
/// ordered list, so no per-step allocation of n entries is needed.
fn det_sum<const N: usize, F>(n: usize, f: F) -> [f64; N]
where
    F: Fn(usize) -> [f64; N] + Sync,
{
    let parts: Vec<[f64; N]> = (0..n.div_ceil(SUM_CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut s = [0.0; N];
            for i in c * SUM_CHUNK..((c + 1) * SUM_CHUNK).min(n) {
                let v = f(i);
                for k in 0..N {
                    s[k] += v[k];
                }
            }
            s
        })
        .collect();
    let mut s = [0.0; N];
    for p in parts {
        for k in 0..N {
            s[k] += p[k];
        }
    }
    s
}

impl SphModel {
    fn ensure_neighbours(&mut self, trial: bool) {
        // Per-particle reach max(2h, 2a) (2h with 2 % margin when h
        // varies), computed where it is used (no array of it).
        let margin = if self.params.variable_h { 1.02 } else { 1.0 };
        let (h, radius) = (&self.h, &self.radius);
        let reach = move |i: usize| (2.0 * margin * h[i]).max(2.0 * radius[i]);
        let n = self.len();
        // A max is exact, so the parallel reduction is deterministic.
        let cutoff = (0..n).into_par_iter().map(reach).reduce(|| 0.0, f64::max);
        let x = if trial { &self.x_new } else { &self.x };
        if self.nl.needs_rebuild_by(x, cutoff, Some(&reach)) {
            let mean = (0..n).map(reach).sum::<f64>() / n.max(1) as f64;
            let skin = self.params.skin_fraction * mean;
            // The trial accelerations are not read before pass B writes
            // them: their storage holds the build's positions in bucket
            // order (the build allocates nothing of the particle count but
            // its sort).
            self.nl.build_active_by(
                x,
                Some(&reach),
                Some(&self.active),
                cutoff,
                skin,
                self.params.dim,
                Some(self.a_new.as_flattened_mut()),
            );
            crate::pairs::mark_uniform(
                &mut self.uniform,
                &self.nl,
                &self.primary,
                &self.h,
                self.params.variable_h,
            );
        }
    }

    /// Recompute accelerations and dt from the committed state (used at t = 0
    /// and after external changes). At t = 0 the initial energy is reset.
    pub fn refresh_forces(&mut self) {
        self.x_new.clone_from(&self.x);
        self.v_new.clone_from(&self.v);
        self.rho_new.clone_from(&self.rho);
        if self.params.variable_h {
            self.h_new.clone_from(&self.h);
        }
        self.ensure_neighbours(false);
        self.derive(false);
        let (dt, at, pairs) = self.accelerations();
        self.pairs = pairs;
        std::mem::swap(&mut self.a, &mut self.a_new);
        self.dt_next = dt;
        self.dt_at = at;
        if self.steps == 0 {
            self.dt0 = self.dt_next;
            self.e_initial = {
                let e = self.energy();
                e.kinetic + e.internal + e.eroded
            };
        }
    }

    /// Rebuild the derived state of the committed state (after a restore):
    /// neighbour lists and cell grid from scratch, then c, σ/ρ², R.
    pub(crate) fn rebuild_derived(&mut self) {
        self.nl.invalidate();
        self.ensure_neighbours(false);
        self.derive(false);
    }

    /// Erode particle `i` (store index): it leaves every interaction and
    /// stays at rest where it is; its finite kinetic and internal energy is
    /// booked as eroded. Accelerations and dt are recomputed without it.
    fn erode(&mut self, i: usize) {
        let v = self.v[i];
        let ke = 0.5 * self.mass[i] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        let rho0 = self.materials[self.mat[i] as usize].density;
        let ie = self.state[i].e_int * self.mass[i] / rho0;
        let finite = |e: f64| if e.is_finite() { e } else { 0.0 };
        self.e_eroded += finite(ke) + finite(ie);
        self.active[i] = false;
        self.eroded_count += 1;
        self.v[i] = [0.0; 3];
        self.a[i] = [0.0; 3];
        if let Some(x) = self.xsph.get_mut(i) {
            *x = [0.0; 3];
        }
        self.nl.invalidate();
        self.refresh_forces();
    }

    /// Advance one step. On error the state is left at the last good step.
    /// With `Params::erode_on_failure` the offending particle is eroded
    /// instead and the step retried (at most `MAX_ERODE_PER_STEP` times).
    pub fn step(&mut self) -> Result<(), StepError> {
        let erode = self.params.erode_on_failure;
        let mut eroded_now = 0;
        loop {
            // dt collapse (checked before anything moves).
            let dt = self.dt_next;
            let collapsed = !(dt.is_finite() && dt > 0.0)
                || (self.steps > 0 && dt < self.params.dt_collapse_ratio * self.dt0);
            let res = if collapsed {
                let at = self.argmin_dt();
                Err((
                    StepError::DtCollapse {
                        particle: self.id[at] as usize,
                        time: self.time,
                        dt,
                        dt0: self.dt0,
                    },
                    at,
                ))
            } else {
                self.try_step()
            };
            match res {
                Ok(()) => return Ok(()),
                Err((e, at)) => {
                    if !erode || eroded_now >= MAX_ERODE_PER_STEP || self.live() <= 1 {
                        return Err(e);
                    }
                    self.erode(at);
                    eroded_now += 1;
                }
            }
        }
    }

    /// One step; on error the state is left at the last good step and the
    /// offending particle's store index is returned with the error.
    fn try_step(&mut self) -> Result<(), (StepError, usize)> {
        let dt = self.dt_next;
        let n = self.len();
        // 1. Kick and drift into the trial buffers.
        // The lowest index of a non-finite live position (a min is
        // deterministic), usize::MAX if none.
        let bad_x = {
            let (x, v, a, xs, active) = (&self.x, &self.v, &self.a, &self.xsph, &self.active);
            (&mut self.x_new, &mut self.v_new)
                .into_par_iter()
                .enumerate()
                .map(|(i, (xn, vn))| {
                    // No XSPH: a zero correction (v + 0 is v exactly).
                    let xsi = xs.get(i).copied().unwrap_or_default();
                    for k in 0..3 {
                        vn[k] = v[i][k] + 0.5 * dt * a[i][k];
                        xn[k] = x[i][k] + dt * (vn[k] + xsi[k]);
                    }
                    if active[i] && !xn.iter().all(|c| c.is_finite()) {
                        i
                    } else {
                        usize::MAX
                    }
                })
                .min()
                .unwrap_or(usize::MAX)
        };
        if bad_x < n {
            return Err(self.fail(Bad {
                particle: bad_x,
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
        let (dt_next, dt_at, pairs) = self.accelerations();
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
        // First-half work and the viscous heat Σ m q (one pass).
        let (art_prev, q_total) = {
            let w = self.work_half(dt, true);
            ([w[0], w[1], w[2]], w[3])
        };
        // Final kick, viscous heat into e_int, and the finiteness check in
        // one pass. The heat changes e_int, so the sound speed is re-derived:
        // the derived arrays then describe the state committed below
        // exactly, as a restore (which derives them afresh) will.
        let bad = {
            let (a_new, xsph, active) = (&self.a_new, &self.xsph, &self.active);
            let (heat, mats, mat, rho) = (&self.heat, &self.materials, &self.mat, &self.rho_new);
            (&mut self.v_new, &mut self.state_new, &mut self.c)
                .into_par_iter()
                .enumerate()
                .map(|(i, (vn, st, c))| {
                    for k in 0..3 {
                        vn[k] += 0.5 * dt * a_new[i][k];
                    }
                    let m = &mats[mat[i] as usize];
                    st.e_int += dt * heat[i] * m.density;
                    *c = crate::forces::sound_speed(m, st, rho[i]);
                    let ok = !active[i]
                        || vn.iter().all(|c| c.is_finite())
                            && a_new[i].iter().all(|c| c.is_finite())
                            && xsph.get(i).is_none_or(|x| x.iter().all(|c| c.is_finite()))
                            && st.e_int.is_finite();
                    if ok {
                        usize::MAX
                    } else {
                        i
                    }
                })
                .min()
                .unwrap_or(usize::MAX)
        };
        if bad < n {
            return Err(self.fail(Bad {
                particle: bad,
                cause: "velocity/acceleration".into(),
            }));
        }
        // Commit.
        std::mem::swap(&mut self.x, &mut self.x_new);
        std::mem::swap(&mut self.v, &mut self.v_new);
        std::mem::swap(&mut self.a, &mut self.a_new);
        std::mem::swap(&mut self.rho, &mut self.rho_new);
        if self.params.variable_h {
            std::mem::swap(&mut self.h, &mut self.h_new);
        }
        std::mem::swap(&mut self.state, &mut self.state_new);
        self.time += dt;
        self.steps += 1;
        // Second-half work of aⁿ⁺¹ with next step's v½ = vⁿ⁺¹ + dt'/2 aⁿ⁺¹.
        self.dt_next = dt_next;
        self.dt_at = dt_at;
        self.pairs = pairs;
        let art_next = self.work_half(dt_next, false);
        let art_next = [art_next[0], art_next[1], art_next[2]];
        self.e_artificial += art_prev[0] + art_next[0];
        self.e_contact += art_prev[1] + art_next[1];
        self.e_boundary += art_prev[2] + art_next[2];
        self.e_viscous += dt * q_total;
        // A collapsed dt_next is reported (or eroded) before the next step.
        Ok(())
    }

    /// Work absorbed over a half-step by the artificial, contact and wall
    /// accelerations (−dt/2 · m a·v½), and Σ m q of the viscous heat rate.
    /// `trial`: use v½ in v_new (before the final kick); else the committed
    /// vⁿ⁺¹ + dt/2 aⁿ⁺¹.
    pub(crate) fn work_half(&self, dt: f64, trial: bool) -> [f64; 4] {
        let half = 0.5 * dt;
        let (v, a) = if trial {
            (&self.v_new, None)
        } else {
            (&self.v, Some(&self.a))
        };
        let vh = |i: usize| match a {
            None => v[i],
            Some(a) => [
                v[i][0] + half * a[i][0],
                v[i][1] + half * a[i][1],
                v[i][2] + half * a[i][2],
            ],
        };
        let (m, q, aa) = (&self.mass, &self.heat, &self.a_art);
        // (No artificial-stress part: its sum is zero.)
        let [art, heat] = det_sum(self.len(), |i| {
            [
                aa.get(i).map_or(0.0, |aa| m[i] * dot(aa, &vh(i))),
                m[i] * q[i],
            ]
        });
        // The contact and wall work over the particles with such parts
        // only, in the chunks of `det_sum` (within a chunk in index order,
        // then the chunks in order): every other particle's terms are exact
        // zeros (zero parts times a finite v½), which leave a sum that
        // starts at +0 as it is, so the sums have the bits of `det_sum`
        // over all particles.
        let (mut total, mut chunk_sum, mut chunk) = ([0.0; 2], [0.0; 2], usize::MAX);
        for p in self.parts.iter().flatten() {
            let i = p.i as usize;
            if i / SUM_CHUNK != chunk {
                for k in 0..2 {
                    total[k] += chunk_sum[k];
                }
                (chunk_sum, chunk) = ([0.0; 2], i / SUM_CHUNK);
            }
            let vh = vh(i);
            chunk_sum[0] += m[i] * dot(&p.con, &vh);
            chunk_sum[1] += m[i] * dot(&p.wall, &vh);
        }
        for k in 0..2 {
            total[k] += chunk_sum[k];
        }
        [-half * art, -half * total[0], -half * total[1], heat]
    }

    fn argmin_dt(&self) -> usize {
        self.dt_at.min(self.len().saturating_sub(1))
    }

    /// Restore derived arrays of the committed state and build the error.
    fn fail(&mut self, bad: Bad) -> (StepError, usize) {
        self.derive(false);
        (
            StepError::NonFinite {
                particle: self.id[bad.particle] as usize,
                time: self.time,
                cause: bad.cause,
            },
            bad.particle,
        )
    }

    /// Run until `t_end` (or an error).
    pub fn run_until(&mut self, t_end: f64) -> Result<(), StepError> {
        while self.time < t_end {
            self.step()?;
        }
        Ok(())
    }
}
