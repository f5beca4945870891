//! Isosurfaces by marching tetrahedra: the ground truth `nif eval` renders unstructured data
//! against, and the zero level set of a domain SDF sampled on a lattice.
//!
//! Every cell is split into tetrahedra and each tetrahedron contributes the piece of the
//! piecewise-linear isosurface inside it (one triangle, or a quad as two). Splits:
//! - tetrahedron: itself;
//! - hexahedron (VTK order): 6 tetrahedra around the 0–6 diagonal; on a structured grid every
//!   cell is split the same way, so neighbours agree on their shared faces and the surface has
//!   no cracks;
//! - wedge: 3 tetrahedra, (0,1,2,3), (1,2,3,4), (2,3,4,5);
//! - pyramid: 2 tetrahedra, (0,1,2,4), (0,2,3,4).
//!
//! The output is a triangle soup (vertices are not shared), with arbitrary orientation: enough
//! for ray tracing and surface sampling. A cell with a non-finite value contributes nothing.
//! Marching cubes (the `mcubes`-style table) would give fewer triangles on grids; tetrahedra
//! are written by hand because one small routine covers every cell kind without ambiguous cases.

use nif_train::{CellKind, Cells, TriMesh};

use crate::{Error, Result};

/// The 6 tetrahedra of a hexahedron (VTK node order) around its 0–6 diagonal.
pub(crate) const HEX_TETS: [[usize; 4]; 6] = [
    [0, 1, 2, 6],
    [0, 2, 3, 6],
    [0, 3, 7, 6],
    [0, 7, 4, 6],
    [0, 4, 5, 6],
    [0, 5, 1, 6],
];
/// The 3 tetrahedra of a wedge (VTK node order).
pub(crate) const WEDGE_TETS: [[usize; 4]; 3] = [[0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 5]];
/// The 2 tetrahedra of a pyramid (VTK node order).
pub(crate) const PYRAMID_TETS: [[usize; 4]; 2] = [[0, 1, 2, 4], [0, 2, 3, 4]];
/// The corners of a hexahedron in VTK node order, as (di, dj, dk) steps of a lattice.
pub(crate) const HEX_CORNERS: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [1, 1, 0],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [1, 1, 1],
    [0, 1, 1],
];

/// The tetrahedra of a cell kind, as local node indices.
pub(crate) fn tets_of(kind: CellKind) -> &'static [[usize; 4]] {
    match kind {
        CellKind::Tetra => &[[0, 1, 2, 3]],
        CellKind::Hexahedron => &HEX_TETS,
        CellKind::Wedge => &WEDGE_TETS,
        CellKind::Pyramid => &PYRAMID_TETS,
    }
}

/// Appends the isosurface `v = iso` inside one tetrahedron to `out` (0, 1 or 2 triangles).
/// A node exactly at the isovalue counts as below it, so a surface through a node is emitted
/// once, by the tetrahedra on its upper side.
pub(crate) fn march_tet(p: [[f32; 3]; 4], v: [f32; 4], iso: f32, out: &mut Vec<[[f32; 3]; 3]>) {
    if !v.iter().all(|x| x.is_finite()) {
        return;
    }
    let above: Vec<usize> = (0..4).filter(|&i| v[i] > iso).collect();
    let below: Vec<usize> = (0..4).filter(|&i| v[i] <= iso).collect();
    let cut = |a: usize, b: usize| -> [f32; 3] {
        let t = (iso - v[a]) / (v[b] - v[a]);
        std::array::from_fn(|k| p[a][k] + t * (p[b][k] - p[a][k]))
    };
    match (above.len(), below.len()) {
        (1, 3) | (3, 1) => {
            let (lone, others) = if above.len() == 1 {
                (above[0], &below)
            } else {
                (below[0], &above)
            };
            out.push([
                cut(lone, others[0]),
                cut(lone, others[1]),
                cut(lone, others[2]),
            ]);
        }
        (2, 2) => {
            let (a, b) = (above[0], above[1]);
            let (c, d) = (below[0], below[1]);
            // The quad a–c, a–d, b–d, b–c (in this cyclic order) as two triangles.
            let q = [cut(a, c), cut(a, d), cut(b, d), cut(b, c)];
            out.push([q[0], q[1], q[2]]);
            out.push([q[0], q[2], q[3]]);
        }
        _ => {}
    }
}

