//! Times the full-size MonoViT depth network forward (MPViT-small + HR-Depth decoder, eval, random
//! weights) at 1x3x192x640 on flex. Compare with
//! `$BASEBOOST_PYTHON tests/fixtures/make_monovit_fixtures.py --bench` on the same machine.
//!
//! `cargo run -p model --release --example bench_monovit [-- RUNS]`

use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use model::monovit::{HrDecoderConfig, MpvitConfig};

/// KITTI training resolution of MonoViT / BaseBoostDepth.
const SHAPE: [usize; 4] = [1, 3, 192, 640];
/// Untimed warm-up forwards.
const WARMUP: usize = 2;
/// Timed forwards unless given on the command line.
const DEFAULT_RUNS: usize = 8;

/// The median of seconds `v`, in milliseconds (the benchmarks' one median).
fn median_ms(v: Vec<f64>) -> f64 {
    eval::bench::median_ms(&v) * 1e3
}

fn main() {
    let runs = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(DEFAULT_RUNS)
        .max(1);
    let device = Device::flex();
    let encoder = MpvitConfig::small().init(&device);
    let decoder = HrDecoderConfig::monovit().init(&device);
    let x = Tensor::<4>::random(SHAPE, Distribution::Default, &device);
    let (mut enc_t, mut dec_t, mut tot_t) = (vec![], vec![], vec![]);
    for i in 0..WARMUP + runs {
        let t0 = Instant::now();
        let feats = encoder.forward(x.clone());
        // Reading a value back forces the work to finish.
        let _ = feats[4].clone().sum().into_scalar::<f32>();
        let t1 = Instant::now();
        let disps = decoder.forward(feats);
        let _ = disps[0].clone().sum().into_scalar::<f32>();
        let t2 = Instant::now();
        if i >= WARMUP {
            enc_t.push((t1 - t0).as_secs_f64());
            dec_t.push((t2 - t1).as_secs_f64());
            tot_t.push((t2 - t0).as_secs_f64());
        }
    }
    let min_ms = tot_t.iter().copied().fold(f64::INFINITY, f64::min) * 1e3;
    println!(
        "burn flex MonoViT depth forward {SHAPE:?}, eval: median {:.0} ms (encoder {:.0} ms, \
         decoder {:.0} ms), min {min_ms:.0} ms ({runs} runs)",
        median_ms(tot_t),
        median_ms(enc_t),
        median_ms(dec_t),
    );
}
