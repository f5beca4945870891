//! WGSL code generation: the march kernel specialised for one scene *shape*.
//!
//! A [`ShaderShape`] is everything about a scene that changes the code — which analytic fields,
//! the tree of an analytic SDF, each network's widths and depth and how its layers are written —
//! and nothing that only changes numbers. The numbers (weights, the normalisation, the analytic
//! fields' parameters, ω0) go into one storage buffer laid out by [`ShaderShape::params`], so a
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
//!   a constant index. DESIGN.md measured it ~10× faster than loops over private arrays on
//!   lavapipe at widths 16–32, because activations stay in registers.
//! - [`Layout::Looped`]: loops over the storage buffer with activations in private arrays: code
//!   size independent of the width.
//!
//! The unrolled code grows with the square of the width: a residual block is 2m² multiply-adds.
//! [`NetLayout::Auto`] unrolls a network while it has at most [`UNROLL_MAX_MACS`] multiply-adds
//! and loops beyond that; the threshold and its measurements are in the constant's docs.

use std::fmt::{self, Write as _};

use nif_core::fields::{AnalyticSdf, AnalyticValue};
use nif_core::nets::{DomainNet, ValueNet};
use nif_core::{DomainSdf, Scene, ValueField};

use crate::{Error, Result};

/// `shaders/common.wgsl`: parameters, buffers, glam-order vector helpers.
pub const COMMON_WGSL: &str = include_str!("../../../../shaders/common.wgsl");
/// `shaders/march.wgsl`: the per-pixel march kernel.
pub const MARCH_WGSL: &str = include_str!("../../../../shaders/march.wgsl");
/// `shaders/shade.wgsl`: headlight shading.
pub const SHADE_WGSL: &str = include_str!("../../../../shaders/shade.wgsl");
/// `shaders/lod.wgsl`: retraction and the ×2 upscale with the 3×3 cross min-pool.
pub const LOD_WGSL: &str = include_str!("../../../../shaders/lod.wgsl");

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

/// The shape of an analytic SDF tree.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum SdfShape {
    /// A ball.
    Sphere,
    /// An axis-aligned box.
    Box,
    /// A torus around y.
    Torus,
    /// `a ∪ b`.
    Union(Box<SdfShape>, Box<SdfShape>),
    /// `a ∩ b`.
    Intersection(Box<SdfShape>, Box<SdfShape>),
    /// `a \ b`.
    Difference(Box<SdfShape>, Box<SdfShape>),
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
}

/// Floats of the normalisation block at the start of the parameter buffer: c (3), r, vmin,
/// vmax − vmin.
const NORM_PARAMS: usize = 6;

fn value_macs(n: &ValueNet) -> usize {
    let s = &n.spec;
    s.inputs() * s.width + s.blocks * 2 * s.width * s.width + s.width
}

fn domain_macs(n: &DomainNet) -> usize {
    let s = &n.spec;
    3 * s.width + s.hidden_layers.saturating_sub(1) * s.width * s.width + s.width
}

impl SdfShape {
    fn of(sdf: &AnalyticSdf) -> Self {
        let pair =
            |a: &AnalyticSdf, b: &AnalyticSdf| (Box::new(Self::of(a)), Box::new(Self::of(b)));
        match sdf {
            AnalyticSdf::Sphere { .. } => Self::Sphere,
            AnalyticSdf::Box { .. } => Self::Box,
            AnalyticSdf::Torus { .. } => Self::Torus,
            AnalyticSdf::Union { a, b } => {
                let (a, b) = pair(a, b);
                Self::Union(a, b)
            }
            AnalyticSdf::Intersection { a, b } => {
                let (a, b) = pair(a, b);
                Self::Intersection(a, b)
            }
            AnalyticSdf::Difference { a, b } => {
                let (a, b) = pair(a, b);
                Self::Difference(a, b)
            }
        }
    }

    fn params(sdf: &AnalyticSdf, out: &mut Vec<f32>) {
        match sdf {
            AnalyticSdf::Sphere { centre, radius } => {
                out.extend_from_slice(centre);
                out.push(*radius);
            }
            AnalyticSdf::Box {
                centre,
                half_extents,
            } => {
                out.extend_from_slice(centre);
                out.extend_from_slice(half_extents);
            }
            AnalyticSdf::Torus {
                centre,
                major,
                minor,
            } => {
                out.extend_from_slice(centre);
                out.extend_from_slice(&[*major, *minor]);
            }
            AnalyticSdf::Union { a, b }
            | AnalyticSdf::Intersection { a, b }
            | AnalyticSdf::Difference { a, b } => {
                Self::params(a, out);
                Self::params(b, out);
            }
        }
    }

