//! The wgpu backend held to the CPU reference, number for number: one generic test body
//! ([`check_parity`]) instantiated per scene (`parity_case!`), every mode, a few cameras, 128².
//!
//! Tolerances (the GPU may fuse multiply-adds and its `sin`/`exp` are not correctly rounded, so a
//! sample within an ulp of the isovalue can fall the other way): hit masks agree on ≥ 99.5 % of
//! pixels, step counts on ≥ 99 %, total queries within 0.5 %, and the mean colour difference on
//! pixels both hit is ≤ 2/255. Each failure names the first pixel that differs.
//!
//! Without an adapter every test prints a loud SKIP; with `NIF_REQUIRE_GPU=1` it fails instead.
//! lavapipe (`mesa-vulkan-drivers`) is enough.

use std::io::Write as _;
use std::sync::Mutex;
use std::time::Duration;

use nif_core::nets::{DomainNetSpec, ValueNetSpec};
use nif_core::{
    AnalyticSdf, AnalyticValue, Camera, DomainNet, DomainSdf, Normalisation, Scene, ValueField,
    ValueNet, Vec3,
};
use nif_render::cpu::CpuRenderer;
use nif_render::gpu::codegen::NetLayout;
use nif_render::gpu::{WgpuOptions, WgpuRenderer};
use nif_render::{Error, Frame, MarchMode, RenderSettings, Renderer};

/// lavapipe spreads one device over every core: tests that share it take turns.
static DEVICE: Mutex<()> = Mutex::new(());

/// A GPU renderer, or `None` after a loud SKIP (a failure under `NIF_REQUIRE_GPU=1`).
fn gpu(options: WgpuOptions) -> Option<WgpuRenderer> {
    match WgpuRenderer::with_options(options) {
        Ok(r) => Some(r),
        Err(Error::NoAdapter(msg)) => {
            if std::env::var("NIF_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("NIF_REQUIRE_GPU=1 but there is no GPU adapter: {msg}");
            }
            // Straight to stderr, not `eprintln!`: libtest hides what a passing test prints that way,
            // and a skip must show.
            let _ = writeln!(
                std::io::stderr(),
                "\n*** SKIP: no GPU adapter ({msg}); the wgpu parity test did not run ***\n"
            );
            None
        }
        Err(e) => panic!("creating the wgpu renderer failed: {e}"),
    }
}

fn cameras(size: u32) -> Vec<Camera> {
    vec![
        Camera::orbit(30.0, 20.0, 3.0, size, size),
        Camera::orbit(-120.0, -35.0, 2.6, size, size),
    ]
}

