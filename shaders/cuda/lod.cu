// lod.cu — the CUDA C++ port of shaders/lod.wgsl: the level-of-detail hand-down between two
// passes of the cascade (`docs/DESIGN.md`, Eq. 4), one launch over the finer pass:
// `LodCascade::hand_down` in `crates/nif-render/src/cascade.rs`. Every coarse ray's reached
// depth is pulled back (`LodCascade::retract_depth`), never below the depth it was handed
// (`LodCascade::handed_depth` with `MissHandDown::Contract`, the only policy the GPU runs),
// upscaled ×2 nearest and min-pooled with a 3×3 cross (`LodCascade::upscale_min_pool`).
//
// Needs common.cu. `P.pass_*` and `P.first_record` describe the coarse pass, `P.fine_*` the
// finer one.

// `LodCascade::retract_depth`.
__device__ __forceinline__ float retract_depth(const Params& P, float d, float slope) {
    const float g = fabsf(slope);
    // `!d.is_finite() || !(g > 1e-6)`: NaN fails every comparison, so it retracts to −∞ too.
    if (!(fabsf(d) < inf()) || !(g > 1e-6f)) {
        return neg_inf();
    }
    const float pixel_angle = P.pixel_angle;
    const float delta = P.delta;
    const float lipschitz = P.lipschitz;
    float back;
    if (P.retraction == 0u) {
        back = lipschitz * d * pixel_angle / (2.0f * g);
    } else {
        back = d * pixel_angle * lipschitz * delta / (2.0f * g);
    }
    return d - delta - back;
}

// `LodCascade::handed_depth` for coarse pixel (cx, cy): `max(retract(reached, slope), handed)`.
__device__ __forceinline__ float retracted(const Params& P, const float4* lod_state, unsigned cx,
                                           unsigned cy) {
    const float4 s = lod_state[P.first_record + cy * P.pass_width + cx];
    // Under `Retraction::History`, what the march left (`hand_down_base` in march.cu).
    if (P.retraction == 2u) {
        return s.z;
    }
    return fmaxf(retract_depth(P, s.x, s.y), s.z);
}

// The upscaled, retracted coarse depth at fine pixel (x, y), clamped at the edges.
__device__ __forceinline__ float upscaled(const Params& P, const float4* lod_state, int x, int y) {
    const int fw = (int)P.fine_width;
    const int fh = (int)P.fine_height;
    const unsigned cx = min((unsigned)min(max(x, 0), fw - 1) / 2u, P.pass_width - 1u);
    const unsigned cy = min((unsigned)min(max(y, 0), fh - 1) / 2u, P.pass_height - 1u);
    return retracted(P, lod_state, cx, cy);
}

// `LodCascade::upscale_min_pool` over the fine pass: the start depth is the minimum over the
// cross around each fine pixel. Retracting on the fly (five times per fine pixel, a few flops
// each) saves a launch and a buffer per level, as in the WGSL.
extern "C" __global__ void __launch_bounds__(MARCH_BLOCK_X * MARCH_BLOCK_Y)
upscale_min_pool(const __grid_constant__ Params P, const float4* __restrict__ lod_state,
                 float* __restrict__ start) {
    const unsigned gx = blockIdx.x * blockDim.x + threadIdx.x;
    const unsigned gy = blockIdx.y * blockDim.y + threadIdx.y;
    if (gx >= P.fine_width || gy >= P.fine_height) {
        return;
    }
    const int x = (int)gx;
    const int y = (int)gy;
    const float m = fminf(fminf(fminf(fminf(upscaled(P, lod_state, x, y),
                                            upscaled(P, lod_state, x - 1, y)),
                                      upscaled(P, lod_state, x + 1, y)),
                                upscaled(P, lod_state, x, y - 1)),
                          upscaled(P, lod_state, x, y + 1));
    start[gy * P.fine_width + gx] = m;
}