    fn param_count(&self) -> usize {
        match self {
            Self::Sphere => 4,
            Self::Box => 6,
            Self::Torus => 5,
            Self::Union(a, b) | Self::Intersection(a, b) | Self::Difference(a, b) => {
                a.param_count() + b.param_count()
            }
        }
    }

    fn fmt_tree(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut op = |name: &str, a: &Self, b: &Self| {
            write!(f, "{name}(")?;
            a.fmt_tree(f)?;
            write!(f, ", ")?;
            b.fmt_tree(f)?;
            write!(f, ")")
        };
        match self {
            Self::Sphere => write!(f, "sphere"),
            Self::Box => write!(f, "box"),
            Self::Torus => write!(f, "torus"),
            Self::Union(a, b) => op("union", a, b),
            Self::Intersection(a, b) => op("intersection", a, b),
            Self::Difference(a, b) => op("difference", a, b),
        }
    }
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
            DomainShape::Analytic(s) => s.fmt_tree(f),
            DomainShape::Net {
                hidden_layers,
                width,
                layout,
            } => write!(
                f,
                "net ({hidden_layers} hidden layers of width {width}, {})",
                layout.name()
            ),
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
                layout: Layout::resolve(layout, value_macs(n)),
            },
        };
        let domain = match &scene.domain {
            DomainSdf::Analytic(s) => DomainShape::Analytic(SdfShape::of(s)),
            DomainSdf::Net(n) => DomainShape::Net {
                hidden_layers: n.spec.hidden_layers,
                width: n.spec.width,
                layout: Layout::resolve(layout, domain_macs(n)),
            },
        };
        let mut shape = Self {
            value,
            domain,
            weights: WeightBinding::Storage,
        };
        if shape.param_count() <= UNIFORM_MAX_FLOATS {
            shape.weights = WeightBinding::Uniform;
        }
        shape
    }

    fn value_param_count(&self) -> usize {
        match &self.value {
            ValueShape::Tangle => 0,
            ValueShape::Constant => 1,
            ValueShape::Radial => 3,
            ValueShape::Gaussian => 5,
            ValueShape::Net {
                fourier,
                width,
                blocks,
                ..
            } => {
                let n_in = if *fourier > 0 {
                    6 * *fourier as usize
                } else {
                    3
                };
                1 + n_in * width + width + blocks * 2 * (width * width + width) + width + 1
            }
        }
    }

    fn domain_param_count(&self) -> usize {
        match &self.domain {
            DomainShape::Analytic(s) => s.param_count(),
            DomainShape::Net {
                hidden_layers,
                width,
                ..
            } => 4 * width + hidden_layers.saturating_sub(1) * (width * width + width) + width + 1,
        }
    }

    /// Floats in the parameter buffer.
    pub fn param_count(&self) -> usize {
        NORM_PARAMS + self.value_param_count() + self.domain_param_count()
    }

    /// The parameter buffer of `scene` (which must have this shape): the normalisation
    /// (c, r, vmin, vmax − vmin), then the value role (ω0 and `ValueNet::flat_params`, or the
    /// analytic field's numbers), then the domain role (`DomainNet::flat_params`, or the SDF
    /// tree's numbers depth first).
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
        match &scene.value {
            ValueField::Analytic(AnalyticValue::Tangle) => {}
            ValueField::Analytic(AnalyticValue::Constant { value }) => out.push(*value),
            ValueField::Analytic(AnalyticValue::Radial { centre }) => out.extend_from_slice(centre),
            ValueField::Analytic(AnalyticValue::Gaussian {
                centre,
                sigma,
                amplitude,
            }) => {
                out.extend_from_slice(centre);
                out.extend_from_slice(&[*sigma, *amplitude]);
            }
            ValueField::Net(v) => {
                out.push(v.spec.omega0);
                for l in v.layers() {
                    out.extend_from_slice(&l.weight);
                    out.extend_from_slice(&l.bias);
                }
            }
        }
        match &scene.domain {
            DomainSdf::Analytic(s) => SdfShape::params(s, &mut out),
            DomainSdf::Net(d) => {
                for l in d.layers() {
                    out.extend_from_slice(&l.weight);
                    out.extend_from_slice(&l.bias);
                }
            }
        }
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
        let mut g = Gen::default();
        let value_base = NORM_PARAMS;
        let domain_base = value_base + self.value_param_count();
        let n = self.param_count();
        let _ = match self.weights {
            WeightBinding::Storage => writeln!(
                g.src,
                "// Generated for: {self}.\n@group(0) @binding(1) var<storage, read> W: array<f32, {n}>;\n\n\
                 fn w(i: u32) -> f32 {{\n    return W[i];\n}}\n"
            ),
            WeightBinding::Uniform => writeln!(
                g.src,
                "// Generated for: {self}.\n@group(0) @binding(1) var<uniform> W: array<vec4<f32>, {}>;\n\n\
                 fn w(i: u32) -> f32 {{\n    return W[i >> 2u][i & 3u];\n}}\n",
                n.div_ceil(4)
            ),
        };
        g.normalisation();
        match &self.value {
            ValueShape::Net {
                fourier,
                width,
                blocks,
                layout,
            } => {
                match layout {
                    Layout::Unrolled => g.value_net_unrolled(value_base, *fourier, *width, *blocks),
                    Layout::Looped => g.value_net_looped(value_base, *fourier, *width, *blocks),
                }
                g.line("fn scene_value(p: vec3<f32>) -> f32 {\n    return value_net(p);\n}\n");
            }
            analytic => g.analytic_value(analytic, value_base),
        }
        match &self.domain {
            DomainShape::Net {
                hidden_layers,
                width,
                layout,
            } => {
                match layout {
                    Layout::Unrolled => g.domain_net_unrolled(domain_base, *hidden_layers, *width),
                    Layout::Looped => g.domain_net_looped(domain_base, *hidden_layers, *width),
                }
                g.line("fn scene_sdf(p: vec3<f32>) -> f32 {\n    return domain_net(p);\n}\n");
            }
            DomainShape::Analytic(tree) => g.analytic_sdf(tree, domain_base),
        }
        g.src
    }

    /// The whole march module: common.wgsl, the generated scene, shade.wgsl, march.wgsl.
    pub fn march_wgsl(&self) -> String {
        let scene = self.scene_wgsl();
        let mut s = String::with_capacity(scene.len() + 16 * 1024);
        for part in [COMMON_WGSL, &scene, SHADE_WGSL, MARCH_WGSL] {
            s.push_str(part);
            s.push('\n');
        }
        s
    }
}

