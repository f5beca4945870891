//! The stability suite's library half (DESIGN.md, "Where the methods fail"): scenes that provoke
//! each failure mode of the renderer contract, a trusted reference to measure them against, the
//! measurements (hit-mask disagreement, depth error, hits outside the true domain, queries per
//! pixel), and the guards as scene or settings transformations. The Lipschitz bounds they use are
//! measured on the fields and networks themselves by [`nif_core::lipschitz`].
//!
//! The trusted reference is an exhaustive baseline march of the *true* scene at a tenth of δ
//! (κ = 1 on an exact SDF, ε = δ/100, four times the default step budget): the same rule as the
//! contract tests' `fine_march`, batched through the CPU renderer.
//!
//! Failure modes, in the order of DESIGN.md (each builder's doc says what it provokes):
//! 1. [`thin_bump_scene`], [`aliased_slab_net_scene`]: the data's finite-difference L is far
//!    below the field's real slope, so Lipschitz-adaptive steps jump over thin features. Guards:
//!    [`sampled_lipschitz`] × a margin, or [`value_net_lipschitz_bound`] (a true upper bound).
//! 2. [`overestimating_wall_scene`]: a neural SDF that overestimates distance ×c; sphere tracing
//!    steps through a thin wall unless κ ≤ 1/c. Guard: [`safe_kappa`] from
//!    [`domain_net_lipschitz_bound`] or [`sampled_sdf_lipschitz`].
//! 3. [`sub_pixel_bars_scene`]: bars thinner than a coarse pixel in front of a surface; the
//!    cascade hands their fine rays a start depth behind them. Guards: fewer LoD levels, a larger
//!    `lipschitz_safety` in the retraction. [`render_cascade`] runs the renderer's one cascade
//!    with another policy for coarse misses ([`MissHandDown`]) to measure a proposed change.
//! 4. [`grazing_face_scene`]: an isosurface meeting the domain boundary at a grazing angle is lost
//!    in a band up to ε deep (the first inside sample lands past it); rays grazing a face; cameras
//!    inside the sphere and inside the domain. Guard: ε = δ/10.
//! 5. Degenerate data: [`empty_domain_net_scene`], constant fields, isovalues out of range, and
//!    non-finite network weights ([`check_finite_networks`]).
//!
//! [`sampled_lipschitz`]: nif_core::lipschitz::sampled_lipschitz
//! [`value_net_lipschitz_bound`]: nif_core::lipschitz::value_net_lipschitz_bound
//! [`safe_kappa`]: nif_core::lipschitz::safe_kappa
//! [`domain_net_lipschitz_bound`]: nif_core::lipschitz::domain_net_lipschitz_bound
//! [`sampled_sdf_lipschitz`]: nif_core::lipschitz::sampled_sdf_lipschitz

use nif_core::lipschitz::{
    domain_net_lipschitz_bound, lattice_lipschitz, safe_kappa, sampled_sdf_lipschitz,
    value_net_lipschitz_bound, with_measured_lipschitz,
};
use nif_core::nets::{Dense, DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
use nif_core::{
    AnalyticSdf, AnalyticValue, Camera, DomainSdf, Normalisation, Scene, ValueField, Vec3,
};
use serde::Serialize;

use crate::cpu::CpuRenderer;
use crate::{Error, Frame, MarchMode, RenderSettings, Renderer, Result, Retraction};

/// How much finer than δ the reference march steps.
pub const REFERENCE_REFINEMENT: f32 = 10.0;

/// How a frame compares with the trusted reference, pixel by pixel.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Comparison {
    /// Pixels compared.
    pub pixels: usize,
    /// Pixels the reference shows the isosurface at.
    pub reference_hits: usize,
    /// Pixels the frame shows the isosurface at.
    pub hits: usize,
    /// Reference hits the frame misses.
    pub missed: usize,
    /// Frame hits the reference does not have.
    pub spurious: usize,
    /// Both hit, but more than the tolerance apart in depth (a surface behind the true one).
    pub depth_far: usize,
    /// Mean |depth − reference depth| over pixels both hit (normalised units).
    pub depth_mean: f64,
    /// Largest |depth − reference depth| over pixels both hit.
    pub depth_max: f64,
    /// Frame hits whose point lies outside the true domain by more than the tolerance.
    pub outside_domain: usize,
    /// Frame depths that are NaN (never a valid answer).
    pub nan_depths: usize,
    /// SDF + value queries per final pixel, every pass and shading included.
    pub queries_per_pixel: f64,
    /// Most steps any final-pass ray took.
    pub max_steps: u32,
}

