//! Lipschitz bounds of a scene's fields, measured on the field or certified from a network's
//! weights (`docs/DESIGN.md`, "Where the methods fail"). The renderer's adaptive steps `max(δ, |r|/L)`
//! and the cascade's retraction are only safe when L bounds the real slope of the value field,
//! and sphere tracing only when κ ≤ 1/(the SDF's Lipschitz constant); these are the numbers that
//! make them so.
//!
//! - Sampled (lower estimates, to be used with a margin): [`sampled_lipschitz`],
//!   [`sampled_sdf_lipschitz`] (central differences at quasi-random [`halton`] points), and
//!   [`lattice_lipschitz`] (what preprocessing measures from data on a lattice).
//! - Certified (true upper bounds): [`spectral_norm_bound`] per layer, composed into
//!   [`value_net_lipschitz_bound`] (with [`encoding_lipschitz`]) and
//!   [`domain_net_lipschitz_bound`].
//! - Guards: [`safe_kappa`] from an SDF's bound, and [`with_measured_lipschitz`], the Lipschitz
//!   guard as a scene transformation.
//!
//! The stability suite (`nif_render::stability`) measures what each guard buys; `compress` can
//! call the certified bounds on the networks it trains.

use glam::Vec3;

use crate::nets::{Dense, DomainNet, ValueNet, ValueNetSpec};
use crate::scene::{QueryScratch, Scene, ValueField};

/// The i-th point of the 3-D Halton sequence (bases 2, 3, 5) in [−1, 1]³.
pub fn halton(i: usize) -> Vec3 {
    let radical = |mut n: usize, base: usize| {
        let (mut f, mut r) = (1.0f64, 0.0f64);
        while n > 0 {
            f /= base as f64;
            r += f * (n % base) as f64;
            n /= base;
        }
        r as f32
    };
    Vec3::new(radical(i + 1, 2), radical(i + 1, 3), radical(i + 1, 5)) * 2.0 - Vec3::ONE
}

/// Up to `n` quasi-random points of the unit ball: those among the first `2n` [`halton`] points.
fn ball_samples(n: usize) -> Vec<[f32; 3]> {
    (0..n * 2)
        .map(halton)
        .filter(|p| p.length_squared() <= 1.0)
        .take(n)
        .map(|p| p.to_array())
        .collect()
}

/// Up to `n` quasi-random points of the unit ball inside the scene's domain (all points of the
/// ball if none is inside).
pub fn domain_samples(scene: &Scene, n: usize) -> Vec<[f32; 3]> {
    let ball = ball_samples(n);
    let mut sdf = vec![0.0; ball.len()];
    scene.sdfs(&ball, &mut sdf, &mut QueryScratch::new(scene));
    let inside: Vec<[f32; 3]> = ball
        .iter()
        .zip(&sdf)
        .filter(|(_, s)| **s <= 0.0)
        .map(|(p, _)| *p)
        .collect();
    if inside.is_empty() { ball } else { inside }
}

/// Central-difference step of the sampled gradients (normalised units).
const GRADIENT_STEP: f32 = 1e-3;

/// Largest central-difference gradient norm of `f` over `points`, evaluated in one batch.
fn max_gradient(points: &[[f32; 3]], eval: impl FnOnce(&[[f32; 3]], &mut [f32])) -> f32 {
    let h = GRADIENT_STEP;
    let mut pts = Vec::with_capacity(points.len() * 6);
    for p in points {
        let p = Vec3::from(*p);
        for e in [Vec3::X, Vec3::Y, Vec3::Z] {
            pts.push((p + e * h).to_array());
            pts.push((p - e * h).to_array());
        }
    }
    let mut out = vec![0.0; pts.len()];
    eval(&pts, &mut out);
    out.chunks(6)
        .map(|v| Vec3::new(v[0] - v[1], v[2] - v[3], v[4] - v[5]).length() / (2.0 * h))
        .filter(|g| g.is_finite())
        .fold(0.0, f32::max)
}

/// The largest gradient norm of the scene's normalised value field found by central differences
/// at `n` quasi-random points inside its domain: a *lower* estimate of the real L, to be used with
/// a margin (the measured fields of the stability suite's `thin_bump_scene` need about 1.25).
pub fn sampled_lipschitz(scene: &Scene, n: usize) -> f32 {
    let pts = domain_samples(scene, n);
    let mut scratch = QueryScratch::new(scene);
    max_gradient(&pts, |p, o| scene.values(p, o, &mut scratch))
}

/// The largest gradient norm of the scene's SDF found by central differences at `n` quasi-random
/// points of the unit ball (a lower estimate of the SDF's Lipschitz constant; 1 for an exact SDF).
pub fn sampled_sdf_lipschitz(scene: &Scene, n: usize) -> f32 {
    let pts = ball_samples(n);
    let mut scratch = QueryScratch::new(scene);
    max_gradient(&pts, |p, o| scene.sdfs(p, o, &mut scratch))
}

