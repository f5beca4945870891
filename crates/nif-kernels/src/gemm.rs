//! Matrix products of the trainer: a bounds-checked, safe front to `matrixmultiply::sgemm` (the one
//! `unsafe` call of the trainer), and a register-blocked kernel for the products that dominate a
//! step, `Z = W · X` with a small `W` and a wide, row-contiguous `X` (the forward pass and the
//! input gradients, `features × points`).
//!
//! Why a kernel of our own for those: with 15–40 rows, `sgemm` spends most of its time packing
//! both operands and in its masked edge kernel (profiled: 40 % of a step against 22 % in its inner
//! kernel). The panel kernel packs only the tiny `W`, streams `X` straight from memory and keeps
//! a 4 × 16 tile of `Z` in registers, and a second kernel does the weight gradients `dZ · Xᵀ`
//! (dot products of contiguous rows, 4 × 2 of them at a time); it uses fused multiply-adds (`f32::mul_add`), so it runs
//! only where the CPU has FMA (everywhere else `sgemm` does the work), and returns the same bits
//! in every SIMD variant.
//!
//! Matrices are strided views: element (i, j) of a view lies at `data[i·rs + j·cs]`, so a
//! transpose is a view with its strides swapped and costs nothing.

use multiversion::multiversion;

/// A read-only strided matrix view.
#[derive(Clone, Copy)]
pub struct Mat<'a> {
    pub(crate) data: &'a [f32],
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    pub(crate) rs: usize,
    pub(crate) cs: usize,
}

impl<'a> Mat<'a> {
    /// Row-major `rows × cols` starting at `data[0]`.
    pub fn rm(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose, as a view.
    pub fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }
}

/// A writable row-major matrix view.
pub struct MatMut<'a> {
    pub(crate) data: &'a mut [f32],
    pub(crate) rows: usize,
    pub(crate) cols: usize,
}

impl<'a> MatMut<'a> {
    /// Row-major `rows × cols` starting at `data[0]`.
    pub fn rm(data: &'a mut [f32], rows: usize, cols: usize) -> Self {
        Self { data, rows, cols }
    }
}

/// Whether every element of a `rows × cols` view with these strides lies inside `len`.
fn fits(len: usize, rows: usize, cols: usize, rs: usize, cs: usize) -> bool {
    rows == 0 || cols == 0 || (rows - 1) * rs + (cols - 1) * cs < len
}

impl Mat<'_> {
    /// Whether every element of the view lies inside its slice.
    pub(crate) fn fits(&self) -> bool {
        fits(self.data.len(), self.rows, self.cols, self.rs, self.cs)
    }
}

impl MatMut<'_> {
    /// Whether every element of the view lies inside its slice.
    pub(crate) fn fits(&self) -> bool {
        fits(self.data.len(), self.rows, self.cols, self.cols, 1)
    }
}

/// `c ← alpha · a · b + beta · c`.
///
/// Where the CPU has FMA and `alpha = 1`: products with a row-contiguous `b` at least one tile
/// wide and at most [`PANEL_MAX_K`] inner terms go to [`panel`]; reductions `A · Bᵀ` over a long,
/// contiguous inner dimension (the weight gradients `dZ · Xᵀ`) to [`panel_nt`]; the rest to
/// `sgemm`.
///
/// # Panics
/// If the shapes do not agree or a view reaches past its slice: both are bugs of the caller (the
/// trainer sizes every buffer from the network's shape), never a consequence of user input.
pub fn gemm(alpha: f32, a: Mat<'_>, b: Mat<'_>, beta: f32, c: MatMut<'_>) {
    assert!(
        a.cols == b.rows && a.rows == c.rows && b.cols == c.cols,
        "gemm shapes {}×{} · {}×{} → {}×{}",
        a.rows,
        a.cols,
        b.rows,
        b.cols,
        c.rows,
        c.cols
    );
    assert!(a.fits(), "gemm: A out of bounds");
    assert!(b.fits(), "gemm: B out of bounds");
    assert!(c.fits(), "gemm: C out of bounds");
    if c.rows == 0 || c.cols == 0 {
        return;
    }
    if a.cols == 0 {
        // An empty sum: C ← beta·C (sgemm would read nothing, but say it plainly).
        for v in &mut c.data[..c.rows * c.cols] {
            *v *= beta;
        }
        return;
    }
    if alpha == 1.0 && has_fma() {
        if b.cs == 1 && b.cols >= LANES && a.cols <= PANEL_MAX_K {
            return panel(a, b, beta, c);
        }
        if a.cs == 1 && b.rs == 1 && a.cols >= PANEL_NT_MIN_K {
            return panel_nt(a, b, beta, c);
        }
    }
    crate::sgemm::sgemm(alpha, a, b, beta, c);
}

