//! Issue 29 through the real binary: nothing under an input is ever an output, no output is
//! written through a symbolic link, a failed start leaves no run folder, damaged or absurd
//! inputs are refused by name, and a run's final weights are checked against their sums.

mod common;

use std::path::{Path, PathBuf};

use common::*;

fn s(p: &Path) -> String {
    p.to_str().expect("utf-8 path").to_string()
}

/// A scratch folder of this binary.
fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("reliability")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch");
    d
}

/// The first file below `dir` whose name ends with `suffix`.
fn first_file(dir: &Path, suffix: &str) -> PathBuf {
    let mut files: Vec<PathBuf> = walk(dir)
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(suffix))
        .collect();
    files.sort();
    files
        .into_iter()
        .next()
        .unwrap_or_else(|| panic!("no *{suffix} under {}", dir.display()))
}

/// Item 1: `--overwrite` replaced an image, a velodyne scan and a SYNS ground-truth map; now
/// every output under the data root is refused, and the files keep their bytes.
#[test]
fn no_output_lands_under_an_input_even_with_overwrite() {
    let w = world();
    let kitti = w.join("kitti");
    let split = w.join("splits/synth/test_files.txt");
    let image = first_file(&kitti, ".png");
    let scan = first_file(&kitti, ".bin");
    let syns_gt = first_file(&w.join("syns_patches"), ".npy");
    let before: Vec<Vec<u8>> = [&image, &scan, &syns_gt]
        .iter()
        .map(|p| std::fs::read(p).expect("input"))
        .collect();
    let attempts: Vec<Vec<String>> = vec![
        vec![
            "eval".into(),
            "kitti".into(),
            "--weights".into(),
            WEIGHTS.into(),
            "--data".into(),
            s(&kitti),
            "--split-file".into(),
            s(&split),
            "--json".into(),
            s(&image),
            "--overwrite".into(),
        ],
        vec![
            "export-gt".into(),
            "--data".into(),
            s(&kitti),
            "--split-file".into(),
            s(&split),
            "--out".into(),
            s(&scan),
            "--overwrite".into(),
        ],
        vec![
            "eval".into(),
            "syns".into(),
            "--weights".into(),
            WEIGHTS.into(),
            "--data".into(),
            s(&w.join("syns_patches")),
            "--json".into(),
            s(&syns_gt),
            "--overwrite".into(),
        ],
        // A new file inside the data root is refused too.
        vec![
            "eval".into(),
            "kitti".into(),
            "--weights".into(),
            WEIGHTS.into(),
            "--data".into(),
            s(&kitti),
            "--split-file".into(),
            s(&split),
            "--json".into(),
            s(&kitti.join("scores.json")),
        ],
    ];
    for args in &attempts {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (ok, _, err) = cli(&args);
        assert!(
            !ok && err.contains("an input of this command"),
            "{args:?}: {err}"
        );
    }
    assert!(!kitti.join("scores.json").exists());
    for (p, b) in [&image, &scan, &syns_gt].iter().zip(&before) {
        assert_eq!(
            &std::fs::read(p).expect("input"),
            b,
            "{} changed",
            p.display()
        );
    }
}

