//! VTK readers through `vtkio`: XML ImageData (`.vti`) and UnstructuredGrid (`.vtu`), and the
//! legacy `.vtk` equivalents, in every encoding vtkio decodes (ascii, inline binary, base64
//! appended, zlib / lz4 / lzma compression). Raw appended data, which vtkio 0.7.0-rc2 does not
//! decode, is rewritten to inline binary first ([`super::vtk_fixups`]).
//!
//! The ImageData `Direction` matrix is ignored (vtkio does not read it): grids are axis-aligned.
//! Multi-piece files are assembled: ImageData pieces into the whole extent, UnstructuredGrid
//! pieces concatenated (shared points are duplicated, as VTK stores them).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use vtkio::Vtk;
use vtkio::model::{
    Attribute, Attributes, CellType, DataSet, Extent, ImageDataPiece, UnstructuredGridPiece,
    VertexNumbers,
};

use super::fields::{self, Array, Choice};
use super::{ReadReport, Source};
use crate::dataset::{CellKind, Cells, Dataset};
use crate::{Error, Result};

/// The identity `Direction` of an ImageData.
const IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

/// Reads a `.vti`, `.vtu` or legacy `.vtk` file.
pub(super) fn read_vtk(
    src: Source<'_>,
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Dataset> {
    let vtu = super::extension(src.path()).as_deref() == Some("vtu");
    if vtu && let Some(ds) = super::vtu_stream::read(src, field, report)? {
        return Ok(ds);
    }
    read_with_vtkio(src, field, report)
}

/// [`read_vtk`] through vtkio alone (every file the streaming reader does not take).
pub(super) fn read_with_vtkio(
    src: Source<'_>,
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Dataset> {
    let path = src.path();
    let (vtk, declared) = import(src)?;
    let expected = super::extension(path);
    let legacy = expected.as_deref() == Some("vtk");
    let (kind, ds) = match vtk.data {
        DataSet::ImageData {
            extent,
            origin,
            spacing,
            pieces,
            ..
        } => {
            let mut pieces = load_checked(path, pieces, |p| &p.data, &declared, field, report)?;
            promote_lattice(
                path,
                &mut pieces,
                |p| (&p.extent, &mut p.data),
                field,
                report,
            )?;
            if let Some(d) = declared.direction.filter(|d| *d != IDENTITY) {
                report.warnings.push(format!(
                    "{}: the grid's Direction matrix {d:?} is ignored: the grid is read \
                     axis-aligned",
                    path.display()
                ));
            }
            (
                "ImageData",
                image_data(path, &extent, origin, spacing, &pieces, field, report)?,
            )
        }
        DataSet::UnstructuredGrid { pieces, .. } => {
            let mut pieces = load_checked(path, pieces, |p| &p.data, &declared, field, report)?;
            super::cell_data::promote_unstructured(path, &mut pieces, field, report)?;
            (
                "UnstructuredGrid",
                unstructured(path, &pieces, field, report)?,
            )
        }
        DataSet::StructuredGrid { pieces, .. } => {
            let mut pieces = load_checked(path, pieces, |p| &p.data, &declared, field, report)?;
            promote_lattice(
                path,
                &mut pieces,
                |p| (&p.extent, &mut p.data),
                field,
                report,
            )?;
            let pieces = pieces
                .iter()
                .map(|p| {
                    let dims = extent_dims(path, &p.extent)?.1;
                    let coords = fields::to_f32(path, "Points", &p.points)?;
                    Ok((dims, coords, &p.data))
                })
                .collect::<Result<Vec<_>>>()?;
            (
                "StructuredGrid",
                lattice_mesh(path, &pieces, field, report)?,
            )
        }
        DataSet::RectilinearGrid { pieces, .. } => {
            let mut pieces = load_checked(path, pieces, |p| &p.data, &declared, field, report)?;
            promote_lattice(
                path,
                &mut pieces,
                |p| (&p.extent, &mut p.data),
                field,
                report,
            )?;
            let pieces = pieces
                .iter()
                .map(|p| {
                    let dims = extent_dims(path, &p.extent)?.1;
                    Ok((dims, rectilinear_points(path, dims, &p.coords)?, &p.data))
                })
                .collect::<Result<Vec<_>>>()?;
            (
                "RectilinearGrid",
                lattice_mesh(path, &pieces, field, report)?,
            )
        }
        other => {
            let kind = match other {
                DataSet::PolyData { .. } => "PolyData",
                _ => "a field-only data set",
            };
            return Err(Error::BadInput(format!(
                "{}: the file holds VTK {kind}; nif reads volumes: ImageData (.vti), \
                 UnstructuredGrid (.vtu), StructuredGrid (.vts) and RectilinearGrid (.vtr)",
                path.display()
            )));
        }
    };
    let matches = match (expected.as_deref(), kind) {
        (Some("vti"), "ImageData")
        | (Some("vtu"), "UnstructuredGrid")
        | (Some("vts"), "StructuredGrid")
        | (Some("vtr"), "RectilinearGrid") => true,
        _ => legacy,
    };
    if !matches {
        report.warnings.push(format!(
            "{}: the extension says {} but the file holds {kind}; read as {kind}",
            path.display(),
            expected.as_deref().unwrap_or("?")
        ));
    }
    Ok(ds)
}

/// Fails if vtkio silently dropped the array asked for (or, with no field, the first one), and
/// warns about any other array it dropped. `declared` lists the file's point arrays.
fn check_decoded(
    path: &Path,
    data: Option<&Attributes>,
    declared: &[String],
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<()> {
    let Some(data) = data else { return Ok(()) };
    let (point, _) = arrays(data);
    let lost: Vec<&String> = declared
        .iter()
        .filter(|d| !point.iter().any(|a| a.name == d.as_str()))
        .collect();
    if lost.is_empty() {
        return Ok(());
    }
    let wanted: Option<&str> = match field {
        None => declared.first().map(String::as_str),
        Some(f) if point.iter().any(|a| a.name == f) => None,
        Some(f) => Some(f.rsplit_once(':').map_or(f, |(b, _)| b)),
    };
    if let Some(w) = wanted
        && lost.iter().any(|l| l.as_str() == w)
    {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            problem: format!(
                "point array {w:?} is declared but could not be decoded (a damaged or \
                 unsupported encoding)"
            ),
        });
    }
    report.warnings.push(format!(
        "{}: could not decode point array(s) {}",
        path.display(),
        lost.iter()
            .map(|l| format!("{l:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(())
}

/// Parses the file; also returns the point arrays an XML file declares. vtkio indexes its input unchecked in places and can panic on a malformed
/// file; that panic is turned into a [`Error::Parse`] so that bad input never aborts a caller.
fn import(src: Source<'_>) -> Result<(Vtk, super::vtk_fixups::Declared)> {
    let path = src.path();
    let legacy = super::extension(path).as_deref() == Some("vtk");
    let bytes = if legacy {
        Cow::Borrowed(&[][..])
    } else {
        src.bytes()?
    };
    if !legacy && !looks_like_vtk_xml(&bytes) {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            problem: "not a VTK XML file (no <VTKFile> element near the start)".into(),
        });
    }
    let reader = if legacy { Some(src.reader()?) } else { None };
    let parsed = catch_unwind(AssertUnwindSafe(|| -> Result<Vtk> {
        let mut vtk = match reader {
            Some(r) => Vtk::parse_legacy_be(r).map_err(|e| parse_error(path, &e))?,
            None => {
                let inlined = super::vtk_fixups::fix(&bytes).map_err(|problem| Error::Parse {
                    path: path.to_path_buf(),
                    problem,
                })?;
                let xml: &[u8] = inlined.as_deref().unwrap_or(&bytes);
                Vtk::parse_xml(xml).map_err(|e| parse_error(path, &e))?
            }
        };
        vtk.file_path = Some(path.to_path_buf());
        Ok(vtk)
    }));
    let vtk = parsed.unwrap_or_else(|panic| Err(panic_error(path, &*panic)))?;
    Ok((vtk, super::vtk_fixups::declared(&bytes)))
}

/// Whether the first 4 KiB mention a `<VTKFile` element.
fn looks_like_vtk_xml(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(4096)];
    head.windows(8).any(|w| w == b"<VTKFile")
}

fn parse_error(path: &Path, e: &vtkio::Error) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        problem: format!("not a readable VTK file: {e}"),
    }
}

