//! The CPU backend: the reference every other backend is held to.
//!
//! A frame is the [`LodCascade`] run pass by pass ([`LodCascade::run`]). Each pass hands out its
//! 8×8 tiles of rays to one pool of lanes per rayon thread (`PoolWorker`); a pool's lanes are
//! advanced in lock-step by one [`RayLoop`], as a GPU wavefront would: one SDF batch per step
//! over every ray still marching, one value batch over those that landed inside. A ray that
//! finishes leaves the pool at once and a new pixel's ray takes its place, so the batches stay
//! full (a [`POOL`]-point chunk of the networks) until the pass runs out of pixels; finished hits
//! are shaded in batches of their own. Per ray the logic is exactly
//! [`crate::march::RayState`]'s, so the result does not depend on tiling, batching, which thread
//! took which tile, or thread count.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use glam::Vec3;
use nif_core::camera::CameraBasis;
use nif_core::memory::gib;
use nif_core::nets::CHUNK;
use nif_core::{Camera, Scene};
use rayon::prelude::*;

use crate::cascade::{CascadePass, LodCascade, Marched, MissHandDown};
use crate::frame::{Frame, FrameStats, PassPixels, PassStats};
use crate::march::{self, MarchParams, RayStatus, SHADE_QUERIES};
use crate::ray_loop::{Lane, PixelResult, RayLoop, SceneFields};
use crate::settings::RenderSettings;
use crate::{BackendKind, FrameRequest, Renderer, Result};

/// Tile side in pixels.
pub const TILE: u32 = 8;

/// The CPU reference renderer.
#[derive(Debug, Clone)]
pub struct CpuRenderer {
    device: String,
    /// [`Renderer::peak_gflops`], measured once.
    peak: Option<f64>,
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
            peak: None,
        }
    }
}

/// How long each timed round of [`measure_peak`] runs the multiply-add loop on each thread.
const PEAK_ROUND_SECONDS: f64 = 0.03;

/// Timed rounds of [`measure_peak`].
const PEAK_ROUNDS: usize = 7;

/// The CPU's peak GFLOP/s on the threads that render: `nif-kernels`' multiply-add loop
/// ([`nif_kernels::peak::fma_burst`]) on every thread of rayon's pool at once, each thread timing
/// its own burst (so a late start of one is not counted against the others), sized to run about
/// `PEAK_ROUND_SECONDS`; the best of `PEAK_ROUNDS` rounds, since on a shared machine other work
/// only ever slows a round down.
pub fn measure_peak() -> f64 {
    let round = |iters: u64| -> f64 {
        rayon::broadcast(|_| {
            let t = Instant::now();
            let (flops, sink) = nif_kernels::peak::fma_burst(iters);
            std::hint::black_box(sink);
            flops as f64 / t.elapsed().as_secs_f64().max(1e-9)
        })
        .into_iter()
        .sum()
    };
    // A short round to size the timed ones: flops per second per thread, over flops per round.
    const PROBE: u64 = 100_000;
    let threads = rayon::current_num_threads().max(1) as f64;
    let per_thread = round(PROBE) / threads;
    let flops_per_iter = nif_kernels::peak::fma_burst(1).0 as f64;
    let iters = (PEAK_ROUND_SECONDS * per_thread / flops_per_iter) as u64;
    let iters = iters.clamp(PROBE, 1 << 32);
    (0..PEAK_ROUNDS)
        .map(|_| round(iters) / 1e9)
        .fold(0.0, f64::max)
}

/// Bytes the CPU backend holds at most for a frame with this cascade: the frame the last pass
/// is kept as (colour, depth, hit, three counts), the start depths handed down to it (two
/// passes' worth), the hand-down depths of the pass before it (a quarter of the pixels), and
/// the rays of the coarsest pass, which the cascade decides on (1/64 of them). The threads'
/// pools and unwritten pixels are a few kB each.
pub fn frame_bytes(cascade: &LodCascade) -> u64 {
    let pass = cascade.last().pixels();
    let shown = (4 + 4 + 1 + 3 * 4) + 2 * size_of::<f32>();
    let passes = cascade.passes();
    let (handed, rays) = if passes.len() > 1 {
        (passes[passes.len() - 2].pixels(), passes[0].pixels())
    } else {
        (0, 0)
    };
    pass * shown as u64 + handed * size_of::<f32>() as u64 + rays * size_of::<PixelResult>() as u64
}

/// Refuses a frame whose [`frame_bytes`] exceed the memory `available` (bytes, when known),
/// before anything is allocated: an error that names both and what to do, not an abort of the
/// whole process by the allocator.
pub fn check_frame_memory(bytes: u64, available: Option<u64>) -> Result<()> {
    match available {
        Some(free) if bytes > free => Err(crate::Error::InvalidSettings(format!(
            "this frame needs about {} on the CPU backend and {} of memory is available; \
             render smaller (or on a GPU backend)",
            gib(bytes),
            gib(free)
        ))),
        _ => Ok(()),
    }
}

pub use nif_core::memory::available_memory;

/// One pass's inputs: its resolution, its scale in full-resolution pixels, where its rays start.
#[derive(Clone, Copy, Debug)]
pub struct PassSpec<'a> {
    /// Pass width.
    pub width: u32,
    /// Pass height.
    pub height: u32,
    /// Full-resolution pixels per pass pixel (2^(K−1−level)).
    pub scale: f32,
    /// The angular size of one pass pixel ([`CascadePass::pixel_angle`]).
    pub pixel_angle: f32,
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
            pixel_angle: pass.pixel_angle,
            start,
            shade: pass.last,
        }
    }
}

