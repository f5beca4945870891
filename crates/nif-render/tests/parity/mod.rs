//! What the GPU backends' parity tests share (`gpu_parity.rs`, `cuda_parity.rs`): one generic test
//! body ([`check_parity`]) run against any [`Renderer`], the comparison with its tolerances
//! ([`compare`]), the cameras and the scenes; and, for every GPU test file (`gpu_faults.rs`,
//! `gpu_parity_texture.rs` and `cuda_host.rs` too), a test's turn on the shared device and a
//! backend that starts or is skipped loudly ([`turn_and`], [`wgpu`], [`skip`]).
//!
//! Tolerances (the GPU may fuse multiply-adds and its `sin`/`exp` are not correctly rounded, so a
//! sample within an ulp of the isovalue can fall the other way), counted over the pixels whose ray
//! enters the bounding sphere in either frame (misses agree trivially and are left out): hit
//! masks and last-pass step counts (for a ray clipped to a box domain, which takes no step, its
//! value queries) agree on at least [`HIT_AGREE`] and [`STEPS_AGREE`] of them;
//! queries (in all and per LoD pass) and each pass's steps and hits are within [`QUERIES_REL`] and
//! [`PASS_HITS_REL`]; every pass that ran is also compared pixel by pixel where the backend
//! keeps its records ([`Renderer::render_passes`]: the CPU, wgpu and CUDA do), its hits and steps
//! to the same [`HIT_AGREE`] and [`STEPS_AGREE`] over its entered pixels ([`compare_passes`]); on
//! pixels both hit, no channel differs by more than [`COLOR_MAX`], at most [`COLOR_OVER`] of them
//! differ by more than [`COLOR_TOLERANCE`], and the mean is ≤ 2/255.
//! Each failure names the first pixel that differs.

#![allow(dead_code, unreachable_pub, reason = "each test crate uses a part")]

use nif_core::nets::{DomainNetSpec, ValueNetSpec};
use nif_core::{
    AnalyticSdf, AnalyticValue, Camera, DomainNet, DomainSdf, Normalisation, Scene, ValueField,
    ValueNet, Vec3,
};
use std::io::Write as _;
use std::sync::{Mutex, MutexGuard, PoisonError};

use nif_render::cpu::CpuRenderer;
use nif_render::gpu::{WgpuOptions, WgpuRenderer};
use nif_render::{Error, Frame, MarchMode, PassPixels, RenderSettings, Renderer, Retraction};

/// The parity tests' cameras.
pub fn cameras(size: u32) -> Vec<Camera> {
    vec![
        Camera::orbit(30.0, 20.0, 3.0, size, size),
        Camera::orbit(-120.0, -35.0, 2.6, size, size),
    ]
}

/// How two frames of the same render agree, counted over the pixels whose ray enters the
/// bounding sphere in either frame (a step or a query in the last pass: a ray that misses the
/// sphere takes none, and agrees trivially).
#[derive(Clone, Debug)]
pub struct Agreement {
    /// Pixels whose ray enters the bounding sphere in either frame.
    pub entered: usize,
    /// Fraction of entered pixels whose hit flags agree.
    pub hit: f64,
    /// Fraction of entered pixels whose last-pass step counts agree.
    pub steps: f64,
    /// Pixels both frames hit.
    pub both_hit: usize,
    /// Largest per-channel colour difference (of 255) on pixels both hit.
    pub color_max: u8,
    /// Fraction of pixels both hit whose colour differs by more than [`COLOR_TOLERANCE`] in a
    /// channel.
    pub color_over: f64,
    /// Mean (over channels and pixels both hit) colour difference, of 255.
    pub color_mean: f64,
    /// Largest relative difference of a pass's total steps, over every LoD pass.
    pub pass_steps: f64,
    /// Largest relative difference of a pass's total queries (SDF plus value), over every pass.
    pub pass_queries: f64,
    /// Largest relative difference of a pass's hit count, over every pass.
    pub pass_hits: f64,
}

