//! The `nif` command-line tool as a library: the binary (`src/main.rs`) parses its arguments into
//! a [`Cli`] and hands it to [`run`]; the integration tests reach the viewer's state machine
//! (`view`) without opening a window and without including its source files.
//!
//! Not an API to embed: the library crates are (`nif-core`, `nif-render`, `nif-train`, `nif-eval`). What is
//! public here exists for the binary and for this crate's tests; everything the tests reach is
//! `#[doc(hidden)]`, the rest is private to the crate.

mod args;
mod baselines;
mod bench;
mod chart;
mod compress;
mod eval;
mod info;
mod render;
#[doc(hidden)]
pub mod view;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// Compress volumetric scientific data into neural networks and ray-march isosurfaces from them.
#[derive(Parser, Debug)]
#[command(name = "nif", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render an isosurface of a scene (the built-in tangle-cube or a .nif file) to PNG, with
    /// optional step heat map, OpenEXR depth/steps and a stats JSON.
    Render(render::RenderArgs),
    /// Compress a dataset into a .nif file: a value network and, where the domain is not a
    /// complete grid, a neural SDF of its boundary.
    Compress(compress::CompressArgs),
    /// Compress the tangle-cube sampled on a grid into ~700 parameters and render it: the
    /// whole pipeline in about a minute.
    Demo(compress::DemoArgs),
    /// Benchmark every mode on every backend asked for, from N cameras on a Fibonacci sphere:
    /// queries per pixel, reduction against baseline, queries/s, median frame time, GFLOP/s.
    Bench(bench::BenchArgs),
    /// Describe a .nif file: networks, normalisation, isovalue, L, δ, provenance and metrics.
    Info(info::InfoArgs),
    /// Measure a .nif file against its source: value PSNR and errors, domain sign accuracy, IoU
    /// and Chamfer distance, and image IoU, depth error and colour PSNR against ground-truth
    /// renders from several cameras.
    Eval(eval::EvalArgs),
    /// Compress a dataset's values with SZ3, ZFP, SPERR and TTHRESH at nif's ratios and measure
    /// them as nif measures itself (needs the `baselines` feature).
    Baselines(baselines::BaselinesArgs),
    /// Draw charts: `psnr` (PSNR against compression ratio per method), `cost` (queries per
    /// pixel and frame time against image error per mode), `heatmap` (baseline and combined step
    /// heat maps side by side, Fig. 9). PNG or SVG by the output's extension.
    Chart(chart::ChartArgs),
    /// Open an interactive preview window with progressive level of detail (needs a display;
    /// `--screenshot` saves what it shows and exits).
    View(view::ViewArgs),
}

/// Runs the command `cli` names. The error carries its causes: print it with `{:#}`.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(a) => render::run(&a),
        Command::Info(a) => info::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Chart(a) => chart::run(&a),
        Command::Baselines(a) => baselines::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::Compress(a) => compress::run(&a),
        Command::Demo(a) => compress::demo(&a),
        Command::View(a) => view::run(&a),
    }
}
