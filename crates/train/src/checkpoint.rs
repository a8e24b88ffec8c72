//! Crash-safe checkpoints of a run: networks (burnpack, parameter ids kept so the optimiser
//! state maps back), Adam state, and the position in the schedule. Each checkpoint is written
//! into a fresh folder that is renamed into place, and the `LATEST` pointer is replaced by
//! rename, so an interrupted write never damages the previous checkpoint. Each holds a
//! `SHA256SUMS` of its files, checked before it is loaded: a damaged checkpoint is refused and a
//! resume falls back to the previous intact one.
//!
//! All randomness of training is a pure function of `(seed, epoch, step)`, so the position is
//! the whole RNG state: a resumed run repeats an uninterrupted one bit for bit.

use std::path::{Path, PathBuf};

use burn::optim::ModuleOptimizer;
use serde::{Deserialize, Serialize};

use crate::checksum;
use crate::error::{Result, TrainError};
use crate::networks::Networks;

const LATEST: &str = "LATEST";
const NETWORKS: &str = "networks.bpk";
const OPTIMIZER: &str = "optimizer.bpk";
const STATE: &str = "state.json";

/// Where training stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Position {
    /// Run epoch being trained.
    pub epoch: usize,
    /// Steps of that epoch already done.
    pub step_in_epoch: usize,
    /// Steps done since the start of the run.
    pub global_step: usize,
}

/// The checkpoints folder of a run.
#[derive(Debug, Clone)]
pub struct Checkpoints {
    dir: PathBuf,
}

impl Checkpoints {
    /// `run/checkpoints`.
    pub fn new(run: &Path) -> Self {
        Self {
            dir: run.join("checkpoints"),
        }
    }

    /// The name of the checkpoint written when epoch `epoch` ends.
    pub fn end_of_epoch_name(epoch: usize) -> String {
        format!("epoch-{epoch:03}")
    }

    /// The checkpoint written when epoch `epoch` ends (e.g. a finished warm-up's).
    pub fn end_of_epoch(&self, epoch: usize) -> PathBuf {
        self.dir.join(Self::end_of_epoch_name(epoch))
    }

