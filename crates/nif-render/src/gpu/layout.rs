//! The host side of the buffers the GPU kernels share (`shaders/common.wgsl`, and its CUDA port
//! `shaders/cuda/common.cu`): the dispatch parameters and the per-pixel records, which the wgpu and
//! the CUDA backends fill and read alike.

use bytemuck::{Pod, Zeroable};
use nif_core::Camera;

use crate::cascade::{CascadePass, LodCascade};
use crate::frame::{Frame, FrameStats, PassPixels, PassStats, is_capped};
use crate::march::{self, MarchParams};
use crate::settings::{RenderSettings, Retraction};
use crate::{Error, Result};

/// One dispatch's parameters: camera, march numbers, and which pass / band / hand-down it is.
/// Must match `Params` in `shaders/common.wgsl`, field for field: the same names in the same
/// order, each `[f32; 3]` a `vec3<f32>` that the scalar after it completes to 16 bytes, so the
/// struct is 12 rows of 16 bytes (checked against naga's layout in this module's tests).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub(crate) struct GpuParams {
    /// The eye, normalised space.
    pub(crate) eye: [f32; 3],
    /// tan(fov_y / 2).
    pub(crate) tan_half_fov: f32,
    /// The image plane's x axis.
    pub(crate) right: [f32; 3],
    /// The full-resolution width in pixels.
    pub(crate) full_width: f32,
    /// The image plane's y axis.
    pub(crate) up: [f32; 3],
    /// The full-resolution height in pixels.
    pub(crate) full_height: f32,
    /// The viewing direction.
    pub(crate) forward: [f32; 3],
    /// The normalised isovalue (`MarchParams::iso`).
    pub(crate) iso: f32,
    /// Marching step δ (`MarchParams::delta`).
    pub(crate) delta: f32,
    /// L × the safety factor (`MarchParams::lipschitz`).
    pub(crate) lipschitz: f32,
    /// Sphere-tracing factor κ (`MarchParams::kappa`).
    pub(crate) kappa: f32,
    /// Smallest sphere-tracing step ε (`MarchParams::epsilon`).
    pub(crate) epsilon: f32,
    /// Full-resolution pixels per pass pixel (`CascadePass::scale`).
    pub(crate) pass_scale: f32,
    /// This pass's pixel angle, for the retraction (`CascadePass::pixel_angle`).
    pub(crate) pixel_angle: f32,
    /// +∞ (WGSL has no infinity literal).
    pub(crate) infinity: f32,
    /// −∞.
    pub(crate) neg_infinity: f32,
    /// Steps per ray per pass (`MarchParams::max_steps`).
    pub(crate) max_steps: u32,
    /// Lipschitz-adaptive steps (0/1).
    pub(crate) adaptive: u32,
    /// Two numbers in one word (the uniform has no spare one). Bits 0–15, hit refinement: 0 none
    /// (the first sample past the crossing), else 1 + the regula falsi iterations after the
    /// interpolation (`MarchParams::refine`, `refine_iterations`; the kernels run them only in
    /// the pass that shades). Bits 16–31: the wall search's SDF queries
    /// (`MarchParams::wall_search`).
    pub(crate) refine: u32,
    /// The retraction: 0 derived, 1 literal, 2 history (`Retraction`).
    pub(crate) retraction: u32,
    /// This pass's width.
    pub(crate) pass_width: u32,
    /// This pass's height.
    pub(crate) pass_height: u32,
    /// Index of this pass's first record (`CascadePass::first_pixel`).
    pub(crate) first_record: u32,
    /// Whether this pass has start depths handed down (0/1).
    pub(crate) has_start: u32,
    /// First row of this dispatch's band.
    pub(crate) band_start: u32,
    /// Rows in the band.
    pub(crate) band_rows: u32,
    /// Shade hits (0/1; the last pass).
    pub(crate) shade_hits: u32,
    /// The word of the pool buffer this dispatch counts in (its index in the frame's plan): a
    /// start dispatch's queued pixels, a march dispatch's pixels taken from that queue (the
    /// count it reads from the slot before its own).
    pub(crate) pool_slot: u32,
    /// The finer pass the LoD kernel writes for: its width.
    pub(crate) fine_width: u32,
    /// Its height.
    pub(crate) fine_height: u32,
    /// Loop iterations one march invocation may run before it takes no new pixel
    /// (`WgpuRenderer::march_budget`).
    pub(crate) ray_budget: u32,
    /// The most loop iterations one ray takes.
    pub(crate) ray_iterations: u32,
    /// The domain box's least corner, normalised (`MarchParams::wall_box` or
    /// `MarchParams::clip_box`).
    pub(crate) wall_min: [f32; 3],
    /// What the march does with the domain box, bits: 1 rescue outside samples at it
    /// (`MarchParams::wall_box`), 2 clip the rays of the pass whose hits are shown to it, 4
    /// clip every pass's (`MarchParams::clip_box`, `MarchParams::clip_all`).
    pub(crate) wall_mode: u32,
    /// The domain box's greatest corner.
    pub(crate) wall_max: [f32; 3],
    /// Samples inside an inside sample's ball take no SDF query (0/1;
    /// `MarchParams::inside_skip`).
    pub(crate) inside_skip: u32,
}

