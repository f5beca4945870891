//! Oriented bounding boxes of a boundary surface, for `--domain auto`.
//!
//! Two starting frames are refined by the same search and the smaller box is kept:
//! - the surface's principal axes (the eigenvectors of its area-weighted second moment), right
//!   for an elongated shape but arbitrary where two moments are equal (a cube);
//! - the normal of the largest triangle as one axis, right for a box-like part whatever its
//!   moments.
//!
//! The search turns the frame in each coordinate plane in turn, coarse to fine, to the angle of
//! least volume. A 3 × 3 symmetric eigenproblem is the only linear algebra here, so it is a few
//! lines of cyclic Jacobi rather than a linear-algebra crate.

use crate::dataset::TriMesh;

type V3 = [f64; 3];

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalised(a: V3) -> Option<V3> {
    let n = dot(a, a).sqrt();
    (n > 0.0 && n.is_finite()).then(|| a.map(|x| x / n))
}

/// A box along three orthonormal axes: `centre + Σᵢ tᵢ axesᵢ` with `|tᵢ| ≤ halfᵢ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct OrientedBox {
    pub centre: [f32; 3],
    pub axes: [[f32; 3]; 3],
    pub half_extents: [f32; 3],
}

/// The oriented box of least volume the search finds around `mesh`'s vertices; `None` for a
/// mesh with no area.
pub(crate) fn oriented_box(mesh: &TriMesh) -> Option<OrientedBox> {
    let points: Vec<V3> = mesh.vertices.iter().map(|p| p.map(f64::from)).collect();
    // The search scores frames on at most 4,096 vertices; the final extents use them all.
    let stride = points.len().div_ceil(4096).max(1);
    let sample: Vec<V3> = points.iter().step_by(stride).copied().collect();
    let starts = [
        principal_axes(mesh, &points),
        largest_face_frame(mesh, &points),
    ];
    let (frame, _) = starts
        .into_iter()
        .flatten()
        .map(|f| {
            let f = refine(f, &sample);
            (f, volume(&f, &sample))
        })
        .fold(None, |best: Option<([V3; 3], f64)>, (f, v)| match best {
            Some((_, bv)) if bv <= v => best,
            _ => Some((f, v)),
        })?;
    let (lo, hi) = extents(&frame, &points);
    let mid: V3 = std::array::from_fn(|i| 0.5 * (lo[i] + hi[i]));
    let centre: V3 = std::array::from_fn(|j| (0..3).map(|i| mid[i] * frame[i][j]).sum());
    Some(OrientedBox {
        centre: centre.map(|x| x as f32),
        axes: frame.map(|a| a.map(|x| x as f32)),
        half_extents: std::array::from_fn(|i| (0.5 * (hi[i] - lo[i])) as f32),
    })
}

/// The extent of `points` along each axis of `frame`: (min, max) of the projections.
fn extents(frame: &[V3; 3], points: &[V3]) -> (V3, V3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for i in 0..3 {
            let t = dot(*p, frame[i]);
            lo[i] = lo[i].min(t);
            hi[i] = hi[i].max(t);
        }
    }
    (lo, hi)
}

/// The box's volume, each extent at least 10⁻⁶ of the largest: a flat boundary (zero volume at
/// every angle) is still turned to its least area.
fn volume(frame: &[V3; 3], points: &[V3]) -> f64 {
    let (lo, hi) = extents(frame, points);
    let size: V3 = std::array::from_fn(|i| hi[i] - lo[i]);
    let floor = 1e-6 * size.iter().fold(0.0f64, |m, &s| m.max(s));
    size.iter().map(|s| s.max(floor)).product()
}

/// `frame` with axes `u` and `v` turned by `theta` in their plane.
fn turned(frame: &[V3; 3], u: usize, v: usize, theta: f64) -> [V3; 3] {
    let (s, c) = theta.sin_cos();
    let mut f = *frame;
    f[u] = std::array::from_fn(|k| c * frame[u][k] + s * frame[v][k]);
    f[v] = std::array::from_fn(|k| -s * frame[u][k] + c * frame[v][k]);
    f
}

