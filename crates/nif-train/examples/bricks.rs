//! Measures local Lipschitz bricks (`nif_train::bricks`) of an existing `.nif` file against its
//! source at several sizes, and writes a copy of the file with each: what `bench/bricks.sh`
//! runs to choose the default size and the safety factor (BENCHMARKS.md, "Local Lipschitz
//! bounds (step 8, item 1)").
//!
//! ```text
//! cargo run --release -p nif-train --example bricks -- SOURCE FILE.nif OUT_DIR [--field F]
//!     [--samples S] N...
//! ```
//!
//! `--samples S` samples the network at S points per brick (default: `BrickOptions::new`'s).
//! `SOURCE` is a dataset file, or `tangle:G` for the tangle-cube sampled on G³ (`nif demo`'s
//! source). One JSON line per N: bytes the bricks add, seconds, how tight the bricks are, the
//! query-ratio proxy ([`nif_train::bricks::query_ratio_proxy`]) and how much 8 times the network
//! samples per brick raise the sampled slope (inside the domain and outside), which the safety
//! factor must cover.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nif_core::weights::NifFile;
use nif_train::bricks::{BrickOptions, measure, network_slopes, query_ratio_proxy};
use nif_train::preprocess::{PrepareOptions, prepare};
use nif_train::readers::{ReadOptions, read_with_report};
use nif_train::tangle_grid;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut read = ReadOptions::default();
    if let Some(i) = args.iter().position(|a| a == "--field") {
        read.field = Some(args.get(i + 1).ok_or("--field needs a value")?.clone());
        args.drain(i..=i + 1);
    }
    let mut samples = None;
    if let Some(i) = args.iter().position(|a| a == "--samples") {
        samples = Some(args.get(i + 1).ok_or("--samples needs a value")?.parse()?);
        args.drain(i..=i + 1);
    }
    let [source, file, out, sizes @ ..] = &args[..] else {
        return Err("usage: bricks SOURCE FILE.nif OUT_DIR [--field F] [--samples S] N...".into());
    };
    let ds = match source.strip_prefix("tangle:") {
        Some(g) => tangle_grid(g.parse()?),
        None => read_with_report(Path::new(source), &read)?.0,
    };
    let prep = prepare(&ds, &PrepareOptions::default())?;
    let nif = NifFile::read(Path::new(file))?;
    let (a, b) = (nif.scene.norm, prep.norm);
    let close = |x: f32, y: f32| (x - y).abs() <= 1e-4 * (1.0 + x.abs().max(y.abs()));
    if !(close(a.radius, b.radius)
        && (0..3).all(|k| close(a.centre[k], b.centre[k]))
        && close(a.vmin, b.vmin)
        && close(a.vmax, b.vmax))
    {
        return Err(format!("{file} was not made from {source}: {a:?} vs {b:?}").into());
    }
    let plain = NifFile {
        scene: nif_core::Scene {
            bricks: None,
            ..nif.scene.clone()
        },
        meta: nif.meta.clone(),
    };
    let plain_bytes = plain.to_bytes()?.len();
    let stem = Path::new(file)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("scene");
    for n in sizes {
        let n: u32 = n.parse()?;
        let mut opts = BrickOptions::new(n);
        opts.samples = samples.unwrap_or(opts.samples);
        let t = Instant::now();
        let (bricks, report) = measure(&ds, &prep, &nif.scene, opts)?;
        let seconds = t.elapsed().as_secs_f64();
        // How far the sampled network slope is below a denser sample's (other points).
        let dense = network_slopes(&nif.scene, n, 8 * opts.samples);
        let (mut rise_in, mut rise_out, mut below) = (Vec::new(), Vec::new(), 0usize);
        for (i, &(d, outside)) in dense.iter().enumerate() {
            let rise = d / report.network[i].max(1e-12);
            if outside {
                rise_out.push(rise);
            } else {
                rise_in.push(rise);
            }
            below += usize::from(d > bricks.bounds()[i]);
        }
        // The median, 99th percentile and largest rise.
        let spread = |mut v: Vec<f32>| {
            v.sort_unstable_by(f32::total_cmp);
            let at = |q: f64| {
                v.get(((v.len() as f64 - 1.0) * q).round() as usize)
                    .copied()
            };
            [at(0.5), at(0.99), at(1.0)]
        };
        let (rise_in, rise_out) = (spread(rise_in), spread(rise_out));
        let mut with = plain.clone();
        with.scene.bricks = Some(bricks);
        let added = with.to_bytes()?.len() - plain_bytes;
        let proxy = query_ratio_proxy(&with.scene, 20_000);
        let path: PathBuf = Path::new(out).join(format!("{stem}-b{n}.nif"));
        with.write(&path)?;
        println!(
            "{}",
            serde_json::json!({
                "file": file, "per_axis": n, "bytes_added": added, "file_bytes": plain_bytes,
                "seconds": (seconds * 1000.0).round() / 1000.0,
                "samples_per_brick": opts.samples, "query_ratio_proxy": proxy,
                "dense_rise_inside_p50_p99_max": rise_in,
                "dense_rise_outside_p50_p99_max": rise_out,
                "bricks_below_dense": below, "report": report, "written": path,
            })
        );
    }
    Ok(())
}
