//! The level-of-detail cascade (`docs/DESIGN.md`, Eq. 4 and Fig. 5), written once: the pass plan and
//! the hand-down between passes. Three drivers use it: the CPU backend runs it
//! ([`LodCascade::run`]), the wgpu frame planner turns its passes into dispatches (the hand-down
//! is `shaders/lod.wgsl`, a port of [`LodCascade::handed_depth`] and
//! [`LodCascade::upscale_min_pool`]), and the stability suite runs it with another
//! [`MissHandDown`] policy.
//!
//! K passes at 1/2^(K−1), …, 1/2, 1 of the resolution (one pass without the cascade). Each pass
//! leaves per ray the furthest depth it reached and the backward-difference slope of f at its
//! last sample. Before a finer pass reuses them the depths are retracted
//! ([`LodCascade::retract_depth`]), never below what the coarse ray was handed itself, then
//! upscaled ×2 nearest-neighbour and min-pooled with a 3×3 cross
//! ([`LodCascade::upscale_min_pool`]); the finer rays start there, never before their own sphere
//! entry.
//!
//! **Never worse than no cascade** (step 8, item 3). Where the hand-down saves little (rough
//! fields, whose retraction pulls the start back to the sphere entry; the adaptive step, which
//! already skips what the cascade would), the coarse passes are pure cost: up to a third more
//! rays. So once per frame, after the coarsest pass (the [`LodCascade::decision_level`]), the
//! cascade predicts what the rest of it would cost ([`LodCascade::predicted_ratio`]). Pass 0
//! marched from the sphere entry, as a frame without the cascade does, so its rays' queries are
//! the price of marching without it; and each of its rays tells how far back its hand-down to
//! pass j would start ([`LodCascade::handed_depth`] at pass j − 1's pixel angle; pass 0's cross
//! minimum, weighted 2^−j, for the min-pool), from where a finer ray marches to the crossing (a
//! hit) or its last inside sample (a miss) at about two queries per step, `gap/δ` fixed steps or
//! about `(L/|slope|)·ln(1 + gap/δ)` adaptive ones, never more than the ray took from the entry.
//! Under [`Retraction::History`] a pass-j ray is predicted instead to walk what its pass-0
//! ancestor walked after its cover at pass j − 1's angle last grew (the ray's own cover, then
//! its probes: [`RayState::probes`]).
//! If the finer passes would cost at least [`FALL_BACK_RATIO`] of the last pass at pass 0's rate,
//! the coarse passes are skipped and the last pass marches from the sphere entry: the frame then
//! costs at most pass 0 (1/64 of the rays at K = 4) more than no cascade. The prediction is
//! checked against the measured costs by `examples/cascade_decision.rs` (BENCHMARKS.md). The frame
//! reports a fall-back ([`crate::FrameStats::fell_back`]); on the GPU it costs one read-back of
//! pass 0 between the passes.

use nif_core::Camera;
use serde::Serialize;

use crate::march::{MarchParams, PROBES, RayState, RayStatus};
use crate::settings::{RenderSettings, Retraction};

/// What a coarse ray that missed hands down to the finer passes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize)]
pub enum MissHandDown {
    /// The contract: its reached depth (the sphere exit, or where it gave up), retracted, when it
    /// measured a slope on the way.
    #[default]
    Contract,
    /// Only what it was handed itself (−∞ at the coarsest pass): a miss teaches nothing about
    /// where a neighbour's surface is. Measured by the stability suite; CPU only.
    Handed,
}

/// [`LodCascade::falls_back`] goes on with the cascade only where its prediction
/// ([`LodCascade::predicted_ratio`]) is below this: the prediction is optimistic on average
/// (measured 0.08 below the true ratio, more at small frames), so it must promise some saving.
/// Chosen on 84 frames of `examples/cascade_decision.rs` (the tangle, a Gaussian bump, the
/// hydrogen, disk_out_ref and a synthetic 128³ grid's networks; fixed and adaptive steps; 48×40
/// to 192×160): 77 decisions right, the 7 wrong ones costing 6.8 % of a frame on average
/// (BENCHMARKS.md, "The cascade's fall-back").
pub const FALL_BACK_RATIO: f64 = 0.92;

/// One pass of the cascade.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CascadePass {
    /// Index of the pass, 0 the coarsest.
    pub level: usize,
    /// Pass width in pixels.
    pub width: u32,
    /// Pass height in pixels.
    pub height: u32,
    /// Full-resolution pixels per pass pixel, 2^(K−1−level): pass pixel `(x, y)`'s ray goes
    /// through full-resolution position `((x + ½)·scale, (y + ½)·scale)`.
    pub scale: f32,
    /// The angular size of one pass pixel (the `p` of the retraction).
    pub pixel_angle: f32,
    /// Index of this pass's first pixel among the pixels of every pass, coarsest first (where
    /// the wgpu backend keeps its records).
    pub first_pixel: u64,
    /// Whether this is the last (full-resolution) pass, the one that is shaded.
    pub last: bool,
}

