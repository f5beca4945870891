//! The lossy compressors a user would pick instead of nif, at the same compression ratio, in the
//! same run: SZ3, ZFP, SPERR and TTHRESH through their Rust crates (feature `baselines`, which
//! builds their C/C++ sources and needs `cmake`, `libclang-dev` and `libzstd-dev`).
//!
//! - Structured grids are compressed as the 3-D array they are (x fastest).
//! - Unstructured data is compressed as the paper did: the value array in file order, 1-D.
//!   Those values are useless without their positions, so every row also counts the bytes of the
//!   coordinates they still need (12 per point, f32, stored raw) in `byte_ratio`. TTHRESH needs
//!   a 3-D array and has no row there.
//!
//! A ratio γ is nif's: samples per f32 parameter, so the byte budget of the compressed values is
//! `4 n / γ`. Each method searches its own quality knob (SZ3's absolute bound, ZFP's tolerance or
//! rate, SPERR's bits per value, TTHRESH's target PSNR) for the best quality that fits in that
//! budget, then decompresses and measures what it got with nif's own metrics (PSNR on the range
//! mapped to [−1, 1], max and mean |error| in those units).
//!
//! ZFP is driven through `zfp-sys` (the only maintained binding); its few FFI calls live in
//! `zfp`, the crate's one `unsafe` module.

use std::path::Path;
use std::time::Instant;

use nif_train::Dataset;
use nif_train::readers::{ReadOptions, read};
use nif_train::train::psnr_db;
use serde::Serialize;

use crate::{Error, Result};

/// A baseline compressor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    /// SZ3 (prediction + quantisation), absolute error bound.
    Sz3,
    /// ZFP, the better of fixed-accuracy and fixed-rate at the budget.
    Zfp,
    /// SPERR (wavelets + SPECK), bits per value.
    Sperr,
    /// TTHRESH (Tucker decomposition), target PSNR; 3-D arrays only.
    Tthresh,
}

impl Method {
    /// Every method, in table order.
    pub const ALL: [Method; 4] = [Method::Sz3, Method::Zfp, Method::Sperr, Method::Tthresh];

    /// Its name in tables and charts.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sz3 => "SZ3",
            Self::Zfp => "ZFP",
            Self::Sperr => "SPERR",
            Self::Tthresh => "TTHRESH",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Method::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                Error::BadInput(format!(
                    "unknown baseline {s:?} (choose from sz3, zfp, sperr, tthresh)"
                ))
            })
    }
}

/// One method at one ratio.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BaselineRow {
    /// `SZ3`, `ZFP`, `SPERR`, `TTHRESH`.
    pub method: String,
    /// The ratio asked for (nif's γ).
    pub ratio_target: f64,
    /// The ratio reached on the values: `4 n / bytes` (comparable with nif's γ).
    pub ratio: f64,
    /// Compressed bytes of the values.
    pub bytes: usize,
    /// Bytes of the coordinates the values still need (0 for a grid).
    pub coordinate_bytes: usize,
    /// Source bytes (values and coordinates) over stored bytes (compressed values and
    /// coordinates): nif's `byte_ratio`.
    pub byte_ratio: f64,
    /// PSNR, dB, on the value range mapped to [−1, 1] (as `nif compress` reports it).
    pub psnr_db: f64,
    /// Largest |error|, normalised units.
    pub max_abs_error: f64,
    /// Mean |error|, normalised units.
    pub mean_abs_error: f64,
    /// Seconds to compress at the chosen setting (not counting the search).
    pub compress_seconds: f64,
    /// Seconds to decompress.
    pub decompress_seconds: f64,
    /// The setting found (`abs 1.2e-3`, `rate 0.64`, …).
    pub setting: String,
    /// `grid NX×NY×NZ` or `file order`.
    pub layout: String,
    /// Why there is no result, if there is none (then the numbers are 0).
    pub error: Option<String>,
}

/// Reads the dataset whose values the baselines compress (`.vti`, `.vtu`, `.vtk`, `.npy`, or a
/// headerless `.raw`/`.bin` by `opts.raw`); `opts.field` names its point array (`None`: the
/// first, as `nif compress`).
///
/// # Errors
/// [`Error::BadInput`] for a file that is not there, or an OBJ surface (it has no values; its
/// domain is measured by `nif eval --domain-baselines`); [`Error::Read`] for a file that cannot
/// be read.
pub fn read_dataset(input: &Path, opts: &ReadOptions) -> Result<Dataset> {
    if !input.exists() {
        return Err(Error::BadInput(format!(
            "{}: no such file",
            input.display()
        )));
    }
    if input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
    {
        return Err(Error::BadInput(format!(
            "{}: a surface has no values to compress; the baselines take a dataset (.vti, .vtu, \
             .vtk, .npy). For its domain, `nif eval FILE.nif --source {} --domain-baselines`",
            input.display(),
            input.display()
        )));
    }
    read(input, opts).map_err(|source| Error::Read {
        path: input.to_path_buf(),
        source,
    })
}

