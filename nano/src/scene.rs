//! Building a model: continuum lattice bodies, agglomerates, walls.

use crate::agglomerate::Agglomerate;
use crate::contact::{compliance, ContactLaw, ContactSurface};
use crate::kernel::CubicSpline;
use crate::model::{Params, SphModel};
use crate::neighbours::NeighbourList;
use materials::{Material, PointState};

/// One particle as the builder takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewParticle {
    pub x: [f64; 3],
    pub v: [f64; 3],
    pub mass: f64,
    pub h: f64,
    /// Initial lattice spacing Δp (artificial stress reference).
    pub spacing: f64,
    /// Contact radius for inter-primary and wall contacts.
    pub radius: f64,
    pub temperature: f64,
    pub material: u32,
    pub body: u32,
    pub primary: u32,
}

/// How each primary of an agglomerate is filled with SPH particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fill {
    /// One particle per primary (the DEM limit).
    Single,
    /// A cubic lattice with this many particles across the primary's diameter (≥ 2).
    Across(usize),
}

/// Build error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error("no particles")]
    Empty,
    #[error("material index {0} out of range")]
    Material(u32),
    #[error("invalid parameter: {0}")]
    Param(String),
}

/// Collects particles and surfaces, then builds an [`SphModel`].
#[derive(Debug)]
pub struct SceneBuilder {
    params: Params,
    materials: Vec<Material>,
    particles: Vec<NewParticle>,
    surfaces: Vec<Box<dyn ContactSurface>>,
    next_primary: u32,
    /// Shrink contact radii so no two primaries overlap at t = 0 (default true).
    pub relax_initial_overlaps: bool,
    /// Reorder particles along a Morton (Z-order) curve at build time so that
    /// neighbours are close in memory (default true). `ParticleFields::id`
    /// keeps the insertion index.
    pub spatial_sort: bool,
    /// h = h_factor · spacing for lattice bodies; default
    /// [`default_h_factor`]`(dim)`.
    pub h_factor: f64,
}

/// Default h/Δx per dimension, chosen inside the bands where the cubic
/// spline's lattice sum Σ V_j W_ij is 1 within 1e-3 on the simple cubic
/// (square, uniform) lattice the builder fills: 1D [1.00, 1.15] ∪ [1.72, 2],
/// 2D {1.00} ∪ [1.15, 1.35] ∪ [1.78, 2], 3D [1.00, 1.01] ∪ [1.20, 1.23] ∪
/// [1.41, 1.46] ∪ [1.77, 2] (`tests/kernel.rs` prints the sweep):
/// - 1D: 1.0 (the sum and the first moment are exact, so waves run at the
///   right speed; 1.2 would give 1.8e-3);
/// - 2D: 1.2 (sum − 1 = −2.4e-4);
/// - 3D: 1.2 (sum − 1 = +8.1e-4, ~54 neighbours; the next band at 1.41–1.46
///   costs ~1.7× the pairs).
pub fn default_h_factor(dim: usize) -> f64 {
    if dim == 1 {
        1.0
    } else {
        1.2
    }
}

