//! Matrix products: a register-tiled fused multiply-add kernel for the products that dominate
//! both inference and training, `Z = start + W · X` with a small `W` and a wide, row-contiguous
//! `X` (the layers, `features × points`, and the trainer's input gradients; for inference, with
//! the layer's sine applied to the tile in registers, [`dense_then`]), a reduction kernel
//! for the weight gradients `dZ · Xᵀ`, and a bounds-checked front to `matrixmultiply::sgemm` for
//! the rest.
//!
//! Why a kernel of our own: with 3–100 rows, `sgemm` spends most of its time packing both
//! operands and in its masked edge kernel (profiled in the trainer: 40 % of a step against 22 % in
//! its inner kernel). The panel kernel streams `X` straight from memory, reads `W` where it lies
//! (or packs it, when it is a strided view, as a transpose is), and keeps a tile of `Z` in
//! registers: 8 rows × 32 points (16 zmm accumulators) with AVX-512, 6 × 16 (12 ymm) with AVX2,
//! 4 × 16 elsewhere: more independent multiply-add chains than the two FMA units' latency needs
//! (8 at 4 cycles), so a late load does not stall them (on a Zen 3 EPYC, 12 chains render the
//! networks 1.4–2.1× faster than 8: BENCHMARKS.md, "The panel kernel's tiles on AVX2"). Every
//! element is summed in one order, its start (`beta·z`, or the layer's bias) then the inner index
//! ascending, with `f32::mul_add`, so the tile shape and the SIMD variant never change a bit.
//!
//! Matrices are strided views: element (i, j) of a view lies at `data[i·rs + j·cs]`, so a
//! transpose is a view with its strides swapped and costs nothing.

use multiversion::multiversion;
use multiversion::target::match_target;

use crate::arch::{Portable, Scalar, Simd};
use crate::simd;

/// A read-only strided matrix view.
#[derive(Clone, Copy, Debug)]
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
#[derive(Debug)]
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
/// Where the CPU has FMA and `alpha = 1`: products with a row-contiguous `b` at least `LANES`
/// wide and at most [`PANEL_MAX_K`] inner terms go to the panel kernel; reductions `A · Bᵀ` over a
/// long, contiguous inner dimension (the weight gradients `dZ · Xᵀ`) to the reduction kernel; the
/// rest to `sgemm` (so a CPU without FMA never runs the software `fmaf` here).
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
            return panel(a, b, Start::Scaled(beta), End::Linear, c);
        }
        if a.cs == 1 && b.rs == 1 && a.cols >= PANEL_NT_MIN_K {
            return panel_nt(a, b, beta, c);
        }
    }
    crate::arch::sgemm(alpha, a, b, beta, c);
}

/// `y ← bias + w · x`: a dense layer over the columns of `x` (points, feature-major), `bias`
/// one per row of `w`. Always the panel kernel, summing each output from its bias over the
/// inputs in ascending order with fused multiply-adds (on a CPU without FMA, `f32::mul_add` is
/// libm's correctly rounded `fmaf`: slower, the same bits).
///
/// # Panics
/// If the shapes do not agree, `x` is not row-contiguous, or a view reaches past its slice: bugs
/// of the caller, which sizes every buffer from the network's shape.
pub fn dense(w: Mat<'_>, bias: &[f32], x: Mat<'_>, y: MatMut<'_>) {
    dense_then(w, bias, x, y, End::Linear);
}

/// What [`dense_then`] applies to each sum `z` of a layer before it stores it in `y`: the
/// activation, fused into the panel kernel's tile so that the sums are finished while they are
/// in registers (one pass over the layer's outputs instead of three: the store, the check for
/// huge arguments, and the activation's own load and store).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End {
    /// `y ← z`.
    Linear,
    /// `y ← sin z`, with the bits of [`simd::sin_in_place`].
    Sine,
    /// `y ← ½ (y + sin z)`, with the bits of [`simd::sin_half_sum`]: `y` holds the residual
    /// block's input on entry.
    HalfSumSine,
}

