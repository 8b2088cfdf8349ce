//! PNG plots of runs and sweeps (plotters, bitmap backend, a system TrueType font).

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::files::output::write_whole;

/// Where the plot text font is looked for, first found wins.
pub const FONT_CANDIDATES: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Why a plot could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No usable font was found.
    #[error("no TrueType font for plot text (looked for {FONT_CANDIDATES:?}); install fonts-dejavu-core")]
    NoFont,
    /// Drawing or writing the PNG failed.
    #[error("plot {path}: {message}")]
    Draw {
        /// Output file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// One line of a plot: a label and its points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
}

/// One panel: a title, axis labels and its series.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Caption above the panel.
    pub title: String,
    /// x-axis description with unit, where it is not the one all panels of the plot share.
    pub x_label: Option<String>,
    /// y-axis description with unit.
    pub y_label: String,
    /// Lines.
    pub series: Vec<Series>,
}

fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = REGISTERED.get_or_init(|| {
        FONT_CANDIDATES.iter().any(|path| {
            std::fs::read(path).ok().is_some_and(|bytes| {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            })
        })
    });
    if *ok {
        Ok(())
    } else {
        Err(PlotError::NoFont)
    }
}

fn draw_err(path: &Path) -> impl Fn(String) -> PlotError + '_ {
    move |message| PlotError::Draw {
        path: path.display().to_string(),
        message,
    }
}

/// The series colours, in order (Tableau's ten, distinct from each other); past ten, a series
/// repeats a colour dashed.
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

/// Width of the legend column to the right of each panel's chart, off the data [px].
const LEGEND_WIDTH_PX: u32 = 220;

/// How a legend entry is drawn.
#[derive(Debug, Clone, Copy)]
enum Mark {
    /// A line of the colour (dashed for a repeated colour).
    Line { dashed: bool },
    /// A filled box of the colour (histogram bars).
    Bar,
}

/// Draws the legend `entries` (label, colour, mark) top-down in `area`, a column beside the
/// chart: it never covers the data. Labels too long for the column are shortened.
fn draw_legend(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    entries: &[(String, RGBColor, Mark)],
) -> Result<(), String> {
    let style = ("sans-serif", 14).into_font().color(&BLACK);
    let max_chars = 26;
    for (i, (label, color, mark)) in entries.iter().enumerate() {
        let y = 42 + 18 * i as i32;
        match mark {
            Mark::Line { dashed: false } => area
                .draw(&PathElement::new(
                    vec![(6, y), (30, y)],
                    color.stroke_width(3),
                ))
                .map_err(|e| e.to_string())?,
            Mark::Line { dashed: true } => {
                for x in [6, 16, 26] {
                    area.draw(&PathElement::new(
                        vec![(x, y), (x + 5, y)],
                        color.stroke_width(3),
                    ))
                    .map_err(|e| e.to_string())?;
                }
            }
            Mark::Bar => area
                .draw(&Rectangle::new([(6, y - 5), (30, y + 5)], color.filled()))
                .map_err(|e| e.to_string())?,
        }
        let text: String = if label.chars().count() > max_chars {
            label.chars().take(max_chars - 1).chain(['…']).collect()
        } else {
            label.clone()
        };
        area.draw(&Text::new(text, (36, y - 8), style.clone()))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// A panel's area split into the chart and the legend column to its right.
type ChartAndLegend<'a> = (
    DrawingArea<BitMapBackend<'a>, Shift>,
    DrawingArea<BitMapBackend<'a>, Shift>,
);

fn chart_and_legend<'a>(area: &DrawingArea<BitMapBackend<'a>, Shift>) -> ChartAndLegend<'a> {
    let width = area.dim_in_pixel().0;
    area.split_horizontally(width.saturating_sub(LEGEND_WIDTH_PX))
}

/// Largest magnitude a plot axis takes [in the axis' unit]. Far beyond any physical value of
/// these runs, and small enough that the axis' span and its tick spacing stay finite and
/// distinct from the ends in f64 (plotters' tick search does not end on an infinite or
/// zero-width range: `dyno --amplitude 1e308` hung there).
pub const MAX_PLOTTED_MAGNITUDE: f64 = 1e15;

/// The x and y ranges of a panel, from its finite points (on a log x axis, those with x > 0),
/// with 5 % headroom on y; a constant series gets a range around its value. An error if a
/// point lies beyond [`MAX_PLOTTED_MAGNITUDE`].
fn bounds(panel: &Panel, log_x: bool) -> Result<(Axis, Axis), String> {
    let mut x = Extent::default();
    let mut y = Extent::default();
    for &(px, py) in panel.series.iter().flat_map(|s| s.points.iter()) {
        if plottable(px, py, log_x) {
            x.take(px);
            y.take(py);
        }
    }
    let too_large = |e: &Extent| e.lo < -MAX_PLOTTED_MAGNITUDE || e.hi > MAX_PLOTTED_MAGNITUDE;
    if too_large(&x) || too_large(&y) {
        return Err(format!(
            "panel \"{}\": values beyond the plottable magnitude {MAX_PLOTTED_MAGNITUDE:e} \
             (x {:e} to {:e}, y {:e} to {:e})",
            panel.title, x.lo, x.hi, y.lo, y.hi
        ));
    }
    Ok((x.axis(0.0, log_x), y.axis(0.05, false)))
}

