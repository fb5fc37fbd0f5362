//! Small SVG line charts for the CLI's reports (`shaper sensitivity`, `shaper simulate`, `ident fit`),
//! and bar charts with intervals (`study summary`).
//!
//! Every plot the tools write has the same parts: a title, labelled axes with units, a few named
//! series with a legend, sometimes a shaded vertical band (a tolerance band, a fitted interval) and a
//! horizontal reference line (a tolerance, a target). [`LineChart`] collects those and renders them
//! with `plotters`' SVG backend, so each tool describes *what* to plot and none repeats the drawing.
//!
//! ```ignore
//! // (A binary's doc examples are not compiled; the unit tests below make the same calls.)
//! let xs: Vec<(f64, f64)> = (0..100).map(|i| (i as f64 * 0.01, (i as f64 * 0.1).sin())).collect();
//! LineChart::new("Response", "time (s)", "angle (rad)")
//!     .series("measured", xs)
//!     .band(0.2, 0.4, "fit window")
//!     .hline(0.0, "rest")
//!     .write_svg("response.svg")?;
//! ```

use std::ops::Range;
use std::path::Path;

use plotters::prelude::*;

/// Why a chart could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// There is nothing to plot: no series, or only empty ones.
    #[error("chart `{0}` has no data points to plot")]
    Empty(String),
    /// A point, band edge, reference line or axis range is NaN or infinite.
    #[error("chart `{chart}`: {what} is not finite (every coordinate must be a finite number)")]
    NonFinite {
        /// The chart's title.
        chart: String,
        /// Which element held the bad value.
        what: String,
    },
    /// plotters failed to lay out or draw the chart.
    #[error("drawing chart `{chart}`: {message}")]
    Draw {
        /// The chart's title.
        chart: String,
        /// plotters' own message.
        message: String,
    },
    /// The SVG could not be written to its file.
    #[error("writing {path}: {source}")]
    Io {
        /// The file that could not be written.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// One named line of a chart.
#[derive(Debug, Clone)]
struct Series {
    name: String,
    points: Vec<(f64, f64)>,
}

/// A shaded vertical band `x0..x1` with its legend label.
#[derive(Debug, Clone)]
struct Band {
    x0: f64,
    x1: f64,
    label: String,
}

/// A horizontal reference line at `y` with its legend label.
#[derive(Debug, Clone)]
struct HLine {
    y: f64,
    label: String,
}

/// A line chart: build it with the chained methods, then [`LineChart::write_svg`] or
/// [`LineChart::to_svg_string`].
///
/// Axis ranges default to the extent of the data (series, bands and reference lines) with a 5 %
/// margin on y (over the points within the x range); zoom in on x with [`LineChart::x_range`].
#[derive(Debug, Clone)]
pub struct LineChart {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    bands: Vec<Band>,
    hlines: Vec<HLine>,
    x_range: Option<Range<f64>>,
}

/// Image size in pixels: wide enough for a legend beside a frequency or time axis.
const SIZE: (u32, u32) = (900, 560);

/// Colours of the series, in order (repeated when a chart has more series).
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

impl LineChart {
    /// A chart with a title and axis labels; put the unit in the label, e.g. `"frequency (rad/s)"`.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        LineChart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            bands: Vec::new(),
            hlines: Vec::new(),
            x_range: None,
        }
    }

    /// Add a named line through `points` (x, y), drawn in the order given.
    pub fn series(
        mut self,
        name: impl Into<String>,
        points: impl IntoIterator<Item = (f64, f64)>,
    ) -> Self {
        self.series.push(Series {
            name: name.into(),
            points: points.into_iter().collect(),
        });
        self
    }

    /// Shade the vertical band between `x0` and `x1` (either order), e.g. a 5 % tolerance band.
    pub fn band(mut self, x0: f64, x1: f64, label: impl Into<String>) -> Self {
        self.bands.push(Band {
            x0: x0.min(x1),
            x1: x0.max(x1),
            label: label.into(),
        });
        self
    }

    /// Draw a dashed horizontal reference line at `y`, e.g. a tolerance or a target.
    pub fn hline(mut self, y: f64, label: impl Into<String>) -> Self {
        self.hlines.push(HLine {
            y,
            label: label.into(),
        });
        self
    }

    /// Fix the x axis to `range` instead of the data's extent.
    pub fn x_range(mut self, range: Range<f64>) -> Self {
        self.x_range = Some(range);
        self
    }

    /// Render and write the chart as an SVG file at `path`.
    pub fn write_svg(&self, path: impl AsRef<Path>) -> Result<(), PlotError> {
        write_file(path.as_ref(), &self.to_svg_string()?)
    }

    /// Render the chart to an SVG document in memory.
    pub fn to_svg_string(&self) -> Result<String, PlotError> {
        self.validate()?;
        let (xr, yr) = self.ranges();
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
            self.draw(&root, xr, yr)
                .map_err(|message| PlotError::Draw {
                    chart: self.title.clone(),
                    message,
                })?;
        }
        Ok(svg)
    }

    fn validate(&self) -> Result<(), PlotError> {
        if self.series.iter().all(|s| s.points.is_empty()) {
            return Err(PlotError::Empty(self.title.clone()));
        }
        let bad = |what: String| PlotError::NonFinite {
            chart: self.title.clone(),
            what,
        };
        for s in &self.series {
            if let Some((i, p)) = s
                .points
                .iter()
                .enumerate()
                .find(|(_, p)| !(p.0.is_finite() && p.1.is_finite()))
            {
                return Err(bad(format!(
                    "point {i} ({}, {}) of series `{}`",
                    p.0, p.1, s.name
                )));
            }
        }
        if let Some(b) = self
            .bands
            .iter()
            .find(|b| !(b.x0.is_finite() && b.x1.is_finite()))
        {
            return Err(bad(format!("band `{}` ({} .. {})", b.label, b.x0, b.x1)));
        }
        if let Some(h) = self.hlines.iter().find(|h| !h.y.is_finite()) {
            return Err(bad(format!("reference line `{}` at {}", h.label, h.y)));
        }
        if let Some(r) = &self.x_range {
            if !(r.start.is_finite() && r.end.is_finite() && r.start < r.end) {
                return Err(bad(format!(
                    "x range {} .. {} (must be finite and increasing)",
                    r.start, r.end
                )));
            }
        }
        Ok(())
    }

    /// The axis ranges: the caller's x range or the data's extent, and the extent on y of what is
    /// shown (never empty).
    fn ranges(&self) -> (Range<f64>, Range<f64>) {
        let pts = || self.series.iter().flat_map(|s| s.points.iter());
        let x = self.x_range.clone().unwrap_or_else(|| {
            let xs = pts()
                .map(|p| p.0)
                .chain(self.bands.iter().flat_map(|b| [b.x0, b.x1]));
            non_empty(extent(xs), 0.0)
        });
        let in_x = |p: &&(f64, f64)| p.0 >= x.start && p.0 <= x.end;
        let ys = pts()
            .filter(in_x)
            .map(|p| p.1)
            .chain(self.hlines.iter().map(|h| h.y));
        let y = non_empty(extent(ys), 0.05);
        (x, y)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        xr: Range<f64>,
        yr: Range<f64>,
    ) -> Result<(), String> {
        let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(xr, yr.clone())
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;

        let band_color = RGBColor(255, 200, 60);
        for b in &self.bands {
            let (lo, hi) = (yr.start, yr.end);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(b.x0, lo), (b.x1, hi)],
                    band_color.mix(0.25).filled(),
                )))
                .map_err(e)?
                .label(&b.label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], band_color.mix(0.4).filled())
                });
        }
        for (i, s) in self.series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))
                .map_err(e)?
                .label(&s.name)
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        let (x0, x1) = (chart.x_range().start, chart.x_range().end);
        for h in &self.hlines {
            let style = BLACK.mix(0.6).stroke_width(1);
            chart
                .draw_series(DashedLineSeries::new([(x0, h.y), (x1, h.y)], 6, 4, style))
                .map_err(e)?
                .label(&h.label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()
            .map_err(e)?;
        root.present().map_err(e)
    }
}

