//! `nif chart`: the paper's charts from JSON files (plotters, PNG or SVG by the output's
//! extension), and the step heat maps of Fig. 9.
//!
//! - `nif chart psnr FILES… -o psnr.png -o psnr.svg`: PSNR against compression ratio, one
//!   series per method. Each file is a `nif compress --json` summary or a `nif eval --json`
//!   report (method `nif`, or `--label`), or baseline rows: one object or an array of objects
//!   `{"method": "SZ3", "ratio": 200, "psnr_db": 61.2}` (`nif baselines --json` writes such an
//!   array; rows with an `error` are skipped with a note). `--x byte-ratio` plots against the
//!   rows' `byte_ratio` (source bytes over stored bytes) instead of γ, the axis on which methods
//!   that store their numbers differently (f16, quantised) compare at equal bytes.
//! - `nif chart cost FILES… -o cost.png`: queries per pixel (left) and median frame time (right)
//!   against image error, one series per marching mode, one point per file (per ratio). Each file
//!   is a `nif eval --json --modes baseline,adaptive,lod,combined` report, whose `modes` entries
//!   hold `mode`, `queries_per_pixel`, `frame_seconds`, `image_iou`, `depth_error` and
//!   `color_psnr`; a `nif bench` report is accepted where its mode entries also carry the image
//!   error (`median_frame_seconds` stands in for `frame_seconds`). `--error iou` (default) plots
//!   1 − image_iou, `--error depth` the depth error, `--error psnr` the colour PSNR.
//! - `nif chart heatmap --scene tangle|FILE -o fig9.png`: steps per pixel of the `baseline` and
//!   `combined` modes side by side (CPU backend), on one shared colour scale, each with its
//!   colour bar. Counts are those of the final pass (the cascade's coarse passes are in the
//!   totals of `nif render --stats-json`).
//!
//! Text (axis labels, legend) needs a TrueType font: DejaVu Sans from Debian's
//! `fonts-dejavu-core` (`/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf`, or `NIF_FONT`). Without
//! one the charts are drawn without any text, and a note says so.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use crate::args::{CameraArgs, SceneArgs, ensure_parent};
use nif_render::cpu::CpuRenderer;
use nif_render::output::{heatmap_rgba, write_png};
use nif_render::{MarchMode, RenderSettings, Renderer};

/// Arguments of `nif chart`.
#[derive(Args, Debug)]
pub(crate) struct ChartArgs {
    #[command(subcommand)]
    chart: Chart,
}

#[derive(Subcommand, Debug)]
enum Chart {
    /// PSNR against compression ratio for every method (compress/eval JSON, baseline rows).
    Psnr(PsnrArgs),
    /// Queries per pixel and frame time against image error, per mode and ratio (eval JSON).
    Cost(CostArgs),
    /// Step heat maps of the baseline and combined modes side by side (the paper's Fig. 9).
    Heatmap(HeatmapArgs),
}

/// Arguments of `nif chart psnr`.
#[derive(Args, Debug)]
struct PsnrArgs {
    /// JSON files: `nif compress --json` or `nif eval --json` output, or baseline rows
    /// `{"method", "ratio", "psnr_db"}` (one object or an array).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Method name for nif's own files (default `nif`).
    #[arg(long, default_value = "nif")]
    label: String,
    /// Output files; `.svg` writes SVG, anything else PNG. Repeat for both.
    #[arg(short, long, required = true)]
    output: Vec<PathBuf>,
    /// Chart size in pixels.
    #[arg(long, default_value = "800x600", value_parser = crate::args::parse_size, value_name = "WxH")]
    size: (u32, u32),
    /// The x axis: `gamma` (γ, samples per f32 parameter; the rows' `ratio`) or `byte-ratio`
    /// (source bytes over stored bytes; the rows' `byte_ratio`).
    #[arg(long, default_value = "gamma", value_parser = ["gamma", "byte-ratio"])]
    x: String,
}

