//! The CPU backend: the reference every other backend is held to.
//!
//! A frame is the [`LodCascade`] run pass by pass ([`LodCascade::run`]). Each pass splits the
//! image into 8×8 tiles, processed in parallel with rayon; the 64 rays of a tile are the lanes of
//! one [`RayLoop`], advanced in lock-step as a GPU wavefront would: one SDF batch per step over
//! every ray still marching, one value batch over those that landed inside, one shading batch at
//! the end. Per ray the logic is exactly [`crate::march::RayState`]'s, so the result does not
//! depend on tiling, batching or thread count.

use std::time::Instant;

use nif_core::camera::CameraBasis;
use nif_core::{Camera, Scene};
use rayon::prelude::*;

use crate::cascade::{CascadePass, LodCascade, MissHandDown};
use crate::frame::{Frame, FrameStats, PassStats};
use crate::march::{self, MarchParams};
use crate::ray_loop::{Lane, PixelResult, RayLoop, SceneFields};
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

impl<'a> PassSpec<'a> {
    /// The inputs of cascade pass `pass` with the start depths handed down to it; only the last
    /// pass is shaded.
    pub fn of(pass: &CascadePass, start: Option<&'a [f32]>) -> Self {
        Self {
            width: pass.width,
            height: pass.height,
            scale: pass.scale,
            start,
            shade: pass.last,
        }
    }
}

/// Per-thread working memory: the scene's query scratch, the loop's batches, a tile's lanes.
struct TileScratch<'a> {
    fields: SceneFields<'a>,
    ray_loop: RayLoop,
    lanes: Vec<Lane>,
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
                fields: SceneFields::new(scene),
                ray_loop: RayLoop::new(),
                lanes: Vec::with_capacity((TILE * TILE) as usize),
            },
            |scratch, tile| march_tile(camera, &basis, params, pass, tile % tx, tile / tx, scratch),
        )
        .collect();
    let mut out = vec![PixelResult::missed(); (pass.width * pass.height) as usize];
    for (i, px) in tiles.into_iter().flatten() {
        out[i] = px;
    }
    out
}

/// The 8×8 tile `(tile_x, tile_y)` of a pass: its rays as the lanes of one [`RayLoop`].
fn march_tile(
    camera: &Camera,
    basis: &CameraBasis,
    params: &MarchParams,
    pass: &PassSpec<'_>,
    tile_x: u32,
    tile_y: u32,
    s: &mut TileScratch<'_>,
) -> Vec<(usize, PixelResult)> {
    s.lanes.clear();
    for y in tile_y * TILE..((tile_y + 1) * TILE).min(pass.height) {
        for x in tile_x * TILE..((tile_x + 1) * TILE).min(pass.width) {
            let i = (y * pass.width + x) as usize;
            let dir = camera.ray_dir(
                basis,
                (x as f32 + 0.5) * pass.scale,
                (y as f32 + 0.5) * pass.scale,
            );
            let handed = pass.start.map_or(f32::NEG_INFINITY, |s| s[i]);
            s.lanes.push(Lane::new(i, camera.eye, dir, handed));
        }
    }
    s.ray_loop
        .march(&mut s.fields, params, &mut s.lanes, pass.shade);
    s.lanes.iter().map(|l| (l.pixel, l.result())).collect()
}

impl CpuRenderer {
    /// Renders with a cascade whose coarse misses hand down `miss` (the stability suite's
    /// experiment; [`Renderer::render`] is [`MissHandDown::Contract`]).
    pub fn render_with_hand_down(
        &self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
        miss: MissHandDown,
    ) -> Result<Frame> {
        let started = Instant::now();
        march::check_camera(camera)?;
        let params = MarchParams::new(scene, settings)?;
        let cascade = LodCascade::new(camera, settings).with_miss_hand_down(miss);
        let mut stats = FrameStats {
            backend: "cpu".into(),
            device: self.device.clone(),
            mode: settings.mode.name().into(),
            ..Default::default()
        };
        let last = cascade.run(&params, |pass, start| {
            let results = march_pass(scene, camera, &params, &PassSpec::of(pass, start));
            stats.push_pass(PassStats::of(pass.width, pass.height, &results));
            results
        });
        stats.seconds = started.elapsed().as_secs_f64();
        Ok(Frame::from_results(
            camera.width,
            camera.height,
            &last,
            stats,
        ))
    }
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
        self.render_with_hand_down(scene, camera, settings, MissHandDown::Contract)
    }
}
