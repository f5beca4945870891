// sine.wgsl — the sine and cosine of the generated value networks, part of every march module
// (after common.wgsl, before the generated scene code), and tested on its own against f64
// (`crates/nif-render/tests/gpu_sine.rs`).
//
// The value network's sine and the Fourier features' sine and cosine: the CPU's own polynomial
// (`nif_kernels::simd::sin`: reduction by multiples of π in three Cody–Waite parts, SLEEF's
// `sinf_u35` odd polynomial of degree 9, the sign from the multiple's parity), so lavapipe and
// the CPU compute the same sines up to the rounding of the multiple (`round(x / π)` here, a fused
// multiply-add there). Branch-free: the CPU sends arguments beyond 8192 to libm, but with every
// reduction step a fused multiply-add the reduction stays accurate while the multiple is exact
// in f32 (|x| < 2²³), and llvmpipe's own `sin` is no better there; a branch per sine costs more
// than the polynomial saves (BENCHMARKS.md, "Step 7 — WGSL").
const NIF_INV_PI: f32 = 0.31830987;
const NIF_PI_A: f32 = 3.140625;
const NIF_PI_B: f32 = 9.675026e-4;
const NIF_PI_C: f32 = 1.509958e-7;
const NIF_HALF_PI_A: f32 = 1.5703125;
const NIF_HALF_PI_B: f32 = 4.837513e-4;
const NIF_HALF_PI_C: f32 = 7.54979e-8;

// sin r for |r| ≤ π/2 (a little beyond keeps the error bound).
fn nif_sin_poly(r: f32) -> f32 {
    let s = r * r;
    let u = fma(fma(fma(2.608316e-6, s, -1.981069e-4), s, 8.333079e-3), s, -1.666666e-1);
    return fma(r * s, u, r);
}

fn nif_sin(x: f32) -> f32 {
    let k = round(x * NIF_INV_PI);
    var r = fma(-k, NIF_PI_A, x);
    r = fma(-k, NIF_PI_B, r);
    r = fma(-k, NIF_PI_C, r);
    let v = nif_sin_poly(r);
    // sin x = (−1)^k sin(x − kπ).
    return select(v, -v, (i32(k) & 1) != 0);
}

// cos x = sin(x − qπ/2) · (−1)^((q + 1)/2) for the odd q nearest 2x/π.
fn nif_cos(x: f32) -> f32 {
    let q = fma(2.0, round(fma(x, NIF_INV_PI, -0.5)), 1.0);
    var r = fma(-q, NIF_HALF_PI_A, x);
    r = fma(-q, NIF_HALF_PI_B, r);
    r = fma(-q, NIF_HALF_PI_C, r);
    let v = nif_sin_poly(r);
    return select(-v, v, (i32(q) & 2) != 0);
}