/// Compares two frames of the same render; `Err` names the first failing pixel.
fn compare(cpu: &Frame, gpu: &Frame) -> Result<(), String> {
    let n = cpu.hit.len();
    if gpu.hit.len() != n || (gpu.width, gpu.height) != (cpu.width, cpu.height) {
        return Err(format!(
            "sizes differ: {}×{} vs {}×{}",
            cpu.width, cpu.height, gpu.width, gpu.height
        ));
    }
    let at = |i: usize| (i as u32 % cpu.width, i as u32 / cpu.width);
    let hit_same = cpu.hit.iter().zip(&gpu.hit).filter(|(a, b)| a == b).count();
    let hit_agree = hit_same as f64 / n as f64;
    if hit_agree < 0.995 {
        let i = (0..n).find(|&i| cpu.hit[i] != gpu.hit[i]).unwrap_or(0);
        return Err(format!(
            "hit masks agree on {:.3} % < 99.5 %; first at pixel {:?}: cpu {} gpu {}",
            100.0 * hit_agree,
            at(i),
            cpu.hit[i],
            gpu.hit[i]
        ));
    }
    let steps_same = cpu
        .steps
        .iter()
        .zip(&gpu.steps)
        .filter(|(a, b)| a == b)
        .count();
    let steps_agree = steps_same as f64 / n as f64;
    if steps_agree < 0.99 {
        let i = (0..n).find(|&i| cpu.steps[i] != gpu.steps[i]).unwrap_or(0);
        return Err(format!(
            "step counts agree on {:.3} % < 99 %; first at pixel {:?}: cpu {} gpu {}",
            100.0 * steps_agree,
            at(i),
            cpu.steps[i],
            gpu.steps[i]
        ));
    }
    let q = |f: &Frame| (f.stats.sdf_queries + f.stats.value_queries) as f64;
    let rel = (q(gpu) - q(cpu)).abs() / q(cpu).max(1.0);
    if rel > 0.005 {
        return Err(format!(
            "total queries differ by {:.3} % > 0.5 %: cpu {} gpu {}",
            100.0 * rel,
            q(cpu),
            q(gpu)
        ));
    }
    if cpu.stats.passes.len() != gpu.stats.passes.len() {
        return Err(format!(
            "{} passes vs {}",
            cpu.stats.passes.len(),
            gpu.stats.passes.len()
        ));
    }
    let (mut sum, mut count) = (0.0f64, 0usize);
    let mut worst: Option<(usize, f64)> = None;
    for i in (0..n).filter(|&i| cpu.hit[i] && gpu.hit[i]) {
        let d = (0..3)
            .map(|c| f64::from(cpu.color[i][c].abs_diff(gpu.color[i][c])))
            .sum::<f64>()
            / 3.0;
        sum += d;
        count += 1;
        if d > 0.0 && worst.is_none_or(|(_, w)| d > w) {
            worst = Some((i, d));
        }
    }
    let mean = sum / count.max(1) as f64;
    if mean > 2.0 {
        let (i, d) = worst.unwrap_or((0, 0.0));
        return Err(format!(
            "mean colour difference on hit pixels {mean:.3}/255 > 2/255; worst at pixel {:?}: cpu {:?} gpu {:?} ({d})",
            at(i),
            cpu.color[i],
            gpu.color[i]
        ));
    }
    // The per-frame totals are the per-pass sums, as on the CPU.
    let steps: u64 = gpu.stats.passes.iter().map(|p| p.steps).sum();
    if steps != gpu.stats.total_steps || gpu.stats.pixels != n as u64 {
        return Err("the GPU frame's totals are not the sums of its passes".into());
    }
    Ok(())
}

