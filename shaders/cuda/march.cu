// march.cu — the CUDA C++ port of shaders/march.wgsl: one pass of the hybrid sphere-tracing /
// ray-marching loop, one thread per pixel. `RayLoop::march` of
// `crates/nif-render/src/ray_loop.rs` for a single lane, and a line-for-line port of `RayState`
// in `crates/nif-render/src/march.rs`:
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
// Needs common.cu, shade.cu and the generated `scene_sdf` / `scene_value` (gpu/codegen, the CUDA
// dialect).

#define MARCHING 0u
#define HIT 1u
#define MISS 2u

// `march::Wall`.
#define WALL_NONE 0u
#define WALL_ENTRY 1u
#define WALL_EXIT 2u
#define WALL_EXIT_SAMPLE 3u
#define WALL_EXIT_END 4u
// `march::WALL_AIM`.
#define WALL_AIM 0.015625f

// `march::Step`: what `begin_step` returns.
#define STEP_NONE 0u
#define STEP_SDF 1u
#define STEP_INSIDE 2u

// Threads per block of the march kernel, 8×8 as the WGSL workgroup: a warp is an 8×4 tile of
// neighbouring rays, which take similar paths through the loop.
#define MARCH_BLOCK_X 8
#define MARCH_BLOCK_Y 8

// `march::Cover`: what a ray's samples cover of the finer rays in a tube around it.
struct Cover {
    float covered;
    bool covering;
    unsigned covered_at;
    float clear_from;
};

// `march::RayState`.
struct RayState {
    float t;
    float t_exit;
    unsigned status;
    unsigned steps;
    unsigned skipped;
    float inside_to;
    unsigned value_queries;
    bool prev_inside;
    float prev_r;
    float prev_t;
    float slope;
    float t_hit;
    float handed;
    unsigned refine_left;
    float far_t;
    float far_r;
    unsigned wall;
    unsigned wall_left;
    float in_t;
    float in_s;
    float out_t;
    float out_s;
    float prev_s;
    float cur_s;
    bool cur_skipped;
    bool prev_skipped;
    Cover cover;
    Cover probe0;
    Cover probe1;
    bool rescue;
    float rescue_gap;
};

// `RayState::new`.
__device__ __forceinline__ RayState ray_new(float t_start, float t_exit) {
    RayState ray;
    ray.t = t_start;
    ray.t_exit = t_exit;
    ray.status = MARCHING;
    ray.steps = 0u;
    ray.skipped = 0u;
    ray.inside_to = neg_inf();
    ray.value_queries = 0u;
    ray.prev_inside = false;
    ray.prev_r = 0.0f;
    ray.prev_t = t_start;
    ray.slope = 0.0f;
    ray.t_hit = inf();
    ray.handed = neg_inf();
    ray.refine_left = 0u;
    ray.far_t = t_start;
    ray.far_r = 0.0f;
    ray.wall = WALL_NONE;
    ray.wall_left = 0u;
    ray.in_t = t_start;
    ray.in_s = 0.0f;
    ray.out_t = t_start;
    ray.out_s = 0.0f;
    ray.prev_s = 0.0f;
    ray.cur_s = 0.0f;
    ray.cur_skipped = false;
    ray.prev_skipped = false;
    ray.cover = Cover{t_start, true, 0u, inf()};
    ray.probe0 = Cover{t_start, true, 0u, inf()};
    ray.probe1 = Cover{t_start, true, 0u, inf()};
    ray.rescue = false;
    ray.rescue_gap = 0.0f;
    return ray;
}

// `RayState::missed`.
__device__ __forceinline__ RayState ray_missed() {
    RayState ray = ray_new(inf(), neg_inf());
    ray.status = MISS;
    ray.cover.covered = neg_inf();
    return ray;
}

// `MarchParams::local_step` at sample point `p`, with the local bound the generated
// `brick_relative` / `brick_side` give (a brick side of 0: none, −1).
__device__ __forceinline__ float local_step(const Params& P, float r, float3 p) {
    const float side = brick_side();
    if (side > 0.0f) {
        const float l = brick_relative(p) * P.lipschitz;
        if (l > 0.0f) {
            return fminf(fabsf(r) / l, side);
        }
        return side;
    }
    return -1.0f;
}

