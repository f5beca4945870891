//! The device's measured peak ([`Renderer::peak_gflops`](crate::Renderer::peak_gflops)): the
//! generated FMA chains of `codegen::peak` over enough invocations to fill any device, timed on
//! the device's own queue, once per renderer.
//!
//! One dispatch is [`PEAK_GROUPS`] workgroups of 64 invocations of
//! [`codegen::PEAK_FLOPS_PER_INVOCATION`] operations (0.5 GFLOP), as a kernel of each of
//! [`codegen::PEAK_CHAIN_COUNTS`] independent chains (the fastest counts: a CPU's vector
//! registers hold fewer chains than a GPU's issue wants). After an untimed dispatch (the
//! driver's build), the number of dispatches per submission doubles until a submission takes
//! [`PEAK_MIN_SECONDS`]; the best of [`PEAK_TRIALS`] submissions of twice that many is the peak.
//! The best, not the median: a shared machine only ever slows a trial down.

use std::time::{Duration, Instant};

use super::readback::wait_for;
use super::{WgpuRenderer, codegen, objects};
use crate::{Error, Result};

/// Workgroups of one peak dispatch (64 invocations each).
const PEAK_GROUPS: u32 = 4096;

/// A submission of the peak kernel takes at least this long before it is timed in earnest.
const PEAK_MIN_SECONDS: f64 = 0.05;

/// Timed submissions; the fastest counts.
const PEAK_TRIALS: usize = 3;

/// Dispatches per submission at most (a 100 TFLOP/s device needs ~10 k for 50 ms).
const PEAK_MAX_DISPATCHES: u32 = 1 << 15;

impl WgpuRenderer {
    /// Measures the FMA rate of this renderer's device, in GFLOP/s (an FMA counts two): the
    /// best of the peak kernel at each of [`codegen::PEAK_CHAIN_COUNTS`].
    pub(super) fn measure_peak(&mut self) -> Result<f64> {
        let mut best = 0.0f64;
        for chains in codegen::PEAK_CHAIN_COUNTS {
            best = best.max(self.measure_peak_with(chains)?);
        }
        Ok(best)
    }

    /// [`Self::measure_peak`] with `chains` FMA chains per invocation.
    fn measure_peak_with(&mut self, chains: usize) -> Result<f64> {
        self.check_health()?;
        let what = "the peak kernel";
        let failing = format!("{}: {what}", self.name);
        let peak = |module: &wgpu::ShaderModule| {
            let pipeline =
                objects::compute_pipeline(&self.device, "nif peak", None, module, "peak");
            let size = u64::from(PEAK_GROUPS) * 64 * 4;
            let out = objects::buffer(&self.device, "nif peak", size, wgpu::BufferUsages::STORAGE);
            let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("nif peak"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: out.as_entire_binding(),
                }],
            });
            (pipeline, out, group)
        };
        let src = codegen::peak_wgsl(chains);
        let (pipeline, _out, group) =
            objects::build_wgsl(&self.device, "nif peak", src, what, &failing, peak)?;
        let timeout = self.options.timeout;
        let mut run = |dispatches: u32| -> Result<f64> {
            let mut encoder = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("nif peak"),
                });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("nif peak"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &group, &[]);
                for _ in 0..dispatches {
                    pass.dispatch_workgroups(PEAK_GROUPS, 1, 1);
                }
            }
            let t = Instant::now();
            let index = self.queue.submit([encoder.finish()]);
            if let Err((e, timed_out)) = wait_for(&self.device, index, timeout, "the peak kernel") {
                let msg = format!("{}: {e}", self.name);
                if timed_out {
                    self.poisoned = Some(msg.clone());
                }
                return Err(Error::Gpu(msg));
            }
            Ok(t.elapsed().as_secs_f64())
        };
        run(1)?;
        let mut n = 1;
        while n < PEAK_MAX_DISPATCHES && run(n)? < PEAK_MIN_SECONDS {
            n *= 2;
        }
        n = (2 * n).min(PEAK_MAX_DISPATCHES);
        let mut best = f64::INFINITY;
        for _ in 0..PEAK_TRIALS {
            best = best.min(run(n)?);
        }
        self.check_health()?;
        let flops = f64::from(n)
            * f64::from(PEAK_GROUPS)
            * 64.0
            * codegen::PEAK_FLOPS_PER_INVOCATION as f64;
        Ok(flops / best.max(Duration::from_nanos(1).as_secs_f64()) / 1e9)
    }
}
