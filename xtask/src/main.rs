//! `cargo xtask`: project automation that drives `cargo` itself (matklad's xtask convention).
//!
//! - `cargo xtask bench <forward|loss|train|eval|layers> [--backends flex,ndarray,wgpu] [-- ARGS]`:
//!   builds the CLI in release with the named backends compiled in and runs `baseboost bench`.
//! - `cargo xtask eval-syns --weights W --data D [-- ARGS]`: `baseboost eval syns` in release.
//!
//! Every enumerated argument is a clap `ValueEnum`, so a typo is refused before cargo builds.
//! - `cargo xtask fuzz [--inputs N]`: the parser fuzzing with N inputs per reader, in release.
//! - `cargo xtask fixtures`: reruns the PyTorch/numpy fixture scripts with the Python in
//!   `$BASEBOOST_PYTHON` (default `python3`).

#![forbid(unsafe_code)]
use std::path::PathBuf;
use std::process::{Command, ExitCode};

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser, Debug)]
#[command(name = "xtask", about = "BaseBoost project automation")]
struct Xtask {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand, Debug)]
enum Task {
    /// Benchmarks in release on each compiled backend.
    Bench {
        /// What to measure (`baseboost bench <what>`).
        #[arg(value_enum)]
        what: What,
        /// Backends to compile in and measure (comma separated). wgpu adds a long first build.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "flex")]
        backends: Vec<Backend>,
        /// Depth backbone of `forward`: resnet18 or monovit.
        #[arg(long, value_enum)]
        backbone: Option<Backbone>,
        /// Extra arguments for `baseboost bench <what>`, e.g. `--reps 3`.
        #[arg(last = true)]
        rest: Vec<String>,
    },
    /// SYNS evaluation of a trained model (`baseboost eval syns`), in release.
    EvalSyns {
        /// Weights: a Monodepth2/BaseBoostDepth folder or a BaseBoost run/checkpoint.
        #[arg(long)]
        weights: PathBuf,
        /// SYNS root (BBD or SYNS-Patches layout).
        #[arg(long)]
        data: PathBuf,
        /// Backends to compile in (the same list as a bench build reuses its binary).
        #[arg(long, value_enum, value_delimiter = ',', default_value = "flex")]
        backends: Vec<Backend>,
        /// Extra arguments for `baseboost eval syns`.
        #[arg(last = true)]
        rest: Vec<String>,
    },
    /// Regenerates the committed test fixtures (needs the Python reference environment).
    Fixtures,
    /// Mutation-fuzzes every file reader (`tests/it/fuzz_parsers.rs`) in release.
    Fuzz {
        /// Generated inputs per reader (11 readers).
        #[arg(long, default_value_t = 100_000)]
        inputs: usize,
    },
}

/// `baseboost bench <what>`: the same names as the CLI's own `What`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum What {
    /// Depth network forward and forward + backward.
    Forward,
    /// The full loss of one target.
    Loss,
    /// One training step.
    Train,
    /// SYNS metrics of one image.
    Eval,
    /// Each convolution of the depth network alone.
    Layers,
}

/// A backend to compile into the CLI (a cargo feature of the same name) and measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// burn-flex on the CPU.
    Flex,
    /// burn-ndarray on the CPU.
    Ndarray,
    /// burn-wgpu.
    Wgpu,
}

/// The depth backbone of `bench forward`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Backbone {
    /// Monodepth2's ResNet-18.
    Resnet18,
    /// MonoViT.
    Monovit,
}

/// The name clap parsed, passed on unchanged to cargo and the CLI.
fn name(v: impl ValueEnum) -> String {
    v.to_possible_value()
        .map(|p| p.get_name().to_string())
        .unwrap_or_default()
}

fn main() -> ExitCode {
    match run(Xtask::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn cargo_cli(features: &str, args: &[String]) -> anyhow::Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args([
        "run",
        "--release",
        "-p",
        "cli",
        "--no-default-features",
        "--features",
        features,
        "--",
    ])
    .args(args);
    let status = cmd.status().context("running cargo")?;
    if !status.success() {
        bail!("`baseboost {}` failed with {status}", args.join(" "));
    }
    Ok(())
}

/// The cargo features of `backends` (comma separated); clap has refused an empty list.
fn features(backends: &[Backend]) -> String {
    backends
        .iter()
        .map(|&b| name(b))
        .collect::<Vec<_>>()
        .join(",")
}

fn run(x: Xtask) -> anyhow::Result<()> {
    match x.task {
        Task::Bench {
            what,
            backends,
            backbone,
            rest,
        } => {
            let mut args = vec!["bench".to_string(), name(what)];
            for &b in &backends {
                args.push("--backend".into());
                args.push(name(b));
            }
            if let Some(bb) = backbone {
                args.push("--backbone".into());
                args.push(name(bb));
            }
            args.extend(rest);
            cargo_cli(&features(&backends), &args)
        }
        Task::EvalSyns {
            weights,
            data,
            backends,
            rest,
        } => {
            let mut args = vec![
                "eval".to_string(),
                "syns".into(),
                "--weights".into(),
                weights.display().to_string(),
                "--data".into(),
                data.display().to_string(),
            ];
            args.extend(rest);
            cargo_cli(&features(&backends), &args)
        }
        Task::Fuzz { inputs } => {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let status = Command::new(cargo)
                .args(["test", "--release", "-p", "baseboost", "--test", "it"])
                .args(["--", "fuzz_parsers", "--nocapture"])
                .env("BASEBOOST_FUZZ_INPUTS", inputs.to_string())
                .status()
                .context("running cargo")?;
            if !status.success() {
                bail!("the fuzz run failed ({status})");
            }
            Ok(())
        }
        Task::Fixtures => {
            let python = std::env::var("BASEBOOST_PYTHON").unwrap_or_else(|_| "python3".into());
            let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
            let dir = root.join("tests/fixtures");
            let mut scripts: Vec<PathBuf> = std::fs::read_dir(&dir)
                .with_context(|| format!("reading {}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("make_") && n.ends_with(".py"))
                })
                .collect();
            scripts.sort();
            for s in scripts {
                println!("running {}", s.display());
                let status = Command::new(&python).arg(&s).current_dir(&root).status()?;
                if !status.success() {
                    bail!("{} failed with {status}", s.display());
                }
            }
            Ok(())
        }
    }
}
