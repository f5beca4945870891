// common.wgsl — shared by every nif compute pipeline (march and LoD).
//
// The dispatch parameters, the buffers, and the small vector helpers of glam written out in
// glam's operation order, so that the kernels compute what `crates/nif-render/src/march.rs` and
// `nif_core::Camera::ray_dir` compute on the CPU (DESIGN.md, "The renderer contract").
//
// `Params` must match `GpuParams` in `crates/nif-render/src/gpu/layout.rs`.

struct Params {
    // xyz: the eye (normalised space); w: tan(fov_y / 2).
    eye: vec4<f32>,
    // xyz: the image-plane x axis; w: the full-resolution width in pixels.
    right: vec4<f32>,
    // xyz: the image-plane y axis; w: the full-resolution height in pixels.
    up: vec4<f32>,
    // xyz: the viewing direction; w: the normalised isovalue.
    forward: vec4<f32>,
    // δ, L (× safety), κ, ε — `MarchParams`.
    march: vec4<f32>,
    // this pass's scale (full-resolution pixels per pass pixel), this pass's pixel angle
    // (for the retraction), +∞, −∞ (WGSL has no infinity literal).
    lod: vec4<f32>,
    // max_steps, adaptive (0/1), refine (0/1), retraction (0 derived, 1 literal).
    flags: vec4<u32>,
    // pass width, pass height, index of this pass's first record, has a handed-down start (0/1).
    pass_info: vec4<u32>,
    // first row of this dispatch's band, rows in the band, shade hits (0/1), 0.
    band: vec4<u32>,
    // the finer pass the LoD kernels write for: width, height, 0, 0.
    fine: vec4<u32>,
}

@group(0) @binding(0) var<uniform> P: Params;
// The scene's numbers: network weights (`ValueNet::flat_params`, `DomainNet::flat_params`), the
// normalisation and the analytic fields' parameters, at offsets fixed by the code generator.
// Binding 1, `W`, is declared by the generated code as `array<f32, N>` with the scene's exact
// length N, so constant indices are checked when the shader is built, not on every load.
// Per pixel of every pass: depth bits (+∞ on a miss), steps, value queries | hit << 31, RGBA8.
@group(0) @binding(2) var<storage, read_write> records: array<vec4<u32>>;
// Per pixel of every pass, for the cascade: reached depth, slope, handed-down depth, 0.
@group(0) @binding(3) var<storage, read_write> lod_state: array<vec4<f32>>;
// The start depths handed to the next pass (its resolution).
@group(0) @binding(5) var<storage, read_write> start: array<f32>;

fn inf() -> f32 {
    return P.lod.z;
}

fn neg_inf() -> f32 {
    return P.lod.w;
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
    let w = P.right.w;
    let h = P.up.w;
    let u = (2.0 * x / w - 1.0) * P.eye.w * (w / h);
    let v = (1.0 - 2.0 * y / h) * P.eye.w;
    return normalize3(P.forward.xyz + u * P.right.xyz + v * P.up.xyz);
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
