//! End-to-end check of `baseboost eval kitti|syns|pose` and `baseboost infer` on a tiny synthetic
//! world with the width-8 Monodepth2 fixture weights (random weights: the numbers only need to be
//! finite).

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::*;

/// The numbers of the first Markdown table row after the header separator.
fn first_row_numbers(table: &str) -> Vec<f64> {
    let row = table
        .lines()
        .skip_while(|l| !l.starts_with("|---") && !l.starts_with("| ---") && !l.starts_with("|:"))
        .nth(1)
        .unwrap_or_else(|| panic!("no table row in:\n{table}"));
    row.split('|')
        .filter_map(|c| c.split_whitespace().next()?.parse::<f64>().ok())
        .collect()
}

/// `eval kitti` on the world's test split: both protocols and splits, `--garg-crop`, `--json`
/// and its output policy.
#[test]
fn eval_kitti_scores_the_synthetic_world() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let kitti = s(dir.join("kitti"));
    let split = s(dir.join("splits/synth/test_files.txt"));
    let json = s(dir.join("kitti_report.json"));
    let _ = std::fs::remove_file(&json);
    // `baseboost eval kitti` on the world's test split, with `extra` flags.
    let eval_kitti = |extra: &[&str]| {
        let mut a = vec![
            "eval",
            "kitti",
            "--weights",
            WEIGHTS,
            "--data",
            &kitti,
            "--split-file",
            &split,
        ];
        a.extend_from_slice(extra);
        cli(&a)
    };
    let (ok, out, err) = eval_kitti(&["--split", "eigen", "--protocol", "bbd", "--json", &json]);
    assert!(ok, "eval kitti failed: {err}");
    assert!(out.contains("bbd"), "protocol not named:\n{out}");
    let nums = first_row_numbers(&out);
    assert!(
        nums.len() >= 7 && nums.iter().all(|v| v.is_finite()),
        "{out}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json written")).expect("json");
    assert!(
        !report["images"]
            .as_array()
            .expect("per-image values")
            .is_empty()
    );
    // The improved ground truth with the Garg crop switched on over the md2 preset (which
    // leaves it off there); the protocol line says which.
    for (crop, named) in [("true", "crop garg"), ("false", "crop none")] {
        let (ok, out, err) = eval_kitti(&["--split", "eigen_benchmark", "--garg-crop", crop]);
        assert!(
            ok && out.contains(named),
            "--garg-crop {crop}: {err}\n{out}"
        );
    }
    // The same command again: the report exists now and is not replaced without --overwrite;
    // `--json` onto the weights is refused even with it, before any work.
    let weights_file = Path::new(WEIGHTS).join("encoder.pth");
    let weights_file = weights_file.to_str().expect("utf-8");
    let weights_before = std::fs::read(weights_file).expect("weights");
    for (target, overwrite, why) in [
        (json.as_str(), false, "exists"),
        (weights_file, true, "input"),
    ] {
        let mut extra = vec!["--split", "eigen", "--json", target];
        if overwrite {
            extra.push("--overwrite");
        }
        let (ok, _, err) = eval_kitti(&extra);
        assert!(!ok && err.contains(why), "--json {target}: {err}");
    }
    assert_eq!(
        std::fs::read(weights_file).expect("weights"),
        weights_before
    );
}

/// `eval syns` on the world's SYNS scenes; a transposed ground-truth map is refused.
#[test]
fn eval_syns_scores_the_synthetic_scenes() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let (ok, out, err) = cli(&[
        "eval",
        "syns",
        "--weights",
        WEIGHTS,
        "--data",
        &s(dir.join("syns_bbd")),
    ]);
    assert!(ok, "eval syns failed: {err}");
    assert!(
        first_row_numbers(&out).iter().all(|v| v.is_finite()),
        "{out}"
    );
    // A transposed depth map (same values, shape header swapped) is refused, not scored.
    let bad = dir.join("syns_transposed");
    let _ = std::fs::remove_dir_all(&bad);
    copy_tree(&dir.join("syns_bbd"), &bad);
    for f in walk(&bad)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "npy"))
    {
        let mut bytes = std::fs::read(&f).expect("npy");
        let (from, to) = (b"(376, 1242", b"(1242, 376");
        let at = bytes[..128]
            .windows(from.len())
            .position(|w| w == from)
            .expect("the world's depth maps are 376x1242");
        bytes[at..at + to.len()].copy_from_slice(to);
        let out = bytes;
        std::fs::write(&f, out).expect("write npy");
    }
    let (ok, _, err) = cli(&["eval", "syns", "--weights", WEIGHTS, "--data", &s(bad)]);
    assert!(
        !ok && err.contains(".npy") && err.contains("ground truth is 376x1242"),
        "{err}"
    );
}

/// `eval pose` on the world's odometry sequence; a snippet longer than it is refused.
#[test]
fn eval_pose_scores_the_synthetic_sequence() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let odometry = s(dir.join("odometry"));
    let pose = [
        "eval",
        "pose",
        "--weights",
        WEIGHTS,
        "--data",
        &odometry,
        "--seq",
        "9",
    ];
    let (ok, out, err) = cli(&pose);
    assert!(ok, "eval pose failed: {err}");
    assert!(out.contains("| 4 |"), "no separation-4 row:\n{out}");
    // Issue 29 item 10: a snippet longer than the sequence is refused, not mislabelled.
    let (ok, _, err) = cli(&[&pose[..], &["--snippet-frames", "1000"]].concat());
    assert!(
        !ok && err.contains("--snippet-frames 1000") && err.contains("frames"),
        "{err}"
    );
}

