//! The stability suite (`docs/DESIGN.md`, "Where the methods fail"): every failure mode provoked by a
//! scene built for it and measured against the trusted reference (an exhaustive baseline march
//! at δ/10 of the true scene). Each test asserts (a) that the unguarded setting shows the error
//! the theory predicts — so the scene really provokes it — and (b) that the guard brings it under
//! a stated bound, and reports what the guard costs in queries per pixel.
//!
//! Non-finite weights in a `.nif` file are rejected at load (nif-core `weights.rs`,
//! `non_finite_weights_are_named`); non-watertight, inverted and zero-area boundary meshes are
//! handled in nif-train (`sdf_sampling.rs`: `open_box_warns_and_keeps_sensible_signs`,
//! `inconsistent_orientation_falls_back_to_winding_numbers`,
//! `inverted_and_welded_surfaces_are_repaired`, `bad_surfaces_and_options_are_errors`). The
//! certified spectral-norm bound on its own is tested with it in nif-core (`lipschitz.rs`).

mod common;

use nif_core::lipschitz::{
    domain_net_lipschitz_bound, safe_kappa, sampled_lipschitz, sampled_sdf_lipschitz,
    value_net_lipschitz_bound, with_measured_lipschitz,
};
use nif_core::nets::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
use nif_core::{AnalyticSdf, AnalyticValue, Camera, DomainSdf, Scene, ValueField};
use nif_render::cpu::CpuRenderer;
use nif_render::stability::*;
use nif_render::{MarchMode, RenderSettings, Renderer, Retraction};

const SIZE: u32 = 64;

fn mode(m: MarchMode) -> RenderSettings {
    RenderSettings::mode(m)
}

#[test]
fn lattice_lipschitz_lets_adaptive_steps_jump_over_a_thin_bump() {
    let scene = thin_bump_scene().unwrap();
    let true_l = thin_bump_true_lipschitz(&scene);
    assert!(
        scene.lipschitz * 20.0 < true_l,
        "lattice L {} vs true {true_l}",
        scene.lipschitz
    );
    let cam = thin_bump_camera(SIZE);
    let reference = reference_frame(&scene, &cam).unwrap();
    let m = |s: &Scene, st: &RenderSettings| measure(s, &scene, &reference, &cam, st).unwrap();
    let adaptive = mode(MarchMode::Adaptive);

    // (a) An adaptive step |r|/L from outside the bump is ≥ 1/L ≫ σ: every ray steps over it.
    let bad = m(&scene, &adaptive);
    assert!(bad.reference_hits > 100, "{bad:?}");
    assert!(bad.wrong_fraction() > 0.9, "{bad:?}");
    // A fixed safety factor well below true/lattice L does not save it either.
    let s2 = m(
        &scene,
        &RenderSettings {
            lipschitz_safety: 2.0,
            ..adaptive
        },
    );
    assert!(s2.wrong_fraction() > 0.5, "{s2:?}");

    // (b) L measured on the field by sampling, × 1.25: within the sampling, never above the
    // true bound; the render agrees with the reference and still saves on the baseline.
    let sampled = sampled_lipschitz(&scene, 20_000);
    assert!(
        sampled <= true_l * 1.001 && sampled >= 0.8 * true_l,
        "sampled {sampled}, true {true_l}"
    );
    let guarded = with_measured_lipschitz(&scene, 20_000, 1.25);
    let good = m(&guarded, &adaptive);
    assert!(good.wrong_fraction() <= 0.02, "{good:?}");
    assert_eq!(good.outside_domain, 0);
    let base = m(&scene, &mode(MarchMode::Baseline));
    assert!(
        good.queries_per_pixel < base.queries_per_pixel,
        "{good:?} vs {base:?}"
    );
    assert!(
        good.queries_per_pixel > bad.queries_per_pixel,
        "the guard costs queries"
    );
}

