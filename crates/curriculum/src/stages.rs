//! The two training stages, the threshold τ(epoch), the stage's largest frame offset, and the
//! learning-rate schedule (paper §3.2–3.3 and "Experimental set-up"; docs/reference.md §1.3, §1.7; docs/decisions.md D2).
//!
//! - Warm-up: paper epochs 0–9, scales [0, 1, 2, 3], τ = 0.1 + 0.04·epoch, offsets up to 2
//!   (tri-minimization) or 1 (without).
//! - Boosting: paper epochs 10–19, scale `[0]`, τ = 0.15·epoch − 0.9, offsets up to 7 (tri-min) or 5.
//!   Incremental pose is gated to this stage (the code's `tau > 0.5`).
//! - `BaseBoostDepth_pre` runs only epochs 10–19 (from given weights).
//! - LR: Adam 1e-4, ×0.4 at MultiStepLR milestones [11, 13, 15, 16, 17, 18, 19], stepped at the start
//!   of every epoch, so 0-indexed epoch `e` sees `1e-4 · 0.4^#{m ≤ e + 1}`.
//!
//! # Epoch remapping for short runs
//! A run with `W` warm-up and `B` boosting epochs (`W = B = 10` in the paper) maps run epoch `e` plus
//! the fraction `progress ∈ [0, 1)` already done of it onto a *paper epoch*
//! `p = 10·(e + progress)/W` while warming up and `p = 10 + 10·(e − W + progress)/B` while boosting.
//! τ is evaluated at `p`. With `W = B = 10` and `progress = 0` this is the identity, so the paper's
//! staircase is reproduced exactly; a compressed run that passes the step progress follows the
//! staircase's linear interpolation (τ rises from 0.10 to just under 0.50 over warm-up and from 0.60
//! to just under 2.10 over boosting). The LR milestones are in run epochs (each config states its own).

/// Warm-up length of the paper, in epochs.
pub const PAPER_WARMUP_EPOCHS: usize = 10;
/// Boosting length of the paper, in epochs.
pub const PAPER_BOOSTING_EPOCHS: usize = 10;

/// τ at warm-up epoch 0.
pub const WARMUP_TAU_START: f64 = 0.1;
/// τ increase per warm-up epoch.
pub const WARMUP_TAU_SLOPE: f64 = 0.04;
/// τ slope in boosting (`0.15·epoch − 0.9`, §3.3 with tri-minimization; the code uses it always).
pub const BOOSTING_TAU_SLOPE: f64 = 0.15;
/// τ intercept in boosting.
pub const BOOSTING_TAU_INTERCEPT: f64 = -0.9;

/// Largest frame offset in warm-up with tri-minimization (Ω = {s, t+1, t+2}).
pub const WARMUP_MAX_OFFSET_TRIMIN: usize = 2;
/// Largest frame offset in warm-up without tri-minimization (the code's `to_use = 1`).
pub const WARMUP_MAX_OFFSET_PLAIN: usize = 1;
/// Largest frame offset in boosting with tri-minimization (Ω up to t+7).
pub const BOOSTING_MAX_OFFSET_TRIMIN: usize = 7;
/// Largest frame offset in boosting without tri-minimization (Ω up to t+5).
pub const BOOSTING_MAX_OFFSET_PLAIN: usize = 5;

/// Scales of the warm-up stage.
pub const WARMUP_SCALES: [usize; 4] = [0, 1, 2, 3];
/// Scales of the boosting stage.
pub const BOOSTING_SCALES: [usize; 1] = [0];

/// The paper's base learning rate (Adam).
pub const PAPER_LR: f64 = 1e-4;
/// The paper's LR decay factor.
pub const PAPER_LR_GAMMA: f64 = 0.4;
/// The paper's MultiStepLR milestones (scheduler counter after the start-of-epoch step, 1-indexed).
pub const PAPER_LR_MILESTONES: [usize; 7] = [11, 13, 15, 16, 17, 18, 19];
/// Monodepth2's StepLR(15, 0.1) as milestones (drops at 0-indexed epoch 14; docs/reference.md §2).
pub const MD2_LR_MILESTONES: [usize; 1] = [15];
/// Monodepth2's LR decay factor.
pub const MD2_LR_GAMMA: f64 = 0.1;

