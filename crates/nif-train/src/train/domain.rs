//! Forward and backward passes of the domain network gΦ (a ReLU MLP) over a chunk of points, on
//! the flat parameter vector of [`DomainNet::flat_params`], feature-major like [`super::value`].
//!
//! ```text
//! h₀ = x,  h_i = max(W_i h_{i−1} + b_i, 0),  y = W_out h_p + b_out
//! g = W_outᵀ dy;  per layer, last first:  dz = g ⊙ [h_i > 0];  g ← W_iᵀ dz
//! ```

use nif_core::nets::LayerLayout;
use nif_core::{DomainNet, DomainNetSpec};

use super::gemm::{Mat, MatMut, gemm};
use super::{ChunkModel, fill_rows};
use super::{backprop, simd};

/// The shape of a domain network as the trainer sees it, with the offsets of each layer in the
/// flat parameter vector ([`DomainNetSpec::layers`]: hidden layer `i` is `layers[i]`, the output
/// layer `layers[p]`).
#[derive(Clone, Debug)]
pub(crate) struct DomainModel {
    spec: DomainNetSpec,
    layers: Vec<LayerLayout>,
    params: usize,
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
    pub(crate) fn new(spec: DomainNetSpec) -> Self {
        Self {
            spec,
            layers: spec.layers(),
            params: spec.parameters(),
        }
    }

    fn forward(&self, theta: &[f32], s: &mut DomainScratch, n: usize) {
        let q = self.spec.width;
        let qn = q * n;
        let p = self.spec.hidden_layers;
        for (i, layer) in self.layers[..p].iter().enumerate() {
            let k = layer.inputs;
            let w = &theta[layer.weight_range()];
            let b = &theta[layer.bias_range()];
            let (done, rest) = s.h.split_at_mut(i);
            let x: &[f32] = if i == 0 {
                &s.x[..3 * n]
            } else {
                &done[i - 1][..qn]
            };
            let z = &mut rest[0][..qn];
            fill_rows(z, b, n);
            gemm(
                1.0,
                Mat::rm(w, q, k),
                Mat::rm(x, k, n),
                1.0,
                MatMut::rm(z, q, n),
            );
            simd::relu_in_place(z);
        }
        let out = &self.layers[p];
        let y = &mut s.y[..n];
        y.fill(theta[out.bias_offset]);
        let hp = &s.h[p - 1][..qn];
        gemm(
            1.0,
            Mat::rm(&theta[out.weight_range()], 1, q),
            Mat::rm(hp, q, n),
            1.0,
            MatMut::rm(y, 1, n),
        );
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
        let sq = backprop::residuals(&mut s.y[..n], &s.targets[..n], scale);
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

/// The trainer's view of a [`DomainNet`].
pub(crate) fn model_of(net: &DomainNet) -> DomainModel {
    DomainModel::new(net.spec)
}
