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
    let pb = styled_bar(len, "{msg} [{bar:30}] {pos}/{len} ({eta})");
    pb.set_message(what.to_string());
    pb
}

/// A bar over `len` items drawn with `template` (the one bar style), hidden under `-q`.
fn styled_bar(len: usize, template: &'static str) -> ProgressBar {
    if QUIET.load(Ordering::Relaxed) {
        return ProgressBar::hidden();
    }
    let pb = bars().add(ProgressBar::new(len as u64));
    pb.set_style(
        ProgressStyle::with_template(template)
            .expect("static template")
            .progress_chars("=> "),
    );
    pb
}

/// Makes (or reuses) the synthetic dataset at `dir` with a bar over its rendered frames.
pub fn ensure_synthetic(
    dir: &std::path::Path,
    config: &data::SynthConfig,
) -> data::Result<data::Manifest> {
    let pb = bar(config.drives * config.frames, "synth");
    // Render threads report their counts out of order: under one lock, the bar only moves
    // forward.
    let shown = std::sync::Mutex::new(0usize);
    let manifest = data::ensure_dataset_with_progress(dir, config, &|done, total| {
        if let Ok(mut shown) = shown.lock() {
            *shown = (*shown).max(done);
            pb.set_length(total as u64);
            pb.set_position(*shown as u64);
        }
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
    /// When this invocation started and when a plain line was last logged.
    started: std::cell::Cell<Option<(Instant, Instant)>>,
    clock: std::cell::RefCell<StageClock>,
    /// The last report and its message, for the closing plain line.
    last: std::cell::RefCell<Option<(train::Progress, String)>>,
}

/// Measured step times per stage, for a time-left estimate that knows boosting steps are
/// slower than warm-up's: the time between two reports goes to the stage of the later step
/// (a validation between epochs goes to the next step, which is time the run takes too).
#[derive(Default)]
struct StageClock {
    /// The previous report: when, and its step.
    prev: Option<(Instant, usize)>,
    /// `[warm-up, boosting]`: (seconds, steps) measured.
    spent: [(f64, usize); 2],
}

impl StageClock {
    fn record(&mut self, p: &train::Progress, now: Instant) {
        if let Some((then, step)) = self.prev
            && p.step > step
        {
            let s = &mut self.spent[usize::from(p.boosting())];
            s.0 += now.duration_since(then).as_secs_f64();
            s.1 += p.step - step;
        }
        self.prev = Some((now, p.step));
    }

    /// Mean seconds per step of the stage (`None` before one is measured).
    fn per_step(&self, boosting: bool) -> Option<f64> {
        let (secs, steps) = self.spent[usize::from(boosting)];
        (steps > 0).then(|| secs / steps as f64)
    }

    /// Seconds left, and whether that is a lower bound (boosting steps still to come and not
    /// measured yet: they are counted at the warm-up's rate).
    fn left(&self, p: &train::Progress) -> Option<(f64, bool)> {
        let warm_left = p.boosting_from.saturating_sub(p.step);
        let boost_left = p.total_steps - p.step.max(p.boosting_from).min(p.total_steps);
        let warm = self.per_step(false);
        let boost = self.per_step(true);
        let fallback = warm.or(boost)?;
        let left = warm_left as f64 * warm.unwrap_or(fallback)
            + boost_left as f64 * boost.unwrap_or(fallback);
        Some((left, boost.is_none() && boost_left > 0))
    }
}

impl TrainBar {
    /// Shows where the run stands (a `train::train` progress callback).
    pub fn update(&self, p: train::Progress) {
        let now = Instant::now();
        let pb = self.bar.get_or_init(|| train_bar(p.total_steps));
        pb.set_position(p.step as u64);
        self.clock.borrow_mut().record(&p, now);
        if let Some(msg) = Self::message(&p) {
            let timing = self.timing(&p);
            self.plain_line(&p, &msg, &timing, false);
            *self.last.borrow_mut() = Some((p, msg.clone()));
            pb.set_message(format!("{msg}, {timing}"));
        }
    }

    /// Whether plain progress lines replace the (hidden) bar: not `-q`, stderr not a terminal.
    fn plain() -> bool {
        !QUIET.load(Ordering::Relaxed) && !std::io::stderr().is_terminal()
    }

    /// `0.71 s/step, left ~8m36s`: the current stage's mean step time and the time left.
    fn timing(&self, p: &train::Progress) -> String {
        let clock = self.clock.borrow();
        let rate = clock
            .per_step(p.boosting())
            .map_or_else(|| "-".to_string(), |s| format!("{s:.2}"));
        let left = match clock.left(p) {
            Some((secs, true)) => format!("left > {}", self::clock(secs)),
            Some((secs, false)) => format!("left ~{}", self::clock(secs)),
            None => "left ?".to_string(),
        };
        format!("{rate} s/step, {left}")
    }

    /// Logs `msg` with the step, elapsed time and `timing` when [`PLAIN_EVERY`] has passed
    /// since the last line, at the last step, or when `force`d: on the console where the bar
    /// is hidden ([`Self::plain`]), and always into the run's `train.log` ([`RUN_LOG_TARGET`]).
    fn plain_line(&self, p: &train::Progress, msg: &str, timing: &str, force: bool) {
        let now = Instant::now();
        let (start, last) = self.started.get().unwrap_or((now, now));
        let due = force || now.duration_since(last) >= PLAIN_EVERY || p.step == p.total_steps;
        self.started
            .set(Some((start, if due { now } else { last })));
        if !due {
            return;
        }
        let line = format!(
            "step {}/{}, {msg}, elapsed {}, {timing}",
            p.step,
            p.total_steps,
            clock(now.duration_since(start).as_secs_f64()),
        );
        if Self::plain() {
            tracing::info!("{line}");
        } else {
            tracing::info!(target: RUN_LOG_TARGET, "{line}");
        }
    }

    /// The bar's message: stage, epoch, loss, learning rate, τ and the collapse signals of the
    /// last step.
    fn message(p: &train::Progress) -> Option<String> {
        let loss = p.loss?;
        let stage = if p.boosting() { "boosting" } else { "warm-up" };
        let mut msg = format!("{stage}: epoch {}, loss {loss:.4}", p.epoch);
        if let Some(lr) = p.lr {
            msg += &format!(", lr {lr:.1e}");
        }
        if let Some(tau) = p.tau {
            msg += &format!(", τ {tau:.2}");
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

    /// Leaves the bar as it ended, and logs the last step's line unless it already was (a run
    /// stopped early or interrupted by an error).
    pub fn finish(&self) {
        if let Some((p, msg)) = self.last.borrow_mut().take()
            && p.step < p.total_steps
        {
            let timing = self.timing(&p);
            self.plain_line(&p, &msg, &timing, true);
        }
        if let Some(pb) = self.bar.get() {
            pb.abandon();
        }
    }
}

/// The training bar: `[=====>    ] 120/819 1m31s <message with rate and time left>`; indicatif's
/// own ETA is left out, as it averages warm-up and boosting steps.
fn train_bar(len: usize) -> ProgressBar {
    styled_bar(len, "[{bar:30}] {pos}/{len} {elapsed} {msg}")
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

/// A `tracing` writer that collects one log line and hands it whole to its sink when dropped
/// (`tracing_subscriber` makes one per line), so a line is never torn.
pub struct LineWriter {
    line: Vec<u8>,
    sink: fn(&[u8]),
}

impl Write for LineWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.line.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LineWriter {
    fn drop(&mut self) {
        (self.sink)(&std::mem::take(&mut self.line));
    }
}

/// The console's writer: each line is printed while the bars are cleared, then they are drawn
/// again below it.
pub fn log_writer() -> LineWriter {
    LineWriter {
        line: Vec::new(),
        sink: |line| {
            // A log line that cannot reach stderr has nowhere else to go.
            bars().suspend(|| {
                let _ = std::io::stderr().write_all(line);
            });
        },
    }
}

/// The `tracing` target of lines meant for the run's `train.log` only (the console shows the
/// bar instead); `main` filters it out of the console.
pub const RUN_LOG_TARGET: &str = "baseboost::run_log";

/// Where the copy of the log lines for a run folder's `train.log` goes.
enum RunLog {
    /// No run: lines are not kept.
    Off,
    /// A run is being set up: lines are kept until its folder exists.
    Buffer(Vec<u8>),
    /// The run's `train.log`.
    File(std::fs::File),
}

static RUN_LOG: std::sync::Mutex<RunLog> = std::sync::Mutex::new(RunLog::Off);

/// Starts keeping the log lines for a run's `train.log` (attached with [`attach_run_log`]).
pub fn capture_run_log() {
    if let Ok(mut log) = RUN_LOG.lock() {
        *log = RunLog::Buffer(Vec::new());
    }
}

/// Appends the kept lines and every later one to `path` (a resumed run's log grows). A symbolic
/// link there is refused: the run folder's files are written only as themselves.
pub fn attach_run_log(path: &std::path::Path) -> std::io::Result<()> {
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(std::io::Error::other(format!(
            "{}: is a symbolic link; the run's log is not written through it",
            path.display()
        )));
    }
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    let mut log = RUN_LOG
        .lock()
        .map_err(|_| std::io::Error::other("run log lock poisoned"))?;
    if let RunLog::Buffer(kept) = &*log {
        file.write_all(kept)?;
    }
    *log = RunLog::File(file);
    Ok(())
}

/// The writer into the run's `train.log` (plain text: no colour codes).
pub fn run_log_writer() -> LineWriter {
    LineWriter {
        line: Vec::new(),
        sink: |line| {
            let Ok(mut log) = RUN_LOG.lock() else { return };
            match &mut *log {
                RunLog::Off => {}
                RunLog::Buffer(kept) => kept.extend_from_slice(line),
                // A line that cannot reach the file is still on the console.
                RunLog::File(f) => {
                    let _ = f.write_all(line);
                }
            }
        },
    }
}

#[cfg(test)]
mod tests {
    use super::{StageClock, clock};
    use std::time::{Duration, Instant};

    fn at(step: usize) -> train::Progress {
        train::Progress {
            step,
            total_steps: 30,
            epoch: 0,
            loss: Some(0.1),
            lr: None,
            automask_share: None,
            signals: None,
            tau: None,
            boosting_from: 10,
        }
    }

    #[test]
    fn time_left_weighs_each_stage_by_its_own_step_time() {
        let t0 = Instant::now();
        let mut c = StageClock::default();
        c.record(&at(0), t0);
        // Warm-up at 1 s per step: 20 boosting steps not measured, so a lower bound.
        c.record(&at(5), t0 + Duration::from_secs(5));
        let (left, lower_bound) = c.left(&at(5)).expect("measured");
        assert!((left - 25.0).abs() < 1e-9 && lower_bound, "{left}");
        // Boosting at 3 s per step: 29 -> 30 is 1 boosting step left.
        c.record(&at(10), t0 + Duration::from_secs(10));
        c.record(&at(12), t0 + Duration::from_secs(16));
        let (left, lower_bound) = c.left(&at(12)).expect("measured");
        assert!((left - 18.0 * 3.0).abs() < 1e-9 && !lower_bound, "{left}");
        assert!(at(11).boosting() && !at(10).boosting());
    }

    #[test]
    fn clock_reads_like_a_clock() {
        assert_eq!(clock(42.4), "42s");
        assert_eq!(clock(187.0), "3m07s");
        assert_eq!(clock(3720.0), "1h02m");
        assert_eq!(clock(-1.0), "0s");
    }
}