/// A training stage (`"warm_up"` / `"boosting"` in `metrics.jsonl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Narrow baselines, four scales.
    WarmUp,
    /// Wide baselines, full resolution only, incremental pose and error-induced reconstructions.
    Boosting,
}

impl Stage {
    /// The stage of a paper epoch (boosting from epoch 10).
    pub fn of_paper_epoch(paper_epoch: f64) -> Self {
        if paper_epoch < PAPER_WARMUP_EPOCHS as f64 {
            Stage::WarmUp
        } else {
            Stage::Boosting
        }
    }

    /// The stage's largest monocular frame offset (Ω).
    pub fn max_offset(self, trimin: bool) -> usize {
        match (self, trimin) {
            (Stage::WarmUp, true) => WARMUP_MAX_OFFSET_TRIMIN,
            (Stage::WarmUp, false) => WARMUP_MAX_OFFSET_PLAIN,
            (Stage::Boosting, true) => BOOSTING_MAX_OFFSET_TRIMIN,
            (Stage::Boosting, false) => BOOSTING_MAX_OFFSET_PLAIN,
        }
    }
}

/// τ(paper epoch): the largest baseline `k·b` a sample may use. Evaluated with the code's
/// floating-point expression (`0.1 + 0.04*epoch`, `0.15*epoch - 0.9`) so integer epochs match it bit
/// for bit.
pub fn tau(paper_epoch: f64) -> f64 {
    match Stage::of_paper_epoch(paper_epoch) {
        Stage::WarmUp => WARMUP_TAU_START + WARMUP_TAU_SLOPE * paper_epoch,
        Stage::Boosting => BOOSTING_TAU_SLOPE * paper_epoch + BOOSTING_TAU_INTERCEPT,
    }
}

/// Maps run epochs onto paper epochs (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpochMap {
    warmup_epochs: usize,
    boosting_epochs: usize,
}

impl EpochMap {
    /// The paper's 10 + 10 epochs (identity map).
    pub fn paper() -> Self {
        Self::new(PAPER_WARMUP_EPOCHS, PAPER_BOOSTING_EPOCHS)
    }

    /// A run of `warmup_epochs` warm-up then `boosting_epochs` boosting epochs.
    pub fn new(warmup_epochs: usize, boosting_epochs: usize) -> Self {
        Self {
            warmup_epochs,
            boosting_epochs,
        }
    }

    /// Warm-up epochs of the run.
    pub fn warmup_epochs(&self) -> usize {
        self.warmup_epochs
    }

    /// Boosting epochs of the run.
    pub fn boosting_epochs(&self) -> usize {
        self.boosting_epochs
    }

    /// The stage of run epoch `epoch`.
    pub fn stage(&self, epoch: usize) -> Stage {
        if epoch < self.warmup_epochs {
            Stage::WarmUp
        } else {
            Stage::Boosting
        }
    }

    /// The paper epoch of run epoch `epoch` with `progress ∈ [0, 1)` of it done (pass 0 for the
    /// paper's per-epoch staircase). Epochs past the run's end extrapolate the boosting line.
    pub fn paper_epoch(&self, epoch: usize, progress: f64) -> f64 {
        let progress = progress.clamp(0.0, 1.0);
        match self.stage(epoch) {
            Stage::WarmUp => {
                PAPER_WARMUP_EPOCHS as f64 * (epoch as f64 + progress) / self.warmup_epochs as f64
            }
            Stage::Boosting => {
                let into = (epoch - self.warmup_epochs) as f64 + progress;
                PAPER_WARMUP_EPOCHS as f64
                    + PAPER_BOOSTING_EPOCHS as f64 * into / self.boosting_epochs.max(1) as f64
            }
        }
    }
}

