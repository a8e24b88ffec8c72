//! `data`: everything BaseBoost reads and writes on disk, with no dependency on burn.
//!
//! - Real layouts, read exactly as users have them: KITTI raw ([`kitti_raw`], [`calib`],
//!   [`velodyne`] incl. Monodepth2's `generate_depth_map` and the improved ground-truth PNGs),
//!   split files in MD2 and BaseBoostDepth formats ([`split`]), KITTI odometry ([`odometry`],
//!   [`poses`]) and SYNS in both layouts ([`syns`], [`npy`]).
//! - Training samples ([`dataset`]): frames at any temporal offset in −7..7 plus stereo, resized
//!   with PIL-exact Lanczos ([`lanczos`]) to every scale, flip and torchvision-style colour jitter
//!   ([`color_jitter`]), per-scale intrinsics ([`intrinsics`]), and a prefetching parallel
//!   [`loader`].
//! - Ground-truth export to one safetensors file ([`gt_export`]), and Monodepth2's
//!   `gt_depths.npz` read as it is ([`gt_export::read_gt_for_split`], [`npy`]).
//! - The synthetic driving world ([`synth`]), rendered by ray casting and written in the same
//!   layouts; [`synth::ensure_dataset`] is what training calls.
//!
//! Images in memory are [`rgb::Rgb8`] (as decoded) and [`rgb::Image`] (f32 CHW in [0, 1]).

#![forbid(unsafe_code)]
// Index loops over small matrices and colour channels read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod calib;
pub mod color_jitter;
pub mod dataset;
pub mod error;
pub mod geometry;
pub mod gt_export;
pub mod intrinsics;
pub mod kitti_raw;
pub mod lanczos;
pub mod loader;
pub mod npy;
pub mod odometry;
pub mod poses;
pub mod rgb;
pub mod split;
pub mod syns;
pub mod synth;
pub mod velodyne;

pub use dataset::{
    AvailableOffsets, ColorJitter, Dataset, DatasetConfig, FrameId, FrameRequest, Sample,
    SampleFrame, ScaleIntrinsics,
};
pub use error::{DataError, Result, write_atomic};
pub use loader::{Loader, LoaderConfig, Plan, shuffled_indices};
pub use rgb::{Image, Rgb8};
pub use split::{Side, SplitLine};
pub use synth::{
    Manifest, SynthConfig, ensure_dataset, ensure_dataset_with_progress, read_manifest,
};