/// `y ← end(bias + w · x)`: [`dense`] with the layer's activation applied in the kernel
/// ([`End`]). Every element gets the bits that [`dense`] followed by the matching element-wise
/// kernel gives it.
///
/// # Panics
/// As [`dense`].
pub fn dense_then(w: Mat<'_>, bias: &[f32], x: Mat<'_>, y: MatMut<'_>, end: End) {
    assert!(
        w.cols == x.rows && w.rows == y.rows && x.cols == y.cols && bias.len() == w.rows,
        "dense shapes {}×{} (+{} biases) · {}×{} → {}×{}",
        w.rows,
        w.cols,
        bias.len(),
        x.rows,
        x.cols,
        y.rows,
        y.cols
    );
    assert!(x.cs == 1, "dense: x must be row-contiguous");
    assert!(w.fits(), "dense: W out of bounds");
    assert!(x.fits(), "dense: X out of bounds");
    assert!(y.fits(), "dense: Y out of bounds");
    if y.rows == 0 || y.cols == 0 {
        return;
    }
    if end != End::Linear && w.cs != 1 && w.cols > 0 {
        // The fused ends read the weights where they lie (a layer's are row-major): a strided
        // view is copied first.
        let rows = (0..w.rows).flat_map(|r| (0..w.cols).map(move |i| w.data[r * w.rs + i * w.cs]));
        let copy: Vec<f32> = rows.collect();
        return dense_then(Mat::rm(&copy, w.rows, w.cols), bias, x, y, end);
    }
    if w.cols == 0 {
        let n = y.cols;
        for (row, &b) in y.data.chunks_mut(n).zip(bias) {
            match end {
                End::Linear => row.fill(b),
                End::Sine => {
                    row.fill(b);
                    simd::sin_in_place(row);
                }
                End::HalfSumSine => simd::sin_half_sum(row, &vec![b; n]),
            }
        }
        return;
    }
    panel(w, x, Start::RowBias(bias), end, y);
}

/// Narrowest product the trainer sends to the panel kernel: one AVX-512 vector of points.
const LANES: usize = 16;
/// Shortest reduction [`panel_nt`] takes: each of its dot products ends in a horizontal sum over
/// [`LANES`], which below ~12 tiles costs more than `sgemm`'s packing (measured: 8 % slower at
/// 128, 15 % faster at 256 on the paper's 8 × 15 network).
const PANEL_NT_MIN_K: usize = 192;
/// Largest inner dimension of a strided `W` the trainer sends to the panel kernel: longer
/// products are `sgemm`'s (the kernel takes any; the limit keeps the trainer's choice, and so its
/// bits, as they were).
pub const PANEL_MAX_K: usize = 256;
/// Inner terms per piece of a strided `W`, which the panel kernel copies to the stack row-major.
const PIECE: usize = 64;
/// Most rows of a register tile in any variant.
const MAX_ROWS: usize = 8;
/// Most columns of a register tile in any variant (AVX-512: 2 vectors of 16).
const TILE_WIDTH: usize = 32;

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

/// Where each sum of the panel kernel starts.
#[derive(Clone, Copy, Debug)]
enum Start<'a> {
    /// `beta · z` (nothing is read when `beta = 0`, so `z` may hold anything).
    Scaled(f32),
    /// `bias[row]`.
    RowBias(&'a [f32]),
    /// `z` itself: the sums of the inner terms before this piece (see [`row_block`]).
    Partial,
}

