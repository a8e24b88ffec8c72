//! Line, scatter and bar plots for report figures (training curves, the curriculum, pose ATE and
//! trajectories), drawn with plotters: axes, ticks, axis labels, a title per panel, a legend, and
//! several panels on a grid in one [`Figure`].
//!
//! [`Figure::render`] returns plain RGB pixels (text in the embedded DejaVu Sans, so no system
//! font is needed and this crate needs no image library; callers encode the PNG);
//! [`Figure::to_svg`] returns an SVG document (text as `<text>` elements).

use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{EvalError, Result};

/// DejaVu Sans (Bitstream Vera licence, `assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
/// The family name the embedded font is registered under (SVG readers use their own sans-serif).
pub(crate) const FAMILY: &str = "sans-serif";

/// Registers the embedded font with plotters (once per process).
pub(crate) fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if !ok {
        return Err(EvalError::Invalid {
            what: "plot font".into(),
            detail: "the embedded font could not be read".into(),
        });
    }
    Ok(())
}

/// A plotters error as this crate's error.
pub(crate) fn plot_error(e: impl std::fmt::Display) -> EvalError {
    EvalError::Invalid {
        what: "plot".into(),
        detail: e.to_string(),
    }
}

/// Pixels of an RGB image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

impl Raster {
    /// The colour at `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Matplotlib's `tab10` colours, for series that need no particular colour.
pub const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A polyline through the points (non-finite points break it).
    Line,
    /// A dot at each point.
    Points,
    /// Both.
    LinePoints,
    /// A bar from 0 to each point's y, `width` wide in x units, centred on its x.
    Bars {
        /// Bar width in data units.
        width: f64,
    },
}

/// One series of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry (empty: not in the legend).
    pub label: String,
    /// `(x, y)` in data units, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: [u8; 3],
    /// How it is drawn.
    pub mark: Mark,
    /// Symmetric y error of each point (whiskers; empty: none; NaN: none at that point).
    pub errors: Vec<f64>,
}

impl Series {
    /// A line series.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: [u8; 3]) -> Self {
        Self {
            label: label.into(),
            points,
            color,
            mark: Mark::Line,
            errors: Vec::new(),
        }
    }

    /// The same series drawn as `mark`.
    pub fn with_mark(mut self, mark: Mark) -> Self {
        self.mark = mark;
        self
    }

    /// The same series with y errors (one per point).
    pub fn with_errors(mut self, errors: Vec<f64>) -> Self {
        self.errors = errors;
        self
    }

    fn finite(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    }
}

/// Where a panel's legend goes (inside the plot area).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Legend {
    /// Top right corner.
    UpperRight,
    /// Top left corner.
    UpperLeft,
    /// Bottom right corner.
    LowerRight,
    /// Bottom left corner.
    LowerLeft,
    /// No legend.
    Hidden,
}

/// One set of axes: series, labels, optional fixed ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Title above the axes.
    pub title: String,
    /// x axis label (with its unit).
    pub x_label: String,
    /// y axis label (with its unit).
    pub y_label: String,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// x positions of light grey vertical lines (e.g. epoch boundaries).
    pub vlines: Vec<f64>,
    /// x positions of dark dashed vertical lines with a label at their top (e.g. where a
    /// training stage starts).
    pub markers: Vec<(f64, String)>,
    /// Fixed x range (`None`: the data's).
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (`None`: the data's, padded).
    pub y_range: Option<(f64, f64)>,
    /// Start the y axis at 0 (or below, for negative data) instead of the smallest value.
    pub y_from_zero: bool,
    /// x ticks only at integers (epochs, frame separations).
    pub x_integer: bool,
    /// Same data units per pixel on both axes (trajectories seen from above).
    pub equal_aspect: bool,
    /// Legend position.
    pub legend: Legend,
}

