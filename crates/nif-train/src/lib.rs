//! `nif-train`: turns a user's dataset into one `.nif` weight file.
//!
//! - [`dataset`]: the in-memory dataset every reader produces.
//! - [`readers`]: VTK `.vti` / `.vtu`, NumPy `.npy`, raw binary, OBJ boundary surfaces.
//! - [`preprocess`]: normalisation (minimal bounding sphere), δ, L, NaN/Inf checks.
//! - [`boundary`]: boundary-surface extraction from unstructured cells.
//! - [`sdf_sampling`]: signed-distance training samples around a triangle surface.
//! - [`compress`]: the whole pipeline behind `nif compress` and `nif demo`.
//! - [`train`]: forward and backward passes written by hand, Adam, schedules, metrics.
//!
//! Measuring a compressed scene against its source (`nif eval`, `nif baselines`) is not part of
//! compression and lives in `nif-eval`.

pub mod boundary;
pub mod compress;
pub mod dataset;
mod error;
pub mod preprocess;
pub mod readers;
pub mod sdf_sampling;
pub mod train;

pub use dataset::{CellKind, Cells, Dataset, GridInfo, TriMesh};
pub use error::{Error, Result};
