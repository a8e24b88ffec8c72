//! The training loop end to end on a tiny synthetic world (ResNet width 8, 96x64 input):
//! training lowers the loss, and an interrupted-then-resumed run equals an uninterrupted one
//! bit for bit on flex (every tensor, BatchNorm running statistics included).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use burn::prelude::*;
use data::SynthConfig;
use train::TrainConfig;
use train::{Progress, TrainOptions, TrainSummary, Trainer};

/// The loop without a progress display.
fn train(config: &TrainConfig, opts: &TrainOptions) -> train::Result<TrainSummary> {
    train::train(config, opts, &mut |_| {})
}

/// One tiny dataset for all tests of this binary (generated once; tests run in parallel).
fn dataset() -> &'static (PathBuf, data::Manifest) {
    static DATA: OnceLock<(PathBuf, data::Manifest)> = OnceLock::new();
    DATA.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("baseboost-train-test-{}", std::process::id()));
        let cfg = SynthConfig {
            drives: 3,
            frames: 20,
            width: 128,
            height: 64,
            lidar: false,
            odometry_drives: 0,
            syns_scenes: 0,
            ..SynthConfig::default()
        };
        let m = data::ensure_dataset(&dir, &cfg).expect("synthetic dataset");
        (dir, m)
    })
}

/// Two trainings running at once in one process are not bit-reproducible (shared backend
/// state), so the tests of this file run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn tiny_config(steps: usize, epochs: usize) -> TrainConfig {
    let (dir, m) = dataset();
    let mut c = TrainConfig {
        name: "tiny".into(),
        ..TrainConfig::default()
    };
    c.model.base_width = 8;
    c.data.root = m.kitti_root(dir);
    c.data.train_split = m.split_file(dir, "train_baselines");
    c.data.val_split = m.split_file(dir, "val");
    c.data.width = 96;
    c.data.height = 64;
    c.schedule.epochs = epochs;
    c.schedule.warmup_epochs = epochs.div_ceil(2);
    c.schedule.tau_per_step = true;
    c.schedule.max_steps_per_epoch = Some(steps);
    c.schedule.lr_milestones = vec![];
    c.schedule.learning_rate = 1e-3;
    c.run.batch_size = 2;
    c.run.checkpoint_every_steps = Some(2);
    c
}

fn options(run: &Path) -> TrainOptions {
    TrainOptions {
        run_dir: run.to_path_buf(),
        resume: false,
        device: Device::flex().autodiff(),
        start_from: None,
        stop_after_steps: None,
        stop_after_epochs: None,
        validate: false,
    }
}

/// Every tensor of both networks, BN running statistics included, by name.
fn weights(nets: &train::Networks) -> Vec<(String, Vec<f32>)> {
    use burn::store::ModuleSnapshot;
    // burn's running statistics hold their last update aside until synced; `valid()` syncs
    // them (in place: the states are shared) so the snapshot sees the current values.
    let _ = nets.valid();
    nets.collect(None, None, true)
        .into_iter()
        .map(|t| {
            let name = t.name.clone();
            let bytes = t.to_bytes().expect("tensor bytes");
            let data = bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            (name, data)
        })
        .collect()
}

#[test]
fn a_few_dozen_steps_lower_the_loss() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let cfg = tiny_config(12, 2);
    let mut opts = options(&tmp.path().join("run"));
    opts.validate = true;
    let summary = train(&cfg, &opts).expect("training runs");
    assert_eq!(summary.steps, 24);
    let l = &summary.losses;
    let first: f32 = l[..4].iter().sum::<f32>() / 4.0;
    let last: f32 = l[l.len() - 4..].iter().sum::<f32>() / 4.0;
    assert!(l.iter().all(|v| v.is_finite()));
    assert!(
        last < first,
        "loss did not go down: first {first}, last {last} ({l:?})"
    );
    let run = &summary.run_dir;
    for f in [
        "config.toml",
        "metrics.jsonl",
        "loss_curve.png",
        "curriculum.png",
        "depth.bpk",
        "depth.safetensors",
        "pose.bpk",
    ] {
        assert!(run.join(f).exists(), "{f} missing");
    }
    for f in ["loss_curve.svg", "curriculum.svg"] {
        let svg = std::fs::read_to_string(run.join(f)).expect("the SVG beside the PNG");
        assert!(svg.starts_with("<svg") && svg.contains("epoch"), "{f}");
    }
    assert_eq!(summary.validation.len(), 2);
    // A second run into the same folder is refused instead of overwriting it.
    let again = train(&cfg, &opts).expect_err("run folder exists");
    assert!(again.to_string().contains("--resume"), "{again}");
}