/// `infer` on a folder of the world's images (PNG, npy, PLY each), and its output policy.
#[test]
fn infer_writes_outputs_and_follows_the_output_policy() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let split = s(dir.join("splits/synth/test_files.txt"));
    let out_dir = s(dir.join("infer_out"));
    let img = s(dir.join("kitti").join(
        std::fs::read_to_string(&split)
            .expect("split")
            .split_whitespace()
            .next()
            .expect("line"),
    ));
    let folder = format!("{img}/image_02/data");
    let _ = std::fs::remove_dir_all(&out_dir);
    let (ok, _, err) = cli(&[
        "infer",
        "--weights",
        WEIGHTS,
        &folder,
        "--out",
        &out_dir,
        "--ply",
    ]);
    assert!(ok, "infer failed: {err}");
    let n = std::fs::read_dir(&out_dir).expect("out dir").count();
    assert_eq!(n % 3, 0, "png + npy + ply per image");
    assert!(n >= 3);
    let (ok, _, err) = cli(&["infer", "--weights", WEIGHTS, &folder, "--out", &out_dir]);
    assert!(!ok && err.contains("not overwriting"), "{err}");
    // A link in --out where an output goes is never written through (it pointed outside).
    let image = std::fs::read_dir(&folder)
        .expect("images")
        .map(|e| e.expect("entry").path())
        .min()
        .expect("an image");
    let stem = image
        .file_stem()
        .expect("stem")
        .to_string_lossy()
        .into_owned();
    let link_out = dir.join("infer_link_out");
    let _ = std::fs::remove_dir_all(&link_out);
    std::fs::create_dir_all(&link_out).expect("mkdir");
    let outside = dir.join("outside_target.png");
    let _ = std::fs::remove_file(&outside);
    std::os::unix::fs::symlink(&outside, link_out.join(format!("{stem}_disp.png"))).expect("link");
    let (ok, _, err) = cli(&[
        "infer",
        "--weights",
        WEIGHTS,
        &s(image.clone()),
        "--out",
        &s(link_out),
        "--overwrite",
    ]);
    assert!(!ok && err.contains("symbolic link"), "{err}");
    assert!(!outside.exists(), "written through the link");
    // --out = the input folder: the second run's inputs include the first run's outputs,
    // which --overwrite must not replace.
    let self_out = dir.join("infer_self_out");
    let _ = std::fs::remove_dir_all(&self_out);
    std::fs::create_dir_all(&self_out).expect("mkdir");
    std::fs::copy(&image, self_out.join(format!("{stem}.png"))).expect("copy");
    let run = |overwrite: bool| {
        let mut a = vec!["infer", "--weights", WEIGHTS];
        let d = s(self_out.clone());
        let a_owned = [d.clone(), "--out".into(), d];
        a.extend(a_owned.iter().map(String::as_str));
        if overwrite {
            a.push("--overwrite");
        }
        cli(&a)
    };
    let (ok, _, err) = run(false);
    assert!(ok, "first run into the input folder: {err}");
    let before = std::fs::read(self_out.join(format!("{stem}_disp.png"))).expect("output");
    let (ok, _, err) = run(true);
    assert!(!ok && err.contains("also an input"), "{err}");
    assert_eq!(
        std::fs::read(self_out.join(format!("{stem}_disp.png"))).expect("output"),
        before
    );
    let (ok, _, err) = cli(&[
        "infer",
        "--weights",
        WEIGHTS,
        "/no/such/image.png",
        "--out",
        &out_dir,
    ]);
    assert!(!ok && err.contains("/no/such/image.png"), "{err}");
}

/// `eval kitti --gt` reads a NumPy `gt_depths.npz` (here the plain N x H x W layout numpy
/// writes for maps of one size, made from `export-gt`'s file; Monodepth2's object-array layout
/// is checked against numpy-made files in the data crate) and scores exactly as the computed
/// ground truth and the safetensors file do; a map count other than the split's is refused.
#[test]
fn eval_kitti_reads_numpy_ground_truth() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let kitti = s(dir.join("kitti"));
    let split = dir.join("splits/synth/test_files.txt");
    let eval = |extra: &[&str]| {
        let mut a = vec![
            "eval",
            "kitti",
            "--weights",
            WEIGHTS,
            "--data",
            &kitti,
            "--split-file",
            split.to_str().expect("utf-8"),
            "--split",
            "eigen",
        ];
        a.extend_from_slice(extra);
        cli(&a)
    };
    let st = dir.join("npz_test_gt.safetensors");
    let (ok, _, err) = cli(&[
        "export-gt",
        "--data",
        &kitti,
        "--split-file",
        &s(split.clone()),
        "--gt",
        "velodyne",
        "--out",
        &s(st.clone()),
        "--overwrite",
    ]);
    assert!(ok, "export-gt: {err}");
    let gt = data::gt_export::read_gt(&st).expect("exported ground truth");
    let (h, w) = (gt.depths[0].height, gt.depths[0].width);
    assert!(gt.depths.iter().all(|d| (d.height, d.width) == (h, w)));
    let stacked: Vec<f32> = gt.depths.iter().flat_map(|d| d.data.clone()).collect();
    let n = gt.depths.len();
    let npz = dir.join("npz_test_gt_depths.npz");
    data::npy::write_npz_f32(&npz, &[("data", &[n, h, w], &stacked)]).expect("npz");

    let (ok, computed, err) = eval(&[]);
    assert!(ok, "computed ground truth: {err}");
    let want = first_row_numbers(&computed);
    for file in [&st, &npz] {
        let (ok, out, err) = eval(&["--gt", &s(file.clone())]);
        assert!(ok, "--gt {}: {err}", file.display());
        assert_eq!(
            first_row_numbers(&out),
            want,
            "--gt {}:\n{out}",
            file.display()
        );
    }

    let short = dir.join("npz_test_short.npz");
    let m = n - 1;
    data::npy::write_npz_f32(&short, &[("data", &[m, h, w], &stacked[..m * h * w])]).expect("npz");
    let (ok, _, err) = eval(&["--gt", &s(short)]);
    assert!(
        !ok && err.contains("npz_test_short.npz")
            && err.contains("test_files.txt")
            && err.contains(&format!("{m} depth maps"))
            && err.contains(&format!("lists {n} images")),
        "{err}"
    );
}

