//! What `train`, `ablation` and `bench train` share before and after training: the embedded
//! default configuration, the dataset a configuration is pointed at (the synthetic world made or
//! reused) and the end-of-run test score.

use std::path::{Path, PathBuf};

use anyhow::Context;
use burn::prelude::*;
use data::SynthConfig;
use train::TrainConfig;
use train::config::DatasetKind;

/// The default configuration, embedded so the command works from any directory.
pub(crate) const DEFAULT_CONFIG: &str = include_str!("../../../configs/default.toml");

/// Points the configuration at the synthetic world (made or reused) or at `--data`; returns the
/// synthetic world's folder and manifest. The default world must have the default settings (a
/// stale one is refused); a world named by `--data` (e.g. a small one from `baseboost synth`) is
/// taken as its manifest describes it.
pub(crate) fn resolve_data(
    config: &mut TrainConfig,
    data: Option<&Path>,
) -> anyhow::Result<Option<(PathBuf, data::Manifest)>> {
    Ok(match config.data.dataset {
        DatasetKind::Synthetic => {
            let dir = data.map_or_else(|| config.data.root.clone(), Path::to_path_buf);
            let started = std::time::Instant::now();
            let given = match data {
                Some(d) => data::read_manifest(d)?,
                None => None,
            };
            let manifest = match given {
                Some(m) => m,
                None => crate::progress::ensure_synthetic(&dir, &SynthConfig::default())
                    .with_context(|| {
                        format!("making the synthetic dataset in {}", dir.display())
                    })?,
            };
            tracing::info!(dir = %dir.display(), secs = started.elapsed().as_secs_f64(), files = manifest.files, "synthetic dataset ready");
            config.data.root = manifest.kitti_root(&dir);
            config.data.train_split = manifest.split_file(&dir, "train_baselines");
            config.data.val_split = manifest.split_file(&dir, "val");
            config.data.test_split = Some(manifest.split_file(&dir, "test"));
            Some((dir, manifest))
        }
        _ => {
            if let Some(d) = data {
                config.data.root = d.to_path_buf();
            }
            None
        }
    })
}

/// The end-of-run test of `net` on `config`'s test split by the dataset's rules (`None` when
/// the configuration names no test split).
pub(crate) fn test_score(
    config: &TrainConfig,
    net: &model::DepthModel,
    device: &Device,
) -> anyhow::Result<Option<train::SplitScore>> {
    let Some(scoring) = train::Scoring::test(config) else {
        return Ok(None);
    };
    Ok(Some(train::score_split(net, &scoring, device)?))
}
