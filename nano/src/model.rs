//! Model types: parameters, the particle store, energy account and snapshots.

use crate::contact::{ContactLaw, ContactSurface};
use crate::kernel::CubicSpline;
use crate::neighbours::NeighbourList;
use materials::{Material, PointState, Sym6};
use serde::Serialize;

#[path = "coupling_hooks.rs"]
mod coupling_hooks;

/// How density evolves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum DensityMode {
    /// dρ_i/dt = Σ_j m_j v_ij·∇_i W_ij (works at free surfaces).
    Continuity,
    /// ρ_i = Σ_j m_j W_ij, seed Eq 6 (underestimates at free surfaces).
    Summation,
}

/// Solver parameters with documented defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Params {
    /// Spatial dimension 1, 2 (plane strain, z ignored) or 3.
    pub dim: usize,
    /// dt = cfl · min_i h_i / (c_i + |v_i|) (also ≤ cfl/ω for contacts). Default 0.3.
    pub cfl: f64,
    /// Monaghan artificial viscosity α (linear), default 1.
    pub av_alpha: f64,
    /// Monaghan artificial viscosity β (quadratic), default 1.
    pub av_beta: f64,
    /// Balsara switch: scale the viscosity by |∇·v|/(|∇·v| + |∇×v|) so that
    /// shear flow is not damped (default true; inert in 1D).
    pub balsara: bool,
    /// Gray–Monaghan–Swift artificial stress ε (0 switches it off), default 0.3.
    pub art_stress_eps: f64,
    /// Artificial stress exponent n, default 4.
    pub art_stress_n: f64,
    /// XSPH ε (0 = off, 0.5 typical), default 0.
    pub xsph_eps: f64,
    pub density: DensityMode,
    /// h_i ∝ (m_i/ρ_i)^(1/d) instead of constant h.
    pub variable_h: bool,
    /// Neighbour-list skin as a fraction of the interaction cutoff, default 0.1.
    pub skin_fraction: f64,
    /// Restitution coefficient of inter-primary and wall contacts, default 0.5.
    pub restitution: f64,
    /// Surface energy γ for DMT cohesion, J/m², default 0.
    pub surface_energy: f64,
    /// Treat particles with damage ≥ 1 as a fluid that carries no tension.
    pub failed_no_tension: bool,
    /// Stop when dt falls below this fraction of the first step's dt.
    pub dt_collapse_ratio: f64,
    /// On a non-finite particle or a collapsed dt, erode (deactivate) the
    /// offending particle, book its kinetic and internal energy as eroded,
    /// and carry on, instead of stopping (default false).
    pub erode_on_failure: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            dim: 3,
            cfl: 0.3,
            av_alpha: 1.0,
            av_beta: 1.0,
            balsara: true,
            art_stress_eps: 0.3,
            art_stress_n: 4.0,
            xsph_eps: 0.0,
            density: DensityMode::Continuity,
            variable_h: false,
            skin_fraction: 0.1,
            restitution: 0.5,
            surface_energy: 0.0,
            failed_no_tension: true,
            dt_collapse_ratio: 1e-4,
            erode_on_failure: false,
        }
    }
}

/// Why a step could not be taken; names the particle (its insertion index,
/// `ParticleFields::id`) and the time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("particle {particle} went non-finite at t = {time:.6e} s: {cause}")]
    NonFinite {
        particle: usize,
        time: f64,
        cause: String,
    },
    #[error("time step collapsed to {dt:.3e} s (first {dt0:.3e} s) at particle {particle}, t = {time:.6e} s")]
    DtCollapse {
        particle: usize,
        time: f64,
        dt: f64,
        dt0: f64,
    },
}

/// Energy account, J.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Energy {
    pub kinetic: f64,
    /// Σ e_int · V0 (strain, plastic and viscous heat).
    pub internal: f64,
    /// Work absorbed by inter-primary contacts (Hertz spring + damping + cohesion).
    pub contact: f64,
    /// Work absorbed by walls / surfaces.
    pub boundary: f64,
    /// Work absorbed by the artificial stress.
    pub artificial: f64,
    /// Diagnostic: the part of `internal` that came from artificial viscosity.
    pub viscous: f64,
    /// Kinetic + internal energy removed with eroded particles (their
    /// finite parts: a particle poisoned to NaN carries none).
    pub eroded: f64,
    /// Total at t = 0.
    pub initial: f64,
}

