//! Training of both networks with forward and backward passes written by hand (no autodiff
//! framework): mini-batch MSE, Adam, a learning-rate schedule, seeded shuffling, multi-threaded,
//! checkpoints that resume bit for bit, and the metrics the CLI reports.
//!
//! # How a step runs
//! A batch is cut into chunks of a fixed length that depends only on the batch size and the
//! network's width (`chunk_len`); each chunk's forward and backward pass (matrix products by
//! `matrixmultiply`, element-wise kernels by [`simd`]) writes its own gradient, and the chunk
//! gradients are summed in chunk order. Which thread ran a chunk never changes a bit, so **the same
//! seed and configuration give the same weights for any thread count** on a given machine (the
//! GEMM kernel picked for the CPU, FMA or not, can differ between machines).
//!
//! # Determinism and checkpoints
//! The permutation of epoch `e` is a pure function of `(seed, e)`, and Adam's state is its two
//! moment vectors, so a [`Checkpoint`] (parameters, moments, step counter, configuration) is the
//! whole state of a run: resuming from one ends with the same bits as never stopping.
//!
//! # Units
//! Points are normalised (unit sphere), values in [−1, 1], signed distances divided by the
//! sphere's radius; every loss, error and PSNR here is in those normalised units. PSNR is
//! `20·log10(2) − 10·log10(mse)` (the peak-to-peak range of [−1, 1] is 2).

mod backprop;
mod checkpoint;
mod domain;
mod metrics;
pub mod quantise;
pub mod search;
mod value;

// The kernels live in `nif-kernels`, shared with inference; the submodules name them as before.
use nif_kernels::{gemm, simd};

#[cfg(test)]
mod tests;

use std::time::Instant;

use nif_core::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use checkpoint::{Checkpoint, NetShape};
pub use metrics::{SdfMetrics, ValueMetrics, psnr_db, sdf_metrics, value_metrics};

use crate::{Error, Result};

/// Which network a configuration is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Role {
    /// The value network fΘ.
    Value,
    /// The domain network gΦ.
    Domain,
}

/// A named set of training settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TrainPreset {
    /// The paper's: 40 epochs, learning-rate half-life of 2 epochs, lr 1e-3, batch 4096 for the
    /// value network (as the peer script) and 256 for the domain network.
    Paper,
    /// nif's: the best accuracy per second of training measured in BENCHMARKS.md — a budget of
    /// optimiser steps (20 000, or 2 epochs if that is more) at batch 256 with cosine decay, so
    /// small datasets are not starved of steps; peak rate 5e-4 for the value network, 3e-3 for the
    /// domain network.
    #[default]
    Default,
}

/// How the learning rate changes over a run. `step` counts optimiser updates from 0.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Schedule {
    /// The initial rate throughout.
    Constant,
    /// `lr · 0.5^(step / (h · steps_per_epoch))`: Keras' `ExponentialDecay(lr, h·steps, 0.5)`, the
    /// paper's schedule with h = 2.
    HalfLifeEpochs(f32),
    /// `lr · 0.5^(step / h)`.
    HalfLifeSteps(f32),
    /// Cosine decay from `lr` to `lr · final_fraction` over the run's total steps.
    Cosine {
        /// The rate at the last step, as a fraction of the initial one.
        final_fraction: f32,
    },
}

impl Schedule {
    /// The learning rate of update `step` (0-based).
    pub fn lr(&self, lr: f32, step: usize, steps_per_epoch: usize, total_steps: usize) -> f32 {
        let s = step as f64;
        let f = match *self {
            Self::Constant => 1.0,
            Self::HalfLifeEpochs(h) => 0.5f64.powf(s / (f64::from(h) * steps_per_epoch as f64)),
            Self::HalfLifeSteps(h) => 0.5f64.powf(s / f64::from(h)),
            Self::Cosine { final_fraction } => {
                let t = (s / total_steps.max(1) as f64).min(1.0);
                let c = 0.5 * (1.0 + (std::f64::consts::PI * t).cos());
                f64::from(final_fraction) + (1.0 - f64::from(final_fraction)) * c
            }
        };
        (f64::from(lr) * f) as f32
    }

