//! The layout of a run folder, for writing (the trainer) and reading (evaluation, inference,
//! reports). ARCHITECTURE.md describes the same layout for users:
//!
//! ```text
//! RUN/
//!   config.toml                 the configuration the run trains (written once, at the start)
//!   checkpoints/LATEST          name of the newest complete checkpoint
//!   checkpoints/<name>/         networks.bpk, optimizer.bpk, state.json, SHA256SUMS
//!                               (see `checkpoint.rs`)
//!   metrics.jsonl               one JSON record per step and per validation
//!   val_previews/epoch_<e>/<i>.npy   scaled disparity of validation image i after epoch e
//!                               (the report's predictions per epoch; checkpoints get pruned)
//!   .lock                       held (an OS file lock) while a trainer runs in the folder
//!   train.log                   the log lines of `baseboost train` (plain text; resumes append)
//!   events.out.tfevents.*       the same scalars for TensorBoard, and validation previews
//!                               (one file per start or resume; `tensorboard --logdir RUN`)
//!   loss_curve.png (+ .svg)     training curves, drawn at the end: loss (total, per scale) and
//!                               automask share per step, validation AbsRel and δ<1.25 per epoch
//!   curriculum.png (+ .svg)     τ per step and the share of each selected offset k per epoch
//!   depth.bpk, pose.bpk         final networks (burnpack)
//!   SHA256SUMS                  SHA-256 of the four final weight files, checked on load
//!   depth.safetensors, pose.safetensors   the same, burn's module paths with PyTorch's BatchNorm
//!                               names (`baseboost export` writes Monodepth2's names)
//!   results.json, depth/        the end-of-run test and a few predictions (`baseboost train`)
//! ```

use std::path::{Path, PathBuf};

use crate::checkpoint::Checkpoints;
use crate::checksum;
use crate::config::TrainConfig;
use crate::error::{Result, TrainError};
use crate::networks::Networks;

const CONFIG: &str = "config.toml";
const METRICS: &str = "metrics.jsonl";
const LOSS_CURVE: &str = "loss_curve.png";
const CURRICULUM: &str = "curriculum.png";
const RESULTS: &str = "results.json";
const LOG: &str = "train.log";
const VAL_PREVIEWS: &str = "val_previews";
const LOCK: &str = ".lock";
const PREVIEWS: &str = "depth";

/// One of the two trained networks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Net {
    /// The depth network.
    Depth,
    /// The pose network.
    Pose,
}

/// How final weights are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightsFormat {
    /// burn's burnpack (`.bpk`), what this project loads back.
    Burnpack,
    /// safetensors with PyTorch's parameter names.
    Safetensors,
}

/// A run folder (it need not exist yet).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunFolder {
    dir: PathBuf,
}

impl RunFolder {
    /// The run folder at `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The folder itself.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `config.toml`.
    pub fn config_path(&self) -> PathBuf {
        self.dir.join(CONFIG)
    }

    /// Whether a run was started here (its `config.toml` exists).
    pub fn holds_run(&self) -> bool {
        self.config_path().is_file()
    }

    /// The run's configuration.
    pub fn read_config(&self) -> Result<TrainConfig> {
        Ok(TrainConfig::load(&self.config_path())?)
    }

    /// Creates the folder and writes `config.toml`.
    pub(crate) fn write_config(&self, config: &TrainConfig) -> Result<()> {
        std::fs::create_dir_all(&self.dir).map_err(|e| TrainError::io(&self.dir, e))?;
        Ok(data::write_atomic(
            &self.config_path(),
            config.to_toml()?.as_bytes(),
        )?)
    }

    /// The checkpoints of the run.
    pub fn checkpoints(&self) -> Checkpoints {
        Checkpoints::new(&self.dir)
    }

    /// `metrics.jsonl`.
    pub fn metrics_path(&self) -> PathBuf {
        self.dir.join(METRICS)
    }

    /// `val_previews/epoch_<epoch>/<i>.npy`: the scaled disparity (`[h, w]` float32) the
    /// network predicted for validation image `i` after `epoch`.
    pub fn val_preview_path(&self, epoch: usize, i: usize) -> PathBuf {
        self.dir
            .join(VAL_PREVIEWS)
            .join(format!("epoch_{epoch:03}"))
            .join(format!("{i}.npy"))
    }

