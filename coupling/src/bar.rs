//! Reference 1D participants for verification: a linear FE bar (parent)
//! and a particle chain (child, the 1D limit of an SPH/lattice solid: nearest
//! -neighbour bonds of stiffness EA/d). Both integrate with velocity Verlet.
//! They are small enough that every coupling property (patch tests,
//! momentum, sub-cycling, reflection, replay) can be checked to round-off.

use crate::participant::{Blend, Child, CouplingError, Parent, Participant, Stencil};

/// A uniform 1D body along x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarSpec {
    /// Left end, m.
    pub x0: f64,
    pub length: f64,
    /// Elements (bar) or bonds (chain).
    pub cells: usize,
    pub young: f64,
    pub density: f64,
    pub area: f64,
    pub specific_heat: f64,
    pub temperature: f64,
    /// dt = cfl · cell / c.
    pub cfl: f64,
}

impl BarSpec {
    pub fn cell(&self) -> f64 {
        self.length / self.cells as f64
    }
    pub fn wave_speed(&self) -> f64 {
        (self.young / self.density).sqrt()
    }
}

/// Shared 1D lattice state: nodes with mass, bonds/elements with stiffness.
#[derive(Debug, Clone)]
struct Lattice {
    spec: BarSpec,
    xr: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    f: Vec<f64>,
    /// Own (weighted) mass and heat capacity.
    m: Vec<f64>,
    cap: Vec<f64>,
    temp: Vec<f64>,
    /// Bond stiffness EA/l times the weight.
    k: Vec<f64>,
    /// Velocity held (None: free).
    held: Vec<Option<f64>>,
    time: f64,
}

impl Lattice {
    fn new(spec: BarSpec) -> Self {
        let n = spec.cells + 1;
        let d = spec.cell();
        let xr: Vec<f64> = (0..n).map(|i| spec.x0 + i as f64 * d).collect();
        let mut l = Lattice {
            spec,
            xr,
            u: vec![0.0; n],
            v: vec![0.0; n],
            f: vec![0.0; n],
            m: vec![0.0; n],
            cap: vec![0.0; n],
            temp: vec![spec.temperature; n],
            k: vec![spec.young * spec.area / d; spec.cells],
            held: vec![None; n],
            time: 0.0,
        };
        l.weigh(&|_| 1.0);
        l
    }

    /// Mass and stiffness scaled by `w` at bond midpoints (mass lumped).
    fn weigh(&mut self, w: &dyn Fn(f64) -> f64) {
        let s = self.spec;
        let d = s.cell();
        self.m.iter_mut().for_each(|m| *m = 0.0);
        for b in 0..s.cells {
            let wb = w(0.5 * (self.xr[b] + self.xr[b + 1]));
            self.k[b] = wb * s.young * s.area / d;
            let mb = wb * s.density * s.area * d;
            self.m[b] += 0.5 * mb;
            self.m[b + 1] += 0.5 * mb;
        }
        for i in 0..self.m.len() {
            self.cap[i] = self.m[i] * s.specific_heat;
        }
        self.forces();
    }

    fn forces(&mut self) {
        self.f.iter_mut().for_each(|f| *f = 0.0);
        for b in 0..self.k.len() {
            let t = self.k[b] * (self.u[b + 1] - self.u[b]);
            self.f[b] += t;
            self.f[b + 1] -= t;
        }
    }

    fn energy(&self) -> (f64, f64) {
        let ke: f64 = (0..self.m.len())
            .map(|i| 0.5 * self.m[i] * self.v[i] * self.v[i])
            .sum();
        let se: f64 = (0..self.k.len())
            .map(|b| 0.5 * self.k[b] * (self.u[b + 1] - self.u[b]).powi(2))
            .sum();
        (ke, se)
    }

    fn stable_dt(&self) -> f64 {
        self.spec.cfl * self.spec.cell() / self.spec.wave_speed()
    }
}

/// The FE parent: linear two-node elements, lumped mass.
#[derive(Debug, Clone)]
pub struct FeBar {
    lat: Lattice,
    /// Own mass plus slaved mass; own capacity plus slaved capacity.
    m_tot: Vec<f64>,
    cap_tot: Vec<f64>,
    load: Vec<f64>,
}

