//! Per-sample source-frame selection (paper Eq. "warmupeq"; the released code's rule, docs/reference.md §1.3 and
//! docs/decisions.md D2).
//!
//! For a target with per-frame baseline `b`, at threshold τ and stage maximum offset `K`:
//! 1. `k` = the largest monocular offset `1 ≤ k ≤ K` with `k·b ≤ τ` (0 when none fits);
//! 2. the **random cap** (a switch, on by default): with probability 0.3 draw `m ~ U{1..6}` and cap
//!    `k ≤ 7 − m` (undocumented in the paper; mono_dataset.py:99-102);
//! 3. the **sequence-end cap**: `k ≤ min(frames existing after, frames existing before)`;
//! 4. stereo is the fallback when `k = 0` and is added to the sources whenever `k ≤ 2`.
//!
//! The code never compares `k·b` with the stereo baseline 0.1 (unlike the paper's argmax with
//! `G(t, s) = 0.1`); D2 follows the code. Random draws come from the generator passed in:
//! per sample, one `random_bool(p)` and, when it hits, one `random_range(1..=6)`, only while the random
//! cap is enabled; nothing else is drawn, so a seeded generator gives the same selection every time.
//!
//! Mono-only data (no stereo pair) is a BaseBoost extension: where the rule says "stereo only" it falls
//! back to `k = 1` when the sequence has room, and is an error otherwise.

use rand::{Rng, RngExt};

use crate::error::{CurriculumError, Result};

/// Probability of the random cap (mono_dataset.py:99).
pub const RANDOM_CAP_PROBABILITY: f64 = 0.3;
/// The random cap is `RANDOM_CAP_BASE − m`, `m ~ U{1..RANDOM_CAP_MAX_DRAW}`.
pub const RANDOM_CAP_BASE: usize = 7;
/// Largest draw `m` of the random cap.
pub const RANDOM_CAP_MAX_DRAW: usize = 6;
/// Stereo is added to the sources when the selected `k` is at most this.
pub const STEREO_MAX_K: usize = 2;

/// How many consecutive frames of the same drive and side exist around the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SequenceRoom {
    /// Consecutive frames before the target (`t−1, t−2, …` all present).
    pub backward: usize,
    /// Consecutive frames after the target.
    pub forward: usize,
}

impl SequenceRoom {
    /// Room enough for any offset (frames on both sides well beyond 7).
    pub const UNLIMITED: SequenceRoom = SequenceRoom {
        backward: usize::MAX,
        forward: usize::MAX,
    };

    /// The largest symmetric offset `±k` whose frames all exist.
    pub fn symmetric(&self) -> usize {
        self.backward.min(self.forward)
    }

    /// Whether frame `t + offset` (and every frame between it and the target) exists.
    pub fn contains(&self, offset: i32) -> bool {
        let d = offset.unsigned_abs() as usize;
        if offset >= 0 {
            d <= self.forward
        } else {
            d <= self.backward
        }
    }
}

/// The parameters of one epoch's selection rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectionRule {
    /// Threshold τ on `k·b`.
    pub tau: f64,
    /// The stage's largest monocular offset.
    pub max_offset: usize,
    /// Probability of the random cap; `None` disables it.
    pub random_cap: Option<f64>,
}

/// The selected source frames of one target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Selection {
    /// Selected monocular offset `k` (0: stereo only).
    pub k: usize,
    /// Whether the stereo image is loaded (`k ≤ 2` and available). The source set decides whether it
    /// is used: with tri-minimization for `k ≤ 2`, without it only for `k = 0`.
    pub stereo: bool,
}

/// The uncapped rule: the largest `k ∈ 1..=max_offset` with `k·b ≤ τ`, 0 when none fits
/// (the code's `|i|*b <= tau` in f64).
pub fn largest_offset(baseline: f64, tau: f64, max_offset: usize) -> usize {
    (1..=max_offset)
        .rev()
        .find(|&k| k as f64 * baseline <= tau)
        .unwrap_or(0)
}

/// Draws the random cap: `Some(7 − m)`, `m ~ U{1..6}`, with probability `p`, else `None`.
///
/// # Panics
/// If `p` is outside `[0, 1]` (the config validates it).
pub fn draw_random_cap<R: Rng + ?Sized>(rng: &mut R, p: f64) -> Option<usize> {
    if rng.random_bool(p) {
        Some(RANDOM_CAP_BASE - rng.random_range(1..=RANDOM_CAP_MAX_DRAW))
    } else {
        None
    }
}

