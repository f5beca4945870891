//! The whole compression pipeline behind `nif compress` and `nif demo`: read → prepare → choose the
//! domain model the scene needs → sample SDF → train both networks → measure → one [`NifFile`].
//!
//! Model no more than the scene needs: a complete structured grid gets its analytic box and no
//! domain network; an unstructured mesh gets a neural SDF trained on its extracted boundary; a
//! point cloud falls back to the bounding sphere, with a warning.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nif_core::weights::{HEADER_ESTIMATE, NifFile};
use nif_core::{
    AnalyticSdf, AnalyticValue, DomainNet, DomainNetSpec, DomainSdf, Scene, ValueField, ValueNet,
    ValueNetSpec,
};
use serde::Serialize;

use crate::preprocess::{PrepareOptions, Prepared, grid_hexahedra, prepare, prepare_in_place};
use crate::readers::{ReadOptions, read_obj, read_with_report};
use crate::sdf_sampling::{SdfSampleOptions, SdfSamples, held_out_near_surface, sample_sdf};
use crate::train::quantise::{self, Storage};
use crate::train::search::{OPTIMISTIC_DB_PER_DOUBLING, TrialScore, search_bytes};
use crate::train::{
    Checkpoint, Control, Observer, Progress, Role, Silent, TrainConfig, TrainPreset, ValueMetrics,
    domain_spec_for, sdf_metrics, train_domain, train_value, value_metrics, value_spec_for,
};
use crate::{Dataset, Error, Result, TriMesh};

/// The default clamp of the domain network's loss, in units of r: DeepSDF's clamp, at the
/// half-width of the band that decides the sign near the boundary (BENCHMARKS.md, "A boundary
/// that holds").
pub const DEFAULT_SDF_CLAMP: f32 = 0.05;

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
    /// Fourier frequencies L of the value network's encoding; `None` chooses the candidate of
    /// [`FOURIER_CANDIDATES`] whose short training predicts the data best between its samples
    /// (cell centres of a mesh or a grid; 1 in 10 held-out samples of a point cloud).
    pub fourier: Option<u32>,
    /// Seed of initialisation, shuffling and SDF sampling.
    pub seed: u64,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// SDF training samples.
    pub sdf_samples: usize,
    /// DeepSDF's clamp of the domain network's loss, in units of r ([`TrainConfig::sdf_clamp`]);
    /// `None` trains on the plain squared error.
    pub sdf_clamp: Option<f32>,
    /// How weights are stored: 32 (f32), 16 (f16), or 1..=12 bits per weight of the hidden
    /// layers (k-means codebooks, the rest f16; [`crate::train::quantise`]). `None`: f32, or
    /// with a `target` the bit width the search finds.
    pub bits: Option<u32>,
    /// Size the networks by the file's bytes instead of `ratio`: source bytes over stored bytes
    /// (f32 values, plus 12 bytes per point of unstructured data, over the whole file).
    pub byte_ratio: Option<f64>,
    /// Find the smallest value network and bit width that meet this (short trials, then one full
    /// training); `ratio` and `byte_ratio` are then only the search's starting point.
    pub target: Option<Target>,
    /// Find the smallest domain network whose sign accuracy within 0.01 r of the boundary is at
    /// least this (a fraction).
    pub sdf_accuracy: Option<f64>,
    /// Seconds the training may take; the step counts shrink to fit (measured on this machine,
    /// so a run with `time` is reproducible with the `--steps` it reports, not with `time`).
    pub time: Option<f64>,
    /// Steps of the quantisation-aware fine-tune (default: [`fine_tune_steps`]).
    pub fine_tune_steps: Option<usize>,
    /// Write a checkpoint next to the output every this many steps.
    pub checkpoint_every: Option<usize>,
    /// Resume from the checkpoints next to the output, if present.
    pub resume: bool,
    /// The output path (for checkpoint names).
    pub output: PathBuf,
    /// Local Lipschitz bounds: bricks per axis (0: none; `None`: [`crate::bricks::default_per_axis`]).
    pub lipschitz_bricks: Option<u32>,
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
            sdf_clamp: Some(DEFAULT_SDF_CLAMP),
            bits: None,
            byte_ratio: None,
            target: None,
            sdf_accuracy: None,
            time: None,
            fine_tune_steps: None,
            checkpoint_every: None,
            resume: false,
            output: PathBuf::from("out.nif"),
            lipschitz_bricks: None,
        }
    }
}

/// A quality the value network must reach (`nif compress --psnr`, `--max-error`, `--rel-error`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// PSNR over the source samples, dB, on the value range mapped to [−1, 1].
    Psnr(f64),
    /// Largest |error| over the source samples, data units.
    MaxError(f64),
    /// Largest |error| over the source samples as a fraction of the value range (SZ3's relative
    /// bound).
    RelError(f64),
}

impl Target {
    /// The target as a score in dB that grows with quality: the PSNR, or for a bound on the
    /// largest error e (normalised units, range 2) its peak ratio `20·log10(2 / e)`. `range` is
    /// `vmax − vmin` in data units.
    fn goal_db(self, range: f64) -> Result<f64> {
        let bad = |what: &str, v: f64| {
            Err(Error::BadInput(format!(
                "{what} {v} must be a positive number"
            )))
        };
        Ok(match self {
            Self::Psnr(p) if p.is_finite() => p,
            Self::Psnr(p) => return bad("--psnr", p),
            Self::MaxError(e) if e.is_finite() && e > 0.0 => peak_db(2.0 * e / range.max(1e-30)),
            Self::MaxError(e) => return bad("--max-error", e),
            Self::RelError(e) if e.is_finite() && e > 0.0 => peak_db(2.0 * e),
            Self::RelError(e) => return bad("--rel-error", e),
        })
    }

    /// The flag that asked for it, with its value (`--psnr 45`).
    fn flag(self) -> String {
        match self {
            Self::Psnr(p) => format!("--psnr {p}"),
            Self::MaxError(e) => format!("--max-error {e}"),
            Self::RelError(e) => format!("--rel-error {e}"),
        }
    }

    /// A score on this target's scale ([`Self::goal_db`]) in the target's own terms: dB of
    /// PSNR, or the largest error it stands for (in data units, or as a fraction of the range).
    fn in_own_terms(self, score: f64, range: f64) -> String {
        let e = 2.0 / 10f64.powf(score / 20.0);
        match self {
            Self::Psnr(_) => format!("{score:.1} dB"),
            Self::MaxError(_) => format!("a largest error of {:.3e}", e * range / 2.0),
            Self::RelError(_) => format!("a largest error of {:.3e} of the range", e / 2.0),
        }
    }

    /// The score of `m` on this target's scale (see [`Self::goal_db`]).
    fn score(self, m: &ValueMetrics) -> f64 {
        match self {
            Self::Psnr(_) => m.psnr_db,
            Self::MaxError(_) | Self::RelError(_) => peak_db(m.max_abs_error),
        }
    }
}

/// `20·log10(2 / e)`: a largest error `e` (normalised units) as a peak signal-to-error ratio.
fn peak_db(e: f64) -> f64 {
    20.0 * (2.0 / e.max(1e-30)).log10()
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
    /// Bytes of the value network's tensor data (no header).
    pub value_bytes: usize,
    /// Bytes of the domain network's tensor data (no header).
    pub domain_bytes: usize,
    /// How the weights are stored: 32, 16 or the codebook index bits.
    pub bits: u32,
    /// Fourier frequencies L of the value network (0 if analytic).
    pub fourier: u32,
    /// Optimiser steps of the value network's training (the fine-tune not counted).
    pub value_steps: usize,
    /// Steps of the value network's quantisation-aware fine-tune.
    pub fine_tune_steps: usize,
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
    /// The trials of a search by target (`--psnr`, `--sdf-accuracy`, …), in the order run.
    pub search: Vec<Trial>,
    /// Whether the target asked for was reached (`None` without one).
    pub target_met: Option<bool>,
    /// Things the user should know.
    pub notes: Vec<String>,
    /// The local Lipschitz bounds stored (`None`: none).
    pub lipschitz_bricks: Option<crate::bricks::BrickReport>,
}

/// One short training of a search by target.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Trial {
    /// `value` or `domain`.
    pub role: String,
    /// Bytes of the network's tensors.
    pub bytes: usize,
    /// Parameters.
    pub parameters: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// The score it reached (dB on the target's scale; for the domain `−10·log10(1 − accuracy)`).
    pub score: f64,
}

impl Trial {
    /// Adds the trial to the `search` record and returns what the search goes on: its bytes and
    /// score.
    fn record(self, search: &mut Vec<Trial>) -> TrialScore {
        let score = TrialScore {
            bytes: self.bytes,
            score: self.score,
        };
        search.push(self);
        score
    }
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
    let storage = check_options(opts)?;
    obs.stage("reading");
    let (mut ds, report) = read_with_report(input, &opts.read)?;
    let mut notes = report.messages();
    for n in &notes {
        obs.note(n);
    }
    // The dataset is ours: prepare it in place, so that its samples exist once, not twice.
    let started = Instant::now();
    ensure_working_memory(&ds)?;
    obs.stage("preparing");
    let prep = prepare_in_place(&mut ds, &opts.prepare)?;
    let (file, mut summary) = compress_prepared(&ds, prep, started, storage, opts, obs)?;
    notes.append(&mut summary.notes);
    summary.notes = notes;
    Ok((file, summary))
}

/// Refuses a dataset whose compression needs more memory than the machine has left, beyond the
/// dataset itself (already held): see [`crate::memory`] for the estimates.
fn ensure_working_memory(ds: &Dataset) -> Result<()> {
    use crate::memory::{GRID_WORK, MESH_FIXED, MESH_WORK, ensure};
    let n = ds.points.len() as u64;
    let need = match &ds.cells {
        Some(_) => MESH_WORK * n + MESH_FIXED,
        None => GRID_WORK * n,
    };
    ensure(&ds.source, need, &format!("compressing these {n} samples"))
}

/// Compresses a dataset already in memory (the demo's sampled tangle-cube, tests).
pub fn compress_dataset(
    ds: &Dataset,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
) -> Result<(NifFile, Summary)> {
    let started = Instant::now();
    let storage = check_options(opts)?;
    obs.stage("preparing");
    let prep = prepare(ds, &opts.prepare)?;
    compress_prepared(ds, prep, started, storage, opts, obs)
}

/// Refuses impossible sizes before any work; returns how the weights are stored.
fn check_options(opts: &CompressOptions) -> Result<Storage> {
    if !(opts.ratio.is_finite() && opts.ratio > 0.0) {
        return Err(Error::BadInput(format!(
            "--ratio {} must be a positive number",
            opts.ratio
        )));
    }
    if let Some(r) = opts.byte_ratio.filter(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(Error::BadInput(format!(
            "--byte-ratio {r} must be a positive number"
        )));
    }
    if let Some(r) = opts.domain_ratio.filter(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(Error::BadInput(format!(
            "--domain-ratio {r} must be a positive number"
        )));
    }
    if let Some(t) = opts.time.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(Error::BadInput(format!(
            "--time {t} must be a positive number of seconds"
        )));
    }
    // Counts that must be at least 1: zero would train nothing, or divide by zero later.
    for (flag, v) in [
        ("--steps", opts.steps),
        ("--epochs", opts.epochs),
        ("--batch", opts.batch),
        ("--width", opts.width),
        ("--checkpoint-every", opts.checkpoint_every),
        ("--sdf-samples", Some(opts.sdf_samples)),
    ] {
        if v == Some(0) {
            return Err(Error::BadInput(format!("{flag} must be at least 1")));
        }
    }
    if let Some(n) = opts.lipschitz_bricks.filter(|&n| n != 0) {
        crate::bricks::check_per_axis(n)?;
    }
    if let DomainChoice::Obj(surface) = &opts.domain
        && !surface.is_file()
    {
        return Err(Error::BadInput(format!(
            "--domain {}: no such file",
            surface.display()
        )));
    }
    Storage::from_bits(opts.bits.unwrap_or(32))
}

/// Whether `path` names a headerless raw file (`.raw`, `.bin`), which the readers read by a
/// layout given with it.
fn is_raw(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("raw") || e.eq_ignore_ascii_case("bin"))
}