/// Two sweeps over the three coordinate planes, each turning the frame to the angle of least
/// volume within ±45° (a box is the same box turned by 90°): 1° steps, then 0.05°, then 0.0025°.
/// A frame already at a minimum is kept (angle 0 is on every grid, and only a strictly smaller
/// volume replaces it).
fn refine(mut frame: [V3; 3], points: &[V3]) -> [V3; 3] {
    for _ in 0..2 {
        for (u, v) in [(0, 1), (0, 2), (1, 2)] {
            let mut best = (0.0f64, volume(&frame, points));
            for (half_span, step) in [(45.0f64, 1.0f64), (1.0, 0.05), (0.05, 0.0025)] {
                let centre = best.0;
                let n = (half_span / step).round() as i32;
                for k in -n..=n {
                    let theta = centre + f64::from(k) * step;
                    let vol = volume(&turned(&frame, u, v, theta.to_radians()), points);
                    if vol < best.1 {
                        best = (theta, vol);
                    }
                }
            }
            frame = turned(&frame, u, v, best.0.to_radians());
        }
    }
    frame
}

/// The eigenvectors of the surface's area-weighted second moment about its centroid.
fn principal_axes(mesh: &TriMesh, points: &[V3]) -> Option<[V3; 3]> {
    let (mut area, mut first, mut second) = (0.0f64, [0.0f64; 3], [[0.0f64; 3]; 3]);
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| points[i as usize]);
        let w = 0.5 * dot(cross(sub(b, a), sub(c, a)), cross(sub(b, a), sub(c, a))).sqrt();
        let s: V3 = std::array::from_fn(|k| a[k] + b[k] + c[k]);
        area += w;
        for i in 0..3 {
            first[i] += w * s[i] / 3.0;
            for j in 0..3 {
                // ∫ xᵢ xⱼ over a triangle: A/12 (Σ vᵢ vⱼ over its corners + sᵢ sⱼ).
                let corners = a[i] * a[j] + b[i] * b[j] + c[i] * c[j];
                second[i][j] += w / 12.0 * (corners + s[i] * s[j]);
            }
        }
    }
    // Also refuses a NaN area.
    if area.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mean = first.map(|x| x / area);
    let cov: [V3; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| second[i][j] / area - mean[i] * mean[j]));
    orthonormal(symmetric_eigenvectors(cov))
}

/// The normal of the largest triangle, and two axes across it.
fn largest_face_frame(mesh: &TriMesh, points: &[V3]) -> Option<[V3; 3]> {
    let normal = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| points[i as usize]);
            cross(sub(b, a), sub(c, a))
        })
        .max_by(|a, b| dot(*a, *a).total_cmp(&dot(*b, *b)))?;
    let n = normalised(normal)?;
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let u = normalised(cross(n, helper))?;
    Some([n, u, cross(n, u)])
}

/// Gram–Schmidt on the first two rows, the third their cross product: a right-handed
/// orthonormal frame.
fn orthonormal(rows: [V3; 3]) -> Option<[V3; 3]> {
    let a = normalised(rows[0])?;
    let b = normalised(sub(rows[1], a.map(|x| x * dot(rows[1], a))))?;
    Some([a, b, cross(a, b)])
}