/// Items 2, 3, 5, 6 (final weights) and 12 on one trained run: a failed start leaves no
/// folder; links in a run folder or as an output folder are refused; a width of 0 is refused
/// on the pose path; a safetensors-only export loads; a flipped bit in `depth.bpk` is found.
#[test]
fn run_folders_links_widths_exports_and_damaged_weights() {
    let w = world();
    let dir = scratch("runs");
    let image = first_file(&w.join("kitti"), ".png");

    // A curriculum config whose training split has no baselines fails before any folder.
    let config = tiny_run_config(&w, "reliability", "resnet18");
    let text = std::fs::read_to_string(&config).expect("config");
    let no_baselines = dir.join("no_baselines.toml");
    std::fs::write(
        &no_baselines,
        text.replace("train_files_baselines.txt", "train_files.txt"),
    )
    .expect("config");
    let (ok, _, err) = train_fresh(&no_baselines, &dir.join("failed"));
    assert!(!ok && err.contains("no baseline"), "{err}");
    assert!(
        !dir.join("failed").exists(),
        "a failed start left its folder"
    );

    let run = dir.join("run");
    let (ok, _, err) = train_fresh(&config, &run);
    assert!(ok, "{err}");
    let sums = std::fs::read_to_string(run.join("SHA256SUMS")).expect("sums");
    assert_eq!(sums.lines().count(), 4, "{sums}");

    // A link planted in the run folder: the resume refuses it and writes nothing through it.
    let victim = dir.join("victim.json");
    std::fs::remove_file(run.join("results.json")).expect("results");
    std::os::unix::fs::symlink(&victim, run.join("results.json")).expect("symlink");
    let (ok, _, err) = cli(&["train", "--resume", &s(&run), "--quiet"]);
    assert!(!ok && err.contains("symbolic link"), "{err}");
    assert!(!victim.exists());
    std::fs::remove_file(run.join("results.json")).expect("unlink");

    // Output folders that are links: infer, report, train --out.
    let link = dir.join("out_link");
    std::fs::create_dir_all(dir.join("elsewhere")).expect("dir");
    std::os::unix::fs::symlink(dir.join("elsewhere"), &link).expect("symlink");
    for args in [
        vec![
            "infer",
            "--weights",
            &s(&run),
            &s(&image),
            "--out",
            &s(&link),
        ],
        vec!["report", &s(&run), "--out", &s(&link)],
        vec![
            "train",
            "--config",
            &s(&config),
            "--out",
            &s(&link),
            "--quiet",
        ],
    ] {
        let (ok, _, err) = cli(&args);
        assert!(!ok && err.contains("symbolic link"), "{args:?}: {err}");
    }
    assert_eq!(
        std::fs::read_dir(dir.join("elsewhere"))
            .expect("dir")
            .count(),
        0
    );

    // Width 0 on the pose path (it panicked), and a depth scale that would underflow.
    let odometry = s(&w.join("odometry"));
    let (ok, _, err) = cli(&[
        "eval",
        "pose",
        "--weights",
        &s(&run),
        "--data",
        &odometry,
        "--seq",
        "9",
        "--base-width",
        "0",
    ]);
    assert!(!ok && err.contains("base width 0"), "{err}");
    let out = s(&dir.join("scaled"));
    let (ok, _, err) = cli(&[
        "infer",
        "--weights",
        &s(&run),
        &s(&image),
        "--out",
        &out,
        "--depth-scale",
        "1e-45",
    ]);
    assert!(!ok && err.contains("--depth-scale"), "{err}");

    // The program's own safetensors-only export loads for inference and pose.
    let exported = dir.join("exported");
    let (ok, _, err) = cli(&[
        "export",
        &s(&run),
        "--out",
        &s(&exported),
        "--format",
        "safetensors",
    ]);
    assert!(ok, "{err}");
    let (ok, _, err) = cli(&[
        "infer",
        "--weights",
        &s(&exported),
        &s(&image),
        "--out",
        &s(&dir.join("inferred")),
    ]);
    assert!(ok, "{err}");
    let (ok, _, err) = cli(&[
        "eval",
        "pose",
        "--weights",
        &s(&exported),
        "--data",
        &odometry,
        "--seq",
        "9",
    ]);
    assert!(ok, "{err}");

    // A flipped bit in the final depth network is found before it is used.
    let depth = run.join("depth.bpk");
    let mut bytes = std::fs::read(&depth).expect("depth.bpk");
    let at = bytes.len() / 2;
    bytes[at] ^= 0x01;
    std::fs::write(&depth, &bytes).expect("flip");
    let (ok, _, err) = cli(&[
        "infer",
        "--weights",
        &s(&run),
        &s(&image),
        "--out",
        &s(&dir.join("damaged")),
    ]);
    assert!(
        !ok && err.contains("depth.bpk") && err.contains("SHA256SUMS"),
        "{err}"
    );
}

