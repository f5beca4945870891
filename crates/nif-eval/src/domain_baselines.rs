//! Domain baselines (issue #6): the neural SDF against the other ways of telling a renderer where
//! the data is, each measured on the same points as [`crate::evaluate`].
//!
//! - `exact-mesh`: the true boundary itself (a grid's box, the boundary of the cells, or the OBJ
//!   surface), signed like the truth ([`MeshSdf`]: pseudo-normals, winding numbers near holes).
//! - `decimated-mesh`: the boundary decimated with meshoptimizer ([`meshopt::simplify()`], and
//!   [`meshopt::simplify_sloppy()`] when that stalls above the budget) to at most the neural SDF's
//!   bytes. Its sign comes from the generalized winding number alone (`|w| > ½` inside): a
//!   decimated mesh is not watertight in general (collapsed, folded or self-intersecting
//!   triangles), and the winding number degrades gracefully where pseudo-normals flip.
//! - `bounding-sphere`: the unit sphere of normalised space (the minimal bounding sphere of the
//!   data), what a renderer has with no domain model.
//! - `scene`: the scene's own domain (`neural-sdf`, or the analytic box of a grid).
//!
//! Bytes: a mesh is counted raw, 12 bytes per vertex (3 × f32) plus 12 per triangle (3 × u32),
//! no header; the neural SDF is the bytes of its tensors as the `.nif` stores them (4 per
//! parameter at f32, 2 at f16, indices and codebooks when quantised), no safetensors header; the sphere is 16 bytes (centre and radius as
//! f32), a box 24.
//!
//! Every signed distance here is in normalised space (units of the bounding radius r).

use glam::Vec3;
use nif_core::{AnalyticSdf, DomainSdf, Normalisation, QueryScratch, Scene};
use rayon::prelude::*;
use serde::Serialize;

use nif_train::TriMesh;
use nif_train::sdf_sampling::MeshSdf;

use crate::metrics::{DomainMetrics, DomainProbe, EvalOptions};
use crate::{Error, Result};

/// Raw bytes of a triangle mesh: 3 × f32 per vertex plus 3 × u32 per triangle.
pub(crate) fn mesh_bytes(mesh: &TriMesh) -> usize {
    12 * mesh.vertices.len() + 12 * mesh.triangles.len()
}

/// A mesh decimated to a byte budget.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Decimated {
    /// The decimated mesh, compacted (only referenced vertices).
    pub(crate) mesh: TriMesh,
    /// `simplify` or `simplify_sloppy`.
    pub(crate) method: &'static str,
    /// The budget it had to fit.
    pub(crate) budget: usize,
}

/// Merges vertices with identical positions (OBJ files split them at seams), so that the
/// simplifier sees the surface's connectivity.
fn welded(mesh: &TriMesh) -> (Vec<[f32; 3]>, Vec<u32>) {
    let indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let (count, remap) = meshopt::generate_vertex_remap(&mesh.vertices, Some(&indices));
    let vertices = meshopt::remap_vertex_buffer(&mesh.vertices, count, &remap);
    let indices = meshopt::remap_index_buffer(Some(&indices), indices.len(), &remap);
    (vertices, indices)
}

/// Keeps only the vertices `indices` reference, renumbered.
fn compact(vertices: &[[f32; 3]], indices: &[u32]) -> TriMesh {
    let mut idx = indices.to_vec();
    let vertices = meshopt::optimize_vertex_fetch(&mut idx, vertices);
    TriMesh {
        vertices,
        triangles: idx.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
    }
}

