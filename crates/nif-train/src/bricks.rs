//! Measuring local Lipschitz bounds (step 8): a slope bound per brick of an n³ grid over the
//! bounding cube [−1, 1]³ of normalised space ([`nif_core::LipschitzBricks`]), which the `.nif`
//! file stores and the adaptive step uses where it is tighter than the global L.
//!
//! Each brick's bound is the larger of two slopes, times [`SAFETY`]:
//! - the **data**'s largest finite-difference slope `|Δv| / |Δp|` (normalised units) over the
//!   neighbour pairs that [`crate::preprocess`] measures the global L on: a complete grid's
//!   neighbours along each axis, the unique edges of the cells of a mesh (or of an incomplete
//!   grid), each point's [`CLOUD_NEIGHBOURS`] nearest points of a cloud. A pair counts in every
//!   brick of the box of bricks between its two ends, so in every brick the segment between
//!   them touches (and a few more);
//! - the trained **network**'s largest central-difference gradient norm at quasi-random
//!   ([`halton`]) points inside the brick ([`BrickOptions::samples`], batched per brick).
//!
//! A brick that no pair touches has no data of its own: it gets the global L (safe), unless the
//! domain's SDF says it lies wholly outside the domain (`κ · sdf` at the centre of each of its 2³
//! sub-cubes beyond the sub-cube's half diagonal, κ the scene's sphere-tracing factor). Outside the domain no hit is possible, but a
//! step that starts inside may cross such a brick, and the reach of its neighbours uses its bound:
//! it keeps the network's sampled slope there, times [`SAFETY`].
//!
//! Both measures are lower estimates of the real bound of the rendered field: the data's
//! differences miss the slope between samples, and sampling misses the network's steepest
//! points. [`SAFETY`] is chosen by measurement (`bench/bricks.sh`, BENCHMARKS.md "Local
//! Lipschitz bounds (step 8, item 1)").

use glam::Vec3;
use nif_core::bricks::{MAX_PER_AXIS, MIN_PER_AXIS};
use nif_core::lipschitz::{domain_samples, halton};
use nif_core::weights::stored_bricks;
use nif_core::{LipschitzBricks, QueryScratch, Scene};
use rayon::prelude::*;
use rstar::RTree;
use rstar::primitives::GeomWithData;
use serde::Serialize;

use crate::preprocess::{CLOUD_NEIGHBOURS, Prepared, for_each_unique_edge};
use crate::{Dataset, Error, Result};

/// The factor on each brick's measured slope. The sampled network slope is a lower estimate:
/// sampling 8 times as many other points per brick ([`SAMPLES_PER_BRICK`] → 2048) raised the
/// sampled slope of the bricks inside the domain by up to 1.4× (tangle), 1.9× (disk_out_ref),
/// 1.8× (neghip) and 2.5× (hydrogen) at their 99th percentile, 3.4× at most (BENCHMARKS.md
/// "Local Lipschitz bounds (step 8, item 1)"): 2.5 covers the 99th percentile on every dataset
/// measured.
pub const SAFETY: f32 = 2.5;

/// The most bricks per axis `compress` stores by default (`--lipschitz-bricks`), before
/// [`default_per_axis`]'s byte cap: 32³ saved the most queries of the sizes measured (8³, 16³,
/// 32³; BENCHMARKS.md "Local Lipschitz bounds (step 8, item 1)").
pub const DEFAULT_PER_AXIS: u32 = 32;

/// The largest share of the value network's bytes the bricks may add by default: the queries
/// saved grow slowly with the bricks (hydrogen at γ 50: −13 % at 16³, −18 % at 32³, eight times
/// the bytes), so a file grows by at most half its network.
pub const DEFAULT_BYTES_SHARE: f64 = 0.5;

/// The smallest number of bricks per axis worth storing: fewer, and a brick is a third of the
/// domain and its reach the whole of it.
pub const FEWEST_PER_AXIS: u32 = 4;

/// Bricks chosen by default are stored only where [`query_ratio_proxy`] is below this, i.e.
/// where they promise to save at least 2 % of the inside queries. Measured (BENCHMARKS.md,
/// "Local Lipschitz bounds"): a proxy of 0.864 went with −11 % queries, 0.935 with −6 %, 0.954
/// with −3.3 %, 0.997 with −0.3 % and 1.000 (the demo, disk_out_ref, a turbulence-like grid)
/// with none; where the trained network is steeper than the data's L the bricks never lengthen
/// a step, and at 32³ they were up to 28 % of a file for nothing.
pub const KEEP_BELOW_PROXY: f64 = 0.98;

