//! `baseboost synth`: writes (or reuses) a synthetic driving dataset in the KITTI raw, KITTI
//! odometry and SYNS layouts (see `data::synth`).

use std::path::PathBuf;

use anyhow::Context as _;

/// Arguments of `baseboost synth`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory (created; reused if its manifest matches, never overwritten otherwise).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of drives (the last is the test drive, the one before it validation).
    #[arg(long, default_value_t = 5)]
    pub drives: usize,
    /// Frames per drive (10 Hz).
    #[arg(long, default_value_t = 80)]
    pub frames: usize,
    /// Image size written, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x192", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Independently moving cars per drive.
    #[arg(long, default_value_t = 3)]
    pub moving_cars: usize,
    /// Skip velodyne scans.
    #[arg(long)]
    pub no_lidar: bool,
    /// Drives copied as KITTI odometry sequences (09, 10, ...).
    #[arg(long, default_value_t = 2)]
    pub odometry_drives: usize,
    /// SYNS scenes x patches.
    #[arg(long, default_value_t = 2)]
    pub syns_scenes: usize,
    /// SYNS patches per scene.
    #[arg(long, default_value_t = 4)]
    pub syns_patches: usize,
    /// SYNS image size (SYNS-Patches' own is 1242x376).
    #[arg(long, default_value = "1242x376", value_parser = parse_size)]
    pub syns_size: (usize, usize),
}

/// Parses `WIDTHxHEIGHT`.
fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got {s:?}"))?;
    let w = w
        .trim()
        .parse::<usize>()
        .map_err(|_| format!("bad width in {s:?}"))?;
    let h = h
        .trim()
        .parse::<usize>()
        .map_err(|_| format!("bad height in {s:?}"))?;
    Ok((w, h))
}

/// Runs `baseboost synth`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = data::SynthConfig {
        seed: args.seed,
        drives: args.drives,
        frames: args.frames,
        width: args.size.0,
        height: args.size.1,
        moving_cars: args.moving_cars,
        lidar: !args.no_lidar,
        odometry_drives: args.odometry_drives,
        syns_scenes: args.syns_scenes,
        syns_patches: args.syns_patches,
        syns_size: args.syns_size,
        ..data::SynthConfig::default()
    };
    let start = std::time::Instant::now();
    let m = crate::progress::ensure_synthetic(&args.out, &config)
        .with_context(|| format!("synthesising into {}", args.out.display()))?;
    tracing::info!(
        out = %args.out.display(),
        drives = m.drives.len(),
        files = m.files,
        mbytes = m.bytes as f64 / 1e6,
        seconds = start.elapsed().as_secs_f64(),
        "dataset ready"
    );
    println!("{}", args.out.join(data::synth::MANIFEST).display());
    Ok(())
}
