//! KITTI Eigen evaluation: the `md2` and `bbd` protocol presets (docs/reference.md §1.8, §2; docs/decisions.md D8).
//!
//! Per image: resize the predicted disparity to the GT size (OpenCV bilinear), invert to depth,
//! mask the GT (range `(1e-3, 80)` plus the Garg crop, or MD2's `gt > 0` for the improved GT),
//! scale (median / ×5.4 / none), clamp to `[1e-3, 80]`, compute the seven metrics; the split's
//! numbers are the mean of the per-image metrics.

use serde::{Deserialize, Serialize};

use crate::depth_map::DepthMap;
use crate::error::{EvalError, Result};
use crate::image_metrics::{EigenMetrics, eigen_metrics, median_f32};
use crate::resize::resize_linear;
use crate::scaling::{Scaling, apply_scaling, clamp_depth};
use crate::table::{Cell, MetricsTable};

/// Minimum evaluated depth (m).
pub const KITTI_MIN_DEPTH: f32 = 1e-3;
/// Maximum evaluated depth (m).
pub const KITTI_MAX_DEPTH: f32 = 80.0;
/// Garg et al. crop as fractions of the GT size: `[top, bottom, left, right]`.
pub const GARG_CROP: [f64; 4] = [0.408_108_11, 0.991_891_89, 0.035_947_71, 0.964_052_29];

/// The test split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum KittiSplit {
    /// Eigen test split (697 images), projected velodyne GT.
    Eigen,
    /// Improved ground truth (652 images, `proj_depth/groundtruth`).
    #[cfg_attr(feature = "clap", value(name = "eigen_benchmark"))]
    EigenBenchmark,
}

impl KittiSplit {
    /// The split name as in the reference code.
    pub fn name(self) -> &'static str {
        match self {
            KittiSplit::Eigen => "eigen",
            KittiSplit::EigenBenchmark => "eigen_benchmark",
        }
    }
}

/// Which GT pixels count as valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GtMask {
    /// `min_depth < gt < max_depth`.
    Range,
    /// `gt > 0` (MD2 for the improved GT).
    Positive,
}

/// The named protocol presets (`--protocol` on the command line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Monodepth2 `evaluate_depth.py`.
    Md2,
    /// BaseBoostDepth `evaluate_depth.py` (crop and 80 m cap on every split).
    Bbd,
}

impl Preset {
    /// The preset's protocol for `split` and `scaling`.
    pub fn protocol(self, split: KittiSplit, scaling: Scaling) -> KittiProtocol {
        match self {
            Preset::Md2 => KittiProtocol::md2(split, scaling),
            Preset::Bbd => KittiProtocol::bbd(split, scaling),
        }
    }

    /// `md2` or `bbd`.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Md2 => "md2",
            Preset::Bbd => "bbd",
        }
    }
}

/// A complete KITTI evaluation protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KittiProtocol {
    /// The preset it was built from (named in the output).
    pub preset: Preset,
    /// The split.
    pub split: KittiSplit,
    /// Scale alignment.
    pub scaling: Scaling,
    /// GT validity rule.
    pub mask: GtMask,
    /// Apply the Garg crop.
    pub garg_crop: bool,
    /// Lower clamp / mask bound (m).
    pub min_depth: f32,
    /// Upper clamp / mask bound (m).
    pub max_depth: f32,
}

impl KittiProtocol {
    /// Monodepth2: Eigen = range mask + Garg crop; improved GT = `gt > 0`, no crop.
    pub fn md2(split: KittiSplit, scaling: Scaling) -> Self {
        let (mask, garg_crop) = match split {
            KittiSplit::Eigen => (GtMask::Range, true),
            KittiSplit::EigenBenchmark => (GtMask::Positive, false),
        };
        Self {
            preset: Preset::Md2,
            split,
            scaling,
            mask,
            garg_crop,
            min_depth: KITTI_MIN_DEPTH,
            max_depth: KITTI_MAX_DEPTH,
        }
    }

    /// BaseBoostDepth: range mask + Garg crop on every split.
    pub fn bbd(split: KittiSplit, scaling: Scaling) -> Self {
        Self {
            preset: Preset::Bbd,
            split,
            scaling,
            mask: GtMask::Range,
            garg_crop: true,
            min_depth: KITTI_MIN_DEPTH,
            max_depth: KITTI_MAX_DEPTH,
        }
    }

    /// Builds a preset by name (`md2` or `bbd`).
    pub fn from_name(name: &str, split: KittiSplit, scaling: Scaling) -> Option<Self> {
        match name {
            "md2" => Some(Self::md2(split, scaling)),
            "bbd" => Some(Self::bbd(split, scaling)),
            _ => None,
        }
    }