impl Energy {
    pub fn total(&self) -> f64 {
        self.kinetic + self.internal + self.contact + self.boundary + self.artificial + self.eroded
    }

    /// |total − initial| / max(|initial|, |total|).
    pub fn error_rel(&self) -> f64 {
        let scale = self.initial.abs().max(self.total().abs()).max(1e-300);
        (self.total() - self.initial).abs() / scale
    }
}

/// A snapshot of the particles for output and metrics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParticleFields {
    pub time: f64,
    pub step: u64,
    pub dim: usize,
    pub positions: Vec<[f64; 3]>,
    pub velocity: Vec<[f64; 3]>,
    pub mass: Vec<f64>,
    pub density: Vec<f64>,
    /// m/ρ, m³ (m² in 2D, m in 1D per unit cross-section).
    pub volume: Vec<f64>,
    pub smoothing_length: Vec<f64>,
    /// Contact radius.
    pub radius: Vec<f64>,
    /// Initial lattice spacing of the particle's primary.
    pub spacing: Vec<f64>,
    pub eps_p: Vec<f64>,
    pub temperature: Vec<f64>,
    pub damage: Vec<f64>,
    pub pressure: Vec<f64>,
    pub von_mises: Vec<f64>,
    /// Full Cauchy stress σ = s − pI.
    pub stress: Vec<Sym6>,
    /// Insertion index (order of `SceneBuilder::add_*` calls).
    pub id: Vec<u32>,
    pub body: Vec<u32>,
    pub primary: Vec<u32>,
    pub material: Vec<u32>,
    /// False for eroded particles (they stay where they were, at rest).
    pub active: Vec<bool>,
}

/// The contact and wall accelerations of particle `i` (pass B's parts of
/// its acceleration) where one is non-zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ForceParts {
    pub i: u32,
    pub con: [f64; 3],
    pub wall: [f64; 3],
}

