//! The rows of `nif eval --domain-baselines`: the scene's domain against the exact boundary
//! mesh, the boundary decimated to the same bytes, and the bounding sphere (issue #6, the paper's
//! Fig. 1 artefacts), each with its field metrics and what it shows in images.
//!
//! The field metrics come from [`crate::domain_baselines`]. The images: every representation
//! is rendered with the same value field (the scene's), the same cameras as `nif eval` and the
//! contract's march ([`march_reference`]: one pass, the first `--modes` entry's step rule, no
//! cascade), its SDF standing in for the domain stage. A mesh's SDF is queried exactly (BVH
//! distance, sign by pseudo-normals for the exact boundary and by the winding number for the
//! decimated one), so the decimated mesh is rendered, not approximated. Per representation:
//! - `outside_pixels`: hits whose hit point lies outside the true domain (true SDF > 10⁻³ r),
//!   the isosurface extrapolated where there is no data;
//! - `missing_pixels` / `extra_pixels`: pixels the exact-boundary render hits and this one does
//!   not, and the other way round; `image_iou` against the exact-boundary render.

use std::time::Instant;

use nif_core::{Camera, Scene};
use nif_render::march::MarchParams;
use nif_render::{Frame, MarchMode, RenderSettings};
use nif_train::TriMesh;
use serde::Serialize;

use crate::domain_baselines::{Baseline, BaselineMetrics, DomainModel, domain_baselines};
use crate::mesh_tracer::march_reference;
use crate::metrics::EvalOptions;
use crate::{Error, Result};

/// A hit point further outside the true boundary than this (units of r) is an artefact.
pub const OUTSIDE_TOLERANCE: f32 = 1e-3;

/// What one representation shows over every camera.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct ImageCounts {
    /// Pixels that hit the isosurface.
    pub(crate) hits: u64,
    /// Hits outside the true domain.
    pub(crate) outside: u64,
    /// Pixels the exact domain hits and this one does not.
    pub(crate) missing: u64,
    /// Pixels this one hits and the exact domain does not.
    pub(crate) extra: u64,
    /// Pixels either hits.
    pub(crate) union: u64,
    /// Pixels both hit.
    pub(crate) inter: u64,
    /// Render seconds.
    pub(crate) seconds: f64,
}

impl ImageCounts {
    fn add(&mut self, frame: &Frame, exact: &Frame, camera: &Camera, truth: &DomainModel) {
        let basis = camera.basis();
        for i in 0..frame.hit.len() {
            let (a, b) = (frame.hit[i], exact.hit[i]);
            self.hits += u64::from(a);
            self.missing += u64::from(b && !a);
            self.extra += u64::from(a && !b);
            self.union += u64::from(a || b);
            self.inter += u64::from(a && b);
            if a {
                let (x, y) = (i as u32 % frame.width, i as u32 / frame.width);
                let dir = camera.ray_dir(&basis, x as f32 + 0.5, y as f32 + 0.5);
                let p = camera.eye + frame.depth[i] * dir;
                self.outside += u64::from(truth.sdf(p) > OUTSIDE_TOLERANCE);
            }
        }
        self.seconds += frame.stats.seconds;
    }

    /// |hit ∩ exact hit| / |hit ∪ exact hit| (1 when neither hits anything).
    pub(crate) fn image_iou(&self) -> f64 {
        if self.union == 0 {
            1.0
        } else {
            self.inter as f64 / self.union as f64
        }
    }
}

/// Renders `scene`'s value field with `model` as its domain from `camera`.
pub(crate) fn render_with(
    scene: &Scene,
    model: &DomainModel,
    camera: &Camera,
    params: &MarchParams,
) -> Result<Frame> {
    march_reference(camera, params, |p| model.sdf(p), |p| scene.value_at(p))
}

/// The image counts of every baseline that has a model (`None` for the others), against the
/// first one (the exact boundary).
pub(crate) fn image_counts(
    scene: &Scene,
    baselines: &[Baseline],
    cameras: &[Camera],
    mode: MarchMode,
) -> Result<Vec<Option<ImageCounts>>> {
    let mut params = MarchParams::new(scene, &RenderSettings::mode(mode))?;
    // Each render's domain is its model's SDF, not the scene's: no clip to the scene's box.
    params.clip_box = None;
    let Some(truth) = baselines.first().and_then(|b| b.model.as_ref()) else {
        return Err(Error::BadInput(
            "the domain baselines start with the exact boundary".into(),
        ));
    };
    let exact: Vec<Frame> = cameras
        .iter()
        .map(|c| render_with(scene, truth, c, &params))
        .collect::<Result<_>>()?;
    baselines
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let Some(model) = &b.model else {
                return Ok(None);
            };
            let mut counts = ImageCounts::default();
            for (c, ex) in cameras.iter().zip(&exact) {
                let started = Instant::now();
                let f = if k == 0 {
                    ex.clone()
                } else {
                    render_with(scene, model, c, &params)?
                };
                counts.add(&f, ex, c, truth);
                if k == 0 {
                    counts.seconds += started.elapsed().as_secs_f64();
                }
            }
            Ok(Some(counts))
        })
        .collect()
}

