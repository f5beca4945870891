//! GPU vs CPU measurements, side by side in one run (`harness = false`):
//!
//! ```text
//! cargo bench --profile ci -p nif-render --bench gpu -- tangle [cameras]  # tangle, 256² and 800², combined
//! cargo bench --profile ci -p nif-render --bench gpu -- tangle-modes [n]  # tangle, 256², every mode
//! cargo bench --profile ci -p nif-render --bench gpu -- net700 [cameras]  # 703-param value net in the cube
//! cargo bench --profile ci -p nif-render --bench gpu -- layouts           # unrolled vs looped, by width
//! cargo bench --profile ci -p nif-render --bench gpu -- mlp               # the network alone, 4 ways
//! cargo bench --profile ci -p nif-render --bench gpu -- peak              # the FMA peak kernel
//! cargo bench --profile ci -p nif-render --bench gpu -- quick | repeat    # small frames; steadiness
//! ```
//!
//! Every GPU time waits for the device (the frame is read back before the clock stops). On
//! lavapipe the first frames after a kernel is first built also compete with Mesa's disk-cache
//! writer thread; run a benchmark twice and quote the second run.

use std::time::Instant;

use nif_core::nets::ValueNetSpec;
use nif_core::{AnalyticSdf, Camera, DomainSdf, Normalisation, Scene, ValueField, ValueNet};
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
    let value = ValueNet::init(spec, seed).expect("value net");
    Scene {
        value: ValueField::Net(value),
        domain: DomainSdf::Analytic(AnalyticSdf::unit_cube()),
        norm: Normalisation {
            centre: [0.0; 3],
            radius: 3f32.sqrt(),
            vmin: -1.0,
            vmax: 1.0,
        },
        iso: 0.0,
        lipschitz: 8.0,
        step_delta: 2.0 / 255.0 / 3f32.sqrt(),
    }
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
        let mut gpu = WgpuRenderer::with_options(WgpuOptions {
            net_layout: layout,
            ..Default::default()
        })
        .expect("a wgpu adapter");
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
            let mut gpu = WgpuRenderer::with_options(WgpuOptions {
                net_layout: layout,
                ..Default::default()
            })
            .expect("a wgpu adapter");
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
/// evaluates it once per invocation (`straight`), or in a loop of per-lane varying trip count
/// (`divergent`, what the march loop does).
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
    for width in [8usize, 16, 32] {
        for layout in [Layout::Unrolled, Layout::Looped] {
            for weights in [WeightBinding::Uniform, WeightBinding::Storage] {
                let shape = ShaderShape {
                    value: ValueShape::Net {
                        fourier: 0,
                        width,
                        blocks: 2,
                        layout,
                    },
                    domain: DomainShape::Analytic(SdfShape::Box),
                    weights,
                };
                for kind in ["straight", "divergent"] {
                    let body = if kind == "straight" {
                        "let v = scene_value(p);"
                    } else {
                        "var v = 0.0;\n    for (var k = 0u; k < 1u + (i * 7u) % 8u; k++) {\n        v += scene_value(p + vec3<f32>(f32(k) * 0.01));\n    }"
                    };
                    let src = format!(
                        "{}\n{}\n@compute @workgroup_size(64)\nfn bench(@builtin(global_invocation_id) gid: vec3<u32>) {{\n    \
                         let i = gid.x;\n    let p = vec3<f32>(f32(i % 97u), f32(i % 89u), f32(i % 83u)) * 0.01 - 0.4;\n    {body}\n    \
                         records[i] = vec4<u32>(bitcast<u32>(v));\n}}\n",
                        codegen::COMMON_WGSL,
                        shape.scene_wgsl()
                    );
                    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                        label: None,
                        source: wgpu::ShaderSource::Wgsl(src.into()),
                    });
                    let pipeline =
                        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                            label: None,
                            layout: None,
                            module: &module,
                            entry_point: Some("bench"),
                            compilation_options: Default::default(),
                            cache: None,
                        });
                    let mut params = vec![0.0f32; shape.param_count().next_multiple_of(4)];
                    for (k, p) in params.iter_mut().enumerate() {
                        *p = ((k * 37 % 101) as f32 / 101.0 - 0.5) * 0.3;
                    }
                    let usage = match weights {
                        WeightBinding::Uniform => wgpu::BufferUsages::UNIFORM,
                        WeightBinding::Storage => wgpu::BufferUsages::STORAGE,
                    };
                    let wbuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: None,
                        contents: bytemuck::cast_slice(&params),
                        usage,
                    });
                    let out = device.create_buffer(&wgpu::BufferDescriptor {
                        label: None,
                        size: u64::from(n) * 16,
                        usage: wgpu::BufferUsages::STORAGE,
                        mapped_at_creation: false,
                    });
                    let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: None,
                        layout: &pipeline.get_bind_group_layout(0),
                        entries: &[
                            wgpu::BindGroupEntry {
                                binding: 1,
                                resource: wbuf.as_entire_binding(),
                            },
                            wgpu::BindGroupEntry {
                                binding: 2,
                                resource: out.as_entire_binding(),
                            },
                        ],
                    });
                    let run = |reps: u32| {
                        let mut enc = device.create_command_encoder(&Default::default());
                        {
                            let mut pass = enc.begin_compute_pass(&Default::default());
                            pass.set_pipeline(&pipeline);
                            pass.set_bind_group(0, &bg, &[]);
                            for _ in 0..reps {
                                pass.dispatch_workgroups(n / 64, 1, 1);
                            }
                        }
                        queue.submit([enc.finish()]);
                        device
                            .poll(wgpu::PollType::wait_indefinitely())
                            .expect("poll");
                    };
                    let t = Instant::now();
                    run(1);
                    let first = t.elapsed().as_secs_f64();
                    let t = Instant::now();
                    run(4);
                    let secs = t.elapsed().as_secs_f64();
                    let evals = f64::from(n) * 4.0 * if kind == "straight" { 1.0 } else { 4.5 };
                    println!(
                        "width {width:>2} {layout:?} {weights:?} {kind:>9}: first {first:.2} s, {:.2} M evals/s",
                        evals / secs / 1e6
                    );
                }
            }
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
        "quick" => side_by_side(&Scene::tangle(), &[64, 128], 1, &MarchMode::ALL),
        other => eprintln!(
            "unknown benchmark {other:?}: tangle, tangle-modes, net700, layouts, mlp, peak"
        ),
    }
}
