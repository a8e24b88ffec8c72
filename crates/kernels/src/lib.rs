//! Hand-written CPU kernels for the operations that dominate a training step, behind
//! backend-agnostic functions: on a flex device (with or without autodiff) they run here, on
//! every other device burn's own ops run, so model code calls one function everywhere.
//!
//! - [`conv2d`]: convolution with zero or reflection padding, forward and both gradients as one
//!   gemm each ([`conv_cpu`] has the formulation and why burn-flex's own path is slow); the wide
//!   3x3 stride-1 layers as Winograd F(2x2, 3x3) or F(4x4, 3x3), 16 or 36 smaller products with
//!   2.25x or 4x fewer multiply-adds, the forward's products through an AVX-512 kernel of their
//!   own where the CPU has it ([`winograd`]).
//! - [`batch_norm`]: training batch norm with its ReLU fused, in three passes forward and two
//!   backward ([`norm_cpu`]); [`elu`]: one pass each way.
//! - [`max_pool2d_module`] and [`upsample_cat`] (the decoder's nearest x2 upsampling with its
//!   skip concatenated): one pass each way ([`pool_cpu`]).
//! - [`adam_step`]: an Adam / AdamW parameter update in one in-place pass ([`adam_cpu`]).
//! - [`ssim_dissimilarity`]: Monodepth2's SSIM of an image against a target's terms, one pass
//!   each way ([`ssim_cpu`]); [`photometric_error`] the whole `α·SSIM + (1 − α)·L1` error.
//! - [`grid_sample_border`]: bilinear, border-padded, corner-aligned grid sampling (the inverse
//!   warp's sampler), one pass each way ([`grid_cpu`]).
//!
//! `BASEBOOST_KERNELS=burn` in the environment (or [`set_enabled`]) switches the flex kernels off,
//! which is how benchmarks compare both paths in one binary.

// Every unsafe block states why it is sound.
#![deny(clippy::undocumented_unsafe_blocks)]
use std::sync::atomic::{AtomicU8, Ordering};

use burn::backend::{Dispatch, DispatchDevice};
use burn::nn::conv::Conv2d;
use burn::nn::pool::MaxPool2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::DType;
use burn::tensor::activation;
use burn::tensor::module;
use burn::tensor::ops::{
    ConvOptions, GridSampleOptions, GridSamplePaddingMode, InterpolateMode, InterpolateOptions,
    PadMode,
};

pub mod adam_cpu;
mod adam_ext;
pub mod conv_cpu;
mod conv_ext;
mod conv_single;
mod flex_io;
pub mod grid_cpu;
mod grid_ext;
pub mod norm_cpu;
mod norm_ext;
pub mod op_clock;
pub mod pool_cpu;
mod pool_ext;
mod simd;
pub mod ssim_cpu;
mod ssim_ext;
pub mod winograd;

pub use adam_cpu::AdamHyper;
pub use adam_ext::AdamKernels;
pub use conv_cpu::Padding;
pub use conv_ext::ConvKernels;
pub use grid_ext::GridKernels;
pub use norm_ext::NormKernels;
pub use pool_cpu::PoolWindow;
pub use pool_ext::PoolKernels;
pub use ssim_ext::SsimKernels;

/// 0 = not read yet, 1 = on, 2 = off.
static ENABLED: AtomicU8 = AtomicU8::new(0);

