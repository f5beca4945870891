//! GPU faults (issue 15, item 6) beside the lost device of `gpu_parity.rs`: a frame too large
//! for the device is a clear error before anything is allocated, and a march shader that fails
//! to build names the network shape it was generated for.
//!
//! Without an adapter the device test prints a loud SKIP; with `NIF_REQUIRE_GPU=1` it fails.

#[macro_use]
mod parity;
mod shapes;

use std::sync::Mutex;

use nif_core::{Camera, Scene};
use nif_render::gpu::WgpuOptions;
use nif_render::gpu::codegen::{self, NetLayout, ShaderShape};
use nif_render::{Error, MarchMode, RenderSettings, Renderer};

/// lavapipe spreads one device over every core: tests that share it take turns.
static DEVICE: Mutex<()> = Mutex::new(());

/// The largest frame a camera allows (16384²) needs records beyond any storage binding a
/// device offers: the error says how many bytes, what the device allows and what to do, and
/// the renderer still renders a small frame afterwards.
#[test]
fn a_frame_too_large_for_the_device_is_a_clear_error() {
    let start = || parity::wgpu(WgpuOptions::default(), "gpu_faults");
    let Some((_turn, mut r)) = parity::turn_and(&DEVICE, start) else {
        return;
    };
    let scene = Scene::tangle();
    let huge = Camera::orbit(30.0, 20.0, 3.0, 16384, 16384);
    for mode in [MarchMode::Baseline, MarchMode::Combined] {
        match r.render(&scene, &huge, &RenderSettings::mode(mode)) {
            Err(Error::InvalidSettings(msg)) => {
                assert!(
                    msg.contains("bytes") && msg.contains("render smaller"),
                    "{msg}"
                );
            }
            other => panic!("{mode:?}: a 16384² frame gave {:?}", other.map(|f| f.stats)),
        }
    }
    let small = Camera::orbit(30.0, 20.0, 3.0, 32, 32);
    let f = r
        .render(&scene, &small, &RenderSettings::default())
        .expect("a small frame after the refusal");
    assert!(f.stats.hits > 0);
}

/// A march module that does not build is an error naming the shape it was generated for (a
/// broken line appended to a real network's module, as a generator bug would leave it).
#[test]
fn a_shader_that_fails_to_build_names_the_network_shape() {
    let scene = shapes::zero_value_net_scene(4, 12, 2);
    let shape = ShaderShape::of(&scene, NetLayout::Auto);
    let good = shape.march_wgsl();
    assert!(codegen::validate_wgsl(&good, &shape.to_string()).is_ok());
    for broken in [
        format!("{good}\nfn broken( -> f32 {{"),
        format!("{good}\nfn twice() -> f32 {{ return undefined_thing; }}"),
    ] {
        let Err(Error::Gpu(msg)) = codegen::validate_wgsl(&broken, &shape.to_string()) else {
            panic!("a broken module built");
        };
        assert!(
            msg.contains("value net (Fourier L = 4, width 12, 2 residual blocks"),
            "{msg}"
        );
    }
}
