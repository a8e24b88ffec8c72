//! SYNS evaluation: image, edge and point-cloud metrics per image (docs/reference.md §1.8, §4; docs/decisions.md D9).
//!
//! Per image (BaseBoostDepth `evaluate_depth.py`): resize the disparity to the GT size (OpenCV
//! bilinear) and invert it; extract the predicted edges from this *unscaled* depth (log-space
//! edges are scale invariant); mask `gt ∈ (1e-3, cap)` (cap 125, or 100 as monodepth_benchmark);
//! scale the masked vector and the full map alike (median ratio of the masked pixels, or ×5.4),
//! clamp both to `[1e-3, cap]`; image metrics on the masked vector; Acc/Comp on
//! `validGT & GTedge`; point clouds from the full scaled map and the raw GT at the valid pixels.
//!
//! Deviation, on purpose: with stereo scaling the full map is scaled too (the reference forgets
//! it, which would put the point clouds 5.4x off).

use serde::{Deserialize, Serialize};

use crate::table::{Cell, MetricsTable};

use crate::depth_map::{DepthMap, EdgeMap, check_dims, check_same_size};
use crate::edge_metrics::{EdgeMetrics, edge_accuracy_completeness};
use crate::edges::{EdgeRecipe, extract_edges};
use crate::error::{EvalError, Result};
use crate::image_metrics::{SynsImageMetrics, median_f32, syns_image_metrics};
use crate::intrinsics::Intrinsics;
use crate::point_cloud::{POINT_THRESHOLD_M, PointCloudMetrics, backproject, point_cloud_metrics};
use crate::resize::resize_linear;
use crate::scaling::{Scaling, apply_scaling, clamp_depth};

/// Minimum evaluated depth (m).
pub const SYNS_MIN_DEPTH: f32 = 1e-3;
/// BaseBoostDepth's depth cap (m), the default.
pub const SYNS_MAX_DEPTH_BBD: f32 = 125.0;
/// monodepth_benchmark's depth cap (m), the switch.
pub const SYNS_MAX_DEPTH_MDB: f32 = 100.0;

/// A SYNS evaluation protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynsProtocol {
    /// Scale alignment.
    pub scaling: Scaling,
    /// Lower mask bound / clamp (m).
    pub min_depth: f32,
    /// Upper mask bound / clamp (m).
    pub max_depth: f32,
    /// Edge detector for prediction and (when not supplied) ground truth.
    pub edges: EdgeRecipe,
    /// Compute the point-cloud metrics (the expensive part).
    pub point_cloud: bool,
    /// Correctness threshold of the point-cloud metrics (m).
    pub point_threshold: f64,
}

impl Default for SynsProtocol {
    fn default() -> Self {
        Self {
            scaling: Scaling::Median,
            min_depth: SYNS_MIN_DEPTH,
            max_depth: SYNS_MAX_DEPTH_BBD,
            edges: EdgeRecipe::BbdSobel,
            point_cloud: true,
            point_threshold: POINT_THRESHOLD_M,
        }
    }
}

impl SynsProtocol {
    /// A one-line description for tables.
    pub fn describe(&self) -> String {
        format!(
            "scaling {} | mask gt in ({}, {}) | clamp [{}, {}] | edges {} | point clouds {}",
            self.scaling.name(),
            self.min_depth,
            self.max_depth,
            self.min_depth,
            self.max_depth,
            self.edges.name(),
            if self.point_cloud {
                format!("on ({} m)", self.point_threshold)
            } else {
                "off".to_string()
            }
        )
    }
}

/// All metrics of one SYNS image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynsImageResult {
    /// Caller's id of the image.
    pub id: String,
    /// Image-based metrics.
    #[serde(flatten)]
    pub image: SynsImageMetrics,
    /// Edge accuracy / completeness.
    pub edges: EdgeMetrics,
    /// Point-cloud metrics (when enabled).
    pub point_cloud: Option<PointCloudMetrics>,
    /// Median scaling ratio (median scaling only).
    pub ratio: Option<f32>,
    /// Number of valid GT pixels.
    pub valid_pixels: usize,
}

