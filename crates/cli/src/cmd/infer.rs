//! `cli infer`: depth of your own images. Images (or folders of them) of any size are resized to
//! the network size, predicted in batches, and the disparity is resized back (bilinear, OpenCV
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

use crate::cmd::eval::{DepthPredictor, WeightsArgs};
use crate::output;

/// Image file extensions picked up from folders.
const IMAGE_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];
/// Upper percentile of the colour normalisation (Monodepth2 `test_simple.py`).
const VMAX_PERCENTILE: f64 = 95.0;
/// Matplotlib's magma at indices 0, 16, ..., 240, 255 of its 256-entry table (BIDS colormaps,
/// CC0); colours in between are interpolated linearly.
const MAGMA: [(f32, [f32; 3]); 17] = [
    (0.0, [0.001462, 0.000466, 0.013866]),
    (16.0, [0.039608, 0.031090, 0.133515]),
    (32.0, [0.113094, 0.065492, 0.276784]),
    (48.0, [0.211718, 0.061992, 0.418647]),
    (64.0, [0.316654, 0.071690, 0.485380]),
    (80.0, [0.414709, 0.110431, 0.504662]),
    (96.0, [0.512831, 0.148179, 0.507648]),
    (112.0, [0.613617, 0.181811, 0.498536]),
    (128.0, [0.716387, 0.214982, 0.475290]),
    (144.0, [0.816914, 0.255895, 0.436461]),
    (160.0, [0.904281, 0.319610, 0.388137]),
    (176.0, [0.960949, 0.418323, 0.359630]),
    (192.0, [0.986700, 0.535582, 0.382210]),
    (208.0, [0.996096, 0.653659, 0.446213]),
    (224.0, [0.996898, 0.769591, 0.534892]),
    (240.0, [0.992440, 0.884330, 0.640099]),
    (255.0, [0.987053, 0.991438, 0.749504]),
];

/// Arguments of `cli infer`.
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
    /// Multiply the depth by this (5.4 for stereo-trained models gives metres); a positive,
    /// finite number.
    #[arg(long, default_value_t = 1.0, value_parser = positive_finite)]
    pub depth_scale: f32,
    /// Images per forward pass.
    #[arg(long, default_value_t = 4)]
    pub batch_size: usize,
    /// Replace existing outputs.
    #[arg(long)]
    pub overwrite: bool,
}

/// Parses a positive, finite number (`--depth-scale`): 0, a negative, NaN or infinity would
/// write all-NaN or empty outputs.
fn positive_finite(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a positive, finite number, got {s}"))
    }
}

/// The magma colour (8-bit) of `t` in [0, 1] (clipped).
pub fn magma(t: f32) -> [u8; 3] {
    let pos = (if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) }) * 255.0;
    let j = MAGMA
        .iter()
        .position(|(p, _)| *p >= pos)
        .unwrap_or(MAGMA.len() - 1)
        .max(1);
    let ((p0, c0), (p1, c1)) = (MAGMA[j - 1], MAGMA[j]);
    let f = ((pos - p0) / (p1 - p0)).clamp(0.0, 1.0);
    // `as u8` truncates, as matplotlib's `(rgba * 255).astype(np.uint8)` does.
    std::array::from_fn(|c| ((c0[c] + f * (c1[c] - c0[c])) * 255.0) as u8)
}

/// NumPy's `percentile` with linear interpolation.
fn percentile(values: &[f32], q: f64) -> f32 {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    let pos = q / 100.0 * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let f = (pos - lo as f64) as f32;
    v[lo] + f * (v[hi] - v[lo])
}

/// Colours a disparity map (min .. 95th percentile -> magma).
///
/// # Shapes
/// `[h, w]` -> RGB `h x w`.
pub fn colorize(disp: &DepthMap) -> image::RgbImage {
    let vmin = disp.data.iter().copied().fold(f32::INFINITY, f32::min);
    let vmax = percentile(&disp.data, VMAX_PERCENTILE);
    let range = if vmax > vmin { vmax - vmin } else { 1.0 };
    let mut img = image::RgbImage::new(disp.width as u32, disp.height as u32);
    for (i, p) in img.pixels_mut().enumerate() {
        *p = image::Rgb(magma((disp.data[i] - vmin) / range));
    }
    img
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

/// Runs `cli infer`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.batch_size == 0 {
        bail!("--batch-size must be at least 1");
    }
    let inputs = collect_inputs(&args.paths)?;
    let mut stems = HashSet::new();
    let mut outputs = Vec::with_capacity(inputs.len());
    for p in &inputs {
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
        let o = Outputs {
            disp_png: args.out.join(format!("{stem}_disp.png")),
            depth_npy: args.out.join(format!("{stem}_depth.npy")),
            ply: args.ply.then(|| args.out.join(format!("{stem}.ply"))),
        };
        outputs.push(o);
    }
    // The output policy of every command (`crate::output`): an existing output only with
    // --overwrite, never a symbolic link, never one of the inputs (the images, the weights).
    let mut input_paths: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    input_paths.push(&args.weights.weights);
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
    // Every input is decoded once before anything is written: a bad image found halfway
    // would leave outputs behind that refuse the rerun.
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
    let pred = DepthPredictor::load(&args.weights)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let pb = indicatif::ProgressBar::new(inputs.len() as u64);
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
            let disp = eval::resize::resize_linear(&disp, rgb.width, rgb.height);
            let depth_data: Vec<f32> = disp.data.iter().map(|d| args.depth_scale / d).collect();
            // Each file is written beside its target and renamed into place.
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
    fn depth_scale_must_be_positive_and_finite() {
        assert_eq!(positive_finite("5.4"), Ok(5.4));
        for bad in ["0", "-1", "NaN", "inf", "abc"] {
            assert!(positive_finite(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn magma_ends_and_anchor_match_the_table() {
        assert_eq!(magma(0.0), [0, 0, 3]);
        assert_eq!(magma(1.0), [251, 252, 191]);
        // Index 128 of matplotlib's table: (0.716387, 0.214982, 0.475290).
        assert_eq!(magma(128.0 / 255.0), [182, 54, 121]);
        assert_eq!(magma(f32::NAN), magma(0.0));
    }

    #[test]
    fn percentile_interpolates_like_numpy() {
        // np.percentile([1, 2, 3, 4], 95) = 3.85
        assert!((percentile(&[4.0, 1.0, 3.0, 2.0], 95.0) - 3.85).abs() < 1e-6);
    }
}