#[test]
fn single_steps_of_the_trainer_are_the_loop_and_report_progress() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let cfg = tiny_config(3, 2);
    let mut seen: Vec<Progress> = Vec::new();
    let whole = train::train(&cfg, &options(&tmp.path().join("loop")), &mut |p| {
        seen.push(p)
    })
    .expect("the loop");
    // Once before the first step, then once per step.
    assert_eq!(seen.len(), 7);
    assert_eq!((seen[0].step, seen[0].loss), (0, None));
    assert!(seen.iter().all(|p| p.total_steps == 6));
    assert_eq!(seen[6].step, 6);
    assert_eq!(seen[4].epoch, 1);

    let mut t = Trainer::new(&cfg, &options(&tmp.path().join("steps"))).expect("trainer");
    assert_eq!((t.steps_per_epoch(), t.total_steps()), (3, 6));
    let mut losses = Vec::new();
    for epoch in 0..2 {
        for step_in_epoch in 0..3 {
            let record = t.step().expect("step").expect("a step is left");
            assert_eq!(
                (record.epoch, t.position().step_in_epoch),
                (epoch, step_in_epoch + 1)
            );
            losses.push(record.loss);
        }
        assert!(
            t.step().expect("end of epoch").is_none(),
            "the epoch has 3 steps"
        );
        assert!(!t.is_done());
        t.end_epoch().expect("end of epoch");
        assert_eq!(t.position().epoch, epoch + 1);
    }
    assert!(t.is_done());
    assert!(t.step().expect("done").is_none());
    let stepped = t.finish().expect("final weights");
    assert_eq!(
        losses, whole.losses,
        "stepping by hand is the loop, bit for bit"
    );
    assert_eq!(weights(&stepped.networks), weights(&whole.networks));
    assert!(tmp.path().join("steps/depth.bpk").is_file());
}

#[test]
fn a_foreign_folder_is_never_written_and_a_failed_start_leaves_nothing() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    // A folder of the user's own files: refused before any work, the files untouched.
    let foreign = tmp.path().join("mine");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("depth.bpk"), b"user data").unwrap();
    let cfg = tiny_config(2, 1);
    let e = train(&cfg, &options(&foreign)).expect_err("non-empty folder");
    assert!(e.to_string().contains("not empty and holds no run"), "{e}");
    assert_eq!(
        std::fs::read(foreign.join("depth.bpk")).unwrap(),
        b"user data"
    );
    assert_eq!(std::fs::read_dir(&foreign).unwrap().count(), 1);
    // A start that fails on its data writes no config.toml, so the retry is not blocked.
    let run = tmp.path().join("run");
    let mut bad = tiny_config(2, 1);
    bad.data.train_split = tmp.path().join("no_such_split.txt");
    let e = train(&bad, &options(&run)).expect_err("missing split");
    assert!(e.to_string().contains("no_such_split.txt"), "{e}");
    assert!(!run.join("config.toml").exists());
    let summary = train(&cfg, &options(&run)).expect("the retry trains");
    assert_eq!(summary.steps, 2);
}

