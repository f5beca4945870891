//! The panel kernel's rate on one thread, as a fraction of the FMA peak of the same thread:
//! `cargo run --release -p nif-kernels --example dense_rate [-- WIDTH...]`.
//!
//! Each width `w` times `y = b + W·x` with `W` of `w × w` over a chunk of `$POINTS` points
//! (default 256, the renderer's chunk: a hidden layer of its batch path), and prints GFLOP/s (two
//! per multiply-add) beside the single-thread peak of [`nif_kernels::peak::fma_burst`]; then the
//! cost of a sine layer, nanoseconds per output element, with the product followed by the
//! element-wise sine (`simd::sin_in_place`) against the sine fused into the kernel
//! (`gemm::dense_then` with `End::Sine`).
//!
//! The product runs alone, over and over on the same operands, so everything is in L1/L2: it
//! shows what the kernel can do, not what it does inside a network, where each layer's input was
//! just written by the activation pass. Judge a kernel change by `nif bench` / `nif render`
//! (`bench/cpu_mlp.sh`): on narrow layers the two disagree (BENCHMARKS.md, "The panel kernel's
//! tiles on AVX2").

use std::hint::black_box;
use std::time::Instant;

use nif_kernels::gemm::{End, Mat, MatMut, dense, dense_then};
use nif_kernels::peak::fma_burst;
use nif_kernels::simd::sin_in_place;

fn main() {
    let widths: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| {
            a.parse()
                .ok()
                .filter(|&w: &usize| w > 0)
                .unwrap_or_else(|| {
                    eprintln!("dense_rate: widths are positive integers, not {a:?}");
                    std::process::exit(2)
                })
        })
        .collect();
    let widths = if widths.is_empty() {
        vec![6, 8, 16, 24, 28, 31, 32, 48, 64, 96]
    } else {
        widths
    };
    let peak = {
        let t = Instant::now();
        let (flops, sink) = fma_burst(20_000_000);
        black_box(sink);
        flops as f64 / t.elapsed().as_secs_f64() / 1e9
    };
    println!("one-thread FMA peak: {peak:.1} GFLOP/s");
    println!(
        "width  points    GFLOP/s  of peak  sine: separate ns/elt  fused ns/elt  separate/fused"
    );
    let n: usize = std::env::var("POINTS")
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or(256);
    for w in widths {
        let weights: Vec<f32> = (0..w * w)
            .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.01)
            .collect();
        let bias = vec![0.1f32; w];
        let x: Vec<f32> = (0..w * n)
            .map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.1)
            .collect();
        let mut y = vec![0.0f32; w * n];
        let reps = (2e9 / (2.0 * (w * w * n) as f64)).ceil() as usize;
        let product = |y: &mut [f32]| {
            let (wm, xm) = (
                Mat::rm(black_box(&weights), w, w),
                Mat::rm(black_box(&x), w, n),
            );
            dense(wm, &bias, xm, MatMut::rm(y, w, n));
        };
        let t = Instant::now();
        for _ in 0..reps {
            product(&mut y);
            black_box(&mut y);
        }
        let rate = 2.0 * (w * w * n * reps) as f64 / t.elapsed().as_secs_f64() / 1e9;
        // The sine layer both ways, best of 5 alternating rounds.
        let mut best = [f64::INFINITY; 2];
        for _ in 0..5 {
            for (fused, b) in best.iter_mut().enumerate() {
                let t = Instant::now();
                for _ in 0..reps / 2 {
                    if fused == 0 {
                        product(&mut y);
                        sin_in_place(&mut y);
                    } else {
                        let (wm, xm) = (
                            Mat::rm(black_box(&weights), w, w),
                            Mat::rm(black_box(&x), w, n),
                        );
                        dense_then(wm, &bias, xm, MatMut::rm(&mut y, w, n), End::Sine);
                    }
                    black_box(&mut y);
                }
                *b = b.min(t.elapsed().as_secs_f64() * 1e9 / ((reps / 2).max(1) * w * n) as f64);
            }
        }
        println!(
            "{w:>5}  {n:>6}  {rate:>9.1}  {:>6.1}%  {:>21.3}  {:>12.3}  {:>14.3}",
            100.0 * rate / peak,
            best[0],
            best[1],
            best[0] / best[1]
        );
    }
}
