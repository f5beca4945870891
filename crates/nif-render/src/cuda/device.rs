//! The CUDA renderer on a device: the driver checked for before any call (cudarc panics when
//! `libcuda` is missing), a context and stream, modules compiled per shape and cached, the frame
//! buffers grown as frames need, and one frame as its [`CudaFramePlan`]'s launches on one stream.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::time::Instant;

use cudarc::driver::{
    CudaContext, CudaFunction, CudaModule, CudaSlice, CudaStream, DeviceRepr, DriverError,
    LaunchConfig, PinnedHostSlice, PushKernelArg,
};
use cudarc::nvrtc::Ptx;
use nif_core::Scene;

use super::CudaOptions;
use super::nvrtc::Nvrtc;
use super::plan::{CudaFramePlan, Kernel, Launch};
use crate::frame::{Frame, FrameStats, PassPixels};
use crate::gpu::codegen::cuda::{BLOCK, MARCH_KERNEL, UPSCALE_KERNEL, WEIGHTS_SYMBOL};
use crate::gpu::codegen::{ShaderShape, WeightBinding};
use crate::gpu::layout::GpuParams;
use crate::{BackendKind, Error, FrameRequest, Renderer, Result};

// SAFETY: `GpuParams` is `#[repr(C)]` plain data (`Pod`), laid out as `struct Params` of
// `shaders/cuda/common.cu` (`tests/cuda_host.rs` checks the size and offsets with the C++
// compiler), so the kernels may take it by value.
#[expect(
    unsafe_code,
    reason = "declaring a plain-data struct a kernel argument"
)]
unsafe impl DeviceRepr for GpuParams {}

/// Modules cached at most; the cache is emptied beyond this.
const MAX_MODULES: usize = 16;

/// A compiled and loaded translation unit of one shape.
struct Loaded {
    module: Arc<CudaModule>,
    march: CudaFunction,
    upscale: CudaFunction,
}

/// Device buffers sized for the largest frame so far.
struct Buffers {
    /// Four words per record.
    records: CudaSlice<u32>,
    /// Four floats per record.
    lod_state: CudaSlice<f32>,
    start: CudaSlice<f32>,
    /// The scene's numbers when they live in global memory.
    global_weights: CudaSlice<f32>,
    /// Page-locked host memory the records come back to.
    host: PinnedHostSlice<u32>,
}

/// The CUDA renderer.
pub struct CudaRenderer {
    ctx: Arc<CudaContext>,
    stream: Arc<CudaStream>,
    name: String,
    arch: String,
    nvrtc: &'static Nvrtc,
    options: CudaOptions,
    modules: HashMap<ShaderShape, Loaded>,
    buffers: Option<Buffers>,
    /// The shape and numbers symbol `W` holds now.
    uploaded: Option<(ShaderShape, Vec<f32>)>,
}

impl std::fmt::Debug for CudaRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CudaRenderer")
            .field("device", &self.name)
            .field("arch", &self.arch)
            .field("modules", &self.modules.len())
            .finish_non_exhaustive()
    }
}

/// A driver error as this crate's, saying what was being done.
fn driver(what: &str) -> impl Fn(DriverError) -> Error + '_ {
    move |e| Error::Gpu(format!("CUDA: {what}: {e}"))
}

/// Whether the driver library loads; checked before any cudarc call, which would panic.
#[expect(unsafe_code, reason = "cudarc's presence check is an unsafe FFI probe")]
fn driver_present() -> bool {
    // SAFETY: only tries to open the library.
    unsafe { cudarc::driver::sys::is_culib_present() }
}

impl CudaRenderer {
    /// A renderer on the device `NIF_CUDA_DEVICE` (or 0) with default options.
    ///
    /// # Errors
    /// [`Error::Gpu`] naming what is missing: the NVIDIA driver (`libcuda`), a device, or NVRTC.
    pub fn new() -> Result<Self> {
        Self::with_options(CudaOptions::default())
    }