/// A channel difference (of 255) up to which a pixel's colour counts as equal.
pub const COLOR_TOLERANCE: u8 = 2;
/// Least fraction of entered pixels whose hit flags agree.
pub const HIT_AGREE: f64 = 0.999;
/// Least fraction of entered pixels whose last-pass step counts agree.
pub const STEPS_AGREE: f64 = 0.998;
/// Largest relative difference of the queries (in all and per pass) and of a pass's steps.
pub const QUERIES_REL: f64 = 0.001;
/// Largest relative difference of a pass's hit count.
pub const PASS_HITS_REL: f64 = 0.001;
/// Largest per-channel colour difference on a pixel both frames hit.
pub const COLOR_MAX: u8 = 4;
/// Largest fraction of pixels both hit whose colour differs by more than [`COLOR_TOLERANCE`].
pub const COLOR_OVER: f64 = 0.001;

/// Relative difference of two counts (0 when both are 0).
fn rel(a: u64, b: u64) -> f64 {
    a.abs_diff(b) as f64 / a.max(1) as f64
}

/// The agreement of `cpu` (the reference) and `gpu`; `Err` when their shapes differ.
pub fn measure(cpu: &Frame, gpu: &Frame) -> Result<Agreement, String> {
    let n = cpu.hit.len();
    if gpu.hit.len() != n || (gpu.width, gpu.height) != (cpu.width, cpu.height) {
        return Err(format!(
            "sizes differ: {}×{} vs {}×{}",
            cpu.width, cpu.height, gpu.width, gpu.height
        ));
    }
    if cpu.stats.fell_back != gpu.stats.fell_back {
        return Err(format!(
            "the cascade fell back on the CPU: {}, on the device: {}",
            cpu.stats.fell_back, gpu.stats.fell_back
        ));
    }
    if cpu.stats.passes.len() != gpu.stats.passes.len() {
        return Err(format!(
            "{} passes vs {}",
            cpu.stats.passes.len(),
            gpu.stats.passes.len()
        ));
    }
    // A ray clipped to a box domain takes no step (SDF query), only value queries.
    let enters = |f: &Frame, i: usize| f.steps[i] > 0 || f.value_queries[i] > 0;
    let entered: Vec<usize> = (0..n)
        .filter(|&i| enters(cpu, i) || enters(gpu, i))
        .collect();
    let frac = |same: usize, of: usize| {
        if of == 0 {
            1.0
        } else {
            same as f64 / of as f64
        }
    };
    let hit_same = entered
        .iter()
        .filter(|&&i| cpu.hit[i] == gpu.hit[i])
        .count();
    let steps_same = entered
        .iter()
        .filter(|&&i| {
            cpu.steps[i] == gpu.steps[i]
                && (cpu.steps[i] > 0 || cpu.value_queries[i] == gpu.value_queries[i])
        })
        .count();
    let (mut color_max, mut over, mut sum, mut both_hit) = (0u8, 0usize, 0.0f64, 0usize);
    for i in (0..n).filter(|&i| cpu.hit[i] && gpu.hit[i]) {
        let d = (0..3).map(|c| cpu.color[i][c].abs_diff(gpu.color[i][c]));
        let worst = d.clone().max().unwrap_or(0);
        sum += d.map(f64::from).sum::<f64>() / 3.0;
        color_max = color_max.max(worst);
        over += usize::from(worst > COLOR_TOLERANCE);
        both_hit += 1;
    }
    let (mut pass_steps, mut pass_queries, mut pass_hits) = (0.0f64, 0.0f64, 0.0f64);
    for (a, b) in cpu.stats.passes.iter().zip(&gpu.stats.passes) {
        pass_steps = pass_steps.max(rel(a.steps, b.steps));
        pass_queries = pass_queries.max(rel(
            a.sdf_queries + a.value_queries,
            b.sdf_queries + b.value_queries,
        ));
        pass_hits = pass_hits.max(rel(a.hits, b.hits));
    }
    Ok(Agreement {
        entered: entered.len(),
        hit: frac(hit_same, entered.len()),
        steps: frac(steps_same, entered.len()),
        both_hit,
        color_max,
        color_over: over as f64 / both_hit.max(1) as f64,
        color_mean: sum / both_hit.max(1) as f64,
        pass_steps,
        pass_queries,
        pass_hits,
    })
}

impl std::fmt::Display for Agreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "over {} entered pixels: hits equal {:.3} %, steps equal {:.3} %; colour on {} \
             both-hit pixels: max {}/255, {:.3} % over {COLOR_TOLERANCE}, mean {:.3}; per pass \
             (relative, worst): steps {:.4} %, queries {:.4} %, hits {:.4} %",
            self.entered,
            100.0 * self.hit,
            100.0 * self.steps,
            self.both_hit,
            self.color_max,
            100.0 * self.color_over,
            self.color_mean,
            100.0 * self.pass_steps,
            100.0 * self.pass_queries,
            100.0 * self.pass_hits,
        )
    }
}

