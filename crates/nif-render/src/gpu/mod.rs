//! The wgpu backend: the renderer contract as WGSL compute kernels, held to the CPU reference.
//!
//! One frame is one submission: for each pass of the [`LodCascade`] (the CPU backend's pass
//! plan), the march kernel (in row bands, so no single dispatch runs long enough to trip a
//! driver watchdog), then one dispatch that retracts its depths, upscales them ×2 and min-pools
//! them with the 3×3 cross for the next pass ([`LodCascade::hand_down`]); the last pass shades
//! its hits. The per-pixel records of every pass (depth, steps, value queries, hit,
//! colour) are copied back once, so [`FrameStats`] totals are exact and defined as the CPU's.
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
//! buffer when they do not fit). Pipelines
//! are cached by [`codegen::ShaderShape`]; buffers are reused across frames and grown when a frame
//! needs more; weights are re-uploaded only when they change.
//!
//! The adapter comes from the environment: `WGPU_BACKEND` (e.g. `vulkan`), `WGPU_ADAPTER_NAME`
//! (a substring of the adapter's name, e.g. `llvmpipe`), `WGPU_POWER_PREF`; [`WgpuOptions`]
//! overrides them. No adapter is [`Error::NoAdapter`]; a shader that fails to build is
//! [`Error::Gpu`] naming the network shape; a lost device or a frame that does not finish within
//! [`WgpuOptions::timeout`] is an error, never a hang.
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
//! - lavapipe vs the CPU backend (2 busy cores): the tangle is about even (×0.75–1.4 frame time
//!   by mode and size); neural scenes run 2–4× slower on lavapipe, which is why `auto` prefers
//!   the CPU backend when the only adapter is a software one.
//!
//! [`LodCascade`]: crate::cascade::LodCascade
//! [`LodCascade::hand_down`]: crate::cascade::LodCascade::hand_down

pub mod codegen;
mod layout;
mod present;

use std::collections::HashMap;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nif_core::{Camera, Scene};

use crate::cascade::{CascadePass, LodCascade};
use crate::frame::{Frame, FrameStats, PassStats};
use crate::march::{self, MarchParams};
use crate::settings::{RenderSettings, Retraction};
use crate::{BackendKind, Error, Renderer, Result};

use codegen::{NetLayout, ShaderShape, WeightBinding};
use layout::{GpuParams, HIT_BIT, RECORD_BYTES};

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
            max_steps_per_dispatch: 1 << 26,
            timeout: Duration::from_secs(120),
        }
    }
}

/// Errors the device reports outside an error scope, and whether it was lost.
#[derive(Default)]
struct DeviceHealth {
    lost: Option<String>,
    uncaptured: Vec<String>,
}

/// Buffers sized for the largest frame so far, with the bind group over them.
struct Buffers {
    /// Records (and `lod_state` entries) they hold: every pass of a frame.
    records_cap: u64,
    /// Pixels of the largest pass.
    pass_cap: u64,
    /// Dispatch parameter slots.
    slots_cap: u64,
    /// Floats of the parameter buffer.
    weights_cap: u64,
    params: wgpu::Buffer,
    weights: wgpu::Buffer,
    records: wgpu::Buffer,
    #[expect(
        dead_code,
        reason = "only the bind group reads it; kept to show what it binds"
    )]
    lod_state: wgpu::Buffer,
    #[expect(
        dead_code,
        reason = "only the bind group reads it; kept to show what it binds"
    )]
    start: wgpu::Buffer,
    staging: wgpu::Buffer,
    /// One per [`WeightBinding`], in [`binding_index`] order.
    bind_groups: [wgpu::BindGroup; 2],
}

/// The layouts and LoD pipelines for one way of binding the weights.
struct Binding {
    bind_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    upscale: wgpu::ComputePipeline,
}

fn binding_index(w: WeightBinding) -> usize {
    match w {
        WeightBinding::Uniform => 0,
        WeightBinding::Storage => 1,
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
    /// Per [`WeightBinding`], in [`binding_index`] order.
    bindings: [Binding; 2],
    marchers: HashMap<ShaderShape, wgpu::ComputePipeline>,
    slot_stride: u64,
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

/// Pipelines kept at most; the cache is emptied beyond this.
const MAX_PIPELINES: usize = 16;

fn lock(health: &Mutex<DeviceHealth>) -> std::sync::MutexGuard<'_, DeviceHealth> {
    health
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

async fn choose_adapter(
    instance: &wgpu::Instance,
    backends: wgpu::Backends,
    name: Option<&str>,
) -> Result<wgpu::Adapter> {
    if let Some(name) = name {
        let adapters = instance.enumerate_adapters(backends).await;
        let want = name.to_lowercase();
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        return adapters
            .into_iter()
            .find(|a| a.get_info().name.to_lowercase().contains(&want))
            .ok_or_else(|| {
                Error::NoAdapter(format!(
                    "adapter name {name:?} (WGPU_ADAPTER_NAME) matches none of [{}] on backends {backends:?}",
                    names.join(", ")
                ))
            });
    }
    instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env()
                .unwrap_or(wgpu::PowerPreference::HighPerformance),
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        })
        .await
        .map_err(|e| Error::NoAdapter(format!("{e} on backends {backends:?}")))
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The bind group layout for `weights`, its pipeline layout, and the LoD pipelines under it.
fn make_binding(
    device: &wgpu::Device,
    lod: &wgpu::ShaderModule,
    weights: WeightBinding,
) -> Binding {
    let weights_entry = match weights {
        WeightBinding::Uniform => wgpu::BindGroupLayoutEntry {
            binding: 1,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        },
        WeightBinding::Storage => storage_entry(1, true),
    };
    let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("nif march"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: NonZeroU64::new(size_of::<GpuParams>() as u64),
                },
                count: None,
            },
            weights_entry,
            storage_entry(2, false),
            storage_entry(3, false),
            storage_entry(5, false),
        ],
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("nif"),
        bind_group_layouts: &[Some(&bind_layout)],
        immediate_size: 0,
    });
    let make = |entry: &str| {
        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(&pipeline_layout),
            module: lod,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    };
    let upscale = make("upscale_min_pool");
    Binding {
        bind_layout,
        pipeline_layout,
        upscale,
    }
}

