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

use std::io::BufReader;
use std::path::Path;

use npyz::{DType, NpyFile, Order, TypeChar};

use super::ReadReport;
use crate::dataset::{Dataset, GridInfo};
use crate::{Error, Result};

/// Reads an `.npy` file (see the module docs for the layouts).
pub(super) fn read_npy(
    path: &Path,
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Dataset> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let parse = |problem: String| Error::Parse {
        path: path.to_path_buf(),
        problem,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let npy = NpyFile::new(BufReader::new(file))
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
    let data: Vec<f32> = match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 4) => npy.into_vec::<f32>().map_err(io)?,
        (TypeChar::Float, 8) => conv(npy.into_vec::<f64>().map_err(io)?, |v| v as f32),
        (TypeChar::Uint, 1) => conv(npy.into_vec::<u8>().map_err(io)?, f32::from),
        (TypeChar::Uint, 2) => conv(npy.into_vec::<u16>().map_err(io)?, f32::from),
        (TypeChar::Uint, 4) => conv(npy.into_vec::<u32>().map_err(io)?, |v| v as f32),
        (TypeChar::Uint, 8) => conv(npy.into_vec::<u64>().map_err(io)?, |v| v as f32),
        (TypeChar::Int, 1) => conv(npy.into_vec::<i8>().map_err(io)?, f32::from),
        (TypeChar::Int, 2) => conv(npy.into_vec::<i16>().map_err(io)?, f32::from),
        (TypeChar::Int, 4) => conv(npy.into_vec::<i32>().map_err(io)?, |v| v as f32),
        (TypeChar::Int, 8) => conv(npy.into_vec::<i64>().map_err(io)?, |v| v as f32),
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
            if data.is_empty() {
                return Err(Error::BadInput(format!(
                    "{}: the array {shape:?} is empty",
                    path.display()
                )));
            }
            let mut points = Vec::with_capacity(data.len());
            for k in 0..dims[2] {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        points.push([i as f32, j as f32, k as f32]);
                    }
                }
            }
            Ok(Dataset {
                points,
                values: data,
                grid: Some(GridInfo {
                    dims,
                    origin: [0.0; 3],
                    spacing: [1.0; 3],
                }),
                cells: None,
                source: path.to_path_buf(),
                field: name,
            })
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

fn conv<T: Copy>(v: Vec<T>, f: impl Fn(T) -> f32) -> Vec<f32> {
    v.into_iter().map(f).collect()
}
