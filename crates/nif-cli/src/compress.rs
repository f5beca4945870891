//! `nif compress` and `nif demo`: a dataset into one `.nif` file, with a progress bar.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use nif_core::{Camera, Scene};
use nif_render::output::{write_heatmap_png, write_png};
use nif_render::{MarchMode, RenderSettings, create_renderer};
use nif_train::compress::{
    CompressObserver, CompressOptions, DomainChoice, Summary, Target, compress, compress_dataset,
    compress_surface, tangle_grid,
};
use nif_train::preprocess::PrepareOptions;
use nif_train::readers::ReadOptions;
use nif_train::train::{Control, Progress, Role, TrainPreset};

use crate::args::{MarchArgs, RawArgs, check_outputs, ensure_parent};

/// Training knobs shared by `compress` and `demo`.
#[derive(Args, Debug, Clone)]
pub(crate) struct TrainArgs {
    /// Training preset: `default` (nif's measured best accuracy per second) or `paper` (8 blocks,
    /// 40 epochs, learning-rate half-life of 2 epochs).
    #[arg(long, default_value = "default", value_parser = parse_preset)]
    preset: TrainPreset,
    /// Passes over the data (overrides the preset's step budget).
    #[arg(long)]
    epochs: Option<usize>,
    /// Optimiser steps (overrides the preset's).
    #[arg(long)]
    steps: Option<usize>,
    /// Samples per optimiser step.
    #[arg(long)]
    batch: Option<usize>,
    /// Value network width m (default: the widest that fits the ratio).
    #[arg(long)]
    width: Option<usize>,
    /// Value network residual blocks l (default: chosen with the width for the budget).
    #[arg(long)]
    blocks: Option<usize>,
    /// Fourier frequencies L of the value network's input encoding (0 = raw coordinates), or
    /// `auto`: 10 on a grid; on unstructured or scattered data the one of 10, 6, 4, 2, 0 whose
    /// short trial predicts held-out samples best (tiny networks with L = 10 can fit every
    /// sample and be noise between them).
    #[arg(long, default_value = "auto", value_parser = parse_fourier)]
    fourier: Fourier,
    /// Seed of initialisation, shuffling and SDF sampling: same seed and threads, same file.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Store weights as f16 (half the bytes, about 3 decimal digits): `--bits 16`.
    #[arg(long, conflicts_with = "bits")]
    f16: bool,
    /// Bits per weight: 32 (f32, the default), 16 (f16), or 1–12: each hidden weight matrix as a
    /// k-means codebook of 2^b entries and b-bit indices, biases and the first and last layers
    /// in f16, after a short quantisation-aware fine-tune (NeurComp's scheme; 8 is a good
    /// choice). With a target (--psnr, …) and no --bits, the search picks the width.
    #[arg(long, value_name = "B")]
    bits: Option<u32>,
    /// Steps of the quantisation-aware fine-tune (default: a tenth of the training, 500–10,000).
    #[arg(long, value_name = "N")]
    fine_tune_steps: Option<usize>,
    /// A budget for training, seconds: the step counts shrink to fit (measured on this machine;
    /// the note printed says which --steps reproduces the run).
    #[arg(long, value_name = "SECONDS")]
    time: Option<f64>,
    /// Local Lipschitz bounds stored in the file: N³ bricks over the bounding cube, each with a
    /// bound on the value's slope (the data's and the trained network's, the larger times a
    /// safety factor of 2.5), one byte each; 0 stores none. Where a brick's bound is below the
    /// global L, the adaptive step goes further. Default: 32, or 16, 8 or 4 where 32³ (16³, 8³)
    /// bytes would be more than half the value network's bytes, and none where they would save
    /// under 2 % of the queries (a note says so; with --byte-ratio, whose sizing set their
    /// bytes aside, they are kept). Most 64.
    #[arg(long, value_name = "N")]
    lipschitz_bricks: Option<u32>,
    /// Print nothing but errors (and the JSON with --json).
    #[arg(short, long)]
    quiet: bool,
    /// Print the summary as JSON (keys parameters, ratio, psnr_db, max_abs_error,
    /// sdf_sign_accuracy, seconds, …).
    #[arg(long)]
    json: bool,
}