/// The generic body: every mode, every camera, CPU against GPU.
fn check_parity(name: &str, scene: &Scene, size: u32, min_hit_fraction: f64) {
    let _turn = DEVICE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(mut gpu) = gpu(WgpuOptions::default()) else {
        return;
    };
    let mut cpu = CpuRenderer::new();
    let mut failures = Vec::new();
    for (c, camera) in cameras(size).iter().enumerate() {
        for mode in MarchMode::ALL {
            let settings = RenderSettings::mode(mode);
            let t = std::time::Instant::now();
            let want = cpu.render(scene, camera, &settings).expect("cpu render");
            let cpu_s = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let got = gpu.render(scene, camera, &settings).expect("gpu render");
            let gpu_s = t.elapsed().as_secs_f64();
            let hits = want.stats.hits as f64 / want.stats.pixels as f64;
            assert!(
                hits >= min_hit_fraction,
                "{name}: only {:.1} % of pixels hit from camera {c}",
                100.0 * hits
            );
            let same_steps = want
                .steps
                .iter()
                .zip(&got.steps)
                .filter(|(a, b)| a == b)
                .count();
            eprintln!(
                "{name} camera {c} {:>8} (cpu {cpu_s:.2} s, gpu {gpu_s:.2} s): hits cpu {} gpu {}, \
                 steps equal on {:.3} %, queries cpu {} gpu {}",
                mode.name(),
                want.stats.hits,
                got.stats.hits,
                100.0 * same_steps as f64 / want.steps.len() as f64,
                want.stats.sdf_queries + want.stats.value_queries,
                got.stats.sdf_queries + got.stats.value_queries,
            );
            if let Err(e) = compare(&want, &got) {
                failures.push(format!("{name}, camera {c}, {}: {e}", mode.name()));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "GPU differs from the CPU:\n{}",
        failures.join("\n")
    );
}

macro_rules! parity_case {
    ($name:ident, $scene:expr, $min_hits:expr) => {
        #[test]
        fn $name() {
            check_parity(stringify!($name), &$scene, 128, $min_hits);
        }
    };
}

/// A normalised scene around a value network: iso at the median of a lattice of values inside
/// the domain, L the largest finite-difference slope on it, δ a 128³ lattice's step.
fn net_scene(value: ValueNet, domain: DomainSdf) -> Scene {
    let norm = Normalisation {
        centre: [0.0; 3],
        radius: 3f32.sqrt(),
        vmin: -1.0,
        vmax: 1.0,
    };
    let mut scene = Scene {
        value: ValueField::Net(value),
        domain,
        norm,
        iso: 0.0,
        lipschitz: 1.0,
        step_delta: 2.0 / 127.0,
    };
    let n = 24;
    let h = 1.2 / n as f32;
    let (mut vals, mut slope) = (Vec::new(), 0.0f32);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = Vec3::new(i as f32, j as f32, k as f32) * h - Vec3::splat(0.6);
                if scene.sdf_at(p) > 0.0 {
                    continue;
                }
                let v = scene.value_at(p);
                vals.push(v);
                slope = slope.max((scene.value_at(p + Vec3::X * h) - v).abs() / h);
            }
        }
    }
    vals.sort_by(f32::total_cmp);
    scene.iso = norm.value_to_data(vals[vals.len() / 2]);
    scene.lipschitz = slope;
    scene.validate().expect("a valid scene");
    scene
}

/// A random SIREN value network.
fn value_net(fourier: u32, width: usize, blocks: usize, seed: u64) -> ValueNet {
    ValueNet::init(
        ValueNetSpec {
            fourier,
            width,
            blocks,
            omega0: 30.0,
        },
        seed,
    )
    .expect("value net")
}

/// A seeded-random domain network whose weights are then set by hand to the octahedron
/// `(|x| + |y| + |z| − 0.85)/√3` (a distance bound, exact in front of each face): layer 1 holds
/// `relu(±x), relu(±y), relu(±z)`, layer 2 `relu(±s)`, the output their difference. The other
/// units keep their random weights but feed nothing, so they are evaluated and change nothing.
fn octahedron_net(seed: u64) -> DomainNet {
    let q = 8;
    let mut net = DomainNet::init(
        DomainNetSpec {
            hidden_layers: 2,
            width: q,
        },
        seed,
    )
    .expect("domain net");
    let l1 = &mut net.hidden[0];
    for u in 0..6 {
        for i in 0..3 {
            l1.weight[u * 3 + i] = 0.0;
        }
        l1.weight[u * 3 + u / 2] = if u % 2 == 0 { 1.0 } else { -1.0 };
        l1.bias[u] = 0.0;
    }
    let k = 1.0 / 3f32.sqrt();
    let l2 = &mut net.hidden[1];
    for u in 0..2 {
        let sign = if u == 0 { 1.0 } else { -1.0 };
        for i in 0..q {
            l2.weight[u * q + i] = if i < 6 { sign * k } else { 0.0 };
        }
        l2.bias[u] = -sign * k * 0.85;
    }
    for i in 0..q {
        net.out.weight[i] = match i {
            0 => 1.0,
            1 => -1.0,
            _ => 0.0,
        };
    }
    net.out.bias[0] = 0.0;
    net
}

parity_case!(tangle, Scene::tangle(), 0.05);
parity_case!(
    value_net_in_the_cube,
    net_scene(
        value_net(0, 10, 2, 11),
        DomainSdf::Analytic(AnalyticSdf::unit_cube())
    ),
    0.05
);
parity_case!(
    fourier_value_net_in_a_neural_octahedron,
    net_scene(value_net(4, 8, 1, 12), DomainSdf::Net(octahedron_net(13))),
    0.05
);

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

