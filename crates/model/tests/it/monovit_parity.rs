//! MonoViT (MPViT encoder + HR-Depth-style decoder) against the PyTorch reference of
//! `tests/fixtures/make_monovit_fixtures.py`:
//! - the reduced preset loaded from `tiny_encoder.pth` / `tiny_depth.pth` reproduces every
//!   encoder feature and all four disparities of `tiny_io.safetensors` on flex, within
//!   `|rust - torch| <= 1e-4 + 1e-4 |torch|` (abs + rel); the golden values were computed in float64;
//! - the full-size modules map onto exactly the keys and shapes of MonoViT's `encoder.pth` /
//!   `depth.pth` (`keys_*.json`), and have exactly the reference's parameter counts;
//! - bad files give one typed error naming the file and the problem.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot};
use burn::tensor::TensorData;
use model::WeightsError;
use model::monovit::weights::{
    load_monovit_decoder, load_monovit_encoder, load_mpvit_imagenet, module_path,
};
use model::monovit::{HrDecoderConfig, MpvitConfig};

/// Parity tolerance: absolute plus relative.
const ATOL: f32 = 1e-4;
const RTOL: f32 = 1e-4;
/// Exact parameter counts of the reference at full size (printed by the fixture script; the
/// issue's 22.60 M and 5.27 M).
const ENCODER_PARAMS: usize = 22_603_400;
const DECODER_PARAMS: usize = 5_266_708;
/// 8-bit input scale.
const U8_MAX: f32 = 255.0;

fn fixture(name: &str) -> PathBuf {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/monovit"
    ))
    .join(name)
}

/// All tensors of `tiny_io.safetensors` as `(shape, f32 values)`; `x_u8` converted to `[0, 1]`.
fn read_io() -> BTreeMap<String, (Vec<usize>, Vec<f32>)> {
    let bytes = std::fs::read(fixture("tiny_io.safetensors")).expect("fixture present");
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("valid safetensors");
    st.tensors()
        .into_iter()
        .map(|(name, view)| {
            let data = view.data();
            let values: Vec<f32> = match view.dtype() {
                safetensors::Dtype::U8 => data.iter().map(|&b| f32::from(b) / U8_MAX).collect(),
                safetensors::Dtype::F32 => data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                other => panic!("{name}: unexpected dtype {other:?}"),
            };
            (name, (view.shape().to_vec(), values))
        })
        .collect()
}

/// Max abs error, max rel error, and whether every element is within `ATOL + RTOL |want|`.
fn compare(got: &Tensor<4>, want: &[f32]) -> (f32, f32, bool) {
    let got: Vec<f32> = got.to_data().try_to_vec::<f32>().expect("f32 tensor");
    assert_eq!(got.len(), want.len());
    let (mut max_abs, mut max_rel, mut ok) = (0f32, 0f32, true);
    for (g, w) in got.iter().zip(want) {
        let d = (g - w).abs();
        max_abs = max_abs.max(d);
        max_rel = max_rel.max(d / w.abs().max(1e-6));
        ok &= d <= ATOL + RTOL * w.abs();
    }
    (max_abs, max_rel, ok)
}

#[test]
fn tiny_monovit_matches_pytorch_on_flex() {
    let device = Device::flex();
    let io = read_io();
    let mut encoder = MpvitConfig::tiny().init(&device);
    let mut decoder = HrDecoderConfig::tiny().init(&device);
    load_monovit_encoder(&mut encoder, &fixture("tiny_encoder.pth")).expect("tiny encoder loads");
    load_monovit_decoder(&mut decoder, &fixture("tiny_depth.pth")).expect("tiny decoder loads");

    let (x_shape, x) = &io["x_u8"];
    let x: Tensor<4> = Tensor::from_data(TensorData::new(x.clone(), x_shape.clone()), &device);
    let feats = encoder.forward(x);
    assert_eq!(feats.len(), 5);
    let disps = decoder.forward(feats.clone());
    assert_eq!(disps.len(), 4);

    let mut failures = vec![];
    let outputs = feats
        .iter()
        .enumerate()
        .map(|(i, f)| (format!("feat{i}"), f))
        .chain(
            disps
                .iter()
                .enumerate()
                .map(|(s, d)| (format!("disp{s}"), d)),
        );
    for (name, got) in outputs {
        let (shape, want) = &io[&name];
        assert_eq!(&got.dims().to_vec(), shape, "{name} shape");
        let (abs, rel, ok) = compare(got, want);
        println!("{name} {shape:?}: max abs err {abs:.3e}, max rel err {rel:.3e}");
        if !ok {
            failures.push(name);
        }
    }
    assert!(
        failures.is_empty(),
        "outside {ATOL} abs + {RTOL} rel: {failures:?}"
    );
}