#[test]
fn interrupted_and_resumed_run_equals_uninterrupted_bit_for_bit() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let cfg = tiny_config(3, 2);

    let whole = train(&cfg, &options(&tmp.path().join("whole"))).expect("uninterrupted");

    let run = tmp.path().join("split");
    let mut first = options(&run);
    // Killed after step 5 (epoch 1, step 2); the last checkpoint is step 4's, so step 5 is
    // trained (and logged) again after the resume.
    first.stop_after_steps = Some(5);
    let stopped = train(&cfg, &first).expect("first part");
    assert_eq!(stopped.steps, 5);
    assert_eq!(
        stopped.losses,
        whole.losses[..5].to_vec(),
        "training itself is deterministic"
    );
    let mut second = options(&run);
    second.resume = true;
    let resumed = train(&cfg, &second).expect("resumed");
    assert_eq!(resumed.steps, 6);
    assert_eq!(resumed.losses, whole.losses[4..].to_vec());
    // The log holds each step once, as the uninterrupted run's does.
    let steps = |dir: &Path| -> Vec<u64> {
        std::fs::read_to_string(dir.join("metrics.jsonl"))
            .expect("metrics")
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("json line"))
            .filter(|v| v["kind"] == "step")
            .map(|v| v["step"].as_u64().expect("step"))
            .collect()
    };
    assert_eq!(steps(&run), steps(&tmp.path().join("whole")));
    assert_eq!(steps(&run), (1..=6).collect::<Vec<_>>());
    let (a, b) = (weights(&resumed.networks), weights(&whole.networks));
    let differ: Vec<&String> = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x != y)
        .map(|(x, _)| &x.0)
        .collect();
    assert!(
        differ.is_empty(),
        "{} of {} tensors differ: {:?}",
        differ.len(),
        a.len(),
        &differ[..differ.len().min(8)]
    );
}

/// The ablation's pairing: a warm-up stage on its own (`stop_after_epochs`), then a new run
/// started from its last checkpoint (`start_from`), equals the uninterrupted run bit for bit
/// when the configuration is the same; and the started run resumes from its own first
/// checkpoint, never from scratch.
#[test]
fn a_run_started_from_a_warm_up_checkpoint_continues_it_exactly() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let cfg = tiny_config(3, 2);
    let whole = train(&cfg, &options(&tmp.path().join("whole"))).expect("uninterrupted");

    let mut warm = options(&tmp.path().join("warmup"));
    warm.stop_after_epochs = Some(1);
    let stage = train(&cfg, &warm).expect("warm-up stage");
    assert_eq!(stage.steps, 3);
    assert!(
        !stage.run_dir.join("depth.bpk").exists(),
        "no final weights after a stage"
    );
    let ckpt = stage.run_dir.join("checkpoints/epoch-000");

    let mut row = options(&tmp.path().join("row"));
    row.start_from = Some(ckpt.clone());
    let boosted = train(&cfg, &row).expect("started from the checkpoint");
    assert_eq!(boosted.steps, 6);
    assert_eq!(boosted.losses, whole.losses[3..].to_vec());
    assert_eq!(weights(&boosted.networks), weights(&whole.networks));
    assert!(
        row.run_dir
            .join("checkpoints/start-0000003/state.json")
            .exists()
    );

    // Killed before its first own checkpoint: the resume starts at the warm-up's position.
    let mut cut = options(&tmp.path().join("cut"));
    cut.start_from = Some(ckpt);
    cut.stop_after_steps = Some(4);
    train(&cfg, &cut).expect("one step");
    std::fs::remove_dir_all(cut.run_dir.join("checkpoints/step-0000004")).unwrap();
    std::fs::write(cut.run_dir.join("checkpoints/LATEST"), "start-0000003").unwrap();
    let mut again = options(&cut.run_dir);
    again.resume = true;
    let resumed = train(&cfg, &again).expect("resumed");
    assert_eq!(resumed.losses, whole.losses[3..].to_vec());
}