#[test]
fn value_net_bound_holds_on_random_networks() {
    for (i, (fourier, width, blocks, omega0)) in [
        (0u32, 8usize, 0usize, 30.0f32),
        (0, 16, 2, 30.0),
        (3, 12, 1, 1.0),
        (4, 20, 3, 30.0),
        (2, 6, 8, 5.0),
    ]
    .into_iter()
    .enumerate()
    {
        let net = ValueNet::init(
            ValueNetSpec {
                fourier,
                width,
                blocks,
                omega0,
            },
            10 + i as u64,
        )
        .unwrap();
        let bound = value_net_lipschitz_bound(&net);
        let scene = Scene {
            value: ValueField::Net(net),
            ..aliased_slab_net_scene().unwrap()
        };
        let sampled = sampled_lipschitz(&scene, 4000);
        assert!(bound.is_finite() && sampled > 0.0);
        assert!(
            bound >= sampled,
            "net {i}: bound {bound} below a sampled slope {sampled}"
        );
    }
    // The one-neuron slab net: the bound is exact, k.
    let scene = aliased_slab_net_scene().unwrap();
    let ValueField::Net(net) = &scene.value else {
        unreachable!()
    };
    let b = value_net_lipschitz_bound(net);
    assert!(
        (b - SLAB_WAVE).abs() < 1e-3 * SLAB_WAVE,
        "{b} vs {SLAB_WAVE}"
    );
    assert!(sampled_lipschitz(&scene, 4000) > 0.95 * SLAB_WAVE);
    // Non-finite weights give no finite bound.
    let mut bad = net.clone();
    bad.out.weight[0] = f32::NAN;
    assert_eq!(value_net_lipschitz_bound(&bad), f32::INFINITY);
}

#[test]
fn aliased_network_slabs_need_the_network_bound() {
    let scene = aliased_slab_net_scene().unwrap();
    assert!(
        scene.lipschitz * 5.0 < SLAB_WAVE,
        "lattice L {}",
        scene.lipschitz
    );
    let cam = slab_camera(SIZE);
    let reference = reference_frame(&scene, &cam).unwrap();
    let m = |s: &Scene, st: &RenderSettings| measure(s, &scene, &reference, &cam, st).unwrap();
    let adaptive = mode(MarchMode::Adaptive);
    let bad = m(&scene, &adaptive);
    assert!(
        bad.reference_hits > 1000 && bad.wrong_fraction() > 0.5,
        "{bad:?}"
    );
    let guarded = with_measured_lipschitz(&scene, 0, 1.0);
    assert!((guarded.lipschitz - SLAB_WAVE).abs() < 0.01 * SLAB_WAVE);
    let good = m(&guarded, &adaptive);
    let base = m(&scene, &mode(MarchMode::Baseline));
    // As good as fixed steps δ (whose own error is slabs thinner than δ along grazing rays).
    assert!(
        good.wrong() <= base.wrong() + base.reference_hits / 100,
        "{good:?} vs {base:?}"
    );
    assert!(good.wrong_fraction() <= 0.04, "{good:?}");
    assert!(good.queries_per_pixel < base.queries_per_pixel);
}

#[test]
fn overestimating_sdf_steps_through_a_thin_wall_unless_kappa_is_small() {
    let (neural, truth) = overestimating_wall_scene(2.0).unwrap();
    let cam = wall_camera(SIZE);
    let reference = reference_frame(&truth, &cam).unwrap();
    let m = |k: f32| {
        let s = RenderSettings {
            kappa: Some(k),
            ..mode(MarchMode::Combined)
        };
        measure(&neural, &truth, &reference, &cam, &s).unwrap()
    };
    // (a) With c = 2 a step κ·2d from distance d > w lands past the wall: κ = 1 and the neural
    // default 0.9 both lose it.
    for k in [1.0, 0.9] {
        let bad = m(k);
        assert!(bad.reference_hits > 1000, "{bad:?}");
        assert!(
            bad.missed as f64 > 0.9 * bad.reference_hits as f64,
            "κ = {k}: {bad:?}"
        );
    }
    // (b) κ ≤ 1/c is safe; 1/c comes from the network (its bound, or its sampled slope × 1.1).
    let DomainSdf::Net(net) = &neural.domain else {
        unreachable!()
    };
    let bound = domain_net_lipschitz_bound(net);
    let sampled = sampled_sdf_lipschitz(&neural, 4000);
    assert!((sampled - 2.0).abs() < 0.01, "{sampled}");
    assert!(bound >= sampled);
    let cheap = m(0.9);
    for k in [0.5, safe_kappa(bound), safe_kappa(1.1 * sampled)] {
        let good = m(k);
        assert!(good.wrong_fraction() <= 0.02, "κ = {k}: {good:?}");
        assert_eq!(good.outside_domain, 0);
        assert!(good.queries_per_pixel > cheap.queries_per_pixel);
    }
    // An exact SDF gives κ = 1.
    assert!(sampled_sdf_lipschitz(&truth, 2000) <= 1.001);
}

