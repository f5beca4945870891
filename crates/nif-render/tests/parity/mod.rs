//! What the GPU backends' parity tests share (`gpu_parity.rs`, `cuda_parity.rs`): one generic test
//! body ([`check_parity`]) run against any [`Renderer`], the comparison with its tolerances
//! ([`compare`]), the cameras and the scenes.
//!
//! Tolerances (the GPU may fuse multiply-adds and its `sin`/`exp` are not correctly rounded, so a
//! sample within an ulp of the isovalue can fall the other way): hit masks agree on ≥ 99.5 % of
//! pixels, step counts on ≥ 99 %, total queries within 0.5 %, and the mean colour difference on
//! pixels both hit is ≤ 2/255. Each failure names the first pixel that differs.

#![allow(dead_code, unreachable_pub, reason = "each test crate uses a part")]

use nif_core::nets::{DomainNetSpec, ValueNetSpec};
use nif_core::{
    AnalyticSdf, AnalyticValue, Camera, DomainNet, DomainSdf, Normalisation, Scene, ValueField,
    ValueNet, Vec3,
};
use nif_render::cpu::CpuRenderer;
use nif_render::{Frame, MarchMode, RenderSettings, Renderer};

/// The parity tests' cameras.
pub fn cameras(size: u32) -> Vec<Camera> {
    vec![
        Camera::orbit(30.0, 20.0, 3.0, size, size),
        Camera::orbit(-120.0, -35.0, 2.6, size, size),
    ]
}

