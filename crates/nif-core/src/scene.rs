//! The scene every backend renders: a value field and a domain SDF (each neural or analytic), the
//! normalisation of `docs/DESIGN.md`, the isovalue, the Lipschitz bound L and the marching step δ.
//!
//! Backends work in **normalised** space only: the unit sphere at the origin bounds the domain,
//! values lie in [−1, 1], distances are divided by r. Neural fields already live there; analytic
//! ones are defined in world coordinates and mapped here, once, by [`Normalisation`].

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::bricks::LipschitzBricks;
use crate::fields::{AnalyticSdf, AnalyticValue};
use crate::lipschitz::lattice_slope;
use crate::nets::{DomainNet, NetScratch, ValueNet};
use crate::{Error, Result};

/// The affine maps between world and normalised space (`docs/DESIGN.md`, "The two networks").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    /// Centre c of the domain's bounding sphere, world units.
    pub centre: [f32; 3],
    /// Radius r of the domain's bounding sphere, world units.
    pub radius: f32,
    /// Smallest data value.
    pub vmin: f32,
    /// Largest data value.
    pub vmax: f32,
}

impl Normalisation {
    /// World point `x` → normalised `x̂ = (x − c) / r`.
    pub fn to_normalised(&self, x: Vec3) -> Vec3 {
        (x - Vec3::from(self.centre)) / self.radius
    }

    /// Normalised point → world point.
    pub fn to_world(&self, p: Vec3) -> Vec3 {
        Vec3::from(self.centre) + p * self.radius
    }

    /// Data value → normalised value `2 (v − vmin)/(vmax − vmin) − 1`. A constant field
    /// (vmax = vmin) maps to `v − vmin`, so its value is 0 and any other isovalue keeps its side.
    pub fn value(&self, v: f32) -> f32 {
        let range = self.vmax - self.vmin;
        if range > 0.0 {
            2.0 * (v - self.vmin) / range - 1.0
        } else {
            v - self.vmin
        }
    }

    /// Normalised value → data value (inverse of [`Self::value`]).
    pub fn value_to_data(&self, v: f32) -> f32 {
        let range = self.vmax - self.vmin;
        if range > 0.0 {
            (v + 1.0) * 0.5 * range + self.vmin
        } else {
            v + self.vmin
        }
    }

    /// How much a data-unit slope is scaled in normalised units: `r · 2/(vmax − vmin)`.
    pub fn slope_scale(&self) -> f32 {
        let range = self.vmax - self.vmin;
        self.radius * if range > 0.0 { 2.0 / range } else { 1.0 }
    }

    /// Checks the numbers are usable.
    pub fn validate(&self) -> Result<()> {
        let ok = self.centre.iter().all(|c| c.is_finite())
            && self.radius.is_finite()
            && self.radius > 0.0
            && self.vmin.is_finite()
            && self.vmax.is_finite()
            && self.vmax >= self.vmin;
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidScene(format!("bad normalisation {self:?}")))
        }
    }
}

/// The value role: a network in normalised space, or an analytic field in world space.
#[derive(Clone, Debug, PartialEq)]
pub enum ValueField {
    /// An analytic field (world coordinates, data units).
    Analytic(AnalyticValue),
    /// A trained value network (normalised coordinates and values).
    Net(ValueNet),
}

/// The domain role: a network in normalised space, or an analytic SDF in world space.
#[derive(Clone, Debug, PartialEq)]
pub enum DomainSdf {
    /// An analytic SDF (world coordinates and distances).
    Analytic(AnalyticSdf),
    /// A trained domain network (normalised coordinates, distance / r).
    Net(DomainNet),
}

