//! The trainer's entry point: a [`Curriculum`] built from a [`CurriculumConfig`] answers, per epoch (or
//! step), "which stage, τ, scales, LR, pose mode" ([`EpochPlan`]) and, per sample, "which sources,
//! which candidates in the minimum, which pose-net pairs and how to compose them" ([`SamplePlan`]).

use std::ops::Range;

use rand::Rng;

use crate::error::{CurriculumError, Result};
use crate::error_induced::{ErrorInducedRule, PAPER_ALPHA};
use crate::incremental_pose::{PoseMode, SamplePosePlan, plan_pose};
use crate::source_selection::{
    RANDOM_CAP_PROBABILITY, Selection, SelectionRule, SequenceRoom, select_sources,
};
use crate::stages::{EpochMap, LrSchedule, Stage, tau};
use crate::tri_min::{IdentityNoise, Source, SourceMode, SourceSet, sources_for};

/// What the method needs to know of a run: the trainer's configuration reduces to this
/// (`train::config::TrainConfig::curriculum`). `Default` is the paper's full method (Table 1
/// row 8: 10 warm-up + 10 boosting epochs, all four contributions).
#[derive(Debug, Clone, PartialEq)]
pub struct CurriculumConfig {
    /// How sources are chosen: the curriculum (with or without tri-minimization) or a fixed
    /// Monodepth2 set.
    pub mode: SourceMode,
    /// Run epochs onto the paper's warm-up and boosting epochs.
    pub map: EpochMap,
    /// Learning rate per run epoch.
    pub lr: LrSchedule,
    /// When error-induced reconstructions are added, and their α.
    pub error_induced: ErrorInducedRule,
    /// Incremental pose in boosting.
    pub incremental: bool,
    /// Partial incremental pose (with `incremental`).
    pub partial: bool,
    /// Probability of the released code's random cap on `k`, if on.
    pub random_cap: Option<f64>,
    /// Use the stereo partner where the mode uses one.
    pub stereo: bool,
    /// How identity terms share their noise maps.
    pub identity_noise: IdentityNoise,
    /// Auto-masking: identity terms join the per-pixel minimum.
    pub automask: bool,
    /// Decoder scales of warm-up (and of the Monodepth2 modes).
    pub scales: Vec<usize>,
    /// Decoder scales of boosting.
    pub boosting_scales: Vec<usize>,
    /// Run epochs to train (`start_epoch..epochs`).
    pub epochs: Range<usize>,
    /// Evaluate τ at each step's fractional paper epoch, not once per epoch.
    pub tau_per_step: bool,
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        Self {
            mode: SourceMode::Curriculum { trimin: true },
            map: EpochMap::paper(),
            lr: LrSchedule::paper(),
            error_induced: ErrorInducedRule {
                enabled: true,
                alpha: PAPER_ALPHA,
                in_warmup: false,
            },
            incremental: true,
            partial: true,
            random_cap: Some(RANDOM_CAP_PROBABILITY),
            stereo: true,
            identity_noise: IdentityNoise::PerTerm,
            automask: true,
            scales: vec![0, 1, 2, 3],
            boosting_scales: vec![0],
            epochs: 0..20,
            tau_per_step: false,
        }
    }
}

/// The method of one run, ready to plan epochs and samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Curriculum {
    c: CurriculumConfig,
}

/// What holds for one epoch (or one step, with `tau_per_step`).
#[derive(Debug, Clone, PartialEq)]
pub struct EpochPlan {
    /// Run epoch (0-indexed).
    pub epoch: usize,
    /// The paper epoch it maps to (fractional with `tau_per_step`).
    pub paper_epoch: f64,
    /// Stage.
    pub stage: Stage,
    /// Threshold τ (curriculum modes).
    pub tau: f64,
    /// Largest monocular offset of the stage / mode.
    pub max_offset: usize,
    /// Active decoder scales; the loss is averaged over these.
    pub scales: Vec<usize>,
    /// Learning rate of the epoch.
    pub lr: f64,
    /// Pose composition (direct in warm-up).
    pub pose_mode: PoseMode,
    /// α when error-induced reconstructions are active.
    pub error_induced_alpha: Option<f64>,
    random_cap: Option<f64>,
}

