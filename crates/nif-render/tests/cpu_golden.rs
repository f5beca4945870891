//! Golden hashes of the CPU reference: a fixed set of scenes rendered in every mode, each
//! per-pixel array and the frame's totals hashed, and the hashes compared with those the code
//! produced before step 6 moved the cascade and the ray loop (issue 10: "no behaviour change").
//! A refactoring of the CPU backend, the cascade or the ray loop must leave every one of them
//! as it is; a deliberate change of behaviour updates [`EXPECTED`] in the same commit, and says
//! why.
//!
//! The hashes are of this platform's floating point (`sin`, `exp` from the system's libm), so
//! the comparison runs on x86_64 Linux only; elsewhere the test prints them and passes.
//!
//! `cargo test --profile ci -p nif-render --test cpu_golden -- --nocapture` prints every line.

#![allow(clippy::unwrap_used, reason = "tests")]

use nif_core::nets::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
use nif_core::{Camera, DomainSdf, Normalisation, Scene, ValueField};
use nif_render::cpu::CpuRenderer;
use nif_render::march::{MarchParams, march_ray, sphere_interval};
use nif_render::stability::{
    MissHandDown, bars_camera, overestimating_wall_scene, render_cascade, sub_pixel_bars_scene,
    wall_camera,
};
use nif_render::{Frame, MarchMode, RenderSettings, Renderer, Retraction};

/// FNV-1a, 64 bits: stable across Rust versions, unlike `DefaultHasher`.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
}

fn hash_u32s(v: impl IntoIterator<Item = u32>) -> u64 {
    let mut h = Fnv::new();
    for x in v {
        h.u32(x);
    }
    h.0
}

/// One line: a hash per per-pixel array, then one of the totals (frame and per pass).
fn frame_line(f: &Frame) -> String {
    let color = hash_u32s(f.color.iter().map(|c| u32::from_le_bytes(*c)));
    let depth = hash_u32s(f.depth.iter().map(|d| d.to_bits()));
    let hit = hash_u32s(f.hit.iter().map(|&h| u32::from(h)));
    let steps = hash_u32s(f.steps.iter().copied());
    let sdf = hash_u32s(f.sdf_queries.iter().copied());
    let value = hash_u32s(f.value_queries.iter().copied());
    let s = &f.stats;
    let mut t = Fnv::new();
    for v in [
        s.pixels,
        s.hits,
        s.total_steps,
        s.sdf_queries,
        s.value_queries,
    ] {
        t.u64(v);
    }
    let mut passes = Fnv::new();
    for p in &s.passes {
        passes.u32(p.width);
        passes.u32(p.height);
        for v in [p.hits, p.steps, p.sdf_queries, p.value_queries] {
            passes.u64(v);
        }
    }
    format!(
        "hits {} sdf {} value {} | color {color:016x} depth {depth:016x} hit {hit:016x} \
         steps {steps:016x} sdf {sdf:016x} value {value:016x} totals {:016x} passes {:016x}",
        s.hits, s.sdf_queries, s.value_queries, t.0, passes.0
    )
}

/// A small random scene: a SIREN value net and a ReLU domain net from their initialisers, the
/// domain pulled in to a ball-like blob by the output bias so it has an inside and an outside.
fn random_net_scene() -> Scene {
    let value = ValueNet::init(
        ValueNetSpec {
            fourier: 2,
            width: 8,
            blocks: 1,
            omega0: 30.0,
        },
        7,
    )
    .unwrap();
    let mut domain = DomainNet::init(
        DomainNetSpec {
            hidden_layers: 2,
            width: 8,
        },
        11,
    )
    .unwrap();
    domain.out.bias[0] -= 0.3;
    let scene = Scene {
        value: ValueField::Net(value),
        domain: DomainSdf::Net(domain),
        norm: Normalisation {
            centre: [0.0; 3],
            radius: 1.0,
            vmin: -1.0,
            vmax: 1.0,
        },
        iso: 0.0,
        lipschitz: 8.0,
        step_delta: 1.0 / 64.0,
        bricks: None,
    };
    scene.validate().unwrap();
    scene
}

const W: u32 = 48;
const H: u32 = 40;