/// Everything a backend needs to render an isosurface.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The value field.
    pub value: ValueField,
    /// The domain's signed distance function.
    pub domain: DomainSdf,
    /// World ↔ normalised maps.
    pub norm: Normalisation,
    /// The isovalue, in data units.
    pub iso: f32,
    /// Lipschitz bound L of the normalised value field, in normalised units.
    pub lipschitz: f32,
    /// The marching step δ, in normalised units.
    pub step_delta: f32,
    /// Per-brick bounds on the slope of the normalised value field (step 8), when `compress`
    /// measured them; the adaptive step uses them where they are tighter than [`Self::lipschitz`].
    pub bricks: Option<LipschitzBricks>,
}

/// Working memory for batched queries of a scene; make one per thread and reuse it.
#[derive(Clone, Debug, Default)]
pub struct QueryScratch {
    net: NetScratch,
}

impl QueryScratch {
    /// Scratch sized for `scene`'s networks.
    pub fn new(scene: &Scene) -> Self {
        let mut features = 8;
        if let ValueField::Net(v) = &scene.value {
            features = features.max(v.max_features());
        }
        if let DomainSdf::Net(d) = &scene.domain {
            features = features.max(d.max_features());
        }
        Self {
            net: NetScratch::new(features),
        }
    }
}

/// The step of a 256³ lattice over [−1, 1]³, the grid the paper samples the tangle-cube on.
pub const TANGLE_GRID: usize = 256;

impl Scene {
    /// The paper's benchmark scene, exact: the tangle-cube on the cube [−1, 1]³, isovalue −0.4,
    /// L the exact bound on `|∇f|` in normalised units, δ the cell edge of a 256³ lattice.
    pub fn tangle() -> Self {
        let domain = AnalyticSdf::unit_cube();
        let (c, r) = domain.bounding_sphere();
        let value = AnalyticValue::Tangle;
        let norm = Normalisation {
            centre: c.to_array(),
            radius: r,
            vmin: -0.75,
            vmax: 0.0,
        };
        let grad = value
            .gradient_bound(Vec3::splat(-1.0), Vec3::splat(1.0))
            .unwrap_or(0.0);
        Self {
            lipschitz: grad * norm.slope_scale(),
            step_delta: 2.0 / (TANGLE_GRID - 1) as f32 / r,
            bricks: None,
            value: ValueField::Analytic(value),
            domain: DomainSdf::Analytic(domain),
            norm,
            iso: -0.4,
        }
    }

    /// A narrow Gaussian bump (σ 0.3, off the centre) in the cube [−1, 1]³ at isovalue 0.3, over
    /// a 48³ lattice: steep in one place and flat elsewhere, where one global Lipschitz bound
    /// wastes the most. The local-bounds tests and the cascade-decision example march it beside
    /// [`Scene::tangle`].
    ///
    /// # Errors
    /// None in practice: the fields are valid ([`Scene::analytic`]'s checks).
    pub fn gaussian_bump() -> Result<Self> {
        Self::analytic(
            AnalyticValue::Gaussian {
                centre: [0.2, -0.1, 0.1],
                sigma: 0.3,
                amplitude: 1.0,
            },
            AnalyticSdf::unit_cube(),
            0.3,
            48,
        )
    }

    /// An analytic scene: normalisation from the domain's bounding sphere, the value range and δ
    /// from an `n³` lattice over the domain's bounds (inside points only), L from the field's
    /// closed-form gradient bound, or the largest finite-difference slope on the lattice.
    pub fn analytic(value: AnalyticValue, domain: AnalyticSdf, iso: f32, n: usize) -> Result<Self> {
        value.validate()?;
        domain.validate()?;
        if n < 2 {
            return Err(Error::InvalidScene(
                "the sampling lattice needs at least 2 points".into(),
            ));
        }
        let (c, r) = domain.bounding_sphere();
        let (lo, hi) = domain.bounds();
        let h = (hi - lo) / (n - 1) as f32;
        let at = |i: usize, j: usize, k: usize| lo + h * Vec3::new(i as f32, j as f32, k as f32);
        let (mut vmin, mut vmax) = (f32::INFINITY, f32::NEG_INFINITY);
        let slope = lattice_slope(
            n,
            at,
            h,
            |p| domain.eval(p),
            |p| value.eval(p),
            |v| {
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            },
        );
        if vmin > vmax {
            return Err(Error::InvalidScene(
                "the domain contains no lattice point".into(),
            ));
        }
        let grad = value.gradient_bound(lo, hi).unwrap_or(slope);
        let norm = Normalisation {
            centre: c.to_array(),
            radius: r,
            vmin,
            vmax,
        };
        let scene = Self {
            lipschitz: grad * norm.slope_scale(),
            step_delta: h.min_element() / r,
            bricks: None,
            value: ValueField::Analytic(value),
            domain: DomainSdf::Analytic(domain),
            norm,
            iso,
        };
        scene.validate()?;
        Ok(scene)
    }