/// The pipeline after [`prepare`]. `ds` may have had its samples moved into `prep`
/// ([`prepare_in_place`]): only its grid, cells, source and field are read here.
fn compress_prepared(
    ds: &Dataset,
    mut prep: Prepared,
    started: Instant,
    storage: Storage,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
) -> Result<(NifFile, Summary)> {
    let mut notes = prep.notes.clone();
    for n in &notes {
        obs.note(n);
    }
    let samples = prep.values.len();
    let unstructured = ds.grid.is_none();
    let source_bytes = 4 * samples + if unstructured { 12 * samples } else { 0 };
    // `--domain auto` on a mesh: the box or the sphere where one is the boundary, decided now so
    // that a file without a domain network gives the values every byte.
    let mut fit = None;
    let choice = match opts.domain {
        DomainChoice::Auto if !prep.complete_grid && prep.cells.is_some() => {
            obs.stage("extracting boundary");
            let mesh = boundary_of(ds, &prep, obs)?;
            let f = AnalyticFit::new(mesh, &prep, opts.seed)?;
            let exact = f.exact();
            if exact {
                let n = format!(
                    "the boundary is its bounding {}: sign accuracy {:.4} within 0.01 r, volume \
                     IoU {:.4}, so the domain is analytic and no domain network is trained (pass \
                     --domain neural for one)",
                    f.best.name, f.best.score.near_accuracy, f.best.score.iou
                );
                obs.note(&n);
                notes.push(n);
            } else {
                let n = format!(
                    "the analytic domain nearest the boundary, the {}, scores sign accuracy \
                     {:.4} within 0.01 r and volume IoU {:.4}: a domain network is trained and \
                     kept where it scores higher",
                    f.best.name, f.best.score.near_accuracy, f.best.score.iou
                );
                obs.note(&n);
                notes.push(n);
            }
            fit = Some(f);
            // `Auto` with an exact fit: `build_domain` takes the fitted shape.
            if exact {
                DomainChoice::Auto
            } else {
                DomainChoice::Neural
            }
        }
        ref other => other.clone(),
    };
    // Whether the file will hold a domain network too (its share of bytes and time).
    let neural_domain = match choice {
        DomainChoice::Auto => !prep.complete_grid && prep.cells.is_some() && fit.is_none(),
        DomainChoice::Neural | DomainChoice::Obj(_) => true,
        DomainChoice::Box | DomainChoice::Sphere => false,
    };
    let range = f64::from(prep.norm.vmax - prep.norm.vmin);
    let goal = opts.target.map(|t| t.goal_db(range)).transpose()?;

    // The value network's size: parameters for `ratio`, or bytes for `byte_ratio`. Of a file
    // that also holds a domain network, the value network gets the share of the bytes that the
    // values have of the source (4 of 16 per point).
    // Under `--byte-ratio`, the bricks per axis whose bytes were set aside.
    let mut reserved_bricks = None;
    let budget = match opts.byte_ratio {
        None => Budget::Params(nif_core::nets::budget_for_ratio(samples, 1, opts.ratio)?),
        Some(r) => {
            let total = (source_bytes as f64 / r) as usize;
            let share = if neural_domain { 0.25 } else { 1.0 };
            let (bytes, bricks) =
                crate::bricks::value_budget(opts.lipschitz_bricks, total, HEADER_ESTIMATE, share);
            reserved_bricks = Some(bricks);
            Budget::Bytes(bytes)
        }
    };
    let between = between_samples(ds, &prep, opts.seed);
    let fourier = match opts.fourier {
        Some(l) => l,
        // Deterministic for a seed and thread count, so `--resume` finds the same L again.
        None => choose_fourier(&prep, &between, budget, storage, opts, obs, &mut notes)?,
    };
    let mut search = Vec::new();
    let (spec, storage, larger) = match goal {
        None => (value_spec(opts, budget, fourier, storage)?, storage, None),
        Some(goal) => {
            let target = opts.target.unwrap_or(Target::Psnr(goal));
            search_value_size(
                &prep,
                target,
                goal,
                budget,
                fourier,
                storage,
                opts,
                obs,
                &mut search,
            )?
        }
    };
    if let Budget::Params(b) = budget
        && spec.parameters() > b
        && goal.is_none()
    {
        let n = format!(
            "the value network has {} parameters, over the budget of {b} for ratio {}",
            spec.parameters(),
            opts.ratio
        );
        obs.note(&n);
        notes.push(n);
    }
    let time_share = if neural_domain { 0.7 } else { 1.0 };
    let t = Instant::now();
    let mut spec = spec;
    let mut storage = storage;
    let mut attempt = 0;
    let mut shrinks = 0;
    // Of the full runs of a search by target: the smallest that met it, and the largest that
    // missed (stored bytes, score and storage), which brackets the next size at that storage.
    let mut kept: Option<FullRun> = None;
    let mut missed: Option<(f64, f64, Storage)> = None;
    let mut misses: Vec<(f64, f64, Storage)> = Vec::new();
    let (value, vm, report, fine_tune, cfg, obs) = loop {
        let mut value = ValueNet::init(spec, opts.seed)?;
        let mut cfg = train_config(opts, Role::Value, samples, spec.parameters());
        if let Some(t) = opts.time {
            let probe = |c: &TrainConfig| {
                let mut probe = value.clone();
                train_value(
                    &mut probe,
                    &prep.points,
                    &prep.values,
                    c,
                    None,
                    &mut Stopper::new(),
                )
            };
            cap_to_time(&mut cfg, t * time_share, samples, probe, &mut notes, obs)?;
        }
        obs.stage("training value network");
        // Each full run of a search keeps a checkpoint of its own: the search is deterministic
        // for a seed and thread count, so a resumed search meets its runs again in order.
        let path = run_checkpoint_path(&opts.output, "value", attempt + shrinks);
        let resume = load_checkpoint_at(opts, &path)?;
        let mut bridge = Bridge {
            obs,
            role: Role::Value,
            path,
        };
        let report = train_value(
            &mut value,
            &prep.points,
            &prep.values,
            &cfg,
            resume.as_ref(),
            &mut bridge,
        )?;
        let trained = goal.map(|_| value.clone());
        let mut fine_tune = store_value(&mut value, storage, &prep, &cfg, opts, &mut bridge)?;
        let mut vm = value_metrics(&value, &prep.points, &prep.values)?;
        let (Some(goal), Some(target), Some(trained)) = (goal, opts.target, &trained) else {
            break (value, vm, report, fine_tune, cfg, bridge.obs);
        };
        // The smallest bit width that still meets the target, from the network just trained.
        bridge.obs.stage("choosing the bit width");
        if let Some((net, s, m, ft)) = fewer_bits(
            trained,
            (storage, &vm),
            target,
            goal,
            &prep,
            &cfg,
            opts,
            &mut bridge,
        )? {
            (value, storage, vm, fine_tune) = (net, s, m, ft);
        }
        let reached = target.score(&vm);
        let now = storage.value_bytes(&value.spec) as f64;
        if reached >= goal {
            if kept.as_ref().is_none_or(|k| now < k.bytes) {
                kept = Some(FullRun {
                    bytes: now,
                    value: value.clone(),
                    metrics: vm,
                    report: report.clone(),
                    fine_tune,
                    cfg: cfg.clone(),
                    storage,
                });
            }
        } else {
            if missed.is_none_or(|(b, _, s)| s != storage || now > b) {
                missed = Some((now, reached, storage));
            }
            misses.push((now, reached, storage));
        }
        // A miss (short trials underrate what capacity gives a full run): train again, larger
        // by the miss at the slope two misses measured (else RETRY_DB_PER_DOUBLING) and a
        // margin, and at least at the smallest size a trial predicted to meet the target.
        let grow = (reached < goal && kept.is_none() && attempt < MAX_RETRIES)
            .then(|| {
                let at_storage: Vec<(f64, f64)> = misses
                    .iter()
                    .filter(|m| m.2 == storage)
                    .map(|&(b, score, _)| (b, score))
                    .collect();
                let doublings =
                    (goal - reached) / retry_db_per_doubling(&at_storage) + RETRY_MARGIN;
                let jump = (now * doublings.exp2()).ceil() as usize;
                let floor = larger.as_ref().map_or(0, |l| storage.value_bytes(l));
                value_spec(opts, Budget::Bytes(jump.max(floor)), fourier, storage).ok()
            })
            .flatten()
            .filter(|l| l.parameters() > value.spec.parameters());
        // Met by more than OVERSHOOT_DB (the trials' sizes are coarse): train once more,
        // smaller, aimed at SHRINK_AIM_DB over the goal, and keep whichever meets it smaller.
        let overshot =
            reached >= goal + OVERSHOOT_DB && shrinks < MAX_SHRINKS && opts.time.is_none();
        let shrink = overshot
            .then(|| {
                // A miss brackets only at the same storage (fewer bits hold more parameters).
                let missed = missed
                    .filter(|m| m.2 == storage)
                    .map(|(b, score, _)| (b, score));
                let bytes = shrunk_bytes(goal + SHRINK_AIM_DB, (now, reached), missed);
                value_spec(opts, Budget::Bytes(bytes), fourier, storage)
                    .ok()
                    .filter(|l| {
                        let b = storage.value_bytes(l) as f64;
                        l.parameters() < value.spec.parameters()
                            && missed.is_none_or(|(m, _)| b > m)
                    })
            })
            .flatten();
        let (l, n) = match (grow, shrink) {
            (Some(l), _) => {
                attempt += 1;
                let n = format!(
                    "the full training reached {reached:.2} dB of {goal:.2}: training again at {} \
                     parameters ({} bytes)",
                    l.parameters(),
                    storage.value_bytes(&l)
                );
                (l, n)
            }
            (None, Some(l)) => {
                shrinks += 1;
                let n = format!(
                    "the full training reached {reached:.2} dB of {goal:.2}, {:.2} dB over: \
                     training again, smaller, at {} parameters ({} bytes)",
                    reached - goal,
                    l.parameters(),
                    storage.value_bytes(&l)
                );
                (l, n)
            }
            (None, None) => {
                // The smallest run that met the target, or this one.
                if let Some(k) = kept.take().filter(|k| k.bytes < now || reached < goal) {
                    if reached < goal {
                        let n = format!(
                            "the smaller network reached {reached:.2} dB of {goal:.2}: keeping the \
                             one of {} parameters ({:.2} dB)",
                            k.value.spec.parameters(),
                            target.score(&k.metrics)
                        );
                        bridge.obs.note(&n);
                        notes.push(n);
                    }
                    storage = k.storage;
                    break (k.value, k.metrics, k.report, k.fine_tune, k.cfg, bridge.obs);
                }
                break (value, vm, report, fine_tune, cfg, bridge.obs);
            }
        };
        bridge.obs.note(&n);
        notes.push(n);
        spec = l;
    };
    let value_train_seconds = t.elapsed().as_secs_f64();

    // The domain.
    let t = Instant::now();
    let domain_bytes = match budget {
        Budget::Bytes(b) => Some(b * 3),
        Budget::Params(_) => None,
    };
    let plan = DomainPlan::new(
        // Every input point, dropped ones included.
        prep.values.len() + prep.dropped,
        domain_bytes,
        storage,
        1.0 - time_share,
        opts,
    )?;
    // The bricks' data side now, while the cells exist: they go once the boundary is out.
    // Under `--byte-ratio`, the bricks whose bytes were set aside; otherwise as the network's
    // bytes ask.
    let bricks_per_axis = match reserved_bricks {
        Some(n) => n,
        None => crate::bricks::per_axis_for(
            opts.lipschitz_bricks,
            value_tensor_bytes(&value, &prep, storage)?,
        ),
    };
    let brick_data = crate::bricks::data_side(ds, &prep, bricks_per_axis)?;
    let (domain, domain_name, sdf_metrics_out) = build_domain(
        ds,
        &mut prep,
        opts,
        DomainTask { choice, fit, plan },
        obs,
        &mut notes,
        &mut search,
    )?;
    let domain_seconds = t.elapsed().as_secs_f64();

    let scene = value_scene(value, domain, &prep);
    if prep.points.is_empty() {
        return Err(Error::BadInput("the dataset has no points".into()));
    }
    scene.validate()?;
    let mut file = stored_file(scene, storage);
    let (vp, dp) = file.parameters();
    let (value_bytes, domain_bytes) = file.tensor_bytes()?;
    obs.stage("measuring local Lipschitz bounds");
    debug_assert_eq!(
        bricks_per_axis,
        reserved_bricks
            .unwrap_or_else(|| crate::bricks::per_axis_for(opts.lipschitz_bricks, value_bytes))
    );
    let mut bricks = crate::bricks::attach(&mut file.scene, bricks_per_axis, brick_data)?;
    // The default's bricks are bytes for speed: kept only where they promise some. Under
    // `--byte-ratio` their bytes were set aside before the network was sized, so they stay.
    if opts.lipschitz_bricks.is_none() && opts.byte_ratio.is_none() && bricks.is_some() {
        let proxy = crate::bricks::keep_if_useful(&mut file.scene);
        if file.scene.bricks.is_none() {
            bricks = None;
            let n = format!(
                "local Lipschitz bricks not stored: {bricks_per_axis}³ would save under 2 % of \
                 the queries here (query proxy {proxy:.3}, 1 = none saved); \
                 --lipschitz-bricks {bricks_per_axis} stores them anyway"
            );
            obs.note(&n);
            notes.push(n);
        }
    }
    let target_met = goal.zip(opts.target).map(|(g, t)| t.score(&vm) >= g - 1e-9);
    let mut summary = Summary {
        samples,
        value_parameters: vp,
        domain_parameters: dp,
        parameters: vp + dp,
        ratio: samples as f64 / vp.max(1) as f64,
        value_bytes,
        domain_bytes,
        bits: storage.bits(),
        fourier,
        value_steps: report.steps,
        fine_tune_steps: fine_tune,
        psnr_db: vm.psnr_db,
        max_abs_error: vm.max_abs_error,
        mean_abs_error: vm.mean_abs_error,
        max_abs_error_data: vm.max_abs_error * range * 0.5,
        sdf_sign_accuracy: sdf_metrics_out.map(|m| m.0),
        sdf_mean_abs_error: sdf_metrics_out.map(|m| m.1),
        domain: domain_name,
        value_train_seconds,
        domain_seconds,
        search,
        target_met,
        notes,
        lipschitz_bricks: bricks,
        ..Default::default()
    };
    if target_met == Some(false) {
        let n = format!(
            "the target was not met: reached {:.2} dB where {:.2} dB was asked (on the target's \
             scale); the search's trials are in the summary",
            opts.target.map_or(0.0, |t| t.score(&vm)),
            goal.unwrap_or_default()
        );
        obs.note(&n);
        summary.notes.push(n);
    }
    file.meta.provenance = serde_json::json!({
        "source": source_name(&ds.source),
        "field": ds.field,
        "samples": samples,
        "structured": ds.grid.is_some(),
        "created_by": nif_core::weights::created_by(),
    });
    if let Some((dims, dtype)) = opts.read.raw.filter(|_| is_raw(&ds.source)) {
        // A raw source has no header: `nif eval` and `nif baselines` read it by this layout.
        file.meta.provenance["raw"] = serde_json::json!({ "dims": dims, "dtype": dtype.name() });
    }
    file.meta.training = serde_json::json!({
        "preset": format!("{:?}", opts.preset).to_lowercase(),
        "seed": opts.seed,
        "value": {
            "steps": report.steps,
            "batch": cfg.batch,
            "lr": format!("{:e}", cfg.lr),
            "fine_tune_steps": fine_tune,
        },
    });
    finish_sizes(&mut file, &mut summary, source_bytes, started)?;
    Ok((file, summary))
}

