//! Local Lipschitz bounds (step 8): a coarse grid of bricks over the bounding cube [−1, 1]³ of
//! normalised space, each holding a bound on the slope of the normalised value field inside it.
//!
//! One global L is the largest slope anywhere, so on rough data the adaptive step
//! `max(δ, |r|/L)` is δ almost everywhere. A brick's own bound is usually far smaller. A step is
//! safe when its bound holds on the whole segment it skips, so the march does not use a brick's
//! own bound but its *reach* ([`LipschitzBricks::reach_at`]): the largest bound of the 3×3×3
//! bricks around the point's brick, with the step capped at one brick side
//! ([`LipschitzBricks::side`]). A segment that starts in brick b and is at most one side long
//! stays inside b's neighbourhood (it moves at most one side along each axis), so
//! `min(|r| / reach, side)` never steps over a crossing that the bounds are true for.
//!
//! The bounds come from `compress` (measured on the data and checked on the trained network by
//! sampling, the larger times a safety factor) and travel in the `.nif` file's optional
//! `lipschitz_bricks` section; a scene without them marches with the global L as before.

use glam::Vec3;

use crate::{Error, Result};

/// The fewest bricks per axis a grid may have.
pub const MIN_PER_AXIS: u32 = 1;

/// The most bricks per axis a grid may have (64³ = 262 144 bounds).
pub const MAX_PER_AXIS: u32 = 64;

/// Per-brick slope bounds of a scene's normalised value field over [−1, 1]³.
#[derive(Clone, Debug, PartialEq)]
pub struct LipschitzBricks {
    per_axis: u32,
    /// `per_axis³` bounds, x fastest, then y, then z.
    bounds: Vec<f32>,
    /// Each brick's reach: the largest bound of the 3×3×3 bricks around it (clamped at the
    /// cube's faces), in the same order.
    reach: Vec<f32>,
}

impl LipschitzBricks {
    /// Bricks `per_axis` to a side with their `bounds` (`per_axis³` of them, x fastest, then y,
    /// then z; brick `(i, j, k)` covers `[−1 + i·h, −1 + (i+1)·h]` along x and so on, with
    /// `h = 2 / per_axis`). Every bound must be finite and ≥ 0.
    pub fn new(per_axis: u32, bounds: Vec<f32>) -> Result<Self> {
        if !(MIN_PER_AXIS..=MAX_PER_AXIS).contains(&per_axis) {
            return Err(Error::InvalidScene(format!(
                "{per_axis} Lipschitz bricks per axis: must lie in {MIN_PER_AXIS}..={MAX_PER_AXIS}"
            )));
        }
        let n = per_axis as usize;
        if bounds.len() != n * n * n {
            return Err(Error::InvalidScene(format!(
                "{} Lipschitz brick bounds for {per_axis}³ = {} bricks",
                bounds.len(),
                n * n * n
            )));
        }
        if let Some((i, b)) = bounds
            .iter()
            .enumerate()
            .find(|(_, b)| !(b.is_finite() && **b >= 0.0))
        {
            return Err(Error::InvalidScene(format!(
                "Lipschitz brick {i} has bound {b}: every bound must be finite and ≥ 0"
            )));
        }
        let reach = Self::neighbourhood_max(per_axis, &bounds);
        Ok(Self {
            per_axis,
            bounds,
            reach,
        })
    }

    /// Bricks per axis.
    pub fn per_axis(&self) -> u32 {
        self.per_axis
    }

    /// Every brick's own bound, x fastest, then y, then z.
    pub fn bounds(&self) -> &[f32] {
        &self.bounds
    }

    /// Every brick's reach (the largest bound of its 3×3×3 neighbourhood), in the same order:
    /// what a backend looks up.
    pub fn reach(&self) -> &[f32] {
        &self.reach
    }

    /// The side of one brick, normalised units: the longest step a reach is good for.
    pub fn side(&self) -> f32 {
        2.0 / self.per_axis as f32
    }

    /// The largest bound of any brick.
    pub fn max_bound(&self) -> f32 {
        self.bounds.iter().copied().fold(0.0, f32::max)
    }

    /// The index of the brick holding `p` (points outside the cube count as in the nearest
    /// brick): `i + n·(j + n·k)` with `i = clamp(⌊(p.x + 1)·n / 2⌋, 0, n − 1)` and so on.
    #[inline]
    pub fn brick_of(&self, p: Vec3) -> usize {
        let n = self.per_axis as f32;
        // Truncation is the floor here: the clamp leaves only [0, n − 1] (and NaN, which is 0
        // either way). Neither a libm `floor` nor a float-to-u64 conversion, both slow on the
        // baseline x86-64 target, and this runs once per value query on the CPU backend.
        let cell = |x: f32| ((x + 1.0) * (0.5 * n)).clamp(0.0, n - 1.0) as u32 as usize;
        let n = self.per_axis as usize;
        cell(p.x) + n * (cell(p.y) + n * cell(p.z))
    }

