//! `--report DIR` of `cli eval`: one self-contained HTML page (`DIR/index.html`) with the result
//! tables, plots and a few input | prediction | ground-truth rows, the images as PNGs beside it.
//! An existing report is never overwritten.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use data::{Image, Rgb8};
use eval::DepthMap;

use crate::cmd::infer::colorize;

/// How many example rows a depth report shows.
pub(crate) const EXAMPLE_ROWS: usize = 4;

/// An HTML report being written.
pub(crate) struct HtmlReport {
    dir: PathBuf,
    title: String,
    body: String,
    images: usize,
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Markdown table cells of one `| a | b |` line.
fn cells(line: &str) -> Vec<String> {
    line.trim()
        .trim_start_matches('|')
        .trim_end_matches('|')
        .split('|')
        .map(|c| escape(c.trim()))
        .collect()
}

/// The HTML of the Markdown this crate prints: pipe tables (header, `---` row, body) and plain
/// lines as paragraphs.
pub(crate) fn markdown_to_html(md: &str) -> String {
    let mut out = String::new();
    let lines: Vec<&str> = md.lines().collect();
    let mut i = 0;
    while i < lines.len() {
        let l = lines[i].trim();
        if l.starts_with('|') {
            out.push_str("<table>\n");
            let mut header = true;
            while i < lines.len() && lines[i].trim().starts_with('|') {
                let row = lines[i].trim();
                let is_rule = row.chars().all(|c| matches!(c, '|' | '-' | ':' | ' '));
                if !is_rule {
                    let tag = if header { "th" } else { "td" };
                    out.push_str("<tr>");
                    for c in cells(row) {
                        let _ = write!(out, "<{tag}>{c}</{tag}>");
                    }
                    out.push_str("</tr>\n");
                }
                header = false;
                i += 1;
            }
            out.push_str("</table>\n");
        } else {
            if !l.is_empty() {
                let _ = writeln!(out, "<p>{}</p>", escape(l.trim_start_matches('#').trim()));
            }
            i += 1;
        }
    }
    out
}

/// 8-bit RGB of a network-input image (`[3, H, W]` in [0, 1]).
pub(crate) fn image_to_rgb(im: &Image) -> image::RgbImage {
    let plane = im.width * im.height;
    image::RgbImage::from_fn(im.width as u32, im.height as u32, |x, y| {
        let i = y as usize * im.width + x as usize;
        let px = |c: usize| (im.data[c * plane + i].clamp(0.0, 1.0) * 255.0).round() as u8;
        image::Rgb([px(0), px(1), px(2)])
    })
}

/// An 8-bit RGB image as `image` holds it.
pub(crate) fn rgb8_to_image(rgb: &Rgb8) -> anyhow::Result<image::RgbImage> {
    image::RgbImage::from_raw(rgb.width as u32, rgb.height as u32, rgb.data.clone())
        .context("RGB buffer has the wrong size")
}

/// Ground-truth depth coloured like a prediction (as disparity `1/d`; pixels without ground
/// truth stay black).
pub(crate) fn colorize_gt(gt: &DepthMap) -> anyhow::Result<image::RgbImage> {
    let valid: Vec<f32> = gt
        .data
        .iter()
        .map(|&d| if d > 0.0 { 1.0 / d } else { 0.0 })
        .collect();
    let mut img = colorize(&DepthMap::new("gt disparity", gt.width, gt.height, valid)?);
    for (p, &d) in img.pixels_mut().zip(&gt.data) {
        if d <= 0.0 {
            *p = image::Rgb([0, 0, 0]);
        }
    }
    Ok(img)
}

impl HtmlReport {
    /// Starts a report in `dir` (created); refuses a folder that already holds one.
    pub(crate) fn create(dir: &Path, title: &str) -> anyhow::Result<Self> {
        let index = dir.join("index.html");
        if index.exists() {
            bail!(
                "{}: a report is already there; not overwriting",
                index.display()
            );
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            title: title.to_string(),
            body: String::new(),
            images: 0,
        })
    }

    /// A section heading.
    pub(crate) fn heading(&mut self, text: &str) {
        let _ = writeln!(self.body, "<h2>{}</h2>", escape(text));
    }

    /// Markdown output (tables, lines) as HTML.
    pub(crate) fn markdown(&mut self, md: &str) {
        self.body.push_str(&markdown_to_html(md));
    }

    fn save(&mut self, img: &image::RgbImage) -> anyhow::Result<String> {
        self.images += 1;
        let name = format!("img_{:03}.png", self.images);
        let path = self.dir.join(&name);
        if path.exists() {
            bail!("{}: already exists; not overwriting", path.display());
        }
        img.save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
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

    /// One row of images side by side, each with a label, under a caption.
    pub(crate) fn image_row(
        &mut self,
        caption: &str,
        images: &[(&str, &image::RgbImage)],
    ) -> anyhow::Result<()> {
        let _ = writeln!(
            self.body,
            "<p class=\"row\">{}</p><div class=\"row\">",
            escape(caption)
        );
        for (label, img) in images {
            let name = self.save(img)?;
            let _ = writeln!(
                self.body,
                "<figure><img src=\"{name}\"><figcaption>{}</figcaption></figure>",
                escape(label)
            );
        }
        self.body.push_str("</div>\n");
        Ok(())
    }

    /// Writes `index.html`; returns its path.
    pub(crate) fn finish(self) -> anyhow::Result<PathBuf> {
        let index = self.dir.join("index.html");
        let html = format!(
            "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse;margin:1em 0}}\
td,th{{border:1px solid #bbb;padding:4px 8px;text-align:right}}th{{background:#eee}}\
div.row{{display:flex;gap:8px;flex-wrap:wrap}}figure{{margin:0}}img{{max-width:100%}}\
figcaption{{font-size:0.85em;color:#444}}</style></head>\n<body><h1>{t}</h1>\n{b}</body></html>\n",
            t = escape(&self.title),
            b = self.body
        );
        std::fs::write(&index, html).with_context(|| format!("writing {}", index.display()))?;
        tracing::info!(report = %index.display(), "HTML report written");
        Ok(index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_tables_become_html_tables() {
        let md = "# title\n| a | b<c |\n|---|---|\n| 1 | 2 |\n";
        let html = markdown_to_html(md);
        assert_eq!(
            html,
            "<p>title</p>\n<table>\n<tr><th>a</th><th>b&lt;c</th></tr>\n<tr><td>1</td><td>2</td></tr>\n</table>\n"
        );
    }

    #[test]
    fn a_report_is_never_overwritten() {
        let dir = std::env::temp_dir().join(format!("bb-report-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut r = HtmlReport::create(&dir, "t").unwrap();
        r.markdown("| x |\n|---|\n| 1 |");
        let img = image::RgbImage::new(4, 2);
        r.image_row("row", &[("input", &img), ("prediction", &img)])
            .unwrap();
        let index = r.finish().unwrap();
        let text = std::fs::read_to_string(&index).unwrap();
        assert!(text.contains("<td>1</td>") && text.contains("img_002.png"));
        assert!(dir.join("img_001.png").is_file());
        let err = HtmlReport::create(&dir, "t").err().unwrap().to_string();
        assert!(err.contains("not overwriting"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
