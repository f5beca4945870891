//! Headless tests of the `nif view` state machine, driven by `egui_kittest` on the CPU renderer
//! with renders done inline (deterministic): start-up, the isovalue slider, a camera drag
//! restarting progressive refinement, and a 64×64 snapshot against a committed reference; and on
//! a render thread as in the window, a frame held as long as the test wants while the UI runs.
//!
//! Reference images live in `tests/snapshots/`; a missing one fails. Write them deliberately with
//! `NIF_UPDATE_SNAPSHOTS=1 cargo test -p nif-cli --test view`.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use egui::{Pos2, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use nif_cli::view::{Engine, Orbit, Presenter, ViewerApp, Worker};
use nif_core::{Camera, Scene};
use nif_render::cpu::CpuRenderer;
use nif_render::{BackendKind, Frame, FrameRequest, PassPixels, RenderSettings, Renderer};

fn viewer() -> ViewerApp {
    viewer_on(Worker::inline(Box::new(CpuRenderer::new())))
}

/// The viewer of the tangle at 64×64 on `worker`.
fn viewer_on(worker: Worker) -> ViewerApp {
    let mut app = ViewerApp::new(
        Scene::tangle(),
        RenderSettings::default(),
        worker,
        "cpu".into(),
        "test".into(),
    );
    app.size_override = Some((64, 64));
    app
}

fn harness(app: ViewerApp) -> Harness<'static, ViewerApp> {
    Harness::builder()
        .with_size(Vec2::new(640.0, 480.0))
        .build_ui_state(|ui, app: &mut ViewerApp| app.show(ui), app)
}

/// Steps until the image reaches full resolution; returns the levels seen on the way.
fn refine(h: &mut Harness<'_, ViewerApp>) -> Vec<u32> {
    let mut seen = Vec::new();
    for _ in 0..20 {
        h.step();
        if let Some(l) = h.state().shown_level()
            && seen.last() != Some(&l)
        {
            seen.push(l);
        }
        if h.state().refined() {
            return seen;
        }
    }
    panic!(
        "not refined after 20 frames; levels seen {seen:?}, status {:?}",
        h.state().status()
    );
}

/// How many pixels differ in colour between two frames.
fn changed_pixels(a: &nif_render::Frame, b: &nif_render::Frame) -> usize {
    a.color.iter().zip(&b.color).filter(|(a, b)| a != b).count()
}

fn blue_hits(app: &ViewerApp) -> usize {
    app.shown_frame()
        .map_or(0, |f| f.hit.iter().filter(|&&h| h).count())
}

/// Checks the renders shown for `generation`: coarsest first, then one level finer per UI frame.
fn assert_progressive(app: &ViewerApp, generation: u64) {
    let levels = app.controls().levels;
    let shown: Vec<(u64, u32)> = app
        .log()
        .iter()
        .filter(|e| e.1 == generation)
        .map(|e| (e.0, e.2))
        .collect();
    let want: Vec<u32> = (0..levels).rev().collect();
    let got: Vec<u32> = shown.iter().map(|e| e.1).collect();
    assert_eq!(
        got,
        want,
        "levels shown for generation {generation}: {:?}",
        app.log()
    );
    for w in shown.windows(2) {
        assert_eq!(w[1].0, w[0].0 + 1, "one level per UI frame: {shown:?}");
    }
}

fn current_generation(app: &ViewerApp) -> u64 {
    app.log().last().expect("something shown").1
}

#[test]
fn starts_on_tangle_and_refines_level_by_level() {
    let mut h = harness(viewer());
    refine(&mut h);
    let app = h.state();
    // The first UI frame already shows the coarsest level.
    let first = app.log().first().copied().expect("a render was shown");
    assert_eq!(
        (first.0, first.2),
        (1, app.controls().levels - 1),
        "log {:?}",
        app.log()
    );
    assert_progressive(app, current_generation(app));
    let f = app.shown_frame().expect("a frame");
    assert_eq!((f.width, f.height), (64, 64));
    let hits = blue_hits(app);
    assert!(
        hits > 64 * 64 / 10 && hits < 64 * 64,
        "{hits} hits: the surface should fill part of the view"
    );
    // Once refined, the app stops asking for frames: no render is left in flight.
    let n = app.log().len();
    h.step();
    h.step();
    assert_eq!(h.state().log().len(), n, "no renders after full resolution");
}

