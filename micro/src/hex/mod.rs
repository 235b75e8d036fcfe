//! 3D explicit finite elements on 8-node hexahedra.
//!
//! - [`mesh`]: the mesh type and meshers (O-grid sphere, graded block, box,
//!   O-grid cylinder), merging into multi-body models;
//! - [`element`]: one-point hex with Flanagan–Belytschko gradient, viscous
//!   hourglass control and bulk viscosity;
//! - [`contact`]: symmetric penalty node-to-surface contact;
//! - [`solver`]: [`HexModel`], the central-difference time stepper;
//! - [`scene`]: ready-made impact scenes and the benchmark model.

#![allow(clippy::needless_range_loop)]

pub mod contact;
pub mod element;
pub mod mesh;
pub mod scene;
pub mod solver;

pub use mesh::{box_mesh, cylinder, graded_block, hex_sphere, HexMesh, Part};
pub use scene::{bench_model, ImpactScene};
pub use solver::{
    run_until, BodySpec, HexModel, HexModelSpec, PrescribedVelocity, RigidWall, SymmetryPlane,
};
