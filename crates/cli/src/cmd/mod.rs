//! One module per subcommand; each exposes `Args` (clap) and `run(args) -> anyhow::Result<()>`.

pub mod bench;
pub mod export_gt;
pub mod inspect_weights;
pub mod train;
pub mod synth;
