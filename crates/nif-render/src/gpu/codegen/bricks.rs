//! The local Lipschitz bounds (step 8, [`nif_core::LipschitzBricks`]) as generated code: ports
//! of [`LocalBound::of`](crate::march::LocalBound::of), `brick_side()` and `brick_relative(p)`,
//! which `inside_step` of `shaders/march.wgsl` (and its CUDA port) calls.
//!
//! The numbers lie in the parameter buffer after the domain role ([`BRICK_HEADER`] floats, then
//! one relative reach per brick, x fastest): ½n, n − 1 and the brick side as floats, so that the
//! shader compiler cannot fold them into the arithmetic around them (the rounding must be the
//! CPU's: a point on a brick face must land in the same brick), then each brick's reach over the
//! scene's L ([`LocalBound::relative_reach`](crate::march::LocalBound::relative_reach)). A scene
//! without bricks gets `brick_side() = 0` and no numbers; the compiler drops the branch.

use std::fmt::Write as _;

use nif_core::{LipschitzBricks, Scene};

use super::dialect::Ty;
use super::layer::Gen;
use crate::march::LocalBound;

/// Floats before the reaches: ½n, n − 1, the brick side.
pub(super) const BRICK_HEADER: usize = 3;

/// Floats the bricks of `per_axis` add to the parameter buffer (0 for none).
pub(super) fn param_count(per_axis: Option<u32>) -> usize {
    per_axis.map_or(0, |n| BRICK_HEADER + (n as usize).pow(3))
}

/// Appends the numbers of `scene`'s bricks (none without).
pub(super) fn params(scene: &Scene, out: &mut Vec<f32>) {
    if let Some(b) = &scene.bricks {
        out.extend_from_slice(&header(b));
        out.extend(
            b.reach()
                .iter()
                .map(|r| LocalBound::relative_reach(*r, scene.lipschitz)),
        );
    }
}

/// ½n, n − 1 and the side, as [`LipschitzBricks::brick_of`] and [`LipschitzBricks::side`]
/// compute them.
fn header(b: &LipschitzBricks) -> [f32; BRICK_HEADER] {
    let n = b.per_axis() as f32;
    [0.5 * n, n - 1.0, b.side()]
}

impl Gen<'_> {
    /// `brick_side()` and `brick_relative(p)` for bricks `per_axis` to a side whose numbers
    /// start at `k` in the parameter buffer (without bricks: a side of 0 and a reach of 0).
    pub(super) fn local_bounds(&mut self, per_axis: Option<u32>, k: usize) {
        let d = self.d;
        let side_fn = d.fn_open("brick_side", &[], Ty::F32);
        let reach_fn = d.fn_open("brick_relative", &[("p", Ty::Vec3)], Ty::F32);
        let Some(n) = per_axis else {
            let zero = d.float("0.0");
            let _ = writeln!(
                self.src,
                "// `LocalBound::of` without bricks: none.\n{side_fn}\n    return {zero};\n}}\n\n\
                 {reach_fn}\n    return {zero};\n}}\n"
            );
            return;
        };
        let (half, last, side) = (d.weight_at(k), d.weight_at(k + 1), d.weight_at(k + 2));
        let cell = |c: &str| d.brick_cell(&format!("p.{c}"), "half", "last");
        let _ = writeln!(
            self.src,
            "// `LipschitzBricks::side`.\n{side_fn}\n    return {side};\n}}\n\n\
             // `LocalBound::of`: the reach of `p`'s brick over L (`LipschitzBricks::brick_of`).\n\
             {reach_fn}\n    {}\n    {}\n    {}\n    {}\n    {}\n    return {};\n}}\n",
            d.let_("half", &half),
            d.let_("last", &last),
            d.let_("i", &cell("x")),
            d.let_("j", &cell("y")),
            d.let_("l", &cell("z")),
            d.weight(&format!(
                "{}u + i + {n}u * (j + {n}u * l)",
                k + BRICK_HEADER
            )),
        );
    }
}
