//! Element-wise kernels of inference and training: a fast vectorisable sine/cosine, the Fourier
//! features, the activations and the small loops between the matrix products, each compiled for
//! the CPU's SIMD extensions (AVX-512, AVX2, SSE4.1, NEON) and picked at run time
//! (`multiversion`; its `"simd"` preset stops at AVX2, and 16 lanes halve the sine's cost).
//!
//! Why a hand-written sine: a training step evaluates sin and cos of every pre-activation, and a
//! query of the value network a sine of every hidden feature, which for the small networks nif
//! trains is as many transcendental calls as there are multiply-adds per weight row. `f32::sin`
//! calls libm one element at a time (~7–10 ns per sin + cos pair here); the polynomial below runs
//! in SIMD lanes at under 1 ns per pair. The element-wise kernels contain no fused multiply-adds
//! the compiler could form on its own (Rust never contracts `a * b + c`), so every dispatched
//! variant returns the same bits, and an element's result never depends on its neighbours in
//! the slice (a slice holding a huge argument takes the exact path, which gives the others the
//! same bits).

use multiversion::multiversion;

/// Beyond this magnitude the three-part Cody–Waite reduction loses accuracy; such arguments (a
/// diverging network) are recomputed with `f32::sin_cos`.
pub(crate) const REDUCTION_LIMIT: f32 = 8192.0;

/// `(sin x, cos x)` for |x| ≤ `REDUCTION_LIMIT`: reduction by multiples of π/2 (round-to-nearest
/// through the 1.5·2²³ trick, which also leaves the quadrant in the low mantissa bits), then the
/// Cephes minimax polynomials on [−π/4, π/4]. Error ≤ 2 ulp of the result (absolute ≤ 1e-7),
/// tested against f64 below. Branch-free, so loops over it vectorise.
#[inline(always)]
pub fn sincos(x: f32) -> (f32, f32) {
    const MAGIC: f32 = 12_582_912.0;
    // π/2 = P1 + P2 + P3, P1 and P2 with few enough mantissa bits that k·P1 and k·P2 are exact.
    const P1: f32 = 1.570_312_5;
    const P2: f32 = 4.837_513e-4;
    const P3: f32 = 7.549_79e-8;
    let y = x * std::f32::consts::FRAC_2_PI + MAGIC;
    let k = y - MAGIC;
    let q = y.to_bits();
    let r = ((x - k * P1) - k * P2) - k * P3;
    let r2 = r * r;
    let s = r + r * r2 * (-1.666_665_5e-1 + r2 * (8.332_161e-3 + r2 * -1.951_529_6e-4));
    let c =
        1.0 - 0.5 * r2 + r2 * r2 * (4.166_664_6e-2 + r2 * (-1.388_731_6e-3 + r2 * 2.443_315_7e-5));
    let (s, c) = if q & 1 != 0 { (c, s) } else { (s, c) };
    let s = if q & 2 != 0 { -s } else { s };
    let c = if q.wrapping_add(1) & 2 != 0 { -c } else { c };
    (s, c)
}

/// `sin x` for |x| ≤ `REDUCTION_LIMIT`, the inference layers' sine: reduction by multiples of
/// π (the 1.5·2²³ trick again, the parity of the multiple in the low mantissa bit), then one odd
/// polynomial of degree 9 on [−π/2, π/2] (SLEEF's `sinf_u35` coefficients) and the sign from the
/// parity. Error ≤ 1.01 ulp of the result (absolute ≤ 1.2e-7), tested against f64 below.
///
/// Why not `sincos(x).0`: the quadrant reduction needs both polynomials and three selects for
/// a sine alone; this is 13 operations where that is about 30, and a sine per hidden feature
/// is, for the narrow networks nif trains, as much work as the feature's multiply-adds. Every
/// step is an explicit `mul_add` (one rounding each, in every SIMD variant).
#[inline(always)]
pub fn sin(x: f32) -> f32 {
    let y = x.mul_add(std::f32::consts::FRAC_1_PI, SIN_MAGIC);
    let k = y - SIN_MAGIC;
    let r = (-k).mul_add(SIN_PI[0], x);
    let r = (-k).mul_add(SIN_PI[1], r);
    let r = (-k).mul_add(SIN_PI[2], r);
    let s = r * r;
    let u = SIN_POLY[0]
        .mul_add(s, SIN_POLY[1])
        .mul_add(s, SIN_POLY[2])
        .mul_add(s, SIN_POLY[3]);
    let v = (r * s).mul_add(u, r);
    // sin(x) = (−1)^k sin(x − kπ): the parity of k is the low bit of y's mantissa.
    f32::from_bits(v.to_bits() ^ (y.to_bits() << 31))
}

