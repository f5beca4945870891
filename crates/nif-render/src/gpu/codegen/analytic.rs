//! Analytic fields and SDF trees as generated code, and the normalisation both roles share:
//! ports of `Normalisation`, `AnalyticValue::value` and `AnalyticSdf::distance`, evaluated in
//! world units (`c + p·r`) and normalised as `Scene::value_at` / `Scene::sdf_at` do.
//!
//! Each shape's numbers lie in the parameter buffer in the order [`SdfShape::params`] and
//! [`value_params`] write them; the emitters below read them at the same offsets.

use std::fmt::{self, Write as _};

use nif_core::fields::{AnalyticSdf, AnalyticValue};

use super::dialect::Ty;
use super::layer::Gen;
use super::{NORM_CENTRE, NORM_RADIUS, NORM_RANGE, NORM_VMIN, SdfShape, ValueShape};

/// Numbers of an analytic value field in the parameter buffer (`None` for a network).
pub(super) fn value_param_count(shape: &ValueShape) -> Option<usize> {
    match shape {
        ValueShape::Tangle => Some(0),
        ValueShape::Constant => Some(1),
        ValueShape::Radial => Some(3),
        ValueShape::Gaussian => Some(5),
        ValueShape::Net { .. } => None,
    }
}

/// Appends the numbers of an analytic value field: the constant; the centre; centre, σ and
/// amplitude.
pub(super) fn value_params(field: &AnalyticValue, out: &mut Vec<f32>) {
    match field {
        AnalyticValue::Tangle => {}
        AnalyticValue::Constant { value } => out.push(*value),
        AnalyticValue::Radial { centre } => out.extend_from_slice(centre),
        AnalyticValue::Gaussian {
            centre,
            sigma,
            amplitude,
        } => {
            out.extend_from_slice(centre);
            out.extend_from_slice(&[*sigma, *amplitude]);
        }
    }
}

impl SdfShape {
    /// The shape of an SDF tree.
    pub(super) fn of(sdf: &AnalyticSdf) -> Self {
        let pair =
            |a: &AnalyticSdf, b: &AnalyticSdf| (Box::new(Self::of(a)), Box::new(Self::of(b)));
        match sdf {
            AnalyticSdf::Sphere { .. } => Self::Sphere,
            AnalyticSdf::Box { .. } => Self::Box,
            AnalyticSdf::Torus { .. } => Self::Torus,
            AnalyticSdf::Cylinder { axis, .. } => Self::Cylinder(*axis),
            AnalyticSdf::OrientedBox { .. } => Self::OrientedBox,
            AnalyticSdf::OrientedCylinder { .. } => Self::OrientedCylinder,
            AnalyticSdf::Union { a, b } => {
                let (a, b) = pair(a, b);
                Self::Union(a, b)
            }
            AnalyticSdf::Intersection { a, b } => {
                let (a, b) = pair(a, b);
                Self::Intersection(a, b)
            }
            AnalyticSdf::Difference { a, b } => {
                let (a, b) = pair(a, b);
                Self::Difference(a, b)
            }
        }
    }

