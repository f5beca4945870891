//! The wgpu backend held to the CPU reference, number for number: one generic test body
//! (`parity::check_parity`, shared with `cuda_parity.rs`) instantiated per scene
//! (`parity_tests!`), every mode, a few cameras, 128², with the tolerances of `parity/mod.rs`.
//!
//! Without an adapter every test prints a loud SKIP; with `NIF_REQUIRE_GPU=1` it fails instead.
//! lavapipe (`mesa-vulkan-drivers`) is enough.

#[macro_use]
mod parity;

use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use nif_core::{AnalyticSdf, Camera, DomainSdf, Scene};
use nif_render::cpu::CpuRenderer;
use nif_render::gpu::codegen::{self, NetLayout};
use nif_render::gpu::{WgpuOptions, WgpuRenderer};
use nif_render::{Error, Frame, MarchMode, RenderSettings, Renderer};
use parity::{compare, net_scene, octahedron_net, value_net};

/// lavapipe spreads one device over every core: tests that share it take turns.
static DEVICE: Mutex<()> = Mutex::new(());

/// A GPU renderer, or `None` after a loud SKIP (a failure under `NIF_REQUIRE_GPU=1`).
fn gpu(options: WgpuOptions) -> Option<WgpuRenderer> {
    parity::wgpu(options, "wgpu parity test")
}

/// The device's turn and a GPU renderer of the default options, or `None` after a loud SKIP.
fn default_gpu() -> Option<(MutexGuard<'static, ()>, WgpuRenderer)> {
    parity::turn_and(&DEVICE, || gpu(WgpuOptions::default()))
}

parity_tests!(&DEVICE, || gpu(WgpuOptions::default()));

/// Fourier L = 10, the grids' default, held to the same tolerances as every scene. Found (issue
/// 15): the modes' disagreement (steps equal on only 90.6 % of pixels in `combined`, colours off
/// by up to 218/255) came from the test scene's L, 27× below the network's slopes
/// (`parity::net_scene`), not from a backend; with a measured L every mode agrees as `baseline`
/// does. Until the generated networks computed the features by the CPU's double-angle
/// recurrence, this scene needed a colour bound of 16/255: the GPU's `sin` of the rounded
/// argument 2⁹π·x differed from the CPU's features by ~10⁻⁴, which the shading normal turned
/// into 12/255 on one pixel; with the recurrence the worst pixel is 2/255.
#[test]
fn fourier_l10_value_net_in_the_cube() {
    for c in parity::cases("fourier_l10_value_net_in_the_cube") {
        parity::check_parity_on(
            &DEVICE,
            || gpu(WgpuOptions::default()),
            &c,
            parity::COLOR_MAX,
        );
    }
}

#[test]
fn the_octahedron_net_is_the_octahedron() {
    let net = octahedron_net(13);
    for p in [
        [0.1f32, 0.2, -0.3],
        [0.9, 0.0, 0.0],
        [-0.2, 0.5, 0.6],
        [0.0, 0.0, 0.0],
    ] {
        let want = (p[0].abs() + p[1].abs() + p[2].abs() - 0.85) / 3f32.sqrt();
        assert!(
            (net.eval(p) - want).abs() < 1e-5,
            "{p:?}: {} vs {want}",
            net.eval(p)
        );
    }
}