impl Panel {
    /// An empty panel with labels; fields can be set after.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            vlines: Vec::new(),
            markers: Vec::new(),
            x_range: None,
            y_range: None,
            y_from_zero: false,
            x_integer: false,
            equal_aspect: false,
            legend: Legend::UpperRight,
        }
    }

    /// `((x_min, x_max), (y_min, y_max))` over every finite point (bars and whiskers included,
    /// fixed ranges applied, no padding); `None` without points.
    pub fn ranges(&self) -> Option<((f64, f64), (f64, f64))> {
        let mut r: Option<((f64, f64), (f64, f64))> = None;
        let mut add = |x: f64, y: f64| {
            r = Some(match r {
                None => ((x, x), (y, y)),
                Some(((x0, x1), (y0, y1))) => ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))),
            });
        };
        for s in &self.series {
            for (i, &(x, y)) in s.points.iter().enumerate() {
                if !(x.is_finite() && y.is_finite()) {
                    continue;
                }
                add(x, y);
                if let Mark::Bars { width } = s.mark {
                    add(x - width / 2.0, 0.0);
                    add(x + width / 2.0, 0.0);
                }
                if let Some(&e) = s.errors.get(i).filter(|e| e.is_finite()) {
                    add(x, y - e);
                    add(x, y + e);
                }
            }
        }
        let ((x0, x1), (y0, y1)) = r?;
        let y0 = if self.y_from_zero { y0.min(0.0) } else { y0 };
        Some((
            self.x_range.unwrap_or((x0, x1)),
            self.y_range.unwrap_or((y0, y1)),
        ))
    }
}

/// Panels on a grid, `columns` wide, filled row by row, with an optional title over all.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title over the whole figure (empty: none).
    pub title: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Panels per row (at least 1).
    pub columns: usize,
    /// The panels.
    pub panels: Vec<Panel>,
}

// Text sizes (pixels) and the room kept for them; chosen so that 13 px tick labels of up to seven
// characters and the axis label fit beside the axes of a 400x300 panel.
const TITLE_SIZE: u32 = 20;
const FIGURE_TITLE_SIZE: u32 = 24;
const TICK_SIZE: u32 = 13;
const LABEL_SIZE: u32 = 15;
const X_AREA: u32 = 44;
const Y_AREA: u32 = 72;
const MARGIN: u32 = 12;
const X_TICKS: usize = 8;
const Y_TICKS: usize = 6;
/// Height of one legend entry (pixels).
const LEGEND_ROW: f64 = 19.0;

/// Decimals for tick labels of an axis `span` long with at most `ticks` labels: enough for the
/// round step plotters picks (at least `span / ticks`), with no trailing zero in the usual case.
fn decimals(span: f64, ticks: usize) -> usize {
    let step = span.max(1e-12) / (ticks as f64 * 0.7);
    (-step.log10().floor()).clamp(0.0, 8.0) as usize
}

fn tick_label(v: f64, decimals: usize) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e6 || (decimals > 4 && v.abs() < 1e-3) {
        format!("{v:.2e}")
    } else {
        // "-0.00" reads oddly at the origin.
        let s = format!("{v:.decimals$}");
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            s.trim_start_matches('-').to_string()
        } else {
            s
        }
    }
}

