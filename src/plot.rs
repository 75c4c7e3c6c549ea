//! Figures of traces as PNG and SVG: one or more panels stacked vertically, each with its
//! own axes, legend and optional horizontal reference lines (e.g. actuator force limits).
//!
//! Used by the simulation study (the paper's figures 8-12) and the system-identification
//! comparison (figure 3). Built on `plotters` without its system-font support: text is laid
//! out and rasterised with `ab_glyph` from the Ubuntu Light font embedded by the
//! `epaint_default_fonts` crate (Ubuntu Font Licence 1.0), so a fresh machine needs no
//! fontconfig, freetype or installed fonts. The SVG names the `sans-serif` family and lets
//! the viewer pick the face.
//!
//! The PNG goes through [`PngBackend`], a thin wrapper of plotters' bitmap backend that
//! lays out and rasterises text itself (plotters 0.3.7's `ab_glyph` path drops each glyph's
//! left side bearing, which spaces letters unevenly) and draws thick polylines as
//! round-joined segments (plotters' polygoniser puts long miter spikes on the sharp
//! zig-zags of a dense trace).
//!
//! Long traces (10^5-10^6 points) are decimated to the first, minimum, maximum and last
//! point of every pixel column, which keeps the envelope (peaks included) exact while
//! drawing a few thousand points. Non-finite points are left out and break the line.

use std::ops::Range;

use ab_glyph::{Font, FontRef, Glyph, GlyphId, PxScale, ScaleFont, point};
use plotters::style::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendTextStyle, DrawingErrorKind};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use thiserror::Error;

/// Figure width (pixels of the PNG, user units of the SVG).
pub const WIDTH_PX: u32 = 1200;
/// Height of one panel.
pub const PANEL_HEIGHT_PX: u32 = 360;
/// Height of the figure title band.
const TITLE_HEIGHT_PX: u32 = 50;
/// Font family name the embedded font is registered under.
const FONT: &str = "sans-serif";
/// Colours of successive series (the "tab10" palette, colour-blind friendly in order).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];
/// Colour of the horizontal reference lines.
const HLINE_COLOR: RGBColor = RGBColor(170, 20, 20);
/// Relative margin added above and below the data on the y axis.
const Y_MARGIN: f64 = 0.06;

/// One trace: `y` against `x`, same length. Points with a non-finite coordinate are skipped.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend text; an empty label gives no legend entry.
    pub label: &'a str,
    /// Abscissae (e.g. time in s).
    pub x: &'a [f64],
    /// Ordinates.
    pub y: &'a [f64],
}

