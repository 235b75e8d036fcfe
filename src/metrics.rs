//! Impact, Taylor and wave metrics computed from field snapshots.
//!
//! Conventions: the impact is along −z, the first particle's axis is
//! x = y = 0 (r = 0 for axisymmetric models), and the substrate's top
//! surface is at z = 0 at t = 0.

use crate::sim::Snapshot;
use micro::Fields;
use std::collections::BTreeMap;

/// What the metrics need to know about a scene.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub enum MetricKind {
    Impact {
        particle_body: u32,
        substrate_body: u32,
        d0: f64,
    },
    Taylor {
        bar_body: u32,
    },
    /// Arrival-time gauges: (cell id, initial position along the column) ×2.
    Wave {
        gauges: [(usize, f64); 2],
        shock: bool,
    },
    /// SPH agglomerate on a wall or a bed (metrics from `nano::metrics`).
    Agglomerate {
        particle_body: u32,
        substrate_body: Option<u32>,
        substrate_z: f64,
        r0: f64,
        spacing: f64,
    },
    /// SPH agglomerate on the FE substrate (seed state 2): the model computes
    /// its metrics itself at the end (`Simulation::finish_output`, with
    /// [`agglomerate_on_surface`] and [`substrate_surface`]); the snapshots
    /// give none.
    AgglomerateOnFe,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct MetricsTracker {
    pub kind: MetricKind,
    max_interface_t: f64,
    max_t_angle_deg: f64,
    max_contact_r: f64,
    max_pressure: f64,
    /// Gauge histories (time, pressure or |velocity|) for wave cases.
    gauge_hist: [Vec<(f64, f64)>; 2],
}

fn lateral(x: &[f64; 3], axi: bool) -> f64 {
    if axi {
        x[0]
    } else {
        (x[0] * x[0] + x[1] * x[1]).sqrt()
    }
}

fn is_axi(f: &Fields) -> bool {
    f.kind == Some(micro::CellKind::AxiQuad4)
}

/// Mean of a cell's node positions.
pub fn centroid(cell: &[u32], coords: &[[f64; 3]]) -> [f64; 3] {
    let mut x = [0.0; 3];
    for &i in cell {
        for (xk, ck) in x.iter_mut().zip(coords[i as usize]) {
            *xk += ck / cell.len() as f64;
        }
    }
    x
}

fn cell_centroid(f: &Fields, c: usize) -> [f64; 3] {
    let n = if is_axi(f) { 4 } else { 8 };
    centroid(&f.cells[c][..n], &f.coords)
}

impl MetricsTracker {
    pub fn new(kind: MetricKind) -> Self {
        MetricsTracker {
            kind,
            max_interface_t: 0.0,
            max_t_angle_deg: 0.0,
            max_contact_r: 0.0,
            max_pressure: 0.0,
            gauge_hist: [Vec::new(), Vec::new()],
        }
    }

    /// Fold one snapshot into the running maxima and gauge histories.
    pub fn sample(&mut self, snap: &Snapshot) {
        if let Snapshot::Fe(f) = snap {
            self.sample_fe(f);
        }
    }

    /// Final metrics from the last snapshot and the running values.
    pub fn finish(&self, snap: &Snapshot, neighbours_mean: f64) -> BTreeMap<String, f64> {
        match (snap, &self.kind) {
            (Snapshot::Fe(f), _) => self.finish_fe(f),
            (
                Snapshot::Sph(p),
                MetricKind::Agglomerate {
                    particle_body,
                    substrate_body,
                    substrate_z,
                    r0,
                    spacing,
                },
            ) => {
                let mut spec = nano::MetricsSpec::new(*particle_body, *substrate_z, *r0, *spacing);
                spec.substrate_body = *substrate_body;
                let m = nano::metrics::compute(p, &spec, neighbours_mean);
                let mut out = BTreeMap::new();
                out.insert("area_ratio".into(), m.area_ratio);
                out.insert("splash_fraction".into(), m.splash_fraction);
                out.insert("rebound_velocity_m_s".into(), m.rebound_velocity_m_s);
                out.insert(
                    "interface_layer_thickness_m".into(),
                    m.interface_layer_thickness_m,
                );
                out.insert("max_plastic_strain".into(), m.max_plastic_strain);
                out.insert("mean_plastic_strain".into(), m.mean_plastic_strain);
                out.insert("flattening_ratio".into(), flattening_ratio(p, &spec));
                out.insert("fragment_count".into(), m.fragment_count as f64);
                out.insert("particles".into(), m.particles as f64);
                out.insert("neighbours_mean".into(), m.neighbours_mean);
                out
            }
            (Snapshot::Sph(_), _) => BTreeMap::new(),
        }
    }

