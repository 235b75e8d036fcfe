//! 3D explicit finite elements on 8-node hexahedra.
//!
//! - [`mesh`]: the mesh type and meshers (O-grid sphere, graded block, box,
//!   O-grid cylinder), merging into multi-body models;
//! - [`element`]: one-point hex with Flanagan–Belytschko gradient, viscous
//!   hourglass control and bulk viscosity;
//! - [`conduction`]: implicit heat conduction within each body (optional,
//!   `HexModelSpec::conduction`);
//! - [`contact`]: symmetric penalty node-to-surface contact;
//! - [`solver`]: [`HexModel`], the central-difference time stepper;
//! - [`scene`]: ready-made impact scenes and the benchmark model.
//!
//! Building scenes (see `micro/tests/hex_*.rs` for complete, checked runs):
//!
//! ```text
//! // Sphere on a graded block, quarter model, contact and absorbing far faces:
//! let mut scene = ImpactScene::cold_spray(&lib);   // paper.fe on paper.al2024, 500 m/s
//! scene.sphere_n = 12;                             // elements along the central cube edge
//! let mut model = scene.build()?;                  // HexModel: impl FeModel
//! while model.time() < 40e-9 { model.step()?; }
//! let fields = model.fields();                     // micro::Fields, CellKind::Hex8
//! let energy = model.energy();                     // micro::EnergyAccount
//!
//! // Any scene by hand: meshes → merge → spec → model.
//! let (mesh, elem_body) = HexMesh::merge(&[&hex_sphere(c, r, n, Part::Quarter),
//!                                         &graded_block(xr, yr, zr, h, ext, 1.2, Part::Quarter)]);
//! let mut spec = HexModelSpec::new(mesh, elem_body, vec![particle_body, substrate_body]);
//! spec.symmetry = vec![SymmetryPlane { axis: 0, coord: 0.0 }, SymmetryPlane { axis: 1, coord: 0.0 }];
//! spec.contact = vec![(0, 1)];
//! spec.non_reflecting = faces;                     // e.g. mesh.faces_where(|p| p[2] == z_bottom)
//!
//! // Taylor bar: cylinder(r, l, n_radial, n_axial, Part::Quarter), two symmetry
//! // planes, RigidWall { axis: 2, coord: 0.0, normal_sign: 1.0 }, body velocity −z.
//! // Plate column: box_mesh(1, 1, nz, ..), roller SymmetryPlanes on the four
//! // sides, two bodies on one mesh (the shared node starts at the mean velocity).
//! ```

#![allow(clippy::needless_range_loop)]

pub mod conduction;
pub mod contact;
pub mod element;
pub mod mesh;
pub mod scene;
pub mod solver;

pub use conduction::{ConductionSpec, ConductionStats};
pub use mesh::{box_mesh, cylinder, graded_block, hex_sphere, HexMesh, Part};
pub use scene::{bench_model, ImpactScene};
pub use solver::{
    run_until, BodySpec, HexModel, HexModelSpec, PrescribedVelocity, RigidWall, SymmetryPlane,
};
