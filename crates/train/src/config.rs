//! The training configuration (`configs/*.toml`): method switches, model, data, schedule, loss and
//! run settings, with defaults, validation and TOML loading.
//!
//! `TrainConfig::default()` is the paper's full BaseBoostDepth from scratch (ablation row 8: 640×192,
//! batch 12, 20 epochs, all four contributions) reading the synthetic world. Every field may be left
//! out of a TOML file and takes that default; unknown keys are an error.
//!
//! The Monodepth2 rows use `sources = "md2_*"`: one stage with the warm-up `scales` for every epoch
//! (no curriculum, `warmup_epochs` ignored) and, in the configs, Monodepth2's own LR schedule.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use curriculum::error_induced::{ErrorInducedRule, PAPER_ALPHA};
use curriculum::source_selection::RANDOM_CAP_PROBABILITY;
use curriculum::stages::{EpochMap, LrSchedule, PAPER_LR, PAPER_LR_GAMMA, PAPER_LR_MILESTONES};
use curriculum::tri_min::{IdentityNoise, SourceMode};
use curriculum::{CurriculumConfig, SourcesName};
use data::ColorJitter;
use model::Backbone;

use model::{MAX_SCALE, input_side_problem};

/// Errors of reading, writing and checking a configuration; each names the file or field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The config file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema.
    #[error("{path}: {source}")]
    Parse {
        /// The config file.
        path: PathBuf,
        /// The TOML error (it carries line and column).
        #[source]
        source: Box<toml::de::Error>,
    },
    /// The config could not be serialised to TOML.
    #[error("config `{name}` cannot be written as TOML: {source}")]
    Write {
        /// The config's name.
        name: String,
        /// The TOML error.
        #[source]
        source: toml::ser::Error,
    },
    /// A value violates a rule.
    #[error("{origin}: `{field}` {problem}")]
    Invalid {
        /// The config file, or `<in-memory config>`.
        origin: String,
        /// The offending field, as `section.key`.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

/// Result of this module.
pub type Result<T> = std::result::Result<T, ConfigError>;

/// The widest ResNet a configuration may ask for: 8x ResNet-18's 64 channels. Past it the
/// networks would not fit in memory anyway, and a typo must not abort allocating hundreds of GB.
pub const MAX_BASE_WIDTH: usize = 512;

/// Why `name` cannot name a run folder (`runs/<name>`), if it cannot: it must be one plain path
/// component, so a run is never written outside `runs/`.
fn run_name_problem(name: &str) -> Option<String> {
    let plain = !name.is_empty()
        && name != "."
        && name != ".."
        && !name.contains(['/', '\\', '\0'])
        && !name.starts_with('.');
    (!plain).then(|| {
        format!("{name:?} must be a plain folder name (no path separators, not starting with '.')")
    })
}

/// What [`ConfigError::Invalid`] names when a config did not come from a file.
const IN_MEMORY: &str = "<in-memory config>";

/// Optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Optimizer {
    /// Adam, no weight decay (ResNet-18 runs).
    #[default]
    Adam,
    /// AdamW (the MonoViT branch, weight decay 0.01).
    Adamw,
}

/// Which dataset layout to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DatasetKind {
    /// The generated synthetic driving world (KITTI layout, exact ground truth).
    #[default]
    Synthetic,
    /// KITTI raw.
    Kitti,
}

/// The paper's contributions and their switches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MethodConfig {
    /// Source-frame mode: `curriculum` or a Monodepth2 mode.
    pub sources: SourcesName,
    /// Use the stereo pair where the mode uses one (and the data has it).
    pub stereo: bool,
    /// Tri-minimization (curriculum only).
    pub trimin: bool,
    /// Incremental pose in boosting (curriculum only).
    pub incremental: bool,
    /// Partial incremental pose (needs `incremental`).
    pub partial_incremental: bool,
    /// Error-induced reconstructions (curriculum only).
    pub error_induced: bool,
    /// α of the error-induced pose (translation / α).
    pub error_induced_alpha: f64,
    /// Error-induced reconstructions also in warm-up (the released code's behaviour).
    pub error_induced_in_warmup: bool,
    /// The code's random cap on `k` (probability `random_cap_probability`, cap `7 − U{1..6}`).
    pub random_cap: bool,
    /// Probability of the random cap.
    pub random_cap_probability: f64,
    /// Auto-mask noise per identity term or per target.
    pub identity_noise: IdentityNoise,
    /// Colour-jitter sharing.
    pub color_jitter: ColorJitter,
}

