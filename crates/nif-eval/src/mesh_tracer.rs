//! Ground-truth renders that `nif eval` compares a compressed scene against, and the image
//! metrics of that comparison.
//!
//! - [`MeshTracer`]: a triangle surface (an isosurface extracted from the source cells) ray-traced
//!   with parry3d's BVH; a pixel shows the nearest triangle.
//! - `march_reference`: the renderer contract's march over any pair of closures for the SDF and
//!   the value field, e.g. a trilinear interpolant of the source grid at a fine step: one lane of
//!   the renderers' own ray loop ([`nif_render::ray_loop::RayLoop`]), with the same shading.
//! - [`compare_frames`]: hit-mask IoU, mean depth error where both hit, and colour PSNR.
//!
//! Every frame here is in normalised space, like the renderers' frames, so depths compare number
//! for number. Counts (steps, queries) of a mesh trace are zero: it does not march.

use glam::Vec3;
use nif_core::Camera;
use parry3d::math::Vector;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh as ParryMesh;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use nif_render::march::{self, MarchParams, shade, sphere_interval};
use nif_render::ray_loop::{Lane, PixelResult, PointFields, RayLoop};
use nif_render::{Frame, FrameStats, PassStats};

use crate::Result;

/// The tracer's errors read as the renderers' do: "invalid render settings: mesh tracer: …".
fn invalid(what: String) -> crate::Error {
    nif_render::Error::InvalidSettings(what).into()
}

/// A triangle surface ready for ray casts from many threads.
pub struct MeshTracer {
    mesh: ParryMesh,
    triangles: usize,
}

impl std::fmt::Debug for MeshTracer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshTracer")
            .field("triangles", &self.triangles)
            .finish_non_exhaustive()
    }
}

impl MeshTracer {
    /// Builds the BVH over `triangles` (indices into `vertices`). Zero-area triangles are left
    /// out; orientation does not matter (both sides are hit).
    ///
    /// # Errors
    /// [`nif_render::Error::InvalidSettings`] (in [`crate::Error::Render`]) for a surface with no
    /// usable triangle, an index out of range or a non-finite vertex.
    pub fn new(vertices: &[[f32; 3]], triangles: &[[u32; 3]]) -> Result<Self> {
        if let Some(v) = vertices.iter().find(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(invalid(format!("mesh tracer: vertex {v:?} is not finite")));
        }
        let n = vertices.len();
        let mut kept = Vec::with_capacity(triangles.len());
        for t in triangles {
            if t.iter().any(|&i| i as usize >= n) {
                return Err(invalid(format!(
                    "mesh tracer: triangle {t:?} indexes past the {n} vertices"
                )));
            }
            let [a, b, c] = t.map(|i| Vec3::from(vertices[i as usize]));
            if (b - a).cross(c - a).length_squared() > 0.0 {
                kept.push(*t);
            }
        }
        if kept.is_empty() {
            return Err(invalid(
                "mesh tracer: the surface has no triangle with an area".into(),
            ));
        }
        let verts = vertices
            .iter()
            .map(|v| Vector::new(v[0], v[1], v[2]))
            .collect();
        let triangles = kept.len();
        let mesh = ParryMesh::new(verts, kept)
            .map_err(|e| invalid(format!("mesh tracer: cannot index the surface: {e}")))?;
        Ok(Self { mesh, triangles })
    }

    /// Triangles kept.
    pub fn triangles(&self) -> usize {
        self.triangles
    }

    /// The nearest hit of the ray `origin + t·dir` with `t ∈ [0, max_t]`: its `t` and the unit
    /// normal of the triangle hit.
    pub fn cast(&self, origin: Vec3, dir: Vec3, max_t: f32) -> Option<(f32, Vec3)> {
        let ray = Ray::new(
            Vector::new(origin.x, origin.y, origin.z),
            Vector::new(dir.x, dir.y, dir.z),
        );
        self.mesh
            .cast_local_ray_and_get_normal(&ray, max_t, false)
            .map(|hit| {
                (
                    hit.time_of_impact,
                    Vec3::new(hit.normal.x, hit.normal.y, hit.normal.z),
                )
            })
    }

