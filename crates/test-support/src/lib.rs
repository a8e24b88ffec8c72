//! What the workspace's tests share (a dev-dependency of the crates that need it, never
//! published): the PyTorch fixture files ([`Fixture`]), the elementwise tolerance check
//! ([`assert_close`]) and the wgpu test device ([`wgpu_device`]).

#![forbid(unsafe_code)]

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use burn::prelude::*;
use burn::tensor::TensorData;
use safetensors::{Dtype, SafeTensors};

/// One safetensors fixture file (as the `tests/fixtures/make_*.py` scripts write them), read
/// whole: every tensor by name, and the header's metadata.
pub struct Fixture {
    name: String,
    tensors: BTreeMap<String, (Dtype, Vec<usize>, Vec<u8>)>,
    metadata: BTreeMap<String, String>,
}

impl Fixture {
    /// Reads `path`; a missing or malformed file panics naming it and the script to run.
    pub fn load(path: &Path) -> Self {
        let name = path.display().to_string();
        let bytes = std::fs::read(path)
            .unwrap_or_else(|e| panic!("{name}: {e} (run its tests/fixtures/make_*.py)"));
        let st = SafeTensors::deserialize(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let tensors = st
            .tensors()
            .into_iter()
            .map(|(k, v)| (k, (v.dtype(), v.shape().to_vec(), v.data().to_vec())))
            .collect();
        let (_, meta) =
            SafeTensors::read_metadata(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let metadata = meta
            .metadata()
            .as_ref()
            .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
            .unwrap_or_default();
        Self {
            name,
            tensors,
            metadata,
        }
    }

    /// Whether the file holds `key`.
    pub fn has(&self, key: &str) -> bool {
        self.tensors.contains_key(key)
    }

    /// A header metadata entry.
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    fn raw(&self, key: &str, dtype: Dtype) -> (&[usize], &[u8]) {
        let (d, shape, bytes) = self
            .tensors
            .get(key)
            .unwrap_or_else(|| panic!("{}: no tensor `{key}`", self.name));
        assert_eq!(*d, dtype, "{}: `{key}` is {d:?}, not {dtype:?}", self.name);
        (shape, bytes)
    }

    /// The shape and float32 values of `key`.
    pub fn f32(&self, key: &str) -> (Vec<usize>, Vec<f32>) {
        let (shape, bytes) = self.raw(key, Dtype::F32);
        let values = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        (shape.to_vec(), values)
    }

    /// The shape and uint8 values of `key`.
    pub fn u8(&self, key: &str) -> (Vec<usize>, Vec<u8>) {
        let (shape, bytes) = self.raw(key, Dtype::U8);
        (shape.to_vec(), bytes.to_vec())
    }

    /// `key` as a rank-`D` float tensor on `device`.
    pub fn tensor<const D: usize>(&self, key: &str, device: &Device) -> Tensor<D> {
        let (shape, values) = self.f32(key);
        assert_eq!(shape.len(), D, "{}: `{key}` has shape {shape:?}", self.name);
        Tensor::from_data(TensorData::new(values, shape), device)
    }
}

/// The values of a float tensor on the host.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("a float tensor")
}

/// Asserts `|got − want| ≤ atol + rtol · |want|` for every element, after checking that both
/// hold the same, non-zero number of values (a shorter or empty output must not pass); a
/// non-finite value fails. The message names the worst element.
pub fn assert_close(what: &str, got: &[f32], want: &[f32], atol: f32, rtol: f32) {
    assert!(
        !want.is_empty() && got.len() == want.len(),
        "{what}: {} values against {} expected",
        got.len(),
        want.len()
    );
    let mut worst: Option<(usize, f32)> = None;
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let excess = (g - w).abs() - (atol + rtol * w.abs());
        assert!(
            excess.is_finite() || (g == w),
            "{what}: element {i} is {g} but the reference gives {w}"
        );
        if excess > worst.map_or(0.0, |w| w.1) {
            worst = Some((i, excess));
        }
    }
    if let Some((i, _)) = worst {
        panic!(
            "{what}: element {i} is {} but the reference gives {} (tolerance {atol:e} + {rtol:e}·|ref|)",
            got[i], want[i]
        );
    }
}

/// [`assert_close`] on tensors, with equal shapes first.
pub fn assert_tensor_close<const D: usize>(
    what: &str,
    got: Tensor<D>,
    want: Tensor<D>,
    atol: f32,
    rtol: f32,
) {
    assert_eq!(got.dims(), want.dims(), "{what}: shape");
    assert_close(what, &values(got), &values(want), atol, rtol);
}

const HOW: &str = "the wgpu tests need a Vulkan driver; without a GPU install lavapipe: \
                   `apt-get install -y mesa-vulkan-drivers libvulkan1` (what .ci/run does)";

/// How long the first kernel may take (lavapipe compiles it on the CPU).
const FIRST_OP_TIMEOUT: Duration = Duration::from_secs(600);

/// The wgpu device `open` returns (`|| Device::wgpu(Default::default())` in a crate built
/// with burn's `wgpu` feature), once it has run one operation; a machine without a Vulkan
/// driver (wgpu panics opening it) or with a driver that never answers fails with a message
/// saying what to install, instead of a bare panic inside wgpu or a hung test run.
pub fn wgpu_device(open: fn() -> Device) -> Device {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let started = std::panic::catch_unwind(|| {
            let device = open();
            let x = Tensor::<1>::from_floats([1.0, 2.0], &device);
            let _ = (x * 2.0).into_data();
            device
        });
        let _ = tx.send(started.map_err(|e| {
            e.downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into())
        }));
    });
    match rx.recv_timeout(FIRST_OP_TIMEOUT) {
        Ok(Ok(device)) => device,
        Ok(Err(why)) => panic!("wgpu did not start ({why}); {HOW}"),
        Err(_) => panic!(
            "wgpu's first operation did not finish in {} s; is the Vulkan driver working? {HOW}",
            FIRST_OP_TIMEOUT.as_secs()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tolerance_checks_lengths_values_and_non_finite() {
        assert_close("equal", &[1.0, 2.0], &[1.0, 2.0], 0.0, 0.0);
        assert_close("inside", &[1.0001], &[1.0], 1e-6, 1e-4);
        for (got, want) in [
            (vec![], vec![]),
            (vec![1.0], vec![1.0, 2.0]),
            (vec![1.1], vec![1.0]),
            (vec![f32::NAN], vec![1.0]),
        ] {
            let failed = std::panic::catch_unwind(|| assert_close("x", &got, &want, 1e-4, 1e-4));
            assert!(failed.is_err(), "{got:?} vs {want:?} passed");
        }
    }
}
