//! The explicit axisymmetric model: central differences, lumped mass,
//! one-point quads, gather assembly (bitwise identical for any thread count).
//!
//! One step, from (x^n, v^{n-1/2}, f^n):
//! 1. non-reflecting forces at x^n (serial, small);
//! 2. node pass: v^{n+1/2}, x^{n+1}, constraints, then kinematic contact at
//!    the predicted x^{n+1} (see `contact`), walls and prescribed velocities,
//!    each booking its work exactly (dt_avg f · v_avg);
//! 3. element pass (parallel): rates at x^{n+1/2}, `update_point`, forces at
//!    x^{n+1}, hourglass, element dt;
//! 4. checks (nothing is committed on failure), erosion, gather, commit.

use super::conduction::{self, AxiGeometry, Conduction, ConductionSpec, ConductionStats};
use super::contact::{detect, resolve, ContactPair, ContactScratch, Surface};
use super::element::{
    bulk_viscosity_lanes, char_length, char_length_lanes, element_dt, element_dt_lanes, geometry,
    geometry_lanes, hourglass_coefficient_lanes, hourglass_gamma_lanes, hourglass_velocity_lanes,
    mass_weights, rates_lanes, stress_forces_lanes, viscosity_length_lanes, GeomLanes,
};
use super::mesh::{boundary_edges, AxiMesh};
use crate::hex::element::Lanes;
use crate::model::{CellKind, EnergyAccount, FeModel, Fields, Params, StateBlob, StepError};
use materials::point::{
    update_axi_elastic_lanes, update_point_axi, AxiInput, AxiLanes, PointCache, PreparedMaterial,
};
use materials::{Material, PointState, Strength};
use rayon::prelude::*;

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;
const CHUNK_E: usize = 512;
const CHUNK_N: usize = 1024;
const FIX_R: u8 = 1;
const FIX_Z: u8 = 2;
/// Bit of `fix` for a node of the non-reflecting boundary: only these have
/// a non-zero `f_ext` (contact is kinematic), so only these read it.
const DAMPED: u8 = 4;

/// One body: its material, initial velocity (v_r, v_z) and temperature.
#[derive(Debug, Clone)]
pub struct BodySpec {
    pub name: String,
    pub material: Material,
    pub velocity: [f64; 2],
    pub temperature: f64,
}

/// A straight line of the (r, z) plane: `R(r0)` is r = r0, `Z(z0)` is z = z0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Line {
    R(f64),
    Z(f64),
}

impl Line {
    fn contains(&self, p: [f64; 2], tol: f64) -> bool {
        match *self {
            Line::R(r) => (p[0] - r).abs() <= tol,
            Line::Z(z) => (p[1] - z).abs() <= tol,
        }
    }
}

/// Rigid, frictionless, unilateral wall at z = `z`: nodes stay at z ≥ `z`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidWall {
    pub z: f64,
}

/// Nodes driven at `velocity` (v_r, v_z) while t < `until_time`.
#[derive(Debug, Clone, PartialEq)]
pub struct PrescribedVelocity {
    pub nodes: Vec<u32>,
    pub velocity: [f64; 2],
    pub until_time: f64,
}

/// Everything needed to build an [`AxiModel`].
#[derive(Debug, Clone)]
pub struct AxiModelSpec {
    pub mesh: AxiMesh,
    /// Body index of each element.
    pub elem_body: Vec<u32>,
    pub bodies: Vec<BodySpec>,
    /// Nodes with both velocity components held at zero.
    pub fixed_nodes: Vec<u32>,
    pub rigid_walls: Vec<RigidWall>,
    /// Rollers: `Line::Z` holds v_z = 0, `Line::R` holds v_r = 0 on the line.
    pub symmetry: Vec<Line>,
    /// Boundary edges on these lines get Lysmer tractions ρ c_p v_n, ρ c_s v_t.
    pub non_reflecting: Vec<Line>,
    pub prescribed: Vec<PrescribedVelocity>,
    /// Pairs of body indices in frictionless kinematic contact.
    pub contact_pairs: Vec<(u32, u32)>,
    pub params: Params,
    /// Implicit heat conduction within each body (None: adiabatic).
    pub conduction: Option<ConductionSpec>,
}

impl AxiModelSpec {
    /// A spec with one body per mesh part, no boundary conditions, default params.
    pub fn new(parts: &[AxiMesh], bodies: Vec<BodySpec>) -> Self {
        assert_eq!(parts.len(), bodies.len());
        let (mesh, elem_body) = AxiMesh::merge(parts);
        AxiModelSpec {
            mesh,
            elem_body,
            bodies,
            fixed_nodes: vec![],
            rigid_walls: vec![],
            symmetry: vec![],
            non_reflecting: vec![],
            prescribed: vec![],
            contact_pairs: vec![],
            params: Params::default(),
            conduction: None,
        }
    }
}

/// Per-element state carried between steps. Two cache lines exactly
/// (aligned), so that the element pass writes whole new states with
/// streaming stores: no read-for-ownership of lines it overwrites anyway.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
pub(super) struct ElemState {
    pub(super) pt: PointState,
    /// Volume per radian.
    vol: f64,
    /// Sound speed at the last update (at its density m/V and energy).
    c: f64,
    /// Stable dt of the last step (before the safety factor; infinite for
    /// an element that does not set the step), s.
    dt: f64,
}

const _: () = assert!(std::mem::size_of::<ElemState>() == 128);

/// One element's nodal forces `[corner][r, z]` (stress + hourglass, per
/// radian): one cache line (aligned), written whole with streaming stores.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
struct ElemForce([[f64; 2]; 4]);

impl ElemForce {
    const ZERO: ElemForce = ElemForce([[0.0; 2]; 4]);

    /// All forces as one list of nodal vectors (entry `4 e + corner`).
    fn flat(f: &[ElemForce]) -> &[[f64; 2]] {
        const { assert!(std::mem::size_of::<ElemForce>() == 64) };
        // SAFETY: ElemForce is repr(C) around 8 doubles with no padding
        // (64 bytes, its alignment), so the blocks are 4 · len [f64; 2].
        unsafe { std::slice::from_raw_parts(f.as_ptr().cast(), 4 * f.len()) }
    }
}

impl ElemState {
    const ZERO: ElemState = ElemState {
        pt: PointState {
            s: [0.0; 6],
            p: 0.0,
            eps_p: 0.0,
            eps_dot_p: 0.0,
            temp: 0.0,
            damage: 0.0,
            e_int: 0.0,
            yield_stress: 0.0,
        },
        vol: 0.0,
        c: 0.0,
        dt: 0.0,
    };
}

/// Floats per element in a checkpoint: deviator (6), p, εp, ε̇p, T, D, E, σy,
/// V, c, and the (ρ, E) at which c was evaluated.
const ELEM_STATE_LEN: usize = 17;

const FLAG_INVERTED: u8 = 1;
const FLAG_NONFINITE: u8 = 2;
const FLAG_FAILED: u8 = 3;

#[derive(Debug, Clone, Copy)]
struct ElemPartial {
    dt_min: f64,
    dt_arg: usize,
    hg_power: f64,
    internal: f64,
    /// Lowest flagged element in the chunk (usize::MAX: none).
    first_flag: usize,
}

