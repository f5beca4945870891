//! Analytic stand-ins for both networks, in **world** coordinates: value fields (the tangle-cube
//! and a few test fields) and exact signed distance functions (sphere, box, torus, cylinders,
//! oriented box) with union, intersection and difference, so test scenes such as a thin shell can
//! be built. A [`crate::Scene`] maps them into normalised space once.
//!
//! Every SDF here is 1-Lipschitz and never overestimates the distance (union is exact outside;
//! intersection and difference are lower bounds), so sphere tracing with κ = 1 is safe on them.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// An analytic value field `f(x)` in world coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AnalyticValue {
    /// The tangle-cube `x⁴ + y⁴ + z⁴ − (x² + y² + z²)`; on [−1, 1]³ its range is [−¾, 0] and
    /// its gradient norm at most 2√3.
    Tangle,
    /// A constant field: L = 0, no isosurface except the degenerate one.
    Constant {
        /// The value everywhere.
        value: f32,
    },
    /// Distance from a centre, `|x − c|`: spherical isosurfaces, gradient norm exactly 1.
    Radial {
        /// The centre.
        centre: [f32; 3],
    },
    /// A Gaussian bump `a · exp(−|x − c|² / (2σ²))`: a thin feature when σ is small.
    Gaussian {
        /// The centre.
        centre: [f32; 3],
        /// The width σ.
        sigma: f32,
        /// The peak value a.
        amplitude: f32,
    },
}

impl AnalyticValue {
    /// The field at a world point.
    #[inline]
    pub fn eval(&self, p: Vec3) -> f32 {
        match self {
            Self::Tangle => {
                let q = p * p;
                q.dot(q) - q.x - q.y - q.z
            }
            Self::Constant { value } => *value,
            Self::Radial { centre } => (p - Vec3::from(*centre)).length(),
            Self::Gaussian {
                centre,
                sigma,
                amplitude,
            } => {
                let d2 = (p - Vec3::from(*centre)).length_squared();
                amplitude * (-d2 / (2.0 * sigma * sigma)).exp()
            }
        }
    }

    /// A bound on `|∇f|` over the axis-aligned box `[lo, hi]`, when one is known in closed form.
    pub fn gradient_bound(&self, lo: Vec3, hi: Vec3) -> Option<f32> {
        match self {
            Self::Tangle => {
                // |∂f/∂x| = |4x³ − 2x| on [−a, a] peaks at the end x = a or at the interior
                // extremum x = 1/√6 (where 12x² = 2) when that lies inside.
                let per_axis = |a: f32| {
                    let d = |x: f32| (4.0 * x * x * x - 2.0 * x).abs();
                    let c = (1.0f32 / 6.0).sqrt();
                    if a >= c { d(a).max(d(c)) } else { d(a) }
                };
                let a = lo.abs().max(hi.abs());
                Some(Vec3::new(per_axis(a.x), per_axis(a.y), per_axis(a.z)).length())
            }
            Self::Constant { .. } => Some(0.0),
            Self::Radial { .. } => Some(1.0),
            Self::Gaussian {
                centre,
                sigma,
                amplitude,
            } => {
                // |∇(a·exp(−d²/2σ²))| = |a|·g(d)/σ² with g(d) = d·exp(−d²/2σ²), which rises to
                // its peak at d = σ (|a|/σ · e^{−½}) and falls after it; over the box, d ranges
                // from the nearest to the farthest point of the box from the centre.
                let c = Vec3::from(*centre);
                let near = (c.clamp(lo, hi) - c).length();
                let far = (c - lo).abs().max((hi - c).abs()).length();
                let far = far.max(near);
                if (near..=far).contains(sigma) {
                    return Some(amplitude.abs() / sigma * (-0.5f32).exp());
                }
                let d = sigma.clamp(near, far);
                let g = d * (-d * d / (2.0 * sigma * sigma)).exp();
                // Rounded up a little: the bound must not fall below the true maximum.
                Some(amplitude.abs() * g / (sigma * sigma) * (1.0 + 1e-5))
            }
        }
    }

    /// Checks the parameters are finite and meaningful.
    pub fn validate(&self) -> Result<()> {
        let ok = match self {
            Self::Tangle => true,
            Self::Constant { value } => value.is_finite(),
            Self::Radial { centre } => centre.iter().all(|c| c.is_finite()),
            Self::Gaussian {
                centre,
                sigma,
                amplitude,
            } => centre.iter().all(|c| c.is_finite()) && *sigma > 0.0 && amplitude.is_finite(),
        };
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidScene(format!("bad analytic field {self:?}")))
        }
    }
}

