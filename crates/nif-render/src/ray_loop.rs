//! The ray loop of the renderer contract, written once: many rays ([`Lane`]s) advanced in
//! lock-step by [`RayLoop`], as a GPU wavefront would, over any evaluator of the two fields
//! ([`FieldEval`]). Every step gathers the points of the lanes still marching into one SDF batch,
//! then those that landed inside, with those already known to lie inside ([`Step::Inside`]),
//! into one value batch; a finished hit is shaded from its six
//! central-difference value samples, again as one batch. Per lane the logic is exactly
//! [`RayState`]'s, so a ray's result does not depend on which other rays share its batches.
//!
//! Three callers: the CPU backend keeps a pool of lanes per thread, refilled with new pixels as
//! rays finish, and calls [`RayLoop::step`] and [`RayLoop::shade`] itself
//! ([`crate::cpu::march_pass`]); [`crate::march::march_ray`] marches one lane with single-point
//! queries ([`PointFields`]), and a reference render over arbitrary closures (the mesh tracer's
//! `march_reference`) does the same per pixel, both through [`RayLoop::march`]. The lanes belong
//! to the caller, not to the loop, so a lane may join or leave between steps.
//!
//! `shaders/march.wgsl` is the same loop for one lane per invocation, with shading folded in.

use glam::Vec3;
use nif_core::{QueryScratch, Scene};

use crate::march::{
    BACKGROUND, LocalBound, MarchParams, RayState, RayStatus, SHADE_QUERIES, Step, gradient_points,
    shade, sphere_interval,
};

/// Evaluates a scene's two fields at batches of normalised points: the only thing the ray loop
/// needs of a scene.
pub trait FieldEval {
    /// Normalised signed distances at `points`, into `out` (of the same length).
    fn sdfs(&mut self, points: &[[f32; 3]], out: &mut [f32]);
    /// Normalised values at `points`, into `out` (of the same length).
    fn values(&mut self, points: &[[f32; 3]], out: &mut [f32]);
    /// The local slope bound at normalised point `p` for the adaptive step (no query): none
    /// unless the evaluator knows the scene's bricks.
    fn local_bound(&self, p: Vec3) -> LocalBound {
        let _ = p;
        LocalBound::NONE
    }
}

/// A [`Scene`] with its query scratch: batched evaluation ([`Scene::sdfs`], [`Scene::values`]),
/// as the CPU backend uses it. Make one per thread.
#[derive(Clone, Debug)]
pub struct SceneFields<'a> {
    /// The scene evaluated.
    pub scene: &'a Scene,
    /// Working memory of its networks.
    pub scratch: QueryScratch,
    /// Each brick's [`LocalBound::relative`] and the bricks' side, when the scene has bricks:
    /// [`LocalBound::of`] once per brick, not once per value query.
    bounds: Option<(Vec<f32>, f32)>,
}

impl<'a> SceneFields<'a> {
    /// The scene's fields with fresh scratch sized for its networks.
    pub fn new(scene: &'a Scene) -> Self {
        let bounds = scene.bricks.as_ref().map(|b| {
            let relative = b.reach().iter();
            let relative = relative.map(|&r| LocalBound::relative_reach(r, scene.lipschitz));
            (relative.collect(), b.side())
        });
        Self {
            scene,
            scratch: QueryScratch::new(scene),
            bounds,
        }
    }
}

impl FieldEval for SceneFields<'_> {
    fn sdfs(&mut self, points: &[[f32; 3]], out: &mut [f32]) {
        self.scene.sdfs(points, out, &mut self.scratch);
    }

    fn values(&mut self, points: &[[f32; 3]], out: &mut [f32]) {
        self.scene.values(points, out, &mut self.scratch);
    }

    #[inline]
    fn local_bound(&self, p: Vec3) -> LocalBound {
        match (&self.bounds, &self.scene.bricks) {
            (Some((relative, side)), Some(b)) => LocalBound {
                relative: relative[b.brick_of(p)],
                side: *side,
            },
            _ => LocalBound::NONE,
        }
    }
}