/// One panel of a figure.
#[derive(Debug, Clone, Default)]
pub struct Panel<'a> {
    /// Panel caption.
    pub title: &'a str,
    /// x-axis label, with its unit (e.g. `time [s]`).
    pub x_label: &'a str,
    /// y-axis label, with its unit (e.g. `displacement [m]`).
    pub y_label: &'a str,
    /// The traces.
    pub series: Vec<Series<'a>>,
    /// Horizontal reference lines `(y, label)`, drawn dashed; repeated labels share one
    /// legend entry (e.g. `+F_max` and `-F_max` both labelled `actuator force limit`).
    pub hlines: Vec<(f64, &'a str)>,
    /// Vertical markers `(x, label)` (e.g. a crossover frequency, a mode found), drawn dotted;
    /// repeated labels share one legend entry.
    pub vlines: Vec<(f64, &'a str)>,
    /// A logarithmic x axis (decades; points with x <= 0 are left out).
    pub log_x: bool,
    /// Limits `(y, label)` (e.g. an actuator's force limits): drawn dashed like `hlines`, but
    /// only when they fall inside the range of the data ([`visible_limits`]); unlike `hlines`
    /// they never widen the axis, so a trace far inside its limits is not a flat line.
    pub limits: Vec<(f64, &'a str)>,
    /// Draws the series largest first ([`draw_order`]), so that a smaller trace (the
    /// controlled tool) lies on top of a larger one (the passive tool) instead of under it.
    /// Each series keeps the colour of its position in `series`.
    pub largest_first: bool,
    /// A fixed y range `(lo, hi)` instead of one fitted to the data (e.g. one range shared by
    /// small multiples, so that their traces compare at a glance).
    pub y_fixed: Option<(f64, f64)>,
    /// Puts the legend in the lower left corner instead of the upper right (e.g. on a
    /// spectrum that falls with frequency).
    pub legend_lower_left: bool,
}

/// A panel that owns its data (every series shares `x`), so that what a figure shows (ranges,
/// labels, order) can be built and checked before drawing; [`PanelSpec::panel`] borrows it
/// as a [`Panel`].
#[derive(Debug, Clone, Default)]
pub struct PanelSpec {
    /// Caption.
    pub title: String,
    /// x-axis label with its unit.
    pub x_label: String,
    /// y-axis label with its unit.
    pub y_label: String,
    /// Abscissae of every series.
    pub x: Vec<f64>,
    /// (legend, ordinates), in colour order.
    pub series: Vec<(String, Vec<f64>)>,
    /// Limits drawn only when inside the data's range.
    pub limits: Vec<(f64, String)>,
    /// Vertical markers.
    pub vlines: Vec<(f64, String)>,
    /// Logarithmic frequency axis.
    pub log_x: bool,
    /// Draw the largest series first (see [`Panel::largest_first`]).
    pub largest_first: bool,
    /// A fixed y range (see [`Panel::y_fixed`]).
    pub y_fixed: Option<(f64, f64)>,
    /// The legend in the lower left corner (see [`Panel::legend_lower_left`]).
    pub legend_lower_left: bool,
}

impl PanelSpec {
    /// The panel to draw, borrowing this one's data.
    pub fn panel(&self) -> Panel<'_> {
        Panel {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            series: self
                .series
                .iter()
                .map(|(label, y)| Series {
                    label,
                    x: &self.x,
                    y,
                })
                .collect(),
            limits: self.limits.iter().map(|(y, l)| (*y, l.as_str())).collect(),
            vlines: self.vlines.iter().map(|(x, l)| (*x, l.as_str())).collect(),
            log_x: self.log_x,
            largest_first: self.largest_first,
            y_fixed: self.y_fixed,
            legend_lower_left: self.legend_lower_left,
            ..Panel::default()
        }
    }

    /// Whether any of the limits is drawn (inside the data's range).
    pub fn shows_limits(&self) -> bool {
        let panel = self.panel();
        let (lo, hi) = y_range(&panel);
        !visible_limits(&panel.limits, lo, hi).is_empty()
    }
}

/// Why a figure could not be written; every variant names the file.
#[derive(Debug, Error)]
pub enum PlotError {
    /// The figure has no panels.
    #[error("figure {path}: no panels to draw")]
    NoPanels {
        /// The file that was to be written.
        path: PathBuf,
    },
    /// A series has x and y of different lengths.
    #[error("figure {path}: series {label:?} has {x_len} x values but {y_len} y values")]
    LengthMismatch {
        /// The file that was to be written.
        path: PathBuf,
        /// The series' label.
        label: String,
        /// Number of x values.
        x_len: usize,
        /// Number of y values.
        y_len: usize,
    },
    /// The output directory could not be created.
    #[error("cannot create directory {path} for a figure")]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The embedded font could not be loaded.
    #[error("cannot load the embedded plot font needed for {path}")]
    Font {
        /// The file that was to be written.
        path: PathBuf,
    },
    /// Drawing or encoding the file failed.
    #[error("cannot write figure {path}: {message}")]
    Draw {
        /// The file.
        path: PathBuf,
        /// What the drawing backend reported.
        message: String,
    },
}

/// Writes `<stem>.png` and `<stem>.svg` with `panels` stacked vertically under `title`,
/// creating the parent directory if needed; returns both paths (PNG first).
pub fn write_figure(
    stem: &Path,
    title: &str,
    panels: &[Panel],
) -> Result<(PathBuf, PathBuf), PlotError> {
    let png = with_suffix(stem, "png");
    let svg = with_suffix(stem, "svg");
    check_panels(&png, panels)?;
    ensure_font(&png)?;
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let size = (WIDTH_PX, figure_height_px(panels.len()));
    let draw_err = |path: &Path| {
        let path = path.to_path_buf();
        move |message: String| PlotError::Draw { path, message }
    };
    let font = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT)
        .map_err(|_| PlotError::Font { path: png.clone() })?;
    let backend = PngBackend {
        inner: BitMapBackend::new(&png, size),
        font,
    };
    draw_figure(backend.into_drawing_area(), title, panels).map_err(draw_err(&png))?;
    draw_figure(
        SVGBackend::new(&svg, size).into_drawing_area(),
        title,
        panels,
    )
    .map_err(draw_err(&svg))?;
    Ok((png, svg))
}

/// Height of a figure with `n_panels` panels.
pub fn figure_height_px(n_panels: usize) -> u32 {
    let n = u32::try_from(n_panels).unwrap_or(u32::MAX);
    TITLE_HEIGHT_PX.saturating_add(PANEL_HEIGHT_PX.saturating_mul(n))
}

/// `stem` with `.ext` appended (not replacing a dot already in the stem, as in `fig.8`).
fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Rejects an empty figure and series whose x and y lengths differ.
fn check_panels(path: &Path, panels: &[Panel]) -> Result<(), PlotError> {
    if panels.is_empty() {
        return Err(PlotError::NoPanels {
            path: path.to_path_buf(),
        });
    }
    for s in panels.iter().flat_map(|p| &p.series) {
        if s.x.len() != s.y.len() {
            return Err(PlotError::LengthMismatch {
                path: path.to_path_buf(),
                label: s.label.to_owned(),
                x_len: s.x.len(),
                y_len: s.y.len(),
            });
        }
    }
    Ok(())
}

