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
//!
//! [`Baked`] wraps any dialect and writes every network weight read at a constant index as its
//! number (a literal in the code) instead of a load: the kernel is then specialised for one set
//! of weights, not only for one shape (measured on lavapipe in [`crate::gpu`]: the LLVM build of
//! an unrolled network is ~25× faster and its evaluation ~1.6× faster than with uniform loads).

use super::{WeightBinding, lit_operand};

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

    /// Loads the parameter at index `k`, named by the constant `name` declared with
    /// [`Self::index_const`] (WGSL: `w(OMEGA0)`).
    fn weight_named(&self, name: &str, k: usize) -> String {
        let _ = k;
        self.weight(name)
    }

    /// The float `x` exactly, as a literal or an expression of one (every finite `x`; WGSL and
    /// C: `1.5f`, negative numbers in parentheses so that they can follow any operator).
    fn exact_float(&self, x: f32) -> String {
        lit_operand(x)
    }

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

    /// The fused multiply-add `a·b + c` (WGSL: `fma(a, b, c)`, C: `fmaf(a, b, c)`).
    fn fma(&self, a: &str, b: &str, c: &str) -> String;

    /// The brick cell of coordinate `x` as an unsigned: `⌊(x + 1)·half⌋` clamped to
    /// `[0, last]`, as [`nif_core::LipschitzBricks::brick_of`] computes it (WGSL:
    /// `u32(clamp(floor((x + 1.0) * half), 0.0, last))`).
    fn brick_cell(&self, x: &str, half: &str, last: &str) -> String;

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

/// A dialect with the networks' weights baked in: every read of one at a constant index is the
/// number itself ([`Dialect::exact_float`]). Reads at a computed index (the loops of a
/// [`Layout::Looped`](super::Layout::Looped) layer) and of the other numbers (ω0, the
/// normalisation, analytic fields) still load from the buffer, which the kernel keeps bound:
/// with those as constants the shader compiler folds them into their neighbours (NIR
/// reassociates `2 (v − vmin) / range` into one product), so the rounding would differ from
/// the CPU's (measured: the tangle's step counts went from 100 % to 99.95 % equal). A network's
/// terms have one constant each and fold into nothing.
pub(crate) struct Baked<'a> {
    /// The dialect everything else is spelled in.
    pub(crate) inner: &'a dyn Dialect,
    /// The parameter buffer ([`super::ShaderShape::params`]).
    pub(crate) params: &'a [f32],
    /// Where in it the networks' weights and biases lie: the numbers baked in.
    pub(crate) nets: &'a [std::ops::Range<usize>],
}

impl Baked<'_> {
    fn at(&self, k: usize) -> String {
        match self.params.get(k) {
            Some(&x) if self.nets.iter().any(|r| r.contains(&k)) => self.inner.exact_float(x),
            _ => self.inner.weight_at(k),
        }
    }
}

