// march.wgsl — one pass of the hybrid sphere-tracing / ray-marching loop (or one band of rows of
// it): `RayLoop::march` of `crates/nif-render/src/ray_loop.rs` over a pool of rays, each a
// line-for-line port of `RayState` in `crates/nif-render/src/march.rs`:
//
//   t = start; prev_inside = false
//   loop:
//     if t > t_exit or steps == max_steps: miss
//     if inside and t < inside_to: no SDF query, the last queried s kept (`RayState::begin_step`;
//                leaving after such a sample, the wall search queries its SDF first)
//     else: s = sdf(o + t·d); steps += 1
//     if s > 0:  prev_inside = false; t += max(κ·s, ε)
//     else:      inside_to = t + κ·|s| (a queried s); r = f(o + t·d) − iso; … hit on a sign
//                change; t += δ or max(δ, |r|/L)
//   a hit is interpolated in its bracket, then refined by `refine_iterations` regula falsi value
//   queries in the pass whose hits are shown (`RayState::on_refine_value`); where a ray enters
//   or leaves the domain it first places a sample on the wall (`RayState::on_sdf`'s wall search).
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

// `march::Wall`.
const WALL_NONE: u32 = 0u;
const WALL_ENTRY: u32 = 1u;
const WALL_EXIT: u32 = 2u;
const WALL_EXIT_SAMPLE: u32 = 3u;
const WALL_EXIT_END: u32 = 4u;
// `march::WALL_AIM`.
const WALL_AIM: f32 = 0.015625;

// `march::RayState`.
struct RayState {
    t: f32,
    t_exit: f32,
    status: u32,
    steps: u32,
    skipped: u32,
    inside_to: f32,
    value_queries: u32,
    prev_inside: bool,
    prev_r: f32,
    prev_t: f32,
    slope: f32,
    t_hit: f32,
    handed: f32,
    refine_left: u32,
    far_t: f32,
    far_r: f32,
    wall: u32,
    wall_left: u32,
    in_t: f32,
    in_s: f32,
    out_t: f32,
    out_s: f32,
    prev_s: f32,
    cur_s: f32,
    cur_skipped: bool,
    prev_skipped: bool,
    cover: Cover,
    probe0: Cover,
    probe1: Cover,
    rescue: bool,
    rescue_gap: f32,
}

// `march::Cover`: what a ray's samples cover of the finer rays in a tube around it.
struct Cover {
    covered: f32,
    covering: bool,
    covered_at: u32,
    clear_from: f32,
}

// `RayState::new`.
fn ray_new(t_start: f32, t_exit: f32) -> RayState {
    return RayState(t_start, t_exit, MARCHING, 0u, 0u, neg_inf(), 0u, false, 0.0, t_start, 0.0, inf(), neg_inf(), 0u, t_start, 0.0, WALL_NONE, 0u, t_start, 0.0, t_start, 0.0, 0.0, 0.0, false, false, Cover(t_start, true, 0u, inf()), Cover(t_start, true, 0u, inf()), Cover(t_start, true, 0u, inf()), false, 0.0);
}

// `RayState::missed`.
fn ray_missed() -> RayState {
    var ray = ray_new(inf(), neg_inf());
    ray.status = MISS;
    ray.cover.covered = neg_inf();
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
    return max(global, local_step(r, p));
}

// `MarchParams::local_step` at sample point `p`, with the local bound the generated
// `brick_relative` / `brick_side` give (a brick side of 0: none, −1).
fn local_step(r: f32, p: vec3<f32>) -> f32 {
    let side = brick_side();
    if side > 0.0 {
        let l = brick_relative(p) * P.lipschitz;
        if l > 0.0 {
            return min(abs(r) / l, side);
        }
        return side;
    }
    return -1.0;
}

// `MarchParams::safe_radius` at sample point `p`.
fn safe_radius(r: f32, p: vec3<f32>) -> f32 {
    let lipschitz = P.lipschitz;
    if !(lipschitz > 0.0) {
        return 0.0;
    }
    let global = abs(r) / lipschitz;
    if P.adaptive != 0u {
        return max(global, local_step(r, p));
    }
    return global;
}

