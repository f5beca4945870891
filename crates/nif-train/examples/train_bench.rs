//! Trains a value network on a 64³ grid and prints one JSON line: shape, steps, seconds,
//! samples/s and PSNR over every sample. Used by `bench/train_throughput.sh` and the preset
//! measurements in BENCHMARKS.md.
//!
//! ```text
//! cargo run --release -p nif-train --example train_bench -- [--data gauss|tangle|FILE.vti]
//!     [--ratio 50] [--preset default|paper] [--blocks N] [--batch B] [--steps S | --epochs E]
//!     [--half-life-steps H | --half-life-epochs H | --cosine F] [--lr LR] [--threads 2]
//!     [--fourier 10] [--omega 30] [--seed 0] [--init-seed 0]
//! ```
//! Normalisation as `shared/bench/peer_train.py`: the box's circumscribed sphere, values min–max
//! to [−1, 1], so the PSNRs compare with the peer's.

mod common;

use std::path::Path;

use common::{AnyResult, Flags};
use nif_core::nets::budget_for_ratio;
use nif_core::{ValueNet, ValueNetSpec};
use nif_train::train::{
    Control, Progress, Role, TrainConfig, train_value, value_metrics, value_spec_for,
};

/// A scalar grid: dims and values, x fastest.
fn load_vti(path: &Path) -> AnyResult<([usize; 3], Vec<f64>)> {
    use vtkio::model::{Attribute, DataSet, Extent, IOBuffer, Piece};
    let vtk = vtkio::Vtk::import(path)?;
    let DataSet::ImageData { extent, pieces, .. } = vtk.data else {
        return Err("not image data".into());
    };
    let dims = match extent {
        Extent::Ranges(r) => [0, 1, 2].map(|i| (r[i].end() - r[i].start() + 1) as usize),
        Extent::Dims(d) => d.map(|v| v as usize),
    };
    let piece = pieces.into_iter().next().ok_or("no piece")?;
    let data = match piece {
        Piece::Inline(p) => p.data,
        _ => return Err("only inline pieces".into()),
    };
    let attr = data.point.into_iter().next().ok_or("no point data")?;
    let Attribute::DataArray(arr) = attr else {
        return Err("field attribute".into());
    };
    let v: Vec<f64> = match arr.data {
        IOBuffer::F32(v) => v.into_iter().map(f64::from).collect(),
        IOBuffer::F64(v) => v,
        IOBuffer::U8(v) => v.into_iter().map(f64::from).collect(),
        other => return Err(format!("unsupported array type {:?}", other.scalar_type()).into()),
    };
    let comps = v.len() / (dims[0] * dims[1] * dims[2]);
    let v = if comps > 1 {
        v.chunks(comps)
            .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
            .collect()
    } else {
        v
    };
    Ok((dims, v))
}

/// Synthetic 64³ fields on [−1, 1]³.
fn synthetic(kind: &str) -> AnyResult<([usize; 3], Vec<f64>)> {
    let n = 64;
    let mut v = Vec::with_capacity(n * n * n);
    // 16 Gaussians with widths 0.08–0.35, fixed pseudo-random placement.
    let mut s = 12345u64;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let gauss: Vec<[f64; 5]> = (0..16)
        .map(|_| {
            [
                rnd() * 1.6 - 0.8,
                rnd() * 1.6 - 0.8,
                rnd() * 1.6 - 0.8,
                0.08 + rnd() * 0.27,
                rnd() * 2.0 - 1.0,
            ]
        })
        .collect();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [i, j, k].map(|c| -1.0 + 2.0 * c as f64 / (n - 1) as f64);
                v.push(match kind {
                    "tangle" => p.iter().map(|x| x.powi(4) - x * x).sum(),
                    _ => gauss
                        .iter()
                        .map(|g| {
                            let d2 = (p[0] - g[0]).powi(2)
                                + (p[1] - g[1]).powi(2)
                                + (p[2] - g[2]).powi(2);
                            g[4] * (-d2 / (2.0 * g[3] * g[3])).exp()
                        })
                        .sum(),
                });
            }
        }
    }
    if kind != "tangle" && kind != "gauss" {
        return Err(format!("unknown synthetic field {kind}").into());
    }
    Ok(([n; 3], v))
}

fn main() -> AnyResult<()> {
    let flags = Flags::from_args();
    let get = |k: &str, d: &str| flags.get(k, d);
    let data = get("data", "gauss");
    let (dims, raw) = if data.ends_with(".vti") {
        load_vti(Path::new(&data))?
    } else {
        synthetic(&data)?
    };
    // Normalisation of peer_train.py: the box's sphere; values min–max to [−1, 1].
    let (lo, hi) = raw
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let targets: Vec<f32> = raw
        .iter()
        .map(|&v| (2.0 * (v - lo) / (hi - lo) - 1.0) as f32)
        .collect();
    let half = dims.map(|d| (d as f64 - 1.0) / 2.0);
    let r = (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt();
    let mut points = Vec::with_capacity(targets.len());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = [i, j, k];
                points.push([0, 1, 2].map(|c| ((p[c] as f64 - half[c]) / r) as f32));
            }
        }
    }

    let preset = flags.preset();
    let ratio: f64 = get("ratio", "50").parse()?;
    let fourier: u32 = get("fourier", "10").parse()?;
    let budget = budget_for_ratio(targets.len(), 1, ratio)?;
    let mut spec = match flags.opt("blocks") {
        Some(b) => ValueNetSpec::widest(budget, b.parse()?, fourier, 30.0)?,
        None => value_spec_for(preset, budget, fourier)?,
    };
    spec.omega0 = get("omega", "30").parse()?;
    let mut cfg = TrainConfig::preset(preset, Role::Value, targets.len(), spec.parameters());
    flags.configure(&mut cfg)?;
    let mut net = ValueNet::init(spec, get("init-seed", "0").parse()?)?;
    let trace = get("trace", "0") == "1";
    let mut observer = |p: &Progress| {
        if trace {
            eprintln!(
                "step {:6} epoch {:3} lr {:.2e} loss {:.3e} psnr {:5.2} dB  {:.1} s",
                p.step, p.epoch, p.lr, p.loss, p.psnr_db, p.seconds
            );
        }
        Control::Continue
    };
    let report = train_value(&mut net, &points, &targets, &cfg, None, &mut observer)?;
    let m = if get("eval", "1") == "0" {
        nif_train::train::ValueMetrics {
            psnr_db: f64::NAN,
            mse: f64::NAN,
            max_abs_error: f64::NAN,
            mean_abs_error: f64::NAN,
        }
    } else {
        value_metrics(&net, &points, &targets)?
    };
    println!(
        "{{\"data\":{data:?},\"ratio\":{ratio},\"blocks\":{},\"width\":{},\"parameters\":{},\"batch\":{},\
         \"schedule\":\"{:?}\",\"lr\":{},\"steps\":{},\"epochs\":{:.2},\"threads\":{},\"seconds\":{:.3},\
         \"samples_per_s\":{:.0},\"psnr_db\":{:.2},\"max_abs_error\":{:.4}}}",
        spec.blocks,
        spec.width,
        spec.parameters(),
        cfg.batch,
        cfg.schedule,
        cfg.lr,
        report.steps,
        report.epochs,
        cfg.threads,
        report.seconds,
        report.samples_per_s,
        m.psnr_db,
        m.max_abs_error
    );
    Ok(())
}
