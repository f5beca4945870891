// Generated for: value net (Fourier L = 2, width 5, 1 residual blocks, unrolled), domain net (2 hidden layers of width 4, unrolled), its weights baked in.
@group(0) @binding(1) var<uniform> W: array<vec4<f32>, 45>;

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

const OMEGA0: u32 = 6u;

// The value network fΘ, unrolled: L = 2, width 5, 1 blocks.
fn value_net_inputs(p: vec3<f32>) -> array<f32, 12> {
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
    return array<f32, 12>(i0, i1, i2, i3, i4, i5, i6, i7, i8, i9, i10, i11);
}

fn value_first_0(x: array<f32, 12>) -> array<f32, 5> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    let x4 = x[4];
    let x5 = x[5];
    let x6 = x[6];
    let x7 = x[7];
    let x8 = x[8];
    let x9 = x[9];
    let x10 = x[10];
    let x11 = x[11];
    return array<f32, 5>(
        sin(0.0f + 0.013247289f * x0 + (-0.06376587f) * x1 + (-0.015551902f) * x2 + (-0.019259714f) * x3 + 0.010291778f * x4 + (-0.028085154f) * x5 + (-0.04475256f) * x6 + (-0.015673615f) * x7 + (-0.04522596f) * x8 + 0.067678414f * x9 + (-0.0025733113f) * x10 + (-0.046981674f) * x11),
        sin(0.0f + 0.059269793f * x0 + (-0.057305556f) * x1 + 0.03513374f * x2 + 0.06767092f * x3 + 0.067383416f * x4 + 0.048060812f * x5 + (-0.08320632f) * x6 + (-0.0071865097f) * x7 + (-0.0056079403f) * x8 + 0.0490484f * x9 + (-0.04974836f) * x10 + 0.009921111f * x11),
        sin(0.0f + 0.06602583f * x0 + 0.0367226f * x1 + (-0.05164073f) * x2 + (-0.04142102f) * x3 + 0.049972303f * x4 + 0.06344242f * x5 + 0.04902009f * x6 + (-0.030721009f) * x7 + 0.00441996f * x8 + 0.040910006f * x9 + (-0.039378725f) * x10 + 0.0030033365f * x11),
        sin(0.0f + (-0.011493266f) * x0 + (-0.076078616f) * x1 + (-0.07947038f) * x2 + (-0.06795083f) * x3 + (-0.04342127f) * x4 + 0.020507753f * x5 + 0.0781684f * x6 + (-0.049439512f) * x7 + (-0.025559645f) * x8 + (-0.026281755f) * x9 + 0.010770142f * x10 + (-0.015899576f) * x11),
        sin(0.0f + (-0.040810645f) * x0 + 0.04293462f * x1 + (-0.04090039f) * x2 + (-0.051994007f) * x3 + 0.021415532f * x4 + (-0.0543137f) * x5 + 0.073080964f * x6 + 0.07573261f * x7 + 0.05611647f * x8 + 0.017481089f * x9 + 0.06672443f * x10 + (-0.057511967f) * x11),
    );
}

fn value_block0_a_0(x: array<f32, 5>) -> array<f32, 5> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    let x4 = x[4];
    return array<f32, 5>(
        sin(0.0f + (-0.7270857f) * x0 + (-0.29776895f) * x1 + 0.5805459f * x2 + (-0.5732106f) * x3 + 0.97732806f * x4),
        sin(0.0f + 1.0532517f * x0 + (-0.06531477f) * x1 + 0.093673825f * x2 + 0.8163024f * x3 + 0.9701104f * x4),
        sin(0.0f + 0.4730922f * x0 + (-0.6193638f) * x1 + 0.27549338f * x2 + (-0.18516433f) * x3 + 0.6318393f * x4),
        sin(0.0f + (-0.8557818f) * x0 + 0.914073f * x1 + 0.73051107f * x2 + 0.35733998f * x3 + 0.49198687f * x4),
        sin(0.0f + (-0.67705333f) * x0 + 0.7884687f * x1 + 1.001395f * x2 + 0.2292161f * x3 + 0.074532986f * x4),
    );
}

