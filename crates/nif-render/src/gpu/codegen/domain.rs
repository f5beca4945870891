//! The domain network gΦ as generated code: `DomainNet::eval_batch` for one point, its layers
//! from [`DomainNetSpec::layout`] moved to where the network starts in the parameter buffer.

use std::fmt::Write as _;

use nif_core::DomainNetSpec;
use nif_core::nets::LayerName;

use super::Layout;
use super::dialect::Ty;
use super::layer::Gen;

impl Gen<'_> {
    /// `fn domain_net(p)` for `spec` with its parameters from `base`, written as `layout` says,
    /// then `scene_sdf`.
    pub(super) fn domain_net(&mut self, spec: &DomainNetSpec, base: usize, layout: Layout) {
        match layout {
            Layout::Unrolled => self.domain_net_unrolled(spec, base),
            Layout::Looped => self.domain_net_looped(spec, base),
        }
        self.entry_over("scene_sdf", "domain_net");
    }

    /// The point's coordinates as an array, the first layer's input.
    fn domain_input(&self) -> String {
        self.d
            .array(&["p.x".to_string(), "p.y".into(), "p.z".into()])
    }

    /// The domain network as straight-line code, one function per layer as for the value
    /// network.
    fn domain_net_unrolled(&mut self, spec: &DomainNetSpec, base: usize) {
        let _ = writeln!(
            self.src,
            "// The domain network gΦ, unrolled: {} ReLU layers of width {}.",
            spec.hidden_layers, spec.width
        );
        let layers: Vec<_> = spec.layers().into_iter().map(|l| l.at(base)).collect();
        let input = self.domain_input();
        self.unrolled_net("domain", &layers, "d", &input, |name| match name {
            LayerName::Hidden(i) => format!("d{i}"),
            // The output (a domain network has no other layers).
            _ => "y".into(),
        });
    }

    /// The domain network as loops over the weight buffer: the hidden layers after the first are
    /// one loop, each at a constant stride from the last.
    fn domain_net_looped(&mut self, spec: &DomainNetSpec, base: usize) {
        let d = self.d;
        let q = spec.width;
        let layout = spec.layout();
        let _ = writeln!(
            self.src,
            "// The domain network gΦ, looped: {} ReLU layers of width {q}.\n{}\n    {}\n    {}\n    {}",
            spec.hidden_layers,
            d.fn_open("domain_net", &[("p", Ty::Vec3)], Ty::F32),
            d.var("x", Ty::Array(3), Some(&self.domain_input())),
            d.var("a", Ty::Array(q), None),
            d.var("b", Ty::Array(q), None),
        );
        let mut hidden = layout.hidden.iter().map(|l| l.at(base));
        if let Some(first) = hidden.next() {
            self.loop_layer(&first, &format!("{}u", first.weight_offset), "x", "a");
        }
        let rest: Vec<_> = hidden.collect();
        if let Some(second) = rest.first() {
            let stride = second.parameters();
            debug_assert!(
                rest.iter()
                    .enumerate()
                    .all(|(l, h)| h.weight_offset == second.weight_offset + l * stride),
                "hidden layers at a constant stride"
            );
            let _ = writeln!(
                self.src,
                "    {}\n    {}",
                d.for_open("l", rest.len()),
                d.let_("wl", &format!("{}u + l * {stride}u", second.weight_offset)),
            );
            self.loop_layer(second, "wl", "a", "b");
            self.line("    a = b;\n    }");
        }
        self.loop_output(&layout.out.at(base), "a");
        self.line("    return y;\n}\n");
    }
}
