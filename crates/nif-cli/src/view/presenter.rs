//! How a finished render reaches the screen as an egui texture, on one of two paths
//! ([`ViewerApp::viewport_path`]):
//! - **zero-copy**: when eframe runs on wgpu and the backend is wgpu, the worker renders with a
//!   [`WgpuRenderer`] made on eframe's own device and queue ([`WgpuRenderer::from_device`]) into
//!   a fresh RGBA8 texture ([`WgpuRenderer::render_to_texture`]: the cascade, the heat map and
//!   the per-pass counters all run on the device; only a few counters come back). The UI thread
//!   points one egui texture id at it ([`Presenter`]); no pixel goes through the CPU.
//! - **upload**: otherwise (the CPU backend, eframe on another renderer, or a device that cannot
//!   run the kernels) the worker returns a [`Frame`] and its pixels are uploaded once as an egui
//!   texture ([`Shown::upload`]; none per UI frame).
//!
//! [`ViewerApp::viewport_path`]: super::ViewerApp::viewport_path
//! [`WgpuRenderer`]: nif_render::gpu::WgpuRenderer
//! [`WgpuRenderer::from_device`]: nif_render::gpu::WgpuRenderer::from_device
//! [`WgpuRenderer::render_to_texture`]: nif_render::gpu::WgpuRenderer::render_to_texture

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use eframe::{egui_wgpu, wgpu};
use egui::{ColorImage, TextureHandle, TextureId, TextureOptions};
use nif_render::gpu::{TextureFrame, read_texture};
use nif_render::output::{heatmap_rgba, write_png};
use nif_render::{Frame, FrameStats};

/// The UI side of the zero-copy path: one egui texture id, pointed at each new frame's texture.
pub struct Presenter {
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: Arc<egui::mutex::RwLock<egui_wgpu::Renderer>>,
    id: Option<TextureId>,
}

impl Presenter {
    /// A presenter drawing through `renderer` (egui's) on `device` / `queue`.
    pub fn new(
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

/// What is on screen.
pub(crate) struct Shown {
    /// Progressive level (0 = full resolution).
    pub level: u32,
    /// Render width, pixels.
    pub width: u32,
    /// Render height, pixels.
    pub height: u32,
    /// The render's totals.
    pub stats: FrameStats,
    /// The heat map's top step count, when the heat map is shown.
    pub heatmap_max: Option<u32>,
    /// The picture itself.
    pub picture: ShownPicture,
}

/// Where the picture on screen lives.
pub(crate) enum ShownPicture {
    /// Uploaded from the CPU.
    Upload {
        /// The render, kept whole: toggling the heat map re-colours it without a new render.
        frame: Box<Frame>,
        /// The egui texture the pixels went to.
        texture: TextureHandle,
        /// The texture's pixels (colour or heat map, with its bar), kept for the PNG button.
        image: Arc<ColorImage>,
    },
    /// Rendered into a texture on eframe's device and drawn as it is.
    Native {
        /// The picture, on eframe's device.
        texture: wgpu::Texture,
        /// The presenter's egui texture id, pointed at `texture`.
        id: TextureId,
    },
}

impl Shown {
    /// The upload path: `image` (made by [`upload_image`] from `frame`) goes to an egui texture,
    /// the previous picture's own when it was uploaded too, else a new one.
    pub(crate) fn upload(
        ctx: &egui::Context,
        previous: Option<ShownPicture>,
        frame: Frame,
        level: u32,
        image: ColorImage,
        heatmap_max: Option<u32>,
    ) -> Self {
        let image = Arc::new(image);
        let options = TextureOptions::LINEAR;
        let texture = match previous {
            Some(ShownPicture::Upload { mut texture, .. }) => {
                texture.set(Arc::clone(&image), options);
                texture
            }
            _ => ctx.load_texture("nif-view", Arc::clone(&image), options),
        };
        Self {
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
        }
    }

    /// The zero-copy path: `presenter`'s texture id now shows `texture`.
    pub(crate) fn native(
        presenter: &mut Presenter,
        frame: TextureFrame,
        texture: wgpu::Texture,
        level: u32,
    ) -> Self {
        let id = presenter.show(&texture);
        Self {
            level,
            width: frame.width,
            height: frame.height,
            stats: frame.stats,
            heatmap_max: frame.heatmap_max,
            picture: ShownPicture::Native { texture, id },
        }
    }

    /// Writes the picture (colour or heat map) as a PNG. On the zero-copy path `presenter` reads
    /// the texture back now (the heat map then without its bar).
    pub(crate) fn write_png(
        &self,
        path: &Path,
        presenter: Option<&Presenter>,
    ) -> Result<(), String> {
        match &self.picture {
            ShownPicture::Upload { image, .. } => {
                let px: Vec<[u8; 4]> = image.pixels.iter().map(|c| c.to_array()).collect();
                let [w, h] = image.size;
                write_png(path, w as u32, h as u32, &px).map_err(|e| e.to_string())
            }
            ShownPicture::Native { texture, .. } => {
                let p = presenter.ok_or("no zero-copy presenter to read the texture with")?;
                let px = p.read(texture)?;
                write_png(path, self.width, self.height, &px).map_err(|e| e.to_string())
            }
        }
    }
}

/// The pixels the upload path shows for `frame`: its colours, or with `heatmap` its queries per
/// pixel as a heat map with a colour bar (and the bar's top).
pub(crate) fn upload_image(
    frame: &Frame,
    heatmap: bool,
) -> Result<(ColorImage, Option<u32>), String> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    if heatmap {
        let (px, hw, hh, max) = heatmap_rgba(&frame.queries(), frame.width, frame.height, None)
            .map_err(|e| format!("heat map: {e}"))?;
        Ok((rgba_image(hw as usize, hh as usize, &px), Some(max)))
    } else {
        Ok((rgba_image(w, h, &frame.color), None))
    }
}

/// An egui image from RGBA8 pixels.
fn rgba_image(w: usize, h: usize, px: &[[u8; 4]]) -> ColorImage {
    ColorImage::from_rgba_unmultiplied([w, h], px.as_flattened())
}
