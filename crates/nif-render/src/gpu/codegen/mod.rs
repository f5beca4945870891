//! Code generation: the march kernel specialised for one scene *shape*.
//!
//! A [`ShaderShape`] is everything about a scene that changes the code — which analytic fields,
//! the tree of an analytic SDF, each network's widths and depth and how its layers are written —
//! and nothing that only changes numbers. The numbers (weights, the normalisation, the analytic
//! fields' parameters, ω0) go into one parameter buffer laid out by [`ShaderShape::params`], so a
//! retrained network with the same shape reuses its pipeline and only re-uploads weights.
//!
//! The generated `scene_value(p)` and `scene_sdf(p)` are ports of `Scene::value_at` and
//! `Scene::sdf_at`: analytic fields map the normalised point to the world as `c + p·r`, evaluate in
//! world units and normalise (`2 (v − vmin)/(vmax − vmin) − 1`, or `v − vmin` for a constant
//! field; distances `/ r`); networks evaluate in normalised space with the CPU's summation order
//! (bias first, then inputs ascending) and its Fourier layout (sin k = 0..L, then cos k = 0..L, per
//! coordinate, scaled by ω0).
//!
//! ## Two ways to write a network ([`Layout`])
//!
//! - [`Layout::Unrolled`]: straight-line code, one `let` per activation, every weight a load at
//!   a constant index. `docs/DESIGN.md` measured it ~10× faster than loops over private arrays on
//!   lavapipe at widths 16–32, because activations stay in registers.
//! - [`Layout::Looped`]: loops over the storage buffer with activations in private arrays: code
//!   size independent of the width.
//!
//! The unrolled code grows with the square of the width: a residual block is 2m² multiply-adds.
//! [`NetLayout::Auto`] unrolls a network while it has at most [`UNROLL_MAX_MACS`] multiply-adds
//! and loops beyond that; the threshold and its measurements are in the constant's docs.
//!
//! ## How the generator is built
//!
//! What is emitted and what it is written in are kept apart, so that a second target language
//! (CUDA C, step 9) shares everything but the spelling:
//!
//! - `mod.rs` (here): the shape, its parameter buffer ([`ShaderShape::params`]: normalisation,
//!   then the value role, then the domain role) and the assembly of the scene part.
//! - `value.rs`, `domain.rs`: the two networks, emitted from nif-core's description of their
//!   layers ([`ValueNetSpec::layout`], [`DomainNetSpec::layout`]: names, shapes, activations
//!   and offsets in `flat_params`) moved to the network's base in the buffer
//!   ([`LayerLayout::at`](nif_core::nets::LayerLayout::at)). The generator computes no parameter
//!   count or offset of its own.
//! - `layer.rs`: one dense layer, unrolled or looped, from a `LayerLayout`, an unrolled network's
//!   chain of them and a scene's entry point over a network; both networks use it.
//! - `analytic.rs`: the normalisation, the analytic value fields and the SDF tree.
//! - `dialect.rs`: the `Dialect` trait, the handful of constructs the languages spell
//!   differently (types, `let` / `const auto`, `var`, loops, function signatures, array values,
//!   how a weight is loaded, `sin` / `__sinf`, float constants). The emitters write only the
//!   syntax the C family shares and call the dialect for the rest.
//! - `wgsl.rs`: the WGSL dialect (its sine is `nif_sin`, the CPU's polynomial, from
//!   `shaders/sine.wgsl`), the static shaders of `shaders/`, naga validation.
//!
//! - `cuda.rs`: the CUDA C++ dialect (`impl Dialect for Cuda`: `float`, `float3`, a by-value
//!   array struct for `Ty::Array`, `__device__` signatures, `const auto` lets, `__constant__
//!   float W[N]` behind `w(i)`, `nif_sin` — `__sinf` after range reduction —, `0.5f`), the
//!   static kernels of `shaders/cuda/` (ports of the WGSL, with the vector helpers the emitters
//!   call by name: `dot3`, `length3`, `max_element3`, `abs` / `max` on `float3`), and
//!   [`ShaderShape::scene_cuda`] / [`ShaderShape::march_cuda`], which call
//!   `ShaderShape::scene_source` with it as [`ShaderShape::scene_wgsl`] does with WGSL. The
//!   parameter buffer, the shapes and the emitters are the same for both languages; the tests of
//!   `dialect.rs` check that the CUDA output of every emitter has no WGSL left in it.

