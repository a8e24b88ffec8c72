//! The depth network on wgpu (lavapipe in CI) against the PyTorch fixture, within 1e-3
//! (WGSL kernels reorder float sums more than the CPU backends).
//!
//! Compiled only with `--features wgpu`; set `CUBECL_AUTOTUNE_LEVEL=minimal` (lavapipe compiles
//! kernels slowly).
#![cfg(feature = "wgpu")]

use crate::wgpu_device;

use std::path::Path;

use burn::prelude::*;
use burn::tensor::TensorData;

#[test]
fn depth_network_matches_pytorch_on_wgpu() {
    let device = wgpu_device::wgpu_device();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/model");
    let bytes = std::fs::read(dir.join("md2_w8_io.safetensors")).expect("fixture");
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("safetensors");
    let get = |k: &str| {
        let v = st.tensor(k).expect("key");
        let data: Vec<f32> = v
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        (v.shape().to_vec(), data)
    };
    let net = model::weights::load_md2_depth(&dir.join("md2_w8"), &device).expect("weights");
    let (shape, data) = get("depth_input");
    let x = Tensor::<4>::from_data(TensorData::new(data, shape), &device);
    for (s, d) in net.forward(x).into_iter().enumerate() {
        let (shape, want) = get(&format!("disp_{s}"));
        assert_eq!(d.dims().to_vec(), shape);
        let got = d.into_data().try_to_vec::<f32>().expect("f32");
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-3 + 1e-3 * w.abs(),
                "disp_{s}[{i}]: {g} vs {w}"
            );
        }
    }
}
