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

/// `nif compress disk_out_ref.vtu --field Temp --ratio 50` at test size (300 steps, 10⁵ SDF
/// samples) into `dir/d.nif`; its JSON summary.
pub(crate) fn compress_disk(dir: &Path) -> serde_json::Value {
    let src = data("disk_out_ref.vtu");
    let o = nif(
        dir,
        &[
            "compress",
            &src,
            "--field",
            "Temp",
            "--ratio",
            "50",
            "--steps",
            "300",
            "--sdf-samples",
            "100000",
            "-o",
            "d.nif",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice(&o.stdout).expect("compress JSON")
}

/// A 16³ float32 grid (a smooth, non-constant field) as an `.npy` file at `path`.
pub(crate) fn write_grid(path: &Path) {
    let n = 16usize;
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({n}, {n}, {n}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for i in 0..n * n * n {
        let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
        let v = ((x as f32 * 0.4).sin() + (y as f32 * 0.3).cos() + z as f32 * 0.05).to_le_bytes();
        out.extend_from_slice(&v);
    }
    std::fs::write(path, out).expect("write the grid");
}
