//! Render-speed benchmark of the synthetic world.
//!
//! `cargo run --release -p data --example synth_bench -- [WIDTH HEIGHT FRAMES]`
//! prints camera frames per second (one camera image with depth), lidar scans per second, and the
//! time to write a whole default-sized dataset into a temporary directory.

use std::time::Instant;

use data::synth::{Drive, SynthConfig, ensure_dataset};

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let (w, h, n) = (
        args.first().copied().unwrap_or(640),
        args.get(1).copied().unwrap_or(192),
        args.get(2).copied().unwrap_or(60),
    );
    let config = SynthConfig {
        width: w,
        height: h,
        frames: n,
        ..SynthConfig::default()
    };
    let drive = Drive::new(&config, 0);
    let _ = drive.render(0, 2);
    let t = Instant::now();
    for f in 0..n {
        std::hint::black_box(drive.render(f, 2));
    }
    let cam = n as f64 / t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut pts = 0;
    for f in 0..n.min(20) {
        pts += drive.lidar(f, &config).len();
    }
    let lidar = n.min(20) as f64 / t.elapsed().as_secs_f64();
    println!(
        "{w}x{h}: {cam:.1} camera frames/s, {lidar:.1} lidar scans/s ({} points/scan), threads {}",
        pts / n.min(20),
        rayon::current_num_threads()
    );
    let dir = std::env::temp_dir().join(format!("synth_bench_{}", std::process::id()));
    let full = SynthConfig {
        width: w,
        height: h,
        ..SynthConfig::default()
    };
    let t = Instant::now();
    let m = ensure_dataset(&dir, &full).expect("dataset");
    println!(
        "default dataset ({} drives x {} frames at {w}x{h}, both cameras, lidar, GT, odometry, SYNS): {:.1} s, {} files, {:.1} MB",
        full.drives,
        full.frames,
        t.elapsed().as_secs_f64(),
        m.files,
        m.bytes as f64 / 1e6
    );
    let _ = std::fs::remove_dir_all(&dir);
}