/// `c ← start + a · b` with a row-contiguous `b` and `1 ≤ a.cols`: blocks of up to `R` rows of `c`, each swept in register tiles of
/// `R` rows × `V` vectors across the columns. The variant picks the vectors and the tile:
/// AVX-512 8 × 2 × 16 lanes (16 of its 32 registers hold sums), AVX2 6 × 2 × 8 (12 of 16),
/// elsewhere 4 × 4 × 4 portable lanes.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "aarch64+neon"
))]
fn panel<'a>(a: Mat<'a>, b: Mat<'a>, start: Start<'a>, end: End, c: MatMut<'a>) {
    match_target! {
        "x86_64+avx512f" => {
            if let Some(s) = crate::arch::Avx512::detect() {
                return with_end!(end, s, 8, 2, (a, b, start, c));
            }
        }
        "x86_64+avx2" => {
            if let Some(s) = crate::arch::Avx2::detect() {
                return with_end!(end, s, 6, 2, (a, b, start, c));
            }
        }
        _ => {}
    }
    panel_portable(a, b, start, end, c);
}

/// Each end is its own instantiation of the tile (a constant, not a branch in it).
macro_rules! with_end {
    ($end:expr, $s:expr, $r:literal, $v:literal, ($a:expr, $b:expr, $start:expr, $c:expr)) => {
        match $end {
            End::Linear => row_blocks::<_, $r, $v, LINEAR>($s, $a, $b, $start, $c),
            End::Sine => row_blocks::<_, $r, $v, SINE>($s, $a, $b, $start, $c),
            End::HalfSumSine => row_blocks::<_, $r, $v, HALF_SUM_SINE>($s, $a, $b, $start, $c),
        }
    };
}
use with_end;

/// The panel kernel in portable lanes: one copy for every variant of [`panel`] (those with
/// vector extensions reach it only where detection fails), which keeps the crate's build short.
#[inline(never)]
fn panel_portable<'a>(a: Mat<'a>, b: Mat<'a>, start: Start<'a>, end: End, c: MatMut<'a>) {
    with_end!(end, Portable, 4, 4, (a, b, start, c));
}

/// [`End`] as the panel kernel's constant parameter.
const LINEAR: u8 = 0;
/// [`End::Sine`].
const SINE: u8 = 1;
/// [`End::HalfSumSine`].
const HALF_SUM_SINE: u8 = 2;

/// The panel kernel in `S`'s vectors, blocks of up to `R ≤ 8` rows, tiles of `V` vectors.
///
/// The rows are split into the fewest blocks of at most `R`, as evenly as they go (31 rows at
/// `R = 6` are 6 + 5 + 5 + 5 + 5 + 5, not five sixes and a one): a block of `r` rows keeps `r · V`
/// multiply-add chains in flight, and a block short of chains waits on the FMA latency (a
/// one-row block costs as long as a full one), so even blocks cost the least.
#[inline(always)]
fn row_blocks<S: Simd, const R: usize, const V: usize, const E: u8>(
    s: S,
    a: Mat<'_>,
    b: Mat<'_>,
    start: Start<'_>,
    c: MatMut<'_>,
) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let cols = Cols {
        x: &b.data[..(k - 1) * b.rs + n],
        rs: b.rs,
        n,
    };
    let mut packed = [[0.0f32; PIECE]; MAX_ROWS];
    let blocks = m.div_ceil(R);
    let mut rest = &mut c.data[..m * n];
    let mut o = 0;
    for block in 0..blocks {
        let rows = m / blocks + usize::from(block < m % blocks);
        let (z, tail) = rest.split_at_mut(rows * n);
        rest = tail;
        let p = &mut packed;
        match rows {
            1 => row_block::<S, 1, V, E>(s, a, o, cols, start, z, p),
            2 => row_block::<S, 2, V, E>(s, a, o, cols, start, z, p),
            3 => row_block::<S, 3, V, E>(s, a, o, cols, start, z, p),
            4 => row_block::<S, 4, V, E>(s, a, o, cols, start, z, p),
            5 => row_block::<S, 5, V, E>(s, a, o, cols, start, z, p),
            6 => row_block::<S, 6, V, E>(s, a, o, cols, start, z, p),
            7 => row_block::<S, 7, V, E>(s, a, o, cols, start, z, p),
            _ => row_block::<S, MAX_ROWS, V, E>(s, a, o, cols, start, z, p),
        }
        o += rows;
    }
}

