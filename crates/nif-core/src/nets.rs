//! The two networks of `docs/DESIGN.md` — the value network fΘ (Fourier features, ω0, residual sine blocks)
//! and the domain network gΦ (a ReLU MLP) — with their shapes, parameter counts, sizing from a
//! budget, initialisation and CPU inference.
//!
//! ## One description of each network's layout
//!
//! [`ValueNetSpec::layout`] and [`DomainNetSpec::layout`] are the only places that work out a
//! network's layers: each [`LayerLayout`] names its layer ([`LayerName`]), gives its inputs,
//! outputs and [`Activation`], and the offsets of its weights and biases in the flat parameter
//! vector of [`ValueNet::flat_params`] / [`DomainNet::flat_params`]. Everything else reads them:
//! the parameter counts and multiply-adds here, construction and initialisation, the weight file's
//! tensor names and shapes (`weights`), the trainer's offsets into its parameter vector
//! (`nif-train`) and the shader generator (`nif-render`'s `gpu::codegen`), which adds the base of
//! the network in its parameter buffer.
//!
//! Inference works on *feature-major* activations: a chunk of `n` points is stored as
//! `features × n` (rows padded to a multiple of [`PAD`] points), so every layer is one product
//! `W · X` with the points as columns, run by `nif-kernels`' register-tiled kernel, with the value
//! network's sines and residual merges applied to each tile in registers (`gemm::dense_then`) and
//! the domain network's ReLU a loop over a row; all are picked at run time for the CPU's SIMD
//! extensions (AVX-512, AVX2, NEON), not by `-C target-cpu`. Summation order is fixed (bias first,
//! then inputs in ascending order, each a fused multiply-add) and does not depend on the batch
//! size, the SIMD variant or a point's place in its chunk, so the single-point and batch paths
//! return the same bits; the WGSL kernels sum in the same order. Sines are `nif-kernels`'
//! vectorised polynomial (`nif_kernels::simd::sin`, within about an ulp of the exact sine), and the
//! Fourier features come from one sine and cosine per coordinate (the trainer's `sincos`) by the
//! double-angle recurrence ([`encode_coordinate`]).

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use nif_kernels::gemm::{End, Mat, MatMut, dense_then};
use nif_kernels::simd;

use crate::{Error, Result};

/// Points evaluated per inner chunk of the batch path: small enough that a chunk's activations
/// stay in L2, large enough that the per-layer calls' fixed costs (dispatch, the weights' copy to
/// the stack) vanish against the products (measured on the 6-wide demo network's layers: 24
/// GFLOP/s at 64 points a chunk, 63 at 256).
pub const CHUNK: usize = 256;

/// A chunk's rows are padded to a multiple of this many points (the panel kernel's narrowest
/// vector tile), so a short chunk still runs in full vectors; the padding's results are dropped.
pub const PAD: usize = 16;

/// A fully connected layer `y = W x + b`, `W` stored row-major as `outputs × inputs`.
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    /// Input features.
    pub inputs: usize,
    /// Output features.
    pub outputs: usize,
    /// Row-major `outputs × inputs` weights.
    pub weight: Vec<f32>,
    /// `outputs` biases.
    pub bias: Vec<f32>,
}

impl Dense {
    /// A layer with all weights and biases zero.
    pub fn zeros(inputs: usize, outputs: usize) -> Self {
        Self {
            inputs,
            outputs,
            weight: vec![0.0; inputs * outputs],
            bias: vec![0.0; outputs],
        }
    }

    /// A layer with weights drawn from U(−limit, limit) and zero biases (Keras' default bias).
    pub fn uniform(inputs: usize, outputs: usize, limit: f32, rng: &mut Pcg64Mcg) -> Self {
        let mut layer = Self::zeros(inputs, outputs);
        for w in &mut layer.weight {
            *w = rng.random_range(-limit..=limit);
        }
        layer
    }

    /// Weights plus biases.
    pub fn parameters(&self) -> usize {
        self.weight.len() + self.bias.len()
    }

    /// `y[o·n + j] = b[o] + Σ_i W[o][i] · x[i·n + j]` for the `n` points of a feature-major chunk,
    /// summed from the bias over `i` in ascending order with fused multiply-adds.
    ///
    /// # Panics
    /// If `x` holds fewer than `inputs × n` values or `y` fewer than `outputs × n`.
    pub fn forward(&self, x: &[f32], y: &mut [f32], n: usize) {
        self.forward_then(x, y, n, End::Linear);
    }

    /// [`Self::forward`] with the layer's activation applied to each sum in the kernel, before
    /// it is stored ([`End`]): `y ← sin z` or `y ← ½ (y + sin z)` (`y` holding the residual
    /// block's input on entry), with the bits of the product followed by the matching
    /// element-wise kernel of `nif_kernels::simd`.
    ///
    /// # Panics
    /// As [`Self::forward`].
    pub fn forward_then(&self, x: &[f32], y: &mut [f32], n: usize, end: End) {
        dense_then(
            Mat::rm(&self.weight, self.outputs, self.inputs),
            &self.bias,
            Mat::rm(&x[..self.inputs * n], self.inputs, n),
            MatMut::rm(&mut y[..self.outputs * n], self.outputs, n),
            end,
        );
    }
}

/// What a layer applies to its pre-activation `z = W x + b`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Activation {
    /// `sin(z)`: the value network's first layer and the inner layer `a` of each residual block.
    Sine,
    /// `½ (h + sin(z))`, `h` the input of the residual block (the input of the layer before): the
    /// outer layer `b` of each block.
    ResidualSine,
    /// `max(z, 0)`: the domain network's hidden layers.
    Relu,
    /// `z`: the output layer of either network.
    Linear,
}

/// Which layer of its network a [`LayerLayout`] describes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LayerName {
    /// The value network's first sine layer, over the encoded inputs.
    First,
    /// The inner layer `a` of residual block `k`.
    BlockA(usize),
    /// The outer layer `b` of residual block `k`.
    BlockB(usize),
    /// Hidden ReLU layer `i` of the domain network.
    Hidden(usize),
    /// The linear output layer.
    Out,
}

impl LayerName {
    /// The layer's path inside its network, as the weight file names its tensors
    /// (`value.<path>.weight`): `first`, `blocks.k.a`, `blocks.k.b`, `hidden.i`, `out`.
    pub fn path(self) -> String {
        match self {
            Self::First => "first".into(),
            Self::BlockA(k) => format!("blocks.{k}.a"),
            Self::BlockB(k) => format!("blocks.{k}.b"),
            Self::Hidden(i) => format!("hidden.{i}"),
            Self::Out => "out".into(),
        }
    }
}

