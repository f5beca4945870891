//! Issue 12, item 2: the cascade's retraction fed with the true gradient at coarse hits, against
//! the backward difference along the ray it uses. The retraction pulls a coarse hit back by
//! `L·d·p / (2|slope|)`; here `slope` at every coarse hit is replaced before the hand-down by
//! - `grad`: ‖∇f‖, the gradient's length (a smaller pull-back at grazing hits);
//! - `along`: |∇f·dir|, the exact slope along the ray instead of the backward difference;
//! - `plane`: `L·|∇f·dir| / ‖∇f − (∇f·dir) dir‖`, so the pull-back is the tangent plane's,
//!   `d·p·‖∇f_⊥‖ / (2|∇f·dir|)`;
//!
//! with ∇f from six central differences at step δ (six value queries per coarse hit, counted).
//! Misses hand down as before. Each variant's frame is compared with the one-pass `adaptive`
//! frame of the same scene and camera (the cascade's reference: same steps, no hand-down):
//! queries per pixel over every pass, and the hits that the reference has and the frame lost.
//!
//! `cargo run --release -p nif-render --example retraction_variants -- [tangle | FILE.nif]…`

use glam::Vec3;
use nif_core::{Camera, NifFile, QueryScratch, Scene};
use nif_render::cascade::LodCascade;
use nif_render::cpu::{PassSpec, march_pass};
use nif_render::march::{MarchParams, RayStatus};
use nif_render::{CpuRenderer, MarchMode, RenderSettings, Renderer};

/// The slope each variant hands the retraction at a coarse hit.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Variant {
    /// The backward difference along the ray (the contract).
    Contract,
    /// ‖∇f‖.
    Grad,
    /// |∇f·dir|.
    Along,
    /// The tangent plane's pull-back.
    Plane,
}

const VARIANTS: [Variant; 4] = [
    Variant::Contract,
    Variant::Grad,
    Variant::Along,
    Variant::Plane,
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scenes: Vec<(String, Scene)> = Vec::new();
    for arg in std::env::args().skip(1) {
        if arg == "tangle" {
            scenes.push((arg, Scene::tangle()));
        } else {
            let name = std::path::Path::new(&arg)
                .file_stem()
                .map_or_else(|| arg.clone(), |s| s.to_string_lossy().into_owned());
            scenes.push((name, NifFile::read(arg.as_ref())?.scene));
        }
    }
    if scenes.is_empty() {
        return Err("usage: retraction_variants [tangle | FILE.nif]...".into());
    }
    let (w, h) = (256, 256);
    let cameras = [(30.0, 20.0), (120.0, -25.0), (210.0, 20.0), (300.0, -25.0)];
    println!(
        "{:<16} {:>4} {:>9} {:>9} {:>9} {:>9} {:>12}",
        "scene", "az", "variant", "q/px", "vs adapt", "lost", "of ref hits"
    );
    for (name, scene) in &scenes {
        for &(az, el) in &cameras {
            let camera = Camera::orbit(az, el, 3.0, w, h);
            let reference = CpuRenderer::new().render(
                scene,
                &camera,
                &RenderSettings::mode(MarchMode::Adaptive),
            )?;
            let ref_q = reference.stats.queries_per_pixel();
            let ref_hits = reference.hit.iter().filter(|&&x| x).count();
            for variant in VARIANTS {
                let (q, hit) = render(scene, &camera, variant)?;
                let lost = reference
                    .hit
                    .iter()
                    .zip(&hit)
                    .filter(|&(&r, &f)| r && !f)
                    .count();
                println!(
                    "{:<16} {:>4} {:>9} {:>9.3} {:>8.1}% {:>9} {:>11.3}%",
                    name,
                    az,
                    format!("{variant:?}").to_lowercase(),
                    q,
                    100.0 * (q / ref_q - 1.0),
                    lost,
                    100.0 * lost as f64 / ref_hits.max(1) as f64
                );
            }
        }
    }
    Ok(())
}

/// The `combined` frame with `variant`'s slopes at coarse hits: its queries per pixel (every
/// pass, the gradients' and the shading's included) and its hit mask.
fn render(
    scene: &Scene,
    camera: &Camera,
    variant: Variant,
) -> Result<(f64, Vec<bool>), Box<dyn std::error::Error>> {
    let settings = RenderSettings::mode(MarchMode::Combined);
    let params = MarchParams::new(scene, &settings)?;
    let cascade = LodCascade::new(camera, &settings);
    let basis = camera.basis();
    let mut scratch = QueryScratch::new(scene);
    let mut queries = 0u64;
    let (last, _fell_back) = cascade.run(&params, |pass, start| {
        let mut results = march_pass(scene, camera, &params, &PassSpec::of(pass, start));
        for r in &results {
            queries += u64::from(r.ray.steps) + u64::from(r.value_queries());
        }
        if !pass.last && variant != Variant::Contract {
            let (mut points, mut hits) = (Vec::new(), Vec::new());
            for (i, r) in results.iter().enumerate() {
                if r.ray.status == RayStatus::Hit {
                    let (x, y) = (i as u32 % pass.width, i as u32 / pass.width);
                    let dir = camera.ray_dir(
                        &basis,
                        (x as f32 + 0.5) * pass.scale,
                        (y as f32 + 0.5) * pass.scale,
                    );
                    let p = camera.eye + r.ray.t_hit * dir;
                    let d = params.delta;
                    for e in [Vec3::X, Vec3::Y, Vec3::Z] {
                        points.push((p + e * d).to_array());
                        points.push((p - e * d).to_array());
                    }
                    hits.push((i, dir));
                }
            }
            let mut values = vec![0.0; points.len()];
            scene.values(&points, &mut values, &mut scratch);
            queries += points.len() as u64;
            for (k, &(i, dir)) in hits.iter().enumerate() {
                let v = &values[6 * k..6 * k + 6];
                let g = Vec3::new(v[0] - v[1], v[2] - v[3], v[4] - v[5]) / (2.0 * params.delta);
                let along = g.dot(dir);
                let across = (g - along * dir).length();
                results[i].ray.slope = match variant {
                    Variant::Contract => results[i].ray.slope,
                    Variant::Grad => g.length(),
                    Variant::Along => along.abs(),
                    Variant::Plane if across > 0.0 => params.lipschitz * along.abs() / across,
                    // No slope across the ray: the neighbours' surface is where this one is.
                    Variant::Plane => f32::INFINITY,
                };
            }
        }
        results
    });
    let pixels = f64::from(camera.width) * f64::from(camera.height);
    let hit = last
        .iter()
        .map(|r| r.ray.status == RayStatus::Hit)
        .collect();
    Ok((queries as f64 / pixels, hit))
}
