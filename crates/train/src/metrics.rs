//! The run's metrics file (JSON lines, one per step and one per validation), read back as a
//! [`RunLog`], and its figures: the training curves ([`RunLog::training_figure`], the run's
//! `loss_curve.png`) and the curriculum ([`RunLog::curriculum_figure`], `curriculum.png`).

use std::io::Write;
use std::path::{Path, PathBuf};

use eval::EigenMetrics;
use eval::plot::{Figure, Legend, Mark, PALETTE, Panel, Series};
use serde::{Deserialize, Serialize};

use crate::checkpoint::Position;
use crate::collapse::{DispSignals, at_floor, collapse_warning};
use crate::error::{Result, TrainError};

/// One row of `metrics.jsonl`: written by the trainer and read back (figures, resume, the
/// report) as this same type, told apart by its `"kind"`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MetricsRow {
    /// A training step.
    Step(StepRecord),
    /// A validation after an epoch.
    Validation(ValidationRecord),
}

/// One training step, as logged. Fields missing from older logs read as empty or NaN.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct StepRecord {
    /// Run epoch.
    pub epoch: usize,
    /// Global step (1-based after the step).
    pub step: usize,
    /// Total loss.
    #[serde(deserialize_with = "f32_or_nan")]
    pub loss: f32,
    /// Loss per active scale.
    pub loss_per_scale: Vec<f32>,
    /// Photometric term per active scale.
    pub photometric: Vec<f32>,
    /// Weighted smoothness term per active scale.
    pub smoothness: Vec<f32>,
    /// Learning rate.
    #[serde(deserialize_with = "f64_or_nan")]
    pub lr: f64,
    /// Curriculum threshold τ.
    #[serde(deserialize_with = "f64_or_nan")]
    pub tau: f64,
    /// Training stage of the step (`None` in logs from before it was logged).
    pub stage: Option<curriculum::Stage>,
    /// `k_histogram[k]`: samples of the batch with selected offset k (0 = stereo only).
    pub k_histogram: Vec<usize>,
    /// Share of scale-0 pixels won by an identity term.
    #[serde(deserialize_with = "f32_or_nan")]
    pub automask_share: f32,
    /// Share of scale-0 pixels at a depth limit, and the disparity spread
    /// ([`crate::collapse`]).
    #[serde(flatten)]
    pub signals: DispSignals,
    /// Wall time of the step in milliseconds.
    #[serde(deserialize_with = "f64_or_nan")]
    pub step_ms: f64,
    /// When the step ended, in seconds since the Unix epoch ([`wall_time`]).
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_time: f64,
    /// Where the step's time went (milliseconds).
    pub phase_ms: PhaseTimes,
}

impl Default for StepRecord {
    fn default() -> Self {
        Self {
            epoch: 0,
            step: 0,
            loss: f32::NAN,
            loss_per_scale: Vec::new(),
            photometric: Vec::new(),
            smoothness: Vec::new(),
            lr: f64::NAN,
            tau: f64::NAN,
            stage: None,
            k_histogram: Vec::new(),
            automask_share: f32::NAN,
            signals: DispSignals {
                depth_limit_share: f64::NAN,
                disp_spread: f64::NAN,
            },
            step_ms: f64::NAN,
            wall_time: f64::NAN,
            phase_ms: PhaseTimes::default(),
        }
    }
}

/// Wall time of each phase of one training step, in milliseconds (they add up to `step_ms`).
/// CPU backends run synchronously, so each figure is that phase's own work; on a GPU backend
/// work queued in one phase may be counted in a later one.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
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

impl PhaseTimes {
    /// The phases' names, in the order a step runs them (the keys of `phase_ms`).
    pub const NAMES: [&'static str; 7] = [
        "data_wait",
        "collate",
        "depth",
        "pose",
        "loss",
        "backward",
        "optimizer",
    ];

    /// The times in the order of [`Self::NAMES`].
    pub fn values(&self) -> [f64; 7] {
        [
            self.data_wait,
            self.collate,
            self.depth,
            self.pose,
            self.loss,
            self.backward,
            self.optimizer,
        ]
    }
}