impl std::fmt::Display for LayerName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::First => write!(f, "first"),
            Self::BlockA(k) => write!(f, "block {k} a"),
            Self::BlockB(k) => write!(f, "block {k} b"),
            Self::Hidden(i) => write!(f, "hidden {i}"),
            Self::Out => write!(f, "out"),
        }
    }
}

/// One dense layer of a network: its shape, its activation and where its parameters lie in the
/// network's flat parameter vector (weights row-major `outputs × inputs`, then biases, as
/// [`Dense`] holds them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LayerLayout {
    /// Which layer.
    pub name: LayerName,
    /// Input features.
    pub inputs: usize,
    /// Output features.
    pub outputs: usize,
    /// What follows the affine map.
    pub activation: Activation,
    /// Offset of `W[0][0]`; `W[o][i]` is at `weight_offset + o·inputs + i`.
    pub weight_offset: usize,
    /// Offset of `b[0]`, right after the weights.
    pub bias_offset: usize,
}

impl LayerLayout {
    /// The weights' place in the flat parameter vector.
    pub fn weight_range(&self) -> std::ops::Range<usize> {
        self.weight_offset..self.bias_offset
    }

    /// The biases' place in the flat parameter vector.
    pub fn bias_range(&self) -> std::ops::Range<usize> {
        self.bias_offset..self.end()
    }

    /// This layer's weights and biases, mutably, out of a flat parameter vector (or a gradient
    /// laid out like one).
    pub fn split_mut<'a>(&self, flat: &'a mut [f32]) -> (&'a mut [f32], &'a mut [f32]) {
        flat[self.weight_offset..self.end()].split_at_mut(self.macs())
    }

    /// The offset just past the layer's parameters (where the next layer starts).
    pub fn end(&self) -> usize {
        self.bias_offset + self.outputs
    }

    /// Weights plus biases.
    pub fn parameters(&self) -> usize {
        self.inputs * self.outputs + self.outputs
    }

    /// Multiply-adds of one evaluation.
    pub fn macs(&self) -> usize {
        self.inputs * self.outputs
    }

    /// The same layer with its offsets moved by `base`: its place in a buffer where the network's
    /// parameters start at `base` (the renderer's parameter buffer).
    pub fn at(self, base: usize) -> Self {
        Self {
            weight_offset: base + self.weight_offset,
            bias_offset: base + self.bias_offset,
            ..self
        }
    }
}

/// Lays layers out one after another in a flat parameter vector: the one place offsets are
/// computed.
struct Stack {
    next: usize,
}

impl Stack {
    fn push(
        &mut self,
        name: LayerName,
        inputs: usize,
        outputs: usize,
        activation: Activation,
    ) -> LayerLayout {
        let weight_offset = self.next;
        let bias_offset = weight_offset + inputs * outputs;
        self.next = bias_offset + outputs;
        LayerLayout {
            name,
            inputs,
            outputs,
            activation,
            weight_offset,
            bias_offset,
        }
    }
}

/// The layers of one residual block, as [`ResidualBlock`] holds them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BlockLayout {
    /// The inner layer (sine).
    pub a: LayerLayout,
    /// The outer layer (residual sine).
    pub b: LayerLayout,
}

/// The layers of a value network by role, as [`ValueNet`] holds them.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ValueLayout {
    /// The first sine layer.
    pub first: LayerLayout,
    /// The residual blocks.
    pub blocks: Vec<BlockLayout>,
    /// The linear output layer.
    pub out: LayerLayout,
}

impl ValueLayout {
    /// Every layer in evaluation order, which is also the order of the flat parameter vector.
    pub fn layers(&self) -> Vec<LayerLayout> {
        let mut v = Vec::with_capacity(2 + 2 * self.blocks.len());
        v.push(self.first);
        for block in &self.blocks {
            v.extend([block.a, block.b]);
        }
        v.push(self.out);
        v
    }
}

/// The layers of a domain network by role, as [`DomainNet`] holds them.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct DomainLayout {
    /// The hidden ReLU layers.
    pub hidden: Vec<LayerLayout>,
    /// The linear output layer.
    pub out: LayerLayout,
}

impl DomainLayout {
    /// Every layer in evaluation order, which is also the order of the flat parameter vector.
    pub fn layers(&self) -> Vec<LayerLayout> {
        let mut v = self.hidden.clone();
        v.push(self.out);
        v
    }
}

/// Parameters of layers laid out one after another from offset 0.
fn total_parameters(layers: &[LayerLayout]) -> usize {
    layers.last().map_or(0, LayerLayout::end)
}

/// Floating-point operations of one query through `layers`: two per multiply-add, one per bias,
/// and one per output of a sine or ReLU layer.
fn layer_flops(layers: &[LayerLayout]) -> usize {
    let nonlinear: usize = layers
        .iter()
        .filter(|l| l.activation != Activation::Linear)
        .map(|l| l.outputs)
        .sum();
    2 * total_parameters(layers) + nonlinear
}

/// The widest network `of_width(w)` (`w ≥ 1`) whose `parameters` fit in `budget`; `what` names
/// it in the error when even width 1 does not fit.
fn widest_fitting<S>(
    what: &'static str,
    budget: usize,
    of_width: impl Fn(usize) -> S,
    parameters: impl Fn(&S) -> usize,
) -> Result<S> {
    let needed = parameters(&of_width(1));
    if needed > budget {
        return Err(Error::BudgetTooSmall {
            what,
            budget,
            needed,
        });
    }
    let mut w = 1;
    while parameters(&of_width(w + 1)) <= budget {
        w += 1;
    }
    Ok(of_width(w))
}

/// The shape of a value network.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueNetSpec {
    /// Fourier frequencies L per coordinate (0 = raw coordinates; 10 in the paper).
    pub fourier: u32,
    /// Width m of the first layer and of every residual block.
    pub width: usize,
    /// Number l of residual blocks.
    pub blocks: usize,
    /// ω0, the scale of the first sine layer's input (30 in SIREN).
    pub omega0: f32,
}

/// Residual blocks the paper fixes for every value network (the `paper` preset).
pub const PAPER_BLOCKS: usize = 8;
/// The SIREN ω0 the paper uses.
pub const DEFAULT_OMEGA0: f32 = 30.0;
/// Fourier frequencies the paper uses.
pub const DEFAULT_FOURIER: u32 = 10;

impl ValueNetSpec {
    /// Features of the Fourier encoding: sin and cos of L frequencies for each of 3 coordinates
    /// (0 without the encoding).
    pub fn encoded_features(&self) -> usize {
        6 * self.fourier as usize
    }

