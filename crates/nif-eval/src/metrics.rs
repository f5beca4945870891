//! How good a compressed scene is against its source: the field metrics behind `nif eval`.
//!
//! Everything is measured in normalised space (the scene's own [`Normalisation`]): values on
//! [−1, 1], lengths in units of the bounding radius r.
//! - Value accuracy over every finite source sample: PSNR, max and mean |error|
//!   (the semantics of [`nif_train::train::value_metrics`], for any value field).
//! - Domain accuracy against the true boundary (a grid's box, or the boundary extracted from the
//!   cells; a point cloud has none and gets `None`):
//!   - `sign_accuracy` over held-out near-surface points ([`held_out_near_surface`]) and uniform
//!     points in the boundary's box, both inside the unit sphere. Points within 10⁻⁵ r of the
//!     true surface are left out: their side is a matter of rounding.
//!   - `iou` of inside/outside on a lattice (64³ by default) over the boundary's box enlarged by
//!     10 % (clipped to [−1, 1]³), counting lattice points inside the unit sphere only (the
//!     renderers never look outside it).
//!   - `chamfer`: the zero level set of the domain SDF, extracted by marching tetrahedra on the
//!     same lattice, against the true boundary; points sampled uniformly by area on each,
//!     symmetric mean `½ (mean d(pred → true) + mean d(true → pred))`, each distance to the
//!     other *surface* (not its samples), units of r.
//!
//! The reference fields for renders live here too: [`TrilinearGrid`] (structured data) and
//! [`reference_isosurface`] (marching tetrahedra on the cells).

use glam::Vec3;
use nif_core::{Normalisation, QueryScratch, Scene};
use parry3d::math::Vector;
use parry3d::query::PointQuery;
use parry3d::shape::TriMesh as ParryMesh;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::Serialize;

use nif_train::sdf_sampling::{MeshSdf, held_out_near_surface};
use nif_train::train::psnr_db;
use nif_train::{Dataset, GridInfo, TriMesh};

use crate::isosurface::{marching_tets, marching_tets_grid};
use crate::{Error, Result};

/// Knobs of [`evaluate`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EvalOptions {
    /// Seed of every random sample.
    pub seed: u64,
    /// Lattice points per axis of the IoU / level-set grid.
    pub grid: usize,
    /// Held-out near-surface points for the sign accuracy.
    pub near_points: usize,
    /// Uniform points for the sign accuracy.
    pub uniform_points: usize,
    /// Points sampled on each surface for the Chamfer distance.
    pub surface_points: usize,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            grid: 64,
            near_points: 20_000,
            uniform_points: 20_000,
            surface_points: 20_000,
        }
    }
}

#[cfg(test)]
impl EvalOptions {
    /// Test-sized options: a `grid³` lattice and `points` of each kind of sample.
    pub(crate) fn small(grid: usize, points: usize) -> Self {
        Self {
            grid,
            near_points: points,
            uniform_points: points,
            surface_points: points,
            ..Default::default()
        }
    }
}

/// The field metrics of a scene against its source.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FieldMetrics {
    /// Finite source samples compared.
    pub samples: usize,
    /// Value PSNR, normalised range [−1, 1].
    pub psnr_db: f64,
    /// Largest |value error|, normalised units.
    pub max_abs_error: f64,
    /// Mean |value error|, normalised units.
    pub mean_abs_error: f64,
    /// The scene's domain SDF against the true boundary (`None` everywhere without one).
    #[serde(flatten)]
    pub domain: DomainMetrics,
    /// What the true boundary was: `box` (a grid), `cells` (extracted boundary) or `none`.
    pub boundary: String,
}

