//! splat: multiscale simulation of metal particle deposition in thermal spraying.
//!
//! The library behind the `splat` CLI: case files, scenes, the run loop,
//! output and checkpoints. Solvers live in the `micro` and `nano` crates.

pub mod bench;
pub mod case;
pub mod checkpoint;
pub mod converge;
pub mod coupled;
pub mod fuzzing;
pub mod isolate;
pub mod metrics;
pub mod output;
pub mod plot;
pub mod reduction;
pub mod replay;
pub mod run;
pub mod scene;
pub mod scene_coupled;
pub mod scene_sph;
pub mod sim;
pub mod stress;
pub mod units;
pub mod validate;
