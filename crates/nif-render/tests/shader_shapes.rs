//! Every WGSL module the code generator can produce parses and validates with naga, so a WGSL
//! error is a test failure and never a run-time surprise: value networks of widths 4–128, 0–8
//! residual blocks, Fourier L = 0 and 10, domain networks of depth 1–4, both network layouts and
//! both weight bindings, every analytic field and SDF tree, and the LoD module. Needs no GPU.

mod shapes;

use std::time::Instant;

use nif_render::gpu::codegen::{self, DomainShape, Layout, SdfShape, ShaderShape, WeightBinding};
use shapes::value_net;

fn check(shape: &ShaderShape) -> usize {
    let src = shape.march_wgsl();
    if let Err(e) = codegen::validate_wgsl(&src, &shape.to_string()) {
        panic!("{e}");
    }
    assert!(src.contains(&format!("Generated for: {shape}")));
    src.len()
}

#[test]
fn value_networks_of_every_width_depth_and_encoding() {
    let t = Instant::now();
    let biggest = shapes::value_networks()
        .iter()
        .map(check)
        .max()
        .unwrap_or(0);
    eprintln!(
        "value networks: largest module {biggest} bytes, {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

/// `NetLayout::Unrolled` forces these even though `Auto` loops above `UNROLL_MAX_MACS`: 260 k
/// multiply-adds of straight-line code, 7 MB of WGSL. Seconds, because the generator splits
/// layers into small functions (naga's front end is quadratic in a function's size).
#[test]
fn the_largest_unrolled_networks() {
    let t = Instant::now();
    for shape in shapes::largest_unrolled() {
        let len = check(&shape);
        eprintln!("{shape}: {len} bytes of WGSL");
    }
    eprintln!("largest unrolled: {:.1} s", t.elapsed().as_secs_f64());
}

#[test]
fn domain_networks_of_every_depth() {
    for shape in shapes::domain_networks() {
        check(&shape);
    }
}

#[test]
fn analytic_fields_and_sdf_trees() {
    for shape in shapes::analytic_fields_and_trees() {
        check(&shape);
    }
}

#[test]
fn shapes_of_real_scenes_and_their_parameter_buffers() {
    for scene in &shapes::real_scenes() {
        for layout in [
            codegen::NetLayout::Auto,
            codegen::NetLayout::Unrolled,
            codegen::NetLayout::Looped,
        ] {
            let shape = ShaderShape::of(scene, layout);
            let params = shape.params(scene).unwrap();
            assert_eq!(params.len(), shape.param_count(), "{shape}");
            assert_eq!(params[3], scene.norm.radius);
            check(&shape);
        }
    }
    codegen::validate_wgsl(&codegen::lod_wgsl(), "the LoD kernels").unwrap();
}

/// How naga's parse and validation time grows with the generated code (a measurement, not a
/// check: `cargo test --test shader_shapes -- --ignored --nocapture naga_time`).
#[test]
#[ignore = "a measurement; prints naga's time per module size"]
fn naga_time_by_size() {
    for (fourier, width, blocks) in [
        (0, 32, 2),
        (0, 32, 8),
        (0, 64, 2),
        (10, 64, 2),
        (0, 64, 4),
        (0, 64, 8),
    ] {
        let shape = ShaderShape {
            value: value_net(fourier, width, blocks, Layout::Unrolled),
            domain: DomainShape::Analytic(SdfShape::Box),
            weights: WeightBinding::Storage,
            bricks: None,
        };
        let t = Instant::now();
        let src = shape.march_wgsl();
        let gen_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let m = naga::front::wgsl::parse_str(&src).unwrap();
        let parse_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&m)
        .unwrap();
        eprintln!(
            "{shape}: {} bytes, gen {gen_s:.2} s, parse {parse_s:.2} s, validate {:.2} s",
            src.len(),
            t.elapsed().as_secs_f64()
        );
    }
}
