//! End-to-end checks of the synthetic world written in the real layouts: every loader reads it,
//! the projection chain is consistent, generation is deterministic, manifests protect datasets,
//! and bad input gets typed errors naming the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use data::gt_export::{GtSource, collect_gt, read_gt, write_gt};
use data::kitti_raw::{ImageExt, KittiRaw};
use data::odometry::KittiOdometry;
use data::split::read_split;
use data::syns::{SynsItem, SynsLayout, read_syns_split};
use data::synth::{Drive, SynthConfig, ensure_dataset};
use data::velodyne::{generate_depth_map, read_depth_png, read_velodyne};
use data::{
    DataError, Dataset, DatasetConfig, FrameId, FrameRequest, Loader, LoaderConfig, Manifest, Side,
};

struct Fixture {
    _dir: tempfile::TempDir,
    root: PathBuf,
    manifest: Manifest,
    config: SynthConfig,
}

/// One tiny dataset shared by the tests of this file.
fn tiny() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("synth");
        let config = SynthConfig::tiny(11);
        let manifest = ensure_dataset(&root, &config).unwrap();
        Fixture {
            _dir: dir,
            root,
            manifest,
            config,
        }
    })
}

fn all_files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn manifest_reuse_and_refusal() {
    let f = tiny();
    assert_eq!(f.manifest.drives.len(), 3);
    // Same settings: reused, identical manifest.
    let again = ensure_dataset(&f.root, &f.config).unwrap();
    assert_eq!(again, f.manifest);
    // Different settings: refused with a clear error, nothing touched.
    let before = std::fs::read(f.root.join("manifest.json")).unwrap();
    let other = SynthConfig {
        seed: 12,
        ..f.config.clone()
    };
    let err = ensure_dataset(&f.root, &other).unwrap_err();
    assert!(matches!(err, DataError::ManifestMismatch { .. }), "{err}");
    assert!(err.to_string().contains("seed"), "{err}");
    assert_eq!(std::fs::read(f.root.join("manifest.json")).unwrap(), before);
    // A non-empty foreign directory is refused too.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("precious.txt"), b"x").unwrap();
    assert!(matches!(
        ensure_dataset(dir.path(), &f.config),
        Err(DataError::ManifestMismatch { .. })
    ));
}

#[test]
fn same_seed_gives_byte_identical_files() {
    let f = tiny();
    let dir = tempfile::tempdir().unwrap();
    ensure_dataset(dir.path(), &f.config).unwrap();
    let (a, b) = (all_files(&f.root), all_files(dir.path()));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in &a {
        assert!(v == &b[k], "{} differs", k.display());
    }
    assert!(a.len() > 100, "{} files", a.len());
}

#[test]
fn velodyne_projects_onto_rendered_depth() {
    let f = tiny();
    let kitti = KittiRaw::new(f.manifest.kitti_root(&f.root), ImageExt::Png);
    let folder = &f.manifest.drives[0].folder;
    let (c2c, v2c) = kitti.read_calib(folder).unwrap();
    let (mut n, mut close, mut covered) = (0usize, 0usize, 0usize);
    for frame in 0..f.config.frames as u32 {
        let pts = read_velodyne(&kitti.velodyne_path(folder, frame)).unwrap();
        let lidar = generate_depth_map(&c2c, &v2c, &pts, 2, false);
        let dense = read_depth_png(&kitti.improved_gt_path(folder, frame, Side::Left)).unwrap();
        assert_eq!((lidar.width, lidar.height), (dense.width, dense.height));
        let (w, h) = (dense.width, dense.height);
        for y in 0..h {
            for x in 0..w {
                let (l, d) = (lidar.at(x, y), dense.at(x, y));
                if l <= 0.0 {
                    continue;
                }
                n += 1;
                if d <= 0.0 {
                    continue;
                }
                covered += 1;
                // The point lies within half a pixel of the pixel centre, so on a smooth surface
                // the depths differ by at most half the local depth step ("within rounding"), plus
                // the 1/256 m quantisation of the PNG and 1 % slack.
                let step = |a: Option<f32>| a.filter(|v| *v > 0.0).map_or(0.0, |v| (v - d).abs());
                let gx = step((x > 0).then(|| dense.at(x - 1, y)))
                    .max(step((x + 1 < w).then(|| dense.at(x + 1, y))));
                let gy = step((y > 0).then(|| dense.at(x, y - 1)))
                    .max(step((y + 1 < h).then(|| dense.at(x, y + 1))));
                if (l - d).abs() <= 0.6 * (gx + gy) + 0.01 * d + 1.0 / 256.0 {
                    close += 1;
                }
            }
        }
    }
    assert!(n > 200, "only {n} projected points");
    let frac = close as f64 / covered as f64;
    // The rest are silhouettes and occlusions seen from the velodyne's different viewpoint.
    assert!(
        frac > 0.95,
        "{close} of {covered} lidar points agree with the rendered depth ({frac:.3})"
    );
}

