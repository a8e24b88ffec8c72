//! The synthetic driving world (`baseboost synth`): procedural streets rendered by ray casting with exact
//! depth, poses and moving objects, written in the real layouts (KITTI raw with calibration,
//! velodyne and improved ground truth; MD2 split files and BBD's baseline file; a KITTI odometry
//! copy; SYNS test sets in both layouts) so every loader, training and evaluation run end to end.
//!
//! Output tree of [`ensure_dataset`] (`DIR`):
//! ```text
//! DIR/manifest.json                         seed and settings; reused when equal, never overwritten
//! DIR/kitti/<date>/calib_cam_to_cam.txt, calib_velo_to_cam.txt
//! DIR/kitti/<date>/<date>_drive_<id>_sync/image_0{2,3}/data/<%010d>.png
//!     .../velodyne_points/data/<%010d>.bin, .../proj_depth/groundtruth/image_0{2,3}/<%010d>.png
//!     .../poses.txt                         rectified camera-0 poses (odometry format, frame 0 = identity)
//! DIR/splits/synth/{train,val,test}_files.txt, train_files_baselines.txt
//! DIR/odometry/sequences/<NN>/image_{2,3}/<%06d>.png, calib.txt, times.txt; DIR/odometry/poses/<NN>.txt
//! DIR/syns_bbd/images/<scene>/<NN>.png, DIR/syns_bbd/<scene>/<NN>.npy, DIR/syns_bbd/splits/test_files.txt
//! DIR/syns_patches/<NN>/{images,depths,edges}/..., info.txt; DIR/syns_patches/splits/test_files.txt
//! ```

pub mod render;
pub mod rig;
pub mod texture;
pub mod trajectory;
pub mod world;

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::dataset::sample_seed;
use crate::error::{DataError, Result, write_atomic};
use crate::geometry::{Mat4, from_rt, rigid_inverse, rot_y};
use eval::Intrinsics;
use eval::intrinsics::{SYNS_HEIGHT, SYNS_WIDTH};

use crate::intrinsics::{KITTI_STEREO_BASELINE_M, MD2_KITTI_NORMALISED, MD2_STEREO_BASELINE};
use crate::kitti_raw::{CAM_TO_CAM, ImageExt, KittiRaw, VELO_TO_CAM, drive_folder};
use crate::npy;
use crate::poses::write_poses;
use crate::split::{Side, SplitLine, write_split};
use crate::velodyne::{DepthMap, write_depth_png, write_velodyne};
use render::{MAX_GT_DEPTH, Rendered, View};
use trajectory::Trajectory;
use world::World;

/// Version of the on-disk layout written by this module; part of the manifest check.
pub const FORMAT_VERSION: u32 = 1;
/// Name of the manifest file.
pub const MANIFEST: &str = "manifest.json";
/// Marker written while generating (holds the config), removed when the manifest is written.
const IN_PROGRESS: &str = "synth_incomplete.json";
/// The split name under `DIR/splits/`.
pub const SPLIT_NAME: &str = "synth";

/// Settings of a synthetic dataset. Everything here is recorded in the manifest.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SynthConfig {
    /// Master seed.
    pub seed: u64,
    /// Number of drives (≥ 3: split by drive into train / val / test; fewer: by frame ranges).
    pub drives: usize,
    /// Frames per drive.
    pub frames: usize,
    /// Written image width.
    pub width: usize,
    /// Written image height.
    pub height: usize,
    /// KITTI `<date>` directory name.
    pub date: String,
    /// Independently moving cars per drive.
    pub moving_cars: usize,
    /// Write velodyne scans.
    pub lidar: bool,
    /// Lidar azimuth half field of view (degrees, centred forward).
    pub lidar_half_fov_deg: f32,
    /// Lidar azimuth step (degrees).
    pub lidar_step_deg: f32,
    /// How many drives (the last ones: test, val, ...) get a KITTI-odometry copy, as sequences 09, 10, ...
    pub odometry_drives: usize,
    /// SYNS scenes.
    pub syns_scenes: usize,
    /// SYNS patches (images) per scene.
    pub syns_patches: usize,
    /// SYNS image size `(width, height)`; the SYNS virtual intrinsics are defined for 1242 x 376.
    pub syns_size: (usize, usize),
}