impl Default for ElemPartial {
    fn default() -> Self {
        ElemPartial {
            dt_min: f64::INFINITY,
            dt_arg: usize::MAX,
            hg_power: 0.0,
            internal: 0.0,
            first_flag: usize::MAX,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct NodePartial {
    kinetic: f64,
    first_bad: Option<usize>,
}

/// The axisymmetric explicit model. All internal quantities are per radian;
/// [`FeModel::energy`] and [`FeModel::fields`] report the full revolution.
pub struct AxiModel {
    elems: Vec<[u32; 4]>,
    elem_body: Vec<u32>,
    bodies: Vec<BodySpec>,
    /// Each body's material with its update constants computed once.
    prepared: Vec<PreparedMaterial>,
    node_body: Vec<u32>,
    csr_start: Vec<u32>,
    /// Entries `4 e + local` of the elements around each node, in element order.
    csr_entry: Vec<u32>,
    x0: Vec<[f64; 2]>,
    x: Vec<[f64; 2]>,
    v: Vec<[f64; 2]>,
    x_new: Vec<[f64; 2]>,
    v_new: Vec<[f64; 2]>,
    mass: Vec<f64>,
    /// `FIX_R`, `FIX_Z` (held directions) and `DAMPED` bits.
    fix: Vec<u8>,
    on_axis: Vec<bool>,
    /// Non-reflecting boundary forces (zero elsewhere).
    f_ext: Vec<[f64; 2]>,
    node_contact: Vec<bool>,
    st: Vec<ElemState>,
    st_new: Vec<ElemState>,
    /// What the last element pass found wrong with each element (`FLAG_*`, 0: nothing).
    eflag: Vec<u8>,
    /// Element nodal forces (stress + hourglass), per radian, at x^{n+1}.
    eforce: Vec<ElemForce>,
    emass: Vec<f64>,
    /// Each element's contribution to its nodes' lumped masses.
    node_mass_share: Vec<[f64; 4]>,
    vol0: Vec<f64>,
    eroded: Vec<bool>,
    walls: Vec<RigidWall>,
    prescribed: Vec<PrescribedVelocity>,
    /// (node, [c_rr, c_rz, c_zz]) damping of the non-reflecting boundary, per radian.
    dampers: Vec<(u32, [f64; 3])>,
    pairs: Vec<ContactPair>,
    surfaces: Vec<Surface>,
    surfaces_dirty: bool,
    scratch: ContactScratch,
    /// Derived per-element strength terms (see `materials::point::PointCache`).
    caches: Vec<PointCache>,
    epart: Vec<ElemPartial>,
    npart: Vec<NodePartial>,
    params: Params,
    time: f64,
    steps: u64,
    dt_prev: f64,
    dt_next: f64,
    dt0: f64,
    /// Per radian.
    account: EnergyAccount,
    eroded_mass: f64,
    /// Wall time spent in (external forces, node pass, element pass, gather), s.
    phase_time: [f64; 4],
    conduction: Option<Conduction>,
}

impl AxiModel {
    pub fn new(spec: AxiModelSpec) -> Result<AxiModel, String> {
        let AxiModelSpec {
            mesh,
            elem_body,
            bodies,
            fixed_nodes,
            rigid_walls,
            symmetry,
            non_reflecting,
            prescribed,
            contact_pairs,
            params,
            conduction,
        } = spec;
        mesh.check()?;
        let (nn, ne) = (mesh.nodes.len(), mesh.elems.len());
        if elem_body.len() != ne {
            return Err(format!(
                "elem_body has {} entries for {ne} elements",
                elem_body.len()
            ));
        }
        if let Some(&b) = elem_body.iter().find(|&&b| b as usize >= bodies.len()) {
            return Err(format!("element body {b} but only {} bodies", bodies.len()));
        }
        let x0 = mesh.nodes.clone();
        let elems = mesh.elems.clone();
        // Node adjacency (CSR), in element order: the fixed gather order.
        let mut count = vec![0u32; nn + 1];
        for q in &elems {
            for &n in q {
                count[n as usize + 1] += 1;
            }
        }
        for i in 0..nn {
            count[i + 1] += count[i];
        }
        let csr_start = count.clone();
        let mut fill = count;
        let mut csr_entry = vec![0u32; csr_start[nn] as usize];
        for (e, q) in elems.iter().enumerate() {
            for (a, &n) in q.iter().enumerate() {
                csr_entry[fill[n as usize] as usize] = (4 * e + a) as u32;
                fill[n as usize] += 1;
            }
        }
        let mut node_body = vec![u32::MAX; nn];
        for (e, q) in elems.iter().enumerate() {
            for &n in q {
                node_body[n as usize] = elem_body[e];
            }
        }
        if let Some(n) = node_body.iter().position(|&b| b == u32::MAX) {
            return Err(format!("node {n} belongs to no element"));
        }
        // Elements: mass, initial state, sound speed.
        let mut mass = vec![0.0; nn];
        let mut st = Vec::with_capacity(ne);
        let mut emass = Vec::with_capacity(ne);
        let mut node_mass_share = Vec::with_capacity(ne);
        let mut vol0 = Vec::with_capacity(ne);
        let mut dt_min = f64::INFINITY;
        for (e, q) in elems.iter().enumerate() {
            let body = &bodies[elem_body[e] as usize];
            let mat = &body.material;
            let xe = q.map(|i| x0[i as usize]);
            let g = geometry(&xe);
            let m = mat.density * g.vol;
            let w = mass_weights(&xe);
            let share = w.map(|wa| wa / g.vol * m);
            for (a, &n) in q.iter().enumerate() {
                mass[n as usize] += share[a];
            }
            node_mass_share.push(share);
            let c = mat.wave_speed(mat.density, 0.0);
            dt_min = dt_min.min(element_dt(
                params.bulk_q_linear,
                params.bulk_q_quadratic,
                c,
                char_length(&xe, g.area),
                0.0,
            ));
            st.push(ElemState {
                pt: PointState::new(body.temperature),
                vol: g.vol,
                c,
                dt: f64::INFINITY,
            });
            emass.push(m);
            vol0.push(g.vol);
        }
        let size = mesh
            .nodes
            .iter()
            .fold(0.0_f64, |s, p| s.max(p[0].abs()).max(p[1].abs()));
        let tol = 1e-9 * size.max(1e-300);
        let on_axis: Vec<bool> = x0.iter().map(|p| p[0].abs() <= tol).collect();
        let mut fix = vec![0u8; nn];
        for (i, p) in x0.iter().enumerate() {
            if on_axis[i] {
                fix[i] |= FIX_R;
            }
            for l in &symmetry {
                if l.contains(*p, tol) {
                    fix[i] |= match l {
                        Line::R(_) => FIX_R,
                        Line::Z(_) => FIX_Z,
                    };
                }
            }
        }
        for &n in &fixed_nodes {
            fix[n as usize] = FIX_R | FIX_Z;
        }
        let mut v: Vec<[f64; 2]> = (0..nn)
            .map(|i| bodies[node_body[i] as usize].velocity)
            .collect();
        for (i, vi) in v.iter_mut().enumerate() {
            if fix[i] & FIX_R != 0 {
                vi[0] = 0.0;
            }
            if fix[i] & FIX_Z != 0 {
                vi[1] = 0.0;
            }
        }
        // Non-reflecting boundary: lumped Lysmer dampers, ∫ N_a r ds weights
        // (consistent with the volume gradient and the mass lumping).
        let mut damp = vec![[0.0; 3]; nn];
        for (seg, e) in boundary_edges(&elems, |_| true) {
            let (pa, pb) = (x0[seg[0] as usize], x0[seg[1] as usize]);
            if !non_reflecting
                .iter()
                .any(|l| l.contains(pa, tol) && l.contains(pb, tol))
            {
                continue;
            }
            let mat = &bodies[elem_body[e as usize] as usize].material;
            let rho = mat.density;
            let cp = mat.wave_speed(rho, 0.0);
            let cs = match mat.strength {
                Strength::Hydrodynamic => 0.0,
                _ => (mat.elastic.shear / rho).sqrt(),
            };
            let t = [pb[0] - pa[0], pb[1] - pa[1]];
            let l = (t[0] * t[0] + t[1] * t[1]).sqrt();
            let nrm = [t[1] / l, -t[0] / l];
            let (zn, zt) = (rho * cp, rho * cs);
            let c = [
                zn * nrm[0] * nrm[0] + zt * (1.0 - nrm[0] * nrm[0]),
                (zn - zt) * nrm[0] * nrm[1],
                zn * nrm[1] * nrm[1] + zt * (1.0 - nrm[1] * nrm[1]),
            ];
            let w = [
                l * (2.0 * pa[0] + pb[0]) / 6.0,
                l * (pa[0] + 2.0 * pb[0]) / 6.0,
            ];
            for (k, &n) in seg.iter().enumerate() {
                for j in 0..3 {
                    damp[n as usize][j] += w[k] * c[j];
                }
            }
        }
        let dampers: Vec<(u32, [f64; 3])> = damp
            .iter()
            .enumerate()
            .filter(|(_, c)| c.iter().any(|&x| x != 0.0))
            .map(|(i, c)| (i as u32, *c))
            .collect();
        for &(n, _) in &dampers {
            fix[n as usize] |= DAMPED;
        }
        let pairs = contact_pairs
            .iter()
            .map(|&(a, b)| ContactPair {
                body_a: a,
                body_b: b,
            })
            .collect();
        let initial_ke: f64 = (0..nn)
            .map(|i| 0.5 * mass[i] * (v[i][0] * v[i][0] + v[i][1] * v[i][1]))
            .sum();
        let account = EnergyAccount {
            kinetic: initial_ke,
            initial: initial_ke,
            ..Default::default()
        };
        let dt_next = params.dt_safety * dt_min;
        let materials: Vec<&Material> = bodies.iter().map(|b| &b.material).collect();
        let conduction = conduction
            .map(|c| conduction::build(c, &elems, &elem_body, &materials, &emass))
            .transpose()?;
        let mut model = AxiModel {
            node_body,
            csr_start,
            csr_entry,
            x: x0.clone(),
            x_new: x0.clone(),
            v_new: v.clone(),
            v,
            x0,
            mass,
            fix,
            on_axis,
            f_ext: vec![[0.0; 2]; nn],
            node_contact: vec![false; nn],
            st_new: st.clone(),
            st,
            eflag: vec![0; ne],
            eforce: vec![ElemForce::default(); ne],
            emass,
            node_mass_share,
            vol0,
            eroded: vec![false; ne],
            walls: rigid_walls,
            prescribed,
            dampers,
            pairs,
            surfaces: vec![],
            surfaces_dirty: true,
            scratch: ContactScratch::default(),
            caches: vec![PointCache::default(); ne],
            epart: vec![ElemPartial::default(); ne.div_ceil(CHUNK_E)],
            npart: vec![NodePartial::default(); nn.div_ceil(CHUNK_N)],
            params,
            time: 0.0,
            steps: 0,
            dt_prev: 0.0,
            dt_next,
            dt0: dt_next,
            account,
            eroded_mass: 0.0,
            phase_time: [0.0; 4],
            conduction,
            prepared: bodies
                .iter()
                .map(|b| PreparedMaterial::new(&b.material))
                .collect(),
            elems,
            elem_body,
            bodies,
        };
        model.rebuild_surfaces();
        Ok(model)
    }

    fn rebuild_surfaces(&mut self) {
        if !self.surfaces_dirty {
            return;
        }
        self.surfaces = (0..self.bodies.len() as u32)
            .map(|b| {
                if self.pairs.iter().any(|p| p.body_a == b || p.body_b == b) {
                    Surface::build(&self.elems, &self.x0, &self.on_axis, |e| {
                        self.elem_body[e] == b && !self.eroded[e]
                    })
                } else {
                    Surface::default()
                }
            })
            .collect();
        self.surfaces_dirty = false;
    }

    /// Mass removed with eroded elements, kg (full revolution).
    pub fn eroded_mass(&self) -> f64 {
        TWO_PI * self.eroded_mass
    }

    /// Accumulated wall time of the step phases: external forces (contact,
    /// boundaries), node pass (with the force gather), element pass, checks
    /// and erosion; seconds.
    pub fn phase_times(&self) -> [f64; 4] {
        self.phase_time
    }

    /// Current node positions (r, z).
    pub fn positions(&self) -> &[[f64; 2]] {
        &self.x
    }

    /// Current node velocities (v_r, v_z), at the last half step.
    pub fn velocities(&self) -> &[[f64; 2]] {
        &self.v
    }

    /// Contact plus non-reflecting boundary forces of the last step (per radian).
    pub fn external_node_forces(&self) -> &[[f64; 2]] {
        &self.f_ext
    }

    pub fn node_body(&self) -> &[u32] {
        &self.node_body
    }

    pub fn elements(&self) -> &[[u32; 4]] {
        &self.elems
    }

    pub fn elem_body(&self) -> &[u32] {
        &self.elem_body
    }

    /// Material point state of element `e`.
    pub fn point(&self, e: usize) -> &PointState {
        &self.st[e].pt
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Set element `e`'s temperature (e.g. an initial temperature field).
    pub fn set_temperature(&mut self, e: usize, temp: f64) {
        self.st[e].pt.temp = temp;
    }

    /// What heat conduction has done (None: the model is adiabatic).
    pub fn conduction_stats(&self) -> Option<ConductionStats> {
        self.conduction.as_ref().map(|c| c.stats())
    }

    /// Run until `t_end` (or the first error).
    pub fn run_to(&mut self, t_end: f64) -> Result<(), StepError> {
        while self.time < t_end {
            self.step()?;
        }
        Ok(())
    }

    /// Non-reflecting forces at x^n into `f_ext`.
    fn external_forces(&mut self) {
        for &(n, c) in &self.dampers {
            let v = self.v[n as usize];
            let f = &mut self.f_ext[n as usize];
            *f = [-(c[0] * v[0] + c[1] * v[1]), -(c[1] * v[0] + c[2] * v[1])];
        }
    }

    /// Kinematic contact on the predicted x^{n+1}, v^{n+1/2}; returns its
    /// work and the kinetic-energy change it made.
    fn contact(&mut self, dt: f64) -> (f64, f64) {
        for &n in &self.scratch.touched {
            self.node_contact[n as usize] = false;
        }
        self.scratch.clear();
        if self.pairs.is_empty() {
            return (0.0, 0.0);
        }
        self.rebuild_surfaces();
        for p in &self.pairs {
            let (sa, sb) = (
                &self.surfaces[p.body_a as usize],
                &self.surfaces[p.body_b as usize],
            );
            for (s, m) in [(sa, sb), (sb, sa)] {
                detect(
                    s,
                    m,
                    &self.elems,
                    &self.x_new,
                    &self.x,
                    &self.mass,
                    &self.fix,
                    &mut self.scratch,
                );
            }
        }
        let w = resolve(
            &mut self.x_new,
            &mut self.v_new,
            &self.v,
            &self.mass,
            &self.fix,
            dt,
            &mut self.scratch,
        );
        for &n in &self.scratch.touched {
            self.node_contact[n as usize] = true;
        }
        w
    }

    /// Node pass: gathers each node's internal force from the element forces
    /// of the last step (fixed adjacency order), then v^{n+1/2}, x^{n+1}.
    fn node_pass(&mut self, dt: f64, dt_avg: f64) {
        let (x, v, f_ext, mass, fix) = (&self.x, &self.v, &self.f_ext, &self.mass, &self.fix);
        let (start, entry) = (&self.csr_start, &self.csr_entry);
        // Entry 4 e + a is element e's force on its corner a.
        let eforce = ElemForce::flat(&self.eforce);
        self.x_new
            .par_chunks_mut(CHUNK_N)
            .zip(self.v_new.par_chunks_mut(CHUNK_N))
            .zip(self.npart.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((xn, vn), part))| {
                let base = c * CHUNK_N;
                let r = base..base + xn.len();
                let mut ke = 0.0;
                let mut bad = None;
                let old = x[r.clone()].iter().zip(&v[r.clone()]);
                let bounds = start[base..base + xn.len() + 1].windows(2);
                let node = mass[r.clone()].iter().zip(&fix[r]);
                let new = xn.iter_mut().zip(vn.iter_mut());
                for (k, ((((xo, vo), w), (&m, &fx)), (xk, vk))) in
                    old.zip(bounds).zip(node).zip(new).enumerate()
                {
                    let mut u = *vo;
                    if m > 0.0 {
                        let mut fi = [0.0; 2];
                        for &en in &entry[w[0] as usize..w[1] as usize] {
                            // SAFETY: the entries are 4 e + a of elements e
                            // of the mesh, built with `eforce` in `AxiModel::new`.
                            let fe = unsafe { *eforce.get_unchecked(en as usize) };
                            fi[0] += fe[0];
                            fi[1] += fe[1];
                        }
                        // The sum started at +0 is never −0, so adding a zero
                        // f_ext would change nothing: only boundary nodes do.
                        if fx & DAMPED != 0 {
                            let fe = f_ext[base + k];
                            fi = [fi[0] + fe[0], fi[1] + fe[1]];
                        }
                        let inv = dt_avg / m;
                        u[0] += fi[0] * inv;
                        u[1] += fi[1] * inv;
                    }
                    if fx & FIX_R != 0 {
                        u[0] = 0.0;
                    }
                    if fx & FIX_Z != 0 {
                        u[1] = 0.0;
                    }
                    *vk = u;
                    *xk = [xo[0] + dt * u[0], xo[1] + dt * u[1]];
                    ke += 0.5 * m * (u[0] * u[0] + u[1] * u[1]);
                    if bad.is_none() && !(xk[0].is_finite() && xk[1].is_finite()) {
                        bad = Some(base + k);
                    }
                }
                *part = NodePartial {
                    kinetic: ke,
                    first_bad: bad,
                };
            });
    }

    /// Walls and prescribed velocities (serial; they override the node pass).
    /// Returns (work by prescribed velocities, work absorbed by walls, ΔKE).
    fn constraints(&mut self, dt: f64) -> (f64, f64, f64) {
        let mut w_ext = 0.0;
        let mut w_wall = 0.0;
        let mut d_ke = 0.0;
        let t_mid = self.time + 0.5 * dt;
        for pv in &self.prescribed {
            if t_mid >= pv.until_time {
                continue;
            }
            for &n in &pv.nodes {
                let i = n as usize;
                let (old, pred) = (self.v[i], self.v_new[i]);
                let u = pv.velocity;
                let m = self.mass[i];
                w_ext += m
                    * ((u[0] - pred[0]) * 0.5 * (old[0] + u[0])
                        + (u[1] - pred[1]) * 0.5 * (old[1] + u[1]));
                d_ke +=
                    0.5 * m * (u[0] * u[0] + u[1] * u[1] - pred[0] * pred[0] - pred[1] * pred[1]);
                self.v_new[i] = u;
                self.x_new[i] = [self.x[i][0] + dt * u[0], self.x[i][1] + dt * u[1]];
            }
        }
        for w in &self.walls {
            for i in 0..self.x.len() {
                if self.mass[i] <= 0.0 || self.x_new[i][1] >= w.z {
                    continue;
                }
                let (old, pred) = (self.v[i][1], self.v_new[i][1]);
                let u = (w.z - self.x[i][1]) / dt;
                let m = self.mass[i];
                w_wall -= m * (u - pred) * 0.5 * (old + u);
                d_ke += 0.5 * m * (u * u - pred * pred);
                self.v_new[i][1] = u;
                self.x_new[i][1] = w.z;
            }
        }
        (w_ext, w_wall, d_ke)
    }

    fn element_pass(&mut self, dt: f64) {
        let ctx = AxiElemCtx {
            elems: &self.elems,
            x: &self.x,
            xn: &self.x_new,
            vn: &self.v_new,
            st: &self.st,
            emass: &self.emass,
            eroded: &self.eroded,
            vol0: &self.vol0,
            elem_body: &self.elem_body,
            prepared: &self.prepared,
            p: &self.params,
            mass: &self.mass,
            dt,
        };
        let avx2 = crate::hex::solver::lanes_avx2();
        self.st_new
            .par_chunks_mut(CHUNK_E)
            .zip(self.eflag.par_chunks_mut(CHUNK_E))
            .zip(self.eforce.par_chunks_mut(CHUNK_E))
            .zip(self.caches.par_chunks_mut(CHUNK_E))
            .zip(self.epart.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((((stn, flag), fout), cache), part))| {
                let mut chunk = AxiChunk {
                    base: c * CHUNK_E,
                    stn,
                    flag,
                    fout,
                    cache,
                };
                BATCH.with_borrow_mut(|batch| {
                    #[cfg(target_arch = "x86_64")]
                    if avx2 {
                        // SAFETY: the CPU supports AVX2 (checked at run time).
                        *part = unsafe { axi_chunk_avx2(&ctx, &mut chunk, batch) };
                        return;
                    }
                    let _ = avx2;
                    *part = axi_chunk::<AXI_LANES, false>(&ctx, &mut chunk, batch);
                });
            });
    }

    /// Each node's internal force from the element forces, summed in the
    /// node pass's order (for checkpoints).
    fn internal_forces(&self) -> Vec<[f64; 2]> {
        let eforce = ElemForce::flat(&self.eforce);
        self.csr_start
            .windows(2)
            .map(|w| {
                let mut s = [0.0; 2];
                for &en in &self.csr_entry[w[0] as usize..w[1] as usize] {
                    let fe = eforce[en as usize];
                    s[0] += fe[0];
                    s[1] += fe[1];
                }
                s
            })
            .collect()
    }

    /// Remove element `e` (state `st_new`, velocities `v_new`): book its energy and mass.
    /// Returns the kinetic energy removed.
    fn erode(&mut self, e: usize) -> f64 {
        let mut ke = 0.0;
        for (a, &n) in self.elems[e].iter().enumerate() {
            let i = n as usize;
            let u = self.v_new[i];
            let ma = self.node_mass_share[e][a];
            ke += 0.5 * ma * (u[0] * u[0] + u[1] * u[1]);
            self.mass[i] = (self.mass[i] - ma).max(0.0);
            if self.mass[i] < 1e-9 * ma {
                self.mass[i] = 0.0;
            }
        }
        self.account.eroded += ke + self.st_new[e].pt.e_int * self.vol0[e];
        self.eroded_mass += self.emass[e];
        self.eroded[e] = true;
        self.st_new[e].dt = f64::INFINITY;
        self.eflag[e] = 0;
        self.eforce[e] = ElemForce::default();
        self.surfaces_dirty = true;
        ke
    }
}

/// Largest a_h Σ γ²/m · dt the viscous hourglass force may reach (stable below 2).
const HG_RATE_LIMIT: f64 = 0.5;

/// Elements per SIMD block of the element pass.
const AXI_LANES: usize = 4;

/// What the element pass reads.
struct AxiElemCtx<'a> {
    elems: &'a [[u32; 4]],
    x: &'a [[f64; 2]],
    xn: &'a [[f64; 2]],
    vn: &'a [[f64; 2]],
    st: &'a [ElemState],
    emass: &'a [f64],
    eroded: &'a [bool],
    vol0: &'a [f64],
    elem_body: &'a [u32],
    prepared: &'a [PreparedMaterial],
    p: &'a Params,
    mass: &'a [f64],
    dt: f64,
}

/// One chunk's outputs (elements `base..`).
struct AxiChunk<'a> {
    base: usize,
    stn: &'a mut [ElemState],
    flag: &'a mut [u8],
    fout: &'a mut [ElemForce],
    cache: &'a mut [PointCache],
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn axi_chunk_avx2(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    batch: &mut [BlockPrep<AXI_LANES>; BATCH_BLOCKS],
) -> ElemPartial {
    axi_chunk::<AXI_LANES, true>(ctx, ch, batch)
}

/// Blocks per batch of the element pass (see [`axi_chunk`]).
const BATCH_BLOCKS: usize = 8;

thread_local! {
    /// Each worker thread's batch (set up once per thread, not per chunk;
    /// every value a pass reads was written for its block first).
    static BATCH: std::cell::RefCell<[BlockPrep<AXI_LANES>; BATCH_BLOCKS]> =
        const { std::cell::RefCell::new([BlockPrep::EMPTY; BATCH_BLOCKS]) };
}

/// The element pass over one chunk: live elements in blocks of `W`, a batch
/// of [`BATCH_BLOCKS`] blocks at a time through three passes: geometry and
/// kinematics on lanes, the material updates one after another, forces and
/// dt on lanes. Each update is a long chain of dependent operations; run
/// back to back, consecutive updates overlap in the CPU. Sums in element
/// order.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn axi_chunk<const W: usize, const AVX: bool>(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    batch: &mut [BlockPrep<W>; BATCH_BLOCKS],
) -> ElemPartial {
    let mut acc = ElemPartial::default();
    let len = ch.stn.len();
    let mut k = 0;
    loop {
        // Collect up to a batch of live elements.
        let mut nb = 0;
        let mut idx = [0usize; W];
        let mut n = 0;
        while k < len && nb < BATCH_BLOCKS {
            let e = ch.base + k;
            if ctx.eroded[e] {
                put_state::<AVX>(&mut ch.stn[k], &ctx.st[e]);
                ch.flag[k] = 0;
                put_force::<AVX>(&mut ch.fout[k], &ElemForce::ZERO);
            } else {
                idx[n] = k;
                n += 1;
                if n == W {
                    prepare_block::<W, AVX>(ctx, ch.base, &idx, n, &mut batch[nb]);
                    nb += 1;
                    n = 0;
                }
            }
            k += 1;
        }
        if n > 0 {
            // Only at the end of the chunk (a full batch stops the loop with n = 0).
            prepare_block::<W, AVX>(ctx, ch.base, &idx, n, &mut batch[nb]);
            nb += 1;
        }
        if nb == 0 {
            break;
        }
        for b in &mut batch[..nb] {
            update_block::<W, AVX>(ctx, ch, b);
        }
        for b in &mut batch[..nb] {
            finish_block::<W, AVX>(ctx, ch, b, &mut acc);
        }
    }
    #[cfg(target_arch = "x86_64")]
    if AVX {
        // SAFETY: AVX is set only after the run-time AVX2 check.
        unsafe { avx::fence() };
    }
    acc
}