/// Compares two frames of the same render; `Err` names the first failing pixel.
pub fn compare(cpu: &Frame, gpu: &Frame) -> Result<(), String> {
    compare_with(cpu, gpu, COLOR_MAX)
}

/// `Err` when `fraction` of the entered pixels, less than `least`, agree on `what` (per pixel in
/// `cpu` and `gpu`, rows of `width`), naming the first pixel where they differ.
fn agree<T: PartialEq + std::fmt::Display>(
    what: &str,
    fraction: f64,
    least: f64,
    cpu: &[T],
    gpu: &[T],
    width: u32,
) -> Result<(), String> {
    if fraction < least {
        let i = (0..cpu.len()).find(|&i| cpu[i] != gpu[i]).unwrap_or(0);
        return Err(format!(
            "{what} agree on {:.3} % < {} % of entered pixels; first at pixel {:?}: cpu {} gpu {}",
            100.0 * fraction,
            100.0 * least,
            (i as u32 % width, i as u32 / width),
            cpu[i],
            gpu[i]
        ));
    }
    Ok(())
}

/// [`compare`] with another largest per-channel colour difference on a pixel both hit.
pub fn compare_with(cpu: &Frame, gpu: &Frame, color_max: u8) -> Result<(), String> {
    let a = measure(cpu, gpu)?;
    let n = cpu.hit.len();
    let at = |i: usize| (i as u32 % cpu.width, i as u32 / cpu.width);
    let first = |differs: &dyn Fn(usize) -> bool| (0..n).find(|&i| differs(i)).unwrap_or(0);
    agree("hit masks", a.hit, HIT_AGREE, &cpu.hit, &gpu.hit, cpu.width)?;
    agree(
        "step counts",
        a.steps,
        STEPS_AGREE,
        &cpu.steps,
        &gpu.steps,
        cpu.width,
    )?;
    let q = |f: &Frame| f.stats.sdf_queries + f.stats.value_queries;
    let total = rel(q(cpu), q(gpu));
    if total > QUERIES_REL || a.pass_queries > QUERIES_REL || a.pass_steps > QUERIES_REL {
        return Err(format!(
            "queries differ by {:.3} % in all, {:.3} % in a pass, steps by {:.3} % in a pass \
             (> {} %): cpu {:?} gpu {:?}",
            100.0 * total,
            100.0 * a.pass_queries,
            100.0 * a.pass_steps,
            100.0 * QUERIES_REL,
            cpu.stats.passes,
            gpu.stats.passes
        ));
    }
    // Capped rays are a function of the records (steps, hit flag) every backend counts alike:
    // equal pass for pass.
    let capped = |f: &Frame| f.stats.passes.iter().map(|p| p.capped).collect::<Vec<_>>();
    if capped(cpu) != capped(gpu) || cpu.stats.capped != gpu.stats.capped {
        return Err(format!(
            "capped rays differ: cpu {:?} (frame {}) gpu {:?} (frame {})",
            capped(cpu),
            cpu.stats.capped,
            capped(gpu),
            gpu.stats.capped
        ));
    }
    if a.pass_hits > PASS_HITS_REL {
        return Err(format!(
            "a pass's hits differ by {:.3} % > {} %: cpu {:?} gpu {:?}",
            100.0 * a.pass_hits,
            100.0 * PASS_HITS_REL,
            cpu.stats.passes,
            gpu.stats.passes
        ));
    }
    let worst = |i: usize| {
        (0..3)
            .map(|c| cpu.color[i][c].abs_diff(gpu.color[i][c]))
            .max()
            .unwrap_or(0)
    };
    if a.color_max > color_max || a.color_over > COLOR_OVER || a.color_mean > 2.0 {
        let i = first(&|i| cpu.hit[i] && gpu.hit[i] && worst(i) == a.color_max);
        return Err(format!(
            "colour on hit pixels: max {}/255 (≤ {color_max}), {:.3} % over {COLOR_TOLERANCE} \
             (≤ {} %), mean {:.3} (≤ 2); worst at pixel {:?}: cpu {:?} gpu {:?}",
            a.color_max,
            100.0 * a.color_over,
            100.0 * COLOR_OVER,
            a.color_mean,
            at(i),
            cpu.color[i],
            gpu.color[i]
        ));
    }
    // The per-frame totals are the per-pass sums, as on the CPU.
    let steps: u64 = gpu.stats.passes.iter().map(|p| p.steps).sum();
    if steps != gpu.stats.total_steps || gpu.stats.pixels != n as u64 {
        return Err("the GPU frame's totals are not the sums of its passes".into());
    }
    Ok(())
}

