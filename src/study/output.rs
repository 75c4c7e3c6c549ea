//! Writing a study: per-axis trace CSVs, `summary.json`, figures mirroring the paper's
//! figures 8-12, and a displacement density per axis (PNG and SVG).
//!
//! The figures are first built as [`FigureSpec`]s (owned data, labels, ranges, draw order),
//! so what they show can be checked without looking at pixels; then drawn.

use super::{SpectralMarks, Study, StudyError, dynamic_rms, metrics_start};
use crate::spectrum::{segment_len_for, welch};
use lathe_hal::{AXES, Axis};
use lathe_plot::{Panel, PanelSpec, rms_label, significant, write_figure};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Everything a study wrote.
#[derive(Debug, Clone, Default)]
pub struct StudyFiles {
    /// All files, in writing order.
    pub files: Vec<PathBuf>,
}

/// Writes the study into `dir` (created when missing).
pub fn write_outputs(study: &Study, dir: &Path) -> Result<StudyFiles, StudyError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| StudyError::Write { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut files = StudyFiles::default();
    for axis in Axis::ALL {
        let path = dir.join(format!("traces-{}.csv", axis.name()));
        write_traces(study, axis.index(), &path).map_err(io(&path))?;
        files.files.push(path);
    }
    let summary_path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&study.summary).map_err(|e| StudyError::Write {
        path: summary_path.display().to_string(),
        source: e.into(),
    })?;
    std::fs::write(&summary_path, json + "\n").map_err(io(&summary_path))?;
    files.files.push(summary_path);
    write_figures(study, dir, &mut files)?;
    Ok(files)
}

fn write_traces(study: &Study, axis: usize, path: &Path) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        w,
        "time_s,displacement_open_m,displacement_closed_m,measured_closed_m,force_applied_N,force_lqg_N,force_p_N,\
         cutting_force_open_N,cutting_force_closed_N,base_force_N,estimated_cutting_force_N,displacement_random_only_m,\
         measured_open_m"
    )?;
    let (o, c, r) = (
        &study.open.axes[axis],
        &study.closed.axes[axis],
        &study.random_only.axes[axis],
    );
    for k in 0..c.displacement_m.len() {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            k as f64 * study.tick_s,
            o.displacement_m[k],
            c.displacement_m[k],
            c.measured_m[k],
            c.force_applied_n[k],
            c.force_lqg_n[k],
            c.force_p_n[k],
            o.cutting_force_n[k],
            c.cutting_force_n[k],
            o.base_force_n[k],
            c.estimated_cutting_force_n[k],
            r.displacement_m[k],
            o.measured_m[k],
        )?;
    }
    w.flush()
}

/// One figure before drawing.
#[derive(Debug, Clone, Default)]
pub struct FigureSpec {
    /// File stem in the output directory (`.png` and `.svg` are appended).
    pub stem: String,
    /// Figure title.
    pub title: String,
    /// Panels, top to bottom.
    pub panels: Vec<PanelSpec>,
}

/// Samples from `from` on, about their mean, scaled (e.g. to micrometres).
fn dynamic(values: &[f64], from: usize, scale: f64) -> Vec<f64> {
    let tail = values.get(from..).unwrap_or(&[]);
    let m = super::mean(tail);
    tail.iter().map(|v| (v - m) * scale).collect()
}

/// Samples from `from` on.
fn tail(values: &[f64], from: usize) -> Vec<f64> {
    values.get(from..).unwrap_or(&[]).to_vec()
}

/// The x-axis label of the time figures: they start where the metrics do.
pub fn time_label(settle_s: f64) -> String {
    format!(
        "time [s] (from {} s: the start-up transient, left out of the metrics, is not drawn)",
        significant(settle_s, 3)
    )
}

/// The caption of a force panel: the axis, and the limit when it is off the scale.
pub fn force_panel_title(axis: &str, limit_n: f64, limit_shown: bool) -> String {
    if limit_shown {
        axis.to_owned()
    } else {
        format!(
            "{axis} (force limit ±{} N, off the scale)",
            significant(limit_n, 3)
        )
    }
}

