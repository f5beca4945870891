//! The device resources a frame uses: the bind group layouts and the LoD pipeline per way of
//! binding the weights, the march pipelines cached per [`ShaderShape`] (and per set of weights
//! when they are baked into the code, [`MarchKey`]), and the frame buffers (parameters, weights,
//! per-pixel records, LoD state, the march dispatches' pixel pools, start depths, staging) with
//! their bind groups, grown when a frame needs more.

use std::num::NonZeroU64;

use nif_core::Scene;

use super::WgpuRenderer;
use super::codegen::{self, NetLayout, ShaderShape, WeightBinding};
use super::layout::{GpuParams, RECORD_BYTES};
use super::objects::{self, storage_entry, uniform_entry};
use crate::{Error, Result};

/// Buffers sized for the largest frame so far, with the bind group over them.
pub(super) struct Buffers {
    /// Records (and `lod_state` entries) they hold: every pass of a frame.
    records_cap: u64,
    /// Pixels of the largest pass.
    pass_cap: u64,
    /// Dispatch parameter slots.
    slots_cap: u64,
    /// Floats of the parameter buffer.
    weights_cap: u64,
    pub(super) params: wgpu::Buffer,
    pub(super) weights: wgpu::Buffer,
    pub(super) records: wgpu::Buffer,
    pub(super) lod_state: wgpu::Buffer,
    /// One counter per dispatch slot: the pixels of its band handed out so far.
    pub(super) pool: wgpu::Buffer,
    #[expect(
        dead_code,
        reason = "only the bind group reads it; kept to show what it binds"
    )]
    pub(super) start: wgpu::Buffer,
    /// A band's pixels that march (`start_rays`, `shaders/march.wgsl`).
    #[expect(
        dead_code,
        reason = "only the bind group reads it; kept to show what it binds"
    )]
    pub(super) queue: wgpu::Buffer,
    pub(super) staging: wgpu::Buffer,
    /// One per [`WeightBinding`], in [`binding_index`] order.
    pub(super) bind_groups: [wgpu::BindGroup; 2],
}

/// The layouts and LoD pipelines for one way of binding the weights.
pub(super) struct Binding {
    pub(super) bind_layout: wgpu::BindGroupLayout,
    pub(super) pipeline_layout: wgpu::PipelineLayout,
    pub(super) upscale: wgpu::ComputePipeline,
}

/// Where a [`WeightBinding`]'s layout, bind group and pipelines sit in their pairs.
pub(super) fn binding_index(w: WeightBinding) -> usize {
    match w {
        WeightBinding::Uniform => 0,
        WeightBinding::Storage => 1,
    }
}

/// The two entry points of one march shader: a band's ray starts (`start_rays`, no loop, one
/// pixel an invocation) and its march over the pixels they queue (`march`).
pub(super) struct MarchPipelines {
    pub(super) start: wgpu::ComputePipeline,
    pub(super) march: wgpu::ComputePipeline,
}

/// Pipelines kept at most; the cache is emptied beyond this.
const MAX_PIPELINES: usize = 16;

/// What a march pipeline is built for: a shape, and with weights baked into the code
/// ([`WgpuOptions::bake_weights`](super::WgpuOptions::bake_weights)) the parameter buffer's
/// bits too, so a retrained network of the same shape gets its own pipeline.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(super) struct MarchKey {
    pub(super) shape: ShaderShape,
    pub(super) baked: Option<Vec<u32>>,
}

impl MarchKey {
    /// The key of `shape` with its parameter buffer `params`, baked or not (an analytic scene
    /// has no weights to bake).
    pub(super) fn new(shape: &ShaderShape, params: &[f32], bake: bool) -> Self {
        Self {
            shape: shape.clone(),
            baked: (bake && shape.has_net()).then(|| params.iter().map(|x| x.to_bits()).collect()),
        }
    }
}

/// The bind group layout for `weights`, its pipeline layout, and the LoD pipelines under it.
pub(super) fn make_binding(
    device: &wgpu::Device,
    lod: &wgpu::ShaderModule,
    weights: WeightBinding,
) -> Binding {
    let weights_entry = match weights {
        WeightBinding::Uniform => uniform_entry(1, false, None),
        WeightBinding::Storage => storage_entry(1, true),
    };
    let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("nif march"),
        entries: &[
            uniform_entry(0, true, NonZeroU64::new(size_of::<GpuParams>() as u64)),
            weights_entry,
            storage_entry(2, false),
            storage_entry(3, false),
            storage_entry(4, false),
            storage_entry(5, false),
            storage_entry(6, false),
        ],
    });
    let pipeline_layout = objects::pipeline_layout(device, "nif", &bind_layout);
    let entry = "upscale_min_pool";
    let upscale = objects::compute_pipeline(device, entry, Some(&pipeline_layout), lod, entry);
    Binding {
        bind_layout,
        pipeline_layout,
        upscale,
    }
}

