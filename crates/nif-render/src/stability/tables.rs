//! The stability table: every failure mode's scene measured unguarded and guarded, one
//! [`StabilityRow`] per setting, and [`markdown_table`] to print them.

use nif_core::lipschitz::{
    domain_net_lipschitz_bound, safe_kappa, sampled_sdf_lipschitz, with_measured_lipschitz,
};
use nif_core::{AnalyticSdf, AnalyticValue, Camera, DomainSdf, Scene, Vec3};
use serde::Serialize;

use super::measurement::{Comparison, compare, measure, reference_frame, render_cascade};
use super::scenes::*;
use crate::cascade::MissHandDown;
use crate::{Error, Frame, MarchMode, RenderSettings, Result, Retraction};

/// One line of the stability table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StabilityRow {
    /// The failure mode (`docs/DESIGN.md`'s list).
    pub failure: &'static str,
    /// The scene that provokes it.
    pub scene: String,
    /// The setting measured.
    pub setting: String,
    /// Whether this is a guarded (safe) setting.
    pub guarded: bool,
    /// The measurement against the reference.
    pub cmp: Comparison,
}

fn settings(mode: MarchMode) -> RenderSettings {
    RenderSettings::mode(mode)
}

/// One failure mode's scene seen by one camera, with its reference frame: what its rows are
/// measured against, and the rows measured so far.
struct Case<'a> {
    failure: &'static str,
    scene_name: &'a str,
    truth: &'a Scene,
    reference: Frame,
    camera: &'a Camera,
    rows: Vec<StabilityRow>,
}

impl<'a> Case<'a> {
    /// The case of `truth` seen by `camera`, rendering its [`reference_frame`].
    fn new(
        failure: &'static str,
        scene_name: &'a str,
        truth: &'a Scene,
        camera: &'a Camera,
    ) -> Result<Self> {
        Ok(Self {
            failure,
            scene_name,
            truth,
            reference: reference_frame(truth, camera)?,
            camera,
            rows: Vec::new(),
        })
    }

    /// Adds the row of `scene` rendered with `s`, named `setting`.
    fn row(
        &mut self,
        scene: &Scene,
        setting: impl Into<String>,
        guarded: bool,
        s: &RenderSettings,
    ) -> Result<()> {
        let cmp = measure(scene, self.truth, &self.reference, self.camera, s)?;
        self.push(setting.into(), guarded, cmp);
        Ok(())
    }

    /// Adds a row rendered by [`render_cascade`] with [`MissHandDown::Handed`].
    fn row_handed(&mut self, scene: &Scene, setting: String, s: &RenderSettings) -> Result<()> {
        let frame = render_cascade(scene, self.camera, s, MissHandDown::Handed)?;
        let tol = 2.0 * self.truth.step_delta;
        let cmp = compare(&frame, &self.reference, self.truth, self.camera, tol);
        self.push(setting, false, cmp);
        Ok(())
    }

    fn push(&mut self, setting: String, guarded: bool, cmp: Comparison) {
        self.rows.push(StabilityRow {
            failure: self.failure,
            scene: self.scene_name.to_string(),
            setting,
            guarded,
            cmp,
        });
    }

    /// The rows of `scene` in `mode` with 4 levels and each hand-down (the step history and the
    /// derived and literal retractions), each also with [`MissHandDown::Handed`]; the default's
    /// row is guarded when `default_guards`.
    fn retraction_rows(
        &mut self,
        scene: &Scene,
        mode: MarchMode,
        default_guards: bool,
    ) -> Result<()> {
        for retraction in [
            Retraction::History,
            Retraction::Derived,
            Retraction::Literal,
        ] {
            let s = RenderSettings {
                retraction,
                ..settings(mode)
            };
            let guarded = default_guards && retraction == RenderSettings::default().retraction;
            let setting = format!("{}, K = 4, {retraction:?}", mode.name());
            self.row(scene, setting.clone(), guarded, &s)?;
            self.row_handed(scene, format!("{setting}, misses hand down nothing"), &s)?;
        }
        Ok(())
    }
}

/// The rows of `truth` seen by `camera` in the baseline and combined modes, both guarded.
fn baseline_and_combined(
    failure: &'static str,
    scene_name: &str,
    truth: &Scene,
    camera: &Camera,
) -> Result<Vec<StabilityRow>> {
    let mut case = Case::new(failure, scene_name, truth, camera)?;
    for mode in [MarchMode::Baseline, MarchMode::Combined] {
        case.row(truth, mode.name(), true, &settings(mode))?;
    }
    Ok(case.rows)
}