thread_local! {
    /// Set inside [`with_burn_ops`]: this thread uses burn's own ops whatever the process says.
    static BURN_OPS_HERE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether flex devices use these kernels (default yes; `BASEBOOST_KERNELS=burn` says no, and so
/// does [`with_burn_ops`] on its thread).
pub fn enabled() -> bool {
    if BURN_OPS_HERE.with(std::cell::Cell::get) {
        return false;
    }
    match ENABLED.load(Ordering::Relaxed) {
        1 => true,
        2 => false,
        _ => {
            let on = std::env::var("BASEBOOST_KERNELS").as_deref() != Ok("burn");
            ENABLED.store(if on { 1 } else { 2 }, Ordering::Relaxed);
            on
        }
    }
}

/// Turns the flex kernels on or off for the whole process (benchmarks compare both).
pub fn set_enabled(on: bool) {
    ENABLED.store(if on { 1 } else { 2 }, Ordering::Relaxed);
}

/// Runs `f` with burn's own ops on flex devices, on this thread only. Every call that picks an
/// implementation (forward, and the backward pass it records) runs on the caller's thread, so
/// tests check burn's path on the CPU beside the kernels' without touching other tests' threads.
pub fn with_burn_ops<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            BURN_OPS_HERE.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(BURN_OPS_HERE.with(|c| c.replace(true)));
    f()
}

/// A convolution's hyper-parameters (groups 1 or more, as burn's [`ConvOptions`]) and padding mode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Conv2dSpec {
    /// Stride (rows, columns).
    pub stride: [usize; 2],
    /// Padding as (begin, end) for rows and columns.
    pub padding: [(usize, usize); 2],
    /// Dilation (rows, columns).
    pub dilation: [usize; 2],
    /// Groups.
    pub groups: usize,
    /// What the padding reads.
    pub mode: Padding,
}

impl Conv2dSpec {
    fn options(&self) -> ConvOptions<2> {
        ConvOptions::new_with_padding(self.stride, self.padding, self.dilation, self.groups)
    }
}

fn on_flex(device: &Device) -> bool {
    matches!(
        device.clone().inner().as_dispatch(),
        DispatchDevice::Flex(_)
    )
}

/// 2-D convolution (cross-correlation, as PyTorch's `conv2d`), with zero or reflection padding.
///
/// Reflection padding equals `F.pad(x, mode="reflect")` followed by an unpadded convolution.
/// On flex, f32, groups 1, this runs [`conv_cpu`]; otherwise burn's `conv2d` (after burn's
/// reflection `pad` where asked).
///
/// # Shapes
/// `x` `[B, c_in, H, W]`, `weight` `[c_out, c_in / groups, kh, kw]`, `bias` `[c_out]` ->
/// `[B, c_out, out_h, out_w]`, `out = (H + pad_begin + pad_end - dilation·(kh - 1) - 1) / stride + 1`.
pub fn conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    spec: &Conv2dSpec,
) -> Tensor<4> {
    let reflect = spec.mode == Padding::Reflect;
    let fast = enabled()
        && spec.groups == 1
        && x.dtype() == DType::F32
        && weight.dtype() == DType::F32
        && on_flex(&x.device())
        && conv_ext::geometry(&x.dims(), &weight.dims(), &spec.options(), reflect).supported();
    if fast {
        let (x, weight, options) = (x.into_dispatch(), weight.into_dispatch(), spec.options());
        let out = match bias {
            Some(b) => <Dispatch as ConvKernels>::kernel_conv2d_bias(
                x,
                weight,
                b.into_dispatch(),
                options,
                reflect,
            ),
            None => <Dispatch as ConvKernels>::kernel_conv2d(x, weight, options, reflect),
        };
        return Tensor::from_dispatch(out);
    }
    match spec.mode {
        Padding::Zeros => module::conv2d(x, weight, bias, spec.options()),
        Padding::Reflect => {
            let [(t, b), (l, r)] = spec.padding;
            let valid = Conv2dSpec {
                padding: [(0, 0), (0, 0)],
                mode: Padding::Zeros,
                ..spec.clone()
            };
            module::conv2d(
                x.pad((l, r, t, b), PadMode::Reflect),
                weight,
                bias,
                valid.options(),
            )
        }
    }
}

/// `conv.forward(x)` through [`conv2d`], or, with `reflect = Some(p)`, `conv.forward` of `x`
/// reflection-padded by `p` on every side (the module's own padding must then be `Valid`).
///
/// # Shapes
/// `[B, c_in, H, W]` -> `[B, c_out, out_h, out_w]` as the module computes it.
pub fn conv2d_module(conv: &Conv2d, x: Tensor<4>, reflect: Option<usize>) -> Tensor<4> {
    let padding = match (&conv.padding, reflect) {
        (PaddingConfig2d::Valid, Some(p)) => [(p, p), (p, p)],
        (PaddingConfig2d::Valid, None) => [(0, 0), (0, 0)],
        (PaddingConfig2d::Explicit(t, l, b, r), None) => [(*t, *b), (*l, *r)],
        // `Same` depends on the input size, and reflection over an explicit padding is not a
        // configuration any network here uses: burn's module handles both.
        (_, Some(p)) => return conv.forward(x.pad((p, p, p, p), PadMode::Reflect)),
        (_, None) => return conv.forward(x),
    };
    let spec = Conv2dSpec {
        stride: conv.stride,
        padding,
        dilation: conv.dilation,
        groups: conv.groups,
        mode: if reflect.is_some() {
            Padding::Reflect
        } else {
            Padding::Zeros
        },
    };
    conv2d(
        x,
        conv.weight.val(),
        conv.bias.as_ref().map(|b| b.val()),
        &spec,
    )
}