    /// Where the encoding puts `ω0·sin(2^k π x_c)` and `ω0·cos(2^k π x_c)` among the first
    /// layer's inputs: `(c·2L + k, c·2L + L + k)`, coordinate `c` by coordinate, the layout of
    /// [`ValueNet::encode_chunk`] (and of [`encode_coordinate`] within one coordinate).
    pub fn fourier_inputs(&self, c: usize, k: usize) -> (usize, usize) {
        let l = self.fourier as usize;
        (c * 2 * l + k, c * 2 * l + l + k)
    }

    /// Inputs to the first layer: 6L with the Fourier encoding, 3 without.
    pub fn inputs(&self) -> usize {
        if self.fourier > 0 {
            self.encoded_features()
        } else {
            3
        }
    }

    /// The layers by role, with their offsets in [`ValueNet::flat_params`]: the first sine layer
    /// (`n_in → m`), then `a` (sine) and `b` (residual sine) of each block (`m → m`), then the
    /// linear output (`m → 1`).
    pub fn layout(&self) -> ValueLayout {
        let (n_in, m) = (self.inputs(), self.width);
        let mut stack = Stack { next: 0 };
        let first = stack.push(LayerName::First, n_in, m, Activation::Sine);
        let blocks = (0..self.blocks)
            .map(|k| BlockLayout {
                a: stack.push(LayerName::BlockA(k), m, m, Activation::Sine),
                b: stack.push(LayerName::BlockB(k), m, m, Activation::ResidualSine),
            })
            .collect();
        let out = stack.push(LayerName::Out, m, 1, Activation::Linear);
        ValueLayout { first, blocks, out }
    }

    /// Every layer in evaluation order, the order of [`ValueNet::flat_params`] (see
    /// [`Self::layout`]).
    pub fn layers(&self) -> Vec<LayerLayout> {
        self.layout().layers()
    }

    /// Trainable parameters: `m·n_in + m + l·2·(m² + m) + m + 1`.
    pub fn parameters(&self) -> usize {
        total_parameters(&self.layers())
    }

    /// Multiply-adds of one query: `n_in·m + l·2·m² + m`.
    pub fn macs(&self) -> usize {
        self.layers().iter().map(LayerLayout::macs).sum()
    }

    /// Floating-point operations of one query: two per multiply-add, one per bias, and one per
    /// sine (the sines of the encoding included). Used for the FLOP floor of a frame.
    pub fn flops_per_query(&self) -> u64 {
        (layer_flops(&self.layers()) + self.encoded_features()) as u64
    }

    /// The widest network of `blocks` residual blocks whose parameters fit in `budget`.
    pub fn widest(budget: usize, blocks: usize, fourier: u32, omega0: f32) -> Result<Self> {
        let of_width = |width| Self {
            fourier,
            width,
            blocks,
            omega0,
        };
        widest_fitting("value network", budget, of_width, Self::parameters)
    }

    /// The paper's sizing: l = 8 blocks and the widest m that fits.
    pub fn paper(budget: usize, fourier: u32) -> Result<Self> {
        Self::widest(budget, PAPER_BLOCKS, fourier, DEFAULT_OMEGA0)
    }

    /// nif's default sizing: depth and width chosen together for the budget. Two residual blocks
    /// from 1000 parameters up, three below (where the Fourier layer would eat most of a wider,
    /// shallower net), fewer if even width 1 does not fit. Measured with the trainer's default
    /// preset on hydrogen.vti and a 64³ sum of Gaussians at ratios 20–500, blocks 1–6 (BENCHMARKS.md):
    /// two blocks were best or within 0.7 dB of the best at 1.2k–13k parameters; at ~450, three
    /// blocks were within 1.5 dB of the best on both fields where one block lost 1.5–2.5 dB; four
    /// and more lose up to 3 dB at ≥ 1.2k and cost more sines per sample.
    pub fn for_budget(budget: usize, fourier: u32) -> Result<Self> {
        let preferred = if budget < 1000 { 3 } else { 2 };
        let mut last = None;
        for blocks in (0..=preferred).rev() {
            match Self::widest(budget, blocks, fourier, DEFAULT_OMEGA0) {
                Ok(spec) => return Ok(spec),
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or(Error::InvalidNetwork("no value network fits".into())))
    }

    /// Checks the shape is one the code can build and render.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.width > 1024 {
            return Err(Error::InvalidNetwork(format!(
                "value network width {} is outside 1..=1024",
                self.width
            )));
        }
        if self.blocks > 64 || self.fourier > 24 {
            return Err(Error::InvalidNetwork(format!(
                "value network with {} blocks and {} Fourier frequencies is outside what nif builds",
                self.blocks, self.fourier
            )));
        }
        if !self.omega0.is_finite() || self.omega0 <= 0.0 {
            return Err(Error::InvalidNetwork(format!(
                "ω0 = {} must be positive",
                self.omega0
            )));
        }
        Ok(())
    }
}

/// One residual block: `h ← ½ (h + sin(b(sin(a(h)))))`.
#[derive(Clone, Debug, PartialEq)]
pub struct ResidualBlock {
    /// The inner layer.
    pub a: Dense,
    /// The outer layer.
    pub b: Dense,
}

/// The value network fΘ: normalised point → normalised value.
#[derive(Clone, Debug, PartialEq)]
pub struct ValueNet {
    /// Its shape.
    pub spec: ValueNetSpec,
    /// `h0 = sin(first(ω0 · input))`.
    pub first: Dense,
    /// The residual blocks.
    pub blocks: Vec<ResidualBlock>,
    /// The linear output layer.
    pub out: Dense,
}

/// Working memory for batch inference: allocate once, reuse for every query.
#[derive(Clone, Debug, Default)]
pub struct NetScratch {
    input: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

/// The row stride of a chunk of `n` points: `n` padded to a multiple of [`PAD`].
fn padded(n: usize) -> usize {
    n.next_multiple_of(PAD)
}

/// The chunk's coordinates feature-major into `coords` (`3 × ld`), the padding columns zero.
fn coordinate_rows(points: &[[f32; 3]], coords: &mut [f32], ld: usize) {
    for (c, row) in coords[..3 * ld].chunks_exact_mut(ld).enumerate() {
        for (v, p) in row.iter_mut().zip(points) {
            *v = p[c];
        }
        row[points.len()..].fill(0.0);
    }
}

impl NetScratch {
    /// Scratch for networks of up to `features` inputs or width.
    pub fn new(features: usize) -> Self {
        let len = features.max(8) * CHUNK;
        Self {
            input: vec![0.0; len],
            a: vec![0.0; len],
            b: vec![0.0; len],
        }
    }

