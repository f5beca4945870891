//! The wgpu backend: the renderer contract as WGSL compute kernels, held to the CPU reference.
//!
//! One frame is one submission: for each pass of the [`LodCascade`] (the CPU backend's pass
//! plan), the march kernel (in row bands, so no single dispatch runs long enough to trip a
//! driver watchdog), then one dispatch that retracts its depths, upscales them ×2 and min-pools
//! them with the 3×3 cross for the next pass ([`LodCascade::hand_down`]); the last pass shades
//! its hits. The per-pixel records of every pass (depth, steps, value queries, hit, colour) are
//! copied back once, so [`FrameStats`] totals are exact and defined as the CPU's.
//!
//! [`WgpuRenderer::render_to_texture`] is the same cascade without the copy back: a counting
//! kernel sums every pass's totals with atomics (64-bit by hand) and a painting kernel writes
//! the last pass's colours, or the heat map of its steps (viridis as [`crate::output::viridis`]),
//! into the caller's RGBA8 texture. Only the counters come back (8 words per pass), so a UI on
//! the same device ([`WgpuRenderer::from_device`], e.g. eframe's) can show frames no pixel of
//! which passes through the CPU; `tests/gpu_parity_texture.rs` holds it to [`Renderer::render`]
//! pixel for pixel.
//!
//! The march kernel is generated per scene shape ([`codegen`]): networks become unrolled
//! straight-line WGSL (or loops, for wide nets), weights live in a uniform buffer (a storage
//! buffer when they do not fit), or, on a software adapter, are written into the code as
//! literals ([`WgpuOptions::bake_weights`]). Pipelines are cached by [`codegen::ShaderShape`]
//! (and by the weights' bits when they are baked in); buffers are reused across frames and grown
//! when a frame needs more; weights are re-uploaded only when they change.
//!
//! Its lanes stay full: an invocation is not one pixel but takes pixels from its dispatch's pool
//! (an atomic counter) until the band is done, so a SIMD vector's lanes are refilled as their
//! rays end instead of idling, masked but still paying for the network, until the slowest ray of
//! the vector ends (`shaders/march.wgsl`). Each dispatch has only enough workgroups to fill the
//! device ([`SOFTWARE_MARCH_GROUPS_PER_THREAD`], [`HARDWARE_MARCH_GROUPS`]), and on lavapipe
//! enough that no invocation runs past its limit on loop iterations. The pool holds only the
//! pixels whose ray has a first step: before each band's march, a loop-free kernel
//! (`start_rays`, one pixel an invocation) starts every ray, records those with no step (a miss,
//! or a start past the exit: 97 % of hydrogen's full-resolution pass under `combined`) and
//! queues the rest. Without it such a pixel cost a lane one iteration of the loop, during which
//! the vector evaluated the network for its other lanes at a fraction of its width (on lavapipe,
//! `combined` ran hydrogen γ 50 ×2.2 faster with the queue, the network's rate 8.5 → 18.4
//! GFLOP/s, where `adaptive` runs it at 25–32: BENCHMARKS.md, "The start kernel").
//!
//! The adapter comes from the environment: `WGPU_BACKEND` (e.g. `vulkan`), `WGPU_ADAPTER_NAME`
//! (a substring of the adapter's name, e.g. `llvmpipe`), `WGPU_POWER_PREF`; [`WgpuOptions`]
//! overrides them. No adapter is [`Error::NoAdapter`]; a shader that fails to build is
//! [`Error::Gpu`] naming the network shape; a lost device or a frame that does not finish within
//! [`WgpuOptions::timeout`] is an error, never a hang.
//!
//! ## Modules
//!
//! - `device`: the adapter from the environment, opening or adopting a device, its health (lost,
//!   uncaptured errors, poisoned after a timeout).
//! - `resources`: the pipeline cache, bind group layouts, the frame buffers and their bind groups.
//! - `plan`: a frame as a list of dispatches from the cascade's pass plan, and their encoding.
//! - `readback`: waiting for the device and mapping buffers back, with timeouts.
//! - `texture`: frames rendered into a caller's texture (`render_to_texture`), counted on the
//!   device; `present`: its kernels. `layout`: the uniform structs the WGSL shares.
//! - `peak`: the device's measured FMA rate ([`Renderer::peak_gflops`]), from the generated
//!   kernel of `codegen::peak` and `shaders/peak.wgsl`.
//!
//! ## Where it differs from the CPU, and why
//!
//! Nowhere in logic: every stage is a line-for-line port (`shaders/*.wgsl`). In arithmetic, the
//! GPU may contract `a·b + c` into a fused multiply-add and its `sin`/`exp` are not correctly
//! rounded, so a sample within an ulp of the isovalue or of the domain wall can fall the other
//! way; `tests/gpu_parity.rs` measures how often (on lavapipe: step counts equal on ≥ 99.95 % of
//! pixels, hit masks and colours identical in every case so far).
//!
//! ## Kernel structure, and what lavapipe taught it (measured, `benches/gpu.rs`)
//!
//! - Shading is folded into the march loop, so `scene_value` / `scene_sdf` have one call site
//!   each and a network is inlined once, not seven times (lavapipe's LLVM build time is
//!   superlinear in kernel size).
//! - The scene's numbers sit in a *uniform* buffer whenever they fit (16 k floats): on lavapipe a
//!   storage-buffer load inside the divergent march loop is a per-lane gather; a uniform load at
//!   a constant offset is a scalar broadcast. A 16-wide unrolled net evaluated in a divergent
//!   loop: 0.03 M evals/s from storage vs 0.18 M/s from uniform (`-- mlp`).
//! - Unrolled vs looped networks ([`codegen::Layout`]): on lavapipe, inside the march loop,
//!   unrolling only pays up to width ~8 (2 blocks: 0.90 vs 0.77 M value queries/s); at width 16
//!   both run alike, and the unrolled kernel's first frame (LLVM build) grows from 0.8 s (width
//!   16) to 2 s (24) to 92 s (32) while looped kernels build in 0.5–3 s. Hence
//!   [`codegen::SOFTWARE_UNROLL_MAX_MACS`] on software adapters. On hardware the threshold is
//!   [`codegen::UNROLL_MAX_MACS`], not yet measured on a real GPU.
//! - Wide nets: naga's own WGSL front end is quadratic in a function's size (35 s for one
//!   1.3 MB function); the generator splits unrolled layers into functions of ≤ 1024
//!   multiply-adds, and 7 MB of WGSL (width 128, 8 blocks) then validates in ~5 s.
//! - Step 7, persistent lanes and baked weights: on lavapipe (2 busy cores) the hydrogen γ 50
//!   network (4,985 parameters) went from 0.5 to ~4 GFLOP/s in `combined` frames, and its
//!   first frame (the LLVM build of the baked, unrolled kernel) takes ~6 s; BENCHMARKS.md,
//!   "Step 7 — WGSL", has the table (`bench/wgpu_lanes.sh`). The old kernel, hydrogen's network
//!   looped, counted fewer queries than the CPU (21.9 against 24.4 per pixel at 256²), as
//!   lavapipe's loop limit cutting its rays short would; now the counts are the CPU's, and the
//!   budget of `plan::WgpuRenderer::march_budget` keeps every ray within the limit.
//! - lavapipe vs the CPU backend (2 busy cores, before step 7): the tangle was about even
//!   (×0.75–1.4 frame time by mode and size), neural scenes 2–4× slower on lavapipe. Both
//!   backends change, so `auto` does not guess: with only a software adapter it renders a small
//!   probe frame on each and keeps the faster (`probe`).
//!
//! [`LodCascade`]: crate::cascade::LodCascade
//! [`LodCascade::hand_down`]: crate::cascade::LodCascade::hand_down