/// `*dst = *src`, with streaming stores when `AVX` (set only on AVX2 CPUs).
#[inline(always)]
fn put_force<const AVX: bool>(dst: &mut ElemForce, src: &ElemForce) {
    #[cfg(target_arch = "x86_64")]
    if AVX {
        // SAFETY: AVX is set only after the run-time AVX2 check.
        unsafe { avx::stream_force(dst, src) };
        return;
    }
    *dst = *src;
}

/// Lane forces `f[corner][r, z]` as one [`ElemForce`] per lane (AVX
/// shuffles when `AVX` and `W` = 4: the same values moved).
#[inline(always)]
fn force_rows<const W: usize, const AVX: bool>(f: &[[Lanes<W>; 2]; 4]) -> [ElemForce; W] {
    #[cfg(target_arch = "x86_64")]
    if AVX && W == 4 {
        // SAFETY: AVX is set only after the run-time AVX2 check.
        return unsafe { avx::force_rows(f) };
    }
    std::array::from_fn(|l| ElemForce(std::array::from_fn(|a| [f[a][0].0[l], f[a][1].0[l]])))
}

/// `*dst = *src`, with streaming stores when `AVX` (set only on AVX2 CPUs).
#[inline(always)]
fn put_state<const AVX: bool>(dst: &mut ElemState, src: &ElemState) {
    #[cfg(target_arch = "x86_64")]
    if AVX {
        // SAFETY: AVX is set only after the run-time AVX2 check.
        unsafe { avx::stream_state(dst, src) };
        return;
    }
    *dst = *src;
}

