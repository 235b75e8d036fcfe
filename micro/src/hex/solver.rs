//! The explicit hex model: central differences with lumped mass.
//!
//! One step, from (x^n, v^{n−½}, element forces f^n):
//! 1. contact forces at x^n;
//! 2. node phase: gather element forces per node (fixed-order adjacency),
//!    v^{n+½} = v^{n−½} + Δt_avg f/m (Lysmer dashpots taken implicitly),
//!    kinematic constraints, x^{n+1};
//! 3. element phase (parallel): strain rate at the mid-step geometry,
//!    `materials::update_point`, forces at x^{n+1} into per-element buffers;
//! 4. checks, erosion, energy account, commit (buffers are swapped, so an
//!    error leaves the model at the last good step).
//!
//! The energy account lives at the half step t − Δt/2, where the velocities
//! are: kinetic energy from v^{n+½}, internal energy and hourglass work as
//! the mean of the two neighbouring full steps, and every other force's work
//! booked as f·(v^{n−½} + v^{n+½})/2·Δt_avg, which makes the kinetic energy
//! balance exact for contact, boundaries and constraints.

use materials::point::PreparedMaterial;
use materials::{Material, PointState, Strength};
use rayon::prelude::*;
use std::mem::MaybeUninit;

use crate::hex::conduction::{self, Conduction, ConductionSpec, ConductionStats, HexGeometry};
use crate::hex::contact::{Contact, ContactInput, ContactState};
use crate::hex::element::{
    gather_lanes, initial_dt, update_block, BlockInput, BlockOut, ElemParams, ElemState,
    ForceBlock, ForceVec, Lanes, Status,
};
use crate::hex::mesh::{face_neighbours, HexMesh};
use crate::model::{CellKind, EnergyAccount, FeModel, Fields, Params, StateBlob, StepError};

#[path = "checkpoint.rs"]
mod checkpoint;
#[path = "coupling_hooks.rs"]
mod coupling_hooks;

/// A body: a set of elements with one material and initial state.
#[derive(Debug, Clone)]
pub struct BodySpec {
    pub name: String,
    pub material: Material,
    pub velocity: [f64; 3],
    /// Initial temperature, K.
    pub temperature: f64,
}

/// Symmetry (roller) plane `x[axis] = coord`: nodes on it keep `v[axis] = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetryPlane {
    pub axis: usize,
    pub coord: f64,
}

/// Frictionless unilateral rigid wall: nodes stay on the side where
/// `(x[axis] − coord)·normal_sign ≥ 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidWall {
    pub axis: usize,
    pub coord: f64,
    pub normal_sign: f64,
}

/// Nodes driven at a fixed velocity while t < `until`.
#[derive(Debug, Clone, PartialEq)]
pub struct PrescribedVelocity {
    pub nodes: Vec<u32>,
    pub velocity: [f64; 3],
    pub until: f64,
}

/// Everything needed to build a [`HexModel`].
#[derive(Debug, Clone)]
pub struct HexModelSpec {
    pub mesh: HexMesh,
    /// Body index of each element.
    pub elem_body: Vec<u32>,
    pub bodies: Vec<BodySpec>,
    pub symmetry: Vec<SymmetryPlane>,
    /// Nodes held fixed.
    pub fixed: Vec<u32>,
    pub rigid_walls: Vec<RigidWall>,
    /// Boundary quads with viscous (Lysmer) tractions.
    pub non_reflecting: Vec<[u32; 4]>,
    pub prescribed_velocity: Vec<PrescribedVelocity>,
    /// Body pairs in contact.
    pub contact: Vec<(u32, u32)>,
    pub params: Params,
    /// Implicit heat conduction within each body (None: adiabatic).
    pub conduction: Option<ConductionSpec>,
}

impl HexModelSpec {
    /// A spec with no boundary conditions and default parameters.
    pub fn new(mesh: HexMesh, elem_body: Vec<u32>, bodies: Vec<BodySpec>) -> Self {
        HexModelSpec {
            mesh,
            elem_body,
            bodies,
            symmetry: Vec::new(),
            fixed: Vec::new(),
            rigid_walls: Vec::new(),
            non_reflecting: Vec::new(),
            prescribed_velocity: Vec::new(),
            contact: Vec::new(),
            params: Params::default(),
            conduction: None,
        }
    }
}

/// Lysmer dashpots lumped at a node: the symmetric damping matrix
/// `C = Σ_faces A/4 (ρc_p n nᵀ + ρc_s (I − n nᵀ))` in Voigt order.
#[derive(Debug, Clone, Copy)]
struct Dashpot {
    c: [f64; 6],
}

/// Per-chunk sums of the node phase.
#[derive(Debug, Clone, Copy, Default)]
struct NodeSums {
    kinetic: f64,
    external: f64,
    wall: f64,
    absorbed: f64,
    vmax: f64,
    bad: Option<(usize, &'static str)>,
}

/// Per-chunk sums of the element phase.
#[derive(Debug, Clone, Copy)]
struct ElemSums {
    internal: f64,
    hourglass: f64,
    dt: f64,
    dt_elem: usize,
    /// Some element of the chunk failed, inverted or went non-finite.
    flagged: bool,
}

impl ElemSums {
    const EMPTY: ElemSums = ElemSums {
        internal: 0.0,
        hourglass: 0.0,
        dt: f64::INFINITY,
        dt_elem: 0,
        flagged: false,
    };