    fn validate(&self) -> Result<()> {
        let ok = match *self {
            Self::Constant => true,
            Self::HalfLifeEpochs(h) | Self::HalfLifeSteps(h) => h.is_finite() && h > 0.0,
            Self::Cosine { final_fraction } => (0.0..=1.0).contains(&final_fraction),
        };
        if ok {
            Ok(())
        } else {
            Err(Error::Training(format!(
                "schedule {self:?}: half-lives must be positive, cosine's final fraction in [0, 1]"
            )))
        }
    }
}

/// Adam's constants (Keras' defaults: β1 0.9, β2 0.999, ε 1e-7).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Decay of the first moment.
    pub beta1: f32,
    /// Decay of the second moment.
    pub beta2: f32,
    /// Added to √v̂ in the denominator.
    pub epsilon: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-7,
        }
    }
}

/// Everything that decides a training run, plus how it reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Passes over the data. The run is `epochs × ceil(samples / batch)` steps, or
    /// [`Self::max_steps`] if that is fewer.
    pub epochs: usize,
    /// An upper bound on the optimiser steps (the step budget of the default preset).
    pub max_steps: Option<usize>,
    /// Samples per optimiser step. The last batch of an epoch holds the remainder.
    pub batch: usize,
    /// Initial learning rate.
    pub lr: f32,
    /// How the learning rate decays.
    pub schedule: Schedule,
    /// Adam's constants.
    pub adam: AdamConfig,
    /// Seed of the shuffling (the networks' initialisation has its own seed).
    pub seed: u64,
    /// Worker threads; 0 = all cores (rayon's default). Does not change the result.
    pub threads: usize,
    /// Hand a [`Checkpoint`] to [`Observer::checkpoint`] every this many steps.
    pub checkpoint_every: Option<usize>,
    /// Call [`Observer::progress`] every this many steps (and after the last); 0 = about 100 times
    /// per run.
    pub progress_every: usize,
    /// Domain networks only: train on DeepSDF's clamped loss `(clamp(y, ±c) − clamp(t, ±c))²`
    /// (normalised units), which spends the network on the band `|t| < c` around the boundary;
    /// the gradient passes straight through the prediction's clamp, so a wrong sign far from the
    /// boundary is still corrected. `None` (the default) is the plain squared error.
    #[serde(default)]
    pub sdf_clamp: Option<f32>,
}

impl TrainConfig {
    /// The settings of `preset` for a network of `parameters` parameters in `role` trained on
    /// `samples` samples.
    pub fn preset(preset: TrainPreset, role: Role, samples: usize, parameters: usize) -> Self {
        let base = Self {
            epochs: 40,
            max_steps: None,
            batch: 4096,
            lr: 1e-3,
            schedule: Schedule::HalfLifeEpochs(2.0),
            adam: AdamConfig::default(),
            seed: 0,
            threads: 0,
            checkpoint_every: None,
            progress_every: 0,
            sdf_clamp: None,
        };
        match (preset, role) {
            (TrainPreset::Paper, Role::Value) => base,
            (TrainPreset::Paper, Role::Domain) => Self { batch: 256, ..base },
            (TrainPreset::Default, role) => {
                let plan = match role {
                    Role::Value => DEFAULT_VALUE,
                    Role::Domain => DEFAULT_DOMAIN,
                };
                let per_epoch = samples.div_ceil(plan.batch).max(1);
                let by_size = plan
                    .steps_per_parameter
                    .saturating_mul(parameters)
                    .min(plan.max_size_steps);
                let steps = plan
                    .steps
                    .max(plan.min_epochs.saturating_mul(per_epoch))
                    .max(by_size);
                Self {
                    epochs: steps.div_ceil(per_epoch),
                    max_steps: Some(steps),
                    batch: plan.batch,
                    lr: plan.lr,
                    schedule: Schedule::Cosine {
                        final_fraction: plan.final_fraction,
                    },
                    ..base
                }
            }
        }
    }

    /// Optimiser steps of one epoch over `samples` samples.
    pub fn steps_per_epoch(&self, samples: usize) -> usize {
        samples.div_ceil(self.batch.max(1))
    }

