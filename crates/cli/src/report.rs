//! HTML reports of `baseboost eval --report DIR` and `baseboost report RUN`: one self-contained
//! page (`DIR/index.html`) with the result tables ([`MetricsTable::html`]), figures and a few
//! input | prediction | ground truth | error rows with colour bars, the images as PNGs beside it.
//! An existing report is never overwritten.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use data::Rgb8;
use eval::{DepthMap, MetricsTable};

use eval::colormap::{colorize_depth, colorize_error, magma_bar, percentile};

/// How many example rows a depth report shows.
pub(crate) const EXAMPLE_ROWS: usize = 4;

/// An HTML report being written.
pub(crate) struct HtmlReport {
    dir: PathBuf,
    title: String,
    body: String,
    images: usize,
    /// The colour bar's file, once written.
    bar: Option<String>,
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An 8-bit RGB image as `image` holds it.
pub(crate) fn rgb8_to_image(rgb: &Rgb8) -> anyhow::Result<image::RgbImage> {
    image::RgbImage::from_raw(rgb.width as u32, rgb.height as u32, rgb.data.clone())
        .context("RGB buffer has the wrong size")
}

/// One input | prediction | ground truth | error row of a depth report, every image at the input
/// image's size.
pub(crate) struct Example {
    /// The image's name in the row's caption.
    pub id: String,
    /// The input image.
    pub input: image::RgbImage,
    /// The prediction as the metrics see it (resized to the ground truth, scaled, clamped),
    /// coloured by [`colorize_depth`] over `depth_range`.
    pub prediction: image::RgbImage,
    /// The ground truth, coloured alike (grey: no measurement).
    pub gt: image::RgbImage,
    /// Per-pixel AbsRel `|pred − gt| / gt` where `gt > 0` (coloured when the page is written,
    /// on a scale shared by every row of the page).
    pub error: DepthMap,
    /// Nearest and farthest ground-truth depth (m): the ends of the colour bar.
    pub depth_range: (f32, f32),
    /// The 95th percentile of this row's AbsRel map: the page's error scale ends at the
    /// largest of its rows' (a few outliers would otherwise darken the rest).
    pub error_p95: f32,
}

impl Example {
    /// The row of `input` with the scored prediction `pred` and the ground truth `gt` (metric
    /// depth, 0 where there is none); the colours span the ground truth's depths within `range`
    /// (the protocol's, m), to which the prediction is clamped.
    ///
    /// # Shapes
    /// `pred`, `gt`: `[h, w]` of the input image.
    pub(crate) fn new(
        id: String,
        input: image::RgbImage,
        pred: &DepthMap,
        gt: &DepthMap,
        (min_depth, max_depth): (f32, f32),
    ) -> anyhow::Result<Self> {
        if (input.width() as usize, input.height() as usize) != (gt.width, gt.height) {
            bail!(
                "{id}: the input is {}x{} but its ground truth {}x{}",
                input.width(),
                input.height(),
                gt.width,
                gt.height
            );
        }
        let valid: Vec<f32> = gt.data.iter().copied().filter(|&d| d > 0.0).collect();
        let lo = valid
            .iter()
            .copied()
            .fold(f32::INFINITY, f32::min)
            .max(min_depth);
        let hi = valid.iter().copied().fold(0.0, f32::max).min(max_depth);
        let depth_range = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (1.0, 80.0)
        };
        let error = eval::kitti::abs_rel_map(pred, gt)?;
        let error_p95 = percentile(&error.data, 95.0).max(0.05);
        Ok(Self {
            id,
            input,
            prediction: colorize_depth(pred, depth_range),
            gt: colorize_depth(gt, depth_range),
            error,
            depth_range,
            error_p95,
        })
    }
}