/// Whether a point can be drawn: finite, and x > 0 on a log axis.
fn plottable(x: f64, y: f64, log_x: bool) -> bool {
    x.is_finite() && y.is_finite() && (!log_x || x > 0.0)
}

/// An axis range, `lo < hi`, both finite.
type Axis = (f64, f64);

/// The smallest and largest of some values (empty: `lo > hi`).
#[derive(Debug, Clone, Copy)]
struct Extent {
    lo: f64,
    hi: f64,
}

impl Default for Extent {
    fn default() -> Self {
        Self {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }
}

impl Extent {
    fn take(&mut self, v: f64) {
        self.lo = self.lo.min(v);
        self.hi = self.hi.max(v);
    }

    /// The range to draw, `headroom` of the span added on each side; an empty extent gives
    /// 0..1 (1..10 on a log axis), a single value a range around it wide enough to be
    /// distinct from it in f64.
    fn axis(self, headroom: f64, log: bool) -> Axis {
        if self.lo > self.hi {
            return if log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        let span = self.hi - self.lo;
        let min_half_width = (self.lo.abs().max(self.hi.abs()) * 1e-6).max(1e-12);
        if log {
            if span > 0.0 {
                return (self.lo, self.hi);
            }
            return (self.lo / 2.0, self.hi * 2.0);
        }
        let pad = (span * headroom).max(if span > 0.0 { 0.0 } else { min_half_width });
        (self.lo - pad, self.hi + pad)
    }
}

fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &Panel,
    x_label: &str,
    log_x: bool,
) -> Result<(), String> {
    let ((x0, x1), (y0, y1)) = bounds(panel, log_x)?;
    let x_label = panel.x_label.as_deref().unwrap_or(x_label);
    let (chart_area, legend_area) = chart_and_legend(area);
    let style = |i: usize| {
        let color = COLORS[i % COLORS.len()];
        (color, i >= COLORS.len())
    };
    let mut builder = ChartBuilder::on(&chart_area);
    builder
        .caption(&panel.title, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(70);
    macro_rules! finish {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(panel.y_label.as_str())
                .draw()
                .map_err(|e| e.to_string())?;
            for (i, series) in panel.series.iter().enumerate() {
                let (color, dashed) = style(i);
                let points = series
                    .points
                    .iter()
                    .copied()
                    .filter(|&(x, y)| plottable(x, y, log_x));
                if dashed {
                    chart
                        .draw_series(DashedLineSeries::new(points, 8, 5, color.stroke_width(2)))
                        .map_err(|e| e.to_string())?;
                } else {
                    chart
                        .draw_series(LineSeries::new(points, color.stroke_width(2)))
                        .map_err(|e| e.to_string())?;
                }
            }
        }};
    }
    if log_x {
        finish!(builder
            .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
            .map_err(|e| e.to_string())?);
    } else {
        finish!(builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?);
    }
    let entries: Vec<(String, RGBColor, Mark)> = panel
        .series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (color, dashed) = style(i);
            (s.label.clone(), color, Mark::Line { dashed })
        })
        .collect();
    draw_legend(&legend_area, &entries)
}

/// Draws panels stacked vertically into a PNG at `path`.
pub fn draw_panels(
    path: &Path,
    panels: &[Panel],
    x_label: &str,
    log_x: bool,
) -> Result<(), PlotError> {
    draw_stacked(path, panels, |area, panel| {
        draw_panel(area, panel, x_label, log_x)
    })
}

/// Draws one panel per item, stacked vertically (300 px each, the legend in a column to the
/// right of each chart), into a PNG at `path`.
fn draw_stacked<T>(
    path: &Path,
    panels: &[T],
    draw: impl Fn(&DrawingArea<BitMapBackend<'_>, Shift>, &T) -> Result<(), String>,
) -> Result<(), PlotError> {
    ensure_font()?;
    let (width, height) = (1000 + LEGEND_WIDTH_PX, 300 * panels.len().max(1) as u32);
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| draw_err(path)(e.to_string()))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (area, panel) in areas.iter().zip(panels) {
            draw(area, panel).map_err(draw_err(path))?;
        }
        root.present().map_err(|e| draw_err(path)(e.to_string()))?;
    }
    let png = encode_png(&rgb, width, height).map_err(|e| draw_err(path)(e.to_string()))?;
    write_whole(path, &png).map_err(|e| draw_err(path)(e.message))
}

/// An RGB image (8 bits a channel, rows top to bottom) as PNG bytes.
fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(bytes)
}

