//! The wgpu backend's texture path ([`WgpuRenderer::render_to_texture`], what `nif view` shows
//! without a copy through the CPU) against its frame path ([`Renderer::render`]), on one device:
//! the texture's pixels (read back here, in the test only) equal the frame's colours exactly,
//! the totals counted on the device equal those summed on the CPU, the heat map matches
//! [`heatmap_rgba`]'s image part, and a renderer made [`WgpuRenderer::from_device`] on a device
//! opened elsewhere (with wgpu's default limits, as eframe opens its own) works the same.
//!
//! Without an adapter every test prints a loud SKIP; with `NIF_REQUIRE_GPU=1` it fails instead.

mod parity;

use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use nif_core::{Camera, Scene};
use nif_render::gpu::{
    Picture, TextureFrame, WgpuOptions, WgpuRenderer, create_texture, read_texture,
};
use nif_render::output::heatmap_rgba;
use nif_render::{Error, Frame, FrameStats, MarchMode, RenderSettings, Renderer};

/// lavapipe spreads one device over every core: tests that share it take turns.
static DEVICE: Mutex<()> = Mutex::new(());

/// The turn and a renderer, or `None` (after a loud SKIP) without an adapter.
fn gpu() -> Option<(MutexGuard<'static, ()>, WgpuRenderer)> {
    parity::turn_and(&DEVICE, || {
        parity::wgpu(WgpuOptions::default(), "texture parity test")
    })
}

/// Stats without the wall-clock time, which differs between any two renders.
fn timeless(s: &FrameStats) -> FrameStats {
    FrameStats {
        seconds: 0.0,
        ..s.clone()
    }
}

/// Renders `camera` both ways on `r`; returns the frame, the texture frame and its pixels.
fn both(
    r: &mut WgpuRenderer,
    scene: &Scene,
    camera: &Camera,
    settings: &RenderSettings,
    picture: Picture,
) -> (Frame, TextureFrame, Vec<[u8; 4]>) {
    let frame = r.render(scene, camera, settings).expect("frame path");
    let tex = create_texture(r.wgpu_device(), camera.width, camera.height).expect("texture");
    let tf = r
        .render_to_texture(scene, camera, settings, picture, &tex)
        .expect("texture path");
    let px = read_texture(
        r.wgpu_device(),
        r.wgpu_queue(),
        &tex,
        Duration::from_secs(60),
    )
    .expect("read back");
    (frame, tf, px)
}

fn first_difference(a: &[[u8; 4]], b: &[[u8; 4]], width: u32) -> String {
    match a.iter().zip(b).position(|(x, y)| x != y) {
        Some(i) => format!(
            "first at pixel ({}, {}): {:?} vs {:?}",
            i as u32 % width,
            i as u32 / width,
            a[i],
            b[i]
        ),
        None => format!("lengths {} vs {}", a.len(), b.len()),
    }
}

#[test]
fn texture_pixels_and_totals_equal_the_frame_path() {
    let Some((_turn, mut r)) = gpu() else {
        return;
    };
    let scene = Scene::tangle();
    // An odd width: the read-back's rows are padded to 256 bytes.
    for camera in [
        Camera::orbit(30.0, 20.0, 3.0, 77, 53),
        Camera::orbit(-120.0, -35.0, 2.6, 64, 64),
    ] {
        for mode in MarchMode::ALL {
            let settings = RenderSettings::mode(mode);
            let (frame, tf, px) = both(&mut r, &scene, &camera, &settings, Picture::Shaded);
            assert!(frame.stats.hits > 100, "{}: too few hits", mode.name());
            assert_eq!((tf.width, tf.height), (frame.width, frame.height));
            assert!(
                px == frame.color,
                "{}: texture differs from the frame, {}",
                mode.name(),
                first_difference(&px, &frame.color, frame.width)
            );
            assert_eq!(
                timeless(&tf.stats),
                timeless(&frame.stats),
                "{}: device-counted totals differ from the CPU sums",
                mode.name()
            );
            assert_eq!(tf.heatmap_max, None);
            // The device counts capped rays as the frame path does (a six-step budget caps many).
            let tiny = RenderSettings {
                max_steps: Some(6),
                ..settings
            };
            let (frame, tf, _) = both(&mut r, &scene, &camera, &tiny, Picture::Shaded);
            assert!(frame.stats.capped > 100, "{}: too few capped", mode.name());
            assert_eq!(
                timeless(&tf.stats),
                timeless(&frame.stats),
                "{}",
                mode.name()
            );
        }
    }
}

