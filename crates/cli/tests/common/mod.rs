//! What the command-line test binaries share: running the binary, the tiny synthetic worlds,
//! a two-step training config. (Each test binary compiles this module; not every one uses all.)
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub const CLI: &str = env!("CARGO_BIN_EXE_baseboost");
pub const WEIGHTS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/model/md2_w8"
);

pub fn cli(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(CLI).args(args).output().expect("running cli");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `baseboost train --config CONFIG --out RUN --quiet` into a fresh `RUN`.
pub fn train_fresh(config: &Path, run: &Path) -> (bool, String, String) {
    let _ = std::fs::remove_dir_all(run);
    cli(&[
        "train",
        "--config",
        config.to_str().expect("utf-8"),
        "--out",
        run.to_str().expect("utf-8"),
        "--quiet",
    ])
}

/// The tiny world, made once for all tests of this binary (they run in parallel).
pub fn world() -> PathBuf {
    static WORLD: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    WORLD
        .get_or_init(|| {
            let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval_cli_world");
            let d = dir.to_str().expect("utf-8 path");
            let (ok, _, err) = cli(&[
                "synth", "--out", d, "--drives", "3", "--frames", "12", "--size", "320x96",
            ]);
            assert!(ok, "synth failed: {err}");
            dir
        })
        .clone()
}

/// A tiny world of its own under the target's temporary folder (no lidar, no odometry, one
/// SYNS scene of two small patches), for the tests that train several runs on it.
pub fn small_world(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let (ok, _, err) = cli(&[
        "synth",
        "--out",
        dir.to_str().expect("utf-8"),
        "--drives",
        "3",
        "--frames",
        "12",
        "--size",
        "320x96",
        "--no-lidar",
        "--odometry-drives",
        "0",
        "--syns-scenes",
        "1",
        "--syns-patches",
        "2",
        "--syns-size",
        "414x125",
    ]);
    assert!(ok, "synth failed: {err}");
    dir
}

/// Every file below `dir`.
pub fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).expect("read dir") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// Copies the tree at `from` to `to`.
pub fn copy_tree(from: &Path, to: &Path) {
    for f in walk(from) {
        let dst = to.join(f.strip_prefix(from).expect("inside"));
        std::fs::create_dir_all(dst.parent().expect("parent")).expect("mkdir");
        std::fs::copy(&f, &dst).expect("copy");
    }
}

/// A two-step training config on the test world (ResNet width 8, or MonoViT's reduced preset).
pub fn tiny_run_config(dir: &Path, name: &str, backbone: &str) -> PathBuf {
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let text = format!(
        r#"name = "{name}"
[model]
backbone = "{backbone}"
base_width = 8
[data]
dataset = "kitti"
root = "{root}"
train_split = "{train}"
val_split = "{val}"
test_split = "{test}"
width = 128
height = 64
[schedule]
epochs = 1
warmup_epochs = 1
max_steps_per_epoch = 2
lr_milestones = []
[run]
batch_size = 2
"#,
        root = s(dir.join("kitti")),
        train = s(dir.join("splits/synth/train_files_baselines.txt")),
        val = s(dir.join("splits/synth/val_files.txt")),
        test = s(dir.join("splits/synth/test_files.txt")),
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("config written");
    path
}