// `MarchParams::inside_step` at sample point `p`, with the local bound the generated
// `brick_relative` / `brick_side` give (`LocalBound::of`; a brick side of 0: none).
__device__ __forceinline__ float inside_step(const Params& P, float r, float3 p) {
    const float delta = P.delta;
    const float lipschitz = P.lipschitz;
    if (P.adaptive == 0u) {
        return delta;
    }
    float global;
    if (lipschitz > 0.0f) {
        global = fmaxf(delta, fabsf(r) / lipschitz);
    } else if (r != 0.0f) {
        global = inf();
    } else {
        global = delta;
    }
    return fmaxf(global, local_step(P, r, p));
}

// `MarchParams::safe_radius` at sample point `p`.
__device__ __forceinline__ float safe_radius(const Params& P, float r, float3 p) {
    const float lipschitz = P.lipschitz;
    if (!(lipschitz > 0.0f)) {
        return 0.0f;
    }
    const float global = fabsf(r) / lipschitz;
    if (P.adaptive != 0u) {
        return fmaxf(global, local_step(P, r, p));
    }
    return global;
}

// `MarchParams::refine_iterations` of this pass (`MarchParams::for_pass`): `P.refine` is 0
// (no refinement), or 1 + the iterations; only the pass that shades its hits refines them.
__device__ __forceinline__ unsigned refine_iterations(const Params& P) {
    const unsigned refine = P.refine & 0xffffu;
    if (refine > 1u && P.shade_hits != 0u) {
        return refine - 1u;
    }
    return 0u;
}

// `MarchParams::wall_search`: the high half of `P.refine` (`GpuParams::refine`).
__device__ __forceinline__ unsigned wall_search(const Params& P) {
    return P.refine >> 16u;
}

// `RayState::leave`.
__device__ __forceinline__ void leave(const Params& P, RayState& ray) {
    ray.prev_inside = false;
    ray.t = ray.out_t + fmaxf(P.kappa * ray.out_s, P.epsilon);
}

// `RayState::wall_aim`.
__device__ __forceinline__ float wall_aim(const RayState& ray) {
    const float aim = WALL_AIM * ray.in_s;
    return ray.in_t + (ray.out_t - ray.in_t) * ((aim - ray.in_s) / (ray.out_s - ray.in_s));
}

// Whether this pass's rays are clipped to the domain's box (`MarchParams::clip_box` after
// `MarchParams::for_pass`): `P.wall_mode` bit 2 in the pass whose hits are shown (it shades),
// bit 4 in every pass.
__device__ __forceinline__ bool clipped(const Params& P) {
    return (P.wall_mode & 4u) != 0u || ((P.wall_mode & 2u) != 0u && P.shade_hits != 0u);
}

// `RayState::begin_clipped_step`: a ray clipped to the domain's box samples inside it only,
// with no SDF query; a step past the far wall lands on it once (not an infinite one).
__device__ __forceinline__ unsigned begin_clipped_step(const Params& P, RayState& ray) {
    if (ray.t > ray.t_exit) {
        if (!(ray.prev_inside && ray.prev_t < ray.t_exit && ray.t < inf())) {
            ray.status = MISS;
            return STEP_NONE;
        }
        ray.t = ray.t_exit;
    }
    if (ray.skipped >= P.max_steps) {
        ray.steps = P.max_steps;
        ray.status = MISS;
        return STEP_NONE;
    }
    ray.skipped += 1u;
    ray.cur_skipped = true;
    ray.value_queries += 1u;
    return STEP_INSIDE;
}

// `RayState::begin_step`: whether the ray takes another step (the caller queries at `ray.t`),
// with an SDF query (`STEP_SDF`) or, known inside, without (`STEP_INSIDE`).
__device__ __forceinline__ unsigned begin_step(const Params& P, RayState& ray) {
    if (ray.status != MARCHING || ray.refine_left > 0u) {
        return STEP_NONE;
    }
    if (clipped(P)) {
        return begin_clipped_step(P, ray);
    }
    if (ray.t > ray.t_exit || ray.steps >= P.max_steps) {
        ray.status = MISS;
        return STEP_NONE;
    }
    if (P.inside_skip != 0u && ray.prev_inside && ray.wall == WALL_NONE && ray.t < ray.inside_to &&
        ray.skipped < P.max_steps) {
        ray.skipped += 1u;
        ray.cur_skipped = true;
        ray.value_queries += 1u;
        return STEP_INSIDE;
    }
    ray.cur_skipped = false;
    ray.steps += 1u;
    return STEP_SDF;
}