/// Arguments of `nif chart cost`.
#[derive(Args, Debug)]
struct CostArgs {
    /// `nif eval --json --modes …` reports, one per ratio.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Image error on the x axis: iou (1 − image IoU), depth (mean depth error) or psnr (colour
    /// PSNR, dB).
    #[arg(long, default_value = "iou")]
    error: String,
    /// Output files; `.svg` writes SVG, anything else PNG. Repeat for both.
    #[arg(short, long, required = true)]
    output: Vec<PathBuf>,
    /// Chart size in pixels.
    #[arg(long, default_value = "1200x500", value_parser = crate::args::parse_size, value_name = "WxH")]
    size: (u32, u32),
}

/// Arguments of `nif chart heatmap`.
#[derive(Args, Debug)]
struct HeatmapArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    camera: CameraArgs,
    /// Output PNG.
    #[arg(short, long, default_value = "fig9.png")]
    output: PathBuf,
}

pub(crate) fn run(a: &ChartArgs) -> Result<()> {
    match &a.chart {
        Chart::Psnr(p) => psnr(p),
        Chart::Cost(c) => cost(c),
        Chart::Heatmap(h) => heatmap(h),
    }
}

/// A series keeps its colour from chart to chart: the known methods and modes have their own,
/// anything else takes the next after them by position.
fn series_colour(name: &str, position: usize) -> usize {
    const KNOWN: [&str; 9] = [
        "nif", "SZ3", "ZFP", "SPERR", "TTHRESH", "baseline", "adaptive", "lod", "combined",
    ];
    KNOWN
        .iter()
        .position(|k| *k == name)
        .unwrap_or(KNOWN.len() + position)
}

fn read_json(p: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))
}

fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64).filter(|x| x.is_finite())
}

/// Registers DejaVu Sans as plotters' sans-serif font; false when no font file is found.
fn fonts() -> bool {
    static OK: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *OK.get_or_init(|| {
        let path = std::env::var_os("NIF_FONT")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"));
        let Ok(bytes) = std::fs::read(&path) else {
            eprintln!("note: no font at {} (install fonts-dejavu-core or set NIF_FONT): the chart has no text", path.display());
            return false;
        };
        // plotters keeps fonts for the life of the process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
    })
}

fn pe<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing the chart: {e:?}")
}

/// Series name → points, each series sorted by x.
type Series = BTreeMap<String, Vec<(f64, f64)>>;

fn extent(series: &Series, axis: usize) -> (f64, f64) {
    let v = series
        .values()
        .flatten()
        .map(|p| if axis == 0 { p.0 } else { p.1 });
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let pad = ((hi - lo) * 0.08).max(hi.abs().max(1e-3) * 0.05);
    (lo - pad, hi + pad)
}

/// One scatter-and-line chart of `series` into `area`.
fn plot<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &Series,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    log_x: bool,
) -> Result<()> {
    let text = fonts();
    let (x0, x1) = extent(series, 0);
    let (y0, y1) = extent(series, 1);
    let mut b = ChartBuilder::on(area);
    b.margin(15);
    if text {
        b.caption(title, ("sans-serif", 22))
            .x_label_area_size(45)
            .y_label_area_size(60);
    }
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            if text {
                chart
                    .configure_mesh()
                    .x_desc(x_desc)
                    .y_desc(y_desc)
                    .draw()
                    .map_err(pe)?;
            }
            for (i, (name, pts)) in series.iter().enumerate() {
                let color = Palette99::pick(series_colour(name, i)).to_rgba();
                let line = chart
                    .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                    .map_err(pe)?;
                if text {
                    line.label(name.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                }
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
                    .map_err(pe)?;
            }
            if text {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .draw()
                    .map_err(pe)?;
            }
        }};
    }
    if log_x {
        let x0 = series
            .values()
            .flatten()
            .map(|p| p.0)
            .fold(f64::INFINITY, f64::min)
            / 1.3;
        let x1 = series.values().flatten().map(|p| p.0).fold(0.0, f64::max) * 1.3;
        body!(
            b.build_cartesian_2d((x0.max(1e-9)..x1.max(1e-8)).log_scale(), y0..y1)
                .map_err(pe)?
        );
    } else {
        body!(b.build_cartesian_2d(x0..x1, y0..y1).map_err(pe)?);
    }
    Ok(())
}