/// Decimates `mesh` to at most `budget` bytes ([`mesh_bytes`]): meshoptimizer's
/// topology-preserving `simplify` with an unbounded error, the triangle target shrunk until the
/// result fits; `simplify_sloppy` (vertex clustering, no topology guarantee) when `simplify`
/// stalls above the budget.
///
/// # Errors
/// [`Error::BadInput`] for an empty or invalid mesh, or a budget too small for one triangle
/// (48 bytes) that neither simplifier can meet.
pub(crate) fn decimate_to_bytes(mesh: &TriMesh, budget: usize) -> Result<Decimated> {
    let nv = mesh.vertices.len();
    if mesh.triangles.is_empty() || mesh.triangles.iter().flatten().any(|&i| i as usize >= nv) {
        return Err(Error::BadInput(
            "decimation: the mesh has no triangles or an index past its vertices".into(),
        ));
    }
    if mesh_bytes(mesh) <= budget {
        return Ok(Decimated {
            mesh: mesh.clone(),
            method: "none",
            budget,
        });
    }
    let (vertices, indices) = welded(mesh);
    // A closed surface has about twice as many triangles as vertices: 18 bytes per triangle.
    let mut target = (budget / 18).max(1);
    let mut last = usize::MAX;
    for sloppy in [false, true] {
        for _ in 0..24 {
            let out = if sloppy {
                meshopt::simplify_sloppy_decoder(&indices, &vertices, 3 * target, 1.0, None)
            } else {
                meshopt::simplify_decoder(
                    &indices,
                    &vertices,
                    3 * target,
                    1.0,
                    meshopt::SimplifyOptions::None,
                    None,
                )
            };
            if out.is_empty() {
                break;
            }
            let m = compact(&vertices, &out);
            let bytes = mesh_bytes(&m);
            if bytes <= budget {
                return Ok(Decimated {
                    mesh: m,
                    method: if sloppy {
                        "simplify_sloppy"
                    } else {
                        "simplify"
                    },
                    budget,
                });
            }
            if !sloppy && out.len() >= last {
                break; // simplify cannot go lower: its topology locks it
            }
            last = out.len();
            let shrink = (budget as f64 / bytes as f64 * 0.95).min(0.95);
            let next = ((m.triangles.len() as f64 * shrink) as usize).max(1);
            if next >= target && target == 1 {
                break;
            }
            target = next.min(target.saturating_sub(1).max(1));
        }
        last = usize::MAX;
        target = (budget / 18).max(1);
    }
    Err(Error::BadInput(format!(
        "decimation: cannot fit the {}-triangle boundary into {budget} bytes",
        mesh.triangles.len()
    )))
}

/// A domain representation that can be queried: the signed distance in normalised space.
pub(crate) enum DomainModel {
    /// A mesh signed like the truth (pseudo-normals, winding numbers near holes).
    Mesh(MeshSdf),
    /// A mesh signed by its winding number alone; distance unsigned from the surface.
    WindingMesh(MeshSdf),
    /// The unit sphere `|p| − 1`.
    Sphere,
    /// The scene's own domain.
    Scene(Box<Scene>),
}

impl std::fmt::Debug for DomainModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Mesh(_) => "DomainModel::Mesh",
            Self::WindingMesh(_) => "DomainModel::WindingMesh",
            Self::Sphere => "DomainModel::Sphere",
            Self::Scene(_) => "DomainModel::Scene",
        })
    }
}

impl DomainModel {
    /// The signed distance at a normalised point, units of r, negative inside.
    pub(crate) fn sdf(&self, p: Vec3) -> f32 {
        match self {
            Self::Mesh(m) => m.signed_distance(p.to_array()),
            Self::WindingMesh(m) => {
                let q = p.to_array();
                let d = m.signed_distance(q).abs();
                if m.winding_number(q).abs() > 0.5 {
                    -d
                } else {
                    d
                }
            }
            Self::Sphere => p.length() - 1.0,
            Self::Scene(s) => s.sdf_at(p),
        }
    }

    /// [`Self::sdf`] at many normalised points, in parallel.
    pub(crate) fn sdfs(&self, points: &[[f32; 3]]) -> Vec<f32> {
        let mut out = vec![0.0f32; points.len()];
        match self {
            Self::Scene(scene) => out
                .par_chunks_mut(4096)
                .zip(points.par_chunks(4096))
                .for_each_init(|| QueryScratch::new(scene), |s, (o, p)| scene.sdfs(p, o, s)),
            _ => out
                .par_iter_mut()
                .zip(points.par_iter())
                .for_each(|(o, p)| *o = self.sdf(Vec3::from(*p))),
        }
        out
    }
}

/// One representation's size and domain metrics.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BaselineMetrics {
    /// `exact-mesh`, `decimated-mesh`, `bounding-sphere`, `neural-sdf` or `analytic-box`.
    pub name: String,
    /// Bytes as counted in the module docs.
    pub bytes: usize,
    /// Triangles of a mesh representation.
    pub triangles: Option<usize>,
    /// Vertices of a mesh representation.
    pub vertices: Option<usize>,
    /// How the mesh was decimated (`simplify`, `simplify_sloppy`, `none`).
    pub method: Option<String>,
    /// How inside and outside are decided.
    pub sign: String,
    /// Its domain metrics, on the points of [`crate::evaluate`] (`None` everywhere when it
    /// could not be built).
    #[serde(flatten)]
    pub domain: DomainMetrics,
    /// Why a representation is missing or approximate.
    pub note: Option<String>,
}