/// Failure 1 rows: the thin bump (adaptive, L from the 17³ lattice; safety ×2, ×4; L from
/// [`sampled_lipschitz`] × 1.25) and the aliased slab network (L from the 9³ lattice; from
/// [`value_net_lipschitz_bound`]); the baseline's cost for comparison.
///
/// [`sampled_lipschitz`]: nif_core::lipschitz::sampled_lipschitz
/// [`value_net_lipschitz_bound`]: nif_core::lipschitz::value_net_lipschitz_bound
pub fn lipschitz_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let bump = thin_bump_scene()?;
    let cam = thin_bump_camera(size);
    let name = format!(
        "Gaussian bump σ=0.04 between 17³ lattice points; L {:.2} (true {:.1})",
        bump.lipschitz,
        thin_bump_true_lipschitz(&bump)
    );
    let mut case = Case::new("1. L below the real slope", &name, &bump, &cam)?;
    let adaptive = settings(MarchMode::Adaptive);
    let baseline = settings(MarchMode::Baseline);
    case.row(&bump, "adaptive, lattice L", false, &adaptive)?;
    for s in [2.0f32, 4.0] {
        let st = RenderSettings {
            lipschitz_safety: s,
            ..adaptive
        };
        case.row(&bump, format!("adaptive, lipschitz_safety {s}"), false, &st)?;
    }
    let guarded = with_measured_lipschitz(&bump, 20_000, 1.25);
    let setting = format!("adaptive, L = 1.25 × sampled ({:.1})", guarded.lipschitz);
    case.row(&guarded, setting, true, &adaptive)?;
    case.row(&bump, "baseline (fixed δ)", true, &baseline)?;
    let mut rows = case.rows;

    let slabs = aliased_slab_net_scene()?;
    let cam = slab_camera(size);
    let name = format!(
        "value net sin(kx), k={SLAB_WAVE:.1}, iso 0.9; L {:.2} from a 9³ lattice",
        slabs.lipschitz
    );
    let mut case = Case::new("1. L below the real slope", &name, &slabs, &cam)?;
    case.row(&slabs, "adaptive, lattice L", false, &adaptive)?;
    let guarded = with_measured_lipschitz(&slabs, 0, 1.0);
    let setting = format!("adaptive, L = network bound ({:.1})", guarded.lipschitz);
    case.row(&guarded, setting, true, &adaptive)?;
    case.row(&slabs, "baseline (fixed δ)", true, &baseline)?;
    rows.extend(case.rows);
    Ok(rows)
}

/// Failure 2 rows: the ×2 overestimating wall at κ = 1, 0.9, 0.5, and κ from the network's bound
/// and from its sampled gradient × 1.1.
pub fn kappa_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let (neural, truth) = overestimating_wall_scene(2.0)?;
    let cam = wall_camera(size);
    let name = "ReLU-net SDF = 2 × wall SDF (wall 0.06 ≈ 4δ)";
    let mut case = Case::new("2. SDF overestimates", name, &truth, &cam)?;
    let kappa = |k| RenderSettings {
        kappa: Some(k),
        ..settings(MarchMode::Combined)
    };
    for k in [1.0f32, 0.9, 0.5] {
        case.row(&neural, format!("combined, κ = {k}"), k <= 0.5, &kappa(k))?;
    }
    let DomainSdf::Net(net) = &neural.domain else {
        return Err(Error::InvalidSettings(
            "the wall's domain is a network".into(),
        ));
    };
    let kb = safe_kappa(domain_net_lipschitz_bound(net));
    case.row(
        &neural,
        format!("combined, κ = 1/bound = {kb:.3}"),
        true,
        &kappa(kb),
    )?;
    let ks = safe_kappa(1.1 * sampled_sdf_lipschitz(&neural, 4000));
    let setting = format!("combined, κ = 1/(1.1 × sampled) = {ks:.3}");
    case.row(&neural, setting, true, &kappa(ks))?;
    case.row(&truth, "exact SDF, κ = 1 (cost floor)", true, &kappa(1.0))?;
    Ok(case.rows)
}