/// Stores the summary's numbers in the file, then fills in the file's size and byte ratio from
/// the bytes it serialises to. The stored metrics hold the source's bytes, not the file's own
/// size (which depends on the metrics' digits and the header's padding): a reader has the file's
/// length, so the size printed is the size written.
fn finish_sizes(
    file: &mut NifFile,
    summary: &mut Summary,
    source_bytes: usize,
    started: Instant,
) -> Result<()> {
    summary.seconds = started.elapsed().as_secs_f64();
    file.meta.metrics = stored_metrics(summary, source_bytes);
    summary.file_bytes = file.to_bytes()?.len();
    summary.byte_ratio = source_bytes as f64 / summary.file_bytes as f64;
    Ok(())
}

/// The numbers of a summary the file keeps (its notes and search stay in the summary): five
/// significant digits, as every byte of the header counts against the byte ratio. The byte ratio
/// is the source's bytes over the file's length, which the file does not store.
fn stored_metrics(s: &Summary, source_bytes: usize) -> serde_json::Value {
    let round = |v: f64| {
        if v == 0.0 || !v.is_finite() {
            return v;
        }
        let scale = 10f64.powi(4 - v.abs().log10().floor() as i32);
        (v * scale).round() / scale
    };
    // What the header already says (shapes, bits, the domain) is not repeated.
    let mut m = serde_json::json!({
        "parameters": s.parameters,
        "ratio": round(s.ratio),
        "source_bytes": source_bytes,
        "seconds": round(s.seconds),
    });
    if s.value_parameters > 0 {
        m["psnr_db"] = round(s.psnr_db).into();
        m["max_abs_error"] = round(s.max_abs_error).into();
        m["mean_abs_error"] = round(s.mean_abs_error).into();
    }
    if let (Some(a), Some(e)) = (s.sdf_sign_accuracy, s.sdf_mean_abs_error) {
        m["sdf_sign_accuracy"] = round(a).into();
        m["sdf_mean_abs_error"] = round(e).into();
    }
    m
}

/// The bytes the value network's tensors take in the file (what sizes the bricks), before the
/// domain exists.
fn value_tensor_bytes(value: &ValueNet, prep: &Prepared, storage: Storage) -> Result<usize> {
    let sphere = DomainSdf::Analytic(AnalyticSdf::Sphere {
        centre: prep.norm.centre,
        radius: prep.norm.radius,
    });
    let scene = value_scene(value.clone(), sphere, prep);
    Ok(stored_file(scene, storage).tensor_bytes()?.0)
}

/// The scene of a trained value network in `domain`: `prep`'s normalisation, δ and L, the
/// isovalue halfway through the value range, no bricks yet.
fn value_scene(value: ValueNet, domain: DomainSdf, prep: &Prepared) -> Scene {
    Scene {
        value: ValueField::Net(value),
        domain,
        norm: prep.norm,
        iso: 0.5 * (prep.norm.vmin + prep.norm.vmax),
        lipschitz: prep.lipschitz,
        step_delta: prep.step_delta,
        bricks: None,
    }
}

/// A file for `scene` stored as `storage` says.
fn stored_file(scene: Scene, storage: Storage) -> NifFile {
    let (v, d) = (
        match &scene.value {
            ValueField::Net(n) => Some(n.spec),
            ValueField::Analytic(_) => None,
        },
        match &scene.domain {
            DomainSdf::Net(n) => Some(n.spec),
            DomainSdf::Analytic(_) => None,
        },
    );
    let mut file = NifFile::new(scene, storage.precision);
    file.meta.quantisation = storage.quantisation(v.as_ref(), d.as_ref());
    file
}

/// How big a network may be: parameters (`--ratio`) or bytes of its tensors (`--byte-ratio`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// Parameters.
    Params(usize),
    /// Bytes of the network's tensors as stored, header entries included.
    Bytes(usize),
}

/// The value network for `budget` at L = `fourier`, sized as `opts.preset` (and `--blocks`,
/// `--width`) say.
fn value_spec(
    opts: &CompressOptions,
    budget: Budget,
    fourier: u32,
    storage: Storage,
) -> Result<ValueNetSpec> {
    let of_params = |p: usize| -> Result<ValueNetSpec> {
        let mut spec = value_spec_for(opts.preset, p, fourier)?;
        if let Some(b) = opts.blocks {
            spec = nif_core::ValueNetSpec::widest(p, b, fourier, spec.omega0)?;
        }
        Ok(spec)
    };
    let mut spec = match budget {
        Budget::Params(p) => of_params(p)?,
        Budget::Bytes(bytes) => {
            largest_fitting(bytes, |p| of_params(p).ok(), |s| storage.value_bytes(s)).ok_or_else(
                || {
                    Error::BadInput(format!(
                        "no value network with L = {fourier} fits in {bytes} bytes at {} bits; \
                         ask for a lower --byte-ratio",
                        storage.bits()
                    ))
                },
            )?
        }
    };
    if let Some(w) = opts.width {
        spec.width = w;
    }
    spec.validate()?;
    Ok(spec)
}

/// The network of the largest parameter budget whose bytes fit `bytes`: `of(p)` sizes one for a
/// budget of `p` parameters (`None` if none fits), `bytes_of` counts its bytes. Bisection over
/// the budget, which the bytes grow with.
pub(crate) fn largest_fitting<S>(
    bytes: usize,
    of: impl Fn(usize) -> Option<S>,
    bytes_of: impl Fn(&S) -> usize,
) -> Option<S> {
    let fits = |p: usize| of(p).filter(|s| bytes_of(s) <= bytes);
    // A parameter never takes less than a bit, so 8 per byte bounds the search.
    let (mut lo, mut hi) = (1usize, 8 * bytes.max(1) + 64);
    let mut best = None;
    // The smallest networks of a family need tens of parameters: find one that fits first.
    while lo <= hi {
        let mid = lo + (hi - lo) / 2;
        match fits(mid) {
            Some(s) => {
                best = Some(s);
                lo = mid + 1;
            }
            None if of(mid).is_none() => lo = mid + 1,
            None => hi = mid - 1,
        }
    }
    best
}

/// Quantises (and fine-tunes) or rounds the trained value network to how the file stores it,
/// so the metrics measure the file; returns the fine-tune's steps.
fn store_value(
    net: &mut ValueNet,
    storage: Storage,
    prep: &Prepared,
    cfg: &TrainConfig,
    opts: &CompressOptions,
    obs: &mut dyn Observer,
) -> Result<usize> {
    match storage.quantisation(Some(&net.spec), None) {
        None => {
            let mut theta = net.flat_params();
            quantise::round_all(&mut theta, storage.precision);
            net.set_flat_params(&theta)?;
            Ok(0)
        }
        Some(q) => {
            let steps = opts
                .fine_tune_steps
                .unwrap_or_else(|| fine_tune_steps(cfg.total_steps(prep.values.len())));
            let ft = (steps > 0).then(|| quantise::fine_tune_config(cfg, prep.values.len(), steps));
            quantise::quantise_value(
                net,
                &q,
                storage.precision,
                &prep.points,
                &prep.values,
                ft.as_ref().map(|c| (c, quantise::FineTune::default())),
                obs,
            )?;
            Ok(steps)
        }
    }
}

/// The bit width a search by target starts from when `--bits` is not given (BENCHMARKS.md,
/// "Quantised weights": 8 bits gave the best PSNR per byte).
pub const SEARCH_BITS: u32 = 8;

/// Samples a search's trials are scored on at most (a random subset beyond): scoring every
/// sample of a large grid would cost more than a trial's training.
const TRIAL_SCORE_SAMPLES: usize = 1 << 20;

/// Trials of a search never run fewer steps than this.
const MIN_TRIAL_STEPS: usize = 1_000;

/// Up to `max` of the prepared samples, a seeded random subset when there are more.
fn subsample(prep: &Prepared, max: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<f32>) {
    use rand::SeedableRng;
    use rand::seq::index::sample;
    let n = prep.values.len();
    if n <= max {
        return (prep.points.clone(), prep.values.clone());
    }
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed ^ 0x5355_4253);
    let mut idx = sample(&mut rng, n, max).into_vec();
    idx.sort_unstable();
    (
        idx.iter().map(|&i| prep.points[i]).collect(),
        idx.iter().map(|&i| prep.values[i]).collect(),
    )
}