/// A representation with its metrics, and the model to render it with (`None` when it could
/// not be built, e.g. a budget too small to decimate to).
#[derive(Debug)]
pub(crate) struct Baseline {
    /// Size and domain metrics.
    pub(crate) metrics: BaselineMetrics,
    /// Its signed distance.
    pub(crate) model: Option<DomainModel>,
}

impl Baseline {
    /// `model` with `metrics` and its domain metrics on `probe`'s points.
    fn scored(probe: &DomainProbe, metrics: BaselineMetrics, model: DomainModel) -> Result<Self> {
        Ok(Self {
            metrics: BaselineMetrics {
                domain: probe.score(&|p| model.sdfs(p))?,
                ..metrics
            },
            model: Some(model),
        })
    }
}

/// The mesh mapped into normalised space.
pub(crate) fn normalised_mesh(mesh: &TriMesh, norm: &Normalisation) -> TriMesh {
    TriMesh {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| norm.to_normalised(Vec3::from(*v)).to_array())
            .collect(),
        triangles: mesh.triangles.clone(),
    }
}

/// The bytes of the scene's domain: `net_bytes` (its tensors as stored) for a network, 16 for a
/// sphere, 24 for a box, 0 for the other analytic shapes (not baselines).
pub(crate) fn domain_bytes(scene: &Scene, net_bytes: usize) -> usize {
    match &scene.domain {
        DomainSdf::Net(_) => net_bytes,
        DomainSdf::Analytic(AnalyticSdf::Sphere { .. }) => 16,
        DomainSdf::Analytic(AnalyticSdf::Box { .. }) => 24,
        DomainSdf::Analytic(_) => 0,
    }
}

/// Parameters of the scene's domain network (0 if analytic): `4 ×` this is its f32 bytes.
#[cfg(test)]
pub(crate) fn domain_parameters(scene: &Scene) -> usize {
    match &scene.domain {
        DomainSdf::Net(n) => n.parameters(),
        DomainSdf::Analytic(_) => 0,
    }
}

/// The domain metrics of the scene's own domain against `boundary` (world coordinates), on the
/// points of [`crate::evaluate`]: what `evaluate` reports for a dataset whose boundary it
/// cannot find itself (a surface given as an OBJ).
///
/// # Errors
/// As [`domain_baselines`].
pub(crate) fn scene_domain_metrics(
    scene: &Scene,
    boundary: &TriMesh,
    opts: &EvalOptions,
) -> Result<DomainMetrics> {
    scene.validate()?;
    let probe = DomainProbe::new(boundary, &scene.norm, opts)?;
    let m = DomainModel::Scene(Box::new(scene.clone()));
    probe.score(&|p| m.sdfs(p))
}