/// Failure 3 rows: the sub-pixel bars in the combined and LoD modes with 4 levels (the step
/// history and the derived and literal retractions, each also with [`MissHandDown::Handed`]),
/// and with the derived retraction 2 levels and safety ×8, and one level (no cascade); the
/// tangle with each hand-down.
pub fn cascade_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let scene = sub_pixel_bars_scene()?;
    let cam = bars_camera(size);
    let name = "5 bars 0.024 wide (≈ 1/10 coarse px at 64²) in front of a surface";
    let mut case = Case::new("3. cascade skips sub-pixel features", name, &scene, &cam)?;
    for mode in [MarchMode::Lod, MarchMode::Combined] {
        case.retraction_rows(&scene, mode, false)?;
        // The retraction's own remedies.
        let derived = RenderSettings {
            retraction: Retraction::Derived,
            ..settings(mode)
        };
        let s = RenderSettings {
            lod_levels: 2,
            ..derived
        };
        case.row(
            &scene,
            format!("{}, K = 2, Derived", mode.name()),
            false,
            &s,
        )?;
        let s = RenderSettings {
            lipschitz_safety: 8.0,
            ..derived
        };
        let setting = format!("{}, K = 4, Derived, lipschitz_safety 8", mode.name());
        case.row(&scene, setting, false, &s)?;
    }
    let adaptive = settings(MarchMode::Adaptive);
    case.row(&scene, "adaptive (K = 1, no cascade)", true, &adaptive)?;
    case.row(
        &scene,
        "baseline (K = 1)",
        true,
        &settings(MarchMode::Baseline),
    )?;
    let mut rows = case.rows;
    let tangle = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, size, size);
    let mut case = Case::new("3. cascade retraction", "tangle", &tangle, &cam)?;
    case.retraction_rows(&tangle, MarchMode::Combined, true)?;
    case.row(&tangle, "adaptive (K = 1)", true, &adaptive)?;
    rows.extend(case.rows);
    Ok(rows)
}

/// Failure 4 rows: the grazing seam with ε = δ (the default), δ/10 and δ/100, and with 4× the
/// step budget (which is not what binds); the tangle seen from inside the sphere and from inside
/// the domain.
pub fn grazing_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let scene = grazing_face_scene()?;
    let cam = grazing_camera(size);
    let name = "sheet meeting a box face at a grazing angle; rays grazing a lower face";
    let mut case = Case::new("4. grazing rays, seams", name, &scene, &cam)?;
    let budget = scene.default_max_steps();
    let no_search = |mode| RenderSettings {
        wall_search: 0,
        ..settings(mode)
    };
    for mode in MarchMode::ALL {
        let name = mode.name();
        let setting = format!("{name}, ε = δ, no wall search (the old default)");
        case.row(&scene, setting, false, &no_search(mode))?;
        let setting = format!(
            "{name}, default (ε = δ, wall search {})",
            crate::settings::DEFAULT_WALL_SEARCH
        );
        case.row(&scene, setting, true, &settings(mode))?;
        for w in [1u32, 4] {
            let st = RenderSettings {
                wall_search: w,
                ..settings(mode)
            };
            case.row(&scene, format!("{name}, wall search {w}"), true, &st)?;
        }
        if matches!(mode, MarchMode::Baseline | MarchMode::Combined) {
            let more = RenderSettings {
                max_steps: Some(budget * 4),
                ..no_search(mode)
            };
            let setting = format!("{name}, no wall search, 4× step budget");
            case.row(&scene, setting, false, &more)?;
            for f in [0.1f32, 0.01] {
                let small = RenderSettings {
                    epsilon_factor: f,
                    ..no_search(mode)
                };
                let setting = format!("{name}, no wall search, ε = δ/{}", (1.0 / f).round());
                case.row(&scene, setting, false, &small)?;
            }
        }
    }
    let mut rows = case.rows;
    let tangle = Scene::tangle();
    let inside_sphere = Camera::look_at(
        Vec3::new(0.1, 0.2, 0.85),
        Vec3::ZERO,
        Vec3::Y,
        60.0,
        size,
        size,
    );
    let inside_domain = Camera::look_at(
        Vec3::new(0.05, 0.1, 0.2),
        Vec3::new(0.3, 0.0, -1.0),
        Vec3::Y,
        70.0,
        size,
        size,
    );
    for (cam, name) in [
        (inside_sphere, "tangle, camera inside the sphere"),
        (inside_domain, "tangle, camera inside the domain"),
    ] {
        rows.extend(baseline_and_combined(
            "4. camera inside",
            name,
            &tangle,
            &cam,
        )?);
    }
    Ok(rows)
}

