//! Cell data to point data. Solvers often write their fields per cell; nif models one value per
//! point, so a field that a file holds only as cell data is averaged to the points first: each
//! point takes the mean of the cells that use it, as ParaView's "Cell Data to Point Data" filter
//! does (every component of a vector, before any magnitude is taken). The averaged array joins the
//! piece's point arrays under its own name, so choosing it (`--field p`, `p:mag`) is unchanged.
//! A point that no cell uses gets NaN, which `prepare` then refuses or drops
//! (`--drop-nonfinite`), as for any NaN sample.

use std::path::Path;

use vtkio::model::{
    Attribute, Attributes, DataArray, ElementType, IOBuffer, UnstructuredGridPiece,
};

use super::fields::{self, Pick};
use super::{ReadReport, vtk};
use crate::{Error, Result};

/// The cell array to average to the points for the field `spec`: the array it names (or whose
/// component or magnitude it names) when no point array answers to it, or with no `spec` the
/// first cell array of a piece that has no point arrays. `None`: the field is point data (or
/// missing, which the field choice reports).
pub(super) fn wanted(data: &Attributes, spec: Option<&str>) -> Option<String> {
    let names = |attrs: &[Attribute]| -> Vec<String> {
        attrs
            .iter()
            .flat_map(|a| match a {
                Attribute::DataArray(d) => vec![d.name.clone()],
                Attribute::Field { data_array, .. } => {
                    data_array.iter().map(|f| f.name.clone()).collect()
                }
            })
            .collect()
    };
    let (point, cell) = (names(&data.point), names(&data.cell));
    let Some(spec) = spec else {
        return point.is_empty().then(|| cell.first().cloned()).flatten();
    };
    let base = spec.rsplit_once(':').map_or(spec, |(b, _)| b);
    if point.iter().any(|p| p == spec || p == base) {
        return None;
    }
    cell.into_iter().find(|c| c == spec || c == base)
}

/// The cell array `name` of `data`: its components and values.
fn cell_array<'a>(data: &'a Attributes, name: &str) -> Option<(usize, &'a IOBuffer)> {
    data.cell.iter().find_map(|a| match a {
        Attribute::DataArray(d) if d.name == name => Some((d.elem.num_comp() as usize, &d.data)),
        Attribute::Field { data_array, .. } => data_array
            .iter()
            .find(|f| f.name == name)
            .map(|f| (f.elem as usize, &f.data)),
        Attribute::DataArray(_) => None,
    })
}

/// Each component of the cell array `name` (`n_cells` cells), averaged to `n_points` points by
/// `cells_of`, which calls its argument with every (cell, point) pair of the piece. Returns the
/// point values (components interleaved) and the number of points no cell uses.
fn average(
    path: &Path,
    data: &Attributes,
    name: &str,
    n_cells: usize,
    n_points: usize,
    cells_of: impl Fn(&mut dyn FnMut(usize, usize)),
) -> Result<(usize, Vec<f64>, usize)> {
    let (components, buffer) = cell_array(data, name).ok_or_else(|| Error::Parse {
        path: path.to_path_buf(),
        problem: format!("cell array {name:?} missing from a piece"),
    })?;
    let components = components.max(1);
    let per_component: Vec<Vec<f32>> = (0..components)
        .map(|c| {
            fields::scalars(
                path,
                name,
                buffer,
                components,
                Pick::Component(c),
                Some(n_cells),
            )
        })
        .collect::<Result<_>>()?;
    let mut sums = vec![0.0f64; n_points * components];
    let mut counts = vec![0u32; n_points];
    cells_of(&mut |cell, point| {
        if point < n_points && cell < n_cells {
            counts[point] += 1;
            for (c, values) in per_component.iter().enumerate() {
                sums[point * components + c] += f64::from(values[cell]);
            }
        }
    });
    let mut orphans = 0;
    for (p, &k) in counts.iter().enumerate() {
        let slot = &mut sums[p * components..(p + 1) * components];
        if k == 0 {
            orphans += 1;
            slot.fill(f64::NAN);
        } else {
            slot.iter_mut().for_each(|v| *v /= f64::from(k));
        }
    }
    Ok((components, sums, orphans))
}

