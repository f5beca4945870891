//! Inputs that make no sense are refused with a message that says why, before any work: value
//! metrics against a surface that holds no values, lattices too small or too large to measure
//! on, a size flag beside a target that sizes the file itself, targets out of their range; and a
//! file with no value network reports no value error.

mod common;

use common::{eval, nif, nif_fails, nif_ok, num, stdout_json, text, write_grid, write_npy_grid};

/// A closed cube surface of side 1.2 about the origin, as OBJ.
fn cube_obj() -> String {
    let mut s = String::new();
    for k in 0..8 {
        let c = |b: usize| if k >> b & 1 == 1 { 0.6 } else { -0.6 };
        s += &format!("v {} {} {}\n", c(0), c(1), c(2));
    }
    // Two triangles per face, wound outwards.
    for f in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        s += &format!(
            "f {} {} {}\nf {} {} {}\n",
            f[0], f[1], f[2], f[0], f[2], f[3]
        );
    }
    s
}

#[test]
fn a_trained_file_is_not_measured_against_a_surface() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_grid(&d.join("grid.npy"));
    std::fs::write(d.join("cube.obj"), cube_obj()).unwrap();
    nif_ok(
        d,
        &[
            "compress", "grid.npy", "-o", "g.nif", "--ratio", "20", "--steps", "30", "-q",
        ],
    );
    nif_fails(
        d,
        &["eval", "g.nif", "--source", "cube.obj", "--cameras", "0"],
        "a surface holds no values, and this file's values are a trained network (compressed \
         from grid.npy)",
    );
    for bad in ["0", "1", "100000"] {
        nif_fails(
            d,
            &[
                "eval",
                "g.nif",
                "--source",
                "grid.npy",
                "--cameras",
                "0",
                "--grid",
                bad,
            ],
            "is not in 2..=256",
        );
    }
    // A surface's own file: no value network, so no value error (null, not 0 dB).
    let o = nif(
        d,
        &[
            "compress",
            "cube.obj",
            "-o",
            "c.nif",
            "--steps",
            "200",
            "--ratio",
            "0.1",
            "--sdf-samples",
            "20000",
            "--threads",
            "1",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let j = stdout_json(&o);
    assert_eq!(j["value_parameters"], 0, "{j}");
    for k in [
        "psnr_db",
        "max_abs_error",
        "mean_abs_error",
        "max_abs_error_data",
    ] {
        assert!(j[k].is_null(), "{k}: {j}");
    }
    assert!(j["sdf_sign_accuracy"].is_number(), "{j}");
}

#[test]
fn a_target_takes_no_size_flag_and_must_be_in_range() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_grid(&d.join("grid.npy"));
    let run = |extra: &[&str], want: &str| {
        let args = [&["compress", "grid.npy", "-o", "g.nif"][..], extra].concat();
        nif_fails(d, &args, want);
        assert!(!d.join("g.nif").exists());
    };
    run(
        &["--psnr", "40", "--ratio", "20"],
        "cannot be used with '--ratio",
    );
    run(
        &["--max-error", "0.1", "--byte-ratio", "100"],
        "cannot be used with '--byte-ratio",
    );
    run(&["--psnr=-5"], "--psnr -5 must be a positive number of dB");
    run(
        &["--rel-error", "2"],
        "--rel-error 2 must lie between 0 and 1",
    );
    run(
        &["--max-error=-1"],
        "--max-error -1 must be a positive number",
    );
    run(
        &["--sdf-accuracy", "1.5"],
        "--sdf-accuracy 1.5 must be a fraction above 0 and at most 1",
    );
}

