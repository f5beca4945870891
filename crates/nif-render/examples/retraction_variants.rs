//! Issue 12, item 2: the cascade's derived retraction fed with the true gradient at coarse hits,
//! against the backward difference along the ray it uses, and the coarse rays' step histories.
//! The retraction pulls a coarse hit back by `L·d·p / (2|slope|)`; here `slope` at every coarse hit is replaced before the hand-down by
//! - `grad`: ‖∇f‖, the gradient's length (a smaller pull-back at grazing hits);
//! - `along`: |∇f·dir|, the exact slope along the ray instead of the backward difference;
//! - `plane`: `L·|∇f·dir| / ‖∇f − (∇f·dir) dir‖`, so the pull-back is the tangent plane's,
//!   `d·p·‖∇f_⊥‖ / (2|∇f·dir|)`;
//!
//! with ∇f from six central differences at step δ (six value queries per coarse hit, counted).
//! Misses hand down as before. Two more variants replace the retraction itself:
//! - `history`: the coarse ray's step history. Every sample bounds a ball that holds no hit: an
//!   outside sample's `κ·s` (no domain within it, as the sphere tracing trusts), an inside one's
//!   `|f − iso| / L` (no crossing within it). A finer ray through the coarse pixel runs at most
//!   `ρ(τ) = τ·p/2` from the coarse ray at depth τ, so a ball of radius R at depth t covers it
//!   over `t ± √(R² − ρ(t + R)²)`; the ray hands down the furthest depth up to which those
//!   intervals cover the finer ray without a gap from the coarse ray's start (every ray of a
//!   coarse pass, hits and misses; re-marched alone with recorded single-point queries, which
//!   are the coarse pass's own and are not counted again);
//! - `renderer`: the same rule as the renderer runs it (`Retraction::History`): each ray tracks
//!   what it covers while it marches, in query order, and stops at the first gap or crossing;
//!   with local bounds its inside balls are the adaptive step's, and it hands down no further
//!   than δ before its last sample.
//! - `unrescued`: `renderer` without the wall rescue (`RenderSettings::wall_rescue`), which
//!   `renderer` has, as the renderer's default does.
//!
//! Each variant's frame is compared with the one-pass `adaptive` frame of the same scene and
//! camera (the cascade's reference: same steps, no hand-down):
//! queries per pixel over every pass, and the hits that the reference has and the frame lost, as
//! a share of the reference's hits and of the pixels whose reference ray entered the domain.
//!
//! `cargo run --release -p nif-render --example retraction_variants -- [--variants a,b]
//! [tangle | FILE.nif]…` (`--variants`: only those, e.g. `contract,renderer`).

use std::cell::RefCell;

use glam::Vec3;
use nif_core::{Camera, NifFile, QueryScratch, Scene};
use nif_render::cascade::{CascadePass, LodCascade};
use nif_render::cpu::{PassSpec, march_pass};
use nif_render::march::{LocalBound, MarchParams, RayState, RayStatus};
use nif_render::ray_loop::{Lane, PointFields, RayLoop};
use nif_render::settings::Retraction;
use nif_render::{CpuRenderer, MarchMode, RenderSettings, Renderer};

/// The slope each variant hands the retraction at a coarse hit.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Variant {
    /// The backward difference along the ray (the derived retraction, the contract before step
    /// histories).
    Contract,
    /// ‖∇f‖.
    Grad,
    /// |∇f·dir|.
    Along,
    /// The tangent plane's pull-back.
    Plane,
    /// The coarse ray's step history: the depth its samples' balls cover.
    History,
    /// The renderer's own [`Retraction::History`], tracked while the rays march.
    Renderer,
    /// The same without the wall rescue (`RenderSettings::wall_rescue` off).
    Unrescued,
}