    /// Appends the tree's numbers, depth first: sphere centre and radius, box centre and half
    /// extents, torus centre, major and minor radius, cylinder centre, radius and half length (its
    /// axis is in the shape), oriented box centre, axes (row by row) and half extents, oriented
    /// cylinder centre, axis, radius and half length.
    pub(super) fn params(sdf: &AnalyticSdf, out: &mut Vec<f32>) {
        match sdf {
            AnalyticSdf::Sphere { centre, radius } => {
                out.extend_from_slice(centre);
                out.push(*radius);
            }
            AnalyticSdf::Box {
                centre,
                half_extents,
            } => {
                out.extend_from_slice(centre);
                out.extend_from_slice(half_extents);
            }
            AnalyticSdf::Torus {
                centre,
                major,
                minor,
            } => {
                out.extend_from_slice(centre);
                out.extend_from_slice(&[*major, *minor]);
            }
            AnalyticSdf::Cylinder {
                centre,
                radius,
                half_length,
                ..
            } => {
                out.extend_from_slice(centre);
                out.extend_from_slice(&[*radius, *half_length]);
            }
            AnalyticSdf::OrientedCylinder {
                centre,
                axis,
                radius,
                half_length,
            } => {
                out.extend_from_slice(centre);
                out.extend_from_slice(axis);
                out.extend_from_slice(&[*radius, *half_length]);
            }
            AnalyticSdf::OrientedBox {
                centre,
                axes,
                half_extents,
            } => {
                out.extend_from_slice(centre);
                axes.iter().for_each(|a| out.extend_from_slice(a));
                out.extend_from_slice(half_extents);
            }
            AnalyticSdf::Union { a, b }
            | AnalyticSdf::Intersection { a, b }
            | AnalyticSdf::Difference { a, b } => {
                Self::params(a, out);
                Self::params(b, out);
            }
        }
    }

    /// Numbers of the tree in the parameter buffer.
    pub(super) fn param_count(&self) -> usize {
        match self {
            Self::Sphere => 4,
            Self::Box => 6,
            Self::Torus | Self::Cylinder(_) => 5,
            Self::OrientedBox => 15,
            Self::OrientedCylinder => 8,
            Self::Union(a, b) | Self::Intersection(a, b) | Self::Difference(a, b) => {
                a.param_count() + b.param_count()
            }
        }
    }

    /// `union(sphere, box)`, …: the tree in a shape's name.
    pub(super) fn fmt_tree(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut op = |name: &str, a: &Self, b: &Self| {
            write!(f, "{name}(")?;
            a.fmt_tree(f)?;
            write!(f, ", ")?;
            b.fmt_tree(f)?;
            write!(f, ")")
        };
        match self {
            Self::Sphere => write!(f, "sphere"),
            Self::Box => write!(f, "box"),
            Self::Torus => write!(f, "torus"),
            Self::Cylinder(axis) => write!(f, "cylinder_{}", axis_name(*axis)),
            Self::OrientedBox => write!(f, "oriented_box"),
            Self::OrientedCylinder => write!(f, "oriented_cylinder"),
            Self::Union(a, b) => op("union", a, b),
            Self::Intersection(a, b) => op("intersection", a, b),
            Self::Difference(a, b) => op("difference", a, b),
        }
    }
}