use std::fmt;

use nif_core::fields::AnalyticValue;
use nif_core::nets::{DEFAULT_OMEGA0, DomainNetSpec, ValueNetSpec};
use nif_core::{DomainSdf, Scene, ValueField};

use crate::{Error, Result};

mod analytic;
mod bricks;
pub mod cuda;
mod dialect;
mod domain;
mod layer;
mod peak;
mod value;
mod wgsl;

use dialect::Dialect;
use layer::Gen;
pub use peak::{PEAK_CHAIN_COUNTS, PEAK_FLOPS_PER_INVOCATION, PEAK_FMAS};
use value::ValueNetAt;
pub use wgsl::{
    COMMON_WGSL, LOD_WGSL, MARCH_WGSL, PEAK_WGSL, SHADE_WGSL, SINE_WGSL, lod_wgsl, peak_wgsl,
    validate_wgsl,
};

/// Networks with at most this many multiply-adds are unrolled by [`NetLayout::Auto`] on a
/// hardware adapter, where compilers keep straight-line activations in registers and build
/// pipelines in well under a second (a 64-wide, 2-block net is ~16 k multiply-adds).
pub const UNROLL_MAX_MACS: usize = 20_000;

/// The same threshold on a software adapter (lavapipe), where unrolling stops paying early.
/// Measured (`cargo bench -p nif-render --bench gpu -- mlp`, lavapipe, 2 busy cores, value nets
/// of 2 residual blocks, evaluations per second inside a loop of divergent trip count, as in
/// the march): width 8 (290 MACs) unrolled 0.61 M/s vs looped 0.34 M/s, pipeline build 1.9 s vs
/// 1.6 s; width 16 (1.1 k MACs) 0.18 vs 0.16 M/s, build 7.3 s vs 2.2 s; width 32 (4.2 k MACs)
/// unrolled builds take ~50–100 s (LLVM's coroutine splitting in llvmpipe is superlinear in
/// function size) while looped ones take ~2 s.
pub const SOFTWARE_UNROLL_MAX_MACS: usize = 1_000;

/// The threshold on a software adapter when the weights are baked into the code
/// ([`ShaderShape::march_wgsl_with`]): constant operands build faster and evaluate faster than
/// uniform loads, and a looped layer is not only slow there but wrong for wide nets: lavapipe
/// ends every loop of a SIMD vector after 65,535 iterations of all its loops together, which a
/// looped 41.5 k-parameter net reaches within two steps of a ray. So every net of the sizes nif
/// makes is unrolled. Measured on lavapipe (2 busy cores, `bench/wgpu_lanes.sh`): the first
/// frame of the hydrogen γ 50 net (4.8 k multiply-adds), build included, takes ~6.5 s; the
/// blobs net (41.5 k) ~4.5 min on a loaded machine, past the frame timeout, hence the
/// allowance for a new pipeline's first frame (`readback::PIPELINE_BUILD_GRACE`).
pub const SOFTWARE_BAKED_UNROLL_MAX_MACS: usize = 64_000;

/// How the caller wants networks written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum NetLayout {
    /// Unrolled up to [`UNROLL_MAX_MACS`] multiply-adds, looped beyond (the renderer uses
    /// [`SOFTWARE_UNROLL_MAX_MACS`] instead on a software adapter).
    #[default]
    Auto,
    /// Unrolled up to this many multiply-adds, looped beyond.
    UnrollUpTo(usize),
    /// Always unrolled.
    Unrolled,
    /// Always looped.
    Looped,
}

