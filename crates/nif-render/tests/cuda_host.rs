//! The CUDA kernels checked without a GPU: the whole translation unit of a shape
//! ([`ShaderShape::march_cuda`]) compiled as host C++ with g++ (a small shim stands in for
//! CUDA's built-ins and runs each launch's grid thread by thread), driven by the very launch plan
//! the CUDA backend submits ([`CudaFramePlan`]), and its frames held to the CPU reference.
//!
//! - With `NIF_EXACT_SINE` (the CPU's `sinf`) and no contracted multiply-adds, the kernels must
//!   compute exactly what the CPU computes on the analytic scenes: every pixel's colour, depth,
//!   hit, steps and queries. That checks the ports line by line (march, shading, the hand-down,
//!   the camera). Scenes with a network are held to the GPU parity tolerances there: since
//!   step 7 the CPU evaluates networks with fused multiply-adds (`nif-kernels`' panel kernel), a
//!   polynomial sine and the double-angle Fourier recurrence, while the generated kernels sum
//!   `b + w·x + …` unfused and call `sinf`, so a network value may differ in its last bit (a
//!   depth by an ulp; measured on `value_net_in_the_cube`).
//! - With the fast sine (range reduction, then `sinf` standing in for `__sinf`) the frames must
//!   pass the GPU parity tolerances (`parity/mod.rs`), and the reduction's error is measured.
//! - `struct Params` has `GpuParams`' size and offsets (static assertions in the shim).
//!
//! Needs `g++`; without it the tests print a loud SKIP.

mod parity;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use nif_core::{Camera, DomainSdf, Scene, ValueField};
use nif_render::cpu::CpuRenderer;
use nif_render::cuda::{CudaFramePlan, CudaOptions, Kernel, Launch};
use nif_render::gpu::codegen::{NetLayout, ShaderShape};
use nif_render::{Frame, FrameStats, MarchMode, PassPixels, RenderSettings, Renderer};
use parity::{compare, compare_passes};

/// What CUDA provides and host C++ lacks, and the grid of a launch as globals.
const SHIM: &str = r#"
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>
using std::exp;
using std::sqrt;
#define __device__
#define __forceinline__ inline
#define __global__
#define __constant__ static
#define __launch_bounds__(n)
#define __grid_constant__
#define __restrict__
struct float3 { float x, y, z; };
struct float4 { float x, y, z, w; };
struct uint4 { unsigned x, y, z, w; };
struct Dim3 { unsigned x, y, z; };
static Dim3 blockIdx, blockDim, threadIdx;
inline float3 make_float3(float a, float b, float c) { return {a, b, c}; }
inline float4 make_float4(float a, float b, float c, float d) { return {a, b, c, d}; }
inline uint4 make_uint4(unsigned a, unsigned b, unsigned c, unsigned d) { return {a, b, c, d}; }
inline float __int_as_float(unsigned i) { float f; std::memcpy(&f, &i, 4); return f; }
inline unsigned __float_as_uint(float f) { unsigned i; std::memcpy(&i, &f, 4); return i; }
inline float __sinf(float x) { return sinf(x); }
inline float __cosf(float x) { return cosf(x); }
template <class T> inline T __ldg(const T* p) { return *p; }
inline float min(float a, float b) { return fminf(a, b); }
inline float max(float a, float b) { return fmaxf(a, b); }
inline int min(int a, int b) { return a < b ? a : b; }
inline int max(int a, int b) { return a > b ? a : b; }
inline unsigned min(unsigned a, unsigned b) { return a < b ? a : b; }
"#;

