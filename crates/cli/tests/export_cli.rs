//! `baseboost export`: a tiny run (the width-8 Monodepth2 fixture networks saved as a run folder)
//! exported, then loaded back through the Monodepth2 loaders, which must give the very same
//! outputs; the safetensors files must hold exactly what the `.pth` files hold, under Monodepth2's
//! key names (`tests/fixtures/model/md2_full_keys.json`, made by Monodepth2's own classes).
//!
//! The first test also leaves `export_check/` under cargo's test scratch folder for
//! `tests/fixtures/check_export.py` (the exported folder and `rust_outputs.safetensors`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use burn::prelude::*;
use burn::store::pytorch_reader::{PickleValue, PytorchReader};
use burn::tensor::TensorData;
use model::{Backbone, DepthModel, PoseNet, PoseNetConfig, weights};

const CLI: &str = env!("CARGO_BIN_EXE_baseboost");
const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/model");
const FILES: [&str; 4] = ["encoder", "depth", "pose_encoder", "pose"];

fn cli(args: &[&str]) -> (bool, String) {
    let out = Command::new(CLI).args(args).output().expect("running cli");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch");
    d
}

/// A run folder as `baseboost train` leaves it (config + final burnpack networks), holding the
/// width-8 fixture networks (non-trivial BatchNorm statistics) at 96 x 64.
fn tiny_run(dir: &Path, backbone: Backbone) -> PathBuf {
    let run = dir.join("run");
    std::fs::create_dir_all(&run).expect("run dir");
    let defaults = train::TrainConfig::default();
    let cfg = train::TrainConfig {
        name: "export_test".into(),
        model: train::config::ModelConfig {
            backbone,
            base_width: 8,
            ..defaults.model.clone()
        },
        data: train::config::DataConfig {
            width: 96,
            height: 64,
            ..defaults.data.clone()
        },
        method: train::config::MethodConfig {
            stereo: false,
            ..defaults.method.clone()
        },
        ..defaults
    };
    std::fs::write(run.join("config.toml"), cfg.to_toml().expect("toml")).expect("config");
    if backbone == Backbone::Resnet18 {
        let device = Device::flex();
        let md2 = Path::new(FIXTURES).join("md2_w8");
        let depth = DepthModel::Resnet(weights::load_md2_depth(&md2, &device).expect("depth"));
        weights::save_burnpack(&depth, &run.join("depth.bpk"), false).expect("depth.bpk");
        let pose = weights::load_md2_pose(&md2, &device).expect("pose");
        weights::save_burnpack(&pose, &run.join("pose.bpk"), false).expect("pose.bpk");
    }
    run
}

/// The networks of the run folder, loaded the way `baseboost eval` loads them.
fn run_networks(run: &Path, device: &Device) -> (DepthModel, PoseNet) {
    let mut depth = DepthModel::init(Backbone::Resnet18, 8, device);
    weights::load_burnpack(&mut depth, &run.join("depth.bpk"), "depth").expect("depth.bpk");
    let mut pose = PoseNetConfig::new().with_base_width(8).init(device);
    weights::load_burnpack(&mut pose, &run.join("pose.bpk"), "pose").expect("pose.bpk");
    (depth, pose)
}

/// A deterministic input in [0, 1].
///
/// # Shapes
/// -> `[1, c, 64, 96]`.
fn input(c: usize, seed: u32, device: &Device) -> Tensor<4> {
    let n = c * 64 * 96;
    let v: Vec<f32> = (0..n as u32)
        .map(|i| {
            let x = i
                .wrapping_mul(2_654_435_761)
                .wrapping_add(seed.wrapping_mul(40_503));
            (x >> 8) as f32 / (1u32 << 24) as f32
        })
        .collect();
    Tensor::from_data(TensorData::new(v, [1, c, 64, 96]), device)
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32")
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Every tensor of a `.pth` file: key -> (dtype, shape, bytes).
type Tensors = BTreeMap<String, (String, Vec<usize>, Vec<u8>)>;

fn pth_tensors(path: &Path) -> Tensors {
    let reader = PytorchReader::new(path).expect("readable .pth");
    reader
        .tensors()
        .iter()
        .map(|(k, t)| {
            let dtype = format!("{:?}", t.dtype()).to_lowercase();
            (
                k.clone(),
                (dtype, t.shape().to_vec(), t.read().expect("data").to_vec()),
            )
        })
        .collect()
}

fn safetensors_tensors(path: &Path) -> (Tensors, BTreeMap<String, String>) {
    let bytes = std::fs::read(path).expect("read");
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("safetensors");
    let tensors = st
        .tensors()
        .into_iter()
        .map(|(k, v)| {
            let dtype = format!("{:?}", v.dtype()).to_lowercase();
            (k, (dtype, v.shape().to_vec(), v.data().to_vec()))
        })
        .collect();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).expect("header");
    let meta = meta
        .metadata()
        .clone()
        .map(|m| m.into_iter().collect())
        .unwrap_or_default();
    (tensors, meta)
}