impl WgpuRenderer {
    /// A renderer on the adapter the environment picks (see the module docs).
    pub fn new() -> Result<Self> {
        Self::with_options(WgpuOptions::default())
    }

    /// A renderer with explicit options.
    pub fn with_options(options: WgpuOptions) -> Result<Self> {
        // Without a choice, the primary backends (Vulkan, Metal, DX12) first, GL only when they
        // offer nothing: probing GL starts an EGL display even when Vulkan would do.
        let tries = match options.backends.or_else(wgpu::Backends::from_env) {
            Some(b) => vec![b],
            None => vec![wgpu::Backends::PRIMARY, wgpu::Backends::SECONDARY],
        };
        let env_name = std::env::var("WGPU_ADAPTER_NAME")
            .ok()
            .filter(|s| !s.is_empty());
        let name = options.adapter_name.clone().or(env_name);
        let mut adapter = None;
        let mut why = Vec::new();
        for backends in tries {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            desc.backends = backends;
            let instance = wgpu::Instance::new(desc);
            match pollster::block_on(choose_adapter(&instance, backends, name.as_deref())) {
                Ok(a) => {
                    adapter = Some(a);
                    break;
                }
                Err(Error::NoAdapter(msg)) => why.push(msg),
                Err(e) => return Err(e),
            }
        }
        let adapter = adapter.ok_or_else(|| Error::NoAdapter(why.join("; ")))?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("nif"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("cannot open {}: {e}", info.name)))?;
        Self::on_device(device, queue, info, options, true)
    }

    /// A renderer on a device someone else opened (e.g. eframe's, so frames can be drawn into
    /// textures the UI samples: [`Self::render_to_texture`]). The device must offer compute and
    /// storage buffers (any Vulkan, Metal or DX12 device; not WebGL-level GL). It keeps its
    /// owner's handler of uncaptured errors (this renderer checks its own work with error
    /// scopes) but gets this renderer's device-lost callback. `options.backends` and
    /// `options.adapter_name` are ignored: the device is given.
    pub fn from_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
        options: WgpuOptions,
    ) -> Result<Self> {
        let limits = device.limits();
        if limits.max_storage_buffers_per_shader_stage < 4
            || limits.max_compute_invocations_per_workgroup < 64
        {
            return Err(Error::Gpu(format!(
                "the device on {} offers {} storage buffers per stage and {} invocations per \
                 workgroup; the wgpu backend needs 4 and 64",
                info.name,
                limits.max_storage_buffers_per_shader_stage,
                limits.max_compute_invocations_per_workgroup
            )));
        }
        Self::on_device(device, queue, info, options, false)
    }

    fn on_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
        options: WgpuOptions,
        own_error_handler: bool,
    ) -> Result<Self> {
        let health = Arc::new(Mutex::new(DeviceHealth::default()));
        let h = Arc::clone(&health);
        device.set_device_lost_callback(move |reason, msg| {
            lock(&h).lost = Some(format!("{reason:?}: {msg}"));
        });
        if own_error_handler {
            let h = Arc::clone(&health);
            device.on_uncaptured_error(Arc::new(move |e| lock(&h).uncaptured.push(e.to_string())));
        }

        let lod_src = codegen::lod_wgsl();
        codegen::validate_wgsl(&lod_src, "the LoD kernels")?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("nif lod"),
            source: wgpu::ShaderSource::Wgsl(lod_src.into()),
        });
        let bindings = [WeightBinding::Uniform, WeightBinding::Storage]
            .map(|w| make_binding(&device, &module, w));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("the LoD kernels failed to build: {e}")));
        }
        let align = u64::from(device.limits().min_uniform_buffer_offset_alignment).max(1);
        let slot_stride = (size_of::<GpuParams>() as u64).div_ceil(align) * align;
        let name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        Ok(Self {
            device,
            queue,
            name,
            info,
            options,
            health,
            poisoned: None,
            bindings,
            marchers: HashMap::new(),
            slot_stride,
            buffers: None,
            uploaded: Vec::new(),
            present: None,
            submission_steps: None,
            present_buffers: None,
        })
    }

    /// The adapter's own description (name, backend, device type, driver).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Whether the adapter is a software rasteriser on the CPU (lavapipe, SwiftShader, WARP).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Builds (or finds in the cache) the march pipeline for `scene`'s shape; returns its shape.
    /// [`Renderer::render`] does this on demand; calling it first keeps compile time out of a
    /// timed frame.
    pub fn prepare(&mut self, scene: &Scene) -> Result<ShaderShape> {
        let shape = self.shape(scene);
        self.pipeline(&shape)?;
        Ok(shape)
    }

    /// Destroys the device, as a driver reset would: later renders return an error. For tests of
    /// the lost-device path.
    pub fn destroy_device(&mut self) {
        self.device.destroy();
    }

    /// The shader shape of `scene` under this renderer's options.
    fn shape(&self, scene: &Scene) -> ShaderShape {
        let mut shape = ShaderShape::of(scene, self.net_layout());
        if self.options.force_storage_weights {
            shape.weights = WeightBinding::Storage;
        }
        shape
    }

    /// The layout asked for, with `Auto` resolved for this adapter.
    fn net_layout(&self) -> NetLayout {
        match self.options.net_layout {
            NetLayout::Auto if self.is_software() => {
                NetLayout::UnrollUpTo(codegen::SOFTWARE_UNROLL_MAX_MACS)
            }
            other => other,
        }
    }

    fn check_health(&self) -> Result<()> {
        if let Some(p) = &self.poisoned {
            return Err(Error::Gpu(p.clone()));
        }
        let mut h = lock(&self.health);
        if let Some(lost) = &h.lost {
            return Err(Error::Gpu(format!(
                "the device {} was lost ({lost})",
                self.name
            )));
        }
        if !h.uncaptured.is_empty() {
            let all = std::mem::take(&mut h.uncaptured).join("; ");
            return Err(Error::Gpu(format!("{}: {all}", self.name)));
        }
        Ok(())
    }

    fn pipeline(&mut self, shape: &ShaderShape) -> Result<&wgpu::ComputePipeline> {
        if !self.marchers.contains_key(shape) {
            let src = shape.march_wgsl();
            codegen::validate_wgsl(&src, &shape.to_string())?;
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
            let module = self
                .device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("nif march"),
                    source: wgpu::ShaderSource::Wgsl(src.into()),
                });
            let pipeline = self
                .device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("nif march"),
                    layout: Some(&self.bindings[binding_index(shape.weights)].pipeline_layout),
                    module: &module,
                    entry_point: Some("march"),
                    compilation_options: Default::default(),
                    cache: None,
                });
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(Error::Gpu(format!(
                    "the march shader for {shape} failed to build: {e}"
                )));
            }
            self.check_health()?;
            if self.marchers.len() >= MAX_PIPELINES {
                self.marchers.clear();
            }
            self.marchers.insert(shape.clone(), pipeline);
        }
        self.marchers
            .get(shape)
            .ok_or_else(|| Error::Gpu(format!("no pipeline for {shape}")))
    }

    /// Makes sure the buffers hold `records` records, passes of `pass_pixels`, `slots` dispatch
    /// slots and `weights` floats, growing (and re-binding) them when they do not.
    fn ensure_buffers(
        &mut self,
        records: u64,
        pass_pixels: u64,
        slots: u64,
        weights: u64,
    ) -> Result<()> {
        let fits = self.buffers.as_ref().is_some_and(|b| {
            b.records_cap >= records
                && b.pass_cap >= pass_pixels
                && b.slots_cap >= slots
                && b.weights_cap >= weights
        });
        if fits {
            return Ok(());
        }
        let old = self.buffers.as_ref();
        let records = records.max(old.map_or(0, |b| b.records_cap)).max(1);
        let pass_cap = pass_pixels.max(old.map_or(0, |b| b.pass_cap)).max(1);
        let slots = slots.max(old.map_or(0, |b| b.slots_cap)).max(1);
        // A whole number of vec4s, for the uniform binding.
        let weights = weights
            .max(old.map_or(0, |b| b.weights_cap))
            .max(4)
            .next_multiple_of(4);
        let limits = self.device.limits();
        let biggest = records * RECORD_BYTES;
        if biggest > limits.max_storage_buffer_binding_size || biggest > limits.max_buffer_size {
            return Err(Error::InvalidSettings(format!(
                "a frame of {records} pixels over all passes needs {biggest} bytes of records, more than \
                 {} allows in one storage buffer ({} bytes); render smaller",
                self.name, limits.max_storage_buffer_binding_size
            )));
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let make = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        let storage = wgpu::BufferUsages::STORAGE;
        let params = make(
            "nif params",
            slots * self.slot_stride,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let weights_buf = make(
            "nif weights",
            weights * 4,
            storage | wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let records_buf = make(
            "nif records",
            records * RECORD_BYTES,
            storage | wgpu::BufferUsages::COPY_SRC,
        );
        let lod_state = make("nif lod state", records * RECORD_BYTES, storage);
        let start = make("nif start", pass_cap * 4, storage);
        let staging = make(
            "nif staging",
            records * RECORD_BYTES,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        );
        let uniform_size = (weights * 4).min(limits.max_uniform_buffer_binding_size);
        let bind_groups = [WeightBinding::Uniform, WeightBinding::Storage].map(|w| {
            let weights_resource = match w {
                WeightBinding::Uniform => wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &weights_buf,
                    offset: 0,
                    size: NonZeroU64::new(uniform_size),
                }),
                WeightBinding::Storage => weights_buf.as_entire_binding(),
            };
            self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("nif march"),
                layout: &self.bindings[binding_index(w)].bind_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &params,
                            offset: 0,
                            size: NonZeroU64::new(size_of::<GpuParams>() as u64),
                        }),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: weights_resource,
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: records_buf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: lod_state.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: start.as_entire_binding(),
                    },
                ],
            })
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!(
                "{}: cannot allocate frame buffers ({records} records): {e}",
                self.name
            )));
        }
        self.buffers = Some(Buffers {
            records_cap: records,
            pass_cap,
            slots_cap: slots,
            weights_cap: weights,
            params,
            weights: weights_buf,
            records: records_buf,
            lod_state,
            start,
            staging,
            bind_groups,
        });
        // A fresh weight buffer holds nothing yet.
        self.uploaded.clear();
        Ok(())
    }

    /// Rows per march dispatch for a pass `width` wide: under the step budget, a multiple of the
    /// workgroup height when it can be.
    fn band_rows(&self, width: u32, max_steps: u32, budget: u64) -> u32 {
        let per_row = u64::from(width) * u64::from(max_steps.max(1));
        let budget = budget.min(self.options.max_steps_per_dispatch);
        let rows = (budget / per_row.max(1)).clamp(1, 1 << 20) as u32;
        if rows >= 8 { rows / 8 * 8 } else { rows }
    }
}

