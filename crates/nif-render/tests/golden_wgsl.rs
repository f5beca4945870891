//! Golden generated WGSL, as naga keeps the expected output of its test shaders in `tests/out/`:
//! the generated scene part of the march module ([`ShaderShape::scene_wgsl`]) for a few shapes is
//! committed under `tests/out/`, and this test regenerates it and compares byte for byte, so any
//! change to the generator shows up as a reviewed diff of those files. They are named
//! `NAME.wgsl.golden` / `NAME.cu.golden` (as insta names its `.snap` files): they are expected
//! output, data compared byte for byte, not source — tools that look for repeated code pass
//! over them, since a generator's outputs repeat each other by design.
//!
//! On a difference the test fails naming the first differing line and writes the new text next to
//! the golden file as `NAME.actual.wgsl`. After a deliberate change, rewrite the golden files with
//! `NIF_BLESS=1 cargo test -p nif-render --test golden_wgsl` and commit them. A missing golden file
//! is a failure, never silently written.
//!
//! Only `scene_wgsl` is compared: `march_wgsl` adds the static shaders of `shaders/`, which change
//! by hand and are validated by `shader_shapes.rs`. One case has its weights baked in
//! (`scene_wgsl_with`), from seeded networks. Two shapes also have golden CUDA (`NAME.cu.golden`,
//! [`ShaderShape::scene_cuda`]), the same emitters in the other dialect.

mod shapes;

use std::path::{Path, PathBuf};

use nif_core::{DomainNet, DomainSdf, Scene, ValueField, ValueNet};
use nif_render::gpu::codegen::{self, NetLayout, ShaderShape, WeightBinding};

/// A value network L = 2, width 5, one residual block, over a domain network of two ReLU layers of
/// width 4: every kind of layer, small enough to read.
fn small_net_scene() -> Scene {
    shapes::with_zero_domain_net(shapes::zero_value_net_scene(2, 5, 1), 2, 4)
}

/// [`small_net_scene`]'s shapes with seeded weights, for the baked case.
fn small_seeded_scene() -> Scene {
    let mut scene = small_net_scene();
    let (ValueField::Net(v), DomainSdf::Net(d)) = (&scene.value, &scene.domain) else {
        unreachable!("small_net_scene has two networks")
    };
    let (vs, ds) = (v.spec, d.spec);
    scene.value = ValueField::Net(ValueNet::init(vs, 7).expect("a value net"));
    scene.domain = DomainSdf::Net(DomainNet::init(ds, 8).expect("a domain net"));
    scene
}

/// The golden shapes, by file name, and the numbers baked into them (if any).
fn cases() -> Vec<(&'static str, ShaderShape, Option<Vec<f32>>)> {
    let nets = small_net_scene();
    let gaussian = shapes::gaussian_in_the_shell();
    let seeded = small_seeded_scene();
    let baked = ShaderShape::of(&seeded, NetLayout::Unrolled);
    let numbers = baked.params(&seeded).expect("the scene has the shape");
    vec![
        // The paper's tangle in its box: analytic value and SDF, uniform weights.
        (
            "tangle",
            ShaderShape::of(&Scene::tangle(), NetLayout::Auto),
            None,
        ),
        // A Gaussian in (sphere \ sphere) ∪ torus: the SDF tree's operators; with 4³ local
        // Lipschitz bricks, the adaptive step's brick lookup.
        (
            "gaussian_csg",
            ShaderShape::of(
                &gaussian.with_analytic_bricks(4).expect("bricks"),
                NetLayout::Auto,
            ),
            None,
        ),
        // Both networks unrolled, uniform weights.
        (
            "nets_unrolled",
            ShaderShape::of(&nets, NetLayout::Unrolled),
            None,
        ),
        // Both networks looped over a storage buffer.
        (
            "nets_looped_storage",
            ShaderShape {
                weights: WeightBinding::Storage,
                ..ShaderShape::of(&nets, NetLayout::Looped)
            },
            None,
        ),
        // Both networks unrolled with their (seeded) weights baked in: literals where the other
        // cases load, ω0 and the normalisation still loads.
        ("nets_unrolled_baked", baked, Some(numbers)),
    ]
}

