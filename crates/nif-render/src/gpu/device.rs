//! The device: the adapter the environment picks (`WGPU_BACKEND`, `WGPU_ADAPTER_NAME`,
//! `WGPU_POWER_PREF`, or [`WgpuOptions`]), opening it or adopting one a caller opened, and its
//! health: a lost device or an uncaptured error makes the next call an error, and a frame that
//! timed out poisons the renderer (the device is in an unknown state).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use super::codegen::{self, WeightBinding};
use super::layout::GpuParams;
use super::resources::make_binding;
use super::{WgpuOptions, WgpuRenderer, objects};
use crate::{Error, Result};

/// Errors the device reports outside an error scope, and whether it was lost.
#[derive(Default)]
pub(super) struct DeviceHealth {
    lost: Option<String>,
    uncaptured: Vec<String>,
}

fn lock(health: &Mutex<DeviceHealth>) -> std::sync::MutexGuard<'_, DeviceHealth> {
    health
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

async fn choose_adapter(
    instance: &wgpu::Instance,
    backends: wgpu::Backends,
    name: Option<&str>,
) -> Result<wgpu::Adapter> {
    if let Some(name) = name {
        let adapters = instance.enumerate_adapters(backends).await;
        let want = name.to_lowercase();
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        return adapters
            .into_iter()
            .find(|a| a.get_info().name.to_lowercase().contains(&want))
            .ok_or_else(|| {
                Error::NoAdapter(format!(
                    "adapter name {name:?} (WGPU_ADAPTER_NAME) matches none of [{}] on backends {backends:?}",
                    names.join(", ")
                ))
            });
    }
    instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env()
                .unwrap_or(wgpu::PowerPreference::HighPerformance),
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        })
        .await
        .map_err(|e| Error::NoAdapter(format!("{e} on backends {backends:?}")))
}

impl WgpuRenderer {
    /// A renderer on the adapter the environment picks (see the module docs).
    pub fn new() -> Result<Self> {
        Self::with_options(WgpuOptions::default())
    }

    /// A renderer with explicit options.
    pub fn with_options(options: WgpuOptions) -> Result<Self> {
        // Without a choice, the primary backends (Vulkan, Metal, DX12) first, GL only when they
        // offer nothing: probing GL starts an EGL display even when Vulkan would do.
        let tries = match options.backends.or_else(wgpu::Backends::from_env) {
            Some(b) => vec![b],
            None => vec![wgpu::Backends::PRIMARY, wgpu::Backends::SECONDARY],
        };
        let env_name = std::env::var("WGPU_ADAPTER_NAME")
            .ok()
            .filter(|s| !s.is_empty());
        let name = options.adapter_name.clone().or(env_name);
        let mut adapter = None;
        let mut why = Vec::new();
        for backends in tries {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            desc.backends = backends;
            let instance = wgpu::Instance::new(desc);
            match pollster::block_on(choose_adapter(&instance, backends, name.as_deref())) {
                Ok(a) => {
                    adapter = Some(a);
                    break;
                }
                Err(Error::NoAdapter(msg)) => why.push(msg),
                Err(e) => return Err(e),
            }
        }
        let adapter = adapter.ok_or_else(|| Error::NoAdapter(why.join("; ")))?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("nif"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("cannot open {}: {e}", info.name)))?;
        Self::on_device(device, queue, info, options, true)
    }

    /// A renderer on a device someone else opened (e.g. eframe's, so frames can be drawn into
    /// textures the UI samples: [`Self::render_to_texture`]). The device must offer compute and
    /// storage buffers (any Vulkan, Metal or DX12 device; not WebGL-level GL). It keeps its
    /// owner's handler of uncaptured errors (this renderer checks its own work with error
    /// scopes) but gets this renderer's device-lost callback. `options.backends` and
    /// `options.adapter_name` are ignored: the device is given.
    pub fn from_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
        options: WgpuOptions,
    ) -> Result<Self> {
        let limits = device.limits();
        if limits.max_storage_buffers_per_shader_stage < 5
            || limits.max_compute_invocations_per_workgroup < 64
        {
            return Err(Error::Gpu(format!(
                "the device on {} offers {} storage buffers per stage and {} invocations per \
                 workgroup; the wgpu backend needs 5 and 64",
                info.name,
                limits.max_storage_buffers_per_shader_stage,
                limits.max_compute_invocations_per_workgroup
            )));
        }
        Self::on_device(device, queue, info, options, false)
    }

    fn on_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
        options: WgpuOptions,
        own_error_handler: bool,
    ) -> Result<Self> {
        let health = Arc::new(Mutex::new(DeviceHealth::default()));
        let h = Arc::clone(&health);
        device.set_device_lost_callback(move |reason, msg| {
            lock(&h).lost = Some(format!("{reason:?}: {msg}"));
        });
        if own_error_handler {
            let h = Arc::clone(&health);
            device.on_uncaptured_error(Arc::new(move |e| lock(&h).uncaptured.push(e.to_string())));
        }

        let what = "the LoD kernels";
        let bindings =
            objects::build_wgsl(&device, "nif lod", codegen::lod_wgsl(), what, what, |m| {
                [WeightBinding::Uniform, WeightBinding::Storage]
                    .map(|w| make_binding(&device, m, w))
            })?;
        let align = u64::from(device.limits().min_uniform_buffer_offset_alignment).max(1);
        let slot_stride = (size_of::<GpuParams>() as u64).div_ceil(align) * align;
        let name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        let max_march_groups = if info.device_type == wgpu::DeviceType::Cpu {
            let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
            super::SOFTWARE_MARCH_GROUPS_PER_THREAD * threads as u32
        } else {
            super::HARDWARE_MARCH_GROUPS
        };
        Ok(Self {
            device,
            queue,
            name,
            info,
            options,
            health,
            poisoned: None,
            bindings,
            marchers: HashMap::new(),
            slot_stride,
            max_march_groups,
            building: false,
            peak: None,
            buffers: None,
            uploaded: Vec::new(),
            present: None,
            submission_steps: None,
            present_buffers: None,
        })
    }

    /// The adapter's own description (name, backend, device type, driver).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Whether the adapter is a software rasteriser on the CPU (lavapipe, SwiftShader, WARP).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Destroys the device, as a driver reset would: later renders return an error. For tests of
    /// the lost-device path.
    pub fn destroy_device(&mut self) {
        self.device.destroy();
    }

    pub(super) fn check_health(&self) -> Result<()> {
        if let Some(p) = &self.poisoned {
            return Err(Error::Gpu(p.clone()));
        }
        let mut h = lock(&self.health);
        if let Some(lost) = &h.lost {
            return Err(Error::Gpu(format!(
                "the device {} was lost ({lost})",
                self.name
            )));
        }
        if !h.uncaptured.is_empty() {
            let all = std::mem::take(&mut h.uncaptured).join("; ");
            return Err(Error::Gpu(format!("{}: {all}", self.name)));
        }
        Ok(())
    }

    /// The device this renderer runs on (shared with its owner after [`Self::from_device`]).
    pub fn wgpu_device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue this renderer submits to.
    pub fn wgpu_queue(&self) -> &wgpu::Queue {
        &self.queue
    }
}

impl Drop for WgpuRenderer {
    fn drop(&mut self) {
        // Dropping a device waits for its queue to go idle; after a timeout that may be never.
        // Leak one reference to each so the drop returns (the memory goes with the process).
        if self.poisoned.is_some() {
            std::mem::forget(self.device.clone());
            std::mem::forget(self.queue.clone());
        }
    }
}
