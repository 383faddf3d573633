//! PNG plots of gauge series, validation comparisons and error-versus-cost figures.
//!
//! A [`Figure`] is a title, two axis labels and a list of [`Series`], each drawn as a line
//! or as markers in its own colour, with a legend of the labelled series. [`write_png`]
//! renders it with the plotters bitmap backend at [`WIDTH_PX`] × [`HEIGHT_PX`].
//!
//! - Axis ranges come from the data: the finite values (positive ones on a log axis) plus a
//!   margin of 5 % of the span; a degenerate axis (no values, one value) gets a span
//!   around what there is. Log axes are widened to whole decades so that they carry ticks.
//! - Points that cannot be drawn (NaN, ±∞, non-positive on a log axis) are left out; a
//!   line breaks at them.
//! - Text uses the Ubuntu Light font embedded by `epaint_default_fonts`, registered with
//!   plotters once per process, so no system font is needed.
//! - The file is written atomically: rendered to `NAME.tmp.png` beside the target and then
//!   renamed over it, so a reader never sees a half-written plot.

use std::fs;
use std::io;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use thiserror::Error;

/// Width of the rendered image in pixels.
pub const WIDTH_PX: u32 = 1024;
/// Height of the rendered image in pixels.
pub const HEIGHT_PX: u32 = 640;

/// The family name under which the embedded font is registered with plotters.
const FONT_FAMILY: &str = "sans-serif";
const TITLE_FONT_PX: u32 = 28;
const AXIS_DESC_FONT_PX: u32 = 22;
const LABEL_FONT_PX: u32 = 18;
const LINE_WIDTH_PX: u32 = 2;
const MARKER_RADIUS_PX: u32 = 4;
/// Fraction of the data span added on each side of a linear axis.
const AXIS_MARGIN: f64 = 0.05;

/// Colours of successive series (the Tableau 10 palette); they repeat after ten series.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesStyle {
    /// Points joined by straight segments, as for a simulated gauge.
    Line,
    /// A filled circle per point, as for measured data.
    Markers,
}

/// One named set of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text; a series with an empty label is drawn but not listed.
    pub label: String,
    /// The points, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Line or markers.
    pub style: SeriesStyle,
}

impl Series {
    /// A series drawn as a line.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, style: SeriesStyle::Line }
    }

    /// A series drawn as markers.
    pub fn markers(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, style: SeriesStyle::Markers }
    }
}

/// A single chart: title, axis labels, series and the scale of each axis.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Figure {
    /// Caption above the chart.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// The series, drawn in order, each in the next palette colour.
    pub series: Vec<Series>,
    /// Logarithmic horizontal axis.
    pub log_x: bool,
    /// Logarithmic vertical axis.
    pub log_y: bool,
}

impl Figure {
    /// An empty figure with linear axes.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self { title: title.into(), x_label: x_label.into(), y_label: y_label.into(), ..Self::default() }
    }

    /// The figure with `series` appended.
    #[must_use]
    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// The figure with both axes logarithmic.
    #[must_use]
    pub fn log_log(mut self) -> Self {
        self.log_x = true;
        self.log_y = true;
        self
    }
}

