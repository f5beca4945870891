//! The viewer's state machine, independent of any window: an orbit camera, the side panel's
//! settings, progressive refinement over a render worker, and the egui drawing of all of it.
//!
//! Progressive refinement: every change (camera, isovalue, settings, viewport size) bumps a
//! generation and asks for level `K − 1`, a render of the whole scene at `W/2^(K−1) × H/2^(K−1)`.
//! Each time the result of level `k` of the current generation arrives it is shown and level
//! `k − 1` is asked for, until level 0 (full resolution). At most one render is in flight; a result
//! of an older generation is dropped and the coarsest level of the current one is asked for at
//! once. With a threaded [`Worker`] the UI thread never waits for a render.
//!
//! How a frame reaches the screen ([`ViewerApp::viewport_path`]):
//! - **zero-copy**: when eframe runs on wgpu and the backend is wgpu, the worker renders with a
//!   [`WgpuRenderer`] made on eframe's own device and queue ([`WgpuRenderer::from_device`]) into
//!   a fresh RGBA8 texture ([`WgpuRenderer::render_to_texture`]: the cascade, the heat map and
//!   the per-pass counters all run on the device; only a few counters come back). The UI thread
//!   points one egui texture id at it ([`Presenter`]); no pixel goes through the CPU.
//! - **upload**: otherwise (the CPU backend, eframe on another renderer, or a device that cannot
//!   run the kernels) the worker returns a [`Frame`] and its pixels are uploaded once as an egui
//!   texture (none per UI frame).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use eframe::{egui_wgpu, wgpu};
use egui::{
    Color32, ColorImage, PointerButton, Rect, Sense, TextureHandle, TextureId, TextureOptions, Vec2,
};
use nif_core::{Camera, Scene, Vec3};
use nif_render::gpu::{
    Picture, TextureFrame, WgpuOptions, WgpuRenderer, create_texture, read_texture,
};
use nif_render::output::{heatmap_rgba, viridis, write_png};
use nif_render::{
    BackendChoice, BackendKind, Frame, FrameStats, MarchMode, RenderSettings, Renderer,
    create_renderer,
};

/// One render asked of the worker.
#[derive(Clone, Debug)]
pub(crate) struct Job {
    /// Generation of the request (bumped on every change).
    pub generation: u64,
    /// Progressive level: the image is `W/2^level × H/2^level`.
    pub level: u32,
    /// The scene, isovalue applied.
    pub scene: Arc<Scene>,
    /// The camera at the level's resolution.
    pub camera: Camera,
    /// Marching settings.
    pub settings: RenderSettings,
    /// What a texture render paints (a [`Frame`] holds both).
    pub picture: Picture,
}

/// What a render produced.
#[derive(Debug)]
pub(crate) enum Rendered {
    /// Pixels on the CPU, to upload.
    Pixels(Frame),
    /// A texture on eframe's device, drawn as it is.
    Texture {
        /// Size and totals.
        frame: TextureFrame,
        /// The picture.
        texture: wgpu::Texture,
    },
}

/// What renders: a renderer of [`Frame`]s, or the wgpu backend on eframe's device.
pub(crate) enum Engine {
    /// Any backend; frames come back as pixels.
    Frames(Box<dyn Renderer>),
    /// The wgpu backend on the window's device; frames stay there as textures.
    Shared(Box<WgpuRenderer>),
}

impl Engine {
    fn device(&self) -> String {
        match self {
            Self::Frames(r) => r.device().to_string(),
            Self::Shared(r) => r.device().to_string(),
        }
    }

    fn run(&mut self, job: &Job) -> Result<Rendered, String> {
        match self {
            Self::Frames(r) => r
                .render(&job.scene, &job.camera, &job.settings)
                .map(Rendered::Pixels)
                .map_err(|e| e.to_string()),
            Self::Shared(r) => {
                let texture = create_texture(r.wgpu_device(), job.camera.width, job.camera.height)
                    .map_err(|e| e.to_string())?;
                let frame = r
                    .render_to_texture(
                        &job.scene,
                        &job.camera,
                        &job.settings,
                        job.picture,
                        &texture,
                    )
                    .map_err(|e| e.to_string())?;
                Ok(Rendered::Texture { frame, texture })
            }
        }
    }
}

/// The UI side of the zero-copy path: one egui texture id, pointed at each new frame's texture.
pub(crate) struct Presenter {
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: Arc<egui::mutex::RwLock<egui_wgpu::Renderer>>,
    id: Option<TextureId>,
}

impl Presenter {
    /// A presenter drawing through `renderer` (egui's) on `device` / `queue`.
    pub(crate) fn new(
        device: wgpu::Device,
        queue: wgpu::Queue,
        renderer: Arc<egui::mutex::RwLock<egui_wgpu::Renderer>>,
    ) -> Self {
        Self {
            device,
            queue,
            renderer,
            id: None,
        }
    }

