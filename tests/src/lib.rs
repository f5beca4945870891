//! Helpers shared by the workspace-level tests in `tests/tests/`: where the real datasets are,
//! the exact scene a compressed one is compared with, and the bodies of the fuzz targets ([`fuzz`]).

use std::path::PathBuf;

use nif_core::{Camera, Scene};

/// A dataset of `../shared/data/` (relative to the repository root), which the tests read.
pub fn shared_data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(name)
}

/// The camera of `nif demo` and of the README's pictures: azimuth 30°, elevation 20°, at the
/// default distance.
pub fn demo_camera(width: u32, height: u32) -> Camera {
    Camera::orbit(
        30.0,
        20.0,
        nif_core::camera::DEFAULT_DISTANCE,
        width,
        height,
    )
}

/// The exact analytic tangle-cube, the truth a compressed tangle is drawn against.
pub fn exact_tangle() -> Scene {
    Scene::tangle()
}

pub mod fuzz;