#[test]
fn cascade_hands_sub_pixel_bars_a_start_behind_them() {
    let scene = sub_pixel_bars_scene().unwrap();
    let cam = bars_camera(SIZE);
    let reference = reference_frame(&scene, &cam).unwrap();
    let m = |st: RenderSettings| measure(&scene, &scene, &reference, &cam, &st).unwrap();
    let combined = RenderSettings {
        retraction: Retraction::Derived,
        ..mode(MarchMode::Combined)
    };
    // (a) Four levels and the derived retraction: the coarse rays between the bars hit the
    // surface behind and hand that depth (minus the retraction) to the fine rays on the bars,
    // which then see the back.
    let bad = m(combined);
    assert!(bad.reference_hits > 300, "{bad:?}");
    assert!(
        bad.depth_far as f64 > 0.08 * bad.reference_hits as f64,
        "{bad:?}"
    );
    // The literal Eq. 4 retracts ~δ only: worse still.
    let literal = m(RenderSettings {
        retraction: Retraction::Literal,
        ..combined
    });
    assert!(literal.wrong() > bad.wrong(), "{literal:?} vs {bad:?}");
    // (b) Fewer levels and a larger safety factor in the retraction help; no cascade is safe.
    let two = m(RenderSettings {
        lod_levels: 2,
        ..combined
    });
    let safer = m(RenderSettings {
        lipschitz_safety: 8.0,
        ..combined
    });
    assert!(two.wrong() * 2 < bad.wrong(), "{two:?}");
    assert!(safer.wrong() * 3 < bad.wrong() * 2, "{safer:?}");
    let one = m(mode(MarchMode::Adaptive));
    let base = m(mode(MarchMode::Baseline));
    assert!(
        one.wrong_fraction() <= 0.05 && base.wrong_fraction() <= 0.04,
        "{one:?} {base:?}"
    );
    assert!(
        one.queries_per_pixel > bad.queries_per_pixel,
        "the cascade's saving is the price"
    );
    // (c) The step history hands down only what the coarse samples' balls cover around the
    // finer rays: none starts behind a bar, for at most the coarsest pass's queries more than
    // one pass (at 64² its prediction falls back, measured +1.8 %: the coarsest pass's 64 rays
    // cost more queries than the mean ray).
    let history_settings = RenderSettings {
        retraction: Retraction::History,
        ..mode(MarchMode::Combined)
    };
    let history = m(history_settings);
    assert_eq!(history.reference_hits, bad.reference_hits);
    assert!(
        history.wrong_fraction() <= one.wrong_fraction() && history.depth_far == 0,
        "{history:?} vs one pass {one:?}"
    );
    let frame = CpuRenderer::new()
        .render(&scene, &cam, &history_settings)
        .unwrap();
    let coarsest = &frame.stats.passes[0];
    let coarsest_qpp =
        (coarsest.sdf_queries + coarsest.value_queries) as f64 / frame.stats.pixels as f64;
    assert!(
        history.queries_per_pixel <= one.queries_per_pixel + coarsest_qpp + 1e-9,
        "{history:?} vs {one:?} (+{coarsest_qpp})"
    );
}

