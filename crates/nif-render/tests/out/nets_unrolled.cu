// Generated for: value net (Fourier L = 2, width 5, 1 residual blocks, unrolled), domain net (2 hidden layers of width 4, unrolled).
template <unsigned N>
struct Arr {
    float v[N];
    __device__ __forceinline__ float& operator[](unsigned i) {
        return v[i];
    }
    __device__ __forceinline__ const float& operator[](unsigned i) const {
        return v[i];
    }
};

__constant__ float W[179];

__device__ __forceinline__ float w(unsigned i) {
    return W[i];
}

// `Normalisation::to_world`: c + p·r.
__device__ __forceinline__ float3 to_world(float3 p) {
    return vec3(w(0u), w(1u), w(2u)) + p * w(3u);
}

// `Normalisation::value`: 2 (v − vmin)/(vmax − vmin) − 1, or v − vmin for a constant field.
__device__ __forceinline__ float normalise_value(float v) {
    const auto range = w(5u);
    if (range > 0.0f) {
        return 2.0f * (v - w(4u)) / range - 1.0f;
    }
    return v - w(4u);
}

constexpr unsigned OMEGA0 = 6u;

// The value network fΘ, unrolled: L = 2, width 5, 1 blocks.
__device__ __forceinline__ Arr<12> value_net_inputs(float3 p) {
    const auto omega0 = w(OMEGA0);
    const auto a0_0 = 3.1415927f * p.x;
    const auto i0 = omega0 * nif_sin(a0_0);
    const auto i2 = omega0 * nif_cos(a0_0);
    const auto a0_1 = 6.2831855f * p.x;
    const auto i1 = omega0 * nif_sin(a0_1);
    const auto i3 = omega0 * nif_cos(a0_1);
    const auto a1_0 = 3.1415927f * p.y;
    const auto i4 = omega0 * nif_sin(a1_0);
    const auto i6 = omega0 * nif_cos(a1_0);
    const auto a1_1 = 6.2831855f * p.y;
    const auto i5 = omega0 * nif_sin(a1_1);
    const auto i7 = omega0 * nif_cos(a1_1);
    const auto a2_0 = 3.1415927f * p.z;
    const auto i8 = omega0 * nif_sin(a2_0);
    const auto i10 = omega0 * nif_cos(a2_0);
    const auto a2_1 = 6.2831855f * p.z;
    const auto i9 = omega0 * nif_sin(a2_1);
    const auto i11 = omega0 * nif_cos(a2_1);
    return Arr<12>{{i0, i1, i2, i3, i4, i5, i6, i7, i8, i9, i10, i11}};
}

__device__ __forceinline__ Arr<5> value_first_0(Arr<12> x) {
    const auto x0 = x[0];
    const auto x1 = x[1];
    const auto x2 = x[2];
    const auto x3 = x[3];
    const auto x4 = x[4];
    const auto x5 = x[5];
    const auto x6 = x[6];
    const auto x7 = x[7];
    const auto x8 = x[8];
    const auto x9 = x[9];
    const auto x10 = x[10];
    const auto x11 = x[11];
    return Arr<5>{{
        nif_sin(w(67u) + w(7u) * x0 + w(8u) * x1 + w(9u) * x2 + w(10u) * x3 + w(11u) * x4 + w(12u) * x5 + w(13u) * x6 + w(14u) * x7 + w(15u) * x8 + w(16u) * x9 + w(17u) * x10 + w(18u) * x11),
        nif_sin(w(68u) + w(19u) * x0 + w(20u) * x1 + w(21u) * x2 + w(22u) * x3 + w(23u) * x4 + w(24u) * x5 + w(25u) * x6 + w(26u) * x7 + w(27u) * x8 + w(28u) * x9 + w(29u) * x10 + w(30u) * x11),
        nif_sin(w(69u) + w(31u) * x0 + w(32u) * x1 + w(33u) * x2 + w(34u) * x3 + w(35u) * x4 + w(36u) * x5 + w(37u) * x6 + w(38u) * x7 + w(39u) * x8 + w(40u) * x9 + w(41u) * x10 + w(42u) * x11),
        nif_sin(w(70u) + w(43u) * x0 + w(44u) * x1 + w(45u) * x2 + w(46u) * x3 + w(47u) * x4 + w(48u) * x5 + w(49u) * x6 + w(50u) * x7 + w(51u) * x8 + w(52u) * x9 + w(53u) * x10 + w(54u) * x11),
        nif_sin(w(71u) + w(55u) * x0 + w(56u) * x1 + w(57u) * x2 + w(58u) * x3 + w(59u) * x4 + w(60u) * x5 + w(61u) * x6 + w(62u) * x7 + w(63u) * x8 + w(64u) * x9 + w(65u) * x10 + w(66u) * x11),
    }};
}

