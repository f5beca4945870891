//! Local Lipschitz bounds (step 8, item 1) in the CPU reference: with per-brick bounds the
//! adaptive modes take fewer queries and still see what the global bound sees; the fixed-step
//! modes do not change at all; the batched renderer and the single-lane march agree ray for ray.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{cameras, queries, render};
use nif_core::{Camera, Scene, Vec3};
use nif_render::cpu::CpuRenderer;
use nif_render::march::{MarchParams, march_ray, sphere_interval};
use nif_render::{MarchMode, RenderSettings, Renderer, Retraction};

/// The tangle and a narrow Gaussian bump (steep in one place, flat elsewhere: where one global
/// L wastes the most), each with closed-form bounds on 16³ bricks.
fn scenes() -> Vec<(&'static str, Scene, Scene)> {
    [
        ("tangle", Scene::tangle()),
        ("gaussian", Scene::gaussian_bump().unwrap()),
    ]
    .into_iter()
    .map(|(name, s)| (name, s.clone(), s.with_analytic_bricks(16).unwrap()))
    .collect()
}

#[test]
fn bricks_save_queries_in_the_adaptive_modes_and_see_the_same_surface() {
    for (name, global, local) in scenes() {
        for cam in cameras(128) {
            for mode in [MarchMode::Adaptive, MarchMode::Combined] {
                let g = render(&global, &cam, mode);
                let l = render(&local, &cam, mode);
                assert!(
                    g.stats.hits > 300,
                    "{name}: {} hits, too few to compare",
                    g.stats.hits
                );
                // Adaptive steps with and without bricks see the same surface; the cascade
                // changes a few pixels of its own (0.5 % at most in `cpu_contract.rs`), and
                // with bricks it may decide differently whether to fall back, so `combined`
                // is held to the one-pass picture by that tolerance.
                let (reference, least) = match mode {
                    MarchMode::Combined => (render(&global, &cam, MarchMode::Adaptive), 0.995),
                    _ => (g.clone(), 0.998),
                };
                let agree = l.hit_agreement(&reference);
                eprintln!(
                    "{name} {mode:?} from {:?}: {} → {} queries, masks agree on {agree}",
                    cam.eye,
                    queries(&g),
                    queries(&l)
                );
                assert!(
                    agree >= least,
                    "{name} {mode:?} from {:?}: hit masks agree on {agree}",
                    cam.eye
                );
                assert!(
                    queries(&l) < queries(&g),
                    "{name} {mode:?} from {:?}: {} queries with bricks, {} without",
                    cam.eye,
                    queries(&l),
                    queries(&g)
                );
            }
        }
    }
}

#[test]
fn fixed_step_modes_ignore_the_bricks() {
    for (name, global, local) in scenes() {
        let cam = Camera::orbit(30.0, 20.0, 3.0, 64, 64);
        for mode in [MarchMode::Baseline, MarchMode::Lod] {
            let (g, l) = (render(&global, &cam, mode), render(&local, &cam, mode));
            assert_eq!(g.depth, l.depth, "{name} {mode:?}");
            assert_eq!(g.stats.passes, l.stats.passes, "{name} {mode:?}");
        }
    }
}

#[test]
fn the_batched_renderer_and_the_single_lane_march_agree_with_bricks() {
    for (name, _, local) in scenes() {
        let cam = Camera::orbit(-110.0, -35.0, 2.6, 48, 48);
        let settings = RenderSettings::mode(MarchMode::Adaptive);
        let f = CpuRenderer::new().render(&local, &cam, &settings).unwrap();
        let params = MarchParams::new(&local, &settings).unwrap();
        let basis = cam.basis();
        for y in (0..48).step_by(5) {
            for x in (0..48).step_by(5) {
                let i = (y * 48 + x) as usize;
                let dir = cam.ray_dir(&basis, x as f32 + 0.5, y as f32 + 0.5);
                let Some((t0, t1)) = sphere_interval(cam.eye, dir) else {
                    continue;
                };
                let ray = march_ray(&local, &params, cam.eye, dir, t0, t1);
                assert_eq!(ray.steps, f.steps[i], "{name} pixel {x},{y}");
                assert_eq!(
                    ray.value_queries + 6 * u32::from(f.hit[i]),
                    f.value_queries[i]
                );
            }
        }
    }
}

