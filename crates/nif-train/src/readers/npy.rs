//! NumPy `.npy` files through `npyz`.
//!
//! - A **3-D array** is a grid with origin 0 and spacing 1. NumPy's default C order stores the
//!   *last* axis fastest, so an array `a[k, j, i]` of shape `(nz, ny, nx)` maps to x = i (the last
//!   axis), y = j, z = k: dims `[nx, ny, nz]`, and the file's order is already nif's x-fastest
//!   order. A Fortran-order array (`np.asfortranarray`) stores its *first* axis fastest, so for it
//!   x is axis 0: `a[i, j, k]`, dims `[shape[0], shape[1], shape[2]]`. Either way the point with
//!   value number n (in storage order) sits at n's x-fastest grid position.
//! - An **N×4 array** is a point cloud, one row per point: x, y, z, value.
//!
//! Sample types: f32, f64, u8, u16, u32, i8, i16, i32, i64, u64, either byte order.
//!
//! The header's shape is checked against the bytes that follow it before anything is read, so a
//! damaged header cannot make the reader allocate (or loop) for data the file does not hold; the
//! values are decoded straight into `f32`, one element at a time, into a vector sized once. The
//! header itself is checked before npyz sees it: its declared length against the file, at most
//! 10,000 bytes (NumPy's own limit), brackets nested at most 8 deep (npyz's dict grammar
//! backtracks exponentially on deep nesting).

use std::io::Read;

use npyz::{DType, NpyFile, Order, TypeChar};

use super::{ReadReport, Source};
use crate::dataset::Dataset;
use crate::{Error, Result};

/// Reads an `.npy` file (see the module docs for the layouts).
pub(super) fn read_npy(
    src: Source<'_>,
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Dataset> {
    let path = src.path();
    let parse = |problem: String| Error::Parse {
        path: path.to_path_buf(),
        problem,
    };
    let total = src.len()?;
    let mut reader = src.reader()?;
    let mut preamble = [0u8; 12];
    let got = read_up_to(&mut reader, &mut preamble).map_err(|e| parse(e.to_string()))?;
    let data_start = data_offset(&preamble[..got])
        .ok_or_else(|| parse("not a readable .npy file: no NumPy header (\\x93NUMPY)".into()))?;
    // npyz allocates the header's declared length before reading it (found by the fuzzer: a
    // 180-byte file declaring a 662 MB header), so the length is checked against the file first.
    if data_start > total {
        return Err(parse(format!(
            "the NumPy header declares {} header bytes but the file holds {total}: truncated, or \
             a damaged header",
            data_start - if preamble[6] == 1 { 10 } else { 12 }
        )));
    }
    // The header is a Python dict literal that npyz parses with a backtracking grammar
    // (py_literal): found by the fuzzer, a header of 120 unclosed `{` held `compress` for
    // minutes. NumPy's own reader refuses headers over 10,000 bytes for the same reason; nif
    // refuses those and any nesting deeper than a plain or structured array's header needs.
    let header_len = data_start as usize - got.min(data_start as usize);
    if header_len > MAX_HEADER_BYTES {
        return Err(parse(format!(
            "the NumPy header is {header_len} bytes; a NumPy header is at most \
             {MAX_HEADER_BYTES} (as numpy.load allows)"
        )));
    }
    let mut header = vec![0u8; header_len];
    let read = read_up_to(&mut reader, &mut header).map_err(|e| parse(e.to_string()))?;
    header.truncate(read);
    // The header text starts after the length field: inside the preamble for version 1.
    let start = if preamble[6] == 1 { 10 } else { 12 };
    let text: Vec<u8> = preamble[start.min(got)..got]
        .iter()
        .chain(&header)
        .copied()
        .collect();
    let depth = nesting_depth(&text);
    if depth > MAX_HEADER_NESTING {
        return Err(parse(format!(
            "the NumPy header nests brackets {depth} deep (a NumPy header needs at most \
             {MAX_HEADER_NESTING}): a damaged header"
        )));
    }
    // npyz multiplies the header's dimensions unchecked: with overflow checks on, a damaged
    // shape panics there. That panic is turned into the parse error it is.
    let npy = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        NpyFile::new((&preamble[..got]).chain(&header[..]).chain(reader))
    }))
    .map_err(|_| parse("the header's shape is too large to address".into()))?
    .map_err(|e| parse(format!("not a readable .npy file: {e}")))?;
    let shape: Vec<usize> = npy
        .shape()
        .iter()
        .map(|&d| usize::try_from(d))
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| parse("array too large".into()))?;
    let order = npy.order();
    let dtype = npy.dtype();
    let DType::Plain(ts) = &dtype else {
        return Err(parse(format!(
            "dtype {} is structured; nif reads plain numeric arrays",
            dtype.descr()
        )));
    };
    let count = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| parse(format!("the shape {shape:?} is too large to address")))?;
    let item = ts.size_field();
    let available = total.saturating_sub(data_start);
    let declared = (count as u64).checked_mul(item);
    if declared.is_none_or(|d| d > available) {
        return Err(parse(format!(
            "the header declares shape {shape:?} of {} ({} bytes) but only {available} bytes \
             follow it: truncated, or a damaged header",
            dtype.descr(),
            declared.map_or_else(|| "too many".to_owned(), |d| d.to_string())
        )));
    }
    // The decoded numbers (4 B each), then the points and values made of them.
    let samples = if shape.len() == 2 { count / 4 } else { count } as u64;
    crate::memory::ensure(
        path,
        4 * count as u64 + crate::memory::GRID_SAMPLE * samples,
        &format!("reading this array ({count} numbers)"),
    )?;
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        error: source,
    };
    let data: Vec<f32> = match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 4) => decode(npy, count, |v: f32| v).map_err(io)?,
        (TypeChar::Float, 8) => decode(npy, count, |v: f64| v as f32).map_err(io)?,
        (TypeChar::Uint, 1) => decode(npy, count, <f32 as From<u8>>::from).map_err(io)?,
        (TypeChar::Uint, 2) => decode(npy, count, <f32 as From<u16>>::from).map_err(io)?,
        (TypeChar::Uint, 4) => decode(npy, count, |v: u32| v as f32).map_err(io)?,
        (TypeChar::Uint, 8) => decode(npy, count, |v: u64| v as f32).map_err(io)?,
        (TypeChar::Int, 1) => decode(npy, count, <f32 as From<i8>>::from).map_err(io)?,
        (TypeChar::Int, 2) => decode(npy, count, <f32 as From<i16>>::from).map_err(io)?,
        (TypeChar::Int, 4) => decode(npy, count, |v: i32| v as f32).map_err(io)?,
        (TypeChar::Int, 8) => decode(npy, count, |v: i64| v as f32).map_err(io)?,
        _ => {
            return Err(parse(format!(
                "dtype {} is not supported (use f32, f64, u8, u16, u32, u64, i8, i16, i32, i64)",
                dtype.descr()
            )));
        }
    };
    let name = field.map_or_else(|| super::default_name(path), str::to_owned);
    report.field_was_default = field.is_none();
    report.point_arrays = vec![name.clone()];
    match shape.as_slice() {
        &[a, b, c] => {
            let dims = match order {
                Order::C => [c, b, a],
                Order::Fortran => [a, b, c],
            };
            if order == Order::Fortran {
                report.warnings.push(format!(
                    "a Fortran-order array of shape ({a}, {b}, {c}): its first axis is x \
                     (a[x, y, z], as a Fortran code writes u(i, j, k)); `np.asfortranarray` of a \
                     C-order a[z, y, x] is read transposed (save it with np.ascontiguousarray)"
                ));
            }
            if data.is_empty() {
                return Err(Error::BadInput(format!(
                    "{}: the array {shape:?} is empty",
                    path.display()
                )));
            }
            Ok(super::grid_dataset(
                path, dims, [0.0; 3], [1.0; 3], data, name,
            ))
        }
        &[n, 4] => {
            if n == 0 {
                return Err(Error::BadInput(format!(
                    "{}: the point table has no rows",
                    path.display()
                )));
            }
            // C order: rows are contiguous; Fortran order: columns are.
            let at = |row: usize, col: usize| match order {
                Order::C => data[row * 4 + col],
                Order::Fortran => data[col * n + row],
            };
            let points = (0..n).map(|r| [at(r, 0), at(r, 1), at(r, 2)]).collect();
            let values = (0..n).map(|r| at(r, 3)).collect();
            Ok(Dataset {
                points,
                values,
                grid: None,
                cells: None,
                source: path.to_path_buf(),
                field: name,
            })
        }
        other => Err(Error::BadInput(format!(
            "{}: array of shape {other:?}; nif reads a 3-D array (a grid, a[z, y, x] in C \
             order) or an N×4 table of x, y, z, value",
            path.display()
        ))),
    }
}

