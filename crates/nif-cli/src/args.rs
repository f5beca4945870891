//! Arguments shared by several commands: the scene, the camera, the marching settings.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use nif_core::weights::NifFile;
use nif_core::{Camera, Scene};
use nif_render::settings::BoxClip;
use nif_render::{BackendChoice, MarchMode, RenderSettings, Retraction};

/// Which scene to render.
#[derive(Args, Debug, Clone)]
pub(crate) struct SceneArgs {
    /// `tangle` (the built-in analytic tangle-cube of the paper) or a `.nif` file.
    #[arg(long, default_value = "tangle", value_name = "tangle|FILE")]
    pub scene: String,
    /// Isovalue in data units (default: the scene's own, −0.4 for the tangle-cube).
    #[arg(long, allow_negative_numbers = true)]
    pub iso: Option<f32>,
}

impl SceneArgs {
    /// The file this scene is read from, as a (flag, path) input for [`check_outputs`]: none for
    /// the built-in tangle-cube.
    pub(crate) fn inputs(&self) -> Vec<(&'static str, &Path)> {
        if self.scene == "tangle" {
            Vec::new()
        } else {
            vec![("--scene", Path::new(&self.scene))]
        }
    }

    /// Loads the scene, applying `--iso`.
    pub(crate) fn load(&self) -> Result<Scene> {
        let mut scene = if self.scene == "tangle" {
            Scene::tangle()
        } else {
            load_file(Path::new(&self.scene))?.scene
        };
        if let Some(iso) = self.iso {
            if !iso.is_finite() {
                bail!("--iso {iso} is not a finite number");
            }
            scene.iso = iso;
        }
        Ok(scene)
    }
}

/// The layout of a headerless raw dataset (`.raw`, `.bin`), for the commands that read one.
#[derive(Args, Debug, Clone, Default)]
pub(crate) struct RawArgs {
    /// Grid dimensions of a raw file, `X,Y,Z` (x fastest).
    #[arg(long, value_parser = parse_dims, value_name = "X,Y,Z")]
    pub dims: Option<[usize; 3]>,
    /// Sample type of a raw file (little-endian): f32, f64, u8, u16, i16, i32.
    #[arg(long)]
    pub dtype: Option<String>,
}

impl RawArgs {
    /// The layout given, `None` when neither flag is: both or neither.
    pub(crate) fn layout(&self) -> Result<Option<([usize; 3], nif_train::readers::RawType)>> {
        match (&self.dims, &self.dtype) {
            (Some(d), Some(t)) => Ok(Some((
                *d,
                t.parse().map_err(|e| anyhow::anyhow!("--dtype: {e}"))?,
            ))),
            (None, None) => Ok(None),
            _ => bail!("a raw file needs both --dims X,Y,Z and --dtype"),
        }
    }
}

/// `--dims X,Y,Z`: three positive sizes.
fn parse_dims(s: &str) -> Result<[usize; 3], String> {
    let v: Vec<usize> = s
        .split(',')
        .map(|p| p.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{s:?} is not X,Y,Z"))?;
    match v[..] {
        [x, y, z] if x > 0 && y > 0 && z > 0 => Ok([x, y, z]),
        _ => Err(format!("{s:?}: give three positive sizes, X,Y,Z")),
    }
}

/// Reads a `.nif` file, saying which file failed.
pub(crate) fn load_file(path: &Path) -> Result<NifFile> {
    if !path.exists() {
        bail!(
            "{}: no such file (expected `tangle` or a .nif file written by `nif compress`)",
            path.display()
        );
    }
    Ok(NifFile::read(path)?)
}

/// Where the camera is and what it sees.
#[derive(Args, Debug, Clone)]
pub(crate) struct CameraArgs {
    /// Image size in pixels.
    #[arg(long, default_value = "512x512", value_parser = parse_size, value_name = "WxH")]
    pub size: (u32, u32),
    /// Camera azimuth around the vertical axis, degrees.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    pub azimuth: f32,
    /// Camera elevation above the horizontal plane, degrees.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub elevation: f32,
    /// Camera distance from the centre, in units of the domain's bounding-sphere radius.
    #[arg(long, default_value_t = nif_core::camera::DEFAULT_DISTANCE)]
    pub distance: f32,
    /// Vertical field of view, degrees.
    #[arg(long, default_value_t = nif_core::camera::DEFAULT_FOV_DEG)]
    pub fov: f32,
}

impl CameraArgs {
    /// The camera these arguments describe.
    pub(crate) fn camera(&self) -> Result<Camera> {
        let (w, h) = self.size;
        if self.elevation.is_nan() || self.elevation.abs() >= 90.0 {
            bail!(
                "--elevation {}: must lie strictly between -90 and 90 degrees (straight above \
                 or below, the picture's up direction is undefined)",
                self.elevation
            );
        }
        if !(self.distance > 0.0 && self.distance <= 1e6) {
            bail!(
                "--distance {}: must be above 0 and at most 1e6 bounding-sphere radii",
                self.distance
            );
        }
        let mut cam = Camera::orbit(self.azimuth, self.elevation, self.distance, w, h);
        cam.fov_y_deg = self.fov;
        cam.validate()?;
        if cam.eye.length() <= 1.0 {
            eprintln!(
                "note: the camera is inside the bounding sphere (distance {} ≤ 1)",
                self.distance
            );
        }
        Ok(cam)
    }
}

/// `WxH` → (W, H).
pub(crate) fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?} is not WxH (e.g. 800x600)"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("{v:?} in {s:?} is not a whole number"))
    };
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("{s}: each side must lie in 1..=16384"));
    }
    Ok((w, h))
}

