//! `nif baselines` through the real binary: SZ3, ZFP, SPERR and TTHRESH on the shared datasets at
//! nif's ratios, and their rows charted beside nif's own in `nif chart psnr`.

mod common;
use common::nif_fails;
#[cfg(feature = "baselines")]
use common::{data, nif_ok, text};
#[cfg(feature = "baselines")]
use std::path::Path;

#[cfg(not(feature = "baselines"))]
#[test]
fn without_the_feature_the_command_says_how_to_get_it() {
    let dir = tempfile::tempdir().unwrap();
    nif_fails(dir.path(), &["baselines", "x.vti"], "--features baselines");
}

#[cfg(feature = "baselines")]
fn rows(dir: &Path, args: &[&str]) -> Vec<serde_json::Value> {
    let o = nif_ok(dir, &[&["baselines"][..], args, &["--json"]].concat());
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
}

/// Hydrogen is a 128³ grid: every method reaches ratio 50 within its budget and is measured.
#[cfg(feature = "baselines")]
#[test]
fn hydrogen_every_method_within_budget_then_charted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let r = rows(d, &[&data("hydrogen.vti"), "--ratios", "50"]);
    assert_eq!(r.len(), 4);
    let n = 128.0 * 128.0 * 128.0;
    for row in &r {
        assert!(row["error"].is_null(), "{row}");
        let bytes = row["bytes"].as_f64().unwrap();
        assert!(bytes <= 4.0 * n / 50.0, "{row}");
        assert!(row["ratio"].as_f64().unwrap() >= 50.0, "{row}");
        // Hydrogen is smooth: every one of these compressors is far above 30 dB at ratio 50
        // (pysz's SZ3 gets 71 dB at ratio 100, ../shared/bench/README.md).
        assert!(row["psnr_db"].as_f64().unwrap() > 30.0, "{row}");
        assert_eq!(row["coordinate_bytes"].as_f64(), Some(0.0), "{row}");
    }
    std::fs::write(d.join("b.json"), serde_json::to_vec(&r).unwrap()).unwrap();
    nif_ok(d, &["chart", "psnr", "b.json", "-o", "psnr.png"]);
    assert!(std::fs::metadata(d.join("psnr.png")).unwrap().len() > 1000);
}

/// disk_out_ref is unstructured: values in file order, coordinates counted, TTHRESH refused
/// with a reason, and ZFP's 1-D floor (≥ 9 bits per 4 values) shows as a row, not a crash.
#[cfg(feature = "baselines")]
#[test]
fn disk_out_ref_file_order() {
    let dir = tempfile::tempdir().unwrap();
    let r = rows(
        dir.path(),
        &[
            &data("disk_out_ref.vtu"),
            "--field",
            "Temp",
            "--ratios",
            "8,50",
        ],
    );
    assert_eq!(r.len(), 8);
    for row in &r {
        let m = row["method"].as_str().unwrap();
        assert!(row["coordinate_bytes"].as_f64().unwrap() > 0.0, "{row}");
        assert_eq!(row["layout"], "file order");
        match (m, row["ratio_target"].as_f64().unwrap()) {
            ("TTHRESH", _) => assert!(row["error"].as_str().unwrap().contains("3-D")),
            ("ZFP", g) if g > 20.0 => {
                assert!(
                    row["error"].as_str().unwrap().contains("cannot reach"),
                    "{row}"
                )
            }
            _ => {
                assert!(row["error"].is_null(), "{row}");
                let br = row["byte_ratio"].as_f64().unwrap();
                assert!(br > 1.0 && br < 4.0 / 3.0, "{row}");
            }
        }
    }
}

/// Bad input: an unknown method and a missing file are errors that say what is wrong.
#[cfg(feature = "baselines")]
#[test]
fn bad_arguments_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let (hydrogen, bunny) = (data("hydrogen.vti"), data("bunny.obj"));
    let cases: [(&[&str], &str); 3] = [
        (
            &["baselines", &hydrogen, "--methods", "gzip"],
            "unknown baseline",
        ),
        (&["baselines", "missing.vti"], "no such file"),
        (&["baselines", &bunny], "no values to compress"),
    ];
    for (args, want) in cases {
        nif_fails(dir.path(), args, want);
    }
}

/// A headerless raw grid is read by `--dims` and `--dtype`, as `nif compress` reads it: the
/// baselines see the same 3-D array as from an `.npy` of the same values.
#[cfg(feature = "baselines")]
#[test]
fn a_raw_grid_is_read_by_its_layout() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let n = 16;
    let f = |x: usize, y: usize, z: usize| {
        (x as f32 * 0.3).sin() * (y as f32 * 0.2).cos() + z as f32 * 0.05
    };
    let bytes: Vec<u8> = (0..n * n * n)
        .flat_map(|i| f(i % n, (i / n) % n, i / (n * n)).to_le_bytes())
        .collect();
    std::fs::write(d.join("g.raw"), bytes).unwrap();
    common::write_npy_grid(&d.join("g.npy"), n, f);
    let args = ["--ratios", "25", "--methods", "zfp"];
    let raw = rows(
        d,
        &[
            &["g.raw", "--dims", "16,16,16", "--dtype", "f32"][..],
            &args,
        ]
        .concat(),
    );
    let npy = rows(d, &[&["g.npy"][..], &args].concat());
    assert_eq!(raw.len(), 1);
    for k in ["bytes", "psnr_db", "max_abs_error"] {
        assert_eq!(raw[0][k], npy[0][k], "{k}: {} against {}", raw[0], npy[0]);
    }
    nif_fails(
        d,
        &["baselines", "g.raw"],
        "give its dimensions and sample type",
    );
}
