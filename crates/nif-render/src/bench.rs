//! Benchmarks of one renderer over cameras and marching modes: the library half of `nif bench`.
//!
//! Query counts are exact and machine-independent; times are wall-clock around
//! [`Renderer::render`], which for a GPU backend includes waiting for the device and reading the
//! frame back, so the clock never stops before the work is done. One untimed frame per mode
//! first builds the pipelines. Medians, not means, summarise frame times. Beside the achieved
//! GFLOP/s the report gives the fraction of the device's measured peak
//! ([`Renderer::peak_gflops`]), where the backend measures one.

use serde::{Deserialize, Serialize};

use nif_core::{Camera, Scene};

use crate::settings::{MarchMode, RenderSettings};
use crate::{Error, Renderer, Result};

/// One mode's totals over every camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeReport {
    /// The mode.
    pub mode: MarchMode,
    /// Frames rendered (one per camera).
    pub frames: usize,
    /// Final pixels over every frame.
    pub pixels: u64,
    /// Pixels that hit the isosurface, over every frame.
    pub hits: u64,
    /// Steps over every pass of every frame.
    pub total_steps: u64,
    /// SDF queries over every frame.
    pub sdf_queries: u64,
    /// Value queries over every frame (shading included).
    pub value_queries: u64,
    /// Final pixels whose ray stopped at the step cap, over every frame
    /// ([`crate::FrameStats::capped`]).
    #[serde(default)]
    pub capped: u64,
    /// (SDF + value queries) per final pixel.
    pub queries_per_pixel: f64,
    /// `1 − queries / baseline queries`: the fraction of the baseline's queries this mode saves.
    pub reduction_vs_baseline: f64,
    /// Median seconds per frame.
    pub median_frame_seconds: f64,
    /// Every frame's seconds, in camera order.
    pub frame_seconds: Vec<f64>,
    /// Queries per second over every frame.
    pub queries_per_second: f64,
    /// Achieved GFLOP/s from [`Scene::flops_per_query`] (0 for analytic scenes).
    pub gflops: f64,
    /// [`Self::gflops`] over the device's measured peak ([`BenchReport::peak_gflops`]); `None`
    /// where the backend does not measure its peak.
    #[serde(default)]
    pub fraction_of_peak: Option<f64>,
}

/// A benchmark of one renderer on one scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// Backend name (`cpu`, `wgpu`, …).
    pub backend: String,
    /// The device, in words.
    pub device: String,
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Cameras rendered per mode.
    pub cameras: usize,
    /// FLOPs of one value query and one SDF query.
    pub flops_per_query: (u64, u64),
    /// Baseline queries per pixel, the reference of every reduction.
    pub baseline_queries_per_pixel: f64,
    /// The device's measured peak GFLOP/s ([`Renderer::peak_gflops`], measured after the
    /// warm-up frames); `None` where the backend does not measure it.
    #[serde(default)]
    pub peak_gflops: Option<f64>,
    /// One entry per mode asked for, in that order.
    pub modes: Vec<ModeReport>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => 0.0,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// Renders `scene` from every camera in every mode of `modes` (with `settings` otherwise) and