/// SPH solid model: structure of arrays, one entry per particle.
#[derive(Debug)]
pub struct SphModel {
    pub(crate) params: Params,
    pub(crate) kernel: CubicSpline,
    pub(crate) law: ContactLaw,
    pub(crate) materials: Vec<Material>,
    pub(crate) surfaces: Vec<Box<dyn ContactSurface>>,
    // Committed state.
    pub(crate) x: Vec<[f64; 3]>,
    pub(crate) v: Vec<[f64; 3]>,
    pub(crate) a: Vec<[f64; 3]>,
    pub(crate) xsph: Vec<[f64; 3]>,
    pub(crate) rho: Vec<f64>,
    pub(crate) h: Vec<f64>,
    pub(crate) state: Vec<PointState>,
    // Constant per-particle data.
    pub(crate) mass: Vec<f64>,
    /// h·(ρ/m)^(1/d) at t = 0, for the variable-h option.
    pub(crate) h_coef: Vec<f64>,
    pub(crate) dx0: Vec<f64>,
    pub(crate) radius: Vec<f64>,
    /// (1 − ν²)/E of each material.
    pub(crate) compl: Vec<f64>,
    pub(crate) mat: Vec<u32>,
    /// Insertion index of each particle (the store is Morton-sorted).
    pub(crate) id: Vec<u32>,
    pub(crate) body: Vec<u32>,
    pub(crate) primary: Vec<u32>,
    /// False once a particle is eroded: it leaves every interaction.
    pub(crate) active: Vec<bool>,
    // Derived from the committed state (recomputed on rollback).
    pub(crate) c: Vec<f64>,
    /// σ/ρ².
    pub(crate) sr: Vec<Sym6>,
    /// Artificial stress R (already divided by ρ²).
    pub(crate) rart: Vec<Sym6>,
    /// R ≠ 0.
    pub(crate) art_on: Vec<bool>,
    // Trial buffers of a step.
    pub(crate) x_new: Vec<[f64; 3]>,
    pub(crate) v_new: Vec<[f64; 3]>,
    /// (Written by pass B; before it, the list build's scratch.)
    pub(crate) a_new: Vec<[f64; 3]>,
    pub(crate) rho_new: Vec<f64>,
    pub(crate) h_new: Vec<f64>,
    pub(crate) state_new: Vec<PointState>,
    // Scratch written by the force pass.
    /// The artificial-stress part of the accelerations (for the work
    /// account; empty without artificial stress).
    pub(crate) a_art: Vec<[f64; 3]>,
    /// The contact and wall parts of the accelerations of the particles
    /// that have one, one list per pass-B block (ascending particle index):
    /// for the work account, and only particles at a surface have them.
    pub(crate) parts: Vec<Vec<ForceParts>>,
    pub(crate) heat: Vec<f64>,
    /// Particle that set the current dt.
    pub(crate) dt_at: usize,
    /// Balsara factor of the viscosity, per particle.
    pub(crate) balsara: Vec<f64>,
    pub(crate) nl: NeighbourList,
    /// Per particle: its whole list shares its primary and h (set at each
    /// list build; picks the short filter of the pair loops).
    pub(crate) uniform: Vec<bool>,
    // Clock and account.
    pub(crate) time: f64,
    pub(crate) steps: u64,
    pub(crate) dt_next: f64,
    pub(crate) dt0: f64,
    pub(crate) e_contact: f64,
    pub(crate) e_boundary: f64,
    pub(crate) e_artificial: f64,
    pub(crate) e_viscous: f64,
    pub(crate) e_initial: f64,
    pub(crate) e_eroded: f64,
    /// Particles eroded so far.
    pub(crate) eroded_count: usize,
    /// Interacting pairs (SPH inside the support + contacts), counted both
    /// ways, in the last force pass.
    pub(crate) pairs: u64,
    /// Print per-phase timings (env NANO_PROFILE).
    pub(crate) profile: bool,
    /// Particles per block of the pair passes (`forces::PAIR_BLOCK`; the
    /// results do not depend on it).
    pub(crate) pair_block: usize,
    /// `coupling_clip_dt` rebooks the pre-booked half-kick work (off: as
    /// before; see `coupling_rebook_on_clip`).
    pub(crate) rebook_on_clip: bool,
}

impl SphModel {
    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Particles not eroded.
    pub fn live(&self) -> usize {
        self.len() - self.eroded_count
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The dt the next step will use (CFL applied).
    pub fn stable_dt(&self) -> f64 {
        self.dt_next
    }

    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// Mean number of interacting neighbours per live particle (SPH pairs
    /// inside the kernel support and contacts) in the last force pass. It
    /// depends on the state only, not on when the lists were built.
    pub fn neighbours_mean(&self) -> f64 {
        self.pairs as f64 / self.live().max(1) as f64
    }

    /// Mean neighbour-list length (including the skin).
    pub fn list_len_mean(&self) -> f64 {
        self.nl.mean_len()
    }

    pub fn neighbour_builds(&self) -> u64 {
        self.nl.builds
    }

    /// Heap bytes held by the model's per-particle arrays and neighbour
    /// lists: the sum of [`memory_breakdown`](Self::memory_breakdown).
    pub fn memory_bytes(&self) -> usize {
        self.memory_breakdown().iter().map(|(_, b)| b).sum()
    }

    /// Heap bytes of each of the model's buffers that grow with the
    /// particle count (capacity × element size), in field order, then the
    /// neighbour lists'. Per-material and per-surface data are left out
    /// (a few hundred bytes), as is the per-thread scratch of the passes.
    pub fn memory_breakdown(&self) -> Vec<(&'static str, usize)> {
        fn cap<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        let mut out = vec![
            ("x", cap(&self.x)),
            ("v", cap(&self.v)),
            ("a", cap(&self.a)),
            ("xsph", cap(&self.xsph)),
            ("rho", cap(&self.rho)),
            ("h", cap(&self.h)),
            ("state", cap(&self.state)),
            ("mass", cap(&self.mass)),
            ("h_coef", cap(&self.h_coef)),
            ("dx0", cap(&self.dx0)),
            ("radius", cap(&self.radius)),
            ("mat", cap(&self.mat)),
            ("id", cap(&self.id)),
            ("body", cap(&self.body)),
            ("primary", cap(&self.primary)),
            ("active", cap(&self.active)),
            ("c", cap(&self.c)),
            ("sr", cap(&self.sr)),
            ("rart", cap(&self.rart)),
            ("art_on", cap(&self.art_on)),
            ("x_new", cap(&self.x_new)),
            ("v_new", cap(&self.v_new)),
            ("a_new", cap(&self.a_new)),
            ("rho_new", cap(&self.rho_new)),
            ("h_new", cap(&self.h_new)),
            ("state_new", cap(&self.state_new)),
            ("a_art", cap(&self.a_art)),
            (
                "contact/wall accelerations",
                cap(&self.parts) + self.parts.iter().map(cap).sum::<usize>(),
            ),
            ("heat", cap(&self.heat)),
            ("balsara", cap(&self.balsara)),
            ("uniform", cap(&self.uniform)),
        ];
        out.extend(self.nl.heap_breakdown());
        out
    }

    /// Total momentum, kg·m/s.
    pub fn momentum(&self) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (m, v) in self.mass.iter().zip(&self.v) {
            for k in 0..3 {
                p[k] += m * v[k];
            }
        }
        p
    }

