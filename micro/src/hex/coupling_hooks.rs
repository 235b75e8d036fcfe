//! Small, deterministic hooks for the micro → nano coupling (`coupling`
//! crate). They act between steps only; the step itself is untouched.

use super::{HexModel, MASK_PASSIVE};
use crate::hex::element::Status;

impl HexModel {
    /// Clip the next step to at most `dt` (the end of a coupling window).
    pub fn coupling_clip_dt(&mut self, dt: f64) {
        if dt < self.dt_next {
            self.dt_next = dt;
        }
    }

    /// Mark the elements of energy weight 0 passive ([`MASK_PASSIVE`]; the
    /// others not) and take the next step's stable dt over the rest (call
    /// once, after setting the weights). An element of weight 0 exerts no
    /// force (see [`coupling_scale_forces`](Self::coupling_scale_forces)),
    /// so its own wave speed and size limit nothing: the material it
    /// overlaps belongs to a coupled model that keeps its own stable step.
    /// Left in the dt, such an element, crushed by motion it does not
    /// resist, would control the step and end the run on a dt collapse;
    /// left in the checks, its inversion would end it. The step leaves it
    /// out of its dt and retires it when it fails
    /// ([`MASK_RETIRED`](super::MASK_RETIRED)).
    /// Before the first step the collapse reference (the first step) is set
    /// the same way.
    pub fn coupling_set_passive(&mut self, weight: &[f64]) {
        for (m, &w) in self.mask.iter_mut().zip(weight) {
            if w == 0.0 {
                *m |= MASK_PASSIVE;
            } else {
                *m &= !MASK_PASSIVE;
            }
        }
        let (mut dt, mut elem) = (f64::INFINITY, self.dt_elem);
        for (e, st) in self.elems.iter().enumerate() {
            if self.mask[e] == 0 && st.status != Status::Eroded && st.dt < dt {
                dt = st.dt;
                elem = e;
            }
        }
        if !dt.is_finite() {
            return;
        }
        self.dt_next = self.params.dt_safety * dt;
        self.dt_elem = elem;
        if self.steps == 0 {
            self.dt0 = self.dt_next;
        }
    }

    /// The interval the next step's nodal forces act over (its `dt_avg`,
    /// the mean of the last and the next step), s.
    pub fn coupling_next_dt_avg(&self) -> f64 {
        self.dt_avg(self.dt_next)
    }

    /// Work of the last step's contact forces over `dt_avg` with the mean
    /// of the node velocities `v_a` and `v_b` (the formula the step books
    /// its contact work with), J.
    pub fn coupling_contact_work(&self, v_a: &[[f64; 3]], v_b: &[[f64; 3]], dt_avg: f64) -> f64 {
        self.contact.work(v_a, v_b, dt_avg)
    }

    /// Scale the element forces that the next step will use by the
    /// per-element energy weight (bridging domain). Call after every step.
    pub fn coupling_scale_forces(&mut self, weight: &[f64]) {
        for (f, &w) in self.forces.iter_mut().zip(weight) {
            if w != 1.0 {
                for c in f.iter_mut() {
                    for x in c.iter_mut() {
                        *x *= w;
                    }
                }
            }
        }
    }

    /// Lumped nodal mass Σ_e w_e ρ_e V0_e / 8 plus `extra` (slaved mass).
    /// Returns the first node left without mass, if any.
    pub fn coupling_set_mass(&mut self, weight: &[f64], extra: &[f64]) -> Option<usize> {
        let mut m = extra.to_vec();
        for (e, el) in self.conn.iter().enumerate() {
            let me = weight[e] * self.mats[self.elem_body[e] as usize].density * self.vol0[e] / 8.0;
            for &n in el {
                m[n as usize] += me;
            }
        }
        self.mass = m;
        self.refresh_inv_mass();
        self.mass.iter().position(|&x| x.is_nan() || x <= 0.0)
    }

    /// Add velocity increments (3 per node) now: an impulse J/m, or a force
    /// F held over the next step of length dt as F·dt/m.
    pub fn coupling_add_velocity(&mut self, nodes: &[u32], dv: &[f64]) {
        for (k, &n) in nodes.iter().enumerate() {
            let n = n as usize;
            if self.fix_mask[n] == 0b111 {
                continue;
            }
            for a in 0..3 {
                if self.fix_mask[n] & (1 << a) == 0 {
                    self.v[n][a] += dv[3 * k + a];
                }
            }
        }
    }

    /// Nodal temperature: mean over the live elements that hold the node.
    pub fn coupling_node_temperature(&self, nodes: &[u32]) -> Vec<f64> {
        nodes
            .iter()
            .map(|&n| {
                let n = n as usize;
                let (mut s, mut c) = (0.0, 0.0);
                for &idx in &self.adj[self.adj_start[n] as usize..self.adj_start[n + 1] as usize] {
                    let e = (idx >> 3) as usize;
                    if self.elems[e].status != Status::Eroded {
                        s += self.elems[e].pt.temp;
                        c += 1.0;
                    }
                }
                if c > 0.0 {
                    s / c
                } else {
                    f64::NAN
                }
            })
            .collect()
    }

    /// Deposit heat (J per node) into the live elements holding each node,
    /// in equal shares: e_int and temperature rise together.
    pub fn coupling_add_heat(&mut self, nodes: &[u32], heat: &[f64]) {
        for (k, &n) in nodes.iter().enumerate() {
            if heat[k] == 0.0 {
                continue;
            }
            let n = n as usize;
            let range = self.adj_start[n] as usize..self.adj_start[n + 1] as usize;
            let live: Vec<usize> = self.adj[range]
                .iter()
                .map(|&i| (i >> 3) as usize)
                .filter(|&e| self.elems[e].status != Status::Eroded)
                .collect();
            let share = heat[k] / live.len().max(1) as f64;
            for e in live {
                let mat = &self.mats[self.elem_body[e] as usize];
                let st = &mut self.elems[e];
                st.pt.e_int += share / self.vol0[e];
                st.pt.temp += share / (mat.density * self.vol0[e] * mat.specific_heat);
            }
        }
    }
}

impl HexModel {
    /// Set the temperature of elements `elems` (K), internal energy
    /// untouched: for elements of energy weight 0 whose temperature a
    /// coupled model carries instead.
    pub fn coupling_set_temperatures(&mut self, elems: &[u32], temp: &[f64]) {
        for (k, &e) in elems.iter().enumerate() {
            self.elems[e as usize].pt.temp = temp[k];
        }
    }
}