/// Lanes in each thread's pool: one chunk of the networks' batch path ([`CHUNK`]), so an SDF
/// batch over a full pool is one full chunk.
pub const POOL: usize = CHUNK;

/// Finished hits held back for one shading batch: enough that their [`SHADE_QUERIES`]
/// central-difference samples fill about a chunk.
const SHADE_BATCH: usize = POOL / SHADE_QUERIES as usize;

/// Finished pixels a thread holds before it writes them into the pass's results (under its
/// lock): a few tiles' worth, so the lock is taken rarely and no thread keeps a copy of its
/// whole share of the pass (at 512² that copy was 27 MB of fresh pages per pass).
const FLUSH: usize = 4 * (TILE * TILE) as usize;

/// Where a pass's rays come from: its 8×8 tiles, handed out in order, one at a time, to whichever
/// thread's pool has room. Which thread marches a pixel, and beside which others, changes nothing
/// in its result.
struct PixelSource<'a> {
    camera: &'a Camera,
    /// The pass's numbers: where its rays are clipped ([`MarchParams::clip_box`]).
    params: MarchParams,
    basis: CameraBasis,
    pass: &'a PassSpec<'a>,
    tiles_x: u32,
    tiles: usize,
    next_tile: AtomicUsize,
    /// What the pass keeps of its pixels.
    keep: Keep<'a>,
    /// The pass's results, one per pixel, each written once by the thread that marched it.
    results: Mutex<PassOut<'a>>,
}

/// What a pass keeps of each pixel: the whole ray for a pass that hands depths down (the
/// cascade reads its state), only what the image shows for the pass whose hits are shown —
/// the frame's own fields, about 21 bytes a pixel where a ray's state is several times that.
enum PassOut<'a> {
    /// Every pixel's result.
    Rays(Vec<PixelResult>),
    /// The image's per-pixel fields ([`Frame`] without its totals).
    Shown(Box<Frame>),
    /// Each pixel's hand-down depth ([`LodCascade::handed_depth`]), and the pass's totals.
    Handed {
        depths: Vec<f32>,
        stats: PassStats,
        by: HandDown<'a>,
    },
}

/// What to keep of a pass's pixels ([`PassOut`]).
#[derive(Clone, Copy)]
enum Keep<'a> {
    /// The rays.
    Rays,
    /// The image.
    Shown,
    /// The hand-down depths.
    Handed(HandDown<'a>),
}

/// How a pass's rays hand down ([`LodCascade::handed_depth`] of the frame's numbers at the
/// pass's pixel angle), and its step cap, for [`PassOut::Handed`].
#[derive(Clone, Copy)]
struct HandDown<'a> {
    cascade: &'a LodCascade,
    params: &'a MarchParams,
    pixel_angle: f32,
}

impl HandDown<'_> {
    fn depth(&self, ray: &march::RayState) -> f32 {
        self.cascade
            .handed_depth(ray, self.pixel_angle, self.params)
    }

    /// Whether a ray of `steps` steps counts as stopped at the cap.
    fn capped(&self, steps: u32, hit: bool) -> bool {
        crate::frame::is_capped(steps, hit, self.params.max_steps)
    }
}

impl<'a> PassOut<'a> {
    /// `pixels` pixels whose rays miss the sphere, kept as `keep` says.
    fn missed(pixels: usize, width: u32, height: u32, keep: Keep<'a>) -> Self {
        let missed = PixelResult::missed();
        let by = match keep {
            Keep::Rays => return Self::Rays(vec![missed; pixels]),
            Keep::Handed(by) => by,
            Keep::Shown => {
                return Self::Shown(Box::new(Frame {
                    width,
                    height,
                    color: vec![missed.color; pixels],
                    depth: vec![missed.depth(); pixels],
                    hit: vec![false; pixels],
                    steps: vec![0; pixels],
                    sdf_queries: vec![0; pixels],
                    value_queries: vec![0; pixels],
                    stats: FrameStats::default(),
                }));
            }
        };
        Self::Handed {
            depths: vec![by.depth(&missed.ray); pixels],
            stats: PassStats {
                width,
                height,
                capped: if by.capped(0, false) {
                    pixels as u64
                } else {
                    0
                },
                ..PassStats::default()
            },
            by,
        }
    }

    /// Pixel `i`'s result, as a worker keeps it ([`PoolWorker::hold`]).
    #[cfg(test)]
    fn set(&mut self, i: usize, px: &PixelResult) {
        let lane = Lane {
            color: px.color,
            shade_queries: px.shade_queries,
            ..Lane::with_ray(i, Vec3::ZERO, Vec3::ZERO, px.ray)
        };
        let keep = match self {
            Self::Rays(r) => {
                r[i] = *px;
                return;
            }
            Self::Shown(_) => Keep::Shown,
            Self::Handed { by, .. } => Keep::Handed(*by),
        };
        self.set_kept(i, &Kept::of(&lane, keep));
    }

    /// Pixel `i`'s kept fields, in a pass that keeps its image or its hand-down depths.
    #[inline]
    fn set_kept(&mut self, i: usize, k: &Kept) {
        match self {
            Self::Rays(_) => unreachable!("a pass that keeps its rays keeps whole results"),
            Self::Shown(f) => {
                f.color[i] = k.color;
                f.depth[i] = k.depth;
                f.hit[i] = k.hit;
                f.steps[i] = k.steps;
                f.sdf_queries[i] = k.steps;
                f.value_queries[i] = k.value_queries;
            }
            Self::Handed { depths, stats, by } => {
                depths[i] = k.depth;
                // Each pixel is set at most once, over the missed ray it started as.
                stats.hits += u64::from(k.hit);
                stats.capped -= u64::from(by.capped(0, false));
                stats.capped += u64::from(by.capped(k.steps, k.hit));
                stats.steps += u64::from(k.steps);
                stats.sdf_queries += u64::from(k.steps);
                stats.value_queries += u64::from(k.value_queries);
            }
        }
    }
}