/// The array a baseline compresses.
struct Array<'a> {
    values: &'a [f32],
    /// x fastest; `None` for file order.
    dims: Option<[usize; 3]>,
}

/// Runs every `method` at every ratio on the dataset's values.
///
/// # Errors
/// [`Error::BadInput`] for an empty dataset, non-finite values or a ratio that is not a positive
/// number. A method that cannot reach a ratio gets a row with `error` set instead.
pub fn run(ds: &Dataset, ratios: &[f64], methods: &[Method]) -> Result<Vec<BaselineRow>> {
    let n = ds.values.len();
    if n == 0 {
        return Err(Error::BadInput("the dataset has no samples".into()));
    }
    if let Some(i) = ds.values.iter().position(|v| !v.is_finite()) {
        return Err(Error::BadInput(format!(
            "sample {i} is {}: the baselines need finite values",
            ds.values[i]
        )));
    }
    if let Some(r) = ratios.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
        return Err(Error::BadInput(format!(
            "ratio {r} must be a positive number"
        )));
    }
    let dims = ds
        .grid
        .map(|g| g.dims)
        .filter(|d| d.iter().product::<usize>() == n);
    let array = Array {
        values: &ds.values,
        dims,
    };
    let coordinate_bytes = if dims.is_some() { 0 } else { 12 * n };
    let (lo, hi) = ds
        .values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let range = f64::from(hi - lo);
    let layout = match dims {
        Some([x, y, z]) => format!("grid {x}×{y}×{z}"),
        None => "file order".to_owned(),
    };
    let mut rows = Vec::new();
    for &ratio in ratios {
        let budget = ((4 * n) as f64 / ratio).floor() as usize;
        for &m in methods {
            let mut row = BaselineRow {
                method: m.name().to_owned(),
                ratio_target: ratio,
                coordinate_bytes,
                layout: layout.clone(),
                ..Default::default()
            };
            match compress_within(m, &array, budget, range) {
                Ok(c) => {
                    let started = Instant::now();
                    let decoded = decompress(m, &array, &c.bytes);
                    row.decompress_seconds = started.elapsed().as_secs_f64();
                    match decoded {
                        Ok(d) if d.len() == n => {
                            let e = errors(&ds.values, &d, range);
                            row.bytes = c.bytes.len();
                            row.ratio = (4 * n) as f64 / row.bytes as f64;
                            row.byte_ratio = (4 * n + coordinate_bytes) as f64
                                / (row.bytes + coordinate_bytes) as f64;
                            row.psnr_db = e.0;
                            row.max_abs_error = e.1;
                            row.mean_abs_error = e.2;
                            row.compress_seconds = c.seconds;
                            row.setting = c.setting;
                        }
                        Ok(d) => {
                            row.error = Some(format!("decoded {} of {n} values", d.len()));
                        }
                        Err(e) => row.error = Some(e),
                    }
                }
                Err(e) => row.error = Some(e),
            }
            rows.push(row);
        }
    }
    Ok(rows)
}

/// (PSNR dB, max |e|, mean |e|), errors in units of the range mapped to [−1, 1].
fn errors(truth: &[f32], got: &[f32], range: f64) -> (f64, f64, f64) {
    let scale = if range > 0.0 { 2.0 / range } else { 1.0 };
    let (mut se, mut ae, mut me) = (0.0f64, 0.0f64, 0.0f64);
    for (&t, &g) in truth.iter().zip(got) {
        let e = (f64::from(g) - f64::from(t)).abs() * scale;
        let e = if e.is_finite() { e } else { f64::INFINITY };
        se += e * e;
        ae += e;
        me = me.max(e);
    }
    let n = truth.len().max(1) as f64;
    (psnr_db(se / n), me, ae / n)
}

/// A compressed array and how it was made.
struct Compressed {
    bytes: Vec<u8>,
    seconds: f64,
    setting: String,
}