impl Default for SynthConfig {
    /// The default dataset of the main job: 5 drives x 80 frames at 640 x 192.
    fn default() -> Self {
        Self {
            seed: 0,
            drives: 5,
            frames: 80,
            width: 640,
            height: 192,
            date: "2000_01_01".into(),
            moving_cars: 3,
            lidar: true,
            lidar_half_fov_deg: 50.0,
            lidar_step_deg: 0.2,
            odometry_drives: 2,
            syns_scenes: 2,
            syns_patches: 4,
            syns_size: (SYNS_WIDTH, SYNS_HEIGHT),
        }
    }
}

impl SynthConfig {
    /// A tiny dataset for tests.
    pub fn tiny(seed: u64) -> Self {
        Self {
            seed,
            drives: 3,
            frames: 8,
            width: 96,
            height: 32,
            moving_cars: 2,
            lidar_step_deg: 0.5,
            odometry_drives: 1,
            syns_scenes: 1,
            syns_patches: 2,
            syns_size: (124, 38),
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(DataError::Config(m));
        if self.drives == 0 || self.frames < 3 {
            return bad(format!(
                "need at least 1 drive and 3 frames, got {} x {}",
                self.drives, self.frames
            ));
        }
        if self.width < 8 || self.height < 8 {
            return bad(format!(
                "image size {}x{} is too small",
                self.width, self.height
            ));
        }
        if self.odometry_drives > self.drives {
            return bad(format!(
                "odometry_drives {} > drives {}",
                self.odometry_drives, self.drives
            ));
        }
        if self.lidar
            && !(self.lidar_step_deg > 0.0
                && self.lidar_half_fov_deg > 0.0
                && self.lidar_half_fov_deg <= 90.0)
        {
            return bad("lidar step must be > 0 and half FOV in (0, 90]".into());
        }
        if self.date.contains('/') || self.date.is_empty() {
            return bad(format!("bad date directory name {:?}", self.date));
        }
        Ok(())
    }
}

/// What a drive is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Role {
    /// Training split.
    Train,
    /// Validation split.
    Val,
    /// Test split.
    Test,
    /// Drive split by frame ranges (fewer than 3 drives).
    Mixed,
}

/// Manifest entry of one drive.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DriveInfo {
    /// `<date>/<date>_drive_<id>_sync`.
    pub folder: String,
    /// Number of frames.
    pub frames: usize,
    /// Split role.
    pub role: Role,
    /// KITTI odometry sequence number of its copy.
    pub odometry_sequence: Option<u32>,
    /// Contains a full stop.
    pub has_stop: bool,
    /// Metres travelled.
    pub length_m: f32,
}

/// The manifest written as `DIR/manifest.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// The settings.
    pub config: SynthConfig,
    /// Normalised intrinsics the images were rendered with (MD2's).
    pub normalised_k: [f64; 4],
    /// Stereo baseline of the colour cameras in metres.
    pub stereo_baseline_m: f64,
    /// The same in MD2 pose units.
    pub stereo_baseline_units: f32,
    /// Drives.
    pub drives: Vec<DriveInfo>,
    /// KITTI raw root, relative to `DIR`.
    pub kitti_root: String,
    /// Split directory relative to `DIR` (`train_files.txt`, `val_files.txt`, `test_files.txt`,
    /// `train_files_baselines.txt`).
    pub split_dir: String,
    /// KITTI odometry root, relative to `DIR`.
    pub odometry_root: String,
    /// SYNS (BBD layout) root, relative to `DIR`.
    pub syns_bbd_root: String,
    /// SYNS-Patches (devkit layout) root, relative to `DIR`.
    pub syns_patches_root: String,
    /// Number of files written.
    pub files: usize,
    /// Bytes written.
    pub bytes: u64,
}