fn value_block0_b_0(x: array<f32, 5>, h: array<f32, 5>) -> array<f32, 5> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    let x4 = x[4];
    return array<f32, 5>(
        0.5 * (h[0] + sin(0.0f + (-0.35308492f) * x0 + 0.24053442f * x1 + (-0.77555734f) * x2 + 0.91265225f * x3 + 0.5345367f * x4)),
        0.5 * (h[1] + sin(0.0f + 0.3862139f * x0 + (-0.026754737f) * x1 + 1.0469918f * x2 + (-0.36164153f) * x3 + 0.47460735f * x4)),
        0.5 * (h[2] + sin(0.0f + (-0.6998943f) * x0 + 0.15689898f * x1 + (-0.7914242f) * x2 + (-1.0325007f) * x3 + (-0.76144373f) * x4)),
        0.5 * (h[3] + sin(0.0f + 0.64742255f * x0 + (-0.50606084f) * x1 + (-0.7107064f) * x2 + (-0.21301365f) * x3 + 1.0067291f * x4)),
        0.5 * (h[4] + sin(0.0f + 1.0434341f * x0 + 0.5593929f * x1 + (-0.21934062f) * x2 + (-0.8940632f) * x3 + 0.48525667f * x4)),
    );
}

fn value_out_0(x: array<f32, 5>) -> array<f32, 1> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    let x4 = x[4];
    return array<f32, 1>(
        0.0f + 0.17818618f * x0 + (-0.3183651f) * x1 + 0.98173714f * x2 + (-0.42995095f) * x3 + 0.07097602f * x4,
    );
}

fn value_net(p: vec3<f32>) -> f32 {
    let x = value_net_inputs(p);
    let h0 = value_first_0(x);
    let t0 = value_block0_a_0(h0);
    let t0_h = h0;
    let h1 = value_block0_b_0(t0, t0_h);
    let y = value_out_0(h1);
    return y[0];
}

fn scene_value(p: vec3<f32>) -> f32 {
    return value_net(p);
}

// The domain network gΦ, unrolled: 2 ReLU layers of width 4.
fn domain_layer0_0(x: array<f32, 3>) -> array<f32, 4> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    return array<f32, 4>(
        max(0.0f + 0.38262022f * x0 + (-0.81187f) * x1 + 0.63655293f * x2, 0.0),
        max(0.0f + (-0.85425085f) * x0 + (-0.63895804f) * x1 + (-0.8066438f) * x2, 0.0),
        max(0.0f + 0.22757447f * x0 + 1.0881771f * x1 + 0.4932834f * x2, 0.0),
        max(0.0f + 0.87395155f * x0 + 0.9953922f * x1 + (-0.24968398f) * x2, 0.0),
    );
}

fn domain_layer1_0(x: array<f32, 4>) -> array<f32, 4> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    return array<f32, 4>(
        max(0.0f + 0.8870419f * x0 + 1.0954968f * x1 + 0.42400467f * x2 + (-0.85711855f) * x3, 0.0),
        max(0.0f + (-1.0284939f) * x0 + (-0.7140528f) * x1 + (-0.7844182f) * x2 + 0.8602854f * x3, 0.0),
        max(0.0f + 0.6580235f * x0 + (-0.16624546f) * x1 + 0.38274968f * x2 + (-0.9336704f) * x3, 0.0),
        max(0.0f + (-0.32529253f) * x0 + 1.2242666f * x1 + (-0.08884895f) * x2 + 0.027928472f * x3, 0.0),
    );
}

fn domain_out_0(x: array<f32, 4>) -> array<f32, 1> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    return array<f32, 1>(
        0.0f + (-0.68762565f) * x0 + (-0.24143362f) * x1 + 0.6688632f * x2 + 0.20255172f * x3,
    );
}

fn domain_net(p: vec3<f32>) -> f32 {
    let d = array<f32, 3>(p.x, p.y, p.z);
    let d0 = domain_layer0_0(d);
    let d1 = domain_layer1_0(d0);
    let y = domain_out_0(d1);
    return y[0];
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

