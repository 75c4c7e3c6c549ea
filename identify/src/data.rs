//! Force-displacement data: CSV reading, validation and the estimation/validation split.
//!
//! The file has a header naming a time, a displacement and a force column (`time_s,
//! displacement_m,force_N`, in any order, with other units or other columns as
//! [`crate::record_csv`] reads them) and one uniformly sampled sample per row. Rows are the
//! file's lines, 1-based, the way an editor shows them (comment lines count), so every error
//! points at a line a user can find.

use std::path::{Path, PathBuf};

use super::error::IdentifyError;
use crate::record_csv::{Quantity, RecordError, Wanted};

/// The column names, in order.
pub const COLUMNS: [&str; 3] = ["time_s", "displacement_m", "force_N"];

/// Allowed relative deviation of each sampling step from the mean period.
pub const JITTER_TOLERANCE: f64 = 1e-6;

/// The fewest data rows accepted (orders and the split need more; checked later).
pub const MIN_ROWS: usize = 20;

/// A uniformly sampled record of tool displacement (input) and cutting force (output).
#[derive(Debug, Clone, PartialEq)]
pub struct IoData {
    /// Where the data came from (for messages and model comments).
    pub source: PathBuf,
    /// Sample times (s).
    pub time_s: Vec<f64>,
    /// Tool displacement (m), the model input.
    pub displacement_m: Vec<f64>,
    /// Cutting force (N), the model output.
    pub force_n: Vec<f64>,
    /// Sampling rate (Hz) = 1 / mean period.
    pub sample_rate_hz: f64,
}

