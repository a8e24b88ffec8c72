//! Stochastic depth ("drop path", Huang et al. 2016) on the residual branches of MPViT's
//! transformer blocks: during training each sample's branch is dropped with probability `prob`
//! and kept branches are scaled by `1 / (1 - prob)`; at inference it is the identity.

use burn::module::{Flag, Param};
use burn::prelude::*;
use burn::tensor::Distribution;

/// Per-sample stochastic depth. Holds no tensors (no state-dict keys).
///
/// Active only when its `training` flag is set **and** the input lives on an autodiff device, as
/// burn's `Dropout`: a forward on a plain device (evaluation, inference, parity tests) is exact.
#[derive(Module, Debug)]
pub struct DropPath {
    /// Probability of dropping a sample's residual branch.
    pub prob: f64,
    /// Whether to behave as during training (cleared by `valid()`/`freeze`).
    pub training: Param<Flag>,
}

impl DropPath {
    /// A drop path with drop probability `prob` in `[0, 1)`.
    ///
    /// # Panics
    /// If `prob` is not finite or outside `[0, 1)`.
    pub fn new(prob: f64) -> Self {
        assert!(
            prob.is_finite() && (0.0..1.0).contains(&prob),
            "drop-path probability must be in [0, 1), got {prob}"
        );
        Self {
            prob,
            training: Param::from_bool(true),
        }
    }

    /// # Shapes
    /// `[B, ...]` -> `[B, ...]` (one keep/drop decision per sample `b`).
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        if self.prob == 0.0 || !self.training.is_enabled() || !x.device().is_autodiff() {
            return x;
        }
        let keep = 1.0 - self.prob;
        let mut mask_shape = [1usize; D];
        mask_shape[0] = x.dims()[0];
        let mask = Tensor::<D>::random(mask_shape, Distribution::Bernoulli(keep), &x.device());
        x * mask.div_scalar(keep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples in the batch: enough that "all kept" or "all dropped" has probability 2^-63.
    const BATCH: usize = 64;

    #[test]
    fn drops_whole_samples_only_when_training_on_autodiff() {
        let x = |dev: &Device| Tensor::<3>::ones([BATCH, 3, 4], dev);
        let dp = DropPath::new(0.5);

        let plain = dp.forward(x(&Device::flex()));
        assert_eq!(plain.sum().into_scalar::<f32>(), (BATCH * 12) as f32);

        let ad = Device::flex().autodiff();
        let out: Vec<f32> = dp
            .forward(x(&ad))
            .to_data()
            .try_to_vec::<f32>()
            .expect("f32");
        let per_sample: Vec<f32> = out.chunks(12).map(|c| c.iter().sum()).collect();
        for (chunk, s) in out.chunks(12).zip(&per_sample) {
            // A sample is dropped (0) or kept and scaled by 1 / (1 - 0.5) = 2, as a whole.
            assert!(chunk.iter().all(|v| *v == chunk[0]) && (*s == 0.0 || *s == 24.0));
        }
        assert!(per_sample.contains(&0.0) && per_sample.contains(&24.0));

        let eval = dp.valid();
        let out = eval.forward(x(&ad));
        assert_eq!(out.sum().into_scalar::<f32>(), (BATCH * 12) as f32);
    }
}
