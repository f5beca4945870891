//! `nif-core`: the parts every nif crate agrees on (`docs/DESIGN.md`): the two networks and their
//! CPU inference, analytic stand-ins, the scene a renderer draws, the camera, and the `.nif` file
//! that holds a compressed scene.
//!
//! # Example
//!
//! A scene is a value field, a domain SDF, a normalisation, an isovalue, a Lipschitz bound L and
//! a marching step δ. Save one as a `.nif` file and load it back:
//!
//! ```
//! use nif_core::{NifFile, Precision, Scene, Vec3};
//!
//! let scene = Scene::tangle(); // the paper's analytic tangle-cube in its box
//! assert!(scene.sdf_at(Vec3::ZERO) < 0.0); // negative: inside the domain
//! # let dir = tempfile::tempdir()?;
//! let path = dir.path().join("tangle.nif");
//! NifFile::new(scene.clone(), Precision::F32).write(&path)?; // atomic: temp file + rename
//! let back = NifFile::read(&path)?; // strict: a bad file is an error that says what is wrong
//! assert_eq!(back.scene.iso, scene.iso);
//! assert_eq!(back.scene.value_at(Vec3::ZERO), scene.value_at(Vec3::ZERO));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Modules
//!
//! - [`nets`]: the value network fΘ and the domain network gΦ, their shapes and layouts, sizing
//!   from a compression ratio, initialisation and CPU inference (one point or a batch).
//! - [`fields`]: analytic stand-ins for both roles, in world coordinates.
//! - [`bricks`]: per-brick (local) Lipschitz bounds of the value field, for longer safe steps.
//! - [`lipschitz`]: Lipschitz bounds of the fields, sampled or certified from a network's weights.
//! - [`scene`]: value field + domain SDF + normalisation + isovalue + L + δ, in normalised space.
//! - [`camera`]: a pinhole camera, orbits and Fibonacci-sphere views.
//! - [`weights`]: the `.nif` weight file (safetensors + JSON metadata).
//! - [`files`]: atomic writes of every output, with the permissions a user expects.

pub mod bricks;
pub mod camera;
mod error;
pub mod fields;
pub mod files;
pub mod lipschitz;
pub mod memory;
pub mod nets;
pub mod scene;
pub mod weights;

pub use bricks::LipschitzBricks;
pub use camera::Camera;
pub use error::{Error, Result};
pub use fields::{AnalyticSdf, AnalyticValue};
pub use glam::Vec3;
pub use nets::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
pub use scene::{DomainSdf, Normalisation, QueryScratch, Scene, ValueField};
pub use weights::{NifFile, Precision};