impl IoData {
    /// Builds a record from vectors (all of the same length) sampled at `sample_rate_hz`,
    /// with times starting at 0.
    pub fn from_samples(displacement_m: Vec<f64>, force_n: Vec<f64>, sample_rate_hz: f64) -> Self {
        let time_s = (0..displacement_m.len())
            .map(|i| i as f64 / sample_rate_hz)
            .collect();
        Self {
            source: PathBuf::from("<memory>"),
            time_s,
            displacement_m,
            force_n,
            sample_rate_hz,
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.force_n.len()
    }

    /// True when there is no sample.
    pub fn is_empty(&self) -> bool {
        self.force_n.is_empty()
    }

    /// Samples `range` as a new record (same source and rate).
    pub fn slice(&self, range: std::ops::Range<usize>) -> Self {
        Self {
            source: self.source.clone(),
            time_s: self.time_s[range.clone()].to_vec(),
            displacement_m: self.displacement_m[range.clone()].to_vec(),
            force_n: self.force_n[range].to_vec(),
            sample_rate_hz: self.sample_rate_hz,
        }
    }

    /// Splits into an estimation part (first samples) and a held-out validation part
    /// (the last `validation_fraction` of the samples).
    pub fn split(&self, validation_fraction: f64) -> Result<(Self, Self), IdentifyError> {
        if !(validation_fraction > 0.0 && validation_fraction < 1.0) {
            return Err(IdentifyError::InvalidOption(format!(
                "validation fraction must be in (0, 1), got {validation_fraction}"
            )));
        }
        let n_val = ((self.len() as f64) * validation_fraction).round() as usize;
        let n_est = self.len().saturating_sub(n_val);
        if n_val < MIN_ROWS / 2 || n_est < MIN_ROWS / 2 {
            return Err(IdentifyError::InvalidOption(format!(
                "split of {} samples leaves {n_est} for estimation and {n_val} for validation",
                self.len()
            )));
        }
        Ok((self.slice(0..n_est), self.slice(n_est..self.len())))
    }

    /// Writes the record as CSV with the standard header (shortest round-trip floats,
    /// so the same data always gives the same bytes).
    pub fn to_csv_string(&self) -> String {
        let mut s = String::with_capacity(self.len() * 48);
        s.push_str(&COLUMNS.join(","));
        s.push('\n');
        for i in 0..self.len() {
            s.push_str(&format!(
                "{:?},{:?},{:?}\n",
                self.time_s[i], self.displacement_m[i], self.force_n[i]
            ));
        }
        s
    }
}

/// The columns `identify` reads, in the order of [`COLUMNS`] (names without case, a unit in the
/// name converted to SI, other columns ignored: see [`crate::record_csv`]).
fn wanted() -> [Wanted; 3] {
    [
        Wanted::new(COLUMNS[0], &["t"], Quantity::Time),
        Wanted::new(COLUMNS[1], &["x", "disp"], Quantity::Length),
        Wanted::new(COLUMNS[2], &["f", "fc", "cutting_force"], Quantity::Force),
    ]
}

/// Reads and validates a CSV file (see the module doc for the format).
pub fn read_csv(path: &Path) -> Result<IoData, IdentifyError> {
    let text = crate::record_csv::read_bounded(path)?;
    parse_csv(&text, path)
}

/// Parses CSV text; `path` is used in messages only.
pub fn parse_csv(text: &str, path: &Path) -> Result<IoData, IdentifyError> {
    let columns = crate::record_csv::parse(text, path, &wanted()).map_err(|e| match e {
        RecordError::FieldCount {
            line,
            found,
            expected,
            ..
        } => IdentifyError::ColumnCount {
            path: path.to_path_buf(),
            row: line as usize,
            found,
            expected,
        },
        RecordError::NotANumber {
            line,
            wanted,
            value,
            ..
        } => IdentifyError::NotANumber {
            path: path.to_path_buf(),
            row: line as usize,
            column: COLUMNS
                .into_iter()
                .find(|c| *c == wanted)
                .unwrap_or(COLUMNS[0]),
            value,
        },
        other => IdentifyError::Record(other),
    })?;
    let rows: Vec<usize> = columns.lines.iter().map(|&l| l as usize).collect();
    if rows.len() < MIN_ROWS {
        return Err(IdentifyError::TooFewRows {
            path: path.to_path_buf(),
            row: rows.last().copied().unwrap_or(columns.header_line as usize),
            found: rows.len(),
            needed: MIN_ROWS,
        });
    }
    for (k, values) in columns.values.iter().enumerate() {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(IdentifyError::NotFinite {
                path: path.to_path_buf(),
                row: rows[i],
                column: COLUMNS[k],
                value: values[i].to_string(),
            });
        }
    }
    let [time_s, displacement_m, force_n]: [Vec<f64>; 3] = columns
        .values
        .try_into()
        .map_err(|_| IdentifyError::InvalidOption("three columns expected".into()))?;
    let period_s = check_uniform(&time_s, &rows, path)?;
    Ok(IoData {
        source: path.to_path_buf(),
        time_s,
        displacement_m,
        force_n,
        sample_rate_hz: 1.0 / period_s,
    })
}

/// Checks that every step equals the mean period within [`JITTER_TOLERANCE`]
/// (relative) and returns the mean period (s).
fn check_uniform(time_s: &[f64], rows: &[usize], path: &Path) -> Result<f64, IdentifyError> {
    let n = time_s.len();
    let period_s = (time_s[n - 1] - time_s[0]) / (n - 1) as f64;
    let bad: Vec<usize> = (1..n)
        .filter(|&i| {
            let step = time_s[i] - time_s[i - 1];
            period_s <= 0.0 || (step - period_s).abs() > JITTER_TOLERANCE * period_s
        })
        .collect();
    let Some(&first) = bad.first() else {
        return Ok(period_s);
    };
    let mut listed: Vec<String> = bad.iter().take(10).map(|&i| rows[i].to_string()).collect();
    if bad.len() > 10 {
        listed.push(format!("... ({} in all)", bad.len()));
    }
    Err(IdentifyError::NonUniformSampling {
        path: path.to_path_buf(),
        row: rows[first],
        step_s: time_s[first] - time_s[first - 1],
        period_s,
        tolerance: JITTER_TOLERANCE,
        rows: listed.join(", "),
    })
}
