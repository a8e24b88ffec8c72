//! SYNS test data in both layouts (docs/reference.md §1.8 and §4), with the SYNS virtual intrinsics
//! ([`eval::Intrinsics::syns`]).
//!
//! BaseBoostDepth layout (split lines `<scene> <NN>`, e.g. `syns-scene-5 05`):
//! ```text
//! <syns_path>/images/<scene>/<NN>.png
//! <data_path>/<scene>/<NN>.npy            (dense depth, metres, 0 = invalid)
//! ```
//! SYNS-Patches devkit layout (split lines `<scene> <file>`, e.g. `01 00.png`):
//! ```text
//! <root>/<scene>/images/<file>   depths/<stem>.npy   edges/<file>   <scene>/info.txt
//! <root>/splits/{val,test}_files.txt
//! ```

use std::path::{Path, PathBuf};

use crate::error::{DataError, Result, read_text};
use crate::npy;
use crate::rgb::Rgb8;
use crate::velodyne::DepthMap;

/// One SYNS test item.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SynsItem {
    /// Scene folder name.
    pub scene: String,
    /// Item: `NN` (BBD) or `NN.png` (devkit).
    pub item: String,
}

/// Reads a SYNS split (two fields per line).
pub fn read_syns_split(path: &Path) -> Result<Vec<SynsItem>> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 2 {
            return Err(DataError::parse_line(
                path,
                i + 1,
                format!("expected `<scene> <item>`, found {} fields", f.len()),
            ));
        }
        out.push(SynsItem {
            scene: f[0].to_string(),
            item: f[1].to_string(),
        });
    }
    Ok(out)
}

/// Which SYNS layout a root uses.
#[derive(Debug, Clone)]
pub enum SynsLayout {
    /// BaseBoostDepth: images under `<syns_path>/images`, depth `.npy` under `<data_path>`.
    Bbd {
        /// Directory holding `images/`.
        syns_path: PathBuf,
        /// Directory holding `<scene>/<NN>.npy`.
        data_path: PathBuf,
    },
    /// SYNS-Patches devkit: one directory per scene with `images/`, `depths/`, `edges/`.
    Patches {
        /// The dataset root.
        root: PathBuf,
    },
}

impl SynsLayout {
    /// Path of the RGB image of an item.
    pub fn image_path(&self, it: &SynsItem) -> PathBuf {
        match self {
            SynsLayout::Bbd { syns_path, .. } => syns_path
                .join("images")
                .join(&it.scene)
                .join(format!("{}.png", it.item)),
            SynsLayout::Patches { root } => root.join(&it.scene).join("images").join(&it.item),
        }
    }

    /// Path of the dense depth `.npy` of an item.
    pub fn depth_path(&self, it: &SynsItem) -> PathBuf {
        match self {
            SynsLayout::Bbd { data_path, .. } => {
                data_path.join(&it.scene).join(format!("{}.npy", it.item))
            }
            SynsLayout::Patches { root } => root
                .join(&it.scene)
                .join("depths")
                .join(Path::new(&it.item).with_extension("npy")),
        }
    }

    /// Path of the provided edge map (devkit only; BBD computes edges from depth).
    pub fn edges_path(&self, it: &SynsItem) -> Option<PathBuf> {
        match self {
            SynsLayout::Bbd { .. } => None,
            SynsLayout::Patches { root } => Some(root.join(&it.scene).join("edges").join(&it.item)),
        }
    }

    /// Loads the image.
    pub fn load_image(&self, it: &SynsItem) -> Result<Rgb8> {
        Rgb8::load(&self.image_path(it))
    }

    /// Loads the dense depth (2-D `.npy`).
    pub fn load_depth(&self, it: &SynsItem) -> Result<DepthMap> {
        let p = self.depth_path(it);
        if !p.exists() {
            return Err(DataError::MissingFrame {
                path: p,
                needed_by: format!("SYNS item {} {}", it.scene, it.item),
            });
        }
        let a = npy::read(&p)?;
        let (h, w) = match a.shape[..] {
            [h, w] | [h, w, 1] => (h, w),
            _ => {
                return Err(DataError::format(
                    &p,
                    format!("depth must be H x W, found shape {:?}", a.shape),
                ));
            }
        };
        let dtype = a.data.dtype_name();
        // The metrics run in f32; a float64 depth map (metres) is rounded, which is far below
        // the ground truth's precision.
        let data = a.into_f32().ok_or_else(|| {
            DataError::format(&p, format!("depth must be a numeric array, found {dtype}"))
        })?;
        Ok(DepthMap {
            width: w,
            height: h,
            data,
        })
    }

    /// Loads the edge mask (devkit layout), `true` = edge.
    pub fn load_edges(&self, it: &SynsItem) -> Result<Option<Vec<bool>>> {
        let Some(p) = self.edges_path(it) else {
            return Ok(None);
        };
        let img = image::open(&p)
            .map_err(|source| DataError::Image {
                path: p.clone(),
                source,
            })?
            .to_luma8();
        Ok(Some(img.into_raw().into_iter().map(|v| v > 0).collect()))
    }
}
