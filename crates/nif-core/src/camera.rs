//! A pinhole camera in normalised space: look-at, vertical field of view, resolution, orbits, and
//! N views spread evenly on a Fibonacci sphere (the paper's 200-camera benchmark).
//!
//! Rays go through pixel centres on an image plane at unit distance. A pixel position is given in
//! *full-resolution* pixel units, so a coarse level-of-detail pass at scale `s` shoots its pixel
//! `i` through `(i + ½)·s`, and its rays line up with the finer passes under it.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// A pinhole camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Where the camera is (normalised space).
    pub eye: Vec3,
    /// The point it looks at.
    pub target: Vec3,
    /// Which way is up (need not be orthogonal to the view direction).
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

/// The camera's orthonormal frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraBasis {
    /// Image-plane x axis (to the right).
    pub right: Vec3,
    /// Image-plane y axis (up).
    pub up: Vec3,
    /// Viewing direction.
    pub forward: Vec3,
    /// `tan(fov_y / 2)`.
    pub tan_half_fov: f32,
}

/// Default distance of orbit cameras from the origin (the unit sphere fills most of a 45° view).
pub const DEFAULT_DISTANCE: f32 = 3.0;
/// Default vertical field of view, degrees.
pub const DEFAULT_FOV_DEG: f32 = 45.0;

impl Camera {
    /// A camera at `eye` looking at `target`.
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        fov_y_deg: f32,
        width: u32,
        height: u32,
    ) -> Self {
        Self {
            eye,
            target,
            up,
            fov_y_deg,
            width,
            height,
        }
    }

    /// A camera on a sphere of radius `distance` around the origin, looking at the origin:
    /// `azimuth` around the y axis from +z, `elevation` above the xz plane, both degrees.
    pub fn orbit(
        azimuth_deg: f32,
        elevation_deg: f32,
        distance: f32,
        width: u32,
        height: u32,
    ) -> Self {
        let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        let eye = distance * Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        let up = if el.cos().abs() < 1e-4 {
            Vec3::Z
        } else {
            Vec3::Y
        };
        Self::look_at(eye, Vec3::ZERO, up, DEFAULT_FOV_DEG, width, height)
    }

    /// `n` cameras spread evenly on a Fibonacci sphere of radius `distance`, looking at the origin.
    pub fn fibonacci(n: usize, distance: f32, width: u32, height: u32) -> Vec<Self> {
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        (0..n)
            .map(|i| {
                let y = if n == 1 {
                    0.0
                } else {
                    1.0 - 2.0 * (i as f32 + 0.5) / n as f32
                };
                let ring = (1.0 - y * y).max(0.0).sqrt();
                let phi = golden * i as f32;
                let eye = distance * Vec3::new(ring * phi.cos(), y, ring * phi.sin());
                let up = if ring < 1e-3 { Vec3::Z } else { Vec3::Y };
                Self::look_at(eye, Vec3::ZERO, up, DEFAULT_FOV_DEG, width, height)
            })
            .collect()
    }

    /// The same camera at another resolution.
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// Checks the camera can produce rays.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(Error::InvalidCamera(format!(
                "resolution {}×{} must lie in 1..=16384 on each side",
                self.width, self.height
            )));
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 179.0) {
            return Err(Error::InvalidCamera(format!(
                "field of view {}° must lie in (0, 179)",
                self.fov_y_deg
            )));
        }
        let f = self.target - self.eye;
        if !f.is_finite() || !self.up.is_finite() || f.length() < 1e-6 {
            return Err(Error::InvalidCamera(
                "eye and target must be distinct and finite".into(),
            ));
        }
        if f.normalize().cross(self.up).length() < 1e-6 {
            return Err(Error::InvalidCamera(
                "the up vector is parallel to the view".into(),
            ));
        }
        Ok(())
    }

    /// The camera's frame.
    pub fn basis(&self) -> CameraBasis {
        let forward = (self.target - self.eye).normalize();
        let right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        CameraBasis {
            right,
            up,
            forward,
            tan_half_fov: (self.fov_y_deg.to_radians() * 0.5).tan(),
        }
    }

    /// The unit direction of the ray through full-resolution pixel position `(x, y)` (pixel
    /// centres are at `i + ½`; y grows downwards).
    pub fn ray_dir(&self, basis: &CameraBasis, x: f32, y: f32) -> Vec3 {
        let (w, h) = (self.width as f32, self.height as f32);
        let u = (2.0 * x / w - 1.0) * basis.tan_half_fov * (w / h);
        let v = (1.0 - 2.0 * y / h) * basis.tan_half_fov;
        (basis.forward + u * basis.right + v * basis.up).normalize()
    }

    /// [`Self::ray_dir`] of the pixel positions `(xs[k], y)`, into `out[k]`, bit for bit (the
    /// same operations in the same order), written as independent lanes so a compiler can run
    /// several rays' divisions and square roots at once (in vectors of the widest instruction
    /// set the CPU has: [`ray_dirs_lanes`]). `out` is at least as long as `xs`.
    pub fn ray_dirs(&self, basis: &CameraBasis, xs: &[f32], y: f32, out: &mut [Vec3]) {
        let (w, h) = (self.width as f32, self.height as f32);
        let (t, aspect) = (basis.tan_half_fov, w / h);
        let row = Row {
            w,
            t_aspect: [t, aspect],
            v: (1.0 - 2.0 * y / h) * t,
            f: basis.forward.to_array(),
            r: basis.right.to_array(),
            up: basis.up.to_array(),
        };
        let out = &mut out[..xs.len()];
        for (xs, out) in xs.chunks(LANES).zip(out.chunks_mut(LANES)) {
            let mut x = [0.0f32; LANES];
            x[..xs.len()].copy_from_slice(xs);
            let d = ray_dirs_lanes(&row, &x);
            for (k, o) in out.iter_mut().enumerate() {
                *o = Vec3::new(d[0][k], d[1][k], d[2][k]);
            }
        }
    }

    /// Angular size of one full-resolution pixel, `2 tan(fov/2) / height`: the pixel footprint
    /// at unit distance.
    pub fn pixel_angle(&self) -> f32 {
        2.0 * (self.fov_y_deg.to_radians() * 0.5).tan() / self.height as f32
    }
}

