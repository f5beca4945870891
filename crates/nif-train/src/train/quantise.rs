//! Quantised weights (NeurComp's): a k-means codebook of 2^b entries per weight matrix, then a
//! short quantisation-aware fine-tune with the codebooks fixed.
//!
//! **Codebooks.** For each quantised layer ([`Quantisation::hidden`]: every layer but each
//! network's first and last), one-dimensional k-means over the matrix's weights: the entries start
//! at the quantiles of the sorted weights and Lloyd's iterations move each to the mean of the
//! weights nearest it (on sorted data a cluster is a run, so an iteration is a binary search per
//! boundary and a difference of prefix sums). The entries are then rounded to the file's float
//! precision, so the fine-tune trains against exactly what the file stores.
//!
//! **Fine-tune.** The latent float weights keep training; every step's forward and backward pass
//! runs on their projection — each quantised weight replaced by its nearest codebook entry, every
//! other parameter rounded to the file's precision — and the gradient there updates the latent
//! weights (the straight-through estimator). A weight may change entry as it moves; the entries
//! themselves stay fixed. The result is the projection of the last latent weights, which
//! [`nif_core::weights::NifFile::to_bytes`] stores as codebook and indices without loss.
//!
//! Deterministic: sorting, k-means and the projection are sequential and elementwise, so the
//! result depends on the seed and the configuration alone, never on the thread count.

use std::ops::Range;

use nif_core::weights::{
    Precision, Quantisation, TENSOR_HEADER_ESTIMATE, domain_layer_names, tensor_bytes,
    value_layer_names,
};
use nif_core::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
use serde::Serialize;

use super::{Observer, Schedule, TrainConfig, TrainNet, TrainReport, run_steps};
use crate::{Error, Result};

/// Lloyd's iterations at most; 1-D k-means from quantiles settles in far fewer.
const KMEANS_ITERATIONS: usize = 60;

/// The k-means codebook of `weights` with at most `k` entries, each exact at `precision`,
/// ascending and distinct. Fewer entries where the weights hold fewer distinct values (or where
/// clusters merge on rounding).
pub fn kmeans_codebook(weights: &[f32], k: usize, precision: Precision) -> Vec<f32> {
    let mut sorted: Vec<f64> = weights
        .iter()
        .filter(|w| w.is_finite())
        .map(|&w| f64::from(w))
        .collect();
    if sorted.is_empty() || k == 0 {
        return Vec::new();
    }
    sorted.sort_unstable_by(f64::total_cmp);
    let mut distinct = sorted.clone();
    distinct.dedup();
    let mut centres: Vec<f64> = if distinct.len() <= k {
        distinct
    } else {
        let n = sorted.len();
        let mut prefix = Vec::with_capacity(n + 1);
        prefix.push(0.0f64);
        for &w in &sorted {
            prefix.push(prefix[prefix.len() - 1] + w);
        }
        let mut c: Vec<f64> = (0..k)
            .map(|j| sorted[((2 * j + 1) * n / (2 * k)).min(n - 1)])
            .collect();
        c.dedup();
        for _ in 0..KMEANS_ITERATIONS {
            let mut next = Vec::with_capacity(c.len());
            let mut lo = 0;
            for j in 0..c.len() {
                let hi = if j + 1 < c.len() {
                    let boundary = 0.5 * (c[j] + c[j + 1]);
                    sorted.partition_point(|&w| w < boundary)
                } else {
                    n
                };
                if hi > lo {
                    next.push((prefix[hi] - prefix[lo]) / (hi - lo) as f64);
                }
                lo = hi;
            }
            if next == c {
                break;
            }
            c = next;
        }
        c
    };
    let mut out: Vec<f32> = centres
        .drain(..)
        .map(|c| precision.round(c as f32))
        .filter(|c| c.is_finite())
        .collect();
    out.sort_unstable_by(f32::total_cmp);
    out.dedup_by(|a, b| a.to_bits() == b.to_bits());
    out
}

/// The entry of the ascending `codebook` nearest `w` (the lower one on a tie).
pub fn nearest(codebook: &[f32], w: f32) -> f32 {
    let i = codebook.partition_point(|&c| c < w);
    match (i.checked_sub(1).map(|j| codebook[j]), codebook.get(i)) {
        (Some(a), Some(&b)) => {
            if w - a <= b - w {
                a
            } else {
                b
            }
        }
        (Some(a), None) => a,
        (None, Some(&b)) => b,
        (None, None) => w,
    }
}