/// How one network is written (resolved from [`NetLayout`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layout {
    /// Straight-line code, activations in registers.
    Unrolled,
    /// Loops over the weight buffer, activations in private arrays.
    Looped,
}

impl Layout {
    fn resolve(asked: NetLayout, macs: usize) -> Self {
        match asked {
            NetLayout::Unrolled => Self::Unrolled,
            NetLayout::Looped => Self::Looped,
            NetLayout::Auto => Self::resolve(NetLayout::UnrollUpTo(UNROLL_MAX_MACS), macs),
            NetLayout::UnrollUpTo(max) if macs <= max => Self::Unrolled,
            NetLayout::UnrollUpTo(_) => Self::Looped,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Unrolled => "unrolled",
            Self::Looped => "looped",
        }
    }
}

/// The shape of the value role.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum ValueShape {
    /// [`AnalyticValue::Tangle`].
    Tangle,
    /// [`AnalyticValue::Constant`].
    Constant,
    /// [`AnalyticValue::Radial`].
    Radial,
    /// [`AnalyticValue::Gaussian`].
    Gaussian,
    /// A value network.
    Net {
        /// Fourier frequencies L.
        fourier: u32,
        /// Width m.
        width: usize,
        /// Residual blocks l.
        blocks: usize,
        /// How it is written.
        layout: Layout,
    },
}

impl ValueShape {
    /// The analytic value fields, each once: shape corpora iterate over them.
    pub const ANALYTIC: [ValueShape; 4] = [
        ValueShape::Tangle,
        ValueShape::Constant,
        ValueShape::Radial,
        ValueShape::Gaussian,
    ];
}

/// The shape of an analytic SDF tree.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum SdfShape {
    /// A ball.
    Sphere,
    /// An axis-aligned box.
    Box,
    /// A torus around y.
    Torus,
    /// A capped cylinder along the coordinate axis it names (0 = x, 1 = y, 2 = z).
    Cylinder(u8),
    /// A box along three orthonormal axes of its own.
    OrientedBox,
    /// A capped cylinder along a unit direction of its own.
    OrientedCylinder,
    /// `a ∪ b`.
    Union(Box<SdfShape>, Box<SdfShape>),
    /// `a ∩ b`.
    Intersection(Box<SdfShape>, Box<SdfShape>),
    /// `a \ b`.
    Difference(Box<SdfShape>, Box<SdfShape>),
}

impl SdfShape {
    /// `(sphere \ (box ∪ torus)) ∩ box`: every leaf and every operator, two deep, for the shape
    /// corpora that must reach every emitter.
    pub fn every_operator() -> Self {
        SdfShape::Intersection(
            Box::new(SdfShape::Difference(
                Box::new(SdfShape::Sphere),
                Box::new(SdfShape::Union(
                    Box::new(SdfShape::Box),
                    Box::new(SdfShape::Torus),
                )),
            )),
            Box::new(SdfShape::Box),
        )
    }
}

/// The shape of the domain role.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum DomainShape {
    /// An analytic SDF tree.
    Analytic(SdfShape),
    /// A domain network.
    Net {
        /// Hidden ReLU layers p.
        hidden_layers: usize,
        /// Width q.
        width: usize,
        /// How it is written.
        layout: Layout,
    },
}

/// Where the kernel reads the scene's numbers from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WeightBinding {
    /// A uniform buffer (`array<vec4<f32>, N/4>`), up to [`UNIFORM_MAX_FLOATS`]: loads at
    /// constant offsets are scalar broadcasts. On lavapipe a storage-buffer load inside the march
    /// loop's divergent control flow is a per-lane gather; measured 20–40× slower per frame on
    /// a 16-wide network (see [`crate::gpu`]).
    Uniform,
    /// A storage buffer (`array<f32, N>`), for scenes with more numbers than a uniform buffer
    /// holds.
    Storage,
}