/// Registers the embedded font once per process.
fn ensure_font(path: &Path) -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font {
            path: path.to_path_buf(),
        })
    }
}

/// Draws the whole figure on one backend and writes it out.
fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let body = root
        .titled(title, (FONT, 26).into_font().color(&BLACK))
        .map_err(|e| e.to_string())?;
    for (area, panel) in body.split_evenly((panels.len(), 1)).iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// One axis: its range, tick positions and the power of ten its labels are scaled by.
struct Axis {
    range: Range<f64>,
    ticks: Vec<f64>,
    minor: Vec<f64>,
    exponent: i32,
    decimals: usize,
}

impl Axis {
    /// An axis over `lo..hi` (finite, `lo < hi`) with about `target_ticks` labelled ticks.
    fn new(lo: f64, hi: f64, target_ticks: usize) -> Self {
        let (step, minor_div) = nice_step((hi - lo) / target_ticks.max(1) as f64);
        let exponent = engineering_exponent(lo.abs().max(hi.abs()));
        let scaled_step = step / 10f64.powi(exponent);
        let decimals = (-scaled_step.log10().floor()).clamp(0.0, 12.0) as usize;
        Axis {
            range: lo..hi,
            ticks: multiples_in(lo, hi, step),
            minor: multiples_in(lo, hi, step / minor_div),
            exponent,
            decimals,
        }
    }

    /// A logarithmic axis drawn over log10 x in `lo..hi` (log units): ticks at the decades,
    /// minor ticks at 2..9 times each decade.
    fn decades(lo: f64, hi: f64) -> Self {
        let ticks: Vec<f64> = ((lo.ceil() as i64)..=(hi.floor() as i64))
            .map(|d| d as f64)
            .collect();
        let minor = ((lo.floor() as i64)..=(hi.ceil() as i64))
            .flat_map(|d| (1..10).map(move |k| d as f64 + f64::from(k).log10()))
            .filter(|v| (lo..=hi).contains(v))
            .collect();
        Axis {
            range: lo..hi,
            ticks,
            minor,
            exponent: 0,
            decimals: 0,
        }
    }

    /// The coordinate spec with these ticks.
    fn coord(&self) -> TickedRange {
        TickedRange {
            linear: self.range.clone().into(),
            ticks: self.ticks.clone(),
            minor: self.minor.clone(),
        }
    }

    /// Tick label: the value divided by `10^exponent` with the step's decimals.
    fn format(&self, v: f64) -> String {
        let scaled = v / 10f64.powi(self.exponent);
        let text = format!("{scaled:.*}", self.decimals);
        if text
            .trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            text.trim_start_matches('-').to_owned() // no "-0.0"
        } else {
            text
        }
    }

    /// Axis description with the scale factor appended when labels are scaled.
    fn describe(&self, label: &str) -> String {
        if self.exponent == 0 {
            label.to_owned()
        } else {
            format!("{label}  (×1e{})", self.exponent)
        }
    }
}

/// A linear f64 coordinate with our own ticks (plotters' `WithKeyPoints` wrapper loses the
/// label formatter of `RangedCoordf64`, so this spells the few methods out).
struct TickedRange {
    linear: RangedCoordf64,
    ticks: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for TickedRange {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.linear.range()
    }
}

/// A 1-2-5 step not smaller than `raw`, and how many minor intervals it splits into.
fn nice_step(raw: f64) -> (f64, f64) {
    let magnitude = 10f64.powf(raw.log10().floor());
    match raw / magnitude {
        n if n <= 1.0 => (magnitude, 5.0),
        n if n <= 2.0 => (2.0 * magnitude, 4.0),
        n if n <= 5.0 => (5.0 * magnitude, 5.0),
        _ => (10.0 * magnitude, 5.0),
    }
}

/// Integer multiples of `step` in `[lo, hi]` (computed as `k * step`, so no drift).
fn multiples_in(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    if last < first || last - first > 10_000 {
        return Vec::new();
    }
    (first..=last).map(|k| k as f64 * step).collect()
}

/// Power of ten (a multiple of 3) the tick labels are divided by: 0 for magnitudes in
/// `[1e-2, 1e4)`, so seconds and newtons read plainly, else the engineering exponent
/// (e.g. -6 for micrometres given in metres).
fn engineering_exponent(max_abs: f64) -> i32 {
    if max_abs == 0.0 || (1e-2..1e4).contains(&max_abs) {
        0
    } else {
        3 * (max_abs.log10() / 3.0).floor() as i32
    }
}

