//! Deposit metrics computed from a [`ParticleFields`] snapshot.
//!
//! The substrate surface is the plane z = `substrate_z` with +z pointing
//! away from the substrate (towards the incoming particle).

use crate::model::ParticleFields;
use crate::neighbours::NeighbourList;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// What to measure and the thresholds used.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MetricsSpec {
    /// Body id of the impacting particle (agglomerate).
    pub particle_body: u32,
    /// Body id of a particle-based substrate (disperse bed), if any.
    pub substrate_body: Option<u32>,
    /// Height of the substrate surface, m.
    pub substrate_z: f64,
    /// Initial radius R0 of the impacting particle, m (area ratio A/(πR0²)).
    pub r0: f64,
    /// Projection cell / slab size, m (about one particle spacing).
    pub spacing: f64,
    /// A primary splashes when its centre-of-mass moves away from the
    /// substrate faster than this, m/s …
    pub splash_speed: f64,
    /// … or its centre of mass is farther than this above the substrate, m.
    pub detach_distance: f64,
    /// Particles are linked into one fragment when closer than
    /// `link_factor · (a_i + a_j)` (a = contact radius) or, within a primary,
    /// `link_factor · spacing`.
    pub link_factor: f64,
}

impl MetricsSpec {
    /// Defaults for an agglomerate of radius r0 resolved at `spacing`.
    pub fn new(particle_body: u32, substrate_z: f64, r0: f64, spacing: f64) -> Self {
        MetricsSpec {
            particle_body,
            substrate_body: None,
            substrate_z,
            r0,
            spacing,
            splash_speed: 50.0,
            detach_distance: 2.0 * r0,
            link_factor: 1.5,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Metrics {
    /// Footprint area of particle material within one spacing of the surface / (π R0²).
    pub area_ratio: f64,
    /// Mass fraction of particle primaries that left the deposit.
    pub splash_fraction: f64,
    /// Thickness of the slabs where particle and substrate volume fractions both exceed 10 %, m.
    pub interface_layer_thickness_m: f64,
    pub max_plastic_strain: f64,
    /// Mass-weighted mean plastic strain of the particle body.
    pub mean_plastic_strain: f64,
    pub fragment_count: usize,
    pub particles: usize,
    pub neighbours_mean: f64,
}

fn cell2(x: &[f64; 3], s: f64) -> (i64, i64) {
    ((x[0] / s).floor() as i64, (x[1] / s).floor() as i64)
}

/// Number of connected clusters among `idx` (union–find over a neighbour list).
pub fn fragment_count(f: &ParticleFields, idx: &[usize], link_factor: f64) -> usize {
    if idx.is_empty() {
        return 0;
    }
    let x: Vec<[f64; 3]> = idx.iter().map(|&i| f.positions[i]).collect();
    let reach = idx
        .iter()
        .map(|&i| (2.0 * f.radius[i]).max(f.spacing[i]))
        .fold(0.0, f64::max)
        * link_factor;
    let mut nl = NeighbourList::default();
    nl.build(&x, reach, 0.0, f.dim);
    let mut parent: Vec<usize> = (0..idx.len()).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for a in 0..idx.len() {
        for &b in nl.of(a) {
            let b = b as usize;
            if b <= a {
                continue;
            }
            let (i, j) = (idx[a], idx[b]);
            let lim = if f.primary[i] == f.primary[j] {
                link_factor * 0.5 * (f.spacing[i] + f.spacing[j])
            } else {
                link_factor * (f.radius[i] + f.radius[j])
            };
            let d = [x[a][0] - x[b][0], x[a][1] - x[b][1], x[a][2] - x[b][2]];
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < lim * lim {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
    }
    (0..idx.len())
        .filter(|&a| find(&mut parent, a) == a)
        .count()
}

pub fn compute(f: &ParticleFields, spec: &MetricsSpec, neighbours_mean: f64) -> Metrics {
    let n = f.positions.len();
    // Eroded particles take no part in the deposit.
    let live = |i: usize| f.active.get(i).copied().unwrap_or(true);
    let part: Vec<usize> = (0..n)
        .filter(|&i| f.body[i] == spec.particle_body && live(i))
        .collect();
    let s = spec.spacing;
    let zs = spec.substrate_z;
    // Footprint: particle material within one spacing of (or below) the surface.
    let mut foot = BTreeSet::new();
    let mut all_cells = BTreeSet::new();
    for &i in &part {
        let x = &f.positions[i];
        all_cells.insert(cell2(x, s));
        if x[2] - zs < s {
            foot.insert(cell2(x, s));
        }
    }
    let area_ratio = foot.len() as f64 * s * s / (std::f64::consts::PI * spec.r0 * spec.r0);
    // Splash: per-primary centre of mass.
    let mut prim: BTreeMap<u32, (f64, [f64; 3], [f64; 3])> = BTreeMap::new();
    for &i in &part {
        let e = prim
            .entry(f.primary[i])
            .or_insert((0.0, [0.0; 3], [0.0; 3]));
        let m = f.mass[i];
        e.0 += m;
        for k in 0..3 {
            e.1[k] += m * f.positions[i][k];
            e.2[k] += m * f.velocity[i][k];
        }
    }
    let (mut m_all, mut m_splash) = (0.0, 0.0);
    for (m, mx, mv) in prim.values() {
        m_all += m;
        let z = mx[2] / m;
        let vz = mv[2] / m;
        if vz > spec.splash_speed || z - zs > spec.detach_distance {
            m_splash += m;
        }
    }
    // Interface layer: slabs over the deposit's lateral cells.
    let mut thickness = 0.0;
    if let Some(sb) = spec.substrate_body {
        let mut slabs: BTreeMap<i64, (f64, f64)> = BTreeMap::new();
        for i in 0..n {
            let is_p = f.body[i] == spec.particle_body && live(i);
            let is_s = f.body[i] == sb && live(i);
            if !(is_p || is_s) || !all_cells.contains(&cell2(&f.positions[i], s)) {
                continue;
            }
            let k = ((f.positions[i][2] - zs) / s).floor() as i64;
            let e = slabs.entry(k).or_insert((0.0, 0.0));
            if is_p {
                e.0 += f.volume[i];
            } else {
                e.1 += f.volume[i];
            }
        }
        let slab_vol = all_cells.len() as f64 * s * s * s;
        let count = slabs
            .values()
            .filter(|(vp, vs)| vp / slab_vol > 0.1 && vs / slab_vol > 0.1)
            .count();
        thickness = count as f64 * s;
    }
    let (mut max_ep, mut sum_ep, mut sum_m) = (0.0_f64, 0.0, 0.0);
    for &i in &part {
        max_ep = max_ep.max(f.eps_p[i]);
        sum_ep += f.mass[i] * f.eps_p[i];
        sum_m += f.mass[i];
    }
    Metrics {
        area_ratio,
        splash_fraction: if m_all > 0.0 { m_splash / m_all } else { 0.0 },
        interface_layer_thickness_m: thickness,
        max_plastic_strain: max_ep,
        mean_plastic_strain: if sum_m > 0.0 { sum_ep / sum_m } else { 0.0 },
        fragment_count: fragment_count(f, &part, spec.link_factor),
        particles: n,
        neighbours_mean,
    }
}

impl crate::model::SphModel {
    pub fn metrics(&self, spec: &MetricsSpec) -> Metrics {
        compute(&self.fields(), spec, self.neighbours_mean())
    }
}