/// Floats a uniform weight buffer may hold: 64 KiB, WebGPU's guaranteed
/// `max_uniform_buffer_binding_size`.
pub const UNIFORM_MAX_FLOATS: usize = 16 * 1024;

/// Everything about a scene that changes the march kernel's code: the key of the pipeline cache.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ShaderShape {
    /// The value role.
    pub value: ValueShape,
    /// The domain role.
    pub domain: DomainShape,
    /// Where the numbers are read from.
    pub weights: WeightBinding,
    /// Local Lipschitz bricks per axis ([`nif_core::LipschitzBricks`]), if the scene has them.
    pub bricks: Option<u32>,
}

/// Floats of the normalisation block at the start of the parameter buffer: c (3), r, vmin,
/// vmax − vmin.
const NORM_PARAMS: usize = 6;
/// Where the normalisation's centre c starts (3 floats).
const NORM_CENTRE: usize = 0;
/// Where its radius r is.
const NORM_RADIUS: usize = 3;
/// Where vmin is.
const NORM_VMIN: usize = 4;
/// Where vmax − vmin is.
const NORM_RANGE: usize = 5;

/// The nif-core description of a value network of this shape. ω0 is a number in the parameter
/// buffer, not part of the shape, and changes no layer.
fn value_spec(fourier: u32, width: usize, blocks: usize) -> ValueNetSpec {
    ValueNetSpec {
        fourier,
        width,
        blocks,
        omega0: DEFAULT_OMEGA0,
    }
}

/// The nif-core description of a domain network of this shape.
fn domain_spec(hidden_layers: usize, width: usize) -> DomainNetSpec {
    DomainNetSpec {
        hidden_layers,
        width,
    }
}

/// Where each role's numbers start in the parameter buffer.
#[derive(Clone, Copy, Debug)]
struct ParamsAt {
    /// The value role: ω0 then the network's flat parameters, or the analytic field's numbers.
    value: usize,
    /// The domain role: the network's flat parameters, or the SDF tree's numbers.
    domain: usize,
    /// The local Lipschitz bricks (`bricks::params`), if any.
    bricks: usize,
    /// Floats in all.
    len: usize,
}

impl fmt::Display for ShaderShape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.value {
            ValueShape::Tangle => write!(f, "value tangle")?,
            ValueShape::Constant => write!(f, "value constant")?,
            ValueShape::Radial => write!(f, "value radial")?,
            ValueShape::Gaussian => write!(f, "value gaussian")?,
            ValueShape::Net {
                fourier,
                width,
                blocks,
                layout,
            } => write!(
                f,
                "value net (Fourier L = {fourier}, width {width}, {blocks} residual blocks, {})",
                layout.name()
            )?,
        }
        write!(f, ", domain ")?;
        match &self.domain {
            DomainShape::Analytic(s) => s.fmt_tree(f)?,
            DomainShape::Net {
                hidden_layers,
                width,
                layout,
            } => write!(
                f,
                "net ({hidden_layers} hidden layers of width {width}, {})",
                layout.name()
            )?,
        }
        match self.bricks {
            Some(n) => write!(f, ", {n}³ Lipschitz bricks"),
            None => Ok(()),
        }
    }
}

impl ShaderShape {
    /// The shape of `scene`, with networks written as `layout` asks.
    pub fn of(scene: &Scene, layout: NetLayout) -> Self {
        let value = match &scene.value {
            ValueField::Analytic(AnalyticValue::Tangle) => ValueShape::Tangle,
            ValueField::Analytic(AnalyticValue::Constant { .. }) => ValueShape::Constant,
            ValueField::Analytic(AnalyticValue::Radial { .. }) => ValueShape::Radial,
            ValueField::Analytic(AnalyticValue::Gaussian { .. }) => ValueShape::Gaussian,
            ValueField::Net(n) => ValueShape::Net {
                fourier: n.spec.fourier,
                width: n.spec.width,
                blocks: n.spec.blocks,
                layout: Layout::resolve(layout, n.spec.macs()),
            },
        };
        let domain = match &scene.domain {
            DomainSdf::Analytic(s) => DomainShape::Analytic(SdfShape::of(s)),
            DomainSdf::Net(n) => DomainShape::Net {
                hidden_layers: n.spec.hidden_layers,
                width: n.spec.width,
                layout: Layout::resolve(layout, n.spec.macs()),
            },
        };
        let mut shape = Self {
            value,
            domain,
            weights: WeightBinding::Storage,
            bricks: scene
                .bricks
                .as_ref()
                .map(nif_core::LipschitzBricks::per_axis),
        };
        if shape.param_count() <= UNIFORM_MAX_FLOATS {
            shape.weights = WeightBinding::Uniform;
        }
        shape
    }