/// One validation, as logged.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ValidationRecord {
    /// Epoch validated (after its steps).
    pub epoch: usize,
    /// Global step of the network validated (the epoch's last; 0 in older logs).
    #[serde(default)]
    pub step: usize,
    /// When the validation ended ([`wall_time`]; NaN in older logs).
    #[serde(default = "nan", deserialize_with = "f64_or_nan")]
    pub wall_time: f64,
    /// The scores (without the previews, which are not logged).
    pub score: crate::SplitScore,
}

impl ValidationRecord {
    /// Whether the network's AbsRel sits at the constant floor ([`crate::collapse::at_floor`]).
    pub fn at_floor(&self) -> bool {
        at_floor(self.score.model.abs_rel, self.score.constant_floor.abs_rel)
    }
}

fn nan() -> f64 {
    f64::NAN
}

/// A logged number, where JSON's `null` (what serde_json writes for NaN) reads as NaN.
pub(crate) fn f64_or_nan<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`f64_or_nan`] for single precision.
fn f32_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// Now, in seconds since the Unix epoch (TensorBoard's `wall_time`).
pub fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Appends records to `metrics.jsonl`.
#[derive(Debug)]
pub struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Opens (appending) the log at `path` (a run's [`RunFolder::metrics_path`]).
    ///
    /// [`RunFolder::metrics_path`]: crate::RunFolder::metrics_path
    pub fn open(path: &Path) -> Result<Self> {
        let path = path.to_path_buf();
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| TrainError::io(&path, e))?;
        Ok(Self { path, file })
    }

    /// Opens the log at `path` for a run resumed at `pos`, first cutting it back to what that
    /// position had logged: step records up to `pos.global_step`, validation records of the
    /// epochs before `pos.epoch`. The steps after the checkpoint are trained again and logged
    /// again, so without the cut they would appear twice; a line cut short by a kill is dropped.
    /// The file is rewritten beside itself and renamed into place.
    pub fn open_resumed(path: &Path, pos: Position) -> Result<Self> {
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
            let kept: String = text
                .lines()
                .filter(|line| match serde_json::from_str::<MetricsRow>(line) {
                    Ok(MetricsRow::Step(s)) => s.step <= pos.global_step,
                    Ok(MetricsRow::Validation(v)) => v.epoch < pos.epoch,
                    // Another kind of record is kept; a line cut short by a kill is not.
                    Err(_) => serde_json::from_str::<serde_json::Value>(line).is_ok(),
                })
                .map(|l| format!("{l}\n"))
                .collect();
            let name = path.file_name().map_or_else(
                || "metrics.jsonl".into(),
                |n| n.to_string_lossy().into_owned(),
            );
            let tmp = path.with_file_name(format!(".{name}.tmp"));
            std::fs::write(&tmp, kept).map_err(|e| TrainError::io(&tmp, e))?;
            std::fs::rename(&tmp, path).map_err(|e| TrainError::io(path, e))?;
        }
        Self::open(path)
    }

    /// Writes one record as a JSON line.
    pub fn write(&mut self, record: &MetricsRow) -> Result<()> {
        let line = serde_json::to_string(record).map_err(|e| TrainError::io(&self.path, e))?;
        writeln!(self.file, "{line}").map_err(|e| TrainError::io(&self.path, e))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The step and validation records of a run's `metrics.jsonl`, in file order.
#[derive(Debug, Clone, Default)]
pub struct RunLog {
    /// Step records.
    pub steps: Vec<StepRecord>,
    /// Validation records.
    pub validations: Vec<ValidationRecord>,
}

/// Steps of the moving average in the loss-terms panel.
const SMOOTHING: usize = 20;

/// The trailing mean of `v` over up to `n` values (NaNs skipped; NaN where a window has none).
fn moving_average(v: &[f64], n: usize) -> Vec<f64> {
    (0..v.len())
        .map(|i| {
            let w: Vec<f64> = v[i.saturating_sub(n - 1)..=i]
                .iter()
                .copied()
                .filter(|x| x.is_finite())
                .collect();
            if w.is_empty() {
                f64::NAN
            } else {
                w.iter().sum::<f64>() / w.len() as f64
            }
        })
        .collect()
}

/// Size of the training-curve and curriculum figures (pixels per panel).
const PANEL: (u32, u32) = (620, 400);

impl RunLog {
    /// Reads `metrics.jsonl` (other record kinds are skipped; a last line cut short by a kill is
    /// dropped, as a resume drops it).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        let mut log = Self::default();
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            match serde_json::from_str::<MetricsRow>(line) {
                Ok(MetricsRow::Step(r)) => log.steps.push(r),
                Ok(MetricsRow::Validation(r)) => log.validations.push(r),
                Err(_) if i + 1 == lines.len() => break,
                // Other kinds of record are skipped; a known kind that does not parse is an error.
                Err(e) => match serde_json::from_str::<serde_json::Value>(line) {
                    Ok(v) if !matches!(v["kind"].as_str(), Some("step" | "validation")) => {}
                    _ => return Err(TrainError::io(path, format!("line {}: {e}", i + 1))),
                },
            }
        }
        Ok(log)
    }

    /// The collapse warning of the run's validations ([`crate::collapse::collapse_warning`]).
    pub fn collapse_warning(&self) -> Option<String> {
        let v: Vec<(usize, bool)> = self
            .validations
            .iter()
            .map(|v| (v.epoch, v.at_floor()))
            .collect();
        collapse_warning(&v)
    }

    /// Global steps at which a new epoch starts (the grey lines of the per-step panels).
    fn epoch_starts(&self) -> Vec<f64> {
        self.steps
            .windows(2)
            .filter(|w| w[0].epoch != w[1].epoch)
            .map(|w| w[1].step as f64)
            .collect()
    }

    /// Global steps at which the boosting stage starts, labelled (the dark line of the per-step
    /// panels; none for a log without stages or a run that never boosts).
    fn stage_starts(&self) -> Vec<(f64, String)> {
        self.steps
            .windows(2)
            .filter(|w| {
                w[0].stage.is_some_and(|s| s != curriculum::Stage::Boosting)
                    && w[1].stage == Some(curriculum::Stage::Boosting)
            })
            .map(|w| (w[1].step as f64, "boosting".to_string()))
            .collect()
    }

    fn per_step(&self, title: &str, y_label: &str) -> Panel {
        let markers = self.stage_starts();
        let x_label = if markers.is_empty() {
            "step (grey lines: epoch starts)"
        } else {
            "step (grey lines: epoch starts; dark dashed line: boosting stage starts)"
        };
        let mut p = Panel::new(title, x_label, y_label);
        // The legend goes to the upper corner away from the boosting line's label (at its top).
        let last = self.steps.last().map_or(0.0, |s| s.step as f64);
        p.legend = if markers.iter().any(|(x, _)| *x > 0.5 * last) {
            Legend::UpperLeft
        } else {
            Legend::UpperRight
        };
        p.vlines = self.epoch_starts();
        p.markers = markers;
        p.x_integer = true;
        p
    }

    /// The total loss and the loss of each scale, per step.
    fn loss_panel(&self) -> Panel {
        let mut loss = self.per_step("Training loss", "loss");
        loss.series.push(Series::line(
            "total",
            self.steps
                .iter()
                .map(|s| (s.step as f64, f64::from(s.loss)))
                .collect(),
            [0, 0, 0],
        ));
        let scales = self
            .steps
            .iter()
            .map(|s| s.loss_per_scale.len())
            .max()
            .unwrap_or(0);
        for k in 0..scales {
            let pts = self.steps.iter().map(|s| {
                (
                    s.step as f64,
                    s.loss_per_scale.get(k).map_or(f64::NAN, |&v| f64::from(v)),
                )
            });
            loss.series.push(Series::line(
                format!("scale {k}"),
                pts.collect(),
                PALETTE[k % PALETTE.len()],
            ));
        }
        loss
    }

    /// The share of scale-0 pixels won by an identity term and at a depth limit, per step.
    fn signals_panel(&self) -> Panel {
        let mut automask = self.per_step("Automask and collapse signals", "scale-0 pixels (%)");
        let pct = |f: fn(&StepRecord) -> f64| -> Vec<(f64, f64)> {
            self.steps
                .iter()
                .map(|s| (s.step as f64, 100.0 * f(s)))
                .collect()
        };
        automask.series.push(Series::line(
            "won by an identity term",
            pct(|s| f64::from(s.automask_share)),
            PALETTE[2],
        ));
        automask.series.push(Series::line(
            "at a depth limit",
            pct(|s| s.signals.depth_limit_share),
            PALETTE[3],
        ));
        automask
    }

    /// A per-epoch validation panel of metric `f`: the network and the constant floor.
    fn validation_panel(
        &self,
        title: &str,
        y: &str,
        f: fn(&EigenMetrics) -> f64,
        legend: Legend,
    ) -> Panel {
        let mut p = Panel::new(title, "epoch", y);
        p.x_integer = true;
        p.legend = legend;
        let pts = |g: fn(&ValidationRecord) -> &EigenMetrics| {
            self.validations
                .iter()
                .map(|v| (v.epoch as f64, f(g(v))))
                .collect()
        };
        p.series.push(
            Series::line("network", pts(|v| &v.score.model), PALETTE[0])
                .with_mark(Mark::LinePoints),
        );
        p.series.push(
            Series::line(
                "constant floor",
                pts(|v| &v.score.constant_floor),
                PALETTE[7],
            )
            .with_mark(Mark::LinePoints),
        );
        p
    }

    /// The training curves, 3x2 panels: total and per-scale loss per step; the automask share
    /// and the share of pixels at a depth limit per step; validation AbsRel and δ < 1.25 per
    /// epoch (network and constant floor); the photometric and smoothness terms (moving
    /// averages) and the learning rate per step.
    pub fn training_figure(&self) -> Figure {
        let (loss, automask) = (self.loss_panel(), self.signals_panel());
        let abs_rel = self.validation_panel(
            "Validation AbsRel",
            "AbsRel (lower is better)",
            |m| m.abs_rel,
            Legend::UpperRight,
        );
        let a1 = self.validation_panel(
            "Validation δ < 1.25",
            "δ < 1.25 (fraction, higher is better)",
            |m| m.a1,
            Legend::LowerRight,
        );
        let (terms, lr) = (self.loss_terms_panel(), self.lr_panel());
        Figure {
            title: "Training curves".into(),
            ..Figure::new(
                2 * PANEL.0,
                3 * PANEL.1 + 40,
                2,
                vec![loss, automask, abs_rel, a1, terms, lr],
            )
        }
    }

    /// The photometric and smoothness terms (each the mean over the step's active scales), as
    /// moving averages over [`SMOOTHING`] steps so that the trend shows through the noise of
    /// single batches. The smoothness term is three orders of magnitude smaller and is drawn
    /// ×1000 on the same axis.
    fn loss_terms_panel(&self) -> Panel {
        let mut p = self.per_step(
            &format!("Loss terms ({SMOOTHING}-step moving average)"),
            "mean over active scales",
        );
        let mean = |v: &[f32]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64
            }
        };
        let steps: Vec<f64> = self.steps.iter().map(|s| s.step as f64).collect();
        let photometric: Vec<f64> = self.steps.iter().map(|s| mean(&s.photometric)).collect();
        let smoothness: Vec<f64> = self
            .steps
            .iter()
            .map(|s| 1e3 * mean(&s.smoothness))
            .collect();
        let total: Vec<f64> = self.steps.iter().map(|s| f64::from(s.loss)).collect();
        for (name, v, colour) in [
            ("total", &total, [0, 0, 0]),
            ("photometric", &photometric, PALETTE[0]),
            ("smoothness ×1000", &smoothness, PALETTE[1]),
        ] {
            let avg = moving_average(v, SMOOTHING);
            p.series.push(Series::line(
                name,
                steps.iter().copied().zip(avg).collect(),
                colour,
            ));
        }
        p
    }

    /// The learning rate of each step (the ramp, the stages' rates, the milestones).
    fn lr_panel(&self) -> Panel {
        let mut p = self.per_step("Learning rate", "learning rate (×1e-4)");
        p.legend = Legend::Hidden;
        p.y_from_zero = true;
        p.series.push(Series::line(
            "",
            self.steps
                .iter()
                .map(|s| (s.step as f64, 1e4 * s.lr))
                .collect(),
            PALETTE[4],
        ));
        p
    }

    /// The curriculum over the run, side by side: τ per step, and the share of samples per
    /// selected offset k in each epoch (grouped bars).
    pub fn curriculum_figure(&self) -> Figure {
        let mut tau = self.per_step("Curriculum threshold τ", "τ on k·baseline (m)");
        tau.legend = Legend::Hidden;
        tau.series.push(Series::line(
            "",
            self.steps.iter().map(|s| (s.step as f64, s.tau)).collect(),
            PALETTE[3],
        ));
        // Samples per (epoch, k), over the epoch's steps.
        let mut per_epoch: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
        for s in &self.steps {
            let h = per_epoch.entry(s.epoch).or_default();
            if h.len() < s.k_histogram.len() {
                h.resize(s.k_histogram.len(), 0);
            }
            for (a, b) in h.iter_mut().zip(&s.k_histogram) {
                *a += b;
            }
        }
        // Offsets never selected in the run get no bar.
        let ks: Vec<usize> = (0..per_epoch.values().map(Vec::len).max().unwrap_or(0))
            .filter(|&k| {
                per_epoch
                    .values()
                    .any(|h| h[..].get(k).is_some_and(|&c| c > 0))
            })
            .collect();
        let mut hist = Panel::new(
            "Selected offset k per epoch",
            "epoch",
            "share of samples (%)",
        );
        hist.x_integer = true;
        hist.y_from_zero = true;
        let width = 0.8 / ks.len().max(1) as f64;
        for (j, &k) in ks.iter().enumerate() {
            let shift = (j as f64 + 0.5) * width - 0.4;
            let pts = per_epoch
                .iter()
                .map(|(&e, h)| {
                    let n: usize = h.iter().sum();
                    let c = h.get(k).copied().unwrap_or(0);
                    (e as f64 + shift, 100.0 * c as f64 / n.max(1) as f64)
                })
                .collect();
            let label = if k == 0 {
                "k=0 (stereo)".into()
            } else {
                format!("k={k}")
            };
            hist.series.push(
                Series::line(label, pts, PALETTE[k % PALETTE.len()])
                    .with_mark(Mark::Bars { width }),
            );
        }
        Figure {
            title: "Curriculum".into(),
            ..Figure::new(2 * PANEL.0, PANEL.1 + 40, 2, vec![tau, hist])
        }
    }
}

