//! `nif`: compress volumetric data into two tiny neural networks and render isosurfaces straight
//! from them. This binary only parses arguments, runs the command in the `nif_cli` library and
//! prints what went wrong; the work lives in the library crates.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    match nif_cli::run(nif_cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
