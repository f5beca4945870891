//! Dense layers, in either [`Layout`](super::Layout), from nif-core's [`LayerLayout`]: the part
//! of the generator both networks share.
//!
//! Every layer sums as the CPU does (`Dense::forward`): bias first, then the inputs in ascending
//! order, `W[o][i]` read at `weight_offset + o·inputs + i` of the parameter buffer (the layouts
//! handed in here are already moved to the network's base with [`LayerLayout::at`]).

use std::fmt::Write as _;

use nif_core::nets::{Activation, LayerLayout, LayerName};

use super::dialect::{Dialect, Ty};

/// Multiply-adds per generated function of an unrolled layer (see [`Gen::dense_unrolled`]).
const UNROLL_TERMS_PER_FN: usize = 1024;

/// The name of the function(s) of layer `name` of network `net` (`value`, `domain`):
/// `value_first`, `value_block0_a`, `domain_layer1`, `domain_out`, … (a layer split into chunks
/// appends `_0`, `_1`, …).
pub(super) fn layer_fn(net: &str, name: LayerName) -> String {
    match name {
        LayerName::First => format!("{net}_first"),
        LayerName::BlockA(k) => format!("{net}_block{k}_a"),
        LayerName::BlockB(k) => format!("{net}_block{k}_b"),
        LayerName::Hidden(i) => format!("{net}_layer{i}"),
        LayerName::Out => format!("{net}_out"),
    }
}

/// Generated source in one dialect.
pub(super) struct Gen<'d> {
    /// The dialect it is written in.
    pub(super) d: &'d dyn Dialect,
    /// The text so far.
    pub(super) src: String,
}

impl<'d> Gen<'d> {
    pub(super) fn new(d: &'d dyn Dialect) -> Self {
        Self {
            d,
            src: String::new(),
        }
    }

    /// Appends `s` and a line break.
    pub(super) fn line(&mut self, s: &str) {
        self.src.push_str(s);
        self.src.push('\n');
    }

    /// `fn {name}(p)`, which returns `{net}(p)`: a scene's entry point over its network.
    pub(super) fn entry_over(&mut self, name: &str, net: &str) {
        let _ = writeln!(
            self.src,
            "{}\n    return {net}(p);\n}}\n",
            self.d.fn_open(name, &[("p", Ty::Vec3)], Ty::F32)
        );
    }

    /// `act(z)` for output `o`; `h` is the residual block's input element for
    /// [`Activation::ResidualSine`].
    fn activate(&self, act: Activation, z: &str, h: &str) -> String {
        let d = self.d;
        match act {
            Activation::Sine => d.sin(z),
            Activation::Relu => d.relu(z),
            Activation::ResidualSine => format!("{} * ({h} + {})", d.float("0.5"), d.sin(z)),
            Activation::Linear => z.to_string(),
        }
    }

    /// `bias + Σ_i W[o][i]·inputs[i]`, left to right: the CPU's summation order.
    fn affine(&self, out: &mut String, layer: &LayerLayout, o: usize, inputs: &[String]) {
        self.d.push_weight_at(out, layer.bias_offset + o);
        let row = layer.weight_offset + o * layer.inputs;
        for (i, x) in inputs.iter().enumerate() {
            out.push_str(" + ");
            self.d.push_weight_at(out, row + i);
            out.push_str(" * ");
            out.push_str(x);
        }
    }

    /// Emits the layers of network `net` (`value`, `domain`) as unrolled functions (named by
    /// [`layer_fn`]), then the network's function `{net}_net(p)`: the `let` of the array
    /// `input` (`init`), the lets that chain the layers from it, naming each layer's output by
    /// `out_name` (the last layer's `y`), and `y[0]` returned. A residual layer also takes, as
    /// `h`, the input of the layer before it (its block's input).
    pub(super) fn unrolled_net(
        &mut self,
        net: &str,
        layers: &[LayerLayout],
        input: &str,
        init: &str,
        out_name: impl Fn(LayerName) -> String,
    ) {
        let mut glue = format!("    {}\n", self.d.let_(input, init));
        let mut x = input.to_string();
        let mut block_input = x.clone();
        for layer in layers {
            let out = out_name(layer.name);
            let residual = layer.activation == Activation::ResidualSine;
            if residual {
                let _ = writeln!(glue, "    {}", self.d.let_(&format!("{x}_h"), &block_input));
            }
            self.dense_unrolled(&mut glue, &layer_fn(net, layer.name), layer, &x, &out);
            block_input = std::mem::replace(&mut x, out);
        }
        let _ = writeln!(
            self.src,
            "{}\n{glue}    return y[0];\n}}\n",
            self.d
                .fn_open(&format!("{net}_net"), &[("p", Ty::Vec3)], Ty::F32)
        );
    }