    /// Optimiser steps of the whole run over `samples` samples.
    pub fn total_steps(&self, samples: usize) -> usize {
        let all = self.epochs.saturating_mul(self.steps_per_epoch(samples));
        self.max_steps.map_or(all, |m| m.min(all))
    }

    /// Checks the settings make a run.
    pub fn validate(&self) -> Result<()> {
        if self.batch == 0 {
            return Err(Error::Training("the batch size must be at least 1".into()));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(Error::Training(format!(
                "learning rate {} must be positive",
                self.lr
            )));
        }
        if let Some(c) = self.sdf_clamp
            && !(c.is_finite() && c > 0.0)
        {
            return Err(Error::Training(format!(
                "the SDF clamp {c} must be positive"
            )));
        }
        let a = &self.adam;
        if !((0.0..1.0).contains(&a.beta1) && (0.0..1.0).contains(&a.beta2) && a.epsilon > 0.0) {
            return Err(Error::Training(format!(
                "Adam constants {a:?}: β1 and β2 must lie in [0, 1), ε must be positive"
            )));
        }
        if self.checkpoint_every == Some(0) {
            return Err(Error::Training(
                "checkpoint_every must be at least 1".into(),
            ));
        }
        self.schedule.validate()
    }

    /// Whether `other` follows the same trajectory (it may differ in threads and reporting).
    fn same_run(&self, other: &Self) -> bool {
        let strip = |c: &Self| Self {
            threads: 0,
            checkpoint_every: None,
            progress_every: 0,
            ..c.clone()
        };
        strip(self) == strip(other)
    }
}

/// The shape of a default preset: a step budget, so a small dataset gets as many optimiser steps
/// as a large one, raised for large data (passes over it) and large networks (steps per
/// parameter).
#[derive(Clone, Copy)]
struct DefaultPlan {
    batch: usize,
    lr: f32,
    /// Optimiser steps, unless `min_epochs` or `steps_per_parameter` needs more.
    steps: usize,
    /// Passes over the data at least (large datasets).
    min_epochs: usize,
    /// Steps per network parameter at least (large networks), up to `max_size_steps`.
    steps_per_parameter: usize,
    /// The most steps `steps_per_parameter` asks for.
    max_size_steps: usize,
    /// Cosine decay to this fraction of `lr`.
    final_fraction: f32,
}

/// The value network's default, measured on hydrogen.vti and a 64³ sum of Gaussians at ratios
/// 20–500 (BENCHMARKS.md): batch 256 beats 512 and 1024 per second of training (≈ 4 dB at equal
/// samples for ≈ 20 % more time per sample), 128 gains ≈ 1 dB per sample but costs ≈ 20 % more
/// and splits into too few chunks to use more cores; a peak rate of 1e-3 is as good on average but
/// its final PSNR varies by ±3 dB between seeds, 5e-4 by ±0.3 dB; cosine decay beat half-lives of
/// 1/3–1/8 of the run by 2–5 dB. 20 000 steps is the knee: 55 dB at 10 000, 59 at 20 000, 61.4 at
/// 40 000 (hydrogen, ratio 50, 4,985 parameters). Larger networks need more steps: 4 a parameter
/// (the knee's rate) gained 3.1 dB on hydrogen at ratio 25 (10,235 parameters: 20,000 → 40,000
/// steps) and 3.5–4.0 dB on a 9-million-sample grid at ratio 200 (44,885 parameters: 2 epochs,
/// 70,304 steps, → 140,000 and 210,000), where a larger batch at the same epochs lost 4 dB
/// (BENCHMARKS.md, "Training that scales"). Capped at 250,000 steps.
const DEFAULT_VALUE: DefaultPlan = DefaultPlan {
    batch: 256,
    lr: 5e-4,
    steps: 20_000,
    min_epochs: 2,
    steps_per_parameter: 4,
    max_size_steps: 250_000,
    final_fraction: 0.01,
};

