//! Preprocessing (`docs/DESIGN.md`, "The two networks" and "The renderer contract"): from a [`Dataset`]
//! in world units to the normalised samples the networks are trained on, plus the two numbers the
//! renderer needs.
//!
//! - **Normalisation**: centre c and radius r of the *minimal* bounding sphere of the domain's
//!   points, `x̂ = (x − c)/r`; values to [−1, 1] by [`Normalisation::value`] (a constant field maps
//!   to 0). For a complete structured grid the box's 8 corners define the sphere (the box's
//!   circumsphere). The sphere is computed by Welzl's algorithm, randomised with a fixed seed
//!   (so results are reproducible), in f64 ([`bounding_sphere`]); r is then taken as the largest
//!   distance from the f32 centre, rounded up, so every point satisfies `|x̂| ≤ 1`.
//! - **δ** (marching step), in normalised units (÷ r). Grids: the smallest spacing. Unstructured
//!   meshes: the volume-weighted [`MESH_VOLUME_PERCENTILE`] percentile of each cell's shortest
//!   edge — the smallest length ℓ such that cells whose shortest edge is at most ℓ hold at least
//!   1 % of the mesh's volume (`volume_weighted_percentile`, streamed by `LowWeighted`). A ray
//!   spends a share of its path in each cell about equal to the cell's share of the volume, so δ
//!   follows the cells a ray actually meets: a thin layer of tiny cells at a wall does not set the
//!   step for the whole domain, while on a uniform mesh δ stays within 1.25× of the old rule (the
//!   0.1 percentile of all edges). Zero-length edges (coincident points) are left out; if every
//!   cell is flat (no volume), the 0.1 percentile of all edge lengths is used. Point clouds: the
//!   0.1 percentile (nearest rank: the ⌈0.001 n⌉-th smallest) of the distance from each point to
//!   its nearest other point.
//! - **L** (Lipschitz bound of the data): the largest finite-difference slope `|Δv̂| / |Δx̂|`
//!   between neighbours, in normalised units: grid neighbours along x, y, z; cell edges;
//!   for point clouds each point's [`CLOUD_NEIGHBOURS`] nearest neighbours. A constant field
//!   has L = 0.
//! - **NaN / Inf**: a sample whose value or position is not finite is [`Error::NonFinite`]
//!   unless [`PrepareOptions::drop_nonfinite`] is set; then such samples are dropped, and with
//!   them every cell that touches one. A grid that loses samples is no longer complete, so its box
//!   is no longer its domain ([`Prepared::complete_grid`] is false): its remaining grid cells are
//!   handed back as hexahedra ([`Prepared::cells`]) for boundary extraction and a domain SDF.
//!
//! Hand-written rather than a crate: the only minimal-enclosing-ball crate found (`miniball`)
//! pulls in nalgebra and a stack-growing recursion for what is ~100 lines here.

use std::borrow::Cow;
use std::path::Path;

use nif_core::Normalisation;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use rstar::RTree;
use rstar::primitives::GeomWithData;

use crate::dataset::{CellKind, Cells, Dataset, GridInfo};
use crate::vec3::{cross, dot, norm, sub};
use crate::{Error, Result};

/// How many nearest neighbours of each point of a point cloud the slope L looks at.
pub const CLOUD_NEIGHBOURS: usize = 8;

/// The percentile of edge lengths that sets δ for point clouds (nearest-neighbour distances) and,
/// as a fallback, for meshes without volume.
pub const STEP_PERCENTILE: f64 = 0.1;

/// The volume-weighted percentile of each cell's shortest edge that sets δ for unstructured meshes
/// (1: cells whose shortest edge is shorter than δ hold less than 1 % of the volume).
pub const MESH_VOLUME_PERCENTILE: f64 = 1.0;

/// Options for [`prepare`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PrepareOptions {
    /// Drop NaN / Inf samples instead of failing.
    pub drop_nonfinite: bool,
}

/// A dataset ready for training: normalised samples and the renderer's δ and L.
#[derive(Clone, Debug, PartialEq)]
pub struct Prepared {
    /// World ↔ normalised maps (minimal bounding sphere, value range).
    pub norm: Normalisation,
    /// δ: the marching step, normalised units (grids: the smallest spacing; meshes: the
    /// volume-weighted 1st percentile of each cell's shortest edge; clouds: the 0.1 percentile of
    /// nearest-neighbour distances).
    pub step_delta: f32,
    /// L: the largest finite-difference slope between neighbours, normalised units.
    pub lipschitz: f32,
    /// The kept sample positions, normalised (all within the unit sphere).
    pub points: Vec<[f32; 3]>,
    /// The kept values, normalised to [−1, 1] (0 for a constant field).
    pub values: Vec<f32>,
    /// How many NaN / Inf samples were dropped.
    pub dropped: usize,
    /// Whether this is a structured grid with every sample kept: its domain is its box, and no
    /// domain network is needed.
    pub complete_grid: bool,
    /// The cells over [`Self::points`] (indices into it): the input's cells less those that
    /// touched a dropped sample, or for an incomplete grid its remaining cells as hexahedra.
    /// `None` for a complete grid and for point clouds.
    pub cells: Option<Cells>,
    /// The world-space box `(lo, hi)` of every input point with finite coordinates (dropped
    /// samples included: the extent of the data), for a box domain.
    pub bounds: ([f32; 3], [f32; 3]),
    /// What the user should know (dropped samples and what follows, degenerate edges).
    pub notes: Vec<String>,
}

impl Prepared {
    /// The kept sample positions back in world coordinates, rounded to `f32` (what boundary
    /// extraction from [`Self::cells`] takes).
    pub fn world_points(&self) -> Vec<[f32; 3]> {
        self.points
            .iter()
            .map(|&p| self.norm.to_world(p.into()).to_array())
            .collect()
    }
}

/// Normalises `ds` and measures δ and L (see the module docs). `ds` is left as it is, so its
/// samples are copied: [`prepare_in_place`] does the same without the copy.
pub fn prepare(ds: &Dataset, opts: &PrepareOptions) -> Result<Prepared> {
    check_dataset(ds)?;
    let samples = Samples {
        points: ds.points.clone(),
        values: ds.values.clone(),
        cells: ds.cells.as_ref().map(Cow::Borrowed),
    };
    prepare_samples(&ds.source, ds.grid.as_ref(), samples, opts)
}

/// [`prepare`] without a copy of the samples: `ds`'s points, values and cells are normalised
/// where they lie and moved into the result, leaving `ds` with its grid, source and field (and
/// empty sample vectors) once the checks of its layout have passed. What a pipeline that owns a
/// large dataset uses: the peak is one copy of the samples, not two.
pub fn prepare_in_place(ds: &mut Dataset, opts: &PrepareOptions) -> Result<Prepared> {
    check_dataset(ds)?;
    let samples = Samples {
        points: std::mem::take(&mut ds.points),
        values: std::mem::take(&mut ds.values),
        cells: ds.cells.take().map(Cow::Owned),
    };
    prepare_samples(&ds.source, ds.grid.as_ref(), samples, opts)
}

/// The samples [`prepare_samples`] turns into a [`Prepared`], in world units; cells borrowed or
/// owned (only owned ones are moved rather than copied into the result).
struct Samples<'a> {
    points: Vec<[f32; 3]>,
    values: Vec<f32>,
    cells: Option<Cow<'a, Cells>>,
}

/// The checks of a dataset's layout that need no copy of it.
fn check_dataset(ds: &Dataset) -> Result<()> {
    let src = ds.source.display();
    let n = ds.points.len();
    if n == 0 {
        return Err(Error::BadInput(format!(
            "{src}: the dataset has no samples"
        )));
    }
    if ds.values.len() != n {
        return Err(Error::BadInput(format!(
            "{src}: {} values for {n} points",
            ds.values.len()
        )));
    }
    if let Some(g) = &ds.grid {
        check_grid(ds, g)?;
    }
    if let Some(c) = &ds.cells {
        check_cells(ds, c)?;
    }
    Ok(())
}

