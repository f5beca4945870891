//! The renderer contract of `docs/DESIGN.md` as small pure functions, one per stage: bounding-sphere
//! entry, the per-ray hybrid sphere-tracing / ray-marching state machine ([`RayState`]), and
//! shading. The ray loop that drives them over many rays is [`crate::ray_loop`], the
//! level-of-detail cascade between passes [`crate::cascade`]. The WGSL kernels in `shaders/` are
//! line-for-line ports and are tested against them.
//!
//! One ray, per step (each step is one SDF query, plus one value query when inside):
//!
//! ```text
//! t = start; prev_inside = false
//! loop:
//!   if t > t_exit or steps == max_steps: miss
//!   s = sdf(o + t·d); steps += 1
//!   if s > 0:  prev_inside = false; t += max(κ·s, ε)            // sphere-trace, never a hit
//!   else:      r = f(o + t·d) − iso
//!              if prev_inside: slope = (r − r_prev)/(t − t_prev)
//!                              if sign(r) ≠ sign(r_prev): hit (refined below)
//!              prev_inside = true; r_prev = r; t_prev = t
//!              t += δ  (baseline)  or  max(δ, |r|/L)  (adaptive, Eq. 3)
//! ```
//! The sign test is `(r_prev ≤ 0) ≠ (r ≤ 0)`. With L = 0 an adaptive step is infinite when
//! r ≠ 0 (a constant field has no crossing) and δ when r = 0: nothing divides by zero.
//!
//! A hit is refined inside its bracket `[t_prev, t]`: the linear interpolation of the residual
//! (no query), then, in the pass whose hits are shown, `refine_iterations` regula falsi steps,
//! each one value query at the interpolated depth (no SDF query: both ends are inside the
//! domain) that replaces the end of the bracket whose residual has its sign. The ray stays
//! `Marching` while it refines ([`RayState::refining`]) and becomes a hit after the last one.
//!
//! Where a ray crosses the domain's wall (an outside sample followed by an inside one, or the
//! reverse), it places a sample on the wall before going on, so a crossing of the isosurface
//! between the wall and the first (or last) inside sample is bracketed (`STABILITY.md` row 4,
//! "grazing seams"): up to `wall_search` SDF queries (counted as steps) at the depth where the
//! SDF, linear between the two samples, is 1/64 of the inside sample's (just inside the wall;
//! [`RayState::wall_aim`]); a candidate found outside becomes the bracket's outside end. The
//! first candidate found inside takes a value query: on entry it is the first inside sample
//! (the march goes on from it), on exit it is compared with the last inside sample (a sign
//! change is a hit) and the ray then resumes sphere tracing from the outside end. If every
//! candidate lies outside, an entry takes the inside sample it had and an exit resumes as if
//! there were no search.

use glam::Vec3;
use nif_core::{Camera, Scene};

use crate::ray_loop::{Lane, PointFields, RayLoop};
use crate::settings::{BoxClip, RenderSettings, Retraction};
use crate::{Error, Result};

/// The numbers one pass of the march needs, resolved from the scene and the settings. The WGSL
/// uniform block carries the same fields.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarchParams {
    /// Normalised isovalue.
    pub iso: f32,
    /// Marching step δ (normalised).
    pub delta: f32,
    /// L × the safety factor (normalised).
    pub lipschitz: f32,
    /// Sphere-tracing factor κ.
    pub kappa: f32,
    /// Smallest sphere-tracing step ε.
    pub epsilon: f32,
    /// Steps per ray per pass.
    pub max_steps: u32,
    /// Lipschitz-adaptive steps inside the domain.
    pub adaptive: bool,
    /// Interpolate hits between their last two samples.
    pub refine: bool,
    /// Regula falsi iterations (one value query each) after the interpolation, when `refine`;
    /// 0 in the passes whose hits are not shown ([`Self::for_pass`]).
    pub refine_iterations: u32,
    /// SDF queries at most spent placing a sample on the domain's wall where a ray enters or
    /// leaves it (0: none, a ray's first inside sample is wherever its step lands).
    pub wall_search: u32,
    /// The cascade hands down step histories ([`Retraction::History`]).
    pub history: bool,
    /// Half the pass pixel's angle, in a pass whose rays track the depth their samples cover
    /// ([`RayState::cover`]): a coarse pass under [`Retraction::History`] ([`Self::for_pass`]);
    /// 0: not tracked.
    pub cover_half_angle: f32,
    /// Half the pixel angles of the cascade's second and third passes, in its coarsest pass
    /// under [`Retraction::History`]: its rays also track what they would cover at those
    /// angles ([`RayState::probes`]), from which the fall-back predicts what the finer passes
    /// will walk (`LodCascade::predicted_ratio`). 0: not tracked.
    pub probe_half_angles: [f32; PROBES],
    /// The domain's box, normalised, where the domain is an analytic axis-aligned box and
    /// [`RenderSettings::wall_rescue`] is on: an outside sample whose SDF ball would leave a
    /// gap in a cover takes the value at its nearest point of the box, and covers with that
    /// value's ball shrunk by the distance ([`RayState::on_value`]). `None`: no rescue.
    pub wall_box: Option<WallBox>,
    /// Samples within an inside sample's ball of radius `κ·|s|` take no SDF query
    /// ([`RenderSettings::inside_skip`], [`RayState::begin_step`]).
    pub inside_skip: bool,
    /// The domain's box, normalised, where the domain is an analytic axis-aligned box and
    /// [`RenderSettings::box_clip`] clips this pass: each ray is clipped to the box at its
    /// start ([`RayState::start`]) and marches only inside it, with no SDF query at all, its
    /// last sample on the box's far wall ([`RayState::begin_step`]); no sample lies outside,
    /// so none is rescued. `None`: the SDF decides. [`Self::for_pass`] keeps it for the pass
    /// whose hits are shown, and for the others under [`BoxClip::All`] only.
    pub clip_box: Option<WallBox>,
    /// The coarse passes clip too ([`BoxClip::All`]).
    pub clip_all: bool,
}

/// An axis-aligned box in normalised coordinates ([`MarchParams::wall_box`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallBox {
    /// Its least corner.
    pub min: [f32; 3],
    /// Its greatest corner.
    pub max: [f32; 3],
}

impl WallBox {
    /// The box of `scene`'s domain, normalised, when the domain is an analytic axis-aligned box.
    pub fn of(scene: &Scene) -> Option<Self> {
        match &scene.domain {
            nif_core::DomainSdf::Analytic(sdf) => Self::of_analytic(sdf, &scene.norm),
            _ => None,
        }
    }

    /// The box of an analytic domain in world units, normalised by `norm`, when it is an
    /// axis-aligned box.
    pub fn of_analytic(
        sdf: &nif_core::AnalyticSdf,
        norm: &nif_core::Normalisation,
    ) -> Option<Self> {
        let nif_core::AnalyticSdf::Box {
            centre,
            half_extents,
        } = sdf
        else {
            return None;
        };
        let c = norm.to_normalised(glam::Vec3::from(*centre));
        let h = glam::Vec3::from(*half_extents) / norm.radius;
        if !(c.is_finite() && h.is_finite() && h.min_element() >= 0.0) {
            return None;
        }
        Some(Self {
            min: (c - h).to_array(),
            max: (c + h).to_array(),
        })
    }

    /// The point of the box nearest `p`, and a bound on its distance from `p`: the sum of the
    /// coordinates' distances, which is at least the Euclidean one (so the rescue stays
    /// sound), equal to it off a face of the box, and computed bit for bit alike by every
    /// backend (no product a compiler could fuse).
    #[inline]
    pub fn nearest(&self, p: [f32; 3]) -> ([f32; 3], f32) {
        let q = [0, 1, 2].map(|a| p[a].clamp(self.min[a], self.max[a]));
        let d = [0, 1, 2].map(|a| (p[a] - q[a]).abs());
        (q, d[0] + d[1] + d[2])
    }

    /// Where the ray `o + t·d` lies in the box grown by `grow` on every side: `[t0, t1]` by the
    /// slabs, or `None` if it misses it. An axis the ray runs parallel to (`d` = 0 there)
    /// bounds nothing when the origin lies within that slab and empties the interval when it
    /// does not, so nothing divides by zero. Each bound is one subtraction and one division, no
    /// product a compiler could fuse: every backend computes it bit for bit alike.
    #[inline]
    pub fn ray_interval(&self, o: Vec3, d: Vec3, grow: f32) -> Option<(f32, f32)> {
        let (o, d) = (o.to_array(), d.to_array());
        let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
        for a in 0..3 {
            let (lo, hi) = (self.min[a] - grow, self.max[a] + grow);
            if d[a] == 0.0 {
                if o[a] < lo || o[a] > hi {
                    return None;
                }
                continue;
            }
            let (u, v) = ((lo - o[a]) / d[a], (hi - o[a]) / d[a]);
            t0 = t0.max(u.min(v));
            t1 = t1.min(u.max(v));
        }
        (t0 <= t1).then_some((t0, t1))
    }