#[test]
fn baselines_reports_and_trained_run_folders_work_end_to_end() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let kitti = s(dir.join("kitti"));
    let test_split = s(dir.join("splits/synth/test_files.txt"));

    // `baseboost baselines`: one non-negative b per split line, in a new five-column file.
    let train_split = dir.join("splits/synth/train_files.txt");
    let out = dir.join("generated_baselines.txt");
    let _ = std::fs::remove_file(&out);
    let args = [
        "baselines",
        "--pose-weights",
        WEIGHTS,
        "--split",
        &s(train_split.clone()),
        "--data",
        &kitti,
        "--out",
        &s(out.clone()),
        "--width",
        "128",
        "--height",
        "64",
    ];
    let (ok, stdout, err) = cli(&args);
    assert!(ok, "baselines failed: {err}");
    assert!(stdout.contains("stereo = 0.1"), "{stdout}");
    let lines = std::fs::read_to_string(&train_split)
        .expect("split")
        .lines()
        .count();
    let written = std::fs::read_to_string(&out).expect("baselines written");
    assert_eq!(written.lines().count(), lines);
    for l in written.lines() {
        let f: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(f.len(), 5, "{l}");
        assert_eq!(f[3], "kt");
        let b: f64 = f[4].parse().expect("number");
        assert!(b.is_finite() && b >= 0.0, "{l}");
    }
    let (ok, _, err) = cli(&args);
    assert!(!ok && err.contains("not overwriting"), "{err}");

    // `--report`: HTML with the table and example images; `--plot` for pose.
    let report = dir.join("report_kitti");
    let _ = std::fs::remove_dir_all(&report);
    let (ok, _, err) = cli(&[
        "eval",
        "kitti",
        "--weights",
        WEIGHTS,
        "--data",
        &kitti,
        "--split-file",
        &test_split,
        "--report",
        &s(report.clone()),
    ]);
    assert!(ok, "eval kitti --report failed: {err}");
    let html = std::fs::read_to_string(report.join("index.html")).expect("index.html");
    assert!(
        html.contains("<caption>KITTI eigen") && html.contains("<th>Abs Rel</th>"),
        "{html}"
    );
    // Each example row: input, prediction, GT and error at the input's size (320x96), and the
    // colour bar once.
    let input = image::open(report.join("img_001.png")).expect("input PNG");
    let pred = image::open(report.join("img_002.png")).expect("prediction PNG");
    assert_eq!((input.width(), input.height()), (320, 96));
    assert_eq!((pred.width(), pred.height()), (320, 96));
    assert!(html.contains("AbsRel |pred − gt| / gt") && html.contains("class=\"bar\""));
    assert!(html.contains(" m</span>"), "depth labels on the colour bar");
    let plot = dir.join("pose_plot.png");
    let pose_report = dir.join("report_pose");
    let _ = std::fs::remove_file(&plot);
    let _ = std::fs::remove_dir_all(&pose_report);
    let (ok, _, err) = cli(&[
        "eval",
        "pose",
        "--weights",
        WEIGHTS,
        "--data",
        &s(dir.join("odometry")),
        "--seq",
        "9",
        "--plot",
        &s(plot.clone()),
        "--report",
        &s(pose_report.clone()),
    ]);
    assert!(ok, "eval pose --plot failed: {err}");
    let png = image::open(&plot).expect("plot is a PNG");
    // Three panels: ATE against separation, the trajectory, ATE along the sequence.
    assert_eq!((png.width(), png.height()), (1560, 520));
    assert!(pose_report.join("index.html").is_file());

    // Our own run folders (burnpack + config.toml), ResNet-18 and MonoViT, through the same
    // commands.
    let img = s(dir.join("kitti").join(
        std::fs::read_to_string(&test_split)
            .expect("split")
            .split_whitespace()
            .next()
            .expect("line"),
    ));
    let mut frames: Vec<PathBuf> = std::fs::read_dir(format!("{img}/image_02/data"))
        .expect("image folder")
        .map(|e| e.expect("entry").path())
        .collect();
    frames.sort();
    let image = s(frames[0].clone());
    for backbone in ["resnet18", "monovit"] {
        let name = format!("tiny_{backbone}");
        let config = tiny_run_config(&dir, &name, backbone);
        let run = dir.join(format!("run_{backbone}"));
        let (ok, stdout, err) = train_fresh(&config, &run);
        assert!(ok, "{backbone}: train failed: {err}");
        assert!(stdout.contains("AbsRel"), "{stdout}");
        for f in [
            "depth.bpk",
            "pose.bpk",
            "results.json",
            "loss_curve.png",
            "curriculum.png",
        ] {
            assert!(run.join(f).is_file(), "{backbone}: {f} missing");
        }
        // Issue 30: the collapse verdict and its reasons travel with the results.
        let results: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run.join("results.json")).expect("results"),
        )
        .expect("valid json");
        let warnings = results["warnings"].as_array().expect("warnings array");
        assert_eq!(
            results["collapsed"].as_bool(),
            Some(!warnings.is_empty()),
            "{results}"
        );
        // Issue 31: which build, command, host and time made the run.
        let p = &results["provenance"];
        assert!(
            p["version"].as_str().is_some_and(|v| v.contains("commit "))
                && p["command_line"].as_array().is_some_and(|c| c.len() > 2)
                && p["started_utc"].as_str().is_some_and(|t| t.ends_with('Z')),
            "{p}"
        );
        let log = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
        let step: serde_json::Value =
            serde_json::from_str(log.lines().next().expect("a step")).expect("json line");
        for key in ["depth_limit_share", "disp_spread", "automask_share"] {
            let v = step[key].as_f64().unwrap_or(f64::NAN);
            assert!((0.0..=10.0).contains(&v), "{key} = {v} in {step}");
        }
        // `baseboost report RUN`: tables, figures and the epoch checkpoint's predictions.
        let (ok, _, err) = cli(&["report", &s(run.clone())]);
        assert!(ok, "{backbone}: report failed: {err}");
        let html = std::fs::read_to_string(run.join("report").join("index.html")).expect("page");
        assert!(
            html.contains("Trained by baseboost "),
            "{backbone}: no provenance"
        );
        assert_eq!(
            html.contains("Warning: "),
            !warnings.is_empty(),
            "{backbone}: the report's collapse warning"
        );
        for needle in [
            "Validation after each epoch",
            "Training curves",
            "Curriculum",
            "epoch 0: ",
        ] {
            assert!(
                html.contains(needle),
                "{backbone}: {needle} missing in the run report"
            );
        }
        let (ok, _, err) = cli(&["report", &s(run.clone())]);
        assert!(!ok && err.contains("--overwrite"), "{err}");
        // Issue 31: --overwrite replaces it; predictions come from the maps saved at
        // validation time, so every epoch has its rows even with checkpoints pruned.
        let (ok, _, err) = cli(&["report", &s(run.clone()), "--overwrite"]);
        assert!(ok, "{err}");
        assert!(run.join("val_previews/epoch_000/0.npy").is_file());
        let (ok, out, err) = cli(&[
            "eval",
            "kitti",
            "--weights",
            &s(run.clone()),
            "--data",
            &kitti,
            "--split-file",
            &test_split,
        ]);
        assert!(ok, "{backbone}: eval of the run folder failed: {err}");
        assert!(
            first_row_numbers(&out).iter().all(|v| v.is_finite()),
            "{out}"
        );
        let out_dir = dir.join(format!("infer_{backbone}"));
        let _ = std::fs::remove_dir_all(&out_dir);
        let (ok, _, err) = cli(&[
            "infer",
            "--weights",
            &s(run.join("depth.bpk")),
            &image,
            "--out",
            &s(out_dir.clone()),
        ]);
        assert!(ok, "{backbone}: infer with depth.bpk failed: {err}");
        assert_eq!(
            std::fs::read_dir(&out_dir).expect("out").count(),
            2,
            "png + npy"
        );
    }
}