/// A capped cylinder's distance from the distances `rad` to its side and `ax` to its caps' planes.
fn capped(rad: f32, ax: f32) -> f32 {
    rad.max(ax).min(0.0) + (rad.max(0.0).powi(2) + ax.max(0.0).powi(2)).sqrt()
}

/// A ball's distance at offset `d` from its centre, with radius `r`.
#[inline(always)]
fn sphere_sdf(d: Vec3, r: f32) -> f32 {
    d.length() - r
}

/// A box's distance at offset `d` from its centre, with half extents `h`.
#[inline(always)]
fn box_sdf(d: Vec3, h: Vec3) -> f32 {
    let q = d.abs() - h;
    q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
}

/// An analytic signed distance function in world coordinates (negative inside).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AnalyticSdf {
    /// A ball.
    Sphere {
        /// Its centre.
        centre: [f32; 3],
        /// Its radius.
        radius: f32,
    },
    /// An axis-aligned box.
    Box {
        /// Its centre.
        centre: [f32; 3],
        /// Half its size along each axis.
        half_extents: [f32; 3],
    },
    /// A torus around the y axis through `centre`.
    Torus {
        /// Its centre.
        centre: [f32; 3],
        /// Distance from the centre to the tube's centre line.
        major: f32,
        /// The tube's radius.
        minor: f32,
    },
    /// A capped cylinder whose axis runs along a coordinate axis through `centre`.
    Cylinder {
        /// The centre of its axis.
        centre: [f32; 3],
        /// The coordinate axis it runs along: 0 = x, 1 = y, 2 = z.
        axis: u8,
        /// Its radius.
        radius: f32,
        /// Half its length along the axis.
        half_length: f32,
    },
    /// A capped cylinder along any unit direction `axis` through `centre`. `--domain auto` fits
    /// one along each of a boundary's fitted box axes.
    OrientedCylinder {
        /// The centre of its axis.
        centre: [f32; 3],
        /// The direction of its axis, a unit vector.
        axis: [f32; 3],
        /// Its radius.
        radius: f32,
        /// Half its length along the axis.
        half_length: f32,
    },
    /// A box turned in space: its edges run along three orthonormal `axes` (rows) through
    /// `centre`. `--domain auto` fits one along a boundary's principal axes.
    OrientedBox {
        /// Its centre.
        centre: [f32; 3],
        /// Its edge directions, orthonormal, one a row.
        axes: [[f32; 3]; 3],
        /// Half its size along each of `axes`.
        half_extents: [f32; 3],
    },
    /// Inside either.
    Union {
        /// One operand.
        a: Box<AnalyticSdf>,
        /// The other.
        b: Box<AnalyticSdf>,
    },
    /// Inside both.
    Intersection {
        /// One operand.
        a: Box<AnalyticSdf>,
        /// The other.
        b: Box<AnalyticSdf>,
    },
    /// Inside `a` but not `b`.
    Difference {
        /// What is kept.
        a: Box<AnalyticSdf>,
        /// What is cut away.
        b: Box<AnalyticSdf>,
    },
}

impl AnalyticSdf {
    /// The cube [−1, 1]³, the tangle-cube's domain.
    pub fn unit_cube() -> Self {
        Self::Box {
            centre: [0.0; 3],
            half_extents: [1.0; 3],
        }
    }

    /// A spherical shell of outer radius `outer` and thickness `thickness`: a thin wall.
    pub fn shell(centre: [f32; 3], outer: f32, thickness: f32) -> Self {
        Self::Sphere {
            centre,
            radius: outer,
        }
        .difference(Self::Sphere {
            centre,
            radius: outer - thickness,
        })
    }

    /// `self ∪ other`.
    pub fn union(self, other: Self) -> Self {
        Self::Union {
            a: Box::new(self),
            b: Box::new(other),
        }
    }

    /// `self ∩ other`.
    pub fn intersection(self, other: Self) -> Self {
        Self::Intersection {
            a: Box::new(self),
            b: Box::new(other),
        }
    }

    /// `self \ other`.
    pub fn difference(self, other: Self) -> Self {
        Self::Difference {
            a: Box::new(self),
            b: Box::new(other),
        }
    }

