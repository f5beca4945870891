//! The peak kernel's body: independent chains of fused multiply-adds, straight-line, in any
//! [`Dialect`] (the device's measured FMA rate, `gpu::peak`; CUDA writes the same body).
//!
//! `PEAK_CHAINS` chains give the scheduler independent work to hide the FMA latency (4 cycles,
//! 2 to 3 ports on a CPU core, so at least 8–12 chains; more on a GPU's wide issue); they are
//! unrolled `PEAK_STEPS` deep because a loop costs lavapipe a masked blend per assignment
//! (measured: a looped kernel reached 15 GFLOP/s where this one reaches 60 on one core).

use std::fmt::Write as _;

use super::dialect::{Dialect, Ty};

/// Independent FMA chains per invocation.
pub const PEAK_CHAINS: usize = 16;

/// FMAs per chain.
pub const PEAK_STEPS: usize = 64;

/// Floating-point operations of one invocation of the peak kernel (an FMA is two).
pub const PEAK_FLOPS_PER_INVOCATION: u64 = 2 * (PEAK_CHAINS * PEAK_STEPS) as u64;

/// `fn peak_chains(x, b, c)`: [`PEAK_CHAINS`] chains `a ← fma(a, b, c)` of [`PEAK_STEPS`]
/// steps each, started at `x + chain`, summed at the end so that none is dead code.
pub(crate) fn peak_chains(d: &dyn Dialect) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// {PEAK_CHAINS} independent chains of {PEAK_STEPS} fused multiply-adds.\n{}",
        d.fn_open(
            "peak_chains",
            &[("x", Ty::F32), ("b", Ty::F32), ("c", Ty::F32)],
            Ty::F32
        )
    );
    for c in 0..PEAK_CHAINS {
        let start = format!("x + {}", d.float(&format!("{c}.0")));
        let _ = writeln!(s, "    {}", d.let_(&format!("a{c}_0"), &start));
    }
    for k in 0..PEAK_STEPS {
        for c in 0..PEAK_CHAINS {
            let prev = format!("a{c}_{k}");
            let _ = writeln!(
                s,
                "    {}",
                d.let_(&format!("a{c}_{}", k + 1), &d.fma(&prev, "b", "c"))
            );
        }
    }
    let sum: Vec<String> = (0..PEAK_CHAINS)
        .map(|c| format!("a{c}_{PEAK_STEPS}"))
        .collect();
    let _ = writeln!(s, "    return {};\n}}\n", sum.join(" + "));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::codegen::{peak_wgsl, validate_wgsl};

    /// The peak module is valid WGSL, and its body is exactly the FMAs it is counted as.
    #[test]
    fn the_peak_kernel_validates_and_counts_its_fmas() {
        let src = peak_wgsl();
        validate_wgsl(&src, "the peak kernel").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(src.matches("fma(").count(), PEAK_CHAINS * PEAK_STEPS);
        assert_eq!(
            PEAK_FLOPS_PER_INVOCATION,
            2 * src.matches("fma(").count() as u64
        );
    }
}