/// Compares every pass's per-pixel records (coarsest first) over the pixels whose ray entered the
/// sphere in either: hit flags and step counts agree on at least [`HIT_AGREE`] and
/// [`STEPS_AGREE`] of them. `Ok` with the worst agreements (or a note that `gpu` keeps no records);
/// `Err` names the pass and its first differing pixel.
pub fn compare_passes(cpu: &[PassPixels], gpu: &[PassPixels]) -> Result<String, String> {
    if gpu.is_empty() {
        return Ok("per-pass records: not kept by this backend".into());
    }
    if cpu.len() != gpu.len() {
        return Err(format!("{} passes kept vs {}", cpu.len(), gpu.len()));
    }
    let (mut worst_hit, mut worst_steps) = (1.0f64, 1.0f64);
    for (j, (a, b)) in cpu.iter().zip(gpu).enumerate() {
        if (a.width, a.height) != (b.width, b.height) || a.hit.len() != b.hit.len() {
            return Err(format!(
                "pass {j}: sizes differ: {}×{} vs {}×{}",
                a.width, a.height, b.width, b.height
            ));
        }
        // A clipped ray takes no step: its value queries count its samples.
        let enters = |p: &PassPixels, i: usize| p.steps[i] > 0 || p.value_queries[i] > 0;
        let same = |i: usize| {
            a.steps[i] == b.steps[i] && (a.steps[i] > 0 || a.value_queries[i] == b.value_queries[i])
        };
        let entered: Vec<usize> = (0..a.hit.len())
            .filter(|&i| enters(a, i) || enters(b, i))
            .collect();
        let frac = |same: usize| same as f64 / entered.len().max(1) as f64;
        let hit = frac(entered.iter().filter(|&&i| a.hit[i] == b.hit[i]).count());
        let steps = frac(entered.iter().filter(|&&i| same(i)).count());
        worst_hit = worst_hit.min(hit);
        worst_steps = worst_steps.min(steps);
        let at = |i: usize| (i as u32 % a.width, i as u32 / a.width);
        if hit < HIT_AGREE || steps < STEPS_AGREE {
            let i = entered
                .iter()
                .copied()
                .find(|&i| a.hit[i] != b.hit[i] || !same(i))
                .unwrap_or(0);
            return Err(format!(
                "pass {j} ({}×{}): hits agree on {:.3} %, steps on {:.3} % of {} entered pixels \
                 (≥ {} %, ≥ {} %); first at pixel {:?}: cpu hit {} steps {}, gpu hit {} steps {}",
                a.width,
                a.height,
                100.0 * hit,
                100.0 * steps,
                entered.len(),
                100.0 * HIT_AGREE,
                100.0 * STEPS_AGREE,
                at(i),
                a.hit[i],
                a.steps[i],
                b.hit[i],
                b.steps[i]
            ));
        }
    }
    Ok(format!(
        "per pass, pixel by pixel ({} passes): hits equal ≥ {:.3} %, steps equal ≥ {:.3} %",
        gpu.len(),
        100.0 * worst_hit,
        100.0 * worst_steps
    ))
}