/// Whether `x` takes the kernels' path: switched on, f32, on a flex device.
fn fast_f32<const D: usize>(x: &Tensor<D>) -> bool {
    enabled() && x.dtype() == DType::F32 && on_flex(&x.device())
}

/// `relu(bn.forward(x))` if `relu`, else `bn.forward(x)`: batch statistics when `x` is on an
/// autodiff device and the layer is training, the running statistics otherwise (on flex without
/// autodiff as one fused multiply-add pass). The running averages are updated as PyTorch does
/// (momentum, and the *unbiased* batch variance `n / (n − 1)` times the biased one that
/// normalises the batch, `n = B·H·W`); burn's own `BatchNorm::forward` stores the biased one.
///
/// # Shapes
/// `[B, C, H, W]` -> `[B, C, H, W]`.
pub fn batch_norm(bn: &BatchNorm, x: Tensor<4>, relu: bool) -> Tensor<4> {
    let b = x.dims()[0];
    batch_norm_groups(bn, x, &[b], relu)
}

/// [`batch_norm`] with the batch cut into groups of consecutive samples (`groups` holds each
/// group's sample count), each normalised by its own statistics in training: the output equals
/// one call per group, and the running averages take one update per group, in group order, as
/// they would from separate passes. This is how several small passes of one network (the pose
/// network on each frame pair) run as one. Outside training the groups change nothing.
///
/// # Panics
/// If `groups` is empty, holds a 0 or does not sum to `B`.
///
/// # Shapes
/// `[B, C, H, W]` -> `[B, C, H, W]`.
pub fn batch_norm_groups(bn: &BatchNorm, x: Tensor<4>, groups: &[usize], relu: bool) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    assert!(
        !groups.is_empty() && groups.iter().all(|&n| n > 0) && groups.iter().sum::<usize>() == b,
        "batch-norm groups {groups:?} do not cut the batch of {b}"
    );
    let autodiff = x.device().is_autodiff();
    let training = autodiff && bn.training.is_enabled();
    if !autodiff && fast_f32(&x) {
        // Inference: the running statistics folded into one multiply-add per element.
        let device = x.device();
        let std = bn
            .running_var
            .value_sync()
            .to_device(&device)
            .add_scalar(bn.epsilon)
            .sqrt();
        let scale = bn.gamma.val().to_device(&device).div(std);
        let shift = bn.beta.val().to_device(&device)
            - bn.running_mean.value_sync().to_device(&device) * scale.clone();
        return Tensor::from_dispatch(<Dispatch as NormKernels>::kernel_scale_shift(
            x.into_dispatch(),
            scale.into_dispatch(),
            shift.into_dispatch(),
            relu,
        ));
    }
    if !training {
        let y = bn.forward(x);
        return if relu { activation::relu(y) } else { y };
    }
    let device = x.device();
    // Statistics `[G, C]`, one row per group.
    let (y, mean, var) = if fast_f32(&x) {
        let (y, mean, var) = <Dispatch as NormKernels>::kernel_batch_norm_train(
            x.into_dispatch(),
            bn.gamma.val().into_dispatch(),
            bn.beta.val().into_dispatch(),
            groups.to_vec(),
            bn.epsilon,
            relu,
        );
        (
            Tensor::<4>::from_dispatch(y),
            Tensor::<2>::from_dispatch(mean),
            Tensor::<2>::from_dispatch(var),
        )
    } else if groups.len() == 1 {
        let r = module::batch_norm_train(x, bn.gamma.val(), bn.beta.val(), bn.epsilon);
        let y = if relu {
            activation::relu(r.output)
        } else {
            r.output
        };
        (y, r.mean.unsqueeze::<2>(), r.variance.unsqueeze::<2>())
    } else {
        grouped_batch_norm_ops(bn, x, groups, [b, c, h, w], relu)
    };
    let m = bn.momentum;
    let (mut running_mean, mut running_var) = (
        bn.running_mean.value_sync().to_device(&device),
        bn.running_var.value_sync().to_device(&device),
    );
    let channels = running_mean.dims()[0];
    for (g, &samples) in groups.iter().enumerate() {
        let n = (samples * h * w) as f64;
        // PyTorch refuses one value per channel in training; the biased variance (0) is kept then.
        let unbiased = if n > 1.0 { n / (n - 1.0) } else { 1.0 };
        let row = |t: &Tensor<2>| t.clone().narrow(0, g, 1).reshape([channels]).detach();
        running_mean = running_mean.mul_scalar(1.0 - m) + row(&mean).mul_scalar(m);
        running_var = running_var.mul_scalar(1.0 - m) + row(&var).mul_scalar(m * unbiased);
    }
    bn.running_mean.update(running_mean.detach());
    bn.running_var.update(running_var.detach());
    y
}