/// The eigenvectors (rows) of a symmetric 3 × 3 matrix by cyclic Jacobi rotations.
fn symmetric_eigenvectors(mut m: [V3; 3]) -> [V3; 3] {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = m[0][1].powi(2) + m[0][2].powi(2) + m[1][2].powi(2);
        let scale = (0..3).map(|i| m[i][i].powi(2)).sum::<f64>();
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if m[p][q] == 0.0 {
                continue;
            }
            let theta = 0.5 * (2.0 * m[p][q]).atan2(m[q][q] - m[p][p]);
            let (s, c) = theta.sin_cos();
            // m ← Jᵀ m J with J the rotation in the (p, q) plane (its columns, then its rows), and
            // v ← v J.
            for row in m.iter_mut().chain(v.iter_mut()) {
                let (rp, rq) = (row[p], row[q]);
                row[p] = c * rp - s * rq;
                row[q] = s * rp + c * rq;
            }
            let (mp, mq) = (m[p], m[q]);
            m[p] = std::array::from_fn(|k| c * mp[k] - s * mq[k]);
            m[q] = std::array::from_fn(|k| s * mp[k] + c * mq[k]);
        }
    }
    // The columns of v are the eigenvectors: return them as rows.
    std::array::from_fn(|i| std::array::from_fn(|k| v[k][i]))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// `points` turned by the rotation with rows `r`, then moved by `c`: `c + Σᵢ pᵢ rᵢ`.
    pub(crate) fn turn(points: &mut [[f32; 3]], r: [[f32; 3]; 3], c: [f32; 3]) {
        for p in points {
            let q = *p;
            *p = std::array::from_fn(|j| c[j] + (0..3).map(|i| q[i] * r[i][j]).sum::<f32>());
        }
    }

    /// A box of half extents `h` turned by the rotation with rows `r`, centred at `c`.
    fn turned_box(h: [f32; 3], r: [[f32; 3]; 3], c: [f32; 3]) -> TriMesh {
        let mut mesh = TriMesh::cuboid([-h[0], -h[1], -h[2]], h);
        turn(&mut mesh.vertices, r, c);
        mesh
    }

    /// Rows of the rotation by `a` about z, then `b` about x, then `c` about y (degrees).
    pub(crate) fn rotation(a: f64, b: f64, c: f64) -> [[f32; 3]; 3] {
        let x = [1.0, 0.0, 0.0];
        let y = [0.0, 1.0, 0.0];
        let z = [0.0, 0.0, 1.0];
        let mut f = [x, y, z];
        f = turned(&f, 0, 1, a.to_radians());
        f = turned(&f, 1, 2, b.to_radians());
        f = turned(&f, 2, 0, c.to_radians());
        f.map(|r| r.map(|v| v as f32))
    }

    fn assert_fits(h: [f32; 3], r: [[f32; 3]; 3], c: [f32; 3]) {
        let got = oriented_box(&turned_box(h, r, c)).expect("a box");
        let mut want: Vec<f32> = h.to_vec();
        let mut have: Vec<f32> = got.half_extents.to_vec();
        want.sort_by(f32::total_cmp);
        have.sort_by(f32::total_cmp);
        for (w, g) in want.iter().zip(&have) {
            assert!((w - g).abs() < 1e-4, "half extents {have:?}, want {want:?}");
        }
        for (g, w) in got.centre.iter().zip(c) {
            assert!((g - w).abs() < 1e-4, "{:?}", got.centre);
        }
        // Each fitted axis is one of the box's, up to sign.
        for a in &got.axes {
            let best = r
                .iter()
                .map(|b| (0..3).map(|k| a[k] * b[k]).sum::<f32>().abs())
                .fold(0.0f32, f32::max);
            assert!(best > 1.0 - 1e-6, "axis {a:?} of {:?}", got.axes);
        }
    }

    #[test]
    fn an_elongated_box_is_found_along_its_principal_axes() {
        let (h, r, c) = (
            [0.9, 0.4, 0.15],
            rotation(25.0, 40.0, -15.0),
            [0.3, -0.2, 1.0],
        );
        assert_fits(h, r, c);
        // Its moments alone give the frame, before any search.
        let mesh = turned_box(h, r, c);
        let points: Vec<V3> = mesh.vertices.iter().map(|p| p.map(f64::from)).collect();
        let axes = principal_axes(&mesh, &points).expect("axes");
        for a in &axes {
            let along = r
                .iter()
                .map(|b| (0..3).map(|k| a[k] * f64::from(b[k])).sum::<f64>().abs())
                .fold(0.0, f64::max);
            assert!(along > 1.0 - 1e-6, "{axes:?} against {r:?}");
        }
    }

    /// A turned cube's moments are equal in every direction: the principal axes are arbitrary,
    /// and its faces give the frame.
    #[test]
    fn a_turned_cube_is_found_by_its_faces() {
        assert_fits([0.5; 3], rotation(33.0, -21.0, 12.0), [0.0, 0.5, 0.0]);
    }

    #[test]
    fn eigenvectors_of_a_known_matrix() {
        let r = rotation(10.0, 20.0, 30.0).map(|row| row.map(f64::from));
        let d = [3.0, 2.0, 0.5];
        // m = Rᵀ diag(d) R: the rows of R are its eigenvectors.
        let m: [V3; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..3).map(|k| r[k][i] * d[k] * r[k][j]).sum())
        });
        let v = symmetric_eigenvectors(m);
        for e in &v {
            let best = r.iter().map(|b| dot(*e, *b).abs()).fold(0.0, f64::max);
            // R's rows are f32: each is a unit vector to about 1e-7.
            assert!(best > 1.0 - 1e-6, "{v:?}");
        }
    }
}
