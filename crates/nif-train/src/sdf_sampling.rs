//! Signed-distance training samples around a triangle surface (the domain boundary), as the paper
//! (§III.B) and Davies et al. draw them: points on the surface, offset by Gaussian noise at two
//! scales, plus points uniform in the bounding sphere.
//!
//! **Distances.** The unsigned distance is exact: the closest point on the surface, found through
//! `parry3d`'s BVH. The sign (negative = inside) comes from
//! - the angle-weighted pseudo-normal of the closest feature (face, edge or vertex; Bærentzen &
//!   Aanæs 2005, as `parry3d`'s `TriMeshFlags::ORIENTED` implements it) when the surface is
//!   consistently oriented: exact for any point of a closed surface, and cheap;
//! - the generalized winding number (Jacobson et al. 2013), inside where |w| > ½, wherever the
//!   pseudo-normal means nothing: for points whose closest feature lies on the rim of a hole, and
//!   for every point when the orientation is inconsistent or some edge is non-manifold. It is
//!   evaluated hierarchically (Barill et al. 2018): a tree over the triangles stores each
//!   cluster's far-field expansion to second order, used once the query is farther than
//!   [`WINDING_BETA`] cluster radii, and exact solid angles are summed elsewhere (error about
//!   4·10⁻³ at β = 2 in the tests, far below the ½ threshold). Across a hole it makes the
//!   natural guess; [`SamplingReport::warnings`] says it was used.
//!
//! Exact duplicate vertices are welded first (OBJ files split vertices at texture seams), so
//! closedness is judged on the real connectivity. Zero-area triangles are left out of the geometry
//! with a warning. A surface that faces inwards (negative enclosed volume) is accepted with its
//! signs flipped and a warning.
//!
//! **Samples.** With `count` samples and uniform fraction u: `round(u·count)` points are uniform in
//! the bounding sphere; the rest are surface points (uniform by area) offset by N(0, σ²I), half
//! with σ = `sigma_near`·r and half with σ = `sigma_far`·r. The defaults, σ = 0.01 r and 0.1 r
//! with 20 % uniform, put most samples where the network must be sharp (the zero level set) while
//! still pinning the far field. Points and distances are in the mesh's (world) coordinates; the
//! caller divides by r. The order is shuffled, so any slice is a fair batch.
//!
//! **Determinism.** Sample i belongs to chunk i / [`CHUNK`], whose random stream is seeded from
//! (seed, chunk index) alone, and the shuffle is sequential: the same seed gives bit-identical
//! samples on any number of threads.

use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;
use std::sync::OnceLock;
use std::time::Instant;

use parry3d::math::Vector;
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::{TriMesh as ParryMesh, TriMeshFlags, TrianglePointLocation};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::boundary::{is_zero_area, surface_report};
use crate::dataset::TriMesh;
use crate::vec3::{V3, add, cross, dot, norm, scale, sub, to_f64};
use crate::{Error, Result};

/// Samples per random stream (and per parallel work item).
pub const CHUNK: usize = 4096;

/// The hierarchical winding number uses a cluster's far-field expansion once the query point is
/// farther than this many cluster radii from its centre (Barill et al. use 2).
pub const WINDING_BETA: f64 = 2.0;

/// Signed-distance samples, world coordinates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SdfSamples {
    /// Sample positions.
    pub points: Vec<[f32; 3]>,
    /// Signed distance to the surface at each point; negative inside.
    pub distances: Vec<f32>,
}

impl SdfSamples {
    /// The samples in `norm`'s normalised space: points in the unit sphere, distances over r
    /// (what the domain network is trained and scored on).
    pub fn normalised(&self, norm: &nif_core::Normalisation) -> (Vec<[f32; 3]>, Vec<f32>) {
        let pts = self
            .points
            .iter()
            .map(|p| norm.to_normalised((*p).into()).to_array())
            .collect();
        let r = norm.radius;
        (pts, self.distances.iter().map(|d| d / r).collect())
    }
}

/// How [`sample_sdf`] draws its samples.
#[derive(Clone, Debug, PartialEq)]
pub struct SdfSampleOptions {
    /// Samples in all (default 10⁶, the paper's choice).
    pub count: usize,
    /// Seed of every random stream.
    pub seed: u64,
    /// Standard deviation of the small Gaussian offsets, as a fraction of the bounding-sphere
    /// radius r (default 0.01).
    pub sigma_near: f32,
    /// Standard deviation of the large Gaussian offsets, as a fraction of r (default 0.1).
    pub sigma_far: f32,
    /// Fraction of samples uniform inside the bounding sphere (default 0.2).
    pub uniform_fraction: f32,
    /// Bounding sphere (centre, radius), world coordinates: pass the one the dataset is normalised
    /// with. `None` uses the sphere around the surface's bounding box centre that just contains
    /// every vertex.
    pub bounding_sphere: Option<([f32; 3], f32)>,
}

impl Default for SdfSampleOptions {
    fn default() -> Self {
        Self {
            count: 1_000_000,
            seed: 0,
            sigma_near: 0.01,
            sigma_far: 0.1,
            uniform_fraction: 0.2,
            bounding_sphere: None,
        }
    }
}

/// What [`sample_sdf`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct SamplingReport {
    /// The surface is closed and consistently oriented, so pseudo-normals gave the signs. When
    /// false, generalized winding numbers gave some (near holes) or all of them (inconsistent
    /// orientation), and `warnings` says which and why.
    pub closed: bool,
    /// Everything the user should know: holes, zero-area triangles, inverted orientation.
    pub warnings: Vec<String>,
    /// Wall-clock time, including building the acceleration structures.
    pub seconds: f64,
    /// Zero-area triangles left out.
    pub skipped_triangles: usize,
    /// Fraction of samples with a negative distance.
    pub inside_fraction: f32,
    /// The bounding sphere (centre, radius) the samples were drawn for.
    pub bounding_sphere: ([f32; 3], f32),
}