    /// Bounds on where the rays from `o` within the angle `phi` of the unit direction `d` lie in
    /// the box: none of them before the first depth, none past the second (+∞: no bound). A ray
    /// `d'` enters the slab of axis `a` that `o` lies outside at depth `dist_a / d'_a` (`dist_a`
    /// the distance to the slab's near plane, `d'_a` its component towards it), no sooner than
    /// at `dist_a` over the largest such component in the cone, `cos(β − φ)` for `cos β = d_a`
    /// (1 once β ≤ φ), which is at most `d_a + sin β·φ` (`cos φ ≤ 1`, `sin φ ≤ φ`); it enters
    /// the box no sooner than the latest of those. It leaves the slab of axis `a` no later than
    /// `dist_a` (to the far plane) over the least component, `cos(β + φ)`, at least
    /// `d_a·(1 − φ²/2) − sin β·φ`, where that is positive (else the cone holds rays that never
    /// leave that slab); and the box no later than the first of those. No trigonometry, so
    /// every backend computes it alike; the products stand alone (`max(0)` of a non-negative
    /// number), so no compiler fuses them into multiply-adds.
    #[inline]
    pub fn cone_interval(&self, o: Vec3, d: Vec3, phi: f32) -> (f32, f32) {
        let (o, d) = (o.to_array(), d.to_array());
        let (mut enter, mut leave) = (f32::NEG_INFINITY, f32::INFINITY);
        let shrink = 1.0 - (phi * phi).max(0.0) / 2.0;
        for a in 0..3 {
            let (lo, hi) = (self.min[a], self.max[a]);
            let c = d[a].abs();
            // sin β, from (1 − c)(1 + c): a product of sums, nothing to fuse.
            let sin = ((1.0 - c) * (1.0 + c)).max(0.0).sqrt();
            let near = if o[a] < lo {
                (lo - o[a], d[a])
            } else if o[a] > hi {
                (o[a] - hi, -d[a])
            } else {
                (0.0, 0.0)
            };
            if near.0 > 0.0 {
                let towards = near.1;
                let most = (towards + (sin * phi).max(0.0)).min(1.0);
                if most > 0.0 {
                    enter = enter.max(near.0 / most);
                } else {
                    // No ray of the cone moves towards the slab: none meets the box.
                    return (f32::INFINITY, f32::NEG_INFINITY);
                }
            }
            let least = (c * shrink).max(0.0) - (sin * phi).max(0.0);
            if least > 0.0 {
                let to_far = if d[a] > 0.0 { hi - o[a] } else { o[a] - lo };
                leave = leave.min(to_far.max(0.0) / least);
            }
        }
        (enter, leave)
    }

    /// The part of a ray's sphere interval `(t0, t1)` inside the box, or `None` if there is none
    /// ([`RayState::start`]).
    #[inline]
    pub fn clip(&self, o: Vec3, d: Vec3, (t0, t1): (f32, f32)) -> Option<(f32, f32)> {
        let (b0, b1) = self.ray_interval(o, d, 0.0)?;
        let (c0, c1) = (t0.max(b0), t1.min(b1));
        (c0 <= c1).then_some((c0, c1))
    }
}

/// Finer pixel angles the coarsest pass's rays track a cover at ([`MarchParams::probe_half_angles`]).
pub const PROBES: usize = 2;

impl MarchParams {
    /// Resolves the scene's and the settings' numbers, checking both.
    pub fn new(scene: &Scene, settings: &RenderSettings) -> Result<Self> {
        scene.validate()?;
        settings.validate()?;
        Ok(Self {
            iso: scene.iso_normalised(),
            delta: scene.step_delta,
            lipschitz: scene.lipschitz * settings.lipschitz_safety,
            kappa: settings.kappa.unwrap_or_else(|| scene.default_kappa()),
            epsilon: scene.step_delta * settings.epsilon_factor,
            max_steps: settings.max_steps_for(scene),
            adaptive: settings.mode.adaptive(),
            refine: settings.refine_hits,
            refine_iterations: if settings.refine_hits {
                settings.refine_iterations
            } else {
                0
            },
            wall_search: settings.wall_search,
            history: settings.retraction == Retraction::History,
            cover_half_angle: 0.0,
            probe_half_angles: [0.0; PROBES],
            wall_box: if settings.wall_rescue {
                WallBox::of(scene)
            } else {
                None
            },
            inside_skip: settings.inside_skip,
            clip_box: if settings.box_clip == BoxClip::Off {
                None
            } else {
                WallBox::of(scene)
            },
            clip_all: settings.box_clip == BoxClip::All,
        })
    }

    /// These numbers for a pass with pixels `pixel_angle` wide that shows its hits (`shown`:
    /// the last pass of the cascade) or only hands depths down: a coarse pass hands down its
    /// last sample, not the refined hit, so it spends no query refining, and under
    /// [`Retraction::History`] its rays track the depth their samples cover; the coarsest
    /// (`coarsest`: the one marched from the sphere entry, where the cascade decides whether
    /// to go on) also at half and a quarter of its angle.
    pub fn for_pass(&self, shown: bool, pixel_angle: f32, coarsest: bool) -> Self {
        let tracks = self.history && !shown;
        let half = if tracks { pixel_angle / 2.0 } else { 0.0 };
        Self {
            refine_iterations: if shown { self.refine_iterations } else { 0 },
            clip_box: if shown || self.clip_all {
                self.clip_box
            } else {
                None
            },
            cover_half_angle: half,
            probe_half_angles: if tracks && coarsest {
                [half / 2.0, half / 4.0]
            } else {
                [0.0; PROBES]
            },
            ..*self
        }
    }

    /// The radius around a sample of residual `r` (local slope bound `local`) within which no
    /// crossing lies, for `RayState::extend_covers`: `|r|/L`, or with local bounds the longer of that
    /// and `min(|r|/L_local, side)`: the adaptive step ([`Self::inside_step`]) without its δ
    /// floor (the fixed-step modes ignore local bounds here too); 0 without a bound.
    #[inline]
    pub fn safe_radius(&self, r: f32, local: LocalBound) -> f32 {
        if self.lipschitz.is_nan() || self.lipschitz <= 0.0 {
            return 0.0;
        }
        let global = r.abs() / self.lipschitz;
        if self.adaptive {
            global.max(self.local_step(r, local))
        } else {
            global
        }
    }

    /// The step inside the domain for residual `r` at a sample whose local slope bound is
    /// `local`: δ, or when adaptive `max(δ, |r|/L)` (Eq. 3); with local bounds ([`LocalBound`])
    /// the longer of that and `min(|r|/L_local, side)`, the local bound holding within one brick
    /// side. The longer, not the local alone: a file's global L is the data's and its network is
    /// steeper (1.5–3.8× sampled on the benchmark files), so the local bound, checked on the
    /// network, would be the safer one; measured, it buys no hits against the exhaustive march
    /// and costs 5–7 % more queries (BENCHMARKS.md, "Local Lipschitz bricks in the renderers").
    #[inline]
    pub fn inside_step(&self, r: f32, local: LocalBound) -> f32 {
        if !self.adaptive {
            return self.delta;
        }
        let global = if self.lipschitz > 0.0 {
            self.delta.max(r.abs() / self.lipschitz)
        } else if r != 0.0 {
            f32::INFINITY
        } else {
            self.delta
        };
        global.max(self.local_step(r, local))
    }

    /// The local bound's step for residual `r`, `min(|r|/L_local, side)` (the side when
    /// `L_local` = 0); −1 without local bounds, so that the max with a step or radius (≥ 0)
    /// leaves that unchanged.
    #[inline]
    fn local_step(&self, r: f32, local: LocalBound) -> f32 {
        if local.side > 0.0 {
            let l = local.relative * self.lipschitz;
            if l > 0.0 {
                (r.abs() / l).min(local.side)
            } else {
                local.side
            }
        } else {
            -1.0
        }
    }
}

/// The local slope bound at one sample (step 8, [`nif_core::LipschitzBricks`]): the reach of
/// the sample's brick relative to the scene's global L (so that `relative ×`
/// [`MarchParams::lipschitz`] carries the settings' safety factor), and the brick side it holds
/// within. `side == 0`: none, the global L alone.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LocalBound {
    /// The brick's reach over the scene's L (0 when L is 0).
    pub relative: f32,
    /// The brick side, normalised units; 0 for no local bound.
    pub side: f32,
}

impl LocalBound {
    /// No local bound: the global L alone.
    pub const NONE: Self = Self {
        relative: 0.0,
        side: 0.0,
    };

    /// The local bound of `scene` at normalised point `p` ([`Self::NONE`] without bricks). The
    /// GPU kernels read the same `relative` numbers from their parameter buffer, computed on
    /// the host by [`Self::relative_reach`].
    #[inline]
    pub fn of(scene: &Scene, p: Vec3) -> Self {
        match &scene.bricks {
            None => Self::NONE,
            Some(b) => Self {
                relative: Self::relative_reach(b.reach_at(p), scene.lipschitz),
                side: b.side(),
            },
        }
    }

    /// A reach over the scene's global L: `reach / L`, or 0 when L is 0 (a constant field, for
    /// which the global step is already unbounded).
    #[inline]
    pub fn relative_reach(reach: f32, lipschitz: f32) -> f32 {
        if lipschitz > 0.0 {
            reach / lipschitz
        } else {
            0.0
        }
    }
}