    /// A presenter on eframe's wgpu state.
    pub(crate) fn of(state: &egui_wgpu::RenderState) -> Self {
        Self::new(
            state.device.clone(),
            state.queue.clone(),
            Arc::clone(&state.renderer),
        )
    }

    /// Points the texture id at `texture` (registering it the first time) and returns the id.
    /// No pixels move: egui samples the texture where the renderer wrote it.
    fn show(&mut self, texture: &wgpu::Texture) -> TextureId {
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let mut r = self.renderer.write();
        match self.id {
            Some(id) => {
                r.update_egui_texture_from_wgpu_texture(
                    &self.device,
                    &view,
                    wgpu::FilterMode::Linear,
                    id,
                );
                id
            }
            None => {
                let id = r.register_native_texture(&self.device, &view, wgpu::FilterMode::Linear);
                self.id = Some(id);
                id
            }
        }
    }

    /// Reads `texture` back (the PNG button; waits for the device).
    fn read(&self, texture: &wgpu::Texture) -> Result<Vec<[u8; 4]>, String> {
        read_texture(&self.device, &self.queue, texture, Duration::from_secs(30))
            .map_err(|e| e.to_string())
    }
}

impl Drop for Presenter {
    fn drop(&mut self) {
        if let Some(id) = self.id.take() {
            self.renderer.write().free_texture(&id);
        }
    }
}

/// A finished render.
#[derive(Debug)]
pub(crate) struct Reply {
    /// The job's generation.
    pub generation: u64,
    /// The job's level.
    pub level: u32,
    /// The frame, or what went wrong.
    pub frame: Result<Rendered, String>,
}

/// Where renders happen.
pub(crate) enum Worker {
    /// On the calling thread, at once (tests: deterministic).
    #[allow(dead_code, reason = "tests/view.rs uses it")]
    Inline {
        /// The renderer.
        engine: Engine,
        /// The last reply, not yet collected.
        ready: Option<Box<Reply>>,
    },
    /// On a thread of its own: jobs in, replies out.
    Thread {
        /// Jobs go here.
        jobs: Sender<Job>,
        /// Replies come back here.
        replies: Receiver<Reply>,
    },
}

#[allow(dead_code, reason = "tests/view.rs uses it")]
impl Worker {
    /// A worker that renders on the calling thread.
    pub(crate) fn inline(renderer: Box<dyn Renderer>) -> Self {
        Self::inline_engine(Engine::Frames(renderer))
    }

    /// A worker that renders with `engine` on the calling thread.
    pub(crate) fn inline_engine(engine: Engine) -> Self {
        Self::Inline {
            engine,
            ready: None,
        }
    }

    /// A worker thread whose engine `make` creates there (renderers need not be `Send`). It
    /// returns the renderer's device description, or the error that stopped its creation.
    /// `wake` is called after each reply (e.g. to repaint the UI).
    pub(crate) fn spawn<F, W>(make: F, wake: W) -> Result<(Self, String, String), String>
    where
        F: FnOnce() -> Result<(Engine, String), String> + Send + 'static,
        W: Fn() + Send + 'static,
    {
        let (jobs, job_rx) = channel::<Job>();
        let (reply_tx, replies) = channel::<Reply>();
        let (hello_tx, hello_rx) = channel::<Result<(String, String), String>>();
        std::thread::Builder::new()
            .name("nif-view-render".into())
            .spawn(move || {
                let mut engine = match make() {
                    Ok((r, note)) => {
                        let _ = hello_tx.send(Ok((r.device(), note)));
                        r
                    }
                    Err(e) => {
                        let _ = hello_tx.send(Err(e));
                        return;
                    }
                };
                while let Ok(job) = job_rx.recv() {
                    let frame = engine.run(&job);
                    if reply_tx
                        .send(Reply {
                            generation: job.generation,
                            level: job.level,
                            frame,
                        })
                        .is_err()
                    {
                        return;
                    }
                    wake();
                }
            })
            .map_err(|e| format!("cannot start the render thread: {e}"))?;
        let (device, note) = hello_rx
            .recv()
            .map_err(|_| "the render thread stopped before it created a renderer".to_string())??;
        Ok((Self::Thread { jobs, replies }, device, note))
    }

    fn submit(&mut self, job: Job) -> Result<(), String> {
        match self {
            Self::Inline { engine, ready } => {
                let frame = engine.run(&job);
                *ready = Some(Box::new(Reply {
                    generation: job.generation,
                    level: job.level,
                    frame,
                }));
                Ok(())
            }
            Self::Thread { jobs, .. } => jobs
                .send(job)
                .map_err(|_| "the render thread has stopped".to_string()),
        }
    }

    fn poll(&mut self) -> Result<Option<Reply>, String> {
        match self {
            Self::Inline { ready, .. } => Ok(ready.take().map(|r| *r)),
            Self::Thread { replies, .. } => match replies.try_recv() {
                Ok(r) => Ok(Some(r)),
                Err(TryRecvError::Empty) => Ok(None),
                Err(TryRecvError::Disconnected) => Err("the render thread has stopped".into()),
            },
        }
    }
}