/// What a pass that keeps its image or its hand-down depths keeps of a finished pixel
/// ([`PassOut::set_kept`]): 20 bytes, where a whole [`PixelResult`] is several times that
/// and was copied three times on its way to the results (`memmove` and `flush` were 9 % of a
/// 2048² hydrogen frame).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Kept {
    color: [u8; 4],
    /// The hit depth (`Keep::Shown`) or the hand-down depth (`Keep::Handed`).
    depth: f32,
    hit: bool,
    steps: u32,
    value_queries: u32,
}

impl Kept {
    /// What `keep` keeps of a finished `lane` (not `Keep::Rays`).
    #[inline]
    fn of(lane: &Lane, keep: Keep<'_>) -> Self {
        Self {
            color: lane.color,
            depth: match keep {
                Keep::Handed(by) => by.depth(&lane.ray),
                Keep::Shown | Keep::Rays => lane.depth(),
            },
            hit: lane.ray.status == RayStatus::Hit,
            steps: lane.ray.steps,
            value_queries: lane.value_queries(),
        }
    }
}

/// A pixel's ray, set up when its tile is taken ([`PixelSource::take_tile`]): a ray that enters
/// the unit sphere, its direction and its interval, and the depth handed down to it.
#[derive(Clone, Copy, Debug)]
struct Fresh {
    pixel: usize,
    dir: Vec3,
    /// Where it enters and leaves the sphere ([`march::sphere_interval`]).
    interval: (f32, f32),
    /// The depth the cascade handed down (−∞: none).
    handed: f32,
}

impl PixelSource<'_> {
    /// Appends the rays of the next tile not yet taken that enter the bounding sphere to
    /// `rays`, last pixel first; false when no tile is left. A ray that misses the sphere is
    /// finished before it starts, with the result the pass's results start from
    /// (`PixelResult::missed`, `PassOut::missed`), so it is not appended and nothing is written.
    /// A whole tile's directions and intervals at once: each pixel's are independent of the
    /// others', so their divisions and square roots overlap (one ray at a time, each waited on
    /// the last's: 17 % of a 2048² frame of the demo before this).
    fn take_tile(&self, rays: &mut Vec<Fresh>) -> bool {
        let tile = self.next_tile.fetch_add(1, Ordering::Relaxed);
        if tile >= self.tiles {
            return false;
        }
        let (tx, ty) = (tile as u32 % self.tiles_x, tile as u32 / self.tiles_x);
        let pass = self.pass;
        let eye = self.camera.eye;
        let (x0, x1) = (tx * TILE, ((tx + 1) * TILE).min(pass.width));
        let mut xs = [0.0f32; TILE as usize];
        for (k, x) in (x0..x1).rev().enumerate() {
            xs[k] = (x as f32 + 0.5) * pass.scale;
        }
        let xs = &xs[..(x1 - x0) as usize];
        let mut dirs = [Vec3::ZERO; TILE as usize];
        for y in (ty * TILE..((ty + 1) * TILE).min(pass.height)).rev() {
            self.camera
                .ray_dirs(&self.basis, xs, (y as f32 + 0.5) * pass.scale, &mut dirs);
            for (x, &dir) in (x0..x1).rev().zip(&dirs) {
                let pixel = (y * pass.width + x) as usize;
                if let Some(interval) = march::sphere_interval(eye, dir) {
                    if let Some(b) = &self.params.clip_box
                        && b.clip(eye, dir, interval).is_none()
                    {
                        // It misses the domain's box: `RayState::start` would end it at once.
                        continue;
                    }
                    let handed = pass.start.map_or(f32::NEG_INFINITY, |s| s[pixel]);
                    rays.push(Fresh {
                        pixel,
                        dir,
                        interval,
                        handed,
                    });
                }
            }
        }
        true
    }

    /// The lane of a ray set up by [`Self::take_tile`] ([`Lane::entering`]).
    #[inline]
    fn lane(&self, f: Fresh) -> Lane {
        Lane::entering(
            &self.params,
            f.pixel,
            self.camera.eye,
            f.dir,
            f.interval,
            f.handed,
        )
    }
}

/// One thread's share of a pass: a pool of up to [`POOL`] lanes advanced together by one
/// [`RayLoop`], each ray that finishes replaced at once, in its slot, by a new pixel's, so every
/// step's batches stay full until the pass runs out of pixels (a tile's rays marched alone
/// shrink their batches as they finish: the slowest ray of a tile marched by itself).
struct PoolWorker<'s> {
    fields: SceneFields<'s>,
    ray_loop: RayLoop,
    /// The lanes marching.
    pool: Vec<Lane>,
    /// Rays of the last tile taken not in the pool yet (last pixel first).
    fresh: Vec<Fresh>,
    /// Finished hits waiting for their shading batch.
    to_shade: Vec<Lane>,
    /// Finished pixels, with their results, not yet written into the pass's ([`FLUSH`]), in
    /// a pass that keeps its rays ([`Keep::Rays`]) ...
    done_rays: Vec<(usize, PixelResult)>,
    /// ... or with what it keeps of them ([`Kept`]) in the others.
    done: Vec<(usize, Kept)>,
}