const VARIANTS: [Variant; 7] = [
    Variant::Contract,
    Variant::Grad,
    Variant::Along,
    Variant::Plane,
    Variant::History,
    Variant::Renderer,
    Variant::Unrescued,
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scenes: Vec<(String, Scene)> = Vec::new();
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    // `--variants a,b`: only those (by their lower-case names).
    let mut variants = VARIANTS.to_vec();
    if let Some(i) = args.iter().position(|a| a == "--variants") {
        let names = args.get(i + 1).ok_or("--variants needs a list")?.clone();
        let name = |v: &Variant| format!("{v:?}").to_lowercase();
        if let Some(bad) = names
            .split(',')
            .find(|n| !VARIANTS.iter().any(|v| name(v) == *n))
        {
            let known: Vec<String> = VARIANTS.iter().map(name).collect();
            return Err(format!("unknown variant {bad:?}: one of {}", known.join(", ")).into());
        }
        variants.retain(|v| names.split(',').any(|n| n == name(v)));
        args.drain(i..i + 2);
    }
    for arg in args {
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
        "{:<16} {:>4} {:>9} {:>9} {:>9} {:>9} {:>12} {:>12}",
        "scene", "az", "variant", "q/px", "vs adapt", "lost", "of ref hits", "of entering"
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
            // Pixels whose reference ray entered the domain (took a value query): the
            // denominator of issue 12's hit-mask goal.
            let entering = reference.value_queries.iter().filter(|&&q| q > 0).count();
            for &variant in &variants {
                let (q, hit) = render(scene, &camera, variant)?;
                let lost = reference
                    .hit
                    .iter()
                    .zip(&hit)
                    .filter(|&(&r, &f)| r && !f)
                    .count();
                println!(
                    "{:<16} {:>4} {:>9} {:>9.3} {:>8.1}% {:>9} {:>11.3}% {:>11.3}%",
                    name,
                    az,
                    format!("{variant:?}").to_lowercase(),
                    q,
                    100.0 * (q / ref_q - 1.0),
                    lost,
                    100.0 * lost as f64 / ref_hits.max(1) as f64,
                    100.0 * lost as f64 / entering.max(1) as f64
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
    // Every variant but the renderer's own history feeds the derived retraction (the contract
    // before step histories).
    let mut settings = RenderSettings::mode(MarchMode::Combined);
    settings.retraction = if matches!(variant, Variant::Renderer | Variant::Unrescued) {
        Retraction::History
    } else {
        Retraction::Derived
    };
    settings.wall_rescue = variant == Variant::Renderer;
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
        if !pass.last && variant == Variant::History {
            for (i, r) in results.iter_mut().enumerate() {
                let (x, y) = (i as u32 % pass.width, i as u32 / pass.width);
                let dir = camera.ray_dir(
                    &basis,
                    (x as f32 + 0.5) * pass.scale,
                    (y as f32 + 0.5) * pass.scale,
                );
                let handed = start.map_or(f32::NEG_INFINITY, |s| s[i]);
                let covered = covered_depth(scene, &params, camera.eye, dir, handed, pass);
                let Some((ray, target)) = covered else {
                    continue;
                };
                assert_eq!(ray, r.ray, "the re-marched ray is the pass's");
                r.ray.slope = slope_for(&r.ray, target, pass.pixel_angle, &params);
            }
        } else if !pass.last
            && !matches!(
                variant,
                Variant::Contract | Variant::Renderer | Variant::Unrescued
            )
        {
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
                    Variant::Contract | Variant::Renderer | Variant::Unrescued => {
                        results[i].ray.slope
                    }
                    Variant::Grad => g.length(),
                    Variant::Along => along.abs(),
                    Variant::Plane if across > 0.0 => params.lipschitz * along.abs() / across,
                    // No slope across the ray: the neighbours' surface is where this one is.
                    Variant::Plane => f32::INFINITY,
                    Variant::History => unreachable!("handled above"),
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

/// The coarse ray of `dir` in `pass` re-marched alone from its start (`handed` or its sphere
/// entry) with every query recorded, and the depth up to which its samples' balls cover a finer
/// ray through its pixel (the module docs); `None` for a ray that misses the sphere.
fn covered_depth(
    scene: &Scene,
    params: &MarchParams,
    eye: Vec3,
    dir: Vec3,
    handed: f32,
    pass: &CascadePass,
) -> Option<(RayState, f32)> {
    let pass_params = params.for_pass(pass.last, pass.pixel_angle, pass.level == 0);
    let mut lane = [Lane::new(&pass_params, 0, eye, dir, handed)];
    if lane[0].ray.status != RayStatus::Marching {
        return None;
    }
    let t0 = lane[0].ray.t;
    // (depth, SDF, value if one was taken at that point), in query order.
    let samples: RefCell<Vec<(f32, f32, Option<f32>)>> = RefCell::new(Vec::new());
    let depth = |p: Vec3| (p - eye).dot(dir);
    let mut fields = PointFields {
        sdf: |p: Vec3| {
            let s = scene.sdf_at(p);
            samples.borrow_mut().push((depth(p), s, None));
            s
        },
        value: |p: Vec3| {
            let v = scene.value_at(p);
            let mut samples = samples.borrow_mut();
            let last = samples.last_mut().expect("a value follows its SDF sample");
            last.2 = Some(v);
            v
        },
    }
    .with_bounds(|p| LocalBound::of(scene, p));
    RayLoop::new().march(&mut fields, &pass_params, &mut lane, false);
    let half_angle = pass.pixel_angle / 2.0;
    let mut spans: Vec<(f32, f32)> = samples
        .into_inner()
        .into_iter()
        .filter_map(|(t, s, v)| {
            let radius = match v {
                _ if s > 0.0 => params.kappa * s,
                Some(v) if params.lipschitz > 0.0 => (v - params.iso).abs() / params.lipschitz,
                _ => 0.0,
            };
            let rho = (t + radius) * half_angle;
            let c = (radius * radius - rho * rho).max(0.0).sqrt();
            (c > 0.0).then_some((t - c, t + c))
        })
        .collect();
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut covered = t0;
    for (a, b) in spans {
        if a > covered {
            break;
        }
        covered = covered.max(b);
    }
    Some((lane[0].ray, covered))
}

/// The slope that makes the contract's retraction of `ray` (`d − δ − L·d·p / (2|slope|)`, d its
/// reached depth) hand down `target`, or as close below it as the retraction goes (`d − δ`).
fn slope_for(ray: &RayState, target: f32, pixel_angle: f32, params: &MarchParams) -> f32 {
    let d = ray.reached();
    let back = d - params.delta - target;
    if !d.is_finite() || !target.is_finite() {
        0.0
    } else if back <= 0.0 {
        f32::INFINITY
    } else {
        params.lipschitz * d * pixel_angle / (2.0 * back)
    }
}
