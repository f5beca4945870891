//! What a caller can ask of a render: the marching mode of `docs/DESIGN.md` and its knobs.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The four modes of the renderer contract; they differ only in where rays start and how far
/// they step inside the domain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MarchMode {
    /// Fixed steps δ inside the domain, one pass at full resolution.
    Baseline,
    /// Lipschitz-adaptive steps `max(δ, |r|/L)` (Eq. 3), one pass.
    Adaptive,
    /// Fixed steps, with the level-of-detail cascade (Eq. 4).
    Lod,
    /// Adaptive steps and the cascade.
    Combined,
}

impl MarchMode {
    /// All four, in the paper's order.
    pub const ALL: [Self; 4] = [Self::Baseline, Self::Adaptive, Self::Lod, Self::Combined];

    /// Whether steps inside the domain are Lipschitz-adaptive.
    pub fn adaptive(self) -> bool {
        matches!(self, Self::Adaptive | Self::Combined)
    }

    /// Whether the level-of-detail cascade runs.
    pub fn lod(self) -> bool {
        matches!(self, Self::Lod | Self::Combined)
    }

    /// The mode's name as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Adaptive => "adaptive",
            Self::Lod => "lod",
            Self::Combined => "combined",
        }
    }
}

impl std::str::FromStr for MarchMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                Error::InvalidSettings(format!(
                    "unknown mode {s:?} (expected baseline, adaptive, lod or combined)"
                ))
            })
    }
}

/// Which passes clip their rays to a box domain ([`RenderSettings::box_clip`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxClip {
    /// None: the box's SDF is sphere traced like any domain's.
    Off,
    /// The pass whose hits are shown (a one-pass mode's only pass, the cascade's last): its
    /// rays query no SDF. The cascade's coarse passes sphere trace the box and rescue at its
    /// wall ([`RenderSettings::wall_rescue`]), whose samples before the wall let them hand
    /// down deeper than clipped coarse rays can: the value queries of the traced frame, with
    /// the last pass's SDF queries gone (`DESIGN.md`, "The box clip").
    Shown,
    /// Every pass, the cascade's coarse passes too: no SDF query at all and the fewest queries
    /// in all, but more value queries in the finer passes of a grid's cascade (measured: the
    /// same CPU time as the others).
    #[default]
    All,
}

impl BoxClip {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Shown => "shown",
            Self::All => "all",
        }
    }
}

impl std::str::FromStr for BoxClip {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "off" | "false" => Ok(Self::Off),
            "shown" | "true" => Ok(Self::Shown),
            "all" => Ok(Self::All),
            _ => Err(Error::InvalidSettings(format!(
                "{s:?} is not a box clip: off, shown or all"
            ))),
        }
    }
}

/// How a coarse pass's depth is pulled back before a finer pass reuses it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Retraction {
    /// `docs/DESIGN.md`'s dimensionally consistent form `d̂ = d − δ − L·d·p / (2‖∇f‖)`.
    Derived,
    /// Eq. 4 as printed, `d̂ = d − δ − d·p·L·δ / (2‖∇f‖)`, kept so the stability suite can
    /// measure it.
    Literal,
    /// No retraction: the coarse ray's step history ([`crate::march::RayState::cover`]). Each
    /// sample bounds a ball that holds no hit (`κ·s` outside the domain, `|f − iso| / L`
    /// inside); a finer ray through the coarse pixel runs within `τ·p/2` of the coarse ray, and
    /// the ray hands down the furthest depth to which those balls cover it without a gap.
    History,
}

/// Everything about a render except the scene and the camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// Marching mode.
    pub mode: MarchMode,
    /// Steps per ray per pass before it gives up (a miss), counted in SDF queries (the samples
    /// that [`Self::inside_skip`] spares one are capped at as many again); `None`: the scene's
    /// default.
    pub max_steps: Option<u32>,
    /// Sphere-tracing factor κ ∈ (0, 1]; `None`: the scene's default (1 analytic, 0.9 neural).
    pub kappa: Option<f32>,
    /// Smallest sphere-tracing step ε as a multiple of δ (stops rays stalling at the wall).
    pub epsilon_factor: f32,
    /// Multiplies the scene's L before adaptive steps and retraction (≥ 1 is safer).
    pub lipschitz_safety: f32,
    /// Passes K of the level-of-detail cascade (the paper's 4); ignored without LoD.
    pub lod_levels: u32,
    /// Which retraction the cascade uses.
    pub retraction: Retraction,
    /// Place a hit between its last two samples by linear interpolation of the residual (costs
    /// no queries); otherwise the hit is the first sample past the crossing.
    pub refine_hits: bool,
    /// With `refine_hits`: regula falsi iterations after the interpolation, one value query each,
    /// in the pass whose hits are shown (`STABILITY.md`, "Refined hits", for the default).
    #[serde(default = "default_refine_iterations")]
    pub refine_iterations: u32,
    /// SDF queries at most spent placing a sample on the domain's wall where a ray enters or
    /// leaves it, so an isosurface that meets the wall is bracketed (0: off; `STABILITY.md`
    /// row 4 for the default and its cost).
    #[serde(default = "default_wall_search")]
    pub wall_search: u32,
    /// Under [`Retraction::History`], in a domain that is an analytic axis-aligned box: an
    /// outside sample whose SDF ball is too thin to go on covering the finer rays takes one
    /// value query at its nearest point of the box, and covers with that value's ball shrunk
    /// by the distance (`DESIGN.md`, "The wall rescue"). Moves no ray of the coarse passes; only
    /// how deep the cascade hands down changes.
    #[serde(default = "default_wall_rescue")]
    pub wall_rescue: bool,
    /// A sample within the ball of radius `κ·|s|` around the ray's last inside sample (SDF `s`),
    /// marching inside, takes its value query only: the sphere tracing's trust in `κ·s` as a
    /// distance, used inside the domain too (`DESIGN.md`, "The inside skip"). Changes no hit of
    /// an exact SDF; `false` queries the SDF at every sample, as the exhaustive references do.
    #[serde(default = "default_inside_skip")]
    pub inside_skip: bool,
    /// In a domain that is an analytic axis-aligned box (every grid's): the rays of the passes
    /// it names are clipped to the box at their start and march only inside it, with no SDF
    /// query, their last sample on the box's far wall (`DESIGN.md`, "The box clip").
    #[serde(default)]
    pub box_clip: BoxClip,
}