    /// Adds a live element's energies and dt (the one summation order used
    /// both in the element phase and after erosion). A passive element
    /// (`mask`, see [`MASK_PASSIVE`]) has no say in the dt.
    #[inline]
    fn add(&mut self, e: usize, st: &ElemState, vol0: f64, mask: u8) {
        self.internal += st.pt.e_int * vol0;
        self.hourglass += st.hg_work;
        if st.dt < self.dt && mask & MASK_PASSIVE == 0 {
            self.dt = st.dt;
            self.dt_elem = e;
        }
    }
}

const CHUNK: usize = 1024;
const NONE: u32 = u32::MAX;

/// Element mask bit: the element carries no load (a coupled model's energy
/// weight 0, its force scaled to nothing): its dt limits nothing, and when
/// it inverts, goes non-finite or (with erosion on) fails, it is retired,
/// not eroded and not an error.
pub const MASK_PASSIVE: u8 = 1;
/// Element mask bit: retired (a passive element that failed): no longer
/// evaluated, no force, no dt, no checks, its energy out of the sums
/// (booked as eroded when retired). Unlike erosion, its nodes stay live and
/// its faces stay in the contact surfaces.
pub const MASK_RETIRED: u8 = 2;
/// Element mask bit, with [`MASK_RETIRED`]: retired when its damage reached
/// 1 (otherwise it inverted or went non-finite).
pub const MASK_RETIRED_FAILED: u8 = 4;

pub struct HexModel {
    // Elements.
    conn: Vec<[u32; 8]>,
    elem_body: Vec<u32>,
    mats: Vec<Material>,
    /// Each body's material with its update constants computed once.
    prepared: Vec<PreparedMaterial>,
    vol0: Vec<f64>,
    elems: Vec<ElemState>,
    elems_next: Vec<ElemState>,
    /// Σ_I 1/m_I over each element's nodes (the hourglass cap).
    inv_mass: Vec<f64>,
    forces: ForceVec,
    forces_next: ForceVec,
    neighbours: Vec<[u32; 6]>,
    live: usize,
    /// Per-element mask bits ([`MASK_PASSIVE`], [`MASK_RETIRED`]); all 0
    /// unless a coupled model sets them.
    mask: Vec<u8>,
    /// Retired elements, and the internal energy they held (booked as
    /// eroded when retired), J.
    retired: usize,
    retired_energy: f64,
    // Nodes.
    adj_start: Vec<u32>,
    adj: Vec<u32>,
    x0: Vec<[f64; 3]>,
    x: Vec<[f64; 3]>,
    v: Vec<[f64; 3]>,
    x_next: Vec<[f64; 3]>,
    v_next: Vec<[f64; 3]>,
    mass: Vec<f64>,
    node_body: Vec<u32>,
    live_count: Vec<u32>,
    /// Bit a set: velocity component a held at zero.
    fix_mask: Vec<u8>,
    presc_of: Vec<u32>,
    prescribed: Vec<PrescribedVelocity>,
    walls: Vec<RigidWall>,
    symmetry: Vec<SymmetryPlane>,
    sym_tol: f64,
    dashpot_of: Vec<u32>,
    dashpots: Vec<Dashpot>,
    f_ext: Vec<[f64; 3]>,
    node_contact: Vec<bool>,
    /// Clear all of `f_ext` and `node_contact` before the next contact pass
    /// (after a restore); otherwise only the last step's hits are cleared.
    contact_clear_all: bool,
    contact: Contact,
    conduction: Option<Conduction>,
    // Control.
    params: Params,
    eparams: ElemParams,
    time: f64,
    steps: u64,
    dt_next: f64,
    dt_elem: usize,
    dt_prev: f64,
    dt0: f64,
    energy: EnergyAccount,
    eroded_mass: f64,
    /// Internal energy and hourglass work at the last full step, J.
    internal_full: f64,
    hourglass_full: f64,
    /// Wall time spent in contact, node phase, element phase, and the rest
    /// (checks, erosion, sums, surface and candidate rebuilds), s.
    phase_seconds: [f64; 4],
    node_sums: Vec<NodeSums>,
    elem_sums: Vec<ElemSums>,
    bad: Vec<usize>,
}

impl HexModel {
    pub fn new(spec: HexModelSpec) -> Result<Self, String> {
        let mesh = &spec.mesh;
        let ne = mesh.elems.len();
        let nn = mesh.nodes.len();
        if spec.elem_body.len() != ne {
            return Err(format!(
                "elem_body has {} entries for {ne} elements",
                spec.elem_body.len()
            ));
        }
        if let Some(&b) = spec
            .elem_body
            .iter()
            .find(|&&b| b as usize >= spec.bodies.len())
        {
            return Err(format!("body id {b} but only {} bodies", spec.bodies.len()));
        }
        // The element kernel's gathers rely on this (unchecked indexing).
        if let Some(e) = mesh
            .elems
            .iter()
            .position(|el| el.iter().any(|&n| n as usize >= nn))
        {
            return Err(format!("element {e} names a node beyond the {nn} nodes"));
        }
        mesh.check_jacobians()?;
        let mats: Vec<Material> = spec.bodies.iter().map(|b| b.material.clone()).collect();
        let mut vol0 = vec![0.0; ne];
        let mut elems = vec![ElemState::default(); ne];
        let mut mass = vec![0.0; nn];
        let mut momentum = vec![[0.0; 3]; nn];
        let mut node_body = vec![NONE; nn];
        let mut live_count = vec![0u32; nn];
        for e in 0..ne {
            let body = spec.elem_body[e] as usize;
            let mat = &mats[body];
            let x = mesh.element_coords(e);
            let (vol, c, dt) = initial_dt(mat, &x);
            vol0[e] = vol;
            elems[e] = ElemState {
                pt: PointState::new(spec.bodies[body].temperature),
                vol,
                c,
                dt,
                ..Default::default()
            };
            let m = mat.density * vol / 8.0;
            for &n in &mesh.elems[e] {
                let n = n as usize;
                mass[n] += m;
                for a in 0..3 {
                    momentum[n][a] += m * spec.bodies[body].velocity[a];
                }
                if node_body[n] == NONE {
                    node_body[n] = body as u32;
                }
                live_count[n] += 1;
            }
        }
        // Node velocity: mass-weighted mean of its bodies' velocities.
        let mut v: Vec<[f64; 3]> = (0..nn)
            .map(|n| {
                if mass[n] > 0.0 {
                    momentum[n].map(|p| p / mass[n])
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        // Node → (element, local) adjacency, elements in increasing order.
        let mut adj_start = vec![0u32; nn + 1];
        for el in &mesh.elems {
            for &n in el {
                adj_start[n as usize + 1] += 1;
            }
        }
        for i in 0..nn {
            adj_start[i + 1] += adj_start[i];
        }
        let mut fill = adj_start.clone();
        let mut adj = vec![0u32; 8 * ne];
        for (e, el) in mesh.elems.iter().enumerate() {
            for (l, &n) in el.iter().enumerate() {
                adj[fill[n as usize] as usize] = (8 * e + l) as u32;
                fill[n as usize] += 1;
            }
        }
        // Constraints.
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in &mesh.nodes {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let size = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        let sym_tol = 1e-9 * size;
        let mut fix_mask = vec![0u8; nn];
        for s in &spec.symmetry {
            if s.axis > 2 {
                return Err(format!("symmetry axis {} is not 0, 1 or 2", s.axis));
            }
            for n in 0..nn {
                if (mesh.nodes[n][s.axis] - s.coord).abs() <= sym_tol {
                    fix_mask[n] |= 1 << s.axis;
                }
            }
        }
        for &n in &spec.fixed {
            fix_mask[n as usize] = 0b111;
        }
        for n in 0..nn {
            for a in 0..3 {
                if fix_mask[n] & (1 << a) != 0 {
                    v[n][a] = 0.0;
                }
            }
        }
        let mut presc_of = vec![NONE; nn];
        for (i, p) in spec.prescribed_velocity.iter().enumerate() {
            for &n in &p.nodes {
                presc_of[n as usize] = i as u32;
            }
        }
        // Dashpots from the initial geometry (the absorbing faces are far
        // from the impact and barely move).
        let mut dashpot_of = vec![NONE; nn];
        let mut dashpots: Vec<Dashpot> = Vec::new();
        for f in &spec.non_reflecting {
            let mat = &mats[node_body[f[0] as usize] as usize];
            let g = match mat.strength {
                Strength::Hydrodynamic => 0.0,
                _ => mat.elastic.shear,
            };
            let rho = mat.density;
            let (z_p, z_s) = (rho * mat.wave_speed(rho, 0.0), (rho * g).sqrt());
            let p = f.map(|n| mesh.nodes[n as usize]);
            let d1 = [0, 1, 2].map(|c| p[2][c] - p[0][c]);
            let d2 = [0, 1, 2].map(|c| p[3][c] - p[1][c]);
            let an = [
                d1[1] * d2[2] - d1[2] * d2[1],
                d1[2] * d2[0] - d1[0] * d2[2],
                d1[0] * d2[1] - d1[1] * d2[0],
            ];
            let len = (an[0] * an[0] + an[1] * an[1] + an[2] * an[2]).sqrt();
            if len <= 0.0 {
                return Err(format!("non-reflecting face {f:?} has zero area"));
            }
            let n = an.map(|c| c / len);
            let w = 0.125 * len; // A/4 with A = |d1 × d2|/2
            const IJ: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0)];
            let c: [f64; 6] = std::array::from_fn(|k| {
                let (i, j) = IJ[k];
                let delta = if i == j { 1.0 } else { 0.0 };
                w * (z_p * n[i] * n[j] + z_s * (delta - n[i] * n[j]))
            });
            for &node in f {
                let k = &mut dashpot_of[node as usize];
                if *k == NONE {
                    *k = dashpots.len() as u32;
                    dashpots.push(Dashpot { c: [0.0; 6] });
                }
                let d = &mut dashpots[*k as usize].c;
                for q in 0..6 {
                    d[q] += c[q];
                }
            }
        }
        let neighbours = face_neighbours(&mesh.elems);
        let conduction = spec
            .conduction
            .map(|c| conduction::build(c, &mesh.elems, &neighbours, &spec.elem_body, &mats, &vol0))
            .transpose()?;
        let kinetic: f64 = (0..nn)
            .map(|n| 0.5 * mass[n] * (v[n][0] * v[n][0] + v[n][1] * v[n][1] + v[n][2] * v[n][2]))
            .sum();
        let p = spec.params;
        let dt_elem = (0..ne)
            .min_by(|&a, &b| elems[a].dt.total_cmp(&elems[b].dt))
            .unwrap_or(0);
        let dt_next = if ne > 0 {
            p.dt_safety * elems[dt_elem].dt
        } else {
            0.0
        };
        let mut model = HexModel {
            conn: mesh.elems.clone(),
            elem_body: spec.elem_body.clone(),
            prepared: mats.iter().map(PreparedMaterial::new).collect(),
            mats,
            vol0,
            elems_next: elems.clone(),
            inv_mass: Vec::new(),
            elems,
            forces: ForceVec::zeros(ne),
            forces_next: ForceVec::zeros(ne),
            neighbours,
            live: ne,
            mask: vec![0; ne],
            retired: 0,
            retired_energy: 0.0,
            adj_start,
            adj,
            x0: mesh.nodes.clone(),
            x: mesh.nodes.clone(),
            x_next: mesh.nodes.clone(),
            v_next: v.clone(),
            v,
            mass,
            node_body,
            live_count,
            fix_mask,
            presc_of,
            prescribed: spec.prescribed_velocity.clone(),
            walls: spec.rigid_walls.clone(),
            symmetry: spec.symmetry.clone(),
            sym_tol,
            dashpot_of,
            dashpots,
            f_ext: vec![[0.0; 3]; nn],
            node_contact: vec![false; nn],
            contact_clear_all: false,
            contact: Contact::new(spec.contact.clone()),
            conduction,
            params: p,
            eparams: ElemParams {
                q_lin: p.bulk_q_linear,
                q_quad: p.bulk_q_quadratic,
                hourglass: p.hourglass,
            },
            time: 0.0,
            steps: 0,
            dt_next,
            dt_elem,
            dt_prev: 0.0,
            dt0: dt_next,
            energy: EnergyAccount {
                kinetic,
                initial: kinetic,
                ..Default::default()
            },
            eroded_mass: 0.0,
            internal_full: 0.0,
            hourglass_full: 0.0,
            phase_seconds: [0.0; 4],
            node_sums: Vec::new(),
            elem_sums: Vec::new(),
            bad: Vec::new(),
        };
        if model.contact.is_active() {
            model.contact.node_scale = (0..nn)
                .map(|n| {
                    let planes = model
                        .symmetry
                        .iter()
                        .filter(|s| (model.x0[n][s.axis] - s.coord).abs() <= sym_tol)
                        .count();
                    0.5_f64.powi(planes as i32)
                })
                .collect();
        }
        model.refresh_inv_mass();
        model.rebuild_contact_surfaces();
        Ok(model)
    }

    /// Σ_I 1/m_I per element from the node masses (after any mass change).
    fn refresh_inv_mass(&mut self) {
        let mass = &self.mass;
        self.inv_mass = self
            .conn
            .iter()
            .map(|el| el.iter().map(|&n| 1.0 / mass[n as usize]).sum())
            .collect();
    }

    fn rebuild_contact_surfaces(&mut self) {
        let _ = self.contact_surfaces(None);
    }

    /// Rebuild the contact surfaces from the live elements; with `saved`,
    /// take the face data and candidate search of a checkpoint instead.
    fn contact_surfaces(&mut self, saved: Option<&ContactState>) -> Result<(), String> {
        if !self.contact.is_active() {
            return Ok(());
        }
        let bulk: Vec<f64> = self.mats.iter().map(|m| m.elastic.bulk).collect();
        let elems = &self.elems;
        let live = |e: usize| elems[e].status != Status::Eroded;
        let x = &self.x;
        let (sym, tol) = (&self.symmetry, self.sym_tol);
        let on_symmetry = |f: &[u32; 4]| {
            sym.iter().any(|s| {
                f.iter()
                    .all(|&n| (x[n as usize][s.axis] - s.coord).abs() <= tol)
            })
        };
        let inp = ContactInput {
            conn: &self.conn,
            elem_body: &self.elem_body,
            live: &live,
            neighbours: &self.neighbours,
            x,
            bulk: &bulk,
            penalty: self.params.contact_penalty,
            on_symmetry: &on_symmetry,
        };
        match saved {
            None => {
                self.contact.rebuild_surfaces(&inp);
                Ok(())
            }
            Some(st) => self.contact.restore(&inp, st),
        }
    }

    // ---- accessors -------------------------------------------------------

    pub fn positions(&self) -> &[[f64; 3]] {
        &self.x
    }
    pub fn initial_positions(&self) -> &[[f64; 3]] {
        &self.x0
    }
    /// Velocities at the last half step, m/s.
    pub fn velocities(&self) -> &[[f64; 3]] {
        &self.v
    }
    pub fn node_mass(&self) -> &[f64] {
        &self.mass
    }
    pub fn elements(&self) -> &[[u32; 8]] {
        &self.conn
    }
    pub fn element_state(&self, e: usize) -> &ElemState {
        &self.elems[e]
    }
    pub fn element_states(&self) -> &[ElemState] {
        &self.elems
    }
    pub fn element_forces(&self, e: usize) -> &[[f64; 3]; 8] {
        &self.forces[e]
    }
    pub fn element_body(&self) -> &[u32] {
        &self.elem_body
    }
    pub fn initial_volume(&self, e: usize) -> f64 {
        self.vol0[e]
    }
    pub fn params(&self) -> &Params {
        &self.params
    }
    /// Per-element mask bits ([`MASK_PASSIVE`], [`MASK_RETIRED`]).
    pub fn element_mask(&self) -> &[u8] {
        &self.mask
    }
    /// Elements retired so far, and the internal energy they held when
    /// retired (booked as eroded), J.
    pub fn retired(&self) -> (usize, f64) {
        (self.retired, self.retired_energy)
    }
    /// Mass carried by nodes that no live element holds any more, kg.
    pub fn eroded_mass(&self) -> f64 {
        self.eroded_mass
    }
    /// Total momentum of active nodes, kg·m/s.
    pub fn momentum(&self) -> [f64; 3] {
        let mut p = [0.0; 3];
        for n in 0..self.x.len() {
            if self.live_count[n] > 0 {
                for a in 0..3 {
                    p[a] += self.mass[n] * self.v[n][a];
                }
            }
        }
        p
    }
    /// Wall time per phase since construction: contact, nodes, elements,
    /// rest (checks, erosion, sums, rebuilds), s.
    pub fn phase_seconds(&self) -> [f64; 4] {
        self.phase_seconds
    }
    /// Contact candidate rebuilds so far.
    /// What heat conduction has done (None: the model is adiabatic).
    pub fn conduction_stats(&self) -> Option<ConductionStats> {
        self.conduction.as_ref().map(|c| c.stats())
    }

    /// Set the temperature of element `e` (K), internal energy untouched.
    pub fn set_temperature(&mut self, e: usize, temp: f64) {
        self.elems[e].pt.temp = temp;
    }

    pub fn contact_rebuilds(&self) -> u64 {
        self.contact.rebuilds
    }
    /// Contact pairs that began with a penetration offset (found already
    /// behind their face), and the largest such offset (m).
    pub fn contact_initial_pairs(&self) -> (u64, f64) {
        (self.contact.initial_pairs, self.contact.max_initial_offset)
    }
    /// Nodes touched by contact in the last step.
    pub fn contact_nodes(&self) -> usize {
        self.node_contact.iter().filter(|&&c| c).count()
    }
    /// Approximate heap memory of the model, bytes.
    pub fn memory_bytes(&self) -> usize {
        let ne = self.conn.len();
        let nn = self.x.len();
        ne * (std::mem::size_of::<[u32; 8]>()
            + 4
            + 8
            + 2 * std::mem::size_of::<ElemState>()
            + 2 * std::mem::size_of::<ForceBlock>()
            + std::mem::size_of::<[u32; 6]>()
            + 8
            + 8 * 4)
            + nn * (6 * 24 + 8 + 4 + 4 + 1 + 4 + 1 + 4)
    }

    // ---- the step ----------------------------------------------------------

    /// Contact forces at the current positions into `f_ext`.
    fn external_forces(&mut self) {
        if !self.contact.is_active() {
            return;
        }
        if self.contact_clear_all {
            self.f_ext.par_iter_mut().for_each(|f| *f = [0.0; 3]);
            self.node_contact.par_iter_mut().for_each(|c| *c = false);
            self.contact_clear_all = false;
        } else {
            // Only the last step's contact nodes carry forces and flags.
            for h in &self.contact.hits {
                for n in std::iter::once(h.slave).chain(h.masters) {
                    self.f_ext[n as usize] = [0.0; 3];
                    self.node_contact[n as usize] = false;
                }
            }
        }
        self.contact
            .compute(&self.x, &mut self.f_ext, &mut self.node_contact);
    }

    /// Node phase: v^{n+½}, constraints, x^{n+1} into the `_next` buffers.
    fn node_phase(&mut self, dt: f64, dt_avg: f64) {
        let x = &self.x;
        let v = &self.v;
        let mass = &self.mass;
        // Element forces as one flat list: `adj` holds 8 e + local node.
        let forces = ForceBlock::flat(&self.forces);
        let adj = &self.adj;
        let adj_start = &self.adj_start;
        let f_ext = &self.f_ext;
        let node_contact = &self.node_contact;
        let live_count = &self.live_count;
        let fix_mask = &self.fix_mask;
        let presc_of = &self.presc_of;
        let prescribed = &self.prescribed;
        let walls = &self.walls;
        let dashpot_of = &self.dashpot_of;
        let dashpots = &self.dashpots;
        let time = self.time;
        self.x_next
            .par_chunks_mut(CHUNK)
            .zip(self.v_next.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(ci, (xs, vs))| {
                let mut sums = NodeSums::default();
                // max |v|² then one root: sqrt is monotone, so this is max |v|.
                let mut v2max = 0.0_f64;
                // This chunk's nodes (equal lengths let the compiler drop
                // the per-node bounds checks).
                let r = ci * CHUNK..ci * CHUNK + xs.len();
                let (x, v, mass) = (&x[r.clone()], &v[r.clone()], &mass[r.clone()]);
                let (live_count, node_contact) = (&live_count[r.clone()], &node_contact[r.clone()]);
                let (f_ext, fix_mask) = (&f_ext[r.clone()], &fix_mask[r.clone()]);
                let (presc_of, dashpot_of) = (&presc_of[r.clone()], &dashpot_of[r.clone()]);
                let starts = &adj_start[r.start..=r.end];
                let len = xs.len();
                assert!(vs.len() == len && x.len() == len && v.len() == len && mass.len() == len);
                assert!(live_count.len() == len && node_contact.len() == len && f_ext.len() == len);
                assert!(fix_mask.len() == len && presc_of.len() == len && dashpot_of.len() == len);
                for k in 0..len {
                    if live_count[k] == 0 {
                        xs[k] = x[k];
                        vs[k] = [0.0; 3];
                        continue;
                    }
                    // Contact forces sit only on flagged nodes: skip the
                    // 24-byte read elsewhere.
                    let mut f = if node_contact[k] { f_ext[k] } else { [0.0; 3] };
                    for &idx in &adj[starts[k] as usize..starts[k + 1] as usize] {
                        debug_assert!((idx as usize) < forces.len());
                        // SAFETY: `adj` holds 8 e + l for the model's elements
                        // e (built once in `new`), within the 8 · ne entries.
                        let fe = unsafe { forces.get_unchecked(idx as usize) };
                        f[0] += fe[0];
                        f[1] += fe[1];
                        f[2] += fe[2];
                    }
                    let (vo, xo) = (&v[k], &x[k]);
                    let m = mass[k];
                    let h = dt_avg / m;
                    let mut vf = [vo[0] + h * f[0], vo[1] + h * f[1], vo[2] + h * f[2]];
                    if dashpot_of[k] != NONE {
                        // Dashpot force −C v̄ with v̄ the mean of the old and new
                        // velocity (Crank–Nicolson; an explicit dashpot is only
                        // marginally stable at dt ≈ l/c):
                        // (I + Δt_avg C/2m) v = v_free − Δt_avg C v_old/2m.
                        let c = &dashpots[dashpot_of[k] as usize].c;
                        let g = 0.5 * h;
                        let a = [
                            [1.0 + g * c[0], g * c[3], g * c[5]],
                            [g * c[3], 1.0 + g * c[1], g * c[4]],
                            [g * c[5], g * c[4], 1.0 + g * c[2]],
                        ];
                        let cv = |u: &[f64; 3]| {
                            [
                                c[0] * u[0] + c[3] * u[1] + c[5] * u[2],
                                c[3] * u[0] + c[1] * u[1] + c[4] * u[2],
                                c[5] * u[0] + c[4] * u[1] + c[2] * u[2],
                            ]
                        };
                        let cvo = cv(vo);
                        let rhs = [vf[0] - g * cvo[0], vf[1] - g * cvo[1], vf[2] - g * cvo[2]];
                        let vs = solve3(&a, &rhs);
                        let vm = [0, 1, 2].map(|k| 0.5 * (vo[k] + vs[k]));
                        let cvm = cv(&vm);
                        sums.absorbed += (0..3).map(|k| cvm[k] * vm[k] * dt_avg).sum::<f64>();
                        vf = vs;
                    }
                    // Work of a constraint: m (v_c − v_f)·(v + v_c)/2.
                    let work = |vc: &[f64; 3], vf: &[f64; 3]| -> f64 {
                        (0..3)
                            .map(|a| m * (vc[a] - vf[a]) * 0.5 * (vo[a] + vc[a]))
                            .sum()
                    };
                    let mut vc = vf;
                    let mask = fix_mask[k];
                    if presc_of[k] != NONE || mask != 0 {
                        if presc_of[k] != NONE {
                            let p = &prescribed[presc_of[k] as usize];
                            if time < p.until {
                                vc = p.velocity;
                            }
                        }
                        for (a, c) in vc.iter_mut().enumerate() {
                            if mask & (1 << a) != 0 {
                                *c = 0.0;
                            }
                        }
                        sums.external += work(&vc, &vf);
                    }
                    // (Unconstrained, the work is a sum of zeros: adding it
                    // changes nothing, and a non-finite v_f fails the step.)
                    for w in walls {
                        let a = w.axis;
                        let trial = xo[a] + dt * vc[a];
                        if (trial - w.coord) * w.normal_sign < 0.0 {
                            let before = vc;
                            vc[a] = (w.coord - xo[a]) / dt;
                            sums.wall += work(&vc, &before);
                        }
                    }
                    let xnew = [xo[0] + dt * vc[0], xo[1] + dt * vc[1], xo[2] + dt * vc[2]];
                    let v2 = vc[0] * vc[0] + vc[1] * vc[1] + vc[2] * vc[2];
                    if sums.bad.is_none() && !(v2.is_finite() && xnew.iter().all(|c| c.is_finite()))
                    {
                        sums.bad = Some((r.start + k, "velocity or position not finite"));
                    }
                    sums.kinetic += 0.5 * m * v2;
                    v2max = v2max.max(v2);
                    xs[k] = xnew;
                    vs[k] = vc;
                }
                sums.vmax = v2max.sqrt();
                sums
            })
            .collect_into_vec(&mut self.node_sums);
    }

    /// Element phase: new element states and forces into the `_next` buffers,
    /// with per-chunk energy sums, the next dt and a flag for elements that
    /// need attention (so that no second pass over the elements is needed).
    fn element_phase(&mut self, dt: f64) {
        let ctx = ElemCtx {
            x: &self.x_next,
            v: &self.v_next,
            conn: &self.conn,
            mats: &self.mats,
            prepared: &self.prepared,
            body: &self.elem_body,
            vol0: &self.vol0,
            inv_mass: &self.inv_mass,
            mask: &self.mask,
            old: &self.elems,
            prm: &self.eparams,
            dt,
        };
        let avx2 = lanes_avx2();
        // Without mask bits (every run but a coupled one) the kernel reads
        // no mask.
        let masked = self.mask.iter().any(|&m| m != 0);
        self.elems_next
            .par_chunks_mut(CHUNK)
            .zip(self.forces_next.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(ci, (sts, fs))| {
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    // SAFETY: the CPU supports AVX2 (checked at run time).
                    return unsafe {
                        match masked {
                            false => element_chunk_avx2::<false>(&ctx, ci * CHUNK, sts, fs),
                            true => element_chunk_avx2::<true>(&ctx, ci * CHUNK, sts, fs),
                        }
                    };
                }
                let _ = avx2;
                match masked {
                    false => element_chunk::<LANES, false, false>(&ctx, ci * CHUNK, sts, fs),
                    true => element_chunk::<LANES, false, true>(&ctx, ci * CHUNK, sts, fs),
                }
            })
            .collect_into_vec(&mut self.elem_sums);
    }

    /// Delete element `e` from the next state; book its energy and that of
    /// nodes it leaves orphaned. Returns the kinetic energy removed.
    fn erode(&mut self, e: usize, use_old_state: bool) -> f64 {
        let st = if use_old_state {
            self.elems[e]
        } else {
            self.elems_next[e]
        };
        // The account lives at the half step: the element leaves with the
        // mean of its old and new energy, and the old energy leaves the
        // full-step internal sum.
        let e_old = self.elems[e].pt.e_int * self.vol0[e];
        self.energy.eroded += 0.5 * (e_old + st.pt.e_int * self.vol0[e]);
        self.internal_full -= e_old;
        let mut next = st;
        next.status = Status::Eroded;
        if use_old_state {
            next.hg_work = 0.0;
        }
        self.elems_next[e] = next;
        self.forces_next[e] = ForceBlock::default();
        self.live -= 1;
        let mut ke = 0.0;
        for &n in &self.conn[e] {
            let n = n as usize;
            self.live_count[n] -= 1;
            if self.live_count[n] == 0 {
                let vn = self.v_next[n];
                ke += 0.5 * self.mass[n] * (vn[0] * vn[0] + vn[1] * vn[1] + vn[2] * vn[2]);
                self.eroded_mass += self.mass[n];
            }
        }
        ke
    }

    /// Retire passive element `e` (see [`MASK_RETIRED`]) from the next
    /// state on: it keeps its last good state, exerts no force and its
    /// internal energy leaves the sums, booked as eroded. The account lives
    /// at the half step: what it books is the element's energy there as if
    /// it had taken the step, (E_n + E_{n+1})/2 with E_{n+1} = E_n + W, W
    /// the work its last forces took from the nodes in this step (booked
    /// as every force's: over `dt_avg`, with the mean of the old and new
    /// velocities). E_n leaves the full-step sum, as in
    /// [`erode`](Self::erode) with the old state.
    fn retire(&mut self, e: usize, dt_avg: f64) {
        let mut st = self.elems[e];
        st.hg_work = 0.0;
        let e_old = st.pt.e_int * self.vol0[e];
        let mut work = 0.0;
        for (l, &n) in self.conn[e].iter().enumerate() {
            let (f, a, b) = (
                self.forces[e][l],
                self.v[n as usize],
                self.v_next[n as usize],
            );
            for k in 0..3 {
                work -= f[k] * 0.5 * (a[k] + b[k]) * dt_avg;
            }
        }
        let booked = e_old + 0.5 * work;
        self.energy.eroded += booked;
        self.internal_full -= e_old;
        self.retired_energy += booked;
        self.retired += 1;
        self.mask[e] |= MASK_RETIRED;
        self.elems_next[e] = st;
        self.forces_next[e] = ForceBlock::default();
    }

    /// Undo the live-count bookkeeping of a failed step (nothing else was
    /// committed).
    fn rollback_erosion(&mut self, eroded: &[usize]) {
        for &e in eroded {
            for &n in &self.conn[e] {
                self.live_count[n as usize] += 1;
            }
        }
    }

    /// The interval a step of length `dt` applies the nodal forces over:
    /// the mean of the last and this step (half of it on the first).
    fn dt_avg(&self, dt: f64) -> f64 {
        if self.steps == 0 {
            0.5 * dt
        } else {
            0.5 * (self.dt_prev + dt)
        }
    }

    fn do_step(&mut self) -> Result<(), StepError> {
        let p = self.params;
        // dt collapse (checked before anything moves).
        while self.dt_next < p.dt_collapse_ratio * self.dt0 {
            let e = self.dt_elem;
            if !p.erode_on_failure || self.live == 0 {
                return Err(StepError::DtCollapse {
                    element: e,
                    time: self.time,
                    dt: self.dt_next,
                    dt0: self.dt0,
                    cause: format!("element {e} (body {}) controls the step", self.elem_body[e]),
                });
            }
            self.elems_next.copy_from_slice(&self.elems);
            self.forces_next.copy_from_slice(&self.forces);
            self.v_next.copy_from_slice(&self.v);
            let internal_before = self.internal_full;
            let ke = self.erode(e, true);
            self.energy.internal -= internal_before - self.internal_full;
            self.energy.kinetic -= ke;
            self.energy.eroded += ke;
            std::mem::swap(&mut self.elems, &mut self.elems_next);
            std::mem::swap(&mut self.forces, &mut self.forces_next);
            self.rebuild_contact_surfaces();
            let (dt, de) = (0..self.elems.len())
                .filter(|&k| self.elems[k].status != Status::Eroded && self.mask[k] == 0)
                .map(|k| (self.elems[k].dt, k))
                .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
            if !dt.is_finite() {
                return Err(StepError::DtCollapse {
                    element: e,
                    time: self.time,
                    dt: self.dt_next,
                    dt0: self.dt0,
                    cause: "no element that sets the step is left".into(),
                });
            }
            self.dt_next = p.dt_safety * dt;
            self.dt_elem = de;
        }
        let dt = self.dt_next;
        let dt_avg = self.dt_avg(dt);
        let clock = std::time::Instant::now();
        self.external_forces();
        let t_contact = clock.elapsed().as_secs_f64();
        self.node_phase(dt, dt_avg);
        let t_nodes = clock.elapsed().as_secs_f64();
        let mut sums = NodeSums::default();
        for s in &self.node_sums {
            sums.kinetic += s.kinetic;
            sums.external += s.external;
            sums.wall += s.wall;
            sums.absorbed += s.absorbed;
            sums.vmax = sums.vmax.max(s.vmax);
            if sums.bad.is_none() {
                sums.bad = s.bad;
            }
        }
        if let Some((n, cause)) = sums.bad {
            return Err(StepError::NonFiniteNode {
                node: n,
                time: self.time + dt,
                cause: cause.into(),
            });
        }
        self.element_phase(dt);
        let t_elems = clock.elapsed().as_secs_f64();
        // Elements that need attention, in index order.
        let next = &self.elems_next;
        self.bad.clear();
        if self.elem_sums.iter().any(|s| s.flagged) {
            self.bad
                .par_extend((0..next.len()).into_par_iter().filter(|&e| {
                    matches!(
                        next[e].status,
                        Status::Failed | Status::Inverted | Status::NonFinite
                    )
                }));
        }
        let bad = std::mem::take(&mut self.bad);
        let mut eroded_now = Vec::new();
        let mut retired_now = Vec::new();
        let mut ke_removed = 0.0;
        let eroded_before = self.energy.eroded;
        let internal_before = self.internal_full;
        let mass_before = self.eroded_mass;
        let live_before = self.live;
        let retired_before = (self.retired, self.retired_energy);
        for &e in &bad {
            let st = self.elems_next[e];
            match st.status {
                // A passive element carries no load: whatever happened to
                // it changes nothing else, so it leaves the steps.
                Status::Failed | Status::Inverted | Status::NonFinite
                    if self.mask[e] & MASK_PASSIVE != 0
                        && (p.erosion || st.status != Status::Failed) =>
                {
                    self.retire(e, dt_avg);
                    if st.status == Status::Failed {
                        self.mask[e] |= MASK_RETIRED_FAILED;
                    }
                    retired_now.push(e);
                }
                Status::Failed => {
                    if p.erosion {
                        ke_removed += self.erode(e, false);
                        eroded_now.push(e);
                    } else {
                        self.elems_next[e].status = Status::Ok;
                    }
                }
                Status::Inverted | Status::NonFinite => {
                    if p.erode_on_failure {
                        ke_removed += self.erode(e, true);
                        eroded_now.push(e);
                    } else {
                        self.rollback_erosion(&eroded_now);
                        for &r in &retired_now {
                            self.mask[r] &= MASK_PASSIVE;
                        }
                        (self.retired, self.retired_energy) = retired_before;
                        self.energy.eroded = eroded_before;
                        self.internal_full = internal_before;
                        self.eroded_mass = mass_before;
                        self.live = live_before;
                        self.bad = bad;
                        let t = self.time + dt;
                        return Err(if st.status == Status::Inverted {
                            StepError::InvertedElement {
                                element: e,
                                time: t,
                                volume: st.vol,
                                cause: format!(
                                    "body {} (step {}, dt {:.3e} s)",
                                    self.elem_body[e], self.steps, dt
                                ),
                            }
                        } else {
                            StepError::NonFiniteElement {
                                element: e,
                                time: t,
                                cause: format!(
                                    "stress, energy or force not finite in body {} (step {}, dt {:.3e} s)",
                                    self.elem_body[e], self.steps, dt
                                ),
                            }
                        });
                    }
                }
                _ => {}
            }
        }
        self.bad = bad;
        // Energy sums and the next dt, per fixed-size chunk then in order:
        // from the element phase, or recounted without the eroded and
        // retired elements.
        if !eroded_now.is_empty() || !retired_now.is_empty() {
            let (vol0, mask) = (&self.vol0, &self.mask);
            self.elems_next
                .par_chunks(CHUNK)
                .enumerate()
                .map(|(ci, chunk)| {
                    let mut s = ElemSums::EMPTY;
                    for (k, st) in chunk.iter().enumerate() {
                        let e = ci * CHUNK + k;
                        if st.status != Status::Eroded && mask[e] & MASK_RETIRED == 0 {
                            s.add(e, st, vol0[e], mask[e]);
                        }
                    }
                    s
                })
                .collect_into_vec(&mut self.elem_sums);
        }
        let mut internal = 0.0;
        let mut hourglass = 0.0;
        let (mut dt_min, mut dt_elem) = (f64::INFINITY, 0);
        for s in &self.elem_sums {
            internal += s.internal;
            hourglass += s.hourglass;
            if s.dt < dt_min {
                dt_min = s.dt;
                dt_elem = s.dt_elem;
            }
        }
        // Work of contact and boundary forces over this interval.
        let w_contact = self.contact.work(&self.v, &self.v_next, dt_avg);
        // Commit.
        std::mem::swap(&mut self.x, &mut self.x_next);
        std::mem::swap(&mut self.v, &mut self.v_next);
        std::mem::swap(&mut self.elems, &mut self.elems_next);
        std::mem::swap(&mut self.forces, &mut self.forces_next);
        for &e in &eroded_now {
            for &n in &self.conn[e] {
                if self.live_count[n as usize] == 0 {
                    self.v[n as usize] = [0.0; 3];
                }
            }
        }
        let en = &mut self.energy;
        en.kinetic = sums.kinetic - ke_removed;
        en.eroded += ke_removed;
        // Velocities live at t − dt/2; internal energy and hourglass work are
        // taken at the same instant (mean of the two full steps).
        en.internal = 0.5 * (self.internal_full + internal);
        en.hourglass = self.hourglass_full + 0.5 * hourglass;
        self.internal_full = internal;
        self.hourglass_full += hourglass;
        en.contact -= w_contact;
        en.boundary += sums.absorbed - sums.wall;
        en.external_work += sums.external;
        self.time += dt;
        self.steps += 1;
        self.dt_prev = dt;
        self.dt_next = p.dt_safety * dt_min;
        self.dt_elem = dt_elem;
        // No element sets the step (all eroded, or the rest passive): keep it.
        if self.live == 0 || !dt_min.is_finite() {
            self.dt_next = dt;
        }
        if !eroded_now.is_empty() {
            self.contact.note_step(sums.vmax * dt);
            self.rebuild_contact_surfaces();
        } else {
            self.contact.advance(sums.vmax * dt, &self.x);
        }
        let t_all = clock.elapsed().as_secs_f64();
        let ph = &mut self.phase_seconds;
        ph[0] += t_contact;
        ph[1] += t_nodes - t_contact;
        ph[2] += t_elems - t_nodes;
        ph[3] += t_all - t_elems;
        self.conduct(dt)
    }

    /// Heat conduction after a committed step of length `dt` (its own
    /// wall time is in the stats, not in the phases). The heat it creates
    /// (rounding only) is booked as internal energy from now on.
    fn conduct(&mut self, dt: f64) -> Result<(), StepError> {
        let Some(c) = self.conduction.as_mut() else {
            return Ok(());
        };
        let mask = &self.mask;
        let dead =
            |e: usize, s: &ElemState| s.status == Status::Eroded || mask[e] & MASK_RETIRED != 0;
        let geometry = HexGeometry {
            x: &self.x,
            conn: &self.conn,
        };
        let net = c.after_step(dt, self.time, dead, &geometry, &self.vol0, &mut self.elems)?;
        self.internal_full += net;
        self.energy.internal += net;
        Ok(())
    }
}

impl FeModel for HexModel {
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
        self.do_step()
    }
    fn energy(&self) -> EnergyAccount {
        self.energy
    }
    fn live_elements(&self) -> usize {
        self.live
    }
    fn save_state(&self) -> Result<StateBlob, String> {
        Ok(self.save_blob())
    }
    fn restore_state(&mut self, state: &StateBlob) -> Result<(), String> {
        self.restore_blob(state)
    }
    fn fields(&self) -> Fields {
        let st = &self.elems;
        Fields {
            time: self.time,
            step: self.steps,
            kind: Some(CellKind::Hex8),
            coords0: self.x0.clone(),
            coords: self.x.clone(),
            velocity: self.v.clone(),
            node_mass: self.mass.clone(),
            node_body: self.node_body.clone(),
            node_contact: self.node_contact.clone(),
            cells: self.conn.clone(),
            cell_body: self.elem_body.clone(),
            eroded: st.iter().map(|s| s.status == Status::Eroded).collect(),
            retired: self.mask.iter().map(|m| m & MASK_RETIRED != 0).collect(),
            eps_p: st.iter().map(|s| s.pt.eps_p).collect(),
            temperature: st.iter().map(|s| s.pt.temp).collect(),
            damage: st.iter().map(|s| s.pt.damage).collect(),
            pressure: st.iter().map(|s| s.pt.p).collect(),
            von_mises: st.iter().map(|s| s.pt.von_mises()).collect(),
            volume: st.iter().map(|s| s.vol).collect(),
        }
    }
}

/// What the element phase reads.
struct ElemCtx<'a> {
    x: &'a [[f64; 3]],
    v: &'a [[f64; 3]],
    conn: &'a [[u32; 8]],
    mats: &'a [Material],
    prepared: &'a [PreparedMaterial],
    body: &'a [u32],
    vol0: &'a [f64],
    inv_mass: &'a [f64],
    mask: &'a [u8],
    old: &'a [ElemState],
    prm: &'a ElemParams,
    dt: f64,
}