    /// Renders the surface from `camera` (normalised space), shading hits with the renderers'
    /// headlight model on the triangle's normal. Only the part of the surface inside the unit
    /// sphere is seen, as in the renderers.
    pub fn render(&self, camera: &Camera) -> Result<Frame> {
        march::check_camera(camera)?;
        let started = std::time::Instant::now();
        let basis = camera.basis();
        let eye = camera.eye;
        let (w, h) = (camera.width, camera.height);
        let px: Vec<(Option<f32>, [u8; 4])> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let dir = camera.ray_dir(&basis, (i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
                let Some((t0, t1)) = sphere_interval(eye, dir) else {
                    return (None, march::BACKGROUND);
                };
                // Cast from the sphere entry so the part of the surface outside is not seen.
                match self.cast(eye + t0 * dir, dir, t1 - t0) {
                    Some((t, n)) => {
                        let g = [n.x, 0.0, n.y, 0.0, n.z, 0.0];
                        (Some(t0 + t), shade(g, dir))
                    }
                    None => (None, march::BACKGROUND),
                }
            })
            .collect();
        let hit: Vec<bool> = px.iter().map(|p| p.0.is_some()).collect();
        let stats = FrameStats {
            pixels: u64::from(w) * u64::from(h),
            hits: hit.iter().filter(|h| **h).count() as u64,
            seconds: started.elapsed().as_secs_f64(),
            backend: "mesh-tracer".into(),
            device: "cpu".into(),
            mode: "reference".into(),
            ..Default::default()
        };
        let zeros = vec![0; px.len()];
        Ok(Frame {
            width: w,
            height: h,
            color: px.iter().map(|p| p.1).collect(),
            depth: px.iter().map(|p| p.0.unwrap_or(f32::INFINITY)).collect(),
            hit,
            steps: zeros.clone(),
            sdf_queries: zeros.clone(),
            value_queries: zeros,
            stats,
        })
    }
}