impl Manifest {
    /// Absolute KITTI root for a dataset at `dir`.
    pub fn kitti_root(&self, dir: &Path) -> PathBuf {
        dir.join(&self.kitti_root)
    }

    /// Absolute path of a split file (`"train"`, `"val"`, `"test"`, `"train_baselines"`).
    pub fn split_file(&self, dir: &Path, which: &str) -> PathBuf {
        dir.join(&self.split_dir).join(
            format!("{which}_files.txt").replace("train_baselines_files", "train_files_baselines"),
        )
    }
}

/// One drive of the world: its street, trajectory and the rig's cameras.
#[derive(Debug, Clone)]
pub struct Drive {
    /// Street.
    pub world: World,
    /// Motion and exposure.
    pub trajectory: Trajectory,
    /// Right-camera gain relative to the left.
    pub right_gain: f32,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
}

impl Drive {
    /// Builds drive `index` of a configuration (deterministic).
    pub fn new(config: &SynthConfig, index: usize) -> Self {
        let s = sample_seed(config.seed, 1, index as u64);
        let mut rng = ChaCha8Rng::seed_from_u64(s);
        let right_gain = rng.random_range(0.96..1.04);
        // The trajectory needs the lane; the world needs the drive length: draw the lane first.
        let probe = World::generate(s ^ 0x5752_4c44, 0.0, 0);
        let trajectory =
            Trajectory::generate(s ^ 0x5452_414a, config.frames, probe.lane_x, index == 0);
        let world = World::generate(s ^ 0x5752_4c44, trajectory.length(), config.moving_cars);
        Self {
            world,
            trajectory,
            right_gain,
            width: config.width,
            height: config.height,
        }
    }

    /// Rectified camera `cam` (0..3) to world at `frame`.
    pub fn camera_to_world(&self, frame: usize, cam: usize) -> Mat4 {
        self.trajectory.rig_to_world[frame] * rig::camera_to_rig(cam)
    }

    /// Pose of camera `cam` at frame `b` relative to frame `a`: maps points of camera-`a`
    /// coordinates to camera-`b` coordinates (`T_b←a = T_wb⁻¹ · T_wa`).
    pub fn relative_pose(
        &self,
        cam_a: usize,
        frame_a: usize,
        cam_b: usize,
        frame_b: usize,
    ) -> Mat4 {
        rigid_inverse(&self.camera_to_world(frame_b, cam_b)) * self.camera_to_world(frame_a, cam_a)
    }

    /// Renders camera 2 or 3 at a frame.
    pub fn render(&self, frame: usize, cam: usize) -> Rendered {
        let m = self.camera_to_world(frame, cam);
        let view = View {
            cam_to_world: to_view(&m),
            k: rig::intrinsics(self.width, self.height)
                .as_array()
                .map(|v| v as f32),
            width: self.width,
            height: self.height,
        };
        let gain = if cam == 3 || cam == 1 {
            self.right_gain
        } else {
            1.0
        };
        self.world
            .render(&view, frame as f32, self.trajectory.exposure[frame] * gain)
    }

    /// Velodyne scan at a frame (points in the velodyne frame).
    pub fn lidar(&self, frame: usize, config: &SynthConfig) -> Vec<crate::velodyne::VeloPoint> {
        let m = self.trajectory.rig_to_world[frame] * rig::velo_to_rig();
        self.world.lidar_scan(
            &to_view(&m),
            frame as f32,
            config.lidar_half_fov_deg,
            config.lidar_step_deg,
        )
    }
}

fn to_view(m: &Mat4) -> [[f32; 4]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)] as f32))
}

/// Dense ground truth from a render: z-depth where it is ≤ [`MAX_GT_DEPTH`], else 0.
pub fn gt_depth(r: &Rendered, width: usize, height: usize) -> DepthMap {
    DepthMap {
        width,
        height,
        data: r
            .depth
            .iter()
            .map(|&d| if d > 0.0 && d <= MAX_GT_DEPTH { d } else { 0.0 })
            .collect(),
    }
}

