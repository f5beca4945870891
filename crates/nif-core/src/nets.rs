//! The two networks of DESIGN.md — the value network fΘ (Fourier features, ω0, residual sine blocks)
//! and the domain network gΦ (a ReLU MLP) — with their shapes, parameter counts, sizing from a
//! budget, initialisation and CPU inference.
//!
//! Inference works on *feature-major* activations: a chunk of `n` points is stored as `features × n`
//! so that the inner loop of every layer is an `axpy` over points, which the compiler vectorises.
//! Summation order is fixed (bias first, then inputs in ascending order) and does not depend on the
//! batch size, so the single-point and batch paths return the same bits; the WGSL kernels sum in the
//! same order.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Points evaluated per inner chunk of the batch path: small enough that a chunk's activations
/// stay in L1/L2, large enough that the per-layer loops vectorise.
pub const CHUNK: usize = 64;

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

    /// `y[o·n + j] = b[o] + Σ_i W[o][i] · x[i·n + j]` for the `n` points of a feature-major chunk.
    pub fn forward(&self, x: &[f32], y: &mut [f32], n: usize) {
        debug_assert!(x.len() >= self.inputs * n && y.len() >= self.outputs * n);
        for o in 0..self.outputs {
            let row = &self.weight[o * self.inputs..(o + 1) * self.inputs];
            let yo = &mut y[o * n..(o + 1) * n];
            yo.fill(self.bias[o]);
            for (i, &w) in row.iter().enumerate() {
                let xi = &x[i * n..(i + 1) * n];
                for (yj, &xj) in yo.iter_mut().zip(xi) {
                    *yj += w * xj;
                }
            }
        }
    }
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
    /// Inputs to the first layer: 6L with the Fourier encoding, 3 without.
    pub fn inputs(&self) -> usize {
        if self.fourier > 0 {
            6 * self.fourier as usize
        } else {
            3
        }
    }

    /// Trainable parameters: `m·n_in + m + l·2·(m² + m) + m + 1`.
    pub fn parameters(&self) -> usize {
        Self::count(self.inputs(), self.width, self.blocks)
    }

    fn count(inputs: usize, m: usize, blocks: usize) -> usize {
        inputs * m + m + blocks * 2 * (m * m + m) + m + 1
    }

    /// Floating-point operations of one query: two per multiply-add, one per bias, and one per
    /// sine (the sines of the encoding included). Used for the FLOP floor of a frame.
    pub fn flops_per_query(&self) -> u64 {
        let sines = self.width * (1 + 2 * self.blocks) + 6 * self.fourier as usize;
        (2 * self.parameters() + sines) as u64
    }

    /// The widest network of `blocks` residual blocks whose parameters fit in `budget`.
    pub fn widest(budget: usize, blocks: usize, fourier: u32, omega0: f32) -> Result<Self> {
        let inputs = if fourier > 0 { 6 * fourier as usize } else { 3 };
        let needed = Self::count(inputs, 1, blocks);
        if needed > budget {
            return Err(Error::BudgetTooSmall {
                what: "value network",
                budget,
                needed,
            });
        }
        let mut m = 1;
        while Self::count(inputs, m + 1, blocks) <= budget {
            m += 1;
        }
        Ok(Self {
            fourier,
            width: m,
            blocks,
            omega0,
        })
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
    c: Vec<f32>,
}

impl NetScratch {
    /// Scratch for networks of up to `features` inputs or width.
    pub fn new(features: usize) -> Self {
        let len = features.max(8) * CHUNK;
        Self {
            input: vec![0.0; len],
            a: vec![0.0; len],
            b: vec![0.0; len],
            c: vec![0.0; len],
        }
    }

    fn ensure(&mut self, features: usize) {
        let len = features * CHUNK;
        for v in [&mut self.input, &mut self.a, &mut self.b, &mut self.c] {
            if v.len() < len {
                v.resize(len, 0.0);
            }
        }
    }
}

/// The Fourier encoding of one coordinate into `out[..2L]`, pre-scaled by ω0: `sin(2^k π x)` for
/// k = 0..L then `cos(2^k π x)` for k = 0..L (the layout of the peer trainers in `shared/bench`).
#[inline]
pub fn encode_coordinate(x: f32, fourier: u32, omega0: f32, out: &mut [f32]) {
    let l = fourier as usize;
    for k in 0..l {
        let a = (1u32 << k) as f32 * std::f32::consts::PI * x;
        out[k] = omega0 * a.sin();
        out[l + k] = omega0 * a.cos();
    }
}

impl ValueNet {
    /// A network of this shape with every parameter zero.
    pub fn zeros(spec: ValueNetSpec) -> Self {
        let (n_in, m) = (spec.inputs(), spec.width);
        Self {
            spec,
            first: Dense::zeros(n_in, m),
            blocks: (0..spec.blocks)
                .map(|_| ResidualBlock {
                    a: Dense::zeros(m, m),
                    b: Dense::zeros(m, m),
                })
                .collect(),
            out: Dense::zeros(m, 1),
        }
    }