/// Where a ray `o + t·d` (unit `d`) is inside the unit sphere: `[max(t0, 0), t1]`, or `None` if it
/// misses it or the sphere lies behind the camera. A camera inside the sphere starts at 0.
#[inline]
pub fn sphere_interval(origin: Vec3, dir: Vec3) -> Option<(f32, f32)> {
    let b = origin.dot(dir);
    let c = origin.length_squared() - 1.0;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let t1 = -b + sq;
    if t1 < 0.0 {
        return None;
    }
    Some(((-b - sq).max(0.0), t1))
}

/// Whether a ray is still marching or how it ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayStatus {
    /// Still stepping.
    Marching,
    /// Crossed the isosurface inside the domain.
    Hit,
    /// Left the sphere or ran out of steps.
    Miss,
}

/// Where a ray stands with respect to the domain's wall ([`RayState::on_sdf`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wall {
    /// Not searching.
    None,
    /// Searching the wall where the ray entered the domain.
    Entry,
    /// Searching the wall where the ray left the domain.
    Exit,
    /// The exit search found a point inside: its value is the current query.
    ExitSample,
    /// The exit search queries the SDF at its inside end first, a sample that skipped it
    /// ([`Step::Inside`]).
    ExitEnd,
}

/// What the next step of a ray samples ([`RayState::begin_step`]): the depth of its sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    /// A sample whose SDF is queried first.
    Sdf(f32),
    /// A sample known to lie inside the domain: its value alone is queried.
    Inside(f32),
}

/// Where [`RayState::wall_aim`] aims: this fraction of the inside sample's SDF, just inside the
/// wall, so that a linear SDF puts the candidate inside.
pub const WALL_AIM: f32 = 1.0 / 64.0;

/// The state of one ray in one pass: the contract's loop, split at its two queries so a batched
/// backend can gather the points of many rays between them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayState {
    /// Current depth along the ray.
    pub t: f32,
    /// Where the ray leaves the unit sphere.
    pub t_exit: f32,
    /// How the ray stands.
    pub status: RayStatus,
    /// Steps taken with an SDF query: what [`MarchParams::max_steps`] caps.
    pub steps: u32,
    /// Samples taken without an SDF query, inside an inside sample's ball
    /// ([`Self::inside_to`]); at most [`MarchParams::max_steps`] of them too.
    pub skipped: u32,
    /// The depth up to which the ray is known to lie inside the domain: the far end of the
    /// ball of radius `κ·|s|` around the last inside sample that queried the SDF (−∞: none).
    /// The sphere tracing trusts `κ·s` as a distance to the domain outside it; the same trust
    /// inside lets the samples short of this depth skip their SDF query.
    pub inside_to: f32,
    /// Value queries made while marching.
    pub value_queries: u32,
    /// The previous sample was inside the domain.
    pub prev_inside: bool,
    /// Residual at the previous inside sample.
    pub prev_r: f32,
    /// Depth of the previous inside sample.
    pub prev_t: f32,
    /// Backward-difference slope of f along the ray at the last consecutive inside pair (0 if
    /// there was none).
    pub slope: f32,
    /// The hit depth (refined if asked), valid when `status == Hit`; while refining, the depth of
    /// the next query.
    pub t_hit: f32,
    /// The start depth the cascade handed this ray (−∞ if none).
    pub handed: f32,
    /// Regula falsi iterations left (the ray is refining its hit while > 0).
    pub refine_left: u32,
    /// While refining: the far end of the bracket (the near end is `prev_t`).
    pub far_t: f32,
    /// While refining: the residual at `far_t` (the near end's is `prev_r`).
    pub far_r: f32,
    /// The wall search under way.
    pub wall: Wall,
    /// SDF queries the wall search has left.
    pub wall_left: u32,
    /// The wall bracket's inside end: its depth.
    pub in_t: f32,
    /// Its SDF (≤ 0).
    pub in_s: f32,
    /// The last outside sample (the wall bracket's outside end): its depth.
    pub out_t: f32,
    /// Its SDF (> 0; 0: there is none to search from).
    pub out_s: f32,
    /// The SDF at the previous inside sample, or at the last one before it that queried the
    /// SDF, when it took none ([`Step::Inside`]).
    pub prev_s: f32,
    /// The SDF of the current step's sample, or of the last sample that queried it.
    pub cur_s: f32,
    /// The current step took no SDF query ([`Step::Inside`]).
    pub cur_skipped: bool,
    /// The previous inside sample took none: where the ray leaves the domain after it, the
    /// wall search first queries the SDF there ([`Wall::ExitEnd`]).
    pub prev_skipped: bool,
    /// Under [`Retraction::History`], in a coarse pass: what the balls of this ray's samples
    /// cover of every finer ray through its pixel (`RayState::extend_covers`); its depth is
    /// what the cascade hands down. The start itself otherwise (−∞ for a ray that misses the
    /// sphere).
    pub cover: Cover,
    /// The same cover at [`MarchParams::probe_half_angles`] (the coarsest pass only).
    pub probes: [Cover; PROBES],
    /// The current sample is outside, and its value, taken at the nearest point of
    /// [`MarchParams::wall_box`], is to cover for it ([`Self::on_sdf`]).
    pub rescue: bool,
    /// The distance from the current sample to where its rescue value is taken.
    pub rescue_gap: f32,
}

/// What a ray's samples cover of the finer rays within a tube around it ([`RayState::cover`],
/// [`RayState::probes`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cover {
    /// The furthest depth to which the balls of the ray's samples (each holding no hit) cover
    /// the tube without a gap from the ray's start.
    pub covered: f32,
    /// Whether [`Self::covered`] may still grow: false after a gap or a crossing.
    pub covering: bool,
    /// The queries (steps and value queries) the ray had made when [`Self::covered`] last grew:
    /// those after it are about the walk that a finer ray handed `covered` repeats, what the
    /// cascade's fall-back predicts from under [`Retraction::History`].
    pub covered_at: u32,
    /// The depth past which the tube holds no point of the domain (+∞ unless the ray is
    /// clipped to the domain's box: [`RayState::start`]): a cover that reaches it covers the
    /// rest of the tube, and [`Self::covered`] becomes +∞.
    pub clear_from: f32,
}

impl Cover {
    /// From `t`, growing.
    fn from(t: f32) -> Self {
        Self {
            covered: t,
            covering: true,
            covered_at: 0,
            clear_from: f32::INFINITY,
        }
    }

    /// The cover starting at `handed` where that is further: what a finer ray was handed is
    /// covered already.
    #[inline]
    fn or_handed(mut self, handed: f32) -> Self {
        self.covered = self.covered.max(handed);
        self
    }

    /// Extends the cover of a ray at depth `t` after `queries` queries by the ball of radius
    /// `radius` around its sample, for finer rays within `ρ = (t + radius)·half_angle` of it:
    /// the ball covers them over `t ± √(radius² − ρ²)`; a ball that starts past `covered`
    /// leaves a gap, and nothing beyond it is covered. Balls too small to reach the finer rays
    /// are passed over.
    #[inline]
    fn extend(&mut self, t: f32, radius: f32, half_angle: f32, queries: u32) {
        if half_angle <= 0.0 || !self.covering {
            return;
        }
        let Some(c) = Self::reach(t, radius, half_angle) else {
            return;
        };
        if t - c <= self.covered {
            if t + c > self.covered {
                self.covered = if t + c >= self.clear_from {
                    f32::INFINITY
                } else {
                    t + c
                };
                self.covered_at = queries;
            }
        } else {
            self.covering = false;
        }
    }
}

impl Cover {
    /// [`Self::extend`] by an outside sample's rescue: by the value ball of radius `big` where
    /// it joins the cover, else by the SDF ball of radius `small` ≤ `big`, so the rescue never
    /// ends a cover that the SDF ball alone would have passed over.
    #[inline]
    fn extend_rescued(&mut self, t: f32, small: f32, big: f32, half_angle: f32, queries: u32) {
        let joins =
            big > small && Self::reach(t, big, half_angle).is_some_and(|c| t - c <= self.covered);
        self.extend(t, if joins { big } else { small }, half_angle, queries);
    }

    /// How far along a finer ray within `(t + radius)·half_angle` of the sample at depth `t`
    /// its ball of radius `radius` reaches either side of `t`: `√(radius² − ρ²)`; `None` where
    /// the ball does not reach the finer rays.
    #[inline]
    fn reach(t: f32, radius: f32, half_angle: f32) -> Option<f32> {
        let rho = (t + radius) * half_angle;
        // A product of sums: no multiply-add that a shader compiler could fuse differently.
        let c2 = (radius - rho) * (radius + rho);
        if c2.is_nan() || c2 <= 0.0 {
            return None;
        }
        Some(c2.sqrt())
    }
}

impl RayState {
    /// A ray that starts marching at `t_start` and leaves the sphere at `t_exit`.
    pub fn new(t_start: f32, t_exit: f32) -> Self {
        Self {
            t: t_start,
            t_exit,
            status: RayStatus::Marching,
            steps: 0,
            skipped: 0,
            inside_to: f32::NEG_INFINITY,
            value_queries: 0,
            prev_inside: false,
            prev_r: 0.0,
            prev_t: t_start,
            slope: 0.0,
            t_hit: f32::INFINITY,
            handed: f32::NEG_INFINITY,
            refine_left: 0,
            far_t: t_start,
            far_r: 0.0,
            wall: Wall::None,
            wall_left: 0,
            in_t: t_start,
            in_s: 0.0,
            out_t: t_start,
            out_s: 0.0,
            prev_s: 0.0,
            cur_s: 0.0,
            cur_skipped: false,
            prev_skipped: false,
            cover: Cover::from(t_start),
            probes: [Cover::from(t_start); PROBES],
            rescue: false,
            rescue_gap: 0.0,
        }
    }

