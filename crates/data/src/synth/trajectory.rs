//! Camera trajectories like KITTI's at 10 Hz: speed varying within and between drives
//! (0.2–1.6 m per frame, with stops), a gentle lane weave that yaws the car by a few degrees,
//! and a per-frame exposure with slow drift and frame-to-frame flicker.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geometry::{Mat4, from_rt, rot_y};

/// Slowest moving speed, metres per frame.
pub const MIN_SPEED: f32 = 0.2;
/// Fastest speed, metres per frame.
pub const MAX_SPEED: f32 = 1.6;
/// Largest speed change per frame (≈ 3 m/s²).
const MAX_ACCEL: f32 = 0.03;

/// A drive's camera motion and exposure.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Rig (rectified camera 0) to world, per frame.
    pub rig_to_world: Vec<Mat4>,
    /// Distance travelled from frame i to i + 1 (metres; last entry repeats).
    pub speeds: Vec<f32>,
    /// Exposure multiplier per frame.
    pub exposure: Vec<f32>,
    /// The drive contains a full stop.
    pub has_stop: bool,
}

impl Trajectory {
    /// Generates `frames` frames in the lane at `lane_x`; `force_stop` guarantees a stop.
    pub fn generate(seed: u64, frames: usize, lane_x: f32, force_stop: bool) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let has_stop = force_stop || rng.random::<f32>() < 0.5;
        let stop_at = if has_stop && frames > 4 {
            rng.random_range(frames / 4..(3 * frames / 4).max(frames / 4 + 1))
        } else {
            usize::MAX
        };
        let stop_len = rng.random_range(4..10usize);
        let mut v: f32 = rng.random_range(MIN_SPEED..MAX_SPEED);
        let mut target = v;
        let mut next_change = 0usize;
        let mut speeds = Vec::with_capacity(frames);
        for i in 0..frames {
            if i >= next_change {
                target = rng.random_range(MIN_SPEED..MAX_SPEED);
                next_change = i + rng.random_range(12..35usize);
            }
            let tgt = if i >= stop_at && i < stop_at + stop_len {
                0.0
            } else {
                target
            };
            // Brake hard into a stop so it actually reaches zero.
            let accel = if tgt == 0.0 {
                4.0 * MAX_ACCEL
            } else {
                MAX_ACCEL
            };
            v = if v < tgt {
                (v + accel).min(tgt)
            } else {
                (v - accel).max(tgt)
            };
            speeds.push(v);
        }
        let amp: f32 = rng.random_range(0.15..0.35);
        let wavelength: f32 = rng.random_range(50.0..120.0);
        let phase: f32 = rng.random_range(0.0..std::f32::consts::TAU);
        let k = std::f32::consts::TAU / wavelength;
        let mut s = 0.0f32;
        let mut rig_to_world = Vec::with_capacity(frames);
        for &sp in &speeds {
            let x = lane_x + amp * (k * s + phase).sin();
            let yaw = (amp * k * (k * s + phase).cos()).atan();
            rig_to_world.push(from_rt(
                &rot_y(f64::from(yaw)),
                [f64::from(x), 0.0, f64::from(s)],
            ));
            s += sp;
        }
        let drift_amp: f32 = rng.random_range(0.1..0.25);
        let drift_period: f32 = rng.random_range(40.0..120.0);
        let drift_phase: f32 = rng.random_range(0.0..std::f32::consts::TAU);
        let base: f32 = rng.random_range(0.9..1.1);
        let mut walk = 0.0f32;
        let exposure = (0..frames)
            .map(|i| {
                walk += rng.random_range(-0.01..0.01);
                let flicker = rng.random_range(-0.015..0.015);
                base * (drift_amp
                    * (std::f32::consts::TAU * i as f32 / drift_period + drift_phase).sin()
                    + walk
                    + flicker)
                    .exp()
            })
            .collect();
        Self {
            rig_to_world,
            speeds,
            exposure,
            has_stop,
        }
    }

    /// Total distance, metres.
    pub fn length(&self) -> f32 {
        self.speeds.iter().sum()
    }
}