/// The largest knob `q` in `[lo, hi]` (output grows with `q`) whose output fits `budget`, by
/// bisection; the output at that knob.
fn largest_fitting(
    budget: usize,
    lo: f64,
    hi: f64,
    mut f: impl FnMut(f64) -> std::result::Result<Vec<u8>, String>,
) -> std::result::Result<(f64, Vec<u8>), String> {
    let smallest = f(lo)?;
    if smallest.len() > budget {
        return Err(format!(
            "cannot reach the ratio: its smallest output is {} bytes, the budget {budget}",
            smallest.len()
        ));
    }
    let top = f(hi)?;
    if top.len() <= budget {
        return Ok((hi, top));
    }
    let (mut a, mut b, mut best) = (lo, hi, smallest);
    let mut best_q = lo;
    for _ in 0..24 {
        let mid = 0.5 * (a + b);
        let out = f(mid)?;
        if out.len() <= budget {
            a = mid;
            best = out;
            best_q = mid;
        } else {
            b = mid;
        }
    }
    Ok((best_q, best))
}

/// A method's knob, as found by the search.
#[derive(Clone, Copy, Debug)]
enum Setting {
    /// SZ3 absolute error bound.
    Sz3Abs(f64),
    /// ZFP fixed-accuracy tolerance.
    ZfpAccuracy(f64),
    /// ZFP fixed rate, bits per value.
    ZfpRate(f64),
    /// SPERR bits per value.
    SperrBpp(f64),
    /// TTHRESH target PSNR.
    TthreshPsnr(f64),
}

impl std::fmt::Display for Setting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sz3Abs(b) => write!(f, "abs {b:.3e}"),
            Self::ZfpAccuracy(t) => write!(f, "accuracy {t:.3e}"),
            Self::ZfpRate(r) => write!(f, "rate {r:.4}"),
            Self::SperrBpp(b) => write!(f, "bpp {b:.4}"),
            Self::TthreshPsnr(p) => write!(f, "psnr {p:.2}"),
        }
    }
}

fn compress_at(a: &Array<'_>, s: Setting) -> std::result::Result<Vec<u8>, String> {
    match s {
        Setting::Sz3Abs(b) => sz3_compress(a, b),
        Setting::ZfpAccuracy(t) => zfp::compress(a, zfp::Mode::Accuracy(t)),
        Setting::ZfpRate(r) => zfp::compress(a, zfp::Mode::Rate(r)),
        Setting::SperrBpp(b) => sperr_compress(a, b),
        Setting::TthreshPsnr(p) => tthresh_compress(a, p),
    }
}

/// The best setting of `m` whose output fits `budget`.
fn search(
    m: Method,
    a: &Array<'_>,
    budget: usize,
    range: f64,
) -> std::result::Result<Setting, String> {
    let range = if range > 0.0 { range } else { 1.0 };
    // Each knob is mapped so that the output grows with q.
    let best = |lo: f64, hi: f64, at: &dyn Fn(f64) -> Setting| {
        largest_fitting(budget, lo, hi, |q| compress_at(a, at(q))).map(|(q, b)| (at(q), b))
    };
    let sz3_abs = |q: f64| Setting::Sz3Abs(range * 10f64.powf(-q));
    let zfp_acc = |q: f64| Setting::ZfpAccuracy(range * 10f64.powf(-q));
    Ok(match m {
        Method::Sz3 => best(0.0, 9.0, &sz3_abs)?.0,
        Method::Zfp => {
            // Fixed accuracy and fixed rate are both searched; the more accurate one is kept.
            let acc = best(0.0, 9.0, &zfp_acc);
            let rate = best(0.0, 32.0, &Setting::ZfpRate);
            let psnr = |r: &std::result::Result<(Setting, Vec<u8>), String>| {
                let (_, bytes) = r.as_ref().ok()?;
                let d = zfp::decompress(a, bytes).ok()?;
                Some(errors(a.values, &d, range).0)
            };
            match (psnr(&acc), psnr(&rate)) {
                (Some(x), y) if y.is_none_or(|y| x >= y) => acc?.0,
                (_, Some(_)) => rate?.0,
                _ => return Err(acc.err().unwrap_or_default()),
            }
        }
        Method::Sperr => best(-12.0, 5.0, &|q| Setting::SperrBpp(2f64.powf(q)))?.0,
        Method::Tthresh => {
            if a.dims.is_none() {
                return Err("TTHRESH needs a 3-D array; unstructured values are 1-D".into());
            }
            best(1.0, 200.0, &Setting::TthreshPsnr)?.0
        }
    })
}

