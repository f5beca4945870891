// common.cu — the CUDA C++ port of shaders/common.wgsl, shared by the march and LoD kernels.
//
// The dispatch parameters, the 3-vector helpers of glam in glam's operation order, the ray
// through a pixel and the sphere entry, so that the kernels compute what
// `crates/nif-render/src/march.rs`, `ray_loop.rs`, `cascade.rs` and `nif_core::Camera::ray_dir`
// compute on the CPU (`docs/DESIGN.md`, "The renderer contract"). The generated scene code
// (`gpu/codegen`, the CUDA dialect) calls `vec3`, `dot3`, `length3`, `max_element3`, `abs`,
// `min`, `max` on `float3` and `nif_sin` / `nif_cos` by name; they are defined here.
//
// Compiled at run time by NVRTC, so nothing is included: `float3`, `uint4`, `float4` and the
// math functions are NVRTC's built-ins.

// `Params` must match `GpuParams` in `crates/nif-render/src/gpu/layout.rs` field for field, as
// the WGSL `Params` of shaders/common.wgsl does: each 3-vector is three floats that the scalar
// after it completes to 16 bytes. The kernels take it by value (`__grid_constant__`: read in
// place from the parameter bank, never copied).
struct Params {
    float eye[3];
    float tan_half_fov;
    float right[3];
    float full_width;
    float up[3];
    float full_height;
    float forward[3];
    float iso;
    float delta;
    float lipschitz;
    float kappa;
    float epsilon;
    float pass_scale;
    float pixel_angle;
    float infinity;
    float neg_infinity;
    unsigned max_steps;
    unsigned adaptive;
    unsigned refine;
    unsigned retraction;
    unsigned pass_width;
    unsigned pass_height;
    unsigned first_record;
    unsigned has_start;
    unsigned band_start;
    unsigned band_rows;
    unsigned shade_hits;
    // The WGSL march kernel's pixel pool slot and loop budget (march.wgsl); march.cu runs one
    // pixel per thread and reads none of pool_slot, ray_budget, ray_iterations.
    unsigned pool_slot;
    unsigned fine_width;
    unsigned fine_height;
    unsigned ray_budget;
    unsigned ray_iterations;
    // The domain box's corners, normalised, and what the march does with it (`wall_mode`, bits):
    // 1 rescue outside samples at it (`MarchParams::wall_box`), 2 clip the rays of the pass
    // whose hits are shown to it, 4 clip every pass's (`MarchParams::clip_box`, `clip_all`).
    float wall_min[3];
    unsigned wall_mode;
    float wall_max[3];
    // `MarchParams::inside_skip` (0/1): samples inside an inside sample's ball take no SDF query.
    unsigned inside_skip;
};

// +∞ and −∞ (as the WGSL reads them from `P`: the same numbers).
__device__ __forceinline__ float inf() {
    return __int_as_float(0x7f800000);
}

__device__ __forceinline__ float neg_inf() {
    return __int_as_float(0xff800000);
}

// The 3-vector operators glam has and CUDA's `float3` lacks, component by component.
__device__ __forceinline__ float3 vec3(float a, float b, float c) {
    return make_float3(a, b, c);
}

__device__ __forceinline__ float3 vec3(float a) {
    return make_float3(a, a, a);
}

__device__ __forceinline__ float3 vec3(const float a[3]) {
    return make_float3(a[0], a[1], a[2]);
}

__device__ __forceinline__ float3 operator+(float3 a, float3 b) {
    return make_float3(a.x + b.x, a.y + b.y, a.z + b.z);
}

__device__ __forceinline__ float3 operator-(float3 a, float3 b) {
    return make_float3(a.x - b.x, a.y - b.y, a.z - b.z);
}

__device__ __forceinline__ float3 operator-(float3 a) {
    return make_float3(-a.x, -a.y, -a.z);
}

__device__ __forceinline__ float3 operator*(float3 a, float3 b) {
    return make_float3(a.x * b.x, a.y * b.y, a.z * b.z);
}

__device__ __forceinline__ float3 operator*(float3 a, float s) {
    return make_float3(a.x * s, a.y * s, a.z * s);
}

__device__ __forceinline__ float3 operator*(float s, float3 a) {
    return make_float3(s * a.x, s * a.y, s * a.z);
}

__device__ __forceinline__ float3 operator/(float3 a, float s) {
    return make_float3(a.x / s, a.y / s, a.z / s);
}

