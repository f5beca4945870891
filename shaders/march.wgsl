// march.wgsl — one pass of the hybrid sphere-tracing / ray-marching loop (or one band of rows of
// it): `RayLoop::march` of `crates/nif-render/src/ray_loop.rs` over a pool of rays, each a
// line-for-line port of `RayState` in `crates/nif-render/src/march.rs`:
//
//   t = start; prev_inside = false
//   loop:
//     if t > t_exit or steps == max_steps: miss
//     s = sdf(o + t·d); steps += 1
//     if s > 0:  prev_inside = false; t += max(κ·s, ε)
//     else:      r = f(o + t·d) − iso; … hit on a sign change; t += δ or max(δ, |r|/L)
//
// Needs common.wgsl, shade.wgsl and the generated `scene_sdf` / `scene_value` (gpu/codegen).
//
// Persistent lanes. An invocation is not one pixel: it takes the next pixel of its band from
// the dispatch's counter (`pool[P.pool_slot]`), marches and shades it, writes its record, and
// takes another, until the band is exhausted. So every SIMD lane has a ray until the very end
// of the pass, instead of idling (and still paying for the network) from when its one ray ended
// until the slowest ray of its vector did. Which lane marches which pixel changes no pixel: a
// ray's result is its own (as `RayLoop`'s is independent of the rays beside it).
//
// An invocation takes a new pixel only while the ray can finish within its budget of loop
// iterations (`P.ray_budget`, `P.ray_iterations`): lavapipe ends every loop of a SIMD vector
// after 65 535 iterations of all its loops together (`LP_MAX_TGSI_LOOP_ITERATIONS`), which would
// silently drop the rays in flight. The host dispatches enough invocations that the band is
// covered all the same (`plan::WgpuRenderer::march_groups`).
//
// Shading is folded into the march loop: once a ray has hit, the loop goes on for the six
// central-difference samples. So `scene_value` and `scene_sdf` each have exactly one call site and
// the (inlined, possibly large) network code appears once in the kernel, not seven times; lanes
// that shade share the value evaluation with lanes still marching.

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