/// Training batch norm per group with burn's ops, for every backend without the kernels: the
/// group sums as products with a `[G, B]` membership matrix, so that autodiff sees whole-batch
/// ops (a `narrow` per group would make every group's gradient a zero-padded copy of the
/// batch).
///
/// # Shapes
/// `x` `[B, C, H, W]` -> (`[B, C, H, W]`, mean `[G, C]`, biased variance `[G, C]`).
fn grouped_batch_norm_ops(
    bn: &BatchNorm,
    x: Tensor<4>,
    groups: &[usize],
    [b, c, h, w]: [usize; 4],
    relu: bool,
) -> (Tensor<4>, Tensor<2>, Tensor<2>) {
    let device = x.device();
    let mut member = vec![0.0f32; groups.len() * b];
    let mut first = 0;
    for (g, &n) in groups.iter().enumerate() {
        member[g * b + first..g * b + first + n].fill(1.0 / (n * h * w) as f32);
        first += n;
    }
    // `[G, B]` with 1/(n_g·H·W) where sample b is in group g: the product of a `[B, C]` of
    // per-sample sums gives the group means.
    let average = Tensor::<2>::from_data(
        burn::tensor::TensorData::new(member, [groups.len(), b]),
        &device,
    );
    let spread = average.clone().greater_elem(0.0).float().transpose();
    let per_sample = |group: Tensor<2>| spread.clone().matmul(group).reshape([b, c, 1, 1]);
    let sums = |t: Tensor<4>| t.sum_dim(3).sum_dim(2).reshape([b, c]);
    let mean = average.clone().matmul(sums(x.clone()));
    let centred = x - per_sample(mean.clone());
    let var = average.matmul(sums(centred.clone().powi_scalar(2)));
    let inv_std = per_sample(var.clone().add_scalar(bn.epsilon).sqrt().recip());
    let y = centred * inv_std * bn.gamma.val().reshape([1, c, 1, 1])
        + bn.beta.val().reshape([1, c, 1, 1]);
    let y = if relu { activation::relu(y) } else { y };
    (y, mean, var)
}

/// ELU with α = 1 (`nn.ELU()`), as burn's `elu(x, 1.0)`.
///
/// # Shapes
/// any -> the same.
pub fn elu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !fast_f32(&x) {
        return activation::elu(x, 1.0);
    }
    Tensor::from_dispatch(<Dispatch as NormKernels>::kernel_elu(x.into_dispatch()))
}

/// `pool.forward(x)`; on flex, f32, with explicit symmetric padding, dilation 1 and floor mode
/// (the ResNet stem's pool), one pass each way through [`pool_cpu`].
///
/// # Shapes
/// `[B, C, H, W]` -> `[B, C, out_h, out_w]` as the module computes it.
pub fn max_pool2d_module(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    let window = match pool.padding {
        PaddingConfig2d::Explicit(t, l, b, r) if t == b && l == r => Some(PoolWindow {
            kernel: pool.kernel_size,
            stride: pool.stride,
            padding: [t, l],
        }),
        _ => None,
    }
    .filter(|win| {
        pool.dilation == [1, 1] && !pool.ceil_mode && win.out_hw([h, w]).is_some() && fast_f32(&x)
    });
    match window {
        Some(window) => Tensor::from_dispatch(<Dispatch as PoolKernels>::kernel_max_pool2d(
            x.into_dispatch(),
            window,
        )),
        None => pool.forward(x),
    }
}

