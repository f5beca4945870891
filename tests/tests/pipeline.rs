//! The whole chain through the library API, as an embedding program would use it: compress a
//! dataset, write the `.nif` file, read it back, render it — and the README's `nif demo` run as
//! the binary runs it, checked against the exact analytic scene.

use clap::Parser;
use nif_core::{NifFile, Scene};
use nif_render::{
    BackendChoice, BackendKind, CpuRenderer, MarchMode, RenderSettings, Renderer, create_renderer,
};
use nif_tests::{demo_camera, exact_tangle, shared_data};
use nif_train::{CompressOptions, Quiet, compress, compress_dataset, tangle_grid};

/// Fraction of pixels whose hit flag agrees, over the pixels where either frame shows the
/// surface (so an empty frame cannot agree by showing background where the other does too).
fn hit_iou(a: &nif_render::Frame, b: &nif_render::Frame) -> f64 {
    let both = a.hit.iter().zip(&b.hit).filter(|(x, y)| **x && **y).count();
    let either = a.hit.iter().zip(&b.hit).filter(|(x, y)| **x || **y).count();
    both as f64 / either.max(1) as f64
}

#[test]
fn a_compressed_grid_renders_like_the_scene_it_came_from() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("tangle.nif");
    let opts = CompressOptions {
        ratio: 40.0,
        steps: Some(8000),
        // L is chosen between the grid nodes: with L = 10 a network this small fits the 32³
        // nodes and ripples between them (hit IoU 0.86 here against ≥ 0.9 for L = 0…6).
        output: path.clone(),
        ..CompressOptions::default()
    };
    let (mut file, summary) =
        compress_dataset(&tangle_grid(32), &opts, &mut Quiet).expect("compress");
    assert_eq!(
        summary.domain, "box",
        "a complete grid keeps its analytic box"
    );
    file.scene.iso = exact_tangle().iso;
    file.write(&path).expect("write");

    let back = NifFile::read(&path).expect("read back");
    assert_eq!(
        back.scene, file.scene,
        "the file holds exactly the scene written"
    );
    let camera = demo_camera(96, 96);
    let settings = RenderSettings::mode(MarchMode::Combined);
    let frame = CpuRenderer::new()
        .render(&back.scene, &camera, &settings)
        .expect("render");
    let exact = CpuRenderer::new()
        .render(&exact_tangle(), &camera, &settings)
        .expect("render the exact scene");
    let iou = hit_iou(&frame, &exact);
    assert!(
        iou > 0.9,
        "hit IoU {iou:.3} against the exact tangle ({} vs {} hits, {:.1} dB)",
        frame.stats.hits,
        exact.stats.hits,
        summary.psnr_db
    );
}

#[test]
fn a_real_file_compresses_to_a_file_that_renders() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("hydrogen.nif");
    let opts = CompressOptions {
        ratio: 200.0,
        steps: Some(1500),
        output: path.clone(),
        ..CompressOptions::default()
    };
    let (file, summary) =
        compress(&shared_data("hydrogen.vti"), &opts, &mut Quiet).expect("compress hydrogen.vti");
    assert!(
        summary.ratio >= 190.0,
        "γ {} for a ratio of 200",
        summary.ratio
    );
    file.write(&path).expect("write");
    let back = NifFile::read(&path).expect("read back");
    // The backend `auto` picks, as an embedding program would take it.
    let mut chosen = create_renderer(BackendChoice::Auto).expect("auto always has the CPU");
    assert_eq!(chosen.backend, chosen.renderer.kind(), "{}", chosen.reason);
    let frame = chosen
        .renderer
        .render(
            &back.scene,
            &demo_camera(64, 64),
            &RenderSettings::default(),
        )
        .expect("render");
    assert!(
        frame.stats.hits > 0,
        "hydrogen's default isosurface is visible"
    );
    if chosen.backend == BackendKind::Cpu {
        let again = CpuRenderer::new()
            .render(
                &back.scene,
                &demo_camera(64, 64),
                &RenderSettings::default(),
            )
            .expect("render");
        assert_eq!(
            again.color, frame.color,
            "the CPU reference is deterministic"
        );
    }
}

#[test]
fn the_readme_demo_runs_end_to_end() {
    let dir = tempfile::tempdir().expect("temp dir");
    let nif = dir.path().join("demo.nif");
    let png = dir.path().join("demo.png");
    // `nif demo` as the README runs it (its defaults), writing into the temporary folder.
    let cli = nif_cli::Cli::try_parse_from([
        "nif",
        "demo",
        "--quiet",
        "--backend",
        "cpu",
        "-o",
        nif.to_str().expect("utf-8 path"),
        "--image",
        png.to_str().expect("utf-8 path"),
    ])
    .expect("the README's arguments parse");
    nif_cli::run(cli).expect("nif demo");

    let file = NifFile::read(&nif).expect("demo.nif loads");
    let params = file.parameters();
    assert!(
        (400..=700).contains(&params.0) && params.1 == 0,
        "about 700 value parameters and no domain network: {params:?}"
    );
    for p in [png.clone(), dir.path().join("demo-queries.png")] {
        let img = image::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(img.width() >= 512 && img.height() >= 512, "{}", p.display());
    }
    // What the demo reports: the picture against the exact analytic scene.
    let camera = demo_camera(128, 128);
    let settings = RenderSettings::default();
    let frame = CpuRenderer::new()
        .render(&file.scene, &camera, &settings)
        .expect("render");
    let exact: Scene = exact_tangle();
    let truth = CpuRenderer::new()
        .render(&exact, &camera, &settings)
        .expect("render");
    let agree = frame.hit_agreement(&truth);
    assert!(
        agree > 0.98,
        "hit mask agrees on {:.2} % of pixels",
        100.0 * agree
    );
}