/// Every way of writing the networks computes what the unrolled one with uniform weights does:
/// looped over a storage or a uniform buffer, and either layout with its weights baked into the
/// code ([`WgpuOptions::bake_weights`]); each is also held to the CPU.
#[test]
fn looped_and_baked_networks_match_unrolled_ones() {
    let _turn = parity::turn(&DEVICE);
    let Some(mut unrolled) = gpu(WgpuOptions {
        net_layout: NetLayout::Unrolled,
        bake_weights: Some(false),
        ..Default::default()
    }) else {
        return;
    };
    let (scene, cam, s, a) = parity::layouts_reference(&mut unrolled);
    let want = CpuRenderer::new().render(&scene, &cam, &s).expect("cpu");
    compare(&want, &a).unwrap_or_else(|e| panic!("unrolled vs cpu: {e}"));
    for (net_layout, force_storage_weights, bake) in [
        (NetLayout::Looped, true, false),
        (NetLayout::Looped, false, false),
        (NetLayout::Looped, true, true),
        (NetLayout::Unrolled, false, true),
    ] {
        let options = WgpuOptions {
            net_layout,
            force_storage_weights,
            bake_weights: Some(bake),
            ..Default::default()
        };
        let what = format!("{net_layout:?}, storage {force_storage_weights}, baked {bake}");
        let Some(mut other) = gpu(options) else {
            return;
        };
        let b = other.render(&scene, &cam, &s).expect("render");
        compare(&a, &b).unwrap_or_else(|e| panic!("{what} vs unrolled: {e}"));
        compare(&want, &b).unwrap_or_else(|e| panic!("{what} vs cpu: {e}"));
    }
}

/// A value net just under the hardware unroll threshold ([`codegen::UNROLL_MAX_MACS`]), forced
/// to the hardware rule on any adapter (`UnrollUpTo`), so it is unrolled as on a real GPU, and
/// held to the CPU (one small frame: the unrolled kernel takes long to build on lavapipe).
#[test]
fn a_net_at_the_hardware_unroll_threshold_matches_the_cpu() {
    let _turn = parity::turn(&DEVICE);
    let value = value_net(0, 70, 2, 41);
    let macs = value.spec.macs();
    assert!(
        macs <= codegen::UNROLL_MAX_MACS && macs + 500 > codegen::UNROLL_MAX_MACS,
        "{macs} multiply-adds is not just under the threshold"
    );
    let scene = net_scene(value, DomainSdf::Analytic(AnalyticSdf::unit_cube()));
    let Some(mut gpu) = gpu(WgpuOptions {
        net_layout: NetLayout::UnrollUpTo(codegen::UNROLL_MAX_MACS),
        ..Default::default()
    }) else {
        return;
    };
    let cam = Camera::orbit(40.0, 30.0, 3.0, 32, 32);
    let s = RenderSettings::mode(MarchMode::Combined);
    let t = std::time::Instant::now();
    let got = gpu.render(&scene, &cam, &s).expect("render");
    let want = CpuRenderer::new().render(&scene, &cam, &s).expect("cpu");
    assert!(want.stats.hits > 20, "{} hits", want.stats.hits);
    let agreement = parity::measure(&want, &got).map_or_else(|e| e, |a| a.to_string());
    eprintln!(
        "{macs} MACs unrolled ({:.1} s, build included): {agreement}",
        t.elapsed().as_secs_f64()
    );
    compare(&want, &got).unwrap_or_else(|e| panic!("at the unroll threshold: {e}"));
}

/// The device's FMA peak is measured once, positive and finite, and cached.
#[test]
fn the_peak_is_measured_and_cached() {
    let Some((_turn, mut gpu)) = default_gpu() else {
        return;
    };
    let p = gpu.peak_gflops().expect("the peak kernel runs");
    assert!(p.is_finite() && p > 0.0, "peak {p} GFLOP/s");
    assert_eq!(gpu.peak_gflops(), Some(p), "the peak is cached");
    eprintln!("peak {p:.1} GFLOP/s on {}", gpu.device());
}

