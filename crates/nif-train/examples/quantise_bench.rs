//! Trains one value network, then quantises copies of it every way asked and prints one JSON line
//! per variant: bits, fine-tune steps and rate, whether the first layer is quantised too, PSNR
//! over every sample and the file's bytes. One float network for all variants, so the table
//! shows what quantisation does and not the spread between training runs (BENCHMARKS.md,
//! "Quantised weights").
//!
//! ```text
//! cargo run --profile ci -p nif-train --example quantise_bench -- FILE [--ratio 50]
//!     [--steps 20000] [--bits 8,6,5,4] [--fine-tune 0,500,2000,5000] [--lr 0.05,0.1,0.3]
//!     [--mode latent,from-entries,frozen] [--first] [--fourier 10] [--threads 0]
//! ```

use std::collections::HashMap;
use std::path::PathBuf;

use nif_core::weights::{NifFile, Quantisation};
use nif_core::{Scene, ValueField, ValueNet};
use nif_train::compress::tangle_grid;
use nif_train::preprocess::{PrepareOptions, prepare};
use nif_train::readers::{ReadOptions, read};
use nif_train::train::quantise::{FineTune, Storage, fine_tune_config, quantise_value};
use nif_train::train::{
    Role, Silent, TrainConfig, TrainPreset, train_value, value_metrics, value_spec_for,
};

type AnyResult<T> = Result<T, Box<dyn std::error::Error>>;

fn list<T: std::str::FromStr>(s: &str) -> Vec<T> {
    s.split(',').filter_map(|x| x.trim().parse().ok()).collect()
}

fn main() -> AnyResult<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let file = args
        .first()
        .ok_or("usage: quantise_bench FILE [flags]")?
        .clone();
    let mut flags: HashMap<String, String> = HashMap::new();
    let mut first = false;
    let mut i = 1;
    while i < args.len() {
        if args[i] == "--first" {
            first = true;
            i += 1;
            continue;
        }
        let v = args.get(i + 1).ok_or("a flag without a value")?;
        flags.insert(args[i].trim_start_matches("--").to_string(), v.clone());
        i += 2;
    }
    let get = |k: &str, d: &str| flags.get(k).cloned().unwrap_or_else(|| d.to_string());
    let ds = if file == "tangle" {
        tangle_grid(64)
    } else {
        read(&PathBuf::from(&file), &ReadOptions::default())?
    };
    let prep = prepare(&ds, &PrepareOptions::default())?;
    let n = prep.values.len();
    let ratio: f64 = get("ratio", "50").parse()?;
    let fourier: u32 = get("fourier", "10").parse()?;
    let budget = nif_core::nets::budget_for_ratio(n, 1, ratio)?;
    let spec = value_spec_for(TrainPreset::Default, budget, fourier)?;
    let mut cfg = TrainConfig::preset(TrainPreset::Default, Role::Value, n, spec.parameters());
    cfg.max_steps = Some(get("steps", "20000").parse()?);
    cfg.threads = get("threads", "0").parse()?;
    let mut net = ValueNet::init(spec, 0)?;
    let t = std::time::Instant::now();
    train_value(
        &mut net,
        &prep.points,
        &prep.values,
        &cfg,
        None,
        &mut Silent,
    )?;
    let f32_psnr = value_metrics(&net, &prep.points, &prep.values)?.psnr_db;
    let bytes = |net: &ValueNet, storage: Storage, q: Option<Quantisation>| -> AnyResult<usize> {
        let scene = Scene {
            value: ValueField::Net(net.clone()),
            ..Scene::tangle()
        };
        let mut f = NifFile::new(scene, storage.precision);
        f.meta.quantisation = q;
        Ok(f.to_bytes()?.len())
    };
    println!(
        "{}",
        serde_json::json!({"variant": "f32", "parameters": spec.parameters(), "width": spec.width,
            "blocks": spec.blocks, "psnr_db": f32_psnr, "bytes": bytes(&net, Storage::F32, None)?,
            "train_seconds": t.elapsed().as_secs_f64()})
    );
    let mut f16 = net.clone();
    let s16 = Storage::from_bits(16)?;
    quantise_value(
        &mut f16,
        &Quantisation {
            bits: 1,
            layers: vec![],
        },
        s16.precision,
        &prep.points,
        &prep.values,
        None,
        &mut Silent,
    )?;
    println!(
        "{}",
        serde_json::json!({"variant": "f16", "psnr_db": value_metrics(&f16, &prep.points, &prep.values)?.psnr_db,
            "bytes": bytes(&f16, s16, None)?})
    );
    for bits in list::<u32>(&get("bits", "8,6,5,4")) {
        let storage = Storage::from_bits(bits)?;
        let mut q = storage
            .quantisation(Some(&spec), None)
            .ok_or("bits ≤ 12 quantise")?;
        if first {
            q.layers.insert(0, "value.first".into());
        }
        let modes: Vec<FineTune> = get("mode", "from-entries")
            .split(',')
            .map(|m| match m {
                "latent" => FineTune::Latent,
                "frozen" => FineTune::Frozen,
                _ => FineTune::FromEntries,
            })
            .collect();
        for steps in list::<usize>(&get("fine-tune", "0,500,2000,5000")) {
            for lr in list::<f32>(&get("lr", "0.1")) {
                for &mode in &modes {
                    let mut qn = net.clone();
                    // `nif compress`'s fine-tune, at the peak rate asked for.
                    let ft = (steps > 0).then(|| TrainConfig {
                        lr: cfg.lr * lr,
                        ..fine_tune_config(&cfg, n, steps)
                    });
                    let t = std::time::Instant::now();
                    let r = quantise_value(
                        &mut qn,
                        &q,
                        storage.precision,
                        &prep.points,
                        &prep.values,
                        ft.as_ref().map(|c| (c, mode)),
                        &mut Silent,
                    )?;
                    let psnr = value_metrics(&qn, &prep.points, &prep.values)?.psnr_db;
                    println!(
                        "{}",
                        serde_json::json!({"variant": "quantised", "bits": bits, "first": first,
                        "mode": format!("{mode:?}"),
                        "fine_tune": steps, "lr_fraction": lr, "psnr_db": psnr,
                        "bytes": bytes(&qn, storage, Some(q.clone()))?,
                        "codebooks": r.codebook_sizes, "seconds": t.elapsed().as_secs_f64()})
                    );
                }
            }
        }
    }
    Ok(())
}
