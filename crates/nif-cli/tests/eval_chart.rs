//! `nif eval` and `nif chart` through the real binary in a temporary directory: compress a real
//! dataset, measure it against its source, chart the JSON.

mod common;
use common::{data, disk_in_tempdir, eval, nif, nif_fails, nif_ok, num, stdout_json, text};

use std::path::Path;

use serde_json::Value;

const KEYS: [&str; 10] = [
    "psnr_db",
    "max_abs_error",
    "mean_abs_error",
    "sign_accuracy",
    "iou",
    "chamfer",
    "image_iou",
    "depth_error",
    "color_psnr",
    "modes",
];

/// `nif eval --json` at test size (two 48×48 cameras); its report, which has every key of
/// [`KEYS`].
fn eval_json(dir: &Path, nif_file: &str, source: &str, extra: &[&str]) -> Value {
    let args = [&["--json", "--size", "48x48", "--cameras", "2"][..], extra].concat();
    let v = stdout_json(&eval(dir, nif_file, source, &args));
    for k in KEYS {
        assert!(v.get(k).is_some(), "eval JSON lacks {k}: {v}");
    }
    v
}

/// Compresses hydrogen (a complete grid: box domain), evaluates it in every mode, charts it.
#[test]
fn hydrogen_eval_and_charts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let src = data("hydrogen.vti");
    let o = nif_ok(
        d,
        &[
            "compress", &src, "--ratio", "200", "--steps", "300", "-o", "h.nif", "--json",
        ],
    );
    std::fs::write(d.join("compress.json"), &o.stdout).unwrap();
    let v = eval_json(d, "h.nif", &src, &["--modes", "combined,baseline"]);
    let c = stdout_json(&o);
    assert!(num(&v, "psnr_db") > 15.0, "{v}");
    // The same samples and the same network: eval agrees with the compressor's own numbers.
    assert!(
        (num(&v, "psnr_db") - num(&c, "psnr_db")).abs() < 0.05,
        "{v}\n{c}"
    );
    // The size compress prints is the file's length, and eval's size and byte ratio are the
    // same.
    let len = std::fs::metadata(d.join("h.nif")).unwrap().len();
    assert_eq!(c["file_bytes"].as_u64(), Some(len), "{c}");
    assert_eq!(v["file_bytes"].as_u64(), Some(len), "{v}");
    assert_eq!(num(&v, "byte_ratio"), num(&c, "byte_ratio"), "{v}\n{c}");
    assert!(
        num(&v, "max_abs_error") >= num(&v, "mean_abs_error") && num(&v, "mean_abs_error") > 0.0
    );
    assert_eq!(v["boundary"], "box");
    assert_eq!(
        num(&v, "sign_accuracy"),
        1.0,
        "the analytic box domain is exact: {v}"
    );
    assert!(num(&v, "iou") > 0.999, "{v}");
    assert!(num(&v, "chamfer") < 0.02, "{v}");
    let iou = num(&v, "image_iou");
    assert!(iou > 0.0 && iou <= 1.0, "{v}");
    assert!(
        num(&v, "depth_error") >= 0.0 && num(&v, "color_psnr") > 5.0,
        "{v}"
    );
    assert_eq!(v["reference"], "trilinear-march");
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    assert!(
        num(&modes[0], "queries_per_pixel") < num(&modes[1], "queries_per_pixel"),
        "combined saves queries: {v}"
    );
    std::fs::write(d.join("eval.json"), serde_json::to_string(&v).unwrap()).unwrap();

    // Charts: PSNR against ratio with a baseline row, cost against image error, Fig. 9.
    std::fs::write(
        d.join("sz3.json"),
        r#"[{"method":"SZ3","ratio":50,"psnr_db":74},{"method":"SZ3","ratio":200,"psnr_db":60}]"#,
    )
    .unwrap();
    for args in [
        &[
            "chart",
            "psnr",
            "compress.json",
            "eval.json",
            "sz3.json",
            "-o",
            "p.png",
            "-o",
            "p.svg",
        ][..],
        &["chart", "cost", "eval.json", "-o", "c.png", "-o", "c.svg"][..],
        &[
            "chart", "heatmap", "--scene", "tangle", "--size", "48x48", "-o", "f9.png",
        ][..],
    ] {
        let o = nif(d, args);
        assert!(o.status.success(), "{args:?}: {}", text(&o));
    }
    for f in ["p.png", "p.svg", "c.png", "c.svg", "f9.png"] {
        let len = std::fs::metadata(d.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 500, "{f}: {len} bytes");
    }
    let png = image::open(d.join("p.png")).unwrap().to_rgba8();
    assert_eq!(png.dimensions(), (800, 600));
    assert!(
        png.pixels().any(|p| p.0 != [255, 255, 255, 255]),
        "the chart draws something"
    );
    let f9 = image::open(d.join("f9.png")).unwrap();
    assert!(
        f9.width() > 96 && f9.height() >= 48,
        "two heat maps side by side"
    );
    let svg = std::fs::read_to_string(d.join("p.svg")).unwrap();
    assert!(svg.contains("<svg"));
    // Against the byte ratio: the rows' `byte_ratio`, named on the axis; a row without one is an
    // error that names the key.
    std::fs::write(
        d.join("sz3b.json"),
        r#"[{"method":"SZ3","byte_ratio":50,"psnr_db":74},{"method":"SZ3","byte_ratio":200,"psnr_db":60}]"#,
    )
    .unwrap();
    let args = [
        "chart",
        "psnr",
        "--x",
        "byte-ratio",
        "compress.json",
        "sz3b.json",
    ];
    nif_ok(d, &[&args[..], &["-o", "b.svg"]].concat());
    let svg = std::fs::read_to_string(d.join("b.svg")).unwrap();
    assert!(svg.contains("byte ratio"), "the axis says what it is");
    nif_fails(
        d,
        &[
            "chart",
            "psnr",
            "--x",
            "byte-ratio",
            "sz3.json",
            "-o",
            "x.svg",
        ],
        "byte_ratio",
    );

    // Bad input says what is wrong.
    std::fs::write(d.join("bad.json"), r#"{"method":"x"}"#).unwrap();
    nif_fails(d, &["chart", "psnr", "bad.json", "-o", "x.png"], "ratio");
    nif_fails(
        d,
        &["chart", "cost", "compress.json", "-o", "x.png"],
        "modes",
    );
}