    /// A ray that enters the unit sphere over `(t0, t1)` ([`sphere_interval`]) and was handed
    /// `handed` by the cascade (−∞: none), at the start of a pass: it starts at its sphere
    /// entry or `handed`, whichever is further. Clipped to the domain's box
    /// ([`MarchParams::clip_box`]), it starts at the box's near wall instead (or `handed`) and
    /// leaves at its far wall; a ray that misses the box is [`Self::missed`]. A clipped ray's
    /// covers ([`Self::cover`], [`Self::probes`]) start where the tube they stand for first
    /// meets the box (`Self::tube_cover`), or at `handed` if that is further: the finer rays
    /// have no domain to cover before it.
    pub fn start(
        params: &MarchParams,
        origin: Vec3,
        dir: Vec3,
        (t0, t1): (f32, f32),
        handed: f32,
    ) -> Self {
        let Some(b) = params.clip_box else {
            return Self::new(t0.max(handed), t1).with_handed(handed);
        };
        let Some((c0, c1)) = b.clip(origin, dir, (t0, t1)) else {
            return Self::missed();
        };
        let mut ray = Self::new(c0.max(handed), c1).with_handed(handed);
        if params.cover_half_angle > 0.0 {
            let half = params.cover_half_angle;
            ray.cover = Self::tube_cover(&b, origin, dir, half, (c0, c1)).or_handed(handed);
            for (probe, &half) in ray.probes.iter_mut().zip(&params.probe_half_angles) {
                if half > 0.0 {
                    *probe = Self::tube_cover(&b, origin, dir, half, (c0, c1)).or_handed(handed);
                }
            }
        }
        ray
    }

    /// The cover of a ray clipped to the box `b` over `(c0, c1)` for the finer rays within
    /// `half_angle` of it ([`WallBox::cone_interval`]): it starts where the first of them can
    /// meet the box (never past `c0`, never before 0), and past where the last of them can leave
    /// it (never before `c1`) the tube holds no domain ([`Cover::clear_from`]).
    #[inline]
    fn tube_cover(
        b: &WallBox,
        origin: Vec3,
        dir: Vec3,
        half_angle: f32,
        (c0, c1): (f32, f32),
    ) -> Cover {
        let (enter, leave) = b.cone_interval(origin, dir, half_angle);
        Cover {
            clear_from: leave.max(c1),
            ..Cover::from(enter.max(0.0).min(c0))
        }
    }

    /// The same ray, remembering the start depth the cascade handed it.
    pub fn with_handed(mut self, handed: f32) -> Self {
        self.handed = handed;
        self
    }

    /// A ray that misses the bounding sphere: finished before it starts.
    pub fn missed() -> Self {
        Self {
            status: RayStatus::Miss,
            cover: Cover::from(f32::NEG_INFINITY),
            ..Self::new(f32::INFINITY, f32::NEG_INFINITY)
        }
    }

    /// Starts the next step: returns the depth of its sample and whether it needs an SDF query
    /// first ([`Step::Sdf`]: the caller queries it and calls [`Self::on_sdf`]) or lies inside
    /// the domain already ([`Step::Inside`]: the caller queries the value and calls
    /// [`Self::on_value`]); `None` when the ray is finished (it becomes a miss if it left the
    /// sphere or ran out of steps).
    ///
    /// A sample is known inside, with [`MarchParams::inside_skip`], when the ray marches inside
    /// (the previous sample was inside, no wall search under way) short of [`Self::inside_to`],
    /// while it has skipped fewer than `max_steps` queries (so a ray that makes no progress
    /// still reaches the cap). Should the ray leave the domain at its next sample, the wall
    /// search first queries the SDF it skipped ([`Wall::ExitEnd`]), so the search aims from
    /// where it would have without the skip.
    #[inline]
    pub fn begin_step(&mut self, params: &MarchParams) -> Option<Step> {
        if self.status != RayStatus::Marching || self.refining() {
            return None;
        }
        if params.clip_box.is_some() {
            return self.begin_clipped_step(params);
        }
        if self.t > self.t_exit || self.steps >= params.max_steps {
            self.status = RayStatus::Miss;
            return None;
        }
        if params.inside_skip
            && self.prev_inside
            && self.wall == Wall::None
            && self.t < self.inside_to
            && self.skipped < params.max_steps
        {
            self.skipped += 1;
            self.cur_skipped = true;
            self.value_queries += 1;
            return Some(Step::Inside(self.t));
        }
        self.cur_skipped = false;
        self.steps += 1;
        Some(Step::Sdf(self.t))
    }

    /// [`Self::begin_step`] of a ray clipped to the domain's box ([`MarchParams::clip_box`]):
    /// every sample lies inside, so none queries the SDF; a step that passes the box's far wall
    /// (`t_exit`) lands on it once, so a crossing between the last sample and the wall is
    /// bracketed, and the ray ends at the next; but not after an infinite step (a constant
    /// field's adaptive step, L = 0: no crossing anywhere), which the sphere-traced march ends
    /// at once too. The samples are capped at `max_steps` too (the
    /// default cap, 2/δ + 256, is never reached: a chord of the unit sphere takes at most
    /// 2/δ + 2 samples of at least δ); a ray stopped by a lower cap records `max_steps` steps,
    /// so it is counted and reported as capped ([`crate::frame::is_capped`]).
    #[inline]
    fn begin_clipped_step(&mut self, params: &MarchParams) -> Option<Step> {
        if self.t > self.t_exit {
            if !(self.prev_inside && self.prev_t < self.t_exit && self.t.is_finite()) {
                self.status = RayStatus::Miss;
                return None;
            }
            self.t = self.t_exit;
        }
        if self.skipped >= params.max_steps {
            self.steps = params.max_steps;
            self.status = RayStatus::Miss;
            return None;
        }
        self.skipped += 1;
        self.cur_skipped = true;
        self.value_queries += 1;
        Some(Step::Inside(self.t))
    }

    /// Takes the SDF sample of the current step; returns whether the value is needed (inside).
    #[inline]
    pub fn on_sdf(&mut self, s: f32, params: &MarchParams) -> bool {
        self.cur_s = s;
        if self.wall == Wall::ExitEnd {
            self.exit_end(s, params);
            return false;
        }
        if s > 0.0 {
            if params.wall_box.is_some() && self.would_gap(params.kappa * s, params) {
                // The SDF ball is too thin to go on covering: rescue it with a value ball
                // (the caller queries the value at the box's nearest point, `rescue_gap`).
                self.rescue = true;
                self.value_queries += 1;
                return true;
            }
            // No domain within κ·s, as the sphere tracing trusts.
            self.extend_covers(params.kappa * s, params);
            self.outside(s, params);
            return false;
        }
        self.inside_sdf(s, params)
    }

    /// Whether the ball of radius `radius` around the current sample would fail to extend a
    /// cover still growing, own or probed: a gap before it ([`Cover::extend`]), or no reach at
    /// the cover's angle while the sample lies past the covered depth.
    fn would_gap(&self, radius: f32, params: &MarchParams) -> bool {
        if params.cover_half_angle <= 0.0 {
            return false;
        }
        let gap = |c: &Cover, half: f32| {
            if half <= 0.0 || !c.covering {
                return false;
            }
            self.t - Cover::reach(self.t, radius, half).unwrap_or(0.0) > c.covered
        };
        gap(&self.cover, params.cover_half_angle)
            || self
                .probes
                .iter()
                .zip(&params.probe_half_angles)
                .any(|(c, &h)| gap(c, h))
    }

    /// An outside sample (SDF `s` > 0): the wall search goes on, or starts where the ray
    /// leaves the domain, or the ray sphere-traces on.
    fn outside(&mut self, s: f32, params: &MarchParams) {
        {
            // Outside: the bracket's (new) outside end.
            self.out_t = self.t;
            self.out_s = s;
            match self.wall {
                Wall::Entry | Wall::Exit => {
                    self.wall_left -= 1;
                    if self.wall_left > 0 {
                        self.t = self.wall_aim();
                    } else if self.wall == Wall::Entry {
                        // No candidate inside: take the inside sample the ray had, and search
                        // no more from this outside sample.
                        self.wall = Wall::None;
                        self.out_s = 0.0;
                        self.t = self.in_t;
                    } else {
                        self.wall = Wall::None;
                        self.leave(params);
                    }
                    return;
                }
                Wall::None | Wall::ExitSample | Wall::ExitEnd => {}
            }
            if self.prev_inside && self.prev_s < 0.0 && params.wall_search > 0 {
                // Leaving the domain: search the wall between the last inside sample and here.
                self.in_t = self.prev_t;
                if self.prev_skipped {
                    // Its inside end skipped its SDF query: take it first.
                    self.wall = Wall::ExitEnd;
                    self.t = self.in_t;
                    return;
                }
                self.in_s = self.prev_s;
                self.wall = Wall::Exit;
                self.wall_left = params.wall_search;
                self.t = self.wall_aim();
                return;
            }
            self.leave(params);
        }
    }