    /// The signed distance at a world point.
    pub fn eval(&self, p: Vec3) -> f32 {
        match self {
            Self::Sphere { centre, radius } => sphere_sdf(p - Vec3::from(*centre), *radius),
            Self::Box {
                centre,
                half_extents,
            } => box_sdf(p - Vec3::from(*centre), Vec3::from(*half_extents)),
            Self::Torus {
                centre,
                major,
                minor,
            } => {
                let d = p - Vec3::from(*centre);
                let ring = (d.x * d.x + d.z * d.z).sqrt() - major;
                (ring * ring + d.y * d.y).sqrt() - minor
            }
            Self::Cylinder {
                centre,
                axis,
                radius,
                half_length,
            } => {
                let d = (p - Vec3::from(*centre)).to_array();
                let a = usize::from(*axis).min(2);
                let (u, v) = ((a + 1) % 3, (a + 2) % 3);
                let rad = (d[u] * d[u] + d[v] * d[v]).sqrt() - radius;
                let ax = d[a].abs() - half_length;
                capped(rad, ax)
            }
            Self::OrientedCylinder {
                centre,
                axis,
                radius,
                half_length,
            } => {
                let (d, a) = (p - Vec3::from(*centre), Vec3::from(*axis));
                let t = d.dot(a);
                // The distance from the axis as the length of the offset across it, not
                // √(|d|² − t²), which loses f32 digits near the axis of a thin cylinder.
                let rad = (d - a * t).length() - radius;
                let ax = t.abs() - half_length;
                capped(rad, ax)
            }
            Self::OrientedBox {
                centre,
                axes,
                half_extents,
            } => {
                let d = p - Vec3::from(*centre);
                let local = Vec3::from(axes.map(|a| d.dot(Vec3::from(a))));
                box_sdf(local, Vec3::from(*half_extents))
            }
            Self::Union { a, b } => a.eval(p).min(b.eval(p)),
            Self::Intersection { a, b } => a.eval(p).max(b.eval(p)),
            Self::Difference { a, b } => a.eval(p).max(-b.eval(p)),
        }
    }

    /// [`Self::eval`] at many points, `out[i] = self.eval(at(points[i]))` bit for bit. The box
    /// and the ball (the domains of grids and spheres) run as one loop with no dispatch a point;
    /// the other shapes call [`Self::eval`] a point.
    pub fn eval_each<F: Fn([f32; 3]) -> Vec3>(&self, points: &[[f32; 3]], at: F, out: &mut [f32]) {
        match self {
            Self::Sphere { centre, radius } => {
                let (c, r) = (Vec3::from(*centre), *radius);
                for (o, &p) in out.iter_mut().zip(points) {
                    *o = sphere_sdf(at(p) - c, r);
                }
            }
            Self::Box {
                centre,
                half_extents,
            } => {
                let (c, h) = (Vec3::from(*centre), Vec3::from(*half_extents));
                for (o, &p) in out.iter_mut().zip(points) {
                    *o = box_sdf(at(p) - c, h);
                }
            }
            _ => {
                for (o, &p) in out.iter_mut().zip(points) {
                    *o = self.eval(at(p));
                }
            }
        }
    }