// `MarchParams::refine_iterations` of this pass (`MarchParams::for_pass`): `P.refine` is 0
// (no refinement), or 1 + the iterations; only the pass that shades its hits refines them.
fn refine_iterations() -> u32 {
    let refine = P.refine & 0xffffu;
    if refine > 1u && P.shade_hits != 0u {
        return refine - 1u;
    }
    return 0u;
}

// `MarchParams::wall_search`: the high half of `P.refine` (`GpuParams::refine`).
fn wall_search() -> u32 {
    return P.refine >> 16u;
}

// `march::Step`: what `begin_step` returns.
const STEP_NONE: u32 = 0u;
const STEP_SDF: u32 = 1u;
const STEP_INSIDE: u32 = 2u;

// `RayState::begin_step`: whether the ray takes another step (the caller queries at `ray.t`),
// with an SDF query (`STEP_SDF`) or, known inside, without (`STEP_INSIDE`).
fn begin_step(ray: ptr<function, RayState>) -> u32 {
    if (*ray).status != MARCHING || (*ray).refine_left > 0u {
        return STEP_NONE;
    }
    if clipped() {
        return begin_clipped_step(ray);
    }
    if (*ray).t > (*ray).t_exit || (*ray).steps >= P.max_steps {
        (*ray).status = MISS;
        return STEP_NONE;
    }
    if P.inside_skip != 0u && (*ray).prev_inside && (*ray).wall == WALL_NONE && (*ray).t < (*ray).inside_to && (*ray).skipped < P.max_steps {
        (*ray).skipped += 1u;
        (*ray).cur_skipped = true;
        (*ray).value_queries += 1u;
        return STEP_INSIDE;
    }
    (*ray).cur_skipped = false;
    (*ray).steps += 1u;
    return STEP_SDF;
}

// Whether this pass's rays are clipped to the domain's box (`MarchParams::clip_box` after
// `MarchParams::for_pass`): `P.wall_mode` bit 2 in the pass whose hits are shown (it shades),
// bit 4 in every pass.
fn clipped() -> bool {
    return (P.wall_mode & 4u) != 0u || ((P.wall_mode & 2u) != 0u && P.shade_hits != 0u);
}

// `RayState::begin_clipped_step`: a ray clipped to the domain's box samples inside it only,
// with no SDF query; a step past the far wall lands on it once (not an infinite one).
fn begin_clipped_step(ray: ptr<function, RayState>) -> u32 {
    if (*ray).t > (*ray).t_exit {
        if !((*ray).prev_inside && (*ray).prev_t < (*ray).t_exit && (*ray).t < inf()) {
            (*ray).status = MISS;
            return STEP_NONE;
        }
        (*ray).t = (*ray).t_exit;
    }
    if (*ray).skipped >= P.max_steps {
        (*ray).steps = P.max_steps;
        (*ray).status = MISS;
        return STEP_NONE;
    }
    (*ray).skipped += 1u;
    (*ray).cur_skipped = true;
    (*ray).value_queries += 1u;
    return STEP_INSIDE;
}

// `MarchParams::cover_half_angle` > 0: this pass's rays track what they cover.
fn tracks_cover() -> bool {
    return P.retraction == 2u && P.shade_hits == 0u;
}

// `Cover::reach`: how far either side of `t` the ball of radius `radius` around the sample at
// depth `t` reaches along the finer rays within `(t + radius)·half_angle`; −1 where it does not
// reach them.
fn cover_reach(t: f32, radius: f32, half_angle: f32) -> f32 {
    let rho = (t + radius) * half_angle;
    let c2 = (radius - rho) * (radius + rho);
    if !(c2 > 0.0) {
        return -1.0;
    }
    return sqrt(c2);
}

// `Cover::extend`: the ball of radius `radius` around the sample at depth `t`, after
// `queries` queries, extends the cover `c` of finer rays within `(t + radius)·half_angle`.
fn extend_cover(c: Cover, t: f32, radius: f32, half_angle: f32, queries: u32) -> Cover {
    var out = c;
    if !(half_angle > 0.0) || !c.covering {
        return out;
    }
    let reach = cover_reach(t, radius, half_angle);
    if reach < 0.0 {
        return out;
    }
    if t - reach <= c.covered {
        if t + reach > c.covered {
            out.covered = select(t + reach, inf(), t + reach >= c.clear_from);
            out.covered_at = queries;
        }
    } else {
        out.covering = false;
    }
    return out;
}