/// The parts of a polyline inside the box `[x0, x1] x [y0, y1]` (each segment clipped by
/// Liang-Barsky), as runs of at least two points; a non-finite point breaks the line. plotters
/// draws paths unclipped, so a point beyond a fixed range would otherwise streak across the
/// title and the neighbouring panels.
fn clip_polyline(
    points: &[(f64, f64)],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let clip = |(ax, ay): (f64, f64), (bx, by): (f64, f64)| {
        let (dx, dy) = (bx - ax, by - ay);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [(-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        (t0 <= t1).then_some((
            (ax + t0 * dx, ay + t0 * dy),
            (ax + t1 * dx, ay + t1 * dy),
            t1 < 1.0,
        ))
    };
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut open = false;
    for pair in points.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let finite = a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite();
        match clip(a, b).filter(|_| finite) {
            Some((start, end, leaves)) => {
                if !open {
                    runs.push(vec![start]);
                }
                if let Some(r) = runs.last_mut() {
                    r.push(end);
                }
                open = !leaves;
            }
            None => open = false,
        }
    }
    runs.retain(|r| r.len() > 1);
    runs
}

/// The runs of a clipped line as plotters should draw them. plotters joins the segments of a
/// thick path with miters, and at the sharp turns of a dense noisy series (one step per pixel)
/// those miters shoot far past the axes; runs with more than one point per 4 of the `plot_width`
/// pixels are drawn one segment at a time, without joins.
fn unjoined_where_dense(runs: Vec<Vec<(f64, f64)>>, plot_width: f64) -> Vec<Vec<(f64, f64)>> {
    let dense = |r: &Vec<(f64, f64)>| r.len() as f64 > plot_width / 4.0;
    runs.into_iter()
        .flat_map(|r| {
            if dense(&r) {
                r.windows(2).map(<[_]>::to_vec).collect()
            } else {
                vec![r]
            }
        })
        .collect()
}

/// The error whiskers of a series: a vertical bar and two caps `cap` wide per finite point.
fn whisker_paths(s: &Series, cap: f64) -> Vec<Vec<(f64, f64)>> {
    s.points
        .iter()
        .zip(&s.errors)
        .filter(|((x, y), e)| x.is_finite() && y.is_finite() && e.is_finite())
        .flat_map(|(&(x, y), &e)| {
            [
                vec![(x, y - e), (x, y + e)],
                vec![(x - cap, y - e), (x + cap, y - e)],
                vec![(x - cap, y + e), (x + cap, y + e)],
            ]
        })
        .collect()
}

/// A panel's chart: f64 axes.
pub(crate) type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Where a panel draws: its axis ranges and the plot area's size in pixels.
struct Bounds {
    x: (f64, f64),
    y: (f64, f64),
    plot_px: (f64, f64),
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Widens `(lo, hi)` to at least `half` either side of its centre (a single value, or values that
/// differ in the last digits, still get readable ticks).
fn widen((lo, hi): (f64, f64), half: f64) -> (f64, f64) {
    if hi - lo >= 2.0 * half {
        (lo, hi)
    } else {
        let c = (lo + hi) / 2.0;
        (c - half, c + half)
    }
}

/// The smallest half-span of an axis over `(lo, hi)`: 5% of the magnitude for a single value,
/// 0.05% for values that differ (1 at 0).
fn min_half((lo, hi): (f64, f64)) -> f64 {
    let m = lo.abs().max(hi.abs());
    let share = if hi > lo { 5e-4 } else { 5e-2 };
    if m > 0.0 { share * m } else { 1.0 }
}

impl Panel {
    /// The axis ranges to draw: the data's with room around it, fixed ones as given.
    fn draw_ranges(&self, plot_px: (f64, f64)) -> ((f64, f64), (f64, f64)) {
        let Some(((x0, x1), (y0, y1))) = self.ranges() else {
            return (
                self.x_range.unwrap_or((0.0, 1.0)),
                self.y_range.unwrap_or((0.0, 1.0)),
            );
        };
        // An integer axis with one value shows that value alone.
        let x_half = if self.x_integer {
            0.5
        } else {
            min_half((x0, x1))
        };
        let (x0, x1) = widen((x0, x1), x_half);
        let (y0, y1) = widen((y0, y1), min_half((y0, y1)));
        let has_marks = self.series.iter().any(|s| s.mark != Mark::Line);
        let (mut x0, mut x1) = if self.x_range.is_some() || !has_marks {
            (x0, x1)
        } else {
            let p = 0.04 * (x1 - x0);
            (x0 - p, x1 + p)
        };
        let (mut y0, mut y1) = if self.y_range.is_some() {
            (y0, y1)
        } else {
            let p = 0.06 * (y1 - y0);
            // Room for the legend above (or below) the data, so that it hides none of it.
            let entries = self.series.iter().filter(|s| !s.label.is_empty()).count();
            let legend_px = if self.legend == Legend::Hidden || entries == 0 {
                0.0
            } else {
                entries as f64 * LEGEND_ROW + 20.0
            };
            let frac = (legend_px / plot_px.1.max(1.0)).min(0.6);
            let room = frac / (1.0 - frac) * (y1 - y0) + p;
            let (top, bottom) = match self.legend {
                Legend::UpperLeft | Legend::UpperRight => (room, p),
                Legend::LowerLeft | Legend::LowerRight => (p, room),
                Legend::Hidden => (p, p),
            };
            // A zero start stays at zero (a lower legend then sits over the data's low end).
            let lo = if self.y_from_zero && y0 == 0.0 {
                0.0
            } else {
                y0 - bottom
            };
            (lo, y1 + top)
        };
        if self.equal_aspect {
            let (w, h) = (plot_px.0.max(1.0), plot_px.1.max(1.0));
            let per_px = ((x1 - x0) / w).max((y1 - y0) / h);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            (x0, x1) = (cx - per_px * w / 2.0, cx + per_px * w / 2.0);
            (y0, y1) = (cy - per_px * h / 2.0, cy + per_px * h / 2.0);
        }
        ((x0, x1), (y0, y1))
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let (w, h) = area.dim_in_pixel();
        let caption_px = if self.title.is_empty() {
            0
        } else {
            TITLE_SIZE + 8
        };
        let plot_px = (
            f64::from(w.saturating_sub(Y_AREA + 2 * MARGIN)),
            f64::from(h.saturating_sub(X_AREA + caption_px + 2 * MARGIN)),
        );
        let ((x0, x1), (y0, y1)) = self.draw_ranges(plot_px);
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(MARGIN)
            .x_label_area_size(X_AREA)
            .y_label_area_size(Y_AREA);
        if !self.title.is_empty() {
            builder.caption(&self.title, (FAMILY, TITLE_SIZE));
        }
        let mut chart = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_error)?;
        let b = Bounds {
            x: (x0, x1),
            y: (y0, y1),
            plot_px,
        };
        self.draw_mesh(&mut chart, &b)?;
        self.draw_guides(&mut chart, &b)?;
        let mut labelled = false;
        for s in &self.series {
            labelled |= self.draw_series(&mut chart, s, &b)?;
        }
        if self.ranges().is_none() {
            let (px, py) = (w as i32 / 2, h as i32 / 2);
            area.draw(&Text::new(
                "no data",
                (px - 28, py - 8),
                (FAMILY, LABEL_SIZE)
                    .into_font()
                    .color(&RGBColor(120, 120, 120)),
            ))
            .map_err(plot_error)?;
        }
        if labelled {
            self.draw_legend(&mut chart)?;
        }
        Ok(())
    }

    /// The grid, ticks and axis labels.
    fn draw_mesh<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        b: &Bounds,
    ) -> Result<()> {
        let ((x0, x1), (y0, y1)) = (b.x, b.y);
        let (xd, yd) = (decimals(x1 - x0, X_TICKS), decimals(y1 - y0, Y_TICKS));
        let x_integer = self.x_integer;
        let x_fmt = move |v: &f64| {
            if x_integer {
                if (v - v.round()).abs() < 1e-6 {
                    format!("{}", v.round() as i64)
                } else {
                    String::new()
                }
            } else {
                tick_label(*v, xd)
            }
        };
        let y_fmt = move |v: &f64| tick_label(*v, yd);
        // Integer axes get a tick per integer while they fit; plotters picks round steps.
        let x_ticks = if x_integer {
            ((x1 - x0).floor() as usize + 1).clamp(2, 10)
        } else {
            X_TICKS
        };
        chart
            .configure_mesh()
            .x_labels(x_ticks)
            .y_labels(Y_TICKS)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FAMILY, TICK_SIZE))
            .axis_desc_style((FAMILY, LABEL_SIZE))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(plot_error)?;
        Ok(())
    }

    /// The grey vertical lines, the labelled dashed markers and the zero line.
    fn draw_guides<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        b: &Bounds,
    ) -> Result<()> {
        let ((x0, x1), (y0, y1)) = (b.x, b.y);
        let guide = RGBColor(170, 170, 170);
        chart
            .draw_series(
                self.vlines
                    .iter()
                    .filter(|v| v.is_finite() && **v >= x0 && **v <= x1)
                    .map(|&v| PathElement::new(vec![(v, y0), (v, y1)], guide.stroke_width(1))),
            )
            .map_err(plot_error)?;
        let dark = RGBColor(60, 60, 60);
        for (v, label) in self.markers.iter().filter(|(v, _)| *v >= x0 && *v <= x1) {
            // Dashes of a twentieth of the height, drawn as separate segments.
            let dashes = (0..20).step_by(2).map(|i| {
                let (a, b) = (f64::from(i) / 20.0, f64::from(i + 1) / 20.0);
                PathElement::new(
                    vec![(*v, y0 + a * (y1 - y0)), (*v, y0 + b * (y1 - y0))],
                    dark.stroke_width(2),
                )
            });
            chart.draw_series(dashes).map_err(plot_error)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!(" {label}"),
                    (*v, y1),
                    (FAMILY, TICK_SIZE).into_font().color(&dark),
                )))
                .map_err(plot_error)?;
        }
        if y0 < 0.0 && y1 > 0.0 {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x0, 0.0), (x1, 0.0)],
                    BLACK.stroke_width(1),
                )))
                .map_err(plot_error)?;
        }
        Ok(())
    }

    /// One series (bars, points or a clipped line, its legend entry and its error whiskers);
    /// whether it has a legend entry.
    fn draw_series<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        s: &Series,
        b: &Bounds,
    ) -> Result<bool> {
        let ((x0, x1), (y0, y1), plot_px) = (b.x, b.y, b.plot_px);
        let c = rgb(s.color);
        let anno = match s.mark {
            Mark::Bars { width } => chart
                .draw_series(s.finite().map(|(x, y)| {
                    // Clamped to the axes: plotters does not clip what it draws.
                    let (l, r) = ((x - width / 2.0).max(x0), (x + width / 2.0).min(x1));
                    let (b, t) = (0.0f64.clamp(y0, y1), y.clamp(y0, y1));
                    Rectangle::new([(l, b), (r.max(l), t)], c.mix(0.85).filled())
                }))
                .map_err(plot_error)?,
            Mark::Line | Mark::LinePoints | Mark::Points => {
                let runs = clip_polyline(&s.points, (x0, x1), (y0, y1));
                let inside = |&(x, y): &(f64, f64)| x >= x0 && x <= x1 && y >= y0 && y <= y1;
                let circles = || {
                    s.finite()
                        .filter(inside)
                        .map(|p| Circle::new(p, 4, c.filled()))
                };
                if s.mark == Mark::LinePoints {
                    chart.draw_series(circles()).map_err(plot_error)?;
                }
                if s.mark == Mark::Points {
                    chart.draw_series(circles()).map_err(plot_error)?
                } else {
                    chart
                        .draw_series(
                            unjoined_where_dense(runs, plot_px.0)
                                .into_iter()
                                .map(|r| PathElement::new(r, c.stroke_width(2))),
                        )
                        .map_err(plot_error)?
                }
            }
        };
        let labelled = !s.label.is_empty() && self.legend != Legend::Hidden;
        if labelled {
            let mark = s.mark;
            anno.label(s.label.as_str())
                .legend(move |(x, y)| match mark {
                    Mark::Bars { .. } => {
                        Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.filled()).into_dyn()
                    }
                    Mark::Points => Circle::new((x + 8, y), 4, c.filled()).into_dyn(),
                    _ => PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3)).into_dyn(),
                });
        }
        let whiskers = whisker_paths(s, 0.012 * (x1 - x0));
        chart
            .draw_series(
                whiskers
                    .into_iter()
                    .map(|p| PathElement::new(p, c.stroke_width(1))),
            )
            .map_err(plot_error)?;
        Ok(labelled)
    }

    /// The legend box of the labelled series.
    fn draw_legend<'a, DB: DrawingBackend + 'a>(&self, chart: &mut Chart<'a, DB>) -> Result<()> {
        let pos = match self.legend {
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
            Legend::UpperRight | Legend::Hidden => SeriesLabelPosition::UpperRight,
        };
        chart
            .configure_series_labels()
            .position(pos)
            .margin(8)
            .legend_area_size(26)
            .label_font((FAMILY, TICK_SIZE))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(150, 150, 150))
            .draw()
            .map_err(plot_error)?;
        Ok(())
    }
}

