//! Parity of `kernels::conv2d` with PyTorch: forward values and the input, weight and bias
//! gradients, on every convolution configuration of the depth and pose networks.
//!
//! Fixtures: `tests/fixtures/make_kernel_fixtures.py` (torch 2.15, float64 reference of float32
//! inputs). Tolerance: |ours - torch| <= 1e-5 + 1e-4 * |torch| for every element.
//! flex runs the project's kernels; ndarray runs burn's own ops through the same function, which
//! checks the fallback (including reflection padding by burn's `pad`).

use std::collections::HashMap;
use std::path::Path;

use burn::prelude::*;
use burn::tensor::TensorData;
use kernels::{Conv2dSpec, Padding, conv2d};

const ATOL: f32 = 1e-5;
const RTOL: f32 = 1e-4;

struct Fixture {
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    cases: Vec<String>,
}

fn fixture() -> Fixture {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/kernels/conv_parity.safetensors");
    let bytes = std::fs::read(&path).expect("fixture present");
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).expect("header");
    let cases = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get("cases"))
        .expect("case list in the metadata")
        .split(',')
        .map(String::from)
        .collect();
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

impl Fixture {
    fn get<const D: usize>(&self, key: &str, device: &Device) -> Option<Tensor<D>> {
        self.tensors.get(key).map(|(shape, data)| {
            Tensor::from_data(TensorData::new(data.clone(), shape.clone()), device)
        })
    }

    fn assert_close<const D: usize>(&self, key: &str, actual: Tensor<D>) {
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

/// `k{k}_s{s}_p{p}_{mode}_{bias}_...` -> (spec, has bias).
fn spec_of(case: &str) -> (Conv2dSpec, bool) {
    let parts: Vec<&str> = case.split('_').collect();
    let num = |s: &str| s[1..].parse::<usize>().expect("number");
    let (s, p) = (num(parts[1]), num(parts[2]));
    let spec = Conv2dSpec {
        stride: [s, s],
        padding: [(p, p), (p, p)],
        dilation: [1, 1],
        groups: 1,
        mode: if parts[3] == "reflect" {
            Padding::Reflect
        } else {
            Padding::Zeros
        },
    };
    (spec, parts[4] == "bias")
}

fn check(device: &Device) {
    let f = fixture();
    assert_eq!(f.cases.len(), 11, "every network configuration");
    let ad = device.clone().autodiff();
    for case in &f.cases {
        let (spec, has_bias) = spec_of(case);
        let key = |t: &str| format!("{case}.{t}");
        let x: Tensor<4> = f.get(&key("x"), &ad).expect("x").require_grad();
        let w: Tensor<4> = f.get(&key("w"), &ad).expect("w").require_grad();
        let b: Option<Tensor<1>> = f.get(&key("b"), &ad).map(Tensor::require_grad);
        assert_eq!(b.is_some(), has_bias, "{case}: bias tensor");
        let gy: Tensor<4> = f.get(&key("gy"), &ad).expect("gy");
        let y = conv2d(x.clone(), w.clone(), b.clone(), &spec);
        let grads = (y.clone() * gy).sum().backward();
        f.assert_close(&key("y"), y);
        f.assert_close(&key("gx"), x.grad(&grads).expect("x grad"));
        f.assert_close(&key("gw"), w.grad(&grads).expect("w grad"));
        if let Some(b) = b {
            f.assert_close(&key("gb"), b.grad(&grads).expect("b grad"));
        }
        // The same forward without autodiff (inference path).
        let plain = device.clone();
        let y = conv2d(
            f.get(&key("x"), &plain).expect("x"),
            f.get(&key("w"), &plain).expect("w"),
            f.get(&key("b"), &plain),
            &spec,
        );
        f.assert_close(&key("y"), y);
    }
}

#[test]
fn flex_kernels_match_pytorch() {
    check(&Device::flex());
}

#[test]
#[allow(deprecated)]
fn ndarray_fallback_matches_pytorch() {
    check(&Device::ndarray());
}
