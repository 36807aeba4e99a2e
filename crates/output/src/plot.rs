//! PNG plots: line plots of histories, colour maps of gridded fields (fill-time maps, pressure)
//! with iso-lines, and scatter plots of particle snapshots with flow-front overlays.
//!
//! Everything is drawn with plotters into an in-memory RGB buffer, encoded to PNG and written
//! with [`crate::atomic::write_atomic`]. Text uses the DejaVu Sans font shipped inside the crate
//! (`assets/DejaVuSans.ttf`, licence in `assets/DejaVuSans-LICENSE.txt`), so no system font or
//! fontconfig is needed.

use std::error::Error;
use std::path::Path;
use std::sync::OnceLock;

use plotters::chart::SeriesAnno;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::atomic::write_atomic;
use crate::OutputError;

mod colour;
mod contour;

pub use colour::viridis;
pub use contour::contour_lines;

const FONT_DATA: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FONT: &str = "sans-serif";
/// Colour of grid points without data (NaN).
const NO_DATA: RGBColor = RGBColor(215, 215, 215);
/// Line colours for series and overlays (Tableau 10).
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
/// Overlay colours on colour maps (black is taken by the iso-lines): they stand out against
/// viridis.
const MAP_OVERLAYS: [RGBColor; 3] = [
    RGBColor(230, 25, 25),
    RGBColor(255, 255, 255),
    RGBColor(255, 0, 200),
];
/// Overlay colours on scatter plots (white background).
const SCATTER_OVERLAYS: [RGBColor; 3] = [
    RGBColor(230, 25, 25),
    RGBColor(0, 0, 0),
    RGBColor(255, 0, 200),
];

type DrawResult = Result<(), Box<dyn Error>>;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeriesStyle {
    /// A solid line through the points (non-finite points break the line).
    #[default]
    Line,
    /// A dashed line (e.g. an analytic reference).
    Dashed,
    /// A marker at each point.
    Markers,
    /// A line with a marker at each point.
    LineAndMarkers,
}

/// One named curve of a [`LinePlot`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// (x, y) points in the axes' units.
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub style: SeriesStyle,
}

impl Series {
    /// A solid-line series.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            style: SeriesStyle::Line,
        }
    }
}

/// Where the legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendPosition {
    /// Upper left corner of the plotting area.
    UpperLeft,
    /// Upper right corner.
    #[default]
    UpperRight,
    /// Lower left corner.
    LowerLeft,
    /// Lower right corner.
    LowerRight,
}

impl LegendPosition {
    fn to_plotters(self) -> SeriesLabelPosition {
        match self {
            LegendPosition::UpperLeft => SeriesLabelPosition::UpperLeft,
            LegendPosition::UpperRight => SeriesLabelPosition::UpperRight,
            LegendPosition::LowerLeft => SeriesLabelPosition::LowerLeft,
            LegendPosition::LowerRight => SeriesLabelPosition::LowerRight,
        }
    }
}

/// A line plot (histories: injection pressure, filled fraction, energy against time).
#[derive(Debug, Clone, PartialEq)]
pub struct LinePlot {
    /// Title above the plot.
    pub title: String,
    /// x-axis label with unit, e.g. `"time (s)"`.
    pub x_label: String,
    /// y-axis label with unit, e.g. `"injection pressure (Pa)"`.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
    /// Legend position.
    pub legend: LegendPosition,
    /// Image size in pixels (width, height).
    pub size: (u32, u32),
}

impl Default for LinePlot {
    fn default() -> Self {
        Self {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            series: Vec::new(),
            legend: LegendPosition::default(),
            size: (1000, 700),
        }
    }
}

/// Polylines drawn over a map in one colour with one legend entry (e.g. the flow front of one
/// run at several times).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LineOverlay {
    /// Legend entry.
    pub name: String,
    /// Polylines in m.
    pub polylines: Vec<Vec<(f64, f64)>>,
}