/// Selects the sources of one target (see the module doc for the rule and the draw order).
pub fn select_sources<R: Rng + ?Sized>(
    rule: &SelectionRule,
    baseline: f64,
    room: SequenceRoom,
    stereo_available: bool,
    rng: &mut R,
) -> Result<Selection> {
    if !(baseline.is_finite() && baseline >= 0.0) {
        return Err(CurriculumError::InvalidBaseline(baseline));
    }
    let random_cap = rule.random_cap.and_then(|p| draw_random_cap(rng, p));
    let mut k = largest_offset(baseline, rule.tau, rule.max_offset);
    if let Some(cap) = random_cap {
        k = k.min(cap);
    }
    k = k.min(room.symmetric());
    if k == 0 && !stereo_available {
        if room.symmetric() >= 1 {
            k = 1;
        } else {
            return Err(CurriculumError::NoSourceFrames {
                backward: room.backward,
                forward: room.forward,
            });
        }
    }
    Ok(Selection {
        k,
        stereo: stereo_available && k <= STEREO_MAX_K,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stages::{Stage, tau};
    use rand::SeedableRng;
    use rand::rngs::Xoshiro256PlusPlus;

    fn rule(epoch: usize, random_cap: bool) -> SelectionRule {
        let p = epoch as f64;
        SelectionRule {
            tau: tau(p),
            max_offset: Stage::of_paper_epoch(p).max_offset(true),
            random_cap: random_cap.then_some(RANDOM_CAP_PROBABILITY),
        }
    }

    #[test]
    fn largest_offset_examples() {
        // Median b = 0.167: ep0 τ .10 → none; ep5 τ .30 → 1; ep9 τ .46 → 2 (max 2);
        // ep10 τ .60 → 3; ep19 τ 1.95 → 7 (max 7).
        assert_eq!(largest_offset(0.167, tau(0.0), 2), 0);
        assert_eq!(largest_offset(0.167, tau(5.0), 2), 1);
        assert_eq!(largest_offset(0.167, tau(9.0), 2), 2);
        assert_eq!(largest_offset(0.167, tau(10.0), 7), 3);
        assert_eq!(largest_offset(0.167, tau(19.0), 7), 7);
        // Boundary is inclusive: 2·0.05 ≤ 0.1.
        assert_eq!(largest_offset(0.05, 0.1, 7), 2);
        assert_eq!(largest_offset(0.0, 0.1, 5), 5);
    }

    #[test]
    fn stereo_fallback_and_stereo_added_for_small_k() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let r = rule(0, false);
        let s = select_sources(&r, 0.3, SequenceRoom::UNLIMITED, true, &mut rng).unwrap();
        assert_eq!(s, Selection { k: 0, stereo: true });
        let s = select_sources(&r, 0.04, SequenceRoom::UNLIMITED, true, &mut rng).unwrap();
        assert_eq!(s, Selection { k: 2, stereo: true });
        let s = select_sources(
            &rule(19, false),
            0.2,
            SequenceRoom::UNLIMITED,
            true,
            &mut rng,
        )
        .unwrap();
        assert_eq!(
            s,
            Selection {
                k: 7,
                stereo: false
            }
        );
        let s = select_sources(
            &rule(10, false),
            0.19,
            SequenceRoom::UNLIMITED,
            true,
            &mut rng,
        )
        .unwrap();
        assert_eq!(
            s,
            Selection {
                k: 3,
                stereo: false
            }
        );
        // Boundaries follow f64 exactly as the Python code: 3·0.2 = 0.6000000000000001 > τ(10) = 0.6.
        let s = select_sources(
            &rule(10, false),
            0.2,
            SequenceRoom::UNLIMITED,
            true,
            &mut rng,
        )
        .unwrap();
        assert_eq!((3.0 * 0.2 > tau(10.0), s.k), (true, 2));
    }

    #[test]
    fn sequence_end_caps_k_on_both_sides() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let r = rule(19, false);
        let room = SequenceRoom {
            backward: 2,
            forward: 40,
        };
        let s = select_sources(&r, 0.1, room, true, &mut rng).unwrap();
        assert_eq!(s, Selection { k: 2, stereo: true });
        // First frame of a drive: nothing before, stereo only.
        let first = SequenceRoom {
            backward: 0,
            forward: 40,
        };
        assert_eq!(
            select_sources(&r, 0.1, first, true, &mut rng).unwrap(),
            Selection { k: 0, stereo: true }
        );
        assert!(matches!(
            select_sources(&r, 0.1, first, false, &mut rng),
            Err(CurriculumError::NoSourceFrames {
                backward: 0,
                forward: 40
            })
        ));
    }

    #[test]
    fn mono_only_falls_back_to_nearest_frames() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let s = select_sources(
            &rule(0, false),
            0.3,
            SequenceRoom::UNLIMITED,
            false,
            &mut rng,
        )
        .unwrap();
        assert_eq!(
            s,
            Selection {
                k: 1,
                stereo: false
            }
        );
        assert!(matches!(
            select_sources(
                &rule(0, false),
                f64::NAN,
                SequenceRoom::UNLIMITED,
                true,
                &mut rng
            ),
            Err(CurriculumError::InvalidBaseline(_))
        ));
    }

    #[test]
    fn random_cap_distribution_and_determinism() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let n = 60_000;
        let mut hist = [0usize; 8];
        for _ in 0..n {
            match draw_random_cap(&mut rng, RANDOM_CAP_PROBABILITY) {
                Some(c) => hist[c] += 1,
                None => hist[0] += 1,
            }
        }
        // 70 % uncapped, caps 1..6 with 5 % each (binomial σ ≈ 0.2 % at n = 60k; tolerance 0.8 %).
        assert!((hist[0] as f64 / n as f64 - 0.7).abs() < 0.008, "{hist:?}");
        for c in &hist[1..=6] {
            assert!((*c as f64 / n as f64 - 0.05).abs() < 0.008, "{hist:?}");
        }
        assert_eq!(hist[7], 0);
        let run = |seed| {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            (0..200)
                .map(|i| {
                    select_sources(
                        &rule(15, true),
                        0.05 + 0.002 * i as f64,
                        SequenceRoom::UNLIMITED,
                        true,
                        &mut rng,
                    )
                    .unwrap()
                    .k
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }

    /// Baselines on a stratified grid through the piecewise-linear inverse CDF of the quantiles of the
    /// official eigen_zhou baseline file (docs/reference.md §1.3).
    fn reference_baselines(n: usize) -> Vec<f64> {
        const Q: [f64; 7] = [0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0];
        const V: [f64; 7] = [0.0013, 0.057, 0.122, 0.167, 0.216, 0.310, 0.480];
        (0..n)
            .map(|i| {
                let u = (i as f64 + 0.5) / n as f64;
                let j = Q.windows(2).position(|w| u <= w[1]).unwrap();
                V[j] + (V[j + 1] - V[j]) * (u - Q[j]) / (Q[j + 1] - Q[j])
            })
            .collect()
    }

    #[test]
    fn selected_k_distribution_of_reference_1_3() {
        // (epoch, [(k, share)]) as printed in docs/reference.md §1.3 (incl. random cap, ignoring sequence ends).
        let table: [(usize, &[(usize, f64)]); 7] = [
            (0, &[(0, 0.834), (1, 0.128), (2, 0.037)]),
            (5, &[(0, 0.062), (1, 0.573), (2, 0.366)]),
            (9, &[(1, 0.234), (2, 0.766)]),
            (
                10,
                &[
                    (1, 0.108),
                    (2, 0.287),
                    (3, 0.277),
                    (4, 0.135),
                    (5, 0.068),
                    (6, 0.040),
                    (7, 0.084),
                ],
            ),
            (12, &[(3, 0.176), (4, 0.207), (5, 0.173), (7, 0.194)]),
            (15, &[(5, 0.139), (6, 0.142), (7, 0.448)]),
            (19, &[(1, 0.05), (2, 0.05), (3, 0.05), (7, 0.644)]),
        ];
        // The quantile-interpolated distribution differs from the real file by up to ≈ 3 points
        // (computed offline with numpy: worst ep5 k1 .543 vs .573); the seeded random cap adds
        // σ ≈ 0.1 point at n = 200k. Tolerance: 3.5 percentage points absolute.
        const TOLERANCE: f64 = 0.035;
        let baselines = reference_baselines(200_000);
        for (epoch, expected) in table {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(42 + epoch as u64);
            let mut hist = [0usize; 8];
            for &b in &baselines {
                let s = select_sources(
                    &rule(epoch, true),
                    b,
                    SequenceRoom::UNLIMITED,
                    true,
                    &mut rng,
                )
                .unwrap();
                assert_eq!(s.stereo, s.k <= 2);
                hist[s.k] += 1;
            }
            for &(k, share) in expected {
                let got = hist[k] as f64 / baselines.len() as f64;
                assert!(
                    (got - share).abs() <= TOLERANCE,
                    "epoch {epoch} k {k}: got {got:.3}, reference {share:.3}"
                );
            }
            // No k beyond the stage's maximum.
            let max = Stage::of_paper_epoch(epoch as f64).max_offset(true);
            assert!(
                hist[max + 1..].iter().all(|&c| c == 0),
                "epoch {epoch}: {hist:?}"
            );
        }
    }
}
