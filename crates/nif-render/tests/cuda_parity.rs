//! The CUDA backend held to the CPU reference, number for number: the generic body of
//! `parity/mod.rs` (shared with the wgpu backend, same tolerances) per scene, every mode, a few
//! cameras, 128²; plus the fast sine against `sinf` on the ranges the networks see, the constant
//! and global weight paths against each other, and the errors without a driver.
//!
//! Needs the NVIDIA driver and a device: without them every test prints a loud SKIP; with
//! `NIF_REQUIRE_CUDA=1` it fails instead (`bench/device.sh run` sets it).

#[macro_use]
mod parity;

use std::sync::Mutex;

use nif_core::DomainSdf;
use nif_render::cuda::{CudaOptions, CudaRenderer};
use nif_render::gpu::codegen::NetLayout;
use nif_render::{BackendChoice, BackendKind, Error, Renderer, create_renderer};
use parity::{compare, net_scene, octahedron_net, value_net};

/// Tests that share the device take turns (their timings are printed).
static DEVICE: Mutex<()> = Mutex::new(());

/// A CUDA renderer, or `None` after a loud SKIP (a failure under `NIF_REQUIRE_CUDA=1`).
fn cuda(options: CudaOptions) -> Option<CudaRenderer> {
    match CudaRenderer::with_options(options) {
        Ok(r) => Some(r),
        Err(e) => {
            parity::skip(
                "NIF_REQUIRE_CUDA",
                &format!("no CUDA ({e})"),
                "cuda parity test",
            );
            None
        }
    }
}

parity_tests!(&DEVICE, || cuda(CudaOptions::default()));

/// Looped networks reading global memory compute what unrolled ones reading constant memory do,
/// and new weights of the same shape are uploaded (same module).
#[test]
fn looped_global_weights_match_unrolled_constant_ones() {
    let _turn = parity::turn(&DEVICE);
    let Some(mut unrolled) = cuda(CudaOptions {
        net_layout: NetLayout::Unrolled,
        ..Default::default()
    }) else {
        return;
    };
    let Some(mut looped) = cuda(CudaOptions {
        net_layout: NetLayout::Looped,
        force_global_weights: true,
        ..Default::default()
    }) else {
        return;
    };
    let (scene, cam, s, a) = parity::layouts_reference(&mut unrolled);
    let b = looped.render(&scene, &cam, &s).expect("looped");
    compare(&a, &b).unwrap_or_else(|e| panic!("looped vs unrolled: {e}"));
    let other = net_scene(value_net(2, 8, 2, 23), DomainSdf::Net(octahedron_net(22)));
    for r in [&mut unrolled, &mut looped] {
        let f2 = r.render(&other, &cam, &s).expect("second net");
        let again = r.render(&scene, &cam, &s).expect("first again");
        assert_ne!(
            f2.steps, again.steps,
            "the second net's weights were not uploaded"
        );
        compare(&a, &again).unwrap_or_else(|e| panic!("first net again: {e}"));
    }
}

/// `nif_sin` / `nif_cos` (range reduction, then `__sinf` / `__cosf`) against `sinf` / `cosf`
/// on the ranges the networks see: SIREN arguments (ω0 = 30: tens) and Fourier features (2^9·π
/// at the sphere's edge: over a thousand).
#[test]
fn the_fast_sine_is_accurate_where_the_networks_evaluate_it() {
    let Some((_turn, mut r)) = parity::turn_and(&DEVICE, || cuda(CudaOptions::default())) else {
        return;
    };
    for (range, bound) in [(4.0f32, 2e-6f32), (100.0, 4e-6), (2000.0, 2e-5)] {
        let e = r.sine_error(range, 1 << 20).expect("the sine kernel");
        eprintln!(
            "fast sine on [-{range}, {range}]: max |error| sin {:.2e}, cos {:.2e} (bare __sinf {:.2e})",
            e.sin, e.cos, e.bare_sin
        );
        assert!(e.sin <= bound && e.cos <= bound, "{range}: {e:?} > {bound}");
    }
}

#[test]
fn cuda_is_a_choice_and_auto_says_why() {
    let _turn = parity::turn(&DEVICE);
    let auto = create_renderer(BackendChoice::Auto).expect("auto never fails");
    match create_renderer(BackendChoice::Only(BackendKind::Cuda)) {
        Ok(c) => {
            assert_eq!(c.backend, BackendKind::Cuda);
            assert!(c.reason.contains("as asked"), "{}", c.reason);
            assert_eq!(auto.backend, BackendKind::Cuda, "{}", auto.reason);
        }
        Err(e) => {
            let _ = cuda(CudaOptions::default());
            assert!(matches!(e, Error::Gpu(_)), "{e}");
            assert_ne!(auto.backend, BackendKind::Cuda);
            assert!(auto.reason.contains("not cuda"), "{}", auto.reason);
        }
    }
}

/// Without a driver, or with a device that does not exist, the error says what is missing.
#[test]
fn a_missing_driver_or_device_is_a_clear_error() {
    let _turn = parity::turn(&DEVICE);
    match CudaRenderer::new() {
        Ok(_) => {
            let err = CudaRenderer::with_options(CudaOptions {
                ordinal: Some(999),
                ..Default::default()
            })
            .expect_err("no device 999");
            assert!(err.to_string().contains("no device 999"), "{err}");
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains("libcuda") || msg.contains("NVRTC") || msg.contains("device"),
                "{msg}"
            );
            assert!(msg.contains("--backend"), "{msg}");
        }
    }
}
