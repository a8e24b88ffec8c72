//! `baseboost baselines`: the step BaseBoostDepth's code never released. For every image of a split
//! it runs a pose network on (frame, next frame) of the same camera and writes `b = |t|` as the
//! fifth column of a new split file (`<folder> <frame> <l|r> kt <b>`), the input of the curriculum.
//! `b` is in the pose network's own units, where Monodepth2's stereo baseline is 0.1.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use burn::tensor::Device;
use curriculum::baselines::{BaselinePair, Baselines, FrameKey, Side, baseline_pairs};
use data::Rgb8;
use data::kitti_raw::KittiRaw;
use data::split::read_split;
use model::PoseNet;

use crate::backend::Backend;
use crate::predictor::{WeightsArgs, load_pose, stack_images};
use crate::progress;

/// Arguments of `baseboost baselines`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Pose weights: MD2/BBD folder (`pose_encoder.pth`, `pose.pth`) or one of our run folders.
    #[arg(long)]
    pub pose_weights: PathBuf,
    /// Split file to annotate (3 or 5 columns).
    #[arg(long)]
    pub split: PathBuf,
    /// KITTI raw root the split refers to.
    #[arg(long)]
    pub data: PathBuf,
    /// New five-column split file (refused if it exists).
    #[arg(long)]
    pub out: PathBuf,
    /// Network input height (default: the weights' own size, else 192).
    #[arg(long)]
    pub height: Option<usize>,
    /// Network input width (default: the weights' own size, else 640).
    #[arg(long)]
    pub width: Option<usize>,
    /// Pairs per forward pass.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Backend to run on.
    #[arg(long, value_enum, default_value = "flex")]
    pub backend: Backend,
}

/// The pose network's translation for each pair, `batch` pairs per forward pass; `load`
/// gives frame `frame` of a key's camera at the network's input size.
fn translations(
    net: &PoseNet,
    pairs: &[BaselinePair],
    load: &dyn Fn(&FrameKey, u32) -> anyhow::Result<data::Image>,
    batch: usize,
    device: &Device,
) -> anyhow::Result<Vec<[f64; 3]>> {
    let pb = progress::bar(pairs.len(), "baselines");
    let mut translations = Vec::with_capacity(pairs.len());
    for chunk in pairs.chunks(batch) {
        let mut earlier = Vec::with_capacity(chunk.len());
        let mut later = Vec::with_capacity(chunk.len());
        for p in chunk {
            earlier.push(load(&p.key, p.earlier)?);
            later.push(load(&p.key, p.later)?);
        }
        let (earlier, later): (Vec<&data::Image>, Vec<&data::Image>) =
            (earlier.iter().collect(), later.iter().collect());
        let (_, t) = net.forward_pair(stack_images(&earlier, device), stack_images(&later, device));
        let v = t
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("reading the translations: {e:?}"))?;
        for c in v.chunks(3) {
            let t = [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])];
            if !t.iter().all(|x| x.is_finite()) {
                bail!("the pose network predicted a non-finite translation {t:?}");
            }
            translations.push(t);
        }
        pb.inc(chunk.len() as u64);
    }
    pb.finish_and_clear();
    Ok(translations)
}

/// Runs `baseboost baselines`.
pub fn run(a: Args) -> anyhow::Result<()> {
    if a.out.exists() {
        bail!("{}: already exists; not overwriting", a.out.display());
    }
    if a.batch == 0 {
        bail!("--batch must be at least 1");
    }
    let weights = WeightsArgs {
        weights: a.pose_weights.clone(),
        height: a.height,
        width: a.width,
        base_width: None,
        backend: a.backend,
    };
    let device = a.backend.device()?;
    let (net, (w, h)) = load_pose(&weights, &device)?;
    let lines = read_split(&a.split)?;
    let Some(first) = lines.first() else {
        bail!("{}: the split is empty", a.split.display());
    };
    let kitti = KittiRaw::detect(&a.data, &first.folder, first.frame, first.side);
    let side = |s: data::split::Side| match s {
        data::split::Side::Left => Side::Left,
        data::split::Side::Right => Side::Right,
    };
    let data_side = |s: Side| match s {
        Side::Left => data::split::Side::Left,
        Side::Right => data::split::Side::Right,
    };
    let keys: Vec<FrameKey> = lines
        .iter()
        .map(|l| FrameKey {
            folder: l.folder.clone(),
            frame: l.frame,
            side: side(l.side),
        })
        .collect();
    let path_of = |k: &FrameKey, frame: u32| kitti.image_path(&k.folder, frame, data_side(k.side));
    for k in &keys {
        let p = path_of(k, k.frame);
        if !p.is_file() {
            bail!("{}: image of split line `{k}` not found", p.display());
        }
    }
    let pairs = baseline_pairs(&keys, |k| path_of(k, k.frame).is_file())?;
    let load = |k: &FrameKey, frame: u32| -> anyhow::Result<data::Image> {
        let p = path_of(k, frame);
        let rgb = Rgb8::load(&p)?;
        Ok(data::lanczos::resize_lanczos(&rgb, w, h).to_image())
    };
    let translations = translations(&net, &pairs, &load, a.batch, &device)?;
    let table = Baselines::from_translations(&pairs, &translations, "kt")?;
    table
        .write_new(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    let mut b: Vec<f64> = table.entries().iter().map(|e| e.baseline).collect();
    b.sort_by(f64::total_cmp);
    let q = |f: f64| b[((b.len() - 1) as f64 * f).round() as usize];
    println!(
        "{} baselines written to {} (pose-net units, stereo = 0.1): min {:.4}, median {:.4}, max {:.4}",
        b.len(),
        a.out.display(),
        q(0.0),
        q(0.5),
        q(1.0)
    );
    Ok(())
}
