//! `nif chart`: the paper's charts from JSON files (plotters; PNG or SVG by the output's
//! extension, `.png` or `.svg` in either case, any other refused before any work), and the step
//! heat maps of Fig. 9 (PNG only).
//!
//! - `nif chart psnr FILES… -o psnr.png -o psnr.svg`: PSNR against compression ratio, one
//!   series per method. Each file is a `nif compress --json` summary or a `nif eval --json`
//!   report (method `nif`, or `--label`), or baseline rows: one object or an array of objects
//!   `{"method": "SZ3", "ratio": 200, "psnr_db": 61.2}` (`nif baselines --json` writes such an
//!   array; rows with an `error` are skipped with a note). `--x byte-ratio` plots against the
//!   rows' `byte_ratio` (source bytes over stored bytes) instead of γ, the axis on which methods
//!   that store their numbers differently (f16, quantised) compare at equal bytes. The x axis is
//!   logarithmic: rows at x ≤ 0 are skipped with a note, and an axis of more than
//!   [`MAX_DECADES`] decades is refused.
//! - `nif chart cost FILES… -o cost.png`: queries per pixel (left) and median frame time (right)
//!   against image error, one series per marching mode, one point per file (per ratio). Each file
//!   is a `nif eval --json --modes baseline,adaptive,lod,combined` report, whose `modes` entries
//!   hold `mode`, `queries_per_pixel`, `frame_seconds`, `image_iou`, `depth_error` and
//!   `color_psnr`; a `nif bench` report is accepted where its mode entries also carry the image
//!   error (`median_frame_seconds` stands in for `frame_seconds`). `--error iou` (default) plots
//!   1 − image_iou, `--error depth` the depth error, `--error psnr` the colour PSNR. A report
//!   with no modes (`nif eval --cameras 0`) is refused.
//! - `nif chart heatmap --scene tangle|FILE -o fig9.png`: queries per pixel of the `baseline` and
//!   `combined` modes side by side (CPU backend), on one shared colour scale, each with its
//!   colour bar. Counts are those of the final pass (the cascade's coarse passes are in the
//!   totals of `nif render --stats-json`). The output must be a `.png`: the maps are raster
//!   images, so `.svg` is refused.
//!
//! No output may be one of the inputs (`--scene`, the JSON files) or another output: such a run
//! is refused before any work, as `nif render` refuses it. Every chart is drawn in memory and
//! written atomically, like every other output of nif. Values no chart can draw (beyond
//! ±[`LIMIT`], or a log axis of more than [`MAX_DECADES`] decades) are refused with the file that
//! holds them.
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

use crate::args::{CameraArgs, SceneArgs, check_outputs, ensure_parent};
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
    /// `{"method", "ratio", "psnr_db"}` (one object or an array). The x axis is logarithmic:
    /// rows at x ≤ 0 are skipped with a note.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Method name for nif's own files (default `nif`).
    #[arg(long, default_value = "nif")]
    label: String,
    /// Output files: `.png` writes PNG, `.svg` writes SVG (either case); any other extension is
    /// refused. Repeat for both.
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
    /// Output files: `.png` writes PNG, `.svg` writes SVG (either case); any other extension is
    /// refused. Repeat for both.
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
    /// Output PNG; it must end in `.png` (either case): the heat maps are raster images, so
    /// `.svg` and any other extension are refused.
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

/// A plotters error as a sentence: its own words for the layout errors, the Display of the
/// backend's (never plotters' Debug dump).
fn pe<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    match e {
        DrawingAreaErrorKind::BackendError(b) => anyhow!("drawing the chart failed: {b}"),
        DrawingAreaErrorKind::SharingError => {
            anyhow!("drawing the chart failed: its drawing area was in use twice")
        }
        DrawingAreaErrorKind::LayoutError => {
            anyhow!("drawing the chart failed: it does not fit its size (try a larger --size)")
        }
    }
}

