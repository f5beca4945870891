//! The stability suite's library half (`docs/DESIGN.md`, "Where the methods fail"): scenes that provoke
//! each failure mode of the renderer contract (`scenes.rs`), a trusted reference and the
//! measurements against it (hit-mask disagreement, depth error, hits outside the true domain,
//! queries per pixel: `measurement.rs`), and the table of every case (`tables.rs`). The guards are
//! scene or settings transformations; the Lipschitz bounds they use are measured on the fields
//! and networks themselves by [`nif_core::lipschitz`].
//!
//! The trusted reference is an exhaustive baseline march of the *true* scene at a tenth of δ
//! (κ = 1 on an exact SDF, ε = δ/100, four times the default step budget): the same rule as the
//! contract tests' `fine_march`, batched through the CPU renderer.
//!
//! Failure modes, in the order of `docs/DESIGN.md` (each builder's doc says what it provokes):
//! 1. [`thin_bump_scene`], [`aliased_slab_net_scene`]: the data's finite-difference L is far
//!    below the field's real slope, so Lipschitz-adaptive steps jump over thin features. Guards:
//!    [`sampled_lipschitz`] × a margin, or [`value_net_lipschitz_bound`] (a true upper bound).
//! 2. [`overestimating_wall_scene`]: a neural SDF that overestimates distance ×c; sphere tracing
//!    steps through a thin wall unless κ ≤ 1/c. Guard: [`safe_kappa`] from
//!    [`domain_net_lipschitz_bound`] or [`sampled_sdf_lipschitz`].
//! 3. [`sub_pixel_bars_scene`]: bars thinner than a coarse pixel in front of a surface; the
//!    cascade hands their fine rays a start depth behind them. Guards: fewer LoD levels, a larger
//!    `lipschitz_safety` in the retraction. [`render_cascade`] runs the renderer's one cascade
//!    with another policy for coarse misses ([`MissHandDown`]) to measure a proposed change.
//! 4. [`grazing_face_scene`]: an isosurface meeting the domain boundary at a grazing angle is lost
//!    in a band up to ε deep (the first inside sample lands past it); rays grazing a face; cameras
//!    inside the sphere and inside the domain. Guard: ε = δ/10.
//! 5. Degenerate data: [`empty_domain_net_scene`], constant fields, isovalues out of range, and
//!    non-finite network weights ([`check_finite_networks`]).
//!
//! [`sampled_lipschitz`]: nif_core::lipschitz::sampled_lipschitz
//! [`value_net_lipschitz_bound`]: nif_core::lipschitz::value_net_lipschitz_bound
//! [`safe_kappa`]: nif_core::lipschitz::safe_kappa
//! [`domain_net_lipschitz_bound`]: nif_core::lipschitz::domain_net_lipschitz_bound
//! [`sampled_sdf_lipschitz`]: nif_core::lipschitz::sampled_sdf_lipschitz

mod measurement;
mod scenes;
mod tables;

pub use crate::cascade::MissHandDown;
pub use measurement::{
    Comparison, REFERENCE_REFINEMENT, check_finite_networks, compare, measure, reference_frame,
    reference_frame_with, render_cascade,
};
pub use scenes::{
    SLAB_WAVE, aliased_slab_net_scene, bars_camera, empty_domain_net_scene, grazing_camera,
    grazing_face_scene, overestimating_wall_scene, slab_camera, sub_pixel_bars_scene,
    thin_bump_camera, thin_bump_scene, thin_bump_true_lipschitz, wall_camera,
};
pub use tables::{
    StabilityRow, all_rows, cascade_rows, degenerate_rows, grazing_rows, kappa_rows,
    lipschitz_rows, markdown_table, refine_rows,
};
