//! Grid sampling as a burn backend extension: flex runs [`crate::grid_cpu`], autodiff records one
//! node over `[source, grid]` whose backward computes only the gradients its parents need (the
//! source of a photometric loss is data, so usually only the grid's).

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, backend_extension};
use burn_autodiff::Autodiff;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::CheckpointStrategy;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, Ops, OpsKind, binary};
use burn_flex::FlexTensor;

use crate::flex_io::{f32s, flex_tensor};
use crate::grid_cpu::{self, GridDims};

/// Bilinear, border-padded, corner-aligned grid sampling and its two gradients.
#[backend_extension(Flex, Autodiff)]
pub trait GridKernels: Backend {
    /// `F.grid_sample(source, grid, "bilinear", "border", align_corners=True)`.
    ///
    /// # Shapes
    /// `source` `[B, C, Hs, Ws]`, `grid` `[B, H, W, 2]` -> `[B, C, H, W]`.
    fn kernel_grid_sample(source: FloatTensor<Self>, grid: FloatTensor<Self>) -> FloatTensor<Self>;

    /// Gradient of [`GridKernels::kernel_grid_sample`] with respect to `source`.
    ///
    /// # Shapes
    /// `source` `[B, C, Hs, Ws]`, `grid` `[B, H, W, 2]`, `grad` `[B, C, H, W]` -> `[B, C, Hs, Ws]`.
    fn kernel_grid_sample_source_backward(
        source: FloatTensor<Self>,
        grid: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// Gradient of [`GridKernels::kernel_grid_sample`] with respect to `grid`.
    ///
    /// # Shapes
    /// `source` `[B, C, Hs, Ws]`, `grid` `[B, H, W, 2]`, `grad` `[B, C, H, W]` -> `[B, H, W, 2]`.
    fn kernel_grid_sample_grid_backward(
        source: FloatTensor<Self>,
        grid: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

fn dims(source: &FlexTensor, grid: &FlexTensor) -> GridDims {
    let (s, g) = (source.layout().shape(), grid.layout().shape());
    GridDims {
        batch: s[0],
        channels: s[1],
        src_hw: [s[2], s[3]],
        out_hw: [g[1], g[2]],
    }
}

impl GridKernels for Flex {
    fn kernel_grid_sample(source: FlexTensor, grid: FlexTensor) -> FlexTensor {
        crate::op_clock::timed("grid sampling forward", || {
            let d = dims(&source, &grid);
            let out = grid_cpu::forward(&d, &f32s(&source), &f32s(&grid));
            flex_tensor(out, [d.batch, d.channels, d.out_hw[0], d.out_hw[1]])
        })
    }

    fn kernel_grid_sample_source_backward(
        source: FlexTensor,
        grid: FlexTensor,
        grad: FlexTensor,
    ) -> FlexTensor {
        crate::op_clock::timed("grid sampling backward", || {
            let d = dims(&source, &grid);
            let ds = grid_cpu::source_grad(&d, &f32s(&grid), &f32s(&grad));
            flex_tensor(ds, source.layout().shape().to_vec())
        })
    }

    fn kernel_grid_sample_grid_backward(
        source: FlexTensor,
        grid: FlexTensor,
        grad: FlexTensor,
    ) -> FlexTensor {
        crate::op_clock::timed("grid sampling backward", || {
            let d = dims(&source, &grid);
            let dg = grid_cpu::grid_grad(&d, &f32s(&source), &f32s(&grid), &f32s(&grad));
            flex_tensor(dg, grid.layout().shape().to_vec())
        })
    }
}

#[derive(Debug)]
struct GridSampleBackward;

impl<B: Backend + GridKernels> Backward<B, 2> for GridSampleBackward {
    /// `source`, `grid`.
    type State = [B::FloatTensorPrimitive; 2];

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [source, grid] = ops.state;
        let (s2, g2) = (source.clone(), grid.clone());
        binary::<B, _, _>(
            ops.parents,
            ops.node,
            grads,
            |grad| B::kernel_grid_sample_source_backward(source, grid, grad),
            |grad| B::kernel_grid_sample_grid_backward(s2, g2, grad),
        );
    }
}

impl<B: Backend + GridKernels, C: CheckpointStrategy> GridKernels for Autodiff<B, C> {
    fn kernel_grid_sample(source: FloatTensor<Self>, grid: FloatTensor<Self>) -> FloatTensor<Self> {
        let prep = GridSampleBackward
            .prepare::<C>([source.node(), grid.node()])
            .compute_bound()
            .stateful();
        let (source, grid) = (source.into_primitive(), grid.into_primitive());
        let out = B::kernel_grid_sample(source.clone(), grid.clone());
        match prep {
            OpsKind::Tracked(prep) => prep.finish([source, grid], out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn kernel_grid_sample_source_backward(
        _source: FloatTensor<Self>,
        _grid: FloatTensor<Self>,
        _grad: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        panic!("the grid-sampling backward is not differentiable");
    }

    fn kernel_grid_sample_grid_backward(
        _source: FloatTensor<Self>,
        _grid: FloatTensor<Self>,
        _grad: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        panic!("the grid-sampling backward is not differentiable");
    }
}