/// `keys_*.json`: key -> shape, and the parameter count.
fn read_keys(name: &str) -> (BTreeMap<String, Vec<usize>>, usize) {
    let text = std::fs::read_to_string(fixture(name)).expect("fixture present");
    let doc: serde_json::Value = serde_json::from_str(&text).expect("valid json");
    let keys = doc["keys"]
        .as_object()
        .expect("keys object")
        .iter()
        .map(|(k, v)| {
            let shape = v
                .as_array()
                .expect("shape list")
                .iter()
                .map(|d| d.as_u64().expect("dim") as usize)
                .collect();
            (k.clone(), shape)
        })
        .collect();
    (
        keys,
        doc["num_params"].as_u64().expect("num_params") as usize,
    )
}

/// The module's tensors under PyTorch names and layouts (norm `weight`/`bias`, `Linear` weights
/// `[out, in]`).
fn module_keys<M: ModuleSnapshot>(m: &M) -> BTreeMap<String, Vec<usize>> {
    m.collect(None, Some(Box::new(BurnToPyTorchAdapter)), false)
        .into_iter()
        .map(|t| (t.name.clone(), t.shape.to_vec()))
        .collect()
}

/// Learnable parameters as PyTorch's `parameters()` counts them: burn's `num_params` also counts
/// BatchNorm running statistics (PyTorch buffers).
fn learnable_params<M: ModuleSnapshot>(m: &M) -> usize {
    module_keys(m)
        .iter()
        .filter(|(k, _)| !k.ends_with("running_mean") && !k.ends_with("running_var"))
        .map(|(_, s)| s.iter().product::<usize>())
        .sum()
}

/// Checkpoint keys through the loader's remap table, ignored keys dropped.
fn mapped_keys(keys: &BTreeMap<String, Vec<usize>>, decoder: bool) -> BTreeMap<String, Vec<usize>> {
    keys.iter()
        .filter_map(|(k, s)| module_path(k, decoder).map(|p| (p, s.clone())))
        .collect()
}

fn assert_same_keys(want: &BTreeMap<String, Vec<usize>>, got: &BTreeMap<String, Vec<usize>>) {
    let missing: Vec<_> = want.keys().filter(|k| !got.contains_key(*k)).collect();
    let extra: Vec<_> = got.keys().filter(|k| !want.contains_key(*k)).collect();
    let shapes: Vec<_> = want
        .iter()
        .filter(|(k, s)| got.get(*k).is_some_and(|g| g != *s))
        .collect();
    assert!(
        missing.is_empty() && extra.is_empty() && shapes.is_empty(),
        "not in the module: {missing:?}\nnot in the checkpoint: {extra:?}\nshape differs: {shapes:?}"
    );
}

#[test]
fn full_size_encoder_maps_onto_encoder_pth_keys() {
    let device = Device::flex();
    let encoder = MpvitConfig::small().init(&device);
    let (keys, n_params) = read_keys("keys_encoder.json");
    assert_eq!(n_params, ENCODER_PARAMS);
    assert_eq!(learnable_params(&encoder), ENCODER_PARAMS);
    // burn counts the 5,128 BatchNorm channels' running mean and variance too.
    assert_eq!(encoder.num_params(), ENCODER_PARAMS + 2 * 5_128);
    assert_eq!(encoder.num_ch_enc(), [64, 128, 216, 288, 288]);
    assert_same_keys(&mapped_keys(&keys, false), &module_keys(&encoder));
    // Every ignored key but the BatchNorm counters is an alias of a shared CPE/CRPE tensor with
    // the same shape.
    for (k, s) in &keys {
        if module_path(k, false).is_none() && !k.ends_with("num_batches_tracked") {
            let (enc, rest) = k
                .split_once(".MHCA_layers.")
                .expect("an alias under MHCA_layers");
            let rest = rest.split_once('.').expect("layer index").1;
            let primary = format!("{enc}.{}", rest.trim_start_matches("factoratt_crpe."));
            assert_eq!(keys.get(&primary), Some(s), "{k} aliases {primary}");
        }
    }
}

#[test]
fn full_size_decoder_maps_onto_depth_pth_keys() {
    let device = Device::flex();
    let decoder = HrDecoderConfig::monovit().init(&device);
    let (keys, n_params) = read_keys("keys_depth.json");
    assert_eq!(n_params, DECODER_PARAMS);
    assert_eq!(learnable_params(&decoder), DECODER_PARAMS);
    assert_eq!(decoder.num_params(), DECODER_PARAMS); // no BatchNorm in the decoder
    assert_same_keys(&mapped_keys(&keys, true), &module_keys(&decoder));
    // `decoder.N.*` lists the `convs` modules again, in the same order as our fields.
    let alias_shapes: Vec<_> = keys
        .iter()
        .filter(|(k, _)| k.starts_with("decoder."))
        .map(|(_, s)| s.clone())
        .collect();
    let conv_keys = keys.keys().filter(|k| k.starts_with("convs.")).count();
    assert_eq!(alias_shapes.len(), conv_keys);
}