/// How to march.
#[derive(Args, Debug, Clone)]
pub(crate) struct MarchArgs {
    /// Marching mode: baseline, adaptive (Lipschitz steps), lod (level-of-detail cascade) or
    /// combined (both).
    #[arg(long, default_value = "combined", value_parser = parse_mode)]
    pub mode: MarchMode,
    /// Backend: auto (a GPU if there is one, else the CPU), cpu, wgpu or cuda.
    #[arg(long, default_value = "auto", value_parser = parse_backend)]
    pub backend: BackendChoice,
    /// Steps per ray per pass before giving up, counted in SDF queries (default: enough for a
    /// baseline ray across the bounding sphere).
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// Sphere-tracing factor κ in (0, 1] (default 1 for analytic SDFs, 0.9 for neural ones).
    #[arg(long)]
    pub kappa: Option<f32>,
    /// Passes of the level-of-detail cascade.
    #[arg(long, default_value_t = 4)]
    pub lod_levels: u32,
    /// Multiply the Lipschitz bound L by this (≥ 1 trades speed for safety).
    #[arg(long, default_value_t = 1.0)]
    pub lipschitz_safety: f32,
    /// Regula falsi iterations refining each shown hit, one value query each, after the linear
    /// interpolation between the last two samples (0: the interpolation only).
    #[arg(long, default_value_t = nif_render::settings::DEFAULT_REFINE_ITERATIONS)]
    pub refine_iterations: u32,
    /// SDF queries at most spent placing a sample on the domain's wall where a ray enters or
    /// leaves it, so a surface that meets the wall is not lost (0: off).
    #[arg(long, default_value_t = nif_render::settings::DEFAULT_WALL_SEARCH)]
    pub wall_search: u32,
    /// What a coarse pass of the cascade hands down to the next: history (the depth the
    /// Lipschitz balls of its samples cover around the finer rays: ≤ 0.1 % of hits lost, a
    /// quarter to a half of one pass's queries on grids and meshes, less saved on smooth
    /// analytic scenes), derived (its reached depth pulled back by L·d·p / (2|slope|): saves
    /// more on smooth scenes, loses hits at sub-pixel features) or literal (Eq. 4 as printed).
    #[arg(long, default_value = "history", value_parser = parse_retraction)]
    pub retraction: Retraction,
    /// Under the history hand-down, in a domain that is an axis-aligned box (every grid's): an
    /// outside sample whose distance ball is too thin to go on covering the finer rays takes
    /// one value query at its nearest point of the box and covers with that value's ball, so
    /// the cascade hands down deeper where the domain's wall grazes the view. Moves no coarse
    /// ray; hits stay those of the full-resolution march (false: off, to compare).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub wall_rescue: bool,
    /// Inside the domain, a sample within the distance ball of the last inside sample (radius
    /// κ·|SDF|) queries the value only, not the SDF again: the trust the sphere tracing puts
    /// in the SDF outside the domain, used inside it (false: query the SDF at every sample).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub inside_skip: bool,
    /// In a domain that is an axis-aligned box (every grid's): clip each ray to the box where
    /// it starts and march only inside it, with no distance query and its last sample on the
    /// box's far wall, instead of sphere tracing the box's distance. all: every pass (no
    /// distance query at all, the fewest queries, but more value queries in the cascade's
    /// finer passes); shown: only the pass whose hits are shown (a one-pass mode's only pass,
    /// the cascade's last), whose coarse passes still trace the box and rescue at its wall to
    /// hand down as deep as without the clip; off: none.
    #[arg(long, default_value = "all", value_parser = parse_box_clip)]
    pub box_clip: BoxClip,
}

