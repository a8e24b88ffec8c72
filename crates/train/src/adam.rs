//! The optimiser: Adam, or AdamW with decoupled weight decay, as PyTorch defines them, with
//! PyTorch's ε = 1e-8 by default (burn's `AdamConfig` defaults to 1e-5, which damps the
//! updates of parameters whose gradients are small: every reference implementation uses 1e-8).
//!
//! Each parameter takes one fused pass ([`kernels::adam_step`]). The state is burn's
//! [`AdamState`], so checkpoints keep burn's record layout.

use burn::optim::{AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::prelude::*;
use kernels::AdamHyper;

/// β₁ of PyTorch's (and every reference's) Adam.
pub const BETA_1: f64 = 0.9;
/// β₂ of PyTorch's Adam.
pub const BETA_2: f64 = 0.999;
/// PyTorch's default ε.
pub const PYTORCH_EPSILON: f64 = 1e-8;

/// Adam (`weight_decay = 0`) or AdamW.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adam {
    /// ε.
    pub epsilon: f64,
    /// Decoupled weight decay (AdamW).
    pub weight_decay: f64,
}

impl Adam {
    /// The module optimiser burn's training loop steps.
    pub fn init(self) -> ModuleOptimizer {
        ModuleOptimizer::from(self)
    }
}

impl Optimizer for Adam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let (time, m, v) = match state {
            Some(s) => (s.momentum.time, s.momentum.moment_1, s.momentum.moment_2),
            None => (0, tensor.zeros_like(), tensor.zeros_like()),
        };
        let time = time + 1;
        let hyper = AdamHyper {
            lr,
            beta_1: BETA_1,
            beta_2: BETA_2,
            epsilon: self.epsilon,
            weight_decay: self.weight_decay,
            time: u32::try_from(time).unwrap_or(u32::MAX),
        };
        let (p, m, v) = kernels::adam_step(tensor, grad, m, v, &hyper);
        let state = AdamState::new(AdaptiveMomentumState::new(time, m, v));
        (p, Some(state))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Param;
    use burn::nn::{Linear, LinearConfig};
    use burn::optim::GradientsParams;

    /// One textbook Adam step from zero moments: `p − lr·ĝ/(|ĝ| + ε)` with `ĝ = g` (the bias
    /// corrections cancel on the first step).
    fn first_step(p: f32, g: f32, lr: f64, eps: f64) -> f32 {
        (f64::from(p) - lr * f64::from(g) / (f64::from(g).abs() + eps)) as f32
    }

    #[test]
    fn the_built_optimiser_takes_pytorchs_step_with_epsilon_1e8() {
        // The kernels' Adam step, then burn's (the path every other backend takes).
        let check = || {
            let ad = Device::flex().autodiff();
            let mut lin: Linear = LinearConfig::new(2, 1).with_bias(false).init(&ad);
            lin.weight = Param::from_tensor(Tensor::from_floats([[0.5], [-0.25]], &ad));
            let x = Tensor::<2>::from_floats([[2e-6, 1.0]], &ad);
            // d(sum(x·w))/dw = xᵀ: a tiny gradient (2e-6), where ε decides the step, and 1.
            let grads = GradientsParams::from_grads(lin.forward(x).sum().backward(), &lin);
            let mut optim = Adam {
                epsilon: PYTORCH_EPSILON,
                weight_decay: 0.0,
            }
            .init();
            let lr = 1e-3;
            let lin = optim.step(lr, lin, grads);
            let got = lin
                .weight
                .val()
                .into_data()
                .try_to_vec::<f32>()
                .expect("f32");
            let want = [
                first_step(0.5, 2e-6, lr, 1e-8),
                first_step(-0.25, 1.0, lr, 1e-8),
            ];
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() <= 1e-7, "{got:?} vs {want:?}");
            }
            // burn's default ε (1e-5) would have moved the first weight ~6x less.
            assert!((0.5 - got[0]) > 5.0 * (0.5 - first_step(0.5, 2e-6, lr, 1e-5)));
        };
        check();
        kernels::with_burn_ops(check);
    }
}
