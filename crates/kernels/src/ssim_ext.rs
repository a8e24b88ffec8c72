//! The SSIM dissimilarity as a burn backend extension: flex runs [`crate::ssim_cpu`], autodiff
//! records one node whose backward (to `x` only: the target's terms are data) calls the same
//! kernels. [`crate::ssim_dissimilarity`] and [`crate::photometric_error`] route other backends to
//! the caller's tensor ops.

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, backend_extension};
use burn_autodiff::Autodiff;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::CheckpointStrategy;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn_flex::FlexTensor;

use crate::flex_io::{f32s, flex_tensor};
use crate::ssim_cpu::{self, SsimTargetTerms};

/// SSIM dissimilarity of `x` against a target's precomputed terms, and its gradient.
#[backend_extension(Flex, Autodiff)]
pub trait SsimKernels: Backend {
    /// `clamp((1 − SSIM(x, y))/2, 0, 1)` per pixel.
    ///
    /// # Shapes
    /// `x`, `y`, `mu_y`, `mean_term`, `var_term` `[B, C, H, W]` -> `[B, C, H, W]`.
    fn kernel_ssim(
        x: FloatTensor<Self>,
        y: FloatTensor<Self>,
        mu_y: FloatTensor<Self>,
        mean_term: FloatTensor<Self>,
        var_term: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// Gradient of [`SsimKernels::kernel_ssim`] with respect to `x`.
    ///
    /// # Shapes
    /// all `[B, C, H, W]` -> `[B, C, H, W]`.
    fn kernel_ssim_backward(
        x: FloatTensor<Self>,
        y: FloatTensor<Self>,
        mu_y: FloatTensor<Self>,
        mean_term: FloatTensor<Self>,
        var_term: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// `α·mean_c ssim(x, y) + (1 − α)·mean_c |x − y|` per pixel ([`ssim_cpu::photometric`]).
    ///
    /// # Shapes
    /// `x` and the target's terms `[B, C, H, W]` -> `[B, 1, H, W]`.
    fn kernel_photometric(
        x: FloatTensor<Self>,
        y: FloatTensor<Self>,
        mu_y: FloatTensor<Self>,
        mean_term: FloatTensor<Self>,
        var_term: FloatTensor<Self>,
        alpha: f32,
    ) -> FloatTensor<Self>;

    /// Gradient of [`SsimKernels::kernel_photometric`] with respect to `x`.
    ///
    /// # Shapes
    /// `x` and the target's terms `[B, C, H, W]`, `grad` `[B, 1, H, W]` -> `[B, C, H, W]`.
    #[allow(clippy::too_many_arguments)]
    fn kernel_photometric_backward(
        x: FloatTensor<Self>,
        y: FloatTensor<Self>,
        mu_y: FloatTensor<Self>,
        mean_term: FloatTensor<Self>,
        var_term: FloatTensor<Self>,
        alpha: f32,
        grad: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

/// `[C, H, W]` of a `[B, C, H, W]` tensor.
fn chw(t: &FlexTensor) -> [usize; 3] {
    let s = t.layout().shape();
    [s[1], s[2], s[3]]
}

fn hw(t: &FlexTensor) -> [usize; 2] {
    let s = t.layout().shape();
    [s[2], s[3]]
}

/// The target's terms as the CPU kernels take them.
fn with_terms<R>(
    y: &FlexTensor,
    mu_y: &FlexTensor,
    mean_term: &FlexTensor,
    var_term: &FlexTensor,
    f: impl FnOnce(SsimTargetTerms<'_>) -> R,
) -> R {
    let (ys, mus, a, v) = (f32s(y), f32s(mu_y), f32s(mean_term), f32s(var_term));
    f(SsimTargetTerms {
        y: &ys,
        mu_y: &mus,
        mean_term: &a,
        var_term: &v,
    })
}

impl SsimKernels for Flex {
    fn kernel_ssim(
        x: FlexTensor,
        y: FlexTensor,
        mu_y: FlexTensor,
        mean_term: FlexTensor,
        var_term: FlexTensor,
    ) -> FlexTensor {
        crate::op_clock::timed("SSIM forward", || {
            with_terms(&y, &mu_y, &mean_term, &var_term, |terms| {
                let out = ssim_cpu::ssim(&f32s(&x), terms, hw(&x));
                flex_tensor(out, x.layout().shape().to_vec())
            })
        })
    }

    fn kernel_ssim_backward(
        x: FlexTensor,
        y: FlexTensor,
        mu_y: FlexTensor,
        mean_term: FlexTensor,
        var_term: FlexTensor,
        grad: FlexTensor,
    ) -> FlexTensor {
        crate::op_clock::timed("SSIM backward", || {
            with_terms(&y, &mu_y, &mean_term, &var_term, |terms| {
                let dx = ssim_cpu::ssim_backward(&f32s(&x), terms, hw(&x), &f32s(&grad));
                flex_tensor(dx, x.layout().shape().to_vec())
            })
        })
    }

    fn kernel_photometric(
        x: FlexTensor,
        y: FlexTensor,
        mu_y: FlexTensor,
        mean_term: FlexTensor,
        var_term: FlexTensor,
        alpha: f32,
    ) -> FlexTensor {
        crate::op_clock::timed("photometric forward", || {
            with_terms(&y, &mu_y, &mean_term, &var_term, |terms| {
                let out = ssim_cpu::photometric(&f32s(&x), terms, chw(&x), alpha);
                let [b, _, h, w] = dims4(&x);
                flex_tensor(out, [b, 1, h, w])
            })
        })
    }

    fn kernel_photometric_backward(
        x: FlexTensor,
        y: FlexTensor,
        mu_y: FlexTensor,
        mean_term: FlexTensor,
        var_term: FlexTensor,
        alpha: f32,
        grad: FlexTensor,
    ) -> FlexTensor {
        crate::op_clock::timed("photometric backward", || {
            with_terms(&y, &mu_y, &mean_term, &var_term, |terms| {
                let dx =
                    ssim_cpu::photometric_backward(&f32s(&x), terms, chw(&x), alpha, &f32s(&grad));
                flex_tensor(dx, x.layout().shape().to_vec())
            })
        })
    }
}

fn dims4(t: &FlexTensor) -> [usize; 4] {
    let s = t.layout().shape();
    [s[0], s[1], s[2], s[3]]
}

#[derive(Debug)]
struct PhotometricBackward {
    alpha: f32,
}

impl<B: Backend + SsimKernels> Backward<B, 1> for PhotometricBackward {
    /// `x`, `y`, `μ_y`, `μ_y² + C1`, `σ_y² + C2`.
    type State = [B::FloatTensorPrimitive; 5];

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [x, y, mu_y, a, v] = ops.state;
        let alpha = self.alpha;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::kernel_photometric_backward(x, y, mu_y, a, v, alpha, grad)
        });
    }
}

#[derive(Debug)]
struct SsimBackward;

impl<B: Backend + SsimKernels> Backward<B, 1> for SsimBackward {
    /// `x`, `y`, `μ_y`, `μ_y² + C1`, `σ_y² + C2`.
    type State = [B::FloatTensorPrimitive; 5];

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [x, y, mu_y, a, v] = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::kernel_ssim_backward(x, y, mu_y, a, v, grad)
        });
    }
}

