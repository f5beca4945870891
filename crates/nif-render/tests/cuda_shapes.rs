//! Every CUDA translation unit the generator can produce compiles with NVRTC to PTX for sm_80
//! (A100) and sm_90 (H100), as naga validates every WGSL module (`shader_shapes.rs`, the same
//! corpus: `shapes/mod.rs`), so a CUDA error is a test failure and never a run-time surprise.
//!
//! The corpus is compiled as the CUDA backend writes it: an unrolled network above
//! [`CUDA_UNROLL_MAX_MACS`] is looped, because NVRTC takes minutes over such straight-line code
//! (see the constant) and the backend never asks it to; every emitter still appears unrolled in
//! the smaller shapes. PTX only (`compute_80`, `compute_90`, as the backend compiles at run time),
//! so ptxas does not run. The whole corpus is compiled for `compute_90` (the H100's), and the
//! shapes of real scenes for `compute_80` too: the generated source has no architecture-dependent
//! code (no `__CUDA_ARCH__`, no intrinsic newer than sm_80; `the_source_is_the_same_for_every_arch`
//! holds the generator to it), so a second architecture over the whole corpus ran the same front
//! end and optimiser again, half of this file's time (BENCHMARKS.md, "The test suite and CI").
//! Needs NVRTC and no GPU (`pip install nvidia-cuda-nvrtc-cu12`; `.ci/run` installs it): without
//! it every test prints a loud SKIP, and with `NIF_REQUIRE_NVRTC=1` it fails instead.

mod shapes;

use std::io::Write as _;
use std::sync::Mutex;
use std::time::Instant;

use nif_core::nets::{DomainNetSpec, ValueNetSpec};
use nif_render::cuda::{CUDA_UNROLL_MAX_MACS, Nvrtc};
use nif_render::gpu::codegen::{DomainShape, Layout, ShaderShape, ValueShape};

/// The architecture the whole corpus is compiled for: PTX for sm_90 (H100).
const CORPUS_ARCHS: &[&str] = &["compute_90"];

/// The architectures the shapes of real scenes are compiled for: PTX for sm_80 (A100) and sm_90.
const EVERY_ARCH: &[&str] = &["compute_80", "compute_90"];

/// `shape` as the CUDA backend writes it: networks above [`CUDA_UNROLL_MAX_MACS`] looped.
fn as_cuda_writes_it(mut shape: ShaderShape) -> ShaderShape {
    if let ValueShape::Net {
        fourier,
        width,
        blocks,
        layout,
    } = &mut shape.value
    {
        let spec = ValueNetSpec {
            fourier: *fourier,
            width: *width,
            blocks: *blocks,
            omega0: 30.0,
        };
        if spec.macs() > CUDA_UNROLL_MAX_MACS {
            *layout = Layout::Looped;
        }
    }
    if let DomainShape::Net {
        hidden_layers,
        width,
        layout,
    } = &mut shape.domain
    {
        let spec = DomainNetSpec {
            hidden_layers: *hidden_layers,
            width: *width,
        };
        if spec.macs() > CUDA_UNROLL_MAX_MACS {
            *layout = Layout::Looped;
        }
    }
    shape
}

/// NVRTC, or `None` after a loud SKIP (a failure under `NIF_REQUIRE_NVRTC=1`).
fn nvrtc() -> Option<&'static Nvrtc> {
    match Nvrtc::load() {
        Ok(n) => Some(n),
        Err(e) => {
            if std::env::var("NIF_REQUIRE_NVRTC").is_ok_and(|v| v == "1") {
                panic!("NIF_REQUIRE_NVRTC=1 but NVRTC does not load: {e}");
            }
            // Straight to stderr, not `eprintln!`: libtest hides what a passing test prints that
            // way, and a skip must show.
            let _ = writeln!(
                std::io::stderr(),
                "\n*** SKIP: {e}; the CUDA shapes were not compiled ***\n"
            );
            None
        }
    }
}

/// Shapes per NVRTC program: each program costs NVRTC a second or so before any code of its own
/// (its built-in headers), so shapes are compiled together, each translation unit in a namespace
/// of its own with its kernels renamed (`march_K`, `upscale_min_pool_K`).
const BATCH: usize = 24;

/// One program of `shapes`, the `k`-th in `namespace shape_k` (which sees the built-in scalar
/// `min` and `max` beside its own `float3` overloads, as the global namespace does).
fn batch_source(shapes: &[ShaderShape]) -> String {
    let mut src = String::new();
    for (k, shape) in shapes.iter().enumerate() {
        src.push_str(&format!(
            "#define march march_{k}\n#define upscale_min_pool upscale_min_pool_{k}\n\
             namespace shape_{k} {{\nusing ::max;\nusing ::min;\n{}\n}}\n#undef march\n#undef upscale_min_pool\n",
            shape.march_cuda()
        ));
    }
    src
}

