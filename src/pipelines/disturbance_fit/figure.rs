//! The figure of a disturbance fit: the displacement PSD with the modes marked.

use crate::identify::disturbance::DisturbanceFit;
use lathe_plot::{Panel, Series, write_figure};
use std::path::Path;

/// The figure of `disturbance-fit`, titled with the axis and the record.
pub(super) fn plot(
    stem: &Path,
    axis: &str,
    record: &Path,
    fit: &DisturbanceFit,
) -> Result<(), String> {
    let title = format!("disturbance-fit, {axis} axis: {}", record.display());
    plot_fit(stem, &title, fit)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// The fit's figure `<stem>.png` and `.svg`: the displacement density, the baseline, the
/// modes found and the tool mode left out marked.
pub fn plot_fit(
    stem: &Path,
    title: &str,
    fit: &DisturbanceFit,
) -> Result<[std::path::PathBuf; 2], lathe_plot::PlotError> {
    let f: Vec<f64> = fit.psd.frequency_hz.iter().skip(1).copied().collect();
    let to_db = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .skip(1)
            .map(|d| 10.0 * (d * 1e18).max(1e-30).log10())
            .collect()
    };
    let density = to_db(&fit.psd.density);
    let baseline = to_db(&fit.baseline);
    let labels: Vec<String> = fit
        .modes
        .iter()
        .map(|m| format!("{:.1} Hz, {:.2} N RMS", m.frequency_hz, m.force_rms_N))
        .collect();
    let mut vlines: Vec<(f64, &str)> = fit
        .modes
        .iter()
        .zip(&labels)
        .map(|(m, l)| (m.frequency_hz, l.as_str()))
        .collect();
    vlines.push((fit.tool_mode_hz, "tool mode (left out)"));
    let panel = Panel {
        title: "displacement power spectral density",
        x_label: "frequency [Hz]",
        y_label: "PSD [dB re 1 nm²/Hz]",
        series: vec![
            Series {
                label: "measured",
                x: &f,
                y: &density,
            },
            Series {
                label: "baseline",
                x: &f,
                y: &baseline,
            },
        ],
        vlines,
        log_x: true,
        ..Panel::default()
    };
    write_figure(stem, title, &[panel]).map(|(png, svg)| [png, svg])
}
