//! Training batch norm (with optional ReLU) and ELU as a burn backend extension: flex runs
//! [`crate::norm_cpu`], autodiff records one node per call whose backward calls the same
//! kernels. [`crate::batch_norm`] and [`crate::elu`] route every other backend to burn's ops.

use burn::backend::tensor::FloatTensor;
use burn::backend::{AutodiffBackend, Backend, Flex, backend_extension};
use burn_autodiff::Autodiff;
use burn_autodiff::NodeId;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::CheckpointStrategy;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn_flex::FlexTensor;

use crate::flex_io::{f32s, flex_tensor};
use crate::norm_cpu::{self, ChannelStats};

/// Batch norm with batch statistics (+ ReLU) and ELU, forward and backward.
#[backend_extension(Flex, Autodiff)]
pub trait NormKernels: Backend {
    /// Training batch norm, then ReLU if `relu`, with statistics per group of consecutive
    /// samples (`groups` holds each group's sample count and sums to `B`; `[B]` is one group).
    ///
    /// # Shapes
    /// `x` `[B, C, ...]`, `gamma`, `beta` `[C]` -> (output `[B, C, ...]`, mean `[G, C]`,
    /// biased variance `[G, C]`).
    fn kernel_batch_norm_train(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        groups: Vec<usize>,
        epsilon: f64,
        relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);

    /// Gradients of [`NormKernels::kernel_batch_norm_train`] given the output gradient.
    ///
    /// # Shapes
    /// `x`, `grad` `[B, C, ...]`, `gamma`, `beta` `[C]`, `mean`, `variance` `[G, C]` ->
    /// (`dx` `[B, C, ...]`, `dgamma`, `dbeta` `[C]`).
    #[allow(clippy::too_many_arguments)]
    fn kernel_batch_norm_train_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        mean: FloatTensor<Self>,
        variance: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        groups: Vec<usize>,
        epsilon: f64,
        relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);

    /// Inference batch norm as `x·scale + shift` per channel, then ReLU if `relu`.
    ///
    /// # Shapes
    /// `x` `[B, C, ...]`, `scale`, `shift` `[C]` -> `[B, C, ...]`.
    fn kernel_scale_shift(
        x: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        shift: FloatTensor<Self>,
        relu: bool,
    ) -> FloatTensor<Self>;

    /// ELU with α = 1.
    ///
    /// # Shapes
    /// any -> the same.
    fn kernel_elu(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// Gradient of ELU from its output `y`.
    ///
    /// # Shapes
    /// `y`, `grad` any (equal) -> the same.
    fn kernel_elu_backward(y: FloatTensor<Self>, grad: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// `[B, C, HW]` of a `[B, C, ...]` tensor.
fn bchw(t: &FlexTensor) -> [usize; 3] {
    let s = t.layout().shape();
    [s[0], s[1], s.iter().skip(2).product()]
}

impl NormKernels for Flex {
    fn kernel_batch_norm_train(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        groups: Vec<usize>,
        epsilon: f64,
        relu: bool,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        crate::op_clock::timed("batch norm + ReLU forward", || {
            let dims = bchw(&x);
            let (y, stats) = norm_cpu::batch_norm_train(
                &f32s(&x),
                dims,
                &groups,
                &f32s(&gamma),
                &f32s(&beta),
                epsilon,
                relu,
            );
            let gc = [groups.len(), dims[1]];
            (
                flex_tensor(y, x.layout().shape().to_vec()),
                flex_tensor(stats.mean, gc),
                flex_tensor(stats.var, gc),
            )
        })
    }

    fn kernel_batch_norm_train_backward(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        mean: FlexTensor,
        variance: FlexTensor,
        grad: FlexTensor,
        groups: Vec<usize>,
        epsilon: f64,
        relu: bool,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        crate::op_clock::timed("batch norm + ReLU backward", || {
            let dims = bchw(&x);
            let stats = ChannelStats {
                mean: f32s(&mean).into_owned(),
                var: f32s(&variance).into_owned(),
            };
            let (dx, dg, db) = norm_cpu::batch_norm_train_backward(
                &f32s(&x),
                &f32s(&grad),
                dims,
                &groups,
                &f32s(&gamma),
                &f32s(&beta),
                &stats,
                epsilon,
                relu,
            );
            let c = dims[1];
            (
                flex_tensor(dx, x.layout().shape().to_vec()),
                flex_tensor(dg, [c]),
                flex_tensor(db, [c]),
            )
        })
    }

    fn kernel_scale_shift(
        x: FlexTensor,
        scale: FlexTensor,
        shift: FlexTensor,
        relu: bool,
    ) -> FlexTensor {
        crate::op_clock::timed("batch norm (eval) forward", || {
            let y = norm_cpu::scale_shift(&f32s(&x), bchw(&x), &f32s(&scale), &f32s(&shift), relu);
            flex_tensor(y, x.layout().shape().to_vec())
        })
    }

    fn kernel_elu(x: FlexTensor) -> FlexTensor {
        crate::op_clock::timed("ELU forward", || {
            flex_tensor(norm_cpu::elu(&f32s(&x)), x.layout().shape().to_vec())
        })
    }

    fn kernel_elu_backward(y: FlexTensor, grad: FlexTensor) -> FlexTensor {
        crate::op_clock::timed("ELU backward", || {
            flex_tensor(
                norm_cpu::elu_backward(&f32s(&y), &f32s(&grad)),
                y.layout().shape().to_vec(),
            )
        })
    }
}

#[derive(Debug)]
struct BatchNormBackward;

impl<B: Backend + NormKernels> Backward<B, 3> for BatchNormBackward {
    /// x, gamma and beta (checkpointed), the batch statistics, the groups, epsilon, ReLU.
    type State = (
        NodeId,
        NodeId,
        NodeId,
        B::FloatTensorPrimitive,
        B::FloatTensorPrimitive,
        Vec<usize>,
        f64,
        bool,
    );

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_gamma, node_beta] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (x, gamma, beta, mean, variance, groups, epsilon, relu) = ops.state;
        let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x);
        let gamma = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(gamma);
        let beta = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(beta);
        let (dx, dgamma, dbeta) = B::kernel_batch_norm_train_backward(
            x, gamma, beta, mean, variance, grad, groups, epsilon, relu,
        );
        for (node, g) in [(node_x, dx), (node_gamma, dgamma), (node_beta, dbeta)] {
            if let Some(node) = node {
                grads.register::<B>(node.id, g);
            }
        }
    }
}

