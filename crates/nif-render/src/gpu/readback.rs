//! Reading results back from the device: waiting for a submission with a timeout
//! ([`wait_for`]), mapping a buffer ([`map_read`]), a renderer's buffers (a timeout poisons the
//! renderer), and whole textures ([`read_texture`]).

use std::time::Duration;

use super::texture::TEXTURE_FORMAT;
use super::{WgpuRenderer, objects};
use crate::{Error, Result};

/// Extra time a submission may take while it runs a newly built march pipeline
/// ([`WgpuRenderer::wait_limit`]).
pub(super) const PIPELINE_BUILD_GRACE: Duration = Duration::from_secs(600);

/// Reads an RGBA8 texture (with `COPY_SRC`) back to the CPU, row-major from the top-left pixel.
/// Waits for the device; meant for saving a picture or for tests, not for every frame.
pub fn read_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
    timeout: Duration,
) -> Result<Vec<[u8; 4]>> {
    if texture.format() != TEXTURE_FORMAT
        || !texture.usage().contains(wgpu::TextureUsages::COPY_SRC)
    {
        return Err(Error::InvalidSettings(format!(
            "read_texture needs an {TEXTURE_FORMAT:?} texture with COPY_SRC, not {:?} with {:?}",
            texture.format(),
            texture.usage()
        )));
    }
    let (w, h) = (texture.width(), texture.height());
    let row = u64::from(w) * 4;
    let padded = row.next_multiple_of(u64::from(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT));
    let usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
    let buffer = objects::buffer(
        device,
        "nif texture read-back",
        padded * u64::from(h),
        usage,
    );
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("nif texture read-back"),
    });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded as u32),
                rows_per_image: Some(h),
            },
        },
        texture.size(),
    );
    let index = queue.submit([encoder.finish()]);
    let bytes = map_read(
        device,
        &buffer,
        padded * u64::from(h),
        index,
        timeout,
        "the texture",
    )
    .map_err(|(e, _)| Error::Gpu(e))?;
    let mut px = Vec::with_capacity(w as usize * h as usize);
    for r in bytes.chunks_exact(padded as usize) {
        px.extend(
            r[..row as usize]
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]]),
        );
    }
    Ok(px)
}

/// Waits at most `timeout` for submission `index`; the flag says the device timed out (and is
/// in an unknown state).
pub(super) fn wait_for(
    device: &wgpu::Device,
    index: wgpu::SubmissionIndex,
    timeout: Duration,
    what: &str,
) -> std::result::Result<(), (String, bool)> {
    let waited = device.poll(wgpu::PollType::Wait {
        submission_index: Some(index),
        timeout: Some(timeout),
    });
    match waited {
        Ok(_) => Ok(()),
        Err(wgpu::PollError::Timeout) => Err((
            format!(
                "{what} did not finish within {timeout:?}; the device is in an unknown state, \
                 create a new renderer"
            ),
            true,
        )),
        Err(other) => Err((format!("waiting for {what} failed: {other}"), false)),
    }
}

/// Maps `bytes` of `buffer` after submission `index`, waiting at most `timeout`; the flag says
/// the device timed out (and is in an unknown state).
fn map_read(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    bytes: u64,
    index: wgpu::SubmissionIndex,
    timeout: Duration,
    what: &str,
) -> std::result::Result<Vec<u8>, (String, bool)> {
    let slice = buffer.slice(0..bytes);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    wait_for(device, index, timeout, what)?;
    match rx.try_recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            return Err((format!("reading {what} back failed: {e}"), false));
        }
        Err(_) => {
            return Err((format!("the read-back of {what} never completed"), false));
        }
    }
    let out = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| (format!("mapping {what} failed: {e}"), false))?;
        view.to_vec()
    };
    buffer.unmap();
    Ok(out)
}

impl WgpuRenderer {
    /// How long to wait for a submission: [`WgpuOptions::timeout`](super::WgpuOptions::timeout),
    /// and [`PIPELINE_BUILD_GRACE`] more while a pipeline built since the last frame has not run:
    /// llvmpipe compiles a kernel at its first dispatch, and a large unrolled network takes
    /// minutes there, which is no hang.
    pub(super) fn wait_limit(&self) -> Duration {
        if self.building {
            self.options.timeout + PIPELINE_BUILD_GRACE
        } else {
            self.options.timeout
        }
    }

    /// [`map_read`] of one of this renderer's buffers: a timeout poisons the renderer.
    pub(super) fn read_buffer(
        &mut self,
        buffer: &wgpu::Buffer,
        bytes: u64,
        index: wgpu::SubmissionIndex,
        what: &str,
    ) -> Result<Vec<u8>> {
        match map_read(&self.device, buffer, bytes, index, self.wait_limit(), what) {
            Ok(b) => {
                self.building = false;
                self.check_health()?;
                Ok(b)
            }
            Err((e, timed_out)) => {
                let msg = format!("{}: {e}", self.name);
                if timed_out {
                    self.poisoned = Some(msg.clone());
                }
                self.check_health()?;
                Err(Error::Gpu(msg))
            }
        }
    }
}