/// How the fine-tune treats the quantised weights (the codebooks stay fixed in every mode).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum FineTune {
    /// Straight-through: the latent weights start where training left them and each step uses
    /// their nearest entries, so a weight changes entry as soon as it crosses a midpoint.
    Latent,
    /// Straight-through from the entries: the latent weights start on their entries, so a
    /// weight changes entry only once its gradient has moved it half a cell.
    #[default]
    FromEntries,
    /// The quantised weights keep their k-means entries; only the float parameters (biases, the
    /// first and the last layer) train.
    Frozen,
}

/// What a file stores of a flat parameter vector: the quantised layers' weights as their nearest
/// codebook entries (or, frozen, their entries at the start), everything else rounded to the
/// precision.
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    precision: Precision,
    /// (weight range in the flat vector, its codebook).
    codebooks: Vec<(Range<usize>, Vec<f32>)>,
    /// The quantised weights held fixed, by range ([`FineTune::Frozen`]).
    frozen: Option<Vec<Vec<f32>>>,
}

impl Projection {
    /// k-means codebooks for the layers `q` names among `layers` (tensor prefix and layout, as
    /// [`value_layer_names`] gives them), taken from the weights in `theta`.
    fn fit(
        theta: &[f32],
        layers: &[(String, nif_core::nets::LayerLayout)],
        q: &Quantisation,
        precision: Precision,
    ) -> Self {
        let codebooks = layers
            .iter()
            .filter(|(name, _)| q.quantises(name))
            .map(|(_, l)| {
                let r = l.weight_range();
                let cb = kmeans_codebook(&theta[r.clone()], q.capacity(), precision);
                (r, cb)
            })
            .collect();
        Self {
            precision,
            codebooks,
            frozen: None,
        }
    }

    /// Writes the projection of `theta` into `out` (the same length).
    pub fn apply(&self, theta: &[f32], out: &mut [f32]) {
        for (o, &t) in out.iter_mut().zip(theta) {
            *o = self.precision.round(t);
        }
        for (k, (r, cb)) in self.codebooks.iter().enumerate() {
            match &self.frozen {
                Some(f) => out[r.clone()].copy_from_slice(&f[k]),
                None => {
                    for (o, &t) in out[r.clone()].iter_mut().zip(&theta[r.clone()]) {
                        *o = nearest(cb, t);
                    }
                }
            }
        }
    }

    /// Prepares `theta` for a fine-tune in `mode`: moves the latent weights onto their entries,
    /// or freezes the quantised weights at them.
    fn start(&mut self, theta: &mut [f32], mode: FineTune) {
        match mode {
            FineTune::Latent => {}
            FineTune::FromEntries => {
                let mut out = vec![0.0; theta.len()];
                self.apply(theta, &mut out);
                for (r, _) in &self.codebooks {
                    theta[r.clone()].copy_from_slice(&out[r.clone()]);
                }
            }
            FineTune::Frozen => {
                let frozen = self
                    .codebooks
                    .iter()
                    .map(|(r, cb)| theta[r.clone()].iter().map(|&t| nearest(cb, t)).collect())
                    .collect();
                self.frozen = Some(frozen);
            }
        }
    }

    /// Entries of each codebook, in layer order.
    pub fn codebook_sizes(&self) -> Vec<usize> {
        self.codebooks.iter().map(|(_, c)| c.len()).collect()
    }
}

/// The fine-tune's settings from the main run's: `steps` steps at a tenth of the peak rate,
/// cosine to 1 %, the same batch, no checkpoints.
pub fn fine_tune_config(main: &TrainConfig, samples: usize, steps: usize) -> TrainConfig {
    let per_epoch = main.steps_per_epoch(samples).max(1);
    TrainConfig {
        epochs: steps.div_ceil(per_epoch).max(1),
        max_steps: Some(steps),
        lr: main.lr * FINE_TUNE_LR,
        schedule: Schedule::Cosine {
            final_fraction: 0.01,
        },
        checkpoint_every: None,
        seed: main.seed ^ 0x5141_5400,
        ..main.clone()
    }
}

