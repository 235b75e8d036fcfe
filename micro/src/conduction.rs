//! Implicit heat conduction within each body, operator split from the
//! explicit mechanics: the part the axisymmetric and hex models share.
//!
//! Cell-centred finite volumes: every element carries one temperature. Two
//! live elements of the same body that share a face exchange heat through
//! the two-point conductance G = k · A / d (A the current face area, d the
//! distance between the element centroids; the model supplies both through
//! [`Geometry`]). The capacity of an element is C = ρ0 V0 c_p. Each
//! conduction step of length Δt (the time of `every_steps` mechanical steps)
//! is backward Euler,
//!
//! (C + Δt L) ΔT = −Δt L T_old,
//!
//! L the graph Laplacian of the conductances, solved serially (no thread
//! count enters) by one of two [`LinearSolver`]s: faer's sparse Cholesky,
//! whose symbolic factorisation is kept while the set of live elements is
//! unchanged and whose numeric one is redone every solve (the geometry
//! moves); or conjugate gradients with the Jacobi preconditioner, which
//! needs no factorisation. At the conduction steps of an impact
//! (Δt k / (ρ c_p h²) of order 1 or less) A is strongly diagonally dominant
//! and CG converges in tens of iterations, while the Cholesky factor of a
//! 3D mesh fills in (a solve costs 15–36 µs per hex element against
//! 0.4–1.1 µs per axisymmetric quad).
//!
//! The heat each element receives is then taken from the face fluxes of the
//! new temperatures, F = Δt G (T_a − T_b) given by one element and taken by
//! the other, so the heat moved sums to zero up to summation rounding,
//! whatever the solver's accuracy. It changes the element's temperature by
//! ΔE / C and its internal energy per initial volume by ΔE / V0 (= ρ0 c_p ΔT).
//!
//! Not modelled: conduction across contact (between bodies), fixed
//! temperatures, heat sources other than the mechanics; elements whose
//! material has no conductivity stay adiabatic.

use crate::model::StepError;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use materials::{Material, PointState};

/// Conduction switched on in a model spec.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConductionSpec {
    /// Mechanical steps per conduction solve (≥ 1); the conduction step is
    /// the time those steps span.
    pub every_steps: u32,
    pub solver: LinearSolver,
}

/// How the backward-Euler system is solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinearSolver {
    /// Sparse Cholesky (direct, to round-off).
    Cholesky,
    /// Jacobi-preconditioned conjugate gradients to a relative residual
    /// ‖A x − b‖∞ ≤ `tolerance` ‖b‖∞ (the heat moved is conserved whatever
    /// the residual: it is taken from the face fluxes).
    Cg { tolerance: f64 },
}

/// CG iterations before a solve is called failed.
const CG_MAX_ITERATIONS: usize = 2000;

impl ConductionSpec {
    /// A solve every `every_steps` steps by sparse Cholesky.
    pub fn every(every_steps: u32) -> Self {
        ConductionSpec {
            every_steps,
            solver: LinearSolver::Cholesky,
        }
    }

    /// The same, solved by Jacobi-preconditioned CG to `tolerance`.
    pub fn with_cg(self, tolerance: f64) -> Self {
        ConductionSpec {
            solver: LinearSolver::Cg { tolerance },
            ..self
        }
    }
}

/// What the conduction solver has done so far. Heats are those of the
/// whole model the model reports (the full revolution for axisymmetry).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ConductionStats {
    pub solves: u64,
    /// Symbolic factorisations (one at the start and one per change of the
    /// set of live conducting elements).
    pub symbolic_factorisations: u64,
    /// Unknowns (live elements with at least one conducting face) of the last solve.
    pub unknowns: usize,
    /// Heat moved by the last solve, Σ|ΔE| / 2, J.
    pub heat_moved: f64,
    /// Net heat the last solve created, Σ ΔE, J (zero up to rounding).
    pub net_heat: f64,
    /// Largest |Σ ΔE| / Σ|ΔE| over all solves.
    pub worst_imbalance: f64,
    /// Largest relative residual ‖A ΔT − b‖∞ / ‖b‖∞ of the linear solves.
    pub worst_residual: f64,
    /// Wall time in conduction (assembly, factorisation, solve, update), s.
    pub wall_time: f64,
    /// CG iterations, summed over the solves (0 with Cholesky).
    pub cg_iterations: u64,
    /// Of which the numeric Cholesky factorisations, s.
    pub factor_time: f64,
}

