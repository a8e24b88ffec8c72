//! The depth network of a run, whichever backbone it uses: Monodepth2's ResNet-18 ([`DepthNet`])
//! or MonoViT ([`MonovitDepthNet`]). Training, evaluation and inference hold a [`DepthModel`], so
//! a config's `backbone` switches every command at once.

use std::path::Path;

use burn::module::ParamGroup;
use burn::prelude::*;

use crate::depth_net::{DepthNet, DepthNetConfig};
use crate::monovit::{HrDecoderConfig, HrDepthDecoder, MonovitEncoder, MpvitConfig};
use crate::weights::{self, WeightsError};

/// Network inputs must be divisible by 2⁵ (five stride-2 stages in the encoders).
pub const SIZE_MULTIPLE: usize = 32;
/// Smallest input side: the decoder reflection-pads its deepest features (side / 32) by one,
/// which needs at least two pixels there.
pub const MIN_INPUT_SIDE: usize = 2 * SIZE_MULTIPLE;

/// `None` if `side` is a valid input side of both depth networks, else what is wrong with it.
pub fn input_side_problem(side: usize) -> Option<String> {
    (!(MIN_INPUT_SIDE..=MAX_INPUT_SIDE).contains(&side) || !side.is_multiple_of(SIZE_MULTIPLE))
        .then(|| {
            format!(
                "must be a multiple of {SIZE_MULTIPLE} in {MIN_INPUT_SIDE}..={MAX_INPUT_SIDE}, \
                 got {side}"
            )
        })
}

/// The largest network input side: 4K frames fit, and a mistyped 100000 is refused before
/// tensors of hundreds of GB are allocated.
pub const MAX_INPUT_SIDE: usize = 4096;

/// The two depth backbones (`model.backbone` of a training config; `clap` feature: a command-line
/// value).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Backbone {
    /// Monodepth2 ResNet-18 encoder + multi-scale decoder.
    #[default]
    Resnet18,
    /// MonoViT: MPViT-small encoder + HR-Depth-style decoder.
    Monovit,
}

/// MonoViT's depth network: MPViT encoder + HR-Depth decoder.
#[derive(Module, Debug)]
pub struct MonovitDepthNet {
    /// MPViT encoder (no input normalisation).
    pub encoder: MonovitEncoder,
    /// HR-Depth-style decoder.
    pub decoder: HrDepthDecoder,
}

impl MonovitDepthNet {
    /// MPViT-small + MonoViT's decoder, or with `reduced` the small test preset of the same
    /// topology ([`MpvitConfig::tiny`] / [`HrDecoderConfig::tiny`]).
    pub fn init(reduced: bool, device: &Device) -> Self {
        let (enc, dec) = if reduced {
            (MpvitConfig::tiny(), HrDecoderConfig::tiny())
        } else {
            (MpvitConfig::small(), HrDecoderConfig::monovit())
        };
        Self {
            encoder: enc.init(device),
            decoder: dec.init(device),
        }
    }

    /// Sigmoid disparities at scales 0..3.
    ///
    /// # Shapes
    /// `[B, 3, H, W]` (RGB in [0, 1], H and W multiples of 32) -> four `[B, 1, H/2^s, W/2^s]`.
    pub fn forward(&self, image: Tensor<4>) -> Vec<Tensor<4>> {
        self.decoder.forward(self.encoder.forward(image))
    }
}

/// A depth network of either backbone.
// One per run; boxing the larger variant would only add indirection.
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum DepthModel {
    /// Monodepth2 ResNet-18.
    Resnet(DepthNet),
    /// MonoViT.
    Monovit(MonovitDepthNet),
}

impl DepthModel {
    /// A freshly initialised network. `base_width` is the ResNet width (64 = the real network);
    /// for MonoViT, 64 selects MPViT-small and any smaller width the reduced test preset.
    pub fn init(backbone: Backbone, base_width: usize, device: &Device) -> Self {
        match backbone {
            Backbone::Resnet18 => Self::Resnet(
                DepthNetConfig::new()
                    .with_base_width(base_width)
                    .init(device),
            ),
            Backbone::Monovit => Self::Monovit(MonovitDepthNet::init(base_width < 64, device)),
        }
    }

    /// The same network with the bias of every disparity head set to `logit` (see
    /// [`crate::depth_to_logit`]): a fresh network then starts at one chosen depth.
    pub fn with_disparity_bias(self, logit: f32) -> Self {
        match self {
            Self::Resnet(mut n) => {
                n.decoder.dispconvs = n
                    .decoder
                    .dispconvs
                    .into_iter()
                    .map(|c| c.with_bias(logit))
                    .collect();
                Self::Resnet(n)
            }
            Self::Monovit(mut n) => {
                let c = &mut n.decoder.convs;
                for head in [
                    &mut c.dispconv0,
                    &mut c.dispconv1,
                    &mut c.dispconv2,
                    &mut c.dispconv3,
                ] {
                    *head = head.clone().with_bias(logit);
                }
                Self::Monovit(n)
            }
        }
    }

    /// Which backbone this is.
    pub fn backbone(&self) -> Backbone {
        match self {
            Self::Resnet(_) => Backbone::Resnet18,
            Self::Monovit(_) => Backbone::Monovit,
        }
    }

    /// Sigmoid disparities at scales 0..3.
    ///
    /// # Shapes
    /// `[B, 3, H, W]` (RGB in [0, 1], H and W multiples of 32) -> four `[B, 1, H/2^s, W/2^s]`.
    pub fn forward(&self, image: Tensor<4>) -> Vec<Tensor<4>> {
        match self {
            Self::Resnet(n) => n.forward(image),
            Self::Monovit(n) => n.forward(image),
        }
    }