impl Comparison {
    /// Pixels that show something other than the reference: missed, spurious or far in depth.
    pub fn wrong(&self) -> usize {
        self.missed + self.spurious + self.depth_far
    }

    /// [`Self::wrong`] as a fraction of the reference's hits (of all pixels when it has none).
    pub fn wrong_fraction(&self) -> f64 {
        self.wrong() as f64 / self.reference_hits.max(1) as f64
    }

    /// Hit-mask disagreement as a fraction of all pixels.
    pub fn mask_disagreement(&self) -> f64 {
        (self.missed + self.spurious) as f64 / self.pixels.max(1) as f64
    }
}

/// The trusted reference: a baseline march of `truth` at δ/10, ε = δ/100, κ = 1 unless the domain
/// is a network (then its default), and four times the fine scene's default step budget.
pub fn reference_frame(truth: &Scene, camera: &Camera) -> Result<Frame> {
    let mut fine = truth.clone();
    fine.step_delta /= REFERENCE_REFINEMENT;
    let settings = RenderSettings {
        max_steps: Some(fine.default_max_steps().saturating_mul(4)),
        epsilon_factor: 0.1,
        refine_hits: true,
        ..RenderSettings::mode(MarchMode::Baseline)
    };
    CpuRenderer::new().render(&fine, camera, &settings)
}

/// Compares `frame` with `reference` (both of `camera`); depth tolerance and domain tolerance
/// are `tol` (normalised units), domain membership is judged by `truth`'s SDF.
pub fn compare(
    frame: &Frame,
    reference: &Frame,
    truth: &Scene,
    camera: &Camera,
    tol: f32,
) -> Comparison {
    let basis = camera.basis();
    let mut c = Comparison {
        pixels: frame.hit.len(),
        queries_per_pixel: frame.stats.queries_per_pixel(),
        max_steps: frame.steps.iter().copied().max().unwrap_or(0),
        ..Comparison::default()
    };
    let (mut sum, mut both) = (0.0f64, 0usize);
    for (i, (&hit, &ref_hit)) in frame.hit.iter().zip(&reference.hit).enumerate() {
        let depth = frame.depth[i];
        c.nan_depths += usize::from(depth.is_nan());
        c.hits += usize::from(hit);
        c.reference_hits += usize::from(ref_hit);
        match (hit, ref_hit) {
            (true, true) => {
                let err = f64::from((depth - reference.depth[i]).abs());
                let err = if err.is_nan() { f64::INFINITY } else { err };
                sum += err;
                both += 1;
                c.depth_max = c.depth_max.max(err);
                c.depth_far += usize::from(err > f64::from(tol));
            }
            (true, false) => c.spurious += 1,
            (false, true) => c.missed += 1,
            (false, false) => {}
        }
        if hit {
            let (x, y) = (i as u32 % camera.width, i as u32 / camera.width);
            let dir = camera.ray_dir(&basis, x as f32 + 0.5, y as f32 + 0.5);
            let p = camera.eye + depth * dir;
            let s = truth.sdf_at(p);
            c.outside_domain += usize::from(s > tol || s.is_nan());
        }
    }
    c.depth_mean = if both > 0 { sum / both as f64 } else { 0.0 };
    c
}