impl EpochPlan {
    /// The per-sample selection rule of this epoch.
    pub fn selection_rule(&self) -> SelectionRule {
        SelectionRule {
            tau: self.tau,
            max_offset: self.max_offset,
            random_cap: self.random_cap,
        }
    }
}

/// What the plan needs to know about one training sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleContext {
    /// Its baseline `b` (required by the curriculum).
    pub baseline: Option<f64>,
    /// Frames that exist around it.
    pub room: SequenceRoom,
    /// Whether its stereo pair exists.
    pub stereo_available: bool,
}

/// Everything the trainer does differently for one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplePlan {
    /// The selected `k` and stereo use (`k` = largest |offset| in the fixed modes).
    pub selection: Selection,
    /// Sources and the candidates of the per-pixel minimum.
    pub sources: SourceSet,
    /// Pose-net pairs and compositions of the monocular sources.
    pub pose: SamplePosePlan,
}

impl Curriculum {
    /// Builds the curriculum; refuses settings the method cannot plan.
    pub fn new(config: CurriculumConfig) -> Result<Self> {
        if config.partial && !config.incremental {
            return Err(CurriculumError::Settings(
                "partial incremental pose needs incremental pose".into(),
            ));
        }
        if config.scales.is_empty() || config.boosting_scales.is_empty() {
            return Err(CurriculumError::Settings(
                "every stage needs at least one decoder scale".into(),
            ));
        }
        if config.epochs.is_empty() {
            return Err(CurriculumError::Settings(format!(
                "no epoch to train in {:?}",
                config.epochs
            )));
        }
        Ok(Self { c: config })
    }

    /// The run epochs to train (`start_epoch..epochs`).
    pub fn epochs(&self) -> Range<usize> {
        self.c.epochs.clone()
    }

    /// The source mode.
    pub fn mode(&self) -> &SourceMode {
        &self.c.mode
    }

    /// The plan of run epoch `epoch` with `progress ∈ [0, 1)` of it done (used only with
    /// `tau_per_step`; pass `step / steps_per_epoch`).
    pub fn epoch_plan(&self, epoch: usize, progress: f64) -> EpochPlan {
        let progress = if self.c.tau_per_step { progress } else { 0.0 };
        let paper_epoch = self.c.map.paper_epoch(epoch, progress);
        let stage = self.c.map.stage(epoch);
        let (max_offset, pose_mode) = match &self.c.mode {
            SourceMode::Curriculum { trimin } => {
                let pose_mode = match (stage, self.c.incremental, self.c.partial) {
                    (Stage::Boosting, true, true) => PoseMode::Partial,
                    (Stage::Boosting, true, false) => PoseMode::Incremental,
                    _ => PoseMode::Direct,
                };
                (stage.max_offset(*trimin), pose_mode)
            }
            fixed @ SourceMode::Fixed { .. } => (fixed.max_offset(0), PoseMode::Direct),
        };
        EpochPlan {
            epoch,
            paper_epoch,
            stage,
            tau: tau(paper_epoch),
            max_offset,
            scales: match stage {
                Stage::WarmUp => self.c.scales.clone(),
                Stage::Boosting => self.c.boosting_scales.clone(),
            },
            lr: self.c.lr.lr(epoch),
            pose_mode,
            error_induced_alpha: self.c.error_induced.alpha_in(stage),
            random_cap: self.c.random_cap,
        }
    }

    /// The factor of the learning-rate ramp at 0-based global step `step` (1 without a ramp):
    /// [`EpochPlan::lr`] times this is the step's rate.
    pub fn lr_ramp(&self, step: usize) -> f64 {
        self.c.lr.ramp(step)
    }

