//! Boundary-surface extraction from unstructured cells, and a topology/geometry report for any
//! triangle surface.
//!
//! [`extract_boundary`] does what VTK's surface filter does for linear 3-D cells: a face that
//! exactly one cell uses lies on the domain boundary. Faces are identified by their sorted node
//! set, so two cells that list a shared face in different orders (or starting at different nodes)
//! still match. Quads become two triangles, split along their shorter diagonal. Every face is
//! oriented so that its normal points away from the centroid of the cell that owns it, which makes
//! the result outward-facing even when a file lists a cell's nodes in the wrong (inverted) VTK
//! order. Degenerate cells whose nodes repeat (a hexahedron collapsed into a wedge, as exported by
//! some solvers) are handled: repeated nodes are merged within each face, and faces left with
//! fewer than three distinct nodes are dropped.
//!
//! [`surface_report`] counts what the SDF sampler and the user need to know about a surface:
//! whether it is closed, how many edges are open, how many triangles have no area, and the signed
//! volume it encloses (positive when it faces outwards).

use std::collections::HashMap;

use crate::dataset::{CellKind, Cells, TriMesh};
use crate::vec3::{cross, dot, sub, to_f64};
use crate::{Error, Result};

/// Faces of a cell as local node indices, in VTK order (the orientation is fixed later from the
/// cell centroid, so it does not matter here). Triangles repeat no node; quads list four.
pub(crate) fn cell_faces(kind: CellKind) -> &'static [&'static [usize]] {
    match kind {
        CellKind::Tetra => &[&[0, 1, 3], &[1, 2, 3], &[2, 0, 3], &[0, 2, 1]],
        CellKind::Hexahedron => &[
            &[0, 4, 7, 3],
            &[1, 2, 6, 5],
            &[0, 1, 5, 4],
            &[3, 7, 6, 2],
            &[0, 3, 2, 1],
            &[4, 5, 6, 7],
        ],
        CellKind::Wedge => &[
            &[0, 1, 2],
            &[3, 5, 4],
            &[0, 3, 4, 1],
            &[1, 4, 5, 2],
            &[2, 5, 3, 0],
        ],
        CellKind::Pyramid => &[
            &[0, 3, 2, 1],
            &[0, 1, 4],
            &[1, 2, 4],
            &[2, 3, 4],
            &[3, 0, 4],
        ],
    }
}

/// A face's identity: its distinct nodes sorted, padded with `u32::MAX` (so a triangle never
/// equals a quad).
type FaceKey = [u32; 4];

/// The distinct nodes of one cell face, in cyclic order with repeats (collapsed nodes) removed.
/// `None` when fewer than three distinct nodes remain.
fn face_nodes(cell: &[u32], local: &[usize]) -> Option<([u32; 4], usize)> {
    let mut nodes = [u32::MAX; 4];
    let mut n = 0;
    for &l in local {
        let v = cell[l];
        if !nodes[..n].contains(&v) {
            nodes[n] = v;
            n += 1;
        }
    }
    (n >= 3).then_some((nodes, n))
}

fn face_key(nodes: &[u32; 4], n: usize) -> FaceKey {
    let mut key = [u32::MAX; 4];
    key[..n].copy_from_slice(&nodes[..n]);
    key[..n].sort_unstable();
    key
}

/// Face uses sorted per pass of [`boundary_faces`]: 24 bytes each, so 6 MiB per pass whatever
/// the size of the mesh (a hash map of every face, as this once was, costs ~1.4 kB per point of
/// a tetrahedral mesh). A pass passes over the cells with no node in its range cheaply, so many
/// small passes cost little more than a few large ones on a mesh whose cells are numbered
/// roughly in space, as meshers and VTK write them.
const FACES_PER_PASS: usize = 1 << 18;

/// A face use: the cell and the face's slot in it, as `cell · 8 + slot` (a cell has at most 6
/// faces), which orders uses as the cells list them.
type FaceUse = u64;

fn face_use(cell: usize, slot: usize) -> FaceUse {
    ((cell as u64) << 3) | slot as u64
}

fn use_cell(u: FaceUse) -> usize {
    (u >> 3) as usize
}

fn use_slot(u: FaceUse) -> usize {
    (u & 7) as usize
}

