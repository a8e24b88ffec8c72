//! The depth and pose networks as `eval`, `infer`, `baselines` and `ablation` run them: where the
//! weights are (`--weights` and the size flags), the loaded network at its input size, and images
//! stacked into a batch.

use std::path::{Path, PathBuf};

use anyhow::bail;
use burn::prelude::*;
use burn::tensor::TensorData;
use data::{Image, Rgb8};
use eval::DepthMap;
use model::{Backbone, DepthModel, PoseNet, PoseNetConfig};
use train::{Net, WeightsFormat};

use crate::backend::Backend;
use crate::weights_layout::{WeightsLayout, layout, md2_extras};

/// Network input size when neither the weights nor the flags give one (Monodepth2's 640 x 192).
const DEFAULT_SIZE: (usize, usize) = (640, 192);
/// Default ResNet width of a bare `.bpk` file with no `config.toml` beside it.
const DEFAULT_BASE_WIDTH: usize = 64;

/// Where the weights are and how to run them (shared by `eval` and `infer`).
#[derive(clap::Args, Debug, Clone)]
pub struct WeightsArgs {
    /// MD2/BBD weights folder, run folder (`config.toml` + `depth.bpk`) or a depth `.bpk` file.
    #[arg(long)]
    pub weights: PathBuf,
    /// Network input height (default: the weights' own size, else 192).
    #[arg(long)]
    pub height: Option<usize>,
    /// Network input width (default: the weights' own size, else 640).
    #[arg(long)]
    pub width: Option<usize>,
    /// ResNet width of a bare `.bpk` file (default: `config.toml` beside it, else 64).
    #[arg(long)]
    pub base_width: Option<usize>,
    /// Backend to run on.
    #[arg(long, value_enum, default_value = "flex")]
    pub backend: Backend,
}

/// A loaded depth network and its input size.
pub(crate) struct DepthPredictor {
    net: DepthModel,
    device: Device,
    /// Network input width.
    pub width: usize,
    /// Network input height.
    pub height: usize,
    /// Whether the weights say they were trained with stereo pairs (`None`: they do not say).
    pub stereo: Option<bool>,
}

/// The network input size: the flags, else the weights' own size, else Monodepth2's; each side
/// checked as training checks it.
fn checked_size(w: &WeightsArgs, stored: Option<(usize, usize)>) -> anyhow::Result<(usize, usize)> {
    let (sw, sh) = stored.unwrap_or(DEFAULT_SIZE);
    let (width, height) = (w.width.unwrap_or(sw), w.height.unwrap_or(sh));
    for (side, name) in [(width, "width"), (height, "height")] {
        if let Some(problem) = model::input_side_problem(side) {
            bail!("network {name} {problem}");
        }
    }
    Ok((width, height))
}

/// Refuses a ResNet width outside what a config may hold, before a network of it is built (0
/// would panic, 100000 allocate hundreds of GB).
fn check_base_width(file: &Path, base: usize) -> anyhow::Result<()> {
    if !(1..=train::config::MAX_BASE_WIDTH).contains(&base) {
        anyhow::bail!(
            "{}: base width {base} is outside 1..={} (64 is ResNet-18)",
            file.display(),
            train::config::MAX_BASE_WIDTH
        );
    }
    Ok(())
}

impl DepthPredictor {
    /// Loads the depth network named by `w`.
    pub(crate) fn load(w: &WeightsArgs) -> anyhow::Result<Self> {
        let device = w.backend.device()?;
        let (net, stored, stereo) = match layout(&w.weights)? {
            WeightsLayout::Md2(dir) => {
                let net = DepthModel::load_folder(&dir, &device)?;
                let extras = md2_extras(&model::weights::md2_file(&dir, "encoder"));
                (net, extras.size, extras.stereo)
            }
            WeightsLayout::Burnpack { run, file, config } => {
                let file = file.unwrap_or_else(|| run.weights(Net::Depth, WeightsFormat::Burnpack));
                let base = w
                    .base_width
                    .or(config.as_ref().map(|c| c.model.base_width))
                    .unwrap_or(DEFAULT_BASE_WIDTH);
                check_base_width(&file, base)?;
                let backbone = config
                    .as_ref()
                    .map_or(Backbone::Resnet18, |c| c.model.backbone);
                let mut net = DepthModel::init(backbone, base, &device);
                run.verify_weights(&file)?;
                model::weights::load_burnpack(&mut net, &file, "depth network")?;
                let stereo = config.as_ref().map(|c| c.method.stereo);
                (net, config.map(|c| (c.data.width, c.data.height)), stereo)
            }
        };
        let (width, height) = checked_size(w, stored)?;
        Ok(Self {
            net,
            device,
            width,
            height,
            stereo,
        })
    }