impl CascadePass {
    /// Pixels of the pass.
    pub fn pixels(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }
}

/// The pass plan of one frame and how each pass hands its depths down to the next.
#[derive(Clone, Debug, PartialEq)]
pub struct LodCascade {
    passes: Vec<CascadePass>,
    retraction: Retraction,
    miss: MissHandDown,
}

/// What a pass of [`LodCascade::run_marched`] keeps of its pixels (row-major, one per pixel).
#[derive(Clone, Debug, PartialEq)]
pub enum Marched<T> {
    /// Every ray's result.
    Rays(Vec<T>),
    /// Only each ray's [`LodCascade::handed_depth`]: a pass before the last whose rays the
    /// cascade does not read ([`LodCascade::needs_rays`]).
    Handed(Vec<f32>),
}

impl LodCascade {
    /// The cascade of a `camera`-sized frame under `settings`: [`RenderSettings::passes`] passes
    /// (one without LoD), the retraction asked for, the contract's [`MissHandDown`].
    pub fn new(camera: &Camera, settings: &RenderSettings) -> Self {
        let sizes = Self::pass_sizes(camera.width, camera.height, settings.passes());
        let n = sizes.len();
        let mut first_pixel = 0;
        let passes = sizes
            .into_iter()
            .enumerate()
            .map(|(level, (width, height))| {
                // At most 8 levels pass `RenderSettings::validate`; the clamp only keeps an
                // unvalidated request from overflowing the shift.
                let scale = (1u64 << (n - 1 - level).min(63)) as f32;
                let pass = CascadePass {
                    level,
                    width,
                    height,
                    scale,
                    pixel_angle: camera.pixel_angle() * scale,
                    first_pixel,
                    last: level + 1 == n,
                };
                first_pixel += pass.pixels();
                pass
            })
            .collect();
        Self {
            passes,
            retraction: settings.retraction,
            miss: MissHandDown::Contract,
        }
    }

    /// The same cascade with another policy for what a coarse miss hands down.
    pub fn with_miss_hand_down(mut self, miss: MissHandDown) -> Self {
        self.miss = miss;
        self
    }

    /// The passes, coarsest first; the last is at full resolution.
    pub fn passes(&self) -> &[CascadePass] {
        &self.passes
    }

    /// The last (full-resolution) pass.
    pub fn last(&self) -> &CascadePass {
        // `new` always plans at least one pass.
        &self.passes[self.passes.len() - 1]
    }

    /// The pass after `pass`, the one it hands down to (`None` for the last).
    pub fn finer(&self, pass: &CascadePass) -> Option<&CascadePass> {
        self.passes.get(pass.level + 1)
    }

    /// Pixels over every pass.
    pub fn total_pixels(&self) -> u64 {
        self.passes.iter().map(CascadePass::pixels).sum()
    }

    /// The pass after which the cascade decides whether to go on ([`Self::falls_back`]): the
    /// coarsest, when a finer one follows; `None` without the cascade.
    pub fn decision_level(&self) -> Option<usize> {
        (self.passes.len() >= 2).then_some(0)
    }

    /// Whether the cascade gives up after its coarsest pass, whose rays (row-major, one per
    /// pixel, marched from the sphere entry) are `coarse`: when the finer passes would cost, at
    /// the rates their hand-downs predict (the module docs), at least [`FALL_BACK_RATIO`] of
    /// what the last pass costs at pass 0's rate. Marching queries only (shading is the same
    /// either way).
    pub fn falls_back(&self, coarse: &[RayState], params: &MarchParams) -> bool {
        self.predicted_ratio(coarse, params)
            .is_some_and(|r| r >= FALL_BACK_RATIO)
    }