impl<'s> PoolWorker<'s> {
    fn new(scene: &'s Scene) -> Self {
        Self {
            fields: SceneFields::new(scene),
            ray_loop: RayLoop::new(),
            pool: Vec::with_capacity(POOL),
            fresh: Vec::with_capacity((TILE * TILE) as usize),
            to_shade: Vec::with_capacity(SHADE_BATCH),
            done_rays: Vec::new(),
            done: Vec::new(),
        }
    }

    /// Marches rays from `source` until it has none left and every lane is finished, writing
    /// each pixel's result into the source's. A finished lane's slot takes the next pixel's ray
    /// at once, in place (which lanes share a batch changes no ray's result).
    fn run(mut self, params: &MarchParams, source: &PixelSource<'_>) {
        let shade = source.pass.shade;
        let keep = source.keep;
        match keep {
            Keep::Rays => self.done_rays.reserve(FLUSH + SHADE_BATCH),
            Keep::Shown | Keep::Handed(_) => self.done.reserve(FLUSH + SHADE_BATCH),
        }
        while self.pool.len() < POOL {
            match self.next_lane(source) {
                Some(lane) => self.pool.push(lane),
                None => break,
            }
        }
        while !self.pool.is_empty() {
            self.ray_loop.step(&mut self.fields, params, &mut self.pool);
            let mut k = 0;
            while k < self.pool.len() {
                if self.pool[k].ray.status == RayStatus::Marching {
                    k += 1;
                    continue;
                }
                let lane = self.pool[k];
                self.finish(lane, params, shade, keep);
                match self.next_lane(source) {
                    Some(next) => {
                        self.pool[k] = next;
                        k += 1;
                    }
                    None => {
                        self.pool.swap_remove(k);
                    }
                }
            }
            if self.done.len() + self.done_rays.len() >= FLUSH {
                self.flush(source);
            }
        }
        self.shade_held(params, keep);
        self.flush(source);
    }

    /// The next pixel's ray that needs marching, taking tiles from `source` as needed (rays
    /// that miss the sphere were left out when their tile was taken); `None` when the pass has
    /// no pixel left.
    fn next_lane(&mut self, source: &PixelSource<'_>) -> Option<Lane> {
        loop {
            if let Some(f) = self.fresh.pop() {
                return Some(source.lane(f));
            }
            if !source.take_tile(&mut self.fresh) {
                return None;
            }
        }
    }

    /// Writes the finished pixels held into the pass's results.
    fn flush(&mut self, source: &PixelSource<'_>) {
        // A poisoned lock means another thread panicked; its panic is the one rayon reports.
        let mut results = source.results.lock().unwrap_or_else(|e| e.into_inner());
        if let PassOut::Rays(r) = &mut *results {
            for (i, px) in self.done_rays.drain(..) {
                r[i] = px;
            }
        }
        for (i, k) in self.done.drain(..) {
            results.set_kept(i, &k);
        }
    }

    /// A finished lane: its result, or (a hit, when the pass shades) a place in the next
    /// shading batch.
    fn finish(&mut self, lane: Lane, params: &MarchParams, shade: bool, keep: Keep<'_>) {
        if shade && lane.ray.status == RayStatus::Hit {
            self.to_shade.push(lane);
            if self.to_shade.len() >= SHADE_BATCH {
                self.shade_held(params, keep);
            }
        } else {
            self.hold(&lane, keep);
        }
    }

    /// Holds what the pass keeps of a finished lane until the next [`Self::flush`].
    #[inline]
    fn hold(&mut self, lane: &Lane, keep: Keep<'_>) {
        match keep {
            Keep::Rays => self.done_rays.push((lane.pixel, lane.result())),
            Keep::Shown | Keep::Handed(_) => self.done.push((lane.pixel, Kept::of(lane, keep))),
        }
    }

    /// Shades the hits held back, in one batch, and records them.
    fn shade_held(&mut self, params: &MarchParams, keep: Keep<'_>) {
        self.ray_loop
            .shade(&mut self.fields, params, &mut self.to_shade);
        let mut shaded = std::mem::take(&mut self.to_shade);
        for lane in shaded.drain(..) {
            self.hold(&lane, keep);
        }
        self.to_shade = shaded;
    }
}

/// Marches every ray of one pass on every thread of rayon's pool (`PoolWorker`).
/// Deterministic: each pixel depends only on its own inputs.
pub fn march_pass(
    scene: &Scene,
    camera: &Camera,
    params: &MarchParams,
    pass: &PassSpec<'_>,
) -> Vec<PixelResult> {
    match march_pass_into(scene, camera, params, pass, Keep::Rays) {
        PassOut::Rays(r) => r,
        _ => unreachable!("asked for the rays"),
    }
}

/// One pass, its pixels kept as `keep` says ([`PassOut`]).
fn march_pass_into<'a>(
    scene: &Scene,
    camera: &'a Camera,
    params: &MarchParams,
    pass: &'a PassSpec<'a>,
    keep: Keep<'a>,
) -> PassOut<'a> {
    // Only a pass whose hits are shown refines them.
    let pass_params = params.for_pass(pass.shade, pass.pixel_angle, pass.start.is_none());
    let tiles_x = pass.width.div_ceil(TILE);
    let pixels = (pass.width * pass.height) as usize;
    let source = PixelSource {
        camera,
        params: pass_params,
        basis: camera.basis(),
        pass,
        tiles_x,
        tiles: (tiles_x * pass.height.div_ceil(TILE)) as usize,
        next_tile: AtomicUsize::new(0),
        keep,
        results: Mutex::new(PassOut::missed(pixels, pass.width, pass.height, keep)),
    };
    (0..rayon::current_num_threads())
        .into_par_iter()
        .for_each(|_| PoolWorker::new(scene).run(&pass_params, &source));
    source
        .results
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
}