/// Every line of the golden table, in order.
fn lines() -> Vec<String> {
    let (wall, _) = overestimating_wall_scene(2.0).unwrap();
    let scenes: Vec<(&str, Scene, Camera)> = vec![
        (
            "tangle",
            Scene::tangle(),
            Camera::orbit(30.0, 20.0, 3.0, W, H),
        ),
        (
            "tangle-inside",
            Scene::tangle(),
            Camera::orbit(-40.0, 10.0, 0.9, W, H),
        ),
        (
            "random-nets",
            random_net_scene(),
            Camera::orbit(-110.0, -35.0, 2.6, W, H),
        ),
        ("bars", sub_pixel_bars_scene().unwrap(), bars_camera(W)),
        ("wall", wall, wall_camera(W)),
    ];
    let mut out = Vec::new();
    let mut cpu = CpuRenderer::new();
    for (name, scene, cam) in &scenes {
        let cam = cam.with_size(W, H);
        for mode in MarchMode::ALL {
            let st = derived(mode);
            let f = cpu.render(scene, &cam, &st).unwrap();
            out.push(format!("{name} {}: {}", mode.name(), frame_line(&f)));
        }
        let variants = [
            ("lod history", history(MarchMode::Lod)),
            ("combined history", history(MarchMode::Combined)),
            (
                "lod literal",
                RenderSettings {
                    retraction: Retraction::Literal,
                    ..RenderSettings::mode(MarchMode::Lod).unclipped()
                },
            ),
            (
                "combined K=3 unrefined",
                RenderSettings {
                    lod_levels: 3,
                    refine_hits: false,
                    ..derived(MarchMode::Combined)
                },
            ),
            (
                "combined kappa 0.5",
                RenderSettings {
                    kappa: Some(0.5),
                    ..derived(MarchMode::Combined)
                },
            ),
        ];
        for (what, st) in variants {
            let f = cpu.render(scene, &cam, &st).unwrap();
            out.push(format!("{name} {what}: {}", frame_line(&f)));
        }
        // The stability suite's cascade, with both hand-down policies.
        for miss in [MissHandDown::Contract, MissHandDown::Handed] {
            let st = derived(MarchMode::Combined);
            let f = render_cascade(scene, &cam, &st, miss).unwrap();
            out.push(format!("{name} cascade {miss:?}: {}", frame_line(&f)));
        }
        // One-lane marches (`march_ray`) of every 7th pixel, baseline at a fine step.
        let mut params = MarchParams::new(
            scene,
            &RenderSettings::mode(MarchMode::Baseline).unclipped(),
        )
        .unwrap();
        params.delta /= 4.0;
        params.max_steps *= 4;
        let basis = cam.basis();
        let mut h = Fnv::new();
        for i in (0..W * H).step_by(7) {
            let dir = cam.ray_dir(&basis, (i % W) as f32 + 0.5, (i / W) as f32 + 0.5);
            let Some((t0, t1)) = sphere_interval(cam.eye, dir) else {
                continue;
            };
            let r = march_ray(scene, &params, cam.eye, dir, t0, t1);
            for v in [r.t, r.t_hit, r.slope, r.prev_r, r.prev_t] {
                h.u32(v.to_bits());
            }
            h.u32(r.steps);
            h.u32(r.value_queries);
            h.u32(r.status as u32);
        }
        out.push(format!("{name} march_ray: {:016x}", h.0));
        // The default settings, whose box clip applies where the domain is a box.
        if MarchParams::new(scene, &RenderSettings::default())
            .unwrap()
            .clip_box
            .is_some()
        {
            for mode in MarchMode::ALL {
                let f = cpu
                    .render(scene, &cam, &RenderSettings::mode(mode))
                    .unwrap();
                out.push(format!(
                    "{name} clipped {}: {}",
                    mode.name(),
                    frame_line(&f)
                ));
            }
            for mode in [MarchMode::Lod, MarchMode::Combined] {
                let st = RenderSettings {
                    box_clip: nif_render::BoxClip::Shown,
                    ..RenderSettings::mode(mode)
                };
                let f = cpu.render(scene, &cam, &st).unwrap();
                out.push(format!(
                    "{name} clipped shown {}: {}",
                    mode.name(),
                    frame_line(&f)
                ));
            }
        }
    }
    out
}

/// The settings of `mode` with the derived retraction (the default before the step history),
/// a box domain sphere traced (the default before the box clip).
fn derived(mode: MarchMode) -> RenderSettings {
    RenderSettings {
        retraction: Retraction::Derived,
        ..RenderSettings::mode(mode).unclipped()
    }
}