/// The generic body: every mode, every camera, the CPU reference against `gpu` (any backend) on
/// `case`, with `color_max` the largest colour difference on a pixel both hit ([`compare_with`];
/// [`COLOR_MAX`] but for one scene).
pub fn check_parity(gpu: &mut dyn Renderer, case: &Case, color_max: u8) {
    let &Case {
        name,
        ref scene,
        size,
        min_hits: min_hit_fraction,
        retraction,
        cascade_goes_on,
    } = case;
    let mut went_on = 0;
    let mut cpu = CpuRenderer::new();
    let mut failures = Vec::new();
    for (c, camera) in cameras(size).iter().enumerate() {
        for mode in MarchMode::ALL {
            let settings = RenderSettings {
                retraction,
                ..RenderSettings::mode(mode)
            };
            let t = std::time::Instant::now();
            let (want, want_passes) = cpu
                .render_passes(scene, camera, &settings)
                .expect("cpu render");
            let cpu_s = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let (got, got_passes) = gpu
                .render_passes(scene, camera, &settings)
                .expect("gpu render");
            let gpu_s = t.elapsed().as_secs_f64();
            if mode.lod() && !want.stats.fell_back {
                went_on += 1;
            }
            let hits = want.stats.hits as f64 / want.stats.pixels as f64;
            assert!(
                hits >= min_hit_fraction,
                "{name}: only {:.1} % of pixels hit from camera {c}",
                100.0 * hits
            );
            let agreement = measure(&want, &got).map_or_else(|e| e, |a| a.to_string());
            let passes = compare_passes(&want_passes, &got_passes);
            eprintln!(
                "{name} camera {c} {:>8} (cpu {cpu_s:.2} s, gpu {gpu_s:.2} s): hits cpu {} gpu {}, \
                 queries cpu {} gpu {}; {agreement}; {}",
                mode.name(),
                want.stats.hits,
                got.stats.hits,
                want.stats.sdf_queries + want.stats.value_queries,
                got.stats.sdf_queries + got.stats.value_queries,
                passes.as_deref().unwrap_or_else(|e| e),
            );
            if let Err(e) = compare_with(&want, &got, color_max).and(passes) {
                failures.push(format!("{name}, camera {c}, {}: {e}", mode.name()));
            }
        }
    }
    assert!(
        !cascade_goes_on || went_on > 0,
        "{name}: the cascade fell back in every frame, so its hand-down went untested"
    );
    assert!(
        failures.is_empty(),
        "{} differs from the CPU:\n{}",
        gpu.kind().name(),
        failures.join("\n")
    );
}

/// [`check_parity`] in the device's turn on the renderer `start` makes; where it makes none (the
/// backend is missing, its SKIP printed) the case passes.
pub fn check_parity_on<R: Renderer>(
    device: &'static Mutex<()>,
    start: impl FnOnce() -> Option<R>,
    case: &Case,
    color_max: u8,
) {
    let Some((_turn, mut gpu)) = turn_and(device, start) else {
        return;
    };
    check_parity(&mut gpu, case, color_max);
}

/// What the network-layout tests render (a value net with Fourier L = 2 in the neural octahedron,
/// 64², `combined`) and `unrolled`'s frame of it, which the other layouts are held to (asserted to
/// hit enough to compare).
pub fn layouts_reference(unrolled: &mut dyn Renderer) -> (Scene, Camera, RenderSettings, Frame) {
    let scene = net_scene(value_net(2, 8, 2, 21), DomainSdf::Net(octahedron_net(22)));
    let cam = Camera::orbit(40.0, 30.0, 3.0, 64, 64);
    let s = RenderSettings::mode(MarchMode::Combined);
    let a = unrolled.render(&scene, &cam, &s).expect("unrolled");
    assert!(a.stats.hits > 100, "{} hits", a.stats.hits);
    (scene, cam, s, a)
}

/// A normalised scene around a value network: iso at the median of a lattice of values inside
/// the domain, L the larger of the largest finite-difference slope on it and 1.5× the largest
/// gradient sampled at 20,000 points (`nif_core::lipschitz::sampled_lipschitz`), δ a 128³
/// lattice's step. The lattice alone (spacing 0.05) misses a Fourier L = 10 network's slopes
/// 27× (47.9 against 1,280 sampled): with such an L the adaptive step skips crossings, and
/// which ones it skips turns on the last bits of each value, so no two backends agree.
pub fn net_scene(value: ValueNet, domain: DomainSdf) -> Scene {
    let norm = Normalisation {
        centre: [0.0; 3],
        radius: 3f32.sqrt(),
        vmin: -1.0,
        vmax: 1.0,
    };
    let mut scene = Scene {
        value: ValueField::Net(value),
        domain,
        norm,
        iso: 0.0,
        lipschitz: 1.0,
        step_delta: 2.0 / 127.0,
        bricks: None,
    };
    let n = 24;
    let h = 1.2 / n as f32;
    let (mut vals, mut slope) = (Vec::new(), 0.0f32);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = Vec3::new(i as f32, j as f32, k as f32) * h - Vec3::splat(0.6);
                if scene.sdf_at(p) > 0.0 {
                    continue;
                }
                let v = scene.value_at(p);
                vals.push(v);
                slope = slope.max((scene.value_at(p + Vec3::X * h) - v).abs() / h);
            }
        }
    }
    vals.sort_by(f32::total_cmp);
    scene.iso = norm.value_to_data(vals[vals.len() / 2]);
    scene.lipschitz = slope.max(1.5 * nif_core::lipschitz::sampled_lipschitz(&scene, 20_000));
    scene.validate().expect("a valid scene");
    scene
}