/// Writes `fig` as a PNG at `out`.
pub fn save_png(fig: &Figure, out: &Path) -> Result<()> {
    let r = fig.render()?;
    let img = image::RgbImage::from_raw(r.width, r.height, r.rgb)
        .ok_or_else(|| TrainError::io(out, "plot buffer has the wrong size"))?;
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| TrainError::io(out, e))?;
    Ok(data::write_atomic(out, png.get_ref())?)
}

/// Writes `fig` as a PNG at `out` and as an SVG beside it (same name, `.svg`), which scales for
/// papers and slides.
pub fn save_png_and_svg(fig: &Figure, out: &Path) -> Result<()> {
    save_png(fig, out)?;
    let svg_path = out.with_extension("svg");
    Ok(data::write_atomic(&svg_path, fig.to_svg()?.as_bytes())?)
}

/// Draws the training curves of `metrics.jsonl` ([`RunLog::training_figure`]) as a PNG at `out`
/// (a run's [`RunFolder::loss_curve_path`]) and an SVG beside it.
///
/// [`RunFolder::loss_curve_path`]: crate::RunFolder::loss_curve_path
pub fn plot_loss_curve(metrics: &Path, out: &Path) -> Result<()> {
    save_png_and_svg(&RunLog::read(metrics)?.training_figure(), out)
}

