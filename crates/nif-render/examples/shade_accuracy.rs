//! Measures the shading normal's error at a frame's hits: six central differences at δ (what
//! `march::gradient_points` takes), and a four-query tetrahedron stencil at several steps, against two
//! references: the field's own gradient (central differences at δ/64, f64 sums of f32 values),
//! and, for files compressed from the tangle-cube (`FILE.nif=tangle`), the gradient of the
//! analytic tangle the network was trained on: the normal of the surface the data holds.
//!
//! `cargo run --release -p nif-render --example shade_accuracy -- [FILE.nif[=tangle] ...]`

use glam::{DVec3, Vec3};
use nif_core::{Camera, NifFile, QueryScratch, Scene};
use nif_render::cpu::CpuRenderer;
use nif_render::{RenderSettings, Renderer};

/// Four alternate corners of the cube `{±1}³`: `Σ f(p + h·k)·k = 4h·∇f(p) + 4h²·(f_yz, f_xz, f_xy)
/// + O(h³)`, a first-order stencil at four queries (central differences: second order at six).
const TETRAHEDRON: [[f32; 3]; 4] = [
    [1.0, -1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [-1.0, 1.0, -1.0],
    [1.0, 1.0, 1.0],
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scenes = vec![("tangle (analytic)".to_string(), Scene::tangle(), false)];
    for a in std::env::args().skip(1) {
        let (f, truth) = match a.strip_suffix("=tangle") {
            Some(f) => (f.to_string(), true),
            None => (a.clone(), false),
        };
        scenes.push((f.clone(), NifFile::read(f.as_ref())?.scene, truth));
    }
    println!(
        "| scene | reference | stencil | queries | mean error ° | p99 error ° | mean |Δ shade| (of 255) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let tangle = Scene::tangle();
    for (name, scene, truth) in &scenes {
        let mut points = Vec::new();
        let mut dirs = Vec::new();
        for (az, el) in [(30.0, 20.0), (120.0, -10.0), (210.0, 40.0), (300.0, 5.0)] {
            let camera = Camera::orbit(az, el, 3.0, 256, 256);
            let frame = CpuRenderer::new().render(scene, &camera, &RenderSettings::default())?;
            let basis = camera.basis();
            for i in 0..frame.hit.len() {
                if frame.hit[i] {
                    let (x, y) = (i as u32 % camera.width, i as u32 / camera.width);
                    let dir = camera.ray_dir(&basis, x as f32 + 0.5, y as f32 + 0.5);
                    points.push(scene.norm.to_normalised(camera.eye + frame.depth[i] * dir));
                    dirs.push(dir);
                }
            }
        }
        if points.is_empty() {
            println!("| {name} | — | no hits from the four cameras: nothing to measure | | | | |");
            continue;
        }
        let delta = scene.step_delta;
        let mut scratch = QueryScratch::new(scene);
        let mut eval = |pts: &[Vec3]| values(scene, &mut scratch, pts);
        let tetra = |eval: &mut dyn FnMut(&[Vec3]) -> Vec<f32>, h: f32| -> Vec<DVec3> {
            let pts: Vec<Vec3> = points
                .iter()
                .flat_map(|p| TETRAHEDRON.map(|k| *p + Vec3::from(k) * h))
                .collect();
            eval(&pts)
                .chunks(4)
                .map(|s| {
                    (0..4).fold(DVec3::ZERO, |g, k| {
                        g + Vec3::from(TETRAHEDRON[k]).as_dvec3() * s[k] as f64
                    })
                })
                .collect()
        };
        let own = central(&points, delta / 64.0, &mut eval);
        // The analytic tangle's gradient at the same world points (both normalisations are a
        // shift and a positive scale, so directions agree).
        let data = truth.then(|| {
            let mut ts = QueryScratch::new(&tangle);
            let at: Vec<Vec3> = points
                .iter()
                .map(|p| tangle.norm.to_normalised(scene.norm.to_world(*p)))
                .collect();
            central(&at, tangle.step_delta / 64.0, &mut |pts| {
                values(&tangle, &mut ts, pts)
            })
        });
        let stencils: Vec<(String, u32, Vec<DVec3>)> = std::iter::once((
            "central, h = δ".to_string(),
            6,
            central(&points, delta, &mut eval),
        ))
        .chain(
            [("1", 1.0), ("1/2", 0.5), ("1/4", 0.25), ("1/8", 0.125)]
                .into_iter()
                .map(|(label, f)| {
                    (
                        format!("tetrahedron, h = δ·{label}"),
                        4,
                        tetra(&mut eval, delta * f),
                    )
                }),
        )
        .collect();
        let shade = |g: DVec3, d: Vec3| g.normalize_or_zero().dot(d.as_dvec3()).abs();
        let refs = std::iter::once(("own gradient (δ/64)", &own))
            .chain(data.as_ref().map(|d| ("analytic tangle", d)));
        for (rname, reference) in refs {
            for (label, queries, got) in &stencils {
                let mut err: Vec<f64> = Vec::new();
                let mut dshade = 0.0;
                for ((g, r), d) in got.iter().zip(reference).zip(&dirs) {
                    if r.length() == 0.0 || g.length() == 0.0 {
                        continue;
                    }
                    err.push(g.angle_between(*r).to_degrees());
                    dshade += (shade(*g, *d) - shade(*r, *d)).abs() * 0.85 * 255.0;
                }
                let n = err.len().max(1) as f64;
                let mean = err.iter().sum::<f64>() / n;
                err.sort_by(f64::total_cmp);
                let p99 = err
                    .get((err.len() as f64 * 0.99) as usize)
                    .copied()
                    .unwrap_or(0.0);
                println!(
                    "| {name} | {rname} | {label} | {queries} | {mean:.3} | {p99:.3} | {:.3} |",
                    dshade / n
                );
            }
        }
    }
    Ok(())
}

/// The scene's values at `points` (normalised), in one batch.
fn values(scene: &Scene, scratch: &mut QueryScratch, points: &[Vec3]) -> Vec<f32> {
    let p: Vec<[f32; 3]> = points.iter().map(|v| v.to_array()).collect();
    let mut out = vec![0.0; p.len()];
    scene.values(&p, &mut out, scratch);
    out
}

/// Six central differences at step `h` around each point (unscaled, f64 differences of the f32
/// values), the samples taken by `eval` in one batch.
fn central(points: &[Vec3], h: f32, eval: &mut dyn FnMut(&[Vec3]) -> Vec<f32>) -> Vec<DVec3> {
    let pts: Vec<Vec3> = points
        .iter()
        .flat_map(|p| {
            [Vec3::X, Vec3::Y, Vec3::Z]
                .into_iter()
                .flat_map(move |e| [*p + e * h, *p - e * h])
        })
        .collect();
    eval(&pts)
        .chunks(6)
        .map(|s| {
            DVec3::new(
                s[0] as f64 - s[1] as f64,
                s[2] as f64 - s[3] as f64,
                s[4] as f64 - s[5] as f64,
            )
        })
        .collect()
}
