//! The micro hex FE model as a coupling parent. Uses only the public API of
//! `micro::hex::HexModel` and its `coupling_*` hooks.
//!
//! Energy weights: the SPH solver cannot weight its pair forces, so the
//! child keeps weight 1 everywhere and the FE elements whose centroid lies
//! in the handshake region (or beyond, inside the sub-domain) get weight 0:
//! the sharp limit of the bridging-domain ramp. Mass and stiffness are then
//! counted once. The ramp itself is exercised by the 1D reference models.
//!
//! Elements of weight 0 exert no force, so they limit nothing: they are
//! passive in the FE model (`HexModel::coupling_set_passive`), whose stable
//! dt (and its collapse check) is then taken over the weighted elements
//! only, and one that the child's material crushes inside out (or that
//! fails) is retired instead of ending the run: no longer evaluated, while
//! its nodes stay live (they carry the child's slaved mass and the contact
//! surface). The FE model books the internal energy it held as eroded; the
//! coupled account never counted it (weight 0) and leaves it out.

use micro::hex::HexModel;
use micro::model::FeModel;

use crate::participant::{Blend, CouplingError, Parent, Participant, Stencil};

pub struct HexParent {
    pub model: HexModel,
    /// Energy weight per element (0 or 1).
    pub weight: Vec<f64>,
    slave_mass: Vec<f64>,
    /// Weighted own mass per node (without slaves).
    own_mass: Vec<f64>,
    load_nodes: Vec<u32>,
    load: Vec<f64>,
    error: Option<String>,
    scratch: Vec<f64>,
    /// Weighted hourglass work so far, J.
    hourglass: f64,
    /// Elements around each node (for the heat the children hand over).
    node_elems: Vec<Vec<u32>>,
    /// Heat received from the children, J: in all, and the part that went
    /// into elements of weight 0 (the handshake shell), whose internal
    /// energy the account does not otherwise count.
    heat_in: f64,
    heat_in_shell: f64,
    /// Elements of weight 0 and their temperatures before a step.
    shell: Vec<u32>,
    shell_t: Vec<f64>,
    /// What the step booked as contact work beyond the contact forces'
    /// work, J (see `advance`), and the velocity the window load added
    /// before the step (zero at other nodes), with a zero field.
    contact_fix: f64,
    kick_v: Vec<[f64; 3]>,
    zero_v: Vec<[f64; 3]>,
}

impl HexParent {
    pub fn new(model: HexModel) -> Self {
        let ne = model.elements().len();
        let nn = model.positions().len();
        let mut node_elems = vec![Vec::new(); nn];
        for (e, el) in model.elements().iter().enumerate() {
            for &n in el {
                node_elems[n as usize].push(e as u32);
            }
        }
        for v in &mut node_elems {
            v.sort_unstable();
            v.dedup();
        }
        HexParent {
            node_elems,
            heat_in: 0.0,
            heat_in_shell: 0.0,
            shell: Vec::new(),
            shell_t: Vec::new(),
            contact_fix: 0.0,
            kick_v: vec![[0.0; 3]; nn],
            zero_v: vec![[0.0; 3]; nn],
            own_mass: model.node_mass().to_vec(),
            model,
            weight: vec![1.0; ne],
            slave_mass: vec![0.0; nn],
            load_nodes: Vec::new(),
            load: Vec::new(),
            error: None,
            scratch: Vec::new(),
            hourglass: 0.0,
        }
    }

    /// The elements of weight 0: the child's material there is real, so
    /// their temperature is what the children's heat makes it (their own
    /// plastic heating, from the FE's energy-less deformation, is undone
    /// after each step).
    fn set_shell(&mut self) {
        self.shell = (0..self.weight.len() as u32)
            .filter(|&e| self.weight[e as usize] == 0.0)
            .collect();
    }

    fn reset_mass(&mut self) {
        let zero = vec![0.0; self.slave_mass.len()];
        self.model.coupling_set_mass(&self.weight, &zero);
        self.own_mass = self.model.node_mass().to_vec();
        let first = self.model.coupling_set_mass(&self.weight, &self.slave_mass);
        self.error = first.map(|n| {
            format!("FE node {n} has no mass: every element around it is inside the sub-domain and no handshake point reaches it (handshake too thin or particles too coarse)")
        });
    }

    /// Why the weights and handshake masses leave the model unable to run
    /// (a node with no mass), if they do: the scene reports it as a case error.
    pub fn setup_error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Explicit per-element energy weights (0 or 1): the sub-domain regions
    /// of the coupled impact are not planar ramps.
    pub fn set_weights(&mut self, weight: Vec<f64>) {
        self.weight = weight;
        self.set_shell();
        self.reset_mass();
        self.model.coupling_scale_forces(&self.weight);
        self.model.coupling_set_passive(&self.weight);
    }

