//! Sample records for scripts: CSV rows (one per sample, units in the column names) and JSON
//! lines (one object per sample, the sample's own field names; NaN becomes `null`).

use super::TelemetryError;
use super::sample::{AXIS_NAMES, TELEMETRY_MAX_STATES, TelemetrySample, state_name};
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Per-axis scalar columns, in order, after the prefix `<axis>_`. Units are spelled as in the
/// configuration keys and the study's traces (`_N`, `_m`, `_s`).
const AXIS_COLUMNS: [&str; 12] = [
    "measured_m",
    "force_lqg_N",
    "force_p_N",
    "force_applied_N",
    "force_limit_N",
    "estimated_cutting_force_N",
    "estimated_disturbance_N",
    "flags",
    "n_states",
    "chatter_frequency_hz",
    "chatter_severity",
    "chatter_since_ns",
];

/// The CSV header: sample-level columns, then per axis the scalars and the 12 state entries
/// (`state_0_x_m`, `state_1_v_m_per_s`, then model states in their own units, the disturbance
/// state in N at index `n_states - 1`).
pub fn csv_header() -> String {
    let mut h = String::from(
        "sequence,cycle,timestamp_ns,publish_timestamp_ns,run_id,state,state_name,fault_code,\
         dropped_samples,missed_deadlines,wake_latency_ns,compute_ns,loop_rate_hz,version,decimation,\
         spindle_speed_rpm",
    );
    for axis in AXIS_NAMES {
        for c in AXIS_COLUMNS {
            let _ = write!(h, ",{axis}_{c}");
        }
        for k in 0..TELEMETRY_MAX_STATES {
            let _ = match k {
                0 => write!(h, ",{axis}_state_0_x_m"),
                1 => write!(h, ",{axis}_state_1_v_m_per_s"),
                _ => write!(h, ",{axis}_state_{k}"),
            };
        }
    }
    h
}

/// One CSV row (no trailing newline), columns as in [`csv_header`].
pub fn csv_row(s: &TelemetrySample) -> String {
    let mut r = format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        s.sequence,
        s.cycle,
        s.timestamp_ns,
        s.publish_timestamp_ns,
        s.run_id,
        s.state,
        state_name(s.state),
        s.fault_code,
        s.dropped_samples,
        s.missed_deadlines,
        s.wake_latency_ns,
        s.compute_ns,
        s.loop_rate_hz,
        s.version,
        s.decimation,
        s.spindle_speed_rpm
    );
    for a in &s.axes {
        let _ = write!(
            r,
            ",{},{},{},{},{},{},{},{},{},{},{},{}",
            a.measured_m,
            a.force_lqg_n,
            a.force_p_n,
            a.force_applied_n,
            a.force_limit_n,
            a.estimated_cutting_force_n,
            a.estimated_disturbance_n,
            a.flags,
            a.n_states,
            a.chatter_frequency_hz,
            a.chatter_severity,
            a.chatter_since_ns
        );
        for v in a.states {
            let _ = write!(r, ",{v}");
        }
    }
    r
}

/// One JSON object (no trailing newline).
pub fn json_line(s: &TelemetrySample) -> String {
    // Serializing a plain struct of numbers cannot fail; keep a visible fallback anyway.
    serde_json::to_string(s).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// Writes every sample to a CSV file, buffered.
#[derive(Debug)]
pub struct CsvRecorder {
    path: PathBuf,
    out: BufWriter<File>,
    rows: u64,
}

impl CsvRecorder {
    /// Creates (truncates) the file and writes the header.
    pub fn create(path: &Path) -> Result<Self, TelemetryError> {
        let file = File::create(path).map_err(|source| TelemetryError::Io {
            context: format!("creating the CSV file {}", path.display()),
            source,
        })?;
        let mut rec = Self {
            path: path.to_path_buf(),
            out: BufWriter::with_capacity(1 << 20, file),
            rows: 0,
        };
        let header = csv_header();
        rec.write_line(&header)?;
        Ok(rec)
    }

    /// Appends one row.
    pub fn write(&mut self, s: &TelemetrySample) -> Result<(), TelemetryError> {
        self.write_line(&csv_row(s))?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far (without the header).
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes buffered rows to the file.
    pub fn flush(&mut self) -> Result<(), TelemetryError> {
        self.out.flush().map_err(|source| self.io_error(source))
    }

    fn write_line(&mut self, line: &str) -> Result<(), TelemetryError> {
        writeln!(self.out, "{line}").map_err(|source| self.io_error(source))
    }

    fn io_error(&self, source: std::io::Error) -> TelemetryError {
        TelemetryError::Io {
            context: format!("writing the CSV file {}", self.path.display()),
            source,
        }
    }
}
