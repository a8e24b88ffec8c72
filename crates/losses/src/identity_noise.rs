//! The tie-breaking noise of auto-masking: every identity (unwarped source) loss gets
//! `1e-5 · N(0, 1)` added before the per-pixel minimum (Monodepth2 trainer), so a static pixel
//! whose identity loss equals a reprojection loss does not always pick the same candidate.
//!
//! Noise is drawn on the host from a small counter-free generator (SplitMix64 + Box–Muller) so the
//! same seed gives bit-identical noise on every backend and thread count, or is passed in
//! explicitly.

use burn::prelude::*;

use crate::error::{LossError, Result, check_shape};

/// Standard deviation of the identity-loss noise (Monodepth2's `torch.randn(...) * 0.00001`).
pub const IDENTITY_NOISE_STD: f64 = 1e-5;

/// Where the identity noise comes from.
#[derive(Clone, Debug)]
pub enum NoiseSource {
    /// No noise (ties go to the lowest candidate index).
    Off,
    /// `N(0, 1)` maps drawn on the host from `seed`, one per distinct noise map of the identity
    /// terms, in the order the maps were first pushed; reproducible across backends.
    Seeded {
        /// Seed of the generator; use a different one per step.
        seed: u64,
    },
    /// Explicit `N(0, 1)` draws `[B, M, H, W]`, channel `m` for the `m`-th identity term in push
    /// order (any sharing is already in the tensor); scaled by [`IDENTITY_NOISE_STD`] here.
    Explicit(Box<Tensor<4>>),
}

/// SplitMix64: a tiny, well-mixed 64-bit generator whose output is fixed by its definition.
#[derive(Clone, Debug)]
struct SplitMix64(u64);

impl SplitMix64 {
    /// The state's increment per draw.
    const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(Self::GAMMA);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `(0, 1]`, 53 random bits.
    fn next_open01(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Box–Muller pairs per parallel task: large enough that a task's start-up is noise.
const PAIRS_PER_TASK: usize = 1 << 14;

/// `len` standard-normal samples from `seed` (Box–Muller, both outputs used).
///
/// SplitMix64's state after `j` draws is `seed + j·γ`, so a task that starts at pair `p` starts
/// its own generator at draw `2p`: the tasks run in parallel (the loss otherwise waits on this
/// one thread for about 4 M samples per Monodepth2 step at 4x192x640) and the result has the
/// same bits as one sequential pass.
pub fn standard_normal(seed: u64, len: usize) -> Vec<f32> {
    use rayon::prelude::*;
    let mut out = vec![0.0f32; len.div_ceil(2) * 2];
    out.par_chunks_mut(2 * PAIRS_PER_TASK)
        .enumerate()
        .for_each(|(task, chunk)| {
            let first_draw = (2 * task * PAIRS_PER_TASK) as u64;
            let mut rng = SplitMix64(seed.wrapping_add(first_draw.wrapping_mul(SplitMix64::GAMMA)));
            for pair in chunk.chunks_exact_mut(2) {
                let r = (-2.0 * rng.next_open01().ln()).sqrt();
                let phi = std::f64::consts::TAU * rng.next_open01();
                pair[0] = (r * phi.cos()) as f32;
                pair[1] = (r * phi.sin()) as f32;
            }
        });
    out.truncate(len);
    out
}

/// The noise to add to each identity term: one `[B, 1, H, W]` map (already scaled by
/// [`IDENTITY_NOISE_STD`]) per entry of `groups` (the noise map of each identity term in push
/// order), or `None` when the noise is off.
pub(crate) fn identity_noise_maps(
    noise: &NoiseSource,
    groups: &[usize],
    shape: [usize; 4],
    device: &Device,
) -> Result<Option<Vec<Tensor<4>>>> {
    let [b, _, h, w] = shape;
    let m = groups.len();
    match noise {
        NoiseSource::Off => Ok(None),
        NoiseSource::Explicit(t) => {
            let notation = format!("[{b}, {m}, {h}, {w}] (one channel per identity term)");
            check_shape(
                "NoiseSource::Explicit",
                "noise",
                &t.dims(),
                &[Some(b), Some(m), Some(h), Some(w)],
                &notation,
            )?;
            let t = (**t).clone() * IDENTITY_NOISE_STD;
            Ok(Some((0..m).map(|i| t.clone().narrow(1, i, 1)).collect()))
        }
        NoiseSource::Seeded { seed } => {
            let n = b * h * w;
            // Draw index of every term: the first-seen order of its noise map, so independent
            // terms draw in push order and shared ones reuse one draw.
            let mut order: Vec<usize> = Vec::new();
            let slots: Vec<usize> = groups
                .iter()
                .map(|g| match order.iter().position(|o| o == g) {
                    Some(p) => p,
                    None => {
                        order.push(*g);
                        order.len() - 1
                    }
                })
                .collect();
            let maps = slots.iter().copied().max().map_or(0, |s| s + 1);
            if n == 0 {
                return Err(LossError::Empty {
                    op: "NoiseSource::Seeded",
                    what: "the candidate map",
                });
            }
            let draws = standard_normal(*seed, maps * n);
            let scaled: Vec<f32> = {
                use rayon::prelude::*;
                draws
                    .par_iter()
                    .map(|v| (*v as f64 * IDENTITY_NOISE_STD) as f32)
                    .collect()
            };
            let all = Tensor::<4>::from_data(TensorData::new(scaled, [maps, b, h, w]), device);
            Ok(Some(
                slots
                    .iter()
                    .map(|&s| all.clone().narrow(0, s, 1).reshape([b, 1, h, w]))
                    .collect(),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{SplitMix64, standard_normal};

    /// The definition: one generator, pairs in order.
    fn sequential(seed: u64, len: usize) -> Vec<f32> {
        let mut rng = SplitMix64(seed);
        let mut out = Vec::new();
        while out.len() < len {
            let r = (-2.0 * rng.next_open01().ln()).sqrt();
            let phi = std::f64::consts::TAU * rng.next_open01();
            out.push((r * phi.cos()) as f32);
            out.push((r * phi.sin()) as f32);
        }
        out.truncate(len);
        out
    }

    #[test]
    fn parallel_draws_have_the_bits_of_one_sequential_pass() {
        // Several tasks, an odd length, and a seed whose state wraps around.
        for (seed, len) in [(3u64, 100_001usize), (u64::MAX - 5, 70_000), (11, 1)] {
            assert_eq!(
                standard_normal(seed, len),
                sequential(seed, len),
                "seed {seed}"
            );
        }
    }

    #[test]
    fn standard_normal_is_reproducible_and_has_unit_moments() {
        let a = standard_normal(7, 20_001);
        assert_eq!(a, standard_normal(7, 20_001));
        assert_ne!(a[..8], standard_normal(8, 8)[..]);
        let n = a.len() as f64;
        let mean = a.iter().map(|v| *v as f64).sum::<f64>() / n;
        let var = a.iter().map(|v| (*v as f64 - mean).powi(2)).sum::<f64>() / n;
        // 20k samples: standard errors 0.007 (mean) and 0.01 (variance).
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
    }
}
