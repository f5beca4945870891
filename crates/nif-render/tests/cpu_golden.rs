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
            let st = RenderSettings::mode(mode);
            let f = cpu.render(scene, &cam, &st).unwrap();
            out.push(format!("{name} {}: {}", mode.name(), frame_line(&f)));
        }
        let variants = [
            (
                "lod literal",
                RenderSettings {
                    retraction: Retraction::Literal,
                    ..RenderSettings::mode(MarchMode::Lod)
                },
            ),
            (
                "combined K=3 unrefined",
                RenderSettings {
                    lod_levels: 3,
                    refine_hits: false,
                    ..RenderSettings::mode(MarchMode::Combined)
                },
            ),
            (
                "combined kappa 0.5",
                RenderSettings {
                    kappa: Some(0.5),
                    ..RenderSettings::mode(MarchMode::Combined)
                },
            ),
        ];
        for (what, st) in variants {
            let f = cpu.render(scene, &cam, &st).unwrap();
            out.push(format!("{name} {what}: {}", frame_line(&f)));
        }
        // The stability suite's cascade, with both hand-down policies.
        for miss in [MissHandDown::Contract, MissHandDown::Handed] {
            let st = RenderSettings::mode(MarchMode::Combined);
            let f = render_cascade(scene, &cam, &st, miss).unwrap();
            out.push(format!("{name} cascade {miss:?}: {}", frame_line(&f)));
        }
        // One-lane marches (`march_ray`) of every 7th pixel, baseline at a fine step.
        let mut params =
            MarchParams::new(scene, &RenderSettings::mode(MarchMode::Baseline)).unwrap();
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
    }
    out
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
/// Step 8 (issue 12, item 3) changed the cascade on purpose: it falls back to one pass from the
/// sphere entry where its coarsest pass predicts that the rest cannot pay
/// (`LodCascade::falls_back`). Re-recorded: the 20 lines of cascade modes whose frames fall
/// back changed (they now equal the one-pass mode's pictures, at pass 0's cost more: e.g.
/// `tangle lod` 47,812 → 38,419 SDF queries against `baseline`'s 37,764, `bars combined` 164 →
/// 180 hits, the adaptive mode's); the one-pass modes and the cascades that go on are as they
/// were.
const EXPECTED: &str = "\
tangle baseline: hits 458 sdf 37764 value 32152 | color c0801d1dfeaa2ee0 depth 05a88cb12bdb6402 hit b56868f622f220b5 steps e6272e4b9ad9e6d2 sdf e6272e4b9ad9e6d2 value 0a2fcecbad7975d5 totals f2375aae9c76c476 passes daacedeba71b8a2b
tangle adaptive: hits 457 sdf 18861 value 13437 | color 15bb683ea96b766b depth 2182a09e16c41d8b hit 8d96353656147cc4 steps 5440171bf587ca1a sdf 5440171bf587ca1a value f462faea65d24c0a totals 2769a5089d0aead3 passes 633b0eab6cbd6902
tangle lod: hits 458 sdf 38419 value 32663 | color c0801d1dfeaa2ee0 depth 05a88cb12bdb6402 hit b56868f622f220b5 steps e6272e4b9ad9e6d2 sdf e6272e4b9ad9e6d2 value 0a2fcecbad7975d5 totals e2a1ecd12dbe85cf passes 80a3a683081d3bbc
tangle combined: hits 457 sdf 19187 value 13629 | color 15bb683ea96b766b depth 2182a09e16c41d8b hit 8d96353656147cc4 steps 5440171bf587ca1a sdf 5440171bf587ca1a value f462faea65d24c0a totals 7a0e5be80deef878 passes 1014aae42f3a61b0
tangle lod literal: hits 440 sdf 40957 value 35925 | color 6978f608e714de6e depth 6a25d58da96f19b8 hit 694e238899c14255 steps eeab633bbc3c1c50 sdf eeab633bbc3c1c50 value d82370f1035c094c totals ac06f863ff6fc2ca passes 10df0361d4bc0697
tangle combined K=3 unrefined: hits 457 sdf 20165 value 14185 | color 8e6d20da7e7dcdfd depth f76dd42191a90b03 hit 8d96353656147cc4 steps 5440171bf587ca1a sdf 5440171bf587ca1a value f462faea65d24c0a totals dc6a690fa5540f52 passes 305131f5abd967b5
tangle combined kappa 0.5: hits 458 sdf 26680 value 13698 | color 1e183a9f73048f3a depth a174eddb5fda527b hit b56868f622f220b5 steps 9e48435f4048beb2 sdf 9e48435f4048beb2 value ecb115760458e145 totals 505565f5066cc488 passes c5b5d59d28af09d1
tangle cascade Contract: hits 457 sdf 19187 value 13629 | color 15bb683ea96b766b depth 2182a09e16c41d8b hit 8d96353656147cc4 steps 5440171bf587ca1a sdf 5440171bf587ca1a value f462faea65d24c0a totals 7a0e5be80deef878 passes 1014aae42f3a61b0
tangle cascade Handed: hits 457 sdf 19187 value 13629 | color 15bb683ea96b766b depth 2182a09e16c41d8b hit 8d96353656147cc4 steps 5440171bf587ca1a sdf 5440171bf587ca1a value f462faea65d24c0a totals 7a0e5be80deef878 passes 1014aae42f3a61b0
tangle march_ray: 4c25789839204bf3
tangle-inside baseline: hits 1822 sdf 91974 value 92963 | color 6011716e3809aee3 depth a841e2914d5f2914 hit 0add1718d0180225 steps ff8fc90166288b3b sdf ff8fc90166288b3b value 1a3b9e0b5e5e1aaa totals 13e8b9eb71654f20 passes ccaac7e7caa7d125
tangle-inside adaptive: hits 1822 sdf 46046 value 47314 | color eb2e7fa7504acc64 depth 5edc0fec36c0ef2d hit 0add1718d0180225 steps 15d6938e2862a30b sdf 15d6938e2862a30b value 5658fcdaf3a0da91 totals cf8fff50db450941 passes b6627e3b2eb88b3c
tangle-inside lod: hits 1815 sdf 51286 value 60576 | color a636a88ca533b278 depth b86ecd7ee856d3fb hit 9fd1396fb08e7c44 steps 412c4a390978e2d3 sdf 412c4a390978e2d3 value bece61e4c2bd726e totals 6e864ed129d1c3e2 passes ccfd67258c2a5064
tangle-inside combined: hits 1815 sdf 31394 value 40779 | color 35ed041d2cad692b depth 73fa6dd1a19601d9 hit 9fd1396fb08e7c44 steps 9e6b8251c45c5a9d sdf 9e6b8251c45c5a9d value 59bf6dec99c4c539 totals 0dd18840a19997c8 passes 748d163e795e40cd
tangle-inside lod literal: hits 1803 sdf 29123 value 39240 | color edbf3a2be53c1d7e depth 8dc5b3fe5ea697cc hit b18fca93ce779de4 steps d27dd4526cc1bc87 sdf d27dd4526cc1bc87 value d216da1d8f11694c totals 066424849e04c64d passes 2ab1a07353490589
tangle-inside combined K=3 unrefined: hits 1820 sdf 32125 value 41379 | color e5f9d8468121ceb5 depth 20f5373801343893 hit 0e838a6aed6fb6a5 steps 24e470c664d9c912 sdf 24e470c664d9c912 value fa7000ef90ca4105 totals 2882021b604e4d21 passes 0af1dcd02c21d0d7
tangle-inside combined kappa 0.5: hits 1815 sdf 32276 value 40776 | color b8b09dab114bf7d8 depth 73880f09690b7108 hit 9fd1396fb08e7c44 steps 1285aad1fa59dc56 sdf 1285aad1fa59dc56 value 9b44bbd87051b0ce totals b9171e5f8c31a977 passes eb59c0c73b7b7da6
tangle-inside cascade Contract: hits 1815 sdf 31394 value 40779 | color 35ed041d2cad692b depth 73fa6dd1a19601d9 hit 9fd1396fb08e7c44 steps 9e6b8251c45c5a9d sdf 9e6b8251c45c5a9d value 59bf6dec99c4c539 totals 0dd18840a19997c8 passes 748d163e795e40cd
tangle-inside cascade Handed: hits 1822 sdf 46837 value 47953 | color eb2e7fa7504acc64 depth 5edc0fec36c0ef2d hit 0add1718d0180225 steps 15d6938e2862a30b sdf 15d6938e2862a30b value 5658fcdaf3a0da91 totals e080580ff423f39f passes 5993388169d83d3e
tangle-inside march_ray: 7822fe4d07acc945
random-nets baseline: hits 1037 sdf 18576 value 21745 | color 6659483bc3136a46 depth 841b5e54b4aeb149 hit 0b26ad2c8ea12854 steps b1bb76db94fe6c2b sdf b1bb76db94fe6c2b value 822fc652bde6ced8 totals d53859fd64d36864 passes 8949b7bbf98f99d1
random-nets adaptive: hits 1036 sdf 10087 value 13250 | color f224ee8d00ed8034 depth 99b18e9452b15a29 hit c22ee3022093eef5 steps ff63d9cbdd8fb9a4 sdf ff63d9cbdd8fb9a4 value 79d3e4a6a951c211 totals 5e5f9658107a3fbb passes 53f17f9383082346
random-nets lod: hits 1052 sdf 20516 value 24518 | color 3d7db24df42f3e83 depth 3a84bf58590f4da6 hit 267821dda9e95505 steps 2eff5e9b990ed932 sdf 2eff5e9b990ed932 value 7e1cb8bb40b9a8b7 totals e43e3723fedfa9b7 passes b6e81b28b61e0e04
random-nets combined: hits 1046 sdf 11003 value 14945 | color 7c94a7d85c3c8424 depth f269b554ac4e399a hit 730462bd1faeef95 steps 6bfdea5ad803d7a5 sdf 6bfdea5ad803d7a5 value 98fb14ed0a8fba1e totals 988420af246184c5 passes b1ec4143c7f85f34
random-nets lod literal: hits 1025 sdf 17871 value 22584 | color fbcce1a7d79b7ce9 depth 8f56ec5fea3e15f9 hit 88de5967dc91e634 steps 9614c22e325f3210 sdf 9614c22e325f3210 value 2b9573bbdbf60043 totals d9360c4917b51bed passes b25c275c029c2dae
random-nets combined K=3 unrefined: hits 1036 sdf 10688 value 13684 | color e91b87f3543a5b6d depth 5fc360f9964d7123 hit c22ee3022093eef5 steps ff63d9cbdd8fb9a4 sdf ff63d9cbdd8fb9a4 value 79d3e4a6a951c211 totals 590487ef24877ccb passes 57eaaa85ef06d6bf
random-nets combined kappa 0.5: hits 1051 sdf 12801 value 15224 | color b00424c4e593ec45 depth 402269c2f69fda92 hit f38f510049ed86b4 steps 20c915ff0d25d014 sdf 20c915ff0d25d014 value 3f0de7b92360ce74 totals dc47be439796f90e passes c6f80c3521454573
random-nets cascade Contract: hits 1046 sdf 11003 value 14945 | color 7c94a7d85c3c8424 depth f269b554ac4e399a hit 730462bd1faeef95 steps 6bfdea5ad803d7a5 sdf 6bfdea5ad803d7a5 value 98fb14ed0a8fba1e totals 988420af246184c5 passes b1ec4143c7f85f34
random-nets cascade Handed: hits 1043 sdf 11311 value 15069 | color 583b8c1ddb8ffefb depth cd553fe96b90e197 hit 51edb59fbe6e91c4 steps 616e1e18e0b3edf1 sdf 616e1e18e0b3edf1 value 5d36fb1fb5722a73 totals 354df331706764bc passes 7b036ee55ee36be7
random-nets march_ray: 15c4c755f939ddf0
bars baseline: hits 180 sdf 22756 value 14292 | color 721d6ac5627fdb1d depth cceef846c0405998 hit ce3f827a8ab71085 steps 6d0ac7fc38420485 sdf 6d0ac7fc38420485 value 735dc871a4844b05 totals 103527c663f0dee5 passes ae6b7ad636c50680
bars adaptive: hits 180 sdf 10628 value 2692 | color 721d6ac5627fdb1d depth 4840e9ce48f540e4 hit ce3f827a8ab71085 steps 910a2262ab3d8ac5 sdf 910a2262ab3d8ac5 value 5cb4b325682f0385 totals 5149b6873e830e46 passes 22c8321c5c772587
bars lod: hits 164 sdf 20318 value 15850 | color ccb10f7e7b9f9e9d depth 9db0b6dcb0af6dd0 hit e72739f1ee20d505 steps d93bdc6a14c80d65 sdf d93bdc6a14c80d65 value 66d12847cb8f0c25 totals 179806bd587b08a9 passes e5e016d832c42955
bars combined: hits 180 sdf 10734 value 2710 | color 721d6ac5627fdb1d depth 4840e9ce48f540e4 hit ce3f827a8ab71085 steps 910a2262ab3d8ac5 sdf 910a2262ab3d8ac5 value 5cb4b325682f0385 totals e3de66c15d8664d0 passes 7396a42c0f1f9da8
bars lod literal: hits 132 sdf 14886 value 11870 | color bb4ead88ab901595 depth a232c2c4d011e455 hit f2315f3e14740bc5 steps 5050a9c059131925 sdf 5050a9c059131925 value 66a2effe27e588e5 totals ec308d37ad1fc468 passes c4b4f85ace04e25e
bars combined K=3 unrefined: hits 180 sdf 11108 value 2784 | color b1fe769c07727a65 depth 3388345c34144fdd hit ce3f827a8ab71085 steps 910a2262ab3d8ac5 sdf 910a2262ab3d8ac5 value 5cb4b325682f0385 totals 77f23206e5d26eda passes f60c4b9590ca4739
bars combined kappa 0.5: hits 176 sdf 19124 value 2702 | color 372cad9754bdd81d depth 5cddd30145c0e1fc hit 12443977e50989a5 steps 64563dd83a60f065 sdf 64563dd83a60f065 value a72a8722aff99f45 totals 8f63869a22249b60 passes 68537035bd0d0274
bars cascade Contract: hits 180 sdf 10734 value 2710 | color 721d6ac5627fdb1d depth 4840e9ce48f540e4 hit ce3f827a8ab71085 steps 910a2262ab3d8ac5 sdf 910a2262ab3d8ac5 value 5cb4b325682f0385 totals e3de66c15d8664d0 passes 7396a42c0f1f9da8
bars cascade Handed: hits 180 sdf 10734 value 2710 | color 721d6ac5627fdb1d depth 4840e9ce48f540e4 hit ce3f827a8ab71085 steps 910a2262ab3d8ac5 sdf 910a2262ab3d8ac5 value 5cb4b325682f0385 totals e3de66c15d8664d0 passes 7396a42c0f1f9da8
bars march_ray: 038fae0f3c42b5f2
wall baseline: hits 0 sdf 1420 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 68f707aa349b91d8 passes 51cea5e30017b015
wall adaptive: hits 0 sdf 1420 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 68f707aa349b91d8 passes 51cea5e30017b015
wall lod: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall lod literal: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined K=3 unrefined: hits 0 sdf 1501 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 84d7cecc41fb8ea4 passes b6d016e4d51b7a0b
wall combined kappa 0.5: hits 783 sdf 4922 value 7097 | color 9147a498a12198ef depth 838015aa14de31bd hit 02c5e7598c6cd774 steps 4f8827f73f140c33 sdf 4f8827f73f140c33 value 3aa623bcc9b74f0c totals ce759e8874b8e15a passes 7fc969ecc51d7ea5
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