/// Monodepth2's own key names for each file (from its classes at full width).
fn reference_keys() -> BTreeMap<String, Vec<String>> {
    let text = std::fs::read_to_string(Path::new(FIXTURES).join("md2_full_keys.json"))
        .expect("md2_full_keys.json");
    let json: serde_json::Value = serde_json::from_str(&text).expect("json");
    FILES
        .iter()
        .map(|f| {
            let mut keys: Vec<String> = json[f]["keys"]
                .as_array()
                .expect("keys")
                .iter()
                .map(|e| e[0].as_str().expect("key").to_string())
                .collect();
            keys.sort();
            (f.to_string(), keys)
        })
        .collect()
}

#[test]
fn an_exported_run_loads_back_through_the_monodepth2_loaders_with_equal_outputs() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("export_check");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let run = tiny_run(&dir, Backbone::Resnet18);
    let out = dir.join("md2");
    let (ok, err) = cli(&["export", s(&run), "--out", s(&out)]);
    assert!(ok, "export failed: {err}");
    let mut written: Vec<String> = std::fs::read_dir(&out)
        .expect("out")
        .map(|e| e.expect("entry").file_name().into_string().expect("utf-8"))
        .collect();
    written.sort();
    let mut expected: Vec<String> = FILES
        .iter()
        .flat_map(|f| [format!("{f}.pth"), format!("{f}.safetensors")])
        .collect();
    expected.sort();
    assert_eq!(written, expected);

    // Through the existing Monodepth2 loaders: the same outputs, bit for bit.
    let device = Device::flex();
    let (depth, pose) = run_networks(&run, &device);
    let depth2 = DepthModel::load_folder(&out, &device).expect("exported depth loads");
    let pose2 = weights::load_md2_pose(&out, &device).expect("exported pose loads");
    let x = input(3, 1, &device);
    let pair = input(6, 2, &device);
    let (d1, d2) = (depth.forward(x.clone()), depth2.forward(x.clone()));
    let mut disps = Vec::new();
    for (scale, (a, b)) in d1.into_iter().zip(d2).enumerate() {
        let (a, b) = (values(a), values(b));
        assert_eq!(max_abs_diff(&a, &b), 0.0, "disparity at scale {scale}");
        disps.push(a);
    }
    let ((aa1, t1), (aa2, t2)) = (pose.forward(pair.clone()), pose2.forward(pair.clone()));
    let (aa1, t1) = (values(aa1), values(t1));
    assert_eq!(max_abs_diff(&aa1, &values(aa2)), 0.0, "axis-angle");
    assert_eq!(max_abs_diff(&t1, &values(t2)), 0.0, "translation");

    // Issue 29: a safetensors-only export loads through the same loaders, to the same outputs.
    let st_only = dir.join("md2_safetensors");
    let (ok, err) = cli(&[
        "export",
        s(&run),
        "--out",
        s(&st_only),
        "--format",
        "safetensors",
    ]);
    assert!(ok, "export failed: {err}");
    let depth3 = DepthModel::load_folder(&st_only, &device).expect("safetensors depth loads");
    let pose3 = weights::load_md2_pose(&st_only, &device).expect("safetensors pose loads");
    for (scale, (a, b)) in depth3
        .forward(x.clone())
        .into_iter()
        .zip(&disps)
        .enumerate()
    {
        assert_eq!(
            max_abs_diff(&values(a), b),
            0.0,
            "safetensors disparity {scale}"
        );
    }
    let (aa3, t3) = pose3.forward(pair.clone());
    assert_eq!(
        max_abs_diff(&aa1, &values(aa3)),
        0.0,
        "safetensors axis-angle"
    );
    assert_eq!(
        max_abs_diff(&t1, &values(t3)),
        0.0,
        "safetensors translation"
    );

    // Monodepth2's extras in encoder.pth, as plain pickle values.
    let PickleValue::Dict(extras) =
        PytorchReader::read_pickle_data(out.join("encoder.pth"), None).expect("pickle")
    else {
        panic!("encoder.pth is not a dict");
    };
    assert!(matches!(extras.get("height"), Some(PickleValue::Int(64))));
    assert!(matches!(extras.get("width"), Some(PickleValue::Int(96))));
    assert!(matches!(
        extras.get("use_stereo"),
        Some(PickleValue::Bool(false))
    ));

    // Monodepth2's key names (incl. num_batches_tracked and the unused fc), and the safetensors
    // files hold the same tensors as the .pth files.
    let reference = reference_keys();
    for f in FILES {
        let pth = pth_tensors(&out.join(format!("{f}.pth")));
        let keys: Vec<String> = pth.keys().cloned().collect();
        assert_eq!(keys, reference[f], "{f}.pth keys");
        let counters: Vec<&String> = pth
            .iter()
            .filter(|(_, (dtype, _, _))| dtype != "f32")
            .map(|(k, _)| k)
            .collect();
        assert!(
            counters.iter().all(|k| k.ends_with("num_batches_tracked")
                && pth[*k].0 == "i64"
                && pth[*k].1.is_empty()),
            "{f}: {counters:?}"
        );
        let (st, meta) = safetensors_tensors(&out.join(format!("{f}.safetensors")));
        assert_eq!(st, pth, "{f}.safetensors vs {f}.pth");
        let want_meta: BTreeMap<String, String> = if f == "encoder" {
            [("height", "64"), ("width", "96"), ("use_stereo", "false")]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        } else {
            BTreeMap::new()
        };
        assert_eq!(meta, want_meta, "{f}.safetensors metadata");
    }

    // What the PyTorch check compares against (tests/fixtures/check_export.py).
    let mut outputs: Vec<(String, Vec<usize>, Vec<f32>)> = vec![
        ("depth_input".into(), vec![1, 3, 64, 96], values(x)),
        ("pose_input".into(), vec![1, 6, 64, 96], values(pair)),
        ("axisangle".into(), vec![1, 3], aa1),
        ("translation".into(), vec![1, 3], t1),
    ];
    for (scale, d) in disps.into_iter().enumerate() {
        let k = 1 << scale;
        outputs.push((format!("disp_{scale}"), vec![1, 1, 64 / k, 96 / k], d));
    }
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = outputs
        .into_iter()
        .map(|(k, shape, v)| (k, shape, v.iter().flat_map(|x| x.to_le_bytes()).collect()))
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
        .iter()
        .map(|(k, shape, b)| {
            let view =
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), b)
                    .expect("view");
            (k.clone(), view)
        })
        .collect();
    safetensors::serialize_to_file(views, None, &dir.join("rust_outputs.safetensors"))
        .expect("rust outputs");
}