    /// Emits the functions of one dense layer, unrolled, and the caller's `let {out}` (an array of
    /// `outputs` floats) into `glue`. Output `o` is `act(b[o] + Σ_i W[o][i]·x[i])`.
    ///
    /// A layer is split into functions of at most [`UNROLL_TERMS_PER_FN`] multiply-adds: naga's
    /// WGSL front end types each new expression with a scan over the function's expressions
    /// (`Typifier::grow`), so its time grows with the square of a function's size — 35 s for
    /// a single 1.3 MB function, against a fraction of a second split up.
    fn dense_unrolled(
        &mut self,
        glue: &mut String,
        name: &str,
        layer: &LayerLayout,
        x: &str,
        out: &str,
    ) {
        let d = self.d;
        let (n_in, n_out) = (layer.inputs, layer.outputs);
        let residual = layer.activation == Activation::ResidualSine;
        let rows = (UNROLL_TERMS_PER_FN / n_in.max(1)).clamp(1, n_out);
        let chunks = n_out.div_ceil(rows);
        let mut params = vec![("x", Ty::Array(n_in))];
        if residual {
            params.push(("h", Ty::Array(n_out)));
        }
        let inputs: Vec<String> = (0..n_in).map(|i| format!("x{i}")).collect();
        let mut term = String::new();
        for c in 0..chunks {
            let (o0, o1) = (c * rows, ((c + 1) * rows).min(n_out));
            let _ = writeln!(
                self.src,
                "{}",
                d.fn_open(&format!("{name}_{c}"), &params, Ty::Array(o1 - o0))
            );
            for (i, xi) in inputs.iter().enumerate() {
                let _ = writeln!(self.src, "    {}", d.let_(xi, &format!("x[{i}]")));
            }
            let _ = writeln!(self.src, "    return {}", d.array_open(o1 - o0));
            for o in o0..o1 {
                term.clear();
                self.affine(&mut term, layer, o, &inputs);
                let expr = self.activate(layer.activation, &term, &format!("h[{o}]"));
                let _ = writeln!(self.src, "        {expr},");
            }
            let _ = writeln!(self.src, "    {};\n}}\n", d.array_close());
        }
        let h_arg = if residual {
            format!(", {x}_h")
        } else {
            String::new()
        };
        if chunks == 1 {
            let _ = writeln!(
                glue,
                "    {}",
                d.let_(out, &format!("{name}_0({x}{h_arg})"))
            );
            return;
        }
        for c in 0..chunks {
            let _ = writeln!(
                glue,
                "    {}",
                d.let_(&format!("{out}_{c}"), &format!("{name}_{c}({x}{h_arg})"))
            );
        }
        let parts: Vec<String> = (0..n_out)
            .map(|o| format!("{out}_{}[{}]", o / rows, o % rows))
            .collect();
        let _ = writeln!(glue, "    {}", d.let_(out, &d.array(&parts)));
    }

    /// One hidden layer as loops over the weight buffer: for each output,
    /// `acc = b[o]; for i { acc += W[o][i]·x[i] }`, then `out[o] = act(acc)` (a residual layer
    /// merges into `out`, which holds its block's input). `w` is the unsigned expression of the
    /// layer's weight offset, so a loop over identical layers can pass a running offset; the
    /// biases follow the weights ([`LayerLayout::bias_offset`]).
    pub(super) fn loop_layer(&mut self, layer: &LayerLayout, w: &str, x: &str, out: &str) {
        let d = self.d;
        let (rows, cols) = (layer.outputs, layer.inputs);
        let assign = format!(
            "{out}[o] = {};",
            self.activate(layer.activation, "acc", &format!("{out}[o]"))
        );
        let _ = writeln!(
            self.src,
            "    {}\n        {}\n        {}\n            acc += {} * {x}[i];\n        }}\n        \
             {assign}\n    }}",
            d.for_open("o", rows),
            d.var(
                "acc",
                Ty::F32,
                Some(&d.weight(&format!("{w} + {rows}u * {cols}u + o")))
            ),
            d.for_open("i", cols),
            d.weight(&format!("{w} + o * {cols}u + i")),
        );
    }

    /// The linear output layer (one output) as a loop, accumulating into `y`.
    pub(super) fn loop_output(&mut self, layer: &LayerLayout, x: &str) {
        let d = self.d;
        debug_assert_eq!(layer.outputs, 1, "a network has one output");
        let _ = writeln!(
            self.src,
            "    {}\n    {}\n        y += {} * {x}[i];\n    }}",
            d.var("y", Ty::F32, Some(&d.weight_at(layer.bias_offset))),
            d.for_open("i", layer.inputs),
            d.weight(&format!("{}u + i", layer.weight_offset)),
        );
    }
}
