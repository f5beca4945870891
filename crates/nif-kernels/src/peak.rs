//! What the CPU can do: a tight loop of independent fused multiply-adds at the widest vectors the
//! CPU has (the variant [`crate::gemm`]'s kernels run in), the reference a benchmark divides its
//! achieved GFLOP/s by.
//!
//! Twelve independent accumulators hide the FMA latency (4 cycles, two units on current x86 cores:
//! eight chains keep both busy) and fit in the registers of every variant: 12 zmm of AVX-512,
//! 12 ymm of AVX2, 12 q registers of NEON.

use multiversion::multiversion;
use multiversion::target::match_target;

/// Accumulator vectors of the loop.
const CHAINS: usize = 12;

/// Runs `iters` rounds of `CHAINS` vector fused multiply-adds; returns the floating-point
/// operations done (two per lane per multiply-add) and a value the caller must consume (so the
/// loop is not optimised away).
pub fn fma_burst(iters: u64) -> (u64, f32) {
    let (lanes, sink) = burst(iters);
    (2 * iters * (CHAINS * lanes) as u64, sink)
}

/// The loop at the CPU's widest vectors: returns the lanes per vector and the sink.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "aarch64+neon"
))]
fn burst(iters: u64) -> (usize, f32) {
    match_target! {
        "x86_64+avx512f" => (16, chains::<{ CHAINS * 16 }>(iters)),
        "x86_64+avx2" => (8, chains::<{ CHAINS * 8 }>(iters)),
        "aarch64+neon" => (4, chains::<{ CHAINS * 4 }>(iters)),
        _ => (4, chains::<{ CHAINS * 4 }>(iters)),
    }
}

/// `N` independent multiply-add chains, `iters` rounds each.
#[inline(always)]
fn chains<const N: usize>(iters: u64) -> f32 {
    let mut acc: [f32; N] = std::array::from_fn(|i| i as f32 * 1e-3);
    // a·x + b with a just below 1 converges to b / (1 − a): no overflow, no denormals
    let a = std::hint::black_box(0.999_999f32);
    let b = std::hint::black_box(1e-6f32);
    for _ in 0..iters {
        for v in &mut acc {
            *v = v.mul_add(a, b);
        }
    }
    acc.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_its_flops_and_stays_finite() {
        let (flops, sink) = fma_burst(1000);
        assert!(sink.is_finite());
        assert_eq!(flops % (2 * 1000 * CHAINS as u64), 0);
        assert!(flops >= 2 * 1000 * 4 * CHAINS as u64);
    }
}