#[test]
fn kitti_dataset_samples_and_loader() {
    let f = tiny();
    let kitti_root = f.manifest.kitti_root(&f.root);
    let train = f.manifest.split_file(&f.root, "train");
    let cfg = DatasetConfig::train(64, 32, 3);
    let ds = Arc::new(Dataset::new(&kitti_root, &train, cfg.clone()).unwrap());
    // One train drive: frames 1..=6 of 8, both sides.
    assert_eq!(ds.len(), 2 * 6);
    let first = ds.available_offsets(0);
    assert_eq!(first.max_backward(), 1);
    assert_eq!(first.max_forward(), 6);
    assert_eq!(first.symmetric_limit(), 1);
    assert!(first.stereo);
    let req = FrameRequest::symmetric(1, true);
    let s = ds.sample(0, &req, 0).unwrap();
    assert_eq!(
        s.frames.iter().map(|f| f.id).collect::<Vec<_>>(),
        vec![
            FrameId::Offset(0),
            FrameId::Offset(-1),
            FrameId::Offset(1),
            FrameId::Stereo
        ]
    );
    let sizes: Vec<(usize, usize)> = s.frames[0]
        .color
        .iter()
        .map(|i| (i.width, i.height))
        .collect();
    assert_eq!(sizes, vec![(64, 32), (32, 16), (16, 8), (8, 4)]);
    assert_eq!(s.frames[0].color_aug.len(), 1);
    assert!((s.intrinsics[0].k[0][0] - 0.58 * 64.0).abs() < 1e-5);
    assert!((s.intrinsics[2].k[1][2] - 0.5 * 8.0).abs() < 1e-6);
    let sign =
        if s.line.side == Side::Left { -1.0 } else { 1.0 } * if s.flipped { -1.0 } else { 1.0 };
    assert_eq!(s.stereo_t[0][3], sign * 0.1);
    // Determinism in (seed, epoch, index), and epochs differ somewhere.
    let s2 = ds.sample(0, &req, 0).unwrap();
    assert_eq!(s.frames[0].color_aug[0], s2.frames[0].color_aug[0]);
    let flips: Vec<bool> = (0..ds.len())
        .map(|i| ds.sample(i, &FrameRequest::default(), 5).unwrap().flipped)
        .collect();
    assert!(
        flips.iter().any(|&b| b) && flips.iter().any(|&b| !b),
        "{flips:?}"
    );
    // Requesting a frame past the sequence start is a typed error naming the file.
    let err = ds
        .sample(
            0,
            &FrameRequest {
                offsets: vec![-2],
                stereo: false,
            },
            0,
        )
        .unwrap_err();
    assert!(matches!(err, DataError::MissingFrame { .. }), "{err}");
    // Loader: batches in plan order, same content as direct loading.
    let plan: Vec<(usize, FrameRequest)> = (0..ds.len())
        .map(|i| (i, FrameRequest::symmetric(1, false)))
        .collect();
    let loader = Loader::spawn(
        ds.clone(),
        plan,
        2,
        &LoaderConfig {
            batch_size: 5,
            drop_last: true,
            prefetch: 2,
            workers: 2,
        },
    )
    .unwrap();
    assert_eq!(loader.num_batches(), 2);
    let batches: Vec<_> = loader.map(|b| b.unwrap()).collect();
    assert_eq!(batches.len(), 2);
    assert_eq!(
        batches[1].iter().map(|s| s.index).collect::<Vec<_>>(),
        vec![5, 6, 7, 8, 9]
    );
    let direct = ds.sample(7, &FrameRequest::symmetric(1, false), 2).unwrap();
    assert_eq!(batches[1][2].frames[1].color[0], direct.frames[1].color[0]);
    // Five-column baseline split: b from GT motion in pose units (0.1 = 0.54 m).
    let bl = read_split(&f.manifest.split_file(&f.root, "train_baselines")).unwrap();
    assert_eq!(bl.len(), ds.len());
    assert!(bl.iter().all(|l| {
        l.baseline
            .is_some_and(|b| (0.0..=1.6 * 0.1 / 0.54 + 1e-3).contains(&b))
    }));
}

