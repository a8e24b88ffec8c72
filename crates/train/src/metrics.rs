//! The run's metrics file (JSON lines, one per step and one per validation) and a PNG of the
//! loss curve.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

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

/// Draws the step losses of `metrics.jsonl` as a PNG line plot (log-free, min-max scaled; grey
/// vertical lines mark epochs).
pub fn plot_loss_curve(metrics: &Path, out: &Path) -> Result<()> {
    let text = std::fs::read_to_string(metrics).map_err(|e| TrainError::io(metrics, e))?;
    let mut points: Vec<(usize, f32, usize)> = Vec::new();
    for line in text.lines() {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| TrainError::io(metrics, e))?;
        if v["kind"] == "step" {
            let step = v["step"].as_u64().unwrap_or(0) as usize;
            let loss = v["loss"].as_f64().unwrap_or(f64::NAN) as f32;
            let epoch = v["epoch"].as_u64().unwrap_or(0) as usize;
            points.push((step, loss, epoch));
        }
    }
    let (w, h, m) = (800u32, 400u32, 20u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    if points.len() >= 2 {
        let (s0, s1) = (points[0].0 as f32, points[points.len() - 1].0 as f32);
        let lo = points.iter().map(|p| p.1).fold(f32::INFINITY, f32::min);
        let hi = points.iter().map(|p| p.1).fold(f32::NEG_INFINITY, f32::max);
        let span = (hi - lo).max(1e-12);
        let to_px = |s: usize, l: f32| {
            let x = m as f32 + (s as f32 - s0) / (s1 - s0).max(1.0) * (w - 2 * m) as f32;
            let y = (h - m) as f32 - (l - lo) / span * (h - 2 * m) as f32;
            (x, y)
        };
        for pair in points.windows(2) {
            if pair[1].2 != pair[0].2 {
                let (x, _) = to_px(pair[1].0, lo);
                for y in m..h - m {
                    img.put_pixel(x as u32, y, image::Rgb([200, 200, 200]));
                }
            }
        }
        for pair in points.windows(2) {
            let (x0, y0) = to_px(pair[0].0, pair[0].1);
            let (x1, y1) = to_px(pair[1].0, pair[1].1);
            let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
            for i in 0..=n {
                let t = i as f32 / n as f32;
                let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
                    img.put_pixel(x as u32, y as u32, image::Rgb([30, 90, 200]));
                }
            }
        }
    }
    img.save(out).map_err(|e| TrainError::io(out, e))
}
