//! `--backend auto` on a machine whose only adapter is a software rasteriser: lavapipe and the
//! CPU backend run on the same cores, so neither wins by kind. Both render the same probe frame
//! and the faster is kept, the times in [`ChosenRenderer::reason`](crate::ChosenRenderer).
//!
//! The probe is a real frame: a seeded value network of [`PROBE_SPEC`]'s shape (1.5 k
//! parameters, between the demo's 625 and hydrogen's 5 k) in the unit cube, [`PROBE_SIZE`]²,
//! `combined`. Each renderer renders it once untimed (the kernel build, the thread pool), then
//! [`PROBE_ROUNDS`] times in turn, so load on a shared machine hits both; the fastest frame of
//! each counts. A failure on the wgpu side (a build error, a timeout) keeps the CPU.

use std::time::Instant;

use nif_core::nets::ValueNetSpec;
use nif_core::{AnalyticSdf, Camera, DomainSdf, Normalisation, Scene, ValueField, ValueNet};

use super::WgpuRenderer;
use crate::cpu::CpuRenderer;
use crate::settings::{MarchMode, RenderSettings};
use crate::{Renderer, Result};

/// The probe network's shape.
pub(crate) const PROBE_SPEC: ValueNetSpec = ValueNetSpec {
    fourier: 4,
    width: 16,
    blocks: 2,
    omega0: 30.0,
};

/// The probe frame's side in pixels.
pub(crate) const PROBE_SIZE: u32 = 64;

/// Timed probe frames per renderer.
pub(crate) const PROBE_ROUNDS: usize = 2;

/// A seeded value network of shape `spec` in the unit cube (iso 0, L = 8, δ of a 256³ lattice):
/// the probe scene, and the benchmarks' synthetic networks.
pub fn cube_net_scene(spec: ValueNetSpec, seed: u64) -> Result<Scene> {
    let value = ValueNet::init(spec, seed)?;
    Ok(Scene {
        value: ValueField::Net(value),
        domain: DomainSdf::Analytic(AnalyticSdf::unit_cube()),
        norm: Normalisation {
            centre: [0.0; 3],
            radius: 3f32.sqrt(),
            vmin: -1.0,
            vmax: 1.0,
        },
        iso: 0.0,
        lipschitz: 8.0,
        step_delta: 2.0 / 255.0 / 3f32.sqrt(),
        bricks: None,
    })
}

/// The fastest of `rounds` frames of each renderer, taken in turn, after one untimed frame each.
fn probe(gpu: &mut WgpuRenderer, cpu: &mut CpuRenderer) -> Result<(f64, f64)> {
    let scene = cube_net_scene(PROBE_SPEC, 0x5eed)?;
    let camera = Camera::orbit(30.0, 20.0, 3.0, PROBE_SIZE, PROBE_SIZE);
    let settings = RenderSettings::mode(MarchMode::Combined);
    let time = |r: &mut dyn Renderer| -> Result<f64> {
        let t = Instant::now();
        r.render(&scene, &camera, &settings)?;
        Ok(t.elapsed().as_secs_f64())
    };
    time(gpu)?;
    time(cpu)?;
    let (mut g, mut c) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..PROBE_ROUNDS {
        g = g.min(time(gpu)?);
        c = c.min(time(cpu)?);
    }
    Ok((g, c))
}

/// The faster of a software adapter and the CPU backend on the probe frame, and why.
pub(crate) fn software_or_cpu(
    mut gpu: WgpuRenderer,
    mut cpu: CpuRenderer,
) -> (Box<dyn Renderer>, String) {
    let what = format!("a {PROBE_SIZE}² probe frame");
    match probe(&mut gpu, &mut cpu) {
        Ok((g, c)) if g < c => {
            let note = format!(
                "auto: wgpu backend on {}, a software adapter, measured faster than the cpu \
                 backend: {what} in {:.1} ms against {:.1} ms",
                gpu.device(),
                1e3 * g,
                1e3 * c
            );
            (Box::new(gpu), note)
        }
        Ok((g, c)) => {
            let note = format!(
                "auto: cpu backend, measured faster than the only GPU adapter, {} (software): \
                 {what} in {:.1} ms against {:.1} ms (use --backend wgpu to force it)",
                gpu.device(),
                1e3 * c,
                1e3 * g
            );
            (Box::new(cpu), note)
        }
        Err(e) => {
            let note = format!(
                "auto: cpu backend; {what} on the software adapter {} failed ({e})",
                gpu.device()
            );
            (Box::new(cpu), note)
        }
    }
}