/// The settings of `mode` with the step history, a box domain sphere traced.
fn history(mode: MarchMode) -> RenderSettings {
    RenderSettings {
        retraction: Retraction::History,
        ..RenderSettings::mode(mode).unclipped()
    }
}

/// What the code produced before step 6 (commit 6fc51e0). One change since, on purpose: the
/// stability suite's cascade (`render_cascade`) used to be a second copy of the CPU's that left
/// [`nif_render::FrameStats::passes`] empty; it is now the CPU renderer's one cascade with a
/// hand-down policy, so its frames carry the per-pass totals too (the `passes` hash of its lines,
/// the same as the CPU renderer's lines for [`MissHandDown::Contract`]). Every per-pixel hash and
/// every frame total is as it was.
///
/// Step 7 changed the networks' arithmetic on purpose (issue 11): the layers sum with fused
/// multiply-adds (`nif-kernels`' panel kernel), the sines are `nif-kernels`' polynomial instead
/// of libm's, and the Fourier features come from the double-angle recurrence. Re-recorded from
/// `--nocapture`: only the `random-nets` lines changed, and in them only depths, one colour hash
/// (`combined K=3 unrefined`, whose hits are not refined) and the `march_ray` hash; every hit
/// mask, step count, query count and frame total is as it was. The analytic scenes' lines are
/// untouched.
///
/// Step 8 (issue 12 item 5) changed the march on purpose: where a ray enters or leaves the
/// domain it places a sample on the wall first (`RenderSettings::wall_search`, default 2 SDF
/// queries), so hits, steps and queries change wherever rays cross the domain's wall.
/// Re-recorded from `--nocapture`.
///
/// Step 8 (issue 12, item 3) changed the cascade on purpose: it falls back to one pass from the
/// sphere entry where its coarsest pass predicts that the rest cannot pay
/// (`LodCascade::falls_back`). Re-recorded together with the wall search above: the cascade
/// frames that fall back show the one-pass mode's picture at the coarsest pass's cost more
/// (`tangle lod` 39,154 SDF queries against `baseline`'s 38,492, 47,812 before either change;
/// `wall lod` 1,443 against 1,420).
///
/// Step 8 (issue 12, item 2) added the step history (`Retraction::History`, not the default):
/// every line above is unchanged; the `lod history` and `combined history` lines are new,
/// recorded from `--nocapture`.
///
/// The fall-back's history prediction from the coarsest rays' probed covers (issue 12) changed
/// the decision of five history lines on purpose, and only those: the tangle's now fall back
/// (`tangle lod history` 39,154 SDF queries, the `tangle lod` line's, against 49,755 going on),
/// the random nets' go on cheaper (20,413 against 23,489; 11,729 against 12,898), and
/// `tangle-inside combined history` costs 4.9 % more queries in all (a wrong call at 48×40).
///
/// The inside skip (issue 12, `RenderSettings::inside_skip`, on by default) spares the SDF
/// query of every sample within the ball `κ·|s|` of the ray's last queried inside sample.
/// Re-recorded from `--nocapture`: the SDF counts and step hashes fell (`tangle baseline`
/// 38,492 → 14,410, `tangle-inside combined` 31,663 → 6,931, `random-nets combined` 12,380 →
/// 7,345, the `wall` lines without hits unchanged), the `march_ray` hashes with them; every
/// colour, depth, hit and per-pixel value-query hash is as it was, except two frames whose
/// cascade now falls back to one pass, its coarsest pass predicting that the rest no longer
/// pays: `tangle combined K=3 unrefined` (41,098 → 27,275 queries, one hit more, unrefined
/// depths of the one-pass march) and `wall combined kappa 0.5` (14,609 → 12,038, the same hits,
/// depths within 1.5e-5).
///
/// The box clip (issue 12, `RenderSettings::box_clip`, `all` by default) clips the rays of
/// every pass (`shown`: of the shown pass only) to a box domain, which then queries no SDF.
/// Every line above renders with it off (`unclipped`) and is as it was, bit for bit; the
/// `clipped` lines are new, recorded from `--nocapture`: the default settings, and `shown`
/// for the cascade modes, on the two scenes whose domain is a box (the tangle's cube). Every hit mask is that of the sphere-traced one-pass
/// frames (`tangle` 459 hits, `tangle-inside` 1,822), where the sphere-traced cascade frames
/// of `tangle-inside` lost 7 (1,815).
const EXPECTED: &str = "\
tangle baseline: hits 459 sdf 14410 value 32330 | color f506b439a26dfd17 depth eff7710088cef490 hit 2d9d100ee505e184 steps a44538c99b166a77 sdf a44538c99b166a77 value 40f5b6caf27b0847 totals 39dcf407c81c3848 passes b3d6aaebb51ac9b5
tangle adaptive: hits 459 sdf 12130 value 13614 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps a0a6d080c2fc149f sdf a0a6d080c2fc149f value f1da3f5ff2f51bff totals 49571a0412ccc4e1 passes 6c07e94e5b1b61bc
tangle lod: hits 459 sdf 14650 value 32846 | color f506b439a26dfd17 depth eff7710088cef490 hit 2d9d100ee505e184 steps a44538c99b166a77 sdf a44538c99b166a77 value 40f5b6caf27b0847 totals 23b288d3a8af2702 passes 2e5a93285bc62519
tangle combined: hits 459 sdf 12340 value 13809 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps a0a6d080c2fc149f sdf a0a6d080c2fc149f value f1da3f5ff2f51bff totals 301e7a139f2638fa passes 38cdab8200383aad
tangle lod history: hits 459 sdf 14650 value 32962 | color f506b439a26dfd17 depth eff7710088cef490 hit 2d9d100ee505e184 steps a44538c99b166a77 sdf a44538c99b166a77 value 40f5b6caf27b0847 totals 14d761c5a38bb10e passes 918ab28066d118cd
tangle combined history: hits 459 sdf 12340 value 13924 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps a0a6d080c2fc149f sdf a0a6d080c2fc149f value f1da3f5ff2f51bff totals ea78eaba29fbc2e6 passes b8c360e515bd9187
tangle lod literal: hits 440 sdf 12443 value 35393 | color 6b8a49a01f52a69a depth 1af1395a859fb1ea hit d38dedef2bdb0725 steps afaa0d0e773fd30c sdf afaa0d0e773fd30c value 57ddda314adb57d7 totals cbae177564a382fc passes 343e0cc3cbb554a5
tangle combined K=3 unrefined: hits 459 sdf 12935 value 14340 | color 168817e9f2144e1d depth ef1d75a8539ba8e7 hit 2d9d100ee505e184 steps a0a6d080c2fc149f sdf a0a6d080c2fc149f value f1da3f5ff2f51bff totals d587c5e00530f5a0 passes ce7054585b1669ba
tangle combined kappa 0.5: hits 459 sdf 20997 value 13812 | color 516a8cb53773fe85 depth 8e31ae3df2155851 hit 2d9d100ee505e184 steps df5ff2dc336f400d sdf df5ff2dc336f400d value e22c2ef237b1736f totals 1085ad08213f3b7f passes a84469fc6a1635f8
tangle cascade Contract: hits 459 sdf 12340 value 13809 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps a0a6d080c2fc149f sdf a0a6d080c2fc149f value f1da3f5ff2f51bff totals 301e7a139f2638fa passes 38cdab8200383aad
tangle cascade Handed: hits 459 sdf 12340 value 13809 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps a0a6d080c2fc149f sdf a0a6d080c2fc149f value f1da3f5ff2f51bff totals 301e7a139f2638fa passes 38cdab8200383aad
tangle march_ray: 9b9d417ae7325e8e
tangle clipped baseline: hits 459 sdf 0 value 32336 | color 9628694d2f72ac1e depth 7953159598dd0e08 hit 2d9d100ee505e184 steps 282e145144b17b25 sdf 282e145144b17b25 value f54ff1d7f8d8a077 totals 8e779c2fefb43972 passes 422d29aa34a9827f
tangle clipped adaptive: hits 459 sdf 0 value 13619 | color 516a8cb53773fe85 depth c156d328b6cb97d1 hit 2d9d100ee505e184 steps 282e145144b17b25 sdf 282e145144b17b25 value f3c332c8784c6c7c totals 920c9748d6c73b3c passes 683c78933895a681
tangle clipped lod: hits 459 sdf 0 value 32852 | color 9628694d2f72ac1e depth 7953159598dd0e08 hit 2d9d100ee505e184 steps 282e145144b17b25 sdf 282e145144b17b25 value f54ff1d7f8d8a077 totals ea2f680ddc56355c passes b57f6fabb02ca713
tangle clipped combined: hits 459 sdf 0 value 13815 | color 516a8cb53773fe85 depth c156d328b6cb97d1 hit 2d9d100ee505e184 steps 282e145144b17b25 sdf 282e145144b17b25 value f3c332c8784c6c7c totals 1f791de2a75d65a8 passes 90ec8932c7586687
tangle clipped shown lod: hits 459 sdf 240 value 32968 | color 9628694d2f72ac1e depth 7953159598dd0e08 hit 2d9d100ee505e184 steps 282e145144b17b25 sdf 282e145144b17b25 value f54ff1d7f8d8a077 totals 331f6405d1542840 passes ebe1f0617cb28567
tangle clipped shown combined: hits 459 sdf 210 value 13929 | color 516a8cb53773fe85 depth c156d328b6cb97d1 hit 2d9d100ee505e184 steps 282e145144b17b25 sdf 282e145144b17b25 value f3c332c8784c6c7c totals a47c5244cb91bd27 passes 1ad67dbafa0bf972
tangle-inside baseline: hits 1822 sdf 25536 value 94082 | color e82312e75ca75c18 depth 887890bdbb704cb2 hit 0add1718d0180225 steps 39452a783b3e8871 sdf 39452a783b3e8871 value 4536204622f0048e totals 4b06fe6a09179da9 passes ad2ffcef3a509314
tangle-inside adaptive: hits 1822 sdf 20103 value 47574 | color 2700315e75f84cc1 depth 4c9880460de607fb hit 0add1718d0180225 steps d64bd1ac149f6c42 sdf d64bd1ac149f6c42 value 0d73acc2c23df82d totals e8ea71a24e6c8142 passes 4bcd36c64af833a3
tangle-inside lod: hits 1815 sdf 7847 value 60755 | color 3d8a0bf909af7de0 depth 8183b03ace46058c hit 9fd1396fb08e7c44 steps 052d0185c5ec972d sdf 052d0185c5ec972d value e80106a5f73276c2 totals 49534b136fed9102 passes e893ce6f451405be
tangle-inside combined: hits 1815 sdf 6931 value 40858 | color 85c7523d165eefae depth c94396e46007955f hit 9fd1396fb08e7c44 steps 2d1618405139b744 sdf 2d1618405139b744 value e7e326b4acf9a244 totals 8bdd2139ed7997b5 passes 08046c607f20cb53
tangle-inside lod history: hits 1822 sdf 8053 value 82633 | color 7db59bd9a5e58e2c depth 559e36d54fcef7fd hit 0add1718d0180225 steps 58043ac21b5e8c8e sdf 58043ac21b5e8c8e value 30044ee4875f4fff totals ae9090dd79e558b9 passes 39a715ecbeb7ca9e
tangle-inside combined history: hits 1822 sdf 7368 value 50674 | color 39b58d49f9b48e58 depth fa0b9429c7949645 hit 0add1718d0180225 steps a844f78ec4f4bd2b sdf a844f78ec4f4bd2b value 9cbb182b6b17999a totals 23e6e459ac18a25e passes 7e01c5ff439fdaf6
tangle-inside lod literal: hits 1807 sdf 4096 value 39093 | color db94410e41a5c1ee depth b0ff61694925ec8d hit 0b7d63954bc00974 steps 2c3d1bfd753958aa sdf 2c3d1bfd753958aa value aa844975398fa93e totals c691bf04016d28fb passes d09643bda4d9f252
tangle-inside combined K=3 unrefined: hits 1820 sdf 7190 value 41522 | color 7af611e7cf74af71 depth 53ba02d68659578e hit 0e838a6aed6fb6a5 steps b70c969cf967995b sdf b70c969cf967995b value 237625fb73eab0b3 totals f912d0d276963151 passes f0a45558128bfe3d
tangle-inside combined kappa 0.5: hits 1815 sdf 10126 value 40858 | color 57ac1b06e7b33c1d depth d6d908b052a6e87d hit 9fd1396fb08e7c44 steps f457c7bf7b9b50a1 sdf f457c7bf7b9b50a1 value ab94cf668c690764 totals 16de94b32f73f9e5 passes ff6f242e9084e9cf
tangle-inside cascade Contract: hits 1815 sdf 6931 value 40858 | color 85c7523d165eefae depth c94396e46007955f hit 9fd1396fb08e7c44 steps 2d1618405139b744 sdf 2d1618405139b744 value e7e326b4acf9a244 totals 8bdd2139ed7997b5 passes 08046c607f20cb53
tangle-inside cascade Handed: hits 1822 sdf 20422 value 48215 | color 2700315e75f84cc1 depth 4c9880460de607fb hit 0add1718d0180225 steps d64bd1ac149f6c42 sdf d64bd1ac149f6c42 value 0d73acc2c23df82d totals 2cd92fa3dc873740 passes d66a3802f82e03a7
tangle-inside march_ray: 0b0817d93314c720
tangle-inside clipped baseline: hits 1822 sdf 0 value 94100 | color e82312e75ca75c18 depth 7e1232994f421fa6 hit 0add1718d0180225 steps 282e145144b17b25 sdf 282e145144b17b25 value 6962c0ed26c8a25c totals 75b3c8f525cb2fdb passes ad90fd5cb855a59e
tangle-inside clipped adaptive: hits 1822 sdf 0 value 47574 | color d6d870be651f7503 depth 0028afaae44bcaef hit 0add1718d0180225 steps 282e145144b17b25 sdf 282e145144b17b25 value 0d73acc2c23df82d totals a6d6a079b5abb75e passes 297c63d4927d279f
tangle-inside clipped lod: hits 1822 sdf 0 value 83036 | color 2f91de0ad958476f depth 610be80b2a55d7d6 hit 0add1718d0180225 steps 282e145144b17b25 sdf 282e145144b17b25 value 76d08ee6487e23c4 totals 87d8c421e52f7b0e passes 5b08e56ede47ab70
tangle-inside clipped combined: hits 1822 sdf 0 value 48215 | color d6d870be651f7503 depth 0028afaae44bcaef hit 0add1718d0180225 steps 282e145144b17b25 sdf 282e145144b17b25 value 0d73acc2c23df82d totals 3ac54d5491c01fa4 passes 735b4d7603ee2963
tangle-inside clipped shown lod: hits 1822 sdf 3396 value 82633 | color 7db59bd9a5e58e2c depth 559e36d54fcef7fd hit 0add1718d0180225 steps 282e145144b17b25 sdf 282e145144b17b25 value 30044ee4875f4fff totals 5a2974a50dc02471 passes e0b4c9bd0cfb6822
tangle-inside clipped shown combined: hits 1822 sdf 2940 value 50674 | color 39b58d49f9b48e58 depth fa0b9429c7949645 hit 0add1718d0180225 steps 282e145144b17b25 sdf 282e145144b17b25 value 9cbb182b6b17999a totals c1c8d4882ee836d6 passes d8b4999ef32d5926
random-nets baseline: hits 1055 sdf 8617 value 22012 | color 93aca2868dc37574 depth e78f184b950f62e2 hit 17315ff4a1dba984 steps 7224a8db183b3ed4 sdf 7224a8db183b3ed4 value f134c13914965229 totals 98598a8e448c3434 passes 10f75481be740785
random-nets adaptive: hits 1053 sdf 7661 value 13438 | color 6b1b1d92f556a375 depth 2553a0db8891a386 hit 91f5600fa13768d4 steps 312384c0f8c83536 sdf 312384c0f8c83536 value 363ab565c6346e39 totals 7b1cd2cea79d6847 passes 74555d53a3635822
random-nets lod: hits 1055 sdf 8138 value 25043 | color db9cd81817571db1 depth 2097581b0e511494 hit 17315ff4a1dba984 steps c47704ef123980b1 sdf c47704ef123980b1 value 40c6185bd62f3b5b totals bc74b66ab764313f passes ca9001d8080ef3cf
random-nets combined: hits 1052 sdf 7345 value 15145 | color 244652acdc42f471 depth 4b25df7754bff603 hit b73f73845e1d93a5 steps fd2c7368ee336dcc sdf fd2c7368ee336dcc value 8ed966a89433a53b totals 9870507e0b5c0238 passes 819c51f60c081597
random-nets lod history: hits 1055 sdf 8765 value 22259 | color 93aca2868dc37574 depth e78f184b950f62e2 hit 17315ff4a1dba984 steps 7224a8db183b3ed4 sdf 7224a8db183b3ed4 value f134c13914965229 totals 30e516d4e201b52e passes 634d3a4bfe2b80d4
random-nets combined history: hits 1053 sdf 7787 value 13563 | color 6b1b1d92f556a375 depth 2553a0db8891a386 hit 91f5600fa13768d4 steps 312384c0f8c83536 sdf 312384c0f8c83536 value 363ab565c6346e39 totals ee19523ee577bc02 passes eeb99b3620f003dd
random-nets lod literal: hits 1028 sdf 5331 value 22624 | color 9043b1b74c1ef4e9 depth 3175cc1cdcc45ad3 hit 527863302c6907d5 steps a7e1c6f369cc13ee sdf a7e1c6f369cc13ee value 49e23121a8a5d50f totals a293b21dacea2448 passes 6482a7198dd4d0d8
random-nets combined K=3 unrefined: hits 1052 sdf 7156 value 15024 | color 9fbfbb5964d69da2 depth 37753421b21b7dcb hit b73f73845e1d93a5 steps 0bf80c4a5f009e5c sdf 0bf80c4a5f009e5c value 48969111a52e0faa totals 4f1f80b919205b36 passes ba3d8e514fc9914a
random-nets combined kappa 0.5: hits 1054 sdf 9777 value 15192 | color 7046f1702bd43a5f depth 9a0df8325fa24f26 hit 1ec7c10c77ce8e25 steps e0b4bafc1d5b4651 sdf e0b4bafc1d5b4651 value b8eb30c86ba85b99 totals 3064aa2a9dcadb23 passes 9e3e0f8ce3a54e3c
random-nets cascade Contract: hits 1052 sdf 7345 value 15145 | color 244652acdc42f471 depth 4b25df7754bff603 hit b73f73845e1d93a5 steps fd2c7368ee336dcc sdf fd2c7368ee336dcc value 8ed966a89433a53b totals 9870507e0b5c0238 passes 819c51f60c081597
random-nets cascade Handed: hits 1052 sdf 7436 value 15191 | color 46c9b9d1a05c6a2d depth bd2b92f5118793af hit b73f73845e1d93a5 steps e678390a9c8aec57 sdf e678390a9c8aec57 value 97fba69c85894af3 totals 58b514de2c051952 passes b365c3b5fa4be02f
random-nets march_ray: 4e824e1fb7788afd
bars baseline: hits 184 sdf 13476 value 14552 | color 1a0329386870b05d depth 2c15a1fb0bd9c953 hit 8b927c6f29133765 steps 23fa70f1a43ee905 sdf 23fa70f1a43ee905 value 1c3b01607ddf1b65 totals 9f3df4d301a76410 passes c5ac03857b365095
bars adaptive: hits 184 sdf 10788 value 2720 | color 1a0329386870b05d depth 07d0bbe3cecc9f67 hit 8b927c6f29133765 steps fe4eeebdc985f605 sdf fe4eeebdc985f605 value ced61152e09a1c65 totals 027d2433b7367476 passes cd9a1fc4918bf667
bars lod: hits 172 sdf 9412 value 15948 | color 08be15ff1ad68ced depth 1fddcd8cac57f039 hit b3622c67255b62c5 steps f5c7f356e8df0e25 sdf f5c7f356e8df0e25 value 4629f4b5e63fd1a5 totals d122a61c7ddfbfd2 passes ea7a4069bd4f193b
bars combined: hits 172 sdf 7654 value 2934 | color 08be15ff1ad68ced depth e13e8f045776168d hit b3622c67255b62c5 steps f70d553aa6fa2a85 sdf f70d553aa6fa2a85 value 7b048814a9095a45 totals 36f3cf2a49896a63 passes 80ccc1716201e51c
bars lod history: hits 184 sdf 13612 value 14752 | color 1a0329386870b05d depth 2c15a1fb0bd9c953 hit 8b927c6f29133765 steps 23fa70f1a43ee905 sdf 23fa70f1a43ee905 value 1c3b01607ddf1b65 totals 1d80397be77e1fc3 passes 874b22d7417c558c
bars combined history: hits 184 sdf 11234 value 3146 | color 1a0329386870b05d depth 0190de0628e4f3a0 hit 8b927c6f29133765 steps aeb54a31cb5e26a5 sdf aeb54a31cb5e26a5 value 65b2c487e6026625 totals 83f9e477fe023b32 passes db984c5c2bb5a5a1
bars lod literal: hits 140 sdf 6444 value 11828 | color faaf50d8e83f7375 depth a78a9045abb00e93 hit d69bc0db2f1eabc5 steps 9eff43a6a89db1c5 sdf 9eff43a6a89db1c5 value b9c7192d12fa6365 totals 31b086da1e17234a passes 3ffd553b8ed3250c
bars combined K=3 unrefined: hits 172 sdf 7544 value 2916 | color ccca62d597f5621d depth b48256d6428b2c56 hit b3622c67255b62c5 steps f70d553aa6fa2a85 sdf f70d553aa6fa2a85 value 7b048814a9095a45 totals de0c3c02af9d3f69 passes 12db6015e3dd42f7
bars combined kappa 0.5: hits 172 sdf 13682 value 2934 | color 08be15ff1ad68ced depth 03a30b125e4e74dd hit b3622c67255b62c5 steps de828a15b28ec805 sdf de828a15b28ec805 value 7b048814a9095a45 totals 55a9caf6948afa8b passes 50205f1e6d8ca3b4
bars cascade Contract: hits 172 sdf 7654 value 2934 | color 08be15ff1ad68ced depth e13e8f045776168d hit b3622c67255b62c5 steps f70d553aa6fa2a85 sdf f70d553aa6fa2a85 value 7b048814a9095a45 totals 36f3cf2a49896a63 passes 80ccc1716201e51c
bars cascade Handed: hits 184 sdf 10898 value 2738 | color 1a0329386870b05d depth 07d0bbe3cecc9f67 hit 8b927c6f29133765 steps fe4eeebdc985f605 sdf fe4eeebdc985f605 value ced61152e09a1c65 totals e88c9718dca240fc passes 4ad254f2bb704400
bars march_ray: cb680f76ec34ce69
wall baseline: hits 0 sdf 1420 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 68f707aa349b91d8 passes 51cea5e30017b015
wall adaptive: hits 0 sdf 1420 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 68f707aa349b91d8 passes 51cea5e30017b015
wall lod: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall lod history: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined history: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall lod literal: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined K=3 unrefined: hits 0 sdf 1501 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 84d7cecc41fb8ea4 passes b6d016e4d51b7a0b
wall combined kappa 0.5: hits 783 sdf 4938 value 7100 | color 528ddae7ce899963 depth 37a4aafbf667b462 hit 02c5e7598c6cd774 steps 0f595fe4b54e77a2 sdf 0f595fe4b54e77a2 value e765d01e8e51e0ce totals c34e40221de94fdf passes fb92788c88a83b0a
wall cascade Contract: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall cascade Handed: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall march_ray: 072c3ab4135d9c78
";

