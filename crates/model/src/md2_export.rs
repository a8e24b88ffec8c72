//! Our ResNet-18 networks as Monodepth2 state dicts: the exact entries of Monodepth2's
//! `ResnetEncoder` / `DepthDecoder` / `PoseDecoder` `state_dict()`, so `load_state_dict(strict=True)`
//! accepts them, written as `.pth` ([`crate::torch_pth`]) or safetensors.
//!
//! Key names are the inverse of the loader's table ([`crate::weights`]): burn paths through
//! burn-store's `BurnToPyTorchAdapter` (BN `gamma`/`beta` -> `weight`/`bias`), then
//! `downsample.conv/bn` -> `downsample.0/1`, `upconvs.i` -> `decoder.i`, `dispconvs.i` ->
//! `decoder.(10+i)`, `net.i` unchanged. What PyTorch has and we do not is added:
//! - `<bn>.num_batches_tracked` (int64, 0-d) after every BatchNorm's `running_var`, set to 0
//!   (we do not count; with BN momentum 0.1, as Monodepth2 uses, PyTorch never reads it);
//! - the encoder's unused torchvision classifier `encoder.fc.weight` `[1000 w/64, 8 w]` and
//!   `encoder.fc.bias`, zeros (not part of the forward; Monodepth2 never trains it);
//! - `height`, `width`, `use_stereo` in `encoder.pth`, appended as Monodepth2's trainer does.

use std::collections::HashMap;

use burn::module::Module;
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot};
use burn::tensor::DType;

use crate::depth_decoder::DepthDecoder;
use crate::pose_decoder::PoseDecoder;
use crate::resnet_encoder::ResnetEncoder;
use crate::torch_pth::{PthDtype, PthError, PthTensor, PthValue, StateDict};
use crate::weights::{Md2File, to_md2_key};

/// Errors of exporting a network.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A parameter's data could not be read.
    #[error("{key}: reading the parameter: {message}")]
    Read {
        /// The PyTorch key.
        key: String,
        /// What failed.
        message: String,
    },
    /// A parameter has an element type the export does not write.
    #[error("{key}: element type {dtype:?}; only float32 parameters are exported")]
    Dtype {
        /// The PyTorch key.
        key: String,
        /// Its type.
        dtype: DType,
    },
    /// The `.pth` writer refused the state dict.
    #[error(transparent)]
    Pth(#[from] PthError),
    /// The safetensors writer refused the state dict.
    #[error("safetensors: {0}")]
    Safetensors(String),
}

/// Result alias of this module.
pub type Result<T> = std::result::Result<T, ExportError>;

/// The extra entries of Monodepth2's `encoder.pth`: the training input size and whether the
/// stereo pair was used (`opt.use_stereo`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Md2EncoderInfo {
    /// Network input height.
    pub height: usize,
    /// Network input width.
    pub width: usize,
    /// Trained with the stereo pair.
    pub use_stereo: bool,
}

/// Every tensor of `module` under its Monodepth2 key, with a `num_batches_tracked` after each
/// BatchNorm.
fn md2_entries<M: Module + ModuleSnapshot>(module: &M, file: Md2File) -> Result<StateDict> {
    // The running statistics' latest update, as `weights::save_burnpack` does before a snapshot.
    let _ = module.valid();
    let mut out = StateDict::new();
    for t in module.collect(None, Some(Box::new(BurnToPyTorchAdapter)), true) {
        let key = to_md2_key(&t.name, file);
        if t.dtype != DType::F32 {
            return Err(ExportError::Dtype {
                key,
                dtype: t.dtype,
            });
        }
        let bytes = t.to_bytes().map_err(|e| ExportError::Read {
            key: key.clone(),
            message: e.to_string(),
        })?;
        let tensor = PthTensor {
            dtype: PthDtype::F32,
            shape: t.shape.to_vec(),
            bytes: bytes.to_vec(),
        };
        let bn = key.strip_suffix(".running_var").map(str::to_string);
        out.push((key, PthValue::Tensor(tensor)));
        if let Some(prefix) = bn {
            out.push((
                format!("{prefix}.num_batches_tracked"),
                PthValue::Tensor(PthTensor::i64(vec![], &[0])),
            ));
        }
    }
    Ok(out)
}

/// `encoder.pth` / `pose_encoder.pth`: the ResNet encoder's state dict with torchvision's unused
/// classifier, then (for the depth encoder) Monodepth2's `height`, `width`, `use_stereo`.
pub fn md2_encoder_state_dict(
    encoder: &ResnetEncoder,
    info: Option<Md2EncoderInfo>,
) -> Result<StateDict> {
    let mut out = md2_entries(encoder, Md2File::Encoder)?;
    // torchvision's `fc` scaled like the trunk (Linear(512 w/64, 1000 w/64)), as the fixtures'
    // scaled ResNet builds it; at w = 64 this is ResNet-18's [1000, 512].
    let features = encoder.num_ch_enc()[4];
    let classes = (1000 * encoder.num_ch_enc()[0] / 64).max(1);
    out.push((
        "encoder.fc.weight".into(),
        PthValue::Tensor(PthTensor::f32(
            vec![classes, features],
            &vec![0.0; classes * features],
        )),
    ));
    out.push((
        "encoder.fc.bias".into(),
        PthValue::Tensor(PthTensor::f32(vec![classes], &vec![0.0; classes])),
    ));
    if let Some(info) = info {
        out.push(("height".into(), PthValue::Int(info.height as i64)));
        out.push(("width".into(), PthValue::Int(info.width as i64)));
        out.push(("use_stereo".into(), PthValue::Bool(info.use_stereo)));
    }
    Ok(out)
}

/// `depth.pth`: the depth decoder's state dict (`decoder.0..13.*`).
pub fn md2_depth_decoder_state_dict(decoder: &DepthDecoder) -> Result<StateDict> {
    md2_entries(decoder, Md2File::Depth)
}

/// `pose.pth`: the pose decoder's state dict (`net.0..3.*`).
pub fn md2_pose_decoder_state_dict(decoder: &PoseDecoder) -> Result<StateDict> {
    md2_entries(decoder, Md2File::Pose)
}

/// The state dict as a safetensors file with the same keys: tensors as tensors, the plain
/// `int` / `bool` entries (Monodepth2's `height`, `width`, `use_stereo`) in the header's
/// `__metadata__` as strings (`"192"`, `"true"`), since safetensors holds only tensors.
pub fn safetensors_bytes(dict: &StateDict) -> Result<Vec<u8>> {
    use safetensors::Dtype;
    use safetensors::tensor::TensorView;
    let mut tensors = Vec::new();
    let mut metadata = HashMap::new();
    for (key, value) in dict {
        match value {
            PthValue::Tensor(t) => {
                let dtype = match t.dtype {
                    PthDtype::F32 => Dtype::F32,
                    PthDtype::I64 => Dtype::I64,
                };
                let view = TensorView::new(dtype, t.shape.clone(), &t.bytes)
                    .map_err(|e| ExportError::Safetensors(format!("{key}: {e:?}")))?;
                tensors.push((key.as_str(), view));
            }
            PthValue::Int(v) => {
                metadata.insert(key.clone(), v.to_string());
            }
            PthValue::Bool(v) => {
                metadata.insert(key.clone(), v.to_string());
            }
        }
    }
    let info = (!metadata.is_empty()).then_some(metadata);
    safetensors::tensor::serialize(tensors, info)
        .map_err(|e| ExportError::Safetensors(format!("{e:?}")))
}