/// Depth-discontinuity edges: valid pixels whose 4-neighbour depth differs by more than 15 %
/// (log ratio) or is invalid (silhouettes against the sky).
pub fn depth_edges(d: &DepthMap) -> Vec<bool> {
    let (w, h) = (d.width, d.height);
    let thr = 1.15f32.ln();
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let v = d.at(x, y);
            if v <= 0.0 {
                continue;
            }
            let mut edge = false;
            for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                    continue;
                }
                let n = d.at(nx as usize, ny as usize);
                if n <= 0.0 || (v.ln() - n.ln()).abs() > thr {
                    edge = true;
                }
            }
            out[y * w + x] = edge;
        }
    }
    out
}

struct Written {
    files: usize,
    bytes: u64,
}

impl Written {
    fn add(&mut self, path: &Path) {
        self.files += 1;
        self.bytes += std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    }
}

fn roles(drives: usize) -> Vec<Role> {
    if drives < 3 {
        return vec![Role::Mixed; drives];
    }
    (0..drives)
        .map(|i| {
            if i == drives - 1 {
                Role::Test
            } else if i == drives - 2 {
                Role::Val
            } else {
                Role::Train
            }
        })
        .collect()
}

/// The manifest of the finished synthetic world in `dir`, whatever settings made it (`None`
/// when `dir` holds none); a manifest of another format version is an error naming it.
pub fn read_manifest(dir: &Path) -> Result<Option<Manifest>> {
    let mpath = dir.join(MANIFEST);
    if !mpath.exists() {
        return Ok(None);
    }
    let text = crate::error::read_text(&mpath)?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| DataError::parse_file(&mpath, format!("bad manifest: {e}")))?;
    if m.format_version != FORMAT_VERSION {
        return Err(DataError::ManifestMismatch {
            path: mpath,
            msg: format!("format version {} vs {FORMAT_VERSION}", m.format_version),
        });
    }
    Ok(Some(m))
}

/// Returns the manifest of the dataset at `dir`, generating it first if the directory is empty or
/// missing. A dataset made with the same settings is reused; one made with different settings,
/// or a non-empty directory that is not a finished synthetic dataset, is an error (never
/// overwritten). An interrupted generation with the same settings is redone.
pub fn ensure_dataset(dir: &Path, config: &SynthConfig) -> Result<Manifest> {
    ensure_dataset_with_progress(dir, config, &|_, _| {})
}