impl Figure {
    /// A figure of `panels`, `columns` per row, `width` x `height` pixels, no overall title.
    pub fn new(width: u32, height: u32, columns: usize, panels: Vec<Panel>) -> Self {
        Self {
            title: String::new(),
            width,
            height,
            columns,
            panels,
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(plot_error)?;
        let area = if self.title.is_empty() {
            root.clone()
        } else {
            root.titled(&self.title, (FAMILY, FIGURE_TITLE_SIZE))
                .map_err(plot_error)?
        };
        let cols = self.columns.max(1);
        let rows = self.panels.len().div_ceil(cols).max(1);
        for (panel, cell) in self.panels.iter().zip(area.split_evenly((rows, cols))) {
            panel.draw(&cell)?;
        }
        root.present().map_err(plot_error)
    }

    /// Draws the figure into RGB pixels (white background).
    pub fn render(&self) -> Result<Raster> {
        register_font()?;
        let (w, h) = (self.width.max(16), self.height.max(16));
        let mut rgb = vec![255u8; w as usize * h as usize * 3];
        self.draw(BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area())?;
        Ok(Raster {
            width: w,
            height: h,
            rgb,
        })
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> Result<String> {
        register_font()?;
        let (w, h) = (self.width.max(16), self.height.max(16));
        let mut svg = String::new();
        {
            // The backend writes into `svg` when it is dropped at the end of this block.
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            self.draw(root)?;
        }
        Ok(svg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel(points: Vec<(f64, f64)>) -> Panel {
        let mut p = Panel::new("Loss", "step", "loss");
        p.series.push(Series::line("total", points, [255, 0, 0]));
        p
    }

    fn is_red([r, g, b]: [u8; 3]) -> bool {
        r > 200 && g < 80 && b < 80
    }

    fn dark([r, g, b]: [u8; 3]) -> bool {
        u16::from(r) + u16::from(g) + u16::from(b) < 300
    }

    #[test]
    fn a_line_is_drawn_inside_the_axes_with_text_around_them() {
        let fig = Figure::new(
            480,
            320,
            1,
            vec![panel(vec![(0.0, 0.0), (1.0, 1.0), (2.0, 0.5)])],
        );
        let r = fig.render().expect("renders");
        assert_eq!((r.width, r.height, r.rgb.len()), (480, 320, 480 * 320 * 3));
        // The red line lies right of the y-label area and above the x-label area.
        let red: Vec<(u32, u32)> = (0..r.width)
            .flat_map(|x| (0..r.height).map(move |y| (x, y)))
            .filter(|&(x, y)| is_red(r.pixel(x, y)))
            .collect();
        assert!(red.len() > 200, "line pixels: {}", red.len());
        assert!(
            red.iter()
                .all(|&(x, y)| x > MARGIN + Y_AREA - 2 && y < 320 - X_AREA - MARGIN + 2)
        );
        // Text: the title in the top band, tick labels and the y label left of the axis, tick
        // labels and the x label under it.
        let count = |xs: std::ops::Range<u32>, ys: std::ops::Range<u32>| {
            xs.flat_map(|x| ys.clone().map(move |y| (x, y)))
                .filter(|&(x, y)| dark(r.pixel(x, y)))
                .count()
        };
        assert!(count(150..330, 0..36) > 40, "title");
        assert!(
            count(0..MARGIN + Y_AREA - 4, 60..260) > 80,
            "y ticks and label"
        );
        assert!(
            count(100..460, 320 - X_AREA - MARGIN + 4..320) > 80,
            "x ticks and label"
        );
        // The y label (rotated) sits at the far left, apart from the tick labels.
        assert!(count(0..MARGIN + 20, 100..220) > 20, "y label");
    }

    /// A point beyond a fixed y range (a loss spike, an automask share of 100% on a 0-70% axis)
    /// drew its segments across the title and past the x axis.
    #[test]
    fn lines_beyond_a_fixed_range_are_clipped_to_the_axes() {
        let mut p = panel(vec![
            (0.0, 0.2),
            (1.0, 50.0),
            (2.0, 0.4),
            (3.0, -50.0),
            (4.0, 0.6),
        ]);
        p.y_range = Some((0.0, 1.0));
        let r = Figure::new(480, 320, 1, vec![p]).render().expect("renders");
        let red: Vec<(u32, u32)> = (0..r.width)
            .flat_map(|x| (0..r.height).map(move |y| (x, y)))
            .filter(|&(x, y)| is_red(r.pixel(x, y)))
            .collect();
        assert!(red.len() > 100, "line pixels: {}", red.len());
        let title_band = MARGIN + TITLE_SIZE + 8;
        assert!(
            red.iter()
                .all(|&(_, y)| y >= title_band - 2 && y < 320 - X_AREA - MARGIN + 2),
            "a red pixel outside the axes"
        );
        // A dense zig-zag inside the range: plotters' miter joins at its sharp turns reached
        // past the axes (the automask panel of a real run) until dense runs lost their joins.
        let zigzag: Vec<(f64, f64)> = (0..800)
            .map(|i| (f64::from(i), if i % 2 == 0 { 0.05 } else { 0.95 }))
            .collect();
        let mut p = panel(zigzag);
        p.y_range = Some((0.0, 1.0));
        let r = Figure::new(480, 320, 1, vec![p]).render().expect("renders");
        let outside = (0..r.width)
            .flat_map(|x| (0..r.height).map(move |y| (x, y)))
            .filter(|&(x, y)| is_red(r.pixel(x, y)))
            .filter(|&(_, y)| y < title_band - 2 || y >= 320 - X_AREA - MARGIN + 2)
            .count();
        assert_eq!(outside, 0, "red pixels beyond the axes");
        let runs = clip_polyline(
            &[
                (0.0, 0.5),
                (1.0, 2.0),
                (2.0, 0.5),
                (f64::NAN, 0.5),
                (3.0, 0.5),
            ],
            (0.0, 3.0),
            (0.0, 1.0),
        );
        assert_eq!(runs.len(), 2, "{runs:?}");
        assert!((runs[0][1].1 - 1.0).abs() < 1e-12 && (runs[1][0].1 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn svg_holds_the_text_and_panels_share_a_grid() {
        let mut bars = Panel::new("Selected k", "epoch", "share of samples (%)");
        bars.x_integer = true;
        bars.series.push(
            Series::line("k=1", vec![(0.0, 40.0), (1.0, 60.0)], PALETTE[1])
                .with_mark(Mark::Bars { width: 0.3 }),
        );
        let fig = Figure {
            title: "Run".into(),
            ..Figure::new(800, 300, 2, vec![panel(vec![(0.0, 1.0), (5.0, 2.0)]), bars])
        };
        let svg = fig.to_svg().expect("svg");
        for s in [
            "Run",
            "Loss",
            "step",
            "loss",
            "total",
            "Selected k",
            "epoch",
            "share of samples (%)",
            "k=1",
        ] {
            assert!(svg.contains(&format!(">\n{s}\n</text>")), "{s} missing");
        }
        let r = fig.render().expect("renders");
        // The bars panel is the right half: the bar colour appears only there.
        let orange = |p: [u8; 3]| p[0] > 220 && (110..170).contains(&p[1]) && p[2] < 90;
        let (left, right) = (0..r.width)
            .flat_map(|x| (0..r.height).map(move |y| (x, y)))
            .filter(|&(x, y)| orange(r.pixel(x, y)))
            .fold(
                (0, 0),
                |(l, rt), (x, _)| if x < 400 { (l + 1, rt) } else { (l, rt + 1) },
            );
        assert!(
            left == 0 && right > 500,
            "bar pixels left {left}, right {right}"
        );
    }

    #[test]
    fn ranges_skip_non_finite_points_include_bars_and_fixed_ranges() {
        let mut p = panel(vec![(1.0, 2.0), (f64::NAN, 9.0), (3.0, 5.0)]);
        assert_eq!(p.ranges(), Some(((1.0, 3.0), (2.0, 5.0))));
        p.y_from_zero = true;
        assert_eq!(p.ranges(), Some(((1.0, 3.0), (0.0, 5.0))));
        p.y_range = Some((0.0, 1.0));
        assert_eq!(p.ranges(), Some(((1.0, 3.0), (0.0, 1.0))));
        assert_eq!(panel(vec![]).ranges(), None);
        let mut b = panel(vec![(1.0, 2.0)]);
        b.series[0].mark = Mark::Bars { width: 0.5 };
        b.series[0].errors = vec![1.0];
        assert_eq!(b.ranges(), Some(((0.75, 1.25), (0.0, 3.0))));
        // Tick labels: plain decimals unless the values are tiny or huge.
        assert_eq!(tick_label(0.41995, decimals(0.0004, Y_TICKS)), "0.41995");
        assert_eq!(tick_label(-0.0, 2), "0");
        assert_eq!(tick_label(2.5e-5, 7), "2.50e-5");
        // One value gets an axis around it.
        let mut one = panel(vec![(0.0, 0.42), (0.0, 0.4201)]);
        one.x_integer = true;
        let ((x0, x1), (y0, y1)) = one.draw_ranges((400.0, 300.0));
        assert!(
            (x0, x1) == (-0.5, 0.5) && y0 < 0.4199 && y1 > 0.4201,
            "{x0} {x1} {y0} {y1}"
        );
        // An empty panel still draws (axes and a "no data" note).
        assert!(
            Figure::new(200, 150, 1, vec![panel(vec![])])
                .render()
                .is_ok()
        );
    }
}