impl Gen<'_> {
    /// `vec3(w(k), w(k + 1), w(k + 2))`.
    fn vec3_at(&self, k: usize) -> String {
        let d = self.d;
        d.vec3(&[&d.weight_at(k), &d.weight_at(k + 1), &d.weight_at(k + 2)])
    }

    /// `c + p·r` and `Normalisation::value`.
    pub(super) fn normalisation(&mut self) {
        let d = self.d;
        let (vmin, range) = (d.weight_at(NORM_VMIN), d.weight_at(NORM_RANGE));
        let _ = writeln!(
            self.src,
            "// `Normalisation::to_world`: c + p·r.\n{}\n    return {} + p * {};\n}}\n\n\
             // `Normalisation::value`: 2 (v − vmin)/(vmax − vmin) − 1, or v − vmin for a constant field.\n\
             {}\n    {}\n    {}\n        return {} * (v - {vmin}) / range - {};\n    }}\n    \
             return v - {vmin};\n}}\n",
            d.fn_open("to_world", &[("p", Ty::Vec3)], Ty::Vec3),
            self.vec3_at(NORM_CENTRE),
            d.weight_at(NORM_RADIUS),
            d.fn_open("normalise_value", &[("v", Ty::F32)], Ty::F32),
            d.let_("range", &range),
            d.if_open(&format!("range > {}", d.float("0.0"))),
            d.float("2.0"),
            d.float("1.0"),
        );
    }

    /// `Scene::value_at` for an analytic field whose numbers start at `k`: `normalise(f(c + p·r))`.
    pub(super) fn analytic_value(&mut self, shape: &ValueShape, k: usize) {
        let d = self.d;
        let body = match shape {
            ValueShape::Tangle => format!(
                "    {}\n    {}",
                d.let_("q", "x * x"),
                d.let_("v", "dot3(q, q) - q.x - q.y - q.z")
            ),
            ValueShape::Constant => format!("    {}", d.let_("v", &d.weight_at(k))),
            ValueShape::Radial => format!(
                "    {}",
                d.let_("v", &format!("length3(x - {})", self.vec3_at(k)))
            ),
            ValueShape::Gaussian => {
                let (s, a) = (d.weight_at(k + 3), d.weight_at(k + 4));
                format!(
                    "    {}\n    {}\n    {}",
                    d.let_("d", &format!("x - {}", self.vec3_at(k))),
                    d.let_("d2", "dot3(d, d)"),
                    d.let_(
                        "v",
                        &format!("{a} * exp(-d2 / ({} * {s} * {s}))", d.float("2.0"))
                    )
                )
            }
            ValueShape::Net { .. } => unreachable!("networks are not analytic"),
        };
        let _ = writeln!(
            self.src,
            "// `Scene::value_at` of an analytic field.\n{}\n    {}\n{body}\n    \
             return normalise_value(v);\n}}\n",
            d.fn_open("scene_value", &[("p", Ty::Vec3)], Ty::F32),
            d.let_("x", "to_world(p)"),
        );
    }

    /// `Scene::sdf_at` for an analytic SDF tree whose numbers start at `base`: `sdf(c + p·r) / r`.
    pub(super) fn analytic_sdf(&mut self, tree: &SdfShape, base: usize) {
        let d = self.d;
        let mut body = String::new();
        let mut next = base;
        let mut names = 0;
        let top = self.sdf_node(tree, &mut next, &mut names, &mut body);
        let _ = writeln!(
            self.src,
            "// `Scene::sdf_at` of an analytic SDF.\n{}\n    {}\n{body}    \
             return {top} / {};\n}}\n",
            d.fn_open("scene_sdf", &[("p", Ty::Vec3)], Ty::F32),
            d.let_("x", "to_world(p)"),
            d.weight_at(NORM_RADIUS),
        );
    }

    /// Emits `let`s for one node of the tree, depth first, returning the name of its distance.
    fn sdf_node(
        &self,
        node: &SdfShape,
        next: &mut usize,
        names: &mut usize,
        body: &mut String,
    ) -> String {
        let d = self.d;
        let k = *next;
        let n = *names;
        let name = format!("s{n}");
        *names += 1;
        match node {
            SdfShape::Sphere => {
                *next += node.param_count();
                let _ = writeln!(
                    body,
                    "    {}",
                    d.let_(
                        &name,
                        &format!("length3(x - {}) - {}", self.vec3_at(k), d.weight_at(k + 3))
                    )
                );
            }
            SdfShape::Box | SdfShape::OrientedBox => {
                *next += node.param_count();
                let q = format!("q{n}");
                // The point in the box's frame: itself, or its dot with each of the axes.
                let (local, h) = if *node == SdfShape::Box {
                    (format!("x - {}", self.vec3_at(k)), k + 3)
                } else {
                    let dn = format!("d{n}");
                    let _ = writeln!(
                        body,
                        "    {}",
                        d.let_(&dn, &format!("x - {}", self.vec3_at(k)))
                    );
                    let dots = [3, 6, 9].map(|a| format!("dot3({dn}, {})", self.vec3_at(k + a)));
                    (d.vec3(&[&dots[0], &dots[1], &dots[2]]), k + 12)
                };
                let _ = writeln!(
                    body,
                    "    {}\n    {}",
                    d.let_(&q, &format!("abs({local}) - {}", self.vec3_at(h))),
                    d.let_(
                        &name,
                        &format!(
                            "length3(max({q}, {})) + min(max_element3({q}), {})",
                            d.vec3(&[&d.float("0.0")]),
                            d.float("0.0")
                        )
                    )
                );
            }
            SdfShape::Torus => {
                *next += node.param_count();
                let (dn, ring) = (format!("d{n}"), format!("ring{n}"));
                let _ = writeln!(
                    body,
                    "    {}\n    {}\n    {}",
                    d.let_(&dn, &format!("x - {}", self.vec3_at(k))),
                    d.let_(
                        &ring,
                        &format!(
                            "sqrt({dn}.x * {dn}.x + {dn}.z * {dn}.z) - {}",
                            d.weight_at(k + 3)
                        )
                    ),
                    d.let_(
                        &name,
                        &format!(
                            "sqrt({ring} * {ring} + {dn}.y * {dn}.y) - {}",
                            d.weight_at(k + 4)
                        )
                    )
                );
            }
            SdfShape::Cylinder(_) | SdfShape::OrientedCylinder => {
                *next += node.param_count();
                let (dn, rad, ax) = (format!("d{n}"), format!("rad{n}"), format!("ax{n}"));
                let zero = d.float("0.0");
                let _ = writeln!(
                    body,
                    "    {}",
                    d.let_(&dn, &format!("x - {}", self.vec3_at(k)))
                );
                // The coordinate along the axis, the distance from it, and the numbers' offset
                // past the centre (and the axis).
                let (t, radial, at) = match node {
                    SdfShape::Cylinder(axis) => {
                        let a = usize::from(*axis).min(2);
                        let c = |i: usize| ["x", "y", "z"][i];
                        let (u, v) = (c((a + 1) % 3), c((a + 2) % 3));
                        let radial = format!("sqrt({dn}.{u} * {dn}.{u} + {dn}.{v} * {dn}.{v})");
                        (format!("{dn}.{}", c(a)), radial, k + 3)
                    }
                    _ => {
                        let t = format!("t{n}");
                        let _ = writeln!(
                            body,
                            "    {}",
                            d.let_(&t, &format!("dot3({dn}, {})", self.vec3_at(k + 3)))
                        );
                        // As `AnalyticSdf::eval`: the length of the offset across the axis.
                        let radial = format!("length3({dn} - {} * {t})", self.vec3_at(k + 3));
                        (t, radial, k + 6)
                    }
                };
                let _ = writeln!(
                    body,
                    "    {}\n    {}\n    {}",
                    d.let_(&rad, &format!("{radial} - {}", d.weight_at(at))),
                    // `max(t, −t)`: the prelude's `abs` is on 3-vectors only (a scalar `abs`
                    // would be C's `int abs(int)` in the CUDA build).
                    d.let_(&ax, &format!("max({t}, -{t}) - {}", d.weight_at(at + 1))),
                    d.let_(
                        &name,
                        &format!(
                            "min(max({rad}, {ax}), {zero}) + sqrt(max({rad}, {zero}) * \
                             max({rad}, {zero}) + max({ax}, {zero}) * max({ax}, {zero}))"
                        )
                    )
                );
            }
            SdfShape::Union(a, b) | SdfShape::Intersection(a, b) | SdfShape::Difference(a, b) => {
                let a = self.sdf_node(a, next, names, body);
                let b = self.sdf_node(b, next, names, body);
                let expr = match node {
                    SdfShape::Union(..) => format!("min({a}, {b})"),
                    SdfShape::Intersection(..) => format!("max({a}, {b})"),
                    _ => format!("max({a}, -{b})"),
                };
                let _ = writeln!(body, "    {}", d.let_(&name, &expr));
            }
        }
        name
    }
}

/// `x`, `y` or `z`: the name of a coordinate axis in a shape's name.
fn axis_name(axis: u8) -> &'static str {
    ["x", "y", "z"][usize::from(axis).min(2)]
}