/// The domain network's default. First measured on 200 000 SDF samples of a torus ∪ box − sphere
/// (a ReLU net of 1148 parameters): the ReLU net takes a higher rate than the sine net (3e-3 beat
/// 1e-3 and 2e-3), and 20 000 steps reach 95 % sign accuracy near the surface and a mean error of
/// 0.0076 where the paper's schedule ends at 85 % and 0.0196. Then on the real boundaries of
/// bunny, cow and disk_out_ref at ratio 50 (92–476 parameters, `bench/sdf_study.py`): 60 000
/// steps at 1e-2 with the clamped loss raised the sign accuracy within 0.01 r from 0.60 / 0.64 /
/// 0.78 to 0.64 / 0.70 / 0.92 (BENCHMARKS.md, "A boundary that holds").
const DEFAULT_DOMAIN: DefaultPlan = DefaultPlan {
    batch: 256,
    lr: 1e-2,
    steps: 60_000,
    min_epochs: 2,
    steps_per_parameter: 0,
    max_size_steps: 0,
    final_fraction: 0.01,
};

/// What the trainer reports every [`TrainConfig::progress_every`] steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// Optimiser steps done.
    pub step: usize,
    /// Steps of the whole run.
    pub total_steps: usize,
    /// The epoch the last step belonged to (0-based).
    pub epoch: usize,
    /// Mean batch loss (MSE, normalised units) since the previous report.
    pub loss: f32,
    /// [`psnr_db`] of that loss: an estimate of the training PSNR.
    pub psnr_db: f32,
    /// Samples per second since the run (or its resumption) started.
    pub samples_per_s: f64,
    /// Learning rate of the last step.
    pub lr: f32,
    /// Seconds since the run (or its resumption) started.
    pub seconds: f64,
}

/// An observer's answer: go on or stop after this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Keep training.
    Continue,
    /// Stop now; the network gets the weights of the last step.
    Stop,
}

/// Receives progress reports and checkpoints during a run. Any `FnMut(&Progress) -> Control` is an
/// observer that ignores checkpoints; [`Silent`] ignores everything.
pub trait Observer {
    /// Called every [`TrainConfig::progress_every`] steps and after the last.
    fn progress(&mut self, _progress: &Progress) -> Control {
        Control::Continue
    }

    /// Called every [`TrainConfig::checkpoint_every`] steps; an error ends the run with it.
    fn checkpoint(&mut self, _checkpoint: &Checkpoint) -> Result<()> {
        Ok(())
    }
}

impl<F: FnMut(&Progress) -> Control> Observer for F {
    fn progress(&mut self, progress: &Progress) -> Control {
        self(progress)
    }
}

/// An observer that ignores everything.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Observer for Silent {}

/// The summary of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainReport {
    /// Optimiser steps done (counting those before a resumption).
    pub steps: usize,
    /// Steps the run was configured for.
    pub total_steps: usize,
    /// Passes over the data done, fractional.
    pub epochs: f64,
    /// Wall-clock seconds of this call (training only, not set-up).
    pub seconds: f64,
    /// Mean batch loss over the last progress interval (normalised units).
    pub final_loss: f32,
    /// Samples per second of this call.
    pub samples_per_s: f64,
    /// Whether the observer stopped the run early.
    pub stopped: bool,
    /// The step this call resumed from, if it did.
    pub resumed_from: Option<usize>,
}

/// Trains `net` (its current weights are the starting point) to map `points` to `targets` by
/// mini-batch MSE. With `resume`, the run continues from that checkpoint instead (the checkpoint's
/// weights replace `net`'s) and ends bit for bit where an uninterrupted run would.
pub fn train_value(
    net: &mut ValueNet,
    points: &[[f32; 3]],
    targets: &[f32],
    cfg: &TrainConfig,
    resume: Option<&Checkpoint>,
    observer: &mut dyn Observer,
) -> Result<TrainReport> {
    train_net(net, points, targets, cfg, resume, observer)
}

/// Trains the domain network on signed distances `sdf` (normalised, negative inside) at `points`,
/// like [`train_value`].
pub fn train_domain(
    net: &mut DomainNet,
    points: &[[f32; 3]],
    sdf: &[f32],
    cfg: &TrainConfig,
    resume: Option<&Checkpoint>,
    observer: &mut dyn Observer,
) -> Result<TrainReport> {
    train_net(net, points, sdf, cfg, resume, observer)
}