/// Finds the value network for `target` (short trials, [`crate::train::search`]) and the storage
/// the search ran at: `--bits` if given, else [`SEARCH_BITS`].
#[expect(
    clippy::too_many_arguments,
    reason = "the pipeline's state, passed down once"
)]
fn search_value_size(
    prep: &Prepared,
    target: Target,
    goal: f64,
    budget: Budget,
    fourier: u32,
    storage: Storage,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
    search: &mut Vec<Trial>,
) -> Result<(ValueNetSpec, Storage, Option<ValueNetSpec>)> {
    let storage = match opts.bits {
        Some(_) => storage,
        None => Storage::from_bits(SEARCH_BITS)?,
    };
    let n = prep.values.len();
    let (sp, sv) = subsample(prep, TRIAL_SCORE_SAMPLES, opts.seed);
    let start = match budget {
        Budget::Bytes(b) => b,
        Budget::Params(p) => value_spec(opts, Budget::Params(p), fourier, Storage::F32)
            .map_or(4 * p, |s| Storage::F32.value_bytes(&s)),
    };
    // The full run's steps, for the network the search starts from.
    let start_parameters =
        value_spec(opts, Budget::Bytes(start), fourier, storage).map_or(0, |s| s.parameters());
    let full = train_config(opts, Role::Value, n, start_parameters).total_steps(n);
    let mut trial = |bytes: usize, steps: usize| -> Result<Option<TrialScore>> {
        let Ok(spec) = value_spec(opts, Budget::Bytes(bytes), fourier, storage) else {
            return Ok(None);
        };
        obs.stage(&format!(
            "trial: value network of {} parameters ({} bytes at {} bits), {steps} steps",
            spec.parameters(),
            storage.value_bytes(&spec),
            storage.bits()
        ));
        let mut net = ValueNet::init(spec, opts.seed)?;
        let mut cfg = train_config(opts, Role::Value, n, spec.parameters());
        cfg.max_steps = Some(steps);
        cfg.epochs = cfg.epochs.max(steps.div_ceil(cfg.steps_per_epoch(n)));
        cfg.checkpoint_every = None;
        let trained = train_value(
            &mut net,
            &prep.points,
            &prep.values,
            &cfg,
            None,
            &mut Silent,
        )
        .and_then(|_| {
            let trial_opts = CompressOptions {
                fine_tune_steps: Some(fine_tune_steps(steps)),
                ..opts.clone()
            };
            store_value(&mut net, storage, prep, &cfg, &trial_opts, &mut Silent)
        });
        // A trial that diverges scores nothing.
        let score = match trained {
            Ok(_) => target.score(&value_metrics(&net, &sp, &sv)?),
            Err(_) => 0.0,
        };
        let trial = Trial {
            role: "value".into(),
            bytes: storage.value_bytes(&spec),
            parameters: spec.parameters(),
            steps,
            score,
        };
        Ok(Some(trial.record(search)))
    };
    let choice = search_bytes(goal, start, 4 * n, full, MIN_TRIAL_STEPS, &mut trial)?;
    if choice.out_of_reach {
        let range = f64::from(prep.norm.vmax - prep.norm.vmin);
        // The best of the shortest trials, which the gap is measured against.
        let value = || search.iter().filter(|t| t.role == "value");
        let shortest = value().map(|t| t.steps).min().unwrap_or(0);
        let best = value()
            .filter(|t| t.steps == shortest)
            .max_by(|a, b| a.score.total_cmp(&b.score));
        let tried = best.map_or_else(String::new, |t| {
            format!(
                " Its best trial ({} bytes, {} steps) scored {}, and a full run adds about \
                 {:.1} dB to a trial.",
                t.bytes,
                t.steps,
                target.in_own_terms(t.score, range),
                choice.gap
            )
        });
        return Err(Error::BadInput(format!(
            "{} is out of reach: even gaining {OPTIMISTIC_DB_PER_DOUBLING} dB for every doubling \
             of its bytes, more than any dataset measured here, a network as large as the data \
             itself ({} bytes, 4 a sample) would reach about {}.{tried} Ask for less, or size the file with \
             --ratio or --byte-ratio.",
            target.flag(),
            4 * n,
            target.in_own_terms(choice.predicted, range)
        )));
    }
    let spec = value_spec(opts, Budget::Bytes(choice.bytes), fourier, storage)?;
    let larger = choice
        .larger
        .and_then(|b| value_spec(opts, Budget::Bytes(b), fourier, storage).ok());
    obs.note(&format!(
        "sized for the target ({goal:.2} dB on its scale): {} parameters, {} bytes at {} bits, \
         predicted {:.2} dB ({:+.2} dB over a trial)",
        spec.parameters(),
        storage.value_bytes(&spec),
        storage.bits(),
        choice.predicted,
        choice.gap
    ));
    Ok((spec, storage, larger))
}

/// After the full training at the search's bit width: the smallest bit width that still meets the
/// target, from the same float network (`trained`), each quantised and fine-tuned anew; more bits
/// (up to f16) where the search's width misses. `None` when `--bits` was given or nothing is
/// better than the network already stored.
#[expect(
    clippy::too_many_arguments,
    reason = "the pipeline's state, passed down once"
)]
fn fewer_bits(
    trained: &ValueNet,
    stored: (Storage, &ValueMetrics),
    target: Target,
    goal: f64,
    prep: &Prepared,
    cfg: &TrainConfig,
    opts: &CompressOptions,
    obs: &mut dyn Observer,
) -> Result<Option<(ValueNet, Storage, ValueMetrics, usize)>> {
    let (storage, metrics) = stored;
    let Some(bits) = storage.bits.filter(|_| opts.bits.is_none()) else {
        return Ok(None);
    };
    let met = |m: &ValueMetrics| target.score(m) >= goal;
    let mut try_bits = |b: u32| -> Result<(ValueNet, Storage, ValueMetrics, usize)> {
        let s = Storage::from_bits(b)?;
        let mut net = trained.clone();
        let ft = store_value(&mut net, s, prep, cfg, opts, obs)?;
        let m = value_metrics(&net, &prep.points, &prep.values)?;
        Ok((net, s, m, ft))
    };
    let mut best = None;
    if met(metrics) {
        for b in (MIN_SEARCH_BITS..bits).rev() {
            let r = try_bits(b)?;
            if !met(&r.2) {
                break;
            }
            best = Some(r);
        }
    } else {
        for b in [bits + 1, bits + 2, 16] {
            let r = try_bits(b)?;
            if met(&r.2) {
                best = Some(r);
                break;
            }
        }
    }
    Ok(best)
}

/// Full trainings a search by target adds after a miss, at most.
const MAX_RETRIES: usize = 2;

/// What a doubling of the value network's bytes adds to a full run, dB, for the retry after a
/// miss: 7.5 on hydrogen between byte ratios 224 and 110 at f32 (BENCHMARKS.md, "Step 10"),
/// rounded down so that the retry errs large.
const RETRY_DB_PER_DOUBLING: f64 = 6.0;

/// Doublings a retry adds beyond the miss, so that it does not miss again by a hair.
const RETRY_MARGIN: f64 = 0.25;

/// The least slope a retry assumes, dB a doubling, so that two noisy misses that barely differ
/// do not send it to a giant network: neghip gains 1.6 dB a doubling near 30 dB.
const MIN_RETRY_DB_PER_DOUBLING: f64 = 1.0;

/// What a doubling of the bytes adds to a full run, for the next retry: the slope between the
/// two largest misses (`(bytes, score)`, one storage), within [`MIN_RETRY_DB_PER_DOUBLING`] and
/// [`RETRY_DB_PER_DOUBLING`]; [`RETRY_DB_PER_DOUBLING`] with fewer than two, or where the larger
/// scored no better (noise says nothing of the slope).
fn retry_db_per_doubling(misses: &[(f64, f64)]) -> f64 {
    let mut by_bytes = misses.to_vec();
    by_bytes.sort_by(|a, b| a.0.total_cmp(&b.0));
    match by_bytes[..] {
        [.., (b1, s1), (b2, s2)] if b2 > b1 && s2 > s1 => {
            ((s2 - s1) / (b2 / b1).log2()).clamp(MIN_RETRY_DB_PER_DOUBLING, RETRY_DB_PER_DOUBLING)
        }
        _ => RETRY_DB_PER_DOUBLING,
    }
}

/// A full run that meets its target by more than this (dB on the target's scale) is followed by
/// one smaller run ([`shrunk_bytes`]): the issue's "within 0.5 dB".
const OVERSHOOT_DB: f64 = 0.5;

/// Where the smaller run aims: this far over the goal, so that its spread still meets it.
const SHRINK_AIM_DB: f64 = 0.2;

/// What a halving of the bytes takes from a full run, dB, for the smaller run when no missed
/// full run brackets it: the 7.5 measured on hydrogen (see [`RETRY_DB_PER_DOUBLING`]), so that
/// the step down errs small.
const SHRINK_DB_PER_DOUBLING: f64 = 7.5;

/// Smaller full runs a search by target adds after an overshoot, at most.
const MAX_SHRINKS: usize = 1;

/// A full run of a search by target, kept while another is tried.
struct FullRun {
    /// Its value tensors' stored bytes.
    bytes: f64,
    value: ValueNet,
    metrics: ValueMetrics,
    report: crate::train::TrainReport,
    fine_tune: usize,
    cfg: TrainConfig,
    storage: Storage,
}

/// The bytes of the smaller run after `met = (bytes, score)` overshot `aim`: interpolated in
/// log(bytes) towards the largest run that missed (`missed`), where one brackets the aim, else
/// down by the excess at [`SHRINK_DB_PER_DOUBLING`].
fn shrunk_bytes(aim: f64, met: (f64, f64), missed: Option<(f64, f64)>) -> usize {
    let (mb, ms) = met;
    let bytes = match missed {
        Some((lb, ls)) if ls < aim && ms > ls && lb < mb => {
            let f = (aim - ls) / (ms - ls);
            (lb.ln() + f * (mb.ln() - lb.ln())).exp()
        }
        _ => mb * (-(ms - aim).max(0.0) / SHRINK_DB_PER_DOUBLING).exp2(),
    };
    bytes.ceil() as usize
}

/// The fewest index bits a search by target tries.
const MIN_SEARCH_BITS: u32 = 4;

/// Shortens `cfg` so that training fits in `seconds`: a probe of up to a second and a half (its
/// own short run on a copy of the network, `probe(cfg)`) measures the steps per second here.
fn cap_to_time(
    cfg: &mut TrainConfig,
    seconds: f64,
    samples: usize,
    probe: impl FnOnce(&TrainConfig) -> Result<crate::train::TrainReport>,
    notes: &mut Vec<String>,
    obs: &mut dyn CompressObserver,
) -> Result<()> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(Error::BadInput(format!(
            "--time {seconds} must be a positive number of seconds"
        )));
    }
    let total = cfg.total_steps(samples);
    let mut probe_cfg = cfg.clone();
    probe_cfg.max_steps = Some(total.min(2_000));
    probe_cfg.checkpoint_every = None;
    probe_cfg.progress_every = 20;
    let r = probe(&probe_cfg)?;
    let rate = r.steps as f64 / r.seconds.max(1e-6);
    let fit = ((seconds - r.seconds).max(0.0) * rate * 0.95) as usize;
    if fit < total {
        let steps = fit.max(100);
        cfg.max_steps = Some(steps);
        let n = format!(
            "--time {seconds} s: {steps} of {total} steps fit at {rate:.0} steps/s; rerun with \
             --steps {steps} to reproduce this network"
        );
        obs.note(&n);
        notes.push(n);
    }
    Ok(())
}

/// An observer that stops a run after a second and a half (the probe of [`cap_to_time`]).
struct Stopper(Instant);

impl Stopper {
    fn new() -> Self {
        Self(Instant::now())
    }
}

impl Observer for Stopper {
    fn progress(&mut self, _p: &Progress) -> Control {
        if self.0.elapsed().as_secs_f64() > 1.5 {
            Control::Stop
        } else {
            Control::Continue
        }
    }
}

/// The quantisation-aware fine-tune's default length: a tenth of the main run, 500 to 10,000
/// steps (BENCHMARKS.md, "Quantised weights").
pub fn fine_tune_steps(main_steps: usize) -> usize {
    (main_steps / 10).clamp(500, 10_000)
}

/// The Fourier frequencies `fourier: None` chooses from, first the default.
pub const FOURIER_CANDIDATES: [u32; 5] = [nif_core::nets::DEFAULT_FOURIER, 6, 4, 2, 0];

/// Optimiser steps of each candidate's trial run.
const FOURIER_TRIAL_STEPS: usize = 4_000;

/// Points between the samples where the data's own interpolant is known, to judge a network
/// there: the centre of each cell, where the linear (or trilinear) interpolant is the mean of its
/// nodes. Up to 20,000, drawn in proportion to the cell's size (as a ray meets them); a complete
/// grid's cells are all alike, so its centres are drawn uniformly from the lattice, without
/// building its cells. `None` for a point cloud.
struct Between {
    points: Vec<[f32; 3]>,
    values: Vec<f32>,
    what: &'static str,
}

/// Centres a Fourier choice is judged on.
const BETWEEN_POINTS: usize = 20_000;

fn between_samples(ds: &Dataset, prep: &Prepared, seed: u64) -> Option<Between> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed ^ 0x4c5f_6368_6f6f_7365);
    let (mut points, mut values) = (Vec::new(), Vec::new());
    if let Some(cells) = prep.cells.as_ref().filter(|c| !c.is_empty()) {
        (points, values) = cell_centre_draws(prep, cells, &mut rng);
        return Some(Between {
            points,
            values,
            what: "cell centres",
        });
    }
    let dims = ds.grid.map(|g| g.dims)?;
    if !prep.complete_grid || dims.iter().product::<usize>() != prep.points.len() {
        return None;
    }
    let cells: usize = dims.iter().map(|d| d.saturating_sub(1)).product();
    if cells == 0 {
        return None;
    }
    let at = |i: usize, j: usize, k: usize| i + dims[0] * (j + dims[1] * k);
    for _ in 0..cells.min(BETWEEN_POINTS) {
        let [i, j, k] = [0, 1, 2].map(|a| rng.random_range(0..dims[a] - 1));
        let (mut c, mut v) = ([0f32; 3], 0f32);
        for corner in 0..8 {
            let n = at(i + (corner & 1), j + (corner >> 1 & 1), k + (corner >> 2));
            let p = prep.points[n];
            for a in 0..3 {
                c[a] += p[a] / 8.0;
            }
            v += prep.values[n] / 8.0;
        }
        points.push(c);
        values.push(v);
    }
    Some(Between {
        points,
        values,
        what: "grid cell centres",
    })
}