/// Data bounds of a panel: x over all finite points, y over them and the reference lines
/// (`hlines`; not the `limits`, which are drawn only when inside these bounds).
fn panel_bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = x;
    let points = panel
        .series
        .iter()
        .flat_map(|s| s.x.iter().zip(s.y))
        .filter(|(a, b)| a.is_finite() && b.is_finite());
    for (&px, &py) in points {
        x = (x.0.min(px), x.1.max(px));
        y = (y.0.min(py), y.1.max(py));
    }
    for &(h, _) in panel.hlines.iter().filter(|(h, _)| h.is_finite()) {
        y = (y.0.min(h), y.1.max(h));
    }
    if let Some((lo, hi)) = panel
        .y_fixed
        .filter(|(lo, hi)| lo.is_finite() && hi.is_finite() && lo < hi)
    {
        return (widen(x, 0.0), (lo, hi));
    }
    (widen(x, 0.0), widen(y, Y_MARGIN))
}

/// `(lo, hi)` widened by `margin` of the span on each side; an empty or degenerate range
/// becomes a sensible non-empty one.
fn widen((lo, hi): (f64, f64), margin: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo <= f64::EPSILON * lo.abs().max(hi.abs()) {
        let half = if lo == 0.0 { 1.0 } else { 0.05 * lo.abs() };
        return (lo - half, hi + half);
    }
    let pad = margin * (hi - lo);
    (lo - pad, hi + pad)
}

/// Draws one panel: axes, traces, reference lines and legend. A logarithmic x axis is drawn
/// as a linear one over log10 x, with its ticks labelled in x.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), String> {
    if panel.log_x {
        let logs: Vec<Vec<f64>> = panel
            .series
            .iter()
            .map(|s| {
                s.x.iter()
                    .map(|&x| if x > 0.0 { x.log10() } else { f64::NAN })
                    .collect()
            })
            .collect();
        let log_panel = Panel {
            series: panel
                .series
                .iter()
                .zip(&logs)
                .map(|(s, x)| Series { x, ..*s })
                .collect(),
            vlines: panel
                .vlines
                .iter()
                .filter(|(x, _)| *x > 0.0)
                .map(|&(x, l)| (x.log10(), l))
                .collect(),
            log_x: false,
            ..panel.clone()
        };
        return draw_linear_panel(area, &log_panel, true);
    }
    draw_linear_panel(area, panel, false)
}

fn draw_linear_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x_is_log: bool,
) -> Result<(), String> {
    let ((x_lo, x_hi), (y_lo, y_hi)) = panel_bounds(panel);
    let x_axis = if x_is_log {
        Axis::decades(x_lo, x_hi)
    } else {
        Axis::new(x_lo, x_hi, 10)
    };
    let y_axis = Axis::new(y_lo, y_hi, 6);
    let mut chart = ChartBuilder::on(area)
        .caption(panel.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(78)
        .build_cartesian_2d(x_axis.coord(), y_axis.coord())
        .map_err(|e| e.to_string())?;
    let x_fmt = |v: &f64| {
        if x_is_log {
            decade_label(*v)
        } else {
            x_axis.format(*v)
        }
    };
    let y_fmt = |v: &f64| y_axis.format(*v);
    chart
        .configure_mesh()
        .x_desc(x_axis.describe(panel.x_label))
        .y_desc(y_axis.describe(panel.y_label))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .bold_line_style(RGBColor(205, 205, 205))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(|e| e.to_string())?;
    let columns = chart.plotting_area().dim_in_pixel().0.max(1) as usize;
    let mut legend = false;
    let order: Vec<usize> = if panel.largest_first {
        draw_order(&panel.series)
    } else {
        (0..panel.series.len()).collect()
    };
    for i in order {
        let s = &panel.series[i];
        let color = PALETTE[i % PALETTE.len()];
        let runs = drawable_runs(s.x, s.y, x_lo, x_hi, columns);
        legend |= draw_series(&mut chart, runs, color, s.label)?;
    }
    let mut hlines = panel.hlines.clone();
    hlines.extend(visible_limits(&panel.limits, y_lo, y_hi));
    legend |= draw_hlines(&mut chart, &hlines, x_lo, x_hi)?;
    legend |= draw_vlines(&mut chart, &panel.vlines, y_lo, y_hi)?;
    if legend {
        chart
            .configure_series_labels()
            .position(if panel.legend_lower_left {
                SeriesLabelPosition::LowerLeft
            } else {
                SeriesLabelPosition::UpperRight
            })
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FONT, 15))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<TickedRange, TickedRange>>;

/// Draws the runs of one series in `color`; returns whether it added a legend entry.
fn draw_series<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    runs: Vec<Vec<(f64, f64)>>,
    color: RGBColor,
    label: &str,
) -> Result<bool, String> {
    let style = color.stroke_width(2);
    let mut labelled = label.is_empty();
    for run in runs {
        let drawn = chart
            .draw_series(LineSeries::new(run, style))
            .map_err(|e| e.to_string())?;
        if !labelled {
            drawn.label(label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
            labelled = true;
        }
    }
    Ok(!label.is_empty() && labelled)
}

/// Draws the dashed reference lines; returns whether any added a legend entry.
fn draw_hlines<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    hlines: &[(f64, &str)],
    x_lo: f64,
    x_hi: f64,
) -> Result<bool, String> {
    let style = HLINE_COLOR.stroke_width(2);
    let mut seen: Vec<&str> = Vec::new();
    for &(y, label) in hlines.iter().filter(|(y, _)| y.is_finite()) {
        let line = DashedLineSeries::new(vec![(x_lo, y), (x_hi, y)], 10, 6, style);
        let drawn = chart.draw_series(line).map_err(|e| e.to_string())?;
        if !label.is_empty() && !seen.contains(&label) {
            seen.push(label);
            drawn
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
    }
    Ok(!seen.is_empty())
}

/// Draws the dotted vertical markers; returns whether any added a legend entry.
fn draw_vlines<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    vlines: &[(f64, &str)],
    y_lo: f64,
    y_hi: f64,
) -> Result<bool, String> {
    let mut seen: Vec<&str> = Vec::new();
    for (i, &(x, label)) in vlines.iter().filter(|(x, _)| x.is_finite()).enumerate() {
        let color = PALETTE[(i + 3) % PALETTE.len()];
        let style = color.stroke_width(2);
        let line = DashedLineSeries::new(vec![(x, y_lo), (x, y_hi)], 4, 5, style);
        let drawn = chart.draw_series(line).map_err(|e| e.to_string())?;
        if !label.is_empty() && !seen.contains(&label) {
            seen.push(label);
            drawn
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
    }
    Ok(!seen.is_empty())
}

/// The y range a panel is drawn over: its series and `hlines` with a margin (the `limits`
/// do not count).
pub fn y_range(panel: &Panel) -> (f64, f64) {
    panel_bounds(panel).1
}

/// The limits inside `[y_lo, y_hi]` (the drawn range), in their order; the others are left
/// out rather than stretching the axis.
pub fn visible_limits<'a>(limits: &[(f64, &'a str)], y_lo: f64, y_hi: f64) -> Vec<(f64, &'a str)> {
    limits
        .iter()
        .filter(|(y, _)| y.is_finite() && (y_lo..=y_hi).contains(y))
        .copied()
        .collect()
}