    /// The energy account of the FE share of a coupled model: kinetic
    /// energy of the own mass, weighted internal energy and hourglass work;
    /// contact, erosion, boundary and external work as the model books them
    /// (erosion without the energy of retired elements: all of weight 0).
    pub fn account(&self) -> micro::EnergyAccount {
        let e = self.model.energy();
        let v = self.model.velocities();
        let kinetic: f64 = (0..v.len())
            .map(|n| {
                0.5 * self.own_mass[n] * (v[n][0] * v[n][0] + v[n][1] * v[n][1] + v[n][2] * v[n][2])
            })
            .sum();
        let internal: f64 = self
            .model
            .element_states()
            .iter()
            .enumerate()
            .filter(|(_, s)| s.status != micro::hex::element::Status::Eroded)
            .map(|(e, s)| self.weight[e] * s.pt.e_int * self.model.initial_volume(e))
            .sum();
        micro::EnergyAccount {
            kinetic,
            internal: internal + self.heat_in_shell,
            hourglass: self.hourglass,
            contact: e.contact + self.contact_fix,
            eroded: e.eroded - self.model.retired().1,
            ..e
        }
    }

    /// Momentum of the FE's own (weighted) mass, kg·m/s.
    pub fn momentum(&self) -> [f64; 3] {
        let v = self.model.velocities();
        let mut p = [0.0; 3];
        for (n, m) in self.own_mass.iter().enumerate() {
            for a in 0..3 {
                p[a] += m * v[n][a];
            }
        }
        p
    }

    /// Kinetic energy of the own mass plus weighted internal energy and
    /// hourglass work, J.
    pub fn energy(&self) -> f64 {
        let v = self.model.velocities();
        let ke: f64 = (0..v.len())
            .map(|n| {
                0.5 * self.own_mass[n] * (v[n][0] * v[n][0] + v[n][1] * v[n][1] + v[n][2] * v[n][2])
            })
            .sum();
        let ie: f64 = self
            .model
            .element_states()
            .iter()
            .enumerate()
            .map(|(e, s)| self.weight[e] * s.pt.e_int * self.model.initial_volume(e))
            .sum();
        ke + ie + self.hourglass + self.heat_in_shell
    }

    /// Handshake elements (weight 0) retired from the FE steps so far.
    pub fn retired(&self) -> usize {
        self.model.retired().0
    }

    /// Heat the children have handed to the FE nodes so far, J.
    pub fn heat_received(&self) -> f64 {
        self.heat_in
    }
}

/// Trilinear shape functions at natural coordinates ξ.
pub(crate) fn shape(xi: [f64; 3]) -> [f64; 8] {
    const S: [[f64; 3]; 8] = [
        [-1., -1., -1.],
        [1., -1., -1.],
        [1., 1., -1.],
        [-1., 1., -1.],
        [-1., -1., 1.],
        [1., -1., 1.],
        [1., 1., 1.],
        [-1., 1., 1.],
    ];
    std::array::from_fn(|k| {
        0.125 * (1.0 + S[k][0] * xi[0]) * (1.0 + S[k][1] * xi[1]) * (1.0 + S[k][2] * xi[2])
    })
}

/// Natural coordinates of `p` in the hex `x` (Newton on the trilinear map,
/// Jacobian by central differences of the exact map).
pub(crate) fn invert(x: &[[f64; 3]; 8], p: &[f64; 3]) -> Option<[f64; 3]> {
    let map = |xi: [f64; 3]| {
        let n = shape(xi);
        let mut q = [0.0; 3];
        for k in 0..8 {
            for a in 0..3 {
                q[a] += n[k] * x[k][a];
            }
        }
        q
    };
    let mut xi = [0.0; 3];
    for _ in 0..30 {
        let q = map(xi);
        let r = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        let mut j = [[0.0; 3]; 3];
        for b in 0..3 {
            let (mut a1, mut a2) = (xi, xi);
            a1[b] += 1e-6;
            a2[b] -= 1e-6;
            let (q1, q2) = (map(a1), map(a2));
            for a in 0..3 {
                j[a][b] = (q1[a] - q2[a]) / 2e-6;
            }
        }
        let det = j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1])
            - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
            + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0]);
        if det.abs() < 1e-300 {
            return None;
        }
        let d: [f64; 3] = std::array::from_fn(|k| {
            let mut m = j;
            for a in 0..3 {
                m[a][k] = r[a];
            }
            (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
                / det
        });
        for a in 0..3 {
            xi[a] += d[a];
        }
        if d.iter().map(|c| c.abs()).fold(0.0, f64::max) < 1e-14 {
            break;
        }
    }
    let tol = 1e-9;
    xi.iter()
        .all(|c| c.abs() <= 1.0 + tol)
        .then(|| xi.map(|c| c.clamp(-1.0, 1.0)))
}

