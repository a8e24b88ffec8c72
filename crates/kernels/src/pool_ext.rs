//! Max pooling and "upsample x2 + concatenate" as a burn backend extension: flex runs
//! [`crate::pool_cpu`], autodiff records one node per call whose backward calls the same kernels.
//! [`crate::max_pool2d_module`] and [`crate::upsample_cat`] route other backends to burn's ops.

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, TensorMetadata, backend_extension};
use burn_autodiff::Autodiff;
use burn_autodiff::NodeId;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::CheckpointStrategy;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn_flex::FlexTensor;

use crate::flex_io::{dims4, f32s, flex_tensor};
use crate::pool_cpu::{self, PoolWindow};

/// Max pooling and the decoder's nearest x2 upsampling (with or without a concatenated skip).
#[backend_extension(Flex, Autodiff)]
pub trait PoolKernels: Backend {
    /// Max pooling.
    ///
    /// # Shapes
    /// `[B, C, H, W]` -> `[B, C, out_h, out_w]` ([`PoolWindow::out_hw`]).
    fn kernel_max_pool2d(x: FloatTensor<Self>, window: PoolWindow) -> FloatTensor<Self>;

    /// Gradient of [`PoolKernels::kernel_max_pool2d`] from its input, output and output gradient.
    ///
    /// # Shapes
    /// `x` `[B, C, H, W]`, `y`, `grad` `[B, C, out_h, out_w]` -> `[B, C, H, W]`.
    fn kernel_max_pool2d_backward(
        x: FloatTensor<Self>,
        y: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        window: PoolWindow,
    ) -> FloatTensor<Self>;

    /// `cat([upsample_nearest_x2(x), skip], 1)`.
    ///
    /// # Shapes
    /// `x` `[B, c_x, H, W]`, `skip` `[B, c_skip, 2H, 2W]` -> `[B, c_x + c_skip, 2H, 2W]`.
    fn kernel_upsample_cat(x: FloatTensor<Self>, skip: FloatTensor<Self>) -> FloatTensor<Self>;

    /// `upsample_nearest_x2(x)`.
    ///
    /// # Shapes
    /// `[B, C, H, W]` -> `[B, C, 2H, 2W]`.
    fn kernel_upsample(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// Gradients of [`PoolKernels::kernel_upsample_cat`]: the first `c_x` channels of `grad`
    /// summed over 2x2 blocks, and the rest.
    ///
    /// # Shapes
    /// `grad` `[B, c_x + c_skip, 2H, 2W]` -> (`[B, c_x, H, W]`, `[B, c_skip, 2H, 2W]`).
    fn kernel_upsample_cat_backward(
        grad: FloatTensor<Self>,
        c_x: usize,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

impl PoolKernels for Flex {
    fn kernel_max_pool2d(x: FlexTensor, window: PoolWindow) -> FlexTensor {
        crate::op_clock::timed("max pool forward", || {
            let [b, c, h, w] = dims4(&x);
            let [oh, ow] = window.out_hw([h, w]).expect("checked by the caller");
            flex_tensor(
                pool_cpu::max_pool(&window, &f32s(&x), [h, w]),
                [b, c, oh, ow],
            )
        })
    }

    fn kernel_max_pool2d_backward(
        x: FlexTensor,
        y: FlexTensor,
        grad: FlexTensor,
        window: PoolWindow,
    ) -> FlexTensor {
        crate::op_clock::timed("max pool backward", || {
            let dims = dims4(&x);
            let hw = [dims[2], dims[3]];
            let dx = pool_cpu::max_pool_backward(&window, &f32s(&x), hw, &f32s(&y), &f32s(&grad));
            flex_tensor(dx, dims)
        })
    }

    fn kernel_upsample_cat(x: FlexTensor, skip: FlexTensor) -> FlexTensor {
        crate::op_clock::timed("upsample + concat forward", || {
            let [b, c, h, w] = dims4(&x);
            let c_skip = dims4(&skip)[1];
            let y = pool_cpu::upsample_cat(&f32s(&x), &f32s(&skip), [b, c, h, w], c_skip);
            flex_tensor(y, [b, c + c_skip, 2 * h, 2 * w])
        })
    }

    fn kernel_upsample(x: FlexTensor) -> FlexTensor {
        crate::op_clock::timed("upsample + concat forward", || {
            let [b, c, h, w] = dims4(&x);
            flex_tensor(
                pool_cpu::upsample_cat(&f32s(&x), &[], [b, c, h, w], 0),
                [b, c, 2 * h, 2 * w],
            )
        })
    }

    fn kernel_upsample_cat_backward(grad: FlexTensor, c_x: usize) -> (FlexTensor, FlexTensor) {
        crate::op_clock::timed("upsample + concat backward", || {
            let [b, c, h2, w2] = dims4(&grad);
            let (h, w, c_skip) = (h2 / 2, w2 / 2, c - c_x);
            let (dx, dskip) = pool_cpu::upsample_cat_backward(&f32s(&grad), [b, c_x, h, w], c_skip);
            (
                flex_tensor(dx, [b, c_x, h, w]),
                flex_tensor(dskip, [b, c_skip, h2, w2]),
            )
        })
    }
}

#[derive(Debug)]
struct MaxPoolBackward;

impl<B: Backend + PoolKernels> Backward<B, 1> for MaxPoolBackward {
    /// The input (checkpointed), the output (where the maxima are) and the window.
    type State = (NodeId, B::FloatTensorPrimitive, PoolWindow);

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let (x, y, window) = ops.state;
        let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x);
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::kernel_max_pool2d_backward(x, y, grad, window)
        });
    }
}

