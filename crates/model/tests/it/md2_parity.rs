//! Parity of the Monodepth2 networks with PyTorch.
//!
//! Fixtures: `tests/fixtures/make_model_fixtures.py` (torch 2.15, monodepth2 1.0.0) builds the
//! reference networks at base_width 8 with deterministic weights and non-trivial BN statistics,
//! saves them as a Monodepth2 weights folder and writes inputs/outputs as safetensors.
//! Tolerance: |rust - torch| <= 1e-4 + 1e-4 * |torch| for every element.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use model::weights::{self, Md2File};
use model::{
    DepthDecoderConfig, DepthNetConfig, PoseDecoderConfig, PoseNetConfig, ResnetEncoderConfig,
};

const ATOL: f32 = 1e-4;
const RTOL: f32 = 1e-4;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/model")
}

/// A fixture file and the tolerance its comparisons use.
struct Golden {
    file: test_support::Fixture,
    tol: (f32, f32),
}

impl Golden {
    fn load(name: &str) -> Self {
        Self {
            file: test_support::Fixture::load(&fixtures().join(name)),
            tol: (ATOL, RTOL),
        }
    }

    fn tensor<const D: usize>(&self, key: &str, device: &Device) -> Tensor<D> {
        self.file.tensor(key, device)
    }

    fn assert_close<const D: usize>(&self, key: &str, actual: Tensor<D>) {
        let (shape, want) = self.file.f32(key);
        assert_eq!(actual.dims().to_vec(), shape, "{key}: shape");
        let got = test_support::values(actual);
        test_support::assert_close(key, &got, &want, self.tol.0, self.tol.1);
    }
}

/// The depth and pose networks of the Monodepth2 fixture folder against PyTorch on `device`,
/// within `tol` (absolute, relative): every encoder feature, disparity and pose output. The
/// wgpu test runs the same body.
pub(crate) fn check_depth_and_pose(device: &Device, tol: (f32, f32)) {
    let g = Golden {
        tol,
        ..Golden::load("md2_w8_io.safetensors")
    };
    let folder = fixtures().join("md2_w8");
    let depth = weights::load_md2_depth(&folder, device).expect("depth weights load");
    let x = g.tensor::<4>("depth_input", device);
    let feats = depth.encoder.forward(x.clone());
    for (i, f) in feats.iter().enumerate() {
        g.assert_close(&format!("enc_feat_{i}"), f.clone());
    }
    for (s, d) in depth.forward(x).into_iter().enumerate() {
        g.assert_close(&format!("disp_{s}"), d);
    }

    let pose = weights::load_md2_pose(&folder, device).expect("pose weights load");
    let pair = g.tensor::<4>("pose_input", device);
    for (i, f) in pose.encoder.forward(pair.clone()).iter().enumerate() {
        g.assert_close(&format!("pose_feat_{i}"), f.clone());
    }
    let last = pose
        .encoder
        .forward(pair.clone())
        .pop()
        .expect("five features");
    let (aa, t) = pose.decoder.forward(last);
    g.assert_close("axisangle", aa);
    g.assert_close("translation", t);
    let (aa0, t0) = pose.forward(pair);
    let (want_aa, _) = g.file.f32("axisangle");
    assert_eq!(aa0.dims(), [want_aa[0], 3]);
    assert_eq!(t0.dims(), [want_aa[0], 3]);
}

#[test]
fn md2_networks_match_pytorch_on_flex() {
    check_depth_and_pose(&Device::flex(), (ATOL, RTOL));
}

/// burn's own ops (the path every backend but flex takes) on the CPU.
#[test]
fn md2_networks_match_pytorch_with_burn_ops() {
    kernels::with_burn_ops(|| check_depth_and_pose(&Device::flex(), (ATOL, RTOL)));
}