#[test]
fn monovit_backbone_trains_with_its_own_encoder_learning_rate() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut cfg = tiny_config(2, 1);
    cfg.model.backbone = model::Backbone::Monovit; // width 8: the reduced preset
    cfg.schedule.optimizer = train::config::Optimizer::Adamw;
    cfg.schedule.weight_decay = 0.01;
    // The encoder group's rate is a millionth of the rest: its weights must barely move.
    cfg.schedule.encoder_learning_rate = Some(1e-9);
    cfg.run.checkpoint_every_steps = Some(1);

    let summary = train(&cfg, &options(&tmp.path().join("run"))).expect("MonoViT trains");
    assert_eq!(summary.steps, 2);
    assert!(summary.losses.iter().all(|v| v.is_finite()));
    assert_eq!(summary.networks.depth.backbone(), model::Backbone::Monovit);
    // Step 2's update: the weights after step 1 (its checkpoint) against the final ones.
    let mut step1 = train::Networks::init(&cfg.model, &Device::flex().autodiff());
    let ckpt = summary
        .run_dir
        .join("checkpoints/step-0000001/networks.bpk");
    model::weights::load_burnpack(&mut step1, &ckpt, "networks").expect("step-1 checkpoint");
    let init = weights(&step1);
    let after = weights(&summary.networks);
    let change = |prefix: &str| -> f32 {
        let mut seen = 0;
        let mut max = 0.0f32;
        for ((name, a), (name_b, b)) in init.iter().zip(&after) {
            assert_eq!(name, name_b);
            // Learned parameters only: BatchNorm running statistics move at any rate.
            if !name.contains("running_")
                && name
                    .replacen("depth.Monovit.", "depth.", 1)
                    .starts_with(prefix)
            {
                seen += 1;
                for (x, y) in a.iter().zip(b) {
                    max = max.max((x - y).abs());
                }
            }
        }
        assert!(seen > 0, "no parameter under {prefix}");
        max
    };
    // Parameter names: `depth.[variant.]encoder.…`, `depth.[variant.]decoder.…`, `pose.…`.
    let enc = change("depth.encoder.");
    let dec = change("depth.decoder.");
    let pose = change("pose.");
    assert!(enc < 1e-6, "encoder moved by {enc} at lr 1e-9");
    assert!(dec > 1e-4, "decoder moved only {dec} at lr 1e-3");
    assert!(pose > 1e-4, "pose net moved only {pose} at lr 1e-3");
}

#[test]
fn monodepth2_rows_of_the_ablation_table_train() {
    let _serial = serial();
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    for name in ["md2_skip1", "md2_skip4", "md2_wide4"] {
        let tmp = tempfile::tempdir().expect("tempdir");
        let row = TrainConfig::load(&configs.join(format!("{name}.toml"))).expect("config loads");
        let mut cfg = tiny_config(2, 1);
        cfg.name = name.into();
        cfg.method = row.method.clone();
        let summary = train(&cfg, &options(&tmp.path().join("run")))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(summary.steps, 2, "{name}");
        assert!(
            summary.losses.iter().all(|v| v.is_finite() && *v > 0.0),
            "{name}: {:?}",
            summary.losses
        );
    }
}

/// A few steps on lavapipe (software Vulkan): the trainer runs on a CubeCL backend too.
#[cfg(feature = "wgpu")]
#[test]
fn trains_a_few_steps_on_wgpu() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let cfg = tiny_config(2, 1);
    let mut opts = options(&tmp.path().join("run"));
    opts.device = test_support::wgpu_device(|| Device::wgpu(Default::default())).autodiff();
    let summary = train(&cfg, &opts).expect("training on wgpu");
    assert_eq!(summary.steps, 2);
    assert!(
        summary.losses.iter().all(|v| v.is_finite() && *v > 0.0),
        "{:?}",
        summary.losses
    );
    assert!(summary.run_dir.join("depth.bpk").exists());
}

