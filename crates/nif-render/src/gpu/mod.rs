//! The wgpu backend: the renderer contract as WGSL compute kernels, held to the CPU reference.
//!
//! One frame is one submission: for each pass of the cascade, the march kernel (in row bands, so
//! no single dispatch runs long enough to trip a driver watchdog), then one dispatch that
//! retracts its depths, upscales them ×2 and min-pools them with the 3×3 cross for the next
//! pass; the last pass shades its hits. The per-pixel records of every pass (depth, steps, value queries, hit,
//! colour) are copied back once, so [`FrameStats`] totals are exact and defined as the CPU's.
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

pub mod codegen;
mod layout;

use std::collections::HashMap;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nif_core::{Camera, Scene};

use crate::frame::{Frame, FrameStats, PassStats};
use crate::march::{self, MarchParams, pass_sizes};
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
        let health = Arc::new(Mutex::new(DeviceHealth::default()));
        let h = Arc::clone(&health);
        device.set_device_lost_callback(move |reason, msg| {
            lock(&h).lost = Some(format!("{reason:?}: {msg}"));
        });
        let h = Arc::clone(&health);
        device.on_uncaptured_error(Arc::new(move |e| lock(&h).uncaptured.push(e.to_string())));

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
    fn band_rows(&self, width: u32, max_steps: u32) -> u32 {
        let per_row = u64::from(width) * u64::from(max_steps.max(1));
        let rows = (self.options.max_steps_per_dispatch / per_row.max(1)).clamp(1, 1 << 20) as u32;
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
    let e = camera.eye;
    GpuParams {
        eye: [e.x, e.y, e.z, b.tan_half_fov],
        right: [b.right.x, b.right.y, b.right.z, camera.width as f32],
        up: [b.up.x, b.up.y, b.up.z, camera.height as f32],
        forward: [b.forward.x, b.forward.y, b.forward.z, params.iso],
        march: [params.delta, params.lipschitz, params.kappa, params.epsilon],
        lod: [0.0, 0.0, f32::INFINITY, f32::NEG_INFINITY],
        flags: [
            params.max_steps,
            u32::from(params.adaptive),
            u32::from(params.refine),
            u32::from(settings.retraction == Retraction::Literal),
        ],
        ..GpuParams::default()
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
        self.check_health()?;
        march::check_camera(camera)?;
        let params = MarchParams::new(scene, settings)?;
        let shape = self.shape(scene);
        let weights = shape.params(scene)?;
        self.pipeline(&shape)?;

        // The frame's plan: passes, their records, the dispatches.
        let sizes = pass_sizes(camera.width, camera.height, settings.passes());
        let mut offsets = Vec::with_capacity(sizes.len());
        let mut total = 0u64;
        for &(w, h) in &sizes {
            offsets.push(total);
            total += u64::from(w) * u64::from(h);
        }
        let base = base_params(camera, &params, settings);
        let mut plan = Vec::new();
        for (level, &(w, h)) in sizes.iter().enumerate() {
            let scale = (1u32 << (sizes.len() - 1 - level)) as f32;
            let is_last = level + 1 == sizes.len();
            let offset = u32::try_from(offsets[level])
                .map_err(|_| Error::InvalidSettings("frame too large".into()))?;
            let mut p = base;
            p.lod[0] = scale;
            p.lod[1] = camera.pixel_angle() * scale;
            p.pass_info = [w, h, offset, u32::from(level > 0)];
            let rows = self.band_rows(w, params.max_steps);
            let mut row0 = 0;
            while row0 < h {
                let band = rows.min(h - row0);
                let mut pb = p;
                pb.band = [row0, band, u32::from(is_last), 0];
                plan.push(Dispatch::March {
                    params: pb,
                    groups: (w.div_ceil(8), band.div_ceil(8)),
                });
                row0 += band;
            }
            if !is_last {
                let (fw, fh) = sizes[level + 1];
                let mut pl = p;
                pl.fine = [fw, fh, 0, 0];
                plan.push(Dispatch::Upscale {
                    params: pl,
                    groups: (fw.div_ceil(8), fh.div_ceil(8)),
                });
            }
        }
        let full = u64::from(camera.width) * u64::from(camera.height);
        self.ensure_buffers(total, full, plan.len() as u64, weights.len() as u64)?;
        let Some(bufs) = self.buffers.as_ref() else {
            return Err(Error::Gpu("frame buffers missing".into()));
        };
        let pipeline = self
            .marchers
            .get(&shape)
            .ok_or_else(|| Error::Gpu(format!("no pipeline for {shape}")))?;
        let binding = &self.bindings[binding_index(shape.weights)];
        let bind_group = &bufs.bind_groups[binding_index(shape.weights)];

        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        if self.uploaded != weights {
            self.queue
                .write_buffer(&bufs.weights, 0, bytemuck::cast_slice(&weights));
        }
        let stride = self.slot_stride as usize;
        let mut slots = vec![0u8; plan.len() * stride];
        for (k, d) in plan.iter().enumerate() {
            let (Dispatch::March { params, .. } | Dispatch::Upscale { params, .. }) = d;
            slots[k * stride..k * stride + size_of::<GpuParams>()]
                .copy_from_slice(bytemuck::bytes_of(params));
        }
        self.queue.write_buffer(&bufs.params, 0, &slots);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("nif frame"),
            });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("nif cascade"),
                timestamp_writes: None,
            });
            for (k, d) in plan.iter().enumerate() {
                let (pipe, groups) = match d {
                    Dispatch::March { groups, .. } => (pipeline, groups),
                    Dispatch::Upscale { groups, .. } => (&binding.upscale, groups),
                };
                pass.set_pipeline(pipe);
                pass.set_bind_group(0, bind_group, &[(k * stride) as u32]);
                pass.dispatch_workgroups(groups.0, groups.1, 1);
            }
        }
        let bytes = total * RECORD_BYTES;
        encoder.copy_buffer_to_buffer(&bufs.records, 0, &bufs.staging, 0, bytes);
        let index = self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!(
                "{}: the frame for {shape} was rejected: {e}",
                self.name
            )));
        }
        self.uploaded = weights;

        // Read back, waiting at most the timeout.
        let slice = bufs.staging.slice(0..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let waited = self.device.poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: Some(self.options.timeout),
        });
        if let Err(e) = waited {
            let msg = match e {
                wgpu::PollError::Timeout => format!(
                    "{}: the frame did not finish within {:?}; the device is in an unknown state, \
                     create a new renderer",
                    self.name, self.options.timeout
                ),
                other => format!("{}: waiting for the frame failed: {other}", self.name),
            };
            self.poisoned = Some(msg.clone());
            return Err(Error::Gpu(msg));
        }
        self.check_health()?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                return Err(Error::Gpu(format!(
                    "{}: reading the frame back failed: {e}",
                    self.name
                )));
            }
            Err(_) => {
                return Err(Error::Gpu(format!(
                    "{}: the frame's read-back never completed",
                    self.name
                )));
            }
        }
        let records: Vec<[u32; 4]> = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("{}: mapping the frame failed: {e}", self.name)))?;
            bytemuck::pod_collect_to_vec(&view)
        };
        bufs.staging.unmap();

        let mut stats = FrameStats {
            backend: "wgpu".into(),
            device: self.name.clone(),
            mode: settings.mode.name().into(),
            ..Default::default()
        };
        for (level, &(w, h)) in sizes.iter().enumerate() {
            let from = offsets[level] as usize;
            let n = (u64::from(w) * u64::from(h)) as usize;
            let mut p = PassStats {
                width: w,
                height: h,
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
        let last = &records[offsets[sizes.len() - 1] as usize..];
        let hit: Vec<bool> = last.iter().map(|r| r[2] & HIT_BIT != 0).collect();
        stats.pixels = full;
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
