//! `nif-render`: one renderer contract (`docs/DESIGN.md`, "The renderer contract"), several
//! backends: the CPU reference, WGSL compute shaders on any GPU through wgpu, and CUDA (feature
//! `cuda`). Every backend returns the same [`Frame`]: colour, depth, hit mask and exact per-pixel
//! counts of steps and queries, so two backends compare number for number.
//!
//! # Example
//!
//! Render the built-in tangle-cube with the backend `auto` picks, then save it:
//!
//! ```
//! use nif_core::{Camera, Scene};
//! use nif_render::{BackendChoice, MarchMode, RenderSettings, create_renderer};
//!
//! let scene = Scene::tangle();
//! let camera = Camera::orbit(30.0, 20.0, 3.0, 64, 48);
//! let mut chosen = create_renderer(BackendChoice::Auto)?; // never fails: falls back to the CPU
//! println!("{}", chosen.reason);
//! let frame = chosen
//!     .renderer
//!     .render(&scene, &camera, &RenderSettings::mode(MarchMode::Combined))?;
//! assert_eq!(frame.color.len(), 64 * 48);
//! assert!(frame.stats.hits > 0 && frame.stats.queries_per_pixel() > 0.0);
//! # let dir = tempfile::tempdir()?;
//! nif_render::output::write_png(&dir.path().join("tangle.png"), 64, 48, &frame.color)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `examples/render_file.rs` renders a `.nif` file the same way.
//!
//! # Modules
//!
//! - [`march`]: the contract as pure per-ray stage functions (sphere entry, the hybrid
//!   sphere-tracing / ray-marching state machine, shading).
//! - [`ray_loop`]: the contract's ray loop, written once: many rays in lock-step over any
//!   evaluator of the two fields.
//! - [`cascade`]: the level-of-detail cascade ([`cascade::LodCascade`]): the pass plan and the
//!   hand-down between passes.
//! - [`cpu`]: the CPU reference backend, parallel over tiles with rayon.
//! - [`gpu`]: the wgpu backend ([`WgpuRenderer`]).
//! - [`cuda`]: the CUDA backend ([`CudaRenderer`], feature `cuda`; without it, an error that says
//!   how to rebuild).
//! - [`settings`], [`frame`]: what a caller asks for and what every backend returns.
//! - [`output`]: PNG, step heat map with colour bar, OpenEXR.

mod backend;
#[doc(hidden)]
pub mod bench;
pub mod cascade;
pub mod cpu;
pub mod cuda;
mod error;
pub mod frame;
pub mod gpu;
pub mod march;
pub mod output;
pub mod ray_loop;
pub mod settings;
#[doc(hidden)]
pub mod stability;

pub use backend::{
    BackendChoice, BackendKind, ChosenRenderer, FrameRequest, Renderer, create_renderer,
};
pub use cpu::CpuRenderer;
pub use cuda::CudaRenderer;
pub use error::{Error, Result};
pub use frame::{Frame, FrameStats, PassPixels, PassStats};
pub use gpu::WgpuRenderer;
pub use settings::{BoxClip, MarchMode, RenderSettings, Retraction};
