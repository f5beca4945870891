//! Readers: every input format nif understands becomes one [`Dataset`] (points, one scalar value
//! per point, and the structure they came with), and OBJ files become [`TriMesh`](crate::TriMesh) boundaries.
//!
//! | extension | what | result |
//! |---|---|---|
//! | `.vti` | VTK XML ImageData (ascii, binary, appended base64 or raw, zlib; lz4 / lzma as vtkio decodes them) | grid |
//! | `.vtu` | VTK XML UnstructuredGrid (same encodings) | cells |
//! | `.vtk` | legacy VTK `STRUCTURED_POINTS` / `UNSTRUCTURED_GRID` | grid / cells |
//! | `.npy` | NumPy: a 3-D array (a grid, origin 0, spacing 1) or an N×4 table x, y, z, value | grid / point cloud |
//! | `.raw`, `.bin` | headerless little-endian samples, x fastest; needs dims and dtype | grid |
//! | `.obj` | triangle surface (boundary of a domain), through [`read_obj`] | [`TriMesh`](crate::TriMesh) |
//!
//! **Field selection** (`--field`): a point array by name (`Temp`); a component of a vector array
//! (`V:0`, `V:1`, `V:2`, or `V:x`, `V:y`, `V:z`) or its magnitude (`V:mag`). A vector array named
//! without a suffix gives its magnitude, as ParaView colours by default. With no field the first
//! point array is used, and [`ReadReport`] says which. nif models point data only: asking for a
//! cell array is an error that says so.
//!
//! **Cells**: tetrahedra, hexahedra, wedges and pyramids are kept; voxels (VTK type 11) become
//! hexahedra (their nodes reordered); 0-, 1- and 2-D cells (vertices, lines, triangles, quads,
//! …) are skipped and counted in [`ReadReport::skipped_cells`]; any other 3-D type (quadratic,
//! polyhedron, …) is an error naming the types and counts.
//!
//! Values of every numeric type are converted to `f32`; so are coordinates.
//!
//! **Memory**: a `.vtu` with raw appended arrays (uncompressed or zlib; VTK's and ParaView's
//! default) is streamed (`vtu_stream`): the dataset plus one block of the file, 109 B a point
//! for a tetrahedral mesh of ~6 cells a point, where vtkio's path held ~1.4 kB. A dataset larger
//! than the memory available is refused from its declared sizes before it is read (`.npy`, raw,
//! streamed `.vtu`).

mod cell_data;
mod fields;
mod npy;
mod obj;
mod raw;
mod vtk;
mod vtk_fixups;
mod vtu_stream;

use std::borrow::Cow;
use std::io::{BufRead, BufReader, Cursor};
use std::path::Path;

pub use obj::{read_obj, read_obj_bytes};
pub use raw::{RawType, read_raw};

use crate::dataset::{Dataset, GridInfo};
use crate::{Error, Result};

/// What [`read`] accepts, for error messages and `--help`.
pub const SUPPORTED_FORMATS: &str = ".vti (VTK ImageData), .vtu (VTK UnstructuredGrid), .vts \
     (VTK StructuredGrid), .vtr (VTK RectilinearGrid), .vtk (legacy VTK structured points, \
     structured, rectilinear or unstructured grid), .npy (NumPy 3-D array, or N×4 table of \
     x, y, z, value), .raw / .bin (little-endian samples, x fastest: give dims and dtype)";

/// How to read a dataset.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// The field to read (`Temp`, `V:mag`, `V:0`, …); `None` takes the first point array.
    /// For `.npy` and raw files, which hold one unnamed array, this only names it.
    pub field: Option<String>,
    /// Grid dimensions (x, y, z) and sample type of a headerless raw file.
    pub raw: Option<([usize; 3], RawType)>,
}

/// What a reader noticed that the user should hear about.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadReport {
    /// The field that was read (`Temp`, `V:mag`, …): the same as [`Dataset::field`].
    pub field: String,
    /// Whether the field was chosen by default (no `--field` given).
    pub field_was_default: bool,
    /// The point arrays in the file, as they can be asked for (vectors list their suffixes).
    pub point_arrays: Vec<String>,
    /// Cells that were skipped because they are not 3-D: (VTK type name, count).
    pub skipped_cells: Vec<(String, usize)>,
    /// Anything else worth saying (a vector read as its magnitude, a voxel conversion, …).
    pub warnings: Vec<String>,
}

impl ReadReport {
    /// One line per thing worth telling the user.
    pub fn messages(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.field_was_default {
            out.push(format!(
                "no field given: using the first point array, {:?} (available: {})",
                self.field,
                self.point_arrays.join(", ")
            ));
        }
        for (kind, count) in &self.skipped_cells {
            out.push(format!(
                "skipped {count} {kind} cell(s): nif models the volume, only 3-D cells are kept"
            ));
        }
        out.extend(self.warnings.iter().cloned());
        out
    }
}

/// Reads a dataset, choosing the reader by the file's extension (see the module docs).
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Dataset> {
    read_with_report(path, opts).map(|(ds, _)| ds)
}

/// [`read`], also returning what the reader noticed (default field, skipped cells, warnings).
pub fn read_with_report(path: &Path, opts: &ReadOptions) -> Result<(Dataset, ReadReport)> {
    read_source(Source::File(path), opts)
}

/// Reads a dataset held in memory, as [`read_with_report`] reads a file: `name` chooses the
/// reader by its extension and names the data in messages and in [`Dataset::source`]; nothing is
/// read from the file system (a multi-piece file's separate piece files excepted). The fuzz
/// targets and the bad-input tests enter here.
pub fn read_bytes(name: &Path, bytes: &[u8], opts: &ReadOptions) -> Result<(Dataset, ReadReport)> {
    read_source(Source::Memory { name, bytes }, opts)
}