impl Drop for WgpuRenderer {
    fn drop(&mut self) {
        // Dropping a device waits for its queue to go idle; after a timeout that may be never.
        // Leak one reference to each so the drop returns (the memory goes with the process).
        if self.poisoned.is_some() {
            std::mem::forget(self.device.clone());
            std::mem::forget(self.queue.clone());
        }
    }
}

/// What the encoder runs, in order.
enum Dispatch {
    March {
        params: GpuParams,
        groups: (u32, u32),
    },
    Upscale {
        params: GpuParams,
        groups: (u32, u32),
    },
}

fn base_params(camera: &Camera, params: &MarchParams, settings: &RenderSettings) -> GpuParams {
    let b = camera.basis();
    GpuParams {
        eye: camera.eye.to_array(),
        tan_half_fov: b.tan_half_fov,
        right: b.right.to_array(),
        full_width: camera.width as f32,
        up: b.up.to_array(),
        full_height: camera.height as f32,
        forward: b.forward.to_array(),
        iso: params.iso,
        delta: params.delta,
        lipschitz: params.lipschitz,
        kappa: params.kappa,
        epsilon: params.epsilon,
        infinity: f32::INFINITY,
        neg_infinity: f32::NEG_INFINITY,
        max_steps: params.max_steps,
        adaptive: u32::from(params.adaptive),
        refine: u32::from(params.refine),
        literal_retraction: u32::from(settings.retraction == Retraction::Literal),
        ..GpuParams::default()
    }
}