// The coarsest pass (marched from the sphere entry) also probes the covers at half and a
// quarter of its angle (`MarchParams::probe_half_angles`).
fn probes_cover() -> bool {
    return tracks_cover() && P.has_start == 0u;
}

// `RayState::extend_covers`: under `Retraction::History` (`P.retraction` 2) in a pass that hands its
// depths down (one that does not shade), the ball of radius `radius` around the current sample
// extends the depth the ray covers, and in the coarsest pass its probes.
fn cover(ray: ptr<function, RayState>, radius: f32) {
    if !tracks_cover() || !(radius > 0.0) {
        return;
    }
    let queries = (*ray).steps + (*ray).value_queries;
    let half = P.pixel_angle / 2.0;
    (*ray).cover = extend_cover((*ray).cover, (*ray).t, radius, half, queries);
    if probes_cover() {
        (*ray).probe0 = extend_cover((*ray).probe0, (*ray).t, radius, half / 2.0, queries);
        (*ray).probe1 = extend_cover((*ray).probe1, (*ray).t, radius, half / 4.0, queries);
    }
}

// `Cover::extend_rescued`: by the value ball `big` where it joins the cover `c`, else by the
// SDF ball `small`.
fn extend_rescued(c: Cover, t: f32, small: f32, big: f32, half_angle: f32, queries: u32) -> Cover {
    var radius = small;
    if big > small {
        let reach = cover_reach(t, big, half_angle);
        if reach >= 0.0 && t - reach <= c.covered {
            radius = big;
        }
    }
    return extend_cover(c, t, radius, half_angle, queries);
}

// `RayState::extend_covers_rescued`: an outside sample's rescue extends each cover, own and
// probed, by the value ball `big` where it joins that cover, else by the SDF ball `small`.
fn cover_rescued(ray: ptr<function, RayState>, small: f32, big: f32) {
    if !tracks_cover() {
        return;
    }
    let queries = (*ray).steps + (*ray).value_queries;
    let half = P.pixel_angle / 2.0;
    (*ray).cover = extend_rescued((*ray).cover, (*ray).t, small, big, half, queries);
    if probes_cover() {
        (*ray).probe0 = extend_rescued((*ray).probe0, (*ray).t, small, big, half / 2.0, queries);
        (*ray).probe1 = extend_rescued((*ray).probe1, (*ray).t, small, big, half / 4.0, queries);
    }
}

// `RayState::would_gap`'s test of one cover `c` at `half_angle`.
fn gaps(c: Cover, t: f32, radius: f32, half_angle: f32) -> bool {
    if !(half_angle > 0.0) || !c.covering {
        return false;
    }
    return t - max(cover_reach(t, radius, half_angle), 0.0) > c.covered;
}

// `RayState::would_gap`: whether the ball of radius `radius` around the current sample would
// fail to extend a cover still growing, own or probed.
fn would_gap(ray: RayState, radius: f32) -> bool {
    if !tracks_cover() {
        return false;
    }
    let half = P.pixel_angle / 2.0;
    var gap = gaps(ray.cover, ray.t, radius, half);
    if probes_cover() {
        gap = gap || gaps(ray.probe0, ray.t, radius, half / 2.0) || gaps(ray.probe1, ray.t, radius, half / 4.0);
    }
    return gap;
}

// `RayState::on_sdf`: whether the value is needed (inside the domain, or at the domain box's
// nearest point for an outside sample's rescue).
fn on_sdf(ray: ptr<function, RayState>, s: f32) -> bool {
    (*ray).cur_s = s;
    if (*ray).wall == WALL_EXIT_END {
        exit_end(ray, s);
        return false;
    }
    if s > 0.0 {
        if (P.wall_mode & 1u) != 0u && would_gap(*ray, P.kappa * s) {
            (*ray).rescue = true;
            (*ray).value_queries += 1u;
            return true;
        }
        cover(ray, P.kappa * s);
        outside(ray, s);
        return false;
    }
    return inside_sdf(ray, s);
}