__device__ __forceinline__ float3 abs(float3 a) {
    return make_float3(fabsf(a.x), fabsf(a.y), fabsf(a.z));
}

__device__ __forceinline__ float3 max(float3 a, float3 b) {
    return make_float3(fmaxf(a.x, b.x), fmaxf(a.y, b.y), fmaxf(a.z, b.z));
}

__device__ __forceinline__ float3 min(float3 a, float3 b) {
    return make_float3(fminf(a.x, b.x), fminf(a.y, b.y), fminf(a.z, b.z));
}

// glam's `Vec3::dot`: (x·x') + (y·y') + (z·z'), left to right.
__device__ __forceinline__ float dot3(float3 a, float3 b) {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

// glam's `Vec3::length`.
__device__ __forceinline__ float length3(float3 a) {
    return sqrtf(dot3(a, a));
}

// glam's `Vec3::normalize`: `a * (1 / length)`.
__device__ __forceinline__ float3 normalize3(float3 a) {
    return a * (1.0f / length3(a));
}

// glam's `Vec3::max_element`.
__device__ __forceinline__ float max_element3(float3 a) {
    return fmaxf(fmaxf(a.x, a.y), a.z);
}

// `f32::sin` and `f32::cos` of the networks (the SIREN activations and the Fourier features),
// fast: the argument is reduced to [−π, π] (Cody–Waite, 2π in three parts, the first exact in 8
// bits so k·2π_hi is exact for |k| < 2^16), then the hardware's `__sinf` / `__cosf`, accurate
// to about 2^−21 in absolute terms on [−π, π] but not beyond it. ω0 = 30 and the Fourier
// frequencies up to 2^9·π make arguments of hundreds to thousands, where `__sinf` alone is off
// by far more than a network's precision; `sinf` is exact to an ulp but costs a long
// polynomial and a slow path. (`tests/cuda_host.rs` measures the reduction's error; the device
// script measures the whole against `sinf`.)
#define NIF_TWO_PI_HI 6.28125f
#define NIF_TWO_PI_MID 0.0019353072f
#define NIF_TWO_PI_LO 1.0253132e-11f
#define NIF_INV_TWO_PI 0.15915494f

__device__ __forceinline__ float nif_reduce(float x) {
    const float k = rintf(x * NIF_INV_TWO_PI);
    float r = fmaf(-k, NIF_TWO_PI_HI, x);
    r = fmaf(-k, NIF_TWO_PI_MID, r);
    return fmaf(-k, NIF_TWO_PI_LO, r);
}

// `NIF_EXACT_SINE` swaps in `sinf` / `cosf`, the CPU's own: for the host-compiled kernels of
// `tests/cuda_host.rs`, which then compute exactly what the CPU does, and for parity
// investigations on a device.
#ifdef NIF_EXACT_SINE
__device__ __forceinline__ float nif_sin(float x) {
    return sinf(x);
}

__device__ __forceinline__ float nif_cos(float x) {
    return cosf(x);
}
#else
__device__ __forceinline__ float nif_sin(float x) {
    return __sinf(nif_reduce(x));
}

__device__ __forceinline__ float nif_cos(float x) {
    return __cosf(nif_reduce(x));
}
#endif

// `Camera::ray_dir`: the unit direction through full-resolution pixel position (x, y).
__device__ __forceinline__ float3 ray_dir(const Params& P, float x, float y) {
    const float w = P.full_width;
    const float h = P.full_height;
    const float u = (2.0f * x / w - 1.0f) * P.tan_half_fov * (w / h);
    const float v = (1.0f - 2.0f * y / h) * P.tan_half_fov;
    return normalize3(vec3(P.forward) + u * vec3(P.right) + v * vec3(P.up));
}

// `march::sphere_interval`: (max(t0, 0), t1, 1) inside the unit sphere, (0, 0, 0) on a miss.
__device__ __forceinline__ float3 sphere_interval(float3 origin, float3 dir) {
    const float b = dot3(origin, dir);
    const float c = dot3(origin, origin) - 1.0f;
    const float disc = b * b - c;
    if (disc < 0.0f) {
        return vec3(0.0f, 0.0f, 0.0f);
    }
    const float sq = sqrtf(disc);
    const float t1 = -b + sq;
    if (t1 < 0.0f) {
        return vec3(0.0f, 0.0f, 0.0f);
    }
    return vec3(fmaxf(-b - sq, 0.0f), t1, 1.0f);
}