// `MarchParams::inside_step` at sample point `p`, with the local bound the generated
// `brick_relative` / `brick_side` give (`LocalBound::of`; a brick side of 0: none).
fn inside_step(r: f32, p: vec3<f32>) -> f32 {
    let delta = P.delta;
    let lipschitz = P.lipschitz;
    if P.adaptive == 0u {
        return delta;
    }
    var global: f32;
    if lipschitz > 0.0 {
        global = max(delta, abs(r) / lipschitz);
    } else if r != 0.0 {
        global = inf();
    } else {
        global = delta;
    }
    let side = brick_side();
    if side > 0.0 {
        let l = brick_relative(p) * lipschitz;
        var step = side;
        if l > 0.0 {
            step = min(abs(r) / l, side);
        }
        return max(global, step);
    }
    return global;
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

// `RayState::on_value` for the value `v` sampled at `p`.
fn on_value(ray: ptr<function, RayState>, v: f32, p: vec3<f32>) {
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
    (*ray).t += inside_step(r, p);
}

// `RayState::reached`.
fn reached(ray: RayState) -> f32 {
    if ray.status == HIT {
        return ray.t;
    }
    return min(ray.t, ray.t_exit);
}

// The unit direction of this pass's pixel `i` (`Lane::new`'s ray through its centre).
fn pixel_dir(i: u32) -> vec3<f32> {
    let x = i % P.pass_width;
    let y = i / P.pass_width;
    return ray_dir((f32(x) + 0.5) * P.pass_scale, (f32(y) + 0.5) * P.pass_scale);
}

// `Lane::new` for pixel `i`: the ray starts at its sphere entry or the depth handed down to it,
// whichever is further; a ray that misses the sphere ends before it starts.
fn ray_start(i: u32, dir: vec3<f32>) -> RayState {
    let interval = sphere_interval(P.eye, dir);
    if interval.z == 0.0 {
        return ray_missed();
    }
    var handed = neg_inf();
    if P.has_start != 0u {
        handed = start[i];
    }
    var ray = ray_new(max(interval.x, handed), interval.y);
    ray.handed = handed;
    return ray;
}

// Pixel `i`'s record and cascade state: what `cpu::march_pass` keeps of its lane.
fn ray_record(i: u32, ray: RayState, shade_queries: u32, color: u32) {
    let o = P.first_record + i;
    lod_state[o] = vec4<f32>(reached(ray), ray.slope, ray.handed, 0.0);
    var depth = inf();
    var hit = 0u;
    if ray.status == HIT {
        depth = ray.t_hit;
        hit = 1u;
    }
    records[o] = vec4<u32>(bitcast<u32>(depth), ray.steps, (ray.value_queries + shade_queries) | (hit << 31u), color);
}

// The next pixel of this dispatch's band from its pool, or `P.band_rows · P.pass_width` (or
// more) when the band is exhausted.
fn pool_take() -> u32 {
    return atomicAdd(&pool[P.pool_slot], 1u);
}

// One pass (or one band of rows of it): `cpu::march_pass` over the band's pixels, each `Lane::new`
// marched by `RayLoop::step` until it ends, then `RayLoop::shade` (for a hit, when shading), the
// lanes refilled from the pool as their rays end. 64 invocations a workgroup:
// `layout::MARCH_GROUP` on the host.
@compute @workgroup_size(64, 1, 1)
fn march() {
    let first = P.band_start * P.pass_width;
    let count = P.band_rows * P.pass_width;
    let shading = P.shade_hits != 0u;
    let eye = P.eye;
    // The lane's ray: `i` its pixel, `have_ray` whether it holds one yet.
    var i = 0u;
    var dir = vec3<f32>(0.0);
    var ray = ray_missed();
    var have_ray = false;
    // The gradient of the six shading samples, built as they come: `g[axis] = f(+) − f(−)`, the
    // differences `march::shade` takes, in its order.
    var gradient = vec3<f32>(0.0);
    var plus = 0.0;
    var shade_k = 0u;
    // Iterations of this loop so far.
    var iterations = 0u;
    loop {
        iterations += 1u;
        var marching = begin_step(&ray);
        var shading_now = !marching && shading && ray.status == HIT && shade_k < SHADE_QUERIES;
        // A ray that has ended leaves its record, and the lane takes the next pixel (whose first
        // step is this iteration's query) if one is left and its budget allows.
        if !(marching || shading_now) {
            if have_ray {
                var color = BACKGROUND;
                if shade_k == SHADE_QUERIES {
                    color = shade(gradient, dir);
                }
                ray_record(i, ray, shade_k, color);
                if iterations + P.ray_iterations > P.ray_budget {
                    break;
                }
            }
            let k = pool_take();
            if k >= count {
                break;
            }
            i = first + k;
            dir = pixel_dir(i);
            ray = ray_start(i, dir);
            have_ray = true;
            shade_k = 0u;
            // A ray that misses the sphere has no step; it is recorded in the next iteration.
            marching = begin_step(&ray);
        }
        if marching || shading_now {
            var q: vec3<f32>;
            if marching {
                q = eye + ray.t * dir;
            } else {
                q = gradient_point(eye + ray.t_hit * dir, shade_k);
            }
            var need_value = true;
            if marching {
                need_value = on_sdf(&ray, scene_sdf(q));
            }
            if need_value {
                let v = scene_value(q);
                if marching {
                    on_value(&ray, v, q);
                } else {
                    if shade_k % 2u == 0u {
                        plus = v;
                    } else {
                        let d = plus - v;
                        let axis = shade_k / 2u;
                        gradient = vec3<f32>(select(gradient.x, d, axis == 0u), select(gradient.y, d, axis == 1u), select(gradient.z, d, axis == 2u));
                    }
                    shade_k += 1u;
                }
            }
        }
    }
}
