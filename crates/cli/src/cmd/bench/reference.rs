//! The PyTorch side of the side-by-side benchmarks: `benches/pytorch_reference.py serve`, run
//! with the Python in `BASEBOOST_PYTHON` for the whole invocation. Each measurement alternates one
//! repetition of the PyTorch case with one of ours ([`Reference::paired`]): this machine's speed
//! drifts by tens of percent within minutes, and only repetitions taken side by side meet it in
//! the same state. Without that variable the reference is skipped and said so; no PyTorch figure
//! is ever written into the code.
//!
//! The script runs with `OMP_WAIT_POLICY=PASSIVE` (unless the caller set the variable): by
//! default PyTorch's OpenMP threads (libgomp) keep spinning for about 10 ms after each parallel
//! region, which on a 2-core machine takes one of the two cores from the repetition of ours that
//! follows. Measured with `bench layers` (2026-12-21, two rounds): all convolutions forward, ours
//! 253 / 224 ms beside spinning threads against 161 / 140 ms beside passive ones, PyTorch's own
//! 147 / 135 against 157 / 139 ms. A pause between the two sides instead would leave the cores
//! idle, and on this machine the work after an idle gap runs markedly slower on both sides.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Instant;

use anyhow::{Context, bail};

/// The reference script, in the repository (`BASEBOOST_REFERENCE_SCRIPT` overrides it).
fn script() -> PathBuf {
    std::env::var_os("BASEBOOST_REFERENCE_SCRIPT").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../benches/pytorch_reference.py"),
        PathBuf::from,
    )
}

/// One repetition of a PyTorch case: its time and, for training steps, its phases (ms).
#[derive(Debug, Clone, Default)]
pub struct Sample {
    /// Wall time of the repetition.
    pub ms: f64,
    /// Phase name -> ms (empty when the case has no phases).
    pub phases: HashMap<String, f64>,
    /// The script's resident memory (MB) before the case's first request and its peak since,
    /// where the script measured them.
    pub rss: Option<(f64, f64)>,
}

/// The running reference script.
struct Worker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

/// The PyTorch reference of one invocation, or the reason it is skipped.
pub struct Reference {
    worker: Option<Worker>,
    skipped: Option<String>,
    script: PathBuf,
}

/// Medians of a paired measurement (ms).
#[derive(Debug, Clone, Copy)]
pub struct Paired {
    /// Ours.
    pub ours: f64,
    /// PyTorch's, when the reference runs.
    pub pytorch: Option<f64>,
}

impl Paired {
    /// `PyTorch ms | ratio` table cells (`precision` decimals for the time).
    pub fn cells(&self, precision: usize) -> String {
        match self.pytorch {
            Some(pt) => format!("{pt:.precision$} | {:.2}", self.ours / pt),
            None => "skipped | -".into(),
        }
    }
}

/// The median of `v` (`NaN` when empty), the one median of the benchmarks.
pub fn median(v: Vec<f64>) -> f64 {
    eval::bench::median_ms(&v)
}

impl Reference {
    /// Starts `pytorch_reference.py serve` when `BASEBOOST_PYTHON` is set; otherwise a reference
    /// that reports why it was skipped.
    pub fn start() -> anyhow::Result<Self> {
        match std::env::var_os("BASEBOOST_PYTHON") {
            Some(python) => Self::start_with(python.as_ref(), &script()),
            None => Ok(Self::skipped(
                "BASEBOOST_PYTHON is not set (set it to a Python with torch and monodepth2)",
            )),
        }
    }

