//! The steps that every network's hand-written passes share: gathering a chunk, one dense layer's
//! affine map, the squared-error residuals, and one dense layer's weight gradient and input
//! gradient. Matrices
//! are row-major, feature-major over the chunk: a layer of `outputs × inputs` maps an
//! `inputs × n` matrix to an `outputs × n` one.

use nif_core::nets::LayerLayout;

use super::gemm::{Mat, MatMut, gemm};
use super::simd;

/// Copies the points and targets of `idx` into the feature-major `coords` (`3 × n`) and into
/// `out_targets`.
pub(crate) fn gather(
    points: &[[f32; 3]],
    targets: &[f32],
    idx: &[u32],
    coords: &mut [f32],
    out_targets: &mut [f32],
) {
    let n = idx.len();
    for (j, &i) in idx.iter().enumerate() {
        let p = points[i as usize];
        for (c, &v) in p.iter().enumerate() {
            coords[c * n + j] = v;
        }
        out_targets[j] = targets[i as usize];
    }
}

/// `layer`'s affine map on the chunk: `z = W x + b` (`outputs × n`) for its input `x`
/// (`inputs × n`); each row of `z` starts as its bias and the product is added.
pub(crate) fn affine(layer: &LayerLayout, theta: &[f32], x: &[f32], z: &mut [f32], n: usize) {
    let (rows, cols) = (layer.outputs, layer.inputs);
    fill_rows(z, &theta[layer.bias_range()], n);
    gemm(
        1.0,
        Mat::rm(&theta[layer.weight_range()], rows, cols),
        Mat::rm(x, cols, n),
        1.0,
        MatMut::rm(z, rows, n),
    );
}

/// Fills each row `r` of the row-major `rows × n` matrix `z` with `bias[r]`.
fn fill_rows(z: &mut [f32], bias: &[f32], n: usize) {
    for (row, &b) in z.chunks_exact_mut(n).zip(bias) {
        row.fill(b);
    }
}

/// Turns the outputs `y` into the loss's gradient, `2·scale·(y − t)`, in place, and returns the
/// squared residuals `Σ (y − t)²`, summed in f64 in point order (so the sum does not depend on
/// how chunks are spread over threads).
pub(crate) fn residuals(y: &mut [f32], targets: &[f32], scale: f32) -> f64 {
    let mut sq = 0.0f64;
    for (y, &t) in y.iter_mut().zip(targets) {
        let r = *y - t;
        sq += f64::from(r) * f64::from(r);
        *y = 2.0 * scale * r;
    }
    sq
}

/// Writes `layer`'s gradient into `grad`: the weights `dz · xᵀ` and the bias `Σ dz` over the
/// chunk, for the layer's output gradient `dz` (`outputs × n`) and its input `x` (`inputs × n`).
pub(crate) fn weight_gradient(
    layer: &LayerLayout,
    grad: &mut [f32],
    dz: &[f32],
    x: &[f32],
    n: usize,
) {
    let (rows, cols) = (layer.outputs, layer.inputs);
    let (gw, gb) = layer.split_mut(grad);
    gemm(
        1.0,
        Mat::rm(dz, rows, n),
        Mat::rm(x, cols, n).t(),
        0.0,
        MatMut::rm(gw, rows, cols),
    );
    simd::row_sums(dz, n, gb);
}

/// The gradient at `layer`'s input, `Wᵀ dz` (`inputs × n`), added to `beta · dx`.
pub(crate) fn input_gradient(
    layer: &LayerLayout,
    theta: &[f32],
    dz: &[f32],
    beta: f32,
    dx: &mut [f32],
    n: usize,
) {
    let (rows, cols) = (layer.outputs, layer.inputs);
    gemm(
        1.0,
        Mat::rm(&theta[layer.weight_range()], rows, cols).t(),
        Mat::rm(dz, rows, n),
        beta,
        MatMut::rm(dx, cols, n),
    );
}
