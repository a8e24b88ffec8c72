//! The training loop: epochs of the curriculum, per-step plans, the loss, Adam, checkpoints,
//! validation and logs. The method itself lives in `curriculum` (what to do) and `losses` (the
//! differentiable ops); this file only sequences them.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::module::ParamGroup;
use burn::optim::lr_scheduler::module_lr_scheduler::{ModuleLearningRate, ModuleLrScheduler};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use curriculum::config::Optimizer;
use curriculum::tri_min::IdentityNoise as NoiseName;
use curriculum::{Curriculum, SampleContext, SamplePlan, SequenceRoom, TrainConfig};
use data::{
    Dataset, DatasetConfig, FrameRequest, JitterMode, Loader, LoaderConfig, shuffled_indices,
};
use losses::{InverseWarp, NoiseSharing};
use model::DepthModel;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::adam::Adam;
use crate::batch::collate;
use crate::checkpoint::{Checkpoints, Position};
use crate::error::{Result, TrainError};
use crate::loss::{LossSettings, batch_loss};
use crate::metrics::{MetricsLog, PhaseTimes, StepRecord, plot_loss_curve};
use crate::networks::Networks;
use crate::pose::slot_poses;
use crate::validate::{ScoreRules, SplitScore, score_split};

/// Largest offset the histogram of selected `k` tracks.
const MAX_K: usize = 7;
/// Validation images per epoch (the whole val split is scored at the end).
const VAL_IMAGES_PER_EPOCH: usize = 64;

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
    /// Show a progress bar.
    pub progress: bool,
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

fn noise_sharing(n: NoiseName) -> NoiseSharing {
    match n {
        NoiseName::PerTerm => NoiseSharing::PerTerm,
        NoiseName::PerGroup => NoiseSharing::PerGroup,
    }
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

/// Checks the run folder before any work: a new run needs a missing or empty folder (a folder
/// of other files is never written into), a resumed one the run's own `config.toml` with the
/// same configuration. Nothing is written here.
fn check_run_dir(config: &TrainConfig, opts: &TrainOptions) -> Result<()> {
    let dir = &opts.run_dir;
    let cfg_path = dir.join("config.toml");
    if cfg_path.exists() {
        if !opts.resume {
            return Err(TrainError::RunExists { path: dir.clone() });
        }
        let saved = TrainConfig::load(&cfg_path)?;
        if &saved != config {
            return Err(TrainError::Config(format!(
                "{}: the run was started with a different configuration; resume it with that one",
                cfg_path.display()
            )));
        }
        return Ok(());
    }
    if opts.resume {
        return Err(TrainError::io(
            dir,
            "--resume names a folder without a run (no config.toml)",
        ));
    }
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| TrainError::io(dir, e))?;
        if entries.next().is_some() {
            return Err(TrainError::io(
                dir,
                "the folder is not empty and holds no run; choose a new or empty --out",
            ));
        }
    }
    Ok(())
}

/// Refuses a position resumed from checkpoint `dir` that the schedule does not have (a
/// hand-edited or foreign `state.json`): past the last epoch, past an epoch's steps, a global
/// step that does not add up, or a run that is already complete (nothing would train). All of
/// an epoch's steps done is a valid position: a step checkpoint that falls on the epoch's last
/// step precedes the end-of-epoch checkpoint, and a kill between the two resumes from it.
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
    } else if pos.epoch == epochs.end {
        "the run is already complete; nothing to resume".to_string()
    } else {
        return Ok(());
    };
    Err(TrainError::io(dir.join("state.json"), problem))
}

