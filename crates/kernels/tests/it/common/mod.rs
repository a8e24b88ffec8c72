//! The PyTorch fixtures of `tests/fixtures/kernels/` (written by `make_kernel_fixtures.py`).

// Each test binary uses its own part of this module.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::Path;

use burn::prelude::*;
use burn::tensor::TensorData;

/// Absolute part of the tolerance `|ours - torch| <= ATOL + RTOL * |torch|`.
pub const ATOL: f32 = 1e-5;
/// Relative part of the tolerance.
pub const RTOL: f32 = 1e-4;

/// Every f32 tensor of one fixture file, and its `cases` metadata if any.
pub struct Fixture {
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    pub cases: Vec<String>,
}

impl Fixture {
    pub fn load(name: &str) -> Self {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/fixtures/kernels")
            .join(name);
        let bytes = std::fs::read(&path).expect("fixture present");
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).expect("header");
        let cases = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get("cases"))
            .map(|c| c.split(',').map(String::from).collect())
            .unwrap_or_default();
        let st = safetensors::SafeTensors::deserialize(&bytes).expect("valid safetensors");
        let tensors = st
            .tensors()
            .into_iter()
            .map(|(k, v)| {
                let data = v
                    .data()
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                (k, (v.shape().to_vec(), data))
            })
            .collect();
        Fixture { tensors, cases }
    }

    pub fn get<const D: usize>(&self, key: &str, device: &Device) -> Option<Tensor<D>> {
        self.tensors.get(key).map(|(shape, data)| {
            Tensor::from_data(TensorData::new(data.clone(), shape.clone()), device)
        })
    }

    pub fn assert_close<const D: usize>(&self, key: &str, actual: Tensor<D>) {
        let (shape, want) = &self.tensors[key];
        assert_eq!(&actual.dims().to_vec(), shape, "{key}: shape");
        let got = actual
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .expect("f32 data");
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() <= ATOL + RTOL * w.abs(),
                "{key}: element {i} is {g} but PyTorch gives {w}"
            );
        }
    }
}