impl Participant for HexParent {
    fn time(&self) -> f64 {
        self.model.time()
    }
    fn stable_dt(&self) -> f64 {
        self.model.stable_dt()
    }
    fn advance(&mut self, dt: f64) -> Result<(), CouplingError> {
        if let Some(e) = &self.error {
            return Err(CouplingError::Setup(e.clone()));
        }
        // The window load as an impulse F·dt on the half-step velocity the
        // step is about to update.
        self.scratch.clear();
        for (k, &n) in self.load_nodes.iter().enumerate() {
            let m = self.model.node_mass()[n as usize];
            for a in 0..3 {
                self.scratch.push(self.load[3 * k + a] * dt / m);
            }
        }
        let v = self.model.velocities();
        for &n in &self.load_nodes {
            self.kick_v[n as usize] = v[n as usize];
        }
        self.model
            .coupling_add_velocity(&self.load_nodes, &self.scratch);
        let v = self.model.velocities();
        for &n in &self.load_nodes {
            let (k, v) = (&mut self.kick_v[n as usize], v[n as usize]);
            *k = [v[0] - k[0], v[1] - k[1], v[2] - k[2]];
        }
        self.model.coupling_clip_dt(dt);
        let dt_avg = self.model.coupling_next_dt_avg();
        let t0 = self.model.time();
        let st = self.model.element_states();
        self.shell_t.clear();
        self.shell_t
            .extend(self.shell.iter().map(|&e| st[e as usize].pt.temp));
        let stepped = self.model.step();
        if stepped.is_ok() {
            // The step books its contact work with the mean of the
            // velocities before and after it, and "before" includes the
            // window load's kick: a force acting through the step, not the
            // nodes' velocity. A node held between the load and a contact
            // force (the substrate under the sub-domain, pressed by the SPH
            // and by the FE particle) then books F·(load·dt/m)·dt/2 of
            // contact work a step with nothing moving: a loss in the
            // account, first order in dt (fe_sph_small at 12 ns: 7.7e-3,
            // 3.8e-3 at half the dt). The kick's share is taken out here.
            self.contact_fix +=
                self.model
                    .coupling_contact_work(&self.kick_v, &self.zero_v, dt_avg);
        }
        for &n in &self.load_nodes {
            self.kick_v[n as usize] = [0.0; 3];
        }
        stepped.map_err(|e| CouplingError::Step {
            who: "FE parent".into(),
            time: t0,
            cause: e.to_string(),
        })?;
        self.model
            .coupling_set_temperatures(&self.shell, &self.shell_t);
        self.model.coupling_scale_forces(&self.weight);
        self.hourglass += self
            .model
            .element_states()
            .iter()
            .zip(&self.weight)
            .filter(|(s, _)| s.status != micro::hex::element::Status::Eroded)
            .map(|(s, w)| w * s.hg_work)
            .sum::<f64>();
        Ok(())
    }
}

