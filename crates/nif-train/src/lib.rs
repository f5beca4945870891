//! `nif-train`: turns a user's dataset into one `.nif` weight file (`docs/DESIGN.md`,
//! "Compression"): read, normalise, choose the domain model the scene needs, sample the SDF,
//! train both networks with hand-written gradients, measure, write.
//!
//! # Example
//!
//! Compress the tangle-cube sampled on a 16³ grid (a complete grid, so its domain is its box and
//! only a value network is trained), briefly:
//!
//! ```
//! use nif_train::{CompressOptions, Quiet, compress_dataset, tangle_grid};
//!
//! let grid = tangle_grid(16);
//! let opts = CompressOptions { ratio: 20.0, steps: Some(300), ..CompressOptions::default() };
//! let (file, summary) = compress_dataset(&grid, &opts, &mut Quiet)?;
//! assert!(summary.parameters <= 16 * 16 * 16 / 20 + 1);
//! assert_eq!(summary.domain, "box");
//! assert!(summary.psnr_db > 10.0);
//! # let dir = tempfile::tempdir()?;
//! file.write(&dir.path().join("tangle.nif"))?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`compress()`] does the same from a file (`.vti`, `.vtu`, `.vtk`, `.npy`, raw, `.obj`);
//! `examples/compress_file.rs` is a complete program.
//!
//! # Modules
//!
//! - [`dataset`]: the in-memory dataset every reader produces.
//! - [`readers`]: VTK `.vti` / `.vtu`, NumPy `.npy`, raw binary, OBJ boundary surfaces.
//! - [`preprocess`]: normalisation (minimal bounding sphere), δ, L, NaN/Inf checks.
//! - [`boundary`]: boundary-surface extraction from unstructured cells.
//! - [`sdf_sampling`]: signed-distance training samples around a triangle surface.
//! - [`bricks`]: local Lipschitz bounds per brick, measured on the data and the trained network.
//! - [`compress`](mod@compress): the whole pipeline behind `nif compress` and `nif demo`.
//! - [`train`]: forward and backward passes written by hand, Adam, schedules, metrics.
//!
//! Measuring a compressed scene against its source (`nif eval`, `nif baselines`) is not part of
//! compression and lives in `nif-eval`.

pub mod boundary;
pub mod bricks;
pub mod compress;
pub mod dataset;
mod error;
mod memory;
mod obb;
pub mod preprocess;
pub mod readers;
pub mod sdf_sampling;
pub mod train;
mod vec3;

pub use compress::{
    CompressObserver, CompressOptions, DomainChoice, Quiet, Summary, Target, compress,
    compress_dataset, tangle_grid,
};
pub use dataset::{CellKind, Cells, Dataset, GridInfo, TriMesh};
pub use error::{Error, Result};
