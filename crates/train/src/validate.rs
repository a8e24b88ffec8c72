//! Validation and test scoring on a split with ground truth: the depth network's disparity,
//! median-scaled, against the KITTI improved-GT maps, through the eval crate's `md2` protocol
//! (Eigen-benchmark rules: `gt > 0`, no crop, clamp to 80 m). The score of the best constant
//! prediction (a flat disparity, which median scaling turns into the per-image GT median) is
//! computed the same way as the floor a useful model must beat.

use std::path::Path;

use burn::prelude::*;
use burn::tensor::TensorData;
use data::gt_export::{GtSource, collect_gt};
use data::{Dataset, DatasetConfig, FrameId, FrameRequest};
use eval::{
    DepthMap, EigenMetrics, KittiProtocol, KittiSplit, Scaling, evaluate_kitti_image,
    summarize_kitti,
};
use model::DepthModel;

use crate::error::{Result, TrainError};

/// Scores of a split.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SplitScore {
    /// Images evaluated.
    pub images: usize,
    /// Mean per-image metrics of the network.
    pub model: EigenMetrics,
    /// Mean per-image metrics of the best constant prediction (median-scaled).
    pub constant_floor: EigenMetrics,
    /// The protocol, as the eval crate names it.
    pub protocol: String,
}

/// Runs `net` (in eval mode, on `device`) over `split` of the KITTI-layout tree `root` and scores
/// it; `limit` caps the number of images (validation during training).
pub fn score_split(
    net: &DepthModel,
    root: &Path,
    split: &Path,
    (width, height): (usize, usize),
    depth_range: (f32, f32),
    limit: Option<usize>,
    device: &Device,
) -> Result<SplitScore> {
    let dataset = Dataset::new(root, split, DatasetConfig::eval(width, height))?;
    let gt = collect_gt(root, split, GtSource::Improved)?;
    let protocol = KittiProtocol::md2(KittiSplit::EigenBenchmark, Scaling::Median);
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
        let (scaled, _) = model::disp_to_depth(disp, depth_range.0, depth_range.1);
        let values = scaled
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| TrainError::Config(format!("{e:?}")))?;
        let id = sample.line.to_string();
        let map = |v: Vec<f32>| DepthMap::new("prediction", img.width, img.height, v);
        let g = &gt.depths[i];
        let gt_map = DepthMap::new("ground truth", g.width, g.height, g.data.clone())?;
        model_results.push(evaluate_kitti_image(
            &id,
            &map(values)?,
            &gt_map,
            &protocol,
        )?);
        let flat = map(vec![1.0; img.width * img.height])?;
        floor_results.push(evaluate_kitti_image(&id, &flat, &gt_map, &protocol)?);
    }
    let model = summarize_kitti(&protocol, model_results).mean;
    let constant_floor = summarize_kitti(&protocol, floor_results).mean;
    Ok(SplitScore {
        images: n,
        model,
        constant_floor,
        protocol: protocol.describe(),
    })
}
