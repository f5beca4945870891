//! What the CPU reference's test files share (`cpu_contract.rs`, `local_bounds.rs`,
//! `stability.rs`): a render in one mode or in every mode, the three orbit cameras, a frame's
//! queries, and a constant field.

#![allow(dead_code, unreachable_pub, reason = "each test crate uses a part")]

use nif_core::{AnalyticSdf, AnalyticValue, Camera, Scene};
use nif_render::cpu::CpuRenderer;
use nif_render::{Frame, MarchMode, RenderSettings, Renderer};

/// `scene` from `camera` on the CPU reference, with `mode`'s default settings.
pub fn render(scene: &Scene, camera: &Camera, mode: MarchMode) -> Frame {
    CpuRenderer::new()
        .render(scene, camera, &RenderSettings::mode(mode))
        .expect("render")
}

/// [`render`] in every mode ([`MarchMode::ALL`], in order), each frame rendered as it is taken.
pub fn every_mode<'a>(
    scene: &'a Scene,
    camera: &'a Camera,
) -> impl Iterator<Item = (MarchMode, Frame)> + 'a {
    MarchMode::ALL
        .into_iter()
        .map(move |mode| (mode, render(scene, camera, mode)))
}

/// Three orbit cameras at `size`²: from the front, from below behind, from high above.
pub fn cameras(size: u32) -> [Camera; 3] {
    [
        Camera::orbit(30.0, 20.0, 3.0, size, size),
        Camera::orbit(-110.0, -35.0, 2.6, size, size),
        Camera::orbit(200.0, 65.0, 3.5, size, size),
    ]
}

/// A frame's queries, SDF and value together.
pub fn queries(f: &Frame) -> u64 {
    f.stats.sdf_queries + f.stats.value_queries
}

/// A constant field (1 everywhere) in the unit cube at isovalue 0.5, sampled on an `n`³
/// lattice: its Lipschitz bound is 0 and there is nothing to hit.
pub fn constant_field(n: usize) -> Scene {
    Scene::analytic(
        AnalyticValue::Constant { value: 1.0 },
        AnalyticSdf::unit_cube(),
        0.5,
        n,
    )
    .expect("a constant field")
}
