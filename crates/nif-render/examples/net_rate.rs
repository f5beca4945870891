//! The value network alone, with no ray loop: the most a frame's "value-network GFLOP/s" could
//! show on this CPU. Each rayon thread evaluates full chunks of points (uniform in the unit ball,
//! fixed seed) through the scene's batch path ([`nif_core::Scene::values`]: the Fourier
//! features, the layers on `nif_kernels`, their fused sines), as the CPU backend's pools do, for
//! about a second, and the rate is set against the FMA peak the backend measures
//! ([`nif_render::cpu::measure_peak`]), in the units `nif bench` prints (value queries × the
//! network's flops a query / seconds).
//!
//! `cargo run --release -p nif-render --example net_rate -- FILE.nif [FILE.nif …]`; with
//! `NIF_BATCH=40,256` the points per call are those (one row each; default one chunk,
//! [`CHUNK`]): a frame's value batches are often far smaller than a chunk.
//!
//! Comparing it with `nif bench --backends cpu` of the same file tells how much of a frame the
//! network takes and how much the ray loop, the SDF and the shading take around it.

use std::time::Instant;

use nif_core::nets::CHUNK;
use nif_core::{NifFile, QueryScratch};

/// Seconds each measurement runs.
const SECONDS: f64 = 1.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        return Err("usage: net_rate FILE.nif [FILE.nif ...]".into());
    }
    let peak = nif_render::cpu::measure_peak();
    let threads = rayon::current_num_threads();
    println!("measured peak: {peak:.1} GFLOP/s on {threads} threads");
    println!(
        "{:<28} {:>10} {:>14} {:>10} {:>9}",
        "file", "flops/query", "queries/s", "GFLOP/s", "of peak"
    );
    let batches: Vec<usize> = match std::env::var("NIF_BATCH") {
        Ok(b) => b
            .split(',')
            .map(|n| {
                n.trim()
                    .parse::<usize>()
                    .map_err(|e| format!("NIF_BATCH {n:?}: {e}"))
            })
            .collect::<Result<_, _>>()?,
        Err(_) => vec![CHUNK],
    };
    for path in &files {
        for &batch in &batches {
            let file = NifFile::read(path.as_ref())?;
            let scene = &file.scene;
            let (value_flops, _) = scene.flops_per_query();
            if value_flops == 0 {
                println!("{path}: an analytic value field, no network to time");
                continue;
            }
            let points = ball_points(batch.max(1), 0x5eed);
            let run = || {
                let mut scratch = QueryScratch::new(scene);
                let mut out = vec![0.0f32; points.len()];
                // One untimed chunk warms the scratch and the caches.
                scene.values(&points, &mut out, &mut scratch);
                let (started, mut queries) = (Instant::now(), 0u64);
                while started.elapsed().as_secs_f64() < SECONDS {
                    let reps = (4096 / points.len()).max(1);
                    for _ in 0..reps {
                        scene.values(&points, &mut out, &mut scratch);
                    }
                    queries += (reps * points.len()) as u64;
                }
                std::hint::black_box(&out);
                queries as f64 / started.elapsed().as_secs_f64()
            };
            let rate: f64 = rayon::broadcast(|_| run()).into_iter().sum();
            let gflops = rate * value_flops as f64 / 1e9;
            let name = std::path::Path::new(path)
                .file_name()
                .map_or_else(|| path.clone(), |n| n.to_string_lossy().into_owned());
            let name = if batches.len() > 1 || batch != CHUNK {
                format!("{name} ×{batch}")
            } else {
                name
            };
            println!(
                "{:<28} {:>10} {:>14.4e} {:>10.2} {:>8.1}%",
                name,
                value_flops,
                rate,
                gflops,
                100.0 * gflops / peak
            );
        }
    }
    Ok(())
}

/// `n` points uniform in the unit ball, from a fixed seed (a 64-bit LCG, rejection sampling).
fn ball_points(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut state = seed;
    let mut next = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let mut points = Vec::with_capacity(n);
    while points.len() < n {
        let p = [next(), next(), next()];
        if p.iter().map(|c| c * c).sum::<f32>() <= 1.0 {
            points.push(p);
        }
    }
    points
}