fn compress_within(
    m: Method,
    a: &Array<'_>,
    budget: usize,
    range: f64,
) -> std::result::Result<Compressed, String> {
    let setting = search(m, a, budget, range)?;
    // Compressed once more at the chosen setting, timed.
    let started = Instant::now();
    let bytes = compress_at(a, setting)?;
    Ok(Compressed {
        bytes,
        seconds: started.elapsed().as_secs_f64(),
        setting: setting.to_string(),
    })
}

fn decompress(m: Method, a: &Array<'_>, bytes: &[u8]) -> std::result::Result<Vec<f32>, String> {
    match m {
        Method::Sz3 => sz3::decompress::<f32, _>(bytes)
            .map(|(_, d)| d.into_data())
            .map_err(|e| format!("SZ3: {e}")),
        // ZFP's header holds the mode; the stream is read back with it.
        Method::Zfp => zfp::decompress(a, bytes),
        Method::Sperr => sperr_decompress(a, bytes),
        Method::Tthresh => match tthresh_decompress(bytes) {
            Ok((tthresh::Buffer::F32(v), _)) => Ok(v),
            Ok(_) => Err("TTHRESH decoded another type".into()),
            Err(e) => Err(format!("TTHRESH: {e}")),
        },
    }
}

fn sz3_compress(a: &Array<'_>, bound: f64) -> std::result::Result<Vec<u8>, String> {
    let data = a.values;
    let builder = sz3::DimensionedData::build(&data);
    let built = match a.dims {
        // SZ3 lists the slowest axis first; axes of length 1 are dropped (SZ3 refuses them).
        Some([x, y, z]) => [z, y, x]
            .into_iter()
            .filter(|&d| d > 1)
            .try_fold(builder, |b, d| b.dim(d))
            .and_then(|b| b.finish()),
        None => builder.remainder_dim(),
    }
    .map_err(|e| format!("SZ3: {e}"))?;
    sz3::compress(&built, sz3::ErrorBound::Absolute(bound)).map_err(|e| format!("SZ3: {e}"))
}

/// SPERR takes 2-D or 3-D arrays; 1-D values go in as one row.
fn sperr_compress(a: &Array<'_>, bpp: f64) -> std::result::Result<Vec<u8>, String> {
    let mode = sperr::CompressionMode::BitsPerPixel { bpp };
    match a.dims {
        Some([x, y, z]) => {
            let view = ndarray::ArrayView3::from_shape((z, y, x), a.values)
                .map_err(|e| format!("SPERR: {e}"))?;
            sperr::compress_3d(view, mode, (z.min(256), y.min(256), x.min(256)))
        }
        None => {
            let view = ndarray::ArrayView2::from_shape((1, a.values.len()), a.values)
                .map_err(|e| format!("SPERR: {e}"))?;
            sperr::compress_2d(view, mode)
        }
    }
    .map_err(|e| format!("SPERR: {e}"))
}

fn sperr_decompress(a: &Array<'_>, bytes: &[u8]) -> std::result::Result<Vec<f32>, String> {
    let n = a.values.len();
    let mut out = vec![0f32; n];
    match a.dims {
        Some([x, y, z]) => {
            let view = ndarray::ArrayViewMut3::from_shape((z, y, x), &mut out)
                .map_err(|e| format!("SPERR: {e}"))?;
            sperr::decompress_into_3d(bytes, view)
        }
        None => {
            let view = ndarray::ArrayViewMut2::from_shape((1, n), &mut out)
                .map_err(|e| format!("SPERR: {e}"))?;
            sperr::decompress_into_2d(bytes, view)
        }
    }
    .map_err(|e| format!("SPERR: {e}"))?;
    Ok(out)
}

fn tthresh_decompress(
    bytes: &[u8],
) -> std::result::Result<(tthresh::Buffer, Vec<usize>), tthresh::Error> {
    let _quiet = gag::Gag::stdout().ok();
    tthresh::decompress(bytes, false, false)
}

fn tthresh_compress(a: &Array<'_>, psnr: f64) -> std::result::Result<Vec<u8>, String> {
    let dims = a.dims.ok_or("TTHRESH needs a 3-D array")?;
    // TTHRESH prints its bit counts to stdout even when not verbose, which would corrupt
    // `nif baselines --json`; silenced for the call (if stdout is already gagged, left as is).
    let _quiet = gag::Gag::stdout().ok();
    tthresh::compress(
        a.values,
        &dims,
        tthresh::ErrorBound::PSNR(psnr),
        false,
        false,
    )
    .map_err(|e| format!("TTHRESH: {e}"))
}