    /// Writes an epoch's validation previews (a resume that validates the epoch again writes
    /// the same maps).
    pub(crate) fn write_val_previews(&self, epoch: usize, maps: &[eval::DepthMap]) -> Result<()> {
        for (i, m) in maps.iter().enumerate() {
            let path = self.val_preview_path(epoch, i);
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
            }
            data::npy::write_f32(&path, &[m.height, m.width], &m.data)?;
        }
        Ok(())
    }

    /// Takes the run folder's exclusive lock (`.lock`, an OS file lock that ends with the
    /// process, so a killed run leaves nothing stale), held as long as the returned file lives.
    /// A second trainer on the same folder is refused instead of interleaving its logs.
    pub(crate) fn lock(&self) -> Result<std::fs::File> {
        let path = self.dir.join(LOCK);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| TrainError::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => Ok(file),
            Err(std::fs::TryLockError::WouldBlock) => Err(TrainError::Locked { path }),
            Err(std::fs::TryLockError::Error(e)) => Err(TrainError::io(&path, e)),
        }
    }

    /// Refuses a run folder that is, or holds anywhere inside it, a symbolic link: the trainer
    /// writes and appends to its files, and a link planted there would have it write elsewhere.
    pub(crate) fn refuse_links(&self) -> Result<()> {
        fn walk(dir: &Path) -> Result<()> {
            let Ok(entries) = std::fs::read_dir(dir) else {
                return Ok(());
            };
            for entry in entries {
                let entry = entry.map_err(|e| TrainError::io(dir, e))?;
                let path = entry.path();
                let kind = entry.file_type().map_err(|e| TrainError::io(&path, e))?;
                if kind.is_symlink() {
                    return Err(TrainError::Link { path });
                }
                if kind.is_dir() {
                    walk(&path)?;
                }
            }
            Ok(())
        }
        if std::fs::symlink_metadata(&self.dir).is_ok_and(|m| m.file_type().is_symlink()) {
            return Err(TrainError::Link {
                path: self.dir.clone(),
            });
        }
        walk(&self.dir)
    }

    /// `train.log`: the command line's log lines of the run.
    pub fn log_path(&self) -> PathBuf {
        self.dir.join(LOG)
    }

    /// `loss_curve.png`.
    pub fn loss_curve_path(&self) -> PathBuf {
        self.dir.join(LOSS_CURVE)
    }

    /// `curriculum.png`.
    pub fn curriculum_path(&self) -> PathBuf {
        self.dir.join(CURRICULUM)
    }

    /// `results.json`: the end-of-run test.
    pub fn results_path(&self) -> PathBuf {
        self.dir.join(RESULTS)
    }

    /// `depth/`: a few test images with their predictions.
    pub fn previews_dir(&self) -> PathBuf {
        self.dir.join(PREVIEWS)
    }

    /// The final weights of `net` in `format`.
    pub fn weights(&self, net: Net, format: WeightsFormat) -> PathBuf {
        let name = match net {
            Net::Depth => "depth",
            Net::Pose => "pose",
        };
        let ext = match format {
            WeightsFormat::Burnpack => "bpk",
            WeightsFormat::Safetensors => "safetensors",
        };
        self.dir.join(format!("{name}.{ext}"))
    }

    /// Checks the folder before any work: a new run needs a missing or empty folder (a folder of
    /// other files is never written into), a resumed one the run's own `config.toml` with the
    /// same configuration. Nothing is written here.
    pub(crate) fn check_for(&self, config: &TrainConfig, resume: bool) -> Result<()> {
        let dir = &self.dir;
        if self.config_path().exists() {
            if !resume {
                return Err(TrainError::RunExists { path: dir.clone() });
            }
            if &self.read_config()? != config {
                return Err(TrainError::Config(format!(
                    "{}: the run was started with a different configuration; resume it with that one",
                    self.config_path().display()
                )));
            }
            return Ok(());
        }
        if resume {
            return Err(TrainError::io(
                dir,
                "--resume names a folder without a run (no config.toml)",
            ));
        }
        if dir.exists() {
            let mut entries = std::fs::read_dir(dir).map_err(|e| TrainError::io(dir, e))?;
            if entries.next().is_some() {
                return Err(TrainError::io(
                    dir,
                    "the folder is not empty and holds no run; choose a new or empty --out",
                ));
            }
        }
        Ok(())
    }

    /// Writes the final depth and pose networks in both formats; replaces earlier finals of the
    /// run.
    pub(crate) fn save_final(&self, nets: &Networks) -> Result<()> {
        let mut names = Vec::new();
        for net in [Net::Depth, Net::Pose] {
            for format in [WeightsFormat::Burnpack, WeightsFormat::Safetensors] {
                let path = self.weights(net, format);
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                // Written beside the target and renamed: a failure (disk full) leaves the
                // previous file, or none, but never half of one.
                let tmp = self.dir.join(format!(".{name}.tmp"));
                if tmp.exists() {
                    std::fs::remove_file(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
                }
                let written = match (net, format) {
                    (Net::Depth, WeightsFormat::Burnpack) => {
                        model::weights::save_burnpack(&nets.depth, &tmp, false)
                    }
                    (Net::Pose, WeightsFormat::Burnpack) => {
                        model::weights::save_burnpack(&nets.pose, &tmp, false)
                    }
                    (Net::Depth, WeightsFormat::Safetensors) => {
                        model::weights::save_safetensors(&nets.depth, &tmp)
                    }
                    (Net::Pose, WeightsFormat::Safetensors) => {
                        model::weights::save_safetensors(&nets.pose, &tmp)
                    }
                };
                if let Err(e) = written {
                    let _ = std::fs::remove_file(&tmp);
                    return Err(e.into());
                }
                if format == WeightsFormat::Safetensors {
                    // The safetensors writer creates its file private (0600); give it the
                    // burnpack's permissions, which follow the user's umask.
                    let bpk = self.weights(net, WeightsFormat::Burnpack);
                    let perms = std::fs::metadata(&bpk)
                        .map_err(|e| TrainError::io(&bpk, e))?
                        .permissions();
                    std::fs::set_permissions(&tmp, perms).map_err(|e| TrainError::io(&tmp, e))?;
                }
                std::fs::rename(&tmp, &path).map_err(|e| TrainError::io(&path, e))?;
                names.push(name);
            }
        }
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        checksum::write_sums(&self.dir, &names)
    }

    /// Checks a weights file of this run against the run's `SHA256SUMS` (written with the final
    /// networks) before it is loaded; a file outside the run folder, or one the sums do not
    /// list, is not checked.
    pub fn verify_weights(&self, file: &Path) -> Result<()> {
        let (Some(parent), Some(name)) = (file.parent(), file.file_name()) else {
            return Ok(());
        };
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if !same(parent, &self.dir) {
            return Ok(());
        }
        checksum::verify(&self.dir, &name.to_string_lossy())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_follow_the_documented_layout() {
        let run = RunFolder::new("runs/x");
        assert_eq!(run.config_path(), Path::new("runs/x/config.toml"));
        assert_eq!(run.metrics_path(), Path::new("runs/x/metrics.jsonl"));
        assert_eq!(run.loss_curve_path(), Path::new("runs/x/loss_curve.png"));
        assert_eq!(run.curriculum_path(), Path::new("runs/x/curriculum.png"));
        assert_eq!(
            run.weights(Net::Pose, WeightsFormat::Safetensors),
            Path::new("runs/x/pose.safetensors")
        );
        assert_eq!(
            run.weights(Net::Depth, WeightsFormat::Burnpack),
            Path::new("runs/x/depth.bpk")
        );
        assert!(!run.holds_run());
    }

    #[test]
    fn a_second_lock_on_a_run_folder_is_refused_until_the_first_ends() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunFolder::new(dir.path());
        let first = run.lock().unwrap();
        let err = run.lock().unwrap_err();
        assert!(matches!(err, TrainError::Locked { .. }), "{err}");
        assert!(
            err.to_string().contains("another baseboost process"),
            "{err}"
        );
        drop(first);
        run.lock().expect("free again once the holder is gone");
    }

    #[test]
    fn a_folder_of_other_files_is_refused_and_a_resume_needs_a_run() {
        let dir = std::env::temp_dir().join(format!("baseboost-runfolder-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let run = RunFolder::new(&dir);
        let cfg = TrainConfig::default();
        assert!(
            run.check_for(&cfg, false).is_ok(),
            "an empty folder is fine"
        );
        let e = run.check_for(&cfg, true).unwrap_err().to_string();
        assert!(e.contains("no config.toml"), "{e}");
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        let e = run.check_for(&cfg, false).unwrap_err().to_string();
        assert!(e.contains("not empty"), "{e}");
        std::fs::remove_file(dir.join("notes.txt")).unwrap();
        run.write_config(&cfg).unwrap();
        assert!(run.holds_run());
        assert_eq!(run.read_config().unwrap(), cfg);
        assert!(matches!(
            run.check_for(&cfg, false),
            Err(TrainError::RunExists { .. })
        ));
        assert!(run.check_for(&cfg, true).is_ok());
        let mut other = cfg.clone();
        other.run.seed += 1;
        let e = run.check_for(&other, true).unwrap_err().to_string();
        assert!(e.contains("different configuration"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