#[test]
fn analytic_stand_ins_match_the_cpu() {
    // A Gaussian bump in a torus minus a box, and a radial field in a union of spheres.
    let torus = AnalyticSdf::Torus {
        centre: [0.0; 3],
        major: 0.8,
        minor: 0.35,
    };
    let cut = AnalyticSdf::Box {
        centre: [0.6, 0.0, 0.6],
        half_extents: [0.4, 0.5, 0.4],
    };
    let gauss = AnalyticValue::Gaussian {
        centre: [0.3, 0.0, 0.0],
        sigma: 0.5,
        amplitude: 2.0,
    };
    let a = Scene::analytic(gauss, torus.difference(cut), 0.8, 33).expect("scene");
    check_parity("gaussian_torus_minus_box", &a, 96, 0.02);
    let spheres = AnalyticSdf::Sphere {
        centre: [-0.4, 0.0, 0.0],
        radius: 0.6,
    }
    .union(AnalyticSdf::Sphere {
        centre: [0.4, 0.1, 0.0],
        radius: 0.5,
    })
    .intersection(AnalyticSdf::Box {
        centre: [0.0; 3],
        half_extents: [1.0, 0.45, 1.0],
    });
    let b = Scene::analytic(
        AnalyticValue::Radial {
            centre: [0.0, 0.1, 0.0],
        },
        spheres,
        0.5,
        33,
    )
    .expect("scene");
    check_parity("radial_spheres", &b, 96, 0.02);
}

/// Every way of writing the networks computes what the unrolled one with uniform weights does:
/// looped over a storage or a uniform buffer, and either layout with its weights baked into the
/// code ([`WgpuOptions::bake_weights`]); each is also held to the CPU.
#[test]
fn looped_and_baked_networks_match_unrolled_ones() {
    let _turn = DEVICE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let scene = net_scene(value_net(2, 8, 2, 21), DomainSdf::Net(octahedron_net(22)));
    let Some(mut unrolled) = gpu(WgpuOptions {
        net_layout: NetLayout::Unrolled,
        bake_weights: Some(false),
        ..Default::default()
    }) else {
        return;
    };
    let cam = Camera::orbit(40.0, 30.0, 3.0, 64, 64);
    let s = RenderSettings::mode(MarchMode::Combined);
    let a = unrolled.render(&scene, &cam, &s).expect("unrolled");
    assert!(a.stats.hits > 100, "{} hits", a.stats.hits);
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

/// The device's FMA peak is measured once, positive and finite, and cached.
#[test]
fn the_peak_is_measured_and_cached() {
    let _turn = DEVICE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(mut gpu) = gpu(WgpuOptions::default()) else {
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
    let _turn = DEVICE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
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
    assert_eq!(a.steps, b.steps);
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
    assert_eq!(
        f1.steps, again.steps,
        "re-rendering the first net reproduces it"
    );
    assert_ne!(
        f1.steps, f2.steps,
        "the second net's weights were not uploaded"
    );
    let mut cpu = CpuRenderer::new();
    compare(&cpu.render(&second, &cam, &s).expect("cpu"), &f2)
        .unwrap_or_else(|e| panic!("second net: {e}"));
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
    let _turn = DEVICE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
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
    let _turn = DEVICE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(mut r) = gpu(WgpuOptions::default()) else {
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

/// `auto` takes a hardware adapter, the CPU when there is none, and with only a software one
/// whichever renders the probe frame faster (the reason gives both times); `wgpu` takes
/// whatever adapter there is.
#[test]
fn auto_and_wgpu_choices() {
    use nif_render::{BackendChoice, BackendKind, create_renderer};
    let _turn = DEVICE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let auto = create_renderer(BackendChoice::Auto).expect("auto never fails");
    let note = &auto.reason;
    eprintln!("{note}");
    assert_eq!(auto.backend, auto.renderer.kind(), "{note}");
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