/// A block of the element pass between its passes.
#[derive(Clone, Copy)]
struct BlockPrep<const W: usize> {
    /// Chunk-local element indices; lanes past `n` repeat lane 0.
    idx: [usize; W],
    n: usize,
    /// End-of-step geometry.
    gn: GeomLanes<W>,
    /// Mid-step area.
    area_mid: Lanes<W>,
    gam: [Lanes<W>; 4],
    qh: [Lanes<W>; 2],
    le: Lanes<W>,
    vol_rate: Lanes<W>,
    /// Σ γ_a²/m_a over the nodes with mass.
    hg_rate: Lanes<W>,
    /// Material input: `[D_rr, D_zz, D_θθ, D_rz]`, W_rz, densities, q.
    d: [Lanes<W>; 4],
    w_rz: Lanes<W>,
    rho_old: Lanes<W>,
    rho_new: Lanes<W>,
    q: Lanes<W>,
    // Filled by the material pass.
    sig: [Lanes<W>; 4],
    c: Lanes<W>,
    failed: [bool; W],
    live: [bool; W],
    /// New states (stored whole into the chunk by the last pass) and flags.
    new: [ElemState; W],
    flag: [u8; W],
}

impl<const W: usize> BlockPrep<W> {
    const EMPTY: Self = {
        let z = Lanes([0.0; W]);
        BlockPrep {
            idx: [0; W],
            n: 0,
            gn: GeomLanes {
                area: z,
                rbar: z,
                vol: z,
                dvol: [[z; 2]; 4],
                br: [z; 4],
                bz: [z; 4],
            },
            area_mid: z,
            gam: [z; 4],
            qh: [z; 2],
            le: z,
            vol_rate: z,
            hg_rate: z,
            d: [z; 4],
            w_rz: z,
            rho_old: z,
            rho_new: z,
            q: z,
            sig: [z; 4],
            c: z,
            failed: [false; W],
            live: [false; W],
            new: [ElemState::ZERO; W],
            flag: [0; W],
        }
    };
}