/// The work of [`prepare`] on samples it owns: every step works in place, and what it allocates
/// per point is only needed when samples are dropped.
fn prepare_samples(
    source: &Path,
    grid: Option<&GridInfo>,
    samples: Samples<'_>,
    opts: &PrepareOptions,
) -> Result<Prepared> {
    let src = source.display();
    let Samples {
        mut points,
        mut values,
        cells,
    } = samples;
    let n = points.len();
    let is_bad = |p: &[f32; 3], v: f32| !v.is_finite() || p.iter().any(|c| !c.is_finite());
    let mut dropped = 0usize;
    let mut first_index = None;
    for (i, (p, &v)) in points.iter().zip(&values).enumerate() {
        if is_bad(p, v) {
            dropped += 1;
            first_index.get_or_insert(i);
        }
    }
    let mut notes = Vec::new();
    if let Some(first_index) = first_index {
        if !opts.drop_nonfinite {
            return Err(Error::NonFinite {
                count: dropped,
                total: n,
                first_index,
                first_point: points[first_index],
            });
        }
        if dropped == n {
            return Err(Error::BadInput(format!(
                "{src}: all {n} samples are NaN or Inf: nothing is left to model"
            )));
        }
        notes.push(format!(
            "dropped {dropped} of {n} NaN/Inf samples (first at index {first_index})"
        ));
    }
    let bounds = finite_bounds(&points);
    let complete_grid = grid.is_some() && dropped == 0;
    // A complete grid's sphere is its box's: the corners, taken before anything moves.
    let corners: Option<Vec<[f32; 3]>> = match grid {
        Some(g) if complete_grid => Some(
            grid_corner_indices(g.dims)
                .into_iter()
                .map(|i| points[i])
                .collect(),
        ),
        _ => None,
    };

    // Old index → new index of each kept sample (u32::MAX: dropped), and the kept samples moved
    // to the front, in order. Only needed when something is dropped.
    let remap: Option<Vec<u32>> = (dropped > 0).then(|| {
        let mut remap = vec![u32::MAX; n];
        let mut kept = 0usize;
        for i in 0..n {
            if !is_bad(&points[i], values[i]) {
                remap[i] = kept as u32;
                points[kept] = points[i];
                values[kept] = values[i];
                kept += 1;
            }
        }
        points.truncate(kept);
        values.truncate(kept);
        remap
    });

    let cells: Option<Cells> = match (grid, cells) {
        (Some(_), _) if complete_grid => None,
        (Some(g), _) => {
            let all = grid_hexahedra(g.dims);
            let total = all.len();
            let c = match &remap {
                Some(remap) => filter_cells(&all, remap),
                None => all,
            };
            notes.push(format!(
                "the grid lost {dropped} samples, so its box is no longer its domain: {} of \
                 {total} grid cells remain (as hexahedra) and the domain needs an SDF from their \
                 boundary",
                c.len()
            ));
            Some(c)
        }
        (None, Some(cells)) => match &remap {
            // Nothing dropped: the cells as they are (moved if owned).
            None => Some(cells.into_owned()),
            Some(remap) => {
                let c = filter_cells(&cells, remap);
                if c.len() < cells.len() {
                    notes.push(format!(
                        "{} of {} cells touched a dropped sample and were removed: the domain \
                         shrinks there",
                        cells.len() - c.len(),
                        cells.len()
                    ));
                }
                Some(c)
            }
        },
        (None, None) => None,
    };

    // The sphere: a complete grid's box corners; otherwise every kept point.
    let (centre, radius) =
        fitted_sphere(corners.as_deref().unwrap_or(&points)).ok_or_else(|| {
            Error::BadInput(format!(
                "{src}: all {} points coincide: the domain has no extent",
                points.len()
            ))
        })?;
    let (vmin, vmax) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    // Normalising computes 2 (v − vmin) in f32: a range wider than half of f32's would make
    // values infinite (found by the fuzzer: values near ±1.7·10³⁸).
    if !(2.0 * (vmax - vmin)).is_finite() {
        return Err(Error::BadInput(format!(
            "{src}: the values span {vmin:e} … {vmax:e}, too wide a range to normalise in single \
             precision (rescale the field)"
        )));
    }
    // Legal, but nothing a user would want without being told.
    if vmin == vmax {
        notes.push(format!(
            "the field is constant ({vmin}): any network fits it, so its PSNR measures nothing, \
             and a constant field has no isosurface to render"
        ));
    }
    if let Some(flat) = grid.map(|g| g.dims).filter(|d| d.contains(&1)) {
        notes.push(format!(
            "the grid is {}×{}×{}: one sample thick along an axis, its domain is flat and any \
             isosurface in it has no volume behind it (most rays miss it)",
            flat[0], flat[1], flat[2]
        ));
    }
    let norm = Normalisation {
        centre,
        radius,
        vmin,
        vmax,
    };
    norm.validate()?;

    let r = f64::from(radius);
    for v in &mut values {
        *v = norm.value(*v);
    }
    // δ and L read the world positions and the normalised values.
    let (delta_world, slope) = match (grid, &cells) {
        (Some(g), _) => grid_delta_slope(g, remap.as_deref(), &values, r),
        (None, Some(c)) if !c.is_empty() => {
            let (d, s, degenerate) = edge_delta_slope(c, &points, &values, r);
            if degenerate > 0 {
                notes.push(format!(
                    "{degenerate} cell edge(s) have zero length (coincident points) and were \
                     left out of δ and L"
                ));
            }
            (d, s)
        }
        _ => {
            let (d, s, dup) = cloud_delta_slope(&points, &values, r);
            if dup > 0 {
                notes.push(format!(
                    "{dup} point(s) coincide with another point; coincident pairs were left out \
                     of δ and L"
                ));
            }
            (d, s)
        }
    };
    let delta_world = delta_world.ok_or_else(|| {
        Error::BadInput(format!(
            "{src}: no two distinct neighbouring samples: cannot measure the step δ"
        ))
    })?;

    // In single precision, δ relative to the radius can underflow to 0 and L overflow to ∞
    // when the points span many orders of magnitude (found by the fuzzer: an N×4 `.npy` whose
    // points lie 10⁻⁴¹ apart in a domain of radius 10³⁶).
    let (step_delta, lipschitz) = ((delta_world / r) as f32, slope as f32);
    if !(step_delta > 0.0 && step_delta.is_finite() && lipschitz.is_finite()) {
        return Err(Error::BadInput(format!(
            "{src}: the closest samples lie {delta_world:e} apart in a domain of radius {r:e}: \
             too wide a range of scales for single precision (step δ = {step_delta:e}, \
             L = {lipschitz:e}); rescale the coordinates or drop near-coincident points"
        )));
    }
    for p in &mut points {
        *p = norm.to_normalised((*p).into()).to_array();
    }
    Ok(Prepared {
        norm,
        step_delta,
        lipschitz,
        points,
        values,
        dropped,
        complete_grid,
        cells,
        bounds,
        notes,
    })
}

/// The box of the points with finite coordinates (`(+∞, −∞)` when there are none); evaluation
/// (`nif-eval`) measures a source's box with it too.
pub fn finite_bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    (lo, hi)
}

fn check_grid(ds: &Dataset, g: &GridInfo) -> Result<()> {
    let count = g.dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    if count != Some(ds.points.len()) {
        return Err(Error::BadInput(format!(
            "{}: grid dims {:?} do not match the {} points",
            ds.source.display(),
            g.dims,
            ds.points.len()
        )));
    }
    Ok(())
}

fn check_cells(ds: &Dataset, c: &Cells) -> Result<()> {
    let bad = |what: String| Error::BadInput(format!("{}: {what}", ds.source.display()));
    c.check().map_err(bad)?;
    if let Some(&v) = c
        .connectivity
        .iter()
        .find(|&&v| v as usize >= ds.points.len())
    {
        return Err(bad(format!("a cell uses point {v} of {}", ds.points.len())));
    }
    Ok(())
}

/// Indices of the (up to 8 distinct) corner points of a grid.
fn grid_corner_indices(dims: [usize; 3]) -> Vec<usize> {
    let mut out = Vec::with_capacity(8);
    for k in [0, dims[2] - 1] {
        for j in [0, dims[1] - 1] {
            for i in [0, dims[0] - 1] {
                out.push(i + dims[0] * (j + dims[1] * k));
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// The cells of a grid of `dims` points as hexahedra (VTK node order), point indices x fastest.
/// Empty when the grid is flat along some axis.
pub fn grid_hexahedra(dims: [usize; 3]) -> Cells {
    let mut cells = Cells::default();
    push_lattice_hexahedra(&mut cells, dims, 0);
    cells
}

/// Appends the hexahedra of a lattice of `dims` points whose point indices start at `base`, x
/// fastest ([`grid_hexahedra`] with an offset: one piece of a structured file among several).
pub fn push_lattice_hexahedra(cells: &mut Cells, dims: [usize; 3], base: u32) {
    let [nx, ny, nz] = dims;
    if nx < 2 || ny < 2 || nz < 2 {
        return;
    }
    let id = |i: usize, j: usize, k: usize| base + (i + nx * (j + ny * k)) as u32;
    let count = (nx - 1) * (ny - 1) * (nz - 1);
    cells.reserve(count, 8);
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let hex = [
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ];
                cells.push(CellKind::Hexahedron, &hex);
            }
        }
    }
}

/// The cells whose nodes are all kept, renumbered (`remap[old]`, `u32::MAX` = dropped).
fn filter_cells(cells: &Cells, remap: &[u32]) -> Cells {
    let mut out = Cells::default();
    for i in 0..cells.len() {
        let nodes = cells.cell(i);
        if nodes.iter().all(|&v| remap[v as usize] != u32::MAX) {
            let mut ids = [0u32; 8];
            for (slot, &v) in ids.iter_mut().zip(nodes) {
                *slot = remap[v as usize];
            }
            out.push(cells.kind(i), &ids[..nodes.len()]);
        }
    }
    out
}

/// The edges of one cell kind, as pairs of local node numbers (VTK node order).
fn kind_edges(kind: CellKind) -> &'static [[usize; 2]] {
    match kind {
        CellKind::Tetra => &[[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]],
        CellKind::Hexahedron => &[
            [0, 1],
            [1, 2],
            [2, 3],
            [3, 0],
            [4, 5],
            [5, 6],
            [6, 7],
            [7, 4],
            [0, 4],
            [1, 5],
            [2, 6],
            [3, 7],
        ],
        CellKind::Wedge => &[
            [0, 1],
            [1, 2],
            [2, 0],
            [3, 4],
            [4, 5],
            [5, 3],
            [0, 3],
            [1, 4],
            [2, 5],
        ],
        CellKind::Pyramid => &[
            [0, 1],
            [1, 2],
            [2, 3],
            [3, 0],
            [0, 4],
            [1, 4],
            [2, 4],
            [3, 4],
        ],
    }
}