/// The isosurface `value = iso` of a field given at `points`, over `cells`.
///
/// # Errors
/// [`Error::BadInput`] if `values` and `points` differ in length or a cell indexes past them.
pub(crate) fn marching_tets(
    points: &[[f32; 3]],
    values: &[f32],
    cells: &Cells,
    iso: f32,
) -> Result<Vec<[[f32; 3]; 3]>> {
    if points.len() != values.len() {
        return Err(Error::BadInput(format!(
            "isosurface: {} points but {} values",
            points.len(),
            values.len()
        )));
    }
    let mut out = Vec::new();
    for c in 0..cells.len() {
        let nodes = cells.cell(c);
        let kind = cells.kind(c);
        if nodes.len() != kind.nodes() {
            return Err(Error::BadInput(format!(
                "isosurface: cell {c} ({kind:?}) has {} nodes",
                nodes.len()
            )));
        }
        if let Some(&bad) = nodes.iter().find(|&&n| n as usize >= points.len()) {
            return Err(Error::BadInput(format!(
                "isosurface: cell {c} names point {bad}, past the {} points",
                points.len()
            )));
        }
        for t in tets_of(kind) {
            let idx = t.map(|k| nodes[k] as usize);
            march_tet(
                idx.map(|i| points[i]),
                idx.map(|i| values[i]),
                iso,
                &mut out,
            );
        }
    }
    Ok(out)
}

/// The isosurface `value = iso` of a field sampled on a lattice of `dims` points from `origin`
/// with `spacing`, values x fastest (VTK order), each cell split as a hexahedron.
///
/// # Errors
/// [`Error::BadInput`] if `values` does not hold `dims[0]·dims[1]·dims[2]` samples.
pub(crate) fn marching_tets_grid(
    dims: [usize; 3],
    origin: [f32; 3],
    spacing: [f32; 3],
    values: &[f32],
    iso: f32,
) -> Result<Vec<[[f32; 3]; 3]>> {
    let [nx, ny, nz] = dims;
    if values.len() != nx * ny * nz {
        return Err(Error::BadInput(format!(
            "isosurface: a {nx}×{ny}×{nz} lattice needs {} values, got {}",
            nx * ny * nz,
            values.len()
        )));
    }
    let mut out = Vec::new();
    if nx < 2 || ny < 2 || nz < 2 {
        return Ok(out);
    }
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let id = |c: [usize; 3]| (i + c[0]) + nx * ((j + c[1]) + ny * (k + c[2]));
                let v: [f32; 8] = std::array::from_fn(|c| values[id(HEX_CORNERS[c])]);
                if v.iter().all(|&x| x > iso) || v.iter().all(|&x| x <= iso) {
                    continue;
                }
                let p: [[f32; 3]; 8] = std::array::from_fn(|c| {
                    let ijk = [i, j, k];
                    std::array::from_fn(|a| {
                        origin[a] + spacing[a] * (ijk[a] + HEX_CORNERS[c][a]) as f32
                    })
                });
                for t in &HEX_TETS {
                    march_tet(t.map(|c| p[c]), t.map(|c| v[c]), iso, &mut out);
                }
            }
        }
    }
    Ok(out)
}

