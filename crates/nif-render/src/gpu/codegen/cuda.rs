//! Everything CUDA-specific of the generator: the static kernels of `shaders/cuda/` (ports of
//! the WGSL of `shaders/`), the `Cuda` dialect of the generated scene code, and the whole
//! CUDA C++ translation unit of a shape ([`ShaderShape::march_cuda`]) that NVRTC compiles.
//!
//! The scene part comes from the same emitters as the WGSL (`ShaderShape::scene_source`):
//! only the spelling differs. Networks become `__device__` functions over `Arr<N>`, a by-value
//! array struct (activations stay in registers once the layer functions are inlined), and every
//! sine is `nif_sin` (range reduction, then `__sinf`; `shaders/cuda/common.cu`). The scene's
//! numbers are read through `w(i)`:
//!
//! - [`WeightBinding::Uniform`] (at most [`UNIFORM_MAX_FLOATS`](super::UNIFORM_MAX_FLOATS), 64 KiB,
//!   CUDA's constant bank too): `__constant__ float W[N]`. Every thread of a warp reads the same
//!   weight at the same time (the layer loops and the unrolled code index by constants), which
//!   the constant cache serves as one broadcast.
//! - [`WeightBinding::Storage`] (larger scenes): `__constant__ const float* W`, a pointer to a
//!   global buffer, read through the read-only data cache (`__ldg`).
//!
//! The host writes symbol `W` either way (the floats, or the buffer's address).

use std::fmt::Write as _;

use super::dialect::{Dialect, Ty};
use super::{ShaderShape, WeightBinding};

/// `shaders/cuda/common.cu`: parameters, 3-vector helpers, the fast sine, the ray and sphere.
pub const COMMON_CU: &str = include_str!("../../../../../shaders/cuda/common.cu");
/// `shaders/cuda/shade.cu`: headlight shading.
pub const SHADE_CU: &str = include_str!("../../../../../shaders/cuda/shade.cu");
/// `shaders/cuda/march.cu`: the per-pixel march kernel `march`.
pub const MARCH_CU: &str = include_str!("../../../../../shaders/cuda/march.cu");
/// `shaders/cuda/lod.cu`: the hand-down kernel `upscale_min_pool`.
pub const LOD_CU: &str = include_str!("../../../../../shaders/cuda/lod.cu");

/// The name of the march kernel in [`ShaderShape::march_cuda`].
pub const MARCH_KERNEL: &str = "march";
/// The name of the hand-down kernel in [`ShaderShape::march_cuda`].
pub const UPSCALE_KERNEL: &str = "upscale_min_pool";
/// The symbol the host writes the scene's numbers (or their address) to.
pub const WEIGHTS_SYMBOL: &str = "W";
/// Threads per block of both kernels, `MARCH_BLOCK_X × MARCH_BLOCK_Y` of `shaders/cuda/march.cu`.
pub const BLOCK: (u32, u32) = (8, 8);

/// The activations' array type: a struct, so that functions take and return it by value as
/// WGSL's `array<f32, N>`.
const ARR: &str = "template <unsigned N>\nstruct Arr {\n    float v[N];\n    \
                   __device__ __forceinline__ float& operator[](unsigned i) {\n        \
                   return v[i];\n    }\n    \
                   __device__ __forceinline__ const float& operator[](unsigned i) const {\n        \
                   return v[i];\n    }\n};\n\n";

/// CUDA C++, for NVRTC.
pub(crate) struct Cuda;

impl Dialect for Cuda {
    fn ty(&self, ty: Ty) -> String {
        match ty {
            Ty::F32 => "float".into(),
            Ty::Vec3 => "float3".into(),
            Ty::Array(n) => format!("Arr<{n}>"),
        }
    }

    fn weight_buffer(&self, binding: WeightBinding, floats: usize) -> String {
        let (decl, load) = match binding {
            WeightBinding::Uniform => (format!("__constant__ float W[{floats}];"), "W[i]"),
            WeightBinding::Storage => (
                format!("// {floats} floats in a global buffer.\n__constant__ const float* W;"),
                "__ldg(W + i)",
            ),
        };
        format!(
            "{ARR}{decl}\n\n__device__ __forceinline__ float w(unsigned i) {{\n    \
             return {load};\n}}\n\n"
        )
    }