impl FeBar {
    pub fn new(spec: BarSpec) -> Self {
        let lat = Lattice::new(spec);
        let n = lat.m.len();
        FeBar {
            m_tot: lat.m.clone(),
            cap_tot: lat.cap.clone(),
            load: vec![0.0; n],
            lat,
        }
    }
    /// Start from displacement u(X) and velocity v(X).
    pub fn set_initial(&mut self, u: impl Fn(f64) -> f64, v: impl Fn(f64) -> f64) {
        for i in 0..self.lat.xr.len() {
            self.lat.u[i] = u(self.lat.xr[i]);
            self.lat.v[i] = v(self.lat.xr[i]);
        }
        self.lat.forces();
    }
    /// Hold node `i` at velocity `v`.
    pub fn hold(&mut self, i: usize, v: f64) {
        self.lat.held[i] = Some(v);
        self.lat.v[i] = v;
    }
    pub fn nodes(&self) -> &[f64] {
        &self.lat.xr
    }
    pub fn displacement(&self) -> &[f64] {
        &self.lat.u
    }
    pub fn velocity(&self) -> &[f64] {
        &self.lat.v
    }
    /// Internal nodal force (weighted stiffness only).
    pub fn internal_force(&self) -> &[f64] {
        &self.lat.f
    }
    /// Own mass (weighted), kg.
    pub fn mass(&self) -> &[f64] {
        &self.lat.m
    }
    pub fn bond_stiffness(&self) -> &[f64] {
        &self.lat.k
    }
    /// (kinetic, strain) of the FE's own weighted share, J.
    pub fn energy(&self) -> (f64, f64) {
        self.lat.energy()
    }
    pub fn momentum(&self) -> f64 {
        (0..self.lat.m.len())
            .map(|i| self.lat.m[i] * self.lat.v[i])
            .sum()
    }
    /// Velocity-Verlet acceleration of node i.
    fn acc(&self, i: usize) -> f64 {
        if self.lat.held[i].is_some() {
            0.0
        } else {
            (self.lat.f[i] + self.load[i]) / self.m_tot[i]
        }
    }
}

impl Participant for FeBar {
    fn time(&self) -> f64 {
        self.lat.time
    }
    fn stable_dt(&self) -> f64 {
        self.lat.stable_dt()
    }
    fn advance(&mut self, dt: f64) -> Result<(), CouplingError> {
        let n = self.lat.xr.len();
        for i in 0..n {
            let a = self.acc(i);
            self.lat.v[i] += 0.5 * dt * a;
            self.lat.u[i] += dt * self.lat.v[i];
        }
        self.lat.forces();
        for i in 0..n {
            let a = self.acc(i);
            self.lat.v[i] += 0.5 * dt * a;
            if !self.lat.v[i].is_finite() {
                return Err(CouplingError::Step {
                    who: format!("FE bar node {i}"),
                    time: self.lat.time + dt,
                    cause: "velocity not finite".into(),
                });
            }
        }
        self.lat.time += dt;
        Ok(())
    }
}