/// The right-hand side of the panel kernel: `k` rows of `n` columns, row `i` at `x[i·rs..]`.
#[derive(Clone, Copy)]
struct Cols<'a> {
    x: &'a [f32],
    rs: usize,
    n: usize,
}

/// Rows `o..o + R` of `z = start + a · x` (`z` holds exactly those rows, stride `n`). A
/// row-major `a` (a layer's weights) is read where it lies; a strided one (a transpose) is first
/// copied row-major to `packed` on the stack in pieces of at most [`PIECE`] inner terms, a piece
/// after the first starting from the sums the previous one stored, which changes no bit.
#[inline(always)]
fn row_block<S: Simd, const R: usize, const V: usize, const E: u8>(
    s: S,
    a: Mat<'_>,
    o: usize,
    cols: Cols<'_>,
    start: Start<'_>,
    z: &mut [f32],
    packed: &mut [[f32; PIECE]; MAX_ROWS],
) {
    let k = a.cols;
    let start = match start {
        Start::RowBias(bias) => Start::RowBias(&bias[o..o + R]),
        other => other,
    };
    // The fused ends come with row-major weights only ([`dense_then`] copies a strided view),
    // so only the plain product has the packing path.
    if a.cs == 1 || E != LINEAR {
        assert_eq!(a.cs, 1, "panel: a fused end needs row-major weights");
        let w = Weights {
            w: &a.data[o * a.rs..],
            rs: a.rs,
            k,
        };
        return sweep::<S, R, V, E>(s, w, cols, start, z);
    }
    let packed = packed.as_flattened_mut();
    for kb in (0..k).step_by(PIECE) {
        let kc = (k - kb).min(PIECE);
        for (r, row) in packed.chunks_exact_mut(PIECE).take(R).enumerate() {
            let first = (o + r) * a.rs + kb * a.cs;
            for (i, v) in row[..kc].iter_mut().enumerate() {
                *v = a.data[first + i * a.cs];
            }
        }
        let w = Weights {
            w: packed,
            rs: PIECE,
            k: kc,
        };
        let piece = Cols {
            x: &cols.x[kb * cols.rs..],
            ..cols
        };
        let start = if kb > 0 { Start::Partial } else { start };
        sweep::<S, R, V, LINEAR>(s, w, piece, start, z);
    }
}

/// A block's weights: row `r`'s `k` weights at `w[r·rs..]`.
#[derive(Clone, Copy)]
struct Weights<'a> {
    w: &'a [f32],
    rs: usize,
    k: usize,
}

/// Every column of a row block: tiles of `V` vectors, then of one, then one column at a time.
#[inline(always)]
fn sweep<S: Simd, const R: usize, const V: usize, const E: u8>(
    s: S,
    w: Weights<'_>,
    cols: Cols<'_>,
    start: Start<'_>,
    z: &mut [f32],
) {
    let mut j = 0;
    while j + V * S::LANES <= cols.n {
        tile::<S, R, V, E>(s, w, cols, j, start, z);
        j += V * S::LANES;
    }
    while V > 1 && j + S::LANES <= cols.n {
        tile::<S, R, 1, E>(s, w, cols, j, start, z);
        j += S::LANES;
    }
    while j < cols.n {
        tile::<Scalar, R, 1, E>(Scalar, w, cols, j, start, z);
        j += 1;
    }
}

