//! The one progress-bar style of the command line's long work (training, evaluation,
//! inference, baselines), and the log writer that keeps `tracing` lines from tearing the bars.

use std::io::Write;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// Every bar of the process is drawn through this, so log lines can be printed above them.
fn bars() -> &'static MultiProgress {
    static BARS: OnceLock<MultiProgress> = OnceLock::new();
    BARS.get_or_init(MultiProgress::new)
}

/// Set by `-q`: no bar is drawn.
static QUIET: AtomicBool = AtomicBool::new(false);

/// Hides every bar of the process from now on (`-q`).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// A bar over `len` items labelled `what`: `what [=====>    ] pos/len (eta)`.
///
/// indicatif draws on stderr and hides itself when stderr is not a terminal, so piped output and
/// the tests see nothing of it; `-q` hides it too.
pub fn bar(len: usize, what: &str) -> ProgressBar {
    if QUIET.load(Ordering::Relaxed) {
        return ProgressBar::hidden();
    }
    let pb = bars().add(ProgressBar::new(len as u64));
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// Makes (or reuses) the synthetic dataset at `dir` with a bar over its rendered frames.
pub fn ensure_synthetic(
    dir: &std::path::Path,
    config: &data::SynthConfig,
) -> data::Result<data::Manifest> {
    let pb = bar(config.drives * config.frames, "synth");
    let manifest = data::ensure_dataset_with_progress(dir, config, &|done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    });
    pb.finish_and_clear();
    manifest
}

/// The bar of a training run, fed by `train::train`'s progress callback; drawn from the first
/// report on, when the run's length is known.
#[derive(Default)]
pub struct TrainBar {
    bar: std::cell::OnceCell<ProgressBar>,
}

impl TrainBar {
    /// Shows where the run stands (a `train::train` progress callback).
    pub fn update(&self, p: train::Progress) {
        let pb = self.bar.get_or_init(|| bar(p.total_steps, "train"));
        pb.set_position(p.step as u64);
        if let Some(loss) = p.loss {
            let mut msg = format!("train: epoch {}, loss {loss:.4}", p.epoch);
            if let Some(lr) = p.lr {
                msg += &format!(", lr {lr:.1e}");
            }
            if let Some(m) = p.automask_share {
                msg += &format!(", automask {:.0}%", 100.0 * m);
            }
            // The collapse signals (train::collapse): pixels at a depth limit, disparity spread.
            if let Some(s) = p.signals {
                msg += &format!(
                    ", at depth limit {:.0}%, disp spread {:.2}",
                    100.0 * s.depth_limit_share,
                    s.disp_spread
                );
            }
            pb.set_message(msg);
        }
    }

    /// Leaves the bar as it ended.
    pub fn finish(&self) {
        if let Some(pb) = self.bar.get() {
            pb.abandon();
        }
    }
}

/// A `tracing` writer: each log line is printed while the bars are cleared, then they are
/// drawn again below it.
pub struct LogWriter(Vec<u8>);

/// The writer `tracing_subscriber` makes per log line.
pub fn log_writer() -> LogWriter {
    LogWriter(Vec::new())
}

impl Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        let line = std::mem::take(&mut self.0);
        // A log line that cannot reach stderr has nowhere else to go.
        bars().suspend(|| {
            let _ = std::io::stderr().write_all(&line);
        });
    }
}