/// Renders `scene` with `settings` and compares it with `reference` (of `truth`), at a depth
/// tolerance of 2δ.
pub fn measure(
    scene: &Scene,
    truth: &Scene,
    reference: &Frame,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<Comparison> {
    let frame = CpuRenderer::new().render(scene, camera, settings)?;
    Ok(compare(
        &frame,
        reference,
        truth,
        camera,
        2.0 * truth.step_delta,
    ))
}

/// One line of the stability table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StabilityRow {
    /// The failure mode (DESIGN.md's list).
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

/// Rejects networks with a non-finite weight or bias, naming the layer: the renderer would
/// otherwise turn them into NaN depths. (Loading a `.nif` file already rejects them; this covers
/// networks built or edited in memory.)
pub fn check_finite_networks(scene: &Scene) -> Result<()> {
    let check = |what: &str, layers: &mut dyn Iterator<Item = &Dense>| -> Result<()> {
        for (i, l) in layers.enumerate() {
            if l.weight.iter().chain(&l.bias).any(|x| !x.is_finite()) {
                return Err(Error::Core(nif_core::Error::InvalidNetwork(format!(
                    "{what} network layer {i} has a non-finite parameter"
                ))));
            }
        }
        Ok(())
    };
    if let ValueField::Net(n) = &scene.value {
        check("value", &mut n.layers())?;
    }
    if let DomainSdf::Net(n) = &scene.domain {
        check("domain", &mut n.layers())?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Scenes that provoke each failure mode
// ---------------------------------------------------------------------------------------------

/// The identity normalisation (world = normalised) with values in `[vmin, vmax]`.
fn unit_norm(vmin: f32, vmax: f32) -> Normalisation {
    Normalisation {
        centre: [0.0; 3],
        radius: 1.0,
        vmin,
        vmax,
    }
}

/// Failure 1, analytic: a narrow Gaussian bump (σ = 0.04 normalised) placed halfway between the
/// points of a 17³ data lattice, in the cube domain, isovalue at half its peak; δ from a 129³
/// lattice, and L as preprocessing would find it on the 17³ lattice (far below the real slope).
pub fn thin_bump_scene() -> Result<Scene> {
    let r = 3f32.sqrt();
    let centre = [0.0625 * r; 3];
    let value = AnalyticValue::Gaussian {
        centre,
        sigma: 0.04 * r,
        amplitude: 1.0,
    };
    let mut scene = Scene::analytic(value, AnalyticSdf::unit_cube(), 0.5, 129)?;
    // The fine lattice misses the exact peak; the range is the field's, [0, 1].
    scene.norm.vmin = 0.0;
    scene.norm.vmax = 1.0;
    scene.lipschitz = lattice_lipschitz(&scene, 17);
    Ok(scene)
}

/// The exact gradient bound of [`thin_bump_scene`]'s field (normalised units).
pub fn thin_bump_true_lipschitz(scene: &Scene) -> f32 {
    match &scene.value {
        ValueField::Analytic(v) => {
            v.gradient_bound(Vec3::splat(-1.0), Vec3::splat(1.0))
                .unwrap_or(0.0)
                * scene.norm.slope_scale()
        }
        ValueField::Net(n) => value_net_lipschitz_bound(n),
    }
}

/// A camera looking at the bump of [`thin_bump_scene`] with a narrow field of view.
pub fn thin_bump_camera(size: u32) -> Camera {
    let c = Vec3::splat(0.0625);
    Camera::look_at(c + Vec3::new(1.2, 0.9, 2.4), c, Vec3::Y, 9.0, size, size)
}

/// Frequency of [`aliased_slab_net_scene`]'s wave: 1.1 × the one a 9³ lattice cannot see.
pub const SLAB_WAVE: f32 = 1.1 * 2.0 * std::f32::consts::PI / 0.25;

/// Failure 1, neural: a hand-set one-neuron value network `f = sin(k·x)` (k = [`SLAB_WAVE`]) in a
/// ball of radius 0.9, isovalue 0.9 (thin slabs where sin > 0.9), δ = 1/128. L is what a 9³ data
/// lattice measures: its spacing is nearly a period, so it sees almost no slope (aliasing).
pub fn aliased_slab_net_scene() -> Result<Scene> {
    let spec = ValueNetSpec {
        fourier: 0,
        width: 1,
        blocks: 0,
        omega0: 1.0,
    };
    let mut net = ValueNet::zeros(spec);
    net.first.weight = vec![SLAB_WAVE, 0.0, 0.0];
    net.out.weight = vec![1.0];
    let mut scene = Scene {
        value: ValueField::Net(net),
        domain: DomainSdf::Analytic(AnalyticSdf::Sphere {
            centre: [0.0; 3],
            radius: 0.9,
        }),
        norm: unit_norm(-1.0, 1.0),
        iso: 0.9,
        lipschitz: 0.0,
        step_delta: 1.0 / 128.0,
    };
    scene.lipschitz = lattice_lipschitz(&scene, 9);
    scene.validate()?;
    Ok(scene)
}

/// A camera looking across the slabs of [`aliased_slab_net_scene`].
pub fn slab_camera(size: u32) -> Camera {
    Camera::orbit(70.0, 15.0, 3.0, size, size)
}

/// Failure 2: a wall |x| ≤ w/2 (w = 0.06 normalised, about 4δ) whose SDF is a hand-set ReLU
/// network `c·(relu(x) + relu(−x) − w/2)` that overestimates the distance by `factor` = c, and an
/// isosurface (the plane x ≈ 0, a radial field centred far away) inside the wall. Returns the
/// neural scene and the exact one (the box SDF of the same wall), which is the truth.
pub fn overestimating_wall_scene(factor: f32) -> Result<(Scene, Scene)> {
    let w = 0.06;
    let mut net = DomainNet::zeros(DomainNetSpec {
        hidden_layers: 1,
        width: 2,
    });
    net.hidden[0].weight = vec![1.0, 0.0, 0.0, -1.0, 0.0, 0.0];
    net.out.weight = vec![factor, factor];
    net.out.bias = vec![-factor * w / 2.0];
    let value = AnalyticValue::Radial {
        centre: [-100.0, 0.0, 0.0],
    };
    let truth = Scene {
        value: ValueField::Analytic(value),
        domain: DomainSdf::Analytic(AnalyticSdf::Box {
            centre: [0.0; 3],
            half_extents: [w / 2.0, 2.0, 2.0],
        }),
        norm: unit_norm(99.0, 101.0),
        iso: 100.0,
        lipschitz: 1.0,
        step_delta: 1.0 / 64.0,
    };
    truth.validate()?;
    let neural = Scene {
        domain: DomainSdf::Net(net),
        ..truth.clone()
    };
    neural.validate()?;
    Ok((neural, truth))
}

/// A camera facing the wall of [`overestimating_wall_scene`], slightly oblique.
pub fn wall_camera(size: u32) -> Camera {
    Camera::orbit(75.0, 10.0, 3.0, size, size)
}

/// Failure 3: five bars 0.024 wide (under one fine pixel at 64², about a tenth of a coarse one) in
/// front of a box, and a sphere isosurface (radius 0.6) that crosses both. Coarse rays between
/// the bars hit the back of the sphere and hand that depth to the fine rays on the bars.
pub fn sub_pixel_bars_scene() -> Result<Scene> {
    let mut domain = AnalyticSdf::Box {
        centre: [0.0, 0.0, -0.6],
        half_extents: [0.8, 0.8, 0.3],
    };
    for y in [-0.3f32, -0.15, 0.0, 0.15, 0.3] {
        let bar = AnalyticSdf::Box {
            centre: [0.0, y, 0.55],
            half_extents: [0.45, 0.012, 0.12],
        };
        domain = domain.union(bar);
    }
    let scene = Scene {
        value: ValueField::Analytic(AnalyticValue::Radial { centre: [0.0; 3] }),
        domain: DomainSdf::Analytic(domain),
        norm: unit_norm(0.0, 1.0),
        iso: 0.6,
        lipschitz: 2.0,
        step_delta: 0.01,
    };
    scene.validate()?;
    Ok(scene)
}

/// The camera of [`sub_pixel_bars_scene`]: on the +z axis, looking at the bars.
pub fn bars_camera(size: u32) -> Camera {
    Camera::orbit(0.0, 0.0, 3.0, size, size)
}

/// Failure 4: a low box whose top face (y = 0) the camera's rays graze, touching (a seam at
/// x = −0.45) a taller box that holds the isosurface, a sheet x ≈ −0.5 of a radial field centred
/// at x = 3.5. Toward its rim the sheet curves to within δ of the tall box's front face, so it
/// meets the domain boundary at a grazing angle: rays whose first inside sample lands past it
/// (ε = δ puts it up to δ deep) never bracket the crossing.
pub fn grazing_face_scene() -> Result<Scene> {
    let low = AnalyticSdf::Box {
        centre: [0.1, -0.3, 0.0],
        half_extents: [0.55, 0.3, 0.6],
    };
    let tall = AnalyticSdf::Box {
        centre: [-0.55, 0.1, 0.0],
        half_extents: [0.1, 0.5, 0.5],
    };
    let scene = Scene {
        value: ValueField::Analytic(AnalyticValue::Radial {
            centre: [3.5, 0.0, 0.0],
        }),
        domain: DomainSdf::Analytic(low.union(tall)),
        norm: unit_norm(2.5, 4.5),
        iso: 4.0,
        lipschitz: 1.0,
        step_delta: 1.0 / 64.0,
    };
    scene.validate()?;
    Ok(scene)
}

/// The camera of [`grazing_face_scene`]: a hair above the low box's top face, looking along it.
pub fn grazing_camera(size: u32) -> Camera {
    let eye = Vec3::new(2.5, 0.04, 0.0);
    Camera::look_at(eye, Vec3::new(-1.0, 0.04, 0.0), Vec3::Y, 30.0, size, size)
}

/// Failure 5: a domain network whose output is +0.3 everywhere (an empty domain).
pub fn empty_domain_net_scene() -> Result<Scene> {
    let mut net = DomainNet::zeros(DomainNetSpec {
        hidden_layers: 2,
        width: 4,
    });
    net.out.bias = vec![0.3];
    let scene = Scene {
        domain: DomainSdf::Net(net),
        ..Scene::tangle()
    };
    scene.validate()?;
    Ok(scene)
}

// ---------------------------------------------------------------------------------------------
// An experimental cascade: what a coarse miss hands down
// ---------------------------------------------------------------------------------------------

pub use crate::cascade::MissHandDown;

/// The CPU renderer with its cascade's coarse misses handing down `miss`
/// ([`CpuRenderer::render_with_hand_down`]); with [`MissHandDown::Contract`] it is
/// [`CpuRenderer::render`] exactly.
pub fn render_cascade(
    scene: &Scene,
    camera: &Camera,
    settings: &RenderSettings,
    miss: MissHandDown,
) -> Result<Frame> {
    CpuRenderer::new().render_with_hand_down(scene, camera, settings, miss)
}

// ---------------------------------------------------------------------------------------------
// The table
// ---------------------------------------------------------------------------------------------

fn settings(mode: MarchMode) -> RenderSettings {
    RenderSettings::mode(mode)
}

struct Case<'a> {
    failure: &'static str,
    scene_name: &'a str,
    truth: &'a Scene,
    reference: &'a Frame,
    camera: &'a Camera,
}

impl Case<'_> {
    fn row(
        &self,
        scene: &Scene,
        setting: String,
        guarded: bool,
        s: &RenderSettings,
    ) -> Result<StabilityRow> {
        Ok(StabilityRow {
            failure: self.failure,
            scene: self.scene_name.to_string(),
            setting,
            guarded,
            cmp: measure(scene, self.truth, self.reference, self.camera, s)?,
        })
    }

    /// A row rendered by [`render_cascade`] with [`MissHandDown::Handed`].
    fn row_handed(
        &self,
        scene: &Scene,
        setting: String,
        s: &RenderSettings,
    ) -> Result<StabilityRow> {
        let frame = render_cascade(scene, self.camera, s, MissHandDown::Handed)?;
        let tol = 2.0 * self.truth.step_delta;
        Ok(StabilityRow {
            failure: self.failure,
            scene: self.scene_name.to_string(),
            setting,
            guarded: false,
            cmp: compare(&frame, self.reference, self.truth, self.camera, tol),
        })
    }
}

/// Failure 1 rows: the thin bump (adaptive, L from the 17³ lattice; safety ×2, ×4; L from
/// [`sampled_lipschitz`] × 1.25) and the aliased slab network (L from the 9³ lattice; from
/// [`value_net_lipschitz_bound`]); the baseline's cost for comparison.
///
/// [`sampled_lipschitz`]: nif_core::lipschitz::sampled_lipschitz
pub fn lipschitz_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let mut rows = Vec::new();
    let bump = thin_bump_scene()?;
    let cam = thin_bump_camera(size);
    let reference = reference_frame(&bump, &cam)?;
    let name = format!(
        "Gaussian bump σ=0.04 between 17³ lattice points; L {:.2} (true {:.1})",
        bump.lipschitz,
        thin_bump_true_lipschitz(&bump)
    );
    let case = Case {
        failure: "1. L below the real slope",
        scene_name: &name,
        truth: &bump,
        reference: &reference,
        camera: &cam,
    };
    let adaptive = settings(MarchMode::Adaptive);
    rows.push(case.row(&bump, "adaptive, lattice L".into(), false, &adaptive)?);
    for s in [2.0f32, 4.0] {
        let st = RenderSettings {
            lipschitz_safety: s,
            ..adaptive
        };
        rows.push(case.row(&bump, format!("adaptive, lipschitz_safety {s}"), false, &st)?);
    }
    let guarded = with_measured_lipschitz(&bump, 20_000, 1.25);
    rows.push(case.row(
        &guarded,
        format!("adaptive, L = 1.25 × sampled ({:.1})", guarded.lipschitz),
        true,
        &adaptive,
    )?);
    rows.push(case.row(
        &bump,
        "baseline (fixed δ)".into(),
        true,
        &settings(MarchMode::Baseline),
    )?);

    let slabs = aliased_slab_net_scene()?;
    let cam = slab_camera(size);
    let reference = reference_frame(&slabs, &cam)?;
    let name = format!(
        "value net sin(kx), k={SLAB_WAVE:.1}, iso 0.9; L {:.2} from a 9³ lattice",
        slabs.lipschitz
    );
    let case = Case {
        failure: "1. L below the real slope",
        scene_name: &name,
        truth: &slabs,
        reference: &reference,
        camera: &cam,
    };
    rows.push(case.row(&slabs, "adaptive, lattice L".into(), false, &adaptive)?);
    let guarded = with_measured_lipschitz(&slabs, 0, 1.0);
    rows.push(case.row(
        &guarded,
        format!("adaptive, L = network bound ({:.1})", guarded.lipschitz),
        true,
        &adaptive,
    )?);
    rows.push(case.row(
        &slabs,
        "baseline (fixed δ)".into(),
        true,
        &settings(MarchMode::Baseline),
    )?);
    Ok(rows)
}