/// The order to draw `series` in: decreasing [`spread`], ties (and empty series) in their
/// given order. The largest trace goes down first and the smaller ones stay visible on it.
pub fn draw_order(series: &[Series]) -> Vec<usize> {
    let spreads: Vec<f64> = series.iter().map(|s| spread(s.y)).collect();
    let mut order: Vec<usize> = (0..series.len()).collect();
    order.sort_by(|&a, &b| spreads[b].total_cmp(&spreads[a]));
    order
}

/// The RMS about the mean of the finite values of `y` (0 when there are none).
pub fn spread(y: &[f64]) -> f64 {
    let finite = || y.iter().copied().filter(|v| v.is_finite());
    let n = finite().count();
    if n == 0 {
        return 0.0;
    }
    let mean = finite().sum::<f64>() / n as f64;
    (finite().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64).sqrt()
}

/// A legend entry with an RMS value, e.g. `passive, RMS 1.23 µm` (three significant
/// digits; `unit` as it should read, e.g. `µm`, `N`).
pub fn rms_label(name: &str, rms: f64, unit: &str) -> String {
    format!("{name}, RMS {} {unit}", significant(rms, 3))
}

/// `v` with `digits` significant digits in plain notation (`0.0123`, `1.23`, `1230`); very
/// large or small magnitudes in exponent notation.
pub fn significant(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".to_owned();
    }
    let magnitude = v.abs().log10().floor() as i32;
    if !(-4..6).contains(&magnitude) {
        return format!("{v:.*e}", digits.saturating_sub(1));
    }
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{v:.decimals$}")
}

/// The label of a tick at log10 x = `v`: x itself, plainly (0.1, 1, 10, 100, 1000, 10000).
fn decade_label(v: f64) -> String {
    let x = 10f64.powf(v);
    if (1e-3..1e5).contains(&x) {
        let decimals = (-v.floor()).max(0.0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("1e{}", v.round() as i32)
    }
}

/// Plotters' bitmap backend with its own text layout and round-joined thick lines (see the
/// module documentation for why). Everything else is delegated.
struct PngBackend<'a> {
    inner: BitMapBackend<'a>,
    font: FontRef<'static>,
}

type PngResult =
    Result<(), DrawingErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