/// Arguments of `nif compress`.
#[derive(Args, Debug)]
pub(crate) struct CompressArgs {
    /// The dataset: .vti, .vtu, .vts, .vtr, .vtk, .npy, .raw/.bin (with --dims and --dtype), or
    /// an .obj surface (trains the domain network alone).
    input: PathBuf,
    /// Point array to compress: a name (`Temp`), a vector component (`V:0`) or magnitude (`V:mag`).
    #[arg(long)]
    field: Option<String>,
    /// Target compression ratio γ: samples per value-network parameter.
    #[arg(long, default_value_t = 50.0)]
    ratio: f64,
    /// Size the networks by the file instead: source bytes (f32 values, plus 12 bytes per point of
    /// unstructured data) over the file's bytes, header included.
    #[arg(long, value_name = "R", conflicts_with = "ratio")]
    byte_ratio: Option<f64>,
    /// Find the smallest network and bit width whose value PSNR (dB, on the range mapped to
    /// [−1, 1]) is at least this: short trials, then a full training (again larger after a miss,
    /// and once smaller after a run more than 0.5 dB over; the smallest that meets it is kept).
    #[arg(long, value_name = "DB", group = "target", conflicts_with_all = ["ratio", "byte_ratio"])]
    psnr: Option<f64>,
    /// As --psnr, for a largest |error| over the samples of at most E, in data units.
    #[arg(long, value_name = "E", group = "target", conflicts_with_all = ["ratio", "byte_ratio"])]
    max_error: Option<f64>,
    /// As --max-error, with E a fraction of the value range (SZ3's relative error bound).
    #[arg(long, value_name = "E", group = "target", conflicts_with_all = ["ratio", "byte_ratio"])]
    rel_error: Option<f64>,
    /// Find the smallest domain network whose SDF sign accuracy within 0.01 r of the boundary
    /// is at least this fraction (e.g. 0.97).
    #[arg(long, value_name = "FRACTION")]
    sdf_accuracy: Option<f64>,
    /// Target ratio of the domain network (coordinates per parameter; default: --ratio).
    #[arg(long)]
    domain_ratio: Option<f64>,
    /// Domain representation: auto (box for a complete grid; for a mesh its bounding box,
    /// sphere, a cylinder (along x, y, z or a fitted axis) or an oriented box where that fits the
    /// boundary as well as a network would, else a neural SDF), box, sphere, neural, or a
    /// boundary surface FILE.obj to train the neural SDF on.
    #[arg(long, default_value = "auto")]
    domain: String,
    /// SDF training samples.
    #[arg(long, default_value_t = 1_000_000)]
    sdf_samples: usize,
    /// Clamp of the domain network's loss, in units of the bounding radius r (DeepSDF's: errors
    /// are counted only within ±C of the boundary and where the sign is wrong); 0 trains on the
    /// plain squared error everywhere.
    #[arg(long, default_value_t = nif_train::compress::DEFAULT_SDF_CLAMP)]
    sdf_clamp: f32,
    #[command(flatten)]
    raw: RawArgs,
    /// Drop NaN/Inf samples instead of refusing them.
    #[arg(long)]
    drop_nonfinite: bool,
    /// Write a checkpoint next to the output every N optimiser steps.
    #[arg(long, value_name = "N")]
    checkpoint_every: Option<usize>,
    /// Resume from the checkpoints next to the output.
    #[arg(long)]
    resume: bool,
    /// Where to write the .nif file (written atomically: temporary file, then rename).
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    train: TrainArgs,
}

fn parse_preset(s: &str) -> Result<TrainPreset, String> {
    match s {
        "default" => Ok(TrainPreset::Default),
        "paper" => Ok(TrainPreset::Paper),
        _ => Err(format!("unknown preset {s:?} (expected default or paper)")),
    }
}

/// `--fourier`: `auto` (`None`) or a number.
#[derive(Clone, Copy, Debug)]
struct Fourier(Option<u32>);

fn parse_fourier(s: &str) -> Result<Fourier, String> {
    if s == "auto" {
        return Ok(Fourier(None));
    }
    s.parse::<u32>()
        .map(|l| Fourier(Some(l)))
        .map_err(|_| format!("{s:?}: expected auto or a number of frequencies"))
}

impl TrainArgs {
    fn apply(&self, o: &mut CompressOptions) {
        o.preset = self.preset;
        o.epochs = self.epochs;
        o.steps = self.steps;
        o.batch = self.batch;
        o.width = self.width;
        o.blocks = self.blocks;
        o.fourier = self.fourier.0;
        o.seed = self.seed;
        o.threads = self.threads;
        o.bits = if self.f16 { Some(16) } else { self.bits };
        o.fine_tune_steps = self.fine_tune_steps;
        o.time = self.time;
        o.lipschitz_bricks = self.lipschitz_bricks;
    }