impl Parent for HexParent {
    fn set_blending(&mut self, blend: &Blend) {
        let x = self.model.initial_positions();
        self.weight = self
            .model
            .elements()
            .iter()
            .map(|el| {
                let mut c = [0.0; 3];
                for &n in el {
                    for a in 0..3 {
                        c[a] += 0.125 * x[n as usize][a];
                    }
                }
                if blend.parent_weight(&c) < 1.0 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        self.set_shell();
        self.reset_mass();
        self.model.coupling_scale_forces(&self.weight);
        self.model.coupling_set_passive(&self.weight);
    }

    fn stencils(&self, points: &[[f64; 3]]) -> Vec<Option<Stencil>> {
        let x0 = self.model.initial_positions();
        let boxes: Vec<([f64; 3], [f64; 3])> = self
            .model
            .elements()
            .iter()
            .map(|el| {
                let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for &n in el {
                    for a in 0..3 {
                        lo[a] = lo[a].min(x0[n as usize][a]);
                        hi[a] = hi[a].max(x0[n as usize][a]);
                    }
                }
                (lo, hi)
            })
            .collect();
        points
            .iter()
            .map(|p| {
                for (e, (lo, hi)) in boxes.iter().enumerate() {
                    let tol = 1e-9 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(hi[2] - lo[2]);
                    if (0..3).any(|a| p[a] < lo[a] - tol || p[a] > hi[a] + tol) {
                        continue;
                    }
                    let el = self.model.elements()[e];
                    let xe: [[f64; 3]; 8] = std::array::from_fn(|k| x0[el[k] as usize]);
                    if let Some(xi) = invert(&xe, p) {
                        return Some(Stencil {
                            nodes: el,
                            weights: shape(xi),
                        });
                    }
                }
                None
            })
            .collect()
    }

    fn sample(&self, nodes: &[u32]) -> (Vec<f64>, Vec<f64>) {
        let v = self.model.velocities();
        let vel = nodes.iter().flat_map(|&n| v[n as usize]).collect();
        (vel, self.model.coupling_node_temperature(nodes))
    }

    fn add_slave_inertia(&mut self, nodes: &[u32], mass: &[f64], _heat_capacity: &[f64]) {
        // Heat goes into the FE elements (temperatures are element values),
        // so the slaved heat capacity is not added.
        for (k, &n) in nodes.iter().enumerate() {
            self.slave_mass[n as usize] += mass[k];
        }
        self.reset_mass();
    }

    fn set_window_load(&mut self, nodes: &[u32], force: &[f64]) {
        self.load_nodes = nodes.to_vec();
        self.load = force.to_vec();
    }

    fn apply_correction(&mut self, nodes: &[u32], impulse: &[f64], heat: &[f64]) {
        let m = self.model.node_mass();
        let dv: Vec<f64> = nodes
            .iter()
            .enumerate()
            .flat_map(|(k, &n)| {
                let mn = m[n as usize];
                [0, 1, 2].map(|a| impulse[3 * k + a] / mn)
            })
            .collect();
        self.model.coupling_add_velocity(nodes, &dv);
        // The FE puts a node's heat into its live elements in equal shares;
        // book the shares of weight-0 elements (their e_int is not counted).
        let st = self.model.element_states();
        for (k, &n) in nodes.iter().enumerate() {
            if heat[k] == 0.0 {
                continue;
            }
            let live = |e: &&u32| st[**e as usize].status != micro::hex::element::Status::Eroded;
            let around = &self.node_elems[n as usize];
            let n_live = around.iter().filter(live).count();
            let n_shell = around
                .iter()
                .filter(live)
                .filter(|&&e| self.weight[e as usize] == 0.0)
                .count();
            self.heat_in += heat[k];
            self.heat_in_shell += heat[k] * n_shell as f64 / n_live.max(1) as f64;
        }
        self.model.coupling_add_heat(nodes, heat);
    }

    fn positions(&self, nodes: &[u32]) -> Vec<f64> {
        let x = self.model.positions();
        nodes.iter().flat_map(|&n| x[n as usize]).collect()
    }
}

impl HexParent {
    /// The FE model's checkpoint arrays (named `prefix` + the model's
    /// name) and the weighted hourglass work, into `b`. The masses (own
    /// weights + slaves) and the scaled element forces are model state and
    /// go with it; weights and slave masses come from the rebuilt scene.
    pub fn save_state(&self, prefix: &str, b: &mut micro::StateBlob) -> Result<(), String> {
        let m = self.model.save_state()?;
        for (n, v) in m.f64s {
            b.put_f64(&format!("{prefix}{n}"), v);
        }
        for (n, v) in m.u64s {
            b.put_u64(&format!("{prefix}{n}"), v);
        }
        b.put_f64(&format!("{prefix}coupling.hourglass"), vec![self.hourglass]);
        b.put_f64(
            &format!("{prefix}coupling.heat"),
            vec![self.heat_in, self.heat_in_shell],
        );
        b.put_f64(
            &format!("{prefix}coupling.contact_fix"),
            vec![self.contact_fix],
        );
        Ok(())
    }

    /// Restore what [`save_state`](Self::save_state) wrote into a parent
    /// built from the same case.
    pub fn restore_state(&mut self, prefix: &str, b: &micro::StateBlob) -> Result<(), String> {
        let hg = b.f64(&format!("{prefix}coupling.hourglass"), 1)?[0];
        let heat = b.f64(&format!("{prefix}coupling.heat"), 2)?.to_vec();
        let fix = b.f64(&format!("{prefix}coupling.contact_fix"), 1)?[0];
        let mut m = micro::StateBlob::default();
        for (n, v) in &b.f64s {
            if let Some(k) = n.strip_prefix(prefix) {
                if !k.starts_with("coupling.") {
                    m.put_f64(k, v.clone());
                }
            }
        }
        for (n, v) in &b.u64s {
            if let Some(k) = n.strip_prefix(prefix) {
                m.put_u64(k, v.clone());
            }
        }
        self.model.restore_state(&m)?;
        self.hourglass = hg;
        self.contact_fix = fix;
        self.heat_in = heat[0];
        self.heat_in_shell = heat[1];
        Ok(())
    }
}