#[test]
fn kitti_runs_are_scored_on_velodyne_with_the_garg_crop_the_synthetic_world_on_its_exact_gt() {
    use data::gt_export::GtSource;
    use eval::Scaling;
    use train::config::DatasetKind;
    use train::{ScoreRules, score_split};

    let mut cfg = tiny_config(1, 1);
    let synth = ScoreRules::for_run(&cfg, true);
    assert_eq!(synth.gt, GtSource::Improved);
    assert!(!synth.protocol.garg_crop);
    cfg.data.dataset = DatasetKind::Kitti;
    cfg.method.stereo = false;
    for test in [false, true] {
        let r = ScoreRules::for_run(&cfg, test);
        assert_eq!(r.gt, GtSource::Velodyne);
        assert!(r.protocol.garg_crop);
        assert_eq!((r.protocol.min_depth, r.protocol.max_depth), (1e-3, 80.0));
        assert_eq!(r.protocol.scaling, Scaling::Median);
    }
    // A stereo-trained model knows its scale: the end-of-run test uses Monodepth2's × 5.4.
    cfg.method.stereo = true;
    assert_eq!(
        ScoreRules::for_run(&cfg, true).protocol.scaling,
        Scaling::Stereo
    );
    assert_eq!(
        ScoreRules::for_run(&cfg, false).protocol.scaling,
        Scaling::Median
    );
    // This world is made without scans: every image lacks velodyne ground truth, and scoring
    // stops at the first, naming its file (`baseboost eval kitti --split eigen` scores the same rules
    // on a world with scans in the cli tests).
    let device = Device::flex();
    let nets = train::Networks::init(&cfg.model, &device);
    let scoring = train::Scoring {
        limit: Some(2),
        ..train::Scoring::validation(&cfg)
    };
    let e = score_split(&nets.depth, &scoring, &device).expect_err("no scans in this world");
    assert!(
        e.to_string().contains("velodyne_points") && e.to_string().contains(".bin"),
        "{e}"
    );
}

#[test]
fn resume_falls_back_past_a_corrupt_checkpoint_and_refuses_positions_off_the_schedule() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut cfg = tiny_config(3, 2);
    cfg.run.keep_checkpoints = Some(2);
    let whole = train(&cfg, &options(&tmp.path().join("whole"))).expect("uninterrupted");
    let run = tmp.path().join("split");
    let mut first = options(&run);
    first.stop_after_steps = Some(5); // checkpoints after steps 2, 3 (epoch end) and 4
    train(&cfg, &first).expect("first part");
    // run.keep_checkpoints = 2: step 2's checkpoint is gone, 3's and 4's remain.
    let kept = std::fs::read_dir(run.join("checkpoints"))
        .expect("checkpoints")
        .filter(|e| e.as_ref().is_ok_and(|e| e.path().is_dir()))
        .count();
    assert_eq!(kept, 2);
    // The latest checkpoint is torn: resume takes the next one and still ends where the
    // uninterrupted run does.
    let cps = run.join("checkpoints");
    let latest = std::fs::read_to_string(cps.join("LATEST")).expect("LATEST");
    std::fs::write(cps.join(latest.trim()).join("networks.bpk"), b"torn").expect("corrupt");
    let mut again = options(&run);
    again.resume = true;
    let resumed = train(&cfg, &again).expect("resumed from an older checkpoint");
    assert_eq!(resumed.steps, 6);
    assert_eq!(weights(&resumed.networks), weights(&whole.networks));
    // A state past the schedule (a hand-edited state.json) is refused, not "trained" to exit 0.
    let latest = std::fs::read_to_string(cps.join("LATEST")).expect("LATEST");
    std::fs::write(
        cps.join(latest.trim()).join("state.json"),
        r#"{"epoch":99,"step_in_epoch":0,"global_step":297}"#,
    )
    .expect("edit state");
    // Without its sums (a checkpoint from before them), so the position check itself is seen.
    std::fs::remove_file(cps.join(latest.trim()).join("SHA256SUMS")).expect("drop the sums");
    for dir in std::fs::read_dir(&cps).expect("checkpoints") {
        let dir = dir.expect("entry").path();
        if dir.is_dir() && dir.file_name() != Some(std::ffi::OsStr::new(latest.trim())) {
            std::fs::remove_dir_all(dir).expect("drop older checkpoints");
        }
    }
    let e = train(&cfg, &again).expect_err("off the schedule");
    assert!(
        e.to_string().contains("state.json") && e.to_string().contains("outside the schedule"),
        "{e}"
    );
}

