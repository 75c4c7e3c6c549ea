//! The passive record: a uniformly sampled displacement read from a CSV record.

use super::DisturbanceFitError;
use std::path::Path;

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