    /// What [`Self::falls_back`] weighs: the predicted cost of the passes after the coarsest
    /// (its rays `coarse`) over the cost of the last pass marched from the sphere entry at
    /// pass 0's rate; `None` without a decision or rays.
    pub fn predicted_ratio(&self, coarse: &[RayState], params: &MarchParams) -> Option<f64> {
        if self.decision_level().is_none() || coarse.is_empty() {
            return None;
        }
        let queries = |r: &RayState| f64::from(r.steps) + f64::from(r.value_queries);
        // Under `BoxClip::Shown` the last pass is clipped to the box: its rays take about the
        // value queries that the coarsest pass's sphere-traced rays took, and none of their SDF
        // queries. So the last pass's share of a ray's estimate, and the price without the
        // cascade, count the value share only.
        let clip_last = params.clip_box.is_some() && !params.clip_all;
        let share = |r: &RayState, to_last: bool| {
            let q = queries(r);
            if clip_last && to_last && q > 0.0 {
                f64::from(r.value_queries) / q
            } else {
                1.0
            }
        };
        let without: f64 = coarse.iter().map(|r| queries(r) * share(r, true)).sum();
        let first = &self.passes[0];
        let estimate = |r: &RayState, start: f32| -> f64 {
            let q = queries(r);
            if !start.is_finite() {
                return q;
            }
            // Inside the domain the finer ray marches from its start to the crossing (a hit)
            // or to the last inside sample (a miss, which then sphere-traces out at a few
            // queries).
            let end = if r.status == RayStatus::Hit {
                r.reached()
            } else {
                r.prev_t
            };
            let gap = (end - start).max(0.0) / params.delta;
            q.min(2.0 * Self::steps_over(gap, r.slope, params) + 2.0)
        };
        if self.retraction == Retraction::History {
            // A history hands a finer ray the depth its parent covered, from where it walks
            // what its parent walked after the cover last grew. The coarsest rays probed the
            // covers of the finer passes' pixel angles too ([`RayState::probes`]); a pass
            // after the third takes the finest probe, the cover of a wider tube than its
            // parent's (it covers less: the estimate errs on the dear side). Measured, not
            // modelled: the walk along a wall or a rough field is what a model of the steps
            // to a crossing misses.
            let with: f64 = self.passes[1..]
                .iter()
                .map(|to| {
                    let at = |r: &RayState| match to.level {
                        1 => r.cover.covered_at,
                        2 => r.probes[0].covered_at,
                        _ => r.probes[PROBES - 1].covered_at,
                    };
                    let per_ray: f64 = coarse
                        .iter()
                        .map(|r| {
                            let q = queries(r);
                            if r.status != RayStatus::Hit && self.miss != MissHandDown::Contract {
                                // A miss that hands down nothing: its finer rays walk it all.
                                return q;
                            }
                            q.min(q - f64::from(at(r).min(r.steps + r.value_queries)) + 2.0)
                                * share(r, to.last)
                        })
                        .sum();
                    per_ray * to.pixels() as f64
                })
                .sum();
            return Some(with / (without * self.last().pixels() as f64).max(f64::MIN_POSITIVE));
        }
        let (mut handed, mut pooled) = (Vec::new(), Vec::new());
        let mut with = 0.0;
        for pair in self.passes.windows(2) {
            let (from, to) = (&pair[0], &pair[1]);
            handed.clear();
            handed.extend(
                coarse
                    .iter()
                    .map(|r| self.handed_depth(r, from.pixel_angle, params)),
            );
            // A finer ray starts at the earliest hand-down of its cross: near an edge of the
            // depth image that is a neighbour's. Pass 0's neighbours lie 2^level of pass
            // `to`'s pixels apart, so the pooled estimate counts with weight 2^−level.
            Self::cross_min(&handed, first.width, first.height, &mut pooled);
            let w = 0.5f64.powi(to.level as i32);
            let per_ray: f64 = coarse
                .iter()
                .zip(handed.iter().zip(&pooled))
                .map(|(r, (&own, &pool))| {
                    let e = estimate(r, own);
                    (e + w * (estimate(r, pool) - e)) * share(r, to.last)
                })
                .sum();
            with += per_ray * to.pixels() as f64;
        }
        Some(with / (without * self.last().pixels() as f64).max(f64::MIN_POSITIVE))
    }

    /// The inside steps a ray takes over `gap` δ before a crossing where f's slope along it
    /// is `slope`: `gap` fixed steps, or with adaptive steps `max(δ, |r|/L)`, which shrink
    /// geometrically as |r| ≈ |slope|·(distance left) falls, about `(L/|slope|)·ln(1 + gap)`
    /// (never more than `gap`).
    fn steps_over(gap: f32, slope: f32, params: &MarchParams) -> f64 {
        let gap = f64::from(gap);
        let g = f64::from(slope.abs());
        if !params.adaptive || g.is_nan() || g <= 0.0 || params.lipschitz <= 0.0 {
            return gap;
        }
        let ratio = f64::from(params.lipschitz) / g;
        gap.min(ratio.max(1.0) * gap.ln_1p())
    }

    /// The passes a frame runs: every pass, or, when it fell back, the passes up to the decision
    /// and the last.
    pub fn passes_run(&self, fell_back: bool) -> impl Iterator<Item = &CascadePass> {
        let k = self.decision_level().filter(|_| fell_back);
        self.passes
            .iter()
            .filter(move |p| k.is_none_or(|k| p.level <= k || p.last))
    }

    /// The retraction in use.
    pub fn retraction(&self) -> Retraction {
        self.retraction
    }

