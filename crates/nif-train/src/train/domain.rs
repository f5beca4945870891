//! Forward and backward passes of the domain network gΦ (a ReLU MLP) over a chunk of points, on
//! the flat parameter vector of [`DomainNet::flat_params`], feature-major like [`super::value`].
//!
//! ```text
//! h₀ = x,  h_i = max(W_i h_{i−1} + b_i, 0),  y = W_out h_p + b_out
//! g = W_outᵀ dy;  per layer, last first:  dz = g ⊙ [h_i > 0];  g ← W_iᵀ dz
//! ```

use nif_core::nets::LayerLayout;
use nif_core::weights::domain_layer_names;
use nif_core::{DomainNet, DomainNetSpec};

use super::{ChunkModel, NetShape, TrainConfig, TrainNet};
use super::{backprop, simd};
use crate::Result;

/// The shape of a domain network as the trainer sees it, with the offsets of each layer in the
/// flat parameter vector ([`DomainNetSpec::layers`]: hidden layer `i` is `layers[i]`, the output
/// layer `layers[p]`).
#[derive(Clone, Debug)]
pub(crate) struct DomainModel {
    spec: DomainNetSpec,
    layers: Vec<LayerLayout>,
    params: usize,
    /// DeepSDF's clamp of the loss ([`TrainConfig::sdf_clamp`]).
    clamp: Option<f32>,
}

/// Activations of one chunk, kept for the backward pass.
#[derive(Debug, Default)]
pub(crate) struct DomainScratch {
    /// Coordinates, feature-major `3 × n` (h₀).
    x: Vec<f32>,
    /// Targets of the chunk.
    targets: Vec<f32>,
    /// h₁ … h_p, each `q × n`.
    h: Vec<Vec<f32>>,
    /// Outputs, then output gradients.
    y: Vec<f32>,
    /// Gradient with respect to the current h, then the pre-activation gradient.
    g: Vec<f32>,
    /// The next g.
    g2: Vec<f32>,
}

impl DomainModel {
    pub(crate) fn new(spec: DomainNetSpec, clamp: Option<f32>) -> Self {
        Self {
            spec,
            layers: spec.layers(),
            params: spec.parameters(),
            clamp,
        }
    }

    fn forward(&self, theta: &[f32], s: &mut DomainScratch, n: usize) {
        let qn = self.spec.width * n;
        let p = self.spec.hidden_layers;
        for (i, layer) in self.layers[..p].iter().enumerate() {
            let (done, rest) = s.h.split_at_mut(i);
            let x: &[f32] = if i == 0 {
                &s.x[..3 * n]
            } else {
                &done[i - 1][..qn]
            };
            let z = &mut rest[0][..qn];
            backprop::affine(layer, theta, x, z, n);
            simd::relu_in_place(z);
        }
        let hp = &s.h[p - 1][..qn];
        backprop::affine(&self.layers[p], theta, hp, &mut s.y[..n], n);
    }
}

impl ChunkModel for DomainModel {
    type Scratch = DomainScratch;

    fn parameters(&self) -> usize {
        self.params
    }

    fn widest(&self) -> usize {
        self.spec.width.max(3)
    }

    fn scratch(&self, n: usize) -> DomainScratch {
        let q = self.spec.width;
        DomainScratch {
            x: vec![0.0; 3 * n],
            targets: vec![0.0; n],
            h: (0..self.spec.hidden_layers)
                .map(|_| vec![0.0; q * n])
                .collect(),
            y: vec![0.0; n],
            g: vec![0.0; q * n],
            g2: vec![0.0; q * n],
        }
    }

    fn load(&self, s: &mut DomainScratch, points: &[[f32; 3]], targets: &[f32], idx: &[u32]) {
        backprop::gather(points, targets, idx, &mut s.x, &mut s.targets);
    }

    #[cfg(test)]
    fn outputs<'s>(&self, theta: &[f32], s: &'s mut DomainScratch, n: usize) -> &'s [f32] {
        self.forward(theta, s, n);
        &s.y[..n]
    }

    fn gradient(
        &self,
        theta: &[f32],
        s: &mut DomainScratch,
        n: usize,
        scale: f32,
        grad: &mut [f32],
    ) -> f64 {
        let (q, p) = (self.spec.width, self.spec.hidden_layers);
        let qn = q * n;
        self.forward(theta, s, n);
        let sq = match self.clamp {
            None => backprop::residuals(&mut s.y[..n], &s.targets[..n], scale),
            Some(c) => clamped_residuals(&mut s.y[..n], &s.targets[..n], scale, c),
        };
        let dy = &s.y[..n];
        let out = &self.layers[p];
        backprop::weight_gradient(out, grad, dy, &s.h[p - 1][..qn], n);
        backprop::input_gradient(out, theta, dy, 0.0, &mut s.g[..qn], n);
        for (i, layer) in self.layers[..p].iter().enumerate().rev() {
            let dz = &mut s.g[..qn];
            simd::relu_backward(dz, &s.h[i][..qn]);
            let x: &[f32] = if i == 0 {
                &s.x[..3 * n]
            } else {
                &s.h[i - 1][..qn]
            };
            backprop::weight_gradient(layer, grad, dz, x, n);
            if i > 0 {
                backprop::input_gradient(layer, theta, dz, 0.0, &mut s.g2[..qn], n);
                std::mem::swap(&mut s.g, &mut s.g2);
            }
        }
        sq
    }
}

impl TrainNet for DomainNet {
    type Model = DomainModel;

    fn validate(&self) -> Result<()> {
        Ok(self.spec.validate()?)
    }

    fn model(&self, cfg: &TrainConfig) -> DomainModel {
        DomainModel::new(self.spec, cfg.sdf_clamp)
    }

    fn shape(&self) -> NetShape {
        NetShape::Domain(self.spec)
    }

    fn layer_names(&self) -> Vec<(String, LayerLayout)> {
        domain_layer_names(&self.spec)
    }

    fn flat_params(&self) -> Vec<f32> {
        DomainNet::flat_params(self)
    }

    fn set_flat_params(&mut self, theta: &[f32]) -> Result<()> {
        Ok(DomainNet::set_flat_params(self, theta)?)
    }
}

/// [`backprop::residuals`] of DeepSDF's clamped loss, `r = clamp(y, ±c) − clamp(t, ±c)`, with
/// the gradient `2·scale·r` passed straight through the prediction's clamp. A prediction past the
/// clamp on the target's side costs nothing (`r = 0`); one past it on the other side is still
/// pulled back, where DeepSDF's flat clamp would leave a wrong sign far from the boundary.
fn clamped_residuals(y: &mut [f32], targets: &[f32], scale: f32, c: f32) -> f64 {
    let mut sq = 0.0f64;
    for (y, &t) in y.iter_mut().zip(targets) {
        let r = y.clamp(-c, c) - t.clamp(-c, c);
        sq += f64::from(r) * f64::from(r);
        *y = 2.0 * scale * r;
    }
    sq
}