// `MarchParams::cover_half_angle` > 0: this pass's rays track what they cover.
__device__ __forceinline__ bool tracks_cover(const Params& P) {
    return P.retraction == 2u && P.shade_hits == 0u;
}

// `Cover::reach`: how far either side of `t` the ball of radius `radius` around the sample at
// depth `t` reaches along the finer rays within `(t + radius)·half_angle`; −1 where it does not
// reach them.
__device__ __forceinline__ float cover_reach(float t, float radius, float half_angle) {
    const float rho = (t + radius) * half_angle;
    const float c2 = (radius - rho) * (radius + rho);
    if (!(c2 > 0.0f)) {
        return -1.0f;
    }
    return sqrtf(c2);
}

// `Cover::extend`: the ball of radius `radius` around the sample at depth `t`, after
// `queries` queries, extends the cover `c` of finer rays within `(t + radius)·half_angle`.
__device__ __forceinline__ void extend_cover(Cover& c, float t, float radius, float half_angle, unsigned queries) {
    if (!(half_angle > 0.0f) || !c.covering) {
        return;
    }
    const float reach = cover_reach(t, radius, half_angle);
    if (reach < 0.0f) {
        return;
    }
    if (t - reach <= c.covered) {
        if (t + reach > c.covered) {
            c.covered = t + reach >= c.clear_from ? inf() : t + reach;
            c.covered_at = queries;
        }
    } else {
        c.covering = false;
    }
}

// The coarsest pass (marched from the sphere entry) also probes the covers at half and a
// quarter of its angle (`MarchParams::probe_half_angles`).
__device__ __forceinline__ bool probes_cover(const Params& P) {
    return tracks_cover(P) && P.has_start == 0u;
}

// `Cover::extend_rescued`: by the value ball `big` where it joins the cover `c`, else by the
// SDF ball `small`.
__device__ __forceinline__ void extend_rescued(Cover& c, float t, float small, float big, float half_angle, unsigned queries) {
    float radius = small;
    if (big > small) {
        const float reach = cover_reach(t, big, half_angle);
        if (reach >= 0.0f && t - reach <= c.covered) {
            radius = big;
        }
    }
    extend_cover(c, t, radius, half_angle, queries);
}

// The balls a step's sample covers with (`RayState::extend_covers`, and
// `RayState::extend_covers_rescued` for an outside sample's rescue): the SDF or value ball
// `small`, and the rescue's value ball `big` (`big` = `small` but in a rescue; `small` 0: none).
// The kernel extends the covers once a step, after the step's queries (`cover_at`), so their
// code appears once in it rather than at each of the step's three places that cover.
struct Ball {
    float small;
    float big;
};

// `RayState::extend_covers` / `extend_covers_rescued`: under `Retraction::History`
// (`P.retraction` 2) in a pass that hands its depths down (one that does not shade), the ball
// around the step's sample at depth `t` extends the depth the ray covers, and in the coarsest
// pass its probes (each by the rescue's value ball where it joins that cover, else by `small`).
__device__ __forceinline__ void cover_at(const Params& P, RayState& ray, float t, Ball ball) {
    if (!tracks_cover(P) || !(ball.small > 0.0f)) {
        return;
    }
    const unsigned queries = ray.steps + ray.value_queries;
    const float half = P.pixel_angle / 2.0f;
    extend_rescued(ray.cover, t, ball.small, ball.big, half, queries);
    if (probes_cover(P)) {
        extend_rescued(ray.probe0, t, ball.small, ball.big, half / 2.0f, queries);
        extend_rescued(ray.probe1, t, ball.small, ball.big, half / 4.0f, queries);
    }
}

// `RayState::would_gap`'s test of one cover `c` at `half_angle`.
__device__ __forceinline__ bool gaps(const Cover& c, float t, float radius, float half_angle) {
    if (!(half_angle > 0.0f) || !c.covering) {
        return false;
    }
    return t - fmaxf(cover_reach(t, radius, half_angle), 0.0f) > c.covered;
}