/// The largest finite-difference slope of the scene's normalised value field along the edges of an
/// `n³` lattice over [−1, 1]³ whose base point is inside the domain: what preprocessing measures
/// from data sampled on that lattice.
pub fn lattice_lipschitz(scene: &Scene, n: usize) -> f32 {
    let n = n.max(2);
    let h = 2.0 / (n - 1) as f32;
    let at = |i: usize, j: usize, k: usize| Vec3::new(i as f32, j as f32, k as f32) * h - Vec3::ONE;
    lattice_slope(
        n,
        at,
        Vec3::splat(h),
        |p| scene.sdf_at(p),
        |p| scene.value_at(p),
        |_| {},
    )
}

/// The largest finite-difference slope `|value(q) − value(p)| / len` over the points
/// `p = at(i, j, k)` of an `n³` lattice inside the domain (`sdf(p) ≤ 0`) and their next points
/// `q` along each axis whose spacing `len` (that axis of `step`) is positive; `visit` sees the
/// value at every such `p`. The lattice walk of [`lattice_lipschitz`] and of
/// [`Scene::analytic`].
pub(crate) fn lattice_slope(
    n: usize,
    at: impl Fn(usize, usize, usize) -> Vec3,
    step: Vec3,
    sdf: impl Fn(Vec3) -> f32,
    value: impl Fn(Vec3) -> f32,
    mut visit: impl FnMut(f32),
) -> f32 {
    let mut slope = 0.0f32;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = at(i, j, k);
                if sdf(p) > 0.0 {
                    continue;
                }
                let v = value(p);
                visit(v);
                for (di, dj, dk, len) in [(1, 0, 0, step.x), (0, 1, 0, step.y), (0, 0, 1, step.z)] {
                    if i + di < n && j + dj < n && k + dk < n && len > 0.0 {
                        let q = at(i + di, j + dj, k + dk);
                        slope = slope.max((value(q) - v).abs() / len);
                    }
                }
            }
        }
    }
    slope
}

