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

use crate::preprocess::{PrepareOptions, Prepared, grid_hexahedra, prepare, prepare_in_place};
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
    /// Fourier frequencies L of the value network's encoding; `None` chooses: L = 10 on a grid,
    /// and on scattered or unstructured samples the candidate of [`FOURIER_CANDIDATES`] whose
    /// short training predicts 1 in 10 held-out samples best.
    pub fourier: Option<u32>,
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
            fourier: None,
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
    let (mut ds, report) = read_with_report(input, &opts.read)?;
    let mut notes = report.messages();
    for n in &notes {
        obs.note(n);
    }
    // The dataset is ours: prepare it in place, so that its samples exist once, not twice.
    let started = Instant::now();
    check_ratio(opts)?;
    obs.stage("preparing");
    let prep = prepare_in_place(&mut ds, &opts.prepare)?;
    let (file, mut summary) = compress_prepared(&ds, prep, started, opts, obs)?;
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
    check_ratio(opts)?;
    obs.stage("preparing");
    let prep = prepare(ds, &opts.prepare)?;
    compress_prepared(ds, prep, started, opts, obs)
}

fn check_ratio(opts: &CompressOptions) -> Result<()> {
    if !(opts.ratio.is_finite() && opts.ratio > 0.0) {
        return Err(Error::BadInput(format!(
            "--ratio {} must be a positive number",
            opts.ratio
        )));
    }
    Ok(())
}

