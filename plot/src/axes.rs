//! The axes of a panel: the data's bounds, the ranges drawn, and round ticks with labels
//! scaled to a power of ten.

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;

use super::{Panel, Y_MARGIN};

/// One axis: its range, tick positions and the power of ten its labels are scaled by.
pub(super) struct Axis {
    range: Range<f64>,
    ticks: Vec<f64>,
    minor: Vec<f64>,
    exponent: i32,
    decimals: usize,
}

impl Axis {
    /// An axis over `lo..hi` (finite, `lo < hi`) with about `target_ticks` labelled ticks.
    pub(super) fn new(lo: f64, hi: f64, target_ticks: usize) -> Self {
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
    pub(super) fn decades(lo: f64, hi: f64) -> Self {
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
    pub(super) fn coord(&self) -> TickedRange {
        TickedRange {
            linear: self.range.clone().into(),
            ticks: self.ticks.clone(),
            minor: self.minor.clone(),
        }
    }

    /// Tick label: the value divided by `10^exponent` with the step's decimals.
    pub(super) fn format(&self, v: f64) -> String {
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
    pub(super) fn describe(&self, label: &str) -> String {
        if self.exponent == 0 {
            label.to_owned()
        } else {
            format!("{label}  (×1e{})", self.exponent)
        }
    }
}

/// A linear f64 coordinate with our own ticks (plotters' `WithKeyPoints` wrapper loses the
/// label formatter of `RangedCoordf64`, so this spells the few methods out).
pub(super) struct TickedRange {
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
pub(super) fn panel_bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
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
    for &(px, py, _, _) in panel
        .points
        .iter()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
    {
        x = (x.0.min(px), x.1.max(px));
        y = (y.0.min(py), y.1.max(py));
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

/// The label of a tick at log10 x = `v`: x itself, plainly (0.1, 1, 10, 100, 1000, 10000).
pub(super) fn decade_label(v: f64) -> String {
    let x = 10f64.powf(v);
    if (1e-3..1e5).contains(&x) {
        let decimals = (-v.floor()).max(0.0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("1e{}", v.round() as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Series;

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
}
