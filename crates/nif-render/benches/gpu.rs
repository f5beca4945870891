//! GPU vs CPU measurements, side by side in one run (`harness = false`):
//!
//! ```text
//! cargo bench --profile ci -p nif-render --bench gpu -- tangle [cameras]  # tangle, 256² and 800², combined
//! cargo bench --profile ci -p nif-render --bench gpu -- tangle-modes [n]  # tangle, 256², every mode
//! cargo bench --profile ci -p nif-render --bench gpu -- net700 [cameras]  # 703-param value net in the cube
//! cargo bench --profile ci -p nif-render --bench gpu -- layouts           # unrolled vs looped, by width
//! cargo bench --profile ci -p nif-render --bench gpu -- mlp               # the network alone, 9 ways
//! cargo bench --profile ci -p nif-render --bench gpu -- peak              # the FMA peak kernel
//! cargo bench --profile ci -p nif-render --bench gpu -- scenes [cameras]  # .nif files, baked or not
//! cargo bench --profile ci -p nif-render --bench gpu -- quick | repeat    # small frames; steadiness
//! ```
//!
//! Every GPU time waits for the device (the frame is read back before the clock stops). On
//! lavapipe the first frames after a kernel is first built also compete with Mesa's disk-cache
//! writer thread; run a benchmark twice and quote the second run.

use std::time::Instant;

use nif_core::nets::ValueNetSpec;
use nif_core::{Camera, Scene};
use nif_render::bench::{BenchReport, bench};
use nif_render::cpu::CpuRenderer;
use nif_render::gpu::codegen::NetLayout;
use nif_render::gpu::{WgpuOptions, WgpuRenderer};
use nif_render::{MarchMode, RenderSettings, Renderer};

fn print(report: &BenchReport) {
    for m in &report.modes {
        println!(
            "{:>5} {:>4}×{:<4} {:>8}  {:>7.2} q/px  {:>6.1} % saved  {:>8.3} s median  {:>7.2} Mq/s  {:>6.2} GFLOP/s  [{}]",
            report.backend,
            report.width,
            report.height,
            m.mode.name(),
            m.queries_per_pixel,
            100.0 * m.reduction_vs_baseline,
            m.median_frame_seconds,
            m.queries_per_second / 1e6,
            m.gflops,
            report.device
        );
    }
}

fn cube_net_scene(spec: ValueNetSpec, seed: u64) -> Scene {
    nif_render::gpu::cube_net_scene(spec, seed).expect("value net")
}

/// A wgpu renderer whose networks take `net_layout`.
fn gpu_with_layout(net_layout: NetLayout) -> WgpuRenderer {
    WgpuRenderer::with_options(WgpuOptions {
        net_layout,
        ..Default::default()
    })
    .expect("a wgpu adapter")
}

fn side_by_side(scene: &Scene, sizes: &[u32], n_cams: usize, modes: &[MarchMode]) {
    let mut gpu = WgpuRenderer::new().expect("a wgpu adapter");
    let mut cpu = CpuRenderer::new();
    for &size in sizes {
        let cams = Camera::fibonacci(n_cams, 3.0, size, size);
        let settings = RenderSettings::default();
        let g = bench(&mut gpu, scene, &cams, modes, &settings).expect("gpu bench");
        let c = bench(&mut cpu, scene, &cams, modes, &settings).expect("cpu bench");
        print(&g);
        print(&c);
        for (a, b) in g.modes.iter().zip(&c.modes) {
            println!(
                "      {}² {:>8}: wgpu/cpu frame time ×{:.2}",
                size,
                a.mode.name(),
                a.median_frame_seconds / b.median_frame_seconds
            );
        }
    }
}