    /// Where each role starts in the parameter buffer, and its length.
    fn params_at(&self) -> ParamsAt {
        let value_len = match &self.value {
            ValueShape::Net {
                fourier,
                width,
                blocks,
                ..
            } => 1 + value_spec(*fourier, *width, *blocks).parameters(),
            analytic => analytic::value_param_count(analytic).unwrap_or_default(),
        };
        let domain_len = match &self.domain {
            DomainShape::Analytic(s) => s.param_count(),
            DomainShape::Net {
                hidden_layers,
                width,
                ..
            } => domain_spec(*hidden_layers, *width).parameters(),
        };
        let value = NORM_PARAMS;
        let domain = value + value_len;
        let bricks = domain + domain_len;
        ParamsAt {
            value,
            domain,
            bricks,
            len: bricks + bricks::param_count(self.bricks),
        }
    }

    /// Where the networks' weights and biases lie in the parameter buffer (not ω0, the
    /// normalisation or an analytic field's numbers): what [`dialect::Baked`] writes into the
    /// code. Empty for an analytic scene.
    fn net_params(&self, at: ParamsAt) -> Vec<std::ops::Range<usize>> {
        let mut nets = Vec::new();
        if matches!(self.value, ValueShape::Net { .. }) {
            nets.push(at.value + 1..at.domain);
        }
        if matches!(self.domain, DomainShape::Net { .. }) {
            nets.push(at.domain..at.len);
        }
        nets
    }

    /// Whether the scene has a network, whose weights [`Self::scene_wgsl_with`] can bake in.
    pub fn has_net(&self) -> bool {
        !self.net_params(self.params_at()).is_empty()
    }

    /// Loop iterations of the march kernel's loop body at most, per iteration of the march
    /// loop: one, plus one SDF and one value evaluation's inner loops for networks written
    /// [`Layout::Looped`] (`Gen::loop_layer`: per output, one iteration and one per input; the
    /// residual blocks and hidden layers one more each; the output layer one per input). What
    /// lavapipe's loop limit counts (`shaders/march.wgsl`).
    pub fn loop_iterations_per_step(&self) -> u64 {
        let layer = |l: &nif_core::nets::LayerLayout| (l.outputs * (l.inputs + 1)) as u64;
        let mut n = 1;
        if let ValueShape::Net {
            fourier,
            width,
            blocks,
            layout: Layout::Looped,
        } = &self.value
        {
            let spec = value_spec(*fourier, *width, *blocks);
            let layout = spec.layout();
            n += layer(&layout.first) + layout.out.inputs as u64;
            n += layout
                .blocks
                .iter()
                .map(|b| 1 + layer(&b.a) + layer(&b.b))
                .sum::<u64>();
        }
        if let DomainShape::Net {
            hidden_layers,
            width,
            layout: Layout::Looped,
        } = &self.domain
        {
            let layout = domain_spec(*hidden_layers, *width).layout();
            n += layout.out.inputs as u64;
            n += layout.hidden.iter().map(|h| 1 + layer(h)).sum::<u64>();
        }
        n
    }

    /// Floats in the parameter buffer.
    pub fn param_count(&self) -> usize {
        self.params_at().len
    }

