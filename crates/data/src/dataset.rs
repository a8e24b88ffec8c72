//! Training/validation samples over a split file, as Monodepth2 / BaseBoostDepth's `MonoDataset`:
//! a target frame plus any requested temporal offsets (−7..7) and the stereo frame, each resized
//! with PIL-exact Lanczos to the training size and chained down to every scale, colour-jittered
//! copies for the networks, per-scale `K` / `K⁻¹`, the stereo transform, and which offsets exist on
//! disk (for the curriculum's sequence-end cap). Deterministic given `(seed, epoch, index)`.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::color_jitter::JitterParams;
use crate::error::{DataError, Result};
use eval::Intrinsics;

use crate::intrinsics::{MD2_KITTI_NORMALISED, stereo_t};
use crate::kitti_raw::{ImageExt, KittiRaw};
use crate::lanczos::resize_chain;
use crate::rgb::{Image, Rgb8};
use crate::split::{Side, SplitLine, read_split};

/// Largest temporal offset a sample may request (BaseBoostDepth boosting stage).
pub const MAX_OFFSET: i32 = 7;

/// Colour-jitter sharing: one jitter per sample or one per frame (`method.color_jitter` of a
/// training config).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum ColorJitter {
    /// One jitter shared by all frames of a sample (MD2 intent; the default, docs/decisions.md D6).
    #[default]
    PerSample,
    /// An independent jitter per frame (torchvision ≥ 0.8 behaviour of MD2/BBD code).
    PerFrame,
}

/// Settings of a [`Dataset`].
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct DatasetConfig {
    /// Training width at scale 0.
    pub width: usize,
    /// Training height at scale 0.
    pub height: usize,
    /// Number of scales (MD2: 4, sizes `W // 2^s`).
    pub num_scales: usize,
    /// Apply flip and colour jitter (training); `false` for validation.
    pub augment: bool,
    /// Probability of a horizontal flip of the whole sample.
    pub flip_prob: f32,
    /// Probability of colour jitter.
    pub jitter_prob: f32,
    /// Shared or per-frame jitter.
    pub jitter_mode: ColorJitter,
    /// Number of scales that get a jittered copy (MD2's networks only read scale 0).
    pub aug_scales: usize,
    /// Normalised intrinsics `(fx/W, fy/H, cx/W, cy/H)`.
    pub normalised_k: [f64; 4],
    /// Image extension; `None` detects it from the first split line.
    pub ext: Option<ImageExt>,
    /// Seed of the augmentation RNG.
    pub seed: u64,
}

impl DatasetConfig {
    /// MD2 training defaults at `width x height`: 4 scales, flip and jitter with p = 0.5, shared
    /// jitter, MD2 KITTI intrinsics.
    pub fn train(width: usize, height: usize, seed: u64) -> Self {
        Self {
            width,
            height,
            num_scales: 4,
            augment: true,
            flip_prob: 0.5,
            jitter_prob: 0.5,
            jitter_mode: ColorJitter::PerSample,
            aug_scales: 1,
            normalised_k: MD2_KITTI_NORMALISED,
            ext: None,
            seed,
        }
    }

    /// Same without augmentation.
    pub fn eval(width: usize, height: usize) -> Self {
        Self {
            augment: false,
            ..Self::train(width, height, 0)
        }
    }
}

/// A frame of a sample: a temporal offset from the target or the stereo partner.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum FrameId {
    /// Frame `t + offset` of the same camera (0 = target).
    Offset(i32),
    /// The other camera at time `t` (`'s'` in MD2).
    Stereo,
}

/// Which frames to load for a sample.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct FrameRequest {
    /// Temporal offsets besides 0 (any of −7..7; 0 is always loaded).
    pub offsets: Vec<i32>,
    /// Load the stereo frame.
    pub stereo: bool,
}

impl FrameRequest {
    /// Offsets `−k..=k` without 0 (MD2/BBD triplets and tri-minimisation), optionally with stereo.
    pub fn symmetric(k: i32, stereo: bool) -> Self {
        Self {
            offsets: (-k..=k).filter(|&i| i != 0).collect(),
            stereo,
        }
    }
}

/// Which neighbours of a target exist on disk.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AvailableOffsets {
    /// Offsets in −7..=7 (without 0) whose frame exists for the target's camera.
    pub offsets: Vec<i32>,
    /// The stereo frame exists.
    pub stereo: bool,
}

impl AvailableOffsets {
    /// Largest `k` with every offset in `1..=k` present going forward.
    pub fn max_forward(&self) -> i32 {
        (1..=MAX_OFFSET)
            .take_while(|i| self.offsets.contains(i))
            .last()
            .unwrap_or(0)
    }