/// The paper's 703-parameter value net (no encoding, width 6, 8 blocks) in the analytic cube at
/// 256², both layouts on the GPU and the CPU, side by side.
fn net700(n_cams: usize) {
    let scene = cube_net_scene(
        ValueNetSpec {
            fourier: 0,
            width: 6,
            blocks: 8,
            omega0: 30.0,
        },
        7,
    );
    let cams = Camera::fibonacci(n_cams, 3.0, 256, 256);
    let modes = [MarchMode::Baseline, MarchMode::Combined];
    let settings = RenderSettings::default();
    for layout in [NetLayout::Unrolled, NetLayout::Looped] {
        let mut gpu = gpu_with_layout(layout);
        let t = Instant::now();
        gpu.render(&scene, &cams[0], &RenderSettings::mode(MarchMode::Combined))
            .expect("first frame");
        println!(
            "wgpu {layout:?}: first frame (with the kernel build) {:.2} s",
            t.elapsed().as_secs_f64()
        );
        print(&bench(&mut gpu, &scene, &cams, &modes, &settings).expect("gpu bench"));
    }
    print(&bench(&mut CpuRenderer::new(), &scene, &cams, &modes, &settings).expect("cpu bench"));
}

/// Unrolled vs looped value nets by width, in the renderer: the first frame (which on lavapipe
/// includes compiling the kernel) and a steady one.
fn layouts() {
    let size = 96;
    let cam = Camera::orbit(30.0, 20.0, 3.0, size, size);
    let settings = RenderSettings::mode(MarchMode::Combined);
    let widths: Vec<usize> = std::env::var("NIF_BENCH_WIDTHS")
        .ok()
        .map(|s| s.split(',').filter_map(|w| w.parse().ok()).collect())
        .unwrap_or_else(|| vec![6, 8, 12, 16, 24]);
    for width in widths {
        let blocks = 2;
        let scene = cube_net_scene(
            ValueNetSpec {
                fourier: 0,
                width,
                blocks,
                omega0: 30.0,
            },
            5,
        );
        for layout in [NetLayout::Unrolled, NetLayout::Looped] {
            let mut gpu = gpu_with_layout(layout);
            let t = Instant::now();
            let f = gpu.render(&scene, &cam, &settings).expect("frame");
            let first = t.elapsed().as_secs_f64();
            let mut times = Vec::new();
            for _ in 0..3 {
                let t = Instant::now();
                let f2 = gpu.render(&scene, &cam, &settings).expect("frame");
                times.push(t.elapsed().as_secs_f64());
                assert_eq!(f.steps, f2.steps);
            }
            times.sort_by(f64::total_cmp);
            let frame = times[1];
            let vq = f.stats.value_queries as f64;
            println!(
                "width {width:>3}, {blocks} blocks, {layout:?}: first frame {first:>7.2} s, steady {frame:>7.3} s, \
                 {:>6.2} M value q/s, {:>6.2} GFLOP/s",
                vq / frame / 1e6,
                vq * scene.flops_per_query().0 as f64 / frame / 1e9
            );
        }
    }
}