fn panic_error(path: &Path, panic: &(dyn std::any::Any + Send)) -> Error {
    let msg = panic
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| panic.downcast_ref::<&str>().copied())
        .unwrap_or("unknown reason");
    Error::Parse {
        path: path.to_path_buf(),
        problem: format!("malformed VTK file (the parser gave up: {msg})"),
    }
}

/// [`load_pieces`], then [`check_decoded`] on the first piece's arrays (`data` finds them).
fn load_checked<P: vtkio::model::PieceData>(
    path: &Path,
    pieces: Vec<vtkio::model::Piece<P>>,
    data: fn(&P) -> &Attributes,
    declared: &super::vtk_fixups::Declared,
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Vec<P>> {
    let pieces = load_pieces(path, pieces)?;
    let first = pieces.first().map(data);
    check_decoded(path, first, &declared.point_arrays, field, report)?;
    Ok(pieces)
}

/// Averages a cell field to the points of a lattice's pieces (an image, a structured or a
/// rectilinear grid: `parts` gives a piece's extent and arrays), where the field asks for one
/// ([`super::cell_data::promote_lattice`]).
fn promote_lattice<P>(
    path: &Path,
    pieces: &mut [P],
    parts: fn(&mut P) -> (&Extent, &mut Attributes),
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<()> {
    let lattice = pieces
        .iter_mut()
        .map(|p| {
            let (extent, data) = parts(p);
            Ok((extent_dims(path, extent)?.1, data))
        })
        .collect::<Result<Vec<_>>>()?;
    super::cell_data::promote_lattice(path, lattice, field, report)
}

/// Loads every piece (inline, or stored in a separate file for parallel formats).
fn load_pieces<P>(path: &Path, pieces: Vec<vtkio::model::Piece<P>>) -> Result<Vec<P>>
where
    P: vtkio::model::PieceData,
{
    if pieces.is_empty() {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            problem: "the data set has no pieces".into(),
        });
    }
    pieces
        .into_iter()
        .map(
            |p| match catch_unwind(AssertUnwindSafe(|| p.into_loaded_piece_data(Some(path)))) {
                Ok(Ok(piece)) => Ok(piece),
                Ok(Err(e)) => Err(Error::Parse {
                    path: path.to_path_buf(),
                    problem: format!("cannot load a piece: {e}"),
                }),
                Err(panic) => Err(panic_error(path, &*panic)),
            },
        )
        .collect()
}