    fn ensure(&mut self, features: usize) {
        let len = features.max(3) * CHUNK;
        for v in [&mut self.input, &mut self.a, &mut self.b] {
            if v.len() < len {
                v.resize(len, 0.0);
            }
        }
    }
}

/// Frequency `k` of the Fourier encoding, `2^k π`, as every evaluator (CPU, trainer, shaders)
/// multiplies it with a coordinate.
#[inline]
pub fn fourier_frequency(k: usize) -> f32 {
    (1u32 << k) as f32 * std::f32::consts::PI
}

/// The Fourier encoding of one coordinate into `out[..2L]`, pre-scaled by ω0: `sin(2^k π x)` for
/// k = 0..L then `cos(2^k π x)` for k = 0..L (the layout of the peer trainers in `shared/bench`),
/// as the batch path computes it: the sine and cosine of `π x`, then the double-angle recurrence
/// (`nif_kernels::simd::fourier_features`; within the `f32` noise of the direct form, whose
/// argument `2^k π x` is itself rounded: see the test `fourier_recurrence_error_against_f64`).
pub fn encode_coordinate(x: f32, fourier: u32, omega0: f32, out: &mut [f32]) {
    let l = fourier as usize;
    simd::fourier_features(&[x], fourier_frequency(0), l, omega0, &mut out[..2 * l], 1);
}

impl ValueNet {
    /// A network of this shape with every parameter zero.
    pub fn zeros(spec: ValueNetSpec) -> Self {
        let l = spec.layout();
        let zeros = |l: LayerLayout| Dense::zeros(l.inputs, l.outputs);
        Self {
            spec,
            first: zeros(l.first),
            blocks: l
                .blocks
                .iter()
                .map(|b| ResidualBlock {
                    a: zeros(b.a),
                    b: zeros(b.b),
                })
                .collect(),
            out: zeros(l.out),
        }
    }

    /// The initialisation of `docs/DESIGN.md`: first layer U(−1/n_in, 1/n_in), hidden U(−√(6/m), √(6/m))
    /// (Eq. 1), output Glorot uniform, biases zero. Seeded: same seed, same network (layers are
    /// drawn in the order of [`ValueNetSpec::layers`]).
    pub fn init(spec: ValueNetSpec, seed: u64) -> Result<Self> {
        spec.validate()?;
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let l = spec.layout();
        let mut draw = |l: LayerLayout| {
            let limit = match l.name {
                LayerName::First => 1.0 / l.inputs as f32,
                LayerName::Out => (6.0 / (l.inputs + l.outputs) as f32).sqrt(),
                LayerName::BlockA(_) | LayerName::BlockB(_) | LayerName::Hidden(_) => {
                    (6.0 / l.inputs as f32).sqrt()
                }
            };
            Dense::uniform(l.inputs, l.outputs, limit, &mut rng)
        };
        let first = draw(l.first);
        let blocks = l
            .blocks
            .iter()
            .map(|b| ResidualBlock {
                a: draw(b.a),
                b: draw(b.b),
            })
            .collect();
        let out = draw(l.out);
        Ok(Self {
            spec,
            first,
            blocks,
            out,
        })
    }

    /// The network of `spec` from its layers in the order of [`ValueNetSpec::layers`] (as a
    /// weight file lists them). Fails if their number or shapes disagree with the spec.
    pub fn from_layers(spec: ValueNetSpec, layers: Vec<Dense>) -> Result<Self> {
        check_layers(&spec.layers(), &layers, "value")?;
        let mut layers = layers.into_iter();
        let mut next = || {
            layers
                .next()
                .ok_or_else(|| Error::InvalidNetwork("too few value layers".into()))
        };
        let first = next()?;
        let blocks = (0..spec.blocks)
            .map(|_| {
                Ok(ResidualBlock {
                    a: next()?,
                    b: next()?,
                })
            })
            .collect::<Result<_>>()?;
        let out = next()?;
        Ok(Self {
            spec,
            first,
            blocks,
            out,
        })
    }

    /// Trainable parameters.
    pub fn parameters(&self) -> usize {
        self.layers().map(Dense::parameters).sum()
    }

    /// Every layer in evaluation order: first, then `a`, `b` of each block, then the output, as
    /// [`ValueNetSpec::layers`] describes them. This is also the order of [`Self::flat_params`]
    /// and of the GPU weight buffer.
    pub fn layers(&self) -> impl Iterator<Item = &Dense> {
        std::iter::once(&self.first)
            .chain(self.blocks.iter().flat_map(|b| [&b.a, &b.b]))
            .chain(std::iter::once(&self.out))
    }

    /// Every layer, mutably, in the order of [`Self::layers`].
    pub fn layers_mut(&mut self) -> impl Iterator<Item = &mut Dense> {
        std::iter::once(&mut self.first)
            .chain(self.blocks.iter_mut().flat_map(|b| [&mut b.a, &mut b.b]))
            .chain(std::iter::once(&mut self.out))
    }

    /// All parameters in one vector: for each layer of [`Self::layers`], its weights then biases.
    pub fn flat_params(&self) -> Vec<f32> {
        flatten(self.layers())
    }

    /// Overwrites every parameter from a vector laid out as [`Self::flat_params`].
    pub fn set_flat_params(&mut self, params: &[f32]) -> Result<()> {
        unflatten(self.layers_mut(), params, "value")
    }

    /// Evaluates one normalised point. Allocates; the renderer uses [`Self::eval_batch`].
    pub fn eval(&self, p: [f32; 3]) -> f32 {
        let mut out = [0.0];
        self.eval_batch(&[p], &mut out, &mut NetScratch::new(self.max_features()));
        out[0]
    }

    /// Widest activation vector of the network (input or hidden).
    pub fn max_features(&self) -> usize {
        self.spec.inputs().max(self.spec.width)
    }

    /// Writes the encoded, ω0-scaled inputs of `points` feature-major into `input` (`inputs × n`,
    /// `n = points.len()`).
    pub fn encode_chunk(&self, points: &[[f32; 3]], input: &mut [f32]) {
        let n = points.len();
        let mut coords = vec![0.0; 3 * n];
        coordinate_rows(points, &mut coords, n);
        self.encode_rows(&coords, input, n);
    }