/// The markers of a displacement density: the tool mode, the simulated machine modes, and
/// the disturbance model's resonators that are not within 2 % of a machine mode.
pub fn psd_marks(marks: &SpectralMarks) -> Vec<(f64, String)> {
    let mut out = Vec::new();
    if marks.tool_hz.is_finite() && marks.tool_hz > 0.0 {
        out.push((
            marks.tool_hz,
            format!("tool mode {} Hz", significant(marks.tool_hz, 4)),
        ));
    }
    for &f in &marks.machine_modes_hz {
        out.push((f, format!("machine mode {} Hz", significant(f, 3))));
    }
    for &f in &marks.model_resonators_hz {
        let near = |m: &f64| (f - m).abs() <= 0.02 * m.abs();
        if !marks.machine_modes_hz.iter().any(near) {
            out.push((f, format!("disturbance model {} Hz", significant(f, 3))));
        }
    }
    out
}

/// Frequency resolution the displacement densities aim at, Hz.
const PSD_RESOLUTION_HZ: f64 = 1.0;

/// A one-sided Welch density in dB re 1 µm²/Hz, DC left out: (frequency Hz, dB). `None`
/// when the record is too short for four segments.
pub fn displacement_psd_db(x_m: &[f64], fs_hz: f64) -> Option<(Vec<f64>, Vec<f64>)> {
    let len = segment_len_for(x_m.len(), fs_hz, PSD_RESOLUTION_HZ);
    let psd = welch(x_m, fs_hz, len).ok()?;
    let f = psd.frequency_hz[1..].to_vec();
    let db = psd.density[1..]
        .iter()
        .map(|d| 10.0 * (d * 1e12).max(1e-30).log10())
        .collect();
    Some((f, db))
}

/// The figures of a study, in writing order.
pub fn figure_specs(study: &Study) -> Vec<FigureSpec> {
    let frame = Frame::of(study);
    let mut figures = vec![
        base_force_figure(study, &frame),
        random_displacement_figure(study, &frame),
        displacement_figure(study, &frame),
        control_force_figure(study, &frame),
        cutting_force_figure(study, &frame),
    ];
    figures.extend(psd_figures(study, &frame));
    figures
}

/// What the time-domain figures share: the records from the end of the settling on, their
/// time axis and its label, and the axes' names.
struct Frame {
    from: usize,
    t: Vec<f64>,
    x_label: String,
    names: [&'static str; AXES],
}

impl Frame {
    fn of(study: &Study) -> Self {
        let n = study.closed.axes[0].displacement_m.len();
        let from = metrics_start(study.summary.settle_s, study.tick_s).min(n.saturating_sub(1));
        Frame {
            from,
            t: (from..n).map(|k| k as f64 * study.tick_s).collect(),
            x_label: time_label(from as f64 * study.tick_s),
            names: Axis::ALL.map(Axis::name),
        }
    }

