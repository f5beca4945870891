//! Builders for the wgpu objects the backend makes in several places: shader modules from
//! checked WGSL (with what is built from them under one validation error scope), compute
//! pipelines and their layouts, buffers, and the compute stage's bind group layout entries.

use std::num::NonZeroU64;

use super::codegen;
use crate::{Error, Result};

/// Checks `src` with naga (`what` names it in a parse or validation error), then, under a
/// validation error scope, makes it a shader module labelled `label` and builds from it what
/// `build` makes. A validation error the device reports is [`Error::Gpu`]
/// "`failing` failed to build: …".
pub(super) fn build_wgsl<T>(
    device: &wgpu::Device,
    label: &str,
    src: String,
    what: &str,
    failing: &str,
    build: impl FnOnce(&wgpu::ShaderModule) -> T,
) -> Result<T> {
    codegen::validate_wgsl(&src, what)?;
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    let built = build(&module);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(Error::Gpu(format!("{failing} failed to build: {e}")));
    }
    Ok(built)
}

/// The compute pipeline labelled `label` that runs `entry` of `module` under `layout` (`None`:
/// the layout wgpu derives from the module).
pub(super) fn compute_pipeline(
    device: &wgpu::Device,
    label: &str,
    layout: Option<&wgpu::PipelineLayout>,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout,
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// The pipeline layout labelled `label` over the one bind group layout `bind_layout`.
pub(super) fn pipeline_layout(
    device: &wgpu::Device,
    label: &str,
    bind_layout: &wgpu::BindGroupLayout,
) -> wgpu::PipelineLayout {
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(bind_layout)],
        immediate_size: 0,
    })
}

/// An unmapped buffer labelled `label` of `size` bytes for `usage`.
pub(super) fn buffer(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// A bind group layout entry at `binding` of type `ty`, seen by the compute stage.
pub(super) fn compute_entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    }
}

/// A storage buffer at `binding`, without a dynamic offset or a least size.
pub(super) fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    compute_entry(
        binding,
        wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
    )
}

/// A uniform buffer at `binding`, with a dynamic offset or not, and its least size.
pub(super) fn uniform_entry(
    binding: u32,
    has_dynamic_offset: bool,
    min_binding_size: Option<NonZeroU64>,
) -> wgpu::BindGroupLayoutEntry {
    compute_entry(
        binding,
        wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset,
            min_binding_size,
        },
    )
}