__device__ __forceinline__ Arr<5> value_block0_a_0(Arr<5> x) {
    const auto x0 = x[0];
    const auto x1 = x[1];
    const auto x2 = x[2];
    const auto x3 = x[3];
    const auto x4 = x[4];
    return Arr<5>{{
        nif_sin(w(97u) + w(72u) * x0 + w(73u) * x1 + w(74u) * x2 + w(75u) * x3 + w(76u) * x4),
        nif_sin(w(98u) + w(77u) * x0 + w(78u) * x1 + w(79u) * x2 + w(80u) * x3 + w(81u) * x4),
        nif_sin(w(99u) + w(82u) * x0 + w(83u) * x1 + w(84u) * x2 + w(85u) * x3 + w(86u) * x4),
        nif_sin(w(100u) + w(87u) * x0 + w(88u) * x1 + w(89u) * x2 + w(90u) * x3 + w(91u) * x4),
        nif_sin(w(101u) + w(92u) * x0 + w(93u) * x1 + w(94u) * x2 + w(95u) * x3 + w(96u) * x4),
    }};
}

__device__ __forceinline__ Arr<5> value_block0_b_0(Arr<5> x, Arr<5> h) {
    const auto x0 = x[0];
    const auto x1 = x[1];
    const auto x2 = x[2];
    const auto x3 = x[3];
    const auto x4 = x[4];
    return Arr<5>{{
        0.5f * (h[0] + nif_sin(w(127u) + w(102u) * x0 + w(103u) * x1 + w(104u) * x2 + w(105u) * x3 + w(106u) * x4)),
        0.5f * (h[1] + nif_sin(w(128u) + w(107u) * x0 + w(108u) * x1 + w(109u) * x2 + w(110u) * x3 + w(111u) * x4)),
        0.5f * (h[2] + nif_sin(w(129u) + w(112u) * x0 + w(113u) * x1 + w(114u) * x2 + w(115u) * x3 + w(116u) * x4)),
        0.5f * (h[3] + nif_sin(w(130u) + w(117u) * x0 + w(118u) * x1 + w(119u) * x2 + w(120u) * x3 + w(121u) * x4)),
        0.5f * (h[4] + nif_sin(w(131u) + w(122u) * x0 + w(123u) * x1 + w(124u) * x2 + w(125u) * x3 + w(126u) * x4)),
    }};
}

__device__ __forceinline__ Arr<1> value_out_0(Arr<5> x) {
    const auto x0 = x[0];
    const auto x1 = x[1];
    const auto x2 = x[2];
    const auto x3 = x[3];
    const auto x4 = x[4];
    return Arr<1>{{
        w(137u) + w(132u) * x0 + w(133u) * x1 + w(134u) * x2 + w(135u) * x3 + w(136u) * x4,
    }};
}

__device__ __forceinline__ float value_net(float3 p) {
    const auto x = value_net_inputs(p);
    const auto h0 = value_first_0(x);
    const auto t0 = value_block0_a_0(h0);
    const auto t0_h = h0;
    const auto h1 = value_block0_b_0(t0, t0_h);
    const auto y = value_out_0(h1);
    return y[0];
}

__device__ __forceinline__ float scene_value(float3 p) {
    return value_net(p);
}

// The domain network gΦ, unrolled: 2 ReLU layers of width 4.
__device__ __forceinline__ Arr<4> domain_layer0_0(Arr<3> x) {
    const auto x0 = x[0];
    const auto x1 = x[1];
    const auto x2 = x[2];
    return Arr<4>{{
        fmaxf(w(150u) + w(138u) * x0 + w(139u) * x1 + w(140u) * x2, 0.0f),
        fmaxf(w(151u) + w(141u) * x0 + w(142u) * x1 + w(143u) * x2, 0.0f),
        fmaxf(w(152u) + w(144u) * x0 + w(145u) * x1 + w(146u) * x2, 0.0f),
        fmaxf(w(153u) + w(147u) * x0 + w(148u) * x1 + w(149u) * x2, 0.0f),
    }};
}

__device__ __forceinline__ Arr<4> domain_layer1_0(Arr<4> x) {
    const auto x0 = x[0];
    const auto x1 = x[1];
    const auto x2 = x[2];
    const auto x3 = x[3];
    return Arr<4>{{
        fmaxf(w(170u) + w(154u) * x0 + w(155u) * x1 + w(156u) * x2 + w(157u) * x3, 0.0f),
        fmaxf(w(171u) + w(158u) * x0 + w(159u) * x1 + w(160u) * x2 + w(161u) * x3, 0.0f),
        fmaxf(w(172u) + w(162u) * x0 + w(163u) * x1 + w(164u) * x2 + w(165u) * x3, 0.0f),
        fmaxf(w(173u) + w(166u) * x0 + w(167u) * x1 + w(168u) * x2 + w(169u) * x3, 0.0f),
    }};
}

__device__ __forceinline__ Arr<1> domain_out_0(Arr<4> x) {
    const auto x0 = x[0];
    const auto x1 = x[1];
    const auto x2 = x[2];
    const auto x3 = x[3];
    return Arr<1>{{
        w(178u) + w(174u) * x0 + w(175u) * x1 + w(176u) * x2 + w(177u) * x3,
    }};
}

__device__ __forceinline__ float domain_net(float3 p) {
    const auto d = Arr<3>{{p.x, p.y, p.z}};
    const auto d0 = domain_layer0_0(d);
    const auto d1 = domain_layer1_0(d0);
    const auto y = domain_out_0(d1);
    return y[0];
}

__device__ __forceinline__ float scene_sdf(float3 p) {
    return domain_net(p);
}

// `LocalBound::of` without bricks: none.
__device__ __forceinline__ float brick_side() {
    return 0.0f;
}

__device__ __forceinline__ float brick_relative(float3 p) {
    return 0.0f;
}