impl<B: Backend + SsimKernels, C: CheckpointStrategy> SsimKernels for Autodiff<B, C> {
    fn kernel_ssim(
        x: FloatTensor<Self>,
        y: FloatTensor<Self>,
        mu_y: FloatTensor<Self>,
        mean_term: FloatTensor<Self>,
        var_term: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        // The target's terms are data (the caller detaches them): only x is tracked.
        let prep = SsimBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful();
        let (x, y, mu_y, a, v) = (
            x.into_primitive(),
            y.into_primitive(),
            mu_y.into_primitive(),
            mean_term.into_primitive(),
            var_term.into_primitive(),
        );
        let out = B::kernel_ssim(x.clone(), y.clone(), mu_y.clone(), a.clone(), v.clone());
        match prep {
            OpsKind::Tracked(prep) => prep.finish([x, y, mu_y, a, v], out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn kernel_ssim_backward(
        _x: FloatTensor<Self>,
        _y: FloatTensor<Self>,
        _mu_y: FloatTensor<Self>,
        _mean_term: FloatTensor<Self>,
        _var_term: FloatTensor<Self>,
        _grad: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        panic!("the SSIM backward is not differentiable");
    }

    fn kernel_photometric(
        x: FloatTensor<Self>,
        y: FloatTensor<Self>,
        mu_y: FloatTensor<Self>,
        mean_term: FloatTensor<Self>,
        var_term: FloatTensor<Self>,
        alpha: f32,
    ) -> FloatTensor<Self> {
        // As for SSIM: the target's terms are data, only x is tracked.
        let prep = PhotometricBackward { alpha }
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful();
        let (x, y, mu_y, a, v) = (
            x.into_primitive(),
            y.into_primitive(),
            mu_y.into_primitive(),
            mean_term.into_primitive(),
            var_term.into_primitive(),
        );
        let out = B::kernel_photometric(
            x.clone(),
            y.clone(),
            mu_y.clone(),
            a.clone(),
            v.clone(),
            alpha,
        );
        match prep {
            OpsKind::Tracked(prep) => prep.finish([x, y, mu_y, a, v], out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn kernel_photometric_backward(
        _x: FloatTensor<Self>,
        _y: FloatTensor<Self>,
        _mu_y: FloatTensor<Self>,
        _mean_term: FloatTensor<Self>,
        _var_term: FloatTensor<Self>,
        _alpha: f32,
        _grad: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        panic!("the photometric backward is not differentiable");
    }
}
