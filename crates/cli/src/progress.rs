//! The one progress-bar style of the command line's long work (training, evaluation,
//! inference, baselines), and the log writer that keeps `tracing` lines from tearing the bars.

use std::io::{IsTerminal as _, Write};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// Every bar of the process is drawn through this, so log lines can be printed above them.
fn bars() -> &'static MultiProgress {
    static BARS: OnceLock<MultiProgress> = OnceLock::new();
    BARS.get_or_init(MultiProgress::new)
}

/// Set by `-q`: no bar is drawn.
static QUIET: AtomicBool = AtomicBool::new(false);

/// Whether log lines get colour: only on a terminal, and never with `NO_COLOR` set
/// (<https://no-color.org>), so a log file or pipe holds plain text.
pub fn colour() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

/// How often a run on a non-terminal (a pipe, `nohup`, a batch job) logs a plain progress line.
const PLAIN_EVERY: Duration = Duration::from_secs(30);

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
/// report on, when the run's length is known. Where stderr is not a terminal (the bar is
/// hidden there) it logs a plain line instead every [`PLAIN_EVERY`] and at the last step.
#[derive(Default)]
pub struct TrainBar {
    bar: std::cell::OnceCell<ProgressBar>,
    /// When this invocation's first report came, its step, and when a plain line was last logged.
    plain: std::cell::Cell<Option<(Instant, usize, Instant)>>,
    /// The last report and its message, for the closing plain line.
    last: std::cell::RefCell<Option<(train::Progress, String)>>,
}

impl TrainBar {
    /// Shows where the run stands (a `train::train` progress callback).
    pub fn update(&self, p: train::Progress) {
        let pb = self.bar.get_or_init(|| bar(p.total_steps, "train"));
        pb.set_position(p.step as u64);
        if let Some(msg) = Self::message(&p) {
            if Self::plain() {
                self.plain_line(&p, &msg, false);
                *self.last.borrow_mut() = Some((p, msg.clone()));
            }
            pb.set_message(msg);
        }
    }

    /// Whether plain progress lines replace the (hidden) bar: not `-q`, stderr not a terminal.
    fn plain() -> bool {
        !QUIET.load(Ordering::Relaxed) && !std::io::stderr().is_terminal()
    }

    /// Logs `msg` with the step, rate, elapsed and remaining time when [`PLAIN_EVERY`] has
    /// passed since the last line, at the last step, or when `force`d.
    fn plain_line(&self, p: &train::Progress, msg: &str, force: bool) {
        let now = Instant::now();
        let (start, first, last) = self.plain.get().unwrap_or((now, p.step, now));
        let due = force || now.duration_since(last) >= PLAIN_EVERY || p.step == p.total_steps;
        self.plain
            .set(Some((start, first, if due { now } else { last })));
        if !due || p.step <= first {
            return;
        }
        let elapsed = now.duration_since(start).as_secs_f64();
        // The mean over this invocation's steps; boosting steps are slower than warm-up's,
        // so the time left is a lower bound while the run is in warm-up.
        let per_step = elapsed / (p.step - first) as f64;
        let left = per_step * (p.total_steps - p.step) as f64;
        tracing::info!(
            "step {}/{}, {msg}, {per_step:.2} s/step, elapsed {}, left ~{}",
            p.step,
            p.total_steps,
            clock(elapsed),
            clock(left)
        );
    }

    /// The bar's message: epoch, loss, learning rate and the collapse signals of the last step.
    fn message(p: &train::Progress) -> Option<String> {
        let loss = p.loss?;
        {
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
            Some(msg)
        }
    }

    /// Leaves the bar as it ended; on a non-terminal, logs the last step's line unless it
    /// already was (a run stopped early or interrupted by an error).
    pub fn finish(&self) {
        if let Some((p, msg)) = self.last.borrow_mut().take()
            && p.step < p.total_steps
        {
            self.plain_line(&p, &msg, true);
        }
        if let Some(pb) = self.bar.get() {
            pb.abandon();
        }
    }
}

/// `1h02m`, `3m07s` or `42s`.
fn clock(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    match (s / 3600, s % 3600 / 60, s % 60) {
        (0, 0, s) => format!("{s}s"),
        (0, m, s) => format!("{m}m{s:02}s"),
        (h, m, _) => format!("{h}h{m:02}m"),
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

#[cfg(test)]
mod tests {
    use super::clock;

    #[test]
    fn clock_reads_like_a_clock() {
        assert_eq!(clock(42.4), "42s");
        assert_eq!(clock(187.0), "3m07s");
        assert_eq!(clock(3720.0), "1h02m");
        assert_eq!(clock(-1.0), "0s");
    }
}
