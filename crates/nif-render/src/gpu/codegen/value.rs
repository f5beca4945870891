//! The value network fΘ as generated code: `ValueNet::eval_batch` for one point.
//!
//! The inputs are encoded as `ValueNet::encode_chunk` does (sin k = 0..L, then cos k = 0..L, per
//! coordinate, from one sine and cosine by the double-angle recurrence, scaled by ω0, placed by
//! [`ValueNetSpec::fourier_inputs`]); the layers come from
//! [`ValueNetSpec::layout`], moved to where the network's parameters start in the buffer.

use std::fmt::Write as _;

use nif_core::ValueNetSpec;
use nif_core::nets::{LayerName, fourier_frequency};

use super::dialect::Ty;
use super::layer::Gen;
use super::{Layout, lit};

const XYZ: [&str; 3] = ["x", "y", "z"];

/// Where a value network's numbers are in the parameter buffer: ω0, then its flat parameters.
#[derive(Clone, Copy, Debug)]
pub(super) struct ValueNetAt {
    /// The index of ω0.
    pub(super) omega0: usize,
    /// The index of the first parameter of [`nif_core::ValueNet::flat_params`].
    pub(super) base: usize,
}

impl Gen<'_> {
    /// `fn value_net(p)` for `spec`, written as `layout` says, then `scene_value`.
    pub(super) fn value_net(&mut self, spec: &ValueNetSpec, at: ValueNetAt, layout: Layout) {
        match layout {
            Layout::Unrolled => self.value_net_unrolled(spec, at),
            Layout::Looped => self.value_net_looped(spec, at),
        }
        self.entry_over("scene_value", "value_net");
    }

    /// The encoded, ω0-scaled input names, emitting their `let`s (`ValueNet::encode_chunk`).
    fn value_inputs(&mut self, spec: &ValueNetSpec, at: ValueNetAt) -> Vec<String> {
        let d = self.d;
        let _ = writeln!(
            self.src,
            "    {}",
            d.let_("omega0", &d.weight_named("OMEGA0", at.omega0))
        );
        if spec.fourier == 0 {
            for (c, axis) in XYZ.iter().enumerate() {
                let _ = writeln!(
                    self.src,
                    "    {}",
                    d.let_(&format!("i{c}"), &format!("omega0 * p.{axis}"))
                );
            }
            return (0..3).map(|c| format!("i{c}")).collect();
        }
        // The CPU's features (`nif_kernels::simd::fourier_features`): one sine and cosine of πx
        // per coordinate, then the double-angle recurrence s ← 2sc, c ← (c − s)(c + s) for each
        // level above, in the CPU's operation order (60 sines a query at L = 10 become 6).
        let mut names = vec![String::new(); spec.inputs()];
        for (c, axis) in XYZ.iter().enumerate() {
            let a = format!("a{c}");
            let _ = writeln!(
                self.src,
                "    {}\n    {}\n    {}",
                d.let_(&a, &format!("{} * p.{axis}", lit(fourier_frequency(0)))),
                d.let_(&format!("s{c}_0"), &d.sin(&a)),
                d.let_(&format!("c{c}_0"), &d.cos(&a)),
            );
            for k in 0..spec.fourier as usize {
                let (si, ci) = spec.fourier_inputs(c, k);
                let (sk, ck) = (format!("s{c}_{k}"), format!("c{c}_{k}"));
                if k > 0 {
                    let (sp, cp) = (format!("s{c}_{}", k - 1), format!("c{c}_{}", k - 1));
                    let _ = writeln!(
                        self.src,
                        "    {}\n    {}",
                        d.let_(&sk, &format!("{} * {sp} * {cp}", d.float("2.0"))),
                        d.let_(&ck, &format!("({cp} - {sp}) * ({cp} + {sp})")),
                    );
                }
                let _ = writeln!(
                    self.src,
                    "    {}\n    {}",
                    d.let_(&format!("i{si}"), &format!("omega0 * {sk}")),
                    d.let_(&format!("i{ci}"), &format!("omega0 * {ck}")),
                );
                names[si] = format!("i{si}");
                names[ci] = format!("i{ci}");
            }
        }
        names
    }

    /// The ω0 constant, the comment naming the network's form (`how`: unrolled, looped) and
    /// size, and `open`, the first line of the function that follows them.
    fn value_net_header(&mut self, spec: &ValueNetSpec, at: ValueNetAt, how: &str, open: &str) {
        let _ = writeln!(
            self.src,
            "{}\n\n// The value network fΘ, {how}: L = {}, width {}, {} blocks.\n{open}",
            self.d.index_const("OMEGA0", at.omega0),
            spec.fourier,
            spec.width,
            spec.blocks,
        );
    }

    /// The value network as straight-line code, split into one function per layer (or per chunk
    /// of a layer) that take and return activations as arrays indexed by constants only, so they
    /// stay in registers once inlined.
    fn value_net_unrolled(&mut self, spec: &ValueNetSpec, at: ValueNetAt) {
        let d = self.d;
        let n_in = spec.inputs();
        let open = d.fn_open("value_net_inputs", &[("p", Ty::Vec3)], Ty::Array(n_in));
        self.value_net_header(spec, at, "unrolled", &open);
        let inputs = self.value_inputs(spec, at);
        let _ = writeln!(self.src, "    return {};\n}}\n", d.array(&inputs));
        let layers: Vec<_> = spec.layers().into_iter().map(|l| l.at(at.base)).collect();
        // h_k is the input of block k, t_k its inner activation.
        self.unrolled_net(
            "value",
            &layers,
            "x",
            "value_net_inputs(p)",
            |name| match name {
                LayerName::First => "h0".into(),
                LayerName::BlockA(k) => format!("t{k}"),
                LayerName::BlockB(k) => format!("h{}", k + 1),
                // The output (a value network has no hidden ReLU layers).
                LayerName::Hidden(_) | LayerName::Out => "y".into(),
            },
        );
    }

    /// The value network as loops over the weight buffer (same order of operations): the blocks
    /// are one loop, each at a constant stride from the last.
    fn value_net_looped(&mut self, spec: &ValueNetSpec, at: ValueNetAt) {
        let d = self.d;
        let (n_in, m) = (spec.inputs(), spec.width);
        let layout = spec.layout();
        let first = layout.first.at(at.base);
        let out = layout.out.at(at.base);
        let open = d.fn_open("value_net", &[("p", Ty::Vec3)], Ty::F32);
        self.value_net_header(spec, at, "looped", &open);
        let inputs = self.value_inputs(spec, at);
        let _ = writeln!(self.src, "    {}", d.var("x", Ty::Array(n_in), None));
        for (i, name) in inputs.iter().enumerate() {
            let _ = writeln!(self.src, "    x[{i}] = {name};");
        }
        let _ = writeln!(
            self.src,
            "    {}\n    {}",
            d.var("h", Ty::Array(m), None),
            d.var("t", Ty::Array(m), None)
        );
        self.loop_layer(&first, &format!("{}u", first.weight_offset), "x", "h");
        if let Some(block) = layout.blocks.first() {
            let (a, b) = (block.a.at(at.base), block.b.at(at.base));
            let stride = b.end() - a.weight_offset;
            debug_assert!(
                layout.blocks.iter().enumerate().all(|(k, l)| {
                    l.a.at(at.base).weight_offset == a.weight_offset + k * stride
                        && l.b.weight_offset - l.a.weight_offset
                            == b.weight_offset - a.weight_offset
                }),
                "residual blocks at a constant stride"
            );
            let _ = writeln!(
                self.src,
                "    {}\n    {}\n    {}",
                d.for_open("k", spec.blocks),
                d.let_("wa", &format!("{}u + k * {stride}u", a.weight_offset)),
                d.let_(
                    "wb",
                    &format!("wa + {}u", b.weight_offset - a.weight_offset)
                ),
            );
            self.loop_layer(&a, "wa", "h", "t");
            self.loop_layer(&b, "wb", "t", "h");
            self.line("    }");
        }
        self.loop_output(&out, "h");
        self.line("    return y;\n}\n");
    }
}
