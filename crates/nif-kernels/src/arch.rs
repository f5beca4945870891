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
    /// `c − a · b` per lane, rounded once (as `(-a).mul_add(b, c)`).
    fn neg_mul_add(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// `a · b` per lane.
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a + b` per lane.
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a − b` per lane.
    fn sub(self, a: Self::V, b: Self::V) -> Self::V;
    /// `v` with its sign flipped in the lanes where the lowest bit of `y`'s bits is set.
    fn flip_by_parity(self, v: Self::V, y: Self::V) -> Self::V;
    /// Whether some lane is NaN or beyond `limit` in magnitude.
    fn any_beyond(self, v: Self::V, limit: f32) -> bool;

    /// `crate::simd::sin` in every lane, operation for operation (the same bits), for
    /// arguments within `crate::simd::REDUCTION_LIMIT` (check with [`Self::any_beyond`]).
    #[inline(always)]
    fn sin(self, x: Self::V) -> Self::V {
        use crate::simd::{SIN_MAGIC, SIN_PI, SIN_POLY};
        let magic = self.splat(SIN_MAGIC);
        let y = self.mul_add(x, self.splat(std::f32::consts::FRAC_1_PI), magic);
        let k = self.sub(y, magic);
        let r = self.neg_mul_add(k, self.splat(SIN_PI[0]), x);
        let r = self.neg_mul_add(k, self.splat(SIN_PI[1]), r);
        let r = self.neg_mul_add(k, self.splat(SIN_PI[2]), r);
        let s = self.mul(r, r);
        let u = self.mul_add(self.splat(SIN_POLY[0]), s, self.splat(SIN_POLY[1]));
        let u = self.mul_add(u, s, self.splat(SIN_POLY[2]));
        let u = self.mul_add(u, s, self.splat(SIN_POLY[3]));
        let v = self.mul_add(self.mul(r, s), u, r);
        self.flip_by_parity(v, y)
    }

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
    fn neg_mul_add(self, a: f32, b: f32, c: f32) -> f32 {
        (-a).mul_add(b, c)
    }

    #[inline(always)]
    fn mul(self, a: f32, b: f32) -> f32 {
        a * b
    }

    #[inline(always)]
    fn add(self, a: f32, b: f32) -> f32 {
        a + b
    }

    #[inline(always)]
    fn sub(self, a: f32, b: f32) -> f32 {
        a - b
    }

    #[inline(always)]
    fn flip_by_parity(self, v: f32, y: f32) -> f32 {
        f32::from_bits(v.to_bits() ^ (y.to_bits() << 31))
    }

    #[inline(always)]
    fn any_beyond(self, v: f32, limit: f32) -> bool {
        v.is_nan() || v.abs() > limit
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
    fn neg_mul_add(self, a: [f32; 4], b: [f32; 4], c: [f32; 4]) -> [f32; 4] {
        std::array::from_fn(|l| (-a[l]).mul_add(b[l], c[l]))
    }

    #[inline(always)]
    fn mul(self, a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
        std::array::from_fn(|l| a[l] * b[l])
    }

    #[inline(always)]
    fn add(self, a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
        std::array::from_fn(|l| a[l] + b[l])
    }

    #[inline(always)]
    fn sub(self, a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
        std::array::from_fn(|l| a[l] - b[l])
    }

    #[inline(always)]
    fn flip_by_parity(self, v: [f32; 4], y: [f32; 4]) -> [f32; 4] {
        std::array::from_fn(|l| Scalar.flip_by_parity(v[l], y[l]))
    }

    #[inline(always)]
    fn any_beyond(self, v: [f32; 4], limit: f32) -> bool {
        v.iter()
            .fold(false, |acc, &x| acc | Scalar.any_beyond(x, limit))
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
        __m256, __m512, _CMP_NLE_UQ, _mm256_add_ps, _mm256_and_ps, _mm256_castps_si256,
        _mm256_castsi256_ps, _mm256_cmp_ps, _mm256_fmadd_ps, _mm256_fnmadd_ps, _mm256_loadu_ps,
        _mm256_movemask_ps, _mm256_mul_ps, _mm256_set1_epi32, _mm256_set1_ps, _mm256_slli_epi32,
        _mm256_storeu_ps, _mm256_sub_ps, _mm256_xor_si256, _mm512_abs_ps, _mm512_add_ps,
        _mm512_castps_si512, _mm512_castsi512_ps, _mm512_cmp_ps_mask, _mm512_fmadd_ps,
        _mm512_fnmadd_ps, _mm512_loadu_ps, _mm512_mul_ps, _mm512_set1_ps, _mm512_slli_epi32,
        _mm512_storeu_ps, _mm512_sub_ps, _mm512_xor_si512,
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
        fn neg_mul_add(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            // SAFETY: AVX-512F is present (`detect`).
            unsafe { _mm512_fnmadd_ps(a, b, c) }
        }

        #[inline(always)]
        fn mul(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: AVX-512F is present (`detect`).
            unsafe { _mm512_mul_ps(a, b) }
        }

        #[inline(always)]
        fn add(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: AVX-512F is present (`detect`).
            unsafe { _mm512_add_ps(a, b) }
        }

        #[inline(always)]
        fn sub(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: AVX-512F is present (`detect`).
            unsafe { _mm512_sub_ps(a, b) }
        }

        #[inline(always)]
        fn flip_by_parity(self, v: __m512, y: __m512) -> __m512 {
            // SAFETY: AVX-512F is present (`detect`); the casts reinterpret bits.
            unsafe {
                let sign = _mm512_slli_epi32::<31>(_mm512_castps_si512(y));
                _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(v), sign))
            }
        }

        #[inline(always)]
        fn any_beyond(self, v: __m512, limit: f32) -> bool {
            // SAFETY: AVX-512F is present (`detect`). "Not ≤, unordered" is true for NaN.
            unsafe { _mm512_cmp_ps_mask::<_CMP_NLE_UQ>(_mm512_abs_ps(v), self.splat(limit)) != 0 }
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
        fn neg_mul_add(self, a: __m256, b: __m256, c: __m256) -> __m256 {
            // SAFETY: FMA is present (`detect`).
            unsafe { _mm256_fnmadd_ps(a, b, c) }
        }

        #[inline(always)]
        fn mul(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: AVX is present (`detect`).
            unsafe { _mm256_mul_ps(a, b) }
        }

        #[inline(always)]
        fn add(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: AVX is present (`detect`).
            unsafe { _mm256_add_ps(a, b) }
        }

        #[inline(always)]
        fn sub(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: AVX is present (`detect`).
            unsafe { _mm256_sub_ps(a, b) }
        }

        #[inline(always)]
        fn flip_by_parity(self, v: __m256, y: __m256) -> __m256 {
            // SAFETY: AVX2 is present (`detect`); the casts reinterpret bits.
            unsafe {
                let sign = _mm256_slli_epi32::<31>(_mm256_castps_si256(y));
                _mm256_castsi256_ps(_mm256_xor_si256(_mm256_castps_si256(v), sign))
            }
        }

        #[inline(always)]
        fn any_beyond(self, v: __m256, limit: f32) -> bool {
            // SAFETY: AVX is present (`detect`). "Not ≤, unordered" is true for NaN; the mask
            // clears the sign bits (|v|).
            unsafe {
                let abs = _mm256_and_ps(v, _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX)));
                _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_NLE_UQ>(abs, self.splat(limit))) != 0
            }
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