/// An element state the conduction step reads and heats.
pub(crate) trait Thermal {
    fn point(&self) -> &PointState;
    fn point_mut(&mut self) -> &mut PointState;
}

/// A face between two elements of one conducting body: the elements and
/// the face's `N` nodes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Face<const N: usize> {
    pub a: u32,
    pub b: u32,
    pub nodes: [u32; N],
}

/// The current geometry of a model, as conduction sees it.
pub(crate) trait Geometry<const N: usize> {
    /// Centroid of element `e` (a planar model leaves the third coordinate 0).
    fn centroid(&self, e: usize) -> [f64; 3];
    /// (Δt k) A / d of the face with `nodes` between elements of centroids
    /// `ca` and `cb`, given Δt k, and d.
    fn conductance(&self, nodes: &[u32; N], dtk: f64, ca: &[f64; 3], cb: &[f64; 3]) -> (f64, f64);
}

/// A face of the current pattern: its unknowns (`ua` < `ub`) and the slot of
/// the off-diagonal entry (row `ua`, column `ub`) in the upper triangle.
#[derive(Debug, Clone, Copy)]
struct LiveFace {
    face: u32,
    ua: u32,
    ub: u32,
    slot: u32,
}

pub(crate) struct Conduction<const N: usize> {
    every: u32,
    solver: LinearSolver,
    /// CG's residual, search direction, preconditioned residual and A p.
    cg: [Vec<f64>; 4],
    /// Mechanical steps and time since the last solve.
    since: u32,
    elapsed: f64,
    /// What the model's extensive quantities are multiplied by in the
    /// stats (2π for the per-radian axisymmetric model, else 1).
    scale: f64,
    /// Per element: capacity C = ρ0 V0 c_p and conductivity (0: none).
    cap: Vec<f64>,
    k: Vec<f64>,
    /// All faces between conducting elements of one body.
    faces: Vec<Face<N>>,
    /// The dead flags the pattern was built for (empty: not built).
    built_for: Vec<bool>,
    /// Element → unknown (u32::MAX: none) and unknown → element.
    unknown: Vec<u32>,
    elem_of: Vec<u32>,
    live: Vec<LiveFace>,
    /// Upper triangle of A in compressed columns, rows sorted.
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    diag_slot: Vec<usize>,
    symbolic: Option<SymbolicCholesky<usize>>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    /// Per unknown: centroid, T_old, right-hand side, ΔT, heat received (and
    /// the solve's residual before that).
    centroid: Vec<[f64; 3]>,
    t_old: Vec<f64>,
    x: Vec<f64>,
    rhs: Vec<f64>,
    heat: Vec<f64>,
    /// Per live face: Δt G.
    dtg: Vec<f64>,
    stats: ConductionStats,
}

const NONE: u32 = u32::MAX;

/// Per element capacity ρ0 V0 c_p and conductivity (0: the element does not
/// conduct), from its body's material; `emass`: element masses ρ0 V0.
pub(crate) fn element_properties(
    elem_body: &[u32],
    bodies: &[&Material],
    emass: &[f64],
) -> Result<(Vec<f64>, Vec<f64>), String> {
    let ne = elem_body.len();
    let mut cap = vec![0.0; ne];
    let mut k = vec![0.0; ne];
    for e in 0..ne {
        let m = bodies[elem_body[e] as usize];
        if let Some(kk) = m.conductivity.filter(|&kk| kk > 0.0) {
            if m.specific_heat.is_nan() || m.specific_heat <= 0.0 {
                return Err(format!(
                    "conduction: material '{}' has conductivity but specific heat {}",
                    m.name, m.specific_heat
                ));
            }
            cap[e] = emass[e] * m.specific_heat;
            k[e] = kk;
        }
    }
    Ok((cap, k))
}

impl<const N: usize> Conduction<N> {
    /// `cap`, `k` from [`element_properties`]; `faces` between conducting
    /// elements of one body; `scale` as the field says.
    pub(crate) fn new(
        spec: ConductionSpec,
        cap: Vec<f64>,
        k: Vec<f64>,
        faces: Vec<Face<N>>,
        scale: f64,
    ) -> Result<Self, String> {
        if spec.every_steps == 0 {
            return Err("conduction.every_steps must be at least 1".into());
        }
        if let LinearSolver::Cg { tolerance } = spec.solver {
            if !(tolerance > 0.0 && tolerance < 1.0) {
                return Err(format!(
                    "conduction: CG tolerance {tolerance:e}; allowed: between 0 and 1"
                ));
            }
        }
        let ne = cap.len();
        Ok(Conduction {
            every: spec.every_steps,
            solver: spec.solver,
            cg: Default::default(),
            since: 0,
            elapsed: 0.0,
            scale,
            cap,
            k,
            faces,
            built_for: vec![],
            unknown: vec![NONE; ne],
            elem_of: vec![],
            live: vec![],
            col_ptr: vec![],
            row_idx: vec![],
            values: vec![],
            diag_slot: vec![],
            symbolic: None,
            l_values: vec![],
            mem: MemBuffer::new(StackReq::EMPTY),
            centroid: vec![],
            t_old: vec![],
            x: vec![],
            rhs: vec![],
            heat: vec![],
            dtg: vec![],
            stats: ConductionStats::default(),
        })
    }