#[test]
fn a_network_scene_has_no_closed_form_bricks() {
    let scene = Scene::tangle();
    let mut net = scene.clone();
    net.value = nif_core::ValueField::Net(nif_core::ValueNet::zeros(nif_core::ValueNetSpec {
        fourier: 0,
        width: 8,
        blocks: 1,
        omega0: 30.0,
    }));
    assert!(net.with_analytic_bricks(4).is_err());
    let b = scene.with_analytic_bricks(8).unwrap();
    let bricks = b.bricks.as_ref().unwrap();
    // The centre bricks of the tangle are flatter than those at its corners, no brick is
    // steeper than the global bound over the whole domain (both closed-form, the bricks cut to
    // the domain's box), and a brick outside the domain's box bounds nothing.
    let own = |p: Vec3| bricks.bounds()[bricks.brick_of(p)];
    assert!(own(Vec3::ZERO) < own(Vec3::splat(0.5)));
    assert!(bricks.max_bound() <= b.lipschitz * (1.0 + 1e-6));
    assert_eq!(own(Vec3::splat(0.9)), 0.0);
}

/// Step 8, item 3: where the cascade cannot pay (the Gaussian bump with adaptive steps and the
/// derived retraction, +26 % queries before) it falls back after pass 0 and costs at most that
/// pass more than no cascade, with the same picture; where it pays (the tangle with fixed
/// steps, its cube sphere traced) it runs every pass. The step history pays on the bump: fewer queries than one pass,
/// the same hits on all but a few pixels in a thousand.
#[test]
fn the_cascade_is_never_much_worse_than_none() {
    let (_, gauss, _) = scenes().remove(1);
    let derived = |mode| RenderSettings {
        retraction: Retraction::Derived,
        ..RenderSettings::mode(mode)
    };
    for cam in cameras(128) {
        let adaptive = render(&gauss, &cam, MarchMode::Adaptive);
        let combined = CpuRenderer::new()
            .render(&gauss, &cam, &derived(MarchMode::Combined))
            .unwrap();
        assert!(combined.stats.fell_back, "from {:?}", cam.eye);
        assert_eq!(combined.stats.passes.len(), 2);
        // Pass 0 is 1/64 of the frame's rays.
        let bound = queries(&adaptive) as f64 * (1.0 + 1.0 / 64.0);
        assert!(
            (queries(&combined) as f64) <= bound,
            "from {:?}: combined {} vs adaptive {}",
            cam.eye,
            queries(&combined),
            queries(&adaptive)
        );
        assert_eq!(combined.depth, adaptive.depth);
        assert_eq!(combined.color, adaptive.color);
        // The tangle's cube sphere traced: clipped to it, its fixed-step cascade has little
        // left to save and may fall back (`cpu_contract`).
        let lod = CpuRenderer::new()
            .render(&Scene::tangle(), &cam, &derived(MarchMode::Lod).unclipped())
            .unwrap();
        assert!(!lod.stats.fell_back && lod.stats.passes.len() == 4);
        let history = CpuRenderer::new()
            .render(
                &gauss,
                &cam,
                &RenderSettings {
                    retraction: Retraction::History,
                    ..RenderSettings::mode(MarchMode::Combined)
                },
            )
            .unwrap();
        assert!(
            queries(&history) < queries(&adaptive),
            "from {:?}: history {} vs adaptive {}",
            cam.eye,
            queries(&history),
            queries(&adaptive)
        );
        assert!(
            history.hit_agreement(&adaptive) >= 0.999,
            "from {:?}: {}",
            cam.eye,
            history.hit_agreement(&adaptive)
        );
    }
}