/// The LoD module: common.wgsl and lod.wgsl (the same for every scene).
pub fn lod_wgsl() -> String {
    format!("{COMMON_WGSL}\n{LOD_WGSL}\n")
}

/// Parses and validates a WGSL module with naga, as wgpu will; an error names `what` (the
/// network shape) and shows naga's report.
pub fn validate_wgsl(source: &str, what: &str) -> Result<naga::Module> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| {
        Error::Gpu(format!(
            "the WGSL for {what} does not parse:\n{}",
            e.emit_to_string(source)
        ))
    })?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| {
        Error::Gpu(format!(
            "the WGSL for {what} does not validate:\n{}",
            e.emit_to_string(source)
        ))
    })?;
    Ok(module)
}

/// A float as an exact WGSL `f32` literal (Rust's shortest round-trip form, suffixed).
fn lit(x: f32) -> String {
    format!("{x:?}f")
}

/// Multiply-adds per generated function of an unrolled layer (see `Gen::dense_unrolled`).
const UNROLL_TERMS_PER_FN: usize = 1024;

/// The activation after an unrolled dense layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Act {
    /// `sin(y)`.
    Sin,
    /// `max(y, 0)`.
    Relu,
    /// `½ (h + sin(y))`, `h` the residual block's input.
    Residual,
    /// `y`.
    Linear,
}

#[derive(Default)]
struct Gen {
    src: String,
}

const XYZ: [&str; 3] = ["x", "y", "z"];

impl Gen {
    fn line(&mut self, s: &str) {
        self.src.push_str(s);
        self.src.push('\n');
    }

