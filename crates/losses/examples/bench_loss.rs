//! Times the full per-target loss on flex with the same code as `baseboost bench loss`
//! (`crates/cli/src/cmd/bench_loss.rs`, included here so it is compiled and measured with this
//! crate alone): `cargo run --release -p losses --example bench_loss [reps]`.

#[path = "../../cli/src/cmd/bench_loss.rs"]
mod bench_loss;

fn main() -> anyhow::Result<()> {
    let reps = std::env::args().nth(1).map_or(Ok(5), |s| s.parse())?;
    let (fwd, fwd_bwd) = bench_loss::run(&burn::tensor::Device::flex().autodiff(), reps)?;
    println!(
        "flex loss, 1x3x192x640, 18 candidates: forward {fwd:.1} ms, forward+backward {fwd_bwd:.1} ms (median of {reps})"
    );
    Ok(())
}
