//! Weight files: our own checkpoint formats round-trip exactly, and bad files give one clear
//! error that names the file and lists what does not fit.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::tensor::Distribution;
use model::weights::{self, WeightsError};
use model::{DepthNetConfig, MAX_DEPTH, MIN_DEPTH, ResnetEncoderConfig, disp_to_depth};

fn md2_w8() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/model/md2_w8")
}

fn outputs(net: &model::DepthNet, x: &Tensor<4>) -> Vec<Vec<f32>> {
    net.forward(x.clone())
        .into_iter()
        .map(|d| d.into_data().try_to_vec::<f32>().expect("f32"))
        .collect()
}

#[test]
fn burnpack_and_safetensors_round_trip_bit_exactly() {
    let device = Device::flex();
    let net = weights::load_md2_depth(&md2_w8(), &device).expect("fixture loads");
    let x = Tensor::<4>::random([1, 3, 64, 96], Distribution::Uniform(0.0, 1.0), &device);
    let want = outputs(&net, &x);
    let dir = tempfile::tempdir().expect("tempdir");

    let bpk = dir.path().join("depth.bpk");
    weights::save_burnpack(&net, &bpk, false).expect("save burnpack");
    let mut fresh = DepthNetConfig::new().with_base_width(8).init(&device);
    weights::load_burnpack(&mut fresh, &bpk, "depth network").expect("load burnpack");
    assert_eq!(outputs(&fresh, &x), want);

    let st = dir.path().join("depth.safetensors");
    weights::save_safetensors(&net, &st).expect("save safetensors");
    let mut fresh = DepthNetConfig::new().with_base_width(8).init(&device);
    weights::load_safetensors(&mut fresh, &st, "depth network").expect("load safetensors");
    assert_eq!(outputs(&fresh, &x), want);

    // Never overwritten silently.
    let again = weights::save_safetensors(&net, &st).expect_err("refuses to overwrite");
    assert!(again.to_string().contains("not overwriting"), "{again}");
    let again = weights::save_burnpack(&net, &bpk, false).expect_err("refuses to overwrite");
    assert!(again.to_string().contains("depth.bpk"), "{again}");
}

#[test]
fn missing_file_is_named() {
    let err = weights::load_md2_depth(Path::new("/nonexistent/weights"), &Device::flex())
        .expect_err("no such folder");
    assert!(matches!(err, WeightsError::NotFound { .. }), "{err:?}");
    assert!(err.to_string().contains("/nonexistent/weights"), "{err}");
}

#[test]
fn wrong_file_for_the_module_lists_missing_and_unexpected_keys() {
    let device = Device::flex();
    let mut enc = ResnetEncoderConfig::new().with_base_width(8).init(&device);
    let err = weights::load_resnet_encoder(&mut enc, &md2_w8().join("depth.pth"))
        .expect_err("a decoder file is not an encoder");
    let msg = err.to_string();
    assert!(msg.contains("depth.pth"), "{msg}");
    match err {
        WeightsError::Mismatch {
            missing,
            unexpected,
            ..
        } => {
            // Every encoder tensor is missing and every decoder tensor is unexpected.
            assert!(
                missing.iter().any(|k| k == "encoder.conv1.weight"),
                "{missing:?}"
            );
            assert!(missing.len() >= 60, "{missing:?}");
            assert_eq!(unexpected.len(), 28, "{unexpected:?}");
        }
        other => panic!("expected a mismatch, got {other:?}"),
    }
}

#[test]
fn wrong_width_lists_every_mis_shaped_key() {
    let device = Device::flex();
    let mut enc = ResnetEncoderConfig::new().with_base_width(16).init(&device);
    let err = weights::load_resnet_encoder(&mut enc, &md2_w8().join("encoder.pth"))
        .expect_err("width 8 file into width 16 encoder");
    match err {
        WeightsError::Mismatch { mismatched, .. } => {
            assert!(
                mismatched.len() >= 40,
                "every conv/BN tensor differs: {mismatched:?}"
            );
            assert!(
                mismatched
                    .iter()
                    .any(|m| m.contains("expected [16, 3, 7, 7], found [8, 3, 7, 7]")),
                "{mismatched:?}"
            );
        }
        other => panic!("expected a mismatch, got {other:?}"),
    }
}

#[test]
fn corrupt_pth_is_a_reader_error_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = dir.path().join("encoder.pth");
    std::fs::write(&bad, b"this is not a checkpoint").expect("write");
    let err = weights::inspect(&bad).expect_err("garbage");
    assert!(matches!(err, WeightsError::Pytorch { .. }), "{err:?}");
    assert!(err.to_string().contains("encoder.pth"), "{err}");
}

#[test]
fn inspect_identifies_each_monodepth2_file() {
    let device = Device::flex();
    let id = |f: &str| weights::identify_pth(&md2_w8().join(f), &device).expect("readable");
    assert_eq!(
        id("encoder.pth").as_deref(),
        Some("ResNet encoder (1 image, base_width 8)")
    );
    assert_eq!(
        id("pose_encoder.pth").as_deref(),
        Some("ResNet encoder (2 images, base_width 8)")
    );
    assert_eq!(
        id("depth.pth").as_deref(),
        Some("depth decoder (encoder base_width 8)")
    );
    assert_eq!(id("pose.pth").as_deref(), Some("pose decoder (hidden 32)"));
    let listed = weights::inspect(&md2_w8().join("encoder.pth")).expect("readable");
    assert!(
        listed
            .iter()
            .any(|t| t.key == "encoder.layer4.1.bn2.running_var" && t.shape == [64])
    );
}

#[test]
fn disp_to_depth_spans_min_to_max_depth() {
    let device = Device::flex();
    let disp = Tensor::<1>::from_floats([0.0, 1.0, 0.5], &device);
    let (scaled, depth) = disp_to_depth(disp, MIN_DEPTH, MAX_DEPTH);
    let depth = depth.into_data().try_to_vec::<f32>().expect("f32");
    let scaled = scaled.into_data().try_to_vec::<f32>().expect("f32");
    assert!((depth[0] - 100.0).abs() < 1e-3, "{depth:?}");
    assert!((depth[1] - 0.1).abs() < 1e-6, "{depth:?}");
    // 1 / (0.01 + 9.99 * 0.5) = 0.199800...
    assert!(
        (depth[2] - 1.0 / (0.01 + 9.99 * 0.5)).abs() < 1e-6,
        "{depth:?}"
    );
    assert!((scaled[2] * depth[2] - 1.0).abs() < 1e-6);
}
