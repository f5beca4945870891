//! The corpus of kernel shapes the generator must handle, shared by the WGSL validation
//! (`shader_shapes.rs`, naga) and the CUDA compilation (`cuda_shapes.rs`, NVRTC): value networks
//! of widths 4–128, 0–8 residual blocks, Fourier L = 0 and 10, domain networks of depth 1–4, both
//! network layouts and both weight bindings, every analytic field and SDF tree, and the shapes of
//! real scenes (one with local Lipschitz bricks).

#![allow(dead_code, unreachable_pub, reason = "each test crate uses a part")]

use nif_core::nets::{DomainNetSpec, ValueNetSpec};
use nif_core::{AnalyticSdf, AnalyticValue, DomainNet, DomainSdf, Scene, ValueField, ValueNet};
use nif_render::gpu::codegen::{
    self, DomainShape, Layout, NetLayout, SdfShape, ShaderShape, ValueShape, WeightBinding,
};

/// Both weight bindings of a shape (the uniform one only where the numbers fit).
pub fn both_bindings(value: ValueShape, domain: DomainShape) -> Vec<ShaderShape> {
    let storage = ShaderShape {
        value,
        domain,
        weights: WeightBinding::Storage,
        bricks: None,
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

/// A value network's shape.
pub fn value_net(fourier: u32, width: usize, blocks: usize, layout: Layout) -> ValueShape {
    ValueShape::Net {
        fourier,
        width,
        blocks,
        layout,
    }
}

/// Value networks of every width, depth and encoding in the unit cube, looped, and unrolled
/// wherever `NetLayout::Auto` would unroll (the largest unrolled shapes are
/// [`largest_unrolled`]).
pub fn value_networks() -> Vec<ShaderShape> {
    let cube = DomainShape::Analytic(SdfShape::Box);
    let mut shapes = Vec::new();
    for fourier in [0, 10] {
        for width in [4, 8, 16, 32, 64, 128] {
            for blocks in 0..=8 {
                let mut layouts = vec![Layout::Looped];
                // Blocks dominate the multiply-adds.
                if 2 * width * width * blocks <= codegen::UNROLL_MAX_MACS {
                    layouts.push(Layout::Unrolled);
                }
                for layout in layouts {
                    shapes.extend(both_bindings(
                        value_net(fourier, width, blocks, layout),
                        cube.clone(),
                    ));
                }
            }
        }
    }
    shapes
}

/// `NetLayout::Unrolled` forces these even though `Auto` loops above `UNROLL_MAX_MACS`: 260 k
/// multiply-adds of straight-line code.
pub fn largest_unrolled() -> Vec<ShaderShape> {
    [(0, 128, 8), (10, 128, 2)]
        .into_iter()
        .map(|(fourier, width, blocks)| ShaderShape {
            value: value_net(fourier, width, blocks, Layout::Unrolled),
            domain: DomainShape::Net {
                hidden_layers: 4,
                width: 128,
                layout: Layout::Unrolled,
            },
            weights: WeightBinding::Storage,
            bricks: None,
        })
        .collect()
}

/// Domain networks of every depth and width, in both layouts.
pub fn domain_networks() -> Vec<ShaderShape> {
    let mut shapes = Vec::new();
    for hidden_layers in 1..=4 {
        for width in [4, 16, 32, 64, 128] {
            for layout in [Layout::Unrolled, Layout::Looped] {
                let domain = DomainShape::Net {
                    hidden_layers,
                    width,
                    layout,
                };
                for value in [ValueShape::Tangle, value_net(10, 8, 1, Layout::Unrolled)] {
                    shapes.extend(both_bindings(value, domain.clone()));
                }
            }
        }
    }
    shapes
}

/// Every analytic field over every SDF tree of two leaves, and a deeper tree.
pub fn analytic_fields_and_trees() -> Vec<ShaderShape> {
    let leaves = [SdfShape::Sphere, SdfShape::Box, SdfShape::Torus];
    let mut trees: Vec<SdfShape> = leaves.to_vec();
    // The cylinder along each axis (each is its own swizzle), and one cut by another: its
    // emitter in a tree, without a fifth leaf in every pair (NVRTC's time).
    trees.extend((0..3).map(SdfShape::Cylinder));
    trees.push(SdfShape::Difference(
        Box::new(SdfShape::Cylinder(0)),
        Box::new(SdfShape::Cylinder(2)),
    ));
    // The oriented box and cylinder likewise: each alone, the box cut from a sphere, and the
    // two together.
    trees.push(SdfShape::OrientedBox);
    trees.push(SdfShape::OrientedCylinder);
    trees.push(SdfShape::Difference(
        Box::new(SdfShape::Sphere),
        Box::new(SdfShape::OrientedBox),
    ));
    trees.push(SdfShape::Intersection(
        Box::new(SdfShape::OrientedCylinder),
        Box::new(SdfShape::OrientedBox),
    ));
    for a in &leaves {
        for b in &leaves {
            let (a, b) = (Box::new(a.clone()), Box::new(b.clone()));
            trees.push(SdfShape::Union(a.clone(), b.clone()));
            trees.push(SdfShape::Intersection(a.clone(), b.clone()));
            trees.push(SdfShape::Difference(a, b));
        }
    }
    // A deeper tree: (sphere \ (box ∪ torus)) ∩ box.
    trees.push(SdfShape::every_operator());
    let mut shapes = Vec::new();
    for value in ValueShape::ANALYTIC {
        for tree in &trees {
            shapes.extend(both_bindings(
                value.clone(),
                DomainShape::Analytic(tree.clone()),
            ));
        }
    }
    shapes
}

/// A thin shell around (0, 0.2, 0) united with a torus: an SDF tree of three leaves.
pub fn shell_and_torus() -> AnalyticSdf {
    AnalyticSdf::shell([0.0, 0.2, 0.0], 1.0, 0.1).union(AnalyticSdf::Torus {
        centre: [0.0; 3],
        major: 0.7,
        minor: 0.2,
    })
}

/// A Gaussian bump (σ = 0.3) at the centre of [`shell_and_torus`], iso 0.5, a 9³ lattice.
pub fn gaussian_in_the_shell() -> Scene {
    Scene::analytic(
        AnalyticValue::Gaussian {
            centre: [0.0; 3],
            sigma: 0.3,
            amplitude: 1.0,
        },
        shell_and_torus(),
        0.5,
        9,
    )
    .expect("a valid scene")
}

/// The tangle's scene with a zero value network (SIREN, ω0 = 30) of this shape for its field.
pub fn zero_value_net_scene(fourier: u32, width: usize, blocks: usize) -> Scene {
    let mut scene = Scene::tangle();
    scene.value = ValueField::Net(ValueNet::zeros(ValueNetSpec {
        fourier,
        width,
        blocks,
        omega0: 30.0,
    }));
    scene
}

/// `scene` with a zero domain network of `hidden_layers` ReLU layers of `width` for its domain.
pub fn with_zero_domain_net(mut scene: Scene, hidden_layers: usize, width: usize) -> Scene {
    scene.domain = DomainSdf::Net(DomainNet::zeros(DomainNetSpec {
        hidden_layers,
        width,
    }));
    scene
}

/// Real scenes: the tangle, a constant in the cube, radial and Gaussian fields in a shell and a
/// torus, and a scene of two networks.
pub fn real_scenes() -> Vec<Scene> {
    vec![
        Scene::tangle(),
        Scene::tangle().with_analytic_bricks(8).expect("bricks"),
        Scene::analytic(
            AnalyticValue::Constant { value: 2.0 },
            AnalyticSdf::unit_cube(),
            2.0,
            5,
        )
        .expect("a valid scene"),
        Scene::analytic(
            AnalyticValue::Radial {
                centre: [0.1, 0.0, 0.0],
            },
            shell_and_torus(),
            0.5,
            9,
        )
        .expect("a valid scene"),
        gaussian_in_the_shell(),
        with_zero_domain_net(zero_value_net_scene(10, 24, 3), 3, 20),
    ]
}

/// The shapes of [`real_scenes`] under every layout.
pub fn real_scene_shapes() -> Vec<ShaderShape> {
    let mut shapes = Vec::new();
    for scene in &real_scenes() {
        for layout in [NetLayout::Auto, NetLayout::Unrolled, NetLayout::Looped] {
            shapes.push(ShaderShape::of(scene, layout));
        }
    }
    shapes
}