/// The point arrays (legacy FIELD arrays included) and the names of the cell arrays.
fn arrays(data: &Attributes) -> (Vec<Array<'_>>, Vec<String>) {
    fn collect<'a>(attrs: &'a [Attribute], out: &mut Vec<Array<'a>>) {
        for a in attrs {
            match a {
                Attribute::DataArray(d) => out.push(Array {
                    name: &d.name,
                    components: d.elem.num_comp() as usize,
                    data: &d.data,
                }),
                Attribute::Field { data_array, .. } => {
                    out.extend(data_array.iter().map(|f| Array {
                        name: &f.name,
                        components: f.elem as usize,
                        data: &f.data,
                    }));
                }
            }
        }
    }
    let mut point = Vec::new();
    collect(&data.point, &mut point);
    let mut cell = Vec::new();
    collect(&data.cell, &mut cell);
    (point, cell.iter().map(|a| a.name.to_owned()).collect())
}

/// Chooses the field among a piece's arrays (and remembers the choice in the report).
fn choose(
    path: &Path,
    data: &Attributes,
    spec: Option<&str>,
    report: &mut ReadReport,
) -> Result<Choice> {
    let (point, cell) = arrays(data);
    let choice = fields::choose(path, &point, &cell, spec)?;
    report.point_arrays = fields::describe(&point);
    report.field_was_default = choice.default;
    if let Some(w) = &choice.warning {
        report.warnings.push(w.clone());
    }
    Ok(choice)
}

