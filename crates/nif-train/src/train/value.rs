//! Forward and backward passes of the value network fΘ over a chunk of points, on the flat
//! parameter vector of [`ValueNet::flat_params`].
//!
//! Activations are feature-major (`features × n`, as in `nif_core::nets`), so every layer is one
//! matrix product `Z = W · X` with the chunk's points as columns, and the weight gradients are
//! `dW = dZ · Xᵀ`, reductions over the chunk.
//!
//! The pass, for inputs `x` (already ω0-scaled, the layout of [`ValueNet::encode_chunk`]):
//! ```text
//! h₀ = sin(W₀ x + b₀)
//! h_{k+1} = ½ (h_k + sin(W_kb · sin(W_ka h_k + b_ka) + b_kb))
//! y = W_out h_l + b_out,   loss = Σ_j (y_j − t_j)² · scale
//! ```
//! and its derivatives, with the cosines kept from the forward pass:
//! ```text
//! g = ∂loss/∂h_l = W_outᵀ dy
//! per block, last first:  dz_b = ½ g ⊙ cos(z_b);  ds = W_bᵀ dz_b;  dz_a = ds ⊙ cos(z_a)
//!                         g ← ½ g + W_aᵀ dz_a
//! dz₀ = g ⊙ cos(z₀)
//! ```

use nif_core::nets::{LayerLayout, ValueLayout, fourier_frequency};
use nif_core::weights::value_layer_names;
use nif_core::{ValueNet, ValueNetSpec};

use super::{ChunkModel, NetShape, TrainConfig, TrainNet};
use super::{backprop, simd};
use crate::Result;

/// The shape of a value network as the trainer sees it, with the offsets of each layer in the
/// flat parameter vector ([`ValueNetSpec::layout`]).
#[derive(Clone, Debug)]
pub(crate) struct ValueModel {
    spec: ValueNetSpec,
    layout: ValueLayout,
    n_in: usize,
    m: usize,
    params: usize,
}

/// Activations of one chunk, kept for the backward pass.
#[derive(Debug, Default)]
pub(crate) struct ValueScratch {
    /// Point coordinates, feature-major `3 × n`.
    coords: Vec<f32>,
    /// Targets of the chunk.
    targets: Vec<f32>,
    /// Encoded, ω0-scaled inputs, `n_in × n`.
    x0: Vec<f32>,
    /// cos(z₀).
    c0: Vec<f32>,
    /// h₀ … h_l, each `m × n`.
    h: Vec<Vec<f32>>,
    /// sin(z_a) of each block.
    s: Vec<Vec<f32>>,
    /// cos(z_a) of each block.
    ca: Vec<Vec<f32>>,
    /// cos(z_b) of each block.
    cb: Vec<Vec<f32>>,
    /// Outputs, then output gradients.
    y: Vec<f32>,
    /// Gradient with respect to the current h.
    g: Vec<f32>,
    /// Pre-activation gradients.
    dz: Vec<f32>,
    /// Gradient with respect to sin(z_a).
    ds: Vec<f32>,
    /// sin(z_b) before the residual merge.
    u: Vec<f32>,
}

impl ValueModel {
    pub(crate) fn new(spec: ValueNetSpec) -> Self {
        Self {
            spec,
            layout: spec.layout(),
            n_in: spec.inputs(),
            m: spec.width,
            params: spec.parameters(),
        }
    }

    /// Fills `x0` with the encoded, ω0-scaled inputs of the chunk, the layout of
    /// [`ValueNet::encode_chunk`], using the fast sine (≤ 2 ulp from `f32::sin`).
    fn encode(&self, coords: &[f32], x0: &mut [f32], n: usize) {
        let w = self.spec.omega0;
        let l = self.spec.fourier as usize;
        if l == 0 {
            for (x, &c) in x0[..3 * n].iter_mut().zip(coords) {
                *x = w * c;
            }
            return;
        }
        for c in 0..3 {
            let xs = &coords[c * n..(c + 1) * n];
            for k in 0..l {
                let freq = fourier_frequency(k);
                let base = (c * 2 * l) * n;
                let (sin_part, cos_part) = x0[base..base + 2 * l * n].split_at_mut(l * n);
                let srow = &mut sin_part[k * n..(k + 1) * n];
                let crow = &mut cos_part[k * n..(k + 1) * n];
                for (s, &x) in srow.iter_mut().zip(xs) {
                    *s = freq * x;
                }
                simd::sincos_in_place(srow, crow);
                for v in srow.iter_mut().chain(crow.iter_mut()) {
                    *v *= w;
                }
            }
        }
    }