impl Parent for FeBar {
    fn set_blending(&mut self, blend: &Blend) {
        self.lat.weigh(&|x| blend.parent_weight(&[x, 0.0, 0.0]));
        self.m_tot.clone_from(&self.lat.m);
        self.cap_tot.clone_from(&self.lat.cap);
    }
    fn stencils(&self, points: &[[f64; 3]]) -> Vec<Option<Stencil>> {
        let s = self.lat.spec;
        let d = s.cell();
        let tol = 1e-9 * d;
        points
            .iter()
            .map(|p| {
                let x = p[0];
                if x < s.x0 - tol || x > s.x0 + s.length + tol {
                    return None;
                }
                let e = (((x - s.x0) / d).floor().max(0.0) as usize).min(s.cells - 1);
                let xi = ((x - self.lat.xr[e]) / d).clamp(0.0, 1.0);
                let mut st = Stencil {
                    nodes: [e as u32; 8],
                    weights: [0.0; 8],
                };
                st.nodes[1] = e as u32 + 1;
                st.weights[0] = 1.0 - xi;
                st.weights[1] = xi;
                Some(st)
            })
            .collect()
    }
    fn sample(&self, nodes: &[u32]) -> (Vec<f64>, Vec<f64>) {
        let mut v = Vec::with_capacity(3 * nodes.len());
        for &a in nodes {
            v.extend_from_slice(&[self.lat.v[a as usize], 0.0, 0.0]);
        }
        let t = nodes.iter().map(|&a| self.lat.temp[a as usize]).collect();
        (v, t)
    }
    fn add_slave_inertia(&mut self, nodes: &[u32], mass: &[f64], heat_capacity: &[f64]) {
        for (k, &a) in nodes.iter().enumerate() {
            self.m_tot[a as usize] += mass[k];
            self.cap_tot[a as usize] += heat_capacity[k];
        }
    }
    fn set_window_load(&mut self, nodes: &[u32], force: &[f64]) {
        self.load.iter_mut().for_each(|l| *l = 0.0);
        for (k, &a) in nodes.iter().enumerate() {
            self.load[a as usize] = force[3 * k];
        }
    }
    fn apply_correction(&mut self, nodes: &[u32], impulse: &[f64], heat: &[f64]) {
        for (k, &a) in nodes.iter().enumerate() {
            let a = a as usize;
            if self.lat.held[a].is_none() {
                self.lat.v[a] += impulse[3 * k] / self.m_tot[a];
            }
            if self.cap_tot[a] > 0.0 {
                self.lat.temp[a] += heat[k] / self.cap_tot[a];
            }
        }
    }
}

/// The particle child: nearest-neighbour bonds, weighted in the overlap;
/// particles in the overlap are slaved.
#[derive(Debug, Clone)]
pub struct ParticleChain {
    lat: Lattice,
    slaves: Vec<usize>,
    is_slave: Vec<bool>,
    target_v: Vec<f64>,
    target_t: Vec<f64>,
    impulse: Vec<f64>,
    heat: Vec<f64>,
    /// Heat generated per second at each particle (a test source), W.
    pub heat_source: Vec<f64>,
}

impl ParticleChain {
    pub fn new(spec: BarSpec) -> Self {
        let n = spec.cells + 1;
        ParticleChain {
            lat: Lattice::new(spec),
            slaves: Vec::new(),
            is_slave: vec![false; n],
            target_v: Vec::new(),
            target_t: Vec::new(),
            impulse: Vec::new(),
            heat: Vec::new(),
            heat_source: vec![0.0; n],
        }
    }
    pub fn set_initial(&mut self, u: impl Fn(f64) -> f64, v: impl Fn(f64) -> f64) {
        for i in 0..self.lat.xr.len() {
            self.lat.u[i] = u(self.lat.xr[i]);
            self.lat.v[i] = v(self.lat.xr[i]);
        }
        self.lat.forces();
    }
    pub fn hold(&mut self, i: usize, v: f64) {
        self.lat.held[i] = Some(v);
        self.lat.v[i] = v;
    }
    pub fn particles(&self) -> &[f64] {
        &self.lat.xr
    }
    pub fn displacement(&self) -> &[f64] {
        &self.lat.u
    }
    pub fn velocity(&self) -> &[f64] {
        &self.lat.v
    }
    pub fn mass(&self) -> &[f64] {
        &self.lat.m
    }
    pub fn bond_stiffness(&self) -> &[f64] {
        &self.lat.k
    }
    pub fn energy(&self) -> (f64, f64) {
        self.lat.energy()
    }
    pub fn momentum(&self) -> f64 {
        (0..self.lat.m.len())
            .map(|i| self.lat.m[i] * self.lat.v[i])
            .sum()
    }
    pub fn temperature(&self) -> &[f64] {
        &self.lat.temp
    }
    /// Every state array, for bitwise comparisons.
    pub fn state_bits(&self) -> Vec<u64> {
        let l = &self.lat;
        l.u.iter()
            .chain(&l.v)
            .chain(&l.temp)
            .map(|x| x.to_bits())
            .collect()
    }
}

