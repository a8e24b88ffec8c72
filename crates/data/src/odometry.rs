//! The KITTI odometry layout used for pose evaluation:
//!
//! ```text
//! <root>/sequences/<NN>/image_2/<%06d>.png   (also .jpg, and BBD's image_2/data/<%06d>.jpg)
//! <root>/sequences/<NN>/image_3/<%06d>.png
//! <root>/sequences/<NN>/calib.txt, times.txt
//! <root>/poses/<NN>.txt
//! ```

use std::path::{Path, PathBuf};

use crate::calib::OdometryCalib;
use crate::error::{DataError, Result};
use crate::geometry::Mat4;
use crate::poses::read_poses;

/// A KITTI odometry root.
#[derive(Debug, Clone)]
pub struct KittiOdometry {
    root: PathBuf,
}

impl KittiOdometry {
    /// A root directory (containing `sequences/` and `poses/`).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `<root>/sequences/<NN>`.
    pub fn sequence_dir(&self, seq: u32) -> PathBuf {
        self.root.join("sequences").join(format!("{seq:02}"))
    }

    /// Canonical image path `sequences/NN/image_{cam}/<%06d>.png` (where the writer puts it).
    pub fn image_path(&self, seq: u32, cam: usize, frame: u32) -> PathBuf {
        self.sequence_dir(seq)
            .join(format!("image_{cam}"))
            .join(format!("{frame:06}.png"))
    }

    /// The existing image file among `.png`, `.jpg`, `data/<%06d>.jpg` (BBD), or a missing-frame error.
    pub fn find_image(&self, seq: u32, cam: usize, frame: u32) -> Result<PathBuf> {
        let dir = self.sequence_dir(seq).join(format!("image_{cam}"));
        let candidates = [
            dir.join(format!("{frame:06}.png")),
            dir.join(format!("{frame:06}.jpg")),
            dir.join("data").join(format!("{frame:06}.jpg")),
            dir.join("data").join(format!("{frame:06}.png")),
        ];
        candidates
            .iter()
            .find(|p| p.exists())
            .cloned()
            .ok_or_else(|| DataError::MissingFrame {
                path: candidates[0].clone(),
                needed_by: format!("odometry sequence {seq:02} frame {frame}"),
            })
    }

    /// Number of frames of camera `cam` in a sequence (files in `image_{cam}`).
    pub fn num_frames(&self, seq: u32, cam: usize) -> Result<usize> {
        let dir = self.sequence_dir(seq).join(format!("image_{cam}"));
        let dir = if dir.join("data").is_dir() {
            dir.join("data")
        } else {
            dir
        };
        let rd = std::fs::read_dir(&dir).map_err(|e| DataError::io(&dir, e))?;
        Ok(rd
            .filter_map(|e| e.ok())
            .filter(|e| {
                e.path()
                    .extension()
                    .is_some_and(|x| x == "png" || x == "jpg")
            })
            .count())
    }

    /// `sequences/NN/calib.txt`.
    pub fn calib(&self, seq: u32) -> Result<OdometryCalib> {
        OdometryCalib::read(&self.sequence_dir(seq).join("calib.txt"))
    }

    /// `poses/NN.txt` path.
    pub fn poses_path(&self, seq: u32) -> PathBuf {
        self.root.join("poses").join(format!("{seq:02}.txt"))
    }

    /// Ground-truth camera-0 poses (camera-to-world, world = frame 0).
    pub fn poses(&self, seq: u32) -> Result<Vec<Mat4>> {
        read_poses(&self.poses_path(seq))
    }
}
