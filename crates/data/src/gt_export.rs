//! Ground-truth depth of a test split in one file (`baseboost export-gt`), the replacement for MD2's
//! `gt_depths.npz`.
//!
//! # File format (safetensors)
//! - tensors `gt_depth_00000`, `gt_depth_00001`, ... in split order: f32 `[H, W]` metres, 0 = no
//!   ground truth (sizes may differ between drives, as in KITTI);
//! - metadata: `format` = `baseboost-gt-depth-v1`, `source` = `velodyne` | `improved`,
//!   `split` = the split file, `count`, and `lines` = JSON array of the split lines.
//!
//! # NumPy ground truth
//! [`read_gt_for_split`] also reads the `gt_depths.npz` that Monodepth2's and BaseBoostDepth's
//! `export_gt_depth.py` write (`np.savez_compressed(path, data=np.array(gt_depths))`): key
//! `data`, an object array of 2-D float32 maps when their sizes differ (as in KITTI), a 3-D
//! float32 array when they do not. It names no images, so its maps are matched to the split
//! file's lines in order, and the counts must agree.
//!
//! `velodyne` is MD2's Eigen export: `generate_depth_map(calib, velo, cam, vel_depth = true)`;
//! `improved` reads `proj_depth/groundtruth/image_0X/<%010d>.png / 256` (eigen_benchmark).
//! The camera is the split line's side (MD2 hard-codes 2; test splits are all `l`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use safetensors::{Dtype, SafeTensors, serialize_to_file, tensor::TensorView};

use crate::error::{DataError, Result};
use crate::kitti_raw::{ImageExt, KittiRaw};
use crate::npy::{self, NpyData};
use crate::split::{SplitLine, parse_line, read_split};
use crate::velodyne::{DepthMap, generate_depth_map, read_depth_png, read_velodyne};

/// Format tag stored in the metadata.
pub const GT_FORMAT: &str = "baseboost-gt-depth-v1";

/// Where ground truth comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum GtSource {
    /// Projected velodyne (Eigen split protocol, velodyne x as depth).
    Velodyne,
    /// KITTI's improved ground truth PNGs (Eigen benchmark).
    Improved,
}

impl GtSource {
    /// Name used in metadata and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            GtSource::Velodyne => "velodyne",
            GtSource::Improved => "improved",
        }
    }
}

/// Ground truth of a split.
#[derive(Debug, Clone)]
pub struct GtDepths {
    /// Source.
    pub source: GtSource,
    /// The split lines, in order.
    pub lines: Vec<SplitLine>,
    /// One depth map per line.
    pub depths: Vec<DepthMap>,
}

