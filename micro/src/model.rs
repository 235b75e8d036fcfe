//! Types shared by the hex and axisymmetric solvers and by their callers.

use serde::Serialize;

/// Solver parameters with documented defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Params {
    /// Fraction of the element-wise stable dt actually used.
    pub dt_safety: f64,
    /// Linear bulk-viscosity coefficient (LS-DYNA Q2 convention: q1 · ρ · c · l · |ε̇v|).
    pub bulk_q_linear: f64,
    /// Quadratic bulk-viscosity coefficient (q2 · ρ · l² · ε̇v²).
    pub bulk_q_quadratic: f64,
    /// Flanagan–Belytschko viscous hourglass coefficient (LS-DYNA type 1–3 QH).
    pub hourglass: f64,
    /// Penalty contact stiffness scale (LS-DYNA SLSFAC-like).
    pub contact_penalty: f64,
    /// Delete elements whose damage reaches 1 (their energy and mass are booked as eroded).
    pub erosion: bool,
    /// Stop with an error when dt falls below this fraction of the first step's dt.
    pub dt_collapse_ratio: f64,
    /// Erode (rather than stop on) elements that go non-finite or invert.
    pub erode_on_failure: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            dt_safety: 0.9,
            bulk_q_linear: 0.06,
            bulk_q_quadratic: 1.5,
            hourglass: 0.1,
            contact_penalty: 0.1,
            erosion: true,
            dt_collapse_ratio: 1e-3,
            erode_on_failure: false,
        }
    }
}

/// Why a step could not be taken. Every variant names the entity and the time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("element {element} went non-finite at t = {time:.6e} s: {cause}")]
    NonFiniteElement {
        element: usize,
        time: f64,
        cause: String,
    },
    #[error("node {node} went non-finite at t = {time:.6e} s: {cause}")]
    NonFiniteNode {
        node: usize,
        time: f64,
        cause: String,
    },
    #[error("element {element} inverted (volume {volume:.3e} m³) at t = {time:.6e} s: {cause}")]
    InvertedElement {
        element: usize,
        time: f64,
        volume: f64,
        cause: String,
    },
    #[error("time step collapsed to {dt:.3e} s (first step {dt0:.3e} s) at element {element}, t = {time:.6e} s: {cause}")]
    DtCollapse {
        element: usize,
        time: f64,
        dt: f64,
        dt0: f64,
        cause: String,
    },
}

/// Energy account, J. Every term is a running total since t = 0.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct EnergyAccount {
    pub kinetic: f64,
    /// Internal (strain + dissipated plastic/viscous) energy of live elements.
    pub internal: f64,
    /// Work done by hourglass forces.
    pub hourglass: f64,
    /// Energy stored in (or dissipated by) contact penalty springs.
    pub contact: f64,
    /// Kinetic + internal energy removed with eroded elements.
    pub eroded: f64,
    /// Energy absorbed by non-reflecting boundaries and rigid walls.
    pub boundary: f64,
    /// Work done on the model by prescribed velocities.
    pub external_work: f64,
    /// Total energy at t = 0.
    pub initial: f64,
}

impl EnergyAccount {
    /// Sum of all stored and dissipated terms.
    pub fn total(&self) -> f64 {
        self.kinetic + self.internal + self.hourglass + self.contact + self.eroded + self.boundary
    }

    /// |total − initial − external work| / max(initial, total, tiny).
    pub fn error_rel(&self) -> f64 {
        let scale = self
            .initial
            .abs()
            .max(self.total().abs())
            .max(self.external_work.abs())
            .max(1e-300);
        (self.total() - self.initial - self.external_work).abs() / scale
    }

    pub fn hourglass_over_internal(&self) -> f64 {
        if self.internal.abs() > 0.0 {
            self.hourglass / self.internal
        } else {
            0.0
        }
    }
}