/// `baseboost ablation` on the tiny world: two seeds, rows 1 and 7, one warm-up and one boosting
/// epoch of two steps; every row starts from its seed's warm-up checkpoint, and `--resume`
/// reuses the finished rows instead of training them again.
#[test]
fn ablation_pairs_rows_on_shared_warm_ups_and_resumes() {
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    // Its own world with two small SYNS images: the point-cloud metrics run per row and seed.
    let dir = small_world("ablation_world");
    let config = dir.join("ablation_base.toml");
    std::fs::write(
        &config,
        r#"name = "ablation_base"
[method]
sources = "curriculum"
trimin = true
incremental = true
partial_incremental = true
[model]
base_width = 8
[data]
dataset = "synthetic"
root = "unused: --data names the world"
train_split = "unused"
val_split = "unused"
width = 128
height = 64
[schedule]
epochs = 2
warmup_epochs = 1
lr_milestones = [2]
scales = [0, 1, 2, 3]
boosting_scales = [0]
[run]
batch_size = 2
"#,
    )
    .expect("config written");
    let out = dir.join("ablation_out");
    let _ = std::fs::remove_dir_all(&out);
    let args = |extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "ablation",
            "--config",
            &s(config.clone()),
            "--data",
            &s(dir.clone()),
            "--rows",
            "1,7",
            "--seeds",
            "1,2",
            "--steps-per-epoch",
            "2",
            "--out",
            &s(out.clone()),
            "--quiet",
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        a.extend(extra.iter().map(|x| x.to_string()));
        a
    };
    let run = |a: Vec<String>| cli(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let (ok, stdout, err) = run(args(&[]));
    assert!(ok, "ablation failed: {err}");
    assert!(
        stdout.contains("| 1 | md2_skip1 |") && stdout.contains("| 7 | bbd_c_tri_partial |"),
        "{stdout}"
    );
    assert!(stdout.contains("Paired difference to row 1"), "{stdout}");
    assert!(stdout.contains("| row | method | collapsed |"), "{stdout}");
    let paired_row7 = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with("| 7 |"))
        .expect("row 7's paired line");
    // Two seeds: mean ± std and the t interval (t(1) = 12.706) of every metric.
    assert!(paired_row7.matches(" [").count() >= 4, "{paired_row7}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("ablation.json")).expect("json"))
            .expect("valid json");
    let results = report["results"].as_array().expect("results");
    assert_eq!(results.len(), 4);
    for r in results {
        assert_eq!(r["steps"], 4, "2 warm-up + 2 boosting steps: {r}");
        for k in ["abs_rel", "rmse", "a1", "edge_acc", "edge_comp"] {
            let v = r[k].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite(), "{k} of {r}");
        }
    }
    // Each row's own log starts after its seed's warm-up.
    let first_step = |row: &str| -> u64 {
        let log = std::fs::read_to_string(out.join("seed-2").join(row).join("metrics.jsonl"))
            .expect("row metrics");
        log.lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("json line"))
            .find(|v| v["kind"] == "step")
            .and_then(|v| v["step"].as_u64())
            .expect("a step")
    };
    assert_eq!(first_step("row1-md2_skip1"), 3);
    assert_eq!(first_step("row7-bbd_c_tri_partial"), 3);
    for chart in ["ablation.png", "ablation_paired.png"] {
        let png = image::open(out.join(chart)).expect("chart is a PNG");
        assert_eq!(png.height(), 480, "{chart}");
    }

    // A new ablation never writes into a used folder; a resume must ask for the same plan.
    let (ok, _, err) = run(args(&[]));
    assert!(!ok && err.contains("not empty"), "{err}");
    let mut other = args(&["--resume"]);
    let seeds = other.iter().position(|a| a == "--seeds").expect("flag") + 1;
    other[seeds] = "1".into();
    let (ok, _, err) = run(other);
    assert!(!ok && err.contains("same flags"), "{err}");
    // Resumed with every row finished: nothing is trained again, the same results come back.
    let mtime = |p: PathBuf| {
        std::fs::metadata(p)
            .expect("file")
            .modified()
            .expect("mtime")
    };
    let weights = out.join("seed-1/row7-bbd_c_tri_partial/depth.bpk");
    let before = mtime(weights.clone());
    let (ok, stdout_again, err) = run(args(&["--resume"]));
    assert!(ok, "resume failed: {err}");
    assert_eq!(mtime(weights), before);
    assert_eq!(stdout_again, stdout);
}