/// MultiStepLR stepped at the start of each epoch (docs/reference.md §1.7), optionally with a
/// linear ramp over the run's first steps (a BaseBoost addition for training from scratch,
/// docs/decisions.md D24; none in the paper's configurations).
#[derive(Debug, Clone, PartialEq)]
pub struct LrSchedule {
    base: f64,
    milestones: Vec<usize>,
    gamma: f64,
    ramp_steps: usize,
}

impl LrSchedule {
    /// `base · gamma^#{m ∈ milestones : m ≤ epoch + 1}` for 0-indexed run epoch `epoch`.
    pub fn new(base: f64, milestones: Vec<usize>, gamma: f64) -> Self {
        Self {
            base,
            milestones,
            gamma,
            ramp_steps: 0,
        }
    }

    /// The same schedule with its rate ramped linearly over the first `steps` global steps:
    /// step `i` (0-based) trains at `(i + 1) / steps` of [`LrSchedule::lr`]. 0 is no ramp.
    pub fn with_ramp(mut self, steps: usize) -> Self {
        self.ramp_steps = steps;
        self
    }

    /// The paper's schedule: 1e-4, ×0.4 at [11, 13, 15, 16, 17, 18, 19].
    pub fn paper() -> Self {
        Self::new(PAPER_LR, PAPER_LR_MILESTONES.to_vec(), PAPER_LR_GAMMA)
    }

    /// Monodepth2's schedule: 1e-4, ×0.1 from 0-indexed epoch 14.
    pub fn md2() -> Self {
        Self::new(PAPER_LR, MD2_LR_MILESTONES.to_vec(), MD2_LR_GAMMA)
    }

    /// The base learning rate.
    pub fn base(&self) -> f64 {
        self.base
    }

    /// The learning rate during 0-indexed epoch `epoch` (a run starting at epoch 10, as
    /// `BaseBoostDepth_pre`, sees the pre-stepped value: 4e-5 for the paper schedule).
    pub fn lr(&self, epoch: usize) -> f64 {
        let decays = self.milestones.iter().filter(|&&m| m <= epoch + 1).count();
        self.base * self.gamma.powi(decays as i32)
    }