/// [`PassStats::of`] for a pass kept as its image (`Keep::Shown`).
fn shown_pass_stats(image: &Frame, max_steps: u32) -> PassStats {
    let mut p = PassStats {
        width: image.width,
        height: image.height,
        ..PassStats::default()
    };
    for ((&hit, &steps), &values) in image.hit.iter().zip(&image.steps).zip(&image.value_queries) {
        p.hits += u64::from(hit);
        p.capped += u64::from(crate::frame::is_capped(steps, hit, max_steps));
        p.steps += u64::from(steps);
        p.sdf_queries += u64::from(steps);
        p.value_queries += u64::from(values);
    }
    p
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
        self.render_cascade(scene, camera, settings, miss, None)
    }

    /// The render, pushing each pass's per-pixel records to `keep` when given.
    fn render_cascade(
        &self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
        miss: MissHandDown,
        mut keep: Option<&mut Vec<PassPixels>>,
    ) -> Result<Frame> {
        let started = Instant::now();
        march::check_camera(camera)?;
        let params = MarchParams::new(scene, settings)?;
        let cascade = LodCascade::new(camera, settings).with_miss_hand_down(miss);
        check_frame_memory(frame_bytes(&cascade), available_memory())?;
        let mut stats = FrameStats {
            backend: "cpu".into(),
            device: self.device.clone(),
            mode: settings.mode.name().into(),
            ..Default::default()
        };
        // The last pass (marched once, or twice where the frame falls back) keeps only the
        // image, here; the cascade reads the rays of the passes before it.
        let mut shown: Option<Frame> = None;
        let (_, fell_back) = cascade.run_marched(&params, |pass, start| {
            let spec = PassSpec::of(pass, start);
            // What is read of the pass: the image of the last, the rays of the one the
            // cascade decides on (or of every pass when they are kept), else the depths.
            let kind = if pass.last {
                Keep::Shown
            } else if keep.is_none() && !cascade.needs_rays(pass) {
                Keep::Handed(HandDown {
                    cascade: &cascade,
                    params: &params,
                    pixel_angle: pass.pixel_angle,
                })
            } else {
                Keep::Rays
            };
            match march_pass_into(scene, camera, &params, &spec, kind) {
                PassOut::Shown(image) => {
                    if let Some(keep) = keep.as_deref_mut() {
                        keep.push(PassPixels {
                            width: pass.width,
                            height: pass.height,
                            hit: image.hit.clone(),
                            steps: image.steps.clone(),
                            value_queries: image.value_queries.clone(),
                        });
                    }
                    stats.push_pass(shown_pass_stats(&image, params.max_steps));
                    shown = Some(*image);
                    Marched::Rays(Vec::new())
                }
                PassOut::Handed {
                    depths,
                    stats: pass_stats,
                    ..
                } => {
                    stats.push_pass(pass_stats);
                    Marched::Handed(depths)
                }
                PassOut::Rays(results) => {
                    if let Some(keep) = keep.as_deref_mut() {
                        keep.push(PassPixels::from_results(pass.width, pass.height, &results));
                    }
                    stats.push_pass(PassStats::of(
                        pass.width,
                        pass.height,
                        params.max_steps,
                        &results,
                    ));
                    Marched::Rays(results)
                }
            }
        });
        stats.fell_back = fell_back;
        let mut frame = shown.expect("the cascade marches its last pass");
        stats.pixels = u64::from(camera.width) * u64::from(camera.height);
        stats.hits = frame.hit.iter().filter(|&&h| h).count() as u64;
        frame.stats = stats;
        // The clock stops once the image is collected from the last pass: a user waits for it.
        frame.stats.seconds = started.elapsed().as_secs_f64();
        Ok(frame)
    }
}

impl Renderer for CpuRenderer {
    fn kind(&self) -> BackendKind {
        BackendKind::Cpu
    }

    fn device(&self) -> &str {
        &self.device
    }

    fn render_frame(&mut self, request: FrameRequest<'_>) -> Result<(Frame, Vec<PassPixels>)> {
        let mut passes = Vec::new();
        let keep = request.keep_passes.then_some(&mut passes);
        let frame = self.render_cascade(
            request.scene,
            request.camera,
            request.settings,
            MissHandDown::Contract,
            keep,
        )?;
        Ok((frame, passes))
    }