/// Two per-point functions of a normalised point, the SDF and the value field, evaluated one
/// point at a time: a scene's single-point queries ([`Scene::sdf_at`], [`Scene::value_at`]) or
/// any stand-in (a trilinear interpolant of source data, a mesh's distance).
#[derive(Clone, Copy, Debug)]
pub struct PointFields<S, V> {
    /// The normalised signed distance at a point.
    pub sdf: S,
    /// The normalised value at a point.
    pub value: V,
}

impl<S, V> FieldEval for PointFields<S, V>
where
    S: FnMut(Vec3) -> f32,
    V: FnMut(Vec3) -> f32,
{
    fn sdfs(&mut self, points: &[[f32; 3]], out: &mut [f32]) {
        for (o, p) in out.iter_mut().zip(points) {
            *o = (self.sdf)(Vec3::from(*p));
        }
    }

    fn values(&mut self, points: &[[f32; 3]], out: &mut [f32]) {
        for (o, p) in out.iter_mut().zip(points) {
            *o = (self.value)(Vec3::from(*p));
        }
    }
}

impl<S, V> PointFields<S, V> {
    /// The same fields with local slope bounds `bound(p)` for the adaptive step (a scene's:
    /// `|p| LocalBound::of(scene, p)`).
    pub fn with_bounds<B: Fn(Vec3) -> LocalBound>(self, bound: B) -> WithBounds<Self, B> {
        WithBounds {
            fields: self,
            bound,
        }
    }
}

/// Fields with local slope bounds added ([`PointFields::with_bounds`]).
#[derive(Clone, Copy, Debug)]
pub struct WithBounds<F, B> {
    /// The fields.
    pub fields: F,
    /// The local bound at a normalised point.
    pub bound: B,
}

impl<F: FieldEval, B: Fn(Vec3) -> LocalBound> FieldEval for WithBounds<F, B> {
    fn sdfs(&mut self, points: &[[f32; 3]], out: &mut [f32]) {
        self.fields.sdfs(points, out);
    }

    fn values(&mut self, points: &[[f32; 3]], out: &mut [f32]) {
        self.fields.values(points, out);
    }

    fn local_bound(&self, p: Vec3) -> LocalBound {
        (self.bound)(p)
    }
}

/// What one ray leaves: its final state, its colour and what shading cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelResult {
    /// The ray's final state.
    pub ray: RayState,
    /// Shaded colour (background for misses, or when not shading).
    pub color: [u8; 4],
    /// Value queries spent on shading.
    pub shade_queries: u32,
}

impl PixelResult {
    /// A pixel whose ray misses the bounding sphere.
    pub fn missed() -> Self {
        Self {
            ray: RayState::missed(),
            color: BACKGROUND,
            shade_queries: 0,
        }
    }

    /// The hit depth, +∞ for a miss: what [`crate::Frame::depth`] holds.
    pub fn depth(&self) -> f32 {
        shown_depth(&self.ray)
    }

    /// Value queries of the pixel: marching plus shading.
    pub fn value_queries(&self) -> u32 {
        self.ray.value_queries + self.shade_queries
    }
}

/// A ray's hit depth, +∞ for a miss ([`PixelResult::depth`], [`Lane::depth`]).
#[inline]
fn shown_depth(ray: &RayState) -> f32 {
    if ray.status == RayStatus::Hit {
        ray.t_hit
    } else {
        f32::INFINITY
    }
}

impl AsRef<RayState> for PixelResult {
    fn as_ref(&self) -> &RayState {
        &self.ray
    }
}

/// One ray of the loop: where it comes from, its state, and (once shaded) its colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lane {
    /// The caller's index of this ray (a pixel); the loop does not read it.
    pub pixel: usize,
    /// The ray's origin (the eye).
    pub origin: Vec3,
    /// The ray's unit direction.
    pub dir: Vec3,
    /// The contract's per-ray state.
    pub ray: RayState,
    /// Shaded colour; [`BACKGROUND`] until a hit is shaded.
    pub color: [u8; 4],
    /// Value queries spent on shading (0 until shaded).
    pub shade_queries: u32,
}

impl Lane {
    /// The ray `origin + t·dir` of pixel `pixel`, starting at its sphere entry or at the depth
    /// `handed` down by the cascade, whichever is further (−∞: none), clipped to the domain's
    /// box where `params` ask ([`RayState::start`]); a ray that misses the unit sphere is
    /// finished before it starts.
    pub fn new(params: &MarchParams, pixel: usize, origin: Vec3, dir: Vec3, handed: f32) -> Self {
        match sphere_interval(origin, dir) {
            None => Self::with_ray(pixel, origin, dir, RayState::missed()),
            Some(interval) => Self::entering(params, pixel, origin, dir, interval, handed),
        }
    }