/// A certified upper bound on the spectral norm ‖W‖₂ of a layer's weight matrix: the smallest of
/// the Frobenius norm, `√(‖W‖₁‖W‖∞)`, and `‖(WᵀW)^(2^j)‖_F^(1/2^(j+1))` after six squarings (for
/// the PSD matrix M = WᵀW, λmax(M)^k = λmax(M^k) ≤ ‖M^k‖_F; the bound converges to ‖W‖₂ within a
/// factor n^(1/128)). Computed in f64 and rounded up.
pub fn spectral_norm_bound(layer: &Dense) -> f64 {
    if layer.weight.iter().any(|w| !w.is_finite()) {
        return f64::INFINITY;
    }
    let (rows, cols) = (layer.outputs, layer.inputs);
    let w = |r: usize, c: usize| f64::from(layer.weight[r * cols + c]);
    let frob = (0..rows * cols)
        .map(|i| f64::from(layer.weight[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let col_sum = (0..cols)
        .map(|c| (0..rows).map(|r| w(r, c).abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let row_sum = (0..rows)
        .map(|r| (0..cols).map(|c| w(r, c).abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut best = frob.min((col_sum * row_sum).sqrt());
    if frob > 0.0 && frob.is_finite() {
        // M = WᵀW (cols × cols), kept as c·N with ‖N‖_F = 1; log c in `log_c`.
        let mut m: Vec<f64> = (0..cols * cols)
            .map(|ij| (0..rows).map(|r| w(r, ij / cols) * w(r, ij % cols)).sum())
            .collect();
        let norm = |m: &[f64]| m.iter().map(|x| x * x).sum::<f64>().sqrt();
        let f = norm(&m);
        m.iter_mut().for_each(|x| *x /= f);
        let mut log_c = f.ln();
        let mut power = 1.0f64;
        for _ in 0..6 {
            let sq: Vec<f64> = (0..cols * cols)
                .map(|ij| {
                    (0..cols)
                        .map(|k| m[(ij / cols) * cols + k] * m[k * cols + ij % cols])
                        .sum()
                })
                .collect();
            let f = norm(&sq);
            if !(f > 0.0 && f.is_finite()) {
                break;
            }
            m = sq.into_iter().map(|x| x / f).collect();
            log_c = 2.0 * log_c + f.ln();
            power *= 2.0;
            // λmax(M)^power ≤ c: ‖W‖₂ = √λmax(M) ≤ c^(1/(2·power)).
            best = best.min((log_c / (2.0 * power)).exp());
        }
    }
    best * (1.0 + 1e-9)
}

/// Lipschitz constant of the value network's input encoding: ω0 for raw coordinates, and
/// `ω0·π·√((4^L − 1)/3)` with L Fourier frequencies (the Jacobian's three columns are orthogonal,
/// each of norm ω0·π·√Σ 4^k).
pub fn encoding_lipschitz(spec: &ValueNetSpec) -> f64 {
    let omega = f64::from(spec.omega0);
    if spec.fourier == 0 {
        omega
    } else {
        let sum = (0..spec.fourier).map(|k| 4f64.powi(k as i32)).sum::<f64>();
        omega * std::f64::consts::PI * sum.sqrt()
    }
}

/// A true upper bound on `|∇fΘ|` (normalised units) of a value network: the encoding's constant ×
/// ‖first‖ × Π over blocks of ½(1 + ‖A‖‖B‖) × ‖out‖, with certified spectral-norm bounds (sine is
/// 1-Lipschitz). Returns +∞ for non-finite weights.
pub fn value_net_lipschitz_bound(net: &ValueNet) -> f32 {
    let mut b = encoding_lipschitz(&net.spec) * spectral_norm_bound(&net.first);
    for block in &net.blocks {
        b *= 0.5 * (1.0 + spectral_norm_bound(&block.a) * spectral_norm_bound(&block.b));
    }
    b *= spectral_norm_bound(&net.out);
    round_up(b)
}

/// A true upper bound on the Lipschitz constant of a domain network (ReLU is 1-Lipschitz): the
/// product of its layers' spectral-norm bounds. Returns +∞ for non-finite weights.
pub fn domain_net_lipschitz_bound(net: &DomainNet) -> f32 {
    round_up(net.layers().map(spectral_norm_bound).product())
}

fn round_up(b: f64) -> f32 {
    if b.is_finite() {
        (b * (1.0 + 1e-6)) as f32
    } else {
        f32::INFINITY
    }
}

/// The largest sphere-tracing factor that cannot step through a surface when the SDF is
/// `g`-Lipschitz and vanishes on the true surface: g(p) ≤ g·dist(p), so κ ≤ 1/g is safe.
pub fn safe_kappa(g: f32) -> f32 {
    if g > 1.0 && g.is_finite() {
        1.0 / g
    } else {
        1.0
    }
}

/// The Lipschitz guard as a scene transformation: L ← max(L, bound), where the bound is
/// [`value_net_lipschitz_bound`] for a value network and `margin` × [`sampled_lipschitz`] (`n`
/// samples) for an analytic field.
pub fn with_measured_lipschitz(scene: &Scene, n: usize, margin: f32) -> Scene {
    let bound = match &scene.value {
        ValueField::Net(net) => value_net_lipschitz_bound(net),
        ValueField::Analytic(_) => margin * sampled_lipschitz(scene, n),
    };
    let mut s = scene.clone();
    if bound.is_finite() {
        s.lipschitz = s.lipschitz.max(bound);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `W x`, or `Wᵀ x` with `transpose`, in f64 (summed in ascending order).
    fn product(layer: &Dense, x: &[f64], transpose: bool) -> Vec<f64> {
        let (rows, cols) = if transpose {
            (layer.inputs, layer.outputs)
        } else {
            (layer.outputs, layer.inputs)
        };
        let w = |r: usize, c: usize| {
            let (o, i) = if transpose { (c, r) } else { (r, c) };
            f64::from(layer.weight[o * layer.inputs + i])
        };
        (0..rows)
            .map(|r| (0..cols).map(|c| w(r, c) * x[c]).sum())
            .collect()
    }

    #[test]
    fn spectral_norm_bound_is_an_upper_bound_and_tight() {
        let mut d = Dense::zeros(3, 2);
        d.weight = vec![3.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let b = spectral_norm_bound(&d);
        assert!((3.0..3.0 * 1.02).contains(&b), "{b}");
        // A rank-one matrix u vᵀ has norm |u||v|.
        d.weight = vec![1.0, 2.0, 2.0, 2.0, 4.0, 4.0];
        let want = 5f64.sqrt() * 3.0;
        let b = spectral_norm_bound(&d);
        assert!(b >= want && b <= want * 1.01, "{b} vs {want}");
        // Random layers: never below a power-iteration estimate (a lower bound).
        let net = ValueNet::init(
            ValueNetSpec {
                fourier: 0,
                width: 24,
                blocks: 1,
                omega0: 30.0,
            },
            3,
        )
        .unwrap();
        let a = &net.blocks[0].a;
        let mut v = vec![1.0f64; a.inputs];
        let mut est = 0.0;
        for _ in 0..200 {
            let u = product(a, &v, false);
            let w = product(a, &u, true);
            let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            est = n.sqrt();
            v = w.into_iter().map(|x| x / n).collect();
        }
        let b = spectral_norm_bound(a);
        assert!(
            b >= est * (1.0 - 1e-6) && b <= est * 1.05,
            "bound {b}, power iteration {est}"
        );
    }
}
