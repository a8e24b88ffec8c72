//! Wall time spent in each of this crate's flex kernels, for `bench train --ops`: the profile of
//! a training step by operation (convolution forward, input gradient, weight gradient, batch
//! norm, ...). Off unless [`set_recording`] turns it on; then every flex kernel call adds its
//! time under its operation's name. The kernels run synchronously on the calling thread (their
//! parallel parts inside the call), so a call's wall time is the operation's time.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

static RECORDING: AtomicBool = AtomicBool::new(false);
static TABLE: Mutex<BTreeMap<&'static str, (usize, Duration)>> = Mutex::new(BTreeMap::new());

/// Starts (or stops) recording kernel times; starting clears what was recorded.
pub fn set_recording(on: bool) {
    if on {
        TABLE.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }
    RECORDING.store(on, Ordering::Relaxed);
}

/// What was recorded since [`set_recording`]`(true)`: (operation, calls, total time), by name.
pub fn recorded() -> Vec<(&'static str, usize, Duration)> {
    TABLE
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .map(|(&name, &(calls, time))| (name, calls, time))
        .collect()
}

/// Runs `f`, adding its wall time under `op` while recording.
pub(crate) fn timed<T>(op: &'static str, f: impl FnOnce() -> T) -> T {
    if !RECORDING.load(Ordering::Relaxed) {
        return f();
    }
    let start = Instant::now();
    let out = f();
    let spent = start.elapsed();
    let mut table = TABLE.lock().unwrap_or_else(|e| e.into_inner());
    let entry = table.entry(op).or_default();
    entry.0 += 1;
    entry.1 += spent;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    // Other tests' kernels may record into the same global table while this runs, so only this
    // test's own operation names are checked.
    #[test]
    fn records_only_while_on_and_clears_on_start() {
        set_recording(false);
        assert_eq!(timed("not recorded", || 1), 1);
        set_recording(true);
        assert_eq!(timed("op a", || 2), 2);
        timed("op a", || ());
        timed("op b", || std::thread::sleep(Duration::from_millis(3)));
        set_recording(false);
        timed("op b", || ());
        let table: Vec<_> = recorded()
            .into_iter()
            .filter(|r| r.0.starts_with("op ") || r.0 == "not recorded")
            .collect();
        let names: Vec<_> = table.iter().map(|r| (r.0, r.1)).collect();
        assert_eq!(names, [("op a", 2), ("op b", 1)]);
        assert!(table[1].2 >= Duration::from_millis(3));
        set_recording(true);
        assert!(
            recorded().iter().all(|r| !r.0.starts_with("op ")),
            "starting again clears the table"
        );
        set_recording(false);
    }
}