/// Points [`keep_if_useful`] scores the bricks at.
pub const PROXY_POINTS: usize = 20_000;

/// Whether the bricks of `scene` promise to save queries ([`query_ratio_proxy`] at
/// [`PROXY_POINTS`] points below [`KEEP_BELOW_PROXY`]); if not, they are taken out of the
/// scene. Returns the proxy (1 without bricks).
pub fn keep_if_useful(scene: &mut Scene) -> f64 {
    let proxy = query_ratio_proxy(scene, PROXY_POINTS);
    if proxy >= KEEP_BELOW_PROXY {
        scene.bricks = None;
    }
    proxy
}

/// Network samples per brick, where [`NETWORK_SAMPLES`] allows: where the safety factor was
/// measured.
pub const SAMPLES_PER_BRICK: usize = 256;

/// The most quasi-random points at which the network's slope is sampled over all the bricks
/// (6 value queries each): 32³ bricks get 64 points each, not [`SAMPLES_PER_BRICK`], so that a
/// large network is sampled in seconds, not minutes.
pub const NETWORK_SAMPLES: usize = 1 << 21;

/// The fewest network samples per brick.
pub const MIN_SAMPLES_PER_BRICK: usize = 8;

/// Central-difference step of the sampled gradients (normalised units).
const GRADIENT_STEP: f32 = 1e-3;

/// How [`measure`] measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrickOptions {
    /// Bricks per axis.
    pub per_axis: u32,
    /// Network samples per brick.
    pub samples: usize,
    /// The factor on each measured slope.
    pub safety: f32,
}

impl BrickOptions {
    /// `per_axis` bricks, [`SAMPLES_PER_BRICK`] each or fewer to stay within
    /// [`NETWORK_SAMPLES`], [`SAFETY`].
    pub fn new(per_axis: u32) -> Self {
        let bricks = (per_axis.max(1) as usize).pow(3);
        Self {
            per_axis,
            samples: (NETWORK_SAMPLES / bricks).clamp(MIN_SAMPLES_PER_BRICK, SAMPLES_PER_BRICK),
            safety: SAFETY,
        }
    }
}

/// What [`measure`] found, per brick (x fastest, as [`LipschitzBricks::bounds`]) and in total.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BrickReport {
    /// Bricks per axis.
    pub per_axis: u32,
    /// The data's largest slope in each brick (0 where no pair touches it).
    #[serde(skip)]
    pub data: Vec<f32>,
    /// The network's largest sampled slope in each brick.
    #[serde(skip)]
    pub network: Vec<f32>,
    /// Whether each brick lies wholly outside the domain.
    #[serde(skip)]
    pub outside_bricks: Vec<bool>,
    /// Bricks that no data pair touches.
    pub empty: usize,
    /// Bricks wholly outside the domain.
    pub outside: usize,
    /// Bricks where the network's sampled slope exceeds the data's.
    pub network_larger: usize,
    /// The largest stored bound, and the global L.
    pub max_bound: f32,
    /// The global L of the scene.
    pub global: f32,
    /// The median stored bound of the bricks inside the domain, over the global L.
    pub median_over_global: f32,
    /// Network queries spent sampling.
    pub queries: usize,
}

/// The bricks per axis `compress` stores by default for a value network of `value_bytes`: the
/// most of [`DEFAULT_PER_AXIS`], [`DEFAULT_PER_AXIS`]/2, … whose codes are at most
/// [`DEFAULT_BYTES_SHARE`] of the network, but never fewer than [`FEWEST_PER_AXIS`] (a demo
/// network of 2.5 KB gets 8³, hydrogen at γ 50 (20 KB) 16³, a 166 KB network 32³).
pub fn default_per_axis(value_bytes: usize) -> u32 {
    let mut n = DEFAULT_PER_AXIS;
    while n > FEWEST_PER_AXIS && (n as f64).powi(3) > DEFAULT_BYTES_SHARE * value_bytes as f64 {
        n /= 2;
    }
    n
}

/// Bricks per axis for `requested` (`--lipschitz-bricks`; `None`: [`default_per_axis`] of
/// `value_bytes`).
pub fn per_axis_for(requested: Option<u32>, value_bytes: usize) -> u32 {
    requested.unwrap_or_else(|| default_per_axis(value_bytes))
}