/// Creates the run folder and writes its `config.toml`, once everything the run needs has
/// loaded: a start that fails earlier leaves nothing behind to block the retry.
fn start_run_dir(config: &TrainConfig, opts: &TrainOptions) -> Result<()> {
    let dir = &opts.run_dir;
    let cfg_path = dir.join("config.toml");
    if opts.resume {
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let text = config.to_toml()?;
    std::fs::write(&cfg_path, text).map_err(|e| TrainError::io(&cfg_path, e))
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

/// Trains `config` as `opts` says; see the crate docs.
pub fn train(config: &TrainConfig, opts: &TrainOptions) -> Result<TrainSummary> {
    config.validate()?;
    check_run_dir(config, opts)?;
    let curriculum = Curriculum::new(config)?;
    let device = &opts.device;
    let (w, h) = (config.data.width, config.data.height);
    let mut data_cfg = DatasetConfig::train(w, h, config.run.seed);
    data_cfg.augment = config.data.augment;
    data_cfg.jitter_mode = match config.method.color_jitter {
        curriculum::config::ColorJitter::PerSample => JitterMode::Shared,
        curriculum::config::ColorJitter::PerFrame => JitterMode::PerFrame,
    };
    let dataset = Arc::new(Dataset::new(
        &config.data.root,
        &config.data.train_split,
        data_cfg,
    )?);
    let num_scales = model::depth_decoder::NUM_SCALES;

    let mut nets = init_networks(config, device)?;
    let mut optim = optimizer(config);
    let checkpoints = Checkpoints::new(&opts.run_dir);
    let mut pos = Position {
        epoch: curriculum.epochs().start,
        step_in_epoch: 0,
        global_step: 0,
    };
    // The checkpoint resumed (or started) from, if any.
    let mut resumed_from = None;
    if let Some(dir) = &opts.start_from {
        if opts.resume {
            return Err(TrainError::Config(
                "a run is either resumed or started from a checkpoint, not both".into(),
            ));
        }
        let (o, p) = Checkpoints::load(dir, &mut nets, optimizer(config))?;
        (optim, pos) = (o, p);
        tracing::info!(checkpoint = %dir.display(), epoch = pos.epoch, step = pos.global_step, "started from a checkpoint");
        resumed_from = Some(dir.clone());
    }
    if opts.resume {
        let candidates = checkpoints.resume_candidates()?;
        let mut first_error = None;
        for dir in &candidates {
            let mut trial = nets.clone();
            match Checkpoints::load(dir, &mut trial, optimizer(config)) {
                Ok((o, p)) => {
                    (nets, optim, pos) = (trial, o, p);
                    tracing::info!(checkpoint = %dir.display(), epoch = pos.epoch, step = pos.global_step, "resumed");
                    resumed_from = Some(dir.clone());
                    break;
                }
                Err(e) => {
                    tracing::warn!(checkpoint = %dir.display(), error = %e, "checkpoint unreadable; trying an older one");
                    first_error.get_or_insert(e);
                }
            }
        }
        if let (None, Some(e)) = (&resumed_from, first_error) {
            // Every checkpoint failed: say why the latest did rather than start over silently.
            return Err(e);
        }
    }
    // Parameter ids survive optimiser steps, so the encoder's group is built once.
    let encoder_group = config
        .schedule
        .encoder_learning_rate
        .map(|_| nets.depth.encoder_params());
    let warper = InverseWarp::new(h, w, device)?;
    let full_batches = dataset.len() / config.run.batch_size;
    let steps_per_epoch = config
        .schedule
        .max_steps_per_epoch
        .map_or(full_batches, |m| m.min(full_batches));
    if steps_per_epoch == 0 {
        return Err(TrainError::Config(format!(
            "{}: {} samples make no batch of {}",
            config.data.train_split.display(),
            dataset.len(),
            config.run.batch_size
        )));
    }
    let total_steps = steps_per_epoch * curriculum.epochs().len();
    if let Some(dir) = &resumed_from {
        check_position(pos, curriculum.epochs(), steps_per_epoch, dir)?;
    }
    start_run_dir(config, opts)?;
    if opts.start_from.is_some() {
        // The run's own first checkpoint: a kill before the next one resumes here, not from
        // scratch.
        let name = format!("start-{:07}", pos.global_step);
        checkpoints.save(&name, &nets, &optim, pos)?;
    }
    let mut log = if opts.resume {
        MetricsLog::open_resumed(&opts.run_dir, pos)?
    } else {
        MetricsLog::open(&opts.run_dir)?
    };
    let bar = if opts.progress {
        let bar = indicatif::ProgressBar::new(total_steps as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} steps, {elapsed} elapsed, ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_position(pos.global_step as u64);
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };

    let mut losses_seen = Vec::new();
    let mut validation = Vec::new();
    let sharing = noise_sharing(config.method.identity_noise);
    for epoch in pos.epoch..curriculum.epochs().end {
        let epoch_plan = curriculum.epoch_plan(epoch, 0.0);
        let (requests, plans) = plan_epoch(&curriculum, &dataset, config, epoch, steps_per_epoch)?;
        let skip = if epoch == pos.epoch {
            pos.step_in_epoch
        } else {
            0
        };
        let b = config.run.batch_size;
        let loader_cfg = LoaderConfig {
            batch_size: b,
            drop_last: true,
            prefetch: 2,
            workers: 2,
        };
        let loader = Loader::spawn(
            dataset.clone(),
            requests[skip * b..].to_vec(),
            epoch as u64,
            &loader_cfg,
        )?;
        let mut plan_chunks = plans[skip * b..].chunks(b);
        for (i, samples) in loader.enumerate() {
            let step_in_epoch = skip + i;
            let started = Instant::now();
            let mut clock = PhaseClock::new(started);
            let mut phase_ms = PhaseTimes::default();
            let samples = samples?;
            phase_ms.data_wait = clock.lap();
            let batch_plans = plan_chunks
                .next()
                .map(<[SamplePlan]>::to_vec)
                .unwrap_or_default();
            let step_plan =
                curriculum.epoch_plan(epoch, step_in_epoch as f64 / steps_per_epoch as f64);
            let mut k_histogram = vec![0usize; MAX_K + 1];
            for p in &batch_plans {
                k_histogram[p.selection.k.min(MAX_K)] += 1;
            }
            let (batch, images) = collate(&samples, batch_plans, num_scales, device)?;
            phase_ms.collate = clock.lap();
            let disps = nets.depth.forward(batch.target_aug.clone());
            phase_ms.depth = clock.lap();
            let poses = slot_poses(&nets.pose, &batch, &images, device)?;
            phase_ms.pose = clock.lap();
            let settings = LossSettings {
                scales: step_plan.scales.clone(),
                smoothness: config.loss.smoothness,
                min_depth: config.loss.min_depth as f32,
                max_depth: config.loss.max_depth as f32,
                sharing,
                noise_seed: mix(
                    config.run.seed,
                    epoch as u64,
                    (1 << 32) + step_in_epoch as u64,
                ),
            };
            let out = batch_loss(&disps, &batch, &poses, &warper, &settings)?;
            let value = out.total.clone().into_scalar::<f32>();
            phase_ms.loss = clock.lap();
            let step = pos.global_step + 1;
            if !value.is_finite() {
                return Err(TrainError::NonFinite {
                    value,
                    epoch,
                    step,
                    frames: batch.names.join(", "),
                });
            }
            let grads = GradientsParams::from_grads(out.total.backward(), &nets);
            phase_ms.backward = clock.lap();
            let lrs = learning_rates(config, encoder_group.as_ref(), epoch_plan.lr);
            nets = optim.step(lrs, nets, grads);
            phase_ms.optimizer = clock.lap();
            pos = Position {
                epoch,
                step_in_epoch: step_in_epoch + 1,
                global_step: step,
            };
            losses_seen.push(value);
            log.write(&StepRecord {
                kind: "step",
                epoch,
                step,
                loss: value,
                loss_per_scale: out
                    .per_scale
                    .iter()
                    .map(|t| t.clone().into_scalar::<f32>())
                    .collect(),
                lr: epoch_plan.lr,
                tau: step_plan.tau,
                k_histogram,
                automask_share: out.automask_share.into_scalar::<f32>(),
                step_ms: started.elapsed().as_secs_f64() * 1e3,
                phase_ms,
            })?;
            bar.set_position(step as u64);
            bar.set_message(format!("epoch {epoch} loss {value:.4}"));
            if config
                .run
                .checkpoint_every_steps
                .is_some_and(|n| step.is_multiple_of(n))
            {
                checkpoints.save(&format!("step-{step:07}"), &nets, &optim, pos)?;
                if let Some(keep) = config.run.keep_checkpoints {
                    checkpoints.prune(keep)?;
                }
            }
            if opts.stop_after_steps == Some(step) {
                bar.abandon_with_message("stopped");
                return Ok(TrainSummary {
                    run_dir: opts.run_dir.clone(),
                    steps: step,
                    losses: losses_seen,
                    validation,
                    networks: nets,
                });
            }
        }
        pos = Position {
            epoch: epoch + 1,
            step_in_epoch: 0,
            global_step: pos.global_step,
        };
        checkpoints.save(&format!("epoch-{epoch:03}"), &nets, &optim, pos)?;
        if let Some(keep) = config.run.keep_checkpoints {
            checkpoints.prune(keep)?;
        }
        if opts.validate {
            let score = score_split(
                &nets.depth.valid(),
                &config.data.root,
                &config.data.val_split,
                &ScoreRules::for_run(config, false),
                (w, h),
                (config.loss.min_depth as f32, config.loss.max_depth as f32),
                Some(VAL_IMAGES_PER_EPOCH),
                &device.clone().inner(),
            )?;
            tracing::info!(
                epoch,
                abs_rel = score.model.abs_rel,
                a1 = score.model.a1,
                "validation"
            );
            log.write(
                &serde_json::json!({ "kind": "validation", "epoch": epoch, "score": score }),
            )?;
            validation.push((epoch, score));
        }
        if opts.stop_after_epochs == Some(epoch + 1) {
            bar.abandon_with_message("stage done");
            return Ok(TrainSummary {
                run_dir: opts.run_dir.clone(),
                steps: pos.global_step,
                losses: losses_seen,
                validation,
                networks: nets,
            });
        }
    }
    bar.finish_with_message("done");
    save_final(&opts.run_dir, &nets)?;
    plot_loss_curve(log.path(), &opts.run_dir.join("loss_curve.png"))?;
    Ok(TrainSummary {
        run_dir: opts.run_dir.clone(),
        steps: pos.global_step,
        losses: losses_seen,
        validation,
        networks: nets,
    })
}

/// Writes the final depth and pose networks as `depth.bpk` / `pose.bpk` (burn) and
/// `depth.safetensors` / `pose.safetensors` (PyTorch names); replaces earlier finals of the run.
fn save_final(run: &Path, nets: &Networks) -> Result<()> {
    for (name, ext) in [
        ("depth", "bpk"),
        ("pose", "bpk"),
        ("depth", "safetensors"),
        ("pose", "safetensors"),
    ] {
        let path = run.join(format!("{name}.{ext}"));
        if path.exists() {
            std::fs::remove_file(&path).map_err(|e| TrainError::io(&path, e))?;
        }
        match (name, ext) {
            ("depth", "bpk") => model::weights::save_burnpack(&nets.depth, &path, false)?,
            ("pose", "bpk") => model::weights::save_burnpack(&nets.pose, &path, false)?,
            ("depth", _) => model::weights::save_safetensors(&nets.depth, &path)?,
            _ => model::weights::save_safetensors(&nets.pose, &path)?,
        }
    }
    Ok(())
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
        for (bad, why) in [
            (at(4, 0, 16), "outside the schedule"),
            (at(1, 5, 9), "of an epoch of 4 steps"),
            (at(1, 2, 7), "does not match"),
            (at(3, 0, 12), "already complete"),
        ] {
            let e = check(bad).expect_err("refused").to_string();
            assert!(e.contains(why) && e.contains("state.json"), "{bad:?}: {e}");
        }
    }
}
