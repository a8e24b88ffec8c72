//! Loading MonoViT's released PyTorch weights: a weights folder's `encoder.pth` (MPViT-small state
//! dict, plus Monodepth2's `height`/`width`/`use_stereo` entries) and `depth.pth` (decoder), and
//! the ImageNet-1k `mpvit_small.pth` (state dict under `"model"`, with a classification head)
//! used to initialise training. Files are read by burn-store's pure-Rust PyTorch reader.
//!
//! # Key table (PyTorch -> this crate)
//! | file | PyTorch key | burn path |
//! |---|---|---|
//! | `encoder.pth` | `mhca_stages.S.mhca_blks.P.MHCA_layers.L.*` | `….mhca_layers.L.*` |
//! | | `mhca_stages.S.InvRes.*` | `mhca_stages.S.inv_res.*` |
//! | | `….MHCA_layers.L.{cpe,crpe,factoratt_crpe.crpe}.*` | aliases of the encoder's shared `cpe`/`crpe`: ignored |
//! | `depth.pth` | `convs.X_ij_Conv_k.*`, `convs.X_ij_attention.*`, `convs.X_ij_downsample.*` | `convs.x_ij_conv_k.*`, `convs.x_ij_attention.*`, `convs.x_ij_downsample.*` |
//! | | `….fc.2.weight` (`Sequential(Linear, ReLU, Linear)`) | `….fc.1.weight` |
//! | | `decoder.N.*` (the same modules as a list) | aliases of `convs.*`: ignored |
//! | all | `*.num_batches_tracked`, `height`, `width`, `use_stereo` | ignored |
//! | `mpvit_small.pth` | `model.*` | as `encoder.pth`; keys outside the encoder (head) are reported, not errors |
//!
//! Every other key maps to the field of the same name. BatchNorm/LayerNorm `weight`/`bias` become
//! burn's `gamma`/`beta`, and `Linear` weights are transposed, by burn-store's PyTorch adapter.

use std::path::Path;
use std::sync::OnceLock;

use burn::store::pytorch_reader::PytorchReader;
use burn::store::{
    ApplyError, ApplyResult, KeyRemapper, ModuleSnapshot, PytorchStore, PytorchStoreError,
};

use super::hr_decoder::HrDepthDecoder;
use super::mpvit::MonovitEncoder;
use crate::weights::{WeightsError, must_exist};

/// Remaps of encoder keys (`encoder.pth`, `mpvit_small.pth`), applied in order.
pub const ENCODER_REMAP: [(&str, &str); 2] = [
    (r"\.MHCA_layers\.", ".mhca_layers."),
    (r"\.InvRes\.", ".inv_res."),
];
/// Remaps of decoder keys (`depth.pth`), applied in order.
pub const DECODER_REMAP: [(&str, &str); 4] = [
    (r"^convs\.X_(\d\d)_Conv_(\d)\.", "convs.x_${1}_conv_${2}."),
    (r"^convs\.X_(\d\d)_attention\.", "convs.x_${1}_attention."),
    (r"^convs\.X_(\d\d)_downsample\.", "convs.x_${1}_downsample."),
    (r"\.fc\.2\.weight$", ".fc.1.weight"),
];
/// Keys (after remapping) that carry no parameter of ours: aliases of shared modules, BatchNorm
/// counters and Monodepth2's metadata.
pub const IGNORED_KEYS: [&str; 4] = [
    r"\.mhca_layers\.\d+\.(cpe|crpe|factoratt_crpe\.crpe)\.",
    r"^decoder\.\d+\.",
    r"\.num_batches_tracked$",
    r"^(height|width|use_stereo)$",
];
/// Top-level key of the ImageNet MPViT checkpoints.
const IMAGENET_TOP_KEY: &str = "model";

/// What a successful load did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadSummary {
    /// Number of tensors written into the module.
    pub applied: usize,
    /// File keys that were not used although not known aliases (only the ImageNet loader
    /// tolerates these: its classification head).
    pub ignored: Vec<String>,
}

/// The remapped checkpoint key as the module path it loads into, `None` for an ignored key
/// (alias, BatchNorm counter, metadata). `decoder` selects the `depth.pth` table.
///
/// This is the translation [`load_monovit_encoder`] / [`load_monovit_decoder`] apply (before
/// burn-store's `weight`/`bias` -> `gamma`/`beta` renaming of norm layers).
pub fn module_path(key: &str, decoder: bool) -> Option<String> {
    let remaps: &[(&str, &str)] = if decoder {
        &DECODER_REMAP
    } else {
        &ENCODER_REMAP
    };
    let mut k = key.to_string();
    for (re, to) in compile(remaps).patterns {
        k = re.replace_all(&k, to.as_str()).into_owned();
    }
    (!is_ignored(&k)).then_some(k)
}

