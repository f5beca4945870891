//! `nif-eval`: how good a compressed scene is against the data it came from.
//!
//! - [`evaluate_file`]: everything `nif eval` measures, as one [`EvalReport`] (its JSON is what
//!   `nif eval --json` prints), with [`ReportOptions`]:
//!   - field metrics ([`evaluate`], [`FieldMetrics`]): value PSNR and errors, domain sign
//!     accuracy, IoU and Chamfer distance, in normalised space;
//!   - image metrics per marching mode ([`ModeMetrics`], from [`compare_frames`]'s
//!     [`ImageMetrics`]) against a [`GroundTruth`] render: a grid's trilinear interpolant
//!     marched finely, or the isosurface of the cells by marching tetrahedra, ray-traced
//!     through a BVH ([`MeshTracer`]);
//!   - optionally, the domain baselines ([`DomainBaselineRow`]): the scene's domain against the
//!     exact boundary mesh, the boundary decimated with meshoptimizer to the same bytes, and the
//!     bounding sphere, on the same points and cameras.
//! - `baselines` (feature `baselines`): SZ3, ZFP, SPERR and TTHRESH at nif's compression
//!   ratios, measured as `nif compress` measures nif. The feature builds their C/C++ sources and
//!   needs `cmake`, `libclang-dev` and `libzstd-dev`; nothing else here does.
//!
//! `nif-train` compresses and does not depend on this crate; `nif eval` and `nif baselines`
//! parse arguments, call it and print.

#[cfg(feature = "baselines")]
pub mod baselines;
mod domain_baselines;
mod domain_images;
mod error;
mod ground_truth;
mod isosurface;
mod mesh_tracer;
mod metrics;
mod report;

pub use domain_baselines::BaselineMetrics;
pub use domain_images::{DomainBaselineRow, OUTSIDE_TOLERANCE};
pub use error::{Error, Result};
pub use ground_truth::GroundTruth;
pub use mesh_tracer::{ImageMetrics, MeshTracer, color_psnr, compare_frames};
pub use metrics::{EvalOptions, FieldMetrics, evaluate};
pub use report::{EvalReport, ModeMetrics, ReportOptions, evaluate_file};