#[test]
fn odometry_and_syns_layouts_read_back() {
    let f = tiny();
    let odo = KittiOdometry::new(f.root.join(&f.manifest.odometry_root));
    let seq = f.manifest.drives.last().unwrap().odometry_sequence.unwrap();
    assert_eq!(seq, 9);
    let poses = odo.poses(seq).unwrap();
    assert_eq!(poses.len(), f.config.frames);
    assert_eq!(odo.num_frames(seq, 2).unwrap(), f.config.frames);
    let calib = odo.calib(seq).unwrap();
    // P2 - P3 translation = fx * 0.54 m baseline.
    let fx = calib.p[2][0][0];
    assert!(((calib.p[2][0][3] - calib.p[3][0][3]) / fx - 0.54).abs() < 1e-9);
    // Odometry poses equal the drive's ground truth.
    let drive = Drive::new(&f.config, f.config.drives - 1);
    let rel = drive.relative_pose(0, 3, 0, 0);
    for r in 0..3 {
        for c in 0..4 {
            assert!((rel[(r, c)] - poses[3][(r, c)]).abs() < 1e-6, "{r} {c}");
        }
    }
    let img = data::Rgb8::load(&odo.find_image(seq, 2, 0).unwrap()).unwrap();
    assert_eq!((img.width, img.height), (f.config.width, f.config.height));

    let bbd_root = f.root.join(&f.manifest.syns_bbd_root);
    let bbd = SynsLayout::Bbd {
        syns_path: bbd_root.clone(),
        data_path: bbd_root.clone(),
    };
    let items = read_syns_split(&bbd_root.join("splits/test_files.txt")).unwrap();
    assert_eq!(items.len(), 2);
    assert_eq!(
        items[0],
        SynsItem {
            scene: "syns-scene-1".into(),
            item: "00".into()
        }
    );
    let patches_root = f.root.join(&f.manifest.syns_patches_root);
    let patches = SynsLayout::Patches {
        root: patches_root.clone(),
    };
    let pitems = read_syns_split(&patches_root.join("splits/test_files.txt")).unwrap();
    for (a, b) in items.iter().zip(&pitems) {
        let (d1, d2) = (bbd.load_depth(a).unwrap(), patches.load_depth(b).unwrap());
        assert_eq!(d1, d2);
        assert_eq!((d1.width, d1.height), f.config.syns_size);
        assert!(
            d1.data.iter().any(|&v| v > 0.0) && d1.data.contains(&0.0),
            "has depth and sky"
        );
        assert_eq!(bbd.load_image(a).unwrap(), patches.load_image(b).unwrap());
        let edges = patches.load_edges(b).unwrap().unwrap();
        let n = edges.iter().filter(|&&e| e).count();
        assert!(n > 0 && n < edges.len() / 2, "{n} edges");
    }
}

#[test]
fn gt_export_round_trip() {
    let f = tiny();
    let kitti_root = f.manifest.kitti_root(&f.root);
    let test = f.manifest.split_file(&f.root, "test");
    let dir = tempfile::tempdir().unwrap();
    for source in [GtSource::Velodyne, GtSource::Improved] {
        let gt = collect_gt(&kitti_root, &test, source).unwrap();
        assert_eq!(gt.depths.len(), f.config.frames);
        let out = dir.path().join(format!("{}.safetensors", source.as_str()));
        write_gt(&out, &test, &gt).unwrap();
        let back = read_gt(&out).unwrap();
        assert_eq!(back.source, source);
        assert_eq!(back.lines, gt.lines);
        assert_eq!(back.depths, gt.depths);
        let valid = gt.depths[0].data.iter().filter(|&&v| v > 0.0).count();
        assert!(valid > 50, "{source:?}: {valid}");
    }
}

