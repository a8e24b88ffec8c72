//! The PyTorch side of the side-by-side benchmarks: `benches/pytorch_reference.py` run with the
//! Python in `BASEBOOST_PYTHON`, in the same invocation as ours, so both figures come from one
//! machine in one state. Without that variable the reference is skipped and said so; no PyTorch
//! figure is ever written into the code.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, bail};

/// The reference script, in the repository (`BASEBOOST_REFERENCE_SCRIPT` overrides it).
fn script() -> PathBuf {
    std::env::var_os("BASEBOOST_REFERENCE_SCRIPT").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../benches/pytorch_reference.py"),
        PathBuf::from,
    )
}

/// Median milliseconds per case name, as the script printed them.
#[derive(Debug, Default)]
pub struct Reference {
    ms: HashMap<String, f64>,
    skipped: Option<String>,
}

impl Reference {
    /// Runs `pytorch_reference.py <what> ARGS` when `BASEBOOST_PYTHON` is set; otherwise an empty
    /// reference that reports why it was skipped.
    pub fn run(what: &str, args: &[String]) -> anyhow::Result<Self> {
        let Some(python) = std::env::var_os("BASEBOOST_PYTHON") else {
            return Ok(Self {
                skipped: Some("BASEBOOST_PYTHON is not set".into()),
                ..Self::default()
            });
        };
        let script = script();
        eprintln!(
            "running the PyTorch reference: {} {} {what} {}",
            python.to_string_lossy(),
            script.display(),
            args.join(" ")
        );
        let out = Command::new(&python)
            .arg(&script)
            .arg(what)
            .args(args)
            .output()
            .with_context(|| {
                format!("starting {} {}", python.to_string_lossy(), script.display())
            })?;
        if !out.status.success() {
            bail!(
                "the PyTorch reference {} failed ({}):\n{}",
                script.display(),
                out.status,
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let mut ms = HashMap::new();
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            let v: serde_json::Value = serde_json::from_str(line)
                .with_context(|| format!("{}: not a JSON line: {line}", script.display()))?;
            let (Some(case), Some(t)) = (v["case"].as_str(), v["ms"].as_f64()) else {
                bail!("{}: line without case/ms: {line}", script.display());
            };
            ms.insert(case.to_string(), t);
        }
        Ok(Self { ms, skipped: None })
    }

    /// The reference time of `case`, if measured.
    pub fn ms(&self, case: &str) -> Option<f64> {
        self.ms.get(case).copied()
    }

    /// `PyTorch ms | ratio` table cells for our time `ours` on `case`.
    pub fn cells(&self, case: &str, ours: f64) -> String {
        match self.ms(case) {
            Some(pt) => format!("{pt:.0} | {:.2}", ours / pt),
            None => "skipped | -".into(),
        }
    }

    /// A line saying why the reference is missing, if it is.
    pub fn note(&self) -> Option<String> {
        self.skipped.as_ref().map(|why| {
            format!(
                "PyTorch reference skipped: {why} (set it to a Python with torch and monodepth2)"
            )
        })
    }
}