/// ZFP through its C API.
#[allow(unsafe_code)]
mod zfp {
    use super::Array;
    use zfp_sys::*;

    /// A ZFP mode.
    #[derive(Clone, Copy, Debug)]
    pub(super) enum Mode {
        /// Fixed accuracy: absolute tolerance.
        Accuracy(f64),
        /// Fixed rate: bits per value.
        Rate(f64),
    }

    /// A field and a stream over `values` (never written through when compressing).
    struct Handles {
        field: *mut zfp_field,
        zfp: *mut zfp_stream,
        stream: *mut bitstream,
    }

    impl Handles {
        fn new(a: &Array<'_>, values: *mut f32, buffer: &mut [u8]) -> Option<Self> {
            let ptr = values.cast::<std::ffi::c_void>();
            let t = zfp_type_zfp_type_float;
            // SAFETY: `values` points at `a.values.len()` floats and outlives the handles
            // (both are owned by the caller's frame); the sizes match that length.
            let field = unsafe {
                match a.dims {
                    Some([x, y, z]) => zfp_field_3d(ptr, t, x, y, z),
                    None => zfp_field_1d(ptr, t, a.values.len()),
                }
            };
            if field.is_null() {
                return None;
            }
            // SAFETY: a null bitstream is allowed and set below; `buffer` outlives the stream.
            unsafe {
                let zfp = zfp_stream_open(std::ptr::null_mut());
                let stream = stream_open(buffer.as_mut_ptr().cast(), buffer.len());
                zfp_stream_set_bit_stream(zfp, stream);
                zfp_stream_rewind(zfp);
                Some(Self { field, zfp, stream })
            }
        }

        fn dims(a: &Array<'_>) -> u32 {
            if a.dims.is_some() { 3 } else { 1 }
        }
    }

    impl Drop for Handles {
        fn drop(&mut self) {
            // SAFETY: each handle was opened by `new` and is closed once.
            unsafe {
                zfp_field_free(self.field);
                zfp_stream_close(self.zfp);
                stream_close(self.stream);
            }
        }
    }

    /// Sets the mode on an open stream.
    ///
    /// # Safety
    /// `zfp` must be an open stream.
    unsafe fn set_mode(zfp: *mut zfp_stream, a: &Array<'_>, mode: Mode) {
        // SAFETY: the caller's promise.
        unsafe {
            match mode {
                Mode::Accuracy(tol) => {
                    zfp_stream_set_accuracy(zfp, tol);
                }
                Mode::Rate(rate) => {
                    zfp_stream_set_rate(zfp, rate, zfp_type_zfp_type_float, Handles::dims(a), 0);
                }
            }
        }
    }

    /// Compressed bytes with a full ZFP header (which records the mode).
    pub(super) fn compress(a: &Array<'_>, mode: Mode) -> Result<Vec<u8>, String> {
        // ZFP only reads the field when compressing; it still wants a mutable pointer.
        let mut values = a.values.to_vec();
        // The worst case of the mode sizes the buffer (fixed accuracy can exceed the raw size).
        let mut probe = [0u8; 64];
        let max = {
            let h = Handles::new(a, values.as_mut_ptr(), &mut probe).ok_or("ZFP: no field")?;
            // SAFETY: the handles are valid (see `Handles::new`).
            unsafe {
                set_mode(h.zfp, a, mode);
                zfp_stream_maximum_size(h.zfp, h.field)
            }
        };
        let mut buffer = vec![0u8; max + 64];
        let h = Handles::new(a, values.as_mut_ptr(), &mut buffer).ok_or("ZFP: no field")?;
        // SAFETY: the handles are valid and the buffer holds the maximum size ZFP can write.
        let size = unsafe {
            set_mode(h.zfp, a, mode);
            if zfp_write_header(h.zfp, h.field, ZFP_HEADER_FULL) == 0 {
                return Err("ZFP: could not write the header".into());
            }
            zfp_compress(h.zfp, h.field)
        };
        drop(h);
        if size == 0 {
            return Err("ZFP: compression failed".into());
        }
        buffer.truncate(size);
        Ok(buffer)
    }