impl Default for MethodConfig {
    fn default() -> Self {
        Self {
            sources: SourcesName::Curriculum,
            stereo: true,
            trimin: true,
            incremental: true,
            partial_incremental: true,
            error_induced: true,
            error_induced_alpha: PAPER_ALPHA,
            error_induced_in_warmup: false,
            random_cap: true,
            random_cap_probability: RANDOM_CAP_PROBABILITY,
            identity_noise: IdentityNoise::PerTerm,
            color_jitter: ColorJitter::PerSample,
        }
    }
}

/// Networks and their initial weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Depth backbone.
    pub backbone: Backbone,
    /// ResNet width (64 = the real ResNet-18; smaller keeps the topology for quick runs/tests).
    pub base_width: usize,
    /// ImageNet ResNet-18 weights (torchvision) for the ResNet encoders (depth and pose); none =
    /// random initialisation.
    pub imagenet_weights: Option<PathBuf>,
    /// ImageNet MPViT-small weights (`mpvit_small.pth`) for the MonoViT depth encoder.
    pub mpvit_imagenet_weights: Option<PathBuf>,
    /// Trained weights to start from (`BaseBoostDepth_pre`: Monodepth2 mono+stereo 640×192).
    pub init_weights: Option<PathBuf>,
    /// Depth in metres the fresh depth network starts at: the four disparity heads' biases are
    /// set so that the sigmoid gives this depth for a zero input (none: PyTorch's default bias
    /// init, where the sigmoid starts near 0.5, about 0.2 m with the default depth range;
    /// docs/decisions.md D25). Loaded weights replace it.
    pub init_depth: Option<f64>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            backbone: Backbone::default(),
            base_width: 64,
            imagenet_weights: None,
            mpvit_imagenet_weights: None,
            init_weights: None,
            init_depth: None,
        }
    }
}

/// Where the images are and how big the network input is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// Dataset layout.
    pub dataset: DatasetKind,
    /// Dataset root (KITTI raw root or the synthetic world's folder).
    pub root: PathBuf,
    /// Training split; the curriculum needs its five-column form with baselines.
    pub train_split: PathBuf,
    /// Validation split (scored after every epoch).
    pub val_split: PathBuf,
    /// Test split scored once at the end of `baseboost train` (none: no end-of-run test). For KITTI
    /// the Eigen test split (`splits/eigen/test_files.txt`, velodyne ground truth).
    pub test_split: Option<PathBuf>,
    /// Network input width (multiple of 32).
    pub width: usize,
    /// Network input height (multiple of 32).
    pub height: usize,
    /// Horizontal flip and colour jitter, each with p = 0.5.
    pub augment: bool,
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            dataset: DatasetKind::Synthetic,
            root: PathBuf::from("data/synthetic"),
            train_split: PathBuf::from("data/synthetic/splits/train_files_baselines.txt"),
            val_split: PathBuf::from("data/synthetic/splits/val_files.txt"),
            test_split: None,
            width: 640,
            height: 192,
            augment: true,
        }
    }
}