// `RayState::would_gap`: whether the ball of radius `radius` around the current sample would
// fail to extend a cover still growing, own or probed.
__device__ __forceinline__ bool would_gap(const Params& P, const RayState& ray, float radius) {
    if (!tracks_cover(P)) {
        return false;
    }
    const float half = P.pixel_angle / 2.0f;
    bool gap = gaps(ray.cover, ray.t, radius, half);
    if (probes_cover(P)) {
        gap = gap || gaps(ray.probe0, ray.t, radius, half / 2.0f) || gaps(ray.probe1, ray.t, radius, half / 4.0f);
    }
    return gap;
}

// `RayState::outside`: an outside sample.
__device__ __forceinline__ void outside(const Params& P, RayState& ray, float s) {
    {
        ray.out_t = ray.t;
        ray.out_s = s;
        if (ray.wall == WALL_ENTRY || ray.wall == WALL_EXIT) {
            ray.wall_left -= 1u;
            if (ray.wall_left > 0u) {
                ray.t = wall_aim(ray);
            } else if (ray.wall == WALL_ENTRY) {
                ray.wall = WALL_NONE;
                ray.out_s = 0.0f;
                ray.t = ray.in_t;
            } else {
                ray.wall = WALL_NONE;
                leave(P, ray);
            }
            return;
        }
        if (ray.prev_inside && ray.prev_s < 0.0f && wall_search(P) > 0u) {
            ray.in_t = ray.prev_t;
            if (ray.prev_skipped) {
                // Its inside end skipped its SDF query: take it first.
                ray.wall = WALL_EXIT_END;
                ray.t = ray.in_t;
                return;
            }
            ray.in_s = ray.prev_s;
            ray.wall = WALL_EXIT;
            ray.wall_left = wall_search(P);
            ray.t = wall_aim(ray);
            return;
        }
        leave(P, ray);
    }
}

// `RayState::exit_end`: the SDF at the exit bracket's inside end.
__device__ __forceinline__ void exit_end(const Params& P, RayState& ray, float s) {
    if (s < 0.0f) {
        ray.in_s = s;
        ray.wall = WALL_EXIT;
        ray.wall_left = wall_search(P);
        ray.t = wall_aim(ray);
    } else {
        ray.wall = WALL_NONE;
        leave(P, ray);
    }
}

// `RayState::on_sdf`: whether the value is needed (inside the domain, or at the domain box's
// nearest point for an outside sample's rescue).
__device__ __forceinline__ bool on_sdf(const Params& P, RayState& ray, float s, Ball& ball) {
    ray.cur_s = s;
    if (ray.wall == WALL_EXIT_END) {
        exit_end(P, ray, s);
        return false;
    }
    if (s > 0.0f) {
        if ((P.wall_mode & 1u) != 0u && would_gap(P, ray, P.kappa * s)) {
            ray.rescue = true;
            ray.value_queries += 1u;
            return true;
        }
        ball = Ball{P.kappa * s, P.kappa * s};
        outside(P, ray, s);
        return false;
    }
    if (ray.wall == WALL_ENTRY) {
        ray.wall = WALL_NONE;
    } else if (ray.wall == WALL_EXIT) {
        ray.wall = WALL_EXIT_SAMPLE;
    } else if (!ray.prev_inside && ray.out_s > 0.0f && s < 0.0f && wall_search(P) > 0u) {
        ray.in_t = ray.t;
        ray.in_s = s;
        ray.wall = WALL_ENTRY;
        ray.wall_left = wall_search(P);
        ray.t = wall_aim(ray);
        return false;
    }
    // The ball of radius κ·|s| holds no point outside the domain (the max keeps the product
    // out of a multiply-add).
    ray.inside_to = ray.t + fmaxf(P.kappa * -s, 0.0f);
    ray.value_queries += 1u;
    return true;
}

// `RayState::secant`.
__device__ __forceinline__ float secant(const RayState& ray) {
    return ray.prev_t + (ray.far_t - ray.prev_t) * (ray.prev_r / (ray.prev_r - ray.far_r));
}