#[doc(hidden)]
pub mod codegen;
mod device;
pub(crate) mod layout;
mod objects;
mod peak;
mod plan;
mod present;
pub(crate) mod probe;
mod readback;
mod resources;
mod texture;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::frame::{Frame, FrameStats, PassPixels};
use crate::settings::RenderSettings;
use crate::{BackendKind, Error, FrameRequest, Renderer, Result};

use codegen::NetLayout;
use device::DeviceHealth;
use layout::RECORD_BYTES;
use resources::{Binding, Buffers, MarchKey, MarchPipelines};

#[doc(hidden)]
pub use probe::cube_net_scene;
pub use readback::read_texture;
pub use texture::{Picture, TEXTURE_FORMAT, TEXTURE_USAGES, TextureFrame, create_texture};

/// March workgroups per CPU thread on a software adapter: lavapipe runs a workgroup's
/// invocations on one thread, 8 lanes at a time, so a few workgroups a thread keep every thread
/// busy to the end of the pool while workgroups beyond them find it empty.
pub const SOFTWARE_MARCH_GROUPS_PER_THREAD: u32 = 4;

/// March workgroups at most on a hardware adapter: 262 k invocations, more than any GPU holds
/// at once, so none idles for want of pixels.
pub const HARDWARE_MARCH_GROUPS: u32 = 4096;