    fn sample_fe(&mut self, f: &Fields) {
        let axi = is_axi(f);
        match self.kind.clone() {
            MetricKind::Impact { particle_body, .. } => {
                let centre = particle_centre(f, particle_body);
                for (i, x) in f.coords.iter().enumerate() {
                    if f.node_contact[i] && f.node_body[i] == particle_body {
                        self.max_contact_r = self.max_contact_r.max(lateral(x, axi));
                    }
                }
                let n = if axi { 4 } else { 8 };
                for c in 0..f.cells.len() {
                    if f.eroded[c] {
                        continue;
                    }
                    let touching = f.cells[c][..n].iter().any(|&i| f.node_contact[i as usize]);
                    if touching && f.temperature[c] > self.max_interface_t {
                        self.max_interface_t = f.temperature[c];
                        let x = cell_centroid(f, c);
                        let r = lateral(&x, axi);
                        let z = if axi { x[1] } else { x[2] };
                        self.max_t_angle_deg = r.atan2(centre[2] - z).to_degrees();
                    }
                }
            }
            MetricKind::Taylor { .. }
            | MetricKind::Agglomerate { .. }
            | MetricKind::AgglomerateOnFe => {}
            MetricKind::Wave { gauges, shock } => {
                for (k, (cell, _)) in gauges.iter().enumerate() {
                    let v = if shock {
                        f.pressure[*cell]
                    } else {
                        f.pressure[*cell].abs()
                    };
                    self.gauge_hist[k].push((f.time, v));
                    self.max_pressure = self.max_pressure.max(v);
                }
            }
        }
    }

