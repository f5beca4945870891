//! Frame planning: one frame as a list of dispatches built from the [`LodCascade`]'s pass plan
//! (the march kernel per band of rows of each pass, the LoD hand-down after every pass but the
//! last), each with its own [`GpuParams`] slot, and its encoding into compute passes.

use nif_core::{Camera, Scene};

use super::WgpuRenderer;
use super::codegen::ShaderShape;
use super::layout::GpuParams;
use super::resources::binding_index;
use crate::cascade::LodCascade;
use crate::march::{self, MarchParams};
use crate::settings::RenderSettings;
use crate::{Error, Result};

/// What the encoder runs, in order.
pub(super) enum Dispatch {
    March {
        params: GpuParams,
        groups: (u32, u32),
    },
    Upscale {
        params: GpuParams,
        groups: (u32, u32),
    },
}

/// The plan of one frame: its cascade (passes and where their records start), the dispatches,
/// the scene's numbers.
pub(super) struct FramePlan {
    pub(super) shape: ShaderShape,
    pub(super) weights: Vec<f32>,
    pub(super) cascade: LodCascade,
    /// Pixels of the final image.
    pub(super) full: u64,
    pub(super) plan: Vec<Dispatch>,
}

/// Splits `plan` into runs of dispatches of at most `budget` worst-case ray steps each
/// (a dispatch over the budget runs alone); at least one run.
pub(super) fn submission_chunks(plan: &[Dispatch], budget: u64) -> Vec<std::ops::Range<usize>> {
    let mut chunks = Vec::new();
    let (mut start, mut used) = (0, 0u64);
    for (k, d) in plan.iter().enumerate() {
        let cost = match d {
            Dispatch::March { params, .. } => {
                u64::from(params.band_rows)
                    * u64::from(params.pass_width)
                    * u64::from(params.max_steps.max(1))
            }
            Dispatch::Upscale { .. } => 0,
        };
        if k > start && used.saturating_add(cost) > budget {
            chunks.push(start..k);
            (start, used) = (k, 0);
        }
        used = used.saturating_add(cost);
    }
    chunks.push(start..plan.len());
    chunks
}

impl WgpuRenderer {
    /// Checks the inputs, builds the pipeline and sizes the buffers for one frame.
    /// March dispatches take at most `budget` ray steps (and at most
    /// [`WgpuOptions::max_steps_per_dispatch`]).
    pub(super) fn plan_frame(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
        budget: u64,
    ) -> Result<FramePlan> {
        self.check_health()?;
        march::check_camera(camera)?;
        let params = MarchParams::new(scene, settings)?;
        let shape = self.shape(scene);
        let weights = shape.params(scene)?;
        self.pipeline(&shape)?;

        // The frame's plan: the cascade's passes, their records, the dispatches.
        let cascade = LodCascade::new(camera, settings);
        let base = GpuParams::frame(camera, &params, settings);
        let mut plan = Vec::new();
        for pass in cascade.passes() {
            let (w, h) = (pass.width, pass.height);
            let p = base.pass(pass)?;
            let rows = self.band_rows(w, params.max_steps, budget);
            let mut row0 = 0;
            while row0 < h {
                let band = rows.min(h - row0);
                let mut pb = p;
                pb.band_start = row0;
                pb.band_rows = band;
                pb.shade_hits = u32::from(pass.last);
                plan.push(Dispatch::March {
                    params: pb,
                    groups: (w.div_ceil(8), band.div_ceil(8)),
                });
                row0 += band;
            }
            if let Some(fine) = cascade.finer(pass) {
                let mut pl = p;
                pl.fine_width = fine.width;
                pl.fine_height = fine.height;
                plan.push(Dispatch::Upscale {
                    params: pl,
                    groups: (fine.width.div_ceil(8), fine.height.div_ceil(8)),
                });
            }
        }
        let full = u64::from(camera.width) * u64::from(camera.height);
        let total = cascade.total_pixels();
        self.ensure_buffers(total, full, plan.len() as u64, weights.len() as u64)?;
        Ok(FramePlan {
            shape,
            weights,
            cascade,
            full,
            plan,
        })
    }

    /// Records dispatches `range` of the frame's cascade into `encoder`; with the first, queues
    /// the frame's uploads (weights, every dispatch's parameters).
    pub(super) fn encode_cascade(
        &self,
        fp: &FramePlan,
        encoder: &mut wgpu::CommandEncoder,
        range: std::ops::Range<usize>,
    ) -> Result<()> {
        let Some(bufs) = self.buffers.as_ref() else {
            return Err(Error::Gpu("frame buffers missing".into()));
        };
        let pipeline = self
            .marchers
            .get(&fp.shape)
            .ok_or_else(|| Error::Gpu(format!("no pipeline for {}", fp.shape)))?;
        let binding = &self.bindings[binding_index(fp.shape.weights)];
        let bind_group = &bufs.bind_groups[binding_index(fp.shape.weights)];
        let stride = self.slot_stride as usize;
        if range.start == 0 {
            if self.uploaded != fp.weights {
                self.queue
                    .write_buffer(&bufs.weights, 0, bytemuck::cast_slice(&fp.weights));
            }
            let mut slots = vec![0u8; fp.plan.len() * stride];
            for (k, d) in fp.plan.iter().enumerate() {
                let (Dispatch::March { params, .. } | Dispatch::Upscale { params, .. }) = d;
                slots[k * stride..k * stride + size_of::<GpuParams>()]
                    .copy_from_slice(bytemuck::bytes_of(params));
            }
            self.queue.write_buffer(&bufs.params, 0, &slots);
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("nif cascade"),
            timestamp_writes: None,
        });
        for (k, d) in fp.plan.iter().enumerate().take(range.end).skip(range.start) {
            let (pipe, groups) = match d {
                Dispatch::March { groups, .. } => (pipeline, groups),
                Dispatch::Upscale { groups, .. } => (&binding.upscale, groups),
            };
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, bind_group, &[(k * stride) as u32]);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        }
        Ok(())
    }

    /// Submits `encoder` inside a validation scope; an error names the frame's shape.
    pub(super) fn submit_checked(
        &self,
        scope: wgpu::ErrorScopeGuard,
        encoder: wgpu::CommandEncoder,
        shape: &ShaderShape,
    ) -> Result<wgpu::SubmissionIndex> {
        let index = self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!(
                "{}: the frame for {shape} was rejected: {e}",
                self.name
            )));
        }
        Ok(index)
    }

    /// Rows per march dispatch for a pass `width` wide: under the step budget, a multiple of the
    /// workgroup height when it can be.
    fn band_rows(&self, width: u32, max_steps: u32, budget: u64) -> u32 {
        let per_row = u64::from(width) * u64::from(max_steps.max(1));
        let budget = budget.min(self.options.max_steps_per_dispatch);
        let rows = (budget / per_row.max(1)).clamp(1, 1 << 20) as u32;
        if rows >= 8 { rows / 8 * 8 } else { rows }
    }
}