    /// What a coarse miss hands down.
    pub fn miss_hand_down(&self) -> MissHandDown {
        self.miss
    }

    /// Resolutions of the cascade's passes, coarsest first: the full size halved K − 1 times,
    /// rounding up, so every fine pixel has a coarse parent at `(x/2, y/2)`.
    pub fn pass_sizes(width: u32, height: u32, passes: u32) -> Vec<(u32, u32)> {
        let mut sizes = vec![(width, height)];
        for _ in 1..passes {
            let &(w, h) = sizes.last().unwrap_or(&(width, height));
            sizes.push((w.div_ceil(2), h.div_ceil(2)));
        }
        sizes.reverse();
        sizes
    }

    /// Pulls a coarse ray's reached depth `d` back before finer rays reuse it (`docs/DESIGN.md`, Eq. 4):
    /// `d − δ − L·d·p / (2|slope|)` (derived) or `d − δ − d·p·L·δ / (2|slope|)` (literal), where
    /// `p` is the coarse pixel's angular size. A vanishing slope, or a ray that reached nothing,
    /// returns −∞: "start from your own sphere entry".
    #[inline]
    pub fn retract_depth(
        d: f32,
        slope: f32,
        pixel_angle: f32,
        params: &MarchParams,
        kind: Retraction,
    ) -> f32 {
        let g = slope.abs();
        // `g.is_nan()` too: a NaN slope must not pull a start depth anywhere.
        if !d.is_finite() || g.is_nan() || g <= 1e-6 {
            return f32::NEG_INFINITY;
        }
        let back = match kind {
            // A history hands down what it covered ([`Self::handed_depth`]); asked to retract,
            // it retracts as the derived form.
            Retraction::Derived | Retraction::History => {
                params.lipschitz * d * pixel_angle / (2.0 * g)
            }
            Retraction::Literal => d * pixel_angle * params.lipschitz * params.delta / (2.0 * g),
        };
        d - params.delta - back
    }

    /// The depth one coarse ray of a pass with pixels `pixel_angle` wide hands down, before the
    /// upscale: its reached depth retracted (a miss under [`MissHandDown::Handed`]: nothing),
    /// and never less than what it was handed itself. A ray that missed the sphere reached −∞
    /// and hands down nothing; one that learnt nothing new (no slope) passes on the depth it
    /// was handed, still a safe start.
    #[inline]
    pub fn handed_depth(&self, ray: &RayState, pixel_angle: f32, params: &MarchParams) -> f32 {
        let own = if ray.status != RayStatus::Hit && self.miss != MissHandDown::Contract {
            f32::NEG_INFINITY
        } else if self.retraction == Retraction::History {
            // Never past the ray's last sample: an outside ball's reach beyond it is the
            // domain network's κ·s, trusted along the ray, not across it.
            if ray.cover.covered == f32::INFINITY {
                // A clipped ray's cover crossed the far wall of its tube's box: no finer
                // ray through it meets the domain again.
                f32::INFINITY
            } else {
                ray.cover.covered.min(ray.reached() - params.delta)
            }
        } else {
            Self::retract_depth(
                ray.reached(),
                ray.slope,
                pixel_angle,
                params,
                self.retraction,
            )
        };
        own.max(ray.handed)
    }

    /// The minimum of `depths` (`w × h`, row-major) over each pixel's 3×3 cross (clamped at the
    /// edges), into `out`: [`Self::upscale_min_pool`]'s pooling without the upscale.
    fn cross_min(depths: &[f32], w: u32, h: u32, out: &mut Vec<f32>) {
        let (w, h) = (w as usize, h as usize);
        let at = |x: usize, y: usize| depths[y * w + x];
        out.clear();
        for y in 0..h {
            for x in 0..w {
                let m = at(x, y)
                    .min(at(x.saturating_sub(1), y))
                    .min(at((x + 1).min(w - 1), y))
                    .min(at(x, y.saturating_sub(1)))
                    .min(at(x, (y + 1).min(h - 1)));
                out.push(m);
            }
        }
    }

    /// Upscales a coarse depth image ×2 nearest-neighbour to `fw × fh` and min-pools it with a
    /// 3×3 cross (centre and its four neighbours, clamped at the edges), into `out`.
    pub fn upscale_min_pool(
        coarse: &[f32],
        cw: u32,
        ch: u32,
        fw: u32,
        fh: u32,
        out: &mut Vec<f32>,
    ) {
        debug_assert_eq!(coarse.len(), (cw * ch) as usize);
        let up = |x: i64, y: i64| {
            let x = x.clamp(0, fw as i64 - 1) as u32 / 2;
            let y = y.clamp(0, fh as i64 - 1) as u32 / 2;
            coarse[(y.min(ch - 1) * cw + x.min(cw - 1)) as usize]
        };
        out.clear();
        out.reserve((fw * fh) as usize);
        for y in 0..fh as i64 {
            for x in 0..fw as i64 {
                let m = up(x, y)
                    .min(up(x - 1, y))
                    .min(up(x + 1, y))
                    .min(up(x, y - 1))
                    .min(up(x, y + 1));
                out.push(m);
            }
        }
    }