    /// The SDF `s` at the exit bracket's inside end ([`Wall::ExitEnd`]): the wall search goes
    /// on from it as from a queried inside sample; should it lie outside after all (an SDF
    /// that broke the ball's trust), the ray sphere-traces on from the outside sample, as
    /// when there is no bracket to search.
    fn exit_end(&mut self, s: f32, params: &MarchParams) {
        if s < 0.0 {
            self.in_s = s;
            self.wall = Wall::Exit;
            self.wall_left = params.wall_search;
            self.t = self.wall_aim();
        } else {
            self.wall = Wall::None;
            self.leave(params);
        }
    }

    /// An inside sample (SDF `s` ≤ 0): whether its value is needed (not while the wall
    /// search aims elsewhere).
    fn inside_sdf(&mut self, s: f32, params: &MarchParams) -> bool {
        match self.wall {
            Wall::Entry => self.wall = Wall::None,
            Wall::Exit => self.wall = Wall::ExitSample,
            Wall::None | Wall::ExitSample | Wall::ExitEnd => {
                if !self.prev_inside && self.out_s > 0.0 && s < 0.0 && params.wall_search > 0 {
                    // Entering the domain: search the wall between the last outside sample and
                    // here before taking a value.
                    self.in_t = self.t;
                    self.in_s = s;
                    self.wall = Wall::Entry;
                    self.wall_left = params.wall_search;
                    self.t = self.wall_aim();
                    return false;
                }
            }
        }
        // The ball of radius κ·|s| holds no point outside the domain. (The max, a no-op for
        // s ≤ 0, keeps a shader compiler from fusing the product into a multiply-add.)
        self.inside_to = self.t + (params.kappa * -s).max(0.0);
        self.value_queries += 1;
        true
    }

    /// Under [`Retraction::History`] in a coarse pass (`cover_half_angle` > 0): extends
    /// [`Self::cover`] by the ball of radius `radius` around the current sample, which holds
    /// no hit ([`Cover::extend`] at the pass's half pixel angle), and the probes at theirs.
    #[inline]
    fn extend_covers(&mut self, radius: f32, params: &MarchParams) {
        if params.cover_half_angle <= 0.0 || radius.is_nan() || radius <= 0.0 {
            return;
        }
        let queries = self.steps + self.value_queries;
        self.cover
            .extend(self.t, radius, params.cover_half_angle, queries);
        for (probe, &half) in self.probes.iter_mut().zip(&params.probe_half_angles) {
            probe.extend(self.t, radius, half, queries);
        }
    }

    /// [`Self::extend_covers`] for an outside sample's rescue: each cover, own and probed, by
    /// the value ball of radius `big` where it joins that cover, else by the SDF ball `small`
    /// ([`Cover::extend_rescued`]).
    #[inline]
    fn extend_covers_rescued(&mut self, small: f32, big: f32, params: &MarchParams) {
        if params.cover_half_angle <= 0.0 {
            return;
        }
        let queries = self.steps + self.value_queries;
        self.cover
            .extend_rescued(self.t, small, big, params.cover_half_angle, queries);
        for (probe, &half) in self.probes.iter_mut().zip(&params.probe_half_angles) {
            probe.extend_rescued(self.t, small, big, half, queries);
        }
    }

    /// Ends the cover, own and probed, at a crossing: nothing past it is covered.
    #[inline]
    fn end_cover(&mut self) {
        self.cover.covering = false;
        for probe in &mut self.probes {
            probe.covering = false;
        }
    }

    /// Sphere-traces on from the last outside sample: `t = out_t + max(κ·s, ε)`.
    #[inline]
    fn leave(&mut self, params: &MarchParams) {
        self.prev_inside = false;
        self.t = self.out_t + (params.kappa * self.out_s).max(params.epsilon);
    }

    /// The wall search's next candidate: the depth where the SDF, linear between the inside end
    /// `(in_t, in_s ≤ 0)` and the outside end `(out_t, out_s > 0)`, is [`WALL_AIM`] × `in_s`
    /// (just inside the wall; the inside end itself when `in_s` = 0). Nothing divides by zero:
    /// `out_s − in_s > 0`.
    #[inline]
    pub fn wall_aim(&self) -> f32 {
        let aim = WALL_AIM * self.in_s;
        self.in_t + (self.out_t - self.in_t) * ((aim - self.in_s) / (self.out_s - self.in_s))
    }

    /// Takes the value sample (normalised) of the current step, inside the domain, where the
    /// local slope bound is `local`.
    #[inline]
    pub fn on_value(&mut self, v: f32, local: LocalBound, params: &MarchParams) {
        let r = v - params.iso;
        if self.rescue {
            // An outside sample's rescue: the value ball around the box's nearest point,
            // shrunk by the distance to it, holds no domain point where the value crosses
            // (the segment between two points of the convex box lies in the domain, where L
            // holds); the SDF ball holds no domain point at all. Each cover takes the value ball
            // where it joins the cover, else the SDF ball (`Cover::extend_rescued`).
            self.rescue = false;
            let s = self.cur_s;
            let value_ball = params.safe_radius(r, local) - self.rescue_gap;
            self.extend_covers_rescued(params.kappa * s, value_ball, params);
            self.outside(s, params);
            return;
        }
        let exit_sample = self.wall == Wall::ExitSample;
        self.wall = Wall::None;
        if self.prev_inside {
            let dt = self.t - self.prev_t;
            if dt > 0.0 {
                self.slope = (r - self.prev_r) / dt;
            }
            if (self.prev_r <= 0.0) != (r <= 0.0) {
                // The crossing lies between the last two samples: nothing past them is covered.
                self.end_cover();
                if !params.refine {
                    self.status = RayStatus::Hit;
                    self.t_hit = self.t;
                    return;
                }
                self.far_t = self.t;
                self.far_r = r;
                self.t_hit = self.secant();
                if params.refine_iterations == 0 {
                    self.status = RayStatus::Hit;
                } else {
                    self.refine_left = params.refine_iterations;
                }
                return;
            }
        }
        if params.cover_half_angle > 0.0 {
            // No crossing within |f − iso| / L (or the local bound's reach).
            self.extend_covers(params.safe_radius(r, local), params);
        }
        if exit_sample {
            // The wall where the ray left held no crossing: on from the outside end.
            self.leave(params);
            return;
        }
        self.prev_inside = true;
        self.prev_r = r;
        self.prev_t = self.t;
        self.prev_s = self.cur_s;
        self.prev_skipped = self.cur_skipped;
        self.t += params.inside_step(r, local);
    }

    /// Whether the ray is refining a hit: its next query is a value at `t_hit`, no step.
    #[inline]
    pub fn refining(&self) -> bool {
        self.refine_left > 0
    }

    /// The linear interpolation of the residual's zero in the bracket `[prev_t, far_t]` (whose
    /// ends' residuals differ in sign, so nothing divides by zero).
    #[inline]
    fn secant(&self) -> f32 {
        self.prev_t + (self.far_t - self.prev_t) * (self.prev_r / (self.prev_r - self.far_r))
    }

    /// Takes the value sample (normalised) at `t_hit` of a refining ray: one regula falsi step.
    /// The sample replaces the bracket's end whose residual has its sign; the new interpolation
    /// is the next query, or the hit after the last iteration.
    #[inline]
    pub fn on_refine_value(&mut self, v: f32, params: &MarchParams) {
        let r = v - params.iso;
        self.value_queries += 1;
        if (self.prev_r <= 0.0) == (r <= 0.0) {
            self.prev_t = self.t_hit;
            self.prev_r = r;
        } else {
            self.far_t = self.t_hit;
            self.far_r = r;
        }
        self.t_hit = self.secant();
        self.refine_left -= 1;
        if self.refine_left == 0 {
            self.status = RayStatus::Hit;
        }
    }

    /// The furthest depth this ray reached, which the cascade hands down: the last sample of a
    /// hit, the exit (or where it gave up) for a miss.
    pub fn reached(&self) -> f32 {
        match self.status {
            RayStatus::Hit => self.t,
            _ => self.t.min(self.t_exit),
        }
    }
}

/// Marches one ray to the end with single-point queries ([`Scene::sdf_at`],
/// [`Scene::value_at`]): the contract in its plainest form, one lane of the [`RayLoop`], against
/// which the batched backends are tested. No shading.
pub fn march_ray(
    scene: &Scene,
    params: &MarchParams,
    origin: Vec3,
    dir: Vec3,
    t_start: f32,
    t_exit: f32,
) -> RayState {
    let mut lane = [Lane::with_ray(
        0,
        origin,
        dir,
        RayState::start(params, origin, dir, (t_start, t_exit), f32::NEG_INFINITY),
    )];
    let mut fields = PointFields {
        sdf: |p| scene.sdf_at(p),
        value: |p| scene.value_at(p),
    }
    .with_bounds(|p| LocalBound::of(scene, p));
    RayLoop::new().march(&mut fields, params, &mut lane, false);
    lane[0].ray
}

/// The six points of the central-difference normal at `p` with step `h`: ±x, ±y, ±z.
pub fn gradient_points(p: Vec3, h: f32) -> [Vec3; 6] {
    [
        p + Vec3::X * h,
        p - Vec3::X * h,
        p + Vec3::Y * h,
        p - Vec3::Y * h,
        p + Vec3::Z * h,
        p - Vec3::Z * h,
    ]
}

