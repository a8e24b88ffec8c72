//! Validation and test scoring on a split with ground truth, by the dataset's protocol
//! ([`ScoreRules`]):
//!
//! - KITTI: the projected velodyne ground truth with the Garg crop and 1e-3..80 m, as
//!   Monodepth2's `val()` and `evaluate_depth.py` do; median scaling, except the end-of-run test
//!   of a run trained with stereo, whose scale is known (Monodepth2's `--eval_stereo`: × 5.4).
//! - The synthetic world: its exact dense ground truth (written as improved-GT maps) with the
//!   Eigen-benchmark rules (`gt > 0`, no crop, clamp to 80 m), median scaling.
//!
//! The score of the best constant prediction (a flat disparity, which median scaling turns into
//! the per-image GT median) is computed with median scaling as the floor a useful model must
//! beat. An image of the split without ground truth is an error naming its file.

use std::path::Path;

use crate::config::{DatasetKind, TrainConfig};
use burn::prelude::*;
use burn::tensor::TensorData;
use data::gt_export::{GtSource, collect_gt};
use data::{Dataset, DatasetConfig, FrameId, FrameRequest};
use eval::{
    DepthMap, EigenMetrics, KittiProtocol, KittiSplit, Scaling, evaluate_kitti_image,
    summarize_kitti,
};
use model::DepthModel;

use crate::collapse::{DispSignals, at_floor, disp_signals};
use crate::error::{Result, TrainError};

/// Scores of a split.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SplitScore {
    /// Images evaluated.
    pub images: usize,
    /// Mean per-image metrics of the network.
    pub model: EigenMetrics,
    /// Mean per-image metrics of the best constant prediction (median-scaled).
    pub constant_floor: EigenMetrics,
    /// The protocol, as the eval crate names it.
    pub protocol: String,
    /// Collapse signals of the network's predictions over the images scored.
    #[serde(flatten)]
    pub signals: DispSignals,
    /// The network's scaled disparity of the split's first [`PREVIEWS`] images (`[h, w]`
    /// each), for the run's TensorBoard images; not written to JSON.
    #[serde(skip)]
    pub previews: Vec<DepthMap>,
}

/// How many of a split's first predictions a [`SplitScore`] keeps.
pub const PREVIEWS: usize = 3;

impl SplitScore {
    /// The scores without the preview maps (what `metrics.jsonl` keeps).
    pub fn without_previews(&self) -> Self {
        Self {
            images: self.images,
            model: self.model,
            constant_floor: self.constant_floor,
            protocol: self.protocol.clone(),
            signals: self.signals,
            previews: Vec::new(),
        }
    }

    /// Whether the network's AbsRel sits at the constant floor ([`crate::collapse::at_floor`]).
    pub fn at_floor(&self) -> bool {
        at_floor(self.model.abs_rel, self.constant_floor.abs_rel)
    }
}

/// Which ground truth and which evaluation rules score a split.
#[derive(Debug, Clone)]
pub struct ScoreRules {
    /// The ground truth read for each image.
    pub gt: GtSource,
    /// Mask, crop, depth range and scaling.
    pub protocol: KittiProtocol,
}

impl ScoreRules {
    /// The rules of `config`'s dataset, for per-epoch validation (`test = false`) or the
    /// end-of-run test.
    pub fn for_run(config: &TrainConfig, test: bool) -> Self {
        match config.data.dataset {
            DatasetKind::Kitti => {
                let scaling = if test && config.method.stereo {
                    Scaling::Stereo
                } else {
                    Scaling::Median
                };
                Self {
                    gt: GtSource::Velodyne,
                    protocol: KittiProtocol::md2(KittiSplit::Eigen, scaling),
                }
            }
            DatasetKind::Synthetic => Self {
                gt: GtSource::Improved,
                protocol: KittiProtocol::md2(KittiSplit::EigenBenchmark, Scaling::Median),
            },
        }
    }
}

/// Runs `net` (in eval mode, on `device`) over `split` of the KITTI-layout tree `root` and scores
/// it by `rules`; `limit` caps the number of images (validation during training).
#[allow(clippy::too_many_arguments)]
pub fn score_split(
    net: &DepthModel,
    root: &Path,
    split: &Path,
    rules: &ScoreRules,
    (width, height): (usize, usize),
    depth_range: (f32, f32),
    limit: Option<usize>,
    device: &Device,
) -> Result<SplitScore> {
    let dataset = Dataset::new(root, split, DatasetConfig::eval(width, height))?;
    let gt = collect_gt(root, split, rules.gt)?;
    let protocol = rules.protocol.clone();
    let floor_protocol = KittiProtocol {
        scaling: Scaling::Median,
        ..rules.protocol.clone()
    };
    let n = limit.map_or(dataset.len(), |l| l.min(dataset.len()));
    if n == 0 {
        return Err(TrainError::Config(format!(
            "{}: the split is empty",
            split.display()
        )));
    }
    let request = FrameRequest {
        offsets: vec![0],
        stereo: false,
    };
    let mut model_results = Vec::with_capacity(n);
    let mut floor_results = Vec::with_capacity(n);
    let mut signals = Vec::with_capacity(n);
    let mut previews = Vec::with_capacity(PREVIEWS);
    for i in 0..n {
        let sample = dataset.sample(i, &request, 0)?;
        let frame = sample
            .frame(FrameId::Offset(0))
            .ok_or_else(|| TrainError::Config(format!("{}: target frame missing", sample.line)))?;
        let img = &frame.color[0];
        let x = Tensor::<4>::from_data(
            TensorData::new(img.data.clone(), [1, 3, img.height, img.width]),
            device,
        );
        let disp = net.forward(x).swap_remove(0);
        signals.push((
            disp_signals(disp.clone(), depth_range.0, depth_range.1),
            1.0,
        ));
        let (scaled, _) = model::disp_to_depth(disp, depth_range.0, depth_range.1);
        let values = scaled
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| TrainError::Config(format!("{e:?}")))?;
        let id = sample.line.to_string();
        let map = |v: Vec<f32>| DepthMap::new("prediction", img.width, img.height, v);
        if previews.len() < PREVIEWS {
            previews.push(map(values.clone())?);
        }
        let gt_map = &gt.depths[i];
        model_results.push(evaluate_kitti_image(&id, &map(values)?, gt_map, &protocol)?);
        let flat = map(vec![1.0; img.width * img.height])?;
        floor_results.push(evaluate_kitti_image(&id, &flat, gt_map, &floor_protocol)?);
    }
    let model = summarize_kitti(&protocol, model_results).mean;
    let constant_floor = summarize_kitti(&floor_protocol, floor_results).mean;
    Ok(SplitScore {
        images: n,
        model,
        constant_floor,
        protocol: protocol.describe(),
        signals: DispSignals::weighted_mean(&signals),
        previews,
    })
}