    /// A renderer with these options.
    ///
    /// # Errors
    /// As [`Self::new`].
    pub fn with_options(options: CudaOptions) -> Result<Self> {
        if !driver_present() {
            return Err(Error::Gpu(
                "CUDA: the NVIDIA driver's library (libcuda.so.1) was not found: no NVIDIA \
                 driver is installed, or the loader cannot see it (LD_LIBRARY_PATH); install \
                 the driver, or use `--backend wgpu` or `--backend cpu`"
                    .into(),
            ));
        }
        let nvrtc = Nvrtc::load()?;
        let ordinal = options.device_ordinal();
        // cudarc panics on a driver too old for a function it loads; a panic here is an error.
        let ctx = catch_unwind(AssertUnwindSafe(|| CudaContext::new(ordinal)))
            .map_err(|_| {
                Error::Gpu(
                    "CUDA: the driver lacks a function cudarc needs (a driver older than \
                     CUDA 12.8?); update the NVIDIA driver"
                        .into(),
                )
            })?
            .map_err(|e| {
                Error::Gpu(format!(
                    "CUDA: no device {ordinal} ({e}); check `nvidia-smi` and {}",
                    super::DEVICE_ENV
                ))
            })?;
        let name = ctx.name().map_err(driver("reading the device's name"))?;
        let cc = ctx
            .compute_capability()
            .map_err(driver("reading the compute capability"))?;
        let arch = match &options.arch {
            Some(a) => a.clone(),
            None => nvrtc.arch_for(cc)?,
        };
        let stream = ctx.default_stream();
        Ok(Self {
            ctx,
            stream,
            name: format!("{name} (sm_{}{}, CUDA)", cc.0, cc.1),
            arch,
            nvrtc,
            options,
            modules: HashMap::new(),
            buffers: None,
            uploaded: None,
        })
    }

    /// The architecture the kernels are compiled for.
    pub fn arch(&self) -> &str {
        &self.arch
    }