    /// A predictor of an already loaded network (a checkpoint's) taking `width x height` images.
    pub(crate) fn from_model(net: DepthModel, device: Device, width: usize, height: usize) -> Self {
        Self {
            net,
            device,
            width,
            height,
            stereo: None,
        }
    }

    /// The image at the network size (PIL-exact Lanczos, as Monodepth2 resizes).
    pub(crate) fn prepare(&self, rgb: &Rgb8) -> Image {
        if rgb.width == self.width && rgb.height == self.height {
            rgb.to_image()
        } else {
            data::lanczos::resize_lanczos(rgb, self.width, self.height).to_image()
        }
    }

    /// Scaled disparity (Monodepth2 `disp_to_depth` with depth range 0.1..100) of each image.
    ///
    /// # Shapes
    /// Each image `[3, height, width]` in [0, 1] -> each map `[height, width]`.
    pub(crate) fn predict(&self, images: &[&Image]) -> anyhow::Result<Vec<DepthMap>> {
        let (w, h) = (self.width, self.height);
        let mut buf = Vec::with_capacity(images.len() * 3 * w * h);
        for im in images {
            if im.width != w || im.height != h {
                bail!(
                    "image is {} x {}, the network takes {w} x {h}",
                    im.width,
                    im.height
                );
            }
            buf.extend_from_slice(&im.data);
        }
        let x = Tensor::<4>::from_data(TensorData::new(buf, [images.len(), 3, h, w]), &self.device);
        let disp = self.net.forward(x).swap_remove(0);
        let (scaled, _) = model::disp_to_depth(disp, model::MIN_DEPTH, model::MAX_DEPTH);
        let v = scaled
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("reading the prediction: {e:?}"))?;
        v.chunks(w * h)
            .map(|c| Ok(DepthMap::new("prediction", w, h, c.to_vec())?))
            .collect()
    }
}

/// Loads the pose network of `w` and the depth network's input size.
pub(crate) fn load_pose(
    w: &WeightsArgs,
    device: &Device,
) -> anyhow::Result<(PoseNet, (usize, usize))> {
    let (net, stored) = match layout(&w.weights)? {
        WeightsLayout::Md2(dir) => (
            model::weights::load_md2_pose(&dir, device)?,
            md2_extras(&model::weights::md2_file(&dir, "encoder")).size,
        ),
        WeightsLayout::Burnpack { run, file, config } => {
            let depth = run.weights(Net::Depth, WeightsFormat::Burnpack);
            let file = match file {
                // The depth file of a run names the run: its pose network is beside it.
                Some(f) if f.file_name() == depth.file_name() => {
                    run.weights(Net::Pose, WeightsFormat::Burnpack)
                }
                Some(f) => f,
                None => run.weights(Net::Pose, WeightsFormat::Burnpack),
            };
            let base = w
                .base_width
                .or(config.as_ref().map(|c| c.model.base_width))
                .unwrap_or(DEFAULT_BASE_WIDTH);
            check_base_width(&file, base)?;
            let mut net = PoseNetConfig::new().with_base_width(base).init(device);
            run.verify_weights(&file)?;
            model::weights::load_burnpack(&mut net, &file, "pose network")?;
            (net, config.map(|c| (c.data.width, c.data.height)))
        }
    };
    Ok((net, checked_size(w, stored)?))
}

/// Network-size images as one batch.
///
/// # Shapes
/// `N` images `[3, H, W]` (all the same size) -> `[N, 3, H, W]`.
pub(crate) fn stack_images(images: &[&Image], device: &Device) -> Tensor<4> {
    let (w, h) = (images[0].width, images[0].height);
    let mut buf = Vec::with_capacity(images.len() * 3 * w * h);
    for im in images {
        buf.extend_from_slice(&im.data);
    }
    Tensor::<4>::from_data(TensorData::new(buf, [images.len(), 3, h, w]), device)
}
