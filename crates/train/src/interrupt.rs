//! A stop asked for from outside the loop (the command line's Ctrl-C / SIGTERM handler): the
//! loop finishes the step it is in, writes a checkpoint and returns
//! [`TrainError::Interrupted`](crate::TrainError::Interrupted), so `--resume` continues from
//! exactly there. The flag is process-wide because signals are.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Asks the running loop to stop after its current step; returns whether a stop had already
/// been asked for (a second Ctrl-C may then end the process at once).
pub fn request_stop() -> bool {
    STOP.swap(true, Ordering::SeqCst)
}

/// Whether a stop has been asked for.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}