    /// The same scene with `per_axis³` local Lipschitz bricks ([`LipschitzBricks`]) whose bounds
    /// are the analytic value field's closed-form gradient bound over each brick's box cut to the
    /// domain's bounding box: certified bounds where a hit can be, for analytic scenes and the
    /// tests of the renderers. An error for a network or a field without a closed-form bound.
    pub fn with_analytic_bricks(mut self, per_axis: u32) -> Result<Self> {
        let ValueField::Analytic(value) = &self.value else {
            return Err(Error::InvalidScene(
                "closed-form brick bounds need an analytic value field".into(),
            ));
        };
        let n = per_axis.max(1) as usize;
        let side = 2.0 / n as f32;
        // Only slopes inside the domain matter (a hit needs inside samples), so each brick's
        // box is cut to the domain's bounding box; a brick outside it bounds nothing (0).
        let (dlo, dhi) = match &self.domain {
            DomainSdf::Analytic(d) => d.bounds(),
            DomainSdf::Net(_) => (Vec3::splat(f32::NEG_INFINITY), Vec3::splat(f32::INFINITY)),
        };
        let mut bounds = Vec::with_capacity(n * n * n);
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let lo = Vec3::new(i as f32, j as f32, k as f32) * side - Vec3::ONE;
                    let hi = lo + Vec3::splat(side);
                    let (lo, hi) = (
                        self.norm.to_world(lo).max(dlo),
                        self.norm.to_world(hi).min(dhi),
                    );
                    if lo.cmpgt(hi).any() {
                        bounds.push(0.0);
                        continue;
                    }
                    let grad = value.gradient_bound(lo, hi).ok_or_else(|| {
                        Error::InvalidScene(
                            "the value field has no closed-form gradient bound".into(),
                        )
                    })?;
                    bounds.push(grad * self.norm.slope_scale());
                }
            }
        }
        self.bricks = Some(LipschitzBricks::new(per_axis, bounds)?);
        Ok(self)
    }

    /// The same scene at another isovalue (data units).
    pub fn with_iso(mut self, iso: f32) -> Self {
        self.iso = iso;
        self
    }

    /// The isovalue in normalised units.
    pub fn iso_normalised(&self) -> f32 {
        self.norm.value(self.iso)
    }

    /// Whether the isovalue lies inside the data's value range; outside it every ray misses.
    pub fn iso_in_range(&self) -> bool {
        self.iso >= self.norm.vmin && self.iso <= self.norm.vmax
    }

    /// Checks every number a backend will divide by or step with.
    pub fn validate(&self) -> Result<()> {
        self.norm.validate()?;
        if !self.iso.is_finite() {
            return Err(Error::InvalidScene(format!(
                "isovalue {} is not finite",
                self.iso
            )));
        }
        if !self.lipschitz.is_finite() || self.lipschitz < 0.0 {
            return Err(Error::InvalidScene(format!(
                "Lipschitz bound {} must be finite and ≥ 0",
                self.lipschitz
            )));
        }
        if !self.step_delta.is_finite() || self.step_delta <= 0.0 || self.step_delta > 2.0 {
            return Err(Error::InvalidScene(format!(
                "marching step δ = {} must lie in (0, 2] (normalised units)",
                self.step_delta
            )));
        }
        // A NaN weight would render a silently blank image: refuse it.
        fn finite_net<'a>(
            what: &str,
            mut layers: impl Iterator<Item = &'a crate::nets::Dense>,
        ) -> Result<()> {
            if layers.all(|l| l.weight.iter().chain(&l.bias).all(|w| w.is_finite())) {
                Ok(())
            } else {
                Err(Error::InvalidScene(format!(
                    "the {what} network has NaN or Inf weights"
                )))
            }
        }
        match &self.value {
            ValueField::Analytic(v) => v.validate()?,
            ValueField::Net(n) => {
                n.spec.validate()?;
                finite_net("value", n.layers())?;
            }
        }
        match &self.domain {
            DomainSdf::Analytic(d) => d.validate()?,
            DomainSdf::Net(n) => {
                n.spec.validate()?;
                finite_net("domain", n.layers())?;
            }
        }
        Ok(())
    }

    /// The sphere-tracing factor κ that is safe by default: 1 for an exact analytic SDF, 0.9 for a
    /// neural SDF, which is not exactly 1-Lipschitz.
    pub fn default_kappa(&self) -> f32 {
        match self.domain {
            DomainSdf::Analytic(_) => 1.0,
            DomainSdf::Net(_) => 0.9,
        }
    }

    /// Marching steps that always suffice for a baseline ray through the unit sphere, plus room
    /// for the sphere-traced steps: `⌈2/δ⌉ + 256`.
    pub fn default_max_steps(&self) -> u32 {
        (2.0 / self.step_delta).ceil().min(1.0e6) as u32 + 256
    }

    /// The normalised value at a normalised point (one query).
    pub fn value_at(&self, p: Vec3) -> f32 {
        match &self.value {
            ValueField::Analytic(f) => self.norm.value(f.eval(self.norm.to_world(p))),
            ValueField::Net(n) => n.eval(p.to_array()),
        }
    }

    /// The normalised signed distance at a normalised point (one query).
    pub fn sdf_at(&self, p: Vec3) -> f32 {
        match &self.domain {
            DomainSdf::Analytic(f) => f.eval(self.norm.to_world(p)) / self.norm.radius,
            DomainSdf::Net(n) => n.eval(p.to_array()),
        }
    }

    /// Normalised values at many normalised points; allocates nothing.
    pub fn values(&self, points: &[[f32; 3]], out: &mut [f32], scratch: &mut QueryScratch) {
        match &self.value {
            ValueField::Analytic(_) => {
                for (o, p) in out.iter_mut().zip(points) {
                    *o = self.value_at(Vec3::from(*p));
                }
            }
            ValueField::Net(n) => n.eval_batch(points, out, &mut scratch.net),
        }
    }

    /// Normalised signed distances at many normalised points; allocates nothing.
    pub fn sdfs(&self, points: &[[f32; 3]], out: &mut [f32], scratch: &mut QueryScratch) {
        match &self.domain {
            DomainSdf::Analytic(f) => {
                // `sdf_at` a point, bit for bit, with the shape's dispatch out of the loop.
                f.eval_each(points, |p| self.norm.to_world(Vec3::from(p)), out);
                for o in out.iter_mut().take(points.len()) {
                    *o /= self.norm.radius;
                }
            }
            DomainSdf::Net(n) => n.eval_batch(points, out, &mut scratch.net),
        }
    }

    /// FLOPs of one value query and one SDF query (0 for analytic stand-ins, which are counted in
    /// queries, not FLOPs).
    pub fn flops_per_query(&self) -> (u64, u64) {
        let v = match &self.value {
            ValueField::Net(n) => n.spec.flops_per_query(),
            ValueField::Analytic(_) => 0,
        };
        let d = match &self.domain {
            DomainSdf::Net(n) => n.spec.flops_per_query(),
            DomainSdf::Analytic(_) => 0,
        };
        (v, d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangle_scene_is_normalised() {
        let s = Scene::tangle();
        s.validate().unwrap();
        assert!((s.norm.radius - 3f32.sqrt()).abs() < 1e-6);
        assert!((s.lipschitz - 16.0).abs() < 1e-3, "L = {}", s.lipschitz);
        assert!((s.iso_normalised() - (2.0 * 0.35 / 0.75 - 1.0)).abs() < 1e-6);
        // The cube's corner sits on the unit sphere.
        let corner = Vec3::splat(1.0 / 3f32.sqrt());
        assert!(s.sdf_at(corner).abs() < 1e-6);
        assert!(s.sdf_at(Vec3::ZERO) < 0.0);
        assert!((s.value_at(Vec3::ZERO) - 1.0).abs() < 1e-6);
        assert!(s.iso_in_range());
        assert!(!s.clone().with_iso(0.5).iso_in_range());
    }

    #[test]
    fn analytic_scene_estimates_range_and_slope() {
        let s = Scene::analytic(
            AnalyticValue::Radial { centre: [0.0; 3] },
            AnalyticSdf::Sphere {
                centre: [0.0; 3],
                radius: 2.0,
            },
            1.0,
            33,
        )
        .unwrap();
        assert!((s.norm.radius - 2.0).abs() < 1e-6);
        assert!(s.norm.vmin < 0.2 && s.norm.vmax > 1.9 && s.norm.vmax <= 2.0);
        // |∇f| = 1 in world units → r · 2 / range in normalised units.
        assert!((s.lipschitz - 2.0 * 2.0 / (s.norm.vmax - s.norm.vmin)).abs() < 1e-5);
    }

    #[test]
    fn constant_field_has_zero_lipschitz_and_no_division_by_zero() {
        let s = Scene::analytic(
            AnalyticValue::Constant { value: 3.0 },
            AnalyticSdf::unit_cube(),
            0.0,
            5,
        )
        .unwrap();
        assert_eq!(s.lipschitz, 0.0);
        assert_eq!(s.value_at(Vec3::ZERO), 0.0);
        assert_eq!(s.iso_normalised(), -3.0);
        assert!(!s.iso_in_range());
    }

    #[test]
    fn batch_queries_match_single_queries() {
        let s = Scene::tangle();
        let pts = [[0.1f32, 0.2, 0.3], [0.5, -0.5, 0.0], [0.9, 0.9, 0.9]];
        let mut out = [0.0; 3];
        let mut scratch = QueryScratch::new(&s);
        s.values(&pts, &mut out, &mut scratch);
        for (p, o) in pts.iter().zip(out) {
            assert_eq!(o, s.value_at(Vec3::from(*p)));
        }
        s.sdfs(&pts, &mut out, &mut scratch);
        assert!(out[2] > 0.0 && out[0] < 0.0);
    }

    #[test]
    fn bad_scenes_are_rejected() {
        let mut s = Scene::tangle();
        s.step_delta = 0.0;
        assert!(s.validate().is_err());
        let mut s = Scene::tangle();
        s.lipschitz = f32::NAN;
        assert!(s.validate().is_err());
        let mut net = crate::ValueNet::init(
            crate::ValueNetSpec {
                fourier: 0,
                width: 4,
                blocks: 1,
                omega0: 30.0,
            },
            1,
        )
        .unwrap();
        net.blocks[0].a.weight[3] = f32::NAN;
        let mut s = Scene::tangle();
        s.value = ValueField::Net(net);
        assert!(s.validate().unwrap_err().to_string().contains("NaN"));
        assert!(
            Scene::analytic(
                AnalyticValue::Tangle,
                AnalyticSdf::Sphere {
                    centre: [0.0; 3],
                    radius: 0.0
                },
                0.0,
                4
            )
            .is_err()
        );
    }
}
