//! The crate's `unsafe`, in one place: vectors of each instruction set behind one safe trait
//! ([`Simd`]), and the safe front to matrixmultiply's `sgemm` ([`sgemm`]).
//!
//! Why explicit vectors: the panel kernel's register tile (8 rows × 32 points with AVX-512) must
//! stay in registers, and LLVM's SLP vectoriser, given plain arrays of `f32`, vectorised some
//! instantiations of it and left others scalar depending on what else the function held
//! (measured: 32 of 216 expected zmm multiply-adds in one build). With the vector types of
//! `core::arch` the tile is vectors by construction.
//!
//! Soundness: an intrinsic may only run on a CPU that has its instruction set. A value of
//! [`Avx512`] or [`Avx2`] exists only where run-time detection found the set (their `detect`
//! is the only constructor), so every method that receives one may call the set's intrinsics;
//! loads and stores check the slice's length first. The methods are `#[inline(always)]` and
//! meant to be inlined into a function compiled for the set (the `multiversion` clones of
//! `gemm`), where the intrinsics become single instructions.
#![allow(
    unsafe_code,
    reason = "intrinsics behind a detected-CPU token and one raw-pointer call, each checked here"
)]

use crate::gemm::{Mat, MatMut};

/// An instruction set's `f32` vectors, as a value proving the CPU has the set.
pub(crate) trait Simd: Copy {
    /// One vector.
    type V: Copy;
    /// Lanes per vector.
    const LANES: usize;
    /// Every lane `v`.
    fn splat(self, v: f32) -> Self::V;
    /// The first [`Self::LANES`] elements of `s`.
    ///
    /// # Panics
    /// If `s` is shorter.
    fn load(self, s: &[f32]) -> Self::V;
    /// Writes the lanes to the first [`Self::LANES`] elements of `s`.
    ///
    /// # Panics
    /// If `s` is shorter.
    fn store(self, v: Self::V, s: &mut [f32]);
    /// `a · b + c` per lane, rounded once (as `f32::mul_add`).
    fn mul_add(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;

    /// [`Self::LANES`] elements from `p` on.
    ///
    /// # Safety
    /// `p` must point to that many readable `f32`s.
    unsafe fn load_ptr(self, p: *const f32) -> Self::V;

    /// The inner loop of the panel kernel (`crate::gemm`): for `i` in `0..k`, ascending,
    /// `acc[r][v] ← w[r·w_rs + i] · x[i·x_rs + v·LANES ..] + acc[r][v]`, one fused multiply-add
    /// each: `R` rows of weights (row stride `w_rs`) against `k` rows of `x` (stride `x_rs`).
    ///
    /// Here rather than beside its caller so that the loop has no exit but its end: the reads of
    /// `w` and `x` are checked once, before it. (A bounds check per row in the loop left LLVM
    /// storing every accumulator to the stack at every step, a third of peak; reading the
    /// weights through slices kept a check per row and weight.)
    ///
    /// # Panics
    /// If `w` is shorter than `(R − 1)·w_rs + k` or `x` than `(k − 1)·x_rs + V·LANES`.
    #[inline(always)]
    fn fma_rows<const R: usize, const V: usize>(
        self,
        acc: &mut [[Self::V; V]; R],
        w: &[f32],
        w_rs: usize,
        k: usize,
        x: &[f32],
        x_rs: usize,
    ) {
        if k == 0 || R == 0 {
            return;
        }
        let fits = |rows: usize, rs: usize, last: usize, len: usize| {
            (rows - 1)
                .checked_mul(rs)
                .and_then(|e| e.checked_add(last))
                .is_some_and(|e| e <= len)
        };
        assert!(fits(R, w_rs, k, w.len()), "w too short");
        assert!(fits(k, x_rs, V * Self::LANES, x.len()), "x too short");
        let (wp, xp) = (w.as_ptr(), x.as_ptr());
        let mut a = *acc;
        for i in 0..k {
            let row = i * x_rs;
            let xv: [Self::V; V] = std::array::from_fn(|v| {
                // SAFETY: `row + v·LANES + LANES ≤ (k − 1)·x_rs + V·LANES ≤ x.len()` (checked
                // above), so the lanes read lie in `x`.
                unsafe { self.load_ptr(xp.add(row + v * Self::LANES)) }
            });
            for (r, ar) in a.iter_mut().enumerate() {
                // SAFETY: `r·w_rs + i < (R − 1)·w_rs + k ≤ w.len()` (checked above).
                let wv = self.splat(unsafe { wp.add(r * w_rs + i).read() });
                for (av, &xl) in ar.iter_mut().zip(&xv) {
                    *av = self.mul_add(wv, xl, *av);
                }
            }
        }
        *acc = a;
    }
}

/// One lane, plain `f32` (`f32::mul_add`: a fused multiply-add, or libm's correctly rounded
/// `fmaf` where the CPU lacks one): the tail of a tile, and the same bits as every vector lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scalar;

impl Simd for Scalar {
    type V = f32;
    const LANES: usize = 1;