    /// [`Self::new`] for a ray already known to enter the sphere over `(t0, t1)`
    /// ([`sphere_interval`]'s `Some`).
    pub fn entering(
        params: &MarchParams,
        pixel: usize,
        origin: Vec3,
        dir: Vec3,
        interval: (f32, f32),
        handed: f32,
    ) -> Self {
        let ray = RayState::start(params, origin, dir, interval, handed);
        Self::with_ray(pixel, origin, dir, ray)
    }

    /// A lane with an explicit state (e.g. a march over `[t_start, t_exit]`).
    pub fn with_ray(pixel: usize, origin: Vec3, dir: Vec3, ray: RayState) -> Self {
        Self {
            pixel,
            origin,
            dir,
            ray,
            color: BACKGROUND,
            shade_queries: 0,
        }
    }

    /// The point at depth `t` along the ray.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + t * self.dir
    }

    /// Whether the lane is a hit that has not been shaded yet.
    #[inline]
    fn needs_shading(&self) -> bool {
        self.ray.status == RayStatus::Hit && self.shade_queries == 0
    }

    /// The hit depth, +∞ for a miss ([`PixelResult::depth`] of [`Self::result`]).
    #[inline]
    pub fn depth(&self) -> f32 {
        shown_depth(&self.ray)
    }

    /// Value queries of the lane: marching plus shading ([`PixelResult::value_queries`]).
    #[inline]
    pub fn value_queries(&self) -> u32 {
        self.ray.value_queries + self.shade_queries
    }

    /// What the lane leaves for its pixel.
    pub fn result(&self) -> PixelResult {
        PixelResult {
            ray: self.ray,
            color: self.color,
            shade_queries: self.shade_queries,
        }
    }
}

/// The ray loop's working memory (the batches it gathers); make one per thread and reuse it.
#[derive(Clone, Debug, Default)]
pub struct RayLoop {
    pts: Vec<[f32; 3]>,
    who: Vec<usize>,
    out: Vec<f32>,
    vpts: Vec<[f32; 3]>,
    vwho: Vec<usize>,
    vout: Vec<f32>,
    /// Lanes refining a hit this step (a value query only).
    rwho: Vec<usize>,
}

impl RayLoop {
    /// A loop with empty batches (they grow to the largest set of lanes seen).
    pub fn new() -> Self {
        Self::default()
    }

    /// One step of every lane still marching: one SDF batch over their current points (those
    /// not known to lie inside, [`Step::Sdf`]), then one value batch over those inside the
    /// domain and those refining a hit
    /// ([`RayState::refining`]). Returns how many lanes took the step or refined
    /// (0: every lane is finished; a lane that just left the sphere or ran out of steps becomes a
    /// miss here without a query).
    pub fn step<F: FieldEval + ?Sized>(
        &mut self,
        fields: &mut F,
        params: &MarchParams,
        lanes: &mut [Lane],
    ) -> usize {
        self.pts.clear();
        self.who.clear();
        self.rwho.clear();
        self.vpts.clear();
        self.vwho.clear();
        for (k, lane) in lanes.iter_mut().enumerate() {
            match lane.ray.begin_step(params) {
                Some(Step::Sdf(t)) => {
                    self.pts.push(lane.at(t).to_array());
                    self.who.push(k);
                }
                // Known inside: straight to the value batch.
                Some(Step::Inside(t)) => {
                    self.vpts.push(lane.at(t).to_array());
                    self.vwho.push(k);
                }
                None if lane.ray.refining() => self.rwho.push(k),
                None => {}
            }
        }
        let stepped = self.who.len() + self.vwho.len();
        if stepped == 0 && self.rwho.is_empty() {
            return 0;
        }
        self.out.resize(self.pts.len(), 0.0);
        if !self.pts.is_empty() {
            fields.sdfs(&self.pts, &mut self.out);
        }
        for (j, &k) in self.who.iter().enumerate() {
            if lanes[k].ray.on_sdf(self.out[j], params) {
                let mut p = self.pts[j];
                if lanes[k].ray.rescue
                    && let Some(wall) = params.wall_box
                {
                    // An outside sample's rescue value, at the box's nearest point.
                    (p, lanes[k].ray.rescue_gap) = wall.nearest(p);
                }
                self.vpts.push(p);
                self.vwho.push(k);
            }
        }
        // Refining lanes share the value batch: their query is a value at the interpolated hit.
        let marching = self.vpts.len();
        for &k in &self.rwho {
            let lane = &lanes[k];
            self.vpts.push(lane.at(lane.ray.t_hit).to_array());
        }
        self.vout.resize(self.vpts.len(), 0.0);
        fields.values(&self.vpts, &mut self.vout);
        for (j, &k) in self.vwho.iter().enumerate() {
            let local = fields.local_bound(Vec3::from(self.vpts[j]));
            lanes[k].ray.on_value(self.vout[j], local, params);
        }
        for (j, &k) in self.rwho.iter().enumerate() {
            lanes[k]
                .ray
                .on_refine_value(self.vout[marching + j], params);
        }
        stepped + self.rwho.len()
    }