/// The fine-tune's peak rate as a fraction of the main run's.
pub const FINE_TUNE_LR: f32 = 0.1;

/// What quantising a network did.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantiseReport {
    /// Entries of each quantised layer's codebook.
    pub codebook_sizes: Vec<usize>,
    /// The fine-tune (`None` with 0 steps).
    pub fine_tune: Option<TrainReport>,
}

/// Quantises `net` as `q` and `precision` store it, then fine-tunes it for `cfg`'s steps with
/// the codebooks fixed, in the given mode (`cfg = None`: no fine-tune, the k-means projection
/// alone). Afterwards `net` holds exactly what the file will store.
pub fn quantise_value(
    net: &mut ValueNet,
    q: &Quantisation,
    precision: Precision,
    points: &[[f32; 3]],
    targets: &[f32],
    cfg: Option<(&TrainConfig, FineTune)>,
    observer: &mut dyn Observer,
) -> Result<QuantiseReport> {
    quantise_net(net, (q, precision), (points, targets), cfg, observer)
}

/// As [`quantise_value`], for the domain network on its SDF samples.
pub fn quantise_domain(
    net: &mut DomainNet,
    q: &Quantisation,
    precision: Precision,
    points: &[[f32; 3]],
    sdf: &[f32],
    cfg: Option<(&TrainConfig, FineTune)>,
    observer: &mut dyn Observer,
) -> Result<QuantiseReport> {
    quantise_net(net, (q, precision), (points, sdf), cfg, observer)
}

/// The shared body of [`quantise_value`] and [`quantise_domain`]: fits the codebooks, fine-tunes
/// through the projection, leaves the projected parameters in `net`.
fn quantise_net<N: TrainNet>(
    net: &mut N,
    (q, precision): (&Quantisation, Precision),
    (points, targets): (&[[f32; 3]], &[f32]),
    cfg: Option<(&TrainConfig, FineTune)>,
    observer: &mut dyn Observer,
) -> Result<QuantiseReport> {
    let mut theta = net.flat_params();
    let mut proj = Projection::fit(&theta, &net.layer_names(), q, precision);
    let fine_tune = match cfg {
        Some((cfg, mode)) => {
            proj.start(&mut theta, mode);
            let cfg = TrainConfig {
                checkpoint_every: None,
                ..cfg.clone()
            };
            Some(run_steps(
                &net.model(&cfg),
                net.shape(),
                &mut theta,
                points,
                targets,
                &cfg,
                None,
                Some(&proj),
                observer,
            )?)
        }
        None => None,
    };
    let mut out = vec![0.0; theta.len()];
    proj.apply(&theta, &mut out);
    net.set_flat_params(&out)?;
    Ok(QuantiseReport {
        codebook_sizes: proj.codebook_sizes(),
        fine_tune,
    })
}

/// How a compressed network is stored: `--bits 32` (f32), `16` (f16), or b ≤ 12 (codebooks of
/// 2^b entries for the hidden layers, f16 for the rest, as NeurComp).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Storage {
    /// Precision of the float tensors and codebooks.
    pub precision: Precision,
    /// Index bits of the quantised layers (`None`: no layer is quantised).
    pub bits: Option<u32>,
}

impl Default for Storage {
    fn default() -> Self {
        Self::F32
    }
}

impl Storage {
    /// Every parameter as f32.
    pub const F32: Self = Self {
        precision: Precision::F32,
        bits: None,
    };

    /// `--bits`: 32, 16, or 1..=12 index bits (checked by [`check_bits`]).
    pub fn from_bits(bits: u32) -> Result<Self> {
        check_bits(bits)?;
        Ok(match bits {
            32 => Self::F32,
            16 => Self {
                precision: Precision::F16,
                bits: None,
            },
            b => Self {
                precision: Precision::F16,
                bits: Some(b),
            },
        })
    }

    /// The bit width this storage is called by: 32, 16 or the index bits.
    pub fn bits(&self) -> u32 {
        self.bits.unwrap_or(if self.precision == Precision::F16 {
            16
        } else {
            32
        })
    }