#[test]
fn isovalue_slider_changes_the_image() {
    let mut h = harness(viewer());
    refine(&mut h);
    let before = h.state().shown_frame().expect("frame").clone();
    let iso_before = h.state().controls().iso;
    // Drive the real slider through accesskit, to a value nearer the data's maximum.
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "isovalue")
        .set_value_accesskit(-0.1);
    h.step();
    let iso_after = h.state().controls().iso;
    assert!(
        (iso_after - iso_before).abs() > 0.1,
        "slider did not move: {iso_before} → {iso_after}"
    );
    assert_eq!(
        h.state().shown_level(),
        Some(h.state().controls().levels - 1),
        "a change restarts at the coarsest level"
    );
    refine(&mut h);
    let after = h.state().shown_frame().expect("frame");
    let changed = changed_pixels(&before, after);
    assert!(
        changed > 100,
        "only {changed} of 4096 pixels changed with the isovalue"
    );
    let range = h.state().iso_range();
    assert_eq!(
        (*range.start(), *range.end()),
        (Scene::tangle().norm.vmin, Scene::tangle().norm.vmax)
    );
}

#[test]
fn camera_drag_resets_lod_and_later_frames_refine() {
    let mut h = harness(viewer());
    refine(&mut h);
    let orbit = h.state().orbit();
    let before = h.state().shown_frame().expect("frame").clone();
    drag(&mut h, Vec2::new(60.0, 10.0));
    let moved = h.state().orbit();
    assert!(
        (moved.azimuth - orbit.azimuth).abs() > 5.0,
        "drag did not orbit: {orbit:?} → {moved:?}"
    );
    let level = h.state().shown_level().expect("level");
    assert!(
        level > 0,
        "after a drag the shown level should be coarse, got {level}"
    );
    assert!(!h.state().refined());
    let seen = refine(&mut h);
    assert_eq!(seen.last(), Some(&0));
    let after = h.state().shown_frame().expect("frame");
    let changed = changed_pixels(&before, after);
    assert!(
        changed > 100,
        "the view did not change after orbiting ({changed} pixels)"
    );
}

/// A CPU renderer that holds each frame until the test lets one go: a frame as slow as the test
/// wants, without timing anything.
struct Held {
    cpu: CpuRenderer,
    gate: Receiver<()>,
}

impl Renderer for Held {
    fn kind(&self) -> BackendKind {
        self.cpu.kind()
    }

    fn device(&self) -> &str {
        self.cpu.device()
    }

    fn render_frame(
        &mut self,
        request: FrameRequest<'_>,
    ) -> nif_render::Result<(Frame, Vec<PassPixels>)> {
        let _ = self.gate.recv();
        self.cpu.render_frame(request)
    }
}

/// A UI drag across the viewport (left of the side panel).
fn drag(h: &mut Harness<'_, ViewerApp>, by: Vec2) {
    let start = Pos2::new(150.0, 200.0);
    h.hover_at(start);
    h.step();
    h.drag_at(start);
    h.step();
    h.hover_at(start + by);
    h.step();
    h.drop_at(start + by);
    h.step();
}

