//! `nif eval`: how good a `.nif` file is against the dataset it came from — value accuracy,
//! domain accuracy, and images against a ground-truth render. The measuring is
//! [`nif_eval::evaluate_file`]; this module parses the arguments and prints the report.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use nif_eval::{DomainBaselineRow, EvalOptions, EvalReport, OUTSIDE_TOLERANCE, ReportOptions};
use nif_render::{BackendChoice, MarchMode};

use crate::args::{load_file, parse_backend, parse_size};

/// Arguments of `nif eval`.
#[derive(Args, Debug)]
pub(crate) struct EvalArgs {
    /// The compressed scene (.nif).
    input: PathBuf,
    /// The dataset it was compressed from (.vti, .vtu, .vts, .vtr, .vtk, .npy, .raw/.bin, or the
    /// .obj of a surface-only file).
    #[arg(long)]
    source: PathBuf,
    /// Point array of the source (default: the field recorded in the .nif file).
    #[arg(long)]
    field: Option<String>,
    /// The layout of a raw source (default: the one recorded in the .nif file, which `nif
    /// compress` keeps for a raw input).
    #[command(flatten)]
    raw: crate::args::RawArgs,
    /// Print the metrics as one JSON object (keys psnr_db, max_abs_error, mean_abs_error,
    /// sign_accuracy, iou, chamfer, image_iou, depth_error, color_psnr, modes, …).
    #[arg(long)]
    json: bool,
    /// Cameras on a Fibonacci sphere for the image metrics (0: no images).
    #[arg(long, default_value_t = 4)]
    cameras: usize,
    /// Image size of each camera.
    #[arg(long, default_value = "128x128", value_parser = parse_size, value_name = "WxH")]
    size: (u32, u32),
    /// Marching modes to render (comma-separated); the first gives the top-level image metrics,
    /// each gets its own entry in `modes` (queries per pixel, frame time, image error).
    #[arg(long, default_value = "combined", value_delimiter = ',', value_parser = parse_mode)]
    modes: Vec<MarchMode>,
    /// Lattice points per axis for the domain IoU and the level set of the Chamfer distance
    /// (2–256).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u16).range(2..=256))]
    grid: u16,
    /// Seed of the sample points.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write each camera's render and ground truth as PNGs into this folder.
    #[arg(long, value_name = "DIR")]
    save_renders: Option<PathBuf>,
    /// Also measure the domain against its baselines at equal bytes (the exact boundary mesh,
    /// the boundary decimated to the domain's bytes, the bounding sphere): sign accuracy, IoU,
    /// Chamfer, and pixels the isosurface shows outside the true domain (`domain_baselines` in
    /// the JSON).
    #[arg(long)]
    domain_baselines: bool,
    /// Backend that renders the images (cpu, the reference, by default; wgpu, cuda or auto).
    #[arg(long, default_value = "cpu", value_parser = parse_backend)]
    backend: BackendChoice,
}

fn parse_mode(s: &str) -> Result<MarchMode, String> {
    s.parse().map_err(|e: nif_render::Error| e.to_string())
}

pub(crate) fn run(a: &EvalArgs) -> Result<()> {
    let file = load_file(&a.input)?;
    if !a.source.exists() {
        bail!("--source {}: no such file", a.source.display());
    }
    if a.modes.is_empty() {
        bail!("--modes needs at least one mode");
    }
    let opts = ReportOptions {
        sampling: EvalOptions {
            seed: a.seed,
            grid: usize::from(a.grid),
            ..EvalOptions::default()
        },
        field: a.field.clone(),
        raw: a.raw.layout()?,
        cameras: a.cameras,
        width: a.size.0,
        height: a.size.1,
        modes: a.modes.clone(),
        domain_baselines: a.domain_baselines,
        save_renders: a.save_renders.clone(),
        backend: a.backend,
    };
    let report = nif_eval::evaluate_file(&file, &a.input, &a.source, &opts)?;
    if a.json {
        // Through a `Value`, whose keys are sorted: the order `nif eval --json` has always had.
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::to_value(&report)?)?
        );
        return Ok(());
    }
    print_text(&report);
    Ok(())
}

/// A metric with 4 decimals, `n/a` where there is none (or it is not finite).
fn metric(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.4}"),
        _ => "n/a".into(),
    }
}

