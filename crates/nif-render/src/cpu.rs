//! The CPU backend: the reference every other backend is held to.
//!
//! Each pass splits the image into 8×8 tiles, processed in parallel with rayon. Inside a tile the
//! 64 rays advance in lock-step, as a GPU wavefront would: the points of every ray that needs an
//! SDF sample are gathered and evaluated as one batch, then those that landed inside are
//! evaluated as one value batch. Per ray the logic is exactly [`RayState`]'s, so the result does not
//! depend on tiling, batching or thread count.

use std::time::Instant;

use nif_core::camera::CameraBasis;
use nif_core::{Camera, QueryScratch, Scene};
use rayon::prelude::*;

use crate::frame::{Frame, FrameStats, PassStats};
use crate::march::{
    self, MarchParams, RayState, RayStatus, SHADE_QUERIES, gradient_points, pass_sizes,
    retract_depth, shade, sphere_interval, upscale_min_pool,
};
use crate::settings::RenderSettings;
use crate::{BackendKind, Renderer, Result};

/// Tile side in pixels.
pub const TILE: u32 = 8;

/// The CPU reference renderer.
#[derive(Debug, Clone)]
pub struct CpuRenderer {
    device: String,
}

impl Default for CpuRenderer {
    fn default() -> Self {
        Self::new()
    }
}

impl CpuRenderer {
    /// A renderer on rayon's global thread pool.
    pub fn new() -> Self {
        let model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        Self {
            device: format!("{model} ({} threads)", rayon::current_num_threads()),
        }
    }
}

/// One pass's inputs: its resolution, its scale in full-resolution pixels, where its rays start.
#[derive(Clone, Copy, Debug)]
pub struct PassSpec<'a> {
    /// Pass width.
    pub width: u32,
    /// Pass height.
    pub height: u32,
    /// Full-resolution pixels per pass pixel (2^(K−1−level)).
    pub scale: f32,
    /// Start depth per pixel handed down by the cascade (−∞: the sphere entry).
    pub start: Option<&'a [f32]>,
    /// Shade hits (only the last pass needs colour).
    pub shade: bool,
}

/// What one pass leaves per pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelResult {
    /// The ray's final state.
    pub ray: RayState,
    /// Shaded colour (background for misses, or when not shading).
    pub color: [u8; 4],
    /// Value queries spent on shading.
    pub shade_queries: u32,
}

#[derive(Default)]
struct TileScratch {
    query: QueryScratch,
    pts: Vec<[f32; 3]>,
    who: Vec<usize>,
    out: Vec<f32>,
    vpts: Vec<[f32; 3]>,
    vwho: Vec<usize>,
    vout: Vec<f32>,
}

/// Marches every ray of one pass. Deterministic: each pixel depends only on its own inputs.
pub fn march_pass(
    scene: &Scene,
    camera: &Camera,
    params: &MarchParams,
    pass: &PassSpec<'_>,
) -> Vec<PixelResult> {
    let basis = camera.basis();
    let (tx, ty) = (pass.width.div_ceil(TILE), pass.height.div_ceil(TILE));
    let tiles: Vec<Vec<(usize, PixelResult)>> = (0..tx * ty)
        .into_par_iter()
        .map_init(
            || TileScratch {
                query: QueryScratch::new(scene),
                ..Default::default()
            },
            |scratch, tile| {
                march_tile(
                    scene,
                    camera,
                    &basis,
                    params,
                    pass,
                    tile % tx,
                    tile / tx,
                    scratch,
                )
            },
        )
        .collect();
    let blank = PixelResult {
        ray: RayState::missed(),
        color: march::BACKGROUND,
        shade_queries: 0,
    };
    let mut out = vec![blank; (pass.width * pass.height) as usize];
    for (i, px) in tiles.into_iter().flatten() {
        out[i] = px;
    }
    out
}

#[expect(
    clippy::too_many_arguments,
    reason = "one tile of one pass: all of it is needed"
)]
fn march_tile(
    scene: &Scene,
    camera: &Camera,
    basis: &CameraBasis,
    params: &MarchParams,
    pass: &PassSpec<'_>,
    tile_x: u32,
    tile_y: u32,
    s: &mut TileScratch,
) -> Vec<(usize, PixelResult)> {
    let eye = camera.eye;
    let mut rays = Vec::with_capacity((TILE * TILE) as usize);
    for y in tile_y * TILE..((tile_y + 1) * TILE).min(pass.height) {
        for x in tile_x * TILE..((tile_x + 1) * TILE).min(pass.width) {
            let i = (y * pass.width + x) as usize;
            let dir = camera.ray_dir(
                basis,
                (x as f32 + 0.5) * pass.scale,
                (y as f32 + 0.5) * pass.scale,
            );
            let ray = match sphere_interval(eye, dir) {
                None => RayState::missed(),
                Some((t0, t1)) => {
                    let handed = pass.start.map_or(f32::NEG_INFINITY, |s| s[i]);
                    RayState::new(t0.max(handed), t1).with_handed(handed)
                }
            };
            rays.push((i, dir, ray));
        }
    }
    loop {
        s.pts.clear();
        s.who.clear();
        for (k, (_, dir, ray)) in rays.iter_mut().enumerate() {
            if let Some(t) = ray.begin_step(params) {
                s.pts.push((eye + t * *dir).to_array());
                s.who.push(k);
            }
        }
        if s.pts.is_empty() {
            break;
        }
        s.out.resize(s.pts.len(), 0.0);
        scene.sdfs(&s.pts, &mut s.out, &mut s.query);
        s.vpts.clear();
        s.vwho.clear();
        for (j, &k) in s.who.iter().enumerate() {
            if rays[k].2.on_sdf(s.out[j], params) {
                s.vpts.push(s.pts[j]);
                s.vwho.push(k);
            }
        }
        s.vout.resize(s.vpts.len(), 0.0);
        scene.values(&s.vpts, &mut s.vout, &mut s.query);
        for (j, &k) in s.vwho.iter().enumerate() {
            rays[k].2.on_value(s.vout[j], params);
        }
    }
    // Shading: six central-difference value samples per hit, one batch per tile.
    s.vpts.clear();
    if pass.shade {
        for (_, dir, ray) in &rays {
            if ray.status == RayStatus::Hit {
                let p = eye + ray.t_hit * *dir;
                s.vpts
                    .extend(gradient_points(p, params.delta).map(|v| v.to_array()));
            }
        }
        s.vout.resize(s.vpts.len(), 0.0);
        scene.values(&s.vpts, &mut s.vout, &mut s.query);
    }
    let mut next_hit = 0;
    rays.into_iter()
        .map(|(i, dir, ray)| {
            let mut px = PixelResult {
                ray,
                color: march::BACKGROUND,
                shade_queries: 0,
            };
            if pass.shade && ray.status == RayStatus::Hit {
                let g: [f32; 6] = std::array::from_fn(|k| s.vout[next_hit * 6 + k]);
                px.color = shade(g, dir);
                px.shade_queries = SHADE_QUERIES;
                next_hit += 1;
            }
            (i, px)
        })
        .collect()
}

