//! The training loop: epochs of the curriculum, per-step plans, the loss, Adam, checkpoints,
//! validation and logs. The method itself lives in `curriculum` (what to do) and `losses` (the
//! differentiable ops); this file only sequences them.
//!
//! [`Trainer`] holds a run between steps: [`Trainer::step`] trains one batch,
//! [`Trainer::end_epoch`] checkpoints and validates, [`Trainer::finish`] writes the final
//! weights. [`train`] is the loop over them; progress goes out through a callback, so the
//! library draws nothing.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::module::ParamGroup;
use burn::optim::lr_scheduler::module_lr_scheduler::{ModuleLearningRate, ModuleLrScheduler};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use curriculum::{
    Curriculum, EpochPlan, SampleContext, SamplePlan, SequenceRoom, SourceMode, Stage,
};
use data::{Dataset, DatasetConfig, FrameRequest, Loader, LoaderConfig, shuffled_indices};
use losses::InverseWarp;
use model::DepthModel;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::adam::Adam;
use crate::batch::{Batch, PoseImages, collate};
use crate::checkpoint::{Checkpoints, Position};
use crate::collapse::{DispSignals, disp_signals};
use crate::config::{Optimizer, TrainConfig};
use crate::error::{Result, TrainError};
use crate::loss::{LossOutput, LossSettings, batch_loss};
use crate::metrics::{
    MetricsLog, MetricsRow, PhaseTimes, RunLog, StepRecord, ValidationRecord, plot_curriculum,
    plot_loss_curve, wall_time,
};
use crate::networks::Networks;
use crate::pose::slot_poses;
use crate::run_folder::RunFolder;
use crate::tensorboard::EventWriter;
use crate::validate::{Scoring, SplitScore, score_split};

/// Largest offset the histogram of selected `k` tracks.
const MAX_K: usize = 7;

/// How to run (not part of the method's configuration).
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Run folder (created; refused if it holds a run and `resume` is false).
    pub run_dir: PathBuf,
    /// Continue the run in `run_dir` from its latest checkpoint.
    pub resume: bool,
    /// An autodiff device.
    pub device: Device,
    /// Start a new run from this checkpoint folder (networks, optimiser state and position),
    /// e.g. a shared warm-up; the run folder must be new, as for any new run.
    pub start_from: Option<PathBuf>,
    /// Stop after this many global steps (tests of interruption).
    pub stop_after_steps: Option<usize>,
    /// Stop once this many epochs of the schedule are done (after that epoch's checkpoint and
    /// validation; no final weights are written): a warm-up stage on its own.
    pub stop_after_epochs: Option<usize>,
    /// Score on the validation split after each epoch.
    pub validate: bool,
}

/// What a finished (or stopped) run reports.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// Run folder.
    pub run_dir: PathBuf,
    /// Global steps done.
    pub steps: usize,
    /// Loss of every step of this invocation, in order.
    pub losses: Vec<f32>,
    /// Validation after each epoch of this invocation.
    pub validation: Vec<(usize, SplitScore)>,
    /// The trained networks (inference copies live on the plain device).
    pub networks: Networks,
}

