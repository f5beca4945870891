//! The whole compression pipeline behind `nif compress` and `nif demo`: read → prepare → choose the
//! domain model the scene needs → sample SDF → train both networks → measure → one [`NifFile`].
//!
//! Model no more than the scene needs: a complete structured grid gets its analytic box and no
//! domain network; an unstructured mesh gets a neural SDF trained on its extracted boundary; a
//! point cloud falls back to the bounding sphere, with a warning.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nif_core::weights::{NifFile, Precision};
use nif_core::{AnalyticSdf, AnalyticValue, DomainNet, DomainSdf, Scene, ValueField, ValueNet};
use serde::Serialize;

use crate::preprocess::{PrepareOptions, Prepared, grid_hexahedra, prepare};
use crate::readers::{ReadOptions, read_obj, read_with_report};
use crate::sdf_sampling::{SdfSampleOptions, SdfSamples, held_out_near_surface, sample_sdf};
use crate::train::{
    Checkpoint, Control, Observer, Progress, Role, TrainConfig, TrainPreset, domain_spec_for,
    sdf_metrics, train_domain, train_value, value_metrics, value_spec_for,
};
use crate::{Dataset, Error, Result, TriMesh};

/// How the domain is represented.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum DomainChoice {
    /// The least model that fits: box for a complete grid, neural SDF for a mesh, sphere for a
    /// point cloud.
    #[default]
    Auto,
    /// The data's axis-aligned bounding box (analytic).
    Box,
    /// The data's minimal bounding sphere (analytic): shows extrapolation outside the domain.
    Sphere,
    /// A neural SDF trained on the boundary extracted from the cells.
    Neural,
    /// A neural SDF trained on this boundary surface.
    Obj(PathBuf),
}

impl std::str::FromStr for DomainChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "auto" => Self::Auto,
            "box" => Self::Box,
            "sphere" => Self::Sphere,
            "neural" => Self::Neural,
            f if f.to_ascii_lowercase().ends_with(".obj") => Self::Obj(PathBuf::from(f)),
            _ => {
                return Err(Error::BadInput(format!(
                    "--domain {s:?}: expected auto, box, sphere, neural or FILE.obj"
                )));
            }
        })
    }
}

/// Everything `nif compress` can be told.
#[derive(Clone, Debug)]
pub struct CompressOptions {
    /// Which field, and raw-file layout.
    pub read: ReadOptions,
    /// NaN / Inf handling.
    pub prepare: PrepareOptions,
    /// Target compression ratio γ of the value network (samples per parameter).
    pub ratio: f64,
    /// Target ratio of the domain network (coordinates per parameter); `None` = `ratio`.
    pub domain_ratio: Option<f64>,
    /// How the domain is represented.
    pub domain: DomainChoice,
    /// Training settings preset.
    pub preset: TrainPreset,
    /// Override: epochs.
    pub epochs: Option<usize>,
    /// Override: optimiser steps.
    pub steps: Option<usize>,
    /// Override: batch size.
    pub batch: Option<usize>,
    /// Override: value network width.
    pub width: Option<usize>,
    /// Override: residual blocks.
    pub blocks: Option<usize>,
    /// Fourier frequencies L of the value network's encoding.
    pub fourier: u32,
    /// Seed of initialisation, shuffling and SDF sampling.
    pub seed: u64,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// SDF training samples.
    pub sdf_samples: usize,
    /// Weight precision in the file.
    pub precision: Precision,
    /// Write a checkpoint next to the output every this many steps.
    pub checkpoint_every: Option<usize>,
    /// Resume from the checkpoints next to the output, if present.
    pub resume: bool,
    /// The output path (for checkpoint names).
    pub output: PathBuf,
}

impl Default for CompressOptions {
    fn default() -> Self {
        Self {
            read: ReadOptions::default(),
            prepare: PrepareOptions::default(),
            ratio: 50.0,
            domain_ratio: None,
            domain: DomainChoice::Auto,
            preset: TrainPreset::Default,
            epochs: None,
            steps: None,
            batch: None,
            width: None,
            blocks: None,
            fourier: nif_core::nets::DEFAULT_FOURIER,
            seed: 0,
            threads: 0,
            sdf_samples: 1_000_000,
            precision: Precision::F32,
            checkpoint_every: None,
            resume: false,
            output: PathBuf::from("out.nif"),
        }
    }
}