/// A colour map of a scalar field sampled on a regular 2D grid.
///
/// `values[i + nx * j]` is the value at `(origin[0] + i * spacing[0], origin[1] + j *
/// spacing[1])`; it colours the `spacing`-sized cell centred there. NaN means "no data" (e.g.
/// never filled, outside the part) and is shown light grey.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldMap {
    /// Title above the map.
    pub title: String,
    /// x-axis label, e.g. `"x (m)"`.
    pub x_label: String,
    /// y-axis label, e.g. `"y (m)"`.
    pub y_label: String,
    /// Position of sample (0, 0) in m.
    pub origin: [f64; 2],
    /// Distance between samples in m.
    pub spacing: [f64; 2],
    /// Samples along x.
    pub nx: usize,
    /// Samples along y.
    pub ny: usize,
    /// The `nx * ny` values, x fastest.
    pub values: Vec<f64>,
    /// Label of the colour bar with unit, e.g. `"fill time (s)"`.
    pub colour_bar_label: String,
    /// Values at which iso-lines are drawn (black), e.g. flow-front times.
    pub contour_levels: Vec<f64>,
    /// Colour range; `None` = range of the finite values.
    pub value_range: Option<(f64, f64)>,
    /// Extra polylines (e.g. another run's flow front), each in its own colour.
    pub overlays: Vec<LineOverlay>,
    /// Image size in pixels (width, height).
    pub size: (u32, u32),
}

impl Default for FieldMap {
    fn default() -> Self {
        Self {
            title: String::new(),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            origin: [0.0; 2],
            spacing: [1.0; 2],
            nx: 0,
            ny: 0,
            values: Vec::new(),
            colour_bar_label: String::new(),
            contour_levels: Vec::new(),
            value_range: None,
            overlays: Vec::new(),
            size: (1000, 800),
        }
    }
}

/// A scatter plot of particles coloured by a value, with optional line overlays.
#[derive(Debug, Clone, PartialEq)]
pub struct ScatterPlot {
    /// Title above the plot.
    pub title: String,
    /// x-axis label, e.g. `"x (m)"`.
    pub x_label: String,
    /// y-axis label, e.g. `"y (m)"`.
    pub y_label: String,
    /// Particle positions in m.
    pub points: Vec<[f64; 2]>,
    /// One value per point (NaN shown grey), or empty for a single colour and no colour bar.
    pub values: Vec<f64>,
    /// Label of the colour bar with unit, e.g. `"pressure (Pa)"`.
    pub colour_bar_label: String,
    /// Colour range; `None` = range of the finite values.
    pub value_range: Option<(f64, f64)>,
    /// Polylines drawn on top (e.g. flow fronts of two runs in two colours).
    pub overlays: Vec<LineOverlay>,
    /// Marker radius in pixels.
    pub point_size: u32,
    /// Image size in pixels (width, height).
    pub size: (u32, u32),
}

impl Default for ScatterPlot {
    fn default() -> Self {
        Self {
            title: String::new(),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            points: Vec::new(),
            values: Vec::new(),
            colour_bar_label: String::new(),
            value_range: None,
            overlays: Vec::new(),
            point_size: 2,
            size: (1000, 800),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Rendering plumbing
// ---------------------------------------------------------------------------------------------

static FONT_REGISTERED: OnceLock<bool> = OnceLock::new();

fn ensure_font(path: &Path) -> Result<(), OutputError> {
    let ok = *FONT_REGISTERED
        .get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_DATA).is_ok());
    if ok {
        Ok(())
    } else {
        Err(OutputError::Plot {
            path: path.to_path_buf(),
            message: "the bundled DejaVu Sans font could not be loaded".into(),
        })
    }
}

fn check_size(path: &Path, (w, h): (u32, u32)) -> Result<(), OutputError> {
    if !(200..=10_000).contains(&w) || !(150..=10_000).contains(&h) {
        return Err(OutputError::invalid(
            path,
            format!("image size must be 200..10000 x 150..10000 pixels, found {w} x {h}"),
        ));
    }
    Ok(())
}

/// Draws with `draw` on a white `size` canvas, encodes PNG and writes it atomically.
fn render<F>(path: &Path, size: (u32, u32), draw: F) -> Result<(), OutputError>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult,
{
    check_size(path, size)?;
    ensure_font(path)?;
    let (w, h) = size;
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        let result = root
            .fill(&WHITE)
            .map_err(|e| Box::new(e) as Box<dyn Error>)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present().map_err(|e| Box::new(e) as Box<dyn Error>));
        result.map_err(|e| OutputError::Plot {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    }
    let png = encode_png(&rgb, size).map_err(|e| OutputError::Plot {
        path: path.to_path_buf(),
        message: format!("PNG encoding failed: {e}"),
    })?;
    write_atomic(path, &png)
}

fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> image::ImageResult<Vec<u8>> {
    use image::ImageEncoder as _;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out).write_image(rgb, w, h, image::ColorType::Rgb8)?;
    Ok(out)
}

