//! `nif view`: an interactive preview window (eframe on its wgpu renderer) with progressive
//! level of detail. This module parses arguments, checks for a display and runs the window; the
//! viewer itself is split at its seams:
//! - `worker`: the render thread (or, for tests, the calling thread), its jobs and replies;
//! - `presenter`: how a finished render becomes an egui texture, zero-copy or uploaded;
//! - `orbit`: the orbit camera and how drags and the wheel move it;
//! - `app`: the viewer's state and progressive refinement, independent of any window;
//! - `ui`: the side panel, read-outs, viewport and screenshot, and the eframe app.
//!
//! Renders run on a worker thread. With the wgpu backend they go through eframe's own wgpu device
//! into a texture the viewport samples (zero-copy); otherwise each finished frame is uploaded
//! once as an egui texture (`presenter` explains both).
//!
//! Public (and `#[doc(hidden)]` from the crate root) only for `tests/view.rs`, which drives the
//! viewer headless with `egui_kittest`.

mod app;
mod orbit;
mod presenter;
mod ui;
mod worker;

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use crate::args::{MarchArgs, SceneArgs, ensure_parent};
pub use app::{Controls, ViewerApp};
pub use orbit::Orbit;
pub use presenter::Presenter;
use ui::Window;
pub use worker::{Engine, Worker};

/// Arguments of `nif view`.
#[derive(Args, Debug)]
pub(crate) struct ViewArgs {
    /// A `.nif` file to view (overrides `--scene`).
    #[arg(value_name = "FILE")]
    file: Option<PathBuf>,
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    march: MarchArgs,
    /// Window size in points.
    #[arg(long, default_value = "1100x720", value_parser = crate::args::parse_size, value_name = "WxH")]
    size: (u32, u32),
    /// With `--screenshot`: UI frames to run before the screenshot (it also waits for the image
    /// to reach full resolution, at most 60 s).
    #[arg(long, default_value_t = 30)]
    frames: u64,
    /// Save what the window shows to this PNG after `--frames` frames, then exit.
    #[arg(long, value_name = "PNG")]
    screenshot: Option<PathBuf>,
}

/// Whether a windowing system is reachable: eframe is built for X11 only.
fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty())
}

pub(crate) fn run(a: &ViewArgs) -> Result<()> {
    let mut scene_args = a.scene.clone();
    if let Some(f) = &a.file {
        scene_args.scene = f.to_string_lossy().into_owned();
    }
    let scene = scene_args.load()?;
    let settings = a.march.settings()?;
    if !display_available() {
        bail!(
            "no display: DISPLAY is not set, so `nif view` cannot open a window (it needs X11, or \
             XWayland under Wayland). Render to a file instead: `nif render --scene {} -o out.png`",
            scene_args.scene
        );
    }
    let shot = a
        .screenshot
        .as_ref()
        .map(|p| ensure_parent(p))
        .transpose()?;
    let choice = a.march.backend;
    let (w, h) = a.size;
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("nif view")
            .with_inner_size([w as f32, h as f32]),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let frames = a.frames;
    let outcome = std::sync::Arc::new(std::sync::Mutex::new(None));
    let outcome_app = std::sync::Arc::clone(&outcome);
    let result = eframe::run_native(
        "nif view",
        options,
        Box::new(move |cc| {
            let ctx = cc.egui_ctx.clone();
            let mut app = app::start(
                scene,
                settings,
                choice,
                cc.wgpu_render_state.as_ref(),
                move || ctx.request_repaint(),
            )?;
            if let Some(p) = shot {
                app.screenshot_after(frames, p);
            }
            Ok(Box::new(Window {
                app,
                outcome: outcome_app,
            }))
        }),
    );
    match result {
        Ok(()) => {}
        Err(eframe::Error::AppCreation(e)) => bail!("cannot start the viewer: {e}"),
        Err(e) => {
            bail!("cannot open the window: {e}. Without a display, use `nif render` to write a PNG")
        }
    }
    let finished = outcome.lock().map(|mut o| o.take()).unwrap_or(None);
    match (finished, &a.screenshot) {
        (Some(Ok(p)), _) => {
            println!("screenshot → {}", p.display());
            Ok(())
        }
        (Some(Err(e)), Some(p)) => bail!("writing the screenshot {}: {e}", p.display()),
        (None, Some(p)) => bail!(
            "the window closed before the screenshot {} was taken",
            p.display()
        ),
        _ => Ok(()),
    }
}
