//! End-to-end check of `cli eval kitti|syns|pose` and `cli infer` on a tiny synthetic world with
//! the width-8 Monodepth2 fixture weights (random weights: the numbers only need to be finite).

use std::path::{Path, PathBuf};
use std::process::Command;

const CLI: &str = env!("CARGO_BIN_EXE_cli");
const WEIGHTS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/model/md2_w8"
);

fn cli(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(CLI).args(args).output().expect("running cli");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn world() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval_cli_world");
    let d = dir.to_str().expect("utf-8 path");
    let (ok, _, err) = cli(&[
        "synth", "--out", d, "--drives", "3", "--frames", "12", "--size", "320x96",
    ]);
    assert!(ok, "synth failed: {err}");
    dir
}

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

#[test]
fn eval_and_infer_run_on_the_synthetic_world() {
    let dir = world();
    let s = |p: PathBuf| p.to_str().expect("utf-8").to_string();
    let kitti = s(dir.join("kitti"));
    let split = s(dir.join("splits/synth/test_files.txt"));
    let json = s(dir.join("kitti_report.json"));
    let _ = std::fs::remove_file(&json);
    let (ok, out, err) = cli(&[
        "eval",
        "kitti",
        "--weights",
        WEIGHTS,
        "--data",
        &kitti,
        "--split",
        "eigen",
        "--protocol",
        "bbd",
        "--split-file",
        &split,
        "--json",
        &json,
    ]);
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

    let (ok, out, err) = cli(&[
        "eval",
        "pose",
        "--weights",
        WEIGHTS,
        "--data",
        &s(dir.join("odometry")),
        "--seq",
        "9",
    ]);
    assert!(ok, "eval pose failed: {err}");
    assert!(out.contains("| 4 |"), "no separation-4 row:\n{out}");

    let img = s(dir.join("kitti").join(
        std::fs::read_to_string(&split)
            .expect("split")
            .split_whitespace()
            .next()
            .expect("line"),
    ));
    let folder = format!("{img}/image_02/data");
    let out_dir = s(dir.join("infer_out"));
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
