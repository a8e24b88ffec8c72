//! The run's metrics file (JSON lines, one per step and one per validation) and a PNG of the
//! loss curve.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::checkpoint::Position;
use crate::error::{Result, TrainError};

/// One training step, as logged.
#[derive(Debug, Clone, Serialize)]
pub struct StepRecord {
    /// `"step"`.
    pub kind: &'static str,
    /// Run epoch.
    pub epoch: usize,
    /// Global step (1-based after the step).
    pub step: usize,
    /// Total loss.
    pub loss: f32,
    /// Loss per active scale.
    pub loss_per_scale: Vec<f32>,
    /// Learning rate.
    pub lr: f64,
    /// Curriculum threshold τ.
    pub tau: f64,
    /// `k_histogram[k]`: samples of the batch with selected offset k (0 = stereo only).
    pub k_histogram: Vec<usize>,
    /// Share of scale-0 pixels won by an identity term.
    pub automask_share: f32,
    /// Wall time of the step in milliseconds.
    pub step_ms: f64,
    /// Where the step's time went (milliseconds).
    pub phase_ms: PhaseTimes,
}

/// Wall time of each phase of one training step, in milliseconds (they add up to `step_ms`).
/// CPU backends run synchronously, so each figure is that phase's own work; on a GPU backend
/// work queued in one phase may be counted in a later one.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PhaseTimes {
    /// Waiting for the loader's next batch (zero when prefetching keeps up).
    pub data_wait: f64,
    /// Stacking the samples into tensors on the device.
    pub collate: f64,
    /// Depth network forward.
    pub depth: f64,
    /// Pose network forward(s) and pose composition.
    pub pose: f64,
    /// Warping, photometric and smoothness terms, and the total (its value read back).
    pub loss: f64,
    /// Backward pass.
    pub backward: f64,
    /// Optimiser step.
    pub optimizer: f64,
}

/// Appends records to `metrics.jsonl`.
#[derive(Debug)]
pub struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Opens (appending) `run/metrics.jsonl`.
    pub fn open(run: &Path) -> Result<Self> {
        let path = run.join("metrics.jsonl");
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| TrainError::io(&path, e))?;
        Ok(Self { path, file })
    }

    /// Opens `run/metrics.jsonl` for a run resumed at `pos`, first cutting it back to what that
    /// position had logged: step records up to `pos.global_step`, validation records of the
    /// epochs before `pos.epoch`. The steps after the checkpoint are trained again and logged
    /// again, so without the cut they would appear twice; a line cut short by a kill is dropped.
    /// The file is rewritten beside itself and renamed into place.
    pub fn open_resumed(run: &Path, pos: Position) -> Result<Self> {
        let path = run.join("metrics.jsonl");
        if path.exists() {
            let text = std::fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
            let kept: String = text
                .lines()
                .filter(|line| {
                    let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                        return false;
                    };
                    let n = |k: &str| v[k].as_u64().map(|x| x as usize);
                    match v["kind"].as_str() {
                        Some("step") => n("step").is_some_and(|s| s <= pos.global_step),
                        Some("validation") => n("epoch").is_some_and(|e| e < pos.epoch),
                        _ => true,
                    }
                })
                .map(|l| format!("{l}\n"))
                .collect();
            let tmp = run.join(".metrics.jsonl.tmp");
            std::fs::write(&tmp, kept).map_err(|e| TrainError::io(&tmp, e))?;
            std::fs::rename(&tmp, &path).map_err(|e| TrainError::io(&path, e))?;
        }
        Self::open(run)
    }

    /// Writes one record as a JSON line.
    pub fn write<T: Serialize>(&mut self, record: &T) -> Result<()> {
        let line = serde_json::to_string(record).map_err(|e| TrainError::io(&self.path, e))?;
        writeln!(self.file, "{line}").map_err(|e| TrainError::io(&self.path, e))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Draws the step losses of `metrics.jsonl` as an 800x400 PNG line plot (min-max scaled; grey
/// vertical lines mark epoch boundaries).
pub fn plot_loss_curve(metrics: &Path, out: &Path) -> Result<()> {
    let text = std::fs::read_to_string(metrics).map_err(|e| TrainError::io(metrics, e))?;
    let mut points = Vec::new();
    let mut vlines = Vec::new();
    let mut last_epoch = None;
    for line in text.lines() {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| TrainError::io(metrics, e))?;
        if v["kind"] == "step" {
            let step = v["step"].as_u64().unwrap_or(0) as f64;
            let loss = v["loss"].as_f64().unwrap_or(f64::NAN);
            let epoch = v["epoch"].as_u64();
            if last_epoch.is_some() && epoch != last_epoch {
                vlines.push(step);
            }
            last_epoch = epoch;
            points.push((step, loss));
        }
    }
    let plot = eval::plot::Plot {
        width: 800,
        height: 400,
        series: vec![eval::plot::Series {
            points,
            color: [30, 90, 200],
            marker: 0,
        }],
        vlines,
        y_from_zero: false,
    };
    let r = plot.render();
    let img = image::RgbImage::from_raw(r.width, r.height, r.rgb)
        .ok_or_else(|| TrainError::io(out, "plot buffer has the wrong size"))?;
    img.save(out).map_err(|e| TrainError::io(out, e))
}