/// [`ensure_dataset`], calling `progress(frames_done, frames_total)` as the drives' frames are
/// rendered (from the rendering threads, in no particular order of frames; the counts only
/// grow). Nothing is reported when the dataset is reused.
pub fn ensure_dataset_with_progress(
    dir: &Path,
    config: &SynthConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Manifest> {
    config.validate()?;
    let mpath = dir.join(MANIFEST);
    if let Some(m) = read_manifest(dir)? {
        if &m.config != config {
            return Err(DataError::ManifestMismatch {
                path: mpath,
                msg: config_diff(&m.config, config),
            });
        }
        tracing::info!(dir = %dir.display(), "reusing synthetic dataset (manifest matches)");
        return Ok(m);
    }
    if dir.exists() {
        let marker = dir.join(IN_PROGRESS);
        let ours = marker.exists()
            && crate::error::read_text(&marker)
                .ok()
                .and_then(|t| serde_json::from_str::<SynthConfig>(&t).ok())
                .as_ref()
                == Some(config);
        let empty = std::fs::read_dir(dir)
            .map_err(|e| DataError::io(dir, e))?
            .next()
            .is_none();
        if !ours && !empty {
            return Err(DataError::ManifestMismatch {
                path: mpath,
                msg: "directory is not empty and holds no finished synthetic dataset with these settings".into(),
            });
        }
    }
    generate(dir, config, progress)
}

fn config_diff(a: &SynthConfig, b: &SynthConfig) -> String {
    let (va, vb) = (
        serde_json::to_value(a).unwrap_or_default(),
        serde_json::to_value(b).unwrap_or_default(),
    );
    let (Some(oa), Some(ob)) = (va.as_object(), vb.as_object()) else {
        return "settings differ".into();
    };
    let diffs: Vec<String> = oa
        .iter()
        .filter(|(k, v)| ob.get(*k) != Some(v))
        .map(|(k, v)| format!("{k}: existing {v}, requested {}", ob[k]))
        .collect();
    diffs.join("; ")
}

/// Generates the dataset unconditionally (use [`ensure_dataset`]).
fn generate(
    dir: &Path,
    config: &SynthConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Manifest> {
    let start = std::time::Instant::now();
    let total_frames = config.drives * config.frames;
    let frames_done = std::sync::atomic::AtomicUsize::new(0);
    std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    let cfg_json =
        serde_json::to_string_pretty(config).map_err(|e| DataError::Config(e.to_string()))?;
    write_atomic(&dir.join(IN_PROGRESS), cfg_json.as_bytes())?;
    let kitti = KittiRaw::new(dir.join("kitti"), ImageExt::Png);
    let mut written = Written { files: 0, bytes: 0 };
    let date_dir = kitti.root().join(&config.date);
    let c2c = rig::cam_to_cam(config.width, config.height);
    let calib_time = "01-Jan-2000 00:00:00";
    c2c.write(&date_dir.join(CAM_TO_CAM), calib_time)?;
    rig::velo_to_cam().write(&date_dir.join(VELO_TO_CAM), calib_time)?;
    written.add(&date_dir.join(CAM_TO_CAM));
    written.add(&date_dir.join(VELO_TO_CAM));

    let roles = roles(config.drives);
    let mut infos = Vec::new();
    let mut split_lines: [Vec<SplitLine>; 4] = Default::default(); // train, val, test, baselines
    let mut rendered_frames = 0usize;
    let drives = DriveWriter {
        kitti: &kitti,
        config,
        frames_done: &frames_done,
        total_frames,
        progress,
    };
    for (d, &role) in roles.iter().enumerate() {
        infos.push(drives.write(d, role, &mut written, &mut split_lines)?);
        rendered_frames += 2 * config.frames;
    }
    write_splits(dir, &split_lines, &mut written)?;
    write_odometry(dir, config, &kitti, &mut infos, &mut written)?;
    write_syns(dir, config, &mut written)?;
    let manifest = Manifest {
        format_version: FORMAT_VERSION,
        config: config.clone(),
        normalised_k: MD2_KITTI_NORMALISED,
        stereo_baseline_m: KITTI_STEREO_BASELINE_M,
        stereo_baseline_units: MD2_STEREO_BASELINE,
        drives: infos,
        kitti_root: "kitti".into(),
        split_dir: format!("splits/{SPLIT_NAME}"),
        odometry_root: "odometry".into(),
        syns_bbd_root: "syns_bbd".into(),
        syns_patches_root: "syns_patches".into(),
        files: written.files,
        bytes: written.bytes,
    };
    let json =
        serde_json::to_string_pretty(&manifest).map_err(|e| DataError::Config(e.to_string()))?;
    write_atomic(&dir.join(MANIFEST), json.as_bytes())?;
    std::fs::remove_file(dir.join(IN_PROGRESS))
        .map_err(|e| DataError::io(dir.join(IN_PROGRESS), e))?;
    let secs = start.elapsed().as_secs_f64();
    tracing::info!(
        dir = %dir.display(),
        files = manifest.files,
        mbytes = manifest.bytes as f64 / 1e6,
        seconds = secs,
        camera_frames_per_s = rendered_frames as f64 / secs,
        "synthetic dataset written"
    );
    Ok(manifest)
}

/// What writing one drive needs: the tree, the config and the shared progress count.
struct DriveWriter<'a> {
    kitti: &'a KittiRaw,
    config: &'a SynthConfig,
    frames_done: &'a std::sync::atomic::AtomicUsize,
    total_frames: usize,
    progress: &'a (dyn Fn(usize, usize) + Sync),
}

impl DriveWriter<'_> {
    /// Renders drive `d` (both cameras, improved ground truth, scans), writes its poses and
    /// adds its split lines (train, val, test, train with baselines) for its `role`.
    fn write(
        &self,
        d: usize,
        role: Role,
        written: &mut Written,
        split_lines: &mut [Vec<SplitLine>; 4],
    ) -> Result<DriveInfo> {
        let config = self.config;
        let drive = Drive::new(config, d);
        let folder = drive_folder(&config.date, d as u32 + 1);
        for p in self.render_frames(&drive, &folder)? {
            written.add(&p);
        }
        let rel: Vec<Mat4> = {
            let p0 = rigid_inverse(&drive.trajectory.rig_to_world[0]);
            drive
                .trajectory
                .rig_to_world
                .iter()
                .map(|m| p0 * m)
                .collect()
        };
        let pose_path = self.kitti.root().join(&folder).join("poses.txt");
        write_poses(&pose_path, &rel)?;
        written.add(&pose_path);
        add_split_lines(config, &drive, &folder, role, split_lines);
        Ok(DriveInfo {
            folder,
            frames: config.frames,
            role,
            odometry_sequence: None,
            has_stop: drive.trajectory.has_stop,
            length_m: drive.trajectory.length(),
        })
    }

    /// Renders and writes every frame of `drive` in parallel (both cameras and their improved
    /// ground truth, and the scan): the paths written, in frame order.
    fn render_frames(&self, drive: &Drive, folder: &str) -> Result<Vec<PathBuf>> {
        let (kitti, config) = (self.kitti, self.config);
        let results: Vec<Result<Vec<PathBuf>>> = (0..config.frames)
            .into_par_iter()
            .map(|f| {
                let mut paths = Vec::new();
                for (side, cam) in [(Side::Left, 2), (Side::Right, 3)] {
                    let r = drive.render(f, cam);
                    let p = kitti.image_path(folder, f as u32, side);
                    r.rgb.save(&p)?;
                    paths.push(p);
                    let g = kitti.improved_gt_path(folder, f as u32, side);
                    write_depth_png(&g, &gt_depth(&r, config.width, config.height))?;
                    paths.push(g);
                }
                if config.lidar {
                    let p = kitti.velodyne_path(folder, f as u32);
                    write_velodyne(&p, &drive.lidar(f, config))?;
                    paths.push(p);
                }
                let done = self
                    .frames_done
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
                    + 1;
                (self.progress)(done, self.total_frames);
                Ok(paths)
            })
            .collect();
        let mut all = Vec::new();
        for r in results {
            all.extend(r?);
        }
        Ok(all)
    }
}