/// Value queries shading costs per hit.
pub const SHADE_QUERIES: u32 = 6;

/// The surface colour (linear RGB) before lighting.
pub const SURFACE: [f32; 3] = [0.32, 0.56, 0.88];
/// The background colour (RGBA8).
pub const BACKGROUND: [u8; 4] = [255, 255, 255, 255];

/// Headlight shading from the six central-difference samples `f(p ± h·e_i)`: two-sided Lambert
/// plus a small specular term, light at the eye. A vanishing gradient faces the camera.
pub fn shade(samples: [f32; 6], dir: Vec3) -> [u8; 4] {
    let g = Vec3::new(
        samples[0] - samples[1],
        samples[2] - samples[3],
        samples[4] - samples[5],
    );
    let len = g.length();
    let n = if len > 0.0 && len.is_finite() {
        g / len
    } else {
        -dir
    };
    let ndotv = n.dot(-dir).abs();
    let spec = ndotv.powi(32) * 0.3;
    let c = |b: f32| {
        let v = (b * (0.15 + 0.85 * ndotv) + spec).clamp(0.0, 1.0);
        (v * 255.0 + 0.5) as u8
    };
    [c(SURFACE[0]), c(SURFACE[1]), c(SURFACE[2]), 255]
}

/// Checks a camera can be rendered, as an error of this crate.
pub fn check_camera(camera: &Camera) -> Result<()> {
    camera.validate().map_err(Error::from)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::MarchMode;

    #[test]
    fn sphere_interval_cases() {
        let (t0, t1) = sphere_interval(Vec3::new(0.0, 0.0, 3.0), -Vec3::Z).unwrap();
        assert!((t0 - 2.0).abs() < 1e-6 && (t1 - 4.0).abs() < 1e-6);
        // Inside: starts at 0.
        let (t0, t1) = sphere_interval(Vec3::ZERO, Vec3::X).unwrap();
        assert_eq!(t0, 0.0);
        assert!((t1 - 1.0).abs() < 1e-6);
        // Behind the camera, and a clean miss.
        assert!(sphere_interval(Vec3::new(0.0, 0.0, 3.0), Vec3::Z).is_none());
        assert!(sphere_interval(Vec3::new(0.0, 2.0, 3.0), -Vec3::Z).is_none());
        // Grazing: tangent ray has a (near-)empty interval, never NaN.
        let (t0, t1) = sphere_interval(Vec3::new(0.0, 1.0 - 1e-7, 3.0), -Vec3::Z).unwrap();
        assert!(t0.is_finite() && t1 >= t0 && (t1 - t0) < 0.01);
    }

    #[test]
    fn inside_step_never_divides_by_zero() {
        let mut p =
            MarchParams::new(&Scene::tangle(), &RenderSettings::mode(MarchMode::Adaptive)).unwrap();
        let none = LocalBound::NONE;
        assert!(p.inside_step(0.5, none) > p.delta);
        assert_eq!(p.inside_step(0.0, none), p.delta);
        p.lipschitz = 0.0;
        assert_eq!(p.inside_step(0.0, none), p.delta);
        assert_eq!(p.inside_step(0.1, none), f32::INFINITY);
        let flat = LocalBound {
            relative: 0.0,
            side: 0.25,
        };
        assert_eq!(p.inside_step(0.0, flat), 0.25);
        p.adaptive = false;
        assert_eq!(p.inside_step(0.5, none), p.delta);
    }

    /// A local bound lengthens a step only up to one brick side, never shortens one, and the
    /// global step wins where it is longer.
    #[test]
    fn a_local_bound_lengthens_steps_within_a_brick() {
        let p =
            MarchParams::new(&Scene::tangle(), &RenderSettings::mode(MarchMode::Adaptive)).unwrap();
        let r = 40.0 * p.delta * p.lipschitz;
        let global = p.inside_step(r, LocalBound::NONE);
        assert!((global - 40.0 * p.delta).abs() < 1e-5 * global);
        let quarter = LocalBound {
            relative: 0.25,
            side: 1.0,
        };
        assert!((p.inside_step(r, quarter) - 4.0 * global).abs() < 1e-5 * global);
        let short_brick = LocalBound {
            relative: 0.25,
            side: 2.0 * global,
        };
        assert_eq!(p.inside_step(r, short_brick), 2.0 * global);
        let tiny_brick = LocalBound {
            relative: 0.25,
            side: global / 8.0,
        };
        assert_eq!(p.inside_step(r, tiny_brick), global);
        let steeper = LocalBound {
            relative: 4.0,
            side: 1.0,
        };
        assert_eq!(p.inside_step(r, steeper), global);
        let flat = LocalBound {
            relative: 0.0,
            side: 2.0 * global,
        };
        assert_eq!(p.inside_step(r, flat), 2.0 * global);
    }

    /// A sphere of radius 9.5 + δ/2 around (0, 0, 10) crosses the ray down the z axis δ/2
    /// inside the face z = 0.5 of a box. Sphere tracing at κ = 0.9 stops 0.005 short of the face
    /// and steps ε = δ: without the wall search the first inside sample lands past the crossing
    /// and it is lost; with it the ray enters at the wall, hits within δ/4 of the crossing, and
    /// pays one SDF query (a step). Leaving: from inside the box, fixed steps park a sample just
    /// before the sphere's cap δ/2 before the face and the next lands outside; the exit search
    /// finds it.
    #[test]
    fn the_wall_search_brackets_crossings_next_to_the_wall() {
        let delta = 1.0 / 64.0;
        let scene = Scene {
            value: nif_core::ValueField::Analytic(nif_core::AnalyticValue::Radial {
                centre: [0.0, 0.0, 10.0],
            }),
            domain: nif_core::DomainSdf::Analytic(nif_core::AnalyticSdf::Box {
                centre: [0.0; 3],
                half_extents: [0.5; 3],
            }),
            norm: nif_core::Normalisation {
                centre: [0.0; 3],
                radius: 1.0,
                vmin: 9.0,
                vmax: 11.0,
            },
            iso: 9.5 + delta / 2.0,
            lipschitz: 0.5,
            step_delta: delta,
            bricks: None,
        };
        // The ray marched without the wall search, and with it as `with` has it.
        let without_and_with = |with: RenderSettings, o, dir, t0, t1| {
            let without = RenderSettings {
                wall_search: 0,
                ..with
            };
            [without, with].map(|s| {
                let params = MarchParams::new(&scene, &s).unwrap();
                march_ray(&scene, &params, o, dir, t0, t1)
            })
        };
        let crossing = 3.0 - (0.5 - delta / 2.0);
        let o = Vec3::new(0.0, 0.0, 3.0);
        let (t0, t1) = sphere_interval(o, -Vec3::Z).unwrap();
        for mode in MarchMode::ALL {
            // The search of a wall the SDF finds, not the clipped box's.
            let with = RenderSettings {
                kappa: Some(0.9),
                box_clip: BoxClip::Off,
                ..RenderSettings::mode(mode)
            };
            let [old, new] = without_and_with(with, o, -Vec3::Z, t0, t1);
            assert_eq!(old.status, RayStatus::Miss, "{mode:?}: {old:?}");
            assert_eq!(new.status, RayStatus::Hit, "{mode:?}: {new:?}");
            assert!(
                (new.t_hit - crossing).abs() < delta / 4.0,
                "{mode:?}: {new:?}"
            );
            assert!(new.steps <= old.steps + 2, "{mode:?}: {new:?} vs {old:?}");
        }
        // The exit: from inside the box looking down +z at the sphere's near cap at z = 0.5 − δ/2.
        let o = Vec3::new(0.0, 0.0, 0.3);
        let (_, t1) = sphere_interval(o, Vec3::Z).unwrap();
        let crossing = 0.5 - delta / 2.0 - 0.3;
        let with = RenderSettings::mode(MarchMode::Baseline).unclipped();
        let [old, new] = without_and_with(with, o, Vec3::Z, 0.0, t1);
        assert_eq!(old.status, RayStatus::Miss, "{old:?}");
        assert_eq!(new.status, RayStatus::Hit, "{new:?}");
        assert!((new.t_hit - crossing).abs() < delta / 4.0, "{new:?}");
        // Clipped to the box, both crossings are bracketed with no search and no SDF query:
        // the entry's first sample and the exit's last lie on the wall.
        for (o, dir, crossing) in [
            (
                Vec3::new(0.0, 0.0, 3.0),
                -Vec3::Z,
                3.0 - (0.5 - delta / 2.0),
            ),
            (Vec3::new(0.0, 0.0, 0.3), Vec3::Z, 0.5 - delta / 2.0 - 0.3),
        ] {
            let (t0, t1) = sphere_interval(o, dir).unwrap();
            for mode in MarchMode::ALL {
                let clipped = RenderSettings {
                    wall_search: 0,
                    ..RenderSettings::mode(mode)
                };
                let params = MarchParams::new(&scene, &clipped).unwrap();
                assert!(params.clip_box.is_some());
                let ray = march_ray(&scene, &params, o, dir, t0, t1);
                assert_eq!(ray.status, RayStatus::Hit, "{mode:?}: {ray:?}");
                assert!(
                    (ray.t_hit - crossing).abs() < delta / 4.0,
                    "{mode:?}: {ray:?}"
                );
                assert_eq!(ray.steps, 0, "{mode:?}: no SDF query");
            }
        }
    }

    /// A ray clipped to the box: the slab interval (an axis it runs parallel to included), the
    /// miss of a ray that passes the box, and a march that starts on the near wall, ends on the
    /// far wall and queries no SDF.
    #[test]
    fn a_clipped_ray_marches_from_wall_to_wall() {
        let b = WallBox {
            min: [-0.5, -0.25, -0.5],
            max: [0.5, 0.25, 0.5],
        };
        let (t0, t1) = b
            .ray_interval(Vec3::new(0.0, 0.0, 3.0), -Vec3::Z, 0.0)
            .unwrap();
        assert_eq!((t0, t1), (2.5, 3.5));
        // Grown by 0.1 on every side.
        let (g0, g1) = b
            .ray_interval(Vec3::new(0.0, 0.0, 3.0), -Vec3::Z, 0.1)
            .unwrap();
        assert!((g0 - 2.4).abs() < 1e-6 && (g1 - 3.6).abs() < 1e-6);
        // Parallel to the x and y slabs: inside them bounds nothing, outside misses.
        assert!(
            b.ray_interval(Vec3::new(0.0, 0.3, 3.0), -Vec3::Z, 0.0)
                .is_none()
        );
        assert!(
            b.ray_interval(Vec3::new(0.0, 0.3, 3.0), -Vec3::Z, 0.1)
                .is_some()
        );
        // A diagonal ray through the corner region, and one that passes the box.
        let d = Vec3::new(1.0, 0.1, 0.0).normalize();
        assert!(b.ray_interval(Vec3::new(-1.0, 0.2, 0.0), d, 0.0).is_none());
        assert!(b.ray_interval(Vec3::new(-1.0, 0.1, 0.0), d, 0.0).is_some());
        assert!(
            b.clip(Vec3::new(0.0, 0.0, 3.0), -Vec3::Z, (2.0, 2.4))
                .is_none()
        );
        assert_eq!(
            b.clip(Vec3::new(0.0, 0.0, 3.0), -Vec3::Z, (2.0, 3.0)),
            Some((2.5, 3.0))
        );

        // The tangle's cube, from outside: the samples run from its near wall to its far wall.
        let scene = Scene::tangle();
        let params = MarchParams::new(&scene, &RenderSettings::mode(MarchMode::Baseline)).unwrap();
        let clip = params.clip_box.unwrap();
        let o = Vec3::new(0.05, 0.02, 3.0);
        let (s0, s1) = sphere_interval(o, -Vec3::Z).unwrap();
        let (c0, c1) = clip.clip(o, -Vec3::Z, (s0, s1)).unwrap();
        let mut ray = RayState::start(&params, o, -Vec3::Z, (s0, s1), f32::NEG_INFINITY);
        assert_eq!((ray.t, ray.t_exit), (c0, c1));
        let mut depths = Vec::new();
        while let Some(step) = ray.begin_step(&params) {
            let Step::Inside(t) = step else {
                panic!("an SDF query: {step:?}");
            };
            depths.push(t);
            // A field with no crossing: every sample is marched to the end.
            ray.on_value(params.iso + 1.0, LocalBound::NONE, &params);
        }
        assert_eq!(ray.status, RayStatus::Miss);
        assert_eq!(ray.steps, 0);
        assert_eq!(depths.first(), Some(&c0));
        assert_eq!(depths.last(), Some(&c1), "the last sample on the far wall");
        assert!(depths.windows(2).all(|w| w[1] > w[0]));
        // After an infinite step (L = 0, adaptive: a constant field) no sample on the wall.
        let flat = MarchParams {
            lipschitz: 0.0,
            adaptive: true,
            ..params
        };
        let mut ray = RayState::start(&flat, o, -Vec3::Z, (s0, s1), f32::NEG_INFINITY);
        let mut samples = 0;
        while let Some(Step::Inside(_)) = ray.begin_step(&flat) {
            samples += 1;
            ray.on_value(flat.iso + 1e-5, LocalBound::NONE, &flat);
        }
        assert_eq!((ray.status, samples), (RayStatus::Miss, 1));
        // A lower cap stops the samples and counts the ray as capped.
        let capped = MarchParams {
            max_steps: 3,
            ..params
        };
        let mut ray = RayState::start(&capped, o, -Vec3::Z, (s0, s1), f32::NEG_INFINITY);
        while ray.begin_step(&capped).is_some() {
            ray.on_value(params.iso + 1.0, LocalBound::NONE, &capped);
        }
        assert_eq!(ray.skipped, 3);
        assert!(crate::frame::is_capped(ray.steps, false, 3));
    }

    /// A clipped ray's cover starts where its tube first meets the box, before its own entry
    /// (a finer ray through the tube may enter earlier), and once it reaches the far wall of
    /// the tube's box it covers the rest of the tube (+∞), which the cascade hands down.
    #[test]
    fn a_clipped_ray_covers_its_tube_from_where_it_meets_the_box() {
        let scene = Scene::tangle();
        // Only under `all` do coarse passes clip (and track covers while clipped).
        let all = RenderSettings {
            box_clip: BoxClip::All,
            ..RenderSettings::default()
        };
        let shown = RenderSettings {
            box_clip: BoxClip::Shown,
            ..RenderSettings::default()
        };
        let shown = MarchParams::new(&scene, &shown).unwrap();
        assert!(shown.for_pass(false, 0.02, true).clip_box.is_none());
        assert!(shown.for_pass(true, 0.02, false).clip_box.is_some());
        let params = MarchParams::new(&scene, &all)
            .unwrap()
            .for_pass(false, 0.02, true);
        let clip = params.clip_box.unwrap();
        let half = params.cover_half_angle;
        // Face on, the cone's rays enter the near face no sooner than this ray.
        let o = Vec3::new(0.05, 0.02, 3.0);
        let interval = sphere_interval(o, -Vec3::Z).unwrap();
        let (c0, _) = clip.clip(o, -Vec3::Z, interval).unwrap();
        let ray = RayState::start(&params, o, -Vec3::Z, interval, f32::NEG_INFINITY);
        assert_eq!(ray.cover.covered, c0);
        // Oblique: every ray within the half angle enters no sooner than the cover starts and
        // leaves no later than `clear_from` (sampled on the cone's rim and inside it).
        let dir = Vec3::new(0.15, 0.05, -1.0).normalize();
        let interval = sphere_interval(o, dir).unwrap();
        let (c0, c1) = clip.clip(o, dir, interval).unwrap();
        let ray = RayState::start(&params, o, dir, interval, f32::NEG_INFINITY);
        assert!(ray.cover.covered < c0 && c0 - ray.cover.covered < 4.0 * c0 * half);
        assert!(ray.cover.clear_from >= c1 && ray.cover.clear_from - c1 < 4.0 * c1 * half);
        let (u, v) = (
            dir.any_orthonormal_vector(),
            dir.cross(dir.any_orthonormal_vector()),
        );
        let (mut earliest, mut latest) = (f32::INFINITY, f32::NEG_INFINITY);
        for k in 0..720 {
            let a = k as f32 * std::f32::consts::TAU / 720.0;
            for f in [1.0, 0.5] {
                let off = f * half;
                let d = (dir * off.cos() + (u * a.cos() + v * a.sin()) * off.sin()).normalize();
                if let Some((e0, e1)) = clip.ray_interval(o, d, 0.0) {
                    earliest = earliest.min(e0);
                    latest = latest.max(e1);
                }
            }
        }
        assert!(
            earliest >= ray.cover.covered,
            "{earliest} < {:?}",
            ray.cover
        );
        assert!(latest <= ray.cover.clear_from, "{latest} > {:?}", ray.cover);
        assert!(earliest - ray.cover.covered < 0.1 * (c0 - ray.cover.covered) + 1e-4);
        // The probes, at finer angles, start later.
        assert!(ray.probes[0].covered > ray.cover.covered);
        assert!(ray.probes[1].covered > ray.probes[0].covered);
        // What it was handed past that is covered already.
        let handed = RayState::start(&params, o, dir, interval, c0 + 0.1);
        assert_eq!(handed.cover.covered, c0 + 0.1);
        // A ball that joins the cover and reaches past `clear_from` covers the rest of the tube.
        let mut c = ray.cover;
        c.extend(c0, 10.0, half, 1);
        assert_eq!(c.covered, f32::INFINITY);
        let lod =
            crate::cascade::LodCascade::new(&nif_core::Camera::orbit(0.0, 0.0, 3.0, 8, 8), &all);
        let mut done = ray;
        done.cover = c;
        done.status = RayStatus::Miss;
        assert_eq!(lod.handed_depth(&done, 0.02, &params), f32::INFINITY);
        // A ball that leaves a gap after the start ends it there.
        let mut c = ray.cover;
        c.extend(c0 + 0.5, 0.1, half, 1);
        assert!(!c.covering && c.covered == ray.cover.covered);
    }

    /// Under the step history each ball extends the covered depth by its reach across the
    /// finer rays' tube; a ball that starts past it leaves a gap that ends the cover, and so
    /// does a crossing; a pass that does not track (the last) leaves the start.
    #[test]
    fn a_ray_covers_its_samples_balls_until_a_gap() {
        let scene = Scene::tangle();
        let history = RenderSettings {
            retraction: Retraction::History,
            ..RenderSettings::default()
        };
        let mut params = MarchParams::new(&scene, &history).unwrap();
        assert!(params.history);
        // Inside samples take their value at once (no search for the wall).
        params.wall_search = 0;
        let coarse = params.for_pass(false, 0.02, true);
        assert_eq!(coarse.cover_half_angle, 0.01);
        assert_eq!(coarse.probe_half_angles, [0.005, 0.0025]);
        assert_eq!(params.for_pass(true, 0.02, true).cover_half_angle, 0.0);
        assert_eq!(
            params.for_pass(true, 0.02, true).probe_half_angles,
            [0.0; PROBES]
        );
        assert_eq!(
            params.for_pass(false, 0.02, false).probe_half_angles,
            [0.0; PROBES]
        );
        // An inside sample at depth `t` (the ray's own when None) with residual `k`·L.
        let inside = |ray: &mut RayState, t: Option<f32>, k: f32| {
            if let Some(t) = t {
                ray.t = t;
            }
            assert!(ray.on_sdf(-0.1, &coarse));
            ray.on_value(coarse.iso + k * coarse.lipschitz, LocalBound::NONE, &coarse);
        };
        let mut ray = RayState::new(2.0, 4.0);
        // Outside, s = 0.5: the ball covers 2 ± √(0.25 − (2.5 · 0.01)²).
        assert!(!ray.on_sdf(0.5, &coarse));
        let c = ((0.5f32 - 0.025) * (0.5 + 0.025)).sqrt();
        assert_eq!(ray.cover.covered, 2.0 + c);
        // Queries counted (no step begun here: only the value queries below count).
        assert_eq!(ray.cover.covered_at, 0);
        assert_eq!(ray.t, 2.5);
        // The probes' thinner tubes are covered further by the same ball.
        let c_probe = ((0.5f32 - 0.0125) * (0.5 + 0.0125)).sqrt();
        assert_eq!(ray.probes[0].covered, 2.0 + c_probe);
        assert!(ray.probes[1].covered > ray.probes[0].covered);
        // Inside, a residual of L · 0.3: the ball reaches back past the cover and extends it.
        inside(&mut ray, None, 0.3);
        assert!(ray.cover.covered > 2.7 && ray.cover.covering, "{ray:?}");
        // A ball too small to reach the finer rays is passed over; one that starts past the
        // cover ends it.
        let (covered, covered_at) = (ray.cover.covered, ray.cover.covered_at);
        assert_eq!(covered_at, 1);
        inside(&mut ray, Some(covered + 0.005), 0.01);
        assert_eq!(
            (ray.cover.covered, ray.cover.covering),
            (covered, true),
            "{ray:?}"
        );
        // The finest probe's tube, 4 times thinner (ρ ≈ 0.007 < 0.01), is reached and covered.
        assert!(ray.probes[1].covered > covered + 0.01, "{ray:?}");
        inside(&mut ray, Some(covered + 0.05), 0.04);
        assert_eq!(
            (ray.cover.covered, ray.cover.covering),
            (covered, false),
            "{ray:?}"
        );
        // What the cover last grew at stays: the queries after it are a finer ray's walk.
        assert_eq!(ray.cover.covered_at, covered_at);
        // The probe covers on past the gap (0.05 − 0.04 < its reach); the middle one, whose
        // tube the small ball did not reach, leaves the same gap.
        assert!(ray.probes[1].covering, "{ray:?}");
        assert!(ray.probes[1].covered > covered + 0.08, "{ray:?}");
        assert_eq!(ray.probes[1].covered_at, 3);
        assert!(!ray.probes[0].covering, "{ray:?}");
        // A crossing ends it too.
        let mut ray = RayState::new(2.0, 4.0);
        inside(&mut ray, None, 0.3);
        assert!(ray.cover.covering);
        inside(&mut ray, None, -0.3);
        assert_eq!(ray.status, RayStatus::Hit);
        assert!(!ray.cover.covering);
        assert!(ray.probes.iter().all(|p| !p.covering), "{ray:?}");
        // Not tracked: the start.
        let mut ray = RayState::new(2.0, 4.0);
        assert!(!ray.on_sdf(0.5, &params));
        assert_eq!((ray.cover.covered, ray.cover.covering), (2.0, true));
    }

    #[test]
    fn hits_are_never_outside_the_domain() {
        // A value field with its isosurface everywhere outside the domain: the cube's complement.
        let scene = Scene::analytic(
            nif_core::AnalyticValue::Radial { centre: [0.0; 3] },
            nif_core::AnalyticSdf::Sphere {
                centre: [0.0; 3],
                radius: 1.0,
            },
            2.0,
            9,
        )
        .unwrap();
        let params = MarchParams::new(&scene, &RenderSettings::mode(MarchMode::Baseline)).unwrap();
        let o = Vec3::new(0.0, 0.0, 3.0);
        let (t0, t1) = sphere_interval(o, -Vec3::Z).unwrap();
        let ray = march_ray(&scene, &params, o, -Vec3::Z, t0, t1);
        assert_eq!(ray.status, RayStatus::Miss);
    }

    /// Steps a ray once: its SDF `s` if the step queries it, else none; then its value residual
    /// `r` if the value is needed. Returns whether the step queried the SDF.
    fn step(ray: &mut RayState, params: &MarchParams, s: f32, r: f32) -> Option<bool> {
        let queried = match ray.begin_step(params)? {
            Step::Sdf(_) => {
                if !ray.on_sdf(s, params) {
                    return Some(true);
                }
                true
            }
            Step::Inside(_) => false,
        };
        ray.on_value(params.iso + r, LocalBound::NONE, params);
        Some(queried)
    }

    #[test]
    fn a_sample_inside_the_last_inside_ball_skips_its_sdf_query() {
        let scene = Scene::tangle();
        let on = MarchParams::new(
            &scene,
            &RenderSettings::mode(MarchMode::Baseline).unclipped(),
        )
        .unwrap();
        let off = MarchParams {
            inside_skip: false,
            ..on
        };
        let d = on.delta;
        assert_eq!(on.kappa, 1.0);
        // Inside at 0 with SDF −1.5δ: the sample at δ lies in its ball, the one at 2δ does not.
        let mut a = RayState::new(0.0, 1.0);
        let mut b = a;
        assert_eq!(step(&mut a, &on, -1.5 * d, 0.5), Some(true));
        assert_eq!(a.inside_to, 1.5 * d);
        assert_eq!(step(&mut b, &off, -1.5 * d, 0.5), Some(true));
        assert_eq!(step(&mut a, &on, f32::NAN, 0.5), Some(false));
        assert_eq!(step(&mut b, &off, -0.5 * d, 0.5), Some(true));
        assert_eq!((a.steps, a.skipped, a.value_queries), (1, 1, 2));
        assert_eq!((b.steps, b.skipped, b.value_queries), (2, 0, 2));
        assert!(a.prev_skipped && !b.prev_skipped);
        // Outside at 2δ: the skipped sample's SDF is queried first, then the wall search aims
        // from it exactly as the ray that queried it does.
        assert_eq!(step(&mut a, &on, 0.3, f32::NAN), Some(true));
        assert_eq!((a.wall, a.t), (Wall::ExitEnd, d));
        assert_eq!(step(&mut b, &off, 0.3, f32::NAN), Some(true));
        assert_eq!(b.wall, Wall::Exit);
        assert_eq!(step(&mut a, &on, -0.5 * d, f32::NAN), Some(true));
        assert_eq!((a.wall, a.in_t, a.in_s), (Wall::Exit, b.in_t, b.in_s));
        assert_eq!(a.t, b.t);
        assert!(a.t > d && a.t < 2.0 * d, "{a:?}");
        // One SDF query fewer for the skipped sample, one more at the wall: the same queries.
        assert_eq!(a.steps + a.value_queries, b.steps + b.value_queries);
        // Where the queried SDF says the skipped sample was outside after all, the ray
        // sphere-traces on from the outside sample as it would with nothing to search.
        let mut c = RayState::new(0.0, 1.0);
        step(&mut c, &on, -1.5 * d, 0.5);
        step(&mut c, &on, f32::NAN, 0.5);
        step(&mut c, &on, 0.3, f32::NAN);
        assert_eq!(step(&mut c, &on, 0.01, f32::NAN), Some(true));
        assert_eq!((c.wall, c.prev_inside), (Wall::None, false));
        assert_eq!(c.t, 2.0 * d + 0.3);
    }

    #[test]
    fn a_ray_that_skips_its_sdf_queries_still_reaches_the_cap() {
        let scene = Scene::tangle();
        let mut params = MarchParams::new(
            &scene,
            &RenderSettings::mode(MarchMode::Baseline).unclipped(),
        )
        .unwrap();
        params.max_steps = 3;
        // A ball that holds the whole ray, and a value that never crosses.
        let mut ray = RayState::new(0.0, 1.0);
        let mut iterations = 0;
        while step(&mut ray, &params, -100.0, 0.5).is_some() {
            iterations += 1;
        }
        assert_eq!((ray.steps, ray.skipped, iterations), (3, 3, 6));
        assert_eq!(ray.status, RayStatus::Miss);
        assert!(crate::frame::is_capped(ray.steps, false, params.max_steps));
    }
}
