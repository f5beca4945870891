//! The texture path: a frame rendered into a caller's RGBA8 texture without its pixels leaving
//! the device ([`WgpuRenderer::render_to_texture`]): the cascade, then the counting kernel (every
//! pass's totals, with atomics) and the painting kernel (shaded colours or the heat map of queries)
//! of `present`, in one submission or in several of bounded size
//! ([`WgpuRenderer::set_submission_steps`]).

use std::num::NonZeroU64;
use std::time::Instant;

use nif_core::{Camera, Scene};

use super::plan::submission_chunks;
use super::readback::wait_for;
use super::{WgpuRenderer, objects, present};
use crate::cascade::CascadePass;
use crate::frame::{FrameStats, PassStats};
use crate::settings::RenderSettings;
use crate::{Error, Result};

/// What a frame rendered into a texture shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Picture {
    /// The shaded image (the colours [`Frame::color`](crate::Frame::color) would hold).
    #[default]
    Shaded,
    /// The heat map of steps per pixel, coloured as [`crate::output::heatmap_rgba`] colours its
    /// image part (no colour bar): viridis over `0 ..= max`, `None`: the frame's largest count.
    Heatmap {
        /// The top of the scale; `None`: the frame's largest step count.
        max: Option<u32>,
    },
}

/// A frame rendered into a texture: its size and totals, no pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The totals, exact and equal to those [`Renderer::render`](crate::Renderer::render) reports
    /// for the same frame.
    pub stats: FrameStats,
    /// With [`Picture::Heatmap`]: the top of the scale used (at least 1).
    pub heatmap_max: Option<u32>,
}

/// The format of the textures [`WgpuRenderer::render_to_texture`] writes.
pub const TEXTURE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Usages a target texture needs: written by a compute kernel, then sampled (e.g. by egui) or
/// copied out ([`read_texture`](super::read_texture)).
pub const TEXTURE_USAGES: wgpu::TextureUsages = wgpu::TextureUsages::STORAGE_BINDING
    .union(wgpu::TextureUsages::TEXTURE_BINDING)
    .union(wgpu::TextureUsages::COPY_SRC);