#[test]
fn the_window_stays_responsive_while_a_frame_takes_long() {
    // Renders on a thread of their own, as in the window, each held until let go.
    let (open, gate) = channel();
    let worker = Worker::threaded(move || {
        Box::new(Held {
            cpu: CpuRenderer::new(),
            gate,
        }) as Box<dyn Renderer>
    })
    .expect("render thread");
    let mut h = harness(viewer_on(worker));
    // The first frame is held: the UI runs frame after frame, showing nothing yet...
    for _ in 0..20 {
        h.step();
    }
    assert_eq!(h.state().shown_level(), None);
    // ...and takes the user's input: a drag orbits the camera while the render is held.
    let orbit = h.state().orbit();
    drag(&mut h, Vec2::new(60.0, 10.0));
    let moved = h.state().orbit();
    assert!(
        (moved.azimuth - orbit.azimuth).abs() > 5.0,
        "the UI did not take the drag while a frame was held: {orbit:?} → {moved:?}"
    );
    // Let every frame go: the held frame of the old camera is dropped, the new one refines.
    let levels = h.state().controls().levels as usize;
    for _ in 0..levels + 1 {
        open.send(()).unwrap();
    }
    let deadline = Instant::now() + Duration::from_secs(120);
    while !h.state().refined() {
        assert!(
            Instant::now() < deadline,
            "not refined after the frames were let go; status {:?}",
            h.state().status()
        );
        std::thread::sleep(Duration::from_millis(5));
        h.step();
    }
    let log = h.state().log();
    let generation = current_generation(h.state());
    assert!(
        log.iter().all(|e| e.1 == generation),
        "a frame of the camera before the drag was shown: {log:?}"
    );
    let shown: Vec<u32> = log.iter().map(|e| e.2).collect();
    assert_eq!(shown, (0..levels as u32).rev().collect::<Vec<_>>());
}

#[test]
fn heatmap_toggle_and_reset() {
    let mut h = harness(viewer());
    refine(&mut h);
    h.get_by_label("heat map of queries per pixel").click();
    h.step();
    assert!(h.state().controls().heatmap);
    assert!(
        h.state().refined(),
        "toggling the heat map re-colours without re-rendering"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("heat.png");
    h.state().save_png(&p).expect("save");
    let img = image::open(&p).expect("png").to_rgba8();
    assert!(
        img.width() > 64,
        "the heat map carries its colour bar: {}",
        img.width()
    );
    h.get_by_label("Reset view").click();
    h.step();
    assert_eq!(h.state().orbit(), Orbit::default());
}

fn snapshot_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/snapshots")
        .join(format!("{name}.png"))
}

/// Per-channel tolerance and the fraction of pixels allowed beyond it.
const TOLERANCE: u8 = 8;
const MAX_BAD_FRACTION: f64 = 0.01;

#[test]
fn snapshot_64() {
    let mut h = harness(viewer());
    refine(&mut h);
    // The viewer's default view is `nif render`'s default camera: same pixels as a direct render.
    let direct = CpuRenderer::new()
        .render(
            &Scene::tangle(),
            &Camera::orbit(30.0, 20.0, nif_core::camera::DEFAULT_DISTANCE, 64, 64),
            &RenderSettings::default(),
        )
        .expect("direct render");
    let shown = h.state().shown_frame().expect("frame");
    assert_eq!(
        shown.color, direct.color,
        "the viewer's full-resolution frame differs from a direct render"
    );
    let path = snapshot_path("view_tangle_64");
    let dir = tempfile::tempdir().expect("tempdir");
    let got_path = dir.path().join("got.png");
    h.state().save_png(&got_path).expect("save");
    if std::env::var_os("NIF_UPDATE_SNAPSHOTS").is_some_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
        std::fs::copy(&got_path, &path).expect("write reference");
        eprintln!("wrote reference {}", path.display());
        return;
    }
    let want = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "missing reference {} ({e}); write it with NIF_UPDATE_SNAPSHOTS=1",
                path.display()
            )
        })
        .to_rgba8();
    let got = image::open(&got_path).expect("png").to_rgba8();
    assert_eq!(got.dimensions(), want.dimensions());
    let bad = got
        .pixels()
        .zip(want.pixels())
        .filter(|(a, b)| {
            a.0.iter()
                .zip(b.0.iter())
                .any(|(x, y)| x.abs_diff(*y) > TOLERANCE)
        })
        .count();
    let frac = bad as f64 / f64::from(got.width() * got.height());
    assert!(
        frac <= MAX_BAD_FRACTION,
        "{bad} pixels differ by more than {TOLERANCE} ({frac:.3})"
    );
}

