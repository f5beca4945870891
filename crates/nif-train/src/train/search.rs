//! Sizing a network by the quality it must reach: the smallest size whose full training is
//! predicted to meet a goal, found with short trials (`nif compress --psnr`, `--max-error`,
//! `--rel-error`, `--sdf-accuracy`).
//!
//! Scores are on a dB-like scale that grows with quality (PSNR; a peak-to-largest-error ratio;
//! `−10·log10(1 − accuracy)`), on which quality is close to linear in log(bytes), so the size
//! between two trials is interpolated there.
//!
//! A trial is a whole short run (its own cosine schedule over `T` steps), not a prefix of the full
//! run, so it underestimates the full run by a gap that grows with the steps left. The gap is
//! measured at the starting size from trials of `T`, `2T` and `4T` steps: the gains per doubling
//! of the steps, `d₁` then `d₂`, shrink by `ρ = d₂ / d₁` a doubling, and the `m = log2(F / 4T)`
//! doublings left to the full run's `F` steps add `d₂ (ρ + ρ² + … + ρ^m)` (half of `d₂ m` where the
//! trials are too noisy to show a decay). With the gap, `T`-step trials walk the size up or down by
//! factors of two until the predicted full score crosses the goal, and the size is interpolated
//! between the last two.

/// One trial's outcome: the bytes of the network it trained and its score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrialScore {
    /// Bytes of the network's tensors, as stored.
    pub bytes: usize,
    /// Its score (dB-like, higher is better).
    pub score: f64,
}

/// What the search decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizeChoice {
    /// The byte budget of the network to train fully.
    pub bytes: usize,
    /// The score its full training is predicted to reach.
    pub predicted: f64,
    /// The predicted gain of the full run over a `T`-step trial.
    pub gap: f64,
    /// The smallest size a trial predicted to meet the goal, where that is larger than `bytes`:
    /// the size to retrain at should the full run miss.
    pub larger: Option<usize>,
    /// The goal is out of reach of any size up to `max_bytes`: even at
    /// [`OPTIMISTIC_DB_PER_DOUBLING`] (or the walk's steepest slope, if steeper) from its best
    /// trial, the predicted score at `max_bytes` falls short. `predicted` is then that optimistic
    /// ceiling, and the walk stopped before trying the sizes between. (A walk that reaches
    /// `max_bytes` and misses returns it to be trained, as a goal just out of reach.)
    pub out_of_reach: bool,
}

/// What the search assumes a doubling of the bytes adds at most, dB, when it asks whether a goal
/// can be reached at all below its largest size: twice the 6 dB a doubling that the retries
/// assume (`nif_train::compress`), above every slope measured here (1–6 dB), so only a goal out
/// of reach by a wide margin (`--psnr 200`) stops the walk early.
pub const OPTIMISTIC_DB_PER_DOUBLING: f64 = 12.0;

/// Doublings of the size the search walks at most, each way.
const MAX_WALK: usize = 10;

/// Predicted score added past a trial of `4T` steps by the doublings left to `full` steps, from
/// the scores of trials of `T`, `2T` and `4T` steps.
pub fn extrapolated_gain(s: [f64; 3], t: usize, full: usize) -> f64 {
    let m = (full as f64 / (4 * t.max(1)) as f64).log2();
    if m <= 0.0 {
        return 0.0;
    }
    let (d1, d2) = (s[1] - s[0], s[2] - s[1]);
    if d2 <= 0.0 {
        return 0.0;
    }
    if d1 > d2 {
        let rho = d2 / d1;
        // d₂ Σ_{i=1..m} ρ^i, with m real.
        d2 * rho * (1.0 - rho.powf(m)) / (1.0 - rho)
    } else {
        0.5 * d2 * m
    }
}

/// The trial length for a full run of `full` steps: a sixteenth, at least `min_steps` (and no
/// more than the full run).
pub fn trial_steps(full: usize, min_steps: usize) -> usize {
    (full / 16).max(min_steps).min(full.max(1))
}

