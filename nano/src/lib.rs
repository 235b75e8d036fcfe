//! SPH solid mechanics of agglomerate particles (splat's nanoscale solver).
//!
//! - [`kernel`]: cubic B-spline (seed Eq 7) in 1D/2D/3D;
//! - [`neighbours`]: hashed cell grid, Verlet lists with skin, deterministic;
//! - [`forces`] / [`solver`]: SPH continuum with `materials::update_point`,
//!   Monaghan viscosity, Gray–Monaghan–Swift artificial stress, XSPH,
//!   leapfrog time integration;
//! - [`contact`]: Hertz + restitution damping + DMT cohesion between primaries
//!   and against walls (the LAMMPS `pair granular` law in the DEM limit);
//! - [`agglomerate`]: seeded generator of porous clusters of primaries;
//! - [`scene`]: builder; [`metrics`]: deposit metrics; [`bench`]: benchmark model.

pub mod agglomerate;
pub mod bench;
pub mod checkpoint;
pub mod contact;
pub mod forces;
pub mod kernel;
mod lanes;
pub mod metrics;
pub mod model;
pub mod neighbours;
mod pairs;
pub mod scene;
pub mod solver;

pub use agglomerate::{Agglomerate, AgglomerateSpec, Shape};
pub use bench::bench_model;
pub use checkpoint::SphState;
pub use contact::{ContactLaw, ContactSurface, Probe, Wall};
pub use kernel::CubicSpline;
pub use metrics::{Metrics, MetricsSpec};
pub use model::{DensityMode, Energy, Params, ParticleFields, SphModel, StepError};
pub use scene::{default_h_factor, BuildError, Fill, NewParticle, SceneBuilder};

/// The unit tests' random numbers: xorshift64, uniform in [0, 1).
#[cfg(test)]
pub(crate) mod test_rng {
    pub fn xorshift(mut state: u64) -> impl FnMut() -> f64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }
}