    /// The reach at `p`: a slope bound that holds within one [`Self::side`] of `p`.
    #[inline]
    pub fn reach_at(&self, p: Vec3) -> f32 {
        self.reach[self.brick_of(p)]
    }

    /// The largest of `bounds` over each brick's 3×3×3 neighbourhood, clamped at the faces.
    fn neighbourhood_max(per_axis: u32, bounds: &[f32]) -> Vec<f32> {
        let n = per_axis as usize;
        let at = |i: usize, j: usize, k: usize| i + n * (j + n * k);
        // Separable: the maximum along x, then along y, then along z.
        let mut a = bounds.to_vec();
        for axis in 0..3 {
            let src = a.clone();
            for k in 0..n {
                for j in 0..n {
                    for i in 0..n {
                        let c = [i, j, k];
                        let lo = c[axis].saturating_sub(1);
                        let hi = (c[axis] + 1).min(n - 1);
                        let mut m = 0.0f32;
                        for x in lo..=hi {
                            let mut q = c;
                            q[axis] = x;
                            m = m.max(src[at(q[0], q[1], q[2])]);
                        }
                        a[at(i, j, k)] = m;
                    }
                }
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_grids_are_refused() {
        assert!(LipschitzBricks::new(0, vec![]).is_err());
        assert!(LipschitzBricks::new(MAX_PER_AXIS + 1, vec![]).is_err());
        assert!(LipschitzBricks::new(2, vec![1.0; 7]).is_err());
        let mut b = vec![1.0; 8];
        b[3] = f32::NAN;
        assert!(LipschitzBricks::new(2, b.clone()).is_err());
        b[3] = -1.0;
        assert!(LipschitzBricks::new(2, b).is_err());
        assert!(LipschitzBricks::new(2, vec![0.0; 8]).is_ok());
    }

    #[test]
    fn points_find_their_brick_and_outside_points_the_nearest() {
        let b = LipschitzBricks::new(4, (0..64).map(|i| i as f32).collect()).unwrap();
        assert_eq!(b.side(), 0.5);
        assert_eq!(b.brick_of(Vec3::splat(-1.0)), 0);
        assert_eq!(b.brick_of(Vec3::splat(1.0)), 63);
        assert_eq!(b.brick_of(Vec3::splat(7.0)), 63);
        assert_eq!(b.brick_of(Vec3::new(-0.49, -1.0, -1.0)), 1);
        assert_eq!(b.brick_of(Vec3::new(-1.0, 0.01, -1.0)), 4 * 2);
        assert_eq!(b.brick_of(Vec3::new(-1.0, -1.0, 0.6)), 16 * 3);
        assert_eq!(b.max_bound(), 63.0);
    }

    /// The truncating cell index is the documented floor, clamped, on both sides of every face
    /// and outside the cube (where a bare truncation would take −1.5 to −1, not −2).
    #[test]
    fn brick_index_is_the_clamped_floor() {
        for n in [1u32, 3, 8, 16] {
            let b = LipschitzBricks::new(n, vec![0.0; (n * n * n) as usize]).unwrap();
            let floor = |x: f32| {
                let m = n as f32;
                ((x + 1.0) * (0.5 * m)).floor().clamp(0.0, m - 1.0) as usize
            };
            for i in -2_000..=2_000 {
                let x = i as f32 * 1.5e-3;
                for x in [x, f32::from_bits(x.to_bits() + 1), -x - 1.0] {
                    let p = Vec3::new(x, -x, 0.5 * x);
                    let want = floor(p.x) + n as usize * (floor(p.y) + n as usize * floor(p.z));
                    assert_eq!(b.brick_of(p), want, "n {n}, p {p}");
                }
            }
            assert_eq!(b.brick_of(Vec3::NAN), 0);
        }
    }

    /// The reach is the brute-force neighbourhood maximum, and one side from any point stays
    /// within it.
    #[test]
    fn the_reach_covers_one_side_around_every_point() {
        let n = 5usize;
        // A pseudo-random field of bounds.
        let bounds: Vec<f32> = (0..n * n * n)
            .map(|i| ((i * 2_654_435_761) % 1000) as f32 / 10.0)
            .collect();
        let b = LipschitzBricks::new(n as u32, bounds.clone()).unwrap();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let mut want = 0.0f32;
                    for z in k.saturating_sub(1)..=(k + 1).min(n - 1) {
                        for y in j.saturating_sub(1)..=(j + 1).min(n - 1) {
                            for x in i.saturating_sub(1)..=(i + 1).min(n - 1) {
                                want = want.max(bounds[x + n * (y + n * z)]);
                            }
                        }
                    }
                    assert_eq!(b.reach()[i + n * (j + n * k)], want, "brick {i} {j} {k}");
                }
            }
        }
        for s in 0..2000 {
            let p = crate::lipschitz::halton(s);
            let q = crate::lipschitz::halton(s + 7919);
            let q = p + (q - p).normalize_or_zero() * b.side();
            assert!(b.bounds()[b.brick_of(q)] <= b.reach_at(p), "{p} → {q}");
        }
    }
}