/// Calls `f(key, use)` for every face that keeps three distinct nodes of every cell with a node
/// in `range` (the range of the face key's smallest node a pass wants: no face of a cell whose
/// nodes all lie outside it has its smallest node inside).
fn for_each_face(cells: &Cells, range: std::ops::Range<u64>, f: &mut dyn FnMut(&FaceKey, FaceUse)) {
    for (ci, kind) in cells.kinds().enumerate() {
        let cell = cells.cell(ci);
        let (lo, hi) = cell
            .iter()
            .fold((u32::MAX, 0), |(l, h), &v| (l.min(v), h.max(v)));
        if u64::from(hi) < range.start || u64::from(lo) >= range.end {
            continue;
        }
        for (slot, local) in cell_faces(kind).iter().enumerate() {
            if let Some((nodes, n)) = face_nodes(cell, local) {
                f(&face_key(&nodes, n), face_use(ci, slot));
            }
        }
    }
}

/// The uses of the faces that exactly one cell uses, in cell order. Bounded memory: faces are
/// bucketed by their smallest node into ranges of nodes holding at most `per_pass` face uses
/// (from a count per point), and each range is one pass over the cells whose uses are sorted
/// and grouped by face.
///
/// # Errors
/// A face used by more than two cells: the message names the first such face met in cell order,
/// its first user and the cell that made it three, as a single pass in cell order would.
fn boundary_faces(cells: &Cells, points: usize, per_pass: usize) -> Result<Vec<FaceUse>> {
    let mut uses_from = vec![0u32; points];
    for_each_face(cells, 0..u64::MAX, &mut |key, _| {
        uses_from[key[0] as usize] += 1
    });
    let mut owners = Vec::new();
    // The over-used face whose third use comes first: (first use, third use).
    let mut overused: Option<(FaceUse, FaceUse)> = None;
    let total: usize = uses_from.iter().map(|&c| c as usize).sum();
    let mut pass: Vec<(FaceKey, FaceUse)> = Vec::with_capacity(total.min(per_pass));
    for (start, end) in crate::preprocess::pass_ranges(&uses_from, per_pass) {
        pass.clear();
        let (s, e) = (start as u64, end as u64);
        for_each_face(cells, s..e, &mut |key, u| {
            if (s..e).contains(&u64::from(key[0])) {
                pass.push((*key, u));
            }
        });
        pass.sort_unstable();
        for group in pass.chunk_by(|a, b| a.0 == b.0) {
            match group {
                [(_, only)] => owners.push(*only),
                [_, _] => {}
                [(_, first), _, (_, third), ..] => {
                    if overused.is_none_or(|(_, t)| *third < t) {
                        overused = Some((*first, *third));
                    }
                }
                [] => {}
            }
        }
    }
    if let Some((first, third)) = overused {
        let ci = use_cell(third);
        let local = cell_faces(cells.kind(ci))[use_slot(third)];
        let (nodes, n) = face_nodes(cells.cell(ci), local).unwrap_or(([u32::MAX; 4], 0));
        return Err(Error::BadInput(format!(
            "boundary extraction: the face with nodes {:?} is shared by more than two cells \
             (cells {} and {ci}, among others): the mesh is non-manifold or has duplicate cells",
            &nodes[..n],
            use_cell(first)
        )));
    }
    owners.sort_unstable();
    Ok(owners)
}

/// Checks the cell arrays are consistent with each other and with `points`, and that every point a
/// cell uses is finite.
fn validate(points: &[[f32; 3]], cells: &Cells) -> Result<()> {
    if points.is_empty() {
        return Err(Error::BadInput(
            "boundary extraction: the mesh has no points".into(),
        ));
    }
    if cells.is_empty() {
        return Err(Error::BadInput(
            "boundary extraction: the mesh has no cells".into(),
        ));
    }
    cells
        .check()
        .map_err(|e| Error::BadInput(format!("boundary extraction: {e}")))?;
    for i in 0..cells.len() {
        for &v in cells.cell(i) {
            let Some(p) = points.get(v as usize) else {
                return Err(Error::BadInput(format!(
                    "boundary extraction: cell {i} uses point {v}, but there are only {} points",
                    points.len()
                )));
            };
            if !p.iter().all(|c| c.is_finite()) {
                return Err(Error::BadInput(format!(
                    "boundary extraction: point {v} (used by cell {i}) is not finite: {p:?}"
                )));
            }
        }
    }
    Ok(())
}