/// Computes the ground truth of every line of `split_file` over the KITTI raw tree `root`.
pub fn collect_gt(root: &Path, split_file: &Path, source: GtSource) -> Result<GtDepths> {
    let lines = read_split(split_file)?;
    let kitti = KittiRaw::new(root, ImageExt::Png);
    let depths = lines
        .par_iter()
        .map(|l| match source {
            GtSource::Velodyne => {
                let (c2c, v2c) = kitti.read_calib(&l.folder)?;
                let pts = read_velodyne(&kitti.velodyne_path(&l.folder, l.frame))?;
                Ok(generate_depth_map(&c2c, &v2c, &pts, l.side.camera(), true))
            }
            GtSource::Improved => {
                read_depth_png(&kitti.improved_gt_path(&l.folder, l.frame, l.side))
            }
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(GtDepths {
        source,
        lines,
        depths,
    })
}

/// Writes ground truth to a safetensors file (format in the module doc).
pub fn write_gt(path: &Path, split_file: &Path, gt: &GtDepths) -> Result<()> {
    let bytes: Vec<Vec<u8>> = gt
        .depths
        .iter()
        .map(|d| d.data.iter().flat_map(|v| v.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::with_capacity(gt.depths.len());
    for (i, (d, b)) in gt.depths.iter().zip(&bytes).enumerate() {
        let v = TensorView::new(Dtype::F32, vec![d.height, d.width], b)
            .map_err(|e| DataError::format(path, e.to_string()))?;
        views.push((format!("gt_depth_{i:05}"), v));
    }
    let lines: Vec<String> = gt.lines.iter().map(ToString::to_string).collect();
    let meta = HashMap::from([
        ("format".to_string(), GT_FORMAT.to_string()),
        ("source".to_string(), gt.source.as_str().to_string()),
        ("split".to_string(), split_file.display().to_string()),
        ("count".to_string(), gt.depths.len().to_string()),
        (
            "lines".to_string(),
            serde_json::to_string(&lines).map_err(|e| DataError::Config(e.to_string()))?,
        ),
    ]);
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
    }
    serialize_to_file(views, Some(meta), path).map_err(|e| DataError::format(path, e.to_string()))
}

/// Reads a file written by [`write_gt`].
pub fn read_gt(path: &Path) -> Result<GtDepths> {
    let buf = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    if is_zip(&buf) {
        return Err(DataError::format(
            path,
            "a zip archive (numpy .npz?): it names no images, so it is read with \
             `read_gt_for_split`, which matches its maps to a split file",
        ));
    }
    let not_ours = |e: safetensors::SafeTensorError| {
        DataError::format(
            path,
            format!("not a safetensors ground-truth file from `baseboost export-gt` ({e})"),
        )
    };
    let (_, meta) = SafeTensors::read_metadata(&buf).map_err(not_ours)?;
    let st = SafeTensors::deserialize(&buf).map_err(not_ours)?;
    let m = meta.metadata().clone().unwrap_or_default();
    if m.get("format").map(String::as_str) != Some(GT_FORMAT) {
        return Err(DataError::format(path, format!("not a {GT_FORMAT} file")));
    }
    let source = match m.get("source").map(String::as_str) {
        Some("velodyne") => GtSource::Velodyne,
        Some("improved") => GtSource::Improved,
        other => return Err(DataError::format(path, format!("unknown source {other:?}"))),
    };
    let line_strs: Vec<String> = serde_json::from_str(m.get("lines").map_or("[]", String::as_str))
        .map_err(|e| DataError::format(path, format!("bad `lines` metadata: {e}")))?;
    let pb = PathBuf::from(path);
    let lines = line_strs
        .iter()
        .enumerate()
        .map(|(i, l)| parse_line(&pb, i + 1, l))
        .collect::<Result<Vec<_>>>()?;
    let mut depths = Vec::with_capacity(lines.len());
    for i in 0..lines.len() {
        let t = st
            .tensor(&format!("gt_depth_{i:05}"))
            .map_err(|e| DataError::format(path, e.to_string()))?;
        let (h, w) = match t.shape() {
            [h, w] if t.dtype() == Dtype::F32 => (*h, *w),
            s => {
                return Err(DataError::format(
                    path,
                    format!(
                        "gt_depth_{i:05} must be f32 [H, W], found {:?} {s:?}",
                        t.dtype()
                    ),
                ));
            }
        };
        let data = t
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        depths.push(DepthMap {
            width: w,
            height: h,
            data,
        });
    }
    Ok(GtDepths {
        source,
        lines,
        depths,
    })
}

/// Reads the ground truth of `split_file` from `path`: the safetensors file of [`write_gt`]
/// (its own lines, which the caller compares with the split), or a NumPy `.npz` as the module
/// doc describes, whose maps take the split's lines in order (`source` says which ground truth
/// it is; the file does not). float64 maps are rounded to f32.
pub fn read_gt_for_split(path: &Path, split_file: &Path, source: GtSource) -> Result<GtDepths> {
    let mut head = [0u8; 4];
    let n = {
        use std::io::Read as _;
        let mut f = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
        f.read(&mut head).map_err(|e| DataError::io(path, e))?
    };
    if !is_zip(&head[..n]) {
        return read_gt(path);
    }
    let depths = npz_depths(path)?;
    let lines = read_split(split_file)?;
    if lines.len() != depths.len() {
        return Err(DataError::format(
            path,
            format!(
                "{} depth maps, but {} lists {} images (the maps are matched to its lines \
                 in order, so the counts must agree)",
                depths.len(),
                split_file.display(),
                lines.len()
            ),
        ));
    }
    Ok(GtDepths {
        source,
        lines,
        depths,
    })
}

/// A zip archive's first bytes (a local file header, or the end record of an empty archive).
fn is_zip(head: &[u8]) -> bool {
    head.starts_with(b"PK\x03\x04") || head.starts_with(b"PK\x05\x06")
}

/// The maps of `data` in a `gt_depths.npz`, in order.
fn npz_depths(path: &Path) -> Result<Vec<DepthMap>> {
    let mut arrays = npy::read_npz(path)?;
    let Some(at) = arrays.iter().position(|(k, _)| k == "data") else {
        let names: Vec<&str> = arrays.iter().map(|(k, _)| k.as_str()).collect();
        return Err(DataError::format(
            path,
            format!("no array `data` (export_gt_depth.py's key); the archive holds {names:?}"),
        ));
    };
    let data = arrays.swap_remove(at).1;
    match (data.data, &data.shape[..]) {
        (NpyData::Objects(items), [_]) => items
            .into_iter()
            .enumerate()
            .map(|(i, a)| match a.shape[..] {
                [h, w] => Ok(DepthMap {
                    width: w,
                    height: h,
                    data: f32_values(path, i, a.data)?,
                }),
                _ => Err(DataError::format(
                    path,
                    format!("`data` map {i} has shape {:?}, not H x W", a.shape),
                )),
            })
            .collect(),
        (d @ (NpyData::F32(_) | NpyData::F64(_)), &[n, h, w]) => {
            // The reader checked that the values fill the shape.
            let all = f32_values(path, 0, d)?;
            let size = h * w;
            Ok((0..n)
                .map(|i| DepthMap {
                    width: w,
                    height: h,
                    data: all[i * size..(i + 1) * size].to_vec(),
                })
                .collect())
        }
        (d, shape) => Err(DataError::format(
            path,
            format!(
                "`data` is a {} array of shape {shape:?}; ground truth is an object array of \
                 H x W maps or an N x H x W float array",
                d.dtype_name()
            ),
        )),
    }
}

/// Depth values as f32: float32 as stored, float64 rounded.
fn f32_values(path: &Path, i: usize, d: NpyData) -> Result<Vec<f32>> {
    match d {
        NpyData::F32(v) => Ok(v),
        NpyData::F64(v) => Ok(v.into_iter().map(|x| x as f32).collect()),
        other => Err(DataError::format(
            path,
            format!(
                "`data` map {i} is {}; depth maps are float32 or float64",
                other.dtype_name()
            ),
        )),
    }
}
