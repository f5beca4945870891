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

/// Unstructured cells: the point indices of each cell, cell after cell, in `connectivity`.
///
/// A mesh of one kind (all tetrahedra, all hexahedra: most meshes) is stored as its connectivity
/// alone, cell `i` at `i · nodes`; a mixed one also keeps each cell's kind and start. On a
/// tetrahedral mesh of ~6 cells per point that saves 9 B a cell, 54 B a point, against the
/// 4 B × 4 a cell of the connectivity itself. [`Cells::push`] switches layouts as needed.
#[derive(Clone, Debug, PartialEq)]
pub struct Cells {
    /// Point indices, cell after cell.
    pub connectivity: Vec<u32>,
    layout: Layout,
}

#[derive(Clone, Debug, PartialEq)]
enum Layout {
    /// `count` cells of one kind.
    Uniform { kind: CellKind, count: usize },
    /// Each cell's kind, and its start in the connectivity plus one final end.
    Mixed {
        kinds: Vec<CellKind>,
        offsets: Vec<usize>,
    },
}

impl Default for Cells {
    fn default() -> Self {
        Self {
            connectivity: Vec::new(),
            layout: Layout::Uniform {
                kind: CellKind::Tetra,
                count: 0,
            },
        }
    }
}

impl Cells {
    /// `count` cells of one `kind` whose nodes are `connectivity`, `kind.nodes()` a cell; `None`
    /// when the lengths disagree.
    pub fn uniform(kind: CellKind, connectivity: Vec<u32>) -> Option<Self> {
        connectivity
            .len()
            .is_multiple_of(kind.nodes())
            .then(|| Self {
                layout: Layout::Uniform {
                    kind,
                    count: connectivity.len() / kind.nodes(),
                },
                connectivity,
            })
    }

    /// Cells from a kind per cell and `offsets` (each cell's start, plus one final end), kept in
    /// the uniform layout when every kind is the same. `None` when the lists disagree (a cell
    /// whose node count is not its kind's, offsets out of order or past the connectivity).
    pub fn from_lists(
        kinds: Vec<CellKind>,
        offsets: Vec<usize>,
        connectivity: Vec<u32>,
    ) -> Option<Self> {
        let consistent = offsets.len() == kinds.len() + 1
            && offsets.first() == Some(&0)
            && offsets.last() == Some(&connectivity.len())
            && kinds
                .iter()
                .zip(offsets.windows(2))
                .all(|(k, w)| w[1].checked_sub(w[0]) == Some(k.nodes()));
        if !consistent {
            return None;
        }
        match kinds.first() {
            Some(&k) if kinds.iter().all(|&x| x == k) => Self::uniform(k, connectivity),
            None => Some(Self::default()),
            Some(_) => Some(Self {
                connectivity,
                layout: Layout::Mixed { kinds, offsets },
            }),
        }
    }

    /// Appends a cell of `kind` (its `kind.nodes()` nodes first in `nodes`).
    pub fn push(&mut self, kind: CellKind, nodes: &[u32]) {
        let nodes = &nodes[..kind.nodes().min(nodes.len())];
        match &mut self.layout {
            Layout::Uniform { count: 0, .. } if nodes.len() == kind.nodes() => {
                self.layout = Layout::Uniform { kind, count: 1 };
            }
            Layout::Uniform { kind: k, count } if *k == kind && nodes.len() == kind.nodes() => {
                *count += 1;
            }
            Layout::Uniform { kind: k, count } => {
                let (k, count) = (*k, *count);
                let offsets = (0..=count).map(|i| i * k.nodes()).collect();
                self.layout = Layout::Mixed {
                    kinds: vec![k; count],
                    offsets,
                };
                return self.push(kind, nodes);
            }
            Layout::Mixed { kinds, offsets } => {
                kinds.push(kind);
                offsets.push(self.connectivity.len() + nodes.len());
            }
        }
        self.connectivity.extend_from_slice(nodes);
    }

    /// Room for `cells` more cells of `nodes` nodes each.
    pub fn reserve(&mut self, cells: usize, nodes: usize) {
        self.connectivity.reserve(cells * nodes);
        if let Layout::Mixed { kinds, offsets } = &mut self.layout {
            kinds.reserve(cells);
            offsets.reserve(cells);
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        match &self.layout {
            Layout::Uniform { count, .. } => *count,
            Layout::Mixed { kinds, .. } => kinds.len(),
        }
    }

    /// Whether there are no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether every cell is of one kind (stored as its connectivity alone).
    pub fn is_uniform(&self) -> bool {
        matches!(self.layout, Layout::Uniform { .. })
    }

    /// The kind of cell `i`.
    pub fn kind(&self, i: usize) -> CellKind {
        match &self.layout {
            Layout::Uniform { kind, .. } => *kind,
            Layout::Mixed { kinds, .. } => kinds[i],
        }
    }

    /// The kind of each cell, in order.
    pub fn kinds(&self) -> impl ExactSizeIterator<Item = CellKind> + '_ {
        (0..self.len()).map(|i| self.kind(i))
    }