/// Adds the split lines of `drive` for its `role`: train and val frames with both neighbours
/// (both cameras; train also with its baseline), test every frame (left camera).
fn add_split_lines(
    config: &SynthConfig,
    drive: &Drive,
    folder: &str,
    role: Role,
    split_lines: &mut [Vec<SplitLine>; 4],
) {
    let m = config.frames;
    let units = MD2_STEREO_BASELINE as f64 / KITTI_STEREO_BASELINE_M;
    let baseline = |f: usize, side: Side| -> f64 {
        let (a, b) = if f + 1 < m { (f, f + 1) } else { (f - 1, f) };
        let t = drive.relative_pose(side.camera(), a, side.camera(), b);
        (t[(0, 3)].powi(2) + t[(1, 3)].powi(2) + t[(2, 3)].powi(2)).sqrt() * units
    };
    let line = |f: usize, side: Side, b: Option<f64>| SplitLine {
        folder: folder.to_string(),
        frame: f as u32,
        side,
        baseline: b,
    };
    let ranges: Vec<(usize, std::ops::Range<usize>)> = match role {
        Role::Train => vec![(0, 1..m - 1)],
        Role::Val => vec![(1, 1..m - 1)],
        Role::Test => vec![(2, 0..m)],
        Role::Mixed => {
            let (a, b) = ((m * 7 / 10).max(2), (m * 85 / 100).max(3).min(m));
            vec![
                (0, 1..a.saturating_sub(1).max(1)),
                (1, a..b.saturating_sub(1).max(a)),
                (2, b.min(m - 1)..m),
            ]
        }
    };
    for (which, range) in ranges {
        for f in range {
            let sides: &[Side] = if which == 2 {
                &[Side::Left]
            } else {
                &[Side::Left, Side::Right]
            };
            for &side in sides {
                split_lines[which].push(line(f, side, None));
                if which == 0 {
                    split_lines[3].push(line(f, side, Some(baseline(f, side))));
                }
            }
        }
    }
}