impl GpuParams {
    /// The parameters every dispatch of a frame shares: the camera, the march numbers and the
    /// iterations of one ray. No loop budget (`ray_budget` = `u32::MAX`) and pool slot 0: the
    /// wgpu plan sets both per dispatch; CUDA's one-pixel-per-thread kernel reads neither.
    pub(crate) fn frame(camera: &Camera, params: &MarchParams, settings: &RenderSettings) -> Self {
        let b = camera.basis();
        Self {
            eye: camera.eye.to_array(),
            tan_half_fov: b.tan_half_fov,
            right: b.right.to_array(),
            full_width: camera.width as f32,
            up: b.up.to_array(),
            full_height: camera.height as f32,
            forward: b.forward.to_array(),
            iso: params.iso,
            delta: params.delta,
            lipschitz: params.lipschitz,
            kappa: params.kappa,
            epsilon: params.epsilon,
            infinity: f32::INFINITY,
            neg_infinity: f32::NEG_INFINITY,
            max_steps: params.max_steps,
            adaptive: u32::from(params.adaptive),
            refine: (if params.refine {
                1 + params.refine_iterations
            } else {
                0
            }) | (params.wall_search << 16),
            retraction: match settings.retraction {
                Retraction::Derived => 0,
                Retraction::Literal => 1,
                Retraction::History => 2,
            },
            // Its steps, the samples the inside skip spares an SDF query (as many again at
            // most), its refinement, its shading, and the iteration that ends it.
            ray_iterations: params
                .max_steps
                .saturating_mul(1 + u32::from(params.inside_skip))
                .saturating_add(params.refine_iterations)
                .saturating_add(march::SHADE_QUERIES + 1),
            ray_budget: u32::MAX,
            wall_min: params
                .clip_box
                .or(params.wall_box)
                .map_or([0.0; 3], |b| b.min),
            wall_mode: u32::from(params.wall_box.is_some())
                | match (params.clip_box.is_some(), params.clip_all) {
                    (false, _) => 0,
                    (true, false) => 2,
                    (true, true) => 4,
                },
            wall_max: params
                .clip_box
                .or(params.wall_box)
                .map_or([0.0; 3], |b| b.max),
            inside_skip: u32::from(params.inside_skip),
            ..Self::default()
        }
    }

    /// These frame parameters for cascade pass `pass` (the whole pass as one band, unshaded;
    /// the hand-down's finer pass unset).
    pub(crate) fn pass(self, pass: &CascadePass) -> Result<Self> {
        let first_record = u32::try_from(pass.first_pixel)
            .map_err(|_| Error::InvalidSettings("frame too large".into()))?;
        Ok(Self {
            pass_scale: pass.scale,
            pixel_angle: pass.pixel_angle,
            pass_width: pass.width,
            pass_height: pass.height,
            first_record,
            has_start: u32::from(pass.level > 0),
            ..self
        })
    }
}

