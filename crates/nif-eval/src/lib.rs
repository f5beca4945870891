//! `nif-eval`: how good a compressed scene is against the data it came from.
//!
//! - Field metrics ([`evaluate`]): value PSNR and errors, domain sign accuracy, IoU and Chamfer.
//! - Ground-truth renders: a grid's trilinear interpolant marched finely ([`TrilinearGrid`],
//!   [`march_reference`]), or the isosurface of the cells by marching tetrahedra, ray-traced
//!   through a BVH ([`MeshTracer`]); [`compare_frames`] scores a render against one.
//! - Domain baselines ([`domain_baselines`]): the neural SDF against the exact boundary mesh,
//!   the boundary decimated to the same bytes, and the bounding sphere.
//! - Baseline compressors (feature `baselines`): SZ3, ZFP, SPERR and TTHRESH at nif's ratios.
//!
//! `nif-train` compresses and never depends on this crate; `nif eval` and `nif baselines` are
//! thin commands over it.

#[cfg(feature = "baselines")]
pub mod baselines;
mod domain_baselines;
mod error;
mod isosurface;
mod mesh_tracer;
mod metrics;

pub use domain_baselines::{
    Baseline, BaselineMetrics, DomainModel, domain_baselines, scene_domain_metrics,
};
pub use error::{Error, Result};
pub use isosurface::soup_to_mesh;
pub use mesh_tracer::{ImageMetrics, MeshTracer, color_psnr, compare_frames, march_reference};
pub use metrics::{
    EvalOptions, FieldMetrics, TrilinearGrid, box_mesh, evaluate, reference_isosurface,
    true_boundary,
};
