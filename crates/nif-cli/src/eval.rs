//! `nif eval`: how good a `.nif` file is against the dataset it came from — value accuracy,
//! domain accuracy, and images against a ground-truth render.
//!
//! Ground truth: a structured grid is the trilinear interpolant of its samples inside its box,
//! marched by the renderer contract at δ/4 in fixed steps; unstructured data is the isosurface of
//! its cells (marching tetrahedra at the scene's isovalue) ray-traced through a BVH. Both are in
//! the scene's normalised space, from the same Fibonacci-sphere cameras as the compressed scene.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use nif_core::{AnalyticSdf, Camera, Scene, Vec3};
use nif_eval::{
    EvalOptions, ImageMetrics, MeshTracer, TrilinearGrid, color_psnr, compare_frames, evaluate,
    march_reference, reference_isosurface, scene_domain_metrics, soup_to_mesh, true_boundary,
};
use nif_render::cpu::CpuRenderer;
use nif_render::march::MarchParams;
use nif_render::output::write_png;
use nif_render::{Frame, MarchMode, RenderSettings, Renderer};
use nif_train::readers::{ReadOptions, read, read_obj};
use serde_json::{Value, json};

use crate::args::{ensure_parent, load_file, parse_size};

/// Arguments of `nif eval`.
#[derive(Args, Debug)]
pub(crate) struct EvalArgs {
    /// The compressed scene (.nif).
    input: PathBuf,
    /// The dataset it was compressed from (.vti, .vtu, .vtk, .npy).
    #[arg(long)]
    source: PathBuf,
    /// Point array of the source (default: the field recorded in the .nif file).
    #[arg(long)]
    field: Option<String>,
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
    /// Lattice points per axis for the domain IoU and the level set of the Chamfer distance.
    #[arg(long, default_value_t = 64)]
    grid: usize,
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
}

fn parse_mode(s: &str) -> Result<MarchMode, String> {
    s.parse().map_err(|e: nif_render::Error| e.to_string())
}

#[expect(
    clippy::large_enum_variant,
    reason = "one value per run, never stored in bulk"
)]
/// The ground truth a scene is compared with.
enum Reference {
    /// Trilinear grid, marched finely.
    Grid {
        tri: TrilinearGrid,
        domain: AnalyticSdf,
    },
    /// Isosurface mesh of the cells, traced.
    Mesh(MeshTracer),
}

impl Reference {
    fn name(&self) -> &'static str {
        match self {
            Self::Grid { .. } => "trilinear-march",
            Self::Mesh(_) => "isosurface-mesh",
        }
    }

    fn render(&self, scene: &Scene, camera: &Camera) -> Result<Frame> {
        match self {
            Self::Mesh(m) => Ok(m.render(camera)?),
            Self::Grid { tri, domain } => {
                let mut params =
                    MarchParams::new(scene, &RenderSettings::mode(MarchMode::Baseline))?;
                params.delta = scene.step_delta / 4.0;
                params.epsilon = params.delta;
                params.kappa = 1.0;
                params.adaptive = false;
                params.max_steps = (2.0 / params.delta).ceil().min(4.0e6) as u32 + 1024;
                let norm = scene.norm;
                Ok(march_reference(
                    camera,
                    &params,
                    |p: Vec3| domain.eval(norm.to_world(p)) / norm.radius,
                    |p: Vec3| norm.value(tri.sample(norm.to_world(p))),
                )?)
            }
        }
    }
}

fn reference(scene: &Scene, ds: &nif_train::Dataset) -> Result<Reference> {
    if ds.grid.is_some() {
        let tri = TrilinearGrid::new(ds)?;
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &ds.points {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let centre = std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]));
        let half_extents =
            std::array::from_fn(|a| (0.5 * (hi[a] - lo[a])).max(1e-6 * scene.norm.radius));
        return Ok(Reference::Grid {
            tri,
            domain: AnalyticSdf::Box {
                centre,
                half_extents,
            },
        });
    }
    let soup: Vec<[[f32; 3]; 3]> = reference_isosurface(ds, scene.iso)?
        .iter()
        .map(|t| t.map(|v| scene.norm.to_normalised(Vec3::from(v)).to_array()))
        .collect();
    let mesh = soup_to_mesh(&soup);
    Ok(Reference::Mesh(MeshTracer::new(
        &mesh.vertices,
        &mesh.triangles,
    )?))
}