/// Points per register tile of the panel kernel (one AVX-512 vector, two AVX2 ones).
const LANES: usize = 16;
/// Rows of `Z` per register tile.
const ROWS: usize = 4;
/// Shortest reduction [`panel_nt`] takes: each of its dot products ends in a horizontal sum over
/// [`LANES`], which below ~12 tiles costs more than `sgemm`'s packing (measured: 8 % slower at
/// 128, 15 % faster at 256 on the paper's 8 × 15 network).
const PANEL_NT_MIN_K: usize = 192;
/// Largest inner dimension the panel kernel takes (its packed block of `W` lives on the stack).
pub const PANEL_MAX_K: usize = 256;

/// Whether the CPU fuses multiply-adds in hardware (the panel kernel's `mul_add` would otherwise
/// call a slow software routine).
fn has_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(target_arch = "aarch64")]
    {
        true
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        false
    }
}

/// `c ← a · b + beta · c` by row blocks of [`ROWS`]: pack the block's rows of `a` (zero-padded),
/// then sweep the columns of `b` and `c` in tiles of [`LANES`]. (Broadcasting the elements of `a`
/// in place instead measured no faster: the strided loads cost what the packing saves.)
fn panel(a: Mat<'_>, b: Mat<'_>, beta: f32, c: MatMut<'_>) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let mut packed = [[0.0f32; ROWS]; PANEL_MAX_K];
    let x = &b.data[..(k - 1) * b.rs + n];
    for (block, z) in c.data[..m * n].chunks_mut(ROWS * n).enumerate() {
        let o = block * ROWS;
        let rows = (m - o).min(ROWS);
        for (i, w) in packed[..k].iter_mut().enumerate() {
            for (r, v) in w.iter_mut().enumerate() {
                *v = if r < rows {
                    a.data[(o + r) * a.rs + i * a.cs]
                } else {
                    0.0
                };
            }
        }
        panel_block(&packed[..k], x, b.rs, n, z, rows, beta);
    }
}

/// One row block of [`panel`]: `z[r][j] ← beta · z[r][j] + Σ_i w[i][r] · x[i·rs + j]` for the
/// block's `rows ≤ ROWS` rows, summed over `i` in ascending order with fused multiply-adds.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "aarch64+neon"
))]
fn panel_block(
    w: &[[f32; ROWS]],
    x: &[f32],
    rs: usize,
    n: usize,
    z: &mut [f32],
    rows: usize,
    beta: f32,
) {
    let full = n / LANES * LANES;
    for jb in (0..full).step_by(LANES) {
        let mut acc = [[0.0f32; LANES]; ROWS];
        if beta != 0.0 {
            for (r, a) in acc.iter_mut().enumerate().take(rows) {
                for (v, &zv) in a.iter_mut().zip(&z[r * n + jb..r * n + jb + LANES]) {
                    *v = beta * zv;
                }
            }
        }
        for (i, wi) in w.iter().enumerate() {
            let Ok(xv) = <&[f32; LANES]>::try_from(&x[i * rs + jb..i * rs + jb + LANES]) else {
                unreachable!("a slice of LANES elements")
            };
            for (a, &wr) in acc.iter_mut().zip(wi) {
                for (v, &xl) in a.iter_mut().zip(xv) {
                    *v = wr.mul_add(xl, *v);
                }
            }
        }
        for (r, a) in acc.iter().enumerate().take(rows) {
            z[r * n + jb..r * n + jb + LANES].copy_from_slice(a);
        }
    }
    for j in full..n {
        for r in 0..rows {
            let mut v = if beta != 0.0 {
                beta * z[r * n + j]
            } else {
                0.0
            };
            for (i, wi) in w.iter().enumerate() {
                v = wi[r].mul_add(x[i * rs + j], v);
            }
            z[r * n + j] = v;
        }
    }
}

/// `c ← a · b + beta · c` where the rows of `a` and the columns of `b` are contiguous (a reduction
/// over the long inner dimension, as in `dW = dZ · Xᵀ`), by blocks of 4 rows × 2 columns of `c`.
fn panel_nt(a: Mat<'_>, b: Mat<'_>, beta: f32, c: MatMut<'_>) {
    let (m, k, p) = (a.rows, a.cols, b.cols);
    for ob in (0..m).step_by(4) {
        // Rows past the end repeat the last one; their results are dropped.
        let arow = |r: usize| {
            let o = (ob + r).min(m - 1);
            &a.data[o * a.rs..o * a.rs + k]
        };
        let rows = [arow(0), arow(1), arow(2), arow(3)];
        for qb in (0..p).step_by(2) {
            let bcol = |q: usize| {
                let q = (qb + q).min(p - 1);
                &b.data[q * b.cs..q * b.cs + k]
            };
            let dots = dots_4x2(rows, [bcol(0), bcol(1)]);
            for (r, d) in dots.iter().enumerate().take((m - ob).min(4)) {
                for (q, &v) in d.iter().enumerate().take((p - qb).min(2)) {
                    let cv = &mut c.data[(ob + r) * c.cols + qb + q];
                    *cv = if beta != 0.0 { beta * *cv + v } else { v };
                }
            }
        }
    }
}