    /// `c + p·r` and `Normalisation::value`.
    fn normalisation(&mut self) {
        self.line(
            "// `Normalisation::to_world`: c + p·r.\n\
             fn to_world(p: vec3<f32>) -> vec3<f32> {\n    \
                 return vec3<f32>(w(0u), w(1u), w(2u)) + p * w(3u);\n\
             }\n\n\
             // `Normalisation::value`: 2 (v − vmin)/(vmax − vmin) − 1, or v − vmin for a constant field.\n\
             fn normalise_value(v: f32) -> f32 {\n    \
                 let range = w(5u);\n    \
                 if range > 0.0 {\n        \
                     return 2.0 * (v - w(4u)) / range - 1.0;\n    \
                 }\n    \
                 return v - w(4u);\n\
             }\n",
        );
    }

    fn vec3_at(k: usize) -> String {
        format!("vec3<f32>(w({k}u), w({}u), w({}u))", k + 1, k + 2)
    }

    /// `Scene::value_at` for an analytic field: `normalise(f(c + p·r))`.
    fn analytic_value(&mut self, shape: &ValueShape, k: usize) {
        let body = match shape {
            ValueShape::Tangle => {
                "    let q = x * x;\n    let v = dot3(q, q) - q.x - q.y - q.z;".to_string()
            }
            ValueShape::Constant => format!("    let v = w({k}u);"),
            ValueShape::Radial => format!("    let v = length3(x - {});", Self::vec3_at(k)),
            ValueShape::Gaussian => format!(
                "    let d = x - {};\n    let d2 = dot3(d, d);\n    \
                 let v = w({a}u) * exp(-d2 / (2.0 * w({s}u) * w({s}u)));",
                Self::vec3_at(k),
                s = k + 3,
                a = k + 4
            ),
            ValueShape::Net { .. } => unreachable!("networks are not analytic"),
        };
        let _ = writeln!(
            self.src,
            "// `Scene::value_at` of an analytic field.\n\
             fn scene_value(p: vec3<f32>) -> f32 {{\n    let x = to_world(p);\n{body}\n    \
             return normalise_value(v);\n}}\n"
        );
    }

    /// `Scene::sdf_at` for an analytic SDF tree: `sdf(c + p·r) / r`.
    fn analytic_sdf(&mut self, tree: &SdfShape, base: usize) {
        let mut body = String::new();
        let mut next = base;
        let mut names = 0;
        let top = Self::sdf_node(tree, &mut next, &mut names, &mut body);
        let _ = writeln!(
            self.src,
            "// `Scene::sdf_at` of an analytic SDF.\n\
             fn scene_sdf(p: vec3<f32>) -> f32 {{\n    let x = to_world(p);\n{body}    \
             return {top} / w(3u);\n}}\n"
        );
    }

    /// Emits `let`s for one node of the tree, returning the name of its distance.
    fn sdf_node(node: &SdfShape, next: &mut usize, names: &mut usize, body: &mut String) -> String {
        let k = *next;
        let n = *names;
        let name = format!("s{n}");
        *names += 1;
        match node {
            SdfShape::Sphere => {
                *next += 4;
                let _ = writeln!(
                    body,
                    "    let {name} = length3(x - {}) - w({}u);",
                    Self::vec3_at(k),
                    k + 3
                );
            }
            SdfShape::Box => {
                *next += 6;
                let _ = writeln!(
                    body,
                    "    let q{n} = abs(x - {}) - {};\n    \
                     let {name} = length3(max(q{n}, vec3<f32>(0.0))) + min(max_element3(q{n}), 0.0);",
                    Self::vec3_at(k),
                    Self::vec3_at(k + 3)
                );
            }
            SdfShape::Torus => {
                *next += 5;
                let _ = writeln!(
                    body,
                    "    let d{n} = x - {};\n    \
                     let ring{n} = sqrt(d{n}.x * d{n}.x + d{n}.z * d{n}.z) - w({}u);\n    \
                     let {name} = sqrt(ring{n} * ring{n} + d{n}.y * d{n}.y) - w({}u);",
                    Self::vec3_at(k),
                    k + 3,
                    k + 4
                );
            }
            SdfShape::Union(a, b) | SdfShape::Intersection(a, b) | SdfShape::Difference(a, b) => {
                let a = Self::sdf_node(a, next, names, body);
                let b = Self::sdf_node(b, next, names, body);
                let expr = match node {
                    SdfShape::Union(..) => format!("min({a}, {b})"),
                    SdfShape::Intersection(..) => format!("max({a}, {b})"),
                    _ => format!("max({a}, -{b})"),
                };
                let _ = writeln!(body, "    let {name} = {expr};");
            }
        }
        name
    }