/// Edge keys (8 bytes each) collected per pass of [`for_each_unique_edge`]: 16 MiB, whatever
/// the size of the mesh.
const EDGE_KEYS_PER_PASS: usize = 1 << 19;

/// Calls `visit(lo, hi)` for every edge of every cell once, in increasing `(lo, hi)` order
/// (`lo < hi`, point indices below `points`). Bounded memory: the edges are bucketed by their
/// smaller point into ranges of points holding at most [`EDGE_KEYS_PER_PASS`] edge uses each
/// (from a count per point), and each range is one pass over the cells, sorted and deduplicated.
/// A mesh of ~6 tetrahedra per point has 36 edge uses per point, which collected at once would
/// cost 288 bytes per point.
pub(crate) fn for_each_unique_edge(cells: &Cells, points: usize, visit: impl FnMut(u32, u32)) {
    unique_edges_in_passes(cells, points, EDGE_KEYS_PER_PASS, visit);
}

/// [`for_each_unique_edge`] with at most `per_pass` edge uses per pass (tests use tiny ones).
fn unique_edges_in_passes(
    cells: &Cells,
    points: usize,
    per_pass: usize,
    mut visit: impl FnMut(u32, u32),
) {
    // The edges of the cells with a node in `range` (every cell: `0..u32::MAX`); a cell whose
    // nodes all lie outside it is passed over without looking at its edges.
    let for_each_use = |range: std::ops::Range<u64>, f: &mut dyn FnMut(u32, u32)| {
        for i in 0..cells.len() {
            let nodes = cells.cell(i);
            let (lo, hi) = nodes
                .iter()
                .fold((u32::MAX, 0), |(l, h), &v| (l.min(v), h.max(v)));
            if u64::from(hi) < range.start || u64::from(lo) >= range.end {
                continue;
            }
            for &[a, b] in kind_edges(cells.kind(i)) {
                let (a, b) = (nodes[a], nodes[b]);
                if a != b {
                    f(a.min(b), a.max(b));
                }
            }
        }
    };
    let mut uses_from = vec![0u32; points];
    let mut total = 0usize;
    for_each_use(0..u64::MAX, &mut |lo, _| {
        uses_from[lo as usize] += 1;
        total += 1;
    });
    let mut keys: Vec<u64> = Vec::with_capacity(total.min(per_pass));
    for (start, end) in pass_ranges(&uses_from, per_pass) {
        keys.clear();
        let (s, e) = (start as u32, end as u64);
        for_each_use(u64::from(s)..e, &mut |lo, hi| {
            if lo >= s && u64::from(lo) < e {
                keys.push((u64::from(lo) << 32) | u64::from(hi));
            }
        });
        keys.sort_unstable();
        keys.dedup();
        for &k in &keys {
            visit((k >> 32) as u32, k as u32);
        }
    }
}

/// The ranges `start..end` of points into which a bounded-memory pass over the cells splits
/// them: consecutive points whose `uses` (per point) sum to at most `per_pass`, a range holding
/// at least one point; ranges with no uses are left out. Shared by the unique-edge and the
/// boundary-face passes.
pub(crate) fn pass_ranges(uses: &[u32], per_pass: usize) -> Vec<(usize, usize)> {
    let mut ranges = Vec::new();
    let mut start = 0usize;
    while start < uses.len() {
        let mut end = start;
        let mut count = 0usize;
        while end < uses.len() && (end == start || count + uses[end] as usize <= per_pass) {
            count += uses[end] as usize;
            end += 1;
        }
        if count > 0 {
            ranges.push((start, end));
        }
        start = end;
    }
    ranges
}

/// Every edge of every cell once, as (smaller, larger) point index, in increasing order.
pub fn unique_edges(cells: &Cells) -> Vec<[u32; 2]> {
    let points = cells
        .connectivity
        .iter()
        .max()
        .map_or(0, |&m| m as usize + 1);
    let mut out = Vec::new();
    for_each_unique_edge(cells, points, |a, b| out.push([a, b]));
    out
}

/// The nearest-rank `p`-th percentile (the ⌈p/100 · n⌉-th smallest value); reorders `v`.
fn percentile(v: &mut [f64], p: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    let idx = rank.clamp(1, v.len()) - 1;
    let (_, x, _) = v.select_nth_unstable_by(idx, f64::total_cmp);
    Some(*x)
}

/// [`percentile`] of a stream of values no longer than `most`, keeping only the
/// ⌈p/100 · most⌉ smallest seen so far (a max-heap), so a percentile near 0 costs almost no
/// memory. The same value as [`percentile`] of everything pushed.
struct LowPercentile {
    p: f64,
    keep: usize,
    seen: usize,
    smallest: std::collections::BinaryHeap<TotalF64>,
}

/// An `f64` ordered by [`f64::total_cmp`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct TotalF64(f64);

impl Eq for TotalF64 {}

impl PartialOrd for TotalF64 {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for TotalF64 {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

impl LowPercentile {
    fn new(p: f64, most: usize) -> Self {
        let keep = (((p / 100.0) * most as f64).ceil() as usize).max(1);
        Self {
            p,
            keep,
            seen: 0,
            smallest: std::collections::BinaryHeap::with_capacity(keep.min(1 << 20)),
        }
    }

    fn push(&mut self, x: f64) {
        self.seen += 1;
        if self.smallest.len() < self.keep {
            self.smallest.push(TotalF64(x));
        } else if self
            .smallest
            .peek()
            .is_some_and(|m| x.total_cmp(&m.0).is_lt())
        {
            self.smallest.pop();
            self.smallest.push(TotalF64(x));
        }
    }

    fn value(self) -> Option<f64> {
        if self.seen == 0 {
            return None;
        }
        let rank = ((self.p / 100.0) * self.seen as f64).ceil() as usize;
        let idx = rank.clamp(1, self.seen) - 1;
        let sorted = self.smallest.into_sorted_vec();
        sorted.get(idx).map(|x| x.0)
    }
}

/// Grid δ (smallest spacing, world units) and L (normalised), skipping dropped samples
/// (`remap[i] == u32::MAX`; no remap: nothing was dropped). `nv` holds the normalised values
/// of the kept samples.
fn grid_delta_slope(g: &GridInfo, remap: Option<&[u32]>, nv: &[f32], r: f64) -> (Option<f64>, f64) {
    let [nx, ny, nz] = g.dims;
    let axes: Vec<usize> = (0..3).filter(|&a| g.dims[a] > 1).collect();
    let delta = axes
        .iter()
        .map(|&a| g.spacing[a].abs())
        .filter(|&h| h > 0.0)
        .min_by(f64::total_cmp);
    let stride = [1, nx, nx * ny];
    let kept = |i: usize| match remap {
        None => Some(i),
        Some(m) => (m[i] != u32::MAX).then_some(m[i] as usize),
    };
    let mut slope = 0.0f64;
    for &a in &axes {
        let h = g.spacing[a].abs() / r;
        if h <= 0.0 {
            continue;
        }
        for k in 0..nz - usize::from(a == 2) {
            for j in 0..ny - usize::from(a == 1) {
                for i in 0..nx - usize::from(a == 0) {
                    let p = i + nx * (j + ny * k);
                    let q = p + stride[a];
                    let (Some(p), Some(q)) = (kept(p), kept(q)) else {
                        continue;
                    };
                    let dv = (f64::from(nv[p]) - f64::from(nv[q])).abs();
                    slope = slope.max(dv / h);
                }
            }
        }
    }
    (delta, slope)
}

/// Unstructured δ (world units) and L (normalised); also the number of zero-length edges left
/// out. L runs over unique cell edges ([`for_each_unique_edge`], bounded memory); δ is
/// [`mesh_delta`], with the 0.1 percentile of the unique edges ([`LowPercentile`]) as the
/// fallback for a mesh without volume.
fn edge_delta_slope(
    cells: &Cells,
    world: &[[f32; 3]],
    nv: &[f32],
    r: f64,
) -> (Option<f64>, f64, usize) {
    let uses: usize = cells.kinds().map(|k| kind_edges(k).len()).sum();
    let mut lengths = LowPercentile::new(STEP_PERCENTILE, uses);
    let mut slope = 0.0f64;
    let mut degenerate = 0;
    for_each_unique_edge(cells, world.len(), |a, b| {
        let len = dist(world[a as usize], world[b as usize]);
        if len <= 0.0 {
            degenerate += 1;
            return;
        }
        lengths.push(len);
        let dv = (f64::from(nv[a as usize]) - f64::from(nv[b as usize])).abs();
        slope = slope.max(dv / (len / r));
    });
    let delta = mesh_delta(cells, world).or_else(|| lengths.value());
    (delta, slope, degenerate)
}

/// Mesh δ (world units): the volume-weighted [`MESH_VOLUME_PERCENTILE`] percentile of each cell's
/// shortest non-zero edge. `None` when no cell has both volume and a non-zero edge. Memory: two
/// passes over the cells, the second keeping only the smallest cells that hold the percentile's
/// share of the volume ([`LowWeighted`]); on a uniform mesh about 1 % of the cells, 8 B each.
fn mesh_delta(cells: &Cells, world: &[[f32; 3]]) -> Option<f64> {
    let pair = |i: usize| -> Option<(f32, f32)> {
        let nodes = cells.cell(i);
        let kind = cells.kind(i);
        let shortest = kind_edges(kind)
            .iter()
            .map(|&[a, b]| dist(world[nodes[a] as usize], world[nodes[b] as usize]))
            .filter(|&l| l > 0.0)
            .min_by(f64::total_cmp)?;
        let volume = cell_volume(kind, nodes, world);
        (volume > 0.0).then_some((shortest as f32, volume as f32))
    };
    // In cell order, as [`volume_weighted_percentile`] sums it.
    let total: f64 = (0..cells.len())
        .filter_map(pair)
        .map(|(_, w)| f64::from(w))
        .sum();
    let mut low = LowWeighted::new(MESH_VOLUME_PERCENTILE, total)?;
    for i in 0..cells.len() {
        if let Some((x, w)) = pair(i) {
            low.push(x, w);
        }
    }
    low.value()
}

/// [`volume_weighted_percentile`] of a stream of `(x, w)` pairs whose weights sum to `total`,
/// keeping only the smallest pairs that carry `p` % of it (a max-heap by `x`): the same value,
/// in the memory of those pairs rather than of all of them.
struct LowWeighted {
    goal: f64,
    kept: f64,
    heap: std::collections::BinaryHeap<(TotalF64, TotalF64)>,
}

impl LowWeighted {
    /// `None` when the total weight is not a positive finite number.
    fn new(p: f64, total: f64) -> Option<Self> {
        (total.is_finite() && total > 0.0).then(|| Self {
            // The same relative slack as [`volume_weighted_percentile`].
            goal: p / 100.0 * total * (1.0 - 1e-12),
            kept: 0.0,
            heap: std::collections::BinaryHeap::new(),
        })
    }

