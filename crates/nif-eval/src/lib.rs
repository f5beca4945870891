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
//!
//! # Example
//!
//! Measure a scene against the grid it stands for — here the exact tangle-cube against its own
//! samples, so the error is only the f32 rounding of the normalisation:
//!
//! ```
//! use nif_core::{Camera, Scene};
//! use nif_eval::{EvalOptions, GroundTruth, compare_frames, evaluate};
//! use nif_render::{CpuRenderer, RenderSettings, Renderer};
//!
//! let scene = Scene::tangle();
//! let grid = nif_train::tangle_grid(17);
//! let field = evaluate(&scene, &grid, &EvalOptions::default())?;
//! assert!(field.psnr_db > 60.0, "{field:?}");
//!
//! // Image metrics: the renderer's frame against the grid's trilinear ground truth.
//! let camera = Camera::orbit(30.0, 20.0, 3.0, 48, 48);
//! let truth = GroundTruth::new(&scene, &grid)?.render(&scene, &camera)?;
//! let frame = CpuRenderer::new().render(&scene, &camera, &RenderSettings::default())?;
//! let image = compare_frames(&frame, &truth)?;
//! assert!(image.image_iou > 0.9, "{image:?}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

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
pub use metrics::{DomainMetrics, EvalOptions, FieldMetrics, evaluate};
pub use report::{EvalReport, ModeMetrics, ReportOptions, evaluate_file};