/// The chosen scalar of each of `n` points of a piece.
fn values(path: &Path, data: &Attributes, choice: &Choice, n: usize) -> Result<Vec<f32>> {
    let (point, cell) = arrays(data);
    let Some(a) = point.iter().find(|a| a.name == choice.array) else {
        // Later pieces must carry the same arrays as the first.
        return Err(fields::choose(path, &point, &cell, Some(&choice.array))
            .err()
            .unwrap_or_else(|| Error::Parse {
                path: path.to_path_buf(),
                problem: format!("array {:?} missing from a piece", choice.array),
            }));
    };
    fields::scalars(path, a.name, a.data, a.components, choice.pick, Some(n))
}

/// `(start, dims)` of an extent.
pub(super) fn extent_dims(path: &Path, extent: &Extent) -> Result<([i64; 3], [usize; 3])> {
    let bad = |what: String| Error::Parse {
        path: path.to_path_buf(),
        problem: what,
    };
    match extent {
        Extent::Dims(d) => Ok(([0; 3], d.map(|n| n as usize))),
        Extent::Ranges(r) => {
            let mut start = [0i64; 3];
            let mut dims = [0usize; 3];
            for a in 0..3 {
                let (s, e) = (i64::from(*r[a].start()), i64::from(*r[a].end()));
                if e < s {
                    return Err(bad(format!("empty extent {s}..{e} along axis {a}")));
                }
                start[a] = s;
                dims[a] = (e - s + 1) as usize;
            }
            Ok((start, dims))
        }
    }
}

fn image_data(
    path: &Path,
    whole: &Extent,
    origin: [f32; 3],
    spacing: [f32; 3],
    pieces: &[ImageDataPiece],
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Dataset> {
    let (start, dims) = extent_dims(path, whole)?;
    let n = dims
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .filter(|&n| n > 0)
        .ok_or_else(|| Error::Parse {
            path: path.to_path_buf(),
            problem: format!("bad grid dimensions {dims:?}"),
        })?;
    for a in 0..3 {
        if dims[a] > 1 && !(spacing[a].is_finite() && spacing[a] != 0.0) {
            return Err(Error::BadInput(format!(
                "{}: grid spacing {:?} along axis {a} must be finite and non-zero",
                path.display(),
                spacing[a]
            )));
        }
    }
    if origin.iter().any(|o| !o.is_finite()) {
        return Err(Error::BadInput(format!(
            "{}: grid origin {origin:?} is not finite",
            path.display()
        )));
    }
    let spacing = spacing.map(f64::from);
    // VTK's Origin is the position of index (0, 0, 0); the extent may start elsewhere.
    let grid_origin: [f64; 3] =
        std::array::from_fn(|a| f64::from(origin[a]) + start[a] as f64 * spacing[a]);
    let first = pieces.first().ok_or_else(|| Error::Parse {
        path: path.to_path_buf(),
        problem: "no pieces".into(),
    })?;
    let choice = choose(path, &first.data, field, report)?;
    // Every piece's values first, each checked against its extent: the whole extent is then
    // allocated only once the file is known to hold that many values (a damaged header cannot
    // make the reader allocate for points the file does not hold).
    let mut decoded = Vec::with_capacity(pieces.len());
    let mut held = 0usize;
    for piece in pieces {
        let (ps, pd) = extent_dims(path, &piece.extent)?;
        let pn = pd
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| Error::Parse {
                path: path.to_path_buf(),
                problem: format!("bad piece dimensions {pd:?}"),
            })?;
        let v = self::values(path, &piece.data, &choice, pn)?;
        held = held.saturating_add(v.len());
        decoded.push((piece, ps, pd, v));
    }
    if held < n {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            problem: format!(
                "the whole extent has {n} points but the pieces hold only {held} values"
            ),
        });
    }
    // One piece that is the whole extent (the usual file): its values are the grid's, as stored.
    let values = if let [(_, ps, pd, _)] = decoded.as_slice()
        && *ps == start
        && *pd == dims
    {
        let (_, _, _, values) = decoded.pop().expect("one piece");
        values
    } else {
        place_pieces(path, decoded, start, dims, n)?
    };
    Ok(super::grid_dataset(
        path,
        dims,
        grid_origin,
        spacing,
        values,
        choice.label,
    ))
}