impl DrawingBackend for PngBackend<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> PngResult {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> PngResult {
        self.inner.present()
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> PngResult {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> PngResult {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> PngResult {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> PngResult {
        if style.stroke_width() <= 1 {
            return self.inner.draw_path(path, style);
        }
        let points: Vec<BackendCoord> = path.into_iter().collect();
        let half = f64::from(style.stroke_width()) / 2.0;
        let color = style.color();
        for w in points.windows(2) {
            if let Some(quad) = segment_quad(w[0], w[1], half) {
                self.inner.fill_polygon(quad, &color)?;
            }
        }
        for &p in points.iter().skip(1).take(points.len().saturating_sub(2)) {
            self.inner
                .draw_circle(p, style.stroke_width() / 2, &color, true)?;
        }
        Ok(())
    }

    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> PngResult {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> PngResult {
        self.inner.fill_polygon(vert, style)
    }

    fn blit_bitmap(&mut self, pos: BackendCoord, size: (u32, u32), src: &[u8]) -> PngResult {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        let layout = TextLayout::new(&self.font, style.size(), text);
        Ok((layout.width.ceil() as u32, layout.height.ceil() as u32))
    }

    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> PngResult {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let layout = TextLayout::new(&self.font, style.size(), text);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0.0,
            HPos::Center => -layout.width / 2.0,
            HPos::Right => -layout.width,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0.0,
            VPos::Center => -layout.height / 2.0,
            VPos::Bottom => -layout.height,
        };
        let transform = style.transform();
        let pixels = layout.coverage(&self.font, dx, dy);
        for (x, y, coverage) in pixels {
            let (tx, ty) = transform.transform(x, y);
            let c = BackendColor {
                alpha: color.alpha * f64::from(coverage),
                rgb: color.rgb,
            };
            if c.alpha > 0.0 {
                self.inner.draw_pixel((pos.0 + tx, pos.1 + ty), c)?;
            }
        }
        Ok(())
    }
}

/// The rectangle covering the segment `a`-`b` widened by `half` on each side.
fn segment_quad(a: BackendCoord, b: BackendCoord, half: f64) -> Option<Vec<BackendCoord>> {
    let (dx, dy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
    let len = dx.hypot(dy);
    if len == 0.0 {
        return None;
    }
    let (nx, ny) = (-dy / len * half, dx / len * half);
    let offset = |p: BackendCoord, s: f64| {
        (
            (f64::from(p.0) + s * nx).round() as i32,
            (f64::from(p.1) + s * ny).round() as i32,
        )
    };
    Some(vec![
        offset(a, 1.0),
        offset(b, 1.0),
        offset(b, -1.0),
        offset(a, -1.0),
    ])
}

/// A line of text laid out with advances, kerning and side bearings (baseline at `ascent`).
struct TextLayout {
    glyphs: Vec<(GlyphId, f32)>,
    scale: PxScale,
    width: f32,
    height: f32,
    ascent: f32,
}

impl TextLayout {
    /// Lays out `text` at `size_px` (the same pixel scale plotters' own `ab_glyph` layout
    /// uses, so the PNG and SVG agree on box sizes).
    fn new(font: &FontRef<'static>, size_px: f64, text: &str) -> Self {
        let scale = PxScale::from(size_px as f32);
        let scaled = font.as_scaled(scale);
        let mut glyphs = Vec::with_capacity(text.len());
        let mut pen = 0.0f32;
        let mut previous: Option<GlyphId> = None;
        for c in text.chars() {
            let id = scaled.glyph_id(c);
            if let Some(p) = previous {
                pen += scaled.kern(p, id);
            }
            glyphs.push((id, pen));
            pen += scaled.h_advance(id);
            previous = Some(id);
        }
        TextLayout {
            glyphs,
            scale,
            width: pen,
            height: scaled.ascent() - scaled.descent(),
            ascent: scaled.ascent(),
        }
    }

    /// Pixel coverage `(x, y, 0..=1)` of the text with the layout box's top-left corner at
    /// `(dx, dy)`.
    fn coverage(&self, font: &FontRef<'static>, dx: f32, dy: f32) -> Vec<(i32, i32, f32)> {
        let mut pixels = Vec::new();
        for glyph in self.glyphs(dx, dy) {
            if let Some(outline) = font.outline_glyph(glyph) {
                let bounds = outline.px_bounds();
                outline.draw(|gx, gy, c| {
                    let x = (bounds.min.x + gx as f32).round() as i32;
                    let y = (bounds.min.y + gy as f32).round() as i32;
                    pixels.push((x, y, c.min(1.0)));
                });
            }
        }
        pixels
    }

    /// The positioned glyphs, the layout box's top-left corner moved to `(dx, dy)`.
    fn glyphs(&self, dx: f32, dy: f32) -> impl Iterator<Item = Glyph> + '_ {
        self.glyphs.iter().map(move |&(id, x)| Glyph {
            id,
            scale: self.scale,
            position: point(dx + x, dy + self.ascent),
        })
    }
}

/// The polylines to draw for one series: runs of finite points (a non-finite point ends a
/// run), each decimated to [`decimate_min_max`] when its x is non-decreasing and it has
/// more than four points per pixel column. Unsorted runs are drawn in full.
pub fn drawable_runs(
    x: &[f64],
    y: &[f64],
    x_lo: f64,
    x_hi: f64,
    columns: usize,
) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut current = Vec::new();
    for (&px, &py) in x.iter().zip(y) {
        if px.is_finite() && py.is_finite() {
            current.push((px, py));
        } else if !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs.into_iter()
        .map(|run| {
            let sorted = run.windows(2).all(|w| w[0].0 <= w[1].0);
            if sorted && run.len() > 4 * columns {
                decimate_min_max(&run, x_lo, x_hi, columns)
            } else {
                run
            }
        })
        .collect()
}

/// Keeps, for each of `columns` equal slices of `[x_lo, x_hi]`, the first, minimum,
/// maximum and last point (in their original order, without repeats). The drawn envelope
/// is then exactly that of the full trace. `points` must be sorted by x.
pub fn decimate_min_max(
    points: &[(f64, f64)],
    x_lo: f64,
    x_hi: f64,
    columns: usize,
) -> Vec<(f64, f64)> {
    let columns = columns.max(1);
    let span = x_hi - x_lo;
    let column_of = |x: f64| {
        let c = ((x - x_lo) / span * columns as f64).floor();
        if c.is_finite() {
            c.clamp(0.0, (columns - 1) as f64) as usize
        } else {
            0
        }
    };
    let mut out = Vec::with_capacity(4 * columns + 4);
    let mut start = 0;
    while start < points.len() {
        let col = column_of(points[start].0);
        let mut end = start + 1;
        while end < points.len() && column_of(points[end].0) == col {
            end += 1;
        }
        push_column_extremes(&points[start..end], &mut out);
        start = end;
    }
    out
}

/// Appends the first, min, max and last point of one column's points, in index order.
fn push_column_extremes(column: &[(f64, f64)], out: &mut Vec<(f64, f64)>) {
    let last = column.len() - 1;
    let (mut i_min, mut i_max) = (0, 0);
    for (i, p) in column.iter().enumerate() {
        if p.1 < column[i_min].1 {
            i_min = i;
        }
        if p.1 > column[i_max].1 {
            i_max = i;
        }
    }
    let mut picks = [0, i_min, i_max, last];
    picks.sort_unstable();
    let mut previous = None;
    for i in picks {
        if previous != Some(i) {
            out.push(column[i]);
            previous = Some(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_envelope_and_bounds_the_count() {
        let n = 1_000_000;
        let x: Vec<f64> = (0..n).map(|i| i as f64 * 1e-5).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|t| {
                (t * 377.0).sin() * (1.0 + t) + if (t - 3.3).abs() < 1e-9 { 50.0 } else { 0.0 }
            })
            .collect();
        let runs = drawable_runs(&x, &y, 0.0, x[n - 1], 1100);
        assert_eq!(runs.len(), 1);
        let kept = &runs[0];
        assert!(kept.len() <= 4 * 1100, "{}", kept.len());
        let max = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::NEG_INFINITY, f64::max);
        let min = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::INFINITY, f64::min);
        assert_eq!(
            max(&mut kept.iter().map(|p| p.1)),
            max(&mut y.iter().copied())
        );
        assert_eq!(
            min(&mut kept.iter().map(|p| p.1)),
            min(&mut y.iter().copied())
        );
        assert!(kept.windows(2).all(|w| w[0].0 <= w[1].0));
        assert_eq!(kept.first(), Some(&(x[0], y[0])));
        assert_eq!(kept.last(), Some(&(x[n - 1], y[n - 1])));
    }

    #[test]
    fn non_finite_points_split_runs() {
        let x = [0.0, 1.0, 2.0, f64::NAN, 4.0, 5.0, 6.0];
        let y = [0.0, 1.0, f64::INFINITY, 3.0, 4.0, 5.0, 6.0];
        let runs = drawable_runs(&x, &y, 0.0, 6.0, 100);
        assert_eq!(
            runs,
            vec![
                vec![(0.0, 0.0), (1.0, 1.0)],
                vec![(4.0, 4.0), (5.0, 5.0), (6.0, 6.0)]
            ]
        );
    }

    #[test]
    fn ticks_are_round_and_labels_scaled() {
        let axis = Axis::new(-3.2e-6, 4.1e-6, 6);
        assert_eq!(axis.exponent, -6);
        assert!(axis.ticks.contains(&0.0));
        let labels: Vec<String> = axis.ticks.iter().map(|&t| axis.format(t)).collect();
        assert!(
            labels.contains(&"0".to_owned()) || labels.contains(&"0.0".to_owned()),
            "{labels:?}"
        );
        assert!(labels.iter().all(|l| l.len() <= 5), "{labels:?}");
        assert_eq!(Axis::new(0.0, 10.0, 10).format(2.0), "2");
        assert_eq!(Axis::new(0.0, 1.0, 10).format(0.3), "0.3");
        assert_eq!(Axis::new(0.0, 10.0, 10).describe("time [s]"), "time [s]");
        assert!(axis.describe("x [m]").ends_with("(×1e-6)"));
    }

    #[test]
    fn degenerate_and_empty_ranges_become_usable() {
        assert_eq!(widen((f64::INFINITY, f64::NEG_INFINITY), 0.1), (0.0, 1.0));
        assert_eq!(widen((0.0, 0.0), 0.1), (-1.0, 1.0));
        let (lo, hi) = widen((5.0, 5.0), 0.1);
        assert!(lo < 5.0 && hi > 5.0);
    }

    #[test]
    fn text_layout_advances_and_fills_its_box() {
        let font = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).expect("font");
        let narrow = TextLayout::new(&font, 15.0, "iii");
        let wide = TextLayout::new(&font, 15.0, "WWW");
        assert!(0.0 < narrow.width && narrow.width < wide.width);
        assert!(wide.glyphs.windows(2).all(|w| w[0].1 < w[1].1));
        let pixels = wide.coverage(&font, 0.0, 0.0);
        assert!(!pixels.is_empty());
        let inside = |&(x, y, _): &(i32, i32, f32)| {
            (-1..=wide.width.ceil() as i32 + 1).contains(&x)
                && (-1..=wide.height.ceil() as i32 + 1).contains(&y)
        };
        assert!(pixels.iter().all(inside));
    }

    #[test]
    fn thick_segments_are_rectangles_of_the_stroke_width() {
        let quad = segment_quad((0, 0), (10, 0), 1.0).expect("non-degenerate");
        assert_eq!(quad, vec![(0, 1), (10, 1), (10, -1), (0, -1)]);
        assert!(segment_quad((3, 3), (3, 3), 1.0).is_none());
    }

    #[test]
    fn limits_outside_the_data_are_left_out_and_do_not_widen_the_axis() {
        // A 7-14 N force against +/-365 N limits: the axis follows the force.
        let t = [0.0, 1.0, 2.0, 3.0];
        let force = [7.0, 14.0, -9.0, 11.0];
        let panel = Panel {
            series: vec![Series {
                label: "force",
                x: &t,
                y: &force,
            }],
            limits: vec![(365.0, "force limit"), (-365.0, "force limit")],
            ..Panel::default()
        };
        let (_, (lo, hi)) = panel_bounds(&panel);
        assert!(
            -11.0 < lo && lo < -9.0 && 14.0 < hi && hi < 16.0,
            "{lo}..{hi}"
        );
        assert!(visible_limits(&panel.limits, lo, hi).is_empty());
        // A limit inside the data's range is drawn.
        let near = [(15.0, "limit"), (-365.0, "limit"), (f64::NAN, "nan")];
        assert_eq!(visible_limits(&near, lo, hi), vec![(15.0, "limit")]);
        // Reference lines (hlines) still widen the axis.
        let with_hline = Panel {
            hlines: vec![(100.0, "")],
            ..panel.clone()
        };
        assert!(panel_bounds(&with_hline).1.1 > 100.0);
        // A fixed range wins over the data (and is ignored when unusable).
        let fixed = Panel {
            y_fixed: Some((-2.0, 3.0)),
            ..panel.clone()
        };
        assert_eq!(panel_bounds(&fixed).1, (-2.0, 3.0));
        let unusable = Panel {
            y_fixed: Some((3.0, -2.0)),
            ..panel.clone()
        };
        assert_eq!(panel_bounds(&unusable).1, panel_bounds(&panel).1);
    }

    #[test]
    fn the_largest_trace_is_drawn_first() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let controlled = [0.1, -0.1, 0.1, -0.1];
        let passive = [1.0, -1.0, 1.0, -1.0];
        let series = |a: &'static str, ya, b: &'static str, yb| {
            vec![
                Series {
                    label: a,
                    x: &t,
                    y: ya,
                },
                Series {
                    label: b,
                    x: &t,
                    y: yb,
                },
            ]
        };
        let passive_first = series("passive", &passive[..], "controlled", &controlled[..]);
        assert_eq!(draw_order(&passive_first), vec![0, 1]);
        let controlled_first = series("controlled", &controlled[..], "passive", &passive[..]);
        assert_eq!(draw_order(&controlled_first), vec![1, 0]);
        // An offset is not a spread; NaNs are left out.
        assert_eq!(spread(&[5.0, 5.0, f64::NAN]), 0.0);
        assert!((spread(&passive) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rms_labels_read_with_three_significant_digits() {
        assert_eq!(rms_label("passive", 1.2345, "µm"), "passive, RMS 1.23 µm");
        assert_eq!(
            rms_label("controlled", 0.008807, "µm"),
            "controlled, RMS 0.00881 µm"
        );
        assert_eq!(rms_label("force", 16.39, "N"), "force, RMS 16.4 N");
        assert_eq!(significant(1234.0, 3), "1234");
        assert_eq!(significant(0.0, 3), "0");
        assert_eq!(significant(1.5e-9, 3), "1.50e-9");
    }

    #[test]
    fn suffix_is_appended_not_substituted() {
        assert_eq!(
            with_suffix(Path::new("out/fig.8"), "png"),
            PathBuf::from("out/fig.8.png")
        );
    }
}