    /// `bias + Σ_i w(w + i)·inputs[i]`, left to right: the CPU's summation order.
    fn affine(out: &mut String, w: usize, b: usize, inputs: &[String]) {
        let _ = write!(out, "w({b}u)");
        for (i, x) in inputs.iter().enumerate() {
            let _ = write!(out, " + w({}u) * {x}", w + i);
        }
    }

    /// The encoded, ω0-scaled input names, emitting their `let`s (`ValueNet::encode_chunk`).
    fn value_inputs(&mut self, fourier: u32) -> Vec<String> {
        self.line("    let omega0 = w(OMEGA0);");
        if fourier == 0 {
            for (c, axis) in XYZ.iter().enumerate() {
                let _ = writeln!(self.src, "    let i{c} = omega0 * p.{axis};");
            }
            return (0..3).map(|c| format!("i{c}")).collect();
        }
        let l = fourier as usize;
        let mut names = vec![String::new(); 6 * l];
        for (c, axis) in XYZ.iter().enumerate() {
            for k in 0..l {
                let freq = (1u32 << k) as f32 * std::f32::consts::PI;
                let (s, co) = (c * 2 * l + k, c * 2 * l + l + k);
                let _ = writeln!(
                    self.src,
                    "    let a{c}_{k} = {} * p.{axis};\n    let i{s} = omega0 * sin(a{c}_{k});\n    \
                     let i{co} = omega0 * cos(a{c}_{k});",
                    lit(freq)
                );
                names[s] = format!("i{s}");
                names[co] = format!("i{co}");
            }
        }
        names
    }

