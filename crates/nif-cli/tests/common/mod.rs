//! What every test of the real `nif` binary needs: run it in a folder, read what it said, find
//! the shared datasets.

#![allow(dead_code, reason = "each test file uses its own part")]

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

/// Runs `nif ARGS…` in `dir`.
pub(crate) fn nif(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nif"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run nif")
}

/// Runs `nif ARGS…` in `dir`, which must succeed (else what it said is the panic message).
#[track_caller]
pub(crate) fn nif_ok(dir: &Path, args: &[&str]) -> Output {
    let o = nif(dir, args);
    assert!(o.status.success(), "{}", text(&o));
    o
}

/// Runs `nif ARGS…` in `dir`, which must fail with a message that contains `want`.
#[track_caller]
pub(crate) fn nif_fails(dir: &Path, args: &[&str], want: &str) {
    let o = nif(dir, args);
    assert!(
        !o.status.success() && text(&o).contains(want),
        "{}",
        text(&o)
    );
}

/// `nif eval NIF --source SOURCE ARGS…` in `dir`, which must succeed.
#[track_caller]
pub(crate) fn eval(dir: &Path, nif_file: &str, source: &str, args: &[&str]) -> Output {
    nif_ok(
        dir,
        &[&["eval", nif_file, "--source", source][..], args].concat(),
    )
}

/// Its stdout then stderr, as text.
pub(crate) fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Its stdout, as JSON.
pub(crate) fn stdout_json(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(o)))
}

/// A JSON file.
pub(crate) fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).expect("read the JSON file")).expect("JSON")
}

/// `v[k]`, which must be a number.
pub(crate) fn num(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("{k} is not a number in {v}"))
}

/// A dataset of `../shared/data`; a missing one fails the test with the layout the tests expect,
/// not a bare "no such file" from the command under test.
pub(crate) fn data(name: &str) -> String {
    let path = format!("{}/../../../shared/data/{name}", env!("CARGO_MANIFEST_DIR"));
    assert!(
        Path::new(&path).is_file(),
        "the test dataset {path} is missing: the tests read `../shared/data` beside the \
         repository's checkout (clone the repository next to the `shared` folder)"
    );
    path
}

/// `nif compress disk_out_ref.vtu --field Temp --ratio 50 --domain neural` at test size (300
/// steps, 10⁵ SDF samples) into `dir/d.nif`; its JSON summary. The domain is asked for: at 300
/// steps the network is worse than the bounding box, which `--domain auto` would then take.
pub(crate) fn compress_disk(dir: &Path) -> Value {
    let src = data("disk_out_ref.vtu");
    let o = nif_ok(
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
            "--domain",
            "neural",
            "-o",
            "d.nif",
            "--json",
        ],
    );
    stdout_json(&o)
}

/// [`compress_disk`] in a fresh folder: the folder, the source's path and the JSON summary.
pub(crate) fn disk_in_tempdir() -> (tempfile::TempDir, String, Value) {
    let dir = tempfile::tempdir().expect("tempdir");
    let summary = compress_disk(dir.path());
    (dir, data("disk_out_ref.vtu"), summary)
}

/// A 16³ float32 grid (a smooth, non-constant field) as an `.npy` file at `path` (C order, x
/// fastest).
pub(crate) fn write_grid(path: &Path) {
    write_npy_grid(path, 16, |x, y, z| {
        (x as f32 * 0.4).sin() + (y as f32 * 0.3).cos() + z as f32 * 0.05
    });
}

/// An `n³` float32 grid of `f(x, y, z)` as an `.npy` file at `path` (C order, x fastest).
pub(crate) fn write_npy_grid(path: &Path, n: usize, f: impl Fn(usize, usize, usize) -> f32) {
    use npyz::WriterBuilder as _;
    let mut out = Vec::new();
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[n as u64; 3])
        .writer(&mut out)
        .begin_nd()
        .expect("an npy writer");
    writer
        .extend((0..n * n * n).map(|i| f(i % n, (i / n) % n, i / (n * n))))
        .expect("write the grid's values");
    writer.finish().expect("finish the grid");
    std::fs::write(path, out).expect("write the grid");
}