/// A random SIREN value network.
pub fn value_net(fourier: u32, width: usize, blocks: usize, seed: u64) -> ValueNet {
    ValueNet::init(
        ValueNetSpec {
            fourier,
            width,
            blocks,
            omega0: 30.0,
        },
        seed,
    )
    .expect("value net")
}

/// A seeded-random domain network whose weights are then set by hand to the octahedron
/// `(|x| + |y| + |z| − 0.85)/√3` (a distance bound, exact in front of each face): layer 1 holds
/// `relu(±x), relu(±y), relu(±z)`, layer 2 `relu(±s)`, the output their difference. The other
/// units keep their random weights but feed nothing, so they are evaluated and change nothing.
pub fn octahedron_net(seed: u64) -> DomainNet {
    let q = 8;
    let mut net = DomainNet::init(
        DomainNetSpec {
            hidden_layers: 2,
            width: q,
        },
        seed,
    )
    .expect("domain net");
    let l1 = &mut net.hidden[0];
    for u in 0..6 {
        for i in 0..3 {
            l1.weight[u * 3 + i] = 0.0;
        }
        l1.weight[u * 3 + u / 2] = if u % 2 == 0 { 1.0 } else { -1.0 };
        l1.bias[u] = 0.0;
    }
    let k = 1.0 / 3f32.sqrt();
    let l2 = &mut net.hidden[1];
    for u in 0..2 {
        let sign = if u == 0 { 1.0 } else { -1.0 };
        for i in 0..q {
            l2.weight[u * q + i] = if i < 6 { sign * k } else { 0.0 };
        }
        l2.bias[u] = -sign * k * 0.85;
    }
    for i in 0..q {
        net.out.weight[i] = match i {
            0 => 1.0,
            1 => -1.0,
            _ => 0.0,
        };
    }
    net.out.bias[0] = 0.0;
    net
}

/// One scene of the parity tests: its name, the scene, the image side, the smallest fraction of
/// pixels that must hit (so a broken scene cannot pass by showing nothing).
pub struct Case {
    pub name: &'static str,
    pub scene: Scene,
    pub size: u32,
    pub min_hits: f64,
    /// The cascade's hand-down in every mode.
    pub retraction: Retraction,
    /// Whether the cascade must go on (not fall back to one pass) in at least one of the
    /// case's `lod` and `combined` frames on the CPU, so the hand-down itself is compared.
    pub cascade_goes_on: bool,
}

