//! `nif-train`: turns a user's dataset into one `.nif` weight file.
//!
//! - [`dataset`]: the in-memory dataset every reader produces.
//! - [`readers`]: VTK `.vti` / `.vtu`, NumPy `.npy`, raw binary, OBJ boundary surfaces.
//! - [`preprocess`]: normalisation (minimal bounding sphere), δ, L, NaN/Inf checks.
//! - `baselines` (feature `baselines`): SZ3, ZFP, SPERR and TTHRESH at nif's ratios.
//! - [`boundary`]: boundary-surface extraction from unstructured cells.
//! - [`sdf_sampling`]: signed-distance training samples around a triangle surface.
//! - [`compress`]: the whole pipeline behind `nif compress` and `nif demo`.
//! - [`train`]: forward and backward passes written by hand, Adam, schedules, metrics.

#[cfg(feature = "baselines")]
pub mod baselines;
pub mod boundary;
pub mod compress;
pub mod dataset;
pub mod domain_baselines;
mod error;
pub mod eval;
pub mod isosurface;
pub mod preprocess;
pub mod readers;
pub mod sdf_sampling;
pub mod train;

pub use dataset::{CellKind, Cells, Dataset, GridInfo, TriMesh};
pub use error::{Error, Result};
