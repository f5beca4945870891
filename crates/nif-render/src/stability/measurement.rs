//! Measuring a render against the trusted reference: [`reference_frame`] (an exhaustive fine
//! baseline march of the true scene), [`compare`] and [`measure`] into a [`Comparison`];
//! [`render_cascade`] for a proposed change to the cascade, and [`check_finite_networks`], the
//! guard against networks the renderer would turn into NaN depths.

use nif_core::nets::Dense;
use nif_core::{Camera, DomainSdf, Scene, ValueField};
use serde::Serialize;

use crate::cascade::MissHandDown;
use crate::cpu::CpuRenderer;
use crate::{Error, Frame, MarchMode, RenderSettings, Renderer, Result};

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
    /// Pixels both hit.
    pub both_hit: usize,
    /// Pixels both hit within δ/4 of the reference depth (issue 12's goal: 99 % of hits).
    pub depth_close: usize,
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

    /// [`Self::depth_close`] as a fraction of the pixels both hit (1 when none are).
    pub fn close_fraction(&self) -> f64 {
        if self.both_hit == 0 {
            1.0
        } else {
            self.depth_close as f64 / self.both_hit as f64
        }
    }

    /// Hit-mask disagreement as a fraction of all pixels.
    pub fn mask_disagreement(&self) -> f64 {
        (self.missed + self.spurious) as f64 / self.pixels.max(1) as f64
    }
}

/// The trusted reference: a baseline march of `truth` at δ/10, ε = δ/100, κ = 1 unless the domain
/// is a network (then its default), four times the fine scene's default step budget, and an SDF
/// query at every sample (no [`RenderSettings::inside_skip`]).
pub fn reference_frame(truth: &Scene, camera: &Camera) -> Result<Frame> {
    reference_frame_with(truth, camera, |_| {})
}

/// [`reference_frame`] with its settings changed by `change` first (for example the box clip
/// off, to measure what the clip changes in the reference itself).
pub fn reference_frame_with(
    truth: &Scene,
    camera: &Camera,
    change: impl FnOnce(&mut RenderSettings),
) -> Result<Frame> {
    let mut fine = truth.clone();
    fine.step_delta /= REFERENCE_REFINEMENT;
    let settings = RenderSettings {
        max_steps: Some(fine.default_max_steps().saturating_mul(4)),
        epsilon_factor: 0.1,
        refine_hits: true,
        inside_skip: false,
        ..RenderSettings::mode(MarchMode::Baseline)
    };
    let mut settings = settings;
    change(&mut settings);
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
    let close = f64::from(truth.step_delta) / 4.0;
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
                c.depth_close += usize::from(err <= close);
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
    c.both_hit = both;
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