/// `cat([F.interpolate(x, scale_factor=2, mode="nearest"), skip], 1)`, or the upsampling alone
/// without `skip`: one pass each way on flex, burn's `interpolate` and `cat` elsewhere.
///
/// # Shapes
/// `x` `[B, c_x, H, W]`, `skip` `[B, c_skip, 2H, 2W]` -> `[B, c_x + c_skip, 2H, 2W]`.
pub fn upsample_cat(x: Tensor<4>, skip: Option<Tensor<4>>) -> Tensor<4> {
    let [b, _, h, w] = x.dims();
    let fits = skip.as_ref().is_none_or(|s| {
        let [sb, _, sh, sw] = s.dims();
        (sb, sh, sw) == (b, 2 * h, 2 * w) && fast_f32(s)
    });
    if fits && fast_f32(&x) {
        let out = match skip {
            Some(s) => {
                <Dispatch as PoolKernels>::kernel_upsample_cat(x.into_dispatch(), s.into_dispatch())
            }
            None => <Dispatch as PoolKernels>::kernel_upsample(x.into_dispatch()),
        };
        return Tensor::from_dispatch(out);
    }
    let up = module::interpolate(
        x,
        InterpolateOptions::new(InterpolateMode::Nearest)
            .with_output_size([2 * h, 2 * w])
            .with_align_corners(false),
    );
    match skip {
        Some(s) => Tensor::cat(vec![up, s], 1),
        None => up,
    }
}

/// One Adam / AdamW step (PyTorch's formulas, [`adam_cpu::adam_step`]): returns the updated
/// parameter and moments. On flex, f32, one in-place pass; elsewhere burn's tensor ops.
///
/// # Shapes
/// `param`, `grad`, `m`, `v`: any, all equal -> three tensors of that shape.
pub fn adam_step<const D: usize>(
    param: Tensor<D>,
    grad: Tensor<D>,
    m: Tensor<D>,
    v: Tensor<D>,
    hyper: &AdamHyper,
) -> (Tensor<D>, Tensor<D>, Tensor<D>) {
    if fast_f32(&param) && grad.dtype() == DType::F32 {
        let (p, m, v) = <Dispatch as AdamKernels>::kernel_adam(
            param.into_dispatch(),
            grad.into_dispatch(),
            m.into_dispatch(),
            v.into_dispatch(),
            *hyper,
        );
        return (
            Tensor::from_dispatch(p),
            Tensor::from_dispatch(m),
            Tensor::from_dispatch(v),
        );
    }
    let t = i32::try_from(hyper.time).unwrap_or(i32::MAX);
    let (b1, b2) = (hyper.beta_1, hyper.beta_2);
    let m = m.mul_scalar(b1).add(grad.clone().mul_scalar(1.0 - b1));
    let v = v.mul_scalar(b2).add(grad.square().mul_scalar(1.0 - b2));
    let bc1 = 1.0 - b1.powi(t);
    let bc2_sqrt = (1.0 - b2.powi(t)).sqrt();
    let denom = v
        .clone()
        .sqrt()
        .div_scalar(bc2_sqrt)
        .add_scalar(hyper.epsilon);
    let update = m.clone().div(denom).mul_scalar(hyper.lr / bc1);
    let p = param.mul_scalar(1.0 - hyper.lr * hyper.weight_decay) - update;
    (p, m, v)
}

/// Whether the SSIM kernels take `x` against these target terms: flex, f32, every term of `x`'s
/// shape, planes at least 2x2 (the reflection padding).
fn ssim_kernel_fits(x: &Tensor<4>, terms: [&Tensor<4>; 4]) -> bool {
    let [_, _, h, w] = x.dims();
    let same = terms
        .iter()
        .all(|t| t.dims() == x.dims() && t.dtype() == DType::F32);
    fast_f32(x) && same && h >= 2 && w >= 2
}

