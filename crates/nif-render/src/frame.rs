//! What every backend returns: per-pixel colour, depth, hit flag and exact counts, plus totals
//! per pass and per frame. Counts are exact, so two backends can be compared number for number.

use serde::{Deserialize, Serialize};

use crate::march::RayStatus;
use crate::ray_loop::PixelResult;
use crate::settings::MarchMode;

/// Totals of one pass of the cascade (or the only pass without it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PassStats {
    /// Pass width in pixels.
    pub width: u32,
    /// Pass height in pixels.
    pub height: u32,
    /// Rays that hit the isosurface.
    pub hits: u64,
    /// Steps of every ray.
    pub steps: u64,
    /// SDF queries (one per step).
    pub sdf_queries: u64,
    /// Value queries (marching, plus shading in the last pass).
    pub value_queries: u64,
    /// Rays that used every one of the pass's `max_steps` steps without a hit ([`is_capped`]):
    /// the step cap, not the ray, decided where they stopped.
    #[serde(default)]
    pub capped: u64,
}

/// Whether a ray of `steps` steps that did (`hit`) or did not hit ran into the step cap
/// `max_steps`: it is not a hit and took every step it was allowed. Defined on what every
/// backend's per-pixel record holds (steps and the hit flag), so all of them count the same rays.
/// A ray whose last allowed step also left the sphere (or the domain for good) counts as capped
/// too: the record cannot tell it from one stopped mid-march, and it is rare (one step's worth
/// of rays), so the count errs towards warning.
#[inline]
pub fn is_capped(steps: u32, hit: bool, max_steps: u32) -> bool {
    !hit && steps >= max_steps
}

/// What to tell a user whose frame (or frames) had `capped` of `pixels` final pixels stop at the
/// step cap of `max_steps` steps a ray per pass, rendered in `mode`; `None` when none did. Every
/// front end (`nif render`, `nif eval`, `nif bench`) prints this one text.
pub fn step_cap_warning(
    capped: u64,
    pixels: u64,
    max_steps: u32,
    mode: MarchMode,
) -> Option<String> {
    if capped == 0 {
        return None;
    }
    let fewer = if mode.adaptive() {
        ""
    } else {
        ", or use a mode that takes fewer steps (--mode adaptive or combined)"
    };
    Some(format!(
        "{capped} of {pixels} pixels ({:.2} %) stopped at the step cap ({max_steps} steps a ray \
         per pass, {} mode) before they found the surface or left the domain: a surface behind \
         them may be missing. Raise the cap with --max-steps{fewer}",
        100.0 * capped as f64 / pixels.max(1) as f64,
        mode.name(),
    ))
}

impl PassStats {
    /// Queries of the pass (SDF and value): of a pass before the last, what its rays marched.
    pub fn queries(&self) -> u64 {
        self.sdf_queries + self.value_queries
    }

    /// The totals of one pass from its per-pixel results, marched with at most `max_steps` steps
    /// a ray ([`crate::march::MarchParams::max_steps`]).
    pub fn of(width: u32, height: u32, max_steps: u32, results: &[PixelResult]) -> Self {
        let mut p = Self {
            width,
            height,
            ..Self::default()
        };
        for px in results {
            let hit = px.ray.status == RayStatus::Hit;
            p.hits += u64::from(hit);
            p.capped += u64::from(is_capped(px.ray.steps, hit, max_steps));
            p.steps += u64::from(px.ray.steps);
            p.sdf_queries += u64::from(px.ray.steps);
            p.value_queries += u64::from(px.value_queries());
        }
        p
    }
}

/// Totals of a frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameStats {
    /// Pixels of the final image.
    pub pixels: u64,
    /// Pixels that show the isosurface.
    pub hits: u64,
    /// Steps over every pass.
    pub total_steps: u64,
    /// SDF queries over every pass.
    pub sdf_queries: u64,
    /// Value queries over every pass (shading included).
    pub value_queries: u64,
    /// Wall-clock seconds of the render (device work included).
    pub seconds: f64,
    /// Backend name (`cpu`, `wgpu`, `cuda`).
    pub backend: String,
    /// Device name (CPU model and thread count, or the GPU adapter).
    pub device: String,
    /// Marching mode.
    pub mode: String,
    /// Per-pass totals, coarsest first (of the passes that ran).
    pub passes: Vec<PassStats>,
    /// Whether the cascade gave up after its decision pass and marched the last pass from the
    /// sphere entry, skipping the coarse passes between ([`crate::cascade::LodCascade::falls_back`]).
    #[serde(default)]
    pub fell_back: bool,
    /// Pixels of the final image whose ray ran into the step cap ([`PassStats::capped`] of the
    /// last pass): a surface behind them may be missing. Coarse passes that hit the cap only
    /// hand a finer pass a later start, which marches on with a fresh budget, so they count in
    /// their [`PassStats`] but not here.
    #[serde(default)]
    pub capped: u64,
}

