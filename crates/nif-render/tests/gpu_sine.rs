//! `nif_sin` and `nif_cos` of `shaders/sine.wgsl` (the value networks' sine on every wgpu
//! adapter) against f64 on the device, and against the CPU backend's own sine
//! (`nif_kernels::simd::sin`), over the arguments a network gives them: pre-activations of a few
//! hundred radians, and Fourier arguments up to 2⁹π.
//!
//! Without an adapter the test prints a loud SKIP; with `NIF_REQUIRE_GPU=1` it fails.

#[macro_use]
mod parity;

use std::sync::Mutex;

use nif_render::gpu::WgpuOptions;
use nif_render::gpu::codegen;
use wgpu::util::DeviceExt as _;

/// lavapipe spreads one device over every core: tests that share it take turns.
static DEVICE: Mutex<()> = Mutex::new(());

/// `(nif_sin x, nif_cos x)` for every x, computed on the renderer's device.
fn on_device(device: &wgpu::Device, queue: &wgpu::Queue, xs: &[f32]) -> Vec<[f32; 2]> {
    let src = format!(
        "{}\n@group(0) @binding(0) var<storage, read> xs: array<f32>;\n\
         @group(0) @binding(1) var<storage, read_write> out: array<vec2<f32>>;\n\
         @compute @workgroup_size(64)\nfn main(@builtin(global_invocation_id) gid: vec3<u32>) {{\n    \
         let i = gid.x;\n    if i < arrayLength(&xs) {{ out[i] = vec2<f32>(nif_sin(xs[i]), nif_cos(xs[i])); }}\n}}\n",
        codegen::SINE_WGSL
    );
    codegen::validate_wgsl(&src, "the sine test").expect("sine.wgsl validates");
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("nif sine test"),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("nif sine test"),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let input = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("nif sine xs"),
        contents: bytemuck::cast_slice(xs),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let bytes = (xs.len() * 8) as u64;
    let out = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("nif sine out"),
        size: bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let read = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("nif sine read"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("nif sine test"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: input.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: out.as_entire_binding(),
            },
        ],
    });
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups((xs.len() as u32).div_ceil(64), 1, 1);
    }
    enc.copy_buffer_to_buffer(&out, 0, &read, 0, bytes);
    queue.submit([enc.finish()]);
    read.slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.expect("map"));
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("poll");
    let view = read.slice(..).get_mapped_range().expect("mapped");
    bytemuck::cast_slice(&view).to_vec()
}

#[test]
fn the_wgsl_sine_is_the_cpus_within_the_f32_noise() {
    let start = || parity::wgpu(WgpuOptions::default(), "gpu_sine");
    let Some((_turn, r)) = parity::turn_and(&DEVICE, start) else {
        return;
    };
    // A dense sweep of [−4π, 4π] (where every quadrant and the reduction's ties are), then
    // arguments out to 2⁹π·1.1 ≈ 1769 (the largest Fourier argument at L = 10) and to 8192.
    let mut xs: Vec<f32> = (0..=200_000)
        .map(|i| (i as f32 / 100_000.0 - 1.0) * 4.0 * std::f32::consts::PI)
        .collect();
    xs.extend((0..=100_000).map(|i| (i as f32 / 50_000.0 - 1.0) * 1769.0));
    xs.extend((0..=20_000).map(|i| (i as f32 / 10_000.0 - 1.0) * 8192.0));
    let got = on_device(r.wgpu_device(), r.wgpu_queue(), &xs);
    let (mut worst_sin, mut worst_cos, mut worst_cpu) = (0f64, 0f64, 0f64);
    for (&x, &[s, c]) in xs.iter().zip(&got) {
        let x64 = f64::from(x);
        // Absolute error against f64, beyond the f32 rounding of the result (≤ 6e-8 on [−1, 1]).
        worst_sin = worst_sin.max((f64::from(s) - x64.sin()).abs());
        worst_cos = worst_cos.max((f64::from(c) - x64.cos()).abs());
        worst_cpu = worst_cpu.max((s - nif_kernels::simd::sin(x)).abs().into());
    }
    eprintln!(
        "nif_sin: max |error| {worst_sin:.3e}; nif_cos: {worst_cos:.3e}; against the CPU's sine \
         {worst_cpu:.3e} ({} arguments)",
        xs.len()
    );
    // The CPU's sine is within 1.2e-7 of f64 (`nif_kernels::simd`); the same polynomial on the
    // device may take the neighbouring multiple of π at a tie, which stays within the bound.
    assert!(worst_sin < 2.5e-7, "nif_sin: max |error| {worst_sin:e}");
    assert!(worst_cos < 2.5e-7, "nif_cos: max |error| {worst_cos:e}");
    assert!(
        worst_cpu < 2.5e-7,
        "nif_sin against the CPU's: {worst_cpu:e}"
    );
}