/// What a compression achieved; also stored in the file's metadata.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Source samples.
    pub samples: usize,
    /// Value network parameters (0 if analytic).
    pub value_parameters: usize,
    /// Domain network parameters (0 if analytic).
    pub domain_parameters: usize,
    /// All parameters.
    pub parameters: usize,
    /// The paper's γ achieved: samples per value parameter.
    pub ratio: f64,
    /// Source bytes (f32 values, plus 12 bytes of coordinates per point of unstructured data)
    /// over the file's bytes.
    pub byte_ratio: f64,
    /// Bytes of the weight file.
    pub file_bytes: usize,
    /// Value PSNR on the normalised [−1, 1] range, over every source sample.
    pub psnr_db: f64,
    /// Largest |error| over the source samples, normalised units.
    pub max_abs_error: f64,
    /// Mean |error| over the source samples, normalised units.
    pub mean_abs_error: f64,
    /// Largest |error| in data units.
    pub max_abs_error_data: f64,
    /// Fraction of held-out near-surface points on the right side of the neural SDF.
    pub sdf_sign_accuracy: Option<f64>,
    /// Mean |SDF error| on held-out near-surface points, units of the bounding radius.
    pub sdf_mean_abs_error: Option<f64>,
    /// What represents the domain (`box`, `sphere`, `neural`, …).
    pub domain: String,
    /// Wall-clock seconds, everything included.
    pub seconds: f64,
    /// Seconds spent training the value network.
    pub value_train_seconds: f64,
    /// Seconds spent sampling and training the domain network.
    pub domain_seconds: f64,
    /// Things the user should know.
    pub notes: Vec<String>,
}

/// Hears what the pipeline is doing.
pub trait CompressObserver {
    /// A new stage starts (`reading`, `sampling SDF`, …).
    fn stage(&mut self, _stage: &str) {}
    /// A note for the user (a default field, dropped samples, an open surface).
    fn note(&mut self, _note: &str) {}
    /// Training progress of one network.
    fn progress(&mut self, _role: Role, _progress: &Progress) -> Control {
        Control::Continue
    }
}

/// An observer that ignores everything.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quiet;

impl CompressObserver for Quiet {}

/// Reads `input` and compresses it.
pub fn compress(
    input: &Path,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
) -> Result<(NifFile, Summary)> {
    obs.stage("reading");
    let (ds, report) = read_with_report(input, &opts.read)?;
    let mut notes = report.messages();
    for n in &notes {
        obs.note(n);
    }
    let (file, mut summary) = compress_dataset(&ds, opts, obs)?;
    notes.append(&mut summary.notes);
    summary.notes = notes;
    Ok((file, summary))
}