    /// Overrides the crop switch (the improved-GT crop switch of docs/decisions.md D8).
    pub fn with_garg_crop(mut self, on: bool) -> Self {
        self.garg_crop = on;
        self
    }

    /// A one-line description, e.g. `md2 | eigen | scaling median | crop garg | mask (0.001, 80)`.
    pub fn describe(&self) -> String {
        let mask = match self.mask {
            GtMask::Range => format!("gt in ({}, {})", self.min_depth, self.max_depth),
            GtMask::Positive => "gt > 0".to_string(),
        };
        format!(
            "{} | {} | scaling {} | crop {} | mask {} | clamp [{}, {}]",
            self.preset.name(),
            self.split.name(),
            self.scaling.name(),
            if self.garg_crop { "garg" } else { "none" },
            mask,
            self.min_depth,
            self.max_depth
        )
    }
}

/// Integer crop rectangle `[top, bottom, left, right)` as NumPy's `.astype(np.int32)` of the fractions.
pub fn garg_crop_rect(width: usize, height: usize) -> [usize; 4] {
    let h = height as f64;
    let w = width as f64;
    [
        (GARG_CROP[0] * h) as usize,
        (GARG_CROP[1] * h) as usize,
        (GARG_CROP[2] * w) as usize,
        (GARG_CROP[3] * w) as usize,
    ]
}

/// Metrics of one KITTI image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KittiImageResult {
    /// Caller's id of the image (split line or index).
    pub id: String,
    /// The seven metrics.
    #[serde(flatten)]
    pub metrics: EigenMetrics,
    /// Median scaling ratio (median scaling only).
    pub ratio: Option<f32>,
    /// Number of evaluated pixels.
    pub valid_pixels: usize,
}

/// Evaluates one image.
///
/// # Shapes
/// `pred_disp`: `[h_pred, w_pred]` disparity of the network (any size, resized here);
/// `gt`: `[h, w]` metric depth, 0 where there is no measurement.
pub fn evaluate_kitti_image(
    id: &str,
    pred_disp: &DepthMap,
    gt: &DepthMap,
    protocol: &KittiProtocol,
) -> Result<KittiImageResult> {
    crate::depth_map::check_dims(&format!("{id} gt"), gt.width, gt.height, gt.data.len())?;
    crate::depth_map::check_dims(
        &format!("{id} pred"),
        pred_disp.width,
        pred_disp.height,
        pred_disp.data.len(),
    )?;
    if let Some(i) = pred_disp.data.iter().position(|v| v.is_nan()) {
        return Err(EvalError::InvalidValue {
            what: format!("{id} pred disparity"),
            x: i % pred_disp.width,
            y: i / pred_disp.width,
            value: pred_disp.data[i],
        });
    }
    let depth = resize_linear(pred_disp, gt.width, gt.height).reciprocal();
    let rect = if protocol.garg_crop {
        garg_crop_rect(gt.width, gt.height)
    } else {
        [0, gt.height, 0, gt.width]
    };
    let mut g = Vec::new();
    let mut p = Vec::new();
    for y in rect[0]..rect[1].min(gt.height) {
        for x in rect[2]..rect[3].min(gt.width) {
            let v = gt.at(x, y);
            let valid = match protocol.mask {
                GtMask::Range => v > protocol.min_depth && v < protocol.max_depth,
                GtMask::Positive => v > 0.0,
            };
            if valid {
                g.push(v);
                p.push(depth.at(x, y));
            }
        }
    }
    if g.is_empty() {
        return Err(EvalError::NoValidPixels {
            what: id.to_string(),
        });
    }
    let factor =
        apply_scaling(protocol.scaling, &g, &mut p).ok_or_else(|| EvalError::NoValidPixels {
            what: id.to_string(),
        })?;
    clamp_depth(&mut p, protocol.min_depth, protocol.max_depth);
    Ok(KittiImageResult {
        id: id.to_string(),
        metrics: eigen_metrics(&g, &p),
        ratio: (protocol.scaling == Scaling::Median).then_some(factor),
        valid_pixels: g.len(),
    })
}

/// A whole split: per-image results and their mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KittiReport {
    /// The protocol, in full.
    pub protocol: KittiProtocol,
    /// [`KittiProtocol::describe`].
    pub protocol_description: String,
    /// Mean of the per-image metrics.
    pub mean: EigenMetrics,
    /// Median of the per-image scaling ratios (median scaling).
    pub ratio_median: Option<f64>,
    /// Std of ratios / median (as MD2 prints).
    pub ratio_std: Option<f64>,
    /// Per-image values.
    pub images: Vec<KittiImageResult>,
}