/// The domain metrics of one SDF against the true boundary (see the module docs), normalised
/// space: the scene's own domain in [`FieldMetrics`], every domain baseline in
/// [`crate::BaselineMetrics`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct DomainMetrics {
    /// Fraction of near-surface and uniform points on the right side of the domain SDF.
    pub sign_accuracy: Option<f64>,
    /// The same over the near-surface points alone.
    pub sign_accuracy_near: Option<f64>,
    /// The same over the uniform points alone.
    pub sign_accuracy_uniform: Option<f64>,
    /// Inside/outside IoU on the lattice.
    pub iou: Option<f64>,
    /// Symmetric mean surface distance of the SDF's zero level set to the true boundary, units
    /// of r (`None` if the SDF has no zero level set in the box).
    pub chamfer: Option<f64>,
}

/// An axis-aligned box as 12 triangles, counter-clockwise seen from outside.
pub(crate) fn box_mesh(lo: [f32; 3], hi: [f32; 3]) -> TriMesh {
    TriMesh::cuboid(lo, hi)
}

/// The box around the finite points (`None` when there are none).
fn bounds(points: &[[f32; 3]]) -> Option<([f32; 3], [f32; 3])> {
    let (lo, hi) = nif_train::preprocess::finite_bounds(points);
    (lo[0] <= hi[0]).then_some((lo, hi))
}

/// The true boundary of the data, world coordinates: a grid's box, the boundary of the cells,
/// or `None` for a point cloud.
///
/// # Errors
/// As [`nif_train::boundary::extract_boundary`].
pub(crate) fn true_boundary(ds: &Dataset) -> Result<Option<(TriMesh, &'static str)>> {
    if ds.grid.is_some() {
        return Ok(bounds(&ds.points).map(|(lo, hi)| (box_mesh(lo, hi), "box")));
    }
    match &ds.cells {
        Some(c) => Ok(Some((
            nif_train::boundary::extract_boundary(&ds.points, c)?,
            "cells",
        ))),
        None => Ok(None),
    }
}

/// A structured grid's values, trilinearly interpolated (clamped to the box outside it).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TrilinearGrid {
    /// Layout.
    pub(crate) grid: GridInfo,
    /// Values, x fastest.
    pub(crate) values: Vec<f32>,
}

impl TrilinearGrid {
    /// The grid of a structured dataset.
    ///
    /// # Errors
    /// [`Error::BadInput`] if the dataset has no grid, or its values do not fill it.
    pub(crate) fn new(ds: &Dataset) -> Result<Self> {
        let grid = ds.grid.ok_or_else(|| {
            Error::BadInput("trilinear interpolation needs a structured grid".into())
        })?;
        let n: usize = grid.dims.iter().product();
        if ds.values.len() != n || grid.dims.contains(&0) {
            return Err(Error::BadInput(format!(
                "a {:?} grid needs {n} values, got {}",
                grid.dims,
                ds.values.len()
            )));
        }
        Ok(Self {
            grid,
            values: ds.values.clone(),
        })
    }

    /// The interpolated value at a world point, data units.
    pub(crate) fn sample(&self, p: Vec3) -> f32 {
        let d = self.grid.dims;
        let mut base = [0usize; 3];
        let mut frac = [0.0f32; 3];
        for a in 0..3 {
            if d[a] < 2 || self.grid.spacing[a] == 0.0 {
                continue;
            }
            let x = ((f64::from(p[a]) - self.grid.origin[a]) / self.grid.spacing[a])
                .clamp(0.0, (d[a] - 1) as f64);
            let i = (x.floor() as usize).min(d[a] - 2);
            base[a] = i;
            frac[a] = (x - i as f64) as f32;
        }
        let at = |i: usize, j: usize, k: usize| {
            let (i, j, k) = (
                (base[0] + i).min(d[0] - 1),
                (base[1] + j).min(d[1] - 1),
                (base[2] + k).min(d[2] - 1),
            );
            self.values[i + d[0] * (j + d[1] * k)]
        };
        let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
        let [fx, fy, fz] = frac;
        let c00 = lerp(at(0, 0, 0), at(1, 0, 0), fx);
        let c10 = lerp(at(0, 1, 0), at(1, 1, 0), fx);
        let c01 = lerp(at(0, 0, 1), at(1, 0, 1), fx);
        let c11 = lerp(at(0, 1, 1), at(1, 1, 1), fx);
        lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz)
    }
}

