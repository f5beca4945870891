//! The viewer's state, independent of any window: the scene, the orbit camera, the side panel's
//! knobs, what is on screen, and progressive refinement over a render [`Worker`]. [`start`] wires
//! it to eframe's wgpu state; the drawing is in `ui`.
//!
//! Progressive refinement: every change (camera, isovalue, settings, viewport size) bumps a
//! generation and asks for level `K − 1`, a render of the whole scene at `W/2^(K−1) × H/2^(K−1)`.
//! Each time the result of level `k` of the current generation arrives it is shown and level
//! `k − 1` is asked for, until level 0 (full resolution). At most one render is in flight; a result
//! of an older generation is dropped and the coarsest level of the current one is asked for at
//! once. With a threaded [`Worker`] the UI thread never waits for a render.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::{egui_wgpu, wgpu};
use nif_core::Scene;
use nif_render::gpu::{Picture, WgpuOptions, WgpuRenderer};
use nif_render::{
    BackendChoice, BackendKind, Frame, FrameStats, MarchMode, RenderSettings, Renderer,
    create_renderer,
};

use super::orbit::Orbit;
use super::presenter::{Presenter, Shown, ShownPicture, upload_image};
use super::ui::ScreenshotPlan;
use super::worker::{Engine, Job, Rendered, Worker, submission_steps};

/// The side panel's knobs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controls {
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
    /// Show the heat map of queries per pixel instead of the shaded image.
    pub heatmap: bool,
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
                .map(|c| (Engine::Frames(c.renderer), c.reason))
                .map_err(|e| e.to_string())
        },
        wake,
    )?;
    if let Some(why) = why_not {
        note = format!("{note}; no zero-copy viewport: {why}");
    }
    Ok(ViewerApp::new(scene, settings, worker, device, note))
}

/// The viewer. The fields the window's drawing (`ui`) reads and writes are visible to the
/// `view` module; refinement's own bookkeeping is private to this one.
pub struct ViewerApp {
    scene: Scene,
    pub(super) orbit: Orbit,
    pub(super) controls: Controls,
    base: RenderSettings,
    worker: Worker,
    /// Device and backend, in words.
    pub(super) device: String,
    pub(super) backend_note: String,
    generation: u64,
    next_level: Option<u32>,
    in_flight: Option<(u64, u32)>,
    /// The last finished level of the current generation.
    reached: Option<u32>,
    pub(super) shown: Option<Shown>,
    /// The zero-copy path's egui side, when renders go to textures on eframe's device.
    presenter: Option<Presenter>,
    pub(super) view_px: (u32, u32),
    /// Render at this size instead of the viewport's (tests).
    pub size_override: Option<(u32, u32)>,
    /// UI frames drawn.
    pub(super) ui_frames: u64,
    /// When the last UI frame started, and the longest gap between two (after the first 3).
    pub(super) last_ui_frame: Option<Instant>,
    pub(super) longest_ui_gap: Duration,
    /// (UI frame, generation, level) of every render shown, oldest first (bounded).
    log: Vec<(u64, u64, u32)>,
    pub(super) status: String,
    pub(super) png_path: String,
    pub(super) screenshot: Option<ScreenshotPlan>,
    /// Set once the screenshot is written (or failed): the CLI's exit status.
    pub(crate) finished: Option<Result<PathBuf, String>>,
}

impl ViewerApp {
    /// A viewer of `scene` with `settings` as the starting knobs.
    pub fn new(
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

    /// The side panel's knobs.
    pub fn controls(&self) -> Controls {
        self.controls
    }

    /// Sets the knobs; a change restarts refinement.
    pub(crate) fn set_controls(&mut self, c: Controls) {
        if c != self.controls {
            self.controls = c;
            self.invalidate();
        }
    }

    /// The orbit camera.
    pub fn orbit(&self) -> Orbit {
        self.orbit
    }

    /// The isovalue slider's range: the data's range.
    pub fn iso_range(&self) -> std::ops::RangeInclusive<f32> {
        let (lo, hi) = (self.scene.norm.vmin, self.scene.norm.vmax);
        if lo < hi { lo..=hi } else { lo..=lo + 1.0 }
    }

    /// The level on screen (0 = full resolution), if any.
    pub fn shown_level(&self) -> Option<u32> {
        self.shown.as_ref().map(|s| s.level)
    }

    /// The frame on screen, when its pixels are on the CPU (the upload path).
    pub fn shown_frame(&self) -> Option<&Frame> {
        match &self.shown.as_ref()?.picture {
            ShownPicture::Upload { frame, .. } => Some(frame),
            ShownPicture::Native { .. } => None,
        }
    }

    /// Size and totals of what is on screen, on either path.
    pub fn shown_stats(&self) -> Option<(u32, u32, &FrameStats)> {
        self.shown.as_ref().map(|s| (s.width, s.height, &s.stats))
    }

    /// Sets the zero-copy path's egui side (tests; [`start`] sets it for the window).
    pub fn set_presenter(&mut self, p: Presenter) {
        self.presenter = Some(p);
    }

    /// How frames reach the screen: `zero-copy` (rendered into a texture on eframe's device) or
    /// `upload` (pixels through the CPU); that of the frame on screen, else of the set-up.
    pub fn viewport_path(&self) -> &'static str {
        let native = match &self.shown {
            Some(s) => matches!(s.picture, ShownPicture::Native { .. }),
            None => self.presenter.is_some(),
        };
        if native { "zero-copy" } else { "upload" }
    }

    /// Whether the current generation has reached full resolution.
    pub fn refined(&self) -> bool {
        self.reached == Some(0)
    }

    /// Whether a render is in flight or waiting to be asked for (the UI then keeps repainting).
    pub(super) fn refining(&self) -> bool {
        self.in_flight.is_some() || self.next_level.is_some()
    }

    /// (UI frame, generation, level) of every render shown so far, oldest first.
    pub fn log(&self) -> &[(u64, u64, u32)] {
        &self.log
    }

    /// The last error or note.
    pub fn status(&self) -> &str {
        &self.status
    }

    /// The settings a render uses now.
    pub fn settings(&self) -> RenderSettings {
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
    pub(super) fn invalidate(&mut self) {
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
    pub(super) fn dispatch(&mut self) {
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
    pub(super) fn collect(&mut self, ctx: &egui::Context) {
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
                self.shown = Some(Shown::native(p, frame, texture, level));
            }
        }
    }

    /// Shows `frame` on the upload path, as colour or heat map as the knobs say.
    pub(super) fn show_frame(&mut self, ctx: &egui::Context, frame: Frame, level: u32) {
        let (image, heatmap_max) = match upload_image(&frame, self.controls.heatmap) {
            Ok(v) => v,
            Err(e) => {
                self.status = e;
                return;
            }
        };
        let previous = self.shown.take().map(|s| s.picture);
        self.shown = Some(Shown::upload(
            ctx,
            previous,
            frame,
            level,
            image,
            heatmap_max,
        ));
    }

    /// Writes what the viewport shows (colour or heat map) as a PNG. On the zero-copy path the
    /// texture is read back now (the heat map then without its bar).
    pub fn save_png(&self, path: &Path) -> Result<(), String> {
        let s = self.shown.as_ref().ok_or("nothing rendered yet")?;
        s.write_png(path, self.presenter.as_ref())
    }
}