#[test]
fn literal_retraction_erodes_the_tangle() {
    let scene = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, SIZE, SIZE);
    let reference = reference_frame(&scene, &cam).unwrap();
    let m = |r: Retraction| {
        let st = RenderSettings {
            retraction: r,
            ..mode(MarchMode::Combined)
        };
        measure(&scene, &scene, &reference, &cam, &st).unwrap()
    };
    let (derived, literal) = (m(Retraction::Derived), m(Retraction::Literal));
    assert!(derived.wrong_fraction() <= 0.03, "{derived:?}");
    assert!(literal.wrong_fraction() >= 0.1, "{literal:?}");
}

#[test]
fn an_isosurface_grazing_the_domain_boundary_needs_a_small_epsilon() {
    let scene = grazing_face_scene().unwrap();
    let cam = grazing_camera(SIZE);
    let reference = reference_frame(&scene, &cam).unwrap();
    let m = |st: RenderSettings| measure(&scene, &scene, &reference, &cam, &st).unwrap();
    // Without the wall search (the contract before issue 12 item 5).
    let base = RenderSettings {
        wall_search: 0,
        ..mode(MarchMode::Baseline)
    };
    // (a) ε = δ: a ray landing on the wall's face steps ε inside, past a crossing that lies
    // closer than ε to the face; the hit test never brackets it.
    let bad = m(base);
    assert!(bad.reference_hits > 1000, "{bad:?}");
    assert!(
        bad.missed as f64 > 0.08 * bad.reference_hits as f64,
        "{bad:?}"
    );
    // More step budget does not help: the budget is not what binds (no ray used it up).
    let more = m(RenderSettings {
        max_steps: Some(4 * scene.default_max_steps()),
        ..base
    });
    assert_eq!(more.missed, bad.missed);
    assert!(bad.max_steps < scene.default_max_steps());
    // (b) ε = δ/10.
    let good = m(RenderSettings {
        epsilon_factor: 0.1,
        ..base
    });
    assert!(good.wrong_fraction() <= 0.03, "{good:?}");
    assert_eq!(good.spurious + good.outside_domain + good.nan_depths, 0);
}

/// Issue 12 item 5: the default settings (ε = δ and the wall search) keep the grazing seam in
/// every mode, under 1 % of the reference's hits lost, nothing spurious or outside the domain,
/// for at most 15 % more queries than without the search (measured: baseline +2 %, combined
/// −10 %, STABILITY.md row 4). At 128², the table's size: at 64² the cascade's coarse misses,
/// which hand down their exit depth (row 3), cost the `lod` and `combined` modes 1.6 % there.
#[test]
fn the_default_wall_search_keeps_grazing_seams_in_every_mode() {
    let scene = grazing_face_scene().unwrap();
    let cam = grazing_camera(128);
    let reference = reference_frame(&scene, &cam).unwrap();
    let m = |st: RenderSettings| measure(&scene, &scene, &reference, &cam, &st).unwrap();
    for mm in MarchMode::ALL {
        // Without the search, as STABILITY.md row 4 measured it (the derived retraction).
        let old = m(RenderSettings {
            wall_search: 0,
            retraction: Retraction::Derived,
            ..mode(mm)
        });
        let new = m(mode(mm));
        assert!(new.reference_hits > 1000, "{new:?}");
        assert!(old.missed * 10 > new.reference_hits, "{mm:?}: {old:?}");
        assert!(new.missed * 100 < new.reference_hits, "{mm:?}: {new:?}");
        assert_eq!(new.outside_domain + new.nan_depths, 0, "{mm:?}: {new:?}");
        assert!(new.spurious * 1000 <= new.reference_hits, "{mm:?}: {new:?}");
        assert!(
            new.queries_per_pixel <= 1.15 * old.queries_per_pixel,
            "{mm:?}: {} vs {} queries/px",
            new.queries_per_pixel,
            old.queries_per_pixel
        );
    }
}

