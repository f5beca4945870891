//! The peak kernel's body: independent chains of fused multiply-adds, straight-line, in any
//! [`Dialect`] (the device's measured FMA rate, `gpu::peak`; CUDA writes the same body).
//!
//! More chains give the scheduler more independent work to hide the FMA latency (4 cycles, 2 to
//! 3 ports on a CPU core, so at least 8–12 chains; more on a GPU's wide issue), but on a CPU each
//! chain holds a vector register: 16 chains and their two operands spill on AVX2's 16 registers
//! (lavapipe measured 25 GFLOP/s on the 2-core family-25 EPYC with 16 chains, 106–109 with 8, where
//! the family-26 AVX-512 Xeon's 32 registers reached 125–168 with 16). So the peak is the best of
//! [`PEAK_CHAIN_COUNTS`], each unrolled to the same [`PEAK_FMAS`] per invocation (a loop costs
//! lavapipe a masked blend per assignment: a looped kernel reached 15 GFLOP/s where this one
//! reaches 60 on one core).

use std::fmt::Write as _;

use super::dialect::{Dialect, Ty};

/// The chain counts the peak is measured with; the fastest counts.
pub const PEAK_CHAIN_COUNTS: [usize; 2] = [16, 8];

/// FMAs per invocation, whatever the chain count (`chains × steps`).
pub const PEAK_FMAS: usize = 1024;

/// Floating-point operations of one invocation of the peak kernel (an FMA is two).
pub const PEAK_FLOPS_PER_INVOCATION: u64 = 2 * PEAK_FMAS as u64;

/// `fn peak_chains(x, b, c)`: `chains` chains `a ← fma(a, b, c)` of `PEAK_FMAS / chains` steps
/// each, started at `x + chain`, summed at the end so that none is dead code.
pub(crate) fn peak_chains(d: &dyn Dialect, chains: usize) -> String {
    let steps = PEAK_FMAS / chains;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// {chains} independent chains of {steps} fused multiply-adds.\n{}",
        d.fn_open(
            "peak_chains",
            &[("x", Ty::F32), ("b", Ty::F32), ("c", Ty::F32)],
            Ty::F32
        )
    );
    for c in 0..chains {
        let start = format!("x + {}", d.float(&format!("{c}.0")));
        let _ = writeln!(s, "    {}", d.let_(&format!("a{c}_0"), &start));
    }
    for k in 0..steps {
        for c in 0..chains {
            let prev = format!("a{c}_{k}");
            let _ = writeln!(
                s,
                "    {}",
                d.let_(&format!("a{c}_{}", k + 1), &d.fma(&prev, "b", "c"))
            );
        }
    }
    let sum: Vec<String> = (0..chains).map(|c| format!("a{c}_{steps}")).collect();
    let _ = writeln!(s, "    return {};\n}}\n", sum.join(" + "));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::codegen::{peak_wgsl, validate_wgsl};

    /// Each peak module is valid WGSL, and its body is exactly the FMAs it is counted as.
    #[test]
    fn the_peak_kernel_validates_and_counts_its_fmas() {
        for chains in PEAK_CHAIN_COUNTS {
            assert_eq!(PEAK_FMAS % chains, 0);
            let src = peak_wgsl(chains);
            validate_wgsl(&src, "the peak kernel").unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(src.matches("fma(").count(), PEAK_FMAS);
            assert_eq!(
                PEAK_FLOPS_PER_INVOCATION,
                2 * src.matches("fma(").count() as u64
            );
            assert_eq!(src.matches(&format!("a{}_0", chains - 1)).count(), 2);
            assert!(!src.contains(&format!("a{chains}_0")));
        }
    }
}