    /// The NVRTC in use.
    pub fn nvrtc(&self) -> &'static Nvrtc {
        self.nvrtc
    }

    /// Compiles (or finds in the cache) the kernels for `scene`'s shape; returns the shape.
    /// [`Renderer::render`] does this on demand; calling it first keeps compile time out of a
    /// timed frame.
    pub fn prepare(&mut self, scene: &Scene) -> Result<ShaderShape> {
        let shape = self.options.shape(scene);
        self.module(&shape)?;
        Ok(shape)
    }

    fn module(&mut self, shape: &ShaderShape) -> Result<&Loaded> {
        if !self.modules.contains_key(shape) {
            let ptx =
                self.nvrtc
                    .compile_ptx(&shape.march_cuda(), &self.arch, &shape.to_string())?;
            let load = format!("loading the kernels for {shape}");
            let module = self
                .ctx
                .load_module(Ptx::from_src(ptx))
                .map_err(driver(&load))?;
            let march = module.load_function(MARCH_KERNEL).map_err(driver(&load))?;
            let upscale = module
                .load_function(UPSCALE_KERNEL)
                .map_err(driver(&load))?;
            if self.modules.len() >= MAX_MODULES {
                self.modules.clear();
            }
            self.modules.insert(
                shape.clone(),
                Loaded {
                    module,
                    march,
                    upscale,
                },
            );
            // A new module's `W` holds nothing yet.
            self.uploaded = None;
        }
        self.modules
            .get(shape)
            .ok_or_else(|| Error::Gpu(format!("CUDA: no module for {shape}")))
    }

    /// Makes sure the buffers hold `records` records, `start` start depths and `weights`
    /// floats of global weights.
    #[expect(
        unsafe_code,
        reason = "page-locked host memory is handed out uninitialised"
    )]
    fn ensure_buffers(&mut self, records: usize, start: usize, weights: usize) -> Result<()> {
        let fits = self.buffers.as_ref().is_some_and(|b| {
            b.records.len() >= 4 * records
                && b.start.len() >= start
                && b.global_weights.len() >= weights
        });
        if fits {
            return Ok(());
        }
        let old = self.buffers.take();
        let records = (4 * records).max(old.as_ref().map_or(0, |b| b.records.len()));
        let start = start.max(old.as_ref().map_or(1, |b| b.start.len()));
        let weights = weights.max(old.as_ref().map_or(1, |b| b.global_weights.len()));
        drop(old);
        let what = format!("allocating frame buffers ({} records)", records / 4);
        let s = &self.stream;
        self.buffers = Some(Buffers {
            records: s.alloc_zeros(records).map_err(driver(&what))?,
            lod_state: s.alloc_zeros(records).map_err(driver(&what))?,
            start: s.alloc_zeros(start).map_err(driver(&what))?,
            global_weights: s.alloc_zeros(weights).map_err(driver(&what))?,
            // SAFETY: written by the device before it is read (`render` copies into it first).
            // Flags 0: cached memory, fast for the CPU to read (not write-combined).
            host: unsafe { self.ctx.alloc_pinned_with_flags(records, 0) }.map_err(driver(&what))?,
        });
        // A new global buffer holds nothing yet.
        self.uploaded = None;
        Ok(())
    }

    /// Writes the scene's numbers to symbol `W` (or to the global buffer `W` points to) when
    /// they are not there already.
    #[expect(
        unsafe_code,
        reason = "viewing a module's symbol as floats or as a pointer"
    )]
    fn upload(&mut self, plan: &CudaFramePlan) -> Result<()> {
        let shape = plan.shape();
        if self
            .uploaded
            .as_ref()
            .is_some_and(|(s, w)| s == shape && w == plan.weights())
        {
            return Ok(());
        }
        let (Some(loaded), Some(bufs)) = (self.modules.get(shape), self.buffers.as_mut()) else {
            return Err(Error::Gpu(
                "CUDA: upload before the module or buffers".into(),
            ));
        };
        let what = format!("uploading the numbers of {shape}");
        let mut symbol = loaded
            .module
            .get_global(WEIGHTS_SYMBOL, &self.stream)
            .map_err(driver(&what))?;
        let weights = plan.weights();
        match shape.weights {
            WeightBinding::Uniform => {
                // SAFETY: `W` is `__constant__ float W[N]` with N = the shape's parameter count.
                let mut floats = unsafe { symbol.transmute_mut::<f32>(weights.len()) }
                    .ok_or_else(|| Error::Gpu(format!("CUDA: {what}: W is too small")))?;
                self.stream
                    .memcpy_htod(weights, &mut floats)
                    .map_err(driver(&what))?;
            }
            WeightBinding::Storage => {
                let mut dst = bufs.global_weights.slice_mut(0..weights.len());
                self.stream
                    .memcpy_htod(weights, &mut dst)
                    .map_err(driver(&what))?;
                let (ptr, _sync) =
                    cudarc::driver::DevicePtr::device_ptr(&bufs.global_weights, &self.stream);
                // SAFETY: `W` is `__constant__ const float* W`, one device address.
                let mut address = unsafe { symbol.transmute_mut::<u64>(1) }
                    .ok_or_else(|| Error::Gpu(format!("CUDA: {what}: W is no pointer")))?;
                self.stream
                    .memcpy_htod(&[ptr], &mut address)
                    .map_err(driver(&what))?;
            }
        }
        self.uploaded = Some((shape.clone(), weights.to_vec()));
        Ok(())
    }

    /// Runs `launches` of `plan` and copies the first `records` records back, and with `lod`
    /// as many LoD states (else none).
    #[expect(unsafe_code, reason = "launching kernels is unchecked FFI")]
    fn run(
        &mut self,
        plan: &CudaFramePlan,
        launches: &[Launch],
        records: usize,
        lod: bool,
    ) -> Result<crate::gpu::layout::Readback> {
        let shape = plan.shape();
        let (Some(loaded), Some(bufs)) = (self.modules.get(shape), self.buffers.as_mut()) else {
            return Err(Error::Gpu(
                "CUDA: a frame before its module or buffers".into(),
            ));
        };
        let launch_err = format!("running the kernels for {shape}");
        for launch in launches {
            let cfg = LaunchConfig {
                grid_dim: (launch.grid.0, launch.grid.1, 1),
                block_dim: (BLOCK.0, BLOCK.1, 1),
                shared_mem_bytes: 0,
            };
            let params = launch.params;
            let mut b;
            match launch.kernel {
                Kernel::March => {
                    b = self.stream.launch_builder(&loaded.march);
                    b.arg(&params)
                        .arg(&mut bufs.records)
                        .arg(&mut bufs.lod_state)
                        .arg(&bufs.start);
                }
                Kernel::Upscale => {
                    b = self.stream.launch_builder(&loaded.upscale);
                    b.arg(&params).arg(&bufs.lod_state).arg(&mut bufs.start);
                }
            }
            // SAFETY: the arguments are those of the kernel's signature in
            // `shaders/cuda/{march,lod}.cu`, the buffers hold every record and start depth
            // the plan's passes index (`ensure_buffers`), and the kernels check their bounds.
            unsafe { b.launch(cfg) }.map_err(driver(&launch_err))?;
        }
        let words = 4 * records;
        let src = bufs.records.slice(0..words);
        self.stream
            .memcpy_dtoh(&src, &mut bufs.host)
            .map_err(driver(&launch_err))?;
        self.stream.synchronize().map_err(driver(&launch_err))?;
        let host = bufs.host.as_slice().map_err(driver(&launch_err))?;
        let records = bytemuck::cast_slice(&host[..words]).to_vec();
        let lod_state = if lod {
            let state = self
                .stream
                .clone_dtoh(&bufs.lod_state.slice(0..words))
                .map_err(driver(&launch_err))?;
            bytemuck::cast_slice(&state).to_vec()
        } else {
            Vec::new()
        };
        Ok((records, lod_state))
    }
}

