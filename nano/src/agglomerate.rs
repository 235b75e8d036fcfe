//! Seeded generator of porous clusters of spherical primary particles.
//!
//! 1. Diameters: log-normal with arithmetic mean `primary_mean_diameter` and
//!    log-standard deviation `primary_sigma_ln`. The normal deviates are
//!    standardised (sample mean 0, sd 1) so the sample mean hits the target
//!    closely; the count N is chosen so the solid volume is nearest to
//!    (1 − porosity) · V_envelope, then all diameters are scaled by the
//!    cube root of the small remaining mismatch.
//! 2. Packing: random centres inside the envelope, then overlap removal
//!    with growing radii (a force-biased / Lubachevsky–Stillinger-like
//!    relaxation): each iteration pushes every overlapping pair apart along
//!    its line of centres (shares weighted by the partner's volume) and
//!    projects primaries back inside the envelope.
//!
//! Everything is serial and driven by SplitMix64, so a seed gives the same
//! cluster bit for bit.

use crate::neighbours::NeighbourList;
use std::f64::consts::PI;
use std::io::Write;
use std::path::Path;

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast, good enough here.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }
}

/// Envelope of the cluster.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Sphere { centre: [f64; 3], diameter: f64 },
    Box { lo: [f64; 3], hi: [f64; 3] },
}

impl Shape {
    pub fn volume(&self) -> f64 {
        match *self {
            Shape::Sphere { diameter, .. } => PI / 6.0 * diameter.powi(3),
            Shape::Box { lo, hi } => (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]),
        }
    }

    pub fn contains(&self, x: &[f64; 3]) -> bool {
        match *self {
            Shape::Sphere { centre, diameter } => {
                let d = [x[0] - centre[0], x[1] - centre[1], x[2] - centre[2]];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= 0.25 * diameter * diameter
            }
            Shape::Box { lo, hi } => (0..3).all(|k| x[k] >= lo[k] && x[k] <= hi[k]),
        }
    }

    fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        match *self {
            Shape::Sphere { centre, diameter } => {
                let r = 0.5 * diameter;
                (
                    [centre[0] - r, centre[1] - r, centre[2] - r],
                    [centre[0] + r, centre[1] + r, centre[2] + r],
                )
            }
            Shape::Box { lo, hi } => (lo, hi),
        }
    }

    /// Move a primary of radius r so it lies inside.
    fn project(&self, c: &mut [f64; 3], r: f64) {
        match *self {
            Shape::Sphere { centre, diameter } => {
                let rmax = (0.5 * diameter - r).max(0.0);
                let d = [c[0] - centre[0], c[1] - centre[1], c[2] - centre[2]];
                let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if l > rmax {
                    let s = rmax / l;
                    for k in 0..3 {
                        c[k] = centre[k] + d[k] * s;
                    }
                }
            }
            Shape::Box { lo, hi } => {
                for k in 0..3 {
                    let (a, b) = (lo[k] + r, hi[k] - r);
                    c[k] = if a > b {
                        0.5 * (lo[k] + hi[k])
                    } else {
                        c[k].clamp(a, b)
                    };
                }
            }
        }
    }
}

/// Generator inputs with documented defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgglomerateSpec {
    /// Default: sphere 20 µm across at the origin.
    pub shape: Shape,
    /// Arithmetic mean primary diameter, m (default 2 µm).
    pub primary_mean_diameter: f64,
    /// Standard deviation of ln d (default 0.25).
    pub primary_sigma_ln: f64,
    /// Target porosity 1 − V_solid/V_envelope (default 0.4).
    pub porosity: f64,
    pub seed: u64,
    /// Relaxation iterations at most (default 4000).
    pub max_iterations: usize,
    /// Stop when the largest overlap is below this fraction of the smaller radius (default 1e-3).
    pub overlap_tolerance: f64,
}

impl Default for AgglomerateSpec {
    fn default() -> Self {
        AgglomerateSpec {
            shape: Shape::Sphere {
                centre: [0.0; 3],
                diameter: 20e-6,
            },
            primary_mean_diameter: 2e-6,
            primary_sigma_ln: 0.25,
            porosity: 0.4,
            seed: 1,
            max_iterations: 4000,
            overlap_tolerance: 1e-3,
        }
    }
}

/// A generated cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct Agglomerate {
    pub spec: AgglomerateSpec,
    pub centres: Vec<[f64; 3]>,
    pub diameters: Vec<f64>,
    /// Largest remaining overlap / smaller radius.
    pub max_overlap: f64,
    pub iterations: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("agglomerate spec: {0}")]
pub struct SpecError(pub String);

fn log_normal_diameters(n: usize, spec: &AgglomerateSpec, rng: &mut SplitMix64) -> Vec<f64> {
    let s = spec.primary_sigma_ln;
    let mu = spec.primary_mean_diameter.ln() - 0.5 * s * s;
    let mut z: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
    if n > 2 {
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
        let sd = var.sqrt().max(1e-12);
        for v in z.iter_mut() {
            *v = (*v - mean) / sd;
        }
    }
    z.iter().map(|v| (mu + s * v).exp()).collect()
}