/// A tick label on an axis spanning `span`: values within 1e-9 of the span of zero (round-off
/// of the tick generator) are shown as 0.
fn tick_on(v: f64, span: f64) -> String {
    if v.abs() <= 1e-9 * span.abs() {
        "0".into()
    } else {
        tick_label(v)
    }
}

/// A tick label with at most 4 significant digits; exponent form for very large or small values.
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        format!("{m}e{e}")
    } else {
        let decimals = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

/// A non-degenerate range covering the finite values of `it`, padded by `pad` of its width.
fn range_of(it: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in it.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    widen(lo, hi, pad)
}

fn widen(lo: f64, hi: f64, pad: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi <= lo {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * pad;
    (lo - d, hi + d)
}

fn validate_range(path: &Path, range: Option<(f64, f64)>) -> Result<(), OutputError> {
    if let Some((lo, hi)) = range {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(OutputError::invalid(
                path,
                format!("colour range must be finite with min < max, found ({lo}, {hi})"),
            ));
        }
    }
    Ok(())
}

/// Splits `points` into runs of finite points.
fn finite_runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![Vec::new()];
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            if let Some(r) = runs.last_mut() {
                r.push((x, y));
            }
        } else if !runs.last().is_some_and(Vec::is_empty) {
            runs.push(Vec::new());
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

fn legend_entry<DB: DrawingBackend>(anno: &mut SeriesAnno<'_, DB>, name: &str, colour: RGBColor) {
    anno.label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3)));
}

// ---------------------------------------------------------------------------------------------
// Line plot
// ---------------------------------------------------------------------------------------------

/// Draws `plot` as a PNG at `path`: labelled axes, one colour per series, legend.
pub fn line_plot(path: impl AsRef<Path>, plot: &LinePlot) -> Result<(), OutputError> {
    let path = path.as_ref();
    let all = || plot.series.iter().flat_map(|s| s.points.iter());
    let (x0, x1) = range_of(all().filter(|p| p.1.is_finite()).map(|p| p.0), 0.0);
    let (y0, y1) = range_of(all().filter(|p| p.0.is_finite()).map(|p| p.1), 0.05);
    render(path, plot.size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(&plot.title, (FONT, 26))
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(90)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&plot.x_label)
            .y_desc(&plot.y_label)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .x_label_formatter(&|v| tick_on(*v, x1 - x0))
            .y_label_formatter(&|v| tick_on(*v, y1 - y0))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (k, s) in plot.series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let line = colour.stroke_width(2);
            let mut labelled = s.name.is_empty();
            let runs = finite_runs(&s.points);
            for run in &runs {
                let anno = match s.style {
                    SeriesStyle::Line | SeriesStyle::LineAndMarkers => {
                        chart.draw_series(LineSeries::new(run.iter().copied(), line))?
                    }
                    SeriesStyle::Dashed => chart.draw_series(DashedLineSeries::new(
                        run.iter().copied(),
                        10,
                        6,
                        line,
                    ))?,
                    SeriesStyle::Markers => continue,
                };
                if !labelled {
                    legend_entry(anno, &s.name, colour);
                    labelled = true;
                }
            }
            if matches!(s.style, SeriesStyle::Markers | SeriesStyle::LineAndMarkers) {
                let anno = chart.draw_series(
                    runs.iter()
                        .flatten()
                        .map(|&p| Circle::new(p, 4, colour.filled())),
                )?;
                if !labelled {
                    legend_entry(anno, &s.name, colour);
                }
            }
        }
        if plot.series.iter().any(|s| !s.name.is_empty()) {
            chart
                .configure_series_labels()
                .position(plot.legend.to_plotters())
                .label_font((FONT, 16))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------------
// Maps: shared layout
// ---------------------------------------------------------------------------------------------

const BAR_WIDTH: u32 = 150;
const MARGIN: u32 = 20;
const X_LABEL_AREA: u32 = 55;
const Y_LABEL_AREA: u32 = 90;
const CAPTION: u32 = 45;

/// Expands the data box so that one metre is as many pixels along x as along y, for a
/// plotting area of `(aw, ah)` pixels.
fn equal_aspect(
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (aw, ah): (u32, u32),
) -> ((f64, f64), (f64, f64)) {
    let (aw, ah) = (aw.max(10) as f64, ah.max(10) as f64);
    let (lx, ly) = (x1 - x0, y1 - y0);
    let scale = (aw / lx).min(ah / ly);
    let (hx, hy) = (0.5 * aw / scale, 0.5 * ah / scale);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    ((cx - hx, cx + hx), (cy - hy, cy + hy))
}

/// The chart of a map or scatter plot (one layout for the probe and for the drawing).
fn map_chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    xr: (f64, f64),
    yr: (f64, f64),
) -> Result<MapChart<'a, 'b>, Box<dyn Error>> {
    Ok(ChartBuilder::on(area)
        .caption(title, (FONT, 26))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?)
}