/// An orbit camera around a target point, in normalised units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Orbit {
    /// Degrees around the vertical axis, from +z.
    pub azimuth: f32,
    /// Degrees above the horizontal plane, in [−89, 89].
    pub elevation: f32,
    /// Distance from the target.
    pub distance: f32,
    /// The point looked at.
    pub target: Vec3,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
}

impl Default for Orbit {
    fn default() -> Self {
        Self {
            azimuth: 30.0,
            elevation: 20.0,
            distance: nif_core::camera::DEFAULT_DISTANCE,
            target: Vec3::ZERO,
            fov_deg: nif_core::camera::DEFAULT_FOV_DEG,
        }
    }
}

impl Orbit {
    /// The camera at `width × height`.
    pub(crate) fn camera(&self, width: u32, height: u32) -> Camera {
        let (az, el) = (self.azimuth.to_radians(), self.elevation.to_radians());
        let dir = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        let eye = self.target + self.distance * dir;
        Camera::look_at(eye, self.target, Vec3::Y, self.fov_deg, width, height)
    }

    /// Orbits by a drag of `delta` points.
    pub(crate) fn rotate(&mut self, delta: Vec2) {
        self.azimuth = (self.azimuth - 0.4 * delta.x).rem_euclid(360.0);
        self.elevation = (self.elevation + 0.4 * delta.y).clamp(-89.0, 89.0);
    }

    /// Pans by a drag of `delta` points in a view `view_height` points tall: the point under the
    /// cursor at the target's depth follows it.
    pub(crate) fn pan(&mut self, delta: Vec2, view_height: f32) {
        let basis = self.camera(1, 1).basis();
        let per_point = 2.0 * self.distance * basis.tan_half_fov / view_height.max(1.0);
        self.target += (-delta.x * basis.right + delta.y * basis.up) * per_point;
    }

    /// Zooms by a wheel scroll of `scroll` points (positive: closer).
    pub(crate) fn zoom(&mut self, scroll: f32) {
        self.distance = (self.distance * (-scroll * 0.002).exp()).clamp(0.2, 50.0);
    }
}

/// The side panel's knobs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Controls {
    /// Isovalue, data units.
    pub iso: f32,
    /// Lipschitz-adaptive steps.
    pub adaptive: bool,
    /// The level-of-detail cascade inside each render.
    pub lod: bool,
    /// Passes of the cascade, and levels of progressive refinement.
    pub levels: u32,
    /// Steps per ray per pass; `None`: the scene's default.
    pub max_steps: Option<u32>,
    /// Show the heat map of steps per pixel instead of the shaded image.
    pub heatmap: bool,
}

/// What is on screen.
struct Shown {
    level: u32,
    width: u32,
    height: u32,
    stats: FrameStats,
    heatmap_max: Option<u32>,
    picture: ShownPicture,
}

/// Where the picture on screen lives.
enum ShownPicture {
    /// Uploaded from the CPU.
    Upload {
        frame: Box<Frame>,
        texture: TextureHandle,
        /// The texture's pixels (colour or heat map, with its bar), kept for the PNG button.
        image: Arc<ColorImage>,
    },
    /// Rendered into a texture on eframe's device and drawn as it is.
    Native {
        texture: wgpu::Texture,
        id: TextureId,
    },
}

/// Starts the viewer for the window: with eframe on wgpu (`render_state`) and the wgpu backend
/// chosen (`wgpu`, or `auto` on a hardware adapter), renders go to textures on eframe's device
/// (zero-copy); otherwise, or when that device cannot run the kernels, to the backend
/// `create_renderer` picks, uploaded (the note says why). `wake` repaints the UI.
pub(crate) fn start<W>(
    scene: Scene,
    settings: RenderSettings,
    choice: BackendChoice,
    render_state: Option<&egui_wgpu::RenderState>,
    wake: W,
) -> Result<ViewerApp, String>
where
    W: Fn() + Clone + Send + 'static,
{
    let mut why_not = None;
    match render_state {
        None if choice == BackendChoice::Only(BackendKind::Wgpu) => {
            why_not = Some("eframe is not on wgpu".to_string());
        }
        None => {}
        Some(state) => {
            let info = state.adapter.get_info();
            let wanted = match choice {
                BackendChoice::Only(BackendKind::Wgpu) => true,
                // As `create_renderer`: a software adapter loses to the CPU backend.
                BackendChoice::Auto => info.device_type != wgpu::DeviceType::Cpu,
                BackendChoice::Only(_) => false,
            };
            if wanted {
                let (device, queue) = (state.device.clone(), state.queue.clone());
                let auto = choice == BackendChoice::Auto;
                let made = Worker::spawn(
                    move || {
                        let mut r =
                            WgpuRenderer::from_device(device, queue, info, WgpuOptions::default())
                                .map_err(|e| e.to_string())?;
                        r.set_submission_steps(submission_steps(r.is_software()));
                        let how = if auto { "auto: wgpu" } else { "wgpu" };
                        let note = format!("{how} backend on eframe's device, {}", r.device());
                        Ok((Engine::Shared(Box::new(r)), note))
                    },
                    wake.clone(),
                );
                match made {
                    Ok((worker, device, note)) => {
                        let mut app = ViewerApp::new(scene, settings, worker, device, note);
                        app.presenter = Some(Presenter::of(state));
                        return Ok(app);
                    }
                    Err(e) => why_not = Some(e),
                }
            }
        }
    }
    let (worker, device, mut note) = Worker::spawn(
        move || {
            create_renderer(choice)
                .map(|(r, note)| (Engine::Frames(r), note))
                .map_err(|e| e.to_string())
        },
        wake,
    )?;
    if let Some(why) = why_not {
        note = format!("{note}; no zero-copy viewport: {why}");
    }
    Ok(ViewerApp::new(scene, settings, worker, device, note))
}