/// How inside/outside is decided.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Sign {
    /// Pseudo-normals of a closed, consistently oriented surface; `flip` for one facing inwards.
    PseudoNormal { flip: bool },
    /// A consistently oriented surface with holes: pseudo-normals, except where the closest
    /// point lies on a hole's rim, where |generalized winding number| > ½ decides.
    PseudoNormalOrWinding { flip: bool },
    /// |generalized winding number| > ½ everywhere (orientation inconsistent or non-manifold).
    Winding,
}

/// The open edges and their vertices of the kept triangles.
#[derive(Debug, Default)]
struct Rim {
    vertices: Vec<bool>,
    edges: HashSet<(u32, u32)>,
}

impl Rim {
    fn of(triangles: &[[u32; 3]], vertex_count: usize) -> Self {
        let mut uses: HashMap<(u32, u32), u32> = HashMap::with_capacity(triangles.len() * 2);
        for t in triangles {
            for k in 0..3 {
                *uses.entry(edge(t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        let mut rim = Self {
            vertices: vec![false; vertex_count],
            edges: HashSet::new(),
        };
        for (&(a, b), &n) in &uses {
            if n == 1 {
                rim.edges.insert((a, b));
                rim.vertices[a as usize] = true;
                rim.vertices[b as usize] = true;
            }
        }
        rim
    }

    /// Whether the closest-point feature `location` of triangle `t` touches the rim.
    fn touches(&self, t: [u32; 3], location: TrianglePointLocation) -> bool {
        match location {
            TrianglePointLocation::OnVertex(i) => self.vertices[t[i as usize % 3] as usize],
            // Parry numbers edges AB, BC, CA.
            TrianglePointLocation::OnEdge(i, _) => {
                let i = i as usize % 3;
                self.edges.contains(&edge(t[i], t[(i + 1) % 3]))
            }
            TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => false,
        }
    }
}

fn edge(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// The signed distance to a triangle surface, ready for many queries from many threads.
pub struct MeshSdf {
    mesh: ParryMesh,
    sign: Sign,
    /// The kept triangles.
    tris: Vec<[V3; 3]>,
    /// Their open edges.
    rim: Rim,
    /// Closed and consistently oriented (before zero-area triangles were dropped).
    closed: bool,
    /// Built on the first winding-number query (a closed surface may never need it).
    winding: OnceLock<WindingTree>,
    /// Running total of the kept triangles' areas.
    cumulative_area: Vec<f64>,
    warnings: Vec<String>,
    skipped: usize,
    bounds: (V3, V3),
}

impl std::fmt::Debug for MeshSdf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshSdf")
            .field("triangles", &self.tris.len())
            .field("sign", &self.sign)
            .field("warnings", &self.warnings)
            .finish_non_exhaustive()
    }
}

impl MeshSdf {
    /// Validates the surface, welds duplicate vertices, drops zero-area triangles, decides how to
    /// sign distances and builds the acceleration structures.
    ///
    /// # Errors
    /// [`Error::BadInput`] for a surface with no triangles, a non-finite vertex, an index out of
    /// range, or no triangle with a non-zero area.
    pub fn new(mesh: &TriMesh) -> Result<Self> {
        if mesh.triangles.is_empty() {
            return Err(Error::BadInput(
                "SDF sampling: the surface has no triangles".into(),
            ));
        }
        if let Some((i, v)) = mesh
            .vertices
            .iter()
            .enumerate()
            .find(|(_, v)| !v.iter().all(|c| c.is_finite()))
        {
            return Err(Error::BadInput(format!(
                "SDF sampling: surface vertex {i} is not finite: {v:?}"
            )));
        }
        let nv = mesh.vertices.len();
        if let Some((i, t)) = mesh
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&k| k as usize >= nv))
        {
            return Err(Error::BadInput(format!(
                "SDF sampling: triangle {i} {t:?} indexes past the {nv} vertices"
            )));
        }

        let welded = weld(mesh);
        let topology = surface_report(&welded);
        let good: Vec<[u32; 3]> = welded
            .triangles
            .iter()
            .copied()
            .filter(|t| {
                let distinct = t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
                distinct && {
                    let [a, b, c] = t.map(|k| welded.vertices[k as usize]);
                    !is_zero_area(a, b, c)
                }
            })
            .collect();
        let skipped = welded.triangles.len() - good.len();
        if good.is_empty() {
            return Err(Error::BadInput(format!(
                "SDF sampling: all {} triangles of the surface have zero area",
                welded.triangles.len()
            )));
        }

        let mut warnings = Vec::new();
        if skipped > 0 {
            warnings.push(format!(
                "{skipped} of {} triangles have zero area and were left out",
                welded.triangles.len()
            ));
        }
        let tris: Vec<[V3; 3]> = good
            .iter()
            .map(|t| t.map(|k| to_f64(welded.vertices[k as usize])))
            .collect();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in tris.iter().flatten() {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }

        // Orientation from the enclosed volume, taken about the box centre so that it means
        // something for a surface with small holes too.
        let mid = scale(add(lo, hi), 0.5);
        let volume: f64 = tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| sub(v, mid));
                dot(a, cross(b, c)) / 6.0
            })
            .sum();
        let consistent = topology.nonmanifold_edges == 0 && topology.inconsistent_edges == 0;
        let flip = consistent && volume < 0.0;
        let rim = Rim::of(&good, welded.vertices.len());
        let sign = match (consistent, rim.edges.is_empty()) {
            (false, _) => Sign::Winding,
            (true, true) => Sign::PseudoNormal { flip },
            (true, false) => Sign::PseudoNormalOrWinding { flip },
        };
        if !topology.closed {
            warnings.push(format!(
                "the surface is not closed ({} boundary edges, {} non-manifold edges): \
                 inside/outside comes from generalized winding numbers {}, which guess across \
                 holes",
                topology.boundary_edges,
                topology.nonmanifold_edges,
                if consistent {
                    "near its holes"
                } else {
                    "everywhere"
                },
            ));
        }
        if topology.inconsistent_edges > 0 {
            warnings.push(format!(
                "{} edges join triangles of opposite orientation: inside/outside comes from \
                 generalized winding numbers, which are wrong where the orientation flips",
                topology.inconsistent_edges
            ));
        }
        if flip {
            warnings.push(format!(
                "the surface faces inwards (signed volume {volume:.6e}): signs were flipped so \
                 that negative is inside"
            ));
        }

        let flags = match sign {
            Sign::Winding => TriMeshFlags::empty(),
            _ => TriMeshFlags::ORIENTED,
        };
        let vertices: Vec<Vector> = welded
            .vertices
            .iter()
            .map(|v| Vector::new(v[0], v[1], v[2]))
            .collect();
        let parry = ParryMesh::with_flags(vertices, good.clone(), flags)
            .map_err(|e| Error::BadInput(format!("SDF sampling: cannot index the surface: {e}")))?;

        let mut total = 0.0;
        let cumulative_area = tris
            .iter()
            .map(|t| {
                total += 0.5 * norm(cross(sub(t[1], t[0]), sub(t[2], t[0])));
                total
            })
            .collect();
        Ok(Self {
            mesh: parry,
            sign,
            tris,
            rim,
            closed: topology.closed && consistent,
            winding: OnceLock::new(),
            cumulative_area,
            warnings,
            skipped,
            bounds: (lo, hi),
        })
    }

    /// Signed distance from `p` to the surface, negative inside.
    pub fn signed_distance(&self, p: [f32; 3]) -> f32 {
        let q = Vector::new(p[0], p[1], p[2]);
        let (proj, (tri, location)) = self.mesh.project_local_point_and_get_location(q, false);
        let d = (q - proj.point).length();
        let inside = match self.sign {
            Sign::PseudoNormal { flip } => proj.is_inside != flip,
            Sign::PseudoNormalOrWinding { flip } => {
                let t = self.mesh.indices()[tri as usize];
                if self.rim.touches(t, location) {
                    self.winding_number(p).abs() > 0.5
                } else {
                    proj.is_inside != flip
                }
            }
            Sign::Winding => self.winding_number(p).abs() > 0.5,
        };
        if inside { -d } else { d }
    }

    /// Generalized winding number of the (kept) triangles at `p`: ≈ 1 inside a closed outward
    /// surface, ≈ 0 outside, fractional near holes. Hierarchical, see the module docs.
    pub fn winding_number(&self, p: [f32; 3]) -> f64 {
        self.winding
            .get_or_init(|| WindingTree::new(self.tris.clone()))
            .winding_number(to_f64(p))
    }

    /// Whether the surface is closed (every edge shared by two triangles) and consistently
    /// oriented, so that pseudo-normals give every sign.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// Warnings found while preparing the surface.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Zero-area triangles left out.
    pub fn skipped_triangles(&self) -> usize {
        self.skipped
    }

    /// Total area of the kept triangles.
    pub fn area(&self) -> f64 {
        self.cumulative_area.last().copied().unwrap_or(0.0)
    }

    /// The sphere around the kept triangles' bounding-box centre that just contains them.
    pub fn bounding_sphere(&self) -> ([f32; 3], f32) {
        let (lo, hi) = self.bounds;
        let c = scale(add(lo, hi), 0.5);
        let r = self
            .tris
            .iter()
            .flatten()
            .map(|v| norm(sub(*v, c)))
            .fold(0.0, f64::max);
        (c.map(|x| x as f32), r as f32)
    }

    /// A point uniform by area on the surface.
    fn surface_point(&self, rng: &mut Pcg64) -> V3 {
        let u = rng.random::<f64>() * self.area();
        let i = self
            .cumulative_area
            .partition_point(|&c| c <= u)
            .min(self.cumulative_area.len() - 1);
        let [a, b, c] = self.tris[i];
        let r1 = rng.random::<f64>().sqrt();
        let r2 = rng.random::<f64>();
        add(
            add(scale(a, 1.0 - r1), scale(b, r1 * (1.0 - r2))),
            scale(c, r1 * r2),
        )
    }
}