/// The totals of cascade pass `pass` from its records (at `CascadePass::first_pixel` of
/// `records`, every pass coarsest first), marched with at most `max_steps` steps a ray.
pub(crate) fn pass_stats(records: &[[u32; 4]], pass: &CascadePass, max_steps: u32) -> PassStats {
    let from = pass.first_pixel as usize;
    let mut p = PassStats {
        width: pass.width,
        height: pass.height,
        ..Default::default()
    };
    for r in &records[from..from + pass.pixels() as usize] {
        let hit = r[2] & HIT_BIT != 0;
        p.hits += u64::from(hit);
        p.capped += u64::from(is_capped(r[1], hit, max_steps));
        p.steps += u64::from(r[1]);
        p.sdf_queries += u64::from(r[1]);
        p.value_queries += u64::from(r[2] & !HIT_BIT);
    }
    p
}

/// The per-pixel records of cascade pass `pass` (at `CascadePass::first_pixel` of `records`).
pub(crate) fn pass_pixels(records: &[[u32; 4]], pass: &CascadePass) -> PassPixels {
    let from = pass.first_pixel as usize;
    let mine = &records[from..from + pass.pixels() as usize];
    PassPixels {
        width: pass.width,
        height: pass.height,
        hit: mine.iter().map(|r| r[2] & HIT_BIT != 0).collect(),
        steps: mine.iter().map(|r| r[1]).collect(),
        value_queries: mine.iter().map(|r| r[2] & !HIT_BIT).collect(),
    }
}

/// Whether the cascade falls back after its coarsest pass ([`LodCascade::falls_back`]), from
/// that pass's `records` and `lod_state` entries (the first pixels of both buffers; false
/// without a decision). The rays are rebuilt with what the decision reads: status, steps,
/// value queries, reached depth, slope, handed depth and the depth of the last inside sample,
/// as `RayState`s that reach the same depth; under `Retraction::History` the hand-down and
/// the query counts at which the covers last grew (`Cover::covered_at`, own and probed).
pub(crate) fn falls_back_on(
    records: &[[u32; 4]],
    lod_state: &[[f32; 4]],
    cascade: &LodCascade,
    params: &MarchParams,
) -> bool {
    if cascade.decision_level().is_none() {
        return false;
    }
    let n = cascade.passes()[0].pixels() as usize;
    let coarse: Vec<march::RayState> = records[..n]
        .iter()
        .zip(&lod_state[..n])
        .map(|(r, s)| {
            let mut ray = march::RayState::new(s[0], s[0]);
            ray.status = if r[2] & HIT_BIT != 0 {
                march::RayStatus::Hit
            } else {
                march::RayStatus::Miss
            };
            ray.steps = r[1];
            ray.value_queries = r[2] & !HIT_BIT;
            if cascade.retraction() == Retraction::History {
                // The march left what the ray hands down and the query counts at which its
                // cover and its probes last grew, what the history's prediction reads.
                ray.cover.covered = s[2];
                ray.cover.covered_at = s[0] as u32;
                ray.probes[0].covered_at = s[1] as u32;
                ray.probes[1].covered_at = s[3] as u32;
            } else {
                ray.slope = s[1];
                ray.handed = s[2];
                ray.prev_t = s[3];
            }
            ray
        })
        .collect();
    cascade.falls_back(&coarse, params)
}

