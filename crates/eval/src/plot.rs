//! A minimal line-plot rasteriser for report figures (loss curves, pose error against frame
//! separation). It returns plain RGB pixels so this crate needs no image library; callers encode
//! them (PNG via `image`). No text is drawn: reports print the axis ranges beside the figure.

/// One polyline with optional point markers.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// `(x, y)` in data units, drawn in order; non-finite points break the line.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: [u8; 3],
    /// Half-size in pixels of a square marker at each point (0 = none).
    pub marker: u32,
}

/// A figure: series on shared axes, plus vertical guide lines (e.g. epoch boundaries).
#[derive(Debug, Clone, PartialEq)]
pub struct Plot {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The series.
    pub series: Vec<Series>,
    /// x positions of light grey vertical lines.
    pub vlines: Vec<f64>,
    /// Start the y axis at 0 instead of the smallest value.
    pub y_from_zero: bool,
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
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = (y as usize * self.width as usize + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// The colour at `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Margin around the plotting area, in pixels.
const MARGIN: f64 = 24.0;
const AXIS: [u8; 3] = [90, 90, 90];
const GUIDE: [u8; 3] = [210, 210, 210];

impl Plot {
    /// `((x_min, x_max), (y_min, y_max))` over every finite point; `None` without points.
    pub fn ranges(&self) -> Option<((f64, f64), (f64, f64))> {
        let pts = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite());
        let mut r: Option<((f64, f64), (f64, f64))> = None;
        for &(x, y) in pts {
            r = Some(match r {
                None => ((x, x), (y, y)),
                Some(((x0, x1), (y0, y1))) => ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))),
            });
        }
        r.map(|(xr, (y0, y1))| (xr, (if self.y_from_zero { y0.min(0.0) } else { y0 }, y1)))
    }

    /// Draws the figure: white background, axes, guides, then each series.
    pub fn render(&self) -> Raster {
        let (w, h) = (self.width.max(2), self.height.max(2));
        let mut r = Raster {
            width: w,
            height: h,
            rgb: vec![255; w as usize * h as usize * 3],
        };
        let Some(((x0, x1), (y0, y1))) = self.ranges() else {
            return r;
        };
        let (xs, ys) = ((x1 - x0).max(1e-12), (y1 - y0).max(1e-12));
        let (pw, ph) = (f64::from(w) - 2.0 * MARGIN, f64::from(h) - 2.0 * MARGIN);
        let to_px = |x: f64, y: f64| {
            (
                MARGIN + (x - x0) / xs * pw,
                f64::from(h) - MARGIN - (y - y0) / ys * ph,
            )
        };
        let line = |r: &mut Raster, (ax, ay): (f64, f64), (bx, by): (f64, f64), c| {
            let n = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).max(1);
            for i in 0..=n {
                let t = i as f64 / n as f64;
                r.put(
                    (ax + t * (bx - ax)).round() as i64,
                    (ay + t * (by - ay)).round() as i64,
                    c,
                );
            }
        };
        for &v in &self.vlines {
            let (x, _) = to_px(v, y0);
            line(&mut r, (x, MARGIN), (x, f64::from(h) - MARGIN), GUIDE);
        }
        let (bl, br, tl) = (to_px(x0, y0), to_px(x1, y0), to_px(x0, y1));
        line(&mut r, bl, br, AXIS);
        line(&mut r, bl, tl, AXIS);
        for s in &self.series {
            for pair in s.points.windows(2) {
                let ok = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
                if ok(&pair[0]) && ok(&pair[1]) {
                    line(
                        &mut r,
                        to_px(pair[0].0, pair[0].1),
                        to_px(pair[1].0, pair[1].1),
                        s.color,
                    );
                }
            }
            if s.marker > 0 {
                let m = i64::from(s.marker);
                for &(x, y) in s
                    .points
                    .iter()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                {
                    let (px, py) = to_px(x, y);
                    for dy in -m..=m {
                        for dx in -m..=m {
                            r.put(px.round() as i64 + dx, py.round() as i64 + dy, s.color);
                        }
                    }
                }
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plot(points: Vec<(f64, f64)>) -> Plot {
        Plot {
            width: 100,
            height: 60,
            series: vec![Series {
                points,
                color: [255, 0, 0],
                marker: 0,
            }],
            vlines: vec![],
            y_from_zero: false,
        }
    }

    #[test]
    fn line_runs_corner_to_corner_of_the_plot_area() {
        let r = plot(vec![(0.0, 0.0), (1.0, 1.0)]).render();
        assert_eq!((r.width, r.height, r.rgb.len()), (100, 60, 100 * 60 * 3));
        // Bottom-left (24, 36) and top-right (76, 24) of the plotting area are red.
        assert_eq!(r.pixel(24, 36), [255, 0, 0]);
        assert_eq!(r.pixel(76, 24), [255, 0, 0]);
        // The margin stays white.
        assert_eq!(r.pixel(5, 5), [255, 255, 255]);
    }

    #[test]
    fn ranges_skip_non_finite_points_and_can_start_at_zero() {
        let mut p = plot(vec![(1.0, 2.0), (f64::NAN, 9.0), (3.0, 5.0)]);
        assert_eq!(p.ranges(), Some(((1.0, 3.0), (2.0, 5.0))));
        p.y_from_zero = true;
        assert_eq!(p.ranges(), Some(((1.0, 3.0), (0.0, 5.0))));
        assert_eq!(plot(vec![]).ranges(), None);
    }
}