/// Averages per-image results into a report.
pub fn summarize_kitti(protocol: &KittiProtocol, images: Vec<KittiImageResult>) -> KittiReport {
    let n = images.len().max(1) as f64;
    let mut mean = EigenMetrics::default();
    for r in &images {
        let m = &r.metrics;
        mean.abs_rel += m.abs_rel;
        mean.sq_rel += m.sq_rel;
        mean.rmse += m.rmse;
        mean.rmse_log += m.rmse_log;
        mean.a1 += m.a1;
        mean.a2 += m.a2;
        mean.a3 += m.a3;
    }
    for v in [
        &mut mean.abs_rel,
        &mut mean.sq_rel,
        &mut mean.rmse,
        &mut mean.rmse_log,
        &mut mean.a1,
        &mut mean.a2,
        &mut mean.a3,
    ] {
        *v /= n;
    }
    let ratios: Vec<f32> = images.iter().filter_map(|r| r.ratio).collect();
    let (ratio_median, ratio_std) = match median_f32(&ratios) {
        Some(med) => {
            let med = f64::from(med);
            let rel: Vec<f64> = ratios.iter().map(|&r| f64::from(r) / med).collect();
            let mu = rel.iter().sum::<f64>() / rel.len() as f64;
            let var = rel.iter().map(|r| (r - mu) * (r - mu)).sum::<f64>() / rel.len() as f64;
            (Some(med), Some(var.sqrt()))
        }
        None => (None, None),
    };
    KittiReport {
        protocol_description: protocol.describe(),
        protocol: protocol.clone(),
        mean,
        ratio_median,
        ratio_std,
        images,
    }
}

impl KittiReport {
    /// The result table in the paper's column order (Table 2), 3 decimals, with the scaling
    /// ratios as a note (median scaling).
    pub fn table(&self, method: &str) -> MetricsTable {
        let m = &self.mean;
        let mut t = MetricsTable::new(
            format!(
                "KITTI {} ({} images), protocol: {}",
                self.protocol.split.name(),
                self.images.len(),
                self.protocol_description
            ),
            &EigenMetrics::headers("Method"),
        );
        let row = m.row(Cell::Text(method.to_string()));
        t.rows.push(row);
        if let (Some(med), Some(std)) = (self.ratio_median, self.ratio_std) {
            t.notes
                .push(format!("Scaling ratios | med: {med:.3} | std: {std:.3}"));
        }
        t
    }

    /// [`KittiReport::table`] as Markdown.
    pub fn markdown(&self, method: &str) -> String {
        self.table(method).markdown()
    }
}

impl KittiImageResult {
    /// The factor `scaling` (this image's protocol) multiplied its predicted depth by.
    pub fn scale_factor(&self, scaling: Scaling) -> f32 {
        scaling.factor(self.ratio)
    }
}

/// A prediction as the metrics see it, over the whole ground-truth frame: the disparity resized
/// to `width x height`, its reciprocal times `factor` ([`KittiImageResult::scale_factor`]), clamped
/// to `min_depth .. max_depth` (m).
///
/// # Shapes
/// `pred_disp`: `[h_pred, w_pred]` -> `[height, width]` depth.
pub fn scaled_depth(
    pred_disp: &DepthMap,
    width: usize,
    height: usize,
    factor: f32,
    (min_depth, max_depth): (f32, f32),
) -> DepthMap {
    let mut d = resize_linear(pred_disp, width, height).reciprocal();
    d.data
        .iter_mut()
        .for_each(|v| *v = (*v * factor).clamp(min_depth, max_depth));
    d
}

/// Per-pixel AbsRel `|pred − gt| / gt` where `gt > 0`, NaN elsewhere.
///
/// # Shapes
/// `pred`, `gt`: `[h, w]` depth (same size) -> `[h, w]`.
pub fn abs_rel_map(pred: &DepthMap, gt: &DepthMap) -> Result<DepthMap> {
    if (pred.width, pred.height) != (gt.width, gt.height) {
        return Err(EvalError::SizeMismatch {
            what: "AbsRel map: prediction vs ground truth".into(),
            a_width: pred.width,
            a_height: pred.height,
            b_width: gt.width,
            b_height: gt.height,
        });
    }
    let data = pred
        .data
        .iter()
        .zip(&gt.data)
        .map(|(&p, &g)| if g > 0.0 { (p - g).abs() / g } else { f32::NAN })
        .collect();
    DepthMap::new("AbsRel map", gt.width, gt.height, data)
}
