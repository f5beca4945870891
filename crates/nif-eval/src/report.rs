//! The whole of `nif eval` as one function: a `.nif` file against the dataset it came from —
//! value accuracy, domain accuracy, images against a ground-truth render ([`GroundTruth`]) for
//! every marching mode asked for, and optionally the domain baselines — as one [`EvalReport`],
//! whose JSON is what `nif eval --json` prints.
//!
//! A source that is an OBJ surface is its own boundary; its value field is the scene's analytic
//! one, so the value metrics are those of the field at the surface's vertices against itself.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nif_core::weights::NifFile;
use nif_core::{Camera, Scene, Vec3};
use nif_render::output::write_png;
use nif_render::{BackendChoice, BackendKind, Frame, MarchMode, RenderSettings, create_renderer};
use nif_train::readers::{RawType, ReadOptions, read, read_obj};
use nif_train::{Dataset, TriMesh};
use serde::Serialize;
use serde_json::Value;

use crate::domain_baselines::scene_domain_metrics;
use crate::domain_images::{DomainBaselineRow, domain_baseline_rows};
use crate::ground_truth::GroundTruth;
use crate::mesh_tracer::{ImageMetrics, color_psnr, compare_frames};
use crate::metrics::{EvalOptions, FieldMetrics, evaluate, true_boundary};
use crate::{Error, Result};

/// What [`evaluate_file`] measures, beyond the sample points of [`EvalOptions`]. The defaults
/// are `nif eval`'s.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportOptions {
    /// Sample points of the field and domain metrics.
    pub sampling: EvalOptions,
    /// Point array of the source (`None`: the field recorded in the file's provenance).
    pub field: Option<String>,
    /// Grid dimensions and sample type of a headerless raw source (`None`: the layout recorded
    /// in the file's provenance, which `nif compress` keeps for a raw source).
    pub raw: Option<([usize; 3], RawType)>,
    /// Cameras on a Fibonacci sphere for the image metrics (0: no images).
    pub cameras: usize,
    /// Width of each camera's image, pixels.
    pub width: u32,
    /// Height of each camera's image, pixels.
    pub height: u32,
    /// Marching modes to render (at least one); the first gives the top-level image metrics.
    pub modes: Vec<MarchMode>,
    /// Also measure the domain against its baselines at equal bytes.
    pub domain_baselines: bool,
    /// Also write each camera's render and ground truth as PNGs into this folder.
    pub save_renders: Option<PathBuf>,
    /// The backend that renders the scene's images (the CPU reference by default).
    pub backend: BackendChoice,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            sampling: EvalOptions::default(),
            field: None,
            raw: None,
            cameras: 4,
            width: 128,
            height: 128,
            modes: vec![MarchMode::Combined],
            domain_baselines: false,
            save_renders: None,
            backend: BackendChoice::Only(BackendKind::Cpu),
        }
    }
}

/// The image metrics of one marching mode over every camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ModeMetrics {
    /// The mode.
    pub mode: MarchMode,
    /// Hit-mask IoU against the ground truth, mean over the cameras.
    pub image_iou: f64,
    /// Mean |depth error| over the pixels both hit, every camera together (`None` if none).
    pub depth_error: Option<f64>,
    /// PSNR of the mean colour error over the cameras, dB.
    pub color_psnr: f64,
    /// SDF and value queries per pixel.
    pub queries_per_pixel: f64,
    /// Median frame time, seconds.
    pub frame_seconds: f64,
    /// Final pixels whose ray stopped at the step cap, every camera together
    /// ([`nif_render::FrameStats::capped`]).
    pub capped: u64,
    /// Final pixels, every camera together.
    pub pixels: u64,
    /// The step cap of these renders: steps a ray per pass.
    pub max_steps: u32,
}

impl ModeMetrics {
    /// The warning for this mode's rays stopped at the step cap
    /// ([`nif_render::frame::step_cap_warning`]), `None` when none was.
    pub fn step_cap_warning(&self) -> Option<String> {
        nif_render::frame::step_cap_warning(self.capped, self.pixels, self.max_steps, self.mode)
    }
}