/// A target no network up to the data's own size could meet is refused after the first trials,
/// with what they reached, instead of trials doubling up to the data's size and a full training
/// there (`--psnr 200` on a 64³ grid took over ten minutes that way before saying it missed).
#[test]
fn a_target_far_out_of_reach_is_refused_after_the_first_trials() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_grid(&d.join("grid.npy"));
    let o = nif(
        d,
        &[
            "compress",
            "grid.npy",
            "-o",
            "g.nif",
            "--psnr",
            "300",
            "--threads",
            "1",
            "--fourier",
            "4",
        ],
    );
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(
        t.contains("--psnr 300 is out of reach") && t.contains("Its best trial"),
        "{t}"
    );
    // Only the first size was tried (at three lengths).
    assert_eq!(t.matches("trial: value network").count(), 3, "{t}");
    assert!(!d.join("g.nif").exists());
    // The same for the domain: a sign accuracy no network as large as the boundary could hold.
    let bunny = common::data("bunny.obj");
    nif_fails(
        d,
        &[
            "compress",
            &bunny,
            "-o",
            "b.nif",
            "--sdf-accuracy",
            "0.99999",
            "--threads",
            "1",
        ],
        "--sdf-accuracy 0.99999 is out of reach",
    );
    assert!(!d.join("b.nif").exists());
    // A target within reach of the same grid still compresses.
    nif_ok(
        d,
        &[
            "compress",
            "grid.npy",
            "-o",
            "g.nif",
            "--psnr",
            "20",
            "--threads",
            "1",
            "--fourier",
            "4",
            "--steps",
            "200",
            "-q",
        ],
    );
}

/// Counts that would train nothing or divide by zero, and options no file can hold, are refused
/// before the dataset is read (never after a training run).
#[test]
fn impossible_training_options_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_grid(&d.join("grid.npy"));
    for (flag, value, want) in [
        ("--steps", "0", "--steps must be at least 1"),
        ("--epochs", "0", "--epochs must be at least 1"),
        ("--batch", "0", "--batch must be at least 1"),
        ("--width", "0", "--width must be at least 1"),
        (
            "--checkpoint-every",
            "0",
            "--checkpoint-every must be at least 1",
        ),
        ("--sdf-samples", "0", "--sdf-samples must be at least 1"),
        (
            "--time",
            "0",
            "--time 0 must be a positive number of seconds",
        ),
        (
            "--domain-ratio",
            "0",
            "--domain-ratio 0 must be a positive number",
        ),
        ("--lipschitz-bricks", "1000", "bricks per axis must lie in"),
        (
            "--domain",
            "missing.obj",
            "--domain missing.obj: no such file",
        ),
    ] {
        nif_fails(
            d,
            &["compress", "grid.npy", "-o", "g.nif", flag, value],
            want,
        );
        assert!(!d.join("g.nif").exists(), "{flag} {value}");
    }
}

/// A constant field is compressed with a note that its PSNR means nothing; its picture is empty
/// and `render` says so; `eval`'s perfect image scores come with a note that they compare two
/// empty pictures.
#[test]
fn a_constant_field_is_never_silently_perfect() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_npy_grid(&d.join("zeros.npy"), 8, |_, _, _| 0.0);
    let o = nif_ok(
        d,
        &[
            "compress",
            "zeros.npy",
            "-o",
            "z.nif",
            "--steps",
            "30",
            "--fourier",
            "0",
        ],
    );
    assert!(
        text(&o).contains("the field is constant (0)"),
        "{}",
        text(&o)
    );
    let o = nif_ok(
        d,
        &[
            "render",
            "--scene",
            "z.nif",
            "--backend",
            "cpu",
            "--size",
            "16x16",
            "-o",
            "z.png",
        ],
    );
    assert!(
        text(&o).contains("warning: no ray hit the isosurface"),
        "{}",
        text(&o)
    );
    let o = nif_ok(
        d,
        &[
            "eval",
            "z.nif",
            "--source",
            "zeros.npy",
            "--cameras",
            "1",
            "--size",
            "16x16",
            "--json",
        ],
    );
    let j = stdout_json(&o);
    assert!(
        j["notes"]
            .to_string()
            .contains("compare two empty pictures"),
        "{j}"
    );
    // Another dataset than the file's own is measured, with a note that says so.
    write_grid(&d.join("grid.npy"));
    let o = nif_ok(
        d,
        &["eval", "z.nif", "--source", "grid.npy", "--cameras", "0"],
    );
    assert!(
        text(&o).contains(
            "the file was compressed from 512 samples (zeros.npy, field zeros); this source \
             has 4096: is it the same dataset?"
        ),
        "{}",
        text(&o)
    );
}