impl FrameStats {
    /// Appends the totals of the next pass (coarsest first) and adds them to the frame's; its
    /// capped rays become the frame's (the last pass pushed is the final image's).
    pub fn push_pass(&mut self, pass: PassStats) {
        self.capped = pass.capped;
        self.total_steps += pass.steps;
        self.sdf_queries += pass.sdf_queries;
        self.value_queries += pass.value_queries;
        self.passes.push(pass);
    }

    /// SDF plus value queries per final pixel.
    pub fn queries_per_pixel(&self) -> f64 {
        (self.sdf_queries + self.value_queries) as f64 / self.pixels.max(1) as f64
    }

    /// Steps per final pixel.
    pub fn steps_per_pixel(&self) -> f64 {
        self.total_steps as f64 / self.pixels.max(1) as f64
    }
}

/// One cascade pass's per-pixel records, row-major from the top-left pixel: what
/// [`crate::Renderer::render_passes`] keeps of every pass that ran, where a [`Frame`] keeps the
/// last pass's only (the parity tests compare every pass pixel by pixel).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PassPixels {
    /// Pass width.
    pub width: u32,
    /// Pass height.
    pub height: u32,
    /// Whether the ray hit the isosurface.
    pub hit: Vec<bool>,
    /// Steps (one SDF query each).
    pub steps: Vec<u32>,
    /// Value queries.
    pub value_queries: Vec<u32>,
}

impl PassPixels {
    /// The records of a `width × height` pass's results.
    pub fn from_results(width: u32, height: u32, results: &[PixelResult]) -> Self {
        Self {
            width,
            height,
            hit: results
                .iter()
                .map(|p| p.ray.status == RayStatus::Hit)
                .collect(),
            steps: results.iter().map(|p| p.ray.steps).collect(),
            value_queries: results.iter().map(PixelResult::value_queries).collect(),
        }
    }
}

/// A rendered frame, row-major from the top-left pixel. Per-pixel counts are those of the final
/// pass; the totals in [`FrameStats`] include every pass.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGBA8 colour.
    pub color: Vec<[u8; 4]>,
    /// Hit depth along the (unit) ray, normalised units; +∞ for misses.
    pub depth: Vec<f32>,
    /// Whether the pixel shows the isosurface.
    pub hit: Vec<bool>,
    /// Steps of the final pass.
    pub steps: Vec<u32>,
    /// SDF queries of the final pass.
    pub sdf_queries: Vec<u32>,
    /// Value queries of the final pass (shading included).
    pub value_queries: Vec<u32>,
    /// Totals.
    pub stats: FrameStats,
}

impl Frame {
    /// The frame of the final pass's per-pixel `results` (row-major, `width × height`), with
    /// `stats`' totals; sets [`FrameStats::pixels`] and [`FrameStats::hits`] from the results.
    pub fn from_results(
        width: u32,
        height: u32,
        results: &[PixelResult],
        mut stats: FrameStats,
    ) -> Self {
        // One walk over the results (92 bytes a pixel at 512² is 24 MB): a walk per field read
        // the whole array once for each of them.
        let n = results.len();
        let mut frame = Self {
            width,
            height,
            color: Vec::with_capacity(n),
            depth: Vec::with_capacity(n),
            hit: Vec::with_capacity(n),
            steps: Vec::with_capacity(n),
            sdf_queries: Vec::with_capacity(n),
            value_queries: Vec::with_capacity(n),
            stats: FrameStats::default(),
        };
        let mut hits = 0;
        for p in results {
            let hit = p.ray.status == RayStatus::Hit;
            hits += u64::from(hit);
            frame.color.push(p.color);
            frame.depth.push(p.depth());
            frame.hit.push(hit);
            frame.steps.push(p.ray.steps);
            frame.sdf_queries.push(p.ray.steps);
            frame.value_queries.push(p.value_queries());
        }
        stats.pixels = u64::from(width) * u64::from(height);
        stats.hits = hits;
        frame.stats = stats;
        frame
    }

    /// Queries per pixel, SDF and value together: what a heat map shows (a ray clipped to a box
    /// domain takes no step, so its steps alone would show nothing).
    pub fn queries(&self) -> Vec<u32> {
        self.sdf_queries
            .iter()
            .zip(&self.value_queries)
            .map(|(&s, &v)| s.saturating_add(v))
            .collect()
    }

    /// The fraction of pixels whose hit flag agrees with `other`'s (1 when sizes differ is never
    /// returned: different sizes agree on nothing).
    pub fn hit_agreement(&self, other: &Frame) -> f64 {
        if self.hit.len() != other.hit.len() || self.hit.is_empty() {
            return 0.0;
        }
        let same = self
            .hit
            .iter()
            .zip(&other.hit)
            .filter(|(a, b)| a == b)
            .count();
        same as f64 / self.hit.len() as f64
    }
}