/// Lanes from a per-lane function.
#[inline(always)]
fn lanes<const W: usize>(f: impl Fn(usize) -> f64) -> Lanes<W> {
    Lanes(std::array::from_fn(f))
}

/// Node coordinates at the start and end of the step and mid-step
/// velocities of a block's corners, `[corner]` lanes.
struct NodeLanes<const W: usize> {
    ro: [Lanes<W>; 4],
    zo: [Lanes<W>; 4],
    re: [Lanes<W>; 4],
    ze: [Lanes<W>; 4],
    vr: [Lanes<W>; 4],
    vz: [Lanes<W>; 4],
}

/// Fill `out` from the node arrays (AVX shuffles when `AVX`, only set on
/// AVX2 CPUs, and `W` = 4).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn gather_nodes<const W: usize, const AVX: bool>(
    ctx: &AxiElemCtx,
    conn: &[&[u32; 4]; W],
) -> NodeLanes<W> {
    #[cfg(target_arch = "x86_64")]
    if AVX && W == 4 {
        // Called through an opaque pointer: inlined, the shuffles' results
        // stop the compiler from packing the lane arithmetic after them (a
        // quarter more instructions per element).
        let gather: unsafe fn(&AxiElemCtx, &[&[u32; 4]; W], *mut NodeLanes<W>) =
            std::hint::black_box(avx::gather_nodes::<W>);
        let mut out = std::mem::MaybeUninit::<NodeLanes<W>>::uninit();
        // SAFETY: AVX is set only after the run-time AVX2 check; the gather
        // writes every value of `out`.
        return unsafe {
            gather(ctx, conn, out.as_mut_ptr());
            out.assume_init()
        };
    }
    let zero = Lanes::<W>::splat(0.0);
    let mut out = NodeLanes {
        ro: [zero; 4],
        zo: [zero; 4],
        re: [zero; 4],
        ze: [zero; 4],
        vr: [zero; 4],
        vz: [zero; 4],
    };
    for l in 0..W {
        for a in 0..4 {
            let i = conn[l][a] as usize;
            let (xo, xe, ve) = (ctx.x[i], ctx.xn[i], ctx.vn[i]);
            out.ro[a].0[l] = xo[0];
            out.zo[a].0[l] = xo[1];
            out.re[a].0[l] = xe[0];
            out.ze[a].0[l] = xe[1];
            out.vr[a].0[l] = ve[0];
            out.vz[a].0[l] = ve[1];
        }
    }
    out
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{AxiElemCtx, ElemForce, ElemState, Lanes, NodeLanes};
    use std::arch::x86_64::*;

    /// [`super::force_rows`] for `W` = 4: per pair of corners, r and z
    /// unpacked into (r, z) pairs of lanes 0, 2 and 1, 3, then the 128-bit
    /// halves of the two corners joined.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn force_rows<const W: usize>(f: &[[Lanes<W>; 2]; 4]) -> [ElemForce; W] {
        assert!(W == 4);
        let mut out = std::mem::MaybeUninit::<[ElemForce; W]>::uninit();
        let dst = out.as_mut_ptr() as *mut f64;
        let ld = |v: &Lanes<W>| {
            // SAFETY: Lanes<4> is 4 contiguous doubles (repr transparent).
            unsafe { _mm256_loadu_pd(v.0.as_ptr()) }
        };
        for half in 0..2 {
            let (a, b) = (2 * half, 2 * half + 1);
            // (r0 z0 r2 z2) and (r1 z1 r3 z3) of corners a and b.
            let a02 = _mm256_unpacklo_pd(ld(&f[a][0]), ld(&f[a][1]));
            let a13 = _mm256_unpackhi_pd(ld(&f[a][0]), ld(&f[a][1]));
            let b02 = _mm256_unpacklo_pd(ld(&f[b][0]), ld(&f[b][1]));
            let b13 = _mm256_unpackhi_pd(ld(&f[b][0]), ld(&f[b][1]));
            let lane = [
                _mm256_permute2f128_pd(a02, b02, 0x20),
                _mm256_permute2f128_pd(a13, b13, 0x20),
                _mm256_permute2f128_pd(a02, b02, 0x31),
                _mm256_permute2f128_pd(a13, b13, 0x31),
            ];
            for (l, v) in lane.into_iter().enumerate() {
                // SAFETY: lane l's corners a, b are doubles 8 l + 4 half ..+4.
                unsafe { _mm256_storeu_pd(dst.add(8 * l + 4 * half), v) };
            }
        }
        // SAFETY: all 4 × 8 doubles were stored above.
        unsafe { out.assume_init() }
    }

    /// `*dst = *src` with streaming stores (one whole line).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn stream_force(dst: &mut ElemForce, src: &ElemForce) {
        let d = dst as *mut ElemForce as *mut f64;
        let s = src as *const ElemForce as *const f64;
        for g in 0..2 {
            // SAFETY: both are 64 bytes; d is 64-byte aligned (repr align).
            unsafe { _mm256_stream_pd(d.add(4 * g), _mm256_loadu_pd(s.add(4 * g))) };
        }
    }

    /// `*dst = *src` with streaming stores: the two lines are written whole
    /// without being read first. The chunk kernel fences (`fence`) before
    /// another thread may read `dst`.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn stream_state(dst: &mut ElemState, src: &ElemState) {
        let d = dst as *mut ElemState as *mut f64;
        let s = src as *const ElemState as *const f64;
        for g in 0..4 {
            // SAFETY: both are 128 bytes; d is 64-byte aligned (repr align).
            unsafe { _mm256_stream_pd(d.add(4 * g), _mm256_loadu_pd(s.add(4 * g))) };
        }
    }

    /// Orders this thread's streaming stores before its later stores (the
    /// signal that hands the data to another thread).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn fence() {
        _mm_sfence();
    }

    /// [`super::gather_nodes`] for `W` = 4: each node's (r, z) is one
    /// 16-byte load; lanes 0 and 2 share a register, 1 and 3 another, and
    /// one unpack each gives the r and the z lanes in order.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn gather_nodes<const W: usize>(
        ctx: &AxiElemCtx,
        conn: &[&[u32; 4]; W],
        out: *mut NodeLanes<W>,
    ) {
        assert!(W == 4);
        let split = |nodes: &[[f64; 2]], a: usize, r: *mut Lanes<W>, z: *mut Lanes<W>| {
            // SAFETY: every connectivity entry is a node index (checked by
            // `AxiMesh::check` when the model was built).
            let p: [&[f64; 2]; 4] =
                std::array::from_fn(|l| unsafe { nodes.get_unchecked(conn[l][a] as usize) });
            // SAFETY: each p[l] is valid for 2 doubles, each lane set for 4.
            unsafe {
                let even = _mm256_loadu2_m128d(p[2].as_ptr(), p[0].as_ptr());
                let odd = _mm256_loadu2_m128d(p[3].as_ptr(), p[1].as_ptr());
                _mm256_storeu_pd(r.cast::<f64>(), _mm256_unpacklo_pd(even, odd));
                _mm256_storeu_pd(z.cast::<f64>(), _mm256_unpackhi_pd(even, odd));
            }
        };
        // SAFETY: `out` is valid for writes (uninitialised: raw places only).
        unsafe {
            for a in 0..4 {
                let o = &raw mut *out;
                split(ctx.x, a, &raw mut (*o).ro[a], &raw mut (*o).zo[a]);
                split(ctx.xn, a, &raw mut (*o).re[a], &raw mut (*o).ze[a]);
                split(ctx.vn, a, &raw mut (*o).vr[a], &raw mut (*o).vz[a]);
            }
        }
    }
}

