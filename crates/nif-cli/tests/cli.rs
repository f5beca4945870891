//! The real `nif` binary, run in a temporary directory (ripgrep's habit): what a user types,
//! what they get back.

mod common;
use common::{nif, text};

use nif_core::weights::{NifFile, Precision};
use nif_core::{DomainNet, DomainNetSpec, DomainSdf, Scene, ValueField, ValueNet, ValueNetSpec};

#[test]
fn render_tangle_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let o = nif(
        dir.path(),
        &[
            "render",
            "--scene",
            "tangle",
            "--mode",
            "combined",
            "--backend",
            "cpu",
            "--size",
            "96x64",
            "-o",
            "t.png",
            "--stats-json",
            "s.json",
            "--heatmap",
            "h.png",
            "--exr",
            "out/t.exr",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let img = image::open(dir.path().join("t.png")).unwrap();
    assert_eq!((img.width(), img.height()), (96, 64));
    let rgba = img.to_rgba8();
    let background = rgba
        .pixels()
        .filter(|p| p.0 == [255, 255, 255, 255])
        .count();
    assert!(
        background > 0 && background < 96 * 64,
        "the image shows the surface and the background"
    );
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s.json")).unwrap()).unwrap();
    for key in [
        "pixels",
        "hits",
        "total_steps",
        "sdf_queries",
        "value_queries",
        "seconds",
        "backend",
        "device",
        "mode",
    ] {
        assert!(s.get(key).is_some(), "stats JSON lacks {key}: {s}");
    }
    assert_eq!(s["pixels"], 96 * 64);
    assert_eq!(s["backend"], "cpu");
    assert_eq!(s["mode"], "combined");
    assert!(s["hits"].as_u64().unwrap() > 0);
    assert!(dir.path().join("h.png").exists() && dir.path().join("out/t.exr").exists());
}

#[test]
fn isovalue_outside_the_range_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let o = nif(
        dir.path(),
        &[
            "render",
            "--backend",
            "cpu",
            "--size",
            "32x32",
            "--iso",
            "0.5",
            "-o",
            "m.png",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("outside the data range") && t.contains("every ray misses"),
        "{t}"
    );
    assert!(t.contains(" 0 hits"), "{t}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&["render", "--scene", "missing.nif"], "no such file"),
        (&["render", "--size", "0x10"], "each side must lie in"),
        (&["render", "--mode", "fast"], "unknown mode"),
        (&["render", "--kappa", "1.5", "--backend", "cpu"], "κ = 1.5"),
        (&["info", "garbage.nif"], "not a safetensors"),
    ];
    std::fs::write(
        dir.path().join("garbage.nif"),
        b"this is not a weight file at all",
    )
    .unwrap();
    for (args, want) in cases {
        let o = nif(dir.path(), args);
        assert!(!o.status.success(), "{args:?} should fail");
        let t = text(&o);
        assert!(
            t.to_lowercase().contains(&want.to_lowercase()),
            "{args:?}: {t}"
        );
        assert!(!t.contains("panicked"), "{args:?} panicked: {t}");
    }
}

#[test]
fn info_and_render_read_a_weight_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = Scene::tangle();
    scene.value = ValueField::Net(
        ValueNet::init(
            ValueNetSpec {
                fourier: 0,
                width: 6,
                blocks: 8,
                omega0: 30.0,
            },
            3,
        )
        .unwrap(),
    );
    scene.domain = DomainSdf::Net(
        DomainNet::init(
            DomainNetSpec {
                hidden_layers: 2,
                width: 31,
            },
            4,
        )
        .unwrap(),
    );
    scene.iso = -0.375; // the normalised value 0 of the tangle's range
    let path = dir.path().join("random.nif");
    NifFile::new(scene, Precision::F16).write(&path).unwrap();
    let o = nif(dir.path(), &["info", "random.nif"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("703 parameters") && t.contains("1148 parameters"),
        "{t}"
    );
    let o = nif(dir.path(), &["info", "random.nif", "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["value_parameters"], 703);
    let o = nif(
        dir.path(),
        &[
            "render",
            "--scene",
            "random.nif",
            "--backend",
            "cpu",
            "--size",
            "32x32",
            "-o",
            "r.png",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
}