/// Compresses a dataset already in memory (the demo's sampled tangle-cube, tests).
pub fn compress_dataset(
    ds: &Dataset,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
) -> Result<(NifFile, Summary)> {
    let started = Instant::now();
    if !(opts.ratio.is_finite() && opts.ratio > 0.0) {
        return Err(Error::BadInput(format!(
            "--ratio {} must be a positive number",
            opts.ratio
        )));
    }
    obs.stage("preparing");
    let prep = prepare(ds, &opts.prepare)?;
    let mut notes = prep.notes.clone();
    for n in &notes {
        obs.note(n);
    }
    let samples = prep.values.len();

    // The value network.
    let budget = nif_core::nets::budget_for_ratio(samples, 1, opts.ratio)?;
    let mut spec = value_spec_for(opts.preset, budget, opts.fourier)?;
    if let Some(b) = opts.blocks {
        spec = nif_core::ValueNetSpec::widest(budget, b, opts.fourier, spec.omega0)?;
    }
    if let Some(w) = opts.width {
        spec.width = w;
    }
    spec.validate()?;
    if spec.parameters() > budget {
        let n = format!(
            "the value network has {} parameters, over the budget of {budget} for ratio {}",
            spec.parameters(),
            opts.ratio
        );
        obs.note(&n);
        notes.push(n);
    }
    let mut value = ValueNet::init(spec, opts.seed)?;
    let cfg = train_config(opts, Role::Value, samples);
    obs.stage("training value network");
    let t = Instant::now();
    let resume = load_checkpoint(opts, "value")?;
    let mut bridge = Bridge {
        obs,
        role: Role::Value,
        path: checkpoint_path(&opts.output, "value"),
    };
    train_value(
        &mut value,
        &prep.points,
        &prep.values,
        &cfg,
        resume.as_ref(),
        &mut bridge,
    )?;
    let value_train_seconds = t.elapsed().as_secs_f64();
    let vm = value_metrics(&value, &prep.points, &prep.values)?;

    // The domain.
    let t = Instant::now();
    let (domain, domain_name, sdf_metrics_out) =
        build_domain(ds, &prep, opts, bridge.obs, &mut notes)?;
    let domain_seconds = t.elapsed().as_secs_f64();

    let scene = Scene {
        value: ValueField::Net(value),
        domain,
        norm: prep.norm,
        iso: 0.5 * (prep.norm.vmin + prep.norm.vmax),
        lipschitz: prep.lipschitz,
        step_delta: prep.step_delta,
    };
    if ds.points.is_empty() {
        return Err(Error::BadInput("the dataset has no points".into()));
    }
    scene.validate()?;
    let mut file = NifFile::new(scene, opts.precision);
    let (vp, dp) = file.parameters();
    let mut summary = Summary {
        samples,
        value_parameters: vp,
        domain_parameters: dp,
        parameters: vp + dp,
        ratio: samples as f64 / vp.max(1) as f64,
        psnr_db: vm.psnr_db,
        max_abs_error: vm.max_abs_error,
        mean_abs_error: vm.mean_abs_error,
        max_abs_error_data: vm.max_abs_error * f64::from(prep.norm.vmax - prep.norm.vmin) * 0.5,
        sdf_sign_accuracy: sdf_metrics_out.map(|m| m.0),
        sdf_mean_abs_error: sdf_metrics_out.map(|m| m.1),
        domain: domain_name,
        value_train_seconds,
        domain_seconds,
        notes,
        ..Default::default()
    };
    file.meta.provenance = serde_json::json!({
        "source": ds.source.display().to_string(),
        "field": ds.field,
        "samples": samples,
        "structured": ds.grid.is_some(),
        "created_by": nif_core::weights::created_by(),
    });
    file.meta.training = serde_json::json!({
        "preset": format!("{:?}", opts.preset).to_lowercase(),
        "value": { "config": cfg, "spec": spec },
        "seed": opts.seed,
    });
    // Two passes: the metrics include the file's own size.
    for _ in 0..2 {
        summary.file_bytes = file.to_bytes()?.len();
        let coords = if ds.grid.is_some() { 0 } else { 12 * samples };
        summary.byte_ratio = (4 * samples + coords) as f64 / summary.file_bytes as f64;
        summary.seconds = started.elapsed().as_secs_f64();
        file.meta.metrics =
            serde_json::to_value(&summary).map_err(|e| Error::Training(e.to_string()))?;
    }
    Ok((file, summary))
}

fn train_config(opts: &CompressOptions, role: Role, samples: usize) -> TrainConfig {
    let mut cfg = TrainConfig::preset(opts.preset, role, samples);
    if let Some(b) = opts.batch {
        cfg.batch = b;
    }
    if let Some(e) = opts.epochs {
        cfg.epochs = e;
        cfg.max_steps = None;
    }
    if let Some(s) = opts.steps {
        cfg.max_steps = Some(s);
        cfg.epochs = cfg.epochs.max(s.div_ceil(cfg.steps_per_epoch(samples)));
    }
    cfg.seed = opts.seed;
    cfg.threads = opts.threads;
    cfg.checkpoint_every = opts.checkpoint_every;
    cfg
}

/// Where the checkpoint of one network of a run that writes `output` lives.
pub fn checkpoint_path(output: &Path, role: &str) -> PathBuf {
    let mut name = output
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".{role}.ckpt"));
    output.with_file_name(name)
}

fn load_checkpoint(opts: &CompressOptions, role: &str) -> Result<Option<Checkpoint>> {
    let path = checkpoint_path(&opts.output, role);
    if opts.resume && path.exists() {
        return Ok(Some(Checkpoint::load(&path)?));
    }
    Ok(None)
}

struct Bridge<'a> {
    obs: &'a mut dyn CompressObserver,
    role: Role,
    path: PathBuf,
}

impl Observer for Bridge<'_> {
    fn progress(&mut self, p: &Progress) -> Control {
        self.obs.progress(self.role, p)
    }

    fn checkpoint(&mut self, c: &Checkpoint) -> Result<()> {
        c.save(&self.path)
    }
}

type SdfScore = Option<(f64, f64)>;