    /// The encoded, ω0-scaled inputs of the points whose coordinates are the rows of `coords`
    /// (`3 × ld`), into `input` (`inputs × ld`).
    fn encode_rows(&self, coords: &[f32], input: &mut [f32], ld: usize) {
        let spec = &self.spec;
        let l = spec.fourier as usize;
        for (c, x) in coords[..3 * ld].chunks_exact(ld).enumerate() {
            if l == 0 {
                for (v, &xc) in input[c * ld..(c + 1) * ld].iter_mut().zip(x) {
                    *v = spec.omega0 * xc;
                }
            } else {
                let rows = &mut input[c * 2 * l * ld..(c + 1) * 2 * l * ld];
                simd::fourier_features(x, fourier_frequency(0), l, spec.omega0, rows, ld);
            }
        }
    }

    /// Evaluates `points` into `out`, in chunks of [`CHUNK`], allocating nothing once `scratch` has
    /// grown to the network's size.
    pub fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32], scratch: &mut NetScratch) {
        assert_eq!(points.len(), out.len(), "one output per point");
        scratch.ensure(self.max_features());
        for (pts, o) in points.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
            let ld = padded(pts.len());
            let NetScratch { input, a, b } = scratch;
            // `a` holds the coordinates until the first layer overwrites it. Each sine is
            // applied in the layer's kernel (`End`), the residual merge into `a` in place.
            coordinate_rows(pts, a, ld);
            self.encode_rows(a, input, ld);
            self.first.forward_then(input, a, ld, End::Sine);
            for block in &self.blocks {
                block.a.forward_then(a, b, ld, End::Sine);
                block.b.forward_then(b, a, ld, End::HalfSumSine);
            }
            self.out.forward(a, b, ld);
            o.copy_from_slice(&b[..pts.len()]);
        }
    }
}

/// `sin` of every element, in place: `nif-kernels`' vectorised sine, as the sine layers use it.
#[inline]
pub fn sin_in_place(v: &mut [f32]) {
    simd::sin_in_place(v);
}

/// The shape of a domain network: `hidden_layers` ReLU layers of `width`, then a linear output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DomainNetSpec {
    /// Hidden ReLU layers p (2 by default).
    pub hidden_layers: usize,
    /// Width q of every hidden layer.
    pub width: usize,
}

/// Hidden layers of the default domain network (the paper's, found optimal there).
pub const DEFAULT_DOMAIN_LAYERS: usize = 2;

impl DomainNetSpec {
    /// Inputs of the first layer: the point's 3 coordinates, unencoded.
    pub fn inputs(&self) -> usize {
        3
    }

    /// The layers by role, with their offsets in [`DomainNet::flat_params`]: `p` ReLU layers of
    /// width `q` (the first over the 3 coordinates), then the linear output (`q → 1`).
    pub fn layout(&self) -> DomainLayout {
        let mut stack = Stack { next: 0 };
        let mut n_in = self.inputs();
        let hidden = (0..self.hidden_layers)
            .map(|i| {
                let l = stack.push(LayerName::Hidden(i), n_in, self.width, Activation::Relu);
                n_in = self.width;
                l
            })
            .collect();
        let out = stack.push(LayerName::Out, n_in, 1, Activation::Linear);
        DomainLayout { hidden, out }
    }

    /// Every layer in evaluation order, the order of [`DomainNet::flat_params`].
    pub fn layers(&self) -> Vec<LayerLayout> {
        self.layout().layers()
    }

    /// Trainable parameters: `3q + q + (p−1)(q² + q) + q + 1`.
    pub fn parameters(&self) -> usize {
        total_parameters(&self.layers())
    }

    /// Multiply-adds of one query: `3q + (p−1)·q² + q`.
    pub fn macs(&self) -> usize {
        self.layers().iter().map(LayerLayout::macs).sum()
    }

    /// Floating-point operations of one query (two per multiply-add, one per bias and ReLU).
    pub fn flops_per_query(&self) -> u64 {
        layer_flops(&self.layers()) as u64
    }

    /// The widest network of `hidden_layers` layers that fits in `budget` parameters.
    pub fn for_budget(budget: usize, hidden_layers: usize) -> Result<Self> {
        if hidden_layers == 0 {
            return Err(Error::InvalidNetwork(
                "a domain network needs a hidden layer".into(),
            ));
        }
        let of_width = |width| Self {
            hidden_layers,
            width,
        };
        widest_fitting("domain network", budget, of_width, Self::parameters)
    }

    /// Checks the shape is one the code can build and render.
    pub fn validate(&self) -> Result<()> {
        if self.hidden_layers == 0
            || self.hidden_layers > 16
            || self.width == 0
            || self.width > 1024
        {
            return Err(Error::InvalidNetwork(format!(
                "domain network of {} layers of width {} is outside 1..=16 layers, 1..=1024 wide",
                self.hidden_layers, self.width
            )));
        }
        Ok(())
    }
}

/// The domain network gΦ: normalised point → signed distance / r (negative inside).
#[derive(Clone, Debug, PartialEq)]
pub struct DomainNet {
    /// Its shape.
    pub spec: DomainNetSpec,
    /// The ReLU layers.
    pub hidden: Vec<Dense>,
    /// The linear output layer.
    pub out: Dense,
}

impl DomainNet {
    /// A network of this shape with every parameter zero.
    pub fn zeros(spec: DomainNetSpec) -> Self {
        let l = spec.layout();
        let zeros = |l: &LayerLayout| Dense::zeros(l.inputs, l.outputs);
        Self {
            spec,
            hidden: l.hidden.iter().map(zeros).collect(),
            out: zeros(&l.out),
        }
    }

    /// He-uniform hidden layers (suited to ReLU), Glorot-uniform output, zero biases; seeded
    /// (layers are drawn in the order of [`DomainNetSpec::layers`]).
    pub fn init(spec: DomainNetSpec, seed: u64) -> Result<Self> {
        spec.validate()?;
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let l = spec.layout();
        let hidden = l
            .hidden
            .iter()
            .map(|l| {
                Dense::uniform(
                    l.inputs,
                    l.outputs,
                    (6.0 / l.inputs as f32).sqrt(),
                    &mut rng,
                )
            })
            .collect();
        let (i, o) = (l.out.inputs, l.out.outputs);
        let out = Dense::uniform(i, o, (6.0 / (i + o) as f32).sqrt(), &mut rng);
        Ok(Self { spec, hidden, out })
    }

    /// The network of `spec` from its layers in the order of [`DomainNetSpec::layers`] (as a
    /// weight file lists them). Fails if their number or shapes disagree with the spec.
    pub fn from_layers(spec: DomainNetSpec, mut layers: Vec<Dense>) -> Result<Self> {
        check_layers(&spec.layers(), &layers, "domain")?;
        let out = layers
            .pop()
            .ok_or_else(|| Error::InvalidNetwork("a domain network needs a layer".into()))?;
        Ok(Self {
            spec,
            hidden: layers,
            out,
        })
    }