/// The same frames again and again: how steady are the times?
fn repeat() {
    let scene = cube_net_scene(
        ValueNetSpec {
            fourier: 0,
            width: 16,
            blocks: 2,
            omega0: 30.0,
        },
        11,
    );
    let size: u32 = std::env::var("NIF_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(128);
    let cam = Camera::orbit(-120.0, -35.0, 2.6, size, size);
    let mut gpu = WgpuRenderer::new().expect("a wgpu adapter");
    let mut cpu = CpuRenderer::new();
    let tangle = std::env::var("NIF_BENCH_TANGLE").is_ok();
    let scene = if tangle { Scene::tangle() } else { scene };
    let cams = [cam, Camera::orbit(30.0, 20.0, 3.0, size, size)];
    for round in 0..4 {
        let cam = cams[round % 2];
        for mode in [
            MarchMode::Adaptive,
            MarchMode::Baseline,
            MarchMode::Baseline,
            MarchMode::Adaptive,
            MarchMode::Combined,
        ] {
            let s = RenderSettings::mode(mode);
            let t = Instant::now();
            let g = gpu.render(&scene, &cam, &s).expect("gpu");
            let tg = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let c = cpu.render(&scene, &cam, &s).expect("cpu");
            let tc = t.elapsed().as_secs_f64();
            println!(
                "round {round} {:>8}: gpu {tg:.3} s, cpu {tc:.3} s, {} / {} queries",
                mode.name(),
                g.stats.sdf_queries + g.stats.value_queries,
                c.stats.sdf_queries + c.stats.value_queries
            );
        }
    }
}

/// The value network alone, outside the march loop: evaluations per second of a kernel that
/// evaluates it once per invocation (`straight`, what a wavefront's dense MLP stage would run),
/// in a loop of per-lane varying trip count (`divergent`, one ray per invocation as the march
/// kernel had it before step 7), or in a loop that refills its lanes from a counter
/// (`pooled`, the march kernel's persistent lanes), with weights from a uniform buffer or baked
/// into the code. `NIF_BENCH_WIDTHS` (default 8,16,28), L = 10, 2 residual blocks.
fn mlp() {
    use nif_render::gpu::codegen::{
        self, DomainShape, Layout, SdfShape, ShaderShape, ValueShape, WeightBinding,
    };
    use wgpu::util::DeviceExt;
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter =
        pollster::block_on(instance.request_adapter(&Default::default())).expect("adapter");
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        required_limits: adapter.limits(),
        ..Default::default()
    }))
    .expect("device");
    let n: u32 = 1 << 16;
    let widths: Vec<usize> = std::env::var("NIF_BENCH_WIDTHS")
        .ok()
        .map(|s| s.split(',').filter_map(|w| w.parse().ok()).collect())
        .unwrap_or_else(|| vec![8, 16, 28]);
    // Trip counts: `divergent` 1 + (i·7) mod 8 per invocation (mean 4.5); `pooled` the same
    // evaluations, handed out from a counter over the whole dispatch.
    let trip = "1u + (i * 7u) % 8u";
    for width in widths {
        let spec = ValueNetSpec {
            fourier: 10,
            width,
            blocks: 2,
            omega0: 30.0,
        };
        let flops = 2.0 * spec.parameters() as f64;
        for (layout, baked) in [
            (Layout::Unrolled, false),
            (Layout::Unrolled, true),
            (Layout::Looped, false),
        ] {
            let shape = ShaderShape {
                value: ValueShape::Net {
                    fourier: spec.fourier,
                    width,
                    blocks: spec.blocks,
                    layout,
                },
                domain: DomainShape::Analytic(SdfShape::Box),
                weights: WeightBinding::Uniform,
                bricks: None,
            };
            let mut params = vec![0.0f32; shape.param_count()];
            for (k, p) in params.iter_mut().enumerate() {
                *p = ((k * 37 % 101) as f32 / 101.0 - 0.5) * 0.3;
            }
            let scene = shape.scene_wgsl_with(baked.then_some(params.as_slice()));
            for kind in ["straight", "divergent", "pooled"] {
                let body = match kind {
                    "straight" => "let v = scene_value(p);".to_string(),
                    "divergent" => format!(
                        "var v = 0.0;\n    for (var k = 0u; k < {trip}; k++) {{\n        \
                         v += scene_value(p + vec3<f32>(f32(k) * 0.01));\n    }}"
                    ),
                    _ => format!(
                        "var v = 0.0;\n    var j = atomicAdd(&pool[0], 1u);\n    var k = 0u;\n    \
                         loop {{\n        if j >= {n}u {{ break; }}\n        let i = j;\n        \
                         if k >= {trip} {{ j = atomicAdd(&pool[0], 1u); k = 0u; }} else {{\n            \
                         v += scene_value(p + vec3<f32>(f32(k) * 0.01));\n            k += 1u;\n        }}\n    }}"
                    ),
                };
                // The store is guarded: stored unconditionally, LLVM scalarises the network on
                // lavapipe (see shaders/peak.wgsl).
                let src = format!(
                    "{}\n{}\n{scene}\n@compute @workgroup_size(64)\nfn bench(@builtin(global_invocation_id) gid: vec3<u32>) {{\n    \
                     let i = gid.x;\n    let p = vec3<f32>(f32(i % 97u), f32(i % 89u), f32(i % 83u)) * 0.01 - 0.4;\n    {body}\n    \
                     if v != 1.2345 {{ records[gid.x] = vec4<u32>(bitcast<u32>(v)); }}\n}}\n",
                    codegen::COMMON_WGSL,
                    codegen::SINE_WGSL,
                );
                let t = Instant::now();
                let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: None,
                    source: wgpu::ShaderSource::Wgsl(src.into()),
                });
                let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: None,
                    layout: None,
                    module: &module,
                    entry_point: Some("bench"),
                    compilation_options: Default::default(),
                    cache: None,
                });
                let mut padded = params.clone();
                padded.resize(params.len().next_multiple_of(4), 0.0);
                let wbuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: None,
                    contents: bytemuck::cast_slice(&padded),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let out = device.create_buffer(&wgpu::BufferDescriptor {
                    label: None,
                    size: u64::from(n) * 16,
                    usage: wgpu::BufferUsages::STORAGE,
                    mapped_at_creation: false,
                });
                let pool = device.create_buffer(&wgpu::BufferDescriptor {
                    label: None,
                    size: 16,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let layout0 = pipeline.get_bind_group_layout(0);
                // Baked, the kernel still reads ω0 and the normalisation from the buffer.
                let mut entries = vec![
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wbuf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: out.as_entire_binding(),
                    },
                ];
                if kind == "pooled" {
                    entries.push(wgpu::BindGroupEntry {
                        binding: 4,
                        resource: pool.as_entire_binding(),
                    });
                }
                let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: None,
                    layout: &layout0,
                    entries: &entries,
                });
                // A pooled dispatch needs only enough invocations to fill the device.
                let groups = if kind == "pooled" { 64 } else { n / 64 };
                let run = |reps: u32| {
                    let mut enc = device.create_command_encoder(&Default::default());
                    for _ in 0..reps {
                        enc.clear_buffer(&pool, 0, None);
                        let mut pass = enc.begin_compute_pass(&Default::default());
                        pass.set_pipeline(&pipeline);
                        pass.set_bind_group(0, &bg, &[]);
                        pass.dispatch_workgroups(groups, 1, 1);
                    }
                    queue.submit([enc.finish()]);
                    device
                        .poll(wgpu::PollType::wait_indefinitely())
                        .expect("poll");
                };
                run(1);
                let first = t.elapsed().as_secs_f64();
                let mut times: Vec<(f64, f64)> = (0..3)
                    .map(|_| {
                        let (wall, cpu) = timed(|| run(2));
                        (wall / 2.0, cpu / 2.0)
                    })
                    .collect();
                times.sort_by(|a, b| a.0.total_cmp(&b.0));
                let (wall, cpu) = times[1];
                let evals = f64::from(n) * if kind == "straight" { 1.0 } else { 4.5 };
                let how = match (layout, baked) {
                    (Layout::Looped, _) => "looped, uniform",
                    (_, false) => "unrolled, uniform",
                    (_, true) => "unrolled, baked",
                };
                println!(
                    "width {width:>3} ({:>5} params) {how:<17} {kind:>9}: build + first {first:>6.2} s, \
                     {:>6.2} M evals/s, {:>6.2} GFLOP/s (per CPU-second × {THREADS_NOTE}: {:>6.2})",
                    spec.parameters(),
                    evals / wall / 1e6,
                    evals * flops / wall / 1e9,
                    evals * flops / cpu.max(1e-9) / 1e9 * threads()
                );
            }
        }
    }
}