fn solid_volume(d: &[f64]) -> f64 {
    d.iter().map(|d| PI / 6.0 * d * d * d).sum()
}

impl Agglomerate {
    pub fn generate(spec: &AgglomerateSpec) -> Result<Self, SpecError> {
        if !(spec.porosity > 0.0 && spec.porosity < 1.0) {
            return Err(SpecError(format!(
                "porosity {} (allowed 0 < φ < 1)",
                spec.porosity
            )));
        }
        if !(spec.primary_mean_diameter > 0.0 && spec.primary_sigma_ln >= 0.0) {
            return Err(SpecError("primary diameter must be > 0, sigma ≥ 0".into()));
        }
        let v_target = (1.0 - spec.porosity) * spec.shape.volume();
        let s = spec.primary_sigma_ln;
        let mu = spec.primary_mean_diameter.ln() - 0.5 * s * s;
        let mean_vol = PI / 6.0 * (3.0 * mu + 4.5 * s * s).exp();
        let n_est = (v_target / mean_vol).round().max(1.0) as usize;
        if n_est > 5_000_000 {
            return Err(SpecError(format!("{n_est} primaries is too many")));
        }
        // Pick N whose standardised sample volume is nearest the target.
        let mut best = (f64::INFINITY, n_est);
        let span = (n_est / 10).max(3);
        for n in n_est.saturating_sub(span).max(1)..=n_est + span {
            let mut rng = SplitMix64::new(spec.seed);
            let d = log_normal_diameters(n, spec, &mut rng);
            let err = (solid_volume(&d) - v_target).abs();
            if err < best.0 {
                best = (err, n);
            }
        }
        let n = best.1;
        let mut rng = SplitMix64::new(spec.seed);
        let mut d = log_normal_diameters(n, spec, &mut rng);
        let scale = (v_target / solid_volume(&d)).cbrt();
        for v in d.iter_mut() {
            *v *= scale;
        }
        // Initial centres: uniform in the envelope.
        let (lo, hi) = spec.shape.bounds();
        let mut c: Vec<[f64; 3]> = Vec::with_capacity(n);
        for &di in &d {
            let mut p;
            loop {
                p = [
                    lo[0] + (hi[0] - lo[0]) * rng.uniform(),
                    lo[1] + (hi[1] - lo[1]) * rng.uniform(),
                    lo[2] + (hi[2] - lo[2]) * rng.uniform(),
                ];
                if spec.shape.contains(&p) {
                    break;
                }
            }
            spec.shape.project(&mut p, 0.5 * di);
            c.push(p);
        }
        let (max_overlap, iterations) = relax(&mut c, &d, spec);
        Ok(Agglomerate {
            spec: *spec,
            centres: c,
            diameters: d,
            max_overlap,
            iterations,
        })
    }