/// The sizes of a SYNS image's inputs agree and the prediction holds no NaN.
fn check_inputs(
    id: &str,
    pred_disp: &DepthMap,
    gt: &DepthMap,
    gt_edges: Option<&EdgeMap>,
) -> Result<()> {
    check_dims(&format!("{id} gt"), gt.width, gt.height, gt.data.len())?;
    check_dims(
        &format!("{id} pred"),
        pred_disp.width,
        pred_disp.height,
        pred_disp.data.len(),
    )?;
    if let Some(e) = gt_edges {
        check_same_size(
            &format!("{id} gt edges vs gt"),
            (e.width, e.height),
            (gt.width, gt.height),
        )?;
    }
    if let Some(i) = pred_disp.data.iter().position(|v| v.is_nan()) {
        return Err(EvalError::InvalidValue {
            what: format!("{id} pred disparity"),
            x: i % pred_disp.width,
            y: i / pred_disp.width,
            value: pred_disp.data[i],
        });
    }
    Ok(())
}

/// Evaluates one SYNS image.
///
/// `gt_edges`: precomputed GT edges (e.g. a dataset's `gt_edges.npz`); when `None` they are
/// extracted from `gt` with the protocol's recipe. `intrinsics`: defaults to
/// [`Intrinsics::syns`] at the GT size.
///
/// # Shapes
/// `pred_disp`: `[h_pred, w_pred]` disparity; `gt`: `[h, w]` depth (m); `gt_edges`: `[h, w]`.
pub fn evaluate_syns_image(
    id: &str,
    pred_disp: &DepthMap,
    gt: &DepthMap,
    gt_edges: Option<&EdgeMap>,
    protocol: &SynsProtocol,
    intrinsics: Option<Intrinsics>,
) -> Result<SynsImageResult> {
    check_inputs(id, pred_disp, gt, gt_edges)?;
    let (w, h) = (gt.width, gt.height);
    let mut depth = resize_linear(pred_disp, w, h).reciprocal();
    let (pred_edges, gt_edge_map) = rayon::join(
        || extract_edges(&depth, protocol.edges, false),
        || match gt_edges {
            Some(e) => e.clone(),
            None => extract_edges(gt, protocol.edges, true),
        },
    );
    let mask: Vec<bool> = gt
        .data
        .iter()
        .map(|&g| g > protocol.min_depth && g < protocol.max_depth)
        .collect();
    let mut g = Vec::new();
    let mut p = Vec::new();
    for (i, &m) in mask.iter().enumerate() {
        if m {
            g.push(gt.data[i]);
            p.push(depth.data[i]);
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
    if protocol.scaling != Scaling::None {
        depth.data.iter_mut().for_each(|d| *d *= factor);
    }
    clamp_depth(&mut p, protocol.min_depth, protocol.max_depth);
    clamp_depth(&mut depth.data, protocol.min_depth, protocol.max_depth);
    let image = syns_image_metrics(&g, &p);

    let gt_valid_edges: Vec<bool> = mask
        .iter()
        .zip(&gt_edge_map.data)
        .map(|(&m, &e)| m && e)
        .collect();
    let k = intrinsics.unwrap_or_else(|| Intrinsics::syns(w, h));
    let (edges, point_cloud) = rayon::join(
        || edge_accuracy_completeness(&pred_edges.data, &gt_valid_edges, w, h),
        || {
            protocol.point_cloud.then(|| {
                let pred_pts = backproject(&depth, &mask, &k);
                let gt_pts = backproject(gt, &mask, &k);
                point_cloud_metrics(&pred_pts, &gt_pts, protocol.point_threshold)
            })
        },
    );
    Ok(SynsImageResult {
        id: id.to_string(),
        image,
        edges,
        point_cloud,
        ratio: (protocol.scaling == Scaling::Median).then_some(factor),
        valid_pixels: g.len(),
    })
}

/// Means over the images, in the paper's column order (Table 3).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SynsMean {
    /// Abs Rel.
    pub abs_rel: f64,
    /// MAE (m).
    pub mae: f64,
    /// Sq Rel.
    pub sq_rel: f64,
    /// RMSE (m).
    pub rmse: f64,
    /// RMSE log.
    pub rmse_log: f64,
    /// Edge accuracy (px).
    pub edge_acc: f64,
    /// Edge completeness (px).
    pub edge_comp: f64,
    /// F-score (fraction).
    pub f_score: Option<f64>,
    /// IoU (fraction).
    pub iou: Option<f64>,
    /// Chamfer distance (m), computed but not in the paper's table.
    pub chamfer: Option<f64>,
}

/// A whole SYNS split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynsReport {
    /// The protocol.
    pub protocol: SynsProtocol,
    /// [`SynsProtocol::describe`].
    pub protocol_description: String,
    /// Means.
    pub mean: SynsMean,
    /// Median of the per-image ratios.
    pub ratio_median: Option<f64>,
    /// Per-image values.
    pub images: Vec<SynsImageResult>,
}

