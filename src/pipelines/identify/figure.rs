//! The comparison figure of the identification (figure 3 of the paper).

use std::path::{Path, PathBuf};

use crate::identify::ComparisonSeries;
use lathe_plot::{Panel, PanelSpec, PlotError, rms_label, write_figure};

/// Fit (%) below which a simulated trace counts as diverged and is left out of the plot:
/// its error is more than twice the measured force's deviation from its mean.
const DIVERGED_FIT_PERCENT: f64 = -100.0;

/// Length of the zoomed panel of the comparison plot, s: a few periods of the slowest
/// excitation lines, short enough to tell the traces apart.
const PLOT_ZOOM_S: f64 = 0.025;

/// Writes the figure-3-like comparison ([`comparison_panels`]): the chosen model against
/// the measured force over the validation record and on a zoom of its first
/// `PLOT_ZOOM_S`, then every model's simulation error in a panel of its own (small
/// multiples on one shared scale). The samples the fits skip (initial conditions) are left
/// out. Returns the PNG and SVG paths.
pub fn write_comparison_plot(
    stem: &Path,
    series: &ComparisonSeries,
    data_name: &str,
) -> Result<(PathBuf, PathBuf), PlotError> {
    let specs = comparison_panels(series);
    let panels: Vec<Panel<'_>> = specs.iter().map(PanelSpec::panel).collect();
    let title = format!("Force-model identification (figure 3): {data_name}");
    write_figure(stem, &title, &panels)
}

/// The panels of the comparison figure: the measured force and the chosen model over the
/// validation record, the same on the zoom, then one panel per model with its error
/// (model - measured, its RMS in the legend), all error panels on one y range. A diverged
/// model (fit below `DIVERGED_FIT_PERCENT`) keeps its panel but is not drawn, and does
/// not count for the shared range.
pub fn comparison_panels(series: &ComparisonSeries) -> Vec<PanelSpec> {
    let view = Validation::of(series);
    let mut panels = overview_panels(series, &view);
    panels.extend(error_panels(series, &view));
    panels
}

/// The part of the comparison that is drawn: the validation record after the samples the fits
/// skip, and the zoom's length in samples.
struct Validation<'a> {
    /// First sample drawn.
    from: usize,
    /// Times drawn, s.
    t: &'a [f64],
    /// The measured force over them, N.
    measured: &'a [f64],
    /// Sample interval, s (1 for fewer than two samples).
    dt_s: f64,
    /// Samples of the zoomed panel.
    zoom: usize,
}

impl<'a> Validation<'a> {
    fn of(series: &'a ComparisonSeries) -> Self {
        let from = series.skip.min(series.time_s.len());
        let t = &series.time_s[from..];
        let dt_s = match (t.first(), t.get(1)) {
            (Some(a), Some(b)) if b > a => b - a,
            _ => 1.0,
        };
        let zoom = ((PLOT_ZOOM_S / dt_s).round() as usize)
            .clamp(2, t.len().max(2))
            .min(t.len());
        Validation {
            from,
            t,
            measured: series.measured_force_n.get(from..).unwrap_or(&[]),
            dt_s,
            zoom,
        }
    }