/// The four split files of the world.
fn write_splits(
    dir: &Path,
    split_lines: &[Vec<SplitLine>; 4],
    written: &mut Written,
) -> Result<()> {
    let split_dir = dir.join("splits").join(SPLIT_NAME);
    for (name, lines) in [
        "train_files.txt",
        "val_files.txt",
        "test_files.txt",
        "train_files_baselines.txt",
    ]
    .iter()
    .zip(split_lines)
    {
        let p = split_dir.join(name);
        write_split(&p, lines)?;
        written.add(&p);
    }
    Ok(())
}

/// KITTI odometry copies of the last drives as sequences 09, 10, ... (images, calibration,
/// times, poses); each copied drive's info records its sequence.
fn write_odometry(
    dir: &Path,
    config: &SynthConfig,
    kitti: &KittiRaw,
    infos: &mut [DriveInfo],
    written: &mut Written,
) -> Result<()> {
    let odo = crate::odometry::KittiOdometry::new(dir.join("odometry"));
    for k in 0..config.odometry_drives {
        let d = config.drives - 1 - k;
        let seq = 9 + k as u32;
        let folder = infos[d].folder.clone();
        for f in 0..config.frames {
            for (side, cam) in [(Side::Left, 2), (Side::Right, 3)] {
                let src = kitti.image_path(&folder, f as u32, side);
                let dst = odo.image_path(seq, cam, f as u32);
                if let Some(parent) = dst.parent() {
                    std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
                }
                std::fs::copy(&src, &dst).map_err(|e| DataError::io(&dst, e))?;
                written.add(&dst);
            }
        }
        let sd = odo.sequence_dir(seq);
        rig::odometry_calib(config.width, config.height).write(&sd.join("calib.txt"))?;
        let times: String = (0..config.frames)
            .map(|f| format!("{:e}\n", f as f64 * 0.1))
            .collect();
        write_atomic(&sd.join("times.txt"), times.as_bytes())?;
        let drive_poses = crate::poses::read_poses(&kitti.root().join(&folder).join("poses.txt"))?;
        write_poses(&odo.poses_path(seq), &drive_poses)?;
        for p in [
            sd.join("calib.txt"),
            sd.join("times.txt"),
            odo.poses_path(seq),
        ] {
            written.add(&p);
        }
        infos[d].odometry_sequence = Some(seq);
    }
    Ok(())
}

/// Renders the patches of SYNS scene `scene` with the camera `k` (fx, fy, cx, cy in pixels):
/// views along the lane of a world of its own, one every 20 m with a random offset and yaw.
fn render_syns_scene(config: &SynthConfig, scene: usize, k: [f32; 4]) -> Vec<Rendered> {
    let (w, h) = config.syns_size;
    let seed = sample_seed(config.seed, 2, scene as u64);
    let world = World::generate(seed, 120.0, config.moving_cars);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5359_4e53);
    // The poses are drawn first, in order, so the random stream does not depend on rendering.
    let poses: Vec<(Mat4, usize)> = (0..config.syns_patches)
        .map(|j| {
            let z = 5.0 + j as f64 * 20.0 + rng.random_range(0.0..10.0);
            let yaw = rng.random_range(-0.6..0.6);
            let x = f64::from(world.lane_x) + rng.random_range(-1.0..1.0);
            (from_rt(&rot_y(yaw), [x, 0.0, z]), j)
        })
        .collect();
    poses
        .into_iter()
        .map(|(m, j)| {
            world.render(
                &View {
                    cam_to_world: to_view(&m),
                    k,
                    width: w,
                    height: h,
                },
                j as f32,
                1.0,
            )
        })
        .collect()
}