/// Merges vertices with bit-identical positions (−0 equal to +0) and renumbers the triangles.
fn weld(mesh: &TriMesh) -> TriMesh {
    let key = |v: &[f32; 3]| v.map(|c| if c == 0.0 { 0u32 } else { c.to_bits() });
    let mut first: HashMap<[u32; 3], u32> = HashMap::with_capacity(mesh.vertices.len());
    let mut vertices = Vec::with_capacity(mesh.vertices.len());
    let remap: Vec<u32> = mesh
        .vertices
        .iter()
        .map(|v| {
            *first.entry(key(v)).or_insert_with(|| {
                vertices.push(*v);
                (vertices.len() - 1) as u32
            })
        })
        .collect();
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|k| remap[k as usize]))
        .collect();
    TriMesh {
        vertices,
        triangles,
    }
}

/// One cluster of triangles in the winding-number tree, with the moments of its far-field
/// expansion about `centre` (n is a triangle's unit normal, u = x − centre, integrals over the
/// cluster's surface).
#[derive(Clone, Debug)]
struct WindingNode {
    /// Area-weighted centroid: the expansion centre.
    centre: V3,
    /// Farthest vertex from `centre`.
    radius: f64,
    /// ∫ n dA (the dipole moment).
    dipole: V3,
    /// `first[k][j]` = ∫ n_k u_j dA.
    first: [V3; 3],
    /// `second[k][j][l]` = ∫ n_k u_j u_l dA.
    second: [[V3; 3]; 3],
    /// Triangles `start..end` of the reordered list.
    start: u32,
    end: u32,
    /// Children `left` and `left + 1`, or [`NO_CHILD`] for a leaf.
    left: u32,
}

/// Hierarchical generalized winding number (Barill et al. 2018, their second-order expansion),
/// over triangles reordered so that every node owns a contiguous range.
struct WindingTree {
    tris: Vec<[V3; 3]>,
    nodes: Vec<WindingNode>,
}

const LEAF_SIZE: usize = 8;
const NO_CHILD: u32 = u32::MAX;