/// Epochs, stages, learning rate and scales.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Total run epochs (the last epoch is `epochs − 1`).
    pub epochs: usize,
    /// Run epochs of warm-up; the rest is boosting (curriculum only). The curriculum maps run epochs
    /// onto the paper's 10 + 10 (see [`curriculum::stages`]).
    pub warmup_epochs: usize,
    /// First epoch to run: 10 for `BaseBoostDepth_pre` (boosting only, from `model.init_weights`).
    pub start_epoch: usize,
    /// Evaluate τ at the step's fractional paper epoch instead of once per epoch (for short runs).
    pub tau_per_step: bool,
    /// Optimiser.
    pub optimizer: Optimizer,
    /// Base learning rate.
    pub learning_rate: f64,
    /// Encoder learning rate if different (MonoViT: 5e-5).
    pub encoder_learning_rate: Option<f64>,
    /// Weight decay (AdamW).
    pub weight_decay: f64,
    /// Adam's ε: PyTorch's 1e-8, as the paper, Monodepth2 and MonoViT train with.
    pub adam_epsilon: f64,
    /// MultiStepLR milestones in run epochs (scheduler counter after the start-of-epoch step).
    pub lr_milestones: Vec<usize>,
    /// LR factor at each milestone.
    pub lr_gamma: f64,
    /// Ramp the learning rate linearly from `1/n` of its value to all of it over the run's first
    /// `n` global steps (0: no ramp, as the paper). Training from scratch, this keeps the first
    /// Adam steps from saturating the depth sigmoid (docs/decisions.md D24).
    pub lr_ramp_steps: usize,
    /// Scales of warm-up (and of every epoch in the Monodepth2 modes).
    pub scales: Vec<usize>,
    /// Scales of boosting.
    pub boosting_scales: Vec<usize>,
    /// Stop an epoch after this many steps (short runs); none = a full pass.
    pub max_steps_per_epoch: Option<usize>,
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self {
            epochs: 20,
            warmup_epochs: 10,
            start_epoch: 0,
            tau_per_step: false,
            optimizer: Optimizer::Adam,
            learning_rate: PAPER_LR,
            encoder_learning_rate: None,
            weight_decay: 0.0,
            adam_epsilon: 1e-8,
            lr_milestones: PAPER_LR_MILESTONES.to_vec(),
            lr_gamma: PAPER_LR_GAMMA,
            lr_ramp_steps: 0,
            scales: vec![0, 1, 2, 3],
            boosting_scales: vec![0],
            max_steps_per_epoch: None,
        }
    }
}

/// Loss weights and the depth range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossConfig {
    /// Edge-aware smoothness weight λ (divided by 2^scale).
    pub smoothness: f64,
    /// Nearest depth of `disp_to_depth`.
    pub min_depth: f64,
    /// Farthest depth of `disp_to_depth`.
    pub max_depth: f64,
    /// Monodepth2 auto-masking (identity terms in the minimum).
    pub automask: bool,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self {
            smoothness: 1e-3,
            min_depth: 0.1,
            max_depth: 100.0,
            automask: true,
        }
    }
}

/// Batch, seed and checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Samples per step.
    pub batch_size: usize,
    /// Seed of every random choice (init, shuffling, augmentation, curriculum caps, noise).
    pub seed: u64,
    /// Also checkpoint every this many steps (always at the end of each epoch).
    pub checkpoint_every_steps: Option<usize>,
    /// Keep only this many checkpoints, the latest ones (none: keep every one). At least 2, so
    /// a resume can fall back past a torn latest checkpoint.
    pub keep_checkpoints: Option<usize>,
    /// Images of the validation split scored after each epoch, the first ones in split order
    /// (none: the whole split, the default).
    pub val_images: Option<usize>,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            batch_size: 12,
            seed: 42,
            checkpoint_every_steps: Some(1700),
            keep_checkpoints: None,
            val_images: None,
        }
    }
}

/// A complete training configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Run name (the ablation row).
    pub name: String,
    /// Method switches.
    pub method: MethodConfig,
    /// Networks.
    pub model: ModelConfig,
    /// Data.
    pub data: DataConfig,
    /// Schedule.
    pub schedule: ScheduleConfig,
    /// Loss.
    pub loss: LossConfig,
    /// Run.
    pub run: RunConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            name: "bbd_full".to_string(),
            method: MethodConfig::default(),
            model: ModelConfig::default(),
            data: DataConfig::default(),
            schedule: ScheduleConfig::default(),
            loss: LossConfig::default(),
            run: RunConfig::default(),
        }
    }
}