impl HtmlReport {
    /// Starts a report in `dir` (created); refuses a folder that already holds one, unless
    /// `overwrite`, which first removes that report's own files (`index.html`, `img_NNN.png`)
    /// and nothing else.
    pub(crate) fn create(dir: &Path, title: &str, overwrite: bool) -> anyhow::Result<Self> {
        let index = dir.join("index.html");
        if index.exists() && !overwrite {
            bail!(
                "{}: a report is already there; pass --overwrite to replace it",
                index.display()
            );
        }
        // Also what a failed run left (images without their index.html).
        if overwrite && dir.is_dir() {
            for entry in
                std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?
            {
                let path = entry?.path();
                let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
                let ours = name.is_some_and(|n| {
                    n == "index.html"
                        || (n.starts_with("img_")
                            && n.ends_with(".png")
                            && n[4..n.len() - 4].bytes().all(|b| b.is_ascii_digit()))
                });
                if ours && path.is_file() {
                    std::fs::remove_file(&path)
                        .with_context(|| format!("removing {}", path.display()))?;
                }
            }
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            title: title.to_string(),
            body: String::new(),
            images: 0,
            bar: None,
        })
    }

    /// A section heading.
    pub(crate) fn heading(&mut self, text: &str) {
        let _ = writeln!(self.body, "<h2>{}</h2>", escape(text));
    }

    /// A result table.
    pub(crate) fn table(&mut self, table: &MetricsTable) {
        self.body.push_str(&table.html());
    }

    /// Text shown as it is (monospaced, line breaks kept): a configuration file.
    pub(crate) fn preformatted(&mut self, text: &str) {
        let _ = writeln!(self.body, "<pre>{}</pre>", escape(text));
    }

    /// A paragraph of text.
    pub(crate) fn paragraph(&mut self, text: &str) {
        let _ = writeln!(self.body, "<p>{}</p>", escape(text));
    }

    fn save(&mut self, img: &image::RgbImage) -> anyhow::Result<String> {
        self.images += 1;
        let name = format!("img_{:03}.png", self.images);
        let path = self.dir.join(&name);
        if path.exists() {
            bail!(
                "{}: already exists (left by an earlier report?); not overwriting without --overwrite",
                path.display()
            );
        }
        crate::output::write_with(&path, |tmp| {
            img.save_with_format(tmp, image::ImageFormat::Png)
                .with_context(|| format!("writing {}", path.display()))
        })?;
        Ok(name)
    }

    /// A figure with a caption.
    pub(crate) fn figure(&mut self, img: &image::RgbImage, caption: &str) -> anyhow::Result<()> {
        let name = self.save(img)?;
        let _ = writeln!(
            self.body,
            "<figure><img src=\"{name}\"><figcaption>{}</figcaption></figure>",
            escape(caption)
        );
        Ok(())
    }

    /// A colour bar, magma from left to right, with `ticks` spread evenly under it (the first
    /// under its left end, the last under its right end) and `what` below them.
    fn colour_bar(&mut self, ticks: &[String], what: &str) -> anyhow::Result<()> {
        let name = match &self.bar {
            Some(n) => n.clone(),
            None => {
                let n = self.save(&magma_bar(256, 14))?;
                self.bar = Some(n.clone());
                n
            }
        };
        let spans: String = ticks
            .iter()
            .map(|t| format!("<span>{}</span>", escape(t)))
            .collect();
        let _ = writeln!(
            self.body,
            "<div class=\"bar\"><img src=\"{name}\" alt=\"{w}\"><div class=\"ends\">{spans}</div><div class=\"what\">{w}</div></div>",
            w = escape(what),
        );
        Ok(())
    }

    /// Example rows: input, prediction, ground truth and AbsRel error side by side, each depth
    /// pair with its colour bar (far to near, linear in disparity as the colours are) and the
    /// error with its own. Every error map of the call shares one scale, `0 ..=` the largest
    /// row's 95th percentile, so rows of different images or epochs compare by colour.
    pub(crate) fn examples(&mut self, examples: &[Example]) -> anyhow::Result<()> {
        let error_max = examples.iter().map(|e| e.error_p95).fold(0.05, f32::max);
        let quarters = [0.0f32, 0.25, 0.5, 0.75, 1.0];
        let error_ticks: Vec<String> = quarters
            .iter()
            .map(|q| format!("{:.2}", q * error_max))
            .collect();
        for e in examples {
            let (lo, hi) = e.depth_range;
            // The colours are linear in disparity from 1/hi (dark) to 1/lo (bright).
            let depth_ticks: Vec<String> = quarters
                .iter()
                .map(|q| format!("{:.1} m", 1.0 / (1.0 / hi + q * (1.0 / lo - 1.0 / hi))))
                .collect();
            let error = colorize_error(&e.error, error_max);
            let _ = writeln!(
                self.body,
                "<p class=\"row\">{}</p><div class=\"row\">",
                escape(&e.id)
            );
            let cells = [
                ("input", &e.input),
                ("prediction (depth, scaled as scored)", &e.prediction),
                ("ground truth (depth; grey: none)", &e.gt),
                ("AbsRel |pred − gt| / gt", &error),
            ];
            for (i, (label, img)) in cells.into_iter().enumerate() {
                let name = self.save(img)?;
                let _ = writeln!(
                    self.body,
                    "<figure><img src=\"{name}\" width=\"{}\" height=\"{}\"><figcaption>{}</figcaption>",
                    img.width(),
                    img.height(),
                    escape(label)
                );
                match i {
                    1 | 2 => self.colour_bar(&depth_ticks, "depth")?,
                    3 => self.colour_bar(&error_ticks, "AbsRel (one scale for the page)")?,
                    _ => {}
                }
                self.body.push_str("</figure>\n");
            }
            self.body.push_str("</div>\n");
        }
        Ok(())
    }

    /// Writes `index.html`; returns its path.
    pub(crate) fn finish(self) -> anyhow::Result<PathBuf> {
        let index = self.dir.join("index.html");
        let html = format!(
            "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse;margin:1em 0}}\
td,th{{border:1px solid #bbb;padding:4px 8px;text-align:right}}th{{background:#eee}}\
div.row{{display:flex;gap:8px;flex-wrap:wrap}}figure{{margin:0}}img{{max-width:100%;height:auto}}\
figcaption{{font-size:0.85em;color:#444}}caption{{text-align:left;padding:4px 0;font-weight:bold}}\
td:not(.num){{text-align:left}}p.note{{font-size:0.9em;color:#444}}\
div.bar{{max-width:320px;font-size:0.8em;color:#444}}div.bar img{{width:100%;height:12px;display:block}}\
div.ends{{display:flex;justify-content:space-between}}div.what{{text-align:center}}</style></head>\n<body><h1>{t}</h1>\n{b}</body></html>\n",
            t = escape(&self.title),
            b = self.body
        );
        crate::output::write(&index, html.as_bytes())?;
        tracing::info!(report = %index.display(), "HTML report written");
        Ok(index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_is_never_overwritten_and_holds_tables_and_rows() {
        let dir = std::env::temp_dir().join(format!("bb-report-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut r = HtmlReport::create(&dir, "t", false).unwrap();
        let mut t = MetricsTable::new("caption <x>", &["Method", "Abs Rel"]);
        t.rows.push(vec![
            eval::Cell::Text("m".into()),
            eval::Cell::num(0.1234, 3),
        ]);
        r.table(&t);
        // A 4x2 input, ground truth 2..8 m on one row and none on the other.
        let gt = DepthMap::new("gt", 4, 2, vec![2.0, 4.0, 6.0, 8.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let pred =
            DepthMap::new("pred", 4, 2, vec![2.0, 5.0, 6.0, 8.0, 3.0, 3.0, 3.0, 3.0]).unwrap();
        let e = Example::new(
            "row".into(),
            image::RgbImage::new(4, 2),
            &pred,
            &gt,
            (1e-3, 80.0),
        )
        .unwrap();
        assert_eq!(e.depth_range, (2.0, 8.0));
        assert_eq!(e.prediction.dimensions(), (4, 2));
        // Nearest is brightest; no ground truth is grey in the GT and in the error map.
        let luma = |p: &image::Rgb<u8>| p.0.iter().map(|&c| u32::from(c)).sum::<u32>();
        assert!(luma(e.gt.get_pixel(0, 0)) > luma(e.gt.get_pixel(3, 0)));
        let error = colorize_error(&e.error, e.error_p95);
        assert_eq!(e.gt.get_pixel(0, 1), error.get_pixel(0, 1));
        // Only pixel 1 is wrong (AbsRel 0.25), so it is the brightest of the error row.
        assert!(
            (1..4).all(|x| x == 1 || luma(error.get_pixel(1, 0)) > luma(error.get_pixel(x, 0)))
        );
        r.examples(&[e]).unwrap();
        let index = r.finish().unwrap();
        let text = std::fs::read_to_string(&index).unwrap();
        assert!(
            text.contains("<caption>caption &lt;x&gt;</caption>"),
            "{text}"
        );
        assert!(text.contains("<td class=\"num\">0.123</td>"), "{text}");
        // Four images and one colour bar, shared by the three coloured maps.
        assert!(text.contains("img_005.png") && text.contains("8.0 m") && text.contains("2.0 m"));
        // Five ticks per bar; the middle depth tick is the disparity midpoint, 2 / (1/2 + 1/8).
        assert!(text.contains("3.2 m"), "{text}");
        assert_eq!(text.matches("<span>").count(), 15);
        assert!(dir.join("img_005.png").is_file() && !dir.join("img_006.png").exists());
        assert_eq!(text.matches("class=\"bar\"").count(), 3);
        let err = HtmlReport::create(&dir, "t", false)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("--overwrite"), "{err}");
        // --overwrite removes the report's own files and keeps anything else.
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        let r = HtmlReport::create(&dir, "t", true).unwrap();
        assert!(!dir.join("img_001.png").exists() && !dir.join("index.html").exists());
        assert!(dir.join("notes.txt").is_file());
        r.finish().unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