/// Rays [`Camera::ray_dirs`] computes at once.
const LANES: usize = 8;

/// What a row of [`Camera::ray_dirs`] shares: the width, `tan(fov/2)` and the aspect, the
/// row's `v`, and the basis.
struct Row {
    w: f32,
    t_aspect: [f32; 2],
    v: f32,
    f: [f32; 3],
    r: [f32; 3],
    up: [f32; 3],
}

/// [`Camera::ray_dir`] of [`LANES`] pixel positions `x` of one row, as x, y and z lanes: for
/// each, `u = (2x/w − 1)·t·aspect`, `d = forward + u·right + v·up`, then `d · (1 / √(d·d))`,
/// glam's `normalize`. Multiversioned: the baseline build (SSE2) ran these one ray at a time
/// (7 % of a 2048² frame of hydrogen); Rust fuses no product into a multiply-add, so every
/// version is bit for bit the scalar form.
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
))]
fn ray_dirs_lanes(row: &Row, x: &[f32; LANES]) -> [[f32; LANES]; 3] {
    let [t, aspect] = row.t_aspect;
    let (v, f, r, up) = (row.v, row.f, row.r, row.up);
    let mut d = [[0.0f32; LANES]; 3];
    for k in 0..LANES {
        let u = (2.0 * x[k] / row.w - 1.0) * t * aspect;
        let c = [0, 1, 2].map(|a| f[a] + u * r[a] + v * up[a]);
        let inv = 1.0 / (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        for a in 0..3 {
            d[a][k] = c[a] * inv;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lane-wise directions are [`Camera::ray_dir`]'s to the bit, for rows longer and
    /// shorter than a chunk of lanes, odd sizes and an off-centre camera.
    #[test]
    fn ray_dirs_are_ray_dir_bit_for_bit() {
        let mut c = Camera::orbit(37.0, -23.0, 2.7, 61, 29);
        c.fov_y_deg = 63.0;
        let b = c.basis();
        for n in [1usize, 7, 8, 9, 61] {
            let xs: Vec<f32> = (0..n).map(|i| (i as f32 + 0.5) * 1.0).rev().collect();
            for y in [0.5f32, 13.5, 28.5] {
                let mut out = vec![Vec3::ZERO; n + 3];
                c.ray_dirs(&b, &xs, y, &mut out);
                for (k, &x) in xs.iter().enumerate() {
                    let want = c.ray_dir(&b, x, y);
                    assert_eq!(
                        out[k].to_array().map(f32::to_bits),
                        want.to_array().map(f32::to_bits),
                        "x {x} y {y}"
                    );
                }
                assert_eq!(out[n], Vec3::ZERO, "nothing written past xs");
            }
        }
    }

    #[test]
    fn centre_ray_looks_at_the_target() {
        let c = Camera::orbit(30.0, 20.0, 3.0, 64, 48);
        c.validate().unwrap();
        assert!((c.eye.length() - 3.0).abs() < 1e-5);
        let b = c.basis();
        let d = c.ray_dir(&b, 32.0, 24.0);
        assert!((d - (-c.eye.normalize())).length() < 1e-5);
        // The top edge of the image is fov/2 above the axis.
        let top = c.ray_dir(&b, 32.0, 0.0);
        assert!((top.dot(b.forward).acos().to_degrees() - 22.5).abs() < 1e-3);
        assert!(top.dot(b.up) > 0.0);
        let right = c.ray_dir(&b, 64.0, 24.0);
        assert!(right.dot(b.right) > 0.0);
    }

    #[test]
    fn fibonacci_cameras_are_spread_on_the_sphere() {
        let cams = Camera::fibonacci(200, 3.0, 8, 8);
        assert_eq!(cams.len(), 200);
        let mean: Vec3 = cams.iter().map(|c| c.eye).sum::<Vec3>() / 200.0;
        assert!(mean.length() < 0.05, "{mean}");
        for c in &cams {
            assert!((c.eye.length() - 3.0).abs() < 1e-4);
            c.validate().unwrap();
        }
        let min_gap = cams
            .iter()
            .enumerate()
            .flat_map(|(i, a)| cams[i + 1..].iter().map(move |b| (a.eye - b.eye).length()))
            .fold(f32::INFINITY, f32::min);
        assert!(min_gap > 0.3, "cameras bunch together: {min_gap}");
    }

    #[test]
    fn bad_cameras_are_rejected() {
        assert!(Camera::orbit(0.0, 0.0, 3.0, 0, 10).validate().is_err());
        let mut c = Camera::orbit(0.0, 0.0, 3.0, 10, 10);
        c.up = c.eye;
        assert!(c.validate().is_err());
        c = Camera::orbit(0.0, 0.0, 3.0, 10, 10);
        c.fov_y_deg = 180.0;
        assert!(c.validate().is_err());
        assert!(Camera::orbit(0.0, 90.0, 3.0, 4, 4).validate().is_ok());
    }
}
