// march.wgsl — one pass of the hybrid sphere-tracing / ray-marching loop, one invocation per
// pixel: `RayLoop::march` of `crates/nif-render/src/ray_loop.rs` for a single lane, and a
// line-for-line port of `RayState` in `crates/nif-render/src/march.rs`:
//
//   t = start; prev_inside = false
//   loop:
//     if t > t_exit or steps == max_steps: miss
//     s = sdf(o + t·d); steps += 1
//     if s > 0:  prev_inside = false; t += max(κ·s, ε)
//     else:      r = f(o + t·d) − iso; … hit on a sign change; t += δ or max(δ, |r|/L)
//
// Needs common.wgsl, shade.wgsl and the generated `scene_sdf` / `scene_value` (gpu/codegen.rs).

const MARCHING: u32 = 0u;
const HIT: u32 = 1u;
const MISS: u32 = 2u;

// `march::RayState`.
struct RayState {
    t: f32,
    t_exit: f32,
    status: u32,
    steps: u32,
    value_queries: u32,
    prev_inside: bool,
    prev_r: f32,
    prev_t: f32,
    slope: f32,
    t_hit: f32,
    handed: f32,
}

// `RayState::new`.
fn ray_new(t_start: f32, t_exit: f32) -> RayState {
    return RayState(t_start, t_exit, MARCHING, 0u, 0u, false, 0.0, t_start, 0.0, inf(), neg_inf());
}

// `RayState::missed`.
fn ray_missed() -> RayState {
    var ray = ray_new(inf(), neg_inf());
    ray.status = MISS;
    return ray;
}

// `MarchParams::inside_step`.
fn inside_step(r: f32) -> f32 {
    let delta = P.delta;
    let lipschitz = P.lipschitz;
    if P.adaptive == 0u {
        return delta;
    } else if lipschitz > 0.0 {
        return max(delta, abs(r) / lipschitz);
    } else if r != 0.0 {
        return inf();
    } else {
        return delta;
    }
}

// `RayState::begin_step`: whether the ray takes another step (the caller queries at `ray.t`).
fn begin_step(ray: ptr<function, RayState>) -> bool {
    if (*ray).status != MARCHING {
        return false;
    }
    if (*ray).t > (*ray).t_exit || (*ray).steps >= P.max_steps {
        (*ray).status = MISS;
        return false;
    }
    (*ray).steps += 1u;
    return true;
}

// `RayState::on_sdf`: whether the value is needed (inside the domain).
fn on_sdf(ray: ptr<function, RayState>, s: f32) -> bool {
    if s > 0.0 {
        (*ray).prev_inside = false;
        (*ray).t += max(P.kappa * s, P.epsilon);
        return false;
    } else {
        (*ray).value_queries += 1u;
        return true;
    }
}

// `RayState::on_value`.
fn on_value(ray: ptr<function, RayState>, v: f32) {
    let r = v - P.iso;
    if (*ray).prev_inside {
        let dt = (*ray).t - (*ray).prev_t;
        if dt > 0.0 {
            (*ray).slope = (r - (*ray).prev_r) / dt;
        }
        if ((*ray).prev_r <= 0.0) != (r <= 0.0) {
            (*ray).status = HIT;
            if P.refine != 0u {
                (*ray).t_hit = (*ray).prev_t + dt * ((*ray).prev_r / ((*ray).prev_r - r));
            } else {
                (*ray).t_hit = (*ray).t;
            }
            return;
        }
    }
    (*ray).prev_inside = true;
    (*ray).prev_r = r;
    (*ray).prev_t = (*ray).t;
    (*ray).t += inside_step(r);
}

// `RayState::reached`.
fn reached(ray: RayState) -> f32 {
    if ray.status == HIT {
        return ray.t;
    }
    return min(ray.t, ray.t_exit);
}

// One pass (or one band of rows of it): `cpu::march_pass` for one pixel, i.e. its `Lane::new`
// (the ray through the pixel of this `CascadePass`, starting at its sphere entry or the handed-down
// depth) marched by `RayLoop::step` until it ends, then `RayLoop::shade`.
//
// Shading is folded into the march loop: once a ray has hit, the loop goes on for the six
// central-difference samples. So `scene_value` and `scene_sdf` each have exactly one call site and
// the (inlined, possibly large) network code appears once in the kernel, not seven times; lanes
// that shade share the value evaluation with lanes still marching.
@compute @workgroup_size(8, 8, 1)
fn march(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = P.band_start + gid.y;
    if x >= P.pass_width || y >= P.pass_height || gid.y >= P.band_rows {
        return;
    }
    let i = y * P.pass_width + x;
    let scale = P.pass_scale;
    let eye = P.eye;
    let dir = ray_dir((f32(x) + 0.5) * scale, (f32(y) + 0.5) * scale);
    // `Lane::new`.
    var ray: RayState;
    let interval = sphere_interval(eye, dir);
    if interval.z == 0.0 {
        ray = ray_missed();
    } else {
        var handed = neg_inf();
        if P.has_start != 0u {
            handed = start[i];
        }
        ray = ray_new(max(interval.x, handed), interval.y);
        ray.handed = handed;
    }
    // `RayLoop::step` until the ray ends, then `RayLoop::shade` (for a hit, when shading).
    let shading = P.shade_hits != 0u;
    var samples: array<f32, 6>;
    var shade_k = 0u;
    loop {
        var q: vec3<f32>;
        let marching = begin_step(&ray);
        if marching {
            q = eye + ray.t * dir;
        } else if shading && ray.status == HIT && shade_k < SHADE_QUERIES {
            q = gradient_point(eye + ray.t_hit * dir, shade_k);
        } else {
            break;
        }
        var need_value = true;
        if marching {
            need_value = on_sdf(&ray, scene_sdf(q));
        }
        if need_value {
            let v = scene_value(q);
            if marching {
                on_value(&ray, v);
            } else {
                samples[shade_k] = v;
                shade_k += 1u;
            }
        }
    }
    var color = BACKGROUND;
    if shade_k == SHADE_QUERIES {
        color = shade(samples, dir);
    }
    let o = P.first_record + i;
    lod_state[o] = vec4<f32>(reached(ray), ray.slope, ray.handed, 0.0);
    var depth = inf();
    var hit = 0u;
    if ray.status == HIT {
        depth = ray.t_hit;
        hit = 1u;
    }
    records[o] = vec4<u32>(bitcast<u32>(depth), ray.steps, (ray.value_queries + shade_k) | (hit << 31u), color);
}
