//! The PyTorch fixtures of `tests/fixtures/kernels/` (written by `make_kernel_fixtures.py`).

// Each test binary uses its own part of this module.
#![allow(dead_code)]

use std::path::Path;

use burn::prelude::*;

/// Absolute part of the tolerance `|ours - torch| <= ATOL + RTOL * |torch|`.
pub const ATOL: f32 = 1e-5;
/// Relative part of the tolerance.
pub const RTOL: f32 = 1e-4;

/// One fixture file (read by `test_support::Fixture`) and its `cases` metadata if any.
pub struct Fixture {
    file: test_support::Fixture,
    pub cases: Vec<String>,
}

impl Fixture {
    pub fn load(name: &str) -> Self {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/fixtures/kernels")
            .join(name);
        let file = test_support::Fixture::load(&path);
        let cases = file
            .metadata("cases")
            .map(|c| c.split(',').map(String::from).collect())
            .unwrap_or_default();
        Fixture { file, cases }
    }

    pub fn get<const D: usize>(&self, key: &str, device: &Device) -> Option<Tensor<D>> {
        self.file.has(key).then(|| self.file.tensor(key, device))
    }

    pub fn assert_close<const D: usize>(&self, key: &str, actual: Tensor<D>) {
        let (shape, want) = self.file.f32(key);
        assert_eq!(actual.dims().to_vec(), shape, "{key}: shape");
        test_support::assert_close(key, &test_support::values(actual), &want, ATOL, RTOL);
    }
}