/// Averages per-image results.
pub fn summarize_syns(protocol: &SynsProtocol, images: Vec<SynsImageResult>) -> SynsReport {
    let n = images.len().max(1) as f64;
    let avg = |f: &dyn Fn(&SynsImageResult) -> f64| images.iter().map(f).sum::<f64>() / n;
    let pc_avg = |f: &dyn Fn(&PointCloudMetrics) -> f64| {
        let v: Vec<f64> = images
            .iter()
            .filter_map(|r| r.point_cloud.as_ref().map(f))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let mean = SynsMean {
        abs_rel: avg(&|r| r.image.abs_rel),
        mae: avg(&|r| r.image.mae),
        sq_rel: avg(&|r| r.image.sq_rel),
        rmse: avg(&|r| r.image.rmse),
        rmse_log: avg(&|r| r.image.rmse_log),
        edge_acc: avg(&|r| r.edges.acc),
        edge_comp: avg(&|r| r.edges.comp),
        f_score: pc_avg(&|m| m.f_score),
        iou: pc_avg(&|m| m.iou),
        chamfer: pc_avg(&|m| m.chamfer),
    };
    let ratios: Vec<f32> = images.iter().filter_map(|r| r.ratio).collect();
    SynsReport {
        protocol_description: protocol.describe(),
        protocol: protocol.clone(),
        mean,
        ratio_median: median_f32(&ratios).map(f64::from),
        images,
    }
}

impl SynsReport {
    /// The result table in the paper's column order, 3 decimals (F-score / IoU as fractions).
    pub fn table(&self, method: &str) -> MetricsTable {
        let m = &self.mean;
        let mut t = MetricsTable::new(
            format!(
                "SYNS ({} images), protocol: {}",
                self.images.len(),
                self.protocol_description
            ),
            &[
                "Method", "Abs Rel", "MAE", "Sq Rel", "RMSE", "RMSE log", "Acc", "Comp", "F-Score",
                "IoU",
            ],
        );
        let mut row = vec![Cell::Text(method.to_string())];
        row.extend(
            [
                m.abs_rel,
                m.mae,
                m.sq_rel,
                m.rmse,
                m.rmse_log,
                m.edge_acc,
                m.edge_comp,
            ]
            .map(|v| Cell::num(v, 3)),
        );
        row.extend([Cell::opt(m.f_score, 3), Cell::opt(m.iou, 3)]);
        t.rows.push(row);
        t
    }

    /// [`SynsReport::table`] as Markdown.
    pub fn markdown(&self, method: &str) -> String {
        self.table(method).markdown()
    }
}
