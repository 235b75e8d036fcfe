//! Axisymmetric explicit FE: 4-node quads in the (r, z) half-plane revolved
//! about the z axis (r = 0). Impacts travel along −z.
//!
//! - [`mesh`]: the mesh type and meshers (half-disc, graded substrate, rectangle);
//! - [`element`]: the one-point quad kernels (rates, forces, hourglass, dt);
//! - [`contact`]: frictionless penalty node-to-segment contact;
//! - [`solver`]: [`AxiModel`], the central-difference driver ([`crate::FeModel`]);
//! - [`scenes`]: ready-made specs (sphere on substrate, Taylor bar, plate column).

pub mod contact;
pub mod element;
pub mod mesh;
pub mod scenes;
pub mod solver;

pub use mesh::AxiMesh;
pub use scenes::{bench_model, plate_column, taylor_bar, SphereImpact};
pub use solver::{AxiModel, AxiModelSpec, BodySpec, Line, PrescribedVelocity, RigidWall};