    /// Emits the functions of one dense layer, unrolled, and the caller's `let {out}` (an
    /// `array<f32, n_out>`) into `glue`. Output `o` is `act(w(b + o) + Σ_i w(w + o·n_in + i)·x[i])`.
    ///
    /// A layer is split into functions of at most [`UNROLL_TERMS_PER_FN`] multiply-adds: naga's
    /// WGSL front end types each new expression with a scan over the function's expressions
    /// (`Typifier::grow`), so its time grows with the square of a function's size — 35 s for
    /// a single 1.3 MB function, against a fraction of a second split up.
    #[expect(clippy::too_many_arguments, reason = "one layer: all of it is needed")]
    fn dense_unrolled(
        &mut self,
        glue: &mut String,
        name: &str,
        (w, b): (usize, usize),
        (n_in, n_out): (usize, usize),
        act: Act,
        x: &str,
        out: &str,
    ) {
        let rows = (UNROLL_TERMS_PER_FN / n_in.max(1)).clamp(1, n_out);
        let chunks = n_out.div_ceil(rows);
        let residual = if act == Act::Residual {
            format!(", h: array<f32, {n_out}>")
        } else {
            String::new()
        };
        let mut term = String::new();
        for c in 0..chunks {
            let (o0, o1) = (c * rows, ((c + 1) * rows).min(n_out));
            let _ = writeln!(
                self.src,
                "fn {name}_{c}(x: array<f32, {n_in}>{residual}) -> array<f32, {}> {{",
                o1 - o0
            );
            for i in 0..n_in {
                let _ = writeln!(self.src, "    let x{i} = x[{i}];");
            }
            let _ = writeln!(self.src, "    return array<f32, {}>(", o1 - o0);
            let inputs: Vec<String> = (0..n_in).map(|i| format!("x{i}")).collect();
            for o in o0..o1 {
                term.clear();
                Self::affine(&mut term, w + o * n_in, b + o, &inputs);
                let expr = match act {
                    Act::Sin => format!("sin({term})"),
                    Act::Relu => format!("max({term}, 0.0)"),
                    Act::Residual => format!("0.5 * (h[{o}] + sin({term}))"),
                    Act::Linear => term.clone(),
                };
                let _ = writeln!(self.src, "        {expr},");
            }
            self.line(
                "    );
}
",
            );
        }
        let h_arg = if act == Act::Residual {
            format!(", {x}_h")
        } else {
            String::new()
        };
        if chunks == 1 {
            let _ = writeln!(glue, "    let {out} = {name}_0({x}{h_arg});");
            return;
        }
        for c in 0..chunks {
            let _ = writeln!(glue, "    let {out}_{c} = {name}_{c}({x}{h_arg});");
        }
        let parts: Vec<String> = (0..n_out)
            .map(|o| format!("{out}_{}[{}]", o / rows, o % rows))
            .collect();
        let _ = writeln!(
            glue,
            "    let {out} = array<f32, {n_out}>({});",
            parts.join(", ")
        );
    }

    /// The value network as straight-line code (`ValueNet::eval_batch` for one point), split into
    /// one function per layer (or per chunk of a layer) that take and return activations as
    /// arrays indexed by constants only, so they stay in registers once inlined.
    fn value_net_unrolled(&mut self, base: usize, fourier: u32, m: usize, blocks: usize) {
        let n_in = if fourier > 0 { 6 * fourier as usize } else { 3 };
        let _ = writeln!(
            self.src,
            "const OMEGA0: u32 = {base}u;\n\n// The value network fΘ, unrolled: L = {fourier}, width {m}, {blocks} blocks.\n\
             fn value_net_inputs(p: vec3<f32>) -> array<f32, {n_in}> {{"
        );
        let inputs = self.value_inputs(fourier);
        let _ = writeln!(
            self.src,
            "    return array<f32, {n_in}>({});\n}}\n",
            inputs.join(", ")
        );
        let mut glue = String::from("    let x = value_net_inputs(p);\n");
        let mut off = base + 1;
        self.dense_unrolled(
            &mut glue,
            "value_first",
            (off, off + m * n_in),
            (n_in, m),
            Act::Sin,
            "x",
            "h0",
        );
        off += m * n_in + m;
        for k in 0..blocks {
            let (h, t, next) = (format!("h{k}"), format!("t{k}"), format!("h{}", k + 1));
            self.dense_unrolled(
                &mut glue,
                &format!("value_block{k}_a"),
                (off, off + m * m),
                (m, m),
                Act::Sin,
                &h,
                &t,
            );
            off += m * m + m;
            // The residual layer takes t and, as `h`, the block's input.
            let _ = writeln!(glue, "    let {t}_h = {h};");
            self.dense_unrolled(
                &mut glue,
                &format!("value_block{k}_b"),
                (off, off + m * m),
                (m, m),
                Act::Residual,
                &t,
                &next,
            );
            off += m * m + m;
        }
        self.dense_unrolled(
            &mut glue,
            "value_out",
            (off, off + m),
            (m, 1),
            Act::Linear,
            &format!("h{blocks}"),
            "y",
        );
        let _ = writeln!(
            self.src,
            "fn value_net(p: vec3<f32>) -> f32 {{\n{glue}    return y[0];\n}}\n"
        );
    }

    /// `acc = w(b); for i { acc += w(w + i)·x[i] }` over private arrays.
    fn loop_layer(&mut self, rows: usize, cols: usize, w: &str, x: &str, assign: &str) {
        let _ = writeln!(
            self.src,
            "    for (var o = 0u; o < {rows}u; o++) {{\n        var acc = w({w} + {rows}u * {cols}u + o);\n        \
             for (var i = 0u; i < {cols}u; i++) {{\n            acc += w({w} + o * {cols}u + i) * {x}[i];\n        }}\n        \
             {assign}\n    }}"
        );
    }

    /// The value network as loops over the weight buffer (same order of operations).
    fn value_net_looped(&mut self, base: usize, fourier: u32, m: usize, blocks: usize) {
        let n_in = if fourier > 0 { 6 * fourier as usize } else { 3 };
        let first = base + 1;
        let blocks_at = first + m * n_in + m;
        let block_size = 2 * (m * m + m);
        let out_at = blocks_at + blocks * block_size;
        let _ = writeln!(
            self.src,
            "const OMEGA0: u32 = {base}u;\n\n// The value network fΘ, looped: L = {fourier}, width {m}, {blocks} blocks.\n\
             fn value_net(p: vec3<f32>) -> f32 {{"
        );
        let inputs = self.value_inputs(fourier);
        let _ = writeln!(self.src, "    var x: array<f32, {n_in}>;");
        for (i, name) in inputs.iter().enumerate() {
            let _ = writeln!(self.src, "    x[{i}] = {name};");
        }
        let _ = writeln!(
            self.src,
            "    var h: array<f32, {m}>;\n    var t: array<f32, {m}>;"
        );
        self.loop_layer(m, n_in, &format!("{first}u"), "x", "h[o] = sin(acc);");
        if blocks > 0 {
            let _ = writeln!(
                self.src,
                "    for (var k = 0u; k < {blocks}u; k++) {{\n    let wa = {blocks_at}u + k * {block_size}u;\n    \
                 let wb = wa + {}u;",
                m * m + m
            );
            self.loop_layer(m, m, "wa", "h", "t[o] = sin(acc);");
            self.loop_layer(m, m, "wb", "t", "h[o] = 0.5 * (h[o] + sin(acc));");
            self.line("    }");
        }
        let _ = writeln!(
            self.src,
            "    var y = w({}u);\n    for (var i = 0u; i < {m}u; i++) {{\n        y += w({out_at}u + i) * h[i];\n    }}\n    \
             return y;\n}}\n",
            out_at + m
        );
    }

    /// The domain network as straight-line code (`DomainNet::eval_batch` for one point), one
    /// function per layer as for the value network.
    fn domain_net_unrolled(&mut self, base: usize, layers: usize, q: usize) {
        let _ = writeln!(
            self.src,
            "// The domain network gΦ, unrolled: {layers} ReLU layers of width {q}."
        );
        let mut glue = String::from("    let d = array<f32, 3>(p.x, p.y, p.z);\n");
        let mut off = base;
        let mut x = "d".to_string();
        let mut n_in = 3;
        for l in 0..layers {
            let out = format!("d{l}");
            self.dense_unrolled(
                &mut glue,
                &format!("domain_layer{l}"),
                (off, off + q * n_in),
                (n_in, q),
                Act::Relu,
                &x,
                &out,
            );
            off += q * n_in + q;
            x = out;
            n_in = q;
        }
        self.dense_unrolled(
            &mut glue,
            "domain_out",
            (off, off + q),
            (q, 1),
            Act::Linear,
            &x,
            "y",
        );
        let _ = writeln!(
            self.src,
            "fn domain_net(p: vec3<f32>) -> f32 {{\n{glue}    return y[0];\n}}\n"
        );
    }

    /// The domain network as loops over the weight buffer.
    fn domain_net_looped(&mut self, base: usize, layers: usize, q: usize) {
        let first_size = 3 * q + q;
        let hidden_size = q * q + q;
        let out_at = base + first_size + layers.saturating_sub(1) * hidden_size;
        let _ = writeln!(
            self.src,
            "// The domain network gΦ, looped: {layers} ReLU layers of width {q}.\n\
             fn domain_net(p: vec3<f32>) -> f32 {{\n    var x = array<f32, 3>(p.x, p.y, p.z);\n    \
             var a: array<f32, {q}>;\n    var b: array<f32, {q}>;"
        );
        self.loop_layer(q, 3, &format!("{base}u"), "x", "a[o] = max(acc, 0.0);");
        if layers > 1 {
            let _ = writeln!(
                self.src,
                "    for (var l = 0u; l < {}u; l++) {{\n    let wl = {}u + l * {hidden_size}u;",
                layers - 1,
                base + first_size
            );
            self.loop_layer(q, q, "wl", "a", "b[o] = max(acc, 0.0);");
            self.line("    a = b;\n    }");
        }
        let _ = writeln!(
            self.src,
            "    var y = w({}u);\n    for (var i = 0u; i < {q}u; i++) {{\n        y += w({out_at}u + i) * a[i];\n    }}\n    \
             return y;\n}}\n",
            out_at + q
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nif_core::nets::{DomainNetSpec, ValueNetSpec};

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
        scene.value = ValueField::Net(ValueNet::zeros(ValueNetSpec {
            fourier: 0,
            width: 16,
            blocks: 2,
            omega0: 30.0,
        }));
        assert!(matches!(
            ShaderShape::of(&scene, NetLayout::Auto).value,
            ValueShape::Net {
                layout: Layout::Unrolled,
                ..
            }
        ));
        scene.value = ValueField::Net(ValueNet::zeros(ValueNetSpec {
            fourier: 0,
            width: 128,
            blocks: 8,
            omega0: 30.0,
        }));
        assert!(matches!(
            ShaderShape::of(&scene, NetLayout::Auto).value,
            ValueShape::Net {
                layout: Layout::Looped,
                ..
            }
        ));
    }

    #[test]
    fn a_broken_shader_names_its_shape() {
        let err = validate_wgsl("fn f( {", "value net (width 7)")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("value net (width 7)") && err.contains("parse"),
            "{err}"
        );
        let err = validate_wgsl("fn f() -> f32 { return 1u; }", "domain box")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("domain box") && err.contains("validate"),
            "{err}"
        );
    }
}