/// One representation of the domain in a report: its size and field metrics, and what it shows
/// rendered with the scene's value field (`None` everywhere when it was not rendered: no model,
/// or no cameras).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DomainBaselineRow {
    /// Size and field metrics.
    #[serde(flatten)]
    pub metrics: BaselineMetrics,
    /// Whether it was rendered.
    pub rendered: bool,
    /// Pixels over every camera.
    pub pixels: Option<u64>,
    /// Pixels that hit the isosurface.
    pub hit_pixels: Option<u64>,
    /// Hits further than [`OUTSIDE_TOLERANCE`] outside the true domain.
    pub outside_pixels: Option<u64>,
    /// Pixels the exact boundary's render hits and this one does not.
    pub missing_pixels: Option<u64>,
    /// Pixels this one hits and the exact boundary's render does not.
    pub extra_pixels: Option<u64>,
    /// Hit-mask IoU against the exact boundary's render.
    pub image_iou_vs_exact: Option<f64>,
    /// Render seconds over every camera.
    pub render_seconds: Option<f64>,
}

/// The domain baseline rows for `boundary` (world coordinates), rendered from `cameras` with
/// `mode`'s step rule.
pub(crate) fn domain_baseline_rows(
    scene: &Scene,
    boundary: &TriMesh,
    net_bytes: usize,
    opts: &EvalOptions,
    cameras: &[Camera],
    mode: MarchMode,
) -> Result<Vec<DomainBaselineRow>> {
    let baselines = domain_baselines(scene, boundary, net_bytes, opts)?;
    let counts = if cameras.is_empty() {
        vec![None; baselines.len()]
    } else {
        image_counts(scene, &baselines, cameras, mode)?
    };
    let pixels: u64 = cameras
        .iter()
        .map(|c| u64::from(c.width) * u64::from(c.height))
        .sum();
    Ok(baselines
        .into_iter()
        .zip(counts)
        .map(|(b, c)| DomainBaselineRow {
            metrics: b.metrics,
            rendered: c.is_some(),
            pixels: c.map(|_| pixels),
            hit_pixels: c.map(|c| c.hits),
            outside_pixels: c.map(|c| c.outside),
            missing_pixels: c.map(|c| c.missing),
            extra_pixels: c.map(|c| c.extra),
            image_iou_vs_exact: c.map(|c| c.image_iou()),
            render_seconds: c.map(|c| c.seconds),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::box_mesh;
    use nif_core::{AnalyticSdf, AnalyticValue, DomainSdf, ValueField, Vec3};
    use serde_json::Value;

    /// A slab of the tangle-cube: a box domain much smaller than its bounding sphere, so the
    /// sphere shows the isosurface where there is no data.
    #[test]
    fn the_sphere_of_a_box_shows_artefacts_and_the_exact_box_does_not() {
        let (lo, hi) = ([-0.9f32, -0.9, -0.3], [0.9f32, 0.9, 0.3]);
        let boundary = box_mesh(lo, hi);
        let mut scene = Scene::tangle();
        scene.norm.radius = Vec3::from(hi).length();
        scene.value = ValueField::Analytic(AnalyticValue::Tangle);
        scene.domain = DomainSdf::Analytic(AnalyticSdf::Box {
            centre: [0.0; 3],
            half_extents: hi,
        });
        scene.step_delta = 0.01;
        let opts = EvalOptions::small(16, 500);
        let cams = Camera::fibonacci(2, nif_core::camera::DEFAULT_DISTANCE, 40, 40);
        let rows = domain_baseline_rows(
            &scene,
            &boundary,
            4 * crate::domain_baselines::domain_parameters(&scene),
            &opts,
            &cams,
            MarchMode::Adaptive,
        )
        .unwrap();
        // Checked as the JSON `nif eval --json` prints.
        let rows = serde_json::to_value(&rows).unwrap();
        let rows = rows.as_array().unwrap();
        let row = |name: &str| {
            rows.iter()
                .find(|r| r["name"] == name)
                .unwrap_or_else(|| panic!("no {name} in {rows:?}"))
        };
        let u = |r: &Value, k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{k}: {r}"));
        let exact = row("exact-mesh");
        assert!(u(exact, "hit_pixels") > 100, "{exact}");
        assert_eq!(u(exact, "outside_pixels"), 0, "{exact}");
        assert_eq!(u(exact, "missing_pixels"), 0, "{exact}");
        let sphere = row("bounding-sphere");
        assert!(u(sphere, "outside_pixels") > 50, "{sphere}");
        assert!(
            u(sphere, "outside_pixels") <= u(sphere, "hit_pixels")
                && sphere["image_iou_vs_exact"].as_f64().unwrap() < 0.99,
            "{sphere}"
        );
        // The analytic box is the exact domain by another route: no artefacts either.
        let a = row("analytic-box");
        assert!(u(a, "outside_pixels") <= 2, "{a}");
        assert!(
            u(a, "missing_pixels") <= u(exact, "hit_pixels") / 50 + 2,
            "{a}"
        );
        // 24 bytes cannot hold the box mesh: the decimated row says so and is not rendered.
        let d = row("decimated-mesh");
        assert_eq!(d["rendered"], false);
        assert!(d["note"].is_string(), "{d}");
    }
}