#[test]
fn full_size_forward_shapes() {
    let device = Device::flex();
    let encoder = MpvitConfig::small().init(&device);
    let decoder = HrDecoderConfig::monovit().init(&device);
    let x = Tensor::<4>::random([1, 3, 64, 96], burn::tensor::Distribution::Default, &device);
    let feats = encoder.forward(x);
    let dims: Vec<_> = feats.iter().map(|f| f.dims()).collect();
    assert_eq!(
        dims,
        vec![
            [1, 64, 32, 48],
            [1, 128, 16, 24],
            [1, 216, 8, 12],
            [1, 288, 4, 6],
            [1, 288, 2, 3]
        ]
    );
    let disps = decoder.forward(feats);
    let dims: Vec<_> = disps.iter().map(|d| d.dims()).collect();
    assert_eq!(
        dims,
        vec![
            [1, 1, 64, 96],
            [1, 1, 32, 48],
            [1, 1, 16, 24],
            [1, 1, 8, 12]
        ]
    );
    for d in &disps {
        let v: Vec<f32> = d.to_data().try_to_vec::<f32>().expect("f32");
        assert!(v.iter().all(|x| *x > 0.0 && *x < 1.0), "sigmoid range");
    }
}

#[test]
fn wrong_file_gives_one_error_listing_the_keys() {
    let device = Device::flex();
    let mut encoder = MpvitConfig::tiny().init(&device);
    let path = fixture("tiny_depth.pth");
    match load_monovit_encoder(&mut encoder, &path) {
        Err(e @ WeightsError::Mismatch { .. }) => {
            let msg = e.to_string();
            let WeightsError::Mismatch {
                missing,
                unexpected,
                ..
            } = e
            else {
                unreachable!()
            };
            assert!(msg.contains("tiny_depth.pth"), "{msg}");
            assert!(
                missing.iter().any(|k| k == "stem.0.conv.weight"),
                "{missing:?}"
            );
            assert!(
                unexpected.iter().any(|k| k == "convs.f4.conv_se.weight"),
                "{unexpected:?}"
            );
        }
        other => panic!("expected a key mismatch, got {other:?}"),
    }
}

#[test]
fn wrong_shapes_are_reported() {
    let device = Device::flex();
    // Same keys, other widths: every tensor is mis-shaped.
    let mut encoder = MpvitConfig::tiny()
        .with_embed_dims(vec![16, 16, 24, 32])
        .init(&device);
    match load_monovit_encoder(&mut encoder, &fixture("tiny_encoder.pth")) {
        Err(WeightsError::Mismatch {
            missing,
            unexpected,
            mismatched,
            ..
        }) => {
            assert!(
                missing.is_empty() && unexpected.is_empty(),
                "{missing:?} {unexpected:?}"
            );
            assert!(
                mismatched
                    .iter()
                    .any(|m| m.starts_with("stem.0.conv.weight")),
                "{mismatched:?}"
            );
        }
        other => panic!("expected shape mismatches, got {other:?}"),
    }
}

#[test]
fn missing_file_is_named() {
    let device = Device::flex();
    let mut decoder = HrDecoderConfig::tiny().init(&device);
    let err = load_monovit_decoder(&mut decoder, &fixture("no_such_depth.pth")).unwrap_err();
    assert!(matches!(err, WeightsError::NotFound { .. }));
    assert!(err.to_string().contains("no_such_depth.pth"));
}

#[test]
fn imagenet_checkpoint_is_read_under_model_and_head_is_not_an_error() {
    let device = Device::flex();
    let mut encoder = MpvitConfig::tiny().init(&device);
    // The fixture holds only the stem: the stem loads from `model.stem.*`, everything else is
    // reported missing, and the head is not among the complaints.
    match load_mpvit_imagenet(&mut encoder, &fixture("tiny_imagenet_stem.pth")) {
        Err(WeightsError::Mismatch {
            missing,
            unexpected,
            mismatched,
            ..
        }) => {
            assert!(unexpected.is_empty() && mismatched.is_empty());
            assert!(
                !missing.iter().any(|k| k.starts_with("stem.")),
                "{missing:?}"
            );
            assert!(missing.iter().any(|k| k.starts_with("mhca_stages.0.")));
        }
        other => panic!("expected the non-stem keys missing, got {other:?}"),
    }
    // The complete (un-nested) tiny encoder file initialises it fully with nothing ignored.
    let summary = load_mpvit_imagenet(&mut encoder, &fixture("tiny_encoder.pth")).expect("loads");
    assert!(summary.ignored.is_empty(), "{:?}", summary.ignored);
    assert!(summary.applied > 0);
}

#[test]
fn tiny_monovit_trains_on_autodiff_flex() {
    let device = Device::flex().autodiff();
    let encoder = MpvitConfig::tiny().init(&device);
    let decoder = HrDecoderConfig::tiny().init(&device);
    let x = Tensor::<4>::random([2, 3, 64, 64], burn::tensor::Distribution::Default, &device);
    let disps = decoder.forward(encoder.forward(x));
    let loss = disps
        .into_iter()
        .map(|d| d.mean())
        .reduce(|a, b| a + b)
        .expect("four scales");
    let grads = loss.backward();
    let g = encoder.stem[0]
        .conv
        .weight
        .val()
        .grad(&grads)
        .expect("stem weight has a gradient");
    let g: Vec<f32> = g.to_data().try_to_vec::<f32>().expect("f32");
    assert!(g.iter().all(|v| v.is_finite()) && g.iter().any(|v| *v != 0.0));
}
