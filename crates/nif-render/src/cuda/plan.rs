//! One frame of the CUDA backend as a list of launches, built from the [`LodCascade`]'s pass plan
//! with the dispatch parameters the WGSL kernels read too ([`GpuParams`]), and the frame made of
//! the records they leave. Nothing here touches a device: the host-compiled kernels of
//! `tests/cuda_host.rs` run the same plan.

use nif_core::{Camera, Scene};

use super::CudaOptions;
use crate::Result;
use crate::cascade::LodCascade;
use crate::frame::{Frame, FrameStats, PassPixels};
use crate::gpu::codegen::ShaderShape;
use crate::gpu::codegen::cuda::BLOCK;
use crate::gpu::layout::{GpuParams, falls_back_on, frame_from_records, pass_pixels};
use crate::march::{self, MarchParams};
use crate::settings::RenderSettings;

/// Which kernel of the translation unit a launch runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// `march(P, records, lod_state, start)`: one pass.
    March,
    /// `upscale_min_pool(P, lod_state, start)`: the hand-down to the next pass.
    Upscale,
}

/// One kernel launch: which kernel, its grid of [`BLOCK`]-sized blocks, its parameters.
#[derive(Clone, Copy, Debug)]
pub struct Launch {
    /// The kernel.
    pub kernel: Kernel,
    /// Blocks along x and y.
    pub grid: (u32, u32),
    pub(crate) params: GpuParams,
}

impl Launch {
    /// The kernel's `Params` argument as bytes (`struct Params` of `shaders/cuda/common.cu`).
    pub fn params_bytes(&self) -> &[u8] {
        bytemuck::bytes_of(&self.params)
    }
}

/// Everything one frame runs: the kernel's shape, the scene's numbers, the cascade and the
/// launches in stream order.
///
/// With a cascade decision ([`LodCascade::falls_back`]) a frame runs in two parts: the launches
/// before [`Self::decision`] (pass 0), then, once its records and LoD state are back and
/// [`Self::decide`] has seen them, [`Self::rest`]: the rest of the cascade, or only the last
/// pass from the sphere entry.
#[derive(Clone, Debug)]
pub struct CudaFramePlan {
    pub(crate) shape: ShaderShape,
    pub(crate) weights: Vec<f32>,
    pub(crate) cascade: LodCascade,
    pub(crate) launches: Vec<Launch>,
    /// The launch after the decision pass's march, and the last pass's march.
    decision: Option<(usize, usize)>,
    fell_back: bool,
    params: MarchParams,
}

impl CudaFramePlan {
    /// Checks the inputs and plans the frame: per pass of the cascade, the march kernel over the
    /// whole pass (the last one shading its hits), then the hand-down to the next pass.
    pub fn new(
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
        options: &CudaOptions,
    ) -> Result<Self> {
        march::check_camera(camera)?;
        let params = MarchParams::new(scene, settings)?;
        let shape = options.shape(scene);
        let weights = shape.params(scene)?;
        let cascade = LodCascade::new(camera, settings);
        let base = GpuParams::frame(camera, &params, settings);
        let blocks = |w: u32, h: u32| (w.div_ceil(BLOCK.0), h.div_ceil(BLOCK.1));
        let mut launches = Vec::new();
        let (mut after, mut last) = (0, 0);
        for pass in cascade.passes() {
            let p = base.pass(pass)?;
            if pass.last {
                last = launches.len();
            }
            launches.push(Launch {
                kernel: Kernel::March,
                grid: blocks(pass.width, pass.height),
                params: GpuParams {
                    band_rows: pass.height,
                    shade_hits: u32::from(pass.last),
                    ..p
                },
            });
            if Some(pass.level) == cascade.decision_level() {
                after = launches.len();
            }
            if let Some(fine) = cascade.finer(pass) {
                launches.push(Launch {
                    kernel: Kernel::Upscale,
                    grid: blocks(fine.width, fine.height),
                    params: GpuParams {
                        fine_width: fine.width,
                        fine_height: fine.height,
                        ..p
                    },
                });
            }
        }
        let decision = cascade.decision_level().map(|_| (after, last));
        Ok(Self {
            shape,
            weights,
            cascade,
            launches,
            decision,
            fell_back: false,
            params,
        })
    }

    /// How many launches run before the cascade's decision (`None`: no decision, every launch
    /// runs). They write pass 0: the first [`Self::decision_records`] records and LoD states.
    pub fn decision(&self) -> Option<usize> {
        self.decision.map(|(after, _)| after)
    }

    /// Records (and LoD states) the launches before the decision write: pass 0's.
    pub fn decision_records(&self) -> usize {
        self.cascade.passes()[0].pixels() as usize
    }

    /// Takes the records and LoD states (`[reached, slope, handed, last inside depth]`) the launches before the
    /// decision left (at least [`Self::decision_records`] of each): if the cascade falls back,
    /// the last pass's launch starts from the sphere entry and [`Self::rest`] is that launch
    /// alone.
    pub fn decide(&mut self, records: &[[u32; 4]], lod_state: &[[f32; 4]]) {
        if let Some((_, last)) = self.decision
            && falls_back_on(records, lod_state, &self.cascade, &self.params)
        {
            self.fell_back = true;
            self.launches[last].params.has_start = 0;
        }
    }

    /// The launches after the decision ([`Self::decide`]), or every launch without one.
    pub fn rest(&self) -> &[Launch] {
        match self.decision {
            Some((_, last)) if self.fell_back => &self.launches[last..],
            Some((after, _)) => &self.launches[after..],
            None => &self.launches,
        }
    }

    /// Whether the frame fell back ([`Self::decide`]).
    pub fn fell_back(&self) -> bool {
        self.fell_back
    }

    /// The kernel's shape (the key of the module cache).
    pub fn shape(&self) -> &ShaderShape {
        &self.shape
    }

    /// The scene's numbers, for symbol `W`.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Every launch of the cascade, in stream order (before a decision: see [`Self::rest`]).
    pub fn launches(&self) -> &[Launch] {
        &self.launches
    }

    /// Records (and `lod_state` entries) the frame writes: the pixels of every pass.
    pub fn records(&self) -> usize {
        self.cascade.total_pixels() as usize
    }

    /// Start depths the frame hands down at most: the pixels of its largest pass.
    pub fn start_len(&self) -> usize {
        self.cascade.last().pixels() as usize
    }

    /// Every pass's per-pixel records in `records` (the passes that ran), coarsest first
    /// ([`crate::Renderer::render_passes`]).
    pub fn passes(&self, records: &[[u32; 4]]) -> Vec<PassPixels> {
        self.cascade
            .passes_run(self.fell_back)
            .map(|p| pass_pixels(records, p))
            .collect()
    }

    /// The frame of the `records` the launches left (`[depth bits, steps, value queries |
    /// hit << 31, RGBA8]` per pixel of every pass), with `stats`' names.
    pub fn frame(&self, records: &[[u32; 4]], camera: &Camera, stats: FrameStats) -> Frame {
        // Every launch shares the frame's march numbers (`GpuParams::frame`).
        let max_steps = self.launches.first().map_or(0, |l| l.params.max_steps);
        frame_from_records(
            records,
            &self.cascade,
            camera,
            self.fell_back,
            max_steps,
            stats,
        )
    }
}
