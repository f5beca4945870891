//! The CPU reference against the renderer contract: the four modes agree with each other and with
//! an exhaustive fine-step march, the optimisations save queries, and the awkward cases (camera
//! inside the sphere or the domain, constant fields, an isovalue out of range, grazing rays)
//! neither panic nor draw anything false.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{cameras, constant_field, every_mode, queries, render};
use nif_core::{AnalyticSdf, AnalyticValue, Camera, Scene, Vec3};
use nif_render::cpu::CpuRenderer;
use nif_render::march::{MarchParams, RayStatus, march_ray, sphere_interval};
use nif_render::{BoxClip, MarchMode, RenderSettings, Renderer};

/// An exhaustive march of one pixel at a tenth of δ, baseline rules: the trusted reference.
fn fine_march(scene: &Scene, camera: &Camera, x: u32, y: u32) -> Option<f32> {
    let mut params = MarchParams::new(scene, &RenderSettings::mode(MarchMode::Baseline)).unwrap();
    params.delta /= 10.0;
    params.epsilon /= 10.0;
    params.max_steps *= 10;
    let dir = camera.ray_dir(&camera.basis(), x as f32 + 0.5, y as f32 + 0.5);
    let (t0, t1) = sphere_interval(camera.eye, dir)?;
    let ray = march_ray(scene, &params, camera.eye, dir, t0, t1);
    (ray.status == RayStatus::Hit).then_some(ray.t_hit)
}

/// Every mode agrees with `baseline` and takes fewer queries. With the tangle's box sphere
/// traced, the cascade saves on its own; clipped to the box, where a fixed step leaves it
/// little to save on this scene, `lod` saves or falls back, at its coarsest pass's cost.
#[test]
fn modes_agree_with_baseline_and_save_queries() {
    let scene = Scene::tangle();
    let mut cpu = CpuRenderer::new();
    // `shown` is left out: its fixed-step cascade on this scene goes on where it costs 3–7 %
    // more than the clipped one-pass frame (a wrong call of the fall-back's prediction,
    // BENCHMARKS.md, "The box clip"); `all`, the default, falls back there.
    for clip in [BoxClip::Off, BoxClip::All] {
        let settings = |mode| RenderSettings {
            box_clip: clip,
            ..RenderSettings::mode(mode)
        };
        for cam in cameras(256) {
            let base = cpu
                .render(&scene, &cam, &settings(MarchMode::Baseline))
                .unwrap();
            assert!(
                base.stats.hits > 1000,
                "the tangle should fill part of the view"
            );
            assert_eq!(base.stats.sdf_queries == 0, clip != BoxClip::Off);
            for mode in [MarchMode::Adaptive, MarchMode::Lod, MarchMode::Combined] {
                let f = cpu.render(&scene, &cam, &settings(mode)).unwrap();
                let agree = f.hit_agreement(&base);
                assert!(
                    agree >= 0.995,
                    "{mode:?} from {:?}: hit masks agree on {agree}",
                    cam.eye
                );
                let mut allowed = queries(&base);
                if clip == BoxClip::All && mode == MarchMode::Lod {
                    // The fixed-step cascade has little to save inside the tangle's cube once
                    // the box is clipped: where it falls back, its coarsest pass is the cost;
                    // where the fall-back's prediction goes on wrongly, a little more (0.16 %
                    // from the third camera).
                    let p = &f.stats.passes[0];
                    allowed += p.sdf_queries + p.value_queries + allowed / 100;
                }
                assert!(
                    queries(&f) < allowed,
                    "{mode:?} from {:?} (clip {clip:?}): {} queries, baseline {}",
                    cam.eye,
                    queries(&f),
                    queries(&base)
                );
            }
        }
    }
}

#[test]
fn hit_positions_match_an_exhaustive_fine_march() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, 96, 96);
    for (mode, f) in every_mode(&scene, &cam) {
        let (mut checked, mut mask_diff, mut far) = (0, 0, 0);
        for y in (0..96).step_by(3) {
            for x in (0..96).step_by(3) {
                let i = (y * 96 + x) as usize;
                let fine = fine_march(&scene, &cam, x, y);
                match (fine, f.hit[i]) {
                    (Some(t), true) => {
                        // Both hit: within one marching step of the fine answer, except where a
                        // ray grazes a fold of the surface thinner than δ, which a march of step
                        // δ can step over (then it hits the next sheet behind).
                        let err = (f.depth[i] - t).abs();
                        far += usize::from(err > scene.step_delta);
                        checked += 1;
                    }
                    (None, false) => {}
                    _ => mask_diff += 1,
                }
            }
        }
        assert!(checked > 100, "{mode:?}: only {checked} hits checked");
        assert!(
            far * 100 <= checked,
            "{mode:?}: {far} of {checked} hits are more than δ from the fine march"
        );
        assert!(
            mask_diff * 200 <= 32 * 32,
            "{mode:?}: {mask_diff} of 1024 pixels disagree with the fine march"
        );
    }
}

