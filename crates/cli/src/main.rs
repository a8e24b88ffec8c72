//! `cli`: the BaseBoost command line.
//!
//! Every subcommand lives in its own module under `cmd/`; this file only parses and dispatches.

mod backend;
mod cmd;
mod output;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// BaseBoost: self-supervised monocular depth with wider baselines (BaseBoostDepth), on burn.
#[derive(Parser, Debug)]
#[command(name = "cli", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print what a weights file holds and which network it fits.
    InspectWeights(cmd::inspect_weights::Args),
    /// Speed measurements on each compiled backend.
    Bench(cmd::bench::Args),
    /// Write (or reuse) a synthetic driving dataset in the KITTI / odometry / SYNS layouts.
    Synth(cmd::synth::Args),
    /// Export the ground-truth depth of a test split to one safetensors file.
    ExportGt(cmd::export_gt::Args),
    /// Evaluate depth or pose networks: KITTI Eigen, SYNS, odometry ATE.
    Eval(cmd::eval::Args),
    /// Depth of your own images: colour disparity PNG, depth .npy, optional PLY.
    Infer(cmd::infer::Args),
    /// Per-frame baselines of a split from a pose network (the curriculum's fifth column).
    Baselines(cmd::baselines::Args),
    /// Train a depth network (default: the synthetic world with configs/default.toml).
    Train(cmd::train::Args),
    /// Paired Table 1 ablation on the synthetic world: shared warm-ups, rows resumed from them.
    Ablation(cmd::ablation::Args),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", describe(&err));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, each once: library errors already print their source, so the
/// chain would repeat it ("...: No such file (os error 2): No such file (os error 2)").
fn describe(err: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in err.chain() {
        let msg = cause.to_string();
        if out.contains(&msg) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&msg);
    }
    out
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::InspectWeights(args) => cmd::inspect_weights::run(args),
        Command::Bench(args) => cmd::bench::run(args),
        Command::Baselines(args) => cmd::baselines::run(args),
        Command::Train(args) => cmd::train::run(args),
        Command::Ablation(args) => cmd::ablation::run(args),
        Command::Synth(args) => cmd::synth::run(args),
        Command::ExportGt(args) => cmd::export_gt::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Infer(args) => cmd::infer::run(args),
    }
}
