//! `baseboost`: the BaseBoost command line (package `cli`).
//!
//! Every subcommand lives in its own module under `cmd/`; this file only parses and dispatches.
//! The modules beside `cmd/` hold what several commands share.

// No unsafe code but the one allocator call of `allocator.rs`, which allows it for itself.
#![deny(unsafe_code)]
mod allocator;
mod backend;
mod cmd;
mod depth_eval;
mod output;
mod predictor;
mod progress;
mod provenance;
mod report;
mod run_setup;
mod weights_layout;

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};

/// BaseBoost: self-supervised monocular depth with wider baselines (BaseBoostDepth), on burn.
#[derive(Parser, Debug)]
#[command(name = "baseboost", version = provenance::VERSION, about)]
struct Cli {
    /// More log output: `-v` debug, `-vv` trace (`RUST_LOG`, when set, decides instead).
    #[arg(short, long, global = true, action = clap::ArgAction::Count, conflicts_with = "quiet",
          help_heading = "Global options")]
    verbose: u8,
    /// Only warnings and errors, and no progress bars.
    #[arg(short, long, global = true, help_heading = "Global options")]
    quiet: bool,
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
    /// Write a run's networks as a Monodepth2 weights folder (.pth and/or safetensors).
    Export(cmd::export::Args),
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
    /// An HTML page of a training run: scores, curves, curriculum, predictions per epoch.
    Report(cmd::report::Args),
    /// Print a shell completion script (e.g. `baseboost completions bash > baseboost.bash`).
    Completions(cmd::shell::CompletionsArgs),
    /// Print the manual page (roff), or write one per command with `--out DIR`.
    Man(cmd::shell::ManArgs),
}

fn main() -> ExitCode {
    allocator::keep_freed_memory();
    let cli = Cli::parse();
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => "warn",
        (false, 0) => "info",
        (false, 1) => "debug",
        (false, _) => "trace",
    };
    progress::set_quiet(cli.quiet);
    use tracing_subscriber::Layer as _;
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    let filter = |level: &str| {
        tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level))
    };
    // The console; the lines meant for train.log only (the bar shows them) are left out.
    let console = filter(level).add_directive(
        format!("{}=off", progress::RUN_LOG_TARGET)
            .parse()
            .expect("static directive"),
    );
    // A run's train.log keeps at least the info lines, even under -q.
    let file_level = if cli.quiet { "info" } else { level };
    tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(progress::log_writer)
                .with_ansi(progress::colour())
                .with_filter(console),
        )
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(progress::run_log_writer)
                .with_ansi(false)
                .with_filter(filter(file_level)),
        )
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", describe(&err));
            // An interrupted run ends as a signal-stopped program does (128 + SIGINT).
            let interrupted = err.chain().any(|c| {
                matches!(
                    c.downcast_ref::<train::TrainError>(),
                    Some(train::TrainError::Interrupted { .. })
                )
            });
            if interrupted {
                ExitCode::from(130)
            } else {
                ExitCode::FAILURE
            }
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
        Command::Export(args) => cmd::export::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Infer(args) => cmd::infer::run(args),
        Command::Report(args) => cmd::report::run(args),
        Command::Completions(args) => cmd::shell::completions(args, Cli::command()),
        Command::Man(args) => cmd::shell::man(args, Cli::command()),
    }
}