/// A piece of an ImageData with its extent's start and dimensions and its values.
type DecodedPiece<'a> = (&'a ImageDataPiece, [i64; 3], [usize; 3], Vec<f32>);

/// The `n` values of the whole extent (from `start`, `dims` points) from the decoded pieces, each
/// placed at its own extent; every point must be covered.
fn place_pieces(
    path: &Path,
    decoded: Vec<DecodedPiece<'_>>,
    start: [i64; 3],
    dims: [usize; 3],
    n: usize,
) -> Result<Vec<f32>> {
    let mut values = vec![f32::NAN; n];
    let mut covered = vec![false; n];
    for (piece, ps, pd, v) in decoded {
        let mut src = 0;
        for k in 0..pd[2] {
            for j in 0..pd[1] {
                for i in 0..pd[0] {
                    let g = [i as i64 + ps[0], j as i64 + ps[1], k as i64 + ps[2]];
                    let rel: [i64; 3] = std::array::from_fn(|a| g[a] - start[a]);
                    if (0..3).any(|a| rel[a] < 0 || rel[a] >= dims[a] as i64) {
                        return Err(Error::Parse {
                            path: path.to_path_buf(),
                            problem: format!(
                                "piece extent {:?} lies outside the whole extent",
                                piece.extent
                            ),
                        });
                    }
                    let idx =
                        rel[0] as usize + dims[0] * (rel[1] as usize + dims[1] * rel[2] as usize);
                    values[idx] = v[src];
                    covered[idx] = true;
                    src += 1;
                }
            }
        }
    }
    if let Some(missing) = covered.iter().position(|c| !c) {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            problem: format!(
                "the pieces do not cover the whole extent (point {missing} has no value)"
            ),
        });
    }
    Ok(values)
}

/// The cells a reader keeps, and the counts of those it skips or refuses, shared by the vtkio
/// and streaming readers so that both keep and say the same.
#[derive(Debug, Default)]
pub(super) struct CellTally {
    skipped: BTreeMap<String, usize>,
    unsupported: BTreeMap<String, usize>,
    voxels: usize,
}