/// Geometry (mid-step and end), rates, hourglass vectors, densities and the
/// bulk viscosity of elements `base + idx[..n]`, on lanes (each lane
/// bitwise the lone-element arithmetic).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn prepare_block<const W: usize, const AVX: bool>(
    ctx: &AxiElemCtx,
    base: usize,
    idx: &[usize; W],
    n: usize,
    b: &mut BlockPrep<W>,
) {
    let p = ctx.p;
    let elem = |l: usize| base + idx[if l < n { l } else { 0 }];
    let conn: [&[u32; 4]; W] = std::array::from_fn(|l| &ctx.elems[elem(l)]);
    let nodes = gather_nodes::<W, AVX>(ctx, &conn);
    let NodeLanes {
        ro,
        zo,
        re,
        ze,
        vr,
        vz,
    } = nodes;
    let rm: [Lanes<W>; 4] = std::array::from_fn(|a| 0.5 * (ro[a] + re[a]));
    let zm: [Lanes<W>; 4] = std::array::from_fn(|a| 0.5 * (zo[a] + ze[a]));
    let gm = geometry_lanes(&rm, &zm);
    // Straight into the block (not built aside and copied).
    b.gn = geometry_lanes(&re, &ze);
    let gn = &b.gn;
    let (d, w_rz) = rates_lanes(&gm, &vr, &vz);
    let vol_rate = d[0] + d[1] + d[2];
    let gam = hourglass_gamma_lanes(gn, &re, &ze);
    let le = char_length_lanes(&re, &ze, gn.area);
    b.idx = std::array::from_fn(|l| idx[if l < n { l } else { 0 }]);
    b.n = n;
    b.qh = hourglass_velocity_lanes(&gam, &vr, &vz);
    // Per-lane scalars on lanes (lanes past `n` repeat lane 0; their values
    // are never used): each lane the lone-element operations in order.
    let old: [&ElemState; W] = std::array::from_fn(|l| &ctx.st[elem(l)]);
    let emass = lanes(|l| ctx.emass[elem(l)]);
    b.rho_old = emass / lanes(|l| old[l].vol);
    let rho_new = emass / gn.vol;
    b.rho_new = rho_new;
    // √A, or for a sliver a few thicknesses (see `viscosity_length`).
    let l_q = viscosity_length_lanes(gn.area, le);
    b.q = bulk_viscosity_lanes(
        p.bulk_q_linear,
        p.bulk_q_quadratic,
        rho_new,
        lanes(|l| old[l].c),
        l_q,
        vol_rate,
    );
    // The decay rate of the hourglass modes per unit a_h (see
    // `finish_block`): Σ γ_a²/m_a over the nodes with mass (a skipped node
    // adds −0, which changes no sum).
    let mut rate = Lanes::<W>::splat(-0.0);
    for a in 0..4 {
        // SAFETY: every connectivity entry is a node index (checked by
        // `AxiMesh::check` when the model was built).
        let m = lanes(|l| unsafe { *ctx.mass.get_unchecked(conn[l][a] as usize) });
        let t = gam[a] * gam[a] / m;
        rate = rate + lanes(|l| if m.0[l] > 0.0 { t.0[l] } else { -0.0 });
    }
    b.hg_rate = rate;
    b.area_mid = gm.area;
    b.gam = gam;
    b.le = le;
    b.vol_rate = vol_rate;
    b.d = d;
    b.w_rz = w_rz;
}

/// The material updates of a block, lane by lane: new states, stresses
/// with the viscosity, sound speeds. An inverted element is flagged and
/// keeps its state.
#[inline(always)]
fn update_block<const W: usize, const AVX: bool>(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    b: &mut BlockPrep<W>,
) {
    if b.n == W && elastic_block(ctx, ch, b, AVX) {
        return;
    }
    let (gn, dt) = (&b.gn, ctx.dt);
    for l in 0..b.n {
        let k = b.idx[l];
        let e = ch.base + k;
        let old = &ctx.st[e];
        b.live[l] = false;
        if !(gn.area.0[l] > 0.0 && gn.rbar.0[l] > 0.0 && b.area_mid.0[l] > 0.0) {
            b.flag[l] = if gn.area.0[l].is_finite() {
                FLAG_INVERTED
            } else {
                FLAG_NONFINITE
            };
            b.new[l] = ElemState {
                vol: gn.vol.0[l],
                dt: f64::INFINITY,
                ..*old
            };
            continue;
        }
        let q = b.q.0[l];
        let rho_new = b.rho_new.0[l];
        // The update works on local copies (registers, not the output
        // record it would otherwise re-read right after writing).
        let mut pt = old.pt;
        let mut cache = ch.cache[k];
        // The cached update needs no powf on the elastic path and returns the
        // sound speed from the EOS evaluation it made anyway.
        let (outcome, c) = update_point_axi(
            &ctx.prepared[ctx.elem_body[e] as usize],
            &mut pt,
            &AxiInput {
                d: [b.d[0].0[l], b.d[1].0[l], b.d[2].0[l], b.d[3].0[l]],
                w_rz: b.w_rz.0[l],
                dt,
                rho_old: b.rho_old.0[l],
                rho_new,
                q,
            },
            &mut cache,
        );
        ch.cache[k] = cache;
        b.new[l] = ElemState {
            pt,
            vol: gn.vol.0[l],
            // The sound speed comes with the update: no need to hold a stale one.
            c,
            // Set by `finish_block`.
            dt: f64::INFINITY,
        };
        let s = pt.stress();
        b.sig[0].0[l] = s[0] - q;
        b.sig[1].0[l] = s[1] - q;
        b.sig[2].0[l] = s[2] - q;
        b.sig[3].0[l] = s[3];
        b.c.0[l] = c;
        b.failed[l] = outcome.failed;
        b.live[l] = true;
    }
}

/// [`update_block_elastic`] out of line (the chunk kernel stays small enough
/// to keep its own lane arithmetic packed), with AVX2 when `avx`.
#[inline(always)]
fn elastic_block<const W: usize>(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    b: &mut BlockPrep<W>,
    avx: bool,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: `avx` is set only after the run-time AVX2 check.
        return unsafe { update_block_elastic_avx2(ctx, ch, b) };
    }
    let _ = avx;
    update_block_elastic_plain(ctx, ch, b)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
unsafe fn update_block_elastic_avx2<const W: usize>(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    b: &mut BlockPrep<W>,
) -> bool {
    update_block_elastic(ctx, ch, b)
}

#[inline(never)]
fn update_block_elastic_plain<const W: usize>(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    b: &mut BlockPrep<W>,
) -> bool {
    update_block_elastic(ctx, ch, b)
}