impl MarchArgs {
    /// The render settings these arguments describe.
    pub(crate) fn settings(&self) -> Result<RenderSettings> {
        let s = RenderSettings {
            mode: self.mode,
            max_steps: self.max_steps,
            kappa: self.kappa,
            lod_levels: self.lod_levels,
            lipschitz_safety: self.lipschitz_safety,
            refine_iterations: self.refine_iterations,
            wall_search: self.wall_search,
            retraction: self.retraction,
            wall_rescue: self.wall_rescue,
            inside_skip: self.inside_skip,
            box_clip: self.box_clip,
            ..RenderSettings::default()
        };
        s.validate().context("bad render settings")?;
        if s.lipschitz_safety < 1.0 {
            eprintln!(
                "warning: --lipschitz-safety {} < 1 lowers L below the measured bound: steps may \
                 pass over the surface (holes, missed thin features)",
                s.lipschitz_safety
            );
        }
        Ok(s)
    }
}

pub(crate) fn parse_box_clip(s: &str) -> Result<BoxClip, String> {
    s.parse().map_err(|e: nif_render::Error| e.to_string())
}

fn parse_retraction(s: &str) -> Result<Retraction, String> {
    match s {
        "derived" => Ok(Retraction::Derived),
        "history" => Ok(Retraction::History),
        "literal" => Ok(Retraction::Literal),
        _ => Err(format!(
            "{s:?} is not a hand-down: derived, history or literal"
        )),
    }
}

fn parse_mode(s: &str) -> Result<MarchMode, String> {
    s.parse().map_err(|e: nif_render::Error| e.to_string())
}

pub(crate) fn parse_backend(s: &str) -> Result<BackendChoice, String> {
    s.parse().map_err(|e: nif_render::Error| e.to_string())
}

/// Creates the parent directory of an output path if it is missing.
pub(crate) fn ensure_parent(path: &Path) -> Result<PathBuf> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(path.to_path_buf())
}

/// Refuses, before any work, a run that would write over one of its own inputs, write two
/// outputs to one file, or end unable to write an output (a folder, a folder it cannot write in):
/// `outputs` are (flag, path) pairs, `inputs` likewise. Inputs and existing outputs are compared
/// as files (through links and other spellings of a path); outputs that do not exist yet by their
/// absolute, normalised paths.
pub(crate) fn check_outputs(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> Result<()> {
    for (i, &(out_flag, out)) in outputs.iter().enumerate() {
        nif_core::files::check_writable(out)
            .map_err(|e| anyhow::anyhow!("{out_flag} {} cannot be written: {e}", out.display()))?;
        for &(in_flag, input) in inputs {
            if nif_core::files::same_file(out, input) || same_spelling(out, input) {
                bail!(
                    "{out_flag} {} is the input {in_flag} {}: choose another output, or the \
                     input would be overwritten",
                    out.display(),
                    input.display()
                );
            }
        }
        for &(other_flag, other) in &outputs[..i] {
            if nif_core::files::same_file(out, other) || same_spelling(out, other) {
                bail!(
                    "{out_flag} {} and {other_flag} {} are the same file: give each output its \
                     own path",
                    out.display(),
                    other.display()
                );
            }
        }
    }
    Ok(())
}

/// Whether two paths spell the same location once made absolute and rid of `.` and `..`.
fn same_spelling(a: &Path, b: &Path) -> bool {
    fn normal(p: &Path) -> Option<PathBuf> {
        let abs = std::path::absolute(p).ok()?;
        let mut out = PathBuf::new();
        for c in abs.components() {
            match c {
                std::path::Component::ParentDir => {
                    out.pop();
                }
                std::path::Component::CurDir => {}
                other => out.push(other),
            }
        }
        Some(out)
    }
    matches!((normal(a), normal(b)), (Some(x), Some(y)) if x == y)
}