    fn finish_fe(&self, f: &Fields) -> BTreeMap<String, f64> {
        let axi = is_axi(f);
        // Nodes left behind by eroded elements carry no material: skip them.
        let live = live_nodes(f);
        let mut m = BTreeMap::new();
        match &self.kind {
            MetricKind::Impact {
                particle_body,
                substrate_body,
                d0,
            } => {
                let (pb, sb, d0) = (*particle_body, *substrate_body, *d0);
                let zi = if axi { 1 } else { 2 };
                let mut max_r: f64 = 0.0;
                let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
                let (mut mom, mut mass) = (0.0, 0.0);
                for (i, x) in f.coords.iter().enumerate() {
                    if f.node_body[i] != pb || !live[i] {
                        continue;
                    }
                    max_r = max_r.max(lateral(x, axi));
                    zmin = zmin.min(x[zi]);
                    zmax = zmax.max(x[zi]);
                    mom += f.node_mass[i] * f.velocity[i][zi];
                    mass += f.node_mass[i];
                }
                let surface0 = f
                    .coords0
                    .iter()
                    .zip(&f.node_body)
                    .filter(|(_, b)| **b == sb)
                    .map(|(x, _)| x[zi])
                    .fold(f64::NEG_INFINITY, f64::max);
                let crater = f
                    .coords0
                    .iter()
                    .zip(&f.coords)
                    .zip(&f.node_body)
                    .zip(&live)
                    .filter(|(((x0, _), b), l)| {
                        **l && **b == sb
                            && (x0[zi] - surface0).abs() < 1e-12 * d0.max(1e-30) + 1e-15
                    })
                    .map(|(x, _)| x)
                    .map(|((_, x), _)| surface0 - x[zi])
                    .fold(0.0_f64, f64::max)
                    // Where erosion removed the surface nodes at the pole, the
                    // particle's bottom still marks the crater floor it sits in.
                    .max(surface0 - zmin);
                let (mut eps_max, mut eps_sum, mut vol) = (0.0_f64, 0.0, 0.0);
                for c in 0..f.cells.len() {
                    if f.cell_body[c] == pb && !f.eroded[c] {
                        eps_max = eps_max.max(f.eps_p[c]);
                        eps_sum += f.eps_p[c] * f.volume[c];
                        vol += f.volume[c];
                    }
                }
                let r0 = 0.5 * d0;
                m.insert("flattening_ratio".into(), 2.0 * max_r / d0);
                m.insert("area_ratio".into(), (self.max_contact_r / r0).powi(2));
                m.insert("compression_ratio".into(), 1.0 - (zmax - zmin) / d0);
                m.insert("crater_depth_m".into(), crater);
                m.insert("max_plastic_strain".into(), eps_max);
                m.insert(
                    "mean_plastic_strain".into(),
                    if vol > 0.0 { eps_sum / vol } else { 0.0 },
                );
                m.insert("max_interface_temperature_k".into(), self.max_interface_t);
                m.insert("max_temperature_angle_deg".into(), self.max_t_angle_deg);
                m.insert(
                    "rebound_velocity_m_s".into(),
                    if mass > 0.0 { mom / mass } else { 0.0 },
                );
            }
            MetricKind::Taylor { bar_body } => {
                let zi = if axi { 1 } else { 2 };
                let (mut zmin, mut zmax, mut rmax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0_f64);
                for (i, x) in f.coords.iter().enumerate() {
                    if f.node_body[i] == *bar_body && live[i] {
                        zmin = zmin.min(x[zi]);
                        zmax = zmax.max(x[zi]);
                        rmax = rmax.max(lateral(x, axi));
                    }
                }
                let (mut tmax, mut emax) = (0.0_f64, 0.0_f64);
                for c in 0..f.cells.len() {
                    if !f.eroded[c] {
                        tmax = tmax.max(f.temperature[c]);
                        emax = emax.max(f.eps_p[c]);
                    }
                }
                m.insert("final_length_m".into(), zmax - zmin);
                m.insert("final_diameter_m".into(), 2.0 * rmax);
                m.insert("max_temperature_k".into(), tmax);
                m.insert("max_plastic_strain".into(), emax);
            }
            MetricKind::Wave { gauges, shock } => {
                let t0 = arrival(&self.gauge_hist[0]);
                let t1 = arrival(&self.gauge_hist[1]);
                let speed = (gauges[1].1 - gauges[0].1).abs() / (t1 - t0);
                if *shock {
                    m.insert("shock_speed_m_s".into(), speed);
                    m.insert("peak_pressure_pa".into(), plateau(&self.gauge_hist[0]));
                } else {
                    m.insert("wave_speed_m_s".into(), speed);
                    m.insert("peak_pressure_pa".into(), self.max_pressure);
                }
            }
            MetricKind::Agglomerate { .. } | MetricKind::AgglomerateOnFe => {}
        }
        m
    }
}

/// Primaries of the agglomerate body that stay in the deposit, by the rule
/// of `nano::metrics` (`Primary::splashed`, against the deposit's rebound),
/// with their mass; and the rebound velocity.
fn primaries(
    f: &nano::ParticleFields,
    spec: &nano::MetricsSpec,
) -> (BTreeMap<u32, (f64, bool)>, f64) {
    let live = |i: usize| f.active.get(i).copied().unwrap_or(true);
    let part: Vec<usize> = (0..f.positions.len())
        .filter(|&i| f.body[i] == spec.particle_body && live(i))
        .collect();
    let prim = nano::metrics::primaries(f, &part);
    let rebound = nano::metrics::rebound_velocity(&prim);
    let kept = prim
        .into_iter()
        .map(|(k, p)| (k, (p.mass, !p.splashed(spec, rebound))))
        .collect();
    (kept, rebound)
}

/// Flattening ratio of an SPH deposit: twice the largest distance from the
/// impact axis of a particle of a primary that stays in the deposit, over
/// the agglomerate's initial diameter 2 R0 (as `flattening_ratio` of the FE
/// impact, with splashed primaries left out).
pub fn flattening_ratio(f: &nano::ParticleFields, spec: &nano::MetricsSpec) -> f64 {
    let (prim, _) = primaries(f, spec);
    let live = |i: usize| f.active.get(i).copied().unwrap_or(true);
    let mut r: f64 = 0.0;
    for (i, x) in f.positions.iter().enumerate() {
        if f.body[i] == spec.particle_body
            && live(i)
            && prim.get(&f.primary[i]).is_some_and(|p| p.1)
        {
            r = r.max(lateral(x, false));
        }
    }
    r / spec.r0
}