fn build_domain(
    ds: &Dataset,
    prep: &Prepared,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
    notes: &mut Vec<String>,
) -> Result<(DomainSdf, String, SdfScore)> {
    let mut note = |obs: &mut dyn CompressObserver, s: String| {
        obs.note(&s);
        notes.push(s);
    };
    let c = prep.norm.centre;
    let r = prep.norm.radius;
    let choice = match &opts.domain {
        DomainChoice::Auto if prep.complete_grid => DomainChoice::Box,
        DomainChoice::Auto if prep.cells.is_some() => DomainChoice::Neural,
        DomainChoice::Auto => {
            note(obs, "a point cloud has no cells to take a boundary from: its domain is the bounding sphere, so \
                  isosurfaces may show outside the data (pass --domain FILE.obj for its boundary)".into());
            DomainChoice::Sphere
        }
        other => other.clone(),
    };
    match choice {
        DomainChoice::Box => {
            let (lo, hi) = bounds(&ds.points);
            let centre = std::array::from_fn(|i| 0.5 * (lo[i] + hi[i]));
            let half = std::array::from_fn(|i| (0.5 * (hi[i] - lo[i])).max(1e-6 * r));
            if !prep.complete_grid && ds.grid.is_none() {
                note(obs, "--domain box on data that is not a complete grid: the box may include space the data does not cover".into());
            }
            Ok((
                DomainSdf::Analytic(AnalyticSdf::Box {
                    centre,
                    half_extents: half,
                }),
                "box".into(),
                None,
            ))
        }
        DomainChoice::Sphere => Ok((
            DomainSdf::Analytic(AnalyticSdf::Sphere {
                centre: c,
                radius: r,
            }),
            "sphere".into(),
            None,
        )),
        DomainChoice::Neural | DomainChoice::Obj(_) => {
            let mesh = match &choice {
                DomainChoice::Obj(p) => read_obj(p)?,
                _ => {
                    obs.stage("extracting boundary");
                    boundary_of(ds, prep)?
                }
            };
            let (net, score) = train_sdf(&mesh, ds.points.len(), prep, opts, obs, notes)?;
            let name = match choice {
                DomainChoice::Obj(p) => format!("neural ({})", p.display()),
                _ => "neural".into(),
            };
            Ok((DomainSdf::Net(net), name, Some(score)))
        }
        DomainChoice::Auto => unreachable_auto(),
    }
}

fn unreachable_auto() -> Result<(DomainSdf, String, SdfScore)> {
    Err(Error::BadInput(
        "internal: the automatic domain choice was not resolved".into(),
    ))
}

fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    (lo, hi)
}

/// The boundary surface of the data's cells (a grid's cells are its hexahedra).
fn boundary_of(ds: &Dataset, prep: &Prepared) -> Result<TriMesh> {
    let world: Vec<[f32; 3]> = prep
        .points
        .iter()
        .map(|p| prep.norm.to_world((*p).into()).to_array())
        .collect();
    if let Some(cells) = &prep.cells {
        return crate::boundary::extract_boundary(&world, cells);
    }
    match (&ds.grid, &ds.cells) {
        (Some(g), _) => crate::boundary::extract_boundary(&ds.points, &grid_hexahedra(g.dims)),
        (None, Some(cells)) => crate::boundary::extract_boundary(&ds.points, cells),
        (None, None) => Err(Error::BadInput(
            "--domain neural needs cells to extract a boundary from; this is a point cloud (pass --domain FILE.obj)".into(),
        )),
    }
}

fn normalised(samples: &SdfSamples, prep: &Prepared) -> (Vec<[f32; 3]>, Vec<f32>) {
    let r = prep.norm.radius;
    let pts = samples
        .points
        .iter()
        .map(|p| prep.norm.to_normalised((*p).into()).to_array())
        .collect();
    (pts, samples.distances.iter().map(|d| d / r).collect())
}