    /// The parameter buffer of `scene` (which must have this shape): the normalisation
    /// (c, r, vmin, vmax − vmin), then the value role (ω0 and `ValueNet::flat_params`, or the
    /// analytic field's numbers), then the domain role (`DomainNet::flat_params`, or the SDF
    /// tree's numbers depth first), then the local Lipschitz bricks if any (`bricks::params`).
    pub fn params(&self, scene: &Scene) -> Result<Vec<f32>> {
        if Self::of(scene, NetLayout::Auto).without_layouts() != self.clone().without_layouts() {
            return Err(Error::Gpu(format!(
                "the scene does not have the shader's shape ({self})"
            )));
        }
        let n = &scene.norm;
        let mut out = Vec::with_capacity(self.param_count());
        out.extend_from_slice(&n.centre);
        out.extend_from_slice(&[n.radius, n.vmin, n.vmax - n.vmin]);
        debug_assert_eq!(out.len(), NORM_PARAMS);
        match &scene.value {
            ValueField::Analytic(field) => analytic::value_params(field, &mut out),
            ValueField::Net(v) => {
                out.push(v.spec.omega0);
                out.extend_from_slice(&v.flat_params());
            }
        }
        match &scene.domain {
            DomainSdf::Analytic(s) => SdfShape::params(s, &mut out),
            DomainSdf::Net(d) => out.extend_from_slice(&d.flat_params()),
        }
        bricks::params(scene, &mut out);
        if out.len() != self.param_count() {
            return Err(Error::Gpu(format!(
                "parameter buffer of {} floats, expected {} for {self}",
                out.len(),
                self.param_count()
            )));
        }
        Ok(out)
    }

    /// The shape with every choice of how to write it (layouts, weight binding) fixed.
    fn without_layouts(mut self) -> Self {
        self.weights = WeightBinding::Storage;
        if let ValueShape::Net { layout, .. } = &mut self.value {
            *layout = Layout::Unrolled;
        }
        if let DomainShape::Net { layout, .. } = &mut self.domain {
            *layout = Layout::Unrolled;
        }
        self
    }

    /// The generated part of the march module: the `W` binding and `scene_value` /
    /// `scene_sdf` with everything they call.
    pub fn scene_wgsl(&self) -> String {
        self.scene_wgsl_with(None)
    }

    /// [`Self::scene_wgsl`], with the networks' weights and biases from the parameter buffer
    /// `baked` into the code where it reads them at constant indices (see [`dialect::Baked`]);
    /// `baked` must be [`Self::params`] of the scene.
    pub fn scene_wgsl_with(&self, baked: Option<&[f32]>) -> String {
        self.scene_source(&wgsl::Wgsl, baked)
    }

    /// The generated scene code in dialect `d`: the parameter buffer and its loads, the
    /// normalisation, `scene_value` and `scene_sdf` with everything they call; with `baked`,
    /// the buffer's numbers are written in where they are read at constant indices.
    pub(crate) fn scene_source(&self, d: &dyn Dialect, baked: Option<&[f32]>) -> String {
        let at = self.params_at();
        let nets = self.net_params(at);
        let with_numbers;
        let d: &dyn Dialect = match baked {
            Some(params) if !nets.is_empty() => {
                with_numbers = dialect::Baked {
                    inner: d,
                    params,
                    nets: &nets,
                };
                &with_numbers
            }
            _ => d,
        };
        let mut g = Gen::new(d);
        match baked {
            Some(_) if !nets.is_empty() => {
                g.line(&format!("// Generated for: {self}, its weights baked in."))
            }
            _ => g.line(&format!("// Generated for: {self}.")),
        }
        g.src.push_str(&d.weight_buffer(self.weights, at.len));
        g.normalisation();
        match &self.value {
            ValueShape::Net {
                fourier,
                width,
                blocks,
                layout,
            } => {
                let net = ValueNetAt {
                    omega0: at.value,
                    base: at.value + 1,
                };
                g.value_net(&value_spec(*fourier, *width, *blocks), net, *layout);
            }
            analytic => g.analytic_value(analytic, at.value),
        }
        match &self.domain {
            DomainShape::Net {
                hidden_layers,
                width,
                layout,
            } => g.domain_net(&domain_spec(*hidden_layers, *width), at.domain, *layout),
            DomainShape::Analytic(tree) => g.analytic_sdf(tree, at.domain),
        }
        g.local_bounds(self.bricks, at.bricks);
        g.src
    }