/// [`sin`]'s rounding constant, 1.5·2²³: `x/π + MAGIC` rounds `x/π` to an integer.
pub(crate) const SIN_MAGIC: f32 = 12_582_912.0;
/// π = P1 + P2 + P3, P1 and P2 with few enough mantissa bits that k·P1 and k·P2 are exact.
pub(crate) const SIN_PI: [f32; 3] = [3.140_625, 9.675_026e-4, 1.509_958e-7];
/// [`sin`]'s odd polynomial in r² (SLEEF's `sinf_u35`), highest degree first.
pub(crate) const SIN_POLY: [f32; 4] = [2.608_316e-6, -1.981_069e-4, 8.333_079e-3, -1.666_666e-1];

/// `z ← sin z`, `cos_out ← cos z`, element by element.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn sincos_in_place(z: &mut [f32], cos_out: &mut [f32]) {
    let cos_out = &mut cos_out[..z.len()];
    if any_large(z) {
        return sincos_exact(z, cos_out);
    }
    for (v, c) in z.iter_mut().zip(cos_out.iter_mut()) {
        let (s, co) = sincos(*v);
        *v = s;
        *c = co;
    }
}

/// Whether any element is beyond [`REDUCTION_LIMIT`] or NaN (NaN is "large" too: it takes the
/// exact path and stays NaN).
#[inline(always)]
fn any_large(z: &[f32]) -> bool {
    z.iter().fold(false, |acc, v| {
        acc | (v.abs() > REDUCTION_LIMIT) | v.is_nan()
    })
}

/// `sin x` through [`sin`], or libm's beyond [`REDUCTION_LIMIT`].
#[inline(always)]
fn sin_exact(x: f32) -> f32 {
    if x.abs() <= REDUCTION_LIMIT {
        sin(x)
    } else {
        x.sin()
    }
}

/// `z ← sin z`, element by element: the value network's sine layers.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn sin_in_place(z: &mut [f32]) {
    if any_large(z) {
        return sin_slow(z);
    }
    for v in z {
        *v = sin(*v);
    }
}

/// The slow path of [`sin_in_place`].
#[cold]
fn sin_slow(z: &mut [f32]) {
    for v in z {
        *v = sin_exact(*v);
    }
}

/// `h ← ½ (h + sin z)`, element by element: the merge of a residual block, its sine folded in.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn sin_half_sum(h: &mut [f32], z: &[f32]) {
    let z = &z[..h.len()];
    if any_large(z) {
        return sin_half_sum_slow(h, z);
    }
    for (v, &x) in h.iter_mut().zip(z) {
        *v = 0.5 * (*v + sin(x));
    }
}

/// The slow path of [`sin_half_sum`].
#[cold]
fn sin_half_sum_slow(h: &mut [f32], z: &[f32]) {
    for (v, &x) in h.iter_mut().zip(z) {
        *v = 0.5 * (*v + sin_exact(x));
    }
}

