//! The convolution as a burn backend extension: flex runs [`crate::conv_cpu`], and autodiff
//! records a backward that calls the same kernels for the input and weight gradients.
//!
//! Only flex (and autodiff over flex) is routed here; [`crate::conv2d`] sends every other
//! backend to burn's own ops, so wgpu and ndarray keep their kernels.

use burn::backend::ops::{ConvOptions, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, TensorMetadata, backend_extension};
use burn::tensor::DType;
use burn_autodiff::Autodiff;
use burn_autodiff::NodeId;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::CheckpointStrategy;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, NodeGuard, Ops, OpsKind};
use burn_flex::FlexTensor;

use crate::conv_cpu::{self, Geometry, Padding};
use crate::flex_io::{f32s, flex_tensor};

/// Convolution with optional reflection padding, forward and both gradients.
#[backend_extension(Flex, Autodiff)]
pub trait ConvKernels: Backend {
    /// Forward without bias; `reflect` reads the padding by reflection instead of zeros.
    ///
    /// # Shapes
    /// `x` `[B, c_in, H, W]`, `weight` `[c_out, c_in, kh, kw]` -> `[B, c_out, out_h, out_w]`.
    fn kernel_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self>;

    /// Forward with bias (the macro routes no `Option` of a tensor, hence two methods).
    ///
    /// # Shapes
    /// as [`ConvKernels::kernel_conv2d`], `bias` `[c_out]`.
    fn kernel_conv2d_bias(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self>;

    /// Gradient with respect to `x`.
    ///
    /// # Shapes
    /// `x` `[B, c_in, H, W]`, `weight` `[c_out, c_in, kh, kw]`, `grad` `[B, c_out, out_h, out_w]`
    /// -> `[B, c_in, H, W]`.
    fn kernel_conv2d_x_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self>;

    /// Gradient with respect to `weight`.
    ///
    /// # Shapes
    /// as [`ConvKernels::kernel_conv2d_x_backward`], returning `[c_out, c_in, kh, kw]`.
    fn kernel_conv2d_weight_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self>;
}

/// The kernels' geometry of a convolution, from its operand shapes.
pub(crate) fn geometry(
    x: &[usize],
    weight: &[usize],
    options: &ConvOptions<2>,
    reflect: bool,
) -> Geometry {
    Geometry {
        batch: x[0],
        c_in: x[1],
        in_hw: [x[2], x[3]],
        c_out: weight[0],
        kernel: [weight[2], weight[3]],
        stride: options.stride,
        padding: options.padding,
        dilation: options.dilation,
        mode: if reflect {
            Padding::Reflect
        } else {
            Padding::Zeros
        },
    }
}

fn flex_geometry(
    x: &FlexTensor,
    weight: &FlexTensor,
    options: &ConvOptions<2>,
    reflect: bool,
) -> Geometry {
    let g = geometry(
        x.layout().shape(),
        weight.layout().shape(),
        options,
        reflect,
    );
    assert!(
        g.supported() && options.groups == 1 && x.dtype() == DType::F32,
        "kernel_conv2d: unsupported convolution {g:?} (crate::conv2d routes these to burn)"
    );
    g
}

fn flex_forward(
    x: &FlexTensor,
    weight: &FlexTensor,
    bias: Option<&FlexTensor>,
    options: &ConvOptions<2>,
    reflect: bool,
) -> FlexTensor {
    let g = flex_geometry(x, weight, options, reflect);
    let bias = bias.map(f32s);
    let out = conv_cpu::forward(&g, &f32s(x), &f32s(weight), bias.as_deref());
    let [oh, ow] = g.out_hw().expect("supported");
    flex_tensor(out, [g.batch, g.c_out, oh, ow])
}

impl ConvKernels for Flex {
    fn kernel_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FlexTensor {
        crate::op_clock::timed("conv forward", || {
            flex_forward(&x, &weight, None, &options, reflect)
        })
    }