/// Failure 2 rows: the ×2 overestimating wall at κ = 1, 0.9, 0.5, and κ from the network's bound
/// and from its sampled gradient × 1.1.
pub fn kappa_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let (neural, truth) = overestimating_wall_scene(2.0)?;
    let cam = wall_camera(size);
    let reference = reference_frame(&truth, &cam)?;
    let name = "ReLU-net SDF = 2 × wall SDF (wall 0.06 ≈ 4δ)";
    let case = Case {
        failure: "2. SDF overestimates",
        scene_name: name,
        truth: &truth,
        reference: &reference,
        camera: &cam,
    };
    let mut rows = Vec::new();
    for k in [1.0f32, 0.9, 0.5] {
        let s = RenderSettings {
            kappa: Some(k),
            ..settings(MarchMode::Combined)
        };
        rows.push(case.row(&neural, format!("combined, κ = {k}"), k <= 0.5, &s)?);
    }
    let DomainSdf::Net(net) = &neural.domain else {
        return Err(Error::InvalidSettings(
            "the wall's domain is a network".into(),
        ));
    };
    let kb = safe_kappa(domain_net_lipschitz_bound(net));
    let s = RenderSettings {
        kappa: Some(kb),
        ..settings(MarchMode::Combined)
    };
    rows.push(case.row(
        &neural,
        format!("combined, κ = 1/bound = {kb:.3}"),
        true,
        &s,
    )?);
    let ks = safe_kappa(1.1 * sampled_sdf_lipschitz(&neural, 4000));
    let s = RenderSettings {
        kappa: Some(ks),
        ..settings(MarchMode::Combined)
    };
    rows.push(case.row(
        &neural,
        format!("combined, κ = 1/(1.1 × sampled) = {ks:.3}"),
        true,
        &s,
    )?);
    let exact = RenderSettings {
        kappa: Some(1.0),
        ..settings(MarchMode::Combined)
    };
    rows.push(case.row(&truth, "exact SDF, κ = 1 (cost floor)".into(), true, &exact)?);
    Ok(rows)
}

