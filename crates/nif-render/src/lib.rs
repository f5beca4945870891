//! `nif-render`: one renderer contract (DESIGN.md, "The renderer contract"), several backends.
//!
//! - [`march`]: the contract as pure per-ray stage functions (sphere entry, the hybrid
//!   sphere-tracing / ray-marching state machine, shading).
//! - [`ray_loop`]: the contract's ray loop, written once: many rays in lock-step over any
//!   evaluator of the two fields.
//! - [`cascade`]: the level-of-detail cascade ([`cascade::LodCascade`]): the pass plan and the
//!   hand-down between passes.
//! - [`cpu`]: the CPU reference backend, parallel over tiles with rayon.
//! - [`settings`], [`frame`]: what a caller asks for and what every backend returns.
//! - [`output`]: PNG, step heat map with colour bar, OpenEXR.

mod backend;
pub mod bench;
pub mod cascade;
pub mod cpu;
mod error;
pub mod frame;
pub mod gpu;
pub mod march;
pub mod output;
pub mod ray_loop;
pub mod settings;
pub mod stability;

pub use backend::{BackendChoice, BackendKind, Renderer, create_renderer};
pub use error::{Error, Result};
pub use frame::{Frame, FrameStats, PassStats};
pub use gpu::WgpuRenderer;
pub use settings::{MarchMode, RenderSettings, Retraction};