    fn weight(&self, index: &str) -> String {
        format!("w({index})")
    }

    fn push_weight_at(&self, out: &mut String, k: usize) {
        let _ = write!(out, "w({k}u)");
    }

    fn index_const(&self, name: &str, value: usize) -> String {
        format!("constexpr unsigned {name} = {value}u;")
    }

    fn fn_open(&self, name: &str, params: &[(&str, Ty)], ret: Ty) -> String {
        let params: Vec<String> = params
            .iter()
            .map(|(p, ty)| format!("{} {p}", self.ty(*ty)))
            .collect();
        format!(
            "__device__ __forceinline__ {} {name}({}) {{",
            self.ty(ret),
            params.join(", ")
        )
    }

    fn let_(&self, name: &str, value: &str) -> String {
        format!("const auto {name} = {value};")
    }

    fn var(&self, name: &str, ty: Ty, value: Option<&str>) -> String {
        match value {
            Some(v) => format!("{} {name} = {v};", self.ty(ty)),
            None => format!("{} {name};", self.ty(ty)),
        }
    }

    fn for_open(&self, var: &str, count: usize) -> String {
        format!("for (unsigned {var} = 0u; {var} < {count}u; {var}++) {{")
    }

    fn if_open(&self, cond: &str) -> String {
        format!("if ({cond}) {{")
    }

    fn array_open(&self, n: usize) -> String {
        format!("Arr<{n}>{{{{")
    }

    fn array_close(&self) -> &'static str {
        "}}"
    }

    fn vec3(&self, parts: &[&str]) -> String {
        format!("vec3({})", parts.join(", "))
    }

    fn float(&self, decimal: &str) -> String {
        format!("{decimal}f")
    }

    fn sin(&self, x: &str) -> String {
        format!("nif_sin({x})")
    }

    fn cos(&self, x: &str) -> String {
        format!("nif_cos({x})")
    }

    fn relu(&self, x: &str) -> String {
        format!("fmaxf({x}, 0.0f)")
    }

    fn fma(&self, a: &str, b: &str, c: &str) -> String {
        format!("fmaf({a}, {b}, {c})")
    }

    fn brick_cell(&self, x: &str, half: &str, last: &str) -> String {
        format!("(unsigned)fminf(fmaxf(floorf(({x} + 1.0f) * {half}), 0.0f), {last})")
    }
}

impl ShaderShape {
    /// The generated part of the CUDA translation unit: `Arr`, the `W` symbol and `w(i)`, and
    /// `scene_value` / `scene_sdf` with everything they call.
    pub fn scene_cuda(&self) -> String {
        self.scene_source(&Cuda, None)
    }

    /// The whole CUDA translation unit of this shape: common.cu, the generated scene,
    /// shade.cu, march.cu and lod.cu; kernels [`MARCH_KERNEL`] and [`UPSCALE_KERNEL`].
    pub fn march_cuda(&self) -> String {
        let scene = self.scene_cuda();
        let mut s = String::with_capacity(scene.len() + 24 * 1024);
        for part in [COMMON_CU, &scene, SHADE_CU, MARCH_CU, LOD_CU] {
            s.push_str(part);
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::super::dialect::tests::every_emitter;

    /// The translation unit holds the generated scene (whose CUDA has no WGSL left in it:
    /// `dialect.rs`'s tests) and both kernels, once each.
    #[test]
    fn the_translation_unit_has_the_scene_and_both_kernels() {
        for shape in every_emitter() {
            let src = shape.march_cuda();
            assert!(src.contains(&shape.scene_cuda()), "{shape}");
            for kernel in [super::MARCH_KERNEL, super::UPSCALE_KERNEL] {
                let entry = format!("\n{kernel}(const __grid_constant__ Params P");
                assert_eq!(src.matches(&entry).count(), 1, "{shape}: {kernel}");
            }
        }
    }
}