/// Creates a `width × height` target texture for [`WgpuRenderer::render_to_texture`] on
/// `device`: [`TEXTURE_FORMAT`], [`TEXTURE_USAGES`].
pub fn create_texture(device: &wgpu::Device, width: u32, height: u32) -> Result<wgpu::Texture> {
    let max = device.limits().max_texture_dimension_2d;
    if width == 0 || height == 0 || width > max || height > max {
        return Err(Error::InvalidSettings(format!(
            "a {width}×{height} texture: each side must be 1 ..= {max} on this device"
        )));
    }
    Ok(device.create_texture(&wgpu::TextureDescriptor {
        label: Some("nif frame"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: TEXTURE_FORMAT,
        usage: TEXTURE_USAGES,
        view_formats: &[],
    }))
}

impl WgpuRenderer {
    /// Splits each frame of [`Self::render_to_texture`] into submissions of at most `steps`
    /// worst-case ray steps (rows × width × max steps), waiting for each before the next, so
    /// other work on a shared queue (a UI's frames) waits for at most one of them rather than
    /// for the whole frame. `None` (the default): one submission per frame. The picture is the
    /// same either way.
    pub fn set_submission_steps(&mut self, steps: Option<u64>) {
        self.submission_steps = steps.map(|s| s.max(1));
    }

    /// Renders one frame into `target` (made by [`create_texture`] on this renderer's device, or
    /// any [`TEXTURE_FORMAT`] texture with `STORAGE_BINDING`, of the camera's size), without
    /// reading its pixels back: the cascade, the counting kernel and the painting kernel run in
    /// one submission. Only the counters come back (a few words per pass), so the totals are
    /// exact and equal to [`Renderer::render`](crate::Renderer::render)'s. The texture holds the
    /// shaded colours, or the heat map of queries per pixel ([`Picture`]). Returns when the frame
    /// is done on the device.
    pub fn render_to_texture(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        settings: &RenderSettings,
        picture: Picture,
        target: &wgpu::Texture,
    ) -> Result<TextureFrame> {
        let started = Instant::now();
        if target.format() != TEXTURE_FORMAT
            || !target
                .usage()
                .contains(wgpu::TextureUsages::STORAGE_BINDING)
            || (target.width(), target.height()) != (camera.width, camera.height)
        {
            return Err(Error::InvalidSettings(format!(
                "the target must be a {}×{} {TEXTURE_FORMAT:?} texture with STORAGE_BINDING, \
                 not {}×{} {:?} with {:?}",
                camera.width,
                camera.height,
                target.width(),
                target.height(),
                target.format(),
                target.usage()
            )));
        }
        let budget = self.submission_steps.unwrap_or(u64::MAX);
        let mut fp = self.plan_frame(scene, camera, settings, budget)?;
        // The cascade's decision, as `Renderer::render` takes it: passes 0 and 1 first, their
        // records read back, then the rest of the cascade or only the last pass.
        let (rest, fell_back) = self.decide(&mut fp)?;
        let passes: Vec<CascadePass> = fp.cascade.passes_run(fell_back).copied().collect();
        let passes = passes.as_slice();
        // Slots and counters are indexed by level, over every pass of the cascade.
        let levels = fp.cascade.passes().len() as u64;
        self.ensure_present(levels)?;
        let (Some(pipes), Some(pb), Some(bufs)) = (
            self.present.as_ref(),
            self.present_buffers.as_ref(),
            self.buffers.as_ref(),
        ) else {
            return Err(Error::Gpu("present buffers missing".into()));
        };

        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (heat, fixed_max) = match picture {
            Picture::Shaded => (0, 0),
            Picture::Heatmap { max } => (1, max.map_or(0, |m| m.max(1))),
        };
        let stride = self.slot_stride as usize;
        let mut slots = vec![0u8; (levels as usize + 1) * stride];
        let max_steps = settings.max_steps_for(scene);
        let params = |pass: &CascadePass| present::PresentParams {
            first_record: pass.first_pixel as u32,
            records: pass.width * pass.height,
            pass_index: pass.level as u32,
            last_pass: u32::from(pass.last),
            width: pass.width,
            height: pass.height,
            heatmap: heat,
            heatmap_max: fixed_max,
            max_steps,
        };
        for pass in passes {
            let k = pass.level;
            slots[k * stride..k * stride + size_of::<present::PresentParams>()]
                .copy_from_slice(bytemuck::bytes_of(&params(pass)));
        }
        // The painting slot: the last pass again, after the counting slots.
        let last = fp.cascade.last();
        let (lw, lh) = (last.width, last.height);
        let paint = params(last);
        let at = (last.level + 1) * stride;
        slots[at..at + size_of::<present::PresentParams>()]
            .copy_from_slice(bytemuck::bytes_of(&paint));
        self.queue.write_buffer(&pb.params, 0, &slots);
        let view = target.create_view(&wgpu::TextureViewDescriptor::default());
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("nif present"),
            layout: &pipes.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &pb.params,
                        offset: 0,
                        size: NonZeroU64::new(present::PARAMS_BYTES),
                    }),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: bufs.records.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: pb.counters.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
            ],
        });
        // Submissions of at most `budget` worst-case steps, each waited for before the next, so
        // other work on a shared queue gets in between; the last one also presents.
        let chunks: Vec<_> = submission_chunks(&fp.plan[rest.clone()], budget)
            .into_iter()
            .map(|r| r.start + rest.start..r.end + rest.start)
            .collect();
        let new_encoder = || {
            self.device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("nif frame to texture"),
                })
        };
        let mut encoder = new_encoder();
        encoder.clear_buffer(&pb.counters, 0, None);
        for (i, range) in chunks.iter().enumerate() {
            self.encode_cascade(&fp, &mut encoder, range.clone())?;
            if i + 1 < chunks.len() {
                let done = std::mem::replace(&mut encoder, new_encoder());
                let index = self.queue.submit([done.finish()]);
                if let Err((e, timed_out)) = wait_for(
                    &self.device,
                    index,
                    self.wait_limit(),
                    "a part of the frame",
                ) {
                    let msg = format!("{}: {e}", self.name);
                    if timed_out {
                        self.poisoned = Some(msg.clone());
                    }
                    return Err(Error::Gpu(msg));
                }
            }
        }
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("nif present"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipes.count);
            for p in passes {
                let groups = (p.width * p.height)
                    .div_ceil(64)
                    .clamp(1, present::MAX_COUNT_GROUPS);
                pass.set_bind_group(0, &group, &[(p.level * stride) as u32]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            pass.set_pipeline(&pipes.paint);
            pass.set_bind_group(0, &group, &[at as u32]);
            pass.dispatch_workgroups(lw.div_ceil(8), lh.div_ceil(8), 1);
        }
        let bytes = present::counter_bytes(levels);
        encoder.copy_buffer_to_buffer(&pb.counters, 0, &pb.staging, 0, bytes);
        let index = self.submit_checked(scope, encoder, &fp.key.shape)?;
        let staging = pb.staging.clone();
        self.uploaded = fp.weights.clone();
        let raw = self.read_buffer(&staging, bytes, index, "the frame's counters")?;
        let words: Vec<u32> = bytemuck::pod_collect_to_vec(&raw);

        let mut stats = self.empty_stats(settings);
        for pass in passes {
            let k = pass.level as u64;
            let c = &words[(present::HEADER_WORDS + present::PASS_WORDS * k) as usize..];
            let wide = |lo: u32, hi: u32| u64::from(lo) | (u64::from(hi) << 32);
            let steps = wide(c[1], c[2]);
            let p = PassStats {
                width: pass.width,
                height: pass.height,
                hits: u64::from(c[0]),
                steps,
                sdf_queries: steps,
                value_queries: wide(c[3], c[4]),
                capped: u64::from(c[5]),
            };
            stats.push_pass(p);
        }
        stats.pixels = fp.full;
        stats.fell_back = fell_back;
        stats.hits = stats.passes.last().map_or(0, |p| p.hits);
        stats.seconds = started.elapsed().as_secs_f64();
        let heatmap_max = match picture {
            Picture::Shaded => None,
            Picture::Heatmap { max } => Some(max.unwrap_or(words[0]).max(1)),
        };
        Ok(TextureFrame {
            width: camera.width,
            height: camera.height,
            stats,
            heatmap_max,
        })
    }

    /// Builds the present pipelines (once) and sizes their buffers for `passes` passes.
    fn ensure_present(&mut self, passes: u64) -> Result<()> {
        if self.present.is_none() {
            let what = "the present kernels";
            let failing = format!("{}: {what}", self.name);
            let pipes = objects::build_wgsl(
                &self.device,
                "nif present",
                present::wgsl(),
                what,
                &failing,
                |module| present::pipelines(&self.device, module),
            )?;
            self.present = Some(pipes);
        }
        if self
            .present_buffers
            .as_ref()
            .is_none_or(|b| b.passes_cap < passes)
        {
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
            let b = present::buffers(&self.device, passes.max(8), self.slot_stride);
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(Error::Gpu(format!(
                    "{}: cannot allocate the present buffers: {e}",
                    self.name
                )));
            }
            self.present_buffers = Some(b);
        }
        Ok(())
    }
}