/// Renders by the contract's march with `sdf` and `value` closures over normalised points
/// (normalised distance and value), one pass, with `params` as given (set a fine `delta` and
/// `adaptive = false` for a reference). A `params.clip_box` clips the rays to that box instead
/// of querying `sdf`: set it only to the box `sdf` is, or to `None`. Shading is the renderers': central differences of
/// `value` at step `params.delta`.
pub(crate) fn march_reference(
    camera: &Camera,
    params: &MarchParams,
    sdf: impl Fn(Vec3) -> f32 + Sync,
    value: impl Fn(Vec3) -> f32 + Sync,
) -> Result<Frame> {
    march::check_camera(camera)?;
    let started = std::time::Instant::now();
    let basis = camera.basis();
    let (w, h) = (camera.width, camera.height);
    let px: Vec<PixelResult> = (0..w * h)
        .into_par_iter()
        .map_init(RayLoop::new, |ray_loop, i| {
            let dir = camera.ray_dir(&basis, (i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
            let mut lane = [Lane::new(
                params,
                i as usize,
                camera.eye,
                dir,
                f32::NEG_INFINITY,
            )];
            let mut fields = PointFields {
                sdf: &sdf,
                value: &value,
            };
            ray_loop.march(&mut fields, params, &mut lane, true);
            lane[0].result()
        })
        .collect();
    let pass = PassStats::of(w, h, params.max_steps, &px);
    let stats = FrameStats {
        total_steps: pass.steps,
        sdf_queries: pass.sdf_queries,
        value_queries: pass.value_queries,
        capped: pass.capped,
        seconds: started.elapsed().as_secs_f64(),
        backend: "reference-march".into(),
        device: "cpu".into(),
        mode: "reference".into(),
        ..Default::default()
    };
    Ok(Frame::from_results(w, h, &px, stats))
}

/// How far a frame is from a reference frame of the same size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ImageMetrics {
    /// |hit ∩ reference hit| / |hit ∪ reference hit| (1 when neither hits anything).
    pub image_iou: f64,
    /// Mean |depth − reference depth| over pixels both hit, normalised units (`None` if none).
    pub depth_error: Option<f64>,
    /// Pixels both hit (the depth error's sample count).
    pub both_hit: u64,
    /// Mean squared RGB error over every pixel, 8-bit units.
    pub color_mse: f64,
}

/// PSNR of an 8-bit colour mean squared error, capped at 100 dB for identical images (so it
/// stays a finite JSON number).
pub fn color_psnr(mse: f64) -> f64 {
    if mse <= 0.0 {
        100.0
    } else {
        (10.0 * (255.0f64 * 255.0 / mse).log10()).min(100.0)
    }
}

/// Compares `frame` with `reference`.
///
/// # Errors
/// [`nif_render::Error::InvalidSettings`] (in [`crate::Error::Render`]) when the sizes differ.
pub fn compare_frames(frame: &Frame, reference: &Frame) -> Result<ImageMetrics> {
    if (frame.width, frame.height) != (reference.width, reference.height)
        || frame.hit.len() != reference.hit.len()
    {
        return Err(invalid(format!(
            "cannot compare a {}×{} frame with a {}×{} reference",
            frame.width, frame.height, reference.width, reference.height
        )));
    }
    let (mut inter, mut union, mut both, mut depth) = (0u64, 0u64, 0u64, 0.0f64);
    for i in 0..frame.hit.len() {
        let (a, b) = (frame.hit[i], reference.hit[i]);
        inter += u64::from(a && b);
        union += u64::from(a || b);
        if a && b {
            both += 1;
            depth += f64::from((frame.depth[i] - reference.depth[i]).abs());
        }
    }
    let mut sq = 0.0f64;
    for (a, b) in frame.color.iter().zip(&reference.color) {
        for c in 0..3 {
            let d = f64::from(a[c]) - f64::from(b[c]);
            sq += d * d;
        }
    }
    let n = frame.color.len().max(1) as f64 * 3.0;
    Ok(ImageMetrics {
        image_iou: if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        },
        depth_error: (both > 0).then(|| depth / both as f64),
        both_hit: both,
        color_mse: sq / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_core::Scene;
    use nif_render::{MarchMode, RenderSettings};

    /// The cube [−h, h]³ as 12 triangles.
    fn cube(h: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let m = nif_train::TriMesh::cuboid([-h; 3], [h; 3]);
        (m.vertices, m.triangles)
    }

    #[test]
    fn rays_hit_a_cube_where_they_should() {
        let (v, t) = cube(0.5);
        let tracer = MeshTracer::new(&v, &t).unwrap();
        assert_eq!(tracer.triangles(), 12);
        // Straight on: the near face at z = 0.5.
        let (d, n) = tracer
            .cast(Vec3::new(0.1, 0.2, 3.0), -Vec3::Z, 10.0)
            .unwrap();
        assert!((d - 2.5).abs() < 1e-5, "{d}");
        assert!((n.z.abs() - 1.0).abs() < 1e-5, "{n}");
        // Diagonal through the corner region: x = 0.5 face from the +x side.
        let dir = Vec3::new(-1.0, 0.0, -1.0).normalize();
        let (d, _) = tracer.cast(Vec3::new(2.0, 0.0, 1.8), dir, 10.0).unwrap();
        let p = Vec3::new(2.0, 0.0, 1.8) + d * dir;
        assert!(
            p.abs().max_element() - 0.5 < 1e-4 && (p.x - 0.5).abs().min((p.z - 0.5).abs()) < 1e-4,
            "{p}"
        );
        // A miss, and a hit beyond max_t.
        assert!(
            tracer
                .cast(Vec3::new(0.7, 0.0, 3.0), -Vec3::Z, 10.0)
                .is_none()
        );
        assert!(
            tracer
                .cast(Vec3::new(0.0, 0.0, 3.0), -Vec3::Z, 2.0)
                .is_none()
        );
        // From inside the first hit is the far face.
        let (d, _) = tracer.cast(Vec3::ZERO, Vec3::X, 10.0).unwrap();
        assert!((d - 0.5).abs() < 1e-5);
    }

    #[test]
    fn bad_meshes_are_refused() {
        assert!(MeshTracer::new(&[[0.0; 3]; 3], &[[0, 1, 2]]).is_err());
        assert!(MeshTracer::new(&[[0.0; 3]; 3], &[[0, 1, 5]]).is_err());
        assert!(
            MeshTracer::new(
                &[[f32::NAN; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                &[[0, 1, 2]]
            )
            .is_err()
        );
    }

    #[test]
    fn traced_cube_matches_the_marched_cube() {
        // The same cube as an analytic box SDF: a marched render whose value field is the box
        // SDF itself, iso 0, and the traced mesh must agree on the silhouette.
        let (v, t) = cube(0.5);
        let tracer = MeshTracer::new(&v, &t).unwrap();
        let cam = Camera::orbit(30.0, 20.0, 3.0, 40, 40);
        let traced = tracer.render(&cam).unwrap();
        let boxsdf = |p: Vec3| {
            let q = p.abs() - Vec3::splat(0.5);
            q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
        };
        let mut params =
            MarchParams::new(&Scene::tangle(), &RenderSettings::mode(MarchMode::Baseline)).unwrap();
        params.iso = 0.0;
        params.delta = 0.002;
        params.max_steps = 5000;
        params.clip_box = None;
        // Domain: a ball a little larger than the cube; value: the box SDF.
        let marched = march_reference(&cam, &params, |p| p.length() - 0.95, boxsdf).unwrap();
        let m = compare_frames(&marched, &traced).unwrap();
        assert!(m.image_iou > 0.97, "{m:?}");
        assert!(m.depth_error.unwrap() < 0.01, "{m:?}");
        assert!(traced.stats.hits > 100);
        let same = compare_frames(&traced, &traced).unwrap();
        assert_eq!((same.image_iou, same.color_mse), (1.0, 0.0));
        assert_eq!(color_psnr(0.0), 100.0);
        assert!(compare_frames(&traced, &tracer.render(&cam.with_size(8, 8)).unwrap()).is_err());
    }
}