/// The zero-copy path, headless: the wgpu backend renders on the same device an egui wgpu
/// renderer draws with, into textures registered as one egui texture id; no frame's pixels reach
/// the CPU (`shown_frame` is `None`). Progressive refinement still goes level by level, the PNG
/// button reads the texture back, and its pixels are those of a direct render of the same view.
/// Skips loudly without an adapter (fails under `NIF_REQUIRE_GPU=1`).
#[test]
fn zero_copy_path_on_a_shared_device() {
    use eframe::{egui_wgpu, wgpu};
    use nif_render::gpu::{WgpuOptions, WgpuRenderer};
    use std::io::Write as _;
    let owner = match WgpuRenderer::new() {
        Ok(r) => r,
        Err(e) => {
            assert!(
                !std::env::var("NIF_REQUIRE_GPU").is_ok_and(|v| v == "1"),
                "NIF_REQUIRE_GPU=1 but no GPU: {e}"
            );
            // Straight to stderr, not `eprintln!`: libtest hides what a passing test prints that way,
            // and a skip must show.
            let _ = writeln!(
                std::io::stderr(),
                "\n*** SKIP zero_copy_path_on_a_shared_device: no GPU ({e}) ***\n"
            );
            return;
        }
    };
    let device = owner.wgpu_device().clone();
    let queue = owner.wgpu_queue().clone();
    let egui_renderer = egui_wgpu::Renderer::new(
        &device,
        wgpu::TextureFormat::Rgba8Unorm,
        egui_wgpu::RendererOptions::default(),
    );
    let egui_renderer = std::sync::Arc::new(egui::mutex::RwLock::new(egui_renderer));
    let shared = WgpuRenderer::from_device(
        device.clone(),
        queue.clone(),
        owner.adapter_info().clone(),
        WgpuOptions::default(),
    )
    .expect("a renderer on the shared device");
    let mut app = ViewerApp::new(
        Scene::tangle(),
        RenderSettings::default(),
        Worker::inline_engine(Engine::Shared(Box::new(shared))),
        "shared".into(),
        "test".into(),
    );
    app.set_presenter(Presenter::new(
        device,
        queue,
        std::sync::Arc::clone(&egui_renderer),
    ));
    app.size_override = Some((64, 64));
    assert_eq!(app.viewport_path(), "zero-copy");
    let mut h = harness(app);
    refine(&mut h);
    assert_progressive(h.state(), current_generation(h.state()));
    assert_eq!(h.state().viewport_path(), "zero-copy");
    assert!(h.state().shown_frame().is_none(), "no pixels on the CPU");
    let (w, ht, stats) = h.state().shown_stats().expect("something shown");
    assert_eq!((w, ht), (64, 64));
    assert!(stats.hits > 200, "hits {}", stats.hits);
    // One egui texture id, pointed at the newest texture.
    let id = egui_renderer
        .read()
        .texture(&egui::TextureId::User(0))
        .map(|_| ());
    assert!(
        id.is_some(),
        "the frame is registered as egui user texture 0"
    );

    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("zero-copy.png");
    h.state().save_png(&p).expect("save reads the texture back");
    let got = image::open(&p).expect("png").to_rgba8();
    let mut direct = WgpuRenderer::new().expect("renderer");
    let want = direct
        .render(
            &Scene::tangle(),
            &h.state().orbit().camera(64, 64),
            &h.state().settings(),
        )
        .expect("direct render");
    let got_px: Vec<[u8; 4]> = got.pixels().map(|p| p.0).collect();
    assert!(
        got_px == want.color,
        "the zero-copy picture differs from a direct render of the same view"
    );
    assert_eq!(stats.total_steps, want.stats.total_steps);

    // The heat map is painted on the device: toggling it renders again.
    h.get_by_label("heat map of queries per pixel").click();
    refine(&mut h);
    assert!(h.state().controls().heatmap);
    let heat = dir.path().join("heat.png");
    h.state().save_png(&heat).expect("save heat map");
    let img = image::open(&heat).expect("png").to_rgba8();
    assert_eq!(
        img.dimensions(),
        (64, 64),
        "the texture holds the image only"
    );
    let queries = want.queries();
    let max = *queries.iter().max().expect("queries");
    let top = nif_render::output::viridis(1.0);
    let at_max = queries.iter().position(|&s| s == max).expect("a max");
    let px = img.get_pixel(at_max as u32 % 64, at_max as u32 / 64).0;
    assert!(
        (0..3).all(|c| px[c].abs_diff(top[c]) <= 1),
        "the pixel with the most queries is the top of the scale: {px:?} vs {top:?}"
    );
}
