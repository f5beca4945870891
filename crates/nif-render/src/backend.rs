//! The renderer contract as a trait, and picking a backend.

use nif_core::{Camera, Scene};

use crate::frame::{Frame, PassPixels};
use crate::settings::RenderSettings;
use crate::{Error, Result};

/// Which backend renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BackendKind {
    /// The CPU reference.
    Cpu,
    /// WGSL compute shaders through wgpu.
    Wgpu,
    /// CUDA (feature `cuda`).
    Cuda,
}

impl BackendKind {
    /// The backend's name as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Wgpu => "wgpu",
            Self::Cuda => "cuda",
        }
    }
}

/// What the user asked for: a backend, or `auto`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum BackendChoice {
    /// CUDA when compiled in and a device starts, else a GPU through wgpu when there is a
    /// hardware one, else whichever of a software adapter and the CPU renders a probe frame
    /// faster (the CPU when there is no adapter).
    #[default]
    Auto,
    /// This backend and no other.
    Only(BackendKind),
}

impl std::str::FromStr for BackendChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "auto" => Self::Auto,
            "cpu" => Self::Only(BackendKind::Cpu),
            "wgpu" => Self::Only(BackendKind::Wgpu),
            "cuda" => Self::Only(BackendKind::Cuda),
            _ => {
                return Err(Error::InvalidSettings(format!(
                    "unknown backend {s:?} (expected auto, cpu, wgpu or cuda)"
                )));
            }
        })
    }
}

/// One frame to render, as [`Renderer::render_frame`] is given it.
#[derive(Clone, Copy, Debug)]
pub struct FrameRequest<'a> {
    /// What to render.
    pub scene: &'a Scene,
    /// Where from, and the image's size.
    pub camera: &'a Camera,
    /// How.
    pub settings: &'a RenderSettings,
    /// Whether to keep every pass's per-pixel records too, coarsest first (the passes that
    /// ran: [`crate::cascade::LodCascade::passes_run`]).
    pub keep_passes: bool,
}

impl<'a> FrameRequest<'a> {
    /// The request for `scene` seen by `camera` with `settings`, keeping the passes or not.
    pub fn new(
        scene: &'a Scene,
        camera: &'a Camera,
        settings: &'a RenderSettings,
        keep_passes: bool,
    ) -> Self {
        Self {
            scene,
            camera,
            settings,
            keep_passes,
        }
    }
}

/// Every backend renders exactly the contract of `docs/DESIGN.md`.
pub trait Renderer {
    /// Which backend this is.
    fn kind(&self) -> BackendKind;
    /// The device it runs on, in words.
    fn device(&self) -> &str;
    /// Renders the frame `request` describes, with every pass's per-pixel records when it asks
    /// to keep them ([`FrameRequest::keep_passes`]). The one rendering method a backend writes:
    /// [`Renderer::render`] and [`Renderer::render_passes`] call it. Without `keep_passes` the
    /// `Vec` is empty; a backend that does not keep passes returns it empty either way (the
    /// CPU, wgpu and CUDA backends keep them).
    fn render_frame(&mut self, request: FrameRequest<'_>) -> Result<(Frame, Vec<PassPixels>)>;

    /// Renders one frame.
    fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<Frame> {
        let request = FrameRequest::new(scene, camera, settings, false);
        self.render_frame(request).map(|(frame, _)| frame)
    }

    /// [`Renderer::render`], also keeping every pass's per-pixel records, coarsest first (the
    /// passes that ran: [`crate::cascade::LodCascade::passes_run`]). For tests and diagnostics;
    /// a backend that does not keep them returns none (the CPU, wgpu and CUDA backends do).
    fn render_passes(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<(Frame, Vec<PassPixels>)> {
        self.render_frame(FrameRequest::new(scene, camera, settings, true))
    }

    /// The device's measured peak in GFLOP/s (a fused multiply-add counts two): a short FMA
    /// loop on the threads or the adapter the renderer uses, measured on the first call and
    /// cached; the reference of `nif bench`'s fraction of peak. `None` where the backend does
    /// not measure it.
    fn peak_gflops(&mut self) -> Option<f64> {
        None
    }
}

/// A renderer as [`create_renderer`] chose it: the backend, and why that one.
pub struct ChosenRenderer {
    /// The renderer.
    pub renderer: Box<dyn Renderer>,
    /// Which backend it is.
    pub backend: BackendKind,
    /// Why it was chosen, in words (e.g. "auto: cpu backend; no GPU adapter (…)"), for a log
    /// line or a status bar.
    pub reason: String,
}

impl std::fmt::Debug for ChosenRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ChosenRenderer")
            .field("backend", &self.backend)
            .field("device", &self.renderer.device())
            .field("reason", &self.reason)
            .finish()
    }
}