impl CellTally {
    /// Cell `c` of type `t` with `nodes` (indices into a piece of `n` points whose first point is
    /// `base`): the kind and the dataset's point indices to keep, or `None` when it is skipped or
    /// refused (counted; [`CellTally::finish`] then reports).
    pub(super) fn accept(
        &mut self,
        path: &Path,
        c: usize,
        t: CellType,
        nodes: impl ExactSizeIterator<Item = u64>,
        n: usize,
        base: usize,
    ) -> Result<Option<(CellKind, [u32; 8])>> {
        let kind = match cell_use(t) {
            CellUse::Keep(k) => k,
            CellUse::Voxel => CellKind::Hexahedron,
            CellUse::Skip => {
                *self.skipped.entry(type_name(t)).or_default() += 1;
                return Ok(None);
            }
            CellUse::Unsupported => {
                *self.unsupported.entry(type_name(t)).or_default() += 1;
                return Ok(None);
            }
        };
        if nodes.len() != kind.nodes() {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                problem: format!(
                    "cell {c} ({}) has {} nodes, expected {}",
                    type_name(t),
                    nodes.len(),
                    kind.nodes()
                ),
            });
        }
        let mut ids = [0u32; 8];
        for (slot, v) in ids.iter_mut().zip(nodes) {
            let v = usize::try_from(v)
                .ok()
                .filter(|&v| v < n)
                .ok_or_else(|| Error::Parse {
                    path: path.to_path_buf(),
                    problem: format!("cell {c} uses point {v}, but the piece has {n} points"),
                })?;
            *slot = u32::try_from(base + v).map_err(|_| {
                Error::BadInput(format!("{}: more than 2³² points", path.display()))
            })?;
        }
        if matches!(cell_use(t), CellUse::Voxel) {
            // Voxel nodes go x, y, z like a pixel; hexahedron nodes go round each face.
            ids = [
                ids[0], ids[1], ids[3], ids[2], ids[4], ids[5], ids[7], ids[6],
            ];
            self.voxels += 1;
        }
        Ok(Some((kind, ids)))
    }

    /// A cell type number VTK does not define.
    pub(super) fn unknown(&mut self, code: u8) {
        *self
            .unsupported
            .entry(format!("unknown cell type ({code})"))
            .or_default() += 1;
    }

    /// Fails on refused cells (naming the types and counts); reports skipped and voxel cells.
    pub(super) fn finish(self, path: &Path, report: &mut ReadReport) -> Result<()> {
        if !self.unsupported.is_empty() {
            let list: Vec<String> = self
                .unsupported
                .iter()
                .map(|(t, n)| format!("{n} × {t}"))
                .collect();
            return Err(Error::BadInput(format!(
                "{}: unsupported cell types: {}; nif reads linear 3-D cells (tetra, hexahedron, \
                 wedge, pyramid, voxel): tessellate or linearise the mesh first (e.g. ParaView's \
                 Tessellate filter)",
                path.display(),
                list.join(", ")
            )));
        }
        report.skipped_cells = self.skipped.into_iter().collect();
        if self.voxels > 0 {
            report
                .warnings
                .push(format!("{} voxel cell(s) read as hexahedra", self.voxels));
        }
        Ok(())
    }
}

/// What nif does with a VTK cell type.
pub(super) enum CellUse {
    /// Keep it as this kind.
    Keep(CellKind),
    /// A voxel: keep as a hexahedron, nodes reordered.
    Voxel,
    /// 0-, 1- or 2-D: skip it.
    Skip,
    /// A 3-D cell nif cannot model.
    Unsupported,
}

pub(super) fn cell_use(t: CellType) -> CellUse {
    use CellType as T;
    match t {
        T::Tetra => CellUse::Keep(CellKind::Tetra),
        T::Hexahedron => CellUse::Keep(CellKind::Hexahedron),
        T::Wedge => CellUse::Keep(CellKind::Wedge),
        T::Pyramid => CellUse::Keep(CellKind::Pyramid),
        T::Voxel => CellUse::Voxel,
        T::Vertex
        | T::PolyVertex
        | T::Line
        | T::PolyLine
        | T::Triangle
        | T::TriangleStrip
        | T::Polygon
        | T::Pixel
        | T::Quad
        | T::QuadraticEdge
        | T::QuadraticTriangle
        | T::QuadraticQuad
        | T::BiquadraticQuad
        | T::QuadraticLinearQuad
        | T::BiquadraticTriangle
        | T::CubicLine
        | T::ParametricCurve
        | T::ParametricSurface
        | T::ParametricTriSurface
        | T::ParametricQuadSurface
        | T::HigherOrderEdge
        | T::HigherOrderTriangle
        | T::HigherOrderQuad
        | T::HigherOrderPolygon
        | T::LagrangeCurve
        | T::LagrangeTriangle
        | T::LagrangeQuadrilateral
        | T::BezierCurve
        | T::BezierTriangle
        | T::BezierQuadrilateral => CellUse::Skip,
        _ => CellUse::Unsupported,
    }
}

