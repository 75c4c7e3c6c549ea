//! Drawing one panel on any plotters backend: its axes and mesh, the traces (decimated), the
//! reference lines and markers, and the legend.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::axes::{Axis, TickedRange, decade_label, panel_bounds, visible_limits};
use super::decimate::drawable_runs;
use super::{FONT, HLINE_COLOR, Marker, PALETTE, Panel, Series};

/// Draws one panel: axes, traces, reference lines and legend. A logarithmic axis is drawn as
/// a linear one over log10 of the value, with its ticks labelled in the value.
pub(super) fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), String> {
    if !(panel.log_x || panel.log_y) {
        return draw_linear_panel(area, panel, (false, false));
    }
    let log = |v: f64| if v > 0.0 { v.log10() } else { f64::NAN };
    let maybe = |on: bool, v: &[f64]| -> Vec<f64> {
        v.iter().map(|&x| if on { log(x) } else { x }).collect()
    };
    let xs: Vec<Vec<f64>> = panel
        .series
        .iter()
        .map(|s| maybe(panel.log_x, s.x))
        .collect();
    let ys: Vec<Vec<f64>> = panel
        .series
        .iter()
        .map(|s| maybe(panel.log_y, s.y))
        .collect();
    let lines = |on: bool, v: &[(f64, &'_ str)]| -> Vec<(f64, String)> {
        v.iter()
            .filter(|(x, _)| !on || *x > 0.0)
            .map(|&(x, l)| (if on { x.log10() } else { x }, l.to_string()))
            .collect()
    };
    let points: Vec<(f64, f64, &str, Marker)> = panel
        .points
        .iter()
        .map(|&(x, y, l, m)| {
            (
                if panel.log_x { log(x) } else { x },
                if panel.log_y { log(y) } else { y },
                l,
                m,
            )
        })
        .collect();
    let vlines = lines(panel.log_x, &panel.vlines);
    let hlines = lines(panel.log_y, &panel.hlines);
    let limits = lines(panel.log_y, &panel.limits);
    fn borrowed(v: &[(f64, String)]) -> Vec<(f64, &str)> {
        v.iter().map(|(x, l)| (*x, l.as_str())).collect()
    }
    let log_panel = Panel {
        series: panel
            .series
            .iter()
            .zip(xs.iter().zip(&ys))
            .map(|(s, (x, y))| Series { x, y, ..*s })
            .collect(),
        vlines: borrowed(&vlines),
        hlines: borrowed(&hlines),
        limits: borrowed(&limits),
        points,
        y_fixed: panel.y_fixed.map(|(lo, hi)| {
            if panel.log_y {
                (log(lo), log(hi))
            } else {
                (lo, hi)
            }
        }),
        log_x: false,
        log_y: false,
        ..panel.clone()
    };
    draw_linear_panel(area, &log_panel, (panel.log_x, panel.log_y))
}

fn draw_linear_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    (x_is_log, y_is_log): (bool, bool),
) -> Result<(), String> {
    let ((x_lo, x_hi), (y_lo, y_hi)) = panel_bounds(panel);
    let x_axis = if x_is_log {
        Axis::decades(x_lo, x_hi)
    } else {
        Axis::new(x_lo, x_hi, 10)
    };
    let y_axis = if y_is_log {
        Axis::decades(y_lo, y_hi)
    } else {
        Axis::new(y_lo, y_hi, 6)
    };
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
    let y_fmt = |v: &f64| {
        if y_is_log {
            decade_label(*v)
        } else {
            y_axis.format(*v)
        }
    };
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
    legend |= draw_points(&mut chart, &panel.points)?;
    if legend {
        draw_legend(&mut chart, panel.legend_lower_left)?;
    }
    Ok(())
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<TickedRange, TickedRange>>;

/// The legend box, lower left or upper right.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    lower_left: bool,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(if lower_left {
            SeriesLabelPosition::LowerLeft
        } else {
            SeriesLabelPosition::UpperRight
        })
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font((FONT, 15))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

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

/// Draws the point markers; returns whether any added a legend entry.
fn draw_points<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: &[(f64, f64, &str, Marker)],
) -> Result<bool, String> {
    let mut labels: Vec<(&str, Marker)> = Vec::new();
    for &(_, _, l, m) in points {
        if !labels.iter().any(|(x, _)| *x == l) {
            labels.push((l, m));
        }
    }
    for (i, &(label, marker)) in labels.iter().enumerate() {
        let color = PALETTE[(i + 2) % PALETTE.len()];
        let style = color.stroke_width(2);
        let cross = marker == Marker::Cross;
        let at: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.2 == label && p.0.is_finite() && p.1.is_finite())
            .map(|p| (p.0, p.1))
            .collect();
        let drawn = if cross {
            chart.draw_series(at.iter().map(|&c| Cross::new(c, 6, style)))
        } else {
            chart.draw_series(at.iter().map(|&c| Circle::new(c, 5, style)))
        }
        .map_err(|e| e.to_string())?;
        if !label.is_empty() {
            if cross {
                drawn.label(label).legend(move |c| Cross::new(c, 6, style));
            } else {
                drawn.label(label).legend(move |c| Circle::new(c, 5, style));
            }
        }
    }
    Ok(labels.iter().any(|(l, _)| !l.is_empty()))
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
