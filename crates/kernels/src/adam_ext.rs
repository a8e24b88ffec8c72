//! The fused Adam step as a burn backend extension: flex runs [`crate::adam_cpu`] in place
//! (copy-on-write when a buffer is shared); autodiff tensors step their inner values untracked.
//! [`crate::adam_step`] routes other backends to burn's ops.

use burn::backend::tensor::FloatTensor;
use burn::backend::{AutodiffBackend, Backend, Flex, backend_extension};
use burn_autodiff::Autodiff;
use burn_autodiff::checkpoint::strategy::CheckpointStrategy;
use burn_flex::FlexTensor;

use crate::adam_cpu::{self, AdamHyper};
use crate::flex_io::f32s;

/// One Adam / AdamW step.
#[backend_extension(Flex, Autodiff)]
pub trait AdamKernels: Backend {
    /// Updated (parameter, first moment, second moment).
    ///
    /// # Shapes
    /// `param`, `grad`, `m`, `v`: any, all equal -> three tensors of that shape.
    fn kernel_adam(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        m: FloatTensor<Self>,
        v: FloatTensor<Self>,
        hyper: AdamHyper,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

/// `t` with a contiguous, offset-free layout over its whole buffer, so its storage is its
/// elements in order (a copy otherwise).
fn whole(t: FlexTensor) -> FlexTensor {
    let covers = t
        .as_slice::<f32>()
        .is_some_and(|s| s.len() == t.storage::<f32>().len());
    if covers { t } else { t.to_contiguous() }
}

impl AdamKernels for Flex {
    fn kernel_adam(
        param: FlexTensor,
        grad: FlexTensor,
        m: FlexTensor,
        v: FlexTensor,
        hyper: AdamHyper,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        crate::op_clock::timed("Adam step", || {
            let (mut param, mut m, mut v) = (whole(param), whole(m), whole(v));
            let g = f32s(&grad);
            adam_cpu::adam_step(
                param.storage_mut::<f32>(),
                &g,
                m.storage_mut::<f32>(),
                v.storage_mut::<f32>(),
                &hyper,
            );
            (param, m, v)
        })
    }
}

impl<B: Backend + AdamKernels, C: CheckpointStrategy> AdamKernels for Autodiff<B, C> {
    fn kernel_adam(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        m: FloatTensor<Self>,
        v: FloatTensor<Self>,
        hyper: AdamHyper,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        // An optimiser step is never differentiated: step the values, record nothing.
        let (p, m, v) = B::kernel_adam(
            param.into_primitive(),
            grad.into_primitive(),
            m.into_primitive(),
            v.into_primitive(),
            hyper,
        );
        (
            Self::from_inner(p),
            Self::from_inner(m),
            Self::from_inner(v),
        )
    }
}