#[test]
fn cpu_frames_are_bit_identical_to_the_golden_hashes() {
    let got = lines();
    for l in &got {
        println!("{l}");
    }
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        eprintln!("golden hashes are of x86_64 Linux; not compared here");
        return;
    }
    let want: Vec<&str> = EXPECTED.lines().filter(|l| !l.is_empty()).collect();
    assert_eq!(got.len(), want.len(), "number of golden lines");
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(g, w, "golden hash changed");
    }
}

/// The random-net scene (Fourier features, FMA panel kernels, vectorised sines) through the
/// per-thread ray pools: every per-pixel array the same on 1, 2 and 3 threads, at a size whose
/// passes leave ragged tiles and part-filled pools.
#[test]
fn neural_frames_are_bit_identical_across_thread_counts() {
    let scene = random_net_scene();
    let cam = Camera::orbit(-110.0, -35.0, 2.6, 72, 56);
    let on = |threads: usize, mode: MarchMode| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                CpuRenderer::new()
                    .render(&scene, &cam, &RenderSettings::mode(mode))
                    .unwrap()
            })
    };
    for mode in [MarchMode::Baseline, MarchMode::Combined] {
        let one = on(1, mode);
        assert!(one.stats.hits > 100, "{mode:?}: the blob should show");
        for threads in [2, 3] {
            let f = on(threads, mode);
            assert_eq!(
                frame_line(&f),
                frame_line(&one),
                "{mode:?} on {threads} threads"
            );
            assert_eq!(f.color, one.color, "{mode:?} colour on {threads} threads");
            assert_eq!(f.steps, one.steps, "{mode:?} steps on {threads} threads");
        }
    }
}