/// The plan of one frame: its cascade (passes and where their records start), the dispatches,
/// the scene's numbers.
struct FramePlan {
    shape: ShaderShape,
    weights: Vec<f32>,
    cascade: LodCascade,
    /// Pixels of the final image.
    full: u64,
    plan: Vec<Dispatch>,
}

/// What a frame rendered into a texture shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Picture {
    /// The shaded image (the colours [`Frame::color`] would hold).
    #[default]
    Shaded,
    /// The heat map of steps per pixel, coloured as [`crate::output::heatmap_rgba`] colours its
    /// image part (no colour bar): viridis over `0 ..= max`, `None`: the frame's largest count.
    Heatmap {
        /// The top of the scale; `None`: the frame's largest step count.
        max: Option<u32>,
    },
}

/// A frame rendered into a texture: its size and totals, no pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The totals, exact and equal to those [`Renderer::render`] reports for the same frame.
    pub stats: FrameStats,
    /// With [`Picture::Heatmap`]: the top of the scale used (at least 1).
    pub heatmap_max: Option<u32>,
}

/// The format of the textures [`WgpuRenderer::render_to_texture`] writes.
pub const TEXTURE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Usages a target texture needs: written by a compute kernel, then sampled (e.g. by egui) or
/// copied out ([`read_texture`]).
pub const TEXTURE_USAGES: wgpu::TextureUsages = wgpu::TextureUsages::STORAGE_BINDING
    .union(wgpu::TextureUsages::TEXTURE_BINDING)
    .union(wgpu::TextureUsages::COPY_SRC);