/// A screenshot the CLI asked for: taken once `frames` UI frames have passed and the image is
/// fully refined (or `deadline` passed), then the window closes.
struct ScreenshotPlan {
    frames: u64,
    path: PathBuf,
    deadline: Instant,
    requested: bool,
    result: Arc<Mutex<Option<Arc<ColorImage>>>>,
}

/// The viewer.
pub(crate) struct ViewerApp {
    scene: Scene,
    orbit: Orbit,
    controls: Controls,
    base: RenderSettings,
    worker: Worker,
    /// Device and backend, in words.
    device: String,
    backend_note: String,
    generation: u64,
    next_level: Option<u32>,
    in_flight: Option<(u64, u32)>,
    /// The last finished level of the current generation.
    reached: Option<u32>,
    shown: Option<Shown>,
    /// The zero-copy path's egui side, when renders go to textures on eframe's device.
    presenter: Option<Presenter>,
    view_px: (u32, u32),
    /// Render at this size instead of the viewport's (tests).
    pub size_override: Option<(u32, u32)>,
    /// UI frames drawn.
    ui_frames: u64,
    /// When the last UI frame started, and the longest gap between two (after the first 3).
    last_ui_frame: Option<Instant>,
    longest_ui_gap: Duration,
    /// (UI frame, generation, level) of every render shown, oldest first (bounded).
    log: Vec<(u64, u64, u32)>,
    status: String,
    png_path: String,
    screenshot: Option<ScreenshotPlan>,
    /// Set once the screenshot is written (or failed): the CLI's exit status.
    pub finished: Option<Result<PathBuf, String>>,
}

/// Largest side of a render, pixels.
const MAX_SIDE: u32 = 4096;

impl ViewerApp {
    /// A viewer of `scene` with `settings` as the starting knobs.
    pub(crate) fn new(
        scene: Scene,
        settings: RenderSettings,
        worker: Worker,
        device: String,
        backend_note: String,
    ) -> Self {
        let controls = Controls {
            iso: scene.iso,
            adaptive: settings.mode.adaptive(),
            lod: settings.mode.lod(),
            levels: settings.lod_levels.clamp(1, 8),
            max_steps: settings.max_steps,
            heatmap: false,
        };
        let mut app = Self {
            scene,
            orbit: Orbit::default(),
            controls,
            base: settings,
            worker,
            device,
            backend_note,
            generation: 0,
            next_level: None,
            in_flight: None,
            reached: None,
            shown: None,
            presenter: None,
            view_px: (512, 512),
            size_override: None,
            ui_frames: 0,
            last_ui_frame: None,
            longest_ui_gap: Duration::ZERO,
            log: Vec::new(),
            status: String::new(),
            png_path: "nif-view.png".into(),
            screenshot: None,
            finished: None,
        };
        app.invalidate();
        app
    }

    /// Takes a screenshot of the window after `frames` UI frames (and full refinement, or 60 s),
    /// writes it to `path` and closes the window.
    pub(crate) fn screenshot_after(&mut self, frames: u64, path: PathBuf) {
        self.screenshot = Some(ScreenshotPlan {
            frames,
            path,
            deadline: Instant::now() + Duration::from_secs(60),
            requested: false,
            result: Arc::new(Mutex::new(None)),
        });
    }

    #[allow(dead_code, reason = "tests/view.rs uses it")]
    /// The side panel's knobs.
    pub(crate) fn controls(&self) -> Controls {
        self.controls
    }

    /// Sets the knobs; a change restarts refinement.
    pub(crate) fn set_controls(&mut self, c: Controls) {
        if c != self.controls {
            self.controls = c;
            self.invalidate();
        }
    }

    #[allow(dead_code, reason = "tests/view.rs uses it")]
    /// The orbit camera.
    pub(crate) fn orbit(&self) -> Orbit {
        self.orbit
    }