/// The isosurface `value = iso` (data units) of the source, world coordinates: marching
/// tetrahedra over its cells (a grid's cells are its hexahedra).
///
/// # Errors
/// [`Error::BadInput`] for a point cloud (no cells) or an isovalue no cell crosses.
pub(crate) fn reference_isosurface(ds: &Dataset, iso: f32) -> Result<Vec<[[f32; 3]; 3]>> {
    let soup = match (&ds.grid, &ds.cells) {
        (Some(g), _) => {
            let f = |v: [f64; 3]| v.map(|x| x as f32);
            marching_tets_grid(g.dims, f(g.origin), f(g.spacing), &ds.values, iso)?
        }
        (None, Some(c)) => marching_tets(&ds.points, &ds.values, c, iso)?,
        (None, None) => {
            return Err(Error::BadInput(
                "a point cloud has no cells to extract an isosurface from".into(),
            ));
        }
    };
    if soup.is_empty() {
        return Err(Error::BadInput(format!(
            "no cell of the source crosses the isovalue {iso}"
        )));
    }
    Ok(soup)
}

/// Normalised values of `scene` at many normalised points, in parallel.
fn scene_values(scene: &Scene, points: &[[f32; 3]], sdf: bool) -> Vec<f32> {
    let mut out = vec![0.0f32; points.len()];
    out.par_chunks_mut(4096)
        .zip(points.par_chunks(4096))
        .for_each_init(
            || QueryScratch::new(scene),
            |s, (o, p)| {
                if sdf {
                    scene.sdfs(p, o, s)
                } else {
                    scene.values(p, o, s)
                }
            },
        );
    out
}

fn parry(mesh: &[[[f32; 3]; 3]]) -> Result<ParryMesh> {
    let good: Vec<&[[f32; 3]; 3]> = mesh
        .iter()
        .filter(|t| {
            let [a, b, c] = t.map(Vec3::from);
            (b - a).cross(c - a).length_squared() > 0.0
        })
        .collect();
    if good.is_empty() {
        return Err(Error::BadInput(
            "the surface has no triangle with an area".into(),
        ));
    }
    let verts = good
        .iter()
        .flat_map(|t| t.iter())
        .map(|v| Vector::new(v[0], v[1], v[2]))
        .collect();
    let idx = (0..good.len() as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    ParryMesh::new(verts, idx)
        .map_err(|e| Error::BadInput(format!("cannot index the surface: {e}")))
}

/// `n` points uniformly by area on a triangle soup.
fn sample_surface(soup: &[[[f32; 3]; 3]], n: usize, rng: &mut Pcg64Mcg) -> Vec<[f32; 3]> {
    let mut total = 0.0f64;
    let cum: Vec<f64> = soup
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(Vec3::from);
            total += f64::from(0.5 * (b - a).cross(c - a).length());
            total
        })
        .collect();
    if total.is_nan() || total <= 0.0 {
        return Vec::new();
    }
    (0..n)
        .map(|_| {
            let u = rng.random::<f64>() * total;
            let i = cum.partition_point(|&c| c < u).min(soup.len() - 1);
            let [a, b, c] = soup[i].map(Vec3::from);
            let (r1, r2) = (rng.random::<f32>().sqrt(), rng.random::<f32>());
            (a * (1.0 - r1) + b * (r1 * (1.0 - r2)) + c * (r1 * r2)).to_array()
        })
        .collect()
}

fn to_normalised(norm: &Normalisation, p: [f32; 3]) -> [f32; 3] {
    norm.to_normalised(Vec3::from(p)).to_array()
}