    /// The encoder's parameters, for an optimiser group with its own learning rate (MonoViT's
    /// recipe trains the encoder at half the decoder's rate).
    pub fn encoder_params(&self) -> ParamGroup {
        match self {
            Self::Resnet(n) => ParamGroup::ids_from_module(n.encoder.clone()),
            Self::Monovit(n) => ParamGroup::ids_from_module(n.encoder.clone()),
        }
    }

    /// Loads a released weights folder (`encoder.pth` + `depth.pth`) of Monodepth2 /
    /// BaseBoostDepth (ResNet-18, its width read from the file) or of MonoViT, told apart by the
    /// encoder's keys.
    pub fn load_folder(folder: &Path, device: &Device) -> Result<Self, WeightsError> {
        let enc = weights::md2_file(folder, "encoder");
        let is_monovit = weights::inspect(&enc)?
            .iter()
            .any(|t| t.key.starts_with("patch_embed_stages.") || t.key.starts_with("mhca_stages."));
        if is_monovit {
            let mut net = MonovitDepthNet::init(false, device);
            crate::monovit::weights::load_monovit_folder(
                &mut net.encoder,
                &mut net.decoder,
                folder,
            )?;
            Ok(Self::Monovit(net))
        } else {
            Ok(Self::Resnet(weights::load_md2_depth(folder, device)?))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::{ModuleVisitor, Param, ParamId};

    /// Parameter ids of a module.
    #[derive(Default)]
    struct Ids(Vec<ParamId>);
    impl ModuleVisitor for Ids {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            self.0.push(p.id);
        }
    }
    fn ids<M: Module>(m: &M) -> Vec<ParamId> {
        let mut v = Ids::default();
        m.visit(&mut v);
        v.0
    }

    #[test]
    fn both_backbones_give_four_disparities_and_an_encoder_group() {
        let device = Device::flex();
        for backbone in [Backbone::Resnet18, Backbone::Monovit] {
            let net = DepthModel::init(backbone, 8, &device);
            assert_eq!(net.backbone(), backbone);
            let disps = net.forward(Tensor::<4>::ones([1, 3, 64, 96], &device));
            let shapes: Vec<[usize; 4]> = disps.iter().map(|d| d.dims()).collect();
            assert_eq!(
                shapes,
                vec![
                    [1, 1, 64, 96],
                    [1, 1, 32, 48],
                    [1, 1, 16, 24],
                    [1, 1, 8, 12]
                ],
                "{backbone:?}"
            );
            let group = net.encoder_params();
            let (enc, dec) = match &net {
                DepthModel::Resnet(n) => (ids(&n.encoder), ids(&n.decoder)),
                DepthModel::Monovit(n) => (ids(&n.encoder), ids(&n.decoder)),
            };
            assert!(!enc.is_empty() && !dec.is_empty());
            assert!(enc.iter().all(|id| group.matches(id, None)), "{backbone:?}");
            assert!(
                !dec.iter().any(|id| group.matches(id, None)),
                "{backbone:?}"
            );
        }
    }

    #[test]
    fn a_disparity_bias_starts_both_backbones_at_the_chosen_depth() {
        let device = Device::flex();
        // The random weights add a per-network offset to the logit. At full width it stays
        // within a factor of about 2.5 of the target (48 heads over 12 seeds: 4-21 m); at
        // width 8 a ResNet head can land at 0.3 m. The seed is only a help: other tests may
        // draw from the same generator at the same time.
        device.seed(5);
        let (min, max) = (0.1, 100.0);
        let image = Tensor::<4>::random(
            [1, 3, 64, 96],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            &device,
        );
        // Per scale, the sigmoid's input recovered from its output `[1, 1, h, w]`.
        let logits = |net: &DepthModel| -> Vec<Vec<f32>> {
            net.forward(image.clone())
                .into_iter()
                .map(|d| {
                    let v = d.into_data().try_to_vec::<f32>().unwrap();
                    v.iter().map(|&p| (p / (1.0 - p)).ln()).collect()
                })
                .collect()
        };
        let median_depth = |logits: &[f32]| -> f32 {
            let (lo, hi) = (1.0 / max as f32, 1.0 / min as f32);
            let mut depth: Vec<f32> = logits
                .iter()
                .map(|&z| 1.0 / (lo + (hi - lo) / (1.0 + (-z).exp())))
                .collect();
            depth.sort_by(f32::total_cmp);
            depth[depth.len() / 2]
        };
        for backbone in [Backbone::Resnet18, Backbone::Monovit] {
            let net = DepthModel::init(backbone, 64, &device);
            // PyTorch's default init: the sigmoid near 0.5, a fraction of a metre.
            for z in logits(&net) {
                let d = median_depth(&z);
                assert!(d < 1.0, "{backbone:?}: default init at {d} m");
            }
            let logit = crate::depth_to_logit(10.0, min, max) as f32;
            let zero = logits(&net.clone().with_disparity_bias(0.0));
            let set = logits(&net.with_disparity_bias(logit));
            for (z0, z) in zero.iter().zip(&set) {
                // Every head's bias is the chosen value: the sigmoid input moves by exactly
                // `logit` at every pixel (1e-3 covers f32 rounding in the inverse sigmoid).
                for (a, b) in z0.iter().zip(z) {
                    assert!((b - a - logit).abs() < 1e-3, "{backbone:?}: {a} -> {b}");
                }
                // And the network starts metres away from the 0.1 m limit.
                let d = median_depth(z);
                assert!((2.0..50.0).contains(&d), "{backbone:?}: started at {d} m");
            }
        }
    }
}