    pub fn energy(&self) -> Energy {
        let mut e = Energy {
            contact: self.e_contact,
            boundary: self.e_boundary,
            artificial: self.e_artificial,
            viscous: self.e_viscous,
            eroded: self.e_eroded,
            initial: self.e_initial,
            ..Default::default()
        };
        for i in 0..self.len() {
            if !self.active[i] {
                continue;
            }
            let v = self.v[i];
            e.kinetic += 0.5 * self.mass[i] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
            let rho0 = self.materials[self.mat[i] as usize].density;
            e.internal += self.state[i].e_int * self.mass[i] / rho0;
        }
        e
    }

    pub fn fields(&self) -> ParticleFields {
        let n = self.len();
        let mut f = ParticleFields {
            time: self.time,
            step: self.steps,
            dim: self.params.dim,
            positions: self.x.clone(),
            velocity: self.v.clone(),
            mass: self.mass.clone(),
            density: self.rho.clone(),
            smoothing_length: self.h.clone(),
            radius: self.radius.clone(),
            spacing: self.dx0.clone(),
            body: self.body.clone(),
            primary: self.primary.clone(),
            material: self.mat.clone(),
            id: self.id.clone(),
            active: self.active.clone(),
            ..Default::default()
        };
        f.volume = (0..n).map(|i| self.mass[i] / self.rho[i]).collect();
        f.eps_p = self.state.iter().map(|s| s.eps_p).collect();
        f.temperature = self.state.iter().map(|s| s.temp).collect();
        f.damage = self.state.iter().map(|s| s.damage).collect();
        f.pressure = self.state.iter().map(|s| s.p).collect();
        f.von_mises = self.state.iter().map(|s| s.von_mises()).collect();
        f.stress = self.state.iter().map(|s| s.stress()).collect();
        f
    }

    /// Set the particles per block of the pair passes (at least 1). The
    /// results are bitwise the same for any value: for tests and benchmarks.
    #[doc(hidden)]
    pub fn set_pair_block(&mut self, particles: usize) {
        self.pair_block = particles.max(1);
    }

    /// Add a contact surface (e.g. FE surface segments) after building.
    pub fn add_surface(&mut self, s: Box<dyn ContactSurface>) {
        self.surfaces.push(s);
        self.refresh_forces();
    }

    /// Overwrite one particle's velocity (by insertion index); for tests and restarts.
    pub fn set_particle_velocity(&mut self, id: usize, v: [f64; 3]) {
        if let Some(i) = self.id.iter().position(|&k| k as usize == id) {
            self.v[i] = v;
            self.refresh_forces();
        }
    }

    /// Set every particle of `body` to velocity `v` (e.g. to launch a particle).
    pub fn set_body_velocity(&mut self, body: u32, v: [f64; 3]) {
        for i in 0..self.len() {
            if self.body[i] == body {
                self.v[i] = v;
            }
        }
        self.refresh_forces();
    }
}
