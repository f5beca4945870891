//! Readers: every input format nif understands becomes one [`Dataset`] (points, one scalar value
//! per point, and the structure they came with), and OBJ files become [`TriMesh`] boundaries.
//!
//! | extension | what | result |
//! |---|---|---|
//! | `.vti` | VTK XML ImageData (ascii, binary, appended base64 or raw, zlib; lz4 / lzma as vtkio decodes them) | grid |
//! | `.vtu` | VTK XML UnstructuredGrid (same encodings) | cells |
//! | `.vtk` | legacy VTK `STRUCTURED_POINTS` / `UNSTRUCTURED_GRID` | grid / cells |
//! | `.npy` | NumPy: a 3-D array (a grid, origin 0, spacing 1) or an N×4 table x, y, z, value | grid / point cloud |
//! | `.raw`, `.bin` | headerless little-endian samples, x fastest; needs dims and dtype | grid |
//! | `.obj` | triangle surface (boundary of a domain), through [`read_obj`] | [`TriMesh`] |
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

mod fields;
mod npy;
mod obj;
mod raw;
mod vtk;
mod vtk_fixups;

use std::path::Path;

pub use obj::read_obj;
pub use raw::{RawType, read_raw};

use crate::dataset::Dataset;
use crate::{Error, Result};

/// What [`read`] accepts, for error messages and `--help`.
pub const SUPPORTED_FORMATS: &str = ".vti (VTK ImageData), .vtu (VTK UnstructuredGrid), .vtk \
     (legacy VTK structured points / unstructured grid), .npy (NumPy 3-D array, or N×4 table of \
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
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let mut report = ReadReport::default();
    let ds = match ext.as_str() {
        "vti" | "vtu" | "vtk" => vtk::read_vtk(path, opts.field.as_deref(), &mut report)?,
        "npy" => npy::read_npy(path, opts.field.as_deref(), &mut report)?,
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
            read_raw(path, dims, dtype, &field)?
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

/// The name given to the one unnamed array of an `.npy` or raw file: the file's stem.
fn default_name(path: &Path) -> String {
    path.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("values")
        .to_owned()
}

#[cfg(test)]
mod tests;