impl ChosenRenderer {
    fn new(renderer: Box<dyn Renderer>, reason: String) -> Self {
        Self {
            backend: renderer.kind(),
            renderer,
            reason,
        }
    }
}

/// Creates the backend asked for, and says which one it is and why
/// ([`ChosenRenderer::reason`]: with [`BackendChoice::Auto`], what was found and what won).
///
/// # Errors
/// A backend asked for by name that cannot start: [`Error::NoAdapter`] or [`Error::Gpu`] for
/// wgpu, [`Error::Gpu`] for cuda (naming the missing driver, device or NVRTC),
/// [`Error::NotCompiled`] for a backend this build lacks. `Auto` always succeeds: it
/// falls back to the CPU.
pub fn create_renderer(choice: BackendChoice) -> Result<ChosenRenderer> {
    match choice {
        BackendChoice::Only(BackendKind::Cpu) => Ok(ChosenRenderer::new(
            Box::new(crate::cpu::CpuRenderer::new()),
            "cpu backend, as asked".into(),
        )),
        BackendChoice::Only(BackendKind::Wgpu) => {
            let r = crate::gpu::WgpuRenderer::new()?;
            let note = format!("wgpu backend on {}, as asked", r.device());
            Ok(ChosenRenderer::new(Box::new(r), note))
        }
        BackendChoice::Auto => {
            // CUDA first, when compiled in and a device starts; otherwise say why not, below.
            let cuda_skipped = match crate::cuda::CudaRenderer::new() {
                Ok(r) => {
                    let note = format!("auto: cuda backend on {}", r.device());
                    return Ok(ChosenRenderer::new(Box::new(r), note));
                }
                Err(Error::NotCompiled(_)) => None,
                Err(e) => Some(format!("; not cuda: {e}")),
            };
            let cpu = || Box::new(crate::cpu::CpuRenderer::new());
            // A hardware adapter wins. A software rasteriser (lavapipe) runs on the same cores
            // as the CPU backend, so which is faster is measured: both render the same probe
            // frame (`gpu::probe`) and the faster is kept.
            let (renderer, note): (Box<dyn Renderer>, String) =
                match crate::gpu::WgpuRenderer::new() {
                    Ok(r) if !r.is_software() => {
                        let note = format!("auto: wgpu backend on {}", r.device());
                        (Box::new(r), note)
                    }
                    Ok(r) => crate::gpu::probe::software_or_cpu(r, crate::cpu::CpuRenderer::new()),
                    Err(Error::NoAdapter(why)) => {
                        (cpu(), format!("auto: cpu backend; no GPU adapter ({why})"))
                    }
                    Err(e) => (
                        cpu(),
                        format!("auto: cpu backend; the GPU failed to start ({e})"),
                    ),
                };
            let note = note + cuda_skipped.as_deref().unwrap_or_default();
            Ok(ChosenRenderer::new(renderer, note))
        }
        BackendChoice::Only(BackendKind::Cuda) => {
            let r = crate::cuda::CudaRenderer::new()?;
            let note = format!("cuda backend on {}, as asked", r.device());
            Ok(ChosenRenderer::new(Box::new(r), note))
        }
    }
}