/// Write a rendered chart to its file.
fn write_file(path: &Path, svg: &str) -> Result<(), PlotError> {
    std::fs::write(path, svg).map_err(|source| PlotError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// One bar of a [`BarChart`]: a named value with an interval.
#[derive(Debug, Clone)]
struct Bar {
    name: String,
    value: f64,
    lo: f64,
    hi: f64,
}

/// A bar chart of named values with their intervals (error bars), such as the seed paper's
/// comfort per condition; build it with the chained methods, then [`BarChart::write_svg`] or
/// [`BarChart::to_svg_string`]. The y axis starts at 0 unless a value or interval lies below.
#[derive(Debug, Clone)]
pub struct BarChart {
    title: String,
    y_label: String,
    bars: Vec<Bar>,
    y_range: Option<Range<f64>>,
}

impl BarChart {
    /// A chart with a title and a y label (with its unit).
    pub fn new(title: impl Into<String>, y_label: impl Into<String>) -> Self {
        BarChart {
            title: title.into(),
            y_label: y_label.into(),
            bars: Vec::new(),
            y_range: None,
        }
    }

    /// Add a bar `value` named `name`, with its interval `lo..hi` (NaN ends: no error bar).
    pub fn bar(mut self, name: impl Into<String>, value: f64, lo: f64, hi: f64) -> Self {
        self.bars.push(Bar {
            name: name.into(),
            value,
            lo,
            hi,
        });
        self
    }

    /// Fix the y axis to `range` (e.g. 0..1 for shares).
    pub fn y_range(mut self, range: Range<f64>) -> Self {
        self.y_range = Some(range);
        self
    }

    /// Render and write the chart as an SVG file at `path`.
    pub fn write_svg(&self, path: impl AsRef<Path>) -> Result<(), PlotError> {
        write_file(path.as_ref(), &self.to_svg_string()?)
    }

    /// Render the chart to an SVG document in memory.
    pub fn to_svg_string(&self) -> Result<String, PlotError> {
        if self.bars.is_empty() {
            return Err(PlotError::Empty(self.title.clone()));
        }
        if let Some(b) = self.bars.iter().find(|b| !b.value.is_finite()) {
            return Err(PlotError::NonFinite {
                chart: self.title.clone(),
                what: format!("bar `{}` ({})", b.name, b.value),
            });
        }
        let y = self.y_range.clone().unwrap_or_else(|| {
            let ys = self
                .bars
                .iter()
                .flat_map(|b| [b.value, b.lo, b.hi])
                .filter(|v| v.is_finite())
                .chain([0.0]);
            non_empty(extent(ys), 0.05)
        });
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
            self.draw(&root, y).map_err(|message| PlotError::Draw {
                chart: self.title.clone(),
                message,
            })?;
        }
        Ok(svg)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        y: Range<f64>,
    ) -> Result<(), String> {
        let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
        root.fill(&WHITE).map_err(e)?;
        let n = self.bars.len();
        let names: Vec<String> = self.bars.iter().map(|b| b.name.clone()).collect();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, y.clone())
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    names.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc(&self.y_label)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        let base = 0.0_f64.clamp(y.start, y.end);
        for (i, b) in self.bars.iter().enumerate() {
            let x = i as f64;
            let color = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.3, base), (x + 0.3, b.value)],
                    color.mix(0.7).filled(),
                )))
                .map_err(e)?;
            if b.lo.is_finite() && b.hi.is_finite() {
                let style = BLACK.stroke_width(2);
                let lines = [
                    vec![(x, b.lo), (x, b.hi)],
                    vec![(x - 0.08, b.lo), (x + 0.08, b.lo)],
                    vec![(x - 0.08, b.hi), (x + 0.08, b.hi)],
                ];
                chart
                    .draw_series(lines.into_iter().map(|l| PathElement::new(l, style)))
                    .map_err(e)?;
            }
        }
        root.present().map_err(e)
    }
}