/// Compiles `(pattern, replacement)` pairs (burn-store's regex engine, through its remapper).
fn compile(pairs: &[(&str, &str)]) -> KeyRemapper {
    KeyRemapper::from_pattern_iter(pairs.iter().copied()).expect("key patterns are valid regexes")
}

fn is_ignored(key: &str) -> bool {
    static IGNORED: OnceLock<KeyRemapper> = OnceLock::new();
    IGNORED
        .get_or_init(|| compile(&IGNORED_KEYS.map(|p| (p, ""))))
        .patterns
        .iter()
        .any(|(re, _)| re.is_match(key))
}

fn pytorch_err(path: &Path, e: impl Into<PytorchStoreError>) -> WeightsError {
    WeightsError::Pytorch {
        path: path.to_path_buf(),
        message: e.into().to_string(),
    }
}

/// Loads `module` from `path`, then sorts the outcome into one [`WeightsError::Mismatch`]
/// or a [`LoadSummary`]. `strict = false` tolerates unexpected keys (reported in the summary).
fn load<M: ModuleSnapshot>(
    module: &mut M,
    path: &Path,
    name: &'static str,
    remaps: &[(&str, &str)],
    top_key: Option<&str>,
    strict: bool,
) -> Result<LoadSummary, WeightsError> {
    must_exist(path)?;
    let mut store = PytorchStore::from_file(path)
        .remap(compile(remaps))
        .allow_partial(true)
        .validate(false)
        // Indices are kept as in the file: `fc.2` is remapped explicitly above.
        .map_indices_contiguous(false);
    if let Some(k) = top_key {
        store = store.with_top_level_key(k);
    }
    let res: ApplyResult = module
        .load_from(&mut store)
        .map_err(|e| pytorch_err(path, e))?;
    let missing: Vec<String> = res.missing.iter().map(|(k, _)| k.clone()).collect();
    let (unexpected, ignored): (Vec<String>, Vec<String>) = {
        let extra: Vec<String> = res.unused.into_iter().filter(|k| !is_ignored(k)).collect();
        if strict {
            (extra, vec![])
        } else {
            (vec![], extra)
        }
    };
    let mismatched: Vec<String> = res
        .errors
        .iter()
        .map(|e| match e {
            ApplyError::ShapeMismatch {
                path,
                expected,
                found,
            } => format!(
                "{path}: expected {:?}, found {:?}",
                expected.to_vec(),
                found.to_vec()
            ),
            other => other.to_string(),
        })
        .collect();
    if missing.is_empty() && unexpected.is_empty() && mismatched.is_empty() {
        Ok(LoadSummary {
            applied: res.applied.len(),
            ignored,
        })
    } else {
        Err(WeightsError::Mismatch {
            path: path.to_path_buf(),
            module: name,
            missing,
            unexpected,
            mismatched,
        })
    }
}

/// Loads a MonoViT `encoder.pth` (strict up to the ignored keys of the [key table](self)).
pub fn load_monovit_encoder(
    encoder: &mut MonovitEncoder,
    path: &Path,
) -> Result<LoadSummary, WeightsError> {
    load(encoder, path, "MonoViT encoder", &ENCODER_REMAP, None, true)
}

/// Loads a MonoViT `depth.pth` (strict up to the ignored keys of the [key table](self)).
pub fn load_monovit_decoder(
    decoder: &mut HrDepthDecoder,
    path: &Path,
) -> Result<LoadSummary, WeightsError> {
    load(
        decoder,
        path,
        "MonoViT depth decoder",
        &DECODER_REMAP,
        None,
        true,
    )
}

/// Initialises the encoder from the ImageNet-1k `mpvit_small.pth` (or any MPViT state dict,
/// nested under `"model"` or not). Every encoder parameter must be present; keys the encoder has
/// no place for (the classification head) are returned in [`LoadSummary::ignored`], as MonoViT's
/// non-strict load skips them.
pub fn load_mpvit_imagenet(
    encoder: &mut MonovitEncoder,
    path: &Path,
) -> Result<LoadSummary, WeightsError> {
    must_exist(path)?;
    let reader = PytorchReader::new(path).map_err(|e| pytorch_err(path, e))?;
    let prefix = format!("{IMAGENET_TOP_KEY}.");
    let nested = reader.keys().iter().any(|k| k.starts_with(&prefix));
    let top = nested.then_some(IMAGENET_TOP_KEY);
    load(
        encoder,
        path,
        "MPViT encoder (ImageNet)",
        &ENCODER_REMAP,
        top,
        false,
    )
}

/// Loads a MonoViT weights folder (`encoder.pth`, `depth.pth`) into an encoder and a decoder.
pub fn load_monovit_folder(
    encoder: &mut MonovitEncoder,
    decoder: &mut HrDepthDecoder,
    folder: &Path,
) -> Result<(), WeightsError> {
    must_exist(folder)?;
    load_monovit_encoder(encoder, &folder.join("encoder.pth"))?;
    load_monovit_decoder(decoder, &folder.join("depth.pth"))?;
    Ok(())
}
