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

use nif_core::Camera;
use serde::Serialize;

use crate::march::{MarchParams, RayState, RayStatus};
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
            Retraction::Derived => params.lipschitz * d * pixel_angle / (2.0 * g),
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
        let own = if ray.status == RayStatus::Hit || self.miss == MissHandDown::Contract {
            Self::retract_depth(
                ray.reached(),
                ray.slope,
                pixel_angle,
                params,
                self.retraction,
            )
        } else {
            f32::NEG_INFINITY
        };
        own.max(ray.handed)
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
        let Some(fine) = self.finer(pass) else {
            out.clear();
            return;
        };
        let retracted: Vec<f32> = rays
            .into_iter()
            .map(|ray| self.handed_depth(ray, pass.pixel_angle, params))
            .collect();
        Self::upscale_min_pool(
            &retracted,
            pass.width,
            pass.height,
            fine.width,
            fine.height,
            out,
        );
    }

    /// Runs the cascade on the CPU: `march_pass(pass, start)` marches every ray of `pass`, row
    /// by row, from the depths handed down to it (`None` for the coarsest pass: the sphere
    /// entry) and returns one result per pixel; each pass's results are handed down to the next.
    /// Returns the last pass's results.
    pub fn run<T: AsRef<RayState>>(
        &self,
        params: &MarchParams,
        mut march_pass: impl FnMut(&CascadePass, Option<&[f32]>) -> Vec<T>,
    ) -> Vec<T> {
        let mut start: Option<Vec<f32>> = None;
        for pass in &self.passes {
            let results = march_pass(pass, start.as_deref());
            if pass.last {
                return results;
            }
            let mut next = start.take().unwrap_or_default();
            self.hand_down(pass, results.iter().map(AsRef::as_ref), params, &mut next);
            start = Some(next);
        }
        Vec::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_core::Scene;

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
        let p = MarchParams::new(&Scene::tangle(), &RenderSettings::default()).unwrap();
        let cam = Camera::orbit(30.0, 20.0, 3.0, 8, 8);
        let contract = LodCascade::new(&cam, &RenderSettings::default());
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