/// Failure 3 rows: the sub-pixel bars in the combined and LoD modes with 4 levels (derived and
/// literal retraction, each also with [`MissHandDown::Handed`]), 2 levels, safety ×8 in the
/// retraction, and one level (no cascade); the tangle with either retraction.
pub fn cascade_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let scene = sub_pixel_bars_scene()?;
    let cam = bars_camera(size);
    let reference = reference_frame(&scene, &cam)?;
    let name = "5 bars 0.024 wide (≈ 1/10 coarse px at 64²) in front of a surface";
    let case = Case {
        failure: "3. cascade skips sub-pixel features",
        scene_name: name,
        truth: &scene,
        reference: &reference,
        camera: &cam,
    };
    let mut rows = Vec::new();
    for mode in [MarchMode::Lod, MarchMode::Combined] {
        for retraction in [Retraction::Derived, Retraction::Literal] {
            let s = RenderSettings {
                retraction,
                ..settings(mode)
            };
            rows.push(case.row(
                &scene,
                format!("{}, K = 4, {retraction:?}", mode.name()),
                false,
                &s,
            )?);
            let setting = format!(
                "{}, K = 4, {retraction:?}, misses hand down nothing",
                mode.name()
            );
            rows.push(case.row_handed(&scene, setting, &s)?);
        }
        let s = RenderSettings {
            lod_levels: 2,
            ..settings(mode)
        };
        rows.push(case.row(&scene, format!("{}, K = 2", mode.name()), false, &s)?);
        let s = RenderSettings {
            lipschitz_safety: 8.0,
            ..settings(mode)
        };
        rows.push(case.row(
            &scene,
            format!("{}, K = 4, lipschitz_safety 8", mode.name()),
            false,
            &s,
        )?);
    }
    rows.push(case.row(
        &scene,
        "adaptive (K = 1, no cascade)".into(),
        true,
        &settings(MarchMode::Adaptive),
    )?);
    rows.push(case.row(
        &scene,
        "baseline (K = 1)".into(),
        true,
        &settings(MarchMode::Baseline),
    )?);
    let tangle = Scene::tangle();
    let cam = Camera::orbit(30.0, 20.0, 3.0, size, size);
    let reference = reference_frame(&tangle, &cam)?;
    let case = Case {
        failure: "3. cascade retraction",
        scene_name: "tangle",
        truth: &tangle,
        reference: &reference,
        camera: &cam,
    };
    for retraction in [Retraction::Derived, Retraction::Literal] {
        let s = RenderSettings {
            retraction,
            ..settings(MarchMode::Combined)
        };
        rows.push(case.row(
            &tangle,
            format!("combined, K = 4, {retraction:?}"),
            retraction == Retraction::Derived,
            &s,
        )?);
        let setting = format!("combined, K = 4, {retraction:?}, misses hand down nothing");
        rows.push(case.row_handed(&tangle, setting, &s)?);
    }
    rows.push(case.row(
        &tangle,
        "adaptive (K = 1)".into(),
        true,
        &settings(MarchMode::Adaptive),
    )?);
    Ok(rows)
}