/// Knobs of the wgpu backend.
#[derive(Clone, Debug, PartialEq)]
pub struct WgpuOptions {
    /// Backends to search; `None`: `WGPU_BACKEND`, or all.
    pub backends: Option<wgpu::Backends>,
    /// A substring of the adapter's name (case-insensitive); `None`: `WGPU_ADAPTER_NAME`, or the
    /// default adapter for `WGPU_POWER_PREF` (high performance when unset).
    pub adapter_name: Option<String>,
    /// How networks are written in WGSL.
    pub net_layout: NetLayout,
    /// Read the scene's numbers from a storage buffer even when they fit in a uniform one
    /// (tests of the storage path; slower on lavapipe).
    pub force_storage_weights: bool,
    /// Bake the scene's numbers into the march kernel as constants (one pipeline per set of
    /// weights, [`codegen::ShaderShape::march_wgsl_with`]) instead of reading them from a
    /// buffer. `None`: on a software adapter, where it measured faster to build and to run
    /// (module docs); a hardware adapter's choice is not measured yet and stays the buffer.
    pub bake_weights: Option<bool>,
    /// Upper bound on ray steps one march dispatch may take (rows × width × max steps): long
    /// frames are split into row bands under it, so no dispatch trips a driver watchdog.
    pub max_steps_per_dispatch: u64,
    /// How long a frame may take on the device before it is given up as an error.
    pub timeout: Duration,
}

impl Default for WgpuOptions {
    fn default() -> Self {
        Self {
            backends: None,
            adapter_name: None,
            net_layout: NetLayout::Auto,
            force_storage_weights: false,
            bake_weights: None,
            max_steps_per_dispatch: 1 << 26,
            timeout: Duration::from_secs(120),
        }
    }
}

/// The wgpu renderer.
pub struct WgpuRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    name: String,
    info: wgpu::AdapterInfo,
    options: WgpuOptions,
    health: Arc<Mutex<DeviceHealth>>,
    /// Set when the device is in an unknown state (a timeout): every later render fails.
    poisoned: Option<String>,
    /// Per [`codegen::WeightBinding`], in `resources::binding_index` order.
    bindings: [Binding; 2],
    marchers: HashMap<MarchKey, MarchPipelines>,
    slot_stride: u64,
    /// Workgroups of one march dispatch at most (see `plan::WgpuRenderer::march_groups`).
    max_march_groups: u32,
    /// A march pipeline was built and no frame has finished since (`WgpuRenderer::wait_limit`).
    building: bool,
    /// The measured peak, once measured (`None` inside: the measurement failed).
    peak: Option<Option<f64>>,
    buffers: Option<Buffers>,
    /// What the parameter buffer holds now.
    uploaded: Vec<f32>,
    /// The kernels of [`Self::render_to_texture`], built on first use.
    present: Option<present::Pipelines>,
    /// See [`Self::set_submission_steps`].
    submission_steps: Option<u64>,
    present_buffers: Option<present::PresentBuffers>,
}

impl std::fmt::Debug for WgpuRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WgpuRenderer")
            .field("device", &self.name)
            .field("pipelines", &self.marchers.len())
            .finish_non_exhaustive()
    }
}

impl WgpuRenderer {
    /// Totals with nothing counted yet, named for this backend and device.
    pub(super) fn empty_stats(&self, settings: &RenderSettings) -> FrameStats {
        FrameStats {
            backend: "wgpu".into(),
            device: self.name.clone(),
            mode: settings.mode.name().into(),
            ..Default::default()
        }
    }
}