/// Writes item `item` of a SYNS-Patches scene folder `sd`: image, depth and depth edges.
fn write_syns_patch(
    sd: &Path,
    item: &str,
    r: &Rendered,
    depth: &DepthMap,
    written: &mut Written,
) -> Result<()> {
    let (w, h) = (depth.width, depth.height);
    let p = sd.join("images").join(format!("{item}.png"));
    r.rgb.save(&p)?;
    written.add(&p);
    let p = sd.join("depths").join(format!("{item}.npy"));
    npy::write_f32(&p, &[h, w], &depth.data)?;
    written.add(&p);
    let edges: Vec<u8> = depth_edges(depth)
        .into_iter()
        .map(|e| if e { 255 } else { 0 })
        .collect();
    let p = sd.join("edges").join(format!("{item}.png"));
    std::fs::create_dir_all(sd.join("edges")).map_err(|e| DataError::io(sd.join("edges"), e))?;
    image::save_buffer(&p, &edges, w as u32, h as u32, image::ExtendedColorType::L8).map_err(
        |source| DataError::Image {
            path: p.clone(),
            source,
        },
    )?;
    written.add(&p);
    Ok(())
}

fn write_syns(dir: &Path, config: &SynthConfig, written: &mut Written) -> Result<()> {
    let (w, h) = config.syns_size;
    // The SYNS virtual camera, scaled if a smaller size was asked for.
    let s = Intrinsics::syns(SYNS_WIDTH, SYNS_HEIGHT).as_array();
    let (sx, sy) = (w as f64 / SYNS_WIDTH as f64, h as f64 / SYNS_HEIGHT as f64);
    let k = [s[0] * sx, s[1] * sy, s[2] * sx, s[3] * sy].map(|v| v as f32);
    let bbd = dir.join("syns_bbd");
    let patches = dir.join("syns_patches");
    let mut bbd_split = String::new();
    let mut patch_split = String::new();
    for scene in 0..config.syns_scenes {
        let bbd_scene = format!("syns-scene-{}", scene + 1);
        let patch_scene = format!("{:02}", scene + 1);
        for (j, r) in render_syns_scene(config, scene, k).iter().enumerate() {
            let item = format!("{j:02}");
            let depth = DepthMap {
                width: w,
                height: h,
                data: r.depth.clone(),
            };
            let p = bbd
                .join("images")
                .join(&bbd_scene)
                .join(format!("{item}.png"));
            r.rgb.save(&p)?;
            written.add(&p);
            let p = bbd.join(&bbd_scene).join(format!("{item}.npy"));
            npy::write_f32(&p, &[h, w], &depth.data)?;
            written.add(&p);
            write_syns_patch(&patches.join(&patch_scene), &item, r, &depth, written)?;
            bbd_split.push_str(&format!("{bbd_scene} {item}\n"));
            patch_split.push_str(&format!("{patch_scene} {item}.png\n"));
        }
        let info = patches.join(&patch_scene).join("info.txt");
        write_atomic(
            &info,
            format!("Scene: {patch_scene}\nScene Category: Urban: Synthetic street\n").as_bytes(),
        )?;
        written.add(&info);
    }
    for (p, text) in [
        (bbd.join("splits").join("test_files.txt"), bbd_split),
        (patches.join("splits").join("test_files.txt"), patch_split),
    ] {
        write_atomic(&p, text.as_bytes())?;
        written.add(&p);
    }
    Ok(())
}