    /// Axis `i`'s panel of `series` over time.
    fn panel(&self, i: usize, y_label: &str, series: Vec<(String, Vec<f64>)>) -> PanelSpec {
        PanelSpec {
            title: self.names[i].to_owned(),
            x_label: self.x_label.clone(),
            y_label: y_label.to_owned(),
            x: self.t.clone(),
            series,
            ..PanelSpec::default()
        }
    }
}

/// The passive and the controlled tool's series, each labelled with its RMS.
fn passive_and_controlled(
    (open_rms, open): (f64, Vec<f64>),
    (closed_rms, closed): (f64, Vec<f64>),
    unit: &str,
) -> Vec<(String, Vec<f64>)> {
    vec![
        (rms_label("passive (without control)", open_rms, unit), open),
        (rms_label("with control", closed_rms, unit), closed),
    ]
}

fn base_force_figure(study: &Study, frame: &Frame) -> FigureSpec {
    let panels = (0..AXES)
        .map(|i| {
            let base = dynamic(&study.open.axes[i].base_force_n, frame.from, 1.0);
            let label = rms_label("base force", dynamic_rms(&base), "N");
            frame.panel(i, "dynamic force [N]", vec![(label, base)])
        })
        .collect();
    FigureSpec {
        stem: "fig08-base-force".into(),
        title: "Fig. 8: force transmitted to the cutter from the machine-tool structure".into(),
        panels,
    }
}

fn random_displacement_figure(study: &Study, frame: &Frame) -> FigureSpec {
    let sums = &study.summary.axes;
    let panels = (0..AXES)
        .map(|i| {
            let x = dynamic(&study.random_only.axes[i].displacement_m, frame.from, 1e6);
            let label = rms_label(
                "passive tool, microhardness force only",
                sums[i].random_displacement_rms_m * 1e6,
                "µm",
            );
            frame.panel(i, "dynamic displacement [µm]", vec![(label, x)])
        })
        .collect();
    FigureSpec {
        stem: "fig09-random-displacement".into(),
        title: "Fig. 9: random cutter displacement due to random microhardness".into(),
        panels,
    }
}

fn displacement_figure(study: &Study, frame: &Frame) -> FigureSpec {
    let sums = &study.summary.axes;
    let panels = (0..AXES)
        .map(|i| {
            let series = passive_and_controlled(
                (
                    sums[i].dynamic_displacement_rms_open_m * 1e6,
                    dynamic(&study.open.axes[i].displacement_m, frame.from, 1e6),
                ),
                (
                    sums[i].dynamic_displacement_rms_closed_m * 1e6,
                    dynamic(&study.closed.axes[i].displacement_m, frame.from, 1e6),
                ),
                "µm",
            );
            PanelSpec {
                largest_first: true,
                ..frame.panel(i, "dynamic displacement [µm]", series)
            }
        })
        .collect();
    FigureSpec {
        stem: "fig10-displacement".into(),
        title: "Fig. 10: tool dynamic displacement with and without control".into(),
        panels,
    }
}

fn control_force_figure(study: &Study, frame: &Frame) -> FigureSpec {
    let sums = &study.summary.axes;
    let panels = (0..AXES)
        .map(|i| {
            let limit = study.design.axes[i].force_limit_n;
            let force = tail(&study.closed.axes[i].force_applied_n, frame.from);
            let label = rms_label("applied control force", sums[i].control_force_rms_N, "N");
            let mut p = PanelSpec {
                limits: vec![
                    (limit, format!("force limit ±{} N", significant(limit, 3))),
                    (-limit, format!("force limit ±{} N", significant(limit, 3))),
                ],
                ..frame.panel(i, "force [N]", vec![(label, force)])
            };
            p.title = force_panel_title(frame.names[i], limit, p.shows_limits());
            p
        })
        .collect();
    FigureSpec {
        stem: "fig11-control-force".into(),
        title: "Fig. 11: control force, scaled to the data (the limit where it is in range)".into(),
        panels,
    }
}

fn cutting_force_figure(study: &Study, frame: &Frame) -> FigureSpec {
    let sums = &study.summary.axes;
    let panels = (0..AXES)
        .map(|i| {
            let series = passive_and_controlled(
                (
                    sums[i].cutting_force_dynamic_rms_open_N,
                    dynamic(&study.open.axes[i].cutting_force_n, frame.from, 1.0),
                ),
                (
                    sums[i].cutting_force_dynamic_rms_closed_N,
                    dynamic(&study.closed.axes[i].cutting_force_n, frame.from, 1.0),
                ),
                "N",
            );
            PanelSpec {
                largest_first: true,
                ..frame.panel(i, "dynamic cutting force [N]", series)
            }
        })
        .collect();
    FigureSpec {
        stem: "fig12-cutting-force".into(),
        title: "Fig. 12: cutting force with and without control".into(),
        panels,
    }
}

/// Per axis, the passive and the controlled displacement's densities (none for an axis whose
/// record is too short).
fn psd_figures(study: &Study, frame: &Frame) -> Vec<FigureSpec> {
    let sums = &study.summary.axes;
    let fs_hz = 1.0 / study.tick_s;
    let mut figures = Vec::new();
    for (i, name) in frame.names.into_iter().enumerate() {
        let open = tail(&study.open.axes[i].displacement_m, frame.from);
        let closed = tail(&study.closed.axes[i].displacement_m, frame.from);
        let (Some((f, open_db)), Some((_, closed_db))) = (
            displacement_psd_db(&open, fs_hz),
            displacement_psd_db(&closed, fs_hz),
        ) else {
            tracing::warn!(
                "{name}: the record is too short for a displacement density; psd-{name} not drawn"
            );
            continue;
        };
        let series = passive_and_controlled(
            (sums[i].dynamic_displacement_rms_open_m * 1e6, open_db),
            (sums[i].dynamic_displacement_rms_closed_m * 1e6, closed_db),
            "µm",
        );
        figures.push(FigureSpec {
            stem: format!("psd-{name}"),
            title: format!(
                "{name} axis: displacement power spectral density (Welch, from {} s)",
                significant(frame.from as f64 * study.tick_s, 3)
            ),
            panels: vec![PanelSpec {
                title: "passive against controlled tool".into(),
                x_label: "frequency [Hz]".into(),
                y_label: "PSD [dB re 1 µm²/Hz]".into(),
                x: f,
                series,
                vlines: psd_marks(&study.marks[i]),
                log_x: true,
                legend_lower_left: true,
                ..PanelSpec::default()
            }],
        });
    }
    figures
}

fn write_figures(study: &Study, dir: &Path, files: &mut StudyFiles) -> Result<(), StudyError> {
    for spec in figure_specs(study) {
        let panels: Vec<Panel<'_>> = spec.panels.iter().map(PanelSpec::panel).collect();
        let (png, svg) = write_figure(&dir.join(&spec.stem), &spec.title, &panels)
            .map_err(|e| StudyError::Plot(e.to_string()))?;
        files.files.extend([png, svg]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use lathe_plot::y_range;

    #[test]
    fn the_force_caption_names_a_limit_off_the_scale() {
        assert_eq!(force_panel_title("radial", 365.0, true), "radial");
        assert_eq!(
            force_panel_title("radial", 365.0, false),
            "radial (force limit ±365 N, off the scale)"
        );
        // The limit of a 7-14 N force is off the scale; the force fills the panel.
        let p = PanelSpec {
            x: vec![0.0, 1.0, 2.0],
            series: vec![("force".into(), vec![7.0, 14.0, 9.0])],
            limits: vec![(365.0, "limit".into()), (-365.0, "limit".into())],
            ..PanelSpec::default()
        };
        assert!(!p.shows_limits());
        let (lo, hi) = y_range(&p.panel());
        assert!(lo > 6.0 && hi < 15.0, "{lo}..{hi}");
        let near = PanelSpec {
            series: vec![("force".into(), vec![-300.0, 364.0, 100.0])],
            ..p
        };
        assert!(near.shows_limits());
    }

    #[test]
    fn spectra_are_marked_at_the_tool_and_machine_modes() {
        let marks = SpectralMarks {
            tool_hz: 1234.6,
            machine_modes_hz: vec![45.0, 120.0],
            model_resonators_hz: vec![45.4, 300.0],
        };
        let got = psd_marks(&marks);
        let labels: Vec<&str> = got.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(
            labels,
            [
                "tool mode 1235 Hz",
                "machine mode 45.0 Hz",
                "machine mode 120 Hz",
                "disturbance model 300 Hz"
            ]
        );
        assert_eq!(got[0].0, 1234.6);
    }

    #[test]
    fn the_density_is_in_db_re_a_square_micrometre() {
        // A 100 Hz sine of 1 µm amplitude at 10 kHz: its peak bin holds 0.5 µm² / resolution.
        let fs = 10_000.0;
        let x: Vec<f64> = (0..20_000)
            .map(|k| 1e-6 * (2.0 * std::f64::consts::PI * 100.0 * k as f64 / fs).sin())
            .collect();
        let (f, db) = displacement_psd_db(&x, fs).expect("long enough");
        assert!(f[0] > 0.0, "DC left out");
        let (i, peak) =
            db.iter().enumerate().fold(
                (0, f64::NEG_INFINITY),
                |b, (i, &d)| if d > b.1 { (i, d) } else { b },
            );
        assert!((f[i] - 100.0).abs() < 3.0, "{}", f[i]);
        let resolution = f[1] - f[0];
        // The Hann window spreads the line over ~1.5 bins: within 3 dB of 0.5 / resolution.
        let expected = 10.0 * (0.5 / resolution).log10();
        assert!(
            (peak - expected).abs() < 3.0,
            "{peak} dB, expected about {expected}"
        );
        assert!(displacement_psd_db(&x[..20], fs).is_none());
    }
}