/// `baseboost ablation --probe` on a tiny world: two seeds trained from scratch for three steps
/// each, scored on the validation split against the constant floor, counted; `--resume` keeps
/// the finished seeds.
#[test]
fn the_collapse_probe_counts_seeds_at_the_floor_and_resumes() {
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let dir = small_world("probe_world");
    let config = dir.join("probe.toml");
    std::fs::write(
        &config,
        r#"name = "probe_base"
[method]
sources = "md2_skip1"
trimin = false
incremental = false
partial_incremental = false
error_induced = false
[model]
base_width = 8
[data]
dataset = "synthetic"
root = "unused: --data names the world"
train_split = "unused"
val_split = "unused"
width = 128
height = 64
[schedule]
epochs = 1
warmup_epochs = 1
lr_milestones = []
lr_ramp_steps = 2
[run]
batch_size = 2
val_images = 3
"#,
    )
    .expect("config written");
    let out = dir.join("probe_out");
    let _ = std::fs::remove_dir_all(&out);
    let args: Vec<String> = [
        "ablation",
        "--probe",
        "--config",
        &s(config.clone()),
        "--data",
        &s(dir.clone()),
        "--seeds",
        "1,2",
        "--probe-steps",
        "3",
        "--out",
        &s(out.clone()),
    ]
    .iter()
    .map(|x| x.to_string())
    .collect();
    let run = || cli(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let (ok, stdout, err) = run();
    assert!(ok, "probe failed: {err}");
    // Issue 31: on a pipe the log is plain text, with a progress line at each run's last step.
    assert!(!err.contains('\x1b'), "colour codes on a pipe: {err}");
    assert!(
        err.contains("step 3/3") && err.contains("s/step"),
        "no plain progress line: {err}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("probe.json")).expect("json"))
            .expect("valid json");
    let results = v["results"].as_array().expect("results");
    assert_eq!(results.len(), 2);
    let mut collapsed = 0;
    for r in results {
        assert_eq!(
            (r["steps"].as_u64(), r["val_images"].as_u64()),
            (Some(3), Some(3)),
            "{r}"
        );
        let (model, floor) = (
            r["val_abs_rel"].as_f64().unwrap(),
            r["floor_abs_rel"].as_f64().unwrap(),
        );
        assert!(model.is_finite() && floor > 0.0, "{r}");
        assert_eq!(r["collapsed"].as_bool(), Some(model >= 0.99 * floor), "{r}");
        collapsed += usize::from(model >= 0.99 * floor);
        let share = r["depth_limit_share"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&share), "{r}");
    }
    assert_eq!(v["collapsed"].as_u64(), Some(collapsed as u64));
    assert!(
        stdout.contains(&format!("Collapsed: {collapsed} of 2 seeds")),
        "{stdout}"
    );
    // The ramp is in the steps' learning rates: 1/2, then the full rate.
    let lrs: Vec<f64> = step_records(&out.join("seed-1"))
        .iter()
        .map(|r| r["lr"].as_f64().expect("lr"))
        .collect();
    assert_eq!(lrs.len(), 3);
    assert!(
        (lrs[0] * 2.0 - lrs[1]).abs() < 1e-15 && lrs[1] == lrs[2],
        "{lrs:?}"
    );
    // The collapse signals are in every step record.
    let log = std::fs::read_to_string(out.join("seed-1/metrics.jsonl")).expect("log");
    assert!(
        log.lines()
            .all(|l| l.contains("\"depth_limit_share\"") && l.contains("\"disp_spread\""))
    );
    let (ok, again, err) = run();
    assert!(!ok && err.contains("not empty"), "{err}");
    let mut resumed = args.clone();
    resumed.push("--resume".into());
    let (ok, again_out, err) = cli(&resumed.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "resume failed: {err} {again}");
    assert_eq!(again_out, stdout);
}

/// Every tensor of a safetensors file (parameters and BatchNorm buffers), by name.
fn tensors(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("safetensors");
    let mut out: Vec<(String, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(name, view)| (name, view.data().to_vec()))
        .collect();
    out.sort();
    out
}

/// The loss and schedule fields of every step record (timings differ from run to run).
fn step_records(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("json line"))
        .filter(|v| v["kind"] == "step")
        .map(|v| {
            serde_json::json!({
                "epoch": v["epoch"], "step": v["step"], "loss": v["loss"],
                "loss_per_scale": v["loss_per_scale"], "lr": v["lr"], "tau": v["tau"],
                "k_histogram": v["k_histogram"], "automask_share": v["automask_share"],
            })
        })
        .collect()
}

/// Whether a checkpoint's temporary folder exists in `cps` (a write in progress, or torn).
fn writing_checkpoint(cps: &Path) -> bool {
    std::fs::read_dir(cps).is_ok_and(|mut d| {
        d.any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".tmp")))
    })
}