impl WgpuRenderer {
    /// Builds (or finds in the cache) the march pipeline for `scene`'s shape (and weights, when
    /// they are baked in); returns its shape. [`Renderer::render`](crate::Renderer::render) does
    /// this on demand; calling it first keeps compile time out of a timed frame.
    pub fn prepare(&mut self, scene: &Scene) -> Result<ShaderShape> {
        let shape = self.shape(scene);
        let params = shape.params(scene)?;
        let key = self.march_key(&shape, &params);
        self.pipeline(&key, &params)?;
        Ok(shape)
    }

    /// Whether this renderer bakes a scene's numbers into its march kernels
    /// ([`WgpuOptions::bake_weights`](super::WgpuOptions::bake_weights), resolved for the
    /// adapter).
    pub fn bakes_weights(&self) -> bool {
        self.options
            .bake_weights
            .unwrap_or_else(|| self.is_software())
    }

    /// The pipeline key of `shape` with parameters `params` under this renderer's options.
    pub(super) fn march_key(&self, shape: &ShaderShape, params: &[f32]) -> MarchKey {
        MarchKey::new(shape, params, self.bakes_weights())
    }

    /// The shader shape of `scene` under this renderer's options.
    pub(super) fn shape(&self, scene: &Scene) -> ShaderShape {
        let mut shape = ShaderShape::of(scene, self.net_layout());
        if self.options.force_storage_weights {
            shape.weights = WeightBinding::Storage;
        }
        shape
    }

    /// The layout asked for, with `Auto` resolved for this adapter (and for whether its weights
    /// are baked in).
    fn net_layout(&self) -> NetLayout {
        match self.options.net_layout {
            NetLayout::Auto if self.is_software() && self.bakes_weights() => {
                NetLayout::UnrollUpTo(codegen::SOFTWARE_BAKED_UNROLL_MAX_MACS)
            }
            NetLayout::Auto if self.is_software() => {
                NetLayout::UnrollUpTo(codegen::SOFTWARE_UNROLL_MAX_MACS)
            }
            other => other,
        }
    }

    /// The march pipeline for `key`, built on first use; `params` is the shape's parameter buffer
    /// (baked into the code when the key says so).
    pub(super) fn pipeline(&mut self, key: &MarchKey, params: &[f32]) -> Result<&MarchPipelines> {
        let shape = &key.shape;
        if !self.marchers.contains_key(key) {
            let src = shape.march_wgsl_with(key.baked.as_ref().map(|_| params));
            let layout = &self.bindings[binding_index(shape.weights)].pipeline_layout;
            let failing = format!("the march shader for {shape}");
            let pipeline = objects::build_wgsl(
                &self.device,
                "nif march",
                src,
                &shape.to_string(),
                &failing,
                |module| {
                    let entry = |entry| {
                        objects::compute_pipeline(&self.device, entry, Some(layout), module, entry)
                    };
                    MarchPipelines {
                        start: entry("start_rays"),
                        march: entry("march"),
                    }
                },
            )?;
            self.check_health()?;
            if self.marchers.len() >= MAX_PIPELINES {
                self.marchers.clear();
            }
            self.marchers.insert(key.clone(), pipeline);
            self.building = true;
        }
        self.marchers
            .get(key)
            .ok_or_else(|| Error::Gpu(format!("no pipeline for {shape}")))
    }

    /// Makes sure the buffers hold `records` records, passes of `pass_pixels`, `slots` dispatch
    /// slots and `weights` floats, growing (and re-binding) them when they do not.
    pub(super) fn ensure_buffers(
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
        let make =
            |label: &str, size: u64, usage| objects::buffer(&self.device, label, size, usage);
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
        // COPY_SRC: the cascade's decision reads pass 0's entries back.
        let lod_state = make(
            "nif lod state",
            records * RECORD_BYTES,
            storage | wgpu::BufferUsages::COPY_SRC,
        );
        let pool = make(
            "nif pixel pools",
            slots * 4,
            storage | wgpu::BufferUsages::COPY_DST,
        );
        let start = make("nif start", pass_cap * 4, storage);
        let queue = make("nif queue", pass_cap * 4, storage);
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
                        binding: 4,
                        resource: pool.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: start.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 6,
                        resource: queue.as_entire_binding(),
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
            pool,
            start,
            queue,
            staging,
            bind_groups,
        });
        // A fresh weight buffer holds nothing yet.
        self.uploaded.clear();
        Ok(())
    }
}