/// The field metrics of `scene` against the dataset it was compressed from.
///
/// # Errors
/// [`Error::BadInput`] for a dataset with no finite sample, or a boundary that cannot be
/// extracted or sampled.
pub fn evaluate(scene: &Scene, ds: &Dataset, opts: &EvalOptions) -> Result<FieldMetrics> {
    scene.validate()?;
    let norm = scene.norm;
    // Values.
    let (pts, targets): (Vec<[f32; 3]>, Vec<f32>) = ds
        .points
        .iter()
        .zip(&ds.values)
        .filter(|(p, v)| v.is_finite() && p.iter().all(|c| c.is_finite()))
        .map(|(p, v)| (to_normalised(&norm, *p), norm.value(*v)))
        .unzip();
    if pts.is_empty() {
        return Err(Error::BadInput(
            "the source has no finite sample to compare with".into(),
        ));
    }
    let pred = scene_values(scene, &pts, false);
    let (mut sq, mut abs, mut max) = (0.0f64, 0.0f64, 0.0f64);
    for (y, t) in pred.iter().zip(&targets) {
        let e = (f64::from(*y) - f64::from(*t)).abs();
        sq += e * e;
        abs += e;
        max = max.max(e);
    }
    let n = pts.len() as f64;
    let mut m = FieldMetrics {
        samples: pts.len(),
        psnr_db: psnr_db(sq / n),
        max_abs_error: max,
        mean_abs_error: abs / n,
        boundary: "none".into(),
        ..Default::default()
    };
    let Some((mesh, kind)) = true_boundary(ds)? else {
        return Ok(m);
    };
    m.boundary = kind.into();
    m.domain = DomainProbe::new(&mesh, &norm, opts)?.score(&|p| scene_values(scene, p, true))?;
    Ok(m)
}

/// The points of a `g³` lattice from `lo` with spacing `h`, x fastest.
pub(crate) fn lattice(g: usize, lo: Vec3, h: Vec3) -> Vec<[f32; 3]> {
    (0..g * g * g)
        .map(|i| {
            (lo + h * Vec3::new((i % g) as f32, ((i / g) % g) as f32, (i / (g * g)) as f32))
                .to_array()
        })
        .collect()
}

/// The points every domain is measured on, with their true sides: built once per boundary, so
/// that several representations of the domain are scored on the same points.
pub(crate) struct DomainProbe {
    near: (Vec<[f32; 3]>, Vec<f32>),
    uniform: (Vec<[f32; 3]>, Vec<f32>),
    lo: Vec3,
    h: Vec3,
    g: usize,
    lattice: Vec<[f32; 3]>,
    true_in: Vec<bool>,
    true_soup: Vec<[[f32; 3]; 3]>,
    rng: Pcg64Mcg,
    surface_points: usize,
}

impl DomainProbe {
    /// Samples the points of [`evaluate`] around `mesh` (world coordinates).
    pub(crate) fn new(mesh: &TriMesh, norm: &Normalisation, opts: &EvalOptions) -> Result<Self> {
        let truth = MeshSdf::new(mesh)?;
        let r = norm.radius;
        let world = |p: [f32; 3]| norm.to_world(Vec3::from(p)).to_array();
        // Near-surface points (held out from any training stream), inside the unit sphere.
        let held = held_out_near_surface(mesh, opts.near_points.max(1), opts.seed)?;
        let near: (Vec<[f32; 3]>, Vec<f32>) = held
            .points
            .iter()
            .zip(&held.distances)
            .map(|(p, d)| (to_normalised(norm, *p), d / r))
            .filter(|(p, _)| Vec3::from(*p).length() <= 1.0)
            .unzip();
        // The lattice box: the boundary's box enlarged by 10 %, clipped to [−1, 1]³.
        let (lo, hi) = bounds(&mesh.vertices)
            .ok_or_else(|| Error::BadInput("the boundary has no finite vertex".into()))?;
        let (lo, hi) = (
            Vec3::from(to_normalised(norm, lo)),
            Vec3::from(to_normalised(norm, hi)),
        );
        let pad = (hi - lo) * 0.1 + Vec3::splat(1e-3);
        let (lo, hi) = (
            (lo - pad).max(Vec3::splat(-1.0)),
            (hi + pad).min(Vec3::splat(1.0)),
        );
        let mut rng = Pcg64Mcg::seed_from_u64(opts.seed ^ 0x5EED_E7A1);
        let mut up = Vec::with_capacity(opts.uniform_points);
        while up.len() < opts.uniform_points {
            let p = lo + (hi - lo) * Vec3::new(rng.random(), rng.random(), rng.random());
            if p.length() <= 1.0 {
                up.push(p.to_array());
            }
        }
        let ud: Vec<f32> = up
            .par_iter()
            .map(|p| truth.signed_distance(world(*p)) / r)
            .collect();
        let g = opts.grid.max(2);
        let h = (hi - lo) / (g - 1) as f32;
        let lattice = lattice(g, lo, h);
        let true_in: Vec<bool> = lattice
            .par_iter()
            .map(|p| truth.signed_distance(world(*p)) < 0.0)
            .collect();
        let true_soup: Vec<[[f32; 3]; 3]> = mesh
            .triangles
            .iter()
            .map(|t| t.map(|i| to_normalised(norm, mesh.vertices[i as usize])))
            .collect();
        Ok(Self {
            near,
            uniform: (up, ud),
            lo,
            h,
            g,
            lattice,
            true_in,
            true_soup,
            rng,
            surface_points: opts.surface_points.max(1),
        })
    }