fn train_sdf(
    mesh: &TriMesh,
    points: usize,
    prep: &Prepared,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
    notes: &mut Vec<String>,
) -> Result<(DomainNet, (f64, f64))> {
    obs.stage("sampling SDF");
    let sample_opts = SdfSampleOptions {
        count: opts.sdf_samples,
        seed: opts.seed,
        bounding_sphere: Some((prep.norm.centre, prep.norm.radius)),
        ..SdfSampleOptions::default()
    };
    let (samples, report) = sample_sdf(mesh, &sample_opts)?;
    for w in &report.warnings {
        obs.note(w);
        notes.push(w.clone());
    }
    let (pts, sdf) = normalised(&samples, prep);
    let budget =
        nif_core::nets::budget_for_ratio(points, 3, opts.domain_ratio.unwrap_or(opts.ratio))?;
    let spec = domain_spec_for(budget)?;
    let mut net = DomainNet::init(spec, opts.seed.wrapping_add(1))?;
    let cfg = train_config(opts, Role::Domain, pts.len());
    obs.stage("training domain network");
    let resume = load_checkpoint(opts, "domain")?;
    let mut bridge = Bridge {
        obs,
        role: Role::Domain,
        path: checkpoint_path(&opts.output, "domain"),
    };
    train_domain(&mut net, &pts, &sdf, &cfg, resume.as_ref(), &mut bridge)?;
    let held = held_out_near_surface(mesh, 20_000, opts.seed.wrapping_add(7))?;
    let (hp, hd) = normalised(&held, prep);
    let m = sdf_metrics(&net, &hp, &hd)?;
    Ok((net, (m.sign_accuracy, m.mean_abs_error)))
}

/// Compresses a surface alone (an OBJ given as the input): a neural SDF for the domain, and the
/// distance from the bounding sphere's centre as an analytic value field, so a render shows the
/// domain carved by a sphere at the default isovalue.
pub fn compress_surface(
    input: &Path,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
) -> Result<(NifFile, Summary)> {
    let started = Instant::now();
    obs.stage("reading");
    let mesh = read_obj(input)?;
    let ds = Dataset {
        points: mesh.vertices.clone(),
        values: vec![0.0; mesh.vertices.len()],
        source: input.to_path_buf(),
        field: "surface".into(),
        ..Default::default()
    };
    let mut prep = prepare(&ds, &opts.prepare)?;
    prep.norm.vmin = 0.0;
    prep.norm.vmax = prep.norm.radius;
    let mut notes = Vec::new();
    let (net, (acc, err)) = train_sdf(&mesh, mesh.vertices.len(), &prep, opts, obs, &mut notes)?;
    let scene = Scene {
        value: ValueField::Analytic(AnalyticValue::Radial {
            centre: prep.norm.centre,
        }),
        domain: DomainSdf::Net(net),
        norm: prep.norm,
        iso: 0.6 * prep.norm.radius,
        lipschitz: prep.norm.slope_scale(),
        step_delta: (prep.step_delta).clamp(1e-4, 0.01),
    };
    let mut file = NifFile::new(scene, opts.precision);
    let (_, dp) = file.parameters();
    let mut summary = Summary {
        samples: mesh.vertices.len(),
        domain_parameters: dp,
        parameters: dp,
        sdf_sign_accuracy: Some(acc),
        sdf_mean_abs_error: Some(err),
        domain: "neural".into(),
        domain_seconds: started.elapsed().as_secs_f64(),
        notes,
        ..Default::default()
    };
    summary.ratio = (3 * mesh.vertices.len()) as f64 / dp.max(1) as f64;
    summary.file_bytes = file.to_bytes()?.len();
    summary.byte_ratio =
        (12 * mesh.vertices.len() + 12 * mesh.triangles.len()) as f64 / summary.file_bytes as f64;
    summary.seconds = started.elapsed().as_secs_f64();
    file.meta.provenance =
        serde_json::json!({ "source": input.display().to_string(), "field": "surface" });
    file.meta.metrics =
        serde_json::to_value(&summary).map_err(|e| Error::Training(e.to_string()))?;
    Ok((file, summary))
}

/// The tangle-cube sampled on an `n³` lattice over [−1, 1]³: the demo's dataset, as a complete
/// structured grid.
pub fn tangle_grid(n: usize) -> Dataset {
    let h = 2.0 / (n - 1) as f64;
    let mut points = Vec::with_capacity(n * n * n);
    let mut values = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [
                    -1.0 + h * i as f64,
                    -1.0 + h * j as f64,
                    -1.0 + h * k as f64,
                ]
                .map(|v| v as f32);
                values.push(AnalyticValue::Tangle.eval(p.into()));
                points.push(p);
            }
        }
    }
    Dataset {
        points,
        values,
        grid: Some(crate::GridInfo {
            dims: [n; 3],
            origin: [-1.0; 3],
            spacing: [h; 3],
        }),
        cells: None,
        source: PathBuf::from(format!("tangle-cube sampled on {n}³")),
        field: "tangle".into(),
    }
}