/// Retracts every pixel of a finished pass and hands the depths to the next, finer pass.
pub fn hand_down(
    results: &[PixelResult],
    (cw, ch): (u32, u32),
    (fw, fh): (u32, u32),
    pixel_angle: f32,
    params: &MarchParams,
    settings: &RenderSettings,
    out: &mut Vec<f32>,
) {
    let retracted: Vec<f32> = results
        .iter()
        .map(|px| {
            // A ray that missed the sphere reached −∞ and hands down nothing; one that learnt
            // nothing new (no slope) passes on the depth it was handed, still a safe start.
            let own = retract_depth(
                px.ray.reached(),
                px.ray.slope,
                pixel_angle,
                params,
                settings.retraction,
            );
            own.max(px.ray.handed)
        })
        .collect();
    upscale_min_pool(&retracted, cw, ch, fw, fh, out);
}

impl Renderer for CpuRenderer {
    fn kind(&self) -> BackendKind {
        BackendKind::Cpu
    }

    fn device(&self) -> &str {
        &self.device
    }

    fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<Frame> {
        let started = Instant::now();
        march::check_camera(camera)?;
        let params = MarchParams::new(scene, settings)?;
        let sizes = pass_sizes(camera.width, camera.height, settings.passes());
        let mut start: Option<Vec<f32>> = None;
        let mut stats = FrameStats {
            backend: "cpu".into(),
            device: self.device.clone(),
            mode: settings.mode.name().into(),
            ..Default::default()
        };
        let mut last = Vec::new();
        for (level, &(w, h)) in sizes.iter().enumerate() {
            let scale = (1u32 << (sizes.len() - 1 - level)) as f32;
            let is_last = level + 1 == sizes.len();
            let pass = PassSpec {
                width: w,
                height: h,
                scale,
                start: start.as_deref(),
                shade: is_last,
            };
            let results = march_pass(scene, camera, &params, &pass);
            stats.passes.push(pass_stats(w, h, &results));
            if is_last {
                last = results;
            } else {
                let mut next = Vec::new();
                let angle = camera.pixel_angle() * scale;
                hand_down(
                    &results,
                    (w, h),
                    sizes[level + 1],
                    angle,
                    &params,
                    settings,
                    &mut next,
                );
                start = Some(next);
            }
        }
        for p in &stats.passes {
            stats.total_steps += p.steps;
            stats.sdf_queries += p.sdf_queries;
            stats.value_queries += p.value_queries;
        }
        let frame = assemble(camera.width, camera.height, &last, stats, started);
        Ok(frame)
    }
}

fn pass_stats(width: u32, height: u32, results: &[PixelResult]) -> PassStats {
    let mut p = PassStats {
        width,
        height,
        ..Default::default()
    };
    for px in results {
        p.hits += u64::from(px.ray.status == RayStatus::Hit);
        p.steps += u64::from(px.ray.steps);
        p.sdf_queries += u64::from(px.ray.steps);
        p.value_queries += u64::from(px.ray.value_queries + px.shade_queries);
    }
    p
}

fn assemble(
    width: u32,
    height: u32,
    results: &[PixelResult],
    mut stats: FrameStats,
    started: Instant,
) -> Frame {
    let hit: Vec<bool> = results
        .iter()
        .map(|p| p.ray.status == RayStatus::Hit)
        .collect();
    stats.pixels = u64::from(width) * u64::from(height);
    stats.hits = hit.iter().filter(|h| **h).count() as u64;
    stats.seconds = started.elapsed().as_secs_f64();
    Frame {
        width,
        height,
        color: results.iter().map(|p| p.color).collect(),
        depth: results
            .iter()
            .map(|p| {
                if p.ray.status == RayStatus::Hit {
                    p.ray.t_hit
                } else {
                    f32::INFINITY
                }
            })
            .collect(),
        hit,
        steps: results.iter().map(|p| p.ray.steps).collect(),
        sdf_queries: results.iter().map(|p| p.ray.steps).collect(),
        value_queries: results
            .iter()
            .map(|p| p.ray.value_queries + p.shade_queries)
            .collect(),
        stats,
    }
}