    fn push(&mut self, x: f32, w: f32) {
        let (x, w) = (f64::from(x), f64::from(w));
        // Once the kept pairs reach the goal, a larger x cannot be the percentile.
        if self.kept >= self.goal && self.heap.peek().is_some_and(|t| x > t.0.0) {
            return;
        }
        self.heap.push((TotalF64(x), TotalF64(w)));
        self.kept += w;
        // Drop the largest while the rest still reach the goal: every pair below the largest
        // kept stays, so the largest kept is the smallest x whose pairs reach it.
        while let Some(&(_, TotalF64(top))) = self.heap.peek() {
            if self.kept - top < self.goal {
                break;
            }
            self.heap.pop();
            self.kept -= top;
        }
    }

    fn value(&self) -> Option<f64> {
        self.heap.peek().map(|t| t.0.0)
    }
}

/// The smallest `x` among `(x, w)` such that the pairs with a value at most `x` carry at least
/// `p` % of the total weight (the weighted nearest-rank percentile; with equal weights, the
/// [`percentile`]). `None` when the total weight is not a positive finite number. Reorders `v`.
/// The reference [`LowWeighted`] is tested against.
#[cfg(test)]
fn volume_weighted_percentile(v: &mut [(f32, f32)], p: f64) -> Option<f64> {
    let total: f64 = v.iter().map(|&(_, w)| f64::from(w)).sum();
    if !total.is_finite() || total <= 0.0 {
        return None;
    }
    v.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let goal = p / 100.0 * total;
    let mut acc = 0.0f64;
    for &(x, w) in v.iter() {
        acc += f64::from(w);
        // Relative slack: the running sum in a different order than `total` must not skip the
        // last pair at p = 100.
        if acc >= goal * (1.0 - 1e-12) {
            return Some(f64::from(x));
        }
    }
    v.last().map(|&(x, _)| f64::from(x))
}

/// A cell's volume (world units): tetrahedra from the cell's centroid to each face, each face
/// fanned into triangles from its first node ([`crate::boundary::cell_faces`]). Exact for
/// tetrahedra and for cells with planar faces that are star-shaped from the centroid (every
/// convex cell); a warped quad face gives a close approximation.
fn cell_volume(kind: CellKind, nodes: &[u32], world: &[[f32; 3]]) -> f64 {
    let at = |i: usize| {
        let p = world[nodes[i] as usize];
        [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]
    };
    let n = kind.nodes();
    let mut c = [0.0f64; 3];
    for i in 0..n {
        let p = at(i);
        (0..3).for_each(|k| c[k] += p[k] / n as f64);
    }
    let sub = |a: [f64; 3]| [a[0] - c[0], a[1] - c[1], a[2] - c[2]];
    let mut volume = 0.0;
    for face in crate::boundary::cell_faces(kind) {
        let a = sub(at(face[0]));
        for w in face[1..].windows(2) {
            let (b, d) = (sub(at(w[0])), sub(at(w[1])));
            let det = a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0])
                + a[2] * (b[0] * d[1] - b[1] * d[0]);
            volume += det.abs() / 6.0;
        }
    }
    volume
}