/// Finds the byte budget to train fully. `trial(bytes, steps)` trains the largest network that
/// fits `bytes` for `steps` steps and scores it (`None` when no network fits that few bytes);
/// the search starts at `start` bytes and never goes past `max_bytes`.
///
/// # Errors
/// Whatever a trial returns.
pub fn search_bytes<E>(
    goal: f64,
    start: usize,
    max_bytes: usize,
    full_steps: usize,
    min_trial_steps: usize,
    trial: &mut dyn FnMut(usize, usize) -> Result<Option<TrialScore>, E>,
) -> Result<SizeChoice, E> {
    let t = trial_steps(full_steps, min_trial_steps);
    let mut start = start.min(max_bytes).max(1);
    // The starting size must hold a network: grow it until one fits.
    let first = loop {
        if let Some(s) = trial(start, t)? {
            break s;
        }
        if start >= max_bytes {
            return Ok(SizeChoice {
                bytes: max_bytes,
                predicted: f64::NEG_INFINITY,
                gap: 0.0,
                larger: None,
                out_of_reach: false,
            });
        }
        start = (2 * start).min(max_bytes);
    };
    let gap = if 4 * t <= full_steps {
        let s2 = trial(start, 2 * t)?.map_or(first.score, |s| s.score);
        let s4 = trial(start, 4 * t)?.map_or(s2, |s| s.score);
        s4 - first.score + extrapolated_gain([first.score, s2, s4], t, full_steps)
    } else if 2 * t <= full_steps {
        let s2 = trial(start, 2 * t)?.map_or(first.score, |s| s.score);
        (s2 - first.score).max(0.0) * (full_steps as f64 / t as f64).log2()
    } else {
        0.0
    };
    let predicted = |s: &TrialScore| s.score + gap;
    // Walk by factors of two until the goal lies between two sizes.
    let mut lo: Option<TrialScore> = None;
    let mut hi: Option<TrialScore> = None;
    if predicted(&first) >= goal {
        hi = Some(first);
        let mut bytes = first.bytes;
        for _ in 0..MAX_WALK {
            bytes /= 2;
            match trial(bytes, t)? {
                Some(s) if s.bytes < hi.map_or(usize::MAX, |h| h.bytes) => {
                    if predicted(&s) >= goal {
                        hi = Some(s);
                    } else {
                        lo = Some(s);
                        break;
                    }
                }
                _ => break,
            }
        }
    } else {
        lo = Some(first);
        let mut bytes = first.bytes;
        // The steepest gain a doubling over the walk's trials, at least the optimistic bound.
        let mut slope = OPTIMISTIC_DB_PER_DOUBLING;
        let mut best = first;
        for _ in 0..MAX_WALK {
            if bytes >= max_bytes {
                break;
            }
            // Before a larger trial: could any size up to the largest meet the goal? (Once the
            // largest is tried, it is what the full run trains, as before.)
            let ceiling = predicted(&best)
                + slope
                    * (max_bytes as f64 / best.bytes.max(1) as f64)
                        .log2()
                        .max(0.0);
            if ceiling < goal {
                return Ok(SizeChoice {
                    bytes: max_bytes.max(best.bytes),
                    predicted: ceiling,
                    gap,
                    larger: None,
                    out_of_reach: true,
                });
            }
            bytes = (2 * bytes).min(max_bytes);
            match trial(bytes, t)? {
                Some(s) if predicted(&s) >= goal => {
                    hi = Some(s);
                    break;
                }
                Some(s) => {
                    let prev = lo.unwrap_or(first);
                    let doublings = (s.bytes as f64 / prev.bytes.max(1) as f64).log2();
                    if doublings > 0.0 {
                        slope = slope.max((s.score - prev.score) / doublings);
                    }
                    if s.score > best.score {
                        best = s;
                    }
                    lo = Some(s);
                }
                None => break,
            }
        }
    }
    Ok(match (lo, hi) {
        (Some(l), Some(h)) => {
            let (pl, ph) = (predicted(&l), predicted(&h));
            let f = if ph > pl {
                ((goal - pl) / (ph - pl)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let (bl, bh) = ((l.bytes as f64).ln(), (h.bytes as f64).ln());
            let bytes = (bl + f * (bh - bl)).exp().ceil() as usize;
            SizeChoice {
                bytes,
                predicted: goal,
                gap,
                larger: (h.bytes > bytes).then_some(h.bytes),
                out_of_reach: false,
            }
        }
        // Even the smallest network meets the goal.
        (None, Some(h)) => SizeChoice {
            bytes: h.bytes,
            predicted: predicted(&h),
            gap,
            larger: None,
            out_of_reach: false,
        },
        // Even the largest allowed misses it: the largest.
        (Some(l), None) => SizeChoice {
            bytes: max_bytes.max(l.bytes),
            predicted: predicted(&l),
            gap,
            larger: None,
            out_of_reach: false,
        },
        (None, None) => SizeChoice {
            bytes: first.bytes,
            predicted: predicted(&first),
            gap,
            larger: None,
            out_of_reach: false,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model of training: the score grows with log(bytes), and by less with every doubling
    /// of the steps (by 0.6 of the doubling before, as PSNR against steps on hydrogen: 55, 59,
    /// 61.4 dB at 10k, 20k, 40k steps).
    fn model(bytes: usize, steps: usize) -> f64 {
        let size = 6.0 * (bytes as f64 / 1000.0).log2();
        30.0 + size + fit(steps)
    }

    fn fit(steps: usize) -> f64 {
        20.0 - 12.0 * 0.6f64.powf((steps as f64 / 1000.0).log2())
    }

    #[test]
    fn the_search_lands_near_the_smallest_size_that_meets_the_goal() {
        let full = 40_000;
        for goal in [40.0, 50.0, 60.0] {
            let mut trials = 0;
            let mut trial = |bytes: usize, steps: usize| -> Result<Option<TrialScore>, ()> {
                trials += 1;
                Ok((bytes >= 100).then(|| TrialScore {
                    bytes,
                    score: model(bytes, steps),
                }))
            };
            let c = search_bytes(goal, 4000, 1 << 24, full, 1000, &mut trial).unwrap();
            // The smallest size whose full training meets the goal.
            let exact = 1000.0 * 2f64.powf((goal - 30.0 - fit(full)) / 6.0);
            let ratio = c.bytes as f64 / exact;
            assert!(
                (0.85..1.25).contains(&ratio),
                "goal {goal}: {} bytes against {exact:.0} ({trials} trials, gap {:.2})",
                c.bytes,
                c.gap
            );
            assert!(trials <= 10, "{trials} trials");
        }
    }

    #[test]
    fn the_gain_of_more_steps_is_extrapolated_from_three_trials() {
        // Gains of 4 then 2 dB a doubling: 1 + ½ + ¼ … of 2 dB more over two doublings.
        let g = extrapolated_gain([50.0, 54.0, 56.0], 1000, 16_000);
        assert!((g - 1.5).abs() < 1e-9, "{g}");
        assert_eq!(extrapolated_gain([50.0, 54.0, 53.0], 1000, 16_000), 0.0);
        assert_eq!(extrapolated_gain([50.0, 54.0, 56.0], 1000, 4000), 0.0);
    }

    /// Searches for `goal` between 4,000 and 64,000 bytes with full runs of 40,000 steps on the
    /// model; also returns the sizes the trials ran at.
    fn search_model(goal: f64) -> (SizeChoice, Vec<usize>) {
        let mut trials = Vec::new();
        let mut trial = |bytes: usize, steps: usize| -> Result<Option<TrialScore>, ()> {
            trials.push(bytes);
            Ok(Some(TrialScore {
                bytes,
                score: model(bytes, steps),
            }))
        };
        let c = search_bytes(goal, 4000, 64_000, 40_000, 1000, &mut trial).unwrap();
        (c, trials)
    }

    #[test]
    fn unreachable_goals_take_the_largest_size() {
        // Just out of reach: the model's full run at 64,000 bytes reaches 30 + 36 + 19.1 ≈ 85
        // dB, so 90 dB is walked to the largest size, which is trained (and misses).
        let (c, trials) = search_model(90.0);
        assert_eq!(c.bytes, 64_000);
        assert!(c.predicted < 90.0);
        assert!(!c.out_of_reach);
        assert_eq!(trials.iter().max(), Some(&64_000));
    }

    /// A goal out of reach by a wide margin stops the walk at once: no trial larger than the
    /// first, and the ceiling it reports is what the optimistic slope allows.
    #[test]
    fn a_goal_far_out_of_reach_stops_the_walk() {
        let (c, trials) = search_model(500.0);
        assert!(c.out_of_reach);
        assert_eq!(trials.iter().max(), Some(&4000), "{trials:?}");
        // The first trial's prediction plus 12 dB for each of the 4 doublings to 64,000 bytes.
        let first = model(4000, trial_steps(40_000, 1000)) + c.gap;
        assert!((c.predicted - (first + 48.0)).abs() < 1e-9, "{c:?}");
        // A goal within that ceiling is walked to.
        let (c, _) = search_model(80.0);
        assert!(!c.out_of_reach, "{c:?}");
    }
}