    /// The whole march module: common.wgsl, sine.wgsl, the generated scene, shade.wgsl,
    /// march.wgsl.
    pub fn march_wgsl(&self) -> String {
        self.march_wgsl_with(None)
    }

    /// [`Self::march_wgsl`] with the scene's numbers `baked` in ([`Self::scene_wgsl_with`]).
    pub fn march_wgsl_with(&self, baked: Option<&[f32]>) -> String {
        let scene = self.scene_wgsl_with(baked);
        let mut s = String::with_capacity(scene.len() + 16 * 1024);
        for part in [COMMON_WGSL, SINE_WGSL, &scene, SHADE_WGSL, MARCH_WGSL] {
            s.push_str(part);
            s.push('\n');
        }
        s
    }
}

/// A float as an exact literal, the same in WGSL and C: Rust's shortest round-trip form, which
/// always has a `.` or an exponent, suffixed with `f`.
fn lit(x: f32) -> String {
    format!("{x:?}f")
}

/// [`lit`], with a negative number in parentheses so that it can follow any operator
/// (`v - (-0.5f)`).
fn lit_operand(x: f32) -> String {
    let s = lit(x);
    if x.is_sign_negative() {
        format!("({s})")
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_core::nets::{DomainNetSpec, ValueNetSpec};
    use nif_core::{DomainNet, ValueNet};

    #[test]
    fn literals_round_trip_exactly() {
        for x in [std::f32::consts::PI, 0.1, 1e-7, 3.0e38, -0.5, 1.0] {
            let s = lit(x);
            let back: f32 = s.trim_end_matches('f').parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{s}");
        }
    }

    #[test]
    fn params_follow_the_shape() {
        let scene = Scene::tangle();
        let shape = ShaderShape::of(&scene, NetLayout::Auto);
        assert_eq!(shape.to_string(), "value tangle, domain box");
        let p = shape.params(&scene).unwrap();
        assert_eq!(p.len(), shape.param_count());
        assert_eq!(p[3], scene.norm.radius);
        assert_eq!(&p[6..12], &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        let mut net_scene = scene.clone();
        let v = ValueNet::init(
            ValueNetSpec {
                fourier: 2,
                width: 5,
                blocks: 1,
                omega0: 30.0,
            },
            3,
        )
        .unwrap();
        net_scene.value = ValueField::Net(v.clone());
        net_scene.domain = DomainSdf::Net(
            DomainNet::init(
                DomainNetSpec {
                    hidden_layers: 2,
                    width: 4,
                },
                4,
            )
            .unwrap(),
        );
        let shape = ShaderShape::of(&net_scene, NetLayout::Looped);
        let p = shape.params(&net_scene).unwrap();
        assert_eq!(p[6], 30.0);
        assert_eq!(&p[7..7 + v.parameters()], v.flat_params().as_slice());
        // A scene of another shape is refused.
        assert!(shape.params(&scene).is_err());
    }

    #[test]
    fn auto_layout_unrolls_small_and_loops_wide_networks() {
        let mut scene = Scene::tangle();
        for (width, blocks, want) in [(16, 2, Layout::Unrolled), (128, 8, Layout::Looped)] {
            scene.value = ValueField::Net(ValueNet::zeros(ValueNetSpec {
                fourier: 0,
                width,
                blocks,
                omega0: 30.0,
            }));
            let value = ShaderShape::of(&scene, NetLayout::Auto).value;
            assert!(
                matches!(value, ValueShape::Net { layout, .. } if layout == want),
                "width {width}, {blocks} blocks: {value:?}"
            );
        }
    }
}