    pub(crate) fn stats(&self) -> ConductionStats {
        self.stats
    }

    /// Steps and time since the last solve (for checkpoints).
    pub(crate) fn clock(&self) -> (u32, f64) {
        (self.since, self.elapsed)
    }

    /// Restore the clock of a checkpoint; the pattern is rebuilt on the next solve.
    pub(crate) fn set_clock(&mut self, since: u32, elapsed: f64) {
        self.since = since;
        self.elapsed = elapsed;
        self.built_for.clear();
    }

    /// Count one mechanical step of length `dt` (ending at `time`); every
    /// `every_steps` steps, conduct over the time they span between the
    /// elements not `dead` (given the element and its state). Returns the heat created (in the model's units;
    /// zero up to rounding). On error nothing is changed in `st`.
    pub(crate) fn after_step<S: Thermal>(
        &mut self,
        dt: f64,
        time: f64,
        dead: impl Fn(usize, &S) -> bool,
        geometry: &impl Geometry<N>,
        vol0: &[f64],
        st: &mut [S],
    ) -> Result<f64, StepError> {
        self.since += 1;
        self.elapsed += dt;
        if self.since < self.every {
            return Ok(0.0);
        }
        let clock = std::time::Instant::now();
        let dt_cond = self.elapsed;
        self.since = 0;
        self.elapsed = 0.0;
        let ne = self.cap.len();
        if self.built_for.len() != ne || (0..ne).any(|e| self.built_for[e] != dead(e, &st[e])) {
            self.built_for = (0..ne).map(|e| dead(e, &st[e])).collect();
            self.build_pattern().map_err(|cause| fail(0, time, cause))?;
        }
        let n = self.elem_of.len();
        if n == 0 {
            return Ok(0.0);
        }
        self.assemble(dt_cond, geometry, st)
            .map_err(|(e, cause)| fail(e, time, cause))?;
        self.solve().map_err(|cause| fail(0, time, cause))?;
        // Heat from the face fluxes of the new temperatures.
        self.heat.iter_mut().for_each(|h| *h = 0.0);
        for (lf, &g) in self.live.iter().zip(&self.dtg) {
            let (a, b) = (lf.ua as usize, lf.ub as usize);
            let f = g * ((self.t_old[a] + self.x[a]) - (self.t_old[b] + self.x[b]));
            self.heat[a] -= f;
            self.heat[b] += f;
        }
        let mut net = 0.0;
        let mut moved = 0.0;
        for (u, &h) in self.heat.iter().enumerate() {
            if !h.is_finite() {
                let e = self.elem_of[u] as usize;
                return Err(fail(e, time, "heat flux is not finite".into()));
            }
            net += h;
            moved += h.abs();
        }
        for (u, &h) in self.heat.iter().enumerate() {
            let e = self.elem_of[u] as usize;
            let pt = st[e].point_mut();
            pt.temp += h / self.cap[e];
            pt.e_int += h / vol0[e];
        }
        let s = &mut self.stats;
        s.solves += 1;
        s.unknowns = n;
        s.heat_moved = self.scale * 0.5 * moved;
        s.net_heat = self.scale * net;
        if moved > 0.0 {
            s.worst_imbalance = s.worst_imbalance.max(net.abs() / moved);
        }
        s.wall_time += clock.elapsed().as_secs_f64();
        Ok(net)
    }

