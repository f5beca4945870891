//! The CUDA backend (feature `cuda`): the renderer contract as CUDA kernels, compiled at run
//! time by NVRTC from the same per-shape description as the WGSL, and held to the CPU reference.
//!
//! - **Source.** [`ShaderShape::march_cuda`](crate::gpu::codegen::ShaderShape::march_cuda): the
//!   static kernels of `shaders/cuda/` (line-for-line ports of `shaders/*.wgsl`, each function
//!   naming the Rust function it ports) around the scene code the shared emitters write in the
//!   CUDA dialect (`gpu/codegen/cuda.rs`). One thread per ray, 8×8 blocks, shading folded into
//!   the march loop as in the WGSL. The scene's numbers are `__constant__` memory when they fit
//!   in its 64 KiB, a global buffer read through `__ldg` otherwise.
//! - **Frame.** [`CudaFramePlan`]: the [`LodCascade`](crate::cascade::LodCascade)'s passes as
//!   launches — per pass the march kernel over the pass, then the hand-down kernel (the port of
//!   `shaders/lod.wgsl`) for the next — with the same dispatch parameters (`GpuParams`) and the
//!   same per-pixel records as the wgpu backend, all on one stream; the records of every pass
//!   come back once, so counts and images are defined exactly as the CPU's.
//! - **Loading.** Nothing of CUDA is needed to build: cudarc loads `libcuda` at run time, and
//!   `libnvrtc` is found by [`Nvrtc::load`] (`NIF_NVRTC_PATH`, the loader's search path, the CUDA
//!   toolkit's folders, pip's `nvidia-cuda-nvrtc-cu12`). A missing driver, device or NVRTC is an
//!   [`Error::Gpu`](crate::Error::Gpu) that says what is missing and how to get it, never a
//!   panic. Compiled modules are cached per shape, so a retrained network of the same shape only
//!   re-uploads its weights.
//!
//! Without the feature [`CudaRenderer`] has the same API and every constructor returns
//! [`Error::NotCompiled`](crate::Error::NotCompiled), which says how to rebuild.
//!
//! ## Why one thread per ray
//!
//! The wavefront or persistent-thread layout (step 7, for WGSL) refills idle SIMD lanes as rays
//! finish. It pays where a warp's rays end at very different steps; this backend starts with the
//! layout the WGSL had when it was written and measured nothing on a device yet, so the choice is
//! the plain one, to be revisited with `bench/device.sh`'s numbers.

mod plan;

#[cfg(feature = "cuda")]
mod device;
#[cfg(feature = "cuda")]
mod nvrtc;
#[cfg(not(feature = "cuda"))]
mod stub;

use nif_core::Scene;

use crate::gpu::codegen::{NetLayout, ShaderShape, WeightBinding};

#[cfg(feature = "cuda")]
pub use device::{CudaRenderer, SineError};
#[cfg(feature = "cuda")]
pub use nvrtc::Nvrtc;
#[doc(hidden)]
pub use plan::{CudaFramePlan, Kernel, Launch};
#[cfg(not(feature = "cuda"))]
pub use stub::{CudaRenderer, Nvrtc};

/// The environment variable naming the device ordinal [`CudaOptions::ordinal`] defaults to.
pub const DEVICE_ENV: &str = "NIF_CUDA_DEVICE";
/// The environment variable naming the NVRTC library, or a folder holding it.
pub const NVRTC_PATH_ENV: &str = "NIF_NVRTC_PATH";

/// Networks with at most this many multiply-adds are unrolled by the CUDA backend's
/// [`NetLayout::Auto`]; wider ones are looped. NVRTC's time grows fast with straight-line code
/// (measured, NVRTC 12.9 on the 2-core development machine, PTX for compute_90: a looped
/// width-32 value net 0.8 s, an unrolled width-16 one, 2.0 k multiply-adds, 9.6 s, and a 1.4 MB
/// unrolled kernel of 66 k multiply-adds 248 s for sm_90), while a looped layer reading
/// `__constant__` weights at warp-uniform addresses costs little more on the device. Not yet
/// measured on a device: `bench/device.sh` prints what each scene's kernel took to build.
pub const CUDA_UNROLL_MAX_MACS: usize = 2_048;

/// Knobs of the CUDA backend.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CudaOptions {
    /// The device; `None`: `NIF_CUDA_DEVICE`, or 0.
    pub ordinal: Option<usize>,
    /// How networks are written; `Auto` unrolls up to [`CUDA_UNROLL_MAX_MACS`].
    pub net_layout: NetLayout,
    /// Read the scene's numbers from global memory even when they fit in constant memory (tests
    /// of that path).
    pub force_global_weights: bool,
    /// The virtual architecture NVRTC compiles for (`compute_90`, `sm_80`, …); `None`: the
    /// device's own, or the newest NVRTC knows below it.
    pub arch: Option<String>,
}

impl CudaOptions {
    /// The device ordinal asked for.
    pub fn device_ordinal(&self) -> usize {
        self.ordinal.unwrap_or_else(|| {
            std::env::var(DEVICE_ENV)
                .ok()
                .and_then(|v| v.trim().parse().ok())
                .unwrap_or(0)
        })
    }

    /// The kernel shape of `scene` under these options.
    pub fn shape(&self, scene: &Scene) -> ShaderShape {
        let layout = match self.net_layout {
            NetLayout::Auto => NetLayout::UnrollUpTo(CUDA_UNROLL_MAX_MACS),
            other => other,
        };
        let mut shape = ShaderShape::of(scene, layout);
        if self.force_global_weights {
            shape.weights = WeightBinding::Storage;
        }
        shape
    }
}