/// What the CPU-time rates are scaled by.
const THREADS_NOTE: &str = "threads";

/// The host's hardware threads (lavapipe runs one worker per thread).
fn threads() -> f64 {
    std::thread::available_parallelism().map_or(1.0, |n| n.get() as f64)
}

/// This process's CPU seconds (user + system) from `/proc/self/stat`; 0 where there is none.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else {
        return 0.0;
    };
    let f: Vec<f64> = rest
        .split(' ')
        .skip(11)
        .take(2)
        .filter_map(|x| x.parse().ok())
        .collect();
    f.iter().sum::<f64>() / 100.0
}

/// Wall-clock and CPU seconds of `f`. On a shared machine the CPU seconds of a software adapter
/// (lavapipe runs in this process) are what the work cost; `× threads` of them is the rate an
/// idle machine would show.
fn timed(mut f: impl FnMut()) -> (f64, f64) {
    let (t, c) = (Instant::now(), cpu_seconds());
    f();
    (t.elapsed().as_secs_f64(), cpu_seconds() - c)
}

/// Scenes in the renderer, `combined`, `n_cams` cameras at `NIF_BENCH_SIZE`² (256): the first
/// frame (with the kernel build; Mesa's shader cache may serve it, `MESA_SHADER_CACHE_DISABLE`
/// stops that), then the frames' rates by wall clock and by CPU time, with the weights baked in
/// and read from a buffer (`NIF_BENCH_BAKE`, default `1,0`). `NIF_BENCH_SCENES`: `.nif` files or
/// `tangle`, comma-separated (default `tangle`).
fn scenes(n_cams: usize) {
    let list = std::env::var("NIF_BENCH_SCENES").unwrap_or_else(|_| "tangle".into());
    let size: u32 = std::env::var("NIF_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let bakes: Vec<bool> = std::env::var("NIF_BENCH_BAKE")
        .unwrap_or_else(|_| "1,0".into())
        .split(',')
        .map(|b| b == "1")
        .collect();
    let cams = Camera::fibonacci(n_cams, 3.0, size, size);
    let settings = RenderSettings::mode(MarchMode::Combined);
    for path in list.split(',') {
        let scene = if path == "tangle" {
            Scene::tangle()
        } else {
            nif_core::weights::NifFile::read(std::path::Path::new(path))
                .expect("a .nif file")
                .scene
        };
        let name = std::path::Path::new(path)
            .file_stem()
            .map_or(path.into(), |s| s.to_string_lossy().into_owned());
        let (vf, sf) = scene.flops_per_query();
        for &bake in &bakes {
            let mut gpu = WgpuRenderer::with_options(WgpuOptions {
                bake_weights: Some(bake),
                ..Default::default()
            })
            .expect("a wgpu adapter");
            let (first, _) = timed(|| {
                gpu.render(&scene, &cams[0], &settings)
                    .expect("first frame");
            });
            let (mut flops, mut wall, mut cpu) = (0.0, 0.0, 0.0);
            for cam in &cams {
                let mut stats = None;
                let (w, c) = timed(|| {
                    stats = Some(gpu.render(&scene, cam, &settings).expect("frame").stats);
                });
                let st = stats.expect("a frame");
                flops += st.value_queries as f64 * vf as f64 + st.sdf_queries as f64 * sf as f64;
                (wall, cpu) = (wall + w, cpu + c);
            }
            println!(
                "{name:>14} {size}² weights {}: first frame {first:>6.2} s, {n_cams} frames \
                 {wall:>6.2} s wall ({:>7.1} ms each), {:>6.2} GFLOP/s, per CPU-second × {THREADS_NOTE}: \
                 {:>6.2} [{}]",
                if bake { "baked " } else { "buffer" },
                1e3 * wall / n_cams as f64,
                flops / wall / 1e9,
                flops / cpu.max(1e-9) / 1e9 * threads(),
                gpu.device()
            );
        }
    }
}

/// The device's measured FMA peak (`Renderer::peak_gflops`), three renderers in a row.
fn peak() {
    for _ in 0..3 {
        let mut gpu = WgpuRenderer::new().expect("a wgpu adapter");
        let t = Instant::now();
        let p = gpu.peak_gflops();
        println!(
            "wgpu peak: {} GFLOP/s in {:.2} s [{}]",
            p.map_or("unmeasured".into(), |p| format!("{p:.1}")),
            t.elapsed().as_secs_f64(),
            gpu.device()
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let what = args.first().map_or("tangle", String::as_str);
    let n_cams = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    match what {
        "tangle" => side_by_side(
            &Scene::tangle(),
            &[256, 800],
            n_cams,
            &[MarchMode::Combined],
        ),
        "tangle-modes" => side_by_side(&Scene::tangle(), &[256], n_cams, &MarchMode::ALL),
        "net700" => net700(n_cams),
        "layouts" => layouts(),
        "repeat" => repeat(),
        "mlp" => mlp(),
        "peak" => peak(),
        "scenes" => scenes(n_cams),
        "quick" => side_by_side(&Scene::tangle(), &[64, 128], 1, &MarchMode::ALL),
        other => eprintln!(
            "unknown benchmark {other:?}: tangle, tangle-modes, net700, layouts, mlp, peak, scenes, quick, repeat"
        ),
    }
}
