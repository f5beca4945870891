//! The syntax a generated kernel is written in: the few places WGSL and CUDA C differ.
//!
//! The emitters (`value.rs`, `domain.rs`, `analytic.rs`, `layer.rs`) decide *what* is computed
//! and in which order; a [`Dialect`] decides how each construct is spelled. Both target languages
//! are C-family, so the emitters write the shared syntax directly: `//` comments, braces and
//! semicolons, `return`, infix arithmetic, `x[i]` indexing, `p.x` members, `+=` and `=`, calls,
//! unsigned literals (`6u`) and exact float literals (`3.1415927f`, see `lit`). They also call
//! the helpers of the static prelude by name (`dot3`, `length3`, `max_element3`, and `abs`,
//! `min`, `max`, `sqrt`, `exp` on scalars and 3-vectors), which a CUDA prelude provides as
//! overloads under the same names.
//!
//! Everything else goes through the trait: types, declarations, loops, the weight load, the
//! transcendental functions (where CUDA picks `__sinf` or `sinf`) and float constants (which C
//! must suffix with `f` to stay in single precision).

use super::WeightBinding;

/// A type the generated code declares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Ty {
    /// One float.
    F32,
    /// Three floats (a point).
    Vec3,
    /// A fixed-size array of floats, passed and returned by value (activations).
    Array(usize),
}

/// How one target language spells the constructs the generator emits. Each method returns the
/// text of one construct without indentation or a line break; the emitters lay the lines out.
pub(crate) trait Dialect {
    /// The name of a type (WGSL: `f32`, `vec3<f32>`, `array<f32, 4>`).
    fn ty(&self, ty: Ty) -> String;

    /// The declaration of the parameter buffer `W` of `floats` numbers, read through `binding`,
    /// and of `w(i)`, which loads number `i`; complete lines, ending with a blank line.
    fn weight_buffer(&self, binding: WeightBinding, floats: usize) -> String;

    /// Loads the parameter at `index`, an unsigned expression (WGSL: `w(index)`).
    fn weight(&self, index: &str) -> String;

    /// A named unsigned constant at file scope (WGSL: `const NAME: u32 = 6u;`).
    fn index_const(&self, name: &str, value: usize) -> String;

    /// The opening line of a function, up to and including `{`
    /// (WGSL: `fn name(a: T, b: U) -> R {`).
    fn fn_open(&self, name: &str, params: &[(&str, Ty)], ret: Ty) -> String;

    /// An immutable local (WGSL: `let name = value;`).
    fn let_(&self, name: &str, value: &str) -> String;

    /// A mutable local of type `ty`, uninitialised or initialised (WGSL: `var name: T;`,
    /// `var name = value;`).
    fn var(&self, name: &str, ty: Ty, value: Option<&str>) -> String;

    /// The opening line of a loop of `var` over `0..count` (WGSL:
    /// `for (var o = 0u; o < 5u; o++) {`).
    fn for_open(&self, var: &str, count: usize) -> String;

    /// The opening line of an `if` (WGSL: `if cond {`).
    fn if_open(&self, cond: &str) -> String;

    /// The text before the elements of an array value of `n` floats (WGSL: `array<f32, n>(`).
    fn array_open(&self, n: usize) -> String;

    /// The text after the elements of an array value (WGSL: `)`).
    fn array_close(&self) -> &'static str;

    /// A 3-vector from three components or one repeated (WGSL: `vec3<f32>(a, b, c)`).
    fn vec3(&self, parts: &[&str]) -> String;

    /// A short decimal constant in single-precision arithmetic, given as `"0.5"` (WGSL: as is,
    /// an abstract float; C: `0.5f`).
    fn float(&self, decimal: &str) -> String;

    /// `sin(x)`.
    fn sin(&self, x: &str) -> String;

    /// `cos(x)`.
    fn cos(&self, x: &str) -> String;

    /// `max(x, 0)`.
    fn relu(&self, x: &str) -> String;

    /// An array value of the given elements on one line.
    fn array(&self, items: &[String]) -> String {
        format!(
            "{}{}{}",
            self.array_open(items.len()),
            items.join(", "),
            self.array_close()
        )
    }

    /// Loads the parameter at the constant offset `k`.
    fn weight_at(&self, k: usize) -> String {
        self.weight(&format!("{k}u"))
    }

    /// Appends [`Self::weight_at`] to `out`: the generator's innermost step (one per
    /// multiply-add of an unrolled layer), which a dialect may write without allocating.
    fn push_weight_at(&self, out: &mut String, k: usize) {
        out.push_str(&self.weight_at(k));
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::gpu::codegen::{DomainShape, Layout, SdfShape, ShaderShape, ValueShape};

    /// Shapes that exercise every emitter: both networks in both layouts (a chunked unrolled
    /// layer among them), every analytic field and an SDF tree with every operator.
    pub(crate) fn every_emitter() -> Vec<ShaderShape> {
        let tree = SdfShape::Intersection(
            Box::new(SdfShape::Difference(
                Box::new(SdfShape::Sphere),
                Box::new(SdfShape::Union(
                    Box::new(SdfShape::Box),
                    Box::new(SdfShape::Torus),
                )),
            )),
            Box::new(SdfShape::Box),
        );
        let mut shapes = Vec::new();
        for value in [
            ValueShape::Tangle,
            ValueShape::Constant,
            ValueShape::Radial,
            ValueShape::Gaussian,
        ] {
            shapes.push(ShaderShape {
                value,
                domain: DomainShape::Analytic(tree.clone()),
                weights: WeightBinding::Uniform,
            });
        }
        for layout in [Layout::Unrolled, Layout::Looped] {
            for (fourier, width, blocks) in [(0, 3, 0), (2, 5, 2), (10, 24, 1)] {
                shapes.push(ShaderShape {
                    value: ValueShape::Net {
                        fourier,
                        width,
                        blocks,
                        layout,
                    },
                    domain: DomainShape::Net {
                        hidden_layers: blocks + 1,
                        width: width + 1,
                        layout,
                    },
                    weights: WeightBinding::Storage,
                });
            }
        }
        shapes
    }

    #[test]
    fn another_dialect_changes_every_construct_the_emitters_write() {
        for shape in every_emitter() {
            let src = shape.scene_source(&crate::gpu::codegen::cuda::Cuda);
            for wgsl_only in [
                "let ",
                "var ",
                "fn ",
                "array<",
                "vec3<f32>",
                "f32",
                "@group",
            ] {
                assert!(
                    !src.contains(wgsl_only),
                    "{shape}: WGSL's {wgsl_only:?} in another dialect:\n{src}"
                );
            }
            for token in ["__device__", "const auto", "nif_sin"] {
                if token != "nif_sin" || src.contains("value_net") {
                    assert!(src.contains(token), "{shape}: no {token:?}:\n{src}");
                }
            }
        }
    }
}