/// Item 10: a pose entry of 1e308 printed `inf ± NaN` with exit 0; now the file and line are
/// named.
#[test]
fn a_pose_file_with_an_absurd_entry_is_refused_by_line() {
    let w = world();
    let dir = scratch("poses");
    let odometry = dir.join("odometry");
    copy_tree(&w.join("odometry"), &odometry);
    let poses = odometry.join("poses/09.txt");
    let text = std::fs::read_to_string(&poses).expect("poses");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut third: Vec<&str> = lines[2].split_whitespace().collect();
    third[0] = "1e308";
    lines[2] = third.join(" ");
    std::fs::write(&poses, lines.join("\n")).expect("poses");
    let (ok, _, err) = cli(&[
        "eval",
        "pose",
        "--weights",
        WEIGHTS,
        "--data",
        &s(&odometry),
        "--seq",
        "9",
    ]);
    assert!(
        !ok && err.contains("09.txt:3") && err.contains("orthonormal"),
        "{err}"
    );
}

/// Item 12's messages: a Monodepth2 folder without its encoder was reported as a missing
/// `depth.bpk`, truncated tensor data as "wrong shape"; and a report with one unreadable epoch
/// failed as a whole. Item 2: an empty test split is found before the first step.
#[test]
fn damaged_weights_and_runs_are_named_for_what_they_are() {
    let w = world();
    let dir = scratch("messages");
    let image = first_file(&w.join("kitti"), ".png");
    let infer = |weights: &Path| {
        cli(&[
            "infer",
            "--weights",
            &s(weights),
            &s(&image),
            "--out",
            &s(&dir.join("out")),
        ])
    };

    let partial = dir.join("partial");
    copy_tree(Path::new(WEIGHTS), &partial);
    std::fs::remove_file(partial.join("encoder.pth")).expect("remove");
    let (ok, _, err) = infer(&partial);
    assert!(
        !ok && err.contains("no encoder.pth") && !err.contains("bpk"),
        "{err}"
    );

    // encoder.pth with its first tensor's storage cut in half (the zip itself stays valid).
    let truncated = dir.join("truncated");
    copy_tree(Path::new(WEIGHTS), &truncated);
    let enc = truncated.join("encoder.pth");
    let bytes = std::fs::read(&enc).expect("encoder.pth");
    let mut zin = zip::ZipArchive::new(std::io::Cursor::new(bytes)).expect("a zip");
    let mut out = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let mut cut = false;
    for i in 0..zin.len() {
        let mut f = zin.by_index(i).expect("member");
        let name = f.name().expect("member name").to_string();
        let mut data = Vec::new();
        std::io::Read::read_to_end(&mut f, &mut data).expect("read");
        if !cut && name.contains("/data/") && data.len() > 64 {
            data.truncate(data.len() / 2);
            cut = true;
        }
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        out.start_file(name, opts).expect("member");
        std::io::Write::write_all(&mut out, &data).expect("write");
    }
    std::fs::write(&enc, out.finish().expect("zip").into_inner()).expect("write");
    assert!(cut);
    let (ok, _, err) = infer(&truncated);
    assert!(
        !ok && err.contains("damaged") && !err.contains("wrong shape"),
        "{err}"
    );

    // A run whose test split is empty is refused before any folder is written.
    let config = tiny_run_config(&w, "messages", "resnet18");
    let empty = dir.join("empty_test.txt");
    std::fs::write(&empty, "").expect("empty split");
    let text = std::fs::read_to_string(&config).expect("config");
    let test_line = text
        .lines()
        .find(|l| l.starts_with("test_split"))
        .expect("test_split")
        .to_string();
    let bad = dir.join("empty_test.toml");
    std::fs::write(
        &bad,
        text.replace(&test_line, &format!("test_split = \"{}\"", s(&empty))),
    )
    .expect("config");
    let (ok, _, err) = train_fresh(&bad, &dir.join("never"));
    assert!(!ok && err.contains("test split is empty"), "{err}");
    assert!(!dir.join("never").exists());

    // A report with one damaged epoch preview lists it and still writes the page.
    let run = dir.join("run");
    let (ok, _, err) = train_fresh(&config, &run);
    assert!(ok, "{err}");
    std::fs::write(run.join("val_previews/epoch_000/0.npy"), b"junk").expect("damage");
    let (ok, _, err) = cli(&["report", &s(&run), "--quiet"]);
    assert!(ok, "{err}");
    let page = std::fs::read_to_string(run.join("report/index.html")).expect("page");
    assert!(page.contains("Unreadable, so not shown: epoch 0"), "{page}");
}