/// Issue 29 item 6: one flipped bit anywhere in a checkpoint (here inside the Adam moments,
/// which load without complaint and wreck every later step) is found by the checkpoint's
/// SHA-256 sums; the resume falls back to the previous intact checkpoint and still ends exactly
/// where the uninterrupted run does.
#[test]
fn a_flipped_bit_in_a_checkpoint_is_detected_and_the_previous_one_used() {
    let _serial = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let cfg = tiny_config(3, 2);
    let whole = train(&cfg, &options(&tmp.path().join("whole"))).expect("uninterrupted");
    for victim in ["optimizer.bpk", "networks.bpk", "state.json"] {
        let run = tmp.path().join(format!("flip-{victim}"));
        let mut first = options(&run);
        first.stop_after_steps = Some(5);
        train(&cfg, &first).expect("first part");
        let cps = run.join("checkpoints");
        let latest = std::fs::read_to_string(cps.join("LATEST")).expect("LATEST");
        let file = cps.join(latest.trim()).join(victim);
        let mut bytes = std::fs::read(&file).expect("checkpoint file");
        let at = bytes.len() / 2;
        bytes[at] ^= 0x04;
        std::fs::write(&file, &bytes).expect("flip");
        // A fresh network: a clone would share the BatchNorm running statistics with `whole`.
        let mut scratch = train::Networks::init(&cfg.model, &Device::flex());
        let e =
            train::checkpoint::Checkpoints::load_networks(&cps.join(latest.trim()), &mut scratch);
        let found = train::checksum::verify(&cps.join(latest.trim()), victim);
        assert!(
            matches!(found, Err(train::TrainError::Corrupt { .. })),
            "{victim}: {found:?}"
        );
        // Any other single bit, anywhere in the file, is found the same way.
        let mut pos = 0x9E37_79B9u64;
        for _ in 0..64 {
            pos = pos.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let (byte, bit) = ((pos >> 33) as usize % bytes.len(), (pos >> 29) % 8);
            let mut other = bytes.clone();
            other[at] ^= 0x04; // undo the first flip
            other[byte] ^= 1 << bit;
            std::fs::write(&file, &other).expect("flip");
            let found = train::checksum::verify(&cps.join(latest.trim()), victim);
            assert!(
                matches!(found, Err(train::TrainError::Corrupt { .. })),
                "{victim} byte {byte} bit {bit}: {found:?}"
            );
        }
        std::fs::write(&file, &bytes).expect("the first flip again");
        if victim == "networks.bpk" {
            let e = e.expect_err("a damaged network file is refused");
            assert!(e.to_string().contains("SHA256SUMS"), "{e}");
        }
        let mut again = options(&run);
        again.resume = true;
        let resumed = train(&cfg, &again).expect("resumed from the previous checkpoint");
        assert_eq!(resumed.steps, 6, "{victim}");
        assert_eq!(
            weights(&resumed.networks),
            weights(&whole.networks),
            "{victim}"
        );
    }
}

/// Samples 1, 5 and 9 of the tiny world planned by `cfg`'s curriculum in its first epoch
/// (with their temporal neighbours when `neighbours`, else none) and collated.
fn planned_batch(
    cfg: &TrainConfig,
    neighbours: bool,
    device: &Device,
) -> (
    Vec<data::Sample>,
    train::batch::Batch,
    train::batch::PoseImages,
) {
    use curriculum::{Curriculum, SampleContext, SequenceRoom};
    use data::{Dataset, DatasetConfig, FrameRequest};
    use rand::SeedableRng;

    let dataset = Dataset::new(
        &cfg.data.root,
        &cfg.data.train_split,
        DatasetConfig::train(cfg.data.width, cfg.data.height, 7),
    )
    .expect("dataset");
    let curriculum = Curriculum::new(cfg.curriculum().expect("valid config")).expect("curriculum");
    let epoch = curriculum.epoch_plan(0, 0.0);
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(3);
    let (mut samples, mut plans) = (Vec::new(), Vec::new());
    for index in [1, 5, 9] {
        let avail = dataset.available_offsets(index);
        let room = |n: i32| if neighbours { n.max(0) as usize } else { 0 };
        let ctx = SampleContext {
            baseline: dataset.baseline(index),
            room: SequenceRoom {
                backward: room(avail.max_backward()),
                forward: room(avail.max_forward()),
            },
            stereo_available: avail.stereo,
        };
        let plan = curriculum
            .plan_sample(&epoch, &ctx, &mut rng)
            .expect("plan");
        let (offsets, stereo) = plan.sources.frames_to_load();
        samples.push(
            dataset
                .sample(index, &FrameRequest { offsets, stereo }, 0)
                .expect("sample"),
        );
        plans.push(plan);
    }
    let (batch, images) = train::batch::collate(&samples, plans, 4, device).expect("collate");
    (samples, batch, images)
}

