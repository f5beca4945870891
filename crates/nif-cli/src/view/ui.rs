//! The viewer's window: the side panel (knobs, buttons, read-outs), the viewport (the picture,
//! and the drags and wheel that move the [`Orbit`](super::Orbit)), the screenshot `--screenshot`
//! asks for, and the eframe app around it all. One UI frame draws, then dispatches and collects
//! renders ([`ViewerApp::show`]).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use egui::{Color32, ColorImage, PointerButton, Rect, Sense, Vec2};
use nif_render::output::{viridis, write_png};

use super::app::ViewerApp;
use super::presenter::{Shown, ShownPicture};

/// Largest side of a render, pixels.
const MAX_SIDE: u32 = 4096;

/// A screenshot the CLI asked for: taken once `frames` UI frames have passed and the image is
/// fully refined (or `deadline` passed), then the window closes.
pub(crate) struct ScreenshotPlan {
    frames: u64,
    path: PathBuf,
    deadline: Instant,
    requested: bool,
    result: Arc<Mutex<Option<Arc<ColorImage>>>>,
}

impl ViewerApp {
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

    /// Draws one UI frame: side panel, viewport, input; then asks for the next level and collects
    /// a finished one.
    pub fn show(&mut self, ui: &mut egui::Ui) {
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
        if self.refining() {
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
        ui.checkbox(&mut c.heatmap, "heat map of queries per pixel");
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
                        "heat map: 0 … {max} queries per pixel (bar on the right)"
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

/// The eframe app: the viewer plus where it reports the screenshot's outcome.
pub(crate) struct Window {
    /// The viewer.
    pub app: ViewerApp,
    /// Where [`ViewerApp::finished`] goes once set, for the CLI's exit status.
    pub outcome: Arc<Mutex<Option<Result<PathBuf, String>>>>,
}

impl eframe::App for Window {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.app.show(ui);
        if let Some(done) = self.app.finished.take()
            && let Ok(mut o) = self.outcome.lock()
        {
            *o = Some(done);
        }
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

/// The image drawn in `rect`: stretched to fill it (the render matches the viewport's aspect),
/// or, with `keep_aspect`, the largest centred rectangle of the image's aspect.
fn fit_rect(rect: Rect, iw: f32, ih: f32, keep_aspect: bool) -> Rect {
    if !keep_aspect || iw <= 0.0 || ih <= 0.0 {
        return rect;
    }
    let scale = (rect.width() / iw).min(rect.height() / ih);
    Rect::from_center_size(rect.center(), Vec2::new(iw * scale, ih * scale))
}
