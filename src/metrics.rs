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
                out.insert(
                    "interface_layer_thickness_m".into(),
                    m.interface_layer_thickness_m,
                );
                out.insert("max_plastic_strain".into(), m.max_plastic_strain);
                out.insert("mean_plastic_strain".into(), m.mean_plastic_strain);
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
            MetricKind::Taylor { .. } | MetricKind::Agglomerate { .. } => {}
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
            MetricKind::Agglomerate { .. } => {}
        }
        m
    }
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