// `RayState::outside`: an outside sample.
fn outside(ray: ptr<function, RayState>, s: f32) {
    {
        (*ray).out_t = (*ray).t;
        (*ray).out_s = s;
        if (*ray).wall == WALL_ENTRY || (*ray).wall == WALL_EXIT {
            (*ray).wall_left -= 1u;
            if (*ray).wall_left > 0u {
                (*ray).t = wall_aim(*ray);
            } else if (*ray).wall == WALL_ENTRY {
                (*ray).wall = WALL_NONE;
                (*ray).out_s = 0.0;
                (*ray).t = (*ray).in_t;
            } else {
                (*ray).wall = WALL_NONE;
                leave(ray);
            }
            return;
        }
        if (*ray).prev_inside && (*ray).prev_s < 0.0 && wall_search() > 0u {
            (*ray).in_t = (*ray).prev_t;
            if (*ray).prev_skipped {
                // Its inside end skipped its SDF query: take it first.
                (*ray).wall = WALL_EXIT_END;
                (*ray).t = (*ray).in_t;
                return;
            }
            (*ray).in_s = (*ray).prev_s;
            (*ray).wall = WALL_EXIT;
            (*ray).wall_left = wall_search();
            (*ray).t = wall_aim(*ray);
            return;
        }
        leave(ray);
    }
}

// `RayState::exit_end`: the SDF at the exit bracket's inside end.
fn exit_end(ray: ptr<function, RayState>, s: f32) {
    if s < 0.0 {
        (*ray).in_s = s;
        (*ray).wall = WALL_EXIT;
        (*ray).wall_left = wall_search();
        (*ray).t = wall_aim(*ray);
    } else {
        (*ray).wall = WALL_NONE;
        leave(ray);
    }
}

// `RayState::inside_sdf`: an inside sample; whether its value is needed.
fn inside_sdf(ray: ptr<function, RayState>, s: f32) -> bool {
    if (*ray).wall == WALL_ENTRY {
        (*ray).wall = WALL_NONE;
    } else if (*ray).wall == WALL_EXIT {
        (*ray).wall = WALL_EXIT_SAMPLE;
    } else if !(*ray).prev_inside && (*ray).out_s > 0.0 && s < 0.0 && wall_search() > 0u {
        (*ray).in_t = (*ray).t;
        (*ray).in_s = s;
        (*ray).wall = WALL_ENTRY;
        (*ray).wall_left = wall_search();
        (*ray).t = wall_aim(*ray);
        return false;
    }
    // The ball of radius κ·|s| holds no point outside the domain (the max keeps the product
    // out of a multiply-add).
    (*ray).inside_to = (*ray).t + max(P.kappa * -s, 0.0);
    (*ray).value_queries += 1u;
    return true;
}

// `RayState::leave`.
fn leave(ray: ptr<function, RayState>) {
    (*ray).prev_inside = false;
    (*ray).t = (*ray).out_t + max(P.kappa * (*ray).out_s, P.epsilon);
}

// `RayState::wall_aim`.
fn wall_aim(ray: RayState) -> f32 {
    let aim = WALL_AIM * ray.in_s;
    return ray.in_t + (ray.out_t - ray.in_t) * ((aim - ray.in_s) / (ray.out_s - ray.in_s));
}