/// Size in pixels of the plotting area [`map_chart`] leaves on an image of `size`, measured by
/// laying the chart out on a scratch buffer.
fn map_plot_area(
    path: &Path,
    size: (u32, u32),
    title: &str,
    with_bar: bool,
) -> Result<(u32, u32), OutputError> {
    check_size(path, size)?;
    ensure_font(path)?;
    let mut scratch = vec![0u8; size.0 as usize * size.1 as usize * 3];
    let root = BitMapBackend::with_buffer(&mut scratch, size).into_drawing_area();
    let left = if with_bar {
        root.split_horizontally(size.0 - BAR_WIDTH).0
    } else {
        root
    };
    map_chart(&left, title, (0.0, 1.0), (0.0, 1.0))
        .map(|c| c.plotting_area().dim_in_pixel())
        .map_err(|e| OutputError::Plot {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Draws a vertical colour bar for `range` with black ticks at `marks`.
fn colour_bar(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    label: &str,
    (lo, hi): (f64, f64),
    marks: &[f64],
) -> DrawResult {
    let mut chart = ChartBuilder::on(area)
        .margin_top(CAPTION + MARGIN)
        .margin_bottom(MARGIN + X_LABEL_AREA)
        .margin_right(28)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .y_label_formatter(&|v| tick_on(*v, hi - lo))
        .draw()?;
    let n = 256;
    chart.draw_series((0..n).map(|k| {
        let a = lo + (hi - lo) * k as f64 / n as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / n as f64;
        let c = viridis((k as f64 + 0.5) / n as f64);
        Rectangle::new([(0.0, a), (1.0, b)], RGBColor(c[0], c[1], c[2]).filled())
    }))?;
    chart.draw_series(
        marks
            .iter()
            .filter(|m| m.is_finite() && **m >= lo && **m <= hi)
            .map(|&m| PathElement::new(vec![(0.0, m), (1.0, m)], BLACK.stroke_width(2))),
    )?;
    Ok(())
}

fn colour_of(v: f64, (lo, hi): (f64, f64)) -> RGBColor {
    if !v.is_finite() {
        return NO_DATA;
    }
    let c = viridis((v - lo) / (hi - lo));
    RGBColor(c[0], c[1], c[2])
}

type MapChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn draw_overlays<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    overlays: &[LineOverlay],
    palette: &[RGBColor],
) -> DrawResult {
    for (k, o) in overlays.iter().enumerate() {
        let colour = palette[k % palette.len()];
        let mut labelled = o.name.is_empty();
        for line in o.polylines.iter() {
            for run in finite_runs(line) {
                let anno = chart.draw_series(LineSeries::new(run, colour.stroke_width(3)))?;
                if !labelled {
                    legend_entry(anno, &o.name, colour);
                    labelled = true;
                }
            }
        }
    }
    if overlays.iter().any(|o| !o.name.is_empty()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Field map
// ---------------------------------------------------------------------------------------------

/// Draws `map` as a PNG at `path`: the colour map (viridis, NaN grey) with equal axis scales,
/// black iso-lines at `contour_levels` (marching squares, [`contour_lines`]), overlays and a
/// colour bar.
pub fn field_map(path: impl AsRef<Path>, map: &FieldMap) -> Result<(), OutputError> {
    let path = path.as_ref();
    if map.nx == 0 || map.ny == 0 || map.values.len() != map.nx * map.ny {
        return Err(OutputError::invalid(
            path,
            format!(
                "expected nx * ny = {} * {} values (both at least 1), found {}",
                map.nx,
                map.ny,
                map.values.len()
            ),
        ));
    }
    if map.spacing.iter().any(|s| !(s.is_finite() && *s > 0.0))
        || map.origin.iter().any(|o| !o.is_finite())
    {
        return Err(OutputError::invalid(
            path,
            format!(
                "grid origin must be finite and spacing positive, found origin {:?}, spacing {:?}",
                map.origin, map.spacing
            ),
        ));
    }
    validate_range(path, map.value_range)?;
    let range = map
        .value_range
        .unwrap_or_else(|| range_of(map.values.iter().copied(), 0.0));
    let [dx, dy] = map.spacing;
    let [ox, oy] = map.origin;
    let data_x = (ox - 0.5 * dx, ox + (map.nx as f64 - 0.5) * dx);
    let data_y = (oy - 0.5 * dy, oy + (map.ny as f64 - 0.5) * dy);
    let area = map_plot_area(path, map.size, &map.title, true)?;
    let (xr, yr) = equal_aspect(data_x, data_y, area);
    let contours: Vec<Vec<Vec<(f64, f64)>>> = map
        .contour_levels
        .iter()
        .map(|&level| contour_lines(&map.values, map.nx, map.ny, map.origin, map.spacing, level))
        .collect();
    render(path, map.size, |root| {
        let (left, right) = root.split_horizontally(map.size.0 - BAR_WIDTH);
        let mut chart = map_chart(&left, &map.title, xr, yr)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_desc(&map.x_label)
            .y_desc(&map.y_label)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_on(*v, yr.1 - yr.0))
            .draw()?;
        chart.draw_series((0..map.ny).flat_map(|j| {
            (0..map.nx).map(move |i| {
                let x = ox + i as f64 * dx;
                let y = oy + j as f64 * dy;
                let c = colour_of(map.values[i + map.nx * j], range);
                Rectangle::new(
                    [(x - 0.5 * dx, y - 0.5 * dy), (x + 0.5 * dx, y + 0.5 * dy)],
                    c.filled(),
                )
            })
        }))?;
        for lines in &contours {
            for line in lines {
                chart.draw_series(LineSeries::new(line.iter().copied(), BLACK.stroke_width(2)))?;
            }
        }
        draw_overlays(&mut chart, &map.overlays, &MAP_OVERLAYS)?;
        colour_bar(&right, &map.colour_bar_label, range, &map.contour_levels)
    })
}

// ---------------------------------------------------------------------------------------------
// Scatter plot
// ---------------------------------------------------------------------------------------------

/// Draws `plot` as a PNG at `path`: one disc per particle coloured by its value (viridis, NaN
/// grey; a single colour when `values` is empty), equal axis scales, overlays on top, and a
/// colour bar when there are values.
pub fn scatter_plot(path: impl AsRef<Path>, plot: &ScatterPlot) -> Result<(), OutputError> {
    let path = path.as_ref();
    if !plot.values.is_empty() && plot.values.len() != plot.points.len() {
        return Err(OutputError::invalid(
            path,
            format!(
                "expected one value per point ({}) or none, found {}",
                plot.points.len(),
                plot.values.len()
            ),
        ));
    }
    validate_range(path, plot.value_range)?;
    let with_bar = !plot.values.is_empty();
    let range = plot
        .value_range
        .unwrap_or_else(|| range_of(plot.values.iter().copied(), 0.0));
    let overlay_points = || {
        plot.overlays
            .iter()
            .flat_map(|o| o.polylines.iter().flatten())
    };
    let xs = plot
        .points
        .iter()
        .map(|p| p[0])
        .chain(overlay_points().map(|p| p.0));
    let ys = plot
        .points
        .iter()
        .map(|p| p[1])
        .chain(overlay_points().map(|p| p.1));
    let area = map_plot_area(path, plot.size, &plot.title, with_bar)?;
    let (xr, yr) = equal_aspect(range_of(xs, 0.03), range_of(ys, 0.03), area);
    let radius = plot.point_size.max(1) as i32;
    render(path, plot.size, |root| {
        let (left, right) = if with_bar {
            let (l, r) = root.split_horizontally(plot.size.0 - BAR_WIDTH);
            (l, Some(r))
        } else {
            (root.clone(), None)
        };
        let mut chart = map_chart(&left, &plot.title, xr, yr)?;
        chart
            .configure_mesh()
            .x_desc(&plot.x_label)
            .y_desc(&plot.y_label)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_on(*v, yr.1 - yr.0))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        chart.draw_series(
            plot.points
                .iter()
                .enumerate()
                .filter(|(_, p)| p[0].is_finite() && p[1].is_finite())
                .map(|(k, p)| {
                    let c = if with_bar {
                        colour_of(plot.values[k], range)
                    } else {
                        PALETTE[0]
                    };
                    Circle::new((p[0], p[1]), radius, c.filled())
                }),
        )?;
        draw_overlays(&mut chart, &plot.overlays, &SCATTER_OVERLAYS)?;
        if let Some(right) = right {
            colour_bar(&right, &plot.colour_bar_label, range, &[])?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests;