    fn peak_gflops(&mut self) -> Option<f64> {
        Some(*self.peak.get_or_insert_with(measure_peak))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pools (lanes refilled in place as rays finish, many rays a batch) march every pixel
    /// of a pass exactly as one ray marched alone would, from its sphere entry or from the depth
    /// handed down to it.
    #[test]
    fn pooled_rays_march_as_rays_alone() {
        let scene = Scene::tangle();
        let camera = Camera::orbit(40.0, 25.0, 3.0, 80, 60);
        // The step history: an unshaded pass's rays also track what they cover.
        let settings = RenderSettings {
            retraction: crate::Retraction::History,
            ..RenderSettings::mode(crate::MarchMode::Adaptive)
        };
        let params = MarchParams::new(&scene, &settings).unwrap();
        let (w, h) = (camera.width, camera.height);
        assert!((w * h) as usize > 4 * POOL, "the pools must refill");
        // Handed-down starts on half the pixels: a checkerboard of a depth past some entries.
        let start: Vec<f32> = (0..w * h)
            .map(|i| {
                if (i + i / w) % 2 == 0 {
                    2.4
                } else {
                    f32::NEG_INFINITY
                }
            })
            .collect();
        for start in [None, Some(&start[..])] {
            let pass = PassSpec {
                width: w,
                height: h,
                scale: 1.0,
                pixel_angle: camera.pixel_angle(),
                start,
                shade: false,
            };
            let results = march_pass(&scene, &camera, &params, &pass);
            let alone_params = params.for_pass(false, pass.pixel_angle, start.is_none());
            assert!(alone_params.cover_half_angle > 0.0);
            // Only the coarsest pass, marched from the sphere entry, probes finer angles.
            assert_eq!(alone_params.probe_half_angles[0] > 0.0, start.is_none());
            let basis = camera.basis();
            let mut marched = 0;
            for y in 0..h {
                for x in 0..w {
                    let i = (y * w + x) as usize;
                    let dir = camera.ray_dir(&basis, x as f32 + 0.5, y as f32 + 0.5);
                    let handed = start.map_or(f32::NEG_INFINITY, |s| s[i]);
                    let alone = match march::sphere_interval(camera.eye, dir) {
                        None => march::RayState::missed(),
                        Some((t0, _)) => {
                            marched += 1;
                            let mut lane = [crate::ray_loop::Lane::new(
                                &alone_params,
                                i,
                                camera.eye,
                                dir,
                                handed,
                            )];
                            let mut fields = crate::ray_loop::SceneFields::new(&scene);
                            crate::ray_loop::RayLoop::new().march(
                                &mut fields,
                                &alone_params,
                                &mut lane,
                                false,
                            );
                            assert!(lane[0].ray.t >= t0);
                            lane[0].ray
                        }
                    };
                    let handed_down = start.is_some();
                    assert_eq!(results[i].ray, alone, "pixel ({x}, {y}), {handed_down}");
                }
            }
            assert!(marched > (w * h) as usize / 4);
        }
    }

    /// The step history never hands a finer ray a start past its surface where the scene's L
    /// bounds its field (the analytic tangle-cube): every hit of a pass marched from the sphere
    /// entry at twice the resolution lies past what its parent pixel of the coarse pass hands
    /// down (before the min-pool, which only lowers it), and the hand-down skips a good part of
    /// the finer rays' way.
    #[test]
    fn a_history_never_hands_down_past_a_finer_rays_surface() {
        let scene = Scene::tangle();
        let settings = RenderSettings {
            lod_levels: 2,
            retraction: crate::Retraction::History,
            ..RenderSettings::default()
        };
        let params = MarchParams::new(&scene, &settings).unwrap();
        for (az, el) in [(30.0, 20.0), (135.0, -30.0)] {
            let camera = Camera::orbit(az, el, 3.0, 96, 80);
            let cascade = LodCascade::new(&camera, &settings);
            let (coarse, fine) = (&cascade.passes()[0], cascade.last());
            assert_eq!(coarse.scale, 2.0);
            let rays = march_pass(&scene, &camera, &params, &PassSpec::of(coarse, None));
            // The finer pass from the sphere entry: its rays' own surfaces.
            let spec = PassSpec {
                shade: false,
                ..PassSpec::of(fine, None)
            };
            let finer = march_pass(&scene, &camera, &params, &spec);
            let (mut hits, mut skipped) = (0, 0.0);
            for y in 0..fine.height {
                for x in 0..fine.width {
                    let f = &finer[(y * fine.width + x) as usize];
                    let parent = &rays[(y / 2 * coarse.width + x / 2) as usize];
                    let handed = cascade.handed_depth(&parent.ray, coarse.pixel_angle, &params);
                    if f.ray.status == RayStatus::Hit {
                        hits += 1;
                        // `t`: the first sample past the crossing.
                        assert!(
                            f.ray.t >= handed,
                            "pixel ({x}, {y}): surface sample at {}, handed {handed}",
                            f.ray.t
                        );
                        let entry = march::sphere_interval(
                            camera.eye,
                            camera.ray_dir(&camera.basis(), x as f32 + 0.5, y as f32 + 0.5),
                        )
                        .unwrap()
                        .0;
                        skipped += f64::from((handed - entry).max(0.0) / (f.ray.t - entry));
                    }
                }
            }
            assert!(hits > 500, "{hits}");
            assert!(
                skipped / f64::from(hits) > 0.5,
                "{}",
                skipped / f64::from(hits)
            );
        }
    }

    /// The wall rescue on a trained grid network (hydrogen γ 50, a box domain): it hands down
    /// at least as deep as the history without it, deeper for some rays, and never past the
    /// surface of a finer ray through the pixel.
    #[test]
    fn a_wall_rescue_never_hands_down_past_a_finer_rays_surface() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../bench/device-inputs/hydrogen-g50.nif");
        let scene = nif_core::NifFile::read(&path).unwrap().scene;
        // The rescue is of the sphere-traced box, not the clipped one.
        let on = RenderSettings {
            lod_levels: 2,
            box_clip: crate::settings::BoxClip::Off,
            ..RenderSettings::default()
        };
        let off = RenderSettings {
            wall_rescue: false,
            ..on
        };
        let (p_on, p_off) = (
            MarchParams::new(&scene, &on).unwrap(),
            MarchParams::new(&scene, &off).unwrap(),
        );
        assert!(p_on.wall_box.is_some() && p_off.wall_box.is_none());
        let (mut deeper, mut hits) = (0, 0);
        for (az, el) in [(30.0, 20.0), (135.0, -30.0)] {
            let camera = Camera::orbit(az, el, 3.0, 128, 128);
            let cascade = LodCascade::new(&camera, &on);
            let (coarse, fine) = (&cascade.passes()[0], cascade.last());
            let rays_on = march_pass(&scene, &camera, &p_on, &PassSpec::of(coarse, None));
            let rays_off = march_pass(&scene, &camera, &p_off, &PassSpec::of(coarse, None));
            let spec = PassSpec {
                shade: false,
                ..PassSpec::of(fine, None)
            };
            let finer = march_pass(&scene, &camera, &p_on, &spec);
            for y in 0..fine.height {
                for x in 0..fine.width {
                    let k = (y / 2 * coarse.width + x / 2) as usize;
                    let handed = cascade.handed_depth(&rays_on[k].ray, coarse.pixel_angle, &p_on);
                    let without =
                        cascade.handed_depth(&rays_off[k].ray, coarse.pixel_angle, &p_off);
                    assert!(
                        handed >= without,
                        "pixel ({x}, {y}): {handed} < {without}\n{:?}\n{:?}",
                        rays_on[k].ray,
                        rays_off[k].ray
                    );
                    if x % 2 == 0 && y % 2 == 0 && handed > without {
                        deeper += 1;
                    }
                    let f = &finer[(y * fine.width + x) as usize];
                    if f.ray.status == RayStatus::Hit {
                        hits += 1;
                        assert!(
                            f.ray.t >= handed,
                            "pixel ({x}, {y}): surface sample at {}, handed {handed}",
                            f.ray.t
                        );
                    }
                }
            }
        }
        assert!(hits > 100, "{hits}");
        assert!(deeper > 100, "{deeper} coarse rays hand down deeper");
    }

