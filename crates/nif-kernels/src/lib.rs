//! `nif-kernels`: the CPU's numeric kernels, written once for inference (`nif-core`'s networks,
//! hence the CPU renderer) and training (`nif-train`): matrix products with a register-tiled
//! fused multiply-add kernel ([`gemm`]), a vectorised sine/cosine and the element-wise loops
//! between the products ([`simd`]), and a short fused multiply-add loop that measures what the
//! machine can do ([`peak`]).
//!
//! Every hot loop is compiled several times, for AVX-512, AVX2 + FMA and NEON (and SSE4.1 for the
//! element-wise loops) beside the portable baseline, and the variant is picked at run time by
//! `multiversion`: the crates above build for baseline x86-64 and still run at the CPU's width.
//! Every variant returns the same bits: sums run in one fixed order with `f32::mul_add` (a fused
//! multiply-add in hardware where there is one, the correctly rounded `fmaf` of libm elsewhere), and
//! nothing else is left for the compiler to contract.
//!
//! # Why a crate of its own
//! `nif-train` sits above `nif-core`, and both need the same kernels; `nif-core` is the crate every
//! other one (and every user of the file format) depends on, and has no `unsafe` at all. Here the
//! one `unsafe` call (matrixmultiply's `sgemm`, which takes raw pointers) is confined to one
//! module, `sgemm`, behind a safe, bounds-checked function; everything else is safe Rust, and the
//! crate rebuilds only when a kernel changes.

pub mod gemm;
pub mod peak;
mod sgemm;
pub mod simd;
