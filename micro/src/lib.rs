//! Explicit Lagrangian finite elements for particle impact.
//!
//! Two element families share one time-stepping contract ([`FeModel`]):
//! - [`hex`]: 8-node hexahedra, one-point integration, Flanagan–Belytschko
//!   hourglass control, for 3D scenes (full, half or quarter models);
//! - [`axi`]: 4-node axisymmetric quads, for scenes with an axis of symmetry.
//!
//! Both can conduct heat within each body ([`conduction`], optional).
//!
//! Material physics comes from the `materials` crate (`update_point`).

pub mod axi;
pub mod conduction;
pub mod hex;
pub mod model;

pub use model::*;