/// Banded dispatches (a tiny step budget per dispatch) give the very same frame as one dispatch
/// per pass, and weights are re-uploaded when they change (same shape, new values).
#[test]
fn bands_and_reuploads_change_nothing() {
    let _turn = parity::turn(&DEVICE);
    let Some(mut one) = gpu(WgpuOptions {
        max_steps_per_dispatch: u64::MAX,
        ..Default::default()
    }) else {
        return;
    };
    let Some(mut banded) = gpu(WgpuOptions {
        max_steps_per_dispatch: 1,
        ..Default::default()
    }) else {
        return;
    };
    let cam = Camera::orbit(10.0, 15.0, 3.0, 48, 40);
    let s = RenderSettings::default();
    let tangle = Scene::tangle();
    let a = one.render(&tangle, &cam, &s).expect("one dispatch");
    let b = banded.render(&tangle, &cam, &s).expect("banded");
    assert_eq!(a.color, b.color);
    assert_eq!(a.queries(), b.queries());
    assert_eq!(a.stats.passes, b.stats.passes);
    assert!(a.stats.hits > 50);

    let first = net_scene(
        value_net(0, 8, 1, 31),
        DomainSdf::Analytic(AnalyticSdf::unit_cube()),
    );
    let second = net_scene(
        value_net(0, 8, 1, 32),
        DomainSdf::Analytic(AnalyticSdf::unit_cube()),
    );
    let f1 = one.render(&first, &cam, &s).expect("first");
    let f2 = one
        .render(&second, &cam, &s)
        .expect("second, same pipeline");
    let again = one.render(&first, &cam, &s).expect("first again");
    // Queries, not steps: the cube's rays are clipped to it and take no step.
    assert_eq!(
        f1.queries(),
        again.queries(),
        "re-rendering the first net reproduces it"
    );
    assert!(
        f1.queries() != f2.queries(),
        "the second net's weights were not uploaded"
    );
    let mut cpu = CpuRenderer::new();
    compare(&cpu.render(&second, &cam, &s).expect("cpu"), &f2)
        .unwrap_or_else(|e| panic!("second net: {e}"));
}

/// `scene` from `cam` in every mode with `settings(mode)`, on the CPU and the wgpu backend:
/// `parity::compare` holds the frames equal, then `check(mode, cpu, gpu)` checks more.
fn every_mode_against_the_cpu(
    scene: &Scene,
    cam: &Camera,
    settings: impl Fn(MarchMode) -> RenderSettings,
    mut check: impl FnMut(MarchMode, &Frame, &Frame),
) {
    let Some((_turn, mut gpu)) = default_gpu() else {
        return;
    };
    let mut cpu = CpuRenderer::new();
    for mode in MarchMode::ALL {
        let s = settings(mode);
        let want = cpu.render(scene, cam, &s).expect("cpu");
        let got = gpu.render(scene, cam, &s).expect("gpu");
        compare(&want, &got).unwrap_or_else(|e| panic!("{mode:?}: {e}"));
        check(mode, &want, &got);
    }
}

/// A budget of a few steps caps most rays: the wgpu backend counts the same capped rays as the
/// CPU, pass for pass, in every mode (`parity::compare` holds them equal).
#[test]
fn capped_rays_match_the_cpu() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, 48, 48);
    let settings = |mode| RenderSettings {
        max_steps: Some(6),
        ..RenderSettings::mode(mode)
    };
    every_mode_against_the_cpu(&scene, &cam, settings, |mode, want, got| {
        assert!(want.stats.capped > 100, "{mode:?}: {}", want.stats.capped);
        assert_eq!(got.stats.capped, want.stats.capped, "{mode:?}");
    });
}

/// A band of more pixels than one row of the start kernel's grid holds (4,194,240: 65,535
/// workgroups of 64, the most one dimension of a dispatch takes), so `start_rays` runs on a
/// two-row grid: a 4096×2048 frame in one band (no step budget per dispatch), and every pixel of
/// the second row is started, queued and marched as the CPU does (hits and queries, total and
/// per pixel).
#[test]
fn a_band_past_one_row_of_start_groups_matches_the_cpu() {
    let Some((_turn, mut gpu)) = parity::turn_and(&DEVICE, || {
        gpu(WgpuOptions {
            max_steps_per_dispatch: u64::MAX,
            ..Default::default()
        })
    }) else {
        return;
    };
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, 4096, 2048);
    let s = RenderSettings {
        max_steps: Some(4),
        ..RenderSettings::mode(MarchMode::Baseline)
    };
    let want = CpuRenderer::new().render(&scene, &cam, &s).expect("cpu");
    let got = gpu.render(&scene, &cam, &s).expect("gpu");
    assert!(want.stats.hits > 10_000, "{}", want.stats.hits);
    assert_eq!(got.stats.hits, want.stats.hits);
    assert_eq!(got.stats.sdf_queries, want.stats.sdf_queries);
    assert_eq!(got.stats.value_queries, want.stats.value_queries);
    // The pixels past the first row of start groups, one by one.
    let row = 65_535 * 64;
    assert!(want.hit.len() > row && want.hit[row..].iter().any(|&h| h));
    assert_eq!(got.hit[row..], want.hit[row..]);
    assert_eq!(got.queries()[row..], want.queries()[row..]);
}