impl Dialect for Baked<'_> {
    fn ty(&self, ty: Ty) -> String {
        self.inner.ty(ty)
    }
    fn weight_buffer(&self, binding: WeightBinding, floats: usize) -> String {
        self.inner.weight_buffer(binding, floats)
    }
    fn weight(&self, index: &str) -> String {
        self.inner.weight(index)
    }
    fn weight_named(&self, name: &str, k: usize) -> String {
        self.inner.weight_named(name, k)
    }
    fn exact_float(&self, x: f32) -> String {
        self.inner.exact_float(x)
    }
    fn index_const(&self, name: &str, value: usize) -> String {
        self.inner.index_const(name, value)
    }
    fn fn_open(&self, name: &str, params: &[(&str, Ty)], ret: Ty) -> String {
        self.inner.fn_open(name, params, ret)
    }
    fn let_(&self, name: &str, value: &str) -> String {
        self.inner.let_(name, value)
    }
    fn var(&self, name: &str, ty: Ty, value: Option<&str>) -> String {
        self.inner.var(name, ty, value)
    }
    fn for_open(&self, var: &str, count: usize) -> String {
        self.inner.for_open(var, count)
    }
    fn if_open(&self, cond: &str) -> String {
        self.inner.if_open(cond)
    }
    fn array_open(&self, n: usize) -> String {
        self.inner.array_open(n)
    }
    fn array_close(&self) -> &'static str {
        self.inner.array_close()
    }
    fn vec3(&self, parts: &[&str]) -> String {
        self.inner.vec3(parts)
    }
    fn float(&self, decimal: &str) -> String {
        self.inner.float(decimal)
    }
    fn sin(&self, x: &str) -> String {
        self.inner.sin(x)
    }
    fn cos(&self, x: &str) -> String {
        self.inner.cos(x)
    }
    fn relu(&self, x: &str) -> String {
        self.inner.relu(x)
    }
    fn fma(&self, a: &str, b: &str, c: &str) -> String {
        self.inner.fma(a, b, c)
    }
    fn brick_cell(&self, x: &str, half: &str, last: &str) -> String {
        self.inner.brick_cell(x, half, last)
    }
    fn weight_at(&self, k: usize) -> String {
        self.at(k)
    }
    fn push_weight_at(&self, out: &mut String, k: usize) {
        out.push_str(&self.at(k));
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::gpu::codegen::{DomainShape, Layout, SdfShape, ShaderShape, ValueShape};

    /// Shapes that exercise every emitter: both networks in both layouts (a chunked unrolled
    /// layer among them), every analytic field and an SDF tree with every operator.
    pub(crate) fn every_emitter() -> Vec<ShaderShape> {
        let tree = SdfShape::every_operator();
        let mut shapes = Vec::new();
        for value in ValueShape::ANALYTIC {
            let bricks = (value == ValueShape::Tangle).then_some(4);
            shapes.push(ShaderShape {
                value,
                domain: DomainShape::Analytic(tree.clone()),
                weights: WeightBinding::Uniform,
                bricks,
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
                    bricks: (blocks == 2).then_some(3),
                });
            }
        }
        shapes
    }

    #[test]
    fn another_dialect_changes_every_construct_the_emitters_write() {
        for shape in every_emitter() {
            let src = shape.scene_source(&crate::gpu::codegen::cuda::Cuda, None);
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

#[cfg(test)]
mod baked_tests {
    use super::tests::every_emitter;
    use crate::gpu::codegen::cuda::Cuda;
    use crate::gpu::codegen::{DomainShape, Layout, ValueShape, validate_wgsl};

    /// Baked into either dialect, an unrolled network reads no weight from the buffer; a looped
    /// one still does, at computed indices only; the other numbers (ω0, the normalisation, an
    /// analytic field's) are still loads. Negative and subnormal weights stay exact.
    #[test]
    fn baked_numbers_replace_constant_index_loads() {
        for shape in every_emitter() {
            let params: Vec<f32> = (0..shape.param_count())
                .map(|k| match k % 5 {
                    0 => -0.25 * k as f32,
                    1 => f32::from_bits(3), // subnormal
                    _ => 0.5 + k as f32,
                })
                .collect();
            let looped = matches!(
                shape.value,
                ValueShape::Net {
                    layout: Layout::Looped,
                    ..
                }
            ) || matches!(
                shape.domain,
                DomainShape::Net {
                    layout: Layout::Looped,
                    ..
                }
            );
            for src in [
                shape.scene_source(&Cuda, Some(&params)),
                shape.scene_wgsl_with(Some(&params)),
            ] {
                // `w(123u)`: a load at a constant index, of a weight past the normalisation
                // and ω0 (in these shapes every number there belongs to a network).
                let weight_loads = src.split("w(").skip(1).any(|rest| {
                    let arg = rest.split(')').next().unwrap_or_default();
                    arg.strip_suffix('u')
                        .and_then(|n| n.parse::<usize>().ok())
                        .is_some_and(|k| k > 6)
                });
                let nets = shape.has_net();
                assert_eq!(weight_loads, !nets, "{shape}: constant-index loads:\n{src}");
                // A looped layer's loads at computed indices stay.
                assert_eq!(src.contains("u + i)"), looped, "{shape}:\n{src}");
                assert_eq!(src.contains("its weights baked in"), nets, "{shape}");
            }
            let wgsl = shape.march_wgsl_with(Some(&params));
            validate_wgsl(&wgsl, &shape.to_string()).unwrap_or_else(|e| panic!("{e}"));
            if shape.has_net() && !looped {
                assert!(wgsl.contains("bitcast<f32>(0x00000003u)"), "{shape}");
            }
        }
    }
}