/// The parity scene `name`: the tangle, a value network in the cube, one with Fourier L = 10 in
/// the cube, a Fourier value network in a neural octahedron (128²), or `analytic` (the stand-ins
/// of [`analytic_scenes`], 96²).
pub fn cases(name: &str) -> Vec<Case> {
    let case = |name, scene| Case {
        name,
        scene,
        size: 128,
        min_hits: 0.05,
        retraction: RenderSettings::default().retraction,
        cascade_goes_on: false,
    };
    match name {
        "tangle" => vec![case("tangle", Scene::tangle())],
        "value_net_in_the_cube" => vec![case(
            "value_net_in_the_cube",
            net_scene(
                value_net(0, 10, 2, 11),
                DomainSdf::Analytic(AnalyticSdf::unit_cube()),
            ),
        )],
        // L = 10, the grids' default: frequencies up to 2⁹π, where the GPU's `sin` is least exact.
        "fourier_l10_value_net_in_the_cube" => vec![case(
            "fourier_l10_value_net_in_the_cube",
            fourier_l10_scene(),
        )],
        "fourier_value_net_in_a_neural_octahedron" => vec![case(
            "fourier_value_net_in_a_neural_octahedron",
            net_scene(value_net(4, 8, 1, 12), DomainSdf::Net(octahedron_net(13))),
        )],
        // Local Lipschitz bricks (closed-form bounds, 16³ and 5³): the adaptive step's brick
        // lookup and its cap at one brick side.
        "local_lipschitz_bricks" => {
            let [(_, gauss), ..] = analytic_scenes();
            vec![
                case(
                    "tangle_with_bricks",
                    Scene::tangle().with_analytic_bricks(16).expect("bricks"),
                ),
                Case {
                    name: "gaussian_torus_minus_box_with_bricks",
                    scene: gauss.with_analytic_bricks(5).expect("bricks"),
                    size: 96,
                    min_hits: 0.02,
                    retraction: RenderSettings::default().retraction,
                    cascade_goes_on: false,
                },
            ]
        }
        // The step history (`Retraction::History`): the tangle, a rough network and the
        // Gaussian stand-in with bricks (the history's inside balls are the adaptive step's
        // there).
        "step_history" => {
            let [(_, gauss), ..] = analytic_scenes();
            vec![
                // At 256², where its coarsest pass predicts a saving and the cascade goes on
                // (at 128² it falls back, and the hand-down would go untested).
                Case {
                    retraction: Retraction::History,
                    size: 256,
                    cascade_goes_on: true,
                    ..case("tangle_step_history", Scene::tangle())
                },
                // The rough network whose one pixel in 5,674 moved by 10/255 when its cascade
                // went on under the history (a gap one backend's rounding opens): its coarsest
                // pass now predicts no saving, so what is held here is the fall-back decision
                // made from the device's probe counts (`gpu::layout::falls_back_on`).
                Case {
                    retraction: Retraction::History,
                    ..case("fourier_l10_step_history", fourier_l10_scene())
                },
                // A trained network (hydrogen γ 50 of `bench/device-inputs`: Fourier L = 10,
                // 4,985 parameters, a box domain, no bricks): rough where the synthetic nets
                // are smooth, and its cascade goes on, so the hand-down from the device's own
                // covers is compared.
                Case {
                    retraction: Retraction::History,
                    min_hits: 0.005,
                    cascade_goes_on: true,
                    ..case("hydrogen_g50_step_history", trained_scene("hydrogen-g50"))
                },
                Case {
                    name: "gaussian_step_history_with_bricks",
                    scene: gauss.with_analytic_bricks(5).expect("bricks"),
                    size: 96,
                    min_hits: 0.02,
                    retraction: Retraction::History,
                    cascade_goes_on: false,
                },
            ]
        }
        // The derived retraction (no longer the default): the tangle, where its cascade goes
        // on at 128², the rough network and the trained one.
        "derived_retraction" => vec![
            Case {
                retraction: Retraction::Derived,
                cascade_goes_on: true,
                ..case("tangle_derived", Scene::tangle())
            },
            Case {
                retraction: Retraction::Derived,
                ..case("fourier_l10_derived", fourier_l10_scene())
            },
            Case {
                retraction: Retraction::Derived,
                min_hits: 0.005,
                ..case("hydrogen_g50_derived", trained_scene("hydrogen-g50"))
            },
        ],
        _ => analytic_scenes()
            .into_iter()
            .map(|(name, scene)| Case {
                name,
                scene,
                size: 96,
                min_hits: 0.02,
                retraction: RenderSettings::default().retraction,
                cascade_goes_on: false,
            })
            .collect(),
    }
}

/// A value network with Fourier L = 10 (the grids' default: frequencies up to 2⁹π, where the
/// GPU's `sin` is least exact) in the unit cube: the parity suite's rough network.
pub fn fourier_l10_scene() -> Scene {
    net_scene(
        value_net(10, 8, 1, 14),
        DomainSdf::Analytic(AnalyticSdf::unit_cube()),
    )
}

/// The scene of the trained network `bench/device-inputs/{name}.nif`.
pub fn trained_scene(name: &str) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../bench/device-inputs")
        .join(format!("{name}.nif"));
    nif_core::NifFile::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .scene
}

/// One `#[test]` per parity scene, each holding every case of it to the CPU on a renderer of
/// its own that `$start` (a closure: `Option<impl Renderer>`) makes in `$device`'s turn
/// ([`check_parity_on`]).
#[allow(unused_macros, reason = "cuda_host.rs runs the scenes its own way")]
macro_rules! parity_tests {
    ($device:expr, $start:expr; $($name:ident),*) => {
        $(
            #[test]
            fn $name() {
                for c in parity::cases(stringify!($name)) {
                    parity::check_parity_on($device, $start, &c, parity::COLOR_MAX);
                }
            }
        )*
    };
    ($device:expr, $start:expr) => {
        parity_tests!($device, $start; tangle, value_net_in_the_cube,
            fourier_value_net_in_a_neural_octahedron, analytic_stand_ins_match_the_cpu,
            local_lipschitz_bricks, step_history, derived_retraction);
    };
}