    /// Writes a checkpoint named `name` and points `LATEST` at it.
    pub fn save(
        &self,
        name: &str,
        nets: &Networks,
        optim: &ModuleOptimizer,
        pos: Position,
    ) -> Result<PathBuf> {
        std::fs::create_dir_all(&self.dir).map_err(|e| TrainError::io(&self.dir, e))?;
        let final_dir = self.dir.join(name);
        let tmp = self.dir.join(format!(".{name}.tmp"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        if let Err(e) = Self::fill(&tmp, nets, optim, pos) {
            // A full disk must not leave a half-written folder behind.
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        if final_dir.exists() {
            // Same name again (re-running a step after resume): replace the old copy.
            std::fs::remove_dir_all(&final_dir).map_err(|e| TrainError::io(&final_dir, e))?;
        }
        std::fs::rename(&tmp, &final_dir).map_err(|e| TrainError::io(&final_dir, e))?;
        let ptr_tmp = self.dir.join(".LATEST.tmp");
        std::fs::write(&ptr_tmp, name).map_err(|e| TrainError::io(&ptr_tmp, e))?;
        std::fs::rename(&ptr_tmp, self.dir.join(LATEST))
            .map_err(|e| TrainError::io(self.dir.join(LATEST), e))?;
        Ok(final_dir)
    }

    /// Writes a checkpoint's files into the folder `dir`.
    fn fill(dir: &Path, nets: &Networks, optim: &ModuleOptimizer, pos: Position) -> Result<()> {
        model::weights::save_burnpack(nets, &dir.join(NETWORKS), false)?;
        optim
            .save(dir.join(OPTIMIZER))
            .map_err(|e| TrainError::io(dir.join(OPTIMIZER), format!("{e:?}")))?;
        let state =
            serde_json::to_string_pretty(&pos).map_err(|e| TrainError::io(dir.join(STATE), e))?;
        std::fs::write(dir.join(STATE), state).map_err(|e| TrainError::io(dir.join(STATE), e))?;
        checksum::write_sums(dir, &[NETWORKS, OPTIMIZER, STATE])
    }

    /// Deletes the oldest complete checkpoints (by position) beyond the `keep` latest; the one
    /// `LATEST` names is always kept.
    pub fn prune(&self, keep: usize) -> Result<()> {
        let all = self.resume_candidates()?;
        for dir in all.into_iter().skip(keep) {
            std::fs::remove_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
        }
        Ok(())
    }

    /// The folder `LATEST` points at, if any.
    pub fn latest(&self) -> Result<Option<PathBuf>> {
        let ptr = self.dir.join(LATEST);
        if !ptr.exists() {
            return Ok(None);
        }
        let name = std::fs::read_to_string(&ptr).map_err(|e| TrainError::io(&ptr, e))?;
        let name = name.trim();
        // LATEST names one checkpoint folder of this run, nothing outside it.
        let plain = !name.is_empty()
            && Path::new(name)
                .components()
                .all(|c| matches!(c, std::path::Component::Normal(_)))
            && Path::new(name).components().count() == 1;
        if !plain {
            return Err(TrainError::io(
                &ptr,
                format!("expected the name of a checkpoint folder of this run, found {name:?}"),
            ));
        }
        let dir = self.dir.join(name);
        if !dir.join(STATE).exists() {
            return Err(TrainError::io(
                &dir,
                "LATEST points at an incomplete checkpoint",
            ));
        }
        Ok(Some(dir))
    }

    /// The checkpoints to resume from, best first: the one `LATEST` names, then every other
    /// complete checkpoint of the run, latest position first. A resume falls back along this
    /// list when a checkpoint cannot be read (a corrupt latest must not strand an intact older
    /// one); an unreadable `LATEST` is logged and skipped.
    pub fn resume_candidates(&self) -> Result<Vec<PathBuf>> {
        let mut out = Vec::new();
        match self.latest() {
            Ok(Some(dir)) => out.push(dir),
            Ok(None) => {}
            Err(e) => tracing::warn!(error = %e, "LATEST unusable; trying the other checkpoints"),
        }
        if !self.dir.exists() {
            return Ok(out);
        }
        let mut others: Vec<(usize, PathBuf)> = std::fs::read_dir(&self.dir)
            .map_err(|e| TrainError::io(&self.dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir() && !out.contains(p))
            .filter(|p| {
                !p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with('.'))
            })
            .filter_map(|p| {
                let text = std::fs::read_to_string(p.join(STATE)).ok()?;
                let pos: Position = serde_json::from_str(&text).ok()?;
                Some((pos.global_step, p))
            })
            .collect();
        others.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| b.1.cmp(&a.1)));
        out.extend(others.into_iter().map(|(_, p)| p));
        Ok(out)
    }

    /// Whether the checkpoint folder `dir` holds its networks (a pruned or unfinished one does
    /// not).
    pub fn has_networks(dir: &Path) -> bool {
        dir.join(NETWORKS).is_file() && dir.join(STATE).is_file()
    }

    /// Loads the networks of the checkpoint folder `dir` into `nets` (no optimiser state; for
    /// reports and evaluation of a checkpoint).
    pub fn load_networks(dir: &Path, nets: &mut Networks) -> Result<()> {
        checksum::verify(dir, NETWORKS)?;
        model::weights::load_burnpack(nets, &dir.join(NETWORKS), "networks")?;
        Ok(())
    }

    /// Loads a checkpoint folder into `nets` and `optim`.
    pub fn load(
        dir: &Path,
        nets: &mut Networks,
        optim: ModuleOptimizer,
    ) -> Result<(ModuleOptimizer, Position)> {
        for name in [NETWORKS, OPTIMIZER, STATE] {
            checksum::verify(dir, name)?;
        }
        model::weights::load_burnpack(nets, &dir.join(NETWORKS), "networks")?;
        let optim = optim
            .load(dir.join(OPTIMIZER))
            .map_err(|e| TrainError::io(dir.join(OPTIMIZER), format!("{e:?}")))?;
        let text = std::fs::read_to_string(dir.join(STATE))
            .map_err(|e| TrainError::io(dir.join(STATE), e))?;
        let pos = serde_json::from_str(&text).map_err(|e| TrainError::io(dir.join(STATE), e))?;
        Ok((optim, pos))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prune_keeps_the_latest_checkpoints_by_position() {
        let run = tempfile::tempdir().unwrap();
        let cps = Checkpoints::new(run.path());
        for (name, step) in [
            ("step-2", 2),
            ("epoch-000", 3),
            ("step-4", 4),
            ("step-6", 6),
        ] {
            let dir = cps.dir.join(name);
            std::fs::create_dir_all(&dir).unwrap();
            let pos = Position {
                epoch: 0,
                step_in_epoch: 0,
                global_step: step,
            };
            std::fs::write(dir.join(STATE), serde_json::to_string(&pos).unwrap()).unwrap();
        }
        std::fs::write(cps.dir.join(LATEST), "step-6").unwrap();
        cps.prune(2).unwrap();
        let mut left: Vec<String> = std::fs::read_dir(&cps.dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n != LATEST)
            .collect();
        left.sort();
        assert_eq!(left, ["step-4", "step-6"]);
    }

    #[test]
    fn latest_must_name_a_checkpoint_folder_of_the_run() {
        let run = tempfile::tempdir().unwrap();
        let cps = Checkpoints::new(run.path());
        assert!(cps.latest().unwrap().is_none());
        std::fs::create_dir_all(cps.dir.join("step_5")).unwrap();
        std::fs::write(cps.dir.join("step_5").join(STATE), "{}").unwrap();
        // An intact pointer, trailing newline and all.
        std::fs::write(cps.dir.join(LATEST), "step_5\n").unwrap();
        assert_eq!(cps.latest().unwrap(), Some(cps.dir.join("step_5")));
        // Outside the run, nested, or empty: refused with the pointer file named.
        for bad in ["../../elsewhere", "/tmp", "a/b", ""] {
            std::fs::write(cps.dir.join(LATEST), bad).unwrap();
            let e = cps.latest().unwrap_err().to_string();
            assert!(
                e.contains("LATEST") && e.contains("checkpoint folder of this run"),
                "{bad:?}: {e}"
            );
        }
    }
}