    /// Starts `python script serve`.
    pub fn start_with(python: &std::ffi::OsStr, script: &std::path::Path) -> anyhow::Result<Self> {
        let policy = std::env::var("OMP_WAIT_POLICY").unwrap_or_else(|_| "PASSIVE".into());
        eprintln!(
            "PyTorch reference: {} {} serve (one repetition of each case beside each of ours; \
             OMP_WAIT_POLICY={policy})",
            python.to_string_lossy(),
            script.display(),
        );
        let mut child = Command::new(python)
            .env("OMP_WAIT_POLICY", &policy)
            .arg(script)
            .arg("serve")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| {
                format!("starting {} {}", python.to_string_lossy(), script.display())
            })?;
        let stdin = child.stdin.take().context("reference stdin")?;
        let stdout = BufReader::new(child.stdout.take().context("reference stdout")?);
        Ok(Self {
            worker: Some(Worker {
                child,
                stdin,
                stdout,
            }),
            skipped: None,
            script: script.to_path_buf(),
        })
    }

    /// A reference that is not run, for `why`.
    pub fn skipped(why: &str) -> Self {
        Self {
            worker: None,
            skipped: Some(why.into()),
            script: script(),
        }
    }

    /// Runs `reps` repetitions of `case` in the script; `None` when the reference is skipped.
    pub fn run(&mut self, case: &str, reps: usize) -> anyhow::Result<Option<Vec<Sample>>> {
        let script = self.script.display().to_string();
        let Some(w) = self.worker.as_mut() else {
            return Ok(None);
        };
        writeln!(w.stdin, "{case} {reps}")
            .and_then(|()| w.stdin.flush())
            .with_context(|| format!("{script}: sending case {case}"))?;
        let mut line = String::new();
        let n = w
            .stdout
            .read_line(&mut line)
            .with_context(|| format!("{script}: reading the answer to {case}"))?;
        if n == 0 {
            let status = w.child.wait().ok();
            bail!("{script} ended without answering {case} ({status:?}); its errors are above");
        }
        let v: serde_json::Value = serde_json::from_str(&line)
            .with_context(|| format!("{script}: not a JSON line: {line}"))?;
        let (Some(times), Some(phases)) = (v["ms"].as_array(), v["phases"].as_array()) else {
            bail!("{script}: answer without ms/phases: {line}");
        };
        let rss = v["rss_before_mb"].as_f64().zip(v["rss_peak_mb"].as_f64());
        let samples = times
            .iter()
            .zip(phases)
            .map(|(t, p)| {
                let ms = t.as_f64().context("time is not a number")?;
                let phases = p
                    .as_object()
                    .map(|o| {
                        o.iter()
                            .filter_map(|(k, v)| Some((k.clone(), v.as_f64()?)))
                            .collect()
                    })
                    .unwrap_or_default();
                Ok(Sample { ms, phases, rss })
            })
            .collect::<anyhow::Result<Vec<_>>>()
            .with_context(|| format!("{script}: answer to {case}: {line}"))?;
        if samples.len() != reps {
            bail!(
                "{script}: {} repetitions of {case}, asked {reps}",
                samples.len()
            );
        }
        Ok(Some(samples))
    }

    /// Alternates one repetition of PyTorch's `case` with one of `ours`: `warmup` pairs untimed,
    /// then `reps` pairs; returns both medians.
    pub fn paired(
        &mut self,
        case: &str,
        warmup: usize,
        reps: usize,
        mut ours: impl FnMut(),
    ) -> anyhow::Result<Paired> {
        let mut mine = Vec::with_capacity(reps);
        let mut theirs = Vec::with_capacity(reps);
        for i in 0..warmup + reps.max(1) {
            let pt = self.run(case, 1)?;
            let t = Instant::now();
            ours();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            if i >= warmup {
                mine.push(ms);
                theirs.extend(pt.into_iter().flatten().map(|s| s.ms));
            }
        }
        Ok(Paired {
            ours: median(mine),
            pytorch: (!theirs.is_empty()).then(|| median(theirs)),
        })
    }

    /// A line saying why the reference is missing, if it is.
    pub fn note(&self) -> Option<String> {
        self.skipped
            .as_ref()
            .map(|why| format!("PyTorch reference skipped: {why}"))
    }
}

impl Drop for Reference {
    fn drop(&mut self) {
        if let Some(mut w) = self.worker.take() {
            // End of input ends the script's loop.
            drop(w.stdin);
            let _ = w.child.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in for the reference script that speaks the same protocol: each repetition of
    /// case `slow` "takes" 30 ms, of `fast` 10 ms; `die` ends the process; `omp` answers 1 ms
    /// when its `OMP_WAIT_POLICY` is `PASSIVE`, else 2 ms.
    const FAKE: &str = r#"
import json, os, sys
for line in sys.stdin:
    name, reps = line.split()
    if name == "die":
        sys.exit(3)
    passive = os.environ.get("OMP_WAIT_POLICY") == "PASSIVE"
    ms = {"slow": 30.0, "fast": 10.0, "omp": 1.0 if passive else 2.0}[name]
    phases = [{"forward": ms / 2}] * int(reps)
    print(json.dumps({"case": name, "ms": [ms] * int(reps), "phases": phases}), flush=True)
"#;

    fn fake() -> (tempfile::TempDir, Reference) {
        let dir = tempfile::tempdir().expect("temp dir");
        let script = dir.path().join("fake_reference.py");
        std::fs::write(&script, FAKE).expect("write script");
        let r = Reference::start_with("python3".as_ref(), &script).expect("start python3");
        (dir, r)
    }

    #[test]
    fn paired_alternates_and_reports_both_medians() {
        let (_dir, mut r) = fake();
        let mut calls = 0;
        let p = r
            .paired("slow", 1, 3, || {
                calls += 1;
                std::thread::sleep(std::time::Duration::from_millis(2));
            })
            .expect("paired run");
        assert_eq!(calls, 4, "one warm-up and three timed repetitions of ours");
        assert_eq!(p.pytorch, Some(30.0));
        assert!(p.ours >= 2.0 && p.ours < 30.0, "ours: {}", p.ours);
        assert!(p.cells(0).starts_with("30 | "), "{}", p.cells(0));
        let samples = r.run("fast", 2).expect("run").expect("reference runs");
        assert_eq!(samples.len(), 2);
        assert_eq!(samples[1].ms, 10.0);
        assert_eq!(samples[0].phases.get("forward"), Some(&5.0));
    }

    #[test]
    fn the_reference_runs_with_passive_openmp_threads_unless_told_otherwise() {
        let (_dir, mut r) = fake();
        let samples = r.run("omp", 1).expect("run").expect("reference runs");
        // A caller's own setting is passed through unchanged.
        let expected = match std::env::var("OMP_WAIT_POLICY") {
            Ok(v) if v != "PASSIVE" => 2.0,
            _ => 1.0,
        };
        assert_eq!(samples[0].ms, expected);
    }

    #[test]
    fn a_reference_that_dies_is_an_error_naming_the_case() {
        let (_dir, mut r) = fake();
        let err = r.run("die", 1).expect_err("the script ended").to_string();
        assert!(
            err.contains("die") && err.contains("fake_reference.py"),
            "{err}"
        );
    }

    #[test]
    fn a_skipped_reference_times_ours_alone_and_says_why() {
        let mut r = Reference::skipped("no Python here");
        let p = r.paired("slow", 0, 2, || {}).expect("ours alone");
        assert_eq!(p.pytorch, None);
        assert_eq!(p.cells(0), "skipped | -");
        assert_eq!(
            r.note().as_deref(),
            Some("PyTorch reference skipped: no Python here")
        );
    }
}
