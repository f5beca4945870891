//! `nif eval --domain-baselines`: the scene's domain against the exact boundary mesh, the
//! boundary decimated to the same bytes, and the bounding sphere (issue #6, the paper's Fig. 1
//! artefacts).
//!
//! The field metrics come from [`nif_eval::domain_baselines`]. The images: every representation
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

use anyhow::Result;
use nif_core::weights::Precision;
use nif_core::{Camera, Scene};
use nif_eval::{Baseline, DomainModel, EvalOptions, domain_baselines, march_reference};
use nif_render::march::MarchParams;
use nif_render::{Frame, MarchMode, RenderSettings};
use nif_train::TriMesh;
use serde_json::{Value, json};

/// A hit point further outside the true boundary than this (units of r) is an artefact.
pub(crate) const OUTSIDE_TOLERANCE: f32 = 1e-3;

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
    Ok(march_reference(
        camera,
        params,
        |p| model.sdf(p),
        |p| scene.value_at(p),
    )?)
}

/// The image counts of every baseline that has a model (`None` for the others), against the
/// first one (the exact boundary).
pub(crate) fn image_counts(
    scene: &Scene,
    baselines: &[Baseline],
    cameras: &[Camera],
    mode: MarchMode,
) -> Result<Vec<Option<ImageCounts>>> {
    let params = MarchParams::new(scene, &RenderSettings::mode(mode))?;
    let Some(truth) = baselines.first().and_then(|b| b.model.as_ref()) else {
        anyhow::bail!("the domain baselines start with the exact boundary");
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

/// The `domain_baselines` JSON array and a readable table, for `boundary` (world coordinates).
pub(crate) fn run(
    scene: &Scene,
    boundary: &TriMesh,
    precision: Precision,
    opts: &EvalOptions,
    cameras: &[Camera],
    mode: MarchMode,
) -> Result<(Value, String)> {
    let baselines = domain_baselines(scene, boundary, precision, opts)?;
    let counts = if cameras.is_empty() {
        vec![None; baselines.len()]
    } else {
        image_counts(scene, &baselines, cameras, mode)?
    };
    let pixels: u64 = cameras
        .iter()
        .map(|c| u64::from(c.width) * u64::from(c.height))
        .sum();
    let mut rows = Vec::new();
    let mut table = format!(
        "  domain baselines ({} cameras, {} march, artefact = hit > {OUTSIDE_TOLERANCE} r outside):\n  \
         {:<16} {:>8} {:>7} {:>8} {:>8} {:>8} {:>6} {:>8} {:>7} {:>8} {:>8}\n",
        cameras.len(),
        mode.name(),
        "domain",
        "bytes",
        "tris",
        "sign",
        "near",
        "uniform",
        "IoU",
        "chamfer",
        "hits",
        "outside",
        "missing",
    );
    let f = |v: Option<f64>, d: usize| v.map_or_else(|| "n/a".into(), |x| format!("{x:.d$}"));
    for (b, c) in baselines.iter().zip(&counts) {
        let mut j = serde_json::to_value(&b.metrics)?;
        if let Some(o) = j.as_object_mut() {
            let c = c.as_ref();
            o.insert("rendered".into(), c.is_some().into());
            o.insert("pixels".into(), c.map(|_| pixels).into());
            o.insert("hit_pixels".into(), c.map(|c| c.hits).into());
            o.insert("outside_pixels".into(), c.map(|c| c.outside).into());
            o.insert("missing_pixels".into(), c.map(|c| c.missing).into());
            o.insert("extra_pixels".into(), c.map(|c| c.extra).into());
            o.insert(
                "image_iou_vs_exact".into(),
                c.map(ImageCounts::image_iou).into(),
            );
            o.insert("render_seconds".into(), c.map(|c| c.seconds).into());
        }
        rows.push(j);
        let m = &b.metrics;
        let n = |v: Option<u64>| v.map_or_else(|| "n/a".into(), |x| x.to_string());
        table.push_str(&format!(
            "  {:<16} {:>8} {:>7} {:>8} {:>8} {:>8} {:>6} {:>8} {:>7} {:>8} {:>8}\n",
            m.name,
            m.bytes,
            m.triangles.map_or_else(|| "-".into(), |t| t.to_string()),
            f(m.sign_accuracy, 4),
            f(m.sign_accuracy_near, 4),
            f(m.sign_accuracy_uniform, 4),
            f(m.iou, 3),
            f(m.chamfer, 4),
            n(c.map(|c| c.hits)),
            n(c.map(|c| c.outside)),
            n(c.map(|c| c.missing)),
        ));
        if let Some(note) = &m.note {
            table.push_str(&format!("    ({}: {note})\n", m.name));
        }
    }
    Ok((json!(rows), table))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_core::{AnalyticSdf, AnalyticValue, DomainSdf, ValueField, Vec3};
    use nif_eval::box_mesh;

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
        let opts = EvalOptions {
            grid: 16,
            near_points: 500,
            uniform_points: 500,
            surface_points: 500,
            ..Default::default()
        };
        let cams = Camera::fibonacci(2, nif_core::camera::DEFAULT_DISTANCE, 40, 40);
        let (rows, table) = run(
            &scene,
            &boundary,
            Precision::F32,
            &opts,
            &cams,
            MarchMode::Adaptive,
        )
        .unwrap();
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
        assert!(table.contains("bounding-sphere") && table.contains("outside"));
    }
}
