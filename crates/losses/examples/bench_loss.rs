//! Times the full per-target loss on flex with the same code as `cli bench loss`
//! (`crates/cli/src/cmd/bench_loss.rs`, included here so it is compiled and measured with this
//! crate alone): `cargo run --release -p losses --example bench_loss [reps]`.

#[path = "../../cli/src/cmd/bench_loss.rs"]
mod bench_loss;

fn main() -> anyhow::Result<()> {
    let reps = std::env::args().nth(1).map_or(Ok(5), |s| s.parse())?;
    bench_loss::run(&burn::tensor::Device::flex().autodiff(), "flex", reps)
}