/// Reads the plan, runs its launches over the grid, writes the records.
const DRIVER: &str = r#"
static_assert(sizeof(Params) == 192, "Params must match GpuParams");
static_assert(offsetof(Params, forward) == 48 && offsetof(Params, iso) == 60, "Params");
static_assert(offsetof(Params, max_steps) == 96 && offsetof(Params, pass_width) == 112, "Params");
static_assert(offsetof(Params, band_start) == 128 && offsetof(Params, fine_width) == 144, "P");
static_assert(offsetof(Params, pool_slot) == 140 && offsetof(Params, ray_budget) == 152, "P");
static_assert(offsetof(Params, ray_iterations) == 156, "Params must match GpuParams");
static_assert(offsetof(Params, wall_min) == 160 && offsetof(Params, wall_mode) == 172, "P");
static_assert(offsetof(Params, wall_max) == 176 && offsetof(Params, inside_skip) == 188, "P");
template <size_t N> static void set_w(float (&dst)[N], const float* src, size_t n) {
    std::memcpy(dst, src, sizeof(float) * (n < N ? n : N));
}
static void set_w(const float*& dst, const float* src, size_t) { dst = src; }
static unsigned u32(FILE* f) { unsigned v = 0; if (fread(&v, 4, 1, f) != 1) throw 1; return v; }
int main(int argc, char** argv) {
    if (argc != 3) return 2;
    FILE* in = fopen(argv[1], "rb");
    if (!in) return 3;
    std::vector<float> weights(u32(in));
    if (fread(weights.data(), 4, weights.size(), in) != weights.size()) return 4;
    set_w(W, weights.data(), weights.size());
    std::vector<uint4> records(u32(in));
    std::vector<float4> lod_state(records.size());
    std::vector<float> start(u32(in));
    const unsigned launches = u32(in);
    blockDim = {8, 8, 1};
    for (unsigned l = 0; l < launches; l++) {
        const unsigned kernel = u32(in), gx = u32(in), gy = u32(in);
        Params P;
        if (fread(&P, sizeof P, 1, in) != 1) return 5;
        for (blockIdx.y = 0; blockIdx.y < gy; blockIdx.y++)
            for (blockIdx.x = 0; blockIdx.x < gx; blockIdx.x++)
                for (threadIdx.y = 0; threadIdx.y < 8; threadIdx.y++)
                    for (threadIdx.x = 0; threadIdx.x < 8; threadIdx.x++) {
                        if (kernel == 0) march(P, records.data(), lod_state.data(), start.data());
                        else upscale_min_pool(P, lod_state.data(), start.data());
                    }
    }
    FILE* out = fopen(argv[2], "wb");
    if (!out || fwrite(records.data(), sizeof(uint4), records.size(), out) != records.size()) return 6;
    if (fwrite(lod_state.data(), sizeof(float4), lod_state.size(), out) != lod_state.size()) return 7;
    fclose(out);
    return 0;
}
"#;

/// The fast sine's reduction measured on the host: `nif_reduce(x)` against the exact remainder.
const REDUCTION: &str = r#"
int main() {
    const float ranges[3] = {4.0f, 100.0f, 2000.0f};
    for (float range : ranges) {
        double worst = 0.0, worst_sin = 0.0;
        const int n = 1 << 20;
        for (int i = 0; i < n; i++) {
            const float x = -range + 2.0f * range * (((float)i + 0.5f) / (float)n);
            const double exact = std::remainder((double)x, 2.0 * M_PI);
            // The same angle: k may round the other way where x/2π is near a half-integer.
            worst = std::fmax(worst, std::fabs(std::remainder((double)nif_reduce(x) - exact, 2.0 * M_PI)));
            worst_sin = std::fmax(worst_sin, std::fabs((double)nif_sin(x) - std::sin((double)x)));
        }
        printf("%g %.3e %.3e\n", range, worst, worst_sin);
    }
    return 0;
}
"#;

/// `g++`, or `None` after a loud SKIP.
fn gxx() -> Option<&'static str> {
    match Command::new("g++").arg("--version").output() {
        Ok(o) if o.status.success() => Some("g++"),
        _ => {
            let _ = writeln!(
                std::io::stderr(),
                "\n*** SKIP: no g++; the CUDA kernels were not run on the host ***\n"
            );
            None
        }
    }
}

