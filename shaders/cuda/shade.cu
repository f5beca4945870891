// shade.cu — the CUDA C++ port of shaders/shade.wgsl: headlight shading of a hit from six
// central-difference value samples, `march::gradient_points` and `march::shade` (two-sided
// Lambert plus a small specular term, light at the eye; a vanishing gradient faces the camera).
// Colours are RGBA8 packed little-end first (r in the low byte), as `[u8; 4]` reads them.
//
// Needs common.cu; the march kernel takes the six samples in its loop (march.cu).

// `march::SHADE_QUERIES`.
#define SHADE_QUERIES 6u
// `march::BACKGROUND`, packed.
#define BACKGROUND 0xffffffffu

// One channel: `((b·(0.15 + 0.85·ndotv) + spec).clamp(0, 1) · 255 + 0.5) as u8`.
__device__ __forceinline__ unsigned channel(float b, float ndotv, float spec) {
    const float v = fminf(fmaxf(b * (0.15f + 0.85f * ndotv) + spec, 0.0f), 1.0f);
    return (unsigned)(v * 255.0f + 0.5f);
}

// `march::gradient_points(p, δ)[k]`: p ± δ·e_axis in the order +x, −x, +y, −y, +z, −z.
__device__ __forceinline__ float3 gradient_point(const Params& P, float3 p, unsigned k) {
    const float h = P.delta;
    const unsigned axis = k / 2u;
    const float3 e = vec3(axis == 0u ? h : 0.0f, axis == 1u ? h : 0.0f, axis == 2u ? h : 0.0f);
    if (k % 2u == 0u) {
        return p + e;
    }
    return p - e;
}

// `march::shade(samples, dir)`, the samples being `f` at the six gradient points.
__device__ __forceinline__ unsigned shade(const float s[6], float3 dir) {
    const float3 g = vec3(s[0] - s[1], s[2] - s[3], s[4] - s[5]);
    const float len = length3(g);
    float3 n = -dir;
    // `len > 0 && len.is_finite()`: a NaN fails both comparisons.
    if (len > 0.0f && len < inf()) {
        n = g / len;
    }
    const float ndotv = fabsf(dot3(n, -dir));
    // `powi(32)` by repeated squaring.
    const float n2 = ndotv * ndotv;
    const float n4 = n2 * n2;
    const float n8 = n4 * n4;
    const float n16 = n8 * n8;
    const float spec = n16 * n16 * 0.3f;
    // `march::SURFACE`.
    const unsigned r = channel(0.32f, ndotv, spec);
    const unsigned gg = channel(0.56f, ndotv, spec);
    const unsigned b = channel(0.88f, ndotv, spec);
    return r | (gg << 8u) | (b << 16u) | (255u << 24u);
}