    /// Unknowns, faces and the upper-triangle pattern of the live elements
    /// (those not dead in `built_for`);
    /// symbolic factorisation.
    fn build_pattern(&mut self) -> Result<(), String> {
        let eroded = &self.built_for;
        let is_live = |e: u32| !eroded[e as usize];
        self.unknown.iter_mut().for_each(|u| *u = NONE);
        let mut has_face = vec![false; eroded.len()];
        for f in &self.faces {
            if is_live(f.a) && is_live(f.b) {
                has_face[f.a as usize] = true;
                has_face[f.b as usize] = true;
            }
        }
        self.elem_of.clear();
        for (e, &h) in has_face.iter().enumerate() {
            if h {
                self.unknown[e] = self.elem_of.len() as u32;
                self.elem_of.push(e as u32);
            }
        }
        let n = self.elem_of.len();
        // Column ub lists rows ua < ub (its faces), then the diagonal.
        let mut cols: Vec<Vec<(u32, u32)>> = vec![vec![]; n];
        for (i, f) in self.faces.iter().enumerate() {
            if !(is_live(f.a) && is_live(f.b)) {
                continue;
            }
            let (ua, ub) = (self.unknown[f.a as usize], self.unknown[f.b as usize]);
            let (lo, hi) = (ua.min(ub), ua.max(ub));
            cols[hi as usize].push((lo, i as u32));
        }
        self.col_ptr.clear();
        self.row_idx.clear();
        self.diag_slot.clear();
        self.live.clear();
        self.col_ptr.push(0);
        for (j, c) in cols.iter_mut().enumerate() {
            c.sort_unstable();
            for w in c.windows(2) {
                if w[0].0 == w[1].0 {
                    return Err(format!(
                        "conduction: elements {} and {} share more than one face",
                        self.elem_of[w[0].0 as usize], self.elem_of[j]
                    ));
                }
            }
            for &(lo, face) in c.iter() {
                self.live.push(LiveFace {
                    face,
                    ua: lo,
                    ub: j as u32,
                    slot: self.row_idx.len() as u32,
                });
                self.row_idx.push(lo as usize);
            }
            self.diag_slot.push(self.row_idx.len());
            self.row_idx.push(j);
            self.col_ptr.push(self.row_idx.len());
        }
        // The faces in the order of their slots (column by column).
        self.values = vec![0.0; self.row_idx.len()];
        self.centroid = vec![[0.0; 3]; n];
        self.t_old = vec![0.0; n];
        self.x = vec![0.0; n];
        self.rhs = vec![0.0; n];
        self.heat = vec![0.0; n];
        self.dtg = vec![0.0; self.live.len()];
        if self.solver == LinearSolver::Cholesky {
            self.stats.symbolic_factorisations += 1;
        }
        if n == 0 || self.solver != LinearSolver::Cholesky {
            self.symbolic = None;
            return Ok(());
        }
        let pattern =
            SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
        let sym = factorize_symbolic_cholesky(
            pattern,
            Side::Upper,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| format!("conduction: symbolic factorisation failed: {e:?}"))?;
        let req = StackReq::any_of(&[
            sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            sym.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        self.mem = MemBuffer::new(req);
        self.l_values = vec![0.0; sym.len_val()];
        self.symbolic = Some(sym);
        Ok(())
    }

    /// Conductances at the current geometry, A = C + Δt L (upper triangle)
    /// and b = −Δt L T_old (by face fluxes, so Σ b = 0 up to rounding).
    fn assemble<S: Thermal>(
        &mut self,
        dt: f64,
        geometry: &impl Geometry<N>,
        st: &[S],
    ) -> Result<(), (usize, String)> {
        for (u, &e) in self.elem_of.iter().enumerate() {
            let e = e as usize;
            self.centroid[u] = geometry.centroid(e);
            self.t_old[u] = st[e].point().temp;
            self.values[self.diag_slot[u]] = self.cap[e];
            self.rhs[u] = 0.0;
        }
        for (i, lf) in self.live.iter().enumerate() {
            let f = &self.faces[lf.face as usize];
            let (ua, ub) = (lf.ua as usize, lf.ub as usize);
            let dtk = dt * self.k[f.a as usize];
            let (g, d) =
                geometry.conductance(&f.nodes, dtk, &self.centroid[ua], &self.centroid[ub]);
            if !(g.is_finite() && g >= 0.0) {
                return Err((
                    f.a as usize,
                    format!(
                        "conductance to element {} is {g:e} (centroid distance {d:e} m)",
                        f.b
                    ),
                ));
            }
            self.dtg[i] = g;
            self.values[lf.slot as usize] = -g;
            self.values[self.diag_slot[ua]] += g;
            self.values[self.diag_slot[ub]] += g;
            let flux = g * (self.t_old[ua] - self.t_old[ub]);
            self.rhs[ua] -= flux;
            self.rhs[ub] += flux;
        }
        if let Some(u) = self.t_old.iter().position(|t| !t.is_finite()) {
            return Err((self.elem_of[u] as usize, "temperature is not finite".into()));
        }
        Ok(())
    }

    /// y = A x, with A from its upper triangle (diagonal, then the faces in
    /// slot order: a fixed order).
    fn multiply(&self, x: &[f64], y: &mut [f64]) {
        for (u, yu) in y.iter_mut().enumerate() {
            *yu = self.values[self.diag_slot[u]] * x[u];
        }
        for lf in &self.live {
            let (a, b) = (lf.ua as usize, lf.ub as usize);
            let v = self.values[lf.slot as usize];
            y[a] += v * x[b];
            y[b] += v * x[a];
        }
    }

    /// ΔT into `x` by Jacobi-preconditioned CG from x = 0.
    fn solve_cg(&mut self, tolerance: f64) -> Result<(), String> {
        let n = self.elem_of.len();
        let [mut r, mut p, mut z, mut q] = std::mem::take(&mut self.cg);
        for v in [&mut r, &mut p, &mut z, &mut q] {
            v.clear();
            v.resize(n, 0.0);
        }
        let inv_d: Vec<f64> = (0..n)
            .map(|u| 1.0 / self.values[self.diag_slot[u]])
            .collect();
        self.x.iter_mut().for_each(|x| *x = 0.0);
        r.copy_from_slice(&self.rhs);
        let norm = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let target = tolerance * norm(&self.rhs);
        for u in 0..n {
            z[u] = inv_d[u] * r[u];
        }
        p.copy_from_slice(&z);
        let mut rz = dot(&r, &z);
        let mut iterations = 0;
        let mut result = Ok(());
        while norm(&r) > target {
            if iterations == CG_MAX_ITERATIONS || !rz.is_finite() {
                result = Err(format!(
                    "conduction: CG reached {iterations} iterations at relative residual {:e} (asked {tolerance:e})",
                    norm(&r) / norm(&self.rhs)
                ));
                break;
            }
            self.multiply(&p, &mut q);
            let alpha = rz / dot(&p, &q);
            for u in 0..n {
                self.x[u] += alpha * p[u];
                r[u] -= alpha * q[u];
                z[u] = inv_d[u] * r[u];
            }
            let rz_new = dot(&r, &z);
            let beta = rz_new / rz;
            rz = rz_new;
            for u in 0..n {
                p[u] = z[u] + beta * p[u];
            }
            iterations += 1;
        }
        self.stats.cg_iterations += iterations as u64;
        self.cg = [r, p, z, q];
        result
    }

    /// ΔT into `x`, then the residual of the solve into the stats.
    fn solve(&mut self) -> Result<(), String> {
        match self.solver {
            LinearSolver::Cholesky => self.solve_cholesky()?,
            LinearSolver::Cg { tolerance } => self.solve_cg(tolerance)?,
        }
        // Residual of the solve, A x − b.
        let mut res = std::mem::take(&mut self.heat);
        self.multiply(&self.x, &mut res);
        for (r, b) in res.iter_mut().zip(&self.rhs) {
            *r -= b;
        }
        let norm = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let scale = norm(&self.rhs);
        let rel = norm(&res) / scale;
        self.heat = res;
        if scale > 0.0 {
            if !rel.is_finite() {
                return Err("conduction: the solve is not finite".into());
            }
            self.stats.worst_residual = self.stats.worst_residual.max(rel);
        }
        Ok(())
    }

    /// ΔT into `x`: numeric Cholesky on the kept symbolic one, then the solve.
    fn solve_cholesky(&mut self) -> Result<(), String> {
        let n = self.elem_of.len();
        let sym = self.symbolic.as_ref().expect("pattern built");
        let pattern =
            SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(pattern, &self.values);
        let clock = std::time::Instant::now();
        let stack = MemStack::new(&mut self.mem);
        let llt = sym
            .factorize_numeric_llt::<f64>(
                &mut self.l_values,
                a,
                Side::Upper,
                LltRegularization::default(),
                Par::Seq,
                stack,
                Default::default(),
            )
            .map_err(|e| format!("conduction: Cholesky factorisation failed: {e:?}"))?;
        self.stats.factor_time += clock.elapsed().as_secs_f64();
        self.x.copy_from_slice(&self.rhs);
        let stack = MemStack::new(&mut self.mem);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut self.x, n, 1),
            Par::Seq,
            stack,
        );
        Ok(())
    }
}

fn fail(element: usize, time: f64, cause: String) -> StepError {
    StepError::NonFiniteElement {
        element,
        time,
        cause: format!("conduction: {cause}"),
    }
}
