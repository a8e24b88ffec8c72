//! BaseBoostDepth's training method as pure, unit-tested logic (no tensors): what the trainer does
//! differently per epoch and per sample. One file per concept of the paper:
//!
//! - [`baselines`]: per-frame baselines `b` (read the five-column split; plan and compute `b = ‖t‖`).
//! - [`stages`]: warm-up / boosting, τ(epoch), the stage's largest offset, LR schedule, epoch remap.
//! - [`source_selection`]: per-sample `k` (largest `k·b ≤ τ`, random and sequence-end caps, stereo).
//! - [`tri_min`]: source sets and the candidates of the per-pixel minimum; Monodepth2 modes.
//! - [`incremental_pose`]: which pose-net pairs to run and how to compose them (direct,
//!   incremental both ways, partial), with an f64 reference executor.
//! - [`error_induced`]: when and for which sources error-induced reconstructions are added.
//! - [`Curriculum`] (`plan.rs`): built from a [`CurriculumConfig`] (what the method needs of a
//!   run; the trainer's TOML configuration reduces to it), it plans epochs and samples.
//!
//! The trainer's loop, in this crate's terms:
//!
//! ```
//! use curriculum::{Curriculum, CurriculumConfig, SampleContext, SequenceRoom};
//! use rand::SeedableRng;
//!
//! let curriculum = Curriculum::new(CurriculumConfig::default())?;
//! let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(42);
//! for epoch in curriculum.epochs().take(1) {
//!     let plan = curriculum.epoch_plan(epoch, 0.0); // stage, τ, scales, LR, pose mode
//!     let sample = SampleContext { baseline: Some(0.08), room: SequenceRoom::UNLIMITED, stereo_available: true };
//!     let s = curriculum.plan_sample(&plan, &sample, &mut rng)?;
//!     assert_eq!(s.selection.k, 1);               // 1·0.08 ≤ τ(0) = 0.1 < 2·0.08
//!     assert_eq!(s.sources.candidates.len(), 6);  // {+1, −1, s}: 3 identity + 3 reprojections
//!     let (frames, stereo) = s.sources.frames_to_load();
//!     assert_eq!((frames, stereo), (vec![-1, 0, 1], true));
//!     assert_eq!(s.pose.pairs().len(), 2);        // pose net on (−1, 0) and (0, 1)
//! }
//! # Ok::<(), curriculum::CurriculumError>(())
//! ```

#![forbid(unsafe_code)]
pub mod baselines;
mod error;
pub mod error_induced;
pub mod incremental_pose;
mod plan;
pub mod source_selection;
pub mod stages;
pub mod tri_min;

pub use baselines::{Baselines, FrameKey, Side};
pub use error::{BaselineProblem, CurriculumError, Result};
pub use incremental_pose::{
    PoseAlgebra, PoseFactor, PoseMode, PoseProgram, PoseStep, SamplePosePlan, execute,
};
pub use plan::{Curriculum, CurriculumConfig, EpochPlan, SampleContext, SamplePlan};
pub use source_selection::{Selection, SequenceRoom};
pub use stages::Stage;
pub use tri_min::{
    Candidate, CandidateKind, IdentityNoise, Source, SourceMode, SourceSet, SourcesName,
};