    /// The initialisation of DESIGN.md: first layer U(−1/n_in, 1/n_in), hidden U(−√(6/m), √(6/m))
    /// (Eq. 1), output Glorot uniform, biases zero. Seeded: same seed, same network.
    pub fn init(spec: ValueNetSpec, seed: u64) -> Result<Self> {
        spec.validate()?;
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let (n_in, m) = (spec.inputs(), spec.width);
        let hidden = (6.0 / m as f32).sqrt();
        let first = Dense::uniform(n_in, m, 1.0 / n_in as f32, &mut rng);
        let blocks = (0..spec.blocks)
            .map(|_| ResidualBlock {
                a: Dense::uniform(m, m, hidden, &mut rng),
                b: Dense::uniform(m, m, hidden, &mut rng),
            })
            .collect();
        let out = Dense::uniform(m, 1, (6.0 / (m + 1) as f32).sqrt(), &mut rng);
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

    /// Every layer in evaluation order: first, then `a`, `b` of each block, then the output. This
    /// is also the order of [`Self::flat_params`] and of the GPU weight buffer.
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

    /// Writes the encoded, ω0-scaled inputs of `points` feature-major into `input`.
    pub fn encode_chunk(&self, points: &[[f32; 3]], input: &mut [f32]) {
        let n = points.len();
        let spec = &self.spec;
        if spec.fourier == 0 {
            for (j, p) in points.iter().enumerate() {
                for c in 0..3 {
                    input[c * n + j] = spec.omega0 * p[c];
                }
            }
            return;
        }
        let l2 = 2 * spec.fourier as usize;
        let mut enc = [0.0f32; 48];
        for (j, p) in points.iter().enumerate() {
            for c in 0..3 {
                encode_coordinate(p[c], spec.fourier, spec.omega0, &mut enc[..l2]);
                for (f, &e) in enc[..l2].iter().enumerate() {
                    input[(c * l2 + f) * n + j] = e;
                }
            }
        }
    }

    /// Evaluates `points` into `out`, in chunks of [`CHUNK`], allocating nothing once `scratch` has
    /// grown to the network's size.
    pub fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32], scratch: &mut NetScratch) {
        assert_eq!(points.len(), out.len(), "one output per point");
        scratch.ensure(self.max_features());
        for (pts, o) in points.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
            let n = pts.len();
            let NetScratch { input, a, b, c } = scratch;
            self.encode_chunk(pts, input);
            self.first.forward(input, a, n);
            sin_in_place(&mut a[..self.spec.width * n]);
            for block in &self.blocks {
                block.a.forward(a, b, n);
                sin_in_place(&mut b[..self.spec.width * n]);
                block.b.forward(b, c, n);
                for (h, t) in a[..self.spec.width * n]
                    .iter_mut()
                    .zip(&c[..self.spec.width * n])
                {
                    *h = 0.5 * (*h + t.sin());
                }
            }
            self.out.forward(a, b, n);
            o.copy_from_slice(&b[..n]);
        }
    }
}

/// `sin` of every element, in place.
#[inline]
pub fn sin_in_place(v: &mut [f32]) {
    for x in v {
        *x = x.sin();
    }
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
    /// Trainable parameters: `3q + q + (p−1)(q² + q) + q + 1`.
    pub fn parameters(&self) -> usize {
        Self::count(self.hidden_layers, self.width)
    }

    fn count(p: usize, q: usize) -> usize {
        if p == 0 {
            return 4;
        }
        4 * q + (p - 1) * (q * q + q) + q + 1
    }

    /// Floating-point operations of one query (two per multiply-add, one per bias and ReLU).
    pub fn flops_per_query(&self) -> u64 {
        (2 * self.parameters() + self.hidden_layers * self.width) as u64
    }

    /// The widest network of `hidden_layers` layers that fits in `budget` parameters.
    pub fn for_budget(budget: usize, hidden_layers: usize) -> Result<Self> {
        if hidden_layers == 0 {
            return Err(Error::InvalidNetwork(
                "a domain network needs a hidden layer".into(),
            ));
        }
        let needed = Self::count(hidden_layers, 1);
        if needed > budget {
            return Err(Error::BudgetTooSmall {
                what: "domain network",
                budget,
                needed,
            });
        }
        let mut q = 1;
        while Self::count(hidden_layers, q + 1) <= budget {
            q += 1;
        }
        Ok(Self {
            hidden_layers,
            width: q,
        })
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
        let q = spec.width;
        let hidden = (0..spec.hidden_layers)
            .map(|i| Dense::zeros(if i == 0 { 3 } else { q }, q))
            .collect();
        Self {
            spec,
            hidden,
            out: Dense::zeros(q, 1),
        }
    }

    /// He-uniform hidden layers (suited to ReLU), Glorot-uniform output, zero biases; seeded.
    pub fn init(spec: DomainNetSpec, seed: u64) -> Result<Self> {
        spec.validate()?;
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let q = spec.width;
        let hidden = (0..spec.hidden_layers)
            .map(|i| {
                let n_in = if i == 0 { 3 } else { q };
                Dense::uniform(n_in, q, (6.0 / n_in as f32).sqrt(), &mut rng)
            })
            .collect();
        let out = Dense::uniform(q, 1, (6.0 / (q + 1) as f32).sqrt(), &mut rng);
        Ok(Self { spec, hidden, out })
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
        self.spec.width.max(3)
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
            let n = pts.len();
            let NetScratch { input, a, b, .. } = scratch;
            for (j, p) in pts.iter().enumerate() {
                for c in 0..3 {
                    input[c * n + j] = p[c];
                }
            }
            let (mut src, mut dst): (&mut Vec<f32>, &mut Vec<f32>) = (a, b);
            for (i, layer) in self.hidden.iter().enumerate() {
                let x: &[f32] = if i == 0 { input } else { src };
                layer.forward(x, dst, n);
                for v in &mut dst[..q * n] {
                    *v = v.max(0.0);
                }
                std::mem::swap(&mut src, &mut dst);
            }
            self.out.forward(src, dst, n);
            o.copy_from_slice(&dst[..n]);
        }
    }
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
            Err(Error::BudgetTooSmall { needed, .. }) if needed == ValueNetSpec::count(60, 1, 8)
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
        let pts: Vec<[f32; 3]> = (0..150)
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