/// Camera placements with no picture are refused with the flag's range; a Lipschitz safety
/// below 1 renders, with a warning that it may step over the surface.
#[test]
fn camera_and_march_flags_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let render = |extra: &[&str]| {
        let args = [
            &["render", "--backend", "cpu", "--size", "8x8", "-o", "r.png"][..],
            extra,
        ]
        .concat();
        nif(d, &args)
    };
    for (extra, want) in [
        (
            &["--elevation", "90"][..],
            "--elevation 90: must lie strictly between -90 and 90",
        ),
        (
            &["--elevation=-100"][..],
            "--elevation -100: must lie strictly between",
        ),
        (
            &["--distance", "1e30"][..],
            "must be above 0 and at most 1e6 bounding-sphere radii",
        ),
        (&["--distance=-3"][..], "--distance -3: must be above 0"),
    ] {
        let o = render(extra);
        assert!(!o.status.success(), "{extra:?}");
        assert!(text(&o).contains(want), "{extra:?}: {}", text(&o));
        assert!(!d.join("r.png").exists());
    }
    let o = nif(
        d,
        &[
            "bench",
            "--iso",
            "1e6",
            "--backends",
            "cpu",
            "--cameras",
            "1",
            "--size",
            "8x8",
            "--modes",
            "combined",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("warning: isovalue 1000000 lies outside the data range"),
        "{}",
        text(&o)
    );
    let o = render(&["--lipschitz-safety", "0.5", "--elevation", "89.5"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("warning: --lipschitz-safety 0.5 < 1 lowers L"),
        "{}",
        text(&o)
    );
}

/// A headerless raw source: `compress` records its layout, so `eval` reads it back without
/// `--dims`; the flags still override it, come in pairs, and a file without a recorded layout
/// is told to give one. (Before, `eval` could not read a raw source at all.)
#[test]
fn eval_reads_a_raw_source_by_the_layout_compress_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let n = 12;
    let bytes: Vec<u8> = (0..n * n * n)
        .flat_map(|i| {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            let v = (x as f32 * 0.5).sin() + (y as f32 * 0.4).cos() + z as f32 * 0.1;
            v.to_le_bytes()
        })
        .collect();
    std::fs::write(d.join("g.raw"), bytes).unwrap();
    let compress = |src: &str, out: &str, extra: &[&str]| {
        let args = [
            &["compress", src, "-o", out, "--ratio", "20", "--steps", "40"][..],
            &["--threads", "1", "-q"],
            extra,
        ]
        .concat();
        nif_ok(d, &args);
    };
    compress("g.raw", "g.nif", &["--dims", "12,12,12", "--dtype", "f32"]);
    let file = nif_core::weights::NifFile::read(&d.join("g.nif")).unwrap();
    assert_eq!(
        file.meta.provenance["raw"],
        serde_json::json!({"dims": [12, 12, 12], "dtype": "f32"})
    );
    let recorded = stdout_json(&eval(d, "g.nif", "g.raw", &["--json", "--cameras", "0"]));
    assert_eq!(recorded["samples"], 1728, "{recorded}");
    assert!(num(&recorded, "psnr_db") > 10.0, "{recorded}");
    let given = stdout_json(&eval(
        d,
        "g.nif",
        "g.raw",
        &[
            "--json",
            "--cameras",
            "0",
            "--dims",
            "12,12,12",
            "--dtype",
            "f32",
        ],
    ));
    for k in ["samples", "psnr_db", "max_abs_error", "sign_accuracy"] {
        assert_eq!(given[k], recorded[k], "{k}");
    }
    nif_fails(
        d,
        &["eval", "g.nif", "--source", "g.raw", "--dims", "12,12,12"],
        "a raw file needs both --dims X,Y,Z and --dtype",
    );
    // A file compressed from another format records no layout: the raw source needs the flags.
    write_npy_grid(&d.join("g.npy"), 12, |x, y, z| {
        x as f32 + y as f32 * 0.5 - z as f32
    });
    compress("g.npy", "h.nif", &[]);
    nif_fails(
        d,
        &["eval", "h.nif", "--source", "g.raw", "--cameras", "0"],
        "give its dimensions and sample type",
    );
}
