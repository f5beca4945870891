//! `nif-core`: the parts every nif crate agrees on (DESIGN.md).
//!
//! - [`nets`]: the value network fΘ and the domain network gΦ, their shapes, sizing from a
//!   compression ratio, initialisation and CPU inference (one point or a batch).
//! - [`fields`]: analytic stand-ins for both roles, in world coordinates.
//! - [`lipschitz`]: Lipschitz bounds of the fields, sampled or certified from a network's weights.
//! - [`scene`]: value field + domain SDF + normalisation + isovalue + L + δ, in normalised space.
//! - [`camera`]: a pinhole camera, orbits and Fibonacci-sphere views.
//! - [`weights`]: the `.nif` weight file (safetensors + JSON metadata).

pub mod camera;
mod error;
pub mod fields;
pub mod lipschitz;
pub mod nets;
pub mod scene;
pub mod weights;

pub use camera::Camera;
pub use error::{Error, Result};
pub use fields::{AnalyticSdf, AnalyticValue};
pub use glam::Vec3;
pub use nets::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
pub use scene::{DomainSdf, Normalisation, QueryScratch, Scene, ValueField};