#[derive(Debug)]
struct UpsampleCatBackward;

impl<B: Backend + PoolKernels> Backward<B, 2> for UpsampleCatBackward {
    /// Channels of the upsampled input.
    type State = usize;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_skip] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (dx, dskip) = B::kernel_upsample_cat_backward(grad, ops.state);
        for (node, g) in [(node_x, dx), (node_skip, dskip)] {
            if let Some(node) = node {
                grads.register::<B>(node.id, g);
            }
        }
    }
}

#[derive(Debug)]
struct UpsampleBackward;

impl<B: Backend + PoolKernels> Backward<B, 1> for UpsampleBackward {
    /// Channels of the input (all of the output's).
    type State = usize;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let c_x = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::kernel_upsample_cat_backward(grad, c_x).0
        });
    }
}

impl<B: Backend + PoolKernels, C: CheckpointStrategy> PoolKernels for Autodiff<B, C> {
    fn kernel_max_pool2d(x: FloatTensor<Self>, window: PoolWindow) -> FloatTensor<Self> {
        match MaxPoolBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(mut prep) => {
                let id = prep.checkpoint(&x);
                let y = B::kernel_max_pool2d(x.into_primitive(), window);
                prep.finish((id, y.clone(), window), y)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(B::kernel_max_pool2d(x.into_primitive(), window))
            }
        }
    }

    fn kernel_max_pool2d_backward(
        _x: FloatTensor<Self>,
        _y: FloatTensor<Self>,
        _grad: FloatTensor<Self>,
        _window: PoolWindow,
    ) -> FloatTensor<Self> {
        panic!("the max-pool backward is not differentiable");
    }

    fn kernel_upsample_cat(x: FloatTensor<Self>, skip: FloatTensor<Self>) -> FloatTensor<Self> {
        let c_x = x.primitive().shape()[1];
        match UpsampleCatBackward
            .prepare::<C>([x.node(), skip.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(
                c_x,
                B::kernel_upsample_cat(x.into_primitive(), skip.into_primitive()),
            ),
            OpsKind::UnTracked(prep) => prep.finish(B::kernel_upsample_cat(
                x.into_primitive(),
                skip.into_primitive(),
            )),
        }
    }

    fn kernel_upsample(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let c_x = x.primitive().shape()[1];
        match UpsampleBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(c_x, B::kernel_upsample(x.into_primitive())),
            OpsKind::UnTracked(prep) => prep.finish(B::kernel_upsample(x.into_primitive())),
        }
    }

    fn kernel_upsample_cat_backward(
        _grad: FloatTensor<Self>,
        _c_x: usize,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        panic!("the upsample backward is not differentiable");
    }
}