/// Why a plot could not be written.
#[derive(Debug, Error)]
pub enum PlotError {
    /// The target path does not end in a file name.
    #[error("cannot plot to {}: the path has no file name", path.display())]
    InvalidPath {
        /// The target.
        path: PathBuf,
    },
    /// plotters rejected the embedded font.
    #[error("the embedded plot font could not be loaded")]
    Font,
    /// Drawing or encoding the image failed (for example, the directory does not exist).
    #[error("cannot render {}: {message}", path.display())]
    Render {
        /// The target.
        path: PathBuf,
        /// What plotters reported.
        message: String,
    },
    /// The rendered temporary file could not be moved over the target.
    #[error("cannot move the rendered plot to {}: {source}", path.display())]
    Io {
        /// The target.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
}

/// Renders `fig` as a PNG image to `path`, replacing the file atomically. The directory
/// must exist.
pub fn write_png(path: &Path, fig: &Figure) -> Result<(), PlotError> {
    write_panels(path, std::slice::from_ref(fig))
}

/// Renders `panels` one above the other (each [`WIDTH_PX`] × [`HEIGHT_PX`]) as one PNG
/// image at `path`, replacing the file atomically.
pub fn write_panels(path: &Path, panels: &[Figure]) -> Result<(), PlotError> {
    register_embedded_font()?;
    let temporary = temporary_path(path)?;
    if let Err(message) = render(&temporary, panels) {
        // The backend saves whatever it holds when dropped; remove that partial file.
        let _ = fs::remove_file(&temporary);
        return Err(PlotError::Render { path: path.to_owned(), message });
    }
    fs::rename(&temporary, path).map_err(|source| {
        let _ = fs::remove_file(&temporary);
        PlotError::Io { path: path.to_owned(), source }
    })
}

/// Values on a regular plan grid, drawn as a colour map by [`write_heat_map`].
#[derive(Debug, Clone, PartialEq)]
pub struct HeatMap {
    pub title: String,
    /// South-west corner of the grid [m].
    pub origin: (f64, f64),
    /// Edge of a cell [m].
    pub cell: f64,
    /// Cells along x and y.
    pub dims: (usize, usize),
    /// `dims.0 × dims.1` values, x fastest, the southmost row first.
    pub values: Vec<f64>,
}

/// Stops of the colour scale (viridis at 0, ¼, ½, ¾, 1).
const HEAT: [RGBColor; 5] =
    [RGBColor(68, 1, 84), RGBColor(59, 82, 139), RGBColor(33, 145, 140), RGBColor(94, 201, 98), RGBColor(253, 231, 37)];

/// The colour of `t` in [0, 1] on the viridis stops; white for 0 (nothing there) and for
/// values that are not finite.
fn heat_colour(t: f64) -> RGBColor {
    if !(t.is_finite() && t > 0.0) {
        return WHITE;
    }
    let x = t.min(1.0) * (HEAT.len() - 1) as f64;
    let k = (x.floor() as usize).min(HEAT.len() - 2);
    let f = x - k as f64;
    let mix = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (HEAT[k], HEAT[k + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Renders `map` as a PNG colour map with a colour bar (0 to the largest value) to `path`,
/// atomically like [`write_png`].
pub fn write_heat_map(path: &Path, map: &HeatMap) -> Result<(), PlotError> {
    register_embedded_font()?;
    let temporary = temporary_path(path)?;
    if let Err(message) = render_heat_map(&temporary, map) {
        let _ = fs::remove_file(&temporary);
        return Err(PlotError::Render { path: path.to_owned(), message });
    }
    fs::rename(&temporary, path).map_err(|source| {
        let _ = fs::remove_file(&temporary);
        PlotError::Io { path: path.to_owned(), source }
    })
}

fn render_heat_map(path: &Path, map: &HeatMap) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let root = BitMapBackend::new(path, (WIDTH_PX, HEIGHT_PX)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (plot, bar) = root.split_horizontally(WIDTH_PX - 140);
    let top = map.values.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
    let (nx, ny) = map.dims;
    let (x0, y0) = map.origin;
    let (x1, y1) = (x0 + nx as f64 * map.cell, y0 + ny as f64 * map.cell);
    let mut chart = ChartBuilder::on(&plot)
        .margin(24)
        .caption(&map.title, (FONT_FAMILY, TITLE_FONT_PX))
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .axis_desc_style((FONT_FAMILY, AXIS_DESC_FONT_PX))
        .label_style((FONT_FAMILY, LABEL_FONT_PX))
        .draw()
        .map_err(e)?;
    let scale = if top > 0.0 { 1.0 / top } else { 0.0 };
    chart
        .draw_series((0..ny).flat_map(|j| (0..nx).map(move |i| (i, j))).map(|(i, j)| {
            let (xa, ya) = (x0 + i as f64 * map.cell, y0 + j as f64 * map.cell);
            let colour = heat_colour(map.values.get(j * nx + i).copied().unwrap_or(f64::NAN) * scale);
            Rectangle::new([(xa, ya), (xa + map.cell, ya + map.cell)], colour.filled())
        }))
        .map_err(e)?;
    let mut legend = ChartBuilder::on(&bar)
        .margin_top(72)
        .margin_bottom(84)
        .margin_right(16)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, 0.0..top.max(f64::MIN_POSITIVE))
        .map_err(e)?;
    legend
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .label_style((FONT_FAMILY, LABEL_FONT_PX))
        .y_label_formatter(&|v: &f64| tick_label(*v))
        .draw()
        .map_err(e)?;
    const STEPS: usize = 64;
    legend
        .draw_series((0..STEPS).map(|k| {
            let (a, b) = (k as f64 / STEPS as f64, (k + 1) as f64 / STEPS as f64);
            Rectangle::new([(0.0, a * top), (1.0, b * top)], heat_colour(0.5 * (a + b)).filled())
        }))
        .map_err(e)?;
    root.present().map_err(|e| e.to_string())
}

/// Registers the embedded font once per process; plotters keeps the registry globally.
fn register_embedded_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered = *REGISTERED
        .get_or_init(|| register_font(FONT_FAMILY, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT).is_ok());
    registered.then_some(()).ok_or(PlotError::Font)
}

/// `dir/NAME.tmp.png` for the target `dir/NAME.ext`; the `.png` ending selects the encoder.
fn temporary_path(path: &Path) -> Result<PathBuf, PlotError> {
    let stem = path.file_stem().ok_or_else(|| PlotError::InvalidPath { path: path.to_owned() })?;
    let mut name = stem.to_owned();
    name.push(".tmp.png");
    Ok(path.with_file_name(name))
}

/// Draws the figure into a PNG file at `path`; the error is plotters' message.
fn render(path: &Path, panels: &[Figure]) -> Result<(), String> {
    let n = panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (WIDTH_PX, HEIGHT_PX * n)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    for (area, fig) in root.split_evenly((n as usize, 1)).iter().zip(panels) {
        let x = Axis::new(fig.log_x, &fig.series, |p| p.0);
        let y = Axis::new(fig.log_y, &fig.series, |p| p.1);
        let range = |axis: &Axis| axis.range.clone();
        let drawn = match (x.scale, y.scale) {
            (Scale::Linear, Scale::Linear) => draw(area, fig, &x, &y, range(&x), range(&y)),
            (Scale::Linear, Scale::Log) => draw(area, fig, &x, &y, range(&x), range(&y).log_scale()),
            (Scale::Log, Scale::Linear) => draw(area, fig, &x, &y, range(&x).log_scale(), range(&y)),
            (Scale::Log, Scale::Log) => draw(area, fig, &x, &y, range(&x).log_scale(), range(&y).log_scale()),
        };
        drawn.map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draws mesh, series and legend on `root`, for any pair of linear or log coordinates.
fn draw<DB, X, Y>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    fig: &Figure,
    x: &Axis,
    y: &Axis,
    x_spec: X,
    y_spec: Y,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(root)
        .margin(24)
        .caption(&fig.title, (FONT_FAMILY, TITLE_FONT_PX))
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x_spec, y_spec)?;
    let x_tick = |value: &f64| x.tick_label(*value);
    let y_tick = |value: &f64| y.tick_label(*value);
    chart
        .configure_mesh()
        .x_desc(&fig.x_label)
        .y_desc(&fig.y_label)
        .axis_desc_style((FONT_FAMILY, AXIS_DESC_FONT_PX))
        .label_style((FONT_FAMILY, LABEL_FONT_PX))
        .light_line_style(BLACK.mix(0.06))
        .x_label_formatter(&x_tick)
        .y_label_formatter(&y_tick)
        .draw()?;

    let mut any_labelled = false;
    for (index, series) in fig.series.iter().enumerate() {
        let colour = PALETTE[index % PALETTE.len()];
        let drawable = |p: &(f64, f64)| x.scale.admits(p.0) && y.scale.admits(p.1);
        let mut legend_pending = !series.label.is_empty();
        match series.style {
            SeriesStyle::Line => {
                let stroke = colour.stroke_width(LINE_WIDTH_PX);
                for piece in series.points.split(|p| !drawable(p)) {
                    let anno = match piece {
                        [] => continue,
                        [single] => {
                            chart.draw_series(std::iter::once(Circle::new(*single, LINE_WIDTH_PX, colour.filled())))?
                        }
                        _ => chart.draw_series(LineSeries::new(piece.iter().copied(), stroke))?,
                    };
                    if legend_pending {
                        anno.label(&series.label)
                            .legend(move |(px, py)| PathElement::new([(px, py), (px + 24, py)], stroke));
                        legend_pending = false;
                        any_labelled = true;
                    }
                }
            }
            SeriesStyle::Markers => {
                if !series.points.iter().any(drawable) {
                    continue;
                }
                let anno = chart.draw_series(
                    series
                        .points
                        .iter()
                        .copied()
                        .filter(drawable)
                        .map(|p| Circle::new(p, MARKER_RADIUS_PX, colour.filled())),
                )?;
                if legend_pending {
                    anno.label(&series.label)
                        .legend(move |(px, py)| Circle::new((px + 12, py), MARKER_RADIUS_PX, colour.filled()));
                    any_labelled = true;
                }
            }
        }
    }

    if any_labelled {
        chart
            .configure_series_labels()
            .position(legend_corner(fig, x, y))
            .label_font((FONT_FAMILY, LABEL_FONT_PX))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scale {
    Linear,
    Log,
}

impl Scale {
    fn admits(self, value: f64) -> bool {
        value.is_finite() && (self == Scale::Linear || value > 0.0)
    }

    /// The coordinate in which the axis is uniform.
    fn uniform(self, value: f64) -> f64 {
        match self {
            Scale::Linear => value,
            Scale::Log => value.log10(),
        }
    }
}

/// One axis: its scale and the value range it shows.
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    scale: Scale,
    range: Range<f64>,
}

impl Axis {
    /// The axis showing coordinate `coordinate` of all points of all series.
    fn new(log: bool, series: &[Series], coordinate: fn(&(f64, f64)) -> f64) -> Self {
        let scale = if log { Scale::Log } else { Scale::Linear };
        let values = series.iter().flat_map(|s| s.points.iter().map(coordinate));
        Self { scale, range: axis_range(scale, values) }
    }

    /// Position of `value` along the axis, 0 at the start and 1 at the end.
    fn fraction(&self, value: f64) -> f64 {
        let start = self.scale.uniform(self.range.start);
        let end = self.scale.uniform(self.range.end);
        (self.scale.uniform(value) - start) / (end - start)
    }

    /// Tick text: up to four significant digits, scientific outside [1e-3, 1e5); on a
    /// linear axis a value within rounding of zero prints as 0.
    fn tick_label(&self, value: f64) -> String {
        let span = self.range.end - self.range.start;
        if self.scale == Scale::Linear && value.abs() <= 1e-9 * span {
            return "0".to_owned();
        }
        tick_label(value)
    }
}

/// The range an axis of `scale` shows for `values`; values it cannot show are ignored.
fn axis_range(scale: Scale, values: impl Iterator<Item = f64>) -> Range<f64> {
    let (min, max) = values
        .filter(|&v| scale.admits(v))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    match scale {
        Scale::Linear if min > max => 0.0..1.0,
        Scale::Linear => {
            let magnitude = min.abs().max(max.abs());
            let span = max - min;
            if span <= 1e-12 * magnitude {
                let half = if magnitude > 0.0 { AXIS_MARGIN * magnitude } else { 1.0 };
                (min - half)..(max + half)
            } else {
                let pad = AXIS_MARGIN * span;
                (min - pad)..(max + pad)
            }
        }
        Scale::Log if min > max => 1.0..10.0,
        Scale::Log => {
            let low = min.log10().floor();
            let mut high = max.log10().ceil();
            if high <= low {
                high = low + 1.0;
            }
            // Widened by a hair so that rounding in 10^k keeps the end decades' ticks.
            let rounding = 1.0 + 1e-9;
            (10f64.powf(low) / rounding)..(10f64.powf(high) * rounding)
        }
    }
}

/// Four significant digits without trailing zeros; scientific outside [1e-3, 1e5).
fn tick_label(value: f64) -> String {
    let magnitude = value.abs();
    if value == 0.0 {
        "0".to_owned()
    } else if (1e-3..1e5).contains(&magnitude) {
        let decimals = (3 - magnitude.log10().floor() as i32).max(0) as usize;
        trim_fraction(&format!("{value:.decimals$}")).to_owned()
    } else {
        let text = format!("{value:.3e}");
        match text.split_once('e') {
            Some((mantissa, exponent)) => format!("{}e{exponent}", trim_fraction(mantissa)),
            None => text,
        }
    }
}

/// `text` without trailing zeros after a decimal point, and without a bare point.
fn trim_fraction(text: &str) -> &str {
    if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.') } else { text }
}

/// The corner of the plot with the fewest data points, for the legend box (which takes
/// roughly the outer 40 % × 30 % of the plot); the upper right wins ties.
fn legend_corner(fig: &Figure, x: &Axis, y: &Axis) -> SeriesLabelPosition {
    const LEGEND_WIDTH: f64 = 0.4;
    const LEGEND_HEIGHT: f64 = 0.3;
    let fractions: Vec<(f64, f64)> = fig
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| x.scale.admits(p.0) && y.scale.admits(p.1))
        .map(|p| (x.fraction(p.0), y.fraction(p.1)))
        .collect();
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let points_under = |right: bool, upper: bool| {
        fractions
            .iter()
            .filter(|&&(u, v)| {
                let inside_x = if right { u >= 1.0 - LEGEND_WIDTH } else { u <= LEGEND_WIDTH };
                let inside_y = if upper { v >= 1.0 - LEGEND_HEIGHT } else { v <= LEGEND_HEIGHT };
                inside_x && inside_y
            })
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|&(_, right, upper)| points_under(right, upper))
        .map_or(SeriesLabelPosition::UpperRight, |(corner, _, _)| corner)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];

    /// A scratch directory per test, removed when dropped, so tests can run in parallel.
    struct ScratchDir(PathBuf);

    impl ScratchDir {
        fn new(test: &str) -> Self {
            let dir = std::env::temp_dir().join(format!("eisph-plot-{}-{test}", std::process::id()));
            fs::create_dir_all(&dir).expect("create scratch dir");
            Self(dir)
        }
    }

    impl Drop for ScratchDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    /// The RGB pixels of the PNG file at `path`, with its width and height.
    fn decode(path: &Path) -> (Vec<[u8; 3]>, u32, u32) {
        let decoder = png::Decoder::new(fs::File::open(path).expect("open png"));
        let mut reader = decoder.read_info().expect("png header");
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).expect("png data");
        let channels = info.color_type.samples();
        assert!(info.bit_depth == png::BitDepth::Eight && channels >= 3, "{:?} {:?}", info.bit_depth, info.color_type);
        let pixels = buf[..info.buffer_size()].chunks(channels).map(|c| [c[0], c[1], c[2]]).collect();
        (pixels, info.width, info.height)
    }