    /// The factor of the ramp at 0-based global step `step`: `min(1, (step + 1) / ramp_steps)`,
    /// 1 without a ramp.
    pub fn ramp(&self, step: usize) -> f64 {
        if self.ramp_steps == 0 {
            return 1.0;
        }
        ((step + 1) as f64 / self.ramp_steps as f64).min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300)
    }

    #[test]
    fn the_ramp_climbs_linearly_to_the_schedule_and_stays() {
        let s = LrSchedule::new(5e-4, vec![], 0.1).with_ramp(4);
        let f: Vec<f64> = (0..6).map(|i| s.ramp(i)).collect();
        assert_eq!(f, vec![0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
        assert_eq!(LrSchedule::paper().ramp(0), 1.0);
        assert_eq!(LrSchedule::paper().with_ramp(0), LrSchedule::paper());
    }

    #[test]
    fn lr_table_of_reference_1_7() {
        // 0-9 1e-4 | 10-11 4e-5 | 12-13 1.6e-5 | 14 6.4e-6 | 15 2.56e-6 | 16 1.02e-6 | 17 4.1e-7 | 18-19 1.64e-7
        let expected: [(std::ops::RangeInclusive<usize>, f64); 8] = [
            (0..=9, 1e-4),
            (10..=11, 4e-5),
            (12..=13, 1.6e-5),
            (14..=14, 6.4e-6),
            (15..=15, 2.56e-6),
            (16..=16, 1.024e-6),
            (17..=17, 4.096e-7),
            (18..=19, 1.6384e-7),
        ];
        let s = LrSchedule::paper();
        for (epochs, lr) in expected {
            for e in epochs {
                assert!(close(s.lr(e), lr, 1e-12), "epoch {e}: {} vs {lr}", s.lr(e));
            }
        }
        // The reference's rounded values (1.02e-6, 4.1e-7, 1.64e-7) to their printed precision.
        assert!(
            close(s.lr(16), 1.02e-6, 5e-3)
                && close(s.lr(17), 4.1e-7, 2e-3)
                && close(s.lr(19), 1.64e-7, 1e-3)
        );
    }

    #[test]
    fn md2_lr_drops_at_epoch_14() {
        let s = LrSchedule::md2();
        assert_eq!(s.lr(13), 1e-4);
        assert!(close(s.lr(14), 1e-5, 1e-12) && close(s.lr(19), 1e-5, 1e-12));
    }

    #[test]
    fn tau_matches_the_code_expressions() {
        // Warm-up 0.10..0.46, boosting 0.60..1.95 (docs/reference.md §1.3).
        for e in 0..10 {
            assert_eq!(tau(e as f64), 0.1 + 0.04 * e as f64);
        }
        for e in 10..20 {
            assert_eq!(tau(e as f64), 0.15 * e as f64 - 0.9);
        }
        assert!(close(tau(0.0), 0.10, 1e-12) && close(tau(9.0), 0.46, 1e-12));
        assert!(close(tau(10.0), 0.60, 1e-12) && close(tau(19.0), 1.95, 1e-12));
    }

    #[test]
    fn incremental_gate_tau_above_half_is_exactly_boosting() {
        // The code gates incremental pose on `tau > 0.5`; over paper epochs it equals the stage.
        for e in 0..20 {
            let p = e as f64;
            assert_eq!(
                tau(p) > 0.5,
                Stage::of_paper_epoch(p) == Stage::Boosting,
                "epoch {e}"
            );
        }
    }

    #[test]
    fn stage_offsets_and_scales() {
        assert_eq!(Stage::WarmUp.max_offset(true), 2);
        assert_eq!(Stage::WarmUp.max_offset(false), 1);
        assert_eq!(Stage::Boosting.max_offset(true), 7);
        assert_eq!(Stage::Boosting.max_offset(false), 5);
        assert_eq!(WARMUP_SCALES, [0, 1, 2, 3]);
        assert_eq!(BOOSTING_SCALES, [0]);
    }

    #[test]
    fn paper_map_is_identity_and_pre_starts_boosting() {
        let m = EpochMap::paper();
        for e in 0..20 {
            assert_eq!(m.paper_epoch(e, 0.0), e as f64);
            assert_eq!(
                m.stage(e),
                if e < 10 {
                    Stage::WarmUp
                } else {
                    Stage::Boosting
                }
            );
        }
        // _pre: epochs 10..19 only, first LR 4e-5.
        assert_eq!(m.stage(10), Stage::Boosting);
        assert!(close(LrSchedule::paper().lr(10), 4e-5, 1e-12));
    }

    #[test]
    fn compressed_map_spans_both_stages() {
        // 2 warm-up + 2 boosting epochs.
        let m = EpochMap::new(2, 2);
        assert_eq!(m.paper_epoch(0, 0.0), 0.0);
        assert_eq!(m.paper_epoch(1, 0.0), 5.0);
        assert_eq!(m.paper_epoch(1, 0.5), 7.5);
        assert_eq!(m.paper_epoch(2, 0.0), 10.0);
        assert_eq!(m.paper_epoch(3, 0.5), 17.5);
        assert_eq!(m.stage(1), Stage::WarmUp);
        assert_eq!(m.stage(2), Stage::Boosting);
        // Per-step τ stays below the boosting gate for the whole warm-up.
        assert!(tau(m.paper_epoch(1, 0.999)) < 0.5);
        assert!(close(tau(m.paper_epoch(2, 0.0)), 0.6, 1e-12));
        // All warm-up (the Monodepth2 rows): never boosting.
        let all = EpochMap::new(20, 0);
        assert_eq!(all.stage(19), Stage::WarmUp);
        assert_eq!(all.paper_epoch(10, 0.0), 5.0);
    }
}