#[derive(Debug)]
struct EluBackward;

impl<B: Backend + NormKernels> Backward<B, 1> for EluBackward {
    /// The output, from which the derivative follows.
    type State = B::FloatTensorPrimitive;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let y = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::kernel_elu_backward(y, grad)
        });
    }
}

impl<B: Backend + NormKernels, C: CheckpointStrategy> NormKernels for Autodiff<B, C> {
    fn kernel_batch_norm_train(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        groups: Vec<usize>,
        epsilon: f64,
        relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let prep = BatchNormBackward
            .prepare::<C>([x.node(), gamma.node(), beta.node()])
            .compute_bound()
            .stateful();
        let (output, mean, variance) = match prep {
            OpsKind::Tracked(mut prep) => {
                let ids = (
                    prep.checkpoint(&x),
                    prep.checkpoint(&gamma),
                    prep.checkpoint(&beta),
                );
                let (y, mean, var) = B::kernel_batch_norm_train(
                    x.into_primitive(),
                    gamma.into_primitive(),
                    beta.into_primitive(),
                    groups.clone(),
                    epsilon,
                    relu,
                );
                let state = (
                    ids.0,
                    ids.1,
                    ids.2,
                    mean.clone(),
                    var.clone(),
                    groups,
                    epsilon,
                    relu,
                );
                (prep.finish(state, y), mean, var)
            }
            OpsKind::UnTracked(prep) => {
                let (y, mean, var) = B::kernel_batch_norm_train(
                    x.into_primitive(),
                    gamma.into_primitive(),
                    beta.into_primitive(),
                    groups,
                    epsilon,
                    relu,
                );
                (prep.finish(y), mean, var)
            }
        };
        // The statistics feed the running averages only: constants for autodiff.
        (output, Self::from_inner(mean), Self::from_inner(variance))
    }

    fn kernel_batch_norm_train_backward(
        _x: FloatTensor<Self>,
        _gamma: FloatTensor<Self>,
        _beta: FloatTensor<Self>,
        _mean: FloatTensor<Self>,
        _variance: FloatTensor<Self>,
        _grad: FloatTensor<Self>,
        _groups: Vec<usize>,
        _epsilon: f64,
        _relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        // As burn's own batch_norm_train_backward: no loss here differentiates a gradient.
        panic!("the batch-norm backward is not differentiable");
    }

    fn kernel_scale_shift(
        _x: FloatTensor<Self>,
        _scale: FloatTensor<Self>,
        _shift: FloatTensor<Self>,
        _relu: bool,
    ) -> FloatTensor<Self> {
        // `crate::batch_norm` sends only tensors without autodiff here: with autodiff, an
        // inference-mode layer goes through burn's differentiable `BatchNorm::forward`.
        panic!("the inference batch norm kernel is not differentiable");
    }

    fn kernel_elu(x: FloatTensor<Self>) -> FloatTensor<Self> {
        match EluBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = B::kernel_elu(x.into_primitive());
                prep.finish(y.clone(), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::kernel_elu(x.into_primitive())),
        }
    }

    fn kernel_elu_backward(_y: FloatTensor<Self>, _grad: FloatTensor<Self>) -> FloatTensor<Self> {
        panic!("the ELU backward is not differentiable");
    }
}
