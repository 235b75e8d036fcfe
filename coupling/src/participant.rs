//! The participant contract. The coupling algorithm sees only what these
//! traits hand over *by value* (flat `Vec<f64>`s), so a sub-domain may later
//! live on another MPI rank: every call is a message.
//!
//! Lifecycle (preCICE style): build → [`Parent::set_blending`] /
//! [`Child::set_blending`] → [`Parent::stencils`] → per window: read, solve,
//! write, advance.

/// Why a participant could not advance.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CouplingError {
    #[error("{who} failed at t = {time:.6e} s: {cause}")]
    Step {
        who: String,
        time: f64,
        cause: String,
    },
    #[error("handshake point {point} at {position:?} lies outside the parent mesh")]
    Outside { point: usize, position: [f64; 3] },
    #[error("replay mismatch: {0}")]
    Replay(String),
    #[error("invalid setup: {0}")]
    Setup(String),
}

/// Shape-function stencil of one handshake point in the parent mesh: up to
/// eight node ids and their weights (unused entries have weight 0). The
/// weights are a partition of unity (Σ = 1), which is what makes the
/// conservative transpose map preserve totals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stencil {
    pub nodes: [u32; 8],
    pub weights: [f64; 8],
}

/// The energy-weight ramp of the handshake region (bridging domain /
/// Arlequin). Along `axis` the parent weight is 1 for `x ≤ start`, ramps
/// linearly to 0 at `start + width·sign` and is 0 beyond; the child weight is
/// its complement. `sign` = +1 when the child lies on the +axis side of its
/// coupled face, −1 otherwise. Each model scales its own mass and stiffness
/// by its weight, so the overlap is not counted twice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blend {
    pub axis: usize,
    pub start: f64,
    pub width: f64,
    pub sign: f64,
}

impl Blend {
    /// Parent (FE) energy weight at `x`.
    pub fn parent_weight(&self, x: &[f64; 3]) -> f64 {
        let s = (x[self.axis] - self.start) * self.sign / self.width;
        1.0 - s.clamp(0.0, 1.0)
    }

    /// Child (SPH) energy weight at `x`.
    pub fn child_weight(&self, x: &[f64; 3]) -> f64 {
        1.0 - self.parent_weight(x)
    }

    /// True when `x` is in the closed overlap.
    pub fn in_overlap(&self, x: &[f64; 3], tol: f64) -> bool {
        let s = (x[self.axis] - self.start) * self.sign;
        s >= -tol && s <= self.width + tol
    }
}

/// What every participant can do: tell its time and stable step, and advance.
pub trait Participant {
    fn time(&self) -> f64;
    /// The largest step the participant can take now, s.
    fn stable_dt(&self) -> f64;
    /// Advance by exactly `dt`; on error the state stays at the last good step.
    fn advance(&mut self, dt: f64) -> Result<(), CouplingError>;
}

/// The micro (FE) parent.
pub trait Parent: Participant {
    /// Scale mass and stiffness by the parent weight of the blend.
    fn set_blending(&mut self, blend: &Blend);
    /// Shape-function stencils of `points` (reference configuration); `None`
    /// for a point outside the mesh.
    fn stencils(&self, points: &[[f64; 3]]) -> Vec<Option<Stencil>>;
    /// Velocity (3 per node) and temperature (1 per node) of `nodes`.
    fn sample(&self, nodes: &[u32]) -> (Vec<f64>, Vec<f64>);
    /// Add the lumped mass and heat capacity (J/K) of the slaved child points.
    fn add_slave_inertia(&mut self, nodes: &[u32], mass: &[f64], heat_capacity: &[f64]);
    /// Nodal force held constant over the coming window (3 per node).
    fn set_window_load(&mut self, nodes: &[u32], force: &[f64]);
    /// End-of-window correction: impulse (3 per node, N·s) and heat (J) to
    /// add at once; the participant divides by its (augmented) inertia.
    fn apply_correction(&mut self, nodes: &[u32], impulse: &[f64], heat: &[f64]);
    /// Current positions (3 per node) of `nodes`; only parents that carry
    /// contact surfaces for their children need it.
    fn positions(&self, _nodes: &[u32]) -> Vec<f64> {
        Vec::new()
    }
}

/// A nano (SPH) child sub-domain. Its handshake points are the particles
/// in the overlap; they are slaved to the parent (velocity and temperature).
pub trait Child: Participant {
    /// Scale mass and stiffness by the child weight; returns nothing, but
    /// from now on the handshake set is fixed.
    fn set_blending(&mut self, blend: &Blend);
    /// Reference positions of the handshake points.
    fn handshake_points(&self) -> Vec<[f64; 3]>;
    /// Current positions of the handshake points.
    fn handshake_positions(&self) -> Vec<[f64; 3]>;
    /// Weighted mass (kg) and heat capacity (J/K) of each handshake point.
    fn handshake_inertia(&self) -> (Vec<f64>, Vec<f64>);
    /// Force (3 per point) the child's own physics exerts on each handshake
    /// point in the current state.
    fn handshake_forces(&self) -> Vec<f64>;
    /// Targets at the end of the next `advance`: velocity (3 per point) and
    /// temperature. The child moves the points linearly in time to them.
    fn set_targets(&mut self, velocity: &[f64], temperature: &[f64]);
    /// Impulse (3 per point, N·s) the child's physics delivered to the
    /// handshake points and heat (J) generated there since the last call;
    /// resets the accumulators.
    fn take_window_sums(&mut self) -> (Vec<f64>, Vec<f64>);
    /// Set handshake velocities and temperatures at once (end-of-window jump).
    fn set_state(&mut self, velocity: &[f64], temperature: &[f64]);
    /// Parent nodes of a contact surface the child's particles meet (none
    /// by default).
    fn surface_nodes(&self) -> Vec<u32> {
        Vec::new()
    }
    /// Surface node positions (3 per node) at the end of the next
    /// `advance`, and the nodes' velocities over it.
    fn set_surface(&mut self, _positions: &[f64], _velocities: &[f64]) {}
    /// Surface node positions (3 per node) the child has now.
    fn surface_positions(&self) -> Vec<f64> {
        Vec::new()
    }
    /// Reaction force (3 per surface node, N) on the surface now.
    fn surface_reaction(&self) -> Vec<f64> {
        Vec::new()
    }
    /// Reaction impulse (3 per surface node, N·s) the child's particles
    /// delivered to the surface since the last call; resets it.
    fn take_surface_impulse(&mut self) -> Vec<f64> {
        Vec::new()
    }
}