/// Point-cloud δ (world units: nearest-neighbour distances) and L (normalised: slopes to the
/// [`CLOUD_NEIGHBOURS`] nearest points); also how many points coincide with another.
fn cloud_delta_slope(world: &[[f32; 3]], nv: &[f32], r: f64) -> (Option<f64>, f64, usize) {
    let tree = RTree::bulk_load(
        world
            .iter()
            .enumerate()
            .map(|(i, &p)| GeomWithData::new(p, i))
            .collect(),
    );
    let per_point: Vec<(Option<f64>, f64, bool)> = world
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let mut nearest = None;
            let mut slope = 0.0f64;
            let mut duplicate = false;
            let mut seen = 0;
            for other in tree.nearest_neighbor_iter(*p) {
                if other.data == i {
                    continue;
                }
                let d = dist(*p, *other.geom());
                if d <= 0.0 {
                    duplicate = true;
                    continue;
                }
                nearest.get_or_insert(d);
                let dv = (f64::from(nv[i]) - f64::from(nv[other.data])).abs();
                slope = slope.max(dv / (d / r));
                seen += 1;
                if seen == CLOUD_NEIGHBOURS {
                    break;
                }
            }
            (nearest, slope, duplicate)
        })
        .collect();
    let mut nn: Vec<f64> = per_point.iter().filter_map(|x| x.0).collect();
    let slope = per_point.iter().map(|x| x.1).fold(0.0, f64::max);
    let dup = per_point.iter().filter(|x| x.2).count();
    (percentile(&mut nn, STEP_PERCENTILE), slope, dup)
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f64 {
    (0..3)
        .map(|k| (f64::from(a[k]) - f64::from(b[k])).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The minimal sphere, its centre rounded to f32 and its radius the largest distance from that
/// centre, rounded up: every point is inside. `None` if the points coincide.
fn fitted_sphere(points: &[[f32; 3]]) -> Option<([f32; 3], f32)> {
    let (c, _) = bounding_sphere(points)?;
    let c32 = c.map(|x| x as f32);
    let r = points.iter().map(|&p| dist(p, c32)).fold(0.0f64, f64::max);
    let mut r32 = r as f32;
    if f64::from(r32) < r {
        r32 = r32.next_up();
    }
    (r32 > 0.0 && r32.is_finite()).then_some((c32, r32))
}

// ---------------------------------------------------------------------------------------------
// Minimal enclosing sphere: Welzl's algorithm in its iterative "move nothing" form (nested
// loops, each level fixing one more point on the boundary), expected linear time on a random
// order. Degenerate supports (collinear triples, coplanar quadruples: every box) fall back to the
// smallest enclosing ball of the support points by brute force.
// ---------------------------------------------------------------------------------------------

type P = [f64; 3];

#[derive(Clone, Copy, Debug)]
struct Ball {
    c: P,
    r: f64,
}

impl Ball {
    fn contains(&self, p: P, tol: f64) -> bool {
        norm(sub(p, self.c)) <= self.r + tol
    }

    fn two(a: P, b: P) -> Self {
        let c = [
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            (a[2] + b[2]) / 2.0,
        ];
        Self {
            c,
            r: norm(sub(a, b)) / 2.0,
        }
    }

    /// The smallest ball with a, b, c on its surface (their circumcircle's ball).
    fn three(a: P, b: P, c: P, tol: f64) -> Self {
        let (u, v) = (sub(b, a), sub(c, a));
        let w = cross(u, v);
        let w2 = dot(w, w);
        if w2 <= f64::EPSILON * dot(u, u) * dot(v, v) {
            return smallest_of(&[a, b, c], tol);
        }
        let t1 = cross(w, u);
        let t2 = cross(v, w);
        let (uu, vv) = (dot(u, u), dot(v, v));
        let off: P = std::array::from_fn(|k| (vv * t1[k] + uu * t2[k]) / (2.0 * w2));
        Self {
            c: [a[0] + off[0], a[1] + off[1], a[2] + off[2]],
            r: norm(off),
        }
    }

    /// The ball with a, b, c, d on its surface (their circumsphere).
    fn four(a: P, b: P, c: P, d: P, tol: f64) -> Self {
        let (u, v, w) = (sub(b, a), sub(c, a), sub(d, a));
        let det = dot(u, cross(v, w));
        let scale = norm(u) * norm(v) * norm(w);
        if det.abs() <= 1e-12 * scale {
            return smallest_of(&[a, b, c, d], tol);
        }
        // Solve 2 [u; v; w] x = [|u|², |v|², |w|²] by Cramer's rule.
        let (uu, vv, ww) = (dot(u, u), dot(v, v), dot(w, w));
        let vw = cross(v, w);
        let wu = cross(w, u);
        let uv = cross(u, v);
        let off: P = std::array::from_fn(|k| (uu * vw[k] + vv * wu[k] + ww * uv[k]) / (2.0 * det));
        Self {
            c: [a[0] + off[0], a[1] + off[1], a[2] + off[2]],
            r: norm(off),
        }
    }
}

/// The smallest ball enclosing up to 4 points, by trying every pair and every non-degenerate
/// triple (and the quadruple's circumsphere); the fallback for degenerate supports.
fn smallest_of(pts: &[P], tol: f64) -> Ball {
    let encloses = |b: &Ball| pts.iter().all(|&p| b.contains(p, tol));
    let mut best: Option<Ball> = None;
    let mut offer = |b: Ball| {
        if b.r.is_finite() && encloses(&b) && best.is_none_or(|x| b.r < x.r) {
            best = Some(b);
        }
    };
    for i in 0..pts.len() {
        for j in i + 1..pts.len() {
            offer(Ball::two(pts[i], pts[j]));
            for k in j + 1..pts.len() {
                let (u, v) = (sub(pts[j], pts[i]), sub(pts[k], pts[i]));
                let w = cross(u, v);
                if dot(w, w) > f64::EPSILON * dot(u, u) * dot(v, v) {
                    offer(Ball::three(pts[i], pts[j], pts[k], tol));
                }
            }
        }
    }
    best.unwrap_or_else(|| {
        // Cannot happen for finite points (the farthest pair's ball with tolerance encloses
        // collinear sets); keep a safe answer anyway.
        let c = pts.first().copied().unwrap_or([0.0; 3]);
        let r = pts.iter().map(|&p| norm(sub(p, c))).fold(0.0, f64::max);
        Ball { c, r }
    })
}

/// The minimal sphere enclosing `points` (centre, radius), by randomised Welzl with a fixed
/// seed, in f64. `None` for no points or non-finite coordinates.
pub fn bounding_sphere(points: &[[f32; 3]]) -> Option<([f64; 3], f64)> {
    if points.is_empty() || points.iter().flatten().any(|c| !c.is_finite()) {
        return None;
    }
    // Duplicates add nothing but work to the nested loops: keep the first of each (bitwise)
    // position, in order. Found by sorting indices rather than hashing, and kept as f32 (each
    // is widened to f64 where it is used, exactly): 17 bytes per point rather than ~75.
    let key = |i: u32| points[i as usize].map(f32::to_bits);
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.sort_unstable_by(|&a, &b| key(a).cmp(&key(b)).then(a.cmp(&b)));
    let mut first = vec![false; points.len()];
    for (n, &i) in order.iter().enumerate() {
        first[i as usize] = n == 0 || key(order[n - 1]) != key(i);
    }
    drop(order);
    let mut p: Vec<[f32; 3]> = points
        .iter()
        .zip(&first)
        .filter_map(|(q, &f)| f.then_some(*q))
        .collect();
    drop(first);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0x6E69_665F_5765_6C7A);
    p.shuffle(&mut rng);
    let at = |i: usize| -> P { p[i].map(f64::from) };
    let (lo, hi) = (0..p.len()).fold(([f64::MAX; 3], [f64::MIN; 3]), |(lo, hi), i| {
        let q = at(i);
        (
            std::array::from_fn(|k| lo[k].min(q[k])),
            std::array::from_fn(|k| hi[k].max(q[k])),
        )
    });
    let tol = 1e-10 * norm(sub(hi, lo)).max(f64::MIN_POSITIVE);
    let mut b = Ball { c: at(0), r: 0.0 };
    for i in 1..p.len() {
        if b.contains(at(i), tol) {
            continue;
        }
        // p[i] is on the boundary of the ball of p[..=i].
        b = Ball { c: at(i), r: 0.0 };
        for j in 0..i {
            if b.contains(at(j), tol) {
                continue;
            }
            b = Ball::two(at(i), at(j));
            for k in 0..j {
                if b.contains(at(k), tol) {
                    continue;
                }
                b = Ball::three(at(i), at(j), at(k), tol);
                for l in 0..k {
                    if !b.contains(at(l), tol) {
                        b = Ball::four(at(i), at(j), at(k), at(l), tol);
                    }
                }
            }
        }
    }
    // Guarantee containment whatever the rounding did.
    let r = (0..p.len())
        .map(|i| norm(sub(at(i), b.c)))
        .fold(0.0, f64::max);
    Some((b.c, r))
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use rand::Rng;

    use super::*;

    fn rng(seed: u64) -> rand_pcg::Pcg64 {
        rand_pcg::Pcg64::seed_from_u64(seed)
    }

    /// The minimal ball by brute force over every pair, triple and quadruple: the reference.
    fn brute_force(points: &[[f32; 3]]) -> (P, f64) {
        let p: Vec<P> = points.iter().map(|q| q.map(f64::from)).collect();
        let tol = 1e-9;
        let encloses = |b: &Ball| p.iter().all(|&q| b.contains(q, tol));
        let mut best = (f64::INFINITY, [0.0; 3]);
        let mut offer = |b: Ball| {
            if b.r < best.0 && encloses(&b) {
                best = (b.r, b.c);
            }
        };
        let n = p.len();
        for i in 0..n {
            for j in i + 1..n {
                offer(Ball::two(p[i], p[j]));
                for k in j + 1..n {
                    offer(Ball::three(p[i], p[j], p[k], tol));
                    for l in k + 1..n {
                        offer(Ball::four(p[i], p[j], p[k], p[l], tol));
                    }
                }
            }
        }
        (best.1, best.0)
    }

    fn random_points(r: &mut rand_pcg::Pcg64, n: usize, scale: f32) -> Vec<[f32; 3]> {
        (0..n)
            .map(|_| std::array::from_fn(|_| r.random_range(-scale..scale)))
            .collect()
    }

    #[test]
    fn welzl_matches_brute_force_on_small_sets() {
        let mut r = rng(1);
        for case in 0..60 {
            let n = 2 + case % 11;
            let pts = random_points(&mut r, n, 10.0);
            let (c, rad) = bounding_sphere(&pts).unwrap();
            let (bc, brad) = brute_force(&pts);
            assert!(
                (rad - brad).abs() <= 1e-9 * brad,
                "case {case}: {rad} vs {brad}"
            );
            assert!(
                norm(sub(c, bc)) <= 1e-6 * brad,
                "case {case}: centre {c:?} vs {bc:?}"
            );
        }
    }

    #[test]
    fn welzl_contains_every_point_and_cannot_be_shrunk() {
        let mut r = rng(2);
        for (n, scale) in [(1000, 1.0), (20_000, 1000.0), (200_000, 3.0)] {
            let mut pts = random_points(&mut r, n, scale);
            // An elongated, offset cloud, so the sphere is not the cube's.
            for p in &mut pts {
                p[0] = 3.0 * p[0] + 50.0;
            }
            let (c, rad) = bounding_sphere(&pts).unwrap();
            let d = |q: [f32; 3], c: P| norm(sub(q.map(f64::from), c));
            assert!(pts.iter().all(|&q| d(q, c) <= rad * (1.0 + 1e-12)));
            // Minimal: the farthest distance grows whichever way the centre moves (convexity
            // makes this local test a global one).
            for _ in 0..64 {
                let dir: P = std::array::from_fn(|_| r.random_range(-1.0..1.0));
                let h = 1e-3 * rad / norm(dir);
                let moved: P = std::array::from_fn(|k| c[k] + h * dir[k]);
                let far = pts.iter().map(|&q| d(q, moved)).fold(0.0, f64::max);
                assert!(
                    far >= rad * (1.0 - 1e-9),
                    "n = {n}: moving the centre shrank the ball"
                );
            }
        }
    }

    #[test]
    fn known_spheres() {
        // Points on a sphere (and inside it): that sphere.
        let mut r = rng(3);
        let (c0, r0) = ([3.0f64, -2.0, 5.0], 7.0f64);
        let mut pts = Vec::new();
        for i in 0..4000 {
            let v: P = std::array::from_fn(|_| r.random_range(-1.0..1.0));
            let len = norm(v);
            let s = if i % 2 == 0 {
                r0 / len
            } else {
                r0 * 0.9 * r.random::<f64>() / len
            };
            pts.push(std::array::from_fn(|k| (c0[k] + s * v[k]) as f32));
        }
        let (c, rad) = bounding_sphere(&pts).unwrap();
        assert!(
            (rad - r0).abs() < 1e-2 && rad <= r0 * (1.0 + 1e-6),
            "radius {rad}"
        );
        assert!(norm(sub(c, c0)) < 2e-2, "centre {c:?}");
        // A box's corners: its circumsphere (a fully degenerate, co-spherical support).
        let (lo, hi) = ([1.0f32, -2.0, 0.0], [4.0f32, 0.0, 10.0]);
        let corners: Vec<[f32; 3]> = (0..8)
            .map(|m| std::array::from_fn(|k| if m >> k & 1 == 1 { hi[k] } else { lo[k] }))
            .collect();
        let (c, rad) = bounding_sphere(&corners).unwrap();
        assert!(norm(sub(c, [2.5, -1.0, 5.0])) < 1e-12);
        assert!((rad - (9.0f64 + 4.0 + 100.0).sqrt() / 2.0).abs() < 1e-12);
        // An obtuse triangle: the ball on its longest side, not its circumcircle.
        let (c, rad) =
            bounding_sphere(&[[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [2.0, 0.5, 0.0]]).unwrap();
        assert!(norm(sub(c, [2.0, 0.0, 0.0])) < 1e-12 && (rad - 2.0).abs() < 1e-12);
        // A regular tetrahedron: its circumsphere, radius √(3/8) · edge.
        let t = [
            [1.0f32, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, 1.0],
        ];
        let (c, rad) = bounding_sphere(&t).unwrap();
        assert!(norm(c) < 1e-12 && (rad - 3f64.sqrt()).abs() < 1e-12);
        // Collinear and duplicate points.
        let line: Vec<[f32; 3]> = (0..50).map(|i| [i as f32, 2.0 * i as f32, 0.0]).collect();
        let (_, rad) = bounding_sphere(&line).unwrap();
        assert!((rad - 49.0 * 5f64.sqrt() / 2.0).abs() < 1e-9);
        assert_eq!(
            bounding_sphere(&[[1.0, 2.0, 3.0]; 5]),
            Some(([1.0, 2.0, 3.0], 0.0))
        );
        assert_eq!(bounding_sphere(&[]), None);
        assert_eq!(bounding_sphere(&[[f32::NAN, 0.0, 0.0]]), None);
    }

    /// A grid of `dims` points with spacing `h` from the origin, v = f(x, y, z).
    fn grid(dims: [usize; 3], h: [f64; 3], f: impl Fn([f32; 3]) -> f32) -> Dataset {
        let mut points = Vec::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    points.push([
                        (i as f64 * h[0]) as f32,
                        (j as f64 * h[1]) as f32,
                        (k as f64 * h[2]) as f32,
                    ]);
                }
            }
        }
        Dataset {
            values: points.iter().map(|&p| f(p)).collect(),
            points,
            grid: Some(GridInfo {
                dims,
                origin: [0.0; 3],
                spacing: h,
            }),
            cells: None,
            source: PathBuf::from("grid"),
            field: "v".into(),
        }
    }

    fn close(a: f32, b: f64, what: &str) {
        assert!(
            (f64::from(a) - b).abs() <= 1e-5 * b.abs().max(1e-3),
            "{what}: {a} vs {b}"
        );
    }

    #[test]
    fn grid_delta_and_lipschitz_by_hand() {
        // Box [0,1]×[0,1]×[0,2]; v = 4x + y ranges over [0, 5]; the steepest neighbour pair is
        // along x: 2 per 0.5 = 4 (world). r = √6 / 2, so L = 4 · r · 2/5 and δ = 0.5 / r.
        let ds = grid([3, 2, 2], [0.5, 1.0, 2.0], |p| 4.0 * p[0] + p[1]);
        let p = prepare(&ds, &PrepareOptions::default()).unwrap();
        let r = 6f64.sqrt() / 2.0;
        close(p.norm.radius, r, "radius");
        assert_eq!(p.norm.centre, [0.5, 0.5, 1.0]);
        assert_eq!((p.norm.vmin, p.norm.vmax), (0.0, 5.0));
        close(p.lipschitz, 4.0 * r * 2.0 / 5.0, "L");
        close(p.step_delta, 0.5 / r, "δ");
        assert!(p.complete_grid && p.cells.is_none() && p.dropped == 0);
        assert!(
            p.points
                .iter()
                .all(|q| glam::Vec3::from(*q).length() <= 1.0 + 1e-6)
        );
        let (lo, hi) = range(&p.values);
        assert_eq!((lo, hi), (-1.0, 1.0));
    }

    fn range(v: &[f32]) -> (f32, f32) {
        v.iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            })
    }

    /// Two hexahedra side by side: x ∈ {0, 1, 3}, y ∈ {0, 1}, z ∈ {0, 2}; v = x².
    fn two_hexes() -> Dataset {
        let xs = [0.0f32, 1.0, 3.0];
        let mut points = Vec::new();
        for z in [0.0, 2.0] {
            for y in [0.0, 1.0] {
                for x in xs {
                    points.push([x, y, z]);
                }
            }
        }
        // Index of (ix, iy, iz).
        let id = |i: u32, j: u32, k: u32| i + 3 * (j + 2 * k);
        let hex = |i: u32| {
            [
                id(i, 0, 0),
                id(i + 1, 0, 0),
                id(i + 1, 1, 0),
                id(i, 1, 0),
                id(i, 0, 1),
                id(i + 1, 0, 1),
                id(i + 1, 1, 1),
                id(i, 1, 1),
            ]
        };
        let mut connectivity = hex(0).to_vec();
        connectivity.extend_from_slice(&hex(1));
        Dataset {
            values: points.iter().map(|p| p[0] * p[0]).collect(),
            points,
            grid: None,
            cells: Cells::uniform(CellKind::Hexahedron, connectivity),
            source: PathBuf::from("two-hexes"),
            field: "v".into(),
        }
    }

    #[test]
    fn two_hex_mesh_delta_and_lipschitz_by_hand() {
        let ds = two_hexes();
        // 2 × 12 edges, 4 shared: 20. Lengths: 10 of 1, 4 of 2 along x, 6 of 2 along z.
        let edges = unique_edges(ds.cells.as_ref().unwrap());
        assert_eq!(edges.len(), 20);
        let p = prepare(&ds, &PrepareOptions::default()).unwrap();
        // Minimal sphere: the box [0,3]×[0,1]×[0,2], r = √14 / 2.
        let r = 14f64.sqrt() / 2.0;
        close(p.norm.radius, r, "radius");
        close(p.step_delta, 1.0 / r, "δ");
        // Steepest edge: x from 1 to 3, v from 1 to 9: slope 4; values span 9.
        close(p.lipschitz, 4.0 * r * 2.0 / 9.0, "L");
        assert!(!p.complete_grid);
        assert_eq!(p.cells.as_ref().unwrap().len(), 2);
    }

    #[test]
    fn edges_found_in_many_small_passes_are_the_same() {
        let cells = grid_hexahedra([5, 4, 3]);
        let all = unique_edges(&cells);
        for per_pass in [1, 7, 50] {
            let mut got = Vec::new();
            unique_edges_in_passes(&cells, 60, per_pass, |a, b| got.push([a, b]));
            assert_eq!(got, all, "{per_pass} per pass");
        }
    }

    #[test]
    fn the_streamed_percentile_is_the_percentile() {
        let mut r = rng(5);
        for n in [1usize, 2, 999, 1000, 1001, 25_000] {
            let mut v: Vec<f64> = (0..n).map(|_| r.random_range(0.0..10.0)).collect();
            // Ties, as a regular mesh has.
            v.iter_mut().step_by(3).for_each(|x| *x = x.floor());
            let mut s = LowPercentile::new(STEP_PERCENTILE, n + n / 3);
            v.iter().for_each(|&x| s.push(x));
            assert_eq!(s.value(), percentile(&mut v, STEP_PERCENTILE), "n = {n}");
        }
        assert_eq!(LowPercentile::new(STEP_PERCENTILE, 10).value(), None);
    }

    #[test]
    fn delta_is_the_0_1_percentile() {
        let mut v: Vec<f64> = (1..=2000).map(f64::from).rev().collect();
        v.shuffle(&mut rng(4));
        assert_eq!(percentile(&mut v, 0.1), Some(2.0));
        assert_eq!(percentile(&mut [5.0, 3.0, 9.0], 0.1), Some(3.0));
        assert_eq!(percentile(&mut [], 0.1), None);
    }

    #[test]
    fn a_point_cloud_of_a_lattice_matches_the_grid() {
        let g = grid([5, 4, 3], [0.5, 1.0, 2.0], |p| 4.0 * p[0] + p[1]);
        let mut cloud = g.clone();
        cloud.grid = None;
        let a = prepare(&g, &PrepareOptions::default()).unwrap();
        let b = prepare(&cloud, &PrepareOptions::default()).unwrap();
        close(b.norm.radius, f64::from(a.norm.radius), "radius");
        close(b.step_delta, f64::from(a.step_delta), "δ");
        close(b.lipschitz, f64::from(a.lipschitz), "L");
        assert!(!b.complete_grid && b.cells.is_none());
    }

    #[test]
    fn constant_fields_have_zero_slope() {
        let ds = grid([3, 3, 3], [1.0; 3], |_| 2.5);
        let p = prepare(&ds, &PrepareOptions::default()).unwrap();
        assert_eq!(p.lipschitz, 0.0);
        assert!(p.values.iter().all(|&v| v == 0.0));
        assert_eq!((p.norm.vmin, p.norm.vmax), (2.5, 2.5));
        assert!(
            p.notes
                .iter()
                .any(|n| n.contains("the field is constant (2.5)")),
            "{:?}",
            p.notes
        );
        let flat = grid([4, 1, 3], [1.0; 3], |p| p[0]);
        let q = prepare(&flat, &PrepareOptions::default()).unwrap();
        assert!(
            q.notes.iter().any(|n| n.contains("the grid is 4×1×3")),
            "{:?}",
            q.notes
        );
        assert!(
            !q.notes.iter().any(|n| n.contains("constant")),
            "{:?}",
            q.notes
        );
        let mut cloud = ds.clone();
        cloud.grid = None;
        assert_eq!(
            prepare(&cloud, &PrepareOptions::default())
                .unwrap()
                .lipschitz,
            0.0
        );
    }

    /// From fuzzing (`fuzz/regressions/vtk_legacy/crash-79e6…`): values near −1.7·10³⁸ and
    /// +5.9·10³² normalised to ±∞ and made L infinite.
    #[test]
    fn a_value_range_too_wide_for_f32_is_refused() {
        let mut ds = grid([4, 2, 2], [1.0; 3], |p| p[0] + p[2]);
        ds.values[0] = -1.701_411_8e38;
        ds.values[5] = 5.938_732_2e32;
        match prepare(&ds, &PrepareOptions::default()) {
            Err(Error::BadInput(m)) => assert!(m.contains("too wide a range"), "{m}"),
            other => panic!("expected BadInput, got {other:?}"),
        }
        // A range just under half of f32's still normalises.
        ds.values[0] = -0.8e38;
        ds.values[5] = 0.8e38;
        let p = prepare(&ds, &PrepareOptions::default()).unwrap();
        assert!(p.lipschitz.is_finite());
        assert!(p.values.iter().all(|v| (-1.0..=1.0).contains(v)));
    }

    #[test]
    fn nonfinite_samples_are_named_or_dropped() {
        let mut ds = grid([4, 2, 2], [1.0; 3], |p| p[0] + p[2]);
        ds.values[3] = f32::NAN;
        ds.values[9] = f32::INFINITY;
        match prepare(&ds, &PrepareOptions::default()) {
            Err(e @ Error::NonFinite { .. }) => {
                let Error::NonFinite {
                    count,
                    total,
                    first_index,
                    first_point,
                } = e
                else {
                    unreachable!()
                };
                assert_eq!((count, total, first_index), (2, 16, 3));
                assert_eq!(first_point, [3.0, 0.0, 0.0]);
                let msg = e.to_string();
                assert!(msg.contains("2 of 16") && msg.contains("index 3"), "{msg}");
            }
            other => panic!("expected NonFinite, got {other:?}"),
        }
        let p = prepare(
            &ds,
            &PrepareOptions {
                drop_nonfinite: true,
            },
        )
        .unwrap();
        assert_eq!((p.dropped, p.points.len(), p.values.len()), (2, 14, 14));
        assert!(!p.complete_grid);
        // Of the 3 grid cells, index 3 = (3,0,0) is in the last, 9 = (1,0,1) in the first two.
        let cells = p.cells.as_ref().unwrap();
        assert_eq!(cells.len(), 0);
        assert!(p.notes.iter().any(|n| n.contains("no longer its domain")));
        assert!(p.values.iter().all(|v| v.is_finite()));

        // Only index 3 dropped: the first two cells remain, renumbered into the kept points.
        let mut ds = grid([4, 2, 2], [1.0; 3], |p| p[0] + p[2]);
        ds.points[3][1] = f32::NEG_INFINITY;
        let p = prepare(
            &ds,
            &PrepareOptions {
                drop_nonfinite: true,
            },
        )
        .unwrap();
        let cells = p.cells.as_ref().unwrap();
        assert_eq!(cells.len(), 2);
        assert!(
            cells
                .connectivity
                .iter()
                .all(|&v| (v as usize) < p.points.len())
        );
        // Old cell 0 is (0, 1, 5, 4, 8, 9, 13, 12); every index past 3 moves down by one.
        assert_eq!(cells.cell(0), &[0, 1, 4, 3, 7, 8, 12, 11]);
        // δ and L still come from the grid neighbours that remain.
        close(p.step_delta, 1.0 / f64::from(p.norm.radius), "δ");
    }

    #[test]
    fn dropping_from_a_mesh_removes_the_cells_that_touch() {
        let mut ds = two_hexes();
        ds.values[2] = f32::NAN; // (3, 0, 0): only the second hexahedron uses it
        let p = prepare(
            &ds,
            &PrepareOptions {
                drop_nonfinite: true,
            },
        )
        .unwrap();
        assert_eq!(p.dropped, 1);
        let cells = p.cells.as_ref().unwrap();
        assert_eq!(cells.len(), 1);
        // The first hexahedron (0, 1, 4, 3, 6, 7, 10, 9), every index past 2 moved down by one.
        assert_eq!(cells.cell(0), &[0, 1, 3, 2, 5, 6, 9, 8]);
        assert!(p.notes.iter().any(|n| n.contains("1 of 2 cells")));
    }

    #[test]
    fn degenerate_datasets_are_errors() {
        let empty = Dataset::default();
        assert!(
            prepare(&empty, &PrepareOptions::default())
                .unwrap_err()
                .to_string()
                .contains("no samples")
        );
        let mut one = grid([1, 1, 1], [1.0; 3], |_| 1.0);
        assert!(
            prepare(&one, &PrepareOptions::default())
                .unwrap_err()
                .to_string()
                .contains("coincide")
        );
        one.values.push(2.0);
        assert!(prepare(&one, &PrepareOptions::default()).is_err());
        let mut all_nan = grid([2, 2, 2], [1.0; 3], |_| f32::NAN);
        assert!(
            prepare(
                &all_nan,
                &PrepareOptions {
                    drop_nonfinite: true
                }
            )
            .unwrap_err()
            .to_string()
            .contains("all 8")
        );
        all_nan.grid.as_mut().unwrap().dims = [3, 2, 2];
        assert!(
            prepare(&all_nan, &PrepareOptions::default())
                .unwrap_err()
                .to_string()
                .contains("dims")
        );
        let mut bad = two_hexes();
        bad.cells.as_mut().unwrap().connectivity[3] = 99;
        assert!(
            prepare(&bad, &PrepareOptions::default())
                .unwrap_err()
                .to_string()
                .contains("99")
        );
    }

    #[test]
    fn real_data_normalises_into_the_unit_sphere() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/");
        let opts = crate::readers::ReadOptions::default();
        let h = crate::readers::read(&PathBuf::from(dir).join("hydrogen.vti"), &opts).unwrap();
        let p = prepare(&h, &PrepareOptions::default()).unwrap();
        // 64³ grid, spacing 1: the box's half diagonal is 63 √3 / 2, δ = 1 / r.
        let r = 63.0 * 3f64.sqrt() / 2.0;
        close(p.norm.radius, r, "hydrogen radius");
        close(p.step_delta, 1.0 / r, "hydrogen δ");
        assert!(p.complete_grid && p.lipschitz > 0.0);
        let d = crate::readers::read(&PathBuf::from(dir).join("disk_out_ref.vtu"), &opts).unwrap();
        let q = prepare(&d, &PrepareOptions::default()).unwrap();
        assert!(q.step_delta > 0.0 && q.step_delta < 0.1);
        // Step 8: the reactor's smallest edges run through cells that hold more than 1 % of its
        // volume, so the volume-weighted rule keeps the old δ (0.1 percentile of every edge).
        let q_old = old_mesh_delta(&d) / f64::from(q.norm.radius);
        close(q.step_delta, q_old, "disk_out_ref δ against the old rule");
        assert!(q.lipschitz.is_finite() && q.lipschitz > 0.0);
        for pr in [&p, &q] {
            assert!(
                pr.points
                    .iter()
                    .all(|x| glam::Vec3::from(*x).length() <= 1.0 + 1e-6)
            );
            let (lo, hi) = range(&pr.values);
            assert!(lo >= -1.0 && hi <= 1.0 + 1e-6 && lo < -0.99 && hi > 0.99);
        }
        eprintln!(
            "hydrogen: r = {}, δ = {}, L = {}; disk_out_ref: c = {:?}, r = {}, δ = {}, L = {}",
            p.norm.radius,
            p.step_delta,
            p.lipschitz,
            q.norm.centre,
            q.norm.radius,
            q.step_delta,
            q.lipschitz
        );
    }

    /// A mesh over the lattice `xs × ys × zs` (index `i + nx (j + ny k)`), each point moved by up
    /// to `jitter` (a fraction of the local spacing, seeded) except on the lattice's faces; its
    /// cells are the lattice's hexahedra, or with `tets` each cube split into six tetrahedra
    /// around its 0–6 diagonal (the Kuhn split, conforming).
    fn lattice_mesh(xs: &[f64], ys: &[f64], zs: &[f64], tets: bool, jitter: f64) -> Dataset {
        let (nx, ny, nz) = (xs.len(), ys.len(), zs.len());
        let mut r = rng(9);
        let mut axis = |c: &[f64], i: usize| {
            let h = if i + 1 < c.len() {
                c[i + 1] - c[i]
            } else {
                c[i] - c[i - 1]
            };
            let h = if i > 0 { h.min(c[i] - c[i - 1]) } else { h };
            let inner = i > 0 && i + 1 < c.len();
            c[i] + if inner {
                r.random_range(-jitter..=jitter) * h
            } else {
                0.0
            }
        };
        let mut points = Vec::new();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    points.push([axis(xs, i) as f32, axis(ys, j) as f32, axis(zs, k) as f32]);
                }
            }
        }
        let hexes = grid_hexahedra([nx, ny, nz]);
        let cells = if tets {
            let mut out = Cells::default();
            for c in 0..hexes.len() {
                let h = hexes.cell(c);
                for [a, b] in [[1, 2], [1, 5], [3, 2], [3, 7], [4, 5], [4, 7]] {
                    out.push(CellKind::Tetra, &[h[0], h[a], h[b], h[6]]);
                }
            }
            out
        } else {
            hexes
        };
        Dataset {
            values: points.iter().map(|p| p[0] + 2.0 * p[1] - p[2]).collect(),
            points,
            grid: None,
            cells: Some(cells),
            source: PathBuf::from("lattice"),
            field: "v".into(),
        }
    }

    /// The rule before step 8: the 0.1 percentile of every unique non-zero edge (world units).
    fn old_mesh_delta(ds: &Dataset) -> f64 {
        let cells = ds.cells.as_ref().unwrap();
        let mut lengths: Vec<f64> = unique_edges(cells)
            .iter()
            .map(|&[a, b]| dist(ds.points[a as usize], ds.points[b as usize]))
            .filter(|&l| l > 0.0)
            .collect();
        percentile(&mut lengths, STEP_PERCENTILE).unwrap()
    }

    fn steps(n: usize, h: f64) -> Vec<f64> {
        (0..n).map(|i| i as f64 * h).collect()
    }

    #[test]
    fn a_thin_layer_of_tiny_cells_does_not_set_the_mesh_delta() {
        // Unit spacing 0.1 over [0, 1]², and along x a wall layer of 4 cells 10⁻⁴ thick (0.04 %
        // of the volume) before 10 cells of 0.1: the old rule took 10⁻⁴, a ray meets such cells
        // over 0.04 % of its path.
        let mut xs: Vec<f64> = steps(5, 1e-4);
        xs.extend((1..=10).map(|i| 4e-4 + f64::from(i) * 0.1));
        let grid_yz = steps(11, 0.1);
        for tets in [false, true] {
            let ds = lattice_mesh(&xs, &grid_yz, &grid_yz, tets, 0.0);
            let p = prepare(&ds, &PrepareOptions::default()).unwrap();
            let r = f64::from(p.norm.radius);
            close(p.step_delta, 0.1 / r, "graded δ");
            assert!((old_mesh_delta(&ds) - 1e-4).abs() < 1e-7, "tets {tets}");
        }
        // With the layer holding 2 % of the volume (20 cells of 10⁻³), it does set δ.
        let mut xs: Vec<f64> = steps(21, 1e-3);
        xs.extend((1..=10).map(|i| 0.02 + f64::from(i) * 0.098));
        let ds = lattice_mesh(&xs, &grid_yz, &grid_yz, true, 0.0);
        let p = prepare(&ds, &PrepareOptions::default()).unwrap();
        close(
            p.step_delta,
            1e-3 / f64::from(p.norm.radius),
            "thick layer δ",
        );
    }

    #[test]
    fn on_a_uniform_mesh_delta_stays_near_the_old_rule() {
        // Jittered by ±15 % of the spacing, as bench/gen_tets.py: the new δ is within 1.25× of
        // the old 0.1 percentile of all edges, never below it by more than f32 rounding.
        let c = steps(21, 0.05);
        for tets in [false, true] {
            let ds = lattice_mesh(&c, &c, &c, tets, 0.15);
            let p = prepare(&ds, &PrepareOptions::default()).unwrap();
            let new = f64::from(p.step_delta) * f64::from(p.norm.radius);
            let ratio = new / old_mesh_delta(&ds);
            assert!((0.999..=1.25).contains(&ratio), "tets {tets}: {ratio}");
        }
    }

    #[test]
    fn a_mesh_without_volume_falls_back_to_the_edge_percentile() {
        // Every point on z = 0: flat hexahedra, no volume anywhere.
        let c = steps(6, 0.2);
        let mut ds = lattice_mesh(&c, &c, &[0.0, 1.0], false, 0.0);
        ds.points.iter_mut().for_each(|p| p[2] = 0.0);
        ds.values = ds.points.iter().map(|p| p[0]).collect();
        let cells = ds.cells.as_ref().unwrap();
        assert!(
            (0..cells.len()).all(|i| cell_volume(cells.kind(i), cells.cell(i), &ds.points) == 0.0)
        );
        let p = prepare(&ds, &PrepareOptions::default()).unwrap();
        close(
            p.step_delta,
            old_mesh_delta(&ds) / f64::from(p.norm.radius),
            "flat δ",
        );
    }

    #[test]
    fn cell_volumes_by_hand() {
        // The unit cube's corners in VTK hexahedron order, then a tetra, wedge and pyramid on them.
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let cube: Vec<[f32; 3]> = [0.0, 1.0]
            .iter()
            .flat_map(|&z| square.iter().map(move |&[x, y]| [x, y, z]))
            .collect();
        let v = |kind, nodes: &[u32]| cell_volume(kind, nodes, &cube);
        let near = |a: f64, b: f64| assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        near(v(CellKind::Hexahedron, &[0, 1, 2, 3, 4, 5, 6, 7]), 1.0);
        near(v(CellKind::Tetra, &[0, 1, 3, 4]), 1.0 / 6.0);
        near(v(CellKind::Wedge, &[0, 1, 3, 4, 5, 7]), 0.5);
        let apex = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.5, 0.5, 1.0],
        ];
        near(
            cell_volume(CellKind::Pyramid, &[0, 1, 2, 3, 4], &apex),
            1.0 / 3.0,
        );
    }

    #[test]
    fn the_weighted_percentile_by_hand() {
        // Equal weights: the nearest-rank percentile.
        let mut r = rng(6);
        let xs: Vec<f64> = (0..3001)
            .map(|_| f64::from(r.random_range(0.0f32..5.0)))
            .collect();
        for p in [0.1, 1.0, 50.0, 100.0] {
            let mut pairs: Vec<(f32, f32)> = xs.iter().map(|&x| (x as f32, 2.5)).collect();
            let mut plain = xs.clone();
            assert_eq!(
                volume_weighted_percentile(&mut pairs, p),
                percentile(&mut plain, p),
                "{p}"
            );
        }
        // A heavy value wins over many light ones below it.
        let mut v = vec![(1.0, 0.001); 10];
        v.push((7.0, 100.0));
        assert_eq!(volume_weighted_percentile(&mut v, 1.0), Some(7.0));
        assert_eq!(volume_weighted_percentile(&mut v, 0.001), Some(1.0));
        assert_eq!(volume_weighted_percentile(&mut [(1.0, 0.0)], 1.0), None);
    }

    #[test]
    fn the_streamed_weighted_percentile_is_the_sorted_one() {
        let mut r = rng(9);
        for case in 0..40 {
            let n = 1 + case * 37;
            // Weights from tiny to large, values with ties (a graded mesh's many small cells).
            let pairs: Vec<(f32, f32)> = (0..n)
                .map(|_| {
                    let x = (r.random_range(0..50u32) as f32) * 0.125;
                    let w = 10f32.powf(r.random_range(-4.0f32..2.0));
                    (x, w)
                })
                .collect();
            for p in [0.001, 1.0, 37.0, 99.0, 100.0] {
                let total: f64 = pairs.iter().map(|&(_, w)| f64::from(w)).sum();
                let mut low = LowWeighted::new(p, total).unwrap();
                for &(x, w) in &pairs {
                    low.push(x, w);
                }
                let mut sorted = pairs.clone();
                assert_eq!(
                    low.value(),
                    volume_weighted_percentile(&mut sorted, p),
                    "case {case} p {p}"
                );
            }
        }
        assert!(LowWeighted::new(1.0, 0.0).is_none());
        assert!(LowWeighted::new(1.0, f64::NAN).is_none());
    }
}