    /// Shades every hit lane not shaded yet: [`SHADE_QUERIES`] central-difference value samples
    /// at step δ around its hit point ([`gradient_points`]), all lanes in one batch, then
    /// [`shade`]. Lanes still marching are left alone.
    pub fn shade<F: FieldEval + ?Sized>(
        &mut self,
        fields: &mut F,
        params: &MarchParams,
        lanes: &mut [Lane],
    ) {
        self.vpts.clear();
        for lane in lanes.iter() {
            if lane.needs_shading() {
                let p = lane.at(lane.ray.t_hit);
                self.vpts
                    .extend(gradient_points(p, params.delta).map(|v| v.to_array()));
            }
        }
        if self.vpts.is_empty() {
            return;
        }
        self.vout.resize(self.vpts.len(), 0.0);
        fields.values(&self.vpts, &mut self.vout);
        let mut next = 0;
        for lane in lanes.iter_mut() {
            if lane.needs_shading() {
                let s = SHADE_QUERIES as usize;
                let g: [f32; 6] = std::array::from_fn(|k| self.vout[next * s + k]);
                lane.color = shade(g, lane.dir);
                lane.shade_queries = SHADE_QUERIES;
                next += 1;
            }
        }
    }

    /// Marches every lane to its end ([`Self::step`] until none is left), then shades the hits
    /// when `shade` is set.
    pub fn march<F: FieldEval + ?Sized>(
        &mut self,
        fields: &mut F,
        params: &MarchParams,
        lanes: &mut [Lane],
        shade: bool,
    ) {
        while self.step(fields, params, lanes) > 0 {}
        if shade {
            self.shade(fields, params, lanes);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::{MarchMode, RenderSettings};

    /// Lanes marched together end exactly as lanes marched alone, and a per-point evaluator of a
    /// scene gives the batched one's answers on an analytic scene.
    #[test]
    fn batching_does_not_change_a_lane() {
        let scene = Scene::tangle();
        let params = MarchParams::new(&scene, &RenderSettings::mode(MarchMode::Adaptive)).unwrap();
        let eye = Vec3::new(0.3, 0.4, 2.8);
        let lanes: Vec<Lane> = (0..40)
            .map(|i| {
                let d = (Vec3::new(i as f32 * 0.01 - 0.2, 0.05, 0.0) - eye).normalize();
                Lane::new(&params, i, eye, d, f32::NEG_INFINITY)
            })
            .collect();
        let mut together = lanes.clone();
        let mut fields = SceneFields::new(&scene);
        RayLoop::new().march(&mut fields, &params, &mut together, true);
        assert!(together.iter().any(|l| l.ray.status == RayStatus::Hit));
        for (lane, want) in lanes.iter().zip(&together) {
            let mut alone = [*lane];
            let mut point = PointFields {
                sdf: |p| scene.sdf_at(p),
                value: |p| scene.value_at(p),
            }
            .with_bounds(|p| LocalBound::of(&scene, p));
            RayLoop::new().march(&mut point, &params, &mut alone, true);
            assert_eq!(alone[0], *want, "lane {}", lane.pixel);
        }
    }

    #[test]
    fn shading_costs_six_queries_once() {
        let scene = Scene::tangle();
        let params = MarchParams::new(&scene, &RenderSettings::default()).unwrap();
        let cam = nif_core::Camera::orbit(30.0, 20.0, 3.0, 16, 16);
        let basis = cam.basis();
        let mut lanes: Vec<Lane> = (0..256)
            .map(|i| {
                let dir = cam.ray_dir(&basis, (i % 16) as f32 + 0.5, (i / 16) as f32 + 0.5);
                Lane::new(&params, i, cam.eye, dir, f32::NEG_INFINITY)
            })
            .collect();
        let mut fields = SceneFields::new(&scene);
        let mut rl = RayLoop::new();
        rl.march(&mut fields, &params, &mut lanes, true);
        assert!(lanes.iter().any(|l| l.ray.status == RayStatus::Hit));
        for l in &lanes {
            let hit = l.ray.status == RayStatus::Hit;
            assert_eq!(l.shade_queries, if hit { SHADE_QUERIES } else { 0 });
            assert_eq!(l.color == BACKGROUND, !hit);
        }
        let before = lanes.clone();
        rl.shade(&mut fields, &params, &mut lanes);
        assert_eq!(lanes, before);
    }

    /// On an exact SDF (the tangle's cube) the inside skip moves no sample: every lane takes
    /// the same value queries at the same points, in the same order, and ends the same, while
    /// it queries the SDF less (from outside the cube and from a camera inside it).
    #[test]
    fn the_inside_skip_moves_no_value_sample_of_an_exact_sdf() {
        let scene = Scene::tangle();
        let mut exits = 0;
        for (eye_angle, distance) in [(30.0, 3.0), (-40.0, 0.9)] {
            let cam = nif_core::Camera::orbit(eye_angle, 20.0, distance, 24, 24);
            let basis = cam.basis();
            for mode in [MarchMode::Baseline, MarchMode::Adaptive] {
                // The box sphere traced, not clipped: the skip's own samples are the test.
                let settings = RenderSettings {
                    box_clip: crate::settings::BoxClip::Off,
                    ..RenderSettings::mode(mode)
                };
                let on = MarchParams::new(&scene, &settings).unwrap();
                let off = MarchParams {
                    inside_skip: false,
                    ..on
                };
                let (mut sdf_on, mut sdf_off, mut skipped) = (0, 0, 0);
                for i in 0..24 * 24 {
                    let dir = cam.ray_dir(&basis, (i % 24) as f32 + 0.5, (i / 24) as f32 + 0.5);
                    let lane = Lane::new(&on, i, cam.eye, dir, f32::NEG_INFINITY);
                    let run = |params: &MarchParams| {
                        let (mut values, mut sdfs) = (Vec::new(), 0);
                        let mut fields = PointFields {
                            sdf: |p: Vec3| {
                                sdfs += 1;
                                scene.sdf_at(p)
                            },
                            value: |p: Vec3| {
                                values.push(p);
                                scene.value_at(p)
                            },
                        };
                        let mut lanes = [lane];
                        RayLoop::new().march(&mut fields, params, &mut lanes, true);
                        (lanes[0], values, sdfs)
                    };
                    let (a, va, sa) = run(&on);
                    let (b, vb, sb) = run(&off);
                    assert_eq!(va, vb, "pixel {i}");
                    assert_eq!(
                        (a.ray.status, a.ray.t_hit, a.color, a.ray.value_queries),
                        (b.ray.status, b.ray.t_hit, b.color, b.ray.value_queries),
                        "pixel {i}"
                    );
                    assert_eq!(a.ray.steps, sa);
                    assert!(sa <= sb, "pixel {i}: {sa} SDF queries against {sb}");
                    (sdf_on, sdf_off, skipped) =
                        (sdf_on + sa, sdf_off + sb, skipped + a.ray.skipped);
                    exits += u32::from(a.ray.steps + a.ray.skipped > b.ray.steps);
                }
                assert!(
                    skipped > 0 && sdf_on < sdf_off,
                    "{mode:?}: {sdf_on} against {sdf_off}"
                );
            }
        }
        // Rays that left the cube after a skipped sample queried it at the wall first.
        assert!(exits > 0);
    }
}
