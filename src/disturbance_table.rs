//! What `disturbance-fit` and `commission` share: reading a passive record (a uniformly sampled
//! displacement column of a CSV), the `[axes.<axis>.disturbance_model]` table of a fit, and the
//! fit's figure. Outside `commands/`, so that `commission` does not depend on a command module.

use crate::config::{ConfigError, LoadedConfig};
use crate::identify::disturbance::DisturbanceFit;
use crate::plot::{Panel, Series, write_figure};
use crate::spectrum::SpectrumError;
use std::fmt::Write as _;
use std::path::Path;

/// Why the fit failed.
#[derive(Debug, thiserror::Error)]
pub enum DisturbanceFitError {
    /// The configuration did not load.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The record's file or CSV could not be used ([`crate::record_csv`]).
    #[error(transparent)]
    Csv(#[from] crate::record_csv::RecordError),
    /// The record's signal cannot be used (a gap, a step, too few samples, no such column).
    #[error("{path}: {message}")]
    Record {
        /// The file.
        path: String,
        /// What is wrong, with the row where there is one.
        message: String,
    },
    /// The spectrum could not be estimated.
    #[error("{path}: {source}")]
    Spectrum {
        /// The file.
        path: String,
        /// Why.
        source: SpectrumError,
    },
    /// An output could not be written.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

/// A uniformly sampled signal read from a record.
#[derive(Debug, Clone)]
pub struct Record {
    /// Samples, m.
    pub values: Vec<f64>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// The column read.
    pub column: String,
}

/// Reads the time and displacement columns of a CSV record ([`crate::record_csv`]: comments,
/// delimiters, units in the names); the rate from the time column (`time_s`, `timestamp_ns`
/// or the same in another unit). The displacement is `column`, else `measured_open_m` (a
/// `simulate` trace) when there is one, else `<axis>_measured_m` (a `monitor --csv` record).
pub fn read_record(
    path: &Path,
    column: Option<&str>,
    axis: &str,
) -> Result<Record, DisturbanceFitError> {
    let text = crate::record_csv::read_bounded(path)?;
    record_from_text(&text, path, column, axis)
}

/// [`read_record`] on the text of `path`, already read (a monitor record holds both axes:
/// it is read once).
pub fn record_from_text(
    text: &str,
    path: &Path,
    column: Option<&str>,
    axis: &str,
) -> Result<Record, DisturbanceFitError> {
    use crate::record_csv::{Quantity, RecordError, Wanted};
    let err = |message: String| DisturbanceFitError::Record {
        path: path.display().to_string(),
        message,
    };
    let time = Wanted::new("time_s", &["timestamp", "t"], Quantity::Time);
    let read = |name: &str| {
        let wanted = [time.clone(), Wanted::new(name, &[], Quantity::Length)];
        crate::record_csv::parse(text, path, &wanted)
    };
    let (wanted, parsed) = match column {
        Some(c) => (c.to_string(), read(c)),
        None => match read("measured_open_m") {
            Err(RecordError::MissingColumn { shown, .. }) if shown == "measured_open_m" => {
                let name = format!("{axis}_measured_m");
                let parsed = read(&name);
                (name, parsed)
            }
            other => ("measured_open_m".to_string(), other),
        },
    };
    let columns = parsed.map_err(|e| match e {
        RecordError::MissingColumn { shown, found, .. } if shown == wanted => err(format!(
            "no column `{wanted}` in the header (columns: {found}); choose one with --column"
        )),
        other => other.into(),
    })?;
    let (times, values) = (&columns.values[0], &columns.values[1]);
    // A monitor record carries NaN where the probe gave nothing: leaving it out would break
    // the uniform sampling, so it is an error with its line.
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(err(format!(
            "line {}: `{}` is {}: the record has a gap",
            columns.lines[k], columns.names[1], values[k]
        )));
    }
    if values.len() < 2 {
        return Err(err(format!("{} samples: too few", values.len())));
    }
    let span = times[times.len() - 1] - times[0];
    let step = span / (times.len() - 1) as f64;
    if !(step.is_finite() && step > 0.0) {
        return Err(err("the time column does not increase".into()));
    }
    if let Some(k) = times
        .windows(2)
        .position(|w| ((w[1] - w[0]) / step - 1.0).abs() > 0.01)
    {
        return Err(err(format!(
            "lines {} and {}: a step of {:e} s where the record's mean step is {step:e} s: the sampling is not uniform (missed samples?)",
            columns.lines[k],
            columns.lines[k + 1],
            times[k + 1] - times[k]
        )));
    }
    Ok(Record {
        values: values.clone(),
        rate_hz: 1.0 / step,
        column: columns.names[1].clone(),
    })
}

/// How [`model_table`] writes.
#[derive(Debug, Clone)]
pub struct ModelTableOptions {
    /// The table's `source`.
    pub source: String,
    /// The tag of the fitted values' comments ("fitted", "commissioned 2026-12-16").
    pub tag: String,
    /// The least resonator damping written.
    pub min_damping: f64,
    /// The bias state's drift intensity, N/sqrt(s).
    pub bias_drift_n_per_sqrt_s: f64,
}

/// The `[axes.<axis>.disturbance_model]` table of a fit: its resonators, the hardness state
/// from the configuration, the bias; every value with its unit and source.
pub fn model_table(
    loaded: &LoadedConfig,
    axis: &str,
    fit: &DisturbanceFit,
    o: &ModelTableOptions,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "[axes.{axis}.disturbance_model]");
    let _ = writeln!(s, "source = \"{}\"", o.source);
    if let Some((tau, rms, why)) = hardness(loaded, axis) {
        let _ = writeln!(
            s,
            "{:<38} # s [derived] {why}",
            format!("hardness_time_constant_s = {tau:.4e}")
        );
        let _ = writeln!(
            s,
            "{:<38} # N RMS [derived] static force x sigma_s / mu_a (section 2, eq. 17)",
            format!("hardness_force_rms_N = {rms:.4e}")
        );
    }
    let _ = writeln!(
        s,
        "{:<38} # N/sqrt(s) [assumption] drift of the mean force the bias state follows (--bias-drift-n-per-sqrt-s)",
        format!("bias_drift_N_per_sqrt_s = {:?}", o.bias_drift_n_per_sqrt_s)
    );
    let tag = &o.tag;
    for m in &fit.modes {
        let _ = writeln!(s);
        let _ = writeln!(s, "[[axes.{axis}.disturbance_model.resonator]]");
        let _ = writeln!(
            s,
            "{:<38} # Hz [{tag}] a peak {:.1} dB above the baseline, misfit {:.1} %",
            format!("frequency_hz = {:.3}", m.frequency_hz),
            m.prominence_db,
            100.0 * m.relative_misfit
        );
        let _ = writeln!(
            s,
            "{:<38} # [{tag} {:.4}, at least {} so that the filter tolerates a frequency error]",
            format!("damping_ratio = {:.4}", m.damping_ratio.max(o.min_damping)),
            m.damping_ratio,
            o.min_damping
        );
        let _ = writeln!(
            s,
            "{:<38} # N RMS [{tag}] {:.1} nm RMS of displacement through the tool's compliance",
            format!("force_rms_N = {:.4}", m.force_rms_N),
            m.displacement_rms_m * 1e9
        );
    }
    s
}

/// The hardness force of section 2: (time constant, RMS, how) from the configuration.
fn hardness(loaded: &LoadedConfig, axis: &str) -> Option<(f64, f64, String)> {
    let spec = crate::plant::microhardness_spec(&loaded.config).ok()?;
    let [(_, r), (_, t)] = loaded.config.axes.iter();
    let a = if axis == "radial" { r } else { t };
    let f0 = a.force_model()?.static_force_n;
    let rms = f0 * spec.sigma_s_hv / spec.mean_hv;
    (rms > 0.0).then(|| {
        (
            0.5 * spec.hold_s,
            rms,
            format!(
                "half the {:.1} us a microhardness sample is under the tool (a held value's correlation time)",
                spec.hold_s * 1e6
            ),
        )
    })
}

/// The fit's figure `<stem>.png` and `.svg`: the displacement density, the baseline, the
/// modes found and the tool mode left out marked.
pub fn plot_fit(
    stem: &Path,
    title: &str,
    fit: &DisturbanceFit,
) -> Result<[std::path::PathBuf; 2], crate::plot::PlotError> {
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

/// Today's date (UTC), YYYY-MM-DD.
pub fn today() -> String {
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() / 86_400) as i64;
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}