    pub fn len(&self) -> usize {
        self.centres.len()
    }

    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }

    pub fn mean_diameter(&self) -> f64 {
        self.diameters.iter().sum::<f64>() / self.len() as f64
    }

    /// 1 − Σ V_i / V_envelope (exact when nothing overlaps or sticks out).
    pub fn nominal_porosity(&self) -> f64 {
        1.0 - solid_volume(&self.diameters) / self.spec.shape.volume()
    }

    /// Porosity measured independently: fraction of `n³` lattice points of the
    /// envelope that lie in no primary (counts overlaps once).
    pub fn measured_porosity(&self, n: usize) -> f64 {
        let (lo, hi) = self.spec.shape.bounds();
        let dmax = self.diameters.iter().cloned().fold(0.0, f64::max);
        // Bin primaries into cells of size dmax.
        let cell = dmax;
        let dims: Vec<usize> = (0..3)
            .map(|k| (((hi[k] - lo[k]) / cell).ceil() as usize).max(1))
            .collect();
        let idx = |p: &[f64; 3]| -> [usize; 3] {
            let mut r = [0; 3];
            for k in 0..3 {
                r[k] = (((p[k] - lo[k]) / cell).floor().max(0.0) as usize).min(dims[k] - 1);
            }
            r
        };
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (i, c) in self.centres.iter().enumerate() {
            let b = idx(c);
            bins[(b[2] * dims[1] + b[1]) * dims[0] + b[0]].push(i as u32);
        }
        let (mut inside_env, mut solid) = (0u64, 0u64);
        for a in 0..n {
            for b in 0..n {
                for e in 0..n {
                    let p = [
                        lo[0] + (a as f64 + 0.5) / n as f64 * (hi[0] - lo[0]),
                        lo[1] + (b as f64 + 0.5) / n as f64 * (hi[1] - lo[1]),
                        lo[2] + (e as f64 + 0.5) / n as f64 * (hi[2] - lo[2]),
                    ];
                    if !self.spec.shape.contains(&p) {
                        continue;
                    }
                    inside_env += 1;
                    let q = idx(&p);
                    let mut hit = false;
                    'search: for dz in -1i64..=1 {
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                let (x, y, z) =
                                    (q[0] as i64 + dx, q[1] as i64 + dy, q[2] as i64 + dz);
                                if x < 0 || y < 0 || z < 0 {
                                    continue;
                                }
                                let (x, y, z) = (x as usize, y as usize, z as usize);
                                if x >= dims[0] || y >= dims[1] || z >= dims[2] {
                                    continue;
                                }
                                for &i in &bins[(z * dims[1] + y) * dims[0] + x] {
                                    let c = self.centres[i as usize];
                                    let r = 0.5 * self.diameters[i as usize];
                                    let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                                    if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= r * r {
                                        hit = true;
                                        break 'search;
                                    }
                                }
                            }
                        }
                    }
                    if hit {
                        solid += 1;
                    }
                }
            }
        }
        1.0 - solid as f64 / inside_env.max(1) as f64
    }

    /// Write a LAMMPS `atom_style sphere` data file (SI units: `units si`):
    /// `id type diameter density x y z`.
    pub fn export_lammps_data(&self, path: impl AsRef<Path>, density: f64) -> std::io::Result<()> {
        let (lo, hi) = self.spec.shape.bounds();
        let pad = self.diameters.iter().cloned().fold(0.0, f64::max);
        let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(
            f,
            "LAMMPS data file from splat nano::Agglomerate (seed {}), units si",
            self.spec.seed
        )?;
        writeln!(f)?;
        writeln!(f, "{} atoms", self.len())?;
        writeln!(f, "1 atom types")?;
        writeln!(f)?;
        let axes = ["x", "y", "z"];
        for k in 0..3 {
            writeln!(
                f,
                "{:.9e} {:.9e} {}lo {}hi",
                lo[k] - pad,
                hi[k] + pad,
                axes[k],
                axes[k]
            )?;
        }
        writeln!(f)?;
        writeln!(f, "Atoms # sphere")?;
        writeln!(f)?;
        for (i, (c, d)) in self.centres.iter().zip(&self.diameters).enumerate() {
            writeln!(
                f,
                "{} 1 {:.9e} {:.6e} {:.9e} {:.9e} {:.9e}",
                i + 1,
                d,
                density,
                c[0],
                c[1],
                c[2]
            )?;
        }
        f.flush()
    }
}

/// Overlap removal with growing radii; returns (max relative overlap, iterations).
fn relax(c: &mut [[f64; 3]], d: &[f64], spec: &AgglomerateSpec) -> (f64, usize) {
    let n = c.len();
    let r: Vec<f64> = d.iter().map(|v| 0.5 * v).collect();
    let vol: Vec<f64> = r.iter().map(|v| v * v * v).collect();
    let dmax = d.iter().cloned().fold(0.0, f64::max);
    let mut nl = NeighbourList::default();
    let grow_iters = spec.max_iterations / 2;
    let mut max_ov = f64::INFINITY;
    let mut it = 0;
    while it < spec.max_iterations {
        let s = if it < grow_iters {
            0.8 + 0.2 * it as f64 / grow_iters as f64
        } else {
            1.0
        };
        if nl.needs_rebuild(c, dmax, None) {
            nl.build(c, dmax, 0.2 * dmax, 3);
        }
        max_ov = 0.0;
        // Gauss–Seidel sweep: each primary moves at once, in index order.
        for i in 0..n {
            let mut acc = [0.0; 3];
            for &j in nl.of(i) {
                let j = j as usize;
                let dd = [c[i][0] - c[j][0], c[i][1] - c[j][1], c[i][2] - c[j][2]];
                let l = (dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]).sqrt();
                let rs = s * (r[i] + r[j]);
                if l >= rs {
                    continue;
                }
                let ov = rs - l;
                max_ov = max_ov.max(ov / (s * r[i].min(r[j])));
                let dir = if l > 0.0 {
                    [dd[0] / l, dd[1] / l, dd[2] / l]
                } else {
                    // Coincident centres: separate along a fixed, index-dependent axis.
                    let k = (i + j) % 3;
                    let mut e = [0.0; 3];
                    e[k] = if i < j { -1.0 } else { 1.0 };
                    e
                };
                let share = 1.2 * ov * vol[j] / (vol[i] + vol[j]);
                for k in 0..3 {
                    acc[k] += share * dir[k];
                }
            }
            for k in 0..3 {
                c[i][k] += acc[k];
            }
            spec.shape.project(&mut c[i], s * r[i]);
        }
        it += 1;
        if s >= 1.0 && max_ov < spec.overlap_tolerance {
            break;
        }
    }
    (max_ov, it)
}
