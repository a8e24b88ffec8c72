//! Depth scoring shared by `eval` and `ablation`: a SYNS test set scored by a
//! [`DepthPredictor`], and the check that ground truth has its image's size.

use std::path::Path;

use anyhow::{Context as _, bail};
use data::syns::{SynsLayout, read_syns_split};
use eval::{EdgeMap, EdgeRecipe, SynsProtocol, evaluate_syns_image, summarize_syns};

use crate::predictor::DepthPredictor;
use crate::progress;
use crate::report::{Example, rgb8_to_image};

/// Refuses ground truth whose `(width, height)` is not the image's: a transposed or wrongly sized
/// map would otherwise be scored after the prediction is resized to it.
pub(crate) fn same_size(image: &Path, gt: (usize, usize), gt_name: &str) -> anyhow::Result<()> {
    let (w, h) = image::image_dimensions(image)
        .with_context(|| format!("reading the size of {}", image.display()))?;
    if (w as usize, h as usize) != gt {
        bail!(
            "{gt_name}: ground truth is {}x{} (width x height) but the image {} is {w}x{h}",
            gt.0,
            gt.1,
            image.display()
        );
    }
    Ok(())
}

/// A SYNS test set: its layout and the split's items.
pub(crate) struct SynsScenes {
    layout: SynsLayout,
    items: Vec<data::syns::SynsItem>,
}

impl SynsScenes {
    /// The scenes under `data` (BBD layout if it has `images/`, else the SYNS-Patches devkit
    /// layout) listed by `split_file` (default `<data>/splits/test_files.txt`); an empty split is
    /// an error.
    pub(crate) fn open(data: &Path, split_file: Option<&Path>) -> anyhow::Result<Self> {
        let layout = if data.join("images").is_dir() {
            SynsLayout::Bbd {
                syns_path: data.to_path_buf(),
                data_path: data.to_path_buf(),
            }
        } else {
            SynsLayout::Patches {
                root: data.to_path_buf(),
            }
        };
        let split_file = split_file.map_or_else(
            || data.join("splits").join("test_files.txt"),
            Path::to_path_buf,
        );
        let items = read_syns_split(&split_file)?;
        if items.is_empty() {
            bail!("{}: the split is empty", split_file.display());
        }
        Ok(Self { layout, items })
    }

    /// SYNS metrics of `pred`, with the first `keep_examples` input | prediction | GT rows for a
    /// report.
    pub(crate) fn score(
        &self,
        pred: &DepthPredictor,
        protocol: &SynsProtocol,
        keep_examples: usize,
    ) -> anyhow::Result<(eval::SynsReport, Vec<Example>)> {
        let (layout, items) = (&self.layout, &self.items);
        let mut examples = Vec::new();
        let pb = progress::bar(items.len(), "syns");
        let mut results = Vec::with_capacity(items.len());
        for it in items {
            let id = format!("{} {}", it.scene, it.item);
            let rgb = layout.load_image(it)?;
            let disp = pred.predict(&[&pred.prepare(&rgb)])?.swap_remove(0);
            let g = layout.load_depth(it)?;
            let depth_file = layout.depth_path(it).display().to_string();
            same_size(&layout.image_path(it), (g.width, g.height), &depth_file)?;
            let gt = &g;
            let gt_edges = match (protocol.edges, layout.load_edges(it)?) {
                (EdgeRecipe::MdbCanny, Some(e)) => Some(EdgeMap::new(
                    &format!("{id} gt edges"),
                    g.width,
                    g.height,
                    e,
                )?),
                _ => None,
            };
            let result = evaluate_syns_image(&id, &disp, gt, gt_edges.as_ref(), protocol, None)?;
            if examples.len() < keep_examples {
                // The prediction as the metrics scored it, at the input's size.
                let factor = protocol.scaling.factor(result.ratio);
                let depth = eval::kitti::scaled_depth(
                    &disp,
                    g.width,
                    g.height,
                    factor,
                    (protocol.min_depth, protocol.max_depth),
                );
                examples.push(Example::new(
                    id,
                    rgb8_to_image(&rgb)?,
                    &depth,
                    gt,
                    (protocol.min_depth, protocol.max_depth),
                )?);
            }
            results.push(result);
            pb.inc(1);
        }
        pb.finish_and_clear();
        Ok((summarize_syns(protocol, results), examples))
    }
}