/// Builds and scores every representation of the domain bounded by `boundary` (world
/// coordinates) for `scene`, whose domain network takes `net_bytes` as stored: exact mesh,
/// decimated mesh at the scene domain's bytes, bounding sphere, the scene's domain — in that
/// order.
///
/// # Errors
/// [`Error::BadInput`] for a boundary that cannot be sampled (see [`MeshSdf::new`]) or an
/// invalid scene.
pub(crate) fn domain_baselines(
    scene: &Scene,
    boundary: &TriMesh,
    net_bytes: usize,
    opts: &EvalOptions,
) -> Result<Vec<Baseline>> {
    scene.validate()?;
    let norm = scene.norm;
    let probe = DomainProbe::new(boundary, &norm, opts)?;
    let exact = normalised_mesh(boundary, &norm);
    let mut out = Vec::new();

    let m = DomainModel::Mesh(MeshSdf::new(&exact)?);
    let metrics = BaselineMetrics {
        name: "exact-mesh".into(),
        bytes: mesh_bytes(boundary),
        triangles: Some(boundary.triangles.len()),
        vertices: Some(boundary.vertices.len()),
        sign: "pseudo-normals (winding numbers near holes)".into(),
        ..Default::default()
    };
    out.push(Baseline::scored(&probe, metrics, m)?);

    let budget = domain_bytes(scene, net_bytes);
    let dec = BaselineMetrics {
        name: "decimated-mesh".into(),
        sign: "generalized winding number |w| > 1/2".into(),
        ..Default::default()
    };
    match decimate_to_bytes(&exact, budget).and_then(|d| Ok((MeshSdf::new(&d.mesh)?, d))) {
        Ok((sdf, d)) => {
            let metrics = BaselineMetrics {
                bytes: mesh_bytes(&d.mesh),
                triangles: Some(d.mesh.triangles.len()),
                vertices: Some(d.mesh.vertices.len()),
                method: Some(d.method.into()),
                ..dec
            };
            out.push(Baseline::scored(
                &probe,
                metrics,
                DomainModel::WindingMesh(sdf),
            )?);
        }
        Err(e) => out.push(Baseline {
            metrics: BaselineMetrics {
                bytes: budget,
                note: Some(e.to_string()),
                ..dec
            },
            model: None,
        }),
    }

    let metrics = BaselineMetrics {
        name: "bounding-sphere".into(),
        bytes: 16,
        sign: "|p| <= 1".into(),
        ..Default::default()
    };
    out.push(Baseline::scored(&probe, metrics, DomainModel::Sphere)?);

    let name = match &scene.domain {
        DomainSdf::Net(_) => "neural-sdf",
        DomainSdf::Analytic(AnalyticSdf::Box { .. }) => "analytic-box",
        DomainSdf::Analytic(AnalyticSdf::Sphere { .. }) => "analytic-sphere",
        DomainSdf::Analytic(_) => "analytic",
    };
    let m = DomainModel::Scene(Box::new(scene.clone()));
    let metrics = BaselineMetrics {
        name: name.into(),
        bytes: budget,
        sign: "the scene's SDF <= 0".into(),
        ..Default::default()
    };
    out.push(Baseline::scored(&probe, metrics, m)?);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::box_mesh;
    use nif_core::{AnalyticValue, ValueField};

    /// A UV sphere of radius `r`: many triangles, closed, outward.
    fn uv_sphere(r: f32, n: u32) -> TriMesh {
        let mut vertices = vec![[0.0, 0.0, r]];
        for i in 1..n {
            let th = std::f32::consts::PI * i as f32 / n as f32;
            for j in 0..2 * n {
                let ph = std::f32::consts::PI * j as f32 / n as f32;
                vertices.push([
                    r * th.sin() * ph.cos(),
                    r * th.sin() * ph.sin(),
                    r * th.cos(),
                ]);
            }
        }
        vertices.push([0.0, 0.0, -r]);
        let ring = |i: u32, j: u32| 1 + (i - 1) * 2 * n + j % (2 * n);
        let south = vertices.len() as u32 - 1;
        let mut triangles = Vec::new();
        for j in 0..2 * n {
            triangles.push([0, ring(1, j), ring(1, j + 1)]);
            triangles.push([south, ring(n - 1, j + 1), ring(n - 1, j)]);
        }
        for i in 1..n - 1 {
            for j in 0..2 * n {
                triangles.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
                triangles.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
            }
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    fn opts() -> EvalOptions {
        EvalOptions::small(24, 2000)
    }

    fn by_name<'a>(b: &'a [Baseline], name: &str) -> &'a BaselineMetrics {
        &b.iter()
            .find(|b| b.metrics.name == name)
            .unwrap_or_else(|| panic!("no {name}"))
            .metrics
    }

    #[test]
    fn decimation_respects_the_budget_and_keeps_the_shape() {
        let s = uv_sphere(1.0, 32);
        assert!(mesh_bytes(&s) > 50_000);
        for budget in [20_000, 4000, 1000, 300] {
            let d = decimate_to_bytes(&s, budget).unwrap();
            let b = mesh_bytes(&d.mesh);
            assert!(b <= budget && b > 0, "{budget}: {b} bytes ({})", d.method);
            // Every kept vertex is one of the sphere's: still on the unit sphere.
            assert!(
                d.mesh
                    .vertices
                    .iter()
                    .all(|v| (Vec3::from(*v).length() - 1.0).abs() < 1e-5)
            );
            assert!(
                d.mesh
                    .triangles
                    .iter()
                    .flatten()
                    .all(|&i| (i as usize) < d.mesh.vertices.len())
            );
        }
        // A generous budget keeps the mesh as it is; an impossible one says so.
        assert_eq!(decimate_to_bytes(&s, 1 << 20).unwrap().mesh, s);
        let e = decimate_to_bytes(&s, 10).unwrap_err().to_string();
        assert!(e.contains("10 bytes"), "{e}");
        assert!(decimate_to_bytes(&TriMesh::default(), 100).is_err());
    }

    #[test]
    fn the_exact_mesh_is_perfect_and_the_sphere_is_not() {
        // A box domain that fills only part of its bounding sphere, a tangle-like value field.
        let boundary = box_mesh([-0.6, -0.3, -0.2], [0.6, 0.3, 0.2]);
        let mut scene = Scene::tangle();
        let r = Vec3::new(0.6, 0.3, 0.2).length();
        scene.norm.radius = r;
        scene.value = ValueField::Analytic(AnalyticValue::Tangle);
        scene.domain = DomainSdf::Analytic(AnalyticSdf::Box {
            centre: [0.0; 3],
            half_extents: [0.6, 0.3, 0.2],
        });
        let b =
            domain_baselines(&scene, &boundary, 4 * domain_parameters(&scene), &opts()).unwrap();
        let names: Vec<&str> = b.iter().map(|b| b.metrics.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "exact-mesh",
                "decimated-mesh",
                "bounding-sphere",
                "analytic-box"
            ]
        );
        let e = by_name(&b, "exact-mesh");
        assert_eq!(e.domain.sign_accuracy, Some(1.0), "{e:?}");
        assert!(
            e.domain.iou.unwrap() > 0.999 && e.domain.chamfer.unwrap() < 0.02,
            "{e:?}"
        );
        assert_eq!((e.bytes, e.triangles), (8 * 12 + 12 * 12, Some(12)));
        // The box's own 24 bytes cannot hold a 12-triangle mesh.
        let d = &b[1];
        assert!(d.model.is_none() && d.metrics.note.is_some(), "{d:?}");
        let s = by_name(&b, "bounding-sphere");
        assert!(
            s.domain.sign_accuracy.unwrap() < 0.8 && s.domain.iou.unwrap() < 0.8,
            "the sphere holds far more than the box (even in the box's lattice): {s:?}"
        );
        let a = by_name(&b, "analytic-box");
        assert_eq!(a.domain.sign_accuracy, Some(1.0), "{a:?}");
        // Queries agree with the shapes.
        let model = |i: usize| b[i].model.as_ref().unwrap();
        let (inside, outside) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.5 / r));
        for i in [0, 3] {
            assert!(model(i).sdf(inside) < 0.0 && model(i).sdf(outside) > 0.0);
        }
        assert!(model(2).sdf(outside) < 0.0, "inside the bounding sphere");
    }

    #[test]
    fn a_decimated_sphere_is_signed_by_its_winding_number() {
        let boundary = uv_sphere(0.8, 24);
        let mut scene = Scene::tangle();
        scene.domain = DomainSdf::Analytic(AnalyticSdf::Sphere {
            centre: [0.0; 3],
            radius: 0.8,
        });
        // Pretend the domain took 2 kB: the decimated mesh gets that budget.
        let exact = normalised_mesh(&boundary, &scene.norm);
        let d = decimate_to_bytes(&exact, 2000).unwrap();
        assert!(mesh_bytes(&d.mesh) <= 2000);
        let m = DomainModel::WindingMesh(MeshSdf::new(&d.mesh).unwrap());
        assert!(m.sdf(Vec3::ZERO) < -0.3 && m.sdf(Vec3::splat(0.9)) > 0.5);
        let b =
            domain_baselines(&scene, &boundary, 4 * domain_parameters(&scene), &opts()).unwrap();
        // 16 bytes: nothing to decimate to.
        assert!(b[1].model.is_none());
        // The true sphere and its 24-segment mesh differ only in a thin shell (the chords).
        let s = by_name(&b, "analytic-sphere");
        assert!(
            s.domain.sign_accuracy_uniform.unwrap() > 0.99 && s.domain.iou.unwrap() > 0.98,
            "{s:?}"
        );
        let e = by_name(&b, "exact-mesh");
        assert_eq!(e.domain.sign_accuracy, Some(1.0), "{e:?}");
    }
}
