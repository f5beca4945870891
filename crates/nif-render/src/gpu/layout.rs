//! The host side of the buffers the WGSL kernels share (`shaders/common.wgsl`).

use bytemuck::{Pod, Zeroable};

/// One dispatch's parameters: camera, march numbers, and which pass / band / hand-down it is.
/// Must match `Params` in `shaders/common.wgsl` (every member a 16-byte `vec4`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub(crate) struct GpuParams {
    /// xyz eye, w tan(fov/2).
    pub(crate) eye: [f32; 4],
    /// xyz right, w full width.
    pub(crate) right: [f32; 4],
    /// xyz up, w full height.
    pub(crate) up: [f32; 4],
    /// xyz forward, w normalised isovalue.
    pub(crate) forward: [f32; 4],
    /// δ, L, κ, ε.
    pub(crate) march: [f32; 4],
    /// pass scale, pass pixel angle, +∞, −∞.
    pub(crate) lod: [f32; 4],
    /// max_steps, adaptive, refine, retraction.
    pub(crate) flags: [u32; 4],
    /// pass width, height, first record, has a start.
    pub(crate) pass_info: [u32; 4],
    /// first row, rows, shade, 0.
    pub(crate) band: [u32; 4],
    /// finer pass width, height, 0, 0.
    pub(crate) fine: [u32; 4],
}

/// Bytes of one per-pixel record (`vec4<u32>`: depth bits, steps, value queries | hit << 31,
/// RGBA8), and of one `lod_state` entry (`vec4<f32>`).
pub(crate) const RECORD_BYTES: u64 = 16;

/// The hit flag in a record's third word.
pub(crate) const HIT_BIT: u32 = 1 << 31;