/// Compiles `source` (after the shim) with g++ into `dir/name`; panics with g++'s errors.
fn build(gxx: &str, dir: &Path, name: &str, source: &str, exact_sine: bool) -> PathBuf {
    let src = dir.join(format!("{name}.cpp"));
    std::fs::write(&src, format!("{SHIM}\n{source}")).expect("write the source");
    let exe = dir.join(name);
    let mut cmd = Command::new(gxx);
    cmd.args(["-std=c++17", "-O2", "-ffp-contract=off", "-w", "-o"])
        .arg(&exe)
        .arg(&src);
    if exact_sine {
        cmd.arg("-DNIF_EXACT_SINE");
    }
    let out = cmd.output().expect("run g++");
    assert!(
        out.status.success(),
        "g++ {name}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    exe
}

/// The host-compiled kernels of one shape.
struct HostKernels {
    exe: PathBuf,
    dir: PathBuf,
}

impl HostKernels {
    fn new(gxx: &str, dir: &Path, shape: &ShaderShape, exact_sine: bool) -> Self {
        let name = format!("emu{}", std::fs::read_dir(dir).map_or(0, |d| d.count()));
        let exe = build(
            gxx,
            dir,
            &name,
            &format!("{}\n{DRIVER}", shape.march_cuda()),
            exact_sine,
        );
        Self {
            exe,
            dir: dir.to_path_buf(),
        }
    }

    /// Runs the plan as the CUDA backend submits it (the launches before the cascade's
    /// decision, the decision on their records, the rest) and makes the frame. The host kernels
    /// keep no buffers between runs, so the second run repeats the first part before the rest:
    /// the same deterministic launches, so the same records.
    fn render(&self, plan: &CudaFramePlan, camera: &Camera) -> (Frame, Vec<PassPixels>) {
        let mut plan = plan.clone();
        let mut launches = plan.launches().to_vec();
        if let Some(before) = plan.decision() {
            let head = plan.launches()[..before].to_vec();
            let (records, lod) = self.run(&plan, &head);
            plan.decide(&records, &lod);
            launches = [&head, plan.rest()].concat();
        }
        let (records, _) = self.run(&plan, &launches);
        (
            plan.frame(&records, camera, FrameStats::default()),
            plan.passes(&records),
        )
    }

    /// Runs `launches` of `plan` in one process and returns every record and LoD state.
    fn run(&self, plan: &CudaFramePlan, launches: &[Launch]) -> (Vec<[u32; 4]>, Vec<[f32; 4]>) {
        let mut input = Vec::new();
        let u32s = |input: &mut Vec<u8>, v: &[u32]| {
            for x in v {
                input.extend_from_slice(&x.to_le_bytes());
            }
        };
        u32s(&mut input, &[plan.weights().len() as u32]);
        let bits: Vec<u32> = plan.weights().iter().map(|w| w.to_bits()).collect();
        u32s(&mut input, &bits);
        u32s(
            &mut input,
            &[
                plan.records() as u32,
                plan.start_len() as u32,
                launches.len() as u32,
            ],
        );
        for l in launches {
            let kernel = match l.kernel {
                Kernel::March => 0,
                Kernel::Upscale => 1,
            };
            u32s(&mut input, &[kernel, l.grid.0, l.grid.1]);
            input.extend_from_slice(l.params_bytes());
        }
        let (i, o) = (self.dir.join("in.bin"), self.dir.join("out.bin"));
        std::fs::write(&i, &input).expect("write the plan");
        let status = Command::new(&self.exe)
            .arg(&i)
            .arg(&o)
            .status()
            .expect("run the kernels");
        assert!(status.success(), "the host kernels failed: {status}");
        let bytes = std::fs::read(&o).expect("read the records");
        let (records, lod) = bytes.split_at(16 * plan.records());
        let words = |c: &[u8]| {
            let w = |k: usize| u32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
            [w(0), w(4), w(8), w(12)]
        };
        (
            records.chunks_exact(16).map(words).collect(),
            lod.chunks_exact(16)
                .map(|c| words(c).map(f32::from_bits))
                .collect(),
        )
    }
}

/// The scenes of the GPU parity tests.
fn scenes() -> Vec<(&'static str, Scene)> {
    [
        "tangle",
        "value_net_in_the_cube",
        "fourier_value_net_in_a_neural_octahedron",
        "analytic",
        "local_lipschitz_bricks",
    ]
    .into_iter()
    .flat_map(parity::cases)
    .map(|c| (c.name, c.scene))
    .collect()
}

/// A frame and every pass's per-pixel records.
type Kept = (Frame, Vec<PassPixels>);

/// Every scene, every mode, two cameras: `check(cpu, host, what)` on each pair of frames (with
/// every pass's records).
fn each_frame(exact_sine: bool, layout: NetLayout, check: impl Fn(&Scene, &Kept, &Kept, &str)) {
    let Some(gxx) = gxx() else {
        return;
    };
    let dir = tempfile::tempdir().expect("a temporary folder");
    let options = CudaOptions {
        net_layout: layout,
        ..Default::default()
    };
    let mut cpu = CpuRenderer::new();
    for (name, scene) in scenes() {
        let kernels = HostKernels::new(gxx, dir.path(), &options.shape(&scene), exact_sine);
        for (c, camera) in parity::cameras(64).iter().enumerate() {
            for mode in MarchMode::ALL {
                let settings = RenderSettings::mode(mode);
                let plan = CudaFramePlan::new(&scene, camera, &settings, &options).expect("plan");
                let host = kernels.render(&plan, camera);
                let want = cpu.render_passes(&scene, camera, &settings).expect("cpu");
                check(
                    &scene,
                    &want,
                    &host,
                    &format!("{name}, camera {c}, {}", mode.name()),
                );
            }
        }
    }
}

/// Whether `scene` evaluates a network (whose arithmetic the CPU and the kernels do not share).
fn has_network(scene: &Scene) -> bool {
    matches!(scene.value, ValueField::Net(_)) || matches!(scene.domain, DomainSdf::Net(_))
}

#[test]
fn the_exact_comparison_covers_analytic_and_network_scenes() {
    let scenes = scenes();
    assert!(scenes.iter().any(|(_, s)| has_network(s)));
    assert!(scenes.iter().filter(|(_, s)| !has_network(s)).count() >= 2);
}

/// The first pixel where two frames differ in anything the contract returns.
fn first_difference(a: &Frame, b: &Frame) -> Option<String> {
    if a.stats.passes != b.stats.passes {
        return Some(format!(
            "pass totals: cpu {:?} host {:?}",
            a.stats.passes, b.stats.passes
        ));
    }
    (0..a.hit.len()).find_map(|i| {
        let px = |f: &Frame| {
            (
                f.color[i],
                f.depth[i].to_bits(),
                f.hit[i],
                f.steps[i],
                f.sdf_queries[i],
                f.value_queries[i],
            )
        };
        (px(a) != px(b)).then(|| {
            format!(
                "pixel ({}, {}): cpu {:?} host {:?}",
                i as u32 % a.width,
                i as u32 / a.width,
                px(a),
                px(b)
            )
        })
    })
}

#[test]
fn with_the_cpus_sine_analytic_scenes_are_exactly_the_cpus() {
    for layout in [NetLayout::Unrolled, NetLayout::Looped] {
        each_frame(true, layout, |scene, cpu, host, what| {
            if has_network(scene) {
                compare(&cpu.0, &host.0)
                    .and(compare_passes(&cpu.1, &host.1).map(drop))
                    .unwrap_or_else(|e| panic!("{what} ({layout:?}): {e}"));
            } else if let Some(d) = first_difference(&cpu.0, &host.0) {
                panic!("{what} ({layout:?}): {d}");
            } else {
                assert!(!host.1.is_empty(), "{what}: no passes kept");
                assert_eq!(
                    cpu.1, host.1,
                    "{what} ({layout:?}): a pass's records differ"
                );
            }
        });
    }
}

#[test]
fn with_the_fast_sine_the_kernels_pass_the_gpu_tolerances() {
    each_frame(false, NetLayout::Auto, |_, cpu, host, what| {
        compare(&cpu.0, &host.0)
            .and(compare_passes(&cpu.1, &host.1).map(drop))
            .unwrap_or_else(|e| panic!("{what}: {e}"));
    });
}

/// The range reduction before `__sinf`: its error against the exact remainder (modulo 2π) stays
/// near an ulp of the reduced argument (`__sinf` itself is within about 2^−21 on [−π, π], NVIDIA's bound;
/// `tests/cuda_parity.rs` measures the whole on a device).
#[test]
fn the_sine_range_reduction_is_accurate() {
    let Some(gxx) = gxx() else {
        return;
    };
    let dir = tempfile::tempdir().expect("a temporary folder");
    let common = nif_render::gpu::codegen::cuda::COMMON_CU;
    let exe = build(
        gxx,
        dir.path(),
        "reduction",
        &format!("{common}\n{REDUCTION}"),
        false,
    );
    let out = Command::new(&exe).output().expect("run the measurement");
    let text = String::from_utf8_lossy(&out.stdout);
    for line in text.lines() {
        let v: Vec<f64> = line.split(' ').filter_map(|x| x.parse().ok()).collect();
        let (range, reduce, sine) = (v[0], v[1], v[2]);
        eprintln!(
            "range ±{range}: |nif_reduce − exact| ≤ {reduce:.2e}, |nif_sin − sin| ≤ {sine:.2e} \
             (host sinf for __sinf)"
        );
        assert!(reduce <= 4e-7 && sine <= 1e-6, "{line}");
    }
    assert_eq!(text.lines().count(), 3, "{text}");
}