/// The eight dot products of four rows with two columns, all of one length: lanes of [`LANES`]
/// accumulated with fused multiply-adds, reduced by a fixed pairwise tree, plus the tail.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "aarch64+neon"
))]
fn dots_4x2(a: [&[f32]; 4], b: [&[f32]; 2]) -> [[f32; 2]; 4] {
    let k = a[0].len();
    let full = k / LANES * LANES;
    let mut acc = [[[0.0f32; LANES]; 2]; 4];
    let tile = |s: &[f32], j: usize| -> [f32; LANES] {
        let mut t = [0.0; LANES];
        t.copy_from_slice(&s[j..j + LANES]);
        t
    };
    for j in (0..full).step_by(LANES) {
        let bv = [tile(b[0], j), tile(b[1], j)];
        for (accr, ar) in acc.iter_mut().zip(&a) {
            let av = tile(ar, j);
            for (accq, bq) in accr.iter_mut().zip(&bv) {
                for ((v, &x), &y) in accq.iter_mut().zip(&av).zip(bq) {
                    *v = x.mul_add(y, *v);
                }
            }
        }
    }
    let mut out = [[0.0f32; 2]; 4];
    for r in 0..4 {
        for q in 0..2 {
            let mut t = acc[r][q];
            let mut width = LANES;
            while width > 1 {
                width /= 2;
                for l in 0..width {
                    t[l] += t[l + width];
                }
            }
            let mut v = t[0];
            for j in full..k {
                v = a[r][j].mul_add(b[q][j], v);
            }
            out[r][q] = v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_naive_product_with_transposes_and_beta() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..n * k).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut c: Vec<f32> = (0..m * n).map(|i| i as f32).collect();
        let c0 = c.clone();
        // b is stored n × k; use its transpose.
        gemm(
            2.0,
            Mat::rm(&a, m, k),
            Mat::rm(&b, n, k).t(),
            0.5,
            MatMut::rm(&mut c, m, n),
        );
        for i in 0..m {
            for j in 0..n {
                let dot: f64 = (0..k)
                    .map(|l| f64::from(a[i * k + l]) * f64::from(b[j * k + l]))
                    .sum();
                let want = 2.0 * dot + 0.5 * f64::from(c0[i * n + j]);
                assert!((f64::from(c[i * n + j]) - want).abs() < 1e-5, "({i}, {j})");
            }
        }
    }

    #[test]
    fn panel_kernel_matches_f64_for_odd_shapes() {
        // 15 rows (a partial row block), 37 columns (two tiles and a tail), A transposed.
        for (m, k, n, beta) in [(15, 9, 37, 0.0f32), (1, 28, 16, 1.0), (6, 1, 50, 0.5)] {
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let c0: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.05).sin()).collect();
            let mut c = c0.clone();
            // a is stored k × m; use its transpose, as the input-gradient products do
            panel(
                Mat::rm(&a, k, m).t(),
                Mat::rm(&b, k, n),
                beta,
                MatMut::rm(&mut c, m, n),
            );
            for i in 0..m {
                for j in 0..n {
                    let dot: f64 = (0..k)
                        .map(|l| f64::from(a[l * m + i]) * f64::from(b[l * n + j]))
                        .sum();
                    let want = dot + f64::from(beta) * f64::from(c0[i * n + j]);
                    assert!(
                        (f64::from(c[i * n + j]) - want).abs() < 1e-5,
                        "{m}×{k}×{n} ({i}, {j})"
                    );
                }
            }
        }
    }

    #[test]
    fn reduction_kernel_matches_f64_for_odd_shapes() {
        // C = A · Bᵀ with A (m × n) and B (p × n) row-major: partial row and column blocks, a tail.
        for (m, p, n, beta) in [(15, 7, 37, 0.0f32), (1, 1, 16, 1.0), (6, 3, 300, 0.5)] {
            let a: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..p * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let c0: Vec<f32> = (0..m * p).map(|i| i as f32 * 0.1).collect();
            let mut c = c0.clone();
            panel_nt(
                Mat::rm(&a, m, n),
                Mat::rm(&b, p, n).t(),
                beta,
                MatMut::rm(&mut c, m, p),
            );
            for i in 0..m {
                for j in 0..p {
                    let dot: f64 = (0..n)
                        .map(|l| f64::from(a[i * n + l]) * f64::from(b[j * n + l]))
                        .sum();
                    let want = dot + f64::from(beta) * f64::from(c0[i * p + j]);
                    assert!(
                        (f64::from(c[i * p + j]) - want).abs() < 1e-4,
                        "{m}×{p}×{n} ({i}, {j})"
                    );
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "out of bounds")]
    fn refuses_a_view_past_its_slice() {
        let a = [0.0f32; 5];
        let b = [0.0f32; 6];
        let mut c = [0.0f32; 6];
        gemm(
            1.0,
            Mat::rm(&a, 2, 3),
            Mat::rm(&b, 3, 2),
            0.0,
            MatMut::rm(&mut c, 2, 2),
        );
    }
}