/// The largest absolute errors of the fast sine and cosine against `sinf` / `cosf` on a range
/// ([`CudaRenderer::sine_error`]).
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SineError {
    /// `nif_sin` against `sinf`.
    pub sin: f32,
    /// `nif_cos` against `cosf`.
    pub cos: f32,
    /// `__sinf` without the range reduction, against `sinf`.
    pub bare_sin: f32,
}

/// The kernel of [`CudaRenderer::sine_error`]: `n` points evenly over [−range, range].
const SINE_ERROR_CU: &str = r#"
extern "C" __global__ void sine_error(float range, unsigned n, unsigned* out) {
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) {
        return;
    }
    const float x = -range + 2.0f * range * (((float)i + 0.5f) / (float)n);
    // Non-negative floats order as their bits.
    atomicMax(&out[0], __float_as_uint(fabsf(nif_sin(x) - sinf(x))));
    atomicMax(&out[1], __float_as_uint(fabsf(nif_cos(x) - cosf(x))));
    atomicMax(&out[2], __float_as_uint(fabsf(__sinf(x) - sinf(x))));
}
"#;

impl CudaRenderer {
    /// Measures the fast sine of the kernels against `sinf` at `n` points over [−range, range]
    /// on the device (`tests/cuda_parity.rs`, `bench/device.sh`).
    #[doc(hidden)]
    #[expect(unsafe_code, reason = "launching a kernel is unchecked FFI")]
    pub fn sine_error(&mut self, range: f32, n: u32) -> Result<SineError> {
        let src = format!("{}\n{SINE_ERROR_CU}", crate::gpu::codegen::cuda::COMMON_CU);
        let ptx = self.nvrtc.compile_ptx(&src, &self.arch, "the sine test")?;
        let what = "measuring the fast sine";
        let module = self
            .ctx
            .load_module(Ptx::from_src(ptx))
            .map_err(driver(what))?;
        let f = module.load_function("sine_error").map_err(driver(what))?;
        let mut out = self.stream.alloc_zeros::<u32>(3).map_err(driver(what))?;
        let mut b = self.stream.launch_builder(&f);
        b.arg(&range).arg(&n).arg(&mut out);
        // SAFETY: the arguments are the kernel's; it writes `out[0..3]` only.
        unsafe { b.launch(LaunchConfig::for_num_elems(n)) }.map_err(driver(what))?;
        let e = self.stream.clone_dtoh(&out).map_err(driver(what))?;
        Ok(SineError {
            sin: f32::from_bits(e[0]),
            cos: f32::from_bits(e[1]),
            bare_sin: f32::from_bits(e[2]),
        })
    }
}

impl Renderer for CudaRenderer {
    fn kind(&self) -> BackendKind {
        BackendKind::Cuda
    }

    fn device(&self) -> &str {
        &self.name
    }

    /// Every pass's records are read back anyway (the last pass's are the image); with
    /// `keep_passes` they are kept.
    fn render_frame(&mut self, request: FrameRequest<'_>) -> Result<(Frame, Vec<PassPixels>)> {
        let started = Instant::now();
        let plan = CudaFramePlan::new(
            request.scene,
            request.camera,
            request.settings,
            &self.options,
        )?;
        self.module(plan.shape())?;
        self.ensure_buffers(plan.records(), plan.start_len(), plan.weights().len())?;
        self.upload(&plan)?;
        let mut plan = plan;
        if let Some(before) = plan.decision() {
            let head = plan.launches()[..before].to_vec();
            let (records, lod) = self.run(&plan, &head, plan.decision_records(), true)?;
            plan.decide(&records, &lod);
        }
        let rest = plan.rest().to_vec();
        let (records, _) = self.run(&plan, &rest, plan.records(), false)?;
        let stats = FrameStats {
            backend: BackendKind::Cuda.name().into(),
            device: self.name.clone(),
            mode: request.settings.mode.name().into(),
            ..FrameStats::default()
        };
        let mut frame = plan.frame(&records, request.camera, stats);
        frame.stats.seconds = started.elapsed().as_secs_f64();
        let passes = if request.keep_passes {
            plan.passes(&records)
        } else {
            Vec::new()
        };
        Ok((frame, passes))
    }
}