#[test]
fn bad_inputs_are_typed_errors_naming_the_file() {
    let f = tiny();
    let dir = tempfile::tempdir().unwrap();
    let kitti_root = f.manifest.kitti_root(&f.root);
    let folder = &f.manifest.drives[0].folder;
    // Split naming a frame that is not on disk.
    let split = dir.path().join("missing_files.txt");
    std::fs::write(&split, format!("{folder} 1 l\n{folder} 99 l\n")).unwrap();
    let err = Dataset::new(&kitti_root, &split, DatasetConfig::eval(64, 32)).unwrap_err();
    assert!(matches!(err, DataError::MissingFrame { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("0000000099.png") && msg.contains("missing_files.txt:2"),
        "{msg}"
    );
    // Too few fields and an unknown side.
    std::fs::write(&split, format!("{folder} 1\n")).unwrap();
    assert!(
        Dataset::new(&kitti_root, &split, DatasetConfig::eval(64, 32))
            .unwrap_err()
            .to_string()
            .contains("missing_files.txt:1")
    );
    std::fs::write(&split, format!("{folder} 1 s\n")).unwrap();
    assert!(
        Dataset::new(&kitti_root, &split, DatasetConfig::eval(64, 32))
            .unwrap_err()
            .to_string()
            .contains("unknown side")
    );
    // Mismatched image sizes and a corrupt image inside a copied drive.
    let copy = dir.path().join("kitti");
    let src_drive = kitti_root.join(folder);
    let dst_drive = copy.join(folder);
    for side in ["image_02", "image_03"] {
        let (s, d) = (
            src_drive.join(side).join("data"),
            dst_drive.join(side).join("data"),
        );
        std::fs::create_dir_all(&d).unwrap();
        for e in std::fs::read_dir(&s).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, d.join(p.file_name().unwrap())).unwrap();
        }
    }
    let small = data::Rgb8::new(10, 10);
    small
        .save(&dst_drive.join("image_02/data/0000000002.png"))
        .unwrap();
    std::fs::write(
        dst_drive.join("image_02/data/0000000004.png"),
        b"not an image",
    )
    .unwrap();
    std::fs::write(&split, format!("{folder} 1 l\n{folder} 3 l\n")).unwrap();
    let ds = Dataset::new(&copy, &split, DatasetConfig::eval(64, 32)).unwrap();
    let err = ds
        .sample(0, &FrameRequest::symmetric(1, false), 0)
        .unwrap_err();
    assert!(
        matches!(err, DataError::SizeMismatch { got_w: 10, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("0000000002.png"), "{err}");
    let err = ds
        .sample(
            1,
            &FrameRequest {
                offsets: vec![1],
                stereo: false,
            },
            0,
        )
        .unwrap_err();
    assert!(matches!(err, DataError::Image { .. }), "{err}");
    assert!(err.to_string().contains("0000000004.png"), "{err}");
}

/// A dataset keeps each frame's resized scales once loaded: a second pass over the split (served
/// from that cache) gives the same samples as a fresh dataset, flipped and jittered ones included.
#[test]
fn frames_served_again_equal_freshly_loaded_ones() {
    let f = tiny();
    let kitti_root = f.manifest.kitti_root(&f.root);
    let train = f.manifest.split_file(&f.root, "train");
    let cfg = DatasetConfig::train(64, 32, 3);
    let req = FrameRequest::symmetric(1, true);
    let warm = Dataset::new(&kitti_root, &train, cfg.clone()).unwrap();
    for i in 0..warm.len() {
        warm.sample(i, &req, 0).unwrap();
    }
    let fresh = Dataset::new(&kitti_root, &train, cfg).unwrap();
    let mut flipped = [false, false];
    for epoch in [0, 3] {
        for i in 0..warm.len() {
            let (a, b) = (
                warm.sample(i, &req, epoch).unwrap(),
                fresh.sample(i, &req, epoch).unwrap(),
            );
            flipped[a.flipped as usize] = true;
            assert_eq!(a.full_size, b.full_size);
            assert_eq!(a.frames.len(), b.frames.len());
            for (fa, fb) in a.frames.iter().zip(&b.frames) {
                assert_eq!(fa.id, fb.id);
                assert_eq!(
                    fa.color, fb.color,
                    "sample {i} epoch {epoch} frame {:?}",
                    fa.id
                );
                assert_eq!(
                    fa.color_aug, fb.color_aug,
                    "sample {i} epoch {epoch} frame {:?}",
                    fa.id
                );
            }
        }
    }
    assert_eq!(flipped, [true, true], "both flips seen");
}