    /// Scores `sdf` (normalised points → normalised signed distances, negative inside).
    pub(crate) fn score(
        &self,
        sdf: &(dyn Fn(&[[f32; 3]]) -> Vec<f32> + Sync),
    ) -> Result<DomainMetrics> {
        let band = 1e-5f32;
        let right = |p: &[[f32; 3]], d: &[f32]| -> (usize, usize) {
            let g = sdf(p);
            let mut right = 0;
            let mut counted = 0;
            for (g, d) in g.iter().zip(d) {
                if d.abs() >= band {
                    counted += 1;
                    right += usize::from((*g <= 0.0) == (*d <= 0.0));
                }
            }
            (right, counted)
        };
        let mut m = DomainMetrics::default();
        let (rn, cn) = right(&self.near.0, &self.near.1);
        let (ru, cu) = right(&self.uniform.0, &self.uniform.1);
        let frac = |a: usize, b: usize| (b > 0).then(|| a as f64 / b as f64);
        m.sign_accuracy_near = frac(rn, cn);
        m.sign_accuracy_uniform = frac(ru, cu);
        m.sign_accuracy = frac(rn + ru, cn + cu);

        // IoU on the lattice.
        let pred_sdf = sdf(&self.lattice);
        let (mut inter, mut union) = (0usize, 0usize);
        for ((p, g), t) in self.lattice.iter().zip(&pred_sdf).zip(&self.true_in) {
            if Vec3::from(*p).length() <= 1.0 {
                let a = *g <= 0.0;
                inter += usize::from(a && *t);
                union += usize::from(a || *t);
            }
        }
        m.iou = Some(if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        });