/// Creates a `width × height` target texture for [`WgpuRenderer::render_to_texture`] on
/// `device`: [`TEXTURE_FORMAT`], [`TEXTURE_USAGES`].
pub fn create_texture(device: &wgpu::Device, width: u32, height: u32) -> Result<wgpu::Texture> {
    let max = device.limits().max_texture_dimension_2d;
    if width == 0 || height == 0 || width > max || height > max {
        return Err(Error::InvalidSettings(format!(
            "a {width}×{height} texture: each side must be 1 ..= {max} on this device"
        )));
    }
    Ok(device.create_texture(&wgpu::TextureDescriptor {
        label: Some("nif frame"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: TEXTURE_FORMAT,
        usage: TEXTURE_USAGES,
        view_formats: &[],
    }))
}

/// Reads an RGBA8 texture (with `COPY_SRC`) back to the CPU, row-major from the top-left pixel.
/// Waits for the device; meant for saving a picture or for tests, not for every frame.
pub fn read_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
    timeout: Duration,
) -> Result<Vec<[u8; 4]>> {
    if texture.format() != TEXTURE_FORMAT
        || !texture.usage().contains(wgpu::TextureUsages::COPY_SRC)
    {
        return Err(Error::InvalidSettings(format!(
            "read_texture needs an {TEXTURE_FORMAT:?} texture with COPY_SRC, not {:?} with {:?}",
            texture.format(),
            texture.usage()
        )));
    }
    let (w, h) = (texture.width(), texture.height());
    let row = u64::from(w) * 4;
    let padded = row.next_multiple_of(u64::from(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT));
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("nif texture read-back"),
        size: padded * u64::from(h),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("nif texture read-back"),
    });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded as u32),
                rows_per_image: Some(h),
            },
        },
        texture.size(),
    );
    let index = queue.submit([encoder.finish()]);
    let bytes = map_read(
        device,
        &buffer,
        padded * u64::from(h),
        index,
        timeout,
        "the texture",
    )
    .map_err(|(e, _)| Error::Gpu(e))?;
    let mut px = Vec::with_capacity(w as usize * h as usize);
    for r in bytes.chunks_exact(padded as usize) {
        px.extend(
            r[..row as usize]
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]]),
        );
    }
    Ok(px)
}

/// Waits at most `timeout` for submission `index`; the flag says the device timed out (and is
/// in an unknown state).
fn wait_for(
    device: &wgpu::Device,
    index: wgpu::SubmissionIndex,
    timeout: Duration,
    what: &str,
) -> std::result::Result<(), (String, bool)> {
    let waited = device.poll(wgpu::PollType::Wait {
        submission_index: Some(index),
        timeout: Some(timeout),
    });
    match waited {
        Ok(_) => Ok(()),
        Err(wgpu::PollError::Timeout) => Err((
            format!(
                "{what} did not finish within {timeout:?}; the device is in an unknown state, \
                 create a new renderer"
            ),
            true,
        )),
        Err(other) => Err((format!("waiting for {what} failed: {other}"), false)),
    }
}

/// Maps `bytes` of `buffer` after submission `index`, waiting at most `timeout`; the flag says
/// the device timed out (and is in an unknown state).
fn map_read(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    bytes: u64,
    index: wgpu::SubmissionIndex,
    timeout: Duration,
    what: &str,
) -> std::result::Result<Vec<u8>, (String, bool)> {
    let slice = buffer.slice(0..bytes);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    wait_for(device, index, timeout, what)?;
    match rx.try_recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            return Err((format!("reading {what} back failed: {e}"), false));
        }
        Err(_) => {
            return Err((format!("the read-back of {what} never completed"), false));
        }
    }
    let out = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| (format!("mapping {what} failed: {e}"), false))?;
        view.to_vec()
    };
    buffer.unmap();
    Ok(out)
}

/// Splits `plan` into runs of dispatches of at most `budget` worst-case ray steps each
/// (a dispatch over the budget runs alone); at least one run.
fn submission_chunks(plan: &[Dispatch], budget: u64) -> Vec<std::ops::Range<usize>> {
    let mut chunks = Vec::new();
    let (mut start, mut used) = (0, 0u64);
    for (k, d) in plan.iter().enumerate() {
        let cost = match d {
            Dispatch::March { params, .. } => {
                u64::from(params.band_rows)
                    * u64::from(params.pass_width)
                    * u64::from(params.max_steps.max(1))
            }
            Dispatch::Upscale { .. } => 0,
        };
        if k > start && used.saturating_add(cost) > budget {
            chunks.push(start..k);
            (start, used) = (k, 0);
        }
        used = used.saturating_add(cost);
    }
    chunks.push(start..plan.len());
    chunks
}