// `RayState::on_value` for the value `v` sampled at `p`.
fn on_value(ray: ptr<function, RayState>, v: f32, p: vec3<f32>) {
    let r = v - P.iso;
    if (*ray).rescue {
        // An outside sample's rescue: the value ball shrunk by the distance to the box.
        (*ray).rescue = false;
        let s = (*ray).cur_s;
        cover_rescued(ray, P.kappa * s, safe_radius(r, p) - (*ray).rescue_gap);
        outside(ray, s);
        return;
    }
    let exit_sample = (*ray).wall == WALL_EXIT_SAMPLE;
    (*ray).wall = WALL_NONE;
    if (*ray).prev_inside {
        let dt = (*ray).t - (*ray).prev_t;
        if dt > 0.0 {
            (*ray).slope = (r - (*ray).prev_r) / dt;
        }
        if ((*ray).prev_r <= 0.0) != (r <= 0.0) {
            (*ray).cover.covering = false;
            (*ray).probe0.covering = false;
            (*ray).probe1.covering = false;
            if (P.refine & 0xffffu) == 0u {
                (*ray).status = HIT;
                (*ray).t_hit = (*ray).t;
                return;
            }
            (*ray).far_t = (*ray).t;
            (*ray).far_r = r;
            (*ray).t_hit = secant(*ray);
            let iterations = refine_iterations();
            if iterations == 0u {
                (*ray).status = HIT;
            } else {
                (*ray).refine_left = iterations;
            }
            return;
        }
    }
    if tracks_cover() {
        cover(ray, safe_radius(r, p));
    }
    if exit_sample {
        leave(ray);
        return;
    }
    (*ray).prev_inside = true;
    (*ray).prev_r = r;
    (*ray).prev_t = (*ray).t;
    (*ray).prev_s = (*ray).cur_s;
    (*ray).prev_skipped = (*ray).cur_skipped;
    (*ray).t += inside_step(r, p);
}

// `RayState::secant`.
fn secant(ray: RayState) -> f32 {
    return ray.prev_t + (ray.far_t - ray.prev_t) * (ray.prev_r / (ray.prev_r - ray.far_r));
}

// `RayState::on_refine_value`.
fn on_refine_value(ray: ptr<function, RayState>, v: f32) {
    let r = v - P.iso;
    (*ray).value_queries += 1u;
    if ((*ray).prev_r <= 0.0) == (r <= 0.0) {
        (*ray).prev_t = (*ray).t_hit;
        (*ray).prev_r = r;
    } else {
        (*ray).far_t = (*ray).t_hit;
        (*ray).far_r = r;
    }
    (*ray).t_hit = secant(*ray);
    (*ray).refine_left -= 1u;
    if (*ray).refine_left == 0u {
        (*ray).status = HIT;
    }
}

// `RayState::reached`.
fn reached(ray: RayState) -> f32 {
    if ray.status == HIT {
        return ray.t;
    }
    return min(ray.t, ray.t_exit);
}

// What `lod_state`'s third entry holds: the depth the ray was handed, or under
// `Retraction::History` what it hands down (`LodCascade::handed_depth`).
fn hand_down_base(ray: RayState) -> f32 {
    if P.retraction == 2u {
        if ray.cover.covered == inf() {
            // A clipped ray's cover crossed the far wall of its tube's box.
            return inf();
        }
        return max(min(ray.cover.covered, reached(ray) - P.delta), ray.handed);
    }
    return ray.handed;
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
    if clipped() {
        return clipped_start(dir, interval.xy, handed);
    }
    var ray = ray_new(max(interval.x, handed), interval.y);
    ray.handed = handed;
    return ray;
}

// `RayState::start` of a ray clipped to the domain's box (`clipped`).
fn clipped_start(dir: vec3<f32>, sphere: vec2<f32>, handed: f32) -> RayState {
    let b = box_interval(P.eye, dir, 0.0);
    let c0 = max(sphere.x, b.x);
    let c1 = min(sphere.y, b.y);
    if b.z == 0.0 || c0 > c1 {
        return ray_missed();
    }
    var ray = ray_new(max(c0, handed), c1);
    ray.handed = handed;
    if tracks_cover() {
        let half = P.pixel_angle / 2.0;
        ray.cover = tube_cover(dir, half, c0, c1, handed);
        if probes_cover() {
            ray.probe0 = tube_cover(dir, half / 2.0, c0, c1, handed);
            ray.probe1 = tube_cover(dir, half / 4.0, c0, c1, handed);
        }
    }
    return ray;
}

// `RayState::tube_cover`, from `handed` where that is further (`Cover::or_handed`).
fn tube_cover(dir: vec3<f32>, half_angle: f32, c0: f32, c1: f32, handed: f32) -> Cover {
    let cone = cone_interval(P.eye, dir, half_angle);
    return Cover(max(min(max(cone.x, 0.0), c0), handed), true, 0u, max(cone.y, c1));
}

