// lod.wgsl — the level-of-detail hand-down between two passes of the cascade (`docs/DESIGN.md`, Eq. 4),
// one dispatch over the finer pass: `LodCascade::hand_down` in `crates/nif-render/src/cascade.rs`.
// Every coarse ray's reached depth is pulled back (`LodCascade::retract_depth`), never below the
// depth it was handed (`LodCascade::handed_depth` with `MissHandDown::Contract`, the only policy
// the GPU runs), upscaled ×2 nearest and min-pooled with a 3×3 cross
// (`LodCascade::upscale_min_pool`).
//
// Needs common.wgsl. `P.pass_*` and `P.first_record` describe the coarse pass, `P.fine_*` the
// finer one.

// `LodCascade::retract_depth`.
fn retract_depth(d: f32, slope: f32) -> f32 {
    let g = abs(slope);
    // `!d.is_finite() || !(g > 1e-6)`: NaN fails every comparison, so it retracts to −∞ too.
    if !(abs(d) < inf()) || !(g > 1e-6) {
        return neg_inf();
    }
    let pixel_angle = P.pixel_angle;
    let delta = P.delta;
    let lipschitz = P.lipschitz;
    var back: f32;
    if P.retraction == 0u {
        back = lipschitz * d * pixel_angle / (2.0 * g);
    } else {
        back = d * pixel_angle * lipschitz * delta / (2.0 * g);
    }
    return d - delta - back;
}

// `LodCascade::handed_depth` for coarse pixel (cx, cy): `max(retract(reached, slope), handed)`,
// or under `Retraction::History` what the march left (`hand_down_base` in march.wgsl).
fn retracted(cx: u32, cy: u32) -> f32 {
    let s = lod_state[P.first_record + cy * P.pass_width + cx];
    if P.retraction == 2u {
        return s.z;
    }
    return max(retract_depth(s.x, s.y), s.z);
}

// The upscaled, retracted coarse depth at fine pixel (x, y), clamped at the edges.
fn upscaled(x: i32, y: i32) -> f32 {
    let fw = i32(P.fine_width);
    let fh = i32(P.fine_height);
    let cx = min(u32(clamp(x, 0, fw - 1)) / 2u, P.pass_width - 1u);
    let cy = min(u32(clamp(y, 0, fh - 1)) / 2u, P.pass_height - 1u);
    return retracted(cx, cy);
}

// `LodCascade::upscale_min_pool` over the fine pass: the start depth is the minimum over the
// cross around each fine pixel.
// Retracting on the fly (five times per fine pixel, a few flops each) saves a dispatch and a
// buffer per level; on lavapipe every dispatch costs a few milliseconds of thread wake-ups.
@compute @workgroup_size(8, 8, 1)
fn upscale_min_pool(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= P.fine_width || gid.y >= P.fine_height {
        return;
    }
    let x = i32(gid.x);
    let y = i32(gid.y);
    let m = min(min(min(min(upscaled(x, y), upscaled(x - 1, y)), upscaled(x + 1, y)), upscaled(x, y - 1)), upscaled(x, y + 1));
    start[gid.y * P.fine_width + gid.x] = m;
}