/// The shared body of [`train_value`] and [`train_domain`].
fn train_net<N: TrainNet>(
    net: &mut N,
    points: &[[f32; 3]],
    targets: &[f32],
    cfg: &TrainConfig,
    resume: Option<&Checkpoint>,
    observer: &mut dyn Observer,
) -> Result<TrainReport> {
    net.validate()?;
    let model = net.model(cfg);
    let mut theta = net.flat_params();
    let report = run_steps(
        &model,
        net.shape(),
        &mut theta,
        points,
        targets,
        cfg,
        resume,
        None,
        observer,
    )?;
    net.set_flat_params(&theta)?;
    Ok(report)
}

/// A network the trainer takes: [`ValueNet`] or [`DomainNet`], with the model its step loop runs.
pub(crate) trait TrainNet {
    /// The trainer's view of the network.
    type Model: ChunkModel;
    /// Checks the network's spec.
    fn validate(&self) -> Result<()>;
    /// The trainer's view of the network, with the loss `cfg` asks for.
    fn model(&self, cfg: &TrainConfig) -> Self::Model;
    /// The network's shape, as a checkpoint records it.
    fn shape(&self) -> NetShape;
    /// The tensor prefix and layout of each layer (as `nif_core::weights` names them).
    fn layer_names(&self) -> Vec<(String, nif_core::nets::LayerLayout)>;
    /// The parameters as one flat vector.
    fn flat_params(&self) -> Vec<f32>;
    /// Replaces the parameters with a flat vector laid out as [`Self::flat_params`].
    fn set_flat_params(&mut self, theta: &[f32]) -> Result<()>;
}

/// One network as the step loop sees it: a chunked forward/backward pass on a flat parameter
/// vector laid out as the network's `flat_params`.
pub(crate) trait ChunkModel: Sync {
    /// Per-chunk working memory.
    type Scratch: Send;
    /// Length of the flat parameter vector.
    fn parameters(&self) -> usize;
    /// Widest layer input or output, which bounds the chunk length (see [`chunk_len`]).
    fn widest(&self) -> usize;
    /// Scratch for chunks of up to `n` points.
    fn scratch(&self, n: usize) -> Self::Scratch;
    /// Copies the points and targets of `idx` into the scratch.
    fn load(&self, s: &mut Self::Scratch, points: &[[f32; 3]], targets: &[f32], idx: &[u32]);
    /// The outputs for the `n` loaded points.
    #[cfg(test)]
    fn outputs<'s>(&self, theta: &[f32], s: &'s mut Self::Scratch, n: usize) -> &'s [f32];
    /// Writes into `grad` the gradient of `scale · Σ (y − t)²` over the `n` loaded points and
    /// returns `Σ (y − t)²`.
    fn gradient(
        &self,
        theta: &[f32],
        s: &mut Self::Scratch,
        n: usize,
        scale: f32,
        grad: &mut [f32],
    ) -> f64;
}

/// Points per chunk for a batch of `batch` through a network whose widest layer is `widest`:
/// about a quarter of the batch (so a batch of 512 keeps 4 threads busy), between 16 and 256
/// points, and small enough that `matrixmultiply` never starts threads of its own inside a chunk
/// (it does above 2¹⁵ elements of A plus B). A function of the batch and the shape only, never of
/// the thread count.
pub(crate) fn chunk_len(batch: usize, widest: usize) -> usize {
    let quarter = batch.div_ceil(4).next_multiple_of(16);
    let cap = (16_383 / widest.max(1)) / 16 * 16;
    quarter.min(256).min(cap).max(16)
}

/// A network shape in the words of the flags that set it.
fn describe_shape(shape: &NetShape) -> String {
    match shape {
        NetShape::Value(v) => format!(
            "a value network of width {}, {} blocks, Fourier L = {}",
            v.width, v.blocks, v.fourier
        ),
        NetShape::Domain(d) => format!(
            "a domain network of {} hidden layers of width {}",
            d.hidden_layers, d.width
        ),
    }
}

