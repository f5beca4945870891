//! The ground-truth render a compressed scene is compared with, from its source.
//!
//! - A structured grid: the trilinear interpolant of its samples inside its box, marched by the
//!   renderer contract at δ/4 in fixed steps (`trilinear-march`).
//! - Unstructured data: the isosurface of its cells (marching tetrahedra at the scene's
//!   isovalue), ray-traced through a BVH (`isosurface-mesh`).
//!
//! Both are in the scene's normalised space, so a ground-truth frame compares pixel for pixel
//! with a frame of the compressed scene from the same camera.

use nif_core::{AnalyticSdf, Camera, Scene, Vec3};
use nif_render::march::MarchParams;
use nif_render::{Frame, MarchMode, RenderSettings};
use nif_train::Dataset;

use crate::Result;
use crate::isosurface::soup_to_mesh;
use crate::mesh_tracer::{MeshTracer, march_reference};
use crate::metrics::{TrilinearGrid, reference_isosurface};

/// The ground truth of a source, ready to render from any camera ([`GroundTruth::new`]).
#[derive(Debug)]
pub struct GroundTruth {
    kind: Kind,
}

#[expect(
    clippy::large_enum_variant,
    reason = "one value per run, never stored in bulk"
)]
/// The two kinds of ground truth.
#[derive(Debug)]
enum Kind {
    /// Trilinear grid, marched finely.
    Grid {
        tri: TrilinearGrid,
        domain: AnalyticSdf,
    },
    /// Isosurface mesh of the cells, traced.
    Mesh(MeshTracer),
}

impl GroundTruth {
    /// The ground truth of `ds` for `scene` (its normalisation and isovalue): the trilinear
    /// interpolant in the grid's box for a grid, the traced isosurface of the cells otherwise.
    ///
    /// # Errors
    /// [`crate::Error::BadInput`] for a point cloud (no cells) or an isovalue no cell crosses;
    /// the grid's own errors ([`nif_train::Error::BadInput`]) for values that do not fill it.
    pub fn new(scene: &Scene, ds: &Dataset) -> Result<Self> {
        if ds.grid.is_some() {
            let tri = TrilinearGrid::new(ds)?;
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for p in &ds.points {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            let centre = std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]));
            let half_extents =
                std::array::from_fn(|a| (0.5 * (hi[a] - lo[a])).max(1e-6 * scene.norm.radius));
            return Ok(Self {
                kind: Kind::Grid {
                    tri,
                    domain: AnalyticSdf::Box {
                        centre,
                        half_extents,
                    },
                },
            });
        }
        let soup: Vec<[[f32; 3]; 3]> = reference_isosurface(ds, scene.iso)?
            .iter()
            .map(|t| t.map(|v| scene.norm.to_normalised(Vec3::from(v)).to_array()))
            .collect();
        let mesh = soup_to_mesh(&soup);
        Ok(Self {
            kind: Kind::Mesh(MeshTracer::new(&mesh.vertices, &mesh.triangles)?),
        })
    }

    /// `trilinear-march` or `isosurface-mesh`: the `reference` of `nif eval --json`.
    pub fn name(&self) -> &'static str {
        match self.kind {
            Kind::Grid { .. } => "trilinear-march",
            Kind::Mesh(_) => "isosurface-mesh",
        }
    }

    /// The ground-truth frame from `camera` (normalised space, as the scene's renders).
    ///
    /// # Errors
    /// As the renderers, for a camera or scene that cannot be rendered.
    pub fn render(&self, scene: &Scene, camera: &Camera) -> Result<Frame> {
        match &self.kind {
            Kind::Mesh(m) => m.render(camera),
            Kind::Grid { tri, domain } => {
                let mut params =
                    MarchParams::new(scene, &RenderSettings::mode(MarchMode::Baseline))?;
                params.delta = scene.step_delta / 4.0;
                params.epsilon = params.delta;
                params.kappa = 1.0;
                params.adaptive = false;
                params.inside_skip = false;
                params.max_steps = (2.0 / params.delta).ceil().min(4.0e6) as u32 + 1024;
                // The data's own box bounds the truth exactly, as the renders' box clip.
                params.clip_box = nif_render::march::WallBox::of_analytic(domain, &scene.norm);
                params.wall_box = None;
                let norm = scene.norm;
                march_reference(
                    camera,
                    &params,
                    |p: Vec3| domain.eval(norm.to_world(p)) / norm.radius,
                    |p: Vec3| norm.value(tri.sample(norm.to_world(p))),
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare_frames;
    use nif_core::{AnalyticValue, Scene};
    use nif_render::cpu::CpuRenderer;
    use nif_render::{MarchMode, Renderer};
    use nif_train::GridInfo;

    /// The tangle sampled on an `n³` grid over [−1, 1]³.
    fn tangle_grid(n: usize) -> Dataset {
        let h = 2.0 / (n - 1) as f64;
        let mut ds = Dataset {
            grid: Some(GridInfo {
                dims: [n; 3],
                origin: [-1.0; 3],
                spacing: [h; 3],
            }),
            ..Default::default()
        };
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let p = [i, j, k].map(|c| (-1.0 + h * c as f64) as f32);
                    ds.points.push(p);
                    ds.values.push(AnalyticValue::Tangle.eval(Vec3::from(p)));
                }
            }
        }
        ds
    }

    #[test]
    fn a_grid_is_marched_trilinearly_and_looks_like_the_scene() {
        let ds = tangle_grid(33);
        let mut scene = Scene::tangle();
        scene.norm.vmin = ds.values.iter().copied().fold(f32::INFINITY, f32::min);
        scene.norm.vmax = ds.values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let truth = GroundTruth::new(&scene, &ds).unwrap();
        assert_eq!(truth.name(), "trilinear-march");
        let cam = Camera::orbit(30.0, 20.0, nif_core::camera::DEFAULT_DISTANCE, 32, 32);
        let reference = truth.render(&scene, &cam).unwrap();
        let frame = CpuRenderer::new()
            .render(&scene, &cam, &RenderSettings::mode(MarchMode::Baseline))
            .unwrap();
        let m = compare_frames(&frame, &reference).unwrap();
        assert!(m.image_iou > 0.9, "{m:?}");
        assert!(reference.stats.hits > 100, "{:?}", reference.stats);
        // A point cloud has no ground truth.
        let cloud = Dataset {
            grid: None,
            ..ds.clone()
        };
        let e = GroundTruth::new(&scene, &cloud).unwrap_err().to_string();
        assert!(e.contains("point cloud"), "{e}");
    }
}