/// Baseline rows and nif reports as (method, x, psnr), x read from `key` (`ratio` or
/// `byte_ratio`).
fn psnr_rows(v: &Value, label: &str, key: &str, file: &Path) -> Result<Vec<(String, f64, f64)>> {
    let rows: Vec<&Value> = match v {
        Value::Array(a) => a.iter().collect(),
        Value::Object(o) => match o.get("rows") {
            Some(Value::Array(a)) => a.iter().collect(),
            _ => vec![v],
        },
        _ => bail!("{}: expected a JSON object or array", file.display()),
    };
    let mut out = Vec::new();
    for r in rows {
        // A baseline that could not reach a ratio (`nif baselines`) has a reason, no point.
        if let Some(e) = r.get("error").and_then(Value::as_str) {
            eprintln!(
                "{}: skipping {} at ratio {}: {e}",
                file.display(),
                r.get("method").and_then(Value::as_str).unwrap_or("?"),
                r.get("ratio_target").unwrap_or(&Value::Null)
            );
            continue;
        }
        let (Some(ratio), Some(p)) = (num(r, key), num(r, "psnr_db")) else {
            bail!(
                "{}: a row lacks a numeric \"{key}\" or \"psnr_db\": {r}",
                file.display()
            );
        };
        let method = match r.get("method").and_then(Value::as_str) {
            Some(m) if m != "nif" => m.to_string(),
            _ => label.to_string(),
        };
        out.push((method, ratio, p));
    }
    Ok(out)
}

fn psnr(a: &PsnrArgs) -> Result<()> {
    let (key, x_desc) = match a.x.as_str() {
        "byte-ratio" => ("byte_ratio", "byte ratio (source bytes per stored byte)"),
        _ => ("ratio", "compression ratio (samples per parameter)"),
    };
    let mut series = Series::new();
    for f in &a.files {
        for (m, r, p) in psnr_rows(&read_json(f)?, &a.label, key, f)? {
            series.entry(m).or_default().push((r, p));
        }
    }
    for pts in series.values_mut() {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    write_charts(&a.output, a.size, &PsnrChart { series, x_desc })
}

/// A chart that draws itself on any plotters backend.
trait Figure {
    /// Draws the chart on `root`, already filled white.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Writes `chart` at `size` into every output: SVG for a `.svg` file, PNG for anything else.
fn write_charts(outputs: &[PathBuf], size: (u32, u32), chart: &impl Figure) -> Result<()> {
    for out in outputs {
        let out = ensure_parent(out)?;
        if is_svg(&out) {
            draw_on(SVGBackend::new(&out, size).into_drawing_area(), chart)?;
        } else {
            draw_on(BitMapBackend::new(&out, size).into_drawing_area(), chart)?;
        }
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// Fills `root` white, draws `chart` on it and writes it out.
fn draw_on<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, chart: &impl Figure) -> Result<()> {
    root.fill(&WHITE).map_err(pe)?;
    chart.draw(&root)?;
    root.present().map_err(pe)
}

/// `nif chart psnr`: PSNR against the x axis, one series per method.
struct PsnrChart<'a> {
    series: Series,
    x_desc: &'a str,
}

impl Figure for PsnrChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        plot(
            root,
            &self.series,
            "PSNR against compression ratio",
            self.x_desc,
            "PSNR (dB)",
            true,
        )
    }
}

/// `nif chart cost`: queries per pixel (left half) and frame time (right half) against the
/// image error, one series per mode.
struct CostChart<'a> {
    queries: Series,
    millis: Series,
    x_desc: &'a str,
    width: u32,
}

impl Figure for CostChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let (l, r) = root.split_horizontally((self.width / 2) as i32);
        plot(
            &l,
            &self.queries,
            "queries per pixel",
            self.x_desc,
            "queries per pixel",
            false,
        )?;
        plot(
            &r,
            &self.millis,
            "frame time",
            self.x_desc,
            "median frame time (ms)",
            false,
        )
    }
}

