//! Every WGSL module the code generator can produce parses and validates with naga, so a WGSL
//! error is a test failure and never a run-time surprise: value networks of widths 4–128, 0–8
//! residual blocks, Fourier L = 0 and 10, domain networks of depth 1–4, both network layouts and
//! both weight bindings, every analytic field and SDF tree, and the LoD module. Needs no GPU.

use std::time::Instant;

use nif_core::nets::{DomainNetSpec, ValueNetSpec};
use nif_core::{AnalyticSdf, AnalyticValue, DomainNet, DomainSdf, Scene, ValueField, ValueNet};
use nif_render::gpu::codegen::{
    self, DomainShape, Layout, NetLayout, SdfShape, ShaderShape, ValueShape, WeightBinding,
};

fn check(shape: &ShaderShape) -> usize {
    let src = shape.march_wgsl();
    if let Err(e) = codegen::validate_wgsl(&src, &shape.to_string()) {
        panic!("{e}");
    }
    assert!(src.contains(&format!("Generated for: {shape}")));
    src.len()
}

/// Both weight bindings of a shape (the uniform one only where the numbers fit).
fn both_bindings(value: ValueShape, domain: DomainShape) -> Vec<ShaderShape> {
    let storage = ShaderShape {
        value,
        domain,
        weights: WeightBinding::Storage,
    };
    let mut v = vec![storage.clone()];
    if storage.param_count() <= codegen::UNIFORM_MAX_FLOATS {
        v.push(ShaderShape {
            weights: WeightBinding::Uniform,
            ..storage
        });
    }
    v
}

fn value_net(fourier: u32, width: usize, blocks: usize, layout: Layout) -> ValueShape {
    ValueShape::Net {
        fourier,
        width,
        blocks,
        layout,
    }
}

#[test]
fn value_networks_of_every_width_depth_and_encoding() {
    let cube = DomainShape::Analytic(SdfShape::Box);
    let t = Instant::now();
    let mut biggest = 0;
    for fourier in [0, 10] {
        for width in [4, 8, 16, 32, 64, 128] {
            for blocks in 0..=8 {
                // Looped code is small at every size; unrolled code grows as width² × blocks, so
                // the largest unrolled shapes are checked at the corners only (below).
                let mut layouts = vec![Layout::Looped];
                // Unrolled wherever `NetLayout::Auto` would unroll (blocks dominate the MACs).
                if 2 * width * width * blocks <= nif_render::gpu::codegen::UNROLL_MAX_MACS {
                    layouts.push(Layout::Unrolled);
                }
                for layout in layouts {
                    for shape in
                        both_bindings(value_net(fourier, width, blocks, layout), cube.clone())
                    {
                        biggest = biggest.max(check(&shape));
                    }
                }
            }
        }
    }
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
    for (fourier, width, blocks) in [(0, 128, 8), (10, 128, 2)] {
        let shape = ShaderShape {
            value: value_net(fourier, width, blocks, Layout::Unrolled),
            domain: DomainShape::Net {
                hidden_layers: 4,
                width: 128,
                layout: Layout::Unrolled,
            },
            weights: WeightBinding::Storage,
        };
        let len = check(&shape);
        eprintln!("{shape}: {len} bytes of WGSL");
    }
    eprintln!("largest unrolled: {:.1} s", t.elapsed().as_secs_f64());
}

#[test]
fn domain_networks_of_every_depth() {
    for hidden_layers in 1..=4 {
        for width in [4, 16, 32, 64, 128] {
            for layout in [Layout::Unrolled, Layout::Looped] {
                let domain = DomainShape::Net {
                    hidden_layers,
                    width,
                    layout,
                };
                for value in [ValueShape::Tangle, value_net(10, 8, 1, Layout::Unrolled)] {
                    for shape in both_bindings(value, domain.clone()) {
                        check(&shape);
                    }
                }
            }
        }
    }
}

#[test]
fn analytic_fields_and_sdf_trees() {
    let leaves = [SdfShape::Sphere, SdfShape::Box, SdfShape::Torus];
    let mut trees: Vec<SdfShape> = leaves.to_vec();
    for a in &leaves {
        for b in &leaves {
            let (a, b) = (Box::new(a.clone()), Box::new(b.clone()));
            trees.push(SdfShape::Union(a.clone(), b.clone()));
            trees.push(SdfShape::Intersection(a.clone(), b.clone()));
            trees.push(SdfShape::Difference(a, b));
        }
    }
    // A deeper tree: (sphere \ (box ∪ torus)) ∩ box.
    trees.push(SdfShape::Intersection(
        Box::new(SdfShape::Difference(
            Box::new(SdfShape::Sphere),
            Box::new(SdfShape::Union(
                Box::new(SdfShape::Box),
                Box::new(SdfShape::Torus),
            )),
        )),
        Box::new(SdfShape::Box),
    ));
    for value in [
        ValueShape::Tangle,
        ValueShape::Constant,
        ValueShape::Radial,
        ValueShape::Gaussian,
    ] {
        for tree in &trees {
            for shape in both_bindings(value.clone(), DomainShape::Analytic(tree.clone())) {
                check(&shape);
            }
        }
    }
}

#[test]
fn shapes_of_real_scenes_and_their_parameter_buffers() {
    let shell = AnalyticSdf::shell([0.0, 0.2, 0.0], 1.0, 0.1).union(AnalyticSdf::Torus {
        centre: [0.0; 3],
        major: 0.7,
        minor: 0.2,
    });
    let scenes = [
        Scene::tangle(),
        Scene::analytic(
            AnalyticValue::Constant { value: 2.0 },
            AnalyticSdf::unit_cube(),
            2.0,
            5,
        )
        .unwrap(),
        Scene::analytic(
            AnalyticValue::Radial {
                centre: [0.1, 0.0, 0.0],
            },
            shell.clone(),
            0.5,
            9,
        )
        .unwrap(),
        Scene::analytic(
            AnalyticValue::Gaussian {
                centre: [0.0; 3],
                sigma: 0.3,
                amplitude: 1.0,
            },
            shell,
            0.5,
            9,
        )
        .unwrap(),
    ];
    let mut all: Vec<Scene> = scenes.to_vec();
    let spec = ValueNetSpec {
        fourier: 10,
        width: 24,
        blocks: 3,
        omega0: 30.0,
    };
    let mut s = Scene::tangle();
    s.value = ValueField::Net(ValueNet::zeros(spec));
    s.domain = DomainSdf::Net(DomainNet::zeros(DomainNetSpec {
        hidden_layers: 3,
        width: 20,
    }));
    all.push(s);
    for scene in &all {
        for layout in [NetLayout::Auto, NetLayout::Unrolled, NetLayout::Looped] {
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