/// An unstructured mesh with a neural domain: every metric is present and sane, the reference is
/// the traced isosurface mesh.
#[test]
fn disk_eval_with_a_neural_domain() {
    let (dir, src, c) = disk_in_tempdir();
    let d = dir.path();
    let v = eval_json(d, "d.nif", &src, &["--field", "Temp"]);
    assert_eq!(v["boundary"], "cells");
    assert_eq!(v["reference"], "isosurface-mesh");
    assert!(num(&v, "psnr_db") > 15.0, "{v}");
    // 300 steps train a poor SDF (about half the near-surface signs right): the bounds are loose,
    // but the near-surface accuracy must agree with the compressor's own held-out measurement.
    let s = num(&v, "sign_accuracy");
    assert!(s > 0.4 && s <= 1.0, "{v}");
    assert!(
        (num(&v, "sign_accuracy_near") - num(&c, "sdf_sign_accuracy")).abs() < 0.05,
        "{v}\n{c}"
    );
    let iou = num(&v, "iou");
    assert!(iou > 0.2 && iou <= 1.0, "{v}");
    assert!(num(&v, "chamfer") > 0.0 && num(&v, "chamfer") < 0.3, "{v}");
    let im = num(&v, "image_iou");
    assert!(im > 0.0 && im <= 1.0, "{v}");
    // Human-readable output names the metrics too.
    let t = text(&eval(d, "d.nif", &src, &["--cameras", "0", "--grid", "16"]));
    assert!(t.contains("sign_accuracy") && t.contains("psnr_db"), "{t}");
}