    #[inline(always)]
    fn splat(self, v: f32) -> f32 {
        v
    }

    #[inline(always)]
    fn load(self, s: &[f32]) -> f32 {
        s[0]
    }

    #[inline(always)]
    fn store(self, v: f32, s: &mut [f32]) {
        s[0] = v;
    }

    #[inline(always)]
    fn mul_add(self, a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }

    #[inline(always)]
    unsafe fn load_ptr(self, p: *const f32) -> f32 {
        // SAFETY: the caller keeps `p` readable.
        unsafe { p.read_unaligned() }
    }
}

/// Four lanes in an array, each `f32::mul_add`: the portable variant (NEON, or any CPU without
/// AVX2), left to the compiler to vectorise.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Portable;

impl Simd for Portable {
    type V = [f32; 4];
    const LANES: usize = 4;

    #[inline(always)]
    fn splat(self, v: f32) -> [f32; 4] {
        [v; 4]
    }

    #[inline(always)]
    fn load(self, s: &[f32]) -> [f32; 4] {
        [s[0], s[1], s[2], s[3]]
    }

    #[inline(always)]
    fn store(self, v: [f32; 4], s: &mut [f32]) {
        s[..4].copy_from_slice(&v);
    }

    #[inline(always)]
    fn mul_add(self, a: [f32; 4], b: [f32; 4], c: [f32; 4]) -> [f32; 4] {
        std::array::from_fn(|l| a[l].mul_add(b[l], c[l]))
    }