/// Failure 4 rows: the grazing seam with ε = δ (the default), δ/10 and δ/100, and with 4× the
/// step budget (which is not what binds); the tangle seen from inside the sphere and from inside
/// the domain.
pub fn grazing_rows(size: u32) -> Result<Vec<StabilityRow>> {
    let mut rows = Vec::new();
    let scene = grazing_face_scene()?;
    let cam = grazing_camera(size);
    let reference = reference_frame(&scene, &cam)?;
    let name = "sheet meeting a box face at a grazing angle; rays grazing a lower face";
    let case = Case {
        failure: "4. grazing rays, seams",
        scene_name: name,
        truth: &scene,
        reference: &reference,
        camera: &cam,
    };
    let budget = scene.default_max_steps();
    for mode in [MarchMode::Baseline, MarchMode::Combined] {
        rows.push(case.row(
            &scene,
            format!("{}, ε = δ (default)", mode.name()),
            false,
            &settings(mode),
        )?);
        let more = RenderSettings {
            max_steps: Some(budget * 4),
            ..settings(mode)
        };
        rows.push(case.row(
            &scene,
            format!("{}, ε = δ, 4× step budget", mode.name()),
            false,
            &more,
        )?);
        for f in [0.1f32, 0.01] {
            let small = RenderSettings {
                epsilon_factor: f,
                ..settings(mode)
            };
            rows.push(case.row(
                &scene,
                format!("{}, ε = δ/{}", mode.name(), (1.0 / f).round()),
                true,
                &small,
            )?);
        }
    }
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
        let reference = reference_frame(&tangle, &cam)?;
        let case = Case {
            failure: "4. camera inside",
            scene_name: name,
            truth: &tangle,
            reference: &reference,
            camera: &cam,
        };
        for mode in [MarchMode::Baseline, MarchMode::Combined] {
            rows.push(case.row(&tangle, mode.name().into(), true, &settings(mode))?);
        }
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
        let reference = reference_frame(scene, &cam)?;
        let case = Case {
            failure: "5. degenerate data",
            scene_name: name,
            truth: scene,
            reference: &reference,
            camera: &cam,
        };
        for mode in [MarchMode::Baseline, MarchMode::Combined] {
            rows.push(case.row(scene, mode.name().into(), true, &settings(mode))?);
        }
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
    Ok(rows)
}

/// The rows as a markdown table.
pub fn markdown_table(rows: &[StabilityRow]) -> String {
    let mut s = String::from(
        "| failure | scene | setting | guard | ref hits | wrong (% of ref) | missed | spurious | far > 2δ | mean / max depth err | outside domain | NaN | queries/px | max steps |\n\
         |---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let c = &r.cmp;
        s += &format!(
            "| {} | {} | {} | {} | {} | {} ({:.1} %) | {} | {} | {} | {:.4} / {:.3} | {} | {} | {:.1} | {} |\n",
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
            c.outside_domain,
            c.nan_depths,
            c.queries_per_pixel,
            c.max_steps,
        );
    }
    s
}
