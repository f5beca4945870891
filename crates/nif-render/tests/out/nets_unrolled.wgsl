// Generated for: value net (Fourier L = 2, width 5, 1 residual blocks, unrolled), domain net (2 hidden layers of width 4, unrolled).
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
        sin(w(67u) + w(7u) * x0 + w(8u) * x1 + w(9u) * x2 + w(10u) * x3 + w(11u) * x4 + w(12u) * x5 + w(13u) * x6 + w(14u) * x7 + w(15u) * x8 + w(16u) * x9 + w(17u) * x10 + w(18u) * x11),
        sin(w(68u) + w(19u) * x0 + w(20u) * x1 + w(21u) * x2 + w(22u) * x3 + w(23u) * x4 + w(24u) * x5 + w(25u) * x6 + w(26u) * x7 + w(27u) * x8 + w(28u) * x9 + w(29u) * x10 + w(30u) * x11),
        sin(w(69u) + w(31u) * x0 + w(32u) * x1 + w(33u) * x2 + w(34u) * x3 + w(35u) * x4 + w(36u) * x5 + w(37u) * x6 + w(38u) * x7 + w(39u) * x8 + w(40u) * x9 + w(41u) * x10 + w(42u) * x11),
        sin(w(70u) + w(43u) * x0 + w(44u) * x1 + w(45u) * x2 + w(46u) * x3 + w(47u) * x4 + w(48u) * x5 + w(49u) * x6 + w(50u) * x7 + w(51u) * x8 + w(52u) * x9 + w(53u) * x10 + w(54u) * x11),
        sin(w(71u) + w(55u) * x0 + w(56u) * x1 + w(57u) * x2 + w(58u) * x3 + w(59u) * x4 + w(60u) * x5 + w(61u) * x6 + w(62u) * x7 + w(63u) * x8 + w(64u) * x9 + w(65u) * x10 + w(66u) * x11),
    );
}

fn value_block0_a_0(x: array<f32, 5>) -> array<f32, 5> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    let x4 = x[4];
    return array<f32, 5>(
        sin(w(97u) + w(72u) * x0 + w(73u) * x1 + w(74u) * x2 + w(75u) * x3 + w(76u) * x4),
        sin(w(98u) + w(77u) * x0 + w(78u) * x1 + w(79u) * x2 + w(80u) * x3 + w(81u) * x4),
        sin(w(99u) + w(82u) * x0 + w(83u) * x1 + w(84u) * x2 + w(85u) * x3 + w(86u) * x4),
        sin(w(100u) + w(87u) * x0 + w(88u) * x1 + w(89u) * x2 + w(90u) * x3 + w(91u) * x4),
        sin(w(101u) + w(92u) * x0 + w(93u) * x1 + w(94u) * x2 + w(95u) * x3 + w(96u) * x4),
    );
}

fn value_block0_b_0(x: array<f32, 5>, h: array<f32, 5>) -> array<f32, 5> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    let x4 = x[4];
    return array<f32, 5>(
        0.5 * (h[0] + sin(w(127u) + w(102u) * x0 + w(103u) * x1 + w(104u) * x2 + w(105u) * x3 + w(106u) * x4)),
        0.5 * (h[1] + sin(w(128u) + w(107u) * x0 + w(108u) * x1 + w(109u) * x2 + w(110u) * x3 + w(111u) * x4)),
        0.5 * (h[2] + sin(w(129u) + w(112u) * x0 + w(113u) * x1 + w(114u) * x2 + w(115u) * x3 + w(116u) * x4)),
        0.5 * (h[3] + sin(w(130u) + w(117u) * x0 + w(118u) * x1 + w(119u) * x2 + w(120u) * x3 + w(121u) * x4)),
        0.5 * (h[4] + sin(w(131u) + w(122u) * x0 + w(123u) * x1 + w(124u) * x2 + w(125u) * x3 + w(126u) * x4)),
    );
}

fn value_out_0(x: array<f32, 5>) -> array<f32, 1> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    let x4 = x[4];
    return array<f32, 1>(
        w(137u) + w(132u) * x0 + w(133u) * x1 + w(134u) * x2 + w(135u) * x3 + w(136u) * x4,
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
        max(w(150u) + w(138u) * x0 + w(139u) * x1 + w(140u) * x2, 0.0),
        max(w(151u) + w(141u) * x0 + w(142u) * x1 + w(143u) * x2, 0.0),
        max(w(152u) + w(144u) * x0 + w(145u) * x1 + w(146u) * x2, 0.0),
        max(w(153u) + w(147u) * x0 + w(148u) * x1 + w(149u) * x2, 0.0),
    );
}

fn domain_layer1_0(x: array<f32, 4>) -> array<f32, 4> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    return array<f32, 4>(
        max(w(170u) + w(154u) * x0 + w(155u) * x1 + w(156u) * x2 + w(157u) * x3, 0.0),
        max(w(171u) + w(158u) * x0 + w(159u) * x1 + w(160u) * x2 + w(161u) * x3, 0.0),
        max(w(172u) + w(162u) * x0 + w(163u) * x1 + w(164u) * x2 + w(165u) * x3, 0.0),
        max(w(173u) + w(166u) * x0 + w(167u) * x1 + w(168u) * x2 + w(169u) * x3, 0.0),
    );
}

fn domain_out_0(x: array<f32, 4>) -> array<f32, 1> {
    let x0 = x[0];
    let x1 = x[1];
    let x2 = x[2];
    let x3 = x[3];
    return array<f32, 1>(
        w(178u) + w(174u) * x0 + w(175u) * x1 + w(176u) * x2 + w(177u) * x3,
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