/// Cell shape, for output (XDMF topology).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum CellKind {
    /// 8-node hexahedron.
    Hex8,
    /// 4-node quad in the (r, z) half-plane, revolved about z.
    AxiQuad4,
}

/// A snapshot of the mesh and fields, for output and metrics. Coordinates
/// are 3D; axisymmetric models give (r, z, 0) with z the axis.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Fields {
    pub time: f64,
    pub step: u64,
    pub kind: Option<CellKind>,
    pub coords0: Vec<[f64; 3]>,
    pub coords: Vec<[f64; 3]>,
    pub velocity: Vec<[f64; 3]>,
    pub node_mass: Vec<f64>,
    /// Body index of each node.
    pub node_body: Vec<u32>,
    /// True when a node is in contact with another body this step.
    pub node_contact: Vec<bool>,
    /// Connectivity; quads use the first four entries.
    pub cells: Vec<[u32; 8]>,
    pub cell_body: Vec<u32>,
    pub eroded: Vec<bool>,
    /// Handshake elements retired from a coupled run (the SPH child carries
    /// their material; they keep their last state and exert no force).
    /// Empty when the model retires none.
    pub retired: Vec<bool>,
    pub eps_p: Vec<f64>,
    pub temperature: Vec<f64>,
    pub damage: Vec<f64>,
    pub pressure: Vec<f64>,
    pub von_mises: Vec<f64>,
    /// Element volume (axisymmetric: revolved volume over 2π rad), m³.
    pub volume: Vec<f64>,
}

/// The time-stepping contract both element families implement.
pub trait FeModel: Send {
    /// Current time, s.
    fn time(&self) -> f64;
    /// Steps taken so far.
    fn steps(&self) -> u64;
    /// The dt the next step will use (safety factor applied).
    fn stable_dt(&self) -> f64;
    /// Advance one step. On error the state is left at the last good step.
    fn step(&mut self) -> Result<(), StepError>;
    fn energy(&self) -> EnergyAccount;
    fn fields(&self) -> Fields;
    /// Live (not eroded) element count.
    fn live_elements(&self) -> usize;
    /// Every piece of mutable state, bitwise, for checkpoint and restart.
    /// Derived state (neighbour/contact lists, dt) is rebuilt on restore.
    fn save_state(&self) -> Result<StateBlob, String> {
        Err("this model does not support checkpoints".into())
    }
    /// Restore state saved by [`FeModel::save_state`] into a model built from the same case.
    fn restore_state(&mut self, _state: &StateBlob) -> Result<(), String> {
        Err("this model does not support checkpoints".into())
    }
}

/// Named arrays of solver state. Floats are stored by value and restored
/// bit for bit, so a resumed run continues exactly as an uninterrupted one.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateBlob {
    pub f64s: Vec<(String, Vec<f64>)>,
    pub u64s: Vec<(String, Vec<u64>)>,
}

impl StateBlob {
    pub fn put_f64(&mut self, name: &str, v: Vec<f64>) {
        self.f64s.push((name.to_string(), v));
    }

    pub fn put_u64(&mut self, name: &str, v: Vec<u64>) {
        self.u64s.push((name.to_string(), v));
    }

    /// The named float array, checked for its expected length.
    pub fn f64(&self, name: &str, len: usize) -> Result<&[f64], String> {
        let v = self
            .f64s
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
            .ok_or(format!("checkpoint has no '{name}'"))?;
        if v.len() != len {
            return Err(format!(
                "checkpoint '{name}' has {} values, the model needs {len}",
                v.len()
            ));
        }
        Ok(v)
    }

    pub fn u64(&self, name: &str, len: usize) -> Result<&[u64], String> {
        let v = self
            .u64s
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
            .ok_or(format!("checkpoint has no '{name}'"))?;
        if v.len() != len {
            return Err(format!(
                "checkpoint '{name}' has {} values, the model needs {len}",
                v.len()
            ));
        }
        Ok(v)
    }
}