// `RayState::on_value` for the value `v` sampled at `p`.
__device__ __forceinline__ void on_value(const Params& P, RayState& ray, float v, float3 p, Ball& ball) {
    const float r = v - P.iso;
    if (ray.rescue) {
        // An outside sample's rescue: the value ball shrunk by the distance to the box.
        ray.rescue = false;
        const float s = ray.cur_s;
        ball = Ball{P.kappa * s, safe_radius(P, r, p) - ray.rescue_gap};
        outside(P, ray, s);
        return;
    }
    const bool exit_sample = ray.wall == WALL_EXIT_SAMPLE;
    ray.wall = WALL_NONE;
    if (ray.prev_inside) {
        const float dt = ray.t - ray.prev_t;
        if (dt > 0.0f) {
            ray.slope = (r - ray.prev_r) / dt;
        }
        if ((ray.prev_r <= 0.0f) != (r <= 0.0f)) {
            ray.cover.covering = false;
            ray.probe0.covering = false;
            ray.probe1.covering = false;
            if ((P.refine & 0xffffu) == 0u) {
                ray.status = HIT;
                ray.t_hit = ray.t;
                return;
            }
            ray.far_t = ray.t;
            ray.far_r = r;
            ray.t_hit = secant(ray);
            const unsigned iterations = refine_iterations(P);
            if (iterations == 0u) {
                ray.status = HIT;
            } else {
                ray.refine_left = iterations;
            }
            return;
        }
    }
    if (tracks_cover(P)) {
        const float radius = safe_radius(P, r, p);
        ball = Ball{radius, radius};
    }
    if (exit_sample) {
        leave(P, ray);
        return;
    }
    ray.prev_inside = true;
    ray.prev_r = r;
    ray.prev_t = ray.t;
    ray.prev_s = ray.cur_s;
    ray.prev_skipped = ray.cur_skipped;
    ray.t += inside_step(P, r, p);
}

// `RayState::on_refine_value`.
__device__ __forceinline__ void on_refine_value(const Params& P, RayState& ray, float v) {
    const float r = v - P.iso;
    ray.value_queries += 1u;
    if ((ray.prev_r <= 0.0f) == (r <= 0.0f)) {
        ray.prev_t = ray.t_hit;
        ray.prev_r = r;
    } else {
        ray.far_t = ray.t_hit;
        ray.far_r = r;
    }
    ray.t_hit = secant(ray);
    ray.refine_left -= 1u;
    if (ray.refine_left == 0u) {
        ray.status = HIT;
    }
}

// `RayState::reached`.
__device__ __forceinline__ float reached(const RayState& ray) {
    if (ray.status == HIT) {
        return ray.t;
    }
    return fminf(ray.t, ray.t_exit);
}

// What `lod_state`'s third entry holds: the depth the ray was handed, or under
// `Retraction::History` what it hands down (`LodCascade::handed_depth`).
__device__ __forceinline__ float hand_down_base(const Params& P, const RayState& ray) {
    if (P.retraction == 2u) {
        if (ray.cover.covered == inf()) {
            // A clipped ray's cover crossed the far wall of its tube's box.
            return inf();
        }
        return fmaxf(fminf(ray.cover.covered, reached(ray) - P.delta), ray.handed);
    }
    return ray.handed;
}

// `WallBox::ray_interval` of the domain box (`P.wall_min`, `P.wall_max`) grown by `grow`:
// (t0, t1, 1), or (0, 0, 0) where the ray misses it.
__device__ __forceinline__ float3 box_interval(const Params& P, float3 o, float3 d, float grow) {
    const float os[3] = {o.x, o.y, o.z};
    const float ds[3] = {d.x, d.y, d.z};
    float t0 = neg_inf();
    float t1 = inf();
    for (unsigned a = 0u; a < 3u; ++a) {
        const float lo = P.wall_min[a] - grow;
        const float hi = P.wall_max[a] + grow;
        if (ds[a] == 0.0f) {
            if (os[a] < lo || os[a] > hi) {
                return vec3(0.0f, 0.0f, 0.0f);
            }
            continue;
        }
        const float u = (lo - os[a]) / ds[a];
        const float v = (hi - os[a]) / ds[a];
        t0 = fmaxf(t0, fminf(u, v));
        t1 = fminf(t1, fmaxf(u, v));
    }
    if (!(t0 <= t1)) {
        return vec3(0.0f, 0.0f, 0.0f);
    }
    return vec3(t0, t1, 1.0f);
}

