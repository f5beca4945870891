//! Accuracy of a trained network over a set of samples, evaluated with the inference path of
//! `nif_core::nets` (the one the renderers run). All numbers are in normalised units: values on
//! [−1, 1] (multiply an error by `(vmax − vmin) / 2` for data units), distances in units of the
//! bounding sphere's radius.

use nif_core::nets::NetScratch;
use nif_core::{DomainNet, ValueNet};
use rayon::prelude::*;

use crate::{Error, Result};

/// Points per parallel work item.
const BLOCK: usize = 4096;

/// Accuracy of a value network.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueMetrics {
    /// `20·log10(2) − 10·log10(mse)`, normalised range [−1, 1].
    pub psnr_db: f64,
    /// Mean squared error, normalised units.
    pub mse: f64,
    /// Largest |prediction − target|, normalised units.
    pub max_abs_error: f64,
    /// Mean |prediction − target|, normalised units.
    pub mean_abs_error: f64,
}

/// Accuracy of a domain (SDF) network.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SdfMetrics {
    /// Fraction of points on the right side of the surface (`≤ 0` inside, as the renderer tests).
    pub sign_accuracy: f64,
    /// Mean |prediction − sdf|, in units of the bounding sphere's radius.
    pub mean_abs_error: f64,
    /// Largest |prediction − sdf|.
    pub max_abs_error: f64,
}

/// PSNR in dB of a mean squared error on the [−1, 1] range: `20·log10(2) − 10·log10(mse)`.
pub fn psnr_db(mse: f64) -> f64 {
    20.0 * 2f64.log10() - 10.0 * mse.log10()
}

/// Per block: (Σ e², Σ |e|, max |e|, right signs).
type Sums = (f64, f64, f64, usize);

fn sums(
    points: &[[f32; 3]],
    targets: &[f32],
    widest: usize,
    eval: impl Fn(&[[f32; 3]], &mut [f32], &mut NetScratch) + Sync,
) -> Result<Sums> {
    if points.len() != targets.len() || points.is_empty() {
        return Err(Error::BadInput(format!(
            "metrics need as many targets as points, and some: {} points, {} targets",
            points.len(),
            targets.len()
        )));
    }
    let blocks: Vec<Sums> = points
        .par_chunks(BLOCK)
        .zip(targets.par_chunks(BLOCK))
        .map_init(
            || (NetScratch::new(widest), vec![0.0f32; BLOCK]),
            |(scratch, out), (p, t)| {
                let out = &mut out[..p.len()];
                eval(p, out, scratch);
                let mut s: Sums = (0.0, 0.0, 0.0, 0);
                for (&y, &t) in out.iter().zip(t) {
                    let e = f64::from(y) - f64::from(t);
                    s.0 += e * e;
                    s.1 += e.abs();
                    s.2 = s.2.max(e.abs());
                    s.3 += usize::from((y <= 0.0) == (t <= 0.0));
                }
                s
            },
        )
        .collect();
    // Summed in block order, so the result does not depend on the thread count.
    Ok(blocks.iter().fold((0.0, 0.0, 0.0, 0), |a, b| {
        (a.0 + b.0, a.1 + b.1, a.2.max(b.2), a.3 + b.3)
    }))
}

/// PSNR and errors of `net` at `points` against `targets` (normalised values).
pub fn value_metrics(net: &ValueNet, points: &[[f32; 3]], targets: &[f32]) -> Result<ValueMetrics> {
    let (sq, abs, max, _) = sums(points, targets, net.max_features(), |p, o, s| {
        net.eval_batch(p, o, s)
    })?;
    let n = points.len() as f64;
    Ok(ValueMetrics {
        psnr_db: psnr_db(sq / n),
        mse: sq / n,
        max_abs_error: max,
        mean_abs_error: abs / n,
    })
}

/// Sign accuracy and errors of `net` at `points` against signed distances `sdf` (normalised).
pub fn sdf_metrics(net: &DomainNet, points: &[[f32; 3]], sdf: &[f32]) -> Result<SdfMetrics> {
    let (_, abs, max, right) = sums(points, sdf, net.max_features(), |p, o, s| {
        net.eval_batch(p, o, s)
    })?;
    let n = points.len() as f64;
    Ok(SdfMetrics {
        sign_accuracy: right as f64 / n,
        mean_abs_error: abs / n,
        max_abs_error: max,
    })
}