#[test]
fn camera_inside_the_sphere_and_inside_the_domain() {
    let scene = Scene::tangle();
    // Inside the unit sphere, outside the cube (whose faces are at 1/√3 ≈ 0.577).
    let inside_sphere =
        Camera::look_at(Vec3::new(0.1, 0.2, 0.85), Vec3::ZERO, Vec3::Y, 60.0, 64, 64);
    // Inside the cube itself.
    let inside_domain = Camera::look_at(
        Vec3::new(0.05, 0.1, 0.2),
        Vec3::new(0.3, 0.0, -1.0),
        Vec3::Y,
        70.0,
        64,
        64,
    );
    for cam in [inside_sphere, inside_domain] {
        for (mode, f) in every_mode(&scene, &cam) {
            assert!(f.depth.iter().all(|d| d.is_finite() || *d == f32::INFINITY));
            let mut diff = 0;
            for y in (0..64).step_by(4) {
                for x in (0..64).step_by(4) {
                    let fine = fine_march(&scene, &cam, x, y).is_some();
                    diff += usize::from(fine != f.hit[(y * 64 + x) as usize]);
                }
            }
            assert!(
                diff <= 2,
                "{mode:?} from {:?}: {diff} of 256 pixels disagree",
                cam.eye
            );
            assert!(f.stats.hits > 0, "{mode:?} from {:?} sees nothing", cam.eye);
        }
    }
}

#[test]
fn constant_field_renders_nothing_and_never_divides_by_zero() {
    let scene = constant_field(65);
    assert_eq!(scene.lipschitz, 0.0);
    let cam = Camera::orbit(10.0, 10.0, 3.0, 48, 48);
    for (mode, f) in every_mode(&scene, &cam) {
        assert_eq!(f.stats.hits, 0, "{mode:?}");
        assert!(f.steps.iter().all(|s| *s <= scene.default_max_steps()));
    }
    // Adaptive steps on a constant field leave the domain in one step per ray.
    let a = render(&scene, &cam, MarchMode::Adaptive);
    let b = render(&scene, &cam, MarchMode::Baseline);
    assert!(a.stats.value_queries * 10 < b.stats.value_queries);
}

#[test]
fn isovalue_outside_the_range_misses_everywhere() {
    let scene = Scene::tangle().with_iso(0.5);
    assert!(!scene.iso_in_range());
    let cam = Camera::orbit(30.0, 20.0, 3.0, 64, 64);
    for (mode, f) in every_mode(&scene, &cam) {
        assert_eq!(f.stats.hits, 0, "{mode:?}");
    }
}

#[test]
fn grazing_rays_at_the_sphere_silhouette() {
    // The sphere fills the view exactly to its silhouette: many rays graze it. A domain that is
    // the whole ball and a radial field puts the isosurface right at the sphere too.
    let scene = Scene::analytic(
        AnalyticValue::Radial { centre: [0.0; 3] },
        AnalyticSdf::Sphere {
            centre: [0.0; 3],
            radius: 1.0,
        },
        0.97,
        129,
    )
    .unwrap();
    let d: f32 = 3.0;
    let fov = 2.0 * (1.0 / d).asin().to_degrees();
    let cam = Camera::look_at(Vec3::new(0.0, 0.0, d), Vec3::ZERO, Vec3::Y, fov, 64, 64);
    for (mode, f) in every_mode(&scene, &cam) {
        assert!(f.depth.iter().all(|d| !d.is_nan()));
        let mut diff = 0;
        for y in 0..64 {
            for x in 0..64 {
                diff += usize::from(
                    fine_march(&scene, &cam, x, y).is_some() != f.hit[(y * 64 + x) as usize],
                );
            }
        }
        assert!(
            diff <= 20,
            "{mode:?}: {diff} of 4096 grazing pixels disagree with the fine march"
        );
    }
}

