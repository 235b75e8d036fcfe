//! Hierarchical micro → nano coupling through a handshake (overlap) region.
//!
//! - [`participant`]: the small traits a parent (FE) and a child (SPH)
//!   implement; everything crosses them by value;
//! - [`map`]: consistent interpolation through the FE shape functions and
//!   its conservative transpose;
//! - [`window`]: the coupling window with sub-cycling, clipping, linear
//!   time interpolation and window-averaged forces;
//! - [`record`]: per-window handshake records and replay of a child alone;
//! - [`bar`]: 1D reference participants used by the verification tests;
//! - [`hex`] / [`sph`]: the micro hex FE model as parent and the nano SPH
//!   model as child;
//! - [`hierarchy`]: one parent with several children, variable windows,
//!   per-window records and replay of one window;
//! - [`subdomain`]: an SPH box inside an FE body (shell / core regions);
//! - [`surface`]: SPH particles meeting FE faces (frictionless penalty).

pub mod bar;
pub mod hex;
pub mod hierarchy;
pub mod map;
pub mod participant;
pub mod record;
pub mod sph;
pub mod subdomain;
pub mod surface;
pub mod tri_grid;
pub mod window;

pub use hierarchy::{drive_window, replay_window, Hierarchy, SubdomainRecording, WindowData};
pub use map::HandshakeMap;
pub use participant::{Blend, Child, CouplingError, Parent, Participant, Stencil};
pub use record::{replay_child, Recording, ReplayReport, WindowRecord};
pub use window::{advance_clipped, drive_child_window, Coupler, Timing};

/// The unit tests' random numbers: a 64-bit LCG, uniform in [0, 1).
#[cfg(test)]
pub(crate) mod test_rng {
    pub fn lcg(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }
}