impl WgpuRenderer {
    /// Checks the inputs, builds the pipeline and sizes the buffers for one frame.
    /// March dispatches take at most `budget` ray steps (and at most
    /// [`WgpuOptions::max_steps_per_dispatch`]).
    fn plan_frame(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
        budget: u64,
    ) -> Result<FramePlan> {
        self.check_health()?;
        march::check_camera(camera)?;
        let params = MarchParams::new(scene, settings)?;
        let shape = self.shape(scene);
        let weights = shape.params(scene)?;
        self.pipeline(&shape)?;

        // The frame's plan: the cascade's passes, their records, the dispatches.
        let cascade = LodCascade::new(camera, settings);
        let base = base_params(camera, &params, settings);
        let mut plan = Vec::new();
        for pass in cascade.passes() {
            let (w, h) = (pass.width, pass.height);
            let first_record = u32::try_from(pass.first_pixel)
                .map_err(|_| Error::InvalidSettings("frame too large".into()))?;
            let mut p = base;
            p.pass_scale = pass.scale;
            p.pixel_angle = pass.pixel_angle;
            p.pass_width = w;
            p.pass_height = h;
            p.first_record = first_record;
            p.has_start = u32::from(pass.level > 0);
            let rows = self.band_rows(w, params.max_steps, budget);
            let mut row0 = 0;
            while row0 < h {
                let band = rows.min(h - row0);
                let mut pb = p;
                pb.band_start = row0;
                pb.band_rows = band;
                pb.shade_hits = u32::from(pass.last);
                plan.push(Dispatch::March {
                    params: pb,
                    groups: (w.div_ceil(8), band.div_ceil(8)),
                });
                row0 += band;
            }
            if let Some(fine) = cascade.finer(pass) {
                let mut pl = p;
                pl.fine_width = fine.width;
                pl.fine_height = fine.height;
                plan.push(Dispatch::Upscale {
                    params: pl,
                    groups: (fine.width.div_ceil(8), fine.height.div_ceil(8)),
                });
            }
        }
        let full = u64::from(camera.width) * u64::from(camera.height);
        let total = cascade.total_pixels();
        self.ensure_buffers(total, full, plan.len() as u64, weights.len() as u64)?;
        Ok(FramePlan {
            shape,
            weights,
            cascade,
            full,
            plan,
        })
    }