/// Columns `j..j + V·LANES` of a row block: `R × V` vectors of sums in registers, each from its
/// start over the inner index in ascending order, one fused multiply-add per weight and vector
/// ([`Simd::fma_rows`]).
#[inline(always)]
#[expect(
    clippy::needless_range_loop,
    reason = "indexed loops over the tile's registers"
)]
fn tile<S: Simd, const R: usize, const V: usize, const E: u8>(
    s: S,
    w: Weights<'_>,
    cols: Cols<'_>,
    j: usize,
    start: Start<'_>,
    z: &mut [f32],
) {
    let Cols { x, rs, n } = cols;
    let lanes = S::LANES;
    let zero = s.splat(0.0);
    let mut acc = [[zero; V]; R];
    match start {
        Start::RowBias(bias) => {
            for r in 0..R {
                acc[r] = [s.splat(bias[r]); V];
            }
        }
        Start::Scaled(beta) if beta != 0.0 => {
            for r in 0..R {
                for v in 0..V {
                    let at = r * n + j + v * lanes;
                    let mut t = [0.0f32; 16];
                    for l in 0..lanes {
                        t[l] = beta * z[at + l];
                    }
                    acc[r][v] = s.load(&t[..lanes]);
                }
            }
        }
        Start::Partial => {
            for r in 0..R {
                for v in 0..V {
                    let at = r * n + j + v * lanes;
                    acc[r][v] = s.load(&z[at..at + lanes]);
                }
            }
        }
        Start::Scaled(_) => {}
    }
    s.fma_rows(&mut acc, w.w, w.rs, w.k, &x[j..], rs);
    if E == LINEAR {
        for r in 0..R {
            for v in 0..V {
                let at = r * n + j + v * lanes;
                s.store(acc[r][v], &mut z[at..at + lanes]);
            }
        }
        return;
    }
    // The activation on the tile's vectors, in registers: the sines of its R·V vectors are
    // independent chains that interleave. A tile holding a huge or NaN sum takes the exact
    // path for all of its elements (each element's bits depend on that element alone).
    let mut large = false;
    for r in 0..R {
        for v in 0..V {
            large |= s.any_beyond(acc[r][v], simd::REDUCTION_LIMIT);
        }
    }
    if large {
        return tile_end_exact::<S, R, V, E>(s, &acc, n, j, z);
    }
    let half = s.splat(0.5);
    for r in 0..R {
        for v in 0..V {
            let at = r * n + j + v * lanes;
            let out = &mut z[at..at + lanes];
            let sine = s.sin(acc[r][v]);
            let y = if E == HALF_SUM_SINE {
                s.mul(half, s.add(s.load(out), sine))
            } else {
                sine
            };
            s.store(y, out);
        }
    }
}