    /// The quantisation of a file holding these networks.
    pub fn quantisation(
        &self,
        value: Option<&ValueNetSpec>,
        domain: Option<&DomainNetSpec>,
    ) -> Option<Quantisation> {
        self.bits.map(|b| Quantisation::hidden(b, value, domain))
    }

    /// Bytes of a value network stored this way: its tensors' data and an allowance for their
    /// entries in the file's header ([`TENSOR_HEADER_ESTIMATE`] each).
    pub fn value_bytes(&self, spec: &ValueNetSpec) -> usize {
        let q = self.quantisation(Some(spec), None);
        let (bytes, tensors) = tensor_bytes(&value_layer_names(spec), self.precision, q.as_ref());
        bytes + tensors * TENSOR_HEADER_ESTIMATE
    }

    /// As [`Self::value_bytes`], for a domain network.
    pub fn domain_bytes(&self, spec: &DomainNetSpec) -> usize {
        let q = self.quantisation(None, Some(spec));
        let (bytes, tensors) = tensor_bytes(&domain_layer_names(spec), self.precision, q.as_ref());
        bytes + tensors * TENSOR_HEADER_ESTIMATE
    }
}

/// Rounds every parameter of a flat vector to `precision` (what an unquantised file stores).
pub fn round_all(theta: &mut [f32], precision: Precision) {
    theta.iter_mut().for_each(|t| *t = precision.round(*t));
}

/// Checks a bit width for `--bits`: 1..=[`Quantisation::MAX_BITS`] quantise, 16 and 32 store
/// floats.
pub fn check_bits(bits: u32) -> Result<()> {
    if (1..=Quantisation::MAX_BITS).contains(&bits) || bits == 16 || bits == 32 {
        Ok(())
    } else {
        Err(Error::BadInput(format!(
            "--bits {bits}: expected 32 or 16 (floats) or 1..={} (codebook indices)",
            Quantisation::MAX_BITS
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_finds_the_clusters_and_rounds_them() {
        // Three tight clusters.
        let w: Vec<f32> = (0..300)
            .map(|i| [-0.5, 0.1, 0.7][i % 3] + 1e-4 * ((i * 37 % 11) as f32 - 5.0))
            .collect();
        let cb = kmeans_codebook(&w, 3, Precision::F32);
        assert_eq!(cb.len(), 3);
        for (c, want) in cb.iter().zip([-0.5, 0.1, 0.7]) {
            assert!((c - want).abs() < 2e-4, "{cb:?}");
        }
        // f16: every entry exact at f16.
        let cb = kmeans_codebook(&w, 3, Precision::F16);
        assert!(cb.iter().all(|&c| Precision::F16.round(c) == c));
        // Fewer distinct values than entries: the values themselves.
        assert_eq!(
            kmeans_codebook(&[0.5, 0.25, 0.5], 8, Precision::F32),
            [0.25, 0.5]
        );
        assert!(kmeans_codebook(&[], 8, Precision::F32).is_empty());
    }

    #[test]
    fn kmeans_error_falls_with_more_bits() {
        let w: Vec<f32> = (0..4000)
            .map(|i| ((i as f32) * 0.618).sin() * 0.3)
            .collect();
        let mse = |k| {
            let cb = kmeans_codebook(&w, k, Precision::F32);
            w.iter()
                .map(|&x| (x - nearest(&cb, x)).powi(2))
                .sum::<f32>()
                / w.len() as f32
        };
        let (m4, m16, m256) = (mse(4), mse(16), mse(256));
        assert!(m4 > 8.0 * m16 && m16 > 8.0 * m256, "{m4} {m16} {m256}");
    }

    #[test]
    fn nearest_picks_the_closest_entry() {
        let cb = [-1.0, 0.0, 0.5];
        assert_eq!(nearest(&cb, -5.0), -1.0);
        assert_eq!(nearest(&cb, 0.2), 0.0);
        assert_eq!(nearest(&cb, 0.3), 0.5);
        assert_eq!(nearest(&cb, 0.25), 0.0);
        assert_eq!(nearest(&cb, 9.0), 0.5);
    }

    #[test]
    fn bits_are_checked() {
        for b in [1, 8, 12, 16, 32] {
            check_bits(b).unwrap();
        }
        for b in [0, 13, 15, 24, 64] {
            assert!(check_bits(b).is_err(), "{b}");
        }
    }
}
