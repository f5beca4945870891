//! `kill -9` at random moments of `nif compress` and `nif render`: the output that existed before
//! must survive whole, or be replaced by a complete new one, never be left torn or truncated
//! (every output is written to a temporary file and renamed over the old one).

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{nif, text, write_grid};
use nif_core::weights::NifFile;

/// Kills per command: spread over the whole run, a third of them in its last fifth, where the
/// output is written. A run is timed as the shortest of three, so that on a busy machine the
/// kills still land inside one.
const KILLS: usize = 12;

/// A tiny deterministic generator (the delays are reproducible; no rand dependency).
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Runs `nif ARGS` in `dir` and kills it with SIGKILL after `delay` (if it is still running);
/// returns whether it had finished by then.
fn run_and_kill(dir: &Path, args: &[&str], delay: Duration) -> bool {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nif"))
        .current_dir(dir)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start nif");
    std::thread::sleep(delay);
    let finished = matches!(child.try_wait(), Ok(Some(_)));
    // On Unix, Child::kill sends SIGKILL: no handler, no clean-up, like `kill -9`.
    let _ = child.kill();
    let _ = child.wait();
    finished
}

/// Kills `args` at [`KILLS`] moments of a run that takes about `full`, checking after each
/// that `check` accepts the output.
fn kill_at_random_moments(
    dir: &Path,
    args: &[&str],
    full: Duration,
    seed: u64,
    mut check: impl FnMut(usize) -> bool,
) {
    let mut rng = Lcg(seed);
    let mut killed_mid_run = 0;
    for k in 0..KILLS {
        let at = if k % 3 == 2 {
            0.8 + 0.18 * rng.unit()
        } else {
            0.02 + 0.96 * rng.unit()
        };
        let delay = full.mul_f64(at);
        let finished = run_and_kill(dir, args, delay);
        killed_mid_run += usize::from(!finished);
        assert!(
            check(k),
            "kill {k} at {delay:?} ({at:.2} of a run) left a torn output"
        );
    }
    // Most kills must have landed inside a run, or this tested nothing.
    assert!(
        killed_mid_run >= KILLS / 2,
        "only {killed_mid_run} kills hit a running nif"
    );
}

/// The shortest of three complete runs of `nif ARGS` in `dir`, each of which must succeed.
fn shortest_run(dir: &Path, args: &[&str]) -> Duration {
    (0..3)
        .map(|_| {
            let started = Instant::now();
            let o = nif(dir, args);
            assert!(o.status.success(), "{}", text(&o));
            started.elapsed()
        })
        .min()
        .unwrap_or_default()
}

/// Only the outputs and possibly stray temporary files (what a `kill -9` mid-write leaves).
fn assert_only(dir: &Path, expected: &[&str]) {
    for e in std::fs::read_dir(dir).expect("list the folder") {
        let name = e
            .expect("a folder entry")
            .file_name()
            .to_string_lossy()
            .into_owned();
        let stray_temp = name.starts_with(".nif-") && name.ends_with(".tmp");
        assert!(
            expected.contains(&name.as_str()) || stray_temp,
            "unexpected file {name}"
        );
    }
}

#[test]
fn compress_killed_at_any_moment_leaves_the_old_file_or_a_complete_new_one() {
    let dir = tempfile::tempdir().unwrap();
    write_grid(&dir.path().join("grid.npy"));
    let args = |seed: &'static str| {
        [
            "compress",
            "grid.npy",
            "-o",
            "out.nif",
            "--ratio",
            "20",
            "--steps",
            "1000",
            "--threads",
            "1",
            "--seed",
            seed,
            "-q",
        ]
    };
    let o = nif(dir.path(), &args("1"));
    assert!(o.status.success(), "{}", text(&o));
    let old = std::fs::read(dir.path().join("out.nif")).unwrap();
    // Time complete runs of the command that will be killed.
    let full = shortest_run(dir.path(), &args("2"));
    let new = std::fs::read(dir.path().join("out.nif")).unwrap();
    assert_ne!(old, new, "the two runs must give different files");
    std::fs::write(dir.path().join("out.nif"), &old).unwrap();

    let out = dir.path().join("out.nif");
    kill_at_random_moments(dir.path(), &args("2"), full, 7, |_| {
        // The new file's metadata records the run's seconds, so it is checked by loading it:
        // the reader refuses a truncated or torn file.
        let whole = std::fs::read(&out).unwrap() == old || NifFile::read(&out).is_ok();
        // Put the old file back, so every kill starts from it.
        std::fs::write(&out, &old).unwrap();
        whole
    });
    assert_only(dir.path(), &["grid.npy", "out.nif"]);
}

#[test]
fn render_killed_at_any_moment_leaves_the_old_images_or_complete_new_ones() {
    let dir = tempfile::tempdir().unwrap();
    let args = |azimuth: &'static str| {
        [
            "render",
            "--backend",
            "cpu",
            "--size",
            "480x360",
            "--azimuth",
            azimuth,
            "-o",
            "a.png",
            "--heatmap",
            "h.png",
            "--exr",
            "a.exr",
            "--stats-json",
            "s.json",
            "-q",
        ]
    };
    let names = ["a.png", "h.png", "a.exr", "s.json"];
    let read_all = || names.map(|n| std::fs::read(dir.path().join(n)).unwrap());
    let o = nif(dir.path(), &args("10"));
    assert!(o.status.success(), "{}", text(&o));
    let old = read_all();
    let full = shortest_run(dir.path(), &args("50"));
    let new = read_all();
    for i in [0, 2] {
        assert_ne!(old[i], new[i], "{}: the two views must differ", names[i]);
    }
    let restore = || {
        for (n, b) in names.iter().zip(&old) {
            std::fs::write(dir.path().join(n), b).unwrap();
        }
    };
    restore();
    kill_at_random_moments(dir.path(), &args("50"), full, 11, |_| {
        let now = read_all();
        // Each output on its own is the old file or the new one; outputs are written one after
        // another, so a kill between two leaves a mix, which is fine.
        // The stats JSON records the run's seconds: it must parse. The images are exact.
        let whole = (0..names.len()).all(|i| {
            now[i] == old[i]
                || now[i] == new[i]
                || (names[i] == "s.json"
                    && serde_json::from_slice::<serde_json::Value>(&now[i]).is_ok())
        });
        restore();
        whole
    });
    assert_only(dir.path(), &names);
}
