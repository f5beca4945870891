//! `nif info`: what a `.nif` file holds.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use nif_core::{DomainSdf, ValueField};

use crate::args::load_file;

/// Arguments of `nif info`.
#[derive(Args, Debug)]
pub(crate) struct InfoArgs {
    /// The .nif file.
    file: PathBuf,
    /// Print the whole metadata document as JSON instead.
    #[arg(long)]
    json: bool,
}

pub(crate) fn run(a: &InfoArgs) -> Result<()> {
    let file = load_file(&a.file)?;
    let s = &file.scene;
    let bytes = std::fs::metadata(&a.file)?.len();
    // `load_file` verified it, where the file has one.
    let checksum = std::fs::read(&a.file)
        .ok()
        .and_then(|b| nif_core::weights::stored_checksum(&b));
    // Files record their source's bytes (older ones their own size and byte ratio, which may be
    // a few bytes off): the byte ratio is against the length on disk.
    let byte_ratio = file.meta.metrics["source_bytes"]
        .as_u64()
        .filter(|_| bytes > 0)
        .map(|src| src as f64 / bytes as f64);
    if a.json {
        let (vp, dp) = file.parameters();
        let v = serde_json::json!({
            "file": a.file.display().to_string(),
            "bytes": bytes,
            "byte_ratio": byte_ratio,
            "checksum": checksum,
            "value_parameters": vp,
            "domain_parameters": dp,
            "normalisation": s.norm,
            "iso": s.iso,
            "lipschitz": s.lipschitz,
            "step_delta": s.step_delta,
            "lipschitz_bricks": s.bricks.as_ref().map(|b| serde_json::json!({
                "per_axis": b.per_axis(),
                "max_bound": b.max_bound(),
            })),
            "provenance": file.meta.provenance,
            "training": file.meta.training,
            "metrics": file.meta.metrics,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    match byte_ratio {
        Some(r) => println!(
            "{}: {bytes} bytes (byte ratio {r:.1}× against the source's {} bytes)",
            a.file.display(),
            file.meta.metrics["source_bytes"]
        ),
        None => println!("{}: {bytes} bytes", a.file.display()),
    }
    match &s.value {
        ValueField::Net(n) => println!(
            "value network: {} parameters — Fourier L = {}, width {}, {} residual blocks, ω0 = {}",
            n.parameters(),
            n.spec.fourier,
            n.spec.width,
            n.spec.blocks,
            n.spec.omega0
        ),
        ValueField::Analytic(f) => println!("value field: analytic {f:?}"),
    }
    match &s.domain {
        DomainSdf::Net(n) => println!(
            "domain network: {} parameters — {} ReLU layers of width {}",
            n.parameters(),
            n.spec.hidden_layers,
            n.spec.width
        ),
        DomainSdf::Analytic(f) => println!("domain: analytic {f:?}"),
    }
    println!(
        "normalisation: centre {:?}, radius {}, values [{}, {}]",
        s.norm.centre, s.norm.radius, s.norm.vmin, s.norm.vmax
    );
    println!(
        "isovalue {} · L = {} · δ = {} (normalised units)",
        s.iso, s.lipschitz, s.step_delta
    );
    if let Some(b) = &s.bricks {
        // How much the bricks can lengthen a step: the flattest and the steepest brick against L.
        let bounds = b.bounds();
        let min = bounds.iter().copied().fold(f32::INFINITY, f32::min);
        println!(
            "local Lipschitz bricks: {n}³ (about {} bytes), bounds {min} … {} (L × {:.2} … {:.2})",
            nif_core::weights::bricks_bytes(b.per_axis()),
            b.max_bound(),
            min / s.lipschitz.max(f32::MIN_POSITIVE),
            b.max_bound() / s.lipschitz.max(f32::MIN_POSITIVE),
            n = b.per_axis(),
        );
    }
    match &checksum {
        Some(c) => println!("checksum: CRC-32 {c}, verified"),
        None => println!("checksum: none (written by a nif that stored none; loaded unchecked)"),
    }
    println!("precision: {:?}", file.meta.precision);
    if let Some(q) = &file.meta.quantisation {
        println!(
            "quantised: {}-bit codebooks for {}",
            q.bits,
            q.layers.join(", ")
        );
    }
    for (k, v) in [
        ("provenance", &file.meta.provenance),
        ("training", &file.meta.training),
        ("metrics", &file.meta.metrics),
    ] {
        if !v.is_null() && v.as_object().is_none_or(|o| !o.is_empty()) {
            println!("{k}: {v}");
        }
    }
    Ok(())
}
