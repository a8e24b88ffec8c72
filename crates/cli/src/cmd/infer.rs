//! `baseboost infer`: depth of your own images. Images (or folders of them) of any size are resized
//! to the network size, predicted in batches, and the disparity is resized back (bilinear, OpenCV
//! semantics) to the image size. Per image `<stem>` it writes, under `--out`:
//! - `<stem>_disp.png`: the disparity in the magma colormap, normalised as Monodepth2's
//!   `test_simple.py` does (min .. 95th percentile);
//! - `<stem>_depth.npy`: depth `1 / disp` (`float32`, `H x W`, times `--depth-scale`);
//! - with `--ply`, `<stem>.ply`: an ASCII point cloud coloured by the image, back-projected with
//!   Monodepth2's normalised KITTI intrinsics at the image size.
//!
//! Existing outputs are never overwritten unless `--overwrite` is given.

use std::collections::HashSet;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use data::Rgb8;
use data::intrinsics::MD2_KITTI_NORMALISED;
use eval::DepthMap;

use crate::output;
use crate::predictor::{DepthPredictor, WeightsArgs};
use crate::progress;
use eval::colormap::colorize;

/// Image file extensions picked up from folders.
const IMAGE_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// Arguments of `baseboost infer`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// Images or folders of images (`.png`, `.jpg`, `.jpeg`; folders are not searched recursively).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a coloured point cloud (`<stem>.ply`).
    #[arg(long)]
    pub ply: bool,
    /// Multiply the depth by this (5.4 for stereo-trained models gives metres); between 1e-3
    /// and 1e3.
    #[arg(long, default_value_t = 1.0, value_parser = depth_scale)]
    pub depth_scale: f32,
    /// Images per forward pass.
    #[arg(long, default_value_t = 4)]
    pub batch_size: usize,
    /// Replace existing outputs.
    #[arg(long)]
    pub overwrite: bool,
}

/// The range of `--depth-scale`: every useful factor (5.4 for stereo weights, a unit change)
/// lies well inside it, and outside it the depths underflow to zero or overflow (1e-45 gave
/// an all-zero map, 0 or NaN all-NaN outputs).
const DEPTH_SCALE_RANGE: std::ops::RangeInclusive<f32> = 1e-3..=1e3;

/// Parses `--depth-scale`: a number in [`DEPTH_SCALE_RANGE`].
fn depth_scale(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if DEPTH_SCALE_RANGE.contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "must be between {} and {}, got {s}",
            DEPTH_SCALE_RANGE.start(),
            DEPTH_SCALE_RANGE.end()
        ))
    }
}

/// Images named by `paths` (folders expanded, sorted); errors name the missing path.
fn collect_inputs(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading folder {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.is_file()
                        && f.extension().is_some_and(|e| {
                            IMAGE_EXTENSIONS.contains(&e.to_string_lossy().to_lowercase().as_str())
                        })
                })
                .collect();
            if files.is_empty() {
                bail!("{}: folder holds no .png/.jpg images", p.display());
            }
            files.sort();
            out.extend(files);
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            bail!("{}: no such file or directory", p.display());
        }
    }
    Ok(out)
}

/// The output paths of one input.
struct Outputs {
    disp_png: PathBuf,
    depth_npy: PathBuf,
    ply: Option<PathBuf>,
}

impl Outputs {
    fn all(&self) -> Vec<&PathBuf> {
        let mut v = vec![&self.disp_png, &self.depth_npy];
        v.extend(self.ply.as_ref());
        v
    }
}