/// A cell type's name and VTK number, for messages.
fn type_name(t: CellType) -> String {
    format!("{t:?} ({})", t as u8)
}

/// `(offsets with a leading 0, connectivity)` of a piece's cells.
pub(super) fn cell_lists<'a>(
    path: &Path,
    verts: &'a VertexNumbers,
    n_cells: usize,
) -> Result<(Vec<usize>, Cow<'a, [u64]>)> {
    let bad = |problem: String| Error::Parse {
        path: path.to_path_buf(),
        problem,
    };
    match verts {
        VertexNumbers::XML {
            connectivity,
            offsets,
        } => {
            // VTK XML stores end offsets; some writers add a leading 0.
            let ends: &[u64] = if offsets.len() == n_cells + 1 && offsets.first() == Some(&0) {
                &offsets[1..]
            } else if offsets.len() == n_cells {
                offsets
            } else {
                return Err(bad(format!(
                    "{} cell offsets for {n_cells} cells",
                    offsets.len()
                )));
            };
            let mut out = Vec::with_capacity(n_cells + 1);
            out.push(0usize);
            for &e in ends {
                let e = usize::try_from(e).map_err(|_| bad("cell offset too large".into()))?;
                if e < *out.last().unwrap_or(&0) || e > connectivity.len() {
                    return Err(bad(format!(
                        "cell offset {e} out of order or past the connectivity ({})",
                        connectivity.len()
                    )));
                }
                out.push(e);
            }
            Ok((out, Cow::Borrowed(connectivity)))
        }
        VertexNumbers::Legacy {
            num_cells,
            vertices,
        } => {
            if *num_cells as usize != n_cells {
                return Err(bad(format!("{num_cells} cells but {n_cells} cell types")));
            }
            let mut offsets = vec![0usize];
            let mut conn = Vec::with_capacity(vertices.len().saturating_sub(n_cells));
            let mut i = 0;
            while i < vertices.len() {
                let k = vertices[i] as usize;
                let cell = vertices
                    .get(i + 1..i + 1 + k)
                    .ok_or_else(|| bad("truncated legacy cell list".into()))?;
                conn.extend(cell.iter().map(|&v| u64::from(v)));
                offsets.push(conn.len());
                i += 1 + k;
            }
            if offsets.len() != n_cells + 1 {
                return Err(bad(format!(
                    "the cell list holds {} cells, expected {n_cells}",
                    offsets.len() - 1
                )));
            }
            Ok((offsets, Cow::Owned(conn)))
        }
    }
}

fn unstructured(
    path: &Path,
    pieces: &[UnstructuredGridPiece],
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Dataset> {
    let first = pieces.first().ok_or_else(|| Error::Parse {
        path: path.to_path_buf(),
        problem: "no pieces".into(),
    })?;
    let choice = choose(path, &first.data, field, report)?;
    let mut points: Vec<[f32; 3]> = Vec::new();
    let mut values = Vec::new();
    let mut cells = Cells::default();
    let mut tally = CellTally::default();
    for piece in pieces {
        let coords = fields::to_f32(path, "Points", &piece.points)?;
        if coords.len() % 3 != 0 {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                problem: format!("{} point coordinates is not a multiple of 3", coords.len()),
            });
        }
        let base = points.len();
        let n = coords.len() / 3;
        points.extend(coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        values.extend(self::values(path, &piece.data, &choice, n)?);
        let n_cells = piece.cells.types.len();
        let (offsets, conn) = cell_lists(path, &piece.cells.cell_verts, n_cells)?;
        for (c, &t) in piece.cells.types.iter().enumerate() {
            let nodes = conn[offsets[c]..offsets[c + 1]].iter().copied();
            if let Some((kind, ids)) = tally.accept(path, c, t, nodes, n, base)? {
                cells.push(kind, &ids[..kind.nodes()]);
            }
        }
    }
    tally.finish(path, report)?;
    Ok(mesh_dataset(
        path,
        points,
        values,
        cells,
        choice.label,
        report,
    ))
}