// `WallBox::cone_interval` of the domain box: no ray within `phi` of `d` lies in it before
// the first depth or past the second. Its axes one after the other, not a loop: lavapipe ends
// every loop of a SIMD vector after 65 535 iterations of all its loops together, which the
// march's budget counts per step (`WgpuRenderer::march_budget`), not per ray.
fn cone_interval(o: vec3<f32>, d: vec3<f32>, phi: f32) -> vec2<f32> {
    var acc = vec2<f32>(neg_inf(), inf());
    acc = cone_axis(acc, o.x, d.x, P.wall_min.x, P.wall_max.x, phi);
    acc = cone_axis(acc, o.y, d.y, P.wall_min.y, P.wall_max.y, phi);
    acc = cone_axis(acc, o.z, d.z, P.wall_min.z, P.wall_max.z, phi);
    return acc;
}

// One axis of `cone_interval` (the loop body of `WallBox::cone_interval`): (enter, leave)
// so far, or (+∞, −∞) once no ray of the cone moves towards a slab it lies outside.
fn cone_axis(acc: vec2<f32>, o: f32, d: f32, lo: f32, hi: f32, phi: f32) -> vec2<f32> {
    if acc.x > acc.y && acc.x == inf() {
        return acc;
    }
    var enter = acc.x;
    var leave = acc.y;
    let shrink = 1.0 - max(phi * phi, 0.0) / 2.0;
    let c = abs(d);
    let sn = sqrt(max((1.0 - c) * (1.0 + c), 0.0));
    var dist = 0.0;
    var towards = 0.0;
    if o < lo {
        dist = lo - o;
        towards = d;
    } else if o > hi {
        dist = o - hi;
        towards = -d;
    }
    if dist > 0.0 {
        let most = min(towards + max(sn * phi, 0.0), 1.0);
        if !(most > 0.0) {
            return vec2<f32>(inf(), neg_inf());
        }
        enter = max(enter, dist / most);
    }
    let least = max(c * shrink, 0.0) - max(sn * phi, 0.0);
    if least > 0.0 {
        var to_far = o - lo;
        if d > 0.0 {
            to_far = hi - o;
        }
        leave = min(leave, max(to_far, 0.0) / least);
    }
    return vec2<f32>(enter, leave);
}

// `WallBox::ray_interval` of the domain box (`P.wall_min`, `P.wall_max`) grown by `grow`:
// (t0, t1, 1), or (0, 0, 0) where the ray misses it. Its axes one after the other, not a loop
// (`cone_interval`).
fn box_interval(o: vec3<f32>, d: vec3<f32>, grow: f32) -> vec3<f32> {
    var acc = vec3<f32>(neg_inf(), inf(), 1.0);
    acc = slab(acc, o.x, d.x, P.wall_min.x - grow, P.wall_max.x + grow);
    acc = slab(acc, o.y, d.y, P.wall_min.y - grow, P.wall_max.y + grow);
    acc = slab(acc, o.z, d.z, P.wall_min.z - grow, P.wall_max.z + grow);
    if acc.z == 0.0 || !(acc.x <= acc.y) {
        return vec3<f32>(0.0, 0.0, 0.0);
    }
    return acc;
}

// One slab of `box_interval` (the loop body of `WallBox::ray_interval`): (t0, t1, 1) so far,
// its third entry 0 once the ray misses.
fn slab(acc: vec3<f32>, o: f32, d: f32, lo: f32, hi: f32) -> vec3<f32> {
    if acc.z == 0.0 {
        return acc;
    }
    if d == 0.0 {
        if o < lo || o > hi {
            return vec3<f32>(0.0, 0.0, 0.0);
        }
        return acc;
    }
    let u = (lo - o) / d;
    let v = (hi - o) / d;
    return vec3<f32>(max(acc.x, min(u, v)), min(acc.y, max(u, v)), 1.0);
}