// `WallBox::cone_interval` of the domain box: no ray within `phi` of `d` lies in it before
// the first depth (x) or past the second (y; z unused).
__device__ __forceinline__ float3 cone_interval(const Params& P, float3 o, float3 d, float phi) {
    const float os[3] = {o.x, o.y, o.z};
    const float ds[3] = {d.x, d.y, d.z};
    float enter = neg_inf();
    float leave = inf();
    const float shrink = 1.0f - fmaxf(phi * phi, 0.0f) / 2.0f;
    for (unsigned a = 0u; a < 3u; ++a) {
        const float lo = P.wall_min[a];
        const float hi = P.wall_max[a];
        const float c = fabsf(ds[a]);
        const float sn = sqrtf(fmaxf((1.0f - c) * (1.0f + c), 0.0f));
        float dist = 0.0f;
        float towards = 0.0f;
        if (os[a] < lo) {
            dist = lo - os[a];
            towards = ds[a];
        } else if (os[a] > hi) {
            dist = os[a] - hi;
            towards = -ds[a];
        }
        if (dist > 0.0f) {
            const float most = fminf(towards + fmaxf(sn * phi, 0.0f), 1.0f);
            if (!(most > 0.0f)) {
                return vec3(inf(), neg_inf(), 0.0f);
            }
            enter = fmaxf(enter, dist / most);
        }
        const float least = fmaxf(c * shrink, 0.0f) - fmaxf(sn * phi, 0.0f);
        if (least > 0.0f) {
            const float to_far = ds[a] > 0.0f ? hi - os[a] : os[a] - lo;
            leave = fminf(leave, fmaxf(to_far, 0.0f) / least);
        }
    }
    return vec3(enter, leave, 0.0f);
}

// `RayState::tube_cover`, from `handed` where that is further (`Cover::or_handed`).
__device__ __forceinline__ Cover tube_cover(const Params& P, float3 eye, float3 dir, float half_angle, float c0,
                                            float c1, float handed) {
    const float3 cone = cone_interval(P, eye, dir, half_angle);
    return Cover{fmaxf(fminf(fmaxf(cone.x, 0.0f), c0), handed), true, 0u, fmaxf(cone.y, c1)};
}

// `RayState::start` of a ray clipped to the domain's box (`clipped`).
__device__ __forceinline__ RayState clipped_start(const Params& P, float3 eye, float3 dir, float3 sphere,
                                                  float handed) {
    const float3 b = box_interval(P, eye, dir, 0.0f);
    const float c0 = fmaxf(sphere.x, b.x);
    const float c1 = fminf(sphere.y, b.y);
    if (b.z == 0.0f || c0 > c1) {
        return ray_missed();
    }
    RayState ray = ray_new(fmaxf(c0, handed), c1);
    ray.handed = handed;
    if (tracks_cover(P)) {
        const float half = P.pixel_angle / 2.0f;
        ray.cover = tube_cover(P, eye, dir, half, c0, c1, handed);
        if (probes_cover(P)) {
            ray.probe0 = tube_cover(P, eye, dir, half / 2.0f, c0, c1, handed);
            ray.probe1 = tube_cover(P, eye, dir, half / 4.0f, c0, c1, handed);
        }
    }
    return ray;
}