/// The Fourier features of one coordinate at `x.len()` points: for level `k < levels`,
/// `out[k·ld + j] = scale · sin(2^k · a_j)` and `out[(levels + k)·ld + j] = scale · cos(2^k · a_j)`,
/// with `a_j = base · x_j`.
///
/// One sine and cosine per point, then the double-angle recurrence `s ← 2sc`,
/// `c ← (c − s)(c + s)`: 5 operations a level instead of a sine and a cosine of `2^k·base·x`.
/// Its error against the exact `sin(2^k π x)` is the same order as that of the direct form in
/// `f32`, whose argument `2^k π x` is itself rounded (measured over [−1, 1] for L = 10: at
/// k = 9 max 1.3e-4 against 1.1e-4, RMS 2.7e-5 against 2.5e-5; `nif-core`'s encoding test pins
/// it); `c ← 1 − 2s²` would be 7× worse.
///
/// # Panics
/// If `ld < x.len()` or `out` holds fewer than `2·levels` rows of `ld`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn fourier_features(
    x: &[f32],
    base: f32,
    levels: usize,
    scale: f32,
    out: &mut [f32],
    ld: usize,
) {
    let n = x.len();
    assert!(ld >= n, "row stride {ld} below {n} points");
    assert!(out.len() >= 2 * levels * ld, "{levels} levels of {ld}");
    // Blocks of points small enough that a block's levels stay in L1 (a pass per level over a
    // whole 256-point chunk spilled to L2: a third of the demo network's time).
    const BLOCK: usize = 64;
    for (jb, xs) in x.chunks(BLOCK).enumerate() {
        let (j0, nb) = (jb * BLOCK, xs.len());
        let (mut s, mut c) = ([0.0f32; BLOCK], [0.0f32; BLOCK]);
        for (sv, &v) in s.iter_mut().zip(xs) {
            *sv = base * v;
        }
        sincos_in_place(&mut s[..nb], &mut c[..nb]);
        for k in 0..levels {
            for (o, &v) in out[k * ld + j0..][..nb].iter_mut().zip(&s[..nb]) {
                *o = scale * v;
            }
            for (o, &v) in out[(levels + k) * ld + j0..][..nb].iter_mut().zip(&c[..nb]) {
                *o = scale * v;
            }
            for (sv, cv) in s[..nb].iter_mut().zip(&mut c[..nb]) {
                (*sv, *cv) = (2.0 * *sv * *cv, (*cv - *sv) * (*cv + *sv));
            }
        }
    }
}

/// The slow path of [`sincos_in_place`] for slices holding a huge or non-finite argument.
#[cold]
fn sincos_exact(z: &mut [f32], cos_out: &mut [f32]) {
    for (v, c) in z.iter_mut().zip(cos_out.iter_mut()) {
        let (s, co) = if v.abs() <= REDUCTION_LIMIT {
            sincos(*v)
        } else {
            v.sin_cos()
        };
        *v = s;
        *c = co;
    }
}

/// `out = scale · a ⊙ b`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn mul_into(out: &mut [f32], a: &[f32], b: &[f32], scale: f32) {
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = scale * x * y;
    }
}

/// `a ← a ⊙ b`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn mul_in_place(a: &mut [f32], b: &[f32]) {
    for (x, &y) in a.iter_mut().zip(b) {
        *x *= y;
    }
}

/// `out = ½ (h + u)`: the merge of a residual block.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn half_sum(out: &mut [f32], h: &[f32], u: &[f32]) {
    for ((o, &x), &y) in out.iter_mut().zip(h).zip(u) {
        *o = 0.5 * (x + y);
    }
}

/// `z ← max(z, 0)`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn relu_in_place(z: &mut [f32]) {
    for v in z {
        *v = v.max(0.0);
    }
}

/// `g ← g` where the layer's ReLU output `h` is positive, 0 elsewhere (ReLU's derivative, taken
/// as 0 at the kink).
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn relu_backward(g: &mut [f32], h: &[f32]) {
    for (x, &y) in g.iter_mut().zip(h) {
        *x = if y > 0.0 { *x } else { 0.0 };
    }
}

