//! Headerless raw binary volumes: `dims[0] × dims[1] × dims[2]` little-endian samples, x
//! fastest, then y, then z (the layout of most "`.raw`" volume downloads). The grid has origin 0
//! and spacing 1.

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use super::Source;
use crate::dataset::Dataset;
use crate::{Error, Result};

/// The sample type of a raw file (little endian).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RawType {
    /// 32-bit float.
    F32,
    /// 64-bit float.
    F64,
    /// Unsigned byte.
    U8,
    /// Unsigned 16-bit integer.
    U16,
    /// Signed 16-bit integer.
    I16,
    /// Signed 32-bit integer.
    I32,
}

impl RawType {
    /// Every type, for help texts.
    pub const ALL: [Self; 6] = [
        Self::F32,
        Self::F64,
        Self::U8,
        Self::U16,
        Self::I16,
        Self::I32,
    ];

    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            Self::U8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::F32 | Self::I32 => 4,
            Self::F64 => 8,
        }
    }

    /// The short name (`f32`, `u8`, …), as [`FromStr`] accepts it.
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::F64 => "f64",
            Self::U8 => "u8",
            Self::U16 => "u16",
            Self::I16 => "i16",
            Self::I32 => "i32",
        }
    }

    /// Decodes little-endian samples.
    fn decode(self, bytes: &[u8]) -> Vec<f32> {
        let n = self.size();
        let it = bytes.chunks_exact(n);
        match self {
            Self::U8 => bytes.iter().map(|&b| f32::from(b)).collect(),
            Self::U16 => it
                .map(|c| f32::from(u16::from_le_bytes([c[0], c[1]])))
                .collect(),
            Self::I16 => it
                .map(|c| f32::from(i16::from_le_bytes([c[0], c[1]])))
                .collect(),
            Self::I32 => it
                .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32)
                .collect(),
            Self::F32 => it
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            Self::F64 => it
                .map(|c| f64::from_le_bytes(std::array::from_fn(|k| c[k])) as f32)
                .collect(),
        }
    }
}

impl fmt::Display for RawType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RawType {
    type Err = Error;

    /// Accepts `f32`/`float32`/`float`, `f64`/`float64`/`double`, `u8`/`uint8`, `u16`/`uint16`,
    /// `i16`/`int16`, `i32`/`int32`, any case.
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s.to_ascii_lowercase().as_str() {
            "f32" | "float32" | "float" => Self::F32,
            "f64" | "float64" | "double" => Self::F64,
            "u8" | "uint8" => Self::U8,
            "u16" | "uint16" => Self::U16,
            "i16" | "int16" => Self::I16,
            "i32" | "int32" => Self::I32,
            _ => {
                return Err(Error::BadInput(format!(
                    "unknown raw sample type {s:?} (use one of {})",
                    Self::ALL.map(Self::name).join(", ")
                )));
            }
        })
    }
}

/// Reads a raw volume of `dims` samples of `dtype`; `field` names the values.
pub fn read_raw(path: &Path, dims: [usize; 3], dtype: RawType, field: &str) -> Result<Dataset> {
    read_raw_source(Source::File(path), dims, dtype, field)
}

/// [`read_raw`] from a file or from memory. The size is checked before anything is read.
pub(super) fn read_raw_source(
    src: Source<'_>,
    dims: [usize; 3],
    dtype: RawType,
    field: &str,
) -> Result<Dataset> {
    let path = src.path();
    let n = dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&n| n > 0)
        .ok_or_else(|| {
            Error::BadInput(format!(
                "{}: bad raw dimensions {dims:?} (each must be at least 1, and their product \
                 must be a number of samples this machine can address)",
                path.display()
            ))
        })?;
    let expected = n.checked_mul(dtype.size()).ok_or_else(|| {
        Error::BadInput(format!(
            "{}: raw dimensions {dims:?} are too large",
            path.display()
        ))
    })?;
    let found = src.len()?;
    if found != expected as u64 {
        return Err(Error::BadInput(format!(
            "{}: expected {expected} bytes ({} × {} × {} samples of {dtype}, {} byte(s) each), \
             found {found}",
            path.display(),
            dims[0],
            dims[1],
            dims[2],
            dtype.size()
        )));
    }
    crate::memory::ensure(
        path,
        (dtype.size() as u64 + crate::memory::GRID_SAMPLE) * n as u64,
        &format!("reading this grid ({n} samples)"),
    )?;
    let values = dtype.decode(&src.bytes()?);
    Ok(super::grid_dataset(
        path,
        dims,
        [0.0; 3],
        [1.0; 3],
        values,
        field.to_owned(),
    ))
}