// One pass (or one band of rows of it): `cpu::march_pass` for one pixel, i.e. its `Lane::new`
// (the ray through the pixel of this `CascadePass`, starting at its sphere entry or the
// handed-down depth) marched by `RayLoop::step` until it ends, then `RayLoop::shade`.
//
// Shading is folded into the march loop, as in the WGSL: once a ray has hit, the loop goes on
// for the six central-difference samples, so `scene_value` and `scene_sdf` each have one call
// site and the (inlined, possibly large) network code appears once in the kernel; threads that
// shade share the value evaluation with threads of their warp still marching.
extern "C" __global__ void __launch_bounds__(MARCH_BLOCK_X * MARCH_BLOCK_Y)
march(const __grid_constant__ Params P, uint4* __restrict__ records,
      float4* __restrict__ lod_state, const float* __restrict__ start) {
    const unsigned x = blockIdx.x * blockDim.x + threadIdx.x;
    const unsigned gy = blockIdx.y * blockDim.y + threadIdx.y;
    const unsigned y = P.band_start + gy;
    if (x >= P.pass_width || y >= P.pass_height || gy >= P.band_rows) {
        return;
    }
    const unsigned i = y * P.pass_width + x;
    const float scale = P.pass_scale;
    const float3 eye = vec3(P.eye);
    const float3 dir = ray_dir(P, ((float)x + 0.5f) * scale, ((float)y + 0.5f) * scale);
    // `Lane::new`.
    RayState ray;
    const float3 interval = sphere_interval(eye, dir);
    if (interval.z == 0.0f) {
        ray = ray_missed();
    } else {
        float handed = neg_inf();
        if (P.has_start != 0u) {
            handed = start[i];
        }
        if (clipped(P)) {
            ray = clipped_start(P, eye, dir, interval, handed);
        } else {
            ray = ray_new(fmaxf(interval.x, handed), interval.y);
            ray.handed = handed;
        }
    }
    // `RayLoop::step` until the ray ends, then `RayLoop::shade` (for a hit, when shading).
    const bool shading = P.shade_hits != 0u;
    float samples[6];
    unsigned shade_k = 0u;
    for (;;) {
        float3 q;
        const unsigned step = begin_step(P, ray);
        const bool marching = step != STEP_NONE;
        // A ray refining its hit queries the value at `t_hit` (`RayLoop::step`'s refining lanes).
        const bool refining = !marching && ray.refine_left > 0u;
        if (marching) {
            q = eye + ray.t * dir;
        } else if (refining) {
            q = eye + ray.t_hit * dir;
        } else if (shading && ray.status == HIT && shade_k < SHADE_QUERIES) {
            q = gradient_point(P, eye + ray.t_hit * dir, shade_k);
        } else {
            break;
        }
        bool need_value = true;
        // The step's depth, and the balls it covers with (`cover_at`, once the step is done).
        const float t_step = ray.t;
        Ball ball = Ball{0.0f, 0.0f};
        if (step == STEP_SDF) {
            need_value = on_sdf(P, ray, scene_sdf(q), ball);
            if (ray.rescue) {
                // The rescue's value, at the domain box's nearest point (`WallBox::nearest`).
                const float3 c = vec3(fminf(fmaxf(q.x, P.wall_min[0]), P.wall_max[0]),
                                      fminf(fmaxf(q.y, P.wall_min[1]), P.wall_max[1]),
                                      fminf(fmaxf(q.z, P.wall_min[2]), P.wall_max[2]));
                ray.rescue_gap = fabsf(q.x - c.x) + fabsf(q.y - c.y) + fabsf(q.z - c.z);
                q = c;
            }
        }
        if (need_value) {
            const float v = scene_value(q);
            if (marching) {
                on_value(P, ray, v, q, ball);
            } else if (refining) {
                on_refine_value(P, ray, v);
            } else {
                samples[shade_k] = v;
                shade_k += 1u;
            }
        }
        if (marching) {
            cover_at(P, ray, t_step, ball);
        }
    }
    unsigned color = BACKGROUND;
    if (shade_k == SHADE_QUERIES) {
        color = shade(samples, dir);
    }
    const unsigned o = P.first_record + i;
    if (P.retraction == 2u) {
        // What the fall-back's history prediction reads (`gpu::layout::falls_back_on`).
        lod_state[o] = make_float4(float(ray.cover.covered_at), float(ray.probe0.covered_at), hand_down_base(P, ray), float(ray.probe1.covered_at));
    } else {
        lod_state[o] = make_float4(reached(ray), ray.slope, hand_down_base(P, ray), ray.prev_t);
    }
    float depth = inf();
    unsigned hit = 0u;
    if (ray.status == HIT) {
        depth = ray.t_hit;
        hit = 1u;
    }
    records[o] = make_uint4(__float_as_uint(depth), ray.steps,
                            (ray.value_queries + shade_k) | (hit << 31u), color);
}