/// Issue 13: the real binary, killed with SIGKILL while it writes a checkpoint, then resumed,
/// ends with the same networks (every parameter and BatchNorm buffer, bit for bit) and the same
/// step log as a run that was never interrupted.
#[test]
fn a_run_killed_during_a_checkpoint_write_resumes_bit_for_bit() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let config = tiny_run_config(&dir, "killed", "resnet18");
    let text = std::fs::read_to_string(&config).expect("config");
    let text = text
        .replace(
            "epochs = 1\nwarmup_epochs = 1",
            "epochs = 2\nwarmup_epochs = 1",
        )
        .replace("max_steps_per_epoch = 2", "max_steps_per_epoch = 4")
        .replace("[run]\n", "[run]\ncheckpoint_every_steps = 1\n");
    std::fs::write(&config, text).expect("config written");
    let train = |out: &Path| -> Command {
        let mut c = Command::new(CLI);
        c.args([
            "train",
            "--config",
            &s(config.clone()),
            "--out",
            &s(out.to_path_buf()),
            "--quiet",
        ]);
        c
    };
    let whole = dir.join("killed_whole");
    let _ = std::fs::remove_dir_all(&whole);
    let st = train(&whole).output().expect("cli");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );

    // Kill as soon as a checkpoint's temporary folder appears; a kill that lands after the
    // rename is retried in a fresh folder, so the test ends with one torn write survived.
    let mut torn = None;
    for attempt in 0..20 {
        let run = dir.join(format!("killed_{attempt}"));
        let _ = std::fs::remove_dir_all(&run);
        let mut child = train(&run)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawn");
        let cps = run.join("checkpoints");
        let started = std::time::Instant::now();
        let mut killed = false;
        while started.elapsed() < std::time::Duration::from_secs(120) {
            let writing = writing_checkpoint(&cps);
            // Past the first checkpoint, so the resume has one to fall back on.
            if writing && cps.join("LATEST").exists() {
                child.kill().expect("SIGKILL");
                killed = true;
                break;
            }
            if child.try_wait().expect("wait").is_some() {
                break;
            }
        }
        let status = child.wait().expect("wait");
        let left = writing_checkpoint(&cps);
        if killed && !status.success() && left {
            println!("attempt {attempt}: killed during a checkpoint write");
            torn = Some(run);
            break;
        }
    }
    let run = torn.expect("no kill landed during a checkpoint write in 20 attempts");
    assert!(
        !run.join("depth.safetensors").exists(),
        "killed before the end"
    );
    // Issue 29: a resume keeps its own configuration; another one beside it is refused.
    let (ok, _, err) = cli(&[
        "train",
        "--resume",
        &s(run.clone()),
        "--config",
        &s(config.clone()),
    ]);
    assert!(!ok && err.contains("cannot be used with"), "{err}");
    let st = Command::new(CLI)
        .args(["train", "--resume", &s(run.clone()), "--quiet"])
        .output()
        .expect("cli");
    assert!(
        st.status.success(),
        "resume: {}",
        String::from_utf8_lossy(&st.stderr)
    );
    for f in ["depth.safetensors", "pose.safetensors"] {
        let (a, b) = (tensors(&run.join(f)), tensors(&whole.join(f)));
        assert_eq!(a.len(), b.len(), "{f}: tensor count");
        let differ: Vec<&String> = a
            .iter()
            .zip(&b)
            .filter(|(x, y)| x != y)
            .map(|(x, _)| &x.0)
            .collect();
        assert!(
            differ.is_empty(),
            "{f}: {} of {} tensors differ: {differ:?}",
            differ.len(),
            a.len()
        );
        assert!(
            a.iter().any(|(n, _)| n.contains("running_var")),
            "{f}: BatchNorm buffers compared"
        );
    }
    assert_eq!(step_records(&run), step_records(&whole));
    assert_eq!(step_records(&run).len(), 8);
}

/// Issue 13 item 6: inputs of the wrong kind get a message that says what is wrong, each OS
/// error once, and a bad image among `infer`'s inputs stops it before any output is written.
#[test]
fn wrong_inputs_get_clear_messages() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let kitti = s(dir.join("kitti"));
    let split = s(dir.join("splits/synth/test_files.txt"));
    let eval = |weights: &str, extra: &[&str]| {
        let mut a = vec![
            "eval",
            "kitti",
            "--weights",
            weights,
            "--data",
            &kitti,
            "--split-file",
            &split,
        ];
        a.extend_from_slice(extra);
        cli(&a)
    };
    let (ok, _, err) = eval(&format!("{WEIGHTS}/encoder.pth"), &[]);
    assert!(
        !ok && err.contains("a single .pth file") && err.contains("folder"),
        "{err}"
    );

    let config = tiny_run_config(&dir, "messages", "resnet18");
    let run = dir.join("messages_run");
    let (ok, _, err) = train_fresh(&config, &run);
    assert!(ok, "train: {err}");
    let bytes = std::fs::read(run.join("depth.bpk")).expect("depth.bpk");
    let cut = dir.join("messages_cut");
    std::fs::create_dir_all(&cut).expect("mkdir");
    std::fs::copy(run.join("config.toml"), cut.join("config.toml")).expect("config");
    // Cut inside the header (burn-store's raw "failed to fill whole buffer") and in the data.
    for len in [1000, bytes.len() / 2] {
        std::fs::write(cut.join("depth.bpk"), &bytes[..len]).expect("truncated copy");
        let (ok, _, err) = eval(&s(cut.join("depth.bpk")), &[]);
        assert!(
            !ok && err.contains("depth.bpk") && err.contains("truncated"),
            "{len}: {err}"
        );
        assert!(!err.contains("fill whole buffer"), "{err}");
    }

    let npz = dir.join("messages_gt.npz");
    std::fs::write(&npz, b"PK\x03\x04 a numpy archive").expect("npz");
    let (ok, _, err) = eval(WEIGHTS, &["--gt", &s(npz)]);
    assert!(
        !ok && err.contains("messages_gt.npz") && err.contains(".npz"),
        "{err}"
    );

    let (ok, _, err) = eval(WEIGHTS, &["--gt", &s(dir.join("no_such_gt.safetensors"))]);
    assert!(!ok && err.contains("no_such_gt.safetensors"), "{err}");
    assert_eq!(
        err.matches("os error 2").count(),
        1,
        "the OS error once: {err}"
    );

    let images = dir.join("messages_images");
    let _ = std::fs::remove_dir_all(&images);
    std::fs::create_dir_all(&images).expect("mkdir");
    let frames = dir.join("kitti/2000_01_01/2000_01_01_drive_0001_sync/image_02/data");
    for i in 0..5 {
        let name = format!("{i:010}.png");
        std::fs::copy(frames.join(&name), images.join(&name)).expect("frame");
    }
    std::fs::write(images.join("0000000005.png"), b"not a png").expect("bad image");
    let out = dir.join("messages_infer");
    let _ = std::fs::remove_dir_all(&out);
    let (ok, _, err) = cli(&[
        "infer",
        "--weights",
        WEIGHTS,
        &s(images),
        "--out",
        &s(out.clone()),
    ]);
    assert!(
        !ok && err.contains("0000000005.png") && err.contains("nothing was written"),
        "{err}"
    );
    assert!(!out.exists(), "no output folder after a refused start");
}