/// The largest magnitude a chart draws, and 1/LIMIT the smallest value on a log axis: beyond
/// them plotters' tick arithmetic overflows, asserts or never ends.
const LIMIT: f64 = 1e100;

/// The most decades a logarithmic axis spans (its ticks are one per decade or coarser).
const MAX_DECADES: f64 = 30.0;

/// A point as read: its series, its coordinates and the file it came from.
struct Row<'a> {
    series: String,
    x: f64,
    y: f64,
    file: &'a Path,
}

/// An axis: its name in messages (the JSON key it reads) and whether it is logarithmic.
#[derive(Clone, Copy)]
struct Axis<'a> {
    name: &'a str,
    log: bool,
}

/// Series name → points, in the order they are drawn.
type Series = BTreeMap<String, Vec<(f64, f64)>>;

/// A chart's points, ready to draw: every one finite (and positive on a log axis), no series
/// empty, and both ranges finite, non-empty and within what plotters draws.
struct Points {
    series: Series,
    x: (f64, f64),
    y: (f64, f64),
}

/// `files`, each once in the order first seen, for messages.
fn file_list<'a>(files: impl IntoIterator<Item = &'a Path>) -> String {
    let mut seen: Vec<&Path> = Vec::new();
    for f in files {
        if !seen.contains(&f) {
            seen.push(f);
        }
    }
    seen.iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl Points {
    /// Checks `rows` (in the order drawn within each series): a point an axis cannot show
    /// (not finite, or not positive on a log axis) is skipped with a note; a chart with nothing
    /// left, or with a range no chart can draw, is an error that names the files.
    fn new(rows: Vec<Row<'_>>, x: Axis<'_>, y: Axis<'_>) -> Result<Self> {
        if rows.is_empty() {
            bail!("no rows to plot");
        }
        let files = file_list(rows.iter().map(|r| r.file));
        let mut kept = Vec::with_capacity(rows.len());
        for r in rows {
            let why = [(x, r.x), (y, r.y)].into_iter().find_map(|(a, v)| {
                if !v.is_finite() {
                    Some(format!("{} is not a finite number", a.name))
                } else if a.log && v <= 0.0 {
                    Some(format!(
                        "{} {v} is not positive, and its axis is logarithmic",
                        a.name
                    ))
                } else {
                    None
                }
            });
            match why {
                Some(why) => eprintln!(
                    "note: {}: skipping {} at {} {}, {} {}: {why}",
                    r.file.display(),
                    r.series,
                    x.name,
                    r.x,
                    y.name,
                    r.y
                ),
                None => kept.push(r),
            }
        }
        if kept.is_empty() {
            bail!("{files}: nothing left to plot: every point was skipped (see the notes above)");
        }
        let x_range = range(&kept, x, |r| r.x)?;
        let y_range = range(&kept, y, |r| r.y)?;
        let mut series = Series::new();
        for r in kept {
            series.entry(r.series).or_default().push((r.x, r.y));
        }
        Ok(Self {
            series,
            x: x_range,
            y: y_range,
        })
    }
}

/// The drawn range of axis `a` over `rows` (non-empty, each value finite and, on a log axis,
/// positive), read by `v`: padded, finite and non-empty; or an error naming the file that holds
/// a value no chart can draw.
fn range(rows: &[Row<'_>], a: Axis<'_>, v: impl Fn(&Row<'_>) -> f64) -> Result<(f64, f64)> {
    let (Some(lo), Some(hi)) = (
        rows.iter().min_by(|p, q| v(p).total_cmp(&v(q))),
        rows.iter().max_by(|p, q| v(p).total_cmp(&v(q))),
    ) else {
        bail!("no rows to plot");
    };
    let (vlo, vhi) = (v(lo), v(hi));
    if a.log {
        let decades = vhi.log10() - vlo.log10();
        if decades > MAX_DECADES {
            bail!(
                "{}: the {} axis would span {decades:.0} decades ({vlo:e} to {vhi:e}), more than \
                 the {MAX_DECADES} a logarithmic axis draws: drop the outlying rows",
                file_list([lo.file, hi.file]),
                a.name
            );
        }
    }
    for r in [lo, hi] {
        let val = v(r);
        if val.abs() > LIMIT {
            bail!(
                "{}: {}: {} {val:e} is beyond what a chart can draw (magnitudes up to {LIMIT:e})",
                r.file.display(),
                r.series,
                a.name
            );
        }
        if a.log && val < 1.0 / LIMIT {
            bail!(
                "{}: {}: {} {val:e} is too small for a logarithmic axis (down to {:e})",
                r.file.display(),
                r.series,
                a.name,
                1.0 / LIMIT
            );
        }
    }
    let (lo, hi) = if a.log {
        (vlo / 1.3, vhi * 1.3)
    } else {
        let pad = ((vhi - vlo) * 0.08).max(vhi.abs().max(1e-3) * 0.05);
        (vlo - pad, vhi + pad)
    };
    if !(lo.is_finite() && hi.is_finite() && lo < hi && (hi - lo).is_finite()) {
        bail!(
            "{}: the {} axis has no drawable range ({lo:e} to {hi:e})",
            file_list(rows.iter().map(|r| r.file)),
            a.name
        );
    }
    Ok((lo, hi))
}

/// One scatter-and-line chart of `points` into `area`, logarithmic in x where `log_x`.
fn plot<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    points: &Points,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    log_x: bool,
) -> Result<()> {
    let text = fonts();
    let ((x0, x1), (y0, y1)) = (points.x, points.y);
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
            for (i, (name, pts)) in points.series.iter().enumerate() {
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
        body!(
            b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)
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
    let inputs: Vec<(&str, &Path)> = a.files.iter().map(|f| ("file", f.as_path())).collect();
    let outputs = checked_outputs(&a.output, &inputs, &[Format::Png, Format::Svg])?;
    let (key, x_desc) = match a.x.as_str() {
        "byte-ratio" => ("byte_ratio", "byte ratio (source bytes per stored byte)"),
        _ => ("ratio", "compression ratio (samples per parameter)"),
    };
    let mut rows = Vec::new();
    for f in &a.files {
        let found = psnr_rows(&read_json(f)?, &a.label, key, f)?;
        if found.is_empty() && a.files.len() > 1 {
            eprintln!("note: {}: no rows to plot", f.display());
        }
        rows.extend(found.into_iter().map(|(series, x, y)| Row {
            series,
            x,
            y,
            file: f,
        }));
    }
    if rows.is_empty() {
        bail!(
            "{}: no rows to plot (expected rows {{\"method\", \"{key}\", \"psnr_db\"}}, or \
             `nif compress --json` / `nif eval --json` output)",
            file_list(a.files.iter().map(PathBuf::as_path))
        );
    }
    rows.sort_by(|p, q| p.x.total_cmp(&q.x));
    let points = Points::new(
        rows,
        Axis {
            name: key,
            log: true,
        },
        Axis {
            name: "psnr_db",
            log: false,
        },
    )?;
    write_charts(&outputs, a.size, &PsnrChart { points, x_desc })
}

/// What a chart is written as, by its output's extension.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Format {
    Png,
    Svg,
}

impl Format {
    fn extension(self) -> &'static str {
        match self {
            Format::Png => ".png",
            Format::Svg => ".svg",
        }
    }
}

/// The format of the output `path` (`--output`) among `allowed`, by its extension in either
/// case; any other extension, or none, is refused with the ones that would do.
fn output_format(path: &Path, allowed: &[Format]) -> Result<Format> {
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
    let found = match ext.as_deref().map(str::to_ascii_lowercase).as_deref() {
        Some("png") => Some(Format::Png),
        Some("svg") => Some(Format::Svg),
        _ => None,
    };
    if let Some(f) = found.filter(|f| allowed.contains(f)) {
        return Ok(f);
    }
    let want = allowed
        .iter()
        .map(|f| f.extension())
        .collect::<Vec<_>>()
        .join(" or ");
    match (found, ext) {
        (Some(Format::Svg), _) => bail!(
            "--output {}: the heat maps are raster images and are written as PNG only: use {want}",
            path.display()
        ),
        (_, Some(e)) => bail!(
            "--output {}: unsupported output extension \".{e}\": use {want}",
            path.display()
        ),
        (_, None) => bail!(
            "--output {}: no output extension: use {want}",
            path.display()
        ),
    }
}

/// Checks the outputs before any work, as `nif render` does: none is one of the `inputs` or
/// another output, and each has an extension among `allowed`. Their formats.
fn checked_outputs(
    outputs: &[PathBuf],
    inputs: &[(&str, &Path)],
    allowed: &[Format],
) -> Result<Vec<(PathBuf, Format)>> {
    let flagged: Vec<(&str, &Path)> = outputs.iter().map(|o| ("--output", o.as_path())).collect();
    check_outputs(inputs, &flagged)?;
    outputs
        .iter()
        .map(|o| Ok((o.clone(), output_format(o, allowed)?)))
        .collect()
}

/// A chart that draws itself on any plotters backend.
trait Figure {
    /// Draws the chart on `root`, already filled white.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Writes `chart` at `size` into every output, each in its format: drawn in memory, then
/// written atomically (a failed chart leaves no file, an old one stays whole).
fn write_charts(
    outputs: &[(PathBuf, Format)],
    size: (u32, u32),
    chart: &impl Figure,
) -> Result<()> {
    for (out, format) in outputs {
        let out = ensure_parent(out)?;
        match format {
            Format::Svg => {
                let mut svg = String::new();
                draw_on(
                    SVGBackend::with_string(&mut svg, size).into_drawing_area(),
                    chart,
                )?;
                nif_core::files::write_atomically(&out, svg.as_bytes())
                    .with_context(|| format!("writing {}", out.display()))?;
            }
            Format::Png => {
                let (w, h) = size;
                let mut rgb = vec![255u8; 3 * w as usize * h as usize];
                draw_on(
                    BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area(),
                    chart,
                )?;
                let rgba: Vec<[u8; 4]> = rgb
                    .chunks_exact(3)
                    .map(|p| [p[0], p[1], p[2], 255])
                    .collect();
                write_png(&out, w, h, &rgba)?;
            }
        }
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// Fills `root` white, draws `chart` on it and finishes it.
fn draw_on<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, chart: &impl Figure) -> Result<()> {
    root.fill(&WHITE).map_err(pe)?;
    chart.draw(&root)?;
    root.present().map_err(pe)
}

/// `nif chart psnr`: PSNR against the x axis, one series per method.
struct PsnrChart<'a> {
    points: Points,
    x_desc: &'a str,
}

impl Figure for PsnrChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        plot(
            root,
            &self.points,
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
    queries: Points,
    millis: Points,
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

/// Why a `nif eval` report `v` has no modes, from its `cameras` and `notes`.
fn no_modes(v: &Value, file: &Path) -> anyhow::Error {
    let cameras = v.get("cameras").and_then(Value::as_u64);
    let note = v
        .get("notes")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(Value::as_str)
        .find(|n| n.contains("ground-truth"));
    match (cameras, note) {
        (Some(c), Some(note)) if c > 0 => anyhow!(
            "{}: no modes to chart (\"modes\" is empty: {note}); the cost chart needs the images \
             of a source with a ground truth",
            file.display()
        ),
        _ => anyhow!(
            "{}: no modes to chart (\"modes\" is empty: eval was run with --cameras 0?); rerun \
             nif eval with --cameras N",
            file.display()
        ),
    }
}

fn cost(a: &CostArgs) -> Result<()> {
    if !["iou", "depth", "psnr"].contains(&a.error.as_str()) {
        bail!("--error {:?}: expected iou, depth or psnr", a.error);
    }
    let inputs: Vec<(&str, &Path)> = a.files.iter().map(|f| ("file", f.as_path())).collect();
    let outputs = checked_outputs(&a.output, &inputs, &[Format::Png, Format::Svg])?;
    let (error_key, x_desc) = match a.error.as_str() {
        "iou" => ("1 - image_iou", "image error (1 - hit-mask IoU)"),
        "depth" => ("depth_error", "mean depth error (units of r)"),
        _ => ("color_psnr", "colour PSNR (dB)"),
    };
    let error = |m: &Value| -> Option<f64> {
        match a.error.as_str() {
            "iou" => num(m, "image_iou").map(|v| 1.0 - v),
            "depth" => num(m, "depth_error"),
            _ => num(m, "color_psnr"),
        }
    };
    // Per mode: (ratio, error, queries per pixel, frame ms, file).
    type CostRow<'a> = (f64, f64, f64, f64, &'a Path);
    let mut rows: BTreeMap<String, Vec<CostRow<'_>>> = BTreeMap::new();
    for f in &a.files {
        let v = read_json(f)?;
        let ratio = num(&v, "ratio").unwrap_or(0.0);
        let Some(modes) = v.get("modes").and_then(Value::as_array) else {
            bail!(
                "{}: no \"modes\" array (write it with `nif eval --json --modes …`)",
                f.display()
            );
        };
        if modes.is_empty() {
            return Err(no_modes(&v, f));
        }
        for m in modes {
            let name = m
                .get("mode")
                .and_then(Value::as_str)
                .unwrap_or("?")
                .to_string();
            let secs = num(m, "frame_seconds").or_else(|| num(m, "median_frame_seconds"));
            match (error(m), num(m, "queries_per_pixel"), secs) {
                (Some(e), Some(q), Some(s)) => {
                    rows.entry(name)
                        .or_default()
                        .push((ratio, e, q, 1e3 * s, f.as_path()))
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
    let mut qpp = Vec::new();
    let mut ms = Vec::new();
    for (mode, mut r) in rows {
        r.sort_by(|p, q| p.0.total_cmp(&q.0));
        for &(_, e, q, t, file) in &r {
            let row = |y| Row {
                series: mode.clone(),
                x: e,
                y,
                file,
            };
            qpp.push(row(q));
            ms.push(row(t));
        }
    }
    let x = Axis {
        name: error_key,
        log: false,
    };
    let y = |name| Axis { name, log: false };
    let chart = CostChart {
        queries: Points::new(qpp, x, y("queries_per_pixel"))?,
        millis: Points::new(ms, x, y("frame_seconds"))?,
        x_desc,
        width: a.size.0,
    };
    write_charts(&outputs, a.size, &chart)
}

fn heatmap(a: &HeatmapArgs) -> Result<()> {
    let inputs = a.scene.inputs();
    checked_outputs(std::slice::from_ref(&a.output), &inputs, &[Format::Png])?;
    let scene = a.scene.load()?;
    let camera = a.camera.camera()?;
    let mut cpu = CpuRenderer::new();
    let base = cpu.render(&scene, &camera, &RenderSettings::mode(MarchMode::Baseline))?;
    let comb = cpu.render(&scene, &camera, &RenderSettings::mode(MarchMode::Combined))?;
    let (bq, cq) = (base.queries(), comb.queries());
    let max = bq.iter().chain(&cq).copied().max().unwrap_or(1).max(1);
    let (w, h) = (camera.width, camera.height);
    let (l, lw, lh, _) = heatmap_rgba(&bq, w, h, Some(max))?;
    let (r, rw, rh, _) = heatmap_rgba(&cq, w, h, Some(max))?;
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