fn out_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/out")
}

/// `None` when equal, else a description of the first differing line.
fn first_difference(want: &str, got: &str) -> Option<String> {
    if want == got {
        return None;
    }
    let (mut w, mut g) = (want.lines(), got.lines());
    for line in 1.. {
        match (w.next(), g.next()) {
            (Some(a), Some(b)) if a == b => {}
            (None, None) => {
                return Some("the lines agree; line endings or the final newline differ".into());
            }
            (a, b) => {
                let show =
                    |s: Option<&str>| s.map_or("<end of file>".to_string(), |s| format!("{s:?}"));
                return Some(format!(
                    "first difference at line {line}:\n  golden: {}\n  actual: {}",
                    show(a),
                    show(b)
                ));
            }
        }
    }
    unreachable!("an endless iterator")
}

/// Compares `src` with golden file `name.ext.golden` (or blesses it), pushing a failure that says what
/// differs.
fn check_golden(name: &str, shape: &ShaderShape, ext: &str, src: &str, failures: &mut Vec<String>) {
    let bless = std::env::var_os("NIF_BLESS").is_some_and(|v| v == "1");
    let dir = out_dir();
    let golden = dir.join(format!("{name}.{ext}.golden"));
    let actual = dir.join(format!("{name}.actual.{ext}"));
    if bless {
        std::fs::create_dir_all(&dir).expect("create tests/out");
        std::fs::write(&golden, src).expect("write a golden file");
        let _ = std::fs::remove_file(&actual);
        return;
    }
    let want = match std::fs::read_to_string(&golden) {
        Ok(s) => s,
        Err(e) => {
            std::fs::write(&actual, src).expect("write the actual file");
            failures.push(format!(
                "{name} ({shape}): no golden file {} ({e}); the generated text is in {}. \
                 Review it, then bless with NIF_BLESS=1",
                golden.display(),
                actual.display()
            ));
            return;
        }
    };
    match first_difference(&want, src) {
        None => {
            let _ = std::fs::remove_file(&actual);
        }
        Some(diff) => {
            std::fs::write(&actual, src).expect("write the actual file");
            failures.push(format!(
                "{name} ({shape}) differs from {}; {diff}\n  the generated text is in {} \
                 (bless a deliberate change with NIF_BLESS=1)",
                golden.display(),
                actual.display()
            ));
        }
    }
}

#[test]
fn generated_scene_wgsl_matches_the_golden_files() {
    let mut failures = Vec::new();
    for (name, shape, baked) in cases() {
        let baked = baked.as_deref();
        // What is blessed must be a module wgpu accepts.
        if let Err(e) = codegen::validate_wgsl(&shape.march_wgsl_with(baked), &shape.to_string()) {
            panic!("{e}");
        }
        check_golden(
            name,
            &shape,
            "wgsl",
            &shape.scene_wgsl_with(baked),
            &mut failures,
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// The same for the CUDA dialect ([`ShaderShape::scene_cuda`], `NAME.cu.golden`) of two shapes: the
/// tangle and both networks unrolled (NVRTC compiles them in `cuda_shapes.rs`).
#[test]
fn generated_scene_cuda_matches_the_golden_files() {
    let mut failures = Vec::new();
    for (name, shape, _) in cases() {
        if matches!(name, "tangle" | "nets_unrolled") {
            check_golden(name, &shape, "cu", &shape.scene_cuda(), &mut failures);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn a_difference_names_its_line() {
    assert_eq!(first_difference("a\nb\n", "a\nb\n"), None);
    let d = first_difference("a\nb\nc\n", "a\nx\nc\n").unwrap_or_default();
    assert!(
        d.contains("line 2") && d.contains("\"b\"") && d.contains("\"x\""),
        "{d}"
    );
    let d = first_difference("a\n", "a\nb\n").unwrap_or_default();
    assert!(d.contains("line 2") && d.contains("<end of file>"), "{d}");
    // Only the final newline differs: `lines` cannot see it, the byte comparison does.
    let d = first_difference("a\n", "a").unwrap_or_default();
    assert!(d.contains("final newline"), "{d}");
}