/// The deposit metrics of `nano::metrics::compute` (same names, same
/// meaning) for an agglomerate on a deformable substrate whose deformed
/// top surface lies at `height(x, y)` (`None` off the surface: the plane
/// z = `substrate_z` there), plus `flattening_ratio`. With the plane
/// height everywhere they equal nano's wall metrics (tests/state2_fe.rs).
/// - area_ratio: lateral cells of edge s holding particle material less
///   than s above the deformed surface (or below it), × s², over π R0²;
/// - splash_fraction: as nano (per-primary centre of mass against the
///   deposit's rebound and the initial plane; the crater is far shallower
///   than the 2 R0 detach test); rebound_velocity_m_s as nano;
/// - interface_layer_thickness_m: the deposit's lateral cells are cut in
///   horizontal slabs of height s from the initial plane; a slab's particle
///   volume is that of the particles whose centre lies in it, its substrate
///   volume Σ over the cells of s² × the part of the slab below the
///   *deformed* FE surface at the cell centre, so a crater the deposit
///   fills, or a lip it overlaps, counts where a plane at z = 0 would see
///   none; the layer is s × the number of slabs where both volume
///   fractions exceed 10 % (the criterion of nano's bed metric).
pub fn agglomerate_on_surface(
    f: &nano::ParticleFields,
    spec: &nano::MetricsSpec,
    height: &dyn Fn(f64, f64) -> Option<f64>,
) -> BTreeMap<String, f64> {
    let live = |i: usize| f.active.get(i).copied().unwrap_or(true);
    let part: Vec<usize> = (0..f.positions.len())
        .filter(|&i| f.body[i] == spec.particle_body && live(i))
        .collect();
    let (s, zs) = (spec.spacing, spec.substrate_z);
    let cell = |x: &[f64; 3]| ((x[0] / s).floor() as i64, (x[1] / s).floor() as i64);
    let surface = |x: f64, y: f64| height(x, y).unwrap_or(zs);
    let mut foot = std::collections::BTreeSet::new();
    let mut cells = std::collections::BTreeSet::new();
    for &i in &part {
        let x = &f.positions[i];
        cells.insert(cell(x));
        if x[2] - surface(x[0], x[1]) < s {
            foot.insert(cell(x));
        }
    }
    let (prim, rebound) = primaries(f, spec);
    let (mut m_all, mut m_splash) = (0.0, 0.0);
    for (m, deposited) in prim.values() {
        m_all += m;
        if !deposited {
            m_splash += m;
        }
    }
    // Interface layer against the deformed surface.
    let mut slabs: BTreeMap<i64, (f64, f64)> = BTreeMap::new();
    for &i in &part {
        let k = ((f.positions[i][2] - zs) / s).floor() as i64;
        slabs.entry(k).or_insert((0.0, 0.0)).0 += f.volume[i];
    }
    let heights: Vec<f64> = cells
        .iter()
        .map(|&(i, j)| surface((i as f64 + 0.5) * s, (j as f64 + 0.5) * s))
        .collect();
    let (kmin, kmax) = match (slabs.keys().next(), slabs.keys().next_back()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => (0, -1),
    };
    for k in kmin..=kmax {
        let z0 = zs + k as f64 * s;
        let vs: f64 = heights.iter().map(|h| s * s * (h - z0).clamp(0.0, s)).sum();
        slabs.entry(k).or_insert((0.0, 0.0)).1 += vs;
    }
    let slab_vol = cells.len() as f64 * s * s * s;
    let layers = slabs
        .values()
        .filter(|(vp, vs)| vp / slab_vol > 0.1 && vs / slab_vol > 0.1)
        .count();
    let (mut max_ep, mut sum_ep, mut sum_m) = (0.0_f64, 0.0, 0.0);
    for &i in &part {
        max_ep = max_ep.max(f.eps_p[i]);
        sum_ep += f.mass[i] * f.eps_p[i];
        sum_m += f.mass[i];
    }
    let pi = std::f64::consts::PI;
    let mut out = BTreeMap::new();
    out.insert(
        "area_ratio".into(),
        foot.len() as f64 * s * s / (pi * spec.r0 * spec.r0),
    );
    out.insert(
        "splash_fraction".into(),
        if m_all > 0.0 { m_splash / m_all } else { 0.0 },
    );
    out.insert("rebound_velocity_m_s".into(), rebound);
    out.insert("interface_layer_thickness_m".into(), layers as f64 * s);
    out.insert("max_plastic_strain".into(), max_ep);
    out.insert(
        "mean_plastic_strain".into(),
        if sum_m > 0.0 { sum_ep / sum_m } else { 0.0 },
    );
    out.insert(
        "fragment_count".into(),
        nano::metrics::fragment_count(f, &part, spec.link_factor) as f64,
    );
    out.insert("particles".into(), f.positions.len() as f64);
    out.insert("flattening_ratio".into(), flattening_ratio(f, spec));
    out
}