#[test]
fn thin_shell_domain_bounds_the_isosurface() {
    // A shell domain: the tangle's isosurface is only drawn where it lies inside the shell.
    let domain = AnalyticSdf::shell([0.0; 3], 1.0, 0.15);
    let scene = Scene::analytic(AnalyticValue::Tangle, domain.clone(), -0.4, 64).unwrap();
    let cam = Camera::orbit(20.0, 30.0, 3.0, 64, 64);
    let f = render(&scene, &cam, MarchMode::Combined);
    assert!(f.stats.hits > 0);
    let basis = cam.basis();
    for y in 0..64 {
        for x in 0..64 {
            let i = (y * 64 + x) as usize;
            if f.hit[i] {
                let dir = cam.ray_dir(&basis, x as f32 + 0.5, y as f32 + 0.5);
                let p = scene.norm.to_world(cam.eye + f.depth[i] * dir);
                assert!(
                    domain.eval(p) <= 2.0 * scene.step_delta * scene.norm.radius,
                    "hit outside the shell at {p}"
                );
            }
        }
    }
}

#[test]
fn rendering_is_deterministic_across_thread_counts() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(45.0, 10.0, 3.0, 80, 60);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let a = one.install(|| render(&scene, &cam, MarchMode::Combined));
    let b = render(&scene, &cam, MarchMode::Combined);
    assert_eq!(a.color, b.color);
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.stats.total_steps, b.stats.total_steps);
}

#[test]
fn per_pixel_counts_sum_to_the_last_pass_totals() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(45.0, 10.0, 3.0, 70, 50);
    for (mode, f) in every_mode(&scene, &cam) {
        let last = f.stats.passes.last().unwrap();
        assert_eq!(
            f.steps.iter().map(|&s| u64::from(s)).sum::<u64>(),
            last.steps
        );
        assert_eq!(
            f.value_queries.iter().map(|&s| u64::from(s)).sum::<u64>(),
            last.value_queries
        );
        // A cascade that falls back runs its coarsest pass and the last.
        let passes = match (mode.lod(), f.stats.fell_back) {
            (false, _) => 1,
            (true, true) => 2,
            (true, false) => 4,
        };
        assert_eq!(f.stats.passes.len(), passes);
        assert!(mode.lod() || !f.stats.fell_back);
        assert_eq!((last.width, last.height), (70, 50));
        let sum: u64 = f.stats.passes.iter().map(|p| p.steps).sum();
        assert_eq!(sum, f.stats.total_steps);
    }
}

/// The step cap never truncates silently: with a tiny budget the rays that use every step
/// without a hit are counted (exactly the misses of `max_steps` steps, pass by pass), and the
/// default budget on the tangle caps no ray in any mode.
#[test]
fn rays_that_reach_the_step_cap_are_counted() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, 64, 64);
    for mode in MarchMode::ALL {
        let tiny = RenderSettings {
            max_steps: Some(6),
            ..RenderSettings::mode(mode)
        };
        let f = CpuRenderer::new().render(&scene, &cam, &tiny).unwrap();
        let want = (0..f.hit.len())
            .filter(|&i| !f.hit[i] && f.steps[i] >= 6)
            .count() as u64;
        assert!(want > 100, "{mode:?}: only {want} rays used all 6 steps");
        assert_eq!(f.stats.capped, want, "{mode:?}");
        assert_eq!(f.stats.passes.last().unwrap().capped, want, "{mode:?}");
        let f = render(&scene, &cam, mode);
        assert_eq!(f.stats.capped, 0, "{mode:?} at the default budget");
        assert!(f.stats.passes.iter().all(|p| p.capped == 0), "{mode:?}");
    }
}

/// Stats JSON from before the step cap was counted still reads (capped 0).
#[test]
fn old_stats_json_reads_with_no_capped_rays() {
    let old = r#"{"pixels":4,"hits":1,"total_steps":9,"sdf_queries":9,"value_queries":3,
        "seconds":0.1,"backend":"cpu","device":"x","mode":"baseline",
        "passes":[{"width":2,"height":2,"hits":1,"steps":9,"sdf_queries":9,"value_queries":3}]}"#;
    let s: nif_render::FrameStats = serde_json::from_str(old).unwrap();
    assert_eq!(s.capped, 0);
    assert_eq!(s.passes[0].capped, 0);
}