    /// Why `pixels` is not a plot of series in the palette colours of `series` (each index
    /// drawn in `PALETTE[index]`): fewer than three colours (a blank or one-colour image), or
    /// a series' colour on fewer than `min_pixels` pixels. Empty: it is one.
    fn plot_problems(pixels: &[[u8; 3]], series: &[usize], min_pixels: usize) -> Vec<String> {
        let mut colours: Vec<[u8; 3]> = pixels.to_vec();
        colours.sort_unstable();
        colours.dedup();
        let mut out = Vec::new();
        if colours.len() < 3 {
            out.push(format!("{} colours: {colours:?}", colours.len()));
        }
        for &k in series {
            let RGBColor(r, g, b) = PALETTE[k % PALETTE.len()];
            let n = pixels.iter().filter(|p| **p == [r, g, b]).count();
            if n < min_pixels {
                out.push(format!("series {k}'s colour ({r}, {g}, {b}) on {n} pixels, fewer than {min_pixels}"));
            }
        }
        out
    }

    /// Writes `fig` and checks the result is a PNG of the documented size with no
    /// temporary file left beside it, which decodes to a plot with each of the series
    /// `drawn` (their indices) in its colour on at least `min_pixels` pixels.
    fn assert_writes_png(test: &str, fig: &Figure, drawn: &[usize], min_pixels: usize) {
        let scratch = ScratchDir::new(test);
        let path = scratch.0.join("figure.png");
        write_png(&path, fig).expect("write png");
        let bytes = fs::read(&path).expect("read png");
        assert!(bytes.len() > PNG_SIGNATURE.len() + 16, "{} bytes", bytes.len());
        assert_eq!(bytes[..8], PNG_SIGNATURE);
        let (pixels, width, height) = decode(&path);
        assert_eq!((width, height), (WIDTH_PX, HEIGHT_PX));
        let problems = plot_problems(&pixels, drawn, min_pixels);
        assert!(problems.is_empty(), "{test}: {problems:?}");
        let left: Vec<_> = fs::read_dir(&scratch.0)
            .expect("list scratch dir")
            .map(|entry| entry.expect("entry").file_name())
            .collect();
        assert_eq!(left, ["figure.png"]);
    }

