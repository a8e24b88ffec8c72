//! One module per subcommand; each exposes `Args` (clap) and `run(args) -> anyhow::Result<()>`.

pub mod ablation;
pub mod baselines;
pub mod bench;
pub mod bench_eval;
pub mod bench_layers;
pub mod bench_loss;
pub mod bench_reference;
pub mod bench_train;
pub mod eval;
pub mod export_gt;
pub mod infer;
pub mod inspect_weights;
pub mod report;
pub mod synth;
pub mod train;