/// Elements per SIMD block of the element kernel.
const LANES: usize = 4;

/// Whether the element kernel may use AVX2 (the same operations in wider
/// registers: no FMA contraction, so results are bitwise those of SSE2).
pub(crate) fn lanes_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn element_chunk_avx2<const MASKED: bool>(
    ctx: &ElemCtx,
    base: usize,
    sts: &mut [ElemState],
    fs: &mut [ForceBlock],
) -> ElemSums {
    let sums = element_chunk::<LANES, true, MASKED>(ctx, base, sts, fs);
    // The forces went out with streaming stores.
    crate::hex::element::avx::fence();
    sums
}

/// Element phase of one chunk (elements `base..`): live elements in blocks
/// of `W`, in index order, so the sums are those of a plain loop. Eroded
/// and retired elements keep their state and exert no force (`MASKED`: the
/// mask is read; otherwise it is all 0).
#[inline(always)]
fn element_chunk<const W: usize, const AVX: bool, const MASKED: bool>(
    ctx: &ElemCtx,
    base: usize,
    sts: &mut [ElemState],
    fs: &mut [ForceBlock],
) -> ElemSums {
    let mut sums = ElemSums::EMPTY;
    let mut idx = [0usize; W];
    let mut n = 0;
    for k in 0..sts.len() {
        let e = base + k;
        if ctx.old[e].status == Status::Eroded || (MASKED && ctx.mask[e] & MASK_RETIRED != 0) {
            sts[k] = ctx.old[e];
            fs[k] = ForceBlock::default();
            continue;
        }
        idx[n] = k;
        n += 1;
        if n == W {
            element_block::<W, AVX, MASKED>(ctx, base, &idx, n, sts, fs, &mut sums);
            n = 0;
        }
    }
    if n > 0 {
        element_block::<W, AVX, MASKED>(ctx, base, &idx, n, sts, fs, &mut sums);
    }
    sums
}

