//! `nif chart` against inputs it cannot chart and outputs it must not write, through the real
//! binary: every one is a clean error (exit 1, never a panic's 101, never a hang) that says
//! what is wrong, and leaves the inputs as they were.

mod common;
use common::{nif, nif_ok, text};

use std::io::Read as _;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// How long a chart may take before the test calls it a hang.
const HANG: Duration = Duration::from_secs(60);

/// Runs `nif ARGS…` in `dir`, killing it (and failing the test) if it runs past [`HANG`].
#[track_caller]
fn nif_timed(dir: &Path, args: &[&str]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nif"))
        .current_dir(dir)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run nif");
    let read = |mut pipe: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            pipe.read_to_end(&mut bytes)
                .map(|_| bytes)
                .unwrap_or_default()
        })
    };
    let stdout = read(Box::new(child.stdout.take().expect("stdout")));
    let stderr = read(Box::new(child.stderr.take().expect("stderr")));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for nif") {
            break status;
        }
        if start.elapsed() > HANG {
            child.kill().expect("kill nif");
            child.wait().expect("reap nif");
            panic!("nif {args:?} hung: killed after {HANG:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Output {
        status,
        stdout: stdout.join().expect("read stdout"),
        stderr: stderr.join().expect("read stderr"),
    }
}

/// `nif ARGS…` in `dir` (within [`HANG`]) must fail cleanly, exit 1 with `error:`, saying
/// every one of `want`.
#[track_caller]
fn fails_cleanly(dir: &Path, args: &[&str], want: &[&str]) -> String {
    let o = nif_timed(dir, args);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {t}");
    assert!(
        t.contains("error: ") && !t.contains("panicked") && !t.contains("Error("),
        "{args:?}: {t}"
    );
    for w in want {
        assert!(t.contains(w), "{args:?}: expected {w:?} in: {t}");
    }
    t
}

/// A file of `text` in `dir`.
fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).expect("write a test file");
}

/// A small `.nif` file from the repository's device inputs, copied into `dir` as `name`.
fn demo_nif(dir: &Path, name: &str) -> Vec<u8> {
    let src = format!(
        "{}/../../bench/device-inputs/demo.nif",
        env!("CARGO_MANIFEST_DIR")
    );
    let bytes = std::fs::read(&src).unwrap_or_else(|e| panic!("{src}: {e}"));
    std::fs::write(dir.join(name), &bytes).expect("copy the .nif file");
    bytes
}

/// One mode entry of a `nif eval --json` report.
const MODE: &str = r#"{"mode":"baseline","queries_per_pixel":12.5,"frame_seconds":0.02,
    "image_iou":0.95,"depth_error":0.01,"color_psnr":31.0}"#;