/// The material updates of a full block of one body on lanes, when every
/// element is sound and stays elastic (see
/// `materials::point::update_axi_elastic_lanes`): bitwise the lane-by-lane
/// updates. Returns false, with nothing written, otherwise.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn update_block_elastic<const W: usize>(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    b: &mut BlockPrep<W>,
) -> bool {
    let gn = &b.gn;
    if b.n != W {
        return false;
    }
    let e0 = ch.base + b.idx[0];
    let body = ctx.elem_body[e0];
    let mut ok = true;
    for l in 0..W {
        let e = ch.base + b.idx[l];
        ok &= ctx.elem_body[e] == body
            && gn.area.0[l] > 0.0
            && gn.rbar.0[l] > 0.0
            && b.area_mid.0[l] > 0.0;
    }
    if !ok {
        return false;
    }
    let mut pts: [PointState; W] = std::array::from_fn(|l| ctx.st[ch.base + b.idx[l]].pt);
    let caches: [PointCache; W] = std::array::from_fn(|l| ch.cache[b.idx[l]]);
    let inp = AxiLanes {
        d: b.d.map(|d| d.0),
        w_rz: b.w_rz.0,
        dt: ctx.dt,
        rho_old: b.rho_old.0,
        rho_new: b.rho_new.0,
        q: b.q.0,
    };
    let Some(c) = update_axi_elastic_lanes(&ctx.prepared[body as usize], &mut pts, &caches, &inp)
    else {
        return false;
    };
    for l in 0..W {
        let pt = &pts[l];
        b.new[l] = ElemState {
            pt: *pt,
            vol: gn.vol.0[l],
            c: c[l],
            dt: f64::INFINITY,
        };
        let q = b.q.0[l];
        b.sig[0].0[l] = (pt.s[0] - pt.p) - q;
        b.sig[1].0[l] = (pt.s[1] - pt.p) - q;
        b.sig[2].0[l] = (pt.s[2] - pt.p) - q;
        b.sig[3].0[l] = pt.s[3];
        b.c.0[l] = c[l];
        b.failed[l] = pt.damage >= 1.0;
        b.live[l] = true;
    }
    true
}

/// Forces (stress and hourglass), dt, the finiteness probe and the sums of
/// a block.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn finish_block<const W: usize, const AVX: bool>(
    ctx: &AxiElemCtx,
    ch: &mut AxiChunk,
    b: &mut BlockPrep<W>,
    acc: &mut ElemPartial,
) {
    let (p, dt, gn) = (ctx.p, ctx.dt, &b.gn);
    let ah = hourglass_coefficient_lanes(p.hourglass, b.rho_new, b.c, gn.area, gn.rbar);
    // The viscous hourglass force is explicit: its mode decays at the rate
    // a_h Σ γ_a²/m_a, and central differences are stable only while that
    // rate times dt stays below 2. A distorted element (large γ) or a light
    // corner node can push it past, and the mode then grows each step. Hold
    // the damping at the explicit limit (with a margin) instead.
    let dt_l = Lanes::splat(dt);
    let (over, cap) = (
        ah * b.hg_rate * dt_l,
        Lanes::splat(HG_RATE_LIMIT) / (b.hg_rate * dt_l),
    );
    let n = b.n;
    let ah_l = lanes::<W>(|l| match () {
        _ if l >= n => 0.0,
        _ if over.0[l] > HG_RATE_LIMIT => cap.0[l],
        _ => ah.0[l],
    });
    let (gam, qh) = (&b.gam, &b.qh);
    let mut f = stress_forces_lanes(gn, &b.sig);
    for a in 0..4 {
        let g = ah_l * gam[a];
        f[a][0] = f[a][0] - g * qh[0];
        f[a][1] = f[a][1] - g * qh[1];
    }
    let hg_power = ah_l * (qh[0] * qh[0] + qh[1] * qh[1]);
    let dt_e = element_dt_lanes(p.bulk_q_linear, p.bulk_q_quadratic, b.c, b.le, b.vol_rate);
    // Each lane's force sum for the probe, in the order of a sum over the
    // element's 8 values (`Iterator::sum` folds from the empty sum).
    let mut fsum = Lanes::<W>::splat(std::iter::empty::<f64>().sum());
    for fa in &f {
        fsum = fsum + fa[0];
        fsum = fsum + fa[1];
    }
    let rows = force_rows::<W, AVX>(&f);
    for l in 0..b.n {
        let k = b.idx[l];
        let e = ch.base + k;
        // An inverted element (not live) keeps its flag, dt = ∞, no power
        // and no forces.
        let mut power = 0.0;
        let mut force = &ElemForce::ZERO;
        let st = &mut b.new[l];
        if b.live[l] {
            let mut flag = 0;
            st.dt = dt_e.0[l];
            power = hg_power.0[l];
            // One sum catches any NaN or infinity among the checked values.
            let probe = st.pt.p + st.pt.e_int + st.pt.s.iter().sum::<f64>() + st.dt + fsum.0[l];
            if !probe.is_finite() {
                flag = FLAG_NONFINITE;
                st.dt = f64::INFINITY;
                power = 0.0;
            } else {
                force = &rows[l];
                if b.failed[l] && p.erosion {
                    flag = FLAG_FAILED;
                }
            }
            b.flag[l] = flag;
        }
        put_force::<AVX>(&mut ch.fout[k], force);
        // Every live element (inverted ones too) in element order.
        if b.flag[l] != 0 && acc.first_flag == usize::MAX {
            acc.first_flag = e;
        }
        if st.dt < acc.dt_min {
            acc.dt_min = st.dt;
            acc.dt_arg = e;
        }
        acc.hg_power += power;
        acc.internal += st.pt.e_int * ctx.vol0[e];
        ch.flag[k] = b.flag[l];
        put_state::<AVX>(&mut ch.stn[k], st);
    }
}

