//! The real `nif view` window under Xvfb: `nif view --scene tangle --frames 30 --screenshot
//! out.png` must exit 0 and the screenshot must show the surface (blue pixels), not a blank or
//! background-only window; with `--backend cpu` through the upload path, with `--backend wgpu`
//! through the zero-copy path (the command prints which). The window itself is drawn with wgpu,
//! so without a GPU adapter both print a loud SKIP, and fail when `NIF_REQUIRE_GPU=1`. Without
//! `xvfb-run` the tests print a loud SKIP, and fail when `NIF_REQUIRE_DISPLAY=1`. Also: with no
//! display at all, the command fails with a message that points to `nif render`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

fn have(tool: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(tool).is_file()))
}

/// A surface pixel of the tangle's headlight shading: clearly blue.
fn is_surface_blue(p: &[u8; 4]) -> bool {
    let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
    b > 80 && b > r + 25 && b >= g
}

/// Whether `VAR=1` is set: then a missing display or GPU is a failure, not a skip.
fn required(var: &str) -> bool {
    std::env::var_os(var).is_some_and(|v| v == "1")
}

/// A loud SKIP line, straight to stderr: libtest hides what a passing test prints with
/// `eprintln!`, and a skip must show.
fn skip(test: &str, why: &str) {
    let _ = writeln!(std::io::stderr(), "\n*** SKIP {test}: {why} ***\n");
}

/// Whether xvfb-run is here; without it, a loud SKIP (a failure under `NIF_REQUIRE_DISPLAY=1`).
fn xvfb_or_skip(test: &str) -> bool {
    if have("xvfb-run") && have("Xvfb") {
        return true;
    }
    assert!(
        !required("NIF_REQUIRE_DISPLAY"),
        "NIF_REQUIRE_DISPLAY=1 but xvfb-run/Xvfb is not installed"
    );
    skip(test, "xvfb-run/Xvfb not found");
    false
}

/// Whether a failed `nif view` run is eframe finding no GPU adapter to draw the window with
/// (its `WGPU error`); then a loud SKIP, and `true`, unless `NIF_REQUIRE_GPU=1`.
fn no_gpu_skip(test: &str, ok: bool, log: &str) -> bool {
    if ok || !log.contains("WGPU error") || required("NIF_REQUIRE_GPU") {
        return false;
    }
    skip(test, &format!("no GPU adapter for the window:\n{log}"));
    true
}

/// A `nif view` run under Xvfb: whether it succeeded, its stdout, both streams for messages,
/// and its screenshot (in a folder that lives as long as the run).
struct ViewRun {
    backend: String,
    ok: bool,
    stdout: String,
    log: String,
    screenshot: PathBuf,
    _dir: tempfile::TempDir,
}

/// Runs `nif view --backend <backend> … --screenshot out.png` under Xvfb in a fresh folder;
/// `None` without xvfb-run ([`xvfb_or_skip`]: a loud SKIP, or a failure).
fn view_under_xvfb(test: &str, backend: &str) -> Option<ViewRun> {
    if !xvfb_or_skip(test) {
        return None;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let screenshot = dir.path().join("out.png");
    let output = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1024x768x24"])
        .arg(env!("CARGO_BIN_EXE_nif"))
        .args([
            "view",
            "--scene",
            "tangle",
            "--backend",
            backend,
            "--size",
            "480x320",
            "--frames",
            "30",
        ])
        .arg("--screenshot")
        .arg(&screenshot)
        .output()
        .expect("run xvfb-run");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let log = format!(
        "status {}\nstdout:\n{stdout}\nstderr:\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    Some(ViewRun {
        backend: backend.into(),
        ok: output.status.success(),
        stdout,
        log,
        screenshot,
        _dir: dir,
    })
}

impl ViewRun {
    /// Asserts that the run succeeded, drew the viewport by `viewport` (`upload`, `zero-copy`;
    /// `why` says what that means for this backend), and that the screenshot shows the surface.
    fn assert_shows_the_surface(&self, viewport: &str, why: &str) {
        assert!(
            self.ok,
            "nif view --backend {} failed:\n{}",
            self.backend, self.log
        );
        assert!(
            self.stdout.contains(&format!("viewport: {viewport}")),
            "{why}:\n{}",
            self.log
        );
        check_screenshot(&self.screenshot, &self.log);
    }
}

#[test]
fn window_screenshot_shows_the_surface() {
    const TEST: &str = "window_screenshot_shows_the_surface";
    let Some(run) = view_under_xvfb(TEST, "cpu") else {
        return;
    };
    if no_gpu_skip(TEST, run.ok, &run.log) {
        return;
    }
    run.assert_shows_the_surface("upload", "the CPU backend's frames are uploaded");
}

/// With `--backend wgpu`, eframe's own wgpu device renders the viewport into a texture egui
/// samples (no copy through the CPU), and the screenshot still shows the surface. Without a GPU
/// adapter (so no zero-copy), a loud SKIP; with `NIF_REQUIRE_GPU=1` a failure.
#[test]
fn wgpu_window_takes_the_zero_copy_path() {
    const TEST: &str = "wgpu_window_takes_the_zero_copy_path";
    let Some(run) = view_under_xvfb(TEST, "wgpu") else {
        return;
    };
    let zero_copy = run.ok && run.stdout.contains("viewport: zero-copy");
    if !(zero_copy || required("NIF_REQUIRE_GPU")) {
        skip(TEST, &format!("no zero-copy here:\n{}", run.log));
        return;
    }
    run.assert_shows_the_surface(
        "zero-copy",
        "the wgpu backend on eframe's device should draw the viewport without a CPU copy",
    );
}

/// Points the side panel may take at the right edge.
const SIDE_PANEL: u32 = 280;

fn check_screenshot(path: &Path, log: &str) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("screenshot {}: {e}\n{log}", path.display()))
        .to_rgba8();
    let total = (img.width() * img.height()) as usize;
    assert!(
        img.width() >= 200 && img.height() >= 150,
        "tiny screenshot {:?}",
        img.dimensions()
    );
    // Only the viewport, left of the side panel (whose slider fills are blue too).
    let view_w = img.width().saturating_sub(SIDE_PANEL);
    let view_total = (view_w * img.height()) as usize;
    let blue = img
        .enumerate_pixels()
        .filter(|(x, _, p)| *x < view_w && is_surface_blue(&p.0))
        .count();
    let first = img.get_pixel(0, 0).0;
    let same_as_corner = img.pixels().filter(|p| p.0 == first).count();
    eprintln!(
        "screenshot {}×{}: {blue} surface-blue pixels, {same_as_corner} like the corner",
        img.width(),
        img.height()
    );
    assert!(
        blue > view_total / 20,
        "only {blue} of {view_total} viewport pixels are surface blue\n{log}"
    );
    assert!(
        same_as_corner < total * 95 / 100,
        "the screenshot is nearly one colour\n{log}"
    );
}

#[test]
fn no_display_points_to_render() {
    let output = Command::new(env!("CARGO_BIN_EXE_nif"))
        .args(["view", "--scene", "tangle"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run nif");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success(),
        "nif view without a display must fail"
    );
    assert!(
        stderr.contains("nif render"),
        "message should point to `nif render`: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}