/// Image metrics of one mode over every camera.
#[derive(Default)]
struct ModeTotals {
    iou: f64,
    depth_sum: f64,
    both: u64,
    mse: f64,
    queries: u64,
    pixels: u64,
    seconds: Vec<f64>,
}

impl ModeTotals {
    fn add(&mut self, m: &ImageMetrics, f: &Frame) {
        self.iou += m.image_iou;
        if let Some(d) = m.depth_error {
            self.depth_sum += d * m.both_hit as f64;
            self.both += m.both_hit;
        }
        self.mse += m.color_mse;
        self.queries += f.stats.sdf_queries + f.stats.value_queries;
        self.pixels += f.stats.pixels;
        self.seconds.push(f.stats.seconds);
    }

    fn json(&self, mode: MarchMode, cameras: usize) -> Value {
        let n = cameras.max(1) as f64;
        let mut s = self.seconds.clone();
        s.sort_by(f64::total_cmp);
        let median = if s.is_empty() { 0.0 } else { s[s.len() / 2] };
        json!({
            "mode": mode.name(),
            "image_iou": self.iou / n,
            "depth_error": (self.both > 0).then(|| self.depth_sum / self.both as f64),
            "color_psnr": color_psnr(self.mse / n),
            "queries_per_pixel": self.queries as f64 / self.pixels.max(1) as f64,
            "frame_seconds": median,
        })
    }
}