    /// The isovalue slider's range: the data's range.
    pub(crate) fn iso_range(&self) -> std::ops::RangeInclusive<f32> {
        let (lo, hi) = (self.scene.norm.vmin, self.scene.norm.vmax);
        if lo < hi { lo..=hi } else { lo..=lo + 1.0 }
    }

    #[allow(dead_code, reason = "tests/view.rs uses it")]
    /// The level on screen (0 = full resolution), if any.
    pub(crate) fn shown_level(&self) -> Option<u32> {
        self.shown.as_ref().map(|s| s.level)
    }

    #[allow(dead_code, reason = "tests/view.rs uses it")]
    /// The frame on screen, when its pixels are on the CPU (the upload path).
    pub(crate) fn shown_frame(&self) -> Option<&Frame> {
        match &self.shown.as_ref()?.picture {
            ShownPicture::Upload { frame, .. } => Some(frame),
            ShownPicture::Native { .. } => None,
        }
    }

    #[allow(dead_code, reason = "tests/view.rs uses it")]
    /// Size and totals of what is on screen, on either path.
    pub(crate) fn shown_stats(&self) -> Option<(u32, u32, &FrameStats)> {
        self.shown.as_ref().map(|s| (s.width, s.height, &s.stats))
    }

    #[allow(dead_code, reason = "tests/view.rs uses it")]
    /// Sets the zero-copy path's egui side (tests; [`start`] sets it for the window).
    pub(crate) fn set_presenter(&mut self, p: Presenter) {
        self.presenter = Some(p);
    }

