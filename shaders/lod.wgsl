// lod.wgsl — the level-of-detail hand-down between two passes of the cascade (DESIGN.md, Eq. 4),
// one dispatch over the finer pass: every coarse ray's reached depth is pulled back
// (`march::retract_depth`, then the max with the depth it was handed, as `cpu::hand_down` does),
// upscaled ×2 nearest and min-pooled with a 3×3 cross (`march::upscale_min_pool`).
//
// Needs common.wgsl. `P.pass_info` describes the coarse pass, `P.fine` the finer one.

// `march::retract_depth`.
fn retract_depth(d: f32, slope: f32) -> f32 {
    let g = abs(slope);
    // `!d.is_finite() || !(g > 1e-6)`: NaN fails every comparison, so it retracts to −∞ too.
    if !(abs(d) < inf()) || !(g > 1e-6) {
        return neg_inf();
    }
    let pixel_angle = P.lod.y;
    let delta = P.march.x;
    let lipschitz = P.march.y;
    var back: f32;
    if P.flags.w == 0u {
        back = lipschitz * d * pixel_angle / (2.0 * g);
    } else {
        back = d * pixel_angle * lipschitz * delta / (2.0 * g);
    }
    return d - delta - back;
}

// `cpu::hand_down` for coarse pixel (cx, cy): `max(retract(reached, slope), handed)`.
fn retracted(cx: u32, cy: u32) -> f32 {
    let s = lod_state[P.pass_info.z + cy * P.pass_info.x + cx];
    return max(retract_depth(s.x, s.y), s.z);
}

// The upscaled, retracted coarse depth at fine pixel (x, y), clamped at the edges.
fn upscaled(x: i32, y: i32) -> f32 {
    let fw = i32(P.fine.x);
    let fh = i32(P.fine.y);
    let cx = min(u32(clamp(x, 0, fw - 1)) / 2u, P.pass_info.x - 1u);
    let cy = min(u32(clamp(y, 0, fh - 1)) / 2u, P.pass_info.y - 1u);
    return retracted(cx, cy);
}

// Over the fine pass: the start depth is the minimum over the cross around each fine pixel.
// Retracting on the fly (five times per fine pixel, a few flops each) saves a dispatch and a
// buffer per level; on lavapipe every dispatch costs a few milliseconds of thread wake-ups.
@compute @workgroup_size(8, 8, 1)
fn upscale_min_pool(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= P.fine.x || gid.y >= P.fine.y {
        return;
    }
    let x = i32(gid.x);
    let y = i32(gid.y);
    let m = min(min(min(min(upscaled(x, y), upscaled(x - 1, y)), upscaled(x + 1, y)), upscaled(x, y - 1)), upscaled(x, y + 1));
    start[gid.y * P.fine.x + gid.x] = m;
}