/// The value network's bytes in a file of `total` bytes that also holds `header` bytes of header
/// and the bricks, the network taking `share` of what is left (`--byte-ratio`), and the bricks
/// per axis to store beside it (0: none). By default the bricks follow the network's bytes
/// ([`default_per_axis`]), so the reserve is the most bricks whose network, sized from what
/// they leave, asks for at least as many; the file then stores exactly those. Reserving for the
/// whole file instead (16³, 4 kB, in a 10 kB file whose 5 kB network then got 8³) left a third
/// of the file unused.
pub fn value_budget(
    requested: Option<u32>,
    total: usize,
    header: usize,
    share: f64,
) -> (usize, u32) {
    let budget = |n: u32| {
        let reserve = match n {
            0 => 0,
            n => nif_core::weights::bricks_bytes(n),
        };
        (total.saturating_sub(header + reserve) as f64 * share) as usize
    };
    if let Some(n) = requested {
        return (budget(n), n);
    }
    let mut n = DEFAULT_PER_AXIS;
    while n > FEWEST_PER_AXIS && default_per_axis(budget(n)) < n {
        n /= 2;
    }
    (budget(n), n)
}

/// The brick coordinates `(i, j, k)` of a normalised point (clamped into the cube), as
/// [`LipschitzBricks::brick_of`] finds them.
fn cell_of(p: [f32; 3], n: u32) -> [usize; 3] {
    let nf = n as f32;
    p.map(|x| ((x + 1.0) * (0.5 * nf)).floor().clamp(0.0, nf - 1.0) as usize)
}

/// Raises the data slope of every brick in the box between the bricks of `a` and `b` to `slope`.
fn touch(data: &mut [f32], n: u32, a: [f32; 3], b: [f32; 3], slope: f32) {
    let (ca, cb) = (cell_of(a, n), cell_of(b, n));
    let n = n as usize;
    for k in ca[2].min(cb[2])..=ca[2].max(cb[2]) {
        for j in ca[1].min(cb[1])..=ca[1].max(cb[1]) {
            for i in ca[0].min(cb[0])..=ca[0].max(cb[0]) {
                let d = &mut data[i + n * (j + n * k)];
                *d = d.max(slope);
            }
        }
    }
}

/// The slope between samples `a` and `b` (normalised units); `None` for coincident points.
fn pair_slope(prep: &Prepared, a: usize, b: usize) -> Option<f32> {
    let (pa, pb) = (Vec3::from(prep.points[a]), Vec3::from(prep.points[b]));
    let len = pa.distance(pb);
    (len > 0.0).then(|| (prep.values[a] - prep.values[b]).abs() / len)
}

/// The data's largest slope per brick (module docs): the pairs of a complete grid (`ds.grid`
/// with no cells in `prep`), of `prep`'s cells, or of each point's nearest neighbours.
pub fn data_slopes(ds: &Dataset, prep: &Prepared, per_axis: u32) -> Vec<f32> {
    let n = per_axis;
    let mut data = vec![0.0f32; (n as usize).pow(3)];
    let mut visit = |a: usize, b: usize| {
        if let Some(s) = pair_slope(prep, a, b) {
            touch(&mut data, n, prep.points[a], prep.points[b], s);
        }
    };
    match (&prep.cells, &ds.grid) {
        (Some(cells), _) => {
            // In bounded-memory passes: the edges of a 10⁶-point tetrahedral mesh, listed at
            // once, would take 56 MB.
            for_each_unique_edge(cells, prep.points.len(), |a, b| {
                visit(a as usize, b as usize);
            });
        }
        (None, Some(g)) if prep.complete_grid => {
            let [nx, ny, nz] = g.dims;
            let stride = [1, nx, nx * ny];
            for (axis, &step) in stride.iter().enumerate() {
                if g.dims[axis] < 2 {
                    continue;
                }
                for k in 0..nz - usize::from(axis == 2) {
                    for j in 0..ny - usize::from(axis == 1) {
                        for i in 0..nx - usize::from(axis == 0) {
                            let p = i + nx * (j + ny * k);
                            visit(p, p + step);
                        }
                    }
                }
            }
        }
        _ => {
            let tree = RTree::bulk_load(
                prep.points
                    .iter()
                    .enumerate()
                    .map(|(i, &p)| GeomWithData::new(p, i))
                    .collect(),
            );
            for (i, p) in prep.points.iter().enumerate() {
                tree.nearest_neighbor_iter(*p)
                    .filter(|o| o.data != i && *o.geom() != *p)
                    .take(CLOUD_NEIGHBOURS)
                    .for_each(|o| visit(i, o.data));
            }
        }
    }
    data
}

