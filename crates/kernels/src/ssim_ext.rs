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

use crate::flex_io::{dims4, f32s, flex_tensor};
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

/// Which of the two kernels a tracked node ran: its backward calls the matching gradient.
#[derive(Debug, Clone, Copy)]
enum TermsBackward {
    Ssim,
    Photometric { alpha: f32 },
}

impl<B: Backend + SsimKernels> Backward<B, 1> for TermsBackward {
    /// `x`, `y`, `μ_y`, `μ_y² + C1`, `σ_y² + C2`.
    type State = [B::FloatTensorPrimitive; 5];

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [x, y, mu_y, a, v] = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| match self {
            Self::Ssim => B::kernel_ssim_backward(x, y, mu_y, a, v, grad),
            Self::Photometric { alpha } => {
                B::kernel_photometric_backward(x, y, mu_y, a, v, alpha, grad)
            }
        });
    }
}

/// Runs `kind`'s forward on the inner backend with only `x` tracked: the target's terms are
/// data (the caller detaches them).
fn tracked_on_x<B: Backend + SsimKernels, C: CheckpointStrategy>(
    kind: TermsBackward,
    x: FloatTensor<Autodiff<B, C>>,
    terms: [FloatTensor<Autodiff<B, C>>; 4],
) -> FloatTensor<Autodiff<B, C>> {
    let prep = kind.prepare::<C>([x.node()]).compute_bound().stateful();
    let x = x.into_primitive();
    let [y, mu_y, a, v] = terms.map(|t| t.into_primitive());
    let (xc, yc, mc, ac, vc) = (x.clone(), y.clone(), mu_y.clone(), a.clone(), v.clone());
    let out = match kind {
        TermsBackward::Ssim => B::kernel_ssim(xc, yc, mc, ac, vc),
        TermsBackward::Photometric { alpha } => B::kernel_photometric(xc, yc, mc, ac, vc, alpha),
    };
    match prep {
        OpsKind::Tracked(prep) => prep.finish([x, y, mu_y, a, v], out),
        OpsKind::UnTracked(prep) => prep.finish(out),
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
        tracked_on_x::<B, C>(TermsBackward::Ssim, x, [y, mu_y, mean_term, var_term])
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
        let kind = TermsBackward::Photometric { alpha };
        tracked_on_x::<B, C>(kind, x, [y, mu_y, mean_term, var_term])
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
