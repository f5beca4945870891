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
//! `unsafe` (the vector intrinsics of each instruction set, and matrixmultiply's `sgemm`, which
//! takes raw pointers) is confined to one private module, `arch`, behind safe types and
//! functions; everything else is safe Rust, and the crate rebuilds only when a kernel changes.
//!
//! # Example
//! A dense layer `y = b + W·x` over four points stored feature-major (`features × points`):
//!
//! ```
//! use nif_kernels::gemm::{Mat, MatMut, dense};
//!
//! let w = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]; // 2 outputs × 3 inputs, row-major
//! let b = [0.5, -0.5];
//! let x = [1.0, 0.0, 0.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]; // 3 features × 4 points
//! let mut y = [0.0; 8];
//! dense(Mat::rm(&w, 2, 3), &b, Mat::rm(&x, 3, 4), MatMut::rm(&mut y, 2, 4));
//! assert_eq!(y, [1.5, 2.5, 3.5, 5.5, 3.5, 4.5, 5.5, 13.5]);
//! ```

mod arch;
pub mod gemm;
pub mod peak;
pub mod simd;
