//! The real `nif` binary, run in a temporary directory (ripgrep's habit): what a user types,
//! what they get back.

mod common;
use common::{nif, nif_ok, read_json, stdout_json, text};

use nif_core::weights::{NifFile, Precision};
use nif_core::{DomainNet, DomainNetSpec, DomainSdf, Scene, ValueField, ValueNet, ValueNetSpec};

#[test]
fn render_tangle_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    nif_ok(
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
    let s = read_json(&dir.path().join("s.json"));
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

/// A step cap that stops rays is never silent: `nif render` warns with the count, the cap and
/// what to do, and the stats JSON carries the count; the default cap on the tangle stops none.
#[test]
fn render_warns_when_rays_stop_at_the_step_cap() {
    let dir = tempfile::tempdir().unwrap();
    let args = |max: &'static [&'static str]| {
        let mut a = vec![
            "render",
            "--backend",
            "cpu",
            "--mode",
            "baseline",
            "--size",
            "48x48",
            "-o",
            "t.png",
            "--stats-json",
            "s.json",
        ];
        a.extend_from_slice(max);
        a
    };
    let o = nif_ok(dir.path(), &args(&["--max-steps", "6"]));
    let s = read_json(&dir.path().join("s.json"));
    let capped = s["capped"].as_u64().unwrap();
    assert!(capped > 0, "{s}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("warning: {capped} of 2304 pixels"))
            && err.contains("step cap (6 steps")
            && err.contains("--max-steps")
            && err.contains("--mode adaptive or combined"),
        "{err}"
    );
    let o = nif_ok(dir.path(), &args(&[]));
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("step cap"),
        "{}",
        text(&o)
    );
    let s = read_json(&dir.path().join("s.json"));
    assert_eq!(s["capped"], 0);
}

#[test]
fn isovalue_outside_the_range_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let o = nif_ok(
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
    let o = nif_ok(dir.path(), &["info", "random.nif"]);
    let t = text(&o);
    assert!(
        t.contains("703 parameters") && t.contains("1148 parameters"),
        "{t}"
    );
    let o = nif(dir.path(), &["info", "random.nif", "--json"]);
    let j = stdout_json(&o);
    assert_eq!(j["value_parameters"], 703);
    nif_ok(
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
}

/// `nif demo --json` reports the size of the file it wrote, to the byte (it sets the tangle's
/// isovalue after compressing, which moves the header), and the byte ratio of that size.
#[test]
fn demo_reports_the_file_it_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let o = nif_ok(
        dir.path(),
        &[
            "demo",
            "--json",
            "--backend",
            "cpu",
            "--size",
            "64x64",
            "-o",
            "d.nif",
            "--image",
            "d.png",
        ],
    );
    let j = stdout_json(&o);
    let bytes = std::fs::metadata(dir.path().join("d.nif")).unwrap().len();
    assert_eq!(j["file_bytes"].as_u64(), Some(bytes), "{j}");
    let samples = 64f64.powi(3);
    let ratio = j["byte_ratio"].as_f64().unwrap();
    assert!(
        (ratio - 4.0 * samples / bytes as f64).abs() < 1e-6 * ratio,
        "{ratio} for {bytes} bytes"
    );
}

/// `nif info f.nif | head -1`: output into a pipe whose reader has gone ends the process
/// quietly (SIGPIPE, as `cat` does), never with a "failed printing to stdout" panic.
#[cfg(unix)]
#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};

    let dir = tempfile::tempdir().unwrap();
    let mut scene = Scene::tangle();
    let spec = ValueNetSpec {
        fourier: 0,
        width: 6,
        blocks: 1,
        omega0: 30.0,
    };
    scene.value = ValueField::Net(ValueNet::init(spec, 3).unwrap());
    NifFile::new(scene, Precision::F32)
        .write(&dir.path().join("small.nif"))
        .unwrap();
    for args in [&["info", "small.nif", "--json"][..], &["info", "small.nif"]] {
        // The reader is closed before nif starts: its first write meets a broken pipe.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = Command::new(env!("CARGO_BIN_EXE_nif"))
            .current_dir(dir.path())
            .args(args)
            .stdout(Stdio::from(writer))
            .stderr(Stdio::piped())
            .output()
            .expect("run nif");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.is_empty() && out.status.signal() == Some(13),
            "{args:?}: {:?}, stderr: {stderr}",
            out.status
        );
    }
}
