//! Presenting a frame on the device: the kernels that turn the last pass's records into a
//! caller's RGBA8 texture (shaded colours, or the heat map of queries per pixel) and count the
//! per-pass totals with atomics, so a frame can be shown without its pixels leaving the device.
//!
//! Counters (`u32` words, cleared per frame): word 0 is the largest step count of the last pass
//! (the heat map's scale); pass `k` owns words `8 + 8k ..`: hits, steps (low, high), value
//! queries (low, high), capped rays (`crate::frame::is_capped`). 64-bit totals are carried by hand: WGSL has no 64-bit atomics.

use std::num::NonZeroU64;

use super::objects::{self, compute_entry, storage_entry, uniform_entry};
use crate::output::viridis;

/// Bytes of one [`PresentParams`] slot before alignment.
pub(crate) const PARAMS_BYTES: u64 = 36;

/// Words of the counters buffer before the first pass's.
pub(crate) const HEADER_WORDS: u64 = 8;

/// Words per pass in the counters buffer.
pub(crate) const PASS_WORDS: u64 = 8;

/// Workgroups of the counting kernel at most (a 1-D dispatch; each thread strides).
pub(crate) const MAX_COUNT_GROUPS: u32 = 65_535;

/// One present dispatch's parameters; must match `Present` in [`wgsl`] field for field (checked
/// against naga's layout in this module's tests).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct PresentParams {
    /// Index of the pass's first record.
    pub(crate) first_record: u32,
    /// Records of the pass.
    pub(crate) records: u32,
    /// Index of the pass, 0 the coarsest (where its counters go).
    pub(crate) pass_index: u32,
    /// Whether it is the last pass (0/1), whose largest step count scales the heat map.
    pub(crate) last_pass: u32,
    /// Width of the image painted.
    pub(crate) width: u32,
    /// Its height.
    pub(crate) height: u32,
    /// Paint the heat map of queries (1) or the shaded colours (0).
    pub(crate) heatmap: u32,
    /// The heat map's fixed maximum (0: the frame's own largest count).
    pub(crate) heatmap_max: u32,
    /// Steps per ray per pass (`MarchParams::max_steps`): a record that used them all without a
    /// hit counts as capped.
    pub(crate) max_steps: u32,
}

/// The WGSL of the present kernels, with the viridis control points of
/// [`crate::output::viridis`] baked in so the heat map matches the CPU's.
pub(crate) fn wgsl() -> String {
    let points: Vec<String> = (0..=10)
        .map(|i| {
            let c = viridis(i as f32 / 10.0);
            format!("vec3<f32>({}.0, {}.0, {}.0)", c[0], c[1], c[2])
        })
        .collect();
    format!(
        "const VIRIDIS = array<vec3<f32>, 11>({});\n{}",
        points.join(", "),
        PRESENT_WGSL
    )
}

const PRESENT_WGSL: &str = r"
// `PresentParams` in `crates/nif-render/src/gpu/present.rs`.
struct Present {
    first_record: u32,
    records: u32,
    pass_index: u32,
    last_pass: u32,
    width: u32,
    height: u32,
    heatmap: u32,
    heatmap_max: u32,
    max_steps: u32,
}

@group(0) @binding(0) var<uniform> pr: Present;
@group(0) @binding(1) var<storage, read> records: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(3) var target_tex: texture_storage_2d<rgba8unorm, write>;

const HIT_BIT: u32 = 0x80000000u;
const GROUP: u32 = 64u;

var<workgroup> wg_hits: array<u32, 64>;
var<workgroup> wg_steps: array<vec2<u32>, 64>;
var<workgroup> wg_vq: array<vec2<u32>, 64>;
var<workgroup> wg_max: array<u32, 64>;
var<workgroup> wg_capped: array<u32, 64>;

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2<u32>(lo, a.y + b.y + select(0u, 1u, lo < a.x));
}

fn atomic_add64(at: u32, v: vec2<u32>) {
    let old = atomicAdd(&counters[at], v.x);
    let carry = select(0u, 1u, old + v.x < old);
    atomicAdd(&counters[at + 1u], v.y + carry);
}

@compute @workgroup_size(64)
fn count(
    @builtin(local_invocation_index) li: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let first = pr.first_record;
    let n = pr.records;
    let stride = nwg.x * GROUP;
    var hits = 0u;
    var capped = 0u;
    var steps = vec2<u32>(0u, 0u);
    var vq = vec2<u32>(0u, 0u);
    var mx = 0u;
    for (var i = wid.x * GROUP + li; i < n; i += stride) {
        let r = records[first + i];
        let hit = (r.z & HIT_BIT) != 0u;
        hits += select(0u, 1u, hit);
        // `frame::is_capped`.
        capped += select(0u, 1u, !hit && r.y >= pr.max_steps);
        steps = add64(steps, vec2<u32>(r.y, 0u));
        vq = add64(vq, vec2<u32>(r.z & ~HIT_BIT, 0u));
        // The heat map's scale: queries (steps and value queries), as `Frame::queries`.
        mx = max(mx, r.y + (r.z & ~HIT_BIT));
    }
    wg_hits[li] = hits;
    wg_steps[li] = steps;
    wg_vq[li] = vq;
    wg_max[li] = mx;
    wg_capped[li] = capped;
    workgroupBarrier();
    for (var s = GROUP / 2u; s > 0u; s = s >> 1u) {
        if (li < s) {
            wg_hits[li] = wg_hits[li] + wg_hits[li + s];
            wg_steps[li] = add64(wg_steps[li], wg_steps[li + s]);
            wg_vq[li] = add64(wg_vq[li], wg_vq[li + s]);
            wg_max[li] = max(wg_max[li], wg_max[li + s]);
            wg_capped[li] = wg_capped[li] + wg_capped[li + s];
        }
        workgroupBarrier();
    }
    if (li == 0u) {
        let at = 8u + 8u * pr.pass_index;
        atomicAdd(&counters[at], wg_hits[0]);
        atomic_add64(at + 1u, wg_steps[0]);
        atomic_add64(at + 3u, wg_vq[0]);
        atomicAdd(&counters[at + 5u], wg_capped[0]);
        if (pr.last_pass != 0u) {
            atomicMax(&counters[0], wg_max[0]);
        }
    }
}