#[test]
fn the_heat_map_is_painted_on_the_device() {
    let Some((_turn, mut r)) = gpu() else {
        return;
    };
    let scene = Scene::tangle();
    let camera = Camera::orbit(10.0, 25.0, 3.0, 90, 70);
    for (settings, max) in [
        (RenderSettings::mode(MarchMode::Baseline), None),
        (RenderSettings::mode(MarchMode::Combined), None),
        (RenderSettings::mode(MarchMode::Baseline), Some(20)),
    ] {
        let (frame, tf, px) = both(&mut r, &scene, &camera, &settings, Picture::Heatmap { max });
        let (want, out_w, _, want_max) =
            heatmap_rgba(&frame.queries(), frame.width, frame.height, max).expect("cpu heat map");
        assert_eq!(tf.heatmap_max, Some(want_max), "the scale's top");
        let (w, h) = (frame.width as usize, frame.height as usize);
        let (mut exact, mut worst) = (0usize, 0u8);
        for y in 0..h {
            for x in 0..w {
                let (a, b) = (px[y * w + x], want[y * out_w as usize + x]);
                let d = (0..4).map(|c| a[c].abs_diff(b[c])).max().unwrap_or(0);
                worst = worst.max(d);
                exact += usize::from(d == 0);
            }
        }
        // The GPU's division is not correctly rounded: a level off where the CPU is at a half.
        assert!(
            worst <= 1,
            "{max:?}: a heat-map colour is {worst} levels off"
        );
        assert!(
            exact * 100 >= w * h * 99,
            "{max:?}: only {exact} of {} heat-map pixels are exact",
            w * h
        );
        // Not one flat colour: the scale is used.
        let distinct: std::collections::HashSet<[u8; 4]> = px.iter().copied().collect();
        assert!(distinct.len() > 5, "{max:?}: {} colours", distinct.len());
    }
}

#[test]
fn a_renderer_on_a_device_opened_elsewhere() {
    let _turn = parity::turn(&DEVICE);
    // Open a device the way eframe does: default limits, no features.
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        {
            Ok(a) => a,
            Err(e) => {
                parity::skip(
                    "NIF_REQUIRE_GPU",
                    &format!("no GPU adapter ({e})"),
                    "texture parity test",
                );
                return;
            }
        };
    let info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("someone else's device"),
        required_limits: wgpu::Limits::default(),
        ..Default::default()
    }))
    .expect("open a device");
    let mut shared = WgpuRenderer::from_device(
        device.clone(),
        queue.clone(),
        info.clone(),
        WgpuOptions::default(),
    )
    .expect("a renderer on it");
    assert!(shared.device().contains(&info.name), "{}", shared.device());
    let scene = Scene::tangle();
    let camera = Camera::orbit(30.0, 20.0, 3.0, 48, 40);
    let settings = RenderSettings::default();
    // The owner's handles see what the renderer wrote.
    let tex = create_texture(&device, 48, 40).expect("texture");
    let tf = shared
        .render_to_texture(&scene, &camera, &settings, Picture::Shaded, &tex)
        .expect("render into the owner's texture");
    let px = read_texture(&device, &queue, &tex, Duration::from_secs(60)).expect("read");
    let frame = shared.render(&scene, &camera, &settings).expect("frame");
    assert_eq!(px, frame.color);
    assert_eq!(tf.stats.hits, frame.stats.hits);
    assert!(frame.stats.hits > 50);
    // A texture of the wrong size is refused, naming both sizes.
    let small = create_texture(&device, 8, 8).expect("texture");
    let err = shared
        .render_to_texture(&scene, &camera, &settings, Picture::Shaded, &small)
        .expect_err("wrong size");
    assert!(matches!(err, Error::InvalidSettings(_)), "{err}");
    assert!(err.to_string().contains("48×40"), "{err}");
    assert!(create_texture(&device, 0, 8).is_err());
}

/// A frame split into many small submissions (as `nif view` does, so the UI's work on the shared
/// queue gets in between) is the very same picture with the very same totals.
#[test]
fn split_submissions_change_nothing() {
    let Some((_turn, mut r)) = gpu() else {
        return;
    };
    let scene = Scene::tangle();
    let camera = Camera::orbit(40.0, 10.0, 3.0, 72, 56);
    for mode in [MarchMode::Baseline, MarchMode::Combined] {
        let settings = RenderSettings::mode(mode);
        r.set_submission_steps(None);
        let (_, whole, whole_px) = both(&mut r, &scene, &camera, &settings, Picture::Shaded);
        // About one row of rays per submission: dozens of submissions per pass.
        r.set_submission_steps(Some(72 * 64));
        let (frame, split, split_px) = both(&mut r, &scene, &camera, &settings, Picture::Shaded);
        assert!(
            split_px == whole_px,
            "{}: split submissions changed the picture",
            mode.name()
        );
        assert!(split_px == frame.color, "{}", mode.name());
        assert_eq!(
            timeless(&split.stats),
            timeless(&whole.stats),
            "{}",
            mode.name()
        );
    }
}