impl WindingTree {
    fn new(mut tris: Vec<[V3; 3]>) -> Self {
        let mut nodes = vec![Self::node_for(&tris, 0, tris.len())];
        // Breadth-first split: the children of a node are pushed together.
        let mut i = 0;
        while i < nodes.len() {
            let (start, end) = (nodes[i].start as usize, nodes[i].end as usize);
            if end - start > LEAF_SIZE {
                let mid = split_at_median(&mut tris[start..end]) + start;
                nodes[i].left = nodes.len() as u32;
                nodes.push(Self::node_for(&tris, start, mid));
                nodes.push(Self::node_for(&tris, mid, end));
            }
            i += 1;
        }
        Self { tris, nodes }
    }

    fn node_for(tris: &[[V3; 3]], start: usize, end: usize) -> WindingNode {
        let tris = &tris[start..end];
        let mut area_sum = 0.0;
        let mut centre = [0.0; 3];
        let mut dipole = [0.0; 3];
        for t in tris {
            let area_normal = scale(cross(sub(t[1], t[0]), sub(t[2], t[0])), 0.5);
            let area = norm(area_normal);
            area_sum += area;
            centre = add(centre, scale(add(add(t[0], t[1]), t[2]), area / 3.0));
            dipole = add(dipole, area_normal);
        }
        if area_sum > 0.0 {
            centre = scale(centre, 1.0 / area_sum);
        }
        let mut first = [[0.0; 3]; 3];
        let mut second = [[[0.0; 3]; 3]; 3];
        for t in tris {
            let area_normal = scale(cross(sub(t[1], t[0]), sub(t[2], t[0])), 0.5);
            let u = t.map(|v| sub(v, centre));
            let s = add(add(u[0], u[1]), u[2]);
            // Over a triangle: ∫ u dA = A·s/3 and ∫ u uᵀ dA = A/12 (Σ u_v u_vᵀ + s sᵀ).
            let mut uu = [[0.0; 3]; 3];
            for (j, row) in uu.iter_mut().enumerate() {
                for (l, x) in row.iter_mut().enumerate() {
                    *x = (u[0][j] * u[0][l] + u[1][j] * u[1][l] + u[2][j] * u[2][l] + s[j] * s[l])
                        / 12.0;
                }
            }
            for k in 0..3 {
                first[k] = add(first[k], scale(s, area_normal[k] / 3.0));
                for j in 0..3 {
                    second[k][j] = add(second[k][j], scale(uu[j], area_normal[k]));
                }
            }
        }
        let radius = tris
            .iter()
            .flatten()
            .map(|v| norm(sub(*v, centre)))
            .fold(0.0, f64::max);
        WindingNode {
            centre,
            radius,
            dipole,
            first,
            second,
            start: start as u32,
            end: end as u32,
            left: NO_CHILD,
        }
    }

    fn winding_number(&self, q: V3) -> f64 {
        let mut total = 0.0;
        // A depth-first walk holds at most one pending sibling per level, and a median-split
        // tree is at most ⌈log2 n⌉ deep.
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let y = sub(node.centre, q);
            let dist = norm(y);
            if dist > WINDING_BETA * node.radius {
                total += far_field(node, y, dist);
            } else if node.left == NO_CHILD {
                for t in &self.tris[node.start as usize..node.end as usize] {
                    total += solid_angle(t, q);
                }
            } else {
                stack[top] = node.left;
                stack[top + 1] = node.left + 1;
                top += 2;
            }
        }
        total / (4.0 * PI)
    }
}

/// 4π × the cluster's winding number at q = centre − y, to second order: with φ = −1/r, the
/// winding number is (1/4π) ∫ n·∇φ(x − q) dA; expanding ∇φ about y gives
/// Σ_k D_k ∂_kφ + Σ_kj F_kj ∂_kjφ + ½ Σ_kjl S_kjl ∂_kjlφ.
fn far_field(node: &WindingNode, y: V3, r: f64) -> f64 {
    let r2 = r * r;
    let inv3 = 1.0 / (r2 * r);
    let inv5 = inv3 / r2;
    // ∂_kφ = y_k / r³.
    let order0 = dot(node.dipole, y) * inv3;
    // ∂_kjφ = δ_kj / r³ − 3 y_k y_j / r⁵.
    let f = &node.first;
    let trace = f[0][0] + f[1][1] + f[2][2];
    let yfy: f64 = (0..3).map(|k| y[k] * dot(f[k], y)).sum();
    let order1 = trace * inv3 - 3.0 * yfy * inv5;
    // ∂_kjlφ = −3 (δ_kj y_l + δ_kl y_j + δ_jl y_k) / r⁵ + 15 y_k y_j y_l / r⁷; S_kjl = S_klj.
    let s = &node.second;
    let mut deltas = 0.0;
    let mut cubic = 0.0;
    for k in 0..3 {
        deltas += 2.0 * dot(s[k][k], y) + y[k] * (s[k][0][0] + s[k][1][1] + s[k][2][2]);
        cubic += y[k] * (0..3).map(|j| y[j] * dot(s[k][j], y)).sum::<f64>();
    }
    let order2 = 0.5 * (-3.0 * deltas * inv5 + 15.0 * cubic * inv5 / r2);
    order0 + order1 + order2
}

/// Signed solid angle of triangle `t` seen from `q` (Van Oosterom & Strackee 1983): positive when
/// `q` is behind the triangle (on the side its normal points away from).
fn solid_angle(t: &[V3; 3], q: V3) -> f64 {
    let (a, b, c) = (sub(t[0], q), sub(t[1], q), sub(t[2], q));
    let (la, lb, lc) = (norm(a), norm(b), norm(c));
    let num = dot(a, cross(b, c));
    let den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
    2.0 * num.atan2(den)
}

/// Splits triangles at the median centroid along the axis where the centroids spread most;
/// returns the split index (never 0 or `len`).
fn split_at_median(tris: &mut [[V3; 3]]) -> usize {
    let centroid = |t: &[V3; 3], k: usize| t[0][k] + t[1][k] + t[2][k];
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for t in tris.iter() {
        for k in 0..3 {
            lo[k] = lo[k].min(centroid(t, k));
            hi[k] = hi[k].max(centroid(t, k));
        }
    }
    let axis = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    let mid = tris.len() / 2;
    tris.select_nth_unstable_by(mid, |s, t| centroid(s, axis).total_cmp(&centroid(t, axis)));
    mid
}