/// The analytic stand-ins: a Gaussian bump in a torus minus a turned box, a radial field in a union
/// of spheres cut by a slab, and the tangle in a pipe along x with a bore turned 30° from z.
pub fn analytic_scenes() -> [(&'static str, Scene); 3] {
    let torus = AnalyticSdf::Torus {
        centre: [0.0; 3],
        major: 0.8,
        minor: 0.35,
    };
    // A box turned 30° about y.
    let (sin, cos) = 30f32.to_radians().sin_cos();
    let cut = AnalyticSdf::OrientedBox {
        centre: [0.6, 0.0, 0.6],
        axes: [[cos, 0.0, -sin], [0.0, 1.0, 0.0], [sin, 0.0, cos]],
        half_extents: [0.4, 0.5, 0.4],
    };
    let gauss = AnalyticValue::Gaussian {
        centre: [0.3, 0.0, 0.0],
        sigma: 0.5,
        amplitude: 2.0,
    };
    let a = Scene::analytic(gauss, torus.difference(cut), 0.8, 33).expect("scene");
    let spheres = AnalyticSdf::Sphere {
        centre: [-0.4, 0.0, 0.0],
        radius: 0.6,
    }
    .union(AnalyticSdf::Sphere {
        centre: [0.4, 0.1, 0.0],
        radius: 0.5,
    })
    .intersection(AnalyticSdf::Box {
        centre: [0.0; 3],
        half_extents: [1.0, 0.45, 1.0],
    });
    let b = Scene::analytic(
        AnalyticValue::Radial {
            centre: [0.0, 0.1, 0.0],
        },
        spheres,
        0.5,
        33,
    )
    .expect("scene");
    let pipe = AnalyticSdf::Cylinder {
        centre: [0.0; 3],
        axis: 0,
        radius: 0.7,
        half_length: 0.9,
    }
    .difference(AnalyticSdf::OrientedCylinder {
        centre: [0.1, 0.0, 0.0],
        axis: [sin, 0.0, cos],
        radius: 0.3,
        half_length: 1.0,
    });
    let c = Scene::analytic(AnalyticValue::Tangle, pipe, -0.2, 33).expect("scene");
    [
        ("gaussian_torus_minus_box", a),
        ("radial_spheres", b),
        ("tangle_in_a_bored_pipe", c),
    ]
}

/// A test's turn on a device the tests of one crate share (so their timings are their own).
pub fn turn(device: &'static Mutex<()>) -> MutexGuard<'static, ()> {
    device.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The device's turn and the renderer `start` makes in it, or `None` where it makes none (the
/// backend is missing; `start` printed the SKIP).
pub fn turn_and<R>(
    device: &'static Mutex<()>,
    start: impl FnOnce() -> Option<R>,
) -> Option<(MutexGuard<'static, ()>, R)> {
    let turn = turn(device);
    start().map(|r| (turn, r))
}

/// A wgpu renderer, or `None` after a loud SKIP ([`skip`]) without an adapter (a failure under
/// `NIF_REQUIRE_GPU=1`); `test` names what did not run. Any other error is a panic.
pub fn wgpu(options: WgpuOptions, test: &str) -> Option<WgpuRenderer> {
    match WgpuRenderer::with_options(options) {
        Ok(r) => Some(r),
        Err(Error::NoAdapter(msg)) => {
            skip("NIF_REQUIRE_GPU", &format!("no GPU adapter ({msg})"), test);
            None
        }
        Err(e) => panic!("creating the wgpu renderer failed: {e}"),
    }
}

/// Where a backend does not start: a failure under `{require}=1`, else a loud SKIP line naming
/// what is missing and which test did not run.
pub fn skip(require: &str, missing: &str, test: &str) {
    if std::env::var(require).is_ok_and(|v| v == "1") {
        panic!("{require}=1 but {missing}");
    }
    // Straight to stderr, not `eprintln!`: libtest hides what a passing test prints that way, and
    // a skip must show.
    let _ = writeln!(
        std::io::stderr(),
        "\n*** SKIP: {missing}; the {test} did not run ***\n"
    );
}
