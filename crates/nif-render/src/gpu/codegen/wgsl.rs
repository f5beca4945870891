//! Everything WGSL-specific: the static shaders of `shaders/`, the [`Wgsl`] dialect of the
//! generated scene code, and naga validation.

use std::fmt::Write as _;

use super::WeightBinding;
use super::dialect::{Dialect, Ty};
use crate::{Error, Result};

/// `shaders/common.wgsl`: parameters, buffers, glam-order vector helpers.
pub const COMMON_WGSL: &str = include_str!("../../../../../shaders/common.wgsl");
/// `shaders/sine.wgsl`: `nif_sin` and `nif_cos`, the CPU's sine polynomial.
pub const SINE_WGSL: &str = include_str!("../../../../../shaders/sine.wgsl");
/// `shaders/march.wgsl`: the per-pixel march kernel.
pub const MARCH_WGSL: &str = include_str!("../../../../../shaders/march.wgsl");
/// `shaders/shade.wgsl`: headlight shading.
pub const SHADE_WGSL: &str = include_str!("../../../../../shaders/shade.wgsl");
/// `shaders/lod.wgsl`: retraction and the ×2 upscale with the 3×3 cross min-pool.
pub const LOD_WGSL: &str = include_str!("../../../../../shaders/lod.wgsl");
/// `shaders/peak.wgsl`: the entry point of the peak kernel.
pub const PEAK_WGSL: &str = include_str!("../../../../../shaders/peak.wgsl");

/// The LoD module: common.wgsl and lod.wgsl (the same for every scene).
pub fn lod_wgsl() -> String {
    format!("{COMMON_WGSL}\n{LOD_WGSL}\n")
}

/// The peak module of `chains` FMA chains (`codegen::peak`) and `shaders/peak.wgsl`.
pub fn peak_wgsl(chains: usize) -> String {
    format!("{}\n{PEAK_WGSL}\n", super::peak::peak_chains(&Wgsl, chains))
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

/// WGSL, for wgpu: `W` is bind group 0, binding 1 of the march module (`shaders/common.wgsl`
/// declares the rest of group 0).
pub(crate) struct Wgsl;

impl Dialect for Wgsl {
    fn ty(&self, ty: Ty) -> String {
        match ty {
            Ty::F32 => "f32".into(),
            Ty::Vec3 => "vec3<f32>".into(),
            Ty::Array(n) => format!("array<f32, {n}>"),
        }
    }

    fn weight_buffer(&self, binding: WeightBinding, floats: usize) -> String {
        match binding {
            WeightBinding::Storage => format!(
                "@group(0) @binding(1) var<storage, read> W: array<f32, {floats}>;\n\n\
                 fn w(i: u32) -> f32 {{\n    return W[i];\n}}\n\n"
            ),
            // A uniform array's stride is 16 bytes: four numbers to an element.
            WeightBinding::Uniform => format!(
                "@group(0) @binding(1) var<uniform> W: array<vec4<f32>, {}>;\n\n\
                 fn w(i: u32) -> f32 {{\n    return W[i >> 2u][i & 3u];\n}}\n\n",
                floats.div_ceil(4)
            ),
        }
    }

    fn weight(&self, index: &str) -> String {
        format!("w({index})")
    }

    fn push_weight_at(&self, out: &mut String, k: usize) {
        let _ = write!(out, "w({k}u)");
    }

    fn index_const(&self, name: &str, value: usize) -> String {
        format!("const {name}: u32 = {value}u;")
    }

    fn fn_open(&self, name: &str, params: &[(&str, Ty)], ret: Ty) -> String {
        let params: Vec<String> = params
            .iter()
            .map(|(p, ty)| format!("{p}: {}", self.ty(*ty)))
            .collect();
        format!("fn {name}({}) -> {} {{", params.join(", "), self.ty(ret))
    }

    fn let_(&self, name: &str, value: &str) -> String {
        format!("let {name} = {value};")
    }

    fn var(&self, name: &str, ty: Ty, value: Option<&str>) -> String {
        match value {
            Some(v) => format!("var {name} = {v};"),
            None => format!("var {name}: {};", self.ty(ty)),
        }
    }

    fn for_open(&self, var: &str, count: usize) -> String {
        format!("for (var {var} = 0u; {var} < {count}u; {var}++) {{")
    }

    fn if_open(&self, cond: &str) -> String {
        format!("if {cond} {{")
    }

    fn array_open(&self, n: usize) -> String {
        format!("array<f32, {n}>(")
    }

    fn array_close(&self) -> &'static str {
        ")"
    }

    fn vec3(&self, parts: &[&str]) -> String {
        format!("vec3<f32>({})", parts.join(", "))
    }

    fn float(&self, decimal: &str) -> String {
        decimal.into()
    }

    fn sin(&self, x: &str) -> String {
        format!("nif_sin({x})")
    }

    fn cos(&self, x: &str) -> String {
        format!("nif_cos({x})")
    }

    fn relu(&self, x: &str) -> String {
        format!("max({x}, 0.0)")
    }

    fn fma(&self, a: &str, b: &str, c: &str) -> String {
        format!("fma({a}, {b}, {c})")
    }

    fn brick_cell(&self, x: &str, half: &str, last: &str) -> String {
        format!("u32(clamp(floor(({x} + 1.0) * {half}), 0.0, {last}))")
    }

    fn exact_float(&self, x: f32) -> String {
        // A subnormal literal is not portable WGSL (an implementation may flush it): spell its
        // bits.
        if x != 0.0 && !x.is_normal() {
            return format!("bitcast<f32>({:#010x}u)", x.to_bits());
        }
        super::lit_operand(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_broken_shader_names_its_shape() {
        for (src, what, failed) in [
            ("fn f( {", "value net (width 7)", "parse"),
            ("fn f() -> f32 { return 1u; }", "domain box", "validate"),
        ] {
            let err = validate_wgsl(src, what).unwrap_err().to_string();
            assert!(err.contains(what) && err.contains(failed), "{err}");
        }
    }
}