impl WgpuRenderer {
    /// The cascade's decision for frame `fp` ([`crate::LodCascade::falls_back`]): runs the
    /// dispatches before it and reads their records back; after a fall-back the last pass
    /// starts from the sphere entry. Returns the dispatches still to run and whether it fell
    /// back (all of them, and false, without a decision).
    fn decide(&mut self, fp: &mut plan::FramePlan) -> Result<(std::ops::Range<usize>, bool)> {
        let Some(decision) = fp.decision else {
            return Ok((0..fp.plan.len(), false));
        };
        let decided = fp.cascade.passes()[0].pixels();
        let (records, lod) = self.run_dispatches(fp, 0..decision.after, decided, true)?;
        if layout::falls_back_on(&records, &lod, &fp.cascade, &fp.params) {
            fp.fall_back(decision.last);
            self.write_slots(fp, decision.last..fp.plan.len())?;
            Ok((decision.last..fp.plan.len(), true))
        } else {
            Ok((decision.after..fp.plan.len(), false))
        }
    }

    /// Runs dispatches `range` of the frame's plan in one submission and reads back the
    /// records of its first `records` pixels (every pass, coarsest first), and with `lod` their
    /// LoD state too (else empty).
    fn run_dispatches(
        &mut self,
        fp: &plan::FramePlan,
        range: std::ops::Range<usize>,
        records: u64,
        lod: bool,
    ) -> Result<crate::gpu::layout::Readback> {
        let Some(bufs) = self.buffers.as_ref() else {
            return Err(Error::Gpu("frame buffers missing".into()));
        };
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("nif frame"),
            });
        self.encode_cascade(fp, &mut encoder, range)?;
        let bytes = records * RECORD_BYTES;
        encoder.copy_buffer_to_buffer(&bufs.records, 0, &bufs.staging, 0, bytes);
        // The staging buffer holds every pass's records; pass 0's twice over fits.
        let read = if lod {
            encoder.copy_buffer_to_buffer(&bufs.lod_state, 0, &bufs.staging, bytes, bytes);
            2 * bytes
        } else {
            bytes
        };
        let staging = bufs.staging.clone();
        let index = self.submit_checked(scope, encoder, &fp.key.shape)?;
        self.uploaded = fp.weights.clone();
        // Read back, waiting at most the timeout.
        let raw = self.read_buffer(&staging, read, index, "the frame")?;
        let (rec, state) = raw.split_at(bytes as usize);
        Ok((
            bytemuck::pod_collect_to_vec(rec),
            bytemuck::pod_collect_to_vec(state),
        ))
    }
}

impl Renderer for WgpuRenderer {
    fn kind(&self) -> BackendKind {
        BackendKind::Wgpu
    }

    fn device(&self) -> &str {
        &self.name
    }

    fn peak_gflops(&mut self) -> Option<f64> {
        if self.peak.is_none() {
            self.peak = Some(self.measure_peak().ok());
        }
        self.peak.flatten()
    }

    /// Every pass's records are read back anyway (the last pass's are the image); with
    /// `keep_passes` they are kept.
    fn render_frame(&mut self, request: FrameRequest<'_>) -> Result<(Frame, Vec<PassPixels>)> {
        let started = Instant::now();
        let mut fp = self.plan_frame(request.scene, request.camera, request.settings, u64::MAX)?;
        let total = fp.cascade.total_pixels();
        let (rest, fell_back) = self.decide(&mut fp)?;
        let (records, _) = self.run_dispatches(&fp, rest, total, false)?;
        let mut frame = layout::frame_from_records(
            &records,
            &fp.cascade,
            request.camera,
            fell_back,
            request.settings.max_steps_for(request.scene),
            self.empty_stats(request.settings),
        );
        frame.stats.seconds = started.elapsed().as_secs_f64();
        let passes = if request.keep_passes {
            fp.cascade
                .passes_run(fell_back)
                .map(|p| layout::pass_pixels(&records, p))
                .collect()
        } else {
            Vec::new()
        };
        Ok((frame, passes))
    }
}