/// Issue 31: `--print-config` and `--set` resolve the configuration as the run would, and a
/// run folder holds TensorBoard events and `metrics.jsonl` rows with wall time and global step.
#[test]
fn overrides_print_config_and_tensorboard_events() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let config = s(tiny_run_config(&dir, "overridden", "resnet18"));
    let (ok, out, err) = cli(&[
        "train",
        "--config",
        &config,
        "--set",
        "schedule.learning_rate=1e-4",
        "--set",
        "run.seed=3",
        "--print-config",
    ]);
    assert!(ok, "{err}");
    let printed: toml::Table = toml::from_str(&out).expect("printed config is TOML");
    assert_eq!(printed["schedule"]["learning_rate"].as_float(), Some(1e-4));
    assert_eq!(printed["run"]["seed"].as_integer(), Some(3));
    // The embedded default prints too (what a `cargo install` user has).
    let (ok, out, err) = cli(&["train", "--print-config"]);
    assert!(
        ok && out.contains("[schedule]") && out.contains("lr_ramp_steps"),
        "{err}"
    );
    // A key that does not exist and a value of the wrong type are refused by name.
    for (set, needle) in [
        ("schedule.learning_rat=1", "learning_rat"),
        ("run.seed=many", "seed"),
    ] {
        let (ok, _, err) = cli(&["train", "--config", &config, "--set", set, "--print-config"]);
        assert!(
            !ok && err.contains(needle) && err.contains("--set"),
            "{set}: {err}"
        );
    }
    let (ok, _, err) = cli(&["train", "--config", &config, "--set", "seed"]);
    assert!(!ok && err.contains("section.key=value"), "{err}");

    let run = dir.join("overridden_run");
    let _ = std::fs::remove_dir_all(&run);
    let (ok, _, err) = cli(&[
        "train",
        "--config",
        &config,
        "--set",
        "run.seed=3",
        "--out",
        &s(run.clone()),
        "--quiet",
    ]);
    assert!(ok, "{err}");
    let kept: toml::Table =
        toml::from_str(&std::fs::read_to_string(run.join("config.toml")).expect("config.toml"))
            .expect("TOML");
    assert_eq!(kept["run"]["seed"].as_integer(), Some(3));

    let rows: Vec<serde_json::Value> = std::fs::read_to_string(run.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    let last_step = rows
        .iter()
        .filter(|r| r["kind"] == "step")
        .filter_map(|r| r["step"].as_u64())
        .max()
        .expect("step rows");
    let validation = rows
        .iter()
        .find(|r| r["kind"] == "validation")
        .expect("a validation row");
    assert_eq!(validation["step"].as_u64(), Some(last_step));
    for r in &rows {
        let t = r["wall_time"].as_f64().expect("wall_time on every row");
        assert!(t > 1.7e9, "{t}");
    }
    let step = rows.iter().find(|r| r["kind"] == "step").expect("step");
    assert_eq!(
        step["photometric"].as_array().map(Vec::len),
        step["loss_per_scale"].as_array().map(Vec::len)
    );

    // One event file, its records framed as TFRecords (length, CRC, payload, CRC), carrying
    // the version, the step and validation scalars and the magma previews.
    let events: Vec<PathBuf> = std::fs::read_dir(&run)
        .expect("run folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().contains("events.out.tfevents."))
        .collect();
    assert_eq!(events.len(), 1, "{events:?}");
    let bytes = std::fs::read(&events[0]).expect("events");
    let mut payloads = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let len = u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes")) as usize;
        payloads.push(&bytes[at + 12..at + 12 + len]);
        at += 12 + len + 4;
    }
    assert_eq!(at, bytes.len(), "records end with the file");
    let has = |needle: &[u8]| {
        payloads
            .iter()
            .any(|p| p.windows(needle.len()).any(|w| w == needle))
    };
    for tag in [
        &b"brain.Event:2"[..],
        b"loss/total",
        b"photometric/scale_0",
        b"train/learning_rate",
        b"val/abs_rel",
        b"val/disp_0",
        b"\x89PNG",
    ] {
        assert!(has(tag), "{}", String::from_utf8_lossy(tag));
    }
    // The version, one event per step, the validation's scalars and its three previews.
    let steps = rows.iter().filter(|r| r["kind"] == "step").count();
    let want = 1 + steps + 1 + 3;
    assert!(
        payloads.len() >= want,
        "{} events, {want} expected",
        payloads.len()
    );
}