impl SceneBuilder {
    pub fn new(params: Params) -> Self {
        SceneBuilder {
            params,
            materials: Vec::new(),
            particles: Vec::new(),
            surfaces: Vec::new(),
            next_primary: 0,
            relax_initial_overlaps: true,
            spatial_sort: true,
            h_factor: default_h_factor(params.dim),
        }
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn add_material(&mut self, m: Material) -> u32 {
        self.materials.push(m);
        (self.materials.len() - 1) as u32
    }

    /// A fresh primary id (continuum group).
    pub fn new_primary(&mut self) -> u32 {
        self.next_primary += 1;
        self.next_primary - 1
    }

    pub fn add_particle(&mut self, p: NewParticle) {
        self.next_primary = self.next_primary.max(p.primary + 1);
        self.particles.push(p);
    }

    pub fn len(&self) -> usize {
        self.particles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// A continuum body (one primary): lattice points `lo + (k + ½) dx` in the
    /// active dimensions for which `inside(x)` holds. Mass = ρ0 dx^dim.
    /// Returns the primary id and the number of particles added.
    #[allow(clippy::too_many_arguments)]
    pub fn add_lattice_body(
        &mut self,
        inside: impl Fn([f64; 3]) -> bool,
        lo: [f64; 3],
        hi: [f64; 3],
        dx: f64,
        material: u32,
        velocity: [f64; 3],
        temperature: f64,
        body: u32,
    ) -> (u32, usize) {
        let dim = self.params.dim;
        let rho0 = self.materials[material as usize].density;
        let prim = self.new_primary();
        let count = |d: usize| {
            if d < dim {
                ((hi[d] - lo[d]) / dx).round().max(1.0) as usize
            } else {
                1
            }
        };
        let (nx, ny, nz) = (count(0), count(1), count(2));
        let mut added = 0;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let c = |d: usize, m: usize| {
                        if d < dim {
                            lo[d] + (m as f64 + 0.5) * dx
                        } else {
                            0.0
                        }
                    };
                    let x = [c(0, i), c(1, j), c(2, k)];
                    if !inside(x) {
                        continue;
                    }
                    self.particles.push(NewParticle {
                        x,
                        v: velocity,
                        mass: rho0 * dx.powi(dim as i32),
                        h: self.h_factor * dx,
                        spacing: dx,
                        radius: 0.5 * dx,
                        temperature,
                        material,
                        body,
                        primary: prim,
                    });
                    added += 1;
                }
            }
        }
        (prim, added)
    }

    /// Fill each primary of `agg` (3D only), shifted by `offset`.
    /// Returns the number of particles added.
    #[allow(clippy::too_many_arguments)]
    pub fn add_agglomerate(
        &mut self,
        agg: &Agglomerate,
        fill: Fill,
        material: u32,
        offset: [f64; 3],
        velocity: [f64; 3],
        temperature: f64,
        body: u32,
    ) -> usize {
        let rho0 = self.materials[material as usize].density;
        let mut added = 0;
        for (c, &d) in agg.centres.iter().zip(&agg.diameters) {
            let prim = self.new_primary();
            let r = 0.5 * d;
            let m_total = rho0 * std::f64::consts::PI / 6.0 * d * d * d;
            let centre = [c[0] + offset[0], c[1] + offset[1], c[2] + offset[2]];
            let mut pts = Vec::new();
            let n = match fill {
                Fill::Single => 1,
                Fill::Across(n) => n.max(2),
            };
            let dx = d / n as f64;
            if n == 1 {
                pts.push(centre);
            } else {
                let half = (n as f64 - 1.0) * 0.5;
                for k in 0..n {
                    for j in 0..n {
                        for i in 0..n {
                            let p = [
                                (i as f64 - half) * dx,
                                (j as f64 - half) * dx,
                                (k as f64 - half) * dx,
                            ];
                            if p[0] * p[0] + p[1] * p[1] + p[2] * p[2] <= r * r {
                                pts.push([centre[0] + p[0], centre[1] + p[1], centre[2] + p[2]]);
                            }
                        }
                    }
                }
            }
            let m = m_total / pts.len() as f64;
            let (h, radius) = if n == 1 {
                (r, r)
            } else {
                (self.h_factor * dx, 0.5 * dx)
            };
            for x in pts {
                self.particles.push(NewParticle {
                    x,
                    v: velocity,
                    mass: m,
                    h,
                    spacing: dx,
                    radius,
                    temperature,
                    material,
                    body,
                    primary: prim,
                });
                added += 1;
            }
        }
        added
    }

    /// Set the velocity of already-added particles for which `pred(x)` holds.
    pub fn set_velocity_where(&mut self, pred: impl Fn([f64; 3]) -> bool, v: [f64; 3]) {
        for p in self.particles.iter_mut() {
            if pred(p.x) {
                p.v = v;
            }
        }
    }

    pub fn add_surface(&mut self, s: Box<dyn ContactSurface>) {
        self.surfaces.push(s);
    }

    /// Shrink contact radii so that particles of different primaries do not
    /// overlap at t = 0 (a packing is at rest; initial overlaps would explode).
    fn relax_overlaps(&mut self) {
        let x: Vec<[f64; 3]> = self.particles.iter().map(|p| p.x).collect();
        let amax = self.particles.iter().map(|p| p.radius).fold(0.0, f64::max);
        let mut nl = NeighbourList::default();
        nl.build(&x, 2.0 * amax, 0.0, self.params.dim);
        let mut new_r: Vec<f64> = self.particles.iter().map(|p| p.radius).collect();
        for (i, p) in self.particles.iter().enumerate() {
            for &j in nl.of(i) {
                let q = &self.particles[j as usize];
                if q.primary == p.primary {
                    continue;
                }
                let d = [p.x[0] - q.x[0], p.x[1] - q.x[1], p.x[2] - q.x[2]];
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if r < p.radius + q.radius {
                    // Split the distance in proportion to the radii.
                    let share = r * p.radius / (p.radius + q.radius);
                    new_r[i] = new_r[i].min(share);
                }
            }
        }
        for (p, r) in self.particles.iter_mut().zip(new_r) {
            p.radius = r.max(1e-3 * p.spacing);
        }
    }

    pub fn build(mut self) -> Result<SphModel, BuildError> {
        let p = self.params;
        if !(1..=3).contains(&p.dim) {
            return Err(BuildError::Param(format!(
                "dim {} (allowed 1, 2, 3)",
                p.dim
            )));
        }
        if !(p.cfl > 0.0 && p.cfl <= 1.0) {
            return Err(BuildError::Param(format!(
                "cfl {} (allowed 0 < cfl ≤ 1)",
                p.cfl
            )));
        }
        if !(p.restitution > 0.0 && p.restitution <= 1.0) {
            return Err(BuildError::Param(format!(
                "restitution {} (allowed 0 < e ≤ 1)",
                p.restitution
            )));
        }
        if self.particles.is_empty() {
            return Err(BuildError::Empty);
        }
        for q in &self.particles {
            if q.material as usize >= self.materials.len() {
                return Err(BuildError::Material(q.material));
            }
        }
        if self.relax_initial_overlaps {
            self.relax_overlaps();
        }
        let n = self.particles.len();
        let mut ids: Vec<u32> = (0..n as u32).collect();
        if self.spatial_sort {
            let codes = morton_codes(&self.particles);
            ids.sort_by_key(|&i| (codes[i as usize], i));
            let old = std::mem::take(&mut self.particles);
            self.particles = ids.iter().map(|&i| old[i as usize]).collect();
        }
        let ps = &self.particles;
        let mats = &self.materials;
        let rho: Vec<f64> = ps
            .iter()
            .map(|q| mats[q.material as usize].density)
            .collect();
        let inv_dim = 1.0 / p.dim as f64;
        let z3 = vec![[0.0; 3]; n];
        let z1 = vec![0.0; n];
        let state: Vec<PointState> = ps.iter().map(|q| PointState::new(q.temperature)).collect();
        let mut m = SphModel {
            params: p,
            kernel: CubicSpline::new(p.dim),
            law: ContactLaw::new(p.restitution, p.surface_energy),
            surfaces: std::mem::take(&mut self.surfaces),
            x: ps.iter().map(|q| q.x).collect(),
            v: ps.iter().map(|q| q.v).collect(),
            a: z3.clone(),
            // XSPH corrections only exist with XSPH on.
            xsph: if p.xsph_eps != 0.0 {
                z3.clone()
            } else {
                Vec::new()
            },
            h: ps.iter().map(|q| q.h).collect(),
            // Only variable h needs it.
            h_coef: if p.variable_h {
                ps.iter()
                    .zip(&rho)
                    .map(|(q, r)| q.h / (q.mass / r).powf(inv_dim))
                    .collect()
            } else {
                Vec::new()
            },
            mass: ps.iter().map(|q| q.mass).collect(),
            dx0: ps.iter().map(|q| q.spacing).collect(),
            radius: ps.iter().map(|q| q.radius).collect(),
            compl: mats
                .iter()
                .map(|m| compliance(m.elastic.youngs(), m.elastic.poisson()))
                .collect(),
            mat: ps.iter().map(|q| q.material).collect(),
            id: ids,
            body: ps.iter().map(|q| q.body).collect(),
            primary: ps.iter().map(|q| q.primary).collect(),
            active: vec![true; n],
            c: z1.clone(),
            sr: vec![[0.0; 6]; n],
            rart: vec![[0.0; 6]; n],
            art_on: vec![false; n],
            x_new: z3.clone(),
            v_new: z3.clone(),
            a_new: z3.clone(),
            rho_new: rho.clone(),
            // Constant h: the trial h is h.
            h_new: if p.variable_h { z1.clone() } else { Vec::new() },
            state_new: state.clone(),
            // Only the artificial stress needs it.
            a_art: if p.art_stress_eps != 0.0 {
                z3
            } else {
                Vec::new()
            },
            parts: Vec::new(),
            heat: z1.clone(),
            balsara: vec![1.0; n],
            dt_at: 0,
            rho,
            state,
            materials: std::mem::take(&mut self.materials),
            nl: NeighbourList::default(),
            uniform: vec![false; n],
            time: 0.0,
            steps: 0,
            dt_next: 0.0,
            dt0: 0.0,
            e_contact: 0.0,
            e_boundary: 0.0,
            e_artificial: 0.0,
            e_viscous: 0.0,
            e_initial: 0.0,
            e_eroded: 0.0,
            eroded_count: 0,
            pairs: 0,
            profile: std::env::var_os("NANO_PROFILE").is_some(),
            pair_block: crate::forces::PAIR_BLOCK,
            rebook_on_clip: false,
        };
        m.refresh_forces();
        Ok(m)
    }
}

/// Spread the low 21 bits of v so there are two zero bits between each.
fn spread3(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// Morton codes of the particle positions over their bounding box.
fn morton_codes(ps: &[NewParticle]) -> Vec<u64> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in ps {
        for k in 0..3 {
            lo[k] = lo[k].min(p.x[k]);
            hi[k] = hi[k].max(p.x[k]);
        }
    }
    let ext = (0..3)
        .map(|k| hi[k] - lo[k])
        .fold(0.0, f64::max)
        .max(1e-300);
    let scale = ((1u64 << 21) - 1) as f64 / ext;
    ps.iter()
        .map(|p| {
            let q = |k: usize| (((p.x[k] - lo[k]) * scale) as u64).min((1 << 21) - 1);
            spread3(q(0)) | (spread3(q(1)) << 1) | (spread3(q(2)) << 2)
        })
        .collect()
}