// The CPU's viridis (output.rs), step for step; rounding half away from zero as Rust does.
fn heat(v: u32, m: u32) -> vec4<f32> {
    var table = VIRIDIS;
    let t = clamp(f32(v) / f32(m), 0.0, 1.0);
    let x = t * 10.0;
    let i = min(u32(floor(x)), 9u);
    let f = x - f32(i);
    let a = table[i];
    let b = table[i + 1u];
    let y = a + f * (b - a);
    return vec4<f32>(floor(y + vec3<f32>(0.5)) / 255.0, 1.0);
}

@compute @workgroup_size(8, 8)
fn paint(@builtin(global_invocation_id) g: vec3<u32>) {
    let w = pr.width;
    let h = pr.height;
    if (g.x >= w || g.y >= h) {
        return;
    }
    let r = records[pr.first_record + g.y * w + g.x];
    var c: vec4<f32>;
    if (pr.heatmap == 0u) {
        c = unpack4x8unorm(r.w);
    } else {
        var m = pr.heatmap_max;
        if (m == 0u) {
            m = atomicLoad(&counters[0]);
        }
        m = max(m, 1u);
        c = heat(min(r.y + (r.z & ~HIT_BIT), m), m);
    }
    textureStore(target_tex, vec2<i32>(g.xy), c);
}
";

/// The present pipelines and their bind group layout.
pub(crate) struct Pipelines {
    pub(crate) layout: wgpu::BindGroupLayout,
    pub(crate) count: wgpu::ComputePipeline,
    pub(crate) paint: wgpu::ComputePipeline,
}

/// Builds the present pipelines on `device` (the caller holds an error scope).
pub(crate) fn pipelines(device: &wgpu::Device, module: &wgpu::ShaderModule) -> Pipelines {
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("nif present"),
        entries: &[
            uniform_entry(0, true, NonZeroU64::new(PARAMS_BYTES)),
            storage_entry(1, true),
            storage_entry(2, false),
            compute_entry(
                3,
                wgpu::BindingType::StorageTexture {
                    access: wgpu::StorageTextureAccess::WriteOnly,
                    format: wgpu::TextureFormat::Rgba8Unorm,
                    view_dimension: wgpu::TextureViewDimension::D2,
                },
            ),
        ],
    });
    let pipeline_layout = objects::pipeline_layout(device, "nif present", &layout);
    let make = |entry: &str| {
        objects::compute_pipeline(device, entry, Some(&pipeline_layout), module, entry)
    };
    Pipelines {
        count: make("count"),
        paint: make("paint"),
        layout,
    }
}

/// Buffers of the present step, sized for the most passes so far.
pub(crate) struct PresentBuffers {
    /// Passes they hold.
    pub(crate) passes_cap: u64,
    /// One parameter slot per pass, plus one for painting.
    pub(crate) params: wgpu::Buffer,
    /// The counters (see the module docs).
    pub(crate) counters: wgpu::Buffer,
    /// Where the counters are read back.
    pub(crate) staging: wgpu::Buffer,
}

/// Bytes of the counters for `passes` passes.
pub(crate) fn counter_bytes(passes: u64) -> u64 {
    (HEADER_WORDS + PASS_WORDS * passes) * 4
}

/// Buffers for `passes` passes with parameter slots `slot_stride` bytes apart.
pub(crate) fn buffers(device: &wgpu::Device, passes: u64, slot_stride: u64) -> PresentBuffers {
    let make = |label: &str, size: u64, usage| objects::buffer(device, label, size, usage);
    PresentBuffers {
        passes_cap: passes,
        params: make(
            "nif present params",
            (passes + 1) * slot_stride,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        ),
        counters: make(
            "nif counters",
            counter_bytes(passes),
            wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        ),
        staging: make(
            "nif counters staging",
            counter_bytes(passes),
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::layout::tests::{fields, wgsl_layout};

    #[test]
    fn present_params_match_the_wgsl_uniform_field_for_field() {
        let rust = fields!(PresentParams;
            first_record, records, pass_index, last_pass, width, height, heatmap, heatmap_max,
            max_steps,
        );
        let (wgsl, span) = wgsl_layout(&wgsl(), "Present");
        assert_eq!(wgsl, rust);
        assert_eq!(u64::from(span), PARAMS_BYTES);
        assert_eq!(size_of::<PresentParams>() as u64, PARAMS_BYTES);
    }
}