/// A batch whose plans need no frame pair (stereo only: no temporal neighbours) runs no pose
/// forward; its stereo slot takes the known stereo transform.
#[test]
fn a_batch_without_frame_pairs_runs_no_pose_forward() {
    use curriculum::Source;

    let _serial = serial();
    let cfg = tiny_config(1, 1);
    assert!(cfg.method.stereo, "the tiny config trains with stereo");
    let device = Device::flex().autodiff();
    let (_, batch, images) = planned_batch(&cfg, false, &device);
    assert!(batch.plans.iter().all(|p| p.pose.pairs().is_empty()));
    let pose_net = model::PoseNetConfig::new().with_base_width(8).init(&device);
    let poses = train::pose::slot_poses(&pose_net, &batch, &images, &device).expect("poses");
    let slot = batch.plans[0]
        .sources
        .sources
        .iter()
        .position(|s| *s == Source::Stereo)
        .expect("a stereo slot");
    let got = poses.reprojection[slot].clone().into_data();
    let want = batch.stereo_t.clone().into_data();
    assert_eq!(got, want, "the stereo slot's pose is the stereo transform");
}

/// Issue 12 item 4: in training mode the pose network's batch norm sees one frame pair of every
/// sample at a time, as Monodepth2's `predict_poses` does (one forward of `[B, 6, H, W]` per
/// source frame). The slot poses of a Monodepth2 batch equal that per-pair reference.
#[test]
fn train_mode_pose_of_each_slot_matches_a_per_pair_forward() {
    use curriculum::Source;

    let _serial = serial();
    let mut cfg = tiny_config(1, 1);
    cfg.method.sources = curriculum::SourcesName::Md2Skip1;
    cfg.method.trimin = false;
    cfg.method.incremental = false;
    cfg.method.partial_incremental = false;
    cfg.method.error_induced = false;
    cfg.schedule.warmup_epochs = cfg.schedule.epochs;
    let device = Device::flex().autodiff();
    let (samples, batch, images) = planned_batch(&cfg, true, &device);
    device.seed(11);
    let pose_net = model::PoseNetConfig::new().with_base_width(8).init(&device);
    let poses = train::pose::slot_poses(&pose_net, &batch, &images, &device).expect("poses");

    for (offset, invert) in [(-1, true), (1, false)] {
        let slot = batch.plans[0]
            .sources
            .sources
            .iter()
            .position(|s| *s == Source::Mono(offset))
            .expect("a Monodepth2 slot");
        // Monodepth2: the pair in temporal order, inverted for a frame before the target.
        let (first, second) = if offset < 0 { (offset, 0) } else { (0, offset) };
        let mut data = Vec::new();
        for b in 0..samples.len() {
            for o in [first, second] {
                data.extend_from_slice(&images.get(b, o).expect("pose frame").data);
            }
        }
        let (h, w) = (cfg.data.height, cfg.data.width);
        let input = Tensor::<4>::from_data(
            burn::tensor::TensorData::new(data, [samples.len(), 6, h, w]),
            &device,
        );
        let (axisangle, translation) = pose_net.forward(input);
        let want = losses::transformation_from_parameters(axisangle, translation, invert)
            .expect("transform")
            .into_data()
            .try_to_vec::<f32>()
            .expect("values");
        let got = poses.reprojection[slot]
            .clone()
            .into_data()
            .try_to_vec::<f32>()
            .expect("values");
        let worst = want
            .iter()
            .zip(&got)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "slot {offset:+}: max |Δ| {worst}");
    }
}