/// Issue 31: completion scripts and manual pages come from the parser's own definitions.
#[test]
fn completions_and_manual_pages() {
    let (ok, out, err) = cli(&["completions", "bash"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("baseboost") && out.contains("--print-config"),
        "bash script"
    );
    let (ok, out, _) = cli(&["completions", "zsh"]);
    assert!(ok && out.contains("#compdef baseboost"));
    let (ok, out, err) = cli(&["man"]);
    assert!(ok && out.contains(".TH baseboost"), "{err}");
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path().to_str().expect("utf-8");
    let (ok, _, err) = cli(&["man", "--out", d]);
    assert!(ok, "{err}");
    let page = dir.path().join("baseboost-train.1");
    let text = std::fs::read_to_string(&page).expect("train page");
    assert!(
        text.contains("print\\-config") || text.contains("print-config"),
        "{text}"
    );
    // Pages already there are kept unless --overwrite.
    let (ok, _, err) = cli(&["man", "--out", d]);
    assert!(!ok && err.contains("--overwrite"), "{err}");
    assert!(cli(&["man", "--out", d, "--overwrite"]).0);
}

/// Issue 29 item 11: Ctrl-C (SIGINT) finishes the step, writes a checkpoint, says how to resume
/// and exits with 130; the resume then finishes the run.
#[test]
fn an_interrupted_run_checkpoints_and_resumes() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let config = tiny_run_config(&dir, "interrupted", "resnet18");
    let text = std::fs::read_to_string(&config)
        .expect("config")
        .replace("max_steps_per_epoch = 2", "max_steps_per_epoch = 200")
        .replace(
            "epochs = 1\nwarmup_epochs = 1",
            "epochs = 3\nwarmup_epochs = 3",
        );
    std::fs::write(&config, text).expect("config written");
    let run = dir.join("interrupted_run");
    let _ = std::fs::remove_dir_all(&run);
    let child = Command::new(CLI)
        .args([
            "train",
            "--config",
            &s(config),
            "--out",
            &s(run.clone()),
            "--quiet",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    // Once a step is logged, interrupt as a terminal's Ctrl-C does.
    let started = std::time::Instant::now();
    while !std::fs::read_to_string(run.join("metrics.jsonl")).is_ok_and(|t| t.contains("\"step\""))
    {
        assert!(started.elapsed().as_secs() < 120, "no step logged");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(sent.success());
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted after step") && err.contains("--resume"),
        "{err}"
    );
    let latest = std::fs::read_to_string(run.join("checkpoints/LATEST")).expect("a checkpoint");
    assert!(latest.trim().starts_with("step-"), "{latest}");
    assert!(!run.join("depth.bpk").exists(), "stopped before the end");
    // The resume finishes it; its train.log holds both invocations' lines.
    let (ok, _, err) = cli(&["train", "--resume", &s(run.clone()), "--quiet"]);
    assert!(ok, "{err}");
    assert!(run.join("depth.bpk").is_file() && run.join("results.json").is_file());
    let log = std::fs::read_to_string(run.join("train.log")).expect("train.log");
    assert!(log.matches("training config=").count() >= 2, "{log}");
    assert!(!log.contains('\u{1b}'), "no colour codes in train.log");
}

/// Issue 29 items 2 and 8: a run killed after its last checkpoint but before its final files,
/// and before its last validation, resumes into both: the validation line comes back and
/// `depth.bpk` and `results.json` are written.
#[test]
fn a_run_stranded_after_its_last_checkpoint_resumes_into_its_final_files() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let config = tiny_run_config(&dir, "stranded", "resnet18");
    let run = dir.join("stranded_run");
    let (ok, _, err) = train_fresh(&config, &run);
    assert!(ok, "{err}");
    // What a kill right after the last end-of-epoch checkpoint leaves.
    for f in [
        "depth.bpk",
        "pose.bpk",
        "results.json",
        "depth.safetensors",
        "pose.safetensors",
    ] {
        std::fs::remove_file(run.join(f)).expect(f);
    }
    let metrics = run.join("metrics.jsonl");
    let kept: String = std::fs::read_to_string(&metrics)
        .expect("metrics")
        .lines()
        .filter(|l| !l.contains("\"validation\""))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&metrics, kept).expect("metrics cut");
    let (ok, _, err) = cli(&["train", "--resume", &s(run.clone()), "--quiet"]);
    assert!(ok, "{err}");
    for f in ["depth.bpk", "results.json", "depth.safetensors"] {
        assert!(run.join(f).is_file(), "{f} written by the resume");
    }
    let validations = std::fs::read_to_string(&metrics)
        .expect("metrics")
        .lines()
        .filter(|l| l.contains("\"validation\""))
        .count();
    assert_eq!(validations, 1, "the last epoch's validation is back");
}

/// Issue 31 item 16: weights trained with stereo (a run's `method.stereo`, an export's
/// `use_stereo`) get the `--depth-scale 5.4` hint from `infer`, and only those.
#[test]
fn stereo_weights_get_the_depth_scale_hint() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let config = tiny_run_config(&dir, "stereo_hint", "resnet18");
    let image =
        s(dir.join("kitti/2000_01_01/2000_01_01_drive_0001_sync/image_02/data/0000000005.png"));
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR")).join("stereo_hint");
    let _ = std::fs::remove_dir_all(&scratch);
    let run = scratch.join("run");
    let (ok, _, err) = cli(&[
        "train",
        "--config",
        &s(config),
        "--set",
        "method.stereo=true",
        "--out",
        &s(run.clone()),
        "--quiet",
    ]);
    assert!(ok, "{err}");
    let export = scratch.join("export");
    let (ok, _, err) = cli(&["export", &s(run.clone()), "--out", &s(export.clone())]);
    assert!(ok, "{err}");
    for (weights, scale, hint) in [
        (s(run.clone()), "1", true),
        (s(export), "1", true),
        (s(run), "5.4", false),
        (WEIGHTS.to_string(), "1", false),
    ] {
        let out = s(scratch.join(format!("out_{}_{scale}", hint)));
        let (ok, _, err) = cli(&[
            "infer",
            "--weights",
            &weights,
            &image,
            "--out",
            &out,
            "--depth-scale",
            scale,
            "--overwrite",
        ]);
        assert!(ok, "{err}");
        assert_eq!(
            err.contains("--depth-scale 5.4"),
            hint,
            "{weights} x{scale}: {err}"
        );
    }
}