    /// An axis-aligned box that contains the inside of the shape.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        match self {
            Self::Sphere { centre, radius } => {
                let c = Vec3::from(*centre);
                (c - Vec3::splat(*radius), c + Vec3::splat(*radius))
            }
            Self::Box {
                centre,
                half_extents,
            } => {
                let (c, h) = (Vec3::from(*centre), Vec3::from(*half_extents));
                (c - h, c + h)
            }
            Self::Torus {
                centre,
                major,
                minor,
            } => {
                let c = Vec3::from(*centre);
                let h = Vec3::new(major + minor, *minor, major + minor);
                (c - h, c + h)
            }
            Self::Cylinder {
                centre,
                axis,
                radius,
                half_length,
            } => {
                let mut h = [*radius; 3];
                h[usize::from(*axis).min(2)] = *half_length;
                let (c, h) = (Vec3::from(*centre), Vec3::from(h));
                (c - h, c + h)
            }
            Self::OrientedCylinder {
                centre,
                axis,
                radius,
                half_length,
            } => {
                // Along world axis j: the axis's reach and the rim's, r √(1 − aⱼ²).
                let h = Vec3::from(
                    axis.map(|a| half_length * a.abs() + radius * (1.0 - a * a).max(0.0).sqrt()),
                );
                let c = Vec3::from(*centre);
                (c - h, c + h)
            }
            Self::OrientedBox {
                centre,
                axes,
                half_extents,
            } => {
                // Along world axis j the box reaches Σᵢ |axesᵢⱼ| hᵢ from its centre.
                let h = Vec3::from(std::array::from_fn(|j| {
                    (0..3).map(|i| axes[i][j].abs() * half_extents[i]).sum()
                }));
                let c = Vec3::from(*centre);
                (c - h, c + h)
            }
            Self::Union { a, b } => {
                let ((a0, a1), (b0, b1)) = (a.bounds(), b.bounds());
                (a0.min(b0), a1.max(b1))
            }
            Self::Intersection { a, b } => {
                let ((a0, a1), (b0, b1)) = (a.bounds(), b.bounds());
                (a0.max(b0), a1.min(b1))
            }
            Self::Difference { a, .. } => a.bounds(),
        }
    }

    /// The smallest sphere (centre, radius) nif uses to normalise this shape: the sphere around
    /// its bounding box, exact for a box, a sphere and a torus.
    pub fn bounding_sphere(&self) -> (Vec3, f32) {
        if let Self::Sphere { centre, radius } = self {
            return (Vec3::from(*centre), *radius);
        }
        let (lo, hi) = self.bounds();
        ((lo + hi) * 0.5, (hi - lo).length() * 0.5)
    }

    /// Checks every parameter is finite and positive where it must be.
    pub fn validate(&self) -> Result<()> {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        let positive = |v: &[f32]| v.iter().all(|x| *x > 0.0 && x.is_finite());
        let ok = match self {
            Self::Sphere { centre, radius } => finite(centre) && *radius > 0.0,
            Self::Box {
                centre,
                half_extents,
            } => finite(centre) && positive(half_extents),
            Self::Torus {
                centre,
                major,
                minor,
            } => finite(centre) && *minor > 0.0 && *major > 0.0 && major.is_finite(),
            Self::Cylinder {
                centre,
                axis,
                radius,
                half_length,
            } => finite(centre) && *axis < 3 && positive(&[*radius, *half_length]),
            Self::OrientedCylinder {
                centre,
                axis,
                radius,
                half_length,
            } => {
                finite(centre)
                    && finite(axis)
                    && (Vec3::from(*axis).length() - 1.0).abs() < 1e-4
                    && positive(&[*radius, *half_length])
            }
            Self::OrientedBox {
                centre,
                axes,
                half_extents,
            } => {
                // Orthonormal to f32 rounding: the distance stays 1-Lipschitz to that tolerance.
                let orthonormal = (0..3).all(|i| {
                    (0..3).all(|j| {
                        let dot = Vec3::from(axes[i]).dot(Vec3::from(axes[j]));
                        (dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-4
                    })
                });
                finite(centre)
                    && axes.iter().all(|a| finite(a))
                    && orthonormal
                    && positive(half_extents)
            }
            Self::Union { a, b } | Self::Intersection { a, b } | Self::Difference { a, b } => {
                a.validate()?;
                b.validate()?;
                true
            }
        };
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidScene(format!("bad analytic SDF {self:?}")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangle_values_and_bound() {
        let t = AnalyticValue::Tangle;
        assert_eq!(t.eval(Vec3::ZERO), 0.0);
        assert!((t.eval(Vec3::splat(0.5f32.sqrt())) + 0.75).abs() < 1e-6);
        assert!((t.eval(Vec3::new(1.0, 1.0, 1.0))).abs() < 1e-6);
        let b = t
            .gradient_bound(Vec3::splat(-1.0), Vec3::splat(1.0))
            .unwrap();
        assert!((b - 2.0 * 3f32.sqrt()).abs() < 1e-5);
        // The bound holds on a grid of finite differences.
        let h = 1e-3;
        for i in 0..10 {
            let p = Vec3::new(-1.0 + 0.2 * i as f32, 0.3, -0.7);
            let g = Vec3::new(
                t.eval(p + Vec3::X * h) - t.eval(p - Vec3::X * h),
                t.eval(p + Vec3::Y * h) - t.eval(p - Vec3::Y * h),
                t.eval(p + Vec3::Z * h) - t.eval(p - Vec3::Z * h),
            ) / (2.0 * h);
            assert!(g.length() <= b + 1e-3);
        }
    }

    /// The Gaussian's bound over a box holds at sampled points of the box and is tighter than
    /// the global peak in a box far from the centre.
    #[test]
    fn gaussian_box_bounds_hold_and_shrink_with_distance() {
        let g = AnalyticValue::Gaussian {
            centre: [0.1, -0.2, 0.3],
            sigma: 0.2,
            amplitude: -2.0,
        };
        let peak = 2.0 / 0.2 * (-0.5f32).exp();
        let h = 1e-3;
        for (lo, hi) in [
            (Vec3::splat(-1.0), Vec3::splat(1.0)),
            (Vec3::new(0.5, 0.0, 0.0), Vec3::new(0.75, 0.25, 0.25)),
            (Vec3::new(0.12, -0.19, 0.31), Vec3::new(0.13, -0.18, 0.32)),
            (Vec3::new(-1.0, 0.6, -1.0), Vec3::new(-0.5, 1.0, -0.5)),
        ] {
            let b = g.gradient_bound(lo, hi).unwrap();
            assert!(b <= peak * (1.0 + 1e-5));
            for i in 0..500 {
                let p = lo + (hi - lo) * (crate::lipschitz::halton(i) + Vec3::ONE) * 0.5;
                let d = Vec3::new(
                    g.eval(p + Vec3::X * h) - g.eval(p - Vec3::X * h),
                    g.eval(p + Vec3::Y * h) - g.eval(p - Vec3::Y * h),
                    g.eval(p + Vec3::Z * h) - g.eval(p - Vec3::Z * h),
                ) / (2.0 * h);
                assert!(
                    d.length() <= b * 1.001 + 1e-4,
                    "{lo} {hi}: {} > {b}",
                    d.length()
                );
            }
        }
        let far = g
            .gradient_bound(Vec3::new(0.5, 0.0, 0.0), Vec3::new(0.75, 0.25, 0.25))
            .unwrap();
        assert!(far < 0.5 * peak, "{far} vs {peak}");
    }

    #[test]
    fn exact_sdfs() {
        let s = AnalyticSdf::Sphere {
            centre: [1.0, 0.0, 0.0],
            radius: 0.5,
        };
        assert!((s.eval(Vec3::new(3.0, 0.0, 0.0)) - 1.5).abs() < 1e-6);
        assert!((s.eval(Vec3::new(1.0, 0.0, 0.0)) + 0.5).abs() < 1e-6);
        let b = AnalyticSdf::unit_cube();
        assert!((b.eval(Vec3::new(2.0, 0.0, 0.0)) - 1.0).abs() < 1e-6);
        assert!((b.eval(Vec3::new(2.0, 2.0, 0.0)) - 2f32.sqrt()).abs() < 1e-6);
        assert!((b.eval(Vec3::new(0.5, 0.0, 0.0)) + 0.5).abs() < 1e-6);
        let t = AnalyticSdf::Torus {
            centre: [0.0; 3],
            major: 1.0,
            minor: 0.25,
        };
        assert!((t.eval(Vec3::new(1.0, 0.0, 0.0)) + 0.25).abs() < 1e-6);
        assert!((t.eval(Vec3::new(0.0, 0.0, 0.0)) - 0.75).abs() < 1e-6);
        assert!((t.eval(Vec3::new(0.0, 0.0, 2.0)) - 0.75).abs() < 1e-6);
        // A cylinder along z: radius 0.5, from z = −1 to 1, around (1, 0, 0).
        let c = AnalyticSdf::Cylinder {
            centre: [1.0, 0.0, 0.0],
            axis: 2,
            radius: 0.5,
            half_length: 1.0,
        };
        let at = |x: f32, y: f32, z: f32| c.eval(Vec3::new(x, y, z));
        assert!((at(1.0, 0.0, 0.0) + 0.5).abs() < 1e-6, "the axis");
        assert!((at(1.0, 0.0, 0.8) + 0.2).abs() < 1e-6, "nearer the cap");
        assert!((at(1.0, 2.0, 0.0) - 1.5).abs() < 1e-6, "beside the side");
        assert!((at(1.0, 0.0, 3.0) - 2.0).abs() < 1e-6, "beyond the cap");
        assert!(
            (at(1.0, 1.5, 2.0) - 2f32.sqrt()).abs() < 1e-6,
            "beyond the rim"
        );
        // Along another axis it is the same shape turned.
        let x = AnalyticSdf::Cylinder {
            centre: [1.0, 0.0, 0.0],
            axis: 0,
            radius: 0.5,
            half_length: 1.0,
        };
        assert!((x.eval(Vec3::new(4.0, 0.0, 0.0)) - 2.0).abs() < 1e-6);
        assert!((x.eval(Vec3::new(1.0, 0.0, 2.0)) - 1.5).abs() < 1e-6);
        assert_eq!(
            c.bounds(),
            (Vec3::new(0.5, -0.5, -1.0), Vec3::new(1.5, 0.5, 1.0))
        );
        assert!(c.validate().is_ok());
        let bad = AnalyticSdf::Cylinder {
            centre: [0.0; 3],
            axis: 3,
            radius: 0.5,
            half_length: 1.0,
        };
        assert!(bad.validate().is_err(), "an axis past z");
    }

    /// `turned` at `centre + Σᵢ localᵢ frameᵢ` is `upright` at `local`, at 500 points of
    /// [−2, 2]³.
    fn assert_same_when_turned(
        turned: &AnalyticSdf,
        upright: &AnalyticSdf,
        centre: [f32; 3],
        frame: [[f32; 3]; 3],
    ) {
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            rng = rng.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (rng >> 40) as f32 / (1u64 << 24) as f32 * 4.0 - 2.0
        };
        for _ in 0..500 {
            let local = Vec3::new(next(), next(), next());
            let world = Vec3::from(centre)
                + local.x * Vec3::from(frame[0])
                + local.y * Vec3::from(frame[1])
                + local.z * Vec3::from(frame[2]);
            let (a, b) = (turned.eval(world), upright.eval(local));
            assert!((a - b).abs() < 1e-5, "{local} {a} {b}");
        }
    }

    /// A box turned 30° about z is the axis-aligned box seen in turned coordinates.
    #[test]
    fn oriented_box() {
        let (s, c) = (0.5f32, 3f32.sqrt() / 2.0);
        let axes = [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]];
        let centre = [1.0, -0.5, 0.25];
        let half_extents = [0.8, 0.3, 0.5];
        let turned = AnalyticSdf::OrientedBox {
            centre,
            axes,
            half_extents,
        };
        let upright = AnalyticSdf::Box {
            centre: [0.0; 3],
            half_extents,
        };
        assert!(turned.validate().is_ok());
        assert_same_when_turned(&turned, &upright, centre, axes);
        // Its bounds hold its corners exactly.
        let (lo, hi) = turned.bounds();
        let hx = c * 0.8 + s * 0.3;
        assert!((hi.x - (1.0 + hx)).abs() < 1e-6 && (lo.x - (1.0 - hx)).abs() < 1e-6);
        assert!((hi.z - 0.75).abs() < 1e-6);
        let sheared = AnalyticSdf::OrientedBox {
            centre,
            axes: [[1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]],
            half_extents,
        };
        assert!(sheared.validate().is_err(), "axes that are not orthonormal");
    }

    /// A cylinder along a turned axis is the cylinder along z seen in turned coordinates.
    #[test]
    fn oriented_cylinder() {
        let (s, c) = 20f32.to_radians().sin_cos();
        // A frame whose third row is the turned axis.
        let frame = [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]];
        let centre = [0.3, 0.1, -0.2];
        let turned = AnalyticSdf::OrientedCylinder {
            centre,
            axis: frame[2],
            radius: 0.4,
            half_length: 0.7,
        };
        let upright = AnalyticSdf::Cylinder {
            centre: [0.0; 3],
            axis: 2,
            radius: 0.4,
            half_length: 0.7,
        };
        assert!(turned.validate().is_ok());
        assert_same_when_turned(&turned, &upright, centre, frame);
        let (lo, hi) = turned.bounds();
        let hx = 0.7 * s + 0.4 * c;
        assert!((hi.x - (0.3 + hx)).abs() < 1e-6 && (lo.x - (0.3 - hx)).abs() < 1e-6);
        assert!((hi.y - 0.5).abs() < 1e-6, "the rim along y");
        let long = AnalyticSdf::OrientedCylinder {
            centre,
            axis: [0.0, 0.0, 2.0],
            radius: 0.4,
            half_length: 0.7,
        };
        assert!(
            long.validate().is_err(),
            "an axis that is not a unit vector"
        );
        // A thin wire: a point on its axis far from its centre is inside by its radius.
        let axis = [0.6, 0.0, 0.8];
        let wire = AnalyticSdf::OrientedCylinder {
            centre: [0.0; 3],
            axis,
            radius: 1e-3,
            half_length: 10.0,
        };
        let on_axis = Vec3::from(axis) * 9.0;
        assert!(
            (wire.eval(on_axis) + 1e-3).abs() < 1e-4,
            "{}",
            wire.eval(on_axis)
        );
    }

    #[test]
    fn boolean_operations() {
        let shell = AnalyticSdf::shell([0.0; 3], 1.0, 0.1);
        assert!(shell.eval(Vec3::new(0.95, 0.0, 0.0)) < 0.0);
        assert!(shell.eval(Vec3::new(0.5, 0.0, 0.0)) > 0.0);
        assert!(shell.eval(Vec3::new(1.5, 0.0, 0.0)) > 0.0);
        let a = AnalyticSdf::Sphere {
            centre: [-0.5, 0.0, 0.0],
            radius: 0.6,
        };
        let b = AnalyticSdf::Sphere {
            centre: [0.5, 0.0, 0.0],
            radius: 0.6,
        };
        let u = a.clone().union(b.clone());
        let i = a.intersection(b);
        assert!(u.eval(Vec3::new(-0.9, 0.0, 0.0)) < 0.0 && i.eval(Vec3::new(-0.9, 0.0, 0.0)) > 0.0);
        assert!(i.eval(Vec3::ZERO) < 0.0);
        let (lo, hi) = u.bounds();
        assert_eq!((lo.x, hi.x), (-1.1, 1.1));
    }

    /// The batch path is the point path, bit for bit, for the shapes it runs in one loop and for
    /// those it hands to `eval`, through a map from the batch's points.
    #[test]
    fn eval_each_is_eval_at_every_point() {
        let shapes = [
            AnalyticSdf::Sphere {
                centre: [0.1, -0.2, 0.3],
                radius: 0.7,
            },
            AnalyticSdf::Box {
                centre: [0.2, 0.0, -0.1],
                half_extents: [0.5, 0.25, 0.8],
            },
            AnalyticSdf::Torus {
                centre: [0.0; 3],
                major: 0.6,
                minor: 0.2,
            },
            AnalyticSdf::shell([0.0, 0.1, 0.0], 0.9, 0.1),
        ];
        let points: Vec<[f32; 3]> = (0..500)
            .map(|i| {
                let a = i as f32 * 0.731;
                [a.sin() * 1.3, (a * 1.7).cos(), (a * 0.37).sin() * 0.9]
            })
            .collect();
        let at = |p: [f32; 3]| Vec3::new(0.5, -1.0, 2.0) + Vec3::from(p) * 1.7;
        for shape in &shapes {
            let mut out = vec![f32::NAN; points.len()];
            shape.eval_each(&points, at, &mut out);
            for (p, o) in points.iter().zip(&out) {
                assert_eq!(
                    o.to_bits(),
                    shape.eval(at(*p)).to_bits(),
                    "{shape:?} at {p:?}"
                );
            }
        }
    }

    #[test]
    fn bounding_sphere_of_the_cube() {
        let (c, r) = AnalyticSdf::unit_cube().bounding_sphere();
        assert_eq!(c, Vec3::ZERO);
        assert!((r - 3f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn serde_round_trip() {
        let s = AnalyticSdf::shell([0.0, 1.0, 0.0], 1.0, 0.05);
        let j = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<AnalyticSdf>(&j).unwrap(), s);
        // The fitted shapes, as `--domain auto` writes them into a file's scene.
        let fitted = AnalyticSdf::OrientedBox {
            centre: [0.1, 0.2, 0.3],
            axes: [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            half_extents: [0.5, 0.25, 0.125],
        }
        .union(AnalyticSdf::OrientedCylinder {
            centre: [0.0; 3],
            axis: [0.6, 0.0, 0.8],
            radius: 0.2,
            half_length: 0.9,
        });
        let j = serde_json::to_string(&fitted).unwrap();
        assert!(j.contains("\"kind\":\"oriented_box\"") && j.contains("oriented_cylinder"));
        assert_eq!(serde_json::from_str::<AnalyticSdf>(&j).unwrap(), fitted);
        assert!(
            AnalyticSdf::Sphere {
                centre: [0.0; 3],
                radius: -1.0
            }
            .validate()
            .is_err()
        );
    }
}