/// Adds the averaged array to a piece's point arrays.
fn push(data: &mut Attributes, name: &str, components: usize, values: Vec<f64>) {
    data.point.push(Attribute::DataArray(DataArray {
        name: name.to_owned(),
        elem: ElementType::Generic(components as u32),
        data: IOBuffer::F64(values),
    }));
}

/// What the report says of an averaged field.
fn note(path: &Path, name: &str, orphans: usize, report: &mut ReadReport) {
    let mut n = format!(
        "{}: {name:?} is cell data: each point takes the mean of the cells that use it (as \
         ParaView's Cell Data to Point Data)",
        path.display()
    );
    if orphans > 0 {
        n.push_str(&format!(
            "; {orphans} point(s) belong to no cell and have no value (NaN)"
        ));
    }
    report.warnings.push(n);
}

/// Averages the cell array the field `spec` asks for to the points of every piece of a lattice
/// (an image, a structured or a rectilinear grid: `pieces` gives each piece's point dimensions
/// and its arrays), whose cells are implicit ([`wanted`]); nothing when the field is point data.
pub(super) fn promote_lattice(
    path: &Path,
    mut pieces: Vec<([usize; 3], &mut Attributes)>,
    spec: Option<&str>,
    report: &mut ReadReport,
) -> Result<()> {
    let Some(name) = pieces.first().and_then(|(_, d)| wanted(d, spec)) else {
        return Ok(());
    };
    let mut orphans = 0;
    for (dims, data) in &mut pieces {
        let dims = *dims;
        // VTK's cells of a lattice: one fewer than the points along each axis, one along a flat
        // axis.
        let cells = dims.map(|d| d.saturating_sub(1).max(1));
        let n_points = checked_product(path, dims)?;
        let n_cells = checked_product(path, cells)?;
        let (components, values, o) = average(path, data, &name, n_cells, n_points, |visit| {
            for k in 0..dims[2] {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let p = i + dims[0] * (j + dims[1] * k);
                        let around = |q: usize, a: usize| q.saturating_sub(1)..=q.min(cells[a] - 1);
                        for ck in around(k, 2) {
                            for cj in around(j, 1) {
                                for ci in around(i, 0) {
                                    visit(ci + cells[0] * (cj + cells[1] * ck), p);
                                }
                            }
                        }
                    }
                }
            }
        })?;
        orphans += o;
        push(data, &name, components, values);
    }
    note(path, &name, orphans, report);
    Ok(())
}

/// Averages the cell array the field `spec` asks for to the points of every unstructured piece
/// ([`wanted`]), over every cell of the piece (the cells the reader later skips included, as
/// ParaView counts them); nothing when the field is point data.
pub(super) fn promote_unstructured(
    path: &Path,
    pieces: &mut [UnstructuredGridPiece],
    spec: Option<&str>,
    report: &mut ReadReport,
) -> Result<()> {
    let Some(name) = pieces.first().and_then(|p| wanted(&p.data, spec)) else {
        return Ok(());
    };
    let mut orphans = 0;
    for piece in pieces.iter_mut() {
        let n_cells = piece.cells.types.len();
        let n_points = piece.points.len() / 3;
        let (offsets, conn) = vtk::cell_lists(path, &piece.cells.cell_verts, n_cells)?;
        let (components, values, o) =
            average(path, &piece.data, &name, n_cells, n_points, |visit| {
                for c in 0..n_cells {
                    for &node in &conn[offsets[c]..offsets[c + 1]] {
                        visit(c, usize::try_from(node).unwrap_or(usize::MAX));
                    }
                }
            })?;
        orphans += o;
        push(&mut piece.data, &name, components, values);
    }
    note(path, &name, orphans, report);
    Ok(())
}

/// The product of `dims`, or an error when it overflows.
fn checked_product(path: &Path, dims: [usize; 3]) -> Result<usize> {
    dims.iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| Error::Parse {
            path: path.to_path_buf(),
            problem: format!("bad piece dimensions {dims:?}"),
        })
}