/// SplitMix64's finaliser: decorrelates nearby seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn stream(seed: u64, index: u64) -> Pcg64 {
    Pcg64::seed_from_u64(mix(mix(seed) ^ index))
}

/// A standard normal deviate (Box–Muller).
fn gaussian(rng: &mut Pcg64) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1]: keeps ln finite
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

/// A point uniform in the unit ball (rejection from the cube).
fn in_unit_ball(rng: &mut Pcg64) -> V3 {
    loop {
        let v = [0; 3].map(|_| 2.0 * rng.random::<f64>() - 1.0);
        if dot(v, v) <= 1.0 {
            return v;
        }
    }
}

fn check_options(opts: &SdfSampleOptions) -> Result<()> {
    let bad = |what: String| Err(Error::BadInput(format!("SDF sampling: {what}")));
    if opts.count == 0 {
        return bad("the sample count must be positive".into());
    }
    for (name, s) in [
        ("sigma_near", opts.sigma_near),
        ("sigma_far", opts.sigma_far),
    ] {
        if !(s.is_finite() && s > 0.0) {
            return bad(format!("{name} must be positive and finite, got {s}"));
        }
    }
    if !(0.0..=1.0).contains(&opts.uniform_fraction) {
        return bad(format!(
            "uniform_fraction must lie in [0, 1], got {}",
            opts.uniform_fraction
        ));
    }
    if let Some((c, r)) = opts.bounding_sphere
        && !(c.iter().all(|x| x.is_finite()) && r.is_finite() && r > 0.0)
    {
        return bad(format!(
            "the bounding sphere ({c:?}, {r}) needs a finite centre and radius > 0"
        ));
    }
    Ok(())
}

/// Draws signed-distance samples around `mesh` (see the module docs for the mix and the signs).
///
/// # Errors
/// [`Error::BadInput`] for a bad surface (see [`MeshSdf::new`]) or bad options (zero count,
/// non-positive σ, a uniform fraction outside [0, 1], a degenerate bounding sphere).
pub fn sample_sdf(mesh: &TriMesh, opts: &SdfSampleOptions) -> Result<(SdfSamples, SamplingReport)> {
    let start = Instant::now();
    check_options(opts)?;
    let sdf = MeshSdf::new(mesh)?;
    let (centre, radius) = opts
        .bounding_sphere
        .unwrap_or_else(|| sdf.bounding_sphere());
    let samples = sample_with(&sdf, opts, (to_f64(centre), f64::from(radius)));
    let inside = samples.distances.iter().filter(|&&d| d < 0.0).count();
    let report = SamplingReport {
        closed: sdf.is_closed(),
        warnings: sdf.warnings().to_vec(),
        seconds: start.elapsed().as_secs_f64(),
        skipped_triangles: sdf.skipped_triangles(),
        inside_fraction: inside as f32 / samples.points.len() as f32,
        bounding_sphere: (centre, radius),
    };
    Ok((samples, report))
}

fn sample_with(sdf: &MeshSdf, opts: &SdfSampleOptions, (centre, radius): (V3, f64)) -> SdfSamples {
    let n = opts.count;
    let n_uniform = ((n as f64) * f64::from(opts.uniform_fraction)).round() as usize;
    let n_surface = n - n_uniform.min(n);
    let n_near = n_surface - n_surface / 2;
    let sigma_near = f64::from(opts.sigma_near) * radius;
    let sigma_far = f64::from(opts.sigma_far) * radius;

    let mut points = vec![[0.0f32; 3]; n];
    let mut distances = vec![0.0f32; n];
    points
        .par_chunks_mut(CHUNK)
        .zip(distances.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(chunk, (pts, ds))| {
            let mut rng = stream(opts.seed, chunk as u64);
            for (j, (p, d)) in pts.iter_mut().zip(ds.iter_mut()).enumerate() {
                let i = chunk * CHUNK + j;
                let x = if i < n_surface {
                    let sigma = if i < n_near { sigma_near } else { sigma_far };
                    let s = sdf.surface_point(&mut rng);
                    let offset = [0; 3].map(|_| gaussian(&mut rng) * sigma);
                    add(s, offset)
                } else {
                    add(centre, scale(in_unit_ball(&mut rng), radius))
                };
                *p = x.map(|c| c as f32);
                *d = sdf.signed_distance(*p);
            }
        });

    // A sequential Fisher–Yates shuffle from its own stream keeps the result thread-independent.
    let mut rng = stream(opts.seed, u64::MAX);
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        points.swap(i, j);
        distances.swap(i, j);
    }
    SdfSamples { points, distances }
}

