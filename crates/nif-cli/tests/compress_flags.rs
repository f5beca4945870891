//! `nif compress`'s storage and sizing flags through the real binary (step 10): `--bits`,
//! `--byte-ratio`, `--psnr`, `--time`, on hydrogen at test size.

mod common;
use common::{data, nif, text};

use serde_json::Value;

fn compress(dir: &std::path::Path, extra: &[&str]) -> Value {
    let src = data("hydrogen.vti");
    let mut args = vec!["compress", &src, "--fourier", "4", "-o", "h.nif", "--json"];
    args.extend_from_slice(extra);
    let o = nif(dir, &args);
    assert!(o.status.success(), "{extra:?}: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
}

#[test]
fn bits_store_quantised_weights_that_load_and_render() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let f32s = compress(d, &["--ratio", "100", "--steps", "300"]);
    assert_eq!(f32s["bits"], 32, "{f32s}");
    // Quantised at 6 bits: smaller, fine-tuned, and the file says so.
    // The default stores its bricks only where they save queries, and says when it does not.
    let noted = f32s["notes"].as_array().is_some_and(|n| {
        n.iter()
            .any(|n| n.to_string().contains("bricks not stored"))
    });
    assert_eq!(f32s["lipschitz_bricks"].is_null(), noted, "{f32s}");
    let s = compress(
        d,
        &[
            "--ratio",
            "100",
            "--steps",
            "300",
            "--bits",
            "6",
            "--lipschitz-bricks",
            "8",
        ],
    );
    assert_eq!(s["bits"], 6, "{s}");
    assert_eq!(s["value_parameters"], f32s["value_parameters"], "{s}");
    assert!(s["fine_tune_steps"].as_u64().unwrap() > 0, "{s}");
    // The tensors at 6 of 32 bits for the hidden matrices (plus their codebooks) and 16 for the
    // rest; the file's header is the same few hundred bytes either way.
    let bytes = |s: &Value, k: &str| s[k].as_u64().unwrap();
    let (v6, v32) = (bytes(&s, "value_bytes"), bytes(&f32s, "value_bytes"));
    assert!(
        3 * v6 < v32,
        "value tensors at 6 bits: {v6} bytes, at f32: {v32}"
    );
    let (b6, b32) = (bytes(&s, "file_bytes"), bytes(&f32s, "file_bytes"));
    assert!(2 * b6 < b32, "file at 6 bits: {b6} bytes, at f32: {b32}");
    // The size printed is the size written.
    assert_eq!(std::fs::metadata(d.join("h.nif")).unwrap().len(), b6, "{s}");
    let o = nif(d, &["info", "h.nif"]);
    assert!(
        o.status.success() && text(&o).contains("6-bit codebooks"),
        "{}",
        text(&o)
    );
    // The file carries the local Lipschitz bricks asked for, and `info` shows them.
    assert!(
        text(&o).contains("local Lipschitz bricks: ") && text(&o).contains("³ (about "),
        "{}",
        text(&o)
    );
    let o = nif(d, &["info", "h.nif", "--json"]);
    let v: Value = serde_json::from_str(&text(&o)).unwrap_or_default();
    assert_eq!(v["bytes"].as_u64(), Some(b6), "{v}");
    assert_eq!(
        v["byte_ratio"].as_f64(),
        s["byte_ratio"].as_f64(),
        "{v}\n{s}"
    );
    assert!(
        v["lipschitz_bricks"]["per_axis"]
            .as_u64()
            .is_some_and(|n| n > 0),
        "{v}"
    );
    // The renderer reads it like any other file.
    let o = nif(
        d,
        &[
            "render",
            "--scene",
            "h.nif",
            "--backend",
            "cpu",
            "--size",
            "32x32",
            "-o",
            "h.png",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    // Bad values are clear errors.
    for (args, want) in [
        (&["--bits", "13"][..], "--bits 13"),
        (&["--bits", "8", "--f16"][..], "cannot be used with"),
        (
            &["--psnr", "40", "--rel-error", "0.1"][..],
            "cannot be used with",
        ),
        (&["--time", "0"][..], "--time"),
    ] {
        let src = data("hydrogen.vti");
        let mut a = vec!["compress", &src, "--steps", "100", "-o", "x.nif"];
        a.extend_from_slice(args);
        let o = nif(d, &a);
        assert!(!o.status.success(), "{args:?} should fail");
        assert!(text(&o).contains(want), "{args:?}: {}", text(&o));
    }
}

#[test]
fn byte_ratio_and_targets_size_the_network() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // --byte-ratio sizes the whole file.
    let s = compress(d, &["--byte-ratio", "150", "--steps", "200", "--bits", "8"]);
    let r = s["byte_ratio"].as_f64().unwrap();
    assert!((150.0..200.0).contains(&r), "{s}");
    // A PSNR target is met, and says so.
    let s = compress(d, &["--psnr", "20", "--steps", "100"]);
    assert_eq!(s["target_met"], true, "{s}");
    assert!(!s["search"].as_array().unwrap().is_empty(), "{s}");
    // A time budget caps the steps and says how to reproduce the run.
    let s = compress(d, &["--ratio", "100", "--steps", "10000000", "--time", "3"]);
    assert!(s["value_steps"].as_u64().unwrap() < 10_000_000, "{s}");
    let notes = s["notes"].to_string();
    assert!(notes.contains("--steps"), "{notes}");
}

#[test]
fn a_bad_sdf_clamp_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let src = data("disk_out_ref.vtu");
    for bad in ["--sdf-clamp=-0.1", "--sdf-clamp=NaN", "--sdf-clamp=inf"] {
        let o = nif(dir.path(), &["compress", &src, bad, "-o", "d.nif"]);
        let t = text(&o);
        assert!(!o.status.success(), "{bad}: {t}");
        assert!(
            t.contains("must be 0 (no clamp) or a positive fraction of r"),
            "{bad}: {t}"
        );
        assert!(!dir.path().join("d.nif").exists(), "{bad}");
    }
}