/// Extracts the boundary surface of an unstructured mesh: the faces used by exactly one cell,
/// triangulated and oriented outwards (away from the owning cell's centroid).
///
/// The result holds only the points the surface uses, renumbered in order of first use; its
/// triangles come in cell order, so the output is deterministic.
///
/// # Errors
/// [`Error::BadInput`] for a mesh with no points or no cells, inconsistent cell arrays, indices out
/// of range, non-finite points, a face shared by more than two cells (non-manifold), or a mesh
/// with no boundary face at all.
pub fn extract_boundary(points: &[[f32; 3]], cells: &Cells) -> Result<TriMesh> {
    extract_boundary_welded(points, cells).map(|(mesh, _)| mesh)
}

/// [`extract_boundary`], also returning how many points were welded: a point whose position
/// repeats an earlier point's exactly stands for that point in the cells, so faces that two cells
/// share through copies of their nodes (the seam of an O-grid, the faces between the pieces of a
/// parallel file, a discontinuous-Galerkin mesh that writes every cell's own nodes) are matched
/// and are not taken for boundary. Only exact repeats (the same f32 bits, −0 as 0): a tolerance
/// would also join the wall layers of a boundary-layer mesh, whose spacing in f32 can be as fine
/// as a seam's rounding. The cells are copied, welded, only where some points coincide; finding
/// out costs a sort of one `u32` a point.
///
/// # Errors
/// As [`extract_boundary`].
pub fn extract_boundary_welded(points: &[[f32; 3]], cells: &Cells) -> Result<(TriMesh, usize)> {
    validate(points, cells)?;
    match welded(points, cells) {
        Some((cells, n)) => Ok((boundary_from(points, &cells, FACES_PER_PASS)?, n)),
        None => Ok((boundary_from(points, cells, FACES_PER_PASS)?, 0)),
    }
}

/// The cells with every node replaced by the first point at its position, and the number of
/// points so replaced; `None` where no two points coincide.
fn welded(points: &[[f32; 3]], cells: &Cells) -> Option<(Cells, usize)> {
    let key = |i: u32| points[i as usize].map(|c| (c + 0.0).to_bits());
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.sort_unstable_by_key(|&i| (key(i), i));
    if !order.windows(2).any(|w| key(w[0]) == key(w[1])) {
        return None;
    }
    let mut canonical: Vec<u32> = (0..points.len() as u32).collect();
    let mut repeats = 0;
    let mut first = order[0];
    for &i in &order[1..] {
        if key(i) == key(first) {
            canonical[i as usize] = first;
            repeats += 1;
        } else {
            first = i;
        }
    }
    drop(order);
    let mut out = Cells::default();
    let mut nodes = Vec::with_capacity(8);
    for c in 0..cells.len() {
        nodes.clear();
        nodes.extend(cells.cell(c).iter().map(|&v| canonical[v as usize]));
        out.push(cells.kind(c), &nodes);
    }
    Some((out, repeats))
}

