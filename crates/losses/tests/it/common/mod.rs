//! Shared helpers of the `losses` integration tests: reading the PyTorch fixtures written by
//! `tests/fixtures/make_loss_fixtures.py` and comparing tensors with a stated tolerance.
#![allow(dead_code)]

use burn::prelude::*;
use safetensors::{Dtype, SafeTensors};

/// Directory of the committed loss fixtures.
pub const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/losses");

/// Parity tolerance against PyTorch (absolute + relative), as the project brief asks.
pub const PARITY_TOL: f32 = 1e-4;

/// One fixture file held in memory.
pub struct Fixture {
    name: String,
    bytes: Vec<u8>,
}

impl Fixture {
    /// Reads `tests/fixtures/losses/<name>`.
    pub fn load(name: &str) -> Self {
        let path = format!("{FIXTURES}/{name}");
        let bytes = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("{path}: {e} (run tests/fixtures/make_loss_fixtures.py)"));
        Self {
            name: name.to_string(),
            bytes,
        }
    }

    fn view(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).unwrap_or_else(|e| panic!("{}: {e}", self.name))
    }

    /// The raw float32 values and shape of `key`.
    pub fn f32(&self, key: &str) -> (Vec<f32>, Vec<usize>) {
        let st = self.view();
        let t = st
            .tensor(key)
            .unwrap_or_else(|e| panic!("{}: tensor `{key}`: {e}", self.name));
        assert_eq!(
            t.dtype(),
            Dtype::F32,
            "{}: `{key}` is not float32",
            self.name
        );
        let v = t
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        (v, t.shape().to_vec())
    }

    /// The raw uint8 values and shape of `key`.
    pub fn u8(&self, key: &str) -> (Vec<u8>, Vec<usize>) {
        let st = self.view();
        let t = st
            .tensor(key)
            .unwrap_or_else(|e| panic!("{}: tensor `{key}`: {e}", self.name));
        assert_eq!(t.dtype(), Dtype::U8, "{}: `{key}` is not uint8", self.name);
        (t.data().to_vec(), t.shape().to_vec())
    }

    /// `key` as a rank-`D` tensor on `device`.
    pub fn tensor<const D: usize>(&self, key: &str, device: &Device) -> Tensor<D> {
        let (v, shape) = self.f32(key);
        assert_eq!(shape.len(), D, "{}: `{key}` has shape {shape:?}", self.name);
        Tensor::from_data(TensorData::new(v, shape), device)
    }
}

/// Values of a tensor on the host.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("float tensor")
}

/// Asserts `|got − want| ≤ tol · (1 + |want|)` elementwise (and equal shapes), reporting the worst.
pub fn assert_close<const D: usize>(what: &str, got: Tensor<D>, want: Tensor<D>, tol: f32) {
    assert_eq!(got.dims(), want.dims(), "{what}: shape");
    let (g, w) = (values(got), values(want));
    let mut worst = (0usize, 0f32);
    for (i, (a, b)) in g.iter().zip(&w).enumerate() {
        let err = (a - b).abs() / (1.0 + b.abs());
        assert!(
            err.is_finite(),
            "{what}: non-finite at {i}: got {a}, want {b}"
        );
        if err > worst.1 {
            worst = (i, err);
        }
    }
    assert!(
        worst.1 <= tol,
        "{what}: max scaled error {:.3e} > {tol:.1e} at {} (got {}, want {})",
        worst.1,
        worst.0,
        g[worst.0],
        w[worst.0]
    );
}