fn default_wall_rescue() -> bool {
    true
}

fn default_inside_skip() -> bool {
    true
}

/// [`RenderSettings::wall_search`]'s default, and what settings serialised without it read.
pub const DEFAULT_WALL_SEARCH: u32 = 2;

fn default_wall_search() -> u32 {
    DEFAULT_WALL_SEARCH
}

/// [`RenderSettings::refine_iterations`]' default, and what settings serialised without it read.
pub const DEFAULT_REFINE_ITERATIONS: u32 = 0;

fn default_refine_iterations() -> u32 {
    DEFAULT_REFINE_ITERATIONS
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            mode: MarchMode::Combined,
            max_steps: None,
            kappa: None,
            epsilon_factor: 1.0,
            lipschitz_safety: 1.0,
            lod_levels: 4,
            retraction: Retraction::History,
            refine_hits: true,
            refine_iterations: DEFAULT_REFINE_ITERATIONS,
            wall_search: DEFAULT_WALL_SEARCH,
            wall_rescue: true,
            inside_skip: true,
            box_clip: BoxClip::All,
        }
    }
}

impl RenderSettings {
    /// Default settings in `mode`.
    pub fn mode(mode: MarchMode) -> Self {
        Self {
            mode,
            ..Self::default()
        }
    }

    /// Steps per ray per pass on `scene`: [`Self::max_steps`], or the scene's default.
    pub fn max_steps_for(&self, scene: &nif_core::Scene) -> u32 {
        self.max_steps.unwrap_or_else(|| scene.default_max_steps())
    }

    /// These settings with [`Self::box_clip`] off: a box domain's SDF sphere traced like any
    /// other's (what the wall search, the wall rescue and the inside skip act on).
    pub fn unclipped(self) -> Self {
        Self {
            box_clip: BoxClip::Off,
            ..self
        }
    }

    /// Passes this render makes: K with the cascade, else 1.
    pub fn passes(&self) -> u32 {
        if self.mode.lod() { self.lod_levels } else { 1 }
    }

    /// Checks the knobs are in range.
    pub fn validate(&self) -> Result<()> {
        if let Some(k) = self.kappa
            && !(k > 0.0 && k <= 1.0)
        {
            return Err(Error::InvalidSettings(format!(
                "κ = {k} must lie in (0, 1]"
            )));
        }
        if !(self.epsilon_factor > 0.0 && self.epsilon_factor.is_finite()) {
            return Err(Error::InvalidSettings("ε factor must be positive".into()));
        }
        if !(self.lipschitz_safety > 0.0 && self.lipschitz_safety.is_finite()) {
            return Err(Error::InvalidSettings(
                "Lipschitz safety factor must be positive".into(),
            ));
        }
        if self.lod_levels == 0 || self.lod_levels > 8 {
            return Err(Error::InvalidSettings(format!(
                "{} LoD levels: must lie in 1..=8",
                self.lod_levels
            )));
        }
        if self.refine_iterations > 16 {
            return Err(Error::InvalidSettings(format!(
                "{} refine iterations: must lie in 0..=16",
                self.refine_iterations
            )));
        }
        if self.wall_search > 16 {
            return Err(Error::InvalidSettings(format!(
                "a wall search of {} queries: must lie in 0..=16",
                self.wall_search
            )));
        }
        if self.max_steps == Some(0) {
            return Err(Error::InvalidSettings(
                "max steps must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Settings serialised before step 8 (no refinement iterations, no wall search) read with
    /// today's defaults, and keep the retraction they name (the derived one, the default until
    /// the step history); out-of-range knobs are errors.
    #[test]
    fn old_settings_read_with_the_defaults_and_bad_knobs_are_refused() {
        let old = r#"{"mode":"combined","max_steps":null,"kappa":null,"epsilon_factor":1.0,
            "lipschitz_safety":1.0,"lod_levels":4,"retraction":"derived","refine_hits":true}"#;
        let s: RenderSettings = serde_json::from_str(old).expect("old settings");
        assert_eq!(
            s,
            RenderSettings {
                retraction: Retraction::Derived,
                ..RenderSettings::default()
            }
        );
        for bad in [
            RenderSettings {
                refine_iterations: 17,
                ..RenderSettings::default()
            },
            RenderSettings {
                wall_search: 17,
                ..RenderSettings::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