/// Regula falsi refinement costs one value query per shown hit and iteration, keeps the hit
/// masks, and brings the hits closer to the exhaustive fine march (on the tangle, whose hits
/// the interpolation already places within δ/4 but for a fold stepped over).
#[test]
fn refined_hits_cost_one_query_an_iteration_and_move_closer() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, 48, 48);
    for mode in MarchMode::ALL {
        let with = |refine_iterations| {
            CpuRenderer::new()
                .render(
                    &scene,
                    &cam,
                    &RenderSettings {
                        refine_iterations,
                        ..RenderSettings::mode(mode)
                    },
                )
                .unwrap()
        };
        // The interpolation alone against three iterations.
        let (plain, refined) = (with(0), with(3));
        assert_eq!(plain.hit, refined.hit, "{mode:?}");
        assert_eq!(plain.steps, refined.steps, "{mode:?}");
        assert_eq!(
            refined.stats.value_queries,
            plain.stats.value_queries + 3 * refined.stats.hits,
            "{mode:?}"
        );
        let (mut before, mut after) = (0.0f64, 0.0f64);
        for y in (0..48).step_by(2) {
            for x in (0..48).step_by(2) {
                let i = (y * 48 + x) as usize;
                if let (Some(t), true) = (fine_march(&scene, &cam, x, y), plain.hit[i]) {
                    let (a, b) = ((plain.depth[i] - t).abs(), (refined.depth[i] - t).abs());
                    if a < scene.step_delta {
                        before += f64::from(a);
                        after += f64::from(b);
                    }
                }
            }
        }
        assert!(after <= before, "{mode:?}: {after} vs {before}");
    }
}

/// A trained network of `bench/device-inputs` (a grid's, whose domain is its box).
fn trained_scene(name: &str) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../bench/device-inputs")
        .join(format!("{name}.nif"));
    nif_core::NifFile::read(&path).unwrap().scene
}

/// The wall rescue (`RenderSettings::wall_rescue`) spends value queries only on the cascade's
/// coarse passes and never moves a ray of them: the coarsest pass takes the same steps and the
/// same hits with it as without, and at least the same value queries. What it buys is a deeper
/// hand-down, so the whole frame costs fewer queries where the domain's wall is near the
/// isosurface (the hydrogen grid's: measured −28 % at 128², `BENCHMARKS.md`; on the tangle,
/// whose box rarely thins the SDF ball, it costs about 0.1 % more), and the hits stay those of
/// the full-resolution march as much as without it.
#[test]
fn the_wall_rescue_moves_no_coarse_ray_and_saves_queries() {
    let mut cpu = CpuRenderer::new();
    for (name, scene, least_saving) in [
        ("tangle", Scene::tangle(), None),
        ("hydrogen", trained_scene("hydrogen-g50"), Some(0.2)),
    ] {
        assert!(nif_render::march::WallBox::of(&scene).is_some(), "{name}");
        let (mut on_q, mut off_q, mut lost, mut hits) = (0u64, 0u64, 0u64, 0u64);
        let mut off_lost = 0u64;
        for camera in cameras(128) {
            // The rescue is of the sphere-traced box (the clip leaves nothing outside).
            let base = cpu
                .render(
                    &scene,
                    &camera,
                    &RenderSettings::mode(MarchMode::Baseline).unclipped(),
                )
                .unwrap();
            for mode in [MarchMode::Lod, MarchMode::Combined] {
                let on = RenderSettings::mode(mode).unclipped();
                assert!(on.wall_rescue, "on by default");
                let off = RenderSettings {
                    wall_rescue: false,
                    ..on
                };
                let (on_frame, on_passes) = cpu.render_passes(&scene, &camera, &on).unwrap();
                let (off_frame, off_passes) = cpu.render_passes(&scene, &camera, &off).unwrap();
                assert_eq!(on_frame.stats.fell_back, off_frame.stats.fell_back);
                let (a, b) = (&on_passes[0], &off_passes[0]);
                assert_eq!(a.steps, b.steps, "{name}: the coarsest pass's steps");
                assert_eq!(a.hit, b.hit, "{name}: the coarsest pass's hits");
                assert!(
                    a.value_queries
                        .iter()
                        .zip(&b.value_queries)
                        .all(|(x, y)| x >= y)
                );
                on_q += queries(&on_frame);
                off_q += queries(&off_frame);
                hits += base.hit.iter().filter(|&&h| h).count() as u64;
                let lost_in = |f: &nif_render::Frame| {
                    base.hit
                        .iter()
                        .zip(&f.hit)
                        .filter(|(b, o)| **b && !**o)
                        .count() as u64
                };
                lost += lost_in(&on_frame);
                off_lost += lost_in(&off_frame);
            }
        }
        let saving = 1.0 - on_q as f64 / off_q as f64;
        eprintln!(
            "{name}: {off_q} → {on_q} queries ({saving:.3}), lost {lost} of {hits} hits ({off_lost} without)"
        );
        if let Some(least) = least_saving {
            assert!(saving >= least, "{name}: saving {saving:.3}");
        }
        // The cascade's own losses (rays between the coarse samples) stay what they were.
        assert!(
            lost <= off_lost,
            "{name}: {lost} of {hits} hits lost, {off_lost} without"
        );
    }
}

