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
    /// substrate faster than this, m/s, relative to the deposit's own
    /// rebound (see [`Primary::splashed`]) …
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
    /// Upward velocity of the deposit as a whole, m/s: the mass-weighted
    /// mean vz of its lowest quarter by mass (> 0 when it bounces off).
    pub rebound_velocity_m_s: f64,
    /// Thickness of the slabs where particle and substrate volume fractions both exceed 10 %, m.
    pub interface_layer_thickness_m: f64,
    pub max_plastic_strain: f64,
    /// Mass-weighted mean plastic strain of the particle body.
    pub mean_plastic_strain: f64,
    pub fragment_count: usize,
    pub particles: usize,
    pub neighbours_mean: f64,
}

/// A primary's mass and the z of its centre of mass and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primary {
    pub mass: f64,
    pub z: f64,
    pub vz: f64,
}

impl Primary {
    /// Whether the primary has left the deposit: its centre of mass moves
    /// away from the substrate faster than `splash_speed` *relative to the
    /// deposit's rebound* (a deposit that bounces off as a whole, as it
    /// does from an elastic substrate, is not splash; while it still moves
    /// down the reference is 0, the plain rule), or lies more than
    /// `detach_distance` above the substrate plane.
    pub fn splashed(&self, spec: &MetricsSpec, rebound: f64) -> bool {
        self.vz - rebound.max(0.0) > spec.splash_speed
            || self.z - spec.substrate_z > spec.detach_distance
    }
}

/// The primaries of the particles `idx`, by primary id.
pub fn primaries(f: &ParticleFields, idx: &[usize]) -> BTreeMap<u32, Primary> {
    let mut sums: BTreeMap<u32, (f64, f64, f64)> = BTreeMap::new();
    for &i in idx {
        let e = sums.entry(f.primary[i]).or_insert((0.0, 0.0, 0.0));
        let m = f.mass[i];
        e.0 += m;
        e.1 += m * f.positions[i][2];
        e.2 += m * f.velocity[i][2];
    }
    sums.into_iter()
        .map(|(k, (m, mz, mv))| {
            (
                k,
                Primary {
                    mass: m,
                    z: mz / m,
                    vz: mv / m,
                },
            )
        })
        .collect()
}

/// The deposit's rebound velocity: the mass-weighted mean vz of the
/// primaries lowest by centre of mass that make up the first quarter of the
/// mass (ties by id). The lowest part is the deposit's footing: it moves up
/// only when the deposit as a whole leaves the substrate, while splashed
/// primaries fly from its top and rim.
pub fn rebound_velocity(prim: &BTreeMap<u32, Primary>) -> f64 {
    let total: f64 = prim.values().map(|p| p.mass).sum();
    if total <= 0.0 {
        return 0.0;
    }
    let mut order: Vec<&Primary> = prim.values().collect();
    order.sort_by(|a, b| a.z.total_cmp(&b.z));
    let (mut m, mut mv) = (0.0, 0.0);
    for p in order {
        if m > 0.0 && m + p.mass > 0.25 * total {
            break;
        }
        m += p.mass;
        mv += p.mass * p.vz;
    }
    mv / m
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
    // Splash: per-primary centre of mass, against the deposit's rebound.
    let prim = primaries(f, &part);
    let rebound = rebound_velocity(&prim);
    let (mut m_all, mut m_splash) = (0.0, 0.0);
    for p in prim.values() {
        m_all += p.mass;
        if p.splashed(spec, rebound) {
            m_splash += p.mass;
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
        rebound_velocity_m_s: rebound,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The same scenes as validation/splatval/selftest.py (rows 6–8), so the
    /// two implementations of the rule are held to the same numbers.
    fn deposit(z: &[f64], vz: &[f64], mass: &[f64]) -> BTreeMap<u32, Primary> {
        (0..z.len())
            .map(|i| {
                (
                    i as u32,
                    Primary {
                        mass: mass[i],
                        z: z[i],
                        vz: vz[i],
                    },
                )
            })
            .collect()
    }

    fn splash(prim: &BTreeMap<u32, Primary>, spec: &MetricsSpec) -> f64 {
        let rebound = rebound_velocity(prim);
        let total: f64 = prim.values().map(|p| p.mass).sum();
        let gone: f64 = prim
            .values()
            .filter(|p| p.splashed(spec, rebound))
            .map(|p| p.mass)
            .sum();
        gone / total
    }

    #[test]
    fn a_deposit_that_bounces_off_whole_is_not_splash() {
        let r0 = 10e-6;
        let spec = MetricsSpec::new(0, 0.0, r0, 1e-6);
        // 10 primaries stacked 0.4 µm apart, all moving up at 80 m/s, the two
        // on top at 140 m/s: the rebound is 80 m/s, the top two splash.
        let z: Vec<f64> = (0..10).map(|i| i as f64 * 0.4e-6).collect();
        let mut vz = vec![80.0; 10];
        vz[8] = 140.0;
        vz[9] = 140.0;
        let p = deposit(&z, &vz, &[1.0; 10]);
        let (rebound, fraction) = (rebound_velocity(&p), splash(&p, &spec));
        println!(
            "rebounding deposit: rebound {rebound} m/s (want 80), splash {fraction} (want 0.2)"
        );
        assert_eq!(rebound, 80.0);
        assert!((fraction - 0.2).abs() < 1e-12);
        // The old rule (absolute vz > 50 m/s) would call all of it splash.
        assert!(vz.iter().all(|&v| v > spec.splash_speed));
    }

    #[test]
    fn splash_from_a_deposit_at_rest_is_the_plain_rule() {
        let r0 = 10e-6;
        let spec = MetricsSpec::new(0, 0.0, r0, 1e-6);
        // Three on top fly off at 100 m/s, one sits 3 R0 above, one drifts
        // up at 30 m/s: 4 of 10 splash.
        let mut z = vec![0.0; 10];
        let mut vz = vec![0.0; 10];
        for i in 0..3 {
            z[i] = 1e-6;
            vz[i] = 100.0;
        }
        z[3] = 3.0 * r0;
        vz[4] = 30.0;
        let fraction = splash(&deposit(&z, &vz, &[1.0; 10]), &spec);
        println!("deposit at rest: splash {fraction} (want 0.4)");
        assert!((fraction - 0.4).abs() < 1e-12);
        // A deposit still moving down: the reference is 0, not its velocity.
        let p = deposit(&[0.0, 1e-6], &[-200.0, 60.0], &[1.0, 1.0]);
        assert_eq!(rebound_velocity(&p), -200.0);
        assert!((splash(&p, &spec) - 0.5).abs() < 1e-12);
    }
}