/// Everything `nif eval` measures. Serialised, it is the JSON object `nif eval --json` prints.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalReport {
    /// Value and domain metrics against the source.
    #[serde(flatten)]
    pub field: FieldMetrics,
    /// `nif`: the method, as in the baseline compressors' rows.
    pub method: String,
    /// The source, as given.
    pub source: String,
    /// The `.nif` file, as given.
    pub file: String,
    /// The ratio γ recorded in the file's metrics.
    pub ratio: Option<f64>,
    /// The source's bytes (recorded in the file's metrics) over the file's; for files older than
    /// that record, the byte ratio they recorded.
    pub byte_ratio: Option<f64>,
    /// The file's length, bytes.
    pub file_bytes: Option<u64>,
    /// The parameter count recorded in the file's metrics.
    pub parameters: Option<u64>,
    /// Cameras of the image metrics.
    pub cameras: usize,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The first mode's [`ModeMetrics::image_iou`] (`None` without images).
    pub image_iou: Option<f64>,
    /// The first mode's [`ModeMetrics::depth_error`].
    pub depth_error: Option<f64>,
    /// The first mode's [`ModeMetrics::color_psnr`].
    pub color_psnr: Option<f64>,
    /// The first mode, whose metrics are the top-level ones.
    pub mode: MarchMode,
    /// The ground truth ([`GroundTruth::name`]), or `none`.
    pub reference: String,
    /// Every mode's image metrics, in the order asked for.
    pub modes: Vec<ModeMetrics>,
    /// The domain baselines, when asked for (empty for a source with no boundary).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub domain_baselines: Option<Vec<DomainBaselineRow>>,
    /// What was left out or approximated, and why.
    pub notes: Vec<String>,
    /// Seconds the evaluation took.
    pub seconds: f64,
}

/// The image metrics of one mode summed over the cameras.
#[derive(Default)]
struct ModeTotals {
    iou: f64,
    depth_sum: f64,
    both: u64,
    mse: f64,
    queries: u64,
    pixels: u64,
    capped: u64,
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
        self.capped += f.stats.capped;
        self.seconds.push(f.stats.seconds);
    }

    fn metrics(&self, mode: MarchMode, cameras: usize, max_steps: u32) -> ModeMetrics {
        let n = cameras.max(1) as f64;
        let mut s = self.seconds.clone();
        s.sort_by(f64::total_cmp);
        let median = if s.is_empty() { 0.0 } else { s[s.len() / 2] };
        ModeMetrics {
            mode,
            image_iou: self.iou / n,
            depth_error: (self.both > 0).then(|| self.depth_sum / self.both as f64),
            color_psnr: color_psnr(self.mse / n),
            queries_per_pixel: self.queries as f64 / self.pixels.max(1) as f64,
            frame_seconds: median,
            capped: self.capped,
            pixels: self.pixels,
            max_steps,
        }
    }
}

/// The raw layout a file's provenance records (`"raw": {"dims": [x, y, z], "dtype": "f32"}`,
/// written by `nif compress` for a headerless source); `None` if it records none or one that
/// does not parse.
fn recorded_raw(provenance: &Value) -> Option<([usize; 3], RawType)> {
    let raw = provenance.get("raw")?;
    let dims: [usize; 3] = serde_json::from_value(raw.get("dims")?.clone()).ok()?;
    let dtype = raw.get("dtype")?.as_str()?.parse().ok()?;
    dims.iter().all(|&d| d > 0).then_some((dims, dtype))
}

