//! `nif render`: one frame of a scene to PNG, heat map, EXR and stats JSON.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use nif_render::frame::step_cap_warning;
use nif_render::output::{write_exr, write_heatmap_png, write_png};
use nif_render::{Frame, create_renderer};

use crate::args::{CameraArgs, MarchArgs, SceneArgs, check_outputs, ensure_parent};

/// Arguments of `nif render`.
#[derive(Args, Debug)]
pub(crate) struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    march: MarchArgs,
    /// Where to write the colour image (PNG).
    #[arg(short, long, default_value = "nif.png")]
    output: PathBuf,
    /// Also write a heat map of queries per pixel (distance and value), with its colour bar (PNG).
    #[arg(long, value_name = "PNG")]
    heatmap: Option<PathBuf>,
    /// Also write depth and per-pixel step and query counts as float channels (OpenEXR).
    #[arg(long, value_name = "EXR")]
    exr: Option<PathBuf>,
    /// Also write the frame's statistics as JSON.
    #[arg(long, value_name = "JSON")]
    stats_json: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(short, long)]
    quiet: bool,
}

pub(crate) fn run(a: &RenderArgs) -> Result<()> {
    let inputs = a.scene.inputs();
    let mut outputs = vec![("--output", a.output.as_path())];
    for (flag, p) in [
        ("--heatmap", &a.heatmap),
        ("--exr", &a.exr),
        ("--stats-json", &a.stats_json),
    ] {
        if let Some(p) = p {
            outputs.push((flag, p.as_path()));
        }
    }
    check_outputs(&inputs, &outputs)?;
    let scene = a.scene.load()?;
    let camera = a.camera.camera()?;
    let settings = a.march.settings()?;
    if !scene.iso_in_range() {
        eprintln!(
            "warning: isovalue {} lies outside the data range [{}, {}]: every ray misses and the \
             image shows only the background",
            scene.iso, scene.norm.vmin, scene.norm.vmax
        );
    }
    let chosen = create_renderer(a.march.backend)?;
    let mut renderer = chosen.renderer;
    if !a.quiet {
        eprintln!("{} on {}", chosen.reason, renderer.device());
    }
    let frame = renderer.render(&scene, &camera, &settings)?;
    write_outputs(a, &frame)?;
    let s = &frame.stats;
    if let Some(w) = step_cap_warning(
        s.capped,
        s.pixels,
        settings.max_steps_for(&scene),
        settings.mode,
    ) {
        eprintln!("warning: {w}");
    }
    // An empty picture is never silent (the isovalue out of range was said above).
    if s.hits == 0 && scene.iso_in_range() {
        eprintln!(
            "warning: no ray hit the isosurface at {} (data range [{}, {}]): the image is only \
             background; try another --iso, or another camera",
            scene.iso, scene.norm.vmin, scene.norm.vmax
        );
    }
    if !a.quiet {
        let s = &frame.stats;
        // Where the cascade predicted it could not pay, the frame is one pass from the sphere
        // entry after its coarsest pass (`LodCascade::falls_back`): say so, since the mode asked
        // for did not run as named.
        let fell_back = if s.fell_back {
            "; the cascade fell back to one pass"
        } else {
            ""
        };
        println!(
            "{}×{} {} on {}: {} hits, {:.2} queries/pixel ({:.2} steps/pixel){fell_back}, {:.3} s → {}",
            frame.width,
            frame.height,
            s.mode,
            s.backend,
            s.hits,
            s.queries_per_pixel(),
            s.steps_per_pixel(),
            s.seconds,
            a.output.display()
        );
    }
    Ok(())
}

fn write_outputs(a: &RenderArgs, frame: &Frame) -> Result<()> {
    let (w, h) = (frame.width, frame.height);
    write_png(&ensure_parent(&a.output)?, w, h, &frame.color)?;
    if let Some(p) = &a.heatmap {
        write_heatmap_png(
            &ensure_parent(p)?,
            w,
            h,
            &frame.queries(),
            None,
            "queries per pixel",
        )?;
    }
    if let Some(p) = &a.exr {
        write_exr(
            &ensure_parent(p)?,
            w,
            h,
            &frame.depth,
            &frame.steps,
            &frame.sdf_queries,
            &frame.value_queries,
        )?;
    }
    if let Some(p) = &a.stats_json {
        let json = stats_json(frame)?;
        nif_core::files::write_atomically(&ensure_parent(p)?, json.as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// The stats JSON: every [`nif_render::FrameStats`] field plus per-pixel ratios.
pub(crate) fn stats_json(frame: &Frame) -> Result<String> {
    let mut v = serde_json::to_value(&frame.stats)?;
    if let Some(o) = v.as_object_mut() {
        o.insert("width".into(), frame.width.into());
        o.insert("height".into(), frame.height.into());
        o.insert(
            "queries_per_pixel".into(),
            frame.stats.queries_per_pixel().into(),
        );
        o.insert(
            "steps_per_pixel".into(),
            frame.stats.steps_per_pixel().into(),
        );
    }
    Ok(serde_json::to_string_pretty(&v)?)
}