    fn quiet(&self) -> bool {
        self.quiet || self.json
    }
}

pub(crate) fn set_threads(threads: usize) {
    if threads > 0 {
        // Fails only if the pool already exists, which it does not this early.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global();
    }
}

pub(crate) fn run(a: &CompressArgs) -> Result<()> {
    set_threads(a.train.threads);
    let raw = a.raw.layout()?;
    let mut opts = CompressOptions {
        read: ReadOptions {
            field: a.field.clone(),
            raw,
        },
        prepare: PrepareOptions {
            drop_nonfinite: a.drop_nonfinite,
        },
        ratio: a.ratio,
        byte_ratio: a.byte_ratio,
        target: match (a.psnr, a.max_error, a.rel_error) {
            (Some(p), _, _) if !(p.is_finite() && p > 0.0) => {
                bail!("--psnr {p} must be a positive number of dB")
            }
            (_, Some(e), _) if !(e.is_finite() && e > 0.0) => {
                bail!("--max-error {e} must be a positive number, in data units")
            }
            (_, _, Some(e)) if !(e.is_finite() && e > 0.0 && e < 1.0) => {
                bail!("--rel-error {e} must lie between 0 and 1 (a fraction of the value range)")
            }
            (Some(p), _, _) => Some(Target::Psnr(p)),
            (_, Some(e), _) => Some(Target::MaxError(e)),
            (_, _, Some(e)) => Some(Target::RelError(e)),
            _ => None,
        },
        sdf_accuracy: match a.sdf_accuracy {
            Some(f) if !(f.is_finite() && f > 0.0 && f <= 1.0) => {
                bail!("--sdf-accuracy {f} must be a fraction above 0 and at most 1 (e.g. 0.97)")
            }
            f => f,
        },
        domain_ratio: a.domain_ratio,
        domain: a.domain.parse::<DomainChoice>()?,
        sdf_samples: a.sdf_samples,
        sdf_clamp: match a.sdf_clamp {
            0.0 => None,
            c if c.is_finite() && c > 0.0 => Some(c),
            c => bail!("--sdf-clamp {c} must be 0 (no clamp) or a positive fraction of r"),
        },
        checkpoint_every: a.checkpoint_every,
        resume: a.resume,
        output: a.output.clone(),
        ..CompressOptions::default()
    };
    a.train.apply(&mut opts);
    if !a.input.exists() {
        bail!("{}: no such file", a.input.display());
    }
    let mut inputs = vec![("dataset", a.input.as_path())];
    if let DomainChoice::Obj(surface) = &opts.domain {
        inputs.push(("--domain", surface.as_path()));
    }
    let checkpoints = nif_train::compress::checkpoint_paths(&a.output);
    let mut outputs = vec![("--output", a.output.as_path())];
    outputs.extend(checkpoints.iter().map(|c| ("its checkpoint", c.as_path())));
    check_outputs(&inputs, &outputs)?;
    if a.resume && !checkpoints.iter().any(|c| c.exists()) {
        eprintln!(
            "note: --resume: no checkpoint beside {} (such as {}): training from the start",
            a.output.display(),
            checkpoints
                .first()
                .map_or_else(String::new, |c| c.display().to_string())
        );
    }
    let mut obs = Bar::new(a.train.quiet());
    let is_obj = a
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    let (file, summary) = if is_obj {
        compress_surface(&a.input, &opts, &mut obs)?
    } else {
        compress(&a.input, &opts, &mut obs)?
    };
    obs.finish();
    file.write(&ensure_parent(&a.output)?)
        .with_context(|| format!("writing {}", a.output.display()))?;
    for c in &checkpoints {
        let _ = std::fs::remove_file(c);
    }
    report(&summary, &a.output, a.train.json, a.train.quiet)
}

