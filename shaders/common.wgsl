// common.wgsl — shared by every nif compute pipeline (march and LoD).
//
// The dispatch parameters, the buffers, and the small vector helpers of glam written out in
// glam's operation order, so that the kernels compute what `crates/nif-render/src/march.rs`,
// `ray_loop.rs`, `cascade.rs` and `nif_core::Camera::ray_dir` compute on the CPU (`docs/DESIGN.md`,
// "The renderer contract").
//
// `Params` must match `GpuParams` in `crates/nif-render/src/gpu/layout.rs` field for field (a
// test there compares naga's layout of it with the Rust struct). Each vec3 is completed to 16
// bytes by the scalar after it.

struct Params {
    // The camera (`Camera::basis`): the eye in normalised space, tan(fov_y / 2), the image
    // plane's axes and the viewing direction, the full-resolution size in pixels.
    eye: vec3<f32>,
    tan_half_fov: f32,
    right: vec3<f32>,
    full_width: f32,
    up: vec3<f32>,
    full_height: f32,
    forward: vec3<f32>,
    // `MarchParams`: the normalised isovalue, δ, L (× safety), κ, ε.
    iso: f32,
    delta: f32,
    lipschitz: f32,
    kappa: f32,
    epsilon: f32,
    // This pass of the `LodCascade` (`CascadePass`): full-resolution pixels per pass pixel, the
    // pass pixel's angle (for the retraction).
    pass_scale: f32,
    pixel_angle: f32,
    // +∞ and −∞ (WGSL has no infinity literal).
    infinity: f32,
    neg_infinity: f32,
    // `MarchParams` again: steps per ray, adaptive (0/1), refine (0/1); the retraction
    // (0 derived, 1 literal, 2 history).
    max_steps: u32,
    adaptive: u32,
    refine: u32,
    retraction: u32,
    // The pass: its size, the index of its first record (`CascadePass::first_pixel`), whether
    // it has start depths handed down (0/1).
    pass_width: u32,
    pass_height: u32,
    first_record: u32,
    has_start: u32,
    // This dispatch's band of rows: the first, how many, whether to shade hits (0/1), and the
    // slot of `pool` its invocations take pixels from.
    band_start: u32,
    band_rows: u32,
    shade_hits: u32,
    pool_slot: u32,
    // The finer pass the LoD kernel writes for.
    fine_width: u32,
    fine_height: u32,
    // Iterations a march invocation may run (lavapipe's loop limit, see march.wgsl), and the
    // most one ray takes (`max_steps`, as many again skipped by the inside skip, refinement,
    // shading and the iteration that takes the next pixel: `GpuParams::frame`).
    ray_budget: u32,
    ray_iterations: u32,
    // The domain box's corners, normalised, and what the march does with it (`wall_mode`, bits):
    // 1 rescue outside samples at it (`MarchParams::wall_box`), 2 clip the rays of the pass
    // whose hits are shown to it, 4 clip every pass's (`MarchParams::clip_box`, `clip_all`).
    wall_min: vec3<f32>,
    wall_mode: u32,
    wall_max: vec3<f32>,
    // `MarchParams::inside_skip` (0/1): samples inside an inside sample's ball take no SDF query.
    inside_skip: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
// The scene's numbers: network weights (`ValueNet::flat_params`, `DomainNet::flat_params`), the
// normalisation and the analytic fields' parameters, at offsets fixed by the code generator.
// Binding 1, `W`, is declared by the generated code as `array<f32, N>` with the scene's exact
// length N, so constant indices are checked when the shader is built, not on every load.
// Per pixel of every pass: depth bits (+∞ on a miss), steps, value queries | hit << 31, RGBA8.
@group(0) @binding(2) var<storage, read_write> records: array<vec4<u32>>;
// Per pixel of every pass, for the cascade: reached depth, slope, handed-down depth, and the
// depth of the last inside sample (for the cascade's decision, `LodCascade::falls_back`).
@group(0) @binding(3) var<storage, read_write> lod_state: array<vec4<f32>>;
// Per dispatch (zeroed per frame): a start dispatch's queued pixels, a march dispatch's pixels taken.
@group(0) @binding(4) var<storage, read_write> pool: array<atomic<u32>>;
// The start depths handed to the next pass (its resolution).
@group(0) @binding(5) var<storage, read_write> start: array<f32>;
// The pixels of a march dispatch's band whose ray has a first step (`start_rays`), by index in
// the band; their count is the pool counter of the dispatch before the march's.
@group(0) @binding(6) var<storage, read_write> queue: array<u32>;

fn inf() -> f32 {
    return P.infinity;
}

fn neg_inf() -> f32 {
    return P.neg_infinity;
}

// glam's `Vec3::dot`: (x·x') + (y·y') + (z·z'), left to right.
fn dot3(a: vec3<f32>, b: vec3<f32>) -> f32 {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

// glam's `Vec3::length`.
fn length3(a: vec3<f32>) -> f32 {
    return sqrt(dot3(a, a));
}

// glam's `Vec3::normalize`: `a * (1 / length)`.
fn normalize3(a: vec3<f32>) -> vec3<f32> {
    return a * (1.0 / length3(a));
}

// glam's `Vec3::max_element`.
fn max_element3(a: vec3<f32>) -> f32 {
    return max(max(a.x, a.y), a.z);
}

// `Camera::ray_dir`: the unit direction through full-resolution pixel position (x, y).
fn ray_dir(x: f32, y: f32) -> vec3<f32> {
    let w = P.full_width;
    let h = P.full_height;
    let u = (2.0 * x / w - 1.0) * P.tan_half_fov * (w / h);
    let v = (1.0 - 2.0 * y / h) * P.tan_half_fov;
    return normalize3(P.forward + u * P.right + v * P.up);
}

// `march::sphere_interval`: (max(t0, 0), t1, 1) inside the unit sphere, (0, 0, 0) on a miss.
fn sphere_interval(origin: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    let b = dot3(origin, dir);
    let c = dot3(origin, origin) - 1.0;
    let disc = b * b - c;
    if disc < 0.0 {
        return vec3<f32>(0.0, 0.0, 0.0);
    }
    let sq = sqrt(disc);
    let t1 = -b + sq;
    if t1 < 0.0 {
        return vec3<f32>(0.0, 0.0, 0.0);
    }
    return vec3<f32>(max(-b - sq, 0.0), t1, 1.0);
}