/// [`extract_boundary`] with at most `per_pass` face uses per pass (tests use tiny ones).
fn boundary_from(points: &[[f32; 3]], cells: &Cells, per_pass: usize) -> Result<TriMesh> {
    let owners = boundary_faces(cells, points.len(), per_pass)?;

    // Emit the faces used once, in cell order, oriented away from the owning centroid.
    let mut remap = vec![u32::MAX; points.len()];
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    let mut index_of = |v: u32, vertices: &mut Vec<[f32; 3]>| -> u32 {
        let slot = &mut remap[v as usize];
        if *slot == u32::MAX {
            *slot = vertices.len() as u32;
            vertices.push(points[v as usize]);
        }
        *slot
    };
    for u in owners {
        let ci = use_cell(u);
        let cell = cells.cell(ci);
        let local = cell_faces(cells.kind(ci))[use_slot(u)];
        let Some((mut nodes, n)) = face_nodes(cell, local) else {
            continue;
        };
        let poly = &mut nodes[..n];
        if face_points_inwards(points, cell, poly) {
            poly.reverse();
        }
        let tris: &[[usize; 3]] = if n == 3 {
            &[[0, 1, 2]]
        } else if shorter_diagonal_is_02(points, poly) {
            &[[0, 1, 2], [0, 2, 3]]
        } else {
            &[[0, 1, 3], [1, 2, 3]]
        };
        for t in tris {
            triangles.push([
                index_of(poly[t[0]], &mut vertices),
                index_of(poly[t[1]], &mut vertices),
                index_of(poly[t[2]], &mut vertices),
            ]);
        }
    }
    if triangles.is_empty() {
        return Err(Error::BadInput(
            "boundary extraction: no face is used by exactly one cell (every cell is degenerate)"
                .into(),
        ));
    }
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

/// Whether the polygon's (Newell) normal points towards the centroid of the cell's distinct nodes.
fn face_points_inwards(points: &[[f32; 3]], cell: &[u32], poly: &[u32]) -> bool {
    let mut distinct: Vec<u32> = cell.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    let mut cell_c = [0.0; 3];
    for &v in &distinct {
        let p = to_f64(points[v as usize]);
        (0..3).for_each(|k| cell_c[k] += p[k]);
    }
    let inv = 1.0 / distinct.len() as f64;
    cell_c.iter_mut().for_each(|c| *c *= inv);

    // Newell's normal is exact for planar polygons and a good average for warped quads.
    let mut normal = [0.0; 3];
    let mut face_c = [0.0; 3];
    for (i, &v) in poly.iter().enumerate() {
        let a = to_f64(points[v as usize]);
        let b = to_f64(points[poly[(i + 1) % poly.len()] as usize]);
        normal[0] += (a[1] - b[1]) * (a[2] + b[2]);
        normal[1] += (a[2] - b[2]) * (a[0] + b[0]);
        normal[2] += (a[0] - b[0]) * (a[1] + b[1]);
        (0..3).for_each(|k| face_c[k] += a[k]);
    }
    let inv = 1.0 / poly.len() as f64;
    face_c.iter_mut().for_each(|c| *c *= inv);
    dot(normal, sub(face_c, cell_c)) < 0.0
}

/// For a quad `0 1 2 3`: whether diagonal 0–2 is no longer than 1–3 (the better split).
fn shorter_diagonal_is_02(points: &[[f32; 3]], q: &[u32]) -> bool {
    let p = |i: usize| to_f64(points[q[i] as usize]);
    let d02 = sub(p(2), p(0));
    let d13 = sub(p(3), p(1));
    dot(d02, d02) <= dot(d13, d13)
}

/// What [`surface_report`] found about a triangle surface.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceReport {
    /// Triangles in the mesh.
    pub triangles: usize,
    /// Vertices in the mesh (used or not).
    pub vertices: usize,
    /// Every edge is used by exactly two triangles (a watertight surface), there is at least one
    /// edge and no invalid triangle. Says nothing about orientation: see `inconsistent_edges`.
    pub closed: bool,
    /// Edges used by exactly one triangle (the rims of holes).
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub nonmanifold_edges: usize,
    /// Edges used by exactly two triangles that traverse it in the same direction, i.e. whose
    /// orientations disagree.
    pub inconsistent_edges: usize,
    /// Triangles with (numerically) no area: a repeated vertex index, or an area below
    /// [`ZERO_AREA_RATIO`] × their longest edge squared.
    pub zero_area_triangles: usize,
    /// Triangles with a vertex index out of range (left out of every other count).
    pub invalid_triangles: usize,
    /// Σ det(a, b, c) / 6 over the triangles: the enclosed volume for a closed surface that faces
    /// outwards, negative for one that faces inwards.
    pub signed_volume: f64,
}

/// A triangle counts as having zero area when twice its area (the cross product's length) is at
/// most this fraction of its longest edge squared: its height is then below 10⁻⁶ of its length,
/// where single-precision vertices no longer define a normal reliably.
pub const ZERO_AREA_RATIO: f64 = 1e-6;