/// The first `n` elements `base + idx[..n]` through the block kernel.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn element_block<const W: usize, const AVX: bool, const MASKED: bool>(
    ctx: &ElemCtx,
    base: usize,
    idx: &[usize; W],
    n: usize,
    sts: &mut [ElemState],
    fs: &mut [ForceBlock],
    sums: &mut ElemSums,
) {
    let lane = |l: usize| base + idx[if l < n { l } else { 0 }];
    let conn: [&[u32; 8]; W] = std::array::from_fn(|l| &ctx.conn[lane(l)]);
    let (mut xs, mut vs) = (MaybeUninit::uninit(), MaybeUninit::uninit());
    let inp = BlockInput {
        mats: std::array::from_fn(|l| &ctx.mats[ctx.body[lane(l)] as usize]),
        prepared: std::array::from_fn(|l| &ctx.prepared[ctx.body[lane(l)] as usize]),
        vol0: std::array::from_fn(|l| ctx.vol0[lane(l)]),
        inv_mass: std::array::from_fn(|l| ctx.inv_mass[lane(l)]),
        old: std::array::from_fn(|l| &ctx.old[lane(l)]),
        x: gather::<W, AVX>(ctx.x, &conn, n, &mut xs),
        v: gather::<W, AVX>(ctx.v, &conn, n, &mut vs),
        n,
    };
    struct Out<'a, const W: usize, const AVX: bool, const MASKED: bool> {
        idx: &'a [usize; W],
        base: usize,
        vol0: &'a [f64],
        mask: &'a [u8],
        sts: &'a mut [ElemState],
        fs: &'a mut [ForceBlock],
        sums: &'a mut ElemSums,
    }
    impl<const W: usize, const AVX: bool, const MASKED: bool> BlockOut for Out<'_, W, AVX, MASKED> {
        #[inline(always)]
        fn state(&mut self, k: usize, st: &ElemState) {
            let dst = &mut self.sts[self.idx[k]];
            #[cfg(target_arch = "x86_64")]
            if AVX {
                // SAFETY: AVX is set only after the run-time AVX2 check.
                unsafe { crate::hex::element::avx::stream(dst, st) };
            } else {
                *dst = *st;
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                *dst = *st;
            }
            // The sums from the value in hand: the stored line is on its
            // way to memory.
            let e = self.base + self.idx[k];
            self.sums.flagged |= st.status != Status::Ok;
            let mask = if MASKED { self.mask[e] } else { 0 };
            self.sums.add(e, st, self.vol0[e], mask);
        }
        #[inline(always)]
        fn force(&mut self, k: usize) -> &mut [[f64; 3]; 8] {
            &mut self.fs[self.idx[k]]
        }
    }
    let mut out = Out::<W, AVX, MASKED> {
        idx,
        base,
        vol0: ctx.vol0,
        mask: ctx.mask,
        sts,
        fs,
        sums,
    };
    update_block::<W, AVX>(ctx.prm, &inp, ctx.dt, &mut out);
}