/// Metrics of an FE substrate block whose top was the plane z = 0 (its
/// highest initial node height): `crater_depth_m`, the depth of the deepest
/// live top node below it (as the FE impact's, without the particle-bottom
/// fallback: the SPH particles erode no substrate), and the largest plastic
/// strain and temperature of its live elements.
pub fn substrate_surface(f: &Fields) -> BTreeMap<String, f64> {
    let live = live_nodes(f);
    let top = f
        .coords0
        .iter()
        .map(|x| x[2])
        .fold(f64::NEG_INFINITY, f64::max);
    let tol = 1e-9 * top.abs().max(1e-6);
    let crater = f
        .coords0
        .iter()
        .zip(&f.coords)
        .zip(&live)
        .filter(|((x0, _), l)| **l && (x0[2] - top).abs() <= tol)
        .map(|((_, x), _)| top - x[2])
        .fold(0.0_f64, f64::max);
    let (mut eps, mut t) = (0.0_f64, 0.0_f64);
    for c in 0..f.cells.len() {
        if !f.eroded[c] {
            eps = eps.max(f.eps_p[c]);
            t = t.max(f.temperature[c]);
        }
    }
    let mut m = BTreeMap::new();
    m.insert("crater_depth_m".into(), crater);
    m.insert("substrate_max_plastic_strain".into(), eps);
    m.insert("substrate_max_temperature_k".into(), t);
    m
}

/// Nodes attached to at least one live (not eroded) cell.
fn live_nodes(f: &Fields) -> Vec<bool> {
    let n = if is_axi(f) { 4 } else { 8 };
    let mut live = vec![false; f.coords.len()];
    for (c, cell) in f.cells.iter().enumerate() {
        if !f.eroded[c] {
            for &i in &cell[..n] {
                live[i as usize] = true;
            }
        }
    }
    live
}

fn particle_centre(f: &Fields, body: u32) -> [f64; 3] {
    let axi = is_axi(f);
    let (mut c, mut n) = ([0.0_f64; 3], 0.0_f64);
    for (i, x) in f.coords.iter().enumerate() {
        if f.node_body[i] == body {
            for k in 0..3 {
                c[k] += x[k];
            }
            n += 1.0;
        }
    }
    let c = c.map(|v| v / n.max(1.0));
    // The centre is on the impact axis; axisymmetric coords are (r, z, 0).
    [0.0, 0.0, if axi { c[1] } else { c[2] }]
}

/// Time at which a signal first reaches half its maximum, interpolated.
fn arrival(hist: &[(f64, f64)]) -> f64 {
    let peak = hist.iter().map(|h| h.1).fold(0.0_f64, f64::max);
    let half = 0.5 * peak;
    for w in hist.windows(2) {
        if w[0].1 < half && w[1].1 >= half {
            let s = (half - w[0].1) / (w[1].1 - w[0].1);
            return w[0].0 + s * (w[1].0 - w[0].0);
        }
    }
    f64::NAN
}

/// The plateau of a shock signal: the median of the samples above half the peak.
fn plateau(hist: &[(f64, f64)]) -> f64 {
    let peak = hist.iter().map(|h| h.1).fold(0.0_f64, f64::max);
    let mut above: Vec<f64> = hist
        .iter()
        .map(|h| h.1)
        .filter(|v| *v >= 0.5 * peak)
        .collect();
    if above.is_empty() {
        return 0.0;
    }
    above.sort_by(f64::total_cmp);
    above[above.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrival_interpolates_half_peak() {
        let h: Vec<(f64, f64)> = (0..10)
            .map(|i| (i as f64, if i < 5 { 0.0 } else { 2.0 }))
            .collect();
        assert!((arrival(&h) - 4.5).abs() < 1e-12);
        assert_eq!(plateau(&h), 2.0);
    }
}