#[test]
fn cameras_inside_the_sphere_and_the_domain_match_the_reference() {
    let scene = Scene::tangle();
    let cams = [
        Camera::look_at(
            nif_core::Vec3::new(0.1, 0.2, 0.85),
            nif_core::Vec3::ZERO,
            nif_core::Vec3::Y,
            60.0,
            SIZE,
            SIZE,
        ),
        Camera::look_at(
            nif_core::Vec3::new(0.05, 0.1, 0.2),
            nif_core::Vec3::new(0.3, 0.0, -1.0),
            nif_core::Vec3::Y,
            70.0,
            SIZE,
            SIZE,
        ),
    ];
    for cam in cams {
        let reference = reference_frame(&scene, &cam).unwrap();
        for m in MarchMode::ALL {
            let c = measure(&scene, &scene, &reference, &cam, &mode(m)).unwrap();
            assert!(c.reference_hits > 1000);
            assert!(
                c.wrong_fraction() <= 0.01,
                "{m:?} from {:?}: {c:?}",
                cam.eye
            );
            assert_eq!(c.outside_domain + c.nan_depths, 0);
        }
    }
}

#[test]
fn degenerate_data_renders_nothing_and_stops() {
    let cam = Camera::orbit(30.0, 20.0, 3.0, SIZE, SIZE);
    let constant = common::constant_field(33);
    assert_eq!(constant.lipschitz, 0.0);
    let high = Scene::tangle().with_iso(0.5);
    let empty = empty_domain_net_scene().unwrap();
    for scene in [&constant, &high, &empty] {
        for (m, f) in common::every_mode(scene, &cam) {
            assert_eq!(f.stats.hits, 0, "{m:?}");
            assert!(f.steps.iter().all(|s| *s <= scene.default_max_steps()));
            assert!(f.depth.iter().all(|d| *d == f32::INFINITY));
        }
    }
    // The empty domain is sphere-traced out in a handful of steps, not marched.
    let f = CpuRenderer::new()
        .render(&empty, &cam, &mode(MarchMode::Baseline))
        .unwrap();
    assert!(
        f.stats.queries_per_pixel() < 10.0,
        "{}",
        f.stats.queries_per_pixel()
    );
    assert_eq!(f.stats.value_queries, 0);
    // An analytic domain that holds no lattice point is an error that says so.
    let tiny = AnalyticSdf::Sphere {
        centre: [0.5, 0.5, 0.5],
        radius: 1e-3,
    };
    let err = Scene::analytic(
        AnalyticValue::Tangle,
        tiny.difference(AnalyticSdf::unit_cube()),
        0.0,
        2,
    );
    assert!(err.unwrap_err().to_string().contains("no lattice point"));
}

#[test]
fn non_finite_weights_built_in_memory_are_refused_not_rendered_blank() {
    // Loading rejects them, and so does `Scene::validate` for a network edited in memory: the
    // renderer returns an error instead of a silently empty image. `check_finite_networks` also
    // names the layer.
    let mut scene = aliased_slab_net_scene().unwrap();
    if let ValueField::Net(net) = &mut scene.value {
        net.first.weight[1] = f32::NAN;
    }
    assert!(scene.validate().unwrap_err().to_string().contains("NaN"));
    let cam = slab_camera(SIZE);
    let r = CpuRenderer::new().render(&scene, &cam, &mode(MarchMode::Combined));
    assert!(r.is_err(), "a NaN network must not render");
    let err = check_finite_networks(&scene).unwrap_err().to_string();
    assert!(err.contains("value network layer 0"), "{err}");
    let mut net = DomainNet::zeros(DomainNetSpec {
        hidden_layers: 1,
        width: 2,
    });
    net.out.bias[0] = f32::INFINITY;
    let scene = Scene {
        domain: DomainSdf::Net(net),
        ..Scene::tangle()
    };
    assert!(
        check_finite_networks(&scene)
            .unwrap_err()
            .to_string()
            .contains("domain network")
    );
    assert!(check_finite_networks(&Scene::tangle()).is_ok());
}