/// [`gather_lanes`], with AVX shuffles when `AVX` (only set on AVX2 CPUs).
#[inline(always)]
fn gather<'a, const W: usize, const AVX: bool>(
    nodes: &[[f64; 3]],
    conn: &[&[u32; 8]; W],
    n: usize,
    out: &'a mut MaybeUninit<[[Lanes<W>; 8]; 3]>,
) -> &'a [[Lanes<W>; 8]; 3] {
    #[cfg(target_arch = "x86_64")]
    if AVX && W == 4 {
        // SAFETY: AVX is set only after the run-time AVX2 check, and every
        // node index of the connectivity is below the node count (checked in
        // `HexModel::new`; x and v always hold every node).
        return unsafe { crate::hex::element::avx::gather_lanes(nodes, conn, n, out) };
    }
    out.write(gather_lanes(nodes, conn, n))
}

/// Solve a 3×3 system by Cramer's rule (well conditioned: I + positive C).
fn solve3(a: &[[f64; 3]; 3], b: &[f64; 3]) -> [f64; 3] {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    std::array::from_fn(|k| {
        let mut m = *a;
        for r in 0..3 {
            m[r][k] = b[r];
        }
        det(&m) / d
    })
}

/// Run until `t_end` (or an error); returns the number of steps taken.
pub fn run_until(model: &mut HexModel, t_end: f64) -> Result<u64, StepError> {
    let mut n = 0;
    while model.time() < t_end {
        model.step()?;
        n += 1;
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hex::box_mesh;
    use materials::MaterialLibrary;

    const H: f64 = 1e-6;
    const V: f64 = 100.0;

    /// A column of an iron element under a soft one (elastic, 1e-6 of the
    /// stiffness), confined sideways, the bottom face fixed and the top
    /// face driven down at `V`, no bulk viscosity (it grows with the
    /// crushed element's density and would crush the iron too): the top
    /// element is crushed inside out while the iron one stays elastic. The
    /// top element is marked passive when `passive`.
    /// Returns the model and the top element.
    fn column(passive: bool) -> (HexModel, usize) {
        let lib =
            MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
                .unwrap();
        let fe = lib.get("paper.fe").unwrap().clone();
        let mut soft = fe.clone();
        soft.elastic.bulk *= 1e-6;
        soft.elastic.shear *= 1e-6;
        soft.eos = materials::Eos::Linear {
            rho0: soft.density,
            bulk: soft.elastic.bulk,
        };
        soft.strength = Strength::Elastic;
        soft.damage = None;
        let mesh = box_mesh(1, 1, 2, [[0.0, H], [0.0, H], [0.0, 2.0 * H]]);
        let z = |n: u32| mesh.nodes[n as usize][2];
        let top = (0..2)
            .find(|&e| mesh.elems[e].iter().all(|&n| z(n) >= H))
            .unwrap();
        let nodes = |at: f64| -> Vec<u32> {
            (0..mesh.nodes.len() as u32)
                .filter(|&n| z(n) == at)
                .collect()
        };
        let body = |name: &str, material| BodySpec {
            name: name.into(),
            material,
            velocity: [0.0; 3],
            temperature: 300.0,
        };
        let elem_body = (0..2).map(|e| (e == top) as u32).collect();
        let mut spec = HexModelSpec::new(
            mesh.clone(),
            elem_body,
            vec![body("fe", fe), body("soft", soft)],
        );
        spec.fixed = nodes(0.0);
        spec.params.bulk_q_linear = 0.0;
        spec.params.bulk_q_quadratic = 0.0;
        // Confined sideways (uniaxial strain): the iron resists with its
        // bulk modulus instead of flowing out.
        spec.symmetry = (0..2)
            .flat_map(|axis| [0.0, H].map(|coord| SymmetryPlane { axis, coord }))
            .collect();
        spec.prescribed_velocity = vec![PrescribedVelocity {
            nodes: nodes(2.0 * H),
            velocity: [0.0, 0.0, -V],
            until: f64::INFINITY,
        }];
        let mut m = HexModel::new(spec).unwrap();
        if passive {
            let mut w = vec![1.0; 2];
            w[top] = 0.0;
            m.coupling_set_passive(&w);
        }
        (m, top)
    }

    /// A passive element crushed inside out is retired, not an error (nor
    /// does its crushed size set the step): the run goes on with the other
    /// element setting the step, and the
    /// internal energy it held is booked as eroded, so the balance closes.
    /// A restart after the retirement continues bitwise.
    #[test]
    fn crushed_passive_element_is_retired_and_the_balance_closes() {
        let (mut plain, top) = column(false);
        let mut stop = None;
        for _ in 0..200 {
            if let Err(e) = plain.step() {
                stop = Some((plain.time(), e));
                break;
            }
        }
        let (t_stop, err) = stop.expect("the plain column never inverted");
        println!("plain column: stops at t = {t_stop:.3e} s: {err}");
        // Crushed flat, it ends the run on its dt or inside out.
        assert!(matches!(err,
            StepError::InvertedElement { element, .. } | StepError::DtCollapse { element, .. }
                if element == top));

        let (mut m, _) = column(true);
        let bottom_dt = |m: &HexModel| m.params.dt_safety * m.elems[1 - top].dt;
        let mut worst_dt: f64 = 0.0;
        while m.time() < 3.0 * t_stop {
            m.step().unwrap();
            worst_dt = worst_dt.max((m.stable_dt() - bottom_dt(&m)).abs() / bottom_dt(&m));
        }
        let (n, booked) = m.retired();
        let a = m.energy();
        let scale = a.external_work.abs();
        let err = (a.total() - a.initial - a.external_work).abs() / scale;
        println!(
            "passive column: to t = {:.3e} s ({} steps), {n} retired (expected 1), internal energy booked as eroded {booked:.4e} J (account eroded {:.4e} J), energy error {err:.2e} of the driving work {scale:.3e} J (tol 1e-3), next dt from the other element to {worst_dt:.1e} (tol 0)",
            m.time(),
            m.steps(),
            a.eroded
        );
        assert_eq!(n, 1);
        assert!(m.element_mask()[top] & MASK_RETIRED != 0);
        assert!(booked > 0.0 && booked == a.eroded);
        assert!(err <= 1e-3);
        assert_eq!(worst_dt, 0.0);
        assert_eq!(m.live_elements(), 2);

        // Restart after the retirement: the continuation is bitwise.
        let saved = m.save_state().unwrap();
        let (mut r, _) = column(true);
        r.restore_state(&saved).unwrap();
        for _ in 0..20 {
            m.step().unwrap();
            r.step().unwrap();
        }
        let same = m.x == r.x && m.v == r.v && m.energy() == r.energy() && m.mask == r.mask;
        println!("restart after the retirement, 20 steps on: bitwise identical {same}");
        assert!(same);
    }
}
