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
                    ..RenderSettings::mode(MarchMode::Lod)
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

/// The settings of `mode` with the derived retraction (the default before the step history).
fn derived(mode: MarchMode) -> RenderSettings {
    RenderSettings {
        retraction: Retraction::Derived,
        ..RenderSettings::mode(mode)
    }
}

/// The settings of `mode` with the step history.
fn history(mode: MarchMode) -> RenderSettings {
    RenderSettings {
        retraction: Retraction::History,
        ..RenderSettings::mode(mode)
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
const EXPECTED: &str = "\
tangle baseline: hits 459 sdf 38492 value 32330 | color f506b439a26dfd17 depth eff7710088cef490 hit 2d9d100ee505e184 steps f37ac0cba5b432aa sdf f37ac0cba5b432aa value 40f5b6caf27b0847 totals e5011ec4086d8aa0 passes e167d443b42b9a55
tangle adaptive: hits 459 sdf 19587 value 13614 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps be0601db49ba33ee sdf be0601db49ba33ee value f1da3f5ff2f51bff totals dc1c700a85e38c4d passes 40efbc4158789470
tangle lod: hits 459 sdf 39154 value 32846 | color f506b439a26dfd17 depth eff7710088cef490 hit 2d9d100ee505e184 steps f37ac0cba5b432aa sdf f37ac0cba5b432aa value 40f5b6caf27b0847 totals f3a3c55b02c04066 passes e96e8c552d26de69
tangle combined: hits 459 sdf 19927 value 13809 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps be0601db49ba33ee sdf be0601db49ba33ee value f1da3f5ff2f51bff totals 317dcb7cf40162ba passes e0f4f77c55e9ce69
tangle lod history: hits 459 sdf 39154 value 32962 | color f506b439a26dfd17 depth eff7710088cef490 hit 2d9d100ee505e184 steps f37ac0cba5b432aa sdf f37ac0cba5b432aa value 40f5b6caf27b0847 totals ecf26604a622796a passes bbb933d8bd480e1d
tangle combined history: hits 459 sdf 19927 value 13924 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps be0601db49ba33ee sdf be0601db49ba33ee value f1da3f5ff2f51bff totals ebd83c237ed6eca6 passes 9eb852700da86f83
tangle lod literal: hits 440 sdf 40689 value 35393 | color 6b8a49a01f52a69a depth 1af1395a859fb1ea hit d38dedef2bdb0725 steps 196465c9b1d206fb sdf 196465c9b1d206fb value 57ddda314adb57d7 totals 78fc816cb3eceab0 passes 55af100ee5e2921d
tangle combined K=3 unrefined: hits 458 sdf 24665 value 16433 | color 24c97d4c3b183544 depth 338370c9949b40aa hit 8f9fd27fd94c8c65 steps f5d71a3612f1b749 sdf f5d71a3612f1b749 value 30b766f1c9b0f245 totals b040b1e37d1697cc passes 2e8125e992376850
tangle combined kappa 0.5: hits 459 sdf 27332 value 13812 | color 516a8cb53773fe85 depth 8e31ae3df2155851 hit 2d9d100ee505e184 steps b1c3521246997675 sdf b1c3521246997675 value e22c2ef237b1736f totals ec75c3fc53eac4e3 passes 0de9d2ef8652d8e0
tangle cascade Contract: hits 459 sdf 19927 value 13809 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps be0601db49ba33ee sdf be0601db49ba33ee value f1da3f5ff2f51bff totals 317dcb7cf40162ba passes e0f4f77c55e9ce69
tangle cascade Handed: hits 459 sdf 19927 value 13809 | color 516a8cb53773fe85 depth 0567ce430b91b9a9 hit 2d9d100ee505e184 steps be0601db49ba33ee sdf be0601db49ba33ee value f1da3f5ff2f51bff totals 317dcb7cf40162ba passes e0f4f77c55e9ce69
tangle march_ray: 2d64fbc133d5615c
tangle-inside baseline: hits 1822 sdf 95009 value 94082 | color e82312e75ca75c18 depth 887890bdbb704cb2 hit 0add1718d0180225 steps 8e576443d31b0f37 sdf 8e576443d31b0f37 value 4536204622f0048e totals 4bdd1d7ebdcb6449 passes 9275fed35ac6ed14
tangle-inside adaptive: hits 1822 sdf 48251 value 47574 | color 2700315e75f84cc1 depth 4c9880460de607fb hit 0add1718d0180225 steps d894a804ca33224a sdf d894a804ca33224a value 0d73acc2c23df82d totals f8c43459e5bb3a1e passes 357d2883711f9cc7
tangle-inside lod: hits 1815 sdf 51720 value 60755 | color 3d8a0bf909af7de0 depth 8183b03ace46058c hit 9fd1396fb08e7c44 steps 0f98879adf4f8417 sdf 0f98879adf4f8417 value e80106a5f73276c2 totals 2dd83bc5d13c872e passes af2e7cdcdd0f469e
tangle-inside combined: hits 1815 sdf 31663 value 40858 | color 85c7523d165eefae depth c94396e46007955f hit 9fd1396fb08e7c44 steps 10570739025770ba sdf 10570739025770ba value e7e326b4acf9a244 totals bc187411c2a803e5 passes 8b8a706d13b87fbf
tangle-inside lod history: hits 1822 sdf 73245 value 82633 | color 7db59bd9a5e58e2c depth 559e36d54fcef7fd hit 0add1718d0180225 steps d634bcd34add6733 sdf d634bcd34add6733 value 30044ee4875f4fff totals eafca155cd26d7a9 passes df48dcc84626463a
tangle-inside combined history: hits 1822 sdf 40933 value 50674 | color 39b58d49f9b48e58 depth fa0b9429c7949645 hit 0add1718d0180225 steps f6a432ef2cd039b0 sdf f6a432ef2cd039b0 value 9cbb182b6b17999a totals 1ff393fd60c8ab06 passes 0d081b47041acd6a
tangle-inside lod literal: hits 1807 sdf 28952 value 39093 | color db94410e41a5c1ee depth b0ff61694925ec8d hit 0b7d63954bc00974 steps 392943a75b6709d4 sdf 392943a75b6709d4 value aa844975398fa93e totals 7b20059b4928247b passes 73f85a171169acae
tangle-inside combined K=3 unrefined: hits 1820 sdf 32525 value 41522 | color 7af611e7cf74af71 depth 53ba02d68659578e hit 0e838a6aed6fb6a5 steps 714695478b307875 sdf 714695478b307875 value 237625fb73eab0b3 totals 4018a39be551ac11 passes 17859ad8bb14b0f1
tangle-inside combined kappa 0.5: hits 1815 sdf 32541 value 40858 | color 57ac1b06e7b33c1d depth d6d908b052a6e87d hit 9fd1396fb08e7c44 steps 8385037c07845642 sdf 8385037c07845642 value ab94cf668c690764 totals 69f90fe4113c7a59 passes b67c6116866da4e3
tangle-inside cascade Contract: hits 1815 sdf 31663 value 40858 | color 85c7523d165eefae depth c94396e46007955f hit 9fd1396fb08e7c44 steps 10570739025770ba sdf 10570739025770ba value e7e326b4acf9a244 totals bc187411c2a803e5 passes 8b8a706d13b87fbf
tangle-inside cascade Handed: hits 1822 sdf 49075 value 48215 | color 2700315e75f84cc1 depth 4c9880460de607fb hit 0add1718d0180225 steps d894a804ca33224a sdf d894a804ca33224a value 0d73acc2c23df82d totals 28f2f62ad9b340c0 passes e2e1220555aaed0b
tangle-inside march_ray: f37f57856a060fdb
random-nets baseline: hits 1055 sdf 20087 value 22012 | color 93aca2868dc37574 depth e78f184b950f62e2 hit 17315ff4a1dba984 steps 551fc0e28d1daa14 sdf 551fc0e28d1daa14 value f134c13914965229 totals 01ce1dbadf340c3c passes c793005823773b15
random-nets adaptive: hits 1053 sdf 11525 value 13438 | color 6b1b1d92f556a375 depth 2553a0db8891a386 hit 91f5600fa13768d4 steps 1e807d1383539b10 sdf 1e807d1383539b10 value 363ab565c6346e39 totals 5641e53164fdc907 passes 651592cbcb8f30e2
random-nets lod: hits 1055 sdf 22168 value 25043 | color db9cd81817571db1 depth 2097581b0e511494 hit 17315ff4a1dba984 steps 44cf4f6f1fabe1bd sdf 44cf4f6f1fabe1bd value 40c6185bd62f3b5b totals bc81bcb6b7262493 passes ea0406982fb814f7
random-nets combined: hits 1052 sdf 12380 value 15145 | color 244652acdc42f471 depth 4b25df7754bff603 hit b73f73845e1d93a5 steps 21690c21be4aac7b sdf 21690c21be4aac7b value 8ed966a89433a53b totals 3940a65a13b07cb8 passes fdb17151229947d7
random-nets lod history: hits 1055 sdf 20413 value 22259 | color 93aca2868dc37574 depth e78f184b950f62e2 hit 17315ff4a1dba984 steps 551fc0e28d1daa14 sdf 551fc0e28d1daa14 value f134c13914965229 totals d4e820364c830212 passes 02bf539fb61f40e8
random-nets combined history: hits 1053 sdf 11729 value 13563 | color 6b1b1d92f556a375 depth 2553a0db8891a386 hit 91f5600fa13768d4 steps 1e807d1383539b10 sdf 1e807d1383539b10 value 363ab565c6346e39 totals c0e910ffcd0f5c0a passes 8834124a89e991ad
random-nets lod literal: hits 1028 sdf 18374 value 22624 | color 9043b1b74c1ef4e9 depth 3175cc1cdcc45ad3 hit 527863302c6907d5 steps 6eb4724f4f3ea2eb sdf 6eb4724f4f3ea2eb value 49e23121a8a5d50f totals c7705e7e975bbb14 passes 83224d66b3758c4c
random-nets combined K=3 unrefined: hits 1052 sdf 12136 value 15024 | color 9fbfbb5964d69da2 depth 37753421b21b7dcb hit b73f73845e1d93a5 steps ef4f3d9b12b5a6dc sdf ef4f3d9b12b5a6dc value 48969111a52e0faa totals 9c5168c095539d16 passes 7f5375ba5a640a76
random-nets combined kappa 0.5: hits 1054 sdf 13998 value 15192 | color 7046f1702bd43a5f depth 9a0df8325fa24f26 hit 1ec7c10c77ce8e25 steps 5181d4c0943379f9 sdf 5181d4c0943379f9 value b8eb30c86ba85b99 totals 16a213b11e2ec42f passes 71549d9e52f41f5c
random-nets cascade Contract: hits 1052 sdf 12380 value 15145 | color 244652acdc42f471 depth 4b25df7754bff603 hit b73f73845e1d93a5 steps 21690c21be4aac7b sdf 21690c21be4aac7b value 8ed966a89433a53b totals 3940a65a13b07cb8 passes fdb17151229947d7
random-nets cascade Handed: hits 1052 sdf 12511 value 15191 | color 46c9b9d1a05c6a2d depth bd2b92f5118793af hit b73f73845e1d93a5 steps 7575e1ad3e623d0b sdf 7575e1ad3e623d0b value 97fba69c85894af3 totals ba0d260d671a2832 passes 83df42533eff5b3b
random-nets march_ray: 73af33f899f41dc1
bars baseline: hits 184 sdf 23464 value 14552 | color 1a0329386870b05d depth 2c15a1fb0bd9c953 hit 8b927c6f29133765 steps ae5ae332e7994fa5 sdf ae5ae332e7994fa5 value 1c3b01607ddf1b65 totals 7f42cee83e47f160 passes 93080b23d2778845
bars adaptive: hits 184 sdf 11152 value 2720 | color 1a0329386870b05d depth 07d0bbe3cecc9f67 hit 8b927c6f29133765 steps 9ffefebffe3a9825 sdf 9ffefebffe3a9825 value ced61152e09a1c65 totals aea228edc5d51d3e passes c38d088752788877
bars lod: hits 172 sdf 20818 value 15948 | color 08be15ff1ad68ced depth 1fddcd8cac57f039 hit b3622c67255b62c5 steps d8e51cb3176f6065 sdf d8e51cb3176f6065 value 4629f4b5e63fd1a5 totals 86022c0d49902946 passes 901c9702a6ec1617
bars combined: hits 172 sdf 8180 value 2934 | color 08be15ff1ad68ced depth e13e8f045776168d hit b3622c67255b62c5 steps 2180d0505116d625 sdf 2180d0505116d625 value 7b048814a9095a45 totals bdcb42e50d51d24f passes 5028bdcbf953ff14
bars lod history: hits 184 sdf 23758 value 14752 | color 1a0329386870b05d depth 2c15a1fb0bd9c953 hit 8b927c6f29133765 steps ae5ae332e7994fa5 sdf ae5ae332e7994fa5 value 1c3b01607ddf1b65 totals e74d4df0362b2edb passes 869f1340e2f994e8
bars combined history: hits 184 sdf 11696 value 3146 | color 1a0329386870b05d depth 0190de0628e4f3a0 hit 8b927c6f29133765 steps edcf2dadc05eef05 sdf edcf2dadc05eef05 value 65b2c487e6026625 totals b766706404fdec36 passes dff62f05ea99c839
bars lod literal: hits 140 sdf 14994 value 11828 | color faaf50d8e83f7375 depth a78a9045abb00e93 hit d69bc0db2f1eabc5 steps b9866d102a159565 sdf b9866d102a159565 value b9c7192d12fa6365 totals 52406b3f61149392 passes 0fc058e8a40989c0
bars combined K=3 unrefined: hits 172 sdf 8068 value 2916 | color ccca62d597f5621d depth b48256d6428b2c56 hit b3622c67255b62c5 steps 2180d0505116d625 sdf 2180d0505116d625 value 7b048814a9095a45 totals 24b0a496c8a7aec9 passes 94696120a6faf47f
bars combined kappa 0.5: hits 172 sdf 14062 value 2934 | color 08be15ff1ad68ced depth 03a30b125e4e74dd hit b3622c67255b62c5 steps ad2e7ce9f24741a5 sdf ad2e7ce9f24741a5 value 7b048814a9095a45 totals 6cdd019707bbab17 passes 7c18a9caec6c2f34
bars cascade Contract: hits 172 sdf 8180 value 2934 | color 08be15ff1ad68ced depth e13e8f045776168d hit b3622c67255b62c5 steps 2180d0505116d625 sdf 2180d0505116d625 value 7b048814a9095a45 totals bdcb42e50d51d24f passes 5028bdcbf953ff14
bars cascade Handed: hits 184 sdf 11264 value 2738 | color 1a0329386870b05d depth 07d0bbe3cecc9f67 hit 8b927c6f29133765 steps 9ffefebffe3a9825 sdf 9ffefebffe3a9825 value ced61152e09a1c65 totals 9740f2ceec865b24 passes c5a6fb59990bcf28
bars march_ray: 7ea864d7f9be74a7
wall baseline: hits 0 sdf 1420 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 68f707aa349b91d8 passes 51cea5e30017b015
wall adaptive: hits 0 sdf 1420 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 68f707aa349b91d8 passes 51cea5e30017b015
wall lod: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall lod history: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined history: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall lod literal: hits 0 sdf 1443 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 3b708e34e3bbde18 passes 6c30ca265eb79b96
wall combined K=3 unrefined: hits 0 sdf 1501 value 0 | color c16b6f8b784d0925 depth bb34cf3a5148cf25 hit 282e145144b17b25 steps 42eab29dfcbaa0b5 sdf 42eab29dfcbaa0b5 value 282e145144b17b25 totals 84d7cecc41fb8ea4 passes b6d016e4d51b7a0b
wall combined kappa 0.5: hits 783 sdf 6787 value 7822 | color dd5a27ea4fcffdf8 depth 4aa08fb68c08973b hit 02c5e7598c6cd774 steps 0d13826be080a49c sdf 0d13826be080a49c value c0723097672109ee totals 634dcfba849fb98a passes 7f89a915804c0193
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