fn is_svg(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("svg"))
}

fn cost(a: &CostArgs) -> Result<()> {
    let error = |m: &Value| -> Option<f64> {
        match a.error.as_str() {
            "iou" => num(m, "image_iou").map(|v| 1.0 - v),
            "depth" => num(m, "depth_error"),
            _ => num(m, "color_psnr"),
        }
    };
    if !["iou", "depth", "psnr"].contains(&a.error.as_str()) {
        bail!("--error {:?}: expected iou, depth or psnr", a.error);
    }
    // Per mode: (ratio, error, queries per pixel, frame ms).
    let mut rows: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
    for f in &a.files {
        let v = read_json(f)?;
        let ratio = num(&v, "ratio").unwrap_or(0.0);
        let Some(modes) = v.get("modes").and_then(Value::as_array) else {
            bail!(
                "{}: no \"modes\" array (write it with `nif eval --json --modes …`)",
                f.display()
            );
        };
        for m in modes {
            let name = m
                .get("mode")
                .and_then(Value::as_str)
                .unwrap_or("?")
                .to_string();
            let secs = num(m, "frame_seconds").or_else(|| num(m, "median_frame_seconds"));
            match (error(m), num(m, "queries_per_pixel"), secs) {
                (Some(e), Some(q), Some(s)) => {
                    rows.entry(name).or_default().push((ratio, e, q, 1e3 * s))
                }
                _ => bail!(
                    "{}: mode {name} lacks queries_per_pixel, frame_seconds or the image error ({}); \
                     `nif eval --json --modes …` writes all three",
                    f.display(),
                    a.error
                ),
            }
        }
    }
    let mut qpp = Series::new();
    let mut ms = Series::new();
    for (mode, mut r) in rows {
        r.sort_by(|a, b| a.0.total_cmp(&b.0));
        qpp.insert(mode.clone(), r.iter().map(|p| (p.1, p.2)).collect());
        ms.insert(mode, r.iter().map(|p| (p.1, p.3)).collect());
    }
    let x_desc = match a.error.as_str() {
        "iou" => "image error (1 - hit-mask IoU)",
        "depth" => "mean depth error (units of r)",
        _ => "colour PSNR (dB)",
    };
    let chart = CostChart {
        queries: qpp,
        millis: ms,
        x_desc,
        width: a.size.0,
    };
    write_charts(&a.output, a.size, &chart)
}

fn heatmap(a: &HeatmapArgs) -> Result<()> {
    let scene = a.scene.load()?;
    let camera = a.camera.camera()?;
    let mut cpu = CpuRenderer::new();
    let base = cpu.render(&scene, &camera, &RenderSettings::mode(MarchMode::Baseline))?;
    let comb = cpu.render(&scene, &camera, &RenderSettings::mode(MarchMode::Combined))?;
    let max = base
        .steps
        .iter()
        .chain(&comb.steps)
        .copied()
        .max()
        .unwrap_or(1)
        .max(1);
    let (w, h) = (camera.width, camera.height);
    let (l, lw, lh, _) = heatmap_rgba(&base.steps, w, h, Some(max))?;
    let (r, rw, rh, _) = heatmap_rgba(&comb.steps, w, h, Some(max))?;
    let gap = 12u32;
    let (ow, oh) = (lw + gap + rw, lh.max(rh));
    let mut px = vec![[255u8; 4]; (ow * oh) as usize];
    for (img, iw, ih, x0) in [(&l, lw, lh, 0), (&r, rw, rh, lw + gap)] {
        for y in 0..ih {
            for x in 0..iw {
                px[(y * ow + x0 + x) as usize] = img[(y * iw + x) as usize];
            }
        }
    }
    write_png(&ensure_parent(&a.output)?, ow, oh, &px)?;
    println!(
        "wrote {}: baseline (left) {:.1} steps/pixel, combined (right) {:.1} steps/pixel over all passes; scale 0..{max}",
        a.output.display(),
        base.stats.steps_per_pixel(),
        comb.stats.steps_per_pixel()
    );
    Ok(())
}
