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
//! The PNG goes through `png::PngBackend`, a thin wrapper of plotters' bitmap backend that
//! lays out and rasterises text itself (plotters 0.3.7's `ab_glyph` path drops each glyph's
//! left side bearing, which spaces letters unevenly) and draws thick polylines as
//! round-joined segments (plotters' polygoniser puts long miter spikes on the sharp
//! zig-zags of a dense trace).
//!
//! Long traces (10^5-10^6 points) are decimated to the first, minimum, maximum and last
//! point of every pixel column, which keeps the envelope (peaks included) exact while
//! drawing a few thousand points. Non-finite points are left out and break the line.
#![warn(missing_docs)]

mod axes;
mod decimate;
mod labels;
mod panel;
mod png;

pub use axes::{visible_limits, y_range};
pub use decimate::{decimate_min_max, drawable_runs};
pub use labels::{rms_label, significant};
pub use panel::{draw_order, spread};

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ab_glyph::FontRef;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use thiserror::Error;

use panel::draw_panel;
use png::PngBackend;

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
    /// A logarithmic y axis (decades; points with y <= 0 are left out).
    pub log_y: bool,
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
    /// Point markers `(x, y, label, shape)` (e.g. measured cuts: stable, chattering); one
    /// legend entry per label.
    pub points: Vec<(f64, f64, &'a str, Marker)>,
}

/// The shape of a point marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Marker {
    /// A circle.
    #[default]
    Circle,
    /// A cross.
    Cross,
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
    /// Logarithmic y axis.
    pub log_y: bool,
    /// Draw the largest series first (see [`Panel::largest_first`]).
    pub largest_first: bool,
    /// A fixed y range (see [`Panel::y_fixed`]).
    pub y_fixed: Option<(f64, f64)>,
    /// The legend in the lower left corner (see [`Panel::legend_lower_left`]).
    pub legend_lower_left: bool,
    /// Point markers (see [`Panel::points`]).
    pub points: Vec<(f64, f64, String, Marker)>,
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
            log_y: self.log_y,
            largest_first: self.largest_first,
            y_fixed: self.y_fixed,
            legend_lower_left: self.legend_lower_left,
            points: self
                .points
                .iter()
                .map(|(x, y, l, m)| (*x, *y, l.as_str(), *m))
                .collect(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suffix_is_appended_not_substituted() {
        assert_eq!(
            with_suffix(Path::new("out/fig.8"), "png"),
            PathBuf::from("out/fig.8.png")
        );
    }
}