    /// The point indices of cell `i`.
    pub fn cell(&self, i: usize) -> &[u32] {
        match &self.layout {
            Layout::Uniform { kind, .. } => {
                let k = kind.nodes();
                &self.connectivity[i * k..i * k + k]
            }
            Layout::Mixed { offsets, .. } => &self.connectivity[offsets[i]..offsets[i + 1]],
        }
    }

    /// Checks that the lists agree (what [`Cells::push`] keeps, unless `connectivity` was edited
    /// by hand): the message names the first cell that does not.
    pub fn check(&self) -> Result<(), String> {
        match &self.layout {
            Layout::Uniform { kind, count } => {
                if self.connectivity.len() != count * kind.nodes() {
                    return Err(format!(
                        "{count} {kind:?} cells need {} node indices, found {}",
                        count * kind.nodes(),
                        self.connectivity.len()
                    ));
                }
            }
            Layout::Mixed { kinds, offsets } => {
                if offsets.len() != kinds.len() + 1
                    || offsets.last() != Some(&self.connectivity.len())
                {
                    return Err("inconsistent cell offsets".into());
                }
                for (i, (k, w)) in kinds.iter().zip(offsets.windows(2)).enumerate() {
                    if w[1].checked_sub(w[0]) != Some(k.nodes()) {
                        return Err(format!("cell {i} ({k:?}) has the wrong number of nodes"));
                    }
                }
            }
        }
        Ok(())
    }

    /// The bytes the lists hold (capacity, not length).
    pub fn heap_bytes(&self) -> usize {
        4 * self.connectivity.capacity()
            + match &self.layout {
                Layout::Uniform { .. } => 0,
                Layout::Mixed { kinds, offsets } => kinds.capacity() + 8 * offsets.capacity(),
            }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_kind_is_stored_as_connectivity_alone_and_mixing_switches_layout() {
        let mut c = Cells::default();
        assert!(c.is_empty() && c.is_uniform());
        c.push(CellKind::Tetra, &[0, 1, 2, 3]);
        c.push(CellKind::Tetra, &[1, 2, 3, 4]);
        assert!(c.is_uniform());
        assert_eq!(c.heap_bytes(), 4 * c.connectivity.capacity());
        c.push(CellKind::Pyramid, &[0, 1, 2, 3, 4, 9, 9, 9]);
        assert!(!c.is_uniform());
        assert_eq!(c.len(), 3);
        assert_eq!(c.cell(1), &[1, 2, 3, 4]);
        assert_eq!(c.cell(2), &[0, 1, 2, 3, 4]);
        assert_eq!(
            c.kinds().collect::<Vec<_>>(),
            [CellKind::Tetra, CellKind::Tetra, CellKind::Pyramid]
        );
        // The same cells from lists; one kind comes back uniform.
        let lists = Cells::from_lists(
            vec![CellKind::Tetra, CellKind::Tetra, CellKind::Pyramid],
            vec![0, 4, 8, 13],
            c.connectivity.clone(),
        );
        assert_eq!(lists.as_ref(), Some(&c));
        let tets = Cells::from_lists(vec![CellKind::Tetra; 2], vec![0, 4, 8], vec![0; 8]).unwrap();
        assert!(tets.is_uniform() && tets.len() == 2);
        assert_eq!(Cells::uniform(CellKind::Tetra, vec![0; 8]), Some(tets));
        // Lists that disagree are refused.
        assert!(Cells::from_lists(vec![CellKind::Tetra], vec![0, 5], vec![0; 5]).is_none());
        assert!(Cells::from_lists(vec![CellKind::Tetra], vec![0, 4], vec![0; 5]).is_none());
        assert!(Cells::from_lists(vec![], vec![0], vec![]).is_some());
        assert!(Cells::uniform(CellKind::Hexahedron, vec![0; 12]).is_none());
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

impl Dataset {
    /// A closed surface read from `source` as a dataset: its vertices as the points, each with
    /// the value 0, in the field `surface` (`nif compress SURFACE.obj` normalises by these).
    pub fn of_surface(mesh: &TriMesh, source: &std::path::Path) -> Self {
        Self {
            points: mesh.vertices.clone(),
            values: vec![0.0; mesh.vertices.len()],
            source: source.to_path_buf(),
            field: "surface".into(),
            ..Self::default()
        }
    }
}