    /// How frames reach the screen: `zero-copy` (rendered into a texture on eframe's device) or
    /// `upload` (pixels through the CPU); that of the frame on screen, else of the set-up.
    pub(crate) fn viewport_path(&self) -> &'static str {
        let native = match &self.shown {
            Some(s) => matches!(s.picture, ShownPicture::Native { .. }),
            None => self.presenter.is_some(),
        };
        if native { "zero-copy" } else { "upload" }
    }

    /// Whether the current generation has reached full resolution.
    pub(crate) fn refined(&self) -> bool {
        self.reached == Some(0)
    }

    /// (UI frame, generation, level) of every render shown so far, oldest first.
    #[allow(dead_code, reason = "tests/view.rs uses it")]
    pub(crate) fn log(&self) -> &[(u64, u64, u32)] {
        &self.log
    }

    /// The last error or note.
    #[allow(dead_code, reason = "tests/view.rs uses it")]
    pub(crate) fn status(&self) -> &str {
        &self.status
    }

    /// The settings a render uses now.
    pub(crate) fn settings(&self) -> RenderSettings {
        let c = &self.controls;
        let mode = match (c.adaptive, c.lod) {
            (false, false) => MarchMode::Baseline,
            (true, false) => MarchMode::Adaptive,
            (false, true) => MarchMode::Lod,
            (true, true) => MarchMode::Combined,
        };
        RenderSettings {
            mode,
            max_steps: c.max_steps,
            lod_levels: c.levels,
            ..self.base
        }
    }

    /// Restarts refinement at the coarsest level.
    fn invalidate(&mut self) {
        self.generation += 1;
        self.reached = None;
        self.next_level = Some(self.controls.levels.saturating_sub(1));
    }

    /// Resets the camera.
    pub(crate) fn reset_view(&mut self) {
        self.orbit = Orbit::default();
        self.invalidate();
    }

    /// Asks the worker for the next level, unless a render is in flight; never waits.
    pub(crate) fn dispatch(&mut self) {
        if self.in_flight.is_some() {
            return;
        }
        let Some(level) = self.next_level.take() else {
            return;
        };
        let (w, h) = self.size_override.unwrap_or(self.view_px);
        let (lw, lh) = ((w >> level).max(1), (h >> level).max(1));
        let mut scene = self.scene.clone();
        scene.iso = self.controls.iso;
        let job = Job {
            generation: self.generation,
            level,
            scene: Arc::new(scene),
            camera: self.orbit.camera(lw, lh),
            settings: self.settings(),
            picture: if self.controls.heatmap {
                Picture::Heatmap { max: None }
            } else {
                Picture::Shaded
            },
        };
        match self.worker.submit(job) {
            Ok(()) => self.in_flight = Some((self.generation, level)),
            Err(e) => self.status = e,
        }
    }

    /// Collects at most one finished render (so one level per frame); never waits. A result of
    /// an older generation is dropped and the coarsest level of the current one asked for.
    pub(crate) fn collect(&mut self, ctx: &egui::Context) {
        match self.worker.poll() {
            Ok(Some(reply)) => {
                self.in_flight = None;
                if reply.generation == self.generation {
                    match reply.frame {
                        Ok(rendered) => {
                            self.show_rendered(ctx, rendered, reply.level);
                            if self.log.len() >= 1024 {
                                self.log.clear();
                            }
                            self.log
                                .push((self.ui_frames, reply.generation, reply.level));
                            self.reached = Some(reply.level);
                            self.next_level = reply.level.checked_sub(1);
                        }
                        Err(e) => {
                            self.status = format!("render failed: {e}");
                            self.next_level = None;
                        }
                    }
                } else if self.next_level.is_none() {
                    self.next_level = Some(self.controls.levels.saturating_sub(1));
                }
            }
            Ok(None) => {}
            Err(e) => {
                self.status = e;
                self.in_flight = None;
                self.next_level = None;
            }
        }
    }

    fn show_rendered(&mut self, ctx: &egui::Context, rendered: Rendered, level: u32) {
        match rendered {
            Rendered::Pixels(frame) => self.show_frame(ctx, frame, level),
            Rendered::Texture { frame, texture } => {
                let Some(p) = self.presenter.as_mut() else {
                    self.status = "a texture frame arrived without a zero-copy presenter".into();
                    return;
                };
                let id = p.show(&texture);
                self.shown = Some(Shown {
                    level,
                    width: frame.width,
                    height: frame.height,
                    stats: frame.stats,
                    heatmap_max: frame.heatmap_max,
                    picture: ShownPicture::Native { texture, id },
                });
            }
        }
    }

    fn show_frame(&mut self, ctx: &egui::Context, frame: Frame, level: u32) {
        let (image, heatmap_max) = match self.image_of(&frame) {
            Ok(v) => v,
            Err(e) => {
                self.status = e;
                return;
            }
        };
        let image = Arc::new(image);
        let options = TextureOptions::LINEAR;
        let texture = match self.shown.take().map(|s| s.picture) {
            Some(ShownPicture::Upload { mut texture, .. }) => {
                texture.set(Arc::clone(&image), options);
                texture
            }
            _ => ctx.load_texture("nif-view", Arc::clone(&image), options),
        };
        self.shown = Some(Shown {
            level,
            width: frame.width,
            height: frame.height,
            stats: frame.stats.clone(),
            heatmap_max,
            picture: ShownPicture::Upload {
                frame: Box::new(frame),
                texture,
                image,
            },
        });
    }

    fn image_of(&self, frame: &Frame) -> Result<(ColorImage, Option<u32>), String> {
        let (w, h) = (frame.width as usize, frame.height as usize);
        if self.controls.heatmap {
            let (px, hw, hh, max) = heatmap_rgba(&frame.steps, frame.width, frame.height, None)
                .map_err(|e| format!("heat map: {e}"))?;
            Ok((rgba_image(hw as usize, hh as usize, &px), Some(max)))
        } else {
            Ok((rgba_image(w, h, &frame.color), None))
        }
    }

    /// Writes what the viewport shows (colour or heat map) as a PNG. On the zero-copy path the
    /// texture is read back now (the heat map then without its bar).
    pub(crate) fn save_png(&self, path: &Path) -> Result<(), String> {
        let s = self.shown.as_ref().ok_or("nothing rendered yet")?;
        match &s.picture {
            ShownPicture::Upload { image, .. } => {
                let px: Vec<[u8; 4]> = image.pixels.iter().map(|c| c.to_array()).collect();
                let [w, h] = image.size;
                write_png(path, w as u32, h as u32, &px).map_err(|e| e.to_string())
            }
            ShownPicture::Native { texture, .. } => {
                let p = self
                    .presenter
                    .as_ref()
                    .ok_or("no zero-copy presenter to read the texture with")?;
                let px = p.read(texture)?;
                write_png(path, s.width, s.height, &px).map_err(|e| e.to_string())
            }
        }
    }

    /// Draws one UI frame: side panel, viewport, input; then asks for the next level and collects
    /// a finished one.
    pub(crate) fn show(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.ui_frames += 1;
        let now = Instant::now();
        if let Some(last) = self.last_ui_frame.replace(now)
            && self.ui_frames > 3
        {
            self.longest_ui_gap = self.longest_ui_gap.max(now - last);
        }
        egui::Panel::right("nif-view-controls")
            .resizable(false)
            .default_size(250.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui));
            });
        egui::CentralPanel::default().show(ui, |ui| self.viewport(ui));
        // A change this frame starts its coarsest level at once, not a frame later.
        self.dispatch();
        self.collect(&ctx);
        self.screenshot_step(&ctx);
        if self.in_flight.is_some() || self.next_level.is_some() {
            ctx.request_repaint_after(Duration::from_millis(15));
        }
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("nif view");
        let mut c = self.controls;
        ui.add(egui::Slider::new(&mut c.iso, self.iso_range()).text("isovalue"));
        ui.checkbox(&mut c.adaptive, "adaptive steps");
        ui.checkbox(&mut c.lod, "LoD cascade");
        ui.add(egui::Slider::new(&mut c.levels, 1..=8).text("levels"));
        let mut auto = c.max_steps.is_none();
        ui.checkbox(&mut auto, "max steps: scene default");
        if auto {
            c.max_steps = None;
        } else {
            let mut n = c.max_steps.unwrap_or(1024);
            ui.add(
                egui::Slider::new(&mut n, 1..=8192)
                    .logarithmic(true)
                    .text("max steps"),
            );
            c.max_steps = Some(n);
        }
        ui.checkbox(&mut c.heatmap, "heat map of steps per pixel");
        let heatmap_changed = c.heatmap != self.controls.heatmap;
        if heatmap_changed {
            // Only the picture changes: redraw what is shown, no new render.
            self.controls.heatmap = c.heatmap;
            match self.shown.take() {
                Some(Shown {
                    picture: ShownPicture::Upload { frame, .. },
                    level,
                    ..
                }) => {
                    let ctx = ui.ctx().clone();
                    self.show_frame(&ctx, *frame, level);
                }
                // Zero-copy: the pixels are painted on the device, so render again.
                Some(native) => {
                    self.shown = Some(native);
                    self.invalidate();
                }
                None => {}
            }
        }
        self.set_controls(c);
        if ui.button("Reset view").clicked() {
            self.reset_view();
        }
        ui.horizontal(|ui| {
            let label = ui.label("PNG:");
            ui.text_edit_singleline(&mut self.png_path)
                .labelled_by(label.id);
        });
        if ui.button("Save PNG").clicked() {
            let p = PathBuf::from(&self.png_path);
            self.status = match self.save_png(&p) {
                Ok(()) => format!("saved {}", p.display()),
                Err(e) => format!("saving {}: {e}", p.display()),
            };
        }
        ui.separator();
        self.readout(ui);
    }

    fn readout(&self, ui: &mut egui::Ui) {
        let o = &self.orbit;
        match &self.shown {
            Some(s) => {
                let st = &s.stats;
                let level = if s.level == 0 {
                    "full resolution".to_string()
                } else {
                    format!("level {} of {}", s.level, self.controls.levels)
                };
                ui.label(format!("shown: {}×{} ({level})", s.width, s.height));
                ui.label(format!("frame time: {:.1} ms", st.seconds * 1e3));
                ui.label(format!(
                    "queries per frame: {} ({:.2}/pixel)",
                    st.sdf_queries + st.value_queries,
                    st.queries_per_pixel()
                ));
                ui.label(format!("mode: {}, hits: {}", st.mode, st.hits));
                if let Some(max) = s.heatmap_max {
                    ui.label(format!(
                        "heat map: 0 … {max} steps per pixel (bar on the right)"
                    ));
                }
                ui.label(format!(
                    "viewport: {}",
                    match s.picture {
                        ShownPicture::Native { .. } =>
                            "zero-copy (rendered into a texture on eframe's wgpu device)",
                        ShownPicture::Upload { .. } => "upload (pixels copied through the CPU)",
                    }
                ));
            }
            None => {
                ui.label("rendering…");
            }
        }
        ui.label(if self.refined() {
            "refined"
        } else {
            "refining…"
        });
        ui.label(format!(
            "camera: az {:.1}°, el {:.1}°, dist {:.2}, target ({:.2}, {:.2}, {:.2})",
            o.azimuth, o.elevation, o.distance, o.target.x, o.target.y, o.target.z
        ));
        ui.label(format!("backend: {}", self.backend_note));
        ui.label(format!("device: {}", self.device));
        if !self.status.is_empty() {
            ui.label(&self.status);
        }
        ui.small(
            "drag: orbit · right/middle or shift-drag: pan · wheel: zoom · double-click: reset",
        );
    }

    fn viewport(&mut self, ui: &mut egui::Ui) {
        let avail = ui.available_size().max(Vec2::splat(8.0));
        let (rect, response) = ui.allocate_exact_size(avail, Sense::click_and_drag());
        let ppp = ui.ctx().pixels_per_point();
        let px = (
            ((avail.x * ppp).round() as u32).clamp(8, MAX_SIDE),
            ((avail.y * ppp).round() as u32).clamp(8, MAX_SIDE),
        );
        if px != self.view_px {
            self.view_px = px;
            if self.size_override.is_none() {
                self.invalidate();
            }
        }
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_gray(20));
        if let Some(s) = &self.shown {
            let uv = Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
            match &s.picture {
                ShownPicture::Upload { texture, image, .. } => {
                    let [iw, ih] = image.size;
                    let fit = fit_rect(rect, iw as f32, ih as f32, s.heatmap_max.is_some());
                    painter.image(texture.id(), fit, uv, Color32::WHITE);
                }
                ShownPicture::Native { id, .. } => {
                    painter.image(*id, rect, uv, Color32::WHITE);
                    if let Some(max) = s.heatmap_max {
                        heat_legend(&painter, rect, max);
                    }
                }
            }
        }
        let shift = ui.input(|i| i.modifiers.shift);
        let delta = response.drag_delta();
        if delta != Vec2::ZERO {
            if response.dragged_by(PointerButton::Secondary)
                || response.dragged_by(PointerButton::Middle)
                || (shift && response.dragged_by(PointerButton::Primary))
            {
                self.orbit.pan(delta, rect.height());
                self.invalidate();
            } else if response.dragged_by(PointerButton::Primary) {
                self.orbit.rotate(delta);
                self.invalidate();
            }
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.orbit.zoom(scroll);
                self.invalidate();
            }
        }
        if response.double_clicked() {
            self.reset_view();
        }
    }

    fn screenshot_step(&mut self, ctx: &egui::Context) {
        let refined = self.refined();
        let path = self.viewport_path();
        let Some(plan) = &mut self.screenshot else {
            return;
        };
        let taken = plan.result.lock().map(|mut r| r.take()).unwrap_or(None);
        if let Some(image) = taken {
            let px: Vec<[u8; 4]> = image.pixels.iter().map(|c| c.to_array()).collect();
            let [w, h] = image.size;
            let r = write_png(&plan.path, w as u32, h as u32, &px)
                .map(|()| plan.path.clone())
                .map_err(|e| e.to_string());
            // For scripts and tests: which path drew the viewport.
            println!(
                "viewport: {path} (longest gap between UI frames: {:.1} ms)",
                self.longest_ui_gap.as_secs_f64() * 1e3
            );
            self.finished = Some(r);
            self.screenshot = None;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        let ready = self.ui_frames >= plan.frames && (refined || Instant::now() > plan.deadline);
        if ready && !plan.requested {
            plan.requested = true;
            let slot = Arc::clone(&plan.result);
            let waker = ctx.clone();
            ctx.request_screenshot(move |image| {
                if let Ok(mut s) = slot.lock() {
                    *s = Some(image);
                }
                waker.request_repaint();
            });
        }
        ctx.request_repaint();
    }
}