/// Reads a run's state from a checkpoint after checking it belongs to this run.
fn check_resume(
    ck: &Checkpoint,
    shape: &NetShape,
    cfg: &TrainConfig,
    samples: usize,
    fingerprint: u64,
    params: usize,
) -> Result<()> {
    if &ck.shape != shape {
        return Err(Error::Training(format!(
            "the checkpoint beside the output (--resume) holds {}, this run trains {} (another \
             --ratio, --byte-ratio, --width, --blocks, --fourier or --bits than the run that \
             wrote it): resume with that run's flags, or delete the checkpoint",
            describe_shape(&ck.shape),
            describe_shape(shape)
        )));
    }
    if !ck.config.same_run(cfg) {
        let (a, b) = (&ck.config, cfg);
        let mut differ = Vec::new();
        let mut cmp = |what: &str, x: String, y: String| {
            if x != y {
                differ.push(format!("{what} {x} (this run: {y})"));
            }
        };
        cmp(
            "steps",
            format!("{:?}", a.max_steps),
            format!("{:?}", b.max_steps),
        );
        cmp("epochs", a.epochs.to_string(), b.epochs.to_string());
        cmp("batch", a.batch.to_string(), b.batch.to_string());
        cmp("learning rate", a.lr.to_string(), b.lr.to_string());
        cmp("seed", a.seed.to_string(), b.seed.to_string());
        cmp(
            "schedule",
            format!("{:?}", a.schedule),
            format!("{:?}", b.schedule),
        );
        cmp(
            "SDF clamp",
            format!("{:?}", a.sdf_clamp),
            format!("{:?}", b.sdf_clamp),
        );
        if differ.is_empty() {
            differ.push(format!("optimiser {:?} (this run: {:?})", a.adam, b.adam));
        }
        return Err(Error::Training(format!(
            "the checkpoint beside the output (--resume) was taken with other training \
             settings: {}; resume with the flags of that run (--steps, --epochs, --batch, \
             --seed, --time), or delete the checkpoint",
            differ.join(", ")
        )));
    }
    if ck.samples != samples || ck.data_fingerprint != fingerprint {
        return Err(Error::Training(format!(
            "the checkpoint was taken on other data ({} samples, fingerprint {:016x}; these are {} \
             samples, {:016x})",
            ck.samples, ck.data_fingerprint, samples, fingerprint
        )));
    }
    if [ck.params.len(), ck.adam_m.len(), ck.adam_v.len()] != [params; 3] {
        return Err(Error::Training(
            "the checkpoint's vectors do not fit the network".into(),
        ));
    }
    Ok(())
}