/// reports counts and times. Baseline counts are needed for the reductions: when `modes` lacks
/// [`MarchMode::Baseline`], the baseline is rendered too (untimed) for its counts.
pub fn bench(
    renderer: &mut dyn Renderer,
    scene: &Scene,
    cameras: &[Camera],
    modes: &[MarchMode],
    settings: &RenderSettings,
) -> Result<BenchReport> {
    let Some(first) = cameras.first() else {
        return Err(Error::InvalidSettings(
            "a benchmark needs at least one camera".into(),
        ));
    };
    if modes.is_empty() {
        return Err(Error::InvalidSettings(
            "a benchmark needs at least one mode".into(),
        ));
    }
    if cameras
        .iter()
        .any(|c| (c.width, c.height) != (first.width, first.height))
    {
        return Err(Error::InvalidSettings(
            "every benchmark camera must have the same resolution".into(),
        ));
    }
    let (value_flops, sdf_flops) = scene.flops_per_query();
    // Warm-up, one frame per mode: pipelines and buffers are built outside the clock.
    for &mode in modes {
        renderer.render(scene, first, &RenderSettings { mode, ..*settings })?;
    }
    let peak_gflops = renderer.peak_gflops().filter(|p| *p > 0.0);
    let mut reports = Vec::with_capacity(modes.len());
    for &mode in modes {
        let s = RenderSettings { mode, ..*settings };
        let mut r = ModeReport {
            mode,
            frames: 0,
            pixels: 0,
            hits: 0,
            total_steps: 0,
            sdf_queries: 0,
            value_queries: 0,
            capped: 0,
            queries_per_pixel: 0.0,
            reduction_vs_baseline: 0.0,
            median_frame_seconds: 0.0,
            frame_seconds: Vec::with_capacity(cameras.len()),
            queries_per_second: 0.0,
            gflops: 0.0,
            fraction_of_peak: None,
        };
        for camera in cameras {
            let t = std::time::Instant::now();
            let frame = renderer.render(scene, camera, &s)?;
            r.frame_seconds.push(t.elapsed().as_secs_f64());
            let st = &frame.stats;
            r.frames += 1;
            r.pixels += st.pixels;
            r.hits += st.hits;
            r.total_steps += st.total_steps;
            r.sdf_queries += st.sdf_queries;
            r.value_queries += st.value_queries;
            r.capped += st.capped;
        }
        let queries = (r.sdf_queries + r.value_queries) as f64;
        let seconds: f64 = r.frame_seconds.iter().sum();
        r.queries_per_pixel = queries / r.pixels.max(1) as f64;
        r.median_frame_seconds = median(&r.frame_seconds);
        r.queries_per_second = if seconds > 0.0 {
            queries / seconds
        } else {
            0.0
        };
        let flops =
            r.value_queries as f64 * value_flops as f64 + r.sdf_queries as f64 * sdf_flops as f64;
        r.gflops = if seconds > 0.0 {
            flops / seconds / 1e9
        } else {
            0.0
        };
        r.fraction_of_peak = peak_gflops.map(|p| r.gflops / p);
        reports.push(r);
    }
    let baseline = match reports.iter().find(|r| r.mode == MarchMode::Baseline) {
        Some(r) => r.queries_per_pixel,
        None => {
            let s = RenderSettings {
                mode: MarchMode::Baseline,
                ..*settings
            };
            let (mut q, mut px) = (0u64, 0u64);
            for camera in cameras {
                let st = renderer.render(scene, camera, &s)?.stats;
                q += st.sdf_queries + st.value_queries;
                px += st.pixels;
            }
            q as f64 / px.max(1) as f64
        }
    };
    for r in &mut reports {
        r.reduction_vs_baseline = if baseline > 0.0 {
            1.0 - r.queries_per_pixel / baseline
        } else {
            0.0
        };
    }
    Ok(BenchReport {
        backend: renderer.kind().name().into(),
        device: renderer.device().into(),
        width: first.width,
        height: first.height,
        cameras: cameras.len(),
        flops_per_query: (value_flops, sdf_flops),
        baseline_queries_per_pixel: baseline,
        peak_gflops,
        modes: reports,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::CpuRenderer;

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }

    #[test]
    fn cpu_bench_counts_match_single_renders() {
        let scene = Scene::tangle();
        let cams: Vec<Camera> = [0.0, 70.0]
            .iter()
            .map(|&a| Camera::orbit(a, 25.0, 3.0, 24, 24))
            .collect();
        let mut cpu = CpuRenderer::new();
        let modes = [MarchMode::Combined, MarchMode::Baseline];
        let rep = bench(&mut cpu, &scene, &cams, &modes, &RenderSettings::default()).unwrap();
        assert_eq!(rep.modes.len(), 2);
        let mut q = [0u64; 2];
        for (k, &m) in modes.iter().enumerate() {
            for c in &cams {
                let st = cpu
                    .render(&scene, c, &RenderSettings::mode(m))
                    .unwrap()
                    .stats;
                q[k] += st.sdf_queries + st.value_queries;
            }
        }
        assert_eq!(rep.modes[0].sdf_queries + rep.modes[0].value_queries, q[0]);
        let base = q[1] as f64 / (2 * 24 * 24) as f64;
        assert!((rep.baseline_queries_per_pixel - base).abs() < 1e-9);
        assert!(
            (rep.modes[0].reduction_vs_baseline - (1.0 - q[0] as f64 / q[1] as f64)).abs() < 1e-9
        );
        assert_eq!(rep.modes[1].reduction_vs_baseline, 0.0);
        // The CPU measures its peak; an analytic scene does no network FLOPs.
        assert!(rep.peak_gflops.is_some_and(|p| p > 0.0));
        assert!(rep.modes.iter().all(|m| m.fraction_of_peak == Some(0.0)));
        assert!(
            rep.modes
                .iter()
                .all(|m| m.frames == 2 && m.median_frame_seconds > 0.0)
        );
        // Without the baseline among the modes, its counts are still found.
        let rep2 = bench(
            &mut cpu,
            &scene,
            &cams,
            &[MarchMode::Combined],
            &RenderSettings::default(),
        )
        .unwrap();
        assert!((rep2.baseline_queries_per_pixel - base).abs() < 1e-9);
        assert!(
            serde_json::to_string(&rep2)
                .unwrap()
                .contains("reduction_vs_baseline")
        );
        assert!(bench(&mut cpu, &scene, &[], &modes, &RenderSettings::default()).is_err());
    }
}
