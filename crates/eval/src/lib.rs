//! BaseBoost evaluation metrics: plain arrays in, numbers out.
//!
//! Everything the BaseBoostDepth paper reports, computed as the public reference code does
//! (docs/reference.md §1.8, §2, §4; docs/decisions.md D8–D9), with no dependency on burn or the training crates:
//! - [`kitti`]: KITTI Eigen image metrics with the `md2` and `bbd` protocol presets;
//! - [`syns`]: SYNS image, edge ([`edges`], [`edge_metrics`]) and point-cloud ([`point_cloud`]) metrics;
//! - [`pose`]: ATE on short snippets, direct vs incremental pose, error against frame separation.
//!
//! The building blocks are exposed too: OpenCV-exact bilinear resizing ([`resize`]), OpenCV's
//! Gaussian/Sobel ([`opencv_filters`]), scikit-image's Canny ([`canny`]) and a SciPy-exact
//! Euclidean distance transform ([`distance_transform`]), and the magma colour maps of depth
//! images ([`colormap`]).
//!
//! Maps are row-major [`DepthMap`]s (`data[y * width + x]`, the layout of a NumPy `(H, W)`
//! array). Results are `serde` structs (JSON with per-image values) whose [`MetricsTable`]s, in
//! the paper's column order, render to Markdown, JSON and HTML. [`plot`] draws figures.
//!
//! ```
//! use eval::{DepthMap, KittiProtocol, KittiSplit, Scaling, evaluate_kitti_image};
//! let gt = DepthMap::new("gt", 4, 4, vec![10.0; 16]).unwrap();
//! let disp = DepthMap::new("pred", 2, 2, vec![0.1; 4]).unwrap(); // depth 10 everywhere
//! let p = KittiProtocol::md2(KittiSplit::Eigen, Scaling::None).with_garg_crop(false);
//! let r = evaluate_kitti_image("0", &disp, &gt, &p).unwrap();
//! assert!(r.metrics.abs_rel < 1e-6);
//! ```

#![forbid(unsafe_code)]
pub mod bench;
pub mod canny;
pub mod chart;
pub mod colormap;
pub mod depth_map;
pub mod distance_transform;
pub mod edge_metrics;
pub mod edges;
pub mod error;
pub mod image_metrics;
pub mod intrinsics;
pub mod kitti;
pub mod nearest;
pub mod opencv_filters;
pub mod plot;
pub mod point_cloud;
pub mod pose;
pub mod resize;
pub mod scaling;
pub mod syns;
pub mod table;

pub use depth_map::{DepthMap, EdgeMap};
pub use edges::EdgeRecipe;
pub use error::{EvalError, Result};
pub use image_metrics::{EigenMetrics, SynsImageMetrics};
pub use intrinsics::Intrinsics;
pub use kitti::{
    KittiProtocol, KittiReport, KittiSplit, Preset, evaluate_kitti_image, summarize_kitti,
};
pub use point_cloud::PointCloudMetrics;
pub use pose::{Pose, PoseReport, separation_table};
pub use scaling::Scaling;
pub use syns::{SynsProtocol, SynsReport, evaluate_syns_image, summarize_syns};
pub use table::{Cell, MetricsTable};
