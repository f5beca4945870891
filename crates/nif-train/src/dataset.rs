//! The in-memory dataset every reader produces: sample points in world coordinates with one
//! scalar value each, plus the structure they came with (a grid, or unstructured cells), and
//! triangle surfaces for boundaries.

use std::path::PathBuf;

/// A structured grid's layout: points are stored x fastest, then y, then z (VTK order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridInfo {
    /// Points along x, y, z.
    pub dims: [usize; 3],
    /// World position of point (0, 0, 0).
    pub origin: [f64; 3],
    /// Distance between neighbouring points along each axis.
    pub spacing: [f64; 3],
}

/// The cell types nif understands (VTK's linear 3-D cells).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CellKind {
    /// 4 nodes.
    Tetra,
    /// 8 nodes, VTK ordering.
    Hexahedron,
    /// 6 nodes (a triangular prism), VTK ordering.
    Wedge,
    /// 5 nodes, VTK ordering (base quad then apex).
    Pyramid,
}

impl CellKind {
    /// Nodes per cell.
    pub fn nodes(self) -> usize {
        match self {
            Self::Tetra => 4,
            Self::Hexahedron => 8,
            Self::Wedge => 6,
            Self::Pyramid => 5,
        }
    }
}

/// Unstructured cells: `connectivity[offsets[i]..offsets[i + 1]]` are the point indices of cell i.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cells {
    /// Kind of each cell.
    pub kinds: Vec<CellKind>,
    /// Start of each cell in `connectivity`, plus one final end offset.
    pub offsets: Vec<usize>,
    /// Point indices.
    pub connectivity: Vec<u32>,
}

impl Cells {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.kinds.len()
    }

    /// Whether there are no cells.
    pub fn is_empty(&self) -> bool {
        self.kinds.is_empty()
    }

    /// The point indices of cell `i`.
    pub fn cell(&self, i: usize) -> &[u32] {
        &self.connectivity[self.offsets[i]..self.offsets[i + 1]]
    }
}

/// A triangle surface (a domain boundary), world coordinates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<[f32; 3]>,
    /// Vertex indices, three per triangle, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// The axis-aligned box from `lo` to `hi` as 12 triangles, counter-clockwise seen from
    /// outside: the boundary of a grid's domain, and the test meshes' cube.
    pub fn cuboid(lo: [f32; 3], hi: [f32; 3]) -> TriMesh {
        // Vertex k has coordinate a at `hi` when bit a of k is set.
        let vertices = (0..8)
            .map(|k| [0, 1, 2].map(|a| if k >> a & 1 == 1 { hi[a] } else { lo[a] }))
            .collect();
        let quads = [
            [0, 2, 3, 1], // z-
            [4, 5, 7, 6], // z+
            [0, 1, 5, 4], // y-
            [2, 6, 7, 3], // y+
            [0, 4, 6, 2], // x-
            [1, 3, 7, 5], // x+
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        TriMesh {
            vertices,
            triangles,
        }
    }
}

/// A scalar dataset.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// Sample positions, world coordinates.
    pub points: Vec<[f32; 3]>,
    /// One value per point (the chosen field, component or magnitude).
    pub values: Vec<f32>,
    /// Set for structured grids.
    pub grid: Option<GridInfo>,
    /// Set for unstructured meshes.
    pub cells: Option<Cells>,
    /// Where it came from.
    pub source: PathBuf,
    /// The field it holds (`Temp`, `V:mag`, …).
    pub field: String,
}