/// The inside skip on and off (`RenderSettings::inside_skip`): the wgpu backend is the CPU's
/// either way, in every mode, and with it takes fewer SDF queries and the same value queries,
/// from a camera inside the tangle's cube (whose SDF is exact, so no sample moves), the cube
/// sphere traced (`--box-clip off`).
#[test]
fn the_inside_skip_on_and_off_match_the_cpu() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(-40.0, 10.0, 0.9, 48, 40);
    // The cube sphere traced: clipped to it, its rays take no SDF query to skip.
    let off = |mode| RenderSettings {
        inside_skip: false,
        ..RenderSettings::mode(mode).unclipped()
    };
    let mut without = Vec::new();
    every_mode_against_the_cpu(&scene, &cam, off, |_, want, _| {
        without.push(want.stats.clone())
    });
    let mut k = 0;
    let on = |mode| RenderSettings::mode(mode).unclipped();
    every_mode_against_the_cpu(&scene, &cam, on, |mode, _, got| {
        let before = &without[k];
        k += 1;
        assert!(
            got.stats.sdf_queries < before.sdf_queries,
            "{mode:?}: {} against {}",
            got.stats.sdf_queries,
            before.sdf_queries
        );
        if !mode.lod() {
            assert_eq!(got.stats.value_queries, before.value_queries, "{mode:?}");
            assert_eq!(got.stats.hits, before.hits, "{mode:?}");
        }
    });
}

/// Regula falsi refinement (two iterations, one value query each, last pass only) on the wgpu
/// backend is the CPU's, in every mode.
#[test]
fn refined_hits_match_the_cpu() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, 64, 64);
    let settings = |mode| RenderSettings {
        refine_iterations: 2,
        ..RenderSettings::mode(mode)
    };
    let mut cpu = CpuRenderer::new();
    every_mode_against_the_cpu(&scene, &cam, settings, |mode, want, got| {
        let plain = cpu
            .render(&scene, &cam, &RenderSettings::mode(mode))
            .expect("cpu, no refinement");
        assert_eq!(
            want.stats.value_queries,
            plain.stats.value_queries + 2 * want.stats.hits,
            "{mode:?}: two value queries per shown hit"
        );
        let close = (0..want.hit.len())
            .filter(|&i| want.hit[i] && got.hit[i])
            .all(|i| (want.depth[i] - got.depth[i]).abs() < 1e-3);
        assert!(close, "{mode:?}: refined depths differ");
    });
}

#[test]
fn no_adapter_is_a_clear_error() {
    let err = WgpuRenderer::with_options(WgpuOptions {
        adapter_name: Some("no such adapter 3f9c".into()),
        ..Default::default()
    })
    .expect_err("no adapter has that name");
    assert!(matches!(err, Error::NoAdapter(_)), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("no such adapter 3f9c") && msg.contains("--backend cpu"),
        "{msg}"
    );
    let err = WgpuRenderer::with_options(WgpuOptions {
        backends: Some(wgpu::Backends::empty()),
        ..Default::default()
    })
    .expect_err("no backends, no adapter");
    assert!(matches!(err, Error::NoAdapter(_)), "{err}");
}