/// Worst-case ray steps per submission on the shared queue (see
/// [`WgpuRenderer::set_submission_steps`]): on a hardware GPU the window's frames then wait for
/// at most one such submission, not a whole frame. On a software adapter (lavapipe) the "GPU"
/// is the CPU the UI also draws on, so interleaving gains nothing and each split costs a UI
/// frame: one submission (measured: splitting stretched a 1100×720 refinement from seconds to
/// ~30 s under Xvfb). `NIF_VIEW_SUBMISSION_STEPS` overrides it (0: one submission).
fn submission_steps(software: bool) -> Option<u64> {
    let asked = std::env::var("NIF_VIEW_SUBMISSION_STEPS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok());
    match asked {
        Some(0) => None,
        Some(n) => Some(n),
        None if software => None,
        None => Some(1 << 26),
    }
}

/// The heat map's colour bar, drawn by egui over the right edge of the viewport (the zero-copy
/// texture holds only the image): viridis from 0 (bottom) to `max` (top).
fn heat_legend(painter: &egui::Painter, rect: Rect, max: u32) {
    let (w, pad) = (12.0, 8.0);
    let top = rect.top() + pad + 8.0;
    let bottom = rect.bottom() - pad - 8.0;
    if bottom - top < 20.0 {
        return;
    }
    let x = rect.right() - pad - w;
    let n = 48;
    for k in 0..n {
        let (t0, t1) = (k as f32 / n as f32, (k + 1) as f32 / n as f32);
        let c = viridis((t0 + t1) / 2.0);
        let y0 = bottom - t1 * (bottom - top);
        let y1 = bottom - t0 * (bottom - top);
        painter.rect_filled(
            Rect::from_min_max(egui::pos2(x, y0), egui::pos2(x + w, y1)),
            0.0,
            Color32::from_rgb(c[0], c[1], c[2]),
        );
    }
    let font = egui::FontId::monospace(11.0);
    for (v, y) in [(0, bottom), (max, top)] {
        painter.text(
            egui::pos2(x - 4.0, y),
            egui::Align2::RIGHT_CENTER,
            v.to_string(),
            font.clone(),
            Color32::from_gray(235),
        );
    }
}

/// An egui image from RGBA8 pixels.
fn rgba_image(w: usize, h: usize, px: &[[u8; 4]]) -> ColorImage {
    ColorImage::from_rgba_unmultiplied([w, h], bytemuck_flat(px))
}

fn bytemuck_flat(px: &[[u8; 4]]) -> &[u8] {
    px.as_flattened()
}

/// The image drawn in `rect`: stretched to fill it (the render matches the viewport's aspect),
/// or, with `keep_aspect`, the largest centred rectangle of the image's aspect.
fn fit_rect(rect: Rect, iw: f32, ih: f32, keep_aspect: bool) -> Rect {
    if !keep_aspect || iw <= 0.0 || ih <= 0.0 {
        return rect;
    }
    let scale = (rect.width() / iw).min(rect.height() / ih);
    Rect::from_center_size(rect.center(), Vec2::new(iw * scale, ih * scale))
}