    /// Trainable parameters.
    pub fn parameters(&self) -> usize {
        self.layers().map(Dense::parameters).sum()
    }

    /// Every layer in evaluation order (hidden layers, then the output).
    pub fn layers(&self) -> impl Iterator<Item = &Dense> {
        self.hidden.iter().chain(std::iter::once(&self.out))
    }

    /// Every layer, mutably, in evaluation order.
    pub fn layers_mut(&mut self) -> impl Iterator<Item = &mut Dense> {
        self.hidden.iter_mut().chain(std::iter::once(&mut self.out))
    }

    /// All parameters: for each layer of [`Self::layers`], its weights then biases.
    pub fn flat_params(&self) -> Vec<f32> {
        flatten(self.layers())
    }

    /// Overwrites every parameter from a vector laid out as [`Self::flat_params`].
    pub fn set_flat_params(&mut self, params: &[f32]) -> Result<()> {
        unflatten(self.layers_mut(), params, "domain")
    }

    /// Widest activation vector.
    pub fn max_features(&self) -> usize {
        self.spec.width.max(self.spec.inputs())
    }

    /// Evaluates one normalised point. Allocates; the renderer uses [`Self::eval_batch`].
    pub fn eval(&self, p: [f32; 3]) -> f32 {
        let mut out = [0.0];
        self.eval_batch(&[p], &mut out, &mut NetScratch::new(self.max_features()));
        out[0]
    }

    /// Evaluates `points` into `out` in chunks of [`CHUNK`], allocating nothing once `scratch`
    /// has grown to the network's size.
    pub fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32], scratch: &mut NetScratch) {
        assert_eq!(points.len(), out.len(), "one output per point");
        scratch.ensure(self.max_features());
        let q = self.spec.width;
        for (pts, o) in points.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
            let ld = padded(pts.len());
            let NetScratch { input, a, b, .. } = scratch;
            coordinate_rows(pts, input, ld);
            let (mut src, mut dst): (&mut Vec<f32>, &mut Vec<f32>) = (a, b);
            for (i, layer) in self.hidden.iter().enumerate() {
                let x: &[f32] = if i == 0 { input } else { src };
                layer.forward(x, dst, ld);
                simd::relu_in_place(&mut dst[..q * ld]);
                std::mem::swap(&mut src, &mut dst);
            }
            self.out.forward(src, dst, ld);
            o.copy_from_slice(&dst[..pts.len()]);
        }
    }
}

/// Checks that `layers` have the number and shapes `want` describes.
fn check_layers(want: &[LayerLayout], layers: &[Dense], what: &str) -> Result<()> {
    if want.len() != layers.len() {
        return Err(Error::InvalidNetwork(format!(
            "the {what} network has {} layers but its spec describes {}",
            layers.len(),
            want.len()
        )));
    }
    for (w, l) in want.iter().zip(layers) {
        check_layer_shape(w, l, format_args!("{what} layer {}", w.name))?;
    }
    Ok(())
}

/// Checks that `layer` has the shape `want` describes; the error calls it `label`.
pub(crate) fn check_layer_shape(
    want: &LayerLayout,
    layer: &Dense,
    label: impl std::fmt::Display,
) -> Result<()> {
    if layer.inputs != want.inputs
        || layer.outputs != want.outputs
        || layer.weight.len() != want.macs()
        || layer.bias.len() != want.outputs
    {
        return Err(Error::InvalidNetwork(format!(
            "{label} is {}→{} with {} weights and {} biases, but its network's spec says {}→{}",
            layer.inputs,
            layer.outputs,
            layer.weight.len(),
            layer.bias.len(),
            want.inputs,
            want.outputs
        )));
    }
    Ok(())
}

fn flatten<'a>(layers: impl Iterator<Item = &'a Dense>) -> Vec<f32> {
    let mut v = Vec::new();
    for l in layers {
        v.extend_from_slice(&l.weight);
        v.extend_from_slice(&l.bias);
    }
    v
}

fn unflatten<'a>(
    layers: impl Iterator<Item = &'a mut Dense>,
    params: &[f32],
    what: &str,
) -> Result<()> {
    let mut rest = params;
    for l in layers {
        let (w, r) = split_checked(rest, l.weight.len(), what)?;
        l.weight.copy_from_slice(w);
        let (b, r) = split_checked(r, l.bias.len(), what)?;
        l.bias.copy_from_slice(b);
        rest = r;
    }
    if !rest.is_empty() {
        return Err(Error::InvalidNetwork(format!(
            "{} more {what} parameters than the network has",
            rest.len()
        )));
    }
    Ok(())
}

fn split_checked<'a>(v: &'a [f32], n: usize, what: &str) -> Result<(&'a [f32], &'a [f32])> {
    if v.len() < n {
        return Err(Error::InvalidNetwork(format!("too few {what} parameters")));
    }
    Ok(v.split_at(n))
}