    /// Decompresses bytes written by [`compress`], reading the mode from the header.
    pub(super) fn decompress(a: &Array<'_>, bytes: &[u8]) -> Result<Vec<f32>, String> {
        let mut out = vec![0f32; a.values.len()];
        // ZFP reads past the end of the stream by up to one word.
        let mut buffer = bytes.to_vec();
        buffer.resize(bytes.len() + 64, 0);
        let h = Handles::new(a, out.as_mut_ptr(), &mut buffer).ok_or("ZFP: no field")?;
        // SAFETY: as in `compress`; `out` has room for every value of the field.
        unsafe {
            if zfp_read_header(h.zfp, h.field, ZFP_HEADER_FULL) == 0 {
                return Err("ZFP: bad header".into());
            }
            if zfp_decompress(h.zfp, h.field) == 0 {
                return Err("ZFP: decompression failed".into());
            }
        }
        drop(h);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_train::GridInfo;

    /// A smooth 3-D field on a 40×36×32 grid (TTHRESH's fixed overhead needs some size).
    fn grid() -> Dataset {
        let dims = [40, 36, 32];
        let mut ds = Dataset {
            grid: Some(GridInfo {
                dims,
                origin: [0.0; 3],
                spacing: [1.0; 3],
            }),
            ..Default::default()
        };
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let p = [x as f32, y as f32, z as f32];
                    ds.points.push(p);
                    ds.values
                        .push((p[0] * 0.3).sin() * (p[1] * 0.2).cos() + 0.05 * p[2]);
                }
            }
        }
        ds
    }

    #[test]
    fn every_method_fits_the_budget_and_decodes_close() {
        let ds = grid();
        let n = ds.values.len();
        // TTHRESH's smallest output here is about 6.7 kB (ratio ~27), so stay below that.
        let rows = run(&ds, &[4.0, 16.0], &Method::ALL).unwrap();
        assert_eq!(rows.len(), 8);
        for r in &rows {
            assert!(r.error.is_none(), "{r:?}");
            assert!(r.bytes <= (4 * n) / r.ratio_target as usize, "{r:?}");
            assert!(r.ratio >= r.ratio_target, "{r:?}");
            // A smooth field at ratio ≤ 16 is far better than noise (PSNR of a constant guess
            // is about 10 dB here).
            assert!(r.psnr_db > 20.0, "{r:?}");
            assert!(r.max_abs_error < 1.0, "{r:?}");
            assert_eq!(r.coordinate_bytes, 0);
        }
        // A looser budget is at least as accurate, method by method.
        for m in Method::ALL {
            let at = |g: f64| {
                rows.iter()
                    .find(|r| r.method == m.name() && r.ratio_target == g)
                    .unwrap()
                    .psnr_db
            };
            assert!(
                at(4.0) >= at(16.0) - 0.5,
                "{m:?}: {} < {}",
                at(4.0),
                at(16.0)
            );
        }
    }

    #[test]
    fn file_order_counts_coordinates_and_skips_tthresh() {
        let mut ds = grid();
        ds.grid = None;
        let n = ds.values.len();
        // 1-D ZFP spends at least 9 bits on every block of 4 floats: it cannot pass ratio ~14.
        let rows = run(&ds, &[8.0], &Method::ALL).unwrap();
        for r in &rows {
            assert_eq!(r.coordinate_bytes, 12 * n);
            assert_eq!(r.layout, "file order");
            if r.method == "TTHRESH" {
                assert!(r.error.as_deref().unwrap().contains("3-D"), "{r:?}");
            } else {
                assert!(r.error.is_none(), "{r:?}");
                // Coordinates dominate: the byte ratio cannot pass 16 / 12.
                assert!(r.byte_ratio > 1.0 && r.byte_ratio < 16.0 / 12.0, "{r:?}");
                assert!(r.psnr_db > 20.0, "{r:?}");
            }
        }
    }

    #[test]
    fn unreachable_ratio_is_a_row_not_a_panic() {
        let ds = grid();
        let rows = run(&ds, &[1e7], &[Method::Sz3]).unwrap();
        assert!(rows[0].error.as_deref().unwrap().contains("cannot reach"));
    }

    #[test]
    fn bad_input_is_refused() {
        let mut ds = grid();
        assert!(run(&ds, &[0.0], &[Method::Sz3]).is_err());
        ds.values[3] = f32::NAN;
        let e = run(&ds, &[10.0], &[Method::Sz3]).unwrap_err().to_string();
        assert!(e.contains("sample 3"), "{e}");
        assert!("zfp".parse::<Method>().is_ok());
        assert!("gzip".parse::<Method>().is_err());
    }
}