    /// Plans one sample. Draws from `rng` only in the curriculum mode with the random cap on
    /// (see [`crate::source_selection`]); call it for the samples of a batch in batch order.
    pub fn plan_sample<R: Rng + ?Sized>(
        &self,
        epoch: &EpochPlan,
        sample: &SampleContext,
        rng: &mut R,
    ) -> Result<SamplePlan> {
        let stereo_available = self.c.stereo && sample.stereo_available;
        let (selection, sources) = match &self.c.mode {
            SourceMode::Curriculum { .. } => {
                let b = sample.baseline.ok_or(CurriculumError::MissingBaseline)?;
                let sel = select_sources(
                    &epoch.selection_rule(),
                    b,
                    sample.room,
                    stereo_available,
                    rng,
                )?;
                (
                    sel,
                    sources_for(&self.c.mode, &sel, sample.room, stereo_available),
                )
            }
            SourceMode::Fixed { .. } => {
                let placeholder = Selection {
                    k: 0,
                    stereo: false,
                };
                let sources =
                    sources_for(&self.c.mode, &placeholder, sample.room, stereo_available);
                if sources.is_empty() {
                    return Err(CurriculumError::NoSourceFrames {
                        backward: sample.room.backward,
                        forward: sample.room.forward,
                    });
                }
                let k = sources
                    .iter()
                    .filter_map(|s| s.offset())
                    .map(|j| j.unsigned_abs() as usize)
                    .max();
                let sel = Selection {
                    k: k.unwrap_or(0),
                    stereo: sources.contains(&Source::Stereo),
                };
                (sel, sources)
            }
        };
        let alpha = epoch.error_induced_alpha;
        let noise = self.c.automask.then_some(self.c.identity_noise);
        let set = SourceSet::new(sources, alpha.is_some(), noise);
        let pose = plan_pose(&set.mono_offsets(), selection.k, epoch.pose_mode, alpha);
        Ok(SamplePlan {
            selection,
            sources: set,
            pose,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::incremental_pose::PoseKind;
    use crate::tri_min::CandidateKind;
    use rand::SeedableRng;
    use rand::rngs::Xoshiro256PlusPlus;

    fn ctx(b: f64) -> SampleContext {
        SampleContext {
            baseline: Some(b),
            room: SequenceRoom::UNLIMITED,
            stereo_available: true,
        }
    }

    #[test]
    fn full_method_epoch_plans() {
        let c = Curriculum::new(CurriculumConfig::default()).unwrap();
        assert_eq!(c.epochs(), 0..20);
        let e0 = c.epoch_plan(0, 0.7);
        assert_eq!(
            (e0.stage, e0.max_offset, e0.pose_mode),
            (Stage::WarmUp, 2, PoseMode::Direct)
        );
        assert_eq!(e0.tau, 0.1, "progress ignored without tau_per_step");
        assert_eq!(e0.scales, vec![0, 1, 2, 3]);
        assert_eq!(e0.error_induced_alpha, None);
        let e12 = c.epoch_plan(12, 0.0);
        assert_eq!(
            (e12.stage, e12.max_offset, e12.pose_mode),
            (Stage::Boosting, 7, PoseMode::Partial)
        );
        assert_eq!(e12.scales, vec![0]);
        assert_eq!(e12.error_induced_alpha, Some(5.5));
        assert!((e12.tau - 0.9).abs() < 1e-12 && (e12.lr - 1.6e-5).abs() < 1e-18);
    }

    #[test]
    fn boosting_sample_k7_has_18_candidates_and_chains() {
        let c = Curriculum::new(CurriculumConfig::default()).unwrap();
        let e = c.epoch_plan(19, 0.0);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        // Keep drawing until the random cap leaves k = 7 (b = 0.1: 7·0.1 ≤ 1.95).
        let plan = (0..50)
            .map(|_| c.plan_sample(&e, &ctx(0.1), &mut rng).unwrap())
            .find(|p| p.selection.k == 7)
            .unwrap();
        assert!(!plan.selection.stereo);
        assert_eq!(plan.sources.candidates.len(), 18);
        assert_eq!(plan.pose.source(5).unwrap().kind, PoseKind::Incremental);
        assert_eq!(plan.pose.source(-7).unwrap().kind, PoseKind::Partial);
        assert!(plan.pose.sources.iter().all(|s| s.error_induced.is_some()));
        assert_eq!(plan.sources.frames_to_load(), ((-7..=7).collect(), false));
    }

    #[test]
    fn a_mono_run_has_no_stereo_source_frame_or_candidate() {
        let c = Curriculum::new(CurriculumConfig {
            stereo: false,
            ..CurriculumConfig::default()
        })
        .unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        for (epoch, stereo_in_data) in [(0, true), (9, true), (0, false), (9, false)] {
            let e = c.epoch_plan(epoch, 0.0);
            let sample = SampleContext {
                stereo_available: stereo_in_data,
                ..ctx(0.2)
            };
            for _ in 0..20 {
                let plan = c.plan_sample(&e, &sample, &mut rng).unwrap();
                assert!(plan.selection.k >= 1, "k = 0 is stereo only");
                assert!(!plan.sources.sources.contains(&Source::Stereo));
                assert!(!plan.sources.frames_to_load().1, "no stereo frame loaded");
                // Tri-minimization keeps its monocular terms: 2 reprojections + 2 identities
                // per offset k, k − 1.
                assert_eq!(
                    plan.sources.candidates.len(),
                    4 * plan.selection.k.min(2),
                    "{:?}",
                    plan.sources.sources
                );
            }
        }
        // Stereo data with stereo on: the partner joins k = 1 and 2.
        let c = Curriculum::new(CurriculumConfig::default()).unwrap();
        let plan = c
            .plan_sample(&c.epoch_plan(0, 0.0), &ctx(0.2), &mut rng)
            .unwrap();
        assert!(plan.sources.sources.contains(&Source::Stereo));
    }

    #[test]
    fn warmup_sample_has_no_error_induced_terms() {
        let c = Curriculum::new(CurriculumConfig::default()).unwrap();
        let e = c.epoch_plan(9, 0.0);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let plan = c.plan_sample(&e, &ctx(0.2), &mut rng).unwrap();
        assert_eq!(
            plan.sources.candidates.len(),
            if plan.selection.k == 2 { 10 } else { 6 }
        );
        assert!(
            plan.sources
                .candidates
                .iter()
                .all(|c| c.kind != CandidateKind::ErrorInduced)
        );
        assert!(plan.pose.sources.iter().all(|s| s.kind == PoseKind::Direct));
        assert!(matches!(
            c.plan_sample(
                &e,
                &SampleContext {
                    baseline: None,
                    ..ctx(0.2)
                },
                &mut rng
            ),
            Err(CurriculumError::MissingBaseline)
        ));
    }

    #[test]
    fn md2_skip1_ignores_baselines_and_rng() {
        let c = Curriculum::new(CurriculumConfig {
            mode: SourceMode::md2_skip1(),
            map: EpochMap::new(20, 0),
            incremental: false,
            partial: false,
            error_induced: ErrorInducedRule {
                enabled: false,
                ..CurriculumConfig::default().error_induced
            },
            ..CurriculumConfig::default()
        })
        .unwrap();
        let e = c.epoch_plan(15, 0.0);
        assert_eq!(
            (e.stage, e.scales.clone(), e.pose_mode),
            (Stage::WarmUp, vec![0, 1, 2, 3], PoseMode::Direct)
        );
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let before = rng.clone();
        let p = c
            .plan_sample(
                &e,
                &SampleContext {
                    baseline: None,
                    ..ctx(0.0)
                },
                &mut rng,
            )
            .unwrap();
        assert_eq!(rng, before, "no draws");
        assert_eq!(
            p.sources.sources,
            vec![Source::Mono(-1), Source::Mono(1), Source::Stereo]
        );
        assert_eq!(p.sources.candidates.len(), 6);
        assert_eq!(p.selection, Selection { k: 1, stereo: true });
    }

    #[test]
    fn compressed_run_with_per_step_tau() {
        let c = Curriculum::new(CurriculumConfig {
            map: EpochMap::new(2, 2),
            lr: LrSchedule::new(1e-4, vec![3, 4], 0.4),
            epochs: 0..4,
            tau_per_step: true,
            ..CurriculumConfig::default()
        })
        .unwrap();
        let taus: Vec<f64> = [(0, 0.0), (1, 0.5), (2, 0.0), (3, 0.5)]
            .iter()
            .map(|&(e, p)| c.epoch_plan(e, p).tau)
            .collect();
        let expected = [0.1, 0.1 + 0.04 * 7.5, 0.6, 0.15 * 17.5 - 0.9];
        for (t, x) in taus.iter().zip(expected) {
            assert!((t - x).abs() < 1e-12, "{taus:?}");
        }
        assert_eq!(c.epoch_plan(2, 0.0).pose_mode, PoseMode::Partial);
        let lrs: Vec<f64> = (0..4).map(|e| c.epoch_plan(e, 0.0).lr).collect();
        assert!(
            (lrs[1] - 1e-4).abs() < 1e-18
                && (lrs[2] - 4e-5).abs() < 1e-18
                && (lrs[3] - 1.6e-5).abs() < 1e-18
        );
    }
}
