//! A synthetic grid with a turbulence-like spectrum, for measuring compressors on data whose
//! structure is not separable: `N³` float32 samples of a sum of `M` random Fourier modes
//! `a_m cos(2π k_m · x + φ_m)` over `x ∈ [0, 1)³`, with wavenumbers `|k|` log-uniform between 1
//! and `N / 4` cycles across the box in random directions and amplitudes `|k|^(−1/3)` times a
//! standard normal, so that the energy per unit wavenumber falls as `k^(−5/3)` (Kolmogorov's
//! inertial range). Unlike `bench/gen_grid.py` (a dozen plane waves and separable Gaussian
//! bumps, which a Tucker decomposition such as TTHRESH reconstructs almost exactly), a few
//! thousand modes in random directions leave the field of full multilinear rank.
//!
//! ```text
//! cargo run --release -p nif-train --example gen_turbulence -- --n 160 --out turb160.npy
//!     [--modes 2000] [--seed 0]
//! ```
//! The output is a NumPy `.npy` file (`<f4`, shape `(N, N, N)`, x fastest), which `nif compress`
//! and `nif baselines` both read.

// Only the flag parser of the training examples' helpers is used here.
#[allow(dead_code)]
mod common;

use std::f64::consts::TAU;
use std::io::Write;

use common::{AnyResult, Flags};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

/// One Fourier mode: its wavenumber (cycles across the box), amplitude and phase.
struct Mode {
    k: [f64; 3],
    amplitude: f64,
    phase: f64,
}

/// A standard normal (Box–Muller).
fn normal(rng: &mut Pcg64) -> f64 {
    let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
    (-2.0 * u.ln()).sqrt() * (TAU * v).cos()
}

/// `M` modes drawn as the module docs say.
fn modes(count: usize, k_max: f64, seed: u64) -> Vec<Mode> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let d = loop {
                let d = [0; 3].map(|_| normal(&mut rng));
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if n > 1e-9 {
                    break d.map(|x| x / n);
                }
            };
            let magnitude = k_max.powf(rng.random::<f64>());
            Mode {
                k: d.map(|x| x * magnitude),
                amplitude: magnitude.powf(-1.0 / 3.0) * normal(&mut rng),
                phase: TAU * rng.random::<f64>(),
            }
        })
        .collect()
}

fn main() -> AnyResult<()> {
    let flags = Flags::from_args();
    let number = |k: &str, d: &str| -> AnyResult<u64> {
        let v = flags.get(k, d);
        v.parse()
            .map_err(|_| format!("--{k} {v}: expected a whole number").into())
    };
    let n = number("n", "160")? as usize;
    let count = number("modes", "2000")? as usize;
    let seed = number("seed", "0")?;
    let out = flags
        .opt("out")
        .ok_or("--out FILE.npy is required")?
        .clone();
    // The grid is built in memory (4 n³ bytes, and n² f64 a thread): 1024³ is 4 GiB.
    if !(2..=1024).contains(&n) {
        return Err(format!("--n {n}: must lie in 2..=1024 (the grid is held in memory)").into());
    }
    let modes = modes(count, (n as f64 / 4.0).max(1.0), seed);
    let h = 1.0 / n as f64;
    // Each z-slice on its own thread; along x each mode's phase turns by a fixed angle, so a row
    // costs one complex multiply per mode and sample instead of a cosine.
    let slices: Vec<Vec<f32>> = (0..n)
        .into_par_iter()
        .map(|kz| {
            let mut slice = vec![0.0f32; n * n];
            let mut row = vec![0.0f64; n];
            for jy in 0..n {
                row.iter_mut().for_each(|v| *v = 0.0);
                for m in &modes {
                    let theta = TAU * (m.k[1] * jy as f64 + m.k[2] * kz as f64) * h + m.phase;
                    let (mut s, mut c) = theta.sin_cos();
                    let (ws, wc) = (TAU * m.k[0] * h).sin_cos();
                    for v in row.iter_mut() {
                        *v += m.amplitude * c;
                        (c, s) = (c * wc - s * ws, s * wc + c * ws);
                    }
                }
                for (o, &v) in slice[jy * n..(jy + 1) * n].iter_mut().zip(&row) {
                    *o = v as f32;
                }
            }
            slice
        })
        .collect();
    let header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({n}, {n}, {n}), }}");
    // The header, with its newline, pads the preamble to a multiple of 64 bytes.
    let pad = 63 - (10 + header.len()) % 64;
    let header = format!("{header}{}\n", " ".repeat(pad));
    let mut f = std::io::BufWriter::new(std::fs::File::create(&out)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&u16::try_from(header.len())?.to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    for v in slices.iter().flatten() {
        f.write_all(&v.to_le_bytes())?;
    }
    f.flush()?;
    println!("{out}: {n}³ samples, {count} modes");
    Ok(())
}