/// A triangle soup as a [`TriMesh`] (three fresh vertices per triangle).
pub(crate) fn soup_to_mesh(soup: &[[[f32; 3]; 3]]) -> TriMesh {
    TriMesh {
        vertices: soup.iter().flatten().copied().collect(),
        triangles: (0..soup.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The total area of a triangle soup.
    fn soup_area(soup: &[[[f32; 3]; 3]]) -> f32 {
        soup.iter()
            .map(|t| {
                let [a, b, c] = t.map(glam::Vec3::from);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }
    use nif_train::preprocess::grid_hexahedra;

    /// A linear field a·p and its plane a·p = iso.
    fn linear(p: [f32; 3]) -> f32 {
        0.3 * p[0] - 0.5 * p[1] + 0.8 * p[2]
    }

    fn on_plane(v: [f32; 3], iso: f32) -> bool {
        (linear(v) - iso).abs() < 1e-5
    }

    #[test]
    fn one_tet_cuts_a_plane() {
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        for iso in [0.1f32, 0.25, -0.2, 0.6] {
            let mut out = Vec::new();
            march_tet(p, p.map(linear), iso, &mut out);
            assert!(!out.is_empty(), "iso {iso} cuts the tetrahedron");
            for t in &out {
                for v in t {
                    assert!(on_plane(*v, iso), "{v:?} off the plane at iso {iso}");
                    assert!(
                        v.iter().all(|c| (-1e-6..=1.0 + 1e-6).contains(c))
                            && v.iter().sum::<f32>() <= 1.0 + 1e-5
                    );
                }
            }
        }
        // Outside the range: nothing.
        let mut out = Vec::new();
        march_tet(p, p.map(linear), 2.0, &mut out);
        march_tet(p, [f32::NAN, 0.0, 1.0, 2.0], 0.5, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn hex_and_other_cells_cut_the_plane_with_the_right_area() {
        // One unit hexahedron, VTK order, through marching_tets; and the plane z = 0.5 through
        // it has area exactly 1.
        let pts: Vec<[f32; 3]> = HEX_CORNERS.iter().map(|c| c.map(|x| x as f32)).collect();
        let cells = grid_hexahedra([2, 2, 2]);
        let iso = 0.1;
        let soup = marching_tets(
            &pts,
            &pts.iter().map(|p| linear(*p)).collect::<Vec<_>>(),
            &cells,
            iso,
        )
        .unwrap();
        assert!(!soup.is_empty());
        assert!(soup.iter().flatten().all(|v| on_plane(*v, iso)));
        let area = soup_area;
        let z: Vec<f32> = pts.iter().map(|p| p[2]).collect();
        let flat = marching_tets(&pts, &z, &cells, 0.5).unwrap();
        assert!((area(&flat) - 1.0).abs() < 1e-5, "area {}", area(&flat));
        // Wedge and pyramid: the half-cube prism and a pyramid, plane z = 0.5 areas 0.5 and 0.25.
        let wedge = Cells::uniform(CellKind::Wedge, vec![0, 1, 3, 4, 5, 7]).unwrap();
        let a = area(&marching_tets(&pts, &z, &wedge, 0.5).unwrap());
        assert!((a - 0.5).abs() < 1e-5, "wedge {a}");
        // The pyramid on the cube's bottom face, apex at the centre of its top.
        let apex = [&pts[..4], &[[0.5, 0.5, 1.0]]].concat();
        let pyr = Cells::uniform(CellKind::Pyramid, vec![0, 1, 2, 3, 4]).unwrap();
        let za: Vec<f32> = apex.iter().map(|p| p[2]).collect();
        let a = area(&marching_tets(&apex, &za, &pyr, 0.5).unwrap());
        assert!((a - 0.25).abs() < 1e-5, "pyramid {a}");
        // Bad input is an error.
        assert!(marching_tets(&pts, &z[..3], &cells, 0.5).is_err());
        let bad = Cells::uniform(CellKind::Tetra, vec![0, 1, 2, 99]).unwrap();
        assert!(marching_tets(&pts, &z, &bad, 0.5).is_err());
    }

    #[test]
    fn lattice_sphere_has_the_sphere_area() {
        let n = 33;
        let h = 2.4 / (n - 1) as f32;
        let vals: Vec<f32> =
            crate::metrics::lattice(n, glam::Vec3::splat(-1.2), glam::Vec3::splat(h))
                .iter()
                .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0)
                .collect();
        let soup = marching_tets_grid([n; 3], [-1.2; 3], [h; 3], &vals, 0.0).unwrap();
        let area = soup_area(&soup);
        let want = 4.0 * std::f32::consts::PI;
        assert!((area - want).abs() / want < 0.02, "area {area} vs {want}");
        assert!(
            soup.iter()
                .flatten()
                .all(|v| (glam::Vec3::from(*v).length() - 1.0).abs() < 0.02)
        );
        let m = soup_to_mesh(&soup);
        assert_eq!(m.triangles.len(), soup.len());
        assert!(marching_tets_grid([n; 3], [0.0; 3], [h; 3], &vals[1..], 0.0).is_err());
    }
}