/// Held-out points near the surface for the domain network's metrics (sign accuracy, mean
/// |error|): `n` surface points offset at the small default scale (σ = 0.01 r, r from
/// [`MeshSdf::bounding_sphere`]), from a stream that training samples with the same seed never
/// use.
///
/// # Errors
/// As [`sample_sdf`]; `n` must be positive.
pub fn held_out_near_surface(mesh: &TriMesh, n: usize, seed: u64) -> Result<SdfSamples> {
    const HELD_OUT: u64 = 0x48_45_4C_44_5F_4F_55_54; // "HELD_OUT"
    let near = SdfSampleOptions::default().sigma_near;
    let opts = SdfSampleOptions {
        count: n,
        seed: mix(seed ^ HELD_OUT),
        sigma_near: near,
        sigma_far: near,
        uniform_fraction: 0.0,
        bounding_sphere: None,
    };
    Ok(sample_sdf(mesh, &opts)?.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The axis-aligned box `[-h, h]³` as 12 outward triangles.
    fn cube(h: f32) -> TriMesh {
        TriMesh::cuboid([-h; 3], [h; 3])
    }

    fn box_sdf(p: [f32; 3], h: f32) -> f32 {
        let q = p.map(|c| c.abs() - h);
        let outside = q.iter().map(|c| c.max(0.0).powi(2)).sum::<f32>().sqrt();
        let inside = q[0].max(q[1]).max(q[2]).min(0.0);
        outside + inside
    }

    /// An icosphere of radius 1: the icosahedron, each triangle split in four `level` times.
    fn icosphere(level: usize) -> TriMesh {
        let t = (1.0 + 5f32.sqrt()) / 2.0;
        let mut vertices: Vec<[f32; 3]> = [
            [-1., t, 0.],
            [1., t, 0.],
            [-1., -t, 0.],
            [1., -t, 0.],
            [0., -1., t],
            [0., 1., t],
            [0., -1., -t],
            [0., 1., -t],
            [t, 0., -1.],
            [t, 0., 1.],
            [-t, 0., -1.],
            [-t, 0., 1.],
        ]
        .to_vec();
        let unit = |v: [f32; 3]| {
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            v.map(|c| c / l)
        };
        vertices.iter_mut().for_each(|v| *v = unit(*v));
        let mut triangles: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..level {
            let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
            let mut midpoint = |a: u32, b: u32, vertices: &mut Vec<[f32; 3]>| {
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    let (p, q) = (vertices[a as usize], vertices[b as usize]);
                    vertices.push(unit([0, 1, 2].map(|k| p[k] + q[k])));
                    (vertices.len() - 1) as u32
                })
            };
            let mut next = Vec::new();
            for [a, b, c] in triangles {
                let ab = midpoint(a, b, &mut vertices);
                let bc = midpoint(b, c, &mut vertices);
                let ca = midpoint(c, a, &mut vertices);
                next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            triangles = next;
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// Smallest distance from the origin to any triangle's plane: the mesh lies between this
    /// radius and 1.
    fn inner_radius(mesh: &TriMesh) -> f32 {
        mesh.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| to_f64(mesh.vertices[k as usize]));
                let n = cross(sub(b, a), sub(c, a));
                (dot(n, a) / norm(n)) as f32
            })
            .fold(f32::INFINITY, f32::min)
    }

    fn opts(count: usize, seed: u64) -> SdfSampleOptions {
        SdfSampleOptions {
            count,
            seed,
            ..SdfSampleOptions::default()
        }
    }

    fn bad_input(r: Result<impl std::fmt::Debug>) -> String {
        match r {
            Err(Error::BadInput(m)) => m,
            other => panic!("expected BadInput, got {other:?}"),
        }
    }

    #[test]
    fn cube_samples_match_the_exact_box_sdf() {
        let h = 0.75;
        let (s, report) = sample_sdf(&cube(h), &opts(20_000, 7)).unwrap();
        assert!(report.closed, "{report:?}");
        assert!(report.warnings.is_empty(), "{report:?}");
        assert_eq!(s.points.len(), 20_000);
        assert_eq!(s.distances.len(), 20_000);
        for (i, (p, d)) in s.points.iter().zip(&s.distances).enumerate() {
            let exact = box_sdf(*p, h);
            assert!(
                (d - exact).abs() < 1e-5,
                "sample {i} at {p:?}: {d} vs exact {exact}"
            );
        }
        // The default sphere is the box's circumsphere.
        let (c, r) = report.bounding_sphere;
        assert!(c.iter().all(|x| x.abs() < 1e-6));
        assert!((r - h * 3f32.sqrt()).abs() < 1e-5);
    }

    #[test]
    fn sphere_samples_match_the_sphere_sdf() {
        let mesh = icosphere(4);
        let r_in = inner_radius(&mesh);
        // The tessellation lies between r_in and 1, so its SDF is within 1 − r_in of |p| − 1.
        let tol = (1.0 - r_in) + 1e-5;
        assert!(tol < 0.01, "tessellation too coarse: {tol}");
        let (s, report) = sample_sdf(&mesh, &opts(20_000, 3)).unwrap();
        assert!(report.closed && report.warnings.is_empty(), "{report:?}");
        let mut checked_signs = 0;
        for (i, (p, d)) in s.points.iter().zip(&s.distances).enumerate() {
            let exact = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0;
            assert!(
                (d - exact).abs() <= tol,
                "sample {i} at {p:?}: {d} vs {exact} (tol {tol})"
            );
            if exact.abs() > tol {
                assert_eq!(
                    *d < 0.0,
                    exact < 0.0,
                    "sample {i} at {p:?} has the wrong sign"
                );
                checked_signs += 1;
            }
        }
        assert!(
            checked_signs > 10_000,
            "only {checked_signs} signs were unambiguous"
        );
    }

    #[test]
    fn same_seed_same_samples_on_any_thread_count() {
        let mesh = icosphere(2);
        let o = opts(3 * CHUNK + 123, 42);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| sample_sdf(&mesh, &o).unwrap().0)
        };
        let one = run(1);
        let two = run(2);
        assert_eq!(one, two);
        let other_seed = sample_sdf(&mesh, &opts(3 * CHUNK + 123, 43)).unwrap().0;
        assert_ne!(one.points, other_seed.points);
    }

    #[test]
    fn uniform_samples_fill_the_bounding_sphere() {
        // Box [−1, 1]³ in its circumsphere: a uniform point is inside with probability
        // 8 / (4/3 π (√3)³).
        let o = SdfSampleOptions {
            uniform_fraction: 1.0,
            ..opts(20_000, 5)
        };
        let (s, report) = sample_sdf(&cube(1.0), &o).unwrap();
        let r = 3f32.sqrt();
        assert!(
            s.points
                .iter()
                .all(|p| p.iter().map(|c| c * c).sum::<f32>() <= r * r * 1.000_01)
        );
        let expected = 8.0 / (4.0 / 3.0 * std::f32::consts::PI * r.powi(3));
        // 5 standard deviations of a binomial proportion.
        let tol = 5.0 * (expected * (1.0 - expected) / 20_000.0).sqrt();
        assert!(
            (report.inside_fraction - expected).abs() < tol,
            "{} vs {expected} ± {tol}",
            report.inside_fraction
        );
    }

    #[test]
    fn gaussian_offsets_have_the_requested_scale() {
        // Near the faces of a large box, the distance of a surface point offset by N(0, σ²I) is
        // its normal component: E|d| = σ √(2/π).
        let mesh = cube(1.0);
        let sphere = Some(([0.0; 3], 10.0));
        for (sigma, frac) in [(0.001f32, 0.0f32), (0.004, 0.0)] {
            let o = SdfSampleOptions {
                sigma_near: sigma,
                sigma_far: sigma,
                uniform_fraction: frac,
                bounding_sphere: sphere,
                ..opts(20_000, 11)
            };
            let (s, _) = sample_sdf(&mesh, &o).unwrap();
            let mean = s.distances.iter().map(|d| f64::from(d.abs())).sum::<f64>() / 20_000.0;
            let expected = f64::from(sigma) * 10.0 * (2.0 / PI).sqrt();
            assert!(
                (mean / expected - 1.0).abs() < 0.05,
                "σ = {sigma}: {mean} vs {expected}"
            );
            // Equal numbers inside and outside.
            let inside = s.distances.iter().filter(|d| **d < 0.0).count() as f64 / 20_000.0;
            assert!((inside - 0.5).abs() < 0.02, "inside fraction {inside}");
        }

        // The default mix: half near (σ = 0.01 r), half far (0.1 r) of the surface samples.
        let (s, _) = sample_sdf(&mesh, &opts(20_000, 12)).unwrap();
        let r = 3f32.sqrt();
        let within = |k: f32| s.distances.iter().filter(|d| d.abs() < k * r).count() as f32;
        // ≈ 40 % of samples lie within 0.03 r (3σ near) from the near group alone.
        assert!(within(0.03) / 20_000.0 > 0.4 * 0.95);
        assert!(within(0.03) / 20_000.0 < 0.4 + 0.4 * 0.3 + 0.2 * 0.2);
    }

    #[test]
    fn open_box_warns_and_keeps_sensible_signs() {
        let mut mesh = cube(1.0);
        mesh.triangles
            .retain(|t| !t.iter().all(|&k| mesh.vertices[k as usize][2] > 0.0));
        assert_eq!(mesh.triangles.len(), 10);
        let mut inverted = mesh.clone();
        inverted.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        // Right above the hole the closest point is on the rim, where a pseudo-normal would call
        // the point inside: the winding number must decide.
        let sdf = MeshSdf::new(&mesh).unwrap();
        let d = sdf.signed_distance([0.0, 0.0, 1.1]);
        assert!((d - 1.01f32.sqrt()).abs() < 1e-5, "{d}");
        assert!((sdf.signed_distance([0.0, 0.0, 0.9]) + 1.0).abs() < 1e-5);
        for (mesh, warning) in [(mesh, "near its holes"), (inverted, "faces inwards")] {
            let (s, report) = sample_sdf(&mesh, &opts(20_000, 9)).unwrap();
            assert!(!report.closed);
            assert!(
                report.warnings.iter().any(|w| w.contains("not closed")),
                "{report:?}"
            );
            assert!(
                report.warnings.iter().any(|w| w.contains(warning)),
                "{report:?}"
            );
            check_open_box_signs(&s);
        }
    }

    /// Samples of the box [−1, 1]³ without its top face: exact distances well inside, positive
    /// far outside.
    fn check_open_box_signs(s: &SdfSamples) {
        let mut deep = 0;
        let mut far = 0;
        for (p, d) in s.points.iter().zip(&s.distances) {
            let m = p[0].abs().max(p[1].abs());
            if m < 0.9 && p[2] > -0.9 && p[2] < 0.5 {
                // Well inside, away from the hole: negative, and as far as the nearest wall.
                let exact = (1.0 - p[0].abs()).min(1.0 - p[1].abs()).min(1.0 + p[2]);
                assert!((d + exact).abs() < 1e-5, "{p:?}: {d} vs −{exact}");
                deep += 1;
            } else if m.max(p[2].abs()) > 1.3 {
                assert!(*d > 0.0, "{p:?} is far outside but got {d}");
                far += 1;
            }
        }
        assert!(deep > 500 && far > 500, "{deep} deep, {far} far samples");
    }

    #[test]
    fn inconsistent_orientation_falls_back_to_winding_numbers() {
        let mut mesh = cube(1.0);
        mesh.triangles[4].swap(1, 2);
        let uniform = SdfSampleOptions {
            uniform_fraction: 1.0,
            ..opts(20_000, 4)
        };
        let (s, report) = sample_sdf(&mesh, &uniform).unwrap();
        assert!(!report.closed);
        assert!(
            report
                .warnings
                .iter()
                .any(|w| w.contains("opposite orientation")),
            "{report:?}"
        );
        let mut checked = 0;
        for (p, d) in s.points.iter().zip(&s.distances) {
            let m = p.iter().fold(0f32, |m, c| m.max(c.abs()));
            // The winding number is 1 − 2/12 deep inside; the distance is exact everywhere.
            if !(0.5..=1.5).contains(&m) {
                assert!((d - box_sdf(*p, 1.0)).abs() < 1e-5, "{p:?}: {d}");
                checked += 1;
            } else {
                assert!(
                    (d.abs() - box_sdf(*p, 1.0).abs()).abs() < 1e-5,
                    "{p:?}: {d}"
                );
            }
        }
        assert!(checked > 2000, "{checked}");
    }

    #[test]
    fn inverted_and_welded_surfaces_are_repaired() {
        let h = 0.5;
        // Every triangle reversed: warned, and signs still negative inside.
        let mut inverted = cube(h);
        inverted.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        let (s, report) = sample_sdf(&inverted, &opts(5_000, 1)).unwrap();
        assert!(report.closed);
        assert!(
            report.warnings.iter().any(|w| w.contains("faces inwards")),
            "{report:?}"
        );
        for (p, d) in s.points.iter().zip(&s.distances) {
            assert!((d - box_sdf(*p, h)).abs() < 1e-5, "{p:?}: {d}");
        }

        // A triangle soup (three vertices of its own per triangle) welds into a closed cube; a
        // degenerate triangle over duplicated vertices is skipped with a warning.
        let c = cube(h);
        let mut soup = TriMesh::default();
        for t in &c.triangles {
            let base = soup.vertices.len() as u32;
            soup.vertices.extend(t.map(|k| c.vertices[k as usize]));
            soup.triangles.push([base, base + 1, base + 2]);
        }
        soup.triangles.push([0, 3, 1]);
        let (s, report) = sample_sdf(&soup, &opts(5_000, 1)).unwrap();
        assert!(report.closed, "{report:?}");
        assert_eq!(report.skipped_triangles, 1);
        assert!(
            report.warnings.iter().any(|w| w.contains("zero area")),
            "{report:?}"
        );
        for (p, d) in s.points.iter().zip(&s.distances) {
            assert!((d - box_sdf(*p, h)).abs() < 1e-5, "{p:?}: {d}");
        }
    }

    #[test]
    fn winding_tree_matches_the_exact_sum() {
        // An open sphere (a cap removed), so the winding number takes fractional values.
        let mut mesh = icosphere(3);
        mesh.triangles
            .retain(|t| !t.iter().all(|&k| mesh.vertices[k as usize][2] > 0.8));
        let sdf = MeshSdf::new(&mesh).unwrap();
        assert!(!sdf.is_closed());
        let mut rng = stream(1, 0);
        let mut worst: f64 = 0.0;
        for _ in 0..2_000 {
            let q = scale(in_unit_ball(&mut rng), 1.6).map(|c| f64::from(c as f32));
            let exact: f64 = sdf.tris.iter().map(|t| solid_angle(t, q)).sum::<f64>() / (4.0 * PI);
            let fast = sdf.winding_number(q.map(|c| c as f32));
            worst = worst.max((fast - exact).abs());
        }
        // Measured 4e-3 at β = 2 (5.7e-4 at β = 3); a sign needs an error below ½.
        assert!(worst < 1e-2, "hierarchical winding number off by {worst}");

        // On the closed sphere it is 1 inside and 0 outside.
        let sdf = MeshSdf::new(&icosphere(3)).unwrap();
        assert!((sdf.winding_number([0.1, -0.2, 0.3]) - 1.0).abs() < 1e-2);
        assert!(sdf.winding_number([1.2, 0.5, -0.3]).abs() < 1e-2);
    }

    #[test]
    fn held_out_samples_hug_the_surface() {
        let mesh = icosphere(4);
        let s = held_out_near_surface(&mesh, 10_000, 0).unwrap();
        assert_eq!(s.points.len(), 10_000);
        // Not the stream that training with the same seed and the same mix would draw.
        let same_mix = SdfSampleOptions {
            sigma_far: 0.01,
            uniform_fraction: 0.0,
            ..opts(10_000, 0)
        };
        let train = sample_sdf(&mesh, &same_mix).unwrap().0;
        let shared = s
            .points
            .iter()
            .zip(&train.points)
            .filter(|(a, b)| a == b)
            .count();
        assert_eq!(shared, 0);
        // σ = 0.01 r with r = 1: E|d| ≈ 0.01 √(2/π) (up to the tessellation's thickness).
        let mean = s.distances.iter().map(|d| f64::from(d.abs())).sum::<f64>() / 10_000.0;
        let expected = 0.01 * (2.0 / PI).sqrt();
        assert!((mean / expected - 1.0).abs() < 0.15, "{mean} vs {expected}");
    }

    #[test]
    fn extracted_hex_block_boundary_gives_the_box_sdf() {
        // The boundary of a 4×3×5-cell structured grid over [−1, 1]³, as `extract_boundary`
        // builds it from the cells: quads split in two, oriented from the cells.
        let dims = [5, 4, 6];
        let mut points = Vec::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let at = |n: usize, d: usize| 2.0 * n as f32 / (d - 1) as f32 - 1.0;
                    points.push([at(i, dims[0]), at(j, dims[1]), at(k, dims[2])]);
                }
            }
        }
        let cells = crate::preprocess::grid_hexahedra(dims);
        let surface = crate::boundary::extract_boundary(&points, &cells).unwrap();
        let (s, report) = sample_sdf(&surface, &opts(10_000, 2)).unwrap();
        assert!(report.closed && report.warnings.is_empty(), "{report:?}");
        for (p, d) in s.points.iter().zip(&s.distances) {
            assert!(
                (d - box_sdf(*p, 1.0)).abs() < 1e-5,
                "{p:?}: {d} vs {}",
                box_sdf(*p, 1.0)
            );
        }
    }

    #[test]
    fn bad_surfaces_and_options_are_errors() {
        let o = opts(100, 0);
        assert!(bad_input(sample_sdf(&TriMesh::default(), &o)).contains("no triangles"));

        let mut nan = cube(1.0);
        nan.vertices[3][0] = f32::INFINITY;
        assert!(bad_input(sample_sdf(&nan, &o)).contains("vertex 3 is not finite"));

        let mut past = cube(1.0);
        past.triangles[2][1] = 8;
        assert!(bad_input(sample_sdf(&past, &o)).contains("triangle 2"));

        let flat = TriMesh {
            vertices: vec![[0., 0., 0.], [1., 0., 0.], [2., 0., 0.]],
            triangles: vec![[0, 1, 2], [0, 0, 1]],
        };
        assert!(bad_input(sample_sdf(&flat, &o)).contains("all 2 triangles"));

        let c = cube(1.0);
        assert!(bad_input(sample_sdf(&c, &opts(0, 0))).contains("count"));
        let neg = SdfSampleOptions {
            sigma_far: -1.0,
            ..o.clone()
        };
        assert!(bad_input(sample_sdf(&c, &neg)).contains("sigma_far"));
        let frac = SdfSampleOptions {
            uniform_fraction: 1.5,
            ..o.clone()
        };
        assert!(bad_input(sample_sdf(&c, &frac)).contains("uniform_fraction"));
        let sphere = SdfSampleOptions {
            bounding_sphere: Some(([0.0; 3], 0.0)),
            ..o
        };
        assert!(bad_input(sample_sdf(&c, &sphere)).contains("bounding sphere"));
    }
}