/// Bug 1: an eval report with no modes (`--cameras 0`) is an error that names the file, not
/// plotters' NaN assertion; so is a mode value no chart can draw.
#[test]
fn cost_without_modes_or_with_absurd_values_is_a_clean_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "E.json", r#"{"ratio":50,"cameras":0,"modes":[]}"#);
    for out in ["c.png", "c.svg"] {
        fails_cleanly(
            d,
            &["chart", "cost", "E.json", "-o", out, "--size", "200x150"],
            &[
                "E.json: no modes to chart",
                "--cameras 0",
                "rerun nif eval with --cameras N",
            ],
        );
        assert!(!d.join(out).exists(), "a failed chart writes no {out}");
    }
    // No ground truth (a surface source): the report's own note says why.
    write(
        d,
        "S.json",
        r#"{"ratio":50,"cameras":2,"modes":[],
            "notes":["no ground-truth render: the source is a surface"]}"#,
    );
    fails_cleanly(
        d,
        &["chart", "cost", "S.json", "-o", "c.png"],
        &["S.json: no modes to chart", "the source is a surface"],
    );
    // A value beyond any axis names its file and key, in any of the error kinds.
    let huge = MODE.replace("12.5", "1e300");
    write(d, "H.json", &format!(r#"{{"ratio":50,"modes":[{huge}]}}"#));
    for error in ["iou", "depth", "psnr"] {
        fails_cleanly(
            d,
            &[
                "chart", "cost", "H.json", "--error", error, "-o", "c.png", "--size", "200x150",
            ],
            &["H.json: baseline: queries_per_pixel 1e300 is beyond what a chart can draw"],
        );
    }
    // A good report beside them still charts, at any size.
    write(d, "G.json", &format!(r#"{{"ratio":50,"modes":[{MODE}]}}"#));
    for size in ["1x1", "200x150"] {
        let o = nif_timed(
            d,
            &["chart", "cost", "G.json", "-o", "g.png", "--size", size],
        );
        assert!(o.status.success(), "{size}: {}", text(&o));
    }
}

/// Bug 2: no rows, or rows whose values no (log) axis can hold, are clean errors or skipped
/// points, never a hang.
#[test]
fn psnr_without_rows_or_with_absurd_ranges_never_hangs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let chart = |file: &str| {
        [
            "chart", "psnr", file, "-o", "p.png", "-o", "p.svg", "--size", "200x150",
        ]
        .map(String::from)
    };
    let run = |file: &str, want: &[&str]| {
        let args = chart(file);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        fails_cleanly(d, &args, want);
        assert!(!d.join("p.png").exists() && !d.join("p.svg").exists());
    };
    write(d, "empty.json", "[]");
    run("empty.json", &["empty.json: no rows to plot"]);
    write(d, "norows.json", r#"{"rows":[]}"#);
    run("norows.json", &["norows.json: no rows to plot"]);
    // Every row a baseline's failure: skipped, then nothing to plot.
    write(
        d,
        "failed.json",
        r#"[{"method":"SZ3","ratio_target":50,"error":"no bound reaches it"}]"#,
    );
    run("failed.json", &["no bound reaches it", "no rows to plot"]);
    write(
        d,
        "wide.json",
        r#"[{"method":"a","ratio":1e-300,"psnr_db":1},{"method":"a","ratio":1e300,"psnr_db":2}]"#,
    );
    run(
        "wide.json",
        &["wide.json: the ratio axis would span 600 decades", "30"],
    );
    write(
        d,
        "low.json",
        r#"[{"method":"a","ratio":5,"psnr_db":-1e300},{"method":"a","ratio":10,"psnr_db":2}]"#,
    );
    run(
        "low.json",
        &["low.json: a: psnr_db -1e300 is beyond what a chart can draw"],
    );
    write(
        d,
        "overflow.json",
        r#"[{"method":"a","ratio":5,"psnr_db":-1.7e308},{"method":"b","ratio":50,"psnr_db":1.7e308}]"#,
    );
    run("overflow.json", &["overflow.json: a: psnr_db -1.7e308"]);
    write(
        d,
        "tiny.json",
        r#"[{"method":"a","ratio":5e-324,"psnr_db":1}]"#,
    );
    run(
        "tiny.json",
        &["tiny.json: a: ratio 5e-324 is too small for a logarithmic axis"],
    );
    // Non-positive x on the log axis: skipped with a note; with nothing left, an error.
    write(
        d,
        "nonpos.json",
        r#"[{"method":"a","ratio":0,"psnr_db":1},{"method":"a","ratio":-3,"psnr_db":2}]"#,
    );
    run(
        "nonpos.json",
        &[
            "note: nonpos.json: skipping a at ratio 0",
            "its axis is logarithmic",
            "nonpos.json: nothing left to plot",
        ],
    );
    // … and with points left, the chart of those.
    write(
        d,
        "some.json",
        r#"[{"method":"a","ratio":0,"psnr_db":1},{"method":"a","ratio":5,"psnr_db":2},
            {"method":"b","ratio":1e-10,"psnr_db":3},{"method":"b","ratio":1e20,"psnr_db":4}]"#,
    );
    let args = chart("some.json");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = nif_timed(d, &args);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("note: some.json: skipping a at ratio 0"),
        "{}",
        text(&o)
    );
    for f in ["p.png", "p.svg"] {
        assert!(std::fs::metadata(d.join(f)).unwrap().len() > 100, "{f}");
    }
    // Several files, one without rows: a note for it, the chart of the others.
    let o = nif_timed(
        d,
        &[
            "chart",
            "psnr",
            "empty.json",
            "some.json",
            "-o",
            "q.png",
            "--size",
            "200x150",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("note: empty.json: no rows to plot"),
        "{}",
        text(&o)
    );
}

/// Bug 3: `.png` and `.svg` (either case) are what a chart writes; any other extension is
/// refused before any work (the inputs are not even read), and the heat map refuses `.svg`.
#[test]
fn output_extensions_are_png_or_svg_and_refused_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "rows.json",
        r#"[{"method":"SZ3","ratio":50,"psnr_db":74},{"method":"SZ3","ratio":200,"psnr_db":60}]"#,
    );
    for sub in ["psnr", "cost"] {
        // A missing input: the output is refused first.
        for (out, want) in [
            (
                "c.out",
                r#"--output c.out: unsupported output extension ".out": use .png or .svg"#,
            ),
            (
                "c.jpg",
                r#"unsupported output extension ".jpg": use .png or .svg"#,
            ),
            (
                "c.JPEG",
                r#"unsupported output extension ".JPEG": use .png or .svg"#,
            ),
            (
                "chart",
                "--output chart: no output extension: use .png or .svg",
            ),
        ] {
            fails_cleanly(d, &["chart", sub, "missing.json", "-o", out], &[want]);
            assert!(!d.join(out).exists(), "{out}");
        }
    }
    // Either case, each its own format.
    nif_ok(
        d,
        &[
            "chart",
            "psnr",
            "rows.json",
            "-o",
            "P.PNG",
            "-o",
            "p.Svg",
            "--size",
            "200x150",
        ],
    );
    let png = std::fs::read(d.join("P.PNG")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "P.PNG is a PNG");
    let svg = std::fs::read_to_string(d.join("p.Svg")).unwrap();
    assert!(svg.contains("<svg"), "p.Svg is an SVG");
    // The heat map is PNG only.
    fails_cleanly(
        d,
        &["chart", "heatmap", "--size", "32x32", "-o", "hm.svg"],
        &[
            "--output hm.svg: the heat maps are raster images",
            "use .png",
        ],
    );
    fails_cleanly(
        d,
        &["chart", "heatmap", "--size", "32x32", "-o", "hm.jpg"],
        &[r#"unsupported output extension ".jpg": use .png"#],
    );
    assert!(!d.join("hm.svg").exists() && !d.join("hm.jpg").exists());
    nif_ok(d, &["chart", "heatmap", "--size", "32x32", "-o", "HM.PNG"]);
    let png = std::fs::read(d.join("HM.PNG")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "HM.PNG is a PNG");
    // The help says so.
    for (sub, want) in [
        ("psnr", "any other extension is"),
        ("cost", "any other extension is"),
        ("heatmap", "`.svg` and any other extension are refused"),
    ] {
        let o = nif_ok(d, &["chart", sub, "--help"]);
        let t = text(&o).split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(t.contains(want), "{sub} --help: {t}");
    }
}

/// Bug 4: no output may be an input: the heat map's `--scene` (by name, spelling or link) and
/// the charts' JSON files are refused before any work, and stay byte-identical.
#[test]
fn outputs_never_overwrite_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bytes = demo_nif(d, "a.nif");
    let same = |name: &str, was: &[u8]| {
        assert_eq!(
            std::fs::read(d.join(name)).unwrap(),
            was,
            "{name} is untouched"
        );
    };
    fails_cleanly(
        d,
        &[
            "chart", "heatmap", "--scene", "a.nif", "--size", "32x32", "-o", "a.nif",
        ],
        &["--output a.nif is the input --scene a.nif"],
    );
    same("a.nif", &bytes);
    // A scene whose name is a PNG's, under another spelling.
    demo_nif(d, "scene.png");
    fails_cleanly(
        d,
        &[
            "chart",
            "heatmap",
            "--scene",
            "scene.png",
            "--size",
            "32x32",
            "-o",
            "./sub/../scene.png",
        ],
        &["is the input --scene scene.png"],
    );
    same("scene.png", &bytes);
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(d.join("a.nif"), d.join("link.png")).unwrap();
        fails_cleanly(
            d,
            &[
                "chart", "heatmap", "--scene", "a.nif", "--size", "32x32", "-o", "link.png",
            ],
            &["--output link.png is the input --scene a.nif"],
        );
        same("a.nif", &bytes);
    }
    // The same scene to another file renders.
    let o = nif_timed(
        d,
        &[
            "chart", "heatmap", "--scene", "a.nif", "--size", "32x32", "-o", "hm.png",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    same("a.nif", &bytes);
    // The charts' inputs, and two outputs to one file.
    let rows = r#"[{"method":"SZ3","ratio":50,"psnr_db":74}]"#;
    write(d, "rows.svg", rows);
    fails_cleanly(
        d,
        &["chart", "psnr", "rows.svg", "-o", "rows.svg"],
        &["--output rows.svg is the input file rows.svg"],
    );
    same("rows.svg", rows.as_bytes());
    write(
        d,
        "eval.png",
        &format!(r#"{{"ratio":50,"modes":[{MODE}]}}"#),
    );
    let eval = std::fs::read(d.join("eval.png")).unwrap();
    fails_cleanly(
        d,
        &["chart", "cost", "eval.png", "-o", "c.svg", "-o", "eval.png"],
        &["--output eval.png is the input file eval.png"],
    );
    same("eval.png", &eval);
    assert!(!d.join("c.svg").exists(), "refused before any output");
    fails_cleanly(
        d,
        &["chart", "psnr", "rows.svg", "-o", "x.png", "-o", "./x.png"],
        &["are the same file"],
    );
    let o = nif(d, &["chart", "psnr", "rows.svg", "-o", "x.png"]);
    assert!(o.status.success(), "{}", text(&o));
}