/// FNV-1a over the bits of the points and targets: checks a checkpoint is resumed on its data.
fn fingerprint(points: &[[f32; 3]], targets: &[f32]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |v: f32| {
        for b in v.to_bits().to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    points.iter().flatten().for_each(|&v| eat(v));
    targets.iter().for_each(|&v| eat(v));
    h
}

/// The permutation of epoch `epoch`: a pure function of `(seed, epoch)`.
fn permutation(seed: u64, epoch: usize, n: usize) -> Vec<u32> {
    let key = seed
        ^ (epoch as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let mut rng = Pcg64Mcg::seed_from_u64(key);
    // n < 2^32 was checked by the caller.
    let mut p: Vec<u32> = (0..n as u32).collect();
    p.shuffle(&mut rng);
    p
}

fn check_data(points: &[[f32; 3]], targets: &[f32]) -> Result<()> {
    if points.len() != targets.len() {
        return Err(Error::BadInput(format!(
            "{} points but {} targets",
            points.len(),
            targets.len()
        )));
    }
    if points.is_empty() {
        return Err(Error::BadInput("no samples to train on".into()));
    }
    if u32::try_from(points.len()).is_err() {
        return Err(Error::BadInput(format!(
            "{} samples: the trainer takes at most 2^32 − 1",
            points.len()
        )));
    }
    if let Some(i) = points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(Error::BadInput(format!(
            "point {i} is {:?}: not finite",
            points[i]
        )));
    }
    if let Some(i) = targets.iter().position(|v| !v.is_finite()) {
        return Err(Error::BadInput(format!(
            "target {i} is {}: not finite",
            targets[i]
        )));
    }
    Ok(())
}

/// The step loop shared by both networks. With a `projection`, every forward and backward pass
/// runs on `projection` of the latent weights `theta`, which the gradient there updates
/// (quantisation-aware training; see [`quantise`]); `theta` ends as the latent weights and the
/// caller projects them.
#[expect(
    clippy::too_many_arguments,
    reason = "internal; the public entry points are narrow"
)]
fn run_steps<M: ChunkModel>(
    model: &M,
    shape: NetShape,
    theta: &mut [f32],
    points: &[[f32; 3]],
    targets: &[f32],
    cfg: &TrainConfig,
    resume: Option<&Checkpoint>,
    projection: Option<&quantise::Projection>,
    observer: &mut dyn Observer,
) -> Result<TrainReport> {
    cfg.validate()?;
    check_data(points, targets)?;
    let n = points.len();
    let params = model.parameters();
    debug_assert_eq!(params, theta.len());
    let fp = fingerprint(points, targets);
    let per_epoch = cfg.steps_per_epoch(n);
    let total = cfg.total_steps(n);
    let mut adam_m = vec![0.0f32; params];
    let mut adam_v = vec![0.0f32; params];
    let mut step = 0usize;
    if let Some(ck) = resume {
        check_resume(ck, &shape, cfg, n, fp, params)?;
        theta.copy_from_slice(&ck.params);
        adam_m.copy_from_slice(&ck.adam_m);
        adam_v.copy_from_slice(&ck.adam_v);
        step = ck.step;
    }
    let resumed_from = resume.map(|c| c.step);

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.threads)
        .build()
        .map_err(|e| Error::Training(format!("cannot start {} threads: {e}", cfg.threads)))?;
    let workers = pool.current_num_threads().max(1);
    let chunk = chunk_len(cfg.batch, model.widest());
    let chunks_per_batch = cfg.batch.min(n).div_ceil(chunk);
    let per_worker = chunks_per_batch.div_ceil(workers);
    let mut scratch: Vec<M::Scratch> = (0..workers).map(|_| model.scratch(chunk)).collect();
    let mut chunk_grads = vec![0.0f32; per_worker * workers * params];
    let mut chunk_loss = vec![0.0f64; per_worker * workers];
    let mut grad = vec![0.0f32; params];
    let mut projected = vec![0.0f32; if projection.is_some() { params } else { 0 }];

    let report_every = if cfg.progress_every == 0 {
        total.div_ceil(100).max(1)
    } else {
        cfg.progress_every
    };
    let start = Instant::now();
    let mut perm: Option<(usize, Vec<u32>)> = None;
    let (mut window_loss, mut window_steps) = (0.0f64, 0usize);
    let mut last_loss = f32::NAN;
    let mut seen = 0usize;
    let mut stopped = false;
    while step < total {
        let epoch = step / per_epoch;
        if perm.as_ref().is_none_or(|(e, _)| *e != epoch) {
            perm = Some((epoch, permutation(cfg.seed, epoch, n)));
        }
        let order = perm.as_ref().map_or(&[][..], |(_, p)| p.as_slice());
        let within = step % per_epoch;
        let idx = &order[within * cfg.batch..((within + 1) * cfg.batch).min(n)];

        let nchunks = idx.len().div_ceil(chunk);
        let scale = 1.0 / idx.len() as f32;
        let theta_ro: &[f32] = match projection {
            Some(p) => {
                p.apply(theta, &mut projected);
                &projected
            }
            None => theta,
        };
        pool.install(|| {
            scratch
                .par_iter_mut()
                .zip(chunk_grads.par_chunks_mut(per_worker * params))
                .zip(chunk_loss.par_chunks_mut(per_worker))
                .enumerate()
                .for_each(|(w, ((s, grads), losses))| {
                    for (local, (g, l)) in grads.chunks_mut(params).zip(losses).enumerate() {
                        let c = w * per_worker + local;
                        if c >= nchunks {
                            break;
                        }
                        let ids = &idx[c * chunk..((c + 1) * chunk).min(idx.len())];
                        model.load(s, points, targets, ids);
                        *l = model.gradient(theta_ro, s, ids.len(), scale, g);
                    }
                });
        });
        grad.copy_from_slice(&chunk_grads[..params]);
        let mut sq = chunk_loss[0];
        for c in 1..nchunks {
            simd::add_assign(&mut grad, &chunk_grads[c * params..(c + 1) * params]);
            sq += chunk_loss[c];
        }
        let loss = sq / idx.len() as f64;
        let lr = cfg.schedule.lr(cfg.lr, step, per_epoch, total);
        if !loss.is_finite() || grad.iter().any(|g| !g.is_finite()) {
            return Err(Error::Training(format!(
                "diverged at step {step} of {total} (epoch {epoch}): the loss became {loss}; \
                 try a lower learning rate than {lr:e} (e.g. half of {:e})",
                cfg.lr
            )));
        }
        adam_step(
            &cfg.adam,
            step + 1,
            lr,
            theta,
            &mut adam_m,
            &mut adam_v,
            &grad,
        );
        step += 1;
        seen += idx.len();
        window_loss += loss;
        window_steps += 1;

        if let Some(every) = cfg.checkpoint_every
            && step.is_multiple_of(every)
            && step < total
        {
            observer.checkpoint(&Checkpoint {
                shape: shape.clone(),
                config: cfg.clone(),
                step,
                samples: n,
                data_fingerprint: fp,
                params: theta.to_vec(),
                adam_m: adam_m.clone(),
                adam_v: adam_v.clone(),
            })?;
        }
        if step.is_multiple_of(report_every) || step == total {
            let secs = start.elapsed().as_secs_f64();
            last_loss = (window_loss / window_steps as f64) as f32;
            let progress = Progress {
                step,
                total_steps: total,
                epoch,
                loss: last_loss,
                psnr_db: psnr_db(f64::from(last_loss)) as f32,
                samples_per_s: seen as f64 / secs.max(1e-9),
                lr,
                seconds: secs,
            };
            (window_loss, window_steps) = (0.0, 0);
            if observer.progress(&progress) == Control::Stop {
                stopped = step < total;
                break;
            }
        }
    }
    if window_steps > 0 {
        last_loss = (window_loss / window_steps as f64) as f32;
    }
    let seconds = start.elapsed().as_secs_f64();
    Ok(TrainReport {
        steps: step,
        total_steps: total,
        epochs: step as f64 / per_epoch as f64,
        seconds,
        final_loss: last_loss,
        samples_per_s: seen as f64 / seconds.max(1e-9),
        stopped,
        resumed_from,
    })
}