    /// The check above fails for what is not a plot: a blank white image and one of a
    /// single colour (written and decoded as PNG files), and a real plot asked for a series
    /// it does not draw.
    #[test]
    fn the_plot_check_rejects_blank_and_one_colour_images() {
        let scratch = ScratchDir::new("blank");
        let path = scratch.0.join("blank.png");
        for colour in [[255u8, 255, 255], [31, 119, 180]] {
            let file = fs::File::create(&path).expect("create png");
            let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), WIDTH_PX, HEIGHT_PX);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let data = colour.repeat((WIDTH_PX * HEIGHT_PX) as usize);
            encoder.write_header().expect("header").write_image_data(&data).expect("pixels");
            let (pixels, ..) = decode(&path);
            let problems = plot_problems(&pixels, &[0], 100);
            assert!(problems.iter().any(|p| p.starts_with("1 colours")), "{colour:?}: {problems:?}");
        }
        let one = Figure::new("one", "x", "y").with_series(Series::line("s", sine(100)));
        let plot = scratch.0.join("one.png");
        write_png(&plot, &one).expect("write png");
        let (pixels, ..) = decode(&plot);
        assert!(plot_problems(&pixels, &[0], 100).is_empty());
        let problems = plot_problems(&pixels, &[0, 1], 100);
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(problems[0].starts_with("series 1's colour"), "{problems:?}");
    }

    fn sine(n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let x = 0.05 * i as f64;
                (x, x.sin())
            })
            .collect()
    }

    #[test]
    fn writes_heat_maps() {
        let dir = std::env::temp_dir().join(format!("eisph-heat-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("map.png");
        let values = (0..12).map(|k| if k % 5 == 0 { 0.0 } else { 0.1 * k as f64 }).collect();
        let map = HeatMap { title: "depth".into(), origin: (1.0, 2.0), cell: 0.5, dims: (4, 3), values };
        write_heat_map(&path, &map).unwrap();
        let (pixels, ..) = decode(&path);
        assert!(plot_problems(&pixels, &[], 0).is_empty());
        // the largest value's cell (1.1, k = 11) at the top of the scale, the cell of 0.6
        // (k = 6, t = 6/11) between stops 2 and 3
        let count = |c: RGBColor| pixels.iter().filter(|p| **p == [c.0, c.1, c.2]).count();
        assert!(count(HEAT[4]) >= 100, "{} pixels of the largest value's colour", count(HEAT[4]));
        assert!(count(heat_colour(6.0 / 11.0)) >= 100, "{}", count(heat_colour(6.0 / 11.0)));
        let dry = HeatMap { values: vec![0.0; 4], dims: (4, 1), ..map };
        write_heat_map(&path, &dry).unwrap();
        let _ = fs::remove_dir_all(&dir);
        assert_eq!(heat_colour(0.0), WHITE);
        assert_eq!(heat_colour(1.0), HEAT[4]);
        assert_eq!(heat_colour(0.5), HEAT[2]);
    }

    #[test]
    fn writes_line_and_markers() {
        let measured: Vec<(f64, f64)> = sine(100).into_iter().step_by(7).collect();
        let fig = Figure::new("Surge front", "t (g/H)^1/2", "x/H")
            .with_series(Series::line("simulation", sine(100)))
            .with_series(Series::markers("experiment", measured));
        assert_writes_png("line_and_markers", &fig, &[0, 1], 100);
    }

    #[test]
    fn writes_log_log() {
        let runs: Vec<(f64, f64)> =
            [0.5, 2.0, 9.0, 40.0, 300.0].iter().map(|&seconds: &f64| (seconds, 0.2 / seconds.sqrt())).collect();
        let fig = Figure::new("Error against run time", "run time (s)", "RMS error")
            .with_series(Series::markers("eisph", runs.clone()))
            .with_series(Series::line("", runs))
            .log_log();
        assert_writes_png("log_log", &fig, &[0, 1], 100);
    }

    #[test]
    fn writes_degenerate_figures() {
        let empty = Figure::new("empty", "x", "y").with_series(Series::line("none", vec![]));
        // nothing to draw: axes, labels and an empty legend entry
        assert_writes_png("empty", &empty, &[], 0);
        assert_writes_png("no_series", &Figure::default(), &[], 0);
        let single = Figure::new("single", "x", "y").with_series(Series::markers("one", vec![(2.0, 3.0)]));
        assert_writes_png("single", &single, &[0], 10);
        let flat = Figure::new("flat", "x", "y").with_series(Series::line("flat", vec![(0.0, 1.0), (1.0, 1.0)]));
        assert_writes_png("flat", &flat, &[0], 100);
        let gaps = Figure::new("gaps", "x", "y").with_series(Series::line(
            "gaps",
            vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 2.0), (f64::INFINITY, 0.0), (3.0, 0.5), (4.0, 1.5)],
        ));
        assert_writes_png("gaps", &gaps, &[0], 100);
        let non_positive = Figure::new("log of zero", "x", "y")
            .with_series(Series::markers("zeros", vec![(0.0, 0.0), (-1.0, 1.0)]))
            .log_log();
        // no positive point: nothing of the series on a log scale but its legend marker
        assert_writes_png("log_of_zero", &non_positive, &[], 0);
    }

    #[test]
    fn missing_directory_is_an_error_naming_the_target() {
        let scratch = ScratchDir::new("missing_dir");
        let path = scratch.0.join("no_such_dir/figure.png");
        let fig = Figure::new("t", "x", "y").with_series(Series::line("s", sine(10)));
        let error = write_png(&path, &fig).expect_err("directory is missing");
        assert!(matches!(error, PlotError::Render { .. }), "{error}");
        assert!(error.to_string().contains("figure.png"), "{error}");
    }

    #[test]
    fn path_without_file_name_is_rejected() {
        let error = write_png(Path::new("/"), &Figure::default()).expect_err("no file name");
        assert!(matches!(error, PlotError::InvalidPath { .. }), "{error}");
    }

    #[test]
    fn temporary_file_sits_beside_the_target() {
        let temporary = temporary_path(Path::new("out/front.png")).expect("file name");
        assert_eq!(temporary, Path::new("out/front.tmp.png"));
    }

    #[test]
    fn linear_range_has_margin_and_ignores_non_finite() {
        let values = [1.0, f64::NAN, 3.0, f64::INFINITY, f64::NEG_INFINITY];
        let range = axis_range(Scale::Linear, values.into_iter());
        assert!((range.start - 0.9).abs() < 1e-12 && (range.end - 3.1).abs() < 1e-12);
    }

    #[test]
    fn degenerate_linear_ranges_are_widened() {
        assert_eq!(axis_range(Scale::Linear, std::iter::empty()), 0.0..1.0);
        assert_eq!(axis_range(Scale::Linear, [0.0, 0.0].into_iter()), -1.0..1.0);
        let around_two = axis_range(Scale::Linear, [2.0].into_iter());
        assert!((around_two.start - 1.9).abs() < 1e-12 && (around_two.end - 2.1).abs() < 1e-12);
        let tiny = axis_range(Scale::Linear, [1e-9].into_iter());
        assert!(tiny.start < 1e-9 && tiny.end > 1e-9 && tiny.end < 2e-9);
    }

    #[test]
    fn log_range_spans_whole_decades_of_positive_values() {
        let close = |range: Range<f64>, start: f64, end: f64| {
            (range.start / start - 1.0).abs() < 1e-8 && (range.end / end - 1.0).abs() < 1e-8
        };
        let range = axis_range(Scale::Log, [0.0, -5.0, 0.02, 3.0].into_iter());
        assert!(close(range.clone(), 0.01, 10.0), "{range:?}");
        assert!(range.start <= 0.01 && range.end >= 10.0, "{range:?}");
        assert!(close(axis_range(Scale::Log, [1.0].into_iter()), 1.0, 10.0));
        assert_eq!(axis_range(Scale::Log, [-1.0].into_iter()), 1.0..10.0);
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(2.5), "2.5");
        assert_eq!(tick_label(-1200.0), "-1200");
        assert_eq!(tick_label(1.0000000000000002e-5), "1e-5");
        assert_eq!(tick_label(2.5e6), "2.5e6");
        let axis = Axis { scale: Scale::Linear, range: -1.0..1.0 };
        assert_eq!(axis.tick_label(5.551115123125783e-17), "0");
    }

    #[test]
    fn legend_avoids_the_data() {
        let rising =
            Figure::default().with_series(Series::line("rising", (0..=10).map(|i| (i as f64, i as f64)).collect()));
        let x = Axis::new(false, &rising.series, |p| p.0);
        let y = Axis::new(false, &rising.series, |p| p.1);
        assert!(matches!(legend_corner(&rising, &x, &y), SeriesLabelPosition::UpperLeft));
    }
}