impl Participant for ParticleChain {
    fn time(&self) -> f64 {
        self.lat.time
    }
    fn stable_dt(&self) -> f64 {
        self.lat.stable_dt()
    }
    fn advance(&mut self, dt: f64) -> Result<(), CouplingError> {
        let n = self.lat.xr.len();
        let l = &mut self.lat;
        // Free particles: kick and drift. Slaves: velocity linear in time to
        // the target, position by the trapezoid rule (exact for linear v).
        let mut k = 0;
        let f_old: Vec<f64> = self.slaves.iter().map(|&i| l.f[i]).collect();
        for i in 0..n {
            if self.is_slave[i] {
                let vn = self.target_v[3 * k];
                l.u[i] += 0.5 * dt * (l.v[i] + vn);
                l.v[i] = vn;
                l.temp[i] = self.target_t[k];
                k += 1;
            } else {
                if l.held[i].is_none() {
                    l.v[i] += 0.5 * dt * l.f[i] / l.m[i];
                }
                l.u[i] += dt * l.v[i];
                l.temp[i] += dt * self.heat_source[i] / l.cap[i];
            }
        }
        l.forces();
        for i in 0..n {
            if !self.is_slave[i] && l.held[i].is_none() {
                l.v[i] += 0.5 * dt * l.f[i] / l.m[i];
                if !l.v[i].is_finite() {
                    return Err(CouplingError::Step {
                        who: format!("particle chain particle {i}"),
                        time: l.time + dt,
                        cause: "velocity not finite".into(),
                    });
                }
            }
        }
        for (k, &i) in self.slaves.iter().enumerate() {
            self.impulse[3 * k] += 0.5 * dt * (f_old[k] + l.f[i]);
            self.heat[k] += dt * self.heat_source[i];
        }
        l.time += dt;
        Ok(())
    }
}

impl Child for ParticleChain {
    fn set_blending(&mut self, blend: &Blend) {
        self.lat.weigh(&|x| blend.child_weight(&[x, 0.0, 0.0]));
        let tol = 1e-9 * self.lat.spec.cell();
        self.slaves = (0..self.lat.xr.len())
            .filter(|&i| blend.in_overlap(&[self.lat.xr[i], 0.0, 0.0], tol))
            .collect();
        self.is_slave.iter_mut().for_each(|s| *s = false);
        for &i in &self.slaves {
            self.is_slave[i] = true;
        }
        let ns = self.slaves.len();
        self.target_v = vec![0.0; 3 * ns];
        self.target_t = vec![0.0; ns];
        self.impulse = vec![0.0; 3 * ns];
        self.heat = vec![0.0; ns];
    }
    fn handshake_points(&self) -> Vec<[f64; 3]> {
        self.slaves
            .iter()
            .map(|&i| [self.lat.xr[i], 0.0, 0.0])
            .collect()
    }
    fn handshake_positions(&self) -> Vec<[f64; 3]> {
        self.slaves
            .iter()
            .map(|&i| [self.lat.xr[i] + self.lat.u[i], 0.0, 0.0])
            .collect()
    }
    fn handshake_inertia(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.slaves.iter().map(|&i| self.lat.m[i]).collect(),
            self.slaves.iter().map(|&i| self.lat.cap[i]).collect(),
        )
    }
    fn handshake_forces(&self) -> Vec<f64> {
        self.slaves
            .iter()
            .flat_map(|&i| [self.lat.f[i], 0.0, 0.0])
            .collect()
    }
    fn set_targets(&mut self, velocity: &[f64], temperature: &[f64]) {
        self.target_v.copy_from_slice(velocity);
        self.target_t.copy_from_slice(temperature);
    }
    fn take_window_sums(&mut self) -> (Vec<f64>, Vec<f64>) {
        let g = std::mem::replace(&mut self.impulse, vec![0.0; 3 * self.slaves.len()]);
        let h = std::mem::replace(&mut self.heat, vec![0.0; self.slaves.len()]);
        (g, h)
    }
    fn set_state(&mut self, velocity: &[f64], temperature: &[f64]) {
        for (k, &i) in self.slaves.iter().enumerate() {
            self.lat.v[i] = velocity[3 * k];
            self.lat.temp[i] = temperature[k];
        }
    }
}