impl FeModel for AxiModel {
    fn time(&self) -> f64 {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn stable_dt(&self) -> f64 {
        self.dt_next
    }

    fn step(&mut self) -> Result<(), StepError> {
        let dt = self.dt_next;
        let dt_avg = 0.5 * (self.dt_prev + dt);
        let t_new = self.time + dt;
        let clock = std::time::Instant::now();
        self.external_forces();
        let t1 = clock.elapsed().as_secs_f64();
        self.node_pass(dt, dt_avg);
        let t2 = clock.elapsed().as_secs_f64();
        if let Some(n) = self.npart.iter().find_map(|p| p.first_bad) {
            return Err(StepError::NonFiniteNode {
                node: n,
                time: t_new,
                cause: "position or velocity is not finite".into(),
            });
        }
        let (w_contact, d_ke_contact) = self.contact(dt);
        let (w_ext, w_wall, d_ke) = self.constraints(dt);
        let d_ke = d_ke + d_ke_contact;
        // Work of the non-reflecting forces, dt_avg f · v_avg.
        let w_damp: f64 = self
            .dampers
            .iter()
            .map(|&(n, _)| {
                let i = n as usize;
                let (f, a, b) = (self.f_ext[i], self.v[i], self.v_new[i]);
                dt_avg * 0.5 * (f[0] * (a[0] + b[0]) + f[1] * (a[1] + b[1]))
            })
            .sum();

        let t3 = clock.elapsed().as_secs_f64();
        self.element_pass(dt);
        let t4 = clock.elapsed().as_secs_f64();
        let mut dt_min = f64::INFINITY;
        let mut dt_arg = 0;
        let mut hg_power = 0.0;
        let mut internal = 0.0;
        let mut first_flag = usize::MAX;
        for p in &self.epart {
            if p.dt_min < dt_min {
                dt_min = p.dt_min;
                dt_arg = p.dt_arg;
            }
            hg_power += p.hg_power;
            internal += p.internal;
            first_flag = first_flag.min(p.first_flag);
        }
        // Failures: stop (nothing committed) or erode.
        let mut to_erode: Vec<(usize, bool)> = Vec::new();
        if first_flag != usize::MAX {
            for e in first_flag..self.elems.len() {
                let flag = self.eflag[e];
                if flag == 0 {
                    continue;
                }
                let bad = flag == FLAG_INVERTED || flag == FLAG_NONFINITE;
                if bad && !self.params.erode_on_failure {
                    let cause = if flag == FLAG_INVERTED {
                        "non-positive area or centroid radius at the end of the step"
                    } else {
                        "stress, energy or force is not finite"
                    };
                    return Err(if flag == FLAG_INVERTED {
                        StepError::InvertedElement {
                            element: e,
                            time: t_new,
                            volume: TWO_PI * self.st_new[e].vol,
                            cause: cause.into(),
                        }
                    } else {
                        StepError::NonFiniteElement {
                            element: e,
                            time: t_new,
                            cause: cause.into(),
                        }
                    });
                }
                to_erode.push((e, bad));
            }
        }
        if !to_erode.is_empty() {
            // Recompute dt without the eroded elements.
            let eroding: Vec<usize> = to_erode.iter().map(|t| t.0).collect();
            dt_min = f64::INFINITY;
            for (e, s) in self.st_new.iter().enumerate() {
                if s.dt < dt_min && !self.eroded[e] && eroding.binary_search(&e).is_err() {
                    dt_min = s.dt;
                    dt_arg = e;
                }
            }
        }
        let dt_next = self.params.dt_safety * dt_min;
        if (dt_next.is_nan() || dt_next < self.params.dt_collapse_ratio * self.dt0)
            && self.live_elements() > to_erode.len()
        {
            return Err(StepError::DtCollapse {
                element: dt_arg,
                time: t_new,
                dt: dt_next,
                dt0: self.dt0,
                cause: "element stable time step fell below the collapse ratio".into(),
            });
        }
        // Commit.
        let eroding_any = !to_erode.is_empty();
        let mut kinetic: f64 = self.npart.iter().map(|p| p.kinetic).sum::<f64>() + d_ke;
        for (e, bad) in to_erode {
            if bad {
                // Keep the last good state for output and booking.
                self.st_new[e] = self.st[e];
            }
            kinetic -= self.erode(e);
        }
        if eroding_any {
            // A failed element's partial sum may be non-finite: recount serially.
            internal = (0..self.elems.len())
                .filter(|&e| !self.eroded[e])
                .map(|e| self.st_new[e].pt.e_int * self.vol0[e])
                .sum();
        }
        let t5 = clock.elapsed().as_secs_f64();
        self.phase_time[0] += t1 + (t3 - t2);
        self.phase_time[1] += t2 - t1;
        self.phase_time[2] += t4 - t3;
        self.phase_time[3] += t5 - t4;
        std::mem::swap(&mut self.x, &mut self.x_new);
        std::mem::swap(&mut self.v, &mut self.v_new);
        std::mem::swap(&mut self.st, &mut self.st_new);
        self.time = t_new;
        self.steps += 1;
        self.dt_prev = dt;
        self.dt_next = dt_next;
        let a = &mut self.account;
        a.kinetic = kinetic;
        a.internal = internal;
        a.hourglass += dt * hg_power;
        a.contact -= w_contact;
        a.boundary += w_wall - w_damp;
        a.external_work += w_ext;
        if let Some(c) = self.conduction.as_mut() {
            let geometry = AxiGeometry {
                x: &self.x,
                elems: &self.elems,
            };
            let eroded = &self.eroded;
            let dead = |e: usize, _: &ElemState| eroded[e];
            a.internal += c.after_step(dt, t_new, dead, &geometry, &self.vol0, &mut self.st)?;
        }
        Ok(())
    }

    fn energy(&self) -> EnergyAccount {
        let a = &self.account;
        EnergyAccount {
            kinetic: TWO_PI * a.kinetic,
            internal: TWO_PI * a.internal,
            hourglass: TWO_PI * a.hourglass,
            contact: TWO_PI * a.contact,
            eroded: TWO_PI * a.eroded,
            boundary: TWO_PI * a.boundary,
            external_work: TWO_PI * a.external_work,
            initial: TWO_PI * a.initial,
        }
    }

    fn fields(&self) -> Fields {
        let ne = self.elems.len();
        let mut f = Fields {
            time: self.time,
            step: self.steps,
            kind: Some(CellKind::AxiQuad4),
            coords0: self.x0.iter().map(|p| [p[0], p[1], 0.0]).collect(),
            coords: self.x.iter().map(|p| [p[0], p[1], 0.0]).collect(),
            velocity: self.v.iter().map(|p| [p[0], p[1], 0.0]).collect(),
            node_mass: self.mass.iter().map(|m| TWO_PI * m).collect(),
            node_body: self.node_body.clone(),
            node_contact: self.node_contact.clone(),
            cells: self
                .elems
                .iter()
                .map(|q| [q[0], q[1], q[2], q[3], 0, 0, 0, 0])
                .collect(),
            cell_body: self.elem_body.clone(),
            eroded: self.eroded.clone(),
            ..Default::default()
        };
        f.eps_p.reserve(ne);
        for s in &self.st {
            f.eps_p.push(s.pt.eps_p);
            f.temperature.push(s.pt.temp);
            f.damage.push(s.pt.damage);
            f.pressure.push(s.pt.p);
            f.von_mises.push(s.pt.von_mises());
            f.volume.push(TWO_PI * s.vol);
        }
        f
    }

    fn save_state(&self) -> Result<StateBlob, String> {
        let mut b = StateBlob::default();
        let flat = |v: &[[f64; 2]]| v.iter().flatten().copied().collect::<Vec<f64>>();
        b.put_f64("axi.x", flat(&self.x));
        b.put_f64("axi.v", flat(&self.v));
        b.put_f64("axi.f_int", flat(&self.internal_forces()));
        b.put_f64("axi.mass", self.mass.clone());
        let mut el = Vec::with_capacity(ELEM_STATE_LEN * self.st.len());
        for (s, &m) in self.st.iter().zip(&self.emass) {
            el.extend_from_slice(&s.pt.to_values());
            // The last two are the (ρ, E) of `c`, kept for the format (they
            // are not read back: the model no longer stores them).
            el.extend_from_slice(&[s.vol, s.c, m / s.vol, s.pt.e_int]);
        }
        b.put_f64("axi.elements", el);
        let a = &self.account;
        b.put_f64(
            "axi.scalars",
            vec![
                self.time,
                self.dt_prev,
                self.dt_next,
                self.dt0,
                self.eroded_mass,
                a.kinetic,
                a.internal,
                a.hourglass,
                a.contact,
                a.eroded,
                a.boundary,
                a.external_work,
                a.initial,
            ],
        );
        b.put_u64("axi.steps", vec![self.steps]);
        if let Some(c) = &self.conduction {
            let (since, elapsed) = c.clock();
            b.put_u64("axi.conduction_steps", vec![since as u64]);
            b.put_f64("axi.conduction_time", vec![elapsed]);
        }
        b.put_u64(
            "axi.eroded",
            self.eroded.iter().map(|&e| e as u64).collect(),
        );
        Ok(b)
    }

    fn restore_state(&mut self, b: &StateBlob) -> Result<(), String> {
        let (nn, ne) = (self.x.len(), self.elems.len());
        let pairs = |v: &[f64]| v.chunks_exact(2).map(|c| [c[0], c[1]]).collect::<Vec<_>>();
        let x = pairs(b.f64("axi.x", 2 * nn)?);
        let v = pairs(b.f64("axi.v", 2 * nn)?);
        let f_int = pairs(b.f64("axi.f_int", 2 * nn)?);
        let mass = b.f64("axi.mass", nn)?.to_vec();
        let el = b.f64("axi.elements", ELEM_STATE_LEN * ne)?;
        let sc = b.f64("axi.scalars", 13)?;
        let steps = b.u64("axi.steps", 1)?[0];
        let eroded: Vec<bool> = b.u64("axi.eroded", ne)?.iter().map(|&e| e != 0).collect();
        if let Some(c) = self.conduction.as_mut() {
            let since = b.u64("axi.conduction_steps", 1)?[0] as u32;
            c.set_clock(since, b.f64("axi.conduction_time", 1)?[0]);
        }
        for (s, c) in self.st.iter_mut().zip(el.chunks_exact(ELEM_STATE_LEN)) {
            s.pt = PointState::from_values(c);
            s.vol = c[13];
            s.c = c[14];
        }
        self.x = x;
        self.v = v;
        self.mass = mass;
        self.eroded = eroded;
        self.time = sc[0];
        self.dt_prev = sc[1];
        self.dt_next = sc[2];
        self.dt0 = sc[3];
        self.eroded_mass = sc[4];
        self.account = EnergyAccount {
            kinetic: sc[5],
            internal: sc[6],
            hourglass: sc[7],
            contact: sc[8],
            eroded: sc[9],
            boundary: sc[10],
            external_work: sc[11],
            initial: sc[12],
        };
        self.steps = steps;
        // The next node pass gathers the element forces: each node's saved
        // force sits in its first adjacency entry, zeros elsewhere, so the
        // gather sums it back bitwise (x + 0 = x; a gathered sum is never −0).
        self.eforce
            .iter_mut()
            .for_each(|f| *f = ElemForce::default());
        for (n, f) in f_int.iter().enumerate() {
            let (a, b) = (self.csr_start[n] as usize, self.csr_start[n + 1] as usize);
            if a < b {
                let en = self.csr_entry[a] as usize;
                self.eforce[en / 4].0[en % 4] = *f;
            }
        }
        for f in &mut self.f_ext {
            *f = [0.0; 2];
        }
        self.scratch.touched.clear();
        self.caches
            .iter_mut()
            .for_each(|c| *c = PointCache::default());
        self.node_contact.iter_mut().for_each(|c| *c = false);
        self.surfaces_dirty = true;
        Ok(())
    }

    fn live_elements(&self) -> usize {
        self.eroded.iter().filter(|&&e| !e).count()
    }
}