/// Smallest and largest finite value, or `None` when there is none.
fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// A range from an extent, widened by `margin` (a fraction of its span) and never zero-width.
fn non_empty(ext: Option<(f64, f64)>, margin: f64) -> Range<f64> {
    let (lo, hi) = ext.unwrap_or((0.0, 1.0));
    let span = hi - lo;
    if span <= f64::EPSILON * (lo.abs() + hi.abs()).max(1.0) {
        let pad = (lo.abs() * 0.05).max(0.5);
        return (lo - pad)..(hi + pad);
    }
    (lo - margin * span)..(hi + margin * span)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine() -> Vec<(f64, f64)> {
        (0..=100)
            .map(|i| (i as f64 * 0.01, (i as f64 * 0.2).sin()))
            .collect()
    }

    #[test]
    fn svg_has_title_labels_legend_band_and_line() {
        let svg = LineChart::new("Residual vibration", "frequency (rad/s)", "V (%)")
            .series("ZVD", sine())
            .series("EI", sine().into_iter().map(|(x, y)| (x, 0.5 * y)))
            .band(0.3, 0.6, "5 % band")
            .hline(0.05, "tolerance")
            .to_svg_string()
            .unwrap();
        for text in [
            "Residual vibration",
            "frequency (rad/s)",
            "V (%)",
            "ZVD",
            "EI",
            "5 % band",
            "tolerance",
        ] {
            assert!(svg.contains(text), "missing {text:?}");
        }
        assert!(svg.starts_with("<svg"));
        assert!(
            svg.matches("<polyline").count() >= 2,
            "two series lines expected"
        );
    }

    #[test]
    fn writes_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.svg");
        LineChart::new("t", "x (s)", "y (rad)")
            .series("a", sine())
            .write_svg(&path)
            .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("</svg>"));
    }

    #[test]
    fn rejects_empty_and_non_finite() {
        let empty = LineChart::new("e", "x", "y")
            .series("a", Vec::new())
            .to_svg_string();
        assert!(matches!(empty, Err(PlotError::Empty(_))));
        let nan = LineChart::new("n", "x", "y")
            .series("a", [(0.0, 1.0), (1.0, f64::NAN)])
            .to_svg_string();
        let msg = nan.unwrap_err().to_string();
        assert!(msg.contains("point 1") && msg.contains("`a`"), "{msg}");
        let band = LineChart::new("b", "x", "y")
            .series("a", sine())
            .band(0.0, f64::INFINITY, "w")
            .to_svg_string();
        assert!(matches!(band, Err(PlotError::NonFinite { .. })));
        let range = LineChart::new("r", "x", "y")
            .series("a", sine())
            .x_range(1.0..0.0)
            .to_svg_string();
        assert!(matches!(range, Err(PlotError::NonFinite { .. })));
    }

    #[test]
    fn io_error_names_the_path() {
        let err = LineChart::new("t", "x", "y")
            .series("a", sine())
            .write_svg("/nonexistent-dir/deeper/p.svg")
            .unwrap_err();
        assert!(err.to_string().contains("/nonexistent-dir/deeper/p.svg"));
    }

    #[test]
    fn bar_charts_name_each_bar_and_draw_its_interval() {
        let svg = BarChart::new("Comfort", "comfort (mean rating)")
            .bar("stationary", 4.2, 3.9, 4.5)
            .bar("unshaped", 3.1, 2.5, 3.7)
            .bar("shaped", 3.8, f64::NAN, f64::NAN)
            .to_svg_string()
            .unwrap();
        for text in [
            "Comfort",
            "comfort (mean rating)",
            "stationary",
            "unshaped",
            "shaped",
        ] {
            assert!(svg.contains(text), "missing {text:?}");
        }
        // Three bars; two intervals of three strokes each (the bar without one has none).
        assert_eq!(svg.matches("<rect").count() - 1, 3, "{svg}");
        // The error bars' strokes are 2 px wide; the axes' 1 px.
        let strokes = svg
            .split("<polyline")
            .skip(1)
            .filter(|el| {
                el.split("/>")
                    .next()
                    .unwrap()
                    .contains("stroke-width=\"2\"")
            })
            .count();
        assert_eq!(strokes, 6, "{svg}");
        let nan = BarChart::new("n", "y")
            .bar("a", f64::NAN, 0.0, 1.0)
            .to_svg_string();
        assert!(matches!(nan, Err(PlotError::NonFinite { .. })));
        assert!(matches!(
            BarChart::new("e", "y").to_svg_string(),
            Err(PlotError::Empty(_))
        ));
    }

    #[test]
    fn flat_data_gets_a_nonzero_range() {
        let flat = LineChart::new("flat", "x", "y").series("c", [(0.0, 2.0), (1.0, 2.0)]);
        let (x, y) = flat.ranges();
        assert_eq!(x, 0.0..1.0);
        assert!(y.start < 2.0 && y.end > 2.0, "{y:?}");
        assert!(flat.to_svg_string().is_ok());
        let single = LineChart::new("one", "x", "y").series("p", [(3.0, 3.0)]);
        let (x, y) = single.ranges();
        assert!(x.start < 3.0 && x.end > 3.0, "{x:?}");
        assert!(y.start < 3.0 && y.end > 3.0, "{y:?}");
        assert!(single.to_svg_string().is_ok());
    }
}