/// Failure 5 rows: a constant field (L = 0), an isovalue outside the range, an empty (neural)
/// domain; each in the baseline and combined modes. The reference of each is empty.
pub fn degenerate_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let mut rows = Vec::new();
    let cam = Camera::orbit(30.0, 20.0, 3.0, size, size);
    let constant = Scene::analytic(
        AnalyticValue::Constant { value: 1.0 },
        AnalyticSdf::unit_cube(),
        0.5,
        65,
    )?;
    let out_of_range = Scene::tangle().with_iso(0.5);
    let empty = empty_domain_net_scene()?;
    for (scene, name) in [
        (&constant, "constant field, L = 0"),
        (&out_of_range, "tangle, isovalue 0.5 above the range"),
        (&empty, "domain net +0.3 everywhere (empty domain)"),
    ] {
        rows.extend(baseline_and_combined(
            "5. degenerate data",
            name,
            scene,
            &cam,
        )?);
    }
    Ok(rows)
}

/// Refined-hit rows (issue 12 item 4): the depth error against the reference of the tangle (two
/// cameras) and of the stability scenes (guarded where a guard exists), every mode, with 0, 1
/// and 2 regula falsi iterations after the interpolation; "within δ/4" is the goal's measure.
pub fn refine_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let mut rows = Vec::new();
    let tangle = Scene::tangle();
    let bump = with_measured_lipschitz(&thin_bump_scene()?, 20_000, 1.25);
    let slabs = aliased_slab_net_scene()?;
    let slabs_guarded = with_measured_lipschitz(&slabs, 0, 1.0);
    let bars = sub_pixel_bars_scene()?;
    let grazing = grazing_face_scene()?;
    let cases: [(&str, &Scene, &Scene, Camera); 6] = [
        (
            "tangle, orbit 30°/20°",
            &tangle,
            &tangle,
            Camera::orbit(30.0, 20.0, 3.0, size, size),
        ),
        (
            "tangle, orbit −110°/−35°",
            &tangle,
            &tangle,
            Camera::orbit(-110.0, -35.0, 2.6, size, size),
        ),
        (
            "thin bump, L = 1.25 × sampled",
            &bump,
            &bump,
            thin_bump_camera(size),
        ),
        (
            "slab net, L = network bound",
            &slabs_guarded,
            &slabs,
            slab_camera(size),
        ),
        ("sub-pixel bars", &bars, &bars, bars_camera(size)),
        ("grazing face", &grazing, &grazing, grazing_camera(size)),
    ];
    for (name, scene, truth, cam) in &cases {
        let mut case = Case::new("6. refined hits", name, truth, cam)?;
        for mode in MarchMode::ALL {
            for iterations in [0u32, 1, 2] {
                let s = RenderSettings {
                    refine_iterations: iterations,
                    ..settings(mode)
                };
                let guarded = iterations == crate::settings::DEFAULT_REFINE_ITERATIONS;
                let what = format!("{}, {iterations} regula falsi", mode.name());
                case.row(scene, what, guarded, &s)?;
            }
        }
        rows.extend(case.rows);
    }
    Ok(rows)
}

/// Every row of the stability table at `size`² pixels.
pub fn all_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let mut rows = lipschitz_rows(size)?;
    rows.extend(kappa_rows(size)?);
    rows.extend(cascade_rows(size)?);
    rows.extend(grazing_rows(size)?);
    rows.extend(degenerate_rows(size)?);
    rows.extend(refine_rows(size)?);
    Ok(rows)
}

/// The rows as a markdown table.
pub fn markdown_table(rows: &[StabilityRow]) -> String {
    let mut s = String::from(
        "| failure | scene | setting | guard | ref hits | wrong (% of ref) | missed | spurious | far > 2δ | mean / max depth err | within δ/4 | outside domain | NaN | queries/px | max steps |\n\
         |---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let c = &r.cmp;
        s += &format!(
            "| {} | {} | {} | {} | {} | {} ({:.1} %) | {} | {} | {} | {:.4} / {:.3} | {:.2} % | {} | {} | {:.1} | {} |\n",
            r.failure,
            r.scene,
            r.setting,
            if r.guarded { "yes" } else { "no" },
            c.reference_hits,
            c.wrong(),
            100.0 * c.wrong_fraction(),
            c.missed,
            c.spurious,
            c.depth_far,
            c.depth_mean,
            c.depth_max,
            100.0 * c.close_fraction(),
            c.outside_domain,
            c.nan_depths,
            c.queries_per_pixel,
            c.max_steps,
        );
    }
    s
}