    fn kernel_conv2d_bias(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FlexTensor {
        crate::op_clock::timed("conv forward", || {
            flex_forward(&x, &weight, Some(&bias), &options, reflect)
        })
    }

    fn kernel_conv2d_x_backward(
        x: FlexTensor,
        weight: FlexTensor,
        grad: FlexTensor,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FlexTensor {
        crate::op_clock::timed("conv input gradient", || {
            let g = flex_geometry(&x, &weight, &options, reflect);
            let dx = conv_cpu::input_grad(&g, &f32s(&weight), &f32s(&grad));
            flex_tensor(dx, [g.batch, g.c_in, g.in_hw[0], g.in_hw[1]])
        })
    }

    fn kernel_conv2d_weight_backward(
        x: FlexTensor,
        weight: FlexTensor,
        grad: FlexTensor,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FlexTensor {
        crate::op_clock::timed("conv weight gradient", || {
            let g = flex_geometry(&x, &weight, &options, reflect);
            let dw = conv_cpu::weight_grad(&g, &f32s(&x), &f32s(&grad));
            flex_tensor(dw, [g.c_out, g.c_in, g.kernel[0], g.kernel[1]])
        })
    }
}

/// The backward node of one convolution: parents `[x, weight]`, or `[x, weight, bias]`.
#[derive(Debug)]
struct ConvBackward;

impl<B: Backend + ConvKernels, const N: usize> Backward<B, N> for ConvBackward {
    type State = (NodeId, NodeId, ConvOptions<2>, bool);

    fn backward(
        self,
        ops: Ops<Self::State, N>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let grad = grads.consume::<B>(&ops.node);
        let (x_state, w_state, options, reflect) = ops.state;
        let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x_state);
        let w = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(w_state);
        let mut parents = ops.parents.into_iter();
        let mut next = || parents.next().flatten();
        let (node_x, node_w, node_b) = (next(), next(), next());
        if let Some(node) = node_b {
            // Sum of the output gradient over batch and positions: [B, c_out, h, w] -> [c_out].
            let db = crate::op_clock::timed("conv bias gradient", || {
                let db =
                    B::float_sum_dim(B::float_sum_dim(B::float_sum_dim(grad.clone(), 0), 2), 3);
                let c_out = db.shape()[1];
                B::float_reshape(db, [c_out].into())
            });
            grads.register::<B>(node.id, db);
        }
        if let Some(node) = node_x {
            let dx = B::kernel_conv2d_x_backward(
                x.clone(),
                w.clone(),
                grad.clone(),
                options.clone(),
                reflect,
            );
            grads.register::<B>(node.id, dx);
        }
        if let Some(node) = node_w {
            let dw = B::kernel_conv2d_weight_backward(x, w, grad, options, reflect);
            grads.register::<B>(node.id, dw);
        }
    }
}

/// Records a [`ConvBackward`] node over `nodes` (x, weight and maybe bias), keeping `x` and
/// `weight` for the backward, and runs `forward` on their primitives.
fn record<B: Backend + ConvKernels, C: CheckpointStrategy, const N: usize>(
    nodes: [NodeGuard; N],
    x: FloatTensor<Autodiff<B, C>>,
    weight: FloatTensor<Autodiff<B, C>>,
    options: ConvOptions<2>,
    reflect: bool,
    forward: impl FnOnce(FloatTensor<B>, FloatTensor<B>, ConvOptions<2>) -> FloatTensor<B>,
) -> FloatTensor<Autodiff<B, C>> {
    match ConvBackward.prepare::<C>(nodes).compute_bound().stateful() {
        OpsKind::Tracked(mut prep) => {
            let state = (
                prep.checkpoint(&x),
                prep.checkpoint(&weight),
                options.clone(),
                reflect,
            );
            prep.finish(
                state,
                forward(x.into_primitive(), weight.into_primitive(), options),
            )
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(
            x.into_primitive(),
            weight.into_primitive(),
            options,
        )),
    }
}

impl<B: Backend + ConvKernels, C: CheckpointStrategy> ConvKernels for Autodiff<B, C> {
    fn kernel_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self> {
        let nodes = [x.node(), weight.node()];
        record::<B, C, 2>(nodes, x, weight, options, reflect, |x, w, o| {
            B::kernel_conv2d(x, w, o, reflect)
        })
    }

    fn kernel_conv2d_bias(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self> {
        let nodes = [x.node(), weight.node(), bias.node()];
        let bias = bias.into_primitive();
        record::<B, C, 3>(nodes, x, weight, options, reflect, |x, w, o| {
            B::kernel_conv2d_bias(x, w, bias, o, reflect)
        })
    }

    // Second-order gradients are not part of any loss here: the gradient ops of an autodiff
    // tensor are burn's own (differentiable) ones, available for zero padding only.
    fn kernel_conv2d_x_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self> {
        assert!(
            !reflect,
            "second-order gradient of a reflection-padded convolution"
        );
        <Self as ModuleOps<Self>>::conv2d_x_backward(x, weight, grad, options)
    }

    fn kernel_conv2d_weight_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        options: ConvOptions<2>,
        reflect: bool,
    ) -> FloatTensor<Self> {
        assert!(
            !reflect,
            "second-order gradient of a reflection-padded convolution"
        );
        <Self as ModuleOps<Self>>::conv2d_weight_backward(x, weight, grad, options)
    }
}
