//! One module per subcommand; each exposes `Args` (clap) and `run(args) -> anyhow::Result<()>`.
//!
//! No command uses another: what two of them share lives outside `cmd/` (`crate::predictor`,
//! `crate::report`, `crate::run_setup`, ...). A command with parts has a folder (`eval/`,
//! `bench/`) whose pieces use only their own command.

pub mod ablation;
pub mod baselines;
pub mod bench;
pub mod eval;
pub mod export;
pub mod export_gt;
pub mod infer;
pub mod inspect_weights;
pub mod report;
pub mod shell;
pub mod synth;
pub mod train;