/// A seed for `(seed, epoch, position)` so every random choice is a pure function of the
/// position in the schedule (SplitMix64 finaliser).
fn mix(seed: u64, a: u64, b: u64) -> u64 {
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Refuses a position resumed from checkpoint `dir` that the schedule does not have (a
/// hand-edited or foreign `state.json`): past the last epoch, past an epoch's steps, or a global
/// step that does not add up. All of an epoch's steps done is a valid position: a step
/// checkpoint that falls on the epoch's last step precedes the end-of-epoch checkpoint, and a
/// kill between the two resumes from it. So is the end of the schedule: a run killed after its
/// last checkpoint but before its final files resumes into writing them.
fn check_position(
    pos: Position,
    epochs: std::ops::Range<usize>,
    steps_per_epoch: usize,
    dir: &Path,
) -> Result<()> {
    let expected = pos
        .epoch
        .checked_sub(epochs.start)
        .map(|e| e * steps_per_epoch + pos.step_in_epoch);
    let problem = if pos.epoch < epochs.start || pos.epoch > epochs.end {
        format!(
            "epoch {} is outside the schedule's epochs {}..{}",
            pos.epoch, epochs.start, epochs.end
        )
    } else if pos.step_in_epoch > steps_per_epoch {
        format!(
            "step {} of an epoch of {steps_per_epoch} steps",
            pos.step_in_epoch
        )
    } else if expected != Some(pos.global_step) {
        format!(
            "global step {} does not match epoch {} step {} ({steps_per_epoch} steps per epoch)",
            pos.global_step, pos.epoch, pos.step_in_epoch
        )
    } else {
        return Ok(());
    };
    Err(TrainError::io(dir.join("state.json"), problem))
}

/// Every split the run will read, checked before the first step (and before a new run's folder
/// is written): a curriculum's training split has a baseline on every line, and the validation
/// and test splits list at least one readable frame. Found only after hours of training, these
/// would strand a run.
fn check_splits(config: &TrainConfig, curriculum: &Curriculum, train: &Dataset) -> Result<()> {
    if matches!(curriculum.mode(), SourceMode::Curriculum { .. })
        && let Some(i) = (0..train.len()).find(|&i| train.baseline(i).is_none())
    {
        return Err(TrainError::Config(format!(
            "{}: sample {} has no baseline; the curriculum needs a five-column split file \
             (`baseboost baselines` writes one)",
            config.data.train_split.display(),
            i + 1
        )));
    }
    let d = &config.data;
    let eval_cfg = DatasetConfig::eval(d.width, d.height);
    for (what, split) in [
        ("validation", Some(&d.val_split)),
        ("test", d.test_split.as_ref()),
    ] {
        let Some(split) = split else { continue };
        let dataset = Dataset::new(&d.root, split, eval_cfg.clone())?;
        if dataset.is_empty() {
            return Err(TrainError::Config(format!(
                "{}: the {what} split is empty",
                split.display()
            )));
        }
    }
    Ok(())
}

/// The training split, loaded with the run's size, augmentation and colour-jitter mode.
fn training_dataset(config: &TrainConfig) -> Result<Dataset> {
    let d = &config.data;
    let mut data_cfg = DatasetConfig::train(d.width, d.height, config.run.seed);
    data_cfg.augment = d.augment;
    data_cfg.jitter_mode = config.method.color_jitter;
    Ok(Dataset::new(&d.root, &d.train_split, data_cfg)?)
}

/// Steps of one epoch: full batches of the split, at most `schedule.max_steps_per_epoch`.
fn steps_per_epoch(config: &TrainConfig, dataset: &Dataset) -> Result<usize> {
    let full_batches = dataset.len() / config.run.batch_size;
    let steps = config
        .schedule
        .max_steps_per_epoch
        .map_or(full_batches, |m| m.min(full_batches));
    if steps == 0 {
        return Err(TrainError::Config(format!(
            "{}: {} samples make no batch of {}",
            config.data.train_split.display(),
            dataset.len(),
            config.run.batch_size
        )));
    }
    Ok(steps)
}

/// Where a run starts: fresh networks at the schedule's first epoch, another run's checkpoint
/// (`start_from`), or this run's latest readable checkpoint (`resume`).
struct Start {
    nets: Networks,
    optim: ModuleOptimizer,
    pos: Position,
    /// The checkpoint started or resumed from, if any.
    resumed_from: Option<PathBuf>,
}

impl Start {
    fn new(
        config: &TrainConfig,
        opts: &TrainOptions,
        curriculum: &Curriculum,
        checkpoints: &Checkpoints,
    ) -> Result<Self> {
        let mut start = Self {
            nets: init_networks(config, &opts.device)?,
            optim: optimizer(config),
            pos: Position {
                epoch: curriculum.epochs().start,
                step_in_epoch: 0,
                global_step: 0,
            },
            resumed_from: None,
        };
        if let Some(dir) = &opts.start_from {
            if opts.resume {
                return Err(TrainError::Config(
                    "a run is either resumed or started from a checkpoint, not both".into(),
                ));
            }
            (start.optim, start.pos) = Checkpoints::load(dir, &mut start.nets, optimizer(config))?;
            tracing::info!(checkpoint = %dir.display(), epoch = start.pos.epoch, step = start.pos.global_step, "started from a checkpoint");
            start.resumed_from = Some(dir.clone());
        }
        if opts.resume {
            start.resume(config, checkpoints)?;
        }
        Ok(start)
    }

    /// Loads the first readable of the run's checkpoints (latest first): a damaged one falls
    /// back to the one before it.
    fn resume(&mut self, config: &TrainConfig, checkpoints: &Checkpoints) -> Result<()> {
        let mut first_error = None;
        for dir in checkpoints.resume_candidates()? {
            let mut trial = self.nets.clone();
            match Checkpoints::load(&dir, &mut trial, optimizer(config)) {
                Ok((optim, pos)) => {
                    tracing::info!(checkpoint = %dir.display(), epoch = pos.epoch, step = pos.global_step, "resumed");
                    (self.nets, self.optim, self.pos) = (trial, optim, pos);
                    self.resumed_from = Some(dir);
                    return Ok(());
                }
                Err(e) => {
                    tracing::warn!(checkpoint = %dir.display(), error = %e, "checkpoint unreadable; trying an older one");
                    first_error.get_or_insert(e);
                }
            }
        }
        // Every checkpoint failed: say why the latest did rather than start over silently.
        first_error.map_or(Ok(()), Err)
    }
}

/// burn's parameter initialisation draws from the backend's global generator; holding this lock
/// between seeding and initialising keeps concurrent runs in one process deterministic.
static INIT_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn init_networks(config: &TrainConfig, device: &Device) -> Result<Networks> {
    let mut nets = {
        let _guard = INIT_LOCK
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        device.seed(config.run.seed);
        Networks::init(&config.model, device)
    };
    if let Some(d) = config.model.init_depth {
        let l = &config.loss;
        let logit = model::depth_to_logit(d, l.min_depth, l.max_depth) as f32;
        nets.depth = nets.depth.with_disparity_bias(logit);
    }
    let m = &config.model;
    if let Some(w) = &m.imagenet_weights {
        if let DepthModel::Resnet(depth) = &mut nets.depth {
            model::weights::load_resnet_encoder(&mut depth.encoder, w)?;
        }
        model::weights::load_resnet_encoder(&mut nets.pose.encoder, w)?;
    }
    if let (Some(w), DepthModel::Monovit(depth)) = (&m.mpvit_imagenet_weights, &mut nets.depth) {
        model::monovit::load_mpvit_imagenet(&mut depth.encoder, w)?;
    }
    if let Some(folder) = &m.init_weights {
        let depth = DepthModel::load_folder(folder, device)?;
        if depth.backbone() != nets.depth.backbone() {
            return Err(TrainError::Config(format!(
                "{}: holds {:?} depth weights but model.backbone is {:?}",
                folder.display(),
                depth.backbone(),
                nets.depth.backbone()
            )));
        }
        nets.depth = depth;
        model::weights::load_resnet_encoder(
            &mut nets.pose.encoder,
            &folder.join("pose_encoder.pth"),
        )?;
        model::weights::load_pose_decoder(&mut nets.pose.decoder, &folder.join("pose.pth"))?;
    }
    Ok(nets)
}

fn optimizer(config: &TrainConfig) -> ModuleOptimizer {
    let s = &config.schedule;
    Adam {
        epsilon: s.adam_epsilon,
        weight_decay: match s.optimizer {
            Optimizer::Adam => 0.0,
            Optimizer::Adamw => s.weight_decay,
        },
    }
    .init()
}

/// The step's learning rates: `lr` for every parameter, and when the config gives the encoder
/// its own rate (MonoViT: 5e-5 beside 1e-4), that rate times the same schedule factor for the
/// parameters of `encoder` (the depth encoder's group, built once per run).
fn learning_rates(
    config: &TrainConfig,
    encoder: Option<&ParamGroup>,
    lr: f64,
) -> ModuleLearningRate {
    let mut sched = ModuleLrScheduler::new(lr);
    if let (Some(enc), Some(group)) = (config.schedule.encoder_learning_rate, encoder) {
        let factor = lr / config.schedule.learning_rate;
        sched = sched.with_group(group.clone(), enc * factor);
    }
    sched.step()
}

/// Plans every sample of an epoch: `(index, frames to load)` for the loader and the plans.
fn plan_epoch(
    curriculum: &Curriculum,
    dataset: &Dataset,
    config: &TrainConfig,
    epoch: usize,
    steps: usize,
) -> Result<(data::Plan, Vec<SamplePlan>)> {
    let b = config.run.batch_size;
    let order = shuffled_indices(dataset.len(), config.run.seed, epoch as u64);
    let mut requests = Vec::with_capacity(steps * b);
    let mut plans = Vec::with_capacity(steps * b);
    for (pos, &index) in order.iter().take(steps * b).enumerate() {
        let progress = (pos / b) as f64 / steps.max(1) as f64;
        let ep = curriculum.epoch_plan(epoch, progress);
        let avail = dataset.available_offsets(index);
        let ctx = SampleContext {
            baseline: dataset.baseline(index),
            room: SequenceRoom {
                backward: avail.max_backward().max(0) as usize,
                forward: avail.max_forward().max(0) as usize,
            },
            stereo_available: avail.stereo,
        };
        let mut rng =
            Xoshiro256PlusPlus::seed_from_u64(mix(config.run.seed, epoch as u64, pos as u64));
        let plan = curriculum.plan_sample(&ep, &ctx, &mut rng)?;
        let (offsets, stereo) = plan.sources.frames_to_load();
        requests.push((index, FrameRequest { offsets, stereo }));
        plans.push(plan);
    }
    Ok((requests, plans))
}

/// Where a run stands, for a progress display: sent once before the first step and after every
/// step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Global steps done.
    pub step: usize,
    /// Global steps of the whole run.
    pub total_steps: usize,
    /// Run epoch of the last step.
    pub epoch: usize,
    /// Loss of the last step (`None` before the first of this invocation).
    pub loss: Option<f32>,
    /// Learning rate of the last step.
    pub lr: Option<f64>,
    /// Automask share of the last step.
    pub automask_share: Option<f32>,
    /// Collapse signals of the last step.
    pub signals: Option<DispSignals>,
    /// Curriculum threshold τ of the last step.
    pub tau: Option<f64>,
    /// Global steps of the run before its boosting stage (`total_steps` without one): the
    /// steps after it are the slower boosting steps, which a time-left estimate weighs apart.
    pub boosting_from: usize,
}

impl Progress {
    /// Whether the last step was a boosting step.
    pub fn boosting(&self) -> bool {
        self.step > self.boosting_from
    }

    /// Where a run stands after the step `record`.
    pub fn after(record: &StepRecord, total_steps: usize, boosting_from: usize) -> Self {
        Self {
            step: record.step,
            total_steps,
            tau: Some(record.tau),
            boosting_from,
            epoch: record.epoch,
            loss: Some(record.loss),
            lr: Some(record.lr),
            automask_share: Some(record.automask_share),
            signals: Some(record.signals),
        }
    }
}

/// The plans of the batch at `step_in_epoch` (batches of `b` in the epoch's list; empty past
/// its end).
fn batch_plans(plans: &[SamplePlan], step_in_epoch: usize, b: usize) -> Vec<SamplePlan> {
    plans
        .get(step_in_epoch * b..(step_in_epoch + 1) * b)
        .map(<[SamplePlan]>::to_vec)
        .unwrap_or_default()
}

/// The values of one-element tensors `ts` (each `[1]`).
fn scalars(ts: &[Tensor<1>]) -> Vec<f32> {
    ts.iter().map(|t| t.clone().into_scalar::<f32>()).collect()
}

/// `k_histogram[k]`: the samples of a batch whose selected offset is `k` (0 = stereo only).
fn k_histogram(plans: &[SamplePlan]) -> Vec<usize> {
    let mut h = vec![0usize; MAX_K + 1];
    for p in plans {
        h[p.selection.k.min(MAX_K)] += 1;
    }
    h
}

/// The forward half of a step ([`Trainer::forward_loss`]).
struct Forward {
    out: LossOutput,
    /// The total loss, read back.
    value: f32,
    signals: DispSignals,
    /// Milliseconds of the depth forward, the pose forwards and the loss.
    times: (f64, f64, f64),
}

/// One epoch being trained: its loader and sample plans.
struct EpochRun {
    epoch: usize,
    lr: f64,
    loader: Loader,
    plans: Vec<SamplePlan>,
}

/// A run between steps. See the module docs.
pub struct Trainer {
    config: TrainConfig,
    opts: TrainOptions,
    run: RunFolder,
    curriculum: Curriculum,
    dataset: Arc<Dataset>,
    // Always `Some` between calls; taken while the optimiser consumes and returns it.
    nets: Option<Networks>,
    optim: ModuleOptimizer,
    checkpoints: Checkpoints,
    log: MetricsLog,
    events: EventWriter,
    // Held for the trainer's life: no second trainer writes into the folder meanwhile.
    _lock: std::fs::File,
    pos: Position,
    encoder_group: Option<ParamGroup>,
    warper: InverseWarp,
    steps_per_epoch: usize,
    epoch: Option<EpochRun>,
    losses: Vec<f32>,
    validation: Vec<(usize, SplitScore)>,
}

impl Trainer {
    /// Checks the configuration and the run folder, loads the data and the networks, resumes
    /// or starts from a checkpoint, and writes the run's `config.toml`; the first step is not
    /// trained yet.
    pub fn new(config: &TrainConfig, opts: &TrainOptions) -> Result<Self> {
        let run = RunFolder::new(&opts.run_dir);
        run.check_for(config, opts.resume)?;
        run.refuse_links()?;
        // A resume locks before it reads anything; a new run once its folder exists.
        let resume_lock = if opts.resume { Some(run.lock()?) } else { None };
        let curriculum = Curriculum::new(config.curriculum()?)?;
        let device = &opts.device;
        let dataset = Arc::new(training_dataset(config)?);
        let checkpoints = run.checkpoints();
        let Start {
            nets,
            optim,
            pos,
            resumed_from,
        } = Start::new(config, opts, &curriculum, &checkpoints)?;
        // Parameter ids survive optimiser steps, so the encoder's group is built once.
        let encoder_group = config
            .schedule
            .encoder_learning_rate
            .map(|_| nets.depth.encoder_params());
        let warper = InverseWarp::new(config.data.height, config.data.width, device)?;
        let steps_per_epoch = steps_per_epoch(config, &dataset)?;
        if let Some(dir) = &resumed_from {
            check_position(pos, curriculum.epochs(), steps_per_epoch, dir)?;
        }
        check_splits(config, &curriculum, &dataset)?;
        // Only now that everything has loaded: a start that fails earlier leaves nothing
        // behind to block the retry.
        let lock = match resume_lock {
            Some(lock) => lock,
            None => {
                run.write_config(config)?;
                run.lock()?
            }
        };
        if opts.start_from.is_some() {
            // The run's own first checkpoint: a kill before the next one resumes here, not from
            // scratch.
            let name = format!("start-{:07}", pos.global_step);
            checkpoints.save(&name, &nets, &optim, pos)?;
        }
        let log = if opts.resume {
            MetricsLog::open_resumed(&run.metrics_path(), pos)?
        } else {
            MetricsLog::open(&run.metrics_path())?
        };
        let mut events = EventWriter::create(run.dir(), wall_time())?;
        if opts.resume {
            events.session_start(wall_time(), pos.global_step as u64 + 1)?;
        }
        let mut trainer = Self {
            config: config.clone(),
            opts: opts.clone(),
            run,
            curriculum,
            dataset,
            nets: Some(nets),
            optim,
            checkpoints,
            log,
            events,
            _lock: lock,
            pos,
            encoder_group,
            warper,
            steps_per_epoch,
            epoch: None,
            losses: Vec::new(),
            validation: Vec::new(),
        };
        if opts.resume {
            trainer.catch_up_validation()?;
            if trainer.is_done() {
                tracing::info!("the schedule is done; writing the run's final files");
            }
        }
        Ok(trainer)
    }

    /// A resume at an epoch's start whose previous epoch has no validation in the log (the kill
    /// came between its checkpoint and its validation) validates it now, with the networks of
    /// that checkpoint, so no validation line is lost for good.
    fn catch_up_validation(&mut self) -> Result<()> {
        let pos = self.pos;
        if !self.opts.validate
            || pos.step_in_epoch != 0
            || pos.epoch <= self.curriculum.epochs().start
        {
            return Ok(());
        }
        let last = pos.epoch - 1;
        if RunLog::read(self.log.path())?
            .validations
            .iter()
            .any(|v| v.epoch == last)
        {
            return Ok(());
        }
        tracing::info!(
            epoch = last,
            "validating the epoch the interruption left unvalidated"
        );
        self.validate(last).map(|_| ())
    }

    /// Where the run stands.
    pub fn position(&self) -> Position {
        self.pos
    }

    /// Steps of each epoch.
    pub fn steps_per_epoch(&self) -> usize {
        self.steps_per_epoch
    }

    /// Steps of the whole schedule.
    pub fn total_steps(&self) -> usize {
        self.steps_per_epoch * self.curriculum.epochs().len()
    }

    /// Global steps before the boosting stage ([`Progress::boosting_from`]).
    pub fn boosting_from(&self) -> usize {
        let warmup = self
            .curriculum
            .epochs()
            .take_while(|&e| self.curriculum.epoch_plan(e, 0.0).stage == Stage::WarmUp)
            .count();
        self.steps_per_epoch * warmup
    }

    /// Whether every epoch of the schedule is done.
    pub fn is_done(&self) -> bool {
        self.pos.epoch >= self.curriculum.epochs().end
    }

    /// The networks as they are now.
    pub fn networks(&self) -> &Networks {
        self.nets
            .as_ref()
            .expect("networks are back after every step")
    }

    /// Starts the loader of the current epoch, skipping the steps a resumed position has done.
    fn begin_epoch(&mut self) -> Result<()> {
        let epoch = self.pos.epoch;
        let b = self.config.run.batch_size;
        let (requests, plans) = plan_epoch(
            &self.curriculum,
            &self.dataset,
            &self.config,
            epoch,
            self.steps_per_epoch,
        )?;
        let skip = self.pos.step_in_epoch;
        let loader_cfg = LoaderConfig {
            batch_size: b,
            drop_last: true,
            prefetch: 2,
            workers: 2,
        };
        let loader = Loader::spawn(
            self.dataset.clone(),
            requests[skip * b..].to_vec(),
            epoch as u64,
            &loader_cfg,
        )?;
        self.epoch = Some(EpochRun {
            epoch,
            lr: self.curriculum.epoch_plan(epoch, 0.0).lr,
            loader,
            plans,
        });
        Ok(())
    }

    /// Trains one step of the current epoch: plan, forward, loss, backward, Adam, log, and the
    /// step checkpoint when one is due. Returns its record, or `None` when the epoch has no
    /// step left (call [`Trainer::end_epoch`]) or the run is done.
    pub fn step(&mut self) -> Result<Option<StepRecord>> {
        if self.is_done() {
            return Ok(None);
        }
        if self.epoch.is_none() {
            self.begin_epoch()?;
        }
        let device = self.opts.device.clone();
        let config = &self.config;
        let Some(run) = self.epoch.as_mut() else {
            return Ok(None);
        };
        let (epoch, lr) = (run.epoch, run.lr);
        let step_in_epoch = self.pos.step_in_epoch;
        let started = Instant::now();
        let mut clock = PhaseClock::new(started);
        let mut phase_ms = PhaseTimes::default();
        let Some(samples) = run.loader.next() else {
            return Ok(None);
        };
        let samples = samples?;
        phase_ms.data_wait = clock.lap();
        let b = config.run.batch_size;
        let batch_plans = batch_plans(&run.plans, step_in_epoch, b);
        let step_plan = self
            .curriculum
            .epoch_plan(epoch, step_in_epoch as f64 / self.steps_per_epoch as f64);
        let k_histogram = k_histogram(&batch_plans);
        let num_scales = model::depth_decoder::NUM_SCALES;
        let (batch, images) = collate(&samples, batch_plans, num_scales, &device)?;
        phase_ms.collate = clock.lap();
        let nets = self
            .nets
            .take()
            .expect("networks are back after every step");
        let step = self.pos.global_step + 1;
        let forward = self.forward_loss(&nets, &batch, &images, &step_plan, step, &mut clock);
        let Forward {
            out,
            value,
            signals,
            times,
        } = match forward {
            Ok(f) => f,
            Err(e) => {
                // The one place a failed step hands the networks back.
                self.nets = Some(nets);
                return Err(e);
            }
        };
        (phase_ms.depth, phase_ms.pose, phase_ms.loss) = times;
        // The ramp of the run's first steps, by global step (0-based).
        let lr = lr * self.curriculum.lr_ramp(step - 1);
        self.update(nets, out.total, lr, &mut clock, &mut phase_ms);
        self.pos = Position {
            epoch,
            step_in_epoch: step_in_epoch + 1,
            global_step: step,
        };
        self.losses.push(value);
        let record = StepRecord {
            epoch,
            step,
            loss: value,
            loss_per_scale: scalars(&out.per_scale),
            photometric: scalars(&out.photometric),
            smoothness: scalars(&out.smoothness),
            lr,
            tau: step_plan.tau,
            stage: Some(step_plan.stage),
            k_histogram,
            automask_share: out.automask_share.into_scalar::<f32>(),
            signals,
            step_ms: started.elapsed().as_secs_f64() * 1e3,
            wall_time: wall_time(),
            phase_ms,
        };
        self.log_step(&record, &step_plan.scales)?;
        Ok(Some(record))
    }

    /// Backward from `total`, then one optimizer step at `lr` (the encoder's group at its own
    /// rate); the networks are back in `self.nets` afterwards.
    fn update(
        &mut self,
        nets: Networks,
        total: Tensor<1>,
        lr: f64,
        clock: &mut PhaseClock,
        phase_ms: &mut PhaseTimes,
    ) {
        let grads = GradientsParams::from_grads(total.backward(), &nets);
        phase_ms.backward = clock.lap();
        let lrs = learning_rates(&self.config, self.encoder_group.as_ref(), lr);
        self.nets = Some(self.optim.step(lrs, nets, grads));
        phase_ms.optimizer = clock.lap();
    }

    /// Logs a step (TensorBoard, `metrics.jsonl`) and writes the checkpoint the schedule asks
    /// for after it.
    fn log_step(&mut self, record: &StepRecord, scales: &[usize]) -> Result<()> {
        self.events.step(record, scales)?;
        self.log.write(&MetricsRow::Step(record.clone()))?;
        if self
            .config
            .run
            .checkpoint_every_steps
            .is_some_and(|n| record.step.is_multiple_of(n))
        {
            self.checkpoint_now()?;
        }
        Ok(())
    }

    /// The depth and pose forwards and the loss of one batch (global step `step`), with the
    /// collapse signals of the scale-0 disparity and the time of each phase (depth, pose,
    /// loss); a loss that is not finite is an error naming the batch's frames.
    fn forward_loss(
        &self,
        nets: &Networks,
        batch: &Batch,
        images: &PoseImages,
        step_plan: &EpochPlan,
        step: usize,
        clock: &mut PhaseClock,
    ) -> Result<Forward> {
        let (config, device) = (&self.config, &self.opts.device);
        let disps = nets.depth.forward(batch.target_aug.clone());
        let (min_depth, max_depth) = (config.loss.min_depth as f32, config.loss.max_depth as f32);
        let signals = disp_signals(disps[0].clone(), min_depth, max_depth);
        let depth_ms = clock.lap();
        let poses = slot_poses(&nets.pose, batch, images, device)?;
        let pose_ms = clock.lap();
        let settings = LossSettings {
            scales: step_plan.scales.clone(),
            smoothness: config.loss.smoothness,
            min_depth,
            max_depth,
            identity_noise: config.method.identity_noise,
            noise_seed: mix(
                config.run.seed,
                step_plan.epoch as u64,
                (1 << 32) + self.pos.step_in_epoch as u64,
            ),
        };
        let out = batch_loss(&disps, batch, &poses, &self.warper, &settings)?;
        let value = out.total.clone().into_scalar::<f32>();
        let loss_ms = clock.lap();
        if !value.is_finite() {
            return Err(TrainError::NonFinite {
                value,
                epoch: step_plan.epoch,
                step,
                frames: batch.names.join(", "),
            });
        }
        Ok(Forward {
            out,
            value,
            signals,
            times: (depth_ms, pose_ms, loss_ms),
        })
    }

    /// Writes a checkpoint of where the run stands now (`step-NNNNNNN`), so a resume starts
    /// from this very step.
    pub fn checkpoint_now(&mut self) -> Result<()> {
        let name = format!("step-{:07}", self.pos.global_step);
        self.checkpoints
            .save(&name, self.networks(), &self.optim, self.pos)?;
        if let Some(keep) = self.config.run.keep_checkpoints {
            self.checkpoints.prune(keep)?;
        }
        Ok(())
    }

    /// Ends the current epoch (its steps done): the end-of-epoch checkpoint and, if asked for,
    /// validation, whose score is returned.
    pub fn end_epoch(&mut self) -> Result<Option<SplitScore>> {
        let epoch = self.pos.epoch;
        self.epoch = None;
        self.pos = Position {
            epoch: epoch + 1,
            step_in_epoch: 0,
            global_step: self.pos.global_step,
        };
        self.checkpoints.save(
            &Checkpoints::end_of_epoch_name(epoch),
            self.networks(),
            &self.optim,
            self.pos,
        )?;
        if let Some(keep) = self.config.run.keep_checkpoints {
            self.checkpoints.prune(keep)?;
        }
        if !self.opts.validate {
            return Ok(None);
        }
        self.validate(epoch).map(Some)
    }

    /// Scores the networks as they are on the validation split as epoch `epoch`'s validation
    /// (logged at the current global step, with its TensorBoard scalars and previews).
    fn validate(&mut self, epoch: usize) -> Result<SplitScore> {
        let c = &self.config;
        let score = score_split(
            &self.networks().depth.valid(),
            &Scoring::validation(c),
            &self.opts.device.clone().inner(),
        )?;
        tracing::info!(
            epoch,
            abs_rel = score.model.abs_rel,
            floor = score.constant_floor.abs_rel,
            a1 = score.model.a1,
            depth_limit_share = score.signals.depth_limit_share,
            disp_spread = score.signals.disp_spread,
            "validation"
        );
        let (step, at) = (self.pos.global_step, wall_time());
        self.log.write(&MetricsRow::Validation(ValidationRecord {
            epoch,
            step,
            wall_time: at,
            score: score.without_previews(),
        }))?;
        self.events.validation(at, step as u64, &score)?;
        self.run.write_val_previews(epoch, &score.previews)?;
        // Read back from the log, so that the validations before a resume count too.
        if score.at_floor()
            && let Some(w) = RunLog::read(self.log.path())?.collapse_warning()
        {
            tracing::warn!("{w}");
        }
        self.validation.push((epoch, score.clone()));
        Ok(score)
    }

    /// What the run has done so far, with its networks (no final weights are written).
    pub fn into_summary(self) -> TrainSummary {
        TrainSummary {
            run_dir: self.opts.run_dir,
            steps: self.pos.global_step,
            losses: self.losses,
            validation: self.validation,
            networks: self.nets.expect("networks are back after every step"),
        }
    }

    /// Writes the final weights, the training curves and the curriculum figure of a completed
    /// run.
    pub fn finish(self) -> Result<TrainSummary> {
        self.run.save_final(self.networks())?;
        plot_loss_curve(&self.run.metrics_path(), &self.run.loss_curve_path())?;
        plot_curriculum(&self.run.metrics_path(), &self.run.curriculum_path())?;
        Ok(self.into_summary())
    }
}

/// Trains `config` as `opts` says, calling `progress` before the first step and after every
/// step; see the module docs.
pub fn train(
    config: &TrainConfig,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainSummary> {
    let mut trainer = Trainer::new(config, opts)?;
    // A run told to stop early is that long, for the progress display.
    let total_steps = opts
        .stop_after_steps
        .map_or(trainer.total_steps(), |s| s.min(trainer.total_steps()));
    let pos = trainer.position();
    let boosting_from = trainer.boosting_from().min(total_steps);
    progress(Progress {
        step: pos.global_step,
        total_steps,
        epoch: pos.epoch,
        loss: None,
        lr: None,
        automask_share: None,
        signals: None,
        tau: None,
        boosting_from,
    });
    while !trainer.is_done() {
        while let Some(record) = trainer.step()? {
            progress(Progress::after(&record, total_steps, boosting_from));
            if opts.stop_after_steps == Some(record.step) {
                return Ok(trainer.into_summary());
            }
            if crate::interrupt::stop_requested() {
                trainer.checkpoint_now()?;
                return Err(TrainError::Interrupted {
                    run_dir: opts.run_dir.clone(),
                    step: record.step,
                    total: total_steps,
                });
            }
        }
        trainer.end_epoch()?;
        if opts.stop_after_epochs == Some(trainer.position().epoch) {
            return Ok(trainer.into_summary());
        }
    }
    trainer.finish()
}

/// Milliseconds between successive calls, for [`PhaseTimes`].
struct PhaseClock(Instant);

impl PhaseClock {
    fn new(start: Instant) -> Self {
        Self(start)
    }

    /// Milliseconds since the previous lap (or the start).
    fn lap(&mut self) -> f64 {
        let now = Instant::now();
        let ms = now.duration_since(self.0).as_secs_f64() * 1e3;
        self.0 = now;
        ms
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(epoch: usize, step_in_epoch: usize, global_step: usize) -> Position {
        Position {
            epoch,
            step_in_epoch,
            global_step,
        }
    }

    #[test]
    fn positions_off_the_schedule_are_refused_and_an_epochs_last_step_is_not() {
        let dir = Path::new("run/checkpoints/step-9");
        let check = |p| check_position(p, 0..3, 4, dir);
        assert!(check(at(1, 2, 6)).is_ok());
        // A step checkpoint on an epoch's last step, before its end-of-epoch checkpoint.
        assert!(check(at(1, 4, 8)).is_ok());
        assert!(check(at(2, 4, 12)).is_ok());
        // The schedule's end: the resume writes the final files.
        assert!(check(at(3, 0, 12)).is_ok());
        for (bad, why) in [
            (at(4, 0, 16), "outside the schedule"),
            (at(1, 5, 9), "of an epoch of 4 steps"),
            (at(1, 2, 7), "does not match"),
        ] {
            let e = check(bad).expect_err("refused").to_string();
            assert!(e.contains(why) && e.contains("state.json"), "{bad:?}: {e}");
        }
    }
}