#[test]
fn the_rebuilt_cascade_matches_the_renderer_and_misses_that_hand_down_nothing_help() {
    let scene = sub_pixel_bars_scene().unwrap();
    let cam = bars_camera(SIZE);
    for retraction in [Retraction::Derived, Retraction::Literal] {
        let st = RenderSettings {
            retraction,
            ..mode(MarchMode::Combined)
        };
        let cpu = CpuRenderer::new().render(&scene, &cam, &st).unwrap();
        let ours = render_cascade(&scene, &cam, &st, MissHandDown::Contract).unwrap();
        assert_eq!(ours.hit, cpu.hit);
        assert_eq!(ours.depth, cpu.depth);
        assert_eq!(ours.steps, cpu.steps);
        assert_eq!(
            ours.stats.queries_per_pixel(),
            cpu.stats.queries_per_pixel()
        );
    }
    let reference = reference_frame(&scene, &cam).unwrap();
    let m = |r: Retraction, miss: MissHandDown| {
        let st = RenderSettings {
            retraction: r,
            ..mode(MarchMode::Combined)
        };
        let f = render_cascade(&scene, &cam, &st, miss).unwrap();
        compare(&f, &reference, &scene, &cam, 2.0 * scene.step_delta)
    };
    let contract = m(Retraction::Literal, MissHandDown::Contract);
    let handed = m(Retraction::Literal, MissHandDown::Handed);
    // A coarse miss that marched through the domain hands its exit depth, minus ~δ with the
    // literal Eq. 4, to every neighbour: the surface erodes to what the coarsest pass hit.
    assert!(
        contract.missed as f64 > 0.8 * contract.reference_hits as f64,
        "{contract:?}"
    );
    assert!(handed.missed * 10 < contract.missed, "{handed:?}");
    let derived = m(Retraction::Derived, MissHandDown::Contract);
    assert!(m(Retraction::Derived, MissHandDown::Handed).wrong() < derived.wrong());
}

/// Row 6 (issue 12's goal: 99 % of hits within δ/4 of the reference). Found: under the step
/// history a cascade's finer rays start where their parents' balls stopped covering them, so
/// the last two samples around a steep hit lie anywhere within a step, and the interpolation
/// alone (the default, no regula falsi) leaves the guarded thin bump under the goal in a cascade
/// mode; one regula falsi iteration brings every mode over it, on the bump and on the tangle.
/// (One iteration is not the default: on the parity suite's rough Fourier-L 10 network it moves
/// a few pixels' colours by 5–7/255 between the CPU and lavapipe, over the bound of 4.)
#[test]
fn one_refinement_places_the_cascades_hits_within_a_quarter_delta() {
    let bump = thin_bump_scene().unwrap();
    let guarded = with_measured_lipschitz(&bump, 20_000, 1.25);
    let size = 128;
    let cases = [
        ("thin bump", guarded, bump, thin_bump_camera(size)),
        (
            "tangle",
            Scene::tangle(),
            Scene::tangle(),
            Camera::orbit(30.0, 20.0, 3.0, size, size),
        ),
    ];
    let mut interpolation_short = false;
    for (name, scene, truth, cam) in &cases {
        let reference = reference_frame(truth, cam).unwrap();
        for m in MarchMode::ALL {
            let plain = mode(m);
            assert_eq!(plain.retraction, Retraction::History);
            let once = RenderSettings {
                refine_iterations: 1,
                ..plain
            };
            let c = measure(scene, truth, &reference, cam, &once).unwrap();
            assert!(c.both_hit > 100, "{name} {m:?}: {c:?}");
            assert!(c.close_fraction() >= 0.99, "{name} {m:?}: {c:?}");
            let u = measure(scene, truth, &reference, cam, &plain).unwrap();
            eprintln!(
                "{name} {m:?}: within δ/4 {:.4} interpolated, {:.4} refined once",
                u.close_fraction(),
                c.close_fraction()
            );
            interpolation_short |= m.lod() && u.close_fraction() < 0.99;
        }
    }
    assert!(
        interpolation_short,
        "the interpolation alone met the goal in every cascade frame"
    );
}
