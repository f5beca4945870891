//! `nif bench`: every mode, every backend asked for, N cameras on a Fibonacci sphere; a table
//! and JSON with queries per pixel, reduction against baseline, queries per second, median frame
//! time, device, achieved GFLOP/s and its fraction of the device's measured peak.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use nif_core::Camera;
use nif_render::bench::{BenchReport, bench};
use nif_render::frame::step_cap_warning;
use nif_render::{BackendChoice, BackendKind, MarchMode, RenderSettings, create_renderer};

use crate::args::{SceneArgs, check_outputs, ensure_parent, parse_size};

/// Arguments of `nif bench`.
#[derive(Args, Debug)]
pub(crate) struct BenchArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Cameras on a Fibonacci sphere around the scene (the paper's benchmark uses 200).
    #[arg(long, default_value_t = 200)]
    cameras: usize,
    /// Camera distance from the centre, in bounding-sphere radii.
    #[arg(long, default_value_t = nif_core::camera::DEFAULT_DISTANCE)]
    distance: f32,
    /// Frame size.
    #[arg(long, default_value = "800x800", value_parser = parse_size, value_name = "WxH")]
    size: (u32, u32),
    /// Modes to measure, comma-separated.
    #[arg(
        long,
        default_value = "baseline,adaptive,lod,combined",
        value_delimiter = ','
    )]
    modes: Vec<String>,
    /// Backends to measure, comma-separated (cpu, wgpu, cuda, auto).
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    backends: Vec<String>,
    /// Passes of the level-of-detail cascade.
    #[arg(long, default_value_t = 4)]
    lod_levels: u32,
    /// The wall rescue of the cascade's hand-down (`nif render --help`; false: off, to
    /// measure what it saves).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    wall_rescue: bool,
    /// The inside skip (`nif render --help`; false: off, to measure what it saves).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    inside_skip: bool,
    /// The box clip (`nif render --help`: all, shown or off, to measure what it saves).
    #[arg(long, default_value = "all", value_parser = crate::args::parse_box_clip)]
    box_clip: nif_render::settings::BoxClip,
    /// Write every report as JSON here.
    #[arg(long, value_name = "JSON")]
    json: Option<PathBuf>,
}

pub(crate) fn run(a: &BenchArgs) -> Result<()> {
    if a.cameras == 0 {
        bail!("--cameras must be at least 1");
    }
    let modes: Vec<MarchMode> = a
        .modes
        .iter()
        .map(|m| m.parse())
        .collect::<Result<_, _>>()?;
    // Every backend name and the output, before any frame is measured.
    let choices: Vec<BackendChoice> = a
        .backends
        .iter()
        .map(|b| b.parse())
        .collect::<Result<_, _>>()?;
    if let Some(p) = &a.json {
        check_outputs(&a.scene.inputs(), &[("--json", p.as_path())])?;
    }
    let scene = a.scene.load()?;
    if !scene.iso_in_range() {
        eprintln!(
            "warning: isovalue {} lies outside the data range [{}, {}]: every ray misses, so \
             every frame measures only empty space",
            scene.iso, scene.norm.vmin, scene.norm.vmax
        );
    }
    let (w, h) = a.size;
    let cameras = Camera::fibonacci(a.cameras, a.distance, w, h);
    let settings = RenderSettings {
        lod_levels: a.lod_levels,
        wall_rescue: a.wall_rescue,
        inside_skip: a.inside_skip,
        box_clip: a.box_clip,
        ..RenderSettings::default()
    };
    let mut reports = Vec::new();
    for (b, &choice) in a.backends.iter().zip(&choices) {
        let (mut renderer, note) = match create_renderer(choice) {
            Ok(c) => (c.renderer, c.reason),
            Err(e) if a.backends.len() > 1 => {
                eprintln!("skipping backend {b}: {e}");
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        eprintln!(
            "{note} on {}: {} cameras at {w}×{h}",
            renderer.device(),
            a.cameras
        );
        let report = bench(renderer.as_mut(), &scene, &cameras, &modes, &settings)
            .with_context(|| format!("benchmarking the {} backend", renderer.kind().name()))?;
        print_table(&report);
        for m in &report.modes {
            let cap = settings.max_steps_for(&scene);
            if let Some(w) = step_cap_warning(m.capped, m.pixels, cap, m.mode) {
                eprintln!("warning: {}: {w}", report.backend);
            }
        }
        reports.push(report);
    }
    if let Some(p) = &a.json {
        nif_core::files::write_atomically(
            &ensure_parent(p)?,
            serde_json::to_string_pretty(&reports)?.as_bytes(),
        )
        .with_context(|| format!("writing {}", p.display()))?;
    }
    if reports.is_empty() {
        bail!("no backend could be benchmarked");
    }
    let _ = BackendKind::Cpu;
    Ok(())
}

fn print_table(r: &BenchReport) {
    println!(
        "\n{} — {} ({}×{}, {} cameras)",
        r.backend, r.device, r.width, r.height, r.cameras
    );
    if let Some(p) = r.peak_gflops {
        println!("measured peak: {p:.1} GFLOP/s");
    }
    println!(
        "{:<9} {:>12} {:>10} {:>14} {:>12} {:>9} {:>9} {:>8}",
        "mode", "queries/px", "reduction", "queries/s", "median ms", "FPS", "GFLOP/s", "of peak"
    );
    for m in &r.modes {
        let of_peak = m
            .fraction_of_peak
            .map_or_else(|| "—".to_string(), |f| format!("{:.1}%", 100.0 * f));
        println!(
            "{:<9} {:>12.2} {:>9.1}% {:>14.3e} {:>12.2} {:>9.2} {:>9.2} {:>8}",
            m.mode.name(),
            m.queries_per_pixel,
            100.0 * m.reduction_vs_baseline,
            m.queries_per_second,
            1e3 * m.median_frame_seconds,
            1.0 / m.median_frame_seconds.max(1e-12),
            m.gflops,
            of_peak
        );
    }
}