/// Compiles `shapes` for `arch` as one program; on an error, each shape alone, so the failure
/// names the shape that does not compile, with NVRTC's log. Returns the PTX's length.
fn compile_batch(nvrtc: &Nvrtc, shapes: &[ShaderShape], arch: &str) -> Result<usize, String> {
    match nvrtc.compile_ptx(&batch_source(shapes), arch, "a batch of shapes") {
        Ok(ptx) => {
            for (k, shape) in shapes.iter().enumerate() {
                for kernel in ["march", "upscale_min_pool"] {
                    if !ptx.contains(&format!(".entry {kernel}_{k}(")) {
                        return Err(format!("{shape}: no {kernel} kernel"));
                    }
                }
            }
            Ok(ptx.len())
        }
        Err(batch) => Err(shapes
            .iter()
            .filter_map(|s| {
                nvrtc
                    .compile_ptx(&s.march_cuda(), arch, &s.to_string())
                    .err()
            })
            .map(|e| format!("{arch}: {e}"))
            .collect::<Vec<_>>()
            .join("\n\n"))
        .map_err(|e| if e.is_empty() { batch.to_string() } else { e }),
    }
}

/// Compiles every shape for each of `archs` on all cores; fails naming each shape that does not
/// compile, with NVRTC's log.
fn compile_all(what: &str, shapes: Vec<ShaderShape>, archs: &[&'static str]) {
    let Some(nvrtc) = nvrtc() else {
        return;
    };
    // Shapes the CUDA backend writes as the same translation unit (an unrolled network it loops
    // is the looped shape again; a binding CUDA does not distinguish) are compiled once.
    let mut sources = std::collections::HashSet::new();
    let shapes: Vec<ShaderShape> = shapes
        .into_iter()
        .map(as_cuda_writes_it)
        .filter(|s| sources.insert(s.march_cuda()))
        .collect();
    let t = Instant::now();
    let jobs: Vec<(&[ShaderShape], &str)> = shapes
        .chunks(BATCH)
        .flat_map(|c| archs.iter().map(move |a| (c, *a)))
        .collect();
    let next = Mutex::new(0usize);
    let failures = Mutex::new(Vec::new());
    let bytes = Mutex::new(0usize);
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                loop {
                    let k = {
                        let mut n = next.lock().unwrap_or_else(|e| e.into_inner());
                        *n += 1;
                        *n - 1
                    };
                    let Some((batch, arch)) = jobs.get(k) else {
                        break;
                    };
                    match compile_batch(nvrtc, batch, arch) {
                        Ok(n) => *bytes.lock().unwrap_or_else(|e| e.into_inner()) += n,
                        Err(e) => failures.lock().unwrap_or_else(|e| e.into_inner()).push(e),
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap_or_default();
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    eprintln!(
        "{what}: {} shapes × {} archs compiled with NVRTC {:?} ({}) in {:.1} s, {} MB of PTX",
        shapes.len(),
        archs.len(),
        nvrtc.version(),
        nvrtc.path(),
        t.elapsed().as_secs_f64(),
        bytes.into_inner().unwrap_or_default() / 1_000_000
    );
}

#[test]
fn value_networks_of_every_width_depth_and_encoding() {
    compile_all("value networks", shapes::value_networks(), CORPUS_ARCHS);
}

#[test]
fn the_largest_unrolled_networks() {
    compile_all("largest unrolled", shapes::largest_unrolled(), CORPUS_ARCHS);
}

#[test]
fn domain_networks_of_every_depth() {
    compile_all("domain networks", shapes::domain_networks(), CORPUS_ARCHS);
}

#[test]
fn analytic_fields_and_sdf_trees() {
    compile_all(
        "analytic",
        shapes::analytic_fields_and_trees(),
        CORPUS_ARCHS,
    );
}

#[test]
fn shapes_of_real_scenes() {
    compile_all("real scenes", shapes::real_scene_shapes(), EVERY_ARCH);
}

/// A source that does not compile is an error naming the shape, with NVRTC's log, never a panic.
#[test]
fn a_broken_kernel_names_its_shape() {
    let Some(nvrtc) = nvrtc() else {
        return;
    };
    let err = nvrtc
        .compile_ptx("__device__ float f( {", "compute_90", "value net (width 7)")
        .expect_err("does not compile")
        .to_string();
    assert!(
        err.contains("value net (width 7)") && err.contains("error"),
        "{err}"
    );
    assert!(nvrtc.archs().contains(&80) && nvrtc.archs().contains(&90));
}

/// What lets the corpus be compiled for one architecture ([`CORPUS_ARCHS`]): no generated
/// translation unit asks which architecture it is built for or uses what only some have (inline
/// PTX, warp reductions of sm_80, clusters of sm_90, `__nanosleep`), so every architecture's
/// compile sees the same source through the same front end. A generator change that adds one
/// fails here and must compile the corpus for [`EVERY_ARCH`] again.
#[test]
fn the_source_is_the_same_for_every_arch() {
    const ARCH_DEPENDENT: [&str; 7] = [
        "__CUDA_ARCH__",
        "asm(",
        "asm volatile",
        "__reduce_",
        "cluster",
        "__nanosleep",
        "cp.async",
    ];
    let corpus = [
        shapes::value_networks(),
        shapes::largest_unrolled(),
        shapes::domain_networks(),
        shapes::analytic_fields_and_trees(),
        shapes::real_scene_shapes(),
    ];
    let mut seen = 0;
    for shape in corpus.into_iter().flatten().map(as_cuda_writes_it) {
        let src = shape.march_cuda();
        for token in ARCH_DEPENDENT {
            assert!(
                !src.contains(token),
                "{shape}: the CUDA source holds {token:?}; compile the corpus for EVERY_ARCH"
            );
        }
        seen += 1;
    }
    assert!(seen > 600, "the corpus shrank to {seen} shapes");
}
