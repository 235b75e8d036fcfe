//! Material models shared by splat's solvers: pure functions, no solver state.
//!
//! Units are SI throughout: Pa, kg/m³, K, J/(kg·K), s. Stress tensors are
//! symmetric and stored as [`Sym6`] in Voigt order `xx, yy, zz, xy, yz, zx`
//! with tensor (not engineering) shear components. Tension is positive in
//! stress; pressure `p = -tr(σ)/3` is positive in compression.

pub mod damage;
pub mod elastic;
pub mod eos;
pub mod jc;
pub mod library;
pub mod point;
pub mod tensor;
pub mod thermal;

pub use damage::JcDamage;
pub use elastic::Elastic;
pub use eos::{Eos, MieGruneisen};
pub use jc::{radial_return, JohnsonCook, ReturnMap};
pub use library::{Material, MaterialError, MaterialLibrary, Strength};
pub use point::{update_point, PointInput, PointOutcome, PointState};
pub use tensor::Sym6;