    /// The forward pass of a chunk whose coordinates and targets are already in `s`; leaves the
    /// outputs in `s.y[..n]`.
    fn forward(&self, theta: &[f32], s: &mut ValueScratch, n: usize) {
        let mn = self.m * n;
        self.encode(&s.coords, &mut s.x0, n);
        let h0 = &mut s.h[0][..mn];
        backprop::affine(&self.layout.first, theta, &s.x0, h0, n);
        simd::sincos_in_place(h0, &mut s.c0);
        for (k, block) in self.layout.blocks.iter().enumerate() {
            let (done, next) = s.h.split_at_mut(k + 1);
            let h = &done[k][..mn];
            let sk = &mut s.s[k][..mn];
            backprop::affine(&block.a, theta, h, sk, n);
            simd::sincos_in_place(sk, &mut s.ca[k]);
            let u = &mut s.u[..mn];
            backprop::affine(&block.b, theta, sk, u, n);
            simd::sincos_in_place(u, &mut s.cb[k]);
            simd::half_sum(&mut next[0][..mn], h, u);
        }
        let hl = &s.h[self.spec.blocks][..mn];
        backprop::affine(&self.layout.out, theta, hl, &mut s.y[..n], n);
    }
}

impl ChunkModel for ValueModel {
    type Scratch = ValueScratch;

    fn parameters(&self) -> usize {
        self.params
    }

    fn widest(&self) -> usize {
        self.n_in.max(self.m)
    }

    fn scratch(&self, n: usize) -> ValueScratch {
        let (m, l) = (self.m, self.spec.blocks);
        let mat = || vec![0.0f32; m * n];
        ValueScratch {
            coords: vec![0.0; 3 * n],
            targets: vec![0.0; n],
            x0: vec![0.0; self.n_in * n],
            c0: mat(),
            h: (0..=l).map(|_| mat()).collect(),
            s: (0..l).map(|_| mat()).collect(),
            ca: (0..l).map(|_| mat()).collect(),
            cb: (0..l).map(|_| mat()).collect(),
            y: vec![0.0; n],
            g: mat(),
            dz: mat(),
            ds: mat(),
            u: mat(),
        }
    }

    fn load(&self, s: &mut ValueScratch, points: &[[f32; 3]], targets: &[f32], idx: &[u32]) {
        backprop::gather(points, targets, idx, &mut s.coords, &mut s.targets);
    }

    #[cfg(test)]
    fn outputs<'s>(&self, theta: &[f32], s: &'s mut ValueScratch, n: usize) -> &'s [f32] {
        self.forward(theta, s, n);
        &s.y[..n]
    }

    fn gradient(
        &self,
        theta: &[f32],
        s: &mut ValueScratch,
        n: usize,
        scale: f32,
        grad: &mut [f32],
    ) -> f64 {
        let (m, l) = (self.m, self.spec.blocks);
        let mn = m * n;
        self.forward(theta, s, n);
        // dy = 2·scale·(y − t); the squared residuals are summed in f64, in point order.
        let sq = backprop::residuals(&mut s.y[..n], &s.targets[..n], scale);
        let dy = &s.y[..n];
        let out = &self.layout.out;
        backprop::weight_gradient(out, grad, dy, &s.h[l][..mn], n);
        // g = W_outᵀ dy: an outer product.
        backprop::input_gradient(out, theta, dy, 0.0, &mut s.g[..mn], n);
        for (k, block) in self.layout.blocks.iter().enumerate().rev() {
            let (a, b) = (&block.a, &block.b);
            let dz = &mut s.dz[..mn];
            simd::mul_into(dz, &s.g[..mn], &s.cb[k][..mn], 0.5);
            backprop::weight_gradient(b, grad, dz, &s.s[k][..mn], n);
            let ds = &mut s.ds[..mn];
            backprop::input_gradient(b, theta, dz, 0.0, ds, n);
            simd::mul_in_place(ds, &s.ca[k][..mn]);
            backprop::weight_gradient(a, grad, ds, &s.h[k][..mn], n);
            backprop::input_gradient(a, theta, ds, 0.5, &mut s.g[..mn], n);
        }
        let dz = &mut s.g[..mn];
        simd::mul_in_place(dz, &s.c0[..mn]);
        backprop::weight_gradient(&self.layout.first, grad, dz, &s.x0, n);
        sq
    }
}

impl TrainNet for ValueNet {
    type Model = ValueModel;

    fn validate(&self) -> Result<()> {
        Ok(self.spec.validate()?)
    }

    fn model(&self, _cfg: &TrainConfig) -> ValueModel {
        ValueModel::new(self.spec)
    }

    fn shape(&self) -> NetShape {
        NetShape::Value(self.spec)
    }

    fn layer_names(&self) -> Vec<(String, LayerLayout)> {
        value_layer_names(&self.spec)
    }

    fn flat_params(&self) -> Vec<f32> {
        ValueNet::flat_params(self)
    }

    fn set_flat_params(&mut self, theta: &[f32]) -> Result<()> {
        Ok(ValueNet::set_flat_params(self, theta)?)
    }
}
