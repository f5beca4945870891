// Generated for: value gaussian, domain union(difference(sphere, sphere), torus).
@group(0) @binding(1) var<uniform> W: array<vec4<f32>, 6>;

fn w(i: u32) -> f32 {
    return W[i >> 2u][i & 3u];
}

// `Normalisation::to_world`: c + p·r.
fn to_world(p: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(w(0u), w(1u), w(2u)) + p * w(3u);
}

// `Normalisation::value`: 2 (v − vmin)/(vmax − vmin) − 1, or v − vmin for a constant field.
fn normalise_value(v: f32) -> f32 {
    let range = w(5u);
    if range > 0.0 {
        return 2.0 * (v - w(4u)) / range - 1.0;
    }
    return v - w(4u);
}

// `Scene::value_at` of an analytic field.
fn scene_value(p: vec3<f32>) -> f32 {
    let x = to_world(p);
    let d = x - vec3<f32>(w(6u), w(7u), w(8u));
    let d2 = dot3(d, d);
    let v = w(10u) * exp(-d2 / (2.0 * w(9u) * w(9u)));
    return normalise_value(v);
}

// `Scene::sdf_at` of an analytic SDF.
fn scene_sdf(p: vec3<f32>) -> f32 {
    let x = to_world(p);
    let s2 = length3(x - vec3<f32>(w(11u), w(12u), w(13u))) - w(14u);
    let s3 = length3(x - vec3<f32>(w(15u), w(16u), w(17u))) - w(18u);
    let s1 = max(s2, -s3);
    let d4 = x - vec3<f32>(w(19u), w(20u), w(21u));
    let ring4 = sqrt(d4.x * d4.x + d4.z * d4.z) - w(22u);
    let s4 = sqrt(ring4 * ring4 + d4.y * d4.y) - w(23u);
    let s0 = min(s1, s4);
    return s0 / w(3u);
}

// `LocalBound::of` without bricks: none.
fn brick_side() -> f32 {
    return 0.0;
}

fn brick_relative(p: vec3<f32>) -> f32 {
    return 0.0;
}