    /// Records dispatches `range` of the frame's cascade into `encoder`; with the first, queues
    /// the frame's uploads (weights, every dispatch's parameters).
    fn encode_cascade(
        &self,
        fp: &FramePlan,
        encoder: &mut wgpu::CommandEncoder,
        range: std::ops::Range<usize>,
    ) -> Result<()> {
        let Some(bufs) = self.buffers.as_ref() else {
            return Err(Error::Gpu("frame buffers missing".into()));
        };
        let pipeline = self
            .marchers
            .get(&fp.shape)
            .ok_or_else(|| Error::Gpu(format!("no pipeline for {}", fp.shape)))?;
        let binding = &self.bindings[binding_index(fp.shape.weights)];
        let bind_group = &bufs.bind_groups[binding_index(fp.shape.weights)];
        let stride = self.slot_stride as usize;
        if range.start == 0 {
            if self.uploaded != fp.weights {
                self.queue
                    .write_buffer(&bufs.weights, 0, bytemuck::cast_slice(&fp.weights));
            }
            let mut slots = vec![0u8; fp.plan.len() * stride];
            for (k, d) in fp.plan.iter().enumerate() {
                let (Dispatch::March { params, .. } | Dispatch::Upscale { params, .. }) = d;
                slots[k * stride..k * stride + size_of::<GpuParams>()]
                    .copy_from_slice(bytemuck::bytes_of(params));
            }
            self.queue.write_buffer(&bufs.params, 0, &slots);
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("nif cascade"),
            timestamp_writes: None,
        });
        for (k, d) in fp.plan.iter().enumerate().take(range.end).skip(range.start) {
            let (pipe, groups) = match d {
                Dispatch::March { groups, .. } => (pipeline, groups),
                Dispatch::Upscale { groups, .. } => (&binding.upscale, groups),
            };
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, bind_group, &[(k * stride) as u32]);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        }
        Ok(())
    }

    /// Submits `encoder` inside a validation scope; an error names the frame's shape.
    fn submit_checked(
        &self,
        scope: wgpu::ErrorScopeGuard,
        encoder: wgpu::CommandEncoder,
        shape: &ShaderShape,
    ) -> Result<wgpu::SubmissionIndex> {
        let index = self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!(
                "{}: the frame for {shape} was rejected: {e}",
                self.name
            )));
        }
        Ok(index)
    }

    /// [`map_read`] of one of this renderer's buffers: a timeout poisons the renderer.
    fn read_buffer(
        &mut self,
        buffer: &wgpu::Buffer,
        bytes: u64,
        index: wgpu::SubmissionIndex,
        what: &str,
    ) -> Result<Vec<u8>> {
        match map_read(
            &self.device,
            buffer,
            bytes,
            index,
            self.options.timeout,
            what,
        ) {
            Ok(b) => {
                self.check_health()?;
                Ok(b)
            }
            Err((e, timed_out)) => {
                let msg = format!("{}: {e}", self.name);
                if timed_out {
                    self.poisoned = Some(msg.clone());
                }
                self.check_health()?;
                Err(Error::Gpu(msg))
            }
        }
    }

    /// Splits each frame of [`Self::render_to_texture`] into submissions of at most `steps`
    /// worst-case ray steps (rows × width × max steps), waiting for each before the next, so
    /// other work on a shared queue (a UI's frames) waits for at most one of them rather than
    /// for the whole frame. `None` (the default): one submission per frame. The picture is the
    /// same either way.
    pub fn set_submission_steps(&mut self, steps: Option<u64>) {
        self.submission_steps = steps.map(|s| s.max(1));
    }

    /// The device this renderer runs on (shared with its owner after [`Self::from_device`]).
    pub fn wgpu_device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue this renderer submits to.
    pub fn wgpu_queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// Renders one frame into `target` (made by [`create_texture`] on this renderer's device, or
    /// any [`TEXTURE_FORMAT`] texture with `STORAGE_BINDING`, of the camera's size), without
    /// reading its pixels back: the cascade, the counting kernel and the painting kernel run in
    /// one submission. Only the counters come back (a few words per pass), so the totals are
    /// exact and equal to [`Renderer::render`]'s. The texture holds the shaded colours, or the
    /// heat map of steps per pixel ([`Picture`]). Returns when the frame is done on the device.
    pub fn render_to_texture(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
        picture: Picture,
        target: &wgpu::Texture,
    ) -> Result<TextureFrame> {
        let started = Instant::now();
        if target.format() != TEXTURE_FORMAT
            || !target
                .usage()
                .contains(wgpu::TextureUsages::STORAGE_BINDING)
            || (target.width(), target.height()) != (camera.width, camera.height)
        {
            return Err(Error::InvalidSettings(format!(
                "the target must be a {}×{} {TEXTURE_FORMAT:?} texture with STORAGE_BINDING, \
                 not {}×{} {:?} with {:?}",
                camera.width,
                camera.height,
                target.width(),
                target.height(),
                target.format(),
                target.usage()
            )));
        }
        let budget = self.submission_steps.unwrap_or(u64::MAX);
        let fp = self.plan_frame(scene, camera, settings, budget)?;
        let passes = fp.cascade.passes();
        self.ensure_present(passes.len() as u64)?;
        let (Some(pipes), Some(pb), Some(bufs)) = (
            self.present.as_ref(),
            self.present_buffers.as_ref(),
            self.buffers.as_ref(),
        ) else {
            return Err(Error::Gpu("present buffers missing".into()));
        };

        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (heat, fixed_max) = match picture {
            Picture::Shaded => (0, 0),
            Picture::Heatmap { max } => (1, max.map_or(0, |m| m.max(1))),
        };
        let stride = self.slot_stride as usize;
        let mut slots = vec![0u8; (passes.len() + 1) * stride];
        let params = |pass: &CascadePass| present::PresentParams {
            first_record: pass.first_pixel as u32,
            records: pass.width * pass.height,
            pass_index: pass.level as u32,
            last_pass: u32::from(pass.last),
            width: pass.width,
            height: pass.height,
            heatmap: heat,
            heatmap_max: fixed_max,
        };
        for pass in passes {
            let k = pass.level;
            slots[k * stride..k * stride + size_of::<present::PresentParams>()]
                .copy_from_slice(bytemuck::bytes_of(&params(pass)));
        }
        // The painting slot: the last pass again, after the counting slots.
        let last = fp.cascade.last();
        let (lw, lh) = (last.width, last.height);
        let paint = params(last);
        let at = (last.level + 1) * stride;
        slots[at..at + size_of::<present::PresentParams>()]
            .copy_from_slice(bytemuck::bytes_of(&paint));
        self.queue.write_buffer(&pb.params, 0, &slots);
        let view = target.create_view(&wgpu::TextureViewDescriptor::default());
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("nif present"),
            layout: &pipes.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &pb.params,
                        offset: 0,
                        size: NonZeroU64::new(present::PARAMS_BYTES),
                    }),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: bufs.records.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: pb.counters.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
            ],
        });
        // Submissions of at most `budget` worst-case steps, each waited for before the next, so
        // other work on a shared queue gets in between; the last one also presents.
        let chunks = submission_chunks(&fp.plan, budget);
        let new_encoder = || {
            self.device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("nif frame to texture"),
                })
        };
        let mut encoder = new_encoder();
        encoder.clear_buffer(&pb.counters, 0, None);
        for (i, range) in chunks.iter().enumerate() {
            self.encode_cascade(&fp, &mut encoder, range.clone())?;
            if i + 1 < chunks.len() {
                let done = std::mem::replace(&mut encoder, new_encoder());
                let index = self.queue.submit([done.finish()]);
                if let Err((e, timed_out)) = wait_for(
                    &self.device,
                    index,
                    self.options.timeout,
                    "a part of the frame",
                ) {
                    let msg = format!("{}: {e}", self.name);
                    if timed_out {
                        self.poisoned = Some(msg.clone());
                    }
                    return Err(Error::Gpu(msg));
                }
            }
        }
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("nif present"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipes.count);
            for p in passes {
                let groups = (p.width * p.height)
                    .div_ceil(64)
                    .clamp(1, present::MAX_COUNT_GROUPS);
                pass.set_bind_group(0, &group, &[(p.level * stride) as u32]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            pass.set_pipeline(&pipes.paint);
            pass.set_bind_group(0, &group, &[at as u32]);
            pass.dispatch_workgroups(lw.div_ceil(8), lh.div_ceil(8), 1);
        }
        let bytes = present::counter_bytes(passes.len() as u64);
        encoder.copy_buffer_to_buffer(&pb.counters, 0, &pb.staging, 0, bytes);
        let index = self.submit_checked(scope, encoder, &fp.shape)?;
        let staging = pb.staging.clone();
        self.uploaded = fp.weights.clone();
        let raw = self.read_buffer(&staging, bytes, index, "the frame's counters")?;
        let words: Vec<u32> = bytemuck::pod_collect_to_vec(&raw);

        let mut stats = self.empty_stats(settings);
        for pass in passes {
            let k = pass.level as u64;
            let c = &words[(present::HEADER_WORDS + present::PASS_WORDS * k) as usize..];
            let wide = |lo: u32, hi: u32| u64::from(lo) | (u64::from(hi) << 32);
            let steps = wide(c[1], c[2]);
            let p = PassStats {
                width: pass.width,
                height: pass.height,
                hits: u64::from(c[0]),
                steps,
                sdf_queries: steps,
                value_queries: wide(c[3], c[4]),
            };
            stats.total_steps += p.steps;
            stats.sdf_queries += p.sdf_queries;
            stats.value_queries += p.value_queries;
            stats.passes.push(p);
        }
        stats.pixels = fp.full;
        stats.hits = stats.passes.last().map_or(0, |p| p.hits);
        stats.seconds = started.elapsed().as_secs_f64();
        let heatmap_max = match picture {
            Picture::Shaded => None,
            Picture::Heatmap { max } => Some(max.unwrap_or(words[0]).max(1)),
        };
        Ok(TextureFrame {
            width: camera.width,
            height: camera.height,
            stats,
            heatmap_max,
        })
    }

    /// Builds the present pipelines (once) and sizes their buffers for `passes` passes.
    fn ensure_present(&mut self, passes: u64) -> Result<()> {
        if self.present.is_none() {
            let src = present::wgsl();
            codegen::validate_wgsl(&src, "the present kernels")?;
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
            let module = self
                .device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("nif present"),
                    source: wgpu::ShaderSource::Wgsl(src.into()),
                });
            let pipes = present::pipelines(&self.device, &module);
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(Error::Gpu(format!(
                    "{}: the present kernels failed to build: {e}",
                    self.name
                )));
            }
            self.present = Some(pipes);
        }
        if self
            .present_buffers
            .as_ref()
            .is_none_or(|b| b.passes_cap < passes)
        {
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
            let b = present::buffers(&self.device, passes.max(8), self.slot_stride);
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(Error::Gpu(format!(
                    "{}: cannot allocate the present buffers: {e}",
                    self.name
                )));
            }
            self.present_buffers = Some(b);
        }
        Ok(())
    }

    fn empty_stats(&self, settings: &RenderSettings) -> FrameStats {
        FrameStats {
            backend: "wgpu".into(),
            device: self.name.clone(),
            mode: settings.mode.name().into(),
            ..Default::default()
        }
    }
}