fn report(s: &Summary, out: &Path, json: bool, quiet: bool) -> Result<()> {
    if json {
        let mut v = serde_json::to_value(s)?;
        // A file with no value network (a surface's) has no value error to report: null, not 0.
        if s.value_parameters == 0 {
            for k in [
                "psnr_db",
                "max_abs_error",
                "max_abs_error_data",
                "mean_abs_error",
            ] {
                if let Some(x) = v.get_mut(k) {
                    *x = serde_json::Value::Null;
                }
            }
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    if quiet {
        return Ok(());
    }
    println!("wrote {} ({} bytes)", out.display(), s.file_bytes);
    let bits = match s.bits {
        32 => "f32".to_string(),
        16 => "f16".to_string(),
        b => format!("{b}-bit codebooks"),
    };
    println!(
        "  parameters: {} value + {} domain ({bits}) · ratio γ = {:.1} samples/parameter · byte \
         ratio {:.1}×",
        s.value_parameters, s.domain_parameters, s.ratio, s.byte_ratio
    );
    if s.value_parameters > 0 {
        println!(
            "  values: PSNR {:.2} dB · max |error| {:.4} ({:.4} in data units) · mean |error| {:.5}",
            s.psnr_db, s.max_abs_error, s.max_abs_error_data, s.mean_abs_error
        );
    }
    match (s.sdf_sign_accuracy, s.sdf_mean_abs_error) {
        (Some(acc), Some(err)) if s.domain_parameters == 0 => println!(
            "  domain: {} (analytic, fitted to the boundary) · SDF sign accuracy {:.2} % · mean \
             |error| {:.4} r",
            s.domain,
            100.0 * acc,
            err
        ),
        (Some(acc), Some(err)) => println!(
            "  domain: {} · SDF sign accuracy {:.2} % · mean |error| {:.4} r",
            s.domain,
            100.0 * acc,
            err
        ),
        _ => println!("  domain: {} (analytic, no network)", s.domain),
    }
    if let Some(b) = &s.lipschitz_bricks {
        println!(
            "  Lipschitz bricks: {n}³ ({} bytes) · median bound inside the domain {:.2} × L · \
             {} bricks outside",
            b.per_axis.pow(3),
            b.median_over_global,
            b.outside,
            n = b.per_axis,
        );
    }
    if let Some(met) = s.target_met {
        println!(
            "  target {}: {} trial(s) searched",
            if met { "met" } else { "NOT met" },
            s.search.len()
        );
    }
    println!(
        "  time: {:.1} s (value training {:.1} s over {} steps + {} fine-tune, domain {:.1} s)",
        s.seconds, s.value_train_seconds, s.value_steps, s.fine_tune_steps, s.domain_seconds
    );
    Ok(())
}

/// Progress bar and stage messages on stderr.
struct Bar {
    quiet: bool,
    bar: Option<ProgressBar>,
}

impl Bar {
    fn new(quiet: bool) -> Self {
        Self { quiet, bar: None }
    }

    fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

impl CompressObserver for Bar {
    fn stage(&mut self, stage: &str) {
        self.finish();
        if !self.quiet {
            eprintln!("{stage}…");
        }
    }

    fn note(&mut self, note: &str) {
        if !self.quiet {
            eprintln!("note: {note}");
        }
    }

    fn progress(&mut self, role: Role, p: &Progress) -> Control {
        if self.quiet {
            return Control::Continue;
        }
        let bar = self.bar.get_or_insert_with(|| {
            let b = ProgressBar::new(p.total_steps as u64);
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} steps · {msg} · ETA {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_prefix(match role {
                Role::Value => "value ",
                Role::Domain => "domain",
            });
            b.enable_steady_tick(Duration::from_millis(250));
            b
        });
        bar.set_position(p.step as u64);
        let quality = match role {
            Role::Value => format!("PSNR {:.1} dB", p.psnr_db),
            Role::Domain => format!("loss {:.2e}", p.loss),
        };
        bar.set_message(format!(
            "loss {:.2e} · {quality} · {:.0}k samples/s",
            p.loss,
            p.samples_per_s / 1e3
        ));
        Control::Continue
    }
}

/// Arguments of `nif demo`.
#[derive(Args, Debug)]
pub(crate) struct DemoArgs {
    /// Lattice points per axis on which the tangle-cube is sampled.
    #[arg(long, default_value_t = 64)]
    grid: usize,
    /// Value-network parameters to aim for (the paper's CUDA benchmark used 703).
    #[arg(long, default_value_t = 700)]
    parameters: usize,
    /// Where to write the compressed scene.
    #[arg(short, long, default_value = "demo.nif")]
    output: PathBuf,
    /// Where to write the rendered image (a step heat map is written beside it).
    #[arg(long, default_value = "demo.png")]
    image: PathBuf,
    /// Image size.
    #[arg(long, default_value = "512x512", value_parser = crate::args::parse_size)]
    size: (u32, u32),
    #[command(flatten)]
    march: MarchArgs,
    #[command(flatten)]
    train: TrainArgs,
}

pub(crate) fn demo(a: &DemoArgs) -> Result<()> {
    set_threads(a.train.threads);
    if a.grid < 4 || a.grid > 512 {
        bail!("--grid {} must lie in 4..=512", a.grid);
    }
    let quiet = a.train.quiet();
    check_outputs(
        &[],
        &[
            ("--output", a.output.as_path()),
            ("--image", a.image.as_path()),
        ],
    )?;
    let ds = tangle_grid(a.grid);
    let samples = ds.values.len();
    let mut opts = CompressOptions {
        ratio: samples as f64 / a.parameters.max(1) as f64,
        output: a.output.clone(),
        ..Default::default()
    };
    a.train.apply(&mut opts);
    if !quiet {
        eprintln!(
            "nif demo: the tangle-cube sampled on {}³ = {samples} points, compressed to ~{} value parameters",
            a.grid, a.parameters
        );
    }
    let mut obs = Bar::new(quiet);
    let (mut file, mut summary) = compress_dataset(&ds, &opts, &mut obs)?;
    obs.finish();
    file.scene.iso = Scene::tangle().iso;
    // The isovalue is in the header, so the size printed is taken again (the header's padding
    // can move by a few bytes with its digits).
    let bytes = file.to_bytes()?.len();
    summary.byte_ratio *= summary.file_bytes as f64 / bytes.max(1) as f64;
    summary.file_bytes = bytes;
    file.write(&ensure_parent(&a.output)?)?;
    report(&summary, &a.output, a.train.json, a.train.quiet)?;

    let (w, h) = a.size;
    let camera = Camera::orbit(30.0, 20.0, nif_core::camera::DEFAULT_DISTANCE, w, h);
    let settings = a.march.settings()?;
    let chosen = create_renderer(a.march.backend)?;
    let mut renderer = chosen.renderer;
    if !quiet {
        eprintln!("rendering: {} on {}", chosen.reason, renderer.device());
    }
    let frame = renderer.render(&file.scene, &camera, &settings)?;
    write_png(&ensure_parent(&a.image)?, w, h, &frame.color)?;
    let heat = a.image.with_file_name(format!(
        "{}-queries.png",
        a.image
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("demo")
    ));
    write_heatmap_png(&heat, w, h, &frame.queries(), None, "queries per pixel")?;
    // How true is the picture? The same view of the exact analytic scene.
    let exact = renderer.render(
        &Scene::tangle(),
        &camera,
        &RenderSettings::mode(MarchMode::Combined),
    )?;
    if !quiet {
        println!(
            "rendered {}×{} {} in {:.3} s: {:.2} queries/pixel → {} (heat map of queries: {})",
            w,
            h,
            frame.stats.mode,
            frame.stats.seconds,
            frame.stats.queries_per_pixel(),
            a.image.display(),
            heat.display()
        );
        println!(
            "  hit mask agrees with the exact analytic tangle-cube on {:.2} % of pixels",
            100.0 * frame.hit_agreement(&exact)
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use nif_core::{Camera, Scene};
    use nif_render::stability::{measure, reference_frame};
    use nif_render::{MarchMode, RenderSettings};
    use nif_train::compress::{CompressOptions, Quiet, compress_dataset, tangle_grid};

    /// A network compressed with its Lipschitz bricks renders with no more queries in the
    /// adaptive modes and hits where the exhaustive δ/10 march of the same network does as well
    /// as without the bricks (the global L of the data is no bound on the network either, so
    /// neither is perfect: the bricks must not be worse).
    #[test]
    fn bricks_keep_the_hits_of_the_exhaustive_march() {
        let opts = CompressOptions {
            ratio: 15.0,
            steps: Some(3000),
            threads: 1,
            lipschitz_bricks: Some(8),
            output: std::env::temp_dir().join("nif-cli-bricks-test.nif"),
            ..CompressOptions::default()
        };
        let (file, _) = compress_dataset(&tangle_grid(24), &opts, &mut Quiet).unwrap();
        let local = file.scene;
        assert_eq!(local.bricks.as_ref().map(|b| b.per_axis()), Some(8));
        let global = Scene {
            bricks: None,
            ..local.clone()
        };
        let (mut pixels, mut ref_hits) = (0, 0);
        let (mut q_local, mut q_global) = (0.0, 0.0);
        for (az, el) in [(30.0, 20.0), (-110.0, -35.0), (200.0, 65.0), (75.0, 5.0)] {
            let cam = Camera::orbit(az, el, 3.0, 64, 64);
            let reference = reference_frame(&global, &cam).unwrap();
            for mode in [MarchMode::Adaptive, MarchMode::Combined] {
                let settings = RenderSettings::mode(mode);
                let l = measure(&local, &global, &reference, &cam, &settings).unwrap();
                let g = measure(&global, &global, &reference, &cam, &settings).unwrap();
                assert!(
                    l.missed + l.spurious <= g.missed + g.spurious + 2,
                    "{mode:?} from ({az}, {el}): with bricks {l:?}, without {g:?}"
                );
                q_local += l.queries_per_pixel;
                q_global += g.queries_per_pixel;
                pixels += l.pixels;
                ref_hits += l.reference_hits;
            }
        }
        assert!(
            ref_hits > pixels / 20,
            "{ref_hits} reference hits: too few to compare"
        );
        assert!(
            q_local <= q_global,
            "{q_local} queries per pixel with bricks, {q_global} without"
        );
    }
}

/// Measurement for `bench/bricks.sh` (not a check): each `.nif` of `$NIF_BRICKS_FILES` (space
/// separated) rendered in the adaptive modes with and without its bricks, against the
/// exhaustive δ/10 march of its network, from `$NIF_BRICKS_CAMERAS` (default 4) cameras at
/// 128²; one JSON line per file and mode.
#[cfg(test)]
mod measurement {
    use nif_core::weights::NifFile;
    use nif_core::{Camera, Scene};
    use nif_render::stability::{Comparison, measure, reference_frame};
    use nif_render::{MarchMode, RenderSettings};

    #[test]
    #[ignore = "a measurement for bench/bricks.sh: needs $NIF_BRICKS_FILES"]
    fn bricks_against_the_exhaustive_march() {
        let files = std::env::var("NIF_BRICKS_FILES").unwrap_or_default();
        let cameras: usize = std::env::var("NIF_BRICKS_CAMERAS")
            .ok()
            .and_then(|c| c.parse().ok())
            .unwrap_or(4);
        for path in files.split_whitespace() {
            let local = NifFile::read(std::path::Path::new(path)).unwrap().scene;
            let global = Scene {
                bricks: None,
                ..local.clone()
            };
            let mut sums = vec![(Comparison::default(), Comparison::default()); 2];
            for c in 0..cameras {
                // Spread over the sphere: golden-angle azimuths, elevations from −60° to 60°.
                let az = 137.507_77 * c as f32;
                let el = -60.0 + 120.0 * (c as f32 + 0.5) / cameras as f32;
                let cam = Camera::orbit(az, el, 3.0, 128, 128);
                let reference = reference_frame(&global, &cam).unwrap();
                for (i, mode) in [MarchMode::Adaptive, MarchMode::Combined]
                    .iter()
                    .enumerate()
                {
                    let settings = RenderSettings::mode(*mode);
                    let l = measure(&local, &global, &reference, &cam, &settings).unwrap();
                    let g = measure(&global, &global, &reference, &cam, &settings).unwrap();
                    let (with, without) = &mut sums[i];
                    for (sum, x) in [(with, l), (without, g)] {
                        sum.pixels += x.pixels;
                        sum.reference_hits += x.reference_hits;
                        sum.missed += x.missed;
                        sum.spurious += x.spurious;
                        sum.depth_far += x.depth_far;
                        sum.queries_per_pixel += x.queries_per_pixel / cameras as f64;
                    }
                }
            }
            for (mode, (l, g)) in ["adaptive", "combined"].iter().zip(&sums) {
                println!(
                    "{}",
                    serde_json::json!({
                        "file": path, "mode": mode, "reference_hits": l.reference_hits,
                        "pixels": l.pixels,
                        "with_bricks": {"missed": l.missed, "spurious": l.spurious,
                                        "depth_far": l.depth_far,
                                        "queries_per_pixel": l.queries_per_pixel},
                        "without": {"missed": g.missed, "spurious": g.spurious,
                                    "depth_far": g.depth_far,
                                    "queries_per_pixel": g.queries_per_pixel},
                    })
                );
            }
        }
    }
}
