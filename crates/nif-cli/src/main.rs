//! `nif`: compress volumetric data into two tiny neural networks and render isosurfaces straight
//! from them. This binary only parses arguments and prints; the work lives in the library crates.

mod args;
mod compress;
mod info;
mod render;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Compress volumetric scientific data into neural networks and ray-march isosurfaces from them.
#[derive(Parser, Debug)]
#[command(name = "nif", version, about, long_about = None, propagate_version = true)]
struct Cli {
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
    /// Describe a .nif file: networks, normalisation, isovalue, L, δ, provenance and metrics.
    Info(info::InfoArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => render::run(&a),
        Command::Info(a) => info::run(&a),
        Command::Compress(a) => compress::run(&a),
        Command::Demo(a) => compress::demo(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