/// Draws the curriculum of `metrics.jsonl` ([`RunLog::curriculum_figure`]) as a PNG at `out`
/// (a run's [`RunFolder::curriculum_path`]) and an SVG beside it.
///
/// [`RunFolder::curriculum_path`]: crate::RunFolder::curriculum_path
pub fn plot_curriculum(metrics: &Path, out: &Path) -> Result<()> {
    save_png_and_svg(&RunLog::read(metrics)?.curriculum_figure(), out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three epochs of two steps, validation after each, and a last line cut short.
    fn fake_log(dir: &Path) -> PathBuf {
        let mut text = String::new();
        for step in 1..=6usize {
            let epoch = (step - 1) / 2;
            text += &serde_json::json!({
                "kind": "step", "epoch": epoch, "step": step, "loss": 1.0 / step as f64,
                "loss_per_scale": [0.9 / step as f64, 1.1 / step as f64], "lr": 1e-4,
                "photometric": [0.8 / step as f64, 1.0 / step as f64], "smoothness": [1e-4, 2e-4],
                "tau": 0.5 + 0.1 * epoch as f64, "k_histogram": [1, 2 - epoch.min(2), epoch.min(2), 0],
                "automask_share": 0.2, "depth_limit_share": 0.1, "disp_spread": 0.3, "step_ms": 10.0, "phase_ms": {}
            })
            .to_string();
            text.push('\n');
            if step % 2 == 0 {
                let m = serde_json::json!({"abs_rel": 0.3 - 0.05 * epoch as f64, "sq_rel": 1.0,
                    "rmse": 5.0, "rmse_log": 0.3, "a1": 0.5 + 0.1 * epoch as f64, "a2": 0.8, "a3": 0.9});
                text += &serde_json::json!({"kind": "validation", "epoch": epoch,
                    "score": {"images": 4, "model": m, "constant_floor": m, "protocol": "md2"}})
                .to_string();
                text.push('\n');
            }
        }
        text += "{\"kind\": \"st";
        std::fs::create_dir_all(dir).unwrap();
        let path = dir.join("metrics.jsonl");
        std::fs::write(&path, text).unwrap();
        path
    }

    /// A per-step panel's legend goes to the upper corner away from the boosting line.
    #[test]
    fn per_step_legends_keep_off_the_boosting_line() {
        let log = |boost_from: usize| RunLog {
            steps: (1..=12)
                .map(|step| StepRecord {
                    step,
                    stage: Some(if step >= boost_from {
                        curriculum::Stage::Boosting
                    } else {
                        curriculum::Stage::WarmUp
                    }),
                    ..StepRecord::default()
                })
                .collect(),
            validations: Vec::new(),
        };
        assert_eq!(log(9).signals_panel().legend, Legend::UpperLeft);
        assert_eq!(log(9).loss_terms_panel().legend, Legend::UpperLeft);
        assert_eq!(log(4).signals_panel().legend, Legend::UpperRight);
        assert_eq!(log(99).loss_panel().legend, Legend::UpperRight);
    }

    /// The rows the trainer writes read back as the same type, field for field.
    #[test]
    fn rows_written_read_back_as_the_same_type() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.jsonl");
        let step = StepRecord {
            epoch: 1,
            step: 7,
            loss: 0.125,
            loss_per_scale: vec![0.1, 0.15],
            lr: 5e-4,
            tau: 0.6,
            stage: Some(curriculum::Stage::Boosting),
            k_histogram: vec![0, 1, 3],
            automask_share: 0.25,
            step_ms: 12.5,
            wall_time: 1.5e9,
            ..StepRecord::default()
        };
        let m = EigenMetrics {
            abs_rel: 0.2,
            ..EigenMetrics::default()
        };
        let validation = ValidationRecord {
            epoch: 1,
            step: 7,
            wall_time: 1.5e9,
            score: crate::SplitScore {
                images: 4,
                model: m,
                constant_floor: m,
                protocol: "md2".into(),
                signals: DispSignals::default(),
                previews: Vec::new(),
            },
        };
        let mut log = MetricsLog::open(&path).unwrap();
        log.write(&MetricsRow::Step(step.clone())).unwrap();
        log.write(&MetricsRow::Validation(validation.clone()))
            .unwrap();
        let back = RunLog::read(&path).unwrap();
        let json = |v: &dyn erased::Json| v.json();
        assert_eq!(json(&back.steps[0]), json(&step));
        assert_eq!(json(&back.validations[0]), json(&validation));
    }

    /// JSON text of a record, to compare records that hold NaNs.
    mod erased {
        pub trait Json {
            fn json(&self) -> String;
        }
        impl<T: serde::Serialize> Json for T {
            fn json(&self) -> String {
                serde_json::to_string(self).unwrap()
            }
        }
    }

    #[test]
    fn the_log_reads_back_and_the_figures_name_every_term() {
        let dir = std::env::temp_dir().join(format!("baseboost-metrics-{}", std::process::id()));
        let path = fake_log(&dir);
        let log = RunLog::read(&path).unwrap();
        assert_eq!((log.steps.len(), log.validations.len()), (6, 3));
        assert_eq!(log.steps[5].loss_per_scale.len(), 2);
        assert!((log.validations[2].score.model.abs_rel - 0.2).abs() < 1e-12);
        // A log from before `stage`, `wall_time` and the collapse signals of validations.
        assert_eq!(log.steps[0].stage, None);
        assert!(log.validations[0].wall_time.is_nan());
        assert!(log.validations[0].score.signals.depth_limit_share.is_nan());
        assert_eq!(log.epoch_starts(), vec![3.0, 5.0]);

        let svg = log.training_figure().to_svg().unwrap();
        for s in [
            "Training loss",
            "total",
            "scale 0",
            "scale 1",
            "Automask and collapse signals",
            "at a depth limit",
            "Validation AbsRel",
            "network",
            "constant floor",
            "epoch",
            "AbsRel (lower is better)",
            "Loss terms (20-step moving average)",
            "photometric",
            "smoothness ×1000",
            "Learning rate",
        ] {
            assert!(svg.contains(&format!(">\n{s}\n</text>")), "{s} missing");
        }
        let svg = log.curriculum_figure().to_svg().unwrap();
        // k = 3 was never selected: no bar and no legend entry for it.
        for s in [
            "Curriculum threshold τ",
            "τ on k·baseline (m)",
            "k=0 (stereo)",
            "k=1",
            "k=2",
        ] {
            assert!(svg.contains(&format!(">\n{s}\n</text>")), "{s} missing");
        }
        assert!(!svg.contains(">\nk=3\n</text>"));

        let png = dir.join("loss_curve.png");
        plot_loss_curve(&path, &png).unwrap();
        plot_curriculum(&path, &dir.join("curriculum.png")).unwrap();
        let img = image::open(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (2 * PANEL.0, 3 * PANEL.1 + 40));
        // The total loss (black) is drawn in the top-left panel.
        let black = img
            .enumerate_pixels()
            .filter(|(x, y, p)| {
                *x > 100 && *x < PANEL.0 && *y > 80 && *y < PANEL.1 && p.0 == [0, 0, 0]
            })
            .count();
        assert!(black > 100, "{black} black pixels in the loss panel");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_moving_average_trails_and_skips_gaps() {
        let v = [1.0, 3.0, f64::NAN, 5.0];
        let a = moving_average(&v, 2);
        assert_eq!(a[..2], [1.0, 2.0]);
        assert_eq!(a[2], 3.0);
        assert_eq!(a[3], 5.0);
        assert!(moving_average(&[f64::NAN], 3)[0].is_nan());
    }
}