/// One histogram panel: counts per bin, drawn on a logarithmic count axis (as cyclictest's
/// histograms are read), with an optional vertical marker (e.g. the late threshold).
#[derive(Debug, Clone)]
pub struct HistogramPanel {
    /// Caption above the panel.
    pub title: String,
    /// x-axis description with unit.
    pub x_label: String,
    /// Non-empty bins: (lower edge, count).
    pub bins: Vec<(u32, u64)>,
    /// Legend of the bars (what is counted).
    pub counted: String,
    /// A vertical marker and its legend text.
    pub marker: Option<(u32, String)>,
    /// Where the x axis ends, if before the last bin: bins from here on are not drawn (the
    /// caller says in the title how many it left out).
    pub clip_at: Option<u32>,
}

fn draw_histogram_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &HistogramPanel,
) -> Result<(), String> {
    let (area, legend_area) = chart_and_legend(area);
    let shown: Vec<(u32, u64)> = panel
        .bins
        .iter()
        .copied()
        .filter(|(x, _)| panel.clip_at.is_none_or(|clip| *x < clip))
        .collect();
    let last_bin = shown.last().map_or(1, |(x, _)| *x + 1);
    let x_max = panel
        .marker
        .as_ref()
        .map_or(last_bin, |(x, _)| last_bin.max(*x + 1));
    let x_max = panel.clip_at.map_or(x_max, |clip| x_max.max(clip));
    let y_max = shown.iter().map(|(_, n)| *n).max().unwrap_or(1).max(1) as f64 * 2.0;
    let mut chart = ChartBuilder::on(&area)
        .caption(&panel.title, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..f64::from(x_max) * 1.05, (0.5..y_max).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc("count")
        .draw()
        .map_err(|e| e.to_string())?;
    let color = COLORS[0];
    chart
        .draw_series(shown.iter().map(|&(x, n)| {
            let x = f64::from(x);
            Rectangle::new([(x, 0.5), (x + 1.0, n as f64)], color.filled())
        }))
        .map_err(|e| e.to_string())?;
    let mut entries = vec![(panel.counted.clone(), color, Mark::Bar)];
    if let Some((at, label)) = &panel.marker {
        let red = COLORS[1];
        let at = f64::from(*at);
        chart
            .draw_series(LineSeries::new(
                [(at, 0.5), (at, y_max)],
                red.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?;
        entries.push((label.clone(), red, Mark::Line { dashed: false }));
    }
    draw_legend(&legend_area, &entries)
}

/// Draws histogram panels stacked vertically into a PNG at `path`.
pub fn draw_histograms(path: &Path, panels: &[HistogramPanel]) -> Result<(), PlotError> {
    draw_stacked(path, panels, draw_histogram_panel)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel(points: Vec<(f64, f64)>) -> Panel {
        Panel {
            title: "t".into(),
            x_label: None,
            y_label: "y".into(),
            series: vec![Series {
                label: "s".into(),
                points,
            }],
        }
    }

    fn distinct_and_finite((lo, hi): Axis) -> bool {
        lo.is_finite() && hi.is_finite() && lo < hi && (hi - lo).is_finite()
    }

    #[test]
    fn ranges_are_finite_and_non_empty_for_any_finite_plottable_series() {
        let cases = [
            vec![],
            vec![(0.0, 0.0)],
            vec![(0.0, 1e15), (1.0, 1e15)],
            vec![(0.0, -1e15), (1.0, 1e15)],
            vec![(0.0, 3.0), (1.0, 3.0)],
            vec![(0.0, f64::NAN), (1.0, f64::INFINITY), (2.0, 1.0)],
            vec![(5.0, 1e-300), (5.0, 2e-300)],
        ];
        for points in cases {
            for log_x in [false, true] {
                let (x, y) = bounds(&panel(points.clone()), log_x).unwrap();
                assert!(
                    distinct_and_finite(x) && distinct_and_finite(y),
                    "{points:?}: {x:?} {y:?}"
                );
                if log_x {
                    assert!(x.0 > 0.0, "{points:?}: {x:?}");
                }
            }
        }
    }

    #[test]
    fn values_beyond_the_plottable_magnitude_are_an_error_not_a_range() {
        for points in [
            vec![(0.0, 1e308), (1.0, -1e308)],
            vec![(0.0, f64::MAX)],
            vec![(1e300, 0.0)],
        ] {
            let e = bounds(&panel(points.clone()), false).unwrap_err();
            assert!(
                e.contains("beyond the plottable magnitude"),
                "{points:?}: {e}"
            );
        }
    }

    /// Drawing returns, with an error for values too large to plot (it hung on 1e308).
    #[test]
    fn drawing_extreme_series_returns() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let extreme = [
            vec![(0.0, 1e308), (1.0, -1e308)],
            vec![(0.0, f64::INFINITY), (1.0, f64::NAN)],
            vec![(0.0, 7.0), (1.0, 7.0)],
        ];
        for points in extreme {
            let result = draw_panels(&path, &[panel(points.clone())], "x", false);
            match result {
                Err(PlotError::NoFont) => return, // nothing to draw with on this machine
                Err(PlotError::Draw { message, .. }) => {
                    assert!(message.contains("plottable"), "{points:?}: {message}");
                }
                Ok(()) => assert!(points
                    .iter()
                    .all(|&(_, y)| !y.is_finite() || y.abs() < 1e15)),
            }
        }
    }
}