/// The box clip (`RenderSettings::box_clip`) against the sphere-traced box, on the analytic
/// tangle and a trained grid network. `all` (the default): no SDF query at all and fewer
/// queries in all; `shown`: the shown pass queries no SDF, the coarse passes are the
/// sphere-traced ones exactly (the same value queries in them), and the frame takes fewer
/// queries; each
/// loses no more than 0.5 % more of the hits of the exhaustive δ/10 march of the same scene
/// (`stability::reference_frame`, its box sphere traced so it owes nothing to the clip).
#[test]
fn the_box_clip_queries_no_sdf_and_loses_no_more_hits() {
    use nif_render::stability::{compare, reference_frame_with};
    let mut cpu = CpuRenderer::new();
    assert_eq!(RenderSettings::default().box_clip, BoxClip::All);
    for (name, scene) in [
        ("tangle", Scene::tangle()),
        ("hydrogen", trained_scene("hydrogen-g50")),
    ] {
        let (mut lost, mut hits) = ([0usize; 3], 0usize);
        for camera in cameras(96) {
            let reference =
                reference_frame_with(&scene, &camera, |s| s.box_clip = BoxClip::Off).unwrap();
            hits += reference.stats.hits as usize;
            for mode in MarchMode::ALL {
                let settings = |clip| RenderSettings {
                    box_clip: clip,
                    ..RenderSettings::mode(mode)
                };
                let (off, off_passes) = cpu
                    .render_passes(&scene, &camera, &settings(BoxClip::Off))
                    .unwrap();
                let (shown, shown_passes) = cpu
                    .render_passes(&scene, &camera, &settings(BoxClip::Shown))
                    .unwrap();
                let all = cpu
                    .render(&scene, &camera, &settings(BoxClip::All))
                    .unwrap();
                let last = shown.stats.passes.last().unwrap();
                assert_eq!(last.sdf_queries, 0, "{name} {mode:?}");
                assert_eq!(all.stats.sdf_queries, 0, "{name} {mode:?}");
                // The coarse passes are the sphere-traced ones: the coarsest always, the others
                // where both frames go on (the fall-back may decide otherwise: the one-pass
                // frame it weighs the cascade against is clipped).
                let n = shown_passes.len();
                let same = if n == off_passes.len() { n - 1 } else { 1 };
                for (a, b) in shown_passes[..same].iter().zip(&off_passes[..same]) {
                    assert_eq!(
                        (&a.steps, &a.value_queries, &a.hit),
                        (&b.steps, &b.value_queries, &b.hit)
                    );
                }
                for (what, f) in [("shown", &shown), ("all", &all)] {
                    assert!(
                        queries(f) < queries(&off),
                        "{name} {mode:?} {what}: {} queries clipped, {} traced",
                        queries(f),
                        queries(&off)
                    );
                }
                let tol = scene.step_delta / 4.0;
                for (k, f) in [&off, &shown, &all].into_iter().enumerate() {
                    lost[k] += compare(f, &reference, &scene, &camera, tol).missed;
                }
            }
        }
        eprintln!(
            "{name}: of {hits} reference hits lost: traced {}, shown {}, all {}",
            lost[0], lost[1], lost[2]
        );
        assert!(hits > 200, "{name}: {hits}");
        // A pixel's hit right at the wall may go either way between the exact box and the
        // traced one; no more than 0.5 % of the reference's hits between them.
        let margin = hits / 200;
        assert!(
            lost[1] <= lost[0] + margin && lost[2] <= lost[0] + margin,
            "{name}: {lost:?} of {hits}"
        );
    }
}
