//! What every test of the real `nif` binary needs: run it in a folder, read what it said, find
//! the shared datasets.

#![allow(dead_code, reason = "each test file uses its own part")]

use std::path::Path;
use std::process::{Command, Output};

/// Runs `nif ARGS…` in `dir`.
pub(crate) fn nif(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nif"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run nif")
}

/// Its stdout then stderr, as text.
pub(crate) fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A dataset of `../shared/data`.
pub(crate) fn data(name: &str) -> String {
    format!("{}/../../../shared/data/{name}", env!("CARGO_MANIFEST_DIR"))
}
