//! Figures with axes, ticks and text (plotters, drawn into an RGB buffer with an embedded
//! DejaVu Sans, so no system font is needed): bar charts with error whiskers for result tables.

use plotters::prelude::*;

use crate::error::Result;
use crate::plot::{Chart, FAMILY, Raster, plot_error, register_font};

/// One bar: a labelled value with a symmetric error (NaN: no whisker).
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    /// Label under the bar.
    pub label: String,
    /// Height.
    pub value: f64,
    /// Half-length of the whisker (e.g. a standard deviation).
    pub error: f64,
    /// Individual values drawn as dots over the bar (e.g. one per seed).
    pub points: Vec<f64>,
}

/// A bar chart: `bars` left to right, drawn from 0 (up or down), titled `title`, with `y_label`.
pub struct BarChart<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// y axis description.
    pub y_label: &'a str,
    /// The bars.
    pub bars: &'a [Bar],
    /// Size in pixels.
    pub size: (u32, u32),
}

impl BarChart<'_> {
    /// The y range: 0, every bar with its whisker and every dot, padded by 12%.
    fn y_range(&self) -> (f64, f64) {
        let (mut lo, mut hi) = (0.0f64, 0.0f64);
        for b in self.bars {
            let e = if b.error.is_finite() { b.error } else { 0.0 };
            for v in [b.value - e, b.value + e]
                .into_iter()
                .chain(b.points.iter().copied())
            {
                if v.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
        }
        let pad = if hi > lo { 0.12 * (hi - lo) } else { 1.0 };
        (if lo < 0.0 { lo - pad } else { 0.0 }, hi + pad)
    }

    /// Renders the chart.
    pub fn render(&self) -> Result<Raster> {
        register_font()?;
        let (w, h) = self.size;
        let mut rgb = vec![255u8; (w * h * 3) as usize];
        let (lo, hi) = self.y_range();
        // Enough decimals for ticks about a tenth of the range apart.
        let decimals = (1.0 - ((hi - lo) / 10.0).log10().floor()).clamp(0.0, 8.0) as usize;
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_error)?;
            let n = self.bars.len();
            let mut chart = ChartBuilder::on(&root)
                .caption(self.title, (FAMILY, 22))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(84)
                .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), lo..hi)
                .map_err(plot_error)?;
            let labels: Vec<String> = self.bars.iter().map(|b| b.label.clone()).collect();
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(n.max(1))
                .x_label_formatter(&|x| {
                    let i = x.round();
                    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                        labels[i as usize].clone()
                    } else {
                        String::new()
                    }
                })
                .y_label_formatter(&|v| {
                    if decimals > 4 {
                        format!("{v:.1e}")
                    } else {
                        format!("{v:.decimals$}")
                    }
                })
                .y_desc(self.y_label)
                .label_style((FAMILY, 15))
                .axis_desc_style((FAMILY, 16))
                .draw()
                .map_err(plot_error)?;
            if lo < 0.0 {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(-0.5, 0.0), (n as f64 - 0.5, 0.0)],
                        BLACK.stroke_width(1),
                    )))
                    .map_err(plot_error)?;
            }
            for (i, b) in self.bars.iter().enumerate() {
                draw_bar(&mut chart, i as f64, b)?;
            }
            root.present().map_err(plot_error)?;
        }
        Ok(Raster {
            width: w,
            height: h,
            rgb,
        })
    }
}

/// Bar `b` at x position `x`: the bar, its whisker and its dots.
fn draw_bar(chart: &mut Chart<'_, BitMapBackend<'_>>, x: f64, b: &Bar) -> Result<()> {
    let fill = RGBColor(70, 110, 190);
    if b.value.is_finite() {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x - 0.3, 0.0), (x + 0.3, b.value)],
                fill.mix(0.8).filled(),
            )))
            .map_err(plot_error)?;
    }
    if b.value.is_finite() && b.error.is_finite() {
        let (lo, hi) = (b.value - b.error, b.value + b.error);
        let whisker = [
            vec![(x, lo), (x, hi)],
            vec![(x - 0.08, lo), (x + 0.08, lo)],
            vec![(x - 0.08, hi), (x + 0.08, hi)],
        ];
        chart
            .draw_series(
                whisker
                    .into_iter()
                    .map(|p| PathElement::new(p, BLACK.stroke_width(2))),
            )
            .map_err(plot_error)?;
    }
    chart
        .draw_series(
            b.points
                .iter()
                .filter(|v| v.is_finite())
                .map(|&v| Circle::new((x, v), 4, RGBColor(230, 120, 30).filled())),
        )
        .map_err(plot_error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_are_drawn_to_their_values_with_text_around_them() {
        let bars = [
            Bar {
                label: "row 1".into(),
                value: 0.2,
                error: 0.02,
                points: vec![0.18, 0.22],
            },
            Bar {
                label: "row 7".into(),
                value: 0.1,
                error: f64::NAN,
                points: vec![],
            },
        ];
        let r = BarChart {
            title: "AbsRel",
            y_label: "AbsRel",
            bars: &bars,
            size: (480, 320),
        }
        .render()
        .expect("renders");
        assert_eq!(r.rgb.len(), 480 * 320 * 3);
        // The bar colour, counted per column; runs of such columns are the bars, left to right,
        // and the first is about twice as tall.
        let column: Vec<usize> = (0..r.width)
            .map(|x| {
                (0..r.height)
                    .filter(|&y| {
                        let [red, g, b] = r.pixel(x, y);
                        b > 150 && red < 150 && g < 160
                    })
                    .count()
            })
            .collect();
        let mut heights = Vec::new();
        for run in column.split(|&c| c < 10).filter(|run| !run.is_empty()) {
            heights.push(*run.iter().max().unwrap_or(&0));
        }
        assert_eq!(heights.len(), 2, "bars found: {heights:?}");
        let ratio = heights[0] as f64 / heights[1] as f64;
        assert!((ratio - 2.0).abs() < 0.1, "bar heights {heights:?}");
        // Text (title, labels, ticks) puts dark pixels outside the plot area: the top band.
        let dark_top = (0..480)
            .flat_map(|x| (0..30).map(move |y| (x, y)))
            .filter(|&(x, y)| r.pixel(x, y)[0] < 100)
            .count();
        assert!(dark_top > 20, "no title drawn ({dark_top} dark pixels)");
    }
}