/// The end of a tile holding a sum beyond the sine's reduction range (or NaN): stored to the
/// stack, then through the element-wise kernels, whose slow path is exact (libm).
#[cold]
#[inline(never)]
#[expect(
    clippy::needless_range_loop,
    reason = "indexed loops over the tile's registers"
)]
fn tile_end_exact<S: Simd, const R: usize, const V: usize, const E: u8>(
    s: S,
    acc: &[[S::V; V]; R],
    n: usize,
    j: usize,
    z: &mut [f32],
) {
    let lanes = S::LANES;
    let width = V * lanes;
    let mut t = [0.0f32; MAX_ROWS * TILE_WIDTH];
    let t = &mut t[..R * width];
    for r in 0..R {
        for v in 0..V {
            let at = r * width + v * lanes;
            s.store(acc[r][v], &mut t[at..at + lanes]);
        }
    }
    for (r, tr) in t.chunks_exact_mut(width).enumerate() {
        let out = &mut z[r * n + j..r * n + j + width];
        if E == HALF_SUM_SINE {
            simd::sin_half_sum(out, tr);
        } else {
            simd::sin_in_place(tr);
            out.copy_from_slice(tr);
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

    /// Checks every element `(i, j)` of the row-major `m × n` result `got` against
    /// `want(dot, i, j)`, `dot` the f64 sum over `l < k` of `a(i, l) · b(l, j)`, within `tol`.
    fn assert_product(
        got: &[f32],
        (m, k, n): (usize, usize, usize),
        a: impl Fn(usize, usize) -> f32,
        b: impl Fn(usize, usize) -> f32,
        want: impl Fn(f64, usize, usize) -> f64,
        tol: f64,
    ) {
        for i in 0..m {
            for j in 0..n {
                let dot: f64 = (0..k)
                    .map(|l| f64::from(a(i, l)) * f64::from(b(l, j)))
                    .sum();
                let want = want(dot, i, j);
                assert!(
                    (f64::from(got[i * n + j]) - want).abs() < tol,
                    "{m}×{k}×{n} ({i}, {j})"
                );
            }
        }
    }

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
        assert_product(
            &c,
            (m, k, n),
            |i, l| a[i * k + l],
            |l, j| b[j * k + l],
            |dot, i, j| 2.0 * dot + 0.5 * f64::from(c0[i * n + j]),
            1e-5,
        );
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
                Start::Scaled(beta),
                End::Linear,
                MatMut::rm(&mut c, m, n),
            );
            assert_product(
                &c,
                (m, k, n),
                |i, l| a[l * m + i],
                |l, j| b[l * n + j],
                |dot, i, j| dot + f64::from(beta) * f64::from(c0[i * n + j]),
                1e-5,
            );
        }
    }

    #[test]
    fn dense_matches_f64_and_every_tile_shape_gives_the_same_bits() {
        // Row blocks of 1–8 (and a partial one), column tiles of 32, 16 and single columns.
        for (m, k, n) in [
            (1, 28, 16),
            (6, 60, 64),
            (28, 60, 50),
            (94, 94, 80),
            (9, 3, 33),
            (31, 39, 48),
            (7, 7, 16),
        ] {
            let w: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin() * 0.3).collect();
            let bias: Vec<f32> = (0..m).map(|i| (i as f32 * 0.7).cos()).collect();
            let x: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let mut y = vec![f32::NAN; m * n];
            dense(
                Mat::rm(&w, m, k),
                &bias,
                Mat::rm(&x, k, n),
                MatMut::rm(&mut y, m, n),
            );
            assert_product(
                &y,
                (m, k, n),
                |i, l| w[i * k + l],
                |l, j| x[l * n + j],
                |dot, i, _| dot + f64::from(bias[i]),
                1e-5,
            );
            // The dispatched variant, against the other variants' tiles and a scalar one.
            let same = |other: &[f32]| y.iter().zip(other).all(|(p, q)| p.to_bits() == q.to_bits());
            let mut other = vec![0.0; m * n];
            let (a, b) = (Mat::rm(&w, m, k), Mat::rm(&x, k, n));
            let start = Start::RowBias(&bias);
            row_blocks::<_, 4, 4, LINEAR>(Portable, a, b, start, MatMut::rm(&mut other, m, n));
            assert!(same(&other), "portable {m}×{k}×{n}");
            row_blocks::<_, 3, 1, LINEAR>(Scalar, a, b, start, MatMut::rm(&mut other, m, n));
            assert!(same(&other), "scalar {m}×{k}×{n}");
            #[cfg(target_arch = "x86_64")]
            {
                if let Some(s) = crate::arch::Avx2::detect() {
                    row_blocks::<_, 6, 2, LINEAR>(s, a, b, start, MatMut::rm(&mut other, m, n));
                    assert!(same(&other), "avx2 {m}×{k}×{n}");
                    row_blocks::<_, 4, 2, LINEAR>(s, a, b, start, MatMut::rm(&mut other, m, n));
                    assert!(same(&other), "avx2 4-row tiles {m}×{k}×{n}");
                }
                if let Some(s) = crate::arch::Avx512::detect() {
                    row_blocks::<_, 8, 2, LINEAR>(s, a, b, start, MatMut::rm(&mut other, m, n));
                    assert!(same(&other), "avx512 {m}×{k}×{n}");
                }
            }
            // The same product strided (packed) and as the trainer starts it (bias rows, β = 1).
            let wt: Vec<f32> = (0..k * m).map(|i| w[(i % m) * k + i / m]).collect();
            let mut z: Vec<f32> = (0..m * n).map(|i| bias[i / n]).collect();
            if k <= PANEL_MAX_K {
                panel(
                    Mat::rm(&wt, k, m).t(),
                    Mat::rm(&x, k, n),
                    Start::Scaled(1.0),
                    End::Linear,
                    MatMut::rm(&mut z, m, n),
                );
                assert!(y.iter().zip(&z).all(|(p, q)| p.to_bits() == q.to_bits()));
            }
        }
    }

    #[test]
    fn fused_ends_give_the_bits_of_the_product_then_the_elementwise_kernel() {
        // Row blocks of 1–8, column tiles of 32, 16 and single columns; scales where every sum
        // is within the sine's reduction range, where some are beyond it (a tile takes the
        // exact path), and a NaN in one input column.
        for (m, k, n) in [
            (28, 28, 256),
            (6, 60, 50),
            (31, 39, 48),
            (9, 3, 33),
            (1, 7, 17),
        ] {
            for (scale, nan) in [(0.3f32, false), (1e5, false), (0.3, true)] {
                let w: Vec<f32> = (0..m * k)
                    .map(|i| (i as f32 * 0.37).sin() * scale)
                    .collect();
                let bias: Vec<f32> = (0..m).map(|i| (i as f32 * 0.7).cos()).collect();
                let mut x: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
                if nan {
                    x[n / 2] = f32::NAN;
                }
                let h: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.05).sin()).collect();
                let (a, b) = (Mat::rm(&w, m, k), Mat::rm(&x, k, n));
                let mut z = vec![0.0; m * n];
                dense(a, &bias, b, MatMut::rm(&mut z, m, n));
                let mut sine = z.clone();
                simd::sin_in_place(&mut sine);
                let mut merged = h.clone();
                simd::sin_half_sum(&mut merged, &z);
                if scale > 1.0 {
                    assert!(z.iter().any(|v| v.abs() > simd::REDUCTION_LIMIT));
                }
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let check = |end: End, want: &[f32], run: &dyn Fn(&mut [f32])| {
                    let mut y = if end == End::HalfSumSine {
                        h.clone()
                    } else {
                        vec![f32::NAN; m * n]
                    };
                    run(&mut y);
                    assert_eq!(bits(&y), bits(want), "{end:?} {m}×{k}×{n} scale {scale}");
                };
                for (end, want) in [(End::Sine, &sine), (End::HalfSumSine, &merged)] {
                    check(end, want, &|y| {
                        dense_then(a, &bias, b, MatMut::rm(y, m, n), end);
                    });
                    // The same weights as a transposed (strided) view.
                    let wt: Vec<f32> = (0..k * m).map(|i| w[(i % m) * k + i / m]).collect();
                    check(end, want, &|y| {
                        let at = Mat::rm(&wt, k, m).t();
                        dense_then(at, &bias, b, MatMut::rm(y, m, n), end);
                    });
                    let start = Start::RowBias(&bias);
                    let with = |y: &mut [f32], f: &dyn Fn(MatMut<'_>)| f(MatMut::rm(y, m, n));
                    macro_rules! variant {
                        ($s:expr, $r:literal, $v:literal) => {
                            check(end, want, &|y| {
                                with(y, &|c| match end {
                                    End::Sine => row_blocks::<_, $r, $v, SINE>($s, a, b, start, c),
                                    _ => row_blocks::<_, $r, $v, HALF_SUM_SINE>($s, a, b, start, c),
                                })
                            })
                        };
                    }
                    variant!(Portable, 4, 4);
                    variant!(Scalar, 3, 1);
                    #[cfg(target_arch = "x86_64")]
                    {
                        if let Some(s) = crate::arch::Avx2::detect() {
                            variant!(s, 6, 2);
                        }
                        if let Some(s) = crate::arch::Avx512::detect() {
                            variant!(s, 8, 2);
                        }
                    }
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
            assert_product(
                &c,
                (m, n, p),
                |i, l| a[i * n + l],
                |l, j| b[j * n + l],
                |dot, i, j| dot + f64::from(beta) * f64::from(c0[i * p + j]),
                1e-4,
            );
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