        // Chamfer between the zero level set and the true boundary.
        let g = self.g;
        let level: Vec<[[f32; 3]; 3]> = marching_tets_grid(
            [g; 3],
            self.lo.to_array(),
            self.h.to_array(),
            &pred_sdf,
            0.0,
        )?
        .into_iter()
        .filter(|t| {
            ((Vec3::from(t[0]) + Vec3::from(t[1]) + Vec3::from(t[2])) / 3.0).length() <= 1.0
        })
        .collect();
        if !level.is_empty() {
            let mut rng = self.rng.clone();
            let (pm, tm) = (parry(&level)?, parry(&self.true_soup)?);
            let ps = sample_surface(&level, self.surface_points, &mut rng);
            let ts = sample_surface(&self.true_soup, self.surface_points, &mut rng);
            let mean_dist = |pts: &[[f32; 3]], to: &ParryMesh| -> f64 {
                let s: f64 = pts
                    .par_iter()
                    .map(|p| {
                        f64::from(to.distance_to_local_point(Vector::new(p[0], p[1], p[2]), false))
                    })
                    .sum();
                s / pts.len().max(1) as f64
            };
            if !ps.is_empty() && !ts.is_empty() {
                m.chamfer = Some(0.5 * (mean_dist(&ps, &tm) + mean_dist(&ts, &pm)));
            }
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_core::{AnalyticSdf, AnalyticValue, DomainSdf, ValueField};

    /// `f` on the `n³` lattice over [−1, 1]³ of [`nif_train::tangle_grid`], a complete grid.
    fn grid_dataset(n: usize, f: impl Fn([f32; 3]) -> f32) -> Dataset {
        let mut ds = nif_train::tangle_grid(n);
        ds.values = ds.points.iter().map(|p| f(*p)).collect();
        ds
    }

    #[test]
    fn trilinear_is_exact_for_trilinear_fields() {
        // a + b x + c y + d z + e xy + f xyz is reproduced exactly between the nodes.
        let f = |p: [f32; 3]| {
            0.5 + p[0] - 2.0 * p[1] + 0.25 * p[2] + 0.5 * p[0] * p[1] - p[0] * p[1] * p[2]
        };
        let ds = grid_dataset(5, f);
        let t = TrilinearGrid::new(&ds).unwrap();
        for p in [
            [0.1f32, 0.2, 0.3],
            [-0.9, 0.77, 0.05],
            [1.0, 1.0, 1.0],
            [-1.0, 0.0, 0.5],
        ] {
            assert!((t.sample(Vec3::from(p)) - f(p)).abs() < 1e-5, "{p:?}");
        }
        // Clamped outside.
        assert!((t.sample(Vec3::new(3.0, 0.0, 0.0)) - f([1.0, 0.0, 0.0])).abs() < 1e-5);
        assert!(TrilinearGrid::new(&Dataset::default()).is_err());
    }

    #[test]
    fn the_exact_scene_scores_perfectly_and_a_wrong_domain_does_not() {
        let ds = nif_train::tangle_grid(17);
        let mut scene = Scene::tangle();
        scene.norm.vmin = ds.values.iter().copied().fold(f32::INFINITY, f32::min);
        scene.norm.vmax = ds.values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let opts = EvalOptions::small(24, 3000);
        let m = evaluate(&scene, &ds, &opts).unwrap();
        assert_eq!(m.boundary, "box");
        assert!(m.psnr_db > 100.0 && m.max_abs_error < 1e-5, "{m:?}");
        assert_eq!(m.domain.sign_accuracy, Some(1.0));
        assert!(m.domain.iou.unwrap() > 0.999, "{m:?}");
        assert!(m.domain.chamfer.unwrap() < 0.01, "{m:?}");
        // A ball domain half the size is wrong in measurable ways.
        scene.domain = DomainSdf::Analytic(AnalyticSdf::Sphere {
            centre: [0.0; 3],
            radius: 0.8,
        });
        scene.value = ValueField::Analytic(AnalyticValue::Tangle);
        let w = evaluate(&scene, &ds, &opts).unwrap();
        assert!(
            w.domain.sign_accuracy.unwrap() < 0.95
                && w.domain.iou.unwrap() < 0.6
                && w.domain.chamfer.unwrap() > 0.05,
            "{w:?}"
        );
        // A point cloud has no boundary.
        let cloud = Dataset {
            grid: None,
            ..ds.clone()
        };
        let c = evaluate(&scene, &cloud, &opts).unwrap();
        assert!(c.domain.iou.is_none() && c.boundary == "none");
    }

    #[test]
    fn reference_isosurface_of_a_grid_lies_on_the_level_set() {
        let ds = grid_dataset(9, |p| p[0] + 0.5 * p[2]);
        let soup = reference_isosurface(&ds, 0.2).unwrap();
        assert!(
            soup.iter()
                .flatten()
                .all(|v| (v[0] + 0.5 * v[2] - 0.2).abs() < 1e-5)
        );
        assert!(reference_isosurface(&ds, 9.0).is_err());
    }
}