/// Fills `buf` as far as the reader allows; returns how many bytes it got.
/// The longest header nif reads: NumPy's own limit (`numpy.lib.format`'s `max_header_size`).
const MAX_HEADER_BYTES: usize = 10_000;

/// The deepest bracket nesting a header may have: the dict, a structured dtype's list of field
/// tuples, a field's sub-array shape tuple, and slack for nested structures.
const MAX_HEADER_NESTING: usize = 8;

/// The deepest nesting of `(`, `[` and `{` in `text`, outside quoted strings.
fn nesting_depth(text: &[u8]) -> usize {
    let (mut depth, mut deepest, mut quote) = (0usize, 0usize, None);
    for &c in text {
        match (quote, c) {
            (Some(q), _) if c == q => quote = None,
            (Some(_), _) => {}
            (None, b'\'' | b'"') => quote = Some(c),
            (None, b'(' | b'[' | b'{') => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            (None, b')' | b']' | b'}') => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    deepest
}

fn read_up_to(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..])? {
            0 => break,
            n => got += n,
        }
    }
    Ok(got)
}

/// Where the data starts, from the preamble: magic, version, then a 2-byte (version 1) or 4-byte
/// (versions 2 and 3) little-endian header length. `None` if this is not an `.npy` preamble.
fn data_offset(pre: &[u8]) -> Option<u64> {
    if pre.len() < 10 || &pre[..6] != b"\x93NUMPY" {
        return None;
    }
    match pre[6] {
        1 => Some(10 + u64::from(u16::from_le_bytes([pre[8], pre[9]]))),
        _ if pre.len() >= 12 => {
            Some(12 + u64::from(u32::from_le_bytes([pre[8], pre[9], pre[10], pre[11]])))
        }
        _ => None,
    }
}

/// The `count` elements of the file as `f32`, decoded one at a time into a vector sized once.
fn decode<T: npyz::Deserialize, R: Read>(
    npy: NpyFile<R>,
    count: usize,
    f: impl Fn(T) -> f32,
) -> std::io::Result<Vec<f32>> {
    let reader = npy
        .data::<T>()
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()))?;
    let mut out = Vec::with_capacity(count);
    for v in reader {
        out.push(f(v?));
    }
    Ok(out)
}