/// A broken rule: the field and what is wrong with it.
type Violation = (&'static str, String);

/// The outcome of one group of rules.
type Checked = std::result::Result<(), Violation>;

/// A broken rule (the checks read `return bad(field, problem)`).
fn bad(field: &'static str, problem: String) -> Checked {
    Err((field, problem))
}

impl TrainConfig {
    /// Reads, parses and validates a TOML config; errors name the file.
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_with(path, &[])
    }

    /// Reads `path` with `overrides` applied ([`TrainConfig::from_toml_str_with`]).
    pub fn load_with(path: &Path, overrides: &[crate::Override]) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str_with(&text, path, overrides)
    }

    /// Parses and validates TOML text; `origin` names the file in errors.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self> {
        let parse_error = |source| ConfigError::Parse {
            path: origin.to_path_buf(),
            source: Box::new(source),
        };
        // Every key has a default, so an empty file is a valid config: the paper's whole
        // schedule at 640x192, which is never what an empty file meant.
        if toml::from_str::<toml::Table>(text)
            .map_err(parse_error)?
            .is_empty()
        {
            return Err(ConfigError::Invalid {
                origin: origin.display().to_string(),
                field: "name",
                problem: "is not set, nor is any other key: an empty file would train the paper's \
                          full 20-epoch schedule at 640x192; start from `baseboost train \
                          --print-config` (configs/default.toml)"
                    .into(),
            });
        }
        let cfg: TrainConfig = toml::from_str(text).map_err(parse_error)?;
        cfg.check(&origin.display().to_string())?;
        Ok(cfg)
    }

    /// The config as TOML (what a run folder stores).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|source| ConfigError::Write {
            name: self.name.clone(),
            source,
        })
    }

    /// Checks every rule; the first violation is returned.
    pub fn validate(&self) -> Result<()> {
        self.check(IN_MEMORY)
    }

    fn check(&self, origin: &str) -> Result<()> {
        self.check_method()
            .and_then(|()| self.check_model())
            .and_then(|()| self.check_name_and_validation())
            .and_then(|()| self.check_data())
            .and_then(|()| self.check_schedule())
            .and_then(|()| self.check_loss())
            .and_then(|()| self.check_run())
            .map_err(|(field, problem)| ConfigError::Invalid {
                origin: origin.to_string(),
                field,
                problem,
            })
    }

    /// The method's switches: what needs the curriculum, and their numbers.
    fn check_method(&self) -> Checked {
        let m = &self.method;
        if m.sources != SourcesName::Curriculum {
            for (on, field) in [
                (m.trimin, "method.trimin"),
                (m.incremental, "method.incremental"),
                (m.partial_incremental, "method.partial_incremental"),
                (m.error_induced, "method.error_induced"),
            ] {
                if on {
                    return bad(
                        field,
                        format!("needs sources = \"curriculum\", not {:?}", m.sources),
                    );
                }
            }
        }
        if m.partial_incremental && !m.incremental {
            return bad(
                "method.partial_incremental",
                "needs method.incremental = true".into(),
            );
        }
        if !(m.error_induced_alpha.is_finite() && m.error_induced_alpha > 0.0) {
            return bad(
                "method.error_induced_alpha",
                format!("must be > 0, got {}", m.error_induced_alpha),
            );
        }
        if !(0.0..=1.0).contains(&m.random_cap_probability) {
            return bad(
                "method.random_cap_probability",
                format!("must be in [0, 1], got {}", m.random_cap_probability),
            );
        }
        Ok(())
    }

    /// The network: its width and starting depth.
    fn check_model(&self) -> Checked {
        let l = &self.loss;
        if !(1..=MAX_BASE_WIDTH).contains(&self.model.base_width) {
            return bad(
                "model.base_width",
                format!(
                    "must be in 1..={MAX_BASE_WIDTH} (64 is ResNet-18), got {}",
                    self.model.base_width
                ),
            );
        }
        if let Some(d) = self.model.init_depth
            && !(d.is_finite() && d > l.min_depth && d < l.max_depth)
        {
            return bad(
                "model.init_depth",
                format!(
                    "must lie strictly between loss.min_depth {} and loss.max_depth {}, got {d}",
                    l.min_depth, l.max_depth
                ),
            );
        }
        Ok(())
    }

    /// The run's name (a folder name) and the validation size.
    fn check_name_and_validation(&self) -> Checked {
        let r = &self.run;
        if let Some(problem) = run_name_problem(&self.name) {
            return bad("name", problem);
        }
        if r.val_images == Some(0) {
            return bad(
                "run.val_images",
                "must be at least 1 when set (leave it out for the whole split)".into(),
            );
        }
        Ok(())
    }

    /// The input size.
    fn check_data(&self) -> Checked {
        let d = &self.data;
        for (v, field) in [(d.width, "data.width"), (d.height, "data.height")] {
            if let Some(problem) = input_side_problem(v) {
                return bad(field, problem);
            }
        }
        Ok(())
    }

    /// Epochs, stages, learning rates and scales.
    fn check_schedule(&self) -> Checked {
        let s = &self.schedule;
        if s.epochs == 0 {
            return bad("schedule.epochs", "must be at least 1".into());
        }
        if s.warmup_epochs > s.epochs {
            return bad(
                "schedule.warmup_epochs",
                format!("{} exceeds schedule.epochs = {}", s.warmup_epochs, s.epochs),
            );
        }
        if s.start_epoch >= s.epochs {
            return bad(
                "schedule.start_epoch",
                format!(
                    "{} leaves nothing to train (epochs = {})",
                    s.start_epoch, s.epochs
                ),
            );
        }
        if s.start_epoch > 0 && self.model.init_weights.is_none() {
            return bad(
                "schedule.start_epoch",
                "> 0 boosts given weights: set model.init_weights (use --resume to continue a run)"
                    .into(),
            );
        }
        self.check_rates()?;
        if s.lr_milestones.first() == Some(&0) || s.lr_milestones.windows(2).any(|w| w[0] >= w[1]) {
            return bad(
                "schedule.lr_milestones",
                format!(
                    "must be strictly increasing and ≥ 1, got {:?}",
                    s.lr_milestones
                ),
            );
        }
        for (scales, field) in [
            (&s.scales, "schedule.scales"),
            (&s.boosting_scales, "schedule.boosting_scales"),
        ] {
            if scales.first() != Some(&0)
                || scales.windows(2).any(|w| w[0] >= w[1])
                || scales.iter().any(|&x| x > MAX_SCALE)
            {
                return bad(
                    field,
                    format!(
                        "must be strictly increasing from 0, each ≤ {MAX_SCALE}, got {scales:?}"
                    ),
                );
            }
        }
        if s.max_steps_per_epoch == Some(0) {
            return bad(
                "schedule.max_steps_per_epoch",
                "must be at least 1 when set".into(),
            );
        }
        Ok(())
    }

    /// The learning rates, the optimizer's constants and the decay factor.
    fn check_rates(&self) -> Checked {
        let s = &self.schedule;
        if !(s.learning_rate.is_finite() && s.learning_rate > 0.0) {
            return bad(
                "schedule.learning_rate",
                format!("must be > 0, got {}", s.learning_rate),
            );
        }
        if let Some(lr) = s.encoder_learning_rate
            && !(lr.is_finite() && lr > 0.0)
        {
            return bad(
                "schedule.encoder_learning_rate",
                format!("must be > 0, got {lr}"),
            );
        }
        if !(s.weight_decay.is_finite() && s.weight_decay >= 0.0) {
            return bad(
                "schedule.weight_decay",
                format!("must be ≥ 0, got {}", s.weight_decay),
            );
        }
        if !(s.adam_epsilon.is_finite() && s.adam_epsilon > 0.0) {
            return bad(
                "schedule.adam_epsilon",
                format!("must be > 0, got {}", s.adam_epsilon),
            );
        }
        if !(s.lr_gamma > 0.0 && s.lr_gamma <= 1.0) {
            return bad(
                "schedule.lr_gamma",
                format!("must be in (0, 1], got {}", s.lr_gamma),
            );
        }
        Ok(())
    }

    /// The loss weights and the depth range.
    fn check_loss(&self) -> Checked {
        let l = &self.loss;
        if !(l.smoothness.is_finite() && l.smoothness >= 0.0) {
            return bad(
                "loss.smoothness",
                format!("must be ≥ 0, got {}", l.smoothness),
            );
        }
        if !(l.min_depth > 0.0 && l.min_depth < l.max_depth && l.max_depth.is_finite()) {
            return bad(
                "loss.min_depth",
                format!(
                    "need 0 < min_depth < max_depth, got {} and {}",
                    l.min_depth, l.max_depth
                ),
            );
        }
        Ok(())
    }

    /// Batch size and checkpoints.
    fn check_run(&self) -> Checked {
        let r = &self.run;
        if r.batch_size == 0 {
            return bad("run.batch_size", "must be at least 1".into());
        }
        if r.checkpoint_every_steps == Some(0) {
            return bad(
                "run.checkpoint_every_steps",
                "must be at least 1 when set".into(),
            );
        }
        if r.keep_checkpoints.is_some_and(|k| k < 2) {
            return bad(
                "run.keep_checkpoints",
                "must be at least 2 when set (a resume falls back to the one before the latest)"
                    .into(),
            );
        }
        Ok(())
    }

    /// The source mode the switches describe.
    pub fn source_mode(&self) -> SourceMode {
        self.method
            .sources
            .mode(self.method.trimin, self.method.stereo)
    }

    /// Run epochs → paper epochs (the Monodepth2 modes are all warm-up).
    pub fn epoch_map(&self) -> EpochMap {
        let s = &self.schedule;
        match self.method.sources {
            SourcesName::Curriculum => EpochMap::new(s.warmup_epochs, s.epochs - s.warmup_epochs),
            _ => EpochMap::new(s.epochs, 0),
        }
    }

    /// The learning-rate schedule.
    pub fn lr_schedule(&self) -> LrSchedule {
        let s = &self.schedule;
        LrSchedule::new(s.learning_rate, s.lr_milestones.clone(), s.lr_gamma)
            .with_ramp(s.lr_ramp_steps)
    }

    /// The error-induced rule.
    pub fn error_induced_rule(&self) -> ErrorInducedRule {
        ErrorInducedRule {
            enabled: self.method.error_induced,
            alpha: self.method.error_induced_alpha,
            in_warmup: self.method.error_induced_in_warmup,
        }
    }

    /// Probability of the random cap, if on.
    pub fn random_cap(&self) -> Option<f64> {
        self.method
            .random_cap
            .then_some(self.method.random_cap_probability)
    }

    /// What the method needs of this run (the config is validated first).
    pub fn curriculum(&self) -> Result<CurriculumConfig> {
        self.validate()?;
        let s = &self.schedule;
        Ok(CurriculumConfig {
            mode: self.source_mode(),
            map: self.epoch_map(),
            lr: self.lr_schedule(),
            error_induced: self.error_induced_rule(),
            incremental: self.method.incremental,
            partial: self.method.partial_incremental,
            random_cap: self.random_cap(),
            stereo: self.method.stereo,
            identity_noise: self.method.identity_noise,
            automask: self.loss.automask,
            scales: s.scales.clone(),
            boosting_scales: s.boosting_scales.clone(),
            epochs: s.start_epoch..s.epochs,
            tau_per_step: s.tau_per_step,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use curriculum::Stage;

    const CONFIGS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");

    fn load(name: &str) -> TrainConfig {
        TrainConfig::load(&Path::new(CONFIGS).join(format!("{name}.toml"))).unwrap()
    }

    #[test]
    fn widths_names_and_validation_sizes_out_of_range_are_refused_by_field() {
        let base = load("md2_skip1").to_toml().unwrap();
        for (from, to, field) in [
            ("base_width = 64", "base_width = 0", "model.base_width"),
            ("base_width = 64", "base_width = 100000", "model.base_width"),
            ("name = \"md2_skip1\"", "name = \"../x\"", "name"),
            ("name = \"md2_skip1\"", "name = \"/abs/run\"", "name"),
            ("name = \"md2_skip1\"", "name = \"\"", "name"),
            ("[run]\n", "[run]\nval_images = 0\n", "run.val_images"),
        ] {
            assert!(base.contains(from), "{from} not in the config");
            let text = base.replacen(from, to, 1);
            let err = TrainConfig::from_toml_str(&text, Path::new("x.toml")).unwrap_err();
            let msg = err.to_string();
            assert!(msg.contains("x.toml") && msg.contains(field), "{to}: {msg}");
        }
    }

    #[test]
    fn every_file_in_configs_loads_and_validates() {
        let mut names: Vec<String> = std::fs::read_dir(CONFIGS)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .map(|p| {
                let cfg = TrainConfig::load(&p).unwrap_or_else(|e| panic!("{e}"));
                let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
                if stem != "default" {
                    assert_eq!(cfg.name, stem, "{}: name must match the file", p.display());
                }
                stem
            })
            .collect();
        names.sort();
        let expected = [
            "bbd_c",
            "bbd_c_tri",
            "bbd_c_tri_incr",
            "bbd_c_tri_partial",
            "bbd_full",
            "bbd_pre",
            "bbd_pre_monovit",
            "default",
            "default_md2_skip1",
            "md2_skip1",
            "md2_skip4",
            "md2_wide4",
        ];
        assert_eq!(names, expected);
    }

    #[test]
    fn ablation_rows_match_table_1() {
        // (file, sources, tri, incr, partial, err, pre) = Table 1 rows 1-9.
        use SourcesName::*;
        let rows = [
            ("md2_skip1", Md2Skip1, false, false, false, false, false),
            ("md2_skip4", Md2Skip4, false, false, false, false, false),
            ("md2_wide4", Md2Wide4, false, false, false, false, false),
            ("bbd_c", Curriculum, false, false, false, false, false),
            ("bbd_c_tri", Curriculum, true, false, false, false, false),
            (
                "bbd_c_tri_incr",
                Curriculum,
                true,
                true,
                false,
                false,
                false,
            ),
            (
                "bbd_c_tri_partial",
                Curriculum,
                true,
                true,
                true,
                false,
                false,
            ),
            ("bbd_full", Curriculum, true, true, true, true, false),
            ("bbd_pre", Curriculum, true, true, true, true, true),
        ];
        for (name, sources, tri, incr, partial, err, pre) in rows {
            let c = load(name);
            let m = &c.method;
            assert_eq!(
                (
                    m.sources,
                    m.trimin,
                    m.incremental,
                    m.partial_incremental,
                    m.error_induced
                ),
                (sources, tri, incr, partial, err),
                "{name}"
            );
            assert_eq!(c.schedule.start_epoch == 10, pre, "{name}");
            assert_eq!(c.model.init_weights.is_some(), pre, "{name}");
            // Paper settings.
            assert_eq!(
                (
                    c.data.width,
                    c.data.height,
                    c.run.batch_size,
                    c.schedule.epochs
                ),
                (640, 192, 12, 20)
            );
            assert_eq!(c.data.dataset, DatasetKind::Kitti, "{name}");
            assert_eq!(c.loss, LossConfig::default(), "{name}");
            assert_eq!(c.method.error_induced_alpha, 5.5);
            if sources == Curriculum {
                assert_eq!(c.lr_schedule(), LrSchedule::paper(), "{name}");
                assert_eq!(c.epoch_map(), EpochMap::paper(), "{name}");
            } else {
                assert_eq!(c.lr_schedule(), LrSchedule::md2(), "{name}");
                assert_eq!(c.epoch_map().stage(19), Stage::WarmUp, "{name}");
            }
        }
        assert_eq!(load("md2_skip1").source_mode(), SourceMode::md2_skip1());
        assert_eq!(load("md2_wide4").source_mode(), SourceMode::md2_wide4());
    }

    #[test]
    fn default_toml_is_row_7_scaled_down() {
        let small = load("default");
        let row7 = load("bbd_c_tri_partial");
        let full = load("bbd_full");
        assert_eq!(
            small.method, row7.method,
            "same method switches as bbd_c_tri_partial"
        );
        // Only the error-induced reconstructions separate it from the full method.
        let mut with_ei = small.method.clone();
        with_ei.error_induced = true;
        assert_eq!(with_ei, full.method);
        assert_eq!(small.data.dataset, DatasetKind::Synthetic);
        assert!(small.data.width * small.data.height <= 192 * 64);
        assert!((4..=6).contains(&small.run.batch_size));
        assert_eq!(small.loss, full.loss);
        let map = small.epoch_map();
        assert!(
            map.warmup_epochs() >= 1 && map.boosting_epochs() >= 1,
            "spans warm-up then boosting"
        );
        assert_eq!(map.stage(0), Stage::WarmUp);
        assert_eq!(map.stage(small.schedule.epochs - 1), Stage::Boosting);
        assert!(small.schedule.tau_per_step);
    }

    /// The Monodepth2 baseline of the default run's report is trained like the default: same
    /// networks, data, loss, batch, seed and checkpoint policy, and the same learning rates.
    #[test]
    fn default_md2_skip1_trains_like_the_default() {
        let (bbd, md2) = (load("default"), load("default_md2_skip1"));
        assert_eq!(md2.model, bbd.model);
        assert_eq!(md2.data, bbd.data);
        assert_eq!(md2.loss, bbd.loss);
        assert_eq!(md2.run, bbd.run);
        let (a, b) = (&md2.schedule, &bbd.schedule);
        assert_eq!(
            (a.epochs, a.learning_rate, a.lr_gamma),
            (b.epochs, b.learning_rate, b.lr_gamma)
        );
        assert_eq!(a.lr_milestones, b.lr_milestones);
    }

    #[test]
    fn default_struct_is_bbd_full_on_synthetic_data() {
        let d = TrainConfig::default();
        d.validate().unwrap();
        let full = load("bbd_full");
        assert_eq!(d.method, full.method);
        assert_eq!(d.schedule, full.schedule);
        assert_eq!(d.loss, full.loss);
        assert_eq!(d.data.dataset, DatasetKind::Synthetic);
    }

    #[test]
    fn the_default_config_is_the_default_curriculum() {
        assert_eq!(
            TrainConfig::default().curriculum().unwrap(),
            CurriculumConfig::default()
        );
    }

    #[test]
    fn toml_round_trip() {
        for name in ["default", "bbd_pre", "md2_skip4"] {
            let c = load(name);
            let text = c.to_toml().unwrap();
            let back = TrainConfig::from_toml_str(&text, Path::new("roundtrip.toml")).unwrap();
            assert_eq!(back, c, "{name}");
        }
    }

    fn invalid(text: &str) -> (&'static str, String) {
        match TrainConfig::from_toml_str(text, Path::new("configs/bad.toml")) {
            Err(ConfigError::Invalid {
                origin,
                field,
                problem,
            }) => {
                assert_eq!(origin, "configs/bad.toml");
                (field, problem)
            }
            other => panic!("expected an invalid config, got {other:?}"),
        }
    }

    #[test]
    fn validation_rules() {
        assert_eq!(invalid("[data]\nheight = 100").0, "data.height");
        assert_eq!(
            invalid("[method]\nincremental = false").0,
            "method.partial_incremental"
        );
        assert_eq!(
            invalid("[method]\nsources = \"md2_skip1\"").0,
            "method.trimin"
        );
        assert_eq!(
            invalid("[method]\nerror_induced_alpha = 0.0").0,
            "method.error_induced_alpha"
        );
        assert_eq!(
            invalid("[method]\nrandom_cap_probability = 1.5").0,
            "method.random_cap_probability"
        );
        assert_eq!(
            invalid("[schedule]\nwarmup_epochs = 30").0,
            "schedule.warmup_epochs"
        );
        assert_eq!(
            invalid("[schedule]\nstart_epoch = 10").0,
            "schedule.start_epoch"
        );
        assert_eq!(
            invalid("[schedule]\nlr_milestones = [11, 11]").0,
            "schedule.lr_milestones"
        );
        assert_eq!(invalid("[schedule]\nscales = [1, 2]").0, "schedule.scales");
        assert_eq!(
            invalid("[schedule]\nboosting_scales = [0, 4]").0,
            "schedule.boosting_scales"
        );
        assert_eq!(invalid("[loss]\nmin_depth = 200.0").0, "loss.min_depth");
        assert_eq!(invalid("[run]\nbatch_size = 0").0, "run.batch_size");
        let (field, problem) = invalid("[data]\nwidth = 650");
        assert_eq!(
            (field, problem.as_str()),
            (
                "data.width",
                "must be a multiple of 32 in 64..=4096, got 650"
            )
        );
        assert_eq!(invalid("[data]\nwidth = 100000").0, "data.width");
        // 32 divides by 32 but leaves one pixel where the decoder reflection-pads by one.
        assert_eq!(invalid("[data]\nheight = 32").0, "data.height");
    }

    #[test]
    fn an_empty_file_is_refused_instead_of_training_the_paper_schedule() {
        for text in ["", "# only a comment\n"] {
            let err = TrainConfig::from_toml_str(text, Path::new("empty.toml"))
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("empty.toml") && err.contains("empty file"),
                "{err}"
            );
        }
        assert!(TrainConfig::from_toml_str("name = \"x\"", Path::new("x.toml")).is_ok());
    }

    #[test]
    fn parse_errors_name_the_file() {
        for text in [
            "[method]\ntrimn = true",
            "[data]\nwidth = \"wide\"",
            "name = ",
        ] {
            let err = TrainConfig::from_toml_str(text, Path::new("configs/typo.toml")).unwrap_err();
            assert!(matches!(err, ConfigError::Parse { .. }), "{err}");
            assert!(err.to_string().starts_with("configs/typo.toml: "), "{err}");
        }
        let err = TrainConfig::load(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/x.toml"));
    }
}