    /// Largest `k` with every offset in `−k..=−1` present going backward.
    pub fn max_backward(&self) -> i32 {
        (1..=MAX_OFFSET)
            .take_while(|i| self.offsets.contains(&-i))
            .last()
            .unwrap_or(0)
    }

    /// BaseBoostDepth's sequence-end cap: `min(max forward, max backward)`.
    pub fn symmetric_limit(&self) -> i32 {
        self.max_forward().min(self.max_backward())
    }
}

/// Intrinsics of one scale.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScaleIntrinsics {
    /// 4x4 `K`.
    pub k: [[f32; 4]; 4],
    /// 4x4 `K⁻¹`.
    pub inv_k: [[f32; 4]; 4],
}

/// One loaded frame.
#[derive(Debug, Clone)]
pub struct SampleFrame {
    /// Which frame.
    pub id: FrameId,
    /// `color` at scales `0..num_scales` (sizes `W // 2^s x H // 2^s`), un-jittered, for the losses.
    pub color: Vec<Image>,
    /// `color_aug` at scales `0..aug_scales`, the network inputs (== `color` when not jittered).
    pub color_aug: Vec<Image>,
}

/// One training sample.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Index into the split.
    pub index: usize,
    /// The split line.
    pub line: SplitLine,
    /// Whether the sample was flipped horizontally.
    pub flipped: bool,
    /// Whether colour jitter was applied.
    pub jittered: bool,
    /// The target first (`Offset(0)`), then the requested offsets in request order, then stereo.
    pub frames: Vec<SampleFrame>,
    /// `K`, `K⁻¹` per scale.
    pub intrinsics: Vec<ScaleIntrinsics>,
    /// MD2 stereo transform (`T[0][3] = side · flip · 0.1`).
    pub stereo_t: [[f32; 4]; 4],
    /// Neighbours on disk.
    pub available: AvailableOffsets,
    /// Five-column baseline `b`, if the split has it.
    pub baseline: Option<f64>,
    /// Original (on-disk) image size `(width, height)`.
    pub full_size: (usize, usize),
}

impl Sample {
    /// The frame with the given id.
    pub fn frame(&self, id: FrameId) -> Option<&SampleFrame> {
        self.frames.iter().find(|f| f.id == id)
    }
}

/// A split over a KITTI raw tree.
#[derive(Debug)]
pub struct Dataset {
    kitti: KittiRaw,
    split_path: PathBuf,
    lines: Vec<SplitLine>,
    config: DatasetConfig,
    frames: HashMap<(String, Side), BTreeSet<u32>>,
    sizes: Mutex<HashMap<String, SizeRef>>,
    cache: FrameCache,
}

/// Bytes of resized frames a [`Dataset`] keeps: 1 GiB, about 22 000 frames at 64x192 and four
/// scales, 2 200 at 192x640.
const FRAME_CACHE_BYTES: usize = 1 << 30;

/// A frame's scales as resized from its file (flipped or not), before colour jitter, with the
/// file's full size.
type Scaled = Arc<(Vec<Rgb8>, (usize, usize))>;

/// The resized scales of each frame loaded so far, keyed by file and flip, up to
/// [`FRAME_CACHE_BYTES`] (then new frames are computed and not kept).
///
/// Why: decoding a PNG and resizing it (Lanczos) was 9% of the process's time in the boosting
/// step of `default.toml` on 2 cores, on the loader thread beside the step, and every frame is
/// loaded again by each sample whose window holds it (up to 15 in the boosting stage) and in
/// every epoch. The result is the same bits either way: the cache only skips a recomputation.
#[derive(Debug, Default)]
struct FrameCache {
    entries: Mutex<CacheEntries>,
}

/// The cached frames, by file and flip, and their bytes.
#[derive(Debug, Default)]
struct CacheEntries {
    frames: HashMap<(PathBuf, bool), Scaled>,
    bytes: usize,
}

impl FrameCache {
    fn get(&self, key: &(PathBuf, bool)) -> Option<Scaled> {
        let entries = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        entries.frames.get(key).cloned()
    }

    fn insert(&self, key: (PathBuf, bool), value: Scaled) {
        let bytes: usize = value.0.iter().map(|im| im.data.len()).sum();
        let mut entries = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        if entries.bytes + bytes <= FRAME_CACHE_BYTES && !entries.frames.contains_key(&key) {
            entries.bytes += bytes;
            entries.frames.insert(key, value);
        }
    }
}

/// The image that fixed a drive's size, and that size `(width, height)`.
type SizeRef = (PathBuf, (usize, usize));

