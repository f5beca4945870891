//! A sine layer's cost, the product then the element-wise sine against the sine fused into the
//! panel kernel (`End::Sine`), on one thread: `cargo run --release -p nif-kernels --example
//! fused_rate [-- WIDTH...]`. Prints nanoseconds per output element for both.

use std::hint::black_box;
use std::time::Instant;

use nif_kernels::gemm::{End, Mat, MatMut, dense, dense_then};
use nif_kernels::simd::sin_in_place;

fn main() {
    let widths: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("widths are integers"))
        .collect();
    let widths = if widths.is_empty() {
        vec![6, 16, 28, 31, 64, 96]
    } else {
        widths
    };
    let n = 256;
    println!("width  separate ns/elt  fused ns/elt  separate/fused");
    for w in widths {
        let weights: Vec<f32> = (0..w * w)
            .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1)
            .collect();
        let bias = vec![0.1f32; w];
        let x: Vec<f32> = (0..w * n)
            .map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.1)
            .collect();
        let mut y = vec![0.0f32; w * n];
        let reps = (1e9 / (2.0 * (w * w * n) as f64)).ceil() as usize;
        let mut best = [f64::INFINITY; 2];
        for _ in 0..5 {
            for (f, b) in best.iter_mut().enumerate() {
                let t = Instant::now();
                for _ in 0..reps {
                    let (wm, xm) = (
                        Mat::rm(black_box(&weights), w, w),
                        Mat::rm(black_box(&x), w, n),
                    );
                    if f == 0 {
                        dense(wm, &bias, xm, MatMut::rm(&mut y, w, n));
                        sin_in_place(&mut y);
                    } else {
                        dense_then(wm, &bias, xm, MatMut::rm(&mut y, w, n), End::Sine);
                    }
                    black_box(&mut y);
                }
                *b = b.min(t.elapsed().as_secs_f64() * 1e9 / (reps * w * n) as f64);
            }
        }
        println!(
            "{w:>5}  {:>15.3}  {:>12.3}  {:>14.3}",
            best[0],
            best[1],
            best[0] / best[1]
        );
    }
}