/// Up to [`BETWEEN_POINTS`] cell centres, drawn in proportion to each cell's size (its box's
/// volume), with the mean of the cell's node values. Two passes over the cells (the total size,
/// then the drawn cells), so that no per-cell table is built: a tetrahedral mesh has ~6 cells per
/// point, and two tables of them cost ~140 bytes per point.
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
        let draws: Vec<f64> = (0..cells.len().min(BETWEEN_POINTS))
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

/// What the provenance calls the source: its file name, never the path as typed (which may be
/// absolute and name the machine's folders and the user).
fn source_name(source: &Path) -> String {
    source
        .file_name()
        .unwrap_or(source.as_os_str())
        .to_string_lossy()
        .into_owned()
}

/// Chooses L. A small network with L = 10 can fit every sample and still ripple or be noise
/// between them (BENCHMARKS.md: disk_out_ref at γ 50 had a sample PSNR of 32.9 dB and an image
/// IoU of 0.17; `nif demo`'s 625-parameter tangle showed a grid pattern). Each candidate that fits
/// the budget trains for [`FOURIER_TRIAL_STEPS`] and is scored between the samples: at the
/// centres of [`between_samples`] when there are cells (a grid's included), else at 1 in 10
/// samples held out of its training. The best PSNR there wins (ties to the larger L).
fn choose_fourier(
    prep: &Prepared,
    between: &Option<Between>,
    budget: Budget,
    storage: Storage,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
    notes: &mut Vec<String>,
) -> Result<u32> {
    use rand::{Rng, SeedableRng};
    let (mut tp, mut tv, mut hp, mut hv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (train_points, train_values, held_points, held_values, checked_on) = match between {
        Some(b) => (&prep.points, &prep.values, &b.points, &b.values, b.what),
        None => {
            let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(opts.seed ^ 0x4c5f_6368_6f6f_7365);
            for (p, v) in prep.points.iter().zip(&prep.values) {
                if rng.random_range(0..10) == 0 {
                    hp.push(*p);
                    hv.push(*v);
                } else {
                    tp.push(*p);
                    tv.push(*v);
                }
            }
            (&tp, &tv, &hp, &hv, "held-out samples")
        }
    };
    if held_points.len() < 20 {
        return Ok(nif_core::nets::DEFAULT_FOURIER);
    }
    obs.stage("choosing Fourier L between the samples");
    let mut best: Option<(u32, f64)> = None;
    let mut tried = Vec::new();
    for l in FOURIER_CANDIDATES {
        let Ok(spec) = value_spec(opts, budget, l, storage) else {
            continue;
        };
        if let Budget::Params(b) = budget
            && spec.parameters() > b
        {
            continue;
        }
        let mut net = ValueNet::init(spec, opts.seed)?;
        let mut cfg = train_config(opts, Role::Value, train_points.len(), spec.parameters());
        cfg.max_steps = Some(
            cfg.max_steps
                .unwrap_or(FOURIER_TRIAL_STEPS)
                .min(FOURIER_TRIAL_STEPS),
        );
        cfg.checkpoint_every = None;
        // A candidate that diverges is simply not chosen.
        if train_value(
            &mut net,
            train_points,
            train_values,
            &cfg,
            None,
            &mut crate::train::Silent,
        )
        .is_err()
        {
            tried.push(format!("L={l}: diverged"));
            continue;
        }
        let held = value_metrics(&net, held_points, held_values)?.psnr_db;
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
        held_points.len(),
        tried.join(", ")
    );
    obs.note(&n);
    notes.push(n);
    Ok(l)
}

/// The training settings of a network of `parameters` parameters in `role` on `samples` samples:
/// the preset's, with the flags that override it.
fn train_config(
    opts: &CompressOptions,
    role: Role,
    samples: usize,
    parameters: usize,
) -> TrainConfig {
    let mut cfg = TrainConfig::preset(opts.preset, role, samples, parameters);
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
    if role == Role::Domain {
        cfg.sdf_clamp = opts.sdf_clamp;
    }
    cfg.seed = opts.seed;
    cfg.threads = opts.threads;
    cfg.checkpoint_every = opts.checkpoint_every;
    cfg
}

/// Where the checkpoint of one network of a run that writes `output` lives (of the first full
/// training, where a search by target trains several: [`run_checkpoint_path`]).
pub fn checkpoint_path(output: &Path, role: &str) -> PathBuf {
    run_checkpoint_path(output, role, 0)
}

/// Where the checkpoint of the `run`-th full training (from 0) of one network lives:
/// `OUT.value.ckpt` for the first, `OUT.value.run2.ckpt` for the second, and so on.
pub fn run_checkpoint_path(output: &Path, role: &str, run: usize) -> PathBuf {
    let mut name = output
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    if run == 0 {
        name.push(format!(".{role}.ckpt"));
    } else {
        name.push(format!(".{role}.run{}.ckpt", run + 1));
    }
    output.with_file_name(name)
}

/// Every checkpoint a compression that writes `output` may leave: one per full training of the
/// value network (a search by target trains up to [`MAX_FULL_RUNS`]) and the domain network's.
pub fn checkpoint_paths(output: &Path) -> Vec<PathBuf> {
    (0..MAX_FULL_RUNS)
        .map(|run| run_checkpoint_path(output, "value", run))
        .chain([checkpoint_path(output, "domain")])
        .collect()
}

/// Full trainings of the value network in one compression, at most: the first, the retries
/// after misses and the smaller runs after an overshoot.
pub const MAX_FULL_RUNS: usize = 1 + MAX_RETRIES + MAX_SHRINKS;

fn load_checkpoint(opts: &CompressOptions, role: &str) -> Result<Option<Checkpoint>> {
    load_checkpoint_at(opts, &checkpoint_path(&opts.output, role))
}

fn load_checkpoint_at(opts: &CompressOptions, path: &Path) -> Result<Option<Checkpoint>> {
    if opts.resume && path.exists() {
        return Checkpoint::load(path).map(Some).map_err(|e| {
            Error::BadInput(format!(
                "--resume: the checkpoint {} cannot be used: {e}; delete it to train from the \
                 start, or run without --resume",
                path.display()
            ))
        });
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

/// The domain [`build_domain`] makes: the choice (`Auto` still to resolve, or what `--domain auto`
/// already resolved to), the analytic fit of a mesh's boundary when that resolved to a network,
/// and how the network is sized.
struct DomainTask {
    choice: DomainChoice,
    fit: Option<AnalyticFit>,
    plan: DomainPlan,
}

fn build_domain(
    ds: &Dataset,
    prep: &mut Prepared,
    opts: &CompressOptions,
    task: DomainTask,
    obs: &mut dyn CompressObserver,
    notes: &mut Vec<String>,
    search: &mut Vec<Trial>,
) -> Result<(DomainSdf, String, SdfScore)> {
    let mut note = |obs: &mut dyn CompressObserver, s: String| {
        obs.note(&s);
        notes.push(s);
    };
    let DomainTask { choice, fit, plan } = task;
    if let Some(f) = fit.as_ref().filter(|f| f.exact()) {
        return Ok((
            DomainSdf::Analytic(f.best.sdf.clone()),
            f.best.name.into(),
            fitted(&fit),
        ));
    }
    let c = prep.norm.centre;
    let r = prep.norm.radius;
    let choice = match &choice {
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
            if !prep.complete_grid && ds.grid.is_none() && opts.domain == DomainChoice::Box {
                note(obs, "--domain box on data that is not a complete grid: the box may include space the data does not cover".into());
            }
            Ok((DomainSdf::Analytic(box_of(prep)), "box".into(), None))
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
            let (mesh, held, fitted) = match (&choice, fit) {
                (DomainChoice::Obj(p), _) => {
                    let mesh = read_obj(p)?;
                    let held = HeldOut::new(&mesh, prep, opts.seed)?;
                    (mesh, held, None)
                }
                (_, Some(f)) => (f.mesh, f.held, Some(f.best)),
                (_, None) => {
                    obs.stage("extracting boundary");
                    let mesh = boundary_of(ds, prep, obs)?;
                    let held = HeldOut::new(&mesh, prep, opts.seed)?;
                    (mesh, held, None)
                }
            };
            // Nothing after the boundary reads the cells (the bricks' data side is measured): on
            // a tetrahedral mesh they are most of the memory.
            prep.cells = None;
            let (net, score) = train_sdf(&mesh, &held, plan, prep, opts, obs, notes, search)?;
            if let Some(best) = fitted {
                let ours = held.score_net(&net, prep)?;
                if best.score.near_accuracy >= ours.near_accuracy && best.score.iou >= ours.iou {
                    let n = format!(
                        "the bounding {} fits the boundary better than the domain network \
                             (sign accuracy within 0.01 r {:.4} against {:.4}, volume IoU {:.4} \
                             against {:.4}) in fewer bytes, so the domain is the {0}",
                        best.name,
                        best.score.near_accuracy,
                        ours.near_accuracy,
                        best.score.iou,
                        ours.iou
                    );
                    obs.note(&n);
                    notes.push(n);
                    let s = best.score;
                    return Ok((
                        DomainSdf::Analytic(best.sdf),
                        best.name.into(),
                        Some((s.near_accuracy, s.mean_abs_error)),
                    ));
                }
            }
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

/// The boundary surface of the data's cells (a grid's cells are its hexahedra), with a note when
/// coincident points were welded ([`crate::boundary::extract_boundary_welded`]).
fn boundary_of(ds: &Dataset, prep: &Prepared, obs: &mut dyn CompressObserver) -> Result<TriMesh> {
    if let Some(cells) = &prep.cells {
        let (mesh, welded) = crate::boundary::extract_boundary_welded(&prep.world_points(), cells)?;
        if welded > 0 {
            obs.note(&format!(
                "{welded} point(s) repeat another's position exactly (a seam, the faces between \
                 pieces, or nodes written per cell): joined for the boundary, so it does not \
                 run between the cells that share them"
            ));
        }
        return Ok(mesh);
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

/// Points held out of training that every domain of a boundary is scored on (world coordinates):
/// 20,000 within σ = 0.01 r of the boundary, whose sign accuracy `nif compress` reports, and
/// 20,000 uniform in the bounding ball, for the volume IoU.
struct HeldOut {
    near: SdfSamples,
    uniform: SdfSamples,
}

/// A domain's scores on [`HeldOut`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct DomainScore {
    /// Sign accuracy near the boundary.
    near_accuracy: f64,
    /// Mean |SDF error| near the boundary, normalised units.
    mean_abs_error: f64,
    /// Intersection over union of the inside, at the uniform points.
    iou: f64,
}

/// A fitted shape listed later must beat an earlier one by more than this (2 of 20,000 held-out
/// points).
const TIE: f64 = 1e-4;

/// Sign accuracy and IoU of an analytic domain at least this high take the place of a network
/// without training one: the shape is the boundary up to the held-out sets' resolution.
const EXACT_FIT: f64 = 0.995;

impl HeldOut {
    fn new(mesh: &TriMesh, prep: &Prepared, seed: u64) -> Result<Self> {
        let near = held_out_near_surface(mesh, 20_000, seed.wrapping_add(7))?;
        let opts = SdfSampleOptions {
            count: 20_000,
            seed: seed.wrapping_add(11),
            uniform_fraction: 1.0,
            bounding_sphere: Some((prep.norm.centre, prep.norm.radius)),
            ..SdfSampleOptions::default()
        };
        let (uniform, _) = sample_sdf(mesh, &opts)?;
        Ok(Self { near, uniform })
    }

    /// Scores a domain from its signed distances (world units / `r`: normalised) at the near and
    /// the uniform points.
    fn score(&self, near: &[f32], uniform: &[f32], r: f32) -> DomainScore {
        let inside = |d: f32| d <= 0.0;
        let n = self.near.distances.len().max(1) as f64;
        let (mut right, mut abs) = (0usize, 0.0f64);
        for (&y, &t) in near.iter().zip(&self.near.distances) {
            right += usize::from(inside(y) == inside(t));
            abs += f64::from((y - t / r).abs());
        }
        let (mut both, mut either) = (0usize, 0usize);
        for (&y, &t) in uniform.iter().zip(&self.uniform.distances) {
            both += usize::from(inside(y) && inside(t));
            either += usize::from(inside(y) || inside(t));
        }
        DomainScore {
            near_accuracy: right as f64 / n,
            mean_abs_error: abs / n,
            iou: if either == 0 {
                1.0
            } else {
                both as f64 / either as f64
            },
        }
    }

    fn score_analytic(&self, sdf: &AnalyticSdf, r: f32) -> DomainScore {
        let eval = |s: &SdfSamples| -> Vec<f32> {
            s.points.iter().map(|&p| sdf.eval(p.into()) / r).collect()
        };
        self.score(&eval(&self.near), &eval(&self.uniform), r)
    }

    fn score_net(&self, net: &DomainNet, prep: &Prepared) -> Result<DomainScore> {
        let mut scratch = nif_core::nets::NetScratch::new(net.max_features());
        let mut eval = |s: &SdfSamples| -> Vec<f32> {
            let (pts, _) = s.normalised(&prep.norm);
            let mut out = vec![0.0; pts.len()];
            net.eval_batch(&pts, &mut out, &mut scratch);
            out
        };
        let (near, uniform) = (eval(&self.near), eval(&self.uniform));
        Ok(self.score(&near, &uniform, prep.norm.radius))
    }
}

/// An analytic shape as the domain of a mesh, and how well it fits the boundary.
struct Candidate {
    name: &'static str,
    sdf: AnalyticSdf,
    score: DomainScore,
}

/// `--domain auto` on a mesh: the boundary, its held-out points, and the analytic domain that
/// fits it best: the data's bounding box or its minimal bounding sphere (as `--domain box|sphere`
/// make them), the capped cylinder along x, y or z that holds it ([`cylinder_of`]), the box along
/// axes fitted to it ([`oriented_box_of`]), or the cylinder along one of those axes
/// ([`cylinder_along`]).
struct AnalyticFit {
    mesh: TriMesh,
    held: HeldOut,
    best: Candidate,
}

impl AnalyticFit {
    fn new(mesh: TriMesh, prep: &Prepared, seed: u64) -> Result<Self> {
        let held = HeldOut::new(&mesh, prep, seed)?;
        let r = prep.norm.radius;
        let mut candidates = vec![
            ("box", box_of(prep)),
            (
                "sphere",
                AnalyticSdf::Sphere {
                    centre: prep.norm.centre,
                    radius: r,
                },
            ),
        ];
        for (axis, name) in [
            (0, "cylinder along x"),
            (1, "cylinder along y"),
            (2, "cylinder along z"),
        ] {
            if let Some(c) = cylinder_of(prep, &mesh, axis) {
                candidates.push((name, c));
            }
        }
        if let Some(b) = crate::obb::oriented_box(&mesh) {
            candidates.extend(
                (0..3)
                    .filter_map(|i| cylinder_along(prep, &mesh, &b, i))
                    .map(|s| ("cylinder along a fitted axis", s)),
            );
            candidates.extend(oriented_box_of(prep, &b).map(|s| ("oriented box", s)));
        }
        // The shapes are listed simplest first (fewest numbers within a kind), and a later one
        // must score better by more than 2 of the 20,000 points of a held-out set: an oriented
        // shape that is the axis-aligned one to rounding does not take its place.
        let key = |c: &Candidate| c.score.near_accuracy.min(c.score.iou);
        let best = candidates
            .into_iter()
            .map(|(name, sdf)| {
                let score = held.score_analytic(&sdf, r);
                Candidate { name, sdf, score }
            })
            .reduce(|best, c| if key(&c) > key(&best) + TIE { c } else { best })
            .expect("the box and the sphere at least");
        Ok(Self { mesh, held, best })
    }

    /// Whether the best shape is the boundary: it replaces the network without training one.
    fn exact(&self) -> bool {
        let s = self.best.score;
        s.near_accuracy >= EXACT_FIT && s.iou >= EXACT_FIT
    }
}

/// The sign accuracy and mean |error| of the analytic domain `--domain auto` fitted, if it did.
fn fitted(fit: &Option<AnalyticFit>) -> SdfScore {
    fit.as_ref()
        .map(|f| (f.best.score.near_accuracy, f.best.score.mean_abs_error))
}

/// The capped cylinder along coordinate `axis` that holds the boundary `mesh`: its axis through
/// the centre of the data's bounding box, its caps at the box's faces, its radius the farthest
/// vertex from the axis. `None` where that is degenerate.
fn cylinder_of(prep: &Prepared, mesh: &TriMesh, axis: u8) -> Option<AnalyticSdf> {
    let (lo, hi) = prep.bounds;
    let a = usize::from(axis);
    let (u, v) = ((a + 1) % 3, (a + 2) % 3);
    let centre: [f32; 3] = std::array::from_fn(|i| 0.5 * (lo[i] + hi[i]));
    let radius = mesh
        .vertices
        .iter()
        .map(|p| (p[u] - centre[u]).hypot(p[v] - centre[v]))
        .fold(0.0f32, f32::max);
    let c = AnalyticSdf::Cylinder {
        centre,
        axis,
        radius,
        half_length: (0.5 * (hi[a] - lo[a])).max(1e-6 * prep.norm.radius),
    };
    c.validate().is_ok().then_some(c)
}

/// The box of least volume around the boundary along axes of its own (its principal axes, or a
/// face's normal: [`crate::obb`]), as an analytic domain. `None` where that is degenerate.
fn oriented_box_of(prep: &Prepared, b: &crate::obb::OrientedBox) -> Option<AnalyticSdf> {
    let floor = 1e-6 * prep.norm.radius;
    let sdf = AnalyticSdf::OrientedBox {
        centre: b.centre,
        axes: b.axes,
        half_extents: b.half_extents.map(|h| h.max(floor)),
    };
    sdf.validate().is_ok().then_some(sdf)
}

/// The capped cylinder along axis `i` of the boundary's fitted box `b` that holds the boundary
/// `mesh`: its axis through the box's centre, its caps at the box's faces, its radius the
/// farthest vertex from the axis (a cylinder's box of least volume is square across its axis
/// and centred on it). `None` where that is degenerate.
fn cylinder_along(
    prep: &Prepared,
    mesh: &TriMesh,
    b: &crate::obb::OrientedBox,
    i: usize,
) -> Option<AnalyticSdf> {
    let (c, a) = (glam::Vec3::from(b.centre), glam::Vec3::from(b.axes[i]));
    let radius = mesh
        .vertices
        .iter()
        .map(|&p| {
            let d = glam::Vec3::from(p) - c;
            (d - d.dot(a) * a).length()
        })
        .fold(0.0f32, f32::max);
    let sdf = AnalyticSdf::OrientedCylinder {
        centre: b.centre,
        axis: b.axes[i],
        radius,
        half_length: b.half_extents[i].max(1e-6 * prep.norm.radius),
    };
    sdf.validate().is_ok().then_some(sdf)
}

/// The data's axis-aligned bounding box as an analytic domain.
fn box_of(prep: &Prepared) -> AnalyticSdf {
    let (lo, hi) = prep.bounds;
    let r = prep.norm.radius;
    AnalyticSdf::Box {
        centre: std::array::from_fn(|i| 0.5 * (lo[i] + hi[i])),
        half_extents: std::array::from_fn(|i| (0.5 * (hi[i] - lo[i])).max(1e-6 * r)),
    }
}

/// How the domain network is sized and stored, and its share of `--time`.
#[derive(Clone, Copy, Debug)]
struct DomainPlan {
    budget: Budget,
    storage: Storage,
    time_share: f64,
}

impl DomainPlan {
    /// The plan for a boundary of `points` points: `--domain-ratio` (or `--ratio`) coordinates
    /// per parameter, or `bytes` of a `--byte-ratio` budget.
    fn new(
        points: usize,
        bytes: Option<usize>,
        storage: Storage,
        time_share: f64,
        opts: &CompressOptions,
    ) -> Result<Self> {
        let budget = match bytes {
            Some(b) => Budget::Bytes(b),
            None => Budget::Params(nif_core::nets::budget_for_ratio(
                points,
                3,
                opts.domain_ratio.unwrap_or(opts.ratio),
            )?),
        };
        Ok(Self {
            budget,
            storage,
            time_share,
        })
    }

    fn spec(&self, budget: Budget) -> Result<DomainNetSpec> {
        match budget {
            Budget::Params(p) => domain_spec_for(p),
            Budget::Bytes(bytes) => largest_fitting(
                bytes,
                |p| domain_spec_for(p).ok(),
                |s| self.storage.domain_bytes(s),
            )
            .ok_or_else(|| {
                Error::BadInput(format!(
                    "no domain network fits in {bytes} bytes at {} bits; ask for a lower \
                     --byte-ratio",
                    self.storage.bits()
                ))
            }),
        }
    }
}

/// `−10·log10(1 − accuracy)`: a sign accuracy on a dB-like scale for the size search.
fn accuracy_db(accuracy: f64) -> f64 {
    -10.0 * (1.0 - accuracy).max(1e-9).log10()
}

/// Quantises (and fine-tunes) or rounds a trained domain network to how the file stores it.
fn store_domain(
    net: &mut DomainNet,
    storage: Storage,
    points: &[[f32; 3]],
    sdf: &[f32],
    cfg: &TrainConfig,
    fine_tune: usize,
    obs: &mut dyn Observer,
) -> Result<()> {
    match storage.quantisation(None, Some(&net.spec)) {
        None => {
            let mut theta = net.flat_params();
            quantise::round_all(&mut theta, storage.precision);
            net.set_flat_params(&theta)?;
        }
        Some(q) => {
            let ft =
                (fine_tune > 0).then(|| quantise::fine_tune_config(cfg, points.len(), fine_tune));
            let ft = ft.as_ref().map(|c| (c, quantise::FineTune::default()));
            quantise::quantise_domain(net, &q, storage.precision, points, sdf, ft, obs)?;
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn train_sdf(
    mesh: &TriMesh,
    held: &HeldOut,
    plan: DomainPlan,
    prep: &Prepared,
    opts: &CompressOptions,
    obs: &mut dyn CompressObserver,
    notes: &mut Vec<String>,
    search: &mut Vec<Trial>,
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
    let (pts, sdf) = samples.normalised(&prep.norm);
    let (hp, hd) = held.near.normalised(&prep.norm);
    let n = pts.len();
    let spec = match opts.sdf_accuracy {
        None => plan.spec(plan.budget)?,
        Some(acc) => {
            if !(acc > 0.0 && acc < 1.0) {
                return Err(Error::BadInput(format!(
                    "--sdf-accuracy {acc} must lie between 0 and 1"
                )));
            }
            // The domain's steps do not depend on its size.
            let full = train_config(opts, Role::Domain, n, 0).total_steps(n);
            let start = match plan.budget {
                Budget::Bytes(b) => b,
                Budget::Params(p) => Storage::F32.domain_bytes(&domain_spec_for(p)?),
            };
            let mut trial = |bytes: usize, steps: usize| -> Result<Option<TrialScore>> {
                let Ok(spec) = plan.spec(Budget::Bytes(bytes)) else {
                    return Ok(None);
                };
                obs.stage(&format!(
                    "trial: domain network of {} parameters, {steps} steps",
                    spec.parameters()
                ));
                let mut net = DomainNet::init(spec, opts.seed.wrapping_add(1))?;
                let mut cfg = train_config(opts, Role::Domain, n, spec.parameters());
                cfg.max_steps = Some(steps);
                cfg.epochs = cfg.epochs.max(steps.div_ceil(cfg.steps_per_epoch(n)));
                cfg.checkpoint_every = None;
                let trained =
                    train_domain(&mut net, &pts, &sdf, &cfg, None, &mut Silent).and_then(|_| {
                        store_domain(
                            &mut net,
                            plan.storage,
                            &pts,
                            &sdf,
                            &cfg,
                            fine_tune_steps(steps),
                            &mut Silent,
                        )
                    });
                let score = match trained {
                    Ok(()) => accuracy_db(sdf_metrics(&net, &hp, &hd)?.sign_accuracy),
                    Err(_) => 0.0,
                };
                let trial = Trial {
                    role: "domain".into(),
                    bytes: plan.storage.domain_bytes(&spec),
                    parameters: spec.parameters(),
                    steps,
                    score,
                };
                Ok(Some(trial.record(search)))
            };
            // A network bigger than the boundary mesh it replaces is pointless.
            let max = 12 * (mesh.vertices.len() + mesh.triangles.len());
            let goal = accuracy_db(acc);
            let c = search_bytes(goal, start, max, full, MIN_TRIAL_STEPS, &mut trial)?;
            if c.out_of_reach {
                return Err(Error::BadInput(format!(
                    "--sdf-accuracy {acc} is out of reach: even gaining \
                     {OPTIMISTIC_DB_PER_DOUBLING} dB (of −10·log10(1 − accuracy)) for every \
                     doubling of its bytes, a domain network as large as the boundary mesh it \
                     replaces ({max} bytes) would reach a sign accuracy of about 1 − {:.1e}. \
                     Ask for less, or let the domain be sized by --ratio.",
                    10f64.powf(-c.predicted / 10.0)
                )));
            }
            let spec = plan.spec(Budget::Bytes(c.bytes))?;
            obs.note(&format!(
                "domain sized for sign accuracy {acc}: {} parameters, {} bytes at {} bits",
                spec.parameters(),
                plan.storage.domain_bytes(&spec),
                plan.storage.bits()
            ));
            spec
        }
    };
    let mut net = DomainNet::init(spec, opts.seed.wrapping_add(1))?;
    let mut cfg = train_config(opts, Role::Domain, n, spec.parameters());
    if let Some(t) = opts.time {
        let probe = |c: &TrainConfig| {
            let mut probe = net.clone();
            train_domain(&mut probe, &pts, &sdf, c, None, &mut Stopper::new())
        };
        cap_to_time(&mut cfg, t * plan.time_share, n, probe, notes, obs)?;
    }
    obs.stage("training domain network");
    let resume = load_checkpoint(opts, "domain")?;
    let mut bridge = Bridge {
        obs,
        role: Role::Domain,
        path: checkpoint_path(&opts.output, "domain"),
    };
    let report = train_domain(&mut net, &pts, &sdf, &cfg, resume.as_ref(), &mut bridge)?;
    let ft = opts
        .fine_tune_steps
        .unwrap_or_else(|| fine_tune_steps(report.steps));
    store_domain(&mut net, plan.storage, &pts, &sdf, &cfg, ft, &mut bridge)?;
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
    let storage = check_options(opts)?;
    obs.stage("reading");
    let mesh = read_obj(input)?;
    let ds = Dataset::of_surface(&mesh, input);
    let mut prep = prepare(&ds, &opts.prepare)?;
    prep.norm.vmin = 0.0;
    prep.norm.vmax = prep.norm.radius;
    let mut notes = Vec::new();
    let mut search = Vec::new();
    let source_bytes = 12 * mesh.vertices.len() + 12 * mesh.triangles.len();
    let bytes = opts
        .byte_ratio
        .map(|r| ((source_bytes as f64 / r) as usize).saturating_sub(HEADER_ESTIMATE));
    let plan = DomainPlan::new(mesh.vertices.len(), bytes, storage, 1.0, opts)?;
    let held = HeldOut::new(&mesh, &prep, opts.seed)?;
    let (net, (acc, err)) = train_sdf(
        &mesh,
        &held,
        plan,
        &prep,
        opts,
        obs,
        &mut notes,
        &mut search,
    )?;
    let scene = Scene {
        value: ValueField::Analytic(AnalyticValue::Radial {
            centre: prep.norm.centre,
        }),
        domain: DomainSdf::Net(net),
        norm: prep.norm,
        iso: 0.6 * prep.norm.radius,
        lipschitz: prep.norm.slope_scale(),
        step_delta: (prep.step_delta).clamp(1e-4, 0.01),
        bricks: None,
    };
    let mut file = stored_file(scene, storage);
    let (_, dp) = file.parameters();
    let (_, domain_bytes) = file.tensor_bytes()?;
    let mut summary = Summary {
        samples: mesh.vertices.len(),
        domain_parameters: dp,
        parameters: dp,
        domain_bytes,
        bits: storage.bits(),
        sdf_sign_accuracy: Some(acc),
        sdf_mean_abs_error: Some(err),
        domain: "neural".into(),
        domain_seconds: started.elapsed().as_secs_f64(),
        search,
        target_met: opts.sdf_accuracy.map(|a| acc >= a),
        notes,
        ..Default::default()
    };
    summary.ratio = (3 * mesh.vertices.len()) as f64 / dp.max(1) as f64;
    file.meta.provenance = serde_json::json!({ "source": source_name(input), "field": "surface" });
    finish_sizes(&mut file, &mut summary, source_bytes, started)?;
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
    use crate::{CellKind, Cells};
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

    /// The note a compression gives on the Fourier L it chose.
    fn choice_note(summary: &Summary) -> &str {
        summary
            .notes
            .iter()
            .find(|n| n.contains("chosen on"))
            .expect("a note on the choice")
    }

    /// Asserts that the file of the chosen L, `auto`, predicts `truth` at `fresh` at least as
    /// well as the one of L = 10 (within 5 %); `what` prefixes the line printed.
    fn assert_as_good_as_l10(
        what: &str,
        auto: &NifFile,
        l10: &NifFile,
        fresh: &[[f32; 3]],
        note: &str,
    ) {
        let (e10, ea) = (between_rmse(l10, fresh), between_rmse(auto, fresh));
        eprintln!("{what}auto {ea} against L = 10 {e10}: {note}");
        assert!(ea <= e10 * 1.05, "auto {ea} against L = 10 {e10}: {note}");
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
        let note = choice_note(&summary);
        assert!(note.contains("L=10") && note.contains("L=0"), "{note}");
        assert_as_good_as_l10("", &auto, &l10, &fresh, note);
    }

    /// An unstructured mesh of hexahedra on an `n³` lattice over `[−1, 1] × [−0.5, 0.5] ×
    /// [−0.25, 0.25]`, less the cells `drop` names by their lattice index, with a smooth field.
    fn hex_mesh(n: usize, drop: impl Fn([usize; 3]) -> bool) -> Dataset {
        let half = [1.0f32, 0.5, 0.25];
        let mut points = Vec::new();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let t = |c: usize, h: f32| h * (2.0 * c as f32 / (n - 1) as f32 - 1.0);
                    points.push([t(i, half[0]), t(j, half[1]), t(k, half[2])]);
                }
            }
        }
        let all = grid_hexahedra([n, n, n]);
        let mut cells = Cells::default();
        for c in 0..all.len() {
            let (i, j, k) = (
                c % (n - 1),
                (c / (n - 1)) % (n - 1),
                c / ((n - 1) * (n - 1)),
            );
            if !drop([i, j, k]) {
                cells.push(CellKind::Hexahedron, all.cell(c));
            }
        }
        Dataset {
            values: points.iter().map(|&p| truth(p)).collect(),
            points,
            cells: Some(cells),
            ..Default::default()
        }
    }

    fn mesh_opts(name: &str) -> CompressOptions {
        CompressOptions {
            ratio: 10.0,
            steps: Some(300),
            fourier: Some(2),
            sdf_samples: 20_000,
            threads: 1,
            output: std::env::temp_dir().join(name),
            ..CompressOptions::default()
        }
    }

    /// `--domain auto` on a mesh that fills its bounding box: the box, exactly, and no network.
    #[test]
    fn auto_domain_of_a_mesh_that_fills_its_box_is_the_box() {
        let ds = hex_mesh(6, |_| false);
        let (file, summary) =
            compress_dataset(&ds, &mesh_opts("nif-auto-box-test.nif"), &mut Quiet).unwrap();
        assert_eq!(summary.domain, "box", "{:?}", summary.notes);
        assert_eq!(summary.domain_parameters, 0);
        assert!(matches!(
            file.scene.domain,
            DomainSdf::Analytic(AnalyticSdf::Box { .. })
        ));
        let acc = summary.sdf_sign_accuracy.expect("the box is scored");
        assert!(acc >= EXACT_FIT, "{acc}");
        assert!(
            summary
                .notes
                .iter()
                .any(|n| n.contains("is its bounding box")),
            "{:?}",
            summary.notes
        );
        // `--domain neural` still trains a network on the same mesh.
        let opts = CompressOptions {
            domain: DomainChoice::Neural,
            ..mesh_opts("nif-auto-box-test.nif")
        };
        let (_, neural) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
        assert_eq!(neural.domain, "neural");
        assert!(neural.domain_parameters > 0);
    }

    /// A mesh that fills a box turned out of the coordinate axes is that oriented box, and no
    /// network is trained; the axis-aligned box around it is not the boundary.
    #[test]
    fn auto_domain_of_a_turned_box_is_the_oriented_box() {
        let mut ds = hex_mesh(6, |_| false);
        let r = crate::obb::tests::rotation(35.0, -20.0, 50.0);
        crate::obb::tests::turn(&mut ds.points, r, [0.1; 3]);
        let opts = mesh_opts("nif-auto-turned-box-test.nif");
        let (file, summary) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
        assert_eq!(summary.domain, "oriented box", "{:?}", summary.notes);
        assert_eq!(summary.domain_parameters, 0);
        let DomainSdf::Analytic(AnalyticSdf::OrientedBox { half_extents, .. }) = file.scene.domain
        else {
            panic!("{:?}", file.scene.domain)
        };
        let mut h = half_extents;
        h.sort_by(f32::total_cmp);
        for (got, want) in h.iter().zip([0.25, 0.5, 1.0]) {
            assert!((got - want).abs() < 1e-4, "{half_extents:?}");
        }
        assert!(summary.sdf_sign_accuracy.expect("scored") >= EXACT_FIT);
        let prep = prepare(&ds, &opts.prepare).unwrap();
        let fit = AnalyticFit::new(
            boundary_of(&ds, &prep, &mut Quiet).unwrap(),
            &prep,
            opts.seed,
        )
        .unwrap();
        assert!(
            fit.held
                .score_analytic(&box_of(&prep), prep.norm.radius)
                .iou
                < 0.8
        );
    }

    /// A closed cylinder of radius 0.4 along z (256 segments), from z = −1 to 1, around (0.2, 0, 0).
    fn cylinder_surface() -> TriMesh {
        let n = 256u32;
        let mut vertices = Vec::new();
        for z in [-1.0f32, 1.0] {
            for i in 0..n {
                let a = std::f32::consts::TAU * i as f32 / n as f32;
                vertices.push([0.2 + 0.4 * a.cos(), 0.4 * a.sin(), z]);
            }
        }
        vertices.extend([[0.2, 0.0, -1.0], [0.2, 0.0, 1.0]]);
        let (cb, ct) = (2 * n, 2 * n + 1);
        let mut triangles = Vec::new();
        for i in 0..n {
            let j = (i + 1) % n;
            triangles.extend([
                [i, j, n + j],
                [i, n + j, n + i],
                [cb, j, i],
                [ct, n + i, n + j],
            ]);
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// The fit of the boundary surface `mesh`, asserted to be the shape `name` and exact.
    fn exact_fit_of(mesh: TriMesh, name: &str) -> (AnalyticFit, Prepared) {
        let ds = Dataset::of_surface(&mesh, Path::new("surface.obj"));
        let prep = prepare(&ds, &PrepareOptions::default()).unwrap();
        let fit = AnalyticFit::new(mesh, &prep, 0).unwrap();
        assert_eq!(fit.best.name, name, "{:?}", fit.best.score);
        assert!(fit.exact(), "{:?}", fit.best.score);
        (fit, prep)
    }

    /// The fit finds a cylinder, on its axis, where the boundary is one.
    #[test]
    fn the_fit_finds_a_cylinder() {
        let (fit, prep) = exact_fit_of(cylinder_surface(), "cylinder along z");
        let AnalyticSdf::Cylinder {
            centre,
            radius,
            half_length,
            ..
        } = fit.best.sdf
        else {
            panic!("{:?}", fit.best.sdf)
        };
        assert!(
            (centre[0] - 0.2).abs() < 1e-5 && centre[1].abs() < 1e-5,
            "{centre:?}"
        );
        assert!((radius - 0.4).abs() < 1e-5 && (half_length - 1.0).abs() < 1e-6);
        // The box around it is not the boundary.
        let r = prep.norm.radius;
        assert!(fit.held.score_analytic(&box_of(&prep), r).iou < 0.9);
    }

    /// A cylinder turned off the coordinate axes is found along its fitted box's axis.
    #[test]
    fn the_fit_finds_a_turned_cylinder() {
        let mut mesh = cylinder_surface();
        let r = crate::obb::tests::rotation(20.0, 35.0, -25.0);
        crate::obb::tests::turn(&mut mesh.vertices, r, [0.0; 3]);
        let (fit, _) = exact_fit_of(mesh, "cylinder along a fitted axis");
        let AnalyticSdf::OrientedCylinder {
            axis,
            radius,
            half_length,
            ..
        } = fit.best.sdf
        else {
            panic!("{:?}", fit.best.sdf)
        };
        // The cylinder's axis is z turned: the third row of the rotation, up to sign.
        let along: f32 = (0..3).map(|k| axis[k] * r[2][k]).sum();
        assert!(along.abs() > 1.0 - 1e-5, "{axis:?}");
        assert!((radius - 0.4).abs() < 1e-4 && (half_length - 1.0).abs() < 1e-4);
    }

    /// A box with a cavity is not its box: the network is trained, and the box is kept only where
    /// it scores at least as well as the network on both held-out sets.
    #[test]
    fn auto_domain_of_a_hollow_mesh_trains_the_network() {
        let ds = hex_mesh(8, |c| c.iter().all(|&x| (2..5).contains(&x)));
        let opts = mesh_opts("nif-auto-hollow-test.nif");
        let prep = prepare(&ds, &opts.prepare).unwrap();
        let fit = AnalyticFit::new(
            boundary_of(&ds, &prep, &mut Quiet).unwrap(),
            &prep,
            opts.seed,
        )
        .unwrap();
        assert!(!fit.exact(), "{:?}", fit.best.score);
        assert!(fit.best.score.near_accuracy < 0.95, "{:?}", fit.best.score);
        let (file, summary) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
        assert!(
            !summary.notes.iter().any(|n| n.contains("is its bounding")),
            "{:?}",
            summary.notes
        );
        let acc = summary.sdf_sign_accuracy.expect("scored");
        match &file.scene.domain {
            DomainSdf::Net(net) => {
                let ours = fit.held.score_net(net, &prep).unwrap();
                assert_eq!(ours.near_accuracy, acc);
                assert!(
                    ours.near_accuracy > fit.best.score.near_accuracy
                        || ours.iou > fit.best.score.iou,
                    "the network {ours:?} lost to the {} {:?} and was kept",
                    fit.best.name,
                    fit.best.score
                );
            }
            DomainSdf::Analytic(_) => {
                assert_eq!(acc, fit.best.score.near_accuracy);
                assert!(
                    summary
                        .notes
                        .iter()
                        .any(|n| n.contains("fits the boundary better"))
                );
            }
        }
    }

    fn grid_opts(name: &str) -> CompressOptions {
        CompressOptions {
            threads: 1,
            fourier: Some(2),
            output: std::env::temp_dir().join(format!("nif-{name}.nif")),
            ..CompressOptions::default()
        }
    }

    /// Quantised storage: the file holds codebooks, reads back as the network measured, and is
    /// smaller than f32 storage of the same network.
    #[test]
    fn quantised_files_hold_the_network_measured() {
        let ds = tangle_grid(16);
        let run = |bits| {
            let opts = CompressOptions {
                ratio: 8.0,
                steps: Some(600),
                bits,
                ..grid_opts("quantised")
            };
            compress_dataset(&ds, &opts, &mut Quiet).unwrap()
        };
        let (f32_file, f32_sum) = run(None);
        let (file, summary) = run(Some(5));
        assert_eq!(summary.bits, 5);
        assert!(summary.fine_tune_steps > 0);
        let q = file.meta.quantisation.as_ref().expect("quantised");
        assert_eq!(q.bits, 5);
        let back = NifFile::from_bytes(&file.to_bytes().unwrap(), Path::new("<memory>")).unwrap();
        assert_eq!(
            back.scene, file.scene,
            "the file holds exactly what was measured"
        );
        let ValueField::Net(net) = &back.scene.value else {
            panic!("a value network");
        };
        let distinct = |w: &[f32]| {
            let mut v: Vec<u32> = w.iter().map(|x| x.to_bits()).collect();
            v.sort_unstable();
            v.dedup();
            v.len()
        };
        assert!(distinct(&net.blocks[0].a.weight) <= 32);
        assert!(summary.file_bytes < f32_sum.file_bytes, "{summary:?}");
        // The sizes reported are the bytes written, at either storage.
        assert_eq!(file.to_bytes().unwrap().len(), summary.file_bytes);
        assert_eq!(f32_file.to_bytes().unwrap().len(), f32_sum.file_bytes);
        // Codebooks of up to 32 entries are a large part of layers of 8 × 8 weights.
        assert!(summary.value_bytes * 2 < f32_sum.value_bytes, "{summary:?}");
        // A 5-bit network of the same shape loses little.
        assert!(
            summary.psnr_db > f32_sum.psnr_db - 3.0,
            "{} against {}",
            summary.psnr_db,
            f32_sum.psnr_db
        );
        assert_eq!(f32_file.meta.quantisation, None);
    }

    /// `--byte-ratio` sizes the network by the file's bytes, at any bit width.
    #[test]
    fn byte_ratio_sizes_the_whole_file() {
        let ds = tangle_grid(24);
        for bits in [None, Some(16), Some(6)] {
            let opts = CompressOptions {
                byte_ratio: Some(12.0),
                steps: Some(100),
                bits,
                ..grid_opts("byte-ratio")
            };
            let (_, s) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
            assert!(
                s.byte_ratio >= 12.0 && s.byte_ratio < 12.0 * 1.3,
                "bits {bits:?}: byte ratio {} ({} bytes)",
                s.byte_ratio,
                s.file_bytes
            );
        }
        let opts = CompressOptions {
            byte_ratio: Some(1e5),
            ..grid_opts("byte-ratio-too-high")
        };
        let e = compress_dataset(&ds, &opts, &mut Quiet)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--byte-ratio"), "{e}");
    }

    /// A search for 25 dB on [`tangle_grid`]`(16)`, 1,000 steps a full run: it misses, retries
    /// larger and overshoots, so it trains three full runs.
    fn psnr_25(name: &str) -> CompressOptions {
        CompressOptions {
            target: Some(Target::Psnr(25.0)),
            steps: Some(1000),
            ..grid_opts(name)
        }
    }

    /// `--psnr` finds a network that meets it, with the trials in the summary.
    #[test]
    fn a_psnr_target_is_met() {
        let ds = tangle_grid(16);
        let opts = psnr_25("psnr-target");
        let (file, s) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
        assert!(!s.search.is_empty());
        assert!(s.psnr_db >= 25.0 - 0.5, "{s:?}");
        assert_eq!(s.target_met, Some(s.psnr_db >= 25.0));
        // This run misses, retries larger, lands 0.71 dB over, and so trains once more, smaller
        // (seeded, one thread): the file is the smaller run only where it still meets the
        // target, else the run that met it.
        let has = |what: &str| s.notes.iter().any(|n| n.contains(what));
        assert!(has("training again, smaller"), "{:?}", s.notes);
        assert_eq!(s.target_met, Some(true), "{:?}", s.notes);
        if has("keeping the one") {
            assert!(s.psnr_db >= 25.0 + OVERSHOOT_DB, "{s:?}");
        }
        assert!(
            s.bits <= 16,
            "the search stores fewer bits than f32: {}",
            s.bits
        );
        assert!(file.to_bytes().is_ok());
        // A largest-error bound on the same scale.
        let opts = CompressOptions {
            target: Some(Target::RelError(0.25)),
            steps: Some(1000),
            ..grid_opts("rel-error-target")
        };
        let (_, s) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
        // 0.25 of the range is 0.5 in normalised units (the range is 2).
        assert!(s.max_abs_error <= 0.5 * 1.06, "{s:?}");
    }

    /// A search by target trains several full runs, each with a checkpoint of its own, so that
    /// `--resume` meets every run's own checkpoint and lands on the networks the uninterrupted
    /// search wrote (before, the second run found the last run's checkpoint and refused it).
    #[test]
    fn a_resumed_search_resumes_every_full_run() {
        let ds = tangle_grid(16);
        let opts = CompressOptions {
            checkpoint_every: Some(300),
            ..psnr_25("psnr-resume")
        };
        for c in checkpoint_paths(&opts.output) {
            let _ = std::fs::remove_file(c);
        }
        let (first, s) = compress_dataset(&ds, &opts, &mut Quiet).unwrap();
        // The search of `a_psnr_target_is_met`: a miss, a larger retry, a smaller run.
        let runs = s
            .notes
            .iter()
            .filter(|n| n.contains("training again"))
            .count()
            + 1;
        assert!(runs >= 2, "{:?}", s.notes);
        for run in 0..MAX_FULL_RUNS {
            let path = run_checkpoint_path(&opts.output, "value", run);
            assert_eq!(path.exists(), run < runs, "{}", path.display());
        }
        let resumed = CompressOptions {
            resume: true,
            ..opts.clone()
        };
        let (again, s2) = compress_dataset(&ds, &resumed, &mut Quiet).unwrap();
        assert_eq!(s2.notes, s.notes);
        // The same networks, bit for bit, and the same file but for the seconds it took.
        assert_eq!(again.scene, first.scene);
        let timeless = |f: &NifFile| {
            let mut f = f.clone();
            f.meta.metrics["seconds"] = 0.into();
            f.to_bytes().unwrap()
        };
        assert_eq!(timeless(&again), timeless(&first));
        for c in checkpoint_paths(&opts.output) {
            let _ = std::fs::remove_file(c);
        }
    }

    /// The smaller run after an overshoot: down by the excess at 7.5 dB a halving, or between
    /// the run that met and the largest that missed, in log(bytes).
    #[test]
    fn the_smaller_run_is_sized_from_the_overshoot() {
        // 1.8 dB over the aim: 2^(−1.8/7.5) of the bytes.
        let b = shrunk_bytes(50.2, (1000.0, 52.0), None);
        assert_eq!(b, (1000.0 * (-1.8f64 / 7.5).exp2()).ceil() as usize);
        assert!((840..=850).contains(&b), "{b}");
        // Bracketed by a miss at half the bytes: 45.8 → 51.6 dB over one doubling puts 50.2 at
        // 0.759 of it.
        let b = shrunk_bytes(50.2, (1000.0, 51.6), Some((500.0, 45.8)));
        let want = 500.0 * ((50.2f64 - 45.8) / (51.6 - 45.8)).exp2();
        assert_eq!(b, want.ceil() as usize);
        // A "miss" that does not bracket (larger, or scoring above the run that met) is ignored.
        assert_eq!(
            shrunk_bytes(50.2, (1000.0, 52.0), Some((2000.0, 49.0))),
            shrunk_bytes(50.2, (1000.0, 52.0), None)
        );
        // Never more bytes than the run that met.
        assert!(shrunk_bytes(50.2, (1000.0, 50.4), None) <= 1000);
    }

    /// A retry grows by the slope its misses measured, within bounds.
    #[test]
    fn a_retry_grows_by_the_slope_of_its_misses() {
        assert_eq!(retry_db_per_doubling(&[]), RETRY_DB_PER_DOUBLING);
        assert_eq!(
            retry_db_per_doubling(&[(1000.0, 27.0)]),
            RETRY_DB_PER_DOUBLING
        );
        // neghip: 27.18 dB at 2,100 bytes, 28.52 at 3,602: 1.34 dB over 0.78 doublings.
        let s = retry_db_per_doubling(&[(3602.0, 28.52), (2100.0, 27.18)]);
        assert!((s - 1.34 / (3602.0f64 / 2100.0).log2()).abs() < 1e-9, "{s}");
        // Steeper than the default, or flat: clamped.
        assert_eq!(
            retry_db_per_doubling(&[(1000.0, 20.0), (2000.0, 40.0)]),
            RETRY_DB_PER_DOUBLING
        );
        assert_eq!(
            retry_db_per_doubling(&[(1000.0, 20.0), (2000.0, 20.1)]),
            MIN_RETRY_DB_PER_DOUBLING
        );
        // The larger scored worse: no slope.
        assert_eq!(
            retry_db_per_doubling(&[(1000.0, 20.0), (2000.0, 19.0)]),
            RETRY_DB_PER_DOUBLING
        );
    }

    /// `--time` shortens the run to fit and says which `--steps` reproduces it.
    #[test]
    fn a_time_budget_caps_the_steps() {
        let opts = CompressOptions {
            ratio: 4.0,
            steps: Some(10_000_000),
            time: Some(2.0),
            ..grid_opts("time")
        };
        let started = Instant::now();
        let (_, s) = compress_dataset(&tangle_grid(16), &opts, &mut Quiet).unwrap();
        assert!(s.value_steps < 10_000_000);
        assert!(started.elapsed().as_secs_f64() < 30.0);
        assert!(
            s.notes.iter().any(|n| n.contains("--steps")),
            "{:?}",
            s.notes
        );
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
        let note = choice_note(&summary);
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

    /// `truth` sampled on an `n³` lattice over [−1, 1]³, as a complete grid.
    fn truth_grid(n: usize) -> Dataset {
        let h = 2.0 / (n - 1) as f32;
        let mut ds = Dataset {
            grid: Some(crate::GridInfo {
                dims: [n; 3],
                origin: [-1.0; 3],
                spacing: [f64::from(h); 3],
            }),
            ..Default::default()
        };
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let p = [i, j, k].map(|a| a as f32 * h - 1.0);
                    ds.values.push(truth(p));
                    ds.points.push(p);
                }
            }
        }
        ds
    }

    /// On a complete grid, L is judged at the lattice's cell centres too (it was fixed at 10),
    /// and the choice predicts the field between the nodes at least as well as L = 10.
    #[test]
    fn auto_fourier_on_a_grid_is_judged_between_the_nodes() {
        let ds = truth_grid(14);
        let run = |fourier| {
            let opts = CompressOptions {
                ratio: 12.0,
                fourier,
                steps: Some(3000),
                threads: 1,
                output: std::env::temp_dir().join("nif-auto-fourier-grid.nif"),
                ..CompressOptions::default()
            };
            compress_dataset(&ds, &opts, &mut Quiet).unwrap()
        };
        let (l10, _) = run(Some(10));
        let (auto, summary) = run(None);
        let note = choice_note(&summary);
        assert!(
            note.contains("grid cell centres") && note.contains("L=10"),
            "{note}"
        );
        assert_eq!(summary.domain, "box", "a complete grid keeps its box");
        let fresh = cloud(3000, 3);
        assert_as_good_as_l10("grid: ", &auto, &l10, &fresh, note);
    }
}