#[test]
fn torchvision_checkpoint_initialises_one_and_two_image_encoders() {
    let device = Device::flex();
    let g = Golden::load("md2_w8_io.safetensors");
    let path = fixtures().join("resnet18_w8_torchvision.pth");

    let mut enc = ResnetEncoderConfig::new().with_base_width(8).init(&device);
    weights::load_resnet_encoder(&mut enc, &path).expect("torchvision keys load");
    for (i, f) in enc
        .forward(g.tensor("depth_input", &device))
        .iter()
        .enumerate()
    {
        g.assert_close(&format!("tv_enc_feat_{i}"), f.clone());
    }

    let mut enc2 = ResnetEncoderConfig::new()
        .with_base_width(8)
        .with_num_input_images(2)
        .init(&device);
    weights::load_resnet_encoder(&mut enc2, &path).expect("conv1 repeated for 2 images");
    for (i, f) in enc2
        .forward(g.tensor("pose_input", &device))
        .iter()
        .enumerate()
    {
        g.assert_close(&format!("tv_pose_feat_{i}"), f.clone());
    }
}

#[test]
fn reflection_pad_matches_pytorch_forward_and_backward() {
    use burn::tensor::ops::PadMode;
    let device = Device::flex().autodiff();
    let g = Golden::load("reflect_pad.safetensors");
    let x = g.tensor::<4>("x", &device).require_grad();
    let w = g.tensor::<4>("weight", &device);
    let out = x.clone().pad((1, 1, 1, 1), PadMode::Reflect);
    g.assert_close("out", out.clone());
    let grads = (out * w).sum().backward();
    let gx = x.grad(&grads).expect("gradient reaches x");
    g.assert_close(
        "grad_x",
        Tensor::<4>::from_data(gx.into_data(), &Device::flex()),
    );
}

#[test]
fn full_size_parameter_counts_equal_monodepth2() {
    let device = Device::flex();
    let depth = DepthNetConfig::new().init(&device);
    let pose = PoseNetConfig::new().init(&device);
    assert_eq!(weights::trainable_params(&depth.encoder), 11_176_512);
    assert_eq!(weights::trainable_params(&depth.decoder), 3_152_724);
    assert_eq!(weights::trainable_params(&pose.encoder), 11_185_920);
    assert_eq!(weights::trainable_params(&pose.decoder), 1_314_572);
}

/// Our full-size modules, renamed to PyTorch keys, equal the key/shape lists of MD2's files
/// (`md2_full_keys.json`), ignoring only entries without a parameter of ours.
#[test]
fn full_size_modules_map_onto_monodepth2_keys() {
    let device = Device::flex();
    let text = std::fs::read_to_string(fixtures().join("md2_full_keys.json")).expect("fixture");
    let json: serde_json::Value = serde_json::from_str(&text).expect("json");
    let reference = |file: &str| -> Vec<(String, Vec<usize>)> {
        json[file]["keys"]
            .as_array()
            .expect("keys")
            .iter()
            .map(|e| {
                let key = e[0].as_str().expect("key").to_string();
                let shape = e[1]
                    .as_array()
                    .expect("shape")
                    .iter()
                    .map(|d| d.as_u64().expect("dim") as usize)
                    .collect();
                (key, shape)
            })
            .filter(|(k, _)| !k.ends_with("num_batches_tracked") && !k.starts_with("encoder.fc."))
            .collect()
    };
    let sorted = |mut v: Vec<(String, Vec<usize>)>| {
        v.sort();
        v
    };
    let enc = ResnetEncoderConfig::new().init(&device);
    let enc2 = ResnetEncoderConfig::new()
        .with_num_input_images(2)
        .init(&device);
    let dec = DepthDecoderConfig::new(enc.num_ch_enc()).init(&device);
    let pdec = PoseDecoderConfig::new(512).init(&device);
    assert_eq!(
        sorted(weights::md2_keys(&enc, Md2File::Encoder)),
        sorted(reference("encoder"))
    );
    assert_eq!(
        sorted(weights::md2_keys(&enc2, Md2File::Encoder)),
        sorted(reference("pose_encoder"))
    );
    assert_eq!(
        sorted(weights::md2_keys(&dec, Md2File::Depth)),
        sorted(reference("depth"))
    );
    assert_eq!(
        sorted(weights::md2_keys(&pdec, Md2File::Pose)),
        sorted(reference("pose"))
    );
}