#[test]
fn export_follows_the_output_policy_and_refuses_what_it_cannot_write() {
    let dir = scratch("export_policy");
    let run = tiny_run(&dir, Backbone::Resnet18);
    let out = dir.join("md2");

    let (ok, err) = cli(&["export", s(&run), "--out", s(&out), "--format", "pth"]);
    assert!(ok, "{err}");
    let names: Vec<String> = std::fs::read_dir(&out)
        .expect("out")
        .map(|e| e.expect("entry").file_name().into_string().expect("utf-8"))
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
    assert!(names.iter().all(|n| n.ends_with(".pth")), "{names:?}");

    // An existing file needs --overwrite; with it the files are replaced by equal ones.
    let before = std::fs::read(out.join("depth.pth")).expect("depth.pth");
    let (ok, err) = cli(&["export", s(&run), "--out", s(&out), "--format", "pth"]);
    assert!(!ok && err.contains("--overwrite"), "{err}");
    let (ok, err) = cli(&[
        "export",
        s(&run),
        "--out",
        s(&out),
        "--format",
        "pth",
        "--overwrite",
    ]);
    assert!(ok, "{err}");
    assert_eq!(
        std::fs::read(out.join("depth.pth")).expect("depth.pth"),
        before,
        "deterministic"
    );

    // Nothing of the run is replaced, even with --overwrite: depth.safetensors is the run's own.
    std::fs::write(run.join("depth.safetensors"), b"the run's").expect("write");
    let (ok, err) = cli(&[
        "export",
        s(&run),
        "--out",
        s(&run),
        "--format",
        "safetensors",
        "--overwrite",
    ]);
    assert!(!ok && err.contains("input"), "{err}");
    assert_eq!(
        std::fs::read(run.join("depth.safetensors")).expect("read"),
        b"the run's"
    );

    #[cfg(unix)]
    {
        let link = dir.join("link");
        std::os::unix::fs::symlink(&out, &link).expect("symlink");
        let (ok, err) = cli(&["export", s(&run), "--out", s(&link), "--overwrite"]);
        assert!(!ok && err.contains("symbolic link"), "{err}");
    }

    let (ok, err) = cli(&["export", s(&out), "--out", s(&dir.join("x"))]);
    assert!(!ok && err.contains("not a run folder"), "{err}");

    let vit = tiny_run(&scratch("export_policy_vit"), Backbone::Monovit);
    let (ok, err) = cli(&["export", s(&vit), "--out", s(&dir.join("vit"))]);
    assert!(!ok && err.contains("MonoViT"), "{err}");
    assert!(!dir.join("vit").exists(), "nothing written");
}
