//! `nif`: compress volumetric data into two tiny neural networks and render isosurfaces straight
//! from them. This binary only parses arguments, runs the command in the `nif_cli` library and
//! prints what went wrong; the work lives in the library crates.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so `println!` into a closed pipe (`nif info f.nif | head -1`) would
    // panic with "failed printing to stdout". Restore the default that `cat` and `ls` have: the
    // process ends quietly when its reader goes away. No output file can be torn by it: every
    // one is written to a temporary file and renamed into place.
    sigpipe::reset();
    match nif_cli::run(nif_cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
