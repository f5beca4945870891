//! The box clip (`RenderSettings::box_clip`) against the sphere-traced box, on scenes whose
//! domain is an analytic axis-aligned box: queries per pixel (all passes and the last), and the
//! hits each render misses or adds against the exhaustive δ/10 march of the same networks
//! (`stability::reference_frame`), that reference itself clipped (the exact box) and not (the
//! box sphere traced at ε = δ/100), and the hits whose depth is more than δ/4 from it.
//!
//! `cargo run --release -p nif-render --example box_clip -- [--cameras N] [--size W] [tangle | FILE.nif]…`

use nif_core::{Camera, NifFile, Scene};
use nif_render::stability::{compare, reference_frame};
use nif_render::{BoxClip, CpuRenderer, RenderSettings, Renderer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut take = |flag: &str, default: u32| -> Result<u32, Box<dyn std::error::Error>> {
        Ok(match args.iter().position(|a| a == flag) {
            Some(i) => {
                let v = args.get(i + 1).ok_or("a value after the flag")?.parse()?;
                args.drain(i..i + 2);
                v
            }
            None => default,
        })
    };
    let cameras = take("--cameras", 4)? as usize;
    let size = take("--size", 256)?;
    println!(
        "| scene | clip | q/px | last pass q/px | reference | hits | missed | spurious | depth > δ/4 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for arg in &args {
        let scene = if arg == "tangle" {
            Scene::tangle()
        } else {
            NifFile::read(arg.as_ref())?.scene
        };
        let name = std::path::Path::new(arg)
            .file_stem()
            .map_or(arg.clone(), |s| s.to_string_lossy().into_owned());
        for camera in Camera::fibonacci(cameras, 2.5, size, size) {
            let refs = [true, false].map(|clip| reference_with(&scene, &camera, clip));
            for clip in [BoxClip::Off, BoxClip::Shown, BoxClip::All] {
                let clip_name = clip.name();
                let settings = RenderSettings {
                    box_clip: clip,
                    ..RenderSettings::default()
                };
                let frame = CpuRenderer::new().render(&scene, &camera, &settings)?;
                let last = frame.stats.passes.last().map_or(0.0, |p| {
                    (p.sdf_queries + p.value_queries) as f64 / f64::from(p.width * p.height)
                });
                for (reference, r) in refs.iter().zip(["exact box", "traced box"]) {
                    let reference = reference.as_ref().map_err(|e| e.to_string())?;
                    let c = compare(&frame, reference, &scene, &camera, scene.step_delta / 4.0);
                    println!(
                        "| {name} | {clip_name} | {:.3} | {last:.3} | {r} | {} | {} | {} | {} |",
                        frame.stats.queries_per_pixel(),
                        c.reference_hits,
                        c.missed,
                        c.spurious,
                        c.depth_far,
                    );
                }
            }
        }
    }
    Ok(())
}

/// [`reference_frame`] with the box clip on or off.
fn reference_with(
    truth: &Scene,
    camera: &Camera,
    clip: bool,
) -> nif_render::Result<nif_render::Frame> {
    if clip {
        return reference_frame(truth, camera);
    }
    nif_render::stability::reference_frame_with(truth, camera, |s| s.box_clip = BoxClip::Off)
}