/// Read + Seek, for a boxed reader.
pub(crate) trait ReadSeek: std::io::Read + std::io::Seek {}
impl<T: std::io::Read + std::io::Seek> ReadSeek for T {}

/// Where a reader's bytes come from: a file, or bytes already in memory.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Source<'a> {
    /// A file, read when a reader asks.
    File(&'a Path),
    /// Bytes in memory; `name` stands for their path in messages.
    Memory {
        /// What to call the bytes.
        name: &'a Path,
        /// The content.
        bytes: &'a [u8],
    },
}

impl<'a> Source<'a> {
    /// The path (or name) messages use.
    pub(crate) fn path(&self) -> &'a Path {
        match *self {
            Self::File(p) => p,
            Self::Memory { name, .. } => name,
        }
    }

    fn io(&self, source: std::io::Error) -> Error {
        Error::Io {
            path: self.path().to_path_buf(),
            error: source,
        }
    }

    /// The whole content.
    pub(crate) fn bytes(&self) -> Result<Cow<'a, [u8]>> {
        match *self {
            Self::File(p) => std::fs::read(p).map(Cow::Owned).map_err(|e| self.io(e)),
            Self::Memory { bytes, .. } => Ok(Cow::Borrowed(bytes)),
        }
    }

    /// The content's length in bytes, without reading it.
    pub(crate) fn len(&self) -> Result<u64> {
        match *self {
            Self::File(p) => std::fs::metadata(p)
                .map(|m| m.len())
                .map_err(|e| self.io(e)),
            Self::Memory { bytes, .. } => Ok(bytes.len() as u64),
        }
    }

    /// A reader that can seek, for readers that take only the parts of a file they need.
    pub(crate) fn seekable(&self) -> Result<Box<dyn ReadSeek + 'a>> {
        match *self {
            Self::File(p) => std::fs::File::open(p)
                .map(|f| Box::new(f) as Box<dyn ReadSeek>)
                .map_err(|e| self.io(e)),
            Self::Memory { bytes, .. } => Ok(Box::new(Cursor::new(bytes))),
        }
    }

    /// A buffered reader over the content.
    pub(crate) fn reader(&self) -> Result<Box<dyn BufRead + 'a>> {
        match *self {
            Self::File(p) => {
                let f = std::fs::File::open(p).map_err(|e| self.io(e))?;
                Ok(Box::new(BufReader::new(f)))
            }
            Self::Memory { bytes, .. } => Ok(Box::new(Cursor::new(bytes))),
        }
    }
}

fn read_source(src: Source<'_>, opts: &ReadOptions) -> Result<(Dataset, ReadReport)> {
    let path = src.path();
    let ext = extension(path).unwrap_or_default();
    let mut report = ReadReport::default();
    if opts.raw.is_some() && !matches!(ext.as_str(), "raw" | "bin") {
        report.warnings.push(format!(
            "--dims and --dtype are for headerless .raw and .bin files: ignored, {} says its own \
             shape and type",
            path.display()
        ));
    }
    let ds = match ext.as_str() {
        "vti" | "vtu" | "vts" | "vtr" | "vtk" => {
            vtk::read_vtk(src, opts.field.as_deref(), &mut report)?
        }
        "npy" => npy::read_npy(src, opts.field.as_deref(), &mut report)?,
        "raw" | "bin" => {
            let Some((dims, dtype)) = opts.raw else {
                return Err(Error::BadInput(format!(
                    "{}: a raw file has no header: give its dimensions and sample type \
                     (e.g. --dims 64,64,64 --dtype f32)",
                    path.display()
                )));
            };
            let field = opts.field.clone().unwrap_or_else(|| default_name(path));
            report.field_was_default = opts.field.is_none();
            report.point_arrays = vec![field.clone()];
            raw::read_raw_source(src, dims, dtype, &field)?
        }
        _ => {
            return Err(Error::UnknownFormat {
                path: path.to_path_buf(),
                hint: format!(
                    "extension {:?} is not one nif reads; supported: {SUPPORTED_FORMATS}; \
                     boundary surfaces: .obj",
                    if ext.is_empty() { "(none)" } else { &ext }
                ),
            });
        }
    };
    report.field.clone_from(&ds.field);
    Ok((ds, report))
}

/// The positions of a grid's points, x fastest, each `origin + index · spacing` rounded to `f32`
/// (the one place every grid reader computes them).
pub(crate) fn grid_points(g: &GridInfo) -> Vec<[f32; 3]> {
    let [nx, ny, nz] = g.dims;
    let mut points = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let ijk = [i, j, k];
                points.push(std::array::from_fn(|a| {
                    (g.origin[a] + ijk[a] as f64 * g.spacing[a]) as f32
                }));
            }
        }
    }
    points
}

/// The dataset of a grid of `dims` points from `origin` by `spacing`, `values` x fastest.
pub(crate) fn grid_dataset(
    path: &Path,
    dims: [usize; 3],
    origin: [f64; 3],
    spacing: [f64; 3],
    values: Vec<f32>,
    field: String,
) -> Dataset {
    let grid = GridInfo {
        dims,
        origin,
        spacing,
    };
    Dataset {
        points: grid_points(&grid),
        values,
        grid: Some(grid),
        cells: None,
        source: path.to_path_buf(),
        field,
    }
}

/// The extension of `path` in lower case (`None` without one, or one that is not UTF-8): what
/// picks a file's reader.
pub(crate) fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}

/// The name given to the one unnamed array of an `.npy` or raw file: the file's stem.
fn default_name(path: &Path) -> String {
    path.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("values")
        .to_owned()
}

#[cfg(test)]
mod tests;
