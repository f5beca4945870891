//! The CUDA backend's API in a build without the `cuda` feature: every constructor says how to
//! rebuild with it, so callers need no `cfg`.

use nif_core::Scene;

use super::CudaOptions;
use crate::frame::{Frame, PassPixels};
use crate::gpu::codegen::ShaderShape;
use crate::{BackendKind, Error, FrameRequest, Renderer, Result};

/// The CUDA renderer; this build has none ([`Error::NotCompiled`]).
#[derive(Debug)]
pub struct CudaRenderer {
    never: std::convert::Infallible,
}

impl CudaRenderer {
    /// [`Error::NotCompiled`]: this build has no CUDA backend.
    pub fn new() -> Result<Self> {
        Self::with_options(CudaOptions::default())
    }

    /// [`Error::NotCompiled`]: this build has no CUDA backend.
    pub fn with_options(_options: CudaOptions) -> Result<Self> {
        Err(Error::NotCompiled("cuda"))
    }

    /// Never called: no value of this type exists.
    pub fn prepare(&mut self, _scene: &Scene) -> Result<ShaderShape> {
        match self.never {}
    }
}

impl Renderer for CudaRenderer {
    fn kind(&self) -> BackendKind {
        BackendKind::Cuda
    }

    fn device(&self) -> &str {
        match self.never {}
    }

    fn render_frame(&mut self, _: FrameRequest<'_>) -> Result<(Frame, Vec<PassPixels>)> {
        match self.never {}
    }
}

/// NVRTC; this build has none ([`Error::NotCompiled`]).
#[derive(Debug)]
pub struct Nvrtc {
    never: std::convert::Infallible,
}

impl Nvrtc {
    /// [`Error::NotCompiled`]: this build loads no NVRTC.
    pub fn load() -> Result<&'static Self> {
        Err(Error::NotCompiled("cuda"))
    }

    /// Never called: no value of this type exists.
    pub fn compile_ptx(&self, _source: &str, _arch: &str, _name: &str) -> Result<String> {
        match self.never {}
    }
}