// Pixel `i`'s record and cascade state: what `cpu::march_pass` keeps of its lane.
fn ray_record(i: u32, ray: RayState, shade_queries: u32, color: u32) {
    let o = P.first_record + i;
    if P.retraction == 2u {
        // What the fall-back's history prediction reads (`gpu::layout::falls_back_on`).
        lod_state[o] = vec4<f32>(f32(ray.cover.covered_at), f32(ray.probe0.covered_at), hand_down_base(ray), f32(ray.probe1.covered_at));
    } else {
        lod_state[o] = vec4<f32>(reached(ray), ray.slope, hand_down_base(ray), ray.prev_t);
    }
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

// The start of a band's rays, one pixel an invocation and no loop, before the band's `march`:
// a ray with no first step (it misses the sphere or the box, or starts past its exit: most of a
// cascade's finer pixels) leaves its record here, as `march` would, and every other pixel joins
// the band's queue, which `march` takes its pixels from. So the lanes of a march vector all hold
// rays that query: a lane whose ray ends with no query would otherwise hold the vector's network
// evaluation at a fraction of its lanes. Its pool counter counts the queue. 64 invocations a
// workgroup, in rows of `START_ROW_GROUPS` workgroups (`layout::MARCH_GROUP`,
// `gpu::plan::START_ROW_GROUPS` on the host).
@compute @workgroup_size(64, 1, 1)
fn start_rays(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x + id.y * START_ROW;
    if k >= P.band_rows * P.pass_width {
        return;
    }
    let i = P.band_start * P.pass_width + k;
    let dir = pixel_dir(i);
    var ray = ray_start(i, dir);
    if begin_step(&ray) == STEP_NONE {
        ray_record(i, ray, 0u, BACKGROUND);
        return;
    }
    queue[atomicAdd(&pool[P.pool_slot], 1u)] = k;
}

// Invocations in a row of `start_rays`' grid: `gpu::plan::START_ROW_GROUPS` workgroups of 64.
const START_ROW: u32 = 4194240u;

// One pass (or one band of rows of it): `cpu::march_pass` over the band's queued pixels
// (`start_rays`, the dispatch before), each `Lane::new` marched by `RayLoop::step` until it
// ends, then `RayLoop::shade` (for a hit, when shading), the lanes refilled from the pool as
// their rays end. 64 invocations a workgroup: `layout::MARCH_GROUP` on the host.
@compute @workgroup_size(64, 1, 1)
fn march() {
    let first = P.band_start * P.pass_width;
    let count = atomicLoad(&pool[P.pool_slot - 1u]);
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
        var step = begin_step(&ray);
        var marching = step != STEP_NONE;
        // A ray refining its hit queries the value at `t_hit` (`RayLoop::step`'s refining lanes).
        let refining = !marching && ray.refine_left > 0u;
        var shading_now = !marching && shading && ray.status == HIT && shade_k < SHADE_QUERIES;
        // A ray that has ended leaves its record, and the lane takes the next pixel (whose first
        // step is this iteration's query) if one is left and its budget allows.
        if !(marching || refining || shading_now) {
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
            i = first + queue[k];
            dir = pixel_dir(i);
            ray = ray_start(i, dir);
            have_ray = true;
            shade_k = 0u;
            // A ray that misses the sphere has no step; it is recorded in the next iteration.
            step = begin_step(&ray);
            marching = step != STEP_NONE;
        }
        if marching || refining || shading_now {
            var q: vec3<f32>;
            if marching {
                q = eye + ray.t * dir;
            } else if refining {
                q = eye + ray.t_hit * dir;
            } else {
                q = gradient_point(eye + ray.t_hit * dir, shade_k);
            }
            var need_value = true;
            if step == STEP_SDF {
                need_value = on_sdf(&ray, scene_sdf(q));
                if ray.rescue {
                    // The rescue's value, at the domain box's nearest point (`WallBox::nearest`).
                    let c = clamp(q, P.wall_min, P.wall_max);
                    let d = abs(q - c);
                    ray.rescue_gap = d.x + d.y + d.z;
                    q = c;
                }
            }
            if need_value {
                let v = scene_value(q);
                if marching {
                    on_value(&ray, v, q);
                } else if refining {
                    on_refine_value(&ray, v);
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