/// Monodepth2's per-pixel SSIM dissimilarity of `x` against a target given by its image `y`, `μ_y`,
/// `μ_y² + C1` and `σ_y² + C2` (all data: no gradient flows to them), on flex in one pass each
/// way ([`ssim_cpu`]). `None` elsewhere (other backends, other dtypes, planes under 2x2): the
/// caller then composes it from tensor ops.
///
/// # Shapes
/// all `[B, C, H, W]` -> `[B, C, H, W]`.
pub fn ssim_dissimilarity(
    x: &Tensor<4>,
    y: &Tensor<4>,
    mu_y: &Tensor<4>,
    mean_term: &Tensor<4>,
    var_term: &Tensor<4>,
) -> Option<Tensor<4>> {
    if !ssim_kernel_fits(x, [y, mu_y, mean_term, var_term]) {
        return None;
    }
    Some(Tensor::from_dispatch(
        <Dispatch as SsimKernels>::kernel_ssim(
            x.clone().into_dispatch(),
            y.clone().into_dispatch(),
            mu_y.clone().into_dispatch(),
            mean_term.clone().into_dispatch(),
            var_term.clone().into_dispatch(),
        ),
    ))
}

/// Monodepth2's per-pixel photometric error of `x` against a target given by its SSIM terms (see
/// [`ssim_dissimilarity`]): `α·mean_c ssim + (1 − α)·mean_c |x − y|`, on flex in one pass each
/// way ([`ssim_cpu::photometric`]). `None` where [`ssim_dissimilarity`] is `None`.
///
/// # Shapes
/// all `[B, C, H, W]` -> `[B, 1, H, W]`.
pub fn photometric_error(
    x: &Tensor<4>,
    y: &Tensor<4>,
    mu_y: &Tensor<4>,
    mean_term: &Tensor<4>,
    var_term: &Tensor<4>,
    alpha: f32,
) -> Option<Tensor<4>> {
    if !ssim_kernel_fits(x, [y, mu_y, mean_term, var_term]) {
        return None;
    }
    Some(Tensor::from_dispatch(
        <Dispatch as SsimKernels>::kernel_photometric(
            x.clone().into_dispatch(),
            y.clone().into_dispatch(),
            mu_y.clone().into_dispatch(),
            mean_term.clone().into_dispatch(),
            var_term.clone().into_dispatch(),
            alpha,
        ),
    ))
}

/// `F.grid_sample(source, grid, "bilinear", "border", align_corners=True)`, differentiable with
/// respect to both inputs: on flex, f32, one pass each way ([`grid_cpu`]); elsewhere burn's
/// `grid_sample_2d`.
///
/// # Shapes
/// `source` `[B, C, Hs, Ws]`, `grid` `[B, H, W, 2]` (x, y in `[-1, 1]`) -> `[B, C, H, W]`.
pub fn grid_sample_border(source: Tensor<4>, grid: Tensor<4>) -> Tensor<4> {
    let [hs, ws] = [source.dims()[2], source.dims()[3]];
    if fast_f32(&source) && grid.dtype() == DType::F32 && hs > 0 && ws > 0 {
        return Tensor::from_dispatch(<Dispatch as GridKernels>::kernel_grid_sample(
            source.into_dispatch(),
            grid.into_dispatch(),
        ));
    }
    let options = GridSampleOptions::new(InterpolateMode::Bilinear)
        .with_padding_mode(GridSamplePaddingMode::Border)
        .with_align_corners(true);
    source.grid_sample_2d(grid, options)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_burn_ops_switches_the_calling_thread_only() {
        let x = Tensor::<1>::zeros([4], &Device::flex());
        let before = fast_f32(&x);
        let (inside, other_thread) = with_burn_ops(|| {
            let y = x.clone();
            let other = std::thread::spawn(move || fast_f32(&y));
            (fast_f32(&x), other.join().expect("the other thread"))
        });
        assert!(!inside, "with_burn_ops left the kernels on");
        assert_eq!(other_thread, before, "with_burn_ops reached another thread");
        assert_eq!(
            fast_f32(&x),
            before,
            "with_burn_ops did not restore the switch"
        );
    }
}
