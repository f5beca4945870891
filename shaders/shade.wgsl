// shade.wgsl — headlight shading of a hit from six central-difference value samples: a port of
// `march::gradient_points` and `march::shade` (two-sided Lambert plus a small specular term,
// light at the eye; a vanishing gradient faces the camera). Colours are RGBA8 packed little-end
// first (r in the low byte), as `[u8; 4]` reads them.
//
// Needs common.wgsl; the march kernel takes the six samples in its loop and keeps their three
// differences (march.wgsl).

// `march::SHADE_QUERIES`.
const SHADE_QUERIES: u32 = 6u;
// `march::BACKGROUND`, packed.
const BACKGROUND: u32 = 0xffffffffu;
// `march::SURFACE`.
const SURFACE: vec3<f32> = vec3<f32>(0.32f, 0.56f, 0.88f);

// One channel: `((b·(0.15 + 0.85·ndotv) + spec).clamp(0, 1) · 255 + 0.5) as u8`.
fn channel(b: f32, ndotv: f32, spec: f32) -> u32 {
    let v = clamp(b * (0.15 + 0.85 * ndotv) + spec, 0.0, 1.0);
    return u32(v * 255.0 + 0.5);
}

// `march::gradient_points(p, δ)[k]`: p ± δ·e_axis in the order +x, −x, +y, −y, +z, −z.
fn gradient_point(p: vec3<f32>, k: u32) -> vec3<f32> {
    let h = P.delta;
    let axis = k / 2u;
    let e = vec3<f32>(select(0.0, h, axis == 0u), select(0.0, h, axis == 1u), select(0.0, h, axis == 2u));
    if k % 2u == 0u {
        return p + e;
    }
    return p - e;
}

// `march::shade(samples, dir)`, given the differences of the samples `f` at the six gradient
// points: `g = (s0 − s1, s2 − s3, s4 − s5)`.
fn shade(g: vec3<f32>, dir: vec3<f32>) -> u32 {
    let len = length3(g);
    var n = -dir;
    // `len > 0 && len.is_finite()`: a NaN fails both comparisons.
    if len > 0.0 && len < inf() {
        n = g / len;
    }
    let ndotv = abs(dot3(n, -dir));
    // `powi(32)` by repeated squaring.
    let n2 = ndotv * ndotv;
    let n4 = n2 * n2;
    let n8 = n4 * n4;
    let n16 = n8 * n8;
    let spec = n16 * n16 * 0.3;
    let r = channel(SURFACE.x, ndotv, spec);
    let gg = channel(SURFACE.y, ndotv, spec);
    let b = channel(SURFACE.z, ndotv, spec);
    return r | (gg << 8u) | (b << 16u) | (255u << 24u);
}
