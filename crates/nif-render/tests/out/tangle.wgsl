// Generated for: value tangle, domain box.
@group(0) @binding(1) var<uniform> W: array<vec4<f32>, 3>;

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
    let q = x * x;
    let v = dot3(q, q) - q.x - q.y - q.z;
    return normalise_value(v);
}

// `Scene::sdf_at` of an analytic SDF.
fn scene_sdf(p: vec3<f32>) -> f32 {
    let x = to_world(p);
    let q0 = abs(x - vec3<f32>(w(6u), w(7u), w(8u))) - vec3<f32>(w(9u), w(10u), w(11u));
    let s0 = length3(max(q0, vec3<f32>(0.0))) + min(max_element3(q0), 0.0);
    return s0 / w(3u);
}

// `LocalBound::of` without bricks: none.
fn brick_side() -> f32 {
    return 0.0;
}

fn brick_relative(p: vec3<f32>) -> f32 {
    return 0.0;
}