    /// A ray that misses the bounding sphere leaves exactly the result a pass's results start
    /// from, whatever it was handed, so the workers write nothing for it (`next_lane`).
    #[test]
    fn a_ray_that_misses_the_sphere_leaves_the_initial_result() {
        let camera = Camera::orbit(30.0, 20.0, 3.0, 8, 8);
        let away = camera.eye.normalize();
        let scene = Scene::tangle();
        let settings = RenderSettings::default();
        let params = MarchParams::new(&scene, &settings).unwrap();
        for handed in [f32::NEG_INFINITY, 0.0, 2.5, f32::INFINITY] {
            let lane = Lane::new(&params, 3, camera.eye, away, handed);
            assert_ne!(lane.ray.status, RayStatus::Marching);
            assert_eq!(lane.result(), PixelResult::missed());
        }
        let cascade = LodCascade::new(&camera, &settings);
        let by = HandDown {
            cascade: &cascade,
            params: &params,
            pixel_angle: cascade.passes()[0].pixel_angle,
        };
        for keep in [Keep::Rays, Keep::Shown, Keep::Handed(by)] {
            let start = PassOut::missed(4, 2, 2, keep);
            let mut set = PassOut::missed(4, 2, 2, keep);
            for i in 0..4 {
                set.set(i, &PixelResult::missed());
            }
            match (start, set) {
                (PassOut::Rays(a), PassOut::Rays(b)) => assert_eq!(a, b),
                (PassOut::Shown(a), PassOut::Shown(b)) => assert_eq!(a, b),
                (
                    PassOut::Handed {
                        depths: a,
                        stats: sa,
                        ..
                    },
                    PassOut::Handed {
                        depths: b,
                        stats: sb,
                        ..
                    },
                ) => {
                    assert_eq!(
                        a.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
                        b.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
                    );
                    assert_eq!(sa, sb);
                }
                _ => panic!("the kept kinds differ"),
            }
        }
    }

    /// The rays a tile sets up are [`Lane::new`]'s for every pixel whose ray enters the sphere,
    /// bit for bit, last pixel first, and none for a pixel whose ray misses it; the tiles cover
    /// every pixel once, at sizes that are not a multiple of [`TILE`].
    #[test]
    fn a_tile_sets_up_the_lanes_of_its_entering_rays() {
        let camera = Camera::orbit(30.0, 20.0, 2.2, 37, 21);
        let basis = camera.basis();
        let (w, h) = (19u32, 11u32);
        let start: Vec<f32> = (0..w * h).map(|i| 0.5 + (i % 7) as f32 * 0.4).collect();
        let pass = PassSpec {
            width: w,
            height: h,
            scale: 2.0,
            pixel_angle: 0.01,
            start: Some(&start),
            shade: false,
        };
        let tiles_x = w.div_ceil(TILE);
        // The tangle's box clips the rays: some enter the sphere and miss the box.
        let all = RenderSettings {
            box_clip: crate::settings::BoxClip::All,
            ..RenderSettings::default()
        };
        let params = MarchParams::new(&Scene::tangle(), &all).unwrap().for_pass(
            false,
            pass.pixel_angle,
            false,
        );
        assert!(params.clip_box.is_some());
        let source = PixelSource {
            camera: &camera,
            params,
            basis,
            pass: &pass,
            tiles_x,
            tiles: (tiles_x * h.div_ceil(TILE)) as usize,
            next_tile: AtomicUsize::new(0),
            keep: Keep::Rays,
            results: Mutex::new(PassOut::missed(0, 0, 0, Keep::Rays)),
        };
        let mut seen = vec![0u32; (w * h) as usize];
        let mut rays = Vec::new();
        while source.take_tile(&mut rays) {
            let mut last = usize::MAX;
            for f in rays.drain(..) {
                assert!(f.pixel < last, "last pixel first");
                last = f.pixel;
                seen[f.pixel] += 1;
                let (x, y) = (f.pixel as u32 % w, f.pixel as u32 / w);
                let dir = camera.ray_dir(&basis, (x as f32 + 0.5) * 2.0, (y as f32 + 0.5) * 2.0);
                let want = Lane::new(&params, f.pixel, camera.eye, dir, start[f.pixel]);
                assert_eq!(source.lane(f), want, "pixel ({x}, {y})");
            }
        }
        let (mut entering, mut missing) = (0, 0);
        for (i, &n) in seen.iter().enumerate() {
            let (x, y) = (i as u32 % w, i as u32 / w);
            let dir = camera.ray_dir(&basis, (x as f32 + 0.5) * 2.0, (y as f32 + 0.5) * 2.0);
            let enters =
                Lane::new(&params, i, camera.eye, dir, start[i]).ray.status == RayStatus::Marching;
            assert_eq!(n, u32::from(enters), "pixel ({x}, {y})");
            if enters {
                entering += 1;
            } else {
                missing += 1;
            }
        }
        assert!(
            entering > 20 && missing > 20,
            "{entering} enter, {missing} miss"
        );
    }