/// Reads the source: a dataset, or an OBJ surface with the scene's values at its vertices (and
/// the surface itself, its boundary).
fn read_source(
    file: &NifFile,
    source: &Path,
    field: Option<String>,
    raw: Option<([usize; 3], RawType)>,
) -> Result<(Dataset, Option<TriMesh>)> {
    let scene = &file.scene;
    let is_obj = source
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    let failed = |e| Error::Source {
        path: source.to_path_buf(),
        source: e,
    };
    if is_obj {
        // A surface holds no values: only a file whose values are analytic (what `nif compress`
        // makes of an .obj) has value metrics to report against one.
        if matches!(scene.value, nif_core::ValueField::Net(_)) {
            let from = file
                .meta
                .provenance
                .get("source")
                .and_then(Value::as_str)
                .map_or_else(String::new, |s| format!(" (compressed from {s})"));
            return Err(Error::BadInput(format!(
                "{}: a surface holds no values, and this file's values are a trained network\
                 {from}: evaluate it against the dataset it was compressed from",
                source.display()
            )));
        }
        let mesh = read_obj(source).map_err(failed)?;
        let values = mesh
            .vertices
            .iter()
            .map(|v| {
                let p = scene.norm.to_normalised(Vec3::from(*v));
                scene.norm.value_to_data(scene.value_at(p))
            })
            .collect();
        let ds = Dataset {
            points: mesh.vertices.clone(),
            values,
            source: source.to_path_buf(),
            field: "surface".into(),
            ..Default::default()
        };
        return Ok((ds, Some(mesh)));
    }
    let field = field.or_else(|| {
        file.meta
            .provenance
            .get("field")
            .and_then(Value::as_str)
            .map(str::to_string)
    });
    let raw = raw.or_else(|| recorded_raw(&file.meta.provenance));
    let ds = read(source, &ReadOptions { field, raw }).map_err(failed)?;
    Ok((ds, None))
}

/// Writes one frame as a PNG into `dir`.
fn save(dir: &Path, name: &str, f: &Frame) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| Error::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join(name);
    write_png(&path, f.width, f.height, &f.color).map_err(|source| Error::Write { path, source })
}

/// The image metrics of every mode against `truth`, and the PNGs of `save_renders`.
fn image_metrics(
    scene: &Scene,
    truth: &GroundTruth,
    cameras: &[Camera],
    opts: &ReportOptions,
) -> Result<Vec<ModeMetrics>> {
    let refs: Vec<Frame> = cameras
        .iter()
        .map(|c| truth.render(scene, c))
        .collect::<Result<_>>()?;
    let mut renderer = create_renderer(opts.backend)?.renderer;
    let mut out = Vec::new();
    for (k, &mode) in opts.modes.iter().enumerate() {
        let mut t = ModeTotals::default();
        for (i, (c, rf)) in cameras.iter().zip(&refs).enumerate() {
            let f = renderer.render(scene, c, &RenderSettings::mode(mode))?;
            t.add(&compare_frames(&f, rf)?, &f);
            if let Some(dir) = &opts.save_renders {
                save(dir, &format!("camera{i}-{}.png", mode.name()), &f)?;
                if k == 0 {
                    save(dir, &format!("camera{i}-reference.png"), rf)?;
                }
            }
        }
        let max_steps = RenderSettings::mode(mode).max_steps_for(scene);
        out.push(t.metrics(mode, cameras.len(), max_steps));
    }
    Ok(out)
}