pub(crate) fn run(a: &EvalArgs) -> Result<()> {
    let started = Instant::now();
    let file = load_file(&a.input)?;
    let scene = file.scene.clone();
    let field = a.field.clone().or_else(|| {
        file.meta
            .provenance
            .get("field")
            .and_then(Value::as_str)
            .map(str::to_string)
    });
    let is_obj = a
        .source
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    // A surface (OBJ) is its own boundary; its value field is the scene's analytic one, so the
    // value metrics are those of the field at the surface's vertices against itself.
    let (ds, obj) = if is_obj {
        let mesh = read_obj(&a.source)
            .with_context(|| format!("reading the source {}", a.source.display()))?;
        let values = mesh
            .vertices
            .iter()
            .map(|v| {
                let p = scene.norm.to_normalised(Vec3::from(*v));
                scene.norm.value_to_data(scene.value_at(p))
            })
            .collect();
        let ds = nif_train::Dataset {
            points: mesh.vertices.clone(),
            values,
            source: a.source.clone(),
            field: "surface".into(),
            ..Default::default()
        };
        (ds, Some(mesh))
    } else {
        let ds = read(&a.source, &ReadOptions { field, raw: None })
            .with_context(|| format!("reading the source {}", a.source.display()))?;
        (ds, None)
    };
    if a.modes.is_empty() {
        bail!("--modes needs at least one mode");
    }
    let opts = EvalOptions {
        seed: a.seed,
        grid: a.grid,
        ..EvalOptions::default()
    };
    let mut fm = evaluate(&scene, &ds, &opts)?;
    if let Some(mesh) = &obj {
        let d = scene_domain_metrics(&scene, mesh, &opts)?;
        fm.sign_accuracy = d.sign_accuracy;
        fm.sign_accuracy_near = d.sign_accuracy_near;
        fm.sign_accuracy_uniform = d.sign_accuracy_uniform;
        fm.iou = d.iou;
        fm.chamfer = d.chamfer;
        fm.boundary = "obj".into();
    }
    let mut out = serde_json::to_value(&fm)?;
    let o = out.as_object_mut().context("metrics are an object")?;
    o.insert("method".into(), "nif".into());
    o.insert("source".into(), a.source.display().to_string().into());
    o.insert("file".into(), a.input.display().to_string().into());
    for key in ["ratio", "byte_ratio", "file_bytes", "parameters"] {
        o.insert(
            key.into(),
            file.meta.metrics.get(key).cloned().unwrap_or(Value::Null),
        );
    }
    o.insert("cameras".into(), a.cameras.into());
    o.insert("width".into(), a.size.0.into());
    o.insert("height".into(), a.size.1.into());
    let mut notes: Vec<String> = Vec::new();
    if obj.is_some() {
        notes.push(
            "the source is a surface: its value field is the scene's analytic one (value \
             metrics are exact by construction), the domain is measured against the OBJ"
                .into(),
        );
    }
    let cams = Camera::fibonacci(
        a.cameras,
        nif_core::camera::DEFAULT_DISTANCE,
        a.size.0,
        a.size.1,
    );
    let mut modes_json = Vec::new();
    let (mut image_iou, mut depth_error, mut cpsnr) = (Value::Null, Value::Null, Value::Null);
    let mut ref_name = "none";
    if a.cameras > 0 {
        match reference(&scene, &ds) {
            Err(e) => notes.push(format!("no ground-truth render: {e:#}")),
            Ok(r) => {
                ref_name = r.name();
                let refs: Vec<Frame> = cams
                    .iter()
                    .map(|c| r.render(&scene, c))
                    .collect::<Result<_>>()?;
                let mut cpu = CpuRenderer::new();
                for (k, &mode) in a.modes.iter().enumerate() {
                    let mut t = ModeTotals::default();
                    for (i, (c, rf)) in cams.iter().zip(&refs).enumerate() {
                        let f = cpu.render(&scene, c, &RenderSettings::mode(mode))?;
                        t.add(&compare_frames(&f, rf)?, &f);
                        if let Some(dir) = &a.save_renders {
                            save(dir, &format!("camera{i}-{}.png", mode.name()), &f)?;
                            if k == 0 {
                                save(dir, &format!("camera{i}-reference.png"), rf)?;
                            }
                        }
                    }
                    let j = t.json(mode, cams.len());
                    if k == 0 {
                        image_iou = j["image_iou"].clone();
                        depth_error = j["depth_error"].clone();
                        cpsnr = j["color_psnr"].clone();
                    }
                    modes_json.push(j);
                }
            }
        }
    }
    o.insert("image_iou".into(), image_iou);
    o.insert("depth_error".into(), depth_error);
    o.insert("color_psnr".into(), cpsnr);
    o.insert("mode".into(), a.modes[0].name().into());
    o.insert("reference".into(), ref_name.into());
    o.insert("modes".into(), Value::Array(modes_json));
    let mut baseline_table = None;
    if a.domain_baselines {
        let boundary = match obj {
            Some(m) => Some(m),
            None => true_boundary(&ds)?.map(|(m, _)| m),
        };
        match boundary {
            None => {
                notes
                    .push("no domain baselines: the source has no boundary (a point cloud)".into());
                o.insert("domain_baselines".into(), Value::Array(Vec::new()));
            }
            Some(b) => {
                let (rows, table) = crate::domain_eval::run(
                    &scene,
                    &b,
                    file.meta.precision,
                    &opts,
                    &cams,
                    a.modes[0],
                )?;
                o.insert("domain_baselines".into(), rows);
                baseline_table = Some(table);
            }
        }
    }
    o.insert("notes".into(), notes.clone().into());
    o.insert("seconds".into(), started.elapsed().as_secs_f64().into());
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    for n in &notes {
        eprintln!("note: {n}");
    }
    let f = |k: &str| match &out[k] {
        Value::Number(n) => format!("{:.4}", n.as_f64().unwrap_or(f64::NAN)),
        Value::Null => "n/a".into(),
        v => v.to_string(),
    };
    println!(
        "{} against {} ({} samples, boundary: {}):",
        a.input.display(),
        a.source.display(),
        fm.samples,
        fm.boundary
    );
    println!(
        "  value:  psnr_db {}  max_abs_error {}  mean_abs_error {}",
        f("psnr_db"),
        f("max_abs_error"),
        f("mean_abs_error")
    );
    println!(
        "  domain: sign_accuracy {}  iou {}  chamfer {} (units of r)",
        f("sign_accuracy"),
        f("iou"),
        f("chamfer")
    );
    println!(
        "  images ({} cameras, {}×{}, {} vs {ref_name}): image_iou {}  depth_error {}  color_psnr {} dB",
        a.cameras,
        a.size.0,
        a.size.1,
        a.modes[0].name(),
        f("image_iou"),
        f("depth_error"),
        f("color_psnr")
    );
    if let Some(t) = baseline_table {
        print!("{t}");
    }
    Ok(())
}

fn save(dir: &Path, name: &str, f: &Frame) -> Result<()> {
    let p = ensure_parent(&dir.join(name))?;
    write_png(&p, f.width, f.height, &f.color).with_context(|| format!("writing {}", p.display()))
}
