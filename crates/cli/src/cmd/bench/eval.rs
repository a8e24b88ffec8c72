//! `bench eval`: times the SYNS metrics (image + edges + point clouds) on one 376x1242 image
//! and, when `BASEBOOST_PYTHON` names a Python with the reference packages, the reference
//! recipe in the same run (`eval::bench`).
//!
//! Wiring: `cmd::bench::run` calls `eval::run(reps)`.

use anyhow::Context;

/// Runs the benchmark `reps` times (after one warm-up) and prints the report.
pub fn run(reps: usize) -> anyhow::Result<()> {
    let report = eval::bench::run_report(reps)
        .context("bench eval: SYNS metrics on the synthetic 376x1242 scene")?;
    print!("{report}");
    Ok(())
}