#[test]
fn a_lost_device_is_an_error_not_a_hang() {
    let _turn = parity::turn(&DEVICE);
    let Some(mut r) = gpu(WgpuOptions {
        timeout: Duration::from_secs(30),
        ..Default::default()
    }) else {
        return;
    };
    let cam = Camera::orbit(0.0, 20.0, 3.0, 16, 16);
    r.render(&Scene::tangle(), &cam, &RenderSettings::default())
        .expect("a frame before the loss");
    r.destroy_device();
    let err = r
        .render(&Scene::tangle(), &cam, &RenderSettings::default())
        .expect_err("the device is gone");
    assert!(matches!(err, Error::Gpu(_)), "{err}");
}

#[test]
fn bad_inputs_are_refused_before_the_device() {
    let Some((_turn, mut r)) = default_gpu() else {
        return;
    };
    let mut cam = Camera::orbit(0.0, 20.0, 3.0, 16, 16);
    cam.width = 0;
    assert!(
        r.render(&Scene::tangle(), &cam, &RenderSettings::default())
            .is_err()
    );
    let settings = RenderSettings {
        kappa: Some(2.0),
        ..Default::default()
    };
    assert!(
        r.render(
            &Scene::tangle(),
            &Camera::orbit(0.0, 20.0, 3.0, 16, 16),
            &settings
        )
        .is_err()
    );
}

/// `auto` takes CUDA when it starts, else a hardware adapter, the CPU when there is none, and
/// with only a software one whichever renders the probe frame faster (the reason gives both
/// times); `wgpu` takes whatever adapter there is.
#[test]
fn auto_and_wgpu_choices() {
    use nif_render::{BackendChoice, BackendKind, create_renderer};
    let _turn = parity::turn(&DEVICE);
    let auto = create_renderer(BackendChoice::Auto).expect("auto never fails");
    let note = &auto.reason;
    eprintln!("{note}");
    assert_eq!(auto.backend, auto.renderer.kind(), "{note}");
    // CUDA comes first where it is compiled in and starts (`cuda_parity.rs` tests that choice).
    if nif_render::CudaRenderer::new().is_ok() {
        assert_eq!(auto.backend, BackendKind::Cuda, "{note}");
        return;
    }
    match WgpuRenderer::new() {
        Ok(gpu) if gpu.is_software() => {
            assert!(
                note.contains("software") && note.contains("probe frame"),
                "{note}"
            );
            assert!(note.contains(" ms against "), "{note}");
            let winner = match auto.backend {
                BackendKind::Cpu => "auto: cpu backend, measured faster",
                _ => "auto: wgpu backend on",
            };
            assert!(note.starts_with(winner), "{note}");
        }
        Ok(_) => assert_eq!(auto.backend, BackendKind::Wgpu, "{note}"),
        Err(_) => assert_eq!(auto.backend, BackendKind::Cpu, "{note}"),
    }
    match create_renderer(BackendChoice::Only(BackendKind::Wgpu)) {
        Ok(c) => {
            assert_eq!(c.backend, BackendKind::Wgpu);
            assert_eq!(c.renderer.kind(), BackendKind::Wgpu);
            assert!(c.reason.contains("as asked"), "{}", c.reason);
        }
        Err(e) => assert!(matches!(e, Error::NoAdapter(_)), "{e}"),
    }
}

/// The box clip of the shown pass only (`BoxClip::Shown`: the cascade's coarse passes sphere
/// trace the tangle's cube and rescue at its wall, its last pass clipped), against the CPU in
/// every mode; the default (`BoxClip::All`) is every other parity scene on a box.
#[test]
fn the_box_clip_of_the_shown_pass_matches_the_cpu() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, 48, 40);
    let shown = |mode| RenderSettings {
        box_clip: nif_render::BoxClip::Shown,
        ..RenderSettings::mode(mode)
    };
    every_mode_against_the_cpu(&scene, &cam, shown, |mode, want, got| {
        assert_eq!(
            want.stats.passes.last().map(|p| p.sdf_queries),
            Some(0),
            "{mode:?}"
        );
        assert_eq!(got.stats.sdf_queries, want.stats.sdf_queries, "{mode:?}");
    });
}
