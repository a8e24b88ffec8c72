//! The KITTI raw tree, exactly as users have it:
//!
//! ```text
//! <root>/<date>/calib_cam_to_cam.txt, calib_velo_to_cam.txt
//! <root>/<date>/<date>_drive_<id>_sync/image_0{2,3}/data/<%010d>.{png,jpg}
//! <root>/<date>/<date>_drive_<id>_sync/velodyne_points/data/<%010d>.bin
//! <root>/<date>/<date>_drive_<id>_sync/proj_depth/groundtruth/image_0{2,3}/<%010d>.png   (improved GT)
//! ```

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::calib::{CamToCam, VeloToCam};
use crate::error::{DataError, Result};
use crate::split::Side;

/// Image file extension of a KITTI tree (MD2 trains on `.jpg` conversions; `--png` for raw PNGs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ImageExt {
    /// `.png`
    Png,
    /// `.jpg`
    Jpg,
}

impl ImageExt {
    /// The extension without a dot.
    pub fn as_str(self) -> &'static str {
        match self {
            ImageExt::Png => "png",
            ImageExt::Jpg => "jpg",
        }
    }
}

/// Name of the calibration file of the cameras.
pub const CAM_TO_CAM: &str = "calib_cam_to_cam.txt";
/// Name of the velodyne-to-camera calibration file.
pub const VELO_TO_CAM: &str = "calib_velo_to_cam.txt";

/// `<date>/<date>_drive_<%04d>_sync`.
pub fn drive_folder(date: &str, drive: u32) -> String {
    format!("{date}/{date}_drive_{drive:04}_sync")
}

/// A KITTI raw root directory.
#[derive(Debug, Clone)]
pub struct KittiRaw {
    root: PathBuf,
    ext: ImageExt,
}

impl KittiRaw {
    /// A tree whose images have extension `ext`.
    pub fn new(root: impl Into<PathBuf>, ext: ImageExt) -> Self {
        Self {
            root: root.into(),
            ext,
        }
    }

    /// Picks `.png` if the given frame exists as PNG, else `.jpg`.
    pub fn detect(root: impl Into<PathBuf>, folder: &str, frame: u32, side: Side) -> Self {
        let png = Self::new(root, ImageExt::Png);
        if png.image_path(folder, frame, side).exists() {
            png
        } else {
            Self {
                ext: ImageExt::Jpg,
                ..png
            }
        }
    }

    /// The root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The image extension.
    pub fn ext(&self) -> ImageExt {
        self.ext
    }

    /// `<root>/<folder>/image_0{2,3}/data/<%010d>.<ext>`.
    pub fn image_path(&self, folder: &str, frame: u32, side: Side) -> PathBuf {
        self.image_dir(folder, side)
            .join(format!("{frame:010}.{}", self.ext.as_str()))
    }

    /// `<root>/<folder>/image_0{2,3}/data`.
    pub fn image_dir(&self, folder: &str, side: Side) -> PathBuf {
        self.root
            .join(folder)
            .join(format!("image_0{}", side.camera()))
            .join("data")
    }

    /// `<root>/<folder>/velodyne_points/data/<%010d>.bin`.
    pub fn velodyne_path(&self, folder: &str, frame: u32) -> PathBuf {
        self.root
            .join(folder)
            .join("velodyne_points")
            .join("data")
            .join(format!("{frame:010}.bin"))
    }

    /// `<root>/<folder>/proj_depth/groundtruth/image_0{2,3}/<%010d>.png`.
    pub fn improved_gt_path(&self, folder: &str, frame: u32, side: Side) -> PathBuf {
        self.root
            .join(folder)
            .join("proj_depth")
            .join("groundtruth")
            .join(format!("image_0{}", side.camera()))
            .join(format!("{frame:010}.png"))
    }

    /// `<root>/<date>` for a folder `<date>/<drive>`.
    pub fn calib_dir(&self, folder: &str) -> PathBuf {
        self.root.join(folder.split('/').next().unwrap_or(folder))
    }

    /// Reads both calibration files of the folder's date.
    pub fn read_calib(&self, folder: &str) -> Result<(CamToCam, VeloToCam)> {
        let dir = self.calib_dir(folder);
        Ok((
            CamToCam::read(&dir.join(CAM_TO_CAM))?,
            VeloToCam::read(&dir.join(VELO_TO_CAM))?,
        ))
    }

    /// Frame indices present on disk for one camera of a drive (files `<%010d>.<ext>`).
    pub fn frames_on_disk(&self, folder: &str, side: Side) -> Result<BTreeSet<u32>> {
        let dir = self.image_dir(folder, side);
        let rd = std::fs::read_dir(&dir).map_err(|e| DataError::io(&dir, e))?;
        let suffix = format!(".{}", self.ext.as_str());
        let mut out = BTreeSet::new();
        for entry in rd {
            let entry = entry.map_err(|e| DataError::io(&dir, e))?;
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if let Some(stem) = name.strip_suffix(&suffix)
                && let Ok(i) = stem.parse::<u32>()
            {
                out.insert(i);
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths() {
        let k = KittiRaw::new("/data", ImageExt::Jpg);
        let f = drive_folder("2011_09_26", 2);
        assert_eq!(f, "2011_09_26/2011_09_26_drive_0002_sync");
        assert_eq!(
            k.image_path(&f, 69, Side::Right),
            PathBuf::from(
                "/data/2011_09_26/2011_09_26_drive_0002_sync/image_03/data/0000000069.jpg"
            )
        );
        assert_eq!(k.calib_dir(&f), PathBuf::from("/data/2011_09_26"));
        assert!(
            k.improved_gt_path(&f, 5, Side::Left)
                .ends_with("proj_depth/groundtruth/image_02/0000000005.png")
        );
        assert!(
            k.velodyne_path(&f, 5)
                .ends_with("velodyne_points/data/0000000005.bin")
        );
    }
}