    #[inline(always)]
    unsafe fn load_ptr(self, p: *const f32) -> [f32; 4] {
        // SAFETY: the caller keeps the 4 elements from `p` readable.
        unsafe { p.cast::<[f32; 4]>().read_unaligned() }
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::{
        __m256, __m512, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_set1_ps, _mm256_storeu_ps,
        _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_set1_ps, _mm512_storeu_ps,
    };

    use super::Simd;

    /// AVX-512F (with FMA): 16 lanes. Only [`Avx512::detect`] makes one.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx512(());

    impl Avx512 {
        /// The token, where the CPU has AVX-512F and FMA.
        #[inline]
        pub(crate) fn detect() -> Option<Self> {
            (std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("fma"))
            .then_some(Self(()))
        }
    }

    impl Simd for Avx512 {
        type V = __m512;
        const LANES: usize = 16;

        #[inline(always)]
        fn splat(self, v: f32) -> __m512 {
            // SAFETY: `self` exists only where the CPU has AVX-512F (`detect`).
            unsafe { _mm512_set1_ps(v) }
        }

        #[inline(always)]
        fn load(self, s: &[f32]) -> __m512 {
            assert!(s.len() >= 16, "a load of 16 lanes from {}", s.len());
            // SAFETY: AVX-512F is present (`detect`), and the 16 elements read lie in `s`.
            unsafe { _mm512_loadu_ps(s.as_ptr()) }
        }

        #[inline(always)]
        fn store(self, v: __m512, s: &mut [f32]) {
            assert!(s.len() >= 16, "a store of 16 lanes to {}", s.len());
            // SAFETY: AVX-512F is present, and the 16 elements written lie in `s`, borrowed
            // mutably.
            unsafe { _mm512_storeu_ps(s.as_mut_ptr(), v) }
        }

        #[inline(always)]
        fn mul_add(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            // SAFETY: AVX-512F is present (`detect`).
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }

        #[inline(always)]
        unsafe fn load_ptr(self, p: *const f32) -> __m512 {
            // SAFETY: AVX-512F is present, and the caller keeps 16 elements from `p` readable.
            unsafe { _mm512_loadu_ps(p) }
        }
    }

    /// AVX2 with FMA: 8 lanes. Only [`Avx2::detect`] makes one.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx2(());

    impl Avx2 {
        /// The token, where the CPU has AVX2 and FMA.
        #[inline]
        pub(crate) fn detect() -> Option<Self> {
            (std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma"))
            .then_some(Self(()))
        }
    }

    impl Simd for Avx2 {
        type V = __m256;
        const LANES: usize = 8;

        #[inline(always)]
        fn splat(self, v: f32) -> __m256 {
            // SAFETY: `self` exists only where the CPU has AVX2 (`detect`).
            unsafe { _mm256_set1_ps(v) }
        }

        #[inline(always)]
        fn load(self, s: &[f32]) -> __m256 {
            assert!(s.len() >= 8, "a load of 8 lanes from {}", s.len());
            // SAFETY: AVX is present (`detect`), and the 8 elements read lie in `s`.
            unsafe { _mm256_loadu_ps(s.as_ptr()) }
        }

        #[inline(always)]
        fn store(self, v: __m256, s: &mut [f32]) {
            assert!(s.len() >= 8, "a store of 8 lanes to {}", s.len());
            // SAFETY: AVX is present, and the 8 elements written lie in `s`, borrowed mutably.
            unsafe { _mm256_storeu_ps(s.as_mut_ptr(), v) }
        }

        #[inline(always)]
        fn mul_add(self, a: __m256, b: __m256, c: __m256) -> __m256 {
            // SAFETY: FMA is present (`detect`).
            unsafe { _mm256_fmadd_ps(a, b, c) }
        }

        #[inline(always)]
        unsafe fn load_ptr(self, p: *const f32) -> __m256 {
            // SAFETY: AVX is present, and the caller keeps 8 elements from `p` readable.
            unsafe { _mm256_loadu_ps(p) }
        }
    }
}

/// `c ← alpha · a · b + beta · c` by `matrixmultiply::sgemm`.
///
/// # Panics
/// If the shapes disagree or a view reaches past its slice (a bug of the caller).
pub(crate) fn sgemm(alpha: f32, a: Mat<'_>, b: Mat<'_>, beta: f32, c: MatMut<'_>) {
    assert!(
        a.cols == b.rows && a.rows == c.rows && b.cols == c.cols,
        "sgemm shapes"
    );
    assert!(
        a.fits() && b.fits() && c.fits(),
        "sgemm: a view out of bounds"
    );
    let stride = |s: usize| isize::try_from(s).expect("stride fits isize");
    // SAFETY: the asserts above keep every element index of A, B and C inside their slices
    // (`Mat::fits`, `MatMut::fits`), and `c.data` is a unique borrow, so no other view overlaps it.
    unsafe {
        matrixmultiply::sgemm(
            a.rows,
            a.cols,
            b.cols,
            alpha,
            a.data.as_ptr(),
            stride(a.rs),
            stride(a.cs),
            b.data.as_ptr(),
            stride(b.rs),
            stride(b.cs),
            beta,
            c.data.as_mut_ptr(),
            stride(c.cols),
            1,
        );
    }
}