    /// Hands the rays of finished pass `pass` (row-major, one per pixel) down to the next pass:
    /// [`Self::handed_depth`] per coarse pixel, then [`Self::upscale_min_pool`] to the finer
    /// pass's size, into `out` (the finer pass's start depths). Clears `out` for the last pass.
    pub fn hand_down<'a>(
        &self,
        pass: &CascadePass,
        rays: impl IntoIterator<Item = &'a RayState>,
        params: &MarchParams,
        out: &mut Vec<f32>,
    ) {
        let retracted: Vec<f32> = rays
            .into_iter()
            .map(|ray| self.handed_depth(ray, pass.pixel_angle, params))
            .collect();
        self.hand_down_depths(pass, &retracted, out);
    }

    /// Runs the cascade on the CPU: `march_pass(pass, start)` marches every ray of `pass`, row
    /// by row, from the depths handed down to it (`None` for the coarsest pass, and for the last
    /// pass of a frame that fell back: the sphere entry) and returns one result per pixel; each
    /// pass's results are handed down to the next. Returns the last pass's results and whether
    /// the frame fell back ([`Self::falls_back`]).
    pub fn run<T: AsRef<RayState>>(
        &self,
        params: &MarchParams,
        mut march_pass: impl FnMut(&CascadePass, Option<&[f32]>) -> Vec<T>,
    ) -> (Vec<T>, bool) {
        let (last, fell_back) =
            self.run_marched(params, |pass, start| Marched::Rays(march_pass(pass, start)));
        match last {
            Marched::Rays(r) => (r, fell_back),
            Marched::Handed(_) => unreachable!("the marcher returned rays"),
        }
    }

    /// [`Self::run`] with a marcher that may keep, of a pass that is neither the last nor the
    /// one the cascade decides on ([`Self::needs_rays`]), only each ray's
    /// [`Self::handed_depth`] ([`Marched::Handed`]) instead of its whole state.
    pub fn run_marched<T: AsRef<RayState>>(
        &self,
        params: &MarchParams,
        mut march_pass: impl FnMut(&CascadePass, Option<&[f32]>) -> Marched<T>,
    ) -> (Marched<T>, bool) {
        let mut start: Option<Vec<f32>> = None;
        for pass in &self.passes {
            let results = march_pass(pass, start.as_deref());
            if pass.last {
                return (results, false);
            }
            if Some(pass.level) == self.decision_level()
                && let Marched::Rays(results) = &results
            {
                let coarse: Vec<RayState> = results.iter().map(|r| *r.as_ref()).collect();
                if self.falls_back(&coarse, params) {
                    return (march_pass(self.last(), None), true);
                }
            }
            let mut next = start.take().unwrap_or_default();
            match &results {
                Marched::Rays(r) => {
                    self.hand_down(pass, r.iter().map(AsRef::as_ref), params, &mut next);
                }
                Marched::Handed(depths) => self.hand_down_depths(pass, depths, &mut next),
            }
            start = Some(next);
        }
        (Marched::Rays(Vec::new()), false)
    }

    /// Whether [`Self::run_marched`] reads the rays of `pass`, not only their hand-down depths:
    /// the pass it decides on; the last pass is the marcher's own.
    pub fn needs_rays(&self, pass: &CascadePass) -> bool {
        Some(pass.level) == self.decision_level()
    }

    /// [`Self::hand_down`] from the rays' [`Self::handed_depth`]s (`depths`, row-major).
    pub fn hand_down_depths(&self, pass: &CascadePass, depths: &[f32], out: &mut Vec<f32>) {
        let Some(fine) = self.finer(pass) else {
            out.clear();
            return;
        };
        Self::upscale_min_pool(
            depths,
            pass.width,
            pass.height,
            fine.width,
            fine.height,
            out,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_core::Scene;

    /// The default settings with the derived retraction, named.
    fn derived() -> RenderSettings {
        RenderSettings {
            retraction: Retraction::Derived,
            ..RenderSettings::default()
        }
    }

    /// The tangle's numbers and a 64² cascade of four passes, under the step history.
    fn history_cascade() -> (MarchParams, LodCascade) {
        // The tangle's box sphere traced in every pass (the clipped last pass has its own test).
        let settings = RenderSettings {
            retraction: Retraction::History,
            ..RenderSettings::default().unclipped()
        };
        let p = MarchParams::new(&Scene::tangle(), &settings).unwrap();
        let cam = Camera::orbit(30.0, 20.0, 3.0, 64, 64);
        (p, LodCascade::new(&cam, &settings))
    }

    /// A history hands down what its ray covered, never past its last sample, never below
    /// what it was handed; a ray that missed the sphere hands down nothing, and a miss under
    /// `MissHandDown::Handed` only what it was handed.
    #[test]
    fn a_history_hands_down_what_it_covered() {
        let (p, lod) = history_cascade();
        let mut ray = RayState::new(2.0, 3.0).with_handed(1.5);
        ray.t = 2.6;
        ray.status = RayStatus::Hit;
        ray.cover.covered = 2.3;
        assert_eq!(lod.handed_depth(&ray, 0.01, &p), 2.3);
        // The pixel angle does not enter: the ray covered at its own pass's angle.
        assert_eq!(lod.handed_depth(&ray, 0.5, &p), 2.3);
        ray.cover.covered = 2.7;
        assert_eq!(lod.handed_depth(&ray, 0.01, &p), 2.6 - p.delta);
        ray.cover.covered = 1.2;
        assert_eq!(lod.handed_depth(&ray, 0.01, &p), 1.5);
        let mut miss = ray;
        miss.status = RayStatus::Miss;
        miss.cover.covered = 2.4;
        assert_eq!(lod.handed_depth(&miss, 0.01, &p), 2.4);
        let handed = lod.clone().with_miss_hand_down(MissHandDown::Handed);
        assert_eq!(handed.handed_depth(&miss, 0.01, &p), 1.5);
        assert_eq!(
            lod.handed_depth(&RayState::missed(), 0.01, &p),
            f32::NEG_INFINITY
        );
    }

    /// With the last pass clipped to the box (`BoxClip::Shown`), the one-pass frame the cascade
    /// must beat takes only the value queries of the coarsest rays' walks, and so does the
    /// cascade's last pass: the same rays predict a dearer cascade, relative to it, than with
    /// the box traced, by the SDF share of their queries; with every pass clipped (`All`, no
    /// SDF query in any) the prediction is the traced one.
    #[test]
    fn a_clipped_last_pass_prices_the_cascade_by_its_value_queries() {
        let cam = Camera::orbit(30.0, 20.0, 3.0, 64, 64);
        let mut ray = RayState::new(2.0, 3.0);
        ray.status = RayStatus::Hit;
        (ray.steps, ray.value_queries) = (12, 8);
        ray.cover.covered_at = 14;
        ray.probes[0].covered_at = 14;
        ray.probes[1].covered_at = 14;
        let ratio = |clip: crate::settings::BoxClip| {
            let settings = RenderSettings {
                box_clip: clip,
                ..RenderSettings::default()
            };
            let p = MarchParams::new(&Scene::tangle(), &settings).unwrap();
            let lod = LodCascade::new(&cam, &settings);
            let n = lod.passes()[0].pixels() as usize;
            lod.predicted_ratio(&vec![ray; n], &p).unwrap()
        };
        use crate::settings::BoxClip;
        let (off, shown, all) = (
            ratio(BoxClip::Off),
            ratio(BoxClip::Shown),
            ratio(BoxClip::All),
        );
        assert!(shown > off, "{shown} vs {off}");
        assert!((all - off).abs() < 1e-12, "{all} vs {off}");
        // Each ray walks 8 queries after its covers, 2 of them handed on: the finer passes
        // cost 8 a ray traced, and the last (4× the rays of the one before) 8·8/20 clipped.
        let (q, left) = (20.0, 8.0);
        let passes = LodCascade::new(&cam, &RenderSettings::default());
        let px: Vec<f64> = passes.passes().iter().map(|p| p.pixels() as f64).collect();
        let last = *px.last().unwrap();
        let traced = left * px[1..].iter().sum::<f64>() / (q * last);
        assert!((off - traced).abs() < 1e-9, "{off} vs {traced}");
        let clipped =
            (left * px[1..px.len() - 1].iter().sum::<f64>() + left * 8.0 / q * last) / (8.0 * last);
        assert!((shown - clipped).abs() < 1e-9, "{shown} vs {clipped}");
    }

    /// Under the history the fall-back predicts each finer pass from what the coarsest rays
    /// walked after their cover, at the angle of the pass that hands down to it, last grew:
    /// rays that covered nothing predict the cascade's full price (the finer passes' rays
    /// over the last pass's: ≥ 1, a fall-back), rays whose covers end a step before their
    /// surfaces a cheap one; each pass reads its own probe.
    #[test]
    fn a_history_predicts_from_what_the_coarsest_rays_walked_after_their_covers() {
        let (p, lod) = history_cascade();
        assert_eq!(lod.passes().len(), 4);
        let mut ray = RayState::new(2.0, 3.0);
        ray.status = RayStatus::Hit;
        (ray.steps, ray.value_queries) = (12, 8);
        let ratio = |at: [u32; 3]| {
            let mut r = ray;
            r.cover.covered_at = at[0];
            r.probes[0].covered_at = at[1];
            r.probes[1].covered_at = at[2];
            let coarse = vec![r; lod.passes()[0].pixels() as usize];
            lod.predicted_ratio(&coarse, &p).unwrap()
        };
        let pixels = |l: usize| lod.passes()[l].pixels() as f64;
        let price = (pixels(1) + pixels(2) + pixels(3)) / pixels(3);
        assert!((ratio([0; 3]) - price).abs() < 1e-9);
        assert!(lod.falls_back(&vec![ray; pixels(0) as usize], &p));
        // Covers that end 2 queries before the end: each finer ray walks 4 of 20.
        let cheap = ratio([18; 3]);
        assert!((cheap - 4.0 / 20.0 * price).abs() < 1e-9, "{cheap}");
        // Pass j reads the cover of pass j − 1's angle: the own (pass 1), then the probes.
        let want = |e: [f64; 3]| {
            (e[0] * pixels(1) + e[1] * pixels(2) + e[2] * pixels(3)) / (20.0 * pixels(3))
        };
        assert!((ratio([18, 0, 0]) - want([4.0, 20.0, 20.0])).abs() < 1e-9);
        assert!((ratio([0, 18, 0]) - want([20.0, 4.0, 20.0])).abs() < 1e-9);
        assert!((ratio([0, 0, 18]) - want([20.0, 20.0, 4.0])).abs() < 1e-9);
        // Misses that hand down nothing (the stability suite's policy) are walked whole.
        let mut miss = ray;
        miss.status = RayStatus::Miss;
        miss.cover.covered_at = 18;
        miss.probes[0].covered_at = 18;
        miss.probes[1].covered_at = 18;
        let coarse = vec![miss; pixels(0) as usize];
        let handed = lod.clone().with_miss_hand_down(MissHandDown::Handed);
        assert!((lod.predicted_ratio(&coarse, &p).unwrap() - cheap).abs() < 1e-9);
        assert!((handed.predicted_ratio(&coarse, &p).unwrap() - price).abs() < 1e-9);
    }

    #[test]
    fn retraction_pulls_back_and_handles_flat_slopes() {
        let p = MarchParams::new(&Scene::tangle(), &RenderSettings::default()).unwrap();
        let retract = LodCascade::retract_depth;
        let d = retract(2.5, 4.0, 0.01, &p, Retraction::Derived);
        let want = 2.5 - p.delta - p.lipschitz * 2.5 * 0.01 / 8.0;
        assert!((d - want).abs() < 1e-6);
        assert!(retract(2.5, 4.0, 0.01, &p, Retraction::Literal) > d);
        assert_eq!(
            retract(2.5, 0.0, 0.01, &p, Retraction::Derived),
            f32::NEG_INFINITY
        );
        assert_eq!(
            retract(f32::INFINITY, 1.0, 0.01, &p, Retraction::Derived),
            f32::NEG_INFINITY
        );
    }

    /// Coarse hits that hand down a start close before them predict a cheap cascade; rays
    /// that learnt no slope (a start from the sphere entry) predict one that cannot pay.
    #[test]
    fn the_cascade_falls_back_where_it_cannot_pay() {
        let p = MarchParams::new(&Scene::tangle(), &derived()).unwrap();
        let cam = Camera::orbit(30.0, 20.0, 3.0, 128, 128);
        let lod = LodCascade::new(&cam, &derived());
        assert_eq!(lod.decision_level(), Some(0));
        let mut hit = RayState::new(2.0, 3.0);
        hit.t = 2.5;
        hit.steps = 200;
        hit.value_queries = 150;
        hit.status = RayStatus::Hit;
        // A steep slope: the retraction pulls back only about δ.
        hit.slope = 1e4;
        assert!(!lod.falls_back(&vec![hit; 256], &p));
        let mut flat = hit;
        flat.slope = 0.0;
        assert!(lod.falls_back(&vec![flat; 256], &p));
        assert!(!lod.falls_back(&[], &p));
        assert_eq!(
            lod.passes_run(true).map(|p| p.level).collect::<Vec<_>>(),
            [0, 3]
        );
        assert_eq!(lod.passes_run(false).count(), 4);
        let one = LodCascade::new(
            &cam,
            &RenderSettings::mode(crate::settings::MarchMode::Adaptive),
        );
        assert_eq!(one.decision_level(), None);
        assert!(!one.falls_back(&vec![flat; 256], &p));
    }

    #[test]
    fn upscale_takes_the_cross_minimum() {
        // 2×2 coarse → 4×4 fine (and 3×3 for odd sizes).
        let coarse = [1.0, 2.0, 3.0, 4.0];
        let mut out = Vec::new();
        LodCascade::upscale_min_pool(&coarse, 2, 2, 4, 4, &mut out);
        assert_eq!(out[0], 1.0);
        // (1,0) sees (2,0), a child of coarse (1,0) = 2, but its own parent is coarse (0,0) = 1.
        assert_eq!(out[1], 1.0);
        // (2,0): its left neighbour (1,0) is a child of coarse (0,0) = 1.
        assert_eq!(out[2], 1.0);
        // (3,0): every cross neighbour (clamped at the edges) is a child of coarse (1,0) = 2.
        assert_eq!(out[3], 2.0);
        // (3,3) sees only children of coarse (1,1) = 4; (2,2) sees (1,2) → 3 and (2,1) → 2.
        assert_eq!(out[4 * 3 + 3], 4.0);
        assert_eq!(out[4 * 2 + 2], 2.0);
        let mut odd = Vec::new();
        LodCascade::upscale_min_pool(&coarse, 2, 2, 3, 3, &mut odd);
        assert_eq!(odd.len(), 9);
        assert!(odd.iter().all(|v| coarse.contains(v)));
        let inf = [f32::NEG_INFINITY, 5.0, 5.0, 5.0];
        LodCascade::upscale_min_pool(&inf, 2, 2, 4, 4, &mut out);
        assert_eq!(out[2], f32::NEG_INFINITY); // (2,0) sees (1,0), a child of the missing parent
        assert_eq!(out[15], 5.0);
    }

    #[test]
    fn pass_sizes_halve_and_round_up() {
        assert_eq!(
            LodCascade::pass_sizes(1080, 1080, 4),
            vec![(135, 135), (270, 270), (540, 540), (1080, 1080)]
        );
        assert_eq!(
            LodCascade::pass_sizes(5, 3, 3),
            vec![(2, 1), (3, 2), (5, 3)]
        );
        assert_eq!(LodCascade::pass_sizes(7, 7, 1), vec![(7, 7)]);
    }

    #[test]
    fn the_plan_has_scales_angles_and_offsets() {
        let cam = Camera::orbit(30.0, 20.0, 3.0, 5, 3);
        let lod = LodCascade::new(&cam, &RenderSettings::default());
        let p = lod.passes();
        assert_eq!(p.len(), 4);
        assert_eq!(
            p.iter().map(|p| (p.width, p.height)).collect::<Vec<_>>(),
            LodCascade::pass_sizes(5, 3, 4)
        );
        assert_eq!(
            p.iter().map(|p| p.scale).collect::<Vec<_>>(),
            [8.0, 4.0, 2.0, 1.0]
        );
        assert_eq!(p[3].pixel_angle, cam.pixel_angle());
        assert_eq!(p[0].pixel_angle, cam.pixel_angle() * 8.0);
        assert_eq!(
            p.iter().map(|p| p.first_pixel).collect::<Vec<_>>(),
            [0, 1, 3, 9]
        );
        assert_eq!(lod.total_pixels(), 24);
        assert!(p[3].last && !p[2].last);
        assert_eq!(lod.finer(&p[2]), Some(&p[3]));
        assert_eq!(lod.finer(lod.last()), None);
        let one = LodCascade::new(
            &cam,
            &RenderSettings::mode(crate::settings::MarchMode::Adaptive),
        );
        assert_eq!(one.passes().len(), 1);
        assert_eq!(one.last().scale, 1.0);
    }

    #[test]
    fn a_miss_hands_down_per_policy() {
        let p = MarchParams::new(&Scene::tangle(), &derived()).unwrap();
        let cam = Camera::orbit(30.0, 20.0, 3.0, 8, 8);
        let contract = LodCascade::new(&cam, &derived());
        let handed = contract.clone().with_miss_hand_down(MissHandDown::Handed);
        let mut miss = RayState::new(2.0, 3.0).with_handed(1.5);
        miss.t = 3.1;
        miss.slope = 2.0;
        miss.status = RayStatus::Miss;
        let d = contract.handed_depth(&miss, 0.01, &p);
        assert!(d > 2.5 && d < 3.0, "{d}");
        assert_eq!(handed.handed_depth(&miss, 0.01, &p), 1.5);
        let mut hit = miss;
        hit.status = RayStatus::Hit;
        assert_eq!(
            handed.handed_depth(&hit, 0.01, &p),
            contract.handed_depth(&hit, 0.01, &p)
        );
        assert_eq!(
            contract.handed_depth(&RayState::missed(), 0.01, &p),
            f32::NEG_INFINITY
        );
    }
}