fn print_text(r: &EvalReport) {
    // The report's notes include the step-cap warnings of its modes: printed as warnings.
    let warnings: Vec<String> = r
        .modes
        .iter()
        .filter_map(|m| m.step_cap_warning())
        .collect();
    for n in &r.notes {
        let kind = if warnings.contains(n) {
            "warning"
        } else {
            "note"
        };
        eprintln!("{kind}: {n}");
    }
    let fm = &r.field;
    println!(
        "{} against {} ({} samples, boundary: {}):",
        r.file, r.source, fm.samples, fm.boundary
    );
    println!(
        "  value:  psnr_db {}  max_abs_error {}  mean_abs_error {} (errors in normalised units: \
         the range maps to [-1, 1])",
        metric(Some(fm.psnr_db)),
        metric(Some(fm.max_abs_error)),
        metric(Some(fm.mean_abs_error))
    );
    println!(
        "  domain: sign_accuracy {}  iou {}  chamfer {} (units of r)",
        metric(fm.domain.sign_accuracy),
        metric(fm.domain.iou),
        metric(fm.domain.chamfer)
    );
    println!(
        "  images ({} cameras, {}×{}, {} vs {}): image_iou {}  depth_error {}  color_psnr {} dB",
        r.cameras,
        r.width,
        r.height,
        r.mode.name(),
        r.reference,
        metric(r.image_iou),
        metric(r.depth_error),
        metric(r.color_psnr)
    );
    // No table for a source with no boundary: its note says why.
    if let Some(rows) = r.domain_baselines.as_ref().filter(|rows| !rows.is_empty()) {
        print!("{}", domain_table(rows, r.cameras, r.mode));
    }
}

/// The domain baselines as a readable table.
fn domain_table(rows: &[DomainBaselineRow], cameras: usize, mode: MarchMode) -> String {
    let mut table = format!(
        "  domain baselines ({cameras} cameras, {} march, artefact = hit > {OUTSIDE_TOLERANCE} r \
         outside):\n  \
         {:<16} {:>8} {:>7} {:>8} {:>8} {:>8} {:>6} {:>8} {:>7} {:>8} {:>8}\n",
        mode.name(),
        "domain",
        "bytes",
        "tris",
        "sign",
        "near",
        "uniform",
        "IoU",
        "chamfer",
        "hits",
        "outside",
        "missing",
    );
    let f = |v: Option<f64>, d: usize| v.map_or_else(|| "n/a".into(), |x| format!("{x:.d$}"));
    let n = |v: Option<u64>| v.map_or_else(|| "n/a".into(), |x| x.to_string());
    for row in rows {
        let m = &row.metrics;
        let d = &m.domain;
        table.push_str(&format!(
            "  {:<16} {:>8} {:>7} {:>8} {:>8} {:>8} {:>6} {:>8} {:>7} {:>8} {:>8}\n",
            m.name,
            m.bytes,
            m.triangles.map_or_else(|| "-".into(), |t| t.to_string()),
            f(d.sign_accuracy, 4),
            f(d.sign_accuracy_near, 4),
            f(d.sign_accuracy_uniform, 4),
            f(d.iou, 3),
            f(d.chamfer, 4),
            n(row.hit_pixels),
            n(row.outside_pixels),
            n(row.missing_pixels),
        ));
        if let Some(note) = &m.note {
            table.push_str(&format!("    ({}: {note})\n", m.name));
        }
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_eval::{BaselineMetrics, DomainMetrics};

    /// A rendered row: `hits` pixels, `outside` of them artefacts, none missing.
    fn rendered(metrics: BaselineMetrics, hits: u64, outside: u64) -> DomainBaselineRow {
        DomainBaselineRow {
            metrics,
            rendered: true,
            hit_pixels: Some(hits),
            outside_pixels: Some(outside),
            missing_pixels: Some(0),
            ..Default::default()
        }
    }

    #[test]
    fn the_domain_table_names_every_row_and_its_artefacts() {
        let rows = [
            rendered(
                BaselineMetrics {
                    name: "exact-mesh".into(),
                    bytes: 240,
                    triangles: Some(12),
                    domain: DomainMetrics {
                        sign_accuracy: Some(1.0),
                        ..Default::default()
                    },
                    ..Default::default()
                },
                900,
                0,
            ),
            DomainBaselineRow {
                metrics: BaselineMetrics {
                    name: "decimated-mesh".into(),
                    bytes: 24,
                    note: Some("cannot fit".into()),
                    ..Default::default()
                },
                ..Default::default()
            },
            rendered(
                BaselineMetrics {
                    name: "bounding-sphere".into(),
                    bytes: 16,
                    ..Default::default()
                },
                1200,
                300,
            ),
        ];
        let table = domain_table(&rows, 2, MarchMode::Adaptive);
        assert!(
            table.contains("bounding-sphere") && table.contains("outside"),
            "{table}"
        );
        assert!(
            table.starts_with(
                "  domain baselines (2 cameras, adaptive march, artefact = hit > 0.001 r outside):\n"
            ),
            "{table}"
        );
        assert!(table.contains("(decimated-mesh: cannot fit)"), "{table}");
        let sphere = table
            .lines()
            .find(|l| l.contains("bounding-sphere"))
            .unwrap();
        assert!(sphere.trim_end().ends_with("300        0"), "{table}");
    }
}
