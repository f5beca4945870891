//! The few operations on `[f64; 3]` vectors that boundary extraction, the bounding sphere and SDF
//! sampling do their geometry in (double precision, whatever the stored `f32` coordinates).

/// A point or vector in double precision.
pub(crate) type V3 = [f64; 3];

pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub(crate) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The Euclidean length.
pub(crate) fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// A stored point in double precision.
pub(crate) fn to_f64(p: [f32; 3]) -> V3 {
    p.map(f64::from)
}