/// Whether a triangle (with distinct indices) has numerically zero area; see [`ZERO_AREA_RATIO`].
pub(crate) fn is_zero_area(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> bool {
    let (a, b, c) = (to_f64(a), to_f64(b), to_f64(c));
    let (ab, bc, ca) = (sub(b, a), sub(c, b), sub(a, c));
    let n = cross(ab, sub(c, a));
    let longest = dot(ab, ab).max(dot(bc, bc)).max(dot(ca, ca));
    let twice_area = dot(n, n).sqrt();
    twice_area.is_nan() || twice_area <= ZERO_AREA_RATIO * longest
}

/// Counts a triangle surface's open, non-manifold and inconsistently oriented edges, its
/// zero-area triangles and its signed volume. Never fails: out-of-range triangles are counted in
/// `invalid_triangles` and otherwise ignored.
pub fn surface_report(mesh: &TriMesh) -> SurfaceReport {
    // Per undirected edge (lo, hi): uses, and uses in the lo → hi direction.
    let mut edges: HashMap<(u32, u32), (u32, u32)> =
        HashMap::with_capacity(mesh.triangles.len() * 2);
    let mut zero_area = 0;
    let mut invalid = 0;
    let mut volume = 0.0;
    let nv = mesh.vertices.len();
    for t in &mesh.triangles {
        if t.iter().any(|&i| i as usize >= nv) {
            invalid += 1;
            continue;
        }
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        volume += dot(to_f64(a), cross(to_f64(b), to_f64(c))) / 6.0;
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            zero_area += 1;
            continue;
        }
        if is_zero_area(a, b, c) {
            zero_area += 1;
        }
        for k in 0..3 {
            let (u, v) = (t[k], t[(k + 1) % 3]);
            let e = edges.entry((u.min(v), u.max(v))).or_insert((0, 0));
            e.0 += 1;
            if u < v {
                e.1 += 1;
            }
        }
    }
    let mut boundary_edges = 0;
    let mut nonmanifold_edges = 0;
    let mut inconsistent_edges = 0;
    for &(uses, forward) in edges.values() {
        match uses {
            1 => boundary_edges += 1,
            2 if forward != 1 => inconsistent_edges += 1,
            2 => {}
            _ => nonmanifold_edges += 1,
        }
    }
    SurfaceReport {
        triangles: mesh.triangles.len(),
        vertices: nv,
        closed: invalid == 0 && !edges.is_empty() && boundary_edges == 0 && nonmanifold_edges == 0,
        boundary_edges,
        nonmanifold_edges,
        inconsistent_edges,
        zero_area_triangles: zero_area,
        invalid_triangles: invalid,
        signed_volume: volume,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells_of(list: &[(CellKind, &[u32])]) -> Cells {
        let mut cells = Cells::default();
        for (kind, nodes) in list {
            cells.push(*kind, nodes);
        }
        cells
    }

    /// The surface is closed and consistently oriented with the expected triangle count, and it
    /// encloses +`volume` (an inward-facing surface would give −volume).
    fn assert_closed_outward(mesh: &TriMesh, volume: f64, triangles: usize) {
        let r = surface_report(mesh);
        assert_eq!(r.triangles, triangles, "{r:?}");
        assert!(r.closed, "{r:?}");
        assert_eq!(r.inconsistent_edges, 0, "{r:?}");
        assert_eq!(r.zero_area_triangles, 0, "{r:?}");
        assert!(
            (r.signed_volume - volume).abs() < 1e-6 * volume.max(1.0),
            "{r:?} vs {volume}"
        );
    }

    /// Normal of triangle t and its centroid.
    fn normal_and_centre(mesh: &TriMesh, t: [u32; 3]) -> ([f64; 3], [f64; 3]) {
        let [a, b, c] = t.map(|i| to_f64(mesh.vertices[i as usize]));
        let n = cross(sub(b, a), sub(c, a));
        let centre = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
        (n, centre)
    }

    const UNIT_TETRA: [[f32; 3]; 4] = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]];

    /// The unit cube's corners in VTK hexahedron order: the bottom face counter-clockwise, then
    /// the top.
    const UNIT_CUBE: [[f32; 3]; 8] = [
        [0., 0., 0.],
        [1., 0., 0.],
        [1., 1., 0.],
        [0., 1., 0.],
        [0., 0., 1.],
        [1., 0., 1.],
        [1., 1., 1.],
        [0., 1., 1.],
    ];

    /// A right prism on the triangle (0,0)-(1,0)-(0,1), height 2 (volume 1), in VTK wedge order.
    const WEDGE: [[f32; 3]; 6] = [
        [0., 0., 0.],
        [1., 0., 0.],
        [0., 1., 0.],
        [0., 0., 2.],
        [1., 0., 2.],
        [0., 1., 2.],
    ];

    #[test]
    fn one_tetra_faces_outwards() {
        let mesh =
            extract_boundary(&UNIT_TETRA, &cells_of(&[(CellKind::Tetra, &[0, 1, 2, 3])])).unwrap();
        assert_eq!(mesh.vertices.len(), 4);
        assert_closed_outward(&mesh, 1.0 / 6.0, 4);
        // A convex cell: every face normal points away from the centroid.
        let centroid = [0.25; 3];
        for &t in &mesh.triangles {
            let (n, c) = normal_and_centre(&mesh, t);
            assert!(
                dot(n, sub(c, centroid)) > 0.0,
                "triangle {t:?} faces inwards"
            );
        }
    }

    #[test]
    fn inverted_tetra_still_faces_outwards() {
        // Nodes listed in the mirrored order (negative VTK volume).
        let mesh =
            extract_boundary(&UNIT_TETRA, &cells_of(&[(CellKind::Tetra, &[0, 2, 1, 3])])).unwrap();
        assert_closed_outward(&mesh, 1.0 / 6.0, 4);
    }

    /// Points of an (nx+1)×(ny+1)×(nz+1) lattice with spacing h, x fastest, and its hexahedra in
    /// VTK order; `flip(i)` mirrors cell i's node order (top and bottom swapped).
    fn hex_block(n: [usize; 3], h: f32, flip: impl Fn(usize) -> bool) -> (Vec<[f32; 3]>, Cells) {
        let id = |i: usize, j: usize, k: usize| (i + (n[0] + 1) * (j + (n[1] + 1) * k)) as u32;
        let mut points = Vec::new();
        for k in 0..=n[2] {
            for j in 0..=n[1] {
                for i in 0..=n[0] {
                    points.push([i as f32 * h, j as f32 * h, k as f32 * h]);
                }
            }
        }
        let mut list = Vec::new();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let bottom = [
                        id(i, j, k),
                        id(i + 1, j, k),
                        id(i + 1, j + 1, k),
                        id(i, j + 1, k),
                    ];
                    let top = bottom.map(|v| v + ((n[0] + 1) * (n[1] + 1)) as u32);
                    let nodes: Vec<u32> = if flip(list.len()) {
                        top.iter().chain(&bottom).copied().collect()
                    } else {
                        bottom.iter().chain(&top).copied().collect()
                    };
                    list.push(nodes);
                }
            }
        }
        let refs: Vec<(CellKind, &[u32])> = list
            .iter()
            .map(|c| (CellKind::Hexahedron, c.as_slice()))
            .collect();
        (points, cells_of(&refs))
    }

    /// The bounded-memory passes agree with one pass over everything, boundary and errors alike.
    #[test]
    fn many_small_passes_find_the_same_boundary() {
        let g = crate::preprocess::grid_hexahedra([6, 5, 4]);
        let pts: Vec<[f32; 3]> = (0..120)
            .map(|i| [(i % 6) as f32, ((i / 6) % 5) as f32, (i / 30) as f32])
            .collect();
        let mut dup = g.clone();
        for c in [3usize, 7, 3, 7] {
            let nodes = dup.cell(c).to_vec();
            dup.push(dup.kind(c), &nodes);
        }
        for cells in [&g, &dup] {
            let one = boundary_from(&pts, cells, usize::MAX).map_err(|e| e.to_string());
            for per_pass in [1, 5, 1000] {
                let many = boundary_from(&pts, cells, per_pass).map_err(|e| e.to_string());
                assert_eq!(one, many, "{per_pass} per pass");
            }
        }
        let e = boundary_from(&pts, &dup, 1).unwrap_err().to_string();
        assert!(e.contains("(cells 2 and 60"), "{e}");
        assert_closed_outward(&boundary_from(&pts, &g, 3).unwrap(), 5.0 * 4.0 * 3.0, 188);
    }

    #[test]
    fn one_hex_is_a_unit_cube() {
        let (points, cells) = hex_block([1, 1, 1], 1.0, |_| false);
        let mesh = extract_boundary(&points, &cells).unwrap();
        assert_eq!(mesh.vertices.len(), 8);
        assert_closed_outward(&mesh, 1.0, 12);
    }

    #[test]
    fn two_hexes_drop_their_shared_face() {
        let (points, cells) = hex_block([2, 1, 1], 1.0, |_| false);
        let mesh = extract_boundary(&points, &cells).unwrap();
        assert_eq!(mesh.vertices.len(), 12);
        assert_closed_outward(&mesh, 2.0, 20);
        // The shared face is the plane x = 1: no triangle may lie in it.
        for t in &mesh.triangles {
            let on_plane = t.iter().all(|&i| mesh.vertices[i as usize][0] == 1.0);
            assert!(!on_plane, "shared face kept: {t:?}");
        }
    }

    /// A mesh that writes every cell's own nodes (a discontinuous-Galerkin export): the copies
    /// of the shared face's nodes are welded, so the face is dropped as when the nodes are shared;
    /// points that merely lie close are not.
    #[test]
    fn nodes_written_per_cell_are_welded() {
        let (points, cells) = hex_block([2, 1, 1], 1.0, |_| false);
        let (_, none) = extract_boundary_welded(&points, &cells).unwrap();
        assert_eq!(none, 0);
        let mut own_points = Vec::new();
        let mut own = Cells::default();
        for c in 0..cells.len() {
            let base = own_points.len() as u32;
            own_points.extend(cells.cell(c).iter().map(|&v| points[v as usize]));
            let nodes: Vec<u32> = (base..base + 8).collect();
            own.push(cells.kind(c), &nodes);
        }
        let (mesh, welded) = extract_boundary_welded(&own_points, &own).unwrap();
        assert_eq!(welded, 4);
        assert_closed_outward(&mesh, 2.0, 20);
        // Unwelded (a copy one ulp away), the shared face is two walls.
        let nudged = f32::from_bits(1.0f32.to_bits() + 1);
        for p in own_points.iter_mut().skip(8) {
            if p[0] == 1.0 {
                p[0] = nudged;
            }
        }
        let (mesh, welded) = extract_boundary_welded(&own_points, &own).unwrap();
        assert_eq!((welded, mesh.triangles.len()), (0, 24));
    }

    #[test]
    fn structured_block_is_closed_with_the_right_volume() {
        let n = 5;
        let h = 0.3;
        // Every third cell lists its nodes mirrored: the surface must not notice.
        let (points, cells) = hex_block([n, n, n], h, |i| i % 3 == 0);
        let mesh = extract_boundary(&points, &cells).unwrap();
        let expected_volume = (n as f64 * f64::from(h)).powi(3);
        assert_closed_outward(&mesh, expected_volume, 6 * n * n * 2);
        // Only surface lattice points survive, renumbered densely.
        assert_eq!(mesh.vertices.len(), (n + 1).pow(3) - (n - 1).pow(3));
        assert_eq!(surface_report(&mesh).vertices, mesh.vertices.len());
    }

    #[test]
    fn one_wedge_and_one_pyramid() {
        let mesh =
            extract_boundary(&WEDGE, &cells_of(&[(CellKind::Wedge, &[0, 1, 2, 3, 4, 5])])).unwrap();
        assert_closed_outward(&mesh, 1.0, 8);

        // Unit-square base, apex at height 3: volume 1.
        let mut pyr_pts = UNIT_CUBE[..4].to_vec();
        pyr_pts.push([0.5, 0.5, 3.]);
        let mesh = extract_boundary(
            &pyr_pts,
            &cells_of(&[(CellKind::Pyramid, &[0, 1, 2, 3, 4])]),
        )
        .unwrap();
        assert_closed_outward(&mesh, 1.0, 6);
        // Inverted base order: still outward.
        let mesh = extract_boundary(
            &pyr_pts,
            &cells_of(&[(CellKind::Pyramid, &[0, 3, 2, 1, 4])]),
        )
        .unwrap();
        assert_closed_outward(&mesh, 1.0, 6);
    }

    #[test]
    fn mixed_mesh() {
        // A unit-cube hex; a pyramid on its top face (apex height 0.5); a wedge on its x = 1 face;
        // a tetra on the pyramid's y = 0 side face.
        let mut pts = UNIT_CUBE.to_vec();
        pts.extend([
            [0.5, 0.5, 1.5], // 8: apex
            [2., 0.5, 0.],   // 9, 10: wedge's far edge
            [2., 0.5, 1.],
        ]);
        // Tetra tip: 0.3·(0, −1, 1) off the centroid of the face (4, 5, 8).
        pts.push([0.5, 1.0 / 6.0 - 0.3, 7.0 / 6.0 + 0.3]);
        let cells = cells_of(&[
            (CellKind::Hexahedron, &[0, 1, 2, 3, 4, 5, 6, 7]),
            (CellKind::Pyramid, &[4, 5, 6, 7, 8]),
            (CellKind::Wedge, &[1, 2, 9, 5, 6, 10]),
            (CellKind::Tetra, &[4, 5, 8, 11]),
        ]);
        // Volumes: hex 1; pyramid 1·0.5/3; wedge ½·1·1; tetra (face area)·(height)/3 with face
        // area ½·|(0,−½,½)| and height 0.3·√2.
        let face_area = 0.5 * (0.5f64).sqrt();
        let tetra = face_area * 0.3 * 2f64.sqrt() / 3.0;
        let volume = 1.0 + 0.5 / 3.0 + 0.5 + tetra;
        let mesh = extract_boundary(&pts, &cells).unwrap();
        // hex 4 quads, pyramid 3 sides, wedge 2 triangles + 2 quads, tetra 3 faces.
        assert_closed_outward(&mesh, volume, 8 + 3 + 6 + 3);
        assert_eq!(mesh.vertices.len(), pts.len());
    }

    #[test]
    fn collapsed_hex_is_a_wedge() {
        // Hex nodes 2 and 3 collapse onto point 2, 6 and 7 onto point 5.
        let cells = cells_of(&[(CellKind::Hexahedron, &[0, 1, 2, 2, 3, 4, 5, 5])]);
        let mesh = extract_boundary(&WEDGE, &cells).unwrap();
        assert_closed_outward(&mesh, 1.0, 8);
    }

    #[test]
    fn bad_meshes_are_errors() {
        let one_hex = hex_block([1, 1, 1], 1.0, |_| false);
        let msg = |r: Result<TriMesh>| match r {
            Err(Error::BadInput(m)) => m,
            other => panic!("expected BadInput, got {other:?}"),
        };
        assert!(msg(extract_boundary(&one_hex.0, &Cells::default())).contains("no cells"));
        assert!(msg(extract_boundary(&[], &one_hex.1)).contains("no points"));

        let mut out_of_range = one_hex.1.clone();
        out_of_range.connectivity[3] = 99;
        assert!(msg(extract_boundary(&one_hex.0, &out_of_range)).contains("point 99"));

        let mut short = one_hex.1.clone();
        short.connectivity.truncate(7);
        assert!(msg(extract_boundary(&one_hex.0, &short)).contains("need 8 node indices"));

        let mut nan = one_hex.0.clone();
        nan[5][1] = f32::NAN;
        assert!(msg(extract_boundary(&nan, &one_hex.1)).contains("not finite"));

        // Three cells on one face: two hexes and a duplicate of the second.
        let (points, two) = hex_block([2, 1, 1], 1.0, |_| false);
        let mut three = two.clone();
        let dup = two.cell(1).to_vec();
        three.push(CellKind::Hexahedron, &dup);
        assert!(msg(extract_boundary(&points, &three)).contains("more than two cells"));
    }

    #[test]
    fn report_finds_holes_flips_and_slivers() {
        let (points, cells) = hex_block([1, 1, 1], 1.0, |_| false);
        let cube = extract_boundary(&points, &cells).unwrap();

        // Remove the two triangles of the top face: a square hole with a 4-edge rim.
        let mut open = cube.clone();
        open.triangles
            .retain(|t| !t.iter().all(|&i| open.vertices[i as usize][2] == 1.0));
        assert_eq!(open.triangles.len(), 10);
        let r = surface_report(&open);
        assert!(!r.closed);
        assert_eq!(r.boundary_edges, 4);

        // Flip one triangle: its three edges disagree with their neighbours.
        let mut flipped = cube.clone();
        flipped.triangles[0].swap(1, 2);
        let r = surface_report(&flipped);
        assert!(r.closed);
        assert_eq!(r.inconsistent_edges, 3);

        // A sliver and a repeated-index triangle are zero-area; an out-of-range one is invalid.
        let mut bad = cube.clone();
        bad.vertices
            .extend([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 0.0, 1e-7]]);
        bad.triangles.push([8, 9, 10]);
        bad.triangles.push([2, 2, 3]);
        bad.triangles.push([0, 1, 100]);
        let r = surface_report(&bad);
        assert_eq!(r.zero_area_triangles, 2);
        assert_eq!(r.invalid_triangles, 1);
        assert!(!r.closed);

        // Reversing every triangle negates the volume.
        let mut inward = cube.clone();
        inward.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert!((surface_report(&inward).signed_volume + 1.0).abs() < 1e-9);
    }
}
