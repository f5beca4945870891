//! Frame planning: one frame as a list of dispatches built from the [`LodCascade`]'s pass plan
//! (the march kernel per band of rows of each pass, the LoD hand-down after every pass but the
//! last), each with its own [`GpuParams`] slot, and its encoding into compute passes.

use nif_core::{Camera, Scene};

use super::WgpuRenderer;
use super::codegen::ShaderShape;
use super::layout::{GpuParams, MARCH_GROUP};
use super::resources::{MarchKey, binding_index};
use crate::cascade::LodCascade;
use crate::march::{self, MarchParams};
use crate::settings::RenderSettings;
use crate::{Error, Result};

/// Loop iterations lavapipe lets one SIMD vector of a shader run, all its loops together
/// (Mesa's `LP_MAX_TGSI_LOOP_ITERATIONS`, 65 535), less a margin: past it every loop exits and
/// the march kernel's rays in flight would be lost.
const LAVAPIPE_LOOP_LIMIT: u64 = 65_000;

/// Workgroups in a row of a `start_rays` grid (`shaders/march.wgsl`'s `START_ROW` is this many
/// times [`MARCH_GROUP`] invocations): the most one dimension of a dispatch may hold.
pub(super) const START_ROW_GROUPS: u32 = 65_535;

/// What the encoder runs, in order.
pub(super) enum Dispatch {
    /// `start_rays` over a band: records the pixels whose ray has no first step and queues the
    /// rest for the [`Dispatch::March`] right after it, whose pool counter is the next slot.
    Start {
        params: GpuParams,
        groups: (u32, u32),
    },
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
    /// The march pipeline's key: the scene's shape (and numbers, when baked).
    pub(super) key: MarchKey,
    pub(super) weights: Vec<f32>,
    pub(super) cascade: LodCascade,
    /// Pixels of the final image.
    pub(super) full: u64,
    pub(super) plan: Vec<Dispatch>,
    /// With a cascade decision ([`LodCascade::decision_level`]): the index of the first
    /// dispatch after the decision pass's marches, and of the last pass's first march.
    pub(super) decision: Option<Decision>,
    /// The frame's march numbers (for the decision).
    pub(super) params: MarchParams,
}

/// Where a frame's plan splits for the cascade's decision ([`LodCascade::falls_back`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct Decision {
    /// Dispatches `..after` march pass 0; its records and LoD state decide.
    pub(super) after: usize,
    /// Dispatches `last..` march the last pass: all that runs after a fall-back, from the
    /// sphere entry.
    pub(super) last: usize,
}

impl FramePlan {
    /// Makes the last pass's marches start from the sphere entry (the cascade fell back):
    /// their parameters lose the handed-down start depths.
    pub(super) fn fall_back(&mut self, last: usize) {
        for d in &mut self.plan[last..] {
            if let Dispatch::Start { params, .. } | Dispatch::March { params, .. } = d {
                params.has_start = 0;
            }
        }
    }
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
            Dispatch::Start { .. } | Dispatch::Upscale { .. } => 0,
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
        let key = self.march_key(&shape, &weights);
        self.pipeline(&key, &weights)?;

        // The frame's plan: the cascade's passes, their records, the dispatches.
        let cascade = LodCascade::new(camera, settings);
        let mut base = GpuParams::frame(camera, &params, settings);
        base.ray_budget = self.march_budget(&shape);
        let mut plan = Vec::new();
        let (mut after, mut last) = (0, 0);
        for pass in cascade.passes() {
            if pass.last {
                last = plan.len();
            }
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
                pb.pool_slot = plan.len() as u32;
                let groups = (w * band).div_ceil(MARCH_GROUP);
                plan.push(Dispatch::Start {
                    params: pb,
                    groups: (
                        groups.min(START_ROW_GROUPS),
                        groups.div_ceil(START_ROW_GROUPS),
                    ),
                });
                pb.pool_slot = plan.len() as u32;
                plan.push(Dispatch::March {
                    params: pb,
                    groups: (
                        self.march_groups(w * band, pb.ray_budget, pb.ray_iterations),
                        1,
                    ),
                });
                row0 += band;
            }
            if Some(pass.level) == cascade.decision_level() {
                after = plan.len();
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
        let decision = cascade.decision_level().map(|_| Decision { after, last });
        Ok(FramePlan {
            key,
            weights,
            cascade,
            full,
            plan,
            decision,
            params,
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
            .get(&fp.key)
            .ok_or_else(|| Error::Gpu(format!("no pipeline for {}", fp.key.shape)))?;
        let binding = &self.bindings[binding_index(fp.key.shape.weights)];
        let bind_group = &bufs.bind_groups[binding_index(fp.key.shape.weights)];
        let stride = self.slot_stride as usize;
        if range.start == 0 {
            // Every march dispatch's pool starts at its band's first pixel.
            encoder.clear_buffer(&bufs.pool, 0, Some(4 * fp.plan.len() as u64));
            if self.uploaded != fp.weights {
                self.queue
                    .write_buffer(&bufs.weights, 0, bytemuck::cast_slice(&fp.weights));
            }
            self.write_slots(fp, 0..fp.plan.len())?;
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("nif cascade"),
            timestamp_writes: None,
        });
        for (k, d) in fp.plan.iter().enumerate().take(range.end).skip(range.start) {
            let (pipe, groups) = match d {
                Dispatch::Start { groups, .. } => (&pipeline.start, groups),
                Dispatch::March { groups, .. } => (&pipeline.march, groups),
                Dispatch::Upscale { groups, .. } => (&binding.upscale, groups),
            };
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, bind_group, &[(k * stride) as u32]);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        }
        Ok(())
    }

