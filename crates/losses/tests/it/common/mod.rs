//! Shared helpers of the `losses` integration tests: reading the PyTorch fixtures written by
//! `tests/fixtures/make_loss_fixtures.py` and comparing tensors with a stated tolerance.
#![allow(dead_code)]

use burn::prelude::*;
use std::path::Path;

/// Directory of the committed loss fixtures.
pub const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/losses");

/// Parity tolerance against PyTorch (absolute + relative), as the project brief asks.
pub const PARITY_TOL: f32 = 1e-4;

/// One fixture file (read by `test_support::Fixture`).
pub struct Fixture(test_support::Fixture);

impl Fixture {
    /// Reads `tests/fixtures/losses/<name>`.
    pub fn load(name: &str) -> Self {
        Self(test_support::Fixture::load(Path::new(&format!(
            "{FIXTURES}/{name}"
        ))))
    }

    /// The raw float32 values and shape of `key`.
    pub fn f32(&self, key: &str) -> (Vec<f32>, Vec<usize>) {
        let (shape, v) = self.0.f32(key);
        (v, shape)
    }

    /// The raw uint8 values and shape of `key`.
    pub fn u8(&self, key: &str) -> (Vec<u8>, Vec<usize>) {
        let (shape, v) = self.0.u8(key);
        (v, shape)
    }

    /// `key` as a rank-`D` tensor on `device`.
    pub fn tensor<const D: usize>(&self, key: &str, device: &Device) -> Tensor<D> {
        self.0.tensor(key, device)
    }
}

/// Values of a tensor on the host.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    test_support::values(t)
}

/// Asserts `|got − want| ≤ tol · (1 + |want|)` elementwise (and equal shapes), reporting the worst.
pub fn assert_close<const D: usize>(what: &str, got: Tensor<D>, want: Tensor<D>, tol: f32) {
    test_support::assert_tensor_close(what, got, want, tol, tol);
}