/// Writes an ASCII PLY of `depth` back-projected with MD2's normalised intrinsics, coloured by `rgb`.
///
/// # Shapes
/// `depth`: `[h, w]`; `rgb`: `h x w` (the same size).
fn write_ply(path: &Path, depth: &DepthMap, rgb: &Rgb8) -> anyhow::Result<()> {
    let (w, h) = (depth.width, depth.height);
    let [fxn, fyn, cxn, cyn] = MD2_KITTI_NORMALISED;
    let (fx, fy, cx, cy) = (
        fxn * w as f64,
        fyn * h as f64,
        cxn * w as f64,
        cyn * h as f64,
    );
    let mut body = String::new();
    let mut n = 0usize;
    for y in 0..h {
        for x in 0..w {
            let z = f64::from(depth.at(x, y));
            if !z.is_finite() || z <= 0.0 {
                continue;
            }
            let px = &rgb.data[(y * w + x) * 3..(y * w + x) * 3 + 3];
            body.push_str(&format!(
                "{:.4} {:.4} {:.4} {} {} {}\n",
                (x as f64 - cx) * z / fx,
                (y as f64 - cy) * z / fy,
                z,
                px[0],
                px[1],
                px[2]
            ));
            n += 1;
        }
    }
    let mut f =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    write!(
        f,
        "ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n{body}"
    )
    .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The outputs of each input (named after its stem, which must be unique), checked against
/// the output policy of every command (`crate::output`): an existing output only with
/// --overwrite, never a symbolic link, never one of the inputs (the images, the weights).
fn plan_outputs(args: &Args, inputs: &[PathBuf]) -> anyhow::Result<Vec<Outputs>> {
    let mut stems = HashSet::new();
    let mut outputs = Vec::with_capacity(inputs.len());
    for p in inputs {
        let stem = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .with_context(|| format!("{}: no file name", p.display()))?;
        if !stems.insert(stem.clone()) {
            bail!(
                "{}: another input has the same name `{stem}`; outputs would collide",
                p.display()
            );
        }
        outputs.push(Outputs {
            disp_png: args.out.join(format!("{stem}_disp.png")),
            depth_npy: args.out.join(format!("{stem}_depth.npy")),
            ply: args.ply.then(|| args.out.join(format!("{stem}.ply"))),
        });
    }
    let mut input_paths: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    input_paths.push(&args.weights.weights);
    output::check_dir(&args.out, &[&args.weights.weights])?;
    for f in outputs.iter().flat_map(Outputs::all) {
        output::check(f, args.overwrite, &input_paths).map_err(|e| {
            if f.exists() && !args.overwrite && !f.is_symlink() {
                anyhow::anyhow!(
                    "{}: already exists; not overwriting (pass --overwrite)",
                    f.display()
                )
            } else {
                e
            }
        })?;
    }
    Ok(outputs)
}

/// Decodes every input once before anything is written: a bad image found halfway would
/// leave outputs behind that refuse the rerun.
fn check_readable(inputs: &[PathBuf]) -> anyhow::Result<()> {
    let unreadable: Vec<String> = inputs
        .iter()
        .filter_map(|p| Rgb8::load(p).err().map(|e| format!("  {e}")))
        .collect();
    if !unreadable.is_empty() {
        bail!(
            "{} of {} inputs cannot be read (nothing was written):\n{}",
            unreadable.len(),
            inputs.len(),
            unreadable.join("\n")
        );
    }
    Ok(())
}

/// Writes the outputs `o` of the image `rgb` from its predicted disparity (any size): each
/// file beside its target, then renamed into place.
fn write_outputs(o: &Outputs, rgb: &Rgb8, disp: &DepthMap, depth_scale: f32) -> anyhow::Result<()> {
    let disp = eval::resize::resize_linear(disp, rgb.width, rgb.height);
    let depth_data: Vec<f32> = disp.data.iter().map(|d| depth_scale / d).collect();
    output::write_with(&o.disp_png, |tmp| {
        colorize(&disp)
            .save_with_format(tmp, image::ImageFormat::Png)
            .with_context(|| format!("writing {}", o.disp_png.display()))
    })?;
    output::write_with(&o.depth_npy, |tmp| {
        Ok(data::npy::write_f32(
            tmp,
            &[rgb.height, rgb.width],
            &depth_data,
        )?)
    })?;
    if let Some(ply) = &o.ply {
        let depth = DepthMap::new("depth", rgb.width, rgb.height, depth_data)?;
        output::write_with(ply, |tmp| write_ply(tmp, &depth, rgb))?;
    }
    Ok(())
}

/// Runs `baseboost infer`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.batch_size == 0 {
        bail!("--batch-size must be at least 1");
    }
    let inputs = collect_inputs(&args.paths)?;
    let outputs = plan_outputs(&args, &inputs)?;
    check_readable(&inputs)?;
    let pred = DepthPredictor::load(&args.weights)?;
    if pred.stereo == Some(true) && args.depth_scale == 1.0 {
        tracing::warn!(
            "{}: trained with stereo pairs; its depth is metric after --depth-scale 5.4 \
             (Monodepth2's STEREO_SCALE_FACTOR), which is not given",
            args.weights.weights.display()
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let pb = progress::bar(inputs.len(), "infer");
    for (chunk, outs) in inputs
        .chunks(args.batch_size)
        .zip(outputs.chunks(args.batch_size))
    {
        let rgbs: Vec<Rgb8> = chunk
            .iter()
            .map(|p| Rgb8::load(p).with_context(|| format!("{}: cannot read image", p.display())))
            .collect::<anyhow::Result<_>>()?;
        let prepared: Vec<_> = rgbs.iter().map(|r| pred.prepare(r)).collect();
        let disps = pred.predict(&prepared.iter().collect::<Vec<_>>())?;
        for ((rgb, disp), o) in rgbs.iter().zip(disps).zip(outs) {
            write_outputs(o, rgb, &disp, args.depth_scale)?;
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    tracing::info!(images = inputs.len(), out = %args.out.display(), "inference written");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_scale_must_be_in_its_range() {
        assert_eq!(depth_scale("5.4"), Ok(5.4));
        assert_eq!(depth_scale("1e-3"), Ok(1e-3));
        for bad in ["0", "-1", "NaN", "inf", "abc", "1e-45", "1e30"] {
            assert!(depth_scale(bad).is_err(), "{bad}");
        }
    }
}