    /// Model `i`'s simulated force over the drawn samples.
    fn model_force(&self, series: &'a ComparisonSeries, i: usize) -> &'a [f64] {
        series.traces[i].force_n.get(self.from..).unwrap_or(&[])
    }
}

/// Whether a trace with this fit is drawn (not diverged).
fn drawn(fit: f64) -> bool {
    fit.is_finite() && fit > DIVERGED_FIT_PERCENT
}

/// The overview and the zoom: the measured force and the chosen model (unless diverged).
fn overview_panels(series: &ComparisonSeries, view: &Validation<'_>) -> Vec<PanelSpec> {
    let chosen = series.traces.first().filter(|tr| drawn(tr.fit_percent));
    let traces = |n: usize| {
        let mut s = vec![("measured".to_owned(), view.measured[..n].to_vec())];
        if let Some(c) = chosen {
            s.push((
                format!("{} simulated (fit {:.2} %, chosen)", c.kind, c.fit_percent),
                view.model_force(series, 0)[..n].to_vec(),
            ));
        }
        s
    };
    let chosen_name = series.traces.first().map_or_else(String::new, |tr| {
        format!(" and the chosen model, {}", tr.kind)
    });
    let (t, zoom) = (view.t, view.zoom);
    vec![
        PanelSpec {
            title: format!(
                "simulated (not one-step-ahead) force on the held-out validation data: measured{chosen_name}"
            ),
            x_label: "time [s]".into(),
            y_label: "cutting force [N]".into(),
            x: t.to_vec(),
            series: traces(t.len()),
            ..PanelSpec::default()
        },
        PanelSpec {
            title: format!("the first {:.0} ms of it", zoom as f64 * view.dt_s * 1e3),
            x_label: "time [s]".into(),
            y_label: "cutting force [N]".into(),
            x: t[..zoom].to_vec(),
            series: traces(zoom),
            ..PanelSpec::default()
        },
    ]
}

/// One panel per model with its simulation error (model - measured) and its RMS, all on the
/// range of the largest error of the models drawn.
fn error_panels(series: &ComparisonSeries, view: &Validation<'_>) -> Vec<PanelSpec> {
    let errors: Vec<Option<Vec<f64>>> = series
        .traces
        .iter()
        .enumerate()
        .map(|(i, tr)| {
            drawn(tr.fit_percent).then(|| {
                view.model_force(series, i)
                    .iter()
                    .zip(view.measured)
                    .map(|(m, y)| m - y)
                    .collect()
            })
        })
        .collect();
    let largest = errors
        .iter()
        .flatten()
        .flatten()
        .filter(|e| e.is_finite())
        .fold(0.0f64, |m, e| m.max(e.abs()));
    let shared = (largest > 0.0).then_some((-1.06 * largest, 1.06 * largest));
    let mut panels = Vec::new();
    for (i, (tr, error)) in series.traces.iter().zip(&errors).enumerate() {
        let chosen = if i == 0 { ", chosen" } else { "" };
        let mut p = PanelSpec {
            x_label: "time [s]".into(),
            y_label: "force error [N]".into(),
            y_fixed: shared,
            ..PanelSpec::default()
        };
        if let Some(e) = error {
            let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len().max(1) as f64).sqrt();
            p.title = format!(
                "{}: fit {:.2} %{chosen}: simulation error",
                tr.kind, tr.fit_percent
            );
            p.x = view.t[..e.len()].to_vec();
            p.series = vec![(
                rms_label(&format!("{} - measured", tr.kind), rms, "N"),
                e.clone(),
            )];
        } else {
            p.title = format!(
                "{}: fit {:.2} %{chosen}: diverged, not drawn",
                tr.kind, tr.fit_percent
            );
        }
        panels.push(p);
    }
    panels
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::{ModelKind, ModelTrace};

    #[test]
    fn the_comparison_is_one_panel_per_model_each_with_its_own_error() {
        // 0.2 s at 10 kHz, 100 samples of initial conditions; three models, one diverged.
        let n = 2000;
        let time_s: Vec<f64> = (0..n).map(|k| k as f64 * 1e-4).collect();
        let measured: Vec<f64> = time_s.iter().map(|t| 100.0 + (900.0 * t).sin()).collect();
        let model = |offset: f64| -> Vec<f64> { measured.iter().map(|m| m + offset).collect() };
        let series = ComparisonSeries {
            time_s: time_s.clone(),
            measured_force_n: measured.clone(),
            traces: vec![
                ModelTrace {
                    kind: ModelKind::Narx,
                    force_n: model(0.01),
                    fit_percent: 98.0,
                },
                ModelTrace {
                    kind: ModelKind::Arx,
                    force_n: model(-0.02),
                    fit_percent: 96.0,
                },
                ModelTrace {
                    kind: ModelKind::Ss,
                    force_n: model(1e9),
                    fit_percent: -1e6,
                },
            ],
            skip: 100,
        };
        let panels = comparison_panels(&series);
        assert_eq!(
            panels.len(),
            2 + 3,
            "overview, zoom and one error panel per model"
        );
        let labels = |p: &PanelSpec| -> Vec<String> {
            p.series.iter().map(|(l, _)| l.clone()).collect::<Vec<_>>()
        };
        // The overview and the zoom: measured and the chosen model only, after the skip.
        for p in &panels[..2] {
            assert_eq!(
                labels(p),
                ["measured", "narx simulated (fit 98.00 %, chosen)"]
            );
            assert_eq!(p.x[0], time_s[100]);
        }
        assert_eq!(panels[0].x.len(), n - 100);
        assert_eq!(panels[1].x.len(), 250, "25 ms of 0.1 ms samples");
        // One panel per model with its own error and RMS, on one shared range.
        assert_eq!(labels(&panels[2]), ["narx - measured, RMS 0.0100 N"]);
        assert!(panels[2].title.starts_with("narx: fit 98.00 %, chosen"));
        assert_eq!(labels(&panels[3]), ["arx - measured, RMS 0.0200 N"]);
        assert!((panels[3].series[0].1[0] + 0.02).abs() < 1e-9);
        assert_eq!(panels[3].x.len(), n - 100);
        let shared = panels[2].y_fixed.expect("a shared range");
        assert!(shared.1 >= 0.02 && shared.1 < 0.03 && shared.0 == -shared.1);
        assert_eq!(panels[3].y_fixed, Some(shared));
        // The diverged one is named, not drawn, and does not set the range.
        assert!(panels[4].series.is_empty());
        assert!(panels[4].title.contains("diverged, not drawn"));
        for p in &panels {
            assert_eq!(p.x_label, "time [s]");
            assert!(p.series.iter().all(|(_, y)| y.len() == p.x.len()));
        }
    }
}
