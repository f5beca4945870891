//! The crate's one `unsafe` call: matrixmultiply's `sgemm`, which takes raw pointers and strides,
//! behind a safe function that checks every view against its slice first. [`crate::gemm`] sends
//! it the products its own kernels do not take.
#![allow(
    unsafe_code,
    reason = "the one raw-pointer call of the kernels, checked against the slices before it runs"
)]

use crate::gemm::{Mat, MatMut};

/// `c ← alpha · a · b + beta · c` by `matrixmultiply::sgemm`.
///
/// # Panics
/// If the shapes disagree or a view reaches past its slice (a bug of the caller).
pub(crate) fn sgemm(alpha: f32, a: Mat<'_>, b: Mat<'_>, beta: f32, c: MatMut<'_>) {
    assert!(
        a.cols == b.rows && a.rows == c.rows && b.cols == c.cols,
        "sgemm shapes"
    );
    assert!(a.fits() && b.fits() && c.fits(), "sgemm: a view out of bounds");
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