/// The pipeline after [`prepare`]. `ds` may have had its samples moved into `prep`
/// ([`prepare_in_place`]): only its grid, cells, source and field are read here.
fn compress_prepared(
    ds: &Dataset,
    prep: Prepared,
    started: Instant,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
) -> Result<(NifFile, Summary)> {
    let mut notes = prep.notes.clone();
    for n in &notes {
        obs.note(n);
    }
    let samples = prep.values.len();

    // The value network.
    let budget = nif_core::nets::budget_for_ratio(samples, 1, opts.ratio)?;
    let fourier = match opts.fourier {
        Some(l) => l,
        // Deterministic for a seed and thread count, so `--resume` finds the same L again.
        None if ds.grid.is_some() => nif_core::nets::DEFAULT_FOURIER,
        None => choose_fourier(&prep, budget, opts, obs, &mut notes)?,
    };
    let mut spec = value_spec_for(opts.preset, budget, fourier)?;
    if let Some(b) = opts.blocks {
        spec = nif_core::ValueNetSpec::widest(budget, b, fourier, spec.omega0)?;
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
    if prep.points.is_empty() {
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
        "source": source_name(&ds.source),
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

/// What the provenance calls the source: its file name, never the path as typed (which may be
/// absolute and name the machine's folders and the user).
fn source_name(source: &Path) -> String {
    source
        .file_name()
        .unwrap_or(source.as_os_str())
        .to_string_lossy()
        .into_owned()
}

/// The Fourier frequencies `fourier: None` chooses from, first the default.
pub const FOURIER_CANDIDATES: [u32; 5] = [nif_core::nets::DEFAULT_FOURIER, 6, 4, 2, 0];

/// Optimiser steps of each candidate's trial run.
const FOURIER_TRIAL_STEPS: usize = 4_000;

/// Chooses L for unstructured or scattered samples. A tiny network with L = 10 can fit every
/// sample and still be noise between them (BENCHMARKS.md: disk_out_ref at γ 50 has a sample
/// PSNR of 32.9 dB and an image IoU of 0.17). Each candidate that fits the budget trains for
/// [`FOURIER_TRIAL_STEPS`] and is scored between the samples: at cell centres drawn by cell
/// size (their value the mean of the cell's nodes) when there are cells, else at 1 in 10
/// samples held out of its training. The best PSNR there wins (ties to the larger L).
fn choose_fourier(
    prep: &Prepared,
    budget: usize,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
    notes: &mut Vec<String>,
) -> Result<u32> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(opts.seed ^ 0x4c5f_6368_6f6f_7365);
    let (mut hp, mut hv) = (Vec::new(), Vec::new());
    let (tp, tv): (
        std::borrow::Cow<'_, [[f32; 3]]>,
        std::borrow::Cow<'_, [f32]>,
    );
    let checked_on;
    match prep.cells.as_ref().filter(|c| !c.is_empty()) {
        // With cells, the space between samples is known: the centre of each cell, where the
        // linear (or trilinear) interpolant is the mean of its nodes. Centres are drawn in
        // proportion to the cell's size, as a ray meets them; training keeps every sample.
        Some(cells) => {
            (hp, hv) = cell_centre_draws(prep, cells, &mut rng);
            tp = std::borrow::Cow::Borrowed(&prep.points);
            tv = std::borrow::Cow::Borrowed(&prep.values);
            checked_on = "cell centres";
        }
        None => {
            let (mut p, mut v) = (Vec::new(), Vec::new());
            for (q, w) in prep.points.iter().zip(&prep.values) {
                if rng.random_range(0..10) == 0 {
                    hp.push(*q);
                    hv.push(*w);
                } else {
                    p.push(*q);
                    v.push(*w);
                }
            }
            (tp, tv) = (std::borrow::Cow::Owned(p), std::borrow::Cow::Owned(v));
            checked_on = "held-out samples";
        }
    }
    if hp.len() < 20 {
        return Ok(nif_core::nets::DEFAULT_FOURIER);
    }
    obs.stage("choosing Fourier L between the samples");
    let mut best: Option<(u32, f64)> = None;
    let mut tried = Vec::new();
    for l in FOURIER_CANDIDATES {
        let Ok(mut spec) = value_spec_for(opts.preset, budget, l) else {
            continue;
        };
        if let Some(b) = opts.blocks {
            match nif_core::ValueNetSpec::widest(budget, b, l, spec.omega0) {
                Ok(s) => spec = s,
                Err(_) => continue,
            }
        }
        if spec.parameters() > budget {
            continue;
        }
        let mut net = ValueNet::init(spec, opts.seed)?;
        let mut cfg = train_config(opts, Role::Value, tp.len());
        cfg.max_steps = Some(
            cfg.max_steps
                .unwrap_or(FOURIER_TRIAL_STEPS)
                .min(FOURIER_TRIAL_STEPS),
        );
        cfg.checkpoint_every = None;
        // A candidate that diverges is simply not chosen.
        if train_value(&mut net, &tp, &tv, &cfg, None, &mut crate::train::Silent).is_err() {
            tried.push(format!("L={l}: diverged"));
            continue;
        }
        let held = value_metrics(&net, &hp, &hv)?.psnr_db;
        tried.push(format!("L={l}: {held:.1} dB"));
        if best.is_none_or(|(_, b)| held > b) {
            best = Some((l, held));
        }
    }
    let Some((l, _)) = best else {
        return Ok(nif_core::nets::DEFAULT_FOURIER);
    };
    let n = format!(
        "Fourier L = {l}, chosen on {} {checked_on} ({}); pass --fourier N to set it",
        hp.len(),
        tried.join(", ")
    );
    obs.note(&n);
    notes.push(n);
    Ok(l)
}

/// Up to 20 000 held-out points at cell centres, drawn in proportion to each cell's size (its
/// box's volume), with the mean of the cell's node values. Two passes over the cells (the total
/// size, then the drawn cells), so that no per-cell table is built: a tetrahedral mesh has ~6
/// cells per point, and two tables of them cost ~140 bytes per point.
fn cell_centre_draws(
    prep: &Prepared,
    cells: &crate::Cells,
    rng: &mut rand_pcg::Pcg64Mcg,
) -> (Vec<[f32; 3]>, Vec<f32>) {
    use rand::Rng;
    let (mut hp, mut hv) = (Vec::new(), Vec::new());
    let centre = |i: usize| {
        let nodes = cells.cell(i);
        let (mut c, mut v) = ([0f32; 3], 0f32);
        for &n in nodes {
            let p = prep.points[n as usize];
            for k in 0..3 {
                c[k] += p[k];
            }
            v += prep.values[n as usize];
        }
        let k = nodes.len().max(1) as f32;
        (c.map(|x| x / k), v / k)
    };
    let size = |i: usize| {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for &n in cells.cell(i) {
            let p = prep.points[n as usize];
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (0..3).map(|a| f64::from(hi[a] - lo[a])).product::<f64>()
    };
    let total = (0..cells.len()).fold(0f64, |t, i| t + size(i));
    if total > 0.0 {
        let draws: Vec<f64> = (0..cells.len().min(20_000))
            .map(|_| rng.random_range(0.0..total))
            .collect();
        // The cell of each draw: the first whose running total passes it.
        let mut by_size: Vec<usize> = (0..draws.len()).collect();
        by_size.sort_unstable_by(|&a, &b| draws[a].total_cmp(&draws[b]));
        let mut picked = vec![cells.len() - 1; draws.len()];
        let (mut running, mut next) = (0f64, 0usize);
        for i in 0..cells.len() {
            running += size(i);
            while next < by_size.len() && draws[by_size[next]] < running {
                picked[by_size[next]] = i;
                next += 1;
            }
        }
        for i in picked {
            let (c, v) = centre(i);
            hp.push(c);
            hv.push(v);
        }
    }
    (hp, hv)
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
            let (lo, hi) = prep.bounds;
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
            // Every input point, dropped ones included.
            let points = prep.values.len() + prep.dropped;
            let (net, score) = train_sdf(&mesh, points, prep, opts, obs, notes)?;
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

/// The boundary surface of the data's cells (a grid's cells are its hexahedra).
fn boundary_of(ds: &Dataset, prep: &Prepared) -> Result<TriMesh> {
    if let Some(cells) = &prep.cells {
        let world: Vec<[f32; 3]> = prep
            .points
            .iter()
            .map(|p| prep.norm.to_world((*p).into()).to_array())
            .collect();
        return crate::boundary::extract_boundary(&world, cells);
    }
    match (&ds.grid, &ds.cells) {
        (Some(g), _) => {
            // A dataset prepared in place has handed its points over: a grid's are its layout.
            let points = if ds.points.is_empty() {
                std::borrow::Cow::Owned(crate::readers::grid_points(g))
            } else {
                std::borrow::Cow::Borrowed(&ds.points)
            };
            crate::boundary::extract_boundary(&points, &grid_hexahedra(g.dims))
        }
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
    file.meta.provenance = serde_json::json!({ "source": source_name(input), "field": "surface" });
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn truth(p: [f32; 3]) -> f32 {
        (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + p[2]
    }

    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0f32..1.0)))
            .collect()
    }

    /// RMSE, normalised units, at points that are not samples.
    fn between_rmse(file: &NifFile, points: &[[f32; 3]]) -> f64 {
        let s = &file.scene;
        let se: f64 = points
            .iter()
            .map(|&p| {
                let got = s.value_at(s.norm.to_normalised(p.into()));
                let want = s.norm.value(truth(p));
                f64::from(got - want).powi(2)
            })
            .sum();
        (se / points.len() as f64).sqrt()
    }

    /// Scattered samples and a tiny budget: the chosen L predicts the field between the samples
    /// at least as well as L = 10, and says which it chose.
    #[test]
    fn auto_fourier_is_judged_between_the_samples() {
        let points = cloud(2000, 1);
        let ds = Dataset {
            values: points.iter().map(|&p| truth(p)).collect(),
            points,
            ..Default::default()
        };
        let run = |fourier| {
            let opts = CompressOptions {
                ratio: 16.0,
                fourier,
                steps: Some(4000),
                threads: 1,
                domain: DomainChoice::Sphere,
                output: std::env::temp_dir().join("nif-auto-fourier-test.nif"),
                ..CompressOptions::default()
            };
            compress_dataset(&ds, &opts, &mut Quiet).unwrap()
        };
        let fresh = cloud(3000, 2);
        let (l10, _) = run(Some(10));
        let (auto, summary) = run(None);
        let note = summary
            .notes
            .iter()
            .find(|n| n.contains("chosen on"))
            .expect("a note on the choice");
        assert!(note.contains("L=10") && note.contains("L=0"), "{note}");
        let (e10, ea) = (between_rmse(&l10, &fresh), between_rmse(&auto, &fresh));
        eprintln!("auto {ea} against L = 10 {e10}: {note}");
        assert!(ea <= e10 * 1.05, "auto {ea} against L = 10 {e10}: {note}");
    }

    /// With cells, L is judged at the cell centres, and training keeps every sample.
    #[test]
    fn auto_fourier_uses_cell_centres_when_there_are_cells() {
        let dims = [9, 8, 7];
        let mut ds = Dataset::default();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    // A jittered lattice, so that it is not a grid.
                    let p = [
                        x as f32 / 4.0 - 1.0 + 0.01 * (y as f32).sin(),
                        y as f32 / 3.5 - 1.0,
                        z as f32 / 3.0 - 1.0,
                    ];
                    ds.values.push(truth(p));
                    ds.points.push(p);
                }
            }
        }
        ds.cells = Some(crate::preprocess::grid_hexahedra(dims));
        let opts = CompressOptions {
            ratio: 8.0,
            steps: Some(2000),
            threads: 1,
            domain: DomainChoice::Sphere,
            output: std::env::temp_dir().join("nif-auto-fourier-cells.nif"),
            ..CompressOptions::default()
        };
        let (file, summary) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
        let note = summary
            .notes
            .iter()
            .find(|n| n.contains("chosen on"))
            .expect("a note on the choice");
        assert!(note.contains("cell centres"), "{note}");
        assert_eq!(summary.samples, ds.points.len());
        let nif_core::ValueField::Net(net) = &file.scene.value else {
            panic!("a value network");
        };
        assert!(FOURIER_CANDIDATES.contains(&net.spec.fourier), "{note}");
        assert!(
            note.contains(&format!("Fourier L = {},", net.spec.fourier)),
            "{note}"
        );
    }
}