/// Each brick's largest sampled network gradient norm and whether the brick lies wholly outside
/// the domain (module docs), with `samples` quasi-random points per brick.
pub fn network_slopes(scene: &Scene, per_axis: u32, samples: usize) -> Vec<(f32, bool)> {
    let n = per_axis as usize;
    let side = 2.0 / per_axis as f32;
    let half_diagonal = 0.5 * side * 3f32.sqrt();
    let kappa = scene.default_kappa();
    let h = GRADIENT_STEP;
    (0..n * n * n)
        .into_par_iter()
        .map_init(
            || (QueryScratch::new(scene), Vec::new(), Vec::new()),
            |(scratch, pts, out), b| {
                let lo = Vec3::new((b % n) as f32, ((b / n) % n) as f32, (b / (n * n)) as f32)
                    * side
                    - Vec3::ONE;
                // Wholly outside when each of its 2³ sub-cubes is farther from the domain than
                // the sub-cube's half diagonal: tighter than one test at the centre, which
                // keeps the bricks along a box domain's faces inside.
                let outside = (0..8).all(|c| {
                    let corner = Vec3::new((c & 1) as f32, ((c >> 1) & 1) as f32, (c >> 2) as f32);
                    let centre = lo + (corner + Vec3::splat(0.5)) * (0.5 * side);
                    kappa * scene.sdf_at(centre) > 0.5 * half_diagonal
                });
                pts.clear();
                for s in 0..samples {
                    let p = lo + (halton(s) + Vec3::ONE) * (0.5 * side);
                    for e in [Vec3::X, Vec3::Y, Vec3::Z] {
                        pts.push((p + e * h).to_array());
                        pts.push((p - e * h).to_array());
                    }
                }
                out.resize(pts.len(), 0.0);
                scene.values(pts, out, scratch);
                let slope = out
                    .chunks_exact(6)
                    .map(|v| Vec3::new(v[0] - v[1], v[2] - v[3], v[4] - v[5]).length() / (2.0 * h))
                    .filter(|g| g.is_finite())
                    .fold(0.0f32, f32::max);
                (slope, outside)
            },
        )
        .collect()
}

/// The bricks of `scene` (its value network trained on `prep`, the prepared `ds`), as the `.nif`
/// file will store them ([`stored_bricks`]: rounded up to their codes), and what was measured.
pub fn measure(
    ds: &Dataset,
    prep: &Prepared,
    scene: &Scene,
    opts: BrickOptions,
) -> Result<(LipschitzBricks, BrickReport)> {
    check_per_axis(opts.per_axis)?;
    measure_with(data_slopes(ds, prep, opts.per_axis), scene, opts)
}

/// Refuses a brick count no file can hold.
pub(crate) fn check_per_axis(n: u32) -> Result<()> {
    if !(MIN_PER_AXIS..=MAX_PER_AXIS).contains(&n) {
        return Err(Error::BadInput(format!(
            "--lipschitz-bricks {n}: bricks per axis must lie in {MIN_PER_AXIS}..={MAX_PER_AXIS} \
             (0 stores none)"
        )));
    }
    Ok(())
}

/// [`measure`] from the bricks' data side.
fn measure_with(
    data: Vec<f32>,
    scene: &Scene,
    opts: BrickOptions,
) -> Result<(LipschitzBricks, BrickReport)> {
    if !(opts.safety.is_finite() && opts.safety >= 1.0) {
        return Err(Error::BadInput(format!(
            "Lipschitz brick safety factor {} must be ≥ 1",
            opts.safety
        )));
    }
    let n = opts.per_axis;
    check_per_axis(n)?;
    let net = network_slopes(scene, n, opts.samples);
    let global = scene.lipschitz;
    let mut report = BrickReport {
        per_axis: n,
        global,
        queries: net.len() * opts.samples * 6,
        ..BrickReport::default()
    };
    let bounds: Vec<f32> = data
        .iter()
        .zip(&net)
        .map(|(&d, &(g, outside))| {
            let measured = if d > 0.0 || outside { d } else { global };
            report.empty += usize::from(d == 0.0);
            report.outside += usize::from(outside);
            report.network_larger += usize::from(g > d);
            opts.safety * measured.max(g)
        })
        .collect();
    let bricks = LipschitzBricks::new(n, bounds).map_err(|e| {
        Error::BadInput(format!(
            "the measured Lipschitz bricks are unusable (a non-finite slope?): {e}"
        ))
    })?;
    let bricks = stored_bricks(&bricks)
        .map_err(|e| Error::BadInput(format!("cannot store the Lipschitz bricks: {e}")))?;
    let mut inside: Vec<f32> = bricks
        .bounds()
        .iter()
        .zip(&net)
        .filter(|(_, (_, outside))| !outside)
        .map(|(b, _)| *b)
        .collect();
    inside.sort_unstable_by(f32::total_cmp);
    report.median_over_global = inside
        .get(inside.len() / 2)
        .map_or(0.0, |m| m / global.max(f32::MIN_POSITIVE));
    report.max_bound = bricks.max_bound();
    report.data = data;
    report.outside_bricks = net.iter().map(|(_, o)| *o).collect();
    report.network = net.into_iter().map(|(g, _)| g).collect();
    Ok((bricks, report))
}