/// Measures `file` (read from `file_path`, named in the report) against the dataset at
/// `source` (`.vti`, `.vtu`, `.vtk`, `.npy`, or the `.obj` a surface was compressed from).
///
/// A ground truth that cannot be built (a point cloud has no cells) is a note in the report,
/// not an error; so is a source with no boundary when the domain baselines are asked for.
///
/// # Errors
/// [`Error::BadInput`] without a marching mode; [`Error::Source`] for a source that cannot be
/// read; the metrics' errors ([`evaluate`]); a render that fails; a PNG that cannot be written.
pub fn evaluate_file(
    file: &NifFile,
    file_path: &Path,
    source: &Path,
    opts: &ReportOptions,
) -> Result<EvalReport> {
    let started = Instant::now();
    let scene = &file.scene;
    let (ds, obj) = read_source(file, source, opts.field.clone(), opts.raw)?;
    let Some(&first_mode) = opts.modes.first() else {
        return Err(Error::BadInput(
            "at least one marching mode is needed".into(),
        ));
    };
    let mut field = evaluate(scene, &ds, &opts.sampling)?;
    let mut notes: Vec<String> = Vec::new();
    if let Some(mesh) = &obj {
        field.domain = scene_domain_metrics(scene, mesh, &opts.sampling)?;
        field.boundary = "obj".into();
        notes.push(
            "the source is a surface: its value field is the scene's analytic one (value \
             metrics are exact by construction), the domain is measured against the OBJ"
                .into(),
        );
    }
    let recorded = |key: &str| file.meta.metrics.get(key);
    // Another dataset than the file's own gives numbers that mean nothing: say so.
    let provenance = |key: &str| file.meta.provenance.get(key);
    if let (None, Some(n)) = (&obj, provenance("samples").and_then(Value::as_u64))
        && n != ds.values.len() as u64
    {
        let from = |key: &str| provenance(key).and_then(Value::as_str);
        notes.push(format!(
            "the file was compressed from {n} samples ({}, field {}); this source has {}: is it \
             the same dataset?",
            from("source").unwrap_or("its source"),
            from("field").unwrap_or("?"),
            ds.values.len()
        ));
    }
    // The file's size is its length on disk (or, for a file not read from disk, what it
    // serialises to); the byte ratio divides the source's recorded bytes by it. Files written
    // before the source's bytes were stored recorded their own size and ratio instead.
    let file_bytes = match std::fs::metadata(file_path) {
        Ok(m) if m.is_file() => Some(m.len()),
        _ => file.to_bytes().ok().map(|b| b.len() as u64),
    };
    let byte_ratio = match (recorded("source_bytes").and_then(Value::as_u64), file_bytes) {
        (Some(source), Some(bytes)) if bytes > 0 => Some(source as f64 / bytes as f64),
        _ => recorded("byte_ratio").and_then(Value::as_f64),
    };
    let cameras = Camera::fibonacci(
        opts.cameras,
        nif_core::camera::DEFAULT_DISTANCE,
        opts.width,
        opts.height,
    );
    let mut modes = Vec::new();
    let mut reference = "none";
    if opts.cameras > 0 {
        match GroundTruth::new(scene, &ds) {
            Err(e) => notes.push(format!("no ground-truth render: {e}")),
            Ok(truth) => {
                reference = truth.name();
                modes = image_metrics(scene, &truth, &cameras, opts)?;
                // A step cap that stopped rays is never silent: `nif eval` prints these as
                // warnings.
                notes.extend(modes.iter().filter_map(ModeMetrics::step_cap_warning));
                // IoU 1 with no pixel that both hit: no camera saw the surface in either image.
                if modes
                    .iter()
                    .any(|m| m.image_iou == 1.0 && m.depth_error.is_none())
                {
                    notes.push(
                        "no camera shows the isosurface in the ground truth or the render: the \
                         image IoU of 1 and colour PSNR of 100 dB compare two empty pictures and \
                         say nothing (is the isovalue inside the data's range?)"
                            .into(),
                    );
                }
            }
        }
    }
    let domain_baselines = if opts.domain_baselines {
        let boundary = match obj {
            Some(m) => Some(m),
            None => true_boundary(&ds)?.map(|(m, _)| m),
        };
        Some(match boundary {
            None => {
                notes
                    .push("no domain baselines: the source has no boundary (a point cloud)".into());
                Vec::new()
            }
            Some(b) => domain_baseline_rows(
                scene,
                &b,
                file.tensor_bytes()?.1,
                &opts.sampling,
                &cameras,
                first_mode,
            )?,
        })
    } else {
        None
    };
    let top = modes.first();
    Ok(EvalReport {
        field,
        method: "nif".into(),
        source: source.display().to_string(),
        file: file_path.display().to_string(),
        ratio: recorded("ratio").and_then(Value::as_f64),
        byte_ratio,
        file_bytes,
        parameters: recorded("parameters").and_then(Value::as_u64),
        cameras: opts.cameras,
        width: opts.width,
        height: opts.height,
        image_iou: top.map(|m| m.image_iou),
        depth_error: top.and_then(|m| m.depth_error),
        color_psnr: top.map(|m| m.color_psnr),
        mode: first_mode,
        reference: reference.into(),
        modes,
        domain_baselines,
        notes,
        seconds: started.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::box_mesh;
    use nif_core::weights::Precision;
    use nif_core::{AnalyticSdf, AnalyticValue, DomainSdf, ValueField};

    /// Every key `nif eval --json` has printed since it was written (with `--domain-baselines`).
    const KEYS: [&str; 29] = [
        "boundary",
        "byte_ratio",
        "cameras",
        "chamfer",
        "color_psnr",
        "depth_error",
        "domain_baselines",
        "file",
        "file_bytes",
        "height",
        "image_iou",
        "iou",
        "max_abs_error",
        "mean_abs_error",
        "method",
        "mode",
        "modes",
        "notes",
        "parameters",
        "psnr_db",
        "ratio",
        "reference",
        "samples",
        "seconds",
        "sign_accuracy",
        "sign_accuracy_near",
        "sign_accuracy_uniform",
        "source",
        "width",
    ];

    /// A slab given as an OBJ surface, its scene the tangle in the slab's analytic box: the
    /// values are exact by construction, the domain is measured against the OBJ, there is no
    /// ground-truth render (a surface has no cells), and the domain baselines are the OBJ's.
    #[test]
    fn an_obj_source_is_its_own_boundary() {
        let dir = tempfile::tempdir().unwrap();
        let hi = [0.9f32, 0.9, 0.3];
        let slab = box_mesh([-0.9, -0.9, -0.3], hi);
        let mut obj = String::new();
        for v in &slab.vertices {
            obj += &format!("v {} {} {}\n", v[0], v[1], v[2]);
        }
        for t in &slab.triangles {
            obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        let source = dir.path().join("slab.obj");
        std::fs::write(&source, obj).unwrap();
        let mut scene = Scene::tangle();
        scene.norm.radius = Vec3::from(hi).length();
        scene.value = ValueField::Analytic(AnalyticValue::Tangle);
        scene.domain = DomainSdf::Analytic(AnalyticSdf::Box {
            centre: [0.0; 3],
            half_extents: hi,
        });
        scene.step_delta = 0.01;
        let file = NifFile::new(scene, Precision::F32);
        let opts = ReportOptions {
            sampling: EvalOptions::small(16, 500),
            cameras: 2,
            width: 32,
            height: 32,
            modes: vec![MarchMode::Adaptive],
            domain_baselines: true,
            ..Default::default()
        };
        let r = evaluate_file(&file, Path::new("slab.nif"), &source, &opts).unwrap();
        assert_eq!(r.field.boundary, "obj");
        assert_eq!(r.field.samples, 8);
        assert!(r.field.psnr_db > 100.0, "{r:?}");
        assert!(r.field.domain.sign_accuracy.unwrap() > 0.999, "{r:?}");
        assert_eq!(
            (r.reference.as_str(), r.mode),
            ("none", MarchMode::Adaptive)
        );
        assert!(r.modes.is_empty() && r.image_iou.is_none(), "{r:?}");
        assert!(
            r.notes[0].contains("the source is a surface")
                && r.notes[1].starts_with("no ground-truth render: "),
            "{:?}",
            r.notes
        );
        let rows = r.domain_baselines.as_ref().unwrap();
        let names: Vec<&str> = rows.iter().map(|b| b.metrics.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "exact-mesh",
                "decimated-mesh",
                "bounding-sphere",
                "analytic-box"
            ]
        );
        assert!(
            rows[0].rendered && rows[0].outside_pixels == Some(0),
            "{rows:?}"
        );
        assert_eq!(rows[0].pixels, Some(2 * 32 * 32));
        // The JSON has exactly `nif eval`'s keys, and a file with no metrics gives nulls.
        let v = serde_json::to_value(&r).unwrap();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(keys, KEYS);
        assert!(v["ratio"].is_null() && v["parameters"].is_null(), "{v}");
        assert_eq!(v["mode"], "adaptive");
        assert_eq!(v["domain_baselines"][0]["name"], "exact-mesh");
        // Without `--domain-baselines` the key is absent, not null.
        let opts = ReportOptions {
            domain_baselines: false,
            cameras: 0,
            ..opts
        };
        let r = evaluate_file(&file, Path::new("slab.nif"), &source, &opts).unwrap();
        let v = serde_json::to_value(&r).unwrap();
        assert!(v.get("domain_baselines").is_none(), "{v}");
        assert_eq!(v["notes"].as_array().unwrap().len(), 1, "{v}");
        // A missing source is an error that names it.
        let e = evaluate_file(&file, Path::new("x.nif"), &dir.path().join("no.vti"), &opts)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("reading the source "), "{e}");
    }
}
