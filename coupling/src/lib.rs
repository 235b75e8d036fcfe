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
//!   model as child.

pub mod bar;
pub mod hex;
pub mod map;
pub mod participant;
pub mod record;
pub mod sph;
pub mod window;

pub use map::HandshakeMap;
pub use participant::{Blend, Child, CouplingError, Parent, Participant, Stencil};
pub use record::{replay_child, Recording, ReplayReport, WindowRecord};
pub use window::{advance_clipped, drive_child_window, Coupler, Timing};