/// Parameter budget for a compression ratio γ: `samples × outputs / γ`, rounded down.
pub fn budget_for_ratio(samples: usize, outputs: usize, ratio: f64) -> Result<usize> {
    if !ratio.is_finite() || ratio <= 0.0 {
        return Err(Error::InvalidNetwork(format!(
            "compression ratio {ratio} must be positive"
        )));
    }
    Ok(((samples * outputs) as f64 / ratio).floor() as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(fourier: u32, width: usize, blocks: usize) -> ValueNetSpec {
        ValueNetSpec {
            fourier,
            width,
            blocks,
            omega0: 1.0,
        }
    }

    #[test]
    fn parameter_counts_match_the_formula_and_the_layers() {
        // The paper's CUDA benchmark: no encoding, 8 blocks of width 6 → 703 parameters.
        let s = spec(0, 6, 8);
        assert_eq!(s.parameters(), 703);
        assert_eq!(ValueNet::zeros(s).parameters(), 703);
        let s = spec(10, 17, 2);
        assert_eq!(
            s.parameters(),
            60 * 17 + 17 + 2 * 2 * (17 * 17 + 17) + 17 + 1
        );
        assert_eq!(ValueNet::zeros(s).parameters(), s.parameters());
        let d = DomainNetSpec {
            hidden_layers: 2,
            width: 31,
        };
        assert_eq!(d.parameters(), 3 * 31 + 31 + 31 * 31 + 31 + 31 + 1);
        assert_eq!(DomainNet::zeros(d).parameters(), 1148);
    }

    /// `layers` (a spec's layout) describe the network's `dense` layers one for one, and place
    /// each one's weights and biases where `flat` (its `flat_params`) holds them.
    fn assert_layers_at_their_offsets<'a>(
        layers: &[LayerLayout],
        dense: impl Iterator<Item = &'a Dense>,
        flat: &[f32],
    ) {
        let dense: Vec<&Dense> = dense.collect();
        assert_eq!(layers.len(), dense.len());
        for (l, dense) in layers.iter().zip(dense) {
            assert_eq!(
                (l.inputs, l.outputs),
                (dense.inputs, dense.outputs),
                "{}",
                l.name
            );
            assert_eq!(
                &flat[l.weight_range()],
                dense.weight.as_slice(),
                "{}",
                l.name
            );
            assert_eq!(&flat[l.bias_range()], dense.bias.as_slice(), "{}", l.name);
        }
        assert_eq!(layers.last().unwrap().end(), flat.len());
    }

    #[test]
    fn layouts_place_every_layer_where_flat_params_puts_it() {
        let v = ValueNet::init(spec(2, 5, 3), 1).unwrap();
        let flat = v.flat_params();
        let layers = v.spec.layers();
        assert_layers_at_their_offsets(&layers, v.layers(), &flat);
        let names: Vec<String> = layers.iter().map(|l| l.name.path()).collect();
        assert_eq!(
            names,
            [
                "first",
                "blocks.0.a",
                "blocks.0.b",
                "blocks.1.a",
                "blocks.1.b",
                "blocks.2.a",
                "blocks.2.b",
                "out"
            ]
        );
        use Activation::{Linear, Relu, ResidualSine, Sine};
        let acts: Vec<Activation> = layers.iter().map(|l| l.activation).collect();
        assert_eq!(
            acts,
            [
                Sine,
                Sine,
                ResidualSine,
                Sine,
                ResidualSine,
                Sine,
                ResidualSine,
                Linear
            ]
        );
        assert_eq!(v.spec.macs(), 12 * 5 + 3 * 2 * 25 + 5);

        let d = DomainNet::init(
            DomainNetSpec {
                hidden_layers: 3,
                width: 4,
            },
            2,
        )
        .unwrap();
        let flat = d.flat_params();
        let layers = d.spec.layers();
        assert_layers_at_their_offsets(&layers, d.layers(), &flat);
        let names: Vec<String> = layers.iter().map(|l| l.name.to_string()).collect();
        assert_eq!(names, ["hidden 0", "hidden 1", "hidden 2", "out"]);
        let acts: Vec<Activation> = layers.iter().map(|l| l.activation).collect();
        assert_eq!(acts, [Relu, Relu, Relu, Linear]);
        assert_eq!(d.spec.macs(), 3 * 4 + 2 * 16 + 4);
        // Moved to a base, every offset moves and nothing else.
        let out = layers[3].at(100);
        assert_eq!(
            out.weight_range(),
            100 + layers[3].weight_offset..100 + layers[3].bias_offset
        );
        assert_eq!((out.name, out.inputs, out.outputs), (LayerName::Out, 4, 1));
        let mut flat = flat;
        let (w, b) = layers[1].split_mut(&mut flat);
        assert_eq!((w.len(), b.len()), (16, 4));
        assert_eq!(b, d.hidden[1].bias.as_slice());
    }

    #[test]
    fn from_layers_rebuilds_the_network_and_refuses_a_wrong_shape() {
        let v = ValueNet::init(spec(1, 4, 2), 5).unwrap();
        let layers: Vec<Dense> = v.layers().cloned().collect();
        assert_eq!(ValueNet::from_layers(v.spec, layers.clone()).unwrap(), v);
        assert!(ValueNet::from_layers(v.spec, layers[1..].to_vec()).is_err());
        let mut wrong = layers;
        wrong[2] = Dense::zeros(4, 3);
        let e = ValueNet::from_layers(v.spec, wrong)
            .unwrap_err()
            .to_string();
        assert!(e.contains("block 0 b"), "{e}");
        let d = DomainNet::init(
            DomainNetSpec {
                hidden_layers: 2,
                width: 3,
            },
            6,
        )
        .unwrap();
        let layers: Vec<Dense> = d.layers().cloned().collect();
        assert_eq!(DomainNet::from_layers(d.spec, layers).unwrap(), d);
        assert!(DomainNet::from_layers(d.spec, Vec::new()).is_err());
    }

    #[test]
    fn sizing_takes_the_widest_that_fits() {
        let s = ValueNetSpec::paper(703, 0).unwrap();
        assert_eq!((s.width, s.blocks), (6, 8));
        let s = ValueNetSpec::paper(702, 0).unwrap();
        assert_eq!(s.width, 5);
        let d = DomainNetSpec::for_budget(1150, 2).unwrap();
        assert_eq!(d.width, 31);
        assert!(matches!(
            ValueNetSpec::paper(10, 10),
            Err(Error::BudgetTooSmall { needed, .. }) if needed == 60 + 1 + 8 * 2 * (1 + 1) + 1 + 1
        ));
        let b = budget_for_ratio(64 * 64 * 64, 1, 50.0).unwrap();
        assert_eq!(b, 5242);
        let d = ValueNetSpec::for_budget(b, 10).unwrap();
        assert!(d.parameters() <= b && d.blocks >= 1);
    }

    #[test]
    fn tiny_value_net_matches_a_hand_computation() {
        // n_in = 3 (no encoding), ω0 = 2, width 2, one block.
        let mut net = ValueNet::zeros(ValueNetSpec {
            fourier: 0,
            width: 2,
            blocks: 1,
            omega0: 2.0,
        });
        net.first.weight = vec![1.0, 0.0, 0.0, 0.0, 1.0, -1.0];
        net.first.bias = vec![0.1, 0.0];
        net.blocks[0].a.weight = vec![1.0, 1.0, 0.0, 2.0];
        net.blocks[0].a.bias = vec![0.0, -0.5];
        net.blocks[0].b.weight = vec![0.5, 0.0, 0.0, -1.0];
        net.blocks[0].b.bias = vec![0.0, 0.0];
        net.out.weight = vec![2.0, 3.0];
        net.out.bias = vec![0.25];
        let p = [0.3f32, 0.2, -0.1];
        let x = [2.0 * p[0], 2.0 * p[1], 2.0 * p[2]];
        let h0 = [(x[0] + 0.1).sin(), (x[1] - x[2]).sin()];
        let t = [(h0[0] + h0[1]).sin(), (2.0 * h0[1] - 0.5).sin()];
        let u = [(0.5 * t[0]).sin(), (-t[1]).sin()];
        let h1 = [0.5 * (h0[0] + u[0]), 0.5 * (h0[1] + u[1])];
        let y = 2.0 * h1[0] + 3.0 * h1[1] + 0.25;
        assert!((net.eval(p) - y).abs() < 1e-6, "{} vs {y}", net.eval(p));
    }

    #[test]
    fn fourier_encoding_layout() {
        let net = ValueNet::zeros(ValueNetSpec {
            fourier: 2,
            width: 1,
            blocks: 0,
            omega0: 1.0,
        });
        let mut input = vec![0.0; 12];
        net.encode_chunk(&[[0.25, 0.5, 0.0]], &mut input);
        let pi = std::f32::consts::PI;
        let want = [
            (pi * 0.25).sin(),
            (2.0 * pi * 0.25).sin(),
            (pi * 0.25).cos(),
            (2.0 * pi * 0.25).cos(),
            (pi * 0.5).sin(),
            (2.0 * pi * 0.5).sin(),
            (pi * 0.5).cos(),
            (2.0 * pi * 0.5).cos(),
            0.0,
            0.0,
            1.0,
            1.0,
        ];
        for (a, b) in input.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{input:?}");
        }
        // `fourier_inputs` names the same places.
        let spec = net.spec;
        let (s, c) = spec.fourier_inputs(1, 1);
        assert!((input[s] - want[5]).abs() < 1e-6 && (input[c] - want[7]).abs() < 1e-6);
        let (s, c) = spec.fourier_inputs(2, 0);
        assert_eq!((s, c), (8, 10));
    }

    /// The measurement behind the recurrence (`encode_coordinate`): its error against the exact
    /// `sin(2^k π x)`, `cos(2^k π x)` (f64) over the encoding's range [−1, 1] for L = 10, beside
    /// the direct form's (`sincos(2^k π x)` in f32, the trainer's and the shaders'), whose rounded
    /// argument sets the f32 noise floor. Printed with `--nocapture`; held to at most 1.5× the
    /// direct form's worst error and 1.25× its RMS at every level.
    #[test]
    fn fourier_recurrence_error_against_f64() {
        const L: usize = 10;
        let n = 200_001;
        let (mut rec, mut direct) = ([[0.0f64; 2]; L], [[0.0f64; 2]; L]);
        let mut out = [0.0f32; 2 * L];
        for t in 0..n {
            let x = -1.0 + 2.0 * t as f32 / (n - 1) as f32;
            encode_coordinate(x, L as u32, 1.0, &mut out);
            for k in 0..L {
                let exact = (f64::from(1u32 << k) * std::f64::consts::PI * f64::from(x)).sin_cos();
                let (ds, dc) = nif_kernels::simd::sincos(fourier_frequency(k) * x);
                for (acc, (s, c)) in [
                    (&mut rec[k], (out[k], out[L + k])),
                    (&mut direct[k], (ds, dc)),
                ] {
                    for (got, want) in [(s, exact.0), (c, exact.1)] {
                        let e = (f64::from(got) - want).abs();
                        acc[0] = acc[0].max(e);
                        acc[1] += e * e / (2 * n) as f64;
                    }
                }
            }
        }
        println!("k  recurrence max / RMS    direct max / RMS");
        for k in 0..L {
            let (r, d) = (rec[k], direct[k]);
            println!(
                "{k}  {:.2e} / {:.2e}    {:.2e} / {:.2e}",
                r[0],
                r[1].sqrt(),
                d[0],
                d[1].sqrt()
            );
            assert!(r[0] <= 1.5 * d[0], "level {k}: max {} vs {}", r[0], d[0]);
            assert!(
                r[1].sqrt() <= 1.25 * d[1].sqrt(),
                "level {k}: RMS {} vs {}",
                r[1],
                d[1]
            );
        }
    }

    #[test]
    fn tiny_domain_net_matches_a_hand_computation() {
        let mut net = DomainNet::zeros(DomainNetSpec {
            hidden_layers: 2,
            width: 2,
        });
        net.hidden[0].weight = vec![1.0, 0.0, 0.0, 0.0, -1.0, 0.0];
        net.hidden[0].bias = vec![0.0, 0.5];
        net.hidden[1].weight = vec![1.0, 1.0, -1.0, 2.0];
        net.hidden[1].bias = vec![-0.2, 0.0];
        net.out.weight = vec![1.0, -2.0];
        net.out.bias = vec![0.1];
        let p = [0.4f32, 0.7, 9.0];
        let h0 = [0.4f32.max(0.0), (-0.7f32 + 0.5).max(0.0)];
        let h1 = [
            (h0[0] + h0[1] - 0.2).max(0.0),
            (-h0[0] + 2.0 * h0[1]).max(0.0),
        ];
        let y = h1[0] - 2.0 * h1[1] + 0.1;
        assert!((net.eval(p) - y).abs() < 1e-6);
    }

    #[test]
    fn batch_and_single_paths_agree_bit_for_bit() {
        let v = ValueNet::init(
            ValueNetSpec {
                fourier: 4,
                width: 9,
                blocks: 2,
                omega0: 30.0,
            },
            7,
        )
        .unwrap();
        let d = DomainNet::init(
            DomainNetSpec {
                hidden_layers: 3,
                width: 11,
            },
            8,
        )
        .unwrap();
        // Two full chunks and a short one, so chunking and padding are crossed.
        let pts: Vec<[f32; 3]> = (0..2 * CHUNK + 37)
            .map(|i| {
                let t = i as f32 * 0.013;
                [t.sin(), (2.0 * t).cos(), t - 1.0]
            })
            .collect();
        let mut scratch = NetScratch::new(4);
        let mut out = vec![0.0; pts.len()];
        v.eval_batch(&pts, &mut out, &mut scratch);
        for (p, o) in pts.iter().zip(&out) {
            assert_eq!(v.eval(*p).to_bits(), o.to_bits());
        }
        d.eval_batch(&pts, &mut out, &mut scratch);
        for (p, o) in pts.iter().zip(&out) {
            assert_eq!(d.eval(*p).to_bits(), o.to_bits());
        }
    }

    #[test]
    fn flat_params_round_trip_and_init_is_seeded() {
        let s = ValueNetSpec {
            fourier: 3,
            width: 5,
            blocks: 2,
            omega0: 30.0,
        };
        let a = ValueNet::init(s, 1).unwrap();
        assert_eq!(a, ValueNet::init(s, 1).unwrap());
        assert_ne!(a, ValueNet::init(s, 2).unwrap());
        let mut z = ValueNet::zeros(s);
        z.set_flat_params(&a.flat_params()).unwrap();
        assert_eq!(z, a);
        assert!(z.set_flat_params(&[0.0; 3]).is_err());
        let lim = 1.0 / 18.0;
        assert!(a.first.weight.iter().all(|w| w.abs() <= lim));
    }
}