/// Compares two frames of the same render; `Err` names the first failing pixel.
pub fn compare(cpu: &Frame, gpu: &Frame) -> Result<(), String> {
    let n = cpu.hit.len();
    if gpu.hit.len() != n || (gpu.width, gpu.height) != (cpu.width, cpu.height) {
        return Err(format!(
            "sizes differ: {}×{} vs {}×{}",
            cpu.width, cpu.height, gpu.width, gpu.height
        ));
    }
    let at = |i: usize| (i as u32 % cpu.width, i as u32 / cpu.width);
    let hit_same = cpu.hit.iter().zip(&gpu.hit).filter(|(a, b)| a == b).count();
    let hit_agree = hit_same as f64 / n as f64;
    if hit_agree < 0.995 {
        let i = (0..n).find(|&i| cpu.hit[i] != gpu.hit[i]).unwrap_or(0);
        return Err(format!(
            "hit masks agree on {:.3} % < 99.5 %; first at pixel {:?}: cpu {} gpu {}",
            100.0 * hit_agree,
            at(i),
            cpu.hit[i],
            gpu.hit[i]
        ));
    }
    let steps_same = cpu
        .steps
        .iter()
        .zip(&gpu.steps)
        .filter(|(a, b)| a == b)
        .count();
    let steps_agree = steps_same as f64 / n as f64;
    if steps_agree < 0.99 {
        let i = (0..n).find(|&i| cpu.steps[i] != gpu.steps[i]).unwrap_or(0);
        return Err(format!(
            "step counts agree on {:.3} % < 99 %; first at pixel {:?}: cpu {} gpu {}",
            100.0 * steps_agree,
            at(i),
            cpu.steps[i],
            gpu.steps[i]
        ));
    }
    let q = |f: &Frame| (f.stats.sdf_queries + f.stats.value_queries) as f64;
    let rel = (q(gpu) - q(cpu)).abs() / q(cpu).max(1.0);
    if rel > 0.005 {
        return Err(format!(
            "total queries differ by {:.3} % > 0.5 %: cpu {} gpu {}",
            100.0 * rel,
            q(cpu),
            q(gpu)
        ));
    }
    if cpu.stats.passes.len() != gpu.stats.passes.len() {
        return Err(format!(
            "{} passes vs {}",
            cpu.stats.passes.len(),
            gpu.stats.passes.len()
        ));
    }
    let (mut sum, mut count) = (0.0f64, 0usize);
    let mut worst: Option<(usize, f64)> = None;
    for i in (0..n).filter(|&i| cpu.hit[i] && gpu.hit[i]) {
        let d = (0..3)
            .map(|c| f64::from(cpu.color[i][c].abs_diff(gpu.color[i][c])))
            .sum::<f64>()
            / 3.0;
        sum += d;
        count += 1;
        if d > 0.0 && worst.is_none_or(|(_, w)| d > w) {
            worst = Some((i, d));
        }
    }
    let mean = sum / count.max(1) as f64;
    if mean > 2.0 {
        let (i, d) = worst.unwrap_or((0, 0.0));
        return Err(format!(
            "mean colour difference on hit pixels {mean:.3}/255 > 2/255; worst at pixel {:?}: cpu {:?} gpu {:?} ({d})",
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

/// The generic body: every mode, every camera, the CPU reference against `gpu` (any backend).
pub fn check_parity(
    gpu: &mut dyn Renderer,
    name: &str,
    scene: &Scene,
    size: u32,
    min_hit_fraction: f64,
) {
    let mut cpu = CpuRenderer::new();
    let mut failures = Vec::new();
    for (c, camera) in cameras(size).iter().enumerate() {
        for mode in MarchMode::ALL {
            let settings = RenderSettings::mode(mode);
            let t = std::time::Instant::now();
            let want = cpu.render(scene, camera, &settings).expect("cpu render");
            let cpu_s = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let got = gpu.render(scene, camera, &settings).expect("gpu render");
            let gpu_s = t.elapsed().as_secs_f64();
            let hits = want.stats.hits as f64 / want.stats.pixels as f64;
            assert!(
                hits >= min_hit_fraction,
                "{name}: only {:.1} % of pixels hit from camera {c}",
                100.0 * hits
            );
            let same_steps = want
                .steps
                .iter()
                .zip(&got.steps)
                .filter(|(a, b)| a == b)
                .count();
            eprintln!(
                "{name} camera {c} {:>8} (cpu {cpu_s:.2} s, gpu {gpu_s:.2} s): hits cpu {} gpu {}, \
                 steps equal on {:.3} %, queries cpu {} gpu {}",
                mode.name(),
                want.stats.hits,
                got.stats.hits,
                100.0 * same_steps as f64 / want.steps.len() as f64,
                want.stats.sdf_queries + want.stats.value_queries,
                got.stats.sdf_queries + got.stats.value_queries,
            );
            if let Err(e) = compare(&want, &got) {
                failures.push(format!("{name}, camera {c}, {}: {e}", mode.name()));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} differs from the CPU:\n{}",
        gpu.kind().name(),
        failures.join("\n")
    );
}

/// A normalised scene around a value network: iso at the median of a lattice of values inside
/// the domain, L the largest finite-difference slope on it, δ a 128³ lattice's step.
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
    scene.lipschitz = slope;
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
}

/// The parity scene `name`: the tangle, a value network in the cube, a Fourier value network in
/// a neural octahedron (128²), or `analytic` (the stand-ins of [`analytic_scenes`], 96²).
pub fn cases(name: &str) -> Vec<Case> {
    let case = |name, scene| Case {
        name,
        scene,
        size: 128,
        min_hits: 0.05,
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
        "fourier_value_net_in_a_neural_octahedron" => vec![case(
            "fourier_value_net_in_a_neural_octahedron",
            net_scene(value_net(4, 8, 1, 12), DomainSdf::Net(octahedron_net(13))),
        )],
        _ => analytic_scenes()
            .into_iter()
            .map(|(name, scene)| Case {
                name,
                scene,
                size: 96,
                min_hits: 0.02,
            })
            .collect(),
    }
}

/// One `#[test]` per parity scene, each calling `$check(name, scene, size, min_hits)`.
#[allow(unused_macros, reason = "cuda_host.rs runs the scenes its own way")]
macro_rules! parity_tests {
    ($check:ident) => {
        parity_tests!($check; tangle, value_net_in_the_cube,
            fourier_value_net_in_a_neural_octahedron, analytic_stand_ins_match_the_cpu);
    };
    ($check:ident; $($name:ident),*) => {
        $(
            #[test]
            fn $name() {
                for c in parity::cases(stringify!($name)) {
                    $check(c.name, &c.scene, c.size, c.min_hits);
                }
            }
        )*
    };
}

/// The analytic stand-ins: a Gaussian bump in a torus minus a box, and a radial field in a union
/// of spheres cut by a slab.
pub fn analytic_scenes() -> [(&'static str, Scene); 2] {
    let torus = AnalyticSdf::Torus {
        centre: [0.0; 3],
        major: 0.8,
        minor: 0.35,
    };
    let cut = AnalyticSdf::Box {
        centre: [0.6, 0.0, 0.6],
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
    [("gaussian_torus_minus_box", a), ("radial_spheres", b)]
}