    /// A pass kept as its hand-down depths hands down what its rays would, with the same
    /// totals: the cascade's depths from [`march_pass`]'s rays, bit for bit.
    #[test]
    fn handed_passes_hand_down_what_their_rays_would() {
        let scene = Scene::tangle();
        let settings = RenderSettings::default();
        let params = MarchParams::new(&scene, &settings).unwrap();
        let camera = Camera::orbit(30.0, 20.0, 3.0, 96, 80);
        let cascade = LodCascade::new(&camera, &settings);
        let first = &cascade.passes()[0];
        let coarse = march_pass(&scene, &camera, &params, &PassSpec::of(first, None));
        let mut start = Vec::new();
        cascade.hand_down(first, coarse.iter().map(|r| &r.ray), &params, &mut start);
        let pass = &cascade.passes()[1];
        assert!(!cascade.needs_rays(pass) && !pass.last);
        let spec = PassSpec::of(pass, Some(&start));
        let rays = march_pass(&scene, &camera, &params, &spec);
        let by = HandDown {
            cascade: &cascade,
            params: &params,
            pixel_angle: pass.pixel_angle,
        };
        let PassOut::Handed { depths, stats, .. } =
            march_pass_into(&scene, &camera, &params, &spec, Keep::Handed(by))
        else {
            panic!("asked for the depths");
        };
        let want: Vec<u32> = rays
            .iter()
            .map(|r| {
                cascade
                    .handed_depth(&r.ray, pass.pixel_angle, &params)
                    .to_bits()
            })
            .collect();
        assert_eq!(depths.iter().map(|d| d.to_bits()).collect::<Vec<_>>(), want);
        assert_eq!(
            stats,
            PassStats::of(pass.width, pass.height, params.max_steps, &rays)
        );
        assert!(stats.hits > 0);
    }

    /// Every pass kept is the pass its totals describe, and the last is the frame's image.
    #[test]
    fn kept_passes_are_the_frames_passes() {
        let scene = Scene::tangle();
        let camera = Camera::orbit(30.0, 20.0, 3.0, 64, 48);
        let settings = RenderSettings::mode(crate::MarchMode::Combined);
        let (frame, passes) = CpuRenderer::new()
            .render_passes(&scene, &camera, &settings)
            .unwrap();
        assert!(passes.len() > 1);
        assert_eq!(passes.len(), frame.stats.passes.len());
        for (p, s) in passes.iter().zip(&frame.stats.passes) {
            assert_eq!((p.width, p.height), (s.width, s.height));
            assert_eq!(p.steps.iter().map(|&x| u64::from(x)).sum::<u64>(), s.steps);
            assert_eq!(p.hit.iter().filter(|&&h| h).count() as u64, s.hits);
        }
        let last = passes.last().unwrap();
        assert_eq!((&last.hit, &last.steps), (&frame.hit, &frame.steps));
        assert_eq!(last.value_queries, frame.value_queries);
        let plain = CpuRenderer::new()
            .render(&scene, &camera, &settings)
            .unwrap();
        assert_eq!((plain.hit, plain.steps), (frame.hit, frame.steps));
    }

    /// The largest camera's frame (8 GiB since the passes keep only what is read of them)
    /// does not fit a 4 GiB machine and is refused there with a message; an ordinary one passes;
    /// without a reading nothing is refused.
    #[test]
    fn frames_beyond_the_memory_are_refused_early() {
        let big = LodCascade::new(
            &Camera::orbit(0.0, 20.0, 3.0, 16384, 16384),
            &RenderSettings::default(),
        );
        let small = LodCascade::new(
            &Camera::orbit(0.0, 20.0, 3.0, 128, 128),
            &RenderSettings::default(),
        );
        assert!(frame_bytes(&big) > 4 << 30, "{}", frame_bytes(&big));
        assert!(frame_bytes(&small) < 16 << 20, "{}", frame_bytes(&small));
        let err = check_frame_memory(frame_bytes(&big), Some(4 << 30)).unwrap_err();
        assert!(err.to_string().contains("render smaller"), "{err}");
        assert!(check_frame_memory(frame_bytes(&small), Some(4 << 30)).is_ok());
        assert!(check_frame_memory(u64::MAX, None).is_ok());
        if cfg!(target_os = "linux") {
            assert!(available_memory().is_some_and(|b| b > 0));
        }
    }
}
