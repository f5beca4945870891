// Generated for: value net (Fourier L = 2, width 5, 1 residual blocks, looped), domain net (2 hidden layers of width 4, looped).
@group(0) @binding(1) var<storage, read> W: array<f32, 179>;

fn w(i: u32) -> f32 {
    return W[i];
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

const OMEGA0: u32 = 6u;

// The value network fΘ, looped: L = 2, width 5, 1 blocks.
fn value_net(p: vec3<f32>) -> f32 {
    let omega0 = w(OMEGA0);
    let a0_0 = 3.1415927f * p.x;
    let i0 = omega0 * sin(a0_0);
    let i2 = omega0 * cos(a0_0);
    let a0_1 = 6.2831855f * p.x;
    let i1 = omega0 * sin(a0_1);
    let i3 = omega0 * cos(a0_1);
    let a1_0 = 3.1415927f * p.y;
    let i4 = omega0 * sin(a1_0);
    let i6 = omega0 * cos(a1_0);
    let a1_1 = 6.2831855f * p.y;
    let i5 = omega0 * sin(a1_1);
    let i7 = omega0 * cos(a1_1);
    let a2_0 = 3.1415927f * p.z;
    let i8 = omega0 * sin(a2_0);
    let i10 = omega0 * cos(a2_0);
    let a2_1 = 6.2831855f * p.z;
    let i9 = omega0 * sin(a2_1);
    let i11 = omega0 * cos(a2_1);
    var x: array<f32, 12>;
    x[0] = i0;
    x[1] = i1;
    x[2] = i2;
    x[3] = i3;
    x[4] = i4;
    x[5] = i5;
    x[6] = i6;
    x[7] = i7;
    x[8] = i8;
    x[9] = i9;
    x[10] = i10;
    x[11] = i11;
    var h: array<f32, 5>;
    var t: array<f32, 5>;
    for (var o = 0u; o < 5u; o++) {
        var acc = w(7u + 5u * 12u + o);
        for (var i = 0u; i < 12u; i++) {
            acc += w(7u + o * 12u + i) * x[i];
        }
        h[o] = sin(acc);
    }
    for (var k = 0u; k < 1u; k++) {
    let wa = 72u + k * 60u;
    let wb = wa + 30u;
    for (var o = 0u; o < 5u; o++) {
        var acc = w(wa + 5u * 5u + o);
        for (var i = 0u; i < 5u; i++) {
            acc += w(wa + o * 5u + i) * h[i];
        }
        t[o] = sin(acc);
    }
    for (var o = 0u; o < 5u; o++) {
        var acc = w(wb + 5u * 5u + o);
        for (var i = 0u; i < 5u; i++) {
            acc += w(wb + o * 5u + i) * t[i];
        }
        h[o] = 0.5 * (h[o] + sin(acc));
    }
    }
    var y = w(137u);
    for (var i = 0u; i < 5u; i++) {
        y += w(132u + i) * h[i];
    }
    return y;
}

fn scene_value(p: vec3<f32>) -> f32 {
    return value_net(p);
}

// The domain network gΦ, looped: 2 ReLU layers of width 4.
fn domain_net(p: vec3<f32>) -> f32 {
    var x = array<f32, 3>(p.x, p.y, p.z);
    var a: array<f32, 4>;
    var b: array<f32, 4>;
    for (var o = 0u; o < 4u; o++) {
        var acc = w(138u + 4u * 3u + o);
        for (var i = 0u; i < 3u; i++) {
            acc += w(138u + o * 3u + i) * x[i];
        }
        a[o] = max(acc, 0.0);
    }
    for (var l = 0u; l < 1u; l++) {
    let wl = 154u + l * 20u;
    for (var o = 0u; o < 4u; o++) {
        var acc = w(wl + 4u * 4u + o);
        for (var i = 0u; i < 4u; i++) {
            acc += w(wl + o * 4u + i) * a[i];
        }
        b[o] = max(acc, 0.0);
    }
    a = b;
    }
    var y = w(178u);
    for (var i = 0u; i < 4u; i++) {
        y += w(174u + i) * a[i];
    }
    return y;
}

fn scene_sdf(p: vec3<f32>) -> f32 {
    return domain_net(p);
}

// `LocalBound::of` without bricks: none.
fn brick_side() -> f32 {
    return 0.0;
}

fn brick_relative(p: vec3<f32>) -> f32 {
    return 0.0;
}

