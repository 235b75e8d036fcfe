//! Axisymmetric explicit FE: 4-node quads in the (r, z) half-plane revolved
//! about the z axis (r = 0). Impacts travel along −z.
//!
//! - [`mesh`]: the mesh type and meshers (half-disc, graded substrate, rectangle);
//! - [`element`]: the one-point quad kernels (rates, forces, hourglass, dt);
//! - [`conduction`]: implicit heat conduction within each body (optional);
//! - [`contact`]: frictionless penalty node-to-segment contact;
//! - [`solver`]: [`AxiModel`], the central-difference driver ([`crate::FeModel`]);
//! - [`scenes`]: ready-made specs (sphere on substrate, Taylor bar, plate column).
//!
//! Internally every extensive quantity (mass, force, energy, volume) is per
//! radian; [`crate::FeModel::energy`] and [`crate::FeModel::fields`] report
//! the full revolution (× 2π).
//!
//! ```no_run
//! use micro::axi::{AxiModel, SphereImpact};
//! use micro::FeModel;
//! let lib = materials::MaterialLibrary::load_dir("cases/materials").unwrap();
//! let mut scene = SphereImpact::new(
//!     lib.get("paper.fe").unwrap().clone(),
//!     lib.get("paper.al2024").unwrap().clone(),
//!     20e-6, // diameter, m
//!     500.0, // impact speed, m/s (along −z)
//! );
//! scene.elems_per_radius = 20; // substrate fine size = R / 20
//! let mut model = AxiModel::new(scene.spec()).unwrap();
//! model.run_to(40e-9).unwrap();
//! println!("{:?}", model.energy());
//! ```
//!
//! A spec can also be assembled by hand: meshes from [`AxiMesh`], one
//! [`BodySpec`] per mesh part ([`AxiModelSpec::new`]), then boundary
//! conditions (`fixed_nodes`, `rigid_walls`, `symmetry`, `non_reflecting`,
//! `prescribed`), `contact_pairs` and `params`.

pub mod conduction;
pub mod contact;
pub mod element;
pub mod mesh;
pub mod scenes;
pub mod solver;

pub use conduction::{ConductionSpec, ConductionStats};
pub use mesh::AxiMesh;
pub use scenes::{bench_model, plate_column, taylor_bar, SphereImpact};
pub use solver::{AxiModel, AxiModelSpec, BodySpec, Line, PrescribedVelocity, RigidWall};
