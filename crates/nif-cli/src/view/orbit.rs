//! The viewer's orbit camera: azimuth, elevation and distance around a target point, and how a
//! drag orbits or pans it and the wheel zooms it.

use egui::Vec2;
use nif_core::{Camera, Vec3};

/// An orbit camera around a target point, in normalised units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// Degrees around the vertical axis, from +z.
    pub azimuth: f32,
    /// Degrees above the horizontal plane, in [−89, 89].
    pub elevation: f32,
    /// Distance from the target.
    pub distance: f32,
    /// The point looked at.
    pub target: Vec3,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
}

impl Default for Orbit {
    /// `nif render`'s default camera.
    fn default() -> Self {
        Self {
            azimuth: 30.0,
            elevation: 20.0,
            distance: nif_core::camera::DEFAULT_DISTANCE,
            target: Vec3::ZERO,
            fov_deg: nif_core::camera::DEFAULT_FOV_DEG,
        }
    }
}

impl Orbit {
    /// The camera at `width × height`.
    pub fn camera(&self, width: u32, height: u32) -> Camera {
        let (az, el) = (self.azimuth.to_radians(), self.elevation.to_radians());
        let dir = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        let eye = self.target + self.distance * dir;
        Camera::look_at(eye, self.target, Vec3::Y, self.fov_deg, width, height)
    }

    /// Orbits by a drag of `delta` points.
    pub fn rotate(&mut self, delta: Vec2) {
        self.azimuth = (self.azimuth - 0.4 * delta.x).rem_euclid(360.0);
        self.elevation = (self.elevation + 0.4 * delta.y).clamp(-89.0, 89.0);
    }

    /// Pans by a drag of `delta` points in a view `view_height` points tall: the point under the
    /// cursor at the target's depth follows it.
    pub fn pan(&mut self, delta: Vec2, view_height: f32) {
        let basis = self.camera(1, 1).basis();
        let per_point = 2.0 * self.distance * basis.tan_half_fov / view_height.max(1.0);
        self.target += (-delta.x * basis.right + delta.y * basis.up) * per_point;
    }

    /// Zooms by a wheel scroll of `scroll` points (positive: closer).
    pub fn zoom(&mut self, scroll: f32) {
        self.distance = (self.distance * (-scroll * 0.002).exp()).clamp(0.2, 50.0);
    }
}