impl Renderer for WgpuRenderer {
    fn kind(&self) -> BackendKind {
        BackendKind::Wgpu
    }

    fn device(&self) -> &str {
        &self.name
    }

    fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<Frame> {
        let started = Instant::now();
        let fp = self.plan_frame(scene, camera, settings, u64::MAX)?;
        let Some(bufs) = self.buffers.as_ref() else {
            return Err(Error::Gpu("frame buffers missing".into()));
        };
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("nif frame"),
            });
        self.encode_cascade(&fp, &mut encoder, 0..fp.plan.len())?;
        let total = fp.cascade.total_pixels();
        let bytes = total * RECORD_BYTES;
        encoder.copy_buffer_to_buffer(&bufs.records, 0, &bufs.staging, 0, bytes);
        let index = self.submit_checked(scope, encoder, &fp.shape)?;
        let staging = bufs.staging.clone();
        self.uploaded = fp.weights.clone();

        // Read back, waiting at most the timeout.
        let raw = self.read_buffer(&staging, bytes, index, "the frame")?;
        let records: Vec<[u32; 4]> = bytemuck::pod_collect_to_vec(&raw);

        let mut stats = self.empty_stats(settings);
        for pass in fp.cascade.passes() {
            let from = pass.first_pixel as usize;
            let n = pass.pixels() as usize;
            let mut p = PassStats {
                width: pass.width,
                height: pass.height,
                ..Default::default()
            };
            for r in &records[from..from + n] {
                p.hits += u64::from(r[2] & HIT_BIT != 0);
                p.steps += u64::from(r[1]);
                p.sdf_queries += u64::from(r[1]);
                p.value_queries += u64::from(r[2] & !HIT_BIT);
            }
            stats.total_steps += p.steps;
            stats.sdf_queries += p.sdf_queries;
            stats.value_queries += p.value_queries;
            stats.passes.push(p);
        }
        let last = &records[fp.cascade.last().first_pixel as usize..total as usize];
        let hit: Vec<bool> = last.iter().map(|r| r[2] & HIT_BIT != 0).collect();
        stats.pixels = fp.full;
        stats.hits = hit.iter().filter(|h| **h).count() as u64;
        stats.seconds = started.elapsed().as_secs_f64();
        Ok(Frame {
            width: camera.width,
            height: camera.height,
            color: last.iter().map(|r| r[3].to_le_bytes()).collect(),
            depth: last.iter().map(|r| f32::from_bits(r[0])).collect(),
            hit,
            steps: last.iter().map(|r| r[1]).collect(),
            sdf_queries: last.iter().map(|r| r[1]).collect(),
            value_queries: last.iter().map(|r| r[2] & !HIT_BIT).collect(),
            stats,
        })
    }
}