/// Mixes (seed, epoch, index) into one RNG seed (SplitMix64 finaliser), so samples are
/// independent of loading order and thread count.
pub fn sample_seed(seed: u64, epoch: u64, index: u64) -> u64 {
    let mut z = seed
        ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Dataset {
    /// Opens `split_file` over the KITTI raw tree at `root`. Every target frame must exist.
    pub fn new(root: impl Into<PathBuf>, split_file: &Path, config: DatasetConfig) -> Result<Self> {
        let lines = read_split(split_file)?;
        Self::from_lines(root, split_file, lines, config)
    }

    /// Same from already-parsed lines (`split_file` is only named in errors).
    pub fn from_lines(
        root: impl Into<PathBuf>,
        split_file: &Path,
        lines: Vec<SplitLine>,
        config: DatasetConfig,
    ) -> Result<Self> {
        let root = root.into();
        if config.width < (1 << config.num_scales.saturating_sub(1))
            || config.height < (1 << config.num_scales.saturating_sub(1))
        {
            return Err(DataError::Config(format!(
                "{}x{} is too small for {} scales",
                config.width, config.height, config.num_scales
            )));
        }
        let kitti = match (config.ext, lines.first()) {
            (Some(ext), _) => KittiRaw::new(root, ext),
            (None, Some(l)) => KittiRaw::detect(root, &l.folder, l.frame, l.side),
            (None, None) => KittiRaw::new(root, ImageExt::Png),
        };
        let mut frames = HashMap::new();
        for l in &lines {
            for side in [Side::Left, Side::Right] {
                if let std::collections::hash_map::Entry::Vacant(e) =
                    frames.entry((l.folder.clone(), side))
                {
                    let set = if kitti.image_dir(&l.folder, side).is_dir() {
                        kitti.frames_on_disk(&l.folder, side)?
                    } else {
                        BTreeSet::new()
                    };
                    e.insert(set);
                }
            }
        }
        for (i, l) in lines.iter().enumerate() {
            if !frames[&(l.folder.clone(), l.side)].contains(&l.frame) {
                return Err(DataError::MissingFrame {
                    path: kitti.image_path(&l.folder, l.frame, l.side),
                    needed_by: format!("{}:{} ({l})", split_file.display(), i + 1),
                });
            }
        }
        Ok(Self {
            kitti,
            split_path: split_file.to_path_buf(),
            lines,
            config,
            frames,
            sizes: Mutex::new(HashMap::new()),
            cache: FrameCache::default(),
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.lines.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }

    /// The split lines.
    pub fn lines(&self) -> &[SplitLine] {
        &self.lines
    }

    /// The configuration.
    pub fn config(&self) -> &DatasetConfig {
        &self.config
    }

    /// The underlying KITTI tree.
    pub fn kitti(&self) -> &KittiRaw {
        &self.kitti
    }

    /// Per-frame baseline of sample `index` (five-column splits).
    pub fn baseline(&self, index: usize) -> Option<f64> {
        self.lines[index].baseline
    }

    /// Which of the offsets −7..=7 and the stereo frame exist for sample `index`.
    pub fn available_offsets(&self, index: usize) -> AvailableOffsets {
        let l = &self.lines[index];
        let own = &self.frames[&(l.folder.clone(), l.side)];
        let offsets = (-MAX_OFFSET..=MAX_OFFSET)
            .filter(|&o| o != 0)
            .filter(|&o| {
                let f = i64::from(l.frame) + i64::from(o);
                f >= 0 && own.contains(&(f as u32))
            })
            .collect();
        let stereo = self.frames[&(l.folder.clone(), l.side.other())].contains(&l.frame);
        AvailableOffsets { offsets, stereo }
    }

    fn frame_path(&self, l: &SplitLine, id: FrameId) -> (PathBuf, bool) {
        match id {
            FrameId::Offset(o) => {
                let f = i64::from(l.frame) + i64::from(o);
                let exists =
                    f >= 0 && self.frames[&(l.folder.clone(), l.side)].contains(&(f as u32));
                (
                    self.kitti.image_path(&l.folder, f.max(0) as u32, l.side),
                    exists,
                )
            }
            FrameId::Stereo => {
                let side = l.side.other();
                (
                    self.kitti.image_path(&l.folder, l.frame, side),
                    self.frames[&(l.folder.clone(), side)].contains(&l.frame),
                )
            }
        }
    }

    fn load_checked(&self, folder: &str, path: &Path) -> Result<Rgb8> {
        let img = Rgb8::load(path)?;
        let mut sizes = self.sizes.lock().unwrap_or_else(|e| e.into_inner());
        let entry = sizes
            .entry(folder.to_string())
            .or_insert_with(|| (path.to_path_buf(), (img.width, img.height)));
        if entry.1 != (img.width, img.height) {
            return Err(DataError::SizeMismatch {
                path: path.to_path_buf(),
                reference: entry.0.clone(),
                got_w: img.width,
                got_h: img.height,
                want_w: entry.1.0,
                want_h: entry.1.1,
            });
        }
        Ok(img)
    }

    /// Loads sample `index` of `epoch` with the requested frames.
    ///
    /// Errors with [`DataError::MissingFrame`] if a requested frame is not on disk (cap the
    /// request with [`Dataset::available_offsets`] first).
    pub fn sample(&self, index: usize, request: &FrameRequest, epoch: u64) -> Result<Sample> {
        let l = self.lines.get(index).ok_or_else(|| {
            DataError::Config(format!(
                "sample index {index} out of range ({})",
                self.len()
            ))
        })?;
        let c = &self.config;
        let mut rng = ChaCha8Rng::seed_from_u64(sample_seed(c.seed, epoch, index as u64));
        // Draw order is fixed: flip, jitter decision, then jitter params.
        let flipped = c.augment && rng.random::<f32>() < c.flip_prob;
        let jittered = c.augment && rng.random::<f32>() < c.jitter_prob;
        let ids = frame_ids(request)?;
        let shared = JitterParams::sample(&mut rng);
        let mut frames = Vec::with_capacity(ids.len());
        let mut full_size = (0, 0);
        for (fi, &id) in ids.iter().enumerate() {
            let (path, exists) = self.frame_path(l, id);
            if !exists {
                return Err(DataError::MissingFrame {
                    path,
                    needed_by: format!(
                        "{}:{} ({l}) frame {id:?}",
                        self.split_path.display(),
                        index + 1
                    ),
                });
            }
            let key = (path, flipped);
            let scaled = match self.cache.get(&key) {
                Some(scaled) => scaled,
                None => {
                    let mut full = self.load_checked(&l.folder, &key.0)?;
                    let size = (full.width, full.height);
                    if flipped {
                        full = full.flip_horizontal();
                    }
                    let scales = resize_chain(&full, c.width, c.height, c.num_scales);
                    let scaled = Arc::new((scales, size));
                    self.cache.insert(key, scaled.clone());
                    scaled
                }
            };
            full_size = scaled.1;
            let params = match c.jitter_mode {
                ColorJitter::PerSample => shared,
                // Frame 0 keeps the shared draw so PerFrame differs only in the other frames.
                ColorJitter::PerFrame if fi == 0 => shared,
                ColorJitter::PerFrame => JitterParams::sample(&mut rng),
            };
            frames.push(self.scaled_frame(id, &scaled.0, jittered.then_some(params)));
        }
        let intrinsics = (0..c.num_scales)
            .map(|s| {
                let k = Intrinsics::md2_scale(c.normalised_k, c.width, c.height, s);
                ScaleIntrinsics {
                    k: k.k(),
                    inv_k: k.inv_k(),
                }
            })
            .collect();
        Ok(Sample {
            index,
            line: l.clone(),
            flipped,
            jittered,
            frames,
            intrinsics,
            stereo_t: stereo_t(l.side.sign(), flipped),
            available: self.available_offsets(index),
            baseline: l.baseline,
            full_size,
        })
    }

    /// Frame `id` from its resized scales, and its augmented copies (colour-jittered with
    /// `jitter`, or plain copies without).
    fn scaled_frame(
        &self,
        id: FrameId,
        scales: &[Rgb8],
        jitter: Option<JitterParams>,
    ) -> SampleFrame {
        let c = &self.config;
        let color: Vec<Image> = scales.iter().map(Rgb8::to_image).collect();
        let color_aug = color
            .iter()
            .take(c.aug_scales.min(c.num_scales))
            .map(|im| match &jitter {
                Some(params) => params.apply(im),
                None => im.clone(),
            })
            .collect();
        SampleFrame {
            id,
            color,
            color_aug,
        }
    }
}

/// The frames a request loads, in order: the target, each distinct non-zero offset, then the
/// stereo frame.
fn frame_ids(request: &FrameRequest) -> Result<Vec<FrameId>> {
    let mut ids = vec![FrameId::Offset(0)];
    for &o in &request.offsets {
        if !(-MAX_OFFSET..=MAX_OFFSET).contains(&o) {
            return Err(DataError::Config(format!(
                "offset {o} outside −{MAX_OFFSET}..{MAX_OFFSET}"
            )));
        }
        if o != 0 && !ids.contains(&FrameId::Offset(o)) {
            ids.push(FrameId::Offset(o));
        }
    }
    if request.stereo {
        ids.push(FrameId::Stereo);
    }
    Ok(ids)
}
