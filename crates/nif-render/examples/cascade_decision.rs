//! How well the cascade's fall-back decision predicts (step 8, item 3): for each scene and
//! camera, the finer passes' measured cost over one pass's (the cascade run to the end, no
//! fall-back) against `LodCascade::predicted_ratio` from the coarsest pass, and whether the
//! decision was right (a ratio above 1 should fall back).
//!
//! `cargo run --release -p nif-render --example cascade_decision -- [--retraction R] [FILE.nif
//! ...]`: the tangle, a narrow Gaussian bump, and each file given; four cameras each at 128² and
//! 192×160, plus the tangle at 48×40 and 64². `R` is the cascade's retraction (`history`, the
//! default; `derived`; `literal`).

use nif_core::{Camera, NifFile, Scene};
use nif_render::cascade::{FALL_BACK_RATIO, LodCascade};
use nif_render::cpu::{PassSpec, march_pass};
use nif_render::march::MarchParams;
use nif_render::settings::Retraction;
use nif_render::{MarchMode, RenderSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scenes = vec![
        ("tangle".to_string(), Scene::tangle()),
        ("gaussian".to_string(), Scene::gaussian_bump()?),
    ];
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut retraction = RenderSettings::default().retraction;
    if let Some(i) = args.iter().position(|a| a == "--retraction") {
        let name = args.get(i + 1).ok_or("--retraction needs a value")?;
        retraction = match name.as_str() {
            "derived" => Retraction::Derived,
            "literal" => Retraction::Literal,
            "history" => Retraction::History,
            other => return Err(format!("unknown retraction {other:?}").into()),
        };
        args.drain(i..i + 2);
    }
    for path in args {
        scenes.push((
            path.clone(),
            NifFile::read(std::path::Path::new(&path))?.scene,
        ));
    }
    let views = [
        (30.0, 20.0, 3.0),
        (-110.0, -35.0, 2.6),
        (200.0, 65.0, 3.5),
        (75.0, -10.0, 2.8),
    ];
    let mut frames: Vec<(String, Scene, Camera)> = Vec::new();
    for (name, scene) in &scenes {
        for &(a, e, d) in &views {
            for (w, h) in [(128, 128), (192, 160)] {
                frames.push((name.clone(), scene.clone(), Camera::orbit(a, e, d, w, h)));
            }
        }
    }
    for (w, h) in [(48, 40), (64, 64)] {
        frames.push((
            "tangle".into(),
            Scene::tangle(),
            Camera::orbit(30.0, 20.0, 3.0, w, h),
        ));
    }
    println!("| scene | size | camera | mode | measured | predicted | decision |");
    println!("|---|---|---|---|---|---|---|");
    let (mut right, mut wrong, mut lost) = (0, 0, 0.0f64);
    for (name, scene, cam) in &frames {
        for mode in [MarchMode::Lod, MarchMode::Combined] {
            let mut settings = RenderSettings::mode(mode);
            settings.retraction = retraction;
            let params = MarchParams::new(scene, &settings)?;
            let lod = LodCascade::new(cam, &settings);
            let (mut start, mut rest, mut first, mut coarse) = (None, 0.0, 0.0, Vec::new());
            for pass in lod.passes() {
                let spec = PassSpec::of(pass, start.as_deref());
                let rays = march_pass(scene, cam, &params, &spec);
                let q: f64 = rays
                    .iter()
                    .map(|r| f64::from(r.ray.steps) + f64::from(r.ray.value_queries))
                    .sum();
                if pass.level == 0 {
                    first = q / rays.len() as f64;
                    coarse = rays.iter().map(|r| r.ray).collect();
                } else {
                    rest += q;
                }
                let mut next = Vec::new();
                lod.hand_down(pass, rays.iter().map(|r| &r.ray), &params, &mut next);
                start = Some(next);
            }
            let measured = rest / (first * lod.last().pixels() as f64).max(f64::MIN_POSITIVE);
            let predicted = lod.predicted_ratio(&coarse, &params).unwrap_or(0.0);
            let falls = predicted >= FALL_BACK_RATIO;
            let ok = falls == (measured >= 1.0);
            if ok {
                right += 1;
            } else {
                wrong += 1;
                lost += (measured - 1.0).abs();
            }
            println!(
                "| {name} | {}×{} | {:?} | {} | {measured:.3} | {predicted:.3} | {}{} |",
                cam.width,
                cam.height,
                cam.eye,
                mode.name(),
                if falls { "fall back" } else { "go on" },
                if ok { "" } else { " (wrong)" }
            );
        }
    }
    println!(
        "\n{right} right, {wrong} wrong (threshold {FALL_BACK_RATIO}); the wrong calls cost {:.1} % of a frame on average",
        100.0 * lost / f64::from(wrong.max(1))
    );
    Ok(())
}
