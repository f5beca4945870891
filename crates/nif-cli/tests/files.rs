//! What `nif` does to the files around it: outputs get the permissions a user expects, an output
//! may not be an input, and the provenance names the source by its file name only.

mod common;

use std::path::Path;

use common::{nif, text, write_grid};
use nif_core::weights::NifFile;

/// `nif compress SRC -o OUT` at test size (a few training steps).
fn compress(dir: &Path, src: &str, out: &str) -> std::process::Output {
    nif(
        dir,
        &[
            "compress",
            src,
            "-o",
            out,
            "--ratio",
            "20",
            "--steps",
            "30",
            "--threads",
            "1",
            "-q",
        ],
    )
}

/// The process's umask, from `/proc/self/status` (Linux ≥ 4.7); `nif` inherits it.
#[cfg(target_os = "linux")]
fn umask() -> u32 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let line = status
        .lines()
        .find(|l| l.starts_with("Umask:"))
        .expect("a Umask line");
    u32::from_str_radix(line.trim_start_matches("Umask:").trim(), 8).expect("an octal umask")
}

#[test]
fn a_compressed_file_follows_the_umask_and_names_its_source_by_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("grid.npy");
    write_grid(&grid);
    // The source given by its absolute path: the provenance must not record the folders.
    let o = compress(dir.path(), grid.to_str().unwrap(), "out.nif");
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.path().join("out.nif");
    let file = NifFile::read(&out).unwrap();
    assert_eq!(file.meta.provenance["source"], "grid.npy");
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&out).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o666 & !umask(), "mode {mode:o}");
    }
    // Rendering it gives images with the same permissions.
    let o = nif(
        dir.path(),
        &[
            "render",
            "--scene",
            "out.nif",
            "--backend",
            "cpu",
            "--size",
            "16x16",
            "-o",
            "a.png",
            "--exr",
            "a.exr",
            "-q",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    #[cfg(target_os = "linux")]
    for name in ["a.png", "a.exr"] {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.path().join(name))
            .unwrap()
            .permissions()
            .mode()
            & 0o777;
        assert_eq!(mode, 0o666 & !umask(), "{name}: mode {mode:o}");
    }
}

#[test]
fn an_output_may_not_be_an_input_or_another_output() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("grid.npy");
    write_grid(&grid);
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let before = std::fs::read(&grid).unwrap();
    for out in ["grid.npy", "./grid.npy", "sub/../grid.npy"] {
        let o = compress(dir.path(), "grid.npy", out);
        assert!(!o.status.success(), "-o {out} should be refused");
        let t = text(&o);
        assert!(t.contains("is the input"), "-o {out}: {t}");
    }
    assert_eq!(
        std::fs::read(&grid).unwrap(),
        before,
        "the input was touched"
    );

    let o = compress(dir.path(), "grid.npy", "g.nif");
    assert!(o.status.success(), "{}", text(&o));
    let cases: [(&[&str], &str); 4] = [
        (
            &["render", "--scene", "g.nif", "-o", "g.nif"],
            "is the input",
        ),
        (
            &[
                "bench",
                "--scene",
                "g.nif",
                "--backends",
                "cpu",
                "--size",
                "8x8",
                "--cameras",
                "1",
                "--json",
                "g.nif",
            ],
            "is the input",
        ),
        (
            &[
                "render",
                "--scene",
                "g.nif",
                "-o",
                "x.png",
                "--heatmap",
                "x.png",
            ],
            "are the same file",
        ),
        (
            &["render", "-o", "x.exr", "--exr", "./x.exr"],
            "are the same file",
        ),
    ];
    let nif_before = std::fs::read(dir.path().join("g.nif")).unwrap();
    for (args, want) in cases {
        let o = nif(dir.path(), args);
        assert!(!o.status.success(), "{args:?} should fail");
        let t = text(&o);
        assert!(t.contains(want), "{args:?}: {t}");
    }
    assert_eq!(std::fs::read(dir.path().join("g.nif")).unwrap(), nif_before);
}

/// An output that cannot be written is refused before any work, never after a run: a folder, a
/// path under a file, and (render) a side output that cannot be written leaves no main image.
#[test]
fn an_output_that_cannot_be_written_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_grid(&d.join("grid.npy"));
    std::fs::create_dir(d.join("folder")).unwrap();
    std::fs::write(d.join("plain"), b"x").unwrap();
    let o = compress(d, "grid.npy", "folder");
    assert!(!o.status.success());
    assert!(
        text(&o).contains("--output folder cannot be written: it is a folder"),
        "{}",
        text(&o)
    );
    let o = compress(d, "grid.npy", "plain/g.nif");
    let t = text(&o);
    assert!(!o.status.success());
    assert!(
        t.contains("--output plain/g.nif cannot be written: no file can be made in plain"),
        "{t}"
    );
    // Refused before training: no progress, no training report, no temporary file left.
    assert!(!t.contains("PSNR"), "{t}");
    let o = nif(
        d,
        &[
            "render",
            "--size",
            "8x8",
            "-o",
            "main.png",
            "--stats-json",
            "plain/s.json",
        ],
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains("--stats-json plain/s.json cannot be written"),
        "{}",
        text(&o)
    );
    assert!(
        !d.join("main.png").exists(),
        "the main image was written before the refusal"
    );
    let o = nif(
        d,
        &[
            "bench",
            "--size",
            "8x8",
            "--cameras",
            "1",
            "--backends",
            "cpu,nonesuch",
        ],
    );
    assert!(!o.status.success());
    let t = text(&o);
    assert!(t.contains("unknown backend \"nonesuch\""), "{t}");
    assert!(
        !t.contains("queries/px"),
        "benchmarked before refusing: {t}"
    );
    let left: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// A `.nif` changed after it was written (one bit of one weight) is refused as damaged by every
/// command that reads it, never rendered as another picture; `nif info` names the checksum of
/// a sound file.
#[test]
fn a_damaged_file_is_refused_by_its_checksum() {
    let dir = tempfile::tempdir().unwrap();
    write_grid(&dir.path().join("grid.npy"));
    let o = compress(dir.path(), "grid.npy", "g.nif");
    assert!(o.status.success(), "{}", text(&o));
    let path = dir.path().join("g.nif");
    let good = std::fs::read(&path).unwrap();
    let sum = nif_core::weights::stored_checksum(&good).expect("a checksum");
    let o = nif(dir.path(), &["info", "g.nif"]);
    assert!(
        o.status.success() && text(&o).contains(&format!("checksum: CRC-32 {sum}, verified")),
        "{}",
        text(&o)
    );
    // The last byte is tensor data (the header comes first).
    let mut bad = good.clone();
    *bad.last_mut().unwrap() ^= 0x10;
    std::fs::write(&path, &bad).unwrap();
    for args in [
        &["info", "g.nif"][..],
        &[
            "render", "--scene", "g.nif", "-o", "g.png", "--size", "16x16",
        ],
    ] {
        let o = nif(dir.path(), args);
        assert!(
            !o.status.success() && text(&o).contains("damaged: its contents do not match"),
            "{args:?}: {}",
            text(&o)
        );
    }
    assert!(!dir.path().join("g.png").exists());
}