/// `out[r] = Σ_j m[r·n + j]` for each of the `out.len()` rows of a row-major `rows × n` matrix,
/// summed in eight interleaved lanes (a fixed order, so the result does not depend on the CPU).
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn row_sums(m: &[f32], n: usize, out: &mut [f32]) {
    for (r, o) in out.iter_mut().enumerate() {
        let row = &m[r * n..(r + 1) * n];
        let mut acc = [0.0f32; 8];
        let mut it = row.chunks_exact(8);
        for c in &mut it {
            for (a, &v) in acc.iter_mut().zip(c) {
                *a += v;
            }
        }
        let mut s =
            ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        for &v in it.remainder() {
            s += v;
        }
        *o = s;
    }
}

/// `acc ← acc + x`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
pub fn add_assign(acc: &mut [f32], x: &[f32]) {
    for (a, &v) in acc.iter_mut().zip(x) {
        *a += v;
    }
}

/// Adam's update of every parameter (Keras' form; see `train::adam_step`), with
/// `one_minus_b1 = 1 − β1`, `one_minus_b2 = 1 − β2` and the bias-corrected rate `alpha`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+sse4.1",
    "aarch64+neon"
))]
#[expect(
    clippy::too_many_arguments,
    reason = "a flat kernel over four parallel slices"
)]
pub fn adam(
    theta: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &[f32],
    one_minus_b1: f32,
    one_minus_b2: f32,
    epsilon: f32,
    alpha: f32,
) {
    for (((p, m), v), &g) in theta.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
        *m += (g - *m) * one_minus_b1;
        *v += (g * g - *v) * one_minus_b2;
        *p -= (*m * alpha) / (v.sqrt() + epsilon);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense sweep of the range pre-activations live in, plus the reduction's edges (the
    /// multiples of `edge_step`), either side.
    fn sweep(edge_step: f32) -> Vec<f32> {
        let mut xs = Vec::new();
        let mut x = -REDUCTION_LIMIT;
        while x <= REDUCTION_LIMIT {
            xs.push(x);
            x += 0.000_731 * (1.0 + x.abs());
        }
        for k in -40..=40 {
            let edge = k as f32 * edge_step;
            xs.extend([
                edge,
                f32::from_bits(edge.to_bits() + 1),
                -edge,
                1e-30,
                0.0,
                -0.0,
            ]);
        }
        xs
    }

    #[test]
    fn sincos_matches_f64_within_two_ulp() {
        let mut worst_abs = 0.0f64;
        let mut worst_ulp = 0i64;
        let xs = sweep(std::f32::consts::FRAC_PI_4);
        for &x in &xs {
            let (s, c) = sincos(x);
            let (es, ec) = (f64::from(x).sin(), f64::from(x).cos());
            for (got, want) in [(s, es), (c, ec)] {
                let err = (f64::from(got) - want).abs();
                worst_abs = worst_abs.max(err);
                // ulps of the correctly rounded result, where the result is not tiny
                if want.abs() > 1e-3 {
                    let ulp = f64::from(f32::EPSILON) * want.abs();
                    worst_ulp = worst_ulp.max((err / ulp).ceil() as i64);
                }
            }
        }
        assert!(worst_abs < 1.2e-7, "absolute error {worst_abs:e}");
        assert!(worst_ulp <= 2, "{worst_ulp} ulp");
    }

    #[test]
    fn sin_matches_f64_within_an_ulp_and_the_slice_kernels_agree() {
        let xs = sweep(std::f32::consts::FRAC_PI_2);
        let (mut worst_abs, mut worst_ulp) = (0.0f64, 0.0f64);
        for &x in &xs {
            let want = f64::from(x).sin();
            let err = (f64::from(sin(x)) - want).abs();
            worst_abs = worst_abs.max(err);
            if want.abs() > 1e-3 {
                worst_ulp = worst_ulp.max(err / (f64::from(f32::EPSILON) * want.abs()));
            }
        }
        assert!(worst_abs < 1.2e-7, "absolute error {worst_abs:e}");
        assert!(worst_ulp <= 1.01, "{worst_ulp} ulp");
        // The slice kernels: the scalar's bits, and libm's sine beyond the reduction's range.
        let mut z: Vec<f32> = (0..203).map(|i| (i as f32 - 100.0) * 0.37).collect();
        let h: Vec<f32> = z.iter().map(|v| v * 0.1).collect();
        let mut merged = h.clone();
        sin_half_sum(&mut merged, &z);
        let want: Vec<f32> = z.iter().map(|&v| sin(v)).collect();
        sin_in_place(&mut z);
        for i in 0..z.len() {
            assert_eq!(z[i].to_bits(), want[i].to_bits(), "{i}");
            assert_eq!(
                merged[i].to_bits(),
                (0.5 * (h[i] + want[i])).to_bits(),
                "{i}"
            );
        }
        let mut z = vec![1.0, 1e6, f32::NAN, 0.5];
        sin_in_place(&mut z);
        assert_eq!((z[0], z[1], z[3]), (sin(1.0), 1e6f32.sin(), sin(0.5)));
        assert!(z[2].is_nan());
    }

    #[test]
    fn fourier_features_follow_the_recurrence_in_every_lane() {
        let x: Vec<f32> = (0..37).map(|i| i as f32 * 0.05 - 0.9).collect();
        let (levels, ld) = (10, 40);
        let mut out = vec![0.0; 2 * levels * ld];
        fourier_features(&x, std::f32::consts::PI, levels, 30.0, &mut out, ld);
        for (j, &xj) in x.iter().enumerate() {
            let (mut s, mut c) = sincos(std::f32::consts::PI * xj);
            for k in 0..levels {
                assert_eq!(out[k * ld + j].to_bits(), (30.0 * s).to_bits(), "{j} {k}");
                assert_eq!(out[(levels + k) * ld + j].to_bits(), (30.0 * c).to_bits());
                (s, c) = (2.0 * s * c, (c - s) * (c + s));
            }
        }
    }

    #[test]
    fn slice_kernel_agrees_with_scalar_and_handles_huge_and_nan() {
        let mut z: Vec<f32> = (0..203).map(|i| (i as f32 - 100.0) * 0.37).collect();
        let want: Vec<(f32, f32)> = z.iter().map(|&v| sincos(v)).collect();
        let mut c = vec![0.0; z.len()];
        sincos_in_place(&mut z, &mut c);
        for (i, &(s, co)) in want.iter().enumerate() {
            assert_eq!(
                (z[i].to_bits(), c[i].to_bits()),
                (s.to_bits(), co.to_bits()),
                "{i}"
            );
        }
        let mut z = vec![1.0, 1e6, f32::NAN, -3e9, 0.5];
        let orig = z.clone();
        let mut c = vec![0.0; 5];
        sincos_in_place(&mut z, &mut c);
        assert!(z[2].is_nan() && c[2].is_nan());
        for i in [0, 1, 3, 4] {
            let (es, ec) = f64::from(orig[i]).sin_cos();
            let (es2, ec2) = orig[i].sin_cos();
            // huge arguments: libm's answer (f32 reduction differs from f64's beyond 2^24)
            assert!((f64::from(z[i]) - es).abs() < 1e-6 || z[i] == es2, "{i}");
            assert!((f64::from(c[i]) - ec).abs() < 1e-6 || c[i] == ec2, "{i}");
        }
    }

    #[test]
    fn row_sums_match_f64() {
        let n = 37;
        let m: Vec<f32> = (0..3 * n)
            .map(|i| ((i * 7919) % 101) as f32 * 0.01 - 0.5)
            .collect();
        let mut out = [0.0; 3];
        row_sums(&m, n, &mut out);
        for r in 0..3 {
            let want: f64 = m[r * n..(r + 1) * n].iter().map(|&v| f64::from(v)).sum();
            assert!((f64::from(out[r]) - want).abs() < 1e-5);
        }
    }
}