/// The points of a rectilinear piece of `dims` points, x fastest, from its axes' coordinates.
fn rectilinear_points(
    path: &Path,
    dims: [usize; 3],
    coords: &vtkio::model::Coordinates,
) -> Result<Vec<f32>> {
    let axes = [("x", &coords.x), ("y", &coords.y), ("z", &coords.z)];
    let mut c: [Vec<f32>; 3] = Default::default();
    for (a, (name, buffer)) in axes.into_iter().enumerate() {
        c[a] = fields::to_f32(path, &format!("{name} coordinates"), buffer)?;
        if c[a].len() != dims[a] {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                problem: format!(
                    "{} {name} coordinates for an extent of {} points along {name}",
                    c[a].len(),
                    dims[a]
                ),
            });
        }
    }
    let n = dims.iter().product::<usize>();
    let mut out = Vec::with_capacity(3 * n);
    for &z in &c[2] {
        for &y in &c[1] {
            for &x in &c[0] {
                out.extend_from_slice(&[x, y, z]);
            }
        }
    }
    Ok(out)
}

/// A structured or rectilinear grid as the unstructured mesh it is: its points (`coords`, three
/// per point, x fastest, `dims` of them a piece) and one hexahedron per lattice cell, in VTK's
/// node order. A flat lattice has no 3-D cells and is read as a point cloud. (An O-grid's seam,
/// whose last layer repeats its first, is joined where the boundary is extracted:
/// [`crate::boundary::extract_boundary_welded`].)
fn lattice_mesh(
    path: &Path,
    pieces: &[([usize; 3], Vec<f32>, &Attributes)],
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Dataset> {
    let (_, _, first) = pieces.first().ok_or_else(|| Error::Parse {
        path: path.to_path_buf(),
        problem: "no pieces".into(),
    })?;
    let choice = choose(path, first, field, report)?;
    let mut points: Vec<[f32; 3]> = Vec::new();
    let mut values = Vec::new();
    let mut cells = Cells::default();
    for (dims, coords, data) in pieces {
        let n = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .filter(|&n| 3 * n == coords.len())
            .ok_or_else(|| Error::Parse {
                path: path.to_path_buf(),
                problem: format!(
                    "{} point coordinates for a piece of {dims:?} points",
                    coords.len()
                ),
            })?;
        let base = points.len();
        if base + n > u32::MAX as usize {
            return Err(Error::BadInput(format!(
                "{}: more than {} points",
                path.display(),
                u32::MAX
            )));
        }
        points.extend(coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        values.extend(self::values(path, data, &choice, n)?);
        crate::preprocess::push_lattice_hexahedra(&mut cells, *dims, base as u32);
    }
    Ok(mesh_dataset(
        path,
        points,
        values,
        cells,
        choice.label,
        report,
    ))
}

/// An unstructured dataset; with no 3-D cells, a point cloud (and the report says so).
pub(super) fn mesh_dataset(
    path: &Path,
    points: Vec<[f32; 3]>,
    values: Vec<f32>,
    cells: Cells,
    field: String,
    report: &mut ReadReport,
) -> Dataset {
    let cells = if cells.is_empty() {
        report.warnings.push(format!(
            "{}: no 3-D cells: read as a point cloud of {} points",
            path.display(),
            points.len()
        ));
        None
    } else {
        Some(cells)
    };
    Dataset {
        points,
        values,
        grid: None,
        cells,
        source: path.to_path_buf(),
        field,
    }
}