    /// Queues the upload of the parameter slots of dispatches `range` (every one with the
    /// frame's first dispatch; the last pass's again after a fall-back).
    pub(super) fn write_slots(&self, fp: &FramePlan, range: std::ops::Range<usize>) -> Result<()> {
        let Some(bufs) = self.buffers.as_ref() else {
            return Err(Error::Gpu("frame buffers missing".into()));
        };
        let stride = self.slot_stride as usize;
        let mut slots = vec![0u8; range.len() * stride];
        for (j, d) in fp.plan[range.clone()].iter().enumerate() {
            let (Dispatch::Start { params, .. }
            | Dispatch::March { params, .. }
            | Dispatch::Upscale { params, .. }) = d;
            slots[j * stride..j * stride + size_of::<GpuParams>()]
                .copy_from_slice(bytemuck::bytes_of(params));
        }
        self.queue
            .write_buffer(&bufs.params, (range.start * stride) as u64, &slots);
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

    /// Workgroups of a march dispatch over `pixels` pixels. Its invocations take pixels from the
    /// dispatch's pool until it is empty (`shaders/march.wgsl`), so it needs only enough of
    /// them to fill the device: groups beyond those find the pool empty and return at once.
    /// A software adapter runs workgroups one per CPU thread, a handful each
    /// ([`super::SOFTWARE_MARCH_GROUPS_PER_THREAD`]); a GPU holds thousands of invocations.
    /// Under a loop budget ([`Self::march_budget`]) every invocation is sure of
    /// `budget / ray_iterations` rays (at least one), and there are enough to cover the band.
    fn march_groups(&self, pixels: u32, budget: u32, ray_iterations: u32) -> u32 {
        let sure = (budget / ray_iterations.max(1)).max(1);
        let cover = pixels.div_ceil(MARCH_GROUP.saturating_mul(sure));
        let fill = pixels.div_ceil(MARCH_GROUP).min(self.max_march_groups);
        cover.max(fill).max(1)
    }

    /// Iterations of the march loop an invocation may run before it takes no new pixel. On a
    /// software adapter, lavapipe's limit on the loop iterations of one SIMD vector (all loops
    /// together, [`LAVAPIPE_LOOP_LIMIT`]) over what one iteration can take
    /// ([`ShaderShape::loop_iterations_per_step`]); elsewhere none.
    fn march_budget(&self, shape: &ShaderShape) -> u32 {
        if !self.is_software() {
            return u32::MAX;
        }
        let per_step = shape.loop_iterations_per_step().max(1);
        u32::try_from(LAVAPIPE_LOOP_LIMIT / per_step).unwrap_or(u32::MAX)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `start_rays` numbers its invocations in rows of `START_ROW` (`shaders/march.wgsl`): the
    /// host's rows of [`START_ROW_GROUPS`] workgroups of [`MARCH_GROUP`], within a dispatch's
    /// limit of 65,535 workgroups a dimension.
    #[test]
    fn the_start_kernel_rows_are_the_hosts() {
        let row = START_ROW_GROUPS * MARCH_GROUP;
        let decl = format!("const START_ROW: u32 = {row}u;");
        assert!(super::super::codegen::MARCH_WGSL.contains(&decl), "{decl}");
        assert!(
            super::super::codegen::MARCH_WGSL.contains("@workgroup_size(64, 1, 1)\nfn start_rays")
        );
        assert_eq!(MARCH_GROUP, 64);
    }
}