/// The data side of `per_axis`³ bricks ([`data_slopes`]), or `None` for no bricks (0), measured
/// before the domain is built: the cells it reads are let go after the boundary.
pub fn data_side(ds: &Dataset, prep: &Prepared, per_axis: u32) -> Result<Option<Vec<f32>>> {
    if per_axis == 0 {
        return Ok(None);
    }
    check_per_axis(per_axis)?;
    Ok(Some(data_slopes(ds, prep, per_axis)))
}

/// Stores `per_axis`³ bricks in `scene`, from their data side ([`data_side`]) and the network
/// sampled now; `None` data: none, and `None`.
pub fn attach(
    scene: &mut Scene,
    per_axis: u32,
    data: Option<Vec<f32>>,
) -> Result<Option<BrickReport>> {
    let Some(data) = data else {
        scene.bricks = None;
        return Ok(None);
    };
    let (bricks, report) = measure_with(data, scene, BrickOptions::new(per_axis))?;
    scene.bricks = Some(bricks);
    Ok(Some(report))
}

/// A proxy of the queries the bricks save, before a renderer uses them: at `n` quasi-random
/// points of the unit ball inside the domain, the adaptive step without bricks
/// `max(δ, |r|/L)` and with them `max(δ, |r|/L, min(|r|/reach, side))` (r = f − iso); the
/// ratio `E[1/step with] / E[1/step without]` is roughly the ratio of marching queries of
/// inside samples (1 without bricks; lower is better).
pub fn query_ratio_proxy(scene: &Scene, n: usize) -> f64 {
    let Some(b) = &scene.bricks else {
        return 1.0;
    };
    let pts = domain_samples(scene, n);
    let mut scratch = QueryScratch::new(scene);
    let (mut sdf, mut val) = (vec![0.0; pts.len()], vec![0.0; pts.len()]);
    // `domain_samples` falls back to the whole ball when no point is inside: skip those.
    scene.sdfs(&pts, &mut sdf, &mut scratch);
    scene.values(&pts, &mut val, &mut scratch);
    let (delta, l, iso) = (scene.step_delta, scene.lipschitz, scene.iso_normalised());
    let (mut with, mut without) = (0.0f64, 0.0f64);
    for ((p, s), v) in pts.iter().zip(&sdf).zip(&val) {
        if *s > 0.0 {
            continue;
        }
        let r = (v - iso).abs();
        let global = delta.max(r / l);
        let local = global.max((r / b.reach_at(Vec3::from(*p))).min(b.side()));
        with += 1.0 / f64::from(local);
        without += 1.0 / f64::from(global);
    }
    if without > 0.0 { with / without } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compress::{CompressOptions, Quiet, compress_dataset, tangle_grid};
    use crate::preprocess::unique_edges;
    use crate::preprocess::{PrepareOptions, prepare};
    use nif_core::weights::NifFile;

    fn opts(bricks: Option<u32>) -> CompressOptions {
        CompressOptions {
            ratio: 20.0,
            steps: Some(400),
            threads: 1,
            fourier: Some(4),
            lipschitz_bricks: bricks,
            output: std::env::temp_dir().join("nif-bricks-test.nif"),
            ..CompressOptions::default()
        }
    }

    /// `--byte-ratio`'s budget: the file holds the header, the bricks it stores and the
    /// network's share; the network asks for at least those bricks, and one size up would leave
    /// a network that asks for fewer; a requested count is reserved as asked.
    #[test]
    fn a_byte_budget_leaves_room_for_exactly_the_bricks_it_stores() {
        use nif_core::weights::{HEADER_ESTIMATE, bricks_bytes};
        let h = HEADER_ESTIMATE;
        for total in [
            1_500, 2_600, 5_000, 10_486, 20_000, 45_000, 100_000, 10_000_000,
        ] {
            for share in [1.0, 0.25] {
                let (bytes, n) = value_budget(None, total, h, share);
                let file = h + bricks_bytes(n) + (bytes as f64 / share) as usize;
                assert!(
                    file <= total + 4,
                    "{total} {share}: {file} bytes ({n}³ bricks)"
                );
                assert!((FEWEST_PER_AXIS..=DEFAULT_PER_AXIS).contains(&n));
                assert!(
                    n == FEWEST_PER_AXIS || default_per_axis(bytes) >= n,
                    "{total}: {n}"
                );
                if n < DEFAULT_PER_AXIS {
                    let (up, _) = value_budget(Some(2 * n), total, h, share);
                    assert!(default_per_axis(up) < 2 * n, "{total} {share}: {n}");
                }
            }
        }
        // A 10 kB file (neghip at ×100): the old reserve of 16³ (4 kB) left the network 5.2 kB,
        // which then stored 8³; now the network gets what 8³ leaves.
        let (bytes, n) = value_budget(None, 10_486, h, 1.0);
        assert_eq!(n, 8);
        assert_eq!(bytes, 10_486 - h - bricks_bytes(8));
        assert_eq!(value_budget(Some(0), 10_486, h, 1.0), (10_486 - h, 0));
        assert_eq!(
            value_budget(Some(16), 10_486, h, 0.25).0,
            ((10_486 - h - bricks_bytes(16)) as f64 * 0.25) as usize
        );
    }

    /// Every brick a data pair's segment passes through: sampled densely along the segment.
    fn bricks_on_segment(a: [f32; 3], b: [f32; 3], n: u32) -> Vec<usize> {
        let nn = n as usize;
        let mut out: Vec<usize> = (0..=64)
            .map(|s| {
                let p = Vec3::from(a).lerp(Vec3::from(b), s as f32 / 64.0);
                let [i, j, k] = cell_of(p.to_array(), n);
                i + nn * (j + nn * k)
            })
            .collect();
        out.dedup();
        out
    }

    /// The stored bound of every brick a data pair passes through is at least the pair's slope,
    /// on a grid and on a mesh; and a compressed file carries the bricks and loads them back.
    #[test]
    fn stored_bounds_cover_the_data_and_load_back() {
        let grid = tangle_grid(12);
        let (file, summary) = compress_dataset(&grid, &opts(Some(6)), &mut Quiet).unwrap();
        let bricks = file.scene.bricks.clone().expect("bricks");
        assert_eq!(bricks.per_axis(), 6);
        let report = summary.lipschitz_bricks.expect("a report");
        assert_eq!(report.per_axis, 6);
        let prep = prepare(&grid, &PrepareOptions::default()).unwrap();
        let [nx, ny, _] = [12, 12, 12];
        let mut pairs = 0;
        for p in 0..prep.points.len() {
            for q in [p + 1, p + nx, p + nx * ny] {
                let neighbour = q < prep.points.len()
                    && (q != p + 1 || (p + 1) % nx != 0)
                    && (q != p + nx || (p / nx) % ny != ny - 1);
                if !neighbour {
                    continue;
                }
                let Some(s) = pair_slope(&prep, p, q) else {
                    continue;
                };
                for b in bricks_on_segment(prep.points[p], prep.points[q], 6) {
                    assert!(
                        bricks.bounds()[b] >= s,
                        "brick {b}: {} < {s}",
                        bricks.bounds()[b]
                    );
                }
                pairs += 1;
            }
        }
        assert_eq!(pairs, 3 * 11 * 12 * 12);
        // The global L is the largest pair slope; the bricks are tighter somewhere.
        assert!(bricks.max_bound() >= file.scene.lipschitz);
        let back =
            NifFile::from_bytes(&file.to_bytes().unwrap(), std::path::Path::new("<m>")).unwrap();
        assert_eq!(back.scene.bricks.as_ref(), Some(&bricks));

        // A mesh: the grid's cells as hexahedra of a jittered lattice.
        let mut mesh = tangle_grid(7);
        mesh.grid = None;
        for (i, p) in mesh.points.iter_mut().enumerate() {
            p[0] += 0.02 * ((i * 7919) % 13) as f32 / 13.0;
        }
        mesh.cells = Some(crate::preprocess::grid_hexahedra([7, 7, 7]));
        let prep = prepare(&mesh, &PrepareOptions::default()).unwrap();
        let data = data_slopes(&mesh, &prep, 5);
        for [a, b] in unique_edges(prep.cells.as_ref().unwrap()) {
            let (a, b) = (a as usize, b as usize);
            let s = pair_slope(&prep, a, b).unwrap();
            for k in bricks_on_segment(prep.points[a], prep.points[b], 5) {
                assert!(data[k] >= s, "mesh brick {k}: {} < {s}", data[k]);
            }
        }
    }

    /// A point cloud's pairs are each point's nearest neighbours, as for the global L.
    #[test]
    fn cloud_pairs_cover_their_bricks() {
        let mut ds = Dataset::default();
        for i in 0..400 {
            let p = halton(i) * 0.9;
            ds.points.push(p.to_array());
            ds.values.push((3.0 * p.x).sin() + p.y * p.z);
        }
        let prep = prepare(&ds, &PrepareOptions::default()).unwrap();
        assert!(prep.cells.is_none() && !prep.complete_grid);
        let data = data_slopes(&ds, &prep, 6);
        let mut global = 0.0f32;
        for (i, p) in prep.points.iter().enumerate() {
            let mut near: Vec<(f32, usize)> = (0..prep.points.len())
                .filter(|&j| j != i)
                .map(|j| (Vec3::from(*p).distance(Vec3::from(prep.points[j])), j))
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            for &(_, j) in &near[..CLOUD_NEIGHBOURS] {
                let s = pair_slope(&prep, i, j).unwrap();
                global = global.max(s);
                for b in bricks_on_segment(*p, prep.points[j], 6) {
                    assert!(data[b] >= s, "brick {b}: {} < {s}", data[b]);
                }
            }
        }
        // The same pairs as the global L (measured in world units there).
        let top = data.iter().copied().fold(0.0f32, f32::max);
        assert!((top - global).abs() <= 1e-4 * global, "{top} vs {global}");
        assert!(
            (top - prep.lipschitz).abs() <= 1e-3 * prep.lipschitz,
            "{top} vs {}",
            prep.lipschitz
        );
    }

    /// The bound is at least the safety factor times the network's slope sampled at the same
    /// points in every brick, and at least the slope sampled at 8 times as many other points
    /// (central differences at another step) in 99 % of the bricks inside the domain: the
    /// safety factor covers what sampling misses.
    #[test]
    fn stored_bounds_cover_the_network_sampled_densely() {
        let grid = tangle_grid(16);
        let (file, summary) = compress_dataset(&grid, &opts(Some(8)), &mut Quiet).unwrap();
        let bricks = file.scene.bricks.as_ref().unwrap();
        let report = summary.lipschitz_bricks.unwrap();
        let n = 8usize;
        let side = bricks.side();
        let mut scratch = QueryScratch::new(&file.scene);
        let samples = BrickOptions::new(8).samples;
        let slope = |b: usize, count: usize, offset: usize, h: f32, scratch: &mut QueryScratch| {
            let lo = Vec3::new((b % n) as f32, ((b / n) % n) as f32, (b / (n * n)) as f32) * side
                - Vec3::ONE;
            let mut pts = Vec::new();
            for s in 0..count {
                let p = lo + (halton(s + offset) + Vec3::ONE) * (0.5 * side);
                for e in [Vec3::X, Vec3::Y, Vec3::Z] {
                    pts.push((p + e * h).to_array());
                    pts.push((p - e * h).to_array());
                }
            }
            let mut out = vec![0.0; pts.len()];
            file.scene.values(&pts, &mut out, scratch);
            out.chunks_exact(6)
                .map(|v| Vec3::new(v[0] - v[1], v[2] - v[3], v[4] - v[5]).length() / (2.0 * h))
                .fold(0.0f32, f32::max)
        };
        let (mut inside, mut covered) = (0, 0);
        for b in 0..n * n * n {
            let bound = bricks.bounds()[b];
            let same = slope(b, samples, 0, GRADIENT_STEP, &mut scratch);
            assert!(
                bound >= SAFETY * same,
                "brick {b}: bound {bound} below {SAFETY} × {same}"
            );
            let brick_lo = Vec3::new((b % n) as f32, ((b / n) % n) as f32, (b / (n * n)) as f32);
            let centre = (brick_lo + Vec3::splat(0.5)) * side - Vec3::ONE;
            if file.scene.sdf_at(centre) > 0.0 && report.data[b] == 0.0 {
                continue;
            }
            inside += 1;
            let dense = slope(b, 8 * samples, 100_003, 3e-4, &mut scratch);
            covered += usize::from(bound >= dense);
        }
        assert!(inside > 0);
        assert!(
            covered as f64 >= 0.99 * inside as f64,
            "{covered} of {inside} bricks inside cover the dense sample"
        );
    }

    /// `--lipschitz-bricks 0` stores none; the default's size fits the byte cap, and is stored
    /// only where it promises to save queries (on this small tangle grid it does not: the note
    /// says so), while the same size asked for is stored anyway.
    #[test]
    fn zero_stores_no_bricks_and_the_default_fits_the_cap() {
        let grid = tangle_grid(10);
        let (file, summary) = compress_dataset(&grid, &opts(Some(0)), &mut Quiet).unwrap();
        assert_eq!(file.scene.bricks, None);
        assert_eq!(summary.lipschitz_bricks, None);
        let bytes = file.to_bytes().unwrap();
        let back = NifFile::from_bytes(&bytes, std::path::Path::new("<m>")).unwrap();
        assert_eq!(back.scene.bricks, None);
        let (default, summary) = compress_dataset(&grid, &opts(None), &mut Quiet).unwrap();
        let n = default_per_axis(summary.value_bytes);
        let (file, asked) = compress_dataset(&grid, &opts(Some(n)), &mut Quiet).unwrap();
        assert_eq!(file.scene.bricks.as_ref().unwrap().per_axis(), n);
        assert!(asked.lipschitz_bricks.is_some());
        let proxy = query_ratio_proxy(&file.scene, PROXY_POINTS);
        let kept = default.scene.bricks.is_some();
        assert_eq!(kept, proxy < KEEP_BELOW_PROXY, "proxy {proxy}");
        assert_eq!(kept, summary.lipschitz_bricks.is_some());
        let noted = summary
            .notes
            .iter()
            .any(|n| n.contains("bricks not stored"));
        assert_eq!(noted, !kept, "{:?}", summary.notes);
        assert!(
            !kept,
            "the tangle grid's bricks save nothing: proxy {proxy}"
        );
        assert!(n >= FEWEST_PER_AXIS);
        assert_eq!(default_per_axis(2500), 8);
        assert_eq!(default_per_axis(10_000), 16);
        assert_eq!(default_per_axis(166_000), 32);
        assert_eq!(default_per_axis(10_000_000), DEFAULT_PER_AXIS);
        assert_eq!(default_per_axis(100), FEWEST_PER_AXIS);
        assert!(
            measure(
                &grid,
                &prepare(&grid, &PrepareOptions::default()).unwrap(),
                &file.scene,
                BrickOptions::new(65)
            )
            .is_err()
        );
    }

    /// Bricks far below the global L lengthen the adaptive step and are kept; bricks above it
    /// never lengthen a step and are taken out.
    #[test]
    fn only_bricks_that_save_queries_are_kept() {
        let mut scene = nif_core::Scene::tangle();
        let l = scene.lipschitz;
        let n = 8u32;
        let with = |bound: f32| LipschitzBricks::new(n, vec![bound; (n * n * n) as usize]).unwrap();
        scene.bricks = Some(with(0.05 * l));
        let proxy = keep_if_useful(&mut scene);
        assert!(proxy < KEEP_BELOW_PROXY, "{proxy}");
        assert!(scene.bricks.is_some());
        scene.bricks = Some(with(10.0 * l));
        let proxy = keep_if_useful(&mut scene);
        assert_eq!(proxy, 1.0);
        assert_eq!(scene.bricks, None);
        assert_eq!(keep_if_useful(&mut scene), 1.0);
    }

    /// Bricks with no data inside the domain get the global L; bricks outside keep the
    /// network's slope.
    #[test]
    fn empty_bricks_get_the_global_bound_unless_outside() {
        // A grid in a sphere domain: the bricks between the box and the sphere hold no data.
        let grid = tangle_grid(10);
        let o = CompressOptions {
            domain: crate::compress::DomainChoice::Sphere,
            ..opts(Some(0))
        };
        let (file, _) = compress_dataset(&grid, &o, &mut Quiet).unwrap();
        assert!(query_ratio_proxy(&file.scene, 1000) == 1.0);
        let prep = prepare(&grid, &PrepareOptions::default()).unwrap();
        let (bricks, report) = measure(&grid, &prep, &file.scene, BrickOptions::new(16)).unwrap();
        assert!(
            report.outside > 0 && report.empty > report.outside,
            "{} outside, {} empty",
            report.outside,
            report.empty
        );
        let global = SAFETY * file.scene.lipschitz;
        // One code step of the file's encoding.
        let code = 2f32.powf(1.0 / 16.0) * 1.000_001;
        let mut outside = 0;
        for (i, b) in bricks.bounds().iter().enumerate() {
            assert!(*b >= SAFETY * report.network[i], "brick {i}");
            assert!(*b >= SAFETY * report.data[i], "brick {i}");
            if report.data[i] == 0.0 && !report.outside_bricks[i] {
                assert!(*b >= global, "empty brick {i} inside: {b} < {global}");
            }
            if report.outside_bricks[i] {
                // Not the global L: the network's own slope (and the data's, if any).
                let own = SAFETY * report.network[i].max(report.data[i]);
                assert!(*b <= own * code, "outside brick {i}: {b} above {own}");
                outside += 1;
            }
        }
        assert_eq!(outside, report.outside);
    }
}