/// One Adam update, Keras' form: `m ← m + (g − m)(1 − β1)`, `v ← v + (g² − v)(1 − β2)`,
/// `θ ← θ − α m / (√v + ε)` with `α = lr · √(1 − β2^t) / (1 − β1^t)` and `t` counted from 1.
fn adam_step(
    a: &AdamConfig,
    t: usize,
    lr: f32,
    theta: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &[f32],
) {
    let t = i32::try_from(t).unwrap_or(i32::MAX);
    let alpha = (f64::from(lr) * (1.0 - f64::from(a.beta2).powi(t)).sqrt()
        / (1.0 - f64::from(a.beta1).powi(t))) as f32;
    simd::adam(
        theta,
        m,
        v,
        g,
        1.0 - a.beta1,
        1.0 - a.beta2,
        a.epsilon,
        alpha,
    );
}

/// Sizes a value network for `budget` parameters the way `preset` does: the paper's fixed 8
/// blocks, or nif's depth and width chosen together ([`ValueNetSpec::for_budget`]).
pub fn value_spec_for(preset: TrainPreset, budget: usize, fourier: u32) -> Result<ValueNetSpec> {
    Ok(match preset {
        TrainPreset::Paper => ValueNetSpec::paper(budget, fourier)?,
        TrainPreset::Default => ValueNetSpec::for_budget(budget, fourier)?,
    })
}

/// Sizes a domain network of the default depth for `budget` parameters.
pub fn domain_spec_for(budget: usize) -> Result<DomainNetSpec> {
    Ok(DomainNetSpec::for_budget(
        budget,
        nif_core::nets::DEFAULT_DOMAIN_LAYERS,
    )?)
}