/// The frame of a cascade's per-pixel `records` (every pass, coarsest first, at
/// `CascadePass::first_pixel`), marched with at most `max_steps` steps a ray: per-pass totals of
/// the passes that ran (all, or those up to the decision and the last when the frame
/// `fell_back`) into `stats` (capped rays by [`crate::frame::is_capped`], as the CPU counts
/// them), the last pass's pixels as the image.
pub(crate) fn frame_from_records(
    records: &[[u32; 4]],
    cascade: &LodCascade,
    camera: &Camera,
    fell_back: bool,
    max_steps: u32,
    mut stats: FrameStats,
) -> Frame {
    for pass in cascade.passes_run(fell_back) {
        stats.push_pass(pass_stats(records, pass, max_steps));
    }
    stats.fell_back = fell_back;
    let last = &records[cascade.last().first_pixel as usize..cascade.total_pixels() as usize];
    let hit: Vec<bool> = last.iter().map(|r| r[2] & HIT_BIT != 0).collect();
    stats.pixels = u64::from(camera.width) * u64::from(camera.height);
    stats.hits = hit.iter().filter(|h| **h).count() as u64;
    Frame {
        width: camera.width,
        height: camera.height,
        color: last.iter().map(|r| r[3].to_le_bytes()).collect(),
        depth: last.iter().map(|r| f32::from_bits(r[0])).collect(),
        hit,
        steps: last.iter().map(|r| r[1]).collect(),
        sdf_queries: last.iter().map(|r| r[1]).collect(),
        value_queries: last.iter().map(|r| r[2] & !HIT_BIT).collect(),
        stats,
    }
}

/// What a backend reads back of a frame's first passes: their records and their LoD states
/// (`[reached, slope, handed, last inside depth]` per pixel; empty when not asked for).
pub(crate) type Readback = (Vec<[u32; 4]>, Vec<[f32; 4]>);

/// Bytes of one per-pixel record (`vec4<u32>`: depth bits, steps, value queries | hit << 31,
/// RGBA8), and of one `lod_state` entry (`vec4<f32>`).
pub(crate) const RECORD_BYTES: u64 = 16;

/// The hit flag in a record's third word.
pub(crate) const HIT_BIT: u32 = 1 << 31;

/// Invocations per workgroup of the march kernel (`@workgroup_size` in `shaders/march.wgsl`).
pub(crate) const MARCH_GROUP: u32 = 64;

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// `(name, offset, size)` of every field of a Rust struct, in declaration order.
    macro_rules! fields {
        ($t:ty; $($f:ident),* $(,)?) => {{
            let x = <$t>::default();
            vec![$((
                stringify!($f).to_string(),
                std::mem::offset_of!($t, $f) as u32,
                std::mem::size_of_val(&x.$f) as u32,
            )),*]
        }};
    }
    pub(crate) use fields;

    /// `(name, offset, size)` of every member of WGSL struct `name` in `source`, as naga lays it
    /// out, and the struct's size.
    pub(crate) fn wgsl_layout(source: &str, name: &str) -> (Vec<(String, u32, u32)>, u32) {
        let module = naga::front::wgsl::parse_str(source).unwrap();
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name}"));
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        let members = members
            .iter()
            .map(|m| {
                (
                    m.name.clone().unwrap_or_default(),
                    m.offset,
                    module.types[m.ty].inner.size(module.to_ctx()),
                )
            })
            .collect();
        (members, *span)
    }

    #[test]
    fn gpu_params_match_the_wgsl_uniform_field_for_field() {
        let rust = fields!(GpuParams;
            eye, tan_half_fov, right, full_width, up, full_height, forward, iso,
            delta, lipschitz, kappa, epsilon, pass_scale, pixel_angle, infinity, neg_infinity,
            max_steps, adaptive, refine, retraction,
            pass_width, pass_height, first_record, has_start,
            band_start, band_rows, shade_hits, pool_slot, fine_width, fine_height, ray_budget, ray_iterations,
            wall_min, wall_mode, wall_max, inside_skip,
        );
        // Every byte of the struct is one of the fields listed.
        let covered: u32 = rust.iter().map(|f| f.2).sum();
        assert_eq!(covered as usize, size_of::<GpuParams>());
        let (wgsl, span) = wgsl_layout(&super::super::codegen::lod_wgsl(), "Params");
        assert_eq!(wgsl, rust);
        assert_eq!(span as usize, size_of::<GpuParams>());
        assert_eq!(size_of::<GpuParams>(), 192);
    }
}
