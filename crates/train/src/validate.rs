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

/// What scoring a split needs besides the network: where the split is, its rules, the network's
/// input size and depth range, and how many images to score.
#[derive(Debug, Clone)]
pub struct Scoring<'a> {
    /// The KITTI-layout tree.
    pub root: &'a Path,
    /// The split file.
    pub split: &'a Path,
    /// Ground truth and protocol.
    pub rules: ScoreRules,
    /// Network input `(width, height)`.
    pub size: (usize, usize),
    /// `(min_depth, max_depth)` of the disparity-to-depth conversion (m).
    pub depth_range: (f32, f32),
    /// At most this many images (`None`: the whole split).
    pub limit: Option<usize>,
}

impl<'a> Scoring<'a> {
    /// A run's validation: its validation split, `run.val_images` of it.
    pub fn validation(config: &'a TrainConfig) -> Self {
        Self::of(config, &config.data.val_split, false, config.run.val_images)
    }

    /// A run's end-of-run test on its whole test split (`None` when it names none).
    pub fn test(config: &'a TrainConfig) -> Option<Self> {
        let split = config.data.test_split.as_ref()?;
        Some(Self::of(config, split, true, None))
    }

    fn of(config: &'a TrainConfig, split: &'a Path, test: bool, limit: Option<usize>) -> Self {
        let (d, l) = (&config.data, &config.loss);
        Self {
            root: &d.root,
            split,
            rules: ScoreRules::for_run(config, test),
            size: (d.width, d.height),
            depth_range: (l.min_depth as f32, l.max_depth as f32),
            limit,
        }
    }
}

/// Runs `net` (in eval mode, on `device`) over the split `s` names and scores it by its rules.
pub fn score_split(net: &DepthModel, s: &Scoring<'_>, device: &Device) -> Result<SplitScore> {
    let (root, split, rules, depth_range) = (s.root, s.split, &s.rules, s.depth_range);
    let (width, height) = s.size;
    let dataset = Dataset::new(root, split, DatasetConfig::eval(width, height))?;
    let gt = collect_gt(root, split, rules.gt)?;
    let protocol = rules.protocol.clone();
    let floor_protocol = KittiProtocol {
        scaling: Scaling::Median,
        ..rules.protocol.clone()
    };
    let n = s.limit.map_or(dataset.len(), |l| l.min(dataset.len()));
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
