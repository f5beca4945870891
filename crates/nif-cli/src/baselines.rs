//! `nif baselines`: SZ3, ZFP, SPERR and TTHRESH on a dataset's values at nif's compression
//! ratios, in one run, with nif's own metrics ([`nif_eval::baselines`]); this module parses the
//! arguments and prints the rows. Built only with the `baselines` feature; without it the
//! command says how to get it.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

/// Arguments of `nif baselines`.
#[derive(Args, Debug)]
pub(crate) struct BaselinesArgs {
    /// The dataset (.vti, .vtu, .vts, .vtr, .vtk, .npy, .raw/.bin with --dims and --dtype): a grid is
    /// compressed as its 3-D array, unstructured data as its value array in file order
    /// (coordinates counted in `byte_ratio`).
    input: PathBuf,
    /// Point array (default: the first, as `nif compress`).
    #[arg(long)]
    field: Option<String>,
    #[command(flatten)]
    raw: crate::args::RawArgs,
    /// Ratios γ (samples per f32 parameter, as `nif compress --ratio`): the values get 4 n / γ
    /// bytes.
    #[arg(long, default_value = "25,50,100,200", value_delimiter = ',')]
    ratios: Vec<f64>,
    /// Methods to run (comma-separated): sz3, zfp, sperr, tthresh.
    #[arg(long, default_value = "sz3,zfp,sperr,tthresh", value_delimiter = ',')]
    methods: Vec<String>,
    /// Print the rows as a JSON array (keys method, ratio_target, ratio, bytes, byte_ratio,
    /// psnr_db, max_abs_error, mean_abs_error, compress_seconds, setting, error); `nif chart
    /// psnr` reads it.
    #[arg(long)]
    json: bool,
}

#[cfg(not(feature = "baselines"))]
pub(crate) fn run(_: &BaselinesArgs) -> Result<()> {
    anyhow::bail!(
        "this nif was built without the `baselines` feature; rebuild with \
         `cargo build --release -p nif-cli --features baselines` (needs cmake, libclang-dev and \
         libzstd-dev)"
    )
}

#[cfg(feature = "baselines")]
pub(crate) fn run(a: &BaselinesArgs) -> Result<()> {
    use nif_eval::baselines::{self, Method};

    let methods = a
        .methods
        .iter()
        .map(|m| m.parse::<Method>())
        .collect::<Result<Vec<_>, _>>()?;
    let read = nif_train::readers::ReadOptions {
        field: a.field.clone(),
        raw: a.raw.layout()?,
    };
    let ds = baselines::read_dataset(&a.input, &read)?;
    let bar = (!a.json).then(|| {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_message(format!(
            "{} × {} ratios on {} values of {}",
            methods.len(),
            a.ratios.len(),
            ds.values.len(),
            ds.field
        ));
        b.enable_steady_tick(std::time::Duration::from_millis(120));
        b
    });
    let rows = baselines::run(&ds, &a.ratios, &methods)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{} ({}, {} values, {})",
        a.input.display(),
        ds.field,
        ds.values.len(),
        rows.first().map_or("", |r| r.layout.as_str())
    );
    println!(
        "{:<8} {:>7} {:>8} {:>10} {:>8} {:>9} {:>10} {:>8}  setting",
        "method", "γ asked", "γ", "bytes", "bytes×", "PSNR dB", "max |e|", "comp s"
    );
    for r in &rows {
        match &r.error {
            Some(e) => println!("{:<8} {:>7} —  {e}", r.method, r.ratio_target),
            None => println!(
                "{:<8} {:>7} {:>8.1} {:>10} {:>8.2} {:>9.2} {:>10.5} {:>8.3}  {}",
                r.method,
                r.ratio_target,
                r.ratio,
                r.bytes,
                r.byte_ratio,
                r.psnr_db,
                r.max_abs_error,
                r.compress_seconds,
                r.setting
            ),
        }
    }
    Ok(())
}
